import numpy as np
import pytest

from lbcore.fit import fit_sphere


def cap(radius, n=400, half_width=4.0, seed=0):
    xy = np.random.default_rng(seed).uniform(-half_width, half_width, (n, 2))
    sag = radius - np.sqrt(radius**2 - (xy**2).sum(axis=1))
    return np.column_stack([xy, sag])


def test_sphere_fit_returns_the_sphere_of_a_sag_map():
    pts = cap(7.8)
    fit = fit_sphere(pts)
    assert fit.radius == pytest.approx(7.8, abs=1e-10)
    np.testing.assert_allclose(fit.centre, [0, 0, 7.8], atol=1e-10)
    assert fit.rms < 1e-12 and fit.facing == -1.0
    assert np.abs(fit.elevation(pts)).max() < 1e-12


def test_sphere_fit_is_the_same_far_from_the_origin_and_flipped():
    pts = cap(7.8) * [1, 1, -1] + [1e6, -2e6, 3e6]
    fit = fit_sphere(pts)
    assert fit.radius == pytest.approx(7.8, abs=1e-7) and fit.facing == 1.0
    np.testing.assert_allclose(fit.centre, [1e6, -2e6, 3e6 - 7.8], atol=1e-6)


def test_a_protrusion_is_positive_elevation_and_the_fixed_radius_is_kept():
    pts = cap(7.8)
    bump = 0.01 * np.exp(-(pts[:, :2] ** 2).sum(axis=1))
    pts[:, 2] -= bump  # less sag: the surface comes forward
    fit = fit_sphere(pts, radius=7.8)
    assert fit.radius == 7.8
    elev = fit.elevation(pts)
    centre = np.argmin((pts[:, :2] ** 2).sum(axis=1))
    assert elev[centre] > 0.005


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.full((10, 3), np.nan), np.zeros((5, 2))])
def test_sphere_fit_refuses_bad_points(bad):
    with pytest.raises(ValueError):
        fit_sphere(bad)
