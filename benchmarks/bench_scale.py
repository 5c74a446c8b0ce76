"""Benchmark of Monte Carlo scale-out: the 1000-run target and throughput by batch size and workers.

1. **Target**: a 1000-run Monte Carlo of the paper scenario (20 s horizon, h = 1 ms, the
   proposed controller with the "fast" derivative, metrics only) end to end through
   :func:`fosmc.experiments.engine.study.run_study` — planning, worker start,
   simulation, metrics, chunk files, ``runs.csv`` and ``summary.md`` — against the issue's
   target of 8 s wall on this 2-core machine (issue 17; 6 s in issue 9), on local processes (the default) and
   on the ``threads`` executor. Measured once per configuration.
2. **Throughput** in run-steps per second (runs × control steps / wall) of
   :func:`fosmc.experiments.engine.study.run_chunk` (simulate + metrics) against batch size
   B = 1, 10, 100, 1000 and worker count 1, 2: W chunks of B runs on a warm pool of W local
   processes (process start excluded, reported apart), 2 s horizon, median of repeats.
3. **Overheads**: planning per run, local-pool and Dask LocalCluster start, Dask against local.

The paper scenario's shipped ``[uncertainty]`` table is what the runs draw from
(the cost of a run hardly depends on the drawn values). ``run()`` returns a markdown
section; see ``benchmarks/run.py``.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

from fosmc.config import load_scenario, parse_scenario
from fosmc.experiments.engine.executors import DaskExecutor, LocalExecutor, SerialExecutor, ThreadExecutor
from fosmc.experiments.engine.study import Study, auto_chunk_size, make_chunks, plan_study, run_chunk, run_study

TARGET_S = 8.0
RUNS = 1000
BATCHES = (1, 10, 100, 1000)
WORKERS = (1, 2)
THROUGHPUT_HORIZON = 2.0
def scenario(final: float | None = None):
    base = load_scenario("paper").to_dict()  # with its shipped [uncertainty] table
    if final is not None:
        base["time"]["final"] = final
    return parse_scenario(base, source="(benchmark)")


def _target(chunk_size: int | None, workers: int = 2, executor=LocalExecutor) -> dict:
    scn = scenario()
    study = Study(kind="montecarlo", scenario=scn, controllers=("proposed",), runs=RUNS, seed=1)
    sim, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        plan = plan_study(study)
        t_plan = time.perf_counter() - t0
        result = run_study(study, Path(tmp) / "mc", executor(workers), chunk_size=chunk_size, plot=False,
                           plan=plan, on_chunk=lambda n, job, out: (sim.append(out.wall), cpu.append(out.cpu)))
        wall = time.perf_counter() - t0
        failed = int((~result.table["success"]).sum())
    size = chunk_size or auto_chunk_size(RUNS, workers)
    return {"executor": executor.name, "chunk": size, "chunks": math.ceil(RUNS / size), "wall": wall, "plan": t_plan,
            "sim_sum": sum(sim), "sim_max": max(sim), "cpu": sum(cpu) / sum(sim), "failed": failed,
            "n_steps": scn.time.n_steps}


def _jobs(batch: int, count: int):
    study = Study(kind="montecarlo", scenario=scenario(THROUGHPUT_HORIZON), controllers=("proposed",),
                  runs=batch * count, seed=2)
    return make_chunks(plan_study(study), batch)


def _throughput(executor, batch: int, workers: int, repeats: int) -> tuple[float, float]:
    """Median run-steps/s over ``repeats``, and the workers' CPU time / (W × wall) of the median repeat."""
    jobs = _jobs(batch, workers)
    steps = batch * workers * round(THROUGHPUT_HORIZON / 1e-3)
    samples = []
    for rep in range(repeats):
        t0 = time.perf_counter()
        # Fresh task keys per repeat: Dask would otherwise hand back a result it still holds.
        outs = [o for _, o in executor.map_unordered(run_chunk, jobs, keys=[f"{j.chunk_id}-{rep}" for j in jobs])]
        wall = time.perf_counter() - t0
        samples.append((wall, sum(o.cpu for o in outs) / (workers * wall)))
    wall, busy = sorted(samples)[len(samples) // 2]  # the median repeat (repeats are odd)
    return steps / wall, busy


def run() -> str:
    out = ["## scale — Monte Carlo and sweeps (`fosmc.experiments`)", ""]
    out += [
        "Paper scenario (`fosmc/scenarios/paper.toml` as of this run) with its shipped `[uncertainty]` table "
        "(mass, inertia, wheel radius, all four friction coefficients, disturbance amplitude/frequency/phase, "
        "both initial errors); controller `proposed`, derivative `fast`, RK4, h = 1 ms. Workers are spawned "
        "processes with single-threaded BLAS.",
        "",
    ]

    # --- 2. throughput (first: it also warms the file cache)
    table = {}
    spawn = {}
    for workers in WORKERS:
        t0 = time.perf_counter()
        with LocalExecutor(workers) as ex:
            warm = _jobs(1, workers)
            for _ in ex.map_unordered(run_chunk, warm, keys=[j.chunk_id for j in warm]):
                pass
            spawn[workers] = time.perf_counter() - t0
            for batch in BATCHES:
                repeats = 5 if batch <= 10 else (3 if batch <= 100 else 1)
                table[batch, workers] = _throughput(ex, batch, workers, repeats)
    serial_1 = _throughput(SerialExecutor(), 1, 1, 5)

    # --- 1. target
    target = [_target(None), _target(500), _target(None, executor=ThreadExecutor)]
    best = min(target, key=lambda r: r["wall"])

    out += ["### Target: 1000-run Monte Carlo, 20 s horizon, end to end", ""]
    out += ["| executor, workers | chunk size (chunks) | wall | of which planning | simulate + metrics (sum over chunks; "
            "slowest chunk) | worker CPU / wall | run-steps/s | failed runs |", "|---|---|---|---|---|---|---|---|"]
    for r in target:
        rate = RUNS * r["n_steps"] / r["wall"]
        label = f"{r['chunk']} ({r['chunks']})" + (" — default" if r is target[0] else "")
        out.append(f"| {r['executor']}, 2 | {label} | **{r['wall']:.1f} s** | {r['plan']:.2f} s | {r['sim_sum']:.1f} s; "
                   f"{r['sim_max']:.1f} s | {r['cpu']:.0%} | {rate:,.0f} | {r['failed']} |")
    verdict = ("met" if best["wall"] <= TARGET_S else
               f"missed by {best['wall'] - TARGET_S:.1f} s ({best['wall'] / TARGET_S:.1f}× the target)")
    need = RUNS * best["n_steps"] / TARGET_S
    out += ["", f"Target ≤ {TARGET_S:g} s: **{verdict}** (best {best['wall']:.1f} s). Meeting it needs "
            f"{need:,.0f} run-steps/s end to end, i.e. about {need / 2:,.0f} per worker on 2 workers; the "
            f"throughput table below gives the per-worker rate at large batches. Everything but "
            "simulate + metrics (planning, spawn, files, summary) is the difference between the wall and the "
            "slowest-chunk column.", ""]

    out += ["### Throughput (run-steps/s) against batch size and workers", ""]
    out += [f"{THROUGHPUT_HORIZON:g} s horizon ({round(THROUGHPUT_HORIZON / 1e-3)} steps), W chunks of B runs "
            "on a warm pool of W processes (B × W runs per measurement), simulate + metrics; median of 5 "
            "(B ≤ 10), 3 (B = 100) or 1 (B = 1000) repeats.", ""]
    out += ["| batch B | 1 worker | 2 workers | speed-up 2/1 | per run, 1 worker | worker CPU / wall (1; 2 workers) |",
            "|---|---|---|---|---|---|"]
    for batch in BATCHES:
        (one, busy1), (two, busy2) = table[batch, 1], table[batch, 2]
        per_run = round(THROUGHPUT_HORIZON / 1e-3) / one
        out.append(f"| {batch} | {one:,.0f} | {two:,.0f} | {two / one:.2f}× | {per_run * 1e3:.1f} ms per "
                   f"{THROUGHPUT_HORIZON:g} s run | {busy1:.0%}; {busy2:.0%} |")
    out += ["", f"Vectorisation gain 1 → 1000 runs per batch on one worker: "
            f"{table[1000, 1][0] / table[1, 1][0]:.0f}×. In-process (serial) B = 1 for comparison: "
            f"{serial_1[0]:,.0f} run-steps/s. A worker CPU / wall well below 100 % means the worker waited for a "
            "core (other processes on the machine), not for the study.", ""]

    # --- where the time of a chunk goes (one process)
    from fosmc.problem import Problem
    from fosmc.simulation import simulate
    from fosmc.experiments.engine.study import RECORD, _metrics

    split_jobs = make_chunks(plan_study(Study(kind="montecarlo", scenario=scenario(), controllers=("proposed",),
                                              runs=100, seed=4)), 100)
    runs = list(split_jobs[0].scenarios)
    t0 = time.perf_counter()
    problem = Problem.from_scenarios(runs)
    t_problem = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = simulate(problem, "proposed", record=RECORD)
    t_sim = time.perf_counter() - t0
    t0 = time.perf_counter()
    _metrics([(res, b) for b in range(len(runs))])  # what run_chunk does: one summary of the batch
    t_metrics = time.perf_counter() - t0
    t_all = t_problem + t_sim + t_metrics
    steps = runs[0].time.n_steps
    out += ["### Where a chunk's time goes (one process, B = 100, 20 s horizon)", ""]
    out += ["| part | per run | share |", "|---|---|---|",
            f"| `Problem.from_scenarios` (compile the batch) | {t_problem / len(runs) * 1e3:.2f} ms | "
            f"{t_problem / t_all:.0%} |",
            f"| `simulate` (controller build + {steps} steps) | {t_sim / len(runs) * 1e3:.1f} ms "
            f"({t_sim / (len(runs) * steps) * 1e6:.2f} µs per run-step) | {t_sim / t_all:.0%} |",
            f"| `metrics.summary` of the batch (one pass per series), per-run dicts | {t_metrics / len(runs) * 1e3:.2f} ms | "
            f"{t_metrics / t_all:.0%} |", ""]

    # --- 3. overheads
    t0 = time.perf_counter()
    with DaskExecutor(workers=2) as ex:
        dask_start = time.perf_counter() - t0
        warm = _jobs(1, 2)
        for _ in ex.map_unordered(run_chunk, warm, keys=[j.chunk_id for j in warm]):
            pass
        dask_rate = _throughput(ex, 100, 2, 3)
    t0 = time.perf_counter()
    plan_study(Study(kind="montecarlo", scenario=scenario(), controllers=("proposed",), runs=RUNS, seed=3))
    plan_per_run = (time.perf_counter() - t0) / RUNS
    out += ["### Overheads", ""]
    out += ["| what | time |", "|---|---|",
            f"| planning (draw + validate one run's scenario) | {plan_per_run * 1e3:.2f} ms per run |",
            f"| local pool start + first chunk, 1 / 2 workers | {spawn[1]:.1f} s / {spawn[2]:.1f} s |",
            f"| Dask LocalCluster (2 workers) start | {dask_start:.1f} s |",
            f"| Dask LocalCluster, B = 100, 2 workers | {dask_rate[0]:,.0f} run-steps/s "
            f"({dask_rate[0] / table[100, 2][0]:.2f}× local processes) |", ""]
    load = os.getloadavg()
    out += [f"Load average when the run ended: {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) "
            f"on {os.cpu_count()} cores; this study's own processes account for at most 2.", ""]
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    print(run())
