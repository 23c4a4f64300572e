"""The discrete Laplace–Beltrami operator: cotangent stiffness and lumped mass.

Eq. (3) writes the operator as ``L = B⁻¹ C``; Eq. (4) turns its spectrum into the
generalised symmetric problem ``C f = λ B f``. We assemble both with libigl:

* ``C = −cotmatrix(V, F)``: symmetric positive semi-definite, ``C·1 = 0``. libigl's
  matrix is negative semi-definite; it is negated here, once.
* ``B = massmatrix(V, F, VORONOI)``: diagonal, the mixed Voronoi vertex areas of
  Meyer et al. (mm²), summing to the mesh area.

The natural (Neumann) boundary condition needs nothing more: the cotangent
formula on an open mesh already is its weak form. ``dirichlet`` removes the
boundary vertices instead (the eigenfunctions vanish there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .limits import check_mesh
from .mesh import boundary_vertices

__all__ = ["Operators", "assemble", "residuals", "BOUNDARY_CONDITIONS"]

BOUNDARY_CONDITIONS = ("neumann", "dirichlet")


@dataclass(frozen=True)
class Operators:
    """Stiffness and mass of one mesh.

    Attributes
    ----------
    stiffness : scipy.sparse.csc_matrix, shape (n, n)
        ``C``, symmetric positive semi-definite (dimensionless).
    mass : ndarray, shape (n,)
        Diagonal of ``B``, lumped vertex areas, mm².
    free : ndarray, shape (n_free,), int64
        Vertices the eigenproblem is solved on (all of them for Neumann; the
        interior ones for Dirichlet).
    boundary : str
        ``"neumann"`` or ``"dirichlet"``.
    """

    stiffness: sp.csc_matrix
    mass: np.ndarray
    free: np.ndarray
    boundary: str = "neumann"

    @property
    def area(self) -> float:
        """Total mesh area, mm²."""
        return float(self.mass.sum())

    def restricted(self) -> tuple[sp.csc_matrix, np.ndarray]:
        """``C`` and the mass diagonal on the free vertices."""
        if len(self.free) == len(self.mass):
            return self.stiffness, self.mass
        c = self.stiffness[self.free][:, self.free].tocsc()
        return c, self.mass[self.free]


def assemble(vertices: np.ndarray, faces: np.ndarray, boundary: str = "neumann") -> Operators:
    """Assemble ``C`` and ``B`` for a triangle mesh.

    Parameters
    ----------
    vertices : ndarray, shape (n_vertices, 3)
        Positions, mm.
    faces : ndarray, shape (n_faces, 3)
    boundary : {"neumann", "dirichlet"}

    Returns
    -------
    Operators

    Raises
    ------
    ValueError
        For an unknown boundary condition, a mesh native code cannot take
        (:func:`lbcore.limits.check_mesh`) or one with degenerate triangles.
    """
    import igl

    if boundary not in BOUNDARY_CONDITIONS:
        raise ValueError(
            f"boundary must be one of {', '.join(BOUNDARY_CONDITIONS)}, got {boundary!r}"
        )
    # Checked before libigl sees them; the operators do not depend on the position, and
    # on the vertices minus their mean the differences keep their digits.
    v, f = check_mesh(vertices, faces)
    v = v - v.mean(axis=0)
    c = (-igl.cotmatrix(v, f)).tocsc()
    m = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI).diagonal().copy()
    if not np.all(np.isfinite(c.data)) or not np.all(m > 0):
        raise ValueError("the mesh has degenerate triangles or unused vertices")
    # Symmetrise exactly (libigl's sums can differ in the last bit).
    c = ((c + c.T) * 0.5).tocsc()
    if boundary == "neumann":
        free = np.arange(len(v))
    else:
        free = np.setdiff1d(np.arange(len(v)), boundary_vertices(f))
    return Operators(c, m, free, boundary)


def residuals(stiffness: sp.spmatrix, mass: np.ndarray, values: np.ndarray,
              vectors: np.ndarray, chunk: int = 16) -> np.ndarray:
    """Relative residual of each pair, shape (k,).

    ``‖Cφ − λBφ‖ / (|λ|‖Bφ‖ + ‖Cφ‖)``; for a null mode (λ ≈ 0, where both terms of
    the denominator are round-off) the denominator is floored at
    ``√ε · ‖C‖₁ ‖φ‖``, which turns the ratio into a backward error.

    ``vectors`` (n, k), in either memory order, is read ``chunk`` columns at a time:
    the temporaries stay small (a 20,081 × 150 basis: 0.05 s, against 0.13 s with
    whole-basis temporaries).
    """
    values = np.asarray(values, dtype=float)
    csr = stiffness.tocsr()
    norm_c = abs(csr).sum(axis=0).max()
    floor = np.sqrt(np.finfo(float).eps) * norm_c
    weight = np.asarray(mass, dtype=float)[:, None]
    out = np.empty(vectors.shape[1])
    for start in range(0, vectors.shape[1], chunk):
        cols = slice(start, start + chunk)
        phi = np.ascontiguousarray(vectors[:, cols], dtype=float)
        lam = values[cols]
        cphi = csr @ phi
        bphi = phi * weight
        norm_cphi = np.sqrt(np.einsum("ij,ij->j", cphi, cphi))
        norm_bphi = np.sqrt(np.einsum("ij,ij->j", bphi, bphi))
        norm_phi = np.sqrt(np.einsum("ij,ij->j", phi, phi))
        bphi *= lam
        cphi -= bphi
        num = np.sqrt(np.einsum("ij,ij->j", cphi, cphi))
        out[cols] = num / np.maximum(np.abs(lam) * norm_bphi + norm_cphi, floor * norm_phi)
    return out
