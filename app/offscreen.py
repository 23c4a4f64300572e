"""A 3-D view drawn off screen by VTK and shown as an image in a plain Qt widget.

Why: pyvistaqt's ``QtInteractor`` is a ``QOpenGLWidget``. With one in the window,
Qt composes the whole window through OpenGL on every repaint — a status-bar
message, a moved marker, any render. On a GPU that costs nothing; on software
OpenGL (Mesa llvmpipe, what a remote desktop or a virtual machine gives) it costs
~20 ms for a 1600 × 1000 window, on top of each render. Here the pyvista plotter
renders into an off-screen buffer (20 ms for 45,225 vertices at 600 × 340 on
llvmpipe), the pixels are read back (under 1 ms) and painted as a ``QImage`` by
the raster engine, and the window never touches OpenGL.

Mouse and keys are forwarded to a ``vtkGenericRenderWindowInteractor`` with the
trackball-camera style that pyvista uses: left drag rotates, shift-left or
middle drag pans, right drag and the wheel zoom.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import QSizePolicy, QWidget
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera
from vtkmodules.vtkRenderingCore import vtkPointPicker
from vtkmodules.vtkRenderingUI import vtkGenericRenderWindowInteractor

__all__ = ["OffscreenCanvas"]

_VTK_BUTTONS = {Qt.MouseButton.LeftButton: "Left", Qt.MouseButton.MiddleButton: "Middle",
                Qt.MouseButton.RightButton: "Right"}


class OffscreenCanvas(QWidget):
    """A widget showing an off-screen pyvista plotter's picture, with interaction.

    Attributes
    ----------
    plotter : pyvista.Plotter
        The off-screen plotter (``plotter.render()`` draws it; call
        :meth:`refresh` to render and show the result).

    Signals
    -------
    interacted() : the user moved the camera (drag or wheel).
    pick_requested(object) : key P over the view; the world point under the
        cursor, shape (3,) mm, or ``None`` if nothing is there.
    hovered(QPointF) : the mouse moved over the view with no button held.
    """

    interacted = Signal()
    pick_requested = Signal(object)
    hovered = Signal(QPointF)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMinimumSize(120, 90)
        self.plotter = pv.Plotter(off_screen=True, window_size=(400, 300))
        self.plotter.ren_win.SetMultiSamples(0)  # 4–8× the fill cost on software GL
        self.plotter.show(auto_close=False)  # initialises the render window
        self._iren = vtkGenericRenderWindowInteractor()
        self._iren.SetRenderWindow(self.plotter.ren_win)
        self._iren.SetInteractorStyle(vtkInteractorStyleTrackballCamera())
        self._iren.Initialize()
        self._pixels = vtkUnsignedCharArray()
        self._image: QImage | None = None
        self._buttons = 0
        self._cursor = QPointF(0, 0)
        self._closed = False

    # -- drawing ----------------------------------------------------------------------
    def refresh(self) -> None:
        """Render the plotter and show the picture (schedules a paint)."""
        if self._closed:
            return
        self.plotter.render()
        self._grab()
        self.update()

    def _grab(self) -> None:
        w, h = self.plotter.ren_win.GetSize()
        self.plotter.ren_win.GetPixelData(0, 0, w - 1, h - 1, 0, self._pixels, 0)
        rgb = np.ascontiguousarray(vtk_to_numpy(self._pixels).reshape(h, w, 3)[::-1])
        self._image = QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()
        self._image.setDevicePixelRatio(self.devicePixelRatioF())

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
        if self._closed:
            return
        ratio = self.devicePixelRatioF()
        w, h = max(1, round(self.width() * ratio)), max(1, round(self.height() * ratio))
        self.plotter.window_size = (w, h)
        self._iren.SetSize(w, h)
        self.refresh()

    # -- interaction ------------------------------------------------------------------
    def _event_info(self, pos: QPointF, modifiers) -> None:
        ratio = self.devicePixelRatioF()
        self._cursor = pos
        self._iren.SetEventInformationFlipY(
            round(pos.x() * ratio), round(pos.y() * ratio),
            int(bool(modifiers & Qt.KeyboardModifier.ControlModifier)),
            int(bool(modifiers & Qt.KeyboardModifier.ShiftModifier)), "\0", 0, None)

    def _button(self, event, phase: str) -> None:
        """Hand a button ``Press`` or ``Release`` to VTK (left, middle, right)."""
        self._event_info(event.position(), event.modifiers())
        name = _VTK_BUTTONS.get(event.button())
        if name is not None:
            getattr(self._iren, f"{name}Button{phase}Event")()

    def mousePressEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Start a camera drag (left: rotate, middle: pan, right: zoom)."""
        self._button(event, "Press")
        self._buttons += 1

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """End a camera drag."""
        self._button(event, "Release")
        self._buttons = max(0, self._buttons - 1)
        self.refresh()

    def mouseMoveEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Move the camera while a button is held; otherwise report a hover."""
        self._event_info(event.position(), event.modifiers())
        if not self._buttons:
            self.hovered.emit(QPointF(event.position()))
        else:
            self._iren.MouseMoveEvent()  # the style moves the camera and renders
            self._grab()
            self.update()
            self.interacted.emit()

    def wheelEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Zoom."""
        self._event_info(event.position(), event.modifiers())
        if event.angleDelta().y() > 0:
            self._iren.MouseWheelForwardEvent()
        elif event.angleDelta().y() < 0:
            self._iren.MouseWheelBackwardEvent()
        self._grab()
        self.update()
        self.interacted.emit()

    def keyPressEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """P picks the vertex under the cursor."""
        if event.key() == Qt.Key.Key_P:
            self.pick_requested.emit(self.world_point(self._cursor))
        else:
            super().keyPressEvent(event)

    def _picker(self, pos: QPointF) -> vtkPointPicker | None:
        ratio = self.devicePixelRatioF()
        h = self.plotter.ren_win.GetSize()[1]
        picker = vtkPointPicker()
        picker.SetTolerance(0.01)
        if not picker.Pick(pos.x() * ratio, h - 1 - pos.y() * ratio, 0.0,
                           self.plotter.renderer):
            return None
        return picker

    def world_point(self, pos: QPointF) -> np.ndarray | None:
        """The point of the surface under widget position ``pos``, or ``None``."""
        picker = self._picker(pos)
        return None if picker is None else np.asarray(picker.GetPickPosition(), float)

    def vertex_at(self, pos: QPointF) -> int | None:
        """The index of the vertex under widget position ``pos``, or ``None``."""
        picker = self._picker(pos)
        if picker is None or picker.GetPointId() < 0:
            return None
        return int(picker.GetPointId())

    def close(self) -> bool:  # noqa: D102 - QWidget.close, plus the render window
        if not self._closed:
            self._closed = True
            self._iren.SetRenderWindow(None)
            self.plotter.close()
        return super().close()
