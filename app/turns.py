"""GUI-thread work spread over event-loop turns, so that no single turn stalls the window.

On software OpenGL one 3-D view takes 20–45 ms to render and the spectrum plot
about as long to draw; doing all of them in the handler of one result would hold
the GUI thread for a few hundred milliseconds. :class:`TurnQueue` runs one task
per turn of the event loop instead, so input, painting and timers get their turn
in between. Tasks have keys: a task added under a key that is already waiting
replaces it (in its place), so four camera moves in a row render each view once.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Hashable

from PySide6.QtCore import QObject, QTimer, Signal

__all__ = ["TurnQueue"]

log = logging.getLogger(__name__)


class TurnQueue(QObject):
    """Runs queued callables one per event-loop turn, in order, latest per key.

    Signals
    -------
    failed(str) : a task raised; the message is one line (the task is dropped,
        the others still run).
    """

    failed = Signal(str)

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._tasks: dict[Hashable, Callable[[], object]] = {}
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(0)
        self._timer.timeout.connect(self._run_one)

    def __len__(self) -> int:
        return len(self._tasks)

    def add(self, key: Hashable, task: Callable[[], object]) -> None:
        """Queue ``task`` under ``key`` (replacing a waiting task with that key)."""
        self._tasks[key] = task
        if not self._timer.isActive():
            self._timer.start()

    def discard(self, key: Hashable) -> None:
        """Drop the waiting task with ``key``, if any."""
        self._tasks.pop(key, None)

    def flush(self) -> None:
        """Run everything waiting now (before a screenshot, for instance)."""
        while self._tasks:
            self._run_one()

    def clear(self) -> None:
        """Forget everything waiting (the window is closing)."""
        self._tasks.clear()
        self._timer.stop()

    def _run_one(self) -> None:
        if not self._tasks:
            return
        key = next(iter(self._tasks))
        task = self._tasks.pop(key)
        try:
            task()
        except Exception as exc:  # noqa: BLE001 - shown in the window, never lost
            log.exception("GUI task %r failed", key)
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            self.failed.emit(f"{type(exc).__name__}: {text}")
        if self._tasks and not self._timer.isActive():
            self._timer.start()
