"""``ctc_pd`` and ``ctc_pid``: the oracle, the compiled loop, and the closed-form error dynamics on the nominal plant."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

import fosmc
from fosmc.config import load_scenario
from fosmc.controllers import build_controller
from fosmc.problem import Problem

from oracle.rivals import PlainPython, lockstep

RTOL = 1e-12
NOMINAL = {"mismatch.mass": 0.0, "mismatch.inertia": 0.0, "mismatch.wheel_radius": 0.0, "friction.viscous_v": 0.0,
           "friction.viscous_omega": 0.0, "friction.coulomb_v": 0.0, "friction.coulomb_omega": 0.0,
           "disturbance.terms": [], "actuator.torque_limit": None}


def paper(final, **overrides):
    return load_scenario("paper").replace({"time.final": final, **overrides})


@pytest.mark.parametrize("name", ["ctc_pd", "ctc_pid"])
def test_ctc_equals_its_oracle_step_by_step(name):
    extra = {f"{name}.ki": [20.0, 5.0]} if name == "ctc_pid" else {}
    first = paper(1.0, **{f"{name}.kp": [30.0, 12.0], f"{name}.kd": [8.0, 5.0]}, **extra)
    second = first.replace({f"{name}.kp": [5.0, 60.0], "robot.com_offset": 0.05, "initial.error": [-0.1, 0.2]})
    data = lockstep(name, [first, second], internals={"integral": "iota_used"})
    shipped, oracle = data["shipped"], data["oracle"]
    assert np.all(np.abs(shipped["u"] - oracle["u"]) <= RTOL * (oracle["size_u"] + 1.0))
    np.testing.assert_allclose(shipped["integral"], oracle["integral"], rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", ["ctc_pd", "ctc_pid"])
def test_compiled_loop_is_the_python_step(name):
    runs = [paper(0.5), paper(0.5, **{f"{name}.kp": [3.0, 2.0], "mismatch.mass": 0.4, "seed": 3})]
    problem = Problem.from_scenarios(runs)
    compiled = fosmc.simulate(problem, build_controller(name, runs), every=3)
    python = fosmc.simulate(problem, PlainPython(build_controller(name, runs)), every=3)
    assert compiled.metadata["driver"] == "compiled"
    for series in ("x", "u", "tau", "integral"):
        np.testing.assert_allclose(getattr(compiled, series), getattr(python, series), rtol=0, atol=1e-12)


def pd_closed_form(t, kp, kd, e0, de0):
    """e(t) of ë + K_d ė + K_p e = 0 with e(0) = e0, ė(0) = de0 (under-, critically or over-damped)."""
    disc = kd * kd - 4.0 * kp
    if abs(disc) < 1e-12:
        r = -kd / 2
        return (e0 + (de0 - r * e0) * t) * np.exp(r * t)
    if disc < 0:
        a, w = -kd / 2, math.sqrt(-disc) / 2
        return np.exp(a * t) * (e0 * np.cos(w * t) + (de0 - a * e0) / w * np.sin(w * t))
    r1, r2 = (-kd + math.sqrt(disc)) / 2, (-kd - math.sqrt(disc)) / 2
    c1 = (de0 - r2 * e0) / (r1 - r2)
    return c1 * np.exp(r1 * t) + (e0 - c1) * np.exp(r2 * t)


def _deviation(name, step, gains, closed_form):
    s = paper(3.0, **NOMINAL, **{"time.step": step, "initial.error_rate": [0.1, -0.2]},
              **{f"{name}.{k}": v for k, v in gains.items()})
    res = fosmc.simulate(s, name, record=("error",))
    assert res.all_success
    return max(np.abs(res.error[:, 0, j] - closed_form(res.t, j)).max() for j in range(2))


def test_ctc_pd_follows_the_closed_form_error_dynamics():
    """On the nominal undisturbed plant χ̄̈ + K_d χ̄̇ + K_p χ̄ = 0: the run converges to the closed
    form at first order in h (the zero-order hold), one channel under- and one over-damped."""
    kp, kd = [25.0, 16.0], [6.0, 10.0]
    e0, de0 = (0.3, 0.3), (0.1, -0.2)
    form = lambda t, j: pd_closed_form(t, kp[j], kd[j], e0[j], de0[j])  # noqa: E731
    dev = [_deviation("ctc_pd", h, {"kp": kp, "kd": kd}, form) for h in (1e-3, 5e-4)]
    assert dev[0] < 2e-3 * 0.3
    assert 1.8 < dev[0] / dev[1] < 2.2, dev


def test_ctc_pid_follows_the_closed_form_error_dynamics():
    """χ̄⃛ + K_d χ̄̈ + K_p χ̄̇ + K_i χ̄ = 0: the matrix exponential of the companion matrix of [ι, χ̄, χ̄̇]."""
    kp, kd, ki = [25.0, 16.0], [6.0, 10.0], [20.0, 30.0]
    e0, de0 = (0.3, 0.3), (0.1, -0.2)

    def form(t, j):
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki[j], -kp[j], -kd[j]]])
        return np.array([(expm(A * tt) @ np.array([0.0, e0[j], de0[j]]))[1] for tt in t])

    dev = [_deviation("ctc_pid", h, {"kp": kp, "kd": kd, "ki": ki}, form) for h in (1e-3, 5e-4)]
    assert dev[0] < 2e-3 * 0.3
    assert 1.8 < dev[0] / dev[1] < 2.2, dev


def test_ctc_pid_removes_a_constant_disturbance_that_pd_leaves():
    """A constant yaw torque d₃ is a constant Δ = −d₃/I in the Θ channel's acceleration: PD settles
    at the offset χ̄₂ = d₃ / (I K_p), PID drives it to zero (the integral's reason)."""
    d3, kp = 1.0, 25.0
    push = {"disturbance.terms": [{"kind": "step", "amplitude": [0.0, 0.0, d3], "start": 0.0}]}
    base = {**NOMINAL, **push, "initial.error": [0.0, 0.0]}
    gains = {"kp": [kp, kp], "kd": [10.0, 10.0]}
    pd = fosmc.simulate(paper(10.0, **base, **{f"ctc_pd.{k}": v for k, v in gains.items()}), "ctc_pd")
    pid = fosmc.simulate(paper(10.0, **base, **{f"ctc_pid.{k}": v for k, v in gains.items()},
                               **{"ctc_pid.ki": [20.0, 20.0]}), "ctc_pid")
    late = pd.t >= 8.0
    offset = d3 / (load_scenario("paper").robot.inertia * kp)
    np.testing.assert_allclose(pd.error[late, 0, 1], offset, rtol=1e-3)
    assert np.abs(pid.error[late, 0, 1]).max() < 1e-3 * offset
