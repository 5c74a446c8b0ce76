"""The reproduction's report: Table 1, the figures, the claims, the effort and the appendix, as blocks.

The report is built once as a list of blocks (:mod:`fosmc.render`) from the analysis dict of
:func:`fosmc.experiments.reproduction.analysis.analyse`, then rendered twice: to ``report.md`` (figures
linked) and to ``report.html`` (figures embedded). The results come first — the verdicts in
short, Table 1, the figures, the claims — and what was run, with every setting and its
reason, is an appendix (a ``<details>`` element in the HTML). Extra sections from other
modules (:mod:`fosmc.experiments.reproduction.sections`) arrive as Markdown and are parsed into blocks.
Table 1 is also written as Markdown and CSV.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Sequence

from fosmc._json import jsonable as _jsonable
from fosmc.experiments.reproduction.paper import TABLE_COLUMNS, csv_name
from fosmc.plots import SHORT_NAMES
from fosmc.render import (DETAILS, FIG, NOTE, UL, Block, H, P, T, num, parse_markdown, pct, render_html,
                          render_markdown, secs)
from fosmc.result import atomic_write_text

__all__ = ["build_report", "table1_markdown", "table1_csv", "write_report", "section_blocks", "ranking_basis"]

DOCS = "docs/reproduction.md"
PAPER = ("N. Kumar, K. S. Chaudhary, \"Position tracking control of nonholonomic mobile robots via H∞-based "
         "adaptive fractional-order sliding mode controller\", Mathematical Modelling and Control 5(1):121–130, "
         "2025, [doi:10.3934/mmc.2025009](https://doi.org/10.3934/mmc.2025009)")

def _banner(analysis: dict) -> list[str]:
    lines = []
    s = analysis["scenario"]
    if analysis["mode"] == "quick":
        lines.append(f"QUICK MODE: a {s['final_s']:g} s horizon with fewer checks (a smoke test, not the "
                     f"reproduction; run `fosmc reproduce` without `--quick` for the full horizon).")
    if not analysis["complete"]:
        failed = "; ".join(f"`{f['key']}`: {f['message']}" for f in analysis["failed"])
        lines.append(f"INCOMPLETE: {len(analysis['failed'])} run(s) failed — {failed}. Their rows show —.")
    return lines


def table1_markdown(analysis: dict) -> str:
    """``table1.md``: our Table 1 beside the paper's, plus peak torque, energy and chattering."""
    s = analysis["scenario"]
    out = [f"# Table 1. L²-norm for position tracking errors{' (QUICK)' if analysis['mode'] == 'quick' else ''}", ""]
    out += [f"> {line}" for line in _banner(analysis)]
    if _banner(analysis):
        out.append("")
    out.append(f"Scenario `{s['name']}`, horizon {s['final_s']:g} s, h = {s['step_s'] * 1e3:g} ms, "
               f"{s['integrator'].upper()}, D^(α+1) {s['derivative_form']} (α = {s['alpha']:g}), torque limit "
               f"{num(s['torque_limit'])} N·m. L² is eq. (5.1), an RMS over the horizon.")
    out.append("")
    headers = ["Controller", "L²[χ̄₁] (m)", "paper (m)", "L²[χ̄₂] (rad)", "paper (rad)"]
    headers += [f"{label} ({unit})" for key, label, unit in TABLE_COLUMNS[2:]] + ["status"]
    rows = []
    for r in analysis["table1"]:
        rows.append([r["label"], num(r["l2_y"]), num(r["paper_l2_y"]), num(r["l2_theta"]), num(r["paper_l2_theta"])]
                    + [num(r[key]) for key, _, _ in TABLE_COLUMNS[2:]]
                    + ["ok" if r["success"] else f"FAILED: {r['message']}"])
    out.append(render_markdown([T(headers, rows)]).strip())
    out.append("")
    return "\n".join(out)


def table1_csv(analysis: dict) -> str:
    """``table1.csv``: one row per controller, every number at full precision (``repr`` of the float).

    One header row and no units row, so every numeric column reads as numbers (pandas:
    float64); the unit is in the column's name (``L2_y_m``, ``peak_torque_Nm``; ``N2m2s`` is
    N²·m²·s). Columns: ``controller``, ``label``, the Table 1 metrics
    (:data:`fosmc.experiments.reproduction.paper.TABLE_COLUMNS`), the paper's two values, ``success``
    (true/false), ``mode`` (quick/full), ``message``. A failed run's numbers are empty
    (NaN when read).
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    keys = [k for k, _, _ in TABLE_COLUMNS] + ["paper_l2_y", "paper_l2_theta"]
    writer.writerow(["controller", "label", *[csv_name(k) for k in keys], "success", "mode", "message"])

    def cell(x) -> str:
        x = float("nan") if x in (None, "NaN") else float(x)
        return "" if math.isnan(x) else repr(x)

    for r in analysis["table1"]:
        writer.writerow([r["key"], r["label"], *[cell(r[k]) for k in keys], str(bool(r["success"])).lower(),
                         analysis["mode"], r["message"]])
    return buffer.getvalue()


# ============================================================================ the report
def _verdict_text(v: str) -> str:
    return {"holds": "**holds**", "does not hold": "**does not hold**", "partly": "**partly holds**",
            "no measurable difference": "**no measurable difference** (not supported)",
            "does not discriminate": "**does not discriminate** (holds without the H∞ term too; not support)",
            "not evaluated": "**not evaluated** (a run failed)"}.get(v, v)


def _plain_verdict(v: str) -> str:
    return {"partly": "partly holds"}.get(v, v)


def _basis(c: dict) -> str:
    """Where a claim's verdict comes from, and the single run as one draw of it."""
    dist = c.get("distribution")
    if not dist:
        return " (one run per controller)"
    mix = ", ".join(f"{_plain_verdict(v)} {100 * f:.0f} %" for v, f in sorted(dist["verdicts"].items(),
                                                                             key=lambda kv: -kv[1]))
    return (f" over {c['basis']} (per draw: {mix}; Table 1's run, one draw: "
            f"{_plain_verdict(c.get('single_run_verdict', c['verdict']))})")


_OUTCOME = {True: "the paper's way", False: "against the paper",
            "tie": "a tie (the interval does not lie wholly beyond 0.99 or 1.01)", None: "not evaluated"}
_BOUND = {True: "holds", False: "violated", "tie": "undecided (the interval straddles 1)", None: "not evaluated"}


def _draws_line(r: dict) -> str:
    """One comparison over the draws, as the report states it."""
    bound = str(r.get("measure", "")).startswith("hinf")
    return (f"{r['label']}: {num(r['median'])} [{num(r['lo'])}, {num(r['hi'])}], "
            + (f"holds in {pct(r['paper_way'])} of {r['evaluated']} draws — {_BOUND.get(r['outcome'], r['outcome'])}"
               if bound else f"the paper's way in {pct(r['paper_way'])} of {r['evaluated']} draws — "
               f"{_OUTCOME.get(r['outcome'], r['outcome'])}"))


def _ratio(a: float, b: float) -> float:
    a, b = float(a), float(b)
    return a / b if b and not (math.isnan(a) or math.isnan(b)) else float("nan")


def _times(q: float) -> str:
    """A ratio as "14×" (2 significant digits, whole numbers from 10 on)."""
    if math.isnan(q):
        return "n/a"
    return f"{q:.0f}×" if q >= 10 else f"{q:.2g}×"


def ranking_basis(analysis: dict) -> str | None:
    """What the ranking of the proposed controller over the existing one rests on, in two or three sentences.

    From Table 1's effort columns, the transient and steady-state measures (``analysis["phases"]``)
    and the matched-effort probe (``analysis["effort"]``); None when a run is missing.
    """
    rows = {r["key"]: r for r in analysis["table1"]}
    e, p = rows.get("ntsmc"), rows.get("proposed")
    ph = analysis.get("phases") or {}
    pe, pp = ph.get("ntsmc"), ph.get("proposed")
    if not (e and p and pe and pp) or _isnan(e["l2_y"]) or _isnan(p["l2_y"]):
        return None
    lower = [p[f"l2_{c}"] < e[f"l2_{c}"] for c in ("y", "theta")]
    word = "lower" if all(lower) else ("higher" if not any(lower) else "lower in one channel")
    t_s = pp["t_s"]
    steady = [_ratio(pp[f"rms_steady_{c}"], pe[f"rms_steady_{c}"]) for c in ("y", "theta")]
    if all(q > 1 for q in steady):
        after = (f"after {t_s:g} s NTSMC's error RMS is {_times(steady[0])} / {_times(steady[1])} smaller (χ̄₁ "
                 f"{num(pe['rms_steady_y'], 2)} vs {num(pp['rms_steady_y'], 2)} m; χ̄₂ {num(pe['rms_steady_theta'], 2)} "
                 f"vs {num(pp['rms_steady_theta'], 2)} rad)")
    else:
        after = (f"after {t_s:g} s the proposed controller's error RMS is {num(pp['rms_steady_y'], 2)} m / "
                 f"{num(pp['rms_steady_theta'], 2)} rad against NTSMC's {num(pe['rms_steady_y'], 2)} / "
                 f"{num(pe['rms_steady_theta'], 2)}")
    text = (f"**What the ranking against the existing controller rests on.** The proposed controller's L² is {word} "
            f"({num(p['l2_y'], 3)} vs {num(e['l2_y'], 3)} m, {num(p['l2_theta'], 3)} vs {num(e['l2_theta'], 3)} rad) "
            f"with {_times(_ratio(p['peak_torque'], e['peak_torque']))} the peak torque "
            f"({num(p['peak_torque'], 3)} vs {num(e['peak_torque'], 2)} N·m) and "
            f"{_times(_ratio(p['control_energy'], e['control_energy']))} the control energy ∫‖τ‖² dt "
            f"({num(p['control_energy'], 3)} vs {num(e['control_energy'], 3)} N²·m²·s) of NTSMC. The L² is decided "
            f"in the transient: the first second holds {_share(pp['first_second_share_y'])} of the proposed "
            f"controller's ∫χ̄₁² dt and {_share(pe['first_second_share_y'])} of NTSMC's; {after}.")
    eff = analysis.get("effort") or {}
    matched = eff.get("matched")
    if matched:
        m = next(r for r in eff["rows"] if r["key"] == matched)
        verdict = ("still lower: the ranking survives matched effort" if eff.get("ranking_survives") else
                   "no longer lower in both channels: the ranking does not survive matched effort")
        text += (f" At matched effort — NTSMC's gains K and β × {m['scale']:g}, {num(m['control_energy'], 3)} "
                 f"N²·m²·s against the proposed controller's {num(eff['target_energy'], 3)} — NTSMC's L² is "
                 f"{num(m['l2_y'], 3)} m / {num(m['l2_theta'], 3)} rad and the proposed controller's {verdict} "
                 f"(NTSMC then varies its torque {_times(_ratio(m['tv_total'], p['chattering_right'] + p['chattering_left']))}"
                 " as much).")
    return text


def build_report(analysis: dict) -> list[Block]:
    """The report's blocks (see the module docstring)."""
    from fosmc.plots import FIGURE_CAPTIONS

    s = analysis["scenario"]
    quick = analysis["mode"] == "quick"
    b: list[Block] = [H(1, analysis["title"] + (" — QUICK" if quick else ""))]
    b += [NOTE(line) for line in _banner(analysis)]
    b.append(P(f"This report sets the results of `fosmc` {analysis['fosmc_version']} beside {PAPER}. The paper "
               "leaves its robot parameters, trajectory, gains, α, network settings, initial conditions and "
               "disturbance unstated (\"taken from [24]\"); every choice made here is listed in the appendix, with its reason, "
               f"and explained in `{DOCS}`. The paper's ordering of the controllers is a claim to test, not a "
               "result to arrange: all controllers face the same scenario and torque limit, and their gains come "
               "from one documented procedure."))

    # ------------------------------------------------------------------ in short
    claims = analysis["claims"]
    counts = {v: sum(c["verdict"] == v for c in claims)
              for v in ("holds", "partly", "does not hold", "no measurable difference", "does not discriminate",
                        "not evaluated")}
    verb = lambda n, one, many: f"{n} {one if n == 1 else many}"  # noqa: E731
    parts = [verb(counts["holds"], "holds", "hold"), verb(counts["partly"], "holds partly", "hold partly"),
             verb(counts["does not hold"], "does not", "do not")]
    if counts["no measurable difference"]:
        parts.append(verb(counts["no measurable difference"], "shows", "show") + " no measurable difference")
    if counts["does not discriminate"]:
        parts.append(verb(counts["does not discriminate"], "does", "do") + " not discriminate (not counted as "
                     "support)")
    over = next((c["basis"] for c in claims if c.get("distribution")), None)
    basis = (f" with verdicts over {over} of the scenario's `[uncertainty]` table (each comparison by the 95 % "
             "interval of its median paired ratio; Table 1's run is one of the draws)" if over else
             " on one run per controller")
    summary = f"Of the paper's {len(claims)} claims tested here{basis}, " + ", ".join(parts[:-1]) + " and " + parts[-1]
    summary += f" ({counts['not evaluated']} could not be evaluated)." if counts["not evaluated"] else "."
    b.append(H(2, "In short"))
    b.append(P(summary + " Table 1 is in §1, the figures in §2, the evidence for each claim in §3; what was run, "
               "with every setting and its reason, is in the appendix."))
    b.append(UL([f"({c['id']}) {c['claim']} — {_verdict_text(c['verdict'])}{_basis(c)}" for c in claims]))
    rests = ranking_basis(analysis)
    if rests:
        b.append(P(rests))

    # ------------------------------------------------------------------ 1. what was run
    appendix_start = len(b)
    b.append(UL([
        f"Scenario `{s['name']}`" + (f" ({s['source']})" if s["source"] != s["name"] else "") + f": {s['description']}",
        f"Horizon T = {s['final_s']:g} s, control period h = {s['step_s'] * 1e3:g} ms, plant integrator "
        f"{s['integrator'].upper()} per control period (zero-order hold), seed {s['seed']}.",
        f"Fractional order α = {s['alpha']:g}; D^(α+1) by Grünwald–Letnikov (`{s['derivative_method']}` memory), "
        f"initial form **{s['derivative_form']}** for Table 1 and Figures 1–5 (the other form is a check in §4.1).",
        f"Torque limit {num(s['torque_limit'])} N·m per wheel, the same for every controller.",
        "Series and metrics of every run are saved under `runs/` (`.npz` + `.json`, "
        "`fosmc.result.Result.load`); every number below is recomputed from them.",
    ]))
    tm = analysis.get("timing", {})
    b.append(P(f"The runs, each a separate deterministic simulation, spread over {tm.get('workers', '?')} worker "
               "process(es) (the numbers do not depend on how many):"))
    b.append(T(["run", "controller", "purpose", "T (s)", "h (ms)", "integrator", "D^(α+1)", "status"],
               [[f"`{r['key']}`", r["controller"], r["group"], f"{r['final_s']:g}", f"{r['step_s'] * 1e3:g}",
                 r["integrator"].upper(), r["derivative"], "ok" if r["success"] else f"FAILED: {r['message']}"]
                for r in analysis["runs"]]))
    if analysis["choices"]:
        b.append(H(3, "Choices where the paper is silent"))
        b.append(P(f"Every value of the scenario file, with the one-line reason given there (— where the file "
                   f"gives none on that line; the section's reason then applies); `{DOCS}` explains them."))
        b.append(T(["setting", "value", "reason"],
                   [[f"`{c['path']}`", c["value"], c["reason"] or "—"] for c in analysis["choices"]]))
        notes = analysis.get("scenario_notes") or []
        if notes:
            b.append(P("Notes in the scenario file:"))
            b.append(UL([(f"before `[{n['section']}]`: " if n["section"] else "") + n["text"] for n in notes]))

    appendix = b[appendix_start:]
    del b[appendix_start:]

    # ------------------------------------------------------------------ 2. Table 1
    b.append(H(2, "1. Table 1, beside the paper"))
    headers = ["Controller", "L²[χ̄₁] ours (m)", "L²[χ̄₁] paper (m)", "L²[χ̄₂] ours (rad)", "L²[χ̄₂] paper (rad)"]
    headers += [f"{label} ({unit})" for key, label, unit in TABLE_COLUMNS[2:]]
    b.append(T(headers, [[r["label"], num(r["l2_y"]), num(r["paper_l2_y"]), num(r["l2_theta"]),
                          num(r["paper_l2_theta"])] + [num(r[k]) for k, _, _ in TABLE_COLUMNS[2:]]
                         for r in analysis["table1"]]))
    order_ours = _ordering(analysis["table1"], "l2_y"), _ordering(analysis["table1"], "l2_theta")
    order_paper = _ordering(analysis["table1"], "paper_l2_y"), _ordering(analysis["table1"], "paper_l2_theta")
    b.append(P(f"L² is eq. (5.1), the RMS of each error channel over [0, T]. Ranking by L²[χ̄₁]: ours "
               f"{order_ours[0]}; the paper's {order_paper[0]}. By L²[χ̄₂]: ours {order_ours[1]}; the paper's "
               f"{order_paper[1]}. Peak |τ| is the largest applied wheel torque, ∫‖τ‖² dt the control energy, "
               "TV the total variation Σ|τ_(n+1) − τ_n| of each wheel torque (a chattering index; it depends on h, "
               "so compare runs on the same grid only). The absolute values cannot be expected to match the "
               "paper's digits, since its scenario is not given; the ordering and the claims are what can be "
               "tested."))
    b += _effort_blocks(analysis)

    # ------------------------------------------------------------------ 3. figures
    b.append(H(2, "2. Figures 1–5"))
    b.append(P("Existing controller (NTSMC) dashed blue, proposed with Δ = 0 dash-dotted orange with markers, "
               "proposed solid green — each controller has its colour in every figure of this report; the desired "
               "signals in grey. Captions are the paper's. With the shipped gains "
               "the Δ = 0 curve lies almost on the proposed one: Figures 1 and 2 therefore carry a panel of their "
               "difference (Δ = 0 minus proposed); Figures 1–4 show the first 3 s, where the transient is, beside "
               "the rest of the run. Figure 5 shows, for each controller, the raw wheel torques over the first 3 s "
               "and the moving RMS of the whole run on a log scale (a chattering torque is a solid block when drawn "
               "raw; its RMS reads the amplitude), each column with one y-scale for all controllers; Figure 5b a "
               "100 ms window with every sample marked. The robot's path in the plane is Figure 6."))
    figures = analysis.get("figures", {})
    for n in range(1, 6):
        if str(n) in figures:
            b.append(FIG(f"figure{n}.png", f"Figure {n}. {FIGURE_CAPTIONS[n]}"))
        else:
            b.append(P(f"Figure {n} was not drawn: no main run completed."))
        if n == 5 and "figure5_zoom.png" in figures.get("5", []):
            b.append(FIG("figure5_zoom.png", "Figure 5b. The wheel torques in a 100 ms window of the steady state, "
                         "every sample marked (one y-scale for the three controllers)."))
    if "path" in figures:
        b.append(FIG(figures["path"][0], "Figure 6. The robot's path in the plane (x, y) against the reference "
                     "path, each controller in its colour, with the start marked; the right panel magnifies the "
                     "first second."))
    if "animation" in figures:
        name = figures["animation"][0]
        b.append(P(f"**Animation:** [{name}]({name}) — the proposed controller's robot seen from above at true scale "
                   "(chassis, wheels, heading), its desired pose as a dotted ghost and the reference path dashed "
                   "(`fosmc animate runs/proposed` makes it for any saved run with the pose recorded)."))

    # ------------------------------------------------------------------ 4. claims
    b.append(H(2, "3. The paper's claims, one by one"))
    over = next((c["basis"] for c in analysis["claims"] if c.get("distribution")), None)
    b.append(P("Each claim is turned into a measurable check, stated before the numbers. A verdict is **holds** "
               "when every comparison goes the paper's way, **partly holds** when some do, **does not hold** "
               "when none does. Two numbers within 1 % of each other are *indistinguishable*: such a comparison "
               "does not support the claim, and a claim resting only on such comparisons shows **no measurable "
               "difference**. The bound (3.9) of claim (g) **does not discriminate** when the controller without "
               "the H∞ term meets it too; it is then not counted as support."
               + (f" Where a distribution exists the verdict comes from it: over {over} (the section \"Where the "
                  "paper's pieces matter\") a comparison goes the paper's way when the 95 % bootstrap interval of "
                  "its median paired ratio lies below 0.99, against it when the interval lies above 1.01, and is a "
                  "tie otherwise; Table 1's run is one draw, and its verdict is shown beside." if over else
                  " The verdicts rest on one run per controller (no distribution of runs in this report).")))
    b.append(T(["", "claim", "where", "verdict", "Table 1's run (one draw)"],
               [[f"({c['id']})", c["claim"], c["source"], _verdict_text(c["verdict"]) + (f" over {c['basis']}"
                 if c.get("distribution") else ""), _plain_verdict(c.get("single_run_verdict", c["verdict"]))]
                for c in analysis["claims"]]))
    for c in analysis["claims"]:
        b.append(H(3, f"({c['id']}) {c['claim']}"))
        b.append(P(f"Verdict: {_verdict_text(c['verdict'])}{_basis(c)}. Source: {c['source']}. Measure: "
                   f"{c['measure']}"))
        if c.get("distribution"):
            b.append(P(f"Over {c['basis']} (median paired ratio [95 % interval], the paper says < 1):"))
            b.append(UL([_draws_line(r) for r in c["distribution"]["comparisons"]]))
            b.append(P(f"On Table 1's run (one draw): {_verdict_text(c.get('single_run_verdict', c['verdict']))}."))
        b.append(UL(c["evidence"]))
    if analysis["explanations"]:
        b.append(H(3, "What may explain the claims that do not hold here"))
        b.append(UL(analysis["explanations"]))

    # ------------------------------------------------------------------ 5. checks
    ck = analysis["checks"]
    b.append(H(2, "4. Further checks"))
    d = ck["derivative"]
    b.append(H(3, "4.1 Raw Grünwald–Letnikov versus the initial-corrected (Caputo) derivative"))
    b.append(P(f"With χ̄(0) ≠ 0 the raw GL sum of order γ = α + 1 carries χ̄(0)·t^(−γ)/Γ(1−γ), which on the "
               f"grid puts a term of order h^(−γ)·χ̄(0) into r at the first samples. The initial-corrected form "
               f"applies GL to χ̄ − χ̄(0) − t·χ̄̇(0) (the Caputo derivative) and has no such term. The scenario uses "
               f"**{d['scenario_form']}**; the proposed controller was also run with the {d['other_form']} form."))
    b.append(T(["proposed, D^(α+1)", "L²[χ̄₁] (m)", "L²[χ̄₂] (rad)", "peak |τ| applied (N·m)",
                "peak |τ| commanded (N·m)", "samples saturated", "‖r(0)‖", "∫‖τ‖² dt", "H∞ (3.9) left/right"],
               [[row["form"], num(row["l2_y"]), num(row["l2_theta"]), num(row["peak_torque"]),
                 num(row["peak_command"]), pct(row["saturated"]), num(row["r0"]), num(row["control_energy"]),
                 num(row["hinf_ratio"])] for row in d["rows"]]))
    if "0" in figures:
        b.append(FIG("check_derivative.png", "The proposed controller with each derivative form over the first "
                     "half second: largest commanded wheel torque (log scale) and the errors."))

    b.append(H(3, "4.2 Ablations"))
    b.append(P("Same gains, one piece removed (the paper reports only Δ = 0): the integer-order surface r = χ̄̇ + Aχ̄ "
               "(no D^(α+1)), and Ĥ ≡ 0 (no RBF network)." + (" Quick mode runs no further ablations." if quick else "")))
    b.append(T(["controller", "L²[χ̄₁] (m)", "L²[χ̄₂] (rad)", "peak |τ| (N·m)", "∫‖τ‖² dt", "TV[τ_R]", "TV[τ_L]"],
               [[a["label"], num(a["l2_y"]), num(a["l2_theta"]), num(a["peak_torque"]), num(a["control_energy"]),
                 num(a["chattering_right"]), num(a["chattering_left"])] for a in ck["ablations"]]))

    b.append(H(3, "4.3 Time step: h against h/2"))
    tol = ck["step_tolerance"]
    passes = [t["passes"] for t in ck["timestep"]]
    b.append(P(f"Each controller run again with the control period halved (the GL derivative, the controller and "
               f"the plant all on the finer grid). The check passes when both L² values agree within "
               f"{100 * tol:g} %." + (" Quick mode checks the proposed controller only." if quick else "")))
    b.append(T(["controller", "L²[χ̄₁] h", "L²[χ̄₁] h/2", "rel. diff.", "L²[χ̄₂] h", "L²[χ̄₂] h/2", "rel. diff.",
                f"within {100 * tol:g} %"],
               [[t["label"], num(t["l2_y_h"]), num(t["l2_y_h2"]), pct(t["rel_y"]), num(t["l2_theta_h"]),
                 num(t["l2_theta_h2"]), pct(t["rel_theta"]),
                 "yes" if t["passes"] else ("no" if t["passes"] is False else "—")] for t in ck["timestep"]]))
    if any(p is False for p in passes):
        b.append(P("Where the check fails, the result depends on the grid: a sampled-data sign(r) switching law "
                   "chatters with an amplitude set by h, and with the raw GL derivative the first-sample term "
                   "scales as h^(−α−1), so the start-up torque changes with h."))

    integ = ck["integrator"]
    if integ:
        b.append(H(3, "4.4 RK4 against RK45"))
        horizon = ("the whole horizon" if integ["full_horizon"] else
                   f"the first {integ['horizon_s']:g} s only (RK45 on the whole horizon would not fit the time budget; "
                   "an RK4 run on the same short horizon is the reference)")
        b.append(P(f"The proposed controller with the plant advanced by fixed-step RK4 and by scipy's RK45 "
                   f"(Dormand–Prince, the paper's ODE45; rtol = {integ['rtol']:g}, atol = {integ['atol']:g}; restarted "
                   f"every control period because the torque is held constant between samples), over {horizon}."))
        b.append(T(["integrator", "L²[χ̄₁] (m)", "L²[χ̄₂] (rad)", "wall time"],
                   [["RK4", num(integ["l2_y_rk4"], 8), num(integ["l2_theta_rk4"], 8), secs(integ["wall_rk4_s"])],
                    ["RK45", num(integ["l2_y_rk45"], 8), num(integ["l2_theta_rk45"], 8), secs(integ["wall_rk45_s"])]]))
        b.append(P(f"Relative L² differences {pct(integ['rel_y'])} (χ̄₁) and {pct(integ['rel_theta'])} (χ̄₂); "
                   f"largest pointwise |y_RK4 − y_RK45| = {num(integ['max_chi_diff'][0])} m, |Θ_RK4 − Θ_RK45| = "
                   f"{num(integ['max_chi_diff'][1])} rad, |τ_RK4 − τ_RK45| = {num(integ['max_tau_diff'])} N·m."))

    b.append(H(3, "4.5 The H∞ inequality (3.9)"))
    b.append(P("(3.9): ∫₀ᵀ χ̄ᵀPχ̄ dt ≤ rᵀ(0)M̄(0)r(0) + χ̄ᵀ(0)Qχ̄(0) + π²∫₀ᵀ‖g₃‖² dt, evaluated on the recorded "
               "series with P = QA/2 (from QA = 2P in the proof of Theorem 4.1), Q, A and π (the attenuation level) "
               "of the scenario, M̄(0) = TᵀMT of the true robot at the initial heading, r(0) the recorded sliding "
               "variable at t = 0, and g₃(t) = ‖τ̄_gd(t)‖ = ‖Tᵀτ_d‖ on the recorded heading. The Δ = 0 row "
               "(no H∞ term, same P, Q, π) is a contrast, not a claim of the paper."))
    labels = {"proposed": f"proposed ({d['scenario_form']})", d["other_key"]: f"proposed ({d['other_form']})",
              "proposed_delta0": f"proposed, Δ = 0 ({d['scenario_form']})"}
    rows = []
    for key, h in ck["hinf"].items():
        rows.append([labels.get(key, key), num(h["lhs"]), num(h["r_term"]), num(h["chi_term"]),
                     num(h["disturbance_term"]), num(h["rhs"]), num(h["ratio"]),
                     "yes" if h["holds"] else ("no" if not _isnan(h["lhs"]) else "—")])
    b.append(T(["run", "left ∫χ̄ᵀPχ̄", "rᵀ(0)M̄(0)r(0)", "χ̄ᵀ(0)Qχ̄(0)", "π²∫‖g₃‖²", "right", "left/right", "holds"],
               rows))
    hp, ho = ck["hinf"].get("proposed"), ck["hinf"].get(d["other_key"])
    if hp and ho and not _isnan(hp["rhs"]) and not _isnan(ho["rhs"]):
        raw, cap = (hp, ho) if d["scenario_initial"] == "none" else (ho, hp)
        b.append(P(f"With the raw GL derivative the term rᵀ(0)M̄(0)r(0) is {num(raw['r_term'])} "
                   f"({pct(_share_r(raw))} of the right side), against {num(cap['r_term'])} with the initial-corrected "
                   f"form ({pct(_share_r(cap))}): the h^(−α−1)χ̄(0) term in r(0) inflates the bound, so (3.9) is "
                   "easier to satisfy with the raw derivative for a reason that has nothing to do with "
                   "disturbance attenuation. The initial-corrected row is the more telling test."))
    h0 = ck["hinf"].get("proposed_delta0")
    if hp and h0 and not _isnan(h0["lhs"]) and not _isnan(hp["lhs"]):
        free = hp["chi_term"] + hp["disturbance_term"]
        b.append(P(f"The Δ = 0 row {'meets' if h0['holds'] else 'violates'} the same bound (left "
                   f"{num(h0['lhs'])} against the proposed controller's {num(hp['lhs'])}), and without "
                   f"rᵀ(0)M̄(0)r(0) the right side is {num(free)}, which the proposed run "
                   f"{'still meets' if hp['lhs'] <= free else 'exceeds'}"
                   + (": a bound the controller without the H∞ term meets as well does not tell the controllers "
                      "apart, so claim (g) reads **does not discriminate** and is not counted as support."
                      if h0["holds"] else ".")))

    # ------------------------------------------------------------------ sections from other modules
    b += section_blocks(analysis)

    # ------------------------------------------------------------------ 6. timing
    tm = analysis.get("timing", {})
    b.append(H(2, "5. Timing"))
    ph = tm.get("phases_s", {})
    extra = "".join(f", {name} {secs(ph[name])}" for name in ("figures after the runs", "report sections")
                    if name in ph)
    b.append(P(f"Wall time of the whole command up to this report: {secs(tm.get('total_s'))} "
               f"({tm.get('workers', '?')} worker process(es), executor `{tm.get('executor', 'local')}`, on "
               f"{tm.get('cpu_count', '?')} CPU(s)): simulations and figures (drawn in the main process as soon as "
               f"their runs are saved, {secs(tm.get('figures_s'))} of it) "
               f"{secs(ph.get('simulations and figures'))}, analysis of the saved series "
               f"{secs(ph.get('analysis'))}{extra}. Budget: ≤ 60 s for the full command, ≤ 10 s for `--quick`. Run "
               "wall times are measured inside the worker processes and include saving the series."))
    b.append(T(["run", "wall time", "CPU time"], [[f"`{r['key']}`", secs(r["wall_time_s"]), secs(r.get("cpu_time_s"))]
                                                for r in analysis["runs"]]))
    cpu = sum(float(r.get("cpu_time_s") or 0.0) for r in analysis["runs"] if not _isnan(r.get("cpu_time_s")))
    b.append(P(f"The runs used {secs(cpu)} of CPU in all; wall times above CPU times mean the workers shared the "
               "cores with other processes."))
    if analysis.get("sections"):
        b.append(T(["report section", "wall time", "status"],
                   [[f"`{x.get('provider') or x.get('key')}`", secs(x.get("wall_time_s")),
                     "FAILED" if x.get("error") else "ok"] for x in analysis["sections"]]))

    # ------------------------------------------------------------------ 7. files
    b.append(H(2, "6. Files"))
    b.append(UL([
        "`table1.md`, `table1.csv`, `table1.json` — Table 1 with control effort (CSV/JSON at full precision; the "
        "CSV has one header row, units in the column names such as `L2_y_m`, so every number reads as a float)",
        "`figure1.png` … `figure5.png` and `.pdf` — Figures 1–5; `figure5_zoom.png/.pdf` — Figure 5b; "
        "`figure6_path.png` — Figure 6; `check_derivative.png/.pdf` — §4.1",
        "`animation.gif` — the proposed run seen from above (`fosmc animate`)",
        "`report.md`, `report.html` (self-contained), `report.json` (every number of this report)",
        "`scenario.toml` — the exact scenario of Table 1 (read back with `fosmc.config.load_scenario`)",
        "`runs/<run>.npz` + `.json` — the saved series of every run",
    ]))
    b.append(P(f"Regenerate with `fosmc reproduce{' --quick' if quick else ''}`; the choices are explained in "
               f"`{DOCS}`."))
    # ------------------------------------------------------------------ appendix
    b.append(DETAILS("Appendix. What was run: the scenario, every setting with its reason, the runs", appendix))
    return b


def _effort_blocks(analysis: dict) -> list[Block]:
    """§1.1: the transient and the steady state apart, the effort behind each, NTSMC at matched effort."""
    ph = analysis.get("phases") or {}
    if not ph:
        return []
    labels = {r["key"]: r["label"] for r in analysis["table1"]}
    t_s = next(iter(ph.values()))["t_s"]
    out = [H(3, "1.1 What the ranking rests on: the transient, the steady state and the effort")]
    latest = max(max(r["settling_y"], r["settling_theta"]) for r in ph.values())
    out.append(P(f"Table 1's L² is one number over [0, T]. Here the transient [0, {t_s:g}) s and the steady state "
                 f"[{t_s:g}, T] are scored apart (t_s = {t_s:g} s, the transient window of Figures 1–4; the last "
                 f"controller to settle does so at {num(latest, 3)} s), with the effort spent in each. Overshoot: the largest excursion of χ̄ past zero against the sign of χ̄(0); "
                 "settling: the time after which |χ̄| stays within ±0.01 (m, rad); IAE = ∫|χ̄| dt and ITAE = "
                 "∫t|χ̄| dt over the steady state."))
    out.append(T(["controller", "L²[χ̄₁], L²[χ̄₂] over [0, t_s)", "share of ∫χ̄₁², ∫χ̄₂² in the first 1 s",
                  "share of ∫χ̄₁², ∫χ̄₂² in [0, t_s)",
                  "overshoot χ̄₁ (m), χ̄₂ (rad)", "settling χ̄₁, χ̄₂ (s)", "RMS χ̄₁, χ̄₂ after t_s",
                  "IAE χ̄₁, χ̄₂ after t_s", "ITAE χ̄₁, χ̄₂ after t_s"],
                 [[labels.get(k, k), f"{num(r['l2_transient_y'])}, {num(r['l2_transient_theta'])}",
                   f"{_share(r['first_second_share_y'])}, {_share(r['first_second_share_theta'])}",
                   f"{_share(r['transient_share_y'])}, {_share(r['transient_share_theta'])}",
                   f"{num(r['overshoot_y'], 3)}, {num(r['overshoot_theta'], 3)}",
                   f"{num(r['settling_y'], 3)}, {num(r['settling_theta'], 3)}",
                   f"{num(r['rms_steady_y'], 3)}, {num(r['rms_steady_theta'], 3)}",
                   f"{num(r['iae_steady_y'], 3)}, {num(r['iae_steady_theta'], 3)}",
                   f"{num(r['itae_steady_y'], 3)}, {num(r['itae_steady_theta'], 3)}"] for k, r in ph.items()]))
    out.append(T(["controller", "peak |τ| (N·m), [0, t_s)", "peak |τ| (N·m), after t_s", "∫‖τ‖² dt, [0, t_s)",
                  "∫‖τ‖² dt, after t_s"],
                 [[labels.get(k, k), num(r["peak_torque_transient"], 3), num(r["peak_torque_steady"], 3),
                   num(r["energy_transient"], 3), num(r["energy_steady"], 3)] for k, r in ph.items()]))
    eff = analysis.get("effort") or {}
    rows = eff.get("rows") or []
    if any(r["key"].startswith("ntsmc_") for r in rows):
        out.append(P("**The existing controller at matched effort.** Its gains K and β scaled until its control "
                     f"energy reaches the proposed controller's {num(eff['target_energy'], 3)} N²·m²·s, and with the "
                     "switching gain the tuning finds when chattering is free (below):"))
        out.append(T(["run", "L²[χ̄₁] (m)", "L²[χ̄₂] (rad)", "peak |τ| (N·m)", "∫‖τ‖² dt (N²·m²·s)",
                      "TV[τ_R] + TV[τ_L] (N·m)"],
                     [[r["label"] + (" — matched" if r["key"] == eff.get("matched") else ""), num(r["l2_y"]),
                       num(r["l2_theta"]), num(r["peak_torque"], 3), num(r["control_energy"], 3), num(r["tv_total"], 3)]
                      for r in rows]))
        l2only = next((r for r in rows if r["key"] == "ntsmc_l2_only"), None)
        prop = next((r for r in rows if r["key"] == "proposed"), None)
        ntsmc = next((r for r in rows if r["key"] == "ntsmc"), None)
        if l2only and prop and ntsmc:
            above = [l2only[f"l2_{c}"] > prop[f"l2_{c}"] for c in ("y", "theta")]
            out.append(P(
                "**The tuner's price for chattering.** Both tuned controllers' gains come from one procedure "
                "(docs/reproduction.md §4) that scores L²[χ̄₁] + L²[χ̄₂] plus 10⁻³ s × the full-range torque swings "
                f"per second. That price holds NTSMC's sign law at K = (1, 1) and a peak of "
                f"{num(ntsmc['peak_torque'], 2)} N·m, so the ranking rests on the price as well as on the control "
                f"laws. Without it the tuning moves NTSMC's switching gain to about {l2only['label'].split('K = ')[1].split(' (')[0]}"
                f": a bang-bang of ±{num(l2only['peak_torque'], 2)} N·m at the control rate with "
                f"{_times(_ratio(l2only['tv_total'], prop['tv_total']))} the proposed controller's torque variation, "
                f"and L² {num(l2only['l2_y'], 3)} m / {num(l2only['l2_theta'], 3)} rad — "
                + (f"still above the proposed controller's {num(prop['l2_y'], 3)} / {num(prop['l2_theta'], 3)} "
                   "in both channels." if all(above) else
                   "below the proposed controller's in both channels." if not any(above) else
                   f"above the proposed controller's {num(prop['l2_y'], 3)} / {num(prop['l2_theta'], 3)} in one "
                   "channel and below it in the other.")))
    return out


def section_blocks(analysis: dict) -> list[Block]:
    """The blocks of the extra sections (:mod:`fosmc.experiments.reproduction.sections`) in ``analysis["sections"]``.

    Each section's Markdown is read by :func:`parse_markdown`; a figure it lists but does not
    show is appended; a section that failed is a visible note with the error.
    """
    out: list[Block] = []
    for section in analysis.get("sections") or []:
        name = section.get("provider") or section.get("key") or "section"
        if section.get("error"):
            out.append(H(2, f"Section `{name}` failed"))
            out.append(NOTE(f"INCOMPLETE: the report section `{name}` raised {section['error'].splitlines()[0]}"))
            continue
        blocks = parse_markdown(section.get("markdown") or "")
        shown = {x.src for x in blocks if x.kind == "figure"}
        blocks += [FIG(f, f"Figure `{f}`.") for f in section.get("figures") or [] if f not in shown]
        out += blocks
    return out


def _isnan(x) -> bool:
    return x is None or x == "NaN" or (isinstance(x, float) and math.isnan(x))


def _share_r(h: dict) -> float:
    return h["r_term"] / h["rhs"] if h["rhs"] else float("nan")


def _share(x: float) -> str:
    """A fraction near 1 as a percentage with the digits that tell it from 100 % (0.99991 → "99.991 %")."""
    x = float("nan") if x is None or x == "NaN" else float(x)
    if math.isnan(x):
        return "—"
    if x >= 1.0 or x < 0.99:
        return pct(x)
    digits = max(3, -int(math.floor(math.log10(1.0 - x))))
    return f"{100 * x:.{digits}g} %"


def _ordering(rows: Sequence[dict], key: str) -> str:
    vals = [(float(r[key]), r["key"]) for r in rows]
    if any(math.isnan(v) for v, _ in vals):
        return "(incomplete)"
    return " < ".join(SHORT_NAMES.get(k, k) for _, k in sorted(vals))


def write_report(folder: str | Path, analysis: dict) -> list[Path]:
    """Write ``report.md``, ``report.html`` and ``report.json`` into ``folder`` (atomically each)."""
    folder = Path(folder)
    blocks = build_report(analysis)
    paths = [folder / "report.json", folder / "report.md", folder / "report.html"]
    atomic_write_text(paths[0], json.dumps(_jsonable(analysis), indent=2, ensure_ascii=False) + "\n")
    atomic_write_text(paths[1], render_markdown(blocks))
    atomic_write_text(paths[2], render_html(blocks, folder, analysis["title"]))
    return paths
