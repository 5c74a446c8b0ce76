"""The plant protocol: what the Python-level driver asks of a plant (docs/design.md, "Plants").

A plant holds the true state of B runs and advances it over a control period with the
wheel torques held. The driver (:func:`fosmc.loop.driver.run`) does everything else — the
task's stop test, the measurement noise, the controller, the torque map, the recording —
in the same order for every plant. Two plants implement it: the model plant
(:class:`fosmc.plants.model.ModelPlant`, whose compiled fast path is
:mod:`fosmc.loop.compiled`) and MuJoCo (:class:`fosmc.plants.mujoco.MujocoPlant`).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Plant"]


@runtime_checkable
class Plant(Protocol):
    """B runs of a robot, advanced one control period at a time.

    Attributes
    ----------
    name : str
        Named in the result's metadata (``"model"``, ``"mujoco"``).
    records : dict
        The plant's own series, name → per-run shape (``()`` a scalar per run), recorded at
        the kept samples when asked; a name here that is also a derived series (``chi_dot``)
        replaces the derivation.
    tau_d_substeps : int or None
        τ_d is tabulated for it at RK4's stage times of ``tau_d_substeps`` steps per period
        (:class:`fosmc.loop.tables.BlockTables`); None: the plant evaluates τ_d itself.
    """

    name: str
    records: dict
    tau_d_substeps: int | None

    def reset(self) -> None:
        """Put every run at the problem's initial state, t = 0."""

    def state(self) -> np.ndarray:
        """(B, 5) the true state [x, y, Θ, v, ω] now (the task's stop test and the recorded ``x``)."""

    def measure(self, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(χ, χ̇), each (B, 2), with the sensor noise (B or 1, 4) [y, Θ, ẏ, Θ̇] added (the chart task)."""

    def measure_pose(self, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pose, ν), (B, 3) [x, y, Θ] and (B, 2) [v, ω], with the sensor noise (B or 1, 5) added (the pose task)."""

    def check(self, codes: np.ndarray, details: dict) -> None:
        """The plant's own stop reasons now, before the task's: write a :class:`~fosmc.kernels.stops.Stop`
        code into ``codes[b]`` (B,) and, if its message needs one, a detail into ``details[b]``."""

    def advance(self, n: int, i: int, tau: np.ndarray, dist, running: np.ndarray) -> dict[int, tuple[int, Any]]:
        """Advance the runs over [t_n, t_n + h) with τ (B, 2) held; ``dist`` τ_d at the stage
        times of this period (row i of the block's table) or None; runs not ``running`` may be
        skipped. Returns the runs the plant could not advance: b → (Stop code, detail); they
        stop at sample n + 1."""

    def hold(self, runs: np.ndarray) -> None:
        """Put ``runs`` back at their state of the previous sample (a stopped run's last valid state)."""

    def record(self, k: int, buffers: dict) -> None:
        """Write the plant's own series at recorded sample k into ``buffers[name][k]`` (only the names given)."""

    def describe(self) -> dict:
        """The integrator metadata of a result (JSON-compatible)."""
