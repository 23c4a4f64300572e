"""Block shift-invert Lanczos with full re-orthogonalisation, in BLAS-3.

For the largest eigenvalues ``θ`` of a symmetric positive definite operator ``T``
(here ``T = (A − σI)⁻¹``, so ``θ = 1 / (λ − σ)`` and the largest ``θ`` are the
smallest ``λ``). Unlike ARPACK, which orthogonalises one vector at a time
(BLAS-2) and restarts, this builds one Krylov basis block by block: every block
of ``b`` vectors comes from ``b`` linear solves at once, is orthogonalised
against the whole basis twice with matrix products (classical Gram–Schmidt
twice, as large DGEMMs), and the Rayleigh–Ritz step works on the small
projected matrix. The basis grows until the ``k`` wanted Ritz pairs have
converged.

Missed eigenvalues: a block Krylov method finds every eigenvalue of the wanted
end of the spectrum whose multiplicity is below the block size, from a random
start block; the block size (≥ 16) is far above the multiplicities a surface
mesh has (1 or 2 for a disk).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np
import scipy.linalg as sla

__all__ = ["block_lanczos"]

log = logging.getLogger(__name__)


def _cholesky_qr(w: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``w = q r`` by Cholesky QR, twice (BLAS-3); ``None`` if ``w`` is near rank-deficient."""
    r_total = np.eye(w.shape[1])
    q = w
    for _ in range(2):
        gram = q.T @ q
        try:
            r = sla.cholesky(gram, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            return None
        d = np.abs(np.diag(r))
        if d.min() <= 1e-7 * d.max():
            return None
        # q r⁻¹ as one product with the small inverse: a triangular solve with n
        # right-hand sides runs many times slower than a GEMM here.
        q = q @ sla.solve_triangular(r, np.eye(r.shape[0]), lower=False, check_finite=False)
        r_total = r @ r_total
    return q, r_total


def _orthonormal_block(w: np.ndarray, basis: np.ndarray, rng: np.random.Generator
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormalise ``w`` (already orthogonal to ``basis``): ``w = q r``.

    Cholesky QR twice where ``w`` is well conditioned; otherwise Householder QR,
    with (nearly) dependent columns replaced by fresh random directions
    orthogonal to everything so far (their rows of ``r`` are zero).
    """
    fast = _cholesky_qr(w)
    if fast is not None:
        return fast
    q, r = sla.qr(w, mode="economic", check_finite=False)
    scale = np.abs(np.diag(r)).max() if r.size else 0.0
    weak = np.abs(np.diag(r)) <= 1e-10 * max(scale, 1e-300)
    if np.any(weak):  # the Krylov space has (nearly) closed: continue with fresh directions
        fresh = rng.standard_normal((w.shape[0], int(weak.sum())))
        for _ in range(2):
            fresh -= basis @ (basis.T @ fresh)
            fresh -= q[:, ~weak] @ (q[:, ~weak].T @ fresh)
        q[:, weak] = sla.qr(fresh, mode="economic", check_finite=False)[0]
        r[weak, :] = 0.0
    return q, r


def block_lanczos(
    apply: Callable[[np.ndarray], np.ndarray],
    n: int,
    k: int,
    block: int = 32,
    tol: float = 1e-12,
    max_basis: int | None = None,
    seed: int = 0,
    known: tuple[np.ndarray, np.ndarray] | None = None,
    progress: Callable[[np.ndarray, np.ndarray], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """The ``k`` largest eigenpairs of a symmetric positive definite operator.

    Parameters
    ----------
    apply : callable
        ``apply(X)`` returns ``T @ X`` for a block ``X`` of shape (n, b).
    n : int
        Dimension.
    k : int
        Eigenpairs wanted.
    block : int
        Block size ``b``.
    tol : float
        A Ritz pair ``(θ, y)`` has converged when ``‖T y − θ y‖ ≤ tol · θ``, or
        when it reaches round-off, ``64 ε max θ``.
    max_basis : int, optional
        Largest basis (default ``min(n, max(6k, k + 1200) + 8b)``).
    seed : int
        Seeds the random start block.
    known : (ndarray (p,), ndarray (n, p)), optional
        Eigenpairs known exactly (orthonormal vectors), for instance the constant
        null mode of a Neumann Laplacian. They are kept in the basis from the
        start, so the Krylov space never spends effort on them; the largest of
        them would otherwise stretch the spectrum the method has to resolve.
    progress : callable, optional
        ``progress(theta, vectors)`` is called at convergence checks with the
        leading run of converged pairs (largest ``θ`` first), when it holds at
        least 20 pairs and twice those of the previous call (and a block more);
        each call costs a product with the basis and whatever the caller does with
        the pairs, so they come at geometric steps. It may raise to abort.

    Returns
    -------
    theta : ndarray, shape (k,)
        Eigenvalues of ``T``, descending.
    vectors : ndarray, shape (n, k)
        Orthonormal eigenvectors.
    applications : int
        Columns ``T`` was applied to (linear solves, for shift-invert).

    Raises
    ------
    RuntimeError
        If the basis reaches ``max_basis`` before ``k`` pairs converge.

    Notes
    -----
    Each new block ``W = T Q_j`` first loses its components along the two
    latest blocks (the Lanczos recurrence), then is orthogonalised against the
    whole basis once more, and a third time only where that pass removed much
    (Kahan–Parlett's "twice is enough"). Convergence is checked by a
    Rayleigh–Ritz step on the projected matrix, at basis sizes extrapolated
    from the rate at which pairs have been converging.
    """
    rng = np.random.default_rng(seed)
    b = int(block)
    limit = int(max_basis or min(n, max(6 * k, k + 1200) + 8 * b))
    limit = max(limit, min(n, k + b))
    p0 = 0 if known is None else known[1].shape[1]
    basis = np.empty((n, limit + b + p0), order="F")
    proj = np.zeros((limit + b + p0, limit + b + p0))
    if known is not None:
        basis[:, :p0] = known[1]
        proj[:p0, :p0] = np.diag(known[0])
    start = rng.standard_normal((n, b))
    for _ in range(2):
        start -= basis[:, :p0] @ (basis[:, :p0].T @ start)
    q, _ = _orthonormal_block(start, basis[:, :p0], rng)
    basis[:, p0:p0 + b] = q
    cur = p0 + b  # columns in the basis
    done = p0  # columns T has been applied to (the known ones need not be)
    limit += p0
    next_check = max(k + 2 * b, int(1.8 * k))
    last = None  # (basis size, converged) at the previous check
    reported = 0  # pairs handed to ``progress`` so far
    while True:
        w = apply(np.ascontiguousarray(basis[:, done:done + b]))
        applied = done
        done += b
        lo = max(0, applied - b)
        local = basis[:, lo:cur]
        h_local = local.T @ w
        w -= local @ h_local
        active = basis[:, :cur]
        norm_before = np.linalg.norm(w, axis=0)
        h = active.T @ w
        w -= active @ h
        h[lo:cur] += h_local
        if np.any(np.linalg.norm(w, axis=0) < 0.5 * norm_before):
            h2 = active.T @ w
            w -= active @ h2
            h += h2
        proj[:cur, applied:done] = h
        if cur > limit or cur >= n:
            raise RuntimeError(f"block Lanczos did not converge {k} pairs in a basis of {cur}")
        qn, r = _orthonormal_block(w, active, rng)
        basis[:, cur:cur + b] = qn
        proj[cur:cur + b, applied:done] = r
        cur += b
        if done >= next_check or done >= min(n, limit):
            m = done
            t = proj[:m, :m]
            theta, s = sla.eigh(0.5 * (t + t.T), subset_by_index=[m - k, m - 1],
                                check_finite=False)
            # ‖T y − θ y‖ = ‖R s_last‖ for the latest coupling block R (rows after ``m``).
            coupling = proj[m:m + b, m - b:m]
            res = np.linalg.norm(coupling @ s[m - b:m, :], axis=0)
            # No residual can fall below round-off in the largest eigenvalue.
            floor = 64 * np.finfo(float).eps * np.abs(theta).max()
            ok = res <= np.maximum(tol * np.abs(theta), floor)
            count = int(np.count_nonzero(ok))
            log.debug("block Lanczos: basis %d, %d/%d converged", m, count, k)
            lead = k if ok.all() else int(np.argmin(ok[::-1]))
            if progress is not None and count < k and lead >= max(20, reported + b, 2 * reported):
                top = np.arange(k - 1, k - 1 - lead, -1)
                progress(theta[top], basis[:, :m] @ s[:, top])
                reported = lead
            if count == k:
                order = np.argsort(theta)[::-1]
                return theta[order], basis[:, :m] @ s[:, order], done
            if done >= min(n, limit):
                raise RuntimeError(
                    f"block Lanczos converged {count} of {k} pairs in a basis of {m}"
                )
            # Extrapolate where the last pair converges (pairs converge at a steady rate).
            if last is not None and count > last[1]:
                rate = (count - last[1]) / (m - last[0])
                ahead = min(int(0.8 * (k - count) / rate), max(2 * b, m // 4))
            else:
                ahead = max(2 * b, k // 3)
            last = (m, count)
            next_check = m + max(2 * b, b * (-(-ahead // b)))
