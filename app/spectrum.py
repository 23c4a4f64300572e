"""The spectrum panel: eigenvalues and |f̂| against mode index, k marked, pinned distance.

Each plot has a canvas of its own, so a new eigenbasis costs two short redraws
(which the window runs in separate event-loop turns) rather than one long one.
Artists are made once. The points and the k marker are animated: drawn over a
cached background (axes, ticks, labels) and blitted, so new points or a moved
marker cost a few milliseconds. The axes are redrawn only when their limits
change, and the limits are rounded outwards to steps (the mode count, a nice
number, a decade) so that the partial bases of one computation rarely move them.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from matplotlib.figure import Figure
from matplotlib.ticker import LogFormatter, LogLocator, MaxNLocator, NullFormatter
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

__all__ = ["SpectrumPanel", "SpectrumPlot"]


class SpectrumPlot(QWidget):
    """One titled plot of values against mode index, with a blitted k marker.

    Parameters
    ----------
    title : str
        Shown above the plot (a Qt label: placing a matplotlib title measures
        every tick label, a fifth of each redraw).
    ylabel : str
        The y-axis label, with units.
    color : str
        The points' colour.
    log : bool
        Logarithmic y axis (with plain "1e-05" labels; mathtext labels double the
        time of a redraw).
    """

    def __init__(self, title: str, ylabel: str, color: str, log: bool = False,
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.title = QLabel(title)
        self.title.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.title.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        # A fixed layout: the constrained layout engine costs ~100 ms on every draw.
        self.figure = Figure(figsize=(2.5, 2.3), dpi=90)
        self.figure.subplots_adjust(left=0.17, right=0.98, bottom=0.22, top=0.96)
        self.canvas = FigureCanvasQTAgg(self.figure)
        self.ax = self.figure.add_subplot(1, 1, 1)
        ax = self.ax
        ax.grid(alpha=0.3)
        ax.set_xlabel("mode i", fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(labelsize=8)
        ax.xaxis.set_major_locator(MaxNLocator(6))
        if log:
            ax.set_yscale("log")
            ax.yaxis.set_major_locator(LogLocator(numticks=5))
            ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=True))
            ax.yaxis.set_minor_formatter(NullFormatter())
        else:
            ax.yaxis.set_major_locator(MaxNLocator(4))
        self.log = log
        (self.points,) = ax.plot([], [], ".", ms=2.5, color=color, animated=True)
        self.marker = ax.axvline(0.5, color="tab:red", lw=1, animated=True)
        self._limits: tuple | None = None
        self._background = None
        self.canvas.mpl_connect("draw_event", self._on_draw)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.title)
        layout.addWidget(self.canvas, 1)

    def set_data(self, x: np.ndarray, y: np.ndarray, k: int, x_max: float | None = None,
                 y_max: float | None = None) -> None:
        """New points and marker, shown at once.

        Parameters
        ----------
        x, y : ndarray, shape (n,)
            The points (``y > 0`` on a log axis).
        k : int
            Where the marker goes (between modes ``k − 1`` and ``k``).
        x_max : float, optional
            The right end of the x axis (default: the largest ``x``).
        y_max : float, optional
            A value the (linear) y axis reaches at least, so that data still to come
            need not move it.
        """
        self.points.set_data(x, y)
        self.marker.set_xdata([k - 0.5, k - 0.5])
        limits = self._limits_for(np.asarray(x, float), np.asarray(y, float), x_max, y_max)
        if self._background is None or not self._still_fits(limits):
            self._limits = limits
            self.ax.set_xlim(*limits[0])
            self.ax.set_ylim(*limits[1])
            self.canvas.draw()  # the axes change: a full redraw (20–40 ms)
        else:
            self._blit()

    def _limits_for(self, x: np.ndarray, y: np.ndarray, x_max: float | None,
                    y_max: float | None = None) -> tuple:
        right = float(x_max if x_max is not None else (x.max() if x.size else 1.0))
        right = max(right, 1.0)
        xlim = (-0.02 * right, 1.02 * right)
        if self.log:
            good = y[np.isfinite(y) & (y > 0)]
            lo, hi = (float(good.min()), float(good.max())) if good.size else (1e-3, 1.0)
            # Two decades of room below the smallest |f̂|: the smallest of a few hundred
            # coefficients moves by decades from one surface to the next, and each move
            # out of the axes costs a full redraw (25-65 ms on the GUI thread).
            return xlim, (10.0 ** (np.floor(np.log10(lo)) - 2),
                          10.0 ** np.ceil(np.log10(hi) + 1e-9))
        hi = max(float(y.max()) if y.size else 1.0, y_max or 0.0)
        lo = float(y.min()) if y.size else 0.0
        # 0 unless clearly negative: the null eigenvalue's round-off (±1e-15) must not
        # move the axis from one basis to the next.
        lo = lo if lo < -1e-9 * abs(hi) else 0.0
        return xlim, (_nice_floor(lo), _nice_ceil(max(hi, lo + 1e-12)))

    def _still_fits(self, needed: tuple) -> bool:
        """Whether the axes on screen hold ``needed`` and are not much looser."""
        if self._limits is None or needed[0] != self._limits[0]:
            return False
        (lo, hi), (want_lo, want_hi) = self._limits[1], needed[1]
        if not (lo <= want_lo and want_hi <= hi):
            return False
        if self.log:  # at most four decades of room below (partial bases), one above
            return lo >= want_lo / 1e4 and hi <= want_hi * 10
        span = want_hi - want_lo
        return hi - lo <= 1.5 * span

    def _on_draw(self, _event) -> None:
        # Inside a full draw: keep the axes without the animated artists, then add
        # those to the picture being drawn (no blit here: it would repaint recursively).
        self._background = self.canvas.copy_from_bbox(self.ax.bbox)
        self.ax.draw_artist(self.points)
        self.ax.draw_artist(self.marker)

    def _blit(self) -> None:
        if self._background is None:
            return
        self.canvas.restore_region(self._background)
        self.ax.draw_artist(self.points)
        self.ax.draw_artist(self.marker)
        self.canvas.blit(self.ax.bbox)

    def move_marker(self, k: int) -> None:
        """Move the k marker without redrawing the plot."""
        self.marker.set_xdata([k - 0.5, k - 0.5])
        self._blit()


_STEPS = np.array([1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0])


def _nice_ceil(value: float) -> float:
    """The smallest of 1, 1.5, 2, 2.5, 3, 4, 5, 6, 8 × 10ⁿ at or above ``value``."""
    if value <= 0:
        return -_nice_floor(-value) if value < 0 else 0.0
    scale = 10.0 ** np.floor(np.log10(value))
    return float(scale * _STEPS[np.searchsorted(_STEPS, value / scale - 1e-12)])


def _nice_floor(value: float) -> float:
    """The largest nice number (see :func:`_nice_ceil`) at or below ``value``."""
    if value >= 0:
        if value == 0:
            return 0.0
        scale = 10.0 ** np.floor(np.log10(value))
        return float(scale * _STEPS[np.searchsorted(_STEPS, value / scale + 1e-12) - 1])
    return -_nice_ceil(-value)


class SpectrumPanel(QWidget):
    """Eigenvalues and the chosen field's spectrum, with a pinnable reference.

    Signals
    -------
    pin_requested() : the user asked to pin the current surface as the reference.
    """

    pin_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.eigenvalues = SpectrumPlot("eigenvalues", "λᵢ (1/mm²)", "tab:blue")
        self.coefficients = SpectrumPlot("spectrum", "|f̂ᵢ|", "tab:orange", log=True)
        self.plots = (self.eigenvalues, self.coefficients)
        self.pin = QPushButton("Pin as reference")
        self.unpin = QPushButton("Clear")
        self.distance = QLabel("shape-DNA distance: pin a reference")
        plots = QHBoxLayout()
        for plot in self.plots:
            plots.addWidget(plot, 1)
        row = QHBoxLayout()
        row.addWidget(self.pin)
        row.addWidget(self.unpin)
        row.addWidget(self.distance, 1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addLayout(plots, 1)
        layout.addLayout(row)
        self.pin.clicked.connect(self.pin_requested)
        # Draw once now, while the window is being built: matplotlib's first draw
        # (font look-ups and caches) takes half a second and would otherwise stall
        # the first interaction.
        self.show_spectrum(np.zeros(2), np.ones(2), 1, "the chosen field")

    def show_spectrum(self, eigenvalues: np.ndarray, coefficients: np.ndarray, k: int,
                      field_label: str, modes: int | None = None) -> None:
        """New data for both plots; ``coefficients`` includes φ0's at index 0."""
        self.show_eigenvalues(eigenvalues, k, modes)
        self.show_coefficients(coefficients, k, field_label, modes)

    def show_eigenvalues(self, eigenvalues: np.ndarray, k: int, modes: int | None = None,
                         area: float | None = None) -> None:
        """New eigenvalues, shape (n,), 1/mm²; ``modes`` is where the x axis ends.

        With the surface's ``area`` (mm²) the y axis is sized at once for the last
        mode by Weyl's law, ``λ_k ≈ 4πk / area`` (an over-estimate for a Neumann
        disk), so the partial bases of one computation draw into the same axes.
        """
        y_max = 4 * np.pi * modes / area if (modes and area) else None
        self.eigenvalues.set_data(np.arange(len(eigenvalues)), eigenvalues, k, modes, y_max)

    def show_coefficients(self, coefficients: np.ndarray, k: int, field_label: str,
                          modes: int | None = None) -> None:
        """New |f̂_i| for i ≥ 1 (``coefficients`` includes φ0's at index 0)."""
        idx = np.arange(1, len(coefficients))
        self.coefficients.set_data(idx, np.maximum(np.abs(coefficients[1:]), 1e-18), k, modes)
        self.coefficients.title.setText(
            f"spectrum of {field_label} (|f̂₀| = {abs(coefficients[0]):.3g})")

    def move_marker(self, k: int) -> None:
        """Move the k marker on both plots without redrawing them."""
        for plot in self.plots:
            plot.move_marker(k)

    @property
    def marker_position(self) -> float | None:
        """Where the k marker stands (mode index − 0.5)."""
        return float(self.eigenvalues.marker.get_xdata()[0])

    def show_distance(self, text: str) -> None:
        """Show the distance line."""
        self.distance.setText(text)
