"""fosmc's own (v, ω) plant behind the plant protocol: the Python-level driver's model plant.

The state x = [x, y, Θ, v, ω] of B runs is advanced over each control period with the
torque held (zero-order hold): by the compiled RK4 of :mod:`fosmc.kernels.plant` with τ_d
tabulated at its stage times (the arithmetic of the compiled loop, so that a controller
written in plain Python gives the same bits as a compiled one), or by any other
:class:`~fosmc.integrators.Integrator` through its ``step`` (RK45 through scipy, a
subclass). Its compiled fast path, the whole loop in numba, is :mod:`fosmc.loop.compiled`
over :mod:`fosmc.kernels.model_plant`.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.1)–(2.4).
"""

from __future__ import annotations

import numpy as np

from fosmc.integrators import RK4
from fosmc.kernels import plant as _kp
from fosmc.kernels.stops import Stop

__all__ = ["ModelPlant"]


class ModelPlant:
    """The model plant of a :class:`~fosmc.problem.Problem` (the protocol of :mod:`fosmc.loop.protocol`).

    Parameters
    ----------
    problem : fosmc.problem.Problem
        Its plant (the true robot), integrator, disturbance, initial states and h.
    """

    name = "model"
    records: dict = {}

    def __init__(self, problem) -> None:
        self.problem = problem
        integrator = problem.integrator
        # The built-in RK4 runs compiled; a subclass (it may override step) or another method runs its own step.
        self.rk4 = isinstance(integrator, RK4) and type(integrator).step is RK4.step
        self.tau_d_substeps = integrator.substeps if self.rk4 else None
        self.pp = problem.plant.kernel_constants(problem.batch_size)
        self.reset()

    def reset(self) -> None:
        self.x = self.problem.x0.copy()
        self.x_prev = self.x.copy()
        self._reported: set[int] = set()

    def state(self) -> np.ndarray:
        return self.x

    def measure(self, noise):
        B = self.x.shape[0]
        chi, chi_dot = np.empty((B, 2)), np.empty((B, 2))
        _kp.measure_batch(self.x, noise, chi, chi_dot)  # (2.4) with libm's sine, as in the compiled loop
        return chi, chi_dot

    def measure_pose(self, noise):
        """The pose [x, y, Θ] and ν = [v, ω] (B, 3), (B, 2), with the sensor noise (B or 1, 5) added (the pose task)."""
        return self.x[:, :3] + noise[:, :3], self.x[:, 3:] + noise[:, 3:]

    def check(self, codes, details) -> None:
        """The model has no stop reason of its own (the task's test covers its state)."""

    def advance(self, n, i, tau, dist, running):
        p = self.problem
        self.x_prev = self.x.copy()
        failed = {}
        if self.rk4:
            _kp.rk4_batch(self.x, tau, self.pp, dist, p.disturbance is not None, p.h, self.tau_d_substeps)
        else:
            integrator, disturbance = p.integrator, p.disturbance
            held = p.plant.held(tau.copy())  # zero-order hold over [t_n, t_n + h)
            dfun = (lambda s: None) if disturbance is None else disturbance
            self.x = np.ascontiguousarray(integrator.step(lambda s, y: held(s, y, dfun(s)), n * p.h, self.x, p.h))
            for b, why in integrator.failures.items():
                if running[b] and b not in self._reported:  # the integrator gave up on this run
                    self._reported.add(b)
                    failed[b] = (Stop.INTEGRATOR_FAILED, why)
        stopped = ~running
        if stopped.any():
            self.x[stopped] = self.x_prev[stopped]  # hold the last valid state; its series become NaN
        return failed

    def hold(self, runs) -> None:
        self.x[runs] = self.x_prev[runs]

    def record(self, k, buffers) -> None:
        """Nothing of its own: x is the whole state."""

    def describe(self) -> dict:
        return self.problem.integrator.describe()
