"""Time from choosing a surface file to its first curvature on screen (issue 13: 1 s).

Needs a display (run under xvfb-run)::

    xvfb-run -a -s "-screen 0 1920x1200x24" python benchmarks/open_surface.py \
        [--density 20081] [--runs 3]

The window first computes the model and settles; then each sample is opened with
``Opener.open_file`` (as *File → Open surface…* does once a name is chosen) from a
fresh copy in a new folder, so neither process has it cached. The clock stops when
the window has the file's curvature and view (b) has drawn it. Between opens the
model is shown again and the window settles. Prints one table (median and worst of
``--runs``); nothing is asserted (the machine is shared and noisy). A second column
gives the same open with the reads cached (the file opened again unchanged), and a
third the model path's own time to curvature for a slider change, for scale.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from PySide6.QtWidgets import QApplication

from app.state import ViewerState
from app.window import MainWindow
from lbcore.mesh import grid_for_density

SAMPLES = Path(__file__).resolve().parents[1] / "resources" / "samples"

#: name -> (files to copy, the one opened)
CASES = {
    "Pentacam set (ELE+PAC+CUR)": (["pentacam/EXAMPLE_OD_ELE.CSV", "pentacam/EXAMPLE_OD_PAC.CSV",
                                    "pentacam/EXAMPLE_OD_CUR.CSV"], "EXAMPLE_OD_ELE.CSV"),
    "grid CSV 115 x 115": (["elevation_grid.csv"], "elevation_grid.csv"),
    "points 4,488": (["points.xyz"], "points.xyz"),
    "PLY mesh 2,821": (["mesh.ply"], "mesh.ply"),
    "Zernike wavefront": (["wavefront.zer"], "wavefront.zer"),
}


def wait_until(app, predicate, timeout_s: float = 300.0) -> None:
    t0 = time.perf_counter()
    while not predicate():
        app.processEvents()
        time.sleep(0.0005)
        if time.perf_counter() - t0 > timeout_s:
            raise TimeoutError


def to_first_curvature(app, w: MainWindow, start) -> float:
    """Seconds from ``start()`` to the new curvature drawn in view (b)."""
    got = {"curv": False}

    def seen(kind: str, payload: object) -> None:
        if kind == "curvature":
            got["curv"] = True

    w.runner.result.connect(seen)
    t0 = time.perf_counter()
    start()
    wait_until(app, lambda: got["curv"])
    w.turns.flush()
    wait_until(app, lambda: not w.views[1].busy)
    dt = time.perf_counter() - t0
    w.runner.result.disconnect(seen)
    return dt


def settle(app, w: MainWindow) -> None:
    wait_until(app, lambda: not w.runner.busy)
    w.settle()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", type=int, default=20081)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    app = QApplication.instance() or QApplication([])
    state = replace(ViewerState(), grid=grid_for_density(args.density))
    w = MainWindow(state)
    w.resize(1600, 1000)
    w.show()
    settle(app, w)
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="lb-open-"))
    try:
        model = []
        for i in range(args.runs):
            value = 0.2 + 0.01 * (i + 1)
            model.append(to_first_curvature(
                app, w, lambda v=value: w.controls.sliders["h0"].setValue(v)))
            settle(app, w)
        for name, (files, opened) in CASES.items():
            cold, warm = [], []
            for i in range(args.runs):
                folder = tmp / f"{len(rows)}-{i}"
                folder.mkdir()
                for f in files:
                    shutil.copy(SAMPLES / f, folder / Path(f).name)
                path = folder / opened
                cold.append(to_first_curvature(app, w, lambda p=path: w.opener.open_file(p)))
                settle(app, w)
                w.apply_preset("A")
                settle(app, w)
                warm.append(to_first_curvature(app, w, lambda p=path: w.opener.open_file(p)))
                settle(app, w)
                w.apply_preset("A")
                settle(app, w)
            rows.append((name, cold, warm))
    finally:
        w.close()
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"time to the first curvature on screen, {args.density:,}-vertex lattice, "
          f"{args.runs} runs (median / worst, s)")
    print(f"{'input':<30} {'opened, cold':>14} {'reopened':>14}")
    for name, cold, warm in rows:
        print(f"{name:<30} {statistics.median(cold):6.2f} / {max(cold):4.2f} "
              f"{statistics.median(warm):6.2f} / {max(warm):4.2f}")
    print(f"{'model, a slider change':<30} {statistics.median(model):6.2f} / {max(model):4.2f}")


if __name__ == "__main__":
    main()
