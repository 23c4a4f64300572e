"""Estimators against the model's exact curvature, and their invariances."""

import numpy as np
import pytest

from lbcore.curvature import (
    auto_rings,
    edge_curvature,
    estimate_curvature,
    estimate_noise,
    jet_curvature,
    relative_rms,
)
from lbcore.mesh import disk_mesh
from lbcore.model import PRESETS, CorneaParams
from lbcore.surface import euler_rotation, model_surface, moved, scaled


def errors(surface, est):
    m = surface.radius_mask(4.5)
    f = surface.fields
    return (relative_rms(est.gaussian, f["gaussian_curvature_exact"], m),
            relative_rms(est.mean, f["mean_curvature_exact"], m))


def test_sphere_is_exact_for_every_estimator():
    # A spherical cap: every estimator should recover K = 1/R², H = 1/R.
    xy, faces = disk_mesh(20, 3.0)
    r = 8.0
    z = r - np.sqrt(r * r - (xy**2).sum(axis=1))
    v = np.column_stack([xy, z])
    interior = np.hypot(*xy.T) < 2.5
    # igl's 5-ring quadric fits are biased by 0.18 % everywhere, and by up to 0.22 % (H)
    # and 0.43 % (K) where the rings reach the circle rim's irregular triangles
    for method, rtol_h, rtol_k in (("jet", 2e-3, 4e-3), ("edge", 2e-3, 4e-3),
                                   ("igl", 2.5e-3, 5e-3)):
        e = estimate_curvature(v, faces, method)
        np.testing.assert_allclose(e.mean[interior], 1 / r, rtol=rtol_h, err_msg=method)
        np.testing.assert_allclose(e.gaussian[interior], 1 / r**2, rtol=rtol_k, err_msg=method)


@pytest.mark.slow
@pytest.mark.parametrize(
    "grid, snr, bound_k, bound_h",
    [
        (120, None, 0.015, 0.01),  # issue target: clean, 45,225 vertices, K <= 1.5 %
        (120, 90.0, 0.04, 0.02),  # SNR 90 dB at 45,225: K <= 4 %
        (120, 70.0, 0.08, 0.04),  # SNR 70 dB at its best density: K <= 8 %
    ],
)
def test_default_estimator_meets_the_accuracy_targets(grid, snr, bound_k, bound_h):
    s = model_surface(PRESETS["A"], grid, snr, seed=0)
    ek, eh = errors(s, estimate_curvature(s.vertices, s.faces))
    assert ek <= bound_k and eh <= bound_h


def test_paper_estimator_golden_values():
    s = model_surface(PRESETS["A"], 80, None)
    ek, eh = errors(s, edge_curvature(s.vertices, s.faces))
    assert ek == pytest.approx(0.0091, abs=0.001)
    assert eh == pytest.approx(0.0016, abs=0.0003)


def test_sign_convention_on_the_cornea():
    s = model_surface(CorneaParams(h0=0.0), 20, None)
    inside = s.radius_mask(4.5)  # the 1-ring fits are one-sided on the rim
    for method in ("jet", "edge", "igl"):
        e = estimate_curvature(s.vertices, s.faces, method)
        assert np.all(e.gaussian[inside] > 0) and np.all(e.mean[inside] > 0), method


def test_noise_estimate_and_ring_choice():
    p = PRESETS["A"]
    clean = model_surface(p, 80, None)
    noisy = model_surface(p, 80, 70.0, seed=5)
    assert estimate_noise(clean.vertices, clean.faces) < 1e-7
    assert estimate_noise(noisy.vertices, noisy.faces) == pytest.approx(10**-3.5, rel=0.15)
    assert auto_rings(clean.vertices, clean.faces) == 2
    assert auto_rings(noisy.vertices, noisy.faces) == 7


@pytest.mark.parametrize("method", ["jet", "edge"])
def test_invariant_to_rigid_motion_and_equivariant_to_scaling(method):
    s = model_surface(PRESETS["A"], 30, 80.0, seed=2)
    m = moved(s, euler_rotation(30, 45, -60), np.array([0.4, -1.0, 3.0]))
    c = scaled(s, 1.7)
    e0 = estimate_curvature(s.vertices, s.faces, method)
    e1 = estimate_curvature(m.vertices, m.faces, method)
    e2 = estimate_curvature(c.vertices, c.faces, method)
    np.testing.assert_allclose(e1.gaussian, e0.gaussian, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(e1.mean, e0.mean, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(e2.gaussian, e0.gaussian / 1.7**2, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(e2.mean, e0.mean / 1.7, rtol=1e-8, atol=1e-11)


def test_jet_options_and_errors():
    s = model_surface(PRESETS["A"], 10, None)
    assert jet_curvature(s.vertices, s.faces, rings=3, degree=2).method == "jet(rings=3, degree=2)"
    with pytest.raises(ValueError, match="degree must be 2 to 5"):
        jet_curvature(s.vertices, s.faces, rings=2, degree=7)
    with pytest.raises(ValueError, match="unknown curvature method 'best'"):
        estimate_curvature(s.vertices, s.faces, "best")
    with pytest.raises(ValueError, match="bad option"):
        estimate_curvature(s.vertices, s.faces, "edge", rings=3)


def test_topology_is_remembered_by_content_never_stale():
    import lbcore.curvature.estimators as C

    _, faces = disk_mesh(12)
    n = int(faces.max()) + 1
    first = C._neighbourhoods(faces, n, 2)
    np.testing.assert_array_equal(first, C.ring_neighbourhoods(faces, n, 2))
    assert not first.flags.writeable  # shared: nobody may change it
    assert C._neighbourhoods(faces.copy(), n, 2) is first  # same content, same array
    other = faces[:, [0, 2, 1]].copy()  # the same triangles, other orientation
    other[0] = [0, 1, 2] if not np.array_equal(faces[0], [0, 1, 2]) else [0, 2, 3]
    again = C._neighbourhoods(other, n, 2)
    assert again is not first
    np.testing.assert_array_equal(again, C.ring_neighbourhoods(other, n, 2))
    assert C._neighbourhoods(faces, n, 3).shape[1] > first.shape[1]  # rings are in the key


@pytest.mark.parametrize("degree", [2, 3, 4, 5])
def test_normal_equations_from_moments_match_the_monomials(degree):
    import lbcore.curvature.estimators as C

    rng = np.random.default_rng(degree)
    u, v, w = rng.uniform(-1.2, 1.2, (3, 50, 40))
    weight = rng.uniform(0, 1, (50, 40))
    basis = C._monomials(u, v, degree).transpose(1, 0, 2)
    a, c = C._EXPONENTS[degree]
    np.testing.assert_allclose(basis, u[:, None] ** a[:, None] * v[:, None] ** c[:, None],
                               rtol=1e-13)
    gram, rhs = C._normal_equations(u, v, w, weight, degree)
    wbasis = basis * weight[:, None, :]
    np.testing.assert_allclose(gram, wbasis @ basis.transpose(0, 2, 1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rhs, wbasis @ w[:, :, None], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("degree, rings", [(2, 2), (3, 3), (4, 5), (5, 4)])
def test_compiled_jet_fits_match_numpys(degree, rings):
    # The kernel solves the same normal equations (its sums in another order, Cholesky
    # instead of LU): the same derivatives to round-off, rim vertices included.
    import lbcore.curvature.estimators as C

    s = model_surface(PRESETS["A"], 40, 80.0, seed=4)
    v, f = s.vertices, s.faces
    compiled, _, count = C._fit_jets(v, f, rings, degree, 1.0)
    reference, _, count_np = C._fit_jets(v, f, rings, degree, 1.0, compiled=False)
    assert np.array_equal(count, count_np)
    scale = np.abs(reference).max(axis=0)
    assert np.abs(compiled - reference).max(axis=0) @ (1 / scale) < 5 * 1e-9
    k1, h1 = C._graph_curvature(compiled)
    k2, h2 = C._graph_curvature(reference)
    np.testing.assert_allclose(k1, k2, rtol=0, atol=1e-10 * np.abs(k2).max())
    np.testing.assert_allclose(h1, h2, rtol=0, atol=1e-10 * np.abs(h2).max())


def test_the_kernels_small_solve_is_numpys_whether_definite_or_not():
    from lbcore.curvature.jet_kernel import _cholesky_solve, _solve

    rng = np.random.default_rng(7)
    x = rng.standard_normal((15, 15))
    for a in (x @ x.T + 0.1 * np.eye(15), x + x.T):  # positive definite, then indefinite
        rhs = rng.standard_normal(15)
        expected = np.linalg.solve(a, rhs)
        got, work = rhs.copy(), a.copy()
        _solve(work, got, 15, np.empty(15))
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
    # a failed Cholesky leaves the matrix and the right-hand side as they were
    a, rhs = x + x.T, rng.standard_normal(15)
    work, b = a.copy(), rhs.copy()
    assert not _cholesky_solve(work, b, 15, np.empty(15))
    assert np.array_equal(work, a) and np.array_equal(b, rhs)
