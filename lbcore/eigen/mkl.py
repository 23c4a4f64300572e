"""Intel oneMKL through ctypes: PARDISO's symmetric indefinite LDLᵀ and DGEMM.

The spectrum-slicing eigensolver (:mod:`lbcore.eigen.slicing`) needs what no wheel of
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

__all__ = ["MKLUnavailable", "available", "at_b", "sub_a_h",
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


def _library() -> ctypes.CDLL:
    """The loaded ``libmkl_rt`` (sequential threading), loaded once.

    Raises
    ------
    MKLUnavailable
        If the library cannot be found or loaded.
    """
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
        _library()
    except MKLUnavailable:
        return False
    return True


# --- DGEMM on Fortran-ordered float64 arrays -------------------------------------------

def _fortran(a: np.ndarray) -> np.ndarray:
    if not isinstance(a, np.ndarray) or a.ndim != 2:
        raise ValueError("MKL products take two-dimensional arrays")
    if a.dtype != np.float64 or not a.flags.f_contiguous:
        raise ValueError("MKL products take Fortran-ordered float64 arrays")
    return a


def _shapes_agree(what: str, *pairs: tuple[int, int]) -> None:
    """DGEMM reads whatever the dimensions say: check them before it does."""
    for got, want in pairs:
        if got != want:
            raise ValueError(f"{what}: the shapes do not agree ({got} against {want})")


def _gemm(trans_a: bool, a: np.ndarray, b: np.ndarray, out: np.ndarray, alpha: float,
          beta: float) -> None:
    lib = _library()
    m = a.shape[1] if trans_a else a.shape[0]
    inner = a.shape[0] if trans_a else a.shape[1]
    lib.cblas_dgemm(_COL_MAJOR, _TRANS if trans_a else _NO_TRANS, _NO_TRANS, m, b.shape[1],
                    inner, alpha, a.ctypes.data, max(1, a.shape[0]), b.ctypes.data,
                    max(1, b.shape[0]), beta, out.ctypes.data, max(1, out.shape[0]))


def at_b(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``aᵀ b`` for ``a`` of shape (n, p) and ``b`` of shape (n, q); returns (p, q)."""
    a, b = _fortran(a), _fortran(b)
    _shapes_agree("at_b", (b.shape[0], a.shape[0]))
    out = np.empty((a.shape[1], b.shape[1]), order="F")
    if a.shape[0] == 0:
        out[:] = 0.0
        return out
    _gemm(True, a, b, out, 1.0, 0.0)
    return out


def sub_a_h(w: np.ndarray, a: np.ndarray, h: np.ndarray) -> None:
    """``w -= a @ h`` in place; ``w`` (n, q), ``a`` (n, p), ``h`` (p, q)."""
    w, a, h = _fortran(w), _fortran(a), _fortran(np.asfortranarray(h, dtype=np.float64))
    _shapes_agree("sub_a_h", (a.shape[0], w.shape[0]), (h.shape[0], a.shape[1]),
                  (h.shape[1], w.shape[1]))
    if a.shape[1]:
        _gemm(False, a, h, w, -1.0, 1.0)


def a_s(a: np.ndarray, s: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``a @ s`` for ``a`` (n, p) and ``s`` (p, q): (n, q), Fortran-ordered.

    ``out``, if given, is a Fortran-ordered (n, q) array the product is written to
    (a block of columns of a larger Fortran array qualifies) and is returned.
    """
    a, s = _fortran(a), _fortran(np.asfortranarray(s, dtype=np.float64))
    _shapes_agree("a_s", (s.shape[0], a.shape[1]))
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
