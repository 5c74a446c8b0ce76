"""The full-pose task on the Python side: what a pose controller sees, and the errors of a pose.

A pose controller (task ``"pose"``, :mod:`fosmc.kernels.pose`) reads a
:class:`PoseMeasurement` — the pose [x, y, Θ] and the velocities ν = [v, ω] — and a
reference row of a plane path (:func:`reference_rows`), and returns u = [F, M].

The errors, where the literature measures them:

* the **pose error in the robot frame** (Kanayama et al. 1990, eq. (3)), what the
  controllers act on::

      [e_x, e_y] = R(Θ)ᵀ [x_d − x, y_d − y],    e_θ = Θ_d − Θ wrapped to [−π, π)

  (e_x: the reference ahead of the robot; e_y: to its left);
* the **position error** ‖p_d − p‖, frame-free;
* the **cross-track** (lateral) error: the robot's offset from the path's tangent at the
  reference point, left of the path positive, −sin Θ_d (x − x_d) + cos Θ_d (y − y_d), and the
  **along-track** error cos Θ_d (x − x_d) + sin Θ_d (y − y_d) (ahead positive). For a
  time-parameterised path this is the lateral error at the point the robot should be at;
  it equals the distance to the path to first order while the along-track error is small.

References
----------
.. [1] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389, eq. (3).
.. [2] J. M. Snider, "Automatic steering methods for autonomous automobile path tracking",
   CMU-RI-TR-09-08, 2009, §2 (cross-track error).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fosmc.paths import PathSample

__all__ = ["PoseMeasurement", "PathTable", "wrap_angle", "pose_error", "position_error", "cross_track_error",
           "along_track_error", "reference_rows", "REF_COLUMNS"]

#: The columns of a pose reference row (:mod:`fosmc.kernels.pose`).
REF_COLUMNS = ("x_d", "y_d", "theta_d", "v_d", "omega_d", "v_dot_d", "omega_dot_d", "cos_theta_d", "sin_theta_d")


class PoseMeasurement(NamedTuple):
    """What a pose controller sees at a sample: the pose [x, y, Θ] (B, 3) and ν = [v, ω] (B, 2)."""

    pose: np.ndarray
    nu: np.ndarray


def wrap_angle(angle):
    """angle − 2π ⌊angle/2π + 1/2⌋, in [−π, π) (as the kernels wrap it)."""
    angle = np.asarray(angle, dtype=float)
    return angle - 2.0 * math.pi * np.floor(angle / (2.0 * math.pi) + 0.5)


def _split(pose, pose_d):
    pose, pose_d = np.asarray(pose, dtype=float), np.asarray(pose_d, dtype=float)
    if pose.shape[-1] != 3 or pose_d.shape[-1] != 3:
        raise ValueError(f"`pose` and `pose_d` must end in the 3 entries [x, y, Θ], got shapes {pose.shape} and "
                         f"{pose_d.shape}")
    return pose, pose_d


def pose_error(pose, pose_d) -> np.ndarray:
    """[e_x, e_y, e_θ] of Kanayama et al. (1990): the reference in the robot's frame.

    Parameters
    ----------
    pose, pose_d : (..., 3) arrays
        The robot's [x, y, Θ] and the reference [x_d, y_d, Θ_d] (broadcast against each other).

    Returns
    -------
    (..., 3) array
        e_x, e_y in m, e_θ in rad in [−π, π).
    """
    pose, pose_d = _split(pose, pose_d)
    dx, dy = pose_d[..., 0] - pose[..., 0], pose_d[..., 1] - pose[..., 1]
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    return np.stack([c * dx + s * dy, c * dy - s * dx, wrap_angle(pose_d[..., 2] - pose[..., 2])], axis=-1)


def position_error(pose, pose_d) -> np.ndarray:
    """‖p_d − p‖ in m, shape (...) (the last axis of each holds [x, y, …])."""
    pose, pose_d = np.asarray(pose, dtype=float), np.asarray(pose_d, dtype=float)
    return np.hypot(pose_d[..., 0] - pose[..., 0], pose_d[..., 1] - pose[..., 1])


def cross_track_error(pose, pose_d) -> np.ndarray:
    """−sin Θ_d (x − x_d) + cos Θ_d (y − y_d): the robot's offset left of the path's tangent, m."""
    pose, pose_d = _split(pose, pose_d)
    th = pose_d[..., 2]
    return -np.sin(th) * (pose[..., 0] - pose_d[..., 0]) + np.cos(th) * (pose[..., 1] - pose_d[..., 1])


def along_track_error(pose, pose_d) -> np.ndarray:
    """cos Θ_d (x − x_d) + sin Θ_d (y − y_d): how far the robot is ahead of the reference point, m."""
    pose, pose_d = _split(pose, pose_d)
    th = pose_d[..., 2]
    return np.cos(th) * (pose[..., 0] - pose_d[..., 0]) + np.sin(th) * (pose[..., 1] - pose_d[..., 1])


def reference_rows(sample: PathSample) -> np.ndarray:
    """The pose task's reference rows (n_t, 9) of a :class:`~fosmc.paths.PathSample` (columns :data:`REF_COLUMNS`)."""
    n = sample.theta.shape[0]
    rows = np.empty((n, len(REF_COLUMNS)))
    rows[:, 0], rows[:, 1] = sample.p[:, 0, 0], sample.p[:, 0, 1]
    rows[:, 2], rows[:, 3], rows[:, 4] = sample.theta, sample.v, sample.omega
    rows[:, 5], rows[:, 6] = sample.v_dot, sample.omega_dot
    rows[:, 7], rows[:, 8] = np.cos(sample.theta), np.sin(sample.theta)
    return rows


class PathTable:
    """A path's reference rows at the samples t_n = t₀ + n h of a control loop, tabulated by its
    ``sample_grid`` ``chunk`` samples at a time (as :class:`fosmc.trajectories.ReferenceTable`
    tabulates the chart's reference).

    ``rows(n0, nb)`` is the (nb, 9) table of samples n0 … n0 + nb − 1 (:data:`REF_COLUMNS`), a
    view valid until the next call; ``sample(n)`` is sample n as (1, 9) rows. With ``n_total``
    (the samples of the whole horizon) a chunk ends there, and ``grid`` holds the whole
    horizon's rows when one chunk covered it (a recorder can reuse them); a whole horizon is
    remembered by the path (:meth:`fosmc.paths.PlanePath.memoised`), so the loops of a study
    tabulate it once.
    """

    def __init__(self, path, h: float, *, t0: float = 0.0, chunk: int = 256, n_total: int | None = None):
        self.path, self.h, self.t0, self.chunk, self.n_total = path, h, t0, chunk, n_total
        self._start, self._table, self.grid = 0, np.empty((0, len(REF_COLUMNS))), None

    def rows(self, n0: int, nb: int) -> np.ndarray:
        if not (self._start <= n0 and n0 + nb <= self._start + self._table.shape[0]):
            stop = n0 + max(self.chunk, nb)
            if self.n_total is not None:
                stop = min(stop, self.n_total)

            def tabulate():
                table = np.ascontiguousarray(reference_rows(self.path.sample_grid(self.t0 + np.arange(n0, stop) * self.h)))
                table.flags.writeable = False
                return table

            whole = n0 == 0 and stop == self.n_total
            table = self.path.memoised(("rows", self.t0, self.h, stop), tabulate) if whole else tabulate()
            self._start, self._table = n0, table
            if whole:
                self.grid = table
        return self._table[n0 - self._start:n0 - self._start + nb]

    def sample(self, n: int) -> np.ndarray:
        return self.rows(n, 1)
