"""Grünwald–Letnikov weights w_k = (−1)^k binom(γ, k) and the second-order (BDF2) convolution-quadrature weights (Lubich 1986)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.special import gamma as _gamma
from scipy.special import poch as _poch

from fosmc.fractional._common import _check_int, _real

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
