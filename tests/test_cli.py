"""The command line: version, listings, `fosmc simulate`, `fosmc tune`, and clear errors."""

import json

import numpy as np
import pytest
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
            if np.isfinite(value[0]):
                np.testing.assert_allclose(metrics[name][key], value[0], rtol=0, atol=0)
            else:  # strict JSON: null plus the reason
                assert metrics[name][key] is None and key in metrics[name]["null_reason"]
        assert metrics[name]["units"]["l2_y"] == "m" and metrics[name]["units"]["peak_torque"] == "N·m"
    # Strict JSON: no NaN / Infinity tokens anywhere.
    json.loads((out / "metrics.json").read_text(), parse_constant=lambda token: pytest.fail(f"{token} in metrics.json"))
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


# ---------------------------------------------------------------------------- clean errors: exit 2, one message, no traceback
def _clean_error(res, *needles):
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and res.exception is None or isinstance(res.exception, SystemExit)
    assert res.output.count("error:") == 1, res.output
    for needle in needles:
        assert needle in res.output, (needle, res.output)


def test_bad_files_and_values_give_one_clean_message(tmp_path):
    cases = {
        "latin1.toml": ('name = "café"\n'.encode("latin-1"), "is not UTF-8 text"),
        "final.toml": (b"[time]\nfinal = 1e308\n", "`time.final` / `time.step` must be at most"),
        "step.toml": (b"[time]\nstep = 5e-324\n", "`time.final` / `time.step` must be at most"),
        "deep.toml": (("a = " + "[" * 2000 + "]" * 2000 + "\n").encode(), "nests arrays or tables too deeply"),
        "freq.toml": (b'[reference]\nkind = "sinusoid"\ny = {amplitude = [1.0], frequency = [1e308]}\n'
                      b"theta = {offset = 1.5}\n", "`reference.y.frequency.0` must be at most the Nyquist frequency"),
        "bool.toml": (b"[robot]\nwheel_radius = true\n", "`robot.wheel_radius` must be a number"),
        "text.toml": (b'[robot]\nwheel_radius = "0.5"\n', "`robot.wheel_radius` must be a number"),
    }
    for name, (data, needle) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        for command in (["simulate", str(path), "--out", str(tmp_path / "o")],
                        ["montecarlo", str(path), "--runs", "2", "--out", str(tmp_path / "m")]):
            _clean_error(runner.invoke(app, command), needle)
    assert not (tmp_path / "o").exists() and not (tmp_path / "m").exists()


def test_user_written_names_are_printed_as_written(tmp_path):
    """Rich markup and emoji codes in a scenario name or a bad controller name are not interpreted."""
    for name in ("[/x]", "a:b:3 :smile: [bold]x[/bold]"):
        path = tmp_path / "s.toml"
        path.write_text(SCENARIO.replace('name = "cli-test"', f"name = {json.dumps(name)}").replace("0.5", "0.02"))
        res = runner.invoke(app, ["simulate", str(path), "-c", "ntsmc", "--out", str(tmp_path / "o"), "--no-plot"])
        assert res.exit_code == 0, res.output
        assert name in res.output and "😄" not in res.output and "🅱" not in res.output
        res = runner.invoke(app, ["montecarlo", str(path), "-c", "ntsmc", "--runs", "1", "--executor", "serial",
                                  "--out", str(tmp_path / "m"), "--no-plot", "--force"])
        assert res.exit_code == 0, res.output
        assert name in res.output
    _clean_error(runner.invoke(app, ["simulate", str(path), "-c", "[/x]:smile:"]), "got '[/x]:smile:'")


def test_a_run_too_large_for_memory_is_refused_before_allocating(tmp_path, monkeypatch):
    import fosmc.memory

    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    # 501 samples × 1 run × (x 5 + 12 other series' widths ...) × 8 bytes: tens of kB; say only 1 kB is free.
    monkeypatch.setattr(fosmc.memory, "available_bytes", lambda: 1000)
    res = runner.invoke(app, ["simulate", str(path), "-c", "ntsmc", "--out", str(tmp_path / "o")])
    _clean_error(res, "simulating 1 run(s) × 501 samples", "of memory, more than the 1 kB available",
                 "refused before allocating", "keep every k-th sample")
    assert not (tmp_path / "o").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    from fosmc.memory import simulation_bytes

    # The figure is the recorded arrays: (N/every + 1) × B × Σ widths × 8 bytes.
    assert simulation_bytes(500, 3, ("error", "tau")) == 501 * 3 * (2 + 2 + 5) * 8
    assert simulation_bytes(500, 3, ("tau",), every=10) == 51 * 3 * 2 * 8


def test_a_billion_runs_are_refused_at_once(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    res = runner.invoke(app, ["montecarlo", str(path), "--runs", "1000000000", "--out", str(tmp_path / "m")])
    _clean_error(res, "planning 1000000000 runs", "20 TB", "fewer runs (--runs)")
    res = runner.invoke(app, ["sweep", str(path), "--grid", "controller.alpha=0.1:0.9:100000",
                              "--grid", "controller.A.0=1:10:10000", "--out", str(tmp_path / "m")])
    _clean_error(res, "planning 1000000000 runs")
    # One axis of a billion values is refused before numpy allocates it (it used to exhaust memory).
    res = runner.invoke(app, ["sweep", str(path), "--grid", "controller.alpha=0:1:1000000000", "--out", str(tmp_path / "m")])
    _clean_error(res, "n = 1000000000 is more than 1000000 values for one axis")
    assert not (tmp_path / "m").exists()


def test_study_chunks_too_large_for_memory_are_refused(tmp_path, monkeypatch):
    import fosmc.memory

    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    monkeypatch.setattr(fosmc.memory, "available_bytes", lambda: 200_000)  # the plan fits, 4 × 8-run chunks do not
    res = runner.invoke(app, ["montecarlo", str(path), "--runs", "8", "--chunk-size", "8", "--executor", "serial",
                              "--out", str(tmp_path / "m"), "--no-plot"])
    _clean_error(res, "1 chunk(s) of 8 runs × 501 samples", "fewer runs per chunk (--chunk-size)")


def test_tune_options_are_checked_not_tracebacks(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    for args, needle in ((["--shrink", "-1"], "`--shrink` must lie in (0, 1], got -1.0"),
                         (["--shrink", "nan"], "`--shrink` must lie in (0, 1], got nan"),
                         (["--budget", "100000000000"], "a tuning round of 100000000000 candidates × 501 samples")):
        _clean_error(runner.invoke(app, ["tune", str(path), "-c", "ntsmc", *args]), needle)
    for args in (["--budget", "1"], ["--rounds", "0"], ["--seed", "-5"]):  # typer's own range checks: exit 2
        res = runner.invoke(app, ["tune", str(path), "-c", "ntsmc", *args])
        assert res.exit_code == 2 and not isinstance(res.exception, ValueError), res.output


# ---------------------------------------------------------------------------- issue 16 §4 and §5
def test_help_shows_flags_without_a_type_and_brackets_as_written():
    import re

    for command in ("regimes", "montecarlo", "simulate", "reproduce", "animate", "sweep", "tune"):
        res = runner.invoke(app, [command, "--help"], env={"COLUMNS": "200"})
        assert res.exit_code == 0 and "<bool>" not in res.stdout, command
    res = runner.invoke(app, ["regimes", "--help"], env={"COLUMNS": "200"})
    assert "[uncertainty]" in res.stdout and "--quiet" in res.stdout
    assert re.search(r"--force\s+Replace", res.stdout)
    assert "<bool>" not in runner.invoke(app, ["--help"], env={"COLUMNS": "200"}).stdout


def test_scenarios_list_is_a_command():
    res = runner.invoke(app, ["scenarios", "list"])
    assert res.exit_code == 0 and res.stdout == runner.invoke(app, ["scenarios"]).stdout and "paper" in res.stdout


def test_a_seed_no_writer_stores_is_refused_before_the_study(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    for cmd in (["sweep", str(path), "--grid", "controller.alpha=0.3,0.6"], ["montecarlo", str(path), "--runs", "2"],
                ["simulate", str(path)]):
        res = runner.invoke(app, cmd + ["-c", "ntsmc", "--no-plot", "--out", str(tmp_path / cmd[0]), "--set",
                                        "seed=99999999999999999999"])
        assert res.exit_code == 2 and "`seed`" in res.output and "Traceback" not in res.output, res.output
        assert not (tmp_path / cmd[0]).exists()
    res = runner.invoke(app, ["montecarlo", str(path), "--runs", "2", "--seed", str(2**63), "--out", str(tmp_path / "m")])
    assert res.exit_code == 2 and "--seed" in res.output
    # the largest seed is stored by every writer: the sweep finishes, runs.parquet included
    res = runner.invoke(app, ["sweep", str(path), "--grid", "controller.alpha=0.3,0.6", "-c", "ntsmc", "--executor",
                              "serial", "--no-plot", "--out", str(tmp_path / "big"), "--set", f"seed={2**63 - 1}"])
    assert res.exit_code == 0, res.output
    import pandas as pd

    assert set(pd.read_parquet(tmp_path / "big" / "runs.parquet")["seed"]) == {2**63 - 1}


def test_mujoco_timesteps_are_a_clean_error_or_say_how_long_first(tmp_path, monkeypatch):
    res = runner.invoke(app, ["simulate", "paper", "--plant", "mujoco", "--set", "plant.timestep=1e-300", "--no-plot",
                              "--out", str(tmp_path / "a")])
    assert res.exit_code == 2 and "`plant.timestep`" in res.output and "Traceback" not in res.output, res.output
    import fosmc.simulation

    def stop(*args, **kwargs):  # the run itself would take an hour: Ctrl-C as soon as it starts
        raise KeyboardInterrupt

    monkeypatch.setattr(fosmc.simulation, "simulate", stop)
    res = runner.invoke(app, ["simulate", "paper", "--plant", "mujoco", "--set", "plant.timestep=1e-7", "--no-plot",
                              "--out", str(tmp_path / "b")])
    text = " ".join(res.output.split())
    assert res.exit_code == 130 and "2.04e+08 engine steps per controller" in text and "at least" in text, text
    assert "interrupted: nothing written" in text and not (tmp_path / "b").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".b.")]  # its staging folder is gone too


def test_regimes_is_quiet_on_request_and_shows_its_studies_on_a_terminal(tmp_path, monkeypatch):
    import io

    from rich.console import Console

    import fosmc.cli as cli

    out = io.StringIO()
    monkeypatch.setattr(cli, "console", Console(file=out, force_terminal=True, width=160))
    args = ["regimes", "-s", "paper", "--grid", "2", "--draws", "0", "--final", "0.05", "-j", "1"]
    res = runner.invoke(app, args + ["--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    assert "regimes: maps:paper" in out.getvalue() and "studies" in out.getvalue()
    out.truncate(0)
    res = runner.invoke(app, args + ["--out", str(tmp_path / "r"), "--quiet"])
    assert res.exit_code == 0 and "regimes:" not in out.getvalue()


def test_a_study_lists_the_overrides_it_ran_with(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    out = tmp_path / "mc"
    res = runner.invoke(app, ["montecarlo", str(path), "--runs", "2", "-c", "ntsmc", "--executor", "serial",
                              "--no-plot", "--out", str(out), "--set", "controller.alpha=0.4", "--set", "seed=3"])
    assert res.exit_code == 0, res.output
    assert json.loads((out / "study.json").read_text())["overrides"] == {"controller.alpha": 0.4, "seed": 3}


# ---------------------------------------------------------------------------- plane paths
def test_simulate_a_plane_path_on_the_model_and_on_mujoco(tmp_path):
    out = tmp_path / "circle"
    res = runner.invoke(app, ["simulate", "circle", "-c", "pose_fosmc", "-c", "backstepping", "--set",
                              "time.final=2.0", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "RMS ‖p_d − p‖" in res.stdout or "RMS" in res.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    for name in ("pose_fosmc", "backstepping"):
        saved = Result.load(out / name)
        for key, value in summary(saved).items():
            np.testing.assert_allclose(metrics[name][key], value[0], rtol=0, atol=0)
        assert metrics[name]["units"]["rms_position"] == "m" and metrics[name]["units"]["peak_grip"] == "1"
    assert (out / "quicklook.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pytest.importorskip("mujoco")
    res = runner.invoke(app, ["simulate", "lemniscate", "--plant", "mujoco", "-c", "backstepping", "--set",
                              "time.final=0.3", "--out", str(tmp_path / "mj"), "--no-plot"])
    assert res.exit_code == 0, res.output
    saved = Result.load(tmp_path / "mj" / "backstepping")
    assert saved.all_success and "traction" in saved and saved.metadata["plant"] == "mujoco"


def test_a_plane_path_refuses_a_chart_controller_and_an_infeasible_path_with_exit_code_2(tmp_path):
    res = runner.invoke(app, ["simulate", "circle", "-c", "ntsmc", "--out", str(tmp_path / "a")])
    assert res.exit_code == 2 and "solves the chart task" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["simulate", "lemniscate", "--set", "reference.path.period=6", "--out",
                              str(tmp_path / "b")])
    assert res.exit_code == 2 and "lemniscate path is infeasible" in res.output and "at t = " in res.output
    assert "reference.limits.max_wheel_speed" in res.output


def test_tune_a_pose_controller_prints_its_tables(tmp_path):
    res = runner.invoke(app, ["tune", "circle", "-c", "backstepping", "--budget", "4", "--rounds", "1", "--set",
                              "time.final=1.0", "--quiet"])
    assert res.exit_code == 0, res.output
    assert "[backstepping.kinematic]" in res.stdout and "K4 = [" in res.stdout
