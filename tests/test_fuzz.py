"""Fuzzing: mutated scenarios load and run to a finite result or fail with a named field; SIGKILL loses no run.

The scenario fuzzer is derandomized (a fixed example sequence, so CI is stable), bounded
(``max_examples``) and has no deadline; each example simulates 10 control periods.
"""

import math
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fosmc.config import ScenarioError, apply_overrides, parse_scenario
from fosmc.simulation import simulate

#: A valid scenario using most of the schema; the fuzzer mutates it.
BASE = {
    "name": "fuzz",
    "seed": 3,
    "controllers": ["ntsmc", "proposed"],
    "time": {"final": 0.01, "step": 0.001, "integrator": "rk4", "substeps": 1},
    "robot": {"mass": 10.0, "inertia": 5.0, "wheel_radius": 0.05, "half_axle": 0.5, "com_offset": 0.0},
    "friction": {"viscous_v": 0.5, "coulomb_v": 0.1, "smoothing": 0.01},
    "mismatch": {"mass": 0.1, "inertia": -0.1},
    "reference": {"kind": "sinusoid", "y": {"offset": 0.0, "amplitude": [0.5], "frequency": [0.1]},
                  "theta": {"offset": 1.2, "amplitude": [0.2], "frequency": [0.2]}},
    "initial": {"error": [0.2, 0.2], "error_rate": [0.0, 0.0]},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]},
        {"kind": "step", "amplitude": [1.0, 0.0, 0.0], "start": 0.002},
        {"kind": "noise", "std": [0.1, 0.1, 0.05], "cutoff": 5.0, "components": 4},
    ]},
    "sensor": {"noise_chi": [0.0, 0.001]},
    "actuator": {"torque_limit": 10.0},
    "stop": {"max_error": [5.0, 3.0]},
    "controller": {"alpha": 0.25, "A": [46.5, 35.3], "P1": [112.0, 253.0], "Q": [5.64, 166.0],
                   "network": {"nodes": 5, "leakage": 0.1}, "derivative": {"method": "fast"}},
    "ntsmc": {"p": 7, "q": 5, "beta": [1.0, 1.0]},
}


def _leaves(node, path=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield path + (key,)
            yield from _leaves(value, path + (key,))
    elif isinstance(node, list):
        for k, value in enumerate(node):
            yield path + (k,)
            yield from _leaves(value, path + (k,))


PATHS = list(_leaves(BASE))
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e308, 5e-324, 1e-12, 0.999999, 2**63, -(2**63), 2**70]),
    st.integers(min_value=-(2**64), max_value=2**64),
    st.booleans(),
    st.text(max_size=6),
    st.sampled_from(["[/x]", "a:b:3", "sign", "full", "caputo", "rk45", "diagonal", "noise", "constant"]),
    st.none(),
    st.lists(st.floats(min_value=-1e3, max_value=1e3), max_size=4),
    st.dictionaries(st.sampled_from(["kind", "range", "x", "amplitude"]), st.floats(-10, 10), max_size=2),
)
MUTATION = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(PATHS), VALUES),
    st.tuples(st.just("delete"), st.sampled_from(PATHS), st.none()),
    st.tuples(st.just("add"), st.sampled_from(PATHS), VALUES),
)


def _mutate(data, mutation):
    kind, path, value = mutation
    node = data
    for part in path[:-1]:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            return
    last = path[-1]
    if kind == "set" and isinstance(node, (dict, list)) and (last in node if isinstance(node, dict) else last < len(node)):
        node[last] = value
    elif kind == "delete" and isinstance(node, dict) and last in node:
        del node[last]
    elif kind == "add" and isinstance(node, dict):
        node[f"{last}_extra"] = value


def _copy(node):
    if isinstance(node, dict):
        return {k: _copy(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy(v) for v in node]
    return node


NAMED = re.compile(r"`[^`]+`")


def check_scenario(data) -> str:
    """The fuzzer's oracle; returns what happened ("invalid", "ran", "unbuildable")."""
    try:
        scenario = parse_scenario(data)
    except ScenarioError as exc:
        assert NAMED.search(str(exc)), f"error names no field: {exc}"
        return "invalid"
    # A short horizon: 10 control periods of the scenario's own step.
    scenario = apply_overrides(scenario, {"time.final": 10 * scenario.time.step})
    outcome = "ran"
    for controller in scenario.controllers[:2]:
        try:
            result = simulate(scenario, controller, record=("error", "tau"))
        except ValueError as exc:  # documented: a run that cannot be built names the field at fault
            assert NAMED.search(str(exc)), f"error names no field: {exc}"
            outcome = "unbuildable"
            continue
        assert result["error"].shape == (11, 1, 2) and result.t[-1] == pytest.approx(scenario.time.final)
        if result.success[0]:
            assert np.isfinite(result["error"]).all() and np.isfinite(result["tau"]).all(), controller
            limit = scenario.actuator.torque_limit
            if limit is not None:
                assert np.abs(result["tau"]).max() <= limit
        else:
            assert result.message[0].startswith("stopped at t = ")
            stop = int(np.argmax(np.isnan(result["error"][:, 0, 0])))
            assert np.isfinite(result["error"][:stop]).all()
    return outcome


def test_the_base_scenario_runs():
    assert check_scenario(_copy(BASE)) == "ran"


@settings(max_examples=120, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(MUTATION, min_size=1, max_size=3))
def test_mutated_scenarios_load_and_run_or_name_the_field(mutations):
    data = _copy(BASE)
    for mutation in mutations:
        _mutate(data, mutation)
    check_scenario(data)


# ---------------------------------------------------------------------------- SIGKILL and resume
KILL_SCENARIO = """
name = "kill"
seed = 4
controllers = ["ntsmc"]
[time]
final = 0.2
[uncertainty]
mass = [-0.2, 0.2]
initial_error_theta = [0.1, 0.3]
"""


def _fosmc(*args):
    env = {**os.environ, "PYTHONWARNINGS": "error"}
    return [sys.executable, "-m", "fosmc", *args], env


def test_sigkill_of_a_real_montecarlo_loses_and_duplicates_nothing(tmp_path):
    from fosmc.config import load_scenario
    from fosmc.experiments.engine.executors import SerialExecutor
    from fosmc.experiments.engine.store import read_table
    from fosmc.experiments.engine.study import Study, run_study

    path = tmp_path / "kill.toml"
    path.write_text(KILL_SCENARIO)
    out = tmp_path / "study"
    runs = 16
    args = ["montecarlo", str(path), "--runs", str(runs), "--chunk-size", "1", "--executor", "serial", "--no-plot",
            "--out", str(out)]
    command, env = _fosmc(*args)
    log = open(tmp_path / "killed.log", "wb")  # not a pipe: nothing to drain or leave open after the kill
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=log)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None:
            chunks = list((out / "chunks").glob("*.csv")) if (out / "chunks").is_dir() else []
            if len(chunks) >= 3:
                break
            time.sleep(0.005)
        assert process.poll() is None, (tmp_path / "killed.log").read_text()
        process.send_signal(signal.SIGKILL)
        process.wait()
    finally:
        if process.poll() is None:  # pragma: no cover
            process.kill()
            process.wait()
        log.close()
    assert process.returncode == -signal.SIGKILL
    assert not (out / "runs.csv").exists() and (out / ".fosmc-lock").exists()  # killed mid-study, lock left behind
    saved = len(list((out / "chunks").glob("*.csv")))
    assert 3 <= saved < runs
    resumed = subprocess.run(_fosmc(*args)[0], env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "took over the lock" in resumed.stderr and "is no longer running" in resumed.stderr
    assert re.search(r"resumed: (\d+) of 16 simulations were already saved", resumed.stderr)
    table = read_table((out / "runs.csv").read_bytes())
    assert sorted(table["run"]) == list(range(runs))  # none lost, none twice
    # The resumed tables equal an uninterrupted study's, byte for byte (another chunk size, too).
    clean = tmp_path / "clean"
    study = Study(kind="montecarlo", scenario=load_scenario(path), controllers=("ntsmc",), runs=runs)
    run_study(study, clean, SerialExecutor(), chunk_size=7, plot=False)
    for name in ("runs.csv", "summary.csv", "summary.md"):
        assert (out / name).read_bytes() == (clean / name).read_bytes(), name
    assert not (out / ".fosmc-lock").exists()
    assert math.isfinite(float(table["l2_y"].max()))
