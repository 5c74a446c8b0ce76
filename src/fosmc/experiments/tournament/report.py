"""Report section "Against the standard methods", and the tournament's files.

:func:`write_outputs` turns a finished tournament (:func:`fosmc.experiments.tournament.run_tournament`)
into its files, next to the study's chunks::

    leaderboard.csv / .parquet   one row per controller × scenario × plant × config × metric
    rankings.csv                 the tuned configurations ranked by J_w at every w of W_GRID
    matched.csv                  the ranking at matched effort
    paired.csv                   each rival against the proposed controller, draw by draw
    trials.csv                   every trial (value, mean L² and Ē, parameters), heldout.csv every held-out run
    tuned_gains_<scenario>.toml  each entrant's tuned gain table, ready to paste into a scenario
    pareto_<scenario>.png        error against effort; tuning_<scenario>.png best-so-far curves
    tournament.md, tournament.json   the section and its numbers

:func:`section` is the provider ``fosmc reproduce`` calls (:mod:`fosmc.experiments.reproduction.sections`):
the tournament at the small :data:`~fosmc.experiments.tournament.REPORT` budget on the
reproduction's scenario and executor, model plant only, without the slow ``nmpc`` (the full
budget, with NMPC and MuJoCo, is ``fosmc tournament``); :func:`run` is ``fosmc tournament``. Every number of the text comes from
the tables written beside it (``tests/test_tournament.py`` checks that they agree).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd

from fosmc import palette
from fosmc.controllers import CONTROLLERS
from fosmc.experiments.tournament import leaderboard as lb
from fosmc.experiments.tournament import (ENTRANTS, FAMILIES, MUJOCO_GRIP, REPORT, W_GRID, Tournament,
                                          TournamentResult, entrant, error_of, family_of, overrides_of,
                                          run_tournament)

__all__ = ["TITLE", "LABELS", "markdown", "run", "section", "summary", "tuned_gain_tables", "write_outputs"]

TITLE = "Against the standard methods"
#: Entrants the reproduction's section leaves out (the full tournament has them): their runs are slow.
REPORT_SKIPS = ("nmpc",)

#: Row labels of the entrants.
LABELS = {
    "proposed": "proposed (H∞ adaptive FOSMC)", "ntsmc": "NTSMC (paper's baseline)", "smc": "SMC, boundary layer",
    "super_twisting": "super-twisting", "ctc_pd": "computed torque + PD", "ctc_pid": "computed torque + PID",
    "lqr": "LQR (scheduled)", "nmpc": "NMPC (CasADi/IPOPT)", "adaptive_nn_smc": "adaptive RBF-NN SMC",
    "pose_fosmc": "pose FOSMC (fosmc's)", "backstepping": "backstepping (Fierro & Lewis)",
    "kanayama_pd": "Kanayama + PD (baseline)",
}


def _g(x, d: int = 3) -> str:
    x = float(x)
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "∞"
    return f"{x:.{d}g}"


def _ci(med, lo, hi, d: int = 3) -> str:
    return f"{_g(med, d)} [{_g(lo, d)}, {_g(hi, d)}]"


def _pct(x) -> str:
    return "n/a" if not np.isfinite(x) else f"{100 * x:.0f} %"


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _channels(result: TournamentResult) -> dict[str, tuple]:
    """Scenario → its family's error channels."""
    return {b.name: tuple(error_of(b)[1]) for b in result.tournament.scenarios}


def _l2_label(data: dict, scenario: str) -> str:
    """The summed L² of a scenario's family: L²₁ + L²₂ on the chart, L²[e_x] + L²[e_y] + L²[e_θ] on full pose."""
    return lb.sum_label(data["channels"][scenario])[0]


def _objective_text(channels, w: str = "w", name: str = "J_w") -> str:
    """The objective written out for a family's channels: ``J_w = L²[χ̄₁] + L²[χ̄₂] + 10⁻³ C + w Ē`` on the chart."""
    return f"{name} = {lb.sum_label(channels)[0].replace('L²₁ + L²₂', 'L²[χ̄₁] + L²[χ̄₂]')} + 10⁻³ C + {w} Ē"


# ============================================================================ numbers
def summary(result: TournamentResult) -> dict[str, Any]:
    """Every table of the section, from the tournament's rows (see :mod:`fosmc.experiments.tournament.leaderboard`)."""
    tour = result.tournament
    w = tour.effort_weight
    reference_of = {b.name: tour.reference_of(b) for b in tour.scenarios}
    channels = _channels(result)
    board = lb.leaderboard(result.heldout, w, channels)
    ranks = lb.rankings(result.heldout, W_GRID if w in W_GRID else tuple(sorted({*W_GRID, w})))
    matched = lb.matched_ranking(result.heldout, reference_of)
    pairs = lb.paired(result.heldout, reference_of, w)
    trials = lb.trial_table(result.trials, w)
    solves = _solve_costs(result)
    return {"leaderboard": board, "rankings": ranks, "matched": matched, "paired": pairs, "trials": trials,
            "curves": lb.tuning_curves(result.trials, w), "reference_of": reference_of, "solves": solves,
            "channels": channels, "family_of": {b.name: family_of(b) for b in tour.scenarios}}


def _solve_costs(result: TournamentResult) -> dict:
    """NMPC's cost per solve, from the rows that carry it (training and held-out model runs)."""
    out = {}
    for phase, rows in (("tuning", result.trials), ("held-out", result.heldout)):
        if "solves" not in rows:
            continue
        part = rows[np.isfinite(rows["solves"].to_numpy(float))]
        if not len(part):
            continue
        for plant, p in part.groupby("plant"):
            n = float(p["solves"].sum())
            out[f"{phase}/{plant}"] = {"solves": int(round(n)), "seconds": float(p["solve_seconds"].sum()),
                                       "per_solve_ms": 1e3 * float(p["solve_seconds"].sum()) / n if n else math.nan,
                                       "median_ms": float(np.median(p["solve_median_ms"])),
                                       "p95_ms": float(p["solve_p95_ms"].max())}
    return out


def tuned_gain_tables(result: TournamentResult, scenario) -> str:
    """Every entrant's tuned gain table for one base scenario, as TOML a user can paste into it."""
    tour = result.tournament
    base = next(b for b in tour.scenarios if b.name == (scenario if isinstance(scenario, str) else scenario.name))
    table = lb.trial_table(result.trials, tour.effort_weight)
    lines = [f"# Gains tuned by `fosmc tournament` for the scenario {base.name!r}: each entrant's best trial of "
             f"{tour.budget.trials} (Optuna TPE, seed {tour.seed}),",
             f"# each trial scored on {tour.budget.draws} training draws of [uncertainty] by "
             f"{_objective_text(error_of(base)[1], f'{tour.effort_weight:g}', 'J')}. Paste a table into a scenario "
             "file to use it.",
             ""]
    sections_done = set()
    for name in tour.entrants_of(base):
        part = table[(table["scenario"] == base.name) & (table["controller"] == name)]
        if not len(part):
            continue
        best = part.sort_values(["value", "trial"], kind="stable").iloc[0]
        params = {c.removeprefix("param."): best[c] for c in part.columns
                  if c.startswith("param.") and np.isfinite(best[c])}
        tuned = base.replace(overrides_of(entrant(name), params))
        section = CONTROLLERS[name].section
        if section is None or section in sections_done:
            continue
        sections_done.add(section)
        lines.append(f"# {name}: trial {int(best['trial'])}, training J = {_g(best['value'], 4)} "
                     f"(L² {_g(best['l2'], 4)}, Ē {_g(best['effort'], 3)})")
        lines.extend(_section_text(tuned.to_toml(), section))
        lines.append("")
    return "\n".join(lines)


def _section_text(text: str, section: str) -> list[str]:
    """The lines of ``[section]`` and its sub-tables in a scenario's TOML text."""
    out, keep = [], False
    for line in text.splitlines():
        if line.startswith("["):
            name = line.strip("[] ").split(".")[0]
            keep = name == section
        if keep and line.strip():
            out.append(line)
    return out


# ============================================================================ figures
def _front(effort: np.ndarray, error: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lower-left Pareto front of points (effort, error): sorted by effort, error strictly falling."""
    order = np.argsort(effort, kind="stable")
    xs, ys, best = [], [], math.inf
    for i in order:
        if np.isfinite(error[i]) and error[i] < best:
            best = error[i]
            xs.append(effort[i])
            ys.append(error[i])
    return np.array(xs), np.array(ys)


def pareto_figure(data: dict, result: TournamentResult, scenario: str, path: Path) -> Path:
    """Error (the family's summed L²) against effort Ē: held-out medians with intervals, tuning trials and fronts."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from fosmc.plots import save_figure

    board, trials = data["leaderboard"], data["trials"]
    fig, ax = plt.subplots(figsize=(9.0, 6.2))
    fig.subplots_adjust(left=0.1, right=0.73, bottom=0.13, top=0.88)
    entrants = result.tournament.entrants_of(next(b for b in result.tournament.scenarios if b.name == scenario))
    marks: list[float] = []  # the held-out markers' error and effort extents: the view is set around them
    spent: list[float] = []
    for name in entrants:
        color = palette.color(name)
        t = trials[(trials["scenario"] == scenario) & (trials["controller"] == name)]
        ok = np.isfinite(t["l2"]) & np.isfinite(t["effort"]) & (t["effort"] > 0)
        ax.scatter(t["effort"][ok], t["l2"][ok], s=7, color=color, alpha=0.25, linewidths=0)
        fx, fy = _front(t["effort"][ok].to_numpy(), t["l2"][ok].to_numpy())
        if fx.size:
            ax.step(fx, fy, where="post", color=color, alpha=0.5, lw=0.9)
        for config, marker, face in (("tuned", "o", color), ("matched", "s", "none")):
            rows = board[(board["scenario"] == scenario) & (board["plant"] == "model") & (board["controller"] == name)
                         & (board["config"] == config)].set_index("metric")
            if not len(rows) or not np.isfinite(rows.loc["l2", "median"]) or not rows.loc["effort", "median"] > 0:
                continue
            x, y = rows.loc["effort"], rows.loc["l2"]
            marks += [v for v in (y["median"], y["lo"], y["hi"]) if np.isfinite(v) and v > 0]
            spent += [v for v in (x["median"], x["lo"], x["hi"]) if np.isfinite(v) and v > 0]
            xerr = [[max(x["median"] - x["lo"], 0)], [max(x["hi"] - x["median"], 0)]] if np.isfinite(x["lo"]) else None
            yerr = [[max(y["median"] - y["lo"], 0)], [max(y["hi"] - y["median"], 0)]] if np.isfinite(y["lo"]) else None
            ax.errorbar(x["median"], y["median"], xerr=xerr, yerr=yerr, fmt=marker, color=color, mfc=face,
                        ms=8 if name == data["reference_of"][scenario] else 6, capsize=2, lw=1,
                        label=f"{_label(name)}" if config == "tuned" else None)
    ref = board[(board["scenario"] == scenario) & (board["plant"] == "model")
                & (board["controller"] == data["reference_of"][scenario]) & (board["config"] == "tuned")]
    ref = ref.set_index("metric")
    w = result.tournament.effort_weight
    ax.set_xscale("log")
    ax.set_yscale("log")
    if marks:  # the markers fill the view; trials far above them (the sampler's misses) are left out of it
        low, high = ax.get_ylim()
        ax.set_ylim(max(low, min(marks) / 1.25), min(high, max(marks) * 3.0))
    if spent:  # a decade either side of the markers' efforts (two decades at least: labelled powers of ten)
        from matplotlib.ticker import NullFormatter

        ax.set_xlim(min(spent) / 10.0, max(spent) * 10.0)
        ax.xaxis.set_minor_formatter(NullFormatter())
    xlim, ylim = ax.get_xlim(), ax.get_ylim()
    if len(ref) and np.isfinite(ref.loc["l2", "median"]) and w > 0:
        # the proposed controller's iso-J_w curve, L² = J − wĒ: points below it beat it at this w
        xs = np.geomspace(*xlim, 400)
        J = ref.loc["l2", "median"] + w * ref.loc["effort", "median"]
        ys = J - w * xs
        keep = ys > ylim[0]
        ax.plot(xs[keep], ys[keep], ls="--", color="0.4", lw=0.8,
                label=f"L² + {w:g} Ē = {data['reference_of'][scenario]}'s J")
    ax.set_xlim(xlim)
    ax.set_ylim(ylim)
    ax.set_xlabel("effort Ē = ∫‖τ‖² dt / (2 τ_max² T)   (log)")
    label, unit = lb.sum_label(data["channels"][scenario])
    ax.set_ylabel(f"{label.replace('L²₁ + L²₂', 'L²[χ̄₁] + L²[χ̄₂]')} ({unit}, log)")
    ax.set_title(f"{scenario}, model plant: error against effort", fontsize=10)
    fig.text(0.1, 0.005, "markers: held-out medians, 95 % intervals (filled: tuned; hollow squares: matched effort); "
             "dots and steps:\ntraining trials and each entrant's front (the view: up to 3× above the markers' intervals, a "
             "decade either side of their efforts)",
             fontsize=7.5, color="0.3")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_figure(fig, path, formats=("png",), dpi=110)  # closes fig
    return path


def tuning_figure(data: dict, result: TournamentResult, scenario: str, path: Path) -> Path:
    """Best-so-far trial value (mean J over the training draws) against the trial number, per entrant."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from fosmc.plots import save_figure

    fig, ax = plt.subplots(figsize=(9.0, 5.0))
    fig.subplots_adjust(left=0.1, right=0.73, bottom=0.12, top=0.88)
    budget = result.tournament.budget
    entrants = result.tournament.entrants_of(next(b for b in result.tournament.scenarios if b.name == scenario))
    for name in entrants:
        if (scenario, name) not in data["curves"]:
            continue
        _, best = data["curves"][(scenario, name)]
        ax.plot(np.arange(1, best.size + 1), best, drawstyle="steps-post",
                lw=1.8 if name == data["reference_of"][scenario] else 1.1,
                label=_label(name), **palette.line_style(name))
    for k in range(1, budget.rounds):
        ax.axvline(k * budget.per_round + 0.5, color="0.9", lw=0.8, zorder=0)
    ax.set_yscale("log")
    ax.set_xlabel(f"trial ({budget.per_round} per round; grey lines: rounds; the first {budget.startup} are random)")
    ax.set_ylabel("best J so far (training draws)")
    ax.set_title(f"{scenario}: tuning curves, {budget.trials} trials × {budget.draws} training draws each", fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_figure(fig, path, formats=("png",), dpi=110)  # closes fig
    return path


# ============================================================================ the text
def _metric(board, scenario, plant, controller, config, metric):
    rows = board[(board["scenario"] == scenario) & (board["plant"] == plant) & (board["controller"] == controller)
                 & (board["config"] == config) & (board["metric"] == metric)]
    return rows.iloc[0] if len(rows) else None


def _cell(board, scenario, plant, controller, config, metric, d: int = 3, ci: bool = True) -> str:
    row = _metric(board, scenario, plant, controller, config, metric)
    if row is None:
        return "—"
    if metric == "failure_rate":
        return _pct(row["median"])
    return _ci(row["median"], row["lo"], row["hi"], d) if ci else _g(row["median"], d)


def _ranking_table(data, scenario, plant) -> list[str]:
    board, ranks = data["leaderboard"], data["rankings"]
    w = data["w"]
    part = ranks[(ranks["scenario"] == scenario) & (ranks["plant"] == plant) & (ranks["w"] == w)]
    l2 = _l2_label(data, scenario)
    if plant == "model":
        # the family's per-channel columns (FAMILIES[...]["columns"]), labelled by the leaderboard
        columns = FAMILIES[data["family_of"][scenario]]["columns"]
        head = ["| rank | controller | J_w median [95 % CI] | " + l2 + " | "
                + " | ".join(lb.metric_info(c).label for c in columns)
                + " | max\\|τ\\| (N·m) | Ē | TV[τ] (N·m) | failures | CVaR₉₅[L²] |",
                "|---|---|---|---|" + "---|" * len(columns) + "---|---|---|---|---|"]
        metrics = [("l2", True), *((c, False) for c in columns), ("peak_torque", False),
                   ("effort", False), ("tv_torque", False), ("failure_rate", False), ("cvar95_l2", False)]
    else:
        head = [f"| rank | controller | J_w median [95 % CI] | {l2} | max\\|τ\\| (N·m) | peak grip used | failures |",
                "|---|---|---|---|---|---|---|"]
        metrics = [("l2", True), ("peak_torque", False), ("peak_grip", False), ("failure_rate", False)]
    lines = list(head)
    for _, r in part.sort_values(["rank", "controller"]).iterrows():
        name = r["controller"]
        cells = [_cell(board, scenario, plant, name, "tuned", m, ci=c) for m, c in metrics]
        bold = "**" if name == data["reference_of"][scenario] else ""
        lines.append(f"| {int(r['rank'])} | {bold}{_label(name)}{bold} | {_ci(r['median'], r['lo'], r['hi'])} | "
                     + " | ".join(cells) + " |")
    return lines


def _standing(data, scenario, plant) -> dict:
    """Where the proposed controller stands on one scenario and plant (numbers for the prose)."""
    ranks, w = data["rankings"], data["w"]
    ref = data["reference_of"][scenario]
    part = ranks[(ranks["scenario"] == scenario) & (ranks["plant"] == plant) & (ranks["w"] == w)]
    mine = part[part["controller"] == ref]
    mine_key = (mine["median"].iloc[0], mine["failure_rate"].iloc[0]) if len(mine) else (math.inf, 1.0)
    ahead = [r["controller"] for _, r in part.iterrows() if (r["median"], r["failure_rate"]) < mine_key]
    out = {"n": int(len(part)), "rank": int(mine["rank"].iloc[0]) if len(mine) else None, "beaten_by": ahead,
           "finite": int(np.isfinite(part["median"]).sum()),
           "median": float(mine["median"].iloc[0]) if len(mine) else math.nan,
           "lo": float(mine["lo"].iloc[0]) if len(mine) else math.nan,
           "hi": float(mine["hi"].iloc[0]) if len(mine) else math.nan,
           "ahead": {r["controller"]: (float(r["median"]), float(r["lo"]), float(r["hi"]))
                     for _, r in part.iterrows() if r["controller"] in ahead}}
    by_w = []
    for wv, p in ranks[(ranks["scenario"] == scenario) & (ranks["plant"] == plant)].groupby("w"):
        m = p[p["controller"] == ref]
        best = p.sort_values(["rank", "controller"]).iloc[0]["controller"]
        by_w.append((float(wv), int(m["rank"].iloc[0]) if len(m) else None, best))
    out["by_w"] = by_w
    return out


def _ahead(st) -> str:
    """"; ahead of it: X (J_w m [lo, hi]), …" from a :func:`_standing`."""
    if not st["beaten_by"]:
        return ""
    return "; ahead of it: " + ", ".join(f"{_label(n)} ({_ci(*st['ahead'][n])})" for n in st["beaten_by"])


def markdown(data: dict, result: TournamentResult, figures: Sequence[Path] = (), heading: str = "##",
             note: str | None = None, prefix: str = "") -> str:
    """The section's Markdown (figures by file name relative to the section's folder)."""
    tour, budget = result.tournament, result.tournament.budget
    w = tour.effort_weight
    data = {**data, "w": w}
    board, matched, pairs = data["leaderboard"], data["matched"], data["paired"]
    names = sorted({n for b in tour.scenarios for n in tour.entrants_of(b)}, key=list(ENTRANTS).index)
    lines = [f"{heading} {TITLE}", ""]
    if note:
        lines += [f"> {note}", ""]
    draws = "training draw" if budget.draws == 1 else "training draws"
    lines.append(
        f"Is the paper's controller better than the standard methods, each tuned as hard? {len(names)} entrants — "
        + ", ".join(f"`{n}`" for n in names) + " — each get the same tuning budget: "
        f"**{budget.trials} trials × {budget.draws} {draws}** (Optuna TPE, {budget.per_round} trials per "
        f"batched round, the first {min(budget.startup, budget.trials)} random, seeded by {tour.seed}), on draws of "
        "each scenario's `[uncertainty]` table, and the same objective, minimised, " + _objective_intro(tour, w))
    lines += ["",
              "L² of (5.1) over the whole horizon, C the full-range torque swings per second and Ē = "
              "∫‖τ‖² dt / (2 τ_max² T) the mean-square torque as a fraction of the limit's square (w = 1: 10 % of "
              "the limit as RMS torque costs 1 cm of L²). A price, not a cap, so that error and effort are on one "
              "scale, and the ranking's dependence on that price is shown below, not hidden. Every entrant faces "
              "the scenario's torque limit. Scored on "
              f"**{budget.holdout} held-out draws** with other seeds (master seed {tour.seed + 1}: other robots, "
              "frictions, initial errors, disturbance phases and noise)"
              + (f", the first {budget.mujoco_draws} of them also on MuJoCo with rubber grip (μ = {MUJOCO_GRIP:g}, "
                 "tuned on the model only)" if budget.mujoco_draws else ", on the model plant")
              + ". Medians with 95 % bootstrap intervals over the draws; a run that stops early counts as J = ∞ in "
              "the ranking and is left out of the other medians (its share is the failure column).", ""]
    for base in tour.scenarios:
        scen = base.name
        ref = data["reference_of"][scen]
        lines += [f"{heading}# `{scen}`", ""]
        who = _who(ref)
        st = _standing(data, scen, "model")
        first = "The proposed controller" if ref == "proposed" else f"{who}, fosmc's FO-SMC on full pose and the family's reference,"
        lines.append(f"**Equal budget, model plant.** {first} ranks **{st['rank']} of {st['n']}** (median J_w "
                     f"{_ci(st['median'], st['lo'], st['hi'])} over the held-out draws, 95 % CI)" + _ahead(st) + ".")
        lines += [""] + _ranking_table(data, scen, "model") + [""]
        lines += _shipped(data, scen, tour.shipped_of(base))
        if "mujoco" in tour.plants:
            stm = _standing(data, scen, "mujoco")
            where = (f"ranks {stm['rank']} of {stm['n']}{_ahead(stm)}" if np.isfinite(stm["median"]) else
                     f"loses traction on half of the draws or more (median J = ∞), as {stm['n'] - stm['finite']} of "
                     f"the {stm['n']} entrants do; ranked by their failure rate it is {stm['rank']} of {stm['n']}")
            lines.append(f"**On MuJoCo, μ = {MUJOCO_GRIP:g}** (the first {budget.mujoco_draws} held-out draws, the "
                         f"gains tuned on the model): {who} {where}. "
                         "A run stops when a wheel slips (it asks the floor for more than μ N r_w).")
            lines += [""] + _ranking_table(data, scen, "mujoco") + [""]
        part = matched[matched["scenario"] == scen].sort_values(["rank", "controller"])
        mine = part[part["controller"] == ref]
        lines.append(f"**At matched effort** (each rival's trial with the least training L² among those spending no "
                     f"more Ē than {who}'s tuned gains, {_g(mine['effort'].iloc[0]) if len(mine) else 'n/a'}; "
                     f"scored on the same held-out draws): {who} ranks "
                     f"**{int(mine['rank'].iloc[0]) if len(mine) else 'n/a'} of {len(part)}**"
                     + (f" (median {_l2_label(data, scen)} {_ci(*mine[['l2', 'l2_lo', 'l2_hi']].iloc[0])} at Ē "
                        f"{_ci(*mine[['effort', 'effort_lo', 'effort_hi']].iloc[0])})" if len(mine) else "")
                     + _matched_ahead(part, mine) + ".")
        lines += ["", f"| rank | controller | {_l2_label(data, scen)}, median [95 % CI] | Ē [95 % CI] | within {ref}'s Ē | "
                  "failures |",
                  "|---|---|---|---|---|---|"]
        for _, r in part.iterrows():
            bold = "**" if r["controller"] == ref else ""
            lines.append(f"| {int(r['rank'])} | {bold}{_label(r['controller'])}{bold} | "
                         f"{_ci(r['l2'], r['l2_lo'], r['l2_hi'])} | {_ci(r['effort'], r['effort_lo'], r['effort_hi'])} "
                         f"| {'yes' if r['matched'] else 'no (no trial this frugal)'} | {_pct(r['failure_rate'])} |")
        lines.append("")
        lines.append(f"**Paired with {who}** (same held-out draws; tuned gains): the share of draws "
                     f"on which {who}'s J_w is lower, and the median ratios rival / {ref}.")
        lines += ["", f"| plant | rival | {ref} wins | loses | L² ratio [CI] | Ē ratio [CI] | J_w ratio [CI] |",
                  "|---|---|---|---|---|---|---|"]
        for _, r in pairs[pairs["scenario"] == scen].sort_values(["plant", "won"]).iterrows():
            if r["both"] == 0:
                ratios = "no draw both completed | | "
            else:
                ratios = (f"{_ci(r['l2_ratio'], r['l2_ratio_lo'], r['l2_ratio_hi'])} | "
                          f"{_ci(r['effort_ratio'], r['effort_ratio_lo'], r['effort_ratio_hi'])} | "
                          f"{_ci(r['j_ratio'], r['j_ratio_lo'], r['j_ratio_hi'])}")
            lines.append(f"| {r['plant']} | {_label(r['controller'])} | {_pct(r['won'])} | {_pct(r['lost'])} | "
                         f"{ratios} |")
        lines.append("")
        lines += _needed(data, scen)
        lines += ["**How the ranking depends on the effort price w** (the held-out runs rescored; the gains stay "
                  f"those tuned at w = {w:g}):", "", f"| w | {ref}'s rank | best |", "|---|---|---|"]
        for wv, rank, best in st["by_w"]:
            lines.append(f"| {wv:g} | {rank} of {st['n']} | {_label(best)} |")
        lines.append("")
        for kind, caption in (("pareto", "error against effort (held-out medians; tuning trials and fronts)"),
                              ("tuning", "best-so-far tuning curves")):
            name = f"{prefix}{kind}_{scen}.png"
            if any(Path(f).name == name for f in figures):
                lines += [f"![{scen}: {caption}]({name})", "", f"*{scen}: {caption}.*", ""]
    lines += _nmpc_cost(data, tour)
    lines.append(f"Cost: {_cost(result)}. The tuned gain tables are in `tuned_gains_<scenario>.toml`, every number "
                 "of this section in `leaderboard.csv`, `rankings.csv`, `matched.csv` and `paired.csv`.")
    lines.append("")
    return "\n".join(lines)


def _matched_ahead(part, mine) -> str:
    """"; ahead of it: X (L² m [lo, hi] at Ē m [lo, hi]), …" at matched effort."""
    if not len(mine):
        return ""
    better = part[part["rank"] < int(mine["rank"].iloc[0])]
    if not len(better):
        return ""
    return "; ahead of it: " + ", ".join(
        f"{_label(r['controller'])} (L² {_ci(r['l2'], r['l2_lo'], r['l2_hi'])} at Ē "
        f"{_ci(r['effort'], r['effort_lo'], r['effort_hi'])})" for _, r in better.iterrows())


def _who(reference: str) -> str:
    """How the prose names a family's reference: "the proposed controller" on the chart, else its name."""
    return "the proposed controller" if reference == "proposed" else f"`{reference}`"


def _objective_intro(tour: Tournament, w: float) -> str:
    """The objective of the intro: one formula, or one per family when the tournament has several."""
    families: dict[str, list[str]] = {}
    for b in tour.scenarios:
        families.setdefault(family_of(b), []).append(b.name)
    if len(families) == 1:
        return f"`{_objective_text(FAMILIES[next(iter(families))]['error'][1])}` with w = {w:g}:"
    parts = [f"`{_objective_text(FAMILIES[f]['error'][1]).split(' + 10⁻³')[0].removeprefix('J_w = ')}` "
             f"{'of χ̄ on the chart' if f == 'chart' else 'of the pose error in the robot frame'} "
             f"({', '.join(names)}; the reference `{FAMILIES[f]['reference']}`)" for f, names in families.items()]
    return (f"`J_w = L² + 10⁻³ C + w Ē` with w = {w:g}, L² the family's error summed over its channels: "
            + "; ".join(parts) + ". The entrants of a family compete with each other, on its scenarios:")


def _shipped(data, scenario, names) -> list[str]:
    """The entrants scored with the scenario's own gains too: where they would stand."""
    board, ranks = data["leaderboard"], data["rankings"]
    part = ranks[(ranks["scenario"] == scenario) & (ranks["plant"] == "model") & (ranks["w"] == data["w"])]
    out = []
    for name in names:
        row = _metric(board, scenario, "model", name, "shipped", "objective")
        tuned = _metric(board, scenario, "model", name, "tuned", "objective")
        if row is None or tuned is None:
            continue
        would = 1 + int((part[part["controller"] != name]["median"] < row["median"]).sum())
        out.append(f"{_label(name)} {_ci(row['median'], row['lo'], row['hi'])} (would rank {would} of {len(part)}; "
                   f"tournament-tuned {_g(tuned['median'])})")
    if not out:
        return []
    return ["**With the scenario's own gains** (tuned for this scenario by `fosmc tune` before the tournament, on "
            "one run of it; beside the ranking, not in it): median J_w " + "; ".join(out) + ".", ""]


def _cost(result: TournamentResult) -> str:
    """What the tournament took: its chunks' own time summed over the workers, and this call's wall."""
    rows = pd.concat([result.trials, result.heldout], ignore_index=True)
    rows = rows[~rows["chunk"].str.endswith("+matched")]  # copies of the tuned runs, not simulated
    own = rows[["chunk", "chunk_seconds"]].drop_duplicates("chunk")["chunk_seconds"].sum() \
        if "chunk_seconds" in rows else math.nan
    n = rows["chunk"].nunique()
    call = (f"this call {result.wall:.0f} s wall" + (f", {result.chunks_run} chunks simulated, the rest read back from the "
                                                     "folder" if result.resumed else ""))
    return (f"{n} chunks, {_g(own / 60, 3)} min of the chunks' own time summed over the workers (simulate + metrics, "
            f"on a machine shared with other work); {call}")


def _needed(data, scenario) -> list[str]:
    """What each rival needed to beat the proposed controller, or what it lost on (one line each)."""
    pairs, board = data["paired"], data["leaderboard"]
    ref = data["reference_of"][scenario]
    out = []
    for _, r in pairs[(pairs["scenario"] == scenario) & (pairs["plant"] == "model")].sort_values("won").iterrows():
        name = r["controller"]
        fail = _metric(board, scenario, "model", name, "tuned", "failure_rate")
        ref_fail = _metric(board, scenario, "model", ref, "tuned", "failure_rate")
        l2, eff = r["l2_ratio"], r["effort_ratio"]
        if r["lost"] > r["won"]:
            how = (f"beats it on {_pct(r['lost'])} of the draws with {_g(l2)}× its L² at {_g(eff)}× its Ē")
        else:
            how = (f"loses on {_pct(r['won'])} of the draws: {_g(l2)}× its L² at {_g(eff)}× its Ē")
        if fail is not None and ref_fail is not None and fail["median"] != ref_fail["median"]:
            how += f" (failures {_pct(fail['median'])} against {_pct(ref_fail['median'])})"
        out.append(f"- {_label(name)} {how}.")
    return (["What each rival needed (model plant, tuned gains, J_w at the tournament's w):", ""] + out + [""]) if out \
        else []


def _nmpc_cost(data, tour) -> list[str]:
    solves = data["solves"]
    if not solves:
        return []
    from fosmc.config import get_path

    rate = get_path(tour.scenarios[0], "nmpc.rate")
    horizon = get_path(tour.scenarios[0], "nmpc.horizon")
    period_ms = 1e3 / rate
    parts = []
    for key, s in sorted(solves.items()):
        parts.append(f"{key}: {s['solves']} solves, {_g(s['per_solve_ms'])} ms each on average (batch medians "
                     f"{_g(s['median_ms'])} ms, worst p95 {_g(s['p95_ms'])} ms), {100 * s['per_solve_ms'] / period_ms:.0f} % "
                     "of the period between solves")
    return [f"**NMPC's cost per solve beside its rate.** `nmpc` solves at {rate:g} Hz (one solve every {period_ms:g} ms, "
            f"horizon {horizon} × {period_ms:g} ms, IPOPT warm-started), the torque held between solves. Measured in "
            "this tournament (wall time on this machine, shared by the workers): " + "; ".join(parts) + ".", ""]


# ============================================================================ files
def to_json(data: dict, result: TournamentResult) -> dict:
    tour = result.tournament
    standings = {b.name: {plant: _standing({**data, "w": tour.effort_weight}, b.name, plant) for plant in tour.plants}
                 for b in tour.scenarios}
    from fosmc._json import jsonable

    return jsonable({"spec": tour.spec(), "standings": standings, "solves": data["solves"],
                     "wall_s": result.wall, "phases_s": result.phases, "chunks_run": result.chunks_run,
                     "resumed": result.resumed})


def write_outputs(result: TournamentResult, folder: str | os.PathLike | None = None, *, heading: str = "##",
                  note: str | None = None, figures_in: str | os.PathLike | None = None,
                  prefix: str = "") -> tuple[str, list[Path], dict]:
    """Write every file of the module docstring into ``folder`` (default the tournament's); return
    (markdown, figure paths, summary). ``figures_in`` puts the figures elsewhere (a report's own
    folder), named ``prefix`` + their usual name; the markdown names them so."""
    from fosmc.experiments.engine.store import table_bytes
    from fosmc.result import atomic_write_bytes, atomic_write_text

    folder = Path(result.folder if folder is None else folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = summary(result)
    for name, table in (("leaderboard", data["leaderboard"]), ("rankings", data["rankings"]),
                        ("matched", data["matched"]), ("paired", data["paired"]), ("trials", data["trials"]),
                        ("heldout", result.heldout)):
        atomic_write_bytes(folder / f"{name}.csv", table_bytes(table))
    import io

    buffer = io.BytesIO()
    data["leaderboard"].to_parquet(buffer, index=False)
    atomic_write_bytes(folder / "leaderboard.parquet", buffer.getvalue())
    for base in result.tournament.scenarios:
        atomic_write_text(folder / f"tuned_gains_{base.name}.toml", tuned_gain_tables(result, base))
    figures = []
    where = Path(figures_in) if figures_in is not None else folder
    for base in result.tournament.scenarios:
        figures.append(pareto_figure(data, result, base.name, where / f"{prefix}pareto_{base.name}.png"))
        figures.append(tuning_figure(data, result, base.name, where / f"{prefix}tuning_{base.name}.png"))
    text = markdown(data, result, figures, heading=heading, note=note, prefix=prefix)
    atomic_write_text(folder / "tournament.md", text)
    atomic_write_text(folder / "tournament.json", json.dumps(to_json(data, result), indent=1, allow_nan=False) + "\n")
    return text, figures, data


# ============================================================================ entry points
def section(context) -> tuple[str, list[Path]]:
    """The report section of ``fosmc reproduce``: the tournament at the :data:`REPORT` budget.

    Runs on the reproduction's scenario and executor, model plant only, into
    ``<folder>/tournament/`` (a study folder inside the result); skipped in quick mode.
    """
    if getattr(context, "quick", False):
        return "", []
    base = context.scenario
    if base.uncertainty is None:
        return (f"## {TITLE}\n\nNot computed: the scenario {base.name!r} has no `[uncertainty]` table, and the "
                "tournament tunes on draws of it and scores on other draws (`fosmc tournament` on a scenario that "
                "has one, e.g. `paper`).\n", [])
    # nmpc's 20 s run costs about 50 compiled runs: in the full tournament only, to keep the reproduction quick
    entrants = tuple(c for c in FAMILIES[family_of(base)]["entrants"] if c not in REPORT_SKIPS)
    tour = Tournament(scenarios=(base,), entrants=entrants, budget=REPORT)
    folder = Path(context.folder) / "tournament"
    executor = getattr(context, "executor", None)
    result = run_tournament(tour, folder, executor, enter=executor is None)
    note = (f"A small budget ({REPORT.trials} trials × {REPORT.draws} training draw, {REPORT.holdout} held-out draws, "
            f"model plant only, without {', '.join(f'`{c}`' for c in REPORT_SKIPS)}), to keep the reproduction quick: "
            "the ranking is indicative. The full tournament, with NMPC, MuJoCo and the second scenario, is "
            "`fosmc tournament` (see docs/tournament.md).")
    # the figures beside the report's own (the report shows the files of its folder), the tables in tournament/
    text, figures, _ = write_outputs(result, folder, note=note, figures_in=context.folder, prefix="tournament_")
    return text, figures


def run(out: str | os.PathLike, tour: Tournament, executor=None, *, force: bool = False, command: str | None = None,
        progress: Callable[[int, int], None] | None = None, on_note: Callable[[str], None] | None = None):
    """``fosmc tournament``: run (or resume) into the study folder ``out`` and write its files there."""
    result = run_tournament(tour, out, executor, force=force, command=command, progress=progress, on_note=on_note)
    start = time.perf_counter()
    quick = tour.budget.final is not None
    note = (f"QUICK: a {tour.budget.final:g} s horizon and a token budget — a smoke test, not a result."
            if quick else None)
    text, figures, data = write_outputs(result, note=note)
    result.phases["outputs"] = time.perf_counter() - start
    return result, text, figures, data
