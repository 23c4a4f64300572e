"""Curvature estimators side by side: time per estimate on test A, in one run.

Builds test A at each density (SNR 90 dB, seed 0), runs every estimator once to
warm up (the jet kernel compiles, topology caches fill), then ``--repeats`` rounds
in which each estimator runs once in turn, so that a busy machine slows them all
alike, and prints the median time of each and its ratio to ``rusinkiewicz``'s.
``jet`` is timed as the CLI runs it: its automatic ring count includes the noise
estimate. Run::

    python benchmarks/curvature.py [--densities 20081] [--repeats 7]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lbcore.curvature import estimate_curvature
from lbcore.mesh import grid_for_density
from lbcore.model import PRESETS
from lbcore.surface import model_surface

METHODS = ("rusinkiewicz", "edge", "jet")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--densities", default="20081")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--methods", default=",".join(METHODS))
    args = ap.parse_args()
    methods = args.methods.split(",")
    print("| vertices | estimator | median s | × rusinkiewicz | runs |")
    print("| ---: | --- | ---: | ---: | ---: |")
    for dens in (int(d) for d in args.densities.split(",")):
        s = model_surface(PRESETS["A"], grid_for_density(dens), 90.0, seed=0)
        times: dict[str, list[float]] = {m: [] for m in methods}
        for m in methods:
            estimate_curvature(s.vertices, s.faces, m)  # warm-up
        for _ in range(args.repeats):
            for m in methods:
                t0 = time.perf_counter()
                estimate_curvature(s.vertices, s.faces, m)
                times[m].append(time.perf_counter() - t0)
        med = {m: float(np.median(t)) for m, t in times.items()}
        ref = med.get("rusinkiewicz", next(iter(med.values())))
        for m in methods:
            print(f"| {s.n_vertices:,} | {m} | {med[m]:.3f} | {med[m] / ref:.2f} | "
                  f"{args.repeats} |", flush=True)


if __name__ == "__main__":
    main()
