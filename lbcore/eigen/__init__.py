"""The generalised eigenproblem ``C φ = λ B φ`` (Eq. 4): the solver front and its back-ends.

:func:`solve_eigenbasis` (in :mod:`.solve`) is the one entry point. Behind it:
:mod:`.slicing` (spectrum slicing on inertia counts, one slice a core),
:mod:`.block_lanczos` (the Krylov iterations both back-ends run),
:mod:`.factors` (the Cholesky and LDLᵀ factorisations of ``C − σB``) and
:mod:`.mkl` (the oneMKL library and its BLAS products).
"""

from .block_lanczos import Cancelled
from .solve import DEFAULT_SOLVER, SOLVERS, Eigenbasis, residuals, solve_eigenbasis

__all__ = ["DEFAULT_SOLVER", "SOLVERS", "Cancelled", "Eigenbasis", "residuals",
           "solve_eigenbasis"]
