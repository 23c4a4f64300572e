"""The spectrum panel: eigenvalues and |f̂| against mode index, k marked, pinned distance."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from matplotlib.figure import Figure
from PySide6.QtCore import Signal
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

__all__ = ["SpectrumPanel"]


class SpectrumPanel(QWidget):
    """Eigenvalues and the chosen field's spectrum, with a pinnable reference.

    Signals
    -------
    pin_requested() : the user asked to pin the current surface as the reference.
    """

    pin_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.figure = Figure(figsize=(5, 2.6), dpi=90, layout="constrained")
        self.canvas = FigureCanvasQTAgg(self.figure)
        self.ax_lam = self.figure.add_subplot(1, 2, 1)
        self.ax_coef = self.figure.add_subplot(1, 2, 2)
        self.pin = QPushButton("Pin as reference")
        self.unpin = QPushButton("Clear")
        self.distance = QLabel("shape-DNA distance: pin a reference")
        row = QHBoxLayout()
        row.addWidget(self.pin)
        row.addWidget(self.unpin)
        row.addWidget(self.distance, 1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.canvas, 1)
        layout.addLayout(row)
        self.pin.clicked.connect(self.pin_requested)
        self._lines: dict[str, object] = {}

    def show_spectrum(self, eigenvalues: np.ndarray, coefficients: np.ndarray, k: int,
                      field_label: str) -> None:
        """Redraw both plots; ``coefficients`` includes φ0's at index 0."""
        idx = np.arange(len(eigenvalues))
        for ax in (self.ax_lam, self.ax_coef):
            ax.clear()
            ax.grid(alpha=0.3)
        self.ax_lam.plot(idx, eigenvalues, ".", ms=2.5, color="tab:blue")
        self.ax_lam.set_xlabel("mode i")
        self.ax_lam.set_ylabel("λ_i (1/mm²)")
        self.ax_lam.set_title("eigenvalues", fontsize=9)
        mag = np.abs(coefficients[1:])
        self.ax_coef.semilogy(idx[1:], np.maximum(mag, 1e-18), ".", ms=2.5, color="tab:orange")
        self.ax_coef.set_xlabel("mode i")
        self.ax_coef.set_ylabel("|f̂_i|")
        self.ax_coef.set_title(f"spectrum of {field_label} (|f̂_0| = {abs(coefficients[0]):.3g})",
                               fontsize=9)
        for ax in (self.ax_lam, self.ax_coef):
            ax.axvline(k - 0.5, color="tab:red", lw=1)
            ax.tick_params(labelsize=8)
        self.canvas.draw_idle()

    def move_marker(self, k: int) -> None:
        """Move the k marker without redrawing the data."""
        for ax in (self.ax_lam, self.ax_coef):
            if ax.lines:
                ax.lines[-1].set_xdata([k - 0.5, k - 0.5])
        self.canvas.draw_idle()

    def show_distance(self, text: str) -> None:
        """Show the distance line."""
        self.distance.setText(text)
