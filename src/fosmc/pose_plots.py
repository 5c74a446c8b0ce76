"""Figures of full-pose runs: the robot's path in the plane beside the reference, and the errors.

Every function takes :class:`~fosmc.result.Result` objects of the pose task (series ``x``,
``pose_d``, ``pose_error``, ``position_error``, ``cross_track``, ``tau``; run 0 of each
unless told) keyed by controller name, and returns a matplotlib Figure; saving is the
caller's business (:func:`fosmc.plots.save_figure`).
"""

from __future__ import annotations

from typing import Mapping

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fosmc.palette import REFERENCE  # noqa: E402
from fosmc.result import Result  # noqa: E402

__all__ = ["figure_path", "figure_pose_errors", "figure_pose_torques", "quicklook_pose"]


def _label(name: str) -> str:
    from fosmc.plots import LABELS

    return LABELS.get(name, name)


def _style(name: str, k: int) -> dict:
    from fosmc.palette import line_style

    return dict(line_style(name), linewidth=1.3)


def figure_path(results: Mapping[str, Result], run: int = 0, title: str | None = None):
    """The x–y plane: the reference path, each controller's path, the start and the robot's start pose."""
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    first = next(iter(results.values()))
    ref = first["pose_d"][:, run]
    ax.plot(ref[:, 0], ref[:, 1], color=REFERENCE, linewidth=3.0, alpha=0.25, label="reference path")
    ax.plot(ref[0, 0], ref[0, 1], "o", color="0.4", markersize=6, label="reference at t = 0")
    for k, (name, res) in enumerate(results.items()):
        x = res["x"][:, run]
        ax.plot(x[:, 0], x[:, 1], label=_label(name), **_style(name, k))
    x0 = first["x"][0, run]
    ax.annotate("", xy=(x0[0] + 0.3 * np.cos(x0[2]), x0[1] + 0.3 * np.sin(x0[2])), xytext=(x0[0], x0[1]),
                arrowprops=dict(arrowstyle="->", color="k", linewidth=1.2))
    ax.plot(x0[0], x0[1], "ks", markersize=5, label="robot at t = 0 (heading arrow)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def figure_pose_errors(results: Mapping[str, Result], run: int = 0, title: str | None = None):
    """Position error ‖p_d − p‖, cross-track error and heading error e_θ against time."""
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=True)
    rows = (("position_error", None, r"$\|p_d - p\|$ [m]"), ("cross_track", None, r"cross-track $e_\perp$ [m]"),
            ("pose_error", 2, r"$e_\theta = \Theta_d - \Theta$ [rad]"))
    for k, (name, res) in enumerate(results.items()):
        for ax, (series, column, _) in zip(axes, rows):
            values = res[series][:, run] if column is None else res[series][:, run, column]
            ax.plot(res.t, values, label=_label(name), **_style(name, k))
    for ax, (_, _, ylabel) in zip(axes, rows):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.6", linewidth=0.6)
    axes[0].set_yscale("symlog", linthresh=1e-3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right", fontsize=8)
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return fig


def figure_pose_torques(results: Mapping[str, Result], run: int = 0, title: str | None = None):
    """The right and left wheel torques against time."""
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 4.8), sharex=True)
    for k, (name, res) in enumerate(results.items()):
        for w, ax in enumerate(axes):
            ax.plot(res.t, res["tau"][:, run, w], label=_label(name), **_style(name, k))
    for ax, wheel in zip(axes, ("right", "left")):
        ax.set_ylabel(rf"$\tau_{{{wheel[0].upper()}}}$ [N·m]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right", fontsize=8)
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return fig


def quicklook_pose(results: Mapping[str, Result], run: int = 0, title: str | None = None):
    """One figure: the path in the plane beside the position and heading errors."""
    fig = plt.figure(figsize=(11.0, 5.0))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.3))
    plane = fig.add_subplot(grid[:, 0])
    first = next(iter(results.values()))
    ref = first["pose_d"][:, run]
    plane.plot(ref[:, 0], ref[:, 1], color=REFERENCE, linewidth=3.0, alpha=0.25, label="reference")
    err, head = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
    for k, (name, res) in enumerate(results.items()):
        style = _style(name, k)
        plane.plot(res["x"][:, run, 0], res["x"][:, run, 1], label=_label(name), **style)
        err.plot(res.t, res["position_error"][:, run], **style)
        head.plot(res.t, res["pose_error"][:, run, 2], **style)
    plane.set_aspect("equal", adjustable="datalim")
    plane.set_xlabel("x [m]")
    plane.set_ylabel("y [m]")
    plane.legend(fontsize=8, loc="best")
    err.set_yscale("symlog", linthresh=1e-3)
    err.set_ylabel(r"$\|p_d - p\|$ [m]")
    head.set_ylabel(r"$e_\theta$ [rad]")
    head.set_xlabel("t [s]")
    for ax in (plane, err, head):
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
