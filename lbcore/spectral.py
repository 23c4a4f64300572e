"""Spectral reconstruction (Eq. 5), spectra (Eq. 6), shape-DNA and its distance (Eq. 10).

All projections use the mass matrix: with B-orthonormal eigenvectors ``Φ``
(``ΦᵀBΦ = I``) the coefficients of a field ``f`` are ``f̂ = Φᵀ B f`` and the
low-pass reconstruction is ``Φ_k f̂_k``. The paper's ``T (Tᵀ V)`` is the same
formula for Euclidean-orthonormal ``T``; with a mass matrix it is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "project",
    "reconstruct",
    "Truncation",
    "Projections",
    "projections",
    "spectrum",
    "shape_dna",
    "shape_dna_length",
    "dna_distance",
    "DNA_BANDWIDTH",
]

#: Half-width of the shape-DNA's eigenvalue window, as a log-ratio (±5 %).
DNA_BANDWIDTH = 0.05


def project(vectors: np.ndarray, mass: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Coefficients ``Φᵀ B f`` of one or more fields.

    Parameters
    ----------
    vectors : ndarray, shape (n, k)
        B-orthonormal eigenvectors.
    mass : ndarray, shape (n,)
        Lumped vertex areas, mm².
    values : ndarray, shape (n,) or (n, c)
        Fields or coordinates.

    Returns
    -------
    ndarray, shape (k,) or (k, c)
    """
    weighted = mass * values if values.ndim == 1 else mass[:, None] * values
    return vectors.T @ weighted


def reconstruct(vectors: np.ndarray, coefficients: np.ndarray, k: int) -> np.ndarray:
    """Low-pass reconstruction from the first ``k`` modes (``k`` counts φ0).

    Parameters
    ----------
    vectors : ndarray, shape (n, K)
    coefficients : ndarray, shape (K,) or (K, c)
        From :func:`project`.
    k : int
        ``1 <= k <= K``.

    Returns
    -------
    ndarray, shape (n,) or (n, c)

    Raises
    ------
    ValueError
        For ``k`` out of range.
    """
    kmax = vectors.shape[1]
    if not isinstance(k, (int, np.integer)) or not 1 <= k <= kmax:
        raise ValueError(f"k must be an integer from 1 to {kmax} (the computed modes), got {k!r}")
    return vectors[:, :k] @ coefficients[:k]


class Truncation:
    """The reconstruction ``Σ_{i<k} φ_i ĉ_i`` for any k, updated from the previous one.

    Moving k by a few modes adds or removes just those modes instead of summing
    all k again: a k change reads ``|Δk|`` columns of the eigenvectors, not ``k``
    (at 45,225 vertices and k = 300, 20 ms of memory traffic otherwise).

    Parameters
    ----------
    vectors : ndarray, shape (n_vertices, K)
        Eigenvectors.
    coefficients : ndarray, shape (K, c)
        The coefficients of what is rebuilt (``c = 3`` for the vertex coordinates).
    k : int
        The mode count of ``value``, if one is given.
    value : ndarray, shape (n_vertices, c), optional
        The reconstruction with ``k`` modes, already computed.
    """

    def __init__(self, vectors: np.ndarray, coefficients: np.ndarray, k: int = 0,
                 value: np.ndarray | None = None) -> None:
        self.vectors = vectors
        self.coefficients = coefficients
        self.k = int(k) if value is not None else 0
        self.value = (np.zeros((vectors.shape[0], coefficients.shape[1])) if value is None
                      else value)

    def __call__(self, k: int) -> np.ndarray:
        """The reconstruction with the first ``k`` modes, shape (n_vertices, c).

        Raises
        ------
        ValueError
            For ``k`` outside 1 … K.
        """
        kmax = self.vectors.shape[1]
        if not isinstance(k, (int, np.integer)) or not 1 <= k <= kmax:
            raise ValueError(f"k must be an integer from 1 to {kmax} (the computed modes), "
                             f"got {k!r}")
        k = int(k)
        if abs(k - self.k) >= k:  # summing afresh reads less
            self.value = reconstruct(self.vectors, self.coefficients, k)
        elif k > self.k:
            self.value = self.value + self.vectors[:, self.k:k] @ self.coefficients[self.k:k]
        elif k < self.k:
            self.value = self.value - self.vectors[:, k:self.k] @ self.coefficients[k:self.k]
        self.k = k
        return self.value


@dataclass(frozen=True)
class Projections:
    """An eigenbasis's projections of a surface: what a display needs besides the eigenpairs.

    Each of these reads the whole basis (45,225 × 300 doubles, 108 MB); the
    viewer has them computed in its engine process, not on its GUI thread.

    Attributes
    ----------
    coords : ndarray, shape (K, 3)
        ``Φᵀ B V``: the vertex coordinates' coefficients, mm².
    coefficients : dict of str to ndarray, shape (K,)
        ``Φᵀ B f`` of each field.
    k : int
        The mode count of ``reconstruction``.
    reconstruction : ndarray, shape (n_vertices, 3)
        The vertices rebuilt from the first ``k`` modes, mm.
    """

    coords: np.ndarray
    coefficients: dict[str, np.ndarray]
    k: int
    reconstruction: np.ndarray

    def truncation(self, vectors: np.ndarray) -> Truncation:
        """A :class:`Truncation` of the coordinates that starts from ``reconstruction``."""
        return Truncation(vectors, self.coords, self.k, self.reconstruction)


def projections(vectors: np.ndarray, mass: np.ndarray, vertices: np.ndarray,
                fields: dict[str, np.ndarray], k: int) -> Projections:
    """The :class:`Projections` of a basis, reading it once.

    Parameters
    ----------
    vectors : ndarray, shape (n, K)
        B-orthonormal eigenvectors.
    mass : ndarray, shape (n,)
        Lumped vertex areas, mm².
    vertices : ndarray, shape (n, 3)
        mm.
    fields : dict of str to ndarray, shape (n,)
        The fields whose spectra are wanted.
    k : int
        Modes in the reconstruction (clipped to 1 … K).
    """
    names = list(fields)
    # One product for the coordinates and every field: the basis is read once.
    columns = np.column_stack([vertices] + [fields[name] for name in names])
    both = project(vectors, mass, columns)
    coords = np.ascontiguousarray(both[:, :3])
    coefficients = {name: np.ascontiguousarray(both[:, 3 + i]) for i, name in enumerate(names)}
    k = max(1, min(int(k), vectors.shape[1]))
    return Projections(coords, coefficients, k, reconstruct(vectors, coords, k))


def spectrum(vectors: np.ndarray, mass: np.ndarray, field: np.ndarray) -> np.ndarray:
    """The Laplace–Beltrami spectrum ``f̂ = Φᵀ B f`` of a field (Eq. 6), shape (k,).

    Index 0 is φ0's coefficient, ``mean(f) · √area`` up to φ0's sign.
    """
    return project(vectors, mass, np.asarray(field, dtype=float))


def _window(log_ratio: np.ndarray, bandwidth: float) -> np.ndarray:
    t = np.clip(np.abs(log_ratio) / bandwidth, 0.0, 1.0)
    return (1.0 - t * t) ** 2


def shape_dna_length(eigenvalues: np.ndarray, bandwidth: float = DNA_BANDWIDTH) -> int:
    """How many shape-DNA entries the computed spectrum supports.

    Entry ``i`` needs every eigenvalue within its window, so it needs
    ``λ_i · e^bandwidth < λ_{k−1}`` (the largest one computed).
    """
    lam = np.asarray(eigenvalues)
    top = lam[-1]
    ok = lam[1:] * np.exp(bandwidth) < top
    return int(np.count_nonzero(ok))


def shape_dna(
    eigenvalues: np.ndarray,
    coefficients: np.ndarray,
    n: int | None = None,
    bandwidth: float = DNA_BANDWIDTH,
) -> np.ndarray:
    """Shape-DNA of a field: its spectrum, made sign- and order-free, over φ0's coefficient.

    Parameters
    ----------
    eigenvalues : ndarray, shape (k,)
        Ascending; ``eigenvalues[0]`` is the constant mode's (≈ 0).
    coefficients : ndarray, shape (k,)
        The field's spectrum ``f̂`` from :func:`spectrum`.
    n : int, optional
        Number of entries; default and maximum :func:`shape_dna_length`.
    bandwidth : float
        Half-width ``τ`` of the eigenvalue window, as a log-ratio.

    Returns
    -------
    ndarray, shape (n,)
        Dimensionless.

    Raises
    ------
    ValueError
        If ``n`` is more than the spectrum supports, or φ0's coefficient is zero.

    Notes
    -----
    Definition (entries ``i = 1 … n``)::

        D_i = sqrt( Σ_j w_ij f̂_j² / Σ_j w_ij ) / |f̂_0|,
        w_ij = (1 − (ln(λ_j/λ_i) / τ)²)²  for |ln(λ_j/λ_i)| < τ, else 0,  j ≥ 1.

    ``D_i`` is the RMS of the coefficients whose eigenvalue lies within a factor
    ``e^±τ`` of ``λ_i``, relative to the field's mean mode. Where the paper (§5)
    divides the raw spectrum by its first coefficient we depart in three ways:

    * squares, not signed values: each eigenvector's sign is arbitrary;
    * a window over nearly equal eigenvalues: the eigenvectors of a cluster of
      close eigenvalues are any rotation of one another, and their order swaps
      when eigenvalues cross along a deformation; the windowed energy depends on
      neither, and is continuous in the surface, since the window is smooth;
    * the divisor is φ0's coefficient ``|f̂_0| = |mean(f)| √area`` rather than
      φ1's, whose sign is arbitrary and which can vanish.

    The result is unchanged by rigid motion and by uniform scaling (λ scales by
    ``v⁻²``, which the ratios ``λ_j/λ_i`` cancel; ``f̂`` scales by one factor for all
    ``j``, which the division by ``|f̂_0|`` cancels). As ``τ → 0`` it tends to the
    paper's ``|f̂_i| / |f̂_0|``.
    """
    lam = np.asarray(eigenvalues, dtype=float)
    fhat = np.asarray(coefficients, dtype=float)
    if lam.shape != fhat.shape or lam.ndim != 1:
        raise ValueError("eigenvalues and coefficients must be 1-D arrays of the same length")
    nmax = shape_dna_length(lam, bandwidth)
    if n is None:
        n = nmax
    if not 1 <= n <= nmax:
        raise ValueError(
            f"shape-DNA length must be from 1 to {nmax} for these {len(lam)} modes, got {n}"
        )
    f0 = abs(fhat[0])
    if f0 == 0:
        raise ValueError("the field has zero mean, so its shape-DNA is undefined")
    lam_j = lam[1:]
    energy = fhat[1:] ** 2
    lam_i = lam[1 : n + 1]
    w = _window(np.log(lam_j[None, :] / lam_i[:, None]), bandwidth)
    return np.sqrt((w @ energy) / w.sum(axis=1)) / f0


def dna_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two shape-DNAs of equal length (Eq. 10).

    Raises
    ------
    ValueError
        If the lengths differ.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"shape-DNAs differ in length ({a.shape[0]} and {b.shape[0]})")
    return float(np.linalg.norm(a - b))
