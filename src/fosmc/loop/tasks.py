"""The task on the Python side of the loop: what the drivers do differently for the chart and the full pose.

A task (docs/design.md, "Tasks") is what the controller sees and commands; its compiled half
is a kernel module (:mod:`fosmc.kernels.chart`, :mod:`fosmc.kernels.pose`) that the generated
loop calls. The drivers need a Python half too — the reference table, the noise width, the
measurement a Python-level step takes, the stop test and the torque map one sample at a
time, what a stop remembers of the reference, the series recorded by default — and this
module holds it, one class per task, so that :mod:`fosmc.loop.driver`, :mod:`fosmc.loop.compiled`,
:mod:`fosmc.loop.tables` and :mod:`fosmc.loop.recording` are written once for both:

==================  ===========================================  ==========================================
                    chart (the paper's χ = [y, Θ])                pose (a plane path, ``reference.kind = "path"``)
==================  ===========================================  ==========================================
reference table     χ_d, χ̇_d, χ̈_d (nb, 3, 2)                    [x_d, y_d, Θ_d, v_d, ω_d, v̇_d, ω̇_d, cos, sin] (nb, 9)
sensor noise        [y, Θ, ẏ, Θ̇]                                 [x, y, Θ, v, ω]
measurement         :class:`~fosmc.controllers.base.Measurement`  :class:`~fosmc.pose.PoseMeasurement`
torque map          τ = (TᵀB)⁻¹ u at the measured heading         τ = (r_w/2)[F + M/R, F − M/R]
a stop keeps        χ_d                                           [x_d, y_d, Θ_d]
==================  ===========================================  ==========================================
"""

from __future__ import annotations

import numpy as np

from fosmc.controllers.base import Measurement
from fosmc.loop.control import control_step, pose_control_step
from fosmc.pose import PathTable, PoseMeasurement
from fosmc.trajectories import ReferenceSample, ReferenceTable

__all__ = ["TaskSide", "ChartSide", "PoseSide", "task_of"]


class TaskSide:
    """The Python half of a task for one problem (see the module docstring for what each gives)."""

    name = ""
    noise_width = 0  #: channels of a row of sensor noise
    ref_width = 0  #: what a stop keeps of the reference, (ref_width,)

    def __init__(self, problem) -> None:
        self.problem = problem


class ChartSide(TaskSide):
    """The paper's chart χ = [y, Θ] (:mod:`fosmc.kernels.chart`)."""

    name = "chart"
    noise_width = 4  #: [y, Θ, ẏ, Θ̇]
    ref_width = 2  #: a stop keeps χ_d

    def table(self, chunk: int):
        """The reference table of the whole horizon, tabulated ``chunk`` samples at a time."""
        p = self.problem
        return ReferenceTable(p.reference, p.h, chunk=chunk, n_total=p.n_steps + 1)

    def kernel_arrays(self, ref, noise, max_error, torque):
        """The task's NamedTuple of a block for the compiled loop."""
        from fosmc.kernels.chart import ChartTask

        return ChartTask(ref, noise, max_error, self.problem.min_abs_sin, torque.half_rw, torque.inv_R)

    def first_measurement(self, ref, noise):
        """The measurement of the problem's x0 with row 0 of the block's noise, and the first reference sample."""
        from fosmc.kernels.plant import measure_batch

        p = self.problem
        B = p.batch_size
        chi, chi_dot = np.empty((B, 2)), np.empty((B, 2))
        measure_batch(p.x0, noise[:, 0], chi, chi_dot)
        return Measurement(chi, chi_dot), self.sample(ref, 0)

    def sample(self, ref, i):
        """Row i of a block's table as the reference a Python-level step takes (batched)."""
        return ReferenceSample(ref[i, 0][None], ref[i, 1][None], ref[i, 2][None]).batched(self.problem.batch_size)

    def stop_reference(self, ref, i):
        """What a stop at row i keeps of the reference (its message reads it): χ_d."""
        return ref[i, 0]

    def reference_at(self, n: int):
        """The same at sample n, outside a block's table."""
        p = self.problem
        return p.reference.sample_grid(np.array([n * p.h])).chi[0, 0]

    def check(self, x, ref, i, max_error, codes) -> None:
        """The stop test of every run's true state x (B, 5) at row i, into ``codes`` where it is 0."""
        from fosmc.kernels.chart import check_rows

        check_rows(x, ref, i, max_error, self.problem.min_abs_sin, codes)

    def measure(self, plant, noise):
        """What the controller sees from the plant now, with a row of sensor noise."""
        chi, chi_dot = plant.measure(noise)
        return Measurement(chi, chi_dot)

    def control(self, ctrl, state, t, measurement, sample, torque):
        """u, τ_cmd, τ and the state after the controller's step (:func:`fosmc.loop.control.control_step`)."""
        return control_step(ctrl, state, t, measurement.chi, measurement.chi_dot, sample, torque)


class PoseSide(TaskSide):
    """The full pose of a plane path (:mod:`fosmc.kernels.pose`, docs/pose.md)."""

    name = "pose"
    noise_width = 5  #: [x, y, Θ, v, ω]
    ref_width = 3  #: a stop keeps [x_d, y_d, Θ_d]

    def table(self, chunk: int):
        p = self.problem
        return PathTable(p.reference, p.h, chunk=chunk, n_total=p.n_steps + 1)

    def kernel_arrays(self, ref, noise, max_error, torque):
        from fosmc.kernels.pose import PoseTask

        return PoseTask(ref, noise, max_error, torque.half_rw, torque.inv_R)

    def first_measurement(self, ref, noise):
        p = self.problem
        x0, first = p.x0, noise[:, 0]
        return PoseMeasurement(x0[:, :3] + first[:, :3], x0[:, 3:] + first[:, 3:]), ref[0:1]

    def sample(self, ref, i):
        return ref[i:i + 1]

    def stop_reference(self, ref, i):
        return ref[i, :3]

    def reference_at(self, n: int):
        p = self.problem
        return PathTable(p.reference, p.h, t0=n * p.h, chunk=1).rows(0, 1)[0, :3]

    def check(self, x, ref, i, max_error, codes) -> None:
        from fosmc.kernels.pose import check_rows

        check_rows(x, ref, i, max_error, codes)

    def measure(self, plant, noise):
        pose, nu = plant.measure_pose(noise)
        return PoseMeasurement(pose, nu)

    def control(self, ctrl, state, t, measurement, sample, torque):
        """u, τ_cmd, τ and the state after the controller's step (:func:`fosmc.loop.control.pose_control_step`)."""
        return pose_control_step(ctrl, state, t, measurement, sample, torque)


def task_of(problem) -> TaskSide:
    """The Python half of the problem's task."""
    return PoseSide(problem) if problem.task == "pose" else ChartSide(problem)
