"""Eigensolver benchmark: our solvers against ARPACK (scipy eigsh) and LaPy, side by side.

Builds test A at the paper's densities and, in one run, times for each mesh:

* ``slice``  lbcore's default: spectrum slicing on PARDISO inertias, a slice per core;
* ``block``  one block shift-invert Lanczos on CHOLMOD (cholespy), the default without MKL;
* ``arpack`` scipy ``eigsh`` in shift-invert mode on the CHOLMOD factorisation;
* ``lapy``   LaPy's ``Solver(lump=True).eigs`` on its own operators (eigsh with its solver),
  with our default solver run on LaPy's very operators for the agreement check.

Prints a Markdown table: time, how many times slower than ``slice`` (the speed-up of
the default), the largest relative eigenvalue difference to ARPACK (to our solver for
LaPy's row), ‖ΦᵀBΦ−I‖ and the largest residual. Run::

    python benchmarks/eigensolve.py [--densities 20081,45225] [--k 300] [--no-lapy]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy.sparse as sp

from lbcore.eigen import residuals, solve_eigenbasis
from lbcore.mesh import grid_for_density
from lbcore.model import PRESETS
from lbcore.operators import Operators, assemble
from lbcore.surface import model_surface


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a[1:] - b[1:]) / np.abs(b[1:])))


def orth_err(vecs, mass):
    g = vecs.T @ (mass[:, None] * vecs)
    return float(np.abs(g - np.eye(g.shape[0])).max())


def machine() -> str:
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--densities", default="20081,45225")
    ap.add_argument("--k", type=int, default=300)
    ap.add_argument("--no-lapy", action="store_true")
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    print("| vertices | k | solver | time s | × slice | max rel. eigenvalue diff "
          "| ‖ΦᵀBΦ−I‖ | max residual |")
    print("| ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: |")
    for dens in (int(d) for d in args.densities.split(",")):
        s = model_surface(PRESETS["A"], grid_for_density(dens), 90.0, seed=0)
        ops = assemble(s.vertices, s.faces)
        runs = {}
        for name in ("slice", "block", "arpack"):
            runs[name] = timed(lambda ops=ops, name=name: solve_eigenbasis(ops, args.k, name))
        t_fast = runs["slice"][1]
        ref = runs["arpack"][0]
        labels = {"slice": "slice (lbcore default)", "block": "block (lbcore, no MKL)",
                  "arpack": "arpack (scipy eigsh)"}
        for name, (e, t) in runs.items():
            print(f"| {dens:,} | {args.k} | {labels[name]} | {t:.2f} | {t / t_fast:.2f} "
                  f"| {rel_err(e.values, ref.values):.1e} | {orth_err(e.vectors, ops.mass):.1e} "
                  f"| {e.max_residual:.1e} |", flush=True)
        if not args.no_lapy:
            from lapy import Solver, TriaMesh

            mesh = TriaMesh(s.vertices, s.faces)
            solver = Solver(mesh, lump=True)
            (lvals, lvecs), t_lapy = timed(lambda solver=solver: solver.eigs(k=args.k))
            lmass = np.asarray(solver.mass.diagonal()).ravel()
            lops = Operators(sp.csc_matrix(solver.stiffness), lmass, np.arange(len(lmass)))
            ours = solve_eigenbasis(lops, args.k)
            res = residuals(lops.stiffness, lmass, lvals, lvecs).max()
            print(f"| {dens:,} | {args.k} | lapy Solver(lump=True).eigs | {t_lapy:.2f} "
                  f"| {t_lapy / t_fast:.2f} | {rel_err(ours.values, lvals):.1e} "
                  f"| {orth_err(lvecs, lmass):.1e} | {res:.1e} |", flush=True)


if __name__ == "__main__":
    main()
