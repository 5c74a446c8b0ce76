"""One pass over a recorded series for every time reduction of :mod:`fosmc.metrics`.

:func:`channel_stats` walks a series ``x`` of shape (n_t, B, k) once, in time order, and
returns per run and channel the trapezoid integrals of x² and |x|, the total variation, the
largest |x| after a sample index, and the sample indices the settling and reaching times are
located from. Each sum is accumulated sample after sample in the order, and with the
arithmetic, of numpy's reduction along the time axis of a contiguous ``(n_t, 1, k)`` array
(``scipy.integrate.trapezoid`` computes ``Σ (t[i+1] − t[i]) · (y[i+1] + y[i]) / 2``, added
one sample at a time), so the values are bit-identical to that numpy code and, as every other
kernel here, independent of B and of the memory layout of ``x`` (no copy is needed).
"""

from __future__ import annotations

import numpy as np

from fosmc.kernels._jit import njit

__all__ = ["channel_stats"]


@njit
def channel_stats(t, x, i0, i1, after, level):
    """Time reductions of ``x`` (n_t, B, k) per run and channel.

    Parameters
    ----------
    t : (n_t,) float array
        Sample times.
    x : (n_t, B, k) float array
        The series, any strides.
    i0, i1 : int
        Integration window ``[i0, i1)`` of ``sq``, ``ab`` and ``tv`` (NaN if it holds fewer
        than two samples).
    after : int
        First sample of ``peak``.
    level : (B, k) float array
        Band of ``last_out`` and ``first_in``.

    Returns
    -------
    sq, ab, tv, peak : (B, k) float arrays
        ∫ x² dt and ∫ |x| dt (trapezoid), Σ |x[i+1] − x[i]| over the window, and
        max |x| over samples ``after …`` (NaN if any of them is NaN).
    last_out, first_in : (B, k) int arrays
        Last sample with |x| > level and first with |x| ≤ level (−1: none).
    nan_any, nan_to_first : (B, k) bool arrays
        A NaN anywhere; a NaN at or before ``first_in`` (anywhere when there is none).
    """
    n, B, k = x.shape
    sq = np.empty((B, k))
    ab = np.empty((B, k))
    tv = np.empty((B, k))
    peak = np.full((B, k), -np.inf)
    last_out = np.full((B, k), -1, dtype=np.int64)
    first_in = np.full((B, k), -1, dtype=np.int64)
    nan_any = np.zeros((B, k), dtype=np.bool_)
    nan_to_first = np.zeros((B, k), dtype=np.bool_)
    sq[:] = np.nan
    ab[:] = np.nan
    tv[:] = np.nan
    if i1 - i0 >= 2:  # the first term of each sum initialises it, as numpy's reduction does
        d = t[i0 + 1] - t[i0]
        for b in range(B):
            for j in range(k):
                y0, y1 = x[i0, b, j], x[i0 + 1, b, j]
                sq[b, j] = d * (y1 * y1 + y0 * y0) / 2.0
                ab[b, j] = d * (abs(y1) + abs(y0)) / 2.0
                tv[b, j] = abs(y1 - y0)
    for i in range(n):
        sums = i0 + 1 <= i < i1 - 1  # term (i, i+1) of the window, after the first
        if sums:
            d = t[i + 1] - t[i]
        for b in range(B):
            for j in range(k):
                v = x[i, b, j]
                a = abs(v)
                if v != v:
                    nan_any[b, j] = True
                    if first_in[b, j] < 0:
                        nan_to_first[b, j] = True
                elif a > level[b, j]:
                    last_out[b, j] = i
                elif first_in[b, j] < 0:
                    first_in[b, j] = i
                if i >= after and not (peak[b, j] != peak[b, j]):
                    if v != v:
                        peak[b, j] = np.nan
                    elif a > peak[b, j]:
                        peak[b, j] = a
                if sums:
                    w = x[i + 1, b, j]
                    sq[b, j] += d * (w * w + v * v) / 2.0
                    ab[b, j] += d * (abs(w) + a) / 2.0
                    tv[b, j] += abs(w - v)
    return sq, ab, tv, peak, last_out, first_in, nan_any, nan_to_first
