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
from lbcore.model import PARAM_INFO, PRESET_INFO

from .state import FIELD_NAMES, VIEWER_PRESETS, ViewerState

__all__ = ["ControlPanel", "PARAM_SLIDERS", "K_MIN", "SNR_RANGE"]

#: name -> (label, unit, minimum, maximum, step), from :data:`lbcore.model.PARAM_INFO`.
PARAM_SLIDERS: dict[str, tuple[str, str, float, float, float]] = {
    name: (p.label, p.unit, p.low, p.high, p.step) for name, p in PARAM_INFO.items()
}

#: The k slider's minimum: with fewer modes the reconstruction is a point (k = 1)
#: or a line (k = 2), and view (d) shows nothing.
K_MIN = 3

#: The SNR slider's range and step, dB.
SNR_RANGE = (40.0, 120.0, 0.5)

_TIPS = {
    "rx": "apical radius of curvature along x (Eq. 8)",
    "ry": "apical radius of curvature along y (Eq. 8)",
    "qx": "conic asphericity along x (Eq. 8); 0 is a sphere, −1 a paraboloid",
    "qy": "conic asphericity along y (Eq. 8)",
    "h0": "height of the keratoconus bump; it thins the cornea by as much (Eq. 9)",
    "sigma_x": "width of the bump along x",
    "sigma_y": "width of the bump along y",
    "x0": "centre of the bump, x",
    "y0": "centre of the bump, y",
}

def _decimals(step: float) -> int:
    text = f"{step:g}"
    return len(text.split(".")[1]) if "." in text else 0


def _double_slider(lo: float, hi: float, step: float) -> QLabeledDoubleSlider:
    s = QLabeledDoubleSlider(Qt.Orientation.Horizontal)
    s.setRange(lo, hi)
    s.setSingleStep(step)
    s.setDecimals(_decimals(step))
    return s


def _number(value: float, decimals: int) -> str:
    return f"{value:.{decimals}f}".replace("-", "−")


class _RangeNote(QLabel):
    """Says, under a slider, when a typed value was outside its range and what was taken.

    superqt's value label clamps what is typed into it without a word; this
    watches the text the user typed and compares it with the range once editing
    ends (and the clamped value is set).
    """

    def __init__(self, name: str, slider, decimals: int) -> None:
        super().__init__("")
        self.name = name
        self.slider = slider
        self.decimals = decimals
        self.typed: str | None = None
        self.setWordWrap(True)
        self.setStyleSheet("color: #b35900;")
        self.hide()
        label = slider._label  # superqt's editable value label (a QLineEdit)
        label.textEdited.connect(self._edited)
        label.editingFinished.connect(self._finished)
        slider.valueChanged.connect(self._moved)

    def _edited(self, text: str) -> None:
        self.typed = text

    def _moved(self) -> None:
        if self.typed is None:  # a drag or a key: any old note no longer applies
            self.say("")

    def _finished(self) -> None:
        typed, self.typed = self.typed, None
        if typed is None:
            return
        try:
            value = float(typed.replace("−", "-"))
        except ValueError:
            return
        lo, hi = self.slider.minimum(), self.slider.maximum()
        if lo <= value <= hi:
            self.say("")
            return
        used = hi if value > hi else lo
        self.say(f"{self.name} = {typed} is outside the slider's range "
                 f"{_number(lo, self.decimals)} … {_number(hi, self.decimals)}; "
                 f"{_number(used, self.decimals)} is used")

    def say(self, text: str) -> None:
        """Show ``text`` (or hide the note, for ``""``)."""
        self.setText(text)
        self.setVisible(bool(text))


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
        for i, name in enumerate(VIEWER_PRESETS):
            self.preset.addItem(name)
            self.preset.setItemData(i, PRESET_INFO[name].description, Qt.ItemDataRole.ToolTipRole)
        self.preset.setToolTip("the paper's surfaces; choose one from the Presets menu "
                               "(or lbviewer --preset NAME)")
        self.reset = QPushButton("Reset to preset")
        self.reset.setToolTip("put the model parameters back to the preset's")
        pl.addWidget(self.preset, 1)
        pl.addWidget(self.reset)
        layout.addWidget(presets)

        self.sliders: dict[str, QLabeledDoubleSlider] = {}
        #: Inline notes under the sliders (typed values outside the range).
        self.notes: dict[str, _RangeNote] = {}
        groups = (("Cornea: biconic (Eq. 8)", ("rx", "ry", "qx", "qy")),
                  ("Keratoconus bump", ("h0", "sigma_x", "sigma_y", "x0", "y0")))
        for title, names in groups:
            box = QGroupBox(title)
            form = QFormLayout(box)
            for name in names:
                label, unit, lo, hi, step = PARAM_SLIDERS[name]
                s = _double_slider(lo, hi, step)
                s.valueChanged.connect(self.geometry_changed)
                s.setToolTip(f"{_TIPS[name]}; drag, or click the number and type a value")
                self.sliders[name] = s
                form.addRow(f"{label} ({unit})" if unit else label, s)
                self.notes[name] = _RangeNote(label, s, _decimals(step))
                form.addRow(self.notes[name])
            layout.addWidget(box)
        # the bump's sign, next to h0 (the bump group's form is the last one built)
        self.protrude = QCheckBox("cone protrudes (bump_sign = −1)")
        self.protrude.setToolTip("subtract the bump from the sag: h0 > 0 is then a protruding "
                                 "cone that steepens (keratoconus); unchecked, the paper's "
                                 "Eq. 8 adds it (a depression); preset A-protruding")
        form.insertRow(2, self.protrude)
        self.protrude.toggled.connect(self.geometry_changed)

        noise = QGroupBox("Noise (awgn)")
        nf = QFormLayout(noise)
        self.noise = QCheckBox("add noise")
        self.snr = _double_slider(*SNR_RANGE)
        self.snr.setToolTip("signal-to-noise ratio of the elevation noise (awgn), dB")
        self.noise.setToolTip("add white Gaussian noise to the elevation, as the paper does")
        self.seed = QSpinBox()
        self.seed.setRange(0, 2**31 - 1)
        self.seed.setToolTip("seed of the noise (and of the eigensolver's start vectors)")
        nf.addRow(self.noise)
        nf.addRow("SNR (dB)", self.snr)
        self.notes["snr"] = _RangeNote("SNR", self.snr, _decimals(SNR_RANGE[2]))
        nf.addRow(self.notes["snr"])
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
        self.k.setRange(K_MIN, 300)
        self.density.setToolTip("vertices of the lattice mesh (the paper's three densities)")
        self.grid.setToolTip("lattice steps across the radius, for a custom density")
        self.curvature.setToolTip("how curvature is estimated on the mesh")
        self.field.setToolTip("the scalar field of the spectrum plots and of view (c)")
        self.kmax.setToolTip("eigenpairs computed per surface (a change solves again)")
        self.k.setToolTip("eigenvectors in the reconstruction of view (d); no new solve")
        mf.addRow("density", self.density)
        mf.addRow("grid", self.grid)
        mf.addRow("curvature", self.curvature)
        mf.addRow("spectrum field", self.field)
        mf.addRow("modes computed", self.kmax)
        mf.addRow("eigenvectors k", self.k)
        self.notes["k"] = _RangeNote("k", self.k, 0)
        mf.addRow(self.notes["k"])
        layout.addWidget(mesh)
        self.density.currentIndexChanged.connect(self._density_picked)
        self.grid.valueChanged.connect(self.geometry_changed)
        self.curvature.currentIndexChanged.connect(self.geometry_changed)
        self.kmax.valueChanged.connect(self._kmax_changed)
        self.k.valueChanged.connect(self.view_changed)
        self.field.currentIndexChanged.connect(self.view_changed)

        recon = QGroupBox("Reconstruction (view d)")
        rf = QFormLayout(recon)
        self.recon_method = QComboBox()
        self.recon_method.addItem("Laplace–Beltrami modes", "lb")
        self.recon_method.addItem("Zernike (elevation, k terms)", "zernike")
        self.recon_basis = QComboBox()
        for name, text in (("neumann", "Neumann (the paper)"), ("dirichlet", "Dirichlet"),
                           ("boundary", "boundary: harmonic + Dirichlet")):
            self.recon_basis.addItem(text, name)
        self.recon_target = QComboBox()
        self.recon_target.addItem("coordinates x, y, z", "coordinates")
        self.recon_target.addItem("residual over the best-fit sphere", "residual")
        self.recon_method.setToolTip("rebuild the surface from k LB modes, or fit the "
                                     "elevation with the first k Zernike terms (OSA/ANSI, "
                                     "at most 231: order 20)")
        self.recon_basis.setToolTip("the LB modes: Neumann (natural rim), Dirichlet (zero on "
                                    "the rim), or the rim values' harmonic extension plus "
                                    "Dirichlet modes (see docs/reconstruction.md); the "
                                    "Dirichlet modes cost one more eigensolve per surface")
        self.recon_target.setToolTip("what the LB modes expand: the vertex coordinates (Fig. 3) "
                                     "or the elevation over the best-fit sphere")
        rf.addRow("method", self.recon_method)
        rf.addRow("LB basis", self.recon_basis)
        rf.addRow("LB target", self.recon_target)
        layout.addWidget(recon)
        for box_ in (self.recon_method, self.recon_basis, self.recon_target):
            box_.currentIndexChanged.connect(self.geometry_changed)
        self.recon_method.currentIndexChanged.connect(self._recon_method_picked)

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

    def _recon_method_picked(self) -> None:
        lb = self.recon_method.currentData() == "lb"
        self.recon_basis.setEnabled(lb)
        self.recon_target.setEnabled(lb)

    def state(self, base: ViewerState) -> ViewerState:
        """The state the widgets show, on top of ``base`` (motion, scale).

        Raises
        ------
        ValueError
            For an invalid parameter combination (the message names it).
        """
        # Rounded to the sliders' steps: a drag leaves values such as 70.4225352112676.
        values = {name: round(s.value(), _decimals(PARAM_SLIDERS[name][4]))
                  for name, s in self.sliders.items()}
        snr = round(float(self.snr.value()), _decimals(SNR_RANGE[2]))
        st = replace(base, noise=self.noise.isChecked(), snr_db=snr,
                     seed=int(self.seed.value()), grid=int(self.grid.value()),
                     curvature=str(self.curvature.currentData()),
                     field=str(self.field.currentData()), kmax=int(self.kmax.value()),
                     k=min(int(self.k.value()), int(self.kmax.value())))
        values["bump_sign"] = -1.0 if self.protrude.isChecked() else 1.0
        st = replace(st, recon_method=str(self.recon_method.currentData()),
                     recon_basis=str(self.recon_basis.currentData()),
                     recon_target=str(self.recon_target.currentData()))
        st = st.with_params(**values)
        st.validate()
        return st

    def set_state(self, st: ViewerState) -> None:
        """Show ``st`` in the widgets without emitting anything."""
        widgets = [*self.sliders.values(), self.noise, self.snr, self.seed, self.grid,
                   self.density, self.curvature, self.field, self.kmax, self.k,
                   self.protrude, self.recon_method, self.recon_basis, self.recon_target]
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
            self.protrude.setChecked(st.params.bump_sign < 0)
            for box_, value in ((self.recon_method, st.recon_method),
                                (self.recon_basis, st.recon_basis),
                                (self.recon_target, st.recon_target)):
                box_.setCurrentIndex(max(0, box_.findData(value)))
        for note in self.notes.values():  # a typed value's note is about the state before
            note.typed = None
            note.say("")
        self._recon_method_picked()

    def show_error(self, text: str) -> None:
        """Show (or clear, with ``""``) a message next to the controls."""
        self.error.setText(text)
