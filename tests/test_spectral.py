"""Reconstruction, spectra and the shape-DNA."""

import dataclasses

import numpy as np
import pytest

from lbcore import Settings, analyze
from lbcore.eigen import solve_eigenbasis
from lbcore.spectral import project, reconstruct, shape_dna


def test_reconstruction_error_falls_with_k_and_is_exact_with_all_modes():
    a = analyze(Settings(grid=8, snr_db=80.0, k=5))
    n = a.surface.n_vertices
    full = solve_eigenbasis(a.operators, n - 1, "dense")
    # add the last mode by a dense solve of everything
    import scipy.linalg as sla

    vals, vecs = sla.eigh(a.operators.stiffness.toarray(), np.diag(a.mass))
    coef = project(vecs, a.mass, a.surface.vertices)
    np.testing.assert_allclose(reconstruct(vecs, coef, n), a.surface.vertices, atol=1e-10)
    np.testing.assert_allclose(vals[: n - 1], full.values, atol=1e-10)
    errs = [np.sqrt(a.mass @ ((reconstruct(vecs, coef, k) - a.surface.vertices) ** 2).sum(1))
            for k in range(1, n + 1)]
    assert np.all(np.diff(errs) <= 1e-12)  # B-orthogonal projections: never worse with more modes


def test_first_mode_reconstructs_the_centroid(small_a):
    rec = small_a.reconstruction(1)
    centroid = small_a.mass @ small_a.surface.vertices / small_a.mass.sum()
    np.testing.assert_allclose(rec, np.broadcast_to(centroid, rec.shape), atol=1e-10)
    with pytest.raises(ValueError, match="k must be an integer from 1 to 60"):
        small_a.reconstruction(61)


def test_phi0_coefficient_is_mean_times_root_area(small_a):
    f = small_a.field("thickness")
    fhat = small_a.spectrum("thickness")
    area = small_a.mass.sum()
    assert fhat[0] == pytest.approx(small_a.mass @ f / np.sqrt(area), rel=1e-10)


def test_shape_dna_ignores_signs_and_rotations_within_clusters():
    lam = np.array([0.0, 1.0, 2.0, 2.0 * (1 + 1e-9), 3.0, 4.0, 5.0, 9.0])
    f = np.array([2.0, 0.3, 0.4, -0.1, 0.2, 0.05, 0.1, 0.0])
    base = shape_dna(lam, f)
    flipped = shape_dna(lam, f * np.array([1, -1, 1, -1, -1, 1, -1, 1]))
    t = 0.7
    rot = f.copy()
    rot[2], rot[3] = np.cos(t) * f[2] - np.sin(t) * f[3], np.sin(t) * f[2] + np.cos(t) * f[3]
    np.testing.assert_allclose(flipped, base, rtol=1e-15)
    np.testing.assert_allclose(shape_dna(lam, rot), base, rtol=1e-8)
    # scaling: eigenvalues by 1/v², coefficients by one common factor
    np.testing.assert_allclose(shape_dna(lam / 1.3**2, 0.2 * f), base, rtol=1e-13)
    # far apart eigenvalues: exactly the paper's |f_i| / |f_0|
    np.testing.assert_allclose(base[[0, 3, 4]], np.abs(f[[1, 4, 5]]) / 2.0)


def test_shape_dna_length_and_errors():
    lam = np.linspace(0, 10, 11)
    f = np.ones(11)
    assert len(shape_dna(lam, f)) == 9  # λ9 · e^0.05 < λ10, λ10 itself is not
    with pytest.raises(ValueError, match="from 1 to 9"):
        shape_dna(lam, f, n=10)
    with pytest.raises(ValueError, match="zero mean"):
        shape_dna(lam, np.r_[0.0, f[1:]])


@pytest.mark.slow
def test_paper_invariance_distances_at_paper_scale():
    base = Settings(grid=80, snr_db=90.0, k=100)
    a = analyze(base)
    b = analyze(base.with_changes(rotate=(45.0, 0.0, 0.0), translate=(0.4, 0.0, 0.0)))
    b2 = analyze(base.with_changes(rotate=(0.0, 45.0, 0.0), translate=(0.4, 0.0, 0.0)))
    c = analyze(base.with_changes(scale=1.005))
    other_start = dataclasses.replace(a, eigenbasis=solve_eigenbasis(a.operators, 100, seed=99))
    for field in ("gaussian", "mean", "thickness"):
        for other in (b, b2, c, other_start):
            assert a.distance(other, field) <= 1e-10, field
    # and a real change of shape is far away
    d = analyze(base.with_changes(params=base.params.with_values(h0=0.25)))
    assert a.distance(d, "gaussian") > 1e-3


@pytest.mark.slow
def test_distance_is_continuous_along_the_deformation():
    base = Settings(grid=16, k=60)
    steps = np.linspace(0, 1, 21)
    ref = analyze(base)
    d = []
    for t in steps:
        p = base.params.with_values(h0=0.2 + 0.2 * t, sigma_x=0.5 + 1.5 * t, sigma_y=0.5 + 1.5 * t)
        d.append(ref.distance(analyze(base.with_changes(params=p)), "gaussian", n=40))
    d = np.array(d)
    assert d[0] == 0.0
    step = np.abs(np.diff(d))
    # A jump where eigenvalues cross would be a step far larger than both of its
    # neighbours; a smooth curve's steps change gradually.
    ratio = step[1:-1] / (np.maximum(step[:-2], step[2:]) + 1e-4)
    assert ratio.max() < 3.0, ratio


def test_truncation_adds_and_removes_modes_like_a_fresh_sum():
    from lbcore.spectral import Truncation

    rng = np.random.default_rng(4)
    vectors, coords = rng.standard_normal((500, 80)), rng.standard_normal((80, 3))
    t = Truncation(vectors, coords)
    for k in [5, 7, 6, 60, 59, 80, 1, 2, 40, 80, 79]:
        np.testing.assert_allclose(t(k), reconstruct(vectors, coords, k), atol=1e-12)
    with pytest.raises(ValueError, match="from 1 to 80"):
        t(81)
    # started from a reconstruction already made, it goes on from there
    start = reconstruct(vectors, coords, 30)
    t = Truncation(vectors, coords, 30, start)
    np.testing.assert_allclose(t(33), reconstruct(vectors, coords, 33), atol=1e-12)


def test_projections_read_coordinates_and_fields_in_one_product():
    from lbcore.spectral import projections

    rng = np.random.default_rng(5)
    vectors, mass = rng.standard_normal((300, 12)), rng.uniform(0.5, 1.5, 300)
    vertices = rng.standard_normal((300, 3))
    fields = {"a": rng.standard_normal(300), "b": rng.standard_normal(300)}
    p = projections(vectors, mass, vertices, fields, 40)  # k beyond the basis: clipped
    np.testing.assert_allclose(p.coords, project(vectors, mass, vertices), atol=1e-12)
    for name, values in fields.items():
        np.testing.assert_allclose(p.coefficients[name], project(vectors, mass, values),
                                   atol=1e-12)
    assert p.k == 12
    np.testing.assert_allclose(p.reconstruction, vectors @ p.coords, atol=1e-12)
    np.testing.assert_allclose(p.truncation(vectors)(5), reconstruct(vectors, p.coords, 5),
                               atol=1e-12)
