"""The viewer tests' windows: one kept across tests and reset, or one of a test's own.

A MainWindow and its engine process take 2-3 s to start and show their first result;
most viewer tests only need *a* window showing the default state. They share one (per
state and size; it lasts one module at most) and :meth:`SharedWindow.get` puts it back,
before each test, to what it was when it had just shown its first result: the same
controls, views, camera, layout and results, no input file, no pinned reference, no
dialog, the engine idle. :func:`fingerprint` records that state; the reset is checked
against it before every test, so a leak fails the next test's setup instead of going
unnoticed (tests/test_shared_window.py drives a window through every kind of change and
compares it with a new window).

Not put back: counters that only grow (generations, solves) and the engine process's
cache of the last geometry (its Dirichlet modes). A test that counts the engine's solves
of one surface, kills the engine, closes the window or measures the process takes a
window of its own (the ``new_window`` fixture), or closes the shared one first
(``no_shared_window``). The fixtures are in conftest.py.
"""

from __future__ import annotations


class _Close:
    """An array that equals another of its shape within round-off (a re-solved basis)."""

    def __init__(self, values) -> None:
        import numpy as np

        self.a = np.array(values, dtype=float)

    def __eq__(self, other) -> bool:
        import numpy as np

        if not isinstance(other, _Close) or self.a.shape != other.a.shape:
            return False
        scale = float(np.abs(self.a).max()) if self.a.size else 0.0
        return bool(np.allclose(self.a, other.a, rtol=1e-7, atol=1e-9 * scale, equal_nan=True))

    def __repr__(self) -> str:
        return f"array{self.a.shape}[{self.a.ravel()[:4]}...]"


def _close(values) -> _Close | None:
    """A comparable copy of an array or numbers (``None`` stays ``None``)."""
    return None if values is None else _Close(values)


def _camera(window) -> tuple:
    """The shared camera of the four 3-D views (read on their render thread)."""
    view = window.views[0]

    def read():
        c = view.plotter.camera
        return (tuple(c.position), tuple(c.focal_point), tuple(c.up), c.view_angle,
                bool(c.parallel_projection), c.parallel_scale)

    return view.run(read)


def _set_camera(window, cam: tuple) -> None:
    view = window.views[0]
    position, focal, up, angle, parallel, scale = cam

    def place():
        c = view.plotter.camera
        c.position, c.focal_point, c.up = position, focal, up
        c.view_angle = angle
        c.parallel_projection = parallel
        c.parallel_scale = scale

    view.run(place)
    for v in window.views:
        v.request_render()


def fingerprint(window) -> dict:
    """Everything a test can see of a window, as a flat dict of comparable values."""
    from PySide6.QtGui import QAction
    from PySide6.QtWidgets import (
        QAbstractButton,
        QAbstractSlider,
        QAbstractSpinBox,
        QApplication,
        QComboBox,
        QLabel,
        QLineEdit,
        QProgressBar,
        QTabWidget,
        QWidget,
    )

    from app import clinical_window
    from app.clinical_engine import recon_key

    fp: dict = {}
    widgets = [window, *window.findChildren(QWidget)]
    for i, w in enumerate(widgets):
        key = f"{i}:{type(w).__name__}"
        fp[key] = (w.isHidden(), w.isEnabled(), w.toolTip())
        if isinstance(w, QLabel):
            fp[key + ".text"] = w.text()
        if isinstance(w, QAbstractButton):
            fp[key + ".button"] = (w.text(), w.isChecked())
        if isinstance(w, QLineEdit):
            fp[key + ".text"] = w.text()
        if isinstance(w, QAbstractSlider):
            fp[key + ".value"] = (w.value(), w.minimum(), w.maximum())
        if isinstance(w, QAbstractSpinBox):
            fp[key + ".value"] = w.text()
        if isinstance(w, QComboBox):
            model = w.model()
            fp[key + ".combo"] = (w.currentIndex(), w.count(), tuple(
                model.item(j).isEnabled() if hasattr(model, "item") and model.item(j)
                else None for j in range(w.count())))
        if isinstance(w, QTabWidget):
            fp[key + ".tab"] = w.currentIndex()
        if isinstance(w, QProgressBar):
            fp[key + ".progress"] = (w.value(), w.minimum(), w.maximum())
    for i, a in enumerate(window.findChildren(QAction)):
        fp[f"action{i}"] = (a.text(), a.isChecked(), a.isEnabled())
    focus = QApplication.focusWidget()
    fp["focus"] = widgets.index(focus) if focus in widgets else None
    fp["windows"] = tuple(sorted(type(t).__name__ for t in QApplication.topLevelWidgets()
                                 if t.isVisible() and t.parent() is window))
    fp["popup"] = QApplication.activePopupWidget() is not None
    fp["title"] = window.windowTitle()
    fp["size"] = (window.width(), window.height())
    fp["attributes"] = tuple(sorted(vars(window)))
    for name in ("base", "shown", "pending", "top_view", "lock_ranges", "active_view",
                 "stale", "_readout", "_reconstruction_k", "_error_pending"):
        fp[name] = getattr(window, name)
    fp["reference"] = window.reference is not None
    fp["surface"] = _close(window.surface.vertices)
    fp["curvature"] = (window.curvature.method, _close(window.curvature.gaussian),
                       _close(window.curvature.mean))
    fp["eigenvalues"] = _close(window.eigenbasis.values)
    fp["recon"] = None if window.recon is None else window.recon.data.key
    fp["recon wanted"] = recon_key(window.shown)
    fp["layout"] = clinical_window.layout_name(window)
    fp["camera"] = tuple(_close(x) for x in _camera(window))
    for i, v in enumerate(window.views):
        data = v.actor.mapper.dataset
        fp[f"view{i}"] = (v.title.text(), _close(v.clim), v.stale, _close(data.points),
                          _close(data["field"]))
    c = window.clinical
    fp["clinical"] = (c._mouse, c.data is window.clinical_data, _close(
        None if c._error is None else c._error[0]))
    for i, m in enumerate(c.maps):
        fp[f"map{i}"] = (m.title, m.unit, m.kind, _close(m.clim))
    fp["spectrum"] = (window.spectrum.marker_position,
                      *(_close(p._limits[0] + p._limits[1]) for p in window.spectrum.plots))
    o = window.opener
    fp["opener"] = (o.raw is None, o._good is None, getattr(o, "_previous_raw", None) is None,
                    o._model_noise, o.measured)
    fp["notes"] = tuple((name, n.typed) for name, n in window.controls.notes.items())
    fp["idle"] = (window.runner.busy, len(window.turns), any(v.busy for v in window.views),
                  window.runner._process is not None and window.runner._process.is_alive())
    return fp


def fingerprint_diff(a: dict, b: dict) -> list[str]:
    """The keys where two fingerprints differ, with both values."""
    return [f"{k}: {a.get(k)!r} != {b.get(k)!r}" for k in sorted(set(a) | set(b), key=str)
            if a.get(k) != b.get(k)]


def open_window(qtbot, state, size):
    """A new window showing ``state``'s first full result (closed by ``qtbot``)."""
    from app.window import MainWindow

    w = MainWindow(state)
    qtbot.addWidget(w)
    w.resize(*size)
    w.show()
    with qtbot.waitSignal(w.computed, timeout=120_000):
        pass
    return w


class SharedWindow:
    """One window kept across tests; :meth:`get` resets it to its first state.

    Attributes
    ----------
    window : MainWindow or None
        The window kept (``None`` before the first :meth:`get` and after :meth:`close`).
    fresh : dict
        Its :func:`fingerprint` when it had just shown its first result.
    """

    def __init__(self) -> None:
        self.window = None
        self.key = None
        self.fresh: dict = {}
        self.camera = None

    def get(self, qtbot, state, size):
        """The window for ``state`` at ``size`` (pixels), as it was after its first result.

        A new one if the kept window is for another state or size (that one is closed).

        Raises
        ------
        AssertionError
            If the reset left a difference from the first state (the window is closed;
            the next call makes a new one).
        """
        if self.key != (state, size):
            self.close()
            from app.window import MainWindow

            w = MainWindow(state)  # not given to qtbot: it would close it after the test
            w.resize(*size)
            w.show()
            with qtbot.waitSignal(w.computed, timeout=120_000):
                pass
            w.settle()
            w.statusBar().clearMessage()
            self.window, self.key = w, None  # the key once its fresh state is recorded
            self.camera = _camera(w)
            self.preset = w.controls.preset.currentIndex()
            self.scale = w.clinical.scale.currentIndex()
            self.texts = {lab: lab.text() for lab in (w.clinical.mouse, w.spectrum.distance,
                                                      w.opener.fit_note)}
            self.panel = _panel_state(w.opener.panel)
            self.maps = [{key: getattr(m, key) for key in _MAP_STATE} for m in w.clinical.maps]
            self.limits = [p._limits for p in w.spectrum.plots]
            self.focus = w.focusWidget()
            self.fresh = fingerprint(w)
            self.key = (state, size)
            return w
        w = self.window
        self.reset(qtbot, w, state, size)
        diff = fingerprint_diff(self.fresh, fingerprint(w))
        if diff:
            self.close()  # the next test gets a new one
            raise AssertionError("the shared window was not reset:\n" + "\n".join(diff[:20]))
        return w

    def reset(self, qtbot, w, state, size) -> None:
        """Put ``w`` back: dialogs closed, the model's controls at ``state``, its result shown."""
        from PySide6.QtCore import QEvent
        from PySide6.QtWidgets import QApplication, QWidget

        from app import clinical_window

        w._debounced_request.cancel()  # a drag's trailing request would come after ours
        # A job still on its way first: its results are the latest request's, and a
        # request for what the window shows now would be taken as already shown.
        qtbot.waitUntil(lambda: not w.runner.busy, timeout=120_000)
        w.settle()
        while QApplication.activePopupWidget() is not None:
            QApplication.activePopupWidget().close()
        for child in w.children():  # dialogs, message boxes, the batch browser
            if isinstance(child, QWidget) and child.isWindow() and child.isVisible():
                child.close()
        for name in set(vars(w)) - set(self.fresh["attributes"]):
            gone = getattr(w, name)
            delattr(w, name)
            if hasattr(gone, "deleteLater"):
                gone.setParent(None)
                gone.deleteLater()
        QApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
        if (w.width(), w.height()) != size:
            w.resize(*size)
        w.clear_reference()
        w.lock_action.setChecked(False)
        w.top_action.setChecked(False)
        clinical_window.set_layout(w, "3d")
        w.clinical.scale.setCurrentIndex(self.scale)
        w.clinical._mouse = None
        w.base = state
        w.controls.set_state(state)
        w.controls.preset.setCurrentIndex(self.preset)
        for note in w.controls.notes.values():
            note.typed = None
            note.say("")
        w.opener.session_loaded()  # the model's controls, no file, no message
        w.opener._model_noise = (state.noise, state.snr_db)
        _set_panel_state(w.opener.panel, self.panel)
        w.opener.fit_note.hide()
        for label, text in self.texts.items():
            label.setText(text)
        w._readout = None
        w.info.setText("")
        w.active_view = 0
        done = []

        def computed() -> None:
            done.append(True)

        w.computed.connect(computed)
        try:
            generation = w.runner.generation
            # (a request for the state shown would only draw view (d) again, and leave
            # the clinical map (d) for when the clinical layout is shown)
            if (w.stale or w.shown != w.current_state() or w._error_pending
                    != self.fresh["_error_pending"]
                    or clinical_window.needs_job(w, w.current_state())):
                w.request()
            if w.runner.generation != generation:  # it sent a job: wait for its result
                qtbot.waitUntil(lambda: len(done) > 0 and not w.runner.busy, timeout=120_000)
        finally:
            w.computed.disconnect(computed)
        w.settle()
        if w.spectrum.marker_position != w.shown.k - 0.5:
            # A job for a reconstruction choice alone leaves the spectrum's k marker where
            # it was (k changed along with it here): the window's own view update moves it.
            w._view_changed()
        if _camera(w) != self.camera:  # (each view renders again)
            _set_camera(w, self.camera)
        # the clinical maps as the first result drew them: (a)-(c) from the data, (d) not
        # yet (the 3-D layout leaves it for when the clinical one is shown)
        maps = [{key: getattr(m, key) for key in _MAP_STATE} for m in w.clinical.maps]
        if w.clinical._error is not None or any(
                m[key] is not fresh[key] for m, fresh in zip(maps, self.maps, strict=True)
                for key in ("title", "kind", "values")):
            for m, fresh in zip(w.clinical.maps, self.maps, strict=True):
                for key, value in fresh.items():
                    setattr(m, key, value)
            w.clinical._error = None
            w.clinical.set_data(w.clinical_data, w.surface.faces)
        w.settle()
        # the spectrum's axes only ever grow to fit the data (app.spectrum): back to the
        # first result's, which hold its data
        for plot, limits in zip(w.spectrum.plots, self.limits, strict=True):
            if plot._limits != limits:
                plot._limits = limits
                plot.ax.set_xlim(*limits[0])
                plot.ax.set_ylim(*limits[1])
                plot.canvas.draw()
        w.progress.hide()
        w.statusBar().clearMessage()
        for _ in range(3):  # the layouts after the texts changed (a scroll area's range)
            QApplication.sendPostedEvents()
            QApplication.processEvents()
        if self.focus is not None:
            self.focus.setFocus()
        else:
            focused = QApplication.focusWidget()
            if focused is not None and (focused is w or w.isAncestorOf(focused)):
                focused.clearFocus()

    def close(self) -> None:
        """Close the kept window and stop its engine process."""
        if self.window is not None:
            self.window.close()
            self.window.deleteLater()
        self.window = self.key = None


#: What a clinical map holds (app.clinical.MapWidget).
_MAP_STATE = ("title", "unit", "kind", "values", "raster", "clim", "eye", "_qimage", "_rgba")


def _panel_state(panel) -> tuple:
    """The measured-surface panel's labels and aperture slider (hidden for the model)."""
    from PySide6.QtWidgets import QLabel

    a = panel.aperture
    labels = {lab: (lab.text(), lab.toolTip()) for lab in panel.findChildren(QLabel)}
    return labels, (a.minimum(), a.maximum(), a.value(), a.isEnabled())


def _set_panel_state(panel, state: tuple) -> None:
    """Put back what :func:`_panel_state` read."""
    from superqt.utils import signals_blocked

    labels, (lo, hi, value, enabled) = state
    for label, (text, tip) in labels.items():
        label.setText(text)
        label.setToolTip(tip)
    with signals_blocked(panel.aperture):
        panel.aperture.setRange(lo, hi)
        panel.aperture.setValue(value)
    panel.aperture.setEnabled(enabled)
