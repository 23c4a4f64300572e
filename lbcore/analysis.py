"""One entry point from parameters to a full Laplace–Beltrami analysis.

``Settings`` (frozen) describes a surface and how to analyse it; each stage of
the data flow is a pure function of its inputs::

    settings ─> build_surface ─> estimate (curvature) ─> assemble (C, B)
             ─> solve_eigenbasis ─> Analysis.reconstruction(k), spectra, shape-DNA

``analyze`` runs them all; the viewer runs the stages one by one (and reruns
only what changed) and the CLI calls ``analyze``.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from .curvature import DEFAULT_METHOD, CurvatureEstimate, estimate_curvature, relative_rms
from .eigen import DEFAULT_SOLVER, Eigenbasis, solve_eigenbasis
from .io import read_surface
from .io.writers import atomic_path, check_out_path, write_mesh
from .model import PRESETS, CorneaParams
from .operators import Operators, assemble
from .readouts import MAP_FIELDS, maps_for
from .reconstruction import Reconstruction, prepare
from .spectral import DNA_BANDWIDTH, dna_distance, project, reconstruct, shape_dna
from .surface import Surface, awgn_sigma, euler_rotation, model_surface, moved, scaled

__all__ = [
    "Settings",
    "InputSpec",
    "Analysis",
    "FIELDS",
    "PAPER_FIELDS",
    "build_surface",
    "analyze",
    "field_shape_dna",
    "field_values",
    "load_npz",
    "ERROR_RADIUS",
]

log = logging.getLogger(__name__)

#: Scalar fields with a spectrum: short name -> per-vertex array name. The clinical
#: maps of :mod:`lbcore.readouts` (dioptres, µm) are fields like the others.
FIELDS: dict[str, str] = {
    "gaussian": "gaussian_curvature",
    "mean": "mean_curvature",
    "thickness": "thickness",
    **{name: name for name in MAP_FIELDS},
}

#: The fields of the paper's figures and tables (§3).
PAPER_FIELDS: tuple[str, ...] = ("gaussian", "mean", "thickness")

#: Curvature errors are measured over vertices with r below this, mm (the paper's rim is noisy).
ERROR_RADIUS = 4.5


@dataclass(frozen=True)
class InputSpec:
    """A surface file to analyse instead of the model.

    Attributes
    ----------
    path : str
        The file (for a Pentacam set, any of its files).
    format : str
        ``auto`` or a reader's name (:data:`lbcore.io.FORMATS`).
    units : {"mm", "um"}
        Unit of the elevation (grids, points) or of every coordinate (meshes).
    aperture : float or None
        Radius analysed, mm; default the largest centred disc where the data are complete.
    centre : tuple of float or None
        Centre of the aperture, mm; default the apex.
    missing : tuple of float
        Markers of missing points besides empty cells and NaN; empty for the reader's default.
    """

    path: str
    format: str = "auto"
    units: str = "mm"
    aperture: float | None = None
    centre: tuple[float, float] | None = None
    missing: tuple[float, ...] = ()

    def read(self, grid: int) -> Surface:
        """The surface, resampled on a lattice of ``grid`` steps across the radius."""
        return read_surface(self.path, self.format, units=self.units,
                            missing=self.missing or None, aperture=self.aperture,
                            centre=self.centre, grid=grid)


@dataclass(frozen=True)
class Settings:
    """Everything that defines one analysis.

    Attributes
    ----------
    params : CorneaParams
        Model parameters (default: the paper's test A).
    grid : int
        Lattice steps across the radius; 40, 80, 120 give 5,025, 20,081 and 45,225 vertices.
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
    input : InputSpec or None
        A surface file to read instead of the model (``params`` are then unused); noise,
        motion and scaling apply to it as to the model.
    """

    params: CorneaParams = field(default_factory=lambda: PRESETS["A"])
    grid: int = 80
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
    input: InputSpec | None = None

    def with_changes(self, **changes: object) -> Settings:
        """A copy with some fields replaced."""
        return replace(self, **changes)


def build_surface(settings: Settings) -> Surface:
    """The surface (the model, or the file of ``settings.input``) with its noise and motion.

    Noise first (on the elevation), then the rigid motion, then the scaling.
    """
    if settings.input is None:
        surf = model_surface(settings.params, settings.grid, settings.snr_db, settings.seed,
                             settings.snr_mode)
    else:
        surf = settings.input.read(settings.grid)
        if settings.snr_db is not None:
            z = surf.vertices[:, 2]
            sigma = awgn_sigma(z, settings.snr_db, settings.snr_mode)
            noisy = surf.vertices.copy()
            noisy[:, 2] = z + np.random.default_rng(settings.seed).normal(0.0, sigma, z.shape)
            surf = replace(surf, vertices=noisy)
    if any(settings.rotate) or any(settings.translate):
        surf = moved(surf, euler_rotation(*settings.rotate), np.asarray(settings.translate))
    if settings.scale != 1.0:
        surf = scaled(surf, settings.scale)
    return surf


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

    @cached_property
    def _reconstructions(self) -> dict[tuple[str, str, str], Reconstruction]:
        return {}

    def reconstructor(self, basis: str = "neumann", target: str = "coordinates",
                      base: str = "sphere") -> Reconstruction:
        """The surface ready to be rebuilt with a basis and target (:mod:`lbcore.reconstruction`).

        As many modes as this analysis has; the eigenbasis is reused where the basis's
        boundary condition is the analysis's own, else the other one is solved (once,
        then kept).

        Raises
        ------
        ValueError
            For an unknown basis, target or base shape.
        """
        key = (basis, target, base)
        if key not in self._reconstructions:
            same = self.operators.boundary == ("neumann" if basis == "neumann" else "dirichlet")
            solver = self.settings.solver if self.settings else DEFAULT_SOLVER
            seed = self.settings.seed if self.settings else 0
            self._reconstructions[key] = prepare(
                self.surface.vertices, self.surface.faces, basis, target, self.eigenbasis.k,
                base=base, solver=solver, seed=seed, operators=self.operators if same else None,
                eigenbasis=self.eigenbasis if same else None)
        return self._reconstructions[key]

    def reconstruction(self, k: int, basis: str | None = None,
                       target: str = "coordinates", base: str = "sphere") -> np.ndarray:
        """Vertex positions rebuilt from the first ``k`` modes, shape (n, 3), mm.

        By default the paper's: the coordinates expanded in the analysis's own modes (a
        matrix product on the eigenbasis, no eigensolve). Other bases and targets (one of
        :data:`lbcore.reconstruction.BASES` and ``TARGETS``): see :meth:`reconstructor`.
        """
        if target == "coordinates" and basis in (None, self.operators.boundary):
            return reconstruct(self.eigenbasis.vectors, self._coordinate_coefficients, k)
        return self.reconstructor(basis or self.operators.boundary, target,
                                  base).positions(k)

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

    def point_data(self, k: int | None = None) -> dict[str, np.ndarray]:
        """Every per-vertex field, for the mesh writers.

        Parameters
        ----------
        k : int, optional
            Modes of the reconstruction (default all).

        Returns
        -------
        dict of str to ndarray
            ``gaussian_curvature`` (mm⁻²), ``mean_curvature``, ``k1``, ``k2`` (mm⁻¹), the
            surface's fields (``thickness``, ``elevation``, exact values …, mm),
            ``mass`` (mm²), ``reconstruction`` (n, 3) with ``k`` modes and
            ``reconstruction_error`` (its distance to the vertex, mm).
        """
        kk = self.eigenbasis.k if k is None else int(k)
        recon = self.reconstruction(kk)
        out = {
            "gaussian_curvature": self.curvature.gaussian,
            "mean_curvature": self.curvature.mean,
            "k1": self.curvature.k1,
            "k2": self.curvature.k2,
            **self.surface.fields,
            "mass": self.mass,
            "reconstruction": recon,
            "reconstruction_error": np.linalg.norm(recon - self.surface.vertices, axis=1),
        }
        return out

    def save(self, path: str | Path, k: int | None = None) -> Path:
        """Write the result, the format by the file's extension, atomically.

        ``.npz`` is :meth:`to_npz`; ``.vtp``, ``.vtk``, ``.ply`` and ``.csv`` hold
        :meth:`point_data`.

        Raises
        ------
        ValueError
            For a directory, an unknown extension or an unwritable folder.
        """
        p = check_out_path(path)
        if p.suffix.lower() == ".npz":
            self.to_npz(p)
            return p
        return write_mesh(p, self.surface.vertices, self.surface.faces, self.point_data(k))

    def to_npz(self, path: str | Path) -> None:
        """Write the arrays of the CLI's ``--out`` contract to an ``.npz`` file (atomically).

        A surface read from a file adds ``meta_json``, its metadata as a JSON string.
        """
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
        if self.surface.meta:
            arrays["meta_json"] = np.array(json.dumps(self.surface.meta))
        target = Path(path)
        if target.suffix.lower() != ".npz":
            target = target.with_name(target.name + ".npz")  # as numpy.savez names it
        with atomic_path(target) as tmp, tmp.open("wb") as fh:
            np.savez(fh, **arrays)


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
                "gaussian_curvature", "mean_curvature")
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
    meta = None
    if "meta_json" in arrays:
        try:
            meta = json.loads(str(arrays.pop("meta_json")))
        except ValueError:
            raise ValueError(f"{path}: its meta_json is not JSON") from None
    extra = {k: v for k, v in arrays.items() if k not in required}
    surf = Surface(arrays["vertices"], arrays["faces"], extra, meta=meta)
    k_, h_ = arrays["gaussian_curvature"], arrays["mean_curvature"]
    disc = np.sqrt(np.maximum(h_**2 - k_, 0))
    curv = CurvatureEstimate(k_, h_, h_ + disc, h_ - disc, "loaded")
    ops = Operators(None, arrays["mass"], np.arange(n))  # type: ignore[arg-type]
    eig = Eigenbasis(arrays["eigenvalues"], vecs, "loaded", float("nan"))
    return Analysis(None, surf, curv, ops, eig)
