"""The viewer's engine alone: how long each stage of a geometry change takes, no window.

Runs ``app.engine.pipeline`` — surface, curvature, operators, eigensolve, projections —
for a few geometry changes on one mesh (a new noise seed each time, as a slider move
would: same mesh, new surface), after one warm-up change, and prints the median time
from the start of a change to each result. Compare with ``benchmarks/viewer.py``, which
adds the window, the pipe and the debounce. Run::

    python benchmarks/engine.py [--densities 20081,45225] [--changes 5] [--kmax 300]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from app.engine import Job, pipeline
from app.state import ViewerState
from lbcore.mesh import grid_for_density


def one_change(state: ViewerState, generation: int) -> dict[str, float]:
    """Seconds from the start of one pipeline run to the first and last item of each kind."""
    t0 = time.perf_counter()
    marks: dict[str, float] = {}
    for kind, _, _ in pipeline(Job(generation, state)):
        now = time.perf_counter() - t0
        marks.setdefault(f"first {kind}", now)
        marks[kind] = now
    return marks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--densities", default="20081,45225")
    ap.add_argument("--changes", type=int, default=5)
    ap.add_argument("--kmax", type=int, default=300)
    args = ap.parse_args()
    print("| vertices | modes | curvature s | first modes s | all modes s | changes |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for dens in (int(d) for d in args.densities.split(",")):
        base = replace(ViewerState(), grid=grid_for_density(dens), kmax=args.kmax, k=100)
        runs = [one_change(replace(base, seed=i), i) for i in range(args.changes + 1)][1:]

        def median(key: str, runs: list[dict[str, float]] = runs) -> float:
            return float(np.median([r[key] for r in runs]))

        print(f"| {dens:,} | {args.kmax} | {median('curvature'):.2f} | "
              f"{median('first eigen'):.2f} | {median('eigen'):.2f} | {args.changes} |",
              flush=True)


if __name__ == "__main__":
    main()
