"""Rusinkiewicz's per-face curvature tensors: what the paper's Matlab code computes.

The paper (§2.1) names Itzik Ben Shabat's ``CalcCurvature`` as the code it ran;
that code is S. Rusinkiewicz's estimator ("Estimating Curvatures and Their
Derivatives on Triangle Meshes", 3DPVT 2004), not the per-vertex fit of edge
normal curvatures that the paper's text describes (that one is ``edge`` in
:mod:`.estimators`). The steps, each vectorised over all faces:

1. Vertex normals with N. Max's weights ("Weights for computing vertex normals
   from facet normals", 1999): each face adds ``(e1 × e2) / (|e1|² |e2|²)``, the
   two edges leaving the vertex, which is exact for a vertex on a sphere.
2. In each face's orthonormal frame ``(t, b)`` the second fundamental form
   ``II = [[e, f], [f, g]]`` is fitted by least squares to the change of the
   vertex normals along the three edges, ``II · (Δp·t, Δp·b) = −(Δn·t, Δn·b)``:
   six equations in three unknowns.
3. Each face's tensor is carried to each of its corners: the face frame is
   rotated about ``n_face × n_vertex`` into the vertex's tangent plane and the
   tensor re-expressed in the vertex frame; the corners' tensors are averaged
   with weights the corners' mixed Voronoi areas (Meyer, Desbrun, Schröder and
   Barr 2003: the Voronoi area in a non-obtuse triangle; half the triangle's
   area at an obtuse corner and a quarter at the other two).
4. The eigenvalues of each vertex's tensor are its principal curvatures.

Sign: the normals follow the faces' orientation, and a surface bending towards
its normal has positive curvature (``dn = −II dp``), as for every estimator here.
"""

from __future__ import annotations

import numpy as np

from .estimators import CurvatureEstimate, _edges, _first_neighbour_direction, _tangent_frames

__all__ = ["max_vertex_normals", "mixed_corner_areas", "rusinkiewicz_curvature"]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _corner_sum(faces: np.ndarray, values: np.ndarray, n_vertices: int) -> np.ndarray:
    """Sum per-corner values into their vertices.

    ``values`` has shape (n_faces, 3) or (n_faces, 3, c); the result (n_vertices,)
    or (n_vertices, c).
    """
    idx = faces.ravel()
    if values.ndim == 2:
        return np.bincount(idx, weights=values.ravel(), minlength=n_vertices)
    flat = values.reshape(len(idx), -1)
    return np.stack([np.bincount(idx, weights=flat[:, c], minlength=n_vertices)
                     for c in range(flat.shape[1])], axis=1)


def max_vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Vertex normals by Max's weights, shape (n_vertices, 3), unit length.

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3), mm
    faces : ndarray, shape (n_faces, 3)
        Consistently oriented; the normals follow the orientation.

    Notes
    -----
    At corner ``i`` of a face with edges ``a = p_j − p_i`` and ``b = p_k − p_i``
    (``i, j, k`` in the face's order) the face adds ``(a × b) / (|a|² |b|²)``:
    its unit normal weighted by ``sin(angle) / (|a| |b|)``.
    """
    p = vertices[faces]  # (f, 3 corners, 3)
    a = np.roll(p, -1, axis=1) - p  # to the next corner
    b = np.roll(p, 1, axis=1) - p  # to the previous corner
    w = np.cross(a, b) / (_dot(a, a) * _dot(b, b))[..., None]
    return _unit(_corner_sum(faces, w, len(vertices)))


def mixed_corner_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each corner's share of its face's area (Meyer et al.'s mixed areas), mm².

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3), mm
    faces : ndarray, shape (n_faces, 3)

    Returns
    -------
    ndarray, shape (n_faces, 3)
        Corner ``c`` of face ``f``; each row sums to the face's area. In a
        non-obtuse triangle the corner's Voronoi area
        ``(|a|² cot γ_b + |b|² cot γ_a) / 8`` (``a, b`` the corner's edges, ``γ``
        the angles opposite them); in an obtuse one half the area at the obtuse
        corner and a quarter at each other corner.
    """
    p = vertices[faces]
    a = np.roll(p, -1, axis=1) - p  # corner -> next
    b = np.roll(p, 1, axis=1) - p  # corner -> previous
    area = 0.5 * np.linalg.norm(np.cross(a[:, 0], b[:, 0]), axis=1)  # (f,)
    cos_dot = _dot(a, b)  # |a||b| cos(angle at the corner), (f, 3)
    two_area = 2.0 * area[:, None]
    cot = cos_dot / two_area  # cot(angle at each corner)
    la2, lb2 = _dot(a, a), _dot(b, b)
    # edge a (to the next corner) is opposite the previous corner's angle, edge b the next's
    voronoi = (la2 * np.roll(cot, 1, axis=1) + lb2 * np.roll(cot, -1, axis=1)) / 8.0
    obtuse = cos_dot < 0.0
    any_obtuse = obtuse.any(axis=1, keepdims=True)
    quarter = np.broadcast_to(area[:, None] / 4.0, obtuse.shape)
    return np.where(any_obtuse, np.where(obtuse, 2.0 * quarter, quarter), voronoi)


def _rotate_frames(u: np.ndarray, v: np.ndarray, n_from: np.ndarray,
                   n_to: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotate tangents ``u, v`` of normal ``n_from`` about ``n_from × n_to`` onto ``n_to``.

    The smallest rotation taking ``n_from`` to ``n_to``; arrays of shape (..., 3).
    For opposite normals (no such rotation) the frame is flipped.
    """
    c = _dot(n_from, n_to)[..., None]
    perp = n_to - c * n_from
    with np.errstate(divide="ignore", invalid="ignore"):
        d = (n_from + n_to) / (1.0 + c)
    opposite = c <= -1.0
    ru = np.where(opposite, -u, u - d * _dot(perp, u)[..., None])
    rv = np.where(opposite, -v, v - d * _dot(perp, v)[..., None])
    return ru, rv


def rusinkiewicz_curvature(vertices: np.ndarray, faces: np.ndarray) -> CurvatureEstimate:
    """Per-face curvature tensors averaged at the vertices (Rusinkiewicz 2004).

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3), mm
    faces : ndarray, shape (n_faces, 3)
        Consistently oriented triangles.

    Returns
    -------
    CurvatureEstimate
        ``method == "rusinkiewicz"``; K in mm⁻², H, k1, k2 in mm⁻¹.

    Raises
    ------
    ValueError
        If a face is degenerate (zero area).

    Notes
    -----
    See the module docstring for the steps. In face ``f`` with unit normal
    ``m = normalise((p1 − p0) × (p2 − p0))``, ``t = normalise(p2 − p1)`` and
    ``b = m × t``, each edge ``Δp = p_j − p_i`` with ``(x, y) = (Δp·t, Δp·b)`` and
    the normal change ``Δn = n_j − n_i`` gives two equations
    ``e x + f y = −Δn·t`` and ``f x + g y = −Δn·b``, solved for ``(e, f, g)`` by
    least squares over the three edges. At a vertex with normal ``n`` and
    tangent frame ``(e1, e2)``, ``(t, b)`` rotated into its tangent plane as
    ``(t', b')`` and ``u = (e1·t', e1·b')``, ``w = (e2·t', e2·b')``, the tensor
    becomes ``[[uᵀII u, uᵀII w], [wᵀII u, wᵀII w]]``; the vertex's tensor is the
    corner-area-weighted mean of these over its faces.
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    n_vertices = len(vertices)
    p = vertices[faces]  # (f, 3, 3)
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    if not np.all(norm > 0):
        raise ValueError(f"{int(np.sum(~(norm > 0)))} degenerate face(s) (zero area)")
    m = cross / norm[:, None]
    normals = max_vertex_normals(vertices, faces)

    # 2. per-face second fundamental form, in the face frame (t, b)
    t = _unit(p[:, 2] - p[:, 1])
    b = np.cross(m, t)
    nrm = normals[faces]  # (f, 3, 3)
    dp = np.roll(p, -1, axis=1) - p  # the edges i -> i+1, (f, 3 edges, 3)
    dn = np.roll(nrm, -1, axis=1) - nrm
    x, y = _dot(dp, t[:, None]), _dot(dp, b[:, None])  # (f, 3)
    nt, nb = -_dot(dn, t[:, None]), -_dot(dn, b[:, None])
    xx, xy, yy = (x * x).sum(1), (x * y).sum(1), (y * y).sum(1)
    gram = np.zeros((len(faces), 3, 3))
    gram[:, 0, 0] = xx
    gram[:, 0, 1] = gram[:, 1, 0] = xy
    gram[:, 1, 1] = xx + yy
    gram[:, 1, 2] = gram[:, 2, 1] = xy
    gram[:, 2, 2] = yy
    rhs = np.stack([(nt * x).sum(1), (nt * y).sum(1) + (nb * x).sum(1), (nb * y).sum(1)],
                   axis=1)
    ef, ff, gf = np.linalg.solve(gram, rhs[..., None])[..., 0].T  # (f,) each

    # 3. into each corner's vertex frame, weighted by the corner's mixed area
    e1, e2 = _tangent_frames(normals, _first_neighbour_direction(vertices, faces, _edges(faces)))
    nv = normals[faces]  # (f, 3, 3)
    rt, rb = _rotate_frames(t[:, None], b[:, None], m[:, None], nv)  # (f, 3, 3)
    u1, v1 = _dot(e1[faces], rt), _dot(e1[faces], rb)
    u2, v2 = _dot(e2[faces], rt), _dot(e2[faces], rb)
    e_, f_, g_ = ef[:, None], ff[:, None], gf[:, None]
    t11 = e_ * u1 * u1 + 2 * f_ * u1 * v1 + g_ * v1 * v1
    t12 = e_ * u1 * u2 + f_ * (u1 * v2 + u2 * v1) + g_ * v1 * v2
    t22 = e_ * u2 * u2 + 2 * f_ * u2 * v2 + g_ * v2 * v2
    weight = mixed_corner_areas(vertices, faces)
    total = _corner_sum(faces, weight, n_vertices)
    sums = _corner_sum(faces, np.stack([t11, t12, t22], axis=2) * weight[..., None], n_vertices)
    with np.errstate(invalid="ignore", divide="ignore"):
        a11, a12, a22 = (sums / total[:, None]).T  # NaN at a vertex in no face

    # 4. principal curvatures
    h = 0.5 * (a11 + a22)
    k = a11 * a22 - a12 * a12
    disc = np.hypot(0.5 * (a11 - a22), a12)
    return CurvatureEstimate(k, h, h + disc, h - disc, "rusinkiewicz")
