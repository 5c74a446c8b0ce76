"""The loop of one problem advanced from outside, one sample at a time: the driver's sequence
with the controller left to the caller.

A caller that decides the torques itself — a gymnasium environment whose agent acts every
control period (:mod:`fosmc.interop.gym`) — cannot hand its loop to
:func:`fosmc.loop.driver.run`, which runs the controller inside. A :class:`Stepper` gives it
the rest of that sequence over any plant of :mod:`fosmc.loop.protocol`, with the same tables
(:class:`fosmc.loop.tables.BlockTables`: the reference, τ_d at the stage times, the sensor
noise) and the task's Python half (:mod:`fosmc.loop.tasks`), in the driver's order::

    check     the plant's own stop reasons (and what it could not advance), then the task's
              test on the true state                                   -> codes (B,)
    measure   the task's measurement with this sample's sensor noise   -> Measurement / PoseMeasurement
    control   (the caller's; :meth:`Stepper.control` runs a shipped controller as the driver does)
    advance   the plant over [t_n, t_n + h) with τ held, n -> n + 1

So the numbers a step sees are the ones ``simulate`` sees at that sample.
"""

from __future__ import annotations

import numpy as np

from fosmc.loop.control import TorqueMap
from fosmc.loop.tables import BLOCK, BlockTables

__all__ = ["Stepper"]


class Stepper:
    """One problem's closed loop, one sample at a time, over a plant of the protocol.

    Parameters
    ----------
    problem : fosmc.problem.Problem
    plant : a plant of :mod:`fosmc.loop.protocol` built for ``problem``

    Attributes
    ----------
    n : int
        The current sample index (t_n = n h).
    task : fosmc.loop.tasks.TaskSide
        The task's Python half (chart or pose).
    torque : fosmc.loop.control.TorqueMap
        The nominal torque map and the actuator limit.
    max_error : (B, 2) array
        ``stop.max_error`` per run.
    """

    def __init__(self, problem, plant) -> None:
        self.problem, self.plant = problem, plant
        self.tables = BlockTables(problem, plant.tau_d_substeps)
        self.task = self.tables.task
        B = problem.batch_size
        self.torque = TorqueMap.of(problem.chart, B, problem.torque_limit)
        self.max_error = np.array(np.broadcast_to(problem.max_error, (B, 2)), dtype=float)
        self.n = 0
        self._block = None

    def reset(self) -> None:
        """Every run at the problem's initial state, n = 0 (the tables from their start)."""
        self.plant.reset()
        self.n, self._n0 = 0, 0
        self._pending: dict[int, tuple] = {}
        self._load(0)

    def _load(self, n0: int) -> None:
        nb = min(BLOCK, self.problem.n_steps + 1 - n0)
        self._n0 = n0
        self._block = self.tables.block(n0, nb)

    @property
    def _i(self) -> int:
        return self.n - self._n0

    def check(self) -> tuple[np.ndarray, dict]:
        """The stop codes (B,) int64 at sample n (:class:`~fosmc.kernels.stops.Stop`) and the details
        of the plant's own reasons: the plant's first, then the task's test on the true state."""
        B = self.problem.batch_size
        codes, details = np.zeros(B, dtype=np.int64), {}
        for b, (code, detail) in self._pending.items():
            codes[b], details[b] = code, detail
        self.plant.check(codes, details)
        ref = self._block[0]
        self.task.check(self.plant.state(), ref, self._i, self.max_error, codes)
        return codes, details

    def measure(self):
        """The task's measurement at sample n (sensor noise included)."""
        return self.task.measure(self.plant, self._block[2][:, self._i])

    def reference(self):
        """The reference at sample n as a controller's step takes it."""
        return self.task.sample(self._block[0], self._i)

    def reference_row(self) -> np.ndarray:
        """Row n of the task's reference table: (3, 2) χ_d, χ̇_d, χ̈_d (chart), (9,) the path's row (pose)."""
        return self._block[0][self._i]

    def stop_reference(self) -> np.ndarray:
        """What a stop at sample n keeps of the reference (χ_d, or [x_d, y_d, Θ_d] on a path)."""
        return self.task.stop_reference(self._block[0], self._i)

    def control(self, ctrl, state, measurement):
        """u, τ_cmd, τ and the state after ``ctrl``'s step at sample n: the driver's control and actuation."""
        return self.task.control(ctrl, state, self.n * self.problem.h, measurement, self.reference(), self.torque)

    def advance(self, tau: np.ndarray, running: np.ndarray | None = None) -> None:
        """The plant over [t_n, t_n + h) with τ (B, 2) held; then n -> n + 1.

        ``running`` (B,) bool: the runs to advance (default all). What the plant could not
        advance is reported by the next :meth:`check`."""
        if self.n >= self.problem.n_steps:
            raise RuntimeError(f"the loop is at its last sample n = {self.n}: reset it")
        if running is None:
            running = np.ones(self.problem.batch_size, dtype=bool)
        dist = self._block[1]
        self._pending = self.plant.advance(self.n, self._i, np.ascontiguousarray(tau, dtype=np.float64),
                                           None if dist is None else dist[:, self._i], running)
        self.n += 1
        if self._i >= self._block[0].shape[0]:
            self._load(self.n)
