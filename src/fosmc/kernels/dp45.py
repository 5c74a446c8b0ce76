"""Dormand–Prince RK45 with scipy's error control, over one control period, for one run.

The method of :class:`scipy.integrate.RK45` (MATLAB's ode45), step for step: the Dormand–
Prince 5(4) tableau, local extrapolation, the error norm RMS(err / (atol + rtol max(|y|,
|y_new|))), step factors SAFETY ε^(−1/5) clipped to [0.2, 10] (no growth right after a
rejection), the initial step of Hairer–Nørsett–Wanner §II.4 as ``select_initial_step``
computes it, and the minimum step 10·ulp(t). ``tests/test_kernels.py`` holds it against
scipy on the same problem. The torque is held over the period (zero-order hold); τ_d comes
from :func:`fosmc.kernels.disturbance.tau_d_run` at the stage times.

References
----------
.. [1] J. R. Dormand, P. J. Prince, J. Comput. Appl. Math. 6(1):19–26, 1980.
.. [2] E. Hairer, S. P. Nørsett, G. Wanner, Solving ODEs I, Springer 1993, §II.4–II.5.
.. [3] scipy.integrate.RK45 (scipy/integrate/_ivp/rk.py, common.py).
"""

from __future__ import annotations

import math

import numpy as np

from fosmc.kernels._jit import njit
from fosmc.kernels.disturbance import tau_d_run
from fosmc.kernels.plant import P_TORQUE_V, P_TORQUE_W, rhs_run

OK, TOO_SMALL_STEP, BUDGET = 0, 1, 2

C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
])
B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 5.0  # −1/(order + 1), order 4 of the error estimator


@njit
def _f(t, y, a_v, a_w, pp, b, KIND, PAR, SHARED, d, out):
    tau_d_run(t, b, KIND, PAR, SHARED, d)
    rhs_run(y, a_v, a_w, pp, d, True, out)


@njit
def _rms(v):
    s = 0.0
    for j in range(v.shape[0]):
        s += v[j] * v[j]
    return math.sqrt(s) / math.sqrt(v.shape[0])


@njit
def dp45_period(x, tau, pp, b, KIND, PAR, SHARED, t0, h, rtol, atol, max_steps):
    """Advance x (5,) in place from t0 to t0 + h with τ held; returns (code, steps)."""
    n = 5
    a_v = (tau[0] + tau[1]) * pp[P_TORQUE_V]
    a_w = (tau[0] - tau[1]) * pp[P_TORQUE_W]
    K = np.empty((7, n))
    y, y_new, ys, scale, tmp = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    d = np.empty(3)
    for j in range(n):
        y[j] = x[j]
    t, t_bound = t0, t0 + h
    f = np.empty(n)
    _f(t, y, a_v, a_w, pp, b, KIND, PAR, SHARED, d, f)
    # initial step (scipy.integrate._ivp.common.select_initial_step, order 4)
    for j in range(n):
        scale[j] = atol + abs(y[j]) * rtol
        tmp[j] = y[j] / scale[j]
    d0 = _rms(tmp)
    for j in range(n):
        tmp[j] = f[j] / scale[j]
    d1 = _rms(tmp)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, h)
    for j in range(n):
        ys[j] = y[j] + h0 * f[j]
    _f(t + h0, ys, a_v, a_w, pp, b, KIND, PAR, SHARED, d, K[1])
    for j in range(n):
        tmp[j] = (K[1, j] - f[j]) / scale[j]
    d2 = _rms(tmp) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    h_abs = min(100 * h0, h1, h)
    steps = 0
    while t < t_bound:
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted, rejected = False, False
        while not accepted:
            if h_abs < min_step:
                return TOO_SMALL_STEP, steps
            steps += 1
            if steps > max_steps:
                return BUDGET, steps
            t_new = t + h_abs
            if t_new - t_bound > 0:
                t_new = t_bound
            hs = t_new - t
            h_abs = abs(hs)
            # one Dormand–Prince step (scipy's rk_step: K[s] = f(t + c_s h, y + h Σ_i A[s, i] K[i]))
            for j in range(n):
                K[0, j] = f[j]
            for s in range(1, 6):
                for j in range(n):
                    dy = 0.0
                    for i in range(s):
                        dy += K[i, j] * A[s, i]
                    ys[j] = y[j] + dy * hs
                _f(t + C[s] * hs, ys, a_v, a_w, pp, b, KIND, PAR, SHARED, d, K[s])
            for j in range(n):
                acc = 0.0
                for i in range(6):
                    acc += K[i, j] * B[i]
                y_new[j] = y[j] + hs * acc
            _f(t + hs, y_new, a_v, a_w, pp, b, KIND, PAR, SHARED, d, K[6])
            for j in range(n):
                err = 0.0
                for i in range(7):
                    err += K[i, j] * E[i]
                tmp[j] = err * hs / (atol + max(abs(y[j]), abs(y_new[j])) * rtol)
            error_norm = _rms(tmp)
            if error_norm < 1:
                factor = MAX_FACTOR if error_norm == 0 else min(MAX_FACTOR, SAFETY * error_norm ** ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** ERROR_EXPONENT)
                rejected = True
        t = t_new
        for j in range(n):
            y[j] = y_new[j]
            f[j] = K[6, j]
    for j in range(n):
        x[j] = y[j]
    return OK, steps


@njit
def dp45_batch(X, TAU, PP, KIND, PAR, SHARED, t0, h, rtol, atol, max_steps, codes):
    """``dp45_period`` for every run, in place; failure codes into ``codes`` (B,)."""
    for b in range(X.shape[0]):
        codes[b] = dp45_period(X[b], TAU[b], PP[b], b, KIND, PAR, SHARED, t0, h, rtol, atol, max_steps)[0]
