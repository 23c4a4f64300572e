"""The per-vertex scalar fields that have a spectrum, with their names on screen and units.

One list for the command line, the figures and the viewer: the short name used
in commands and sessions, the array name of the ``.npz`` contract, the label a
window or a plot shows, the symbol and its unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .curvature import CurvatureEstimate
from .readouts import MAP_FIELDS, maps_for
from .surface import Surface

__all__ = ["Field", "FIELDS", "FIELD_INFO", "PAPER_FIELDS", "field_values"]


@dataclass(frozen=True)
class Field:
    """What a scalar field is called and measured in.

    Attributes
    ----------
    name : str
        Short name (``gaussian``), as commands and sessions spell it.
    array : str
        Per-vertex array name of the ``.npz`` contract (``gaussian_curvature``).
    label : str
        Its name in prose (``Gaussian curvature``).
    symbol : str
        ``K``, ``H``, ``t``.
    unit : str
        ``1/mm²``, ``1/mm``, ``mm``.
    """

    name: str
    array: str
    label: str
    symbol: str
    unit: str

    @property
    def axis_label(self) -> str:
        """Symbol and unit, for a colour bar or an axis: ``K (1/mm²)``."""
        return f"{self.symbol} ({self.unit})"


#: The fields with a spectrum, by short name, in display order.
FIELD_INFO: dict[str, Field] = {
    f.name: f for f in (
        Field("gaussian", "gaussian_curvature", "Gaussian curvature", "K", "1/mm²"),
        Field("mean", "mean_curvature", "mean curvature", "H", "1/mm"),
        Field("thickness", "thickness", "thickness", "t", "mm"),
        # the clinical maps of lbcore.readouts, in the units clinicians read
        Field("axial_power", "axial_power", "axial power", "P_ax", "D"),
        Field("tangential_power", "tangential_power", "tangential power", "P_tan", "D"),
        Field("bfs_elevation", "bfs_elevation", "elevation relative to the BFS", "e", "µm"),
        Field("pachymetry", "pachymetry", "pachymetry", "t", "µm"),
    )
}

#: The fields of the paper's figures and tables (§3).
PAPER_FIELDS: tuple[str, ...] = ("gaussian", "mean", "thickness")

#: Short name -> per-vertex array name.
FIELDS: dict[str, str] = {name: f.array for name, f in FIELD_INFO.items()}


def field_values(surface: Surface, curvature: CurvatureEstimate, name: str) -> np.ndarray:
    """A per-vertex field, shape (n,), by short (``gaussian``) or full name.

    Curvature comes from the estimate, the clinical maps (``axial_power``,
    ``tangential_power`` in D, ``bfs_elevation``, ``pachymetry`` in µm) from
    :func:`lbcore.readouts.maps_for`, anything else from the surface's fields.

    Raises
    ------
    ValueError
        For an unknown name (or pachymetry without a thickness).
    """
    full = FIELDS.get(name, name)
    if full == "gaussian_curvature":
        return curvature.gaussian
    if full == "mean_curvature":
        return curvature.mean
    if full in MAP_FIELDS:
        return maps_for(surface, curvature).field(full)
    if full in surface.fields:
        return surface.fields[full]
    raise ValueError(f"unknown field {name!r}; allowed: {', '.join(FIELDS)}")
