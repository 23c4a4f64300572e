"""Intel oneMKL through ctypes: PARDISO's symmetric indefinite LDLᵀ and DGEMM.

The spectrum-slicing eigensolver (:mod:`lbcore.slicing`) needs what no wheel of
CHOLMOD or SuperLU gives here: a factorisation of the *indefinite* matrix
``C − σB`` that reports its inertia (how many eigenvalues lie below ``σ``, by
Sylvester's law) and solves many right-hand sides fast. PARDISO does both, and
MKL's DGEMM runs the tall, skinny products of a Krylov basis about twice as fast
as numpy's OpenBLAS on one core of this machine (AVX-512). The ``mkl`` wheel
carries ``libmkl_rt``; nothing else is needed.

MKL is loaded with its *sequential* threading layer: the solver runs one slice
per core in threads of its own, and a second pool of OpenMP threads would fight
them (and numpy's OpenBLAS) for the two cores.

:func:`available` says whether the library could be loaded; everything else
raises :class:`MKLUnavailable` when it cannot.
"""

from __future__ import annotations

import ctypes
import glob
import logging
import os
import sys
import threading
from ctypes.util import find_library

import numpy as np
import scipy.sparse as sp

__all__ = ["MKLUnavailable", "available", "SymmetricFactor", "upper_csr", "at_b", "sub_a_h",
           "a_s"]

log = logging.getLogger(__name__)

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_error: str | None = None

_SEQUENTIAL = 1  # MKL_THREADING_SEQUENTIAL
_LP64 = 0  # MKL_INTERFACE_LP64: 32-bit integers
_COL_MAJOR, _NO_TRANS, _TRANS = 102, 111, 112


class MKLUnavailable(RuntimeError):
    """``libmkl_rt`` could not be found or loaded (install the ``mkl`` wheel)."""


def _candidates() -> list[str]:
    names = []
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):
        names += sorted(glob.glob(os.path.join(prefix, "lib", "libmkl_rt.so*")), reverse=True)
    found = find_library("mkl_rt")
    if found:
        names.append(found)
    return names


def _load() -> ctypes.CDLL:
    global _lib, _error
    with _lock:
        if _lib is not None:
            return _lib
        if _error is not None:
            raise MKLUnavailable(_error)
        for path in _candidates():
            try:
                lib = ctypes.CDLL(path)
            except OSError as exc:
                log.debug("cannot load %s: %s", path, exc)
                continue
            # Both must come before any other call into MKL.
            lib.MKL_Set_Interface_Layer(_LP64)
            lib.MKL_Set_Threading_Layer(_SEQUENTIAL)
            i32p = ctypes.POINTER(ctypes.c_int32)
            vp = ctypes.c_void_p
            lib.pardiso.restype = None
            lib.pardiso.argtypes = [vp, i32p, i32p, i32p, i32p, i32p, vp, i32p, i32p, i32p,
                                    i32p, i32p, i32p, vp, vp, i32p]
            c_int, c_d = ctypes.c_int, ctypes.c_double
            lib.cblas_dgemm.restype = None
            lib.cblas_dgemm.argtypes = [c_int, c_int, c_int, c_int, c_int, c_int, c_d, vp,
                                        c_int, vp, c_int, c_d, vp, c_int]
            log.debug("loaded %s", path)
            _lib = lib
            return lib
        _error = "Intel MKL (libmkl_rt) was not found; pip install mkl"
        raise MKLUnavailable(_error)


def available() -> bool:
    """Whether MKL can be loaded here."""
    try:
        _load()
    except MKLUnavailable:
        return False
    return True


# --- DGEMM on Fortran-ordered float64 arrays -------------------------------------------

def _fortran(a: np.ndarray) -> np.ndarray:
    if a.dtype != np.float64 or not a.flags.f_contiguous:
        raise ValueError("MKL products take Fortran-ordered float64 arrays")
    return a


def _gemm(trans_a: bool, a: np.ndarray, b: np.ndarray, out: np.ndarray, alpha: float,
          beta: float) -> None:
    lib = _load()
    m = a.shape[1] if trans_a else a.shape[0]
    inner = a.shape[0] if trans_a else a.shape[1]
    lib.cblas_dgemm(_COL_MAJOR, _TRANS if trans_a else _NO_TRANS, _NO_TRANS, m, b.shape[1],
                    inner, alpha, a.ctypes.data, max(1, a.shape[0]), b.ctypes.data,
                    max(1, b.shape[0]), beta, out.ctypes.data, max(1, out.shape[0]))


def at_b(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``aᵀ b`` for ``a`` of shape (n, p) and ``b`` of shape (n, q); returns (p, q)."""
    a, b = _fortran(a), _fortran(b)
    out = np.empty((a.shape[1], b.shape[1]), order="F")
    if a.shape[0] == 0:
        out[:] = 0.0
        return out
    _gemm(True, a, b, out, 1.0, 0.0)
    return out


def sub_a_h(w: np.ndarray, a: np.ndarray, h: np.ndarray) -> None:
    """``w -= a @ h`` in place; ``w`` (n, q), ``a`` (n, p), ``h`` (p, q)."""
    w, a, h = _fortran(w), _fortran(a), np.asfortranarray(h, dtype=np.float64)
    if a.shape[1]:
        _gemm(False, a, h, w, -1.0, 1.0)


def a_s(a: np.ndarray, s: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``a @ s`` for ``a`` (n, p) and ``s`` (p, q): (n, q), Fortran-ordered.

    ``out``, if given, is a Fortran-ordered (n, q) array the product is written to
    (a block of columns of a larger Fortran array qualifies) and is returned.
    """
    a, s = _fortran(a), np.asfortranarray(s, dtype=np.float64)
    if out is None:
        out = np.empty((a.shape[0], s.shape[1]), order="F")
    elif out.shape != (a.shape[0], s.shape[1]):
        raise ValueError(f"out has shape {out.shape}, the product {(a.shape[0], s.shape[1])}")
    out = _fortran(out)
    if a.shape[1]:
        _gemm(False, a, s, out, 1.0, 0.0)
    else:
        out[:] = 0.0
    return out


# --- PARDISO ------------------------------------------------------------------------

def upper_csr(matrix: sp.spmatrix) -> sp.csr_matrix:
    """The upper triangle of a sparse matrix, diagonal included, as PARDISO reads it.

    CSR, duplicates summed, column indices sorted within each row.
    """
    upper = sp.triu(sp.csr_matrix(matrix), format="csr")
    upper.sum_duplicates()
    upper.sort_indices()
    return upper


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
        self._lib = _load()
        self.n = int(len(indptr) - 1)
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
        self._data = np.ascontiguousarray(data, dtype=np.float64)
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
