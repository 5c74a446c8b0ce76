"""``simulate``: the closed loop of a controller on a plant, for one scenario or a batch.

The plant, the controller, the integrator and the recorder meet in the loop and nowhere
else (docs/design.md, "The loop"). This module picks the plant (fosmc's model or MuJoCo,
``plant.kind``) and the driver — the compiled fast path (:mod:`fosmc.loop.compiled`) for a
compiled controller on the model plant with RK4 or RK45, the Python-level driver
(:mod:`fosmc.loop.driver`) for any other controller, integrator or plant — and assembles the
result in one place (:func:`fosmc.loop.recording.finish`).

A run that leaves the valid region (non-finite state, heading in the chart's singular band,
tracking error beyond ``stop.max_error``, a non-finite controller output or diagnostic, an
integrator period that fails, and on MuJoCo a slipping wheel or an unstable step) is
stopped: its series hold NaN from that sample on, ``success`` is False and ``message`` says
when and why (one table: :mod:`fosmc.loop.stops`). Other runs of the batch go on.
``throw=True`` raises :class:`SimulationError` instead.
"""

from __future__ import annotations

import time as _time
from typing import Callable, Sequence

import numpy as np

from fosmc.config import Scenario
from fosmc.controllers import Controller, build_controller
from fosmc.loop import compiled, driver
from fosmc.loop.recording import DEFAULT_SERIES, finish, series_names
from fosmc.loop.stops import SimulationError
from fosmc.memory import check_simulation
from fosmc.plants.model import ModelPlant
from fosmc.plants.mujoco import MujocoPlant
from fosmc.problem import Problem
from fosmc.result import Result

__all__ = ["simulate", "SimulationError", "DEFAULT_SERIES"]


def _plant(problem: Problem):
    """The plant of the problem's ``plant.kind`` (the protocol of :mod:`fosmc.loop.protocol`)."""
    if problem.scenarios[0].plant.kind == "mujoco":
        return MujocoPlant(problem)  # imports mujoco itself: only when a scenario asks for it
    return ModelPlant(problem)


def simulate(
    scenario: Scenario | Sequence[Scenario] | Problem,
    controller: str | Controller | None = None,
    *,
    record: Sequence[str] | None = None,
    every: int = 1,
    throw: bool = False,
    progress: Callable[[int, int], None] | None = None,
    threads: int = 1,
) -> Result:
    """Simulate the closed loop for one scenario or a batch of scenarios.

    Parameters
    ----------
    scenario : Scenario, sequence of Scenario, Problem, or str
        One run, or B runs simulated together along the batch axis; a string is a shipped
        scenario's name or a TOML path (``simulate("paper", "proposed")``).
    controller : str or Controller, optional
        A registry name (built for these scenarios), a ready controller, or None for the
        first of ``scenario.controllers``.
    record : sequence of str, optional
        Series to keep (default :data:`DEFAULT_SERIES`, the controller's diagnostics and the
        plant's own series). Asking for fewer saves memory in large batches.
    every : int
        Keep every ``every``-th sample (1 keeps the whole control grid).
    throw : bool
        Raise :class:`SimulationError` at the first run that stops early.
    progress : callable, optional
        ``progress(done, total)`` called about a hundred times during the run.
    threads : int
        Threads the compiled loop shares the runs of a batch among (numba ``prange``; 1, the
        default, runs them one after another in the calling thread). A run gives the same bits
        whatever the thread count. At most ``numba.config.NUMBA_NUM_THREADS``; one parallel
        loop runs at a time per process (calls from several Python threads take turns). With
        numba's OpenMP threading layer a process that used threads > 1 must not fork workers
        that do too (use ``spawn``). The Python-level driver ignores it.

    Returns
    -------
    Result
        Series shaped (n_t, B, ...), ``success`` and ``message`` per run, and metadata
        (scenarios, controller and integrator description, driver, version, wall time).

    Notes
    -----
    The recorded χ, χ̇ and χ̄ are the true ones; the controller sees them through the sensor
    noise, if any. ``tau_command`` is the torque before the actuator limit, ``tau`` after.
    Every series holds the sample at t_N = T too: the controller is stepped there as at any
    sample, so u and τ at T are what it commands at the final time (they are recorded, and
    count in the torque metrics, but no plant step follows them).
    """
    problem = scenario if isinstance(scenario, Problem) else Problem.from_scenarios(scenario)
    if controller is None:
        controller = problem.scenarios[0].controllers[0]
    ctrl = build_controller(controller, problem) if isinstance(controller, str) else controller
    if not isinstance(ctrl, Controller):
        raise TypeError(f"`controller` must be a registry name or a Controller, got {type(controller).__name__}")
    if int(every) != every or every < 1:
        raise ValueError(f"`every` must be an integer >= 1, got {every!r}")
    every = int(every)
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 1 <= threads <= \
            compiled.max_threads():
        raise ValueError(f"`threads` must be an integer from 1 to {compiled.max_threads()} (numba's thread count), "
                         f"got {threads!r}")
    plant = _plant(problem)
    if ctrl.task != problem.task:
        raise ValueError(f"`controller` {ctrl.name!r} solves the {ctrl.task} task, but the scenario's reference is a "
                         + ("plane path (reference.kind = 'path')" if problem.task == "pose" else "chart reference"))
    names, inside = series_names(record, ctrl, tuple(n for n in plant.records if n != "chi_dot"), problem.task)
    check_simulation(problem, ctrl, names, every)  # refuse what would not fit, before allocating (fosmc.memory)

    problem.integrator.reset()
    if problem.sensor is not None:
        problem.sensor.reset()
    fast = isinstance(plant, ModelPlant) and compiled.applies(problem, ctrl)
    t0 = _time.perf_counter()
    with np.errstate(all="ignore"):  # failures are detected explicitly
        if fast:
            out = compiled.run(problem, ctrl, inside, every, throw, progress, int(threads))
        else:
            out = driver.run(problem, ctrl, plant, names, inside, every, throw, progress)
    if progress is not None:
        progress(problem.n_steps, problem.n_steps)
    wall = _time.perf_counter() - t0
    extra = {"driver": "compiled" if fast else "python"}
    if plant.name != "model":
        extra["plant"] = plant.name
    return finish(problem, ctrl, names, out, every, wall, integrator=plant.describe(), **extra)
