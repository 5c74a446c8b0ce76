"""Regime maps: where each of the paper's pieces (Δ, the network, the fractional order) matters.

At the tuned gains of the ``paper`` scenario the H∞ term Δ and the RBF network change the L²
norm by less than 1 % (the report's Table 1 and ablations). That answers "does it matter
*here*", not "where does it matter". A regime map answers the second question: over a grid of two parameters, the
ratio of an ablation's L² to the proposed controller's, per channel,

    ρ_c(x, y) = L²[χ̄_c](ablation; x, y) / L²[χ̄_c](proposed; x, y),       c ∈ {y, Θ}     (5.1)

so ρ > 1 means the piece removed by the ablation improves tracking there (by ρ − 1). The
maps (:data:`MAPS`) are

=================  ==========================  ===========================================
map                axes (x, y)                 ablations
=================  ==========================  ===========================================
``delta``          π (attenuation), P₁ scale   ``proposed_delta0`` (the paper's Δ = 0) and
                                               ``proposed_delta0_matched`` (drops only Qχ̄,
                                               keeps (P₁ + 1/(2π²)) r: "more gain" removed
                                               from the comparison)
``network_rate``   Λ_H = λ (learning rate),    ``proposed_no_nn`` (Ĥ ≡ 0) and, where the
                   P₁ scale                    registry has it, ``proposed_no_nn_matched``
                                               (the network replaced by the integral action
                                               of equal gain, matched on the cell's run:
                                               below)
``network_model``  payload δ (mass and         the same two
                   inertia mismatch), P₁ scale
``fractional``     α, P₁ scale                 ``proposed_integer`` (r = χ̄̇ + Aχ̄)
=================  ==========================  ===========================================

"P₁ scale" s multiplies both channels of the scenario's P₁; every other gain stays at the
scenario's value. The scenario's own values are always grid points (the nearest grid value
is replaced by them), so each map holds the shipped configuration as one of its cells.

**Batching.** Every (controller, grid point) is one run; runs that share a batch key
(:func:`fosmc.problem.batch_key`; α is structural, gains are not) are simulated together,
``chunk_size`` at a time, along the batch axis with per-run gains. ``simulate`` is bitwise
batch-invariant and so is each run's L² (:mod:`fosmc.metrics`), so a cell
equals the same point simulated alone, bit for bit (``tests/test_regimes.py``). Runs that
do not depend on an axis (``proposed_integer`` on α, ``ntsmc`` on every proposed-family
gain) are simulated once and shared; identical runs requested by several maps are
simulated once.

**The integral action of equal gain, matched on the run.** ``proposed_no_nn_matched``
replaces Ĥᵀξ by λ‖ξ‖² ∫r dt with ‖ξ‖² the mean along the reference at zero error
(:func:`fosmc.controllers.matched_integral_network`). What the network sees on a run is
smaller (the errors move z away from the centres, so the median ‖ξ‖² along a run lies below
that mean; the report states the factor), so that gain is not the network's. On
the maps the ablation is matched on the run instead: the worker that simulates the proposed
controller's cell records the median of ‖ξ(z)‖² along it and then simulates the ablation with
its learning rate scaled by k = median ‖ξ‖² along the run / mean along the reference
(:func:`simulate_l2`, a paired job; :attr:`RegimeMap.matched_gain`), so its integral gain is
λ × the median ‖ξ‖² the run saw. Both runs are one job, so the maps wait for no other.

**Plane paths.** On a scenario that tracks a plane path (task ``"pose"``, docs/pose.md) the
maps ask the same question of ``pose_fosmc``, the paper's controller on the velocity layer
(e_ν = ν_c − ν, ζ = ∫e_ν, r = D^{α+1}ζ + e_ν + Aζ): the same four maps and axes
(:data:`POSE_MAPS`), every axis a field of ``[pose_fosmc]`` (π, P₁, λ, α; the payload is
``[mismatch]`` as on the chart), the ablations ``pose_fosmc_delta0``,
``pose_fosmc_delta0_matched``, ``pose_fosmc_no_nn`` and ``pose_fosmc_integer``. The chart's
two channels (y, Θ) become the position and the heading:

    ρ_c = L²[c](ablation) / L²[c](pose_fosmc),     c ∈ {‖p_d − p‖, e_θ}

with L²[‖p_d − p‖] the RMS of the distance to the path's point (series ``position_error``)
and L²[e_θ] that of the heading error (``pose_error``'s third column), the two terms of the
score the pose gains were tuned on (:mod:`fosmc.experiments.tuning`). Not on plane paths: the
Δ map's comparison with NTSMC (Table 1's ordering is the paper's chart result) and the
network matched on the run (``proposed_no_nn_matched`` has no pose counterpart).

**Table 1's ordering** on the Δ map: the proposed controller below the existing controller
(NTSMC) below Δ = 0, in both channels, each comparison by more than the report's tie
tolerance (1 %). On the other maps the paper's implied claim is that the piece helps:
ρ > 1.01 in both channels.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, Mathematical Modelling and Control 5(1):121–130, 2025,
   eq. (3.1), (3.10), (4.1), (5.1), Table 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from fosmc.config import Scenario, apply_overrides, load_scenario

__all__ = [
    "AXES",
    "FAMILIES",
    "MAPS",
    "POSE_MAPS",
    "TIE_RTOL",
    "Axis",
    "Family",
    "MapSpec",
    "RegimeMap",
    "axis_values",
    "channel_l2",
    "family",
    "maps_for",
    "n_runs",
    "point_overrides",
    "regime_maps",
    "MATCHED_PAIR",
    "reference_xi_squared",
    "run_tasks",
    "simulate_l2",
    "xi_squared_median",
]


@dataclass(frozen=True)
class Family:
    """What the maps of one task compare: the controller, its gain table, the two channels of ρ.

    ``channels`` name the two L² channels in text, ``rho`` the symbols of their ratios,
    ``error`` the symbol of the surface's variable (χ̄ on the chart, ζ on the velocity layer).
    """

    task: str
    proposed: str
    section: str
    channels: tuple[str, str]
    rho: tuple[str, str]
    error: str
    record: tuple[str, ...]


#: The chart's proposed family and pose_fosmc's (see the module docstring).
FAMILIES: dict[str, Family] = {
    "chart": Family("chart", "proposed", "controller", ("y", "Θ"), ("ρ_y", "ρ_Θ"), "χ̄", ("error",)),
    "pose": Family("pose", "pose_fosmc", "pose_fosmc", ("‖p_d − p‖", "e_θ"), ("ρ_p", "ρ_θ"), "ζ",
                   ("pose_error", "position_error")),
}


def family(scenario: Scenario) -> Family:
    """The :class:`Family` of ``scenario``'s task (its reference: a chart signal or a plane path)."""
    return FAMILIES[scenario.reference.task]


def channel_l2(result, task: str) -> np.ndarray:
    """(B, 2) the two L² channels of ρ: (5.1) of χ̄ = [y, Θ] on the chart; of ‖p_d − p‖ and e_θ on a plane path."""
    from fosmc.metrics import l2_norm

    if task == "chart":
        return l2_norm(result, "error")
    return np.stack([l2_norm(result, "position_error")[:, 0], l2_norm(result, "pose_error")[:, 2]], axis=1)


#: Two L² values closer than this (relative) are indistinguishable, as in the report.
TIE_RTOL = 0.01


# ============================================================================ axes
@dataclass(frozen=True)
class Axis:
    """One axis of a regime map: a named scenario knob and its range.

    ``kind`` selects how a value becomes scenario overrides (:func:`point_overrides`).
    """

    kind: str
    label: str
    lo: float
    hi: float
    log: bool

    def shipped(self, base: Scenario) -> float:
        """The base scenario's own value on this axis (its family's gain table, :class:`Family`)."""
        c = base.gains(family(base).section)
        return {"p1_scale": 1.0, "attenuation": float(c.attenuation), "learning_rate": float(c.network.learning_rate),
                "payload": float(base.mismatch.mass), "alpha": float(c.alpha)}[self.kind]


#: The axes the maps use.
AXES: dict[str, Axis] = {
    "p1_scale": Axis("p1_scale", "P₁ scale (× scenario P₁)", 0.01, 3.0, True),
    "attenuation": Axis("attenuation", "attenuation level π", 0.05, 5.0, True),
    "learning_rate": Axis("learning_rate", "learning rate Λ_H = λ", 0.01, 100.0, True),
    "payload": Axis("payload", "payload δ (true m, I = nominal × (1 + δ))", 0.0, 1.2, False),
    "alpha": Axis("alpha", "fractional order α", 0.1, 0.9, False),
}


def axis_values(axis: Axis, base: Scenario, n: int) -> np.ndarray:
    """``n`` grid values on ``axis``, the nearest one replaced by the scenario's own value.

    Log axes are geometric, linear axes evenly spaced; values are rounded to 6 significant
    digits so that they read well in tables and overrides.
    """
    if n < 2:
        raise ValueError(f"`n` (grid points per axis) must be >= 2, got {n!r}")
    grid = np.geomspace(axis.lo, axis.hi, n) if axis.log else np.linspace(axis.lo, axis.hi, n)
    grid = np.array([float(f"{v:.6g}") for v in grid])
    own = axis.shipped(base)
    if axis.lo <= own <= axis.hi:
        dist = np.abs(np.log(grid / own)) if axis.log else np.abs(grid - own)
        grid[int(np.argmin(dist))] = own
    return grid


def point_overrides(base: Scenario, values: dict[str, float]) -> dict[str, Any]:
    """Scenario overrides for one grid point ``{axis kind: value}`` (base values dropped).

    ``p1_scale`` s sets P₁ = s × base P₁; ``attenuation`` sets π; ``learning_rate`` sets λ;
    ``payload`` δ sets ``mismatch.mass`` = ``mismatch.inertia`` = δ; ``alpha`` sets α. The
    gains are those of the scenario's family (``controller.*`` on the chart, ``pose_fosmc.*``
    on a plane path). An override equal to the base value is left out, so the same run
    reached from two maps has the same key and is simulated once.
    """
    section = family(base).section
    c = base.gains(section)
    out: dict[str, Any] = {}
    for kind, v in values.items():
        v = float(v)
        if kind == "p1_scale":
            if v != 1.0:
                out[f"{section}.P1"] = [v * p for p in c.P1]
        elif kind == "attenuation":
            if v != float(c.attenuation):
                out[f"{section}.attenuation"] = v
        elif kind == "learning_rate":
            if v != float(c.network.learning_rate):
                out[f"{section}.network.learning_rate"] = v
        elif kind == "payload":
            if v != float(base.mismatch.mass) or v != float(base.mismatch.inertia):
                out["mismatch.mass"] = v
                out["mismatch.inertia"] = v
        elif kind == "alpha":
            if v != float(c.alpha):
                out[f"{section}.alpha"] = v
        else:
            raise ValueError(f"unknown axis kind {kind!r}; known: {', '.join(AXES)}")
    return out


# ============================================================================ maps
@dataclass(frozen=True)
class MapSpec:
    """A regime map: two axes, the ablations compared with ``proposed``, what each ignores.

    ``ignores[controller]`` lists the axis kinds that do not change that controller's run
    (it is simulated at the base value of those axes and the run is shared along them).
    ``task`` names the :class:`Family` (the controller the ablations are compared with).
    """

    key: str
    piece: str
    x: str
    y: str
    ablations: tuple[str, ...]
    extra: tuple[str, ...] = ()
    ignores: dict = field(default_factory=dict)
    title: str = ""
    task: str = "chart"

    @property
    def proposed(self) -> str:
        """The controller every ρ divides by: ``proposed`` on the chart, ``pose_fosmc`` on a plane path."""
        return FAMILIES[self.task].proposed


_GAINS = ("p1_scale", "attenuation", "learning_rate", "alpha")
#: The maps of the report section (see the module docstring).
MAPS: dict[str, MapSpec] = {
    "delta": MapSpec("delta", "Δ", "attenuation", "p1_scale", ("proposed_delta0", "proposed_delta0_matched"),
                     extra=("ntsmc",), ignores={"ntsmc": _GAINS},
                     title="H∞ term Δ = Qχ̄ + r/(2π²)"),
    "network_rate": MapSpec("network_rate", "network", "learning_rate", "p1_scale",
                            ("proposed_no_nn", "proposed_no_nn_matched"),
                            ignores={"proposed_no_nn": ("learning_rate",)},
                            title="RBF network Ĥᵀξ, by learning rate"),
    "network_model": MapSpec("network_model", "network", "payload", "p1_scale",
                             ("proposed_no_nn", "proposed_no_nn_matched"),
                             title="RBF network Ĥᵀξ, by model mismatch"),
    "fractional": MapSpec("fractional", "fractional order", "alpha", "p1_scale", ("proposed_integer",),
                          ignores={"proposed_integer": ("alpha",)},
                          title="fractional term D^(α+1)χ̄ of (3.1)"),
}
#: The same maps of pose_fosmc on a plane path (no NTSMC, no network matched on the run).
POSE_MAPS: dict[str, MapSpec] = {
    "delta": MapSpec("delta", "Δ", "attenuation", "p1_scale", ("pose_fosmc_delta0", "pose_fosmc_delta0_matched"),
                     title="H∞ term Δ = Qζ + r/(2π²)", task="pose"),
    "network_rate": MapSpec("network_rate", "network", "learning_rate", "p1_scale", ("pose_fosmc_no_nn",),
                            ignores={"pose_fosmc_no_nn": ("learning_rate",)},
                            title="RBF network Ĥᵀξ, by learning rate", task="pose"),
    "network_model": MapSpec("network_model", "network", "payload", "p1_scale", ("pose_fosmc_no_nn",),
                             title="RBF network Ĥᵀξ, by model mismatch", task="pose"),
    "fractional": MapSpec("fractional", "fractional order", "alpha", "p1_scale", ("pose_fosmc_integer",),
                          ignores={"pose_fosmc_integer": ("alpha",)},
                          title="fractional term D^(α+1)ζ of (3.1)", task="pose"),
}


def maps_for(scenario: Scenario) -> dict[str, MapSpec]:
    """The maps of ``scenario``'s task: :data:`MAPS` on the chart, :data:`POSE_MAPS` on a plane path."""
    return POSE_MAPS if scenario.reference.task == "pose" else MAPS


@dataclass
class RegimeMap:
    """One computed map: axis values, each controller's L² on the grid, ratios.

    ``l2[name]`` is (n_y, n_x, 2) (the family's channels, y, Θ or ‖p_d − p‖, e_θ; NaN where
    the run stopped early); ``ok[name]`` is (n_y, n_x) True where the run reached the final time.
    """

    spec: MapSpec
    scenario: str
    x: np.ndarray
    y: np.ndarray
    l2: dict[str, np.ndarray]
    ok: dict[str, np.ndarray]
    shipped: tuple[float, float]
    final_s: float
    #: (n_y, n_x) k = median ‖ξ‖² along the proposed run / mean along the reference, where the
    #: map holds ``proposed_no_nn_matched`` (its learning rate is λ k); else None.
    matched_gain: np.ndarray | None = None

    def ratio(self, ablation: str) -> np.ndarray:
        """ρ = L²(ablation) / L²(proposed), (n_y, n_x, 2); inf where only the ablation failed."""
        a, p = self.l2[ablation], self.l2[self.spec.proposed]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = a / p
        failed_a = ~self.ok[ablation] & self.ok[self.spec.proposed]
        r[failed_a] = np.inf
        return r

    def helps(self, ablation: str) -> np.ndarray:
        """(n_y, n_x) True where the piece improves L² by more than the tie tolerance in both channels."""
        r = self.ratio(ablation)
        return np.all(r > 1.0 + TIE_RTOL, axis=-1)

    def hurts(self, ablation: str) -> np.ndarray:
        """(n_y, n_x) True where removing the piece improves L² by more than the tolerance in both channels."""
        r = self.ratio(ablation)
        return np.all(r < 1.0 - TIE_RTOL, axis=-1)

    def table1_order(self, channel: int | None = None) -> np.ndarray | None:
        """(n_y, n_x) True where proposed < NTSMC < Δ = 0 (each by > 1 %); Δ map only.

        ``channel`` None: in both channels; 0 or 1: in that channel (y, Θ).
        """
        if "ntsmc" not in self.l2 or "proposed_delta0" not in self.l2:
            return None
        p, e, d = self.l2["proposed"], self.l2["ntsmc"], self.l2["proposed_delta0"]
        less = lambda a, b: a < b * (1.0 - TIE_RTOL)  # noqa: E731  (NaN compares False)
        both = less(p, e) & less(e, d)
        return np.all(both, axis=-1) if channel is None else both[..., channel]

    def shipped_index(self) -> tuple[int, int]:
        """(i_y, i_x) of the shipped configuration's cell."""
        return int(np.argmin(np.abs(self.y - self.shipped[1]))), int(np.argmin(np.abs(self.x - self.shipped[0])))

    def to_dict(self) -> dict:
        """JSON-compatible form (NaN and inf as None/strings are left to the writer)."""
        s = self.spec
        out = {"key": s.key, "piece": s.piece, "title": s.title, "scenario": self.scenario, "final_s": self.final_s,
               "proposed": s.proposed, "channels": list(FAMILIES[s.task].channels),
               "x": {"kind": s.x, "label": AXES[s.x].label, "values": self.x.tolist()},
               "y": {"kind": s.y, "label": AXES[s.y].label, "values": self.y.tolist()},
               "shipped": list(self.shipped), "l2": {k: v.tolist() for k, v in self.l2.items()},
               "ok": {k: v.tolist() for k, v in self.ok.items()},
               "ratio": {a: self.ratio(a).tolist() for a in s.ablations if a in self.l2}}
        order = self.table1_order()
        if order is not None:
            out["table1_order"] = order.tolist()
        if self.matched_gain is not None:
            out["matched_gain"] = self.matched_gain.tolist()
        return out


# ============================================================================ running
def _task_key(controller: str, overrides: dict) -> tuple:
    return (controller, tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in overrides.items())))


#: The paired job of a cell the matched network ablation needs: the proposed run, then the ablation matched on it.
MATCHED_PAIR = ("proposed", "proposed_no_nn_matched")


def simulate_l2(job: tuple) -> dict:
    """Worker: simulate one batch ``(controller, scenarios)``; L² per run and success.

    ``l2`` is (B, 2), the two channels of the scenarios' family (:func:`channel_l2`).

    ``controller`` :data:`MATCHED_PAIR` is a paired job: the proposed controller (``l2``,
    ``ok``), the median ‖ξ‖² along each of its runs (``xi2``, :func:`xi_squared_median`), then
    ``proposed_no_nn_matched`` with each run's learning rate λ scaled by k = xi2 / (mean ‖ξ‖²
    along the reference, :func:`reference_xi_squared`) (``l2_matched``, ``ok_matched``, ``k``;
    k = 1 where the proposed run stopped). A batch that cannot be built or raises is retried
    run by run, so one bad point does not take its neighbours with it (its L² is NaN and
    ``ok`` False).
    """
    from fosmc.config import apply_overrides
    from fosmc.metrics import l2_norm
    from fosmc.simulation import simulate

    controller, scenarios = job
    paired = controller == MATCHED_PAIR
    try:
        if not paired:
            fam = family(scenarios[0])
            res = simulate(scenarios, controller, record=fam.record)
            return {"l2": channel_l2(res, fam.task), "ok": np.asarray(res.success, dtype=bool).copy()}
        res = simulate(scenarios, "proposed", record=("error", "error_rate"))
        xi2 = xi_squared_median(res, scenarios)
        reference = reference_xi_squared(scenarios[0])  # network and reference are shared by the batch
        k = np.where(np.isfinite(xi2) & (xi2 > 0), xi2 / reference, 1.0)
        matched = [apply_overrides(s, {"controller.network.learning_rate": s.controller.network.learning_rate * kb})
                   for s, kb in zip(scenarios, k)]
        other = simulate(matched, MATCHED_PAIR[1], record=("error",))
        return {"l2": l2_norm(res, "error"), "ok": np.asarray(res.success, dtype=bool).copy(), "xi2": xi2, "k": k,
                "l2_matched": l2_norm(other, "error"), "ok_matched": np.asarray(other.success, dtype=bool).copy()}
    except Exception:  # noqa: BLE001 - one run at a time, each failure recorded
        if len(scenarios) == 1:
            out = {"l2": np.full((1, 2), np.nan), "ok": np.zeros(1, dtype=bool)}
            if paired:
                out |= {"xi2": np.full(1, np.nan), "k": np.ones(1), "l2_matched": np.full((1, 2), np.nan),
                        "ok_matched": np.zeros(1, dtype=bool)}
            return out
        parts = [simulate_l2((controller, [s])) for s in scenarios]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def xi_squared_median(result, scenarios: Sequence[Scenario]) -> np.ndarray:
    """(B,) median over time of ‖ξ(z)‖² along each run of ``result`` (the network of the proposed controller).

    z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d] from the recorded ``error`` and ``error_rate`` and the
    reference; ξ is the shipped network's basis (3.7) for these scenarios
    (:func:`fosmc.controllers.network_for`). NaN for a run that stopped early.
    """
    from fosmc.controllers import network_for
    from fosmc.problem import Problem

    problem = Problem.from_scenarios(list(scenarios))
    net = network_for(problem)
    ref = problem.reference.sample_grid(result.t)
    refs = np.concatenate([ref.chi[:, 0], ref.chi_dot[:, 0], ref.chi_ddot[:, 0]], axis=1)
    out = np.full(len(scenarios), np.nan)
    for b in range(len(scenarios)):
        if not result.success[b]:
            continue
        z = np.concatenate([result["error"][:, b], result["error_rate"][:, b], refs], axis=1)
        xi = net.features(z)
        out[b] = float(np.median(np.sum(xi * xi, axis=1)))
    return out


def run_tasks(
    tasks: dict[tuple, tuple[str, Scenario]],
    worker: Callable[[tuple[str, list[Scenario]]], dict],
    *,
    workers: int = 1,
    chunk_size: int = 64,
    executor=None,
) -> dict[tuple, dict]:
    """Simulate ``{key: (controller, scenario)}`` in batches; ``{key: per-run output}``.

    Runs are grouped by controller and :func:`fosmc.problem.batch_key`, split into chunks of
    at most ``chunk_size``, and handed to ``worker`` through ``executor`` (default: serial for
    ``workers == 1``, else a :class:`fosmc.experiments.engine.executors.LocalExecutor`). The worker
    returns a dict of arrays with a leading run axis; each task gets its row of every array.
    """
    from fosmc.experiments.engine.executors import LocalExecutor, SerialExecutor
    from fosmc.problem import batch_key

    if chunk_size < 1:
        raise ValueError(f"`chunk_size` must be >= 1, got {chunk_size!r}")
    groups: dict[tuple, list[tuple]] = {}
    for key, (controller, scenario) in tasks.items():
        groups.setdefault((controller, batch_key(scenario)), []).append(key)
    jobs, owners = [], []
    for (controller, _), keys in groups.items():
        for i in range(0, len(keys), chunk_size):
            part = keys[i:i + chunk_size]
            jobs.append((controller, [tasks[k][1] for k in part]))
            owners.append(part)
    # Largest chunks first: the pool's tail is then short.
    order = sorted(range(len(jobs)), key=lambda j: -len(jobs[j][1]) * jobs[j][1][0].time.n_steps)
    jobs, owners = [jobs[j] for j in order], [owners[j] for j in order]
    own = executor is None
    if own:
        executor = SerialExecutor() if workers <= 1 or len(jobs) == 1 else LocalExecutor(workers=min(workers, len(jobs)))
    out: dict[tuple, dict] = {}
    with (executor if own else _NoClose(executor)):
        for index, result in executor.map_unordered(worker, jobs):
            for row, key in enumerate(owners[index]):
                out[key] = {name: values[row] for name, values in result.items()}
    return out


class _NoClose:
    """Use a caller's executor inside ``with`` without closing it."""

    def __init__(self, executor):
        self._e = executor

    def __enter__(self):
        return self._e

    def __exit__(self, *exc):
        return False


def regime_maps(
    scenario: str | Scenario = "paper",
    maps: Sequence[str] | None = None,
    *,
    n: int = 7,
    final: float | None = None,
    workers: int = 1,
    chunk_size: int = 64,
    executor=None,
) -> dict[str, RegimeMap]:
    """Compute the regime maps ``maps`` on ``scenario`` with ``n`` grid points per axis.

    Parameters
    ----------
    scenario : str or Scenario
        A shipped scenario name, a TOML path, or a scenario: a chart scenario (maps of
        ``proposed``) or a plane path (maps of ``pose_fosmc``).
    maps : sequence of str, optional
        Keys of the scenario's maps (:func:`maps_for`: :data:`MAPS` or :data:`POSE_MAPS`);
        default all of them.
    n : int
        Grid points per axis (the cost is about n² × (1 + ablations) runs per map).
    final : float, optional
        Horizon in s (default the scenario's).
    workers, chunk_size, executor
        As :func:`run_tasks`.

    Returns
    -------
    dict of str to RegimeMap
    """
    base = load_scenario(scenario) if not isinstance(scenario, Scenario) else scenario
    specs = maps_for(base)
    maps = tuple(specs) if maps is None else maps
    if final is not None:
        base = apply_overrides(base, {"time.final": float(final)})
    from fosmc.controllers import CONTROLLERS

    tasks: dict[tuple, tuple[str, Scenario]] = {}
    layout: dict[str, tuple] = {}
    cache: dict[tuple, Scenario] = {}

    def scenario_for(overrides: dict) -> Scenario:
        k = _task_key("", overrides)
        if k not in cache:
            cache[k] = apply_overrides(base, overrides) if overrides else base
        return cache[k]

    matched = MATCHED_PAIR[1]
    paired: set[tuple] = set()  # proposed cells the matched ablation is matched on: paired jobs
    for key in maps:
        if key not in specs:
            raise ValueError(f"unknown regime map {key!r}; known: {', '.join(specs)}")
        spec = specs[key]
        xs, ys = axis_values(AXES[spec.x], base, n), axis_values(AXES[spec.y], base, n)
        names = (spec.proposed,) + tuple(a for a in spec.ablations if a in CONTROLLERS) + spec.extra
        cells: dict[str, list] = {}
        for name in names:
            ignored = spec.ignores.get(name, ())
            grid = []
            for yv in ys:
                row = []
                for xv in xs:
                    values = {spec.x: xv, spec.y: yv}
                    values = {k: (AXES[k].shipped(base) if k in ignored else v) for k, v in values.items()}
                    ov = point_overrides(base, values)
                    if name == matched:  # matched on this cell's proposed run, in the same job
                        tk = _task_key("proposed", ov)
                        paired.add(tk)
                    else:
                        tk = _task_key(name, ov)
                    tasks.setdefault(tk, (name, scenario_for(ov)))
                    row.append(tk)
                grid.append(row)
            cells[name] = grid
        layout[key] = (spec, xs, ys, cells)
    for tk in paired:
        tasks[tk] = (MATCHED_PAIR, tasks[tk][1])

    done = run_tasks(tasks, simulate_l2, workers=workers, chunk_size=chunk_size, executor=executor)
    out = {}
    field = {matched: ("l2_matched", "ok_matched")}
    for key, (spec, xs, ys, cells) in layout.items():
        l2 = {name: np.array([[done[k][field.get(name, ("l2", "ok"))[0]] for k in row] for row in grid])
              for name, grid in cells.items()}
        ok = {name: np.array([[bool(done[k][field.get(name, ("l2", "ok"))[1]]) for k in row] for row in grid])
              for name, grid in cells.items()}
        gain = np.array([[float(done[k]["k"]) for k in row] for row in cells[matched]]) if matched in cells else None
        out[key] = RegimeMap(spec, base.name, xs, ys, l2, ok,
                             (AXES[spec.x].shipped(base), AXES[spec.y].shipped(base)), float(base.time.final), gain)
    return out


def reference_xi_squared(scenario: Scenario) -> float:
    """The mean ‖ξ‖² along the reference at zero error: the gain ``proposed_no_nn_matched`` is built with."""
    from fosmc.controllers import matched_integral_network, network_for
    from fosmc.problem import Problem

    problem = Problem.from_scenarios([scenario])
    return float(matched_integral_network(network_for(problem), problem)[1])


def n_runs(scenario: Scenario, maps: Sequence[str] | None = None, n: int = 7) -> int:
    """How many distinct runs :func:`regime_maps` simulates (for sizing the grid to a budget)."""
    from fosmc.controllers import CONTROLLERS

    specs = maps_for(scenario)
    keys = set()
    for key in (tuple(specs) if maps is None else maps):
        spec = specs[key]
        xs, ys = axis_values(AXES[spec.x], scenario, n), axis_values(AXES[spec.y], scenario, n)
        for name in (spec.proposed,) + tuple(a for a in spec.ablations if a in CONTROLLERS) + spec.extra:
            ignored = spec.ignores.get(name, ())
            for yv in ys:
                for xv in xs:
                    values = {k: (AXES[k].shipped(scenario) if k in ignored else v)
                              for k, v in {spec.x: xv, spec.y: yv}.items()}
                    keys.add(_task_key(name, point_overrides(scenario, values)))
    return len(keys)


def finite_or_none(x: float):
    """A float for JSON: NaN → None, ±inf → "inf"/"-inf"."""
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x
