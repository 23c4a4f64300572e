"""Spectrum slicing: the ``k`` smallest eigenpairs of ``C φ = λ B φ``, a slice per core.

The band ``[0, λ_k]`` is cut into slices of about :data:`PAIRS_PER_SLICE`
eigenvalues. An ``LDLᵀ`` of ``C − tB`` at every cut ``t`` (PARDISO,
:mod:`lbcore.mkl`) counts the eigenvalues below it (Sylvester's law of inertia),
so each slice knows exactly how many eigenvalues it holds. Each slice is then
solved on its own, in a thread of its own (one per core), by block Lanczos in
shift-invert mode about its midpoint (:func:`lbcore.block_lanczos.interval_lanczos`):
``T = B^{1/2} (C − σB)⁻¹ B^{1/2}``, ``θ = 1 / (λ − σ)``; the slice is done when
as many converged Ritz values lie in it as the inertia counted, and interlacing
guarantees that they are all of its eigenvalues — none missed, none twice.

Why slices: a single shift below the band needs a Krylov basis of ~4k vectors
whose orthogonalisation (∝ n·(4k)²) and Rayleigh–Ritz steps (∝ (4k)³) dominate;
four slices of ~75 pairs need bases of ~320 each (∝ 4·n·320², a quarter of the
work), and they are independent, so both cores work with no synchronisation.
A slice's factorisation is indefinite, which CHOLMOD's Cholesky cannot do.

Eigenvectors of different slices are orthogonal to the accuracy of the pairs
(about ``tol`` relative to the eigenvalue gaps; ``ΦᵀBΦ = I`` to ~1e-11 with the
default ``tol``).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import mkl
from .block_lanczos import Products, interval_lanczos

__all__ = ["PAIRS_PER_SLICE", "SliceReport", "sliced_eigenpairs", "available"]

log = logging.getLogger(__name__)

PAIRS_PER_SLICE = 75
MKL_PRODUCTS = Products(mkl.at_b, mkl.sub_a_h, mkl.a_s)


def available() -> bool:
    """Whether spectrum slicing can run here (it needs MKL's PARDISO)."""
    return mkl.available()


@dataclass(frozen=True)
class SliceReport:
    """What the slicing did, for logs and benchmarks.

    Attributes
    ----------
    cuts : ndarray, shape (s + 1,)
        Slice boundaries ``t_0 < … < t_s``, mm⁻².
    counts : ndarray, shape (s + 1,)
        Eigenvalues below each cut (inertia).
    solves : ndarray, shape (s,)
        Linear solves (Krylov vectors) each slice needed.
    """

    cuts: np.ndarray
    counts: np.ndarray
    solves: np.ndarray


class _Pencil:
    """``C − tB`` for any ``t``, as the values of one fixed upper-triangular pattern."""

    def __init__(self, stiffness: sp.spmatrix, mass: np.ndarray) -> None:
        upper = sp.triu(sp.csr_matrix(stiffness), format="csr")
        upper.sum_duplicates()
        upper.sort_indices()
        n = upper.shape[0]
        starts = upper.indptr[:-1]
        if np.any(np.diff(upper.indptr) == 0) or np.any(upper.indices[starts] != np.arange(n)):
            raise ValueError("the stiffness matrix needs a stored diagonal")
        self.indptr, self.indices, self._data = upper.indptr, upper.indices, upper.data
        self._diag, self._mass = starts, np.asarray(mass, dtype=float)
        self.ordering: np.ndarray | None = None

    def values(self, t: float) -> np.ndarray:
        data = self._data.copy()
        data[self._diag] -= t * self._mass
        return data

    def factor(self, t: float) -> mkl.SymmetricFactor:
        f = mkl.SymmetricFactor.from_upper(self.indptr, self.indices, self.values(t),
                                           self.ordering)
        if self.ordering is None:
            self.ordering = f.ordering
        return f


def _count(pencil: _Pencil, factor: mkl.SymmetricFactor, t: float, spacing: float
           ) -> tuple[float, int]:
    """Eigenvalues below ``t`` (moved by a millionth of the spacing if ``t`` is on one)."""
    for _ in range(4):
        factor.refactor_upper(pencil.values(t))
        if factor.perturbed == 0:
            return t, factor.negative
        t += 1e-6 * spacing
    raise RuntimeError(f"every cut near {t:.6g} falls on an eigenvalue")


def _cuts(pencil: _Pencil, k: int, area: float, slices: int | None
          ) -> tuple[np.ndarray, np.ndarray]:
    """Slice boundaries and the eigenvalue counts below them; the last count is ≥ k."""
    # Weyl's law for a surface: N(λ) ≈ area · λ / 4π.
    upper = 4.0 * np.pi * k / area
    spacing = upper / k
    factor = pencil.factor(upper)
    counted = factor.negative
    slack = max(2, k // 50)
    for _ in range(30):
        if k <= counted <= k + slack and factor.perturbed == 0:
            break
        upper *= (k + 0.5 * slack) / max(counted, 0.5 * k)
        upper, counted = _count(pencil, factor, upper, spacing)
    else:
        raise RuntimeError(f"no cut found with {k} to {k + slack} eigenvalues below it")
    s = slices or max(1, min(int(round(k / PAIRS_PER_SLICE)), k // 8))
    cuts = np.concatenate([[-1.0 / area], upper * np.arange(1, s + 1) / s])
    counts = np.zeros(s + 1, dtype=int)  # C is positive semidefinite: none below -1/area
    for i in range(1, s):
        cuts[i], counts[i] = _count(pencil, factor, cuts[i], spacing)
    counts[s] = counted
    return cuts, counts


def _solve_slice(pencil: _Pencil, root: np.ndarray, lo: float, hi: float, count: int,
                 known: np.ndarray | None, block: int, tol: float, seed: int
                 ) -> tuple[np.ndarray, np.ndarray, int]:
    """The ``count`` eigenpairs with ``lo ≤ λ < hi``: (λ ascending, φ (n, count), solves)."""
    last: RuntimeError | None = None
    for attempt, where in enumerate((0.5, 0.4)):  # a shift on an eigenvalue: move it
        sigma = lo + where * (hi - lo)
        factor = pencil.factor(sigma)

        def apply(y: np.ndarray, factor: mkl.SymmetricFactor = factor) -> np.ndarray:
            return root * factor.solve(root * y)

        def inside(theta: np.ndarray, sigma: float = sigma) -> np.ndarray:
            lam = sigma + 1.0 / np.where(theta == 0, np.inf, theta)
            return (lam >= lo) & (lam < hi)

        deflate = None
        if known is not None:
            deflate = (np.array([1.0 / (0.0 - sigma)]), known)
        try:
            theta, y, solves = interval_lanczos(apply, len(root), inside, count, block, tol,
                                                seed=seed + attempt, known=deflate,
                                                products=MKL_PRODUCTS)
        except RuntimeError as exc:
            log.warning("slice [%.4g, %.4g): %s; shifting", lo, hi, exc)
            last = exc
            continue
        lam = sigma + 1.0 / theta
        order = np.argsort(lam)
        return lam[order], y[:, order] / root, solves
    assert last is not None
    raise last


def _workers(requested: int | None) -> int:
    if requested:
        return int(requested)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def sliced_eigenpairs(
    stiffness: sp.spmatrix,
    mass: np.ndarray,
    k: int,
    neumann: bool,
    *,
    seed: int = 0,
    slices: int | None = None,
    block: int = 8,
    tol: float = 1e-11,
    workers: int | None = None,
    progress: Callable[[np.ndarray, np.ndarray], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, SliceReport]:
    """The ``k`` smallest eigenpairs of ``C φ = λ B φ`` by spectrum slicing.

    Parameters
    ----------
    stiffness : scipy.sparse matrix, shape (n, n)
        ``C``, symmetric positive semidefinite, every diagonal entry stored.
    mass : ndarray, shape (n,)
        Diagonal of ``B`` (lumped masses, mm²), all positive.
    k : int
        Eigenpairs wanted, ``1 <= k < n``.
    neumann : bool
        Whether the constant is the null vector of ``C`` (deflated exactly).
    seed : int
        Seeds the start blocks.
    slices : int, optional
        Number of slices (default ``k / PAIRS_PER_SLICE``, rounded).
    block : int
        Block size of each slice's Lanczos.
    tol : float
        Convergence tolerance on ``‖T y − θ y‖ / |θ|``.
    workers : int, optional
        Threads (default: the cores this process may use).
    progress : callable, optional
        ``progress(values, vectors)`` with the pairs of the lowest slices as soon
        as they are done, in order (called on the calling thread).

    Returns
    -------
    values : ndarray, shape (k,)
        Ascending eigenvalues, mm⁻².
    vectors : ndarray, shape (n, k)
        B-orthonormal eigenvectors.
    report : SliceReport

    Raises
    ------
    RuntimeError
        If a slice cannot be solved (its shift moved once), or MKL is missing.
    """
    from threadpoolctl import threadpool_limits

    mass = np.asarray(mass, dtype=float)
    n = len(mass)
    area = float(mass.sum())
    root = np.sqrt(mass)[:, None]
    pencil = _Pencil(stiffness, mass)
    cuts, counts = _cuts(pencil, int(k), area, slices)
    s = len(cuts) - 1
    known = root / np.sqrt(area) if neumann else None
    threads = max(1, min(_workers(workers), s))
    log.debug("slicing: cuts %s, counts %s, %d threads", np.round(cuts, 4), counts, threads)
    values, vectors, solves = [], [], []
    # One BLAS thread per slice thread: each core runs one slice.
    with threadpool_limits(1 if threads > 1 else None, user_api="blas"), \
            ThreadPoolExecutor(threads, thread_name_prefix="lbcore-slice") as pool:
        futures = [
            pool.submit(_solve_slice, pencil, root, cuts[i], cuts[i + 1],
                        int(counts[i + 1] - counts[i]), known if i == 0 else None,
                        block, tol, seed + 7919 * i)
            for i in range(s) if counts[i + 1] > counts[i]
        ]
        try:
            for future in futures:
                lam, phi, used = future.result()
                values.append(lam)
                vectors.append(phi)
                solves.append(used)
                if progress is not None and len(values) < len(futures):
                    got = np.concatenate(values)
                    progress(got, np.hstack(vectors))
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    lam = np.concatenate(values)[:k]
    phi = np.hstack(vectors)[:, :k]
    if n and phi.shape[1] != k:
        raise RuntimeError(f"slicing found {phi.shape[1]} of {k} eigenpairs")
    return lam, phi, SliceReport(cuts, counts, np.array(solves))
