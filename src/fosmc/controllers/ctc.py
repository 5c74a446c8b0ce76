"""Computed torque with PD (``ctc_pd``) or PID (``ctc_pid``) feedback, in the χ-chart.

The nominal model (2.6) is inverted for a desired acceleration that puts linear error
dynamics on each channel (Slotine & Li 1991, §9.1; Spong, Hutchinson & Vidyasagar 2006,
§8.3), with χ̄ = χ_d − χ and the integral ι = ∫₀ᵗ χ̄ dt::

    u = M̄₀(Θ) (χ̈_d + K_d χ̄̇ + K_p χ̄ + K_i ι) + V̄₀(Θ, Θ̇) χ̇.

On the nominal plant without disturbance the true χ̈ is the commanded one, so each channel
obeys **χ̄̈ + K_d χ̄̇ + K_p χ̄ = 0** (PD) or χ̄⃛ + K_d χ̄̈ + K_p χ̄̇ + K_i χ̄ = 0 (PID), linear
with constant coefficients: the closed-form solution is the test of this module. PD is
stable for K_p, K_d > 0; PID for K_d K_p > K_i > 0 (Routh–Hurwitz). Any model error or
disturbance enters as an acceleration the feedback must reject: PD leaves a steady error
(Δ / K_p for a constant Δ), PID removes a constant one.

On the control grid ι is the left Riemann sum: ι acting at t_n is h Σ_{j<n} χ̄(t_j), then
ι(t_{n+1}) = ι(t_n) + h χ̄(t_n). There is no anti-windup: the integral keeps integrating
while the torque limit clips u (the classical law, as the tournament compares it).

References
----------
.. [1] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall 1991, §9.1.
.. [2] M. W. Spong, S. Hutchinson, M. Vidyasagar, "Robot Modeling and Control", Wiley 2006,
   §8.3 (inverse dynamics, computed torque with PD and PID outer loops).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from fosmc.config import per_run
from fosmc.controllers.base import CompiledController, Measurement, gain_rows, stack_pairs
from fosmc.controllers.nominal import describe_nominal, has_offset, nominal_columns
from fosmc.kernels._jit import njit
from fosmc.kernels.chart_model import inverse
from fosmc.robot import RobotParams
from fosmc.trajectories import ReferenceSample

__all__ = ["ComputedTorque", "CTCKernel", "ctc_step", "build_pd", "build_pid"]

# Columns of the gain row: K_p, K_d, K_i per channel, nominal m, I, m d.
G_KP, G_KD, G_KI = 0, 2, 4
G_MASS = 6
N_G = 9


class CTCKernel(NamedTuple):
    """The compiled state: gain rows and the error integral ι of each run."""

    G: np.ndarray  #: (B, N_G) per-run gain rows
    IOTA: np.ndarray  #: (B, 2) ι = ∫χ̄ dt (m·s, rad·s), updated in place
    h: float  #: control period, s
    has_offset: bool  #: the nominal centre of mass lies off the axle


@njit(inline="always")
def ctc_step(state, b, n, meas, ref, row, diag):
    """One sample of run b: u = M̄₀ (χ̈_d + K_d χ̄̇ + K_p χ̄ + K_i ι) + V̄₀ χ̇; writes ι into diag[0:2]."""
    g = state.G[b]
    iota = state.IOTA[b]
    y, theta, y_dot, theta_dot, sin_theta, cos_theta = meas
    e0 = ref[row, 0, 0] - y  # χ̄ = χ_d − χ
    e1 = ref[row, 0, 1] - theta
    de0 = ref[row, 1, 0] - y_dot  # χ̄̇
    de1 = ref[row, 1, 1] - theta_dot
    a0 = ref[row, 2, 0] + g[G_KD] * de0 + g[G_KP] * e0 + g[G_KI] * iota[0]
    a1 = ref[row, 2, 1] + g[G_KD + 1] * de1 + g[G_KP + 1] * e1 + g[G_KI + 1] * iota[1]
    diag[0], diag[1] = iota[0], iota[1]
    # ι(t_n) acted at this sample; ι(t_{n+1}) = ι(t_n) + h χ̄(t_n) acts at the next
    iota[0] += state.h * e0
    iota[1] += state.h * e1
    return inverse(a0, a1, y_dot, theta_dot, sin_theta, cos_theta, g[G_MASS], g[G_MASS + 1], g[G_MASS + 2],
                   state.has_offset)


class ComputedTorque(CompiledController):
    """Computed torque with PD or PID feedback on the χ-chart (module docstring).

    Parameters
    ----------
    h : float
        Control period in s.
    nominal : RobotParams
        The model the controller knows.
    kp, kd : pair or (B, 2) array
        K_p > 0 (1/s²) and K_d > 0 (1/s).
    ki : pair or (B, 2) array
        K_i ≥ 0 (1/s³); 0 in both channels is the PD law.
    name : {"ctc_pd", "ctc_pid"}
        The registry name it reports.
    """

    name = "ctc_pd"
    diagnostics = ("integral",)
    step_kernel = ctc_step
    diagnostic_columns = {"integral": (0, 2)}

    def __init__(self, h: float, nominal: RobotParams | None = None, *, kp=(25.0, 25.0), kd=(10.0, 10.0),
                 ki=(0.0, 0.0), name: str = "ctc_pd") -> None:
        super().__init__(h)
        self.nominal = RobotParams() if nominal is None else nominal
        self.kp, self.kd, self.ki = stack_pairs(kp, "kp"), stack_pairs(kd, "kd"), stack_pairs(ki, "ki")
        if np.any(self.kp <= 0) or np.any(self.kd <= 0):
            raise ValueError(f"`kp` and `kd` must be > 0, got {self.kp.tolist()} and {self.kd.tolist()}")
        if np.any(self.ki < 0):
            raise ValueError(f"`ki` must be >= 0, got {self.ki.tolist()}")
        if name not in ("ctc_pd", "ctc_pid"):
            raise ValueError(f"`name` must be 'ctc_pd' or 'ctc_pid', got {name!r}")
        self.name = name

    def kernel_gains(self, batch: int) -> np.ndarray:
        """The per-run gain rows (B, N_G) of :func:`ctc_step`."""
        g = gain_rows(batch, N_G, {G_KP: self.kp, G_KD: self.kd, G_KI: self.ki})
        nominal_columns(g, self.nominal, G_MASS)
        return g

    def kernel_state(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> CTCKernel:
        return CTCKernel(self.kernel_gains(batch), np.zeros((batch, 2)), self.h, has_offset(self.nominal))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kp": self.kp.tolist(), "kd": self.kd.tolist(), "ki": self.ki.tolist(),
                "nominal": describe_nominal(self.nominal)}


def build_pd(problem) -> ComputedTorque:
    """The registry builder of ``ctc_pd``: gains per run from the ``[ctc_pd]`` tables."""
    runs = problem.scenarios
    return ComputedTorque(problem.h, problem.nominal, kp=per_run(runs, "ctc_pd.kp"), kd=per_run(runs, "ctc_pd.kd"),
                          name="ctc_pd")


def build_pid(problem) -> ComputedTorque:
    """The registry builder of ``ctc_pid``: gains per run from the ``[ctc_pid]`` tables."""
    runs = problem.scenarios
    return ComputedTorque(problem.h, problem.nominal, kp=per_run(runs, "ctc_pid.kp"), kd=per_run(runs, "ctc_pid.kd"),
                          ki=per_run(runs, "ctc_pid.ki"), name="ctc_pid")
