"""The paper's Table 1 and Figures 1–5, reproduced beside the paper, with the checks around them.

:func:`reproduce` runs the three controllers of Table 1 — the existing controller (NTSMC), the
proposed controller with Δ = 0 and the proposed controller — on a scenario (``paper`` by
default), plus the runs that test the reproduction itself:

==============  ===========================================================================
group           runs
==============  ===========================================================================
``main``        ``ntsmc``, ``proposed_delta0``, ``proposed`` (Table 1, Figures 1–5)
``derivative``  the proposed controller with the *other* initial form of D^{α+1} than the
                scenario's (raw Grünwald–Letnikov ↔ initial-corrected "Caputo")
``ablation``    ``proposed_integer`` (integer-order surface), ``proposed_no_nn`` (Ĥ ≡ 0)
``timestep``    each main controller at h/2 (L² must agree within :data:`STEP_TOLERANCE`)
``integrator``  the proposed controller with RK45 (scipy ``solve_ivp`` restarted every
                control period, the paper's ODE45) against fixed-step RK4
==============  ===========================================================================

The runs are independent, deterministic simulations (every random stream is seeded by the
scenario), so they are spread over worker processes and the numbers do not depend on the
worker count. Each worker saves its :class:`~fosmc.result.Result` under ``runs/``; the table,
the claims and the checks are then computed *from the saved series*, so anyone can re-derive
them with :func:`fosmc.metrics.summary`.

Everything is written into a hidden sibling folder and renamed into place at the end
(:func:`publish`): an interrupted command leaves the previous result folder as it was and no
``table1.*`` that looks whole. A run that fails (stops early, or raises) is reported: the
folder is still written, marked *incomplete* in every table and report, and the command exits
non-zero.

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots via
   H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling and
   Control 5(1):121–130, 2025, Section 5, Table 1, Figures 1–5, eq. (3.9) and (5.1).
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import multiprocessing
import os
import queue as queue_module
import shutil
import signal
import tempfile
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.integrate import trapezoid

from fosmc._version import __version__
from fosmc.config import Scenario, apply_overrides, get_path, load_scenario, parse_scenario
from fosmc.experiments.executors import worker_environment
from fosmc.metrics import DEFAULT_BAND, DEFAULT_SETTLE, l2_norm, reaching_time, settling_time, summary
from fosmc.plots import LABELS as PAPER_LABELS  # row labels as the paper writes them
from fosmc.plots import SHORT_NAMES  # short names for prose
from fosmc.result import Result, atomic_write_text

__all__ = [
    "MAIN_CONTROLLERS",
    "PAPER_TABLE1",
    "QUICK_FINAL",
    "STEP_TOLERANCE",
    "TABLE_COLUMNS",
    "RunSpec",
    "RunOutcome",
    "Reproduction",
    "plan_runs",
    "run_all",
    "analyse",
    "hinf_inequality",
    "scenario_choices",
    "scenario_notes",
    "reproduce",
    "publish",
]

#: Table 1's rows, in the paper's order.
MAIN_CONTROLLERS = ("ntsmc", "proposed_delta0", "proposed")

#: The paper's Table 1: L²[χ̄₁] in m and L²[χ̄₂] in rad (Kumar & Chaudhary 2025, Table 1).
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "ntsmc": {"l2_y": 0.0576, "l2_theta": 0.0836},
    "proposed_delta0": {"l2_y": 0.1904, "l2_theta": 0.6833},
    "proposed": {"l2_y": 0.0100, "l2_theta": 0.0150},
}

#: Horizon of ``--quick``, s: long enough for the transient, short enough for ≤ 10 s.
QUICK_FINAL = 3.0

#: Horizon of the RK4/RK45 comparison in quick mode, s (RK45 is several times slower than RK4).
QUICK_INTEGRATOR_FINAL = 0.5

#: h and h/2 must give L² within this relative difference (the issue's 2 %).
STEP_TOLERANCE = 0.02

#: Columns of ``table1.*`` (key in :func:`fosmc.metrics.summary`, header, unit).
TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("l2_y", "L²[χ̄₁]", "m"),
    ("l2_theta", "L²[χ̄₂]", "rad"),
    ("peak_torque", "peak |τ|", "N·m"),
    ("control_energy", "∫‖τ‖² dt", "N²·m²·s"),
    ("chattering_right", "TV[τ_R]", "N·m"),
    ("chattering_left", "TV[τ_L]", "N·m"),
)

#: Series saved for the main and derivative runs (figures, H∞ inequality) and for the others.
RECORD_FULL = ("chi", "chi_dot", "chi_d", "chi_d_dot", "error", "error_rate", "u", "tau", "tau_command", "tau_d", "r")
RECORD_LEAN = ("chi", "error", "error_rate", "tau", "tau_command", "r")

#: Relative cost of a control period, for scheduling the longest runs first (measured).
_COST = {"rk4": 1.0, "rk45": 3.0}


# ============================================================================ the plan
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
        ``main``, ``derivative``, ``ablation``, ``timestep`` or ``integrator``.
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


def _other_initial(initial: str) -> str:
    return "caputo" if initial == "none" else "none"


def _form_name(initial: str) -> str:
    return "raw GL" if initial == "none" else "initial-corrected (Caputo)"


def plan_runs(base: Scenario, *, quick: bool = False, integrator_final: float | None = None) -> list[RunSpec]:
    """The runs of the reproduction for ``base`` (already shortened when ``quick``).

    Parameters
    ----------
    base : Scenario
        The scenario of Table 1.
    quick : bool
        Fewer extras: no ablations, the h/2 check for the proposed controller only, and the
        RK4/RK45 comparison on :data:`QUICK_INTEGRATOR_FINAL`.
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
    other = _other_initial(initial)
    specs = [RunSpec(c, c, {}, "main", PAPER_LABELS[c]) for c in MAIN_CONTROLLERS]
    specs.append(RunSpec(f"proposed_{'caputo' if other == 'caputo' else 'rawgl'}", "proposed",
                         {"controller.derivative.initial": other}, "derivative",
                         f"Proposed, D^(α+1) {_form_name(other)}"))
    if not quick:
        specs.append(RunSpec("proposed_integer", "proposed_integer", {}, "ablation",
                             "Proposed, integer-order surface r = χ̄̇ + Aχ̄", RECORD_LEAN))
        specs.append(RunSpec("proposed_no_nn", "proposed_no_nn", {}, "ablation",
                             "Proposed, no neural network (Ĥ ≡ 0)", RECORD_LEAN))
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


# ============================================================================ running
@dataclass
class RunOutcome:
    """How one run ended (the Result itself is on disk)."""

    key: str
    success: bool
    message: str
    wall_time_s: float
    path: str | None = None
    cpu_time_s: float = float("nan")


_PROGRESS_QUEUE = None  # set in each worker process by _init_worker


def _init_worker(progress_queue) -> None:  # pragma: no cover - runs in the worker processes
    global _PROGRESS_QUEUE
    _PROGRESS_QUEUE = progress_queue
    # Ctrl-C reaches the whole process group: let the parent alone handle it (it ends the workers).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _execute(spec: RunSpec, base: dict, folder: str, report: Callable | None = None) -> RunOutcome:
    """Simulate one run and save its Result under ``folder`` (in a worker, or in-process)."""
    from fosmc.simulate import simulate

    t0, c0 = time.perf_counter(), time.process_time()
    sink = _PROGRESS_QUEUE
    if report is None and sink is not None:
        def report(key, done, total):
            sink.put((key, done, total))
    try:
        scn = spec.scenario(parse_scenario(base))
        callback = None if report is None else (lambda done, total: report(spec.key, done, total))
        res = simulate(scn, spec.controller, record=spec.record, progress=callback)
        path = res.save(Path(folder) / spec.key)
    except Exception as exc:  # a run that raises is a failed run, reported, not a crash
        return RunOutcome(spec.key, False, f"raised {type(exc).__name__}: {exc}", time.perf_counter() - t0,
                          cpu_time_s=time.process_time() - c0)
    return RunOutcome(spec.key, bool(res.success[0]), res.message[0], time.perf_counter() - t0, str(path),
                      time.process_time() - c0)


@dataclass(frozen=True)
class Followup:
    """Work that needs some runs finished first (e.g. drawing the figures), scheduled with them.

    ``fn(*args)`` runs in a worker as soon as every run in ``after`` has finished (whether or
    not it succeeded), ahead of the runs still queued; its return value lands in the
    ``followups`` dict of :func:`run_all`. ``fn`` must be a module-level function.
    """

    key: str
    after: tuple
    fn: Callable
    args: tuple = ()


def _schedule(specs: Sequence[RunSpec], base: Scenario, followups: Sequence[Followup]) -> list[RunSpec]:
    """Start order: the costliest run, then what the follow-ups wait for, then by decreasing cost."""
    by_cost = sorted(specs, key=lambda s: -s.cost(base))
    if not by_cost:
        return []
    needed = {k for f in followups for k in f.after}
    first, rest = by_cost[0], by_cost[1:]
    return [first] + [s for s in rest if s.key in needed] + [s for s in rest if s.key not in needed]


def run_all(
    specs: Sequence[RunSpec],
    base: Scenario,
    folder: str | os.PathLike,
    *,
    workers: int = 2,
    progress: Callable[[str, int, int], None] | None = None,
    followups: Sequence[Followup] = (),
    results: dict | None = None,
) -> dict[str, RunOutcome]:
    """Run every spec, saving ``folder/<key>.npz/.json``; return the outcomes by key.

    ``workers`` > 1 uses that many spawned processes, keeping at most ``workers`` tasks in
    flight so that a follow-up whose runs are done goes ahead of the queued runs; ``workers`` = 1
    runs everything in this process. ``progress(key, done, total)`` is called in this process.
    Follow-up return values (or the exception a follow-up raised) are stored in ``results``.
    """
    if int(workers) != workers or workers < 1:
        raise ValueError(f"`workers` must be an integer >= 1, got {workers!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    base_dict = base.to_dict()
    order = _schedule(specs, base, followups)
    outcomes: dict[str, RunOutcome] = {}
    extra = results if results is not None else {}
    waiting = list(followups)

    def ready() -> list[Followup]:
        now = [f for f in waiting if all(k in outcomes for k in f.after)]
        for f in now:
            waiting.remove(f)
        return now

    if workers == 1:
        for spec in order:
            outcomes[spec.key] = _execute(spec, base_dict, str(folder), report=progress)
            for f in ready():
                try:
                    extra[f.key] = f.fn(*f.args)
                except Exception as exc:
                    extra[f.key] = exc
        return {s.key: outcomes[s.key] for s in specs}

    context = multiprocessing.get_context("spawn")  # no fork(): the caller may hold threads
    progress_queue = context.Queue()

    def drain() -> None:
        while True:
            try:
                key, done, total = progress_queue.get_nowait()
            except queue_module.Empty:
                return
            if progress is not None:
                progress(key, done, total)

    # One BLAS/OpenMP thread in the workers (inherited at spawn): 2 workers on 2 cores.
    with worker_environment():
        pool = cf.ProcessPoolExecutor(max_workers=min(int(workers), len(order) + len(followups)), mp_context=context,
                                      initializer=_init_worker, initargs=(progress_queue,))
        try:
            queue_runs = list(order)
            queue_followups: list[Followup] = []
            in_flight: dict = {}
            while queue_runs or queue_followups or in_flight or waiting:
                while len(in_flight) < workers and (queue_followups or queue_runs):
                    if queue_followups:
                        f = queue_followups.pop(0)
                        in_flight[pool.submit(f.fn, *f.args)] = f
                    else:
                        spec = queue_runs.pop(0)
                        in_flight[pool.submit(_execute, spec, base_dict, str(folder))] = spec
                if not in_flight:  # follow-ups waiting on runs that will never come
                    break
                done, _ = cf.wait(set(in_flight), timeout=0.1, return_when=cf.FIRST_COMPLETED)
                drain()
                for fut in done:
                    task = in_flight.pop(fut)
                    if isinstance(task, Followup):
                        try:
                            extra[task.key] = fut.result()
                        except Exception as exc:
                            extra[task.key] = exc
                        continue
                    try:
                        outcomes[task.key] = fut.result()
                    except Exception as exc:  # the worker itself died
                        outcomes[task.key] = RunOutcome(task.key, False, f"worker failed: {type(exc).__name__}: {exc}",
                                                        float("nan"))
                    queue_followups.extend(ready())
            drain()
        except BaseException:
            # Interrupted (or a bug): stop at once, ending the workers this pool started.
            workers_started = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in workers_started:
                process.terminate()
            for process in workers_started:
                process.join(timeout=5)
            raise
        else:
            pool.shutdown(wait=True)
        finally:
            progress_queue.close()
            progress_queue.join_thread()
    return {s.key: outcomes[s.key] for s in specs}


# ============================================================================ analysis
def _json_float(x):
    """JSON has no NaN or Infinity: encode them as the strings "NaN", "inf", "-inf"."""
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _json_float(obj)
    return obj


def settle_window(result: Result) -> float:
    """Start of the post-transient window, s: :data:`fosmc.metrics.DEFAULT_SETTLE`, capped at T/2."""
    horizon = float(result.t[-1] - result.t[0])
    return float(result.t[0]) + min(DEFAULT_SETTLE, 0.5 * horizon)


def measures(result: Result, limit: float | None) -> dict[str, float]:
    """The figures of merit the claims use, for run 0 of ``result``.

    * ``fluct_y``, ``fluct_theta`` — fluctuation: RMS of the velocity error χ̄̇ (what Figure 2
      shows) over t ≥ t_s, t_s = :func:`settle_window`.
    * ``reach_y``, ``reach_theta`` — first time |χ̄_i| enters the band
      :data:`fosmc.metrics.DEFAULT_BAND` ("time to reach the trajectory").
    * ``settle_y``, ``settle_theta`` — time after which |χ̄_i| stays in that band.
    * ``tv_total`` — total variation of both wheel torques (chattering index).
    * ``saturated`` — fraction of samples where a commanded wheel torque exceeds the limit.
    * ``r0`` — ‖r(0)‖ of the recorded sliding variable.
    """
    out: dict[str, float] = {}
    t_s = settle_window(result)
    fl = l2_norm(result, "error_rate", t_start=t_s)[0]
    out["fluct_y"], out["fluct_theta"] = float(fl[0]), float(fl[1])
    rt = reaching_time(result, DEFAULT_BAND, name="error")[0]
    out["reach_y"], out["reach_theta"] = float(rt[0]), float(rt[1])
    st = settling_time(result, DEFAULT_BAND)[0]
    out["settle_y"], out["settle_theta"] = float(st[0]), float(st[1])
    s = summary(result)
    out["tv_total"] = float(s["chattering_right"][0] + s["chattering_left"][0])
    if "tau_command" in result and limit is not None:
        cmd = np.abs(result["tau_command"][:, 0])
        out["saturated"] = float(np.mean(np.any(cmd > limit * (1 + 1e-12), axis=-1))) if result.success[0] else float("nan")
    else:
        out["saturated"] = float("nan")
    out["r0"] = float(np.linalg.norm(result["r"][0, 0])) if "r" in result else float("nan")
    out["settle_window_s"] = t_s
    return out


def hinf_inequality(result: Result, scenario: Scenario) -> dict[str, float]:
    """Both sides of the paper's H∞ condition (3.9) on run 0 of ``result``.

    ``∫₀ᵀ χ̄ᵀ P χ̄ dt ≤ rᵀ(0) M̄(0) r(0) + χ̄ᵀ(0) Q χ̄(0) + π² ∫₀ᵀ ‖g₃‖² dt`` with

    * P = Q A / 2 (from Q A = 2 P in the proof of Theorem 4.1), Q, A, π (the attenuation
      level) from the scenario;
    * M̄(0) = Tᵀ M T at the initial heading, of the *true* robot (nominal × (1 + mismatch));
    * r(0) the recorded sliding variable at t = 0 (with the raw GL derivative it carries the
      h^(−α−1) χ̄(0) term of the first GL sample);
    * g₃(t) = ‖τ̄_gd(t)‖ = ‖Tᵀ(Θ(t)) τ_d(t)‖ on the recorded heading and disturbance.

    Integrals by the trapezoidal rule on the recorded grid. Returns ``lhs``, ``rhs``, its three
    terms ``r_term``, ``chi_term``, ``disturbance_term``, ``ratio`` = lhs/rhs and ``holds``.
    """
    from fosmc.disturbances import Mismatch
    from fosmc.robot import ChartY, RobotParams

    c = scenario.controller
    Q, A = np.array(c.Q, dtype=float), np.array(c.A, dtype=float)
    P = Q * A / 2.0
    t = result.t
    e = np.asarray(result["error"][:, 0], dtype=float)
    lhs = float(trapezoid(np.sum(P * e * e, axis=-1), x=t))
    theta = np.asarray(result["chi"][:, 0, 1], dtype=float)
    # The true robot as the simulation builds it (fosmc.problem.Problem); friction does not enter M̄ or Tᵀτ_d.
    rb, mm = scenario.robot, scenario.mismatch
    nominal = RobotParams(mass=float(rb.mass), inertia=float(rb.inertia), wheel_radius=float(rb.wheel_radius),
                          half_axle=float(rb.half_axle), com_offset=float(rb.com_offset))
    true = Mismatch(mass=float(mm.mass), inertia=float(mm.inertia), wheel_radius=float(mm.wheel_radius)).apply(nominal)
    chart = ChartY(true, min_abs_sin=scenario.stop.min_abs_sin)
    M0 = chart.reduced_mass(theta[:1])[0]
    r0 = np.asarray(result["r"][0, 0], dtype=float)
    r_term = float(r0 @ M0 @ r0)
    chi_term = float(np.sum(Q * e[0] * e[0]))
    g3 = np.linalg.norm(chart.reduced_disturbance(theta, np.asarray(result["tau_d"][:, 0], dtype=float)), axis=-1)
    pi = float(c.attenuation)
    dist_term = float(pi**2 * trapezoid(g3 * g3, x=t))
    rhs = r_term + chi_term + dist_term
    ok = bool(result.success[0])
    nan = float("nan")
    return {
        "lhs": lhs if ok else nan,
        "rhs": rhs if ok else nan,
        "r_term": r_term if ok else nan,
        "chi_term": chi_term if ok else nan,
        "disturbance_term": dist_term if ok else nan,
        "ratio": lhs / rhs if ok and rhs > 0 else nan,
        "holds": bool(ok and lhs <= rhs),
        "P": P.tolist(),
        "attenuation": pi,
        "r0_norm": float(np.linalg.norm(r0)),
    }


#: Two numbers closer than this (relative to the larger) are indistinguishable: a claim
#: resting on such a difference is not supported, whichever way the last digits fall.
TIE_RTOL = 0.01
TIE = "tie"


def _verdict(checks: Sequence[bool | str | None]) -> str:
    if not checks or any(c is None for c in checks):
        return "not evaluated"
    if all(c is True for c in checks):
        return "holds"
    if all(c == TIE for c in checks):
        return "no measurable difference"
    if not any(c is True for c in checks):
        return "does not hold"
    return "partly"


def _less(a: float, b: float) -> bool | str | None:
    """a < b (True/False); :data:`TIE` when they differ by at most TIE_RTOL; None when either is NaN.

    Infinities (a time that never comes, e.g. a run that never settles) compare as numbers:
    ``_less(5.0, inf)`` is True. Two equal infinities are a :data:`TIE` (neither run gets
    there: no measurable difference). The result is a bool *or* a string: test it with
    ``is True``, never by truthiness (``TIE`` is truthy).
    """
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return None
    if math.isinf(a) or math.isinf(b):  # the relative tie test below would read inf <= inf
        return TIE if a == b else bool(a < b)
    if abs(a - b) <= TIE_RTOL * max(abs(a), abs(b)):
        return TIE
    return bool(a < b)


def _word(ok: bool | str | None, yes: str, no: str) -> str:
    """How a comparison reads in the evidence lines."""
    if ok is None:
        return "n/a"
    if ok == TIE:
        return f"indistinguishable (within {100 * TIE_RTOL:g} %)"
    return yes if ok else no


def _g(x: float, digits: int = 4) -> str:
    """A number for prose: 4 significant digits, ∞ and "n/a" spelled out."""
    x = float(x)
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "∞ (never)" if x > 0 else "−∞"
    return f"{x:.{digits}g}"


def _claims(table: dict, meas: dict, hinf: dict, derivative: dict) -> list[dict]:
    """The paper's qualitative claims, each with its measure, the numbers and a verdict."""
    E, D, P = "ntsmc", "proposed_delta0", "proposed"
    nan = float("nan")
    L = lambda key, ch: table.get(key, {}).get(f"l2_{ch}", nan)  # noqa: E731
    M = lambda key, m: meas.get(key, {}).get(m, nan)  # noqa: E731
    chans = (("y", "χ̄₁", "m"), ("theta", "χ̄₂", "rad"))
    band = DEFAULT_BAND
    t_s = meas[P]["settle_window_s"] if P in meas else float("nan")
    claims = []

    # (a) Table 1: the proposed controller has the lowest L² in both channels.
    checks, lines = [], []
    for ch, sym, unit in chans:
        for other in (E, D):
            ok = _less(L(P, ch), L(other, ch))
            checks.append(ok)
            lines.append(f"L²[{sym}]: proposed {_g(L(P, ch))} {unit} vs {SHORT_NAMES[other]} "
                         f"{_g(L(other, ch))} {unit} — {_word(ok, 'lower', 'not lower')}")
    claims.append({"id": "a", "claim": "The proposed controller has the lowest L² norm of the position tracking "
                   "errors, in both channels.", "source": "Table 1 and the text around it",
                   "measure": "L² norm (5.1) of χ̄₁ and χ̄₂ over the whole horizon; four comparisons.",
                   "evidence": lines, "verdict": _verdict(checks)})

    # (b) Figures 1–2: Δ = 0 is worse than the proposed controller and fluctuates more.
    checks, lines = [], []
    for ch, sym, unit in chans:
        ok = _less(L(P, ch), L(D, ch))
        checks.append(ok)
        lines.append(f"L²[{sym}]: Δ = 0 {_g(L(D, ch))} {unit} vs proposed {_g(L(P, ch))} {unit} — "
                     f"{_word(ok, 'worse', 'not worse')}")
    for ch, sym, unit in chans:
        ok = _less(M(P, f"fluct_{ch}"), M(D, f"fluct_{ch}"))
        checks.append(ok)
        lines.append(f"fluctuation of {sym}̇ (RMS of the velocity error, t ≥ {_g(t_s)} s): Δ = 0 "
                     f"{_g(M(D, f'fluct_{ch}'))} vs proposed {_g(M(P, f'fluct_{ch}'))} {unit}/s — "
                     f"{_word(ok, 'more', 'not more')}")
    claims.append({"id": "b", "claim": "Without the H∞ term (Δ = 0) the errors are larger and fluctuate much more.",
                   "source": "Section 5, on Figures 1 and 2",
                   "measure": "L² in both channels, and fluctuation = RMS of the velocity tracking error χ̄̇ after the "
                   f"settling window t ≥ t_s (t_s = {_g(t_s)} s); four comparisons.",
                   "evidence": lines, "verdict": _verdict(checks)})

    # (c) Figures 1–2: fewer fluctuations than the existing controller.
    checks, lines = [], []
    for ch, sym, unit in chans:
        ok = _less(M(P, f"fluct_{ch}"), M(E, f"fluct_{ch}"))
        checks.append(ok)
        lines.append(f"fluctuation of {sym}̇ (t ≥ {_g(t_s)} s): proposed {_g(M(P, f'fluct_{ch}'))} vs existing "
                     f"{_g(M(E, f'fluct_{ch}'))} {unit}/s — {_word(ok, 'fewer', 'not fewer')}")
    claims.append({"id": "c", "claim": "The proposed controller's errors converge with fewer fluctuations than the "
                   "existing controller's.", "source": "Section 5, on Figures 1 and 2",
                   "measure": "fluctuation as in (b); two comparisons.", "evidence": lines, "verdict": _verdict(checks)})

    # (d) Figure 3 and the conclusions: less time to reach the trajectory.
    checks, lines = [], []
    for ch, sym, unit in chans:
        k = 0 if ch == "y" else 1
        for m, what in (("reach", "first enters"), ("settle", "stays in")):
            ok = _less(M(P, f"{m}_{ch}"), M(E, f"{m}_{ch}"))
            checks.append(ok)
            lines.append(f"time at which |{sym}| {what} ±{band[k]:g} {unit}: proposed {_g(M(P, f'{m}_{ch}'))} s vs "
                         f"existing {_g(M(E, f'{m}_{ch}'))} s — {_word(ok, 'sooner', 'not sooner')}")
    claims.append({"id": "d", "claim": "The proposed controller reaches the desired trajectory in less time than the "
                   "existing controller (shorter reaching time).", "source": "Section 5 on Figure 3; Section 6",
                   "measure": f"reaching time = first time |χ̄_i| ≤ band_i; settling time = time after which |χ̄_i| "
                   f"stays ≤ band_i; band = ({band[0]:g} m, {band[1]:g} rad); four comparisons against NTSMC.",
                   "evidence": lines, "verdict": _verdict(checks)})

    # (e) Table 1's ordering: the existing controller beats Δ = 0.
    checks, lines = [], []
    for ch, sym, unit in chans:
        ok = _less(L(E, ch), L(D, ch))
        checks.append(ok)
        lines.append(f"L²[{sym}]: existing {_g(L(E, ch))} {unit} vs Δ = 0 {_g(L(D, ch))} {unit} — "
                     f"{_word(ok, 'lower', 'not lower')}")
    claims.append({"id": "e", "claim": "The existing controller has a lower L² than the proposed controller with "
                   "Δ = 0 (Table 1's middle row is its worst).", "source": "Table 1",
                   "measure": "L² in both channels; two comparisons.", "evidence": lines, "verdict": _verdict(checks)})

    # (f) Section 3.3: the H∞ term gives less chattering.
    ok = _less(M(P, "tv_total"), M(D, "tv_total"))
    lines = [f"total variation of the wheel torques, TV[τ_R] + TV[τ_L]: proposed {_g(M(P, 'tv_total'))} N·m vs "
             f"Δ = 0 {_g(M(D, 'tv_total'))} N·m — {_word(ok, 'less', 'not less')}",
             f"(for reference, existing controller: {_g(M(E, 'tv_total'))} N·m)"]
    claims.append({"id": "f", "claim": "The H∞ term gives less chattering in the control input.",
                   "source": "Section 3.3", "measure": "total variation Σ|τ_{n+1} − τ_n| of both wheel torques over "
                   "the horizon (grid-dependent; all runs share h); one comparison, proposed against Δ = 0.",
                   "evidence": lines, "verdict": _verdict([ok])})

    # (g) eq. (3.9): the H∞ tracking performance holds on the proposed run.
    checks, lines = [], []
    forms = (("proposed", derivative["scenario_form"]), (derivative.get("other_key"), derivative["other_form"]))
    for key, form in forms:
        h = hinf.get(key) if key else None
        if h is None or math.isnan(h["lhs"]):
            checks.append(None)
            lines.append(f"{form} derivative: the run did not complete")
            continue
        checks.append(bool(h["holds"]))
        lines.append(f"{form} derivative: left ∫χ̄ᵀPχ̄ dt = {_g(h['lhs'])}; right = {_g(h['rhs'])} "
                     f"(rᵀ(0)M̄(0)r(0) = {_g(h['r_term'])}, χ̄ᵀ(0)Qχ̄(0) = {_g(h['chi_term'])}, "
                     f"π²∫‖g₃‖² dt = {_g(h['disturbance_term'])}); left/right = {_g(h['ratio'])} — "
                     f"{'holds' if h['holds'] else 'violated'}")
    claims.append({"id": "g", "claim": "The closed loop satisfies the H∞ tracking performance (3.9).",
                   "source": "Section 3.3, eq. (3.9); Theorem 4.1",
                   "measure": "both sides of (3.9) on the proposed run, P = QA/2, π = attenuation level, g₃ = ‖Tᵀτ_d‖, "
                   "with each initial form of D^(α+1) (the raw form's r(0) inflates the right side, see §5.5); two "
                   "comparisons.",
                   "evidence": lines, "verdict": _verdict(checks)})
    return claims


def _explanations(table: dict, meas: dict, derivative: dict, scenario: Scenario, claims: list[dict]) -> list[str]:
    """Plain remarks on what may explain claims that do not hold (computed from the runs and gains)."""
    notes = []
    verdicts = {c["id"]: c["verdict"] for c in claims}
    failing = [k for k, v in verdicts.items() if v in ("does not hold", "partly", "no measurable difference")]
    if not failing:
        return notes
    notes.append("The paper gives no gains, α, network settings, disturbance or initial errors (they are \"taken "
                 "from [24]\"); ours are stated in the scenario and chosen by one documented procedure for every "
                 "controller (docs/reproduction.md). The paper's ordering depends on such choices, which it does "
                 "not report.")
    prop, d0 = table.get("proposed"), table.get("proposed_delta0")
    if {"a", "b", "e", "f"} & set(failing) and prop and d0:
        c = scenario.controller
        p1, A, Q = np.array(c.P1, dtype=float), np.array(c.A, dtype=float), np.array(c.Q, dtype=float)
        share_r = 1.0 / (2.0 * c.attenuation**2 * p1)  # r/(2π²) against P₁r
        share_q = Q / (p1 * A)  # Qχ̄ against P₁Aχ̄, the part of P₁r that grows with χ̄
        diff = [abs(prop[f"l2_{ch}"] - d0[f"l2_{ch}"]) / prop[f"l2_{ch}"] for ch in ("y", "theta")]
        notes.append(f"The H∞ term Δ = Qχ̄ + r/(2π²) is small beside P₁r with these gains: r/(2π²) adds "
                     f"{100 * share_r[0]:.3g} % / {100 * share_r[1]:.3g} % (y / Θ channel) to P₁r, and Qχ̄ is "
                     f"{100 * share_q[0]:.3g} % / {100 * share_q[1]:.3g} % of P₁Aχ̄. Removing it (Δ = 0) changes L² by "
                     f"{100 * diff[0]:.3g} % (χ̄₁) and {100 * diff[1]:.3g} % (χ̄₂), so the comparisons between the "
                     "proposed controller and Δ = 0 are decided by small differences. The paper's large gap (Table 1: "
                     f"{PAPER_TABLE1['proposed_delta0']['l2_y']:g} m with Δ = 0 against "
                     f"{PAPER_TABLE1['proposed']['l2_y']:g} m with it) would need gains for which Δ is a large "
                     "part of the control.")
    P = meas.get("proposed")
    O = meas.get(derivative.get("other_key") or "", {})
    limit = scenario.actuator.torque_limit
    if P is not None and limit is not None and not math.isnan(P["saturated"]) and P["saturated"] > 0:
        form = derivative["scenario_form"]
        other_sat = O.get("saturated", float("nan"))
        line = (f"The proposed controller's commanded torque exceeds the {limit:g} N·m limit in "
                f"{100 * P['saturated']:.3g} % of the samples ({form} derivative; "
                f"{100 * other_sat:.3g} % with the {derivative['other_form']} form), so the actuator limit, "
                "not the control law, shapes those stretches of the run.")
        if scenario.controller.derivative.initial == "none":
            line += (f" With the raw derivative r(0) carries h^(−α−1)·χ̄(0): ‖r(0)‖ = {_g(P['r0'])} against "
                     f"{_g(O.get('r0', float('nan')))} with the initial-corrected form.")
        notes.append(line)
    other = derivative.get("other_key")
    if other and other in table and prop:
        b = table[other]
        notes.append(f"With the {derivative['other_form']} derivative the proposed controller gives L² = "
                     f"{_g(b['l2_y'])} m / {_g(b['l2_theta'])} rad (scenario's form: {_g(prop['l2_y'])} m / "
                     f"{_g(prop['l2_theta'])} rad); see the derivative check (§5.1).")
    for key in ("proposed_integer", "proposed_no_nn"):
        if key in table and prop:
            row = table[key]
            if _less(row["l2_y"], prop["l2_y"]) is True and _less(row["l2_theta"], prop["l2_theta"]) is True:
                what = "integer-order surface" if key == "proposed_integer" else "controller without the network"
                notes.append(f"The ablation with the {what} has a lower L² in both channels ({_g(row['l2_y'])} m / "
                             f"{_g(row['l2_theta'])} rad) than the full proposed controller: in this scenario that "
                             f"piece does not help tracking.")
    return notes


def scenario_comments(text: str) -> dict[str, str]:
    """Every key of a scenario TOML, in file order, with its trailing ``# comment`` ("" if none).

    A ``[table]`` header appears only when it carries a comment; ``[[array]]`` entries are
    numbered (``disturbance.terms.0.kind``).
    """
    comments: dict[str, str] = {}
    prefix = ""
    counts: dict[str, int] = {}
    for raw in text.splitlines():
        line, comment = _split_comment(raw)
        line = line.strip()
        if not line:
            continue
        if line.startswith("[["):
            name = line.strip("[] ")
            counts[name] = counts.get(name, -1) + 1
            prefix = f"{name}.{counts[name]}"
            if comment:
                comments[prefix] = comment
        elif line.startswith("["):
            prefix = line.strip("[] ")
            if comment:
                comments[prefix] = comment
        elif "=" in line:
            key = line.split("=", 1)[0].strip()
            comments[f"{prefix}.{key}" if prefix else key] = comment
    return comments


def scenario_notes(text: str) -> list[dict]:
    """The free-standing comment paragraphs of a scenario TOML, each with the section it precedes.

    The file's opening paragraph is ``section`` "" ; a paragraph just before ``[controller]``
    is ``section`` "controller".
    """
    notes: list[dict] = []
    block: list[str] = []
    for raw in text.splitlines():
        stripped = raw.strip()
        if stripped.startswith("#"):
            block.append(stripped.lstrip("#").strip())
            continue
        if block:
            line, _ = _split_comment(stripped)
            section = line.strip().strip("[] ") if line.strip().startswith("[") else ""
            notes.append({"section": section, "text": " ".join(x for x in block if x)})
            block = []
    if block:
        notes.append({"section": "", "text": " ".join(x for x in block if x)})
    return notes


def _split_comment(line: str) -> tuple[str, str]:
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return line[:i], line[i + 1:].strip()
    return line, ""


def _scenario_text(source: str | os.PathLike) -> str | None:
    path = Path(source)
    if path.is_file():
        return path.read_text(encoding="utf-8")
    candidate = resources.files("fosmc") / "scenarios" / f"{source}.toml"
    return candidate.read_text(encoding="utf-8") if candidate.is_file() else None


def _format_value(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    return str(value)


def scenario_choices(scenario: Scenario, text: str | None, overrides: Mapping[str, Any] | None = None) -> list[dict]:
    """Every commented value of the scenario TOML: path, value used, and the reason given there."""
    if not text:
        return []
    rows = []
    overrides = dict(overrides or {})
    for path, reason in scenario_comments(text).items():
        try:
            value = get_path(scenario, path)
        except Exception:
            continue
        if path in ("name", "description"):
            continue
        if isinstance(value, dict):
            value = "(section)"  # a table: the reason covers the whole section
        note = " (quick mode)" if path in overrides else ""
        rows.append({"path": path, "value": _format_value(value) + note, "reason": reason})
    return rows


def analyse(
    specs: Sequence[RunSpec],
    base: Scenario,
    results: Mapping[str, Result],
    outcomes: Mapping[str, RunOutcome],
    *,
    quick: bool,
    source: str = "paper",
    scenario_text: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict:
    """Everything the tables and the report show, as one JSON-compatible dict (NaN for failed runs)."""
    by_key = {s.key: s for s in specs}
    nan = float("nan")
    limit = base.actuator.torque_limit
    table: dict[str, dict] = {}
    meas: dict[str, dict] = {}
    for spec in specs:
        res = results.get(spec.key)
        if res is None or not res.all_success:  # a failed run: no metric (they would be NaN anyway)
            table[spec.key] = {k: nan for k, _, _ in TABLE_COLUMNS}
            continue
        s = summary(res)
        table[spec.key] = {k: float(s[k][0]) for k, _, _ in TABLE_COLUMNS}
        if spec.group in ("main", "derivative"):
            meas[spec.key] = measures(res, limit)

    def row(key: str) -> dict:
        spec, out = by_key[key], outcomes.get(key)
        entry = {"key": key, "controller": spec.controller, "label": spec.label, **table[key],
                 "success": bool(out.success) if out else False, "message": out.message if out else "not run"}
        return entry

    rows = []
    for key in MAIN_CONTROLLERS:
        entry = row(key)
        entry["paper_l2_y"] = PAPER_TABLE1[key]["l2_y"]
        entry["paper_l2_theta"] = PAPER_TABLE1[key]["l2_theta"]
        rows.append(entry)

    # Derivative forms
    initial = base.controller.derivative.initial
    other_key = next((s.key for s in specs if s.group == "derivative"), None)
    derivative = {"scenario_form": _form_name(initial), "scenario_initial": initial,
                  "other_form": _form_name(_other_initial(initial)), "other_key": other_key, "rows": []}

    # H∞ inequality on the proposed-family runs that record r, τ_d and χ
    hinf: dict[str, dict] = {}
    for key in ("proposed", other_key, "proposed_delta0"):
        if key and key in results and "tau_d" in results[key] and results[key].all_success:
            hinf[key] = hinf_inequality(results[key], by_key[key].scenario(base))
    for key, form in (("proposed", derivative["scenario_form"]), (other_key, derivative["other_form"])):
        if key is None:
            continue
        m = meas.get(key, {})
        res = results.get(key)
        peak_cmd = float(np.max(np.abs(res["tau_command"][:, 0]))) if res is not None and res.success[0] else nan
        derivative["rows"].append({"key": key, "form": form, **table[key], "peak_command": peak_cmd,
                                   "r0": m.get("r0", nan), "saturated": m.get("saturated", nan),
                                   "hinf_ratio": hinf.get(key, {}).get("ratio", nan)})

    ablations = [{"key": k, "label": by_key[k].label, **table[k]}
                 for k in ("proposed", "proposed_delta0", "proposed_integer", "proposed_no_nn") if k in by_key]

    timestep = []
    for spec in specs:
        if spec.group != "timestep":
            continue
        key = spec.controller
        a, b = table[key], table[spec.key]
        rel = [abs(b[f"l2_{c}"] - a[f"l2_{c}"]) / a[f"l2_{c}"] if a[f"l2_{c}"] > 0 else nan for c in ("y", "theta")]
        ok = None if any(math.isnan(x) for x in rel) else bool(max(rel) <= STEP_TOLERANCE)
        timestep.append({"key": key, "label": PAPER_LABELS.get(key, key), "h": base.time.step,
                         "l2_y_h": a["l2_y"], "l2_theta_h": a["l2_theta"], "l2_y_h2": b["l2_y"],
                         "l2_theta_h2": b["l2_theta"], "rel_y": rel[0], "rel_theta": rel[1], "passes": ok})

    integ = {}
    rk45 = next((s for s in specs if s.key == "proposed_rk45"), None)
    if rk45 is not None:
        rk4_key = "proposed_rk4_short" if "proposed_rk4_short" in by_key else "proposed"
        a, b = results.get(rk4_key), results.get("proposed_rk45")
        horizon = rk45.scenario(base).time.final
        entry = {"rk4_key": rk4_key, "horizon_s": horizon, "full_horizon": math.isclose(horizon, base.time.final),
                 "l2_y_rk4": table[rk4_key]["l2_y"], "l2_theta_rk4": table[rk4_key]["l2_theta"],
                 "l2_y_rk45": table["proposed_rk45"]["l2_y"], "l2_theta_rk45": table["proposed_rk45"]["l2_theta"],
                 "rtol": rk45.scenario(base).time.rtol, "atol": rk45.scenario(base).time.atol,
                 "wall_rk4_s": outcomes[rk4_key].wall_time_s if rk4_key in outcomes else nan,
                 "wall_rk45_s": outcomes["proposed_rk45"].wall_time_s if "proposed_rk45" in outcomes else nan}
        if a is not None and b is not None and a.success[0] and b.success[0]:
            entry["max_chi_diff"] = [float(v) for v in np.max(np.abs(a["chi"][:, 0] - b["chi"][:, 0]), axis=0)]
            entry["max_tau_diff"] = float(np.max(np.abs(a["tau"][:, 0] - b["tau"][:, 0])))
        else:
            entry["max_chi_diff"], entry["max_tau_diff"] = [nan, nan], nan
        for ch in ("y", "theta"):
            ref = entry[f"l2_{ch}_rk4"]
            entry[f"rel_{ch}"] = abs(entry[f"l2_{ch}_rk45"] - ref) / ref if ref > 0 else nan
        integ = entry

    claims = _claims({k: table[k] for k in table}, meas, hinf, derivative)
    explanations = _explanations(table, meas, derivative, base, claims)
    complete = all(o.success for o in outcomes.values()) and len(outcomes) == len(specs)
    runs = []
    for spec in specs:
        scn = spec.scenario(base)
        out = outcomes.get(spec.key)
        runs.append({"key": spec.key, "controller": spec.controller, "group": spec.group, "label": spec.label,
                     "overrides": dict(spec.overrides), "final_s": scn.time.final, "step_s": scn.time.step,
                     "integrator": scn.time.integrator,
                     "derivative": (_form_name(scn.controller.derivative.initial)
                                    if spec.controller in ("proposed", "proposed_delta0", "proposed_no_nn") else "—"),
                     "success": bool(out.success) if out else False, "message": out.message if out else "not run",
                     "wall_time_s": out.wall_time_s if out else nan,
                     "cpu_time_s": out.cpu_time_s if out else nan})
    return {
        "title": "Reproduction of Kumar & Chaudhary (2025), Section 5: Table 1 and Figures 1–5",
        "mode": "quick" if quick else "full",
        "complete": complete,
        "fosmc_version": __version__,
        "scenario": {
            "source": str(source), "name": base.name, "description": base.description, "seed": base.seed,
            "final_s": base.time.final, "step_s": base.time.step, "integrator": base.time.integrator,
            "alpha": base.controller.alpha, "derivative_method": base.controller.derivative.method,
            "derivative_initial": initial, "derivative_form": _form_name(initial),
            "torque_limit": limit, "band": list(DEFAULT_BAND),
        },
        "choices": scenario_choices(base, scenario_text, overrides),
        "scenario_notes": scenario_notes(scenario_text) if scenario_text else [],
        "table1": rows,
        "runs": runs,
        "table_all": {k: table[k] for k in table},
        "measures": meas,
        "claims": claims,
        "explanations": explanations,
        "checks": {"derivative": derivative, "ablations": ablations, "timestep": timestep, "integrator": integ,
                   "hinf": hinf, "step_tolerance": STEP_TOLERANCE},
        "failed": [{"key": k, "message": o.message} for k, o in outcomes.items() if not o.success],
    }


# ============================================================================ writing
def write_tables(folder: Path, analysis: dict) -> list[Path]:
    """``table1.md``, ``table1.csv``, ``table1.json`` from ``analysis`` (full-precision numbers in CSV/JSON)."""
    from fosmc.report import table1_csv, table1_markdown

    payload = {
        "title": "Table 1. L²-norm (5.1) for position tracking errors, with control effort",
        "mode": analysis["mode"],
        "complete": analysis["complete"],
        "scenario": analysis["scenario"]["name"],
        "final_s": analysis["scenario"]["final_s"],
        "step_s": analysis["scenario"]["step_s"],
        "derivative": analysis["scenario"]["derivative_form"],
        "columns": {k: {"label": label, "unit": unit} for k, label, unit in TABLE_COLUMNS},
        "rows": analysis["table1"],
    }
    paths = [folder / "table1.md", folder / "table1.csv", folder / "table1.json"]
    atomic_write_text(paths[0], table1_markdown(analysis))
    atomic_write_text(paths[1], table1_csv(analysis))
    atomic_write_text(paths[2], json.dumps(_jsonable(payload), indent=2, ensure_ascii=False) + "\n")
    return paths


def draw_figures(runs: str | os.PathLike, folder: str | os.PathLike, note: str | None,
                 derivative: tuple[str, str, str | None], which: Sequence[int] = (0, 1, 2, 3, 4, 5)) -> dict[str, list[str]]:
    """Figures 1–5 (PNG and PDF) from the saved main runs that completed, and the derivative check (0).

    Loads the series from ``runs`` (so it can run in a worker as soon as they are saved) and
    writes into ``folder``. ``derivative`` is (scenario's form, other form, key of the other
    run); ``which`` picks the figures. Returns figure number (``"0"`` for the derivative
    check) → file names; a figure whose runs did not complete is left out.
    """
    from fosmc import plots

    runs, folder = Path(runs), Path(folder)

    def load(key):
        if key is None or not (runs / f"{key}.json").is_file():
            return None
        res = Result.load(runs / key)
        return res if res.success[0] else None

    written: dict[str, list[str]] = {}
    numbers = [n for n in which if n != 0]
    if numbers:
        main = {k: r for k in MAIN_CONTROLLERS if (r := load(k)) is not None}
        draw = {1: plots.figure_position_errors, 2: plots.figure_velocity_errors, 3: plots.figure_position_tracking,
                4: plots.figure_velocity_tracking, 5: plots.figure_torques}
        if main:
            for n in numbers:
                written[str(n)] = [p.name for p in plots.save_figure(draw[n](main, note=note), folder / f"figure{n}")]
    if 0 in which:
        scenario_form, other_form, other_key = derivative
        proposed, other = load("proposed"), load(other_key)
        if proposed is not None and other is not None:
            fig = plots.figure_derivative_check({scenario_form: proposed, other_form: other}, note=note)
            written["0"] = [p.name for p in plots.save_figure(fig, folder / "check_derivative")]
    return written


def publish(tmp: Path, out: Path) -> None:
    """Move the finished folder ``tmp`` to ``out``, replacing an older ``out``.

    Two renames on the same file system: ``out`` → hidden ``.<name>.old-*``, ``tmp`` → ``out``;
    then the old folder is deleted. If the process dies between the renames, the previous
    results survive in the hidden folder; a reader never sees a mixture of old and new files.
    """
    old = None
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        old.rmdir()
        os.replace(out, old)
    try:
        os.replace(tmp, out)
    except BaseException:
        if old is not None:
            os.replace(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@dataclass
class Reproduction:
    """What :func:`reproduce` made: the folder, the analysis, and whether every run completed."""

    folder: Path
    analysis: dict
    complete: bool
    wall_time_s: float

    @property
    def failed(self) -> list[dict]:
        return self.analysis["failed"]


def reproduce(
    out: str | os.PathLike = "results/paper",
    *,
    scenario: str | os.PathLike = "paper",
    quick: bool = False,
    workers: int = 2,
    integrator_final: float | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    on_plan: Callable[[list[RunSpec], Scenario], None] | None = None,
    settings: Mapping[str, Any] | None = None,
) -> Reproduction:
    """Run the reproduction and write the result folder ``out`` atomically.

    Parameters
    ----------
    out : path
        Result folder (replaced as a whole at the end).
    scenario : str or path
        A shipped scenario name or a TOML file (default ``paper``).
    quick : bool
        :data:`QUICK_FINAL` horizon and fewer extras, labelled "quick" in every output.
    workers : int
        Worker processes (1 = in this process). The numbers do not depend on it. Workers are
        *spawned*, so a script calling this with ``workers`` > 1 needs the usual
        ``if __name__ == "__main__":`` guard (the ``fosmc`` command has it).
    integrator_final : float, optional
        Horizon of the RK4/RK45 comparison (default: the whole horizon; quick:
        :data:`QUICK_INTEGRATOR_FINAL`, 0.5 s).
    progress : callable, optional
        ``progress(key, done, total)`` while the runs go.
    on_plan : callable, optional
        Called with the run list and the base scenario before the runs start.
    settings : mapping, optional
        Dotted path -> value applied to the scenario first (``fosmc reproduce --set``).

    Returns
    -------
    Reproduction
        ``complete`` is False when any run failed; the folder is written all the same.
    """
    t0 = time.perf_counter()
    out = Path(out)
    base = load_scenario(scenario)
    if settings:  # --set PATH=VALUE on the command line
        base = apply_overrides(base, dict(settings))
    overrides = {"time.final": QUICK_FINAL} if quick and base.time.final > QUICK_FINAL else {}
    if overrides:
        base = apply_overrides(base, overrides)
    specs = plan_runs(base, quick=quick, integrator_final=integrator_final)
    if on_plan is not None:
        on_plan(specs, base)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        phases: dict[str, float] = {}
        mark = time.perf_counter()

        def lap(name: str) -> None:
            nonlocal mark
            now = time.perf_counter()
            phases[name] = now - mark
            mark = now

        initial = base.controller.derivative.initial
        other_key = next((sp.key for sp in specs if sp.group == "derivative"), None)
        derivative = (_form_name(initial), _form_name(_other_initial(initial)), other_key)
        note = f"QUICK: {base.time.final:g} s horizon" if quick else None
        # One job per figure, each started as soon as its runs are saved: they fill the workers
        # while the remaining runs go on.
        args = (str(tmp / "runs"), str(tmp), note, derivative)
        jobs = [Followup(f"figure{n}", MAIN_CONTROLLERS, draw_figures, (*args, (n,))) for n in range(1, 6)]
        if other_key is not None:
            jobs.append(Followup("figure0", ("proposed", other_key), draw_figures, (*args, (0,))))
        extra: dict[str, Any] = {}
        outcomes = run_all(specs, base, tmp / "runs", workers=workers, progress=progress, followups=jobs,
                           results=extra)
        figures: dict[str, list[str]] = {}
        for job in jobs:
            drawn = extra.get(job.key)
            if isinstance(drawn, BaseException):
                raise drawn
            figures.update(drawn or {})
        figures = dict(sorted(figures.items()))
        lap("simulations and figures")
        results = {k: Result.load(tmp / "runs" / k) for k, o in outcomes.items() if o.path is not None}
        analysis = analyse(specs, base, results, outcomes, quick=quick, source=str(scenario),
                           scenario_text=_scenario_text(scenario), overrides=overrides)
        lap("analysis")
        analysis["timing"] = {"workers": int(workers), "cpu_count": os.cpu_count(), "phases_s": phases}
        atomic_write_text(tmp / "scenario.toml", base.to_toml())
        analysis["figures"] = figures
        write_tables(tmp, analysis)
        from fosmc.report import write_report

        analysis["timing"]["total_s"] = time.perf_counter() - t0
        write_report(tmp, analysis)
        publish(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Reproduction(out, analysis, bool(analysis["complete"]), time.perf_counter() - t0)
