"""The paper's claims over a distribution of scenarios, not one run: fractions and intervals.

The report tests each claim of the paper (:func:`fosmc.experiments.reproduction.reproduce` — claims (a)–(g))
on one run per controller. Here the same checks run on every Monte Carlo draw of the
scenario's ``[uncertainty]`` table (:mod:`fosmc.experiments.engine.montecarlo`), with **common random
numbers**: draw i is the same robot, friction, disturbance and initial error for every
controller, so each comparison is paired. For each claim this module reports

* the fraction of draws in which the claim *holds* (the report's own verdict function, with
  its 1 % tie rule, applied to that draw's runs), and
* for each comparison inside the claim, written as a ratio a/b that the paper says is < 1
  (e.g. L²(proposed)/L²(existing)), the fraction of draws going the paper's way and the
  median ratio with a seeded percentile-bootstrap confidence interval.

The same draws give the ablations' ratios L²(ablation)/L²(proposed) over the distribution
(Δ = 0, gain-matched Δ = 0, no network, integer-order surface) and the sensitivity of each
controller's L² to each uncertain parameter (:func:`sensitivity`).

**Why the median and the percentile bootstrap.** A ratio of two L² norms is positive and
skewed, and a draw where one controller barely converges gives an outlier; the median is
robust to both and reads as "the typical draw". The percentile interval of the bootstrap
median needs no variance estimate and is transformation-respecting (the interval of 1/ρ is
the reciprocal interval). BCa's acceleration estimate for the median is unstable (the
jackknife of a median is degenerate), so it is not used. The interval is checked for
coverage on synthetic data with a known median (``tests/test_regimes.py``).

References
----------
.. [1] B. Efron, R. J. Tibshirani, *An Introduction to the Bootstrap*, Chapman & Hall 1993,
   ch. 13 (percentile intervals) and §14.3 (BCa and its acceleration).
.. [2] A. C. Davison, D. V. Hinkley, *Bootstrap Methods and their Application*, CUP 1997, §5.3.
.. [3] A. Saltelli et al., *Global Sensitivity Analysis: The Primer*, Wiley 2008, §1.2.5
   (rank correlation / standardised rank regression coefficients from a Monte Carlo sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from fosmc.config import Scenario, apply_overrides, load_scenario

__all__ = [
    "COMPARISONS",
    "EFFORT",
    "DEFAULT_RUNS",
    "MC_RUNS",
    "PIECES",
    "ClaimsResult",
    "bootstrap_median",
    "claims_over_draws",
    "refuse_plane_path",
    "sensitivity",
    "sensitivity_table",
    "simulate_claims",
]

#: The Monte Carlo runs per draw: key → (registry name, overrides). ``proposed_other`` is the
#: proposed controller with the other initial form of D^{α+1} (claim (g) uses both forms).
MC_RUNS: dict[str, tuple[str, str]] = {
    "ntsmc": ("ntsmc", ""),
    "proposed_delta0": ("proposed_delta0", ""),
    "proposed": ("proposed", ""),
    "proposed_other": ("proposed", "other_derivative"),
    "proposed_delta0_matched": ("proposed_delta0_matched", ""),
    "proposed_no_nn": ("proposed_no_nn", ""),
    "proposed_integer": ("proposed_integer", ""),
}
#: The runs :func:`claims_over_draws` simulates by default: every claim's runs and the Δ and
#: fractional ablations (the network ablation's ratio is 1.000 on every map cell near the shipped
#: gains, so the report's Monte Carlo leaves it out to keep within budget; pass ``runs`` to add it).
DEFAULT_RUNS: tuple[str, ...] = ("ntsmc", "proposed_delta0", "proposed", "proposed_other", "proposed_delta0_matched",
                                 "proposed_integer")
#: Controllers whose runs need every measure of the claims (the rest need only L²).
_FULL = ("ntsmc", "proposed", "proposed_delta0")
#: Series each run records: what the claims' measures read (L², fluctuation, reaching and settling
#: times, TV of τ) and, for the proposed family, what the H∞ inequality (3.9) reads (χ, τ_d, r(0)).
_RECORD_NTSMC = ("error", "error_rate", "tau")
_RECORD_FULL = ("chi", "error", "error_rate", "tau", "tau_d", "r")
_NAN_FIELDS = ("fluct", "reach", "settle")
_SCALARS = ("tv", "energy", "peak", "saturated", "r0", "hinf_lhs", "hinf_rhs", "hinf_r_term", "hinf_chi_term",
            "hinf_dist")


# ============================================================================ statistics
def bootstrap_median(
    x: np.ndarray, *, level: float = 0.95, n_resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """The median of ``x`` and its percentile-bootstrap confidence interval.

    Parameters
    ----------
    x : (n,) array
        Finite values (non-finite ones are dropped; the caller reports how many).
    level : float
        Confidence level in (0, 1).
    n_resamples : int
        Bootstrap resamples R.
    seed : int
        Seeds ``numpy.random.default_rng``: the interval is reproducible.

    Returns
    -------
    (median, lo, hi)
        ``lo``, ``hi`` the (1 − level)/2 and (1 + level)/2 quantiles of the R medians of
        resamples of size n drawn with replacement; NaN when fewer than 2 values.

    References
    ----------
    .. [1] Efron & Tibshirani 1993, eq. (13.5).
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"`level` must lie in (0, 1), got {level!r}")
    if n_resamples < 1:
        raise ValueError(f"`n_resamples` must be >= 1, got {n_resamples!r}")
    x = np.asarray(x, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    med = float(np.median(x))
    if x.size < 2:
        return (med, math.nan, math.nan)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_resamples, x.size))
    meds = np.median(x[idx], axis=1)
    lo, hi = np.quantile(meds, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return (med, float(lo), float(hi))


def sensitivity(inputs: dict[str, np.ndarray], output: np.ndarray, *, bins: int = 10) -> list[dict]:
    """How much of ``output``'s spread each uncertain input explains, from one Monte Carlo sample.

    Parameters
    ----------
    inputs : dict of str to (n,) arrays
        The drawn values of each uncertain parameter (independent draws).
    output : (n,) array
        The quantity of interest per draw (non-finite draws are left out).
    bins : int
        Quantile bins of each input for the first-order index.

    Returns
    -------
    list of dict, sorted by ``first_order`` (largest first)
        ``name``; ``first_order`` — S_i = Var(E[Y | X_i]) / Var(Y), estimated from the given
        sample by binning X_i into ``bins`` equal-count bins, with the one-way-ANOVA bias
        correction ω² = (SS_between − (k − 1) MS_within) / (SS_total + MS_within) (so an
        input without effect scores ≈ 0, not ≈ (k − 1)/n); ``rho`` — Spearman's rank
        correlation (the sign of a monotone effect; |ρ| ≪ √S_i flags a non-monotone one, e.g.
        an initial error of either sign); ``n`` — draws used.

    Notes
    -----
    A given-data estimate of the first-order Sobol index, not a Saltelli design: it reuses
    the draws of the claims (no extra runs), and captures non-monotone effects that a rank
    correlation misses (L² grows with |χ̄(0)| whatever its sign). With n = 200 and k = 10 its
    standard error is about 0.05; interactions are not separated (the indices need not sum
    to 1).

    References
    ----------
    .. [3] Saltelli et al. 2008, §1.2.5 and ch. 4; E. Plischke, E. Borgonovo, C. L. Smith,
       "Global sensitivity measures from given data", Eur. J. Oper. Res. 226:536–550, 2013;
       W. L. Hays, *Statistics*, 1963 (ω²).
    """
    from scipy.stats import rankdata

    if int(bins) != bins or bins < 2:
        raise ValueError(f"`bins` must be an integer >= 2, got {bins!r}")
    y = np.asarray(output, dtype=float)
    keep = np.isfinite(y)
    y = y[keep]
    out: list[dict] = []
    n = y.size
    if n < 2 * bins:
        return out
    ry = rankdata(y)
    sst = float(np.sum((y - y.mean()) ** 2))
    for name, values in inputs.items():
        x = np.asarray(values, dtype=float)[keep]
        if np.ptp(x) == 0 or sst == 0:
            continue
        order = np.argsort(x, kind="stable")
        groups = np.array_split(y[order], bins)
        ssb = float(sum(g.size * (g.mean() - y.mean()) ** 2 for g in groups))
        msw = (sst - ssb) / (n - bins)
        omega2 = (ssb - (bins - 1) * msw) / (sst + msw)
        rho = float(np.corrcoef(rankdata(x), ry)[0, 1])
        out.append({"name": name, "first_order": float(omega2), "rho": rho, "n": int(n)})
    out.sort(key=lambda d: -d["first_order"])
    return out


# ============================================================================ simulation
def _single(result, b: int, names: Sequence[str]):
    """Run ``b`` of ``result`` with contiguous copies of the series ``names`` (for :func:`hinf_inequality`)."""
    from fosmc.result import Result

    return Result(t=result.t, series={k: np.ascontiguousarray(result[k][:, b:b + 1]) for k in names},
                  success=result.success[b:b + 1], message=(result.message[b],), controller=result.controller)


#: The series :func:`fosmc.experiments.reproduction.analysis.hinf_inequality` reads.
_HINF_SERIES = ("error", "chi", "r", "tau_d")


def simulate_claims(job: tuple[str, list[Scenario]]) -> dict:
    """Worker: one batch ``(controller, scenarios)``; every measure the claims use, per run.

    Returns arrays with a leading run axis: ``l2`` (B, 2), ``ok`` (B,), and for the three
    controllers of Table 1 and the proposed controller's other derivative form ``fluct``,
    ``reach``, ``settle`` (B, 2) and ``tv``, ``energy`` (∫‖τ‖² dt), ``peak`` (peak |τ|),
    ``saturated``, ``r0`` and the terms of the H∞ inequality (3.9) ``hinf_*`` (B,) (NaN for the
    other ablations, which need only L²).
    """
    from fosmc.experiments.reproduction.analysis import batch_measures, hinf_inequality
    from fosmc.metrics import control_energy, l2_norm, peak_torque
    from fosmc.simulation import simulate

    controller, scenarios = job
    B = len(scenarios)
    full = controller in _FULL
    out: dict[str, np.ndarray] = {"l2": np.full((B, 2), np.nan), "ok": np.zeros(B, dtype=bool)}
    for name in _NAN_FIELDS:
        out[name] = np.full((B, 2), np.nan)
    for name in _SCALARS:
        out[name] = np.full(B, np.nan)
    try:
        record = (_RECORD_NTSMC if controller == "ntsmc" else _RECORD_FULL) if full else ("error",)
        res = simulate(scenarios, controller, record=record)
    except Exception:  # noqa: BLE001 - retried one by one, each failure recorded as NaN
        if B == 1:
            return out
        parts = [simulate_claims((controller, [s])) for s in scenarios]
        return {k: np.concatenate([p[k] for p in parts]) for k in out}
    out["ok"][:] = np.asarray(res.success, dtype=bool)
    out["l2"][:] = l2_norm(res, "error")  # per run, whatever the batch (fosmc.metrics)
    if not full:
        return out
    per_run = batch_measures(res, [s.actuator.torque_limit for s in scenarios])
    energy, peak = control_energy(res), peak_torque(res)
    for b in range(B):
        if not out["ok"][b]:
            continue
        m = per_run[b]
        for name in _NAN_FIELDS:
            out[name][b] = (m[f"{name}_y"], m[f"{name}_theta"])
        out["tv"][b], out["saturated"][b], out["r0"][b] = m["tv_total"], m["saturated"], m["r0"]
        out["energy"][b], out["peak"][b] = energy[b], peak[b]
        if controller == "proposed" or controller == "proposed_delta0":
            h = hinf_inequality(_single(res, b, _HINF_SERIES), scenarios[b])
            out["hinf_lhs"][b], out["hinf_rhs"][b] = h["lhs"], h["rhs"]
            out["hinf_r_term"][b], out["hinf_chi_term"][b], out["hinf_dist"][b] = (
                h["r_term"], h["chi_term"], h["disturbance_term"])
    return out


# ============================================================================ the study
#: The comparisons inside each claim, as ratios a/b the paper says are < 1:
#: (claim, label, numerator run, denominator run, measure, channel or None).
COMPARISONS: tuple[tuple, ...] = (
    ("a", "L²[χ̄₁]: proposed / existing", "proposed", "ntsmc", "l2", 0),
    ("a", "L²[χ̄₂]: proposed / existing", "proposed", "ntsmc", "l2", 1),
    ("a", "L²[χ̄₁]: proposed / Δ = 0", "proposed", "proposed_delta0", "l2", 0),
    ("a", "L²[χ̄₂]: proposed / Δ = 0", "proposed", "proposed_delta0", "l2", 1),
    ("b", "L²[χ̄₁]: proposed / Δ = 0", "proposed", "proposed_delta0", "l2", 0),
    ("b", "L²[χ̄₂]: proposed / Δ = 0", "proposed", "proposed_delta0", "l2", 1),
    ("b", "fluctuation of χ̄̇₁: proposed / Δ = 0", "proposed", "proposed_delta0", "fluct", 0),
    ("b", "fluctuation of χ̄̇₂: proposed / Δ = 0", "proposed", "proposed_delta0", "fluct", 1),
    ("c", "fluctuation of χ̄̇₁: proposed / existing", "proposed", "ntsmc", "fluct", 0),
    ("c", "fluctuation of χ̄̇₂: proposed / existing", "proposed", "ntsmc", "fluct", 1),
    ("d", "reaching time of |χ̄₁|: proposed / existing", "proposed", "ntsmc", "reach", 0),
    ("d", "settling time of |χ̄₁|: proposed / existing", "proposed", "ntsmc", "settle", 0),
    ("d", "reaching time of |χ̄₂|: proposed / existing", "proposed", "ntsmc", "reach", 1),
    ("d", "settling time of |χ̄₂|: proposed / existing", "proposed", "ntsmc", "settle", 1),
    ("e", "L²[χ̄₁]: existing / Δ = 0", "ntsmc", "proposed_delta0", "l2", 0),
    ("e", "L²[χ̄₂]: existing / Δ = 0", "ntsmc", "proposed_delta0", "l2", 1),
    ("f", "TV[τ_R] + TV[τ_L]: proposed / Δ = 0", "proposed", "proposed_delta0", "tv", None),
    ("g", "(3.9) left / right, scenario's derivative form", "proposed", "proposed", "hinf", None),
    ("g", "(3.9) left / right, other derivative form", "proposed_other", "proposed_other", "hinf", None),
    # contrasts: a bound that also holds without the H∞ term, or without r(0), does not discriminate
    ("g", "(3.9) left / right, Δ = 0 (contrast)", "proposed_delta0", "proposed_delta0", "hinf_contrast", None),
    ("g", "(3.9) left / right without rᵀ(0)M̄(0)r(0), proposed", "proposed", "proposed", "hinf_free", None),
    ("g", "(3.9) left / right without rᵀ(0)M̄(0)r(0), Δ = 0", "proposed_delta0", "proposed_delta0", "hinf_free",
     None),
)
#: The effort behind the rankings over the draws (ratios, not claims): label, numerator, denominator, measure.
EFFORT: tuple[tuple, ...] = (
    ("∫‖τ‖² dt: proposed / existing", "proposed", "ntsmc", "energy"),
    ("peak |τ|: proposed / existing", "proposed", "ntsmc", "peak"),
    ("TV[τ_R] + TV[τ_L]: proposed / existing", "proposed", "ntsmc", "tv"),
    ("∫‖τ‖² dt: proposed / Δ = 0", "proposed", "proposed_delta0", "energy"),
)
#: The ablations over the distribution: key → label (ratio ablation / proposed, > 1: the piece helps).
PIECES: dict[str, str] = {
    "proposed_delta0": "Δ = 0 (the paper's ablation)",
    "proposed_delta0_matched": "Δ = 0, gain-matched (keeps r/(2π²))",
    "proposed_no_nn": "no network (Ĥ ≡ 0)",
    "proposed_integer": "integer-order surface",
}


@dataclass
class ClaimsResult:
    """The claims over the draws (see :func:`claims_over_draws`)."""

    scenario: str
    draws: int
    seed: int
    final_s: float
    inputs: dict[str, np.ndarray]
    runs: dict[str, dict[str, np.ndarray]]
    verdicts: dict[str, list[str]]
    claim_text: dict[str, str]
    comparisons: list[dict]
    pieces: list[dict]
    level: float
    ratios: dict = None  # "(claim) label" → (draws,) paired ratios of each comparison
    effort: list = None  # the median effort ratios of :data:`EFFORT`

    def outcome(self, row: dict) -> bool | str | None:
        """One comparison over the draws, from the bootstrap interval of its median paired ratio.

        True (the paper's way) when the whole interval lies below 1 − :data:`TIE_RTOL`; False when
        it lies above 1 + TIE_RTOL; :data:`~fosmc.experiments.reproduction.paper_claims.TIE` otherwise (the
        typical draw cannot be told from a tie). For the bound (3.9) (``hinf*`` rows): True when
        the interval lies at or below 1, False when above, a tie when it straddles 1. None when
        the interval is not defined.
        """
        from fosmc.experiments.reproduction.paper_claims import TIE, TIE_RTOL

        lo, hi = row["lo"], row["hi"]
        if not (np.isfinite(lo) and np.isfinite(hi)):
            return None
        tol = 0.0 if str(row.get("measure", "")).startswith("hinf") else TIE_RTOL
        if hi < 1.0 - tol or (tol == 0.0 and hi <= 1.0):
            return True
        if lo > 1.0 + tol:
            return False
        return TIE

    def verdict(self, claim: str) -> str:
        """The verdict of ``claim`` over the draws: the report's rule applied to :meth:`outcome` of each comparison.

        For (g) the contrast rows decide whether the bound discriminates: when the proposed
        rows hold and the Δ = 0 row holds too, the verdict is "does not discriminate".
        """
        from fosmc.experiments.reproduction.paper_claims import NOT_DISCRIMINATING, verdict

        rows = [c for c in self.comparisons if c["claim"] == claim]
        checks = [self.outcome(c) for c in rows if c.get("measure") not in ("hinf_contrast", "hinf_free")]
        v = verdict(checks)
        contrast = [self.outcome(c) for c in rows if c.get("measure") == "hinf_contrast"]
        if v == "holds" and contrast and all(x is True for x in contrast):
            v = NOT_DISCRIMINATING
        return v

    def summary(self) -> dict:
        """The claims over the draws for the report (:func:`fosmc.experiments.reproduction.paper_claims.merge_distribution`)."""
        from collections import Counter

        out = {}
        for cid, per_draw in self.verdicts.items():
            n = len(per_draw)
            out[cid] = {"verdict": self.verdict(cid), "fraction_holds": self.fraction(cid),
                        "verdicts": {k: v / n for k, v in Counter(per_draw).items()} if n else {},
                        "comparisons": [{**c, "outcome": self.outcome(c)} for c in self.comparisons
                                        if c["claim"] == cid]}
        return {"scenario": self.scenario, "draws": self.draws, "level": self.level, "claims": out,
                "effort": list(self.effort or [])}

    def deciders(self, key: str, top: int = 2) -> list[dict]:
        """The inputs that explain most of comparison ``key``'s ratio across draws (:func:`sensitivity`)."""
        r = self.ratios[key]
        bins = max(2, min(10, self.draws // 5))
        return sensitivity(self.inputs, np.log(np.where(r > 0, r, np.nan)), bins=bins)[:top] if self.draws >= 4 else []

    def fraction(self, claim: str, verdict: str = "holds") -> float:
        v = self.verdicts[claim]
        return sum(x == verdict for x in v) / len(v) if v else math.nan

    def to_dict(self) -> dict:
        from collections import Counter

        return {"scenario": self.scenario, "draws": self.draws, "seed": self.seed, "final_s": self.final_s,
                "level": self.level,
                "claims": [{"id": k, "claim": self.claim_text.get(k, ""), "verdicts": dict(Counter(v)),
                            "fraction_holds": self.fraction(k), "verdict": self.verdict(k)}
                           for k, v in self.verdicts.items()],
                "comparisons": self.comparisons, "pieces": self.pieces, "effort": self.effort,
                "inputs": {k: v.tolist() for k, v in self.inputs.items()},
                "l2": {k: v["l2"].tolist() for k, v in self.runs.items()}}


def _ratio_row(num: np.ndarray, den: np.ndarray, *, level: float, seed: int, n_resamples: int) -> dict:
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / den
    finite = np.isfinite(ratio)
    med, lo, hi = bootstrap_median(ratio[finite], level=level, n_resamples=n_resamples, seed=seed)
    return {"median": med, "lo": lo, "hi": hi, "n": int(finite.sum()), "ratios": ratio}


def refuse_plane_path(scenario: Scenario) -> None:
    """The claims (a)–(g) are the paper's, about its chart controllers (Table 1, (3.9)): not a plane path's."""
    if scenario.reference.task == "pose":
        raise ValueError(f"the Monte Carlo claims (a)–(g) are the paper's claims about its chart controllers "
                         f"(proposed, proposed_delta0, ntsmc); the scenario {scenario.name!r} tracks a plane path: "
                         "its regime maps are made (pose_fosmc's pieces), the claims are checked on the chart "
                         "scenarios only")


def claims_over_draws(
    scenario: str | Scenario = "paper",
    *,
    draws: int = 200,
    seed: int | None = None,
    final: float | None = None,
    workers: int = 1,
    chunk_size: int = 50,
    executor=None,
    level: float = 0.95,
    n_resamples: int = 2000,
    runs: Sequence[str] = DEFAULT_RUNS,
) -> ClaimsResult:
    """Every claim of the report on ``draws`` Monte Carlo draws of ``scenario``'s ``[uncertainty]``.

    Parameters
    ----------
    scenario : str or Scenario
        Must carry an ``[uncertainty]`` table.
    draws : int
        Monte Carlo draws N (each simulated by every run of ``runs``: common random numbers).
    seed : int, optional
        Master seed of the draws (default the scenario's seed); also seeds the bootstrap.
    final : float, optional
        Horizon in s (default the scenario's).
    workers, chunk_size, executor
        As :func:`fosmc.experiments.regimes.maps.run_tasks`.
    level, n_resamples
        Bootstrap confidence level and resamples.
    runs : sequence of str
        Keys of :data:`MC_RUNS` to simulate (the claims need the first four); default
        :data:`DEFAULT_RUNS`.
    """
    from fosmc.controllers import CONTROLLERS
    from fosmc.experiments.engine.montecarlo import run_scenario
    from fosmc.experiments.regimes.maps import run_tasks
    from fosmc.experiments.reproduction.paper_claims import evaluate_claims
    from fosmc.experiments.reproduction.runplan import form_name, other_initial

    base = load_scenario(scenario) if not isinstance(scenario, Scenario) else scenario
    refuse_plane_path(base)
    if base.uncertainty is None:
        raise ValueError(f"scenario {base.name!r} has no [uncertainty] table to draw from")
    if draws < 2:
        raise ValueError(f"`draws` must be >= 2, got {draws!r}")
    if final is not None:
        base = apply_overrides(base, {"time.final": float(final)})
    seed = int(base.seed if seed is None else seed)
    initial = base.controller.derivative.initial
    other = other_initial(initial)
    scen, inputs_list = [], []
    for i in range(draws):
        s, values = run_scenario(base, seed, i)
        scen.append(s)
        inputs_list.append(values)
    names = list(inputs_list[0])
    inputs = {k: np.array([v[k] for v in inputs_list]) for k in names}
    keys = [k for k in runs if MC_RUNS[k][0] in CONTROLLERS]
    tasks = {}
    for key in keys:
        controller, variant = MC_RUNS[key]
        for i, s in enumerate(scen):
            if variant == "other_derivative":
                s = apply_overrides(s, {"controller.derivative.initial": other})
            # controller "proposed" with the other form must not share a batch with "proposed":
            # the batch key separates them (the derivative form is structural).
            tasks[(key, i)] = (controller, s)
    done = run_tasks(tasks, simulate_claims, workers=workers, chunk_size=chunk_size, executor=executor)
    per_run = {key: {name: np.stack([done[(key, i)][name] for i in range(draws)]) for name in done[(keys[0], 0)]}
               for key in keys}

    # The report's verdicts, draw by draw.
    derivative = {"scenario_form": form_name(initial), "other_form": form_name(other),
                  "other_key": "proposed_other" if "proposed_other" in per_run else None}
    verdicts: dict[str, list[str]] = {}
    claim_text: dict[str, str] = {}
    nan = float("nan")
    for i in range(draws):
        table, meas, hinf = {}, {}, {}
        for key, v in per_run.items():
            table[key] = {"l2_y": float(v["l2"][i, 0]), "l2_theta": float(v["l2"][i, 1])}
            if not v["ok"][i]:
                table[key] = {"l2_y": nan, "l2_theta": nan}
                continue
            meas[key] = {"fluct_y": v["fluct"][i, 0], "fluct_theta": v["fluct"][i, 1],
                         "reach_y": v["reach"][i, 0], "reach_theta": v["reach"][i, 1],
                         "settle_y": v["settle"][i, 0], "settle_theta": v["settle"][i, 1],
                         "tv_total": v["tv"][i], "settle_window_s": nan}
            if math.isfinite(v["hinf_lhs"][i]):
                hinf[key] = {"lhs": v["hinf_lhs"][i], "rhs": v["hinf_rhs"][i], "r_term": v["hinf_r_term"][i],
                             "chi_term": v["hinf_chi_term"][i], "disturbance_term": v["hinf_dist"][i],
                             "ratio": v["hinf_lhs"][i] / v["hinf_rhs"][i], "holds": bool(v["hinf_lhs"][i] <= v["hinf_rhs"][i])}
        for c in evaluate_claims(table, meas, hinf, derivative):
            verdicts.setdefault(c["id"], []).append(c["verdict"])
            claim_text[c["id"]] = c["claim"]

    comparisons = []
    ratios: dict[str, np.ndarray] = {}
    for j, (claim, label, a, b, measure, ch) in enumerate(COMPARISONS):
        if a not in per_run or b not in per_run:
            continue
        if measure.startswith("hinf"):
            num = per_run[a]["hinf_lhs"]
            den = (per_run[a]["hinf_rhs"] if measure != "hinf_free"
                   else per_run[a]["hinf_chi_term"] + per_run[a]["hinf_dist"])
            way = num <= den
        else:
            num, den = per_run[a][measure], per_run[b][measure]
            if ch is not None:
                num, den = num[:, ch], den[:, ch]
            way = np.array([_is_less(x, y) for x, y in zip(num, den)])
        row = _ratio_row(num, den, level=level, seed=seed + j, n_resamples=n_resamples)
        ratios[f"({claim}) {label}"] = row.pop("ratios")
        evaluable = ~(np.isnan(num) | np.isnan(den))  # a time may be inf (never): still a comparison
        row.update({"claim": claim, "label": label, "measure": measure,
                    "paper_way": float(np.mean(way[evaluable])) if evaluable.any() else nan,
                    "evaluated": int(evaluable.sum())})
        comparisons.append(row)
    effort = []
    for j, (label, a, b, measure) in enumerate(EFFORT):
        if a in per_run and b in per_run:
            row = _ratio_row(per_run[a][measure], per_run[b][measure], level=level, seed=seed + 200 + j,
                             n_resamples=n_resamples)
            row.pop("ratios")
            effort.append({"label": label, **row})

    pieces = []
    if "proposed" in per_run:
        p = per_run["proposed"]["l2"]
        for j, (key, label) in enumerate(PIECES.items()):
            if key not in per_run:
                continue
            a = per_run[key]["l2"]
            for ch, sym in ((0, "χ̄₁"), (1, "χ̄₂")):
                row = _ratio_row(a[:, ch], p[:, ch], level=level, seed=seed + 100 + 2 * j + ch, n_resamples=n_resamples)
                r = row.pop("ratios")
                f = np.isfinite(r)
                row.update({"key": key, "label": label, "channel": sym,
                            "helps": float(np.mean(r[f] > 1 + 0.01)) if f.any() else nan,
                            "hurts": float(np.mean(r[f] < 1 - 0.01)) if f.any() else nan})
                pieces.append(row)
    return ClaimsResult(base.name, draws, seed, float(base.time.final), inputs, per_run, verdicts, claim_text,
                        comparisons, pieces, level, ratios, effort)


def _is_less(a: float, b: float) -> bool:
    """a < b by more than the report's tie tolerance (the paper's way); NaN is not."""
    from fosmc.experiments.reproduction.paper_claims import less

    return less(a, b) is True


def sensitivity_table(result: ClaimsResult, keys: Sequence[str] = ("ntsmc", "proposed_delta0", "proposed"),
                      bins: int = 10) -> dict[str, dict[str, list[dict]]]:
    """:func:`sensitivity` of each run's L² per channel to every uncertain input: ``{key: {channel: rows}}``.

    With fewer than 5 draws per bin the bins are fewer (at least 2); with fewer than 4 draws
    the table is empty.
    """
    out: dict[str, dict[str, list[dict]]] = {}
    bins = max(2, min(int(bins), result.draws // 5))
    if result.draws < 4:
        return out
    for key in keys:
        if key not in result.runs:
            continue
        l2 = result.runs[key]["l2"]
        out[key] = {"y": sensitivity(result.inputs, l2[:, 0], bins=bins),
                    "theta": sensitivity(result.inputs, l2[:, 1], bins=bins)}
    return out


def as_json(value: Any):
    """NaN → None, inf → "inf", recursively (for report.json)."""
    if isinstance(value, dict):
        return {k: as_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [as_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return as_json(value.tolist())
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return None if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else v)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
