"""The report section "On a physics engine" runs, writes its figures and states its findings."""

from fosmc.experiments.physics_report import section


def test_physics_section_quick(tmp_path):
    markdown, figures = section({"folder": tmp_path, "quick": True})
    assert markdown.startswith("## On a physics engine")
    for heading in ("at ample grip", "rubber on a floor", "The traction scenario"):
        assert heading in markdown
    assert "lost traction" in markdown  # the paper gains spin the wheels at μ = 0.8
    assert sorted(p.name for p in figures) == ["physics_agreement.png", "physics_traction.png"]
    for path in figures:
        assert path.stat().st_size > 10_000
        assert f"]({path.name})" in markdown
