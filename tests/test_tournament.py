"""The tournament: equal budgets, held-out draws apart, batched trials, resume, executors, files, CLI."""

import math
import re

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import fosmc
from fosmc.cli import app
from fosmc.config import load_scenario, parse_scenario
from fosmc.experiments import tournament as T
from fosmc.experiments.tournament import report as R
from fosmc.experiments.engine.executors import SerialExecutor, ThreadExecutor
from fosmc.experiments.engine.store import read_table

#: A tiny tournament: 0.5 s runs, two entrants beside the proposed controller, one structural choice.
TINY = T.Budget(trials=4, per_round=2, draws=2, holdout=3, mujoco_draws=0, startup=2, final=0.5)
ENTRANTS = ("proposed", "ctc_pd", "ntsmc")


def tiny(**kw):
    return T.Tournament(scenarios=("paper",), entrants=ENTRANTS, budget=kw.pop("budget", TINY), **kw)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tournament")
    return R.run(folder, tiny(), SerialExecutor())


def test_every_entrant_gets_the_same_budget_and_the_same_training_draws(finished):
    result = finished[0]
    trials = result.trials
    counts = trials.groupby("controller").size()
    assert set(counts.index) == set(ENTRANTS) and set(counts) == {TINY.trials * TINY.draws}
    seeds = {c: tuple(sorted(set(part["seed"]))) for c, part in trials.groupby("controller")}
    assert len(set(seeds.values())) == 1 and len(next(iter(seeds.values()))) == TINY.draws
    held = set(result.heldout["seed"])
    assert len(held) == TINY.holdout and not held & set(trials["seed"])  # held-out draws have other seeds
    # other draws, not only other noise: the drawn plants differ
    base = load_scenario("paper")
    train = T._draws(base, 2025, TINY.draws)
    test = T._draws(base, 2026, TINY.holdout)
    assert {d.mismatch.mass for d in train}.isdisjoint({d.mismatch.mass for d in test})


def test_trials_are_batched_one_simulation_per_structure(monkeypatch, tmp_path):
    """A round's sets × draws are one simulate call per batch key (the proposed controller's α
    splits a round by option; ctc_pd has none): never one call per trial."""
    calls = []
    real = T._simulate

    def counting(scenarios, controller, plant, series="error"):
        calls.append((controller, len(scenarios)))
        return real(scenarios, controller, plant, series)

    monkeypatch.setattr(T, "_simulate", counting)
    budget = T.Budget(trials=4, per_round=4, draws=2, holdout=2, mujoco_draws=0, startup=4, final=0.3)
    T.run_tournament(T.Tournament(scenarios=("paper",), entrants=("proposed", "ctc_pd"), budget=budget), tmp_path,
                     SerialExecutor())
    tuning = [n for c, n in calls if c == "ctc_pd"]
    assert tuning[0] == 4 * 2  # the whole round in one batch
    # a round (split by α), the held-out draws with the tuned gains and with the scenario's own
    assert sum(n for c, n in calls if c == "proposed") == 4 * 2 + 2 + 2
    assert max(n for c, n in calls if c == "proposed") >= 2


def test_a_round_is_a_function_of_the_stored_trials(tmp_path, finished):
    """Interrupted after some chunks and run again, the tournament proposes and scores exactly what
    the uninterrupted one did: the same rows, bit for bit."""
    seen = []

    def stop_after_three(done, total):
        seen.append(done)
        if done >= 3:
            raise KeyboardInterrupt

    with pytest.raises(T.TournamentInterrupted) as info:
        T.run_tournament(tiny(), tmp_path, SerialExecutor(), progress=stop_after_three)
    assert "run the same command again" in str(info.value)
    resumed = T.run_tournament(tiny(), tmp_path, SerialExecutor())
    assert resumed.resumed and 0 < resumed.chunks_run < T.plan_counts(tiny())
    full = finished[0]
    for name in ("trials", "heldout"):
        a = getattr(full, name).drop(columns=["chunk", *T.TIMING_COLUMNS], errors="ignore")
        b = getattr(resumed, name)[a.columns]
        pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True), check_exact=True,
                                      check_dtype=False)


def test_threads_give_the_serial_tournament(tmp_path, finished):
    threads = T.run_tournament(tiny(), tmp_path, ThreadExecutor(2))
    cols = [c for c in finished[0].heldout.columns if c != "chunk" and c not in T.TIMING_COLUMNS]
    pd.testing.assert_frame_equal(finished[0].heldout[cols], threads.heldout[cols], check_exact=True)


def test_local_processes_and_dask_give_the_serial_tournament(tmp_path, finished):
    from fosmc.experiments.engine.executors import DaskExecutor, LocalExecutor

    cols = [c for c in finished[0].heldout.columns if c != "chunk" and c not in T.TIMING_COLUMNS]
    for i, executor in enumerate((LocalExecutor(2), DaskExecutor(workers=1))):
        other = T.run_tournament(tiny(), tmp_path / str(i), executor)
        pd.testing.assert_frame_equal(finished[0].heldout[cols], other.heldout[cols], check_exact=True)


def test_the_tuned_configuration_is_the_best_trial_and_matched_spends_no_more(finished):
    result, _, _, data = finished
    trials = data["trials"]
    for name in ENTRANTS:
        mine = trials[trials["controller"] == name]
        best = mine.sort_values(["value", "trial"]).iloc[0]
        held = result.heldout[(result.heldout["controller"] == name) & (result.heldout["config"] == "tuned")]
        assert set(held["trial"]) == {best["trial"]}
    ref = trials[trials["controller"] == "proposed"].sort_values(["value", "trial"]).iloc[0]
    for name in ("ctc_pd", "ntsmc"):
        mine = trials[trials["controller"] == name]
        chosen = result.heldout[(result.heldout["controller"] == name) & (result.heldout["config"] == "matched")]
        row = mine[mine["trial"] == chosen["trial"].iloc[0]].iloc[0]
        frugal = mine[mine["effort"] <= ref["effort"]]
        if len(frugal):
            assert row["effort"] <= ref["effort"] and row["l2"] == frugal["l2"].min()
        else:
            assert row["effort"] == mine["effort"].min()


def test_matched_trial_rule():
    trials = [({}, 1.0, 0.3, 0.02), ({}, 0.5, 0.1, 0.05), ({}, 0.8, 0.2, 0.01), ({}, 9.0, math.nan, math.nan)]
    assert T.matched_trial(trials, 0.03) == 2  # the least L² among Ē ≤ 0.03
    assert T.matched_trial(trials, 0.005) == 2  # none that frugal: the least effort
    assert T.matched_trial(trials, 1.0) == 1


def test_objective_prices_error_chattering_and_effort():
    J = T.objective([0.1, 0.1, 0.1], [10.0, 0.0, 0.0], [0.0, 0.02, 0.02], [True, True, False], weight=2.0)
    np.testing.assert_allclose(J, [0.1 + 1e-3 * 10.0, 0.1 + 2.0 * 0.02, T.FAIL_SCORE])


def test_run_metrics_split_transient_and_steady_state():
    s = load_scenario("paper").replace({"time.final": 6.0})
    res = fosmc.simulate(s, "ctc_pd", record=("error", "tau"))
    m = T.run_metrics(res, [s])[0]
    e, t = res.error[:, 0], res.t
    early, late = t <= 2.0, t >= 2.0
    rms = lambda x, k: math.sqrt(np.trapezoid(x[k] ** 2, t[k]) / (t[k][-1] - t[k][0]))  # noqa: E731
    assert math.isclose(m["transient_l2_y"], rms(e[:, 0], early), rel_tol=1e-9)
    assert math.isclose(m["steady_rms_theta"], rms(e[:, 1], late), rel_tol=1e-9)
    assert math.isclose(m["l2"], m["l2_y"] + m["l2_theta"])
    limit = s.actuator.torque_limit
    assert math.isclose(m["effort"], m["control_energy"] / (2 * limit**2 * 6.0))
    assert math.isclose(m["peak_grip"], m["peak_torque"] / T.grip_torque(s))
    assert math.isclose(T.grip_torque(s), 0.8 * 0.8 * 10.0 * 1.2 * 9.81 / 2 * 0.05 * 0.98)


def test_leaderboard_has_one_row_per_controller_scenario_plant_config_and_metric(finished):
    folder = finished[0].folder
    board = read_table((folder / "leaderboard.csv").read_bytes())
    groups = board.groupby(["controller", "scenario", "plant", "config"]).size()
    # tuned and matched per entrant (the proposed controller's matched is its tuned), shipped for proposed and NTSMC
    assert set(groups) == {len(R.lb.METRICS)} and len(groups) == 2 * len(ENTRANTS) - 1 + 2
    assert not board.duplicated(["controller", "scenario", "plant", "config", "metric"]).any()
    parquet = pd.read_parquet(folder / "leaderboard.parquet")
    pd.testing.assert_frame_equal(parquet, board, check_dtype=False)


def test_tuned_gain_tables_paste_into_a_scenario(finished):
    result, _, _, data = finished
    text = (result.folder / "tuned_gains_paper.toml").read_text()
    import tomllib

    tables = tomllib.loads(text)
    assert set(tables) == {"controller", "ctc_pd", "ntsmc"}
    s = parse_scenario({**load_scenario("paper").to_dict(), **tables})
    trials = data["trials"]
    best = trials[trials["controller"] == "ctc_pd"].sort_values(["value", "trial"]).iloc[0]
    assert list(s.ctc_pd.kp) == [best["param.ctc_pd.kp.0"], best["param.ctc_pd.kp.1"]]


def _table(text: str, header: str) -> list[list[str]]:
    """The rows of the first Markdown table after the line starting with ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows, i = [], next(j for j in range(start, len(lines)) if lines[j].startswith("|")) + 2
    while i < len(lines) and lines[i].startswith("|"):
        rows.append([c.strip() for c in lines[i].strip("|").split("|")])
        i += 1
    return rows


def _numbers(cell: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", cell)]


def check_text_against_tables(text: str, folder, weight: float) -> int:
    """Every ranking, matched-effort and paired table of the section equals the CSV files' numbers,
    rounded; returns the number of table rows checked."""
    labels = {v: k for k, v in R.LABELS.items()}
    ranks = read_table((folder / "rankings.csv").read_bytes())
    matched = read_table((folder / "matched.csv").read_bytes())
    paired = read_table((folder / "paired.csv").read_bytes())
    board = read_table((folder / "leaderboard.csv").read_bytes())
    checked = 0
    for block in text.split("\n### `")[1:]:
        scenario = block.split("`", 1)[0]
        for header, plant in (("**Equal budget, model plant.**", "model"), ("**On MuJoCo", "mujoco")):
            if header not in block:
                continue
            part = ranks[(ranks["scenario"] == scenario) & (ranks["plant"] == plant) & (ranks["w"] == weight)]
            rows = _table(block, header)
            assert len(rows) == len(part)
            for row in rows:
                r = part[part["controller"] == labels[row[1].strip("*")]].iloc[0]
                assert int(row[0]) == r["rank"]
                if math.isfinite(r["median"]):
                    assert _numbers(row[2]) == pytest.approx([r["median"], r["lo"], r["hi"]], rel=5e-3)
                failures = board[(board["scenario"] == scenario) & (board["plant"] == plant)
                                 & (board["controller"] == r["controller"]) & (board["config"] == "tuned")
                                 & (board["metric"] == "failure_rate")]["median"].iloc[0]
                assert _numbers(row[-2 if plant == "model" else -1]) == pytest.approx([round(100 * failures)])
                checked += 1
        for row in _table(block, "**At matched effort**"):
            r = matched[(matched["scenario"] == scenario) & (matched["controller"] == labels[row[1].strip("*")])]
            r = r.iloc[0]
            assert int(row[0]) == r["rank"]
            assert _numbers(row[2]) == pytest.approx([r["l2"], r["l2_lo"], r["l2_hi"]], rel=5e-3)
            checked += 1
        for row in _table(block, "**Paired with"):
            r = paired[(paired["scenario"] == scenario) & (paired["controller"] == labels[row[1]])
                       & (paired["plant"] == row[0])].iloc[0]
            assert _numbers(row[2]) == pytest.approx([round(100 * r["won"])])
            assert _numbers(row[3]) == pytest.approx([round(100 * r["lost"])])
            if r["both"]:
                assert _numbers(row[4]) == pytest.approx([r["l2_ratio"], r["l2_ratio_lo"], r["l2_ratio_hi"]], rel=5e-3)
            checked += 1
        st = ranks[(ranks["scenario"] == scenario) & (ranks["plant"] == "model") & (ranks["w"] == weight)]
        reference = T.FAMILIES[T.family_of(load_scenario(scenario))]["reference"]
        rank = int(st[st["controller"] == reference]["rank"].iloc[0])
        assert f"ranks **{rank} of {len(st)}**" in block
        # the standing's sentences: the reference's J_w and L² with their intervals, and each entrant ahead of it
        line = next(x for x in block.splitlines() if x.startswith("**Equal budget, model plant.**"))
        mine = st[st["controller"] == reference].iloc[0]
        if math.isfinite(mine["median"]):
            assert _numbers(line.split("(median J_w", 1)[1])[:3] == pytest.approx(
                [mine["median"], mine["lo"], mine["hi"]], rel=5e-3)
        for _, r in st[st["rank"] < rank].iterrows():
            after = line.split("ahead of it:", 1)[1].split(R.LABELS[r["controller"]], 1)[1]
            assert _numbers(after)[:3] == pytest.approx([r["median"], r["lo"], r["hi"]], rel=5e-3)
        line = next(x for x in block.splitlines() if x.startswith("**At matched effort**"))
        m = matched[(matched["scenario"] == scenario) & (matched["controller"] == reference)].iloc[0]
        assert f"ranks **{int(m['rank'])} of" in line
        assert _numbers(line.split(f"ranks **{int(m['rank'])} of", 1)[1])[1:7] == pytest.approx(
            [m["l2"], m["l2_lo"], m["l2_hi"], m["effort"], m["effort_lo"], m["effort_hi"]], rel=5e-3)
        for _, r in matched[(matched["scenario"] == scenario) & (matched["rank"] < m["rank"])].iterrows():
            after = line.split("ahead of it:", 1)[1].split(R.LABELS[r["controller"]], 1)[1]
            assert _numbers(after)[:6] == pytest.approx(
                [r["l2"], r["l2_lo"], r["l2_hi"], r["effort"], r["effort_lo"], r["effort_hi"]], rel=5e-3)
    return checked


def test_the_text_agrees_with_the_tables(finished):
    """The section's ranking, matched-effort and paired tables are the CSV files' numbers, rounded."""
    result, text, _, _ = finished
    folder = result.folder
    assert check_text_against_tables(text, folder, result.tournament.effort_weight) == 3 * len(ENTRANTS) - 1
    board = read_table((folder / "leaderboard.csv").read_bytes())
    own = board[(board["config"] == "shipped") & (board["controller"] == "proposed") & (board["metric"] == "objective")]
    line = next(x for x in text.splitlines() if x.startswith("**With the scenario's own gains**"))
    shown = _numbers(line.split(R.LABELS["proposed"], 1)[1])[:3]
    assert shown == pytest.approx(own[["median", "lo", "hi"]].to_numpy()[0], rel=5e-3)


def test_the_docs_snapshot_agrees_with_its_tables():
    """docs/report/tournament/ (a full run copied by tools/snapshot_tournament.py): its text is its tables'."""
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "docs" / "report" / "tournament"
    text = (folder / "tournament.md").read_text(encoding="utf-8")
    import json

    weight = json.loads((folder / "tournament.json").read_text())["spec"]["effort_weight"]
    # per chart scenario 9 + 9 ranked rows, 9 matched, 16 paired; per pose scenario 3 + 3, 3, 4
    assert check_text_against_tables(text, folder, weight) == 2 * (9 + 9 + 9 + 16) + 2 * (3 + 3 + 3 + 4)
    board = read_table((folder / "leaderboard.csv").read_bytes())
    assert set(board["scenario"]) == {"paper", "traction", "circle", "lemniscate"}
    for family in T.FAMILIES.values():  # every entrant on every scenario of its family, on both plants
        for scenario in family["scenarios"]:
            tuned = board[(board["scenario"] == scenario) & (board["config"] == "tuned")]
            assert {(c, p) for c, p in zip(tuned["controller"], tuned["plant"])} == \
                {(c, p) for c in family["entrants"] for p in ("model", "mujoco")}


def test_the_report_section_is_skipped_in_quick_mode_and_says_why_without_uncertainty(tmp_path):
    class Context:
        quick, folder, scenario = True, tmp_path, load_scenario("paper")

    assert R.section(Context()) == ("", [])
    Context.quick, Context.scenario = False, load_scenario("nominal")
    text, figures = R.section(Context())
    assert text.startswith(f"## {R.TITLE}") and "Not computed" in text and "[uncertainty]" in text and not figures


def test_bad_input_is_refused_naming_it(tmp_path):
    with pytest.raises(ValueError, match="--controller"):
        T.Tournament(scenarios=("paper",), entrants=("pid",))
    with pytest.raises(fosmc.ScenarioError, match="uncertainty"):
        T.Tournament(scenarios=("nominal",))
    with pytest.raises(ValueError, match="mujoco_draws"):
        T.Budget(holdout=2, mujoco_draws=3)
    runner = CliRunner()
    result = runner.invoke(app, ["tournament", "--out", str(tmp_path / "x"), "-c", "pid"])
    assert result.exit_code == 2 and "--controller" in result.output and "Traceback" not in result.output


def test_cli_runs_and_resumes(tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(load_scenario("paper").replace({"time.final": 0.3}).to_toml())
    args = ["tournament", "--scenario", str(scenario), "-c", "ctc_pd", "--trials", "2", "--per-round", "2",
            "--draws", "1", "--holdout", "2", "--mujoco-draws", "0", "--executor", "serial", "--out",
            str(tmp_path / "out")]
    runner = CliRunner()
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    tag = load_scenario(str(scenario)).name  # the scenario's name, as a file loaded from a path gets it
    for name in ("leaderboard.csv", "leaderboard.parquet", "rankings.csv", "matched.csv", "paired.csv",
                 f"tuned_gains_{tag}.toml", "tournament.md", f"pareto_{tag}.png", f"tuning_{tag}.png"):
        assert (tmp_path / "out" / name).is_file(), name
    again = runner.invoke(app, args)
    assert again.exit_code == 0 and "resumed: 0 chunk(s)" in again.output


def test_the_plan_counts_every_chunk(finished):
    """Every planned chunk is a file, but for a matched configuration that is the tuned one (copied)."""
    held = finished[0].heldout
    trial = held.groupby(["controller", "config"])["trial"].first().unstack()
    copied = int((trial["matched"] == trial["tuned"]).sum())
    assert len(list((finished[0].folder / "chunks").glob("*.csv"))) + copied == T.plan_counts(tiny())


def test_a_slow_entrant_is_split_into_chunks_the_workers_share(tmp_path):
    """nmpc's rounds and held-out draws go out in chunks of at most ENTRANTS['nmpc'].chunk_runs runs."""
    pytest.importorskip("casadi")
    budget = T.Budget(trials=4, per_round=4, draws=3, holdout=10, mujoco_draws=0, startup=4, final=0.2)
    tour = T.Tournament(scenarios=("paper",), entrants=("nmpc",), budget=budget)
    done = []
    result = T.run_tournament(tour, tmp_path, ThreadExecutor(2), progress=lambda d, t: done.append((d, t)))
    files = sorted(p.name for p in (tmp_path / "chunks").glob("*.csv"))
    mine = result.heldout[result.heldout["controller"] == "nmpc"]
    copied = 2 if len(set(mine["trial"])) == 1 else 0  # matched = tuned: its two parts are copies, not files
    assert len(files) + copied == T.plan_counts(tour) and done[-1] == (T.plan_counts(tour), T.plan_counts(tour))
    parts = [f for f in files if f.startswith("tune-paper-nmpc-r00")]
    assert len(parts) == 2 and all("-p" in f for f in parts)  # 12 runs in chunks of <= 8
    assert len(result.trials[result.trials["controller"] == "nmpc"]) == 4 * 3
    assert len(mine) == 2 * 10 and mine["solves"].notna().all()  # its cost per solve is in its rows


def test_an_entrant_without_a_row_is_searched_around_its_gain_table(monkeypatch):
    """A family's new entrant needs no row of ENTRANTS: every non-structural positive gain of its
    table, AUTO_SPAN decades either side of its default (what makes the pose family one line)."""
    monkeypatch.delitem(T.ENTRANTS, "nmpc")
    e = T.entrant("nmpc")
    paths = [p.path for p in e.space]
    assert paths == ["nmpc.q_error.0", "nmpc.q_error.1", "nmpc.q_rate.0", "nmpc.q_rate.1", "nmpc.r_torque",
                     "nmpc.terminal"]  # rate, horizon and max_iter are structural: not searched
    first = e.space[0]
    assert first.low == pytest.approx(100.0 / 10**T.AUTO_SPAN) and first.high == pytest.approx(100.0 * 10**T.AUTO_SPAN)
    with pytest.raises(ValueError, match="gain table"):
        T.entrant("no_such_controller")


@pytest.mark.parametrize("name", list(T.ENTRANTS))
def test_every_search_box_lies_inside_the_gain_rules_and_plausible_ranges(name):
    """Both corners of an entrant's box make a valid scenario: no proposal of the sampler is refused."""
    e = T.ENTRANTS[name]
    base = load_scenario(T.FAMILIES[e.family]["scenarios"][0])
    for corner in ("low", "high"):
        params = {p.path: getattr(p, corner) for p in e.space if isinstance(p, T.Param)}
        params.update({p.name: len(p.options) - 1 for p in e.space if isinstance(p, T.Choice)})
        s = base.replace(T.overrides_of(e, params))
        assert s.allow_implausible == []


# ---------------------------------------------------------------------------- the full-pose family
POSE = T.Budget(trials=4, per_round=2, draws=2, holdout=3, mujoco_draws=2, startup=2, final=0.5)


@pytest.fixture(scope="module")
def pose_finished(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pose-tournament")
    return R.run(folder, T.Tournament(scenarios=("circle", "lemniscate"), budget=POSE), SerialExecutor())


def test_the_default_tournament_has_both_families_each_on_its_own_scenarios():
    tour = T.Tournament(budget=POSE)
    assert [b.name for b in tour.scenarios] == ["paper", "traction", "circle", "lemniscate"]
    for base in tour.scenarios:
        family = "pose" if base.name in ("circle", "lemniscate") else "chart"
        assert T.family_of(base) == family
        assert tour.entrants_of(base) == T.FAMILIES[family]["entrants"]  # the reference first
    assert tour.entrants_of(tour.scenarios[2])[0] == "pose_fosmc"
    # naming only pose entrants picks the pose scenarios
    assert [b.name for b in T.Tournament(entrants=("backstepping",), budget=POSE).scenarios] == ["circle", "lemniscate"]


def test_the_pose_leaderboard_covers_every_entrant_scenario_and_plant(pose_finished):
    result = pose_finished[0]
    board = read_table((result.folder / "leaderboard.csv").read_bytes())
    tuned = board[board["config"] == "tuned"]
    keys = {(c, s, p) for c, s, p in zip(tuned["controller"], tuned["scenario"], tuned["plant"])}
    assert keys == {(c, s, p) for c in ("pose_fosmc", "backstepping", "kanayama_pd")
                    for s in ("circle", "lemniscate") for p in ("model", "mujoco")}
    # the scored channels are the pose errors: their metrics and labels, none of the chart's
    metrics = set(board["metric"])
    for m in ("l2", "transient_l2", "steady_rms", "iae"):
        assert {f"{m}_e_x", f"{m}_e_y", f"{m}_e_theta"} <= metrics
    assert not metrics & {"l2_y", "l2_theta", "steady_rms_y"}
    labels = dict(zip(board["metric"], board["label"]))
    assert labels["l2"] == "L²[e_x] + L²[e_y] + L²[e_θ]" and labels["steady_rms_e_theta"] == "steady RMS[e_θ]"
    # the three entrants of each scenario are scored with their shipped gains too
    shipped = board[board["config"] == "shipped"]
    assert set(zip(shipped["controller"], shipped["scenario"])) == {
        (c, s) for c in ("pose_fosmc", "backstepping", "kanayama_pd") for s in ("circle", "lemniscate")}


def test_the_pose_scores_are_the_pose_errors_of_an_independent_run(pose_finished):
    """A held-out row's L² per channel equals L² (5.1) of Kanayama's pose error of the same draw with
    the same gains, simulated here apart; its sum is the row's L² and J."""
    from fosmc import metrics

    result = pose_finished[0]
    held = result.heldout
    row = held[(held["scenario"] == "lemniscate") & (held["controller"] == "backstepping")
               & (held["config"] == "tuned") & (held["plant"] == "model") & (held["draw"] == 1)].iloc[0]
    base = next(b for b in result.tournament.scenarios if b.name == "lemniscate")
    draw = T._draws(base, result.tournament.seed + 1, POSE.holdout)[1]
    params = {c.removeprefix("param."): row[c] for c in held.columns
              if c.startswith("param.backstepping") and np.isfinite(row[c])}
    assert len(params) == T.ENTRANTS["backstepping"].dimensions
    run = fosmc.simulate(draw.replace(T.overrides_of(T.ENTRANTS["backstepping"], params)), "backstepping",
                         record=("pose_error", "tau"))
    l2 = metrics.l2_norm(run, "pose_error")[0]
    assert [row["l2_e_x"], row["l2_e_y"], row["l2_e_theta"]] == pytest.approx(l2, rel=1e-9)
    assert row["l2"] == pytest.approx(l2.sum(), rel=1e-9)
    assert row["seed"] == draw.seed


def test_the_pose_section_names_its_reference_and_agrees_with_its_tables(pose_finished):
    result, text, _, _ = pose_finished
    # per scenario 3 + 3 ranked rows (model, MuJoCo), 3 matched, 2 + 2 paired
    assert check_text_against_tables(text, result.folder, result.tournament.effort_weight) == 2 * (3 + 3 + 3 + 4)
    assert "L²[e_x] + L²[e_y] + L²[e_θ]" in text and "L²[χ̄₁]" not in text
    assert "**Paired with `pose_fosmc`**" in text and "proposed controller ranks" not in text
    gains = (result.folder / "tuned_gains_circle.toml").read_text()
    import tomllib

    assert set(tomllib.loads(gains)) == {"pose_fosmc", "backstepping", "kanayama_pd"}
    assert "J = L²[e_x] + L²[e_y] + L²[e_θ] + 10⁻³ C + 1 Ē" in gains
