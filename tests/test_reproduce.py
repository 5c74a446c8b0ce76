"""`fosmc reproduce`: the folder it writes, numbers re-derivable from the saved series,
valid figures, reproducible numbers, atomic publication and failure reporting.

Two full quick reproductions run here (the CLI with 2 workers, the API with 1 worker); the
other tests reuse their output or run a tiny scenario.
"""

import csv
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fosmc import outdir
from fosmc.cli import app
from fosmc.config import apply_overrides, load_scenario
from fosmc.experiments.reproduction import paper_claims as pc
from fosmc.experiments.reproduction import reproduce as rp
from fosmc.experiments.reproduction.paper import csv_name
from fosmc.metrics import summary
from fosmc.result import Result

FIGURES = ["figure1", "figure2", "figure3", "figure4", "figure5", "figure5_zoom", "check_derivative"]
TABLE_KEYS = [k for k, _, _ in rp.TABLE_COLUMNS]


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("repro") / "paper"
    result = CliRunner().invoke(app, ["reproduce", "--quick", "--out", str(out), "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and "(a)" in result.output
    return out


def quick_specs():
    base = apply_overrides(load_scenario("paper"), {"time.final": rp.QUICK_FINAL})
    return base, rp.plan_runs(base, quick=True)


def test_every_file_exists(quick):
    names = {"table1.md", "table1.csv", "table1.json", "report.md", "report.html", "report.json", "scenario.toml"}
    names |= {f"{f}.{ext}" for f in FIGURES for ext in ("png", "pdf")} | {"figure6_path.png"}
    present = {p.name for p in quick.iterdir()}
    assert names <= present, names - present
    _, specs = quick_specs()
    for spec in specs:
        assert (quick / "runs" / f"{spec.key}.npz").is_file() and (quick / "runs" / f"{spec.key}.json").is_file()
    # nothing left behind beside the folder
    assert [p.name for p in quick.parent.iterdir()] == ["paper"]
    assert load_scenario(quick / "scenario.toml").time.final == rp.QUICK_FINAL


def test_table_equals_metrics_recomputed_from_saved_series(quick):
    table = json.loads((quick / "table1.json").read_text(encoding="utf-8"))
    assert table["complete"] is True and table["mode"] == "quick"
    rows = {r["key"]: r for r in table["rows"]}
    assert list(rows) == list(rp.MAIN_CONTROLLERS)
    with open(quick / "table1.csv", newline="", encoding="utf-8") as fh:
        lines = list(csv.DictReader(fh))
    csv_rows = {r["controller"]: r for r in lines if r["controller"]}
    for key, row in rows.items():
        res = Result.load(quick / "runs" / key)
        assert res.all_success
        metrics = summary(res)
        for name in TABLE_KEYS:
            assert row[name] == float(metrics[name][0]), (key, name)
            assert float(csv_rows[key][csv_name(name)]) == row[name], (key, name)
        assert row["paper_l2_y"] == rp.PAPER_TABLE1[key]["l2_y"]
        assert csv_rows[key]["mode"] == "quick"


def test_table1_csv_reads_as_numbers_with_units_in_the_names(quick):
    import pandas as pd

    table = pd.read_csv(quick / "table1.csv")
    numeric = [csv_name(k) for k in TABLE_KEYS] + ["paper_L2_y_m", "paper_L2_theta_rad"]
    assert list(table.columns[2:2 + len(numeric)]) == numeric
    for column in numeric:
        assert table[column].dtype == np.float64, column
    assert table["success"].dtype == bool and table["success"].all()
    assert list(table["controller"]) == list(rp.MAIN_CONTROLLERS)
    rows = {r["key"]: r for r in json.loads((quick / "table1.json").read_text(encoding="utf-8"))["rows"]}
    for _, row in table.iterrows():
        assert row["L2_y_m"] == rows[row["controller"]]["l2_y"]  # full precision, no rounding


def test_figures_are_valid_images_and_report_is_self_contained(quick):
    import matplotlib.image as mpimg

    for name in FIGURES:
        image = mpimg.imread(quick / f"{name}.png")
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
        assert np.ptp(image) > 0  # not blank
        assert (quick / f"{name}.pdf").read_bytes().startswith(b"%PDF")
    page = (quick / "report.html").read_text(encoding="utf-8")
    pngs = {p.stem for p in quick.glob("*.png")}  # Figures 1–5, §4.1 and the report sections' figures
    assert set(FIGURES) <= pngs
    assert page.count("data:image/png;base64,") == len(pngs)  # every one embedded, none linked
    assert 'src="figure' not in page and "<link" not in page and "<script" not in page
    report = (quick / "report.md").read_text(encoding="utf-8")
    for n in range(1, 6):
        assert f"(figure{n}.png)" in report
    assert "QUICK" in report and "QUICK" in (quick / "table1.md").read_text(encoding="utf-8")
    for claim in json.loads((quick / "report.json").read_text(encoding="utf-8"))["claims"]:
        assert claim["verdict"] in ("holds", "partly", "does not hold", "no measurable difference",
                                    "does not discriminate")
        assert claim["basis"] == "one run"  # quick mode: no distribution of runs
        assert f"({claim['id']})" in report


def _numbers(folder: Path) -> dict:
    data = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    checks = dict(data["checks"])
    checks["integrator"] = {k: v for k, v in checks["integrator"].items() if not k.startswith("wall")}
    return {"table1": json.loads((folder / "table1.json").read_text(encoding="utf-8"))["rows"],
            "all": data["table_all"], "measures": data["measures"], "claims": data["claims"], "checks": checks}


def test_second_run_in_one_process_gives_identical_numbers(quick, tmp_path):
    calls = []
    rep = rp.reproduce(tmp_path / "again", quick=True, workers=1, progress=lambda *a: calls.append(a))
    assert rep.complete
    # Progress (with a callback, and in one process instead of two workers) changes no number.
    done = [d for d, _, _ in calls]
    assert done == sorted(done) and calls[0][0] == 0 and calls[-1][0] == calls[-1][1]
    _, specs = quick_specs()
    assert f"simulations {len(specs)}/{len(specs)} runs" in [s for _, _, s in calls]
    stages = list(dict.fromkeys(s.split(":")[0] for _, _, s in calls if not s.startswith("simulations")))
    from fosmc.experiments.reproduction.sections import SECTIONS  # providers run (and report a stage) whenever listed

    assert stages == ["figures", "analysis"] + (["report sections"] if SECTIONS else []) + ["tables and report"]
    if SECTIONS:  # while they run, the stage names the sections still running
        assert any(s.startswith("report sections: ") for _, _, s in calls)
    assert _numbers(tmp_path / "again") == _numbers(quick)
    assert (tmp_path / "again" / "table1.csv").read_text() == (quick / "table1.csv").read_text()


def _fake_run_all(source: Path):
    """A run_all that copies saved runs instead of simulating (for the publication tests)."""

    def fake(specs, base, folder, **kwargs):
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        outcomes = {}
        for spec in specs:
            for ext in ("npz", "json"):
                shutil.copy(source / "runs" / f"{spec.key}.{ext}", folder / f"{spec.key}.{ext}")
            res = Result.load(folder / spec.key)
            outcomes[spec.key] = rp.RunOutcome(spec.key, True, res.message[0], 0.0, str(folder / f"{spec.key}.npz"))
        return outcomes

    return fake


def _earlier_output(tmp_path):
    """A folder an earlier fosmc reproduce wrote (its manifest records old.txt with its checksum)."""
    out = tmp_path / "paper"
    staged = outdir.staging(out, "reproduce")
    (staged / "old.txt").write_text("previous results")
    outdir.publish(staged, out, "reproduce")
    return out


def test_interrupted_run_leaves_the_old_folder_untouched(quick, tmp_path, monkeypatch):
    out = _earlier_output(tmp_path)
    monkeypatch.setattr(rp, "run_all", _fake_run_all(quick))
    import fosmc.experiments.reproduction.report

    def interrupted(folder, analysis):
        assert (Path(folder) / "table1.json").is_file()  # the tables were already written ... in the temporary folder
        raise KeyboardInterrupt

    monkeypatch.setattr(fosmc.experiments.reproduction.report, "write_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(out, quick=True, workers=1)
    assert sorted(p.name for p in out.iterdir()) == [outdir.MARKER, "old.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper"]  # no temporary folder left


def test_finished_run_replaces_the_old_folder(quick, tmp_path, monkeypatch):
    out = _earlier_output(tmp_path)
    monkeypatch.setattr(rp, "run_all", _fake_run_all(quick))
    rep = rp.reproduce(out, quick=True, workers=1)
    assert rep.complete
    names = {p.name for p in out.iterdir()}
    assert "old.txt" not in names and {"table1.json", "report.html", "report.md"} <= names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper"]
    assert json.loads((out / "table1.json").read_text())["rows"] == json.loads((quick / "table1.json").read_text())["rows"]


def test_failed_runs_give_exit_code_1_and_an_incomplete_report(tmp_path):
    # Every run stops at t = 0: the initial error 0.3 m exceeds a 0.29 m divergence bound.
    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.05})
    path = tmp_path / "failing.toml"
    path.write_text(scn.to_toml(), encoding="utf-8")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["reproduce", "--scenario", str(path), "--out", str(out), "--workers", "1",
                                      "--set", "stop.max_error=[0.29, 3.0]"])
    assert result.exit_code == 1, result.output
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert report["set_overrides"] == {"stop.max_error": [0.29, 3.0]}  # the results say what they ran with
    assert "failed" in result.output and "exceeded the bound" in result.output
    # failed rows read "—" on stdout, as in the report, not "nan"
    assert "—" in result.output and not re.search(r"\bnan\b", result.output, re.IGNORECASE)
    table = json.loads((out / "table1.json").read_text(encoding="utf-8"))
    assert table["complete"] is False and not any(r["success"] for r in table["rows"])
    assert all(r["l2_y"] == "NaN" for r in table["rows"])
    assert "INCOMPLETE" in (out / "report.md").read_text(encoding="utf-8")
    assert "INCOMPLETE" in (out / "table1.md").read_text(encoding="utf-8")


def test_bad_scenario_is_exit_code_2(tmp_path):
    result = CliRunner().invoke(app, ["reproduce", "--scenario", "nonexistent", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "neither a file nor a shipped scenario" in result.output
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------- pieces
def _result(error, r0, theta, tau_d, t):
    n = t.shape[0]
    chi = np.zeros((n, 1, 2))
    chi[:, 0, 1] = theta
    r = np.zeros((n, 1, 2))
    r[0, 0] = r0
    return Result(t=t, series={"error": np.broadcast_to(error, (n, 1, 2)).copy(), "chi": chi, "r": r,
                               "tau_d": np.broadcast_to(tau_d, (n, 1, 3)).copy()},
                  success=[True], message=["ok"])


def test_hinf_inequality_against_hand_computation():
    scn = load_scenario("paper")
    c = scn.controller
    t = np.linspace(0.0, 2.0, 2001)
    e, r0, theta = np.array([0.1, -0.2]), np.array([0.5, -1.0]), np.pi / 3
    tau_d = np.array([1.0, 2.0, 0.5])
    out = rp.hinf_inequality(_result(e, r0, theta, tau_d, t), scn)
    P = np.array(c.Q) * np.array(c.A) / 2
    assert out["lhs"] == pytest.approx(2.0 * np.sum(P * e * e), rel=1e-12)
    m = scn.robot.mass * (1 + scn.mismatch.mass)
    inertia = scn.robot.inertia * (1 + scn.mismatch.inertia)
    assert out["r_term"] == pytest.approx(m / np.sin(theta) ** 2 * r0[0] ** 2 + inertia * r0[1] ** 2, rel=1e-12)
    assert out["chi_term"] == pytest.approx(np.sum(np.array(c.Q) * e * e), rel=1e-12)
    g3_squared = (tau_d[0] / np.tan(theta) + tau_d[1]) ** 2 + tau_d[2] ** 2  # ‖Tᵀτ_d‖²
    assert out["disturbance_term"] == pytest.approx(c.attenuation**2 * g3_squared * 2.0, rel=1e-12)
    assert out["rhs"] == pytest.approx(out["r_term"] + out["chi_term"] + out["disturbance_term"], rel=1e-12)
    assert out["holds"] == (out["lhs"] <= out["rhs"])


def test_scenario_comments_are_read_per_key():
    text = '[time]\nstep = 0.001  # h = 1 ms\nfinal = 20.0\n[robot]  # the nominal model\nmass = 10.0\n' \
           'name = "a # b"  # quoted hash\n[[disturbance.terms]]\nkind = "step"  # a bump\n' \
           '[[disturbance.terms]]\nkind = "noise"  # noise\n'
    got = rp.scenario_comments(text)
    assert got["time.step"] == "h = 1 ms" and got["time.final"] == "" and got["robot"] == "the nominal model"
    assert got["robot.name"] == "quoted hash"
    assert got["disturbance.terms.0.kind"] == "a bump" and got["disturbance.terms.1.kind"] == "noise"


def test_verdicts():
    assert pc.verdict([True, True]) == "holds"
    assert pc.verdict([True, False]) == "partly"
    assert pc.verdict([False, False]) == "does not hold"
    assert pc.verdict([True, None]) == "not evaluated"
    assert pc.less(1.0, 2.0) is True and pc.less(2.0, 1.0) is False and pc.less(math.nan, 1.0) is None
    # Within 1 %: indistinguishable, which never supports a claim.
    assert pc.less(1.0, 1.005) == rp.TIE and pc.less(1.005, 1.0) == rp.TIE
    assert pc.verdict([rp.TIE, rp.TIE]) == "no measurable difference"
    assert pc.verdict([True, rp.TIE]) == "partly"
    assert pc.verdict([False, rp.TIE]) == "does not hold"


def test_less_with_infinite_times():
    """A run that never settles (time = inf) is later than one that does, not a tie."""
    inf = math.inf
    assert pc.less(5.0, inf) is True and pc.less(inf, 5.0) is False
    assert pc.less(-inf, inf) is True and pc.less(inf, -inf) is False
    assert pc.less(inf, inf) == rp.TIE and pc.less(-inf, -inf) == rp.TIE  # neither gets there
    assert pc.less(inf, math.nan) is None
    # Claim (d): the proposed controller settles, the existing one never does.
    meas = {"proposed": {"settle_window_s": 2.0, "reach_y": 0.5, "reach_theta": 0.4, "settle_y": 1.0,
                         "settle_theta": 0.8},
            "ntsmc": {"reach_y": 0.9, "reach_theta": 0.9, "settle_y": inf, "settle_theta": inf}}
    derivative = {"scenario_form": "raw GL", "other_form": "initial-corrected (Caputo)", "other_key": None}
    claim = next(c for c in pc.evaluate_claims({}, meas, {}, derivative) if c["id"] == "d")
    assert claim["verdict"] == "holds"
    assert not any("indistinguishable" in line for line in claim["evidence"])
    assert sum("∞ (never) s — sooner" in line for line in claim["evidence"]) == 2


def test_explanations_do_not_read_a_tie_as_lower():
    """An ablation equal to the proposed controller (to 6 digits) is not "lower in both channels"."""
    prop = {"l2_y": 0.0123456, "l2_theta": 0.0234567}
    derivative = {"scenario_form": "raw GL", "other_form": "initial-corrected (Caputo)", "other_key": None}
    claims = [{"id": "d", "verdict": "does not hold"}]
    scn = load_scenario("paper")

    def notes(no_nn):
        return " ".join(pc.explanations({"proposed": prop, "proposed_no_nn": no_nn}, {}, derivative, scn, claims))

    tie = {"l2_y": 0.01234561, "l2_theta": 0.02345671}
    assert pc.less(tie["l2_y"], prop["l2_y"]) == rp.TIE
    assert "without the network has a lower L²" not in notes(tie)
    assert "without the network has a lower L²" in notes({"l2_y": 0.006, "l2_theta": 0.01})
    assert "without the network has a lower L²" not in notes({"l2_y": 0.006, "l2_theta": 0.0234567})


def test_plan_covers_the_checks():
    base = load_scenario("paper")
    full = {s.key: s for s in rp.plan_runs(base)}
    assert set(rp.MAIN_CONTROLLERS) <= set(full)
    assert {"proposed_integer", "proposed_no_nn", "proposed_rk45"} <= set(full)
    other = "caputo" if base.controller.derivative.initial == "none" else "none"
    assert any(s.overrides.get("controller.derivative.initial") == other for s in full.values())
    for c in rp.MAIN_CONTROLLERS:
        assert full[f"{c}_half_step"].scenario(base).time.step == base.time.step / 2
    assert full["proposed_rk45"].scenario(base).time.integrator == "rk45"
    _, quick = quick_specs()
    assert len(quick) < len(full)


# ---------------------------------------------------------------------------- the report in a browser
def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def _chromium_args(profile: Path) -> list[str]:
    return ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            f"--user-data-dir={profile}"]


def test_report_renders_in_a_headless_browser(quick, tmp_path):
    """Chromium loads report.html: Table 1 is on the page and every image decodes to a real size."""
    import subprocess

    binary = _chromium()
    if binary is None:
        pytest.skip("chromium is not installed (.ci/run installs it with apt-get)")
    page = (quick / "report.html").read_text(encoding="utf-8")
    # A copy of the page with a probe that lists every <img> once the page has loaded.
    probe = ('<script>window.addEventListener("load",function(){var r=[];document.querySelectorAll("img")'
             '.forEach(function(i){r.push([i.complete,i.naturalWidth,i.naturalHeight])});var p=document.createElement'
             '("pre");p.id="fosmc-probe";p.textContent=JSON.stringify(r);document.body.appendChild(p);});</script>')
    probed = tmp_path / "probe.html"
    probed.write_text(page.replace("</body>", probe + "</body>"), encoding="utf-8")
    run = subprocess.run([binary, *_chromium_args(tmp_path / "profile"), "--virtual-time-budget=10000", "--dump-dom",
                          probed.as_uri()], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = run.stdout
    found = re.search(r'<pre id="fosmc-probe">([^<]*)</pre>', dom)
    assert found, dom[-2000:]
    images = json.loads(found.group(1))
    assert len(images) == page.count("<img") == len(list(quick.glob("*.png")))  # paper figures + sections' figures
    for complete, width, height in images:
        assert complete and width > 200 and height > 200
    # Results first: Table 1's heading and rows come before the appendix, which is collapsible.
    assert "1. Table 1, beside the paper" in dom and "Existing controller (NTSMC)" in dom
    assert dom.index("1. Table 1, beside the paper") < dom.index("<details>") < dom.index("Choices where the paper")
    shot = tmp_path / "shot.png"
    run = subprocess.run([binary, *_chromium_args(tmp_path / "profile2"), "--window-size=1100,1800",
                          "--hide-scrollbars", f"--screenshot={shot}", (quick / "report.html").as_uri()],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    import matplotlib.image as mpimg

    image = mpimg.imread(shot)
    assert image.shape[:2] == (1800, 1100) and np.ptp(image) > 0


def test_report_puts_results_first_and_settings_in_an_appendix(quick):
    report = (quick / "report.md").read_text(encoding="utf-8")
    order = ["## In short", "## 1. Table 1", "## 2. Figures 1–5", "## 3. The paper's claims", "## 4. Further checks",
             "## 5. Timing", "## 6. Files", "## Appendix", "### Choices where the paper is silent"]
    positions = [report.index(h) for h in order]
    assert positions == sorted(positions)
    assert "[animation.gif](animation.gif)" in report and (quick / "animation.gif").is_file()


def test_section_providers_add_to_the_report(quick, tmp_path, monkeypatch):
    """A provider's Markdown and figure reach both reports; one that raises marks the report incomplete."""
    import matplotlib.pyplot as plt

    monkeypatch.setattr(rp, "run_all", _fake_run_all(quick))
    seen = {}

    def extra(context):
        seen["quick"], seen["l2"] = context.quick, context.analysis["table1"][0]["l2_y"]
        fig, ax = plt.subplots(figsize=(4, 3))
        ax.plot(context.load("proposed").t, context.load("proposed")["error"][:, 0, 0])
        fig.savefig(context.folder / "extra.png")
        plt.close(fig)
        return ("## Extra physics\n\nA paragraph with **bold**.\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
                "- one\n- two\n", [context.folder / "extra.png"])

    def broken(context):
        raise RuntimeError("no MuJoCo here")

    rep = rp.reproduce(tmp_path / "out", quick=True, workers=1, sections=[extra], animation=False)
    assert rep.complete and seen["quick"] is True
    md = (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
    assert "## Extra physics" in md and "| 1 | 2 |" in md and "(extra.png)" in md
    assert md.index("## Extra physics") < md.index("## 5. Timing")
    page = (tmp_path / "out" / "report.html").read_text(encoding="utf-8")
    assert "<h2>Extra physics</h2>" in page and "<strong>bold</strong>" in page
    assert page.count("data:image/png;base64,") == len(FIGURES) + 2  # + Figure 6 (the path)
    rep = rp.reproduce(tmp_path / "out2", quick=True, workers=1, sections=[broken], animation=False)
    assert not rep.complete
    md = (tmp_path / "out2" / "report.md").read_text(encoding="utf-8")
    assert "INCOMPLETE" in md and "no MuJoCo here" in md


def test_parse_markdown_reads_the_section_subset():
    from fosmc.render import parse_markdown, render_markdown

    text = "## Title\n\nline one\nline two\n\n- a\n- b\n  more\n\n| x | y |\n|---|---:|\n| 1 | 2 |\n\n> note\n\n![cap](f.png)\n"
    blocks = parse_markdown(text)
    assert [b.kind for b in blocks] == ["h", "p", "ul", "table", "note", "figure"]
    assert blocks[1].text == "line one line two" and blocks[2].items == ["a", "b more"]
    assert blocks[3].headers == ["x", "y"] and blocks[3].rows == [["1", "2"]] and blocks[5].src == "f.png"
    assert parse_markdown(render_markdown(blocks))[0].text == "Title"


def test_no_import_circles_between_the_reproduction_modules():
    """report, the reproduction's pieces and the study's summary import in one direction only."""
    import ast
    import importlib.util

    def imports(module: str) -> set[str]:
        path = Path(importlib.util.find_spec(module).origin)
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("fosmc"):
                found.add(node.module)
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.startswith("fosmc")}
        return found

    assert not {"fosmc.experiments.reproduction.reproduce", "fosmc.experiments.reproduction.analysis"} & imports("fosmc.experiments.reproduction.report")
    for piece in ("paper", "runplan", "analysis", "paper_claims", "scenario_text", "sections"):
        assert "fosmc.experiments.reproduction.reproduce" not in imports(f"fosmc.experiments.reproduction.{piece}"), piece
        assert "fosmc.experiments.reproduction.report" not in imports(f"fosmc.experiments.reproduction.{piece}"), piece
    assert "fosmc.experiments.engine.study" not in imports("fosmc.experiments.engine.summary")
