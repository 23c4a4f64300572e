"""Zernike polynomials in the OSA/ANSI convention (ANSI Z80.28), and fits of fields to them.

Convention
----------
- **Index.** The single index ``j = (n (n + 2) + m) / 2`` (OSA/ANSI, from 0): radial
  order ``n ≥ 0``, azimuthal frequency ``m`` with ``|m| ≤ n`` and ``n − |m|`` even.
  ``j = 0`` piston, 1 ``(1, −1)`` vertical tilt, 2 ``(1, 1)`` horizontal tilt,
  3 ``(2, −2)`` oblique astigmatism, 4 ``(2, 0)`` defocus, 5 ``(2, 2)`` astigmatism…
- **Angle.** ``θ`` from ``+x`` towards ``+y``; ``m > 0`` takes ``cos(m θ)``, ``m < 0``
  takes ``sin(|m| θ)``.
- **Normalisation.** Unit RMS over the unit disc:
  ``Z_n^m = N_n^m R_n^|m|(ρ) {cos, sin}(|m| θ)``, ``N_n^m = √(2 (n + 1) / (1 + δ_m0))``,
  so ``(1/π) ∫ Z_j Z_k dA = δ_jk`` and a coefficient is the RMS (µm) of its term.
- **Pupil.** ``ρ = r / r_pupil`` with ``r`` the distance from the pupil centre, mm.

The radial polynomials come from Kintner's three-term recurrence in ``n`` for
each ``m`` (stable to high order, unlike the factorial sum).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "CONVENTION",
    "nm_to_j",
    "j_to_nm",
    "modes_for_order",
    "radial",
    "zernike",
    "zernike_basis",
    "ZernikeFit",
    "fit_zernike",
    "truncation_residuals",
    "wavefront",
]

#: The convention in one line, printed with every table of coefficients.
CONVENTION = ("Zernike OSA/ANSI Z80.28: single index j = (n(n+2)+m)/2 from 0, unit RMS over "
              "the pupil, m>0 cos(m θ), m<0 sin(|m| θ), θ from +x towards +y, "
              "coefficients in µm")


def nm_to_j(n: int, m: int) -> int:
    """OSA/ANSI single index of ``(n, m)``.

    Raises
    ------
    ValueError
        Unless ``n ≥ 0``, ``|m| ≤ n`` and ``n − |m|`` is even.
    """
    n, m = int(n), int(m)
    if n < 0 or abs(m) > n or (n - abs(m)) % 2:
        raise ValueError(f"(n, m) = ({n}, {m}) is not a Zernike term: need n >= 0, |m| <= n "
                         "and n - |m| even")
    return (n * (n + 2) + m) // 2


def j_to_nm(j: int) -> tuple[int, int]:
    """``(n, m)`` of the OSA/ANSI single index ``j ≥ 0``.

    Raises
    ------
    ValueError
        For a negative or non-integer ``j``.
    """
    if int(j) != j or j < 0:
        raise ValueError(f"a Zernike index j must be an integer >= 0, got {j!r}")
    j = int(j)
    n = int(math.ceil((-3.0 + math.sqrt(9.0 + 8.0 * j)) / 2.0))
    # guard the float square root at the order boundaries
    while n * (n + 3) // 2 < j:
        n += 1
    while n > 0 and (n - 1) * (n + 2) // 2 >= j:
        n -= 1
    return n, 2 * j - n * (n + 2)


def modes_for_order(order: int) -> int:
    """Number of terms up to and including radial order ``order``: ``(o + 1)(o + 2) / 2``."""
    return (order + 1) * (order + 2) // 2


def radial(n: int, m: int, rho: np.ndarray) -> np.ndarray:
    """Radial polynomial ``R_n^|m|(ρ)`` (``R_n^m(1) = 1``), same shape as ``rho``.

    Notes
    -----
    Kintner's recurrence for fixed ``q = |m|``: ``R_q^q = ρ^q``,
    ``R_{q+2}^q = ((q + 2) ρ² − (q + 1)) ρ^q`` and for ``p ≥ q + 4``
    ``K1 R_p = (K2 ρ² + K3) R_{p−2} + K4 R_{p−4}`` with
    ``K1 = (p + q)(p − q)(p − 2) / 2``, ``K2 = 2 p (p − 1)(p − 2)``,
    ``K3 = −q² (p − 1) − p (p − 1)(p − 2)``, ``K4 = −p (p + q − 2)(p − q − 2) / 2``.
    """
    return _radials(n, abs(int(m)), np.asarray(rho, dtype=float))[n]


def _radials(n_max: int, q: int, rho: np.ndarray) -> dict[int, np.ndarray]:
    """``R_p^q`` for ``p = q, q + 2, …, n_max``."""
    out: dict[int, np.ndarray] = {}
    if n_max < q:
        return out
    rho2 = rho * rho
    out[q] = rho**q
    if q + 2 <= n_max:
        out[q + 2] = ((q + 2) * rho2 - (q + 1)) * out[q]
    for p in range(q + 4, n_max + 1, 2):
        k1 = (p + q) * (p - q) * (p - 2) / 2.0
        k2 = 2.0 * p * (p - 1) * (p - 2)
        k3 = -(q * q) * (p - 1) - p * (p - 1) * (p - 2)
        k4 = -p * (p + q - 2) * (p - q - 2) / 2.0
        out[p] = ((k2 * rho2 + k3) * out[p - 2] + k4 * out[p - 4]) / k1
    return out


def _norm(n: int, m: int) -> float:
    return math.sqrt(2.0 * (n + 1) / (1.0 + (m == 0)))


def zernike(n: int, m: int, rho: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """One unit-RMS Zernike term at polar points of the unit disc, shape of ``rho``."""
    nm_to_j(n, m)
    r = radial(n, m, rho) * _norm(n, m)
    if m > 0:
        return r * np.cos(m * np.asarray(theta))
    if m < 0:
        return r * np.sin(-m * np.asarray(theta))
    return r


def zernike_basis(x: np.ndarray, y: np.ndarray, n_modes: int, pupil_radius: float,
                  centre: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The first ``n_modes`` unit-RMS terms (``j = 0 … n_modes − 1``) at points.

    Parameters
    ----------
    x, y : ndarray, shape (p,)
        mm.
    n_modes : int
        ≥ 1.
    pupil_radius : float
        mm (> 0).
    centre : tuple of float
        Pupil centre, mm.

    Returns
    -------
    ndarray, shape (p, n_modes)
        Column ``j`` is ``Z_j``; points outside the pupil get the polynomials'
        continuation (a fit should use only points inside).

    Raises
    ------
    ValueError
        For ``n_modes < 1`` or a non-positive pupil radius.
    """
    if int(n_modes) < 1:
        raise ValueError(f"the number of Zernike terms must be >= 1, got {n_modes!r}")
    if not (math.isfinite(pupil_radius) and pupil_radius > 0):
        raise ValueError(f"the pupil radius must be a positive number of mm, got {pupil_radius!r}")
    dx = (np.asarray(x, dtype=float) - centre[0]) / pupil_radius
    dy = (np.asarray(y, dtype=float) - centre[1]) / pupil_radius
    rho = np.hypot(dx, dy)
    theta = np.arctan2(dy, dx)
    n_max = j_to_nm(int(n_modes) - 1)[0]
    out = np.empty((int(n_modes), len(rho)))  # a row a term: contiguous writes
    # cos(qθ), sin(qθ) by the angle-addition recurrence
    cos1, sin1 = np.cos(theta), np.sin(theta)
    cq, sq = np.ones_like(theta), np.zeros_like(theta)
    for q in range(n_max + 1):
        if q > 0:
            cq, sq = cq * cos1 - sq * sin1, sq * cos1 + cq * sin1
        rad = _radials(n_max, q, rho)
        for p, r in rad.items():
            for m, ang in ((q, cq), (-q, sq)) if q else ((0, None),):
                j = nm_to_j(p, m)
                if j < n_modes:
                    if ang is None:
                        np.multiply(r, _norm(p, m), out=out[j])
                    else:
                        np.multiply(r, ang, out=out[j])
                        out[j] *= _norm(p, m)
    return out.T


class ZernikeFit:
    """A least-squares Zernike fit of one field, with the errors of every truncation.

    Attributes
    ----------
    coefficients : ndarray, shape (n_modes,)
        ``c_j`` in the field's units (µm for a wavefront or an elevation in µm).
    pupil_radius : float
        mm.
    centre : tuple of float
        mm.
    rms_residual : float
        Weighted RMS of the residual with all terms, field units.
    """

    def __init__(self, coefficients: np.ndarray, pupil_radius: float,
                 centre: tuple[float, float], rms_residual: float) -> None:
        self.coefficients = coefficients
        self.pupil_radius = pupil_radius
        self.centre = centre
        self.rms_residual = rms_residual

    def evaluate(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The fitted field at points, shape (p,)."""
        basis = zernike_basis(x, y, len(self.coefficients), self.pupil_radius, self.centre)
        return basis @ self.coefficients

    def table(self) -> list[dict[str, float | int]]:
        """``[{"j", "n", "m", "um"}, …]``: the coefficients with their indices."""
        return [{"j": j, "n": j_to_nm(j)[0], "m": j_to_nm(j)[1], "um": float(c)}
                for j, c in enumerate(self.coefficients)]


def _weighted_qr(basis: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    sw = np.sqrt(weights / weights.sum())
    q, r = np.linalg.qr(basis * sw[:, None])
    return q, r, sw


def fit_zernike(
    x: np.ndarray,
    y: np.ndarray,
    values: np.ndarray,
    n_modes: int,
    pupil_radius: float,
    weights: np.ndarray | None = None,
    centre: tuple[float, float] = (0.0, 0.0),
) -> ZernikeFit:
    """Weighted least-squares fit of a field to the first ``n_modes`` Zernike terms.

    Parameters
    ----------
    x, y : ndarray, shape (p,)
        Positions, mm.
    values : ndarray, shape (p,)
        The field (any unit; the coefficients come in the same unit).
    n_modes : int
        Terms ``j = 0 … n_modes − 1`` (``modes_for_order(o)`` for all of order ``o``).
    pupil_radius : float
        mm; points beyond it are left out of the fit.
    weights : ndarray, shape (p,), optional
        E.g. vertex areas, so that the fit minimises the area-weighted RMS.
    centre : tuple of float
        Pupil centre, mm.

    Returns
    -------
    ZernikeFit

    Raises
    ------
    ValueError
        With fewer points inside the pupil than terms, or non-finite values.
    """
    x, y, f = (np.asarray(a, dtype=float) for a in (x, y, values))
    w = np.ones(len(f)) if weights is None else np.asarray(weights, dtype=float)
    inside = np.hypot(x - centre[0], y - centre[1]) <= pupil_radius * (1 + 1e-12)
    if inside.sum() <= n_modes:
        raise ValueError(f"{int(inside.sum())} points inside the {pupil_radius:g} mm pupil "
                         f"cannot determine {n_modes} Zernike terms")
    if not np.isfinite(f[inside]).all():
        raise ValueError("the field has non-finite values inside the pupil")
    basis = zernike_basis(x[inside], y[inside], n_modes, pupil_radius, centre)
    q, r, sw = _weighted_qr(basis, w[inside])
    b = f[inside] * sw
    qb = q.T @ b
    coef = np.linalg.solve(r, qb) if np.all(np.abs(np.diag(r)) > 0) else \
        np.linalg.lstsq(basis * sw[:, None], b, rcond=None)[0]
    # the residual itself, not √(|b|² − |Qᵀb|²): that difference cancels to round-off of |b|²
    resid = float(np.linalg.norm(b - q @ qb))
    return ZernikeFit(coef, float(pupil_radius), (float(centre[0]), float(centre[1])), resid)


def truncation_residuals(x: np.ndarray, y: np.ndarray, values: np.ndarray, n_modes: int,
                         pupil_radius: float, weights: np.ndarray | None = None,
                         centre: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Residuals of the least-squares fits with ``1 … n_modes`` terms, shape (p, n_modes).

    Column ``n − 1`` is ``f − (fit with the first n terms)`` at every point (the
    fits are nested: one weighted QR gives them all). Points outside the pupil get NaN.
    """
    x, y, f = (np.asarray(a, dtype=float) for a in (x, y, values))
    w = np.ones(len(f)) if weights is None else np.asarray(weights, dtype=float)
    inside = np.hypot(x - centre[0], y - centre[1]) <= pupil_radius * (1 + 1e-12)
    basis = zernike_basis(x[inside], y[inside], n_modes, pupil_radius, centre)
    q, _, sw = _weighted_qr(basis, w[inside])
    qb = q.T @ (f[inside] * sw)
    partial = np.cumsum(q * qb[None, :], axis=1) / sw[:, None]
    out = np.full((len(f), n_modes), np.nan)
    out[inside] = f[inside, None] - partial
    return out


def wavefront(coefficients: dict[int, float] | np.ndarray, x: np.ndarray, y: np.ndarray,
              pupil_radius: float) -> np.ndarray:
    """``W(x, y) = Σ c_j Z_j(x / r_p, y / r_p)`` at points, shape (p,), in the coefficients' unit.

    Parameters
    ----------
    coefficients : dict of int to float, or ndarray
        ``{j: c_j}`` or an array indexed by ``j``.
    x, y : ndarray, shape (p,)
        mm.
    pupil_radius : float
        mm.
    """
    if isinstance(coefficients, dict):
        n = max(coefficients) + 1 if coefficients else 1
        c = np.zeros(n)
        for j, value in coefficients.items():
            c[int(j)] = value
    else:
        c = np.asarray(coefficients, dtype=float)
    return zernike_basis(x, y, len(c), pupil_radius) @ c
