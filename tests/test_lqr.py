"""``lqr``: its linearisation against finite differences, its gains against python-control, the oracle,
the compiled loop, and small errors following the linearised closed loop on the nominal plant."""

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fosmc
from fosmc.config import load_scenario
from fosmc.controllers import build_controller
from fosmc.controllers.lqr import linearisation, schedule_times
from fosmc.problem import Problem
from fosmc.robot import ChartY, RobotParams

from oracle.rivals import PlainPython, lockstep

RTOL = 1e-12
NOMINAL = {"mismatch.mass": 0.0, "mismatch.inertia": 0.0, "mismatch.wheel_radius": 0.0, "friction.viscous_v": 0.0,
           "friction.viscous_omega": 0.0, "friction.coulomb_v": 0.0, "friction.coulomb_omega": 0.0,
           "disturbance.terms": [], "actuator.torque_limit": None}


def paper(final, **overrides):
    return load_scenario("paper").replace({"time.final": final, **overrides})


def chart_acceleration(robot: RobotParams, xi, u):
    """χ̈ = M̄⁻¹ (u − V̄ χ̇) of fosmc.robot.ChartY (the model of docs/design.md), ξ = [y, Θ, ẏ, Θ̇]."""
    chart = ChartY(robot)
    M = chart.reduced_mass(np.array([xi[1]]))[0]
    V = chart.reduced_coriolis(np.array([xi[1]]), np.array([xi[3]]))[0]
    return np.linalg.solve(M, np.asarray(u) - V @ np.asarray(xi[2:]))


def finite_difference_jacobians(robot, xi, u, step=1e-6):
    """A, B of δξ̇ = A δξ + B δu by central differences of the chart model."""
    f = lambda x, v: np.concatenate([x[2:], chart_acceleration(robot, x, v)])  # noqa: E731
    A, B = np.zeros((4, 4)), np.zeros((4, 2))
    for j in range(4):
        d = np.zeros(4)
        d[j] = step
        A[:, j] = (f(xi + d, u) - f(xi - d, u)) / (2 * step)
    for j in range(2):
        d = np.zeros(2)
        d[j] = step
        B[:, j] = (f(xi, u + d) - f(xi, u - d)) / (2 * step)
    return A, B


@pytest.mark.parametrize("offset", [0.0, 0.05])
def test_linearisation_is_the_jacobian_of_the_chart_model(offset):
    s = paper(20.0)
    robot = RobotParams(mass=10.0, inertia=5.0, com_offset=offset)
    ref = Problem.from_scenarios(s).reference.sample_grid(np.linspace(0.3, 19.7, 9))
    A, B, u_d = linearisation(ref.chi[:, 0], ref.chi_dot[:, 0], ref.chi_ddot[:, 0], 10.0, 5.0, 10.0 * offset)
    for k in range(9):
        xi = np.concatenate([ref.chi[k, 0], ref.chi_dot[k, 0]])
        # u_d makes the reference exact: χ̈(ξ_d, u_d) = χ̈_d
        np.testing.assert_allclose(chart_acceleration(robot, xi, u_d[k]), ref.chi_ddot[k, 0], atol=1e-12)
        A_fd, B_fd = finite_difference_jacobians(robot, xi, u_d[k])
        np.testing.assert_allclose(A[k], A_fd, atol=1e-7)
        np.testing.assert_allclose(B[k], B_fd, atol=1e-9)
    assert np.abs(A[:, 2, 1]).max() > 1e-2 and np.abs(A[:, 2, 2]).max() > 1e-2  # the coupling terms are exercised


def test_gains_are_python_controls_lqr_for_the_same_matrices():
    """The schedule's K_k equals control.lqr on finite-difference Jacobians at t_k, run by run."""
    runs = [paper(4.0), paper(4.0, **{"lqr.q_error": [50.0, 900.0], "lqr.r": [0.1, 0.02]})]
    ctrl = build_controller("lqr", runs)
    table = ctrl.gain_schedule(2)
    times = schedule_times(4.0, runs[0].lqr.schedule_step)
    assert table.shape == (2, times.shape[0], 2, 4)
    ref = Problem.from_scenarios(runs[0]).reference.sample_grid(times)
    robot = RobotParams(mass=10.0, inertia=5.0)
    for b, s in enumerate(runs):
        Q, R = np.diag(list(s.lqr.q_error) + list(s.lqr.q_rate)), np.diag(s.lqr.r)
        for k in range(times.shape[0]):
            xi = np.concatenate([ref.chi[k, 0], ref.chi_dot[k, 0]])
            _, _, u_d = linearisation(ref.chi[k:k + 1, 0], ref.chi_dot[k:k + 1, 0], ref.chi_ddot[k:k + 1, 0], 10.0, 5.0)
            A_fd, B_fd = finite_difference_jacobians(robot, xi, u_d[0])
            K, _, E = control.lqr(A_fd, B_fd, Q, R)
            np.testing.assert_allclose(table[b, k], K, rtol=1e-5, atol=1e-6)
            assert np.all(np.real(E) < 0)
    assert np.abs(table[0] - table[1]).max() > 1.0  # per-run weights give per-run gains


def test_lqr_equals_its_oracle_step_by_step():
    first = paper(1.0)
    second = first.replace({"lqr.q_error": [50.0, 900.0], "lqr.r": [0.1, 0.02], "robot.com_offset": 0.05,
                            "initial.error": [-0.1, 0.2]})
    data = lockstep("lqr", [first, second], internals={"feedback": "feedback"})
    shipped, oracle = data["shipped"], data["oracle"]
    assert np.all(np.abs(shipped["u"] - oracle["u"]) <= RTOL * (oracle["size_u"] + 1.0))
    np.testing.assert_allclose(shipped["feedback"], oracle["feedback"], rtol=1e-12, atol=1e-12)


def test_compiled_loop_is_the_python_step():
    runs = [paper(0.5), paper(0.5, **{"lqr.q_error": [30.0, 20.0], "mismatch.mass": 0.4, "seed": 3})]
    problem = Problem.from_scenarios(runs)
    compiled = fosmc.simulate(problem, build_controller("lqr", runs), every=3)
    python = fosmc.simulate(problem, PlainPython(build_controller("lqr", runs)), every=3)
    assert compiled.metadata["driver"] == "compiled"
    for series in ("x", "u", "tau", "feedback"):
        np.testing.assert_allclose(getattr(compiled, series), getattr(python, series), rtol=0, atol=1e-12)


def test_small_errors_follow_the_linearised_closed_loop():
    """On the nominal plant, an error of 1 mm / 1 mrad evolves as x̃̇ = (A(t) − B(t)K(t)) x̃ along
    the reference (solved by scipy with the same interpolated K): within 1 % of its size (the
    rest is the zero-order hold, O(h), and the neglected second-order terms, O(|x̃|))."""
    eps = 1e-3
    s = paper(4.0, **NOMINAL, **{"initial.error": [eps, -eps], "initial.error_rate": [0.0, 0.0]})
    ctrl = build_controller("lqr", s)
    table, step = ctrl.gain_schedule(1)[0], s.lqr.schedule_step
    res = fosmc.simulate(s, ctrl, record=("error", "error_rate"))
    reference = Problem.from_scenarios(s).reference

    def K(t):
        pos = t / step
        k = min(int(pos), table.shape[0] - 2)
        f = min(pos - k, 1.0)
        return (1 - f) * table[k] + f * table[k + 1]

    def rhs(t, x):
        sample = reference.sample_grid(np.array([t]))
        A, B, _ = linearisation(sample.chi[:, 0], sample.chi_dot[:, 0], sample.chi_ddot[:, 0], 10.0, 5.0)
        return (A[0] - B[0] @ K(t)) @ x

    t = res.t[::20]
    linear = solve_ivp(rhs, (0.0, 4.0), [eps, -eps, 0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-14).y.T
    run = np.concatenate([res.error[::20, 0], res.error_rate[::20, 0]], axis=1)
    scale = np.abs(linear).max(axis=0)
    assert np.all(np.abs(run - linear).max(axis=0) <= 0.01 * scale)
    assert np.abs(run[-1]).max() < 0.05 * eps  # and it decays


def test_schedule_step_is_structural():
    from fosmc.config import structural_paths

    assert "lqr.schedule_step" in structural_paths()
    with pytest.raises(fosmc.ScenarioError, match=r"lqr\.schedule_step"):
        paper(1.0, **{"lqr.schedule_step": 0.0})
