"""Zernike polynomials (OSA/ANSI, unit RMS), fits, coefficient files and compare-bases."""

import json
import math

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

from lbcore.cli import main
from lbcore.io.zernike import parse, read, write
from lbcore.zernike import (
    fit_zernike,
    j_to_nm,
    modes_for_order,
    nm_to_j,
    radial,
    truncation_residuals,
    zernike_basis,
)


def polar_quadrature(n_r=40, n_t=96):
    x, w = leggauss(n_r)
    r = (x + 1) / 2
    t = np.linspace(0, 2 * np.pi, n_t, endpoint=False)
    rr, tt = np.meshgrid(r, t, indexing="ij")
    weights = (w / 2 * r)[:, None] * (2 * np.pi / n_t) * np.ones_like(tt)
    return (rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel(), weights.ravel()


def test_ansi_single_index_table():
    table = [(0, 0), (1, -1), (1, 1), (2, -2), (2, 0), (2, 2), (3, -3), (3, -1), (3, 1), (3, 3),
             (4, -4), (4, -2), (4, 0)]
    assert [j_to_nm(j) for j in range(len(table))] == table
    assert all(nm_to_j(n, m) == j for j in range(500) for n, m in [j_to_nm(j)])
    with pytest.raises(ValueError, match="not a Zernike term"):
        nm_to_j(3, 0)


def test_closed_forms():
    rho = np.linspace(0, 1, 11)
    np.testing.assert_allclose(radial(4, 0, rho), 6 * rho**4 - 6 * rho**2 + 1, atol=1e-14)
    np.testing.assert_allclose(radial(5, 1, rho), 10 * rho**5 - 12 * rho**3 + 3 * rho, atol=1e-14)
    x, y = np.array([0.3, -0.5]), np.array([0.4, 0.2])
    z = zernike_basis(x, y, 13, 1.0)
    r2 = x * x + y * y
    np.testing.assert_allclose(z[:, 4], math.sqrt(3) * (2 * r2 - 1), atol=1e-14)  # defocus
    np.testing.assert_allclose(z[:, 5], math.sqrt(6) * (x * x - y * y), atol=1e-14)  # astig
    np.testing.assert_allclose(z[:, 3], math.sqrt(6) * 2 * x * y, atol=1e-14)
    np.testing.assert_allclose(z[:, 1], 2 * y, atol=1e-14)
    np.testing.assert_allclose(z[:, 12], math.sqrt(5) * (6 * r2**2 - 6 * r2 + 1), atol=1e-14)


def test_unit_rms_orthonormal_over_the_disc():
    x, y, w = polar_quadrature()
    n = modes_for_order(15)
    z = zernike_basis(x, y, n, 1.0)
    gram = (z * w[:, None]).T @ z / np.pi
    assert np.abs(gram - np.eye(n)).max() < 1e-12


def test_a_surface_from_known_coefficients_gives_them_back(tmp_path):
    rng = np.random.default_rng(3)
    coef = {j: float(c) for j, c in enumerate(rng.normal(0, 0.5, 28)) if j % 3}
    path = tmp_path / "w.zer"
    write(path, coef, 3.0, comment="test", by="nm")
    surf = read(path, grid=30)
    xy = surf.xy
    got = fit_zernike(xy[:, 0], xy[:, 1], surf.fields["wavefront"], 36, 3.0)
    for j in range(36):
        want = coef.get(j, 0.0)
        assert got.coefficients[j] == pytest.approx(want, rel=1e-6, abs=1e-9)
    assert got.rms_residual < 1e-9
    np.testing.assert_allclose(surf.vertices[:, 2] * 1000, surf.fields["wavefront"])


def test_truncation_residuals_are_the_nested_fits():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1, 1, (2, 800))
    f = np.exp(x) * np.cos(2 * y)
    res = truncation_residuals(x, y, f, 10, 1.5)
    for n in (1, 4, 10):
        fit = fit_zernike(x, y, f, n, 1.5)
        np.testing.assert_allclose(res[:, n - 1], f - fit.evaluate(x, y), atol=1e-10)


@pytest.mark.parametrize("text, words", [
    ("j c\n4 1.0\n", "pupil_radius_mm"),
    ("pupil_radius_mm: 3\n", "no coefficients"),
    ("pupil_radius_mm: 3\n4 1.0\n4 2.0\n", "line 3: term j=4"),
    ("pupil_radius_mm: 3\n3 0 1.0\n", "line 2: .*not a Zernike term"),
    ("pupil_radius_mm: 3\n4 abc\n", "line 2: 'abc' is not a number"),
    ("pupil_radius_mm: -3\n4 1\n", "pupil radius must be > 0"),
    ("pupil_radius_mm: 3\nunits: inch\n4 1\n", "units"),
    ("pupil_radius_mm: 3\n4 1 2 3\n", "line 2: expected"),
])
def test_bad_coefficient_files_name_the_problem(text, words):
    with pytest.raises(ValueError, match=words):
        parse(text, "f.zer")


def test_coefficient_file_formats_agree():
    a = parse("# x\npupil_radius_mm = 2.5\nunits: nm\nn m c\n2 0 1200\n3 -1, -300\n")
    b = parse("pupil_radius_mm: 2.5\nindex: j\n4 1.2\n7 -0.3\n")
    assert a.pupil_radius == b.pupil_radius == 2.5
    assert a.coefficients == pytest.approx(b.coefficients)


def test_the_shipped_sample_reads():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "resources" / "samples" / "wavefront.zer"
    surf = read(path, grid=20)
    assert surf.n_vertices == 1257 and np.isfinite(surf.fields["wavefront"]).all()


def test_compare_bases_json_and_plot(tmp_path, capsys):
    png = tmp_path / "c.png"
    assert main(["compare-bases", "--grid", "16", "--max-coefficients", "10", "--json",
                 "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["counts"] == list(range(1, 11))
    for key in ("zernike_rms", "lb_rms", "zernike_rim_rms", "lb_rim_rms"):
        assert set(out[key]) == {"elevation", "bfs_elevation", "gaussian", "mean",
                                 "axial_power"}
        for values in out[key].values():
            assert len(values) == 10 and all(v >= 0 for v in values)
            assert all(b <= a + 1e-9 for a, b in zip(values, values[1:], strict=False)) \
                or key.endswith("rim_rms")  # overall errors never grow with n
    # one coefficient each: Zernike's piston and LB's φ0 are both the weighted mean
    for t in out["zernike_rms"]:
        assert out["zernike_rms"][t][0] == pytest.approx(out["lb_rms"][t][0], rel=1e-9)
    assert png.stat().st_size > 10_000


def test_compare_bases_rejects_zero_coefficients(capsys):
    assert main(["compare-bases", "--grid", "8", "--max-coefficients", "0"]) == 2
    assert "max-coefficients" in capsys.readouterr().err
