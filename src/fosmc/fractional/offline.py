"""The offline derivative of a whole sampled signal: GL by zero-padded FFT convolution."""

from __future__ import annotations

from numbers import Integral

import numpy as np
from scipy import fft as _sfft

from fosmc.fractional._common import _INITIALS, _WEIGHT_KINDS, _check_choice, _check_h, _check_order
from fosmc.fractional.weights import _weights, gl_weights, lubich_weights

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
