"""The README's first command exactly as a user types it: ``fosmc reproduce``, no options, from a fresh folder.

Every other test of the reproduction passes an absolute ``--out``; a user types the README's
line, whose default ``--out`` is the relative ``results/paper``. Issue 16 found that this wrote
broken figure entries (a section's relative figure path joined to the folder a second time).
One full default run (about a minute on 2 cores) is shared by every assertion here: the images
of both reports, the absence of the temporary folder's name, and the verdicts and effort the
report must state (issue 16, section 2).
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REPORT_FILES = ("report.md", "report.html", "report.json", "table1.md", "table1.csv", "table1.json", "regimes.json")


def readme_command() -> str:
    """The last command of the README's first code line: what the user runs after installing."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```bash\n(.*?)```", readme, re.S).group(1)
    first = next(line for line in block.splitlines() if line.strip() and not line.startswith("#"))
    return first.split("&&")[-1].strip()


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """``fosmc reproduce`` run exactly as the README writes it, from a new, empty working directory."""
    command = readme_command()
    assert command == "fosmc reproduce"
    cwd = tmp_path_factory.mktemp("fresh")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "MPLBACKEND": "Agg"}
    run = subprocess.run(command, shell=True, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    out = cwd / "results" / "paper"
    assert out.is_dir() and [p.name for p in (cwd / "results").iterdir()] == ["paper"]  # no staging folder left
    TERMINAL["stdout"] = run.stdout
    return out


TERMINAL: dict[str, str] = {}


def _decodes(data: bytes) -> np.ndarray:
    import matplotlib.image as mpimg

    image = mpimg.imread(io.BytesIO(data), format="png")
    assert image.ndim == 3 and image.shape[0] > 150 and image.shape[1] > 150 and np.ptp(image) > 0
    return image


def test_every_image_of_report_md_exists_and_loads(folder):
    report = (folder / "report.md").read_text(encoding="utf-8")
    images = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", report)
    pngs = sorted(p.name for p in folder.glob("*.png"))
    assert sorted(i for i in images if i.endswith(".png")) == pngs  # each figure shown once, none missing
    for name in images:
        path = folder / name
        assert path.is_file(), name
        if name.endswith(".png"):
            _decodes(path.read_bytes())
    assert "missing)" not in report


def test_every_image_of_report_html_is_embedded_and_decodes(folder):
    page = (folder / "report.html").read_text(encoding="utf-8")
    sources = re.findall(r'<img alt="[^"]*" src="([^"]+)"', page)
    assert len(sources) == page.count("<img") == len(list(folder.glob("*.png")))
    for src in sources:
        assert src.startswith("data:image/png;base64,"), src[:80]
        _decodes(base64.b64decode(src.split(",", 1)[1]))
    assert "(figure " not in page and "missing" not in page


def test_no_report_file_names_a_temporary_folder(folder):
    for name in REPORT_FILES:
        text = (folder / name).read_text(encoding="utf-8")
        assert ".tmp-" not in text and "tmp-" not in text, name


def test_each_caption_is_printed_once(folder):
    report = (folder / "report.md").read_text(encoding="utf-8")
    for caption in re.findall(r"^\*([^*\n].*[^*\n])\*$", report, re.M):
        assert report.count(f"*{caption}*") == 1, caption


def test_the_report_renders_in_a_headless_browser(folder, tmp_path):
    """Chromium loads report.html: every image decodes to a real size (skipped without chromium)."""
    binary = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if binary is None:
        pytest.skip("chromium is not installed (.ci/run installs it with apt-get)")
    page = (folder / "report.html").read_text(encoding="utf-8")
    probe = ('<script>window.addEventListener("load",function(){var r=[];document.querySelectorAll("img")'
             '.forEach(function(i){r.push([i.complete,i.naturalWidth,i.naturalHeight])});var p=document.createElement'
             '("pre");p.id="fosmc-probe";p.textContent=JSON.stringify(r);document.body.appendChild(p);});</script>')
    probed = tmp_path / "probe.html"
    probed.write_text(page.replace("</body>", probe + "</body>"), encoding="utf-8")
    args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=20000", "--dump-dom", probed.as_uri()]
    run = subprocess.run([binary, *args], capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-2000:]
    found = re.search(r'<pre id="fosmc-probe">([^<]*)</pre>', run.stdout)
    assert found, run.stdout[-2000:]
    images = json.loads(found.group(1))
    assert len(images) == len(list(folder.glob("*.png")))
    for complete, width, height in images:
        assert complete and width > 150 and height > 150


# ---------------------------------------------------------------------------- issue 16, section 2, on the same run
@pytest.fixture(scope="module")
def analysis(folder) -> dict:
    return json.loads((folder / "report.json").read_text(encoding="utf-8"))


def test_verdicts_come_from_the_distribution(analysis):
    claims = {c["id"]: c for c in analysis["claims"]}
    for c in claims.values():
        assert c["basis"] == "200 draws" and c["distribution"]["verdict"] == c["verdict"]
        assert "single_run_verdict" in c
    # (c) holds on Table 1's run but in about a quarter of the draws: over the draws it is not "holds"
    c = claims["c"]
    assert c["distribution"]["verdicts"].get("holds", 0.0) < 0.5 and c["verdict"] != "holds"
    # (g): the bound holds without the H∞ term too
    assert claims["g"]["verdict"] == "does not discriminate"
    h = analysis["checks"]["hinf"]
    assert h["proposed_delta0"]["holds"] and h["proposed"]["lhs"] <= h["proposed"]["chi_term"] + \
        h["proposed"]["disturbance_term"]


def test_the_terminal_gives_each_verdict_with_its_basis(folder, analysis):
    text = " ".join(TERMINAL["stdout"].split())  # the console may wrap a long claim
    at = 0
    for claim in analysis["claims"]:  # each verdict, then its basis, in order
        at = text.index(f"[{claim['basis']}]", text.index(f"({claim['id']}) {claim['verdict']} ", at)) + 1
    assert text.count(f"[{analysis['claims'][0]['basis']}]") == len(analysis["claims"]) == 7


def test_the_report_says_what_the_ranking_rests_on(folder, analysis):
    report = (folder / "report.md").read_text(encoding="utf-8")
    summary = report[report.index("## In short"):report.index("## 1. Table 1")]
    p, e = (next(r for r in analysis["table1"] if r["key"] == k) for k in ("proposed", "ntsmc"))
    assert "What the ranking against the existing controller rests on" in summary
    assert f"{p['peak_torque'] / e['peak_torque']:.0f}× the peak torque" in summary
    assert "does not discriminate (not counted as support)" in summary
    effort = analysis["effort"]
    assert effort["matched"] is not None
    matched = next(r for r in effort["rows"] if r["key"] == effort["matched"])
    assert matched["control_energy"] >= effort["target_energy"]
    assert "### 1.1 What the ranking rests on" in report and "The tuner's price for chattering" in report
    ph = analysis["phases"]
    assert set(ph) == {"ntsmc", "proposed_delta0", "proposed"} and ph["proposed"]["t_s"] == 3.0


def test_sections_state_their_numbers_in_report_json(analysis):
    data = {s["provider"]: s["data"] for s in analysis["sections"]}
    physics = data["fosmc.experiments.physics:section"]
    assert all(row["peak_friction_share"] == 1.0 for row in physics["rubber"]["rows"].values() if row["lost_traction"])
    regimes = data["fosmc.experiments.regimes.report:section"]
    share = regimes["notes"]["traction"]["network_rate"]["share"]["shipped"]
    assert max(share) > 0.1  # the traction network is a sizable part of u ...
    section = next(s for s in analysis["sections"] if s["provider"].startswith("fosmc.experiments.regimes.report"))
    assert "a sizable part of u" in section["markdown"]  # ... and the section says so
    assert "well under 1 %" not in section["markdown"]


def test_the_report_md_is_a_function_of_report_json(folder, analysis):
    """report.md holds no number that report.json does not: it renders from the JSON alone."""
    from fosmc.render import render_markdown
    from fosmc.experiments.reproduction.report import build_report

    assert render_markdown(build_report(analysis)) == (folder / "report.md").read_text(encoding="utf-8")
