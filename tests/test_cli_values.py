"""Negative components in the CLI's comma lists (``--rotate -10,30,60``) are values."""

import numpy as np
import pytest

from lbcore.analysis import Settings, build_surface
from lbcore.cli import build_parser, main


def _status(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize(("tokens", "rotate", "translate"), [
    (["--rotate", "-10,30,60", "--translate", "-1,2,0.5"], (-10, 30, 60), (-1, 2, 0.5)),
    (["--rotate=-10,-30,-60", "--translate", "-.5,-2e-1,-1E+1"], (-10, -30, -60),
     (-0.5, -0.2, -10)),
    (["--translate", "-1, 2, 3", "--rotate", "-0,0,0"], (0, 0, 0), (-1, 2, 3)),
])
def test_negative_first_components_parse(tokens, rotate, translate):
    for command in ("analyze", "reconstruct"):
        args = build_parser().parse_args([command, "--grid", "8", *tokens])
        assert args.rotate == rotate and args.translate == translate


def test_every_comma_list_and_number_takes_a_leading_minus():
    p = build_parser()
    assert p.parse_args(["curvature-table", "--snrs", "-5,clean"]).snrs == "-5,clean"
    assert p.parse_args(["curvature-table", "--grids", "-4,8"]).grids == "-4,8"
    assert p.parse_args(["analyze", "--snr", "-5.5"]).snr == -5.5
    assert p.parse_args(["reconstruct", "--k", "-5,10"]).k == (-5, 10)
    assert p.parse_args(["analyze", "--set", "x0=-0.5"]).sets == [("x0", -0.5)]


def test_analyze_with_negative_motion_moves_the_surface(tmp_path):
    out = tmp_path / "moved.npz"
    assert main(["analyze", "--grid", "8", "--k", "5", "--rotate", "-10,30,60",
                 "--translate", "-1,2,0.5", "--out", str(out)]) == 0
    want = build_surface(Settings(grid=8, rotate=(-10.0, 30.0, 60.0),
                                  translate=(-1.0, 2.0, 0.5))).vertices
    plain = build_surface(Settings(grid=8)).vertices
    with np.load(out) as data:
        np.testing.assert_allclose(data["vertices"], want, atol=1e-12)
    # the motion really happened: the centroid moved by the translation, the shape is rigid
    assert np.abs(want - plain).max() > 0.5
    np.testing.assert_allclose(np.linalg.norm(want[1:] - want[0], axis=1),
                               np.linalg.norm(plain[1:] - plain[0], axis=1), atol=1e-12)


def test_negative_values_that_are_wrong_get_one_line(capsys):
    cases = [
        (["analyze", "--grid", "8", "--rotate", "-10,30"], "three comma-separated numbers"),
        (["analyze", "--grid", "8", "--scale", "-2"], "scale = -2 is outside the allowed range"),
        (["reconstruct", "--grid", "8", "--k", "-5,10"], "at least 1"),
        (["analyze", "--grid", "8", "--translate", "-1,x,0"], "'x' is not a number"),
    ]
    for argv, words in cases:
        assert _status(argv) == 2
        err = capsys.readouterr().err
        assert words in err and "expected one argument" not in err
        assert len(err.strip().splitlines()) == 1


def test_an_unknown_option_is_still_an_option(capsys):
    assert _status(["analyze", "--grid", "8", "-x"]) == 2
    assert "unrecognized arguments: -x" in capsys.readouterr().err


def test_every_viewer_preset_name_is_a_cli_preset_and_moves_as_in_the_viewer():
    from app.state import VIEWER_PRESETS
    from lbcore.cli.options import surface_settings

    def settings(*tokens):
        return surface_settings(build_parser().parse_args(["analyze", "--grid", "8", *tokens]))

    for name in VIEWER_PRESETS:
        settings("--preset", name)  # every name the viewer offers parses
    b = settings("--preset", "fig6-B")
    assert (b.rotate, b.translate, b.scale) == ((45.0, 0.0, 0.0), (0.4, 0.0, 0.0), 1.0)
    assert settings("--preset", "fig6-C").scale == 1.005
    # an explicit option wins over the preset's motion, the rest of the motion stays
    mixed = settings("--preset", "fig6-B", "--rotate", "0,0,10")
    assert (mixed.rotate, mixed.translate) == ((0.0, 0.0, 10.0), (0.4, 0.0, 0.0))
    plain = settings()
    assert (plain.rotate, plain.translate, plain.scale) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)


def test_a_preset_with_an_input_file_is_one_line(tmp_path, capsys):
    assert _status(["analyze", "--input", str(tmp_path / "x.csv"), "--preset", "fig5-A"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--preset" in err
