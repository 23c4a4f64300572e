"""Reading a surface file beside the model path, and what the resampling does to curvature.

1. Speed: the model's surface stage (``build_surface``) and the same stage reading the shipped
   141 x 141 Pentacam set (ELE + PAC + CUR) or the gridded CSV, resampled to the same lattice,
   median of a few runs, side by side: parsed each time (as a file is first opened), and
   resampled only (the parse cached, as when the viewer's aperture or density changes);
   then the rest of the pipeline once (curvature, operators, eigensolve) for scale.
2. Curvature: test A written as a 0.1 mm grid file (as a device samples it), read back and
   resampled, against the model path at the same lattice: relative RMS error of K and H
   (r < 4.5 mm), with and without noise.

Run::

    python benchmarks/readers.py [--grid 80] [--repeats 5] [--k 100]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from lbcore.analysis import InputSpec, Settings, analyze, build_surface
from lbcore.curvature import estimate_curvature, relative_rms
from lbcore.io import _read_cached, read_surface
from lbcore.io.samples import sample_path, write_grid
from lbcore.model import PRESETS, evaluate, exact_curvature
from lbcore.surface import Surface, model_surface


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def speed(grid: int, repeats: int, k: int) -> None:
    inputs = {
        "model (test A)": None,
        "Pentacam set 141 x 141 (ELE+PAC+CUR)": InputSpec(
            str(sample_path("pentacam/EXAMPLE_OD_ELE.CSV")), aperture=5.0),
        "grid CSV 115 x 115": InputSpec(str(sample_path("elevation_grid.csv")), aperture=5.0),
    }
    print(f"| surface stage, {grid} steps | vertices | read + resample s | added s | ratio "
          "| resample only s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    base = None

    def cold(s: Settings) -> None:
        _read_cached.cache_clear()  # the file parsed each time, as when it is first opened
        build_surface(s)

    for name, spec in inputs.items():
        s = Settings(grid=grid, input=spec)
        surf = build_surface(s)
        t = median_time(lambda s=s: cold(s), repeats)
        warm = median_time(lambda s=s: build_surface(s), repeats)
        base = t if base is None else base
        print(f"| {name} | {surf.n_vertices} | {t:.3f} | {t - base:+.3f} | {t / base:.1f} "
              f"| {warm:.3f} |")
    for name, spec in list(inputs.items())[:2]:
        result = analyze(Settings(grid=grid, k=k, input=spec))
        tm = result.timings
        print(f"whole pipeline, {name}: {tm['total']:.2f} s (surface {tm['mesh']:.3f} s, "
              f"curvature {tm['curvature']:.2f} s, eigensolve {tm['eigensolve']:.2f} s)")


def curvature_effect(grids: list[int], snrs: list[float | None]) -> None:
    params = PRESETS["A"]
    with tempfile.TemporaryDirectory() as tmp:
        path = write_grid(Path(tmp) / "a.csv", params, radius=5.8, half=6.0, digits=12)
        print("\n| lattice | noise | K model % | K file % | H model % | H file % |")
        print("| ---: | --- | ---: | ---: | ---: | ---: |")
        for grid in grids:
            base = read_surface(path, grid=grid, aperture=5.0, centre=(0.0, 0.0))
            for snr in snrs:
                row = []
                for source in ("model", "file"):
                    model = model_surface(params, grid, snr_db=snr)
                    if source == "model":
                        surf = model
                    else:
                        v = base.vertices.copy()
                        if snr is not None:
                            v[:, 2] += np.random.default_rng(0).normal(
                                0.0, 10 ** (-snr / 20), len(v))
                        surf = Surface(v, base.faces, {}, None, base.xy)
                    est = estimate_curvature(surf.vertices, surf.faces)
                    exact = exact_curvature(evaluate(params, surf.vertices[:, 0],
                                                     surf.vertices[:, 1]))
                    mask = surf.radius_mask(4.5)
                    row.append((relative_rms(est.gaussian, exact["gaussian"], mask),
                                relative_rms(est.mean, exact["mean"], mask)))
                (km, hm), (kf, hf) = row
                label = "clean" if snr is None else f"{snr:g} dB"
                print(f"| {len(base.vertices)} | {label} | {100 * km:.3f} | {100 * kf:.3f} | "
                      f"{100 * hm:.3f} | {100 * hf:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=80)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--curvature-grids", default="40,80")
    args = ap.parse_args()
    speed(args.grid, args.repeats, args.k)
    curvature_effect([int(g) for g in args.curvature_grids.split(",")], [None, 90.0, 80.0])


if __name__ == "__main__":
    main()
