"""The engine side of the viewer: the staged pipeline, and the process that serves it.

Nothing here imports Qt, so the engine process starts quickly and never touches
the GUI. See :mod:`app.worker` for the GUI side.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass

from lbcore.analysis import build_surface
from lbcore.curvature import estimate_curvature
from lbcore.eigensolver import solve_eigenbasis
from lbcore.operators import assemble

from .state import ViewerState

__all__ = ["Job", "pipeline", "serve"]

log = logging.getLogger(__name__)

#: Modes solved and shown first when many are asked for (the rest follow).
FIRST_MODES = 50


@dataclass(frozen=True)
class Job:
    """One request: a frozen state and its generation number."""

    generation: int
    state: ViewerState


def pipeline(job: Job) -> Iterator[tuple[str, int, object]]:
    """The stages of a geometry change, as ``(kind, generation, payload)``.

    Kinds: ``stage`` (payload: a description), ``surface``, ``curvature``,
    ``eigen`` (payload: ``(operators, eigenbasis)``; twice when more than
    ``2 × FIRST_MODES`` modes are wanted: the first ``FIRST_MODES``, then all),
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
    if k > 2 * FIRST_MODES:
        # Progressive: the first modes come in a few seconds, the full basis later.
        yield ("stage", g, f"eigensolve: first {FIRST_MODES} modes")
        first = solve_eigenbasis(ops, FIRST_MODES, s.solver, seed=s.seed)
        yield ("eigen", g, (ops, first))
    yield ("stage", g, f"eigensolve: {k} modes of {surface.n_vertices:,} vertices")
    eig = solve_eigenbasis(ops, k, s.solver, seed=s.seed)
    yield ("eigen", g, (ops, eig))
    yield ("done", g, time.perf_counter() - t0)


def serve(conn) -> None:
    """The engine process: run jobs from ``conn``, send back every stage.

    A ``None`` job ends the process. Between stages, a newer job waiting in the
    pipe replaces the current one.
    """
    pending: Job | None = None
    while True:
        job = pending if pending is not None else conn.recv()
        pending = None
        if job is None:
            return
        for item in pipeline(job):
            conn.send(item)
            if conn.poll():
                newer = conn.recv()
                while conn.poll():
                    newer = conn.recv()
                if newer is None:
                    return
                pending = newer
                break
