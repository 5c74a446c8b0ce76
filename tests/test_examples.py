"""Every script in examples/ runs headless on a short horizon (each in a fresh interpreter)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

ARGS = {
    "simulate_and_plot.py": ["--final", "0.2", "--out", "{tmp}"],
    "batch.py": ["--final", "0.2"],
    "monte_carlo.py": ["--runs", "2", "--final", "0.1", "--executor", "serial", "--out", "{tmp}/mc"],
    "custom_controller.py": ["--final", "0.2"],
    "custom_trajectory.py": ["--final", "0.4"],
}


def test_every_example_is_covered():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(ARGS)


@pytest.mark.parametrize("name", sorted(ARGS))
def test_example_runs_headless(name, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "error"}
    args = [a.format(tmp=tmp_path) for a in ARGS[name]]
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    if name == "simulate_and_plot.py":
        assert (tmp_path / "errors.png").stat().st_size > 10_000
        assert (tmp_path / "proposed.npz").exists()
    if name == "monte_carlo.py":
        assert (tmp_path / "mc" / "runs.csv").exists()
    if name in ("custom_controller.py", "custom_trajectory.py", "batch.py"):
        assert "reached the final time" in proc.stdout or "True" in proc.stdout


def test_the_example_controller_as_an_entry_point(tmp_path):
    """The how-to's entry point: the one-file controller by name from the CLI and in spawned study workers."""
    dist = tmp_path / "site" / "my_controllers-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-controllers\nVersion: 0.1\n", encoding="utf-8")
    (dist / "entry_points.txt").write_text("[fosmc.controllers]\ncomputed_torque_pd = custom_controller:SPEC\n",
                                           encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), str(EXAMPLES), os.environ.get("PYTHONPATH", "")])}
    scenario = tmp_path / "s.toml"
    scenario.write_text('controllers = ["computed_torque_pd", "ntsmc"]\n[time]\nfinal = 0.1\n', encoding="utf-8")

    def fosmc(*args):
        proc = subprocess.run([sys.executable, "-m", "fosmc.cli", *args], capture_output=True, text=True, env=env,
                              cwd=tmp_path, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        return proc.stdout + proc.stderr

    assert "computed_torque_pd" in fosmc("controllers")
    fosmc("simulate", str(scenario), "--no-plot", "-o", str(tmp_path / "sim"))
    assert (tmp_path / "sim" / "computed_torque_pd.npz").exists()
    fosmc("montecarlo", str(scenario), "-n", "2", "--executor", "local", "--workers", "1", "--no-plot",
          "-o", str(tmp_path / "mc"))
    import pandas as pd

    runs = pd.read_csv(tmp_path / "mc" / "runs.csv")
    ours = runs[runs.controller == "computed_torque_pd"]
    assert len(ours) == 2 and ours["success"].all(), ours["message"].tolist()  # the spawned worker knew it
