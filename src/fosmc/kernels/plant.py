"""The analytic (v, ω) plant, RK4 under zero-order hold, and the chart χ = [y, Θ], per run.

Plant (DESIGN.md §3; Kumar & Chaudhary 2025 (2.1) with q̇ = S(Θ) ν, ν = [v, ω])::

    ẋ = v cos Θ,   ẏ = v sin Θ,   Θ̇ = ω,
    v̇ = (τ_R + τ_L)/(r_w m) − f_v/m + d ω² − (cos Θ d₁ + sin Θ d₂)/m,
    ω̇ = R (τ_R − τ_L)/(r_w I) − f_ω/I − m d ω v / I − d₃/I,

f_v = b_v v + c_v tanh(v/ε), f_ω likewise (friction), τ_d = [d₁, d₂, d₃].

The per-run constants are packed in one row ``pp`` (see the ``P_*`` indices), built by
:meth:`fosmc.robot.DifferentialDrive.kernel_constants`.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.1)–(2.6).
.. [2] R. Fierro, F. L. Lewis, J. Robotic Systems 14(3):149–163, 1997, §2.
.. [3] E. Hairer, S. P. Nørsett, G. Wanner, Solving ODEs I, Springer 1993, §II.1 (RK4).
"""

from __future__ import annotations

import math

import numpy as np

from fosmc.kernels._jit import njit

# Columns of the plant constants row pp.
P_TORQUE_V, P_TORQUE_W = 0, 1  # 1/(r_w m), R/(r_w I)
P_VISC_V, P_VISC_W = 2, 3  # b_v/m, b_ω/I
P_COUL_V, P_COUL_W = 4, 5  # c_v/m, c_ω/I
P_INV_M, P_INV_I = 6, 7  # 1/m, 1/I
P_MD_M, P_MD_I = 8, 9  # m d/m, m d/I
P_INV_EPS = 10  # 1/ε of the Coulomb smoothing
N_PLANT = 11


@njit
def rhs_run(x, a_tau_v, a_tau_w, pp, d, has_d, out):
    """ẋ of one run with the torque's accelerations [a_tau_v, a_tau_w] held; d = τ_d (3,)."""
    theta, v, omega = x[2], x[3], x[4]
    cos, sin = math.cos(theta), math.sin(theta)
    out[0] = v * cos  # ẋ = v cos Θ
    out[1] = v * sin  # ẏ = v sin Θ
    out[2] = omega  # Θ̇ = ω
    # friction f = b ν + c tanh(ν/ε), per unit mass / inertia
    acc_v = a_tau_v - pp[P_VISC_V] * v
    acc_w = a_tau_w - pp[P_VISC_W] * omega
    acc_v -= pp[P_COUL_V] * math.tanh(v * pp[P_INV_EPS])
    acc_w -= pp[P_COUL_W] * math.tanh(omega * pp[P_INV_EPS])
    # centre of mass a distance d ahead of the axle: m d ω² and −m d ω v
    acc_v += pp[P_MD_M] * omega * omega
    acc_w -= pp[P_MD_I] * omega * v
    if has_d:
        # Sᵀ τ_d = [cos Θ d₁ + sin Θ d₂, d₃]
        along = cos * d[0]
        along += sin * d[1]
        along *= pp[P_INV_M]
        acc_v -= along
        acc_w -= d[2] * pp[P_INV_I]
    out[3] = acc_v
    out[4] = acc_w


@njit
def rk4_period(x, tau, pp, dist, has_d, h, substeps, k1, k2, k3, k4, xs):
    """Advance x (5,) in place over one control period h with the torque τ held (zero-order
    hold), by ``substeps`` classical RK4 steps. ``dist`` (3 substeps, 3) holds τ_d at the
    stage times t_i, t_i + dt/2, t_i + dt of each substep i."""
    a_v = (tau[0] + tau[1]) * pp[P_TORQUE_V]  # (τ_R + τ_L)/(r_w m)
    a_w = (tau[0] - tau[1]) * pp[P_TORQUE_W]  # R (τ_R − τ_L)/(r_w I)
    dt = h / substeps
    half, sixth = 0.5 * dt, dt / 6.0
    for i in range(substeps):
        rhs_run(x, a_v, a_w, pp, dist[3 * i], has_d, k1)
        for j in range(5):
            xs[j] = x[j] + half * k1[j]
        rhs_run(xs, a_v, a_w, pp, dist[3 * i + 1], has_d, k2)
        for j in range(5):
            xs[j] = x[j] + half * k2[j]
        rhs_run(xs, a_v, a_w, pp, dist[3 * i + 1], has_d, k3)
        for j in range(5):
            xs[j] = x[j] + dt * k3[j]
        rhs_run(xs, a_v, a_w, pp, dist[3 * i + 2], has_d, k4)
        for j in range(5):
            x[j] = x[j] + ((2.0 * (k2[j] + k3[j]) + k1[j]) + k4[j]) * sixth


@njit
def measure_run(x, noise, chi, chi_dot):
    """χ = [y, Θ] and χ̇ = [v sin Θ, ω] of the state (2.4), plus the sensor noise (4,)."""
    chi[0] = x[1] + noise[0]
    chi[1] = x[2] + noise[1]
    chi_dot[0] = x[3] * math.sin(x[2]) + noise[2]
    chi_dot[1] = x[4] + noise[3]


@njit
def torque_run(theta, u, half_rw, inv_R, limit, has_limit, tau_cmd, tau):
    """τ = (TᵀB)⁻¹ u = (r_w/2) [sin Θ u₁ + u₂/R, sin Θ u₁ − u₂/R] with the nominal chart
    (DESIGN.md §3), then the symmetric actuator limit."""
    along = math.sin(theta) * u[0]  # sin Θ u₁
    turn = u[1] * inv_R  # u₂ / R
    tau_cmd[0] = (along + turn) * half_rw
    tau_cmd[1] = (along - turn) * half_rw
    for j in range(2):
        tau[j] = min(max(tau_cmd[j], -limit), limit) if has_limit else tau_cmd[j]


@njit
def rhs_batch(X, TAU, PP, D, has_d, out):
    """ẋ for every run: X (B, 5), TAU (B, 2), PP (B, N_PLANT), D (B or 1, 3)."""
    for b in range(X.shape[0]):
        a_v = (TAU[b, 0] + TAU[b, 1]) * PP[b, P_TORQUE_V]
        a_w = (TAU[b, 0] - TAU[b, 1]) * PP[b, P_TORQUE_W]
        rhs_run(X[b], a_v, a_w, PP[b], D[b if D.shape[0] > 1 else 0], has_d, out[b])


@njit
def rk4_batch(X, TAU, PP, DIST, has_d, h, substeps):
    """``rk4_period`` for every run, in place: DIST (B or 1, 3 substeps, 3)."""
    k1, k2, k3, k4, xs = np.empty(5), np.empty(5), np.empty(5), np.empty(5), np.empty(5)
    for b in range(X.shape[0]):
        bd = b if DIST.shape[0] > 1 else 0
        rk4_period(X[b], TAU[b], PP[b], DIST[bd], has_d, h, substeps, k1, k2, k3, k4, xs)


@njit
def measure_batch(X, NOISE, CHI, CHI_DOT):
    """``measure_run`` for every run; NOISE (B or 1, 4)."""
    for b in range(X.shape[0]):
        measure_run(X[b], NOISE[b if NOISE.shape[0] > 1 else 0], CHI[b], CHI_DOT[b])


@njit
def torque_batch(THETA, U, HALF_RW, INV_R, LIMIT, has_limit, TAU_CMD, TAU):
    """``torque_run`` for every run; HALF_RW, INV_R, LIMIT (B,)."""
    for b in range(U.shape[0]):
        torque_run(THETA[b], U[b], HALF_RW[b], INV_R[b], LIMIT[b], has_limit, TAU_CMD[b], TAU[b])
