"""The README's and the docs' findings agree with the committed report snapshot (docs/report/*.json).

``tools/findings.py`` writes every number of the README's findings and of the docs' findings
from ``docs/report/report.json`` and ``regimes.json``; these tests fail when a generated block
no longer equals what those files give (run ``python tools/findings.py``), when a number of the
README's findings sits outside a generated block, or when the snapshot's ``report.md`` is not
what its ``report.json`` renders to.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOT = ROOT / "docs" / "report"


def _tool():
    spec = importlib.util.spec_from_file_location("findings", ROOT / "tools" / "findings.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


findings = _tool()


@pytest.fixture(scope="module")
def data():
    return findings.Data(SNAPSHOT)


def test_generated_blocks_agree_with_the_snapshot(data):
    assert findings.stale(data) == [], "run python tools/findings.py"


def test_every_file_carries_its_blocks():
    want = {"README.md": {"table1", "findings", "regimes", "physics", "pose", "tournament"},
            "docs/regimes.md": {"regimes-findings", "regimes-cost", "regimes-circle"}, "docs/reproduction.md": {"tuning-price"}}
    for name, blocks in want.items():
        assert set(findings.blocks_in((ROOT / name).read_text(encoding="utf-8"))) == blocks, name


def test_a_stale_block_is_found(data):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    tampered = text.replace("| Proposed controller | ", "| Proposed controller | 9", 1)
    assert tampered != text and findings.fill(tampered, data) == text


#: What a findings line of the README may hold outside a generated block: equation and figure
#: numbers, years, the paper's reference and the scenario's stated torque limit.
_ALLOWED = re.compile(r"\(\d\.\d+\)|\b(19|20)\d\d\b|Table 1|Figures? \d(–\d)?|figure\d\.png|5\(1\):121–130|"
                      r"mmc\.2025009|10\.3934|10 N·m per wheel")


def test_no_number_of_the_readme_findings_lies_outside_a_generated_block():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    part = text[text.index("## Does it reproduce the paper?"):text.index("## What is in the box")]
    part = re.sub(r"<!-- fosmc:generated (\S+) -->.*?<!-- /fosmc:generated \1 -->", "", part, flags=re.S)
    for line in part.splitlines():
        rest = _ALLOWED.sub("", line)
        assert not re.search(r"\d", rest), f"a number outside a generated block: {line!r}"


def test_the_snapshot_report_renders_from_its_json():
    """docs/report/report.md is what report.json renders to: every number of its prose comes from the JSON."""
    from fosmc.render import render_markdown
    from fosmc.experiments.reproduction.report import build_report

    analysis = json.loads((SNAPSHOT / "report.json").read_text(encoding="utf-8"))
    assert render_markdown(build_report(analysis)) == (SNAPSHOT / "report.md").read_text(encoding="utf-8")


def test_the_physics_section_renders_from_its_numbers():
    from fosmc.experiments.physics import markdown

    analysis = json.loads((SNAPSHOT / "report.json").read_text(encoding="utf-8"))
    section = next(s for s in analysis["sections"] if s["provider"].startswith("fosmc.experiments.physics"))
    assert markdown(section["data"]) == section["markdown"]


def test_the_snapshot_regimes_json_is_the_reports_section(data):
    section = data.section["regimes"]
    assert json.dumps(section, sort_keys=True) == json.dumps(data.findings, sort_keys=True)


def test_the_snapshot_holds_every_figure_the_report_shows():
    report = (SNAPSHOT / "report.md").read_text(encoding="utf-8")
    shown = set(re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", report))
    assert shown and all((SNAPSHOT / name).is_file() for name in shown)
    assert ".tmp-" not in report


def test_the_howto_output_quotes_the_snapshot(data):
    text = (ROOT / "docs" / "howto" / "own-controller.md").read_text(encoding="utf-8")
    line = next(x for x in text.splitlines() if x.startswith("# proposed") and "L²[χ̄₁]" in x)
    y, theta = (float(v) for v in re.findall(r"= ([0-9.]+) ", line))
    assert f"{data.rows['proposed']['l2_y']:.4g}" == f"{y:.4g}"
    assert f"{data.rows['proposed']['l2_theta']:.4g}" == f"{theta:.4g}"


def test_docs_no_longer_say_there_is_no_gain_matched_network_ablation():
    for path in (ROOT / "docs").glob("*.md"):
        assert "no gain-matched network ablation" not in path.read_text(encoding="utf-8"), path
