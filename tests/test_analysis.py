"""lbcore/analysis.py: the staged pipeline that analyze() and the viewer's engine both run."""

import numpy as np
import pytest

from lbcore import STAGES, Settings, analyze, build_surface, stages
from lbcore.eigen import Cancelled
from lbcore.fields import FIELD_INFO, FIELDS, field_values
from lbcore.spectral import project

TINY = Settings(grid=8, snr_db=90.0, k=12)  # 197 vertices


def test_stages_come_in_the_order_written_once():
    items = list(stages(TINY))
    results = [s.kind for s in items if s.kind != "step"]
    assert results == [*STAGES, "done"]
    # a step (what comes next, for a status line) before each stage
    kinds = [s.kind for s in items]
    for name in STAGES:
        assert kinds[kinds.index(name) - 1] == "step"
    assert set(items[-1].value) == {"mesh", "curvature", "operators", "eigensolve", "total"}


def test_analyze_is_the_pipeline_run_to_the_end():
    a = analyze(TINY)
    by_kind = {s.kind: s.value for s in stages(TINY)}
    np.testing.assert_array_equal(a.surface.vertices, by_kind["surface"].vertices)
    np.testing.assert_array_equal(a.curvature.mean, by_kind["curvature"].mean)
    np.testing.assert_allclose(a.eigenbasis.values, by_kind["eigenbasis"].values, rtol=1e-10)
    assert set(a.timings) == set(by_kind["done"])


def test_a_stop_flag_ends_the_pipeline_between_stages():
    seen = []

    def stop():
        return "curvature" in seen

    with pytest.raises(Cancelled):
        for s in stages(TINY, stop=stop):
            seen.append(s.kind)
    assert "curvature" in seen and "operators" not in seen


def test_projections_come_with_each_basis_when_asked():
    items = list(stages(TINY, project_k=5))
    basis = next(s for s in items if s.kind == "eigenbasis")
    surf = next(s.value for s in items if s.kind == "surface")
    curv = next(s.value for s in items if s.kind == "curvature")
    ops = next(s.value for s in items if s.kind == "operators")
    p = basis.projections
    assert basis.target == 12 and p.k == 5
    np.testing.assert_allclose(p.coords, project(basis.value.vectors, ops.mass, surf.vertices),
                               atol=1e-12)
    assert set(p.coefficients) == set(FIELDS)
    np.testing.assert_allclose(p.coefficients["mean"], project(
        basis.value.vectors, ops.mass, field_values(surf, curv, "mean")), atol=1e-12)
    assert next(s for s in stages(TINY) if s.kind == "eigenbasis").projections is None


def test_k_is_checked_or_clamped_to_the_mesh():
    with pytest.raises(ValueError, match="k = 400 is outside the allowed range 1–196"):
        list(stages(TINY.with_changes(k=400)))
    last = [s for s in stages(TINY.with_changes(k=400), clamp_k=True) if s.kind == "eigenbasis"]
    assert last[0].value.k == 196


def test_progressive_solve_ends_with_the_same_basis():
    s = Settings(grid=24, snr_db=90.0, k=40)  # 1,793 vertices: the sparse solver runs
    bases = [st for st in stages(s, progressive=True) if st.kind in ("partial", "eigenbasis")]
    assert bases[-1].kind == "eigenbasis" and bases[-1].value.k == 40
    for partial in bases[:-1]:
        assert partial.value.k < 40
        np.testing.assert_allclose(partial.value.values, bases[-1].value.values[:partial.value.k],
                                   rtol=1e-9)


def test_field_names_labels_and_units_are_lbcore_s():
    from lbcore.readouts import MAP_FIELDS

    assert list(FIELD_INFO)[:3] == ["gaussian", "mean", "thickness"]
    assert set(FIELD_INFO) == {"gaussian", "mean", "thickness", *MAP_FIELDS}
    assert FIELD_INFO["axial_power"].axis_label == "P_ax (D)"
    assert FIELD_INFO["gaussian"].axis_label == "K (1/mm²)"
    assert FIELD_INFO["mean"].axis_label == "H (1/mm)"
    assert FIELDS["thickness"] == "thickness"
    with pytest.raises(ValueError, match="unknown field"):
        field_values(build_surface(TINY), None, "curl")


def test_a_progressive_solve_counts_its_converged_pairs():
    s = Settings(grid=24, snr_db=90.0, k=40)
    items = list(stages(s, progressive=True))
    counts = [st.value for st in items if st.kind == "pairs"]
    assert counts, "the solver reported no converged pairs"
    assert all(st.target == 40 for st in items if st.kind == "pairs")
    assert 0 <= min(counts) and max(counts) <= 40
    # every slice reports all its pairs at the end: the last count is the whole band
    final = next(st.value for st in items if st.kind == "eigenbasis")
    assert max(counts) >= final.k - 1  # φ0, deflated, is not counted
