"""The ``lbcore`` command line: ``analyze`` a surface, ``distance`` between two results.

Bad input exits with status 2 and one line on stderr; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from .analysis import FIELDS, Settings, analyze, load_npz
from .curvature import ESTIMATORS
from .eigen import DEFAULT_SOLVER, SOLVERS
from .mesh import DENSITIES, grid_for_density
from .model import PARAM_NAMES, PRESETS
from .operators import BOUNDARY_CONDITIONS
from .spectral import dna_distance

__all__ = ["main", "build_parser", "parse_assignment"]

log = logging.getLogger(__name__)


class UsageError(Exception):
    """A user mistake: reported as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} must be three comma-separated numbers")
    return tuple(_number(p) for p in parts)  # type: ignore[return-value]


def parse_assignment(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` for a model parameter (argparse type; raises ``ArgumentTypeError``)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r} must be NAME=VALUE")
    name, value = text.split("=", 1)
    name = name.strip().lower()
    if name not in PARAM_NAMES:
        raise argparse.ArgumentTypeError(
            f"unknown parameter {name!r}; allowed: {', '.join(PARAM_NAMES)}"
        )
    return name, _number(value)


def _curvature_option(text: str) -> tuple[str, float]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r} must be NAME=VALUE")
    name, value = text.split("=", 1)
    number = _number(value)
    return name.strip(), int(number) if number.is_integer() else number


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lbcore``."""
    parser = _Parser(prog="lbcore", description="Laplace-Beltrami shape analysis of corneas.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    a = sub.add_parser("analyze", help="analyse one model surface")
    a.add_argument("--preset", default="A", choices=sorted(PRESETS), help="parameter preset")
    a.add_argument("--set", dest="sets", action="append", type=parse_assignment, default=[],
                   metavar="NAME=VALUE", help=f"change a parameter ({', '.join(PARAM_NAMES)})")
    dens = a.add_mutually_exclusive_group()
    dens.add_argument("--density", type=int, help=f"vertices: {', '.join(map(str, DENSITIES))}")
    dens.add_argument("--grid", type=int, help="lattice steps across the radius (2-400)")
    a.add_argument("--snr", type=_number, help="awgn noise, dB (default: no noise)")
    a.add_argument("--snr-mode", default="default", choices=["default", "measured"])
    a.add_argument("--seed", type=int, default=0, help="noise and start-vector seed")
    a.add_argument("--rotate", type=_triple, default=(0.0, 0.0, 0.0), metavar="RX,RY,RZ",
                   help="Euler angles in degrees (about x, then y, then z)")
    a.add_argument("--translate", type=_triple, default=(0.0, 0.0, 0.0), metavar="TX,TY,TZ",
                   help="translation, mm")
    a.add_argument("--scale", type=_number, default=1.0, metavar="V", help="uniform scale")
    a.add_argument("--k", type=int, default=100, help="eigenpairs (default 100)")
    a.add_argument("--curvature", default="jet", choices=sorted(ESTIMATORS),
                   help="curvature estimator (default jet)")
    a.add_argument("--curvature-option", dest="curv_opts", action="append", default=[],
                   type=_curvature_option, metavar="NAME=VALUE",
                   help="estimator option, e.g. rings=4 (jet) or radius=5 (igl)")
    a.add_argument("--boundary", default="neumann", choices=BOUNDARY_CONDITIONS)
    a.add_argument("--solver", default=DEFAULT_SOLVER, choices=SOLVERS,
                   help=f"eigensolver (default {DEFAULT_SOLVER})")
    a.add_argument("--out", help="write the result arrays to this .npz")
    a.add_argument("--json", action="store_true", help="print one JSON object to stdout")

    d = sub.add_parser("distance", help="shape-DNA distance between two analyze --out files")
    d.add_argument("a", help="first .npz")
    d.add_argument("b", help="second .npz")
    d.add_argument("--field", default="gaussian", choices=sorted(FIELDS))
    d.add_argument("--n", type=int, help="shape-DNA length (default: all both support)")
    g = sub.add_parser("figure", help="reproduce a figure of the paper (PNG + CSV/JSON)")
    g.add_argument("which", choices=["1", "2", "3", "4", "5", "6", "all"])
    g.add_argument("--out", required=True, help="folder to write into")
    gd = g.add_mutually_exclusive_group()
    gd.add_argument("--density", type=int, help=f"vertices: {', '.join(map(str, DENSITIES))}")
    gd.add_argument("--grid", type=int, help="lattice steps across the radius")
    g.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    g.add_argument("--set", dest="sets", action="append", type=parse_assignment, default=[],
                   metavar="NAME=VALUE", help="change the reference surface")
    g.add_argument("--snr", type=_number, help="noise of the reference surface, dB "
                   "(default: the paper's, 90 dB; 80 dB for Fig. 3)")
    g.add_argument("--steps", type=int, default=100, help="samples of the Fig. 4 deformation")
    g.add_argument("--seed", type=int, default=0)

    t = sub.add_parser("curvature-table",
                       help="accuracy of every curvature estimator on test A (README table)")
    t.add_argument("--grids", default="40,80,120", help="lattice sizes (default: the paper's)")
    t.add_argument("--snrs", default="clean,90,80,70", help="noise levels in dB, or 'clean'")
    t.add_argument("--seed", type=int, default=0)
    return parser


def _curvature_table(args: argparse.Namespace) -> int:
    from .paper.accuracy import curvature_table, format_markdown

    try:
        grids = [int(g) for g in args.grids.split(",")]
        snrs = [None if s.strip() == "clean" else float(s) for s in args.snrs.split(",")]
    except ValueError:
        raise UsageError("--grids takes integers and --snrs numbers or 'clean', "
                         "comma-separated") from None
    print(format_markdown(curvature_table(grids, snrs, seed=args.seed)))
    return 0


def _figure(args: argparse.Namespace) -> int:
    from .paper.figures import FigureOptions, make_figures

    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    if args.steps < 2:
        raise UsageError(f"--steps must be >= 2, got {args.steps}")
    params = PRESETS["A"].with_values(**dict(args.sets)) if args.sets else PRESETS["A"]
    grid = (grid_for_density(args.density) if args.density is not None
            else args.grid if args.grid is not None else 80)
    options = FigureOptions(grid=grid, params=params, seed=args.seed, jobs=args.jobs,
                            fig4_steps=args.steps)
    if args.snr is not None:
        options = replace(options, snr_db=args.snr, snr_fig3=args.snr)
    if args.grid is not None or args.density is not None:
        # a chosen density also shrinks Fig. 2's sweep and Fig. 3's largest k to fit
        grids = tuple(sorted({max(4, grid // 2), grid, grid + grid // 2}))
        from .mesh import disk_mesh

        n = len(disk_mesh(grid)[0])
        ks = tuple(k for k in options.fig3_k if k < n) or (min(5, n - 1),)
        options = replace(options, grids=grids if grid != 80 else options.grids, fig3_k=ks,
                          fig4_k=min(options.fig4_k, n - 1))
    for path in make_figures(args.which, args.out, options):
        print(path)
    return 0


def _settings(args: argparse.Namespace) -> Settings:
    params = PRESETS[args.preset]
    if args.sets:
        params = params.with_values(**dict(args.sets))
    if args.density is not None:
        grid = grid_for_density(args.density)
    elif args.grid is not None:
        grid = args.grid
    else:
        grid = 80
    return Settings(
        params=params, grid=grid, snr_db=args.snr, snr_mode=args.snr_mode, seed=args.seed,
        rotate=args.rotate, translate=args.translate, scale=args.scale, k=args.k,
        curvature=args.curvature, curvature_options=tuple(args.curv_opts),
        boundary=args.boundary, solver=args.solver,
    )


def _check_writable(path: str) -> None:
    parent = Path(path).expanduser().resolve().parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise UsageError(f"cannot write {path}: {parent} is not a writable directory")


def _analyze(args: argparse.Namespace) -> int:
    if args.out:
        _check_writable(args.out)
    settings = _settings(args)
    result = analyze(settings)
    if args.out:
        try:
            result.to_npz(args.out)
        except OSError as exc:
            raise UsageError(f"cannot write {args.out}: {exc.strerror or exc}") from None
    err = result.curvature_error()
    if args.json:
        report = {
            "n_vertices": result.surface.n_vertices,
            "n_faces": result.surface.n_faces,
            "k": result.eigenbasis.k,
            "eigenvalues": result.eigenbasis.values.tolist(),
            "timings_s": result.timings,
            "curvature_error": err,
            "curvature_method": result.curvature.method,
            "max_residual": result.eigenbasis.max_residual,
        }
        json.dump(report, sys.stdout)
        sys.stdout.write("\n")
    elif not args.out:
        lam = result.eigenbasis.values
        lines = [
            f"{result.surface.n_vertices} vertices, {result.surface.n_faces} faces, "
            f"k = {result.eigenbasis.k} eigenpairs (λ1 = {lam[min(1, len(lam) - 1)]:.6g}, "
            f"λ{len(lam) - 1} = {lam[-1]:.6g} mm⁻²)",
            f"curvature: {result.curvature.method}",
        ]
        if err:
            lines.append(
                f"relative RMS error (r < 4.5 mm): K {100 * err['gaussian_rel_rms']:.2f} %,"
                f" H {100 * err['mean_rel_rms']:.2f} %"
            )
        lines.append(f"time: {result.timings['total']:.2f} s "
                     f"(eigensolve {result.timings['eigensolve']:.2f} s)")
        print("\n".join(lines))
    return 0


def _distance(args: argparse.Namespace) -> int:
    a = load_npz(args.a)
    b = load_npz(args.b)
    da = a.shape_dna(args.field)
    db = b.shape_dna(args.field)
    most = min(len(da), len(db))
    n = most if args.n is None else args.n
    if not 1 <= n <= most:
        raise UsageError(f"--n must be from 1 to {most} for these two files, got {n}")
    d = dna_distance(da[:n], db[:n])
    json.dump({"distance": d, "field": args.field, "n": n}, sys.stdout)
    sys.stdout.write("\n")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        commands = {"analyze": _analyze, "distance": _distance, "figure": _figure,
                    "curvature-table": _curvature_table}
        return commands[args.command](args)
    except (ValueError, UsageError) as exc:
        print(f"lbcore {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (``| head``): not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
