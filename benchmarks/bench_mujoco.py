"""MuJoCo plant cost: one MuJoCo step, one control period, a Tracker step, and a 20 s closed loop
beside the model plant (fosmc.plants.mujoco, fosmc.tracker).

Target (issue 17): a 20 s paper run on MuJoCo (error and τ recorded) ≤ 2 s. The machine is
shared: the closed loops report wall and CPU time (``time.process_time``) of this process.
"""

from __future__ import annotations

import os
import statistics
import time
import timeit

import mujoco
import numpy as np

from fosmc.config import load_scenario
from fosmc.plants.mujoco import MujocoRobot, scalar_params
from fosmc.problem import Problem
from fosmc.simulation import simulate
from fosmc.tracker import Tracker


def _median(fn, number: int, repeats: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeats)) / number


def _wall(fn, repeats: int = 3) -> tuple[float, float]:
    """(median wall, median CPU) of ``repeats`` calls, s."""
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def run() -> str:
    scn = load_scenario("paper")
    problem = Problem.from_scenarios(scn)
    robot = MujocoRobot(scalar_params(problem.plant.params, 0), scn.plant)
    robot.place(*map(float, problem.x0[0]))
    m, d = robot.model, robot.data
    d.ctrl[:] = (0.3, 0.2)
    raw = _median(lambda: mujoco.mj_step(m, d), 2000)
    substeps = round(scn.time.step / scn.plant.timestep)
    dist = problem.disturbance.sample_grid(np.arange(substeps) * scn.plant.timestep)[:, 0]
    period = _median(lambda: robot.advance((0.3, 0.2), dist, substeps), 500)
    measure = _median(robot.measure, 5000)
    contacts = _median(lambda: robot.contacts(1.2), 1000)

    tracker = Tracker.from_scenario(scn, "proposed")
    state = {"n": 0}

    def tracker_step():
        if state["n"] == 0:
            tracker.init(0.0, 1.2, 0.0, 0.0)
        tracker.step(state["n"] * tracker.h, 0.0, 1.2, 0.0, 0.0)
        state["n"] += 1

    track = _median(tracker_step, 2000)

    rows = []
    mujoco_runs = {}
    for name in ("ntsmc", "proposed"):
        model = _wall(lambda: simulate(scn, name, record=("error", "tau")))
        simulate(scn.replace({"plant.kind": "mujoco", "time.final": 0.01}), name, record=("error", "tau"))
        physics = _wall(lambda: simulate(scn.replace({"plant.kind": "mujoco"}), name, record=("error", "tau")), repeats=1)
        mujoco_runs[name] = physics
        rows.append(f"| `{name}` | {model[0]:.2f} s ({model[1]:.2f} s CPU) | {physics[0]:.2f} s ({physics[1]:.2f} s CPU) "
                    f"| {physics[0] / model[0]:.1f}× |")
    worst = max(mujoco_runs.values(), key=lambda v: v[1])

    def status(value, target):
        return "met" if value <= target else f"missed by {value / target - 1:.0%}"

    load = os.getloadavg()
    return "\n".join([
        "## mujoco — `fosmc.plants.mujoco` and `fosmc.Tracker`",
        "",
        f"The paper robot on MuJoCo {mujoco.__version__} (10 degrees of freedom, 4 contacts), `plant` defaults: "
        f"time step {scn.plant.timestep * 1e3:g} ms ({substeps} per 1 ms control period), {scn.plant.integrator}, "
        f"{scn.plant.cone} cones, {scn.plant.solver} solver. Medians of 7 repeats.",
        "",
        "| piece | cost |",
        "|---|---|",
        f"| one `mj_step` | {raw * 1e6:.1f} µs |",
        f"| one control period on MuJoCo (`MujocoRobot.advance`: {substeps} steps, the τ_d and F(q̇) wrench "
        f"compiled per step) | {period * 1e6:.0f} µs |",
        f"| one measurement (`measure`, from qpos/qvel, compiled) | {measure * 1e6:.1f} µs |",
        f"| contact series at a recorded sample (`contacts`: mj_forward + forces) | {contacts * 1e6:.0f} µs |",
        f"| one `Tracker.step` with `proposed` (scalars in, floats out) | {track * 1e6:.0f} µs |",
        "",
        "A 20 s closed loop (paper scenario, 20 000 control periods, error and τ recorded: no contact series; "
        "model: median of 3, MuJoCo: one run), through the Python-level driver of `fosmc.loop.driver`:",
        "",
        "| controller | model plant | MuJoCo plant | ratio (wall) |",
        "|---|---|---|---|",
        *rows,
        "",
        f"Load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1 / 5 / 15 min) on {os.cpu_count()} cores when "
        "the run ended: wall times are inflated by roughly the load over the core count, CPU times much less.",
        "",
        "| target | measured | status |",
        "|---|---|---|",
        f"| a 20 s run on MuJoCo ≤ 2 s (the slower controller) | {worst[0]:.2f} s wall, {worst[1]:.2f} s CPU | "
        f"{status(worst[0], 2.0)} (CPU: {status(worst[1], 2.0)}) |",
    ])
