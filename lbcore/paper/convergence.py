"""Convergence of the FEM spectrum to the analytic spectra, density by density.

The table of the README: on a spherical cap (the model with ``Rx = Ry = 7.8 mm``,
``Qx = Qy = 0``, no bump) or the flat disc, each of the paper's densities gives
the mesh's area error, its smallest angle, the RMS relative error of the first
eigenvalues against :mod:`lbcore.analytic`, and the order ``p`` observed between
consecutive densities, ``e ∝ hᵖ``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..analytic import cap_eigenvalues, disc_eigenvalues
from ..eigen import DEFAULT_SOLVER, solve_eigenbasis
from ..mesh import DEFAULT_RIM, RIMS, disk_mesh, mesh_quality
from ..model import CorneaParams
from ..operators import BOUNDARY_CONDITIONS, assemble
from ..surface import model_surface

__all__ = [
    "SURFACES",
    "CAP_RADIUS",
    "ConvergenceRow",
    "reference_mesh",
    "exact_area",
    "exact_spectrum",
    "relative_errors",
    "convergence_table",
    "format_markdown",
    "as_dicts",
]

log = logging.getLogger(__name__)

SURFACES = ("cap", "disc")

#: Sphere radius of the cap, mm (the issue's new-user test: the model's Rx = Ry = 7.8).
CAP_RADIUS = 7.8

#: The aperture of both surfaces, mm.
APERTURE = 5.0


@dataclass(frozen=True)
class ConvergenceRow:
    """One density of the table.

    Attributes
    ----------
    surface, boundary, rim : str
    grid : int
        Lattice steps across the radius.
    n_vertices : int
    area_error_pct : float
        ``100 (A_mesh / A_exact − 1)``.
    min_angle_deg : float
        Smallest triangle angle.
    rms_rel_error : float
        RMS of ``(λ_h − λ) / λ`` over the first ``modes`` eigenvalues (the Neumann
        ``λ = 0`` left out).
    max_rel_error : float
        Largest ``|λ_h − λ| / λ`` of those.
    order : float or None
        ``log(e_prev / e) / log(h_prev / h)`` against the previous row (``None``
        on the first).
    """

    surface: str
    boundary: str
    rim: str
    grid: int
    n_vertices: int
    area_error_pct: float
    min_angle_deg: float
    rms_rel_error: float
    max_rel_error: float
    order: float | None


def _check(surface: str, boundary: str, rim: str) -> None:
    if surface not in SURFACES:
        raise ValueError(f"surface must be one of {', '.join(SURFACES)}, got {surface!r}")
    if boundary not in BOUNDARY_CONDITIONS:
        raise ValueError(
            f"boundary must be one of {', '.join(BOUNDARY_CONDITIONS)}, got {boundary!r}"
        )
    if rim not in RIMS:
        raise ValueError(f"rim must be one of {', '.join(RIMS)}, got {rim!r}")


def reference_mesh(surface: str, grid: int,
                   rim: str = DEFAULT_RIM) -> tuple[np.ndarray, np.ndarray]:
    """The mesh of the cap (through the cornea model) or of the flat disc.

    Parameters
    ----------
    surface : {"cap", "disc"}
    grid : int
        Lattice steps across the radius.
    rim : {"circle", "lattice"}

    Returns
    -------
    vertices : ndarray, shape (n, 3)
        mm.
    faces : ndarray, shape (f, 3), int64
    """
    _check(surface, "neumann", rim)
    if surface == "cap":
        params = CorneaParams(rx=CAP_RADIUS, ry=CAP_RADIUS, qx=0.0, qy=0.0, h0=0.0,
                              aperture=APERTURE)
        s = model_surface(params, grid, rim=rim)
        return s.vertices, s.faces
    xy, faces = disk_mesh(grid, APERTURE, rim)
    return np.column_stack([xy, np.zeros(len(xy))]), faces


def exact_area(surface: str) -> float:
    """Area of the cap (``2π Rs² (1 − cos θ0)``) or of the disc (``π R²``), mm²."""
    _check(surface, "neumann", DEFAULT_RIM)
    if surface == "disc":
        return math.pi * APERTURE**2
    theta0 = math.asin(APERTURE / CAP_RADIUS)
    return 2.0 * math.pi * CAP_RADIUS**2 * (1.0 - math.cos(theta0))


def exact_spectrum(surface: str, boundary: str, modes: int) -> np.ndarray:
    """The first ``modes`` analytic eigenvalues, shape (modes,), mm⁻²."""
    _check(surface, boundary, DEFAULT_RIM)
    if surface == "cap":
        return cap_eigenvalues(CAP_RADIUS, modes, boundary, APERTURE)
    return disc_eigenvalues(APERTURE, modes, boundary)


def relative_errors(computed: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """``(λ_h − λ) / λ`` of the eigenvalues with ``λ > 0``, shape (m,).

    Raises
    ------
    ValueError
        If the two spectra differ in length.
    """
    computed = np.asarray(computed, dtype=float)
    exact = np.asarray(exact, dtype=float)
    if computed.shape != exact.shape:
        raise ValueError(f"spectra of {computed.shape} and {exact.shape} eigenvalues differ")
    keep = exact > 0
    return (computed[keep] - exact[keep]) / exact[keep]


def convergence_table(surface: str = "cap", boundary: str = "neumann", modes: int = 40,
                      rim: str = DEFAULT_RIM, grids: Sequence[int] = (40, 80, 120),
                      solver: str = DEFAULT_SOLVER) -> list[ConvergenceRow]:
    """Mesh quality and eigenvalue errors at each density, with the observed order.

    Parameters
    ----------
    surface : {"cap", "disc"}
    boundary : {"neumann", "dirichlet"}
    modes : int
        How many eigenvalues from the bottom (the Neumann 0 counts as one).
    rim : {"circle", "lattice"}
    grids : sequence of int
        Lattice steps across the radius, ascending (the paper's by default).
    solver : str
        Eigensolver (:func:`lbcore.eigen.solve_eigenbasis`).

    Returns
    -------
    list of ConvergenceRow
        One per grid, in order.

    Raises
    ------
    ValueError
        For an unknown surface, boundary, rim, or too few or too many modes.
    """
    _check(surface, boundary, rim)
    if not isinstance(modes, (int, np.integer)) or modes < 2:
        raise ValueError(f"modes must be an integer >= 2, got {modes!r}")
    exact = exact_spectrum(surface, boundary, int(modes))
    area = exact_area(surface)
    rows: list[ConvergenceRow] = []
    for grid in grids:
        vertices, faces = reference_mesh(surface, int(grid), rim)
        ops = assemble(vertices, faces, boundary)
        if modes >= len(ops.free):
            raise ValueError(f"modes must be below the {len(ops.free)} free vertices "
                             f"of the grid-{grid} mesh, got {modes}")
        basis = solve_eigenbasis(ops, int(modes), solver)
        err = relative_errors(basis.values, exact)
        rms = float(np.sqrt(np.mean(err**2)))
        order = None
        if rows:
            prev = rows[-1]
            order = math.log(prev.rms_rel_error / rms) / math.log(grid / prev.grid)
        rows.append(ConvergenceRow(
            surface=surface, boundary=boundary, rim=rim, grid=int(grid),
            n_vertices=len(vertices), area_error_pct=100.0 * (ops.area / area - 1.0),
            min_angle_deg=mesh_quality(vertices, faces)["min_angle_deg"],
            rms_rel_error=rms, max_rel_error=float(np.abs(err).max()), order=order,
        ))
        log.info("%s %s %s grid %d: rms %.3g", surface, boundary, rim, grid, rms)
    return rows


def format_markdown(rows: Sequence[ConvergenceRow]) -> str:
    """The rows as a Markdown table."""
    lines = [
        "| surface | boundary | rim | vertices | area error % | min angle ° "
        "| RMS rel. error | max rel. error | order |",
        "|---|---|---|--:|--:|--:|--:|--:|--:|",
    ]
    for r in rows:
        order = "–" if r.order is None else f"{r.order:.2f}"
        lines.append(
            f"| {r.surface} | {r.boundary} | {r.rim} | {r.n_vertices:,} "
            f"| {r.area_error_pct:+.4f} | {r.min_angle_deg:.1f} | {r.rms_rel_error:.2e} "
            f"| {r.max_rel_error:.2e} | {order} |"
        )
    return "\n".join(lines)


def as_dicts(rows: Sequence[ConvergenceRow]) -> list[dict]:
    """The rows as plain dictionaries (for JSON)."""
    return [asdict(r) for r in rows]
