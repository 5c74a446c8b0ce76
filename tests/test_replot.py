"""``fosmc plot`` (fosmc.replot): the outputs of every command that saves runs, drawn again.

The outputs are made by the real commands (simulate, montecarlo and sweep with
--save-series, reproduce --quick, regimes), so a change of their layout breaks these tests.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from typer.testing import CliRunner

from fosmc.cli import app
from fosmc.plots import STYLES
from fosmc.replot import EXTRA_COLOURS, ReplotError, controller_style, figure, load_traces, replot
from fosmc.result import Result

runner = CliRunner()
SHORT = ["--set", "time.final=0.3"]


def run(*args):
    return runner.invoke(app, list(map(str, args)))


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("outputs")
    commands = {
        "sim": ["simulate", "paper", *SHORT, "-o", root / "sim", "--no-plot"],
        "mc": ["montecarlo", "paper", "-n", 3, *SHORT, "-o", root / "mc", "--save-series", "--executor", "serial",
               "--no-plot", "-q"],
        "sw": ["sweep", "paper", "-g", "controller.alpha=0.3,0.6", "-c", "proposed", *SHORT, "-o", root / "sw",
               "--save-series", "--executor", "serial", "--no-plot", "-q"],
        "bare": ["montecarlo", "paper", "-n", 2, "--set", "time.final=0.05", "-o", root / "bare", "--executor",
                 "serial", "--no-plot", "-q"],
        "rep": ["reproduce", "--quick", "-o", root / "rep", "--no-animation", "-q", "-j", 1],
        "reg": ["regimes", "--grid", 2, "--draws", 0, "--final", 0.2, "-s", "paper", "-o", root / "reg", "-j", 1],
    }
    for name, args in commands.items():
        res = run(*args)
        assert res.exit_code == 0, (name, res.output)
    return root


def test_simulate_folder_and_each_way_of_naming_a_result(outputs, tmp_path):
    traces = load_traces([outputs / "sim"])
    assert sorted(t.controller for t in traces) == ["ntsmc", "proposed", "proposed_delta0"]
    res = Result.load(outputs / "sim" / "proposed")
    for form in ("proposed", "proposed.npz", "proposed.json"):
        (tr,) = load_traces([outputs / "sim" / form])
        np.testing.assert_array_equal(tr.series["error"], res.error[:, 0])
        assert tr.units["error"] == ("m", "rad") and tr.components["tau"] == ("right", "left")
    out = run("plot", outputs / "sim", "-o", tmp_path / "sim.png")
    assert out.exit_code == 0, out.output
    assert (tmp_path / "sim.png").stat().st_size > 10_000


def test_the_drawn_lines_are_the_saved_series_in_the_controllers_colours(outputs):
    traces = load_traces([outputs / "sim"])
    fig = figure(traces, ["error", "tau", "path"])
    axes = fig.axes
    assert axes[0].get_ylabel() == "error[y] (m)" and axes[3].get_ylabel() == "tau[left] (N·m)"
    for line, tr in zip(axes[0].get_lines(), traces):
        np.testing.assert_array_equal(line.get_ydata(), tr.series["error"][:, 0])
        assert to_rgba(line.get_color()) == to_rgba(STYLES[tr.controller]["color"])
        assert line.get_linestyle() == STYLES[tr.controller]["linestyle"]
    path = axes[-1]
    assert path.get_xlabel() == "x (m)"
    np.testing.assert_array_equal(path.get_lines()[0].get_xdata(), traces[0].series["x"][:, 0])


def test_a_controller_fosmc_does_not_ship_keeps_one_colour():
    a, b = controller_style("my_plugin_pid"), controller_style("my_plugin_pid")  # a plug-in (lqr is shipped now)
    assert a == b and a["color"] in EXTRA_COLOURS
    assert {controller_style(n)["color"] for n in STYLES} == {s["color"] for s in STYLES.values()}
    assert not {c for c in EXTRA_COLOURS} & {s["color"] for s in STYLES.values()}


def test_monte_carlo_and_sweep_series(outputs, tmp_path):
    traces = load_traces([outputs / "mc"])
    assert len(traces) == 3 * 3 and {t.run for t in traces} == {0, 1, 2}
    assert {t.controller for t in traces} == {"ntsmc", "proposed_delta0", "proposed"}
    assert set(traces[0].series) == {"error", "error_rate", "tau"}
    sweep = load_traces([outputs / "sw"])
    assert len(sweep) == 2 and {t.controller for t in sweep} == {"proposed"}
    assert "grid point 1" in sweep[1].label
    out = run("plot", outputs / "mc", "-o", tmp_path / "mc.pdf")
    assert out.exit_code == 0, out.output
    assert (tmp_path / "mc.pdf").read_bytes()[:4] == b"%PDF"
    one = replot([outputs / "mc"], tmp_path / "run1.png", run=1)
    assert one.is_file()
    with pytest.raises(ReplotError, match="path"):  # a study keeps no x: a path alone cannot be drawn
        replot([outputs / "mc"], tmp_path / "p.png", series=["path"])


def test_reproduce_folder(outputs, tmp_path):
    traces = load_traces([outputs / "rep"])
    names = {t.controller for t in traces}
    assert {"ntsmc", "proposed_delta0", "proposed"} <= names
    out = run("plot", outputs / "rep", "--series", "r", "--series", "u", "-o", tmp_path / "rep.png")
    assert out.exit_code == 0, out.output


def test_refusals_name_the_path_and_the_reason(outputs, tmp_path):
    (tmp_path / "notes.txt").write_text("hello", encoding="utf-8")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    (tmp_path / "broken.npz").write_bytes(b"not a zip")
    (tmp_path / "broken.json").write_text("{}", encoding="utf-8")
    cases = {
        (outputs / "bare",): "--save-series",
        (outputs / "reg",): "without saved runs",
        (tmp_path / "notes.txt",): "not a saved fosmc result",
        (tmp_path / "other.npz",): "not a fosmc result",
        (tmp_path / "broken",): "not a readable fosmc result",
        (tmp_path / "missing",): "does not exist",
        (outputs / "sim", "--series", "bogus"): "`--series` 'bogus'",
        (outputs / "sim", "--run", 7): "`--run` 7",
    }
    for args, needle in cases.items():
        res = run("plot", *args, "-o", tmp_path / "x.png")
        assert res.exit_code == 2 and needle in res.output and "Traceback" not in res.output, (args, res.output)
    res = run("plot", outputs / "sim", "-o", tmp_path / "x.svg")
    assert res.exit_code == 2 and "`--out`" in res.output
    res = run("plot", outputs / "sim")  # no --out: the screen, and there is none under Agg
    assert res.exit_code == 2 and "no screen" in res.output
    assert not (tmp_path / "x.png").exists()


def test_an_existing_file_is_never_overwritten(outputs, tmp_path):
    target = tmp_path / "mine.png"
    target.write_bytes(b"precious")
    res = run("plot", outputs / "sim", "-o", target)
    assert res.exit_code == 2 and "never overwrites" in res.output
    assert target.read_bytes() == b"precious"


def test_a_pose_result_draws_the_pose_errors_and_the_path_with_the_reference_path(tmp_path):
    """On the outputs of ``fosmc simulate circle``: the default series are the pose task's."""
    folder = tmp_path / "circle"
    res = run("simulate", "circle", *SHORT, "-o", folder, "--no-plot")
    assert res.exit_code == 0, res.output
    traces = load_traces([folder])
    assert sorted(t.controller for t in traces) == ["backstepping", "kanayama_pd", "pose_fosmc"]
    fig = figure(traces)  # the default series
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels[:3] == ["pose_error[x] (m)", "pose_error[y] (m)", "pose_error[theta] (rad)"]
    assert "error" not in " ".join(labels).replace("pose_error", "")
    for k in range(3):
        for line, tr in zip(fig.axes[k].get_lines(), traces):
            np.testing.assert_array_equal(line.get_ydata(), tr.series["pose_error"][:, k])
            assert to_rgba(line.get_color()) == to_rgba(STYLES[tr.controller]["color"])
    path = fig.axes[-1]
    assert path.get_xlabel() == "x (m)" and path.get_ylabel() == "y (m)"
    lines = path.get_lines()
    np.testing.assert_array_equal(lines[0].get_xdata(), traces[0].series["x"][:, 0])
    np.testing.assert_array_equal(lines[0].get_ydata(), traces[0].series["x"][:, 1])
    reference = [line for line in lines if line.get_label() == "reference"]
    assert len(reference) == 1  # drawn once, from the plane path's pose_d
    np.testing.assert_array_equal(reference[0].get_xdata(), traces[0].series["pose_d"][:, 0])
    np.testing.assert_array_equal(reference[0].get_ydata(), traces[0].series["pose_d"][:, 1])
    out = run("plot", folder, "-o", tmp_path / "circle.png")
    assert out.exit_code == 0, out.output
    assert (tmp_path / "circle.png").stat().st_size > 10_000
    out = run("plot", folder / "pose_fosmc", "--series", "position_error", "--series", "path", "-o", tmp_path / "p.pdf")
    assert out.exit_code == 0, out.output
    out = run("plot", folder, "--series", "error", "-o", tmp_path / "bad.png")  # the chart's series: not in a pose run
    assert out.exit_code == 2 and "`--series` 'error'" in out.output
