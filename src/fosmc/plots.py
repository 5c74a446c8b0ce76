"""Figures from results: the paper's Figures 1–5 and a quick look at one simulation.

Every function takes :class:`~fosmc.result.Result` objects (run 0 of each unless told) and
returns a matplotlib Figure; saving is the caller's business (:func:`save_figure` writes
PNG and PDF atomically).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fosmc.result import Result, atomic_write_bytes  # noqa: E402

__all__ = [
    "FIGURE_CAPTIONS",
    "LABELS",
    "SHORT_NAMES",
    "figure_position_errors",
    "figure_velocity_errors",
    "figure_position_tracking",
    "figure_velocity_tracking",
    "figure_torques",
    "figure_derivative_check",
    "paper_figures",
    "quicklook",
    "save_figure",
]

#: The paper's captions, Figures 1–5.
FIGURE_CAPTIONS = {
    1: "Position tracking errors.",
    2: "Velocity tracking errors.",
    3: "Position tracking performance in the y-direction and orientation angle.",
    4: "Velocity tracking performance in the y-direction and orientation angle.",
    5: "Control input torque.",
}

#: Legend and table labels by controller; the first three are Table 1's rows as the paper
#: writes them (the one source for plots, the reproduction, its report and the CLI).
LABELS = {
    "ntsmc": "Existing controller (NTSMC)",
    "proposed_delta0": "Proposed controller with Δ = 0",
    "proposed": "Proposed controller",
    "proposed_integer": "Proposed, integer-order surface",
    "proposed_no_nn": "Proposed, no neural network",
}
#: Short names of Table 1's controllers, for prose.
SHORT_NAMES = {"ntsmc": "existing", "proposed_delta0": "Δ = 0", "proposed": "proposed"}
STYLES = {
    "ntsmc": dict(color="tab:blue", linestyle="--"),
    "proposed_delta0": dict(color="tab:orange", linestyle="-."),
    "proposed": dict(color="tab:green", linestyle="-"),
    "proposed_integer": dict(color="tab:purple", linestyle=":"),
    "proposed_no_nn": dict(color="tab:brown", linestyle=":"),
}


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _style(name: str) -> dict:
    return STYLES.get(name, {})


def _title(number: int, note: str | None) -> str:
    title = f"Figure {number}. {FIGURE_CAPTIONS[number]}"
    return f"{title}\n[{note}]" if note else title


def _two_panels(title: str, ylabels: tuple[str, str]):
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.2), sharex=True, constrained_layout=True)
    for ax, label in zip(axes, ylabels):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle(title, fontsize=11)
    return fig, axes


def figure_position_errors(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 1: χ̄₁ = y_d − y (m) and χ̄₂ = Θ_d − Θ (rad) for each controller."""
    fig, axes = _two_panels(_title(1, note), ("χ̄₁ = y_d − y (m)", "χ̄₂ = Θ_d − Θ (rad)"))
    for name, res in results.items():
        for k, ax in enumerate(axes):
            ax.plot(res.t, res["error"][:, run, k], label=_label(name), **_style(name))
    axes[0].legend(fontsize=8)
    return fig


def figure_velocity_errors(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 2: χ̄̇₁ (m/s) and χ̄̇₂ (rad/s) for each controller."""
    fig, axes = _two_panels(_title(2, note), ("χ̄̇₁ = ẏ_d − ẏ (m/s)", "χ̄̇₂ = Θ̇_d − Θ̇ (rad/s)"))
    for name, res in results.items():
        for k, ax in enumerate(axes):
            ax.plot(res.t, res["error_rate"][:, run, k], label=_label(name), **_style(name))
    axes[0].legend(fontsize=8)
    return fig


def _tracking(results, run, actual, desired, title, ylabels):
    fig, axes = _two_panels(title, ylabels)
    first = next(iter(results.values()))
    for k, ax in enumerate(axes):
        ax.plot(first.t, first[desired][:, run, k], color="black", linewidth=2.2, alpha=0.35, label="desired")
    for name, res in results.items():
        for k, ax in enumerate(axes):
            ax.plot(res.t, res[actual][:, run, k], label=_label(name), **_style(name))
    axes[0].legend(fontsize=8)
    return fig


def figure_position_tracking(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 3: y against y_d and Θ against Θ_d."""
    return _tracking(results, run, "chi", "chi_d", _title(3, note), ("y (m)", "Θ (rad)"))


def figure_velocity_tracking(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 4: ẏ against ẏ_d and Θ̇ against Θ̇_d."""
    return _tracking(results, run, "chi_dot", "chi_d_dot", _title(4, note), ("ẏ (m/s)", "Θ̇ (rad/s)"))


def figure_torques(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 5: wheel torques τ_R and τ_L of each controller (one row per controller)."""
    n = len(results)
    fig, axes = plt.subplots(n, 1, figsize=(7.0, 1.9 * n + 0.9), sharex=True, squeeze=False, constrained_layout=True)
    for ax, (name, res) in zip(axes[:, 0], results.items()):
        ax.plot(res.t, res["tau"][:, run, 0], color="tab:red", linewidth=0.8, label="τ_R (right)")
        ax.plot(res.t, res["tau"][:, run, 1], color="tab:blue", linewidth=0.8, alpha=0.8, label="τ_L (left)")
        ax.set_ylabel("τ (N·m)")
        ax.set_title(_label(name), fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time t (s)")
    fig.suptitle(_title(5, note), fontsize=11)
    return fig


def paper_figures(results: Mapping[str, Result], run: int = 0, note: str | None = None) -> dict[int, "plt.Figure"]:
    """Figures 1–5 of the paper, keyed by number; ``note`` is appended to every title (e.g. "QUICK")."""
    return {
        1: figure_position_errors(results, run, note),
        2: figure_velocity_errors(results, run, note),
        3: figure_position_tracking(results, run, note),
        4: figure_velocity_tracking(results, run, note),
        5: figure_torques(results, run, note),
    }


def figure_derivative_check(results: Mapping[str, Result], run: int = 0, window: float = 0.5, note: str | None = None):
    """The proposed controller with each initial form of D^{α+1}: commanded torque and χ̄ early on.

    ``results`` maps a label (e.g. "raw GL") to a Result holding ``tau_command`` and ``error``;
    the first ``window`` seconds are shown, where the raw Grünwald–Letnikov sum carries its
    χ̄(0)·t^(−α−1) spike.
    """
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.4), sharex=True, constrained_layout=True)
    styles = ({"color": "tab:red", "linestyle": "-"}, {"color": "tab:green", "linestyle": "--"})
    for (label, res), st in zip(results.items(), styles):
        n = int(np.searchsorted(res.t, res.t[0] + window, side="right"))
        t = res.t[:n]
        axes[0].plot(t, np.max(np.abs(res["tau_command"][:n, run]), axis=-1), label=label, **st)
        axes[1].plot(t, res["error"][:n, run, 0], label=label, **st)
        axes[2].plot(t, res["error"][:n, run, 1], label=label, **st)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("max |τ commanded| (N·m)")
    axes[1].set_ylabel("χ̄₁ (m)")
    axes[2].set_ylabel("χ̄₂ (rad)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time t (s)")
    title = f"Proposed controller: raw GL vs initial-corrected D^(α+1), first {window:g} s"
    fig.suptitle(f"{title}\n[{note}]" if note else title, fontsize=11)
    return fig


def quicklook(results: Mapping[str, Result], run: int = 0):
    """One page: errors, tracking of y and Θ, and wheel torques, for each controller."""
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True, constrained_layout=True)
    first = next(iter(results.values()))
    for k in range(2):
        axes[1, k].plot(first.t, first["chi_d"][:, run, k], color="black", linewidth=2.2, alpha=0.35, label="desired")
    for name, res in results.items():
        st = _style(name)
        for k in range(2):
            axes[0, k].plot(res.t, res["error"][:, run, k], label=_label(name), **st)
            axes[1, k].plot(res.t, res["chi"][:, run, k], label=_label(name), **st)
            axes[2, k].plot(res.t, res["tau"][:, run, k], label=_label(name), linewidth=0.8, **st)
    titles = [["χ̄₁ (m)", "χ̄₂ (rad)"], ["y (m)", "Θ (rad)"], ["τ_R (N·m)", "τ_L (N·m)"]]
    for i in range(3):
        for k in range(2):
            axes[i, k].set_ylabel(titles[i][k])
            axes[i, k].grid(True, alpha=0.3)
    for k in range(2):
        axes[2, k].set_xlabel("time t (s)")
    axes[0, 0].legend(fontsize=8)
    return fig


def save_figure(fig, path: str | Path, formats: tuple[str, ...] = ("png", "pdf"), dpi: int = 150) -> list[Path]:
    """Save ``fig`` as ``path.<fmt>`` for each format, atomically; close it; return the paths."""
    path = Path(path)
    written = []
    if fig.get_layout_engine() is not None and len(formats) > 1:
        # Lay the figure out once and freeze it: every format then shares the same positions
        # (in figure fractions), and constrained layout, the costliest step, runs once.
        fig.draw_without_rendering()
        fig.set_layout_engine("none")
    for fmt in formats:
        buffer = io.BytesIO()
        fig.savefig(buffer, format=fmt, dpi=dpi, metadata={"CreationDate": None} if fmt == "pdf" else {"Software": None})
        target = path.with_suffix(f".{fmt}")
        atomic_write_bytes(target, buffer.getvalue())
        written.append(target)
    plt.close(fig)
    return written
