"""Sum-of-exponentials approximation of the GL weight tail (McLean 2018 trapezoid + balanced truncation), with its error bookkeeping."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from fosmc.fractional._common import _EPS, _check_int, _check_order, _check_tol
from fosmc.fractional.weights import _gl_weight_at, gl_weights
from fosmc.fractional.short_memory import _partial_sum_abs, short_memory_bound
from fosmc._blas import one_blas_thread

@dataclass(frozen=True)
class SOETail:
    r"""Sum-of-exponentials approximation of the GL weight tail.

    ``w_k ~= sum_j coef_j lam_j^(k - L)`` for ``L <= k <= horizon``.

    Attributes
    ----------
    order : float
    L : int
        First lag represented by the exponentials.
    tol : float
        Requested bound on the l1 error (same unit as ``StreamingDerivative.error_bound``).
    horizon : int
        Largest lag for which the bound is guaranteed.
    lam : ndarray, shape (p,)
        Decay factors in ``(0, 1)``.
    coef : ndarray, shape (p,)
        Weights; all of the sign of the tail weights (negative for order < 1, positive for
        order > 1).
    l1_error : float
        Estimated ``sum_{k=L}^{horizon} |w_hat_k - w_k|`` (exact sum for ``k < L + 2048``,
        trapezoidal rule on a 100-points-per-decade geometric grid beyond).
    l1_error_10x : float
        The same sum up to ``10 * horizon``; beyond the horizon the error keeps growing
        (roughly linearly in the number of extra steps, times ``l1_error / horizon``, for
        orders < 1, where the weights decay slowly), up to the short-memory bound
        ``short_memory_bound(order, horizon)``.
    rounding : float
        Allowance for floating-point rounding in the recursions, ``100 eps (sum |w_k| +
        sum_j |coef_j| / (1 - lam_j))``.
    error_bound : float
        ``1.25 * l1_error + rounding`` (<= ``tol``); the 25 % covers the quadrature estimate.
    beyond_horizon : float
        Bound on the extra error from lags beyond ``horizon``, valid for any number of steps:
        ``w_hat_k`` and ``w_k`` share their sign, so ``|w_hat_k - w_k| <= |w_hat_k| + |w_k|``
        and the excess is at most ``short_memory_bound(order, horizon + 1) +
        sum_j |coef_j| lam_j^(horizon + 1 - L) / (1 - lam_j)``.
    n_nodes : int
        Trapezoidal nodes before compression.
    """

    order: float
    L: int
    tol: float
    horizon: int
    lam: np.ndarray = field(repr=False)
    coef: np.ndarray = field(repr=False)
    l1_error: float
    l1_error_10x: float
    rounding: float
    error_bound: float
    beyond_horizon: float
    n_nodes: int

    @property
    def p(self) -> int:
        """Number of exponentials."""
        return int(self.lam.size)

    def weights(self, k) -> np.ndarray:
        """Approximate weights ``w_hat_k`` at lags ``k >= L`` (array_like) -> ndarray."""
        k = np.asarray(k, dtype=np.float64)
        if self.p == 0:
            return np.zeros_like(k)
        # einsum, not @: BLAS rounds a dot product differently with its thread count
        return np.einsum("...j,j->...", np.exp(np.multiply.outer(k - self.L, np.log(self.lam))), self.coef)


def _l1_grid(L: int, H: int, dense: int = 2048, per_decade: int = 100):
    """Lags and quadrature weights so that ``sum_{k=L}^{H} e_k ~= sum q_i e(k_i)``."""
    kd = np.arange(L, min(L + dense, H + 1), dtype=np.float64)
    qd = np.ones_like(kd)
    if H <= kd[-1]:
        return kd, qd
    n_pts = int(np.ceil(np.log10(H / kd[-1]) * per_decade)) + 1
    kl = np.unique(np.round(np.geomspace(kd[-1] + 1.0, float(H), n_pts)))
    dk = np.diff(kl)
    ql = np.zeros_like(kl)
    ql[:-1] += dk / 2
    ql[1:] += dk / 2
    ql[0] += 0.5  # the segment starts at a lattice point, ends at one
    ql[-1] += 0.5
    return np.concatenate([kd, kl]), np.concatenate([qd, ql])


def _exact_tail_weights(order: float, k: np.ndarray) -> np.ndarray:
    """Exact GL weights at integer lags ``k`` (ascending): recursion below 2**17, closed
    form above (where :func:`scipy.special.poch` is accurate to ~1e-15; between ~1e3 and
    ~2e4 it loses up to 4 digits, so the recursion is used there)."""
    out = np.empty_like(k)
    small = k < 2**17
    if small.any():
        w = gl_weights(order, int(k[small][-1]) + 1)
        out[small] = w[k[small].astype(np.int64)]
    out[~small] = _gl_weight_at(order, k[~small])
    return out


@lru_cache(maxsize=64)
def _soe_tail_cached(order: float, L: int, tol: float, horizon: int) -> SOETail:
    # The eigendecompositions below go through LAPACK/BLAS, whose last bits depend on the BLAS
    # thread count: one thread, so a worker process (BLAS pinned to one thread) and the main
    # process build the same tail, bit for bit.
    with one_blas_thread():
        return _build_soe_tail(order, L, tol, horizon)


def _build_soe_tail(order: float, L: int, tol: float, horizon: int) -> SOETail:
    grid_k, grid_q = _l1_grid(L, horizon)
    w_grid = _exact_tail_weights(order, grid_k)
    sum_abs_w = 2.0 * max(1.0, order)  # sum_k |w_k| = 2 (order <= 1) or 2 order (order > 1)
    k10, q10 = _l1_grid(L, 10 * horizon)
    w10 = _exact_tail_weights(order, k10)
    empty = np.empty(0)

    def l1(lam, coef, k, q, w):
        if lam.size == 0:
            return float(np.sum(q * np.abs(w)))
        phi = np.exp(np.multiply.outer(k - L, np.log(lam)))
        return float(np.sum(q * np.abs(phi @ coef - w)))

    def finish(lam, coef, err, n_nodes):
        rounding = 100 * _EPS * (sum_abs_w + float(np.sum(np.abs(coef) / (1.0 - lam))))
        beyond = float(_partial_sum_abs(order, horizon)) + float(
            np.sum(np.abs(coef) * np.exp((horizon + 1 - L) * np.log(lam)) / -np.expm1(np.log(lam))))
        lam.flags.writeable = False
        coef.flags.writeable = False
        return SOETail(
            order=order, L=L, tol=tol, horizon=horizon, lam=lam, coef=coef, l1_error=err,
            l1_error_10x=l1(lam, coef, k10, q10, w10), rounding=rounding,
            error_bound=1.25 * err + rounding, beyond_horizon=beyond, n_nodes=n_nodes,
        )

    err0 = l1(empty, empty, grid_k, grid_q, w_grid)
    target = (tol - 1e-13) / 1.25
    if err0 <= target:  # e.g. order 1: the tail is identically zero
        return finish(empty.copy(), empty.copy(), err0, 0)

    # 1. Trapezoidal rule in s = log u for
    #    w_k = -(sin(pi g)/pi) int_0^inf exp(-u (k - g)) (1 - exp(-u))^g du   (k > g),
    #    which follows from Gamma(k-g)/Gamma(k+1) = B(k-g, g+1)/Gamma(g+1) and
    #    Gamma(-g) Gamma(1+g) = -pi/sin(pi g). The integrand in s is analytic in a strip of
    #    half-width ~pi/2, so the rule converges geometrically; ds = 0.25 gives ~1e-13.
    ds = 0.25
    u_max = (math.log(1.0 / tol) + 10.0) / (L - order)  # exp(-u (L - g)) negligible beyond
    u_min = (tol * (order + 1.0) / (10.0 * horizon)) ** (1.0 / (order + 1.0))
    s = np.arange(math.log(u_min), math.log(u_max) + ds, ds)
    u = np.exp(s)
    sign = -math.copysign(1.0, math.sin(math.pi * order))
    # |coef_j| lam_j^L in log form: avoids overflow of exp(u g) for large u
    logc = (math.log(abs(math.sin(math.pi * order)) / math.pi * ds) + s + order * np.log(-np.expm1(-u))
            - u * (L - order))
    n_lags = horizon - L + 1
    # l1 mass of each node over the horizon; nodes far below tol are dropped
    mass = np.exp(logc) * (np.expm1(-n_lags * u) / np.expm1(-u))
    keep = mass > 1e-4 * tol / s.size
    u, logc = u[keep], logc[keep]
    n_nodes = int(u.size)
    b = np.exp(0.5 * logc)  # symmetric realisation: input = output vector = sqrt(|coef|)
    lam = np.exp(-u)

    # 2. Compress by finite-horizon balanced truncation. The diagonal system (lam, b, b) is
    #    state-space symmetric, so its finite-horizon Gramian G_ij = b_i b_j sum_{m<M}
    #    (lam_i lam_j)^m serves as both Gramians; projecting onto G's dominant eigenvectors
    #    keeps the realisation symmetric, so the reduced A = V^T diag(lam) V has real
    #    eigenvalues inside (min lam, max lam) and the new weights (U^T V^T b)^2 keep one sign:
    #    a real, stable, one-signed SOE, no cancellation in the recursions.
    us = u[:, None] + u[None, :]
    gram = np.outer(b, b) * (np.expm1(-n_lags * us) / np.expm1(-us))
    ev, V = np.linalg.eigh(gram)
    V = V[:, np.argsort(ev)[::-1]]

    def reduce(r):
        Vr = V[:, :r]
        A = Vr.T @ (lam[:, None] * Vr)
        mu, U = np.linalg.eigh(0.5 * (A + A.T))
        coef = sign * (U.T @ (Vr.T @ b)) ** 2
        mu = np.clip(mu, lam.min(), lam.max())
        return mu, coef

    cache = {}

    def err_r(r):
        if r not in cache:
            mu, coef = reduce(r)
            cache[r] = (l1(mu, coef, grid_k, grid_q, w_grid), mu, coef)
        return cache[r][0]

    if err_r(n_nodes) > target:
        raise ValueError(
            f"`tol` {tol:g} is below what the sum-of-exponentials tail reaches for order "
            f"{order} (l1 error {err_r(n_nodes):.2g}); use tol >= 1e-12"
        )
    lo, hi = 0, n_nodes  # err(lo) > target >= err(hi); error decreases with r in practice
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if err_r(mid) <= target:
            hi = mid
        else:
            lo = mid
    err, mu, coef = cache[hi]
    order_idx = np.argsort(mu)
    return finish(mu[order_idx].copy(), coef[order_idx].copy(), err, n_nodes)


def soe_tail(order: float, L: int = 8, tol: float = 1e-9, horizon: int = 10**7) -> SOETail:
    r"""Sum-of-exponentials approximation of the GL weights ``w_k``, ``L <= k <= horizon``.

    Construction (cached per argument tuple, ~10-100 ms):

    1. the exact integral representation, for ``k > order``,
       ``w_k = -(sin(pi g)/pi) int_0^inf exp(-u (k - g)) (1 - exp(-u))^g du``
       (from ``Gamma(k-g)/Gamma(k+1) = B(k-g, g+1)/Gamma(g+1)`` and
       ``Gamma(-g) Gamma(1+g) = -pi/sin(pi g)``), discretised by the trapezoidal rule in
       ``s = log u`` with step 0.25 on a range set by ``L``, ``tol`` and ``horizon`` --
       ``w_k ~= sum_j a_j exp(-u_j)^k``, geometric convergence (McLean 2018);
    2. finite-horizon balanced truncation of that diagonal system to the smallest order ``p``
       whose measured l1 error ``sum_{k=L}^{horizon} |w_hat_k - w_k|`` (against exact weights)
       is at most ``(tol - 1e-13) / 1.25``. Because the realisation is symmetric the reduced
       system is again a real SOE with one-signed weights and decay factors in (0, 1).

    Parameters
    ----------
    order : float
        In ``(0, 2)``.
    L : int, optional
        First lag to represent, ``>= 2`` (for order > 1, ``w_1 < 0`` does not share the tail's
        sign and the representation needs ``k > order``).
    tol : float, optional
        Target l1 error in units of ``h^{-order} max|f|``; ``>= 1e-12`` is reachable.
    horizon : int, optional
        Largest lag covered by the bound, ``>= L``.

    Returns
    -------
    SOETail

    Raises
    ------
    ValueError
        Bad arguments, or ``tol`` below what the construction reaches.

    References
    ----------
    McLean (2018); Jiang, Zhang, Zhang, Zhang (2017); Antoulas (2005), Ch. 7.
    """
    order = _check_order(order)
    L = _check_int(L, "L", 2)
    tol = _check_tol(tol, 1e-9)
    if tol < 1e-12:
        raise ValueError(f"`tol` must be >= 1e-12 for the sum-of-exponentials tail, got {tol!r}")
    horizon = _check_int(horizon, "horizon", L)
    if horizon > 10**12:
        raise ValueError(f"`horizon` must be <= 1e12, got {horizon!r}")
    return _soe_tail_cached(order, L, tol, horizon)
