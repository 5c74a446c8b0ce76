"""``fosmc plot``: draw saved runs again — errors, torques, the x–y path, any recorded series.

What it reads (each argument one of these; several are overlaid in one figure):

=====================================  ===============================================
a saved result                         ``PATH``, ``PATH.npz`` or ``PATH.json`` written by
                                       :meth:`fosmc.result.Result.save` (``fosmc simulate``
                                       writes one per controller), every run of it
a ``fosmc simulate`` folder            every result in it
a ``fosmc reproduce`` folder           every result of its ``runs/``
a ``montecarlo`` or ``sweep`` folder   the series of ``series/*.npz`` (written with
                                       ``--save-series``: errors, error rates, torques),
                                       every run and grid point
one ``series/<chunk>.npz`` of a study  its runs
=====================================  ===============================================

A folder of another kind, a file that is not one of these or a study saved without its
series is refused with a :class:`ReplotError` naming the path and the reason.

The figure has one row per chosen series (by default ``error``, ``tau`` and ``path``; for a
run on a plane path, the full-pose task, ``pose_error`` — Kanayama's e_x, e_y, e_θ in the robot
frame — instead of ``error``; any recorded series by name, e.g. ``r``, ``u``, ``x``, ``chi``,
``position_error``), one panel per component, and ``path`` the x–y path with the reference's
(the chart's x_d and y_d, or the plane path's ``pose_d``; it needs the ``x`` series, which a
study does not keep). Each controller has one colour and line style, the ones of every fosmc figure
(:data:`fosmc.plots.STYLES`); a controller fosmc does not ship gets a colour of its own from
:data:`EXTRA_COLOURS`, chosen by its name, so it too keeps it from figure to figure. With many
runs (a Monte Carlo) each is a thin line and the legend names the controllers.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from fosmc.palette import SPARE, line_style

__all__ = ["EXTRA_COLOURS", "ReplotError", "Trace", "controller_style", "default_series", "figure", "load_traces",
           "replot"]

#: Colours of controllers without a style in :data:`fosmc.plots.STYLES`: the palette's spare
#: ones (:data:`fosmc.palette.SPARE`, picked by a hash of the name). None of the shipped colours.
EXTRA_COLOURS = SPARE
#: Series drawn when none are asked for (chart runs; :func:`default_series` adds the pose task's).
DEFAULT_SERIES = ("error", "tau", "path")


def default_series(traces) -> tuple[str, ...]:
    """The series drawn when none are asked for: :data:`DEFAULT_SERIES`, with ``pose_error`` for the
    runs on a plane path (the full-pose task records it instead of the chart's ``error``)."""
    errors = [name for name in ("error", "pose_error") if any(name in tr.series for tr in traces)]
    return tuple(errors or ["error"]) + DEFAULT_SERIES[1:]


class ReplotError(ValueError):
    """A path or an option ``fosmc plot`` cannot use; the message names it and says why."""


@dataclass
class Trace:
    """One run to draw: its controller, times and series (each (n_t, k), k components).

    Attributes
    ----------
    controller : str
        Registry name (it picks the colour).
    label : str
        Where it came from (file or folder, and the run), for messages.
    t : (n_t,) array
        Sample times in s.
    series : dict of str to (n_t, k) arrays
    components : dict of str to tuple of str
        Component labels per series (``y``, ``theta``, ``right``, ...).
    units : dict of str to tuple of str
        SI unit per component.
    scenario : str
        The scenario's name, when the file says it.
    run : int
        The run's index: in its result's batch, or its Monte Carlo run number in a study.
    """

    controller: str
    label: str
    t: np.ndarray
    series: dict[str, np.ndarray]
    components: dict[str, tuple[str, ...]] = field(default_factory=dict)
    units: dict[str, tuple[str, ...]] = field(default_factory=dict)
    scenario: str = ""
    run: int = 0


# ---------------------------------------------------------------------------- loading
def _labels(name: str, k: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    from fosmc.result import COMPONENT_UNITS, SERIES_COMPONENTS

    labels = SERIES_COMPONENTS.get(name)
    if labels is None or len(labels) != k:
        labels = ("",) if k == 1 else tuple(str(i) for i in range(k))
    units = COMPONENT_UNITS.get(name)
    if units is None or len(units) != k:
        units = ("",) * k
    return tuple(labels), tuple(units)


def _trace(controller: str, label: str, t: np.ndarray, series: dict[str, np.ndarray], scenario: str = "",
           run: int = 0) -> Trace:
    flat = {name: np.asarray(v, dtype=float).reshape(v.shape[0], -1) for name, v in series.items()}
    comps, units = {}, {}
    for name, v in flat.items():
        comps[name], units[name] = _labels(name, v.shape[1])
    return Trace(controller, label, np.asarray(t, dtype=float), flat, comps, units, scenario, int(run))


def _from_result(stem: Path) -> list[Trace]:
    """Every run of the result saved at ``stem`` (.npz + .json)."""
    from fosmc.result import Result

    try:
        res = Result.load(stem)
    except Exception as exc:  # a damaged or foreign file: say which, whatever numpy or json raised
        raise ReplotError(f"`RESULT` {stem}.npz/.json is not a readable fosmc result: {type(exc).__name__}: {exc}") \
            from None
    runs = res.metadata.get("runs") if isinstance(res.metadata, dict) else None
    scenario = runs[0].get("name", "") if isinstance(runs, list) and runs and isinstance(runs[0], dict) else ""
    out = []
    for b in range(res.batch_size):
        label = f"{stem}" + (f" run {b}" if res.batch_size > 1 else "")
        out.append(_trace(res.controller or stem.name, label, res.t, {k: v[:, b] for k, v in res.series.items()},
                          scenario, b))
    return out


def _from_chunk(path: Path, controller: str | None = None, scenario: str = "") -> list[Trace]:
    """The runs of one study chunk file ``series/<controller>-p…-r…-n…-<digest>.npz``."""
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:
        raise ReplotError(f"`RESULT` {path} is not a readable .npz file: {type(exc).__name__}: {exc}") from None
    if not {"t", "run", "point"} <= set(arrays):
        raise ReplotError(f"`RESULT` {path} is not a fosmc result: a saved result has a .json beside it, and a "
                          f"study's series file holds t, run and point (this one holds {', '.join(sorted(arrays))})")
    if controller is None:
        parts = path.stem.rsplit("-", 4)
        controller = parts[0] if len(parts) == 5 else path.stem
    t, runs, points = arrays.pop("t"), arrays.pop("run"), arrays.pop("point")
    several_points = bool(np.any(points != points[0])) if points.size else False
    out = []
    for b in range(runs.shape[0]):
        where = f"grid point {int(points[b])}, run {int(runs[b])}" if several_points or points[b] else f"run {int(runs[b])}"
        out.append(_trace(controller, f"{path} ({where})", t, {k: v[:, b] for k, v in arrays.items()}, scenario,
                          int(runs[b])))
    return out


def _study(folder: Path) -> list[Trace]:
    try:
        manifest = json.loads((folder / "study.json").read_text(encoding="utf-8"))
        spec = manifest["spec"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReplotError(f"`RESULT` {folder}/study.json cannot be read: {exc}") from None
    scenario = spec.get("scenario", {}).get("name", "") if isinstance(spec.get("scenario"), dict) else ""
    files = sorted((folder / "series").glob("*.npz")) if (folder / "series").is_dir() else []
    if not files:
        raise ReplotError(f"`RESULT` {folder} is a {spec.get('kind', 'study')} folder without time series "
                          "(it keeps only the metrics unless run with --save-series): nothing to plot; rerun the "
                          "study with --save-series")
    controllers = list(spec.get("controllers") or [])
    out = []
    for path in files:
        name = next((c for c in sorted(controllers, key=len, reverse=True) if path.stem.startswith(f"{c}-")), None)
        out += _from_chunk(path, name, scenario)
    return out


def _folder(folder: Path) -> list[Trace]:
    from fosmc.outdir import read_marker

    marker = read_marker(folder)
    kind = marker.get("kind") if marker else None
    if (folder / "study.json").is_file():
        return _study(folder)
    if kind == "reproduce" or (folder / "runs").is_dir():
        folder = folder / "runs"
    stems = sorted(p.with_suffix("") for p in folder.glob("*.json") if p.with_suffix(".npz").is_file())
    if not stems:
        what = f"a `{kind}` output folder" if kind else "a folder"
        raise ReplotError(f"`RESULT` {folder} is {what} without saved runs (no PATH.npz + PATH.json pair): nothing "
                          "to plot; give a result, or the folder of `fosmc simulate`, `reproduce`, or a study run "
                          "with --save-series")
    return [trace for stem in stems for trace in _from_result(stem)]


def load_traces(paths: Iterable[str | Path]) -> list[Trace]:
    """Every run the paths hold (see the module docstring), in the order given."""
    out: list[Trace] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            out += _folder(path)
            continue
        stem = path.with_suffix("") if path.suffix in (".npz", ".json") else path
        if stem.with_suffix(".npz").is_file() and stem.with_suffix(".json").is_file():
            out += _from_result(stem)
        elif path.suffix == ".npz" and path.is_file():
            out += _from_chunk(path)
        elif path.exists():
            raise ReplotError(f"`RESULT` {path} is not a saved fosmc result (a PATH.npz + PATH.json pair, a study's "
                              "series/*.npz, or a folder of them)")
        else:
            raise ReplotError(f"`RESULT` {path} does not exist")
    return out


# ---------------------------------------------------------------------------- drawing
def controller_style(name: str, n_points: int | None = None) -> dict:
    """Colour and line style of a controller: fosmc's own (:data:`fosmc.plots.STYLES`, with the
    markers of :data:`fosmc.plots.MARKERS` along a curve of ``n_points`` samples) or, for another
    name, a colour of :data:`EXTRA_COLOURS` picked by the name's CRC-32, solid."""
    from fosmc.plots import MARKERS, STYLES

    if name not in STYLES:
        return line_style(name)  # fosmc.palette: a spare colour by the name's CRC-32, solid
    style = dict(STYLES[name])
    if n_points is not None and name in MARKERS:
        style.update(MARKERS[name], markevery=max(1, n_points // 18))
    return style


def _check_series(traces: Sequence[Trace], series: Sequence[str]) -> None:
    have = sorted({name for tr in traces for name in tr.series})
    for name in series:
        if name == "path":
            continue
        if not any(name in tr.series for tr in traces):
            raise ReplotError(f"`--series` {name!r} is in none of the runs (they hold: {', '.join(have)}; and 'path')")


def figure(traces: Sequence[Trace], series: Sequence[str] | None = None, title: str | None = None):
    """The figure of ``traces``: one row per series (default :func:`default_series`), one panel per
    component (``path``: the x–y path).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from fosmc.plots import LABELS

    if not traces:
        raise ReplotError("no runs to plot")
    series = list(dict.fromkeys(default_series(traces) if series is None else series))
    _check_series(traces, series)
    notes = []
    if "path" in series and not any("x" in tr.series and tr.series["x"].shape[1] >= 2 for tr in traces):
        series.remove("path")
        notes.append("no x–y path: the runs hold no `x` series (a study keeps errors and torques only)")
        if not series:
            raise ReplotError("`--series` path needs the `x` series, which none of the runs holds (a study keeps "
                              "errors and torques only)")
    rows = []  # (series, component indices) per row, at most three panels a row
    for name in series:
        k = 1 if name == "path" else max(tr.series[name].shape[1] for tr in traces if name in tr.series)
        per = 3 if k > 2 else max(k, 1)
        rows += [(name, list(range(i, min(i + per, k)))) for i in range(0, k, per)]
    ncols = max(2, max(len(c) for _, c in rows))
    height = sum(3.2 if name == "path" else 2.3 for name, _ in rows) + 1.2
    fig = plt.figure(figsize=(4.2 * ncols, height), layout="constrained")
    grid = fig.add_gridspec(len(rows), ncols, height_ratios=[1.4 if n == "path" else 1.0 for n, _ in rows])
    counts: dict[str, int] = {}
    for tr in traces:
        counts[tr.controller] = counts.get(tr.controller, 0) + 1
    width = lambda c: 1.0 if counts[c] == 1 else 0.6  # noqa: E731
    # a few runs opaque (two blended colours would read as a third); many faint, to show the spread
    alpha = lambda c: 1.0 if counts[c] <= 5 else max(0.2, 2.0 / math.sqrt(counts[c]))  # noqa: E731
    first_axes = None
    for i, (name, comps) in enumerate(rows):
        if name == "path":
            ax = fig.add_subplot(grid[i, :])
            _path(ax, traces, width, alpha)
            continue
        for j, k in enumerate(comps):
            ax = fig.add_subplot(grid[i, j], sharex=first_axes)
            first_axes = first_axes or ax
            label, unit = "", ""
            for tr in traces:
                values = tr.series.get(name)
                if values is None or k >= values.shape[1]:
                    continue
                ax.plot(tr.t, values[:, k], linewidth=width(tr.controller), alpha=alpha(tr.controller),
                        **controller_style(tr.controller, values.shape[0] if counts[tr.controller] == 1 else None))
                label, unit = tr.components[name][k], tr.units[name][k]
            text = f"{name}[{label}]" if label else name
            ax.set_ylabel(f"{text} ({unit})" if unit else text)
            ax.set_xlabel("t (s)")
            ax.grid(True, alpha=0.3)
    handles = [Line2D([], [], **controller_style(c, 18 if counts[c] == 1 else None)) for c in counts]
    labels = [LABELS.get(c, c) + (f" ({n} runs)" if n > 1 else "") for c, n in counts.items()]
    fig.legend(handles, labels, loc="outside lower center", ncol=min(3, len(handles)), fontsize=8, frameon=False)
    if title is None:
        scenarios = sorted({tr.scenario for tr in traces if tr.scenario})
        title = f"{', '.join(scenarios) or 'saved runs'}: {', '.join(series)}"
    fig.suptitle(title + ("".join(f"\n[{n}]" for n in notes)), fontsize=10)
    return fig


def _path(ax, traces: Sequence[Trace], width, alpha) -> None:
    """The x–y path of every trace with an ``x`` series, and the reference's."""
    reference_done = False
    for tr in traces:
        x = tr.series.get("x")
        if x is None or x.shape[1] < 2:
            continue
        ax.plot(x[:, 0], x[:, 1], linewidth=width(tr.controller), alpha=alpha(tr.controller),
                **controller_style(tr.controller))
        if not reference_done:
            if "pose_d" in tr.series:  # a plane path: its x_d, y_d
                ref_x, ref_y = tr.series["pose_d"][:, 0], tr.series["pose_d"][:, 1]
            elif "x_d" in tr.series and "chi_d" in tr.series:  # the chart: x_d beside χ_d = [y_d, Θ_d]
                ref_x, ref_y = tr.series["x_d"][:, 0], tr.series["chi_d"][:, 0]
            else:
                continue
            ax.plot(ref_x, ref_y, color="black", linewidth=2.6, alpha=0.3, label="reference")
            ax.legend(loc="best", fontsize=8, frameon=False)
            reference_done = True
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def replot(paths: Sequence[str | Path], out: str | Path | None = None, *, series: Sequence[str] | None = None,
           run: int | None = None, title: str | None = None) -> Path | None:
    """Load ``paths``, draw them and write ``out`` (.png or .pdf), or show the figure if ``out`` is None.

    ``run`` keeps only the runs with that index (the batch index of a result, the run number
    of a study). Returns the written path (None when shown).
    """
    if out is not None and Path(out).suffix.lower() not in (".png", ".pdf"):
        raise ReplotError(f"`--out` must end in .png or .pdf, got {str(out)!r}")
    if not paths:
        raise ReplotError("give at least one `RESULT`")
    traces = load_traces(paths)
    if run is not None:
        kept = [tr for tr in traces if tr.run == run]
        if not kept:
            raise ReplotError(f"`--run` {run} is in none of the results")
        traces = kept
    if out is None:
        return _show(traces, series or None, title)
    from fosmc.plots import save_figure

    target = Path(out)
    fig = figure(traces, series or None, title)
    return save_figure(fig, target.with_suffix(""), formats=(target.suffix.lower().lstrip("."),))[0]


def _show(traces, series, title) -> None:
    """Draw on screen, keeping the interactive backend (importing fosmc.plots selects Agg)."""
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.backends import BackendFilter, backend_registry

    backend = matplotlib.get_backend()
    if backend.lower() in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE):
        raise ReplotError(f"no screen to draw on (matplotlib backend {backend!r}): give `--out FILE.png` or "
                          "`--out FILE.pdf`")
    import fosmc.plots  # noqa: F401  (selects Agg on import)

    plt.switch_backend(backend)
    figure(traces, series, title)
    plt.show()
    return None
