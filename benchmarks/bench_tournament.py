"""The tournament's cost: `fosmc tournament --quick` and the default budget end to end, where the
time goes, the report section of `fosmc reproduce`, batched trials, and NMPC's cost per solve
beside its rate (fosmc.experiments.tournament, fosmc.controllers.nmpc).

Targets (issue 19): the default tournament ≤ 20 min on 2 cores, ``--quick`` ≤ 2 min; trials
batched; NMPC's cost per solve reported beside its rate. ``FOSMC_BENCH_TOURNAMENT=quick`` skips
the default run (it takes minutes); ``FOSMC_BENCH_TOURNAMENT_OUT=DIR`` keeps the default run's
folder there (for ``tools/snapshot_tournament.py``: the snapshot is then the measured run).
"""

from __future__ import annotations

import collections
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from fosmc.config import apply_overrides, load_scenario
from fosmc.experiments.engine.executors import LocalExecutor
from fosmc.experiments.engine.montecarlo import run_scenario
from fosmc.experiments.tournament import (DEFAULT, ENTRANTS, FAMILIES, QUICK, REPORT, Chunk, Tournament, overrides_of,
                                          run_chunk)
from fosmc.experiments.tournament.report import run as run_tournament


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} / {five:.2f} / {fifteen:.2f}"


def _end_to_end(budget, label: str, keep: str | None = None) -> tuple[list[str], dict]:
    """One tournament on 2 local worker processes into a fresh folder (``keep``: that one, else a
    temporary one): wall, and the chunks' own time."""
    with tempfile.TemporaryDirectory(prefix="fosmc-bench-tournament-") as folder:
        out = Path(keep) if keep else Path(folder) / "t"
        if out.exists() and any(out.iterdir()):
            raise SystemExit(f"{out} is not empty: the benchmark measures a fresh tournament")
        start = time.perf_counter()
        load0 = _load()
        result, _, _, data = run_tournament(out, Tournament(budget=budget), LocalExecutor(2))
        wall = time.perf_counter() - start
        load1 = _load()
    by_kind: dict = collections.defaultdict(float)
    for chunk_id, seconds in result.chunk_walls.items():
        parts = chunk_id.split("-")
        entrant = parts[2] if parts[0] == "tune" else parts[3]
        plant = "model" if parts[0] == "tune" else parts[2]
        group = "nmpc" if entrant == "nmpc" else "pose" if entrant in FAMILIES["pose"]["entrants"] else "chart others"
        by_kind[(parts[0], plant, group)] += seconds
    busy = sum(result.chunk_walls.values())
    rows = [f"| {label} | {budget.trials} × {budget.draws}, {budget.holdout} + {budget.mujoco_draws} MuJoCo"
            f"{f', {budget.final:g} s horizon' if budget.final else ''} | {len(result.chunk_walls)} | **{wall:.0f} s** | "
            f"{busy:.0f} s | {busy / 2:.0f} s | {result.phases.get('outputs', 0):.1f} s | {load0} → {load1} |"]
    return rows, {"wall": wall, "busy": busy, "by_kind": dict(by_kind), "solves": data["solves"]}


def _batched() -> list[str]:
    """8 trials × 4 draws of ctc_pd as one chunk against 8 chunks of one trial each (one process)."""
    base = load_scenario("paper")
    draws = [run_scenario(base, 2025, i)[0] for i in range(4)]
    entrant = ENTRANTS["ctc_pd"]
    rng = np.random.default_rng(0)
    trials = []
    for _ in range(8):
        params = {p.path: float(np.exp(rng.uniform(np.log(p.low), np.log(p.high)))) for p in entrant.space}
        trials.append([apply_overrides(d, overrides_of(entrant, params)) for d in draws])
    flat = [s for t in trials for s in t]
    run_chunk(Chunk("warm", "ctc_pd", tuple(flat[:1]), ({},)))
    one, many = [], []
    for _ in range(3):
        t = time.perf_counter()
        run_chunk(Chunk("b", "ctc_pd", tuple(flat), tuple({} for _ in flat)))
        one.append(time.perf_counter() - t)
        t = time.perf_counter()
        for trial in trials:
            run_chunk(Chunk("b", "ctc_pd", tuple(trial), tuple({} for _ in trial)))
        many.append(time.perf_counter() - t)
    a, b = statistics.median(one), statistics.median(many)
    return [f"| one batch of 32 runs (8 trials × 4 draws) | {a:.2f} s | 1.00 |",
            f"| 8 batches of 4 runs (one trial each) | {b:.2f} s | {b / a:.2f} |"]


def _nmpc_rates() -> list[str]:
    """One 20 s paper run of `nmpc` at each rate, the horizon 0.5 s, in this process (one BLAS thread)."""
    import fosmc

    rows = []
    base = load_scenario("paper")
    for rate in (10.0, 20.0, 50.0):
        horizon = int(round(0.5 * rate))
        s = base.replace({"nmpc.rate": rate, "nmpc.horizon": horizon})
        t = time.perf_counter()
        res = fosmc.simulate(s, "nmpc", record=("error", "tau"))
        wall = time.perf_counter() - t
        solves = res.metadata["controller"]["solves"]
        l2 = fosmc.metrics.l2_norm(res)[0]
        period = 1e3 / rate
        rows.append(f"| {rate:g} Hz | {horizon} × {period:g} ms | {solves['solves']} | {solves['median_ms']:.2f} ms | "
                    f"{solves['p95_ms']:.2f} ms | {solves['median_iterations']:.0f} | "
                    f"{100 * solves['median_ms'] / period:.1f} % | {wall:.1f} s | {l2[0]:.4f} / {l2[1]:.4f} |")
    return rows


def _section() -> list[str]:
    """The reproduction's section at the REPORT budget on 2 local workers (warm caches)."""
    from fosmc.experiments.tournament.report import section

    with tempfile.TemporaryDirectory(prefix="fosmc-bench-section-") as folder:
        executor = LocalExecutor(2)

        class Context:
            quick = False

        ctx = Context()
        ctx.folder, ctx.scenario, ctx.executor = Path(folder), load_scenario("paper"), executor
        with executor:
            start = time.perf_counter()
            section(ctx)
            wall = time.perf_counter() - start
    return [f"| report section (REPORT budget: {REPORT.trials} × {REPORT.draws}, {REPORT.holdout} held-out, model) "
            f"| {wall:.1f} s |"]


def run() -> str:
    from fosmc._blas import one_blas_thread

    lines = ["## tournament — `fosmc tournament` (fosmc.experiments.tournament)", ""]
    head = ["| run | budget (trials × draws, held-out) | chunks | wall | chunks' own time | ÷ 2 workers | files and "
            "figures | load (1/5/15 min) before → after |", "|---|---|---|---|---|---|---|---|"]
    quick_rows, quick = _end_to_end(QUICK, "`--quick`")
    rows = list(quick_rows)
    full = None
    if os.environ.get("FOSMC_BENCH_TOURNAMENT") != "quick":
        full_rows, full = _end_to_end(DEFAULT, "default", os.environ.get("FOSMC_BENCH_TOURNAMENT_OUT"))
        rows += full_rows
    families = "; ".join(f"{name}: {', '.join(f['scenarios'])}, {len(f['entrants'])} entrants"
                         for name, f in FAMILIES.items())
    lines += [f"Every family ({families}), 2 local worker processes, a fresh folder "
              "(numba caches warm). *Chunks' own time* is the sum of the chunks' wall times on the workers "
              "(simulate + metrics); ÷ 2 is the wall two otherwise idle cores would need. Targets: default ≤ 20 min, "
              "`--quick` ≤ 2 min.", ""] + head + rows + [""]
    for label, info in (("--quick", quick), ("default", full)):
        if info is None:
            continue
        parts = ", ".join(f"{k[0]} {k[1]} {k[2]} {v:.0f} s" for k, v in sorted(info["by_kind"].items(),
                                                                             key=lambda kv: -kv[1]))
        lines.append(f"Where the chunks' time goes ({label}): {parts}.")
        lines.append("")
    lines += ["Trials are batched: a round of 8 trials × 4 training draws is one simulation (ctc_pd, paper, 20 s, "
              "one process, median of 3):", "", "| how | wall | ratio |", "|---|---|---|"]
    with one_blas_thread():
        lines += _batched()
        lines += ["", "NMPC's cost per solve beside its rate (one 20 s paper run, 0.5 s preview, one process, "
                  "IPOPT warm-started):", "",
                  "| rate | horizon | solves | median per solve | p95 | median IPOPT iterations | share of the period "
                  "| run wall | L²[χ̄₁] / L²[χ̄₂] |", "|---|---|---|---|---|---|---|---|---|"]
        lines += _nmpc_rates()
    lines += ["", "The report section of `fosmc reproduce` (the reproduction's own workers, 20 s paper scenario):", "",
              "| what | wall |", "|---|---|"]
    lines += _section()
    return "\n".join(lines)
