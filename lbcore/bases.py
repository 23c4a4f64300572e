"""Zernike beside Laplace–Beltrami: reconstruction errors at the same number of coefficients.

For each target field ``f`` on a surface and each count ``n = 1 … N``:

- **Zernike**: the area-weighted least-squares fit of ``f`` with the terms
  ``j = 0 … n − 1`` (OSA/ANSI order) over the pupil — the disc of the surface's x–y
  positions, centred at the origin, of radius the farthest vertex;
- **LB**: the B-orthogonal projection on the first ``n`` eigenvectors
  (``φ0 … φ_{n−1}``, :func:`lbcore.spectral.project` / ``reconstruct``).

Both errors are area-weighted RMS (the lumped mass ``B``) over all vertices and
over the rim ring (the outer 0.5 mm: 4.5–5 mm on the model). Both bases are
optimal in the same norm (least squares in ``B``), so the comparison is fair:
Zernike is a fixed polynomial basis of the disc, LB the surface's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .analysis import Analysis
from .zernike import truncation_residuals

__all__ = ["TARGETS", "BasisComparison", "compare_bases", "target_values"]

#: Target fields and their units.
TARGETS: dict[str, str] = {
    "elevation": "µm",
    "bfs_elevation": "µm",
    "gaussian": "mm⁻²",
    "mean": "mm⁻¹",
    "axial_power": "D",
}

#: Width of the rim ring, mm.
RIM_WIDTH = 0.5


@dataclass(frozen=True)
class BasisComparison:
    """RMS reconstruction errors of Zernike and LB, each array of shape (N,) for n = 1 … N.

    Attributes
    ----------
    counts : ndarray, shape (N,)
    zernike, lb : dict of str to ndarray
        Overall RMS error per target, in the target's unit.
    zernike_rim, lb_rim : dict of str to ndarray
        The same over the rim ring.
    scale : dict of str to float
        RMS of each target about its area-weighted mean (what a constant leaves).
    pupil_radius : float
        mm.
    rim : tuple of float
        Inner and outer radius of the rim ring, mm.
    """

    counts: np.ndarray
    zernike: dict[str, np.ndarray]
    lb: dict[str, np.ndarray]
    zernike_rim: dict[str, np.ndarray]
    lb_rim: dict[str, np.ndarray]
    scale: dict[str, float]
    pupil_radius: float
    rim: tuple[float, float]

    def as_dict(self) -> dict:
        """JSON-ready: every array as a list."""
        def lists(d: dict[str, np.ndarray]) -> dict[str, list[float]]:
            return {k: [float(x) for x in v] for k, v in d.items()}

        return {
            "counts": [int(c) for c in self.counts],
            "units": {k: TARGETS[k] for k in self.zernike},
            "zernike_rms": lists(self.zernike),
            "lb_rms": lists(self.lb),
            "zernike_rim_rms": lists(self.zernike_rim),
            "lb_rim_rms": lists(self.lb_rim),
            "target_rms_about_mean": {k: float(v) for k, v in self.scale.items()},
            "pupil_radius_mm": self.pupil_radius,
            "rim_mm": list(self.rim),
        }


def target_values(analysis: Analysis, name: str) -> np.ndarray:
    """A target field, shape (n,): ``elevation`` is the z coordinate in µm, the rest fields.

    Raises
    ------
    ValueError
        For an unknown target.
    """
    if name not in TARGETS:
        raise ValueError(f"unknown target {name!r}; allowed: {', '.join(TARGETS)}")
    if name == "elevation":
        return 1000.0 * analysis.surface.vertices[:, 2]
    return np.asarray(analysis.field(name), dtype=float)


def _rms(residual: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("i,ij->j", w, residual**2) / w.sum())


def compare_bases(analysis: Analysis, n_max: int,
                  targets: tuple[str, ...] = tuple(TARGETS)) -> BasisComparison:
    """Reconstruction errors of both bases for ``n = 1 … n_max`` coefficients.

    Parameters
    ----------
    analysis : Analysis
        With at least ``n_max`` eigenpairs.
    n_max : int
        Largest count (≥ 1).
    targets : tuple of str
        Names from :data:`TARGETS`.

    Returns
    -------
    BasisComparison

    Raises
    ------
    ValueError
        If the eigenbasis has fewer than ``n_max`` modes, or for an unknown target.
    """
    k = analysis.eigenbasis.k
    if not 1 <= n_max <= k:
        raise ValueError(f"the number of coefficients must be from 1 to the {k} eigenpairs "
                         f"computed, got {n_max}")
    surf = analysis.surface
    xy = surf.xy if surf.xy is not None else surf.vertices[:, :2]
    r = np.hypot(xy[:, 0], xy[:, 1])
    pupil = float(r.max())
    rim = (pupil - RIM_WIDTH, pupil)
    ring = r >= rim[0]
    w = analysis.mass
    phi = analysis.eigenbasis.vectors[:, :n_max]
    out: dict[str, dict[str, np.ndarray]] = {"z": {}, "l": {}, "zr": {}, "lr": {}}
    scale: dict[str, float] = {}
    for name in targets:
        f = target_values(analysis, name)
        if not np.isfinite(f).all():
            raise ValueError(f"the target {name} has non-finite values")
        mean = np.average(f, weights=w)
        scale[name] = float(np.sqrt(np.average((f - mean) ** 2, weights=w)))
        zres = truncation_residuals(xy[:, 0], xy[:, 1], f, n_max, pupil, weights=w)
        coef = phi.T @ (w * f)
        lres = f[:, None] - np.cumsum(phi * coef[None, :], axis=1)
        out["z"][name] = _rms(zres, w)
        out["l"][name] = _rms(lres, w)
        out["zr"][name] = _rms(zres[ring], w[ring])
        out["lr"][name] = _rms(lres[ring], w[ring])
    return BasisComparison(np.arange(1, n_max + 1), out["z"], out["l"], out["zr"], out["lr"],
                           scale, pupil, rim)
