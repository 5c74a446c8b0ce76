"""Environment steps per second of the gymnasium environments (fosmc.interop.gym, gym_vector),
with a random policy: the batched VectorEnv at two B and both thread counts, and the single
environment on the model plant, with a residual controller and on MuJoCo; the batched and the
single environment on the full-pose ``circle`` scenario too.

``python benchmarks/bench_gym.py`` prints the section; ``python benchmarks/run.py gym --write``
records it in BENCHMARKS.md. The target of issue 20: ≥ 10⁶ env-steps/s on 2 cores.

Each batched configuration runs in a fresh process: numba's OpenMP threads keep spinning a
while after a parallel step, and would steal the core of whatever is measured next.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

#: Steps per timed stretch of the batched environment (after a warm stretch), stretches per process.
STEPS = 1000
REPEATS = 5

_CHILD = r"""
import json, sys, time
from fosmc.config import load_scenario
from fosmc.interop.gym_vector import TrackingVectorEnv

B, threads, steps, repeats, calm = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5] == "1"
scn = load_scenario(sys.argv[6])
if calm:
    scn = scn.replace({"disturbance.terms": []})
envs = TrackingVectorEnv(B, scn, threads=threads)
envs.reset(seed=0)
envs.action_space.seed(0)
for _ in range(50):  # compile, fill the pool
    envs.step(envs.action_space.sample())
out = []
for _ in range(repeats):
    ended = 0
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = envs.step(envs.action_space.sample())  # the random policy
        ended += int(terminated.sum() + truncated.sum())
    out.append((time.perf_counter() - t0, time.process_time() - c0, ended))
print(json.dumps(out))
"""


def _vector(B: int, threads: int, calm: bool = False, scenario: str = "paper") -> tuple[float, float, float]:
    """(wall env-steps/s, env-steps per CPU-second, episodes ended per 1000 env-steps), medians."""
    # Idle OpenMP threads sleep instead of spinning, which on a shared machine takes the other core.
    env = {**os.environ, "OMP_WAIT_POLICY": "PASSIVE"}
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(B), str(threads), str(STEPS), str(REPEATS),
                           "1" if calm else "0", scenario], capture_output=True, text=True, check=True, env=env)
    runs = json.loads(proc.stdout)
    n = B * STEPS
    return (statistics.median(n / wall for wall, _, _ in runs), statistics.median(n / cpu for _, cpu, _ in runs),
            statistics.median(1000 * ended / n for _, _, ended in runs))


def _single(scn, steps: int, **options) -> float:
    from fosmc.interop.gym import TrackingEnv

    env = TrackingEnv(scn, **options)
    env.reset(seed=0)
    env.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(0.1 * env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def run() -> str:
    from fosmc.config import load_scenario

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows, best = [], (0.0, "")
    for B in (1024, 4096):
        for threads in (1, 2):
            wall, cpu, ends = _vector(B, threads)
            if wall > best[0]:
                best = (wall, f"B = {B}, {threads} thread{'s' if threads > 1 else ''}")
            rows.append(f"| paper | {B} | {threads} | {wall / 1e6:.2f} M | {cpu / 1e6:.2f} M | {ends:.2f} |")
    wall, cpu, ends = _vector(4096, 1, calm=True)
    rows.append(f"| paper without τ_d | 4096 | 1 | {wall / 1e6:.2f} M | {cpu / 1e6:.2f} M | {ends:.2f} |")
    for threads in (1, 2):  # the full-pose task (a plane path: the pose stop test, Kanayama's error)
        wall, cpu, ends = _vector(4096, threads, scenario="circle")
        rows.append(f"| circle (full pose) | 4096 | {threads} | {wall / 1e6:.2f} M | {cpu / 1e6:.2f} M | {ends:.2f} |")
    scn = load_scenario("paper")
    single = _single(scn, 3000)
    residual = _single(scn, 3000, controller="proposed")
    mujoco = _single(scn, 300, controller="proposed", plant="mujoco")
    pose = _single(load_scenario("circle"), 3000, controller="pose_fosmc")
    verdict = "met" if best[0] >= 1e6 else "not met"
    return "\n".join([
        "## gym — `fosmc.interop.gym` and `fosmc.interop.gym_vector`",
        "",
        f"Environment steps per second with a random policy (`action_space.sample()` every step, its cost "
        f"included), paper scenario (1 ms steps, τ_d = sinusoid + step + 8-component multisine), episodes ending "
        f"by the stop rules and auto-reset. Each configuration in a fresh process, medians of {REPEATS} stretches "
        f"of {STEPS} steps. *Per CPU-second*: env-steps per second of the process's CPU time, what an idle core "
        f"gives. `OMP_WAIT_POLICY=PASSIVE` (numba's OpenMP threads sleep between steps instead of spinning). "
        f"Load average at the start: {load:.1f} on {os.cpu_count()} cores: other work shares them, and with two "
        "threads each step waits for the later one. `threads = 1` runs a serial kernel (safe in a process that "
        "forks), `threads ≥ 2` numba's parallel one.",
        "",
        "| scenario | B | threads | env-steps/s (wall) | per CPU-second | episodes ended per 1000 steps |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"Target ≥ 10⁶ env-steps/s on 2 cores: **{verdict}** here (best wall rate {best[0] / 1e6:.2f} M/s, {best[1]}).",
        "",
        "One robot (`TrackingEnv`, Python per step):",
        "",
        "| environment | env-steps/s |",
        "|---|---|",
        f"| model plant, torques | {single:,.0f} |",
        f"| model plant, residual on `proposed` | {residual:,.0f} |",
        f"| MuJoCo, residual on `proposed` | {mujoco:,.0f} |",
        f"| circle (full pose), model plant, residual on `pose_fosmc` | {pose:,.0f} |",
    ])


if __name__ == "__main__":  # pragma: no cover
    print(run())
