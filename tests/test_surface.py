import numpy as np
import pytest

from lbcore.model import PRESETS
from lbcore.surface import awgn_sigma, euler_rotation, model_surface, moved, scaled


def test_awgn_default_is_zero_dbw():
    z = np.full(10, 10.0)
    assert awgn_sigma(z, 90.0) == pytest.approx(10**-4.5)
    assert awgn_sigma(z, 70.0, "measured") == pytest.approx(10.0 * 10**-3.5)


def test_noise_is_seeded_and_has_the_right_level():
    p = PRESETS["A"]
    a = model_surface(p, 80, 70.0, seed=3)
    b = model_surface(p, 80, 70.0, seed=3)
    c = model_surface(p, 80, 70.0, seed=4)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert not np.array_equal(a.vertices, c.vertices)
    noise = a.vertices[:, 2] - a.fields["elevation_exact"]
    assert noise.std() == pytest.approx(10**-3.5, rel=0.02)
    assert abs(noise.mean()) < 5 * 10**-3.5 / np.sqrt(len(noise))
    np.testing.assert_array_equal(a.vertices[:, :2], b.vertices[:, :2])  # only z is noisy


def test_bad_noise_arguments():
    with pytest.raises(ValueError, match="SNR mode"):
        awgn_sigma(np.ones(3), 80, "peak")
    with pytest.raises(ValueError, match="finite"):
        awgn_sigma(np.ones(3), float("inf"))


def test_euler_rotation_is_proper_and_composes_x_then_y_then_z():
    r = euler_rotation(10.0, 20.0, 30.0)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(euler_rotation(90, 0, 0) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(euler_rotation(0, 0, 90) @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_motion_and_scaling_keep_fields_consistent():
    s = model_surface(PRESETS["A"], 10, 80.0, seed=1)
    m = moved(s, euler_rotation(45, 0, 0), np.array([0.4, 0, 0]))
    d0 = np.linalg.norm(s.vertices[1:] - s.vertices[:-1], axis=1)
    d1 = np.linalg.norm(m.vertices[1:] - m.vertices[:-1], axis=1)
    np.testing.assert_allclose(d0, d1, rtol=1e-13)
    c = scaled(s, 1.005)
    np.testing.assert_allclose(c.vertices, 1.005 * s.vertices)
    np.testing.assert_allclose(c.fields["gaussian_curvature_exact"],
                               s.fields["gaussian_curvature_exact"] / 1.005**2)
    np.testing.assert_allclose(c.fields["thickness"], 1.005 * s.fields["thickness"])
    with pytest.raises(ValueError, match="scale factor"):
        scaled(s, 0.0)
    with pytest.raises(ValueError, match="proper rotation"):
        moved(s, -np.eye(3), np.zeros(3))
