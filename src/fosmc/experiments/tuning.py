"""One gain-tuning procedure, applied alike to every controller of a comparison.

The paper gives no gains. To compare controllers fairly, each one's gains come from the
same procedure with the same budget, scored by the paper's own figure of merit:

1. **Objective.** J = L²[χ̄₁]/(1 m) + L²[χ̄₂]/(1 rad) + ρ · C, the sum of Table 1's two columns
   (5.1) plus a chattering price (on a plane path, the pose task: J = L²[‖p_d − p‖]/(1 m) +
   L²[e_θ]/(1 rad) + ρ · C, the position and heading errors in the same units): C = TV(τ) / (2 τ_max T) is the number of full-range torque
   swings per second, averaged over the two wheels (TV the total variation of τ over the run,
   τ_max the torque limit, T the horizon), and ρ = 10⁻³ s makes one full swing per second
   cost as much as 1 mm of L². Without it (ρ = 0) the L²-optimal sign-based laws switch
   between ± several N·m at every sample — a 1 kHz bang-bang no actuator should be asked
   for — and the comparison would rank torque-limited bang-bang controllers. The score is
   taken on a *tuning* scenario: the comparison scenario with a different random seed (a
   different disturbance-noise realisation), so gains are not fitted to the noise they are
   scored on. A run that stops early scores +∞. All controllers face the same torque limit.
2. **Search.** For each structural option of the controller (the fractional order α of the
   proposed family; the exponent p/q of NTSMC), ``rounds`` rounds of ``budget`` candidates
   drawn by a scrambled Sobol sequence in log-space inside a box around fixed starting gains
   (:data:`START`, ±``span`` decades), each round re-centred on the best candidate so far with the box
   shrunk by ``shrink``. Every round is one batched simulation: the candidates run side by
   side along the batch axis.
3. **Ablations** (``proposed_delta0``, ``proposed_integer``, ``proposed_no_nn``) are not
   tuned: they reuse the proposed controller's gains with one piece removed, as the paper's
   "Δ = 0" case does.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (5.1) and Table 1.
.. [2] J. Bergstra, Y. Bengio, "Random search for hyper-parameter optimization", JMLR 13,
   2012 (random/quasi-random search over a log-scaled box).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from fosmc.config import Scenario, apply_overrides, get_path
from fosmc.metrics import chattering, l2_norm
from fosmc.simulation import simulate

__all__ = ["CHATTERING_WEIGHT", "SEARCH_SPACES", "START", "STRUCTURAL_OPTIONS", "TuningResult", "chattering_index", "objective",
           "tune"]

#: Gains searched for each tunable controller: dotted paths of per-channel pairs or scalars.
SEARCH_SPACES: dict[str, tuple[str, ...]] = {
    "proposed": (
        "controller.A.0", "controller.A.1", "controller.P1.0", "controller.P1.1", "controller.P2.0",
        "controller.P2.1", "controller.Q.0", "controller.Q.1", "controller.attenuation",
        "controller.network.learning_rate",
    ),
    "ntsmc": ("ntsmc.beta.0", "ntsmc.beta.1", "ntsmc.gain.0", "ntsmc.gain.1"),
    "kanayama_pd": ("kanayama_pd.kinematic.K_x", "kanayama_pd.kinematic.K_y", "kanayama_pd.kinematic.K_theta",
                    "kanayama_pd.kp.0", "kanayama_pd.kp.1", "kanayama_pd.kd.0", "kanayama_pd.kd.1"),
    "backstepping": ("backstepping.kinematic.K_x", "backstepping.kinematic.K_y", "backstepping.kinematic.K_theta",
                     "backstepping.K4.0", "backstepping.K4.1"),
    "pose_fosmc": ("pose_fosmc.kinematic.K_x", "pose_fosmc.kinematic.K_y", "pose_fosmc.kinematic.K_theta",
                   "pose_fosmc.A.0", "pose_fosmc.A.1", "pose_fosmc.P1.0", "pose_fosmc.P1.1", "pose_fosmc.P2.0",
                   "pose_fosmc.P2.1", "pose_fosmc.Q.0", "pose_fosmc.Q.1", "pose_fosmc.attenuation",
                   "pose_fosmc.network.learning_rate"),
}

#: Where every search starts: the untuned hand-picked gains, fixed here so that the procedure
#: reproduces the shipped gains whatever gains the scenario carries.
START: dict[str, dict[str, float]] = {
    "proposed": {
        "controller.A.0": 2.0, "controller.A.1": 2.0, "controller.P1.0": 20.0, "controller.P1.1": 10.0,
        "controller.P2.0": 1.0, "controller.P2.1": 1.0, "controller.Q.0": 10.0, "controller.Q.1": 10.0,
        "controller.attenuation": 0.5, "controller.network.learning_rate": 5.0,
    },
    "ntsmc": {"ntsmc.beta.0": 1.0, "ntsmc.beta.1": 1.0, "ntsmc.gain.0": 1.0, "ntsmc.gain.1": 1.0},
    # the pose controllers share one kinematic start: K_y = K_θ²/4 damps Kanayama's heading loop
    # critically (docs/pose.md), K_x = 2/s; the velocity loops start at a 10/s (PD, K₄) or
    # comparable (FO-SMC: P₁/m, P₁/I) bandwidth
    "kanayama_pd": {"kanayama_pd.kinematic.K_x": 2.0, "kanayama_pd.kinematic.K_y": 4.0,
                    "kanayama_pd.kinematic.K_theta": 4.0, "kanayama_pd.kp.0": 100.0, "kanayama_pd.kp.1": 50.0,
                    "kanayama_pd.kd.0": 1.0, "kanayama_pd.kd.1": 0.5},
    "backstepping": {"backstepping.kinematic.K_x": 2.0, "backstepping.kinematic.K_y": 4.0,
                     "backstepping.kinematic.K_theta": 4.0, "backstepping.K4.0": 10.0, "backstepping.K4.1": 10.0},
    "pose_fosmc": {"pose_fosmc.kinematic.K_x": 2.0, "pose_fosmc.kinematic.K_y": 4.0, "pose_fosmc.kinematic.K_theta": 4.0,
                   "pose_fosmc.A.0": 2.0, "pose_fosmc.A.1": 2.0, "pose_fosmc.P1.0": 50.0, "pose_fosmc.P1.1": 20.0,
                   "pose_fosmc.P2.0": 0.1, "pose_fosmc.P2.1": 0.1, "pose_fosmc.Q.0": 5.0, "pose_fosmc.Q.1": 5.0,
                   "pose_fosmc.attenuation": 1.0, "pose_fosmc.network.learning_rate": 5.0},
}

#: Structural options tried for each tunable controller (each gets the full budget).
STRUCTURAL_OPTIONS: dict[str, tuple[dict, ...]] = {
    "proposed": ({"controller.alpha": 0.25}, {"controller.alpha": 0.5}, {"controller.alpha": 0.75}),
    "ntsmc": ({"ntsmc.p": 7, "ntsmc.q": 5}, {"ntsmc.p": 5, "ntsmc.q": 3}, {"ntsmc.p": 9, "ntsmc.q": 5}),
    "kanayama_pd": ({},),
    "backstepping": ({},),
    # α as for the proposed controller, each with the raw (the paper's) and the Caputo form of D^{α+1}ζ
    "pose_fosmc": tuple({"pose_fosmc.alpha": a, "pose_fosmc.derivative.initial": i}
                        for a in (0.25, 0.5, 0.75) for i in ("none", "caputo")),
}

#: The series the objective needs, by task.
_RECORD = {"chart": ("error", "tau"), "pose": ("pose_error", "position_error", "tau")}


#: Price ρ of one full-range torque swing per second, in units of L² (s).
CHATTERING_WEIGHT = 1e-3


def chattering_index(result, torque_limit: float) -> np.ndarray:
    """C = TV(τ) / (2 τ_max T): full-range torque swings per second, averaged over the wheels, (B,)."""
    tv = chattering(result).mean(axis=1)
    horizon = float(result.t[-1] - result.t[0])
    return tv / (2.0 * torque_limit * horizon)


def objective(result, torque_limit: float | None = None, weight: float = CHATTERING_WEIGHT) -> np.ndarray:
    """J = L²[χ̄₁] + L²[χ̄₂] + ρ C per run (SI units; +∞ for a run that stopped early); on a plane path
    (a result with ``pose_error``) J = L²[‖p_d − p‖] + L²[e_θ] + ρ C.

    Without a torque limit (``torque_limit`` None) or with ``weight`` 0, J is the L² sum alone.
    """
    if "pose_error" in result:
        score = l2_norm(result, "position_error")[:, 0] + l2_norm(result, "pose_error")[:, 2]
    else:
        score = l2_norm(result).sum(axis=1)
    if weight and torque_limit is not None:
        score = score + weight * chattering_index(result, torque_limit)
    return np.where(result.success & np.isfinite(score), score, np.inf)


@dataclass
class TuningResult:
    """The outcome of :func:`tune` for one controller.

    Attributes
    ----------
    controller : str
    best : dict
        Dotted path → value of the chosen gains and structural options.
    score : float
        J of the best candidate on the tuning scenario.
    initial_score : float
        J of the starting gains with the scenario's own structural options (for reference).
    history : list of dict
        One entry per round: structural option, box, best score of the round.
    evaluations : int
        Simulated candidates in total.
    """

    controller: str
    best: dict
    score: float
    initial_score: float
    history: list = field(default_factory=list)
    evaluations: int = 0


def _sobol(n: int, dims: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    try:  # SciPy >= 1.15 takes `rng`; older versions take the Generator as `seed`.
        sampler = qmc.Sobol(d=dims, scramble=True, rng=rng)
    except TypeError:  # pragma: no cover - old SciPy
        sampler = qmc.Sobol(d=dims, scramble=True, seed=rng)
    return sampler.random(n)


def tune(
    scenario: Scenario,
    controller: str,
    *,
    budget: int = 64,
    rounds: int = 3,
    span: float = 1.0,
    shrink: float = 0.5,
    seed: int = 0,
    tuning_seed_offset: int = 1000,
    chattering_weight: float = CHATTERING_WEIGHT,
    start: dict[str, float] | None = None,
    progress: Callable[[str], None] | None = None,
    on_progress: Callable[[float, float, str], None] | None = None,
) -> TuningResult:
    """Tune ``controller``'s gains on ``scenario`` by the procedure of the module docstring.

    Parameters
    ----------
    scenario : Scenario
        The comparison scenario; tuning runs on a copy with ``seed + tuning_seed_offset``.
    controller : str
        A key of :data:`SEARCH_SPACES` ("proposed" or "ntsmc").
    budget : int
        Candidates per round (a power of two keeps the Sobol sequence balanced).
    rounds : int
        Rounds per structural option.
    span : float
        Half-width of the first box in decades around the starting gains.
    shrink : float
        Factor applied to the box width after each round.
    seed : int
        Seed of the Sobol scrambling.
    tuning_seed_offset : int
        Added to the scenario's seed for the tuning runs.
    chattering_weight : float
        ρ of the objective (0: the L² sum alone).
    start : dict, optional
        Starting gains by dotted path (default :data:`START`); the scenario's own gains are
        not used, so the outcome does not depend on them.
    progress : callable, optional
        Called with a one-line status after each round.
    on_progress : callable, optional
        ``on_progress(done, total, stage)`` about a hundred times per batched simulation,
        in control periods of all the simulations (:mod:`fosmc.progress`); it only observes.

    Returns
    -------
    TuningResult
    """
    if controller not in SEARCH_SPACES:
        raise ValueError(f"`controller` must be one of {', '.join(SEARCH_SPACES)} (the ablations reuse the "
                         f"proposed gains), got {controller!r}")
    from fosmc.registry import CONTROLLERS

    if CONTROLLERS[controller].task != scenario.reference.task:
        raise ValueError(f"`controller` {controller!r} is a {CONTROLLERS[controller].task} controller; the scenario "
                         f"{scenario.name!r} tracks the {scenario.reference.task} task")
    if budget < 2 or rounds < 1:
        raise ValueError(f"`budget` must be >= 2 and `rounds` >= 1, got {budget} and {rounds}")
    paths = SEARCH_SPACES[controller]
    start_point = dict(START[controller]) if start is None else dict(start)
    if set(start_point) != set(paths):
        raise ValueError(f"`start` must give exactly {', '.join(paths)}, got {', '.join(start_point)}")
    base = apply_overrides(scenario, {"seed": scenario.seed + tuning_seed_offset, **start_point})
    start_values = np.array([float(start_point[p]) for p in paths])
    if np.any(start_values <= 0):
        raise ValueError(f"starting gains must be > 0 to search in log-space, got {start_point}")

    limit = base.actuator.torque_limit

    n_steps = base.time.n_steps
    n_batches = 1 + rounds * len(STRUCTURAL_OPTIONS[controller])
    batches_done = [0]

    def evaluate(candidates: Sequence[Scenario], stage: str = "start") -> np.ndarray:
        tick = None
        if on_progress is not None:
            def tick(done: int, total: int) -> None:
                on_progress(batches_done[0] * n_steps + done, n_batches * n_steps, f"{controller}: {stage}")
        scores = objective(simulate(list(candidates), controller, record=_RECORD[base.reference.task], progress=tick),
                           limit, chattering_weight)
        batches_done[0] += 1
        return scores

    initial = float(evaluate([base])[0])
    structural = {key: get_path(base, key) for option in STRUCTURAL_OPTIONS[controller] for key in option}
    best_score, best = initial, {**structural, **{p: float(v) for p, v in zip(paths, start_values)}}
    history, evaluations = [], 1
    for option_index, option in enumerate(STRUCTURAL_OPTIONS[controller]):
        centre = np.log10(start_values)
        half = np.full(len(paths), span)
        option_base = apply_overrides(base, option)
        for round_index in range(rounds):
            unit = _sobol(budget, len(paths), seed + 97 * option_index + round_index)
            logs = centre + (2.0 * unit - 1.0) * half
            logs[0] = centre  # the centre itself is always a candidate
            values = 10.0 ** logs
            candidates = [apply_overrides(option_base, dict(zip(paths, row.tolist()))) for row in values]
            scores = evaluate(candidates, f"option {option_index + 1}, round {round_index + 1}/{rounds}")
            evaluations += budget
            k = int(np.argmin(scores))
            history.append({"option": option, "round": round_index, "centre": dict(zip(paths, (10.0 ** centre).tolist())),
                            "half_width_decades": half.tolist(), "best_score": float(scores[k])})
            if np.isfinite(scores[k]):
                centre = logs[k]
                if scores[k] < best_score:
                    best_score = float(scores[k])
                    best = {**option, **{p: float(v) for p, v in zip(paths, values[k])}}
            half = half * shrink
            if progress is not None:
                progress(f"{controller} {option} round {round_index + 1}/{rounds}: best J = {scores[k]:.5g} "
                         f"(overall {best_score:.5g})")
    return TuningResult(controller, best, best_score, initial, history, evaluations)
