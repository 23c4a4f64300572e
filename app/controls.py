"""The control panel: labelled sliders with editable values for every setting.

The panel turns widget values into a :class:`~app.state.ViewerState` and back
(with signals blocked, so syncing never echoes into a new request).
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import replace

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from superqt import QLabeledDoubleSlider, QLabeledSlider
from superqt.utils import signals_blocked

from lbcore.mesh import DENSITIES

from .state import FIELD_NAMES, VIEWER_PRESETS, ViewerState

__all__ = ["ControlPanel", "PARAM_SLIDERS"]

#: name -> (label, unit, minimum, maximum, step)
PARAM_SLIDERS: dict[str, tuple[str, str, float, float, float]] = {
    "rx": ("Rx", "mm", 6.0, 10.0, 0.01),
    "ry": ("Ry", "mm", 6.0, 10.0, 0.01),
    "qx": ("Qx", "", -1.0, 1.0, 0.01),
    "qy": ("Qy", "", -1.0, 1.0, 0.01),
    "h0": ("h0", "mm", -0.3, 0.45, 0.001),
    "sigma_x": ("σx", "mm", 0.1, 3.0, 0.01),
    "sigma_y": ("σy", "mm", 0.1, 3.0, 0.01),
    "x0": ("x0", "mm", -4.0, 4.0, 0.01),
    "y0": ("y0", "mm", -4.0, 4.0, 0.01),
}

def _double_slider(lo: float, hi: float, step: float) -> QLabeledDoubleSlider:
    s = QLabeledDoubleSlider(Qt.Orientation.Horizontal)
    s.setRange(lo, hi)
    s.setSingleStep(step)
    decimals = max(0, len(f"{step:g}".split(".")[1]) if "." in f"{step:g}" else 0)
    s.setDecimals(decimals)
    return s


class ControlPanel(QWidget):
    """All the controls, grouped, with units.

    Signals
    -------
    geometry_changed() : a model, noise, mesh or estimator setting changed.
    view_changed() : k or the spectrum field changed (no new eigensolve).
    """

    geometry_changed = Signal()
    view_changed = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        layout = QVBoxLayout(self)

        presets = QGroupBox("Preset")
        pl = QHBoxLayout(presets)
        self.preset = QComboBox()
        self.preset.addItems(list(VIEWER_PRESETS))
        self.reset = QPushButton("Reset to preset")
        pl.addWidget(self.preset, 1)
        pl.addWidget(self.reset)
        layout.addWidget(presets)

        self.sliders: dict[str, QLabeledDoubleSlider] = {}
        groups = (("Cornea: biconic (Eq. 8)", ("rx", "ry", "qx", "qy")),
                  ("Keratoconus bump", ("h0", "sigma_x", "sigma_y", "x0", "y0")))
        for title, names in groups:
            box = QGroupBox(title)
            form = QFormLayout(box)
            for name in names:
                label, unit, lo, hi, step = PARAM_SLIDERS[name]
                s = _double_slider(lo, hi, step)
                s.valueChanged.connect(self.geometry_changed)
                self.sliders[name] = s
                form.addRow(f"{label} ({unit})" if unit else label, s)
            layout.addWidget(box)

        noise = QGroupBox("Noise (awgn)")
        nf = QFormLayout(noise)
        self.noise = QCheckBox("add noise")
        self.snr = _double_slider(40.0, 120.0, 0.5)
        self.seed = QSpinBox()
        self.seed.setRange(0, 2**31 - 1)
        nf.addRow(self.noise)
        nf.addRow("SNR (dB)", self.snr)
        nf.addRow("seed", self.seed)
        layout.addWidget(noise)
        self.noise.toggled.connect(self.geometry_changed)
        self.noise.toggled.connect(self.snr.setEnabled)
        self.snr.valueChanged.connect(self.geometry_changed)
        self.seed.valueChanged.connect(self.geometry_changed)

        mesh = QGroupBox("Mesh and analysis")
        mf = QFormLayout(mesh)
        self.density = QComboBox()
        for count, grid in DENSITIES.items():
            self.density.addItem(f"{count:,} vertices", grid)
        self.density.addItem("custom", None)
        self.grid = QSpinBox()
        self.grid.setRange(4, 200)
        self.grid.setSuffix(" steps / radius")
        self.curvature = QComboBox()
        for name, text in (("jet", "jet (auto rings)"), ("edge", "edge (paper's text)"),
                           ("rusinkiewicz", "rusinkiewicz (paper's code)"), ("igl", "libigl")):
            self.curvature.addItem(text, name)
        self.field = QComboBox()
        for name, text in FIELD_NAMES.items():
            self.field.addItem(text, name)
        self.kmax = QSpinBox()
        self.kmax.setRange(2, 500)
        self.k = QLabeledSlider(Qt.Orientation.Horizontal)
        self.k.setRange(1, 300)
        mf.addRow("density", self.density)
        mf.addRow("grid", self.grid)
        mf.addRow("curvature", self.curvature)
        mf.addRow("spectrum field", self.field)
        mf.addRow("modes computed", self.kmax)
        mf.addRow("eigenvectors k", self.k)
        layout.addWidget(mesh)
        self.density.currentIndexChanged.connect(self._density_picked)
        self.grid.valueChanged.connect(self.geometry_changed)
        self.curvature.currentIndexChanged.connect(self.geometry_changed)
        self.kmax.valueChanged.connect(self._kmax_changed)
        self.k.valueChanged.connect(self.view_changed)
        self.field.currentIndexChanged.connect(self.view_changed)

        self.error = QLabel("")
        self.error.setWordWrap(True)
        self.error.setStyleSheet("color: #b00020; font-weight: bold;")
        layout.addWidget(self.error)
        layout.addStretch(1)
        self._extra: dict[str, object] = {}
        self.set_state(ViewerState())

    # -- widget <-> state -------------------------------------------------------------
    def _density_picked(self) -> None:
        grid = self.density.currentData()
        if grid is not None:
            with signals_blocked(self.grid):
                self.grid.setValue(int(grid))
        self.grid.setEnabled(grid is None)
        self.geometry_changed.emit()

    def _kmax_changed(self, value: int) -> None:
        with signals_blocked(self.k):
            self.k.setMaximum(int(value))
        self.geometry_changed.emit()

    def state(self, base: ViewerState) -> ViewerState:
        """The state the widgets show, on top of ``base`` (motion, scale).

        Raises
        ------
        ValueError
            For an invalid parameter combination (the message names it).
        """
        values = {name: round(s.value(), 6) for name, s in self.sliders.items()}
        st = replace(base, noise=self.noise.isChecked(), snr_db=float(self.snr.value()),
                     seed=int(self.seed.value()), grid=int(self.grid.value()),
                     curvature=str(self.curvature.currentData()),
                     field=str(self.field.currentData()), kmax=int(self.kmax.value()),
                     k=min(int(self.k.value()), int(self.kmax.value())))
        st = st.with_params(**values)
        st.validate()
        return st

    def set_state(self, st: ViewerState) -> None:
        """Show ``st`` in the widgets without emitting anything."""
        widgets = [*self.sliders.values(), self.noise, self.snr, self.seed, self.grid,
                   self.density, self.curvature, self.field, self.kmax, self.k]
        with ExitStack() as stack:
            for w in widgets:
                stack.enter_context(signals_blocked(w))
            for name, s in self.sliders.items():
                s.setValue(getattr(st.params, name))
            self.noise.setChecked(st.noise)
            self.snr.setEnabled(st.noise)
            self.snr.setValue(st.snr_db)
            self.seed.setValue(st.seed)
            self.grid.setValue(st.grid)
            idx = self.density.findData(st.grid)
            self.density.setCurrentIndex(idx if idx >= 0 else self.density.count() - 1)
            self.grid.setEnabled(idx < 0)
            self.curvature.setCurrentIndex(max(0, self.curvature.findData(st.curvature)))
            self.field.setCurrentIndex(max(0, self.field.findData(st.field)))
            self.kmax.setValue(st.kmax)
            self.k.setMaximum(st.kmax)
            self.k.setValue(st.k)

    def show_error(self, text: str) -> None:
        """Show (or clear, with ``""``) a message next to the controls."""
        self.error.setText(text)
