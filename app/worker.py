"""Runs the engine's stages in a separate process; the latest request wins.

Why a process and not a thread: ARPACK, LAPACK's ``eigh`` and scipy's sparse
products hold Python's GIL for seconds at a time, which would freeze the window.
The engine process (:func:`app.engine.serve`) is started once and kept; the GUI
sends it frozen jobs (a generation number and a :class:`~app.state.ViewerState`)
over a pipe, and a listener thread (blocked on the pipe with the GIL released)
forwards each stage's result to the GUI thread through a queued Qt signal.
Between stages the engine looks for a newer job and, if there is one, abandons
the old; the GUI also drops any result whose generation is not the latest.

``sync=True`` runs the same pipeline on the calling thread, for tests.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import signal
import threading
from collections.abc import Iterator

from PySide6.QtCore import QObject, Qt, Signal

from .engine import Job, pipeline, serve
from .state import ViewerState
from .transfer import receive_items

__all__ = ["Runner"]

log = logging.getLogger(__name__)


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while a child process is started, so that the child inherits it.

    A Ctrl+C in the terminal reaches the whole process group; the window closes on
    it and stops the engine itself. Python leaves an inherited ``SIG_IGN`` in place,
    so the engine never sees a ``KeyboardInterrupt``, not even during its imports.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _listen(conn, ended: threading.Event) -> Iterator[tuple[str, int, object]]:
    """Yield whatever the engine process sends; ``("exit", 0, None)`` when it is gone.

    ``ended`` is set when the listener stops reading: only then may the pipe be
    closed (closed while a read waits, its file number could be reused by the next
    engine's pipe, and this listener would read that engine's messages).
    """
    try:
        yield from receive_items(conn)
    finally:
        ended.set()


class Runner(QObject):
    """Sends requests to the engine and forwards the latest one's results.

    Signals
    -------
    stage(str) : what is being computed.
    result(str, object) : a stage's result (``surface``, ``curvature``, ``eigen``, ``done``).
    failed(str) : a job's error, as one line.
    """

    stage = Signal(str)
    result = Signal(str, object)
    failed = Signal(str)
    _received = Signal(object)  # listener thread -> GUI thread (queued): one item

    def __init__(self, sync: bool = False, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.sync = sync
        self.generation = 0
        self.finished_generation = 0
        self.dropped = 0
        self._conn = None
        self._process = None
        self._listener: threading.Thread | None = None
        self._listener_ended = threading.Event()
        self._received.connect(self._deliver, Qt.ConnectionType.QueuedConnection)

    @property
    def busy(self) -> bool:
        """Whether the latest request is still being computed."""
        return self.finished_generation < self.generation

    def _start_engine(self) -> None:
        ctx = mp.get_context("spawn")
        here, there = ctx.Pipe()
        self._process = ctx.Process(target=serve, args=(there,), daemon=True,
                                    name="lbviewer-engine")
        with _sigint_ignored():  # inherited: a Ctrl+C during its imports is the window's
            self._process.start()
        there.close()
        self._conn = here
        self._listener_ended = ended = threading.Event()

        def forward() -> None:
            for item in _listen(here, ended):
                try:
                    self._received.emit(item)
                except RuntimeError:  # the window and its runner are gone
                    log.debug("an item for a closed window: %s", item[0])
                    return

        # A thread of its own, not one of Qt's global pool (as many threads as cores:
        # two listeners that never return would leave none for the next window).
        self._listener = threading.Thread(target=forward, name="lbviewer-listener",
                                          daemon=True)
        self._listener.start()

    def submit(self, state: ViewerState) -> int:
        """Start computing ``state``; returns its generation."""
        self.generation += 1
        job = Job(self.generation, state)
        if self.sync:
            for item in pipeline(job):
                self._deliver(item)
            return job.generation
        if self._process is None:
            self._start_engine()
        self._conn.send(job)
        return job.generation

    def wait(self, timeout_ms: int = 10000) -> None:
        """Stop the engine process (used when the window closes)."""
        if self._process is None:
            return
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._process.join(timeout_ms / 1000)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(2)
        self._process = None
        # The engine is gone, so the listener reads the pipe's end: close it after that.
        if not self._listener_ended.wait(5):
            log.warning("the engine's listener did not stop")
        self._conn.close()
        self.finished_generation = self.generation

    def _deliver(self, item: tuple[str, int, object]) -> None:
        kind, generation, payload = item
        if kind == "exit":
            if self._process is not None:  # not asked to stop: it crashed
                log.error("the engine process stopped (exit code %s)", self._process.exitcode)
                self._process = None
                self._conn.close()  # its listener has stopped: this was its last item
                self.finished_generation = self.generation
                self.failed.emit("the engine process stopped unexpectedly; "
                                 "it restarts with the next change")
            return
        if generation != self.generation:
            self.dropped += 1
            return
        if kind in ("done", "error"):
            self.finished_generation = generation
        if kind == "stage":
            self.stage.emit(str(payload))
        elif kind == "error":
            self.failed.emit(str(payload))
        else:
            self.result.emit(kind, payload)
