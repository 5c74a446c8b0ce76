"""The report section "Beyond the chart": full-pose tracking of plane paths the paper's chart cannot follow.

The paper's controller works in the chart χ = [y, Θ], singular wherever the robot drives along
x; a circle or a figure-eight crosses that set twice a lap. fosmc's pose task tracks such
paths in (x, y, Θ) (docs/pose.md) with three controllers: Kanayama's law with a PD velocity
loop (``kanayama_pd``), Fierro & Lewis' backstepping (``backstepping``) and the paper's FO-SMC
moved to the velocity layer (``pose_fosmc``, fosmc's extension of the paper). This section runs
them on the shipped ``circle`` and ``lemniscate`` scenarios (the paper's robot, disturbance and
mismatch, rubber grip, the traction scenario's 1.2 N·m limit, gains from ``fosmc tune``):

1. on fosmc's model over the whole horizon: the RMS and largest position error after the
   transient, the heading and cross-track errors, the peak torque and the peak share of the
   tyre grip the wheels need (:func:`fosmc.metrics.pose_summary`), with the paths in the
   plane and the errors against time;
2. on MuJoCo with rubber grip over the first :data:`MUJOCO_FINAL` s, where the torque is
   largest (the robot starts at rest, off the path): whether a wheel loses traction, the peak
   share of friction used, and how far MuJoCo's position error lies from the model's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fosmc.config import load_scenario
from fosmc.experiments.reproduction.sections import context_value, numbers_section
from fosmc.metrics import DEFAULT_POSE_SETTLE, pose_summary
from fosmc.simulation import simulate

__all__ = ["section", "compute", "markdown", "figures", "SCENARIOS", "CONTROLLERS", "MUJOCO_FINAL"]

#: The shipped plane-path scenarios of the section.
SCENARIOS = ("circle", "lemniscate")
#: The pose controllers, in the table's order.
CONTROLLERS = ("kanayama_pd", "backstepping", "pose_fosmc")
#: Horizon of the MuJoCo runs, s: it covers the start from rest, where the torque and grip peak.
MUJOCO_FINAL = 3.0
_LABEL = {"kanayama_pd": "Kanayama + PD", "backstepping": "Backstepping (Fierro & Lewis)",
          "pose_fosmc": "FO-SMC on the velocity layer (fosmc)"}
_RECORD = ("x", "pose_d", "pose_error", "position_error", "cross_track", "tau", "grip_used")


def _row(result) -> dict:
    m = pose_summary(result)
    return {key: float(m[key][0]) for key in ("rms_position", "max_position", "rms_heading", "rms_cross_track",
                                              "max_cross_track", "peak_torque", "peak_grip", "l2_x", "l2_y",
                                              "l2_theta", "control_energy")} | {
        "tv": float(m["chattering_right"][0] + m["chattering_left"][0]),  # TV[τ_R] + TV[τ_L], as the report's (f)
        "ok": bool(result.success[0]), "message": result.message[0]}


def compute(context: Any = None) -> dict:
    """Every number of the section, and the series its figures draw (under ``"series"``, not JSON).

    Parameters
    ----------
    context : dict or object, optional
        ``quick``: the model runs 6 s long, the MuJoCo runs 0.5 s.
    """
    quick = bool(context_value(context, "quick", False))
    data: dict[str, Any] = {"quick": quick, "labels": dict(_LABEL), "scenarios": {}}
    series: dict[str, Any] = {}
    for name in SCENARIOS:
        base = load_scenario(name)
        if quick:
            base = base.replace({"time.final": 6.0})
        final = base.time.final
        settle = min(DEFAULT_POSE_SETTLE, 0.5 * final)
        mj_final = 0.5 if quick else MUJOCO_FINAL
        mujoco = base.replace({"plant.kind": "mujoco", "time.final": mj_final})
        short = base.replace({"time.final": mj_final})
        rows = {}
        for c in CONTROLLERS:
            model = simulate(base, c, record=_RECORD)
            row = _row(model)
            physics = simulate(mujoco, c, record=("x", "position_error", "traction", "wheel_slip"))
            early = simulate(short, c, record=("x", "position_error", "grip_used"))
            gap = np.abs(physics["position_error"][:, 0] - early["position_error"][:, 0])
            row["mujoco"] = {"ok": bool(physics.success[0]), "message": physics.message[0],
                             "lost_traction": "traction" in physics.message[0] and not physics.success[0],
                             "peak_traction": float(np.nanmax(physics["traction"])),
                             "peak_grip_model": float(np.nanmax(early["grip_used"])),
                             "peak_wheel_slip": float(np.nanmax(np.abs(physics["wheel_slip"]))),
                             "position_gap": float(np.nanmax(gap))}
            rows[c] = row
            series.setdefault(name, {})[c] = model
        p = base.reference.path
        data["scenarios"][name] = {
            "final_s": final, "settle_s": settle, "mujoco_final_s": mj_final, "rows": rows,
            "path": p.model_dump(mode="json"), "torque_limit": base.actuator.torque_limit,
            "grip": base.plant.wheel_friction, "offset": list(base.initial.offset),
            "best_rms_position": min(CONTROLLERS, key=lambda c: rows[c]["rms_position"]),
        }
    data["series"] = series
    return data


def _path_text(name: str, s: dict) -> str:
    p = s["path"]
    if p["kind"] == "circle":
        return f"a circle of radius {p['radius']:g} m at {p['speed']:.3g} m/s"
    if p["kind"] == "lemniscate":
        return f"Gerono's lemniscate {2 * p['half_width']:g} m × {p['half_width']:g} m in {p['period']:g} s"
    return p["kind"]


def markdown(data: dict) -> str:
    """The section's Markdown from :func:`compute`'s numbers (figures referenced by file name)."""
    lab = data["labels"]
    lines = ["## Beyond the chart: full pose on a plane path", ""]
    lines += [
        "The paper's controller works in the chart χ = [y, Θ], which is singular wherever the robot drives "
        "along the x-axis: it cannot follow a circle or a figure-eight, which cross that set twice a lap. fosmc's "
        "pose task (docs/pose.md) tracks a time-parameterised path p_d(t) = (x_d, y_d) in full pose at every "
        "heading: Kanayama's velocity law turns the pose error in the robot frame into ν_c = [v_c, ω_c], and a "
        "dynamic layer makes the robot's ν follow it — a PD loop (Kanayama + PD), computed torque by "
        "backstepping (Fierro & Lewis 1997), or the paper's H∞-based adaptive FO-SMC moved to the velocity "
        "error (`pose_fosmc`, fosmc's extension of the paper: its surface on ζ = ∫e_ν, r = D^α e_ν + e_ν + "
        "A∫e_ν, with the H∞ term and the RBF network). The scenarios keep the paper's robot, mismatch, "
        "friction and disturbance, and add rubber grip and the traction scenario's torque limit; every "
        "controller's gains come from the same tuning procedure (`fosmc tune`).",
        "",
    ]
    for name, s in data["scenarios"].items():
        off = s["offset"]
        lines += [f"### `{name}`: {_path_text(name, s)}", "",
                  f"The robot starts at rest, {float(np.hypot(off[0], off[1])):g} m from the path's start and "
                  f"{abs(off[2]):g} rad off its heading, with a {s['torque_limit']:g} N·m wheel-torque limit and "
                  f"grip μ = {s['grip']:g}. "
                  f"Errors after the first {s['settle_s']:g} s (the transient) of {s['final_s']:g} s on fosmc's "
                  f"model; MuJoCo over the first {s['mujoco_final_s']:g} s, where the torque and grip peak.", "",
                  "| controller | RMS ‖p_d − p‖ (m) | max ‖p_d − p‖ (m) | RMS e_θ (rad) | RMS cross-track (m) | "
                  "peak \\|τ\\| (N·m) | ∫‖τ‖² dt (N²·m²·s) | TV[τ_R] + TV[τ_L] (N·m) | peak grip used (model) | "
                  "MuJoCo: outcome | peak grip used (MuJoCo) | max \\|MuJoCo − model\\| position error (m) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for c, r in s["rows"].items():
            mj = r["mujoco"]
            outcome = "kept its grip" if mj["ok"] else mj["message"]
            status = "" if r["ok"] else f" ({r['message']})"
            lines.append(f"| {lab[c]}{status} | {r['rms_position']:.3g} | {r['max_position']:.3g} | "
                         f"{r['rms_heading']:.3g} | {r['rms_cross_track']:.3g} | {r['peak_torque']:.3g} | "
                         f"{r['control_energy']:.3g} | {r['tv']:.3g} | "
                         f"{r['peak_grip']:.2f} | {outcome} | {mj['peak_traction']:.2f} | {mj['position_gap']:.2g} |")
        best = s["best_rms_position"]
        held = all(r["mujoco"]["ok"] for r in s["rows"].values())
        rows = s["rows"]
        others = [c for c in rows if c != best]
        energy = ", ".join(f"{rows[c]['control_energy']:.3g}" for c in others)
        tv = ", ".join(f"{rows[c]['tv']:.3g}" for c in others)
        effort = (f"at ∫‖τ‖² dt {rows[best]['control_energy']:.3g} N²·m²·s and TV {rows[best]['tv']:.3g} N·m "
                  f"(against {energy} and {tv} for {' and '.join(lab[c] for c in others)})")
        lines += ["", f"Smallest RMS position error after the transient, at the shipped gains on this one run: "
                      f"{lab[best]} ({rows[best]['rms_position']:.3g} m), {effort}. "
                  + ("On MuJoCo no wheel loses traction: the largest share of friction used is "
                     f"{max(r['mujoco']['peak_traction'] for r in s['rows'].values()):.2f}."
                     if held else "On MuJoCo a wheel loses traction (see the outcome column)."), ""]
    lines += ["These are single runs at the shipped gains, each tuned by `fosmc tune` on its own: they show "
              "that every controller follows the paths, not which is best. `fosmc tournament` answers that, "
              "tuning the three with one budget and scoring them on held-out draws at their effort "
              "(docs/tournament.md).", "",
              "![The paths in the plane](pose_paths.png)", "",
              "*The reference path (wide, faint) and each controller's path in the plane, from the start off the "
              "path; the square marks the robot at t = 0.*", "",
              "![Position and heading errors](pose_errors.png)", "",
              "*The position error ‖p_d − p‖ (log scale) and the heading error e_θ against time, per scenario and "
              "controller (fosmc's model).*", ""]
    return "\n".join(lines)


def figures(data: dict, folder: Path) -> list[Path]:
    """``pose_paths.png`` and ``pose_errors.png`` from :func:`compute`'s series."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fosmc.palette import REFERENCE, line_style
    from fosmc.plots import save_figure

    lab, runs = data["labels"], data["series"]
    out: list[Path] = []
    fig, axes = plt.subplots(1, len(runs), figsize=(5.2 * len(runs), 4.6), layout="constrained")
    for ax, (name, results) in zip(np.atleast_1d(axes), runs.items()):
        first = next(iter(results.values()))
        ref = first["pose_d"][:, 0]
        ax.plot(ref[:, 0], ref[:, 1], color=REFERENCE, lw=4.0, alpha=0.2, label="reference path")
        for c, res in results.items():
            x = res["x"][:, 0]
            ax.plot(x[:, 0], x[:, 1], lw=1.2, label=lab[c], **line_style(c))
        x0 = first["x"][0, 0]
        ax.plot(x0[0], x0[1], "ks", ms=4)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    out += save_figure(fig, folder / "pose_paths", formats=("png",))
    plt.close(fig)

    fig, axes = plt.subplots(2, len(runs), figsize=(5.4 * len(runs), 5.0), sharex="col", layout="constrained")
    axes = np.asarray(axes).reshape(2, len(runs))
    for k, (name, results) in enumerate(runs.items()):
        for c, res in results.items():
            axes[0, k].semilogy(res.t, np.maximum(res["position_error"][:, 0], 1e-6), lw=1.0, label=lab[c],
                                **line_style(c))
            axes[1, k].plot(res.t, res["pose_error"][:, 0, 2], lw=1.0, **line_style(c))
        axes[0, k].set_title(name, fontsize=10)
        axes[0, k].set_ylabel(r"$\|p_d - p\|$ (m)")
        axes[1, k].set_ylabel(r"$e_\theta$ (rad)")
        axes[1, k].set_xlabel("t (s)")
        for ax in axes[:, k]:
            ax.grid(alpha=0.3)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    out += save_figure(fig, folder / "pose_errors", formats=("png",))
    plt.close(fig)
    return out


def section(context: Any = None) -> tuple[str, list[Path], dict]:
    """The markdown of "Beyond the chart", the figures it refers to, and its numbers.

    Parameters
    ----------
    context : dict or object, optional
        ``folder`` (or ``out``): where the figures go (default: the current folder); ``quick``.

    Returns
    -------
    (str, list of Path, dict)
        The markdown, the written figures and every number the markdown states (:func:`compute`
        without its series), which ``markdown(data)`` turns back into the same text.
    """
    return numbers_section(context, compute, figures, markdown)


#: Its MuJoCo runs are its own (serial, in the calling process): the reproduction runs it on a worker.
section.offload = True
