"""The full-pose task: a plane path (x_d, y_d, Θ_d) tracked by force and moment, valid at every heading.

The functions every task gives the compiled closed loop (:mod:`fosmc.kernels.contract_loop`),
inlined into it; ``run`` is what ``begin`` made for run b at the start of a block, i the
sample's row::

    begin(task, b) -> run
    check(x, sin Θ, cos Θ, run, i)      the stop test on the true state x = [x, y, Θ, v, ω]
    measure(x, sin Θ, cos Θ, run, i)    the measurement tuple the controller's step receives
    actuate(meas, u₁, u₂, run)          the commanded wheel torques (τ_R, τ_L) for u

**Measurement** ``meas = (x, y, Θ, v, ω, sin Θ, cos Θ)`` (columns ``M_*``): the pose and the
velocities ν = [v, ω] plus the sensor noise, sin and cos of the *measured* heading.

**Reference** ``REF[i]`` (columns ``R_*``, named by :data:`fosmc.pose.REF_COLUMNS`, built by
:func:`fosmc.pose.reference_rows`), what a path asks at t_i (:class:`fosmc.paths.PathSample`)::

    x_d, y_d, Θ_d, v_d, ω_d, v̇_d, ω̇_d, cos Θ_d, sin Θ_d

(Θ_d continuous; its cosine and sine tabulated so that the step's pose error costs no trig).

**Control** u = [F, M]: the force along the heading (N) and the yaw moment (N·m) the
controller asks of the nominal robot, m v̇ = F − …, I ω̇ = M − … (docs/design.md, "The
model"). Since m v̇ = (τ_R + τ_L)/r_w and I ω̇ = R (τ_R − τ_L)/r_w,
τ = (r_w/2) [F + M/R, F − M/R], with the nominal r_w and R. No chart, no singular band.

**Stops** (beside the loop's own): a non-finite state; the position error ‖p_d − p‖ beyond
``MAX_ERR[b, 0]`` (m) or the wrapped heading error |Θ_d − Θ| beyond ``MAX_ERR[b, 1]`` (rad),
both as :attr:`~fosmc.kernels.stops.Stop.ERROR_BOUND`.

References
----------
.. [1] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389.
.. [2] R. Fierro, F. L. Lewis, J. Robotic Systems 14(3):149–163, 1997, §2.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fosmc.kernels._jit import njit
from fosmc.kernels.stops import Stop

__all__ = ["PoseTask", "begin", "check", "measure", "actuate", "measurement_of", "measurement_rows", "check_rows",
           "torque_batch", "wrap", "N_MEAS", "N_REF"]

# Columns of the measurement tuple.
M_X, M_Y, M_THETA, M_V, M_W, M_SIN, M_COS = 0, 1, 2, 3, 4, 5, 6
#: Length of the measurement tuple (x, y, Θ, v, ω, sin Θ, cos Θ).
N_MEAS = 7

# Columns of a reference row (named in fosmc.pose.REF_COLUMNS, which builds the rows).
R_X, R_Y, R_THETA, R_V, R_W, R_VDOT, R_WDOT, R_COS, R_SIN = 0, 1, 2, 3, 4, 5, 6, 7, 8
#: Length of a reference row.
N_REF = 9

_TWO_PI = 2.0 * math.pi


class PoseTask(NamedTuple):
    """The pose task's arrays for one block of the compiled loop."""

    REF: np.ndarray  #: (nb, N_REF) the path's rows at the block's samples
    NOISE: np.ndarray  #: (B or 1, nb, 5) sensor noise on x, y, Θ, v, ω
    MAX_ERR: np.ndarray  #: (B, 2) stop bounds: position error (m), heading error (rad)
    HALF_RW: np.ndarray  #: (B,) r_w / 2 of the nominal robot
    INV_R: np.ndarray  #: (B,) 1 / R of the nominal robot


@njit(inline="always")
def wrap(angle):
    """angle − 2π ⌊angle/2π + 1/2⌋: the representative in [−π, π)."""
    return angle - _TWO_PI * math.floor(angle / _TWO_PI + 0.5)


@njit(inline="always")
def begin(task, b):
    """Run b's rows of the block: (REF, noise rows, max position error, max heading error, r_w/2, 1/R)."""
    noise = task.NOISE[b if task.NOISE.shape[0] > 1 else 0]
    return task.REF, noise, task.MAX_ERR[b, 0], task.MAX_ERR[b, 1], task.HALF_RW[b], task.INV_R[b]


@njit(inline="always")
def check(x, sin_theta, cos_theta, run, i):
    """The stop test at sample row i, on the true state x (a 5-tuple): a :class:`Stop` code."""
    ref, max_position, max_heading = run[0], run[2], run[3]
    for j in range(5):
        if not math.isfinite(x[j]):
            return Stop.NONFINITE_STATE
    dx = ref[i, R_X] - x[0]
    dy = ref[i, R_Y] - x[1]
    if not (dx * dx + dy * dy <= max_position * max_position and abs(wrap(ref[i, R_THETA] - x[2])) <= max_heading):
        return Stop.ERROR_BOUND
    return Stop.RUNNING


@njit(inline="always")
def measure(x, sin_theta, cos_theta, run, i):
    """(x, y, Θ, v, ω, sin Θ, cos Θ) measured: the state plus the noise of row i.

    Without heading noise the measured Θ is the true one, and its sine and cosine are the
    ones the loop computed already (the same numbers)."""
    noise = run[1]
    theta = x[2] + noise[i, 2]
    same = theta == x[2]
    sin_m = sin_theta if same else math.sin(theta)
    cos_m = cos_theta if same else math.cos(theta)
    return x[0] + noise[i, 0], x[1] + noise[i, 1], theta, x[3] + noise[i, 3], x[4] + noise[i, 4], sin_m, cos_m


@njit(inline="always")
def actuate(meas, u0, u1, run):
    """τ = (r_w/2) [F + M/R, F − M/R] for u = [F, M] with the nominal robot: the commanded (τ_R, τ_L)."""
    half_rw, inv_R = run[4], run[5]
    turn = u1 * inv_R  # M / R
    return (u0 + turn) * half_rw, (u0 - turn) * half_rw


@njit(inline="always")
def measurement_of(MEAS, b):
    """Row b of a (B, N_MEAS) measurement array as the step's tuple."""
    return MEAS[b, 0], MEAS[b, 1], MEAS[b, 2], MEAS[b, 3], MEAS[b, 4], MEAS[b, 5], MEAS[b, 6]


@njit
def measurement_rows(POSE, NU, MEAS):
    """(B, N_MEAS) measurement rows from the pose [x, y, Θ] and ν = [v, ω] (B, 3), (B, 2).

    The sine and cosine come from libm inside the kernel, as in the compiled loop."""
    for b in range(POSE.shape[0]):
        theta = POSE[b, 2]
        MEAS[b, 0], MEAS[b, 1], MEAS[b, 2], MEAS[b, 3], MEAS[b, 4] = POSE[b, 0], POSE[b, 1], theta, NU[b, 0], NU[b, 1]
        MEAS[b, 5], MEAS[b, 6] = math.sin(theta), math.cos(theta)


@njit
def check_rows(X, REF, i, MAX_ERR, CODES):
    """``check`` of every run's true state X (B, 5) at row i of REF, into CODES (B,) where it is 0
    (a plant's own reason, found first, stands): the Python-level driver's stop test."""
    for b in range(X.shape[0]):
        if CODES[b] != Stop.RUNNING:
            continue
        x = (X[b, 0], X[b, 1], X[b, 2], X[b, 3], X[b, 4])
        run = (REF, REF, MAX_ERR[b, 0], MAX_ERR[b, 1], 0.0, 0.0)  # begin's layout; no noise read
        CODES[b] = check(x, math.sin(x[2]), math.cos(x[2]), run, i)


@njit
def torque_batch(U, HALF_RW, INV_R, LIMIT, has_limit, TAU_CMD, TAU):
    """``actuate`` and the symmetric torque limit for every run: U (B, 2) → τ_cmd, τ (B, 2)."""
    for b in range(U.shape[0]):
        turn = U[b, 1] * INV_R[b]
        c0, c1 = (U[b, 0] + turn) * HALF_RW[b], (U[b, 0] - turn) * HALF_RW[b]
        TAU_CMD[b, 0], TAU_CMD[b, 1] = c0, c1
        if has_limit:
            c0, c1 = min(max(c0, -LIMIT[b]), LIMIT[b]), min(max(c1, -LIMIT[b]), LIMIT[b])
        TAU[b, 0], TAU[b, 1] = c0, c1
