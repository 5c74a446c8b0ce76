"""Closed-loop cost: one 20 s run of the paper scenario, one controller step, and where the time goes.

Targets (issue "closed-loop"): a 20 s run at h = 1 ms with the proposed controller and the
"fast" derivative in ≤ 0.5 s wall on this 2-core machine, and one controller step ≤ 20 µs.
"""

from __future__ import annotations

import statistics
import time
import timeit

import numpy as np

from fosmc.config import load_scenario
from fosmc.controllers import CONTROLLERS, Measurement, build_controller
from fosmc.problem import Problem
from fosmc.simulate import simulate


def _median(fn, number: int, repeats: int = 7) -> float:
    """Median seconds per call over ``repeats`` timings of ``number`` calls."""
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeats)) / number


def _components(scenario, batch: int) -> list[tuple[str, float]]:
    problem = Problem.from_scenarios([scenario] * batch)
    x = problem.x0.copy()
    chi, chi_dot = problem.chart.from_state(x, check=False)
    ref = problem.reference.sample(0.5).batched(batch)
    meas = Measurement(chi, chi_dot)
    tau = np.full((batch, 2), 0.1)
    held = problem.plant.held(tau)
    d = problem.disturbance.sample_grid(np.array([0.5]))[0]
    n = 20000 if batch == 1 else 500
    rows = []
    for name in CONTROLLERS:
        ctrl = build_controller(name, [scenario] * batch)
        state = ctrl.init(batch, meas, ref)
        rows.append((f"controller step: `{name}`", _median(lambda: ctrl.step(0.5, meas, ref, state), n)))
    rows += [
        ("plant right-hand side (one RK stage)", _median(lambda: held(0.5, x, d), n)),
        ("RK4 step (4 stages + combination)", _median(lambda: problem.integrator.step(lambda s, y: held(s, y, d), 0.5, x, 1e-3), n)),
        ("held torque: `plant.held(tau)`", _median(lambda: problem.plant.held(tau), n)),
        ("measurement: `chart.from_state`", _median(lambda: problem.chart.from_state(x, check=False), n)),
        ("reference sample", _median(lambda: problem.reference.sample(0.5).batched(batch), n)),
        ("torque map: `chart.wheel_torques`", _median(lambda: problem.chart.wheel_torques(chi[:, 1], tau), n)),
        ("disturbance, direct call", _median(lambda: problem.disturbance(0.5), n)),
    ]
    return rows


def run() -> str:
    scenario = load_scenario("paper")
    lines = ["## closed loop — `fosmc.simulate` on the paper scenario", ""]
    lines.append(
        f"Paper scenario: h = {scenario.time.step * 1e3:g} ms, T = {scenario.time.final:g} s "
        f"({scenario.time.n_steps} control periods), RK4, friction, 3 disturbance terms, "
        f"derivative `{scenario.controller.derivative.method}` / `{scenario.controller.derivative.initial}`."
    )
    lines.append("")
    # Whole runs.
    simulate(scenario.replace({"time.final": 0.5}), "proposed")  # warm caches and imports
    rows = []
    for name in ("proposed", "ntsmc"):
        for record in (("error", "tau"), None):
            walls = []
            for _ in range(3):
                t0 = time.perf_counter()
                simulate(scenario, name, record=record)
                walls.append(time.perf_counter() - t0)
            rows.append((name, "error, tau" if record else "all series (default)", statistics.median(walls)))
    lines += ["### One 20 s run, B = 1 (median of 3)", "", "| controller | recorded | wall | per control period |", "|---|---|---|---|"]
    for name, rec, wall in rows:
        lines.append(f"| `{name}` | {rec} | {wall:.2f} s | {wall / scenario.time.n_steps * 1e6:.0f} µs |")
    lines.append("")
    # Batches: the same loop amortised over runs.
    lines += ["### The same run in batches (proposed, error and tau recorded, one process)", "",
              "| batch B | wall | per run | per run-step |", "|---|---|---|---|"]
    short = scenario.replace({"time.final": 5.0})
    for B in (1, 16, 64, 256):
        t0 = time.perf_counter()
        simulate([short] * B, "proposed", record=("error", "tau"))
        wall = (time.perf_counter() - t0) * 4.0  # scaled to the 20 s horizon
        lines.append(f"| {B} | {wall:.2f} s | {wall / B:.3f} s | {wall / B / scenario.time.n_steps * 1e6:.2f} µs |")
    lines += ["", "(5 s runs, scaled ×4 to the 20 s horizon.)", ""]
    # Components.
    for batch in (1, 256):
        comps = _components(scenario, batch)
        lines += [f"### Per-call cost, B = {batch} (median)", "", "| part | per call |", "|---|---|"]
        lines += [f"| {label} | {sec * 1e6:.2f} µs |" for label, sec in comps]
        lines.append("")
    lines += [
        "### Why a single run misses its target",
        "",
        "Each control period makes roughly 300 numpy calls (the plant right-hand side alone is ~25 per RK4 stage, "
        "four stages per period; the proposed controller ~40; measurement, torque map, limits and recording the "
        "rest), and a numpy call costs ~0.3–0.5 µs on this machine whatever the array size. At B = 1 that "
        "overhead is the whole cost; batches spread it over B runs (the table above). The hot path keeps every "
        "array contiguous with constants broadcast to the batch once, and avoids BLAS reductions so that a run "
        "gives the same bits alone or in any batch. Reaching 0.5 s for one run would take a compiled kernel "
        "(e.g. numba) for the plant and controllers, which this project has not added as a dependency.",
        "",
    ]
    one_run = next(w for n, r, w in rows if n == "proposed" and r.startswith("error"))
    step = next(sec for label, sec in _components(scenario, 1) if label == "controller step: `proposed`")
    lines += [
        "### Targets",
        "",
        "| target | measured | status |",
        "|---|---|---|",
        f"| 20 s proposed run ≤ 0.5 s wall | {one_run:.2f} s | {'met' if one_run <= 0.5 else f'missed: {one_run / 0.5:.1f}× the target'} |",
        f"| one controller step ≤ 20 µs | {step * 1e6:.1f} µs | {'met' if step <= 20e-6 else f'missed: {step / 20e-6:.1f}× the target'} |",
        "",
    ]
    return "\n".join(lines)
