"""Triangle meshes of the circular aperture.

The paper's three densities (5,025, 20,081 and 45,225 vertices) are exactly the
square-lattice points ``(i h, j h)`` with ``i² + j² ≤ N²`` for ``N = 40, 80, 120``
steps across the 5 mm radius (the Gauss circle numbers). We triangulate that
lattice: each full cell is split along the same diagonal (right isosceles
triangles, every interior vertex of valence 6, no slivers), and each boundary
cell with three corners inside the disk contributes the one triangle of those
three corners. Triangles are counter-clockwise seen from +z, so face normals
point towards +z.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "DENSITIES",
    "grid_for_density",
    "disk_mesh",
    "lattice_subset",
    "edges_of",
    "boundary_vertices",
    "mesh_quality",
]

#: The paper's mesh densities (vertex count -> lattice steps across the radius).
DENSITIES: dict[int, int] = {5025: 40, 20081: 80, 45225: 120}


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


def disk_mesh(grid: int, radius: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Lattice triangulation of the closed disk of the given radius.

    Parameters
    ----------
    grid : int
        Number of lattice steps across the radius (spacing ``radius / grid``),
        between 2 and 400.
    radius : float
        Disk radius, mm.

    Returns
    -------
    xy : ndarray, shape (n_vertices, 2)
        Vertex positions, mm.
    faces : ndarray, shape (n_faces, 3), int64
        Vertex indices, counter-clockwise seen from +z.

    Raises
    ------
    ValueError
        If ``grid`` is out of range.
    """
    if not isinstance(grid, (int, np.integer)) or not 2 <= grid <= 400:
        raise ValueError(f"grid must be an integer from 2 to 400 steps, got {grid!r}")
    n = int(grid)
    inside, number = _lattice(n)
    ii, jj = _lattice_coordinates(n)
    h = radius / n
    xy = np.column_stack([ii[inside] * h, jj[inside] * h]).astype(float)
    return xy, _lattice_faces(number)


def lattice_subset(grid: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Every ``step``-th lattice point of :func:`disk_mesh` and their triangulation.

    The points ``(i, j)`` of the mesh's lattice with ``i`` and ``j`` multiples of
    ``step`` form the same kind of lattice, ``step`` times coarser, triangulated the
    same way. The viewer draws it while the user interacts (1/step² of the
    triangles); its vertices are mesh vertices, so every value shown on it is exact.

    Parameters
    ----------
    grid : int
        The mesh's lattice steps across the radius (as for :func:`disk_mesh`).
    step : int
        Take every ``step``-th point along each axis, ``1 <= step <= grid``.

    Returns
    -------
    ids : ndarray, shape (m,), int64
        Indices of the kept vertices into the mesh's vertices, ascending.
    faces : ndarray, shape (f, 3), int64
        Triangles on the kept vertices, as indices into ``ids``, counter-clockwise.

    Raises
    ------
    ValueError
        If ``step`` is out of range.
    """
    n = int(grid)
    if not isinstance(step, (int, np.integer)) or not 1 <= step <= n:
        raise ValueError(f"step must be an integer from 1 to {n}, got {step!r}")
    inside, number = _lattice(n)
    keep = (np.arange(-n, n + 1) % step) == 0
    coarse = inside[np.ix_(keep, keep)]
    ids = number[np.ix_(keep, keep)][coarse]
    local = -np.ones(coarse.shape, dtype=np.int64)
    local[coarse] = np.arange(int(coarse.sum()))
    return ids, _lattice_faces(local)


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


def edges_of(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges of a triangle mesh.

    Parameters
    ----------
    faces : ndarray, shape (n_faces, 3)

    Returns
    -------
    ndarray, shape (n_edges, 2), int64
        Each edge once, with ``edges[:, 0] < edges[:, 1]``.
    """
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    e.sort(axis=1)
    n = int(e.max()) + 1 if len(e) else 0
    key = np.unique(e[:, 0] * n + e[:, 1])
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
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    e.sort(axis=1)
    n = int(e.max()) + 1
    key, count = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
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
