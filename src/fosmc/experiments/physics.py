"""The report section "On a physics engine": the controllers on MuJoCo, where wheels must grip.

Three questions, each answered by runs made here (a few seconds in all):

1. **Is fosmc's model right?** The paper scenario on MuJoCo with ample grip (μ = 20): the
   L² of each controller beside the model's, and a figure of the error difference
   χ̄_MuJoCo − χ̄_model.
2. **What happens with a realistic grip?** The same scenario with rubber on a floor
   (μ = 0.8): who loses traction, when, and why (the torque asked for against μ N r_w, and
   the same with the initial-corrected derivative, which separates the raw GL start-up from
   the gains), with a figure of the torque asked and the share of friction used.
3. **Do the paper's claims hold when the wheels must grip?** The ``traction`` scenario
   (torque limit from traction, gains retuned on it): Table 1 on the model and on MuJoCo,
   and the claims checked on both.

MuJoCo runs are short (:data:`MUJOCO_FINAL`) to keep ``fosmc reproduce`` within budget; the
model-plant Table 1 of the traction scenario uses its whole horizon. The full-horizon
MuJoCo table is one command away: ``fosmc simulate traction --plant mujoco``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fosmc.config import load_scenario
from fosmc.experiments.reproduction.sections import context_value, numbers_section
from fosmc.metrics import chattering, control_energy, l2_norm, peak_torque
from fosmc.simulation import simulate

__all__ = ["section", "compute", "markdown", "figures", "MUJOCO_FINAL", "AMPLE_GRIP", "RUBBER_GRIP"]

#: Horizon of the MuJoCo runs in the report, s.
MUJOCO_FINAL = 1.0
#: μ at which no wheel slips (the model's assumption).
AMPLE_GRIP = 20.0
#: μ of rubber on a sealed floor (the traction scenario's).
RUBBER_GRIP = 0.8
_CONTROLLERS = ("ntsmc", "proposed_delta0", "proposed")
_LABEL = {"ntsmc": "Existing controller (NTSMC)", "proposed_delta0": "Proposed with Δ = 0", "proposed": "Proposed"}


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a - b) / b


def _verdict(a: float, b: float) -> str:
    """'yes' when a < b by more than 1 %, 'no' when a > b by more than 1 %, else 'tie (within 1 %)'."""
    if not (np.isfinite(a) and np.isfinite(b)):
        return "n/a (a run failed)"
    if a < 0.99 * b:
        return "yes"
    if a > 1.01 * b:
        return "no"
    return "tie (within 1 %)"


def _stop_time(message: str) -> float:
    """The time a failed run stopped at, from its message ("stopped at t = 0.0010 s: …")."""
    try:
        return float(message.split("t = ")[1].split(" s")[0])
    except (IndexError, ValueError):
        return float("nan")


def compute(context: Any = None) -> dict:
    """Every number of the section, and the series its figures draw (under ``"series"``, not JSON).

    Parameters
    ----------
    context : dict or object, optional
        ``quick``: every run 0.5 s long (the model table included).
    """
    quick = bool(context_value(context, "quick", False))
    final = 0.5 if quick else MUJOCO_FINAL
    data: dict[str, Any] = {"final_s": final, "quick": quick, "labels": dict(_LABEL)}
    series: dict[str, Any] = {}

    # 1. Ample grip: the model is right.
    paper = load_scenario("paper").replace({"time.final": final, "plant.wheel_friction": AMPLE_GRIP})
    mj_paper = paper.replace({"plant.kind": "mujoco"})
    ample = {}
    for name in _CONTROLLERS:
        model = simulate(paper, name, record=("error",))
        physics = simulate(mj_paper, name, record=("error", "lateral_slip"))
        lm, lp = l2_norm(model)[0], l2_norm(physics)[0]
        ample[name] = {"model": lm.tolist(), "mujoco": lp.tolist(), "difference": _rel(lp, lm).tolist(),
                       "lateral_slip": float(np.nanmax(np.abs(physics["lateral_slip"]))),
                       "ok": bool(physics.success[0]), "message": physics.message[0]}
        series.setdefault("agreement", {})[name] = (model.t, physics["error"][:, 0] - model["error"][:, 0])
    data["ample"] = {"mu": AMPLE_GRIP, "rows": ample,
                     "largest_difference": max(abs(v) for r in ample.values() for v in r["difference"])}

    # 2. Realistic grip on the paper scenario.
    rubber = mj_paper.replace({"plant.wheel_friction": RUBBER_GRIP})
    nominal_n = (1 - rubber.plant.caster_share) * rubber.robot.mass * (1 + rubber.mismatch.mass) * 9.81 / 2
    grip_torque = RUBBER_GRIP * nominal_n * rubber.robot.wheel_radius * (1 + rubber.mismatch.wheel_radius)
    rows = {}
    for name in _CONTROLLERS:
        res = simulate(rubber, name, record=("tau", "tau_command", "wheel_slip", "traction"))
        # What the controller asks the floor for where the wheels cannot slip (the model plant).
        asked = simulate(rubber.replace({"plant.kind": "model"}), name, record=("tau",))
        lost = not res.success[0] and "traction" in res.message[0]
        share = float(np.nanmax(res["traction"])) if res.success[0] else float("nan")
        rows[name] = {"ok": bool(res.success[0]), "message": res.message[0], "lost_traction": lost,
                      "stop_s": _stop_time(res.message[0]) if not res.success[0] else None,
                      "peak_asked": float(np.nanmax(np.abs(asked["tau"]))),
                      # a wheel that slid used all the friction there is: |f_t| = μN
                      "peak_friction_share": 1.0 if lost else share}
        series.setdefault("rubber", {})[name] = (asked, res)
    # The cause: the high-gain tuning, or only the raw GL start-up? The proposed controller with the
    # initial-corrected (Caputo) form: how often its command still exceeds the grip, and on MuJoCo.
    caputo = {"controller.derivative.initial": "caputo"}
    cmd = simulate(rubber.replace({"plant.kind": "model", **caputo}), "proposed", record=("tau_command",))
    t, peak = cmd.t, np.max(np.abs(cmd["tau_command"][:, 0]), axis=1)
    first, rest = t < 0.1, (t >= 0.1) & (t < 1.0)
    probe_final = 0.5 if quick else 2.0
    mj_caputo = simulate(rubber.replace({**caputo, "time.final": probe_final}), "proposed", record=("traction",))
    data["rubber"] = {
        "mu": RUBBER_GRIP, "normal_force": nominal_n, "grip_torque": grip_torque,
        "torque_limit": rubber.actuator.torque_limit, "max_wheel_slip": rubber.plant.max_wheel_slip, "rows": rows,
        "caputo": {"over_grip_first_0.1s": float(np.mean(peak[first] > grip_torque)),
                   "over_grip_0.1_to_1s": float(np.mean(peak[rest] > grip_torque)) if rest.any() else None,
                   "peak_command": float(np.max(peak)), "mujoco_final_s": probe_final,
                   "mujoco_ok": bool(mj_caputo.success[0]), "mujoco_message": mj_caputo.message[0],
                   "mujoco_stop_s": None if mj_caputo.success[0] else _stop_time(mj_caputo.message[0])}}

    # 3. The traction scenario: Table 1 on both plants and the claims.
    traction = load_scenario("traction")
    if quick:  # the whole-horizon model table too is cut to the quick horizon
        traction = traction.replace({"time.final": final})
    mj_traction = traction.replace({"time.final": final, "plant.kind": "mujoco"})
    short_model = traction.replace({"time.final": final})
    table = {}
    for name in _CONTROLLERS:
        full = simulate(traction, name, record=("error", "tau"))
        short = l2_norm(simulate(short_model, name, record=("error",)))[0]
        res = simulate(mj_traction, name, record=("error", "traction"))
        mj = l2_norm(res)[0] if res.success[0] else np.full(2, np.nan)
        table[name] = {"model": l2_norm(full)[0].tolist(), "model_short": short.tolist(), "mujoco": mj.tolist(),
                       "peak_torque": float(peak_torque(full)[0]), "control_energy": float(control_energy(full)[0]),
                       "tv_total": float(np.sum(chattering(full)[0])),
                       "peak_friction_share": float(np.nanmax(res["traction"])), "ok": bool(res.success[0]),
                       "message": res.message[0]}
    claims = []
    for other in ("ntsmc", "proposed_delta0"):
        for k in (0, 1):
            a, b = table["proposed"], table[other]
            claims.append({"other": other, "channel": k, "model": _verdict(a["model"][k], b["model"][k]),
                           "mujoco": _verdict(a["mujoco"][k], b["mujoco"][k])})
    data["traction"] = {"mu": traction.plant.wheel_friction, "torque_limit": traction.actuator.torque_limit,
                        "final_s": traction.time.final, "rows": table, "claims": claims}
    data["series"] = series
    return data


def markdown(data: dict) -> str:
    """The section's Markdown from :func:`compute`'s numbers (figures referenced by file name)."""
    final, lab = data["final_s"], data["labels"]
    lines = ["## On a physics engine", ""]
    lines += [
        "Every other number in this report comes from fosmc's own model of the robot, which *assumes* the "
        "wheels never slip. Here the controllers drive an independent MuJoCo robot built from the same "
        "parameters (fosmc.plants.mujoco: a free chassis, two wheels with spin inertia, two sprung "
        "frictionless casters that carry 20 % of the weight; floor friction 0, the grip μ on the wheels), "
        "through the public one-sample loop `fosmc.Tracker`. "
        f"MuJoCo runs here last {final:g} s (`fosmc simulate SCENARIO --plant mujoco` runs the whole horizon).",
        "",
    ]
    a = data["ample"]
    lines += [f"### The paper scenario at ample grip (μ = {a['mu']:g})", "",
              "| controller | L²[χ̄₁] model (m) | MuJoCo | difference | L²[χ̄₂] model (rad) | MuJoCo | difference | max lateral slip (m/s) |",
              "|---|---|---|---|---|---|---|---|"]
    for name, r in a["rows"].items():
        status = "" if r["ok"] else f" ({r['message']})"
        lm, lp, d = r["model"], r["mujoco"], r["difference"]
        lines.append(f"| {lab[name]}{status} | {lm[0]:.4g} | {lp[0]:.4g} | {100 * d[0]:+.2f} % | {lm[1]:.4g} | "
                     f"{lp[1]:.4g} | {100 * d[1]:+.2f} % | {r['lateral_slip']:.2g} |")
    lines.append(f"| **largest \\|difference\\|** |  |  | **{100 * a['largest_difference']:.2f} %** |  |  |  |  |")
    lines += ["", f"With wheels that cannot slip, MuJoCo and the model agree within {100 * a['largest_difference']:.2f} % "
              f"in L² over the first {final:g} s (the remainder: the wheels' spin inertia, which the model leaves out, "
              "and MuJoCo's soft contacts). The model is right where its assumption holds.", "",
              "![MuJoCo minus model tracking error at ample grip](physics_agreement.png)", "",
              "*The tracking error on MuJoCo minus the tracking error on fosmc's model, per controller, at ample "
              "grip.*", ""]

    r = data["rubber"]
    lines += [f"### The paper scenario with rubber on a floor (μ = {r['mu']:g})", "",
              f"The paper scenario's wheel-torque limit is {r['torque_limit']:g} N·m; on this floor a wheel "
              f"carrying {r['normal_force']:.1f} N can pass on μ N r_w = {r['grip_torque']:.2f} N·m before it slides.",
              "", "| controller | outcome on MuJoCo | peak torque asked (N·m) | peak share of friction used |",
              "|---|---|---|---|"]
    for name, row in r["rows"].items():
        outcome = "runs as on the model" if row["ok"] else row["message"]
        lines.append(f"| {lab[name]} | {outcome} | {row['peak_asked']:.3g} | {row['peak_friction_share']:.2f} |")
    failed = [n for n, row in r["rows"].items() if not row["ok"]]
    held = [n for n, row in r["rows"].items() if row["ok"]]
    c = r["caputo"]
    cause = (f"The cause is the gains, tuned against the {r['torque_limit']:g} N·m limit, not only the raw "
             "Grünwald–Letnikov start-up term: with the initial-corrected (Caputo) form, which has no start-up "
             f"spike, the proposed controller's command still exceeds {r['grip_torque']:.2f} N·m in "
             f"{100 * c['over_grip_first_0.1s']:.0f} % of the samples of the first 0.1 s"
             + (f" and {100 * c['over_grip_0.1_to_1s']:.0f} % of [0.1, 1) s" if c["over_grip_0.1_to_1s"] is not None
                else "")
             + f" (model plant; peak {c['peak_command']:.3g} N·m), and on MuJoCo "
             + (f"it too loses traction, at t = {c['mujoco_stop_s']:.3g} s."
                if not c["mujoco_ok"] and c["mujoco_stop_s"] is not None else
                (f"it keeps its grip over {c['mujoco_final_s']:g} s." if c["mujoco_ok"] else
                 f"it stops: {c['mujoco_message']}")))
    lines += ["", "Peak torque: what the controller commands on the model plant (after the limit); share of friction: "
              "on MuJoCo, |f_t| / (μ N) up to the stop; a wheel that lost traction slid, i.e. used all of it (1.00).",
              "",
              (f"{', '.join(lab[n] for n in failed)}: the torque asked exceeds μ N r_w from the first samples, the "
               f"wheels spin and the run is stopped as failed at the first wheel slip beyond "
               f"{r['max_wheel_slip']:g} m/s. " + cause + " " if failed else "No controller loses traction. ")
              + (f"{', '.join(lab[n] for n in held)}: within the grip, runs as on the model." if held else ""), "",
              "![Wheel slip and friction used at rubber grip](physics_traction.png)", "",
              "*Top: the largest wheel torque each controller asks for on the model plant, against the grip "
              "μ N r_w. Bottom: the share of the available friction each uses on MuJoCo, up to the stop (a wheel "
              "slides at 1).*", ""]

    t = data["traction"]
    lines += ["### The traction scenario: Table 1 where the wheels must grip", "",
              f"`traction` is the paper scenario with μ = {t['mu']:g} and a {t['torque_limit']:g} N·m "
              f"limit from traction (each value's reason is in `fosmc/scenarios/traction.toml`), every tuned "
              f"controller retuned on it by `fosmc tune traction`.", "",
              f"| controller | model, {t['final_s']:g} s: L²[χ̄₁] (m) | L²[χ̄₂] (rad) | peak \\|τ\\| (N·m) | "
              f"∫‖τ‖² dt (N²·m²·s) | TV[τ] (N·m) | model, {final:g} s: L²[χ̄₁] | L²[χ̄₂] | MuJoCo, {final:g} s: "
              "L²[χ̄₁] | L²[χ̄₂] | MuJoCo peak friction used | MuJoCo outcome |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, row in t["rows"].items():
        full, short, mj = row["model"], row["model_short"], row["mujoco"]
        outcome = "reached the end" if row["ok"] else row["message"]
        lines.append(f"| {lab[name]} | {full[0]:.4g} | {full[1]:.4g} | {row['peak_torque']:.3g} | "
                     f"{row['control_energy']:.3g} | {row['tv_total']:.3g} | {short[0]:.4g} | {short[1]:.4g} | "
                     f"{mj[0]:.4g} | {mj[1]:.4g} | {row['peak_friction_share']:.2f} | {outcome} |")
    lines += ["", "Claims of the paper (Table 1), checked where the wheels must grip (a difference within 1 % is a "
              "tie; the effort columns above are what each ranking costs):",
              "", f"| claim | model, whole horizon | MuJoCo, {final:g} s |", "|---|---|---|"]
    for cl in t["claims"]:
        col = ("L²[χ̄₁]", "L²[χ̄₂]")[cl["channel"]]
        lines.append(f"| Proposed has a smaller {col} than {lab[cl['other']]} | {cl['model']} | {cl['mujoco']} |")
    lines.append("")
    return "\n".join(lines)


def figures(data: dict, folder: Path) -> list[Path]:
    """``physics_agreement.png`` and ``physics_traction.png`` from :func:`compute`'s series."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fosmc.palette import color, line_style
    from fosmc.plots import save_figure

    lab = data["labels"]
    out: list[Path] = []
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True, layout="constrained")
    for name, (t, d) in data["series"]["agreement"].items():
        axes[0].plot(t, d[:, 0] * 1e3, label=lab[name], **line_style(name))
        axes[1].plot(t, d[:, 1] * 1e3, label=lab[name], **line_style(name))
    axes[0].set_ylabel(r"$\bar\chi_1^{\mathrm{MuJoCo}} - \bar\chi_1^{\mathrm{model}}$ (mm)")
    axes[1].set_ylabel(r"$\bar\chi_2^{\mathrm{MuJoCo}} - \bar\chi_2^{\mathrm{model}}$ (mrad)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(f"MuJoCo − model: tracking error, paper scenario, μ = {data['ample']['mu']:g}")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.6)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    out += save_figure(fig, folder / "physics_agreement", formats=("png",))
    plt.close(fig)

    r = data["rubber"]
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.6), sharex=True, layout="constrained")
    t_max = max(float(asked.t[-1]) for asked, _ in data["series"]["rubber"].values())
    lost = 0
    for k, (name, (asked, res)) in enumerate(data["series"]["rubber"].items()):
        style = line_style(name)
        axes[0].plot(asked.t, np.max(np.abs(asked["tau"][:, 0]), axis=1), label=lab[name], lw=1.2, **style)
        row = r["rows"][name]
        if res.success[0]:
            axes[1].plot(res.t, np.max(res["traction"][:, 0], axis=1), lw=1.2, label=lab[name], **style)
        else:
            # A run stopped at its first sample has no trace: a marker at (stop time, 1) says where it slid,
            # each lost run one step to the right of the previous, so that two stops at one time stay apart.
            t_stop = row["stop_s"] if row["stop_s"] is not None else float(res.t[0])
            axes[1].plot([t_stop + 0.015 * t_max * lost], [1.0], marker=("v", "s", "^")[lost % 3], ms=8, ls="none",
                         color=color(name), label=f"{lab[name]}: lost traction at t = {t_stop:.3g} s")
            lost += 1
    axes[0].axhline(r["grip_torque"], color="k", lw=0.8, ls="--", label=r"grip $\mu N r_w$")
    axes[1].axhline(1.0, color="k", lw=0.8, ls="--", label=r"sliding: $|f_t| = \mu N$")
    axes[0].set_ylabel("max |τ| asked (N·m)")
    axes[0].set_yscale("log")
    axes[1].set_ylabel(r"friction used $|f_t| / (\mu N)$")
    axes[1].set_ylim(0.0, 1.15)
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(f"Paper scenario, μ = {r['mu']:g}: torque asked (model), friction used (MuJoCo)",
                      fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    out += save_figure(fig, folder / "physics_traction", formats=("png",))
    plt.close(fig)
    return out


def section(context: Any = None) -> tuple[str, list[Path], dict]:
    """The markdown of "On a physics engine", the figures it refers to, and its numbers.

    Parameters
    ----------
    context : dict or object, optional
        ``folder`` (or ``out``): where the figures go (default: the current folder);
        ``quick``: every run 0.5 s long (the model table included).

    Returns
    -------
    (str, list of Path, dict)
        The section's markdown (figures referenced by file name), the written figures, and
        every number the markdown states (:func:`compute` without its series), which
        ``markdown(data)`` turns back into the same text.
    """
    return numbers_section(context, compute, figures, markdown)


#: Its MuJoCo runs are its own (serial, in the calling process): the reproduction runs the
#: section on one of its workers beside the others (:func:`fosmc.experiments.reproduction.sections.offloaded`).
section.offload = True
