"""The model plant's fast path: the whole loop compiled, a block of control periods per call.

The sequence of :mod:`fosmc.loop.driver`, with the model plant (RK4 or Dormand–Prince RK45)
and a :class:`~fosmc.controllers.base.CompiledController` of the problem's task (the chart or
a plane path's pose, :mod:`fosmc.loop.tasks`): the generated loop of the controller's task,
plant and step (:mod:`fosmc.kernels.specialise` over
:func:`fosmc.kernels.contract_loop.run_block`) runs one run after another inside each block
of :data:`~fosmc.loop.tables.BLOCK` periods (or the runs shared among ``threads`` numba
threads); only the time-only inputs (reference, τ_d at the RK4 stage times, sensor noise) are
tabulated per block, outside it, from the same tables the Python-level driver reads, so a run
gives the same bits through either driver.
"""

from __future__ import annotations

import threading

import numba
import numpy as np

from fosmc.controllers.base import CompiledController
from fosmc.integrators import RK4, RK45
from fosmc.kernels import disturbance as _kd
from fosmc.kernels.contract_loop import Loop, Recording
from fosmc.kernels.model_plant import ModelPlant as ModelPlantArrays
from fosmc.kernels.stops import Stop
from fosmc.loop.control import TorqueMap
from fosmc.loop.recording import LoopOutput, loop_buffers, split
from fosmc.loop.stops import SimulationError, StopLog
from fosmc.loop.tables import BLOCK, BlockTables

__all__ = ["applies", "run", "max_threads"]

#: numba's thread pool is process-wide (and its ``workqueue`` layer is not reentrant): one
#: parallel block at a time, whatever the Python threads.
_PARALLEL = threading.Lock()

#: The compiled plant module of each integrator the fast path runs.
_PLANTS = {RK4: "fosmc.kernels.model_plant", RK45: "fosmc.kernels.model_plant_rk45"}


def max_threads() -> int:
    """The most threads ``simulate(threads=…)`` accepts (numba's thread count)."""
    return numba.config.NUMBA_NUM_THREADS


def applies(problem, ctrl) -> bool:
    """Whether the fast path runs this problem and controller: a compiled controller of the
    problem's task, and the built-in RK4 or RK45 (a subclass may override ``step``; a τ_d term the
    compiled RK45 cannot evaluate between samples goes through the Python-level driver)."""
    integrator = problem.integrator
    if not isinstance(ctrl, CompiledController) or ctrl.task != problem.task:
        return False
    if isinstance(integrator, RK4):
        return type(integrator).step is RK4.step
    return type(integrator) is RK45 and _kd.has_kernel(problem.disturbance)


def _first_state(problem, ctrl, task, ref, noise):
    """The controller's initial state from the first measurement, as the Python-level driver builds it."""
    measurement, sample = task.first_measurement(ref, noise)
    return ctrl.init(problem.batch_size, measurement, sample)


def run(problem, ctrl: CompiledController, inside, every: int, throw: bool = False, progress=None,
        threads: int = 1) -> LoopOutput:
    """The loop of ``ctrl`` on the model plant, compiled (arguments as :func:`fosmc.loop.driver.run`).

    ``threads`` > 1 shares the runs among that many numba threads (the same bits as one).
    """
    B, N, h = problem.batch_size, problem.n_steps, problem.h
    integrator = problem.integrator
    rk45 = isinstance(integrator, RK45)
    tables = BlockTables(problem, None if rk45 else integrator.substeps)
    task = tables.task
    torque = TorqueMap.of(problem.chart, B, problem.torque_limit)
    max_error = np.array(np.broadcast_to(problem.max_error, (B, 2)), dtype=float)
    pp = problem.plant.kernel_constants(B)
    columns = ctrl.diagnostic_columns
    n_rec = N // every + 1
    rec, rec_diag = loop_buffers(inside, n_rec, B, columns)
    recording = Recording(rec["x"], rec["u"], rec["tau"], rec["tau_command"], rec_diag)
    X = problem.x0.copy()
    stops = StopLog(B, task.ref_width)
    has_d = problem.disturbance is not None
    if rk45:
        integ = (integrator.rtol, integrator.atol, integrator.max_steps) + _kd.pack(problem.disturbance, B)
        substeps = 1
    else:
        integ = (0.0, 0.0, 0) + _kd.pack(None, B)
        substeps = tables.substeps
    kernels = ctrl.kernels(_PLANTS[RK45 if rk45 else RK4])
    state = None
    for n0 in range(0, N + 1, BLOCK):
        nb = min(BLOCK, N + 1 - n0)
        ref, dist, noise = tables.block(n0, nb)
        if dist is None:
            dist = np.zeros((1, nb, 3, 3))
        if state is None:
            state = _first_state(problem, ctrl, task, ref, noise)
        running = stops.running
        ctrl.before_block(state, n0, nb)
        args = (Loop(X, n0, nb, N, h, every, stops.STOP, stops.XBAD, torque.limit, torque.has_limit),
                task.kernel_arrays(ref, noise, max_error, torque),
                ModelPlantArrays(pp, dist, has_d, substeps, *integ), state.fields, recording)
        if threads == 1:
            kernels.closed_loop(*args)
        else:
            with _PARALLEL:
                numba.set_num_threads(threads)
                kernels.closed_loop_parallel(*args)
        state.n = n0 + nb
        new = np.flatnonzero(running & (stops.STOP[:, 1] != Stop.RUNNING))
        for b in new:
            k = stops.STOP[b, 0] - n0
            stops.ref_chi[b] = task.stop_reference(ref, k) if k < nb else task.reference_at(int(stops.STOP[b, 0]))
        if throw and new.size:
            raise SimulationError(f"run {int(new[0])} {stops.message(int(new[0]), problem)}")
        if progress is not None:
            progress(min(n0 + nb, N), N)
    return LoopOutput(split(rec, rec_diag, inside, columns), stops, tables.reference.grid if every == 1 else None)
