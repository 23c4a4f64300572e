"""Viewer latency: GUI-thread stalls during a geometry change, time to curvature and to
reconstruction, and the cost of a k change. Needs a display (run under xvfb-run).

    xvfb-run -a python benchmarks/viewer.py [--densities 20081,45225] [--kmax 300] \
        [--changes 3] [--reference arpack|none] [--layout 3d|clinical]

``--layout clinical`` runs the same changes with the clinical layout on screen and
prints a second table: the engine's seconds for the maps, readouts and raster
(``ClinicalData.seconds``), when the maps reach the window after the slider's move,
and the GUI thread's time to colour and paint the four maps (a new surface) and map
(d) (each k change).

Prints one table; nothing here is asserted (the machine is shared and noisy). The times
of a geometry change are the medians of ``--changes`` changes (and the best, for the
reconstruction).

The machine's speed moves 2–3× within an hour, so a latency in seconds says little
alone. ``--reference arpack`` (the default) also times scipy's ``eigsh`` (shift-invert,
the method of the paper and of LaPy, ``lbcore``'s ``arpack`` solver) on the same
surface in the same run, once just before the window's changes and once just after,
and prints the reconstruction time over it. Issue #5 asked for 2 s at 20,081 vertices
and 5 s at 45,225 on a machine where that ``eigsh`` took "about 6 s" and "about
16 s": ratios of 0.33 and 0.31.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from PySide6.QtCore import QElapsedTimer, QEventLoop, QTimer
from PySide6.QtWidgets import QApplication

from app.state import ViewerState
from app.window import MainWindow
from lbcore.analysis import build_surface
from lbcore.eigen import solve_eigenbasis
from lbcore.mesh import grid_for_density
from lbcore.operators import assemble

#: Issue #5's targets and the ``eigsh`` times it quoted for this machine, s.
TARGETS = {20081: (2.0, 6.0), 45225: (5.0, 16.0)}


def reference_seconds(state: ViewerState, solver: str = "arpack") -> float:
    """Seconds ``solver`` takes for ``state.kmax`` modes of ``state``'s surface."""
    s = state.settings()
    surface = build_surface(s)
    ops = assemble(surface.vertices, surface.faces, s.boundary)
    t0 = time.perf_counter()
    solve_eigenbasis(ops, min(state.kmax, surface.n_vertices - 1), solver, seed=s.seed)
    return time.perf_counter() - t0


def wait_for(app, predicate, timeout_s=600.0):
    """Run the event loop until ``predicate()``, sleeping between events as ``exec`` does.

    (Polling every 2 ms would take 0.05 s of CPU a 2 s wait from
    the engine it measures; a heartbeat timer bounds each wait instead.)
    """
    t0 = time.perf_counter()
    heartbeat = QTimer()
    heartbeat.setInterval(20)
    heartbeat.start()
    try:
        while not predicate():
            app.processEvents(QEventLoop.ProcessEventsFlag.WaitForMoreEvents)
            if time.perf_counter() - t0 > timeout_s:
                raise TimeoutError
    finally:
        heartbeat.stop()


def _timed(obj, name: str, into: list[float]) -> None:
    """Wrap ``obj.name`` so that each call's seconds are appended to ``into``."""
    original = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        out = original(*args, **kwargs)
        into.append(time.perf_counter() - t)
        return out

    setattr(obj, name, wrapper)


def measure(app, density: int, kmax: int, changes: int = 1,
            reference: str = "arpack", layout: str = "3d") -> dict[str, float]:
    from app.clinical_window import set_layout

    state = replace(ViewerState(), grid=grid_for_density(density), kmax=kmax, k=100)
    w = MainWindow(state)
    w.resize(1600, 1000)
    set_layout(w, layout)
    clinical = {"engine": [], "set_data": [], "set_error": [], "paint": []}
    _timed(w.clinical, "set_data", clinical["set_data"])
    _timed(w.clinical, "set_error", clinical["set_error"])
    for m in w.clinical.maps:
        _timed(m, "paintEvent", clinical["paint"])
    w.runner.result.connect(lambda kind, payload: clinical["engine"].append(payload.seconds)
                            if kind == "clinical" else None)
    w.show()
    done = {"n": 0}
    w.computed.connect(lambda: done.__setitem__("n", done["n"] + 1))
    wait_for(app, lambda: done["n"] >= 1)
    # timer latency while the next geometry change is computed
    gaps, clock = [], QElapsedTimer()
    clock.start()
    last = {"t": clock.elapsed()}

    def tick():
        now = clock.elapsed()
        gaps.append(now - last["t"])
        last["t"] = now

    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(tick)
    stamps = {}

    def stamp(kind, _payload):
        stamps.setdefault(kind, time.perf_counter())
        stamps[f"last {kind}"] = time.perf_counter()

    w.runner.result.connect(stamp)
    moved = replace(state, params=replace(state.params, h0=0.3))  # what the changes show
    refs = [reference_seconds(moved, reference)] if reference != "none" else []
    gaps.clear()
    last["t"] = clock.elapsed()
    timer.start()
    # ``changes`` geometry changes one after the other (h0 0.30, 0.25, 0.30, …), each
    # timed from the slider's move; the medians are reported, and the best.
    per_change: dict[str, list[float]] = {"curvature": [], "eigen": [], "last eigen": [],
                                          "clinical": []}
    for i in range(changes):
        stamps.clear()
        t0 = time.perf_counter()
        w.controls.sliders["h0"].setValue(0.3 if i % 2 == 0 else 0.25)  # sent at once
        wait_for(app, lambda i=i: done["n"] >= 2 + i)
        for key, values in per_change.items():
            values.append(stamps.get(key, float("nan")) - t0)
    timer.stop()
    if refs:
        refs.append(reference_seconds(moved, reference))
    geometry_gaps = list(gaps)
    # k changes: from the slider's move to view (d) rendered with the new k, and the
    # longest gap of the 10 ms timer meanwhile (the marker is moved in a later turn)
    view = w.views[3]
    rendered = {}

    def shown():  # the first picture with the new k (a quick one; the full one follows)
        rendered.setdefault("t", time.perf_counter())

    if view.canvas is not None:  # off screen: the picture arrives from the render thread
        view.frame_shown.connect(shown)
    else:
        original = view.render_now

        def render_now():
            original()
            shown()

        view.render_now = render_now
    top = 300 if kmax >= 300 else kmax
    jumps = [5, 50, 150, top, 100, 7, 200, 30, 250, 100]
    drag = list(range(103, min(top, 160), 3))  # a slider dragged a few modes at a time
    ks = jumps + drag
    times = []
    gaps.clear()
    last["t"] = clock.elapsed()
    timer.start()
    for k in ks:
        rendered.clear()
        t = time.perf_counter()
        w.controls.k.setValue(k)
        wait_for(app, lambda: "t" in rendered and len(w.turns) == 0 and not view.busy)
        times.append(rendered["t"] - t)
        pause = time.perf_counter()
        while time.perf_counter() - pause < 0.05:
            app.processEvents()
            time.sleep(0.001)  # PySide6 on Python 3.11 leaks a reference to None per call
    timer.stop()
    k_gaps = list(gaps)
    w.close()
    n_changes = len(per_change["clinical"])
    return {
        "clinical_engine_s": float(np.median(clinical["engine"][-n_changes:])),
        "clinical_shown_s": float(np.median(per_change["clinical"])),
        "clinical_set_data_ms": 1000 * float(np.median(clinical["set_data"][-n_changes:])),
        "clinical_set_error_ms": 1000 * float(np.median(clinical["set_error"]))
        if clinical["set_error"] else float("nan"),
        "clinical_set_error_max_ms": 1000 * float(np.max(clinical["set_error"]))
        if clinical["set_error"] else float("nan"),
        "clinical_paint_ms": 1000 * float(np.median(clinical["paint"]))
        if clinical["paint"] else float("nan"),
        "max_gap_ms": float(max(geometry_gaps) - 10.0),
        "k_gap_ms": float(max(k_gaps) - 10.0),
        "curvature_s": float(np.median(per_change["curvature"])),
        "first_reconstruction_s": float(np.median(per_change["eigen"])),
        "reconstruction_s": float(np.median(per_change["last eigen"])),
        "reconstruction_best_s": float(np.min(per_change["last eigen"])),
        "k_change_ms": 1000 * float(np.median(times[:len(jumps)])),
        "k_change_max_ms": 1000 * float(np.max(times[:len(jumps)])),
        "k_drag_ms": 1000 * float(np.median(times[len(jumps):])),
        "k_drag_max_ms": 1000 * float(np.max(times[len(jumps):])),
        "reference_s": float(np.mean(refs)) if refs else float("nan"),
        "reference_spread_s": float(np.ptp(refs)) if refs else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--densities", default="20081,45225")
    ap.add_argument("--kmax", type=int, default=300)
    ap.add_argument("--changes", type=int, default=3)
    ap.add_argument("--reference", choices=("arpack", "block", "none"), default="arpack",
                    help="solver timed on the same surface before and after (none: skip)")
    ap.add_argument("--layout", choices=("3d", "clinical"), default="3d",
                    help="the layout on screen while the changes are timed")
    args = ap.parse_args()
    app = QApplication.instance() or QApplication([])
    print("| vertices | modes | worst GUI stall ms | curvature shown s | first modes shown s "
          "| all modes shown s (median / best) | k jump ms (median / max) "
          "| k drag ms (median / max) | worst stall during k changes ms "
          f"| {args.reference} s (before / after mean, spread) | all modes / {args.reference} "
          "| issue's ratio |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    clinical_rows = []
    for d in (int(x) for x in args.densities.split(",")):
        r = measure(app, d, args.kmax, args.changes, args.reference, args.layout)
        clinical_rows.append((d, r))
        goal, quoted = TARGETS.get(d, (float("nan"), float("nan")))
        print(f"| {d:,} | {args.kmax} | {r['max_gap_ms']:.0f} | {r['curvature_s']:.2f} | "
              f"{r['first_reconstruction_s']:.2f} | {r['reconstruction_s']:.2f} / "
              f"{r['reconstruction_best_s']:.2f} | "
              f"{r['k_change_ms']:.0f} / "
              f"{r['k_change_max_ms']:.0f} | {r['k_drag_ms']:.0f} / {r['k_drag_max_ms']:.0f} "
              f"| {r['k_gap_ms']:.0f} | {r['reference_s']:.2f} ({r['reference_spread_s']:.2f}) "
              f"| {r['reconstruction_s'] / r['reference_s']:.3f} | {goal / quoted:.3f} |",
              flush=True)
    print(f"\nclinical maps ({args.layout} layout on screen)")
    print("| vertices | engine: maps + readouts + raster s | maps shown after the move s "
          "| curvature shown s | GUI: four maps coloured ms | GUI: map (d) per k change ms "
          "(median / max) | GUI: one map painted ms |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for d, r in clinical_rows:
        print(f"| {d:,} | {r['clinical_engine_s']:.3f} | {r['clinical_shown_s']:.2f} | "
              f"{r['curvature_s']:.2f} | {r['clinical_set_data_ms']:.1f} | "
              f"{r['clinical_set_error_ms']:.1f} / {r['clinical_set_error_max_ms']:.1f} | "
              f"{r['clinical_paint_ms']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
