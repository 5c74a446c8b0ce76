"""``smc``: the oracle, the compiled loop against the Python step, and Slotine & Li's boundary-layer bound."""

import numpy as np
import pytest

import fosmc
from fosmc.config import load_scenario
from fosmc.controllers import build_controller
from fosmc.kernels.chart_model import forward
from fosmc.problem import Problem

from oracle.rivals import PlainPython, lockstep

RTOL = 1e-12


def paper(final, **overrides):
    return load_scenario("paper").replace({"time.final": final, **overrides})


def test_smc_equals_its_oracle_step_by_step():
    """u and s equal the literal law at every sample, two runs with their own gains (one off-axle)."""
    first = paper(1.0, **{"smc.lam": [4.0, 6.0], "smc.gain": [2.0, 0.5], "smc.boundary": [0.05, 0.02]})
    second = first.replace({"smc.lam": [8.0, 3.0], "smc.gain": [0.3, 1.5], "smc.boundary": [0.01, 0.1],
                            "robot.com_offset": 0.05, "initial.error": [-0.1, 0.2]})
    data = lockstep("smc", [first, second], internals={"r": "r"})
    shipped, oracle = data["shipped"], data["oracle"]
    assert np.all(np.abs(shipped["u"] - oracle["u"]) <= RTOL * (oracle["size_u"] + 1.0))
    np.testing.assert_allclose(shipped["r"], oracle["r"], rtol=0, atol=1e-13)
    # the switching term matters: both the saturated and the linear part of sat(s/φ) are visited
    ratio = np.abs(oracle["r"]) / np.array([[0.05, 0.02], [0.01, 0.1]])
    assert (ratio > 1).any() and ((ratio < 1) & (ratio > 0.01)).any()


def test_compiled_loop_is_the_python_step():
    runs = [paper(0.5), paper(0.5, **{"smc.gain": [3.0, 2.0], "mismatch.mass": 0.4, "seed": 3})]
    problem = Problem.from_scenarios(runs)
    compiled = fosmc.simulate(problem, build_controller("smc", runs), every=3)
    python = fosmc.simulate(problem, PlainPython(build_controller("smc", runs)), every=3)
    assert compiled.metadata["driver"] == "compiled" and python.metadata["driver"] == "python"
    for series in ("x", "u", "tau", "r"):
        np.testing.assert_allclose(getattr(compiled, series), getattr(python, series), rtol=0, atol=1e-12)


def _uncertainty(result, scenario):
    """Δ = χ̈ − a per period: the true mean acceleration minus the one the nominal model commanded."""
    chi, chi_dot, u = result.chi[:, 0], result.chi_dot[:, 0], result.u[:, 0]
    m, inertia = scenario.robot.mass, scenario.robot.inertia
    commanded = np.array([forward(u[n, 0], u[n, 1], chi_dot[n, 0], chi_dot[n, 1], np.sin(chi[n, 1]),
                                  np.cos(chi[n, 1]), m, inertia, 0.0, False) for n in range(u.shape[0] - 1)])
    return np.diff(chi_dot, axis=0) / scenario.time.step - commanded


def _run(k, lam=5.0, phi=0.02):
    s = paper(20.0, **{"actuator.torque_limit": None, "smc.lam": [lam, lam], "smc.boundary": [phi, phi],
                       "smc.gain": list(map(float, k))})
    return s, fosmc.simulate(s, "smc", record=("chi", "chi_dot", "u", "r", "error"))


def test_boundary_layer_bounds_the_steady_state_error():
    """Slotine & Li §7.2: with k above the uncertainty in χ̈, |s| ≤ φ once reached and then |χ̄| ≤ φ/λ.

    The paper scenario (mismatch, friction, disturbance; no torque limit) with k set to 1.25 ×
    the measured sup|Δ|: the bound must hold, and be nearly tight (inside the layer
    s ≈ φ Δ / k, so max|s| approaches 0.8 φ) — a loose bound would not test anything. With
    k at half of sup|Δ| the layer is left: the bound is the theory's, not luck.
    """
    lam, phi = 5.0, 0.02
    s, first = _run([1.0, 1.0], lam, phi)
    delta = np.abs(_uncertainty(first, s)[1000:]).max(axis=0)
    k = 1.25 * delta
    s, res = _run(k, lam, phi)
    assert res.all_success
    sup = np.abs(_uncertainty(res, s)[1000:]).max(axis=0)
    assert np.all(sup < k), (sup, k)  # the theorem's premise holds on this run
    reach = int(np.argmax(np.all(np.abs(res.r[:, 0]) <= phi, axis=1)))
    settled = reach + int(5.0 / lam / s.time.step)  # e = s/(p + λ): five time constants after the layer
    s_max = np.abs(res.r[reach:, 0]).max(axis=0)
    e_max = np.abs(res.error[settled:, 0]).max(axis=0)
    assert np.all(s_max <= phi * (1 + 1e-3)), s_max
    assert np.all(e_max <= phi / lam), (e_max, phi / lam)
    assert np.all(s_max >= 0.5 * phi), s_max  # nearly tight: the layer, not a huge gain, bounds the error
    _, weak = _run(0.5 * delta, lam, phi)
    assert np.any(np.abs(weak.r[reach + 1000:, 0]).max(axis=0) > phi)


@pytest.mark.parametrize("field, value", [("smc.lam", [0.0, 1.0]), ("smc.boundary", [-1.0, 1.0])])
def test_bad_gains_are_refused_naming_the_field(field, value):
    with pytest.raises(fosmc.ScenarioError, match=field.replace(".", r"\.")):
        paper(1.0, **{field: value})
