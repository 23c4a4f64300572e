"""Least-squares fits of base shapes to surface points.

The best-fit sphere (BFS) of clinical elevation maps: "float" (radius and centre
free, the algebraic fit refined geometrically) or with a fixed radius; and the best-fit
rotationally symmetric conic (apex, apical radius and asphericity Q), on the z residuals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = ["SphereFit", "fit_sphere", "ConicFit", "fit_conic"]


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

        fit = least_squares(res, c0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        centre, r = fit.x, float(radius)
    else:
        def res(x: np.ndarray) -> np.ndarray:
            return (np.linalg.norm(q - x[:3], axis=1) - x[3]) * sw

        fit = least_squares(res, np.r_[c0, r0], method="lm", xtol=1e-15, ftol=1e-15,
                            gtol=1e-15)
        centre, r = fit.x[:3], float(abs(fit.x[3]))
    d = np.linalg.norm(q - centre, axis=1) - r
    rms = float(np.sqrt(np.sum(w * d * d) / w.sum()))
    facing = 1.0 if np.average(q[:, 2], weights=w) >= centre[2] else -1.0
    return SphereFit(centre + origin, r, rms, len(p), facing)


@dataclass(frozen=True)
class ConicFit:
    """A rotationally symmetric conic (sag along ``z``) fitted to points.

    ``z(x, y) = apex_z + sign · c r² / (1 + √(1 − (1 + Q) c² r²))``, ``c = 1 / radius``,
    ``r`` the distance from ``(apex_x, apex_y)``: the sphere for ``Q = 0``, a prolate
    ellipsoid for ``−1 < Q < 0`` (a cornea's ``Q ≈ −0.26``).

    Attributes
    ----------
    apex : ndarray, shape (3,)
        The vertex of the conic, mm.
    radius : float
        Apical radius of curvature, mm.
    asphericity : float
        ``Q`` (dimensionless).
    sign : float
        +1 if ``z`` grows away from the apex (a sag map), −1 if it falls.
    rms : float
        RMS (area-weighted if fitted so) of the points' ``z`` above the conic, mm.
    n_points : int
    """

    apex: np.ndarray
    radius: float
    asphericity: float
    sign: float
    rms: float
    n_points: int

    def height(self, points: np.ndarray) -> np.ndarray:
        """``z`` of the conic above each point's ``(x, y)``, mm, shape (n,); NaN past its rim."""
        p = np.asarray(points, dtype=float)
        return _conic_z(np.r_[self.apex, self.radius, self.asphericity], self.sign, p)


def _conic_z(x: np.ndarray, sign: float, p: np.ndarray) -> np.ndarray:
    r2 = (p[:, 0] - x[0]) ** 2 + (p[:, 1] - x[1]) ** 2
    c = 1.0 / x[3]
    root = 1.0 - (1.0 + x[4]) * c * c * r2
    with np.errstate(invalid="ignore"):
        return x[2] + sign * c * r2 / (1.0 + np.sqrt(root))


def fit_conic(points: np.ndarray, weights: np.ndarray | None = None) -> ConicFit:
    """Best-fit rotationally symmetric conic of points, minimising the RMS of ``z`` residuals.

    Starts from :func:`fit_sphere` (``Q = 0``); apex, radius and ``Q`` are free.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        mm; at least 5, a height field along ``z`` (a cap facing ``±z``).
    weights : ndarray, shape (n,), optional
        Non-negative weights (e.g. vertex areas).

    Returns
    -------
    ConicFit

    Raises
    ------
    ValueError
        With too few or non-finite points, or when no conic covers all the points.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 5 or not np.isfinite(p).all():
        raise ValueError(f"a conic fit needs at least 5 finite points of shape (n, 3), "
                         f"got {p.shape}")
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=float)
    sw = np.sqrt(w / w.sum())
    sphere = fit_sphere(p, weights=w)
    sign = -sphere.facing  # a cap facing −z (centre above) is a sag map: z grows outwards
    origin = np.average(p, axis=0, weights=w)
    q = p - origin
    c0 = sphere.centre - origin
    start = np.r_[c0[0], c0[1], c0[2] + sphere.facing * sphere.radius, sphere.radius, 0.0]
    r2max = float(np.max((q[:, 0] - start[0]) ** 2 + (q[:, 1] - start[1]) ** 2))

    def res(x: np.ndarray) -> np.ndarray:
        z = _conic_z(x, sign, q)
        # past the conic's rim: a residual that grows smoothly, leading the fit back inside
        return np.where(np.isfinite(z), z - q[:, 2], 1e3 * (1.0 + r2max)) * sw

    fit = least_squares(res, start, method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        max_nfev=2000)
    x = fit.x
    z = _conic_z(x, sign, q)
    if not np.all(np.isfinite(z)) or x[3] <= 0:
        raise ValueError("no conic covers all the points (is the surface a cap along z?)")
    d = q[:, 2] - z
    rms = float(np.sqrt(np.sum(w * d * d) / w.sum()))
    return ConicFit(x[:3] + origin, float(x[3]), float(x[4]), sign, rms, len(p))
