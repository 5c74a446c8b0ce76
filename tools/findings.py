"""The findings of README.md and docs/, generated from the committed report snapshot.

Every number the README and the docs state about what the reproduction found comes from the
snapshot of ``fosmc reproduce`` in ``docs/report/`` — its ``report.json`` (the analysis and
every report section's numbers) and ``regimes.json`` (the section "Where the paper's pieces
matter") — and is written between markers::

    <!-- fosmc:generated NAME -->
    … generated text …
    <!-- /fosmc:generated NAME -->

by :data:`BLOCKS` ``NAME``. ``tests/test_findings.py`` checks that every block equals what the
JSON files give, so a sentence cannot drift from its table.

    python tools/findings.py                    # refill every block of README.md and docs/*.md
    python tools/findings.py --check            # exit 1, naming the blocks that differ
    python tools/findings.py snapshot RESULTS   # copy a `fosmc reproduce` folder into docs/report/, refill
    python tools/findings.py circle RESULTS     # copy `fosmc regimes -s circle --grid 3`'s regimes.json, refill

The snapshot holds ``report.md``, ``table1.md``, ``report.json``, ``regimes.json``, the PNG
figures and ``animation.gif`` of the results folder (no PDFs, no runs).
"""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
import sys
from pathlib import Path
from typing import Callable

from fosmc.experiments.reproduction.sections import short_name

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOT = ROOT / "docs" / "report"
#: The plane-path regime maps' snapshot (not part of `fosmc reproduce`: ``python tools/findings.py circle``).
CIRCLE = "regimes_circle.json"
#: The files that hold generated blocks.
FILES = ("README.md", "docs/regimes.md", "docs/reproduction.md")
_BLOCK = re.compile(r"(<!-- fosmc:generated (\S+) -->\n)(.*?)(<!-- /fosmc:generated \2 -->)", re.S)


# ============================================================================ numbers
def g(x, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, exponents as 1.03e4; "n/a" for a missing number."""
    if x is None or x == "NaN" or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if x in ("inf", float("inf")):
        return "∞"
    x = float(x)
    s = f"{x:.{digits}g}"
    if "e" in s:
        mant, exp = s.split("e")
        s = f"{mant}e{int(exp)}"
    return s


def pct(x, digits: int = 2) -> str:
    """A fraction as a percentage: whole per cent from 10 % on, ``digits`` significant digits below."""
    if x is None or x == "NaN":
        return "n/a"
    x = 100 * float(x)
    return f"{x:.0f} %" if abs(x) >= 10 else f"{x:.{digits}g} %"


def signed(rho) -> str:
    """ρ − 1 as a signed percentage (+9 %, −13 %)."""
    q = 100 * (float(rho) - 1)
    return f"{'+' if q >= 0 else '−'}{abs(q):.2g} %" if abs(q) < 10 else f"{'+' if q >= 0 else '−'}{abs(q):.0f} %"


def times(q) -> str:
    q = float(q)
    return f"{q:.0f}×" if q >= 10 else f"{q:.2g}×"


def share(x) -> str:
    """A fraction near 1 with the digits that tell it from 100 %."""
    x = float(x)
    if x >= 1.0 or x < 0.99:
        return pct(x)
    digits = max(3, -int(math.floor(math.log10(1.0 - x))))
    return f"{100 * x:.{digits}g} %"


def fraction(q) -> str:
    """A ratio below 1 as "1/13"; at or above 1 as "1.3×"."""
    q = float(q)
    return f"1/{1 / q:.0f}" if 0 < q < 0.5 else times(q)


VERDICT = {"partly": "partly holds"}


# ============================================================================ the data
class Data:
    """The snapshot's two JSON files, with the look-ups the blocks share."""

    def __init__(self, folder: Path = SNAPSHOT):
        self.report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
        self.regimes = json.loads((folder / "regimes.json").read_text(encoding="utf-8"))
        self.rows = {r["key"]: r for r in self.report["table1"]}
        self.table = self.report["table_all"]
        self.claims = {c["id"]: c for c in self.report["claims"]}
        self.section = {short_name(s["provider"]): s["data"] for s in self.report["sections"]}
        self.physics = self.section["physics"]
        self.pose = self.section["pose"]
        self.findings = self.regimes["findings"]
        # the plane-path maps: `fosmc regimes -s circle --grid 3`, its regimes.json copied here
        self.regimes_circle = json.loads((folder / CIRCLE).read_text(encoding="utf-8"))
        # the full tournament's snapshot (tools/snapshot_tournament.py), beside the reproduction's
        self.tournament = json.loads((folder / "tournament" / "tournament.json").read_text(encoding="utf-8"))
        with (folder / "tournament" / "matched.csv").open(encoding="utf-8") as f:
            self.matched = list(csv.DictReader(f))

    def comparison(self, claim: str, label_start: str) -> dict:
        rows = self.claims[claim]["distribution"]["comparisons"]
        return next(r for r in rows if r["label"].startswith(label_start))

    def draws(self) -> int:
        return int(self.findings["claims_over_draws"]["draws"])


def _ci(r: dict, digits: int = 2) -> str:
    return f"{g(r['median'], digits)} [{g(r['lo'], digits)}, {g(r['hi'], digits)}]"


# ============================================================================ the blocks
def table1(d: Data) -> str:
    """README: Table 1, ours beside the paper, with the effort columns."""
    lines = ["| Controller | L²[χ̄₁] ours (m) | paper (m) | L²[χ̄₂] ours (rad) | paper (rad) | peak \\|τ\\| (N·m) | "
             "∫‖τ‖² dt (N²·m²·s) | TV[τ_R] (N·m) |", "|---|---|---|---|---|---|---|---|"]
    for r in d.report["table1"]:
        lines.append(f"| {r['label']} | {g(r['l2_y'])} | {g(r['paper_l2_y'], 4)} | {g(r['l2_theta'])} | "
                     f"{g(r['paper_l2_theta'], 4)} | {g(r['peak_torque'], 2)} | {g(r['control_energy'])} | "
                     f"{g(r['chattering_right'])} |")
    return "\n".join(lines)


def _ranking(d: Data) -> str:
    p, e = d.rows["proposed"], d.rows["ntsmc"]
    pp, pe = d.report["phases"]["proposed"], d.report["phases"]["ntsmc"]
    eff = d.report["effort"]
    m = next(r for r in eff["rows"] if r["key"] == eff["matched"])
    l2only = next(r for r in eff["rows"] if r["key"] == "ntsmc_l2_only")
    prop = next(r for r in eff["rows"] if r["key"] == "proposed")
    steady = [pp[f"rms_steady_{c}"] / pe[f"rms_steady_{c}"] for c in ("y", "theta")]
    after = (f"after {g(pp['t_s'])} s NTSMC's error RMS is {times(steady[0])} / {times(steady[1])} smaller"
             if min(steady) > 1 else f"after {g(pp['t_s'])} s the proposed controller's error RMS is "
             f"{g(pp['rms_steady_y'], 2)} m against NTSMC's {g(pe['rms_steady_y'], 2)} m")
    survives = "survives" if eff["ranking_survives"] else "does not survive"
    above = all(l2only[f"l2_{c}"] > prop[f"l2_{c}"] for c in ("y", "theta"))
    return (f"- The proposed controller beats the existing controller (a nonsingular terminal SMC, Feng, Yu & Man "
            f"2002) in both channels (L² {g(p['l2_y'])} vs {g(e['l2_y'])} m, {g(p['l2_theta'])} vs "
            f"{g(e['l2_theta'])} rad) and reaches the trajectory sooner (claim (d) "
            f"{VERDICT.get(d.claims['d']['verdict'], d.claims['d']['verdict'])}), but not for free: it uses "
            f"{times(p['peak_torque'] / e['peak_torque'])} the peak torque and "
            f"{times(p['control_energy'] / e['control_energy'])} the control energy of NTSMC (with "
            f"{fraction(prop['tv_total'] / (e['chattering_right'] + e['chattering_left']))} of its torque variation), "
            "and the ranking is "
            f"decided in the transient — the first second holds {share(pp['first_second_share_y'])} of its ∫χ̄₁² dt "
            f"and {share(pe['first_second_share_y'])} of NTSMC's; {after} (y / Θ). At matched effort (NTSMC's K "
            f"and β × {g(m['scale'])}: {g(m['control_energy'])} against {g(eff['target_energy'])} N²·m²·s) NTSMC's "
            f"L² is {g(m['l2_y'])} m / {g(m['l2_theta'])} rad: the ranking {survives}, at "
            f"{times(m['tv_total'] / prop['tv_total'])} the torque variation. It also rests on the tuner's price "
            f"for chattering: with the switching gain the tuning finds for L² alone, NTSMC is a "
            f"±{g(l2only['peak_torque'], 2)} N·m bang-bang at {times(l2only['tv_total'] / prop['tv_total'])} the "
            f"proposed controller's torque variation, with L² {g(l2only['l2_y'])} / {g(l2only['l2_theta'])} — "
            + ("still above the proposed controller's" if above else "not above the proposed controller's in both "
               "channels") + " (report §1.1).")


def _delta(d: Data) -> str:
    p, z = d.rows["proposed"], d.rows["proposed_delta0"]
    a_y, a_t = d.comparison("a", "L²[χ̄₁]: proposed / Δ = 0"), d.comparison("a", "L²[χ̄₂]: proposed / Δ = 0")
    e_y, e_t = d.comparison("e", "L²[χ̄₁]"), d.comparison("e", "L²[χ̄₂]")
    paper = {k: d.rows[k] for k in ("proposed_delta0", "proposed")}
    return (f"- The H∞ term Δ makes **no measurable difference** at the shipped gains: Δ = 0 is within 1 % of the "
            f"proposed controller in L², fluctuation and chattering on Table 1's run (L² {g(z['l2_y'])} vs "
            f"{g(p['l2_y'])} m) and over {d.draws()} draws (median ratio proposed / Δ = 0 {_ci(a_y, 4)} in y, "
            f"{_ci(a_t, 4)} in Θ); " + (f"claims (b) and (f) both read {d.claims['b']['verdict']}. "
            if d.claims["b"]["verdict"] == d.claims["f"]["verdict"] else
            f"claims (b) and (f) read {d.claims['b']['verdict']} and {d.claims['f']['verdict']}. ") +
            f"The paper's large gap ({g(paper['proposed_delta0']['paper_l2_y'], 4)} m vs "
            f"{g(paper['proposed']['paper_l2_y'])} m) is not reproduced, and neither is Table 1's ordering "
            f"NTSMC < Δ = 0 (existing / Δ = 0 = {_ci(e_y, 3)} in y and {_ci(e_t, 3)} in Θ over the draws).")


def _pieces(d: Data) -> str:
    p, n, i = d.rows["proposed"], d.table["proposed_no_nn"], d.table["proposed_integer"]
    der = {r["key"]: r for r in d.report["checks"]["derivative"]["rows"]}
    raw, cap = der["proposed"], der[d.report["checks"]["derivative"]["other_key"]]
    return (f"- The RBF network changes L² by {signed(n['l2_y'] / p['l2_y'])} / {signed(n['l2_theta'] / p['l2_theta'])}"
            f" at the shipped gains (`proposed_no_nn` against `proposed`, y / Θ), and dropping the fractional term "
            f"(`proposed_integer`) changes it by {signed(i['l2_y'] / p['l2_y'])} in χ̄₁ and "
            f"{signed(i['l2_theta'] / p['l2_theta'])} in χ̄₂. The raw GL derivative's start-up term h^{{−α−1}}χ̄(0) "
            f"asks for {g(raw['peak_command'], 2)} N·m at t = 0 (clipped to {g(d.report['scenario']['torque_limit'])} "
            f"N·m); the initial-corrected (Caputo) form asks for {g(cap['peak_command'])} N·m and gives "
            f"{pct(1 - cap['l2_y'] / raw['l2_y'])} / {pct(1 - cap['l2_theta'] / raw['l2_theta'])} lower L² "
            "(report §4.1).")


def _hinf(d: Data) -> str:
    h = d.report["checks"]["hinf"]
    p, z = h["proposed"], h["proposed_delta0"]
    free = p["chi_term"] + p["disturbance_term"]
    return (f"- The H∞ inequality (3.9) holds on the proposed run with either derivative form, but it **does not "
            f"discriminate**: it holds for Δ = 0 as well (left side {g(z['lhs'], 4)} against the proposed "
            f"controller's {g(p['lhs'], 4)}, right side {g(p['rhs'])}) and still holds with the r(0) term removed "
            f"(right side {g(free, 4)}); (g) is not counted as support.")


def _verdicts(d: Data) -> str:
    parts = []
    for cid, c in d.claims.items():
        v = VERDICT.get(c["verdict"], c["verdict"])
        single = c.get("single_run_verdict", c["verdict"])
        if single != c["verdict"]:
            frac = c["distribution"]["verdicts"].get("holds", 0.0)
            v += (f" (Table 1's run alone: {VERDICT.get(single, single)}; it holds in {pct(frac)} of the draws)")
        parts.append(f"({cid}) {v}")
    return (f"- The report's verdicts come from {d.draws()} Monte Carlo draws of the scenario's `[uncertainty]` "
            "table (each comparison by the 95 % interval of its median paired ratio; Table 1's run is one draw): "
            + ", ".join(parts) + ".")


def findings(d: Data) -> str:
    """README: what holds and what does not, claim by claim."""
    return "\n".join([_ranking(d), _delta(d), _pieces(d), _hinf(d), _verdicts(d)])


def _helps_range(d: Data, scen: str, key: str, ablation: str) -> tuple[int, int, str]:
    """(cells where the piece helps by > 1 % in both channels, cells, the x-range of those cells)."""
    row = next(r for r in d.regimes["map_summary"][scen][key] if r["ablation"] == ablation)
    xs = d.regimes["maps"][scen][key]["x"]["values"]
    cols = sorted({j for line in row["helps"] for j, v in enumerate(line) if v})
    n = sum(v for line in row["helps"] for v in line)
    span = "" if not cols else (g(xs[cols[0]]) if cols[0] == cols[-1] else f"{g(xs[cols[0]])}–{g(xs[cols[-1]])}")
    return int(n), sum(len(line) for line in row["helps"]), span


def regimes(d: Data) -> str:
    """README: the paragraph on distributions and regimes."""
    f = d.findings
    a_y, a_t = d.comparison("a", "L²[χ̄₁]: proposed / existing"), d.comparison("a", "L²[χ̄₂]: proposed / existing")
    effort = {e["label"]: e for e in f["claims_over_draws"]["effort"]}
    energy = next(e for k, e in effort.items() if k.startswith("∫‖τ‖² dt: proposed / existing"))
    att = f["notes"]["paper"]["delta"]["attribution"]
    low = next(r for r in att if r["where"].startswith("shipped") and r["p1_scale"] == min(x["p1_scale"] for x in att))
    most = next(r for r in att if "most" in r["where"])
    tr = f["shipped"]["traction"]["proposed_delta0"]
    share_p = f["notes"]["paper"]["network_rate"]["share"]
    share_t = f["notes"]["traction"]["network_rate"]["share"]
    n_help = sum(r["helps"] for s in ("paper", "traction") for k in ("network_rate", "network_model")
                 for r in f["maps"][s][k] if r["ablation"] == "proposed_no_nn")
    n_cells = sum(r["cells"] for s in ("paper", "traction") for k in ("network_rate", "network_model")
                  for r in f["maps"][s][k] if r["ablation"] == "proposed_no_nn")
    frac_n, frac_cells, frac_span = _helps_range(d, "paper", "fractional", "proposed_integer")
    delta_max = next(r for r in f["maps"]["paper"]["delta"] if r["ablation"] == "proposed_delta0")["best"][0]
    net = f["network"]["paper"]
    return (f"**Over distributions and regimes** (report section \"Where the paper's pieces matter\", `fosmc regimes`; "
            f"[`docs/regimes.md`](docs/regimes.md)). Over {d.draws()} Monte Carlo draws of the `[uncertainty]` table "
            f"the proposed controller beats the existing one in L² in {pct(a_y['paper_way'])} (y) and "
            f"{pct(a_t['paper_way'])} (Θ) of draws, median paired ratio {_ci(a_y)} in y, and reaches the trajectory "
            f"sooner in {pct(d.claims['d']['distribution']['fraction_holds'])}, at {g(energy['median'], 2)}× its "
            f"control energy (median over the draws). The H∞ term Δ helps only where the proportional gain is low (up "
            f"to ρ = {g(delta_max['max'], 2)} in y at P₁ × {g(delta_max['max_at'][0])} on `paper`; on `traction` it "
            f"multiplies the Θ error by {g(tr[1], 3)} at the shipped gains). How much of it is its extra "
            f"proportional gain r/(2π²) depends on the regime: at P₁ × {g(low['p1_scale'])} and the shipped π on "
            f"`paper` r/(2π²) carries {pct(low['share_gain'][0])} of Δ's effect in y but Qχ̄ carries "
            f"{pct(1 - low['share_gain'][1])} of it in Θ (gain-matched ρ_Θ {g(low['rho_matched'][1], 4)} against "
            f"Δ = 0's {g(low['rho_delta0'][1], 4)}); where Δ matters most (P₁ × {g(most['p1_scale'])}, π = "
            f"{g(most['attenuation'])}) r/(2π²) carries {pct(most['share_gain'][0])} / {pct(most['share_gain'][1])}. "
            f"The shipped network ({net['nodes']} Gaussian nodes, {net['layout']} layout; its architecture is not "
            f"mapped) improves L² by more than 1 % in both channels in {n_help} of {n_cells} cells of the network "
            f"maps; its output after the transient is {pct(share_p['shipped'][0])} / {pct(share_p['shipped'][1])} "
            f"of u on `paper` and {pct(share_t['shipped'][0])} / {pct(share_t['shipped'][1])} on `traction`, where "
            f"removing it changes L² by {signed(share_t['rho_no_nn_shipped'][0])} / "
            f"{signed(share_t['rho_no_nn_shipped'][1])}. The fractional order helps by more than 1 % in both "
            f"channels in {frac_n} of {frac_cells} cells of the `paper` map, at α {frac_span}.")


def physics(d: Data) -> str:
    """README: the paragraph on the physics engine."""
    ph = d.physics
    a, r, t = ph["ample"], ph["rubber"], ph["traction"]
    name = {"ntsmc": "NTSMC"}
    lost = [name.get(k, f"`{k}`") for k, row in r["rows"].items() if row["lost_traction"]]
    held = [name.get(k, f"`{k}`") for k, row in r["rows"].items() if row["ok"]]
    c = r["caputo"]
    peak = max(row["peak_asked"] for row in r["rows"].values())
    ok = all(row["ok"] for row in t["rows"].values())
    claims = {(x["other"], x["channel"]): x["model"] for x in t["claims"]}
    versus = []
    for other, word in (("ntsmc", "NTSMC"), ("proposed_delta0", "Δ = 0")):
        ch = [claims[(other, 0)] == "yes", claims[(other, 1)] == "yes"]
        versus.append(f"beats {word} " + ("in both channels" if all(ch) else "only in Θ, not in y" if ch[1]
                                          else "only in y, not in Θ" if ch[0] else "in neither channel"))
    mj = (f"it too loses traction on MuJoCo, at t = {g(c['mujoco_stop_s'])} s" if not c["mujoco_ok"] else
          f"it keeps its grip on MuJoCo over {g(c['mujoco_final_s'])} s")
    return (f"**On a physics engine** (report section \"On a physics engine\"). On an independent MuJoCo robot whose "
            f"wheels cannot slip (μ = {g(a['mu'])}), every controller's L² agrees with fosmc's model within "
            f"{100 * a['largest_difference']:.2f} % over the first {g(ph['final_s'])} s. With rubber on a floor "
            f"(μ = {g(r['mu'])}) the paper scenario's {g(r['torque_limit'])} N·m start asks for "
            f"{times(peak / r['grip_torque'])} the {r['grip_torque']:.2f} N·m a wheel can transmit: "
            f"{' and '.join(lost)} spin their wheels at once, {' and '.join(held)} runs as before. The cause is the "
            f"gains, tuned against the {g(r['torque_limit'])} N·m limit, not only the raw GL start-up: with the "
            f"initial-corrected form the proposed controller's command still exceeds the grip in "
            f"{pct(c['over_grip_first_0.1s'])} of the first 0.1 s and {pct(c['over_grip_0.1_to_1s'])} of "
            f"[0.1, 1) s, and {mj}. On the `traction` scenario (torque limit {g(t['torque_limit'])} N·m from "
            f"traction, gains retuned by the same procedure) "
            + ("every controller grips on MuJoCo" if ok else "not every controller grips on MuJoCo")
            + f"; `proposed` {versus[0]}, and {versus[1]}.")


def regimes_doc(d: Data) -> str:
    """docs/regimes.md: what the report's section finds (the snapshot's grid and draws)."""
    f = d.findings
    sz = f["sizes"]
    out = [f"From the report snapshot (`docs/report/regimes.json`: grid {sz['grid']}, {sz['draws']} draws on "
           "`paper`); `fosmc regimes` runs the same section at grid 7 with the draws on both scenarios.", ""]
    for scen in f["maps"]:
        shipped = f["shipped"][scen]
        dz = next(r for r in f["maps"][scen]["delta"] if r["ablation"] == "proposed_delta0")
        dm = next(r for r in f["maps"][scen]["delta"] if r["ablation"] == "proposed_delta0_matched")
        att = f["notes"][scen]["delta"]["attribution"]
        rows = ", ".join(
            f"P₁ × {g(r['p1_scale'])}" + (f", π = {g(r['attenuation'])}" if "most" in r["where"] else "") + ": "
            + " / ".join("—" if s is None else pct(s) for s in r["share_gain"]) for r in att
            if any(s is not None for s in r["share_gain"]))
        out.append(f"* **Δ on `{scen}`.** Δ = 0 is worse by more than 1 % in both channels in {dz['helps']} of "
                   f"{dz['cells']} cells (up to ρ = {g(dz['best'][0]['max'], 3)} in y and "
                   f"{g(dz['best'][1]['max'], 3)} in Θ); at the shipped gains ρ = {g(shipped['proposed_delta0'][0], 4)} "
                   f"/ {g(shipped['proposed_delta0'][1], 4)}. The gain-matched Δ = 0 is worse by more than 1 % in "
                   f"{dm['helps']} cells (ρ up to {g(dm['best'][0]['max'], 3)} / {g(dm['best'][1]['max'], 3)}). The "
                   f"share of Δ's effect that is its extra gain r/(2π²) (y / Θ, where Δ = 0 is worse by > 1 %): "
                   f"{rows or 'nowhere measurable'}.")
        nn = [r for k in ("network_rate", "network_model") for r in f["maps"][scen][k] if r["ablation"] == "proposed_no_nn"]
        mt = [r for k in ("network_rate", "network_model") for r in f["maps"][scen][k]
              if r["ablation"] == "proposed_no_nn_matched"]
        share_ = f["notes"][scen]["network_rate"]["share"]
        out.append(f"* **The network on `{scen}`** (the shipped {f['network'][scen]['nodes']}-node network): over no "
                   f"network at all it helps by more than 1 % in {sum(r['helps'] for r in nn)} of "
                   f"{sum(r['cells'] for r in nn)} cells and hurts in {sum(r['hurts'] for r in nn)} (down to ρ = "
                   f"{g(min(r['best'][0]['min'] for r in nn), 2)} in y); over the integral action of equal gain "
                   f"matched on the run it helps in {sum(r['helps'] for r in mt)} cells (ρ up to "
                   f"{g(max(r['best'][0]['max'] for r in mt), 3)} in y). Its output after the transient is "
                   f"{pct(share_['shipped'][0])} / {pct(share_['shipped'][1])} of u at the shipped gains; the run "
                   f"sees {g(share_['matched_gain_shipped'], 2)}× the ‖ξ‖² along the reference.")
        n, cells, span = _helps_range(d, scen, "fractional", "proposed_integer")
        fr = next(r for r in f["maps"][scen]["fractional"] if r["ablation"] == "proposed_integer")
        out.append(f"* **The fractional term on `{scen}`** helps by more than 1 % in both channels in {n} of {cells} "
                   f"cells (α {span or '—'}), hurts in {fr['hurts']}; at the shipped α ρ = {g(fr['shipped'][0], 4)} / "
                   f"{g(fr['shipped'][1], 4)}.")
    claims = f["claims_over_draws"]
    parts = ", ".join(f"({k}) {VERDICT.get(v['verdict'], v['verdict'])}, holds in {pct(v['fraction_holds'])} of "
                      "draws" for k, v in claims["claims"].items())
    out.append(f"* **Claims over {claims['draws']} draws of `{claims['scenario']}`** (the verdict over the draws, "
               f"then how often the one-run check says \"holds\"): {parts}.")
    sens = f["sensitivity"][claims["scenario"]]["proposed"]
    out.append(f"* **Sensitivity** (proposed controller): L²[χ̄₁] is set by {sens['y'][0]['name']} (first-order index "
               f"{g(sens['y'][0]['first_order'], 2)}), L²[χ̄₂] by {sens['theta'][0]['name']} "
               f"({g(sens['theta'][0]['first_order'], 2)}); every other uncertain input explains less than "
               f"{pct(max(sens['y'][1]['first_order'], sens['theta'][1]['first_order']) + 0.005, 1)}.")
    return "\n".join(out)


def regimes_cost(d: Data) -> str:
    """docs/regimes.md: what the section cost in the snapshot's run."""
    t = d.regimes["timing"]
    sz = d.regimes["sizes"]
    total = d.report["timing"]["total_s"]
    return (f"In the snapshot's run (`docs/report/`) the section took {g(t['total_s'])} s wall with "
            f"{t['workers']} workers on {t['cpu_count']} CPUs ({', '.join(f'{k} {g(v)} s' for k, v in t['phases_s'].items())}, "
            f"side by side): {sz['map_runs']} distinct map runs and {sz['mc_runs']} Monte Carlo runs; the whole "
            f"`fosmc reproduce` took {g(total)} s.")


def tuning_price(d: Data) -> str:
    """docs/reproduction.md: what the chattering price decides, measured by the report."""
    eff = d.report["effort"]
    l2only = next(r for r in eff["rows"] if r["key"] == "ntsmc_l2_only")
    prop = next(r for r in eff["rows"] if r["key"] == "proposed")
    m = next(r for r in eff["rows"] if r["key"] == eff["matched"])
    return (f"The chattering price decides the NTSMC gains, so it is worth saying what happens without it (ρ = 0, "
            "pure L²; an exploratory 2-round run during development): the tuning moved NTSMC's switching gain to "
            f"K ≈ {l2only['label'].split('K = ')[1].split(' (')[0]}. The report runs NTSMC with that K (β and p/q as "
            f"shipped): a bang-bang of ±{g(l2only['peak_torque'], 2)} N·m at the control rate with "
            f"{times(l2only['tv_total'] / prop['tv_total'])} the proposed controller's torque variation, and L² "
            f"{g(l2only['l2_y'])} m / {g(l2only['l2_theta'])} rad against the proposed controller's "
            f"{g(prop['l2_y'])} / {g(prop['l2_theta'])}. With its gains K and β scaled until its control energy "
            f"matches the proposed controller's (× {g(m['scale'])}: {g(m['control_energy'])} against "
            f"{g(eff['target_energy'])} N²·m²·s), NTSMC's L² is {g(m['l2_y'])} / {g(m['l2_theta'])}. The ranking of "
            "the proposed controller over NTSMC in our Table 1 therefore rests on the price of chattering and on the "
            "effort each controller may spend; the report's §1.1 shows both beside Table 1.")


#: Short names of the controllers in README prose.
NAMES = {"proposed": "the proposed controller", "ntsmc": "NTSMC", "smc": "SMC", "super_twisting": "super-twisting",
         "ctc_pd": "computed torque + PD", "ctc_pid": "computed torque + PID", "lqr": "LQR", "nmpc": "NMPC",
         "adaptive_nn_smc": "adaptive NN-SMC", "pose_fosmc": "`pose_fosmc`", "backstepping": "backstepping",
         "kanayama_pd": "Kanayama + PD"}


def pose(d: Data) -> str:
    """README: the paragraph on full-pose tracking (report section "Beyond the chart")."""
    parts = []
    for name, sc in d.pose["scenarios"].items():
        rows = sc["rows"]
        each = "; ".join(f"{NAMES.get(k, k)} {g(1000 * r['rms_position'])} mm at ∫‖τ‖² dt "
                         f"{g(r['control_energy'])} N²·m²·s" for k, r in rows.items())
        grip = max(max(r["peak_grip"], r["mujoco"]["peak_traction"]) for r in rows.values())
        kept = all(r["mujoco"]["ok"] and not r["mujoco"]["lost_traction"] for r in rows.values())
        parts.append(f"on `{name}` the RMS position error after the first {g(sc['settle_s'])} s is {each} "
                     f"(peak torque {g(max(r['peak_torque'] for r in rows.values()))} N·m, the limit; "
                     + ("no wheel loses traction on MuJoCo at" if kept else "a wheel loses traction on MuJoCo at")
                     + f" μ = {g(sc['grip'])}, at most {pct(grip)} of the friction used)")
    return ("**Beyond the chart** (report section \"Beyond the chart\", [`docs/pose.md`](docs/pose.md)). The paper's "
            "chart cannot follow a path along x; fosmc's pose task tracks plane paths in full pose (x, y, Θ), with "
            "the paper's FO-SMC moved to the velocity layer (`pose_fosmc`) beside backstepping (Fierro & Lewis) and "
            "Kanayama + PD, each at the gains `fosmc tune` gives it, one run per scenario: " + "; ".join(parts)
            + ". Tuned with one budget and scored on held-out draws, the ranking differs (below).")


def _ranked(d: Data, scenario: str, plant: str) -> str:
    s = d.tournament["standings"][scenario][plant]
    ref = d.tournament["spec"]["entrants"][scenario][0]
    if s["finite"] <= 1 and s["median"] == "inf":
        ok = [NAMES.get(k, k) for k in s["beaten_by"]]
        return (f"on MuJoCo {NAMES.get(ref, ref)} fails on every held-out draw (only {' and '.join(ok)} "
                f"{'finishes' if len(ok) == 1 else 'finish'} all)")
    return (f"{'on MuJoCo ' if plant == 'mujoco' else ''}{s['rank']} of {s['n']} (median J_w {g(s['median'])} "
            f"[{g(s['lo'])}, {g(s['hi'])}])")


def tournament(d: Data) -> str:
    """README: the paragraph on the tournament (docs/report/tournament/)."""
    t = d.tournament
    b = t["spec"]["budget"]
    out = []
    for scenario, entrants in t["spec"]["entrants"].items():
        ref = entrants[0]
        matched = next(r for r in d.matched if r["scenario"] == scenario and r["controller"] == ref)
        n_matched = sum(r["scenario"] == scenario for r in d.matched)
        best = t["standings"][scenario]["model"]["beaten_by"][:2]
        lead = f" (best: {' then '.join(NAMES.get(k, k) for k in best)})" if best else ""
        out.append(f"`{scenario}`: {NAMES.get(ref, ref)} ranks {_ranked(d, scenario, 'model')}{lead}, "
                   f"{int(matched['rank'])} of {n_matched} at matched effort, {_ranked(d, scenario, 'mujoco')}")
    return ("**Against the standard methods** (`fosmc tournament`, [`docs/tournament.md`](docs/tournament.md); "
            f"snapshot in `docs/report/tournament/`). Every entrant gets the same tuning budget ({b['trials']} "
            f"trials × {b['draws']} training draws, Optuna TPE, seeded) on one objective J_w = L² + "
            f"{g(t['spec']['chattering_weight'])}·C + {g(t['spec']['effort_weight'])}·Ē (error, torque swings, "
            f"mean-square torque), and is scored on {b['holdout']} held-out draws ({b['mujoco_draws']} on MuJoCo at "
            f"μ = {g(t['spec']['mujoco_grip'])}) with other seeds. At equal budget on the model plant "
            + ("no family's reference (the paper's controller, and `pose_fosmc` on full pose) ranks first anywhere"
               if all(t["standings"][sc]["model"]["rank"] > 1 for sc in t["spec"]["entrants"]) else
               "the references rank as follows") + ": " + "; ".join(out) + ". The ranking at every effort price, the "
            "paired comparisons and what each rival needed are in the tournament report.")


#: Block name → function of the snapshot's data.
def regimes_circle(d: Data) -> str:
    """docs/regimes.md: what the maps of pose_fosmc's pieces find on `circle` (docs/report/regimes_circle.json)."""
    r = d.regimes_circle
    summary, notes, grid = r["map_summary"]["circle"], r["findings"]["notes"]["circle"], r["sizes"]["grid"]
    cells = grid * grid

    def span(entry: dict, c: int) -> str:
        b = entry["best"][c]
        return f"{g(b['min'], 4)}–{g(b['max'], 4)}"

    d0, dm = summary["delta"]
    net = [e for key in ("network_rate", "network_model") for e in summary[key]]
    dev = max(abs(b[k] - 1.0) for e in net for b in e["best"] for k in ("min", "max"))
    share = notes["network_rate"]["share"]["shipped"]
    frac = summary["fractional"][0]
    stops = (f"only the Δ = 0 run stops (∞) in {d0['only_ablation_failed']} of {cells} cells, where Δ's r/(2π²) is "
             "the gain that holds the loop" if d0["only_ablation_failed"] else "neither run stops where the other finishes")
    lines = [
        f"From `docs/report/regimes_circle.json` (`fosmc regimes -s circle --grid {grid}`, "
        + ("the scenario's whole horizon" if r["final"] is None else f"{g(r['final'])} s")
        + "; ρ_p on L²[‖p_d − p‖], ρ_θ on L²[e_θ]):",
        "",
        f"* **Δ.** Where both runs finish ρ_p {span(d0, 0)} and ρ_θ {span(d0, 1)}; {stops}. The gain-matched Δ = 0, "
        f"which keeps r/(2π²), stops only where `pose_fosmc` does ({dm['failed_ablation']} and "
        f"{dm['failed_proposed']} runs; ρ_p {span(dm, 0)}, ρ_θ {span(dm, 1)}). At the shipped gains ρ = "
        f"{g(d0['shipped'][0], 4)} / {g(d0['shipped'][1], 4)}.",
        f"* **The network.** |ρ − 1| ≤ {dev:.1e} in every cell of both maps: after the transient its output is "
        f"{share[0]:.1e} / {share[1]:.1e} of u (F / M) at the shipped gains — along the run ζ grows far beyond the "
        "network's `zeta_range`, so no Gaussian node fires. A finding about this network's normalisation on this "
        "path, not about the network in this loop.",
        f"* **The fractional term.** The integer-order surface stops in {frac['failed_ablation']} of {cells} cells "
        f"(`pose_fosmc` in {frac['failed_proposed']}): without D^α e_ν the tuned P₁ is far too little gain.",
    ]
    return "\n".join(lines)


BLOCKS: dict[str, Callable[[Data], str]] = {
    "table1": table1, "findings": findings, "regimes": regimes, "physics": physics,
    "regimes-findings": regimes_doc, "regimes-cost": regimes_cost, "tuning-price": tuning_price,
    "pose": pose, "tournament": tournament, "regimes-circle": regimes_circle,
}


# ============================================================================ filling
def fill(text: str, data: Data) -> str:
    """``text`` with every generated block refilled; an unknown block name is an error."""
    def one(match):
        name = match.group(2)
        if name not in BLOCKS:
            raise KeyError(f"unknown generated block {name!r}; known: {', '.join(BLOCKS)}")
        return f"{match.group(1)}{BLOCKS[name](data).rstrip()}\n{match.group(4)}"

    return _BLOCK.sub(one, text)


def blocks_in(text: str) -> list[str]:
    return [m.group(2) for m in _BLOCK.finditer(text)]


def stale(data: Data | None = None) -> list[str]:
    """``file: block`` for every generated block that differs from what the snapshot gives."""
    data = data or Data()
    out = []
    for name in FILES:
        text = (ROOT / name).read_text(encoding="utf-8")
        fresh = fill(text, data)
        if fresh != text:
            now, new = dict(_pairs(text)), dict(_pairs(fresh))
            out += [f"{name}: {b}" for b in now if now[b] != new.get(b)]
    return out


def _pairs(text: str):
    return [(m.group(2), m.group(3)) for m in _BLOCK.finditer(text)]


def snapshot(results: Path) -> list[Path]:
    """Copy a ``fosmc reproduce`` folder's report, tables, JSON and figures into ``docs/report/``."""
    results = Path(results)
    if not (results / "report.json").is_file() or not (results / "regimes.json").is_file():
        raise SystemExit(f"{results} is not a full `fosmc reproduce` folder (report.json and regimes.json needed)")
    for old in SNAPSHOT.iterdir():
        if old.suffix in (".png", ".gif", ".md", ".json") and old.name != CIRCLE:
            old.unlink()
    copied = []
    for path in sorted(results.iterdir()):
        if path.suffix in (".png", ".gif") or path.name in ("report.md", "table1.md", "report.json", "regimes.json"):
            shutil.copyfile(path, SNAPSHOT / path.name)
            copied.append(SNAPSHOT / path.name)
    return copied


def snapshot_circle(results: Path) -> Path:
    """Copy the ``regimes.json`` of ``fosmc regimes -s circle`` into ``docs/report/regimes_circle.json``."""
    source = Path(results) / "regimes.json"
    data = json.loads(source.read_text(encoding="utf-8")) if source.is_file() else {}
    if data.get("scenarios") != ["circle"]:
        raise SystemExit(f"{results} is not a `fosmc regimes -s circle` folder (its regimes.json names {data.get('scenarios')})")
    shutil.copyfile(source, SNAPSHOT / CIRCLE)
    return SNAPSHOT / CIRCLE


def main(argv: list[str]) -> int:
    if argv[:1] == ["circle"]:
        if len(argv) != 2:
            print("usage: python tools/findings.py circle RESULTS", file=sys.stderr)
            return 2
        print(f"copied {snapshot_circle(Path(argv[1])).relative_to(ROOT)}")
        argv = []
    if argv[:1] == ["snapshot"]:
        if len(argv) != 2:
            print("usage: python tools/findings.py snapshot RESULTS", file=sys.stderr)
            return 2
        print(f"copied {len(snapshot(Path(argv[1])))} files into {SNAPSHOT.relative_to(ROOT)}")
        argv = []
    data = Data()
    if argv == ["--check"]:
        bad = stale(data)
        if bad:
            print("stale generated blocks (run python tools/findings.py):\n  " + "\n  ".join(bad))
            return 1
        return 0
    if argv:
        print(__doc__)
        return 2
    for name in FILES:
        path = ROOT / name
        text = path.read_text(encoding="utf-8")
        fresh = fill(text, data)
        if fresh != text:
            path.write_text(fresh, encoding="utf-8")
            print(f"updated {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
