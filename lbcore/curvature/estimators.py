"""Gaussian and mean curvature estimated on a triangle mesh.

Three estimators of our own, all invariant to rigid motion and equivariant to
uniform scaling (the fits are made in frames carried by the mesh, and ``jet``
measures its weights in units of the mesh's own mean edge length), and
libigl's for comparison:

``edge``
    What the paper's *text* describes (§2.1): vertex normals as an
    area-weighted mean of the incident face normals, the normal curvature along
    every edge from Eq. (7), and a least-squares fit of the second fundamental
    form to them over the 1-ring; ``K = k1 k2`` and ``H = (k1 + k2) / 2``.
``rusinkiewicz``
    What the paper's *code* does (Ben Shabat's Matlab ``CalcCurvature``, which
    the paper names): Rusinkiewicz's per-face curvature tensors (2004), with
    Max's vertex normals and mixed Voronoi corner areas; in
    :mod:`lbcore.curvature.rusinkiewicz`.
``jet``
    A weighted least-squares fit of a bivariate polynomial (an osculating jet) of
    the height over the tangent plane, on the ``rings``-ring neighbourhood, with
    Gaussian weights; the frame is refined once from the fitted gradient. The
    curvatures are those of the fitted graph at the vertex. Larger rings average
    more noise, higher degrees follow fast changes (the bump) with less bias.
``igl``
    libigl's ``principal_curvature`` (quadric fitting on a k-ring), for comparison.

Sign convention: the normal follows the faces' orientation (towards +z for the
model meshes), and a surface that bends towards its normal has positive
curvature, so the undeformed cornea has ``H > 0`` and ``K > 0``. Eq. (7) of the
paper is written with ``p_i − p_j``; we use ``p_j − p_i`` to get that sign.
"""

from __future__ import annotations

import hashlib
import logging
import os
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..limits import check_curvature_options, check_mesh, max_rings
from ..mesh import edges_of
from ..native import stdout_to_stderr
from .monomials import EXPONENTS as _EXPONENTS
from .monomials import RIDGE as _RIDGE

__all__ = [
    "CurvatureEstimate",
    "ESTIMATORS",
    "DEFAULT_METHOD",
    "vertex_normals",
    "ring_neighbourhoods",
    "edge_curvature",
    "jet_curvature",
    "estimate_noise",
    "auto_rings",
    "igl_curvature",
    "estimate_curvature",
    "relative_rms",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CurvatureEstimate:
    """Per-vertex curvature, each array of shape (n_vertices,).

    Attributes
    ----------
    gaussian : mm⁻²
    mean : mm⁻¹
    k1, k2 : principal curvatures, mm⁻¹, ``k1 >= k2``.
    method : str
        The estimator that made it, with its options, e.g. ``"jet(rings=3, degree=4)"``.
    normals : ndarray, shape (n_vertices, 3), optional
        Unit normals of the fitted surface at the vertices (for ``jet``: of the
        fitted graph, more accurate than the mesh's area-weighted normals).
    tensor : ndarray, shape (n_vertices, 3, 3), optional
        The second fundamental form as a symmetric bilinear form on ℝ³, mm⁻¹:
        for a unit tangent ``t`` the normal curvature is ``tᵀ S t``; ``S n = 0``.
        Its trace is ``2 H`` and its non-zero eigenvalues are ``k1, k2``. Being
        frame free, it can be averaged over a zone and read along any direction.
        ``None`` for curvature loaded from files.
    """

    gaussian: np.ndarray
    mean: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    method: str
    normals: np.ndarray | None = None
    tensor: np.ndarray | None = None


def _from_gaussian_mean(k: np.ndarray, h: np.ndarray, method: str,
                        normals: np.ndarray | None = None,
                        tensor: np.ndarray | None = None) -> CurvatureEstimate:
    disc = np.sqrt(np.maximum(h * h - k, 0.0))
    return CurvatureEstimate(k, h, h + disc, h - disc, method, normals, tensor)


def _frame_tensor(e1: np.ndarray, e2: np.ndarray, b11: np.ndarray, b12: np.ndarray,
                  b22: np.ndarray) -> np.ndarray:
    """``b11 e1e1ᵀ + b12 (e1e2ᵀ + e2e1ᵀ) + b22 e2e2ᵀ``, shape (n, 3, 3), for orthonormal e1, e2."""
    out = b11[:, None, None] * (e1[:, :, None] * e1[:, None, :])
    out += b12[:, None, None] * (e1[:, :, None] * e2[:, None, :] + e2[:, :, None] * e1[:, None, :])
    out += b22[:, None, None] * (e2[:, :, None] * e2[:, None, :])
    return out


def _graph_tensor(derivs: np.ndarray, normals: np.ndarray, e1: np.ndarray,
                  e2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normal and second fundamental form of a fitted graph ``w(u, v)`` over a frame.

    ``derivs`` (n, 5) holds ``w_u, w_v, w_uu, w_uv, w_vv`` at ``u = v = 0`` in the frame
    ``(e1, e2, n)``. The graph's tangents are ``T_u = e1 + w_u n``, ``T_v = e2 + w_v n``,
    its normal ``(n − w_u e1 − w_v e2) / √g``, ``g = 1 + w_u² + w_v²``, and its second
    form in ``(u, v)`` is ``II = [[w_uu, w_uv], [w_uv, w_vv]] / √g``. On ℝ³ the form is
    ``T I⁻¹ II I⁻¹ Tᵀ`` with ``T = [T_u T_v]`` and ``I = TᵀT`` (any tangent ``t``
    has the coordinates ``I⁻¹ Tᵀ t``).

    Returns
    -------
    unit_normals : ndarray, shape (n, 3)
    tensor : ndarray, shape (n, 3, 3)
    """
    wu, wv, wuu, wuv, wvv = derivs.T
    g = 1.0 + wu * wu + wv * wv
    tu = e1 + wu[:, None] * normals
    tv = e2 + wv[:, None] * normals
    unit_n = (normals - wu[:, None] * e1 - wv[:, None] * e2) / np.sqrt(g)[:, None]
    # I⁻¹ = [[1 + wv², −wu wv], [−wu wv, 1 + wu²]] / g
    i11, i12, i22 = (1 + wv * wv) / g, -wu * wv / g, (1 + wu * wu) / g
    sg = np.sqrt(g)
    h11, h12, h22 = wuu / sg, wuv / sg, wvv / sg
    # A = I⁻¹ II, then M = A I⁻¹ (symmetric), S = T M Tᵀ
    a11 = i11 * h11 + i12 * h12
    a12 = i11 * h12 + i12 * h22
    a21 = i12 * h11 + i22 * h12
    a22 = i12 * h12 + i22 * h22
    m11 = a11 * i11 + a12 * i12
    m12 = a11 * i12 + a12 * i22
    m22 = a21 * i12 + a22 * i22
    return unit_n, _frame_tensor(tu, tv, m11, m12, m22)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, shape (n_vertices, 3), unit length.

    The weight of each incident face is its area (the un-normalised cross product).
    """
    p = vertices[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    count = len(vertices)
    corners = faces.T.ravel()  # each face's sum goes to its three corners
    n = np.stack([np.bincount(corners, weights=np.tile(fn[:, c], 3), minlength=count)
                  for c in range(3)], axis=1)
    return _unit(n)


def _tangent_frames(normals: np.ndarray, towards: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents ``e1, e2`` with ``(e1, e2, n)`` right-handed, each (n, 3).

    ``e1`` is the tangential part of ``towards`` (the direction to a chosen
    neighbour), so the frame is carried along by any rigid motion or scaling of
    the mesh and every fit made in it is exactly equivariant, even where the
    least-squares problem is nearly singular.
    """
    t = towards - np.einsum("ij,ij->i", towards, normals)[:, None] * normals
    e1 = _unit(t)
    e2 = np.cross(normals, e1)
    return e1, e2


# Topology only changes with the mesh, while a viewer session changes the geometry
# many times on one mesh: edges and ring neighbourhoods (0.2 s at 20,081 vertices)
# are kept for the last few face arrays, keyed by their content.
_TOPOLOGY: OrderedDict[tuple, np.ndarray] = OrderedDict()
_TOPOLOGY_SIZE = 6
_TOPOLOGY_LOCK = threading.Lock()


def _topology(faces: np.ndarray, what: str, make: Callable[[], np.ndarray],
              *extra: int) -> np.ndarray:
    """``make()`` for these faces, computed once (a read-only array)."""
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = (hashlib.blake2b(f.tobytes(), digest_size=16).digest(), f.shape, what, *extra)
    with _TOPOLOGY_LOCK:
        hit = _TOPOLOGY.get(key)
        if hit is not None:
            _TOPOLOGY.move_to_end(key)
            return hit
    value = make()
    value.setflags(write=False)
    with _TOPOLOGY_LOCK:
        _TOPOLOGY[key] = value
        while len(_TOPOLOGY) > _TOPOLOGY_SIZE:
            _TOPOLOGY.popitem(last=False)
    return value


def _edges(faces: np.ndarray) -> np.ndarray:
    """:func:`~lbcore.mesh.edges_of`, remembered for the last few meshes."""
    return _topology(faces, "edges", lambda: edges_of(faces))


def _neighbourhoods(faces: np.ndarray, n_vertices: int, rings: int) -> np.ndarray:
    """:func:`ring_neighbourhoods`, remembered for the last few meshes."""
    return _topology(faces, "rings",
                     lambda: ring_neighbourhoods(faces, n_vertices, rings, _edges(faces),
                                                 workers=_WORKERS),
                     n_vertices, rings)


#: Entries (vertices × neighbours) up to which the jet fits keep a table of their
#: neighbourhoods for the next surface on the same mesh (128 MB); beyond, each fit
#: finds its own. From a table the fits take two thirds of the time (0.36 against
#: 0.55 s at 45,225 vertices and 8 rings, one thread): the next geometry on the same
#: mesh gains that; 180,917 × 10 rings would need 480 MB.
_TABLE_BUDGET = 2**24


def _keeps_table(n_vertices: int, rings: int) -> bool:
    """Whether the ``rings``-ring table of a mesh this size is kept (see :data:`_TABLE_BUDGET`).

    A ``rings``-ring neighbourhood of the lattice holds ``3r² + 3r + 1`` vertices.
    """
    return n_vertices * (3 * rings * rings + 3 * rings + 1) <= _TABLE_BUDGET


def _first_neighbour_direction(vertices: np.ndarray, faces: np.ndarray,
                               edges: np.ndarray | None = None) -> np.ndarray:
    """``p_j − p_i`` for the lowest-numbered neighbour ``j`` of each vertex, (n, 3)."""
    e = edges_of(faces) if edges is None else edges
    n = len(vertices)
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    first = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(first, src, dst)
    return vertices[first] - vertices


def _mean_edge_length(vertices: np.ndarray, faces: np.ndarray,
                      edges: np.ndarray | None = None) -> float:
    e = edges_of(faces) if edges is None else edges
    return float(np.linalg.norm(vertices[e[:, 1]] - vertices[e[:, 0]], axis=1).mean())


def _adjacency(faces: np.ndarray, n_vertices: int,
               edges: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The vertex adjacency in CSR form, ``(indptr (n + 1,), indices (2 · n_edges,))``.

    Each edge in both of its rows, no self loops; remembered for the last few meshes
    (as one read-only array, ``indptr`` then ``indices``).
    """
    def make() -> np.ndarray:
        e = edges_of(faces) if edges is None else edges
        src = np.concatenate([e[:, 0], e[:, 1]])
        dst = np.concatenate([e[:, 1], e[:, 0]])
        order = np.argsort(src, kind="stable")
        indptr = np.zeros(n_vertices + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=n_vertices), out=indptr[1:])
        return np.concatenate([indptr, dst[order]]).astype(np.int64)

    both = _topology(faces, "adjacency", make, n_vertices)
    return both[:n_vertices + 1], both[n_vertices + 1:]


def ring_neighbourhoods(faces: np.ndarray, n_vertices: int, rings: int,
                        edges: np.ndarray | None = None, workers: int = 1) -> np.ndarray:
    """Vertices within ``rings`` edges of each vertex, padded with -1.

    Parameters
    ----------
    faces : ndarray, shape (n_faces, 3)
    n_vertices : int
    rings : int
        Topological radius (>= 1).
    edges : ndarray, shape (n_edges, 2), optional
        ``edges_of(faces)``, if already at hand.
    workers : int
        Threads to share the rows among.

    Returns
    -------
    ndarray, shape (n_vertices, m_max), int64
        Row ``i`` holds ``i`` itself and its neighbours in ascending order, then -1
        padding.

    Notes
    -----
    A breadth-first search from each vertex, compiled
    (:func:`lbcore.curvature.jet_kernel.ring_table`): the non-zero pattern of
    ``(I + adjacency)^rings``, row by row.
    """
    if rings < 1:
        raise ValueError(f"rings must be >= 1, got {rings}")
    from .jet_kernel import ring_table  # numba: imported (0.2 s) when first needed

    indptr, indices = _adjacency(faces, n_vertices, edges)
    return ring_table(indptr, indices, int(rings), workers=workers)


def edge_curvature(vertices: np.ndarray, faces: np.ndarray) -> CurvatureEstimate:
    """The estimator of the paper's text: edge normal curvatures fitted to a quadratic form.

    (The paper's Matlab code computes something else: :func:`rusinkiewicz_curvature
    <lbcore.curvature.rusinkiewicz.rusinkiewicz_curvature>`.)

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3)
    faces : ndarray, shape (n_faces, 3)

    Returns
    -------
    CurvatureEstimate

    Notes
    -----
    For each edge ``(i, j)`` the normal curvature at ``p_i`` towards ``p_j`` is
    ``κ = 2 n_i·(p_j − p_i) / |p_j − p_i|²`` (Eq. 7); its direction in the
    tangent plane is ``(cos θ, sin θ)``. The second fundamental form
    ``[[b11, b12], [b12, b22]]`` minimises
    ``Σ (b11 cos²θ + 2 b12 cos θ sin θ + b22 sin²θ − κ)²`` over the 1-ring.
    """
    n = len(vertices)
    normals = vertex_normals(vertices, faces)
    e1, e2 = _tangent_frames(normals, _first_neighbour_direction(vertices, faces))
    e = edges_of(faces)
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    d = vertices[dst] - vertices[src]
    ni = normals[src]
    dn = np.einsum("ij,ij->i", d, ni)
    kappa = 2.0 * dn / np.einsum("ij,ij->i", d, d)
    t = d - dn[:, None] * ni
    c = np.einsum("ij,ij->i", t, e1[src])
    s = np.einsum("ij,ij->i", t, e2[src])
    length = np.hypot(c, s)
    c, s = c / length, s / length
    rows = np.column_stack([c * c, 2 * c * s, s * s])
    gram = np.zeros((n, 3, 3))
    rhs = np.zeros((n, 3))
    np.add.at(gram, src, rows[:, :, None] * rows[:, None, :])
    np.add.at(rhs, src, rows * kappa[:, None])
    coef = np.einsum("nij,nj->ni", np.linalg.pinv(gram), rhs)
    b11, b12, b22 = coef.T
    k = b11 * b22 - b12**2
    h = 0.5 * (b11 + b22)
    return _from_gaussian_mean(k, h, "edge", normals, _frame_tensor(e1, e2, b11, b12, b22))


#: Threads for the jet fits (one a core, at most four).
_WORKERS = max(1, min(4, os.cpu_count() or 1))



def _monomials(u: np.ndarray, v: np.ndarray, degree: int) -> np.ndarray:
    """Columns ``u^a v^b`` for ``a + b <= degree``, ordered by total degree.

    Shape ``(p,) + u.shape`` with ``p = (degree + 1)(degree + 2) / 2``; row 0
    is 1, rows 1-2 are ``u, v`` and rows 3-5 are ``u², uv, v²``.
    """
    upow = [np.ones_like(u), u]
    vpow = [np.ones_like(v), v]
    for _ in range(2, degree + 1):
        upow.append(upow[-1] * u)
        vpow.append(vpow[-1] * v)
    p = (degree + 1) * (degree + 2) // 2
    out = np.empty((p,) + u.shape)
    row = 0
    for tot in range(degree + 1):
        for a in range(tot, -1, -1):
            np.multiply(upow[a], vpow[tot - a], out=out[row])
            row += 1
    return out


def _normal_equations(u: np.ndarray, v: np.ndarray, w: np.ndarray, weight: np.ndarray,
                      degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations of weighted height fits, from moments.

    ``u, v, w, weight`` have shape (b, m): b neighbourhoods of m points. Entry
    ``(p, q)`` of the Gram matrix of the monomials (ordered as in
    :func:`_monomials`) is the weighted moment ``Σ weight u^(a_p+a_q) v^(c_p+c_q)``,
    so all of them come from the (2·degree + 1)² moments — one small product per
    neighbourhood instead of one with (p × p) entries (45 distinct moments for a
    quartic, against 225 entries).

    Returns
    -------
    gram : ndarray, shape (b, p, p)
    rhs : ndarray, shape (b, p, 1)
    """
    b, m = u.shape
    q = 2 * degree + 1
    # Powers first in (q, b, m): each one product of two contiguous arrays (in (b, q, m)
    # each would be b short rows, 1.7× slower); the products read them as (b, q, m).
    wu = np.empty((q, b, m))  # weight · u^a
    vp = np.empty((q, b, m))  # v^c
    wu[0] = weight
    vp[0] = 1.0
    for a in range(1, q):
        np.multiply(wu[a - 1], u, out=wu[a])
        np.multiply(vp[a - 1], v, out=vp[a])
    wu_b = wu.transpose(1, 0, 2)  # (b, q, m)
    vp_b = vp.transpose(1, 2, 0)  # (b, m, q)
    moments = wu_b @ vp_b  # (b, q, q): Σ weight u^a v^c
    height = (wu_b[:, :degree + 1] * w[:, None, :]) @ vp_b[:, :, :degree + 1]
    a, c = _EXPONENTS[degree]
    gram = moments[:, a[:, None] + a[None, :], c[:, None] + c[None, :]]
    return gram, height[:, a, c][:, :, None]


def _fit_jets(
    vertices: np.ndarray,
    faces: np.ndarray,
    rings: int,
    degree: int,
    width: float | None,
    chunk: int | None = None,
    at: np.ndarray | None = None,
    nbr: np.ndarray | None = None,
    edges: np.ndarray | None = None,
    compiled: bool = True,
    normals: np.ndarray | None = None,
    towards: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit height polynomials over ring neighbourhoods in each vertex's tangent frame.

    ``at`` picks the vertices to fit (default all, then ``n`` below is their
    number); ``nbr`` passes neighbourhoods already computed for ``rings``, ``edges``
    the mesh's edges; ``chunk`` vertices are fitted at a time (default: by the
    neighbourhood size). The weighted fits run in :mod:`lbcore.curvature.jet_kernel` unless
    ``compiled`` is False (numpy's batched version, the reference the kernel is
    tested against; the unweighted fits, which also give residuals, always do). Without
    ``nbr`` the fits use the remembered table of :func:`ring_neighbourhoods`, but for
    compiled fits whose table would exceed :data:`_TABLE_BUDGET`: those find each
    neighbourhood as they go (the same points in the same order as the table's, the
    same derivatives bit for bit). ``normals`` (:func:`vertex_normals`) and ``towards``
    (:func:`_first_neighbour_direction`) may be passed if already at hand.

    Returns
    -------
    derivs : ndarray, shape (n, 5)
        ``w_u, w_v, w_uu, w_uv, w_vv`` at the vertex (mm⁻¹ for the second ones).
    noise_var : ndarray, shape (n,)
        Residual variance per degree of freedom, mm² (unweighted fits only:
        ``width=None``; NaN where the fit has no spare degrees of freedom).
    counts : ndarray, shape (n,)
        Vertices in each neighbourhood.
    """
    if not 2 <= degree <= 5:
        raise ValueError(f"degree must be 2 to 5, got {degree}")
    if width is not None and not width > 0:
        raise ValueError(f"width must be > 0, got {width}")
    edges = _edges(faces) if edges is None else edges
    scale = rings * _mean_edge_length(vertices, faces, edges)
    compiled = compiled and width is not None
    # The compiled fits gather each neighbourhood themselves unless a table is given or
    # is worth keeping for the next surface on this mesh.
    gather = compiled and nbr is None and not _keeps_table(len(vertices), rings)
    if nbr is None and not gather:
        nbr = _neighbourhoods(faces, len(vertices), rings)
    at = np.arange(len(vertices)) if at is None else np.asarray(at)
    n = len(at)
    # Vertices fitted at a time: numpy's (9, chunk, m) temporaries stay in the cache
    # (chunks of 2,048 at 20,081 vertices took 1.3× as long, 45,225: 1.6×); the
    # kernel has none, its chunks only share the vertices among the threads.
    if compiled:
        from .jet_kernel import ring_jets, weighted_jets  # numba: imported (0.2 s) when needed

        chunk = int(chunk or max(256, -(-n // (8 * _WORKERS))))
    else:
        chunk = int(chunk or max(128, 32768 // nbr.shape[1]))
    counts = np.empty(n, dtype=np.int64)
    if gather:
        indptr, indices = _adjacency(faces, len(vertices), edges)
    normals = vertex_normals(vertices, faces) if normals is None else normals
    if towards is None:
        towards = _first_neighbour_direction(vertices, faces, edges)
    p_count = (degree + 1) * (degree + 2) // 2
    # Only the terms above degree 2 are damped: where a one-sided neighbourhood
    # on the rim cannot determine them, the fit falls back smoothly to a quadric.
    penalty = np.diag((np.arange(p_count) >= 6).astype(float))
    derivs = np.empty((n, 5))
    noise_var = np.full(n, np.nan)
    # Coordinates one array each: gathers and products on (b, m) arrays, no (b, m, 3).
    xyz = np.ascontiguousarray(vertices.T, dtype=float)

    def fit_compiled(start: int) -> None:
        sel = at[start:start + chunk]
        e1, e2 = _tangent_frames(normals[sel], towards[sel])
        sl = slice(start, start + len(sel))
        if gather:
            derivs[sl], counts[sl] = ring_jets(xyz, indptr, indices, rings, sel, normals, e1,
                                               e2, scale, width * scale, _EXPONENTS[degree],
                                               _RIDGE)
            return
        derivs[sl] = weighted_jets(xyz, nbr, sel, normals, e1, e2, scale, width * scale,
                                   _EXPONENTS[degree], _RIDGE)
        counts[sl] = np.count_nonzero(nbr[sel] >= 0, axis=1)

    def fit(start: int) -> None:
        sel = at[start:start + chunk]
        sl = slice(start, start + len(sel))
        idx = nbr[sel]
        valid = idx >= 0
        counts[sl] = valid.sum(axis=1)
        take = np.where(valid, idx, sel[:, None])  # padding: the vertex itself, d = 0
        d = [c[take] - c[sel][:, None] for c in xyz]
        if width is None:
            weight = valid.astype(float)
        else:
            r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            weight = np.exp(r2 * (-0.5 / (width * scale) ** 2))
            weight *= valid
        nrm = normals[sel]
        e1, e2 = _tangent_frames(nrm, towards[sel])

        def along(e: np.ndarray) -> np.ndarray:
            f = e / scale
            out = d[0] * f[:, 0, None]
            out += d[1] * f[:, 1, None]
            out += d[2] * f[:, 2, None]
            return out

        u, v, w = along(e1), along(e2), along(nrm)
        if width is None:  # the residuals need the monomials themselves
            basis = _monomials(u, v, degree).transpose(1, 0, 2)  # (b, p, m)
            wbasis = basis * weight[:, None, :]
            gram = wbasis @ basis.transpose(0, 2, 1)
            rhs = wbasis @ w[:, :, None]
        else:
            gram, rhs = _normal_equations(u, v, w, weight, degree)
        ridge = _RIDGE * np.trace(gram, axis1=1, axis2=2)[:, None, None] / p_count
        coef = np.linalg.solve(gram + ridge * penalty, rhs)[..., 0]
        derivs[sl, 0] = coef[:, 1]
        derivs[sl, 1] = coef[:, 2]
        derivs[sl, 2] = 2 * coef[:, 3] / scale
        derivs[sl, 3] = coef[:, 4] / scale
        derivs[sl, 4] = 2 * coef[:, 5] / scale
        if width is None:
            resid = (w - np.einsum("np,npm->nm", coef, basis)) * valid
            dof = valid.sum(axis=1) - p_count
            with np.errstate(invalid="ignore", divide="ignore"):
                noise_var[sl] = np.where(dof > 0, (resid**2).sum(axis=1) * scale**2 / dof, np.nan)

    # The chunks are independent and numpy releases the GIL in each step: one
    # thread a core (each writes its own rows, so the result does not depend on it).
    starts = range(0, n, chunk)
    work = fit_compiled if compiled else fit
    if len(starts) > 1 and _WORKERS > 1:
        with ThreadPoolExecutor(min(_WORKERS, len(starts))) as pool:
            list(pool.map(work, starts))
    else:
        for start in starts:
            work(start)
    return derivs, noise_var, counts


def _graph_curvature(derivs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian and mean curvature of a graph from its derivatives at a point."""
    wu, wv, wuu, wuv, wvv = derivs.T
    g = 1.0 + wu**2 + wv**2
    k = (wuu * wvv - wuv**2) / g**2
    h = ((1 + wv**2) * wuu - 2 * wu * wv * wuv + (1 + wu**2) * wvv) / (2 * g**1.5)
    return k, h


def estimate_noise(vertices: np.ndarray, faces: np.ndarray,
                   edges: np.ndarray | None = None) -> float:
    """Standard deviation of the noise normal to the surface, mm.

    The residuals of unweighted quartic fits over 3-ring neighbourhoods, per
    degree of freedom; the median over (an even sample of at most 4,000 of) the
    vertices with full neighbourhoods (of the most common size, the interior's),
    corrected to a mean for a χ² distribution. A clean analytic surface gives
    its fitting error (a few nm or less here).
    """
    from scipy.special import gammaincinv  # χ² median; scipy.stats takes 0.5 s to import

    edges = _edges(faces) if edges is None else edges
    nbr = _neighbourhoods(faces, len(vertices), 3)
    count = (nbr >= 0).sum(axis=1)
    # The interior's neighbourhood size is the most common one (the largest can be
    # a few vertices of higher valence, as next to the circle rim of disk_mesh).
    full = np.flatnonzero(count == np.bincount(count).argmax())
    # A median needs no more than a few thousand vertices: an even sample of them.
    at = full[np.linspace(0, len(full) - 1, min(len(full), _NOISE_SAMPLE)).astype(int)]
    _, var, nbr_count = _fit_jets(vertices, faces, rings=3, degree=4, width=None, at=at,
                                  nbr=nbr, edges=edges)
    size = np.bincount(nbr_count).argmax()
    full = nbr_count == size
    dof = int(size) - 15
    sample = var[full & np.isfinite(var)]
    if sample.size == 0:
        return 0.0
    chi2_median = 2.0 * gammaincinv(dof / 2.0, 0.5)
    return float(np.sqrt(np.median(sample) * dof / chi2_median))


#: Vertices whose residuals make the noise estimate.
_NOISE_SAMPLE = 4000

#: Calibration of the automatic ring count (see :func:`auto_rings`).
_RINGS_AT_REFERENCE = 5.0


def auto_rings(vertices: np.ndarray, faces: np.ndarray, noise: float | None = None,
               edges: np.ndarray | None = None) -> int:
    """A ring count for :func:`jet_curvature` that balances noise against bias.

    For a quartic jet the bias of the second derivatives grows like ``ρ³`` and
    their noise falls like ``σ h / ρ³`` with the neighbourhood radius ``ρ``; the
    best radius is ``ρ ∝ (σ h)^{1/6}``, so ``rings = ρ / h ∝ σ^{1/6} h^{−5/6}``.
    Written without units, ``rings = c (σ/h̄)^{1/6} (√area / h̄)^{2/3}``, which is
    unchanged by rigid motion and scaling; ``c`` is set so that test A at 20,081
    vertices and 90 dB gets 5 rings, its best (docs/accuracy.md). Clamped to 2–12.
    """
    edges = _edges(faces) if edges is None else edges
    hbar = _mean_edge_length(vertices, faces, edges)
    sigma = estimate_noise(vertices, faces, edges) if noise is None else noise
    p = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    # Reference: h̄ of the 20,081-vertex lattice (h = 1/16 mm; edges h, h, h√2) and
    # σ = 10^(−90/20) mm, area π·25 mm².
    h_ref = 0.0625 * (2 + np.sqrt(2)) / 3
    ref = (10 ** -4.5 / h_ref) ** (1 / 6) * (np.sqrt(np.pi * 25) / h_ref) ** (2 / 3)
    value = (sigma / hbar) ** (1 / 6) * (np.sqrt(area) / hbar) ** (2 / 3)
    rings = _RINGS_AT_REFERENCE * value / ref
    return int(np.clip(np.round(rings), 2, 12))


def jet_curvature(
    vertices: np.ndarray,
    faces: np.ndarray,
    rings: int | None = None,
    degree: int = 4,
    width: float = 1.0,
) -> CurvatureEstimate:
    """Curvature of a weighted polynomial height fit over ring neighbourhoods.

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3)
    faces : ndarray, shape (n_faces, 3)
    rings : int, optional
        Topological radius of each vertex's neighbourhood; by default chosen
        from the estimated noise and the mesh spacing by :func:`auto_rings`.
    degree : int
        Total degree of the fitted polynomial, 2 to 5.
    width : float
        Standard deviation of the Gaussian weights in units of
        ``rings × mean edge length``.

    Returns
    -------
    CurvatureEstimate

    Notes
    -----
    In the tangent frame ``(e1, e2, n)`` of vertex ``i`` (``n`` the area-weighted
    normal, ``e1`` towards its lowest-numbered neighbour) the neighbours are
    ``(u, v, w)``; we fit ``w ≈ Σ c_ab u^a v^b`` with weights
    ``exp(−|p_j − p_i|² / (2 s²))``, ``s = width · rings · h̄``. With the fitted
    derivatives ``w_u, w_v, w_uu, w_uv, w_vv`` at ``(0, 0)``,
    ``K = (w_uu w_vv − w_uv²) / (1 + w_u² + w_v²)²`` and ``H`` is the graph's mean
    curvature, so the tilt of the normal estimate costs nothing.
    """
    given = {"degree": degree, "width": width} | ({} if rings is None else {"rings": rings})
    checked = check_curvature_options("jet", given, len(vertices))
    degree, width = int(checked["degree"]), float(checked["width"])
    edges = _edges(faces)
    if rings is None:  # ours to choose: within the memory budget too
        rings = min(auto_rings(vertices, faces, edges=edges), max_rings(len(vertices)))
    rings = int(checked.get("rings", rings))
    normals = vertex_normals(vertices, faces)
    towards = _first_neighbour_direction(vertices, faces, edges)
    derivs, _, _ = _fit_jets(vertices, faces, rings, degree, width, edges=edges,
                             normals=normals, towards=towards)
    k, h = _graph_curvature(derivs)
    e1, e2 = _tangent_frames(normals, towards)  # the frames the fits were made in
    unit_n, tensor = _graph_tensor(derivs, normals, e1, e2)
    return _from_gaussian_mean(k, h, f"jet(rings={rings}, degree={degree})", unit_n, tensor)


def igl_curvature(vertices: np.ndarray, faces: np.ndarray, radius: int = 5) -> CurvatureEstimate:
    """Libigl's ``principal_curvature`` (quadric fit on a ``radius``-ring).

    The signs are turned to this module's convention (positive towards the
    area-weighted vertex normal).
    """
    import igl

    radius = int(check_curvature_options("igl", {"radius": radius})["radius"])
    vertices, faces = check_mesh(vertices, faces)
    with stdout_to_stderr():  # libigl prints its warnings on the C-level stdout
        out = igl.principal_curvature(vertices, faces, radius)
    if not all(np.all(np.isfinite(a)) for a in out[2:4]):
        raise ValueError("libigl's principal_curvature gave non-finite curvatures on this mesh")
    pd1, pd2, pv1, pv2 = out[:4]
    k = pv1 * pv2
    h = 0.5 * (pv1 + pv2)
    # libigl's mean curvature sign: compare with the discrete mean-curvature
    # normal (cotangent Laplacian of the positions) along our normals.
    normals = vertex_normals(vertices, faces)
    lap = igl.cotmatrix(vertices, faces) @ vertices
    sign = np.sign(np.einsum("ij,ij->i", lap, normals))
    flip = np.median(sign * np.sign(h)) < 0
    if flip:
        h = -h
    s = -1.0 if flip else 1.0
    tensor = s * (pv1[:, None, None] * (pd1[:, :, None] * pd1[:, None, :])
                  + pv2[:, None, None] * (pd2[:, :, None] * pd2[:, None, :]))
    return _from_gaussian_mean(k, h, f"igl(radius={radius})", normals, tensor)


def _rusinkiewicz(vertices: np.ndarray, faces: np.ndarray) -> CurvatureEstimate:
    """Rusinkiewicz's estimator, :func:`lbcore.curvature.rusinkiewicz.rusinkiewicz_curvature`.

    That module uses this one's frames, so it is imported when first called.
    """
    from .rusinkiewicz import rusinkiewicz_curvature

    return rusinkiewicz_curvature(vertices, faces)


ESTIMATORS: dict[str, Callable[..., CurvatureEstimate]] = {
    "edge": edge_curvature,
    "jet": jet_curvature,
    "rusinkiewicz": _rusinkiewicz,
    "igl": igl_curvature,
}

#: The default estimator name.
DEFAULT_METHOD = "jet"


def estimate_curvature(
    vertices: np.ndarray, faces: np.ndarray, method: str = DEFAULT_METHOD, **options: float
) -> CurvatureEstimate:
    """Estimate curvature with a named estimator.

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3)
    faces : ndarray, shape (n_faces, 3)
    method : {"jet", "edge", "rusinkiewicz", "igl"}
    **options
        Passed to the estimator (for ``jet``: ``rings``, ``degree``, ``width``).

    Raises
    ------
    ValueError
        For an unknown method or option, an option outside its range
        (:data:`lbcore.limits.CURVATURE_OPTIONS`) or a mesh native code cannot take.

    Notes
    -----
    The estimate is made on the vertices minus their mean: curvature does not
    depend on the position, and the differences keep their digits.
    """
    try:
        fn = ESTIMATORS[method]
    except KeyError:
        raise ValueError(
            f"unknown curvature method {method!r}; allowed: {', '.join(ESTIMATORS)}"
        ) from None
    vertices, faces = check_mesh(vertices, faces)
    options = check_curvature_options(method, options, len(vertices))
    vertices = vertices - vertices.mean(axis=0)
    try:
        est = fn(vertices, faces, **options)
    except TypeError as exc:
        raise ValueError(f"bad option for curvature method {method!r}: {exc}") from None
    except (ArithmeticError, np.linalg.LinAlgError) as exc:  # a neighbourhood with no extent
        raise ValueError(f"the {method} estimator cannot fit this surface: {exc or type(exc)}"
                         " (a neighbourhood collapses: is the surface far rougher than its "
                         "mesh spacing?)") from None
    log.debug("curvature by %s on %d vertices", est.method, len(vertices))
    return est


def relative_rms(estimate: np.ndarray, exact: np.ndarray, mask: np.ndarray | None = None) -> float:
    """``RMS(estimate − exact) / RMS(exact)`` over the masked vertices."""
    if mask is not None:
        estimate, exact = estimate[mask], exact[mask]
    return float(np.sqrt(np.mean((estimate - exact) ** 2) / np.mean(exact**2)))
