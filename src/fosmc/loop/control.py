"""One sample's control and actuation from Python: u = controller.step(…), τ = sat((TᵀB)⁻¹ u).

Written once for every Python-level caller: the Python-level driver (any plant) and the
:class:`~fosmc.tracker.Tracker` (a plant fosmc does not run). The arithmetic is the compiled
loop's: the controller's own step, then :func:`fosmc.kernels.chart.actuate_rows` (the
chart's torque map and the limit) or, on a plane path, :func:`fosmc.kernels.pose.torque_batch`
(u = [F, M] in the body frame), so every driver gives the same torques for the same u.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.6), (3.10) (u = TᵀU and τ = (TᵀB)⁻¹ u).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fosmc.controllers.base import Measurement
from fosmc.kernels.chart import actuate_rows
from fosmc.kernels.pose import torque_batch

__all__ = ["TorqueMap", "control_step", "pose_control_step"]


class TorqueMap(NamedTuple):
    """The nominal chart's torque map and the actuator limit, per run."""

    half_rw: np.ndarray  #: (B,) r_w / 2 of the nominal robot
    inv_R: np.ndarray  #: (B,) 1 / R of the nominal robot
    limit: np.ndarray  #: (B,) symmetric wheel-torque limit, N·m (inf without one)
    has_limit: bool  #: whether ``limit`` applies

    @classmethod
    def of(cls, chart, batch: int, torque_limit=None) -> "TorqueMap":
        """The map of ``chart`` (:class:`fosmc.robot.ChartY`) for ``batch`` runs; ``torque_limit``
        a scalar, (B,) or (B, 1) array, or None."""
        half_rw, inv_R = chart.torque_constants(batch)
        if torque_limit is None:
            return cls(half_rw, inv_R, np.full(batch, np.inf), False)
        limit = np.array(np.broadcast_to(np.asarray(torque_limit, dtype=float).reshape(-1), (batch,)))
        return cls(half_rw, inv_R, limit, True)


def control_step(ctrl, state, t: float, chi: np.ndarray, chi_dot: np.ndarray, reference, torque: TorqueMap):
    """u, τ_cmd, τ (each (B, 2)) and the controller's state after the sample at ``t``.

    Parameters
    ----------
    ctrl : Controller
    state : the controller's state (updated in place by most controllers, and returned)
    t : float
        The sample's time t_n.
    chi, chi_dot : (B, 2) arrays
        The measurement (χ, χ̇), sensor noise included.
    reference : ReferenceSample
        χ_d, χ̇_d, χ̈_d at t_n, batched.
    torque : TorqueMap
    """
    u, state = ctrl.step(t, Measurement(chi, chi_dot), reference, state)
    u = np.ascontiguousarray(u, dtype=np.float64)
    B = u.shape[0]
    tau_command, tau = np.empty((B, 2)), np.empty((B, 2))
    actuate_rows(np.ascontiguousarray(chi[:, 1]), u, torque.half_rw, torque.inv_R, torque.limit, torque.has_limit,
                 tau_command, tau)
    return u, tau_command, tau, state


def pose_control_step(ctrl, state, t: float, measurement, reference, torque: TorqueMap):
    """:func:`control_step` on a plane path: u = [F, M] from the controller, τ = sat((TᵀB)⁻¹ u).

    ``measurement`` is a :class:`fosmc.pose.PoseMeasurement` (pose (B, 3), ν (B, 2)) and
    ``reference`` the path's sample at t_n; the torque map needs no heading (u is in the body frame).
    """
    u, state = ctrl.step(t, measurement, reference, state)
    u = np.ascontiguousarray(u, dtype=np.float64)
    B = u.shape[0]
    tau_command, tau = np.empty((B, 2)), np.empty((B, 2))
    torque_batch(u, torque.half_rw, torque.inv_R, torque.limit, torque.has_limit, tau_command, tau)
    return u, tau_command, tau, state
