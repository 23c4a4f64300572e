"""The four 3-D views: mesh, Gaussian curvature, mean curvature/thickness, reconstruction.

Each view owns one pyvista plotter and one actor, built once; later updates
replace the points and scalars in place. The actor is rebuilt only when the
topology changes (a new mesh density). The views share one camera.

Two ways to put a plotter on screen (``backend``):

``native``
    pyvistaqt's ``QtInteractor`` (a ``QOpenGLWidget``), the right choice on a GPU.
``image``
    :class:`~app.offscreen.OffscreenCanvas`: rendered off screen, shown as an
    image. On software OpenGL this is several times cheaper per update, because
    with no OpenGL widget in the window Qt no longer composes the whole window
    through OpenGL on every repaint; and it renders on a thread of its own, so the
    GUI thread never waits for a render (see :mod:`app.offscreen`). Natively,
    renders go through a :class:`~app.turns.TurnQueue`, one view per event-loop turn.

``auto`` (the default) takes ``image`` when the OpenGL renderer is a software one
(llvmpipe, softpipe, SwiftShader) and ``native`` otherwise; the environment
variable ``LBVIEWER_VIEWS`` (``native`` / ``image``) overrides it.
"""

from __future__ import annotations

import functools
import logging
import os

import numpy as np
import pyvista as pv
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QLabel, QSizePolicy, QVBoxLayout, QWidget

from .offscreen import OffscreenCanvas
from .turns import TurnQueue

__all__ = ["SurfaceView", "robust_range", "view_backend"]

log = logging.getLogger(__name__)

BACKENDS = ("native", "image")
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swiftshader", "software rasterizer")


@functools.cache
def _software_opengl() -> bool:
    """Whether VTK's OpenGL renderer here is a software one (asked once, ~50 ms)."""
    try:
        probe = pv.Plotter(off_screen=True, window_size=(8, 8))
        try:
            probe.ren_win.Render()
            report = probe.ren_win.ReportCapabilities().lower()
        finally:
            probe.close()
    except Exception:  # noqa: BLE001 - no off-screen rendering here: use the native views
        log.warning("off-screen rendering is not available; using pyvistaqt's views")
        return False
    return any(name in report for name in SOFTWARE_RENDERERS)


def view_backend(requested: str = "auto") -> str:
    """``native`` or ``image`` for ``requested`` (``auto``: see the module docstring).

    Raises
    ------
    ValueError
        For an unknown name (also when it comes from ``LBVIEWER_VIEWS``).
    """
    choice = os.environ.get("LBVIEWER_VIEWS", "") or requested
    if choice == "auto":
        return "image" if _software_opengl() else "native"
    if choice not in BACKENDS:
        raise ValueError(f"unknown view backend {choice!r}; allowed: auto, native, image")
    return choice


def robust_range(values: np.ndarray, symmetric: bool = False) -> tuple[float, float]:
    """A colour range that ignores the 0.5 % extremes (rim outliers), never empty."""
    lo, hi = (float(v) for v in np.percentile(values, [0.5, 99.5]))
    if symmetric:
        m = max(abs(lo), abs(hi))
        lo, hi = -m, m
    if not hi > lo:
        hi = lo + 1e-12 if lo == 0 else lo + abs(lo) * 1e-6
    return lo, hi


class SurfaceView(QWidget):
    """A titled 3-D view of one scalar field on the mesh.

    Parameters
    ----------
    title, label : str
        The view's title and its colour bar's label (with units).
    cmap : str
        Matplotlib colour map.
    turns : TurnQueue, optional
        Where renders wait for a turn of their own (without one they run at once).
    backend : {"auto", "native", "image"}
        How the plotter reaches the screen (see the module docstring).

    Signals
    -------
    picked(int) : the index of a vertex the user picked (key P over the view) or, in
        the off-screen backend, hovers over.
    interacted() : the user moved the camera in this view.
    frame_shown() : a new picture of the off-screen view is on screen.
    """

    picked = Signal(int)
    interacted = Signal()
    frame_shown = Signal()

    def __init__(self, title: str, label: str, cmap: str = "viridis",
                 turns: TurnQueue | None = None, backend: str = "auto",
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.turns = turns
        self.backend = view_backend(backend)
        self._title_text = title
        self.stale = False
        self.title = QLabel(title)
        self.title.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.title.setStyleSheet("font-weight: bold;")
        # A longer title must not resize the 3-D view below it (a resize reallocates
        # the render window's buffers and makes the next render several times slower).
        self.title.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        if self.backend == "image":
            self.canvas = OffscreenCanvas(self)
            self.plotter = self.canvas.plotter
            self.canvas.interacted.connect(self.interacted)
            self.canvas.pick_requested.connect(self._on_pick)
            self.canvas.hovered.connect(self._on_hover)
            self.canvas.frame_shown.connect(self.frame_shown)
            self.canvas.before_render = self._detail
            self.canvas.map_point = self._mesh_vertex
            widget = self.canvas
        else:
            from pyvistaqt import QtInteractor

            # One sample per pixel: multisampling costs more than it shows on software GL.
            self.canvas = None
            self.plotter = QtInteractor(self, auto_update=False, off_screen=False,
                                        multi_samples=1)
            self.plotter.iren.add_observer("InteractionEvent", lambda *_: self.interacted.emit())
            widget = self.plotter.interactor
        self.widget = widget
        self.run(lambda: self.plotter.set_background("white"))
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.title)
        layout.addWidget(widget, 1)
        self.label = label
        self.cmap = cmap
        # What the GUI thread asked for; the render thread applies it to the scene.
        self.clim: tuple[float, float] | None = None
        self.n_points = 0
        self._pending = None
        self._hover = None
        self._hover_waiting = False
        # The scene (off screen: touched on the render thread only).
        self.mesh: pv.PolyData | None = None
        self.coarse_mesh: pv.PolyData | None = None
        self._coarse_ids: np.ndarray | None = None
        self._clim_shown: tuple[float, float] | None = None
        self.actor = None
        self.coarse_actor = None
        if self.canvas is None:
            self.plotter.enable_point_picking(self._on_pick, show_message=False,
                                              show_point=False, use_picker=True,
                                              pickable_window=False)

    # -- picking ------------------------------------------------------------------------
    def _on_hover(self, pos) -> None:
        # A pick costs a few ms at 45,225 vertices: one at a time, at the latest position.
        if self.canvas is None:
            return
        self._hover = pos
        if not self._hover_waiting:
            self._hover_waiting = True
            # map_point (``_mesh_vertex``) has checked the index against the mesh.
            self.canvas.vertex_at_later(pos, self.picked.emit, self._hover_position)

    def _hover_position(self):
        """The latest hover position, for the pick about to run (render thread)."""
        self._hover_waiting = False
        return self._hover

    def _on_pick(self, *args) -> None:
        if self.mesh is None:
            return
        point = args[0] if args else None
        if point is None:
            return
        where = np.asarray(point, float)
        idx = self.run(lambda: int(self.mesh.find_closest_point(where)))  # the scene's thread
        self.picked.emit(idx)

    # -- what is shown --------------------------------------------------------------------
    def set_title(self, text: str, label: str | None = None) -> None:
        """Change the view's title and, optionally, its colour-bar label."""
        self._title_text = text
        self._show_title()
        if label is not None and label != self.label:
            self.label = label
            self.run_later(self._rebuild)

    #: What a stale view's title adds.
    STALE_NOTE = "  [last valid surface]"

    def set_stale(self, on: bool) -> None:
        """Mark the view as showing the last valid surface, not what the controls say."""
        self.stale = bool(on)
        self._show_title()

    def _show_title(self) -> None:
        self.title.setText(self._title_text + (self.STALE_NOTE if self.stale else ""))
        self.title.setToolTip("the controls show an invalid combination (see the message "
                              "under them): this is the last valid surface" if self.stale
                              else "")
        self.title.setStyleSheet("font-weight: bold;" + (" color: #b35900;" if self.stale
                                                          else ""))

    def show_surface(self, vertices: np.ndarray, faces: np.ndarray,
                     scalars: np.ndarray | None, clim: tuple[float, float] | None,
                     coarse: tuple[np.ndarray, np.ndarray] | None = None,
                     quick: bool = False) -> None:
        """Show new points/scalars; the actors are rebuilt only for a new topology.

        Off screen, the scene changes on the render thread (a job per call; a job
        finding a newer call's data already waiting shows those and the next one
        has nothing left to do).

        Parameters
        ----------
        vertices : ndarray, shape (n, 3)
        faces : ndarray, shape (f, 3)
        scalars : ndarray, shape (n,), optional
        clim : (float, float), optional
            Colour range (``None`` keeps the current one).
        coarse : (ndarray (m,), ndarray (g, 3)), optional
            A subset of the vertices and its triangles
            (:func:`lbcore.mesh.lattice_subset`), drawn instead of the mesh by
            quick renders (off screen only).
        quick : bool
            Render the coarse mesh now and the full one once updates pause.
        """
        if clim is not None:
            self.clim = clim
        self.n_points = len(vertices)
        self._pending = (np.asarray(vertices, float), np.asarray(faces, np.int64),
                         None if scalars is None else np.asarray(scalars, float), clim,
                         coarse)
        self.run_later(self._apply_pending, quick)

    def _apply_pending(self) -> None:
        if self._pending is None:
            return
        vertices, faces, scalars, clim, coarse = self._pending
        self._pending = None
        topology_changed = (self.mesh is None or self.mesh.n_points != len(vertices)
                            or self.mesh.n_cells != len(faces))
        if topology_changed:
            self.mesh = pv.PolyData.from_regular_faces(vertices, faces)
            self.mesh["field"] = np.zeros(len(vertices)) if scalars is None else scalars
            self._clim_shown = clim
            self._coarse_ids = None
            self.coarse_mesh = None
            if coarse is not None and self.canvas is not None:
                self._coarse_ids = np.asarray(coarse[0], np.int64)
                self.coarse_mesh = pv.PolyData.from_regular_faces(
                    vertices[self._coarse_ids], np.asarray(coarse[1], np.int64))
                self.coarse_mesh["field"] = self.mesh["field"][self._coarse_ids]
            self._build()
        else:
            self.mesh.points = vertices
            if scalars is not None:
                self.mesh["field"] = scalars
            if self.coarse_mesh is not None:
                self.coarse_mesh.points = vertices[self._coarse_ids]
                if scalars is not None:
                    self.coarse_mesh["field"] = scalars[self._coarse_ids]
            if clim is not None and clim != self._clim_shown:
                self._clim_shown = clim
                self.actor.mapper.scalar_range = clim
                if self.coarse_actor is not None:
                    self.coarse_actor.mapper.scalar_range = clim

    def _detail(self, full: bool) -> None:
        """Draw the full mesh or the coarse one (render thread)."""
        if self.coarse_actor is None:
            return
        self.actor.SetVisibility(full)
        self.coarse_actor.SetVisibility(not full)

    def _mesh_vertex(self, actor, point_id: int) -> int | None:
        """The mesh vertex of a picked point of either actor (render thread)."""
        if self.mesh is None or point_id < 0:
            return None
        if actor is not None and actor is self.coarse_actor and self._coarse_ids is not None:
            return int(self._coarse_ids[point_id]) if point_id < len(self._coarse_ids) else None
        return point_id if point_id < self.mesh.n_points else None

    def _rebuild(self) -> None:
        if self.mesh is not None:
            self._build()

    def run(self, fn):
        """Run ``fn()`` where the plotter may be touched, and return its value.

        Off screen that is the render thread (this waits for it); for camera
        changes and reads.
        """
        return self.canvas.call(fn) if self.canvas is not None else fn()

    def run_later(self, fn, quick: bool = False) -> None:
        """Change the scene with ``fn()`` (on the render thread, off screen), then render.

        ``quick``: see :meth:`request_render`.
        """
        if self.canvas is not None:
            self.canvas.post(fn, quick=quick)
        else:
            fn()
            self.request_render(urgent=quick)

    def request_render(self, urgent: bool = False, quick: bool = False) -> None:
        """Render soon.

        Off screen: at once, on the render thread; ``quick`` draws the coarse mesh
        (if one was given) and the full one once quick renders pause. Natively: in
        a turn of its own (at once if ``urgent`` or without a :class:`TurnQueue`).
        """
        if self.canvas is not None:
            self.canvas.request_render(quick=quick)
        elif self.turns is None or urgent:
            self.render_now()
        else:
            self.turns.add(("render", id(self)), self.render_now)

    def render_now(self) -> None:
        """Render and show the picture before returning (and drop a render that was waiting)."""
        if self.turns is not None:
            self.turns.discard(("render", id(self)))
        if self.canvas is not None:
            self.canvas.refresh()
        else:
            self.plotter.render()

    @property
    def busy(self) -> bool:
        """Whether a change or render of this view has not reached the screen yet."""
        if self.canvas is not None:
            return self.canvas.busy
        return self.turns is not None and ("render", id(self)) in self.turns

    def _build(self) -> None:
        self.plotter.remove_actor("surface", render=False)
        if self.plotter.scalar_bars:
            self.plotter.remove_scalar_bar()
        # No smooth_shading: pyvista would draw a copy with normals, and the in-place
        # updates of ``self.mesh`` would never reach the screen.
        self.plotter.remove_actor("coarse", render=False)
        self.coarse_actor = None
        self.actor = self.plotter.add_mesh(
            self.mesh, scalars="field", cmap=self.cmap, clim=self._clim_shown, name="surface",
            smooth_shading=False, reset_camera=False, show_scalar_bar=True,
            scalar_bar_args={"title": self.label, "color": "black", "vertical": True,
                             "position_x": 0.86, "position_y": 0.08, "width": 0.06,
                             "height": 0.7, "fmt": "%.3g", "title_font_size": 13,
                             "label_font_size": 12, "n_labels": 5},
        )
        assert self.actor.mapper.dataset is self.mesh
        if self.coarse_mesh is not None:
            self.coarse_actor = self.plotter.add_mesh(
                self.coarse_mesh, scalars="field", cmap=self.cmap, clim=self._clim_shown,
                name="coarse", smooth_shading=False, reset_camera=False,
                show_scalar_bar=False)
            self.coarse_actor.mapper.lookup_table = self.actor.mapper.lookup_table
            self.coarse_actor.SetVisibility(False)

    def image(self, scale: int = 1, transparent: bool = False) -> np.ndarray:
        """A screenshot of the view with every change made so far, shape (h, w, 3 or 4), uint8."""
        def shot() -> np.ndarray:
            self._detail(True)
            return self.plotter.screenshot(None, transparent_background=transparent,
                                           return_img=True, scale=scale)

        return self.run(shot)

    def close_view(self) -> None:
        """Close the render window (stops its timers); drop its waiting render."""
        if self.turns is not None:
            self.turns.discard(("render", id(self)))
        if self.canvas is not None:
            self.canvas.close()
        else:
            self.plotter.close()
