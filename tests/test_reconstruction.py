"""Reconstruction with three bases and two targets (lbcore.reconstruction) and its CLI."""

import json

import numpy as np
import pytest

from lbcore import Settings, analyze
from lbcore.analysis import build_surface
from lbcore.cli import main
from lbcore.eigen import solve_eigenbasis
from lbcore.fit import ConicFit, fit_conic
from lbcore.mesh import boundary_vertices, disk_mesh
from lbcore.operators import assemble
from lbcore.reconstruction import (
    BASES,
    TARGETS,
    harmonic_extension,
    prepare,
    reconstruction_errors,
)


@pytest.fixture(scope="module")
def noisy():
    """Test A at 80 dB on 1,257 vertices, and its noise-free twin."""
    s = Settings(grid=20, snr_db=80.0)
    return build_surface(s), build_surface(s.with_changes(snr_db=None))


@pytest.fixture(scope="module")
def prepared(noisy):
    surf, _ = noisy
    solved = {}
    for condition in ("neumann", "dirichlet"):  # two eigensolves for the six
        ops = assemble(surf.vertices, surf.faces, condition)
        solved[condition] = ops, solve_eigenbasis(ops, 50, "arpack")
    out = {}
    for b in BASES:
        ops, eig = solved["neumann" if b == "neumann" else "dirichlet"]
        for t in TARGETS:
            out[(b, t)] = prepare(surf.vertices, surf.faces, b, t, 50, operators=ops,
                                  eigenbasis=eig)
    return out


def test_harmonic_extension_reproduces_a_linear_function_exactly():
    xy, faces = disk_mesh(10)
    v = np.column_stack([xy, np.zeros(len(xy))])  # flat: the cotangent Laplacian is exact
    c = assemble(v, faces).stiffness
    b = boundary_vertices(faces)
    linear = np.column_stack([2.0 * xy[:, 0] - 3.0 * xy[:, 1] + 0.5, -xy[:, 1]])
    field = linear.copy()
    inner = np.setdiff1d(np.arange(len(v)), b)
    field[inner] = 99.0  # only the rim values are read
    np.testing.assert_allclose(harmonic_extension(c, b, field), linear, atol=1e-12)
    np.testing.assert_allclose(harmonic_extension(c, b, field[:, 0]), linear[:, 0], atol=1e-12)
    # and it is discrete-harmonic inside on a curved mesh too
    curved = np.column_stack([xy, 0.05 * (xy**2).sum(axis=1)])
    cc = assemble(curved, faces).stiffness
    h = harmonic_extension(cc, b, curved[:, 2])
    np.testing.assert_allclose((cc @ h)[inner], 0.0, atol=1e-12)
    np.testing.assert_array_equal(h[b], curved[b, 2])


def test_harmonic_extension_rejects_bad_input():
    xy, faces = disk_mesh(4)
    c = assemble(np.column_stack([xy, np.zeros(len(xy))]), faces).stiffness
    with pytest.raises(ValueError, match="at least one boundary vertex"):
        harmonic_extension(c, np.array([], int), np.zeros(len(xy)))
    with pytest.raises(ValueError, match="rows"):
        harmonic_extension(c, boundary_vertices(faces), np.zeros(3))


@pytest.mark.parametrize("target", TARGETS)
def test_the_boundary_basis_keeps_the_rim_values_for_every_k(noisy, prepared, target):
    surf, _ = noisy
    rec = prepared[("boundary", target)]
    b = boundary_vertices(surf.faces)
    for k in range(1, rec.k_max + 1):
        np.testing.assert_allclose(rec.positions(k)[b], surf.vertices[b], rtol=0, atol=1e-12)


def test_dirichlet_modes_vanish_on_the_rim(noisy, prepared):
    surf, _ = noisy
    b = boundary_vertices(surf.faces)
    for basis in ("dirichlet", "boundary"):
        rec = prepared[(basis, "coordinates")]
        assert rec.eigenbasis.vectors.shape == (surf.n_vertices, 50)
        assert np.all(rec.eigenbasis.vectors[b] == 0.0)
        assert np.all(rec.eigenbasis.values > 0)
    rec = prepared[("dirichlet", "coordinates")]
    assert np.all(rec.positions(50)[b] == 0.0)  # so the rim of the coordinates is lost
    np.testing.assert_array_equal(prepared[("neumann", "coordinates")].offset, 0.0)


@pytest.mark.parametrize("basis", BASES)
def test_the_residual_of_an_exact_sphere_is_the_sphere_for_any_k(basis):
    radius = 7.8
    xy, faces = disk_mesh(10)
    r2 = (xy**2).sum(axis=1)
    sphere = np.column_stack([xy, radius - np.sqrt(radius**2 - r2)])  # a sag map
    rec = prepare(sphere, faces, basis, "residual", 20, solver="dense")
    assert rec.base.radius == pytest.approx(radius, rel=1e-10)
    assert rec.base.facing == -1.0
    for k in (1, 2, 7, 20):
        np.testing.assert_allclose(rec.positions(k), sphere, rtol=0, atol=1e-10)


@pytest.mark.parametrize("basis", BASES)
def test_the_residual_of_an_exact_conic_over_a_conic_is_the_conic_for_any_k(basis):
    xy, faces = disk_mesh(10)
    true = ConicFit(np.array([0.3, -0.2, 10.0]), 7.8, -0.27, 1.0, 0.0, 0)
    conic = np.column_stack([xy, np.zeros(len(xy))])
    conic[:, 2] = true.height(conic)
    rec = prepare(conic, faces, basis, "residual", 20, base="conic", solver="dense")
    assert rec.base.radius == pytest.approx(7.8, rel=1e-9)
    assert rec.base.asphericity == pytest.approx(-0.27, abs=1e-9)
    for k in (1, 5, 20):
        np.testing.assert_allclose(rec.positions(k), conic, rtol=0, atol=1e-10)
    # over a sphere the same surface leaves a residual: the asphericity
    over_sphere = prepare(conic, faces, basis, "residual", 20, solver="dense")
    assert np.abs(over_sphere.positions(1) - conic).max() > 1e-3


def test_fit_conic_recovers_either_orientation_and_rejects_bad_input():
    xy, _ = disk_mesh(12)
    true = ConicFit(np.array([-0.4, 0.1, 3.0]), 7.6, -0.4, 1.0, 0.0, 0)
    p = np.column_stack([xy, np.zeros(len(xy))])
    p[:, 2] = true.height(p)
    for flip in (1.0, -1.0):
        q = p * np.array([1.0, 1.0, flip])
        fit = fit_conic(q, weights=np.full(len(q), 2.0))
        assert fit.sign == flip and fit.rms < 1e-12
        np.testing.assert_allclose(fit.apex, true.apex * np.array([1, 1, flip]), atol=1e-9)
        assert fit.radius == pytest.approx(7.6, rel=1e-9)
        assert fit.asphericity == pytest.approx(-0.4, abs=1e-9)
    with pytest.raises(ValueError, match="at least 5 finite points"):
        fit_conic(p[:4])
    assert np.isnan(true.height(np.array([[20.0, 0.0, 0.0]]))[0])  # past its rim


#: Test A, 80 dB, 1,257 vertices (rim on the circle): (overall, interior, rim) µm at
#: k = 5, 25, 50, against the noise-free surface (measured with the dense solver; ARPACK agrees).
GOLDEN = {
    ("neumann", "coordinates"): [(628.831, 534.067, 885.416), (139.949, 102.881, 217.513),
                                 (94.558, 64.832, 157.546)],
    ("dirichlet", "coordinates"): [(6732.418, 4896.223, 11293.698),
                                   (4660.081, 1835.639, 9295.188),
                                   (4155.971, 1140.73, 8378.487)],
    ("boundary", "coordinates"): [(74.599, 80.064, 49.407), (11.896, 12.486, 9.761),
                                  (7.323, 7.798, 5.292)],
    ("neumann", "residual"): [(19.155, 20.954, 8.141), (13.893, 15.206, 6.079),
                              (8.89, 9.56, 5.257)],
    ("dirichlet", "residual"): [(19.27, 19.902, 15.065), (12.693, 12.015, 13.4),
                                (9.41, 7.694, 12.45)],
    ("boundary", "residual"): [(17.639, 19.571, 4.628), (10.976, 12.056, 4.697),
                               (6.742, 7.404, 2.9)],
}


@pytest.mark.parametrize(("basis", "target"), list(GOLDEN))
def test_golden_errors_on_a_small_mesh(noisy, prepared, basis, target):
    surf, ref = noisy
    rec = prepared[(basis, target)]
    assert rec.eigenbasis.solver == "arpack"
    for k, want in zip((5, 25, 50), GOLDEN[(basis, target)], strict=True):
        e = reconstruction_errors(rec.positions(k), ref.vertices, surf.xy)
        got = (e["rms_um"], e["interior_rms_um"], e["rim_rms_um"])
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=2e-3)


def test_the_boundary_basis_answers_the_rim_artifact(noisy, prepared):
    surf, ref = noisy
    today = reconstruction_errors(prepared[("neumann", "coordinates")].positions(50),
                                  ref.vertices, surf.xy)
    assert today["rim_rms_um"] > 2 * today["interior_rms_um"]  # the rim artifact
    for target in TARGETS:
        e = reconstruction_errors(prepared[("boundary", target)].positions(50),
                                  ref.vertices, surf.xy)
        assert e["rim_rms_um"] <= e["interior_rms_um"]
        assert e["rms_um"] * 5 < today["rms_um"]


def test_residual_keeps_x_and_y_and_place_matches_positions(noisy, prepared):
    surf, _ = noisy
    rec = prepared[("neumann", "residual")]
    p = rec.positions(10)
    np.testing.assert_array_equal(p[:, :2], surf.vertices[:, :2])
    np.testing.assert_array_equal(rec.place(rec.field(10)), p)
    assert rec.field(10).shape == (surf.n_vertices, 1)
    with pytest.raises(ValueError, match="k must be an integer from 1 to 50"):
        rec.field(51)


def test_errors_position_and_z_and_the_masks():
    xy = np.array([[0.0, 0.0], [4.5, 0.0], [0.0, 4.6], [3.0, 4.0]])  # r = 0, 4.5, 4.6, 5
    ref = np.zeros((4, 3))
    rebuilt = np.array([[0.003, 0.004, 0.0], [0.0, 0.0, 0.002], [0.0, 0.0, 0.001],
                        [0.001, 0.0, 0.0]])
    e = reconstruction_errors(rebuilt, ref, xy)
    assert e["interior_rms_um"] == pytest.approx(np.sqrt((25 + 4) / 2))
    assert e["rim_rms_um"] == pytest.approx(np.sqrt((1 + 1) / 2))
    assert e["rms_um"] == pytest.approx(np.sqrt(31 / 4))
    z = reconstruction_errors(rebuilt, ref, xy, "z")
    assert z["interior_rms_um"] == pytest.approx(np.sqrt(2)) and z["rim_rms_um"] == 0.5 ** 0.5
    with pytest.raises(ValueError, match="error kind"):
        reconstruction_errors(rebuilt, ref, xy, "normal")
    with pytest.raises(ValueError, match="same vertices"):
        reconstruction_errors(rebuilt[:3], ref, xy)


def test_prepare_rejects_unknown_choices(noisy):
    surf, _ = noisy
    with pytest.raises(ValueError, match="basis must be one of"):
        prepare(surf.vertices, surf.faces, "robin")
    with pytest.raises(ValueError, match="target must be one of"):
        prepare(surf.vertices, surf.faces, "neumann", "normals")
    with pytest.raises(ValueError, match="base must be one of"):
        prepare(surf.vertices, surf.faces, "neumann", "residual", base="torus")


def test_analysis_offers_every_basis_and_target():
    a = analyze(Settings(grid=12, snr_db=80.0, k=30))
    np.testing.assert_allclose(a.reconstruction(30, "neumann"), a.reconstruction(30),
                               atol=1e-12)
    rec = a.reconstructor("boundary", "residual")
    assert rec is a.reconstructor("boundary", "residual")  # solved once, kept
    assert rec.k_max == 30
    b = boundary_vertices(a.surface.faces)
    np.testing.assert_allclose(a.reconstruction(7, "boundary", "residual")[b],
                               a.surface.vertices[b], atol=1e-12)
    d = analyze(Settings(grid=12, k=20, boundary="dirichlet"))
    assert np.all(d.reconstruction(20)[b] == 0.0)  # its own modes by default


def test_cli_reconstruct_json(capsys):
    assert main(["reconstruct", "--grid", "12", "--snr", "80", "--k", "5,10,25",
                 "--basis", "boundary", "--target", "residual", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_vertices"] == 441 and report["basis"] == "boundary"
    assert report["target"] == "residual" and report["reference"] == "noise-free"
    assert report["error"] == "position" and report["base_radius_mm"] > 7
    assert report["base"] == "sphere" and "base_asphericity" not in report
    assert [row["k"] for row in report["rows"]] == [5, 10, 25]
    for row in report["rows"]:
        assert set(row) == {"k", "rms_um", "interior_rms_um", "rim_rms_um"}
        assert 0 < row["rim_rms_um"] < row["interior_rms_um"]
    assert report["rows"][2]["rms_um"] < report["rows"][0]["rms_um"]


def test_cli_reconstruct_conic(capsys):
    assert main(["reconstruct", "--grid", "12", "--snr", "80", "--k", "10", "--target",
                 "residual", "--base", "conic", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["base"] == "conic" and -0.5 < report["base_asphericity"] < 0
    assert main(["reconstruct", "--grid", "12", "--k", "10", "--target", "residual",
                 "--base", "conic"]) == 0
    assert "target residual over the conic" in capsys.readouterr().out


def test_cli_reconstruct_text_and_defaults(capsys):
    assert main(["reconstruct", "--grid", "16", "--error", "z"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "basis neumann, target coordinates" in lines[0] and "of the z" in lines[0]
    assert [int(line.split()[0]) for line in lines[2:]] == [5, 10, 25, 50, 100, 300]


@pytest.mark.parametrize(("args", "words"), [
    (["--k", "5,0"], "at least 1"),
    (["--k", "5,2.5"], "comma-separated integers"),
    (["--k", "5,,6"], "comma-separated numbers"),
    (["--k", "5000"], "k must be an integer from 1 to 440"),
    (["--basis", "robin"], "invalid choice"),
    (["--target", "normals"], "invalid choice"),
    (["--base", "torus"], "invalid choice"),
])
def test_cli_reconstruct_bad_input(capsys, args, words):
    assert _status(["reconstruct", "--grid", "12", *args]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def _status(argv):
    """``main``'s exit status, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code
