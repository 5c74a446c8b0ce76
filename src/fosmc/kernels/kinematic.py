"""The kinematic layer of the pose controllers: Kanayama's pose error, his velocity law and its rate.

Pose error in the robot frame (Kanayama et al. 1990, eq. (3))::

    e_x =  cos Θ (x_d − x) + sin Θ (y_d − y)
    e_y = −sin Θ (x_d − x) + cos Θ (y_d − y)
    e_θ =  Θ_d − Θ                                  (wrapped; its sine and cosine by angle addition)

Velocity command (Kanayama et al. 1990, eq. (4); Fierro & Lewis 1997, eq. (33)), with |v_d| in
the heading term so that a reversing path (v_d < 0) stays stable (docs/pose.md)::

    v_c = v_d cos e_θ + K_x e_x
    ω_c = ω_d + K_y v_d e_y + K_θ |v_d| sin e_θ

Error dynamics for the robot's actual ν = [v, ω] (differentiate the error, use ẋ = v cos Θ, …)::

    ė_x =  ω e_y − v + v_d cos e_θ
    ė_y = −ω e_x + v_d sin e_θ
    ė_θ =  ω_d − ω

and so the rate of the command, ν̇_c, that backstepping needs (Fierro & Lewis 1997, §4).

References
----------
.. [1] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method for
   an autonomous mobile robot", Proc. IEEE ICRA 1990, 384–389.
.. [2] R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping kinematics
   into dynamics", J. Robotic Systems 14(3):149–163, 1997.
"""

from __future__ import annotations

from fosmc.kernels._jit import njit
from fosmc.kernels.pose import R_COS, R_SIN, R_THETA, R_V, R_VDOT, R_W, R_WDOT, R_X, R_Y, wrap

__all__ = ["pose_error", "kanayama", "error_rates", "kanayama_rate", "kanayama_batch", "pose_error_batch"]

# Columns of the kinematic gains in a controller's gain row (every pose controller starts its row so).
K_X, K_Y, K_THETA = 0, 1, 2


@njit(inline="always")
def pose_error(meas, ref, row):
    """(e_x, e_y, sin e_θ, cos e_θ, e_θ) of the measurement tuple against ``ref[row]`` (the pose task's rows)."""
    dx = ref[row, R_X] - meas[0]
    dy = ref[row, R_Y] - meas[1]
    s, c = meas[5], meas[6]
    e_x = c * dx + s * dy
    e_y = c * dy - s * dx
    sin_e = ref[row, R_SIN] * c - ref[row, R_COS] * s  # sin(Θ_d − Θ)
    cos_e = ref[row, R_COS] * c + ref[row, R_SIN] * s  # cos(Θ_d − Θ)
    return e_x, e_y, sin_e, cos_e, wrap(ref[row, R_THETA] - meas[2])


@njit(inline="always")
def kanayama(e_x, e_y, sin_e, cos_e, v_d, w_d, g):
    """ν_c = (v_c, ω_c) of the velocity law for the gain row g (K_x, K_y, K_θ in its first columns)."""
    v_c = v_d * cos_e + g[K_X] * e_x
    w_c = w_d + g[K_Y] * v_d * e_y + g[K_THETA] * abs(v_d) * sin_e
    return v_c, w_c


@njit(inline="always")
def error_rates(e_x, e_y, sin_e, cos_e, v, w, v_d, w_d):
    """(ė_x, ė_y, ė_θ) of the pose error for the robot's ν = [v, ω]."""
    return w * e_y - v + v_d * cos_e, v_d * sin_e - w * e_x, w_d - w


@njit(inline="always")
def kanayama_rate(e_x, e_y, sin_e, cos_e, v, w, ref, row, g):
    """ν̇_c = (v̇_c, ω̇_c), the time derivative of :func:`kanayama` along the robot's motion ν = [v, ω].

    v̇_c = v̇_d cos e_θ − v_d sin e_θ ė_θ + K_x ė_x;
    ω̇_c = ω̇_d + K_y (v̇_d e_y + v_d ė_y) + K_θ (sgn(v_d) v̇_d sin e_θ + |v_d| cos e_θ ė_θ)."""
    v_d, w_d, a_d, b_d = ref[row, R_V], ref[row, R_W], ref[row, R_VDOT], ref[row, R_WDOT]
    de_x, de_y, de_t = error_rates(e_x, e_y, sin_e, cos_e, v, w, v_d, w_d)
    sgn = 1.0 if v_d > 0.0 else (-1.0 if v_d < 0.0 else 0.0)
    v_c_dot = a_d * cos_e - v_d * sin_e * de_t + g[K_X] * de_x
    w_c_dot = b_d + g[K_Y] * (a_d * e_y + v_d * de_y) + g[K_THETA] * (sgn * a_d * sin_e + abs(v_d) * cos_e * de_t)
    return v_c_dot, w_c_dot


@njit
def pose_error_batch(MEAS, REF, OUT):
    """(e_x, e_y, e_θ) for every run: MEAS (B, N_MEAS), REF (B or 1, N_REF) → OUT (B, 3)."""
    for b in range(MEAS.shape[0]):
        meas = (MEAS[b, 0], MEAS[b, 1], MEAS[b, 2], MEAS[b, 3], MEAS[b, 4], MEAS[b, 5], MEAS[b, 6])
        e_x, e_y, _, _, e_t = pose_error(meas, REF, b if REF.shape[0] > 1 else 0)
        OUT[b, 0], OUT[b, 1], OUT[b, 2] = e_x, e_y, e_t


@njit
def kanayama_batch(MEAS, REF, G, OUT):
    """ν_c for every run: MEAS (B, N_MEAS), REF (B or 1, N_REF), G (B, ≥ 3) gain rows → OUT (B, 2)."""
    for b in range(MEAS.shape[0]):
        meas = (MEAS[b, 0], MEAS[b, 1], MEAS[b, 2], MEAS[b, 3], MEAS[b, 4], MEAS[b, 5], MEAS[b, 6])
        row = b if REF.shape[0] > 1 else 0
        e_x, e_y, sin_e, cos_e, _ = pose_error(meas, REF, row)
        OUT[b, 0], OUT[b, 1] = kanayama(e_x, e_y, sin_e, cos_e, REF[row, R_V], REF[row, R_W], G[b])

