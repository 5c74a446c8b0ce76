"""Figures from results: the paper's Figures 1–5 and a quick look at one simulation.

Every function takes :class:`~fosmc.result.Result` objects (run 0 of each unless told) and
returns a matplotlib Figure; saving is the caller's business (:func:`save_figure` writes
PNG and PDF atomically).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fosmc.palette import COLORS, OTHER, REFERENCE, color, line_style  # noqa: E402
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
    "figure_torques_zoom",
    "figure_derivative_check",
    "figure_path",
    "ecdf_note",
    "ecdf_style",
    "moving_rms",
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
    "kanayama_pd": "Kanayama + PD (full pose)",
    "backstepping": "Backstepping, Fierro & Lewis (full pose)",
    "pose_fosmc": "FO-SMC on the velocity layer (fosmc, full pose)",
}
#: Short names of Table 1's controllers, for prose.
SHORT_NAMES = {"ntsmc": "existing", "proposed_delta0": "Δ = 0", "proposed": "proposed"}
#: Line style of each shipped controller: one colour per controller in every figure (:mod:`fosmc.palette`).
STYLES = {name: line_style(name) for name in COLORS}


#: Markers for curves that may lie under another one (Δ = 0 under the proposed controller):
#: open circles spaced along the curve keep it visible where the lines coincide.
MARKERS = {
    "proposed_delta0": dict(marker="o", markersize=4.0, markerfacecolor="none", markeredgewidth=1.0),
}

#: Math text for the paper's symbols (matplotlib mathtext; a plain "χ̄̇" drops the dot).
TEX = {
    "e1": r"$\bar{\chi}_1 = y_d - y$",
    "e2": r"$\bar{\chi}_2 = \Theta_d - \Theta$",
    "de1": r"$\dot{\bar{\chi}}_1 = \dot{y}_d - \dot{y}$",
    "de2": r"$\dot{\bar{\chi}}_2 = \dot{\Theta}_d - \dot{\Theta}$",
    "y": r"$y$", "theta": r"$\Theta$", "dy": r"$\dot{y}$", "dtheta": r"$\dot{\Theta}$",
    "y_d": r"$y_d$", "theta_d": r"$\Theta_d$", "dy_d": r"$\dot{y}_d$", "dtheta_d": r"$\dot{\Theta}_d$",
    "tau_R": r"$\tau_R$", "tau_L": r"$\tau_L$", "t": r"time $t$ (s)",
}

#: Length of the transient panel, s ("the first 3 s, where the action is").
TRANSIENT = 3.0


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _style(name: str, n_points: int | None = None) -> dict:
    """Line style of a controller; with ``n_points``, its markers too (about 18 along the curve)."""
    style = line_style(name)
    if n_points is not None and name in MARKERS:
        style.update(MARKERS[name], markevery=max(1, n_points // 18))
    return style


def ecdf_style(name: str, n_points: int) -> dict:
    """Extra style of a controller's ECDF: markers for a curve that may lie under another one."""
    style = dict(MARKERS.get(name, {}))
    if style:
        style["markevery"] = max(1, n_points // 15)
    return style


def ecdf_note(values: Mapping[str, np.ndarray], mark: str = "○") -> str:
    """A title line when the Δ = 0 and proposed samples (sorted) are indistinguishable, else "".

    ``mark`` names how the Δ = 0 curve is drawn (its markers, or a wider line).
    """
    a, b = values.get("proposed_delta0"), values.get("proposed")
    if a is None or b is None or a.size != b.size or not a.size:
        return ""
    found = _coincide({"proposed_delta0": np.sort(a), "proposed": np.sort(b)})
    return "" if found is None else f"\nΔ = 0 ({mark}) lies on the proposed curve; max |difference| of L²[χ̄₁] {found:.2g} m"


def _title(number: int, note: str | None) -> str:
    title = f"Figure {number}. {FIGURE_CAPTIONS[number]}"
    return f"{title}\n[{note}]" if note else title


def _window(t: np.ndarray, start: float, stop: float) -> slice:
    return slice(int(np.searchsorted(t, start, side="left")), int(np.searchsorted(t, stop, side="right")))


def _bottom_legend(fig, handles, labels, ncol: int = 3) -> None:
    """One legend for the figure, below the axes (never on the data)."""
    loc = "outside lower center" if fig.get_layout_engine() is not None else "lower center"
    fig.legend(handles, labels, loc=loc, ncol=ncol, fontsize=8, frameon=False)


def _fixed_margins(fig, width: float, height: float, top_lines: int = 2, legend_rows: int = 1) -> None:
    """Margins in inches instead of constrained layout (which costs more than drawing these figures)."""
    fig.subplots_adjust(left=0.95 / width, right=1 - 0.2 / width, top=1 - (0.25 + 0.2 * top_lines) / height,
                        bottom=(0.55 + 0.2 * legend_rows) / height, wspace=0.22, hspace=0.3)


def _coincide(curves: Mapping[str, np.ndarray]) -> float | None:
    """max |Δ = 0 − proposed| when the two curves are indistinguishable at the panel's scale (< 2 % of it), else None."""
    if "proposed_delta0" not in curves or "proposed" not in curves:
        return None
    a, b = curves["proposed_delta0"], curves["proposed"]
    if a.shape != b.shape or not a.size:
        return None
    diff = float(np.max(np.abs(a - b)))
    span = float(np.ptp(np.concatenate([c for c in curves.values()]))) or 1.0
    return diff if diff < 0.02 * span else None


def _coincide_line(found: Sequence[tuple[str, float, str]], where: str = "") -> str:
    """The note under a title for the channels (symbol, max |difference|, unit) where Δ = 0 lies on the proposed curve."""
    if not found:
        return ""
    parts = ", ".join(f"{symbol} {value:.2g} {unit}" for symbol, value, unit in found)
    return f"\nΔ = 0 (○) lies on the proposed curve at this scale;\nmax |difference|{where}: {parts}"


def _errors_figure(results: Mapping[str, Result], run: int, series: str, title: str, ylabels: tuple[str, str],
                   units: tuple[str, str]):
    """Figures 1 and 2: each channel over the first seconds and over the rest, with the Δ = 0 − proposed difference.

    Columns: [0, TRANSIENT] (the transient) and [TRANSIENT, T] (the steady state, on its own
    y-scale: a note says so); one column when the horizon is no longer than the transient
    panel. Rows: channel 1, its difference panel, channel 2, its difference panel.
    """
    first = next(iter(results.values()))
    t_end = float(first.t[-1])
    split = t_end > TRANSIENT + 0.5
    windows = [(float(first.t[0]), min(TRANSIENT, t_end))] + ([(TRANSIENT, t_end)] if split else [])
    diff = "proposed_delta0" in results and "proposed" in results
    rows = [0, 1] if not diff else [0, "d0", 1, "d1"]
    ratios = [3 if isinstance(r, int) else 1.2 for r in rows]
    width, height = (9.0 if split else 7.0), (7.6 if diff else 5.4)
    fig, axes = plt.subplots(len(rows), len(windows), figsize=(width, height), sharex="col", squeeze=False,
                             height_ratios=ratios, width_ratios=[1.0, 1.35][:len(windows)])
    handles = {}
    notes: dict[int, float] = {}
    for col, (start, stop) in enumerate(windows):
        for i, row in enumerate(rows):
            ax = axes[i, col]
            ax.grid(True, alpha=0.3)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))  # short labels: 7.5 ×1e−4
            if isinstance(row, int):
                curves = {}
                for name, res in results.items():
                    w = _window(res.t, start, stop)
                    y = np.asarray(res[series][w, run, row])
                    curves[name] = y
                    line, = ax.plot(res.t[w], y, label=_label(name), **_style(name, y.size))
                    handles.setdefault(name, line)
                found = _coincide(curves)
                if found is not None:
                    notes[row] = max(notes.get(row, 0.0), found)
                if col == 0:
                    ax.set_ylabel(f"{ylabels[row]} ({units[row]})")
            else:
                k = int(row[1])
                a, b = results["proposed_delta0"], results["proposed"]
                w = _window(a.t, start, stop)
                ax.plot(a.t[w], np.asarray(a[series][w, run, k]) - np.asarray(b[series][w, run, k]),
                        color=color("proposed_delta0"), linewidth=0.9)
                ax.axhline(0.0, color="0.5", linewidth=0.6)
                if col == 0:
                    ax.set_ylabel(f"Δ = 0 − proposed\n({units[k]})", fontsize=8)
        axes[0, col].set_title(f"first {stop - start:g} s (transient)" if col == 0 else
                               f"{start:g}–{stop:g} s (steady state; own y-scale)", fontsize=9)
        axes[-1, col].set_xlabel(TEX["t"])
    _bottom_legend(fig, list(handles.values()), [_label(n) for n in handles])
    symbols = (r"$\bar{\chi}_1$", r"$\bar{\chi}_2$") if series == "error" else (r"$\dot{\bar{\chi}}_1$",
                                                                               r"$\dot{\bar{\chi}}_2$")
    note = _coincide_line([(symbols[k], v, units[k]) for k, v in sorted(notes.items())],
                          " (panel below each channel)")
    fig.suptitle(title + note, fontsize=11 if not note else 10)
    _fixed_margins(fig, width, height, top_lines=(title + note).count("\n") + 2)
    return fig


def figure_position_errors(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 1: χ̄₁ = y_d − y (m) and χ̄₂ = Θ_d − Θ (rad) for each controller.

    Transient (first :data:`TRANSIENT` s) and steady state side by side, and the difference
    Δ = 0 minus proposed below each channel (the two curves coincide at the figure's scale).
    """
    return _errors_figure(results, run, "error", _title(1, note), (TEX["e1"], TEX["e2"]), ("m", "rad"))


def figure_velocity_errors(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 2: χ̄̇₁ (m/s) and χ̄̇₂ (rad/s) for each controller, laid out as Figure 1."""
    return _errors_figure(results, run, "error_rate", _title(2, note), (TEX["de1"], TEX["de2"]), ("m/s", "rad/s"))


def _tracking(results, run, actual, desired, title, ylabels, desired_labels, units):
    """Figures 3 and 4: each channel against its desired signal, first seconds beside the whole horizon."""
    first = next(iter(results.values()))
    t_end = float(first.t[-1])
    split = t_end > TRANSIENT + 0.5
    windows = [(float(first.t[0]), min(TRANSIENT, t_end))] + ([(float(first.t[0]), t_end)] if split else [])
    width, height = (9.0 if split else 7.0), 5.8
    fig, axes = plt.subplots(2, len(windows), figsize=(width, height), sharex="col", sharey="row", squeeze=False,
                             width_ratios=[1.0, 1.35][:len(windows)])
    handles, labels = [], []
    refs, ref_labels = [], []
    notes: dict[int, float] = {}
    for col, (start, stop) in enumerate(windows):
        for k in range(2):
            ax = axes[k, col]
            w = _window(first.t, start, stop)
            ref, = ax.plot(first.t[w], first[desired][w, run, k], color=REFERENCE, linewidth=2.6, alpha=0.3)
            if col == 0:
                refs.append(ref)
                ref_labels.append(f"desired {desired_labels[k]}")
            curves = {}
            for name, res in results.items():
                w = _window(res.t, start, stop)
                y = np.asarray(res[actual][w, run, k])
                curves[name] = y
                line, = ax.plot(res.t[w], y, **_style(name, y.size))
                if col == 0 and k == 0:
                    handles.append(line)
                    labels.append(_label(name))
            found = _coincide(curves)
            if found is not None:
                notes[k] = max(notes.get(k, 0.0), found)
            ax.grid(True, alpha=0.3)
            if col == 0:
                ax.set_ylabel(f"{ylabels[k]} ({units[k]})")
        axes[0, col].set_title(f"first {stop - start:g} s" if col == 0 else f"whole run, 0–{stop:g} s (same y-scale)",
                               fontsize=9)
        axes[-1, col].set_xlabel(TEX["t"])
    _bottom_legend(fig, refs + handles, ref_labels + labels, ncol=3)
    note = _coincide_line([(ylabels[k], v, units[k]) for k, v in sorted(notes.items())])
    fig.suptitle(title + note, fontsize=11 if not note else 10)
    _fixed_margins(fig, width, height, top_lines=(title + note).count("\n") + 2, legend_rows=2)
    return fig


def figure_position_tracking(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 3: y against y_d and Θ against Θ_d."""
    return _tracking(results, run, "chi", "chi_d", _title(3, note), (TEX["y"], TEX["theta"]),
                     (TEX["y_d"], TEX["theta_d"]), ("m", "rad"))


def figure_velocity_tracking(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 4: ẏ against ẏ_d and Θ̇ against Θ̇_d."""
    return _tracking(results, run, "chi_dot", "chi_d_dot", _title(4, note), (TEX["dy"], TEX["dtheta"]),
                     (TEX["dy_d"], TEX["dtheta_d"]), ("m/s", "rad/s"))


def moving_rms(values: np.ndarray, width: int) -> np.ndarray:
    """Centred moving RMS over ``width`` samples (shorter windows at the ends), same length as ``values``.

    ``sqrt(mean(x²))`` over the window; for a signal switching ±a it reads a, the
    amplitude of the chattering, where the raw trace is a solid block.
    """
    x = np.asarray(values, dtype=float)
    width = max(1, int(width))
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    n = x.shape[0]
    lo = np.clip(np.arange(n) - width // 2, 0, n)
    hi = np.clip(np.arange(n) + (width - width // 2), 0, n)
    return np.sqrt(np.maximum(c[hi] - c[lo], 0.0) / np.maximum(hi - lo, 1))


#: Moving-RMS window of Figure 5, s, and the zoomed window's length, s.
RMS_WINDOW = 0.1
ZOOM = 0.1
#: Floor of the moving RMS on Figure 5's log axis, N·m (a torque exactly 0 for a while).
RMS_FLOOR = 1e-3


def _wheel_styles(name: str) -> tuple[dict, dict]:
    """τ_R and τ_L of one controller: its colour (:mod:`fosmc.palette`), right solid, left dashed and lighter."""
    c = color(name)
    return dict(color=c, linestyle="-", linewidth=0.9), dict(color=c, linestyle="--", linewidth=0.9, alpha=0.6)


def _wheel_legend(fig, results) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="0.2", linestyle="-"), Line2D([], [], color="0.2", linestyle="--", alpha=0.6)]
    handles += [Line2D([], [], color=color(n), linewidth=2) for n in results]
    labels = [TEX["tau_R"] + " right wheel", TEX["tau_L"] + " left wheel"] + [_label(n) for n in results]
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)


def _zoom_window(first: Result) -> tuple[float, float]:
    t0, t_end = float(first.t[0]), float(first.t[-1])
    centre = t0 + 0.5 * (t_end - t0) if t_end - t0 > 2 * TRANSIENT else t0 + 0.7 * (t_end - t0)
    return centre, min(centre + ZOOM, t_end)


def figure_torques(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 5: wheel torques τ_R and τ_L of each controller (one row per controller), in two views.

    Left, the first :data:`TRANSIENT` s of the raw torques, one y-scale for every row (the
    start-up, where the torques saturate). Right, the moving RMS over :data:`RMS_WINDOW` s of
    the whole run on a log scale shared by the rows: for a chattering torque the raw trace is a
    solid block, its RMS reads the amplitude, and the log scale shows 0.05 N·m beside 10 N·m.
    The switching itself, a :data:`ZOOM` s window with every sample, is
    :func:`figure_torques_zoom` (a figure of its own, so that both read at the report's width).
    Each controller is drawn in its colour (:mod:`fosmc.palette`), τ_R solid and τ_L dashed.
    """
    n = len(results)
    first = next(iter(results.values()))
    t0, t_end = float(first.t[0]), float(first.t[-1])
    start = (t0, min(t0 + TRANSIENT, t_end))
    # Fixed margins instead of constrained layout: with shared axes the layout engine costs
    # more than the drawing.
    width, height = 9.0, 2.05 * n + 1.5
    fig, axes = plt.subplots(n, 2, figsize=(width, height), sharex="col", sharey="col", squeeze=False,
                             width_ratios=[1.0, 1.25])
    fig.subplots_adjust(left=0.085, right=0.985, top=1 - 0.85 / height, bottom=0.95 / height, wspace=0.25,
                        hspace=0.5)
    for i, (name, res) in enumerate(results.items()):
        dt = float(res.t[1] - res.t[0]) if res.t.shape[0] > 1 else 1.0
        w = max(1, int(round(RMS_WINDOW / dt)))
        w0 = _window(res.t, *start)
        for k, style in enumerate(_wheel_styles(name)):
            tau = np.asarray(res["tau"][:, run, k])
            axes[i, 0].plot(res.t[w0], tau[w0], **style)
            every = max(1, w // 10)  # smooth over w samples: every (w/10)-th point draws it as well
            axes[i, 1].plot(res.t[::every], np.maximum(moving_rms(tau, w), RMS_FLOOR)[::every], **style)
        axes[i, 0].set_ylabel(r"$\tau$ (N·m)")
        axes[i, 0].set_title(_label(name), fontsize=10, loc="left", fontweight="bold", color=color(name))
        axes[i, 1].set_yscale("log")
        # decades only, no minor ticks: readable, and cheaper to lay out
        axes[i, 1].yaxis.set_major_locator(matplotlib.ticker.LogLocator(base=10.0, numticks=6))
        axes[i, 1].yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        axes[i, 1].set_ylabel("moving RMS (N·m)", fontsize=9)
        for ax in axes[i]:
            ax.grid(True, alpha=0.3, which="major")
    axes[0, 0].set_title(f"raw, first {start[1] - start[0]:g} s", fontsize=9, loc="right")
    axes[0, 1].set_title(f"moving RMS over {RMS_WINDOW * 1e3:g} ms, whole run (log)", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel(TEX["t"])
    _wheel_legend(fig, results)
    fig.suptitle(_title(5, note) + "\n(each column one y-scale shared by its rows; the switching: Figure 5b)",
                 fontsize=10)
    return fig


def figure_torques_zoom(results: Mapping[str, Result], run: int = 0, note: str | None = None):
    """Figure 5b: a :data:`ZOOM` s window of the wheel torques in the steady state, every sample marked.

    One panel per controller side by side, one y-scale shared by all: the switching of each
    controller can be read sample by sample (Figure 5 shows the whole run).
    """
    n = len(results)
    first = next(iter(results.values()))
    zoom = _zoom_window(first)
    width, height = 9.0, 3.4
    fig, axes = plt.subplots(1, n, figsize=(width, height), sharey=True, squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.985, top=1 - 0.85 / height, bottom=1.15 / height, wspace=0.12)
    for i, (name, res) in enumerate(results.items()):
        ax = axes[0, i]
        w2 = _window(res.t, *zoom)
        for k, style in enumerate(_wheel_styles(name)):
            ax.plot(res.t[w2], np.asarray(res["tau"][w2, run, k]), marker=".", markersize=3, **style)
        ax.set_title(_label(name), fontsize=9, color=color(name), fontweight="bold")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel(TEX["t"])
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(3))
    axes[0, 0].set_ylabel(r"$\tau$ (N·m)")
    _wheel_legend(fig, results)
    title = (f"Figure 5b. Wheel torques, {zoom[0]:g}–{zoom[1]:g} s, every sample (one y-scale)"
             + (f"\n[{note}]" if note else ""))
    fig.suptitle(title, fontsize=10)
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
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.6), sharex=True, constrained_layout=True)
    # The proposed controller in its colour with the scenario's form, the other form in a colour no controller uses.
    styles = ({"color": color("proposed"), "linestyle": "-"}, {"color": OTHER[0], "linestyle": "--"})
    handles = []
    for (label, res), st in zip(results.items(), styles):
        n = int(np.searchsorted(res.t, res.t[0] + window, side="right"))
        t = res.t[:n]
        line, = axes[0].plot(t, np.max(np.abs(res["tau_command"][:n, run]), axis=-1), label=label, **st)
        handles.append(line)
        axes[1].plot(t, res["error"][:n, run, 0], label=label, **st)
        axes[2].plot(t, res["error"][:n, run, 1], label=label, **st)
    axes[0].set_yscale("log")
    axes[0].set_ylabel(r"max $|\tau_\mathrm{commanded}|$ (N·m)")
    axes[1].set_ylabel(r"$\bar{\chi}_1$ (m)")
    axes[2].set_ylabel(r"$\bar{\chi}_2$ (rad)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel(TEX["t"])
    _bottom_legend(fig, handles, [f"$D^{{\\alpha+1}}$ {h.get_label()}" for h in handles], ncol=2)
    title = rf"Proposed controller: raw GL vs initial-corrected $D^{{\alpha+1}}$, first {window:g} s"
    fig.suptitle(f"{title}\n[{note}]" if note else title, fontsize=11)
    return fig


def _path_axes(ax, results: Mapping[str, Result], run: int, until: float | None = None) -> list:
    """Draw the reference path and each result's path (x, y) on ``ax`` (equal scale); return the handles.

    ``until``: only t ≤ until (a magnified start). The start of each path is a filled circle,
    the reference's an open one.
    """
    from fosmc.animation import planar_path

    handles = []
    first = True
    for name, res in results.items():
        pose, ref = planar_path(res, run)
        k = slice(None) if until is None else slice(0, int(np.searchsorted(res.t, res.t[0] + until, side="right")))
        if first:
            h, = ax.plot(ref[k, 0], ref[k, 1], color=REFERENCE, linewidth=2.6, alpha=0.3, label="reference path")
            ax.plot(ref[0, 0], ref[0, 1], marker="o", markerfacecolor="white", markeredgecolor=REFERENCE,
                    markersize=7, linestyle="none")
            handles.append(h)
            first = False
        h, = ax.plot(pose[k, 0], pose[k, 1], label=_label(name), linewidth=1.3, **_style(name, pose[k].shape[0]))
        ax.plot(pose[0, 0], pose[0, 1], marker="o", color=color(name), markersize=5, linestyle="none")
        handles.append(h)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(r"$x$ (m)")
    ax.set_ylabel(r"$y$ (m)")
    ax.grid(True, alpha=0.3)
    return handles


def figure_path(results: Mapping[str, Result], run: int = 0, note: str | None = None, start: float = 1.0):
    """Figure 6: the robot's path in the plane against the reference path, whole run and first ``start`` s.

    Needs the recorded plant state ``x`` and the reference (``chi_d`` and ``x_d`` or
    ``chi_d_dot``: :func:`fosmc.animation.planar_path`). Both panels at equal scale in x and y.
    """
    width, height = 9.0, 4.6
    fig, axes = plt.subplots(1, 2, figsize=(width, height), width_ratios=[1.5, 1.0])
    fig.subplots_adjust(left=0.08, right=0.985, top=1 - 0.75 / height, bottom=1.35 / height, wspace=0.28)
    handles = _path_axes(axes[0], results, run)
    _path_axes(axes[1], results, run, until=start)
    first = next(iter(results.values()))
    axes[0].set_title(f"whole run, 0–{float(first.t[-1]):g} s", fontsize=9)
    axes[1].set_title(f"first {start:g} s (magnified)", fontsize=9)
    from matplotlib.lines import Line2D

    starts = [Line2D([], [], marker="o", markerfacecolor="white", markeredgecolor=REFERENCE, linestyle="none",
                     label="reference start"),
              Line2D([], [], marker="o", color="0.3", linestyle="none", label="robot start")]
    _bottom_legend(fig, handles + starts, [h.get_label() for h in handles + starts], ncol=3)
    title = "Figure 6. The robot's path in the plane" + (f"\n[{note}]" if note else "")
    fig.suptitle(title, fontsize=10)
    return fig


def quicklook(results: Mapping[str, Result], run: int = 0, title: str | None = None):
    """One page: errors, tracking of y and Θ, wheel torques and the path in the plane, for each controller.

    ``title`` defaults to "<scenario>: quick look" from the results' metadata. The path row
    (:func:`figure_path`'s panels) is drawn when every result holds the plant state ``x`` and
    the reference.
    """
    with_path = all("x" in r and "chi_d" in r and ("x_d" in r or "chi_d_dot" in r) for r in results.values())
    layout = [["e0", "e1"], ["c0", "c1"], ["t0", "t1"]] + ([["p", "q"]] if with_path else [])
    fig, named = plt.subplot_mosaic(layout, figsize=(10, 10.4 if with_path else 7.8), constrained_layout=True,
                                    height_ratios=[1, 1, 1] + ([1.6] if with_path else []))
    axes = np.array([[named["e0"], named["e1"]], [named["c0"], named["c1"]], [named["t0"], named["t1"]]])
    for ax in axes[:2].ravel():
        ax.sharex(axes[2, 0])
    first = next(iter(results.values()))
    handles, labels = [], []
    for k, desired in enumerate((TEX["y_d"], TEX["theta_d"])):
        ref, = axes[1, k].plot(first.t, first["chi_d"][:, run, k], color=REFERENCE, linewidth=2.6, alpha=0.3)
        handles.append(ref)
        labels.append(f"reference {desired}")
    for name, res in results.items():
        for k in range(2):
            n = res.t.shape[0]
            line, = axes[0, k].plot(res.t, res["error"][:, run, k], **_style(name, n))
            axes[1, k].plot(res.t, res["chi"][:, run, k], **_style(name, n))
            axes[2, k].plot(res.t, res["tau"][:, run, k], linewidth=0.8, **_style(name))
        handles.append(line)
        labels.append(_label(name))
    titles = [[r"$\bar{\chi}_1$ (m)", r"$\bar{\chi}_2$ (rad)"], [r"$y$ (m)", r"$\Theta$ (rad)"],
              [r"$\tau_R$ (N·m)", r"$\tau_L$ (N·m)"]]
    for i in range(3):
        for k in range(2):
            axes[i, k].set_ylabel(titles[i][k])
            axes[i, k].grid(True, alpha=0.3)
    for k in range(2):
        axes[2, k].set_xlabel(TEX["t"])
    if with_path:
        horizon = float(first.t[-1] - first.t[0])
        start = min(1.0, horizon)
        _path_axes(named["p"], results, run)
        _path_axes(named["q"], results, run, until=start)
        named["p"].set_title("path in the plane, whole run (○ reference start, ● robot start)", fontsize=9)
        named["q"].set_title(f"path, first {start:g} s (magnified)", fontsize=9)
    _bottom_legend(fig, handles, labels, ncol=3)
    if title is None:
        runs = first.metadata.get("runs") or [{}]
        scenario = runs[0].get("name") if runs else None
        horizon = float(first.t[-1] - first.t[0])
        title = f"{scenario or 'simulation'}: quick look, {horizon:g} s (errors, tracking, wheel torques, path)"
    fig.suptitle(title, fontsize=11)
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
