"""Spectral reconstruction of a surface with a choice of basis and of what is expanded.

The paper rebuilds the vertex coordinates from the first ``k`` Neumann
eigenvectors (Eq. 5) and leaves open (§6) why the rim comes out worse than the
interior. A low-pass Neumann series of a function whose normal derivative at the
rim is not zero (``x``, ``y``, and ``z`` of a dome) converges slowly there: every
mode has zero normal derivative, so the series must bend to match the slope at the
rim. Three bases and two targets answer it here:

Bases
    ``neumann``
        Eigenvectors of ``C φ = λ B φ`` with natural boundary conditions (the paper).
    ``dirichlet``
        Eigenvectors vanishing on the rim (``assemble(..., boundary="dirichlet")``):
        every reconstruction is zero on the rim, so only a field that is zero there
        is rebuilt well.
    ``boundary``
        Non-homogeneous Dirichlet: the discrete harmonic extension ``h`` of the
        field's rim values (``h_b = f_b``, ``C_ii h_i = −C_ib f_b`` with the
        cotangent stiffness ``C``), plus Dirichlet modes of the remainder
        ``f − h`` (zero on the rim). The rim values are kept exactly for every ``k``.

Targets
    ``coordinates``
        ``x, y, z`` of every vertex, each expanded (the paper's Fig. 3).
    ``residual``
        The elevation along ``z`` relative to a fitted base shape, weighted by vertex
        area: the best-fit sphere (:func:`lbcore.fit.fit_sphere`, radius free; base
        ``sphere``) or rotationally symmetric conic (:func:`lbcore.fit.fit_conic`,
        apical radius and asphericity free; base ``conic``), ``w = z − z_s(x, y)``.
        Only ``w`` is expanded; ``x, y`` stay the vertices' own (the surface is a
        height field over the base shape), and ``z = z_s(x, y) + ŵ_k``.

Errors (:func:`reconstruction_errors`) are RMS over all vertices, the interior
(parametric ``r ≤ 4.5`` mm) and the rim ring (``4.5 < r ≤ 5`` mm), in µm, of the
3-D position (``position``) or of ``z`` alone (``z``), as Fig. 3 of
:mod:`lbcore.paper.figures` measures them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .eigen import DEFAULT_SOLVER, Eigenbasis, solve_eigenbasis
from .fit import ConicFit, SphereFit, fit_conic, fit_sphere
from .mesh import boundary_vertices
from .operators import Operators, assemble
from .spectral import project

__all__ = [
    "BASES",
    "BASE_SHAPES",
    "TARGETS",
    "ERROR_KINDS",
    "INTERIOR_RADIUS",
    "RIM_RADIUS",
    "Reconstruction",
    "harmonic_extension",
    "prepare",
    "reconstruction_errors",
]

log = logging.getLogger(__name__)

BASES = ("neumann", "dirichlet", "boundary")
TARGETS = ("coordinates", "residual")
BASE_SHAPES = ("sphere", "conic")
ERROR_KINDS = ("position", "z")

#: The interior of the error masks is ``r ≤ INTERIOR_RADIUS`` mm, the rim ring up to ``RIM_RADIUS``.
INTERIOR_RADIUS = 4.5
RIM_RADIUS = 5.0

#: Which boundary condition each basis's modes obey.
_MODES = {"neumann": "neumann", "dirichlet": "dirichlet", "boundary": "dirichlet"}


def harmonic_extension(stiffness: sp.spmatrix, boundary: np.ndarray,
                       values: np.ndarray) -> np.ndarray:
    """The discrete harmonic function with given values on the boundary vertices.

    Solves ``C_ii u_i = −C_ib g_b`` for the interior values, ``u_b = g_b``.

    Parameters
    ----------
    stiffness : scipy.sparse matrix, shape (n, n)
        The cotangent stiffness ``C`` (:func:`lbcore.operators.assemble`).
    boundary : ndarray, shape (n_b,), int
        Boundary vertex indices (at least one).
    values : ndarray, shape (n,) or (n, c)
        A field; only its boundary rows are read (units of the field).

    Returns
    -------
    ndarray, shape like ``values``
        Equal to ``values`` on the boundary, discrete-harmonic inside.

    Raises
    ------
    ValueError
        With no boundary vertex or mismatched shapes.
    """
    f = np.asarray(values, dtype=float)
    n = stiffness.shape[0]
    b = np.unique(np.asarray(boundary, dtype=np.int64))
    if f.shape[0] != n:
        raise ValueError(f"values have {f.shape[0]} rows for a {n}-vertex stiffness matrix")
    if len(b) == 0:
        raise ValueError("a harmonic extension needs at least one boundary vertex")
    inner = np.setdiff1d(np.arange(n), b)
    out = f.copy()
    if len(inner) == 0:
        return out
    c = sp.csr_matrix(stiffness)
    c_ii = c[inner][:, inner].tocsc()
    c_ib = c[inner][:, b]
    rhs = -(c_ib @ f[b])
    solve = spla.factorized(c_ii)
    if rhs.ndim == 1:
        out[inner] = solve(rhs)
    else:
        out[inner] = np.column_stack([solve(np.ascontiguousarray(rhs[:, j]))
                                      for j in range(rhs.shape[1])])
    return out


@dataclass(frozen=True)
class Reconstruction:
    """A surface ready to be rebuilt from any number of modes.

    Attributes
    ----------
    basis : str
        One of :data:`BASES`.
    target : str
        One of :data:`TARGETS`.
    vertices : ndarray, shape (n, 3)
        The surface reconstructed, mm.
    eigenbasis : Eigenbasis
        The modes (zero on the rim for ``dirichlet`` and ``boundary``).
    offset : ndarray, shape (n, c)
        The part of the expanded field kept whole: zero, or the harmonic extension of
        its rim values (``boundary``); mm.
    coefficients : ndarray, shape (K, c)
        The modes' coefficients of ``field − offset``, mm².
    base : SphereFit or ConicFit or None
        The base shape of the ``residual`` target.
    base_z : ndarray, shape (n,) or None
        The base shape's ``z`` above each vertex's ``(x, y)``, mm (``residual``).
    """

    basis: str
    target: str
    vertices: np.ndarray
    eigenbasis: Eigenbasis
    offset: np.ndarray
    coefficients: np.ndarray
    base: SphereFit | ConicFit | None = None
    base_z: np.ndarray | None = None

    @property
    def k_max(self) -> int:
        """Modes available."""
        return self.eigenbasis.k

    def field(self, k: int) -> np.ndarray:
        """The expanded field rebuilt from ``k`` modes, shape (n, c), mm.

        ``c`` is 3 (``x, y, z``) for ``coordinates``, 1 (``w``) for ``residual``.

        Raises
        ------
        ValueError
            For ``k`` out of ``1 … k_max``.
        """
        if not isinstance(k, (int, np.integer)) or not 1 <= k <= self.k_max:
            raise ValueError(f"k must be an integer from 1 to {self.k_max} "
                             f"(the computed modes), got {k!r}")
        return self.offset + self.eigenbasis.vectors[:, :k] @ self.coefficients[:k]

    def positions(self, k: int) -> np.ndarray:
        """Vertex positions rebuilt from ``k`` modes, shape (n, 3), mm."""
        return self.place(self.field(k))

    def place(self, field: np.ndarray) -> np.ndarray:
        """Vertex positions from a rebuilt field (``offset + Φ_k ĉ_k``), shape (n, 3), mm.

        The field itself for ``coordinates``; for ``residual`` the vertices' own ``x, y``
        with ``z`` the base shape's plus the elevation. (A viewer that updates the sum
        of modes incrementally as ``k`` moves calls this on its sum.)
        """
        f = np.asarray(field, dtype=float)
        if self.target == "coordinates":
            return f
        assert self.base_z is not None
        out = self.vertices.copy()
        out[:, 2] = self.base_z + f.reshape(len(out), -1)[:, 0]
        return out


def prepare(vertices: np.ndarray, faces: np.ndarray, basis: str = "neumann",
            target: str = "coordinates", k: int = 300, *, base: str = "sphere",
            solver: str = DEFAULT_SOLVER, seed: int = 0,
            operators: Operators | None = None,
            eigenbasis: Eigenbasis | None = None) -> Reconstruction:
    """Modes, offset and coefficients for rebuilding a surface from up to ``k`` modes.

    Parameters
    ----------
    vertices : ndarray, shape (n, 3)
        mm.
    faces : ndarray, shape (n_faces, 3)
    basis : {"neumann", "dirichlet", "boundary"}
    target : {"coordinates", "residual"}
    k : int
        Modes to compute (``1 ≤ k <`` the free vertices).
    base : {"sphere", "conic"}
        The base shape of the ``residual`` target.
    solver : str
        Eigensolver (:data:`lbcore.eigen.SOLVERS`).
    seed : int
        Start-vector seed of the eigensolver.
    operators, eigenbasis : optional
        Already assembled operators and an eigenbasis of at least ``k`` modes of the
        boundary condition the basis needs (``neumann`` for ``neumann``, ``dirichlet``
        for the other two), to reuse instead of solving again.

    Returns
    -------
    Reconstruction

    Raises
    ------
    ValueError
        For an unknown basis, target or base, ``k`` out of range, or (``residual``) a
        surface that is not a height field over its base shape.
    """
    if basis not in BASES:
        raise ValueError(f"basis must be one of {', '.join(BASES)}, got {basis!r}")
    if target not in TARGETS:
        raise ValueError(f"target must be one of {', '.join(TARGETS)}, got {target!r}")
    if base not in BASE_SHAPES:
        raise ValueError(f"base must be one of {', '.join(BASE_SHAPES)}, got {base!r}")
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    condition = _MODES[basis]
    if operators is None or operators.boundary != condition:
        operators = assemble(v, f, condition)
    if eigenbasis is None or eigenbasis.k < k:
        eigenbasis = solve_eigenbasis(operators, k, solver, seed=seed)
    elif eigenbasis.k > k:
        eigenbasis = Eigenbasis(eigenbasis.values[:k], eigenbasis.vectors[:, :k],
                                eigenbasis.solver, eigenbasis.max_residual)
    fitted, base_z = None, None
    if target == "coordinates":
        values = v
    else:
        if base == "sphere":
            fitted = fit_sphere(v, weights=operators.mass)
            dx, dy = v[:, 0] - fitted.centre[0], v[:, 1] - fitted.centre[1]
            with np.errstate(invalid="ignore"):
                base_z = fitted.centre[2] + fitted.facing * np.sqrt(
                    fitted.radius**2 - dx * dx - dy * dy)
        else:
            fitted = fit_conic(v, weights=operators.mass)
            base_z = fitted.height(v)
        if not np.all(np.isfinite(base_z)):
            raise ValueError(f"the residual target needs a surface that is a height field "
                             f"(along z) over its best-fit {base}; this one reaches past it")
        values = (v[:, 2] - base_z)[:, None]
        log.debug("best-fit %s: R = %.4f mm, RMS %.3g mm", base, fitted.radius, fitted.rms)
    if basis == "boundary":
        offset = harmonic_extension(operators.stiffness, boundary_vertices(f), values)
    else:
        offset = np.zeros_like(values)
    coefficients = project(eigenbasis.vectors, operators.mass, values - offset)
    return Reconstruction(basis, target, v, eigenbasis, offset, coefficients, fitted, base_z)


def reconstruction_errors(rebuilt: np.ndarray, reference: np.ndarray, xy: np.ndarray,
                          kind: str = "position") -> dict[str, float]:
    """RMS errors of rebuilt vertex positions, overall, interior and rim ring, µm.

    Parameters
    ----------
    rebuilt, reference : ndarray, shape (n, 3)
        Positions, mm.
    xy : ndarray, shape (n, 2)
        Parametric positions (the masks' radius), mm.
    kind : {"position", "z"}
        The 3-D distance, or the difference in ``z`` alone.

    Returns
    -------
    dict
        ``rms_um``, ``interior_rms_um`` (``r ≤ 4.5`` mm), ``rim_rms_um``
        (``4.5 < r ≤ 5`` mm); NaN for an empty mask.

    Raises
    ------
    ValueError
        For an unknown ``kind`` or mismatched shapes.
    """
    if kind not in ERROR_KINDS:
        raise ValueError(f"error kind must be one of {', '.join(ERROR_KINDS)}, got {kind!r}")
    a, b = np.asarray(rebuilt, dtype=float), np.asarray(reference, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3 or len(xy) != len(a):
        raise ValueError("rebuilt, reference and xy must describe the same vertices")
    d = np.linalg.norm(a - b, axis=1) if kind == "position" else np.abs(a[:, 2] - b[:, 2])
    d = d * 1000.0
    r = np.hypot(xy[:, 0], xy[:, 1])

    def rms(mask: np.ndarray) -> float:
        return float(np.sqrt(np.mean(d[mask] ** 2))) if np.any(mask) else float("nan")

    return {"rms_um": rms(np.ones(len(d), bool)),
            "interior_rms_um": rms(r <= INTERIOR_RADIUS),
            "rim_rms_um": rms((r > INTERIOR_RADIUS) & (r <= RIM_RADIUS))}
