"""What the loop records, and the one place a finished loop becomes a :class:`~fosmc.result.Result`.

Inside the loop only the plant state x, u, τ, τ_cmd, the controller's diagnostics and a
plant's own series are saved; everything else (χ, χ̇, χ_d …, the errors, τ_d, x_d) is
derived from them after the loop, vectorised over time (:func:`derive`). :func:`finish`
derives the requested series, sets a stopped run's samples from its stop on to NaN, writes
each run's message and the metadata: every driver and every plant ends there.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fosmc._version import __version__
from fosmc.loop.stops import REACHED, StopLog
from fosmc.problem import Problem
from fosmc.result import Result

__all__ = ["DEFAULT_SERIES", "POSE_SERIES", "LOOP_SERIES", "LoopOutput", "derive", "derive_pose", "finish",
           "loop_buffers", "series_names", "split"]

#: Series recorded when ``record`` is not given (plus the controller's diagnostics and the plant's own series).
DEFAULT_SERIES = (
    "x", "chi", "chi_dot", "chi_d", "chi_d_dot", "chi_d_ddot", "error", "error_rate", "u", "tau", "tau_command",
    "tau_d", "x_d",
)
#: The same on a plane path (the pose task, docs/pose.md): the path's pose, Kanayama's error in the
#: robot frame, the position and cross-track errors, and the share of the tyre grip the wheels use.
POSE_SERIES = (
    "x", "pose_d", "pose_error", "position_error", "cross_track", "u", "tau", "tau_command", "tau_d", "grip_used",
)
#: Saved inside the loop, with their widths; everything else is derived from them (and the
#: reference and disturbance, which are functions of t alone) after the loop.
LOOP_SERIES = {"x": 5, "u": 2, "tau": 2, "tau_command": 2}
_NEEDS_STATE = {"x", "chi", "chi_dot", "error", "error_rate", "pose_error", "position_error", "cross_track",
                "grip_used"}


class LoopOutput(NamedTuple):
    """What a driver hands to :func:`finish`."""

    buffers: dict  #: name → recorded series, time-first (n_rec, B, ...) (views of run-first memory allowed)
    stops: StopLog  #: how and when each run stopped
    ref_grid: object  #: the reference sampled on the recorded grid, or None (sampled again)


def series_names(record, ctrl, plant_series=(), task: str = "chart") -> tuple[tuple[str, ...], list[str]]:
    """(every requested name, the ones saved inside the loop): ``record`` checked against what is known.

    ``record=None`` asks for the task's defaults (:data:`DEFAULT_SERIES` on the chart,
    :data:`POSE_SERIES` on a plane path), the controller's diagnostics and ``plant_series``.
    """
    defaults = POSE_SERIES if task == "pose" else DEFAULT_SERIES
    names = tuple(defaults + tuple(ctrl.diagnostics) + tuple(plant_series)) if record is None else tuple(record)
    known = set(defaults) | set(ctrl.diagnostics) | set(plant_series)
    for name in names:
        if name not in known:
            raise ValueError(f"`record` names an unknown series {name!r}; known: {', '.join(sorted(known))}")
    inside = [n for n in names if n in LOOP_SERIES or n in ctrl.diagnostics or n in plant_series]
    if _NEEDS_STATE.intersection(names) and "x" not in inside:
        inside.append("x")
    if "grip_used" in names and "tau" not in inside:
        inside.append("tau")
    return names, inside


def loop_buffers(inside, n_rec: int, batch: int, columns: dict):
    """The buffers the compiled loop fills, run-first (B, n_rec, k) ((1, 0, k) when not recorded).

    Run-first because the compiled loop runs one run after another, so a run's samples land
    next to each other instead of B·k floats apart (one cache line and often one page per
    write at large B); always C-contiguous, so that every recording choice and batch size
    calls the same compiled kernel. :func:`split` gives time-first (n_rec, B, k) views.
    Not filled: the loop writes every sample of a running run, and :func:`finish` sets a
    stopped run's samples from its stop on to NaN. Returns ``(rec, rec_diag)``: the
    :data:`LOOP_SERIES` by name, and the controller's diagnostics rows (``columns``: name →
    column or (start, stop)).
    """
    want = set(inside)

    def alloc(k, recorded):
        return np.empty((batch, n_rec, k)) if recorded else np.empty((1, 0, k))

    rec = {name: alloc(k, name in want) for name, k in LOOP_SERIES.items()}
    n_diag = max([0] + [(c[1] if isinstance(c, tuple) else c + 1) for c in columns.values()])
    rec_diag = alloc(n_diag, True) if want & set(columns) else alloc(max(n_diag, 1), False)
    return rec, rec_diag


def split(rec, rec_diag, inside, columns) -> dict:
    """The recorded series, time-first (n_rec, B, ...) views of the run-first buffers.

    Views, not copies: a copy to time-first memory cost 10 % of a Monte Carlo chunk and
    doubled its peak memory, and what reads the series after the loop (the metrics, a run's
    own series ``[:, b]``) goes run by run, which run-first memory serves best.
    """
    out = {name: rec[name].transpose(1, 0, 2) for name in inside if name in LOOP_SERIES}
    for name in inside:
        if name in columns:
            c = columns[name]
            out[name] = rec_diag[:, :, c[0]:c[1]].transpose(1, 0, 2) if isinstance(c, tuple) else rec_diag[:, :, c].T
    return out


def derive(names, buffers, t_grid, problem: Problem, ref=None) -> dict[str, np.ndarray]:
    """The requested series, derived from the recorded ones where they are not recorded.

    ``ref``: the reference sampled on ``t_grid`` already, if it was. χ̇ is derived from the
    state (v sin Θ, ω) unless the plant recorded it (MuJoCo: the measured one, which need not
    be v sin Θ when a wheel slips).
    """
    if problem.task == "pose":
        return derive_pose(names, buffers, t_grid, problem, ref)
    series: dict[str, np.ndarray] = {}
    B = problem.batch_size
    x = buffers.get("x")
    if ref is None and {"chi_d", "chi_d_dot", "chi_d_ddot", "error", "error_rate"} & set(names):
        ref = problem.reference.sample_grid(t_grid)
    chi = chi_dot = None
    time_first = lambda run_first: run_first.transpose(1, 0, 2)  # noqa: E731
    if x is not None:
        wanted = set(names)
        xr = time_first(x)  # run-first, the compiled loop's memory order (x is a time-first view of it)
        if wanted & {"chi", "error"}:
            chi = x[:, :, 1:3]  # a view of x: both hold NaN from a stopped run's stop on (finish)
        chi_dot = buffers.get("chi_dot")
        if chi_dot is None and wanted & {"chi_dot", "error_rate"}:
            chi_dot = time_first(np.stack([xr[:, :, 3] * np.sin(xr[:, :, 2]), xr[:, :, 4]], axis=-1))
    shape = (t_grid.shape[0], B, 2)
    for name in names:
        if name in buffers:
            series[name] = buffers[name]
        elif name == "chi":
            series[name] = chi
        elif name == "chi_dot":
            series[name] = chi_dot
        elif name in ("chi_d", "chi_d_dot", "chi_d_ddot"):
            field = {"chi_d": "chi", "chi_d_dot": "chi_dot", "chi_d_ddot": "chi_ddot"}[name]
            series[name] = np.broadcast_to(getattr(ref, field), shape).copy()
        elif name == "error":
            series[name] = time_first(time_first(ref.chi) - time_first(chi))
        elif name == "error_rate":
            series[name] = time_first(time_first(ref.chi_dot) - time_first(chi_dot))
        elif name == "tau_d":
            if problem.disturbance is None:
                series[name] = np.zeros((t_grid.shape[0], B, 3))
            else:
                series[name] = np.broadcast_to(problem.disturbance.sample_grid(t_grid), (t_grid.shape[0], B, 3)).copy()
        elif name == "x_d":
            # x_d(t) = x(0) + ∫ ẏ_d cot Θ_d: where x goes if χ tracks χ_d exactly from the start.
            x_d = problem.reference.x_position(t_grid, 0.0)[:, None] + problem.x0[None, :, 0]
            series[name] = x_d[:, :, None]
    return series


def derive_pose(names, buffers, t_grid, problem: Problem, rows=None) -> dict[str, np.ndarray]:
    """The requested series of a plane path (:data:`POSE_SERIES`), derived from x, τ and the path.

    ``rows``: the path's reference rows on ``t_grid`` already (:class:`fosmc.pose.PathTable`), if
    they were. ``grip_used`` per wheel is √((τ/r_w)² + (m v ω / 2)²) / (μ N_w), N_w =
    (1 − caster_share) m g / 2, with the true robot's m and r_w and the scenario's
    ``plant.wheel_friction`` μ (:func:`fosmc.paths.feasibility`): the share of the friction
    circle the model's wheels would use (longitudinal traction and half the centripetal
    force; the MuJoCo plant measures its own, ``traction``).
    """
    from fosmc.paths import GRAVITY
    from fosmc.pose import cross_track_error, pose_error, position_error, reference_rows

    series: dict[str, np.ndarray] = {}
    B, n_t = problem.batch_size, t_grid.shape[0]
    wanted = set(names)
    if rows is None and wanted & {"pose_d", "pose_error", "position_error", "cross_track"}:
        rows = reference_rows(problem.reference.sample_grid(t_grid))
    x = buffers.get("x")
    if x is not None and rows is not None:
        pose, pose_d = x[:, :, :3], rows[:, None, :3]
    for name in names:
        if name in buffers:
            series[name] = buffers[name]
        elif name == "pose_d":
            series[name] = np.broadcast_to(rows[:, None, :3], (n_t, B, 3)).copy()
        elif name == "pose_error":
            series[name] = pose_error(pose, pose_d)
        elif name == "position_error":
            series[name] = position_error(pose, pose_d)
        elif name == "cross_track":
            series[name] = cross_track_error(pose, pose_d)
        elif name == "tau_d":
            series[name] = (np.zeros((n_t, B, 3)) if problem.disturbance is None else
                            np.broadcast_to(problem.disturbance.sample_grid(t_grid), (n_t, B, 3)).copy())
        elif name == "grip_used":
            true = problem.plant.params
            m = np.broadcast_to(np.asarray(true.mass, dtype=float), (B,))
            rw = np.broadcast_to(np.asarray(true.wheel_radius, dtype=float), (B,))
            plant = problem.scenarios[0].plant
            mu = np.array([s.plant.wheel_friction for s in problem.scenarios])
            normal = (1.0 - plant.caster_share) * m * GRAVITY / 2.0
            lateral = 0.5 * m * x[:, :, 3] * x[:, :, 4]
            tau = buffers["tau"]
            series[name] = np.sqrt((tau / rw[None, :, None]) ** 2 + lateral[:, :, None] ** 2) / (mu * normal)[None, :, None]
    return series


def finish(problem: Problem, ctrl, names, out: LoopOutput, every: int, wall: float, *, integrator, **extra) -> Result:
    """The Result of a finished loop, for every driver and plant.

    Derives the requested series (:func:`derive`); each stopped run's series hold NaN from
    its first recorded sample at or after the stop; its message comes from the one table of
    :mod:`fosmc.loop.stops`. The metadata names the version, controller, integrator, h,
    ``every``, the wall time, ``extra`` (the driver, the plant), the seeds and the scenarios.
    """
    B, h = problem.batch_size, problem.h
    n_rec = problem.n_steps // every + 1
    t_grid = np.arange(n_rec) * (h * every)
    alive = out.stops.running.copy()
    stopped = [(int(b), -(-int(out.stops.STOP[b, 0]) // every)) for b in np.flatnonzero(~alive)]  # first sample at or after the stop
    # The compiled loop leaves a stopped run's later samples unwritten (np.empty: whatever the
    # memory held, an inf or a signalling NaN among it): NaN them before anything reads them.
    for values in out.buffers.values():
        if isinstance(values, np.ndarray) and values.ndim >= 2 and values.shape[:2] == (n_rec, B):
            for b, first in stopped:
                values[first:, b] = np.nan
    series = derive(names, out.buffers, t_grid, problem, out.ref_grid)
    messages = [REACHED] * B
    for b, first in stopped:
        messages[b] = out.stops.message(b, problem)
        for values in series.values():
            values[first:, b] = np.nan
    metadata = {
        "fosmc_version": __version__,
        "controller": ctrl.describe(),
        "integrator": integrator,
        "h": h,
        "every": every,
        "wall_time_s": wall,
        **extra,
        "seeds": [s.seed for s in problem.scenarios],
        "runs": [s.to_dict() for s in problem.scenarios],
    }
    return Result(t=t_grid, series=series, success=alive, message=tuple(messages), controller=ctrl.name,
                  metadata=metadata)
