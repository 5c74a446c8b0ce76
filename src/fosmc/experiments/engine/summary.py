"""What a finished study says: statistics per controller (and grid point), ``summary.md``, figures.

**Statistics** (:func:`statistics`) are computed per group — a controller, and in a sweep a
controller at one grid point — over the runs that reached the final time: ``mean``,
``median``, ``p95`` (linear interpolation between order statistics, numpy's default) and
``worst`` (the largest value: every metric of :data:`fosmc.metrics.METRICS` is
smaller-is-better). Failed runs are counted in ``failed``, never averaged: their metrics are
NaN (see :mod:`fosmc.metrics`). A quantity that never happened within the horizon (a
settling or reaching time of ``inf``) is counted in ``never`` and left out of the
statistics, which are over the runs where it happened: one run that never settles does not
turn the mean settling time into ``inf``. When no run settled the statistics are empty
(NaN, shown as "—") and ``never`` equals the successful runs.

**Files** (:func:`write_outputs`, all written atomically): ``runs.csv`` (the table) and
``runs.parquet`` (the same table, typed),
``summary.csv`` (the statistics, long format), ``summary.md`` (overview tables and the
failure messages), and with ``plot`` the figures in ``figures/``:

* ``l2_distribution.png`` — histograms of L²[χ̄₁] and L²[χ̄₂] per controller;
* ``l2_ecdf.png`` — their empirical distribution functions;
* ``sweep_l2.png`` (1-D grid) — median L² against the grid value per controller, with the
  5–95 % band when there are several runs per point;
* ``sweep_l2_<controller>.png`` (2-D grid) — heatmaps of the mean L², failed cells marked ×.

A grid of three or more axes gets the tables but no sweep figure.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pandas as pd


if TYPE_CHECKING:
    from fosmc.experiments.engine.store import StudyStore


class Plan(Protocol):
    """What the summary reads of a study's plan (:class:`fosmc.experiments.engine.study.Plan` is one).

    Declared here so that this module does not import :mod:`fosmc.experiments.engine.study`, which
    imports this one: the dependency runs study → summary only.
    """

    study: Any  # .grid, .scenario, .controllers, .runs, .kind, .seed
    runs: tuple
    leading: tuple

__all__ = ["headline_channels", "statistics", "summary_markdown", "write_outputs", "STATISTICS"]

STATISTICS = ("mean", "median", "p95", "worst")


def headline_channels(scenario) -> list[tuple[str, str]]:
    """The two error metrics a study's tables and figures lead with, and their labels: L²[χ̄₁] and
    L²[χ̄₂] (5.1) on the chart; the RMS position and heading errors after the transient on a plane
    path (:func:`fosmc.metrics.pose_summary`)."""
    if scenario.reference.task == "pose":
        return [("rms_position", "RMS ‖p_d − p‖ after the transient (m)"),
                ("rms_heading", "RMS e_θ after the transient (rad)")]
    return [("l2_y", "L²[χ̄₁] (m)"), ("l2_theta", "L²[χ̄₂] (rad)")]
_MAX_FAILURES_LISTED = 20


def metric_columns(table: pd.DataFrame, plan: "Plan") -> list[str]:
    """The metric columns of a study table (everything after the leading columns but the status)."""
    return [c for c in table.columns if c not in plan.leading and c not in ("success", "message")]


def group_keys(plan: "Plan") -> list[str]:
    """Columns that identify a group: the controller, and the grid point in a sweep."""
    return ["controller", "point"] if plan.study.grid else ["controller"]


def group_columns(plan: "Plan") -> list[str]:
    """The group keys and, in a sweep, the grid values of the point."""
    return group_keys(plan) + ([f"grid.{a.path}" for a in plan.study.grid] if plan.study.grid else [])


def groups(table: pd.DataFrame, plan: "Plan"):
    """Yield ``(columns, part)`` per group, in table order: ``columns`` maps :func:`group_columns` to values.

    Grouping is by the controller and the point number only, so grid values that are not
    valid group keys (``none``, read back as NaN) are carried along rather than dropped.
    """
    keys = group_keys(plan)
    cols = group_columns(plan)
    for _, part in table.groupby(keys, sort=False):
        first = part.iloc[0]
        yield {c: first[c] for c in cols}, part


def _stats(values: np.ndarray) -> dict[str, float]:
    """Statistics over the finite values; ``never`` counts the +inf ones (never happened)."""
    values = values[~np.isnan(values)]
    never = int(np.count_nonzero(np.isposinf(values)))
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"never": never, **{s: math.nan for s in STATISTICS}}
    return {"never": never, "mean": float(np.mean(values)), "median": float(np.median(values)),
            "p95": float(np.quantile(values, 0.95)), "worst": float(np.max(values))}


def statistics(table: pd.DataFrame, plan: "Plan") -> pd.DataFrame:
    """Long table: group columns, ``metric``, ``runs``, ``failed``, ``never``, mean, median, p95, worst."""
    metrics = metric_columns(table, plan)
    rows = []
    for head, part in groups(table, plan):
        ok = part["success"].to_numpy(dtype=bool)
        for metric in metrics:
            values = part[metric].to_numpy(dtype=float)[ok]
            rows.append({**head, "metric": metric, "runs": len(part), "failed": int((~ok).sum()), **_stats(values)})
    return pd.DataFrame(rows, columns=group_columns(plan) + ["metric", "runs", "failed", "never", *STATISTICS])


# ---------------------------------------------------------------------------- markdown
def _fmt(value) -> str:
    if isinstance(value, str):
        return value
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{float(value):.4g}"


def _cell(value) -> str:
    return _fmt(value).replace("|", "\\|")


def _table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
    return out


def _describe_uncertainty(scenario) -> str:
    unc = scenario.uncertainty
    if unc is None:
        return "none declared: runs differ only in their seeds (disturbance noise, sensor noise)"
    parts = []
    for name in type(unc).model_fields:
        dist = getattr(unc, name)
        if dist is None:
            continue
        lo, hi = dist.range
        if dist.kind == "uniform":
            parts.append(f"`{name}` ~ U[{lo:g}, {hi:g}]")
        else:
            parts.append(f"`{name}` ~ N({dist.mean:g}, {dist.std:g}²) on [{lo:g}, {hi:g}]")
    return ", ".join(parts) if parts else "an empty table: runs differ only in their seeds"


def summary_markdown(table: pd.DataFrame, stats: pd.DataFrame, plan: "Plan") -> str:
    """The text of ``summary.md``."""
    from fosmc._version import __version__
    from fosmc.metrics import METRICS

    study = plan.study
    scn = study.scenario
    n_points = len({r.point for r in plan.runs})
    runs_per_point = max(study.runs, 1)
    metrics = metric_columns(table, plan)
    label = lambda m: METRICS[m].label if m in METRICS else m  # noqa: E731
    unit = lambda m: METRICS[m].unit if m in METRICS else ""  # noqa: E731
    lines = []
    if study.kind == "montecarlo":
        lines.append(f"# Monte Carlo: `{scn.name}` — {study.runs} runs × {len(study.controllers)} controller(s)")
    else:
        lines.append(f"# Sweep: `{scn.name}` — {n_points} grid points × {runs_per_point} run(s) × "
                     f"{len(study.controllers)} controller(s)")
    lines.append("")
    lines.append(f"Controllers: {', '.join(f'`{c}`' for c in study.controllers)}. Horizon {scn.time.final:g} s, "
                 f"h = {scn.time.step:g} s. Master seed {study.seed}.")
    if study.grid:
        shown = lambda v: "none" if v is None else _fmt(v)  # noqa: E731
        lines.append("Grid: " + "; ".join(f"`{a.path}` ∈ {{{', '.join(shown(v) for v in a.values)}}}"
                                          for a in study.grid)
                     + ".")
    if study.runs:
        lines.append(f"Uncertainty (per run): {_describe_uncertainty(scn)}.")
    else:
        lines.append("One run per grid point: the scenario as written (no Monte Carlo draws).")
    lines.append("")
    lines.append(f"Statistics are over the runs that reached the final time; failed runs are counted, not averaged. "
                 f"A time that never came within the horizon (never settled, never reached) is counted in `never` "
                 f"and left out of that metric's statistics. "
                 f"p95 is the 95th percentile, worst the largest value (every metric is smaller-is-better). "
                 f"Every run is a row of `runs.csv` ({len(table)} rows); every statistic of every metric is in "
                 f"`summary.csv`. fosmc {__version__}.")
    lines.append("")
    headline = [m for m in [c for c, _ in headline_channels(plan.study.scenario)] + ["peak_torque"] if m in metrics]
    keys = group_keys(plan)
    lookup = {tuple(r[k] for k in keys) + (r["metric"],): r for r in stats.to_dict("records")}
    counts = []  # (group columns, runs, failed), from the table: present even when no metric could be computed
    for head, part in groups(table, plan):
        counts.append((head, len(part), int((~part["success"].to_numpy(dtype=bool)).sum())))

    def stat(head: dict, metric: str, name: str):
        row = lookup.get(tuple(head[k] for k in keys) + (metric,))
        return None if row is None else row[name]

    if not study.grid:
        lines.append("## Overview")
        lines.append("")
        header = ["controller", "runs", "failed"]
        for m in headline:
            header += [f"{label(m)} mean ({unit(m)})", "median", "p95", "worst"]
        rows = [[head["controller"], n, failed] + [stat(head, m, s) for m in headline for s in STATISTICS]
                for head, n, failed in counts]
        lines += _table(header, rows)
        lines.append("")
        for head, n, failed in counts:
            lines.append(f"## `{head['controller']}` — {n} runs, {failed} failed")
            lines.append("")
            lines += _table(["metric", "unit", *STATISTICS, "never"],
                            [[label(m), unit(m), *[stat(head, m, s) for s in STATISTICS], stat(head, m, "never")]
                             for m in metrics])
            lines.append("")
    else:
        stat_names = ("mean", "p95", "worst") if runs_per_point > 1 else ("mean",)
        for controller in study.controllers:
            part = [c for c in counts if c[0]["controller"] == controller]
            if not part:
                continue
            lines.append(f"## `{controller}`")
            lines.append("")
            header = ["point", *[a.path for a in study.grid], "runs", "failed"]
            for m in headline:
                header += [f"{label(m)} {s}" for s in stat_names]
            rows = [[head["point"], *[head[f"grid.{a.path}"] for a in study.grid], n, failed]
                    + [stat(head, m, s) for m in headline for s in stat_names] for head, n, failed in part]
            lines += _table(header, rows)
            lines.append("")
        if headline:
            lines.append("Units: " + ", ".join(f"{label(m)} in {unit(m)}" for m in headline) + ".")
            lines.append("")

    failed = table[~table["success"].astype(bool)] if len(table) else table
    lines.append(f"## Failures ({len(failed)})")
    lines.append("")
    if len(failed) == 0:
        lines.append("Every run reached the final time.")
    for r in failed.head(_MAX_FAILURES_LISTED).itertuples(index=False):
        where = f"point {getattr(r, 'point')}, " if study.grid else ""
        lines.append(f"- `{r.controller}` {where}run {r.run} (seed {r.seed}): {r.message}")
    if len(failed) > _MAX_FAILURES_LISTED:
        lines.append(f"- ... and {len(failed) - _MAX_FAILURES_LISTED} more (see `runs.csv`)")
    lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- figures
def _successful(table: pd.DataFrame, controller: str, metric: str) -> np.ndarray:
    part = table[(table["controller"] == controller) & table["success"].astype(bool)]
    values = part[metric].to_numpy(dtype=float) if metric in part else np.array([])
    return values[np.isfinite(values)]


def _figures(table: pd.DataFrame, plan: "Plan", folder: Path) -> list[Path]:
    from fosmc.palette import color as colour
    from fosmc.palette import line_style
    from fosmc.plots import LABELS, MARKERS, ecdf_note, ecdf_style, plt, save_figure

    study = plan.study
    channels = headline_channels(study.scenario)
    what = "the RMS errors" if study.scenario.reference.task == "pose" else "L²"
    if not all(m in table for m, _ in channels):
        return []
    written: list[Path] = []
    name = lambda c: LABELS.get(c, c)  # noqa: E731

    if study.runs > 1 or not study.grid:
        fig, axes = plt.subplots(1, 2, figsize=(9.0, 4.0), constrained_layout=True)
        for ax, (metric, text) in zip(axes, channels):
            values = {c: _successful(table, c, metric) for c in study.controllers}
            pooled = np.concatenate([v for v in values.values() if v.size] or [np.array([0.0, 1.0])])
            # One set of bin edges for every controller, so that equal samples draw equal outlines.
            edges = np.histogram_bin_edges(pooled, bins=min(40, max(5, pooled.size // (5 * len(values) or 1))))
            for c in study.controllers:
                if values[c].size:
                    # Δ = 0 may lie on the proposed controller's outline: drawn wider and beneath, it stays visible
                    under = c in MARKERS
                    ax.hist(values[c], bins=edges, histtype="step", linewidth=3.0 if under else 1.4,
                            zorder=1 if under else 2, color=colour(c), linestyle=line_style(c)["linestyle"],
                            label=f"{name(c)} (n = {values[c].size})")
            ax.set_xlabel(text)
            ax.set_ylabel("runs")
            ax.grid(True, alpha=0.3)
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=7, frameon=False)
        note = ecdf_note({c: _successful(table, c, m) for c in study.controllers for m, _ in channels[:1]},
                         mark="wide dash-dot")
        fig.suptitle(f"{plan.study.scenario.name}: distribution of {what} over the successful runs{note}", fontsize=10)
        written += save_figure(fig, folder / "l2_distribution", formats=("png",))

        fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), constrained_layout=True)
        for ax, (metric, text) in zip(axes, channels):
            for c in study.controllers:
                values = np.sort(_successful(table, c, metric))
                if values.size:
                    ax.step(values, np.arange(1, values.size + 1) / values.size, where="post", color=colour(c),
                            label=name(c), **ecdf_style(c, values.size))
            ax.set_xlabel(text)
            ax.set_ylabel("fraction of runs ≤ x")
            ax.set_ylim(0, 1.02)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=7)
        note = ecdf_note({c: _successful(table, c, m) for c in study.controllers for m, _ in channels[:1]})
        fig.suptitle(f"{plan.study.scenario.name}: empirical CDF of {what} (failed runs excluded){note}", fontsize=10)
        written += save_figure(fig, folder / "l2_ecdf", formats=("png",))

    if len(study.grid) == 1:
        axis = study.grid[0]
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in axis.values)
        xs = np.array(axis.values, dtype=float) if numeric else np.arange(len(axis.values))
        fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), constrained_layout=True)
        for ax, (metric, text) in zip(axes, channels):
            for c in study.controllers:
                med, lo, hi = [], [], []
                for p in range(len(axis.values)):
                    part = table[(table["controller"] == c) & (table["point"] == p) & table["success"].astype(bool)]
                    v = part[metric].to_numpy(dtype=float)
                    v = v[np.isfinite(v)]
                    med.append(np.median(v) if v.size else np.nan)
                    lo.append(np.quantile(v, 0.05) if v.size else np.nan)
                    hi.append(np.quantile(v, 0.95) if v.size else np.nan)
                ax.plot(xs, med, marker="o", color=colour(c), label=name(c))
                if study.runs > 1:
                    ax.fill_between(xs, lo, hi, color=colour(c), alpha=0.15, linewidth=0)
            ax.set_xlabel(axis.path)
            ax.set_ylabel(f"median {text}")
            if not numeric:
                ax.set_xticks(xs, [str(v) for v in axis.values])
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=7)
        band = ", 5–95 % band" if study.runs > 1 else ""
        fig.suptitle(f"{plan.study.scenario.name}: {what} against {axis.path} (failed runs excluded{band})", fontsize=10)
        written += save_figure(fig, folder / "sweep_l2", formats=("png",))
    elif len(study.grid) == 2:
        a0, a1 = study.grid
        for c in study.controllers:
            fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.0), constrained_layout=True)
            for ax, (metric, text) in zip(axes, channels):
                grid = np.full((len(a0.values), len(a1.values)), np.nan)
                failed = np.zeros_like(grid, dtype=bool)
                for i in range(len(a0.values)):
                    for j in range(len(a1.values)):
                        p = i * len(a1.values) + j
                        part = table[(table["controller"] == c) & (table["point"] == p)]
                        ok = part["success"].to_numpy(dtype=bool)
                        v = part[metric].to_numpy(dtype=float)[ok]
                        v = v[np.isfinite(v)]
                        grid[i, j] = np.mean(v) if v.size else np.nan
                        failed[i, j] = bool((~ok).any())
                finite = grid[np.isfinite(grid)]
                flat = finite.size > 0 and np.ptp(finite) <= 1e-12 * max(np.max(np.abs(finite)), 1e-300)
                if flat:
                    # Nothing varies over the grid: one colour, no colour bar (a range would be invented).
                    ax.imshow(np.where(np.isfinite(grid), 0.0, np.nan), origin="lower", aspect="auto", cmap="Greys",
                              vmin=-1.0, vmax=4.0)
                    ax.set_title(f"{text}: the same in every cell", fontsize=8)
                else:
                    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
                    fig.colorbar(image, ax=ax, label=f"mean {text}")
                lo, hi = (np.nanmin(grid), np.nanmax(grid)) if finite.size else (0.0, 1.0)
                for i in range(grid.shape[0]):
                    for j in range(grid.shape[1]):
                        if np.isfinite(grid[i, j]):
                            dark = not flat and (grid[i, j] - lo) < 0.6 * (hi - lo)  # viridis is dark at its low end
                            ax.text(j, i + (0.22 if failed[i, j] else 0.0), f"{grid[i, j]:.3g}", ha="center",
                                    va="center", fontsize=7, color="white" if dark else "black")
                for i, j in zip(*np.nonzero(failed)):
                    ax.text(j, i - 0.15, "×", ha="center", va="center", color="red", fontsize=12)
                ax.set_xticks(range(len(a1.values)), [_fmt(v) for v in a1.values], rotation=45, fontsize=7)
                ax.set_yticks(range(len(a0.values)), [_fmt(v) for v in a0.values], fontsize=7)
                ax.set_xlabel(a1.path)
                ax.set_ylabel(a0.path)
            fig.suptitle(f"{name(c)}: mean L² over the grid, cell values written (× = a run failed)", fontsize=10)
            written += save_figure(fig, folder / f"sweep_l2_{c}", formats=("png",))
    return written


def parquet_bytes(table: pd.DataFrame) -> bytes:
    """``table`` as Parquet (pyarrow): the same rows and values as ``runs.csv``, typed."""
    buffer = io.BytesIO()
    table.to_parquet(buffer, engine="pyarrow", index=False)
    return buffer.getvalue()


def write_parquet(path: Path, table: pd.DataFrame) -> Path:
    """``table`` as Parquet (:func:`parquet_bytes`), written atomically."""
    from fosmc.result import atomic_write_bytes

    atomic_write_bytes(path, parquet_bytes(table))
    return path


def write_outputs(plan: "Plan", store: "StudyStore", table: pd.DataFrame, plot: bool = True) -> list[Path]:
    """Write ``runs.csv``, ``summary.csv``, ``summary.md`` and (``plot``) the figures; return their paths.

    Every file goes through the store, so the folder's manifest records it with its checksum
    (:mod:`fosmc.outdir`); the figures are drawn into a fresh hidden folder and moved in.
    """
    import shutil
    import tempfile

    from fosmc.experiments.engine.store import FIGURES

    stats = statistics(table, plan)
    paths = [store.write_table("runs.csv", table), store.write_file("runs.parquet", parquet_bytes(table)),
             store.write_table("summary.csv", stats),
             store.write_file("summary.md", summary_markdown(table, stats, plan).encode("utf-8"))]
    if plot and len(table):
        from fosmc.outdir import LEFTOVER_SUFFIX

        scratch = Path(tempfile.mkdtemp(prefix=".figures.", suffix=LEFTOVER_SUFFIX, dir=store.root))
        try:
            for drawn in _figures(table, plan, scratch):
                paths.append(store.move_in(drawn, f"{FIGURES}/{drawn.name}"))
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    return paths
