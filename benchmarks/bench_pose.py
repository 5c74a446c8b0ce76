"""Full-pose tracking cost (issue 18): a 20 s ``circle`` run beside a 20 s ``paper`` run, batches, MuJoCo.

Targets: a 20 s ``circle`` run of ``pose_fosmc`` ≤ 1.5 × a 20 s ``paper`` run of ``proposed``
(both with the errors and τ their tuning records, compiled, after compilation); batched plane-path
runs ≤ 1.0 µs per run-step on one core. The ratio is measured in one process, the two runs
interleaved (the machine is shared: an A/B that alternates sees the same load), as the median
of the ratio of each pair.
"""

from __future__ import annotations

import statistics
import time

from fosmc.config import load_scenario
from fosmc.problem import Problem
from fosmc.simulation import simulate

_CHART_RECORD = ("error", "tau")
_POSE_RECORD = ("pose_error", "position_error", "tau")
_CONTROLLERS = ("kanayama_pd", "backstepping", "pose_fosmc")


def _timed(fn) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def run() -> str:
    paper, circle, lemniscate = (load_scenario(n) for n in ("paper", "circle", "lemniscate"))
    lines = ["## pose — full-pose tracking of plane paths (`fosmc.simulate` on the pose task)", "",
             "`circle` and `lemniscate`: h = 1 ms, T = 20 s, RK4, the paper's friction, mismatch and disturbance, "
             "the 1.2 N·m limit; beside the `paper` scenario's `proposed`. All numbers from one run of this module.",
             ""]
    for s, c, rec in [(paper, "proposed", _CHART_RECORD)] + [(circle, c, _POSE_RECORD) for c in _CONTROLLERS]:
        simulate(s, c, record=rec)  # compile and warm
    # One 20 s run: interleaved pairs against the paper's proposed controller.
    rows, ratios = [], {}
    for c in _CONTROLLERS:
        pairs = []
        for _ in range(9):
            base = _timed(lambda: simulate(paper, "proposed", record=_CHART_RECORD))
            pose = _timed(lambda c=c: simulate(circle, c, record=_POSE_RECORD))
            pairs.append((base, pose))
        ratios[c] = statistics.median(p[1][0] / p[0][0] for p in pairs)
        rows.append((c, statistics.median(p[1][0] for p in pairs), statistics.median(p[1][1] for p in pairs),
                     statistics.median(p[0][0] for p in pairs)))
    lines += ["### One 20 s run, B = 1 (median of 9 interleaved pairs)", "",
              "| run | recorded | wall | CPU | paper `proposed` wall (its pair) | × paper `proposed` (median of the pair ratios) |",
              "|---|---|---|---|---|---|"]
    for c, wall, cpu, base in rows:
        lines.append(f"| `circle`, `{c}` | {', '.join(_POSE_RECORD)} | {wall * 1e3:.1f} ms | {cpu * 1e3:.1f} ms | "
                     f"{base * 1e3:.1f} ms | {ratios[c]:.2f} |")
    default = statistics.median(_timed(lambda: simulate(circle, "pose_fosmc"))[0] for _ in range(5))
    lines += ["", f"`circle`, `pose_fosmc`, the default recording (every pose series, the diagnostics): "
                  f"{default * 1e3:.1f} ms.", ""]

    # Batches: B = 256 × 20 s, one thread.
    B = 256
    lines += [f"### Batches of B = {B} × 20 s runs, one process, one thread", "",
              "Monte Carlo draws of each scenario's `[uncertainty]` (per-run masses, friction, disturbance "
              "scales and phases, initial offsets).", "",
              "| scenario | controller | wall | CPU | per run-step (wall) | per run-step (CPU) |", "|---|---|---|---|---|---|"]
    from fosmc.experiments.engine.montecarlo import run_scenario

    batch_cpu = {}
    for s in (circle, lemniscate):
        runs = [run_scenario(s, 7, i)[0] for i in range(B)]
        problem = Problem.from_scenarios(runs)
        for c in _CONTROLLERS:
            simulate(problem, c, record=_POSE_RECORD)
            wall, cpu = _timed(lambda c=c: simulate(problem, c, record=_POSE_RECORD))
            steps = B * (s.time.n_steps + 1)
            batch_cpu[(s.name, c)] = cpu / steps
            lines.append(f"| `{s.name}` | `{c}` | {wall:.2f} s | {cpu:.2f} s | {wall / steps * 1e6:.3f} µs | "
                         f"{cpu / steps * 1e6:.3f} µs |")

    # MuJoCo: one 20 s run per controller (the Python-level driver over the MuJoCo plant).
    lines += ["", "### On MuJoCo (rubber grip, μ = 0.8), one 20 s run", "", "| scenario | controller | wall | CPU | outcome |",
              "|---|---|---|---|---|"]
    for s in (circle, lemniscate):
        mj = s.replace({"plant.kind": "mujoco"})
        for c in _CONTROLLERS:
            out = {}
            wall, cpu = _timed(lambda c=c: out.setdefault("r", simulate(mj, c, record=_POSE_RECORD)))
            lines.append(f"| `{s.name}` | `{c}` | {wall:.2f} s | {cpu:.2f} s | {out['r'].message[0]} |")

    worst_ratio = max(ratios.values())
    worst_batch = max(batch_cpu.values())
    lines += ["", "### Targets", "", "| target | measured | status |", "|---|---|---|",
              f"| 20 s `circle` run ≤ 1.5 × 20 s `paper` run of `proposed` | `pose_fosmc` {ratios['pose_fosmc']:.2f}×, "
              f"worst controller {worst_ratio:.2f}× | {'met' if worst_ratio <= 1.5 else 'missed'} |",
              f"| batched plane-path runs ≤ 1.0 µs per run-step, one core | worst {worst_batch * 1e6:.3f} µs CPU "
              f"(`pose_fosmc` on `circle` {batch_cpu[('circle', 'pose_fosmc')] * 1e6:.3f} µs) | "
              f"{'met' if worst_batch <= 1e-6 else 'missed'} |", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
