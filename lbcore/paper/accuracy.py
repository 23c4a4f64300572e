"""Accuracy of the curvature estimators against the model's exact curvature.

The table of docs/accuracy.md: relative RMS error of K and H over r < 4.5 mm on
test A, for every density × noise level × estimator.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import dataclass

from ..analysis import ERROR_RADIUS
from ..curvature import CurvatureEstimate, estimate_curvature, relative_rms
from ..model import PRESETS, CorneaParams
from ..surface import Surface, model_surface

__all__ = ["AccuracyRow", "measure", "curvature_table", "format_markdown", "format_by_density",
           "DEFAULT_METHODS"]

log = logging.getLogger(__name__)

#: Estimators of the table, each with its options: the default, the paper's text
#: (``edge``), the paper's code (``rusinkiewicz``) and libigl's.
DEFAULT_METHODS: tuple[tuple[str, dict], ...] = (
    ("jet", {}), ("edge", {}), ("rusinkiewicz", {}), ("igl", {}))


@dataclass(frozen=True)
class AccuracyRow:
    """One cell of the table: an estimator on one surface."""

    n_vertices: int
    snr_db: float | None
    method: str
    gaussian_rel_rms: float
    mean_rel_rms: float
    seconds: float


def measure(surface: Surface, snr_db: float | None,
            methods: Iterable[tuple[str, dict]] = DEFAULT_METHODS,
            ) -> list[tuple[AccuracyRow, CurvatureEstimate]]:
    """Run each estimator on one model surface and measure it against the exact curvature.

    Parameters
    ----------
    surface : Surface
        A model surface (with ``*_exact`` fields).
    snr_db : float or None
        Its noise level, for the rows.
    methods : (name, options) pairs for :func:`lbcore.curvature.estimate_curvature`.

    Returns
    -------
    list of (AccuracyRow, CurvatureEstimate)
        One per method, in order.
    """
    mask = surface.radius_mask(ERROR_RADIUS)
    exact_k = surface.fields["gaussian_curvature_exact"]
    exact_h = surface.fields["mean_curvature_exact"]
    snr = snr_db
    out = []
    for name, options in methods:
        t0 = time.perf_counter()
        est = estimate_curvature(surface.vertices, surface.faces, name, **options)
        dt = time.perf_counter() - t0
        row = AccuracyRow(surface.n_vertices, snr, est.method,
                          relative_rms(est.gaussian, exact_k, mask),
                          relative_rms(est.mean, exact_h, mask), dt)
        log.info("%d vertices, SNR %s, %s: K %.2f %%", row.n_vertices, snr, est.method,
                 100 * row.gaussian_rel_rms)
        out.append((row, est))
    return out


def curvature_table(
    grids: Iterable[int] = (40, 80, 120),
    snrs: Iterable[float | None] = (None, 90.0, 80.0, 70.0),
    methods: Iterable[tuple[str, dict]] = DEFAULT_METHODS,
    params: CorneaParams | None = None,
    seed: int = 0,
) -> list[AccuracyRow]:
    """Measure every estimator on every density and noise level.

    Parameters
    ----------
    grids : lattice steps across the radius (40, 80, 120 are the paper's densities).
    snrs : noise levels in dB, ``None`` for none.
    methods : (name, options) pairs for :func:`lbcore.curvature.estimate_curvature`.
    params : model parameters (default test A).
    seed : noise seed.

    Returns
    -------
    list of AccuracyRow
    """
    p = params or PRESETS["A"]
    methods = list(methods)
    return [row for grid in grids for snr in snrs
            for row, _ in measure(model_surface(p, grid, snr, seed), snr, methods)]


def format_markdown(rows: list[AccuracyRow]) -> str:
    """The rows as a Markdown table (errors in per cent)."""
    out = ["| vertices | SNR | estimator | K error % | H error % | time s |",
           "| ---: | ---: | --- | ---: | ---: | ---: |"]
    for r in rows:
        snr = "clean" if r.snr_db is None else f"{r.snr_db:g} dB"
        out.append(f"| {r.n_vertices:,} | {snr} | {r.method} | {100 * r.gaussian_rel_rms:.2f} "
                   f"| {100 * r.mean_rel_rms:.2f} | {r.seconds:.1f} |")
    return "\n".join(out)


def format_by_density(rows: list[AccuracyRow], quantity: str = "gaussian") -> str:
    """One estimator × noise level a cell, the densities side by side (Fig. 2's reading).

    Parameters
    ----------
    rows : the table's rows.
    quantity : ``"gaussian"`` (K) or ``"mean"`` (H).

    Returns
    -------
    str
        A Markdown table: a row per estimator (its name without options), a column
        per noise level, each cell the errors in per cent at the densities in
        increasing order, the lowest in bold.
    """
    if quantity not in ("gaussian", "mean"):
        raise ValueError(f"quantity must be 'gaussian' or 'mean', got {quantity!r}")
    attr = f"{quantity}_rel_rms"
    families = list(dict.fromkeys(r.method.split("(")[0] for r in rows))
    snrs = list(dict.fromkeys(r.snr_db for r in rows))
    counts = sorted({r.n_vertices for r in rows})
    name = "K" if quantity == "gaussian" else "H"
    heads = ["clean" if s is None else f"{s:g} dB" for s in snrs]
    out = [f"{name} error % at {' / '.join(f'{c:,}' for c in counts)} vertices", "",
           "| estimator | " + " | ".join(heads) + " |",
           "| --- |" + " --- |" * len(snrs)]
    for fam in families:
        cells = []
        for snr in snrs:
            err = {r.n_vertices: 100 * getattr(r, attr) for r in rows
                   if r.method.split("(")[0] == fam and r.snr_db == snr}
            best = min(err, key=err.get)
            cells.append(" / ".join(f"**{err[c]:.2f}**" if c == best else f"{err[c]:.2f}"
                                    for c in counts if c in err))
        out.append(f"| `{fam}` | " + " | ".join(cells) + " |")
    return "\n".join(out)
