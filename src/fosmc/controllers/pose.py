"""The base of the full-pose controllers (task ``"pose"``): a kinematic velocity law and a dynamic layer.

Every pose controller is a :class:`~fosmc.controllers.base.CompiledController` whose step
reads the pose task's measurement ``(x, y, Θ, v, ω, sin Θ, cos Θ)`` and reference row
(:mod:`fosmc.kernels.pose`) and returns u = [F, M] (force along the heading, yaw moment);
the loop maps it to the wheels by τ = (r_w/2)[F + M/R, F − M/R]. All shipped ones share the
kinematic layer, Kanayama's velocity law ν_c (:mod:`fosmc.kernels.kinematic`), and differ
in how they make the robot's ν = [v, ω] follow ν_c: a PD loop (``kanayama_pd``), computed
torque by backstepping (``backstepping``), the paper's FO-SMC on the velocity error
(``pose_fosmc``). Each records ν_c as the diagnostic ``nu_c`` — what a robot whose motor
drivers take velocity commands is sent (:class:`fosmc.tracker.Tracker`'s velocity mode).

The Python-level :meth:`PoseController.step` takes a :class:`~fosmc.pose.PoseMeasurement` and
reference rows (1 or B, 9) and runs the same compiled step as the loop (``step_batch``).

References
----------
.. [1] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from fosmc.controllers.base import CompiledController, CompiledState
from fosmc.pose import PoseMeasurement

__all__ = ["PoseController", "kinematic_gains", "per_run_column"]


def per_run_column(value, name: str, *, positive: bool = True, allow_zero: bool = False) -> np.ndarray:
    """A gain given as a scalar (shared) or one value per run, as a (1,) or (B,) array; validated."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"`{name}` must be a number or one number per run, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite, got {arr.tolist()}")
    if positive and (np.any(arr < 0) if allow_zero else np.any(arr <= 0)):
        raise ValueError(f"`{name}` must be {'>= 0' if allow_zero else '> 0'}, got {arr.tolist()}")
    return arr[:1].copy() if np.all(arr == arr[0]) else arr  # shared after all: the cheap broadcast form


def kinematic_gains(K_x, K_y, K_theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kanayama's gains, each > 0, as (1,) or (B,) arrays."""
    return per_run_column(K_x, "K_x"), per_run_column(K_y, "K_y"), per_run_column(K_theta, "K_theta")


class PoseController(CompiledController):
    """A compiled controller of the pose task (see the module docstring).

    Parameters
    ----------
    h : float
        Control period in s.
    K_x, K_y, K_theta : float or (B,) array
        Kanayama's gains (1/s, 1/m², 1/m), > 0.
    """

    task: ClassVar[str] = "pose"

    def __init__(self, h: float, *, K_x=2.0, K_y=4.0, K_theta=4.0) -> None:
        super().__init__(h)
        self.K_x, self.K_y, self.K_theta = kinematic_gains(K_x, K_y, K_theta)

    def kinematic_row(self, batch: int) -> np.ndarray:
        """(B, 3) rows [K_x, K_y, K_θ], the first columns of every pose controller's gain row."""
        return np.stack([np.broadcast_to(g, (batch,)) for g in (self.K_x, self.K_y, self.K_theta)], axis=1)

    def step(self, t: float, measurement: PoseMeasurement, reference, state: CompiledState):
        """One sample for every run through the compiled step.

        Parameters
        ----------
        t : float
            The sample time (only the sample count matters: t_n = n h).
        measurement : PoseMeasurement
            The pose (B, 3) and ν (B, 2).
        reference : (1 or B, 9) array
            Reference rows (:data:`fosmc.pose.REF_COLUMNS`).
        state : CompiledState

        Returns
        -------
        u : (B, 2) array
            [F, M] per run.
        state : CompiledState
        """
        from fosmc.kernels.pose import N_MEAS, N_REF, measurement_rows

        pose = np.ascontiguousarray(measurement.pose, dtype=np.float64)
        B = pose.shape[0]
        meas = np.empty((B, N_MEAS))
        measurement_rows(pose, np.ascontiguousarray(measurement.nu, dtype=np.float64), meas)
        ref = np.ascontiguousarray(reference, dtype=np.float64)
        if ref.ndim != 2 or ref.shape[1] != N_REF or ref.shape[0] not in (1, B):
            raise ValueError(f"`reference` must hold (1 or {B}, {N_REF}) pose reference rows, got shape {ref.shape}")
        u = np.empty((B, 2))
        diag = np.zeros((B, self.n_diag))
        self.before_block(state, state.n, 1)
        self.kernels().step_batch(state.fields, state.n, meas, ref, u, diag)
        state.n += 1
        state.diag = diag
        return u, state

    def _kinematic_describe(self) -> dict[str, Any]:
        return {"K_x": self.K_x.tolist(), "K_y": self.K_y.tolist(), "K_theta": self.K_theta.tolist()}
