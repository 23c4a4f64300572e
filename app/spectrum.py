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
        # A fixed layout: the constrained layout engine costs ~100 ms on every draw.
        self.figure = Figure(figsize=(5, 2.6), dpi=90)
        self.figure.subplots_adjust(left=0.08, right=0.99, bottom=0.2, top=0.88, wspace=0.28)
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
        self._markers: list = []
        self._backgrounds: list = []
        self.canvas.mpl_connect("draw_event", self._on_draw)
        # Draw once now, while the window is being built: matplotlib's first draw
        # (font look-ups and caches) takes half a second and would otherwise stall
        # the first interaction.
        self.show_spectrum(np.zeros(2), np.ones(2), 1, "the chosen field")
        self.canvas.draw()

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
        # The k markers are animated: drawn over a cached background (blitting), so
        # moving them does not redraw the plots.
        self._markers = [ax.axvline(k - 0.5, color="tab:red", lw=1, animated=True)
                         for ax in (self.ax_lam, self.ax_coef)]
        for ax in (self.ax_lam, self.ax_coef):
            ax.tick_params(labelsize=8)
        self.canvas.draw_idle()

    def _on_draw(self, _event) -> None:
        # Inside a draw: keep the plots without the markers, then add the markers to the
        # picture being drawn (no blit here, that would repaint recursively).
        self._backgrounds = [self.canvas.copy_from_bbox(ax.bbox)
                             for ax in (self.ax_lam, self.ax_coef)]
        for ax, line in zip((self.ax_lam, self.ax_coef), self._markers, strict=False):
            ax.draw_artist(line)

    def _blit_markers(self) -> None:
        if len(self._backgrounds) != len(self._markers) or not self._markers:
            return
        for ax, bg, line in zip((self.ax_lam, self.ax_coef), self._backgrounds, self._markers,
                                strict=True):
            self.canvas.restore_region(bg)
            ax.draw_artist(line)
            self.canvas.blit(ax.bbox)

    def move_marker(self, k: int) -> None:
        """Move the k marker without redrawing the plots."""
        for line in self._markers:
            line.set_xdata([k - 0.5, k - 0.5])
        self._blit_markers()

    @property
    def marker_position(self) -> float | None:
        """Where the k marker stands (mode index − 0.5), or ``None`` before any data."""
        return float(self._markers[0].get_xdata()[0]) if self._markers else None

    def show_distance(self, text: str) -> None:
        """Show the distance line."""
        self.distance.setText(text)
