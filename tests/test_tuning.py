"""The gain-tuning procedure: its objective, determinism, and that it improves on the start."""

import numpy as np
import pytest

from fosmc.config import parse_scenario
from fosmc.experiments.tuning import chattering_index, objective, tune
from fosmc.result import Result

SMALL = {
    "time": {"final": 1.0},
    "initial": {"error": [0.2, 0.2]},
    "actuator": {"torque_limit": 10.0},
    "disturbance": {"terms": [{"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]}]},
}


def fake_result(tau, error, success=(True,)):
    t = np.linspace(0.0, 1.0, tau.shape[0])
    return Result(t=t, series={"tau": tau, "error": error}, success=np.array(success), message=("",) * len(success))


def test_chattering_index_counts_full_range_swings_per_second():
    n = 1001
    square = np.where(np.arange(n) % 2 == 0, 10.0, -10.0)  # a full swing every sample
    tau = np.stack([square, square], axis=-1)[:, None, :]
    res = fake_result(tau, np.zeros((n, 1, 2)))
    # TV per wheel = 1000 swings × 20 N·m; over 2 τ_max T = 20 N·m·s → 1000 swings per second.
    np.testing.assert_allclose(chattering_index(res, 10.0), [1000.0])


def test_objective_is_the_l2_sum_plus_the_chattering_price_and_inf_on_failure():
    n = 101
    error = np.stack([np.full(n, 0.3), np.full(n, 0.4)], axis=-1)[:, None, :]
    tau = np.zeros((n, 1, 2))
    tau[50:, 0, :] = 5.0  # one half-range step on each wheel
    res = fake_result(tau, error)
    np.testing.assert_allclose(objective(res, None), [0.7])
    np.testing.assert_allclose(objective(res, 10.0, weight=1e-3), [0.7 + 1e-3 * 5.0 / 20.0])
    failed = fake_result(np.repeat(tau, 2, axis=1), np.repeat(error, 2, axis=1), success=(True, False))
    assert objective(failed, 10.0)[1] == np.inf


def test_tune_improves_on_the_start_and_is_deterministic():
    s = parse_scenario(SMALL)
    a = tune(s, "proposed", budget=8, rounds=2)
    b = tune(s, "proposed", budget=8, rounds=2)
    assert a.best == b.best and a.score == b.score
    assert a.score < 0.9 * a.initial_score  # the search finds clearly better gains than the start
    assert a.evaluations == 1 + 3 * 2 * 8
    assert set(a.best) >= {"controller.alpha", "controller.P1.0", "controller.network.learning_rate"}
    # The chosen gains reproduce the reported score on the tuning scenario.
    from fosmc.experiments.tuning import START

    tuned = s.replace({**START["proposed"], **a.best, "seed": s.seed + 1000})
    from fosmc.simulation import simulate

    res = simulate(tuned, "proposed", record=("error", "tau"))
    np.testing.assert_allclose(objective(res, 10.0), [a.score], rtol=1e-12)


def test_tune_rejects_ablations_and_bad_budgets():
    s = parse_scenario(SMALL)
    with pytest.raises(ValueError, match="ablations reuse the proposed gains"):
        tune(s, "proposed_delta0")
    with pytest.raises(ValueError, match="`budget` must be >= 2"):
        tune(s, "ntsmc", budget=1)


# ---------------------------------------------------------------------------- a plane path
def test_the_pose_objective_is_the_position_and_heading_l2_plus_the_price():
    """J = L²[‖p_d − p‖] + L²[e_θ] + ρ C on a result holding pose_error."""
    n = 101
    t = np.linspace(0.0, 1.0, n)
    pose_error = np.zeros((n, 1, 3))
    pose_error[:, 0, 2] = 0.4
    tau = np.zeros((n, 1, 2))
    tau[50:, 0, :] = 5.0
    res = Result(t=t, series={"pose_error": pose_error, "position_error": np.full((n, 1), 0.3), "tau": tau},
                 success=np.array([True]), message=("",))
    np.testing.assert_allclose(objective(res, None), [0.7])
    np.testing.assert_allclose(objective(res, 10.0, weight=1e-3), [0.7 + 1e-3 * 5.0 / 20.0])


def test_tuning_a_pose_controller_improves_on_its_start_and_refuses_the_other_task():
    from fosmc.config import load_scenario
    from fosmc.experiments.tuning import SEARCH_SPACES

    scn = load_scenario("circle").replace({"time.final": 1.0})
    result = tune(scn, "backstepping", budget=8, rounds=2)
    assert result.score <= result.initial_score and set(result.best) == set(SEARCH_SPACES["backstepping"])
    with pytest.raises(ValueError, match="is a chart controller; the scenario 'circle' tracks the pose task"):
        tune(scn, "ntsmc", budget=4, rounds=1)
