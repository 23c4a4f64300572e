"""Cotangent stiffness, lumped mass and the generalised eigenproblem."""

import numpy as np
import pytest

from lbcore.eigen import mkl, solve_eigenbasis
from lbcore.mesh import disk_mesh
from lbcore.model import PRESETS
from lbcore.operators import assemble
from lbcore.surface import model_surface


@pytest.fixture(scope="module")
def ops_a():
    s = model_surface(PRESETS["A"], 20, 90.0, seed=0)
    return s, assemble(s.vertices, s.faces)


def test_stiffness_is_symmetric_psd_with_constant_null_space(ops_a):
    s, ops = ops_a
    c = ops.stiffness
    assert abs(c - c.T).max() == 0.0
    np.testing.assert_allclose(c @ np.ones(s.n_vertices), 0.0, atol=1e-12)
    x = np.random.default_rng(0).standard_normal((s.n_vertices, 5))
    assert np.all(np.einsum("ij,ij->j", x, c @ x) > 0)


def test_mass_sums_to_the_mesh_area(ops_a):
    s, ops = ops_a
    p = s.vertices[s.faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    assert ops.area == pytest.approx(area, rel=1e-12)
    assert np.all(ops.mass > 0)


def test_flat_lattice_stiffness_is_the_five_point_stencil():
    # On right isosceles triangles the diagonal edges' cotangent weights vanish.
    xy, faces = disk_mesh(6, 1.0)
    v = np.column_stack([xy, np.zeros(len(xy))])
    c = assemble(v, faces).stiffness.toarray()
    centre = int(np.argmin(np.hypot(*xy.T)))
    row = c[centre]
    assert row[centre] == pytest.approx(4.0)
    assert sorted(np.round(row[np.abs(row) > 1e-12], 12).tolist()) == [-1, -1, -1, -1, 4]


def test_arpack_agrees_with_dense(ops_a):
    _, ops = ops_a
    fast = solve_eigenbasis(ops, 60, "arpack", seed=0)
    ref = solve_eigenbasis(ops, 60, "dense")
    np.testing.assert_allclose(fast.values, ref.values, rtol=1e-10, atol=1e-12)
    b = ops.mass
    gram = fast.vectors.T @ (b[:, None] * fast.vectors)
    np.testing.assert_allclose(gram, np.eye(60), atol=1e-10)
    assert fast.max_residual <= 1e-6
    assert abs(fast.values[0]) < 1e-12
    phi0 = fast.vectors[:, 0]
    np.testing.assert_allclose(phi0, 1 / np.sqrt(ops.area), rtol=1e-8)
    assert np.all(np.diff(fast.values) >= 0)


def test_eigensolve_is_deterministic_for_a_seed(ops_a):
    _, ops = ops_a
    a = solve_eigenbasis(ops, 20, seed=7)
    b = solve_eigenbasis(ops, 20, seed=7)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.vectors, b.vectors)


def test_dirichlet_vanishes_on_the_rim():
    s = model_surface(PRESETS["A"], 12, None)
    ops = assemble(s.vertices, s.faces, "dirichlet")
    e = solve_eigenbasis(ops, 10)
    rim = np.setdiff1d(np.arange(s.n_vertices), ops.free)
    assert np.all(e.vectors[rim] == 0)
    assert e.values[0] > 0.05  # no null mode


def test_k_out_of_range(ops_a):
    _, ops = ops_a
    with pytest.raises(ValueError, match="k must be an integer from 1 to"):
        solve_eigenbasis(ops, len(ops.mass))
    with pytest.raises(ValueError, match="unknown eigensolver"):
        solve_eigenbasis(ops, 5, "lobpcg-magic")


@pytest.mark.parametrize("solver", [
    "block",
    pytest.param("slice", marks=pytest.mark.skipif(not mkl.available(), reason="no MKL")),
])
@pytest.mark.parametrize("grid, k", [(24, 60), pytest.param(40, 150, marks=pytest.mark.slow)])
def test_fast_solvers_agree_with_arpack(grid, k, solver):
    s = model_surface(PRESETS["A"], grid, 90.0, seed=1)
    ops = assemble(s.vertices, s.faces)
    fast = solve_eigenbasis(ops, k, solver, seed=3)
    ref = solve_eigenbasis(ops, k, "arpack")
    assert fast.solver == solver
    np.testing.assert_allclose(fast.values[1:], ref.values[1:], rtol=1e-10)
    gram = fast.vectors.T @ (ops.mass[:, None] * fast.vectors)
    np.testing.assert_allclose(gram, np.eye(k), atol=1e-10)
    assert fast.max_residual <= 1e-6


@pytest.mark.slow
def test_block_lanczos_finds_every_member_of_degenerate_pairs():
    # The flat disk: modes cos(mθ), sin(mθ) come in (nearly) equal pairs.
    xy, faces = disk_mesh(30, 5.0)
    v = np.column_stack([xy, np.zeros(len(xy))])
    ops = assemble(v, faces)
    fast = solve_eigenbasis(ops, 80, "block")
    ref = solve_eigenbasis(ops, 80, "dense")
    np.testing.assert_allclose(fast.values[1:], ref.values[1:], rtol=1e-10)
    pairs = np.isclose(ref.values[1:-1], ref.values[2:], rtol=1e-3).sum()
    assert pairs >= 10  # the test really has clusters
