"""An animation of a run: the robot seen from above, with its footprint, following its reference.

:func:`animate` draws run ``run`` of a :class:`~fosmc.result.Result` in the plane: the
reference path (x_d, y_d), the path driven so far, the desired pose as a faint ghost and the
robot itself at true scale — chassis, both wheels on the axle (their length the wheel
diameter 2 r_w, their spacing the axle 2R) and a heading arrow. ``fosmc animate RESULT``
calls it; ``fosmc reproduce`` writes ``animation.gif`` of the proposed controller this way.

The pose is the recorded plant state ``x`` = [x, y, Θ, v, ω] (the true pose, not the
measured one). On a plane path the reference pose is the recorded ``pose_d``. On the chart
the reference's x_d comes from the recorded ``x_d`` when present, else it is
integrated from the recorded reference as x_d(t) = x(0) + ∫₀ᵗ ẏ_d cot Θ_d dt (trapezoidal
rule; the chart χ = [y, Θ] does not command x, see docs/design.md, 'The model').

The geometry is read from the run's metadata (``runs[run].robot``: ``wheel_radius``,
``half_axle``), or given with ``robot=``.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping

import numpy as np

from fosmc.result import Result, atomic_write_bytes

__all__ = ["animate", "frame_times", "footprint", "planar_path"]

#: Chassis length along the heading, as a multiple of the half axle R (the paper gives no
#: chassis; this reads as a robot without hiding the wheels).
CHASSIS_LENGTH = 1.4


def planar_path(result: Result, run: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(pose (n_t, 3) = [x, y, Θ], reference (n_t, 3) = [x_d, y_d, Θ_d]) of run ``run``.

    A full-pose run (a plane path) records the reference pose itself, ``pose_d``; a chart run
    its χ_d, from which x_d follows (module docstring).

    Raises
    ------
    ValueError
        When the result lacks the plant state ``x`` or the reference (``pose_d``, or ``chi_d``).
    """
    if "x" in result and "pose_d" in result:
        return (np.asarray(result["x"][:, run, :3], dtype=float), np.asarray(result["pose_d"][:, run], dtype=float))
    for name in ("x", "chi_d"):
        if name not in result:
            raise ValueError(f"an animation needs the recorded series {name!r}; this result holds "
                             f"{', '.join(sorted(result.series))} (simulate with record including 'x' and 'chi_d')")
    state = np.asarray(result["x"][:, run], dtype=float)
    pose = state[:, :3]
    chi_d = np.asarray(result["chi_d"][:, run], dtype=float)
    if "x_d" in result:
        x_d = np.asarray(result["x_d"][:, run], dtype=float).reshape(-1)
    elif "chi_d_dot" in result:
        y_d_dot = np.asarray(result["chi_d_dot"][:, run, 0], dtype=float)
        rate = y_d_dot / np.tan(chi_d[:, 1])  # ẋ_d = ẏ_d cot Θ_d
        dt = np.diff(result.t)
        x_d = pose[0, 0] + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
    else:
        raise ValueError("an animation needs the recorded series 'x_d' or 'chi_d_dot' for the reference's x")
    return pose, np.column_stack([x_d, chi_d[:, 0], chi_d[:, 1]])


def footprint(x: float, y: float, theta: float, half_axle: float, wheel_radius: float) -> dict[str, np.ndarray]:
    """Corners of the chassis, the two wheels and the heading arrow's (tail, head) at pose (x, y, Θ), in m.

    Returns ``chassis`` (4, 2), ``right`` and ``left`` wheels (4, 2), ``arrow`` (2, 2).
    """
    c, s = np.cos(theta), np.sin(theta)
    forward, left = np.array([c, s]), np.array([-s, c])
    centre = np.array([x, y])
    half_length = 0.5 * CHASSIS_LENGTH * half_axle
    width = 0.8 * half_axle  # chassis half-width, inside the wheels

    def box(mid, half_f, half_l):
        return np.array([mid + a * half_f * forward + b * half_l * left for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))])

    wheel_half_width = max(0.15 * half_axle, wheel_radius * 0.6)
    return {
        "chassis": box(centre, half_length, width),
        "right": box(centre - half_axle * left, wheel_radius, wheel_half_width / 2),
        "left": box(centre + half_axle * left, wheel_radius, wheel_half_width / 2),
        "arrow": np.array([centre, centre + 1.2 * half_length * forward]),
    }


def frame_times(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Indices into ``t`` of the frames: one every ``speed / fps`` seconds of simulated time, the last included."""
    if fps <= 0 or speed <= 0:
        raise ValueError(f"`fps` and `speed` must be > 0, got {fps!r} and {speed!r}")
    wanted = np.arange(t[0], t[-1], speed / fps)
    slack = 1e-9 * max(float(t[-1] - t[0]), 1.0)  # a frame time equal to a sample time up to rounding is that sample
    idx = np.unique(np.clip(np.searchsorted(t, wanted - slack), 0, len(t) - 1))
    return np.append(idx, len(t) - 1) if idx[-1] != len(t) - 1 else idx


def _geometry(result: Result, run: int, robot: Mapping[str, float] | None) -> tuple[float, float]:
    if robot is None:
        runs = result.metadata.get("runs") or [{}]
        robot = (runs[run] if run < len(runs) else runs[0]).get("robot") or {}
    try:
        return float(robot["half_axle"]), float(robot["wheel_radius"])
    except KeyError:
        raise ValueError("the robot's `half_axle` and `wheel_radius` are not in the result's metadata; "
                         "pass robot={'half_axle': ..., 'wheel_radius': ...}") from None


def animate(
    result: Result,
    path: str | Path,
    *,
    run: int = 0,
    fps: float = 10.0,
    speed: float = 1.0,
    dpi: int = 80,
    title: str | None = None,
    robot: Mapping[str, float] | None = None,
) -> Path:
    """Write the animation of run ``run`` to ``path`` (``.gif`` with Pillow, ``.mp4`` with ffmpeg); return it.

    Parameters
    ----------
    result : Result
        Holds ``x`` and ``chi_d`` (and ``x_d`` or ``chi_d_dot``), see :func:`planar_path`.
    path : path
        ``.gif`` (Pillow, which comes with matplotlib; frames blitted on the Agg canvas) or
        ``.mp4`` (matplotlib's FFMpegWriter, needs ``ffmpeg`` on the PATH). Written atomically.
    fps : float
        Frames per second of the file.
    speed : float
        Simulated seconds per second of the file (2: twice as fast as real time).
    dpi : int
        Resolution (the figure is 6.4 × 4.8 in).
    title : str, optional
        Figure title (default: the controller's name).
    robot : mapping, optional
        ``half_axle`` and ``wheel_radius`` in m (default: the run's metadata).
    """
    import tempfile

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib import animation as mpl_animation
    from matplotlib.patches import Polygon

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"the animation's file must end in .gif or .mp4, got {path.name!r}")
    if suffix == ".mp4" and not mpl_animation.FFMpegWriter.isAvailable():
        raise ValueError("writing .mp4 needs ffmpeg on the PATH; write a .gif instead")
    half_axle, wheel_radius = _geometry(result, run, robot)
    pose, ref = planar_path(result, run)
    plane = "pose_d" in result
    t = np.asarray(result.t, dtype=float)
    frames = frame_times(t, fps, speed)

    from matplotlib.colors import to_rgba

    from fosmc.palette import color

    tint = color(result.controller or "proposed")  # the controller's colour in every figure (fosmc.palette)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=dpi, constrained_layout=True)
    ax.plot(ref[:, 0], ref[:, 1], color="0.45", linestyle="--", linewidth=1.2, label="reference path $(x_d, y_d)$", zorder=3)
    trail, = ax.plot([], [], color=tint, linewidth=1.6, label="robot path $(x, y)$", zorder=4)
    ghost = Polygon(np.zeros((4, 2)), closed=True, facecolor="none", edgecolor="0.55", linestyle=":",
                    linewidth=1.0, label="desired pose")
    chassis = Polygon(np.zeros((4, 2)), closed=True, facecolor=to_rgba(tint, 0.18), edgecolor=tint,
                      label="robot (chassis, wheels, heading)")
    wheels = [Polygon(np.zeros((4, 2)), closed=True, facecolor="0.15", edgecolor="0.15") for _ in range(2)]
    for patch in (ghost, chassis, *wheels):
        ax.add_patch(patch)
    arrow, = ax.plot([], [], color=tint, linewidth=2.0, zorder=5)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9,
                    bbox=dict(facecolor="white", alpha=0.8, edgecolor="none"))
    reach = CHASSIS_LENGTH * half_axle + wheel_radius
    xs, ys = np.concatenate([pose[:, 0], ref[:, 0]]), np.concatenate([pose[:, 1], ref[:, 1]])
    ax.set_xlim(xs.min() - reach, xs.max() + reach)
    ax.set_ylim(ys.min() - reach, ys.max() + reach)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8, frameon=False)
    ax.set_title(title or f"{result.controller}: top view, true scale", fontsize=10)

    def draw(k: int):
        i = frames[k]
        shape = footprint(*pose[i], half_axle, wheel_radius)
        chassis.set_xy(shape["chassis"])
        wheels[0].set_xy(shape["right"])
        wheels[1].set_xy(shape["left"])
        arrow.set_data(shape["arrow"][:, 0], shape["arrow"][:, 1])
        ghost.set_xy(footprint(*ref[i], half_axle, wheel_radius)["chassis"])
        trail.set_data(pose[:i + 1, 0], pose[:i + 1, 1])
        if plane:  # a plane path: the position error; on the chart, the error of y it controls
            clock.set_text(f"$t$ = {t[i]:5.2f} s   $\\|p_d - p\\|$ = "
                           f"{np.hypot(ref[i, 0] - pose[i, 0], ref[i, 1] - pose[i, 1]):.3f} m")
        else:
            clock.set_text(f"$t$ = {t[i]:5.2f} s   $|y_d - y|$ = {abs(ref[i, 1] - pose[i, 1]):.3f} m")
        return [chassis, *wheels, arrow, ghost, trail, clock]

    dynamic = [chassis, *wheels, arrow, ghost, trail, clock]
    for artist in dynamic:
        artist.set_animated(True)  # left out of the background, drawn per frame
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        # Blitting: the axes, grid, legend and reference path are drawn once; each frame
        # restores that background and draws only the moving artists (one draw per frame).
        from PIL import Image

        canvas = fig.canvas
        canvas.draw()
        fig.set_layout_engine("none")
        background = canvas.copy_from_bbox(fig.bbox)
        images = []
        for k in range(len(frames)):
            canvas.restore_region(background)
            for artist in draw(k):
                ax.draw_artist(artist)
            width, height = canvas.get_width_height()
            rgba = Image.frombuffer("RGBA", (width, height), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
            images.append(rgba.convert("RGB").convert("P", palette=Image.Palette.ADAPTIVE, colors=64))
        buffer = io.BytesIO()
        images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(round(1000 / fps)), loop=0, optimize=False)
        atomic_write_bytes(path, buffer.getvalue())
    else:
        for artist in dynamic:
            artist.set_animated(False)
        anim = mpl_animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
        with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.stem}.") as tmp:
            scratch = Path(tmp) / path.name
            anim.save(scratch, writer=mpl_animation.FFMpegWriter(fps=fps), dpi=dpi)
            atomic_write_bytes(path, scratch.read_bytes())
    plt.close(fig)
    return path
