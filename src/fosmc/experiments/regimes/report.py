"""Report section "Where the paper's pieces matter": regime maps, claims over draws, sensitivity.

:func:`section` is the section provider the reproduction calls (full mode):
``section(context) -> (markdown, [figure paths])``. :func:`run` is the same section as a
command of its own (``fosmc regimes --out results/regimes``): it writes ``regimes.md``,
``regimes.json`` and the figures into a folder.

What it computes (see :mod:`fosmc.experiments.regimes.maps` and :mod:`fosmc.experiments.regimes.claims`):

* the regime maps of each scenario (``grid`` points per axis), as heatmaps of the L² ratio
  ablation / proposed per channel, with the cells where the piece helps (or, on the Δ map,
  where Table 1's ordering holds) outlined and the shipped gains starred;
* the claims of the report over ``draws`` Monte Carlo draws of the first scenario's
  ``[uncertainty]`` table (common random numbers): the fraction of draws in which each
  holds, and the median paired ratio of each comparison with its bootstrap interval, beside
  the single-run verdicts;
* the first-order sensitivity index of each controller's L² to each uncertain parameter.

A scenario that tracks a plane path gets the maps of ``pose_fosmc``'s pieces (ρ on
L²[‖p_d − p‖] and L²[e_θ], :data:`fosmc.experiments.regimes.maps.POSE_MAPS`); the claims and
the sensitivity are the paper's chart claims and run on the chart scenarios only (the
section says so).

Cost: about ``grid² × 9`` runs per scenario for the maps plus ``6 × draws`` for the claims,
each over the scenario's horizon (``final`` shortens it; the report then says so).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["COMMAND_DEFAULTS", "DEFAULTS", "RegimesContext", "claims_note", "compute", "default_scenarios", "figures",
           "markdown", "run", "section"]

def default_scenarios(first="paper") -> tuple:
    """``first`` and, for the ``paper`` scenario (by name or a Scenario so named), the shipped ``traction`` one.

    ``traction`` is the paper comparison where the wheels must grip (torque limit 1.2 N·m, its
    own tuned gains, π = 0.134): a second regime for the maps.
    """
    out = [first]
    name = first if isinstance(first, str) else getattr(first, "name", None)
    if name == "paper":
        from fosmc.config import ScenarioError, load_scenario

        try:
            load_scenario("traction")
            out.append("traction")
        except (ScenarioError, OSError, ValueError):
            pass
    return tuple(out)


#: Sizes of the section inside ``fosmc reproduce`` (sized to its 60 s budget on 2 cores with the
#: compiled kernels): grid points per axis, Monte Carlo draws, bootstrap resamples, and the
#: Monte Carlo runs per draw (the four the claims need).
DEFAULTS = {"grid": 5, "draws": 200, "n_resamples": 2000,
            "mc_runs": ("ntsmc", "proposed_delta0", "proposed", "proposed_other")}
#: Sizes of ``fosmc regimes`` (no budget): a finer grid, and the gain-matched Δ = 0 and the
#: integer-order surface over the draws too.
COMMAND_DEFAULTS = {"grid": 7, "draws": 200, "n_resamples": 2000,
                    "mc_runs": ("ntsmc", "proposed_delta0", "proposed", "proposed_other", "proposed_delta0_matched",
                                "proposed_integer")}
TITLE = "Where the paper's pieces matter"


@dataclass
class RegimesContext:
    """What the section needs: where to write figures, which scenarios, how big, how many workers."""

    folder: Path
    scenarios: Sequence[Any] = ("paper",)
    grid: int = DEFAULTS["grid"]
    draws: int = DEFAULTS["draws"]
    final: float | None = None
    workers: int = 2
    n_resamples: int = DEFAULTS["n_resamples"]
    mc_runs: tuple = DEFAULTS["mc_runs"]
    claims_all: bool = False  # Monte Carlo claims on every scenario with [uncertainty] (else the first only)
    analysis: Mapping | None = None  # the reproduction's analysis (its single-run verdicts), if any
    quick: bool = False
    extra: dict = field(default_factory=dict)
    #: An executor already started by the caller (the reproduction's), used instead of starting one.
    executor: Any = None
    #: ``progress(done, total, stage)`` (:mod:`fosmc.progress`): called as each study of the section starts and ends.
    progress: Any = None

    @classmethod
    def of(cls, context) -> "RegimesContext":
        """A context from a :class:`RegimesContext`, a mapping or any object with these attributes.

        ``folder`` (or ``out``) is required; ``scenario`` (one) or ``scenarios`` (several) name
        the scenarios.
        """
        if isinstance(context, cls):
            return context
        get = (lambda k, d=None: context.get(k, d)) if isinstance(context, Mapping) else \
            (lambda k, d=None: getattr(context, k, d))  # noqa: E731
        folder = get("folder") or get("out")
        if folder is None:
            raise ValueError("the section context needs `folder` (where the figures go)")
        scenarios = get("scenarios") or default_scenarios(get("scenario") if get("scenario") is not None else "paper")
        if isinstance(scenarios, (str, os.PathLike)):
            scenarios = (scenarios,)
        return cls(folder=Path(folder), scenarios=tuple(scenarios), grid=int(get("grid", DEFAULTS["grid"])),
                   draws=int(get("draws", DEFAULTS["draws"])), final=get("final"), workers=int(get("workers", 2)),
                   n_resamples=int(get("n_resamples", DEFAULTS["n_resamples"])), analysis=get("analysis"),
                   mc_runs=tuple(get("mc_runs", DEFAULTS["mc_runs"])), claims_all=bool(get("claims_all", False)),
                   quick=bool(get("quick", False)), executor=get("executor"))


# ============================================================================ compute
def compute(ctx: RegimesContext) -> dict:
    """Run the maps and the Monte Carlo claims; every number of the section, in one dict."""
    from fosmc.config import Scenario, load_scenario
    from fosmc.experiments.regimes.claims import claims_over_draws, sensitivity_table
    from fosmc.experiments.engine.executors import LocalExecutor, SerialExecutor
    from fosmc.experiments.regimes.maps import _NoClose, family, regime_maps

    t0 = time.perf_counter()
    bases = [s if isinstance(s, Scenario) else load_scenario(s) for s in ctx.scenarios]
    if ctx.executor is not None:  # the caller's workers, already warm; the caller closes them
        executor, scope = ctx.executor, _NoClose(ctx.executor)
    else:
        executor = SerialExecutor() if ctx.workers <= 1 else LocalExecutor(workers=ctx.workers)
        scope = executor
    # The claims are the paper's, about its chart controllers: a plane path's [uncertainty] is not drawn here.
    mc_bases = [b for b in bases if b.uncertainty is not None and b.reference.task == "chart"]
    mc_bases = mc_bases[:None if ctx.claims_all else 1]
    mc_bases = mc_bases if ctx.draws >= 2 else []
    # The claims (the longest) first, then the maps: (name, function, scenario, options).
    jobs = [(f"claims:{b.name}", claims_over_draws, b, dict(draws=ctx.draws, n_resamples=ctx.n_resamples,
                                                            runs=ctx.mc_runs)) for b in mc_bases]
    jobs += [(f"maps:{b.name}", regime_maps, b, dict(n=ctx.grid)) for b in bases]
    seconds: dict[str, float] = {}
    import threading

    said = threading.Lock()

    def tell() -> None:
        if ctx.progress is not None:
            with said:
                left = [j[0] for j in jobs if j[0] not in seconds]
                ctx.progress(len(seconds), len(jobs), "regimes: " + (", ".join(left) if left else "figures"))

    def run(job):
        name, fn, base, options = job
        t = time.perf_counter()
        value = fn(base, final=ctx.final, executor=executor, **options)
        seconds[name] = time.perf_counter() - t
        tell()
        return value

    tell()

    with scope:
        if executor.workers > 1:
            # Every study at once on the shared workers: no worker waits at the end of one for the
            # next to start. Each is a pure function of its scenario, so the numbers do not move.
            from concurrent.futures import ThreadPoolExecutor

            threads = ThreadPoolExecutor(len(jobs), thread_name_prefix="fosmc-regimes")
            try:
                values = list(threads.map(run, jobs))
            finally:
                # Not waited for after an error or Ctrl-C: they end when their executor closes.
                threads.shutdown(wait=False, cancel_futures=True)
        else:
            values = [run(job) for job in jobs]
    done = {job[0]: value for job, value in zip(jobs, values)}
    maps = {b.name: done[f"maps:{b.name}"] for b in bases}
    claims = [done[f"claims:{b.name}"] for b in mc_bases]
    # Each study's wall from its start (all start together with several workers) to its end.
    timing = {name: seconds[name] for name in [f"maps:{b.name}" for b in bases] + [f"claims:{b.name}" for b in mc_bases]}
    notes = {b.name: map_notes(b, maps[b.name], ctx.final) for b in bases}
    from fosmc.experiments.regimes.maps import n_runs as distinct_runs

    cells = sum(int(np.prod(v.ok[v.spec.proposed].shape)) for m in maps.values() for v in m.values())
    map_runs = sum(distinct_runs(b, n=ctx.grid) for b in bases)
    steps = {b.name: (int(round((ctx.final if ctx.final is not None else b.time.final) / b.time.step))) for b in bases}
    return {"maps": maps, "claims": claims, "sensitivity": {c.scenario: sensitivity_table(c) for c in claims},
            "timing": {"phases_s": timing, "total_s": time.perf_counter() - t0, "workers": executor.workers,
                       "cpu_count": os.cpu_count()},
            "sizes": {"grid": ctx.grid, "draws": ctx.draws if claims else 0, "n_resamples": ctx.n_resamples,
                      "steps": steps, "cells": cells, "map_runs": map_runs,
                      "mc_runs": sum(len(v["l2"]) for c in claims for v in c.runs.values())},
            "final": ctx.final, "scenarios": [b.name for b in bases], "notes": notes,
            "plane_paths": [b.name for b in bases if b.reference.task == "pose"],
            "network": {b.name: _network_of(b, family(b).section) for b in bases}}


def _network_of(base, section: str) -> dict:
    net = base.gains(section).network
    return {"nodes": net.nodes, "layout": net.layout, "width": net.width}


def claims_note(plane_paths: Sequence[str]) -> str:
    """What the section says of the claims when some scenarios track a plane path ("" when none does)."""
    if not plane_paths:
        return ""
    names = ", ".join(f"`{n}`" for n in plane_paths)
    return (f"{names} track{'s' if len(plane_paths) == 1 else ''} a plane path: the regime maps there are "
            "pose_fosmc's pieces; the paper's claims (a)–(g) over Monte Carlo draws are claims about its chart "
            "controllers and are checked on the chart scenarios only.")


def network_share(scenario, overrides: dict, final: float | None = None,
                  controller: str = "proposed") -> tuple[np.ndarray, np.ndarray]:
    """RMS of the network's output Ĥᵀξ and of u per channel after the transient (t ≥ min(2 s, T/2)), one run
    of ``controller`` (``proposed`` or ``pose_fosmc``: both record ``h_hat``)."""
    from fosmc.config import apply_overrides
    from fosmc.simulation import simulate

    s = apply_overrides(scenario, {**overrides, **({"time.final": float(final)} if final is not None else {})})
    r = simulate(s, controller, record=("u", "h_hat"))
    k = r.t >= min(2.0, 0.5 * float(r.t[-1]))
    rms = lambda v: np.sqrt(np.mean(v[k, 0] ** 2, axis=0))  # noqa: E731
    return rms(r["h_hat"]), rms(r["u"])


#: Below this share of u (RMS after the transient) the network's output reads "small beside the feedback".
SMALL_SHARE = 0.10


def delta_attribution(m) -> list[dict]:
    """How much of Δ's effect is its extra proportional gain r/(2π²), per cell of the Δ map.

    Rows: every P₁ scale at the shipped attenuation level π, then the cell where Δ matters most
    (the largest min over channels of ρ(Δ = 0) among cells where both runs finish), marked
    ``where = "most"`` only if Δ = 0 is worse there by more than the tie tolerance in both
    channels (otherwise Δ matters in no such cell, and no row claims it does). Per channel ``c``:
    ``rho_delta0``, ``rho_matched`` (ρ of the paper's Δ = 0 and of the gain-matched Δ = 0, which
    drops only Qχ̄, or Qζ on a plane path) and, where Δ = 0 is worse by more than the tie tolerance,
    ``share_gain`` = 1 − (ρ_matched − 1)/(ρ_Δ=0 − 1): the part of Δ's effect that the extra gain
    r/(2π²) carries (the rest, 1 − share_gain, is Qχ̄'s or Qζ's); None elsewhere.
    """
    from fosmc.experiments.regimes.maps import TIE_RTOL

    d, g = (m.ratio(a) for a in m.spec.ablations[:2])  # Δ = 0, then the gain-matched Δ = 0

    def row(i: int, j: int, where: str) -> dict:
        out = {"p1_scale": float(m.y[i]), "attenuation": float(m.x[j]), "where": where,
               "rho_delta0": [float(v) for v in d[i, j]], "rho_matched": [float(v) for v in g[i, j]], "share_gain": []}
        for c in (0, 1):
            full, only_q = d[i, j, c] - 1.0, g[i, j, c] - 1.0
            ok = np.isfinite(full) and np.isfinite(only_q) and full > TIE_RTOL
            out["share_gain"].append(float(1.0 - only_q / full) if ok else None)
        return out

    si = m.shipped_index()
    rows = [row(i, si[1], "shipped π") for i in range(len(m.y))]
    finite = np.isfinite(d).all(axis=-1)
    eff = np.where(finite, d.min(axis=-1), -np.inf)  # how much worse Δ = 0 is, in its better channel
    i, j = np.unravel_index(np.argmax(eff), eff.shape)
    if eff[i, j] > 1.0 + TIE_RTOL:  # else Δ = 0 is worse in both channels in no cell where both runs finish
        if j != si[1]:
            rows.append(row(int(i), int(j), "most"))
        else:
            next(r for r in rows if r["p1_scale"] == float(m.y[i]))["where"] = "shipped π; most"
    return rows


def map_notes(base, maps: dict, final: float | None) -> dict[str, dict]:
    """What the maps need beyond the grid, as numbers: Δ's split per regime, the network's share of u.

    ``{"delta": {"attribution": delta_attribution(...)}, "network_rate": {"share": {...}}}``;
    the share holds RMS Ĥᵀξ / RMS u after the transient per channel at the shipped gains and at
    the map's corner (smallest P₁, largest λ), with ρ of ``proposed_no_nn`` there and the
    median ‖ξ‖² factor k of the matched ablation at the shipped gains.
    """
    from fosmc.experiments.regimes.maps import point_overrides

    notes: dict[str, dict] = {}
    m = maps.get("delta")
    if m is not None and len(m.spec.ablations) > 1 and m.spec.ablations[1] in m.l2:
        notes["delta"] = {"attribution": delta_attribution(m)}
    m = maps.get("network_rate")
    if m is not None:
        no_nn = m.spec.ablations[0]
        corner = point_overrides(base, {"p1_scale": float(m.y[0]), "learning_rate": float(m.x[-1])})
        h0, u0 = network_share(base, {}, final, m.spec.proposed)
        h1, u1 = network_share(base, corner, final, m.spec.proposed)
        si = m.shipped_index()
        notes["network_rate"] = {"share": {
            "window_s": min(2.0, 0.5 * (final if final is not None else base.time.final)),
            "shipped": [float(h0[c] / u0[c]) for c in (0, 1)],
            "corner": [float(h1[c] / u1[c]) for c in (0, 1)],
            "corner_at": {"p1_scale": float(m.y[0]), "learning_rate": float(m.x[-1])},
            "rho_no_nn_shipped": [float(v) for v in m.ratio(no_nn)[si]],
            "rho_no_nn_corner": [float(v) for v in m.ratio(no_nn)[0, -1]],
            "matched_gain_shipped": (float(m.matched_gain[si]) if m.matched_gain is not None else None)}}
    return notes


# ============================================================================ figures
_ABL_LABEL = {"proposed_delta0": "Δ = 0 (paper)", "proposed_delta0_matched": "Δ = 0, gain-matched",
              "proposed_no_nn": "no network", "proposed_integer": "integer-order surface",
              "proposed_no_nn_matched": "integral action of equal gain",
              "pose_fosmc_delta0": "Δ = 0", "pose_fosmc_delta0_matched": "Δ = 0, gain-matched",
              "pose_fosmc_no_nn": "no network", "pose_fosmc_integer": "integer-order surface"}


def _outline(ax, mask: np.ndarray, **style) -> None:
    """Draw the boundary of the True cells of ``mask`` (n_y, n_x); cells are unit squares at their indices."""
    from matplotlib.collections import LineCollection

    ny, nx = mask.shape
    segs = []
    for i in range(ny):
        for j in range(nx):
            if not mask[i, j]:
                continue
            x0, x1, y0, y1 = j - 0.5, j + 0.5, i - 0.5, i + 0.5
            if i == 0 or not mask[i - 1, j]:
                segs.append([(x0, y0), (x1, y0)])
            if i == ny - 1 or not mask[i + 1, j]:
                segs.append([(x0, y1), (x1, y1)])
            if j == 0 or not mask[i, j - 1]:
                segs.append([(x0, y0), (x0, y1)])
            if j == nx - 1 or not mask[i, j + 1]:
                segs.append([(x1, y0), (x1, y1)])
    if segs:
        ax.add_collection(LineCollection(segs, **style))


#: Plain-text symbols of the labels and their mathtext (figures only; the Markdown keeps Unicode).
_MATHTEXT = (("Λ_H = λ", r"$\Lambda_H = \lambda$"), ("D^(α+1)χ̄", r"$D^{\alpha+1}\bar\chi$"),
             ("D^(α+1)ζ", r"$D^{\alpha+1}\zeta$"), ("Qζ", r"$Q\zeta$"),
             ("L²[‖p_d − p‖]", r"$L^2[\|p_d - p\|]$"), ("L²[e_θ]", r"$L^2[e_\theta]$"),
             ("D^(α+1)", r"$D^{\alpha+1}$"), ("Ĥᵀξ", r"$\hat H^{\top}\xi$"), ("Qχ̄", r"$Q\bar\chi$"),
             ("r/(2π²)", r"$r/(2\pi^2)$"), ("P₁", r"$P_1$"), ("level π", r"level $\pi$"), ("α", r"$\alpha$"),
             ("δ", r"$\delta$"), ("L²[χ̄ y]", r"$L^2[\bar\chi_1]$"), ("L²[χ̄ Θ]", r"$L^2[\bar\chi_2]$"),
             ("χ̄₁", r"$\bar\chi_1$"), ("χ̄₂", r"$\bar\chi_2$"), ("L²", r"$L^2$"))


def tex(text: str) -> str:
    """``text`` with the paper's symbols as matplotlib mathtext (Λ_H → $\\Lambda_H$, D^(α+1) → $D^{\\alpha+1}$, …)."""
    for plain, math_ in _MATHTEXT:
        text = text.replace(plain, math_)
    return text


def _stroke():
    from matplotlib import patheffects

    return patheffects.withStroke(linewidth=1.5, foreground="black")


def map_figure(m, path: Path) -> Path:
    """Heatmaps of log₂ ρ per ablation (rows) and channel (columns) of one regime map.

    Cells are drawn on their grid indices (equal squares; log axes are geometric grids), the
    tick labels give the axis values.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from matplotlib.colors import TwoSlopeNorm

    from fosmc.experiments.regimes.maps import AXES, FAMILIES
    from fosmc.plots import save_figure

    fam = FAMILIES[m.spec.task]
    # the channels' L² labels: χ̄'s components on the chart, the position and heading errors on a plane path
    sym = ("χ̄ y", "χ̄ Θ") if fam.task == "chart" else fam.channels
    abls = [a for a in m.spec.ablations if a in m.l2]
    xa, ya = AXES[m.spec.x], AXES[m.spec.y]
    rows = len(abls)
    fig, axes = plt.subplots(rows, 2, figsize=(10.5, 3.9 * rows + 0.9), squeeze=False)
    height = 3.9 * rows + 0.9
    fig.subplots_adjust(left=0.09, right=0.88, bottom=0.55 / height, top=1 - 0.95 / height,
                        wspace=0.28, hspace=0.42)
    lim = 2.0  # colour range ±log₂ 4
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-lim, vmax=lim)
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="0.75")
    order = m.table1_order()
    si = m.shipped_index()
    for r, abl in enumerate(abls):
        ratio = m.ratio(abl)
        for c, ch in enumerate(sym):
            ax = axes[r, c]
            with np.errstate(divide="ignore", invalid="ignore"):
                val = np.log2(np.clip(ratio[..., c], 2.0**-lim, 2.0**lim))
            val = np.where(np.isnan(ratio[..., c]), np.nan, val)
            im = ax.imshow(val, origin="lower", cmap=cmap, norm=norm, aspect="auto", interpolation="nearest")
            for i in range(len(m.y)):
                for j in range(len(m.x)):
                    q = ratio[i, j, c]
                    txt = "stop" if not m.ok[m.spec.proposed][i, j] else ("∞" if math.isinf(q) else f"{q:.2f}")
                    dark = math.isinf(q) or (np.isfinite(q) and q > 0 and abs(math.log2(q)) > 1.2)
                    ax.text(j, i - (0.18 if (i, j) == si else 0.0), txt, ha="center", va="center", fontsize=7,
                            color="white" if dark else "black")
            _outline(ax, m.helps(abl), colors="black", linewidths=2.2)
            if order is not None and abl == "proposed_delta0":
                _outline(ax, m.table1_order(c), colors="magenta", linewidths=1.6, linestyles="--")
            ax.text(si[1], si[0] + 0.2, "★", ha="center", va="center", fontsize=13, color="gold",
                    path_effects=[_stroke()])
            ax.set_xticks(range(len(m.x)), [_g(v) for v in m.x], fontsize=8)
            ax.set_yticks(range(len(m.y)), [_g(v) for v in m.y], fontsize=8)
            ax.set_xlabel(tex(xa.label) + (" (log grid)" if xa.log else ""), fontsize=9)
            ax.set_ylabel(tex(ya.label) + (" (log grid)" if ya.log else ""), fontsize=9)
            ax.set_title(tex(f"{_ABL_LABEL.get(abl, abl)} / {m.spec.proposed}, L²[{ch}]"), fontsize=10)
        box = axes[r, 1].get_position()
        cax = fig.add_axes([0.9, box.y0, 0.015, box.height])
        cb = fig.colorbar(im, cax=cax)
        cb.set_label(r"$\rho = L^2(\mathrm{ablation}) / L^2(\mathrm{" + m.spec.proposed.replace("_", r"\_")
                     + "})$", fontsize=9)
        ticks = np.arange(-lim, lim + 1)
        cb.set_ticks(ticks, labels=[f"{2.0 ** t:g}" for t in ticks])
    what = "black outline: the piece helps by > 1 % in both channels"
    if order is not None:
        what += "; magenta dashes: Table 1's ordering proposed < existing < Δ = 0 holds in this channel"
    fig.suptitle(tex(f"{m.spec.title} — {m.scenario}, T = {m.final_s:g} s; red: the piece helps (ρ > 1); "
                     f"★ shipped gains; grey: run stopped") + f"\n{what}", fontsize=10)
    save_figure(fig, path, formats=("png",), dpi=110)  # closes fig
    return path


def claims_figure(claims, path: Path) -> Path:
    """Forest plot: median paired ratio and its interval per comparison, with the fraction of draws."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from fosmc.plots import save_figure

    rows = [c for c in claims.comparisons if c["claim"] != "g"] + \
        [{**p, "claim": "piece", "label": f"L²[{p['channel']}]: {_ABL_LABEL.get(p['key'], p['key'])} / proposed",
          "paper_way": p["helps"]} for p in claims.pieces]
    height = 0.33 * len(rows) + 1.6
    fig, ax = plt.subplots(figsize=(10, height))
    fig.subplots_adjust(left=0.36, right=0.92, bottom=0.9 / height, top=1 - 0.6 / height)
    y = np.arange(len(rows))[::-1]
    for yi, row in zip(y, rows):
        color = "black" if row["claim"] != "piece" else "0.5"  # not a controller's colour (fosmc.palette)
        med, lo, hi = row["median"], row["lo"], row["hi"]
        if np.isfinite(row["paper_way"]):
            ax.text(1.02, yi, f"{100 * row['paper_way']:.0f} %", transform=ax.get_yaxis_transform(), va="center",
                    fontsize=8)
        if not (np.isfinite(med) and med > 0):
            if med == 0:  # a time ratio of 0: the existing controller never gets there in most draws
                ax.text(0.01, yi, "◀ 0 (existing never gets there)", transform=ax.get_yaxis_transform(),
                        va="center", fontsize=7, color=color)
            continue
        lo_, hi_ = (lo if np.isfinite(lo) and lo > 0 else med), (hi if np.isfinite(hi) and hi > 0 else med)
        ax.errorbar(med, yi, xerr=[[med - lo_], [hi_ - med]], fmt="o", color=color, capsize=3, markersize=4)
    ax.axvline(1.0, color="0.3", linewidth=1)
    ax.axvspan(0.99, 1.01, color="0.85", zorder=0)
    ax.set_xscale("log")
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    lo_, hi_ = ax.get_xlim()
    ticks = [t for t in (1e-3, 2e-3, 5e-3, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10) if lo_ <= t <= hi_]
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_yticks(y, [f"({r['claim']}) {r['label']}" if r["claim"] != "piece" else r["label"] for r in rows],
                  fontsize=8)
    ax.set_xlabel(f"median ratio over {claims.draws} draws, {100 * claims.level:g} % bootstrap interval\n"
                  "black, claims (a)–(f): the paper says < 1; grey, pieces: > 1 means the piece helps")
    ax.set_title(f"Claims over the [uncertainty] draws of {claims.scenario} (T = {claims.final_s:g} s)\nright: "
                 "fraction of draws going the paper's way (pieces: helping by > 1 %)", fontsize=9)
    save_figure(fig, path, formats=("png",), dpi=110)  # closes fig
    return path


def sensitivity_figure(sens: dict, path: Path) -> Path:
    """Grouped horizontal bars of the first-order index per uncertain input, per channel.

    Negative estimates (the bias-corrected estimator scatters around 0 for an input without
    effect; the index itself lies on [0, 1]) are drawn as 0 and counted in the title. Spearman's
    ρ of the proposed controller is part of each input's label, so no text sits between the panels.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from fosmc.palette import color
    from fosmc.plots import save_figure

    keys = [k for k in ("ntsmc", "proposed_delta0", "proposed") if k in sens]
    labels = {"ntsmc": "existing (NTSMC)", "proposed_delta0": "Δ = 0", "proposed": "proposed"}
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4), sharey=False)
    fig.subplots_adjust(left=0.215, right=0.985, bottom=0.2, top=0.86, wspace=0.95)
    clipped = 0
    for ax, ch, sym in zip(axes, ("y", "theta"), (r"$\bar\chi_1$ (y)", r"$\bar\chi_2$ ($\Theta$)")):
        ref = sens.get("proposed", sens[keys[0]])[ch]
        names = [d["name"] for d in ref][::-1]  # largest on top
        rho = {d["name"]: d["rho"] for d in ref}
        y = np.arange(len(names))
        h = 0.8 / len(keys)
        for k, key in enumerate(keys):
            by = {d["name"]: d for d in sens[key][ch]}
            vals = np.array([by[n]["first_order"] if n in by else np.nan for n in names])
            clipped += int(np.sum(vals < 0))
            ax.barh(y + (k - (len(keys) - 1) / 2) * h, np.clip(vals, 0.0, None), height=h, color=color(key),
                    label=labels[key])
        ax.set_yticks(y, [f"{n}  (ρ {rho[n]:+.2f})" for n in names], fontsize=8)
        ax.set_xlim(0.0, 1.0)
        ax.set_xlabel(r"first-order index $S_i = \mathrm{Var}(E[L^2 | X_i]) / \mathrm{Var}(L^2)$", fontsize=9)
        ax.set_title(r"$L^2$[" + sym + "]", fontsize=10)
        ax.grid(True, axis="x", alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize=8, frameon=False)
    note = (f"; {clipped} negative estimates (noise around 0) drawn as 0" if clipped else "")
    fig.suptitle("Which uncertain parameter moves each controller's L²: given-data first-order indices from the "
                 f"claims' draws\nρ: Spearman rank correlation for the proposed controller{note}", fontsize=9)
    save_figure(fig, path, formats=("png",), dpi=110)  # closes fig
    return path


def figures(data: dict, folder: Path) -> list[Path]:
    """Every figure of the section, written into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for scen, maps in data["maps"].items():
        for key, m in maps.items():
            out.append(map_figure(m, folder / f"regimes_{scen}_{key}.png"))
    for claims in data["claims"]:
        out.append(claims_figure(claims, folder / f"regimes_claims_{claims.scenario}.png"))
        if data["sensitivity"].get(claims.scenario):
            out.append(sensitivity_figure(data["sensitivity"][claims.scenario],
                                          folder / f"regimes_sensitivity_{claims.scenario}.png"))
    return out


# ============================================================================ text
def _g(x, d: int = 3) -> str:
    x = float(x)
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "∞"
    return f"{x:.{d}g}"


def _pct(q: float) -> str:
    return "n/a" if not np.isfinite(q) else f"{100 * (q - 1):+.1f} %"


def _pct0(x: float) -> str:
    """A share as a percentage: 2 significant digits below 10 % (0.057 → "5.7 %"), whole per cent above."""
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{100 * x:.2g} %" if abs(x) < 0.1 else f"{100 * x:.0f} %"


def _where(m, mask: np.ndarray) -> str:
    """The bounding box of a cell set, in axis terms."""
    from fosmc.experiments.regimes.maps import AXES

    if not mask.any():
        return f"no cell of {mask.size}"
    iy, ix = np.nonzero(mask)
    xa, ya = AXES[m.spec.x], AXES[m.spec.y]
    span = lambda v, a, b: _g(v[a]) if a == b else f"{_g(v[a])}–{_g(v[b])}"  # noqa: E731
    return (f"{mask.sum()} of {mask.size} cells ({ya.label.split(' (')[0]} {span(m.y, iy.min(), iy.max())}, "
            f"{xa.label.split(' (')[0]} {span(m.x, ix.min(), ix.max())})")


def map_summary(m) -> list[dict]:
    """Per ablation: where it helps, the best ratio and where, the ratio at the shipped gains."""
    from fosmc.experiments.regimes.maps import AXES

    rows = []
    si = m.shipped_index()
    for abl in m.spec.ablations:
        if abl not in m.l2:
            continue
        r = m.ratio(abl)
        best = []  # per channel: the largest and the smallest finite ρ and where
        for c in (0, 1):
            fin = np.where(np.isfinite(r[..., c]), r[..., c], np.nan)
            if not np.isfinite(fin).any():
                best.append(None)
                continue
            hi = np.unravel_index(np.nanargmax(fin), fin.shape)
            lo = np.unravel_index(np.nanargmin(fin), fin.shape)
            best.append({"max": float(fin[hi]), "max_at": [float(m.y[hi[0]]), float(m.x[hi[1]])],
                         "min": float(fin[lo]), "min_at": [float(m.y[lo[0]]), float(m.x[lo[1]])]})
        rows.append({"ablation": abl, "helps": m.helps(abl), "hurts": m.hurts(abl), "best": best,
                     "shipped": [float(v) for v in r[si]], "x": AXES[m.spec.x].label, "y": AXES[m.spec.y].label,
                     "failed_proposed": int((~m.ok[m.spec.proposed]).sum()),
                     "failed_ablation": int((~m.ok[abl]).sum()),
                     "only_ablation_failed": int((~m.ok[abl] & m.ok[m.spec.proposed]).sum())})
    return rows


def _signed(q: float, digits: int = 1) -> str:
    """ρ − 1 as a signed percentage."""
    return "n/a" if not np.isfinite(q) else f"{100 * (q - 1):+.{digits}f} %"


def _share_word(share: Sequence[float]) -> str:
    return ("small beside the feedback" if max(share) < SMALL_SHARE else "a sizable part of u")


def shipped_effects(data: dict) -> dict:
    """ρ of each ablation at the shipped gains, per scenario: ``{scenario: {ablation: [ρ_y, ρ_Θ]}}``."""
    out: dict[str, dict] = {}
    for scen, maps in data["maps"].items():
        row: dict[str, list] = {}
        for key in ("delta", "network_rate", "fractional"):
            m = maps.get(key)
            if m is None:
                continue
            for abl in m.spec.ablations:
                if abl in m.l2 and abl not in row:
                    row[abl] = [float(v) for v in m.ratio(abl)[m.shipped_index()]]
        out[scen] = row
    return out


def _opening(data: dict) -> str:
    """The section's first sentence: what removing Δ and the network does at the shipped gains, per scenario."""
    effects = shipped_effects(data)
    parts = []
    for piece, abls in (("Δ", ("proposed_delta0", "pose_fosmc_delta0")), ("the network", ("proposed_no_nn",
                                                                                         "pose_fosmc_no_nn"))):
        where = [f"{_signed(e[abl][0])} / {_signed(e[abl][1])} on `{scen}`" for scen, e in effects.items()
                 for abl in abls if abl in e]
        if where:
            parts.append(f"removing {piece} changes L² by " + " and ".join(where))
    if not parts:
        return ""
    pairs = "y / Θ" + ("; on a plane path ‖p_d − p‖ / e_θ" if data.get("plane_paths") else "")
    return ("At the shipped gains " + "; ".join(parts) + f" ({pairs}; ρ − 1, > 0: the piece helps; "
            "a change within ±1 % is a tie). ")


def markdown(data: dict, figs: Sequence[Path], analysis: Mapping | None = None, heading: str = "##") -> str:
    """The section's Markdown (figures referenced by file name, relative to the section's folder)."""
    from fosmc.controllers import CONTROLLERS
    from fosmc.experiments.regimes.maps import AXES, FAMILIES

    fig_by = {Path(p).name: Path(p).name for p in figs}
    plane = list(data.get("plane_paths") or [])
    chart = [scen for scen in data["maps"] if scen not in plane]
    final = data["final"]
    sz = data["sizes"]
    lines = [f"{heading} {TITLE}", ""]
    lines.append(
        _opening(data)
        + "This section asks *where* each of the paper's pieces matters: regime maps of the ratio "
        "ρ = L²(ablation) / L²(proposed) per channel over two parameters (ρ > 1: the piece improves tracking, "
        "by ρ − 1), and the report's claims over a distribution of robots, frictions, disturbances and initial "
        f"errors instead of one run. Grids: {sz['grid']} × {sz['grid']} points; P₁ scale multiplies both channels "
        "of the scenario's P₁, every other gain stays as shipped; the shipped value of each axis is a grid "
        "point (★). "
        + (f"**Horizon shortened to {final:g} s** (not the scenario's)." if final is not None else
           "Every run covers the scenario's whole horizon."))
    lines.append("")
    text = "" if not chart else ("The gain-matched Δ = 0 (`proposed_delta0_matched`) keeps (P₁ + 1/(2π²)) r and drops only Qχ̄: "
            "comparing it with the paper's Δ = 0 separates \"more proportional gain\" from the H∞ term's "
            "structure. ")
    if chart and "proposed_no_nn_matched" in CONTROLLERS:
        ks = {scen: n.get("network_rate", {}).get("share", {}).get("matched_gain_shipped")
              for scen, n in data.get("notes", {}).items()}
        ks = {k: v for k, v in ks.items() if v is not None}
        text += ("For the network, `proposed_no_nn_matched` replaces Ĥᵀξ by the integral action of equal gain "
                 "λ‖ξ‖² ∫r dt (what (4.1) gives with ξ frozen), **matched on the run**: ‖ξ‖² is the median along "
                 "the proposed controller's run of the same cell (simulated first), not the mean along the "
                 "reference at zero error that `fosmc simulate -c proposed_no_nn_matched` uses"
                 + (" — at the shipped gains the run sees " + ", ".join(f"{_g(k, 2)}× that mean on `{scen}`"
                                                                     for scen, k in ks.items())
                    if ks else "")
                 + ". A difference from `proposed` is what the state-dependent basis adds beyond integral action.")
    if text:
        lines += [text, ""]
    if plane:
        lines += [
            "**On plane paths** (" + ", ".join(f"`{n}`" for n in plane) + ") the maps ask the same of `pose_fosmc`, "
            "the paper's controller on the velocity layer (docs/pose.md: e_ν = ν_c − ν, ζ = ∫e_ν, "
            "r = D^{α+1}ζ + e_ν + Aζ, u = Ĥᵀξ + P₁ r + P₂ sign(r) + Δ, Δ = Qζ + r/(2π²)): the same axes on its "
            "`[pose_fosmc]` gains, and its ablations `pose_fosmc_delta0` (Δ = 0), `pose_fosmc_delta0_matched` "
            "(Qζ dropped, (P₁ + 1/(2π²)) r kept), `pose_fosmc_no_nn` (Ĥ ≡ 0) and `pose_fosmc_integer` "
            "(r = e_ν + Aζ). The chart's channels y, Θ become the position and the heading: "
            "ρ_p = L²[‖p_d − p‖](ablation) / L²[‖p_d − p‖](pose_fosmc) and ρ_θ the same of e_θ = Θ_d − Θ, the two "
            "terms the pose gains were tuned on. Not mapped there: the comparison with the existing controller "
            "(Table 1's ordering is the paper's chart result) and the network matched on the run (no pose "
            "counterpart of `proposed_no_nn_matched`). " + claims_note(plane), ""]
    nets = data.get("network") or {}
    if nets:
        lines.append("The network maps vary the learning rate and the payload, not the network itself: what they "
                     "show is about the shipped network (" + "; ".join(
                         f"`{scen}`: {n['nodes']} Gaussian nodes, {n['layout']} layout, width "
                         f"{'from the node spacing' if n['width'] is None else _g(n['width'])}"
                         for scen, n in nets.items())
                     + "). Its nodes, centres and width are not mapped, so \"the network does not help\" is a "
                     "finding about this network, not about RBF networks in this loop.")
        lines.append("")
    for scen, maps in data["maps"].items():
        lines += [f"{heading}# Regime maps — `{scen}`", ""]
        notes = data.get("notes", {}).get(scen, {})
        for key, m in maps.items():
            spec = m.spec
            fam = FAMILIES[spec.task]
            pair = " / ".join(fam.channels)  # the ρ channels, "y / Θ" on the chart
            u_pair = "y / Θ" if fam.task == "chart" else "F / M"  # u's channels: the chart's, or force and moment
            name = f"regimes_{scen}_{key}.png"
            lines.append(f"**{spec.title}** over ({AXES[spec.x].label}, {AXES[spec.y].label}).")
            lines.append("")
            for row in map_summary(m):
                lab = _ABL_LABEL.get(row["ablation"], row["ablation"])
                yl, xl = AXES[spec.y].label.split(" (")[0], AXES[spec.x].label.split(" (")[0]
                parts = []
                for rho, bc in zip(fam.rho, row["best"]):
                    if bc is not None:
                        parts.append(f"{rho} from {_g(bc['min'], 3)} ({yl} {_g(bc['min_at'][0])}, {xl} "
                                     f"{_g(bc['min_at'][1])}) to {_g(bc['max'], 3)} ({yl} {_g(bc['max_at'][0])}, "
                                     f"{xl} {_g(bc['max_at'][1])})")
                best = "; ".join(parts) or "n/a"
                lines.append(f"- {lab}: the piece helps by > 1 % in both channels in {_where(m, row['helps'])}; "
                             f"removing it helps in {_where(m, row['hurts'])}. Range: {best}. "
                             f"At the shipped gains ρ = {_g(row['shipped'][0], 4)} / "
                             f"{_g(row['shipped'][1], 4)}."
                             + (f" Runs that stopped early: proposed {row['failed_proposed']}, ablation "
                                f"{row['failed_ablation']}; in {row['only_ablation_failed']} cells only the "
                                "ablation's run stopped (∞: there the piece keeps the loop within its bounds)."
                                if row["failed_proposed"] or row["failed_ablation"] else ""))
            order = m.table1_order()
            if order is not None:
                lines.append(f"- Table 1's ordering (proposed < existing < Δ = 0, each by > 1 %) holds in both "
                             f"channels in {_where(m, order)}"
                             f"{'' if not order[m.shipped_index()] else ' — including the shipped gains'}; in y alone "
                             f"in {_where(m, m.table1_order(0))}; in Θ alone in {_where(m, m.table1_order(1))}.")
            share = notes.get(key, {}).get("share") if key == "network_rate" else None
            if share:
                c = share["corner_at"]
                lines.append(
                    f"- The network's output after the transient (t ≥ {share['window_s']:g} s), RMS of Ĥᵀξ / RMS of u: "
                    f"{_pct0(share['shipped'][0])} / {_pct0(share['shipped'][1])} ({u_pair}) at the shipped gains — "
                    f"{_share_word(share['shipped'])}, and removing the network changes L² there by "
                    f"{_signed(share['rho_no_nn_shipped'][0])} / {_signed(share['rho_no_nn_shipped'][1])}"
                    + ("" if fam.task == "chart" else f" ({pair})") + "; "
                    f"{_pct0(share['corner'][0])} / {_pct0(share['corner'][1])} at P₁ × {_g(c['p1_scale'])}, "
                    f"λ = {_g(c['learning_rate'])}, where removing it changes L² by "
                    f"{_signed(share['rho_no_nn_corner'][0])} / {_signed(share['rho_no_nn_corner'][1])}.")
            lines.append("")
            att = notes.get(key, {}).get("attribution") if key == "delta" else None
            if att:
                q_e = f"Q{fam.error}"
                lines.append("How much of Δ's effect is its extra proportional gain r/(2π²): share = 1 − (ρ_matched "
                             f"− 1)/(ρ_Δ=0 − 1) per channel where Δ = 0 is worse by > 1 % (the rest is {q_e}'s), at "
                             "the shipped π for every P₁ scale and where Δ matters most (—: Δ = 0 is not worse by "
                             "> 1 %, or only its run stopped early, ∞):")
                lines.append("")
                lines += [f"| P₁ scale | π | ρ, Δ = 0 ({pair}) | ρ, gain-matched ({pair}) | share of r/(2π²) "
                          f"({pair}) | share of {q_e} ({pair}) |", "|---|---|---|---|---|---|"]
                for r in att:
                    mark = " (Δ matters most)" if "most" in r["where"] else ""
                    sh = [("—" if v is None else _pct0(v)) for v in r["share_gain"]]
                    sq = [("—" if v is None else _pct0(1 - v)) for v in r["share_gain"]]
                    lines.append(f"| {_g(r['p1_scale'])}{mark} | {_g(r['attenuation'])} | "
                                 f"{_g(r['rho_delta0'][0], 4)} / {_g(r['rho_delta0'][1], 4)} | "
                                 f"{_g(r['rho_matched'][0], 4)} / {_g(r['rho_matched'][1], 4)} | {sh[0]} / {sh[1]} | "
                                 f"{sq[0]} / {sq[1]} |")
                lines.append("")
            if name in fig_by:
                lines += [f"![{spec.title}, {scen}]({name})", "", f"*{spec.title} on `{scen}`: ρ per channel; "
                          "red: the piece helps; black outline: it helps by > 1 % in both channels"
                          + ("; magenta dashes: Table 1's ordering holds in that channel"
                             if m.table1_order() is not None else "")
                          + "; ∞: only the ablation's run stopped early; grey: the proposed run stopped; "
                          "★: the shipped gains.*", ""]
    for n_claims, claims in enumerate(data["claims"]):
        lines += [f"{heading}# The claims over {claims.draws} draws — `{claims.scenario}`", ""]
        lines.append(
            f"Each draw is one robot (mass, inertia, wheel radius), friction, disturbance (scale, frequency, phase) "
            f"and initial error from the scenario's `[uncertainty]` table (master seed {claims.seed}); every "
            "controller runs on the same draws (common random numbers), so each ratio is paired. Intervals: "
            f"{100 * claims.level:g} % percentile bootstrap of the median ({sz['n_resamples']} resamples, seeded). "
            "**The verdict over the draws** applies the report's rule to the typical draw: a comparison goes the "
            "paper's way when the whole interval of its median paired ratio lies below 0.99, against it when the "
            "interval lies above 1.01, and is a tie otherwise ((3.9): the interval at or below 1); claim (g) does "
            "not discriminate when the Δ = 0 run meets the bound as well. *Per draw* gives how often each verdict "
            "comes out when the check runs on one draw (a time ratio of 0: the existing controller never gets "
            "there); Table 1's run is one such draw (— when the section is made by `fosmc regimes` alone). The "
            "report's verdicts are these distribution verdicts.")
        lines.append("")
        single = {c["id"]: c.get("single_run_verdict", c["verdict"])
                  for c in (analysis or {}).get("claims", [])} if n_claims == 0 else {}
        lines += ["| claim | verdict over the draws | per draw | Table 1's run | comparison (paper: < 1) | "
                  "paper's way in | median ratio [CI] |", "|---|---|---|---|---|---|---|"]
        summary = claims.summary()["claims"]
        for cid, text in claims.claim_text.items():
            comps = [c for c in claims.comparisons if c["claim"] == cid]
            mix = ", ".join(f"{v} {100 * f:.0f} %" for v, f in sorted(summary[cid]["verdicts"].items(),
                                                                       key=lambda kv: -kv[1]))
            first = True
            for c in comps:
                lead = (f"({cid}) {text}", f"**{summary[cid]['verdict']}**", mix, single.get(cid, "—")) \
                    if first else ("", "", "", "")
                lines.append(f"| {lead[0]} | {lead[1]} | {lead[2]} | {lead[3]} | "
                             f"{c['label'].replace('|', chr(92) + '|')} | "
                             f"{100 * c['paper_way']:.0f} % of {c['evaluated']} | "
                             f"{_g(c['median'], 4)} [{_g(c['lo'], 4)}, {_g(c['hi'], 4)}] |")
                first = False
        lines.append("")
        if claims.effort:
            lines.append("The effort behind these rankings over the same draws (median paired ratio [CI]): "
                         + "; ".join(f"{e['label']} {_g(e['median'], 3)} [{_g(e['lo'], 3)}, {_g(e['hi'], 3)}]"
                                     for e in claims.effort) + ".")
            lines.append("")
        contested = [c for c in claims.comparisons if 0.1 <= c["paper_way"] <= 0.9]
        if contested:
            lines.append("What decides the comparisons that go either way (first-order index of the log ratio over "
                         "the draws, Spearman ρ for the direction):")
            lines.append("")
            for c in contested:
                key = f"({c['claim']}) {c['label']}"
                top = ", ".join(f"{d['name']} (S = {d['first_order']:.2f}, ρ = {d['rho']:+.2f})"
                                for d in claims.deciders(key))
                lines.append(f"- {key}: paper's way in {100 * c['paper_way']:.0f} % of draws; {top or 'n/a'}")
            lines.append("")
        lines += ["The pieces over the same draws (ρ = L²(ablation) / L²(proposed); > 1: the piece helps):", "",
                  "| ablation | channel | helps (> 1 %) in | hurts (< −1 %) in | median ρ [CI] |", "|---|---|---|---|---|"]
        for p in claims.pieces:
            lines.append(f"| {p['label']} | {p['channel']} | {100 * p['helps']:.0f} % | {100 * p['hurts']:.0f} % | "
                         f"{_g(p['median'], 4)} [{_g(p['lo'], 4)}, {_g(p['hi'], 4)}] |")
        lines.append("")
        name = f"regimes_claims_{claims.scenario}.png"
        if name in fig_by:
            lines += [f"![Claims over the draws]({name})", "", "*Median paired ratio and its interval per comparison "
                      "(black: claims (a)–(f), the paper says < 1; grey: pieces, > 1 means the piece helps); "
                      "right: the fraction of draws going the paper's way.*", ""]
        sens = data["sensitivity"].get(claims.scenario, {})
        if sens:
            lines += [f"{heading}# Sensitivity — which uncertain parameter moves L² — `{claims.scenario}`", ""]
            negative = min((d["first_order"] for by in sens.values() for ch in ("y", "theta") for d in by[ch]),
                           default=0.0)
            lines.append(
                "First-order indices S_i = Var(E[L² | X_i]) / Var(L²) estimated from the same draws (10 equal-count "
                "bins per input, ω² bias correction; ≈ 0.05 standard error at 200 draws), with Spearman's ρ for the "
                "sign. Chosen over Sobol indices from a Saltelli design, which would need N(d + 2) = "
                f"{claims.draws * (len(claims.inputs) + 2)} extra runs per controller, and over a plain rank "
                "correlation, which misses non-monotone effects (L² grows with |χ̄(0)| whatever its sign)."
                + (f" The index lies on [0, 1]; the bias-corrected estimate of an input without effect scatters "
                   f"around 0 and can fall below it (down to {negative:.2f} here): such values are drawn as 0 and "
                   "read as \"no measurable effect\"." if negative < 0 else ""))
            lines.append("")
            labels = {"ntsmc": "existing", "proposed_delta0": "Δ = 0", "proposed": "proposed"}
            for key, by in sens.items():
                parts = []
                for ch, sym in (("y", "L²[χ̄₁]"), ("theta", "L²[χ̄₂]")):
                    top = ", ".join(f"{d['name']} {d['first_order']:.2f}" for d in by[ch][:3])
                    parts.append(f"{sym}: {top}")
                lines.append(f"- {labels.get(key, key)}: " + "; ".join(parts))
            lines.append("")
            name = f"regimes_sensitivity_{claims.scenario}.png"
            if name in fig_by:
                lines += [f"![Sensitivity]({name})", "", "*First-order indices of each controller's L² per uncertain "
                          "parameter (negative estimates drawn as 0).*", ""]
    t = data["timing"]
    cells = sz["cells"]
    together = " side by side" if t["workers"] > 1 and len(t["phases_s"]) > 1 else ""
    lines.append(f"Cost: {t['total_s']:.1f} s wall with {t['workers']} worker(s) on {t['cpu_count']} CPU(s) "
                 f"({', '.join(f'{k} {v:.1f} s' for k, v in t['phases_s'].items())}{together}); "
                 f"{sz['map_runs']} distinct map runs "
                 f"({cells} cells) and {sz['mc_runs']} Monte Carlo runs. Regenerate with `fosmc regimes` "
                 f"(`--grid {sz['grid']} --draws {sz['draws']}`).")
    lines.append("")
    return "\n".join(lines)


def findings(data: dict) -> dict:
    """The section's numbers for ``report.json`` (the report's merged verdicts and the README read them).

    ``claims_over_draws``: :meth:`~fosmc.experiments.regimes.claims.ClaimsResult.summary` of the first
    scenario's claims; ``claims``: the same for every scenario; ``shipped``: ρ of each ablation
    at the shipped gains (:func:`shipped_effects`); ``maps``: :func:`map_summary` per map (cell
    masks as counts); ``notes``: :func:`map_notes`; ``network``, ``sizes``.
    """
    from fosmc.experiments.regimes.claims import as_json

    maps = {s: {k: [{**{x: y for x, y in r.items() if x not in ("helps", "hurts")},
                     "helps": int(r["helps"].sum()), "hurts": int(r["hurts"].sum()), "cells": int(r["helps"].size)}
                    for r in map_summary(m)] for k, m in by.items()} for s, by in data["maps"].items()}
    out = {"claims": {c.scenario: c.summary() for c in data["claims"]}, "shipped": shipped_effects(data),
           "maps": maps, "notes": data.get("notes", {}), "network": data.get("network", {}), "sizes": data["sizes"],
           "sensitivity": data["sensitivity"]}
    if data["claims"]:
        out["claims_over_draws"] = data["claims"][0].summary()
    return as_json(out)


def to_json(data: dict) -> dict:
    from fosmc.experiments.regimes.claims import as_json

    out = {"maps": {s: {k: m.to_dict() for k, m in maps.items()} for s, maps in data["maps"].items()},
           "map_summary": {s: {k: [{**r, "helps": r["helps"].tolist(), "hurts": r["hurts"].tolist()}
                                   for r in map_summary(m)] for k, m in maps.items()}
                           for s, maps in data["maps"].items()},
           "claims": {c.scenario: c.to_dict() for c in data["claims"]},
           "sensitivity": data["sensitivity"], "timing": data["timing"], "sizes": data["sizes"],
           "final": data["final"], "scenarios": data["scenarios"], "findings": findings(data)}
    return as_json(out)


# ============================================================================ entry points
def section(context) -> tuple:
    """The report section: ``(markdown, [figure paths], data)``; figures are written into ``context.folder``.

    ``context`` is a :class:`RegimesContext`, a mapping or an object with ``folder`` (or
    ``out``) and optionally ``scenario``/``scenarios``, ``grid``, ``draws``, ``final``,
    ``workers``, ``analysis`` (the reproduction's analysis dict, for the single-run verdicts)
    and ``quick`` (the section is skipped in quick mode: an empty section is returned).
    The section's numbers are also written to ``regimes.json`` in the folder; ``data`` is
    :func:`findings` (kept in ``report.json``).
    """
    ctx = RegimesContext.of(context)
    if ctx.quick:
        return "", [], {}
    table1 = (ctx.analysis or {}).get("table1") or []
    if any(not row.get("success", True) for row in table1):
        return (f"## {TITLE}\n\nNot computed: Table 1's runs did not complete on this scenario, so the maps and "
                "the Monte Carlo claims would compare failed runs.\n", [], {})
    data = compute(ctx)
    figs = figures(data, ctx.folder)
    from fosmc.result import atomic_write_text

    atomic_write_text(ctx.folder / "regimes.json", json.dumps(to_json(data), indent=1, allow_nan=False))
    return markdown(data, figs, ctx.analysis), figs, findings(data)


def run(out: str | os.PathLike = "results/regimes", *, scenarios: Sequence[Any] | None = None,
        grid: int = COMMAND_DEFAULTS["grid"], draws: int = COMMAND_DEFAULTS["draws"], final: float | None = None,
        workers: int = 2, mc_runs: Sequence[str] = COMMAND_DEFAULTS["mc_runs"], force: bool = False,
        progress=None) -> Path:
    """``fosmc regimes``: the section on its own, written into ``out`` (replaced as a whole).

    Writes ``regimes.md`` (the section, with a title), ``regimes.json`` and the figures. ``out``
    must be new or a folder fosmc made (:mod:`fosmc.outdir`; ``force`` replaces fosmc output of
    another kind); it is checked before anything runs.
    """
    from fosmc import outdir
    from fosmc.result import atomic_write_text

    out = Path(out)
    tmp = outdir.staging(out, "regimes", force)
    try:
        scenarios = default_scenarios() if not scenarios else tuple(scenarios)
        text, *_ = section(RegimesContext(folder=tmp, scenarios=scenarios, grid=grid, draws=draws, final=final,
                                          mc_runs=tuple(mc_runs), workers=workers, claims_all=True, progress=progress))
        atomic_write_text(tmp / "regimes.md", text.replace(f"## {TITLE}", f"# {TITLE}", 1))
        outdir.publish(tmp, out, "regimes", force)
    except BaseException:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
