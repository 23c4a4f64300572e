"""Triangle meshes of the circular aperture.

The paper's three densities (5,025, 20,081 and 45,225 vertices) are exactly the
square-lattice points ``(i h, j h)`` with ``i² + j² ≤ N²`` for ``N = 40, 80, 120``
steps across the 5 mm radius (the Gauss circle numbers). We triangulate that
lattice: each full cell is split along the same diagonal (right isosceles
triangles, every interior vertex of valence 6), and each boundary cell with three
corners inside the disk contributes the one triangle of those three corners. That
``lattice`` rim is a staircase up to one step inside the circle (area short by
1.4 % at 20,081 vertices), which biases every eigenvalue up and makes them
converge like ``h``.

The default ``circle`` rim keeps the same vertices, numbered the same way, and
moves each vertex of the staircase's boundary radially onto the circle ``r = R``
(by less than ``h``); the interior lattice vertices stay exactly where they are.
Lawson edge flips then make the triangulation Delaunay (the flips touch only the
triangles next to the rim: the lattice's squares are co-circular and kept as
they are), which lifts the smallest angle from 18.6° after the projection alone
to 26.7°; it tends to ``atan(1/2) = 26.57°`` as the grid is refined (a cell of
width ``h`` whose apex is on the circle two steps out). The boundary polygon is
inscribed in the circle with edges of about ``h``, so the area falls short only by
``O(h²)``: 0.0036 % at 20,081 vertices.

Triangles are counter-clockwise seen from +z, so face normals point towards +z.
Developer notes: ``docs/mesh.md``.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = [
    "DENSITIES",
    "RIMS",
    "DEFAULT_RIM",
    "grid_for_density",
    "disk_mesh",
    "lattice_subset",
    "edges_of",
    "boundary_vertices",
    "mesh_quality",
]

#: The paper's mesh densities (vertex count -> lattice steps across the radius).
DENSITIES: dict[int, int] = {5025: 40, 20081: 80, 45225: 120}

#: How the mesh meets the aperture's circle: see the module's docstring.
RIMS: tuple[str, ...] = ("circle", "lattice")
DEFAULT_RIM = "circle"


def grid_for_density(n_vertices: int) -> int:
    """Lattice steps across the radius for one of the paper's vertex counts.

    Raises
    ------
    ValueError
        If ``n_vertices`` is not one of :data:`DENSITIES`.
    """
    try:
        return DENSITIES[int(n_vertices)]
    except (KeyError, ValueError):
        allowed = ", ".join(str(d) for d in DENSITIES)
        raise ValueError(
            f"density must be one of {allowed} vertices (or give a grid size), "
            f"got {n_vertices!r}"
        ) from None


def _check_rim(rim: str) -> None:
    if rim not in RIMS:
        raise ValueError(f"rim must be one of {', '.join(RIMS)}, got {rim!r}")


def _check_grid(grid: int) -> int:
    if not isinstance(grid, (int, np.integer)) or not 2 <= grid <= 400:
        raise ValueError(f"grid must be an integer from 2 to 400 steps, got {grid!r}")
    return int(grid)


def disk_mesh(grid: int, radius: float = 5.0,
              rim: str = DEFAULT_RIM) -> tuple[np.ndarray, np.ndarray]:
    """Triangulation of the closed disk of the given radius on a square lattice.

    Parameters
    ----------
    grid : int
        Number of lattice steps across the radius (spacing ``h = radius / grid``),
        between 2 and 400.
    radius : float
        Disk radius, mm.
    rim : {"circle", "lattice"}
        ``circle`` (default): the boundary vertices lie on the circle and the
        triangles next to it are Delaunay; ``lattice``: the staircase of lattice
        cells (the boundary up to one step inside the circle).

    Returns
    -------
    xy : ndarray, shape (n_vertices, 2)
        Vertex positions, mm: the lattice points ``i² + j² ≤ grid²`` in the same
        order for both rims; only the boundary ones differ.
    faces : ndarray, shape (n_faces, 3), int64
        Vertex indices, counter-clockwise seen from +z.

    Raises
    ------
    ValueError
        If ``grid`` or ``rim`` is out of range.
    """
    n = _check_grid(grid)
    _check_rim(rim)
    steps, faces = _disk_in_steps(n, rim)
    return steps * (radius / n), faces.copy()


@functools.lru_cache(maxsize=8)
def _disk_in_steps(n: int, rim: str) -> tuple[np.ndarray, np.ndarray]:
    """:func:`disk_mesh` in units of ``h`` (remembered: the flips take 0.1 s at 20,081)."""
    inside, number = _lattice(n)
    ii, jj = _lattice_coordinates(n)
    xy = np.column_stack([ii[inside], jj[inside]]).astype(float)
    faces = _lattice_faces(number)
    if rim == "circle":
        b = boundary_vertices(faces)
        xy[b] *= (n / np.hypot(xy[b, 0], xy[b, 1]))[:, None]
        faces = _delaunay_flips(xy, faces)
    xy.flags.writeable = False
    faces.flags.writeable = False
    return xy, faces


def _delaunay_flips(xy: np.ndarray, faces: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Lawson's flips until every interior edge is locally Delaunay, shape (f, 3).

    An edge is flipped when the two angles opposite it sum to more than
    ``π + tol``; co-circular quadrilaterals (the lattice's squares) are left alone.
    Each round flips a set of edges that share no triangle, worst first.
    """
    faces = faces.copy()
    n = len(xy)
    while True:
        edge = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        face_of = np.tile(np.arange(len(faces)), 3)
        apex = np.concatenate([faces[:, 2], faces[:, 0], faces[:, 1]])
        key = np.minimum(edge[:, 0], edge[:, 1]) * n + np.maximum(edge[:, 0], edge[:, 1])
        order = np.argsort(key, kind="stable")
        pair = np.flatnonzero(key[order][1:] == key[order][:-1])
        one, two = order[pair], order[pair + 1]
        excess = (_angle_at(xy, apex[one], edge[one]) + _angle_at(xy, apex[two], edge[two])
                  - np.pi)
        bad = np.flatnonzero(excess > tol)
        if len(bad) == 0:
            return faces
        # Flip the edges that are the worst of both their triangles (a set sharing
        # no triangle, holding the worst edge of all), then look again.
        bad = bad[np.argsort(-excess[bad], kind="stable")]
        fa, fb = face_of[one[bad]], face_of[two[bad]]
        rank = np.full(len(faces), len(bad))
        np.minimum.at(rank, fa, np.arange(len(bad)))
        np.minimum.at(rank, fb, np.arange(len(bad)))
        first = (rank[fa] == np.arange(len(bad))) & (rank[fb] == np.arange(len(bad)))
        t = bad[first]
        ends = edge[one[t]]  # triangle fa is (i, j, apex) counter-clockwise, fb holds (j, i)
        oa, ob = apex[one[t]], apex[two[t]]
        faces[fa[first]] = np.column_stack([oa, ends[:, 0], ob])
        faces[fb[first]] = np.column_stack([ob, ends[:, 1], oa])


def _angle_at(xy: np.ndarray, corner: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Angle at ``corner`` (k,) between the rays to ``ends[:, 0]`` and ``ends[:, 1]``, rad."""
    u = xy[ends[:, 0]] - xy[corner]
    v = xy[ends[:, 1]] - xy[corner]
    return np.arctan2(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]), np.einsum("ij,ij->i", u, v))


def lattice_subset(grid: int, step: int,
                   rim: str = DEFAULT_RIM) -> tuple[np.ndarray, np.ndarray]:
    """A coarser mesh on some of the vertices of :func:`disk_mesh`.

    ``lattice`` rim: the points ``(i, j)`` of the mesh's lattice with ``i`` and
    ``j`` multiples of ``step``, which form the same kind of lattice ``step`` times
    coarser, triangulated the same way. ``circle`` rim: those of them more than
    ``step / 2`` lattice steps inside the circle, with about every ``step``-th
    boundary vertex of the mesh (on the circle), Delaunay-triangulated, so the
    coarse mesh fills the aperture too. The viewer draws it while the user
    interacts (about 1/step² of the triangles); its vertices are mesh vertices,
    so every value shown on it is exact.

    Parameters
    ----------
    grid : int
        The mesh's lattice steps across the radius (as for :func:`disk_mesh`).
    step : int
        Take every ``step``-th point along each axis, ``1 <= step <= grid``.
    rim : {"circle", "lattice"}
        The rim of the mesh (as for :func:`disk_mesh`).

    Returns
    -------
    ids : ndarray, shape (m,), int64
        Indices of the kept vertices into the mesh's vertices, ascending.
    faces : ndarray, shape (f, 3), int64
        Triangles on the kept vertices, as indices into ``ids``, counter-clockwise.
        ``step = 1`` gives the mesh itself.

    Raises
    ------
    ValueError
        If ``step`` or ``rim`` is out of range.
    """
    n = _check_grid(grid)
    _check_rim(rim)
    if not isinstance(step, (int, np.integer)) or not 1 <= step <= n:
        raise ValueError(f"step must be an integer from 1 to {n}, got {step!r}")
    if rim == "circle":
        return _circle_subset(n, int(step))
    inside, number = _lattice(n)
    keep = (np.arange(-n, n + 1) % step) == 0
    coarse = inside[np.ix_(keep, keep)]
    ids = number[np.ix_(keep, keep)][coarse]
    local = -np.ones(coarse.shape, dtype=np.int64)
    local[coarse] = np.arange(int(coarse.sum()))
    return ids, _lattice_faces(local)


def _circle_subset(n: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lattice_subset` of the ``circle`` rim."""
    from scipy.spatial import Delaunay

    xy, faces = disk_mesh(n, 1.0, "circle")
    if step == 1:
        return np.arange(len(xy)), faces
    rim = boundary_vertices(faces)
    rim = rim[np.argsort(np.arctan2(xy[rim, 1], xy[rim, 0]), kind="stable")]
    count = max(3, round(len(rim) / step))
    rim = rim[np.round(np.linspace(0, len(rim), count, endpoint=False)).astype(np.int64)]
    q = np.rint(disk_mesh(n, float(n), "lattice")[0]).astype(np.int64)  # same numbering
    lattice = (q % step == 0).all(axis=1)
    deep = np.hypot(q[:, 0], q[:, 1]) <= n - 0.5 * step
    ids = np.union1d(np.flatnonzero(lattice & deep), rim)
    tri = Delaunay(xy[ids]).simplices.astype(np.int64)
    p = xy[ids][tri]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    clockwise = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0] < 0
    tri[clockwise] = tri[clockwise][:, [0, 2, 1]]
    return ids, tri


def _lattice_coordinates(n: int) -> tuple[np.ndarray, np.ndarray]:
    idx = np.arange(-n, n + 1)
    jj, ii = np.meshgrid(idx, idx, indexing="ij")  # jj rows (y), ii columns (x)
    return ii, jj


def _lattice(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The disk's lattice points: a mask and their vertex numbers (−1 outside)."""
    ii, jj = _lattice_coordinates(n)
    inside = ii**2 + jj**2 <= n * n
    number = -np.ones(inside.shape, dtype=np.int64)
    number[inside] = np.arange(int(inside.sum()))
    return inside, number


def _lattice_faces(number: np.ndarray) -> np.ndarray:
    """Triangles of a lattice given its vertex numbers (−1 outside), shape (f, 3)."""
    # Cell (r, c) has corners a=(r,c), b=(r,c+1), c=(r+1,c+1), d=(r+1,c) in (row, col).
    a = number[:-1, :-1]
    b = number[:-1, 1:]
    c = number[1:, 1:]
    d = number[1:, :-1]
    ina, inb, inc, ind = a >= 0, b >= 0, c >= 0, d >= 0
    full = ina & inb & inc & ind
    tris = [
        np.column_stack([a[full], b[full], c[full]]),
        np.column_stack([a[full], c[full], d[full]]),
    ]
    three = (ina.astype(int) + inb + inc + ind) == 3
    # One corner outside: the remaining three, kept in counter-clockwise order.
    for miss, (p, q, r) in (
        (~ina, (b, c, d)),
        (~inb, (a, c, d)),
        (~inc, (a, b, d)),
        (~ind, (a, b, c)),
    ):
        m = three & miss
        tris.append(np.column_stack([p[m], q[m], r[m]]))
    return np.concatenate(tris).astype(np.int64)


def _edge_keys(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Each undirected edge as ``lo · n + hi``, ascending and once: (keys, triangles, n).

    ``triangles`` counts the faces each edge belongs to. By sorting (numpy's hash-based
    ``unique`` of the keys took 4.5× as long at 180,917 vertices, 3× at 45,225).
    """
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    e.sort(axis=1)
    n = int(e.max()) + 1 if len(e) else 0
    key = e[:, 0] * n + e[:, 1]
    key.sort()
    first = np.empty(len(key), dtype=bool)
    first[:1] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    return key[starts], np.diff(np.append(starts, len(key))), n


def edges_of(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges of a triangle mesh.

    Parameters
    ----------
    faces : ndarray, shape (n_faces, 3)

    Returns
    -------
    ndarray, shape (n_edges, 2), int64
        Each edge once, with ``edges[:, 0] < edges[:, 1]``, in lexicographic order.
    """
    key, _, n = _edge_keys(faces)
    if not n:
        return np.zeros((0, 2), dtype=np.int64)
    return np.column_stack([key // n, key % n])


def boundary_vertices(faces: np.ndarray) -> np.ndarray:
    """Vertices on an edge that belongs to one triangle only.

    Parameters
    ----------
    faces : ndarray, shape (n_faces, 3)

    Returns
    -------
    ndarray, shape (n_boundary,), int64
        Sorted vertex indices.
    """
    key, count, n = _edge_keys(faces)
    once = key[count == 1]
    return np.unique(np.concatenate([once // n, once % n]))


def mesh_quality(vertices: np.ndarray, faces: np.ndarray) -> dict[str, float]:
    """Smallest and largest interior angle of the mesh, degrees.

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3)
    faces : ndarray, shape (n_faces, 3)

    Returns
    -------
    dict
        ``min_angle_deg`` and ``max_angle_deg``.
    """
    p = vertices[faces]
    angles = []
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        cos = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    a = np.concatenate(angles)
    return {"min_angle_deg": float(a.min()), "max_angle_deg": float(a.max())}
