"""python-control systems of fosmc.interop.control.

Oracles: ``fosmc.simulate`` (the closed-loop round trip), scipy's adaptive integrator on
fosmc's own right-hand side (the continuous plant), central differences of
:meth:`fosmc.robot.ChartY.acceleration` (the linearised error dynamics; M̄, V̄ and TᵀB as
matrices, an independent route to χ̈) and ``control.linearize``.
"""

from __future__ import annotations

import numpy as np
import pytest

ct = pytest.importorskip("control")

import fosmc  # noqa: E402
from fosmc.interop import control as fc  # noqa: E402
from fosmc.problem import Problem  # noqa: E402
from fosmc.robot import ChartY  # noqa: E402


def short(final: float = 0.3, **overrides):
    return fosmc.load_scenario("paper").replace({"time.final": final, **overrides})


def test_plant_has_the_named_signals_and_both_time_bases():
    cont = fc.plant(short())
    samp = fc.plant(short(), dt=1e-3)
    for sys in (cont, samp):
        assert sys.state_labels == ["x", "y", "theta", "v", "omega"]
        assert sys.input_labels == ["tau_R", "tau_L"]
        assert sys.output_labels == ["x", "y", "theta", "y_dot", "theta_dot"]
    assert ct.isctime(cont) and samp.dt == 1e-3
    with pytest.raises(ValueError, match="`dt`"):
        fc.plant(short(), dt=2e-3)


@pytest.mark.parametrize("name", ["proposed", "ntsmc", "proposed_no_nn"])
def test_interconnect_round_trip_reproduces_simulate(name):
    scn = short(0.5)
    res = fosmc.simulate(scn, name)
    loop = fc.closed_loop(scn, name)
    T = np.arange(scn.time.n_steps + 1) * scn.time.step
    resp = ct.input_output_response(loop, T, 0, fc.initial_state(scn))
    y = resp.outputs
    assert resp.output_labels == ["x", "y", "theta", "y_dot", "theta_dot", "tau_R", "tau_L"]
    # the same arithmetic: the states to rounding, the torques to a few ulps
    np.testing.assert_allclose(y[1:3].T, res.chi[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[3:5].T, res.chi_dot[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[0], res.x[:, 0, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[5:7].T, res.tau[:, 0], rtol=0, atol=1e-12)


def test_controller_memory_moves_forward_only_and_restarts_at_zero():
    scn = short(0.05)
    loop = fc.closed_loop(scn, "proposed")
    T = np.arange(scn.time.n_steps + 1) * scn.time.step
    first = ct.input_output_response(loop, T, 0, fc.initial_state(scn)).outputs
    again = ct.input_output_response(loop, T, 0, fc.initial_state(scn)).outputs  # restarts at sample 0
    np.testing.assert_array_equal(first, again)
    ctrl = fc.controller(scn, "proposed")
    h = scn.time.step
    meas = np.tile(np.array([[0.1], [1.5], [0.0], [0.0]]), 3)
    ok = ct.input_output_response(ctrl, np.arange(3) * h, meas, [0.0])
    assert np.all(np.isfinite(ok.outputs)) and ok.states[0, -1] == 2.0
    with pytest.raises(ValueError, match="one sample at a time"):  # a jump ahead: sample 5 after sample 2
        ct.input_output_response(ctrl, (5 + np.arange(3)) * h, meas, [5.0])


def test_continuous_plant_matches_an_adaptive_integration_of_the_model():
    """Open loop, constant torques: python-control's solve_ivp on the continuous system against
    scipy's on DifferentialDrive.rhs directly, and against the sampled (RK4) plant."""
    from scipy.integrate import solve_ivp

    scn = short(0.5)
    problem = Problem.from_scenarios(scn)
    tau = np.array([0.8, 0.3])
    T = np.arange(scn.time.n_steps + 1) * scn.time.step
    cont = ct.input_output_response(fc.plant(scn), T, np.tile(tau[:, None], T.size), problem.x0[0],
                                    solve_ivp_kwargs=dict(rtol=1e-11, atol=1e-12, method="DOP853"))
    d = problem.disturbance

    def f(t, x):
        return problem.plant.rhs(t, x[None], tau[None], np.asarray(d(t)).reshape(1, 3))[0]

    ref = solve_ivp(f, (0, T[-1]), problem.x0[0], t_eval=T, rtol=1e-11, atol=1e-12, method="DOP853")
    np.testing.assert_allclose(cont.states, ref.y, rtol=0, atol=1e-8)
    samp = ct.input_output_response(fc.plant(scn, dt=scn.time.step), T, np.tile(tau[:, None], T.size), problem.x0[0])
    # RK4 with h = 1 ms against the adaptive solution: fourth order, far below 1e-6 here
    np.testing.assert_allclose(samp.states, ref.y, rtol=0, atol=1e-6)


def _fd_accel(chart: ChartY, chi, chi_dot, v, input: str, eps=1e-6):
    """χ̈ and its central-difference Jacobians from ChartY.acceleration (M̄⁻¹(TᵀBτ − V̄χ̇))."""
    def accel(c, cd, w):
        x = chart.to_state(c[None], cd[None])
        tau = chart.wheel_torques(c[1:2], w[None]) if input == "u" else w[None]
        return chart.acceleration(x, tau)[0]

    def jac(fun, z):
        cols = []
        for k in range(z.size):
            dz = np.zeros_like(z)
            dz[k] = eps * max(1.0, abs(z[k]))
            cols.append((fun(z + dz) - fun(z - dz)) / (2 * dz[k]))
        return np.array(cols).T

    return (accel(chi, chi_dot, v), jac(lambda c: accel(c, chi_dot, v), chi),
            jac(lambda cd: accel(chi, cd, v), chi_dot), jac(lambda w: accel(chi, chi_dot, w), v))


@pytest.mark.parametrize("input", ["u", "tau"])
@pytest.mark.parametrize("t", [0.4, 3.3, 11.0])
def test_error_dynamics_against_finite_differences_and_linearize(input, t):
    scn = short(20.0, **{"robot.com_offset": 0.05})  # d ≠ 0: every term of the model enters
    problem = Problem.from_scenarios(scn)
    chart = ChartY(problem.nominal)
    ref = problem.reference.sample(t)
    chi, chi_dot, chi_ddot = ref.chi[0], ref.chi_dot[0], ref.chi_ddot[0]
    v_ff = fc.feedforward(scn, t, input=input)
    acc, J_chi, J_rate, J_v = _fd_accel(chart, chi, chi_dot, v_ff, input)
    np.testing.assert_allclose(acc, chi_ddot, rtol=1e-10, atol=1e-10)  # the feed-forward makes the reference exact
    A, B = fc.error_dynamics(scn, t, input=input)
    expected_A = np.block([[np.zeros((2, 2)), np.eye(2)], [J_chi, J_rate]])
    expected_B = np.vstack([np.zeros((2, 2)), -J_v])
    np.testing.assert_allclose(A, expected_A, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(B, expected_B, rtol=1e-6, atol=1e-9)
    lin = ct.linearize(fc.error_system(scn, input=input), np.zeros(4), v_ff, t=t)
    np.testing.assert_allclose(lin.A, A, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(lin.B, B, rtol=1e-5, atol=1e-9)


def test_error_dynamics_feed_lqr():
    """An LQR gain on (A, B) stabilises the linearised error: the closed loop's eigenvalues are stable."""
    A, B = fc.error_dynamics(short(20.0), 5.0)
    K, _, poles = ct.lqr(A, B, np.eye(4), np.eye(2))
    assert np.all(np.real(poles) < 0) and np.all(np.real(np.linalg.eigvals(A - B @ K)) < 0)


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="`input`"):
        fc.error_dynamics(short(), 0.1, input="force")
    with pytest.raises(ValueError, match="`time.integrator`"):
        fc.plant(short(**{"time.integrator": "rk45"}), dt=1e-3)
    with pytest.raises(ValueError, match="`controller`"):
        fc.controller(short(), "nonsense")


# ---------------------------------------------------------------------------- the full-pose task (plane paths)
def short_pose(name: str = "circle", final: float = 0.5):
    return fosmc.load_scenario(name).replace({"time.final": final})


def test_pose_plant_and_controller_have_the_pose_signals():
    for sys in (fc.plant("circle"), fc.plant("circle", dt=1e-3)):
        assert sys.state_labels == list(fc.PLANT_STATES) and sys.input_labels == ["tau_R", "tau_L"]
        assert sys.output_labels == ["x", "y", "theta", "v", "omega"] == list(fc.POSE_OUTPUTS)
    ctrl = fc.controller("circle", "pose_fosmc")
    assert ctrl.input_labels == list(fc.POSE_OUTPUTS) and ctrl.output_labels == ["tau_R", "tau_L"]
    assert ctrl.dt == 1e-3 and fc.outputs_of("lemniscate") == fc.POSE_OUTPUTS


@pytest.mark.parametrize("scenario, name", [("circle", "pose_fosmc"), ("circle", "kanayama_pd"),
                                            ("lemniscate", "backstepping")])
def test_pose_interconnect_round_trip_reproduces_simulate(scenario, name):
    scn = short_pose(scenario)
    res = fosmc.simulate(scn, name)
    T = np.arange(scn.time.n_steps + 1) * scn.time.step
    resp = ct.input_output_response(fc.closed_loop(scn, name), T, 0, fc.initial_state(scn))
    assert resp.output_labels == ["x", "y", "theta", "v", "omega", "tau_R", "tau_L"]
    y = resp.outputs
    np.testing.assert_allclose(y[0:5].T, res.x[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[5:7].T, res.tau[:, 0], rtol=0, atol=1e-12)
    assert np.max(np.abs(y[5:7])) > 0.01  # the controller acted


def test_a_controller_of_the_other_task_is_refused_naming_the_argument():
    with pytest.raises(ValueError, match="`controller` .proposed. solves the chart task.*pose_fosmc"):
        fc.controller("circle", "proposed")
    with pytest.raises(ValueError, match="`controller` .kanayama_pd. solves the pose task.*ntsmc"):
        fc.closed_loop(short(), "kanayama_pd")
    with pytest.raises(ValueError, match="`scenario` 'circle' is a plane path"):
        fc.error_dynamics("circle", 1.0)
