"""Gridded elevation text files: layouts, separators, units, missing markers, round trips."""

import numpy as np
import pytest

from lbcore.curvature import estimate_curvature, relative_rms
from lbcore.io import read_raw, read_surface
from lbcore.io.samples import sample_path, write_grid
from lbcore.model import PRESETS, evaluate, exact_curvature
from lbcore.resample import GridData, PointData
from lbcore.surface import model_surface

A = PRESETS["A"]


def model_z(x, y):
    return evaluate(A, x, y).z


def matrix_text(sep=",", comma=False, units="mm", missing="", radius=5.6, step=0.2):
    x = np.round(np.arange(-28, 29) * step, 10)
    fmt = (lambda v: f"{v:.10f}".replace(".", ",")) if comma else (lambda v: f"{v:.10f}")
    scale = 1e3 if units == "um" else 1.0
    lines = [sep + sep.join(fmt(v) for v in x)]
    for yv in x:
        cells = []
        for xv in x:
            cells.append(fmt(model_z(np.array([xv]), np.array([yv]))[0] * scale)
                         if np.hypot(xv, yv) <= radius else missing)
        lines.append(fmt(yv) + sep + sep.join(cells))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("sep, comma", [(",", False), (";", True), (";", False), ("\t", False),
                                        ("\t", True), (" ", False), (" ", True)])
def test_matrix_separators_and_decimal_marks(tmp_path, sep, comma):
    missing = "NaN" if sep == " " else ""
    f = tmp_path / "m.txt"
    f.write_text(matrix_text(sep, comma, missing=missing))
    raw = read_raw(f, "grid")
    assert isinstance(raw, GridData) and raw.fields["elevation"].shape == (57, 57)
    s = read_surface(f, grid=10, aperture=5.0)
    np.testing.assert_allclose(s.vertices[:, 2], model_z(s.vertices[:, 0], s.vertices[:, 1]),
                               atol=2e-4)


def test_units_and_missing_markers(tmp_path):
    f = tmp_path / "um.csv"
    f.write_text(matrix_text(units="um", missing="-1000"))
    s = read_surface(f, units="um", grid=10, aperture=5.0)
    np.testing.assert_allclose(s.vertices[:, 2], model_z(s.vertices[:, 0], s.vertices[:, 1]),
                               atol=2e-4)
    assert s.meta["aperture_mm"] == 5.0
    g = tmp_path / "m999.csv"
    g.write_text(matrix_text(missing="-999"))
    assert np.nanmin(read_raw(g).fields["elevation"]) == -999  # a number unless declared
    assert np.isnan(read_raw(g, missing=(-999.0,)).fields["elevation"]).sum() > 100
    s2 = read_surface(g, missing=[-999.0], grid=10)
    assert 5.2 < s2.meta["aperture_mm"] < 5.6


def test_default_aperture_is_the_complete_disc(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text(matrix_text(radius=4.0))
    s = read_surface(f, grid=10)
    # the nearest missing node is (4.0, 0.2) at 4.005 mm; less one cell diagonal (0.283 mm),
    # floored to 0.01 mm (the apex is a few µm off the origin)
    assert s.meta["aperture_mm"] == pytest.approx(3.72)
    apex = s.meta["centre_mm"]
    assert np.hypot(*apex) < 0.01  # test A's bump moves its apex 1.6 µm off the origin


def test_xyz_columns_on_a_lattice_are_a_grid_else_points(tmp_path):
    x = np.arange(-30, 31) * 0.2
    xx, yy = np.meshgrid(x, x)
    keep = np.hypot(xx, yy) <= 5.8
    pts = np.column_stack([xx[keep], yy[keep], model_z(xx[keep], yy[keep])])
    f = tmp_path / "c.csv"
    np.savetxt(f, pts, delimiter=",", header="x,y,z", comments="")
    assert isinstance(read_raw(f), GridData)
    rng = np.random.default_rng(1)
    pts[:, :2] += rng.uniform(-0.05, 0.05, (len(pts), 2))
    pts[:, 2] = model_z(pts[:, 0], pts[:, 1])
    np.savetxt(f, pts, delimiter=",")
    assert isinstance(read_raw(f), PointData)


def test_sample_grid_elevation():
    # 0.02 µm inside; up to 0.1 µm on the rim, where the quintic's 6-node support reaches
    # the filled band beyond the measured disc
    s = read_surface(sample_path("elevation_grid.csv"), grid=20)
    r = np.hypot(*s.xy.T)
    err = np.abs(s.vertices[:, 2] - model_z(s.vertices[:, 0], s.vertices[:, 1]))
    assert err[r < 0.9 * r.max()].max() < 2e-5 and err.max() < 1e-4


@pytest.mark.parametrize("grid, snr", [(40, 90.0), (80, None)])
def test_written_model_gives_the_model_paths_curvature_error(tmp_path, grid, snr):
    """Test A at 0.1 mm as a device writes it, read back: K and H errors within 10 %.

    The noise-free 20,081-vertex case is the hard one: the estimator's own error (0.05 % of
    K) is below what a bicubic spline of the 0.1 mm grid leaves (0.18 %).
    """
    f = write_grid(tmp_path / "a.csv", A, radius=5.8, half=6.0, digits=12)
    errors = {}
    for name in ("model", "file"):
        if name == "model":
            surf = model_surface(A, grid, snr_db=snr)
            xy = surf.xy
        else:
            base = read_surface(f, grid=grid, aperture=5.0, centre=(0.0, 0.0))
            z = base.vertices[:, 2]
            noise = (0.0 if snr is None else
                     np.random.default_rng(0).normal(0.0, 10 ** (-snr / 20), z.shape))
            surf = model_surface(A, grid, snr_db=snr)
            np.testing.assert_allclose(base.vertices[:, :2], surf.vertices[:, :2], atol=1e-12)
            verts = base.vertices.copy()
            verts[:, 2] = z + noise
            xy = base.xy
            surf = type(surf)(verts, base.faces, {}, None, xy)
        est = estimate_curvature(surf.vertices, surf.faces)
        exact = exact_curvature(evaluate(A, surf.vertices[:, 0], surf.vertices[:, 1]))
        mask = np.hypot(xy[:, 0], xy[:, 1]) < 4.5
        errors[name] = (relative_rms(est.gaussian, exact["gaussian"], mask),
                        relative_rms(est.mean, exact["mean"], mask))
    for m, r in zip(errors["model"], errors["file"], strict=True):
        assert abs(r - m) <= 0.10 * m, errors


def test_settings_input_with_noise_motion_and_scale():
    from lbcore.analysis import InputSpec, Settings, build_surface

    spec = InputSpec(str(sample_path("elevation_grid.csv")), aperture=5.0)
    clean = build_surface(Settings(grid=20, input=spec))
    noisy = build_surface(Settings(grid=20, input=spec, snr_db=90.0, seed=3))
    diff = noisy.vertices[:, 2] - clean.vertices[:, 2]
    assert abs(diff.std() / 10 ** (-90 / 20) - 1) < 0.1
    np.testing.assert_array_equal(noisy.vertices[:, :2], clean.vertices[:, :2])
    big = build_surface(Settings(grid=20, input=spec, scale=2.0))
    np.testing.assert_allclose(big.vertices, 2 * clean.vertices)
    np.testing.assert_allclose(big.fields["elevation"], 2 * clean.fields["elevation"])
    assert big.meta == clean.meta and big.meta["aperture_mm"] == 5.0
