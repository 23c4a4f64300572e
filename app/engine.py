"""The engine side of the viewer: the staged pipeline, and the process that serves it.

Nothing here imports Qt, so the engine process starts quickly and never touches
the GUI. See :mod:`app.worker` for the GUI side.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from lbcore.analysis import build_surface, field_values
from lbcore.curvature import estimate_curvature
from lbcore.eigen import Cancelled, solve_eigenbasis
from lbcore.operators import assemble
from lbcore.spectral import project, reconstruct

from .state import FIELD_NAMES, ViewerState
from .transfer import SHARED, exit_on_terminate, send_item

__all__ = ["Job", "Projections", "pipeline", "serve"]

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class Job:
    """One request: a frozen state and its generation number."""

    generation: int
    state: ViewerState


def pipeline(job: Job) -> Iterator[tuple[str, int, object]]:
    """The stages of a geometry change, as ``(kind, generation, payload)``.

    Kinds: ``stage`` (payload: a description), ``surface``, ``curvature``,
    ``eigen`` (payload: ``(operators, eigenbasis, projections)``; first partial
    bases, the modes converged so far, then the full one; ``operators`` is
    ``None`` after the first; see :class:`Projections`),
    ``done`` (seconds taken),
    ``error`` (a one-line message: the job's exception, reported like a result so
    that the latest-wins rule applies to it too).
    """
    try:
        yield from _stages(job)
    except Exception as exc:  # noqa: BLE001 - every job error is shown in the window
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        log.warning("job %d failed: %s", job.generation, text)
        yield ("error", job.generation, text)


def _stages(job: Job) -> Iterator[tuple[str, int, object]]:
    t0 = time.perf_counter()
    g = job.generation
    s = job.state.settings()
    yield ("stage", g, "building the surface")
    surface = build_surface(s)
    yield ("surface", g, surface)
    yield ("stage", g, f"curvature ({s.curvature})")
    curvature = estimate_curvature(surface.vertices, surface.faces, s.curvature)
    yield ("curvature", g, curvature)
    yield ("stage", g, "assembling C and B")
    ops = assemble(surface.vertices, surface.faces, s.boundary)
    k = min(s.k, surface.n_vertices - 1)
    yield ("stage", g, f"eigensolve: {k} modes of {surface.n_vertices:,} vertices")
    sent_ops = False
    for eig in _progressive_eigenbasis(ops, k, s.solver, s.seed):
        extra = projections(surface, curvature, ops.mass, eig.vectors, job.state.k)
        # the operators cross the pipe once; later bases of the same job come alone
        yield ("eigen", g, (None if sent_ops else ops, eig, extra))
        sent_ops = True
    yield ("done", g, time.perf_counter() - t0)


@dataclass(frozen=True)
class Projections:
    """What the window needs of an eigenbasis besides the eigenpairs, computed here.

    Each of these reads the whole basis (45,225 × 300 doubles, 108 MB); done in
    the window they would hold its GUI thread 10–50 ms apiece.

    Attributes
    ----------
    coords : ndarray, shape (K, 3)
        ``Φᵀ B V``: the vertex coordinates' coefficients, mm².
    coefficients : dict of str to ndarray, shape (K,)
        ``Φᵀ B f`` of each field of :data:`app.state.FIELD_NAMES`.
    k : int
        The mode count of ``reconstruction``.
    reconstruction : ndarray, shape (n_vertices, 3)
        The vertices rebuilt from the first ``k`` modes, mm.
    """

    coords: np.ndarray
    coefficients: dict[str, np.ndarray]
    k: int
    reconstruction: np.ndarray


def projections(surface, curvature, mass: np.ndarray, vectors: np.ndarray,
                k: int) -> Projections:
    """The :class:`Projections` of ``vectors`` (shape (n, K)) for the window's ``k``."""
    names = list(FIELD_NAMES)
    # One product for the coordinates and every field: the basis is read once.
    columns = np.column_stack([surface.vertices]
                              + [field_values(surface, curvature, name) for name in names])
    both = project(vectors, mass, columns)
    coords = np.ascontiguousarray(both[:, :3])
    coefficients = {name: np.ascontiguousarray(both[:, 3 + i]) for i, name in enumerate(names)}
    k = max(1, min(int(k), vectors.shape[1]))
    return Projections(coords, coefficients, k, reconstruct(vectors, coords, k))


class _Cancelled(Exception):
    pass


def _progressive_eigenbasis(ops, k: int, solver: str, seed: int) -> Iterator:
    """The eigenbasis, preceded by partial ones as their modes converge.

    The solve runs in a thread of this (engine) process so that partial bases can
    be yielded while it goes on; abandoning the generator (a newer job) stops the
    solve within a block of solves (``stop``), so it does not compete with the next.
    """
    found: queue.Queue = queue.Queue()
    cancel = threading.Event()
    outcome: dict[str, object] = {}

    def progress(partial) -> None:
        if cancel.is_set():
            raise _Cancelled
        found.put(partial)

    def run() -> None:
        try:
            outcome["basis"] = solve_eigenbasis(ops, k, solver, seed=seed, progress=progress,
                                                stop=cancel.is_set, allocate=SHARED.allocate)
        except (_Cancelled, Cancelled):
            pass
        except Exception as exc:  # noqa: BLE001 - handed to the generator, re-raised there
            outcome["error"] = exc
        finally:
            found.put(None)

    thread = threading.Thread(target=run, name="eigensolve", daemon=True)
    thread.start()
    try:
        while (partial := found.get()) is not None:
            yield partial
    finally:
        cancel.set()
    thread.join()
    if "error" in outcome:
        raise outcome["error"]  # type: ignore[misc]
    yield outcome["basis"]


def _warm_up() -> None:
    from lbcore.curvature.jet_kernel import warm_up

    try:
        warm_up()
    except Exception:  # noqa: BLE001 - only a head start; the first fit will say what is wrong
        log.exception("warming up the jet fits failed")


def serve(conn) -> None:
    """The engine process: run jobs from ``conn``, send back every stage.

    A ``None`` job ends the process. Between stages, a newer job waiting in the
    pipe replaces the current one.
    """
    # It runs at normal priority: since the window renders on a thread of its own it
    # needs little CPU, and at nice 10 (session 2) a geometry change at 20,081
    # vertices took 14.3 s instead of 10.8 s on this shared machine, stalls no shorter.
    # The compiled jet fits load (~1 s: numba and the cached code) while the window builds.
    threading.Thread(target=_warm_up, name="warm-up", daemon=True).start()
    exit_on_terminate()  # a terminated engine unlinks its shared blocks too
    pending: Job | None = None
    while True:
        job = pending if pending is not None else conn.recv()
        pending = None
        if job is None:
            return
        for item in pipeline(job):
            send_item(conn, item)
            if conn.poll():
                newer = conn.recv()
                while conn.poll():
                    newer = conn.recv()
                if newer is None:
                    return
                pending = newer
                break
