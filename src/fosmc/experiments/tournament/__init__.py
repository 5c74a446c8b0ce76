"""The tournament: the paper's controller against the standard methods, each tuned as hard, scored apart.

**Entrants** (:data:`ENTRANTS`) are registered controllers with a search space over their gain
table; a family (:data:`FAMILIES`) groups the entrants that solve the same task, names the
family's proposed controller (its *reference*, the one every other is compared with), its
scenarios and the error it is scored on. The chart family is the paper's: ``proposed``, its
baseline ``ntsmc`` and the rivals ``smc``, ``super_twisting``, ``ctc_pd``, ``ctc_pid``, ``lqr``,
``nmpc``, ``adaptive_nn_smc`` (:mod:`fosmc.controllers`), on ``paper`` and ``traction``, scored
on χ̄ = [y, Θ]. The full-pose family (docs/pose.md) is fosmc's extension ``pose_fosmc`` against
Fierro & Lewis's ``backstepping`` and the ``kanayama_pd`` baseline, on ``circle`` and
``lemniscate``, scored on Kanayama's pose error (e_x, e_y, e_θ) in the robot frame. Entrants
compete within their family.

**Equal tuning** (safe-control-gym's discipline). Every entrant gets the same budget: ``trials``
parameter sets, each simulated on the same ``draws`` *training* draws of the scenario's
``[uncertainty]`` table (master seed ``seed``), proposed by Optuna's TPE sampler in rounds of
``per_round`` sets. A round is one chunk: its sets × draws run as one batched simulation
(gains differ run by run; runs that differ in a structural option — the proposed controller's
α, NTSMC's p/q — go in one batch per option). The sampler of round k is seeded from
(seed, scenario, entrant, k) and sees every earlier trial, rebuilt from the stored chunks, so a
round's proposals are a function of the stored results alone: a tournament resumed after a
kill proposes exactly what the uninterrupted one would have.

**The objective** (minimised; the mean over the training draws of)::

    J_w = L²[χ̄₁] + L²[χ̄₂] + ρ C + w Ē   (full pose: L²[e_x] + L²[e_y] + L²[e_θ] + ρ C + w Ē),

L² of (5.1) over the whole horizon (m + rad: the paper's figure of merit, in which the
transient weighs as it lasts), C = (TV[τ_R] + TV[τ_L]) / (4 τ_max T) full-range torque swings
per second (ρ = 10⁻³ s, the price ``fosmc tune`` uses, so that no entrant wins by switching
± its limit at 1 kHz), and the effort Ē = ∫‖τ‖² dt / (2 τ_max² T), the mean-square wheel
torque as a fraction of the limit's square (0 … 1): with the default w = 1, spending 10 % of
the limit as RMS torque (Ē = 0.01) costs 1 cm of L². Every entrant faces the scenario's
torque limit. A training run that stops early scores :data:`FAIL_SCORE`. Why this objective
and not "L² subject to a cap on TV[τ]": a cap is a cliff the sampler cannot see past, and it
hides what each entrant pays for its error; a price puts error and effort on one scale, and
the dependence of the ranking on that price w is reported (the held-out runs rescored at
every w of :data:`W_GRID`, and the Pareto front of error against effort), not hidden.

**Scoring** on *held-out* draws: other seeds (master seed ``seed + 1``: other plants, frictions,
initial errors, disturbance phases and noise realisations), ``holdout`` draws on the model and
``mujoco_draws`` of the same draws on MuJoCo with rubber grip (μ = :data:`MUJOCO_GRIP`; tuned
on the model only: the physics engine tests the transfer). Two configurations per entrant:
``tuned`` (its best trial) and ``matched`` (its trial with the least L² among those whose
training effort Ē does not exceed the proposed controller's tuned one: the ranking at matched
effort; when it is the tuned trial, the tuned runs are copied). The entrants whose scenario
gains were tuned on these very scenarios before (``fosmc tune``: the proposed controller and
NTSMC) are also scored ``shipped``, with those gains, beside the ranking but not in it. Statistics and tables: :mod:`fosmc.experiments.tournament.leaderboard`; the report section and
files: :mod:`fosmc.experiments.tournament.report`.

**Execution and storage.** Chunks run on the study executors
(:mod:`fosmc.experiments.engine.executors`: serial, local processes, threads, Dask) and are stored as
they finish in a study folder (:class:`fosmc.experiments.engine.store.StudyStore`: a manifest with
the tournament's spec and hash, one checksummed CSV per chunk, a lock). Each (scenario,
entrant) is a pipeline — its rounds one after the other, then its scoring chunks — and all
pipelines run at once, so the workers stay busy while the slow entrant (``nmpc``) tunes.

References
----------
.. [1] Z. Yuan et al., "safe-control-gym: a unified benchmark suite for safe learning-based
   control and reinforcement learning in robotics", IEEE RA-L 7(4):11142–11149, 2022
   (equal tuning budgets, training and evaluation seeds apart).
.. [2] J. Bergstra, R. Bardenet, Y. Bengio, B. Kégl, "Algorithms for hyper-parameter
   optimization", NeurIPS 2011 (TPE); T. Akiba et al., "Optuna", KDD 2019.
.. [3] Kumar & Chaudhary 2025, eq. (5.1).
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
import time
import warnings
import zlib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from fosmc._version import __version__
from fosmc.config import Scenario, ScenarioError, apply_overrides, load_scenario
from fosmc.experiments.engine.executors import Executor, SerialExecutor
from fosmc.experiments.engine.montecarlo import run_scenario

__all__ = [
    "Budget",
    "Choice",
    "DEFAULT",
    "ENTRANTS",
    "EFFORT_WEIGHT",
    "Entrant",
    "FAIL_SCORE",
    "FAMILIES",
    "MUJOCO_GRIP",
    "Param",
    "QUICK",
    "REPORT",
    "TIMING_COLUMNS",
    "Tournament",
    "TournamentInterrupted",
    "TournamentResult",
    "W_GRID",
    "objective",
    "run_chunk",
    "run_tournament",
]

#: The grip μ of the MuJoCo plant in the scoring (rubber on a floor; the ``traction`` scenario's).
MUJOCO_GRIP = 0.8
#: J of a training run that stops early (≈ 100 × a good entrant's J): the sampler learns to avoid it.
FAIL_SCORE = 10.0
#: The default price w of the effort Ē in J_w (module docstring).
EFFORT_WEIGHT = 1.0
#: The price ρ of one full-range torque swing per second (``fosmc tune``'s).
CHATTERING_WEIGHT = 1e-3
#: The effort prices the held-out runs are rescored at (the ranking's dependence on w).
W_GRID = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0)


# ============================================================================ entrants
@dataclass(frozen=True)
class Param:
    """One searched gain: a dotted scenario path, sampled log-uniformly (or uniformly) in [low, high]."""

    path: str
    low: float
    high: float
    log: bool = True


@dataclass(frozen=True)
class Choice:
    """A structural option searched as a category: ``options`` are dicts of dotted path → value."""

    name: str
    options: tuple


@dataclass(frozen=True)
class Entrant:
    """A controller in the tournament: its family and its search space.

    ``chunk_runs`` splits this entrant's batches into chunks of at most that many runs (None:
    one chunk per round), so that the workers share a slow entrant's round: a plain-Python
    controller (``nmpc``) gains nothing from large batches, and one worker alone on its
    rounds would be the tournament's critical path.
    """

    controller: str
    family: str
    space: tuple
    chunk_runs: int | None = None

    @property
    def dimensions(self) -> int:
        return len(self.space)


def _pair(path: str, low: float, high: float) -> tuple[Param, Param]:
    """Both channels of a per-channel gain, searched apart."""
    return Param(f"{path}.0", low, high), Param(f"{path}.1", low, high)


def _kinematic(section: str) -> tuple[Param, Param, Param]:
    """Kanayama's K_x (1/s), K_y (1/m²), K_θ (1/m) of a full-pose entrant: the same box for all three."""
    return (Param(f"{section}.kinematic.K_x", 0.3, 100.0), Param(f"{section}.kinematic.K_y", 0.1, 1e3),
            Param(f"{section}.kinematic.K_theta", 0.3, 300.0))


#: The search spaces. Ranges are generous boxes by the gain's role, the same for the same role
#: across entrants (a bandwidth λ or A in [0.3, 100] 1/s; a switching gain in χ̈ units in
#: [0.01, 30]; a feedback gain on r in the units of u in [0.1, 1000]), never centred on tuned
#: values: the proposed controller's shipped gains were tuned on these scenarios, and starting
#: there would be a head start no rival has.
ENTRANTS: dict[str, Entrant] = {
    "proposed": Entrant("proposed", "chart", (
        *_pair("controller.A", 0.3, 100.0), *_pair("controller.P1", 0.1, 1000.0),
        *_pair("controller.P2", 1e-3, 10.0), *_pair("controller.Q", 0.1, 1000.0),
        Param("controller.attenuation", 0.05, 10.0), Param("controller.network.learning_rate", 0.01, 100.0),
        Choice("alpha", ({"controller.alpha": 0.25}, {"controller.alpha": 0.5}, {"controller.alpha": 0.75})))),
    "ntsmc": Entrant("ntsmc", "chart", (
        *_pair("ntsmc.beta", 0.03, 30.0), *_pair("ntsmc.gain", 0.01, 30.0),
        Choice("p_q", ({"ntsmc.p": 7, "ntsmc.q": 5}, {"ntsmc.p": 5, "ntsmc.q": 3}, {"ntsmc.p": 9, "ntsmc.q": 5})))),
    "smc": Entrant("smc", "chart", (
        *_pair("smc.lam", 0.3, 100.0), *_pair("smc.gain", 0.01, 30.0), *_pair("smc.boundary", 1e-3, 1.0))),
    "super_twisting": Entrant("super_twisting", "chart", (
        *_pair("super_twisting.lam", 0.3, 100.0), *_pair("super_twisting.k1", 0.01, 30.0),
        *_pair("super_twisting.k2", 0.01, 100.0))),
    "ctc_pd": Entrant("ctc_pd", "chart", (*_pair("ctc_pd.kp", 0.1, 1e4), *_pair("ctc_pd.kd", 0.1, 200.0))),
    "ctc_pid": Entrant("ctc_pid", "chart", (
        *_pair("ctc_pid.kp", 0.1, 1e4), *_pair("ctc_pid.kd", 0.1, 200.0), *_pair("ctc_pid.ki", 0.01, 1e5))),
    # R fixed (its scale is Q's): K_p = √(q_error / r) / m in χ̈ units spans the same decades as ctc's K_p
    "lqr": Entrant("lqr", "chart", (*_pair("lqr.q_error", 1e-2, 1e8), *_pair("lqr.q_rate", 1e-4, 1e6))),
    "nmpc": Entrant("nmpc", "chart", (
        *_pair("nmpc.q_error", 0.1, 1e5), *_pair("nmpc.q_rate", 1e-3, 1e3), Param("nmpc.r_torque", 1e-5, 10.0),
        Param("nmpc.terminal", 0.1, 100.0)), chunk_runs=8),
    "adaptive_nn_smc": Entrant("adaptive_nn_smc", "chart", (
        *_pair("adaptive_nn_smc.lam", 0.3, 100.0), *_pair("adaptive_nn_smc.kv", 0.1, 1000.0),
        *_pair("adaptive_nn_smc.ks", 1e-3, 10.0), *_pair("adaptive_nn_smc.boundary", 1e-3, 1.0),
        Param("adaptive_nn_smc.network.learning_rate", 0.01, 100.0))),
    # the full-pose family (docs/pose.md): Kanayama's kinematic gains in the same boxes for all three
    # (K_x a bandwidth, 1/s; K_y, 1/m², and K_θ, 1/m, spanning the shipped and start gains by decades);
    # the velocity loops by role: a bandwidth (K₄, A) in [0.3, 1000] 1/s, a feedback gain on the
    # velocity error in the units of the force (K_P, P₁) in [1, 10⁴] = the robot's 10 kg × the same
    # bandwidths, a switching gain (P₂) in [10⁻³, 10] N
    "pose_fosmc": Entrant("pose_fosmc", "pose", (
        *_kinematic("pose_fosmc"),
        *_pair("pose_fosmc.A", 0.3, 1000.0), *_pair("pose_fosmc.P1", 1.0, 1e4), *_pair("pose_fosmc.P2", 1e-3, 10.0),
        *_pair("pose_fosmc.Q", 0.1, 1000.0), Param("pose_fosmc.attenuation", 0.05, 10.0),
        Param("pose_fosmc.network.learning_rate", 0.01, 100.0),
        # α and the raw (the paper's) or Caputo form of D^{α+1}ζ, the options `fosmc tune` searches
        Choice("alpha_initial", tuple({"pose_fosmc.alpha": a, "pose_fosmc.derivative.initial": i}
                                      for a in (0.25, 0.5, 0.75) for i in ("none", "caputo"))))),
    "backstepping": Entrant("backstepping", "pose", (*_kinematic("backstepping"), *_pair("backstepping.K4", 0.3, 1000.0))),
    "kanayama_pd": Entrant("kanayama_pd", "pose", (
        *_kinematic("kanayama_pd"), *_pair("kanayama_pd.kp", 1.0, 1e4), *_pair("kanayama_pd.kd", 1e-3, 100.0))),
}

#: Decades either side of a gain's default that :func:`entrant` searches for an entrant without a row above.
AUTO_SPAN = 1.5


def entrant(name: str) -> Entrant:
    """The entrant ``name``: its row of :data:`ENTRANTS`, or one made from its registered gain table.

    A controller with no row (a family's new entrant, a plug-in) is searched over every
    non-structural positive number of its gain table, log-uniformly within :data:`AUTO_SPAN`
    decades of the table's default (pairs channel by channel). Note that this centres the box
    on the defaults: if those were tuned on the tournament's scenarios, say so beside the results.
    """
    if name in ENTRANTS:
        return ENTRANTS[name]
    from fosmc.controllers import CONTROLLERS

    spec = CONTROLLERS.get(name)
    if spec is None or spec.gains is None:
        raise ValueError(f"`--controller` {name!r} is not a registered controller with a gain table")
    family = next((f for f, v in FAMILIES.items() if name in v["entrants"]), "chart")
    space: list = []

    def walk(model, prefix):
        defaults = model()
        for field_name, info in type(defaults).model_fields.items():
            if (info.json_schema_extra or {}).get("structural"):
                continue
            value = getattr(defaults, field_name)
            path = f"{prefix}.{field_name}"
            if hasattr(value, "model_fields"):
                walk(type(value), path)
            elif isinstance(value, float) and value > 0:
                space.append(Param(path, value / 10**AUTO_SPAN, value * 10**AUTO_SPAN))
            elif isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, float) and v > 0 for v in value):
                space.extend(Param(f"{path}.{k}", v / 10**AUTO_SPAN, v * 10**AUTO_SPAN) for k, v in enumerate(value))

    walk(spec.gains, spec.section)
    if not space:
        raise ValueError(f"controller {name!r} has no positive gain to search; give it a row of ENTRANTS")
    return Entrant(name, family, tuple(space))


#: The families: the proposed controller every entrant is compared with, the entrants, the scenarios,
#: the entrants also scored with their scenario gains, the scored error series and its channels, and
#: the per-channel columns of the report's ranking table. A family joins with one entry here (its
#: entrants get :func:`entrant`'s search space unless they have a row above).
FAMILIES: dict[str, dict[str, Any]] = {
    "chart": {"reference": "proposed", "scenarios": ("paper", "traction"),
              "entrants": ("proposed", "ntsmc", "smc", "super_twisting", "ctc_pd", "ctc_pid", "lqr", "nmpc",
                           "adaptive_nn_smc"),
              # entrants whose scenario gains were tuned on these scenarios (`fosmc tune`): scored as shipped
              # too, beside the ranking (not in it), to show what the tournament's budget costs them
              "shipped": ("proposed", "ntsmc"),
              # the error series scored and its channels: L² = Σ over them of (5.1)
              "error": ("error", ("y", "theta")),
              # the per-channel columns of the report's ranking table
              "columns": ("transient_l2_y", "steady_rms_y")},
    # the full pose (docs/pose.md): fosmc's FO-SMC on the velocity layer against Fierro & Lewis's
    # backstepping and Kanayama's PD baseline; all three scenario gains came from one `fosmc tune`
    "pose": {"reference": "pose_fosmc", "scenarios": ("circle", "lemniscate"),
             "entrants": ("pose_fosmc", "backstepping", "kanayama_pd"),
             "shipped": ("pose_fosmc", "backstepping", "kanayama_pd"),
             # Kanayama's error in the robot frame, (e_x, e_y, e_θ): L² = L²[e_x] + L²[e_y] + L²[e_θ]
             "error": ("pose_error", ("e_x", "e_y", "e_theta")),
             "columns": ("steady_rms_e_x", "steady_rms_e_y", "steady_rms_e_theta")},
}


def family_of(scenario: Scenario) -> str:
    """The family whose entrants can run ``scenario``: its reference's task ("chart" or "pose")."""
    return scenario.reference.task


# ============================================================================ the spec
@dataclass(frozen=True)
class Budget:
    """How much every entrant gets (the same for all) and how much is scored.

    Attributes
    ----------
    trials : int
        Parameter sets tried per entrant and scenario.
    per_round : int
        Sets proposed at once by the sampler and simulated as one batch.
    draws : int
        Training draws each set is simulated on.
    holdout : int
        Held-out draws scored on the model.
    mujoco_draws : int
        Held-out draws (the first of them) scored on MuJoCo; 0 skips the physics engine.
    startup : int
        Random trials before TPE models the results (Optuna's ``n_startup_trials``).
    final : float, optional
        Horizon override (``--quick``); default each scenario's own.
    """

    trials: int = 48
    per_round: int = 8
    draws: int = 4
    holdout: int = 32
    mujoco_draws: int = 6
    startup: int = 16
    final: float | None = None

    def __post_init__(self) -> None:
        for name in ("trials", "per_round", "draws", "holdout", "startup"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"`{name}` must be an integer >= 1, got {value!r}")
        if int(self.mujoco_draws) != self.mujoco_draws or not 0 <= self.mujoco_draws <= self.holdout:
            raise ValueError(f"`mujoco_draws` must be an integer in [0, holdout = {self.holdout}], "
                             f"got {self.mujoco_draws!r}")
        if self.final is not None and not (math.isfinite(self.final) and self.final > 0):
            raise ValueError(f"`final` must be > 0 s, got {self.final!r}")

    @property
    def rounds(self) -> int:
        return math.ceil(self.trials / self.per_round)


#: ``fosmc tournament``: the default budget.
DEFAULT = Budget()
#: ``fosmc tournament --quick``: a 5 s horizon, a handful of trials and draws (labelled QUICK).
QUICK = Budget(trials=8, per_round=4, draws=2, holdout=8, mujoco_draws=2, startup=4, final=5.0)
#: The report section of ``fosmc reproduce``: the model only, one round of random trials, few draws.
REPORT = Budget(trials=8, per_round=8, draws=1, holdout=8, mujoco_draws=0, startup=8)


@dataclass(frozen=True)
class Tournament:
    """What to run (see the module docstring).

    Parameters
    ----------
    scenarios : sequence of str or Scenario
        Base scenarios (names, TOML paths or Scenario objects); default the families' own (those of
        the families of ``entrants``, if given).
    entrants : sequence of str
        Controllers (keys of :data:`ENTRANTS`); default every entrant of each scenario's family.
        The family's proposed controller is always included (everything is compared with it).
    budget : Budget
    seed : int
        Master seed of the training draws; the held-out draws use ``seed + 1``.
    effort_weight : float
        w of J_w.
    """

    scenarios: tuple = ()
    entrants: tuple = ()
    budget: Budget = DEFAULT
    seed: int = 2025
    effort_weight: float = EFFORT_WEIGHT

    def __post_init__(self) -> None:
        # default: the scenarios of every family (of the families of the named entrants, if any)
        names = tuple(self.scenarios) or tuple(n for f in FAMILIES.values() for n in f["scenarios"]
                                               if not self.entrants or set(self.entrants) & set(f["entrants"]))
        bases = []
        for item in names:
            base = item if isinstance(item, Scenario) else load_scenario(item)
            if self.budget.final is not None:
                base = apply_overrides(base, {"time.final": float(self.budget.final)})
            if base.uncertainty is None:
                raise ScenarioError(f"`scenario` {base.name!r} has no [uncertainty] table: the tournament tunes on "
                                    "draws of it and scores on other draws")
            bases.append(base)
        if len({b.name for b in bases}) != len(bases):
            raise ValueError(f"`--scenario` names a scenario twice: {[b.name for b in bases]}")
        object.__setattr__(self, "scenarios", tuple(bases))
        known = {n for f in FAMILIES.values() for n in f["entrants"]}
        for name in self.entrants:
            if name not in known:
                raise ValueError(f"`--controller` must be one of {', '.join(sorted(known))}, got {name!r}")
        if len(set(self.entrants)) != len(self.entrants):
            raise ValueError(f"`--controller` names a controller twice: {list(self.entrants)}")
        object.__setattr__(self, "entrants", tuple(self.entrants))
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"`--seed` must be an integer >= 0, got {self.seed!r}")
        if not (math.isfinite(self.effort_weight) and self.effort_weight >= 0):
            raise ValueError(f"`--effort-weight` must be >= 0, got {self.effort_weight!r}")

    def entrants_of(self, base: Scenario) -> tuple[str, ...]:
        """The entrants that run on ``base``: its family's, restricted to ``entrants`` if given, reference first."""
        family = FAMILIES[family_of(base)]
        chosen = [c for c in family["entrants"] if not self.entrants or c in self.entrants]
        reference = family["reference"]
        return (reference,) + tuple(c for c in chosen if c != reference)

    def reference_of(self, base: Scenario) -> str:
        return FAMILIES[family_of(base)]["reference"]

    def shipped_of(self, base: Scenario) -> tuple[str, ...]:
        """The entrants also scored with the scenario's own gains (``shipped``): tuned there before."""
        return tuple(c for c in FAMILIES[family_of(base)].get("shipped", ()) if c in self.entrants_of(base))

    @property
    def plants(self) -> tuple[str, ...]:
        return ("model", "mujoco") if self.budget.mujoco_draws else ("model",)

    def spec(self) -> dict:
        """JSON-compatible description of everything the results depend on."""
        return {"kind": "tournament", "scenarios": [b.to_dict() for b in self.scenarios],
                "entrants": {b.name: list(self.entrants_of(b)) for b in self.scenarios},
                "spaces": {name: [asdict(p) if isinstance(p, Param) else {"name": p.name, "options": list(p.options)}
                                  for p in entrant(name).space] for b in self.scenarios for name in self.entrants_of(b)},
                "budget": asdict(self.budget), "seed": int(self.seed), "effort_weight": float(self.effort_weight),
                "chattering_weight": CHATTERING_WEIGHT, "fail_score": FAIL_SCORE, "mujoco_grip": MUJOCO_GRIP,
                "fosmc_version": __version__}


# ============================================================================ the objective
def objective(l2_sum, chattering_index, effort, success, weight: float = EFFORT_WEIGHT):
    """J_w = L² + ρ C + w Ē per run (L² summed over the family's channels: L²[χ̄₁] + L²[χ̄₂] on the chart);
    :data:`FAIL_SCORE` for a run that failed (arrays)."""
    J = np.asarray(l2_sum, dtype=float) + CHATTERING_WEIGHT * np.asarray(chattering_index, dtype=float) \
        + weight * np.asarray(effort, dtype=float)
    return np.where(np.asarray(success, dtype=bool) & np.isfinite(J), J, FAIL_SCORE)


# ============================================================================ chunks (the worker side)
@dataclass(frozen=True)
class Chunk:
    """One batched simulation of the tournament: a round of trials, or a configuration's held-out draws."""

    chunk_id: str
    controller: str
    scenarios: tuple
    columns: tuple  # per run: the leading columns of its row (phase, scenario, round, trial, draw, ...)
    plant: str = "model"
    error: tuple = ("error", ("y", "theta"))  # the family's error series and channels (FAMILIES)


#: Columns that measure this machine, not the controllers: the chunk's wall time (in every row of
#: it) and an optimiser's cost per solve. They differ from run to run; nothing ranks on them.
TIMING_COLUMNS = ("chunk_seconds", "solves", "solve_seconds", "solve_median_ms", "solve_p95_ms")

#: Per-run metrics a chunk returns besides the per-channel ones (see :func:`run_metrics`).
RUN_METRICS = ("l2", "peak_torque", "control_energy", "tv_torque", "effort", "chattering_index", "peak_grip")
#: The per-channel metrics, ``<name>_<channel>`` for each channel of the family's error series.
CHANNEL_METRICS = ("l2", "transient_l2", "steady_rms", "iae")


def run_metric_names(channels: Sequence[str]) -> tuple[str, ...]:
    """Every key :func:`run_metrics` returns for error ``channels``, in table order."""
    return tuple(f"{m}_{c}" for m in CHANNEL_METRICS for c in channels) + RUN_METRICS


def grip_torque(scenario: Scenario, grip: float = MUJOCO_GRIP) -> float:
    """μ N r_w of one wheel of the true robot at rest: the torque a wheel can pass before it slides (N·m)."""
    from fosmc.plants.mujoco import GRAVITY

    mass = scenario.robot.mass * (1.0 + scenario.mismatch.mass)
    radius = scenario.robot.wheel_radius * (1.0 + scenario.mismatch.wheel_radius)
    return grip * (1.0 - scenario.plant.caster_share) * mass * GRAVITY / 2.0 * radius


def run_metrics(result, scenarios: Sequence[Scenario], error: tuple = ("error", ("y", "theta"))) -> list[dict]:
    """The tournament's per-run figures of merit, one dict per run (NaN for a run that failed).

    ``error`` is the family's error series and its channel names (:data:`FAMILIES`): on the chart
    ``error`` = χ̄ with channels y, Θ. Per channel: L² of (5.1) (summed over the channels in
    ``l2``), the transient L² over [0, t_s] and the steady-state RMS
    over [t_s, T] with t_s = min(2 s, T/2) (:data:`fosmc.metrics.DEFAULT_SETTLE`); IAE; the peak
    |τ|, ∫‖τ‖² dt and TV[τ_R] + TV[τ_L]; the effort Ē and the chattering index C of J_w; and the
    peak grip used: on MuJoCo the largest share of friction a wheel used, |f_t| / (μ N), measured;
    on the model the largest |τ| / (μ N r_w) at μ = :data:`MUJOCO_GRIP` (the traction the torque
    alone asks for; the lateral force the constraint needs comes on top).
    """
    from fosmc import metrics

    series, channels = error
    t = result.t
    horizon = float(t[-1] - t[0])
    settle = min(metrics.DEFAULT_SETTLE, 0.5 * horizon)
    per_channel = {"l2": metrics.l2_norm(result, series),
                   "transient_l2": metrics.l2_norm(result, series, t_end=float(t[0]) + settle),
                   "steady_rms": metrics.l2_norm(result, series, t_start=float(t[0]) + settle),
                   "iae": metrics.iae(result, series)}
    peak = metrics.peak_torque(result)
    energy = metrics.control_energy(result)
    tv = metrics.chattering(result).sum(axis=1)
    out = []
    for b, s in enumerate(scenarios):
        limit = s.actuator.torque_limit
        scale = limit if limit is not None else 1.0
        if "traction" in result:
            grip = float(np.nanmax(np.abs(np.asarray(result["traction"][:, b])))) if result.success[b] else math.nan
        else:
            grip = peak[b] / grip_torque(s)
        row = {f"{m}_{c}": values[b, j] for m, values in per_channel.items() for j, c in enumerate(channels)}
        total = 0.0
        for j in range(len(channels)):  # in channel order: the chart's L²[χ̄₁] + L²[χ̄₂]
            total += per_channel["l2"][b, j]
        row.update({"l2": total, "peak_torque": peak[b], "control_energy": energy[b], "tv_torque": tv[b],
                    "effort": energy[b] / (2.0 * scale * scale * horizon),
                    "chattering_index": tv[b] / (4.0 * scale * horizon), "peak_grip": grip})
        out.append({k: float(v) for k, v in row.items()})
    return out


def _simulate(scenarios, controller: str, plant: str, series: str = "error"):
    import fosmc

    record = (series, "tau", "traction") if plant == "mujoco" else (series, "tau")
    return fosmc.simulate(list(scenarios), controller, record=record)


def run_chunk(chunk: Chunk) -> dict[str, Any]:
    """Simulate one chunk and return its rows (the function the executors run on the workers).

    Runs are grouped by :func:`fosmc.problem.batch_key` (a round may mix structural options)
    and each group is one simulation; a group that cannot be built or integrated because of
    one run is simulated run by run, each culprit recorded as failed with its reason, as a
    Monte Carlo chunk does (:func:`fosmc.experiments.engine.study.run_chunk`). The NMPC's solve
    cost (solves and their wall time) is in its rows (``solves``, ``solve_seconds``, … shared
    equally among the runs of a batch).
    """
    from fosmc.integrators import IntegrationError
    from fosmc.problem import batch_key

    start = time.perf_counter()
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(chunk.scenarios):
        groups.setdefault(batch_key(s), []).append(i)
    rows: list[dict | None] = [None] * len(chunk.scenarios)

    def fill(indices, result) -> None:
        values = run_metrics(result, [chunk.scenarios[i] for i in indices], chunk.error)
        # an optimiser's cost (nmpc): the batch's solves shared equally among its runs, so sums over rows add up
        cost = result.metadata.get("controller", {}).get("solves") or {}
        share = {}
        if cost.get("solves"):
            share = {"solves": cost["solves"] / len(indices), "solve_seconds": cost["total_s"] / len(indices),
                     "solve_median_ms": cost["median_ms"], "solve_p95_ms": cost["p95_ms"]}
        for b, i in enumerate(indices):
            rows[i] = {**values[b], **share, "success": bool(result.success[b]), "message": result.message[b]}

    for indices in groups.values():
        try:
            fill(indices, _simulate([chunk.scenarios[i] for i in indices], chunk.controller, chunk.plant, chunk.error[0]))
        except (ValueError, IntegrationError):
            for i in indices:
                try:
                    fill([i], _simulate([chunk.scenarios[i]], chunk.controller, chunk.plant, chunk.error[0]))
                except (ValueError, IntegrationError) as exc:
                    rows[i] = {**{k: math.nan for k in run_metric_names(chunk.error[1])}, "success": False,
                               "message": f"not simulated: {exc}"}
    wall = time.perf_counter() - start
    table = [{**dict(cols), **row, "chunk_seconds": wall} for cols, row in zip(chunk.columns, rows)]
    return {"chunk_id": chunk.chunk_id, "rows": table, "wall": wall}


# ============================================================================ the driver
class TournamentInterrupted(RuntimeError):
    """Stopped before every chunk finished; the folder keeps the finished ones (rerun to resume)."""

    def __init__(self, folder: Path, finished: int, total: int):
        self.folder, self.finished, self.total = Path(folder), finished, total
        super().__init__(f"interrupted: {finished} of {total} chunks are saved in {folder}; run the same command "
                         "again to resume")


@dataclass
class TournamentResult:
    """A finished tournament: its rows, where they live, and what it cost."""

    tournament: Tournament
    folder: Path
    trials: Any  # pandas DataFrame: every training run (phase "tune")
    heldout: Any  # pandas DataFrame: every held-out run (phase "score")
    resumed: bool
    chunks_run: int
    wall: float
    phases: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    #: Wall time of each chunk simulated in this call, s (worker side: simulate + metrics), by chunk id.
    chunk_walls: dict = field(default_factory=dict)


def _seed(*parts) -> int:
    """A 32-bit seed from the tournament seed and names/numbers (stable across runs and processes)."""
    words = [int(p) if isinstance(p, (int, np.integer)) else zlib.crc32(str(p).encode()) for p in parts]
    return int(np.random.SeedSequence(words).generate_state(1)[0])


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":"), default=str).encode()).hexdigest()


def _distributions(entrant: Entrant) -> dict:
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    out = {}
    for p in entrant.space:
        if isinstance(p, Param):
            out[p.path] = FloatDistribution(p.low, p.high, log=p.log)
        else:
            out[p.name] = CategoricalDistribution(list(range(len(p.options))))
    return out


def overrides_of(entrant: Entrant, params: dict) -> dict:
    """The dotted-path overrides of a trial's parameters (a choice's index expanded to its option)."""
    out = {}
    for p in entrant.space:
        if isinstance(p, Param):
            out[p.path] = float(params[p.path])
        else:
            out.update(p.options[int(params[p.name])])
    return out


def _param_columns(entrant: Entrant) -> list[str]:
    return [f"param.{p.path if isinstance(p, Param) else p.name}" for p in entrant.space]


class _Pipelines:
    """The shared state of the driver's threads: the store, the finished rows, the progress."""

    def __init__(self, tour: Tournament, store, executor: Executor, progress, total: int, done_rows):
        self.tour, self.store, self.executor, self.progress = tour, store, executor, progress
        self.lock = threading.Lock()
        self.rows = list(done_rows)
        self.total, self.finished, self.written = total, 0, 0
        self.tuned: dict[tuple, threading.Event] = {}
        self.failure: BaseException | None = None
        self.stop = threading.Event()
        self.chunk_walls: dict[str, float] = {}

    def have(self, chunk_id: str) -> list[dict] | None:
        with self.lock:
            found = [r for r in self.rows if r.get("chunk") == chunk_id]
        return found or None

    def have_all(self, chunk_id: str, parts: int) -> list[dict] | None:
        """The rows of every part of a split chunk (:func:`_split`), or None unless all are stored."""
        ids = [_part_id(chunk_id, k, parts) for k in range(parts)]
        with self.lock:
            found = [r for r in self.rows if r.get("chunk") in ids]
            complete = {r.get("chunk") for r in found} == set(ids)
        if complete:
            for _ in ids:
                self.tick()
        return found if complete else None

    def run(self, chunks: list[Chunk]) -> list[list[dict]]:
        """Rows of every chunk, computing (and storing) those not stored yet."""
        import pandas as pd

        results: dict[int, list[dict]] = {}
        todo = []
        for i, c in enumerate(chunks):
            stored = self.have(c.chunk_id)
            if stored is not None:
                results[i] = stored
                self.tick()
            else:
                todo.append(i)
        if todo:
            if self.stop.is_set():
                raise KeyboardInterrupt
            outputs = self.executor.map_unordered(run_chunk, [chunks[i] for i in todo],
                                                  keys=[chunks[i].chunk_id for i in todo])
            try:
                for k, output in outputs:
                    i = todo[k]
                    rows = [{**r, "chunk": chunks[i].chunk_id} for r in output["rows"]]
                    with self.lock:
                        self.store.write_chunk(chunks[i].chunk_id, pd.DataFrame(rows))
                        self.rows.extend(rows)
                        self.written += 1
                        self.chunk_walls[chunks[i].chunk_id] = output["wall"]
                    results[i] = rows
                    self.tick()
                    if self.stop.is_set():
                        raise KeyboardInterrupt
            finally:
                outputs.close()
        return [results[i] for i in range(len(chunks))]

    def tick(self, n: int = 1) -> None:
        with self.lock:
            self.finished += n
            if self.progress is not None:
                self.progress(self.finished, self.total)


def _parts(n_runs: int, chunk_runs: int | None) -> int:
    return 1 if not chunk_runs else max(1, math.ceil(n_runs / chunk_runs))


def _part_id(chunk_id: str, k: int, parts: int) -> str:
    return chunk_id if parts == 1 else f"{chunk_id}-p{k}"


def error_of(base: Scenario) -> tuple:
    """The error series and channels the tournament scores on ``base`` (its family's)."""
    return FAMILIES[family_of(base)].get("error", ("error", ("y", "theta")))


def _split(chunk_id: str, name: str, scenarios, cols, chunk_runs: int | None, plant: str = "model",
           error: tuple = ("error", ("y", "theta"))) -> list[Chunk]:
    """One batch as chunks of at most ``chunk_runs`` runs (one chunk if None), ids ``<id>-p<k>``."""
    parts = _parts(len(scenarios), chunk_runs)
    size = math.ceil(len(scenarios) / parts)
    return [Chunk(_part_id(chunk_id, k, parts), name, tuple(scenarios[k * size:(k + 1) * size]),
                  tuple(cols[k * size:(k + 1) * size]), plant=plant, error=error) for k in range(parts)]


def _draws(base: Scenario, master_seed: int, n: int) -> list[Scenario]:
    return [run_scenario(base, master_seed, i)[0] for i in range(n)]


def _chunk_id(kind: str, spec_hash: str, *parts) -> str:
    tag = "-".join(str(p) for p in parts)
    return f"{kind}-{tag}-{_digest([spec_hash, kind, *parts])[:10]}"


def plan_counts(tour: Tournament) -> int:
    """How many chunks the tournament runs (for progress)."""
    n, b = 0, tour.budget
    for base in tour.scenarios:
        reference = tour.reference_of(base)
        for name in tour.entrants_of(base):
            runs = entrant(name).chunk_runs
            n += sum(_parts(min(b.per_round, b.trials - r * b.per_round) * b.draws, runs) for r in range(b.rounds))
            n += _parts(b.holdout, runs) * (1 if name == reference else 2)  # tuned, and matched (not the reference)
            n += _parts(b.holdout, runs) * (name in tour.shipped_of(base))  # the scenario's own gains
            n += _mujoco_chunks(tour)
    return n


#: Held-out MuJoCo draws per chunk (a 20 s MuJoCo run is seconds: small chunks keep the workers balanced).
_MUJOCO_PER_CHUNK = 2


def _mujoco_chunks(tour: Tournament) -> int:
    return math.ceil(tour.budget.mujoco_draws / _MUJOCO_PER_CHUNK) if tour.budget.mujoco_draws else 0


def _pipeline(p: _Pipelines, base: Scenario, name: str, spec_hash: str, train: list[Scenario],
              heldout: list[Scenario], mujoco: list[Scenario]) -> None:
    """Tune ``name`` on ``base`` round by round, then score its configurations (runs in a thread)."""
    import optuna

    tour, budget = p.tour, p.tour.budget
    ent = entrant(name)
    dists = _distributions(ent)
    columns = _param_columns(ent)
    keys = [c.removeprefix("param.") for c in columns]
    trials: list[tuple[dict, float, float, float]] = []  # (params, J, training L², training Ē)
    for rnd in range(budget.rounds):
        chunk_id = _chunk_id("tune", spec_hash, base.name, name, f"r{rnd:02d}")
        first = rnd * budget.per_round
        count = min(budget.per_round, budget.trials - first)
        stored = p.have_all(chunk_id, _parts(count * budget.draws, ent.chunk_runs))
        if stored is None:
            with warnings.catch_warnings():  # multivariate TPE and the constant liar are "experimental" in Optuna
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                sampler = optuna.samplers.TPESampler(seed=_seed(tour.seed, base.name, name, rnd),
                                                     n_startup_trials=budget.startup, multivariate=True,
                                                     constant_liar=True)
                study = optuna.create_study(sampler=sampler, direction="minimize")
                for params, value, _, _ in trials:
                    study.add_trial(optuna.trial.create_trial(params=params, distributions=dists, value=value))
                proposals = [dict(study.ask(dists).params) for _ in range(count)]
            scenarios, cols = [], []
            for k, params in enumerate(proposals):
                over = overrides_of(ent, params)
                for d, draw in enumerate(train):
                    scenarios.append(apply_overrides(draw, over))  # the boxes lie inside every gain's rule
                    cols.append({"phase": "tune", "scenario": base.name, "plant": "model", "controller": name,
                                 "config": "trial", "round": rnd, "trial": first + k, "draw": d,
                                 "seed": draw.seed, **{f"param.{key}": float(params[key]) for key in keys}})
            rows = [r for part in p.run(_split(chunk_id, name, scenarios, cols, ent.chunk_runs, error=error_of(base)))
                    for r in part]
        else:
            rows = stored
        for k in range(count):
            mine = [r for r in rows if int(r["trial"]) == first + k]
            params = {key: mine[0][f"param.{key}"] for key in keys}
            for key in keys:
                if key in dists and hasattr(dists[key], "choices"):
                    params[key] = int(params[key])
            J = objective([r["l2"] for r in mine], [r["chattering_index"] for r in mine],
                          [r["effort"] for r in mine], [r["success"] for r in mine], tour.effort_weight)
            trials.append((params, float(np.mean(J)), float(np.mean([r["l2"] for r in mine])),
                           float(np.mean([r["effort"] for r in mine]))))
    # the tuned configuration: the best trial (ties: the earliest)
    best = min(range(len(trials)), key=lambda i: (trials[i][1], i))
    with p.lock:
        p.tuned[(base.name, name)] = trials
        event = p.tuned.setdefault(("event", base.name, name), threading.Event())
    event.set()
    tuned = _score_chunks(spec_hash, base, name, "tuned", trials[best][0], best, heldout, "model", ent)
    chunks = list(tuned)
    for m in range(_mujoco_chunks(tour)):
        part = mujoco[m * _MUJOCO_PER_CHUNK:(m + 1) * _MUJOCO_PER_CHUNK]
        chunks += _score_chunks(spec_hash, base, name, "tuned", trials[best][0], best, part, "mujoco", ent,
                                offset=m * _MUJOCO_PER_CHUNK)
    if name in tour.shipped_of(base):  # the scenario's own gains, as `fosmc tune` left them
        chunks += _score_chunks(spec_hash, base, name, "shipped", None, -1, heldout, "model", ent)
    reference = tour.reference_of(base)
    same = False  # the matched configuration is the tuned one
    if name != reference:
        with p.lock:
            ref_event = p.tuned.setdefault(("event", base.name, reference), threading.Event())
        while not ref_event.wait(0.2):
            if p.stop.is_set() or p.failure is not None:
                raise KeyboardInterrupt
        ref_trials = p.tuned[(base.name, reference)]
        ref_best = min(range(len(ref_trials)), key=lambda i: (ref_trials[i][1], i))
        index = matched_trial(trials, ref_trials[ref_best][3])
        same = index == best
        if not same:
            chunks += _score_chunks(spec_hash, base, name, "matched", trials[index][0], index, heldout, "model", ent)
    results = p.run(chunks)
    if same:  # the tuned runs are the matched ones: copied, not simulated twice
        rows = [r for part in results[:len(tuned)] for r in part]
        with p.lock:
            p.rows.extend({**r, "config": "matched", "chunk": f"{r['chunk']}+matched"} for r in rows)
        for _ in tuned:
            p.tick()


def matched_trial(trials: list, effort: float) -> int:
    """The trial with the least training L² among those with training effort Ē ≤ ``effort``; if none,
    the one with the least effort. ``trials`` are (params, J, L², Ē) of one entrant."""
    ok = [i for i, t in enumerate(trials) if t[3] <= effort and np.isfinite(t[2])]
    if ok:
        return min(ok, key=lambda i: (trials[i][2], i))
    return min(range(len(trials)), key=lambda i: (trials[i][3] if np.isfinite(trials[i][3]) else math.inf, i))


def _score_chunks(spec_hash, base, name, config, params, trial, draws, plant, entrant,
                  offset: int = 0) -> list[Chunk]:
    """The held-out chunks of one configuration (``params`` None: the scenario's own gains)."""
    over = {} if params is None else overrides_of(entrant, params)
    scenarios = [apply_overrides(d, over) if over else d for d in draws]
    cols = [{"phase": "score", "scenario": base.name, "plant": plant, "controller": name, "config": config,
             "round": -1, "trial": trial, "draw": offset + d, "seed": s.seed,
             **{f"param.{k}": float(v) for k, v in (params or {}).items()}} for d, s in enumerate(draws)]
    chunk_id = _chunk_id("score", spec_hash, base.name, plant, name, config, f"d{offset:03d}")
    return _split(chunk_id, name, scenarios, cols, entrant.chunk_runs if plant == "model" else None, plant,
                  error_of(base))


def run_tournament(
    tour: Tournament,
    out: str | Path,
    executor: Executor | None = None,
    *,
    force: bool = False,
    command: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_note: Callable[[str], None] | None = None,
    enter: bool = True,
) -> TournamentResult:
    """Run (or resume) the tournament into the study folder ``out``; return its rows.

    ``executor`` (default serial) is started and closed here, unless ``enter`` is False: then it
    is the caller's, already started, and stays open (the reproduction's warm workers).

    Raises
    ------
    TournamentInterrupted
        On Ctrl-C (or a kill of the driver's pipelines); the folder keeps every finished chunk.
    StudyFolderError, OutputFolderError
        If ``out`` holds another study (without ``force``) or is not fosmc's.
    """
    import pandas as pd

    from fosmc.experiments.engine.store import StudyStore
    from fosmc.outdir import claim

    start = time.perf_counter()
    spec = tour.spec()
    spec_hash = _digest(spec)
    store = StudyStore(out)
    claim(store.root, "study", force)
    manifest = {"format": "fosmc-study/1", "command": command or "(python API)",
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "fosmc_version": __version__,
                "spec_hash": spec_hash, "tasks": plan_counts(tour), "spec": spec}
    phases: dict[str, float] = {}
    with store.lock():
        resumed = store.open(manifest, force=force)
        notes = list(store.notes)
        for note in notes:
            if on_note is not None:
                on_note(note)
        stored = store.read_chunks()
        done_rows = [] if stored is None else stored.to_dict("records")
        for row in done_rows:  # CSV gives NaN for an empty message; keep it a string
            row["success"] = bool(row["success"])
        t = time.perf_counter()
        draws = {b.name: (_draws(b, tour.seed, tour.budget.draws), _draws(b, tour.seed + 1, tour.budget.holdout))
                 for b in tour.scenarios}
        mujoco = {b.name: [apply_overrides(d, {"plant.kind": "mujoco", "plant.wheel_friction": MUJOCO_GRIP})
                           for d in draws[b.name][1][:tour.budget.mujoco_draws]] for b in tour.scenarios}
        phases["draws"] = time.perf_counter() - t
        executor = executor or SerialExecutor()
        import optuna

        verbosity = optuna.logging.get_verbosity()
        optuna.logging.set_verbosity(optuna.logging.WARNING)  # no "A new study created" per round
        p = _Pipelines(tour, store, executor, progress, plan_counts(tour), done_rows)
        if progress is not None:
            progress(0, p.total)
        threads = []
        t = time.perf_counter()
        from contextlib import nullcontext

        from fosmc._blas import one_blas_thread

        try:
            # one BLAS thread here too: chunks that run in this process (serial, threads) must not share
            # the cores with BLAS threads (LQR's Riccati solves, IPOPT) or depend on their count
            with one_blas_thread(), (executor if enter else nullcontext(executor)):
                for base in tour.scenarios:
                    for name in tour.entrants_of(base):
                        def work(base=base, name=name):
                            try:
                                _pipeline(p, base, name, spec_hash, draws[base.name][0], draws[base.name][1],
                                          mujoco[base.name])
                            except BaseException as exc:  # noqa: BLE001 - reported by the driver below
                                if p.failure is None and not isinstance(exc, KeyboardInterrupt):
                                    p.failure = exc
                                p.stop.set()

                        thread = threading.Thread(target=work, name=f"fosmc-tournament-{base.name}-{name}",
                                                  daemon=True)
                        thread.start()
                        threads.append(thread)
                while any(th.is_alive() for th in threads):
                    for th in threads:
                        th.join(0.1)
        except KeyboardInterrupt:
            p.stop.set()
            optuna.logging.set_verbosity(verbosity)
            raise TournamentInterrupted(store.root, p.written + len({r.get("chunk") for r in done_rows}),
                                        p.total) from None
        optuna.logging.set_verbosity(verbosity)
        if p.failure is not None:
            raise p.failure
        if p.stop.is_set():
            raise TournamentInterrupted(store.root, p.written, p.total)
        phases["chunks"] = time.perf_counter() - t
        table = pd.DataFrame(p.rows)
    order = ["phase", "scenario", "plant", "controller", "config", "round", "trial", "draw"]
    table = table.sort_values(order, kind="stable").reset_index(drop=True)  # never the order chunks finished in
    trials = table[table["phase"] == "tune"].reset_index(drop=True)
    heldout = table[table["phase"] == "score"].reset_index(drop=True)
    return TournamentResult(tour, store.root, trials, heldout, resumed, p.written, time.perf_counter() - start,
                            phases, notes, dict(p.chunk_walls))


def command_budget(quick: bool, **sizes) -> Budget:
    """The budget of ``fosmc tournament`` (``--quick`` or the default), with the sizes given on the command line."""
    base = QUICK if quick else DEFAULT
    given = {k: v for k, v in sizes.items() if v is not None}
    return replace(base, **given)
