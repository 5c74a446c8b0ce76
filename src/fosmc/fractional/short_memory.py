"""Podlubny's short-memory principle: the exact error bound of a truncated GL sum and the window meeting a tolerance."""

from __future__ import annotations

import numpy as np
from scipy.special import gamma as _gamma
from scipy.special import poch as _poch

from fosmc.fractional._common import DEFAULT_MAX_WINDOW, _check_int, _check_order, _check_tol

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
