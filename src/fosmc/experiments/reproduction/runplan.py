"""The runs of the reproduction: what is simulated (:func:`plan_runs`) and how (:func:`run_all`).

==============  ===========================================================================
group           runs
==============  ===========================================================================
``main``        ``ntsmc``, ``proposed_delta0``, ``proposed`` (Table 1, Figures 1–5)
``derivative``  the proposed controller with the *other* initial form of D^{α+1} than the
                scenario's (raw Grünwald–Letnikov ↔ initial-corrected "Caputo")
``ablation``    ``proposed_integer`` (integer-order surface), ``proposed_no_nn`` (Ĥ ≡ 0)
``timestep``    each main controller at h/2 (L² must agree within ``STEP_TOLERANCE``)
``integrator``  the proposed controller with RK45 (scipy ``solve_ivp`` restarted every
                control period, the paper's ODE45) against fixed-step RK4
``effort``      NTSMC with its gains K and β scaled by each of ``EFFORT_SCALES`` (its
                control energy brought to the proposed controller's: the matched-effort
                probe), and with the switching gain of the tuning for L² alone
                (``NTSMC_L2_ONLY_GAIN``, the price of chattering left out)
==============  ===========================================================================

The runs are independent, deterministic simulations (every random stream is seeded by the
scenario), so they run on the shared executors of :mod:`fosmc.experiments.engine.executors`
(in this process, local processes or Dask) and the numbers do not depend on which or on the
worker count. Each run saves its :class:`~fosmc.result.Result` under ``runs/``; everything
after is computed from the saved series.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from fosmc.config import Scenario, apply_overrides, parse_scenario
from fosmc.experiments.engine.executors import Executor, LocalExecutor, SerialExecutor
from fosmc.experiments.reproduction.paper import EFFORT_SCALES, MAIN_CONTROLLERS, NTSMC_L2_ONLY_GAIN, QUICK_INTEGRATOR_FINAL
from fosmc.plots import LABELS as PAPER_LABELS  # row labels as the paper writes them

__all__ = ["RECORD_FULL", "RECORD_LEAN", "RunOutcome", "RunSpec", "execute_run", "form_name", "other_initial",
           "plan_runs", "run_all", "schedule"]


#: Series saved for the main and derivative runs (figures, H∞ inequality) and for the others.
RECORD_FULL = ("x", "x_d", "chi", "chi_dot", "chi_d", "chi_d_dot", "error", "error_rate", "u", "tau", "tau_command", "tau_d", "r")



RECORD_LEAN = ("chi", "error", "error_rate", "tau", "tau_command", "r")



#: Relative cost of a control period, for scheduling the longest runs first (measured).
_COST = {"rk4": 1.0, "rk45": 3.0}



@dataclass(frozen=True)
class RunSpec:
    """One simulation of the reproduction.

    Attributes
    ----------
    key : str
        File stem under ``runs/`` and the run's name in every table.
    controller : str
        Registry name.
    overrides : dict
        Dotted paths changed relative to the base scenario (:func:`fosmc.config.apply_overrides`).
    group : str
        ``main``, ``derivative``, ``ablation``, ``timestep``, ``integrator`` or ``effort``.
    label : str
        One line for tables.
    record : tuple of str
        Series saved.
    """

    key: str
    controller: str
    overrides: dict = field(default_factory=dict)
    group: str = "main"
    label: str = ""
    record: tuple = RECORD_FULL

    def scenario(self, base: Scenario) -> Scenario:
        """The scenario this run simulates."""
        return apply_overrides(base, self.overrides) if self.overrides else base

    def cost(self, base: Scenario) -> float:
        s = self.scenario(base)
        return s.time.n_steps * _COST.get(s.time.integrator, 1.0)



def other_initial(initial: str) -> str:
    return "caputo" if initial == "none" else "none"



def form_name(initial: str) -> str:
    return "raw GL" if initial == "none" else "initial-corrected (Caputo)"



def plan_runs(base: Scenario, *, quick: bool = False, integrator_final: float | None = None) -> list[RunSpec]:
    """The runs of the reproduction for ``base`` (already shortened when ``quick``).

    Parameters
    ----------
    base : Scenario
        The scenario of Table 1.
    quick : bool
        Fewer extras: no ablations and no effort probe, the h/2 check for the proposed
        controller only, and the RK4/RK45 comparison on :data:`QUICK_INTEGRATOR_FINAL`.
    integrator_final : float, optional
        Horizon of the RK4/RK45 comparison; default the whole horizon (quick:
        :data:`QUICK_INTEGRATOR_FINAL`). When it
        is shorter than the horizon, an RK4 run on the same short horizon is added, because
        the controller's network normalisation depends on the horizon.
    """
    if base.time.integrator == "rk45":
        raise ValueError("the reproduction compares RK4 (the scenario's integrator) with RK45; "
                         "`time.integrator` must be 'rk4'")
    h, final = base.time.step, base.time.final
    initial = base.controller.derivative.initial
    other = other_initial(initial)
    specs = [RunSpec(c, c, {}, "main", PAPER_LABELS[c]) for c in MAIN_CONTROLLERS]
    specs.append(RunSpec(f"proposed_{'caputo' if other == 'caputo' else 'rawgl'}", "proposed",
                         {"controller.derivative.initial": other}, "derivative",
                         f"Proposed, D^(α+1) {form_name(other)}"))
    if not quick:
        specs.append(RunSpec("proposed_integer", "proposed_integer", {}, "ablation",
                             "Proposed, integer-order surface r = χ̄̇ + Aχ̄", RECORD_LEAN))
        specs.append(RunSpec("proposed_no_nn", "proposed_no_nn", {}, "ablation",
                             "Proposed, no neural network (Ĥ ≡ 0)", RECORD_LEAN))
        gain, beta = list(base.ntsmc.gain), list(base.ntsmc.beta)
        for scale in EFFORT_SCALES:
            specs.append(RunSpec(f"ntsmc_effort_x{scale:g}", "ntsmc",
                                 {"ntsmc.gain": [scale * k for k in gain], "ntsmc.beta": [scale * b for b in beta]},
                                 "effort", f"Existing controller (NTSMC), K and β × {scale:g}", RECORD_LEAN))
        specs.append(RunSpec("ntsmc_l2_only", "ntsmc", {"ntsmc.gain": list(NTSMC_L2_ONLY_GAIN)}, "effort",
                             f"Existing controller (NTSMC), K = ({', '.join(f'{k:g}' for k in NTSMC_L2_ONLY_GAIN)}) "
                             "(tuned for L² alone)", RECORD_LEAN))
    for c in (("proposed",) if quick else MAIN_CONTROLLERS):
        specs.append(RunSpec(f"{c}_half_step", c, {"time.step": h / 2}, "timestep", f"{PAPER_LABELS[c]}, h/2",
                             RECORD_LEAN))
    t_c = integrator_final if integrator_final is not None else (min(QUICK_INTEGRATOR_FINAL, final) if quick else final)
    t_c = min(float(t_c), final)
    short = {} if math.isclose(t_c, final) else {"time.final": t_c}
    if short:
        specs.append(RunSpec("proposed_rk4_short", "proposed", short, "integrator",
                             f"Proposed, RK4, {t_c:g} s", RECORD_LEAN))
    specs.append(RunSpec("proposed_rk45", "proposed", {**short, "time.integrator": "rk45"}, "integrator",
                         f"Proposed, RK45{f', {t_c:g} s' if short else ''}", RECORD_LEAN))
    return specs



@dataclass
class RunOutcome:
    """How one run ended (the Result itself is on disk)."""

    key: str
    success: bool
    message: str
    wall_time_s: float
    path: str | None = None
    cpu_time_s: float = float("nan")



def execute_run(task: tuple[RunSpec, dict, str]) -> RunOutcome:
    """Simulate one run and save its Result under the folder (the function the executors run).

    ``task`` is (spec, base scenario as a dict, folder). A run that raises is a failed run,
    reported in its outcome, not a crash.
    """
    from fosmc.simulation import simulate

    spec, base, folder = task
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        scn = spec.scenario(parse_scenario(base))
        res = simulate(scn, spec.controller, record=spec.record)
        path = res.save(Path(folder) / spec.key)
    except Exception as exc:
        return RunOutcome(spec.key, False, f"raised {type(exc).__name__}: {exc}", time.perf_counter() - t0,
                          cpu_time_s=time.process_time() - c0)
    return RunOutcome(spec.key, bool(res.success[0]), res.message[0], time.perf_counter() - t0, str(path),
                      time.process_time() - c0)


def schedule(specs: Sequence[RunSpec], base: Scenario, needed: Sequence[str] = ()) -> list[RunSpec]:
    """Start order: the costliest run, then the runs in ``needed`` (the figures wait for them), then by cost."""
    by_cost = sorted(specs, key=lambda s: -s.cost(base))
    if not by_cost:
        return []
    needed = set(needed)
    first, rest = by_cost[0], by_cost[1:]
    return [first] + [s for s in rest if s.key in needed] + [s for s in rest if s.key not in needed]


def run_all(
    specs: Sequence[RunSpec],
    base: Scenario,
    folder: str | os.PathLike,
    *,
    workers: int = 2,
    executor: Executor | None = None,
    enter: bool = True,
    needed: Sequence[str] = MAIN_CONTROLLERS,
    progress: Callable[[float, float, str], None] | None = None,
    on_done: Callable[[RunSpec, RunOutcome], None] | None = None,
) -> dict[str, RunOutcome]:
    """Run every spec, saving ``folder/<key>.npz/.json``; return the outcomes by key, in ``specs`` order.

    Parameters
    ----------
    specs : sequence of RunSpec
    base : Scenario
        The scenario the specs' overrides apply to.
    folder : path
        Where each run's Result is saved.
    workers : int
        Without ``executor``: 1 runs everything in this process
        (:class:`~fosmc.experiments.engine.executors.SerialExecutor`), more a
        :class:`~fosmc.experiments.engine.executors.LocalExecutor` of that many processes.
    executor : Executor, optional
        Any executor of :mod:`fosmc.experiments.engine.executors` (each run saves its Result into
        ``folder`` on the worker, so a Dask cluster on other machines needs ``folder`` on a
        shared file system), entered and closed here unless
        ``enter`` is False (the caller holds it open, to run more on the same workers).
    needed : sequence of str
        Keys started right after the costliest run (what ``on_done`` waits for).
    progress : callable, optional
        ``progress(done, total, stage)`` in this process after each run, in units of
        :meth:`RunSpec.cost` (control periods, RK45 weighted), so the ETA is a fair estimate.
    on_done : callable, optional
        ``on_done(spec, outcome)`` in this process after each run (e.g. draw the figures
        once their runs are saved, while the workers go on with the rest).
    """
    if executor is None:
        if int(workers) != workers or workers < 1:
            raise ValueError(f"`workers` must be an integer >= 1, got {workers!r}")
        executor = SerialExecutor() if workers == 1 else LocalExecutor(workers=min(int(workers), max(len(specs), 1)))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    base_dict = base.to_dict()
    order = schedule(specs, base, needed)
    costs = [s.cost(base) for s in order]
    total, done = float(sum(costs)), 0.0
    outcomes: dict[str, RunOutcome] = {}
    if progress is not None:
        progress(0.0, total, f"simulations 0/{len(order)} runs")
    with executor if enter else contextlib.nullcontext():
        results = executor.map_unordered(execute_run, [(s, base_dict, str(folder)) for s in order],
                                         keys=[s.key for s in order])
        try:
            for index, outcome in results:
                spec = order[index]
                outcomes[spec.key] = outcome
                done += costs[index]
                if progress is not None:
                    progress(done, total, f"simulations {len(outcomes)}/{len(order)} runs")
                if on_done is not None:
                    on_done(spec, outcome)
        finally:
            results.close()
    return {s.key: outcomes[s.key] for s in specs}
