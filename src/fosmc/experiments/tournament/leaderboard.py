"""The tournament's statistics: leaderboard, rankings, paired comparisons, tuning curves.

Everything here is a function of the tournament's rows (:func:`fosmc.experiments.tournament.run_tournament`):
``trials`` (one row per training run: scenario, controller, round, trial, draw, metrics) and
``heldout`` (one row per held-out run: scenario, plant, controller, config ∈ {tuned, matched},
draw, metrics). Conventions, the same everywhere:

* **Failures.** A run that stopped early has no metrics. The medians of the metrics are over
  the runs that succeeded, with the failure rate beside them (a controller that fails on the
  hard draws looks better on the rest: read both). In the objective J_w, the CVaR and the
  paired comparisons a failed run counts as the worst outcome: J = +∞, L² = +∞.
* **Intervals.** Percentile bootstrap of the statistic over the draws, 95 %, 2000 resamples,
  seeded by the row's names (:func:`fosmc.experiments.regimes.claims.bootstrap_median` for medians):
  the same tables every time.
* **CVaR₉₅ of L²** (L²[χ̄₁] + L²[χ̄₂]): the mean of the worst ⌈5 % of n⌉ draws (Rockafellar &
  Uryasev 2000); with n = 32 held-out draws that is the worst two.
* **Rankings** order the ``tuned`` configurations of one scenario and plant by the median of
  J_w over the held-out draws (failures +∞), at the tournament's w and at every w of
  :data:`fosmc.experiments.tournament.W_GRID` (the same runs rescored: the gains stay those
  tuned at the tournament's w); the ranking **at matched effort** orders the ``matched``
  configurations by their median L² and shows the effort each spent beside the proposed
  controller's.

References
----------
.. [1] B. Efron, R. J. Tibshirani, "An Introduction to the Bootstrap", Chapman & Hall 1993, ch. 13.
.. [2] R. T. Rockafellar, S. Uryasev, "Optimization of conditional value-at-risk", Journal of
   Risk 2(3):21–41, 2000.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
import pandas as pd

from fosmc.experiments.regimes.claims import bootstrap_median
from fosmc.experiments.tournament import CHANNEL_METRICS, CHATTERING_WEIGHT, FAIL_SCORE, W_GRID

__all__ = ["LEVEL", "METRICS", "MetricInfo", "cvar", "family_info", "leaderboard", "matched_ranking", "metric_info",
           "metric_names", "sum_label",
           "objective_values", "paired", "rankings", "trial_table", "tuning_curves"]

#: Confidence level of every interval.
LEVEL = 0.95
#: Bootstrap resamples.
RESAMPLES = 2000


@dataclass(frozen=True)
class MetricInfo:
    """A leaderboard metric: its label, unit and how it is aggregated over the held-out draws."""

    label: str
    unit: str
    description: str
    aggregate: str = "median"  # "median" over successes, "rate" of failures, "cvar", "objective"


#: The leaderboard's metrics, in table order.
METRICS: dict[str, MetricInfo] = {
    "objective": MetricInfo("J_w", "1", "the tuning objective L²₁ + L²₂ + ρC + wĒ, failures +∞", "objective"),
    "l2": MetricInfo("L²₁ + L²₂", "m + rad", "L² (5.1) of both channels over the whole horizon, summed"),
    "l2_y": MetricInfo("L²[χ̄₁]", "m", "L² (5.1) of y"),
    "l2_theta": MetricInfo("L²[χ̄₂]", "rad", "L² (5.1) of Θ"),
    "transient_l2_y": MetricInfo("transient L²[χ̄₁]", "m", "RMS error of y over [0, t_s]"),
    "transient_l2_theta": MetricInfo("transient L²[χ̄₂]", "rad", "RMS error of Θ over [0, t_s]"),
    "steady_rms_y": MetricInfo("steady RMS[χ̄₁]", "m", "RMS error of y over [t_s, T]"),
    "steady_rms_theta": MetricInfo("steady RMS[χ̄₂]", "rad", "RMS error of Θ over [t_s, T]"),
    "iae_y": MetricInfo("IAE[χ̄₁]", "m·s", "∫|error of y| dt"),
    "iae_theta": MetricInfo("IAE[χ̄₂]", "rad·s", "∫|error of Θ| dt"),
    "peak_torque": MetricInfo("max|τ|", "N·m", "largest |wheel torque|"),
    "control_energy": MetricInfo("∫‖τ‖²", "N²·m²·s", "control energy"),
    "tv_torque": MetricInfo("TV[τ]", "N·m", "TV[τ_R] + TV[τ_L] (grid-dependent)"),
    "effort": MetricInfo("Ē", "1", "∫‖τ‖² dt / (2 τ_max² T): mean-square torque over the limit's square"),
    "peak_grip": MetricInfo("peak grip used", "1", "MuJoCo: max |f_t|/(μN); model: max|τ|/(μ N r_w), μ = 0.8"),
    "failure_rate": MetricInfo("failures", "1", "share of held-out draws that stopped early", "rate"),
    "cvar95_l2": MetricInfo("CVaR₉₅[L²₁ + L²₂]", "m + rad", "mean of the worst 5 % of draws, failures +∞", "cvar"),
}


#: Labels of the per-channel metrics of a family other than the chart's (``<metric>_<channel>``).
_CHANNEL_LABELS = {"l2": ("L²[{c}]", "(5.1) of the {c} error"), "transient_l2": ("transient L²[{c}]", "RMS {c} "
                   "error over [0, t_s]"), "steady_rms": ("steady RMS[{c}]", "RMS {c} error over [t_s, T]"),
                   "iae": ("IAE[{c}]", "∫|{c} error| dt")}


def _symbol(channel: str) -> str:
    """A channel's symbol in labels: ``e_theta`` → e_θ; a bare name gets an ``e_``."""
    c = channel.replace("theta", "θ")
    return c if c.startswith("e_") else f"e_{c}"


def metric_info(name: str) -> MetricInfo:
    """The :class:`MetricInfo` of a leaderboard metric: from :data:`METRICS`, or made for a family's
    per-channel metric (``l2_e_x``, ``steady_rms_e_theta`` … of the full-pose task)."""
    if name in METRICS:
        return METRICS[name]
    for base in sorted(_CHANNEL_LABELS, key=len, reverse=True):  # "transient_l2_…" before "l2_…"
        label, text = _CHANNEL_LABELS[base]
        if name.startswith(base + "_"):
            c = name[len(base) + 1:]
            unit = "rad" if c.endswith("theta") else "m"
            return MetricInfo(label.format(c=_symbol(c)), unit + ("·s" if base == "iae" else ""),
                              text.format(c=_symbol(c)))
    raise KeyError(f"no leaderboard metric {name!r}")


def sum_label(channels: Sequence[str]) -> tuple[str, str]:
    """(label, unit) of the summed L² of a family's error channels: the chart's L²₁ + L²₂, else L²[e_x] + …"""
    if tuple(channels) == ("y", "theta"):
        return METRICS["l2"].label, METRICS["l2"].unit
    units = sorted({"rad" if c.endswith("theta") else "m" for c in channels}, key=["m", "rad"].index)
    return " + ".join(f"L²[{_symbol(c)}]" for c in channels), " + ".join(units)


def metric_names(rows: pd.DataFrame, channels: Sequence[str] | None = None) -> list[str]:
    """The leaderboard's metrics for these rows, in table order: the objective, L², the per-channel
    metrics, the effort and grip metrics, then the failure rate and CVaR.

    ``channels`` are the rows' family's error channels (:data:`fosmc.experiments.tournament.FAMILIES`);
    without them, the chart's metrics present in ``rows`` and any other family's that are not all NaN.
    """
    if channels is not None:
        per = [f"{m}_{c}" for m in CHANNEL_METRICS for c in channels]
        return ["objective", "l2", *per, *(m for m, i in METRICS.items() if m != "l2" and i.aggregate == "median"
                                            and not any(m.startswith(b + "_") for b in CHANNEL_METRICS)),
                "failure_rate", "cvar95_l2"]
    names = [m for m, info in METRICS.items() if info.aggregate != "median" or m in rows]
    extra = [c for c in rows.columns if c not in METRICS and any(c.startswith(b + "_") for b in _CHANNEL_LABELS)
             and c != "l2"]
    head = [n for n in names if METRICS[n].aggregate == "objective"]
    return head + [n for n in names if n not in head] + [c for c in extra if not rows[c].isna().all()]


def family_info(metric: str, channels: Sequence[str] | None = None) -> MetricInfo:
    """:func:`metric_info`, with the summed L² (``l2``, ``cvar95_l2``, the objective's text) named for ``channels``."""
    info = metric_info(metric)
    if channels is None or tuple(channels) == ("y", "theta") or metric not in ("l2", "cvar95_l2", "objective"):
        return info
    label, unit = sum_label(channels)
    if metric == "l2":
        return replace(info, label=label, unit=unit, description=f"L² (5.1) of {len(channels)} channels, summed")
    if metric == "cvar95_l2":
        return replace(info, label=f"CVaR₉₅[{label}]", unit=unit)
    return replace(info, description=f"the tuning objective {label} + ρC + wĒ, failures +∞")


def _seed(*parts) -> int:
    return zlib.crc32("/".join(str(p) for p in parts).encode())


def objective_values(rows: pd.DataFrame, weight: float) -> np.ndarray:
    """J_w of each row, +∞ for a failed run (the ranking's convention, not tuning's :data:`FAIL_SCORE`)."""
    J = rows["l2"].to_numpy(float) + CHATTERING_WEIGHT * rows["chattering_index"].to_numpy(float) \
        + weight * rows["effort"].to_numpy(float)
    ok = rows["success"].to_numpy(bool) & np.isfinite(J)
    return np.where(ok, J, math.inf)


def cvar(values: np.ndarray, level: float = 0.95, axis: int = -1) -> np.ndarray | float:
    """CVaR at ``level`` along ``axis``: the mean of the worst ⌈(1 − level) n⌉ values (+∞ among them: +∞)."""
    x = np.asarray(values, dtype=float)
    n = x.shape[axis]
    if n == 0:
        return math.nan
    k = max(1, math.ceil((1.0 - level) * n - 1e-9))
    worst = -np.sort(-x, axis=axis)
    worst = np.take(worst, np.arange(k), axis=axis)
    value = np.mean(worst, axis=axis)  # +∞ stays +∞ (no −∞ here)
    return float(value) if np.ndim(value) == 0 else value


def _median(x: np.ndarray, axis: int = -1):
    """The median along ``axis`` (+∞ allowed: the mean of a number and +∞ is +∞, as the order statistic says)."""
    return np.median(x, axis=axis)


def _mean(x: np.ndarray, axis: int = -1):
    return np.mean(x, axis=axis)


def _bootstrap(x: np.ndarray, stat, seed: int) -> tuple[float, float, float]:
    """(stat(x), lo, hi): percentile bootstrap of a statistic ``stat(x, axis)`` (+∞ allowed in x)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    value = float(stat(x, axis=-1))
    if x.size < 2:
        return value, math.nan, math.nan
    rng = np.random.default_rng(seed)
    stats = stat(x[rng.integers(0, x.size, size=(RESAMPLES, x.size))], axis=1)
    # with +∞ among the resampled statistics, order statistics (no interpolation between ∞ and a number)
    method = "inverted_cdf" if np.isinf(stats).any() else "linear"
    lo, hi = np.quantile(stats, [(1 - LEVEL) / 2, (1 + LEVEL) / 2], method=method)
    return value, float(lo), float(hi)


def leaderboard(heldout: pd.DataFrame, weight: float, channels: dict | None = None) -> pd.DataFrame:
    """One row per controller × scenario × plant × config × metric (see the module docstring).

    ``channels`` maps a scenario to its family's error channels (the metrics and labels of its
    rows: :func:`metric_names`, :func:`family_info`); a scenario not in it gets the metrics its rows have.

    Columns: ``controller``, ``scenario``, ``plant``, ``config``, ``metric``, ``label``, ``unit``,
    ``median``, ``lo``, ``hi``, ``n`` (draws in the statistic), ``failed`` (draws that stopped).
    """
    out = []
    keys = ["scenario", "plant", "controller", "config"]
    for key, rows in heldout.groupby(keys, sort=True):
        ok = rows["success"].to_numpy(bool)
        chs = (channels or {}).get(key[0])
        for metric in metric_names(rows, chs):
            info = family_info(metric, chs)
            seed = _seed(*key, metric)
            if info.aggregate == "objective":
                x = objective_values(rows, weight)
                med, lo, hi = _bootstrap(x, _median, seed)
                n = x.size
            elif info.aggregate == "rate":
                x = (~ok).astype(float)
                med, lo, hi = _bootstrap(x, _mean, seed)
                n = x.size
            elif info.aggregate == "cvar":
                x = np.where(ok, rows["l2"].to_numpy(float), math.inf)
                med, lo, hi = _bootstrap(x, cvar, seed)
                n = x.size
            else:
                x = rows[metric].to_numpy(float)[ok]
                x = x[np.isfinite(x)]
                med, lo, hi = bootstrap_median(x, level=LEVEL, n_resamples=RESAMPLES, seed=seed)
                n = x.size
            out.append({"controller": key[2], "scenario": key[0], "plant": key[1], "config": key[3],
                        "metric": metric, "label": info.label, "unit": info.unit, "median": med, "lo": lo, "hi": hi,
                        "n": int(n), "failed": int((~ok).sum())})
    return pd.DataFrame(out)


def rankings(heldout: pd.DataFrame, weights=W_GRID) -> pd.DataFrame:
    """The ``tuned`` configurations ranked by the median of J_w over the held-out draws, per scenario, plant and w.

    Columns: ``scenario``, ``plant``, ``w``, ``rank`` (1 = best; by the median, then the failure
    rate: equal pairs share a rank; a median of +∞ means failures on half the draws or more),
    ``controller``, ``median``, ``lo``, ``hi``, ``failure_rate``.
    """
    out = []
    tuned = heldout[heldout["config"] == "tuned"]
    for (scenario, plant), part in tuned.groupby(["scenario", "plant"], sort=True):
        for w in weights:
            rows = []
            for controller, runs in part.groupby("controller", sort=True):
                x = objective_values(runs, w)
                med, lo, hi = _bootstrap(x, _median, _seed(scenario, plant, controller, "rank", w))
                rows.append({"scenario": scenario, "plant": plant, "w": float(w), "controller": controller,
                             "median": med, "lo": lo, "hi": hi,
                             "failure_rate": float(1.0 - runs["success"].to_numpy(bool).mean())})
            key = lambda r: (r["median"], r["failure_rate"])  # noqa: E731 - a failure-free tie beats a failing one
            rows.sort(key=lambda r: (*key(r), r["controller"]))
            for r in rows:
                r["rank"] = 1 + sum(1 for o in rows if key(o) < key(r))
            out.extend(rows)
    return pd.DataFrame(out)


def matched_ranking(heldout: pd.DataFrame, reference_of: dict[str, str]) -> pd.DataFrame:
    """The ranking at matched effort, per scenario (model plant): ``matched`` configurations by median L².

    ``reference_of`` maps a scenario to its family's proposed controller (whose ``tuned``
    configuration stands in for its ``matched`` one). Columns: ``scenario``, ``rank``,
    ``controller``, ``l2`` (median, ``l2_lo``, ``l2_hi``), ``effort`` (median, ``effort_lo``,
    ``effort_hi``), ``reference_effort``, ``matched`` (its median effort is within the
    reference's upper interval end: True) and ``failure_rate``.
    """
    out = []
    model = heldout[heldout["plant"] == "model"]
    for scenario, part in model.groupby("scenario", sort=True):
        ref = reference_of[scenario]
        rows = []
        ref_runs = part[(part["controller"] == ref) & (part["config"] == "tuned")]
        ref_ok = ref_runs["success"].to_numpy(bool)
        ref_effort = bootstrap_median(ref_runs["effort"].to_numpy(float)[ref_ok], level=LEVEL,
                                      n_resamples=RESAMPLES, seed=_seed(scenario, ref, "effort"))
        for controller, runs in part.groupby("controller", sort=True):
            config = "tuned" if controller == ref else "matched"
            runs = runs[runs["config"] == config]
            if not len(runs):
                continue
            ok = runs["success"].to_numpy(bool)
            l2 = bootstrap_median(runs["l2"].to_numpy(float)[ok], level=LEVEL, n_resamples=RESAMPLES,
                                  seed=_seed(scenario, controller, "matched-l2"))
            effort = bootstrap_median(runs["effort"].to_numpy(float)[ok], level=LEVEL, n_resamples=RESAMPLES,
                                      seed=_seed(scenario, controller, "matched-effort"))
            failures = float(1.0 - ok.mean())
            rows.append({"scenario": scenario, "controller": controller, "l2": l2[0], "l2_lo": l2[1], "l2_hi": l2[2],
                         "effort": effort[0], "effort_lo": effort[1], "effort_hi": effort[2],
                         "reference_effort": ref_effort[0],
                         "matched": bool(effort[0] <= (ref_effort[2] if np.isfinite(ref_effort[2]) else ref_effort[0])),
                         "failure_rate": failures})
        key = lambda r: (r["l2"] if np.isfinite(r["l2"]) and r["failure_rate"] < 0.5 else math.inf,  # noqa: E731
                         r["failure_rate"])
        rows.sort(key=lambda r: (*key(r), r["controller"]))
        for r in rows:
            r["rank"] = 1 + sum(1 for o in rows if key(o) < key(r))
        out.extend(rows)
    return pd.DataFrame(out)


def paired(heldout: pd.DataFrame, reference_of: dict[str, str], weight: float) -> pd.DataFrame:
    """Each rival against the proposed controller on the same held-out draws (``tuned`` configurations).

    Per scenario, plant and rival: ``won`` / ``lost`` / ``tied`` — the share of draws on which
    the proposed controller's J_w is lower / higher / equal (two failures tie); the median
    paired ratios rival / proposed of L² (``l2_ratio``, over draws both completed), effort Ē
    (``effort_ratio``) and J_w (``j_ratio``), each with its interval (``*_lo``, ``*_hi``), and
    ``both`` the draws both completed.
    """
    out = []
    tuned = heldout[heldout["config"] == "tuned"]
    for (scenario, plant), part in tuned.groupby(["scenario", "plant"], sort=True):
        ref = reference_of[scenario]
        base = part[part["controller"] == ref].set_index("draw").sort_index()
        if not len(base):
            continue
        J_ref = pd.Series(objective_values(base, weight), index=base.index)
        for controller, runs in part.groupby("controller", sort=True):
            if controller == ref:
                continue
            runs = runs.set_index("draw").sort_index()
            draws = base.index.intersection(runs.index)
            a, b = J_ref.loc[draws].to_numpy(), pd.Series(objective_values(runs, weight), index=runs.index).loc[draws]
            b = b.to_numpy()
            won = float(np.mean(a < b))
            lost = float(np.mean(a > b))
            both = base.loc[draws, "success"].to_numpy(bool) & runs.loc[draws, "success"].to_numpy(bool)
            row = {"scenario": scenario, "plant": plant, "controller": controller, "reference": ref,
                   "draws": int(len(draws)), "both": int(both.sum()), "won": won, "lost": lost,
                   "tied": 1.0 - won - lost}
            for name, column in (("l2", "l2"), ("effort", "effort"), ("j", None)):
                if column is None:
                    num, den = b[both], a[both]
                else:
                    num = runs.loc[draws, column].to_numpy(float)[both]
                    den = base.loc[draws, column].to_numpy(float)[both]
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = num / den
                med, lo, hi = bootstrap_median(ratio[np.isfinite(ratio)], level=LEVEL, n_resamples=RESAMPLES,
                                               seed=_seed(scenario, plant, controller, name))
                row[f"{name}_ratio"], row[f"{name}_ratio_lo"], row[f"{name}_ratio_hi"] = med, lo, hi
            out.append(row)
    return pd.DataFrame(out)


def trial_table(trials: pd.DataFrame, weight: float) -> pd.DataFrame:
    """One row per trial: its value (mean J over the training draws, failures :data:`FAIL_SCORE`), mean
    L² and Ē, failures, and its parameters (the ``param.*`` columns it has)."""
    rows = []
    params = [c for c in trials.columns if c.startswith("param.")]
    for (scenario, controller, trial), runs in trials.groupby(["scenario", "controller", "trial"], sort=True):
        ok = runs["success"].to_numpy(bool)
        J = objective_values(runs, weight)
        value = float(np.mean(np.where(np.isfinite(J), J, FAIL_SCORE)))
        row = {"scenario": scenario, "controller": controller, "trial": int(trial), "round": int(runs["round"].iloc[0]),
               "value": value, "l2": float(runs["l2"].mean()) if ok.all() else math.nan,
               "effort": float(runs["effort"].mean()) if ok.all() else math.nan, "failed": int((~ok).sum())}
        first = runs.iloc[0]
        for p in params:
            if np.isfinite(first[p]):
                row[p] = float(first[p])
        rows.append(row)
    return pd.DataFrame(rows)


def tuning_curves(trials: pd.DataFrame, weight: float) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """(scenario, controller) → (trial values, best so far), in trial order."""
    table = trial_table(trials, weight)
    out = {}
    for (scenario, controller), part in table.groupby(["scenario", "controller"], sort=True):
        values = part.sort_values("trial")["value"].to_numpy(float)
        out[(scenario, controller)] = (values, np.minimum.accumulate(values))
    return out
