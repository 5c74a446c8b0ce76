"""The report section "Beyond the chart": its text is its numbers, its figures are written, the wheels grip."""

from __future__ import annotations

import numpy as np
import pytest

from fosmc.experiments import pose as pose_report
from fosmc.experiments.reproduction.sections import SECTIONS


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pose_report")
    return folder, pose_report.section({"folder": folder, "quick": True})


def test_the_section_is_registered():
    assert "fosmc.experiments.pose:section" in SECTIONS


def test_the_markdown_is_made_from_the_numbers_it_returns(quick):
    _, (text, figures, data) = quick
    assert text == pose_report.markdown(data)  # the text is a function of report.json's numbers alone
    assert text.startswith("## Beyond the chart")
    for name, s in data["scenarios"].items():
        assert f"### `{name}`" in text
        for c, row in s["rows"].items():
            assert f"| {row['rms_position']:.3g} | {row['max_position']:.3g} |" in text, (name, c)
            assert np.isfinite(row["rms_position"]) and row["ok"]
            # the effort beside the error, in the row and in the sentence that names the smallest error
            assert f"| {row['peak_torque']:.3g} | {row['control_energy']:.3g} | {row['tv']:.3g} |" in text, (name, c)
            assert row["control_energy"] > 0 and row["tv"] > 0
        best = s["rows"][s["best_rms_position"]]
        assert (f"({best['rms_position']:.3g} m), at ∫‖τ‖² dt {best['control_energy']:.3g} N²·m²·s and TV "
                f"{best['tv']:.3g} N·m") in text


def test_every_controller_keeps_its_grip_on_mujoco_and_mujoco_follows_the_model(quick):
    _, (_, _, data) = quick
    for s in data["scenarios"].values():
        for row in s["rows"].values():
            mj = row["mujoco"]
            assert mj["ok"] and not mj["lost_traction"] and mj["peak_traction"] < 1.0
            assert mj["position_gap"] < 0.01  # the two plants within a centimetre over the start
            # the model's friction-circle estimate and MuJoCo's measured share agree to a tenth
            assert abs(mj["peak_grip_model"] - mj["peak_traction"]) < 0.1


def test_the_figures_are_written(quick):
    folder, (text, figures, _) = quick
    names = {p.name for p in figures}
    assert names == {"pose_paths.png", "pose_errors.png"}
    for name in names:
        assert (folder / name).stat().st_size > 10_000 and f"]({name})" in text
