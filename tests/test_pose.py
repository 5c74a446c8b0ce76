"""The pose task: its errors (fosmc.pose) and its compiled functions (fosmc.kernels.pose, .kinematic)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosmc.kernels import kinematic as kk
from fosmc.kernels import pose as kp
from fosmc.kernels.stops import Stop
from fosmc.paths import Circle
from fosmc.pose import (REF_COLUMNS, along_track_error, cross_track_error, pose_error, position_error, reference_rows,
                        wrap_angle)

RNG = np.random.default_rng(3)


def test_pose_error_geometry():
    # the robot at the origin heading along x: the error is the reference's position itself
    np.testing.assert_allclose(pose_error([0.0, 0.0, 0.0], [1.0, 2.0, 0.5]), [1.0, 2.0, 0.5])
    # heading along y: the reference at (1, 2) is 2 ahead and 1 to the right (e_y = −1)
    np.testing.assert_allclose(pose_error([0.0, 0.0, math.pi / 2], [1.0, 2.0, math.pi / 2]), [2.0, -1.0, 0.0],
                               atol=1e-15)
    # the heading error wraps to [−π, π)
    assert pose_error([0, 0, 0.1], [0, 0, 2 * math.pi])[2] == pytest.approx(-0.1)
    assert pose_error([0, 0, 0.0], [0, 0, math.pi])[2] == pytest.approx(-math.pi)


def test_errors_are_rigid_motion_invariant():
    pose, ref = RNG.normal(size=(20, 3)), RNG.normal(size=(20, 3))
    psi, shift = 0.83, np.array([4.0, -2.0])
    R = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])

    def move(q):
        out = q.copy()
        out[:, :2] = q[:, :2] @ R.T + shift
        out[:, 2] += psi + 2 * math.pi * 3
        return out

    for fn in (pose_error, position_error, cross_track_error, along_track_error):
        np.testing.assert_allclose(fn(move(pose), move(ref)), fn(pose, ref), atol=1e-12)
    e = pose_error(pose, ref)
    np.testing.assert_allclose(np.hypot(e[:, 0], e[:, 1]), position_error(pose, ref), rtol=1e-13)
    np.testing.assert_allclose(np.hypot(cross_track_error(pose, ref), along_track_error(pose, ref)),
                               position_error(pose, ref), rtol=1e-13)


def test_cross_track_sign_and_along_track():
    # the path heads along +x at the origin; a robot 0.3 m to its left and 0.1 m ahead
    ref = [0.0, 0.0, 0.0]
    assert cross_track_error([0.1, 0.3, 1.0], ref) == pytest.approx(0.3)
    assert along_track_error([0.1, 0.3, 1.0], ref) == pytest.approx(0.1)
    assert cross_track_error([0.1, -0.3, 0.0], [0.0, 0.0, math.pi]) == pytest.approx(0.3)  # heading −x: left is −y


def test_error_functions_refuse_the_wrong_shape():
    with pytest.raises(ValueError, match=r"must end in the 3 entries \[x, y, Θ\]"):
        pose_error([0.0, 0.0], [0.0, 0.0, 0.0])


def test_wrap_angle():
    a = np.linspace(-20, 20, 1001)
    w = wrap_angle(a)
    assert np.all((w >= -math.pi) & (w < math.pi))
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-14)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-14)


def test_reference_rows_columns():
    s = Circle(1.0, 0.5).sample_grid(np.linspace(0, 3, 4))
    rows = reference_rows(s)
    assert rows.shape == (4, kp.N_REF) == (4, len(REF_COLUMNS))
    for name, idx in (("x_d", kp.R_X), ("y_d", kp.R_Y), ("theta_d", kp.R_THETA), ("v_d", kp.R_V), ("omega_d", kp.R_W),
                      ("v_dot_d", kp.R_VDOT), ("omega_dot_d", kp.R_WDOT), ("cos_theta_d", kp.R_COS),
                      ("sin_theta_d", kp.R_SIN)):
        assert REF_COLUMNS.index(name) == idx
    np.testing.assert_array_equal(rows[:, kp.R_THETA], s.theta)
    np.testing.assert_array_equal(rows[:, kp.R_COS], np.cos(s.theta))


def test_kernel_pose_error_is_the_numpy_one():
    pose, ref = RNG.normal(size=(30, 3)) * 3, RNG.normal(size=(30, 3)) * 3
    meas = np.empty((30, kp.N_MEAS))
    kp.measurement_rows(pose, np.zeros((30, 2)), meas)
    rows = np.zeros((30, kp.N_REF))
    rows[:, :3] = ref
    rows[:, kp.R_COS], rows[:, kp.R_SIN] = np.cos(ref[:, 2]), np.sin(ref[:, 2])
    out = np.empty((30, 3))
    kk.pose_error_batch(meas, rows, out)
    np.testing.assert_allclose(out, pose_error(pose, ref), atol=1e-13)


def test_actuate_inverts_to_force_and_moment():
    """τ = (r_w/2)[F + M/R, F − M/R]: (τ_R + τ_L)/r_w = F and R (τ_R − τ_L)/r_w = M."""
    rw, R = 0.05, 0.5
    run = (None, None, 0.0, 0.0, rw / 2, 1 / R)
    tr, tl = kp.actuate((0.0,) * 7, 3.0, -1.5, run)
    assert (tr + tl) / rw == pytest.approx(3.0)
    assert R * (tr - tl) / rw == pytest.approx(-1.5)
    U = np.array([[3.0, -1.5], [100.0, 0.0]])
    cmd, tau = np.empty((2, 2)), np.empty((2, 2))
    kp.torque_batch(U, np.full(2, rw / 2), np.full(2, 1 / R), np.full(2, 1.2), True, cmd, tau)
    np.testing.assert_allclose(cmd[0], [tr, tl])
    np.testing.assert_allclose(tau[1], [1.2, 1.2])  # the limit


def test_check_stops_on_non_finite_state_and_error_bounds():
    ref = np.zeros((1, kp.N_REF))
    ref[0, kp.R_THETA] = 0.0
    run = (ref, None, 0.5, 1.0, 0.025, 2.0)
    assert kp.check((0.1, 0.1, 0.2, 0.0, 0.0), 0.0, 1.0, run, 0) == Stop.RUNNING
    assert kp.check((0.4, 0.4, 0.2, 0.0, 0.0), 0.0, 1.0, run, 0) == Stop.ERROR_BOUND  # 0.57 m > 0.5 m
    assert kp.check((0.0, 0.0, 1.2, 0.0, 0.0), 0.0, 1.0, run, 0) == Stop.ERROR_BOUND  # 1.2 rad > 1 rad
    assert kp.check((0.0, 0.0, 2 * math.pi + 0.2, 0.0, 0.0), 0.0, 1.0, run, 0) == Stop.RUNNING  # wrapped
    assert kp.check((0.0, float("nan"), 0.0, 0.0, 0.0), 0.0, 1.0, run, 0) == Stop.NONFINITE_STATE
    # along x, where the chart would stop (sin Θ = 0), the pose task runs
    assert kp.check((0.0, 0.0, 0.0, 0.5, 0.0), 0.0, 1.0, run, 0) == Stop.RUNNING


def test_measure_adds_the_noise_and_keeps_the_loops_sine():
    noise = np.array([[0.01, -0.02, 0.0, 0.1, -0.1], [0.0, 0.0, 0.05, 0.0, 0.0]])
    run = (None, noise, 1.0, 1.0, 0.025, 2.0)
    x = (1.0, 2.0, 0.3, 0.5, 0.2)
    m = kp.measure(x, 123.0, 456.0, run, 0)  # no heading noise: the loop's sin, cos are passed on
    assert m == (1.01, 1.98, 0.3, 0.6, 0.1, 123.0, 456.0)
    m = kp.measure(x, 123.0, 456.0, run, 1)
    assert m[2] == pytest.approx(0.35) and m[5] == pytest.approx(math.sin(0.35)) and m[6] == pytest.approx(math.cos(0.35))
