"""The nominal robot of the model-based controllers, as per-run columns of a kernel's gain row.

The model-based controllers (NTSMC and the rivals of ``fosmc tournament``) know the robot
through the nominal chart model (2.6): its mass m, yaw inertia I and m d (the centre of mass
a distance d ahead of the axle), one value per run (``problem.nominal``). Their compiled
steps read them from the run's gain row; :func:`nominal_columns` writes them there, and
:func:`fosmc.kernels.chart_model.inverse` uses them.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.6).
"""

from __future__ import annotations

import numpy as np

from fosmc.robot import RobotParams

__all__ = ["N_NOMINAL", "describe_nominal", "has_offset", "nominal_columns"]

#: Columns :func:`nominal_columns` fills: m, I, m d.
N_NOMINAL = 3


def nominal_columns(g: np.ndarray, nominal: RobotParams, start: int) -> None:
    """Write m, I and m d of every run into columns ``start``, ``start + 1``, ``start + 2`` of ``g`` (B, ...)."""
    batch = g.shape[0]
    run = lambda value: np.broadcast_to(np.asarray(value, dtype=float).reshape(-1), (batch,))  # noqa: E731
    g[:, start] = run(nominal.mass)
    g[:, start + 1] = run(nominal.inertia)
    g[:, start + 2] = run(np.asarray(nominal.mass, dtype=float) * np.asarray(nominal.com_offset, dtype=float))


def has_offset(nominal: RobotParams) -> bool:
    """Whether the nominal centre of mass lies off the axle in any run (the m d terms of (2.6))."""
    return bool(np.any(np.asarray(nominal.com_offset) != 0))


def describe_nominal(nominal: RobotParams) -> dict:
    """The nominal m, I and d as JSON-compatible lists (for ``describe()``)."""
    return {"mass": np.ravel(nominal.mass).tolist(), "inertia": np.ravel(nominal.inertia).tolist(),
            "com_offset": np.ravel(nominal.com_offset).tolist()}
