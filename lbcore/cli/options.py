"""What every ``lbcore`` command shares.

The parser class, value types, and the options that say which surface to analyse
and how.

A command module adds its sub-parser in ``register(sub)`` and sets ``run=`` to the
function that carries it out; bad input raises :class:`UsageError` or ``ValueError``
and becomes one line on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from ..analysis import Settings
from ..curvature import ESTIMATORS
from ..eigen import DEFAULT_SOLVER, SOLVERS
from ..mesh import DEFAULT_RIM, DENSITIES, RIMS, grid_for_density
from ..model import PARAM_NAMES, PRESETS
from ..operators import BOUNDARY_CONDITIONS

__all__ = [
    "Parser",
    "UsageError",
    "number",
    "triple",
    "parse_assignment",
    "curvature_option",
    "add_surface_options",
    "add_analysis_options",
    "settings_from_args",
    "check_writable",
]


class UsageError(Exception):
    """A user mistake: reported as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def number(text: str) -> float:
    """A finite float (argparse type; raises ``ArgumentTypeError``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def triple(text: str) -> tuple[float, float, float]:
    """Three comma-separated finite floats (argparse type)."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} must be three comma-separated numbers")
    return tuple(number(p) for p in parts)  # type: ignore[return-value]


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
    return name, number(value)


def curvature_option(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` for an estimator option (argparse type)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r} must be NAME=VALUE")
    name, value = text.split("=", 1)
    num = number(value)
    return name.strip(), int(num) if num.is_integer() else num


def add_surface_options(p: argparse.ArgumentParser) -> None:
    """The options that make the surface: model parameters, mesh, noise, motion."""
    p.add_argument("--preset", default="A", choices=sorted(PRESETS), help="parameter preset")
    p.add_argument("--set", dest="sets", action="append", type=parse_assignment, default=[],
                   metavar="NAME=VALUE", help=f"change a parameter ({', '.join(PARAM_NAMES)})")
    dens = p.add_mutually_exclusive_group()
    dens.add_argument("--density", type=int, help=f"vertices: {', '.join(map(str, DENSITIES))}")
    dens.add_argument("--grid", type=int, help="lattice steps across the radius (2-400)")
    p.add_argument("--rim", default=DEFAULT_RIM, choices=RIMS,
                   help="mesh rim: vertices on the aperture's circle, or the lattice's "
                        f"staircase (default {DEFAULT_RIM})")
    p.add_argument("--snr", type=number, help="awgn noise, dB (default: no noise)")
    p.add_argument("--snr-mode", default="default", choices=["default", "measured"])
    p.add_argument("--seed", type=int, default=0, help="noise and start-vector seed")
    p.add_argument("--rotate", type=triple, default=(0.0, 0.0, 0.0), metavar="RX,RY,RZ",
                   help="Euler angles in degrees (about x, then y, then z)")
    p.add_argument("--translate", type=triple, default=(0.0, 0.0, 0.0), metavar="TX,TY,TZ",
                   help="translation, mm")
    p.add_argument("--scale", type=number, default=1.0, metavar="V", help="uniform scale")


def add_analysis_options(p: argparse.ArgumentParser, k: int = 100) -> None:
    """The options of the analysis proper: modes, curvature estimator, boundary, solver."""
    p.add_argument("--k", type=int, default=k, help=f"eigenpairs (default {k})")
    p.add_argument("--curvature", default="jet", choices=sorted(ESTIMATORS),
                   help="curvature estimator (default jet)")
    p.add_argument("--curvature-option", dest="curv_opts", action="append", default=[],
                   type=curvature_option, metavar="NAME=VALUE",
                   help="estimator option, e.g. rings=4 (jet) or radius=5 (igl)")
    p.add_argument("--boundary", default="neumann", choices=BOUNDARY_CONDITIONS)
    p.add_argument("--solver", default=DEFAULT_SOLVER, choices=SOLVERS,
                   help=f"eigensolver (default {DEFAULT_SOLVER})")


def settings_from_args(args: argparse.Namespace) -> Settings:
    """The :class:`Settings` the surface and analysis options describe."""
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
        params=params, grid=grid, rim=args.rim, snr_db=args.snr, snr_mode=args.snr_mode,
        seed=args.seed,
        rotate=args.rotate, translate=args.translate, scale=args.scale, k=args.k,
        curvature=args.curvature, curvature_options=tuple(args.curv_opts),
        boundary=args.boundary, solver=args.solver,
    )


def check_writable(path: str) -> None:
    """Raise :class:`UsageError` unless ``path``'s folder exists and is writable."""
    parent = Path(path).expanduser().resolve().parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise UsageError(f"cannot write {path}: {parent} is not a writable directory")
