"""The report section "On a physics engine" runs, writes its figures and states its findings from its numbers."""

import json

import pytest

from fosmc.experiments.physics import markdown, section


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    folder = tmp_path_factory.mktemp("physics")
    return section({"folder": folder, "quick": True})


def test_physics_section_quick(quick):
    text, figures, data = quick
    assert text.startswith("## On a physics engine")
    for heading in ("at ample grip", "rubber on a floor", "The traction scenario"):
        assert heading in text
    assert "lost traction" in text  # the paper gains spin the wheels at μ = 0.8
    assert sorted(p.name for p in figures) == ["physics_agreement.png", "physics_traction.png"]
    for path in figures:
        assert path.stat().st_size > 10_000
        assert f"]({path.name})" in text


def test_the_markdown_is_a_function_of_the_numbers(quick):
    """Every number of the section is in its data: the markdown rebuilt from the JSON form is the same text."""
    text, _, data = quick
    assert markdown(json.loads(json.dumps(data))) == text
    assert "series" not in data


def test_lost_traction_reads_full_friction_and_the_cause_is_tested(quick):
    _, _, data = quick
    r = data["rubber"]
    lost = [row for row in r["rows"].values() if row["lost_traction"]]
    assert lost and all(row["peak_friction_share"] == 1.0 for row in lost)  # a wheel that slid used all of it
    held = [row for row in r["rows"].values() if row["ok"]]
    assert held and all(0.0 < row["peak_friction_share"] < 1.0 for row in held)
    # The Caputo probe: without the raw-GL start-up the command still exceeds the grip early on.
    assert 0.0 < r["caputo"]["over_grip_first_0.1s"] <= 1.0
    assert r["caputo"]["peak_command"] > r["grip_torque"]
    assert data["ample"]["largest_difference"] == max(abs(v) for row in data["ample"]["rows"].values()
                                                      for v in row["difference"])


def test_the_largest_difference_is_in_a_table(quick):
    text, _, data = quick
    assert f"**{100 * data['ample']['largest_difference']:.2f} %**" in text
    assert "| **largest \\|difference\\|** |" in text
