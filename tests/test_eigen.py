"""The eigensolver front never trips: repeated solves, every method, tiny and degenerate meshes."""

import logging

import numpy as np
import pytest

from lbcore import Settings, analyze
from lbcore.eigen import SOLVERS, slicing, solve, solve_eigenbasis
from lbcore.mesh import disk_mesh
from lbcore.model import PRESETS
from lbcore.operators import assemble
from lbcore.surface import model_surface

KS = (1, 2, 5, 10, 15, 16, 17, 50, 300)


@pytest.fixture(scope="module")
def density_ops():
    made = {}

    def ops(grid):
        if grid not in made:
            s = model_surface(PRESETS["A"], grid, 90.0, seed=3)
            made[grid] = assemble(s.vertices, s.faces)
        return made[grid]

    return ops


def _cases():
    for grid in (40, 80, 120):
        for k in KS:
            marks = [pytest.mark.slow] if grid == 120 else []
            yield pytest.param(grid, k, marks=marks, id=f"grid{grid}-k{k}")


@pytest.mark.parametrize(("grid", "k"), list(_cases()))
def test_a_second_solve_in_one_process_gives_the_same_pairs(density_ops, monkeypatch, grid, k):
    # The second solve starts from what the first remembered about the mesh (its cuts);
    # with one slice (k < 16 here) there is no inner cut, which once raised IndexError.
    monkeypatch.setattr(slicing, "_memory", slicing._Memory())
    ops = density_ops(grid)
    assert k < len(ops.mass)
    first = solve_eigenbasis(ops, k)
    second = solve_eigenbasis(ops, k)
    assert first.solver == second.solver == solve.DEFAULT_SOLVER
    assert first.k == second.k == k
    np.testing.assert_allclose(second.values, first.values, rtol=1e-10, atol=1e-10)
    assert max(first.max_residual, second.max_residual) < 1e-7


def test_two_analyses_in_one_process_do_not_crash(monkeypatch):
    monkeypatch.setattr(slicing, "_memory", slicing._Memory())
    a = analyze(Settings(grid=40, k=10))
    c, m = a.operators.restricted()
    slices = slicing.default_slices(10, slicing._workers(None))
    seen = slicing._memory.get(slicing._Memory.key(slicing._Pencil(c, m)))[("cuts", 10, slices)]
    if slices == 1:  # no inner cut; slice 0's top cut is the band's top
        assert seen["inner"] == () and seen["first"] == seen["top"] and seen["first_count"] >= 10
    b = analyze(Settings(grid=40, k=10))
    assert a.eigenbasis.solver == b.eigenbasis.solver == "slice"
    np.testing.assert_allclose(b.eigenbasis.values, a.eigenbasis.values, rtol=1e-10, atol=1e-12)


def _sliver_mesh():
    """disk_mesh(4) with one interior vertex pushed 0.999 of the way onto an opposite edge."""
    xy, faces = disk_mesh(4)
    v = np.column_stack([xy, 0.01 * (xy**2).sum(axis=1)])
    r = np.hypot(xy[:, 0], xy[:, 1])
    centre = int(np.argmin(r))
    # a face holding the centre: move the centre towards the midpoint of its opposite edge
    face = faces[np.flatnonzero((faces == centre).any(axis=1))[0]]
    a, b = (i for i in face if i != centre)
    mid = 0.5 * (v[a] + v[b])
    v[centre] = v[centre] + 0.999 * (mid - v[centre])
    return v, faces


def _small_meshes():
    for grid in (2, 3, 4):
        s = model_surface(PRESETS["A"], grid)
        for boundary in ("neumann", "dirichlet"):
            yield f"grid{grid}-{boundary}", assemble(s.vertices, s.faces, boundary)
    v, f = _sliver_mesh()
    yield "sliver-neumann", assemble(v, f)
    yield "sliver-dirichlet", assemble(v, f, "dirichlet")


SMALL = list(_small_meshes())


def test_the_sliver_mesh_has_a_nearly_degenerate_triangle():
    v, f = _sliver_mesh()
    e = v[f[:, [1, 2, 0]]] - v[f]
    area = 0.5 * np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1)
    assert area.min() < 2e-3 * np.median(area)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize(("name", "ops"), SMALL, ids=[name for name, _ in SMALL])
@pytest.mark.parametrize("dense_size", [solve.DENSE_SIZE, 0], ids=["front", "krylov"])
def test_every_solver_on_tiny_and_degenerate_meshes(monkeypatch, caplog, solver, name, ops,
                                                    dense_size):
    # "krylov": the front does not hand tiny meshes to LAPACK, so slice and block really
    # run on them; whatever fails falls down the chain to a correct answer.
    monkeypatch.setattr(solve, "DENSE_SIZE", dense_size)
    monkeypatch.setattr(slicing, "_memory", slicing._Memory())
    n = len(ops.free)
    ref = solve_eigenbasis(ops, n - 1, "dense")
    for k in sorted({1, 2, n // 2, n - 2, n - 1} - {0}):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="lbcore.eigen"):
            e = solve_eigenbasis(ops, k, solver)
        scale = max(1.0, ref.values[k - 1])
        np.testing.assert_allclose(e.values, ref.values[:k], rtol=1e-9, atol=1e-10 * scale)
        gram = e.vectors[ops.free].T @ (ops.mass[ops.free, None] * e.vectors[ops.free])
        np.testing.assert_allclose(gram, np.eye(k), atol=1e-8)
        if ops.boundary == "dirichlet":
            rim = np.setdiff1d(np.arange(len(ops.mass)), ops.free)
            assert np.all(e.vectors[rim] == 0.0)
        fallbacks = [r for r in caplog.records if "instead" in r.getMessage()]
        # each failure is logged once, and only a failure is
        direct = dense_size and solver in ("slice", "block")  # tiny: LAPACK at once
        failed = 0 if direct else SOLVERS.index(e.solver) - SOLVERS.index(solver)
        assert len(fallbacks) == failed
    for bad in (0, n, n + 5):
        with pytest.raises(ValueError, match="k must be an integer"):
            solve_eigenbasis(ops, bad, solver)


def test_any_failure_falls_to_the_next_method_and_is_logged_once(monkeypatch, caplog):
    s = model_surface(PRESETS["A"], 40, 90.0, seed=1)
    ops = assemble(s.vertices, s.faces)
    ref = solve_eigenbasis(ops, 12)
    assert ref.solver == "slice"

    def broken(*args, **kwargs):
        raise IndexError("simulated failure")  # not a RuntimeError

    monkeypatch.setattr(slicing, "sliced_eigenpairs", broken)
    with caplog.at_level(logging.WARNING, logger="lbcore.eigen"):
        e = solve_eigenbasis(ops, 12)
    assert e.solver == "block"
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 1 and "IndexError: simulated failure" in messages[0]
    np.testing.assert_allclose(e.values, ref.values, rtol=1e-9, atol=1e-12)

    def also_broken(*args, **kwargs):
        raise np.linalg.LinAlgError("simulated")

    monkeypatch.setattr(solve, "_block", also_broken)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="lbcore.eigen"):
        e = solve_eigenbasis(ops, 12)
    assert e.solver == "arpack" and len(caplog.records) == 2
    np.testing.assert_allclose(e.values, ref.values, rtol=1e-9, atol=1e-12)


def test_cancellation_is_not_a_failure():
    s = model_surface(PRESETS["A"], 40, 90.0, seed=1)
    with pytest.raises(solve.Cancelled):
        solve_eigenbasis(assemble(s.vertices, s.faces), 50, "slice", stop=lambda: True)


def test_the_last_method_s_failure_stands(monkeypatch):
    s = model_surface(PRESETS["A"], 40, 90.0, seed=1)
    ops = assemble(s.vertices, s.faces)
    monkeypatch.setattr(solve, "DENSE_FALLBACK_LIMIT", 100)

    def broken(*args, **kwargs):
        raise RuntimeError("simulated ARPACK failure")

    monkeypatch.setattr(solve, "_arpack", broken)
    with pytest.raises(RuntimeError, match="simulated ARPACK failure"):
        solve_eigenbasis(ops, 12, "arpack")
