"""Exact Laplace–Beltrami spectra of the two surfaces with closed forms.

They are the references the mesh and the FEM are measured against:

* the **flat disc** of radius ``R``: separation in polar coordinates gives
  ``J_m(√λ r) e^{±imφ}``; the Neumann eigenvalues are ``(j′_{m,n}/R)²`` (with
  ``λ = 0``, the constant) and the Dirichlet ones ``(j_{m,n}/R)²``, with
  ``j_{m,n}`` and ``j′_{m,n}`` the positive zeros of ``J_m`` and ``J_m′``;
* the **spherical cap** of sphere radius ``Rs`` over a disc of radius ``a``
  (polar angle ``0 ≤ θ ≤ θ0 = asin(a/Rs)``): the eigenfunctions are
  ``P_ν^{−m}(cos θ) e^{±imφ}`` with eigenvalue ``ν(ν+1)/Rs²``, where ``ν`` solves
  ``d/dθ P_ν^{−m}(cos θ) = 0`` at ``θ0`` (Neumann) or ``P_ν^{−m}(cos θ0) = 0``
  (Dirichlet).

Every ``m ≥ 1`` eigenvalue is double (``cos mφ`` and ``sin mφ``); the functions
here return the spectrum sorted, each eigenvalue repeated by its multiplicity.

The Ferrers function ``P_ν^{−m}`` of non-integer degree is computed here: the
hypergeometric series (DLMF 14.3.1)
``P_ν^{−m}(cos θ) = tan^m(θ/2) / m! · F(ν+1, −ν; m+1; sin²(θ/2))`` at two
degrees ``ν₀`` and ``ν₀ + 1`` low enough for the series to keep its accuracy, then
the three-term recurrence in the degree (DLMF 14.10.3) up to ``ν``, which is stable
upwards on ``−1 < x < 1`` because the two solutions oscillate alike. The
θ-derivative comes from DLMF 14.10.5. Summing the series directly at large ``ν``
would lose a factor ``exp(2ν sin(θ/2))`` in relative accuracy (10⁻⁴ at ``ν = 40``
on the 7.8 mm cap).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq
from scipy.special import jn_zeros, jnp_zeros

__all__ = [
    "ferrers_p",
    "cap_degrees",
    "cap_eigenvalues",
    "disc_eigenvalues",
    "BOUNDARY_CONDITIONS",
]

BOUNDARY_CONDITIONS = ("neumann", "dirichlet")

#: Degree step of the scan that brackets the roots in ν, in units of their spacing π/θ0.
_SCAN_STEP = 0.02

#: The series is summed up to degrees with 2ν sin(θ/2) of about this (its terms
#: grow to about exp(2ν sin(θ/2)) before they cancel), the recurrence goes on from there.
_SERIES_REACH = 4.0


def _check_boundary(boundary: str) -> None:
    if boundary not in BOUNDARY_CONDITIONS:
        raise ValueError(
            f"boundary must be one of {', '.join(BOUNDARY_CONDITIONS)}, got {boundary!r}"
        )


def _check_count(n: int) -> int:
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"the number of eigenvalues must be an integer >= 1, got {n!r}")
    return int(n)


def _series(nu: np.ndarray, m: int, theta: float) -> np.ndarray:
    """``P_ν^{−m}(cos θ)`` by the hypergeometric series, for small degrees ``ν``, (k,)."""
    s = math.sin(0.5 * theta) ** 2
    a = nu + 1.0
    b = -nu
    c = m + 1.0
    term = np.ones_like(nu)
    total = np.ones_like(nu)
    for k in range(2000):
        term = term * ((a + k) * (b + k) / ((c + k) * (k + 1.0)) * s)
        total = total + term
        if k % 8 == 7 and np.all(np.abs(term) <= 1e-17 * np.abs(total)):
            break
    return math.tan(0.5 * theta) ** m / math.factorial(m) * total


def ferrers_p(nu: float | np.ndarray, m: int, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """The Ferrers function ``P_ν^{−m}(cos θ)`` and its derivative in ``θ``.

    Parameters
    ----------
    nu : float or ndarray, shape (k,)
        Degrees, ``ν ≥ 0`` (not necessarily integer).
    m : int
        Azimuthal order, ``m ≥ 0``.
    theta : float
        Polar angle, radians, ``0 < θ < π``.

    Returns
    -------
    p : ndarray, shape (k,)
        ``P_ν^{−m}(cos θ)`` (dimensionless).
    dp : ndarray, shape (k,)
        ``d/dθ P_ν^{−m}(cos θ)``, rad⁻¹.

    Raises
    ------
    ValueError
        For a negative degree or order or an angle outside ``(0, π)``.

    Notes
    -----
    For integer degree ``n ≥ m``,
    ``P_n^{−m} = (n−m)!/(n+m)! · (1−x²)^{m/2} dᵐP_n/dxᵐ`` (no Condon–Shortley sign).
    """
    nu = np.atleast_1d(np.asarray(nu, dtype=float))
    if not isinstance(m, (int, np.integer)) or m < 0:
        raise ValueError(f"order m must be an integer >= 0, got {m!r}")
    if not 0.0 < theta < math.pi:
        raise ValueError(f"theta must lie in (0, pi) radians, got {theta!r}")
    if np.any(nu < 0) or not np.all(np.isfinite(nu)):
        raise ValueError("degrees nu must be finite and >= 0")
    mu = -float(m)
    x = math.cos(theta)
    # Start the recurrence where the series loses at most exp(4 + 4 sin(θ/2)) ≈ 10³.
    start = _SERIES_REACH / (2.0 * math.sin(0.5 * theta))
    steps = np.floor(np.maximum(nu - start, 0.0)).astype(np.int64)
    base = nu - steps
    pair = _series(np.concatenate([base, base + 1.0]), m, theta)
    seq = [pair[: len(nu)], pair[len(nu):]]  # P at ν₀, ν₀ + 1, ν₀ + 2, ...
    for j in range(int(steps.max(initial=0))):
        # (ν − μ + 1) P_{ν+1} = (2ν + 1) x P_ν − (ν + μ) P_{ν−1}, at ν = ν₀ + j + 1
        v = base + (j + 1.0)
        seq.append(((2.0 * v + 1.0) * x * seq[-1] - (v + mu) * seq[-2]) / (v - mu + 1.0))
    table = np.stack(seq, axis=1)
    rows = np.arange(len(nu))
    p = table[rows, steps]
    p_next = table[rows, steps + 1]
    # (1 − x²) dP/dx = (μ − ν − 1) P_{ν+1} + (ν + 1) x P_ν ; d/dθ = −sin θ d/dx
    dpdx_w = (mu - nu - 1.0) * p_next + (nu + 1.0) * x * p
    dp = -dpdx_w / math.sin(theta)
    return p, dp


def _roots_in_degree(m: int, theta0: float, boundary: str, nu_max: float) -> list[float]:
    """Degrees ``0 ≤ ν ≤ nu_max`` of the eigenfunctions of order ``m``, ascending."""
    which = 0 if boundary == "dirichlet" else 1

    def g(nu: float) -> float:
        p, dp = ferrers_p(nu, m, theta0)
        value = (p, dp)[which][0]
        if m == 0 and boundary == "neumann":
            # dP/dθ = −ν(ν+1)/2 sin θ F(ν+2, 1−ν; 2; ·): drop the root at ν = 0 (λ = 0)
            value /= max(nu * (nu + 1.0), 1e-300)
        return float(value)

    step = _SCAN_STEP * math.pi / theta0
    grid = np.arange(step, nu_max + step, step)
    p, dp = ferrers_p(grid, m, theta0)
    values = (p, dp)[which]
    if m == 0 and boundary == "neumann":
        values = values / (grid * (grid + 1.0))
    roots = [0.0] if (m == 0 and boundary == "neumann") else []
    sign = np.sign(values)
    for i in np.flatnonzero(sign[:-1] * sign[1:] < 0):
        roots.append(brentq(g, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-14))
    roots.extend(float(grid[i]) for i in np.flatnonzero(values == 0.0))
    return sorted(roots)


def cap_degrees(theta0: float, n: int, boundary: str = "neumann") -> list[tuple[float, int]]:
    """The degrees ``ν`` and orders ``m`` of a spherical cap's first eigenfunctions.

    Parameters
    ----------
    theta0 : float
        Polar angle of the cap's rim, radians, ``0 < θ0 ≤ π/2``.
    n : int
        Number of eigenvalues wanted (counted with multiplicity).
    boundary : {"neumann", "dirichlet"}

    Returns
    -------
    list of (float, int)
        ``(ν, m)`` sorted by ``ν``, each ``m ≥ 1`` listed twice; at least ``n`` long,
        and every degree below the ``n``-th is included.

    Raises
    ------
    ValueError
        For an angle out of range, a bad count or boundary condition.
    """
    _check_boundary(boundary)
    n = _check_count(n)
    if not 0.0 < theta0 <= 0.5 * math.pi:
        raise ValueError(f"theta0 must lie in (0, pi/2] radians, got {theta0!r}")
    nu_max = 4.0 * math.pi / theta0  # about the fourth root of each low order
    while True:
        found: list[tuple[float, int]] = []
        m = 0
        while True:
            roots = _roots_in_degree(m, theta0, boundary, nu_max)
            if not roots:
                break  # the first root grows with the order: none above either
            found.extend((r, m) for r in roots for _ in range(1 if m == 0 else 2))
            m += 1
        found.sort()
        if len(found) >= n and found[n - 1][0] < 0.9 * nu_max:
            return found
        nu_max *= 1.5


def cap_eigenvalues(sphere_radius: float, n: int, boundary: str = "neumann",
                    aperture: float = 5.0) -> np.ndarray:
    """The first Laplace–Beltrami eigenvalues of a spherical cap.

    Parameters
    ----------
    sphere_radius : float
        Radius of the sphere, mm, at least ``aperture``.
    n : int
        How many eigenvalues, counted with multiplicity.
    boundary : {"neumann", "dirichlet"}
    aperture : float
        Radius of the cap's rim circle (its projection on the plane), mm.

    Returns
    -------
    ndarray, shape (n,)
        Ascending eigenvalues ``ν(ν+1)/Rs²``, mm⁻²; the Neumann spectrum starts at 0.

    Raises
    ------
    ValueError
        For a sphere smaller than the aperture, a bad count or boundary condition.
    """
    if not (math.isfinite(sphere_radius) and math.isfinite(aperture)
            and 0 < aperture <= sphere_radius):
        raise ValueError(
            f"the sphere radius ({sphere_radius!r} mm) must be at least the aperture "
            f"({aperture!r} mm) and both positive"
        )
    theta0 = math.asin(aperture / sphere_radius)
    degrees = cap_degrees(theta0, n, boundary)[: _check_count(n)]
    nu = np.array([d for d, _ in degrees])
    return nu * (nu + 1.0) / sphere_radius**2


def disc_eigenvalues(radius: float, n: int, boundary: str = "neumann") -> np.ndarray:
    """The first Laplacian eigenvalues of a flat disc.

    Parameters
    ----------
    radius : float
        Disc radius, mm.
    n : int
        How many eigenvalues, counted with multiplicity.
    boundary : {"neumann", "dirichlet"}

    Returns
    -------
    ndarray, shape (n,)
        Ascending ``(j′_{m,k}/R)²`` (Neumann, starting with 0) or ``(j_{m,k}/R)²``
        (Dirichlet), mm⁻².

    Raises
    ------
    ValueError
        For a non-positive radius, a bad count or boundary condition.
    """
    _check_boundary(boundary)
    n = _check_count(n)
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a finite number > 0 mm, got {radius!r}")
    zeros = jnp_zeros if boundary == "neumann" else jn_zeros
    per_order = n  # enough zeros of each order: the k-th zero of any order exceeds k
    values = [0.0] if boundary == "neumann" else []
    # j_{m,1} > m, so orders beyond the largest zero kept so far cannot contribute
    m = 0
    bound = math.inf
    while m < bound:
        z = zeros(m, per_order)  # jnp_zeros(0, ·) leaves out the root at 0
        values.extend(float(v) for v in z for _ in range(1 if m == 0 else 2))
        values.sort()
        if len(values) >= n:
            bound = values[n - 1]
        m += 1
    out = np.array(values[:n])
    return (out / radius) ** 2
