r"""Grünwald–Letnikov fractional derivatives: weights, offline and streaming evaluation.

The sliding variable of the controller, ``r = D^{alpha+1} e + e_dot + A e`` (3.1) with
``0 < alpha < 1``, needs a fractional derivative of order ``gamma = alpha + 1`` in ``(1, 2)``
of the tracking error, sampled on the control grid ``t_n = n h``. The paper evaluates it with
the Grünwald–Letnikov (GL) sum (Section 5, ref. [25] = Podlubny 1999)

.. math::

    D^\gamma f(t_n) \approx h^{-\gamma} \sum_{k=0}^{n} w_k f(t_{n-k}),
    \qquad w_0 = 1,\ w_k = w_{k-1}\Bigl(1 - \frac{\gamma + 1}{k}\Bigr),

i.e. ``w_k = (-1)^k binom(gamma, k)``, the coefficients of ``(1 - z)^gamma``. Orders in
``(0, 1)`` are supported as well, and order exactly 1 (the backward difference) is accepted.

This module offers

* :func:`gl_weights`, :func:`lubich_weights` -- first-order GL and second-order (BDF2)
  convolution-quadrature weights;
* :func:`gl_derivative` -- offline derivative of a whole sampled signal by zero-padded FFT
  convolution (correct on every grid point, unlike a circular convolution);
* :class:`StreamingDerivative` -- causal, one-sample-at-a-time, batch-shaped evaluation with
  three memory strategies: ``"full"`` (exact, O(n) per step), ``"short"`` (Podlubny's
  short-memory principle, O(window) per step) and ``"fast"`` (exact local window plus a
  compressed sum-of-exponentials tail, O(p) per step with bounded memory);
* :func:`podlubny_window`, :func:`short_memory_bound` and :func:`soe_tail` -- the error
  bookkeeping behind the approximate methods, public so that tests and benchmarks can
  inspect it.

Error unit of the approximate streaming methods
-----------------------------------------------
For ``"short"`` and ``"fast"`` the stated bound (attribute ``error_bound``, dimensionless) means

.. math::

    |D^\gamma_{\mathrm{approx}} f(t_n) - D^\gamma_{\mathrm{GL}} f(t_n)|
    \le \mathtt{error\_bound} \cdot h^{-\gamma} \max_{k \le n} |g_k|

for every step ``n`` (up to ``horizon`` for ``"fast"``) and every channel, where ``g`` is the
signal the GL sum is applied to (``f`` itself for ``initial="none"``, ``f - f(0) - t f'(0)``
for ``initial="caputo"``). Both methods are linear in ``g``; the bound is the l1 norm of the
difference between the approximate and the exact weight sequences, so it is attained (up to
the sign pattern) by the worst-case bounded signal and is not a loose estimate.

Initial-condition handling
--------------------------
``initial="none"`` is the raw GL sum, the discrete Riemann–Liouville derivative with lower
terminal ``t = 0`` that the paper states. For a signal with ``f(0) != 0`` it carries the term
``f(0) t^{-gamma} / Gamma(1 - gamma)`` and its first output is exactly ``h^{-gamma} f(0)``
(a torque spike in the controller). ``initial="caputo"`` applies the same sum to
``f - f(0) - t f'(0)`` (the rate term only for order > 1), which is the Caputo derivative
and stays bounded at ``t = 0``.

Batch-size independence
-----------------------
:class:`StreamingDerivative` treats every element of its sample shape as an independent
channel, and a channel's output is identical to the last bit whatever the other channels
are and how many there are: a Monte Carlo run computed inside a batch of ``B`` runs equals
the same run computed alone. Every sum over time (and over the exponential modes of
``"fast"``) uses a summation order fixed by construction per channel instead of BLAS, whose
blocking depends on the array shape; see the notes of :class:`StreamingDerivative`.
:meth:`~StreamingDerivative.update_block` agrees with repeated
:meth:`~StreamingDerivative.update` to rounding (and is batch-size independent as well).

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots
   via H-infinity-based adaptive fractional-order sliding mode controller", Mathematical
   Modelling and Control 5(1):121-130, 2025, doi:10.3934/mmc.2025009, eq. (3.1), Section 5.
.. [2] I. Podlubny, *Fractional Differential Equations*, Academic Press, 1999, Sections 2.2
   (GL definition) and 7.3 (short-memory principle).
.. [3] C. Lubich, "Discretized fractional calculus", SIAM J. Math. Anal. 17(3):704-719, 1986
   (BDF2 convolution quadrature and its convergence for ``t^beta``).
.. [4] J. C. P. Miller, in D. E. Knuth, *The Art of Computer Programming* vol. 2, 3rd ed.,
   Section 4.7 (power of a power series by the recursion ``a_0 n b_n = sum ((g+1)k - n) a_k
   b_{n-k}``).
.. [5] W. McLean, "Exponential sum approximations for t^{-beta}", in *Contemporary
   Computational Mathematics*, Springer 2018, pp. 911-930 (trapezoidal rule after ``u = e^s``).
.. [6] S. Jiang, J. Zhang, Q. Zhang, Z. Zhang, "Fast evaluation of the Caputo fractional
   derivative and its applications to fractional diffusion equations", Commun. Comput. Phys.
   21(3):650-678, 2017 (sum-of-exponentials history with an exact local window).
.. [7] A. C. Antoulas, *Approximation of Large-Scale Dynamical Systems*, SIAM 2005, Ch. 7
   (balanced truncation; for state-space-symmetric systems it is an orthogonal projection).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from numbers import Integral, Real

import numpy as np
from scipy import fft as _sfft
from scipy.special import gamma as _gamma
from scipy.special import poch as _poch

from fosmc.kernels import fractional as _k

__all__ = [
    "SOETail",
    "StreamingDerivative",
    "gl_derivative",
    "gl_weights",
    "lubich_weights",
    "podlubny_window",
    "short_memory_bound",
    "soe_tail",
]

_METHODS = ("full", "short", "fast")
_INITIALS = ("none", "caputo")
_WEIGHT_KINDS = ("gl", "lubich2")
_EPS = np.finfo(np.float64).eps
_isfinite = math.isfinite

#: Largest window :func:`podlubny_window` will return (2**20 samples = 17.5 min at 1 kHz).
DEFAULT_MAX_WINDOW = 2**20


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _real(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"`{name}` must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return value


def _check_order(order) -> float:
    if isinstance(order, bool) or not isinstance(order, Real) or not 0.0 < float(order) < 2.0:
        raise ValueError(f"`order` must lie in (0, 2), got {order!r}")
    return float(order)


def _check_h(h) -> float:
    if isinstance(h, bool) or not isinstance(h, Real) or not (math.isfinite(h) and h > 0):
        raise ValueError(f"`h` must be a positive finite number, got {h!r}")
    return float(h)


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_choice(value, name: str, choices) -> str:
    if value not in choices:
        options = ", ".join(repr(c) for c in choices)
        raise ValueError(f"`{name}` must be one of {options}, got {value!r}")
    return value


def _check_tol(tol, default: float) -> float:
    if tol is None:
        return default
    if isinstance(tol, bool) or not isinstance(tol, Real) or not (0.0 < float(tol) < 1.0):
        raise ValueError(f"`tol` must lie in (0, 1), got {tol!r}")
    return float(tol)


# --------------------------------------------------------------------------------------------
# weights
# --------------------------------------------------------------------------------------------
def gl_weights(order: float, n: int) -> np.ndarray:
    r"""Grünwald–Letnikov weights ``w_0, ..., w_{n-1}``.

    ``w_0 = 1`` and ``w_k = w_{k-1} (1 - (order + 1)/k)``, i.e. ``w_k = (-1)^k binom(order, k)``,
    the Taylor coefficients of ``(1 - z)^order``.

    Parameters
    ----------
    order : float
        Any finite real order (negative orders give fractional-integral weights). The
        partial sums of the weights of order ``g`` are the weights of order ``g - 1``.
    n : int
        Number of weights, ``n >= 0``.

    Returns
    -------
    ndarray, shape (n,)

    Notes
    -----
    The product recursion is evaluated with :func:`numpy.cumprod`, which performs exactly the
    sequential recursion (no Gamma-function ratios, so no overflow or cancellation).

    References
    ----------
    Podlubny (1999), eq. (2.54) and Section 7.3.
    """
    order = _real(order, "order")
    n = _check_int(n, "n", 0)
    w = np.empty(n)
    if n:
        w[0] = 1.0
        if n > 1:
            np.cumprod(1.0 - (order + 1.0) / np.arange(1.0, n), out=w[1:])
    return w


@lru_cache(maxsize=32)
def _lubich_weights_cached(order: float, n: int) -> np.ndarray:
    # Miller's recursion for b = a^g with a(z) = 3/2 - 2 z + z^2/2 (only a_0, a_1, a_2 != 0):
    #   a_0 j b_j = ((g+1) - j) a_1 b_{j-1} + (2(g+1) - j) a_2 b_{j-2}.
    # Forward-stable: the characteristic roots of the limiting recurrence are 1 (the wanted,
    # algebraically decaying solution) and 1/3 (parasitic, decays geometrically).
    b = [0.0] * n
    if n:
        b[0] = 1.5**order
    if n > 1:
        b[1] = -2.0 * order * b[0] / 1.5
    g1 = order + 1.0
    for j in range(2, n):
        b[j] = (-2.0 * (g1 - j) * b[j - 1] + 0.5 * (2.0 * g1 - j) * b[j - 2]) / (1.5 * j)
    out = np.array(b, dtype=np.float64)
    out.flags.writeable = False
    return out


def lubich_weights(order: float, n: int) -> np.ndarray:
    r"""Second-order (BDF2) convolution-quadrature weights of Lubich (1986).

    The weights are the Taylor coefficients of ``(3/2 - 2 z + z^2/2)^order``, the BDF2
    generating function raised to ``order``; ``h^{-order} sum_k b_k f_{n-k}`` is a
    second-order approximation of ``D^order f(t_n)`` for functions vanishing smoothly enough
    at ``t = 0`` (e.g. ``t^3``), without starting corrections.

    Parameters
    ----------
    order : float
        Any finite real order.
    n : int
        Number of weights, ``n >= 0``.

    Returns
    -------
    ndarray, shape (n,)
        A fresh (writeable) array.

    Notes
    -----
    Computed with J. C. P. Miller's power-series recursion (not by an FFT of the sampled
    generating function), which here is a three-term recurrence and forward stable. It costs a
    Python loop of ``n`` iterations (about 0.3 us each); results are cached per ``(order, n)``.

    References
    ----------
    C. Lubich, SIAM J. Math. Anal. 17(3):704-719, 1986; Knuth, TAOCP vol. 2, Section 4.7.
    """
    order = _real(order, "order")
    n = _check_int(n, "n", 0)
    return _lubich_weights_cached(order, n).copy()


def _weights(kind: str, order: float, n: int) -> np.ndarray:
    if kind == "gl":
        return gl_weights(order, n)
    return _lubich_weights_cached(order, n)


def _gl_weight_at(order: float, k: np.ndarray) -> np.ndarray:
    """GL weights at (large) indices ``k > order`` in closed form.

    ``w_k = Gamma(k - g) / (Gamma(-g) Gamma(k + 1)) = 1 / (Gamma(-g) poch(k - g, g + 1))``;
    for ``k >= 3e4`` :func:`scipy.special.poch` keeps full relative accuracy (checked against
    mpmath in the tests), where differences of log-Gamma values would lose ~8 digits.
    """
    k = np.asarray(k, dtype=np.float64)
    if order == 1.0:
        return np.zeros_like(k)
    return 1.0 / (_gamma(-order) * _poch(k - order, order + 1.0))


# --------------------------------------------------------------------------------------------
# offline derivative
# --------------------------------------------------------------------------------------------
def _causal_convolve(w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``y_n = sum_{k<=n} w_k x_{n-k}`` along axis 0 for ``n < len(x)``.

    Zero-padded to at least ``2n - 1`` points so that the FFT product is a linear, not a
    circular, convolution (the defect of differint's ``GL``).
    """
    n = x.shape[0]
    if n <= 64:
        # tiny grids: a direct sum is exact to rounding and cheaper than an FFT
        y = np.zeros_like(x)
        for k in range(n):
            y[k:] += w[k] * x[: n - k]
        return y
    nfft = _sfft.next_fast_len(2 * n - 1, real=True)
    wf = _sfft.rfft(w[:n], nfft)
    xf = _sfft.rfft(x, nfft, axis=0)
    xf *= wf.reshape((-1,) + (1,) * (x.ndim - 1))
    return _sfft.irfft(xf, nfft, axis=0)[:n]


def gl_derivative(
    f,
    order: float,
    h: float,
    *,
    axis: int = 0,
    initial: str = "none",
    initial_rate=None,
    weights: str = "gl",
) -> np.ndarray:
    r"""Fractional derivative of a whole uniformly sampled signal.

    Computes ``y_n = h^{-order} sum_{k=0}^{n} w_k g_{n-k}`` for every ``n`` at once by a
    zero-padded FFT convolution, where ``g = f`` (``initial="none"``) or
    ``g = f - f(0) - t f'(0)`` (``initial="caputo"``, the rate term only for order > 1).

    Parameters
    ----------
    f : array_like, shape (..., n, ...)
        Samples ``f(t_0), ..., f(t_{n-1})`` with ``t_k = k h`` along ``axis``; every other axis
        is an independent channel. Must be finite.
    order : float
        Derivative order in ``(0, 2)``; order 1 is accepted (backward difference for
        ``weights="gl"``, BDF2 for ``"lubich2"``).
    h : float
        Sample spacing, positive.
    axis : int, optional
        Time axis of ``f``.
    initial : {"none", "caputo"}, optional
        ``"none"``: raw GL sum, the discrete Riemann–Liouville derivative of the paper.
        ``"caputo"``: the sum applied to ``f - f(0) - t f'(0)``, i.e. the Caputo derivative.
    initial_rate : array_like, optional
        ``f'(0)``, broadcastable to the channel shape (``f`` without ``axis``). Used only for
        ``initial="caputo"`` and order > 1. If omitted it is estimated from the samples by the
        second-order one-sided difference ``(-3 f_0 + 4 f_1 - f_2) / (2 h)`` (first-order
        difference when only two samples exist); its O(h^2) error contributes
        ``O(h^2 t^{1-order})`` to the result.
    weights : {"gl", "lubich2"}, optional
        First-order GL weights (:func:`gl_weights`) or second-order BDF2 convolution
        quadrature weights (:func:`lubich_weights`).

    Returns
    -------
    ndarray
        Same shape as ``f``.

    Notes
    -----
    Accuracy: for ``g(t) = t^beta`` the GL error at ``t_n`` is ``-(order h / 2) D^{order+1}
    g(t_n) + O(h^2)`` for ``t_n >> h``, and the scale-invariant bound ``|error_n| <= C h
    t_n^{beta - order - 1}`` holds on the whole grid ``n >= 1``; so first-order GL is
    uniformly O(h) only when ``beta >= order + 1`` (after the Caputo correction, ``beta`` is
    the leading power of the corrected signal). The FFT adds a rounding error of about
    ``1e-16 h^{-order} max|g|``.

    Raises
    ------
    ValueError
        Bad ``order``, ``h``, ``initial``, ``weights``, ``axis``, empty or non-finite ``f``.

    References
    ----------
    Podlubny (1999), Sections 2.2 and 7.2; Lubich (1986) for ``"lubich2"``.
    """
    order = _check_order(order)
    h = _check_h(h)
    _check_choice(initial, "initial", _INITIALS)
    _check_choice(weights, "weights", _WEIGHT_KINDS)
    x = np.asarray(f, dtype=np.float64)
    if x.ndim == 0:
        raise ValueError("`f` must have at least one (time) axis, got a scalar")
    if isinstance(axis, bool) or not isinstance(axis, Integral) or not -x.ndim <= axis < x.ndim:
        raise ValueError(f"`axis` must be an integer in [{-x.ndim}, {x.ndim}), got {axis!r}")
    x = np.moveaxis(x, axis, 0)
    n = x.shape[0]
    if n == 0:
        raise ValueError("`f` must contain at least one sample along `axis`, got 0")
    if not np.isfinite(x).all():
        raise ValueError("`f` contains non-finite values")
    if initial == "caputo":
        x = x - x[0]
        if order > 1.0 and n > 1:
            if initial_rate is None:
                if n >= 3:
                    rate = (4.0 * x[1] - x[2]) / (2.0 * h)  # x[0] == 0 after the shift
                else:
                    rate = x[1] / h
            else:
                rate = np.asarray(initial_rate, dtype=np.float64)
                try:
                    rate = np.broadcast_to(rate, x.shape[1:])
                except ValueError:
                    raise ValueError(
                        f"`initial_rate` must broadcast to the channel shape {x.shape[1:]}, "
                        f"got shape {rate.shape}"
                    ) from None
                if not np.isfinite(rate).all():
                    raise ValueError("`initial_rate` contains non-finite values")
            t = (np.arange(n) * h).reshape((-1,) + (1,) * (x.ndim - 1))
            x = x - t * rate
    w = _weights(weights, order, n)
    y = _causal_convolve(w, x)
    y *= h ** (-order)
    return np.moveaxis(y, 0, axis)


# --------------------------------------------------------------------------------------------
# short memory
# --------------------------------------------------------------------------------------------
def _partial_sum_abs(order: float, N: np.ndarray) -> np.ndarray:
    # |s_N| with s_N = sum_{k<=N} w_k = Gamma(N+1-g)/(Gamma(1-g) Gamma(N+1)), the GL weight of
    # order g-1 (exact closed form; Gamma(1-g) = inf at g = 1 gives 0, as it should).
    N = np.asarray(N, dtype=np.float64)
    return np.abs(1.0 / (_gamma(1.0 - order) * _poch(N + 1.0 - order, order)))


def short_memory_bound(order: float, window: int) -> float:
    r"""Exact l1 norm of the GL weights dropped by a window of ``window`` samples.

    A window keeps lags ``0, ..., window - 1``. For ``0 < order < 2`` and ``N >= 1`` the
    tail weights ``w_k, k > N`` all have one sign and sum to ``-s_N`` (the weights sum to
    zero), so ``sum_{k >= window} |w_k| = |s_{window-1}|`` exactly, where
    ``s_N = sum_{k<=N} w_k`` is the GL weight of order ``order - 1``. Asymptotically
    ``|s_N| ~ N^{-order} / |Gamma(1 - order)|``.

    Parameters
    ----------
    order : float
        In ``(0, 2)``.
    window : int
        ``>= 2``.

    Returns
    -------
    float
        The bound in units of ``h^{-order} max|f|`` (see the module docstring).

    References
    ----------
    Podlubny (1999), Section 7.3 (short-memory principle).
    """
    order = _check_order(order)
    window = _check_int(window, "window", 2)
    return float(_partial_sum_abs(order, window - 1))


def podlubny_window(order: float, tol: float = 1e-6, *, max_window: int = DEFAULT_MAX_WINDOW) -> int:
    r"""Smallest short-memory window whose truncation error is at most ``tol``.

    Returns the smallest ``W >= 2`` with :func:`short_memory_bound` ``(order, W) <= tol``,
    i.e. ``|D_short - D_GL| <= tol h^{-order} max|f|`` at every step.

    Parameters
    ----------
    order : float
        In ``(0, 2)``.
    tol : float, optional
        Bound in units of ``h^{-order} max|f|`` (independent of ``h``).
    max_window : int, optional
        Cap on the returned window.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If the window would exceed ``max_window``. The required window grows like
        ``(tol |Gamma(1 - order)|)^{-1/order}``: for order 1.5 and ``tol = 1e-6`` it is about
        4300 samples, for order 0.5 about 3e11, so small orders need ``method="fast"``.

    References
    ----------
    Podlubny (1999), Section 7.3.
    """
    order = _check_order(order)
    tol = _check_tol(tol, 1e-6)
    max_window = _check_int(max_window, "max_window", 2)
    if _partial_sum_abs(order, max_window - 1) > tol:
        need = (tol * abs(_gamma(1.0 - order))) ** (-1.0 / order)
        raise ValueError(
            f"the short-memory window for order {order} and `tol` {tol:g} would be about "
            f"{need:.3g} samples, more than `max_window` = {max_window} (bound at max_window: "
            f"{float(_partial_sum_abs(order, max_window - 1)):.3g}); use a larger `tol`, an "
            f"explicit `window`, or method='fast'"
        )
    lo, hi = 1, max_window - 1  # |s_lo| > tol >= |s_hi| unless lo already satisfies it
    if _partial_sum_abs(order, lo) <= tol:
        return 2
    while hi - lo > 1:  # |s_N| decreases strictly in N >= 1 (ratio |1 - order/N| < 1)
        mid = (lo + hi) // 2
        if _partial_sum_abs(order, mid) <= tol:
            hi = mid
        else:
            lo = mid
    return hi + 1


# --------------------------------------------------------------------------------------------
# sum-of-exponentials tail
# --------------------------------------------------------------------------------------------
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
        return np.exp(np.multiply.outer(k - self.L, np.log(self.lam))) @ self.coef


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


# --------------------------------------------------------------------------------------------
# streaming
# --------------------------------------------------------------------------------------------
class StreamingDerivative:
    r"""Causal fractional derivative of a batch-shaped signal, one sample at a time.

    ``update(f_n)`` pushes the sample ``f(t_n)``, ``t_n = n h``, and returns
    ``D^order f(t_n) ~= h^{-order} sum_{k=0}^{n} w_k g_{n-k}`` with the GL weights ``w_k``
    (:func:`gl_weights`) and ``g = f`` or ``g = f - f(0) - t f'(0)`` (``initial="caputo"``).

    Parameters
    ----------
    order : float
        Derivative order in ``(0, 2)`` (order 1 accepted: backward difference). The
        controller uses ``alpha + 1`` in ``(1, 2)`` (eq. 3.1).
    h : float
        Sample spacing (control period), positive.
    shape : int or tuple of int
        Per-sample shape, e.g. ``(B, 2)`` with the batch axis first; every element is an
        independent channel. ``()`` is a single scalar channel.
    method : {"full", "short", "fast"}, optional
        ``"full"``: exact GL sum over all past samples, O(n) work per step, history in a
        buffer that grows by doubling (``error_bound = 0``).
        ``"short"``: Podlubny's short-memory principle, only the last ``window`` samples;
        ``error_bound = short_memory_bound(order, window)`` exactly (see below).
        ``"fast"``: the last ``window + phase`` lags exact, older lags through a compressed
        sum of ``p`` exponentials (:func:`soe_tail`), advanced in blocks of ``block`` steps.
        Bounded memory, O(p + window + block) work per step, ``error_bound <= tol`` for
        ``n <= horizon``.
    initial : {"none", "caputo"}, optional
        ``"none"``: raw GL (Riemann–Liouville) sum, as in the paper; its first output is
        ``h^{-order} f(0)``. ``"caputo"``: the sum is applied to ``f - f(0) - t f'(0)``
        (rate term only for order > 1), the Caputo derivative, bounded at ``t = 0``.
    tol : float, optional
        ``"short"`` with ``window=None``: the window is the smallest meeting ``tol``
        (:func:`podlubny_window`, default 1e-6, capped at ``max_window``). ``"fast"``: target
        bound, default 1e-9. Ignored by ``"full"``. Unit: see ``error_bound``.
    window : int, optional
        ``"short"``: number of samples kept (>= 2); if given, ``tol`` is ignored.
        ``"fast"``: exact local lags ``L`` before the exponentials take over (>= 2,
        default 8).
    horizon : int, optional
        ``"fast"`` only: number of steps the bound is guaranteed for (default 1e7, i.e.
        2.8 h at 1 kHz); p grows by about 2 per decade of horizon. Beyond it the bound no
        longer holds and the error grows with the unrepresented tail
        (:attr:`SOETail.l1_error_10x` is the l1 error up to 10 horizons). For order 1.2-1.9
        it stays near ``tol`` (order 1.5, tol 1e-9: 5.4e-10 at 1e8 steps); for orders < 1 the
        GL weights decay slowly and it grows: order 0.9 1e-8, order 0.5 1e-5, order 0.3
        2e-4 at 1e8 steps. At any step count the total error is at most
        ``error_bound + soe.beyond_horizon`` (see :class:`SOETail`).
    block : int, optional
        ``"fast"`` only: number of steps between mode updates ``K`` (default 16, whatever the
        number of channels: the phase within a block decides which lags are exact, so a
        channel-dependent default would make results depend on the batch size).
    max_window : int, optional
        ``"short"`` only: cap for the automatic window (default 2**20).
    initial_value : array_like, optional
        ``f(0)`` for ``initial="caputo"``, broadcastable to ``shape``; default: the first
        sample pushed.
    initial_rate : array_like, optional
        ``f'(0)`` for ``initial="caputo"``, broadcastable to ``shape``; REQUIRED when
        order > 1 (here or in :meth:`reset`), ignored otherwise.

    Attributes
    ----------
    order, h, shape, method, initial : as given (``shape`` normalised to a tuple)
    n : int
        Number of samples pushed since the last reset.
    memory : int
        Floats of history/state stored per channel (excluding shared constants such as the
        weights and the scratch for the fixed-order sums, see *Cost*): ``"full"`` the history
        capacity (>= n), ``"short"`` the window buffer, ``"fast"`` ``p + window - 1 + block``
        (modes, last samples of the previous block, current block).
    error_bound : float
        Dimensionless bound ``B``: ``|this - full GL| <= B h^{-order} max_{k<=n} |g_k|`` at
        every step ``n`` (``n <= horizon`` for ``"fast"``) and every channel. 0 for
        ``"full"``.
    window, block, p, horizon, tol : int or None
        Method parameters actually used (``p`` = number of exponentials, 0 unless "fast").
    soe : SOETail or None
        The tail approximation used by ``"fast"``.

    Notes
    -----
    *Return values.* :meth:`update` returns a fresh array of ``shape`` each call (it is
    produced by the final sum anyway, so this costs nothing extra); :meth:`update_block`
    returns a fresh array of ``(K, *shape)``.

    *Batch-size independence.* Every channel is computed with a summation order fixed by
    construction, so a channel's output is bit-for-bit the same whatever the other channels
    are, how many there are and how the sample shape groups them (``(7, 2)``, ``(1, 2)``,
    ``(14,)``, ``()``), for :meth:`update` and for :meth:`update_block` alike: run ``b`` of a
    Monte Carlo batch equals the same run computed alone. No sum goes through BLAS (whose
    ``dot``/``gemv``/``gemm`` blocking depends on the shape). ``"full"`` and ``"short"``
    store the history channel-major and sum each channel's products by numpy's pairwise
    summation along the contiguous time axis (the order depends only on the length);
    ``"fast"`` stores it time-major and sums row after row along axis 0 (a sequential sum
    per channel; one channel is padded to two columns internally so numpy does not switch
    to pairwise summation); the FFT paths of ``update_block`` transform one channel at a
    time. The tests check this with ``np.array_equal`` for batch sizes 1 to 1000.

    *Cost.* One numpy call is ~0.2-0.5 us here; ``update`` of ``"fast"`` uses four: the
    finite check ``math.isfinite(x @ x)`` (NaN and inf propagate through ``x . x`` without
    raising floating-point warnings; ~0.35 us against ~2 us for ``np.isfinite(x).all()``;
    finite samples beyond ~1e154 in magnitude overflow it and are rejected too; the check
    does not touch the result), the store into the buffer, and one elementwise multiply and
    one row-by-row sum over the ``p`` modes and the ``window + phase`` exact lags. Every
    ``block`` steps the modes advance, ``S <- lam^K S + sum_i lam^(K-1-i) x_i``, by one
    elementwise product of shape (K, p, channels) and one sum over its first axis. The
    fixed-order sums cost more than BLAS did (no fused multiply-add, one extra pass over the
    products): ``"fast"`` about 2x per update on one channel and 4-7x per channel at 1000
    channels (more on a loaded machine), ``"full"``/``"short"`` 2-5x; see ``BENCHMARKS.md``.
    Scratch: ``"full"`` and ``"short"`` up to 2 MiB of products; ``"fast"`` keeps its weights
    broadcast to the channel count (about 950 floats per channel, up to 1024 channels) and
    (K + 1) p floats per channel of products.

    *Why the blocked "fast" scheme is exact to the stated bound.* At phase ``m`` of a block
    the local sum covers lags ``0 .. window - 1 + m`` with exact weights and the
    modes hold all older samples, so the approximation error is
    ``sum_{k >= window + m} (w_hat_k - w_k) g_{n-k}``, bounded by the l1 tail error of the
    SOE from lag ``window`` on.

    *Copies.* :meth:`copy` deep-copies the state; ``copy.deepcopy`` and pickling also work.

    References
    ----------
    Podlubny (1999), Sections 2.2, 7.3; Jiang et al. (2017); McLean (2018); Antoulas (2005).

    Examples
    --------
    >>> d = StreamingDerivative(1.5, 1e-3, (4, 2), method="fast", initial="caputo",
    ...                         initial_rate=np.zeros((4, 2)))
    >>> y = d.update(np.ones((4, 2)))
    >>> y.shape
    (4, 2)
    """

    def __new__(cls, *args, **kwargs):
        if cls is StreamingDerivative:
            method = kwargs.get("method", args[3] if len(args) > 3 else "full")
            _check_choice(method, "method", _METHODS)
            cls = {"full": _FullMemory, "short": _ShortMemory, "fast": _FastSOE}[method]
        return object.__new__(cls)

    def __init__(
        self,
        order: float,
        h: float,
        shape,
        method: str = "full",
        initial: str = "none",
        tol: float | None = None,
        window: int | None = None,
        horizon: int | None = None,
        *,
        block: int | None = None,
        max_window: int = DEFAULT_MAX_WINDOW,
        initial_value=None,
        initial_rate=None,
    ):
        self.order = _check_order(order)
        self.h = _check_h(h)
        self.shape = self._check_shape(shape)
        self.method = _check_choice(method, "method", _METHODS)
        self.initial = _check_choice(initial, "initial", _INITIALS)
        self._C = int(np.prod(self.shape, dtype=np.int64))
        self._flat = self.shape == (self._C,)
        self._scale = self.h ** (-self.order)
        # store mode: 0 raw, 1 subtract f(0), 2 subtract f(0) + t f'(0)
        self._mode = 0 if self.initial == "none" else (2 if self.order > 1.0 else 1)
        self._x0_default = self._channel_vector(initial_value, "initial_value")
        self._rate_default = self._channel_vector(initial_rate, "initial_rate")
        if self._mode == 2 and self._rate_default is None:
            self._missing_rate()
        self.window = None
        self.block = None
        self.p = 0
        self.horizon = None
        self.tol = None
        self.soe = None
        self.error_bound = 0.0
        self._configure(tol=tol, window=window, horizon=horizon, block=block, max_window=max_window)
        self.reset()

    # ---- shared helpers --------------------------------------------------------------------
    @staticmethod
    def _check_shape(shape) -> tuple:
        if isinstance(shape, Integral) and not isinstance(shape, bool):
            shape = (shape,)
        try:
            shape = tuple(shape)
        except TypeError:
            raise ValueError(f"`shape` must be an int or a tuple of ints, got {shape!r}") from None
        if not all(isinstance(s, Integral) and not isinstance(s, bool) and s >= 1 for s in shape):
            raise ValueError(f"`shape` must contain positive integers, got {shape!r}")
        return tuple(int(s) for s in shape)

    def _channel_vector(self, value, name):
        if value is None:
            return None
        arr = np.asarray(value, dtype=np.float64)
        try:
            arr = np.broadcast_to(arr, self.shape)
        except ValueError:
            raise ValueError(
                f"`{name}` must broadcast to shape {self.shape}, got shape {arr.shape}"
            ) from None
        if not np.isfinite(arr).all():
            raise ValueError(f"`{name}` contains non-finite values")
        return arr.reshape(self._C).copy()

    def _missing_rate(self):
        raise ValueError(
            f"`initial_rate` is required for initial='caputo' with order > 1 (order "
            f"{self.order}): pass f'(0) as `initial_rate` to the constructor or to reset()"
        )

    def _bad_shape(self, x):
        raise ValueError(f"`sample` must have shape {self.shape}, got {np.shape(x)}")

    def _bad_value(self):
        raise ValueError("`sample` contains non-finite values")

    def reset(self, initial_value=None, initial_rate=None) -> None:
        """Start over with no samples seen.

        Parameters
        ----------
        initial_value : array_like, optional
            ``f(0)`` for ``initial="caputo"``; default: the constructor's value, else the first
            sample pushed after the reset.
        initial_rate : array_like, optional
            ``f'(0)`` for ``initial="caputo"`` and order > 1; default: the constructor's value.
            A ``ValueError`` is raised if neither is available.
        """
        x0 = self._channel_vector(initial_value, "initial_value")
        rate = self._channel_vector(initial_rate, "initial_rate")
        self._x0 = x0 if x0 is not None else (
            None if self._x0_default is None else self._x0_default.copy())
        self._rate = rate if rate is not None else self._rate_default
        if self._mode == 2 and self._rate is None:
            self._missing_rate()
        # kernel arguments: f(0) and h f'(0) per channel (zeros where the mode does not use them)
        self._hr = np.zeros(self._C) if self._mode != 2 else self.h * self._rate
        self.n = 0
        self._reset_state()

    def _f0(self, first_sample):
        """f(0) per channel for the kernels: the given initial value or the first sample."""
        if self._mode and self._x0 is None:
            self._x0 = np.array(first_sample, dtype=np.float64).reshape(self._C)
        return self._x0 if self._x0 is not None else self._ZERO_C(self._C)

    @staticmethod
    def _ZERO_C(C):
        return np.zeros(C)

    def _validate_block(self, samples) -> np.ndarray:
        X = np.asarray(samples, dtype=np.float64)
        if X.ndim < 1 or X.shape[1:] != self.shape:
            raise ValueError(
                f"`samples` must have shape (K, {', '.join(map(str, self.shape))}"
                f"{',' if len(self.shape) == 1 else ''}), got {X.shape}"
            )
        if not np.isfinite(X).all():
            raise ValueError("`samples` contains non-finite values")
        return np.ascontiguousarray(X.reshape(X.shape[0], self._C))

    def _validate_sample(self, sample) -> np.ndarray:
        x = np.asarray(sample, dtype=np.float64)
        if x.shape != self.shape:
            self._bad_shape(sample)
        xf = np.ascontiguousarray(x.reshape(self._C))
        if not _isfinite(xf.dot(xf)):  # NaN/inf propagate through x.x without FP flags
            self._bad_value()
        return xf

    def update(self, sample) -> np.ndarray:  # pragma: no cover - overridden
        """Push ``f(t_n)`` (array of ``shape``) and return ``D^order f(t_n)`` (fresh array)."""
        raise NotImplementedError

    def update_block(self, samples) -> np.ndarray:  # pragma: no cover - overridden
        """Push ``K`` samples, shape ``(K, *shape)``; return the ``K`` derivatives.

        Equal to ``K`` calls of :meth:`update` up to rounding, vectorised (``"full"`` and
        ``"short"`` use FFT convolution for long blocks; ``initial="caputo"`` shifts the block
        in one go instead of accumulating the offset step by step). For ``"fast"`` with
        ``initial="none"`` the bits are those of :meth:`update`. Either way each channel's
        result does not depend on the batch size (see the class notes).
        """
        raise NotImplementedError

    # state handling for copy/pickle: views into buffers are rebuilt, not copied
    _VIEW_ATTRS: tuple = ()

    def __getstate__(self):
        state = self.__dict__.copy()
        for name in self._VIEW_ATTRS:
            state.pop(name, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._build_views()

    def _build_views(self):
        pass

    def copy(self) -> "StreamingDerivative":
        """Deep copy of the complete state (for checkpoint/replay)."""
        import copy as _copy

        new = object.__new__(type(self))
        new.__setstate__(_copy.deepcopy(self.__getstate__()))
        return new

    def __repr__(self):
        extra = ""
        if self.method == "short":
            extra = f", window={self.window}"
        elif self.method == "fast":
            extra = f", window={self.window}, block={self.block}, p={self.p}, horizon={self.horizon}"
        return (
            f"StreamingDerivative(order={self.order}, h={self.h}, shape={self.shape}, "
            f"method={self.method!r}, initial={self.initial!r}{extra}, n={self.n}, "
            f"error_bound={self.error_bound:.3g})"
        )


# --------------------------------------------------------------------------------------------
# the three memory strategies: state arrays here, arithmetic in fosmc.kernels.fractional
# --------------------------------------------------------------------------------------------
class _FullMemory(StreamingDerivative):
    """Exact GL sum over the whole history (``method="full"``).

    The history is stored channel-major, ``_hist[c, k] = g_k``; capacity doubles as needed."""

    def _configure(self, **_):
        self.error_bound = 0.0

    def _reset_state(self):
        self._cap = 1024
        self._hist = np.zeros((self._C, self._cap))
        self._w = gl_weights(self.order, self._cap) * self._scale

    @property
    def memory(self) -> int:
        return self._cap

    def _grow(self, need: int):
        cap = self._cap
        while cap < need:
            cap *= 2
        hist = np.zeros((self._C, cap))
        hist[:, : self.n] = self._hist[:, : self.n]
        self._hist = hist
        self._w = gl_weights(self.order, cap) * self._scale
        self._cap = cap

    def update(self, sample):
        xf = self._validate_sample(sample)
        if self.n == self._cap:
            self._grow(self.n + 1)
        out = np.empty(self._C)
        _k.full_push(self._hist, self.n, xf, self._f0(xf), self._hr, self._mode, self._w, out)
        self.n += 1
        return out if self._flat else out.reshape(self.shape)

    def update_block(self, samples):
        X = self._validate_block(samples)
        K = X.shape[0]
        out = np.empty((K, self._C))
        if K:
            if self.n + K > self._cap:
                self._grow(self.n + K)
            _k.full_block(self._hist, self.n, X, self._f0(X[0]), self._hr, self._mode, self._w, out)
            self.n += K
        return out.reshape((K,) + self.shape)


class _ShortMemory(StreamingDerivative):
    """Podlubny short memory: the last ``window`` samples only (``method="short"``), in a
    channel-major ring buffer."""

    def _configure(self, tol=None, window=None, max_window=DEFAULT_MAX_WINDOW, **_):
        if window is None:
            self.tol = _check_tol(tol, 1e-6)
            self.window = podlubny_window(self.order, self.tol, max_window=max_window)
        else:
            self.window = _check_int(window, "window", 2)
        self.error_bound = short_memory_bound(self.order, self.window)
        self._w = gl_weights(self.order, self.window) * self._scale

    @property
    def memory(self) -> int:
        return self.window

    def _reset_state(self):
        self._ring = np.zeros((self._C, self.window))

    def update(self, sample):
        xf = self._validate_sample(sample)
        out = np.empty(self._C)
        _k.short_push(self._ring, self.n, xf, self._f0(xf), self._hr, self._mode, self._w, out)
        self.n += 1
        return out if self._flat else out.reshape(self.shape)

    def update_block(self, samples):
        X = self._validate_block(samples)
        K = X.shape[0]
        out = np.empty((K, self._C))
        if K:
            _k.short_block(self._ring, self.n, X, self._f0(X[0]), self._hr, self._mode, self._w, out)
            self.n += K
        return out.reshape((K,) + self.shape)


#: Default ``block`` of ``method="fast"``. It decides which lags are exact at each step, so it
#: must not depend on the number of channels (results would then depend on the batch size).
_FAST_BLOCK = 16


def fast_tables(order: float, h: float, L: int, K: int, soe: SOETail):
    """The constant tables of ``method="fast"`` for :func:`fosmc.kernels.fractional.fast_push`.

    Returns ``T`` (K, p + L − 1 + K): the weight of buffer row r at phase m (mode j:
    coef_j λ_j^m h^{−γ}; window: w_{L−1+m} … w_0 h^{−γ}; zero beyond row p + L − 1 + m),
    ``E`` (K, p) = λ_j^{K−1−i} and ``muK`` (p,) = λ_j^K. Entries below 1e-290 are set to 0
    (no denormals, which are slow)."""
    scale = h ** (-order)
    p = soe.p
    wrev = (gl_weights(order, L + K - 1) * scale)[::-1]  # w_{L+K-2} .. w_0
    logl = np.log(soe.lam)
    F = np.exp(np.outer(logl, np.arange(K, dtype=np.float64))) * (soe.coef * scale)[:, None]  # (p, K)
    E = np.exp(np.outer(np.arange(K - 1, -1, -1.0), logl))  # (K, p)
    muK = np.exp(K * logl)
    for a in (E, muK, F):
        a[np.abs(a) < 1e-290] = 0.0
    T = np.zeros((K, p + L - 1 + K))
    for m in range(K):
        T[m, :p] = F[:, m]
        T[m, p: p + L + m] = wrev[K - 1 - m:]
    return np.ascontiguousarray(T), np.ascontiguousarray(E), np.ascontiguousarray(muK)


class _FastSOE(StreamingDerivative):
    """Exact local window + blocked sum-of-exponentials tail (``method="fast"``); the buffer
    layout is described in :func:`fosmc.kernels.fractional.fast_push`."""

    def _configure(self, tol=None, window=None, horizon=None, block=None, **_):
        self.tol = _check_tol(tol, 1e-9)
        L = self.window = 8 if window is None else _check_int(window, "window", 2)
        self.horizon = 10**7 if horizon is None else _check_int(horizon, "horizon", L)
        K = self.block = _FAST_BLOCK if block is None else _check_int(block, "block", 1)
        self.soe = soe_tail(self.order, L, self.tol, self.horizon)
        self.p = self.soe.p
        self.error_bound = self.soe.error_bound
        self._T, self._E, self._muK = fast_tables(self.order, self.h, L, K, self.soe)

    @property
    def memory(self) -> int:
        return self.p + self.window - 1 + self.block

    def _reset_state(self):
        self._Z = np.zeros((self._C, self.p + self.window - 1 + self.block))
        self._m = 0

    def update(self, sample):
        xf = self._validate_sample(sample)
        out = np.empty(self._C)
        self._m = _k.fast_push(self._Z, self.n, self._m, self.p, self.window, self._T, self._E, self._muK, xf,
                               self._f0(xf), self._hr, self._mode, out)
        self.n += 1
        return out if self._flat else out.reshape(self.shape)

    def update_block(self, samples):
        X = self._validate_block(samples)
        K = X.shape[0]
        out = np.empty((K, self._C))
        if K:
            self._m = _k.fast_block(self._Z, self.n, self._m, self.p, self.window, self._T, self._E, self._muK, X,
                                    self._f0(X[0]), self._hr, self._mode, out)
            self.n += K
        return out.reshape((K,) + self.shape)


for _cls in (_FullMemory, _ShortMemory, _FastSOE):
    _cls.update.__doc__ = StreamingDerivative.update.__doc__
    _cls.update_block.__doc__ = StreamingDerivative.update_block.__doc__
del _cls
