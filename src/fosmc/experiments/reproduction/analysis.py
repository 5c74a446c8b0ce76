"""The reproduction's analysis: figures of merit, the H∞ inequality, the checks, from the saved runs.

:func:`analyse` turns the saved :class:`~fosmc.result.Result` of every run of the plan
(:mod:`fosmc.experiments.reproduction.runplan`) into one JSON-compatible dict: Table 1 beside the paper,
the measures the claims use (:func:`measures`), both sides of (3.9)
(:func:`hinf_inequality`), the derivative, ablation, time-step and integrator checks, the
claims and their verdicts (:mod:`fosmc.experiments.reproduction.paper_claims`) and the scenario's stated
choices (:mod:`fosmc.experiments.reproduction.scenario_text`). The report and the tables are rendered
from this dict alone.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots via
   H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling and
   Control 5(1):121–130, 2025, Section 5, Table 1, eq. (3.9) and (5.1).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.integrate import trapezoid

from fosmc._version import __version__
from fosmc.config import Scenario
from fosmc.experiments.reproduction.paper import MAIN_CONTROLLERS, PAPER_TABLE1, PHASE_SPLIT, STEP_TOLERANCE, TABLE_COLUMNS
from fosmc.experiments.reproduction.paper_claims import evaluate_claims, explanations
from fosmc.experiments.reproduction.runplan import RunOutcome, RunSpec, form_name, other_initial
from fosmc.experiments.reproduction.scenario_text import scenario_choices, scenario_notes
from fosmc.metrics import (DEFAULT_BAND, DEFAULT_SETTLE, control_energy, iae, ise, l2_norm, reaching_time,
                           settling_time, summary)
from fosmc.plots import LABELS as PAPER_LABELS  # row labels as the paper writes them
from fosmc.result import Result

__all__ = ["analyse", "batch_measures", "effort_probe", "hinf_inequality", "measures", "phase_measures",
           "settle_window"]


def settle_window(result: Result) -> float:
    """Start of the post-transient window, s: :data:`fosmc.metrics.DEFAULT_SETTLE`, capped at T/2."""
    horizon = float(result.t[-1] - result.t[0])
    return float(result.t[0]) + min(DEFAULT_SETTLE, 0.5 * horizon)



def measures(result: Result, limit: float | None) -> dict[str, float]:
    """The figures of merit the claims use, for run 0 of ``result``.

    * ``fluct_y``, ``fluct_theta`` — fluctuation: RMS of the velocity error χ̄̇ (what Figure 2
      shows) over t ≥ t_s, t_s = :func:`settle_window`.
    * ``reach_y``, ``reach_theta`` — first time |χ̄_i| enters the band
      :data:`fosmc.metrics.DEFAULT_BAND` ("time to reach the trajectory").
    * ``settle_y``, ``settle_theta`` — time after which |χ̄_i| stays in that band.
    * ``tv_total`` — total variation of both wheel torques (chattering index).
    * ``saturated`` — fraction of samples where a commanded wheel torque exceeds the limit.
    * ``r0`` — ‖r(0)‖ of the recorded sliding variable.
    """
    return batch_measures(result, [limit])[0]


def batch_measures(result: Result, limits: Sequence[float | None]) -> list[dict[str, float]]:
    """:func:`measures` of every run of ``result`` (run b's torque limit ``limits[b]``), one pass per metric.

    A run's values do not depend on its batch (:mod:`fosmc.metrics`).
    """
    t_s = settle_window(result)
    fl = l2_norm(result, "error_rate", t_start=t_s)
    rt = reaching_time(result, DEFAULT_BAND, name="error")
    st = settling_time(result, DEFAULT_BAND)
    s = summary(result)
    out = []
    for b, limit in enumerate(limits):
        m = {"fluct_y": float(fl[b, 0]), "fluct_theta": float(fl[b, 1]),
             "reach_y": float(rt[b, 0]), "reach_theta": float(rt[b, 1]),
             "settle_y": float(st[b, 0]), "settle_theta": float(st[b, 1]),
             "tv_total": float(s["chattering_right"][b] + s["chattering_left"][b])}
        if "tau_command" in result and limit is not None:
            cmd = np.abs(result["tau_command"][:, b])
            m["saturated"] = float(np.mean(np.any(cmd > limit * (1 + 1e-12), axis=-1))) if result.success[b] \
                else float("nan")
        else:
            m["saturated"] = float("nan")
        m["r0"] = float(np.linalg.norm(result["r"][0, b])) if "r" in result else float("nan")
        m["settle_window_s"] = t_s
        out.append(m)
    return out


def phase_measures(result: Result, t_s: float | None = None) -> dict[str, float]:
    """The transient and the steady state of run 0 scored apart, with the effort in each.

    The transient is [0, t_s], the steady state [t_s, T], t_s = :func:`settle_window` unless
    given. Per channel (suffix ``_y``, ``_theta``): ``l2_transient`` (the RMS (5.1) over the
    transient), ``rms_steady``, ``iae_steady`` = ∫|χ̄| dt and ``itae_steady`` = ∫ t|χ̄| dt over
    the steady state, ``transient_share`` and ``first_second_share`` (the fraction of the whole
    horizon's ∫χ̄² dt that falls in the transient, in the first second), ``overshoot`` (the
    largest excursion of χ̄ past zero against the sign of χ̄(0), in the channel's unit; 0 when it
    never crosses) and ``settling`` (time after
    which |χ̄| stays in :data:`fosmc.metrics.DEFAULT_BAND`). The effort: ``peak_torque`` and
    ``energy`` (∫‖τ‖² dt) over each phase (``_transient``, ``_steady``). NaN for a failed run.

    References
    ----------
    .. [1] Åström & Murray, *Feedback Systems*, 2nd ed., 2021, §5.3 (overshoot, settling time,
       integral error criteria).
    """
    t = result.t
    t_s = settle_window(result) if t_s is None else float(t_s)
    out: dict[str, float] = {"t_s": t_s}
    first_second = min(1.0, 0.5 * float(t[-1] - t[0]))
    early = ise(result, t_end=float(t[0]) + first_second)[0] / ise(result)[0]
    nan = float("nan")
    ok = bool(result.success[0])
    e = np.asarray(result["error"][:, 0], dtype=float)
    tr, st = l2_norm(result, t_end=t_s)[0], l2_norm(result, t_start=t_s)[0]
    share = ise(result, t_end=t_s)[0] / ise(result)[0]
    ia = iae(result, t_start=t_s)[0]
    k = t >= t_s - 1e-9 * (t[1] - t[0])
    st_s = settling_time(result, DEFAULT_BAND)[0]
    tau = np.asarray(result["tau"][:, 0], dtype=float)
    for c, ch in enumerate(("y", "theta")):
        sign = np.sign(e[0, c]) or 1.0
        past = -sign * e[:, c]
        out[f"l2_transient_{ch}"] = float(tr[c]) if ok else nan
        out[f"rms_steady_{ch}"] = float(st[c]) if ok else nan
        out[f"iae_steady_{ch}"] = float(ia[c]) if ok else nan
        out[f"itae_steady_{ch}"] = float(trapezoid(t[k] * np.abs(e[k, c]), x=t[k])) if ok else nan
        out[f"transient_share_{ch}"] = float(share[c]) if ok else nan
        out[f"first_second_share_{ch}"] = float(early[c]) if ok else nan
        out[f"overshoot_{ch}"] = float(max(0.0, np.max(past))) if ok else nan
        out[f"settling_{ch}"] = float(st_s[c]) if ok else nan
    out["peak_torque_transient"] = float(np.max(np.abs(tau[~k]))) if ok and (~k).any() else nan
    out["peak_torque_steady"] = float(np.max(np.abs(tau[k]))) if ok else nan
    out["energy_transient"] = float(control_energy(result, t_end=t_s)[0]) if ok else nan
    out["energy_steady"] = float(control_energy(result, t_start=t_s)[0]) if ok else nan
    return out


def effort_probe(table: Mapping[str, dict], labels: Mapping[str, str]) -> dict:
    """The matched-effort probe: NTSMC with scaled gains beside the proposed controller.

    ``table`` maps run keys to Table 1's metrics (the keys ``ntsmc``, ``proposed`` and the
    effort runs ``ntsmc_effort_x<s>``, ``ntsmc_l2_only``). Returns the rows (key, label, L²,
    peak |τ|, ∫‖τ‖², TV of both wheels), ``matched`` — the key of the least-scaled NTSMC run
    whose control energy reaches the proposed controller's (None if none does) — and
    ``ranking_survives``: whether the proposed controller's L² is lower, by more than the tie
    tolerance, than that run's in both channels (None without a matched run).
    """
    from fosmc.experiments.reproduction.paper_claims import less

    keys = ["proposed", "ntsmc"] + sorted((k for k in table if k.startswith("ntsmc_effort_x")),
                                         key=lambda k: float(k.rsplit("x", 1)[1]))
    keys += [k for k in ("ntsmc_l2_only",) if k in table]
    rows = []
    for key in keys:
        if key not in table:
            continue
        r = table[key]
        rows.append({"key": key, "label": labels.get(key, key), "scale": float(key.rsplit("x", 1)[1])
                     if key.startswith("ntsmc_effort_x") else (1.0 if key == "ntsmc" else float("nan")),
                     "l2_y": r["l2_y"], "l2_theta": r["l2_theta"], "peak_torque": r["peak_torque"],
                     "control_energy": r["control_energy"], "tv_total": r["chattering_right"] + r["chattering_left"]})
    target = table.get("proposed", {}).get("control_energy", float("nan"))
    matched = next((row["key"] for row in rows if row["key"].startswith("ntsmc_effort_x")
                    and row["control_energy"] >= target), None)
    survives = None
    if matched is not None:
        m, prop = table[matched], table["proposed"]
        survives = all(less(prop[f"l2_{c}"], m[f"l2_{c}"]) is True for c in ("y", "theta"))
    return {"rows": rows, "matched": matched, "target_energy": target, "ranking_survives": survives}


def hinf_inequality(result: Result, scenario: Scenario) -> dict[str, float]:
    """Both sides of the paper's H∞ condition (3.9) on run 0 of ``result``.

    ``∫₀ᵀ χ̄ᵀ P χ̄ dt ≤ rᵀ(0) M̄(0) r(0) + χ̄ᵀ(0) Q χ̄(0) + π² ∫₀ᵀ ‖g₃‖² dt`` with

    * P = Q A / 2 (from Q A = 2 P in the proof of Theorem 4.1), Q, A, π (the attenuation
      level) from the scenario;
    * M̄(0) = Tᵀ M T at the initial heading, of the *true* robot (nominal × (1 + mismatch));
    * r(0) the recorded sliding variable at t = 0 (with the raw GL derivative it carries the
      h^(−α−1) χ̄(0) term of the first GL sample);
    * g₃(t) = ‖τ̄_gd(t)‖ = ‖Tᵀ(Θ(t)) τ_d(t)‖ on the recorded heading and disturbance.

    Integrals by the trapezoidal rule on the recorded grid. Returns ``lhs``, ``rhs``, its three
    terms ``r_term``, ``chi_term``, ``disturbance_term``, ``ratio`` = lhs/rhs and ``holds``.
    """
    from fosmc.problem import robots
    from fosmc.robot import ChartY

    c = scenario.controller
    Q, A = np.array(c.Q, dtype=float), np.array(c.A, dtype=float)
    P = Q * A / 2.0
    t = result.t
    e = np.asarray(result["error"][:, 0], dtype=float)
    lhs = float(trapezoid(np.sum(P * e * e, axis=-1), x=t))
    theta = np.asarray(result["chi"][:, 0, 1], dtype=float)
    # The true robot as the simulation builds it (fosmc.problem.Problem); friction does not enter M̄ or Tᵀτ_d.
    _, true = robots([scenario])
    chart = ChartY(true, min_abs_sin=scenario.stop.min_abs_sin)
    M0 = chart.reduced_mass(theta[:1])[0]
    r0 = np.asarray(result["r"][0, 0], dtype=float)
    r_term = float(r0 @ M0 @ r0)
    chi_term = float(np.sum(Q * e[0] * e[0]))
    g3 = np.linalg.norm(chart.reduced_disturbance(theta, np.asarray(result["tau_d"][:, 0], dtype=float)), axis=-1)
    pi = float(c.attenuation)
    dist_term = float(pi**2 * trapezoid(g3 * g3, x=t))
    rhs = r_term + chi_term + dist_term
    ok = bool(result.success[0])
    nan = float("nan")
    return {
        "lhs": lhs if ok else nan,
        "rhs": rhs if ok else nan,
        "r_term": r_term if ok else nan,
        "chi_term": chi_term if ok else nan,
        "disturbance_term": dist_term if ok else nan,
        "ratio": lhs / rhs if ok and rhs > 0 else nan,
        "holds": bool(ok and lhs <= rhs),
        "P": P.tolist(),
        "attenuation": pi,
        "r0_norm": float(np.linalg.norm(r0)),
    }



def analyse(
    specs: Sequence[RunSpec],
    base: Scenario,
    results: Mapping[str, Result],
    outcomes: Mapping[str, RunOutcome],
    *,
    quick: bool,
    source: str = "paper",
    scenario_text: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict:
    """Everything the tables and the report show, as one JSON-compatible dict (NaN for failed runs)."""
    by_key = {s.key: s for s in specs}
    nan = float("nan")
    limit = base.actuator.torque_limit
    table: dict[str, dict] = {}
    meas: dict[str, dict] = {}
    for spec in specs:
        res = results.get(spec.key)
        if res is None or not res.all_success:  # a failed run: no metric (they would be NaN anyway)
            table[spec.key] = {k: nan for k, _, _ in TABLE_COLUMNS}
            continue
        s = summary(res)
        table[spec.key] = {k: float(s[k][0]) for k, _, _ in TABLE_COLUMNS}
        if spec.group in ("main", "derivative"):
            meas[spec.key] = measures(res, limit)

    def row(key: str) -> dict:
        spec, out = by_key[key], outcomes.get(key)
        entry = {"key": key, "controller": spec.controller, "label": spec.label, **table[key],
                 "success": bool(out.success) if out else False, "message": out.message if out else "not run"}
        return entry

    rows = []
    for key in MAIN_CONTROLLERS:
        entry = row(key)
        entry["paper_l2_y"] = PAPER_TABLE1[key]["l2_y"]
        entry["paper_l2_theta"] = PAPER_TABLE1[key]["l2_theta"]
        rows.append(entry)

    # Derivative forms
    initial = base.controller.derivative.initial
    other_key = next((s.key for s in specs if s.group == "derivative"), None)
    derivative = {"scenario_form": form_name(initial), "scenario_initial": initial,
                  "other_form": form_name(other_initial(initial)), "other_key": other_key, "rows": []}

    # H∞ inequality on the proposed-family runs that record r, τ_d and χ
    hinf: dict[str, dict] = {}
    for key in ("proposed", other_key, "proposed_delta0"):
        if key and key in results and "tau_d" in results[key] and results[key].all_success:
            hinf[key] = hinf_inequality(results[key], by_key[key].scenario(base))
    for key, form in (("proposed", derivative["scenario_form"]), (other_key, derivative["other_form"])):
        if key is None:
            continue
        m = meas.get(key, {})
        res = results.get(key)
        peak_cmd = float(np.max(np.abs(res["tau_command"][:, 0]))) if res is not None and res.success[0] else nan
        derivative["rows"].append({"key": key, "form": form, **table[key], "peak_command": peak_cmd,
                                   "r0": m.get("r0", nan), "saturated": m.get("saturated", nan),
                                   "hinf_ratio": hinf.get(key, {}).get("ratio", nan)})

    ablations = [{"key": k, "label": by_key[k].label, **table[k]}
                 for k in ("proposed", "proposed_delta0", "proposed_integer", "proposed_no_nn") if k in by_key]

    # The transient and the steady state apart, with the effort in each; and NTSMC at matched effort.
    # The split: the transient window of Figures 1–4 (3 s: every controller has settled by then on
    # `paper`), capped at half the horizon.
    split = min(PHASE_SPLIT, 0.5 * base.time.final)
    phases = {key: phase_measures(results[key], split) for key in MAIN_CONTROLLERS
              if key in results and results[key].all_success}
    effort = effort_probe({k: table[k] for k in table if k in ("proposed", "ntsmc") or by_key[k].group == "effort"},
                          {k: by_key[k].label for k in by_key})

    timestep = []
    for spec in specs:
        if spec.group != "timestep":
            continue
        key = spec.controller
        a, b = table[key], table[spec.key]
        rel = [abs(b[f"l2_{c}"] - a[f"l2_{c}"]) / a[f"l2_{c}"] if a[f"l2_{c}"] > 0 else nan for c in ("y", "theta")]
        ok = None if any(math.isnan(x) for x in rel) else bool(max(rel) <= STEP_TOLERANCE)
        timestep.append({"key": key, "label": PAPER_LABELS.get(key, key), "h": base.time.step,
                         "l2_y_h": a["l2_y"], "l2_theta_h": a["l2_theta"], "l2_y_h2": b["l2_y"],
                         "l2_theta_h2": b["l2_theta"], "rel_y": rel[0], "rel_theta": rel[1], "passes": ok})

    integ = {}
    rk45 = next((s for s in specs if s.key == "proposed_rk45"), None)
    if rk45 is not None:
        rk4_key = "proposed_rk4_short" if "proposed_rk4_short" in by_key else "proposed"
        a, b = results.get(rk4_key), results.get("proposed_rk45")
        horizon = rk45.scenario(base).time.final
        entry = {"rk4_key": rk4_key, "horizon_s": horizon, "full_horizon": math.isclose(horizon, base.time.final),
                 "l2_y_rk4": table[rk4_key]["l2_y"], "l2_theta_rk4": table[rk4_key]["l2_theta"],
                 "l2_y_rk45": table["proposed_rk45"]["l2_y"], "l2_theta_rk45": table["proposed_rk45"]["l2_theta"],
                 "rtol": rk45.scenario(base).time.rtol, "atol": rk45.scenario(base).time.atol,
                 "wall_rk4_s": outcomes[rk4_key].wall_time_s if rk4_key in outcomes else nan,
                 "wall_rk45_s": outcomes["proposed_rk45"].wall_time_s if "proposed_rk45" in outcomes else nan}
        if a is not None and b is not None and a.success[0] and b.success[0]:
            entry["max_chi_diff"] = [float(v) for v in np.max(np.abs(a["chi"][:, 0] - b["chi"][:, 0]), axis=0)]
            entry["max_tau_diff"] = float(np.max(np.abs(a["tau"][:, 0] - b["tau"][:, 0])))
        else:
            entry["max_chi_diff"], entry["max_tau_diff"] = [nan, nan], nan
        for ch in ("y", "theta"):
            ref = entry[f"l2_{ch}_rk4"]
            entry[f"rel_{ch}"] = abs(entry[f"l2_{ch}_rk45"] - ref) / ref if ref > 0 else nan
        integ = entry

    claims = evaluate_claims({k: table[k] for k in table}, meas, hinf, derivative)
    remarks = explanations(table, meas, derivative, base, claims)
    complete = all(o.success for o in outcomes.values()) and len(outcomes) == len(specs)
    runs = []
    for spec in specs:
        scn = spec.scenario(base)
        out = outcomes.get(spec.key)
        runs.append({"key": spec.key, "controller": spec.controller, "group": spec.group, "label": spec.label,
                     "overrides": dict(spec.overrides), "final_s": scn.time.final, "step_s": scn.time.step,
                     "integrator": scn.time.integrator,
                     "derivative": (form_name(scn.controller.derivative.initial)
                                    if spec.controller in ("proposed", "proposed_delta0", "proposed_no_nn") else "—"),
                     "success": bool(out.success) if out else False, "message": out.message if out else "not run",
                     "wall_time_s": out.wall_time_s if out else nan,
                     "cpu_time_s": out.cpu_time_s if out else nan})
    return {
        "title": "Reproduction of Kumar & Chaudhary (2025), Section 5: Table 1 and Figures 1–5",
        "mode": "quick" if quick else "full",
        "complete": complete,
        "fosmc_version": __version__,
        "scenario": {
            "source": str(source), "name": base.name, "description": base.description, "seed": base.seed,
            "final_s": base.time.final, "step_s": base.time.step, "integrator": base.time.integrator,
            "alpha": base.controller.alpha, "derivative_method": base.controller.derivative.method,
            "derivative_initial": initial, "derivative_form": form_name(initial),
            "torque_limit": limit, "band": list(DEFAULT_BAND),
        },
        "choices": scenario_choices(base, scenario_text, overrides),
        "scenario_notes": scenario_notes(scenario_text) if scenario_text else [],
        "table1": rows,
        "runs": runs,
        "table_all": {k: table[k] for k in table},
        "measures": meas,
        "claims": claims,
        "explanations": remarks,
        "phases": phases,
        "effort": effort,
        "checks": {"derivative": derivative, "ablations": ablations, "timestep": timestep, "integrator": integ,
                   "hinf": hinf, "step_tolerance": STEP_TOLERANCE},
        "failed": [{"key": k, "message": o.message} for k, o in outcomes.items() if not o.success],
    }



