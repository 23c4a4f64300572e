import numpy as np
import pytest

from lbcore.mesh import (
    DENSITIES,
    boundary_vertices,
    disk_mesh,
    edges_of,
    lattice_subset,
    mesh_quality,
)


@pytest.mark.parametrize("count, grid", sorted(DENSITIES.items()))
def test_paper_densities_are_exact(count, grid):
    xy, faces = disk_mesh(grid)
    assert len(xy) == count
    assert np.all(np.hypot(xy[:, 0], xy[:, 1]) <= 5.0 + 1e-12)
    assert np.unique(faces).size == count  # every vertex is used


@pytest.mark.parametrize("grid", [3, 17, 40])
def test_mesh_is_an_oriented_disk_without_slivers(grid):
    xy, faces = disk_mesh(grid)
    v = np.column_stack([xy, np.zeros(len(xy))])
    p = v[faces]
    signed = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2]
    assert np.all(signed > 0)  # counter-clockwise seen from +z
    q = mesh_quality(v, faces)
    assert q["min_angle_deg"] == pytest.approx(45.0)
    assert q["max_angle_deg"] == pytest.approx(90.0)
    # Euler characteristic of a disk: V - E + F = 1; every edge in 1 or 2 faces.
    e = edges_of(faces)
    assert len(xy) - len(e) + len(faces) == 1
    b = boundary_vertices(faces)
    r = np.hypot(xy[b, 0], xy[b, 1])
    assert r.min() > 5.0 - 5.0 / grid * 1.5  # boundary vertices lie on the rim


def test_bad_grid():
    with pytest.raises(ValueError, match="grid must be an integer from 2 to 400"):
        disk_mesh(1)


def test_lattice_subset_is_the_coarser_lattice_mesh():
    for grid in (40, 80, 120):
        xy, _ = disk_mesh(grid)
        ids, faces = lattice_subset(grid, 2)
        coarse_xy, coarse_faces = disk_mesh(grid // 2)
        np.testing.assert_array_equal(xy[ids], coarse_xy)  # the same points, same order
        np.testing.assert_array_equal(faces, coarse_faces)
    # an odd grid: every lattice point with both indices multiples of 3, no other
    grid, step = 45, 3
    xy, _ = disk_mesh(grid)
    ids, faces = lattice_subset(grid, step)
    q = np.rint(xy / (5.0 / grid)).astype(int)
    np.testing.assert_array_equal(ids, np.flatnonzero((q % step == 0).all(axis=1)))
    p = xy[ids][faces]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    assert area.min() > 0  # counter-clockwise, none degenerate
    assert set(np.unique(faces)) == set(range(len(ids)))
    one, all_faces = lattice_subset(grid, 1)
    np.testing.assert_array_equal(one, np.arange(len(xy)))
    np.testing.assert_array_equal(all_faces, disk_mesh(grid)[1])
    with pytest.raises(ValueError, match="step"):
        lattice_subset(grid, 0)
