"""Super-twisting second-order sliding mode control (Levant), on the χ-chart.

For each channel of the chart dynamics (2.6), with χ̄ = χ_d − χ, the sliding variable
s = χ̄̇ + λχ̄ has relative degree one with respect to the commanded acceleration, and the
super-twisting algorithm (Levant 1993) drives s *and* ṡ to zero in finite time with a
continuous control::

    u = M̄₀(Θ) (χ̈_d + λχ̄̇ + k₁ |s|^{1/2} sign(s) + w) + V̄₀(Θ, Θ̇) χ̇,     ẇ = k₂ sign(s),

with the nominal model M̄₀, V̄₀. If the true χ̈ is the commanded one plus Δ(t), then with
x₁ = s and x₂ = −(w + Δ) the loop is the super-twisting system

    ẋ₁ = −k₁ |x₁|^{1/2} sign(x₁) + x₂,     ẋ₂ = −k₂ sign(x₁) − Δ̇,

whose perturbation −Δ̇ the gains must dominate (for |Δ̇| ≤ L, Levant's usual choice is
k₁ ≈ 1.5 √L, k₂ ≈ 1.1 L; Moreno & Osorio 2012 give sufficient conditions from their
Lyapunov function). **Unperturbed** (the nominal plant, Δ ≡ 0), Moreno & Osorio's strict
Lyapunov function is V = ζᵀ P ζ with ζ = [|x₁|^{1/2} sign(x₁), x₂] and

    P = ½ [[4k₂ + k₁², −k₁], [−k₁, 2]],    V̇ = −|x₁|^{−1/2} ζᵀ Q ζ,
    Q = (k₁/2) [[2k₂ + k₁², −k₁], [−k₁, 1]],

both positive definite for any k₁, k₂ > 0, so V̇ ≤ −γ V^{1/2} with
γ = λ_min(P)^{1/2} λ_min(Q) / λ_max(P), and x reaches 0 within
**T ≤ 2 V(ζ₀)^{1/2} / γ** (:func:`lyapunov_reaching_bound`). On the control grid w is
integrated by forward Euler (w acting at t_n is w(t_n); then w(t_{n+1}) = w(t_n) + h k₂ sign(s_n)),
so the discrete loop reaches a band |s| = O(h²), |ṡ| = O(h) rather than 0 (Levant 1993).

References
----------
.. [1] A. Levant, "Sliding order and sliding accuracy in sliding mode control",
   International Journal of Control 58(6):1247–1263, 1993.
.. [2] J. A. Moreno, M. Osorio, "Strict Lyapunov functions for the super-twisting algorithm",
   IEEE Transactions on Automatic Control 57(4):1035–1040, 2012 (the quadratic form P, Q
   and the reaching-time estimate used here).
.. [3] A. Levant, "Higher-order sliding modes, differentiation and output-feedback control",
   International Journal of Control 76(9–10):924–941, 2003 (gain choice).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fosmc.config import per_run
from fosmc.controllers.base import CompiledController, Measurement, gain_rows, require_positive, stack_pairs
from fosmc.controllers.nominal import describe_nominal, has_offset, nominal_columns
from fosmc.kernels._jit import njit
from fosmc.kernels.chart_model import inverse
from fosmc.robot import RobotParams
from fosmc.trajectories import ReferenceSample

__all__ = ["SuperTwisting", "SuperTwistingKernel", "super_twisting_step", "lyapunov_matrices",
           "lyapunov_reaching_bound", "build"]

# Columns of the gain row: λ, k₁, k₂ per channel, nominal m, I, m d.
G_LAM, G_K1, G_K2 = 0, 2, 4
G_MASS = 6
N_G = 9


class SuperTwistingKernel(NamedTuple):
    """The compiled state: gain rows and the integral term w of each run."""

    G: np.ndarray  #: (B, N_G) per-run gain rows
    W: np.ndarray  #: (B, 2) the integral term w (χ̈ units), updated in place
    h: float  #: control period, s
    has_offset: bool  #: the nominal centre of mass lies off the axle


@njit(inline="always")
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(inline="always")
def super_twisting_step(state, b, n, meas, ref, row, diag):
    """One sample of run b (see the module docstring); writes s into diag[0:2] and w into diag[2:4]."""
    g = state.G[b]
    w = state.W[b]
    y, theta, y_dot, theta_dot, sin_theta, cos_theta = meas
    e0 = ref[row, 0, 0] - y  # χ̄ = χ_d − χ
    e1 = ref[row, 0, 1] - theta
    de0 = ref[row, 1, 0] - y_dot  # χ̄̇
    de1 = ref[row, 1, 1] - theta_dot
    s0 = de0 + g[G_LAM] * e0
    s1 = de1 + g[G_LAM + 1] * e1
    sg0, sg1 = _sign(s0), _sign(s1)
    a0 = ref[row, 2, 0] + g[G_LAM] * de0 + g[G_K1] * math.sqrt(abs(s0)) * sg0 + w[0]
    a1 = ref[row, 2, 1] + g[G_LAM + 1] * de1 + g[G_K1 + 1] * math.sqrt(abs(s1)) * sg1 + w[1]
    diag[0], diag[1], diag[2], diag[3] = s0, s1, w[0], w[1]
    # w(t_n) acted at this sample; w(t_{n+1}) = w(t_n) + h k₂ sign(s_n) acts at the next
    w[0] += state.h * g[G_K2] * sg0
    w[1] += state.h * g[G_K2 + 1] * sg1
    return inverse(a0, a1, y_dot, theta_dot, sin_theta, cos_theta, g[G_MASS], g[G_MASS + 1], g[G_MASS + 2],
                   state.has_offset)


def lyapunov_matrices(k1: float, k2: float) -> tuple[np.ndarray, np.ndarray]:
    """Moreno & Osorio's P and Q of the unperturbed super-twisting system (module docstring), (2, 2) each."""
    P = 0.5 * np.array([[4.0 * k2 + k1 * k1, -k1], [-k1, 2.0]])
    Q = 0.5 * k1 * np.array([[2.0 * k2 + k1 * k1, -k1], [-k1, 1.0]])
    return P, Q


def lyapunov_reaching_bound(s0: float, z0: float, k1: float, k2: float) -> float:
    """The bound T ≤ 2 V(ζ₀)^{1/2} / γ on the time to reach s = ṡ = 0 without perturbation.

    ``s0`` is s(0) and ``z0`` = x₂(0) = −w(0) on the nominal plant (0 for a fresh controller).

    References
    ----------
    .. [2] Moreno & Osorio 2012, the reaching-time estimate of their quadratic Lyapunov function.
    """
    P, Q = lyapunov_matrices(k1, k2)
    zeta = np.array([math.sqrt(abs(s0)) * math.copysign(1.0, s0) if s0 else 0.0, z0])
    p_eig, q_eig = np.linalg.eigvalsh(P), np.linalg.eigvalsh(Q)
    gamma = math.sqrt(p_eig[0]) * q_eig[0] / p_eig[-1]
    return 2.0 * math.sqrt(float(zeta @ P @ zeta)) / gamma


class SuperTwisting(CompiledController):
    """Super-twisting control on the χ-chart (Levant 1993; Moreno & Osorio 2012).

    Parameters
    ----------
    h : float
        Control period in s.
    nominal : RobotParams
        The model the controller knows.
    lam : pair or (B, 2) array
        λ > 0 of s = χ̄̇ + λχ̄, 1/s.
    k1, k2 : pair or (B, 2) array
        The super-twisting gains (> 0): k₁ on |s|^{1/2} sign(s), k₂ of ẇ = k₂ sign(s).
    """

    name = "super_twisting"
    diagnostics = ("r", "w")
    step_kernel = super_twisting_step
    diagnostic_columns = {"r": (0, 2), "w": (2, 4)}

    def __init__(self, h: float, nominal: RobotParams | None = None, *, lam=(5.0, 5.0), k1=(1.0, 1.0),
                 k2=(1.0, 1.0)) -> None:
        super().__init__(h)
        self.nominal = RobotParams() if nominal is None else nominal
        self.lam, self.k1, self.k2 = stack_pairs(lam, "lam"), stack_pairs(k1, "k1"), stack_pairs(k2, "k2")
        require_positive(lam=self.lam, k1=self.k1, k2=self.k2)

    def kernel_gains(self, batch: int) -> np.ndarray:
        """The per-run gain rows (B, N_G) of :func:`super_twisting_step`."""
        g = gain_rows(batch, N_G, {G_LAM: self.lam, G_K1: self.k1, G_K2: self.k2})
        nominal_columns(g, self.nominal, G_MASS)
        return g

    def kernel_state(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> SuperTwistingKernel:
        return SuperTwistingKernel(self.kernel_gains(batch), np.zeros((batch, 2)), self.h, has_offset(self.nominal))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "lam": self.lam.tolist(), "k1": self.k1.tolist(), "k2": self.k2.tolist(),
                "nominal": describe_nominal(self.nominal)}


def build(problem) -> SuperTwisting:
    """The registry builder: gains per run from the scenarios' ``[super_twisting]`` tables."""
    runs = problem.scenarios
    return SuperTwisting(problem.h, problem.nominal, lam=per_run(runs, "super_twisting.lam"),
                         k1=per_run(runs, "super_twisting.k1"), k2=per_run(runs, "super_twisting.k2"))
