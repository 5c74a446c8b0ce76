"""Kanayama's kinematic tracking law with a PD velocity loop: the simple full-pose baseline.

The kinematic layer (Kanayama et al. 1990; :mod:`fosmc.kernels.kinematic`) turns the pose
error in the robot frame into the velocity command ν_c = [v_c, ω_c]; a PD loop per channel on
the velocity error e_ν = ν_c − ν gives the force and the yaw moment, with no robot model::

    u = [F, M] = K_P e_ν + K_D ė_ν^f,        T_f d/dt ė_ν^f + ė_ν^f = ė_ν

the derivative filtered by a first-order lag of time constant T_f (without it the D term
differentiates the velocity measurement's noise), discretised by backward Euler on the
control grid: d_n = (T_f d_{n−1} + (e_n − e_{n−1})) / (T_f + h), d_0 = 0. It is what an
engineer writes first; its steady error on a curved path is what the friction and the
path's accelerations leave with a proportional loop and no feedforward.

References
----------
.. [1] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method for
   an autonomous mobile robot", Proc. IEEE ICRA 1990, 384–389.
.. [2] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton 2021, §11.5
   (PID: filtering the derivative).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from fosmc.controllers.base import gain_rows, stack_pairs
from fosmc.controllers.pose import PoseController, per_run_column
from fosmc.kernels._jit import njit
from fosmc.kernels.kinematic import kanayama, pose_error
from fosmc.kernels.pose import R_V, R_W

__all__ = ["KanayamaPD", "KanayamaPDState", "kanayama_pd_begin", "kanayama_pd_step"]

# Columns of the gain row: K_x, K_y, K_θ (kernels.kinematic), K_P (2), K_D (2), T_f.
_KP, _KD, _TF = 3, 5, 7
_N_GAINS = 8


class KanayamaPDState(NamedTuple):
    """The compiled step's state."""

    G: np.ndarray  #: (B, 8) gain rows
    E_PREV: np.ndarray  #: (B, 2) e_ν at the previous sample
    D: np.ndarray  #: (B, 2) the filtered ė_ν
    h: float  #: control period, s


@njit(inline="always")
def kanayama_pd_begin(state, b):
    """Run b's rows, once per block (nothing is looked up per sample)."""
    return state.G[b], state.E_PREV[b], state.D[b], state.h


@njit(inline="always")
def kanayama_pd_step(run, b, n, meas, ref, row, diag):
    """Kanayama's ν_c and the PD velocity loop for run b at sample n: returns (F, M)."""
    g, prev, d, h = run
    e_x, e_y, sin_e, cos_e, _ = pose_error(meas, ref, row)
    v_c, w_c = kanayama(e_x, e_y, sin_e, cos_e, ref[row, R_V], ref[row, R_W], g)
    e0, e1 = v_c - meas[3], w_c - meas[4]  # e_ν = ν_c − ν
    if n == 0:
        d0, d1 = 0.0, 0.0  # no earlier sample: the filtered derivative starts at rest
    else:
        tf = g[_TF]
        d0 = (tf * d[0] + (e0 - prev[0])) / (tf + h)
        d1 = (tf * d[1] + (e1 - prev[1])) / (tf + h)
    prev[0], prev[1], d[0], d[1] = e0, e1, d0, d1
    diag[0], diag[1], diag[2], diag[3] = v_c, w_c, e0, e1
    return g[_KP] * e0 + g[_KD] * d0, g[_KP + 1] * e1 + g[_KD + 1] * d1


class KanayamaPD(PoseController):
    """Kanayama's velocity law with a PD loop on the velocity error (see the module docstring).

    Parameters
    ----------
    h : float
        Control period in s.
    K_x, K_y, K_theta : float or (B,) array
        Kanayama's gains (1/s, 1/m², 1/m).
    kp : pair or (B, 2) array
        K_P per channel [v, ω]: N/(m/s) and N·m/(rad/s), > 0.
    kd : pair or (B, 2) array
        K_D per channel: N/(m/s²) and N·m/(rad/s²), >= 0.
    derivative_filter : float or (B,) array
        T_f in s, > 0.
    """

    name = "kanayama_pd"
    diagnostics = ("nu_c", "e_nu")
    diagnostic_columns = {"nu_c": (0, 2), "e_nu": (2, 4)}
    step_kernel = kanayama_pd_step
    begin_kernel = kanayama_pd_begin

    def __init__(self, h: float, *, K_x=2.0, K_y=4.0, K_theta=4.0, kp=(100.0, 50.0), kd=(1.0, 0.5),
                 derivative_filter=0.01) -> None:
        super().__init__(h, K_x=K_x, K_y=K_y, K_theta=K_theta)
        self.kp, self.kd = stack_pairs(kp, "kp"), stack_pairs(kd, "kd")
        if np.any(self.kp <= 0) or np.any(self.kd < 0):
            raise ValueError(f"`kp` must be > 0 and `kd` >= 0, got {self.kp.tolist()} and {self.kd.tolist()}")
        self.derivative_filter = per_run_column(derivative_filter, "derivative_filter")

    def kernel_gains(self, batch: int) -> np.ndarray:
        """The (B, 8) gain rows of :func:`kanayama_pd_step`."""
        g = gain_rows(batch, _N_GAINS, {_KP: self.kp, _KD: self.kd}, {_TF: self.derivative_filter})
        g[:, :3] = self.kinematic_row(batch)
        return g

    def kernel_state(self, batch: int, measurement, reference) -> KanayamaPDState:
        return KanayamaPDState(self.kernel_gains(batch), np.zeros((batch, 2)), np.zeros((batch, 2)), self.h)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, **self._kinematic_describe(), "kp": self.kp.tolist(), "kd": self.kd.tolist(),
                "derivative_filter": self.derivative_filter.tolist()}
