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
