"""A sweep does not rerun a controller that the swept field cannot affect, and the table is unchanged."""

import numpy as np
import pandas as pd
import pytest

from fosmc.config import parse_scenario
from fosmc.controllers import CONTROLLERS, ControllerSpec, register
from fosmc.experiments.engine.executors import make_executor
from fosmc.experiments.engine.reuse import controller_sections, describe, ignored_fields, shared_runs
from fosmc.experiments.engine.study import Study, make_chunks, plan_study, run_study
from fosmc.experiments.engine.sweep import parse_grid
from fosmc.metrics import summary
from fosmc.simulation import simulate

BASE = parse_scenario({"name": "reuse", "controllers": ["ntsmc", "proposed"], "time": {"final": 0.1},
                       "initial": {"error": [0.05, 0.05]}, "actuator": {"torque_limit": 10.0}})


def sweep(*grid, runs=0, controllers=("ntsmc", "proposed")):
    return Study(kind="sweep", scenario=BASE, controllers=controllers, runs=runs,
                 grid=tuple(parse_grid(g, BASE) for g in grid))


def test_sections_of_the_shipped_controllers():
    assert controller_sections("proposed") == ("controller",) and controller_sections("ntsmc") == ("ntsmc",)
    assert "ntsmc" in ignored_fields("proposed") and "controller" in ignored_fields("ntsmc")
    assert "robot" not in ignored_fields("proposed")


def test_sweeping_ntsmc_gains_runs_proposed_once():
    plan = plan_study(sweep("ntsmc.gain.0=1,2,3"))
    jobs = make_chunks(plan, 100)
    by_controller = {j.controller: j for j in jobs}
    assert by_controller["proposed"].keys == ((0, 0),)
    assert by_controller["proposed"].copies == (((1, 0), (2, 0)),)
    assert by_controller["ntsmc"].keys == ((0, 0), (1, 0), (2, 0)) and by_controller["ntsmc"].copies == ()
    assert any("proposed: 1 of 3 runs simulated" in line for line in describe(plan))


def test_a_shared_field_reruns_everyone():
    plan = plan_study(sweep("robot.mass=9,11"))
    assert all(len(j.keys) == 2 and not j.copies for j in make_chunks(plan, 100))
    assert describe(plan) == []


def test_the_table_equals_rerunning_everything(tmp_path):
    """The copied rows are what a simulation at that grid point gives, bit for bit (series too)."""
    study = Study(kind="sweep", scenario=BASE, controllers=("ntsmc", "proposed"), save_series=True,
                  grid=(parse_grid("ntsmc.gain.0=1,2", BASE), parse_grid("controller.A.0=30,40", BASE)))
    plan = plan_study(study)
    chunks = make_chunks(plan, 100)
    assert sum(len(j.keys) for j in chunks) == 4  # 2 per controller instead of 4
    result = run_study(study, tmp_path / "s", make_executor("serial"), plot=False)
    table = result.table
    assert len(table) == 8 and table["success"].all()
    for r in plan.runs:
        for name in ("ntsmc", "proposed"):
            row = table[(table.controller == name) & (table.point == r.point)].iloc[0]
            direct = summary(simulate(r.scenario, name, record=("error", "error_rate", "tau")))
            for metric, value in direct.items():
                assert row[metric] == float(value[0]) or (np.isnan(row[metric]) and np.isnan(value[0]))
    # shared rows really are shared: proposed does not see ntsmc.gain.0
    prop = table[table.controller == "proposed"].sort_values("point")
    assert prop.iloc[0]["l2_y"] == prop.iloc[2]["l2_y"] and prop.iloc[0]["l2_y"] != prop.iloc[1]["l2_y"]
    series_files = sorted((tmp_path / "s").rglob("*.npz"))
    points = np.concatenate([np.load(f)["point"] for f in series_files])
    assert sorted(points.tolist()) == [0, 0, 1, 1, 2, 2, 3, 3]
    # resuming finds everything done
    again = run_study(study, tmp_path / "s", make_executor("serial"), plot=False)
    assert again.chunks_run == 0
    pd.testing.assert_frame_equal(again.table, table)


def test_an_undeclared_controller_is_rerun_and_says_why():
    name = "reuse_test_undeclared"
    if name not in CONTROLLERS:
        register(ControllerSpec(name, "ntsmc under another name, without a declared section",
                                CONTROLLERS["ntsmc"].build))
    try:
        plan = plan_study(sweep("controller.A.0=30,40", controllers=(name, "ntsmc")))
        groups = shared_runs(plan.runs, name)
        assert len(groups) == 2
        lines = describe(plan)
        assert any(name in line and "declares no gain section" in line for line in lines)
        assert any("ntsmc: 1 of 2 runs simulated" in line for line in lines)
    finally:
        CONTROLLERS.pop(name, None)


@pytest.mark.parametrize("runs", [2])
def test_monte_carlo_runs_are_never_merged_wrongly(runs):
    study = Study(kind="montecarlo", scenario=BASE.replace({"sensor.noise_chi": [1e-3, 1e-3]}), runs=runs)
    plan = plan_study(study)
    assert all(len(j.keys) == runs and not j.copies for j in make_chunks(plan, 100))


def test_the_sweep_command_says_which_controllers_are_shared(tmp_path):
    from typer.testing import CliRunner

    from fosmc.cli import app

    path = tmp_path / "s.toml"
    path.write_text(BASE.to_toml())
    res = CliRunner().invoke(app, ["sweep", str(path), "-g", "ntsmc.gain.0=1,2", "--executor", "serial", "--no-plot",
                                   "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())  # the console wraps long lines
    assert "proposed: 1 of 2 runs simulated — it reads [controller]" in text
