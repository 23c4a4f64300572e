"""app/engine.py: the viewer's engine process turns lbcore's stages into messages."""

import threading
from dataclasses import replace

import numpy as np
import pytest

from app.engine import Job, pipeline, solves
from app.state import ViewerState
from lbcore.fields import field_values
from lbcore.spectral import project, reconstruct

SMALL = ViewerState(grid=24, kmax=60, k=20)


@pytest.mark.slow
def test_first_modes_arrive_before_the_full_basis(monkeypatch):
    # A partial basis is handed over only while a higher slice is still running. On a
    # loaded machine both slices can end together, so the higher slices here start only
    # once the lowest has returned: the partial is then certain, not a matter of timing.
    from lbcore.eigen import slicing

    solve, lowest_done = slicing._solve_slice, threading.Event()

    def in_order(*args, **kwargs):
        lowest = args[11]
        if not lowest:
            assert lowest_done.wait(120)
        try:
            return solve(*args, **kwargs)
        finally:
            if lowest:
                lowest_done.set()

    monkeypatch.setattr(slicing, "_solve_slice", in_order)
    st = replace(SMALL, grid=40, kmax=150)
    items = [(kind, payload) for kind, _, payload in pipeline(Job(1, st))]
    bases = [payload[1] for kind, payload in items if kind == "eigen"]
    ops = [payload[0] for kind, payload in items if kind == "eigen"]
    assert ops[0] is not None and all(o is None for o in ops[1:])
    assert len(bases) >= 2 and bases[-1].k == 150
    assert all(b.k < 150 for b in bases[:-1])
    for partial in bases[:-1]:  # each partial basis is the start of the full one
        np.testing.assert_allclose(partial.values, bases[-1].values[:partial.k], rtol=1e-9)
        assert partial.max_residual <= 1e-6
    # the clinical maps follow the curvature, the chosen reconstruction the final basis
    assert [kind for kind, _ in items if kind not in ("stage", "eigen", "progress")] == [
        "surface", "curvature", "clinical", "reconstruction", "done"]
    # the engine projects each basis for the window: coordinates, fields, and the
    # reconstruction at the state's k
    surface = next(p for kind, p in items if kind == "surface")
    curvature = next(p for kind, p in items if kind == "curvature")
    mass = ops[0].mass
    extras = [payload[2] for kind, payload in items if kind == "eigen"]
    assert [e.final for e in extras] == [False] * (len(extras) - 1) + [True]
    assert all(e.target == 150 for e in extras)
    done = next(p for kind, p in items if kind == "done")
    assert done.solves >= 1 and done.seconds > 0
    for _, basis, extra in (p for k, p in items if k == "eigen"):
        extra = extra.projections
        np.testing.assert_allclose(extra.coords, project(basis.vectors, mass, surface.vertices),
                                   atol=1e-12)
        for name in ("gaussian", "mean", "thickness"):
            np.testing.assert_allclose(extra.coefficients[name], project(
                basis.vectors, mass, field_values(surface, curvature, name)), atol=1e-12)
        assert extra.k == min(st.k, basis.k)
        np.testing.assert_allclose(extra.reconstruction,
                                   reconstruct(basis.vectors, extra.coords, extra.k), atol=1e-12)


def test_each_job_counts_one_solve_and_errors_come_as_items():
    before = solves()
    items = list(pipeline(Job(7, replace(SMALL, grid=8, kmax=10, k=4))))
    assert solves() == before + 1
    assert all(g == 7 for _, g, _ in items)
    kinds = [k for k, _, _ in items]
    assert kinds[0] == "stage" and kinds[-1] == "done"
    assert [k for k in kinds if k != "stage"][:2] == ["surface", "curvature"]
    # an invalid state fails as an item, with one line, after no solve
    bad = list(pipeline(Job(8, replace(SMALL, curvature="nope"))))
    assert bad[-1][0] == "error" and "\n" not in bad[-1][2]
    assert solves() == before + 1
