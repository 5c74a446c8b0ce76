"""`fosmc animate` and fosmc.animation: the footprint's geometry, the reference's x, a GIF that decodes."""

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from fosmc.animation import footprint, frame_times, planar_path
from fosmc.cli import app
from fosmc.config import apply_overrides, load_scenario
from fosmc.simulation import simulate


@pytest.fixture(scope="module")
def run():
    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.6})
    return simulate(scn, "proposed", record=("x", "x_d", "chi", "chi_d", "chi_d_dot"))


def test_footprint_puts_the_wheels_on_the_axle_at_the_half_axle():
    shape = footprint(1.0, 2.0, np.pi / 2, half_axle=0.5, wheel_radius=0.05)
    # Heading +y: the left wheel sits at x - R, the right at x + R, each 2 r_w long along y.
    assert np.allclose(shape["left"].mean(axis=0), [0.5, 2.0]) and np.allclose(shape["right"].mean(axis=0), [1.5, 2.0])
    assert np.ptp(shape["left"][:, 1]) == pytest.approx(0.1)
    assert np.allclose(shape["arrow"][0], [1.0, 2.0]) and shape["arrow"][1, 1] > 2.0
    assert np.allclose(shape["chassis"].mean(axis=0), [1.0, 2.0])


def test_reference_x_integrated_from_the_chart_matches_the_recorded_one(run):
    pose, ref = planar_path(run)
    without = type(run)(t=run.t, series={k: v for k, v in run.series.items() if k != "x_d"}, success=run.success,
                        message=run.message, controller=run.controller, metadata=run.metadata)
    _, integrated = planar_path(without)
    # trapezoidal rule on a 1 ms grid: O(h²) against the simulator's x_d
    assert np.max(np.abs(integrated[:, 0] - ref[:, 0])) < 1e-5
    assert np.allclose(pose[:, 1:], run["chi"][:, 0])


def test_frame_times_cover_the_run_at_the_requested_rate():
    t = np.linspace(0.0, 2.0, 2001)
    idx = frame_times(t, fps=10, speed=2.0)
    assert idx[0] == 0 and idx[-1] == 2000 and np.allclose(np.diff(t[idx])[:-1], 0.2)


def test_animate_command_writes_a_gif(run, tmp_path):
    run.save(tmp_path / "proposed")
    res = CliRunner().invoke(app, ["animate", str(tmp_path / "proposed.npz"), "--fps", "10"])
    assert res.exit_code == 0, res.output
    with Image.open(tmp_path / "proposed.gif") as image:
        assert image.n_frames == 7 and image.size[0] > 300
        image.seek(image.n_frames - 1)
        assert np.ptp(np.asarray(image.convert("L"))) > 0


def test_animate_refuses_a_result_without_the_pose(tmp_path):
    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.05})
    simulate(scn, "proposed", record=("error",)).save(tmp_path / "lean")
    res = CliRunner().invoke(app, ["animate", str(tmp_path / "lean")])
    assert res.exit_code == 2 and "'x'" in res.output
    res = CliRunner().invoke(app, ["animate", str(tmp_path / "missing")])
    assert res.exit_code == 2 and "saved result" in res.output


def test_a_plane_path_run_animates_with_its_own_reference_pose(tmp_path):
    """A pose run records pose_d: the animation draws it (along x too, where the chart cannot go)."""
    from fosmc.animation import animate

    res = simulate(apply_overrides(load_scenario("circle"), {"time.final": 2.0}), "backstepping",
                   record=("x", "pose_d"))
    pose, ref = planar_path(res)
    np.testing.assert_array_equal(ref, res.pose_d[:, 0])
    np.testing.assert_array_equal(pose, res.x[:, 0, :3])
    path = animate(res, tmp_path / "circle.gif", fps=2.0, speed=2.0)
    with Image.open(path) as gif:
        assert gif.n_frames >= 2
