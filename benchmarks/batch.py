"""Batch throughput, Dask's overhead, memory per worker, and how the pipeline grows.

    python benchmarks/batch.py throughput [--surfaces 12] [--rounds 2]
    python benchmarks/batch.py growth [--grids 40,80,120,240] [--k 300]
    python benchmarks/batch.py browse [--surfaces 10000]

``throughput`` runs the same sweep (test A with h0 varied, 80 dB) three ways in one
run: a plain loop in this process (one thread, as a batch worker runs), Dask with one
single-threaded worker (the overhead), and the local cluster of one worker a core
(the throughput). At 20,081 × 300 and 5,025 × 100. ``growth`` times each stage of the
pipeline (one thread and all cores) at each grid and fits the growth exponent of each
stage against the vertex count; peak memory from ``ru_maxrss`` of a fresh process.
"""

from __future__ import annotations

import argparse
import json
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

    The plain loop is timed after a first task too (the imports, the compiled jet
    kernel), so both sides do the same work; the worker's start is in the cluster's.
    """
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=50) as cluster:
        with Client(cluster) as client:
            client.submit(run_task, tasks(1, 10, 5)[0], pure=False).result()
        return run_batch(ts, folder, scheduler=cluster.scheduler_address, progress=Quiet)


def throughput(n: int, rounds: int) -> None:
    rows = []
    for grid, k in ((80, 300), (40, 100)):
        ts = tasks(n, grid, k)
        run_task(ts[0])  # numba's kernel and the imports, once
        loops, ones = [], []
        with tempfile.TemporaryDirectory() as d:
            # the loop and one Dask worker take turns, so that a change in the machine's
            # load falls on both; the best of each is compared
            for r in range(rounds):
                loops.append(plain_loop(ts, BatchFolder(Path(d) / f"loop{r}")))
                ones.append(warmed_worker(ts, BatchFolder(Path(d) / f"one{r}")))
            many = run_batch(ts, BatchFolder(Path(d) / "many"), progress=Quiet)
            peak = max(json.loads(p.read_text()).get("worker_peak_rss_mb") or 0
                       for p in (Path(d) / "many" / "rows").glob("*.json"))
        one = min(ones, key=lambda b: b.compute_seconds)
        rows.append((grid, k, n, min(loops), one, many, peak))
    print(f"{local_workers()} workers on this machine; {n} surfaces each run; the loop and "
          f"one warmed Dask worker take turns, best of {rounds} each; the 2-worker times are "
          "the whole run (cluster start and stop included) / from the first task to the "
          "last result\n")
    print("| mesh × modes | plain loop, 1 thread | Dask, 1 warmed worker (overhead) | "
          f"Dask, {local_workers()} workers | surfaces / min | peak RSS a worker |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for grid, k, count, loop, one, many, peak in rows:
        verts = {40: "5,025", 80: "20,081", 120: "45,225"}.get(grid, str(grid))
        print(f"| {verts} × {k} | {loop:.2f} s | {one.compute_seconds:.2f} s "
              f"({100 * (one.compute_seconds / loop - 1):+.0f} %) | {many.seconds:.1f} / "
              f"{many.compute_seconds:.1f} s | {60 * count / many.seconds:.1f} | "
              f"{peak:.0f} MiB |")


_STAGE_SCRIPT = r"""
import json, resource, sys, time
from threadpoolctl import threadpool_limits
from lbcore.analysis import Settings, analyze
from lbcore.eigen import slicing
grid, k, threads = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
slicing.default_workers = threads
analyze(Settings(grid=10, k=5))  # imports and the compiled kernel
with threadpool_limits(threads):
    r = analyze(Settings(grid=grid, k=k, snr_db=80.0))
t = dict(r.timings)
t["n"] = r.surface.n_vertices
t["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(t))
"""


def growth(grids: list[int], k: int, thread_counts: tuple[int, ...]) -> None:
    results = {}
    for threads in thread_counts:
        for g in grids:
            out = subprocess.run([sys.executable, "-c", _STAGE_SCRIPT, str(g), str(k),
                                  str(threads)], capture_output=True, text=True, check=True)
            results[(threads, g)] = json.loads(out.stdout.strip().splitlines()[-1])
    stages = ("mesh", "curvature", "operators", "eigensolve", "total")
    for threads in thread_counts:
        print(f"\n{threads} thread(s), k = {k}\n")
        print("| vertices | " + " | ".join(stages) + " | peak memory |")
        print("| ---: |" + " ---: |" * (len(stages) + 1))
        for g in grids:
            r = results[(threads, g)]
            print(f"| {r['n']:,} | " + " | ".join(f"{r[s]:.2f} s" for s in stages)
                  + f" | {r['peak_mib']:.0f} MiB |")
        n = np.array([results[(threads, g)]["n"] for g in grids], dtype=float)
        exps = []
        for s in stages:
            t = np.array([max(results[(threads, g)][s], 1e-6) for g in grids])
            exps.append(np.polyfit(np.log(n), np.log(t), 1)[0])
        print("| growth exponent | " + " | ".join(f"{e:.2f}" for e in exps) + " | |")
        if 120 in grids and 240 in grids:
            big, mid = results[(threads, 240)], results[(threads, 120)]
            print(f"\n{big['n']:,} vs {mid['n']:,} vertices: {big['total'] / mid['total']:.2f}× "
                  "the time")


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
    c = sub.add_parser("browse")
    c.add_argument("--surfaces", type=int, default=10_000)
    args = p.parse_args()
    if args.what == "throughput":
        with threadpool_limits(1):
            throughput(args.surfaces, args.rounds)
    elif args.what == "growth":
        growth([int(g) for g in args.grids.split(",")], args.k,
               tuple(int(t) for t in args.threads.split(",")))
    else:
        browse(args.surfaces)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\n(benchmark process peak RSS {peak:.0f} MiB)")


if __name__ == "__main__":
    main()
