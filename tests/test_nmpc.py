"""``nmpc``: each solve against an independent optimiser, the held torque, the prediction against
the realisation on the nominal plant, and the reported cost per solve."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize

import fosmc
from fosmc.config import load_scenario
from fosmc.controllers import build_controller
from fosmc.problem import Problem

pytest.importorskip("casadi")

from oracle.reference import closed_loop  # noqa: E402

NOMINAL = {"mismatch.mass": 0.0, "mismatch.inertia": 0.0, "mismatch.wheel_radius": 0.0, "friction.viscous_v": 0.0,
           "friction.viscous_omega": 0.0, "friction.coulomb_v": 0.0, "friction.coulomb_omega": 0.0,
           "disturbance.terms": []}


def paper(final, **overrides):
    return load_scenario("paper").replace({"time.final": final, **overrides})


def oracle_first_torque(s, xi0, t0):
    """τ₀ of the same optimal control problem, solved apart: single shooting over the torques with
    scipy's SLSQP, the nominal chart model (docs/design.md) integrated by a numpy RK4 step."""
    g, N = s.nmpc, s.nmpc.horizon
    dt = 1.0 / g.rate
    m, inertia, rw, R = s.robot.mass, s.robot.inertia, s.robot.wheel_radius, s.robot.half_axle
    reference = Problem.from_scenarios(s).reference.sample_grid(t0 + np.arange(N + 1) * dt)
    ref = np.concatenate([reference.chi[:, 0], reference.chi_dot[:, 0]], axis=1)  # (N+1, 4)
    w = np.array(list(g.q_error) + list(g.q_rate))

    def f(x, tau):
        sin, cos = math.sin(x[1]), math.cos(x[1])
        u = np.array([(tau[0] + tau[1]) / (rw * sin), R * (tau[0] - tau[1]) / rw])  # TᵀB τ
        M = np.diag([m / sin**2, inertia])
        V = np.array([[-m * x[3] * cos / sin**3, 0.0], [0.0, 0.0]])
        return np.concatenate([x[2:], np.linalg.solve(M, u - V @ x[2:])])

    def cost(flat):
        tau = flat.reshape(N, 2)
        x, J = np.array(xi0, dtype=float), 0.0
        for k in range(N):
            J += w @ (ref[k] - x) ** 2 + g.r_torque * tau[k] @ tau[k]
            k1 = f(x, tau[k])
            k2 = f(x + dt / 2 * k1, tau[k])
            k3 = f(x + dt / 2 * k2, tau[k])
            k4 = f(x + dt * k3, tau[k])
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return J + g.terminal * (w @ (ref[N] - x) ** 2)

    limit = s.actuator.torque_limit
    best = minimize(cost, np.zeros(2 * N), method="SLSQP", bounds=[(-limit, limit)] * (2 * N),
                    options={"ftol": 1e-14, "maxiter": 500})
    assert best.success, best.message
    return best.x[:2]


def test_each_solve_is_the_optimum_of_its_problem():
    """The held torque at the first solves equals an independent optimiser's on the same problem;
    one of them is pressed against the torque limit (the constraint is the optimiser's, not a clip)."""
    s = paper(0.25, **{"nmpc.horizon": 8})
    res = fosmc.simulate(s, "nmpc", record=("x", "tau", "tau_command"))
    assert res.all_success
    hold = round(1.0 / (s.nmpc.rate * s.time.step))
    for n in (0, hold, 3 * hold):
        x = res.x[n, 0]
        xi = np.array([x[1], x[2], x[3] * math.sin(x[2]), x[4]])
        np.testing.assert_allclose(res.tau[n, 0], oracle_first_torque(s, xi, n * s.time.step), atol=2e-4 * 10.0)
    assert np.isclose(np.abs(res.tau[0, 0]).max(), s.actuator.torque_limit)
    np.testing.assert_allclose(res.tau_command, res.tau, atol=1e-12)  # nothing was clipped after the fact


def test_the_torque_is_held_between_solves():
    s = paper(0.6)
    res = fosmc.simulate(s, "nmpc", record=("tau",))
    hold = round(1.0 / (s.nmpc.rate * s.time.step))
    tau = res.tau[:-1, 0].reshape(-1, hold, 2)
    assert np.abs(tau - tau[:, :1]).max() <= 1e-12  # constant inside each period (the map TᵀB and back)
    assert np.all(np.abs(np.diff(tau[:, 0], axis=0)).max(axis=1) > 1e-6)  # and a new solve each period
    solves = res.metadata["controller"]["solves"]
    assert solves["solves"] == math.ceil((s.time.n_steps + 1) / hold) and solves["median_ms"] > 0
    assert solves["not_converged"] == 0


def _prediction_gap(rate):
    """max |ξ measured at solve j+1 − X₁ predicted by solve j| and the motion between solves, per state."""
    s = paper(1.0, **NOMINAL, **{"nmpc.rate": rate, "nmpc.horizon": int(0.5 * rate)})
    ctrl = build_controller("nmpc", s)
    hold = ctrl.hold
    predicted, measured = [], []

    class Watch:
        def init(self, batch, measurement, reference):
            return ctrl.init(batch, measurement, reference)

        def step(self, t, measurement, reference, state):
            n = state.n
            if n % hold == 0:
                measured.append(np.concatenate([measurement.chi[0], measurement.chi_dot[0]]))
            u, state = ctrl.step(t, measurement, reference, state)
            if n % hold == 0:
                predicted.append(state.guess[0][:4].copy())  # X₁ of this solve (the warm start's first state)
            return u, state

    closed_loop(Problem.from_scenarios(s), Watch())
    measured = np.array(measured)
    return np.abs(measured[1:] - np.array(predicted[:-1])).max(axis=0), np.abs(np.diff(measured, axis=0)).max(axis=0)


def test_prediction_is_the_realisation_on_the_nominal_plant():
    """With the model exact and the torque held, the state measured at the next solve is the one the
    previous solve predicted, up to the prediction's RK4 step: below 10⁻⁴ of the motion between
    solves at 20 Hz, and shrinking at RK4's order from 20 to 40 Hz in y and ẏ (÷16 to ÷32 measured;
    ÷8, third order, required)."""
    gap20, motion = _prediction_gap(20.0)
    gap40, _ = _prediction_gap(40.0)
    assert np.all(gap20 < 1e-4 * motion), gap20 / motion
    assert np.all(motion > 1e-3)  # the state moves between solves: the agreement is not trivial
    assert np.all(gap20[[0, 2]] / gap40[[0, 2]] > 8), gap20 / gap40


def test_rate_must_divide_the_control_rate():
    with pytest.raises(ValueError, match=r"nmpc\.rate"):
        build_controller("nmpc", paper(1.0, **{"nmpc.rate": 30.0}))


def test_without_casadi_the_message_names_the_extra(monkeypatch):
    import fosmc.controllers.nmpc as nmpc

    monkeypatch.setattr(nmpc, "casadi_available", lambda: False)
    with pytest.raises(ValueError, match=r"fosmc\[nmpc\]"):
        build_controller("nmpc", paper(1.0))
