import numpy as np
import pytest

from lbcore.mesh import DENSITIES, boundary_vertices, disk_mesh, edges_of, mesh_quality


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
