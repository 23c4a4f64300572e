"""Our Zernike polynomials against prysm's: speed and agreement, in one run.

Evaluates the first N unit-RMS OSA/ANSI terms at the 20,081 vertices of the model's
lattice (the basis a fit uses) with :func:`lbcore.zernike.zernike_basis` and with
prysm (``prysm.polynomials.zernike_nm_sequence``, ``norm=True``), prints the median
times and the largest difference. prysm is optional (``pip install prysm``). Run::

    python benchmarks/zernike.py [--orders 10,20,30] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lbcore.mesh import disk_mesh
from lbcore.zernike import j_to_nm, modes_for_order, zernike_basis


def median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", default="10,20,30")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    try:
        from prysm.polynomials import zernike_nm_sequence
    except ImportError:  # pragma: no cover
        zernike_nm_sequence = None
    xy, _ = disk_mesh(80, 5.0)
    x, y = xy[:, 0] / 5.0, xy[:, 1] / 5.0
    r, t = np.hypot(x, y), np.arctan2(y, x)
    print("| order | terms | lbcore s | prysm s | max abs difference |")
    print("| ---: | ---: | ---: | ---: | ---: |")
    for order in (int(o) for o in args.orders.split(",")):
        n = modes_for_order(order)
        t_own, own = median_time(lambda n=n: zernike_basis(xy[:, 0], xy[:, 1], n, 5.0),
                                 args.repeats)
        if zernike_nm_sequence is None:
            print(f"| {order} | {n} | {t_own:.4f} | n/a | n/a |")
            continue
        nms = [j_to_nm(j) for j in range(n)]
        t_pr, pr = median_time(lambda nms=nms: np.column_stack(
            list(zernike_nm_sequence(nms, r, t, norm=True))), args.repeats)
        diff = float(np.abs(np.asarray(own) - np.asarray(pr)).max())
        print(f"| {order} | {n} | {t_own:.4f} | {t_pr:.4f} | {diff:.1e} |", flush=True)


if __name__ == "__main__":
    main()
