"""Let a Dask worker keep its large arrays on the heap, as a plain Python process does.

A Dask nanny starts its worker with ``MALLOC_TRIM_THRESHOLD_=65536`` (the
``distributed.nanny.pre-spawn-environ`` default). Setting any of glibc's malloc
tunables switches off its *dynamic* mmap threshold: every allocation above 128 KiB is
then a fresh ``mmap`` whose pages the kernel must fault in and zero, and unmapped again
on ``free``. A surface's eigensolve allocates blocks of a few MiB thousands of times, so
the same task ran 15–25 % slower in a worker than in a plain loop (20,081 vertices ×
300 modes: 2.4 s against 2.0 s for the eigensolve; the mesh and operators twice as
slow). :class:`HeapPlugin` sets on each worker the thresholds glibc's dynamic rule
settles at in a plain process (arrays up to 32 MiB from the heap; up to twice that
kept at its top), which gives the worker the loop's speed back; larger arrays are
still mapped and returned to the system on ``free``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import sys
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["HeapPlugin", "keep_large_arrays_on_heap", "MMAP_THRESHOLD", "TRIM_THRESHOLD"]

log = logging.getLogger(__name__)

#: glibc's ``DEFAULT_MMAP_THRESHOLD_MAX`` on 64-bit systems, bytes: the largest
#: threshold its dynamic rule reaches.
MMAP_THRESHOLD = 32 << 20
#: What the dynamic rule pairs with it (twice the mmap threshold), bytes.
TRIM_THRESHOLD = 2 * MMAP_THRESHOLD

_M_TRIM_THRESHOLD = -1  # <malloc.h>
_M_MMAP_THRESHOLD = -3


def keep_large_arrays_on_heap() -> bool:
    """Set this process's glibc mmap and trim thresholds to :data:`MMAP_THRESHOLD`.

    Only where glibc's dynamic threshold has been switched off by a
    ``MALLOC_*_THRESHOLD_`` variable (as a Dask nanny does); elsewhere glibc's own
    rule is left alone.

    Returns
    -------
    bool
        Whether the thresholds were set (False off Linux/glibc, or with no tunable set).
    """
    if not sys.platform.startswith("linux"):
        return False
    if not any(os.environ.get(v) for v in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_",
                                           "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_")):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and others: nothing to do
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    log.debug("malloc thresholds: mmap %d, trim %d bytes (%s)", MMAP_THRESHOLD,
              TRIM_THRESHOLD, "set" if ok else "refused")
    return ok


class HeapPlugin(WorkerPlugin):
    """A Dask worker plugin that calls :func:`keep_large_arrays_on_heap` on each worker.

    Registered with the scheduler, so that workers which join later, or are restarted
    after dying, get it too.
    """

    name = "lbcore-heap"

    def setup(self, worker: Any) -> None:  # noqa: ARG002 - Dask's WorkerPlugin interface
        """Called by Dask on each worker as it starts (or when the plugin arrives)."""
        keep_large_arrays_on_heap()
