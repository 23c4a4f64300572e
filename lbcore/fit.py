"""Least-squares fits of base shapes to surface points.

The best-fit sphere (BFS) of clinical elevation maps: "float" (radius and centre
free, the algebraic fit refined geometrically) or with a fixed radius.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = ["SphereFit", "fit_sphere", "gauss_newton"]


def gauss_newton(fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x0: np.ndarray,
                 max_iter: int = 50, rtol: float = 1e-13) -> np.ndarray | None:
    """Gauss–Newton on a small-residual least-squares problem; ``None`` if it stalls.

    Parameters
    ----------
    fun : callable
        ``x -> (residuals (m,), jacobian (m, p))``.
    x0 : ndarray, shape (p,)
        Start (close to the solution: an algebraic fit).
    max_iter : int
    rtol : float
        Stop when every step is below ``rtol × (1 + |x|)``.

    Returns
    -------
    ndarray, shape (p,) or None
        The minimiser, or ``None`` when a step does not lower the cost (the caller
        then falls back to a damped method).
    """
    x = np.asarray(x0, dtype=float).copy()
    r, j = fun(x)
    cost = float(np.einsum("i,i->", r, r))
    for _ in range(max_iter):
        # Normal equations with the columns scaled to unit length, summed by einsum:
        # a threaded BLAS spins on these thin products when the cores are busy.
        scale = np.sqrt(np.einsum("ij,ij->j", j, j))
        scale[scale == 0] = 1.0
        js = j / scale
        step = np.linalg.solve(np.einsum("ij,ik->jk", js, js), -np.einsum("ij,i->j", js, r))
        step /= scale
        x_new = x + step
        r_new, j_new = fun(x_new)
        cost_new = float(np.einsum("i,i->", r_new, r_new))
        if not np.isfinite(cost_new) or cost_new > cost * (1 + 1e-12) + 1e-300:
            return None
        x, r, j, cost = x_new, r_new, j_new, cost_new
        if np.all(np.abs(step) <= rtol * (1.0 + np.abs(x))):
            return x
    return None


@dataclass(frozen=True)
class SphereFit:
    """A sphere fitted to points.

    Attributes
    ----------
    centre : ndarray, shape (3,)
        Centre, mm.
    radius : float
        Radius, mm.
    rms : float
        RMS of the signed distances of the points to the sphere, mm.
    n_points : int
        Points used.
    facing : float
        +1 if the fitted points lie on the sphere's ``+z`` cap, −1 on its ``−z`` cap
        (a sag map, z growing away from the apex).
    """

    centre: np.ndarray
    radius: float
    rms: float
    n_points: int
    facing: float = 1.0

    def elevation(self, points: np.ndarray) -> np.ndarray:
        """Height of points in front of the sphere along the z axis, mm, shape (n,).

        "Elevation relative to the BFS" as topographers show it: positive where the
        surface lies in front of the sphere, i.e. on the side of the sphere's cap that
        faces away from its centre (towards ``−z`` for a sag map, whose centre of
        curvature lies at ``+z``; towards ``+z`` for a cap whose centre lies below it).
        Points outside the sphere's silhouette get NaN.
        """
        p = np.asarray(points, dtype=float)
        dx = p[:, 0] - self.centre[0]
        dy = p[:, 1] - self.centre[1]
        inside = self.radius**2 - dx * dx - dy * dy
        out = np.full(len(p), np.nan)
        ok = inside >= 0
        cap = self.centre[2] + self.facing * np.sqrt(inside[ok])
        out[ok] = self.facing * (p[ok, 2] - cap)
        return out


def fit_sphere(points: np.ndarray, radius: float | None = None,
               weights: np.ndarray | None = None) -> SphereFit:
    """Best-fit sphere of points, minimising the RMS distance to the sphere.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        mm; at least 4 (3 with a fixed radius) not on one plane.
    radius : float, optional
        A fixed radius, mm (only the centre is fitted); the radius is free if not given.
    weights : ndarray, shape (n,), optional
        Non-negative weights of the points (e.g. vertex areas).

    Returns
    -------
    SphereFit

    Raises
    ------
    ValueError
        With too few or non-finite points, or a non-positive radius.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {p.shape}")
    need = 3 if radius is not None else 4
    if len(p) < need or not np.isfinite(p).all():
        raise ValueError(f"a sphere fit needs at least {need} finite points, got {len(p)}")
    if radius is not None and not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"the fixed radius must be a positive number of mm, got {radius!r}")
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=float)
    sw = np.sqrt(w / w.sum())
    origin = np.average(p, axis=0, weights=w)
    q = p - origin  # fit in a centred frame: keeps the precision of far-off coordinates
    # Algebraic start: |q|² = 2 c·q + d, linear in (c, d).
    a = np.column_stack([2 * q, np.ones(len(q))]) * sw[:, None]
    b = np.einsum("ij,ij->i", q, q) * sw
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c0 = sol[:3]
    r0 = float(np.sqrt(max(sol[3] + c0 @ c0, 1e-300)))
    if radius is not None:
        # start on the normal side of the points, at the fixed radius
        direction = c0 / (np.linalg.norm(c0) or 1.0)
        c0 = direction * np.sqrt(max(radius**2 - np.mean(np.einsum("ij,ij->i", q, q)), 0.0))

        def res(c: np.ndarray) -> np.ndarray:
            return (np.linalg.norm(q - c, axis=1) - radius) * sw

        def jac(c: np.ndarray) -> np.ndarray:
            d = q - c
            return -d / np.linalg.norm(d, axis=1)[:, None] * sw[:, None]

        x = gauss_newton(lambda c: (res(c), jac(c)), c0)
        if x is None:
            x = least_squares(res, c0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15,
                              gtol=1e-15).x
        centre, r = x, float(radius)
    else:
        def res(x: np.ndarray) -> np.ndarray:
            return (np.linalg.norm(q - x[:3], axis=1) - x[3]) * sw

        def jac(x: np.ndarray) -> np.ndarray:
            d = q - x[:3]
            out = np.empty((len(q), 4))
            out[:, :3] = -d / np.linalg.norm(d, axis=1)[:, None]
            out[:, 3] = -1.0
            return out * sw[:, None]

        x = gauss_newton(lambda x: (res(x), jac(x)), np.r_[c0, r0])
        if x is None:
            x = least_squares(res, np.r_[c0, r0], jac=jac, method="lm", xtol=1e-15,
                              ftol=1e-15, gtol=1e-15).x
        centre, r = x[:3], float(abs(x[3]))
    d = np.linalg.norm(q - centre, axis=1) - r
    rms = float(np.sqrt(np.sum(w * d * d) / w.sum()))
    facing = 1.0 if np.average(q[:, 2], weights=w) >= centre[2] else -1.0
    return SphereFit(centre + origin, r, rms, len(p), facing)
