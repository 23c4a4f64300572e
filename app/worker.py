"""Runs the engine's stages off the GUI thread; the latest request wins.

Each request carries a generation number. The pipeline is a generator that
yields after each stage (superqt's ``thread_worker`` runs it, and ``quit()``
stops it between stages); results cross to the GUI thread as plain objects via
Qt signals, and a result whose generation is not the latest is dropped.
``sync=True`` runs the same generator on the calling thread, for tests.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass

from PySide6.QtCore import QObject, QThreadPool, Signal
from superqt.utils import thread_worker

from lbcore.analysis import build_surface
from lbcore.curvature import estimate_curvature
from lbcore.eigensolver import solve_eigenbasis
from lbcore.operators import assemble

from .state import ViewerState

__all__ = ["Job", "Runner", "pipeline"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Job:
    """One request: a frozen state and its generation number."""

    generation: int
    state: ViewerState


def pipeline(job: Job) -> Iterator[tuple[str, int, object]]:
    """The stages of a geometry change, as ``(kind, generation, payload)``.

    Kinds: ``stage`` (payload: a description), ``surface``, ``curvature``,
    ``eigen`` (payload: ``(operators, eigenbasis)``), ``done`` (seconds taken),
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
    eig = solve_eigenbasis(ops, k, s.solver, seed=s.seed)
    yield ("eigen", g, (ops, eig))
    yield ("done", g, time.perf_counter() - t0)


class Runner(QObject):
    """Starts pipelines and forwards the latest one's results.

    Signals
    -------
    stage(str) : what is being computed.
    result(str, object) : a stage's result (``surface``, ``curvature``, ``eigen``, ``done``).
    failed(str) : a job's error, as one line.
    """

    stage = Signal(str)
    result = Signal(str, object)
    failed = Signal(str)

    def __init__(self, sync: bool = False, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.sync = sync
        self.generation = 0
        self.dropped = 0
        self._worker = None

    @property
    def busy(self) -> bool:
        """Whether a job is running."""
        return self._worker is not None

    def submit(self, state: ViewerState) -> int:
        """Start computing ``state``; returns its generation."""
        self.generation += 1
        job = Job(self.generation, state)
        self.stop()
        if self.sync:
            for item in pipeline(job):
                self._deliver(item)
            return job.generation
        worker = thread_worker(pipeline, start_thread=False)(job)
        worker.yielded.connect(self._deliver)
        worker.finished.connect(lambda w=worker: self._finished(w))
        self._worker = worker
        worker.start()
        return job.generation

    def stop(self) -> None:
        """Ask the running job to stop at its next stage boundary."""
        if self._worker is not None:
            self._worker.quit()
            self._worker = None

    def wait(self, timeout_ms: int = 10000) -> None:
        """Stop and wait for any running job (used when the window closes)."""
        self.stop()
        QThreadPool.globalInstance().waitForDone(timeout_ms)

    def _finished(self, worker) -> None:
        if self._worker is worker:
            self._worker = None

    def _deliver(self, item: tuple[str, int, object]) -> None:
        kind, generation, payload = item
        if generation != self.generation:
            self.dropped += 1
            return
        if kind == "stage":
            self.stage.emit(str(payload))
        elif kind == "error":
            self.failed.emit(str(payload))
        else:
            self.result.emit(kind, payload)
