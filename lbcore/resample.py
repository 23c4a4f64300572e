"""From what a reader found in a file to a :class:`~lbcore.surface.Surface` on the model's lattice.

A reader returns one of three kinds of raw data:

- :class:`GridData`: fields sampled on a rectangular grid (topographer exports, elevation
  matrices), NaN where a point is missing;
- :class:`PointData`: scattered ``(x, y)`` samples of the fields (point clouds);
- :class:`FunctionData`: fields given as functions of ``(x, y)`` (e.g. a Zernike wavefront),
  evaluated exactly at the lattice points.

:func:`to_surface` resamples any of them onto the lattice of :func:`lbcore.mesh.disk_mesh`
over a disc of radius ``aperture`` centred on the apex (or a given centre): on grids an
interpolating spline (``scipy.interpolate.RectBivariateSpline``), biquintic (C⁴) for the
elevation, whose curvature is estimated, bicubic (C²) for the other fields; on
scattered points a moving least-squares cubic with a compactly supported C² (Wendland)
weight of fixed radius (four median neighbour spacings), C² too and insensitive to the
sliver triangles a Delaunay-based interpolant (Clough–Tocher) meets on scattered samples.
By default the aperture is the largest centred disc in which every field is complete.

Frames: ``x, y`` as the file gives them (mm); the returned surface's vertices keep that frame
(lattice + centre), and its ``xy`` are the lattice offsets from the centre, so
``Surface.radius_mask`` measures radii from the centre.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.interpolate import RectBivariateSpline
from scipy.spatial import ConvexHull, QhullError, cKDTree

from .mesh import disk_mesh
from .surface import Surface

__all__ = [
    "GridData",
    "PointData",
    "FunctionData",
    "RawData",
    "to_surface",
    "find_apex",
    "complete_radius",
    "ELEVATION",
    "moving_least_squares",
]

log = logging.getLogger(__name__)

#: The field every raw input carries: the elevation (sag), mm.
ELEVATION = "elevation"

#: Nodes of margin the crop box keeps around the disc for the spline.
_MARGIN = 4


@dataclass(frozen=True)
class GridData:
    """Fields sampled on a rectangular grid.

    Attributes
    ----------
    x : ndarray, shape (nx,)
        Strictly increasing column positions, mm.
    y : ndarray, shape (ny,)
        Strictly increasing row positions, mm.
    fields : dict of str to ndarray, shape (ny, nx)
        ``elevation`` (mm) always, others optional (``thickness`` mm, ...); NaN = missing.
    meta : dict
        JSON-safe facts about the source (never patient identity).
    apex : tuple of float or None
        Where the source puts the apex, mm (e.g. an export's origin); found by a fit if None.
    """

    x: np.ndarray
    y: np.ndarray
    fields: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    apex: tuple[float, float] | None = None


@dataclass(frozen=True)
class PointData:
    """Scattered samples.

    Attributes
    ----------
    xy : ndarray, shape (n, 2)
        Positions, mm (distinct).
    fields : dict of str to ndarray, shape (n,)
        ``elevation`` (mm) always; NaN = missing.
    meta : dict
    apex : tuple of float or None
    """

    xy: np.ndarray
    fields: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    apex: tuple[float, float] | None = None


@dataclass(frozen=True)
class FunctionData:
    """Fields given as functions, valid on a disc.

    Attributes
    ----------
    fields : dict of str to callable
        ``f(x, y) -> ndarray`` for arrays of shape (n,), mm; ``elevation`` always.
    radius : float
        The functions are defined for ``hypot(x - cx, y - cy) <= radius``, mm.
    centre : tuple of float
        Centre of that disc, mm.
    meta : dict
    """

    fields: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]]
    radius: float
    centre: tuple[float, float] = (0.0, 0.0)
    meta: dict = field(default_factory=dict)


RawData = GridData | PointData | FunctionData


def find_apex(xy: np.ndarray, z: np.ndarray, hint: tuple[float, float] | None = None,
              radius: tuple[float, ...] = (1.5, 0.4)) -> tuple[float, float]:
    """The stationary point of the quadric that best fits the elevation near the centre.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Sample positions, mm.
    z : ndarray, shape (n,)
        Finite elevations, mm.
    hint : tuple of float, optional
        Where to start looking (default: the centroid of the samples).
    radius : tuple of float
        Radii of the neighbourhoods fitted in turn, mm: a wide one to find the extremum,
        then a narrow one about it (less pulled by features nearby).

    Returns
    -------
    tuple of float
        The apex ``(x, y)``, mm; the start point where the quadric has no extremum nearby
        (a flat or saddle-shaped surface).
    """
    start = np.asarray(hint if hint is not None else xy.mean(axis=0), dtype=float)
    centre = start.copy()
    for rad in (r for r in radius for _ in range(2)):
        d = xy - centre
        near = np.einsum("ij,ij->i", d, d) < rad**2
        if near.sum() < 12:
            return float(start[0]), float(start[1])
        u, v = d[near, 0], d[near, 1]
        a = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
        c, *_ = np.linalg.lstsq(a, z[near], rcond=None)
        hess = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
        if np.linalg.det(hess) <= 1e-12 * max(1.0, np.abs(hess).max()) ** 2:
            return float(start[0]), float(start[1])
        step = np.linalg.solve(hess, -c[1:3])
        if np.hypot(*step) > rad:
            return float(start[0]), float(start[1])
        centre = centre + step
    return float(centre[0]), float(centre[1])


def complete_radius(data: GridData | PointData, centre: tuple[float, float]) -> float:
    """Radius of the largest disc about ``centre`` in which every field is complete, mm.

    For a grid, the disc keeps one cell diagonal away from the nearest missing node (or the
    grid's edge), so every cell it touches has all four corners; for points, it lies inside
    the convex hull of the samples where every field is finite.
    """
    cx, cy = centre
    if isinstance(data, GridData):
        valid = np.ones((len(data.y), len(data.x)), dtype=bool)
        for values in data.fields.values():
            valid &= np.isfinite(values)
        hx = float(np.max(np.diff(data.x))) if len(data.x) > 1 else 0.0
        hy = float(np.max(np.diff(data.y))) if len(data.y) > 1 else 0.0
        xx, yy = np.meshgrid(data.x, data.y)
        r2 = (xx - cx) ** 2 + (yy - cy) ** 2
        edge = min(cx - data.x[0], data.x[-1] - cx, cy - data.y[0], data.y[-1] - cy)
        d = edge if valid.all() else min(edge, float(np.sqrt(r2[~valid].min())))
        return max(0.0, d - math.hypot(hx, hy))
    ok = np.ones(len(data.xy), dtype=bool)
    for values in data.fields.values():
        ok &= np.isfinite(values)
    pts = data.xy[ok]
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return 0.0
    # hull.equations: n·p + b <= 0 inside; the distance to each facet is -(n·c + b)
    dist = -(hull.equations[:, :2] @ np.array([cx, cy]) + hull.equations[:, 2])
    return max(0.0, float(dist.min()))


def moving_least_squares(xy: np.ndarray, values: np.ndarray, query: np.ndarray,
                         support: float | None = None, max_neighbours: int = 48) -> np.ndarray:
    """Moving least-squares cubic of scattered samples at query points.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Sample positions, mm.
    values : ndarray, shape (n,)
    query : ndarray, shape (m, 2)
    support : float, optional
        Radius of the Wendland weight ``(1 − d/s)⁴ (4 d/s + 1)``, mm; default four median
        nearest-neighbour spacings.
    max_neighbours : int
        Most samples used per query point (the nearest).

    Returns
    -------
    ndarray, shape (m,)
        NaN where fewer than 12 samples lie within the support.
    """
    tree = cKDTree(xy)
    if support is None:
        d, _ = tree.query(xy, k=2)
        support = 4.0 * float(np.median(d[:, 1]))
    dist, idx = tree.query(query, k=min(max_neighbours, len(xy)), distance_upper_bound=support)
    inside = np.isfinite(dist)
    idx = np.where(inside, idx, 0)
    t = np.where(inside, dist / support, 1.0)
    w = (1 - t) ** 4 * (4 * t + 1)
    u = (xy[idx, 0] - query[:, None, 0]) / support
    v = (xy[idx, 1] - query[:, None, 1]) / support
    # One contiguous (m, k) plane per monomial (1, u, v, u², uv, v², u³, u²v, uv², v³) and
    # the normal equations by einsum: writing into a trailing axis of 10 and a stacked
    # (10 × k) @ (k × 10) matmul took 0.9 s at 20,081 queries, this 0.15 s.
    basis = np.empty((10, *u.shape))
    basis[0] = 1.0
    basis[1] = u
    basis[2] = v
    np.multiply(u, u, out=basis[3])
    np.multiply(u, v, out=basis[4])
    np.multiply(v, v, out=basis[5])
    np.multiply(basis[3], u, out=basis[6])
    np.multiply(basis[3], v, out=basis[7])
    np.multiply(basis[5], u, out=basis[8])
    np.multiply(basis[5], v, out=basis[9])
    wb = basis * w
    normal = np.einsum("amk,bmk->mab", wb, basis, optimize=True)
    rhs = np.einsum("amk,mk->ma", wb, values[idx], optimize=True)
    enough = inside.sum(axis=1) >= 12
    normal[~enough] = np.eye(10)
    coef = np.linalg.solve(normal, rhs[..., None])[..., 0]
    out = coef[:, 0]
    out[~enough] = np.nan
    return out


def _fill(values: np.ndarray) -> np.ndarray:
    """Fill NaN nodes of a grid: three rings by quadratic extrapolation, the rest nearest.

    Each ring's node takes the mean of the quadratic (else linear) extrapolations along the
    grid's rows, columns and diagonals from the nodes already known, so the interpolating
    spline meets a smooth continuation beyond the data, not a step.
    """
    z = values.copy()
    valid = np.isfinite(z)
    if valid.all():
        return z
    directions = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]

    def shifted(a: np.ndarray, k: int, di: int, dj: int, fill: float | bool) -> np.ndarray:
        out = np.full_like(a, fill)
        ny, nx = a.shape
        si, sj = k * di, k * dj
        dst_i = slice(max(si, 0), ny + min(si, 0))
        src_i = slice(max(-si, 0), ny + min(-si, 0))
        dst_j = slice(max(sj, 0), nx + min(sj, 0))
        src_j = slice(max(-sj, 0), nx + min(-sj, 0))
        out[dst_i, dst_j] = a[src_i, src_j]
        return out

    for _ in range(3):
        total = np.zeros_like(z)
        count = np.zeros(z.shape)
        zz = np.where(valid, z, 0.0)
        for di, dj in directions:
            v1, v2, v3 = (shifted(zz, k, di, dj, 0.0) for k in (1, 2, 3))
            m1, m2, m3 = (shifted(valid, k, di, dj, False) for k in (1, 2, 3))
            quad = m1 & m2 & m3 & ~valid
            lin = m1 & m2 & ~m3 & ~valid
            total[quad] += (3 * v1 - 3 * v2 + v3)[quad]
            count[quad] += 1
            total[lin] += (2 * v1 - v2)[lin]
            count[lin] += 1
        new = count > 0
        if not new.any():
            break
        z[new] = total[new] / count[new]
        valid = valid | new
    if not valid.all():
        _, (ii, jj) = ndimage.distance_transform_edt(~valid, return_indices=True)
        z = z[ii, jj]
    return z


def _sample_grid(data: GridData, name: str, qx: np.ndarray, qy: np.ndarray,
                 box: tuple[slice, slice]) -> np.ndarray:
    rows, cols = box
    values = _fill(np.asarray(data.fields[name], dtype=float)[rows, cols])
    # The elevation, whose curvature is estimated, by a quintic where the box allows (6
    # samples a side): on a 0.1 mm device grid a cubic's own error in the second
    # derivatives (0.13 % of K on test A) is larger than the estimator's on a fine mesh
    # (0.05 %); a quintic's is not. The other fields are only shown and projected: a cubic,
    # which rings less at steep features (0.01 µm instead of 0.015 µm of thickness).
    quintic = name == ELEVATION
    ky = 5 if quintic and values.shape[0] >= 6 else 3
    kx = 5 if quintic and values.shape[1] >= 6 else 3
    spline = RectBivariateSpline(data.y[rows], data.x[cols], values, kx=kx, ky=ky, s=0)
    return spline.ev(qy, qx)


def to_surface(data: RawData, grid: int = 80, aperture: float | None = None,
               centre: tuple[float, float] | None = None) -> Surface:
    """Resample raw data onto the model's lattice over a centred disc.

    Parameters
    ----------
    data : GridData, PointData or FunctionData
    grid : int
        Lattice steps across the aperture radius (as for :func:`lbcore.mesh.disk_mesh`).
    aperture : float, optional
        Disc radius, mm; default the largest centred disc where every field is complete.
    centre : tuple of float, optional
        Disc centre, mm; default the apex (the source's, else the fitted one).

    Returns
    -------
    Surface
        Vertices (lattice + centre, elevation), the lattice's faces, fields ``elevation``
        and every other field read (e.g. ``thickness``), ``xy`` the offsets from the
        centre, and ``meta`` with ``centre_mm``, ``aperture_mm`` and the source's facts.

    Raises
    ------
    ValueError
        If the aperture is not positive or reaches beyond the data.
    """
    meta = dict(data.meta)
    if isinstance(data, FunctionData):
        c = centre if centre is not None else data.centre
        off = math.hypot(c[0] - data.centre[0], c[1] - data.centre[1])
        limit = data.radius - off
    else:
        if isinstance(data, GridData):
            xx, yy = np.meshgrid(data.x, data.y)
            z = np.asarray(data.fields[ELEVATION])
            ok = np.isfinite(z)
            pts, zs = np.column_stack([xx[ok], yy[ok]]), z[ok]
        else:
            ok = np.isfinite(data.fields[ELEVATION])
            pts, zs = data.xy[ok], data.fields[ELEVATION][ok]
        if len(zs) == 0:
            raise ValueError("no elevation values: every point is missing")
        if centre is not None:
            c = centre
        elif data.apex is not None:
            c = data.apex
        else:
            c = find_apex(pts, zs)
        limit = complete_radius(data, c)
    c = (float(c[0]), float(c[1]))
    if limit <= 0:
        raise ValueError(f"the data are not complete around the centre ({c[0]:.3g}, "
                         f"{c[1]:.3g}) mm: no disc fits")
    if aperture is None:
        radius = math.floor(limit * 100.0) / 100.0 if limit > 0.02 else limit
    else:
        if not (math.isfinite(aperture) and aperture > 0):
            raise ValueError(f"the aperture must be a positive number of mm, got {aperture!r}")
        if aperture > limit * (1 + 1e-9):
            raise ValueError(
                f"an aperture of {aperture:g} mm reaches beyond the data: they are complete "
                f"only within {limit:.3f} mm of the centre ({c[0]:.3g}, {c[1]:.3g}) mm"
            )
        radius = float(aperture)
    lattice, faces = disk_mesh(grid, radius)
    qx, qy = lattice[:, 0] + c[0], lattice[:, 1] + c[1]
    fields: dict[str, np.ndarray] = {}
    if isinstance(data, GridData):
        h = max(float(np.max(np.diff(data.x))), float(np.max(np.diff(data.y))))
        lo = np.searchsorted(data.x, c[0] - radius - _MARGIN * h, side="left")
        hi = np.searchsorted(data.x, c[0] + radius + _MARGIN * h, side="right")
        lo_y = np.searchsorted(data.y, c[1] - radius - _MARGIN * h, side="left")
        hi_y = np.searchsorted(data.y, c[1] + radius + _MARGIN * h, side="right")
        box = (slice(lo_y, hi_y), slice(lo, hi))
        for name in data.fields:
            fields[name] = _sample_grid(data, name, qx, qy, box)
    elif isinstance(data, PointData):
        for name, values in data.fields.items():
            ok = np.isfinite(values)
            fields[name] = moving_least_squares(data.xy[ok], np.asarray(values)[ok],
                                                np.column_stack([qx, qy]))
    else:
        for name, func in data.fields.items():
            fields[name] = np.asarray(func(qx, qy), dtype=float)
    for name, values in fields.items():
        if not np.isfinite(values).all():
            raise ValueError(f"the field {name!r} is not defined everywhere in the "
                             f"{radius:g} mm aperture")
    meta.update(centre_mm=[c[0], c[1]], aperture_mm=radius, grid=int(grid))
    vertices = np.column_stack([qx, qy, fields[ELEVATION]])
    log.info("resampled %s onto %d vertices over %.3g mm about (%.3g, %.3g)",
             type(data).__name__, len(qx), radius, c[0], c[1])
    return Surface(vertices, faces, fields, None, lattice, meta)

