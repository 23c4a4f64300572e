"""Sparse factorisations of the shifted pencils ``C − σB`` the eigensolvers invert.

:class:`CholeskyFactor` (CHOLMOD through ``cholespy``) for a positive definite
shift, as the block Lanczos and ARPACK back-ends use; :class:`SymmetricFactor`
(MKL PARDISO's LDLᵀ with Bunch–Kaufman pivots, through :mod:`.mkl`) for an
indefinite one, whose inertia counts the eigenvalues below the shift, as spectrum
slicing needs.
"""

from __future__ import annotations

import ctypes

import numpy as np
import scipy.sparse as sp

from .mkl import _library

__all__ = ["CholeskyFactor", "SymmetricFactor", "upper_csr"]


class CholeskyFactor:
    """Sparse Cholesky factor of a symmetric positive definite matrix (CHOLMOD).

    Parameters
    ----------
    matrix : scipy.sparse matrix, shape (n, n)
        Symmetric positive definite.
    """

    def __init__(self, matrix: sp.spmatrix) -> None:
        from cholespy import CholeskySolverD, MatrixType

        m = sp.csc_matrix(matrix)
        m.sort_indices()
        self.n = m.shape[0]
        self._solver = CholeskySolverD(
            self.n,
            m.indptr.astype(np.int32),
            m.indices.astype(np.int32),
            m.data.astype(np.float64),
            MatrixType.CSC,
        )

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve for one (n,) or many (n, r) right-hand sides."""
        b = np.ascontiguousarray(rhs, dtype=np.float64)
        x = np.empty_like(b)
        self._solver.solve(b, x)
        return x


def upper_csr(matrix: sp.spmatrix) -> sp.csr_matrix:
    """The upper triangle of a sparse matrix, diagonal included, as PARDISO reads it.

    CSR, duplicates summed, column indices sorted within each row.
    """
    upper = sp.triu(sp.csr_matrix(matrix), format="csr")
    upper.sum_duplicates()
    upper.sort_indices()
    return upper


def _check_upper_csr(n: int, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray) -> None:
    """What PARDISO reads without checking: a well-formed upper triangle in CSR.

    Raises
    ------
    ValueError
        If ``indptr`` does not run from 0 to ``nnz`` without decreasing, an index is
        outside ``row..n−1`` (below the diagonal or past the last column), the indices
        of a row are not strictly increasing, or a value is not finite.
    """
    nnz = len(indices)
    if n < 1 or indptr.ndim != 1 or indices.ndim != 1 or data.shape != (nnz,):
        raise ValueError("PARDISO needs indptr (n + 1,), indices (nnz,) and data (nnz,)")
    if indptr[0] != 0 or indptr[-1] != nnz or np.any(np.diff(indptr) < 0):
        raise ValueError(f"indptr must rise from 0 to nnz = {nnz}")
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    if nnz and (np.any(indices < rows) or np.any(indices >= n)):
        raise ValueError(f"column indices must lie in the upper triangle, from the row to {n - 1}")
    if nnz > 1:
        same_row = rows[1:] == rows[:-1]
        if np.any(same_row & (np.diff(indices) <= 0)):
            raise ValueError("column indices must increase within each row")
    if not np.all(np.isfinite(data)):
        raise ValueError("PARDISO needs finite matrix entries")


class SymmetricFactor:
    """``LDLᵀ`` of a real symmetric (possibly indefinite) sparse matrix, by PARDISO.

    Bunch–Kaufman pivoting within METIS-ordered supernodes. The inertia of the
    factor is the inertia of the matrix (Sylvester), so for ``C − σB`` it counts
    the eigenvalues of ``C φ = λ B φ`` below ``σ``.

    Parameters
    ----------
    matrix : scipy.sparse matrix, shape (n, n)
        Symmetric; only its upper triangle is read.

    ordering : ndarray, shape (n,), optional
        A fill-reducing permutation (:attr:`ordering` of an earlier factor of the
        same pattern); METIS finds one when not given.

    Attributes
    ----------
    n : int
        Order of the matrix.

    Notes
    -----
    ``negative`` and ``positive`` are the inertia. ``perturbed`` counts the pivots
    PARDISO had to perturb (tiny ones: the shift sits on an eigenvalue and the
    inertia may be off by their number).
    """

    _MTYPE = -2  # real symmetric indefinite

    def __init__(self, matrix: sp.spmatrix, ordering: np.ndarray | None = None) -> None:
        upper = upper_csr(matrix)
        self._setup(upper.indptr, upper.indices, upper.data, ordering)

    @classmethod
    def from_upper(cls, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray,
                   ordering: np.ndarray | None = None) -> SymmetricFactor:
        """Factorise from the upper triangle in CSR form (sorted column indices).

        Parameters
        ----------
        indptr : ndarray, shape (n + 1,)
        indices : ndarray, shape (nnz,)
        data : ndarray, shape (nnz,)
            The upper triangle, diagonal included (every diagonal entry stored).
        ordering : ndarray, shape (n,), optional
            A fill-reducing permutation to use (:attr:`ordering` of an earlier
            factor of the same pattern); computed by METIS when not given.
        """
        self = cls.__new__(cls)
        self._setup(indptr, indices, data, ordering)
        return self

    @classmethod
    def ordering_of(cls, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray
                    ) -> np.ndarray:
        """METIS's fill-reducing permutation for this pattern, shape (n,); no factor kept.

        Same arguments as :meth:`from_upper`. The analysis alone, so that threads
        factorising matrices of one pattern share one ordering.
        """
        self = cls.__new__(cls)
        self._setup(indptr, indices, data, None, phase=11)
        order = self.ordering
        del self
        return order

    def _setup(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray,
               ordering: np.ndarray | None, phase: int = 12) -> None:
        self._lib = _library()
        self.n = int(len(indptr) - 1)
        # Checked as given (before the 32-bit copies PARDISO reads could wrap a value).
        wide = [np.asarray(a) for a in (indptr, indices)]
        if any(a.dtype.kind not in "iu" for a in wide) or max(self.n, len(wide[1])) >= 2**31:
            raise ValueError("PARDISO needs integer indices below 2**31")
        _check_upper_csr(self.n, wide[0].astype(np.int64), wide[1].astype(np.int64),
                         np.asarray(data, dtype=np.float64))
        self._indptr = np.ascontiguousarray(indptr, dtype=np.int32)
        self._indices = np.ascontiguousarray(indices, dtype=np.int32)
        self._data = np.ascontiguousarray(data, dtype=np.float64)
        first = self._indices[self._indptr[:-1]] if len(self._indices) else np.zeros(0)
        if self.n and (np.any(np.diff(self._indptr) == 0) or np.any(first != np.arange(self.n))
                       or np.any(self._data[self._indptr[:-1]] == 0)):
            raise ValueError("PARDISO needs every diagonal entry of the matrix non-zero")
        self._handle = np.zeros(64, dtype=np.int64)
        iparm = np.zeros(64, dtype=np.int32)
        iparm[0] = 1  # these settings, not the defaults
        iparm[1] = 2  # METIS nested dissection
        iparm[9] = 8  # perturb pivots below 1e-8 ‖A‖
        iparm[10] = 0  # no scaling
        iparm[12] = 0  # no weighted matching (symmetric pivoting only)
        iparm[20] = 1  # Bunch–Kaufman 1×1 and 2×2 pivots
        iparm[34] = 1  # zero-based indices
        if ordering is None:
            iparm[4] = 2  # return the permutation METIS chose
            self._perm = np.zeros(self.n, dtype=np.int32)
        else:
            iparm[4] = 1  # use ours
            self._perm = np.ascontiguousarray(ordering, dtype=np.int32).copy()
            # PARDISO reads n entries whatever it is given: check before it does.
            if self._perm.shape != (self.n,) or not np.array_equal(np.sort(self._perm),
                                                                   np.arange(self.n)):
                raise ValueError(f"ordering must be a permutation of 0..{self.n - 1}")
        self._iparm = iparm
        self._alive = False
        self._call(phase)
        self._alive = True

    @property
    def ordering(self) -> np.ndarray:
        """The fill-reducing permutation of the factor, shape (n,)."""
        return self._perm.copy()

    def refactor(self, matrix: sp.spmatrix) -> None:
        """Factorise a matrix with the same sparsity pattern (analysis reused)."""
        upper = upper_csr(matrix)
        if upper.nnz != len(self._data) or not np.array_equal(upper.indices, self._indices):
            raise ValueError("refactor needs the sparsity pattern of the first matrix")
        self.refactor_upper(upper.data)

    def refactor_upper(self, data: np.ndarray) -> None:
        """Factorise new values of the upper triangle, same pattern, shape (nnz,)."""
        if len(data) != len(self._data):
            raise ValueError("refactor needs the sparsity pattern of the first matrix")
        data = np.ascontiguousarray(data, dtype=np.float64)
        if data.shape != self._data.shape or not np.all(np.isfinite(data)):
            raise ValueError("PARDISO needs finite matrix entries, one per stored position")
        self._data = data
        self._call(22)

    def _call(self, phase: int, rhs: np.ndarray | None = None,
              out: np.ndarray | None = None) -> None:
        i32 = ctypes.c_int32
        nrhs = 1 if rhs is None else rhs.shape[1]
        dummy = np.zeros(1)
        error = i32(0)
        self._lib.pardiso(
            self._handle.ctypes.data, ctypes.byref(i32(1)), ctypes.byref(i32(1)),
            ctypes.byref(i32(self._MTYPE)), ctypes.byref(i32(phase)), ctypes.byref(i32(self.n)),
            self._data.ctypes.data, self._indptr.ctypes.data_as(ctypes.POINTER(i32)),
            self._indices.ctypes.data_as(ctypes.POINTER(i32)),
            self._perm.ctypes.data_as(ctypes.POINTER(i32)), ctypes.byref(i32(nrhs)),
            self._iparm.ctypes.data_as(ctypes.POINTER(i32)), ctypes.byref(i32(0)),
            (dummy if rhs is None else rhs).ctypes.data,
            (dummy if out is None else out).ctypes.data, ctypes.byref(error))
        if error.value:
            raise RuntimeError(f"PARDISO phase {phase} failed with error {error.value}")

    @property
    def positive(self) -> int:
        """Positive eigenvalues of the matrix."""
        return int(self._iparm[21])

    @property
    def negative(self) -> int:
        """Negative eigenvalues of the matrix (for ``C − σB``: eigenvalues below ``σ``)."""
        return int(self._iparm[22])

    @property
    def perturbed(self) -> int:
        """Pivots perturbed in the factorisation (0 unless the matrix is near singular)."""
        return int(self._iparm[13])

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve for one (n,) or many (n, r) right-hand sides; same shape back."""
        b = np.asfortranarray(rhs, dtype=np.float64)
        flat = b.ndim == 1
        if flat:
            b = b[:, None]
        if b.shape[0] != self.n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, the matrix {self.n}")
        x = np.empty_like(b, order="F")
        if b.shape[1]:
            self._call(33, b, x)
        return x[:, 0] if flat else x

    def __del__(self) -> None:
        if getattr(self, "_alive", False):
            self._alive = False
            try:
                self._call(-1)
            except Exception:  # noqa: BLE001 - interpreter shutdown; nothing to report to
                pass
