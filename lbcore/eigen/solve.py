"""The k smallest eigenpairs of ``C f = λ B f`` (Eq. 4).

Because ``B`` is diagonal the problem is solved in the standard form
``A = B^{-1/2} C B^{-1/2}``, ``y = B^{1/2} f``, in shift-invert mode. Eigenvectors
come back B-orthonormal (``ΦᵀBΦ = I``) and sorted by ascending eigenvalue.

``slice`` (the default where Intel MKL is installed) cuts the band into slices
whose eigenvalue counts come from inertias of ``C − tB`` (PARDISO's LDLᵀ) and
solves one slice per core by block Lanczos (:mod:`lbcore.eigen.slicing`); the count
proves that no eigenvalue is missed. ``block`` is one block Lanczos run about
a small negative shift ``σ = −1 / area`` (so ``C − σB`` is positive definite and
CHOLMOD's Cholesky, through ``cholespy``, factorises it): the default where MKL
is not installed. ``arpack`` is scipy's ``eigsh`` (implicitly restarted Lanczos)
on that Cholesky factor, the method the paper's Matlab ``eigs`` and LaPy use.
``dense`` is LAPACK on the full matrix, for small meshes and tests. Speeds
side by side: ``benchmarks/eigensolve.py`` and the README. Should a method fail in any
way (an exception other than :class:`Cancelled`), the next one down the list
``slice → block → arpack → dense`` runs instead (``dense`` only up to
:data:`DENSE_FALLBACK_LIMIT` unknowns), the failure logged once as a warning, and
``Eigenbasis.solver`` names the method that succeeded. The Krylov back-ends refuse a
problem too small for their basis with a ValueError, which the chain passes over.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..limits import DENSE_MAX_VERTICES, check_dense
from ..operators import Operators, residuals
from . import slicing
from .block_lanczos import Cancelled, block_lanczos
from .factors import CholeskyFactor

__all__ = ["Eigenbasis", "SOLVERS", "DEFAULT_SOLVER", "DENSE_FALLBACK_LIMIT", "solve_eigenbasis",
           "Cancelled", "residuals"]

log = logging.getLogger(__name__)

SOLVERS = ("slice", "block", "arpack", "dense")
DEFAULT_SOLVER = "slice" if slicing.available() else "block"
#: Meshes up to this many unknowns are solved densely when ``slice`` or ``block`` is asked for.
DENSE_SIZE = 1500
#: Largest mesh the fallback chain hands to ``dense`` (an n × n matrix: 290 MB at 6,000).
DENSE_FALLBACK_LIMIT = DENSE_MAX_VERTICES


@dataclass(frozen=True)
class Eigenbasis:
    """Eigenpairs of ``C φ = λ B φ``.

    Attributes
    ----------
    values : ndarray, shape (k,)
        Eigenvalues, ascending, mm⁻²; ``values[0] ≈ 0`` for Neumann.
    vectors : ndarray, shape (n_vertices, k)
        B-orthonormal eigenvectors (zero on the boundary for Dirichlet), mm⁻¹.
    solver : str
        The method that computed them.
    max_residual : float
        Largest ``‖Cφ − λBφ‖ / (|λ| ‖Bφ‖ + ‖Cφ‖)`` over the pairs.
    """

    values: np.ndarray
    vectors: np.ndarray
    solver: str
    max_residual: float

    @property
    def k(self) -> int:
        """Number of eigenpairs."""
        return int(self.values.shape[0])


def _arpack(c: sp.csc_matrix, m: np.ndarray, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    n = c.shape[0]
    sigma = -1.0 / m.sum()
    root = np.sqrt(m)
    dinv = 1.0 / root
    factor = CholeskyFactor(c - sigma * sp.diags(m))

    def op_inv(y: np.ndarray) -> np.ndarray:
        # A − σI = B^{-1/2} (C − σB) B^{-1/2}, so (A − σI)⁻¹ = B^{1/2} (C − σB)⁻¹ B^{1/2}.
        return root * factor.solve(root * y)

    def op(y: np.ndarray) -> np.ndarray:
        return dinv * (c @ (dinv * y))

    a = spla.LinearOperator((n, n), matvec=op, dtype=np.float64)
    inv = spla.LinearOperator((n, n), matvec=op_inv, dtype=np.float64)
    v0 = np.random.default_rng(seed).standard_normal(n)
    vals, y = spla.eigsh(a, k=k, sigma=sigma, which="LM", OPinv=inv, v0=v0, tol=0.0)
    return vals, dinv[:, None] * y


def _block(c: sp.csc_matrix, m: np.ndarray, k: int, seed: int, neumann: bool,
           progress: Callable[[np.ndarray, np.ndarray], None] | None = None,
           stop: Callable[[], bool] | None = None,
           ) -> tuple[np.ndarray, np.ndarray]:
    sigma = -1.0 / m.sum()
    root = np.sqrt(m)[:, None]
    factor = CholeskyFactor(c - sigma * sp.diags(m))

    def apply(y: np.ndarray) -> np.ndarray:
        return root * factor.solve(root * y)

    # Neumann: the constant is an exact null vector (C·1 = 0); in standard form it is
    # B^{1/2}·1 / √area with θ = 1 / (0 − σ).
    known = (np.array([-1.0 / sigma]), root / np.sqrt(m.sum())) if neumann else None
    relay = None
    if progress is not None:
        def relay(theta: np.ndarray, y: np.ndarray) -> None:
            progress(sigma + 1.0 / theta, y / root)

    theta, y, solves = block_lanczos(apply, c.shape[0], k, seed=seed, known=known,
                                     progress=relay, stop=stop)
    log.debug("block Lanczos: %d solves for %d pairs", solves, k)
    return sigma + 1.0 / theta, y / root


def _dense(c: sp.csc_matrix, m: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    vals, vecs = sla.eigh(c.toarray(), np.diag(m), subset_by_index=[0, k - 1])
    return vals, vecs


def solve_eigenbasis(ops: Operators, k: int, solver: str = DEFAULT_SOLVER,
                     seed: int = 0,
                     progress: Callable[[Eigenbasis], None] | None = None,
                     stop: Callable[[], bool] | None = None,
                     allocate: Callable[[tuple[int, int]], np.ndarray] | None = None,
                     workers: int | None = None,
                     counted: Callable[[int], None] | None = None,
                     ) -> Eigenbasis:
    """The ``k`` smallest eigenpairs of ``C φ = λ B φ``.

    Parameters
    ----------
    ops : Operators
        Stiffness and mass.
    k : int
        Number of eigenpairs, ``1 <= k < n_free``.
    solver : {"slice", "block", "arpack", "dense"}
        See the module docstring (``slice`` and ``block`` solve meshes of up to
        1,500 vertices densely; ``Eigenbasis.solver`` names the method that ran).
    seed : int
        Seeds the start vector, so a result is reproducible.
    progress : callable, optional
        Called with partial eigenbases (the first modes that have converged, in
        order) while ``slice`` or ``block`` works; the others never call it.
    stop : callable, optional
        Polled by ``slice`` and ``block`` as they go; True ends the solve with
        :class:`Cancelled` within a block of solves.
    allocate : callable, optional
        ``allocate(shape)`` → an uninitialised Fortran-ordered float64 array, where
        ``slice`` writes the eigenvectors (the viewer's engine gives shared memory,
        so that the window maps the basis instead of receiving a copy).
    workers : int, optional
        Threads of ``slice`` (default: every core this process may use). Processes
        that share the cores among themselves pass their share.
    counted : callable, optional
        ``counted(pairs)``: how many eigenpairs have converged so far, reported by
        ``slice`` at its convergence checks (from its threads); for a progress bar.

    Returns
    -------
    Eigenbasis

    Raises
    ------
    ValueError
        For ``k`` out of range, an unknown solver, or ``dense`` on more than
        :data:`lbcore.limits.DENSE_MAX_VERTICES` vertices.
    """
    c, m = ops.restricted()
    n = c.shape[0]
    if not isinstance(k, (int, np.integer)) or not 1 <= k < n:
        raise ValueError(
            f"k must be an integer from 1 to {n - 1} (fewer than the vertices), got {k!r}"
        )
    if solver not in SOLVERS:
        raise ValueError(f"unknown eigensolver {solver!r}; allowed: {', '.join(SOLVERS)}")
    k = int(k)
    if solver == "dense":
        check_dense(n)
    if solver == "dense" or (solver in ("slice", "block") and n <= DENSE_SIZE):
        return _finish(ops, c, m, *_dense(c, m, k), "dense")
    neumann = ops.boundary == "neumann"
    # The chain from the method asked for down: on any failure of one (but a
    # cancellation) the next runs, and the failure is logged once.
    chain = SOLVERS[SOLVERS.index(solver):]
    if solver != "dense" and n > DENSE_FALLBACK_LIMIT:
        chain = chain[:-1]  # a dense matrix of that size would not fit: the failure stands
    for i, used in enumerate(chain):
        try:
            return _run(used, ops, c, m, k, seed, neumann, progress, stop, allocate,
                        workers, counted)
        except Cancelled:
            raise
        except Exception as exc:  # noqa: BLE001 - any failure of a method: the next one
            if i + 1 == len(chain):
                raise
            log.warning("eigensolver %r failed (%s: %s); %r instead", used,
                        type(exc).__name__, exc, chain[i + 1])
    raise AssertionError("unreachable")  # pragma: no cover - the chain ends in dense


def _run(used: str, ops: Operators, c: sp.csc_matrix, m: np.ndarray, k: int, seed: int,
         neumann: bool, progress: Callable[[Eigenbasis], None] | None,
         stop: Callable[[], bool] | None,
         allocate: Callable[[tuple[int, int]], np.ndarray] | None,
         workers: int | None = None, counted: Callable[[int], None] | None = None
         ) -> Eigenbasis:
    """One method of :data:`SOLVERS` on the restricted pencil, finished."""
    partial = None
    if progress is not None and used in ("slice", "block"):
        def partial(vals: np.ndarray, vecs: np.ndarray, res: np.ndarray | None = None
                    ) -> None:
            progress(_finish(ops, c, m, vals, vecs, f"{used} (partial)", res))

    if used == "slice":
        vals, vecs, report = slicing.sliced_eigenpairs(c, m, k, neumann, seed=seed,
                                                       progress=partial, stop=stop,
                                                       allocate=allocate, workers=workers,
                                                       counted=counted)
        log.debug("slicing: counts %s, solves %s", report.counts, report.solves)
        return _finish(ops, c, m, vals, vecs, used, report.residuals)
    if used == "block":
        vals, vecs = _block(c, m, k, seed, neumann, partial, stop)
    elif used == "arpack":
        vals, vecs = _arpack(c, m, k, seed)
    else:
        vals, vecs = _dense(c, m, k)
    return _finish(ops, c, m, vals, vecs, used)


def _finish(ops: Operators, c: sp.csc_matrix, m: np.ndarray, vals: np.ndarray,
            vecs: np.ndarray, used: str, res: np.ndarray | None = None) -> Eigenbasis:
    """Sort, fix φ0's sign, measure residuals, put back the Dirichlet rim.

    ``vecs`` is the solver's own array and is changed in place where possible (a
    basis is 108 MB at 45,225 × 300: every copy costs ~30 ms); ``res``, if the
    solver measured the residuals already, in the order of ``vals``.
    """
    order = np.argsort(vals, kind="stable")
    if np.any(order != np.arange(len(order))):
        vals, vecs = vals[order], vecs[:, order]
        res = None if res is None else res[order]
    # φ0 (and any eigenvector with a clearly non-zero B-weighted sum) is given a
    # positive sum; other signs are the solver's, and nothing downstream uses them.
    s = m @ vecs
    flip = np.flatnonzero((np.abs(s) > 1e-8 * np.sqrt(m.sum())) & (s < 0))
    if len(flip):
        vecs[:, flip] *= -1.0
    if res is None:
        res = residuals(c, m, vals, vecs)
    if len(ops.free) != len(ops.mass):
        full = np.zeros((len(ops.mass), vecs.shape[1]))
        full[ops.free] = vecs
        vecs = full
    log.debug("%s: %d eigenpairs, max residual %.2e", used, len(vals), res.max())
    return Eigenbasis(vals, vecs, used, float(res.max()))
