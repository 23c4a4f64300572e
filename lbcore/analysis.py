"""One entry point from parameters to a full Laplace–Beltrami analysis.

``Settings`` (frozen) describes a surface and how to analyse it; each stage of
the data flow is a pure function of its inputs::

    settings ─> build_surface ─> estimate (curvature) ─> assemble (C, B)
             ─> solve_eigenbasis ─> Analysis.reconstruction(k), spectra, shape-DNA

``analyze`` runs them all; the viewer runs the stages one by one (and reruns
only what changed) and the CLI calls ``analyze``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from .curvature import DEFAULT_METHOD, CurvatureEstimate, estimate_curvature, relative_rms
from .eigen import DEFAULT_SOLVER, Eigenbasis, solve_eigenbasis
from .mesh import DEFAULT_RIM
from .model import PRESETS, CorneaParams
from .operators import Operators, assemble
from .spectral import DNA_BANDWIDTH, dna_distance, project, reconstruct, shape_dna
from .surface import Surface, euler_rotation, model_surface, moved, scaled

__all__ = [
    "Settings",
    "Analysis",
    "FIELDS",
    "build_surface",
    "analyze",
    "field_shape_dna",
    "field_values",
    "load_npz",
    "ERROR_RADIUS",
]

log = logging.getLogger(__name__)

#: Scalar fields with a spectrum: short name -> per-vertex array name.
FIELDS: dict[str, str] = {
    "gaussian": "gaussian_curvature",
    "mean": "mean_curvature",
    "thickness": "thickness",
}

#: Curvature errors are measured over vertices with r below this, mm (the paper's rim is noisy).
ERROR_RADIUS = 4.5


@dataclass(frozen=True)
class Settings:
    """Everything that defines one analysis.

    Attributes
    ----------
    params : CorneaParams
        Model parameters (default: the paper's test A).
    grid : int
        Lattice steps across the radius; 40, 80, 120 give 5,025, 20,081 and 45,225 vertices.
    rim : {"circle", "lattice"}
        Rim of the mesh: boundary vertices on the aperture's circle (default) or
        the lattice's staircase (:func:`lbcore.mesh.disk_mesh`).
    snr_db : float or None
        awgn noise level, dB; ``None`` for none.
    snr_mode : {"default", "measured"}
    seed : int
        Noise seed (the eigensolver's start vector is seeded with it too).
    rotate : tuple of float
        Euler angles about x, y, z in degrees, applied after the noise.
    translate : tuple of float
        mm.
    scale : float
        Uniform scale factor, applied after the rotation.
    k : int
        Number of eigenpairs.
    curvature : str
        Estimator name (``jet``, ``edge``, ``igl``).
    curvature_options : tuple of (str, float)
        Options for the estimator, e.g. ``(("rings", 4),)``.
    boundary : {"neumann", "dirichlet"}
    solver : str
        Eigensolver name.
    """

    params: CorneaParams = field(default_factory=lambda: PRESETS["A"])
    grid: int = 80
    rim: str = DEFAULT_RIM
    snr_db: float | None = None
    snr_mode: str = "default"
    seed: int = 0
    rotate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    k: int = 100
    curvature: str = DEFAULT_METHOD
    curvature_options: tuple[tuple[str, float], ...] = ()
    boundary: str = "neumann"
    solver: str = DEFAULT_SOLVER

    def with_changes(self, **changes: object) -> Settings:
        """A copy with some fields replaced."""
        return replace(self, **changes)


def build_surface(settings: Settings) -> Surface:
    """The model surface with noise, then the rigid motion, then the scaling."""
    surf = model_surface(settings.params, settings.grid, settings.snr_db, settings.seed,
                         settings.snr_mode, settings.rim)
    if any(settings.rotate) or any(settings.translate):
        surf = moved(surf, euler_rotation(*settings.rotate), np.asarray(settings.translate))
    if settings.scale != 1.0:
        surf = scaled(surf, settings.scale)
    return surf


def field_values(surface: Surface, curvature: CurvatureEstimate, name: str) -> np.ndarray:
    """A per-vertex field, shape (n,), by short (``gaussian``) or full name.

    Curvature comes from the estimate, anything else from the surface's fields.

    Raises
    ------
    ValueError
        For an unknown name.
    """
    full = FIELDS.get(name, name)
    if full == "gaussian_curvature":
        return curvature.gaussian
    if full == "mean_curvature":
        return curvature.mean
    if full in surface.fields:
        return surface.fields[full]
    raise ValueError(f"unknown field {name!r}; allowed: {', '.join(FIELDS)}")


def field_shape_dna(
    eigenbasis: Eigenbasis,
    mass: np.ndarray,
    values: np.ndarray,
    n: int | None = None,
    bandwidth: float = DNA_BANDWIDTH,
) -> np.ndarray:
    """Shape-DNA of a per-vertex field, shape (n,); see :func:`lbcore.spectral.shape_dna`."""
    coef = project(eigenbasis.vectors, mass, np.asarray(values, dtype=float))
    return shape_dna(eigenbasis.values, coef, n, bandwidth)


@dataclass
class Analysis:
    """A surface with its curvature, operators and eigenbasis.

    Attributes
    ----------
    settings : Settings or None
        What made it (``None`` when loaded from a file).
    surface : Surface
    curvature : CurvatureEstimate
    operators : Operators
    eigenbasis : Eigenbasis
    timings : dict of str to float
        Seconds per stage: ``mesh``, ``curvature``, ``operators``, ``eigensolve``, ``total``.
    """

    settings: Settings | None
    surface: Surface
    curvature: CurvatureEstimate
    operators: Operators
    eigenbasis: Eigenbasis
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def mass(self) -> np.ndarray:
        """Lumped vertex areas, shape (n,), mm²."""
        return self.operators.mass

    def field(self, name: str) -> np.ndarray:
        """A per-vertex field by short (``gaussian``) or full (``gaussian_curvature``) name.

        Raises
        ------
        ValueError
            For an unknown name.
        """
        return field_values(self.surface, self.curvature, name)

    @cached_property
    def _coordinate_coefficients(self) -> np.ndarray:
        return project(self.eigenbasis.vectors, self.mass, self.surface.vertices)

    def reconstruction(self, k: int) -> np.ndarray:
        """Vertex positions rebuilt from the first ``k`` modes, shape (n, 3), mm.

        Reuses the eigenbasis (a matrix product, no eigensolve).
        """
        return reconstruct(self.eigenbasis.vectors, self._coordinate_coefficients, k)

    def spectrum(self, name: str) -> np.ndarray:
        """The field's spectrum ``Φᵀ B f``, shape (k,); index 0 is φ0's coefficient."""
        return project(self.eigenbasis.vectors, self.mass, self.field(name))

    def shape_dna(self, name: str, n: int | None = None) -> np.ndarray:
        """The field's shape-DNA, shape (n,)."""
        return shape_dna(self.eigenbasis.values, self.spectrum(name), n)

    def distance(self, other: Analysis, name: str, n: int | None = None) -> float:
        """Shape-DNA distance (Eq. 10) to another analysis for one field.

        By default over the entries both spectra support.
        """
        a = self.shape_dna(name)
        b = other.shape_dna(name)
        m = min(len(a), len(b)) if n is None else n
        if m > min(len(a), len(b)):
            raise ValueError(f"n must be at most {min(len(a), len(b))} for these spectra, got {n}")
        return dna_distance(a[:m], b[:m])

    def curvature_error(self, r_max: float = ERROR_RADIUS) -> dict[str, float] | None:
        """Relative RMS error of K and H against the exact model values for r < r_max.

        ``None`` for surfaces without exact curvature.
        """
        f = self.surface.fields
        if "gaussian_curvature_exact" not in f:
            return None
        mask = self.surface.radius_mask(r_max)
        return {
            "gaussian_rel_rms": relative_rms(self.curvature.gaussian,
                                             f["gaussian_curvature_exact"], mask),
            "mean_rel_rms": relative_rms(self.curvature.mean, f["mean_curvature_exact"], mask),
        }

    def to_npz(self, path: str | Path) -> None:
        """Write the arrays of the CLI's ``--out`` contract to an ``.npz`` file."""
        arrays = {
            "vertices": self.surface.vertices,
            "faces": self.surface.faces,
            "mass": self.mass,
            "eigenvalues": self.eigenbasis.values,
            "eigenvectors": self.eigenbasis.vectors,
            "gaussian_curvature": self.curvature.gaussian,
            "mean_curvature": self.curvature.mean,
        }
        for key, values in self.surface.fields.items():
            arrays[key] = values
        np.savez(path, **arrays)


def analyze(settings: Settings | None = None, **changes: object) -> Analysis:
    """Run the whole pipeline.

    Parameters
    ----------
    settings : Settings, optional
        Defaults to ``Settings()`` (test A, 20,081 vertices, no noise, k = 100).
    **changes
        Fields of :class:`Settings` to override.

    Returns
    -------
    Analysis

    Raises
    ------
    ValueError
        For any invalid setting, with a message naming it.
    """
    s = settings or Settings()
    if changes:
        s = replace(s, **changes)
    t0 = time.perf_counter()
    surf = build_surface(s)
    if not isinstance(s.k, (int, np.integer)) or not 1 <= s.k < surf.n_vertices:
        raise ValueError(
            f"k must be an integer from 1 to {surf.n_vertices - 1} "
            f"(fewer than the {surf.n_vertices} vertices), got {s.k!r}"
        )
    t1 = time.perf_counter()
    curv = estimate_curvature(surf.vertices, surf.faces, s.curvature, **dict(s.curvature_options))
    t2 = time.perf_counter()
    ops = assemble(surf.vertices, surf.faces, s.boundary)
    t3 = time.perf_counter()
    eig = solve_eigenbasis(ops, s.k, s.solver, seed=s.seed)
    t4 = time.perf_counter()
    timings = {"mesh": t1 - t0, "curvature": t2 - t1, "operators": t3 - t2,
               "eigensolve": t4 - t3, "total": t4 - t0}
    log.info("analysis of %d vertices, k=%d in %.2f s", surf.n_vertices, s.k, timings["total"])
    return Analysis(s, surf, curv, ops, eig, timings)


def load_npz(path: str | Path) -> Analysis:
    """Read an ``.npz`` written by :meth:`Analysis.to_npz` back into an ``Analysis``.

    Raises
    ------
    ValueError
        If the file is unreadable or lacks the arrays of the contract.
    """
    required = ("vertices", "faces", "mass", "eigenvalues", "eigenvectors",
                "gaussian_curvature", "mean_curvature", "thickness")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise ValueError(f"cannot read {path}: no such file") from None
    except Exception:  # noqa: BLE001 - any other failure to read is the same user error
        raise ValueError(f"cannot read {path}: not an .npz file written by lbcore") from None
    missing = [key for key in required if key not in arrays]
    if missing:
        raise ValueError(f"{path} is not an lbcore .npz: missing {', '.join(missing)}")
    n = arrays["vertices"].shape[0]
    vecs = arrays["eigenvectors"]
    if vecs.ndim != 2 or vecs.shape[0] != n or arrays["eigenvalues"].shape != (vecs.shape[1],):
        raise ValueError(f"{path}: eigenvectors and eigenvalues do not match the mesh")
    extra = {k: v for k, v in arrays.items() if k not in required[:7]}
    surf = Surface(arrays["vertices"], arrays["faces"], extra)
    k_, h_ = arrays["gaussian_curvature"], arrays["mean_curvature"]
    disc = np.sqrt(np.maximum(h_**2 - k_, 0))
    curv = CurvatureEstimate(k_, h_, h_ + disc, h_ - disc, "loaded")
    ops = Operators(None, arrays["mass"], np.arange(n))  # type: ignore[arg-type]
    eig = Eigenbasis(arrays["eigenvalues"], vecs, "loaded", float("nan"))
    return Analysis(None, surf, curv, ops, eig)
