"""``super_twisting``: the oracle, the compiled loop, and Moreno & Osorio's Lyapunov function on the nominal plant."""

import numpy as np
import pytest

import fosmc
from fosmc.config import load_scenario
from fosmc.controllers import build_controller
from fosmc.controllers.super_twisting import lyapunov_matrices, lyapunov_reaching_bound
from fosmc.problem import Problem

from oracle.rivals import PlainPython, lockstep

RTOL = 1e-12
#: The nominal plant: the controller's model is exact (no mismatch, friction, disturbance or torque limit).
NOMINAL = {"mismatch.mass": 0.0, "mismatch.inertia": 0.0, "mismatch.wheel_radius": 0.0, "friction.viscous_v": 0.0,
           "friction.viscous_omega": 0.0, "friction.coulomb_v": 0.0, "friction.coulomb_omega": 0.0,
           "disturbance.terms": [], "actuator.torque_limit": None}


def paper(final, **overrides):
    return load_scenario("paper").replace({"time.final": final, **overrides})


def test_super_twisting_equals_its_oracle_step_by_step():
    first = paper(1.0, **{"super_twisting.lam": [4.0, 6.0], "super_twisting.k1": [2.0, 0.5],
                          "super_twisting.k2": [3.0, 1.0]})
    second = first.replace({"super_twisting.lam": [8.0, 3.0], "super_twisting.k1": [0.3, 1.5],
                            "super_twisting.k2": [0.5, 6.0], "robot.com_offset": 0.04, "initial.error": [-0.1, 0.2]})
    data = lockstep("super_twisting", [first, second], internals={"r": "r", "w": "w_used"})
    shipped, oracle = data["shipped"], data["oracle"]
    assert np.all(np.abs(shipped["u"] - oracle["u"]) <= RTOL * (oracle["size_u"] + 1.0))
    np.testing.assert_allclose(shipped["r"], oracle["r"], rtol=0, atol=1e-13)
    np.testing.assert_allclose(shipped["w"], oracle["w"], rtol=0, atol=1e-12)
    assert np.abs(oracle["w"]).max() > 0.1  # the integral term carries weight: a wrong update would show


def test_compiled_loop_is_the_python_step():
    runs = [paper(0.5), paper(0.5, **{"super_twisting.k2": [3.0, 2.0], "mismatch.mass": 0.4, "seed": 3})]
    problem = Problem.from_scenarios(runs)
    compiled = fosmc.simulate(problem, build_controller("super_twisting", runs), every=3)
    python = fosmc.simulate(problem, PlainPython(build_controller("super_twisting", runs)), every=3)
    assert compiled.metadata["driver"] == "compiled"
    for series in ("x", "u", "tau", "r", "w"):
        np.testing.assert_allclose(getattr(compiled, series), getattr(python, series), rtol=0, atol=1e-12)


def test_reaches_the_surface_in_finite_time_within_the_lyapunov_bound():
    """Nominal plant, so x₂ = −w and the loop is the unperturbed super-twisting system.

    Moreno & Osorio's V = ζᵀPζ must (1) obey its own derivative, V̇ = −|s|^{−1/2} ζᵀQζ,
    along the run (a wrong term in the law breaks this identity; checked while |s| > 10⁻³,
    where the control grid resolves the dynamics), (2) stay under √V₀ − γt/2, and (3) s must
    reach the band |s| ≤ 10⁻⁴ for good before the bound T = 2√V₀/γ.
    """
    lam, k1, k2 = 2.0, np.array([1.5, 3.0]), np.array([2.0, 4.0])
    s = paper(6.0, **NOMINAL, **{"super_twisting.lam": [lam, lam], "super_twisting.k1": k1.tolist(),
                                 "super_twisting.k2": k2.tolist()})
    res = fosmc.simulate(s, "super_twisting", record=("r", "w"))
    assert res.all_success
    t, S, W = res.t, res.r[:, 0], res.w[:, 0]
    for j in range(2):
        P, Q = lyapunov_matrices(k1[j], k2[j])
        zeta = np.stack([np.sqrt(np.abs(S[:, j])) * np.sign(S[:, j]), -W[:, j]], axis=1)
        V = np.einsum("ni,ij,nj->n", zeta, P, zeta)
        p_eig, q_eig = np.linalg.eigvalsh(P), np.linalg.eigvalsh(Q)
        gamma = np.sqrt(p_eig[0]) * q_eig[0] / p_eig[-1]
        bound_T = lyapunov_reaching_bound(S[0, j], -W[0, j], k1[j], k2[j])
        np.testing.assert_allclose(bound_T, 2 * np.sqrt(V[0]) / gamma)
        outside = np.flatnonzero(np.abs(S[:, j]) > 1e-4)
        reach = t[outside[-1] + 1]
        assert 0 < reach <= bound_T, (reach, bound_T)
        until = t <= reach
        assert np.all(np.sqrt(V[until]) <= np.sqrt(V[0]) - 0.5 * gamma * t[until] + 1e-9)
        # (1): the identity, integrated by the trapezoid rule where |s| > 1e-3
        resolved = np.flatnonzero(np.abs(S[:, j]) > 1e-3)
        end = resolved[np.argmax(np.diff(resolved) > 1)] if np.any(np.diff(resolved) > 1) else resolved[-1]
        rate = -np.einsum("ni,ij,nj->n", zeta, Q, zeta) / np.sqrt(np.abs(S[:, j]))
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
        drop = V[:end + 1] - V[0]
        assert np.abs(drop - integral[:end + 1]).max() <= 0.02 * abs(drop[-1]), j


def test_lyapunov_bound_needs_positive_gains():
    P, Q = lyapunov_matrices(1.0, 1.0)
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.all(np.linalg.eigvalsh(Q) > 0)
    P, Q = lyapunov_matrices(1.0, -0.5)
    assert np.linalg.eigvalsh(P)[0] < 0 or np.linalg.eigvalsh(Q)[0] < 0


@pytest.mark.parametrize("field", ["super_twisting.k1", "super_twisting.k2", "super_twisting.lam"])
def test_bad_gains_are_refused_naming_the_field(field):
    with pytest.raises(fosmc.ScenarioError, match=field.replace(".", r"\.")):
        paper(1.0, **{field: [0.0, 1.0]})
