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
    "compiled_controller.py": ["--final", "0.2"],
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
    if name == "compiled_controller.py":
        assert proc.stdout.count("compiled loop") == 2, proc.stdout
    if name in ("custom_controller.py", "compiled_controller.py", "custom_trajectory.py", "batch.py"):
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
        proc = subprocess.run([sys.executable, "-m", "fosmc", *args], capture_output=True, text=True, env=env,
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


PYPROJECT = """\
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "fosmc-compiled-pd"
version = "0.1"

[tool.setuptools]
py-modules = ["compiled_controller"]

[project.entry-points."fosmc.controllers"]
compiled_pd = "compiled_controller:SPEC"
"""

# Run from the installed wheel only (examples/ is not on the path): the entry point registers
# it, the compiled loop runs it, and the same law in numpy (examples/custom_controller.py,
# loaded by path) gives the same run up to the sine's last bits.
IN_THE_WHEEL = """
import importlib.util, sys
import numpy as np
import fosmc
assert "compiled_pd" in fosmc.CONTROLLERS, sorted(fosmc.CONTROLLERS)
import compiled_controller
assert compiled_controller.__file__.startswith(sys.argv[1]), compiled_controller.__file__
spec = importlib.util.spec_from_file_location("custom_controller", sys.argv[2])
numpy_pd = importlib.util.module_from_spec(spec); spec.loader.exec_module(numpy_pd)
fosmc.register(numpy_pd.SPEC)
s = fosmc.load_scenario("paper").replace({"time.final": 2.0, "compiled_pd.kp": [16.0, 30.0],
                                          "computed_torque_pd.kp": [16.0, 30.0]})
ours = fosmc.simulate(s, "compiled_pd", record=("error", "tau", "e"))
assert ours.metadata["driver"] == "compiled" and ours.all_success, (ours.metadata["driver"], ours.message)
assert np.array_equal(ours.e, ours.error)  # no sensor noise: the step's χ̄ is the true one
theirs = fosmc.simulate(s, "computed_torque_pd", record=("error", "tau"))
assert theirs.metadata["driver"] == "python"
np.testing.assert_allclose(ours.error, theirs.error, rtol=0, atol=1e-10)
np.testing.assert_allclose(ours.tau, theirs.tau, rtol=0, atol=1e-8)
print("wheel ok")
"""


def test_the_compiled_controller_from_a_built_wheel(tmp_path):
    """examples/compiled_controller.py packaged as a wheel (built by pip, installed by pip into a
    folder of its own): found through its entry point, run in the compiled loop, by the CLI and in
    a spawned study worker, and equal to the same law written in numpy."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "compiled_controller.py").write_text((EXAMPLES / "compiled_controller.py").read_text(encoding="utf-8"),
                                                encoding="utf-8")
    (pkg / "pyproject.toml").write_text(PYPROJECT, encoding="utf-8")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    built = subprocess.run([*pip, "wheel", "--no-deps", "-w", str(tmp_path / "dist"), str(pkg)], capture_output=True,
                           text=True, timeout=600)
    assert built.returncode == 0, built.stdout + built.stderr
    (wheel,) = (tmp_path / "dist").glob("fosmc_compiled_pd-0.1-*.whl")
    site = tmp_path / "site"
    installed = subprocess.run([*pip, "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)],
                               capture_output=True, text=True, timeout=600)
    assert installed.returncode == 0, installed.stdout + installed.stderr
    assert (site / "fosmc_compiled_pd-0.1.dist-info" / "entry_points.txt").exists()
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}

    def python(*args):
        proc = subprocess.run([sys.executable, "-W", "error", *args], capture_output=True, text=True, env=env,
                              cwd=tmp_path, timeout=600)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        return proc.stdout + proc.stderr

    assert "wheel ok" in python("-c", IN_THE_WHEEL, str(site), str(EXAMPLES / "custom_controller.py"))
    scenario = tmp_path / "s.toml"
    scenario.write_text('controllers = ["compiled_pd"]\n[time]\nfinal = 0.1\n[compiled_pd]\nkd = [12.0, 9.0]\n',
                        encoding="utf-8")
    assert "compiled_pd" in python("-m", "fosmc", "controllers")
    python("-m", "fosmc", "simulate", str(scenario), "--no-plot", "-o", str(tmp_path / "sim"))
    assert (tmp_path / "sim" / "compiled_pd.npz").exists()
    python("-m", "fosmc", "montecarlo", str(scenario), "-n", "2", "--executor", "local", "--workers", "1",
           "--no-plot", "-o", str(tmp_path / "mc"))
    import pandas as pd

    runs = pd.read_csv(tmp_path / "mc" / "runs.csv")
    assert len(runs) == 2 and runs["success"].all(), runs["message"].tolist()  # the spawned worker knew it
