"""Backstepping kinematics into dynamics with computed torque (Fierro & Lewis 1997).

The kinematic layer is Kanayama's velocity law ν_c = [v_c, ω_c] (:mod:`fosmc.kernels.kinematic`,
Fierro & Lewis eq. (33), with |v_d| in the heading term so that reversing stays stable). The
dynamic layer makes the robot's ν = [v, ω] follow it: with the velocity error e_c = ν_c − ν
the auxiliary input and the computed torque on the nominal model are (Fierro & Lewis §4,
eq. (37)–(38))::

    ν̇_ref = ν̇_c + K₄ e_c,            K₄ = diag(k₄ᵥ, k₄ω) > 0
    F = m ν̇_ref,v − m d ω²,    M = I ν̇_ref,ω + m d ω v

(M̄ = diag(m, I) and V̄ν = [−m d ω², m d ω v] of the model with the centre of mass a distance
d ahead of the axle; friction and disturbance are unknown and left out). ν̇_c is the exact
derivative of the kinematic law along the measured motion (:func:`~fosmc.kernels.kinematic.kanayama_rate`),
from the path's v̇_d, ω̇_d. On the nominal robot this gives ė_c = −K₄ e_c, and

    V = ½(e_x² + e_y²) + (1 − cos e_θ)/K_y + (c/2) ‖e_c‖²

decreases along the closed loop for c large enough (docs/pose.md derives V̇ ≤ 0; the tests
check it along a nominal run).

References
----------
.. [1] R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping
   kinematics into dynamics", J. Robotic Systems 14(3):149–163, 1997, §3–4.
.. [2] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from fosmc.controllers.base import stack_pairs
from fosmc.controllers.pose import PoseController
from fosmc.kernels._jit import njit
from fosmc.kernels.kinematic import kanayama, kanayama_rate, pose_error
from fosmc.kernels.pose import R_V, R_W
from fosmc.robot import RobotParams

__all__ = ["Backstepping", "BacksteppingState", "backstepping_begin", "backstepping_step"]

# Columns of the gain row: K_x, K_y, K_θ (kernels.kinematic), K₄ (2), nominal m, I, m d.
_K4, _MASS, _INERTIA, _MD = 3, 5, 6, 7
_N_GAINS = 8


class BacksteppingState(NamedTuple):
    """The compiled step's state (the law is static: gains only)."""

    G: np.ndarray  #: (B, 8) gain rows


@njit(inline="always")
def backstepping_begin(state, b):
    """Run b's gain row, once per block."""
    return state.G[b]


@njit(inline="always")
def backstepping_step(g, b, n, meas, ref, row, diag):
    """Fierro & Lewis' computed torque for run b at sample n (g: its gain row): returns (F, M)."""
    v, w = meas[3], meas[4]
    e_x, e_y, sin_e, cos_e, _ = pose_error(meas, ref, row)
    v_c, w_c = kanayama(e_x, e_y, sin_e, cos_e, ref[row, R_V], ref[row, R_W], g)
    a_c, b_c = kanayama_rate(e_x, e_y, sin_e, cos_e, v, w, ref, row, g)
    e0, e1 = v_c - v, w_c - w  # e_c = ν_c − ν
    acc_v = a_c + g[_K4] * e0  # ν̇_c + K₄ e_c
    acc_w = b_c + g[_K4 + 1] * e1
    diag[0], diag[1], diag[2], diag[3], diag[4], diag[5] = v_c, w_c, a_c, b_c, e0, e1
    return g[_MASS] * acc_v - g[_MD] * w * w, g[_INERTIA] * acc_w + g[_MD] * w * v


class Backstepping(PoseController):
    """Fierro & Lewis (1997) backstepping with computed torque (see the module docstring).

    Parameters
    ----------
    h : float
        Control period in s.
    nominal : RobotParams
        The model the controller knows (mass, inertia, com_offset; no friction).
    K_x, K_y, K_theta : float or (B,) array
        Kanayama's gains (1/s, 1/m², 1/m): k₁, k₂, k₃ of Fierro & Lewis.
    K4 : pair or (B, 2) array
        K₄ per channel [v, ω], 1/s, > 0.
    """

    name = "backstepping"
    diagnostics = ("nu_c", "nu_c_dot", "e_nu")
    diagnostic_columns = {"nu_c": (0, 2), "nu_c_dot": (2, 4), "e_nu": (4, 6)}
    step_kernel = backstepping_step
    begin_kernel = backstepping_begin

    def __init__(self, h: float, nominal: RobotParams | None = None, *, K_x=2.0, K_y=4.0, K_theta=4.0,
                 K4=(10.0, 10.0)) -> None:
        super().__init__(h, K_x=K_x, K_y=K_y, K_theta=K_theta)
        self.nominal = RobotParams() if nominal is None else nominal
        self.K4 = stack_pairs(K4, "K4")
        if np.any(self.K4 <= 0):
            raise ValueError(f"`K4` must be > 0 in both channels, got {self.K4.tolist()}")

    def kernel_gains(self, batch: int) -> np.ndarray:
        """The (B, 8) gain rows of :func:`backstepping_step`."""
        nom = self.nominal
        run = lambda value: np.broadcast_to(np.asarray(value, dtype=float), (batch,))  # noqa: E731
        g = np.empty((batch, _N_GAINS))
        g[:, :3] = self.kinematic_row(batch)
        g[:, _K4:_K4 + 2] = np.broadcast_to(self.K4, (batch, 2))
        g[:, _MASS], g[:, _INERTIA] = run(nom.mass), run(nom.inertia)
        g[:, _MD] = run(nom.mass) * run(nom.com_offset)
        return g

    def kernel_state(self, batch: int, measurement, reference) -> BacksteppingState:
        return BacksteppingState(self.kernel_gains(batch))

    def describe(self) -> dict[str, Any]:
        nom = self.nominal
        return {"name": self.name, **self._kinematic_describe(), "K4": self.K4.tolist(),
                "nominal": {"mass": np.ravel(nom.mass).tolist(), "inertia": np.ravel(nom.inertia).tolist(),
                            "com_offset": np.ravel(nom.com_offset).tolist()}}
