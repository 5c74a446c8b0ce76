"""The command line: version, listings, `fosmc simulate`, `fosmc tune`, and clear errors."""

import json

import numpy as np
from typer.testing import CliRunner

from fosmc import __version__
from fosmc.cli import app
from fosmc.controllers import CONTROLLERS
from fosmc.metrics import summary
from fosmc.result import Result

runner = CliRunner()

SCENARIO = """
name = "cli-test"
controllers = ["ntsmc", "proposed"]
[time]
final = 0.5
[initial]
error = [0.1, 0.1]
[actuator]
torque_limit = 10.0
"""


def test_version_and_help():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout.strip() == f"fosmc {__version__}"
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    for command in ("simulate", "controllers", "reproduce", "montecarlo", "sweep", "tune"):
        assert command in res.stdout


def test_controllers_lists_the_registry():
    res = runner.invoke(app, ["controllers"])
    assert res.exit_code == 0
    for name in CONTROLLERS:
        assert name in res.stdout


def test_scenarios_lists_the_shipped_ones():
    res = runner.invoke(app, ["scenarios"])
    assert res.exit_code == 0 and "paper" in res.stdout and "nominal" in res.stdout


def test_simulate_writes_results_metrics_and_figure(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    out = tmp_path / "out"
    res = runner.invoke(app, ["simulate", str(path), "--out", str(out)])
    assert res.exit_code == 0, res.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"ntsmc", "proposed"}
    for name in metrics:
        saved = Result.load(out / name)
        recomputed = summary(saved)
        assert metrics[name]["success"] is True
        for key, value in recomputed.items():
            np.testing.assert_allclose(metrics[name][key], value[0], rtol=0, atol=0)
    assert (out / "quicklook.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # One controller only, by --controller.
    res = runner.invoke(app, ["simulate", str(path), "-c", "ntsmc", "--out", str(tmp_path / "one"), "--no-plot"])
    assert res.exit_code == 0 and set(json.loads((tmp_path / "one" / "metrics.json").read_text())) == {"ntsmc"}


def test_simulate_rejects_bad_input_with_exit_code_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nalpha = 1.5\n")
    res = runner.invoke(app, ["simulate", str(bad), "--out", str(tmp_path / "x")])
    assert res.exit_code == 2
    assert "`controller.alpha` must lie in (0, 1), got 1.5" in res.output
    assert not (tmp_path / "x").exists()
    res = runner.invoke(app, ["simulate", "paper", "-c", "pid", "--out", str(tmp_path / "y")])
    assert res.exit_code == 2 and "`--controller` must be one of" in res.output
    res = runner.invoke(app, ["simulate", "no-such-scenario"])
    assert res.exit_code == 2 and "neither a file nor a shipped scenario" in res.output


def test_simulate_exits_1_when_a_run_fails(tmp_path):
    path = tmp_path / "diverge.toml"
    path.write_text(SCENARIO.replace('[time]', '[[disturbance.terms]]\nkind = "step"\namplitude = [0.0, 0.0, 5.0]\n[time]')
                    .replace("torque_limit = 10.0", "torque_limit = 0.05").replace("error = [0.1, 0.1]", "error = [0.0, 1.45]")
                    .replace("final = 0.5", "final = 2.0"))
    res = runner.invoke(app, ["simulate", str(path), "-c", "proposed", "--out", str(tmp_path / "o"), "--no-plot"])
    assert res.exit_code == 1
    assert "singular band" in res.output


def test_tune_prints_toml(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    res = runner.invoke(app, ["tune", str(path), "-c", "ntsmc", "--budget", "4", "--rounds", "1"])
    assert res.exit_code == 0, res.output
    assert "[ntsmc]" in res.stdout and "beta = [" in res.stdout and "p = " in res.stdout
