"""Parameter sweeps: grid specs, validation before anything runs, points equal direct runs, the CLI."""

import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from fosmc.cli import app
from fosmc.config import ScenarioError, apply_overrides, parse_scenario
from fosmc.experiments.engine.executors import SerialExecutor
from fosmc.experiments.engine.study import Study, make_chunks, plan_study, run_study
from fosmc.experiments.engine.sweep import grid_points, grid_scenarios, parse_grid
from fosmc.metrics import summary
from fosmc.simulation import simulate

BASE = {
    "name": "sweep-test",
    "seed": 3,
    "controllers": ["proposed", "ntsmc"],
    "time": {"final": 0.4},
    "actuator": {"torque_limit": 10.0},
    "friction": {"viscous_v": 0.5},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]},
        {"kind": "noise", "std": [0.2, 0.2, 0.1], "cutoff": 5.0},
    ]},
    "uncertainty": {"mass": [-0.2, 0.3], "disturbance_scale": [0.5, 1.5]},
}


def base(**changes):
    scenario = parse_scenario(BASE)
    return apply_overrides(scenario, changes) if changes else scenario


# ---------------------------------------------------------------------------- specs
def test_grid_spec_forms():
    b = base()
    axis = parse_grid("controller.alpha=0.1:0.9:9", b)
    assert axis.path == "controller.alpha" and len(axis.values) == 9
    np.testing.assert_allclose(axis.values, np.linspace(0.1, 0.9, 9), rtol=1e-15)
    assert axis.values == (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)  # as typed, not 0.30000000000000004
    assert parse_grid("controller.attenuation=0.2,0.5,1", b).values == (0.2, 0.5, 1.0)
    assert parse_grid("controller.network.nodes=5:25:5", b).values == (5, 10, 15, 20, 25)
    assert all(type(v) is int for v in parse_grid("controller.network.nodes=5,9", b).values)
    assert parse_grid("controller.switching.kind=sign,tanh", b).values == ("sign", "tanh")
    assert parse_grid("controller.A.0=3", b).values == (3.0,)
    log = parse_grid("controller.network.learning_rate=0.1:10:3:log", b).values
    np.testing.assert_allclose(log, [0.1, 1.0, 10.0], rtol=1e-15)
    assert parse_grid("actuator.torque_limit=none,5", b).values == (None, 5.0)
    points = grid_points([parse_grid("controller.alpha=0.2,0.8", b), parse_grid("controller.attenuation=0.5,1", b)])
    assert points == [{"controller.alpha": 0.2, "controller.attenuation": 0.5},
                      {"controller.alpha": 0.2, "controller.attenuation": 1.0},
                      {"controller.alpha": 0.8, "controller.attenuation": 0.5},
                      {"controller.alpha": 0.8, "controller.attenuation": 1.0}]


@pytest.mark.parametrize("spec, message", [
    ("controller.alpha=0.1:0.9", '"--grid controller.alpha=0.1:0.9" is not path=lo:hi:n'),
    ("controller.alpha=0.1:0.9:1", "n = '1' must be an integer >= 2"),
    ("controller.alpha=0.1:0.9:x", "n = 'x' must be an integer >= 2"),
    ("controller.alpha=a:0.9:3", "lo 'a' is not a number"),
    ("controller.alpha=0:1:3:log", "a log range needs lo > 0 and hi > 0"),
    ("controller.alpha", "no '='"),
    ("controller.alpha=", "no values after '='"),
    ("=0.5", "'' is not a dotted path"),
    ("controller.alpha=0.5,,0.6", "empty entry in the list"),
    ("controller.alpha=0.5,0.5", "repeated values"),
    ("controller.alpah=0.5", "`controller.alpah` is not a field of the scenario; did you mean `alpha`?"),
    ("controller.network=3", "`controller.network` is a table, not a value"),
    ("controller.A=1,2", "`controller.A` is a list; sweep one entry at a time, e.g. `controller.A.0`"),
    ("controllers=ntsmc", "`controllers` cannot be swept; choose controllers with --controller"),
])
def test_bad_grid_specs_fail_with_clear_messages(spec, message):
    with pytest.raises(ScenarioError) as info:
        parse_grid(spec, base())
    assert message in str(info.value)


def test_every_combination_is_validated_before_anything_runs():
    b = base()
    axes = [parse_grid("controller.attenuation=0.5,1", b), parse_grid("controller.alpha=0.5,1.2", b)]
    with pytest.raises(ScenarioError) as info:
        grid_scenarios(b, axes)
    text = str(info.value)
    assert "grid point 1 (controller.attenuation=0.5, controller.alpha=1.2)" in text
    assert "`controller.alpha` must lie in (0, 1), got 1.2" in text
    with pytest.raises(ScenarioError, match="`controller.switching.kind` must be 'sign', 'sat' or 'tanh', got 'sine'"):
        plan_study(Study(kind="sweep", scenario=b, grid=(parse_grid("controller.switching.kind=sine", b),)))
    with pytest.raises(ScenarioError, match="`--grid controller.alpha` is given more than once"):
        grid_points([parse_grid("controller.alpha=0.5", b), parse_grid("controller.alpha=0.6", b)])
    with pytest.raises(ScenarioError, match="`--grid controller.A.0` lies inside `--grid controller.A`"):
        from fosmc.experiments.engine.sweep import GridAxis

        grid_points([GridAxis("controller.A", ((1.0, 1.0),), ""), parse_grid("controller.A.0=2", b)])


def test_grid_paths_that_monte_carlo_draws_replace_are_refused():
    b = base()
    grid = (parse_grid("mismatch.mass=0,0.1", b),)
    clash = r"`--grid mismatch.mass` is also drawn by `uncertainty` \(it sets `mismatch.mass`\)"
    with pytest.raises(ScenarioError, match=clash):
        plan_study(Study(kind="sweep", scenario=b, grid=grid, runs=2))
    plan_study(Study(kind="sweep", scenario=b, grid=grid, runs=0))  # as written: no draws, no conflict


# ---------------------------------------------------------------------------- studies
@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    b = base()
    grid = (parse_grid("controller.alpha=0.3,0.7", b), parse_grid("controller.attenuation=0.5,1", b))
    s = Study(kind="sweep", scenario=b, grid=grid)
    return s, run_study(s, tmp_path_factory.mktemp("sweep") / "out", SerialExecutor(), chunk_size=3)


def test_structural_grid_fields_split_batches(sweep):
    s, _ = sweep
    jobs = make_chunks(plan_study(s), 10)
    # α is structural: two groups (α = 0.3, 0.7) for the proposed controller, two points each.
    # NTSMC reads neither α nor π (fosmc.experiments.engine.reuse): one run stands for all four points.
    assert [(j.controller, j.keys, j.copies) for j in jobs] == [
        ("proposed", ((0, 0), (1, 0)), ()), ("proposed", ((2, 0), (3, 0)), ()),
        ("ntsmc", ((0, 0),), (((1, 0), (2, 0), (3, 0)),)),
    ]


def test_each_point_equals_a_direct_run_of_its_scenario(sweep):
    s, result = sweep
    table = result.table
    assert len(table) == 8 and list(table.columns[:5]) == [
        "controller", "point", "grid.controller.alpha", "grid.controller.attenuation", "run"]
    assert not any(c.startswith("draw.") for c in table.columns)  # runs = 0: the scenario as written
    for _, row in table.iterrows():
        scenario = apply_overrides(base(), {"controller.alpha": row["grid.controller.alpha"],
                                            "controller.attenuation": row["grid.controller.attenuation"]})
        assert row["seed"] == scenario.seed == 3
        if row["controller"] == "proposed" and row["point"] in (0, 3):
            direct = summary(simulate(scenario, "proposed", record=("error", "tau")))
            assert all(row[k] == v[0] for k, v in direct.items() if not math.isnan(v[0]))
    # The proposed controller depends on α and π; NTSMC on neither (same runs at every point).
    prop = table[table.controller == "proposed"]["l2_y"].to_numpy()
    nt = table[table.controller == "ntsmc"]["l2_y"].to_numpy()
    assert len(set(prop)) == 4 and len(set(nt)) == 1


def test_sweep_outputs(sweep):
    _, result = sweep
    names = {p.name for p in result.outputs}
    assert {"runs.csv", "summary.md", "summary.csv", "sweep_l2_proposed.png", "sweep_l2_ntsmc.png"} <= names
    text = (result.folder / "summary.md").read_text()
    assert "# Sweep: `sweep-test` — 4 grid points × 1 run(s) × 2 controller(s)" in text
    assert "| point | controller.alpha | controller.attenuation | runs | failed |" in text
    assert "`controller.alpha` ∈ {0.3, 0.7}" in text


def test_sweep_with_monte_carlo_runs_uses_common_random_numbers(tmp_path):
    b = base()
    s = Study(kind="sweep", scenario=b, grid=(parse_grid("controller.attenuation=0.5,1,2", b),), runs=3, seed=9,
              controllers=("proposed",))
    result = run_study(s, tmp_path / "out", SerialExecutor(), chunk_size=4)
    table = result.table
    assert len(table) == 9 and {"draw.mass", "draw.disturbance_scale"} <= set(table.columns)
    by_run = table.groupby("run")
    assert (by_run["draw.mass"].nunique() == 1).all() and (by_run["seed"].nunique() == 1).all()
    assert table.groupby("point")["draw.mass"].nunique().eq(3).all()
    assert "sweep_l2.png" in {p.name for p in result.outputs}
    assert "L²[χ̄₁] mean | L²[χ̄₁] p95 | L²[χ̄₁] worst" in (tmp_path / "out" / "summary.md").read_text()


# ---------------------------------------------------------------------------- command line
def _write(tmp_path):
    path = tmp_path / "scn.toml"
    path.write_text(base().to_toml())
    return path


def test_cli_sweep_runs_and_rejects_bad_grids(tmp_path):
    scn = _write(tmp_path)
    runner = CliRunner()
    out = tmp_path / "out"
    args = ["sweep", str(scn), "--grid", "controller.attenuation=0.5,1", "-c", "ntsmc", "--out", str(out),
            "--executor", "serial", "--no-plot"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    table = pd.read_csv(out / "runs.csv")
    assert len(table) == 2 and table["success"].all()
    again = runner.invoke(app, args)
    assert again.exit_code == 0 and "resumed: 2 of 2 simulations were already saved" in again.output

    bad = runner.invoke(app, ["sweep", str(scn), "--grid", "controller.alpha=0.1:0.9", "--out", str(tmp_path / "b")])
    assert bad.exit_code == 2
    assert '"--grid controller.alpha=0.1:0.9" is not path=lo:hi:n' in " ".join(bad.output.split())
    assert not (tmp_path / "b").exists()  # nothing ran, nothing written
    unknown = runner.invoke(app, ["sweep", str(scn), "--grid", "controller.gain=1,2", "--out", str(tmp_path / "b")])
    assert unknown.exit_code == 2
    assert "`controller.gain` is not a field of the scenario" in " ".join(unknown.output.split())
    invalid = runner.invoke(app, ["sweep", str(scn), "--grid", "controller.alpha=0.5,1.5", "--out", str(tmp_path / "c")])
    assert invalid.exit_code == 2 and "must lie in (0, 1), got 1.5" in " ".join(invalid.output.split())
    clash = runner.invoke(app, ["sweep", str(scn), "--grid", "controller.alpha=0.5", "--executor", "serial",
                                "--scheduler", "tcp://127.0.0.1:1"])
    assert clash.exit_code == 2 and "need the dask executor" in " ".join(clash.output.split())


def test_cli_montecarlo_serial(tmp_path):
    scn = _write(tmp_path)
    out = tmp_path / "mc"
    result = CliRunner().invoke(app, ["montecarlo", str(scn), "--runs", "3", "--seed", "4", "-c", "ntsmc",
                                      "--out", str(out), "--executor", "serial", "--chunk-size", "2", "--no-plot"])
    assert result.exit_code == 0, result.output
    table = pd.read_csv(out / "runs.csv")
    assert list(table["run"]) == [0, 1, 2] and "draw.mass" in table
    assert (out / "study.json").exists() and (out / "summary.md").exists()
    other = CliRunner().invoke(app, ["montecarlo", str(scn), "--runs", "4", "--out", str(out), "--executor", "serial"])
    assert other.exit_code == 2 and "holds a different study" in " ".join(other.output.split())


def test_an_optional_field_swept_to_none_keeps_its_point(tmp_path):
    """`none` switches the torque limit off (a structural change: a batch of its own) and survives the CSV."""
    b = base()
    s = Study(kind="sweep", scenario=b, grid=(parse_grid("actuator.torque_limit=none,5", b),), controllers=("ntsmc",))
    result = run_study(s, tmp_path / "out", SerialExecutor(), chunk_size=5)
    assert len(make_chunks(plan_study(s), 5)) == 2
    table = result.table
    assert table["grid.actuator.torque_limit"].isna().tolist() == [True, False]
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "`actuator.torque_limit` ∈ {none, 5}" in text and "| 0 | — | 1 | 0 |" in text and "| 1 | 5 | 1 | 0 |" in text
