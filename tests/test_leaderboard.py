"""The tournament's statistics on synthetic rows: CVaR, intervals with failures, ranks, paired shares."""

import math

import numpy as np
import pandas as pd
import pytest

from fosmc.experiments.tournament import leaderboard as lb


def rows(controller, l2, effort=0.01, success=None, scenario="s", plant="model", config="tuned"):
    n = len(l2)
    success = [True] * n if success is None else success
    return pd.DataFrame({"scenario": scenario, "plant": plant, "controller": controller, "config": config,
                         "draw": np.arange(n), "l2": l2, "effort": effort, "chattering_index": 0.0,
                         "success": success, **{m: 1.0 for m in ("l2_y", "l2_theta", "transient_l2_y",
                                                                  "transient_l2_theta", "steady_rms_y",
                                                                  "steady_rms_theta", "iae_y", "iae_theta",
                                                                  "peak_torque", "control_energy", "tv_torque",
                                                                  "peak_grip")}})


def test_cvar_is_the_mean_of_the_worst_tail():
    x = np.arange(1.0, 33.0)  # 32 draws: the worst ⌈1.6⌉ = 2
    assert lb.cvar(x) == pytest.approx(31.5)
    assert lb.cvar(np.arange(1.0, 101.0)) == pytest.approx(np.mean([96, 97, 98, 99, 100]))
    assert math.isinf(lb.cvar([1.0, 2.0, math.inf]))


def test_failures_count_as_infinite_objective_and_drop_out_of_the_other_medians():
    data = rows("a", [0.1, 0.2, 0.3, 0.4], success=[True, True, True, False])
    board = lb.leaderboard(data, weight=1.0).set_index("metric")
    assert board.loc["failure_rate", "median"] == pytest.approx(0.25)
    assert board.loc["l2", "median"] == pytest.approx(0.2) and board.loc["l2", "n"] == 3
    J = lb.objective_values(data, 1.0)
    assert math.isinf(J[3]) and J[0] == pytest.approx(0.11)
    assert board.loc["objective", "median"] == pytest.approx(np.median([0.11, 0.21, 0.31, math.inf]))
    assert math.isinf(board.loc["cvar95_l2", "median"])
    assert board.loc["objective", "lo"] <= board.loc["objective", "median"] <= board.loc["objective", "hi"]


def test_intervals_are_reproducible_and_cover_the_median():
    rng = np.random.default_rng(1)
    data = rows("a", rng.lognormal(-2, 0.3, 32))
    a, b = lb.leaderboard(data, 1.0), lb.leaderboard(data, 1.0)
    pd.testing.assert_frame_equal(a, b)
    r = a.set_index("metric").loc["l2"]
    assert r["lo"] < r["median"] < r["hi"]


def test_ranks_order_by_median_then_failures_and_share_ties():
    data = pd.concat([rows("a", [0.1] * 4), rows("b", [0.2] * 4), rows("c", [0.1] * 4),
                      rows("d", [0.1] * 4, success=[False] * 4), rows("e", [0.1] * 4, success=[False, False, False, True])])
    r = lb.rankings(data, weights=(1.0,)).set_index("controller")["rank"]
    assert r["a"] == r["c"] == 1 and r["b"] == 3
    assert r["e"] == 4 and r["d"] == 5  # both ∞; fewer failures first


def test_ranking_moves_with_the_effort_price():
    data = pd.concat([rows("thrifty", [0.2] * 4, effort=0.001), rows("greedy", [0.1] * 4, effort=0.5)])
    r = lb.rankings(data, weights=(0.0, 1.0))
    at = lambda w: r[r["w"] == w].set_index("controller")["rank"]  # noqa: E731
    assert at(0.0)["greedy"] == 1 and at(1.0)["thrifty"] == 1


def test_paired_shares_and_ratios():
    ref = rows("proposed", [0.1, 0.1, 0.1, 0.1], effort=0.02)
    rival = rows("x", [0.05, 0.2, 0.2, 0.1], effort=0.04, success=[True, True, False, True])
    out = lb.paired(pd.concat([ref, rival]), {"s": "proposed"}, weight=0.0).iloc[0]
    assert out["won"] == pytest.approx(0.5) and out["lost"] == pytest.approx(0.25) and out["tied"] == pytest.approx(0.25)
    assert out["both"] == 3 and out["l2_ratio"] == pytest.approx(1.0) and out["effort_ratio"] == pytest.approx(2.0)


def test_matched_ranking_flags_a_rival_that_could_not_spend_as_little():
    ref = rows("proposed", [0.1] * 4, effort=0.01)
    cheap = rows("cheap", [0.2] * 4, effort=0.005, config="matched")
    dear = rows("dear", [0.05] * 4, effort=0.5, config="matched")
    out = lb.matched_ranking(pd.concat([ref, cheap, dear]), {"s": "proposed"}).set_index("controller")
    assert out.loc["cheap", "matched"] and not out.loc["dear", "matched"]
    assert list(out.sort_values("rank").index) == ["dear", "proposed", "cheap"]


def test_another_familys_channels_get_their_own_rows_and_labels():
    """The full-pose family scores e_x, e_y, e_θ: their per-channel metrics get rows and labels too."""
    data = rows("a", [0.1, 0.2, 0.3])
    for c in ("x", "y", "theta"):
        for m in ("l2", "transient_l2", "steady_rms", "iae"):
            data[f"{m}_{c}"] = 0.1
    board = lb.leaderboard(data.drop(columns=["l2_theta"]).assign(l2_theta=0.1), 1.0)
    assert {"l2_x", "transient_l2_x", "steady_rms_x", "iae_x"} <= set(board["metric"])
    assert lb.metric_info("steady_rms_x").label == "steady RMS[e_x]" and lb.metric_info("iae_theta").unit == "rad·s"
    with pytest.raises(KeyError):
        lb.metric_info("nonsense")
