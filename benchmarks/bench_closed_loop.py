"""Closed-loop cost on the compiled kernels: one 20 s paper run beside its peers, batches,
a compiled plug-in beside a shipped controller, one controller step from Python, where a
run's time goes, and the compile cost.

Targets (issue 17): one 20 s paper run (proposed, ``fast``) ≤ 20 ms after compile; a batch of
B = 256 × 20 s runs recording error and τ ≤ 0.7 µs per run-step on one core and ≤ 0.35 µs on
two threads, with the default recording ≤ 0.9 µs; the compiled plug-in PD of
``examples/compiled_controller.py`` ≤ 1.3 × NTSMC's time on the same run. Earlier (issue 9):
one controller ``step`` from Python ≤ 5 µs; the first run on a fresh install (compilation
included) no slower than before (~30 s).

The machine is shared: every wall time is reported beside the CPU time of this process
(``time.process_time``), which other processes inflate much less.

Peers (``benchmarks/peers.py``): the same loop as a plain script with scipy's ``solve_ivp``
per control period and with python-control's ``input_output_response`` per period (run on
1 s, scaled ×20). With ``FOSMC_BASELINE_PYTHON`` pointing at the interpreter of an install
of the numpy implementation (b60ea09), its 20 s run is timed in the same benchmark run too.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from fosmc.config import load_scenario
from fosmc.controllers import CONTROLLERS, Measurement, build_controller
from fosmc.problem import Problem
from fosmc.simulation import simulate

HERE = Path(__file__).resolve().parent


def _median(fn, number: int, repeats: int = 7) -> float:
    """Median seconds per call over ``repeats`` timings of ``number`` calls."""
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeats)) / number


def _wall(fn, repeats: int) -> float:
    return _timed(fn, repeats)[0]


def _timed(fn, repeats: int) -> tuple[float, float]:
    """(median wall, median CPU of this process) of ``repeats`` calls, in s."""
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def _plugin():
    """The compiled PD of examples/compiled_controller.py, registered (its module imported by name)."""
    from fosmc.controllers import CONTROLLERS, register

    sys.path.insert(0, str(HERE.parent / "examples"))
    import compiled_controller

    if compiled_controller.SPEC.name not in CONTROLLERS:
        register(compiled_controller.SPEC)
    return compiled_controller.SPEC.name


def _breakdown(scenario) -> dict[str, float]:
    """Seconds of one 20 s run by part: the compiled loop, the time-only tables, and the
    setup and derivation steps around the loop (each timed by wrapping the function)."""
    import fosmc.loop.recording as R
    import fosmc.loop.tables as T
    import fosmc.simulation as S

    spent = dict.fromkeys(("tables", "problem", "controller", "derive"), 0.0)
    wrapped = {"tables": (T.BlockTables, "block"), "derive": (R, "derive"), "controller": (S, "build_controller")}
    originals = {key: getattr(owner, name) for key, (owner, name) in wrapped.items()}
    original_problem = S.Problem.__dict__["from_scenarios"]  # the classmethod itself, restored as it was

    def timer(key, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            spent[key] += time.perf_counter() - t0
            return out
        return timed

    for key, (owner, name) in wrapped.items():
        setattr(owner, name, timer(key, originals[key]))
    S.Problem.from_scenarios = staticmethod(timer("problem", S.Problem.from_scenarios))
    try:
        t0 = time.perf_counter()
        res = simulate(scenario, "proposed", record=("error", "tau"))
        spent["total"] = time.perf_counter() - t0
        spent["loop"] = res.metadata["wall_time_s"]
    finally:
        for key, (owner, name) in wrapped.items():
            setattr(owner, name, originals[key])
        S.Problem.from_scenarios = original_problem
    spent["kernel"] = spent["loop"] - spent["tables"]
    spent["other"] = spent["total"] - spent["loop"] - spent["problem"] - spent["controller"] - spent["derive"]
    return spent


def _subprocess_wall(code: str, env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def _compile_cost() -> list[tuple[str, float]]:
    """First-ever compile (empty cache folder) and warm start, in fresh processes."""
    code = ("from fosmc.config import load_scenario; from fosmc.simulation import simulate; s = load_scenario('paper')"
            ".replace({'time.final': 0.1});\nfor c in ('proposed', 'ntsmc'): simulate(s, c)")
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        rows.append(("import + 0.1 s runs of `proposed` and `ntsmc`, empty cache (first-ever compile)",
                     _subprocess_wall(code, env)))
        rows.append(("the same, warm cache", statistics.median(_subprocess_wall(code, env) for _ in range(3))))
        with tempfile.TemporaryDirectory() as out:
            cli = [str(Path(sys.executable).with_name("fosmc")), "simulate", "paper", "--out", out + "/r",
                   "--no-plot", "-c", "proposed"]
            t0 = time.perf_counter()
            subprocess.run(cli, env=env, check=True, capture_output=True)
            rows.append(("`fosmc simulate paper -c proposed --no-plot` (20 s run, writes results), warm cache",
                         time.perf_counter() - t0))
            t0 = time.perf_counter()
            subprocess.run([cli[0], "--help"], env=env, check=True, capture_output=True)
            rows.append(("`fosmc --help`", time.perf_counter() - t0))
    return rows


class _PlainPython:
    """A controller seen only through the Python protocol (no compiled block): the
    Python-level driver's cost, with the shipped controller's compiled step inside."""

    def __new__(cls, inner):
        from fosmc.controllers import Controller

        class Plain(Controller):
            name, diagnostics = inner.name, inner.diagnostics

            def init(self, batch, measurement, reference):
                return inner.init(batch, measurement, reference)

            def step(self, t, measurement, reference, state):
                return inner.step(t, measurement, reference, state)

        return Plain(inner.h)


def run() -> str:
    load_before = os.getloadavg()
    pd = _plugin()  # before the scenario is loaded: its gain section [compiled_pd] is validated on load
    scenario = load_scenario("paper")
    N = scenario.time.n_steps
    simulate(scenario.replace({"time.final": 0.5}), "proposed")  # compile / load the cache first
    simulate(scenario.replace({"time.final": 0.5}), "ntsmc")
    lines = ["## closed loop — `fosmc.simulate` on the compiled kernels", ""]
    lines.append(f"Paper scenario: h = {scenario.time.step * 1e3:g} ms, T = {scenario.time.final:g} s ({N} control "
                 f"periods), RK4, friction, mismatch, 3 disturbance terms (sinusoid, step, 8-component noise), "
                 f"derivative `fast` / `none`. All numbers of this section come from one run of this module.")
    lines.append("")

    # ---- one run beside the peers
    simulate(scenario.replace({"time.final": 0.5}), pd)
    rows = []
    for name in ("proposed", "ntsmc", pd):
        for record in (("error", "tau"), None):
            wall, cpu = _timed(lambda: simulate(scenario, name, record=record), 5)
            rows.append((f"fosmc `{name}`" + (" (plug-in, examples/compiled_controller.py)" if name == pd else ""),
                         "error, tau" if record else "default (all series, x_d included)", wall, cpu))
    wall, cpu = _timed(lambda: simulate(scenario, _PlainPython(build_controller("proposed", scenario)),
                                        record=("error", "tau")), 3)
    rows.append(("fosmc, Python-level driver (`proposed` behind a plain-Python controller)", "error, tau", wall, cpu))
    rk45 = scenario.replace({"time.integrator": "rk45"})
    simulate(rk45.replace({"time.final": 0.1}), "proposed", record=("error",))
    rows.append(("fosmc `proposed`, RK45 compiled (Dormand–Prince, rtol 1e-9, atol 1e-11)", "error",
                 *_timed(lambda: simulate(rk45, "proposed", record=("error",)), 3)))
    from fosmc.integrators import RK45

    class ScipyRK45(RK45):
        pass

    short45 = Problem.from_scenarios(rk45.replace({"time.final": 1.0}))
    short45 = Problem(**{**short45.__dict__, "integrator": ScipyRK45(rtol=rk45.time.rtol, atol=rk45.time.atol)})
    wall, cpu = _timed(lambda: simulate(short45, "proposed", record=("error",)), 1)
    rows.append(("fosmc `proposed`, RK45 through scipy `solve_ivp` (Python-level driver)", "error (1 s, ×20)",
                 wall * 20, cpu * 20))
    peer_T = 1.0
    sys.path.insert(0, str(HERE))
    import peers

    for integ, label in (("scipy", "script: numpy controller + `solve_ivp` (RK45) per period"),
                         ("control", "script: numpy controller + python-control `input_output_response` per period")):
        wall, cpu = _timed(lambda: peers.run(scenario, peer_T, integ), 1)
        scale = scenario.time.final / peer_T
        rows.append((label, f"errors (run on {peer_T:g} s, ×{scale:g})", wall * scale, cpu * scale))
    baseline = os.environ.get("FOSMC_BASELINE_PYTHON")
    if baseline:
        code = ("import time; from fosmc.config import load_scenario; from fosmc.simulation import simulate; "
                "s = load_scenario('paper'); simulate(s.replace({'time.final': 0.5}), 'proposed'); "
                "t = time.perf_counter(); simulate(s, 'proposed', record=('error', 'tau')); "
                "print(time.perf_counter() - t)")
        out = subprocess.run([baseline, "-c", code], check=True, capture_output=True, text=True)
        rows.append(("fosmc b60ea09 (numpy hot path) `proposed`", "error, tau", float(out.stdout.strip()), float("nan")))
    ref = rows[0][2]
    lines += ["### One 20 s run, B = 1", "", "fosmc rows: median of 5 after compilation; peers: one run.", "",
              "| implementation | recorded | wall | CPU | per control period (wall) | × fosmc `proposed` (wall) |",
              "|---|---|---|---|---|---|"]
    for label, rec, wall, cpu in rows:
        lines.append(f"| {label} | {rec} | {wall * 1e3:.1f} ms | {cpu * 1e3:.1f} ms | {wall / N * 1e6:.2f} µs | "
                     f"{wall / ref:.2f} |")
    lines.append("")
    by = {(label, rec): (wall, cpu) for label, rec, wall, cpu in rows}
    one = by["fosmc `proposed`", "error, tau"]
    ntsmc_run = by["fosmc `ntsmc`", "error, tau"]
    pd_run = [v for (label, rec), v in by.items() if pd in label and rec == "error, tau"][0]
    lines += [f"The compiled plug-in PD against the shipped NTSMC on the same run (error, tau): "
              f"{pd_run[0] / ntsmc_run[0]:.2f}× NTSMC's wall time, {pd_run[1] / ntsmc_run[1]:.2f}× its CPU time.", ""]

    # ---- where one run's time goes
    parts = sorted((_breakdown(scenario) for _ in range(5)), key=lambda d: d["total"])[2]
    lines += ["### Where one run's time goes (proposed, error and tau; median run of 5)", "",
              "| part | time | share |", "|---|---|---|"]
    for key, label in (("kernel", "compiled loop (plant, RK4, controller, recording; `fosmc.kernels.contract_loop`)"),
                       ("tables", "time-only inputs per block (τ_d at the RK4 stages compiled; the reference in "
                                  "numpy, one `sample_grid` for the whole horizon, remembered by the reference)"),
                       ("problem", "`Problem.from_scenarios` (plant, reference and its chart check, disturbance)"),
                       ("controller", "`build_controller` (gains, RBF network from the reference's range)"),
                       ("derive", "`fosmc.loop.recording.derive` (the error series from the recorded state)"),
                       ("other", "the rest (validation, buffers, controller init, result and metadata)")):
        lines.append(f"| {label} | {parts[key] * 1e3:.1f} ms | {parts[key] / parts['total']:.0%} |")
    lines.append("")

    # ---- batches
    long_ = [scenario] * 256
    simulate([scenario.replace({"time.final": 0.1})] * 2, "proposed", record=("error", "tau"), threads=2)  # compile
    lines += ["### Batches of B = 256 × 20 s runs, one process (proposed)", "",
              "`threads` is `simulate(..., threads=k)`: the runs shared among k numba threads (the same bits "
              "as one thread); the machine has 2 cores, shared with other sessions. One repeat each.", "",
              "| recorded | threads | wall | CPU | per run-step (wall) | per run-step (CPU / threads) |",
              "|---|---|---|---|---|---|"]
    per_step = {}
    n_long = 256 * (N + 1)
    for record, threads in ((("error", "tau"), 1), (("error", "tau"), 2), (None, 1)):
        wall, cpu = _timed(lambda: simulate(long_, "proposed", record=record, threads=threads), 1)
        key = ("error, tau" if record else "default", threads)
        per_step[key] = (wall / n_long, cpu / threads / n_long)
        lines.append(f"| {key[0]} | {threads} | {wall:.2f} s | {cpu:.2f} s | {per_step[key][0] * 1e6:.3f} µs | "
                     f"{per_step[key][1] * 1e6:.3f} µs |")
    lines.append("")

    short = scenario.replace({"time.final": 2.0})
    n_short = short.time.n_steps + 1
    from fosmc.experiments.engine.montecarlo import run_scenario

    drawn = [run_scenario(short, 1, k)[0] for k in range(1000)]
    lines += ["### Batches of 2 s runs, one process (proposed, error and tau recorded)", "",
              "Identical runs share one τ_d table; Monte Carlo runs (`fosmc.experiments.engine.montecarlo.run_scenario` "
              "of the paper scenario: per-run seeds, masses, friction, disturbance scales, frequencies and "
              "phases) each have their own.", "",
              "| batch B | runs | threads | wall | per run-step |", "|---|---|---|---|---|"]
    for B, kind, threads in ((1, "identical", 1), (16, "identical", 1), (1000, "identical", 1),
                             (1000, "Monte Carlo", 1), (1000, "Monte Carlo", 2)):
        runs = [short] * B if kind == "identical" else drawn[:B]
        wall = _wall(lambda: simulate(runs, "proposed", record=("error", "tau"), threads=threads), 3 if B < 1000 else 1)
        lines.append(f"| {B} | {kind} | {threads} | {wall * 1e3:.0f} ms | {wall / (B * n_short) * 1e6:.3f} µs |")
    lines.append("")

    # ---- one controller step from Python
    problem = Problem.from_scenarios(scenario)
    x = problem.x0.copy()
    chi, chi_dot = problem.chart.from_state(x, check=False)
    ref_s = problem.reference.sample(0.5)
    meas = Measurement(chi, chi_dot)
    steps = []
    for name in CONTROLLERS:
        ctrl = build_controller(name, scenario)
        state = ctrl.init(1, meas, ref_s)
        steps.append((name, _median(lambda: ctrl.step(0.5, meas, ref_s, state), 20000)))
    lines += ["### One controller `step` called from Python, B = 1 (median)", "", "| controller | per call |",
              "|---|---|"]
    lines += [f"| `{name}` | {sec * 1e6:.2f} µs |" for name, sec in steps]
    lines.append("")

    # ---- compile cost
    compile_rows = _compile_cost()
    lines += ["### Compilation and start-up (fresh processes)", "", "| what | wall |", "|---|---|"]
    lines += [f"| {label} | {sec:.2f} s |" for label, sec in compile_rows]
    lines.append("")

    step = max(sec for name, sec in steps)
    first = compile_rows[0][1]

    def status(value, target):
        return "met" if value <= target else f"missed by {value / target - 1:.0%}"

    def both(pair, target, unit=1e6, fmt="{:.3f} µs"):
        return (f"{fmt.format(pair[0] * unit)} wall, {fmt.format(pair[1] * unit)} CPU | {status(pair[0], target)} "
                f"(CPU: {status(pair[1], target)})")

    load_after = os.getloadavg()
    lines += [f"Machine load during this run (1-minute load average on {os.cpu_count()} cores): {load_before[0]:.1f} "
              f"at the start, {load_after[0]:.1f} at the end; other sessions shared the cores, so wall times are "
              "inflated by roughly the load over the core count, CPU times much less.", ""]
    ratio = (pd_run[0] / ntsmc_run[0], pd_run[1] / ntsmc_run[1])
    lines += ["### Targets", "", "| target | measured | status |", "|---|---|---|",
              f"| one 20 s paper run (proposed, fast, error and τ) ≤ 20 ms after compile | "
              f"{both(one, 0.020, 1e3, '{:.1f} ms')} |",
              f"| batch B = 256 × 20 s, error and τ, one core ≤ 0.7 µs per run-step | "
              f"{both(per_step['error, tau', 1], 0.7e-6)} |",
              f"| the same on two threads ≤ 0.35 µs per run-step | {both(per_step['error, tau', 2], 0.35e-6)} |",
              f"| the same, default recording, one core ≤ 0.9 µs per run-step | {both(per_step['default', 1], 0.9e-6)} |",
              f"| compiled plug-in PD ≤ 1.3 × NTSMC on the same run | {ratio[0]:.2f}× wall, {ratio[1]:.2f}× CPU | "
              f"{status(ratio[0], 1.3)} (CPU: {status(ratio[1], 1.3)}) |",
              f"| one controller step from Python ≤ 5 µs (slowest controller) | {step * 1e6:.2f} µs | "
              f"{status(step, 5e-6)} |",
              f"| first run incl. compilation ≤ ~30 s | {first:.1f} s | {status(first, 30.0)} |", ""]
    return "\n".join(lines)
