"""Classical sliding mode control with a boundary layer (Slotine & Li), on the χ-chart.

For each channel of the chart dynamics (2.6), with χ̄ = χ_d − χ, the sliding variable and the
law are (Slotine & Li 1991, eq. (7.3), (7.19)–(7.20), the boundary layer of §7.2)::

    s = χ̄̇ + λ χ̄,
    u = M̄₀(Θ) (χ̈_d + λ χ̄̇ + k sat(s / φ)) + V̄₀(Θ, Θ̇) χ̇,

with the nominal model M̄₀, V̄₀ (friction, τ_d and parameter errors are the uncertainty the
gain k must dominate). If the true χ̈ differs from the commanded acceleration by at most F
(m/s², rad/s²) and k ≥ F + η, then ṡ = −k sat(s/φ) + Δ with |Δ| ≤ F: outside the boundary
layer s s̈ign ≤ −η |s| (the sliding condition), so |s| ≤ φ is reached in finite time and
stays; inside it, χ̄ = s filtered by 1/(p + λ), so **the tracking error is bounded by
φ / λ** once the layer is reached (Slotine & Li's ε = φ / λ^{n−1} with n = 2). Inside
the layer the law is linear, ṡ = −(k/φ) s + Δ: the boundary layer trades the chattering of
sign(s) for that steady-state error.

References
----------
.. [1] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall 1991, §7.1–7.2
   (sliding surfaces, the sliding condition, boundary layers, eq. (7.19)–(7.20)).
.. [2] J.-J. E. Slotine, "Sliding controller design for non-linear systems", International
   Journal of Control 40(2):421–434, 1984.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from fosmc.config import per_run
from fosmc.controllers.base import CompiledController, Measurement, gain_rows, require_positive, stack_pairs
from fosmc.controllers.nominal import describe_nominal, has_offset, nominal_columns
from fosmc.kernels._jit import njit
from fosmc.kernels.chart_model import inverse
from fosmc.robot import RobotParams
from fosmc.trajectories import ReferenceSample

__all__ = ["SMC", "SMCKernel", "smc_step", "build"]

# Columns of the gain row: λ, k, 1/φ per channel, nominal m, I, m d.
G_LAM, G_K, G_INV_PHI = 0, 2, 4
G_MASS, G_INERTIA, G_MD = 6, 7, 8
N_G = 9


class SMCKernel(NamedTuple):
    """The compiled state: the law is static, so only the gain rows."""

    G: np.ndarray  #: (B, N_G) per-run gain rows
    has_offset: bool  #: the nominal centre of mass lies off the axle


@njit(inline="always")
def smc_step(state, b, n, meas, ref, row, diag):
    """One sample of run b: u = M̄₀ (χ̈_d + λχ̄̇ + k sat(s/φ)) + V̄₀χ̇; writes s into diag[0:2]."""
    g = state.G[b]
    y, theta, y_dot, theta_dot, sin_theta, cos_theta = meas
    e0 = ref[row, 0, 0] - y  # χ̄ = χ_d − χ
    e1 = ref[row, 0, 1] - theta
    de0 = ref[row, 1, 0] - y_dot  # χ̄̇
    de1 = ref[row, 1, 1] - theta_dot
    s0 = de0 + g[G_LAM] * e0
    s1 = de1 + g[G_LAM + 1] * e1
    a0 = ref[row, 2, 0] + g[G_LAM] * de0 + g[G_K] * min(max(s0 * g[G_INV_PHI], -1.0), 1.0)
    a1 = ref[row, 2, 1] + g[G_LAM + 1] * de1 + g[G_K + 1] * min(max(s1 * g[G_INV_PHI + 1], -1.0), 1.0)
    diag[0], diag[1] = s0, s1
    return inverse(a0, a1, y_dot, theta_dot, sin_theta, cos_theta, g[G_MASS], g[G_INERTIA], g[G_MD], state.has_offset)


class SMC(CompiledController):
    """Boundary-layer sliding mode control on the χ-chart (Slotine & Li 1991, §7.2).

    Parameters
    ----------
    h : float
        Control period in s.
    nominal : RobotParams
        The model the controller knows (mass, inertia, com_offset; no friction).
    lam : pair or (B, 2) array
        λ > 0 of s = χ̄̇ + λχ̄, 1/s.
    gain : pair or (B, 2) array
        k > 0, the switching gain in χ̈ units (m/s², rad/s²).
    boundary : pair or (B, 2) array
        φ > 0, the boundary-layer width on s (m/s, rad/s).
    """

    name = "smc"
    diagnostics = ("r",)
    step_kernel = smc_step
    diagnostic_columns = {"r": (0, 2)}

    def __init__(self, h: float, nominal: RobotParams | None = None, *, lam=(5.0, 5.0), gain=(1.0, 1.0),
                 boundary=(0.05, 0.05)) -> None:
        super().__init__(h)
        self.nominal = RobotParams() if nominal is None else nominal
        self.lam, self.gain, self.boundary = (stack_pairs(lam, "lam"), stack_pairs(gain, "gain"),
                                              stack_pairs(boundary, "boundary"))
        require_positive(lam=self.lam, gain=self.gain, boundary=self.boundary)

    def kernel_gains(self, batch: int) -> np.ndarray:
        """The per-run gain rows (B, N_G) of :func:`smc_step`."""
        g = gain_rows(batch, N_G, {G_LAM: self.lam, G_K: self.gain, G_INV_PHI: 1.0 / self.boundary})
        nominal_columns(g, self.nominal, G_MASS)
        return g

    def kernel_state(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> SMCKernel:
        return SMCKernel(self.kernel_gains(batch), has_offset(self.nominal))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "lam": self.lam.tolist(), "gain": self.gain.tolist(),
                "boundary": self.boundary.tolist(), "nominal": describe_nominal(self.nominal)}


def build(problem) -> SMC:
    """The registry builder: gains per run from the scenarios' ``[smc]`` tables."""
    runs = problem.scenarios
    return SMC(problem.h, problem.nominal, lam=per_run(runs, "smc.lam"), gain=per_run(runs, "smc.gain"),
               boundary=per_run(runs, "smc.boundary"))
