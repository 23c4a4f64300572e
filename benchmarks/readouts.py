"""Clinical maps and readouts next to the curvature they come from, in one run.

Builds test A at 20,081 vertices (or the densities given), estimates its curvature
with the jet, then times :func:`lbcore.readouts.clinical_maps` (axial and tangential
power, BFS elevation, pachymetry) and :func:`lbcore.readouts.readouts` (Sim-K, Kmax,
BFS, pachymetry, I−S, Q) on it, each the median of a few repeats, and prints them
beside the curvature's time. Run::

    python benchmarks/readouts.py [--densities 20081] [--repeats 7]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lbcore import Settings, build_surface
from lbcore.curvature import estimate_curvature
from lbcore.mesh import grid_for_density
from lbcore.readouts import clinical_maps, readouts


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--densities", default="20081")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    print("| vertices | curvature s | maps s | readouts s | maps + readouts s "
          "| ratio to curvature |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for dens in (int(d) for d in args.densities.split(",")):
        surf = build_surface(Settings(grid=grid_for_density(dens)))
        curv = estimate_curvature(surf.vertices, surf.faces)  # warm-up (numba, topology)
        clinical_maps(surf, curv)
        t_curv = median_time(lambda s=surf: estimate_curvature(s.vertices, s.faces),
                             args.repeats)
        t_maps = median_time(lambda s=surf, c=curv: clinical_maps(s, c), args.repeats)
        maps = clinical_maps(surf, curv)
        t_read = median_time(lambda s=surf, c=curv, m=maps: readouts(s, c, m), args.repeats)
        total = t_maps + t_read
        print(f"| {dens:,} | {t_curv:.3f} | {t_maps:.3f} | {t_read:.3f} | {total:.3f} | "
              f"{total / t_curv:.2f} |", flush=True)


if __name__ == "__main__":
    main()
