"""A surface file as the viewer's input: plain data, checked, without Qt.

:class:`SurfaceInput` is the file part of a :class:`~app.state.ViewerState`: the
path, its format and units, and the aperture and centre of the disc analysed. It
becomes the engine's :class:`lbcore.analysis.InputSpec`; sessions save it and
:meth:`SurfaceInput.from_json` checks it strictly when they are read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from lbcore.analysis import InputSpec
from lbcore.io import FORMATS
from lbcore.limits import Limit

__all__ = ["SurfaceInput", "APERTURE_LIMIT", "CENTRE_LIMIT"]

#: The aperture radius a session may ask for, mm (the readers check it against the data).
APERTURE_LIMIT = Limit("input aperture", 0.1, 50.0, "mm, radius of the disc analysed")

#: Each coordinate of the aperture's centre, mm.
CENTRE_LIMIT = Limit("input centre", -50.0, 50.0, "mm, each coordinate")

_UNITS = ("mm", "um")
_KEYS = ("path", "format", "units", "aperture", "centre")


@dataclass(frozen=True)
class SurfaceInput:
    """A surface file the viewer analyses instead of the model.

    Attributes
    ----------
    path : str
        The file (for a Pentacam set, any of its files), absolute.
    format : str
        ``auto`` or one of :data:`lbcore.io.READERS`.
    units : {"mm", "um"}
        Unit of the elevation (grids, points) or of every coordinate (meshes).
    aperture : float or None
        Radius analysed, mm; ``None`` for the largest centred disc where the data are
        complete.
    centre : tuple of float or None
        Centre of the aperture, mm; ``None`` for the apex.
    """

    path: str
    format: str = "auto"
    units: str = "mm"
    aperture: float | None = None
    centre: tuple[float, float] | None = None

    def spec(self) -> InputSpec:
        """The engine's description of this input."""
        return InputSpec(path=self.path, format=self.format, units=self.units,
                         aperture=self.aperture, centre=self.centre)

    def to_json(self) -> dict:
        """A JSON-ready dict."""
        return {"path": self.path, "format": self.format, "units": self.units,
                "aperture": self.aperture,
                "centre": None if self.centre is None else list(self.centre)}

    @classmethod
    def from_json(cls, data: object) -> SurfaceInput:
        """Rebuild from :meth:`to_json` output, checking every entry and that the file exists.

        Raises
        ------
        ValueError
            One line: an unknown or missing entry, a value out of range, or a missing file.
        """
        if not isinstance(data, dict):
            raise ValueError("input must be an object with path, format, units, aperture "
                             "and centre")
        unknown = sorted(set(data) - set(_KEYS))
        if unknown:
            raise ValueError(f"unknown input setting {unknown[0]!r}")
        path = data.get("path")
        if not isinstance(path, str) or not path:
            raise ValueError("input path must be a non-empty string")
        fmt = data.get("format", "auto")
        if fmt not in FORMATS:
            raise ValueError(f"input format must be one of {', '.join(FORMATS)}, got "
                             f"{str(fmt)[:40]!r}")
        units = data.get("units", "mm")
        if units not in _UNITS:
            raise ValueError(f"input units must be mm or um, got {str(units)[:40]!r}")
        aperture = data.get("aperture")
        if aperture is not None:
            if isinstance(aperture, bool):
                raise ValueError("input aperture must be a number of mm or null")
            aperture = float(APERTURE_LIMIT.check(aperture))
        centre = data.get("centre")
        if centre is not None:
            if not isinstance(centre, list) or len(centre) != 2 or any(
                    isinstance(v, bool) for v in centre):
                raise ValueError("input centre must be a list of two numbers (mm) or null")
            centre = tuple(float(CENTRE_LIMIT.check(v)) for v in centre)
        out = cls(path, fmt, units, aperture, centre)
        out.check_file()
        return out

    def check_file(self) -> None:
        """Check that the file is there and is a file.

        Raises
        ------
        ValueError
            Naming the file.
        """
        p = Path(self.path)
        if not p.exists():
            raise ValueError(f"input file {self.path} does not exist")
        if not p.is_file():
            raise ValueError(f"input file {self.path} is not a file")
        if self.aperture is not None and not math.isfinite(self.aperture):
            raise ValueError("input aperture must be finite")
