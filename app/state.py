"""What the viewer shows, as plain data: the request the worker computes, and sessions.

``ViewerState`` is frozen: the worker never reads live widgets. Sessions are the
state plus view settings, saved as JSON.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from lbcore import PARAM_NAMES, PRESETS, CorneaParams, Settings
from lbcore.curvature import ESTIMATORS
from lbcore.fields import FIELD_INFO
from lbcore.model import PRESET_INFO

__all__ = ["ViewerState", "VIEWER_PRESETS", "FIELD_NAMES", "SESSION_FORMAT", "save_session",
           "load_session"]

SESSION_FORMAT = "lbviewer-session/1"

#: The fields of the spectrum (and of view (c)), by short name, with their names on screen.
FIELD_NAMES = {name: f.label for name, f in FIELD_INFO.items()}

#: Presets of the window, by lbcore's names (``resources/presets.json``): the state
#: fields each one sets (the paper's test A, Fig. 5's stages, Fig. 6's B and C).
VIEWER_PRESETS: dict[str, dict[str, object]] = {
    name: {"params": p.params, "rotate": p.rotate, "translate": p.translate, "scale": p.scale}
    for name, p in PRESET_INFO.items()
}


@dataclass(frozen=True)
class ViewerState:
    """Everything a computation depends on, and the cheap view choices.

    Attributes
    ----------
    params : model parameters.
    grid : lattice steps across the radius (80 = 20,081 vertices).
    noise : whether noise is added.
    snr_db : noise level, dB.
    seed : noise seed.
    rotate, translate, scale : rigid motion and scaling (the Fig. 6 presets).
    curvature : estimator name.
    kmax : eigenpairs computed per geometry.
    k : eigenvectors in the reconstruction (1 … kmax); changing it never re-solves.
    field : scalar field of the spectrum and of view (c): gaussian, mean, thickness.
    """

    params: CorneaParams = field(default_factory=lambda: PRESETS["A"])
    grid: int = 80
    noise: bool = True
    snr_db: float = 90.0
    seed: int = 0
    rotate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    curvature: str = "jet"
    kmax: int = 300
    k: int = 100
    field: str = "mean"

    def settings(self) -> Settings:
        """The engine settings of the geometry part."""
        return Settings(params=self.params, grid=self.grid,
                        snr_db=self.snr_db if self.noise else None, seed=self.seed,
                        rotate=self.rotate, translate=self.translate, scale=self.scale,
                        k=self.kmax, curvature=self.curvature)

    def geometry_key(self) -> tuple:
        """What the surface and curvature depend on (a change reruns from the surface on)."""
        return (self.params, self.grid, self.noise, self.snr_db, self.seed, self.rotate,
                self.translate, self.scale, self.curvature)

    def with_params(self, **values: float) -> ViewerState:
        """A copy with some model parameters changed (validated: may raise ``ValueError``)."""
        return replace(self, params=self.params.with_values(**values))

    def to_json(self) -> dict:
        """A JSON-ready dict."""
        data = asdict(self)
        data["params"] = self.params.as_dict()
        return data

    @classmethod
    def from_json(cls, data: dict) -> ViewerState:
        """Rebuild from :meth:`to_json` output, checking every field.

        Raises
        ------
        ValueError
            For anything missing, unknown or out of range.
        """
        if not isinstance(data, dict):
            raise ValueError("the state must be a JSON object")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown setting {unknown[0]!r}")
        raw = dict(data)
        p = raw.pop("params", {})
        if not isinstance(p, dict):
            raise ValueError("params must be an object")
        allowed = set(PARAM_NAMES) | {"aperture", "base_thickness"}
        bad = sorted(set(p) - allowed)
        if bad:
            raise ValueError(f"unknown parameter {bad[0]!r}")
        for key, value in p.items():
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"parameter {key} must be a number")
        params = CorneaParams(**{**PRESETS["A"].as_dict(), **p})
        out = cls(params=params)
        for key, value in raw.items():
            default = getattr(out, key)
            if isinstance(default, tuple):
                if not isinstance(value, list) or len(value) != 3:
                    raise ValueError(f"{key} must be a list of three numbers")
                value = tuple(float(v) for v in value)
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ValueError(f"{key} must be true or false")
            elif isinstance(default, (int, float)):
                if not isinstance(value, (int, float)) or isinstance(value, bool) \
                        or not math.isfinite(value):
                    raise ValueError(f"{key} must be a number")
                value = type(default)(value)
            elif isinstance(default, str) and not isinstance(value, str):
                raise ValueError(f"{key} must be a string")
            out = replace(out, **{key: value})
        out.validate()
        return out

    def validate(self) -> None:
        """Check the non-model settings.

        Raises
        ------
        ValueError
        """
        if not 4 <= self.grid <= 200:
            raise ValueError(f"grid must be from 4 to 200 steps, got {self.grid}")
        if self.curvature not in ESTIMATORS:
            raise ValueError(f"unknown curvature estimator {self.curvature!r}")
        if self.field not in FIELD_NAMES:
            raise ValueError(f"unknown field {self.field!r}")
        if not 2 <= self.kmax <= 500:
            raise ValueError(f"kmax must be from 2 to 500, got {self.kmax}")
        if not 1 <= self.k <= self.kmax:
            raise ValueError(f"k must be from 1 to kmax={self.kmax}, got {self.k}")
        if not self.scale > 0:
            raise ValueError("scale must be > 0")


def save_session(path: str | Path, state: ViewerState, view: dict) -> None:
    """Write the state and view settings to a JSON session file.

    Raises
    ------
    OSError
        If the file cannot be written.
    """
    doc = {"format": SESSION_FORMAT, "state": state.to_json(), "view": view}
    Path(path).write_text(json.dumps(doc, indent=2) + "\n")


def load_session(path: str | Path) -> tuple[ViewerState, dict]:
    """Read a session file.

    Raises
    ------
    ValueError
        If the file is unreadable, not JSON, not an lbviewer session, or invalid.
    """
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ValueError(f"{path} is not a JSON file") from None
    if not isinstance(doc, dict) or doc.get("format") != SESSION_FORMAT:
        raise ValueError(f"{path} is not an lbviewer session ({SESSION_FORMAT})")
    view = doc.get("view", {})
    if not isinstance(view, dict):
        raise ValueError(f"{path}: 'view' must be an object")
    try:
        state = ViewerState.from_json(doc.get("state"))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    return state, view
