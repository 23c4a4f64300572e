"""Batch throughput, Dask's overhead, memory per worker, and how the pipeline grows.

    python benchmarks/batch.py throughput [--surfaces 12] [--rounds 2]
    python benchmarks/batch.py growth [--grids 40,80,120,240] [--k 300] [--threads 1,2] [--repeat 1]
    python benchmarks/batch.py browse [--surfaces 10000]

``throughput`` runs the same sweep (test A with h0 varied, 80 dB) three ways in one
run: a plain loop in this process (one thread, as a batch worker runs), Dask with one
single-threaded worker (the overhead), and the local cluster of one worker a core
(the throughput). At 20,081 × 300 and 5,025 × 100. ``growth`` times each stage of the
pipeline (one thread and all cores) at each grid and fits the growth exponent of each
stage against the vertex count; peak memory from ``ru_maxrss`` of a fresh process, CPU
the process's CPU time of the analysis; ``--repeat`` interleaves rounds of the sizes.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from lbcore.analysis import Settings
from lbcore.batch.runner import local_workers, run_batch
from lbcore.batch.table import BatchFolder
from lbcore.batch.tasks import Task, run_task
from lbcore.model import PRESETS


def tasks(n: int, grid: int, k: int) -> list[Task]:
    h0 = np.linspace(0.0, 0.3, n)
    return [Task(i, f"sweep[{i}]", Settings(params=PRESETS["A"].with_values(h0=float(h)),
                                            grid=grid, k=k, snr_db=80.0, seed=i))
            for i, h in enumerate(h0)]


class Quiet:
    def __init__(self, n: int) -> None:
        pass

    def update(self, ok: bool) -> None:
        pass

    def close(self) -> None:
        pass


def plain_loop(ts: list[Task], folder: BatchFolder) -> float:
    """Seconds for the tasks one after another in this process, results written as
    a batch writes them."""
    t0 = time.perf_counter()
    rows = []
    for t in ts:
        outcome = run_task(t)
        assert outcome.ok
        folder.write_result(outcome.key, outcome.arrays)
        folder.write_row(outcome.key, outcome.row)
        rows.append(outcome.row)
    folder.write_table(rows)
    return time.perf_counter() - t0


def warmed_worker(ts: list[Task], folder: BatchFolder):
    """The batch on one single-threaded Dask worker that has run a task already.

    Both it and the plain loop run the first task once before they are timed (the
    imports, the compiled jet kernel, the first allocations), so both sides do the same
    work; the worker's start is the cluster's.
    """
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=50) as cluster:
        with Client(cluster) as client:
            client.submit(run_task, ts[0], pure=False).result()
        return run_batch(ts, folder, scheduler=cluster.scheduler_address, progress=Quiet)


def in_tasks(folder: BatchFolder) -> float:
    """Seconds the batch's tasks took inside themselves (the rows' ``time_task_s``)."""
    return sum(json.loads(p.read_text())["time_task_s"]
               for p in (folder.path / "rows").glob("*.json"))


def throughput(n: int, rounds: int) -> None:
    rows = []
    for grid, k in ((80, 300), (40, 100)):
        ts = tasks(n, grid, k)
        run_task(ts[0])  # numba's kernel and the imports, once
        loops, ones = [], []
        with tempfile.TemporaryDirectory() as d:
            # The loop and one Dask worker take turns, so that a change in the machine's
            # load falls on both; the best of each is compared. Dask's own time is what
            # its run took beyond the time inside its tasks: that part no load explains.
            for r in range(rounds):
                loops.append(plain_loop(ts, BatchFolder(Path(d) / f"loop{r}")))
                folder = BatchFolder(Path(d) / f"one{r}")
                run = warmed_worker(ts, folder)
                ones.append((run.compute_seconds, run.compute_seconds - in_tasks(folder)))
            # the throughput run draws the progress bar, as `lbcore batch` does (on stderr)
            many = run_batch(ts, BatchFolder(Path(d) / "many"))
            peak = max(json.loads(p.read_text()).get("worker_peak_rss_mb") or 0
                       for p in (Path(d) / "many" / "rows").glob("*.json"))
        rows.append((grid, k, n, min(loops), min(ones), many, peak))
    print(f"{local_workers()} workers on this machine; {n} surfaces each run; the loop and "
          f"one warmed Dask worker take turns, best of {rounds} each; the 2-worker times are "
          "the whole run (cluster start and stop included) / from the first task to the "
          "last result\n")
    print("| mesh × modes | plain loop, 1 thread | Dask, 1 warmed worker (ratio) | "
          f"Dask's own time | Dask, {local_workers()} workers | surfaces / min | "
          "peak RSS a worker |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for grid, k, count, loop, (one, own), many, peak in rows:
        verts = {40: "5,025", 80: "20,081", 120: "45,225"}.get(grid, str(grid))
        print(f"| {verts} × {k} | {loop:.2f} s | {one:.2f} s ({100 * (one / loop - 1):+.0f} %) "
              f"| {own:.2f} s ({100 * own / one:.1f} %) | {many.seconds:.1f} / "
              f"{many.compute_seconds:.1f} s | {60 * count / many.seconds:.1f} | "
              f"{peak:.0f} MiB |")


_STAGE_SCRIPT = r"""
import json, resource, sys, time
from threadpoolctl import threadpool_limits
from lbcore.analysis import Settings, analyze
grid, k, threads = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
analyze(Settings(grid=10, k=5))  # imports and the compiled kernel
cpu = time.process_time()
with threadpool_limits(threads):
    r = analyze(Settings(grid=grid, k=k, snr_db=80.0, workers=threads))
t = dict(r.timings)
t["cpu"] = time.process_time() - cpu
t["n"] = r.surface.n_vertices
t["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(t))
"""

_STAGES = ("mesh", "curvature", "operators", "eigensolve", "total")


def _stage_run(grid: int, k: int, threads: int) -> dict:
    """One analysis of test A at ``grid`` in a fresh process: its timings, CPU and peak."""
    out = subprocess.run([sys.executable, "-c", _STAGE_SCRIPT, str(grid), str(k), str(threads)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def growth(grids: list[int], k: int, thread_counts: tuple[int, ...], repeat: int = 1) -> None:
    """Time each stage at each grid, ``repeat`` times, the sizes interleaved.

    Round ``r`` runs the grids in order when ``r`` is even and reversed when odd (A, B,
    B, A, …), each in a fresh process; the tables give the median of each stage over
    the rounds, and the largest against the next largest size is given round by round
    (the machine's speed moves by 2× within minutes; a ratio within one round holds).
    """
    runs: dict[tuple[int, int], list[dict]] = {}
    loads = []
    for threads in thread_counts:
        for r in range(repeat):
            loads.append(os.getloadavg()[0])
            for g in (grids if r % 2 == 0 else grids[::-1]):
                runs.setdefault((threads, g), []).append(_stage_run(g, k, threads))
    results = {key: {s: float(np.median([v[s] for v in vals])) for s in vals[0]}
               for key, vals in runs.items()}
    print(f"load average (1 min) before each round: {', '.join(f'{x:.1f}' for x in loads)}")
    for threads in thread_counts:
        print(f"\n{threads} thread(s), k = {k}" + (f", median of {repeat}" if repeat > 1 else "")
              + "\n")
        print("| vertices | " + " | ".join(_STAGES) + " | CPU | peak memory |")
        print("| ---: |" + " ---: |" * (len(_STAGES) + 2))
        for g in grids:
            r = results[(threads, g)]
            print(f"| {r['n']:,.0f} | " + " | ".join(f"{r[s]:.2f} s" for s in _STAGES)
                  + f" | {r['cpu']:.2f} s | {r['peak_mib']:,.0f} MiB |")
        if len(grids) > 1:
            n = np.array([results[(threads, g)]["n"] for g in grids], dtype=float)
            exps = []
            for s in (*_STAGES, "cpu"):
                t = np.array([max(results[(threads, g)][s], 1e-6) for g in grids])
                exps.append(np.polyfit(np.log(n), np.log(t), 1)[0])
            print("| growth exponent | " + " | ".join(f"{e:.2f}" for e in exps) + " | |")
            big, mid = sorted(grids)[-1], sorted(grids)[-2]
            each = [b["total"] / m["total"] for b, m in zip(runs[(threads, big)],
                                                               runs[(threads, mid)], strict=True)]
            b, m = results[(threads, big)], results[(threads, mid)]
            print(f"\n{b['n']:,.0f} vs {m['n']:,.0f} vertices: {b['total'] / m['total']:.2f}× "
                  "the time (medians); round by round " + ", ".join(f"{x:.2f}×" for x in each)
                  + f"; CPU {b['cpu'] / m['cpu']:.2f}×")


def browse(n: int) -> None:
    """Time opening a results table of ``n`` surfaces in the viewer's batch browser."""
    import os

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from PySide6.QtWidgets import QApplication
    from test_batch_browser import fake_batch

    from app.batch import BatchBrowser

    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as d:
        folder = fake_batch(Path(d) / "b", n)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            w = BatchBrowser(str(folder))
            w.show()
            app.processEvents()  # the table's first paint and the embedding's draw
            times.append(time.perf_counter() - t0)
            w.close()
    print(f"batch browser, {n:,} surfaces: opened and drawn in "
          + ", ".join(f"{t:.2f}" for t in times) + " s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    a = sub.add_parser("throughput")
    a.add_argument("--surfaces", type=int, default=12)
    a.add_argument("--rounds", type=int, default=2,
                   help="turns of the plain loop and one Dask worker")
    b = sub.add_parser("growth")
    b.add_argument("--grids", default="40,80,120,240")
    b.add_argument("--k", type=int, default=300)
    b.add_argument("--threads", default=f"1,{local_workers()}",
                   help="thread counts to time, comma-separated")
    b.add_argument("--repeat", type=int, default=1,
                   help="rounds, the sizes interleaved (A, B, B, A, …); medians reported")
    c = sub.add_parser("browse")
    c.add_argument("--surfaces", type=int, default=10_000)
    args = p.parse_args()
    if args.what == "throughput":
        with threadpool_limits(1):
            throughput(args.surfaces, args.rounds)
    elif args.what == "growth":
        growth([int(g) for g in args.grids.split(",")], args.k,
               tuple(int(t) for t in args.threads.split(",")), args.repeat)
    else:
        browse(args.surfaces)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\n(benchmark process peak RSS {peak:.0f} MiB)")


if __name__ == "__main__":
    main()
