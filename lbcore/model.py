"""The analytic cornea model of the paper: biconic elevation with a Gaussian bump.

Eq. (8) gives the anterior elevation ``z(x, y)`` and Eq. (9) the thickness
``t(x, y)``; both are evaluated here together with their exact first and second
derivatives, from which the exact Gaussian, mean and principal curvatures follow.
These exact values are the ground truth every mesh estimator is measured against.

Conventions: lengths in mm, curvatures in mm⁻¹ (Gaussian curvature in mm⁻²). The
surface normal points towards +z (towards the centre of curvature: z is the sag,
growing from the apex into the eye), so the undeformed cornea has ``H > 0`` and
``K > 0``.

The bump's sign: Eq. (8) adds the bump to the sag, so the paper's ``h0 > 0`` moves
the anterior surface into the eye — a local *depression*, which flattens (lowers
the power). A keratoconus cone protrudes: ``bump_sign = −1`` subtracts the bump
from the sag instead, so ``h0 > 0`` is then a protrusion that steepens. The
thickness of Eq. (9), ``base_thickness − bump``, thins under the bump either way.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from importlib import resources

import numpy as np

from .limits import check_params

__all__ = [
    "CorneaParams",
    "PRESETS",
    "PRESET_INFO",
    "Preset",
    "PARAM_NAMES",
    "PARAM_INFO",
    "Param",
    "ModelGeometry",
    "evaluate",
    "exact_curvature",
]


@dataclass(frozen=True)
class CorneaParams:
    """Parameters of Eq. (8) and Eq. (9).

    Attributes
    ----------
    rx, ry : float
        Apical radii of curvature of the biconic along x and y, mm (> 0).
    qx, qy : float
        Conic asphericities along x and y (dimensionless).
    h0 : float
        Height of the Gaussian keratoconus bump, mm (< ``base_thickness``).
    sigma_x, sigma_y : float
        Widths of the bump, mm (> 0).
    x0, y0 : float
        Centre of the bump, mm.
    piston : float
        Constant elevation offset, mm (the paper uses 10 to keep z positive).
    aperture : float
        Radius of the circular domain, mm (> 0).
    base_thickness : float
        Thickness without the bump, mm (> 0); Eq. (9) uses 0.5 mm.
    bump_sign : float
        +1 (default, the paper's Eq. 8): the bump is added to the sag, so ``h0 > 0``
        is a depression; −1: the bump is subtracted (the protruding form, a cone
        for ``h0 > 0``). The thickness is ``base_thickness − bump`` either way.
    """

    rx: float = 7.79
    ry: float = 7.61
    qx: float = -0.27
    qy: float = -0.27
    h0: float = 0.2
    sigma_x: float = 0.5
    sigma_y: float = 0.5
    x0: float = 1.5
    y0: float = -1.5
    piston: float = 10.0
    aperture: float = 5.0
    base_thickness: float = 0.5
    bump_sign: float = 1.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check the parameters; raise ``ValueError`` naming the culprit.

        Raises
        ------
        ValueError
            If a value is outside its range (:mod:`lbcore.limits`: relative to the
            aperture), or the conic's square root goes negative (or to zero)
            somewhere inside the aperture.
        """
        # Stored as floats (a whole number given stays exact; a huge one was refused).
        for name, value in check_params(self.as_dict()).items():
            object.__setattr__(self, name, value)
        r2 = self.aperture**2
        for q, rr, qn, rn in ((self.qx, self.rx, "qx", "rx"), (self.qy, self.ry, "qy", "ry")):
            if (1.0 + q) * r2 / rr**2 >= 1.0:
                limit = rr**2 / r2 - 1.0
                raise ValueError(
                    f"{qn}={q:g} with {rn}={rr:g} mm makes the conic's square root negative "
                    f"inside the {self.aperture:g} mm aperture: need {qn} < {limit:.4g} "
                    f"(or a larger {rn})"
                )
        if self.bump_sign not in (1.0, -1.0):
            raise ValueError(
                f"bump_sign must be +1 (the paper's Eq. 8: h0 > 0 is a depression) or -1 "
                f"(protruding: h0 > 0 is a cone), got {self.bump_sign!r}"
            )

    def with_values(self, **changes: float) -> CorneaParams:
        """Return a copy with some parameters changed (validated).

        Raises
        ------
        ValueError
            For an unknown name or an invalid combination.
        """
        unknown = sorted(set(changes) - set(PARAM_NAMES) - {"aperture", "base_thickness"})
        if unknown:
            raise ValueError(
                f"unknown parameter {unknown[0]!r}; allowed: {', '.join(PARAM_NAMES)}"
            )
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """All parameters as a plain ``dict``."""
        return asdict(self)


#: Names accepted by ``--set`` and ``CorneaParams.with_values``.
PARAM_NAMES: tuple[str, ...] = (
    "rx", "ry", "qx", "qy", "h0", "sigma_x", "sigma_y", "x0", "y0", "piston", "bump_sign",
)

@dataclass(frozen=True)
class Param:
    """How a model parameter is shown: label, unit and the range a slider offers.

    Attributes
    ----------
    label : str
        ``Rx``, ``σx``, …
    unit : str
        ``mm`` or ``""`` (dimensionless).
    low, high : float
        The range a slider offers (the model accepts more; its own checks are
        :meth:`CorneaParams.validate`).
    step : float
        The slider's step.
    """

    label: str
    unit: str
    low: float
    high: float
    step: float


#: The parameters a viewer offers, by name, in display order.
PARAM_INFO: dict[str, Param] = {
    "rx": Param("Rx", "mm", 6.0, 10.0, 0.01),
    "ry": Param("Ry", "mm", 6.0, 10.0, 0.01),
    "qx": Param("Qx", "", -1.0, 1.0, 0.01),
    "qy": Param("Qy", "", -1.0, 1.0, 0.01),
    "h0": Param("h0", "mm", -0.3, 0.45, 0.001),
    "sigma_x": Param("σx", "mm", 0.1, 3.0, 0.01),
    "sigma_y": Param("σy", "mm", 0.1, 3.0, 0.01),
    "x0": Param("x0", "mm", -4.0, 4.0, 0.01),
    "y0": Param("y0", "mm", -4.0, 4.0, 0.01),
}


@dataclass(frozen=True)
class Preset:
    """A named surface of the paper: model parameters, and for Fig. 6 a motion or a scaling.

    Attributes
    ----------
    name : str
        As commands, sessions and the viewer spell it (``fig5-A``).
    description : str
    params : CorneaParams
    rotate : tuple of float
        Euler angles about x, y, z, degrees.
    translate : tuple of float
        mm.
    scale : float
    """

    name: str
    description: str
    params: CorneaParams
    rotate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0

    @property
    def moves(self) -> bool:
        """Whether the preset moves or scales the model surface."""
        return any(self.rotate) or any(self.translate) or self.scale != 1.0


def _read_presets() -> dict[str, Preset]:
    """The presets of ``resources/presets.json``."""
    text = resources.files("resources").joinpath("presets.json").read_text(encoding="utf-8")
    doc = json.loads(text)
    out = {}
    for name, entry in doc["presets"].items():
        rotate = tuple(float(v) for v in entry.get("rotate", (0.0, 0.0, 0.0)))
        translate = tuple(float(v) for v in entry.get("translate", (0.0, 0.0, 0.0)))
        out[name] = Preset(name, entry["description"], CorneaParams(**entry.get("params", {})),
                           rotate, translate, float(entry.get("scale", 1.0)))  # type: ignore[arg-type]
    return out


#: Every preset of ``resources/presets.json``, by name: the paper's test A (§3), the
#: three stages of Fig. 5, and Fig. 6's moved (B) and scaled (C) test A.
PRESET_INFO: dict[str, Preset] = _read_presets()

#: The model parameters of the presets that do not move or scale the surface.
PRESETS: dict[str, CorneaParams] = {name: p.params for name, p in PRESET_INFO.items()
                                    if not p.moves}


@dataclass(frozen=True)
class ModelGeometry:
    """The model and its derivatives at a set of points, each array of shape (n,).

    Attributes
    ----------
    z : elevation, Eq. (8), mm.
    zx, zy : first derivatives (dimensionless).
    zxx, zxy, zyy : second derivatives, mm⁻¹.
    thickness : Eq. (9), mm.
    """

    z: np.ndarray
    zx: np.ndarray
    zy: np.ndarray
    zxx: np.ndarray
    zxy: np.ndarray
    zyy: np.ndarray
    thickness: np.ndarray


def _bump(p: CorneaParams, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    dx = x - p.x0
    dy = y - p.y0
    sx2 = p.sigma_x**2
    sy2 = p.sigma_y**2
    g = p.h0 * np.exp(-(dx**2) / (2 * sx2) - dy**2 / (2 * sy2))
    gx = -g * dx / sx2
    gy = -g * dy / sy2
    gxx = g * (dx**2 / sx2**2 - 1.0 / sx2)
    gyy = g * (dy**2 / sy2**2 - 1.0 / sy2)
    gxy = g * dx * dy / (sx2 * sy2)
    return g, gx, gy, gxx, gxy, gyy


def evaluate(p: CorneaParams, x: np.ndarray, y: np.ndarray) -> ModelGeometry:
    """Evaluate Eq. (8), Eq. (9) and the exact derivatives of Eq. (8).

    With ``p.bump_sign = −1`` the bump is subtracted from the sag (the protruding form).

    Parameters
    ----------
    p : CorneaParams
        Model parameters.
    x, y : ndarray, shape (n,)
        Cartesian positions in mm, inside the aperture.

    Returns
    -------
    ModelGeometry
        Elevation, its derivatives and thickness at the points.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    a = (1.0 + p.qx) / p.rx**2
    b = (1.0 + p.qy) / p.ry**2
    s = x**2 / p.rx + y**2 / p.ry
    sx = 2 * x / p.rx
    sy = 2 * y / p.ry
    sxx = 2 / p.rx
    syy = 2 / p.ry
    d = 1.0 - a * x**2 - b * y**2
    if np.any(d <= 0):
        raise ValueError("the conic's square root is negative at some of the points")
    q = np.sqrt(d)
    dx_, dy_ = -2 * a * x, -2 * b * y
    qx = dx_ / (2 * q)
    qy = dy_ / (2 * q)
    qxx = -2 * a / (2 * q) - dx_**2 / (4 * q**3)
    qyy = -2 * b / (2 * q) - dy_**2 / (4 * q**3)
    qxy = -dx_ * dy_ / (4 * q**3)
    w = 1.0 + q
    u = 1.0 / w
    ux = -qx / w**2
    uy = -qy / w**2
    uxx = -qxx / w**2 + 2 * qx**2 / w**3
    uyy = -qyy / w**2 + 2 * qy**2 / w**3
    uxy = -qxy / w**2 + 2 * qx * qy / w**3
    g, gx, gy, gxx, gxy, gyy = _bump(p, x, y)
    thickness = p.base_thickness - g
    sign = p.bump_sign
    g, gx, gy, gxx, gxy, gyy = (sign * a_ for a_ in (g, gx, gy, gxx, gxy, gyy))
    z = p.piston + s * u + g
    zx = sx * u + s * ux + gx
    zy = sy * u + s * uy + gy
    zxx = sxx * u + 2 * sx * ux + s * uxx + gxx
    zyy = syy * u + 2 * sy * uy + s * uyy + gyy
    zxy = sx * uy + sy * ux + s * uxy + gxy
    return ModelGeometry(z, zx, zy, zxx, zxy, zyy, thickness)


def exact_curvature(geom: ModelGeometry) -> dict[str, np.ndarray]:
    """Exact curvatures of the graph ``z(x, y)`` with the normal towards +z.

    Parameters
    ----------
    geom : ModelGeometry
        Derivatives from :func:`evaluate`.

    Returns
    -------
    dict
        ``gaussian`` (mm⁻²), ``mean``, ``k1`` (≥ ``k2``) and ``k2`` (mm⁻¹), each (n,).

    Notes
    -----
    With ``W = 1 + z_x² + z_y²`` (the determinant of the first fundamental form,
    written correctly: the paper prints ``(1 + z_x)²`` for ``g11``),
    ``K = (z_xx z_yy − z_xy²) / W²`` and
    ``H = ((1 + z_y²) z_xx − 2 z_x z_y z_xy + (1 + z_x²) z_yy) / (2 W^{3/2})``.
    """
    zx, zy, zxx, zxy, zyy = geom.zx, geom.zy, geom.zxx, geom.zxy, geom.zyy
    w = 1.0 + zx**2 + zy**2
    k = (zxx * zyy - zxy**2) / w**2
    h = ((1 + zy**2) * zxx - 2 * zx * zy * zxy + (1 + zx**2) * zyy) / (2 * w**1.5)
    disc = np.sqrt(np.maximum(h**2 - k, 0.0))
    return {"gaussian": k, "mean": h, "k1": h + disc, "k2": h - disc}
