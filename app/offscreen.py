"""A 3-D view drawn off screen by VTK, on a thread of its own, and shown as an image.

Why: pyvistaqt's ``QtInteractor`` is a ``QOpenGLWidget``. With one in the window,
Qt composes the whole window through OpenGL on every repaint — a status-bar
message, a moved marker, any render. On a GPU that costs nothing; on software
OpenGL (Mesa llvmpipe, what a remote desktop or a virtual machine gives) it costs
~20 ms for a 1600 × 1000 window, on top of each render. Here the pyvista plotter
renders into an off-screen buffer, the pixels are read back (under 1 ms) and
painted as a ``QImage`` by the raster engine, and the window never touches OpenGL.

Rendering 45,225 vertices takes 20–40 ms on llvmpipe (60–75 ms while the engine
keeps both cores busy), too long for the GUI thread, which must answer input
within 50 ms. VTK releases the GIL while it renders, so every canvas hands its
VTK work to one shared :class:`RenderThread`: the GUI thread posts *jobs*
(callables that change the scene — new points and scalars, a camera move from the
mouse, a pick) and asks for renders; the render thread runs a canvas's jobs in
order, renders it once, reads the pixels back and sends the picture to the GUI
thread with a queued signal. All VTK objects of the canvases are touched by that
thread only (OpenGL contexts belong to one thread at a time); the GUI thread
reaches them through :meth:`OffscreenCanvas.call`, which runs a function there
and waits for it (screenshots, picks, camera resets).

Mouse and keys are forwarded to a ``vtkGenericRenderWindowInteractor`` with the
trackball-camera style that pyvista uses: left drag rotates, shift-left or
middle drag pans, right drag and the wheel zoom.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np
import pyvista as pv
from PySide6.QtCore import QPointF, Qt, QTimer, Signal
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import QSizePolicy, QWidget
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera
from vtkmodules.vtkRenderingCore import vtkPointPicker
from vtkmodules.vtkRenderingUI import vtkGenericRenderWindowInteractor

__all__ = ["OffscreenCanvas", "RenderThread", "render_thread"]

log = logging.getLogger(__name__)

#: After the last quick render, the full picture follows this much later.
STILL_DELAY_MS = 250

_VTK_BUTTONS = {Qt.MouseButton.LeftButton: "Left", Qt.MouseButton.MiddleButton: "Middle",
                Qt.MouseButton.RightButton: "Right"}


class RenderThread:
    """One thread that runs the VTK work of every :class:`OffscreenCanvas`.

    Canvases with work wait in the order they asked; each is served in one go
    (its jobs, then at most one render), so requests that pile up while a render
    runs collapse into one. Daemonic: it idles on a condition variable.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._waiting: dict[OffscreenCanvas, None] = {}  # an ordered set
        self._thread = threading.Thread(target=self._run, name="vtk-render", daemon=True)
        self._thread.start()

    @property
    def ident(self) -> int | None:
        """The thread's identifier."""
        return self._thread.ident

    def schedule(self, canvas: OffscreenCanvas) -> None:
        """Serve ``canvas`` after those already waiting."""
        with self._cond:
            self._waiting.setdefault(canvas, None)
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: bool(self._waiting))
                canvas = next(iter(self._waiting))
                del self._waiting[canvas]
            try:
                canvas._serve()
            except Exception:  # noqa: BLE001 - the thread must outlive any one canvas
                log.exception("render thread: serving a view failed")


_THREAD: RenderThread | None = None
_THREAD_GUARD = threading.Lock()


def render_thread() -> RenderThread:
    """The process's render thread (started on first use)."""
    global _THREAD
    with _THREAD_GUARD:
        if _THREAD is None:
            _THREAD = RenderThread()
        return _THREAD


class OffscreenCanvas(QWidget):
    """A widget showing an off-screen pyvista plotter's picture, with interaction.

    Attributes
    ----------
    plotter : pyvista.Plotter
        The off-screen plotter. Change its scene through :meth:`post` or
        :meth:`call` (they run on the render thread), then :meth:`request_render`.

    Signals
    -------
    interacted() : the user moved the camera (drag or wheel).
    pick_requested(object) : key P over the view; the world point under the
        cursor, shape (3,) mm, or ``None`` if nothing is there.
    hovered(QPointF) : the mouse moved over the view with no button held.
    frame_shown() : a new picture is on screen (emitted in the GUI thread).
    failed(str) : a job raised on the render thread; a one-line message.
    """

    interacted = Signal()
    pick_requested = Signal(object)
    hovered = Signal(QPointF)
    frame_shown = Signal()
    failed = Signal(str)
    _frame = Signal(object, bool)  # render thread → GUI thread (queued): picture, quick

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMinimumSize(120, 90)
        self._thread = render_thread()
        self._jobs: list[Callable[[], object]] = []
        self._jobs_lock = threading.Lock()
        self._dirty = False
        self._serving = False  # the render thread is running this canvas's work
        self._in_flight = 0  # pictures sent but not yet shown
        self._pixels = vtkUnsignedCharArray()
        self._image: QImage | None = None
        self._buttons = 0
        self._cursor = QPointF(0, 0)
        self._closed = False
        self._frame.connect(self._show_frame, Qt.ConnectionType.QueuedConnection)
        self._quick = False
        #: Called on the render thread before each render with ``full`` (False for a
        #: quick render); a view switches between its full and coarse mesh there.
        self.before_render: Callable[[bool], None] | None = None
        #: ``map_point(actor, point_id)``: the vertex a pick on ``actor`` means (or
        #: ``None``); render thread.
        self.map_point: Callable[[object, int], int | None] | None = None
        self._still = QTimer(self)
        self._still.setSingleShot(True)
        self._still.setInterval(STILL_DELAY_MS)
        self._still.timeout.connect(self.request_render)
        self.plotter = pv.Plotter(off_screen=True, window_size=(400, 300))
        self._iren = vtkGenericRenderWindowInteractor()
        # The OpenGL context is made on the render thread, by the first render there.
        self.call(self._initialise)

    def _initialise(self) -> None:
        self.plotter.ren_win.SetMultiSamples(0)  # 4–8× the fill cost on software GL
        self.plotter.show(auto_close=False)  # initialises the render window
        self._iren.SetRenderWindow(self.plotter.ren_win)
        self._iren.SetInteractorStyle(vtkInteractorStyleTrackballCamera())
        self._iren.Initialize()
        self._iren.EnableRenderOff()  # the style must not render on the caller's thread

    # -- work on the render thread ----------------------------------------------------
    def post(self, job: Callable[[], object], render: bool = True, quick: bool = False) -> None:
        """Run ``job()`` on the render thread, then render if ``render``.

        ``quick``: see :meth:`request_render`.
        """
        if self._closed:
            return
        with self._jobs_lock:
            self._jobs.append(job)
            self._dirty = self._dirty or render
            self._quick = self._quick or (render and quick)
        self._thread.schedule(self)

    def call(self, fn: Callable[[], Any], timeout: float = 60.0) -> Any:
        """Run ``fn()`` on the render thread after the jobs before it; return its value.

        Exceptions raised by ``fn`` are raised here.
        """
        if threading.get_ident() == self._thread.ident:
            return fn()
        done: Future = Future()

        def job() -> None:
            try:
                done.set_result(fn())
            except BaseException as exc:  # noqa: BLE001 - handed to the caller
                done.set_exception(exc)

        with self._jobs_lock:
            self._jobs.append(job)
        self._thread.schedule(self)
        return done.result(timeout)

    def request_render(self, quick: bool = False) -> None:
        """Render on the render thread soon (requests collapse until it starts).

        ``quick``: a render while the user interacts — :attr:`before_render` is
        told so (a view may draw less) — followed by a full one once quick ones
        have paused for :data:`STILL_DELAY_MS`.
        """
        if self._closed:
            return
        with self._jobs_lock:
            self._dirty = True
            self._quick = self._quick or quick
        self._thread.schedule(self)

    @property
    def busy(self) -> bool:
        """Whether jobs, a render or a picture on its way to the screen are pending."""
        with self._jobs_lock:
            return (bool(self._jobs) or self._dirty or self._serving or self._in_flight > 0
                    or self._still.isActive())

    def _serve(self) -> None:
        """The render thread's turn for this canvas: its jobs, then one render."""
        with self._jobs_lock:
            jobs, self._jobs = self._jobs, []
            dirty, self._dirty = self._dirty, False
            quick, self._quick = self._quick, False
            self._serving = True
        try:
            self._run_jobs(jobs, dirty, quick)
        finally:
            with self._jobs_lock:
                self._serving = False

    def _run_jobs(self, jobs: list[Callable[[], object]], dirty: bool, quick: bool) -> None:
        for job in jobs:
            try:
                job()
            except Exception as exc:  # noqa: BLE001 - shown in the window, never lost
                log.exception("view job failed")
                text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                self.failed.emit(f"{type(exc).__name__}: {text}")
        if dirty and not self._closed:
            if self.before_render is not None:
                self.before_render(not quick)
            self.plotter.render()
            image = self._grab()
            with self._jobs_lock:
                self._in_flight += 1
            self._frame.emit(image, quick)

    def _grab(self) -> QImage:
        w, h = self.plotter.ren_win.GetSize()
        self.plotter.ren_win.GetPixelData(0, 0, w - 1, h - 1, 0, self._pixels, 0)
        rgb = np.ascontiguousarray(vtk_to_numpy(self._pixels).reshape(h, w, 3)[::-1])
        return QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()

    # -- drawing (GUI thread) -----------------------------------------------------------
    def _show_frame(self, image: QImage, quick: bool) -> None:
        with self._jobs_lock:
            self._in_flight -= 1
        if self._closed:
            return
        if quick:
            self._still.start()  # (again): the full picture once quick ones pause
        image.setDevicePixelRatio(self.devicePixelRatioF())
        self._image = image
        self.repaint()
        self.frame_shown.emit()

    def refresh(self) -> None:
        """Render now, on the render thread, and show the picture before returning."""
        if self._closed:
            return
        with self._jobs_lock:
            self._dirty = False
        self._still.stop()

        def full() -> QImage:
            if self.before_render is not None:
                self.before_render(True)
            self.plotter.render()
            return self._grab()

        image = self.call(full)
        image.setDevicePixelRatio(self.devicePixelRatioF())
        self._image = image
        self.repaint()
        self.frame_shown.emit()

    def paintEvent(self, _event) -> None:  # noqa: N802 - Qt's name
        """Paint the latest picture (no rendering here)."""
        painter = QPainter(self)
        if self._image is None:
            painter.fillRect(self.rect(), Qt.GlobalColor.white)
        else:
            painter.drawImage(0, 0, self._image)
        painter.end()

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Resize the off-screen buffer to the widget and render again."""
        super().resizeEvent(event)
        ratio = self.devicePixelRatioF()
        w, h = max(1, round(self.width() * ratio)), max(1, round(self.height() * ratio))

        def resize() -> None:
            self.plotter.window_size = (w, h)
            self._iren.SetSize(w, h)

        self.post(resize)

    # -- interaction (events from the GUI thread, handled on the render thread) -------
    def _event_info(self, pos: QPointF, modifiers) -> Callable[[], None]:
        ratio = self.devicePixelRatioF()
        self._cursor = QPointF(pos)
        x, y = round(pos.x() * ratio), round(pos.y() * ratio)
        ctrl = int(bool(modifiers & Qt.KeyboardModifier.ControlModifier))
        shift = int(bool(modifiers & Qt.KeyboardModifier.ShiftModifier))
        return lambda: self._iren.SetEventInformationFlipY(x, y, ctrl, shift, "\0", 0, None)

    def _vtk_event(self, pos: QPointF, modifiers, name: str, render: bool = True) -> None:
        info = self._event_info(pos, modifiers)

        def job() -> None:
            info()
            getattr(self._iren, name)()

        self.post(job, render, quick=True)

    def mousePressEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Start a camera drag (left: rotate, middle: pan, right: zoom)."""
        name = _VTK_BUTTONS.get(event.button())
        if name is not None:
            self._vtk_event(event.position(), event.modifiers(), f"{name}ButtonPressEvent",
                            render=False)
        self._buttons += 1

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """End a camera drag."""
        name = _VTK_BUTTONS.get(event.button())
        if name is not None:
            self._vtk_event(event.position(), event.modifiers(), f"{name}ButtonReleaseEvent")
        self._buttons = max(0, self._buttons - 1)

    def mouseMoveEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Move the camera while a button is held; otherwise report a hover."""
        if not self._buttons:
            self._cursor = QPointF(event.position())
            self.hovered.emit(QPointF(event.position()))
            return
        self._vtk_event(event.position(), event.modifiers(), "MouseMoveEvent")
        self.interacted.emit()

    def wheelEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Zoom."""
        step = event.angleDelta().y()
        if step:
            name = "MouseWheelForwardEvent" if step > 0 else "MouseWheelBackwardEvent"
            self._vtk_event(event.position(), event.modifiers(), name)
            self.interacted.emit()

    def keyPressEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """P picks the vertex under the cursor."""
        if event.key() == Qt.Key.Key_P:
            self.pick_requested.emit(self.world_point(self._cursor))
        else:
            super().keyPressEvent(event)

    # -- picking --------------------------------------------------------------------------
    def _display(self, pos: QPointF) -> tuple[float, float]:
        ratio = self.devicePixelRatioF()
        return pos.x() * ratio, pos.y() * ratio

    def _pick(self, x: float, y: float) -> vtkPointPicker | None:
        """Pick at display pixel (x, y from the top left); render thread only."""
        h = self.plotter.ren_win.GetSize()[1]
        picker = vtkPointPicker()
        picker.SetTolerance(0.01)
        if not picker.Pick(x, h - 1 - y, 0.0, self.plotter.renderer):
            return None
        return picker

    def world_point(self, pos: QPointF) -> np.ndarray | None:
        """The point of the surface under widget position ``pos``, or ``None``."""
        x, y = self._display(pos)

        def pick() -> np.ndarray | None:
            picker = self._pick(x, y)
            return None if picker is None else np.asarray(picker.GetPickPosition(), float)

        return self.call(pick)

    def vertex_at_later(self, pos: QPointF, report: Callable[[int], None],
                        latest: Callable[[], QPointF] | None = None) -> None:
        """Pick the vertex under ``pos`` on the render thread and ``report(index)`` there.

        ``latest()``, if given, is asked for the position when the pick runs (so a
        pick that waited behind a render uses where the mouse is by then).
        """
        ratio = self.devicePixelRatioF()

        def pick() -> None:
            where = latest() if latest is not None else pos
            idx = self._picked_vertex(self._pick(where.x() * ratio, where.y() * ratio))
            if idx is not None:
                report(idx)

        self.post(pick, render=False)

    def vertex_at(self, pos: QPointF) -> int | None:
        """The index of the vertex under widget position ``pos``, or ``None``."""
        x, y = self._display(pos)

        return self.call(lambda: self._picked_vertex(self._pick(x, y)))

    def _picked_vertex(self, picker: vtkPointPicker | None) -> int | None:
        if picker is None or picker.GetPointId() < 0:
            return None
        idx = int(picker.GetPointId())
        if self.map_point is not None:
            return self.map_point(picker.GetActor(), idx)
        return idx

    def close(self) -> bool:  # noqa: D102 - QWidget.close, plus the render window
        if not self._closed:
            def finish() -> None:
                self._closed = True
                self._iren.SetRenderWindow(None)
                self.plotter.close()

            try:
                self.call(finish)
            except Exception:  # noqa: BLE001 - closing must not fail
                log.exception("closing a view failed")
                self._closed = True
        return super().close()
