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
from fosmc.experiments import reproduce as rp
from fosmc.metrics import summary
from fosmc.result import Result

FIGURES = ["figure1", "figure2", "figure3", "figure4", "figure5", "check_derivative"]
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
    names |= {f"{f}.{ext}" for f in FIGURES for ext in ("png", "pdf")}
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
            assert float(csv_rows[key][name]) == row[name], (key, name)
        assert row["paper_l2_y"] == rp.PAPER_TABLE1[key]["l2_y"]
        assert csv_rows[key]["mode"] == "quick"


def test_figures_are_valid_images_and_report_is_self_contained(quick):
    import matplotlib.image as mpimg

    for name in FIGURES:
        image = mpimg.imread(quick / f"{name}.png")
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
        assert np.ptp(image) > 0  # not blank
        assert (quick / f"{name}.pdf").read_bytes().startswith(b"%PDF")
    page = (quick / "report.html").read_text(encoding="utf-8")
    assert page.count("data:image/png;base64,") == len(FIGURES)
    assert 'src="figure' not in page and "<link" not in page and "<script" not in page
    report = (quick / "report.md").read_text(encoding="utf-8")
    for n in range(1, 6):
        assert f"(figure{n}.png)" in report
    assert "QUICK" in report and "QUICK" in (quick / "table1.md").read_text(encoding="utf-8")
    for claim in json.loads((quick / "report.json").read_text(encoding="utf-8"))["claims"]:
        assert claim["verdict"] in ("holds", "partly", "does not hold", "no measurable difference")
        assert f"({claim['id']})" in report


def _numbers(folder: Path) -> dict:
    data = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    checks = dict(data["checks"])
    checks["integrator"] = {k: v for k, v in checks["integrator"].items() if not k.startswith("wall")}
    return {"table1": json.loads((folder / "table1.json").read_text(encoding="utf-8"))["rows"],
            "all": data["table_all"], "measures": data["measures"], "claims": data["claims"], "checks": checks}


def test_second_run_in_one_process_gives_identical_numbers(quick, tmp_path):
    rep = rp.reproduce(tmp_path / "again", quick=True, workers=1)
    assert rep.complete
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


def test_interrupted_run_leaves_the_old_folder_untouched(quick, tmp_path, monkeypatch):
    out = tmp_path / "paper"
    out.mkdir()
    (out / "old.txt").write_text("previous results")
    (out / outdir.MARKER).write_text(outdir._marker_text("reproduce"))  # an earlier fosmc reproduce made it
    monkeypatch.setattr(rp, "run_all", _fake_run_all(quick))
    import fosmc.report

    def interrupted(folder, analysis):
        assert (Path(folder) / "table1.json").is_file()  # the tables were already written ... in the temporary folder
        raise KeyboardInterrupt

    monkeypatch.setattr(fosmc.report, "write_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(out, quick=True, workers=1)
    assert sorted(p.name for p in out.iterdir()) == [outdir.MARKER, "old.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper"]  # no temporary folder left


def test_finished_run_replaces_the_old_folder(quick, tmp_path, monkeypatch):
    out = tmp_path / "paper"
    out.mkdir()
    (out / "old.txt").write_text("previous results")
    (out / outdir.MARKER).write_text(outdir._marker_text("reproduce"))  # an earlier fosmc reproduce made it
    monkeypatch.setattr(rp, "run_all", _fake_run_all(quick))
    rep = rp.reproduce(out, quick=True, workers=1)
    assert rep.complete
    names = {p.name for p in out.iterdir()}
    assert "old.txt" not in names and {"table1.json", "report.html", "report.md"} <= names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper"]
    assert json.loads((out / "table1.json").read_text())["rows"] == json.loads((quick / "table1.json").read_text())["rows"]


def test_failed_runs_give_exit_code_1_and_an_incomplete_report(tmp_path):
    # Every run stops at t = 0: the initial error 0.3 m exceeds a 0.29 m divergence bound.
    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.05, "stop.max_error": [0.29, 3.0]})
    path = tmp_path / "failing.toml"
    path.write_text(scn.to_toml(), encoding="utf-8")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["reproduce", "--scenario", str(path), "--out", str(out), "--workers", "1"])
    assert result.exit_code == 1, result.output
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
    assert rp._verdict([True, True]) == "holds"
    assert rp._verdict([True, False]) == "partly"
    assert rp._verdict([False, False]) == "does not hold"
    assert rp._verdict([True, None]) == "not evaluated"
    assert rp._less(1.0, 2.0) is True and rp._less(2.0, 1.0) is False and rp._less(math.nan, 1.0) is None
    # Within 1 %: indistinguishable, which never supports a claim.
    assert rp._less(1.0, 1.005) == rp.TIE and rp._less(1.005, 1.0) == rp.TIE
    assert rp._verdict([rp.TIE, rp.TIE]) == "no measurable difference"
    assert rp._verdict([True, rp.TIE]) == "partly"
    assert rp._verdict([False, rp.TIE]) == "does not hold"


def test_less_with_infinite_times():
    """A run that never settles (time = inf) is later than one that does, not a tie."""
    inf = math.inf
    assert rp._less(5.0, inf) is True and rp._less(inf, 5.0) is False
    assert rp._less(-inf, inf) is True and rp._less(inf, -inf) is False
    assert rp._less(inf, inf) == rp.TIE and rp._less(-inf, -inf) == rp.TIE  # neither gets there
    assert rp._less(inf, math.nan) is None
    # Claim (d): the proposed controller settles, the existing one never does.
    meas = {"proposed": {"settle_window_s": 2.0, "reach_y": 0.5, "reach_theta": 0.4, "settle_y": 1.0,
                         "settle_theta": 0.8},
            "ntsmc": {"reach_y": 0.9, "reach_theta": 0.9, "settle_y": inf, "settle_theta": inf}}
    derivative = {"scenario_form": "raw GL", "other_form": "initial-corrected (Caputo)", "other_key": None}
    claim = next(c for c in rp._claims({}, meas, {}, derivative) if c["id"] == "d")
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
        return " ".join(rp._explanations({"proposed": prop, "proposed_no_nn": no_nn}, {}, derivative, scn, claims))

    tie = {"l2_y": 0.01234561, "l2_theta": 0.02345671}
    assert rp._less(tie["l2_y"], prop["l2_y"]) == rp.TIE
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
