"""``adaptive_nn_smc``: the oracle, the compiled loop, and the Lyapunov function of Lewis et al. (1995)."""

import numpy as np
import pytest

import fosmc
from fosmc.config import load_scenario
from fosmc.controllers import Measurement, build_controller
from fosmc.problem import Problem
from fosmc.robot import ChartY, RobotParams

from oracle.rivals import PlainPython, lockstep

RTOL = 1e-12
GAINS = {"adaptive_nn_smc.lam": [3.0, 4.0], "adaptive_nn_smc.kv": [20.0, 8.0], "adaptive_nn_smc.ks": [0.5, 0.3],
         "adaptive_nn_smc.boundary": [0.05, 0.02], "adaptive_nn_smc.network.learning_rate": 200.0}


def paper(final, **overrides):
    return load_scenario("paper").replace({"time.final": final, **overrides})


def test_adaptive_nn_smc_equals_its_oracle_step_by_step():
    first = paper(1.0, **GAINS)
    second = first.replace({"adaptive_nn_smc.kv": [5.0, 30.0], "adaptive_nn_smc.network.learning_rate": 50.0,
                            "adaptive_nn_smc.network.leakage": 0.1, "initial.error": [-0.1, 0.2]})
    data = lockstep("adaptive_nn_smc", [first, second], internals={"r": "r", "h_hat": "h_hat"})
    shipped, oracle = data["shipped"], data["oracle"]
    assert np.all(np.abs(shipped["u"] - oracle["u"]) <= 1e-10 * (oracle["size_u"] + 1.0))
    np.testing.assert_allclose(shipped["r"], oracle["r"], rtol=0, atol=1e-13)
    np.testing.assert_allclose(shipped["h_hat"], oracle["h_hat"], rtol=1e-9, atol=1e-12)
    assert np.abs(oracle["h_hat"]).max() > 0.1 * np.abs(oracle["u"]).max()  # the network carries part of u


def test_compiled_loop_is_the_python_step():
    runs = [paper(0.5, **GAINS), paper(0.5, **{**GAINS, "adaptive_nn_smc.kv": [3.0, 2.0], "seed": 3})]
    problem = Problem.from_scenarios(runs)
    compiled = fosmc.simulate(problem, build_controller("adaptive_nn_smc", runs), every=3)
    python = fosmc.simulate(problem, PlainPython(build_controller("adaptive_nn_smc", runs)), every=3)
    assert compiled.metadata["driver"] == "compiled"
    for series in ("x", "u", "tau", "r", "h_hat", "weight_norm"):
        np.testing.assert_allclose(getattr(compiled, series), getattr(python, series), rtol=0, atol=1e-12)


def test_lyapunov_function_decreases_when_the_network_can_represent_the_plant():
    """Lewis et al. 1995: with f = H*ᵀξ(z) exactly, V = ½ rᵀM̄r + ½ tr(H̃ᵀH̃)/λ_H obeys
    V̇ = −rᵀK_v r − K_s rᵀ sat(r/φ) (σ = 0).

    The plant is the chart dynamics with the 'unknown' function replaced by H*ᵀξ(z) (seeded
    random weights H*), i.e. M̄ṙ = −V̄r + H*ᵀξ − u, integrated by RK4 (10 substeps) under the
    controller's zero-order hold. V must not rise from sample to sample beyond the hold's
    O(h²), and its drop must equal the integral of the dissipation to 2 %.
    """
    s = paper(4.0, **GAINS)
    ctrl = build_controller("adaptive_nn_smc", s)
    net, g = ctrl.network, s.adaptive_nn_smc
    lam, kv, ks, phi, rate = (np.array(g.lam), np.array(g.kv), np.array(g.ks), np.array(g.boundary),
                              g.network.learning_rate)
    H_star = np.random.default_rng(5).normal(size=(net.n_nodes, 2)) * np.array([4.0, 2.0])
    chart = ChartY(RobotParams(mass=10.0, inertia=5.0))
    reference = Problem.from_scenarios(s).reference
    h = s.time.step

    def parts(t, xi):
        ref = reference.sample(t)
        e, e_dot = ref.chi[0] - xi[:2], ref.chi_dot[0] - xi[2:]
        z = np.concatenate([e, e_dot, ref.chi[0], ref.chi_dot[0], ref.chi_ddot[0]])
        M = chart.reduced_mass(np.array([xi[1]]))[0]
        V = chart.reduced_coriolis(np.array([xi[1]]), np.array([xi[3]]))[0]
        return ref, e, e_dot, e_dot + lam * e, net.features(z[None])[0], M, V

    def rhs(t, xi, u):
        ref, e, e_dot, r, features, M, V = parts(t, xi)
        r_dot = np.linalg.solve(M, -V @ r + H_star.T @ features - u)
        return np.concatenate([xi[2:], ref.chi_ddot[0] + lam * e_dot - r_dot])

    ref0 = reference.sample(0.0)
    xi = np.concatenate([ref0.chi[0] - np.array([0.3, 0.3]), ref0.chi_dot[0]])
    state, values, dissipation = None, [], []
    for n in range(s.time.n_steps + 1):
        t = n * h
        m = Measurement(xi[None, :2].copy(), xi[None, 2:].copy())
        if state is None:
            state = ctrl.init(1, m, reference.sample(t))
        _, e, e_dot, r, _, M, _ = parts(t, xi)
        H_tilde = H_star - state.fields.H[0]  # Ĥ(t_n), before this step's update
        values.append(0.5 * r @ M @ r + 0.5 * np.sum(H_tilde**2) / rate)
        dissipation.append(r @ (kv * r) + r @ (ks * np.clip(r / phi, -1, 1)))
        u, state = ctrl.step(t, m, reference.sample(t), state)
        if n == s.time.n_steps:
            break
        dt = h / 10
        for i in range(10):
            ti = t + i * dt
            k1 = rhs(ti, xi, u[0])
            k2 = rhs(ti + dt / 2, xi + dt / 2 * k1, u[0])
            k3 = rhs(ti + dt / 2, xi + dt / 2 * k2, u[0])
            k4 = rhs(ti + dt, xi + dt * k3, u[0])
            xi = xi + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    V, D = np.array(values), np.array(dissipation)
    drop = V[-1] - V[0]
    predicted = -np.sum(0.5 * (D[1:] + D[:-1])) * h
    assert drop < -0.5 * V[0]  # it learns: most of V (mostly the weight error) is gone
    np.testing.assert_allclose(drop, predicted, rtol=0.02)
    assert np.max(np.diff(V)) <= 1e-3 * V[0]


@pytest.mark.parametrize("field, value", [("adaptive_nn_smc.kv", [0.0, 1.0]), ("adaptive_nn_smc.ks", [-1.0, 0.0])])
def test_bad_gains_are_refused_naming_the_field(field, value):
    with pytest.raises(fosmc.ScenarioError, match=field.replace(".", r"\.")):
        paper(1.0, **{field: value})
