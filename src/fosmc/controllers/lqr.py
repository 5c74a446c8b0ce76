"""LQR on the chart's error dynamics linearised about the reference, gain-scheduled along it.

**The linearisation.** The nominal chart model (2.6) with state ξ = [y, Θ, ẏ, Θ̇] and input u
(the "TᵀU" of (3.10)) reads χ̈ = f(χ, χ̇, u) = M̄₀⁻¹ (u − V̄₀ χ̇), i.e. (with the centre of mass
a distance d ahead of the axle, s = sin Θ, c = cos Θ)::

    ÿ = (s²/m) u₁ + Θ̇ (c/s) ẏ + d s Θ̇²,        Θ̈ = (u₂ − m d Θ̇ ẏ / s) / I.

Along the reference (χ_d, χ̇_d, χ̈_d) the input that makes it exact is
u_d = M̄₀(Θ_d) χ̈_d + V̄₀(Θ_d, Θ̇_d) χ̇_d (:func:`fosmc.kernels.chart_model.inverse`). For small
deviations δξ = ξ − ξ_d, δu = u − u_d: δξ̇ = A(t) δξ + B(t) δu with A = [[0, I], [A₂₁, A₂₂]],
B = [[0], [B₂]] and, at the reference (:func:`linearisation`),

    ∂ÿ/∂Θ = 2 s c u₁/m − Θ̇ ẏ / s² + d c Θ̇²,   ∂ÿ/∂ẏ = Θ̇ c/s,   ∂ÿ/∂Θ̇ = ẏ c/s + 2 d s Θ̇,
    ∂Θ̈/∂Θ = m d Θ̇ ẏ c / (s² I),              ∂Θ̈/∂ẏ = −m d Θ̇ / (s I),   ∂Θ̈/∂Θ̇ = −m d ẏ / (s I),
    B₂ = diag(s²/m, 1/I),

(∂ÿ/∂y = ∂Θ̈/∂y = 0). The tracking error x̃ = [χ̄, χ̄̇] = −δξ obeys x̃̇ = A x̃ − B δu.

**The gains.** At the schedule times t_k = k Δ (Δ = ``schedule_step``) over the horizon,
K_k = ``control.lqr(A(t_k), B(t_k), Q, R)`` (python-control; Q = diag(q_error, q_rate),
R = diag(r)): the gain minimising ∫ x̃ᵀQx̃ + δuᵀRδu for the system frozen at t_k, so that
δu = −K_k δξ = K_k x̃ (the sign of B does not change the Riccati solution). Between the
schedule times K is interpolated linearly in t; the law is

    u = u_d(t) + K(t) x̃.

A frozen-time (pointwise) LQR is the standard gain-scheduled design; it is not the
time-varying optimum (the Riccati differential equation), which it approaches when the
reference varies slowly against the closed loop's time constants (the paper's reference
has periods of 10 and 20 s). Its theory, tested: K equals python-control's for the same
matrices, and for small initial errors on the nominal plant the error follows the
linearised closed loop x̃̇ = (A − BK) x̃.

References
----------
.. [1] B. D. O. Anderson, J. B. Moore, "Optimal Control: Linear Quadratic Methods",
   Prentice Hall 1990, ch. 2–3 (the regulator, the algebraic Riccati equation).
.. [2] W. J. Rugh, J. S. Shamma, "Research on gain scheduling", Automatica 36(10):1401–1425,
   2000 (linearisation about a trajectory, frozen-time design).
.. [3] python-control, ``control.lqr`` (https://python-control.readthedocs.io).
.. [4] Kumar & Chaudhary 2025, eq. (2.6).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fosmc._blas import one_blas_thread
from fosmc.config import per_run
from fosmc.controllers.base import CompiledController, Measurement, stack_pairs
from fosmc.controllers.nominal import describe_nominal, has_offset, nominal_columns
from fosmc.kernels._jit import njit
from fosmc.kernels.chart_model import inverse
from fosmc.robot import RobotParams
from fosmc.trajectories import ReferenceSample

__all__ = ["LQR", "LQRKernel", "lqr_step", "linearisation", "schedule_times", "build"]

# Columns of the per-run row: nominal m, I, m d (for u_d).
G_MASS = 0
N_G = 3


def schedule_times(final: float, step: float) -> np.ndarray:
    """The schedule t_k = k Δ, k = 0 … ⌈T/Δ⌉ (at least two points, the last one ≥ T)."""
    n = max(1, math.ceil(final / step - 1e-9))
    return np.arange(n + 1) * step


def linearisation(chi_d, chi_d_dot, chi_d_ddot, mass: float, inertia: float, md: float = 0.0):
    """A (n, 4, 4), B (n, 4, 2) and u_d (n, 2) of the nominal chart model along a reference.

    Parameters
    ----------
    chi_d, chi_d_dot, chi_d_ddot : (n, 2) arrays
        The reference and its derivatives at the linearisation times.
    mass, inertia, md : float
        The nominal m, I and m d.

    Returns
    -------
    A, B, u_d
        δξ̇ = A δξ + B δu about the reference, ξ = [y, Θ, ẏ, Θ̇] (module docstring); u_d the
        input that makes the reference exact.
    """
    chi_d, chi_d_dot, chi_d_ddot = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (chi_d, chi_d_dot, chi_d_ddot))
    n = chi_d.shape[0]
    theta, y_dot, theta_dot = chi_d[:, 1], chi_d_dot[:, 0], chi_d_dot[:, 1]
    s, c = np.sin(theta), np.cos(theta)
    d = md / mass
    # u_d = M̄₀ χ̈_d + V̄₀ χ̇_d (the same expression as fosmc.kernels.chart_model.inverse)
    u0 = mass / s**2 * (chi_d_ddot[:, 0] - theta_dot * c / s * y_dot) - md * theta_dot**2 / s
    u1 = inertia * chi_d_ddot[:, 1] + md * theta_dot * y_dot / s
    A = np.zeros((n, 4, 4))
    A[:, 0, 2] = A[:, 1, 3] = 1.0
    A[:, 2, 1] = 2.0 * s * c * u0 / mass - theta_dot * y_dot / s**2 + d * c * theta_dot**2
    A[:, 2, 2] = theta_dot * c / s
    A[:, 2, 3] = y_dot * c / s + 2.0 * d * s * theta_dot
    A[:, 3, 1] = md * theta_dot * y_dot * c / (s**2 * inertia)
    A[:, 3, 2] = -md * theta_dot / (s * inertia)
    A[:, 3, 3] = -md * y_dot / (s * inertia)
    B = np.zeros((n, 4, 2))
    B[:, 2, 0] = s**2 / mass
    B[:, 3, 1] = 1.0 / inertia
    return A, B, np.stack([u0, u1], axis=1)


class LQRKernel(NamedTuple):
    """The compiled state: the gain schedule of each run and its nominal robot."""

    KTAB: np.ndarray  #: (B, n_k, 2, 4) gains K_k at t_k = k Δ
    G: np.ndarray  #: (B, N_G) nominal m, I, m d
    dt_schedule: float  #: Δ, s
    h: float  #: control period, s
    has_offset: bool  #: the nominal centre of mass lies off the axle


@njit(inline="always")
def lqr_step(state, b, n, meas, ref, row, diag):
    """One sample of run b: u = u_d + K(t_n) x̃, K interpolated in the schedule; writes K x̃ into diag[0:2]."""
    g = state.G[b]
    table = state.KTAB[b]
    y, theta, y_dot, theta_dot, sin_theta, cos_theta = meas
    x0 = ref[row, 0, 0] - y  # x̃ = [χ̄, χ̄̇]
    x1 = ref[row, 0, 1] - theta
    x2 = ref[row, 1, 0] - y_dot
    x3 = ref[row, 1, 1] - theta_dot
    pos = (n * state.h) / state.dt_schedule
    last = table.shape[0] - 2
    k = min(int(pos), last)
    frac = min(pos - k, 1.0)
    xs = (x0, x1, x2, x3)
    du0, du1 = 0.0, 0.0
    for j in range(4):  # K(t_n) x̃, K = (1 − f) K_k + f K_{k+1}
        du0 += ((1.0 - frac) * table[k, 0, j] + frac * table[k + 1, 0, j]) * xs[j]
        du1 += ((1.0 - frac) * table[k, 1, j] + frac * table[k + 1, 1, j]) * xs[j]
    theta_d = ref[row, 0, 1]
    ud0, ud1 = inverse(ref[row, 2, 0], ref[row, 2, 1], ref[row, 1, 0], ref[row, 1, 1], math.sin(theta_d),
                       math.cos(theta_d), g[G_MASS], g[G_MASS + 1], g[G_MASS + 2], state.has_offset)
    diag[0], diag[1] = du0, du1
    return ud0 + du0, ud1 + du1


class LQR(CompiledController):
    """Gain-scheduled LQR about the reference on the χ-chart (module docstring).

    Parameters
    ----------
    h : float
        Control period in s.
    nominal : RobotParams
        The model the controller knows.
    reference : fosmc.trajectories.Reference
        The reference it is linearised about.
    final : float
        Horizon in s (the schedule covers [0, final]).
    q_error, q_rate, r : pair or (B, 2) array
        Diagonals of Q (on χ̄ and χ̄̇) and R (on δu), > 0.
    schedule_step : float
        Δ of the schedule, s.
    """

    name = "lqr"
    diagnostics = ("feedback",)
    step_kernel = lqr_step
    diagnostic_columns = {"feedback": (0, 2)}

    def __init__(self, h: float, nominal: RobotParams, reference, final: float, *, q_error=(625.0, 625.0),
                 q_rate=(25.0, 25.0), r=(0.01, 0.01), schedule_step: float = 0.5) -> None:
        super().__init__(h)
        self.nominal, self.reference, self.final = nominal, reference, float(final)
        self.q_error, self.q_rate, self.r = (stack_pairs(q_error, "q_error"), stack_pairs(q_rate, "q_rate"),
                                             stack_pairs(r, "r"))
        for label, value in (("q_error", self.q_error), ("q_rate", self.q_rate), ("r", self.r)):
            if np.any(value <= 0):
                raise ValueError(f"`{label}` must be > 0, got {value.tolist()}")
        if not (math.isfinite(schedule_step) and schedule_step > 0):
            raise ValueError(f"`schedule_step` must be > 0 s, got {schedule_step!r}")
        self.schedule_step = float(schedule_step)
        self._tables: dict = {}

    def gain_schedule(self, batch: int) -> np.ndarray:
        """K_k of every run, (B, n_k, 2, 4): python-control's ``lqr`` at each schedule time.

        Runs with the same weights and nominal robot share their schedule (computed once). LAPACK
        runs on one BLAS thread (:mod:`fosmc._blas`): the gains do not depend on the process's
        thread count, so a run in a worker equals the same run here."""
        import control

        times = schedule_times(self.final, self.schedule_step)
        ref = self.reference.sample_grid(times)
        G = np.zeros((batch, N_G))
        nominal_columns(G, self.nominal, G_MASS)
        pair = lambda v: np.broadcast_to(v, (batch, 2))  # noqa: E731
        qe, qr, rr = pair(self.q_error), pair(self.q_rate), pair(self.r)
        out = np.empty((batch, times.shape[0], 2, 4))
        for b in range(batch):
            key = (tuple(qe[b]), tuple(qr[b]), tuple(rr[b]), tuple(G[b]))
            table = self._tables.get(key)
            if table is None:
                A, B, _ = linearisation(ref.chi[:, 0], ref.chi_dot[:, 0], ref.chi_ddot[:, 0], *G[b])
                Q, R = np.diag(np.concatenate([qe[b], qr[b]])), np.diag(rr[b])
                with one_blas_thread():
                    table = np.stack([np.asarray(control.lqr(A[k], B[k], Q, R)[0], dtype=float)
                                      for k in range(times.shape[0])])
                self._tables[key] = table
            out[b] = table
        return out

    def kernel_state(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> LQRKernel:
        G = np.zeros((batch, N_G))
        nominal_columns(G, self.nominal, G_MASS)
        return LQRKernel(self.gain_schedule(batch), G, self.schedule_step, self.h, has_offset(self.nominal))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "q_error": self.q_error.tolist(), "q_rate": self.q_rate.tolist(),
                "r": self.r.tolist(), "schedule_step": self.schedule_step, "nominal": describe_nominal(self.nominal)}


def build(problem) -> LQR:
    """The registry builder: weights per run from the scenarios' ``[lqr]`` tables."""
    runs = problem.scenarios
    return LQR(problem.h, problem.nominal, problem.reference, runs[0].time.final,
               q_error=per_run(runs, "lqr.q_error"), q_rate=per_run(runs, "lqr.q_rate"), r=per_run(runs, "lqr.r"),
               schedule_step=runs[0].lqr.schedule_step)
