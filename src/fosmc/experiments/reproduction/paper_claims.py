"""The paper's qualitative claims as a table of measurable comparisons, each with a verdict.

Each claim of Kumar & Chaudhary (2025) that the reproduction tests is one row of
:data:`CLAIMS`: its text, where the paper makes it, how it is measured, and the comparisons
that decide it. A comparison says which run should have the *lower* value of a quantity
(L², fluctuation, reaching or settling time, total variation); :func:`evaluate_claims` reads
the numbers from the analysis (:mod:`fosmc.experiments.reproduction.analysis`), compares them with
:func:`less` (a relative difference within :data:`TIE_RTOL` is a tie) and writes one evidence
line per comparison. Claim (g), the H∞ inequality (3.9), is a check of an inequality, not a
comparison of runs, and has its own evaluator.

A verdict is "holds" when every comparison goes the paper's way, "partly" when some do,
"does not hold" when none does, "no measurable difference" when all are ties, "not
evaluated" when a number is missing (a run failed). Claim (g) reads "does not discriminate"
when (3.9) holds on the proposed run and on the Δ = 0 run alike: a bound that the controller
without the H∞ term meets too is no evidence for the H∞ term, and it is not counted as
support.

These are the verdicts of one run per controller. Where the report also has a distribution
of runs (the Monte Carlo draws of its section "Where the paper's pieces matter"),
:func:`merge_distribution` replaces them by the verdicts over the draws and keeps the
single run's as one draw.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots via
   H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling and
   Control 5(1):121–130, 2025, Sections 3.3, 5 and 6, Table 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from fosmc.config import Scenario
from fosmc.experiments.reproduction.paper import PAPER_TABLE1
from fosmc.metrics import DEFAULT_BAND
from fosmc.plots import SHORT_NAMES

__all__ = ["CLAIMS", "NOT_DISCRIMINATING", "TIE", "TIE_RTOL", "VERDICTS", "Claim", "Comparison", "evaluate_claims",
           "explanations", "fmt", "less", "merge_distribution", "verdict", "word"]

#: Two numbers closer than this (relative to the larger) are indistinguishable: a claim
#: resting on such a difference is not supported, whichever way the last digits fall.
TIE_RTOL = 0.01
TIE = "tie"
#: Claim (g)'s verdict when the Δ = 0 run satisfies (3.9) as well.
NOT_DISCRIMINATING = "does not discriminate"
#: Every verdict, in the order the report counts them.
VERDICTS = ("holds", "partly", "does not hold", "no measurable difference", NOT_DISCRIMINATING, "not evaluated")
#: Verdicts that support a claim (only "holds"; "partly" supports part of it).
SUPPORT = ("holds",)

E, D, P = "ntsmc", "proposed_delta0", "proposed"

#: The error channels: key suffix, symbol, unit, index into the band.
CHANNELS = (("y", "χ̄₁", "m", 0), ("theta", "χ̄₂", "rad", 1))


def verdict(checks: Sequence[bool | str | None]) -> str:
    """The verdict of a claim from its comparisons (True, False, :data:`TIE` or None each)."""
    if not checks or any(c is None for c in checks):
        return "not evaluated"
    if all(c is True for c in checks):
        return "holds"
    if all(c == TIE for c in checks):
        return "no measurable difference"
    if not any(c is True for c in checks):
        return "does not hold"
    return "partly"


def less(a: float, b: float) -> bool | str | None:
    """a < b (True/False); :data:`TIE` when they differ by at most TIE_RTOL; None when either is NaN.

    Infinities (a time that never comes, e.g. a run that never settles) compare as numbers:
    ``less(5.0, inf)`` is True. Two equal infinities are a :data:`TIE` (neither run gets
    there: no measurable difference). The result is a bool *or* a string: test it with
    ``is True``, never by truthiness (``TIE`` is truthy).
    """
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return None
    if math.isinf(a) or math.isinf(b):  # the relative tie test below would read inf <= inf
        return TIE if a == b else bool(a < b)
    if abs(a - b) <= TIE_RTOL * max(abs(a), abs(b)):
        return TIE
    return bool(a < b)


def word(ok: bool | str | None, yes: str, no: str) -> str:
    """How a comparison reads in the evidence lines."""
    if ok is None:
        return "n/a"
    if ok == TIE:
        return f"indistinguishable (within {100 * TIE_RTOL:g} %)"
    return yes if ok else no


def fmt(x: float, digits: int = 4) -> str:
    """A number for prose: 4 significant digits, ∞ and "n/a" spelled out."""
    x = float(x)
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "∞ (never)" if x > 0 else "−∞"
    return f"{x:.{digits}g}"


# ---------------------------------------------------------------------------- the table
@dataclass(frozen=True)
class Comparison:
    """``quantity`` of run ``lower`` should be below that of run ``than``.

    ``quantity`` is ``l2`` (Table 1's L², per channel), ``fluct``, ``reach``, ``settle`` (per
    channel, from :func:`fosmc.experiments.reproduction.analysis.measures`) or ``tv`` (total variation of
    both wheel torques, one number). ``text`` is the evidence line, formatted with ``sym``,
    ``unit``, ``band`` (the channel's), ``A`` (the value of ``lower``), ``B`` (of ``than``),
    ``name_b`` (short name of ``than``), ``t_s`` and ``word`` (``yes`` / ``no`` / a tie).
    """

    quantity: str
    lower: str
    than: str
    yes: str
    no: str
    text: str

    @property
    def per_channel(self) -> bool:
        return self.quantity != "tv"


@dataclass(frozen=True)
class Claim:
    """One claim: its text, source, measure, and groups of comparisons.

    Each group is expanded channel by channel (``y`` first, then ``theta``), its comparisons
    in order within a channel. ``notes`` are extra evidence lines (formatted like a
    comparison's text, with ``tv_<key>`` for the total variations). ``kind`` ``"hinf"``
    evaluates the inequality (3.9) instead of comparisons.
    """

    id: str
    claim: str
    source: str
    measure: str
    groups: tuple[tuple[Comparison, ...], ...] = ()
    notes: tuple[str, ...] = ()
    kind: str = "compare"


_FLUCT = "fluctuation of {sym}̇"
#: The effort behind a ranking against the existing controller (an evidence line, not a comparison).
_EFFORT = ("effort behind it: peak |τ| proposed {peak_proposed} N·m vs existing {peak_ntsmc} N·m; ∫‖τ‖² dt "
           "{energy_proposed} vs {energy_ntsmc} N²·m²·s; TV[τ_R] + TV[τ_L] {tv_proposed} vs {tv_ntsmc} N·m "
           "(§1: the transient and the steady state apart, and NTSMC at matched effort)")
CLAIMS: tuple[Claim, ...] = (
    Claim("a", "The proposed controller has the lowest L² norm of the position tracking errors, in both channels.",
          "Table 1 and the text around it",
          "L² norm (5.1) of χ̄₁ and χ̄₂ over the whole horizon; four comparisons.",
          ((Comparison("l2", P, E, "lower", "not lower", "L²[{sym}]: proposed {A} {unit} vs {name_b} {B} {unit} — {word}"),
            Comparison("l2", P, D, "lower", "not lower", "L²[{sym}]: proposed {A} {unit} vs {name_b} {B} {unit} — {word}")),),
          notes=(_EFFORT,)),
    Claim("b", "Without the H∞ term (Δ = 0) the errors are larger and fluctuate much more.",
          "Section 5, on Figures 1 and 2",
          "L² in both channels, and fluctuation = RMS of the velocity tracking error χ̄̇ after the settling window "
          "t ≥ t_s (t_s = {t_s} s); four comparisons.",
          ((Comparison("l2", P, D, "worse", "not worse", "L²[{sym}]: Δ = 0 {B} {unit} vs proposed {A} {unit} — {word}"),),
           (Comparison("fluct", P, D, "more", "not more",
                       _FLUCT + " (RMS of the velocity error, t ≥ {t_s} s): Δ = 0 {B} vs proposed {A} {unit}/s — {word}"),))),
    Claim("c", "The proposed controller's errors converge with fewer fluctuations than the existing controller's.",
          "Section 5, on Figures 1 and 2", "fluctuation as in (b); two comparisons.",
          ((Comparison("fluct", P, E, "fewer", "not fewer",
                       _FLUCT + " (t ≥ {t_s} s): proposed {A} vs existing {B} {unit}/s — {word}"),),),
          notes=(_EFFORT,)),
    Claim("d", "The proposed controller reaches the desired trajectory in less time than the existing controller "
          "(shorter reaching time).", "Section 5 on Figure 3; Section 6",
          "reaching time = first time |χ̄_i| ≤ band_i; settling time = time after which |χ̄_i| stays ≤ band_i; "
          "band = ({band_y} m, {band_theta} rad); four comparisons against NTSMC.",
          ((Comparison("reach", P, E, "sooner", "not sooner",
                       "time at which |{sym}| first enters ±{band} {unit}: proposed {A} s vs existing {B} s — {word}"),
            Comparison("settle", P, E, "sooner", "not sooner",
                       "time at which |{sym}| stays in ±{band} {unit}: proposed {A} s vs existing {B} s — {word}")),),
          notes=(_EFFORT,)),
    Claim("e", "The existing controller has a lower L² than the proposed controller with Δ = 0 (Table 1's middle row "
          "is its worst).", "Table 1", "L² in both channels; two comparisons.",
          ((Comparison("l2", E, D, "lower", "not lower", "L²[{sym}]: existing {A} {unit} vs Δ = 0 {B} {unit} — {word}"),),)),
    Claim("f", "The H∞ term gives less chattering in the control input.", "Section 3.3",
          "total variation Σ|τ_{{n+1}} − τ_n| of both wheel torques over the horizon (grid-dependent; all runs share "
          "h); one comparison, proposed against Δ = 0.",
          ((Comparison("tv", P, D, "less", "not less", "total variation of the wheel torques, TV[τ_R] + TV[τ_L]: "
                       "proposed {A} N·m vs Δ = 0 {B} N·m — {word}"),),),
          notes=("(for reference, existing controller: {tv_ntsmc} N·m)",)),
    Claim("g", "The closed loop satisfies the H∞ tracking performance (3.9).", "Section 3.3, eq. (3.9); Theorem 4.1",
          "both sides of (3.9) on the proposed run, P = QA/2, π = attenuation level, g₃ = ‖Tᵀτ_d‖, with each initial "
          "form of D^(α+1) (the raw form's r(0) inflates the right side, see §4.5); two comparisons. As a contrast, "
          "the same bound on the Δ = 0 run, and each without its rᵀ(0)M̄(0)r(0) term: a bound the controller without "
          "the H∞ term meets as well does not discriminate, and is not counted as support.",
          kind="hinf"),
)


def _value(quantity: str, key: str, channel: str | None, table: dict, meas: dict) -> float:
    nan = float("nan")
    if quantity == "l2":
        return table.get(key, {}).get(f"l2_{channel}", nan)
    if quantity == "tv":
        return meas.get(key, {}).get("tv_total", nan)
    return meas.get(key, {}).get(f"{quantity}_{channel}", nan)


def _hinf_line(label: str, h: dict) -> str:
    free = h["chi_term"] + h["disturbance_term"]
    return (f"{label}: left ∫χ̄ᵀPχ̄ dt = {fmt(h['lhs'])}; right = {fmt(h['rhs'])} "
            f"(rᵀ(0)M̄(0)r(0) = {fmt(h['r_term'])}, χ̄ᵀ(0)Qχ̄(0) = {fmt(h['chi_term'])}, "
            f"π²∫‖g₃‖² dt = {fmt(h['disturbance_term'])}); left/right = {fmt(h['ratio'])} — "
            f"{'holds' if h['holds'] else 'violated'}; without rᵀ(0)M̄(0)r(0) the right side is {fmt(free)}: "
            f"{'still holds' if h['lhs'] <= free else 'violated'}")


def _hinf_evidence(hinf: dict, derivative: dict) -> tuple[list, list[str], bool | None]:
    """The (3.9) checks of the proposed runs, their evidence lines, and whether Δ = 0 meets the bound too."""
    checks, lines = [], []
    forms = (("proposed", derivative["scenario_form"]), (derivative.get("other_key"), derivative["other_form"]))
    for key, form in forms:
        h = hinf.get(key) if key else None
        if h is None or math.isnan(h["lhs"]):
            checks.append(None)
            lines.append(f"{form} derivative: the run did not complete")
            continue
        checks.append(bool(h["holds"]))
        lines.append(_hinf_line(f"{form} derivative", h))
    contrast = hinf.get("proposed_delta0")
    if contrast is None or math.isnan(contrast["lhs"]):
        return checks, lines, None
    lines.append(_hinf_line(f"contrast, Δ = 0 ({derivative['scenario_form']})", contrast)
                 + (": the bound holds without the H∞ term too, so it does not tell the controllers apart"
                    if contrast["holds"] else ": violated without the H∞ term, which the proposed run meets"))
    return checks, lines, bool(contrast["holds"])


def evaluate_claims(table: dict, meas: dict, hinf: dict, derivative: dict,
                    claims: Sequence[Claim] = CLAIMS) -> list[dict]:
    """Each claim with its measure, evidence lines and verdict (JSON-compatible dicts).

    ``table`` maps run keys to Table 1 metrics (``l2_y``, ...), ``meas`` to
    :func:`~fosmc.experiments.reproduction.analysis.measures`, ``hinf`` to
    :func:`~fosmc.experiments.reproduction.analysis.hinf_inequality`; ``derivative`` names the two
    derivative forms and the key of the other form's run.
    """
    t_s = meas[P]["settle_window_s"] if P in meas else float("nan")
    common = {"t_s": fmt(t_s), "band_y": f"{DEFAULT_BAND[0]:g}", "band_theta": f"{DEFAULT_BAND[1]:g}"}
    out = []
    for claim in claims:
        contrast = None
        if claim.kind == "hinf":
            checks, lines, contrast = _hinf_evidence(hinf, derivative)
        else:
            checks, lines = [], []
            for group in claim.groups:
                per_channel = all(c.per_channel for c in group)
                for channel in (CHANNELS if per_channel else ((None, "", "", 0),)):
                    ch, sym, unit, k = channel
                    for c in group:
                        a, b = _value(c.quantity, c.lower, ch, table, meas), _value(c.quantity, c.than, ch, table, meas)
                        ok = less(a, b)
                        checks.append(ok)
                        lines.append(c.text.format(sym=sym, unit=unit, band=f"{DEFAULT_BAND[k]:g}", A=fmt(a), B=fmt(b),
                                                   name_b=SHORT_NAMES.get(c.than, c.than), word=word(ok, c.yes, c.no),
                                                   **common))
            tv = {f"tv_{key}": fmt(_value("tv", key, None, table, meas)) for key in (E, D, P)}
            tv |= {f"peak_{key}": fmt(table.get(key, {}).get("peak_torque", math.nan), 3) for key in (E, D, P)}
            tv |= {f"energy_{key}": fmt(table.get(key, {}).get("control_energy", math.nan), 3) for key in (E, D, P)}
            lines += [note.format(**common, **tv) for note in claim.notes]
        v = verdict(checks)
        if claim.kind == "hinf" and v == "holds" and contrast is True:
            v = NOT_DISCRIMINATING
        out.append({"id": claim.id, "claim": claim.claim, "source": claim.source,
                    "measure": claim.measure.format(**common), "evidence": lines, "verdict": v})
    return out


def merge_distribution(claims: list[dict], over: Mapping | None) -> list[dict]:
    """The claims with their verdicts over a distribution of runs, where one exists.

    ``over`` is the ``"claims_over_draws"`` entry of a report section's data
    (:func:`fosmc.experiments.regimes.claims.ClaimsResult.summary`): ``{"scenario", "draws",
    "claims": {id: {"verdict", "verdicts", "comparisons"}}}``. Each claim it covers gets
    ``verdict`` = the verdict over the draws, ``single_run_verdict`` = the one-run verdict
    (Table 1's run, one draw), ``basis`` = "N draws" and ``distribution`` = its entry; a claim
    it does not cover keeps its verdict with ``basis`` = "one run". Returns new dicts.
    """
    out = []
    by_id = dict((over or {}).get("claims") or {})
    for c in claims:
        c = {**c, "single_run_verdict": c.get("single_run_verdict", c["verdict"])}
        entry = by_id.get(c["id"])
        if entry is not None:
            c.update(verdict=entry["verdict"], basis=f"{over['draws']} draws", distribution=entry)
        else:
            c.update(basis="one run")
        out.append(c)
    return out


def explanations(table: dict, meas: dict, derivative: dict, scenario: Scenario, claims: list[dict]) -> list[str]:
    """Plain remarks on what may explain claims that do not hold (computed from the runs and gains)."""
    notes = []
    verdicts = {c["id"]: c["verdict"] for c in claims}
    failing = [k for k, v in verdicts.items() if v in ("does not hold", "partly", "no measurable difference")]
    if not failing:
        return notes
    notes.append("The paper gives no gains, α, network settings, disturbance or initial errors (they are \"taken "
                 "from [24]\"); ours are stated in the scenario and chosen by one documented procedure for every "
                 "controller (docs/reproduction.md). The paper's ordering depends on such choices, which it does "
                 "not report.")
    prop, d0 = table.get("proposed"), table.get("proposed_delta0")
    if {"a", "b", "e", "f"} & set(failing) and prop and d0:
        c = scenario.controller
        p1, A, Q = np.array(c.P1, dtype=float), np.array(c.A, dtype=float), np.array(c.Q, dtype=float)
        share_r = 1.0 / (2.0 * c.attenuation**2 * p1)  # r/(2π²) against P₁r
        share_q = Q / (p1 * A)  # Qχ̄ against P₁Aχ̄, the part of P₁r that grows with χ̄
        diff = [abs(prop[f"l2_{ch}"] - d0[f"l2_{ch}"]) / prop[f"l2_{ch}"] for ch in ("y", "theta")]
        notes.append(f"The H∞ term Δ = Qχ̄ + r/(2π²) is small beside P₁r with these gains: r/(2π²) adds "
                     f"{100 * share_r[0]:.3g} % / {100 * share_r[1]:.3g} % (y / Θ channel) to P₁r, and Qχ̄ is "
                     f"{100 * share_q[0]:.3g} % / {100 * share_q[1]:.3g} % of P₁Aχ̄. Removing it (Δ = 0) changes L² by "
                     f"{100 * diff[0]:.3g} % (χ̄₁) and {100 * diff[1]:.3g} % (χ̄₂), so the comparisons between the "
                     "proposed controller and Δ = 0 are decided by small differences. The paper's large gap (Table 1: "
                     f"{PAPER_TABLE1['proposed_delta0']['l2_y']:g} m with Δ = 0 against "
                     f"{PAPER_TABLE1['proposed']['l2_y']:g} m with it) would need gains for which Δ is a large "
                     "part of the control.")
    P = meas.get("proposed")
    O = meas.get(derivative.get("other_key") or "", {})
    limit = scenario.actuator.torque_limit
    if P is not None and limit is not None and not math.isnan(P["saturated"]) and P["saturated"] > 0:
        form = derivative["scenario_form"]
        other_sat = O.get("saturated", float("nan"))
        line = (f"The proposed controller's commanded torque exceeds the {limit:g} N·m limit in "
                f"{100 * P['saturated']:.3g} % of the samples ({form} derivative; "
                f"{100 * other_sat:.3g} % with the {derivative['other_form']} form), so the actuator limit, "
                "not the control law, shapes those stretches of the run.")
        if scenario.controller.derivative.initial == "none":
            line += (f" With the raw derivative r(0) carries h^(−α−1)·χ̄(0): ‖r(0)‖ = {fmt(P['r0'])} against "
                     f"{fmt(O.get('r0', float('nan')))} with the initial-corrected form.")
        notes.append(line)
    other = derivative.get("other_key")
    if other and other in table and prop:
        b = table[other]
        notes.append(f"With the {derivative['other_form']} derivative the proposed controller gives L² = "
                     f"{fmt(b['l2_y'])} m / {fmt(b['l2_theta'])} rad (scenario's form: {fmt(prop['l2_y'])} m / "
                     f"{fmt(prop['l2_theta'])} rad); see the derivative check (§4.1).")
    for key in ("proposed_integer", "proposed_no_nn"):
        if key in table and prop:
            row = table[key]
            if less(row["l2_y"], prop["l2_y"]) is True and less(row["l2_theta"], prop["l2_theta"]) is True:
                what = "integer-order surface" if key == "proposed_integer" else "controller without the network"
                notes.append(f"The ablation with the {what} has a lower L² in both channels ({fmt(row['l2_y'])} m / "
                             f"{fmt(row['l2_theta'])} rad) than the full proposed controller: in this scenario that "
                             f"piece does not help tracking.")
    return notes



