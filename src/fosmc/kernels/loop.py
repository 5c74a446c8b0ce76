"""The closed loop over a block of control periods, compiled, one run after another.

For each run b and sample t_n = n h of the block (DESIGN.md §1, :mod:`fosmc.simulate`)::

    stop?     non-finite state, |sin Θ| < min_abs_sin, |χ̄| > stop.max_error  (true state)
    measure   χ, χ̇ from the state, plus the sensor noise
    control   u = controller step (3.1), (3.10), (4.1)  or NTSMC
    stop?     u or the network weights non-finite
    actuate   τ = sat((TᵀB)⁻¹ u) with the nominal chart
    record    x, u, τ, τ_command and the controller's diagnostics, every ``every`` samples
    advance   RK4 over [t_n, t_n + h) with τ held

Time-only inputs come tabulated per block from Python (vectorised over time): the reference
``REF`` (nb, 3, 2), the disturbance at the RK4 stage times ``DIST`` (B or 1, nb, 3 substeps,
3) and the sensor noise ``NOISE`` (B or 1, nb, 4), run-major so that a run reads its own
rows contiguously. A run that stops keeps its stop sample
and reason code in ``STOP`` (B, 2) and its state at that sample in ``XBAD``; it is skipped
from then on.
"""

from __future__ import annotations

import math

import numpy as np

from fosmc.kernels._jit import njit
from fosmc.kernels.controllers import D_WNORM, fosmc_step_run, ntsmc_step_run
from fosmc.kernels.dp45 import OK, dp45_period
from fosmc.kernels.plant import measure_run, rk4_period, torque_run

# Stop reason codes (STOP[b, 1]); 0 = running.
RUNNING, NONFINITE_STATE, SINGULAR, ERROR_BOUND, NONFINITE_CONTROL = 0, 1, 2, 3, 4
RK45_TOO_SMALL_STEP, RK45_BUDGET = 5, 6  # RK45 gave up on the period before the stop sample

# Integrators of the compiled loop.
RK4, DP45 = 0, 1


@njit
def advance(x, tau, pp, dist, has_d, h, substeps, k1, k2, k3, k4, xs, integ, b, t, rtol, atol, max_steps, DK, DP, DS):
    """x over [t, t + h) with τ held: RK4 on the tabulated τ_d, or RK45; returns a stop code."""
    if integ == RK4:
        rk4_period(x, tau, pp, dist, has_d, h, substeps, k1, k2, k3, k4, xs)
        return RUNNING
    code, _ = dp45_period(x, tau, pp, b, DK, DP, DS, t, h, rtol, atol, max_steps)
    return RUNNING if code == OK else RK45_TOO_SMALL_STEP + code - 1


@njit
def check_run(x, ref, min_abs_sin, max_err):
    """The stop test at a sample, on the true state: a reason code or RUNNING."""
    for j in range(5):
        if not math.isfinite(x[j]):
            return NONFINITE_STATE
    if not abs(math.sin(x[2])) >= min_abs_sin:
        return SINGULAR
    if not (abs(ref[0, 0] - x[1]) <= max_err[0] and abs(ref[0, 1] - x[2]) <= max_err[1]):
        return ERROR_BOUND
    return RUNNING


@njit
def check_batch(X, ref, min_abs_sin, MAX_ERR, codes):
    """``check_run`` for every run at one sample (the Python-level driver)."""
    for b in range(X.shape[0]):
        codes[b] = check_run(X[b], ref, min_abs_sin, MAX_ERR[b])


@njit
def _record(k, b, x, u, tau_cmd, tau, diag, RX, RU, RTAU, RCMD, RDIAG):
    if RX.shape[0]:
        RX[k, b, :] = x
    if RU.shape[0]:
        RU[k, b, :] = u
    if RTAU.shape[0]:
        RTAU[k, b, :] = tau
    if RCMD.shape[0]:
        RCMD[k, b, :] = tau_cmd
    if RDIAG.shape[0]:
        RDIAG[k, b, :] = diag


@njit
def fosmc_block(n0, nb, N, h, every, X, STOP, XBAD, REF, DIST, has_d, NOISE, PP, substeps, HALF_RW, INV_R, LIMIT,
                has_limit, min_abs_sin, MAX_ERR, integ, rtol, atol, max_steps, DK, DP, DS,
                G, kind, method, BUF, m0, p, L, w, T, E, muK, F0, HR, mode,
                use_net, mid, scale, centers, inv_s2, W, h_ctrl,
                RX, RU, RTAU, RCMD, RDIAG):
    """Samples n0 … n0 + nb − 1 of every running run with the proposed controller."""
    k1, k2, k3, k4, xs = np.empty(5), np.empty(5), np.empty(5), np.empty(5), np.empty(5)
    chi, chi_dot, u, tau_cmd, tau = np.empty(2), np.empty(2), np.empty(2), np.empty(2), np.empty(2)
    diag = np.empty(7)
    xi = np.empty(centers.shape[0])
    z = np.empty(max(centers.shape[1], 4))
    for b in range(X.shape[0]):
        if STOP[b, 1] != RUNNING:
            continue
        x = X[b]
        bd = b if DIST.shape[0] > 1 else 0
        bn = b if NOISE.shape[0] > 1 else 0
        m = m0
        for i in range(nb):
            n = n0 + i
            code = check_run(x, REF[i], min_abs_sin, MAX_ERR[b])
            if code != RUNNING:
                STOP[b, 0], STOP[b, 1] = n, code
                XBAD[b, :] = x
                break
            measure_run(x, NOISE[bn, i], chi, chi_dot)
            m = fosmc_step_run(chi, chi_dot, REF[i], G[b], kind, method, BUF[b], n, m, p, L, w, T, E, muK, F0[b],
                               HR[b], mode, use_net, mid, scale, centers, inv_s2, W[b], xi, z, h_ctrl, u, diag)
            if not (math.isfinite(u[0]) and math.isfinite(u[1]) and math.isfinite(diag[D_WNORM])):
                STOP[b, 0], STOP[b, 1] = n, NONFINITE_CONTROL
                XBAD[b, :] = x
                break
            torque_run(chi[1], u, HALF_RW[b], INV_R[b], LIMIT[b], has_limit, tau_cmd, tau)
            if n % every == 0:
                _record(n // every, b, x, u, tau_cmd, tau, diag, RX, RU, RTAU, RCMD, RDIAG)
            if n == N:
                break
            code = advance(x, tau, PP[b], DIST[bd, i], has_d, h, substeps, k1, k2, k3, k4, xs, integ, b, n * h,
                           rtol, atol, max_steps, DK, DP, DS)
            if code != RUNNING:  # the run stops at the next sample, as if its state had become NaN
                STOP[b, 0], STOP[b, 1] = n + 1, code
                XBAD[b, :] = x
                break


@njit
def ntsmc_block(n0, nb, N, h, every, X, STOP, XBAD, REF, DIST, has_d, NOISE, PP, substeps, HALF_RW, INV_R, LIMIT,
                has_limit, min_abs_sin, MAX_ERR, integ, rtol, atol, max_steps, DK, DP, DS,
                G, kind, ratio, has_offset,
                RX, RU, RTAU, RCMD, RDIAG):
    """Samples n0 … n0 + nb − 1 of every running run with NTSMC."""
    k1, k2, k3, k4, xs = np.empty(5), np.empty(5), np.empty(5), np.empty(5), np.empty(5)
    chi, chi_dot, u, tau_cmd, tau = np.empty(2), np.empty(2), np.empty(2), np.empty(2), np.empty(2)
    s = np.empty(2)
    for b in range(X.shape[0]):
        if STOP[b, 1] != RUNNING:
            continue
        x = X[b]
        bd = b if DIST.shape[0] > 1 else 0
        bn = b if NOISE.shape[0] > 1 else 0
        for i in range(nb):
            n = n0 + i
            code = check_run(x, REF[i], min_abs_sin, MAX_ERR[b])
            if code != RUNNING:
                STOP[b, 0], STOP[b, 1] = n, code
                XBAD[b, :] = x
                break
            measure_run(x, NOISE[bn, i], chi, chi_dot)
            ntsmc_step_run(chi, chi_dot, REF[i], G[b], kind, ratio, has_offset, u, s)
            if not (math.isfinite(u[0]) and math.isfinite(u[1])):
                STOP[b, 0], STOP[b, 1] = n, NONFINITE_CONTROL
                XBAD[b, :] = x
                break
            torque_run(chi[1], u, HALF_RW[b], INV_R[b], LIMIT[b], has_limit, tau_cmd, tau)
            if n % every == 0:
                _record(n // every, b, x, u, tau_cmd, tau, s, RX, RU, RTAU, RCMD, RDIAG)
            if n == N:
                break
            code = advance(x, tau, PP[b], DIST[bd, i], has_d, h, substeps, k1, k2, k3, k4, xs, integ, b, n * h,
                           rtol, atol, max_steps, DK, DP, DS)
            if code != RUNNING:  # the run stops at the next sample, as if its state had become NaN
                STOP[b, 0], STOP[b, 1] = n + 1, code
                XBAD[b, :] = x
                break
