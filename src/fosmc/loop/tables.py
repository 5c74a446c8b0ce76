"""The time-only inputs of the loop, tabulated per block of control periods.

The reference, the disturbance at the integrator's stage times and the sensor noise are
functions of t alone: they are evaluated vectorised over a block of samples, outside the
sample loop, and every driver reads the same tables, so every driver sees the same numbers.
"""

from __future__ import annotations

import numpy as np

from fosmc.kernels import disturbance as _kd
from fosmc.problem import Problem

__all__ = ["BLOCK", "REF_CHUNK", "BlockTables"]

#: Control periods tabulated and run per call of the compiled loop (time-only inputs are
#: tabulated ahead per block). A constant: τ_d's sines are anchored at each block's start
#: (angle addition, :func:`fosmc.kernels.disturbance.tau_d_table`), so another block length
#: would round them differently.
BLOCK = 512
#: Samples of the reference tabulated per call of its ``sample_grid`` (64 blocks: one call
#: for a 20 s run at 1 ms, a bounded table for long ones).
REF_CHUNK = 64 * BLOCK


class BlockTables:
    """Time-only inputs for blocks of control periods, vectorised over time.

    ``block(n0, nb)`` returns the reference ``REF`` at t_n = n h (the task's rows: (nb, 3, 2) on
    the chart, (nb, 9) on a plane path; :mod:`fosmc.loop.tasks`), the disturbance ``DIST`` at
    the RK4 stage times of each period (B or 1, nb, 3 substeps, 3; None for an adaptive
    integrator; evaluated once per distinct time, the end of a period being t_{n+1}) and the
    sensor noise ``NOISE`` (B or 1, nb, 4 on the chart, 5 on a path), run-major. Every driver
    uses these same tables, so they see the same numbers.
    """

    def __init__(self, problem: Problem, substeps: int | None):
        from fosmc.loop.tasks import task_of

        self.problem, self.substeps = problem, substeps
        self.task = task_of(problem)
        self._zero_dist = np.zeros((1, BLOCK, 3 * (substeps or 1), 3))
        self._zero_noise = np.zeros((1, BLOCK, self.task.noise_width))
        # τ_d by the kernel formula when every term is exactly a shipped kind; anything else (a
        # user's term, a subclass that may override the formula) by its own sample_grid.
        self._pack = None
        d = problem.disturbance
        if substeps is not None and d is not None:
            if _kd.has_kernel(d):
                self._pack = _kd.pack(d, problem.batch_size)
                # cos/sin(ω q δ) of the 2S·BLOCK + 1 stage times q δ, δ = h/(2S), of a block's periods
                self._rot = _kd.rotations(self._pack[0], self._pack[1], self._pack[2], 0.5 * (problem.h / substeps),
                                          2 * substeps * BLOCK + 1)

        self.reference = self.task.table(REF_CHUNK)

    def block(self, n0: int, nb: int):
        p, h = self.problem, self.problem.h
        ref = self.reference.rows(n0, nb)
        dist = None
        if self.substeps is not None:
            if p.disturbance is None:
                dist = self._zero_dist[:, :nb]
            else:
                # Stage times of substep i of period n: t_n + 2i·δ, t_n + (2i+1)·δ, t_n + (2i+2)·δ
                # with δ = h/(2S); the last one of a period is t_{n+1} = (n+1) h itself, shared with the
                # next period's first, so τ_d is evaluated at 2S times per period instead of 3S.
                S = self.substeps
                if self._pack is not None:
                    # τ_d by the compiled formulas of fosmc.kernels.disturbance, run-major.
                    dist = np.empty((self._pack[1].shape[1], nb, 3 * S, 3))
                    _kd.tau_d_table(n0, nb, h, S, *self._pack, *self._rot, dist)
                else:
                    half = 0.5 * (h / S)
                    ends = np.arange(n0, n0 + nb + 1) * h
                    times = np.concatenate([(ends[:nb, None] + np.arange(2 * S)[None, :] * half).reshape(-1),
                                            ends[nb:]])
                    idx = 2 * S * np.arange(nb)[:, None] + (2 * np.arange(S)[:, None] + np.arange(3)).reshape(-1)
                    grid = np.asarray(p.disturbance.sample_grid(times))  # (n_t, runs, 3)
                    dist = np.ascontiguousarray(grid.transpose(1, 0, 2)[:, idx])  # (runs, nb, 3 S, 3)
        if p.sensor is None:
            noise = self._zero_noise[:, :nb]
        else:
            rows = [np.concatenate(p.sensor.next(), axis=1) for _ in range(nb)]
            noise = np.ascontiguousarray(np.stack(rows, axis=1))
        return ref, dist, noise
