import numpy as np
import pytest

from lbcore.mesh import (
    DENSITIES,
    RIMS,
    boundary_vertices,
    disk_mesh,
    edges_of,
    lattice_subset,
    mesh_quality,
)


def _signed_areas(xy, faces):
    p = xy[faces]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def _min_angle(xy, faces):
    return mesh_quality(np.column_stack([xy, np.zeros(len(xy))]), faces)["min_angle_deg"]


@pytest.mark.parametrize("rim", RIMS)
@pytest.mark.parametrize("count, grid", sorted(DENSITIES.items()))
def test_paper_densities_are_exact(count, grid, rim):
    xy, faces = disk_mesh(grid, rim=rim)
    assert len(xy) == count
    assert np.all(np.hypot(xy[:, 0], xy[:, 1]) <= 5.0 + 1e-12)
    assert np.unique(faces).size == count  # every vertex is used


@pytest.mark.parametrize("grid", [2, 3, 5, 17, 40, 80])
def test_circle_rim_puts_the_boundary_on_the_circle_and_keeps_the_lattice(grid):
    xy, faces = disk_mesh(grid, 2.5)
    lattice_xy, lattice_faces = disk_mesh(grid, 2.5, "lattice")
    b = boundary_vertices(faces)
    np.testing.assert_array_equal(b, boundary_vertices(lattice_faces))
    np.testing.assert_allclose(np.hypot(xy[b, 0], xy[b, 1]), 2.5, rtol=0, atol=1e-12)
    inner = np.setdiff1d(np.arange(len(xy)), b)
    np.testing.assert_array_equal(xy[inner], lattice_xy[inner])  # interior lattice exact
    # boundary vertices moved straight outwards, by less than one step
    step = np.linalg.norm(xy[b] - lattice_xy[b], axis=1)
    assert step.max() < 2.5 / grid
    cross = xy[b, 0] * lattice_xy[b, 1] - xy[b, 1] * lattice_xy[b, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)
    assert np.all(_signed_areas(xy, faces) > 0)  # counter-clockwise seen from +z
    e = edges_of(faces)
    assert len(xy) - len(e) + len(faces) == 1  # still a disk
    assert len(faces) == len(lattice_faces)  # flips only


def test_circle_rim_is_delaunay_and_keeps_the_lattice_diagonals_inside():
    xy, faces = disk_mesh(40)
    lattice_faces = disk_mesh(40, rim="lattice")[1]
    # the angles opposite each interior edge sum to at most pi
    edge = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    apex = np.concatenate([faces[:, 2], faces[:, 0], faces[:, 1]])
    u = xy[edge[:, 0]] - xy[apex]
    w = xy[edge[:, 1]] - xy[apex]
    angle = np.arctan2(np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]), (u * w).sum(axis=1))
    key = np.sort(edge, axis=1) @ np.array([len(xy), 1])
    total = np.zeros(key.max() + 1)
    np.add.at(total, key, angle)
    assert total.max() <= np.pi + 1e-9
    # faces away from the rim are the lattice's own
    r = np.hypot(xy[:, 0], xy[:, 1])
    deep = (r[faces] < 5.0 - 3 * 5.0 / 40).all(axis=1)
    same = {tuple(f) for f in lattice_faces}
    assert deep.sum() > 0.8 * len(faces)
    assert all(tuple(f) in same for f in faces[deep])


@pytest.mark.parametrize("count, grid", sorted(DENSITIES.items()))
def test_circle_rim_fills_the_aperture_without_slivers(count, grid):
    xy, faces = disk_mesh(grid)
    area = _signed_areas(xy, faces).sum()
    # an inscribed polygon with edges of about h: short by O(h^2) only
    assert abs(area / (np.pi * 25.0) - 1.0) < {5025: 2e-4, 20081: 5e-5, 45225: 2.5e-5}[count]
    assert area < np.pi * 25.0
    # the smallest angle tends to atan(1/2) = 26.57 degrees from above
    angle = _min_angle(xy, faces)
    assert np.degrees(np.arctan(0.5)) < angle < 27.0
    assert mesh_quality(np.column_stack([xy, 0 * xy[:, 0]]), faces)["max_angle_deg"] < 100.0


def test_lattice_rim_is_the_old_staircase():
    xy, faces = disk_mesh(80, rim="lattice")
    # the staircase inside the circle: the disc's area short by 1.25 % (the cap's by 1.44 %)
    assert _signed_areas(xy, faces).sum() / (np.pi * 25.0) - 1.0 == pytest.approx(-0.012543,
                                                                                   abs=1e-6)
    assert _min_angle(xy, faces) == pytest.approx(45.0)


def test_bad_rim():
    with pytest.raises(ValueError, match="rim must be one of circle, lattice"):
        disk_mesh(10, rim="square")
    with pytest.raises(ValueError, match="rim must be one of"):
        lattice_subset(10, 2, rim="square")


@pytest.mark.parametrize("grid", [3, 17, 40])
def test_lattice_mesh_is_an_oriented_disk_without_slivers(grid):
    xy, faces = disk_mesh(grid, rim="lattice")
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
        xy, _ = disk_mesh(grid, rim="lattice")
        ids, faces = lattice_subset(grid, 2, rim="lattice")
        coarse_xy, coarse_faces = disk_mesh(grid // 2, rim="lattice")
        np.testing.assert_array_equal(xy[ids], coarse_xy)  # the same points, same order
        np.testing.assert_array_equal(faces, coarse_faces)
    # an odd grid: every lattice point with both indices multiples of 3, no other
    grid, step = 45, 3
    xy, _ = disk_mesh(grid, rim="lattice")
    ids, faces = lattice_subset(grid, step, rim="lattice")
    q = np.rint(xy / (5.0 / grid)).astype(int)
    np.testing.assert_array_equal(ids, np.flatnonzero((q % step == 0).all(axis=1)))
    p = xy[ids][faces]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    assert area.min() > 0  # counter-clockwise, none degenerate
    assert set(np.unique(faces)) == set(range(len(ids)))
    one, all_faces = lattice_subset(grid, 1, rim="lattice")
    np.testing.assert_array_equal(one, np.arange(len(xy)))
    np.testing.assert_array_equal(all_faces, disk_mesh(grid, rim="lattice")[1])
    with pytest.raises(ValueError, match="step"):
        lattice_subset(grid, 0)


@pytest.mark.parametrize("grid, step", [(10, 2), (40, 3), (80, 2), (80, 5), (120, 4), (45, 3)])
def test_lattice_subset_of_the_circle_rim_fills_the_aperture(grid, step):
    xy, faces = disk_mesh(grid)
    ids, coarse = lattice_subset(grid, step)
    assert np.all(np.diff(ids) > 0) and ids[-1] < len(xy)  # mesh vertices, ascending
    assert set(np.unique(coarse)) == set(range(len(ids)))
    p = xy[ids]
    area = _signed_areas(p, coarse)
    assert area.min() > 0  # counter-clockwise, none degenerate
    assert _min_angle(p, coarse) > 15.0
    # its rim is made of the mesh's rim vertices, on the circle, about step apart
    rim = ids[boundary_vertices(coarse)]
    assert set(rim) <= set(boundary_vertices(faces))
    gap = np.diff(np.sort(np.arctan2(xy[rim, 1], xy[rim, 0]))) * 5.0
    h = 5.0 / grid
    assert 0.5 * step * h < gap.min() and gap.max() < 2.0 * step * h
    # inscribed, edges of about 1.1 step h: short by about (1.1 step / grid)^2 / 6
    assert abs(area.sum() / (np.pi * 25.0) - 1.0) < 0.25 * (step / grid) ** 2
    # the lattice points kept away from the rim are those of the coarser lattice
    q = np.rint(disk_mesh(grid, float(grid), "lattice")[0][ids]).astype(int)
    inner = np.setdiff1d(np.arange(len(ids)), boundary_vertices(coarse))
    assert np.all(q[inner] % step == 0)
    one, all_faces = lattice_subset(grid, 1)
    np.testing.assert_array_equal(one, np.arange(len(xy)))
    np.testing.assert_array_equal(all_faces, faces)
