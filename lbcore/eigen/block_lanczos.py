"""Block shift-invert Lanczos with full re-orthogonalisation, in BLAS-3.

For eigenvalues ``θ`` of a symmetric operator ``T`` (here ``T = (A − σI)⁻¹``, so
``θ = 1 / (λ − σ)`` and the largest ``|θ|`` are the ``λ`` nearest ``σ``). Unlike
ARPACK, which orthogonalises one vector at a time (BLAS-2) and restarts, this
builds one Krylov basis block by block: every block of ``b`` vectors comes from
``b`` linear solves at once, is orthogonalised against the whole basis with
matrix products (classical Gram–Schmidt, repeated where it lost much), and the
Rayleigh–Ritz step works on the small projected matrix. The basis grows until the
wanted Ritz pairs have converged. Those products stream the whole basis from
memory, which sets their speed (8 or 32 columns at once cost the same); so blocks
are swept :data:`LAG` steps late, several at once (:meth:`_Krylov.extend`): a
third of the streaming, the same round-off orthogonality.

Two ways to say which pairs are wanted:

* :func:`block_lanczos` — the ``k`` largest ``θ`` of a positive definite ``T``
  (one shift below the spectrum);
* :func:`interval_lanczos` — every ``θ`` whose ``λ`` lies in an interval, given
  how many there are (a slice of the spectrum; the count comes from an inertia,
  see :mod:`lbcore.eigen.slicing`). By Cauchy interlacing no more Ritz values than
  eigenvalues can ever lie beyond a bound, so once ``count`` converged Ritz
  values lie in the interval they are all of its eigenvalues.

Missed eigenvalues: a block Krylov method finds every eigenvalue of the wanted
end of the spectrum whose multiplicity is below the block size, from a random
start block; the block size (≥ 8) is far above the multiplicities a surface mesh
has (1 or 2 for a disk). The interval version needs no such argument: the count
proves it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

__all__ = ["Cancelled", "block_lanczos", "interval_lanczos", "Target", "Products",
           "NUMPY_PRODUCTS"]

log = logging.getLogger(__name__)


class Cancelled(Exception):
    """The caller's ``stop`` said so; nothing is returned."""


@dataclass(frozen=True)
class Products:
    """The three large products of the method, on Fortran-ordered float64 arrays.

    Attributes
    ----------
    at_b : callable
        ``at_b(a, w)`` returns ``aᵀ w``; ``a`` (n, p), ``w`` (n, q).
    sub_a_h : callable
        ``sub_a_h(w, a, h)`` does ``w -= a @ h`` in place.
    a_s : callable
        ``a_s(a, s, out)`` returns ``a @ s`` (the Ritz vectors), written to ``out``
        (an (n, q) Fortran-ordered array) unless it is ``None``.
    """

    at_b: Callable[[np.ndarray, np.ndarray], np.ndarray]
    sub_a_h: Callable[[np.ndarray, np.ndarray, np.ndarray], None]
    a_s: Callable[[np.ndarray, np.ndarray, np.ndarray | None], np.ndarray]


def _np_sub(w: np.ndarray, a: np.ndarray, h: np.ndarray) -> None:
    w -= a @ h


def _np_a_s(a: np.ndarray, s: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    if out is None:
        return np.asfortranarray(a @ s)
    out[...] = a @ s
    return out


NUMPY_PRODUCTS = Products(lambda a, w: a.T @ w, _np_sub, _np_a_s)


def _cholesky_qr(w: np.ndarray, products: Products = NUMPY_PRODUCTS
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """``w = q r`` by Cholesky QR, twice (BLAS-3); ``None`` if ``w`` is near rank-deficient.

    ``w`` (n, b) is Fortran-ordered; so is ``q``.
    """
    r_total = np.eye(w.shape[1])
    q = w
    for _ in range(2):
        gram = products.at_b(q, q)
        try:
            r = sla.cholesky(gram, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            return None
        d = np.abs(np.diag(r))
        if d.min() <= 1e-7 * d.max():
            return None
        # q r⁻¹ as one product with the small inverse: a triangular solve with n
        # right-hand sides runs many times slower than a GEMM here.
        q = products.a_s(q, sla.solve_triangular(r, np.eye(r.shape[0]), lower=False,
                                                 check_finite=False), None)
        r_total = r @ r_total
    return q, r_total


def _orthonormal_block(w: np.ndarray, basis: np.ndarray, rng: np.random.Generator,
                       products: Products = NUMPY_PRODUCTS) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormalise ``w`` (already orthogonal to ``basis``): ``w = q r``.

    Cholesky QR twice where ``w`` is well conditioned; otherwise Householder QR,
    with (nearly) dependent columns replaced by fresh random directions
    orthogonal to everything so far (their rows of ``r`` are zero).
    """
    fast = _cholesky_qr(w, products)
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


def _rows_to_new_basis(m: np.ndarray, c0: int, g_p: np.ndarray, r: np.ndarray) -> None:
    """Coefficients ``m`` on ``[Q, X]`` rewritten, in place, on ``[Q, q]``: ``X = Q g_p + q r``.

    ``m`` has shape (c0 + p, …): rows ``[0, c0)`` on the clean ``Q``, the next ``p``
    on the provisional ``X`` (``g_p`` (c0, p), ``r`` (p, p) upper triangular).
    """
    p = r.shape[0]
    tail = m[c0:c0 + p].copy()
    m[:c0] += g_p @ tail
    m[c0:c0 + p] = r @ tail


#: Blocks left provisional between two sweeps of the basis (see :meth:`_Krylov.extend`).
#: 1 sweeps every other step, 2 every third: at 45,225 vertices a sweep of 8 to 32
#: columns takes the same 45–60 ms (one core), and 2 took 6 % less CPU than 1 and
#: 8–17 % less time (4 of 4, side by side); 3 no less time again. The loss of
#: orthogonality of a provisional block grows ~10³× a step from round-off: a single
#: sweep still cleans it at 3 (tested with a 1e-6 loss injected), not at any lag.
LAG = 2


class _Krylov:
    """A growing orthonormal block Krylov basis and its projected matrix.

    Columns ``[0, p0)`` hold known eigenvectors (deflated exactly: the Krylov
    part is kept orthogonal to them and the Rayleigh–Ritz step leaves them out).
    Columns ``[0, clean)`` are orthonormal to round-off; the blocks after them are
    *provisional* (orthonormal to their neighbours only) until the next sweep. At
    every moment ``T V[:, :done] = V[:, :cur] H[:cur, :done]`` holds to round-off for
    the basis ``V`` as it is, whatever its orthogonality: a sweep is a change of basis
    ``V = V' S⁻¹`` (``S`` upper triangular), under which ``H`` becomes ``S⁻¹ H S``.
    """

    def __init__(self, apply: Callable[[np.ndarray], np.ndarray], n: int, block: int,
                 capacity: int, seed: int, known: tuple[np.ndarray, np.ndarray] | None,
                 products: Products, lag: int | None = None) -> None:
        self.apply, self.n, self.b, self.products = apply, n, int(block), products
        self.lag = LAG if lag is None else int(lag)
        self.rng = np.random.default_rng(seed)
        self.known_theta = np.zeros(0) if known is None else np.asarray(known[0], float)
        self.p0 = len(self.known_theta)
        size = capacity + 2 * self.b + self.p0
        self.basis = np.empty((n, size), order="F")
        self.proj = np.zeros((size, size))
        if known is not None:
            self.basis[:, :self.p0] = known[1]
        start = np.asfortranarray(self.rng.standard_normal((n, self.b)))
        for _ in range(2):
            self._project_out(start, self.basis[:, :self.p0])
        q, _ = _orthonormal_block(start, self.basis[:, :self.p0], self.rng, products)
        self.basis[:, self.p0:self.p0 + self.b] = q
        self.cur = self.p0 + self.b  # columns in the basis
        self.done = self.p0  # columns T has been applied to
        self.clean = self.cur  # columns orthonormal to round-off

    @property
    def size(self) -> int:
        """Krylov vectors ``T`` has been applied to (= linear solves)."""
        return self.done - self.p0

    @property
    def provisional(self) -> bool:
        """Whether blocks await their sweep."""
        return self.clean < self.cur

    def _project_out(self, w: np.ndarray, a: np.ndarray) -> np.ndarray:
        h = self.products.at_b(a, w)
        self.products.sub_a_h(w, a, h)
        return h

    def extend(self) -> None:
        """Apply ``T`` to the newest block and orthonormalise the result.

        The products that orthogonalise against the whole basis stream all of it
        from memory, the cost that dominates; so most steps leave the new block
        *provisional* — orthogonal to the two latest blocks only (the Lanczos
        recurrence) — and every ``lag + 1``-th step sweeps the provisional blocks
        and the new one against the clean basis at once, in the same two products
        (the same bytes read; ``lag = 0`` sweeps every block at once). ``T`` has
        then been applied to provisional blocks that were not clean: the basis
        change of the sweep corrects ``H`` exactly (``T (x − Q g) = T x − Q (H g)``),
        not to first order.
        """
        b, p0 = self.b, self.p0
        x = self.basis[:, self.done:self.cur]
        w = np.asfortranarray(self.apply(x))
        applied, self.done = self.done, self.done + b
        recent = slice(max(p0, applied - b), self.cur)  # the two latest blocks
        h = np.zeros((self.cur, b))
        c0 = self.clean
        pn = self.cur - c0  # provisional columns, x among them
        if pn < self.lag * b:
            # The recurrence only, twice (cheap: 2b columns); known pairs too.
            for _ in range(2):
                h[recent] += self._project_out(w, self.basis[:, recent])
            if p0:
                h[:p0] += self._project_out(w, self.basis[:, :p0])
            self._append(w, h, applied)
            return
        h[recent] += self._project_out(w, self.basis[:, recent])
        norm_before = np.linalg.norm(w, axis=0)
        if pn:
            swept = np.empty((self.n, pn + b), order="F")
            swept[:, :pn] = self.basis[:, c0:self.cur]
            swept[:, pn:] = w
            w = swept[:, pn:]
        else:
            swept = w
        g = self._project_out(swept, self.basis[:, :c0])  # provisional blocks and w at once
        h[:c0] += g[:, pn:]
        if pn:
            g_p = g[:, :pn]
            r = self._replace_provisional(swept[:, :pn], g_p, applied)
            _rows_to_new_basis(h, c0, g_p, r)
        near = slice(min(c0, recent.start), self.cur)  # the swept blocks and the recent ones
        h[near] += self._project_out(w, self.basis[:, near])
        if np.any(np.linalg.norm(w, axis=0) < 0.5 * norm_before):  # twice is enough
            h += self._project_out(w, self.basis[:, :self.cur])
        self._append(w, h, applied)
        if pn:
            self._columns_to_new_basis(c0, g_p, r, self.done)
        self.clean = self.cur

    def _append(self, w: np.ndarray, h: np.ndarray, applied: int) -> None:
        """Store ``h`` as the image's coefficients and ``w``'s orthonormal block after them."""
        b = self.b
        self.proj[:self.cur, applied:self.done] = h
        q, r = _orthonormal_block(w, self.basis[:, :self.cur], self.rng, self.products)
        self.basis[:, self.cur:self.cur + b] = q
        self.proj[self.cur:self.cur + b, applied:self.done] = r
        self.cur += b

    def _columns_to_new_basis(self, c0: int, g_p: np.ndarray, r: np.ndarray, end: int
                              ) -> None:
        """``H``'s columns ``[c0, end)`` for the swept blocks ``q = (x − Q g_p) r⁻¹``.

        ``T q = (T x − T Q g_p) r⁻¹`` and ``T Q g_p = Q (H g_p)`` (known pairs:
        ``θ g_p``); only the columns ``T`` has been applied to (a leading block of
        ``r``, which is upper triangular).
        """
        d = end - c0
        if d <= 0:
            return
        g_d = g_p[:, :d]
        image = self.proj[:self.cur, self.p0:c0] @ g_d[self.p0:]
        image[:self.p0] += self.known_theta[:, None] * g_d[:self.p0]
        inv_r = sla.solve_triangular(r[:d, :d], np.eye(d), lower=False, check_finite=False)
        self.proj[:self.cur, c0:end] = (self.proj[:self.cur, c0:end] - image) @ inv_r

    def _settle(self) -> None:
        """Sweep the provisional blocks against the clean basis (before a Ritz step)."""
        c0 = self.clean
        pn = self.cur - c0
        if not pn:
            return
        swept = np.asfortranarray(self.basis[:, c0:self.cur])
        g_p = self._project_out(swept, self.basis[:, :c0])
        r = self._replace_provisional(swept, g_p, self.done)
        self._columns_to_new_basis(c0, g_p, r, self.done)
        self.clean = self.cur

    def _replace_provisional(self, swept: np.ndarray, g_p: np.ndarray, columns: int
                             ) -> np.ndarray:
        """Put the swept provisional blocks, orthonormalised, in their place: ``r``.

        ``swept`` (n, p) are the provisional columns ``[clean, cur)`` less their parts
        ``Q g_p`` on the clean basis; ``swept = q r``, ``q`` replaces them, and the
        coefficients in ``H``'s first ``columns`` columns are rewritten on ``q``.
        """
        c0 = self.clean
        q, r = _orthonormal_block(swept, self.basis[:, :c0], self.rng, self.products)
        self.basis[:, c0:self.cur] = q
        _rows_to_new_basis(self.proj[:self.cur, :columns], c0, g_p, r)
        return r

    def ritz(self, subset: tuple[int, int] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ritz values, coefficient vectors and residual norms of the Krylov part.

        Parameters
        ----------
        subset : (lo, hi), optional
            Ascending indices of the Ritz values wanted (all by default).

        Returns
        -------
        theta : ndarray, shape (r,)
            Ascending.
        coeffs : ndarray, shape (size, r)
            Coefficients over the Krylov columns ``[p0, done)``.
        residuals : ndarray, shape (r,)
            ``‖T y − θ y‖`` of each Ritz pair.
        """
        if self.provisional:
            self._settle()
        p0, m, b = self.p0, self.done, self.b
        t = self.proj[p0:m, p0:m]
        theta, s = sla.eigh(0.5 * (t + t.T), subset_by_index=subset, check_finite=False,
                            driver="evr" if subset is not None else "evd")
        # ‖T y − θ y‖ = ‖R s_last‖ for the latest coupling block R (rows after ``m``).
        coupling = self.proj[m:m + b, m - b:m]
        return theta, s, np.linalg.norm(coupling @ s[-b:, :], axis=0)

    def vectors(self, coeffs: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Ritz vectors ``Q s`` of the Krylov part, shape (n, r), into ``out`` if given."""
        if self.provisional:
            self._settle()
        return self.products.a_s(self.basis[:, self.p0:self.done], coeffs, out)

    def converged(self, theta: np.ndarray, res: np.ndarray, tol: float, scale: float
                  ) -> np.ndarray:
        """``res ≤ tol |θ|``, or round-off in the operator's norm ``scale``."""
        floor = 64 * np.finfo(float).eps * scale
        return res <= np.maximum(tol * np.abs(theta), floor)


def _room(n: int, block: int, known: tuple[np.ndarray, np.ndarray] | None, limit: int,
          pairs: int, name: str) -> int:
    """``limit`` cut to what an ``n``-row basis holds; ValueError if ``pairs`` do not fit.

    The basis keeps two blocks beyond its limit and the known vectors before it, all
    of them independent columns of ``n`` rows: on a problem that small a Krylov
    method has nothing to gain over a dense eigensolve.
    """
    p0 = 0 if known is None else len(np.atleast_1d(known[0]))
    room = n - 2 * block - p0
    if room < pairs + block:
        raise ValueError(f"{name}: {n} unknowns leave no room for a Krylov basis of "
                         f"{pairs} pairs in blocks of {block}; solve densely")
    return min(limit, room)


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
    products: Products = NUMPY_PRODUCTS,
    stop: Callable[[], bool] | None = None,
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
    products : Products
        The large matrix products (numpy's by default).
    stop : callable, optional
        Polled before every block; when it returns True the solve ends by raising
        :class:`Cancelled` (a newer request in the viewer, say).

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
    latest blocks (the Lanczos recurrence); every ``LAG + 1``-th step it is
    orthogonalised against the whole basis, together with the blocks left
    provisional since the last such sweep, and once more only where that pass
    removed much (Kahan–Parlett's "twice is enough"). Convergence is checked by a
    Rayleigh–Ritz step on the projected matrix, at basis sizes extrapolated
    from the rate at which pairs have been converging.
    """
    b = int(block)
    limit = int(max_basis or min(n, max(6 * k, k + 1200) + 8 * b))
    limit = max(limit, min(n, k + b))
    limit = _room(n, b, known, limit, k, "block Lanczos")
    kry = _Krylov(apply, n, b, limit, seed, known, products)
    p0 = kry.p0
    known_theta, known_vecs = kry.known_theta, kry.basis[:, :p0]
    want = k - p0  # pairs the Krylov part must give
    if want <= 0:
        order = np.argsort(known_theta)[::-1][:k]
        return known_theta[order], known_vecs[:, order].copy(), 0
    next_check = max(want + 2 * b, int(1.8 * want))
    last = None  # (basis size, converged) at the previous check
    reported = 0  # pairs handed to ``progress`` so far

    def merged(theta: np.ndarray, coeffs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        values = np.concatenate([known_theta, theta])
        vecs = np.hstack([known_vecs, kry.vectors(coeffs)])
        order = np.argsort(values)[::-1]
        return values[order], vecs[:, order]

    while True:
        if stop is not None and stop():
            raise Cancelled
        if kry.done - p0 > limit or kry.done >= n:
            raise RuntimeError(f"block Lanczos did not converge {k} pairs in a basis of "
                               f"{kry.size}")
        kry.extend()
        m = kry.size
        if m >= next_check or m >= min(n - p0, limit):
            theta, s, res = kry.ritz((m - want, m - 1))
            scale = max(np.abs(theta).max(), np.abs(known_theta).max(initial=0.0))
            ok = kry.converged(theta, res, tol, scale)
            count = int(np.count_nonzero(ok))
            log.debug("block Lanczos: basis %d, %d/%d converged", m, count, want)
            if count == want:
                values, vecs = merged(theta, s)
                return values, vecs, m
            # The leading run of converged pairs, largest θ first, known ones included.
            lead = int(np.argmin(ok[::-1]))
            if progress is not None and lead and p0 + lead >= max(20, reported + b, 2 * reported):
                top = np.arange(want - 1, want - 1 - lead, -1)
                values, vecs = merged(theta[top], s[:, top])
                keep = values >= theta[top].min()  # known pairs beyond the run wait
                progress(values[keep], vecs[:, keep])
                reported = p0 + lead
            if m >= min(n - p0, limit):
                raise RuntimeError(f"block Lanczos converged {count} of {want} pairs in a "
                                   f"basis of {m}")
            # Extrapolate where the last pair converges (pairs converge at a steady rate).
            if last is not None and count > last[1]:
                rate = (count - last[1]) / (m - last[0])
                ahead = min(int(0.8 * (want - count) / rate), max(2 * b, m // 4))
            else:
                ahead = max(2 * b, want // 3)
            last = (m, count)
            next_check = m + max(2 * b, b * (-(-ahead // b)))


Target = tuple[Callable[[np.ndarray], np.ndarray], int]
"""What :func:`interval_lanczos` looks for: ``(inside, count)``."""


def interval_lanczos(
    apply: Callable[[np.ndarray], np.ndarray],
    n: int,
    target: Target | Callable[[], Target],
    expected: int | None = None,
    block: int = 8,
    tol: float = 1e-11,
    max_basis: int | None = None,
    seed: int = 0,
    known: tuple[np.ndarray, np.ndarray] | None = None,
    products: Products = NUMPY_PRODUCTS,
    stop: Callable[[], bool] | None = None,
    order_by: Callable[[np.ndarray], np.ndarray] | None = None,
    out: Callable[[int], np.ndarray] | None = None,
    converged: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Every eigenpair of a symmetric operator whose ``θ`` passes ``inside``.

    Parameters
    ----------
    apply : callable
        ``apply(X)`` returns ``T @ X`` for a block ``X`` of shape (n, b).
    n : int
        Dimension.
    target : (inside, count), or a callable returning it
        ``inside(theta)`` → boolean mask, True where a value is wanted. It must
        select the two ends of the spectrum of ``T`` (``θ ≥ t₊`` or ``θ ≤ t₋``),
        which is what an interval of ``λ`` around the shift is. ``count`` is how
        many eigenvalues of ``T`` pass ``inside``, known ones included (from an
        inertia count). A callable is called (once, and it may block) at the first
        convergence check, so the count can be computed while the basis grows.
    expected : int, optional
        The count to plan with until a callable ``target`` has answered
        (required with one).
    block, tol, max_basis, seed, known, products, stop
        As for :func:`block_lanczos` (``max_basis`` defaults to ``8·count + 40b``).
    order_by : callable, optional
        ``order_by(theta)`` → the keys the pairs are returned in ascending order
        of (default ``theta`` itself; a slice passes ``λ = σ + 1/θ``).
    out : callable, optional
        ``out(count)`` → a Fortran-ordered (n, count) array to write the
        eigenvectors to (a block of columns of the caller's basis: no copy);
        called once, at the end.
    converged : callable, optional
        ``converged(pairs)`` at each convergence check with the Ritz pairs in the
        interval that have converged so far (known pairs not counted), and with all
        of them at the end: a progress count, cheap to report.

    Returns
    -------
    theta : ndarray, shape (count,)
        Eigenvalues of ``T`` passing ``inside``, ascending (in ``order_by``).
    vectors : ndarray, shape (n, count)
        Orthonormal eigenvectors.
    applications : int
        Columns ``T`` was applied to.

    Raises
    ------
    RuntimeError
        If more Ritz values than ``count`` pass ``inside`` (the count is wrong),
        or the basis reaches ``max_basis`` first.
    """
    b = int(block)
    pending = target if callable(target) else None
    if pending is None:
        inside, count = target
        expected = count
    elif expected is None:
        raise ValueError("a deferred target needs the expected count")
    limit = int(min(n, max_basis or 8 * expected + 40 * b))
    limit = _room(n, b, known, limit, expected, "interval Lanczos")
    kry = _Krylov(apply, n, b, limit, seed, known, products)
    p0 = kry.p0
    # Pairs converge at a steady rate once they start (about 0.8 per Krylov vector, after
    # some 1.3 × count vectors): check first there, then where the rate says the last one
    # will be, each check being a dense eigensolve of the projected matrix.
    next_check = int(1.3 * max(expected - p0, 0)) + 2 * b
    last = None  # (basis size, converged) at the previous check
    while True:
        if stop is not None and stop():
            raise Cancelled
        if kry.size >= limit or kry.done >= n:
            raise RuntimeError(f"interval Lanczos: no convergence of {expected} pairs in a "
                               f"basis of {kry.size}")
        kry.extend()
        if kry.size < next_check and kry.size < limit:
            continue
        if pending is not None:
            inside, count = pending()
            pending = None
            limit = int(min(n, max_basis or 8 * count + 40 * b, kry.basis.shape[1] - p0 - 2 * b))
        known_in = inside(kry.known_theta)
        want = count - int(np.count_nonzero(known_in))
        if want < 0:
            raise RuntimeError(f"{p0 - want} known pairs pass, but only {count} eigenvalues")
        theta, s, res = kry.ritz()
        mask = inside(theta)
        found = int(np.count_nonzero(mask))
        if found > want:
            raise RuntimeError(f"{found} Ritz values in the interval, but the inertia counts "
                               f"{want}")
        # The round-off floor on the scale of the interval's edges, not of max |θ|: a
        # shift near an eigenvalue makes max |θ| huge, and a floor on that scale would
        # pass pairs far from the shift whose vectors are not yet accurate to 1e-10.
        scale = np.abs(theta[mask]).min(initial=np.inf) if found else 0.0
        ok = kry.converged(theta[mask], res[mask], tol, scale)
        log.debug("interval Lanczos: basis %d, %d in the interval, %d/%d converged",
                  kry.size, found, int(ok.sum()), want)
        done = int(ok.sum())
        if converged is not None:
            converged(done)
        if found == want and ok.all():
            values, vecs = _gather(kry, known_in, theta[mask], s[:, mask], order_by, out)
            return values, vecs, kry.size
        ahead = 2 * b
        if last is not None and done > last[1]:
            rate = (done - last[1]) / (kry.size - last[0])
            ahead = max(ahead, min(int(0.8 * (want - done) / rate), kry.size // 3))
        last = (kry.size, done)
        next_check = kry.size + b * (-(-ahead // b))


def _gather(kry: _Krylov, known_in: np.ndarray, theta: np.ndarray, coeffs: np.ndarray,
            order_by: Callable[[np.ndarray], np.ndarray] | None,
            out: Callable[[int], np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """The known pairs passing and the Ritz pairs, sorted, their vectors written once.

    The Ritz vectors of a slice (24 MB at 20,081 × 150) are computed straight into
    their sorted columns of ``out``: only the known vectors are copied.
    """
    known_theta = kry.known_theta[known_in]
    values = np.concatenate([known_theta, theta])
    order = np.argsort(values if order_by is None else order_by(values), kind="stable")
    place = np.empty(len(values), dtype=int)
    place[order] = np.arange(len(values))  # the column each value goes to
    count = len(values)
    vecs = np.empty((kry.n, count), order="F") if out is None else out(count)
    nk = len(known_theta)
    vecs[:, place[:nk]] = kry.basis[:, :kry.p0][:, known_in]
    ritz_place = place[nk:]
    by_place = np.argsort(ritz_place)
    cols = ritz_place[by_place]
    if len(cols) and cols[-1] - cols[0] == len(cols) - 1:  # one block of columns
        kry.vectors(coeffs[:, by_place], vecs[:, cols[0]:cols[-1] + 1])
    elif len(cols):
        vecs[:, cols] = kry.vectors(coeffs[:, by_place])
    return values[order], vecs
