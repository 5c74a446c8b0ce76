"""Paths in the plane: (x_d(t), y_d(t)) with exact derivatives, and the pose a robot needs to follow them.

The paper's chart χ = [y, Θ] cannot follow a path along the x-axis (it is singular at
sin Θ = 0). A full-pose tracker (docs/pose.md) follows any time-parameterised plane path
p(t) = (x_d(t), y_d(t)) instead; this module gives such paths with their first three
derivatives exact (closed forms, or the polynomials of a spline), and derives from them what
a differential-drive robot rolling without side slip must do to follow them::

    v_d   = σ ‖ṗ‖                                   (σ = +1 forward, −1 reversing)
    Θ_d   = atan2(ẏ, ẋ) + π [σ = −1]                (continuous in t, not wrapped)
    ω_d   = (ẋ ÿ − ẏ ẍ) / ‖ṗ‖²
    v̇_d   = σ (ẋ ẍ + ẏ ÿ) / ‖ṗ‖
    ω̇_d   = (ẋ y⃛ − ẏ x⃛) / ‖ṗ‖² − 2 (ẋ ÿ − ẏ ẍ)(ẋ ẍ + ẏ ÿ) / ‖ṗ‖⁴

(the heading of the tangent, its rate the curvature times the speed). They need ‖ṗ‖ > 0: a
path that stops has no heading there; :func:`feasibility` refuses it, naming the time.

**Reversing.** A path built with ``reverse=True`` is driven backwards: the robot faces
away from the direction of travel (Θ_d = tangent + π, v_d = −‖ṗ‖). The pose controllers
support it (their kinematic law uses |v_d| where the sign would destabilise, docs/pose.md).
A path whose direction of travel flips (a cusp, where ‖ṗ‖ passes through 0) is refused.

**A continuous heading.** ``atan2`` gives the tangent angle modulo 2π; the heading must not
jump by 2π (the robot's own Θ does not). Each path gives a continuous estimate of its
tangent angle within a fraction of π of the truth — a closed form (circle, line,
sinusoid), or a fine unwrapped table of one period (figure-eight, lemniscate, periodic
spline; the table repeats with the path's whole turns per period) or of its knot span
(spline) — and the exact angle is the estimate plus the wrapped difference
``atan2 − estimate``: exact to rounding, continuous, for any t.

Every path is a local curve placed in the plane by a rotation ψ (``rotation``) about its
local origin and a translation (``origin``): p = origin + R(ψ) p_local for the position,
R(ψ) ṗ_local, … for its derivatives, and the tangent angle ψ + the local one.

Shipped kinds (:data:`PATHS`): ``circle``, ``figure8`` (x = a sin Ωt, y = b sin 2Ωt),
``lemniscate`` (Gerono's, the figure-eight with b = a/2), ``line``, ``sinusoid`` (a sine
weave along a direction) and ``spline`` (a C² cubic spline through timed waypoints, from a
list or a CSV file, :func:`read_waypoints`).

References
----------
.. [1] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method
   for an autonomous mobile robot", Proc. IEEE ICRA 1990, 384–389 (v_r, ω_r of a reference
   posture).
.. [2] R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping
   kinematics into dynamics", J. Robotic Systems 14(3):149–163, 1997, §2 (the robot).
.. [3] C. de Boor, *A Practical Guide to Splines*, revised ed., Springer, 2001, ch. IV.
.. [4] A. De Luca, G. Oriolo, C. Samson, "Feedback control of a nonholonomic car-like
   robot", in *Robot Motion Planning and Control*, Springer 1998, §3 (flat outputs: the
   heading and velocities from ṗ, p̈).
"""

from __future__ import annotations

import csv
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, NamedTuple

import numpy as np

__all__ = [
    "PathSample",
    "PlanePath",
    "Circle",
    "FigureEight",
    "Lemniscate",
    "Line",
    "Sinusoid",
    "SplinePath",
    "PATHS",
    "PLANE_SPLINE_BOUNDARIES",
    "read_waypoints",
    "DriveLimits",
    "Feasibility",
    "InfeasiblePathError",
    "feasibility",
    "check_feasible",
]

_TWO_PI = 2.0 * math.pi
#: Largest step of a heading table, in rad of tangent turn between neighbouring entries.
_TABLE_TURN = 0.02
#: Fewest and most entries of a heading table.
_TABLE_MIN, _TABLE_MAX = 4097, 4_000_001


class PathSample(NamedTuple):
    """A plane path and the robot motion it asks for, on a time grid.

    Attributes
    ----------
    p : (n_t, 4, 2) array
        p, ṗ, p̈, p⃛ (rows) of the position [x_d, y_d] (columns), in m, m/s, m/s², m/s³.
    theta : (n_t,) array
        Θ_d in rad, continuous in t (never wrapped).
    v, omega : (n_t,) arrays
        v_d (m/s, negative when reversing) and ω_d (rad/s).
    v_dot, omega_dot : (n_t,) arrays
        v̇_d (m/s²) and ω̇_d (rad/s²).
    """

    p: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    v_dot: np.ndarray
    omega_dot: np.ndarray


def _number(name: str, value, *, positive: bool = False) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be a real number, got {value!r}") from None
    if not math.isfinite(out) or (positive and not out > 0):
        raise ValueError(f"`{name}` must be {'> 0' if positive else 'finite'}, got {value!r}")
    return out


def _pair(name: str, value) -> tuple[float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be a finite pair [x, y] in m, got {value!r}")
    return float(arr[0]), float(arr[1])


def _times(t) -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"`t` must be a 1-D array of times, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("`t` must be finite, got a non-finite entry")
    return arr


def _wrap(angle: np.ndarray) -> np.ndarray:
    """angle − 2π round(angle / 2π): the representative in [−π, π]."""
    return angle - _TWO_PI * np.round(angle / _TWO_PI)


class PlanePath(ABC):
    """A time-parameterised plane path p(t) = (x_d(t), y_d(t)) (see the module docstring).

    A subclass implements :meth:`_local` (the local curve and its first three derivatives)
    and says how its tangent angle continues: :meth:`_local_tangent` (a closed form, within
    a fraction of π of the true angle), or :attr:`_period` (the tangent direction repeats
    with that period; a table of one period is unwrapped once), or neither (a table over
    :meth:`_span`, held constant outside it).

    Parameters
    ----------
    origin : pair
        Where the local origin goes, m.
    rotation : float
        Rotation ψ of the local curve about its origin, rad.
    reverse : bool
        Drive the path backwards (the robot faces away from the direction of travel).
    """

    #: Registry name of the path kind (:data:`PATHS`).
    kind: ClassVar[str] = ""
    #: Period of the tangent direction in s (None: not periodic), and where a period starts.
    _period: float | None = None
    _period_start: float = 0.0

    def __init__(self, *, origin=(0.0, 0.0), rotation: float = 0.0, reverse: bool = False) -> None:
        self.origin = _pair("origin", origin)
        self.rotation = _number("rotation", rotation)
        if not isinstance(reverse, (bool, np.bool_)):
            raise ValueError(f"`reverse` must be true or false, got {reverse!r}")
        self.reverse = bool(reverse)
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        self._R = np.array([[c, -s], [s, c]])
        self._table = None  # (grid, unwrapped local tangent, turns per period), built on first use

    # ------------------------------------------------------------------ what a subclass gives
    @abstractmethod
    def _local(self, t: np.ndarray) -> np.ndarray:
        """p, ṗ, p̈, p⃛ of the local curve on the grid t: (n_t, 4, 2)."""

    def _local_tangent(self, t: np.ndarray) -> np.ndarray | None:
        """A continuous estimate of the local tangent angle, or None (then a table is used)."""
        return None

    def _span(self) -> tuple[float, float]:
        """The interval a heading table covers for a path that is not periodic."""
        raise NotImplementedError(f"{type(self).__name__} gives neither a tangent estimate, a period nor a span")

    # ------------------------------------------------------------------ the path
    def positions(self, t) -> np.ndarray:
        """p, ṗ, p̈, p⃛ in the plane on the grid t: (n_t, 4, 2) (rows: derivative order; columns x, y)."""
        t = _times(t)
        local = self._local(t)
        out = np.einsum("ij,tkj->tki", self._R, local)
        out[:, 0, 0] += self.origin[0]
        out[:, 0, 1] += self.origin[1]
        return out

    def sample_grid(self, t) -> PathSample:
        """The path and the robot motion it asks for on the time grid t (see :class:`PathSample`).

        Where the path stops (‖ṗ‖ = 0) the heading and the rates are undefined: NaN there
        (:func:`feasibility` names such a time)."""
        t = _times(t)
        p = self.positions(t)
        xd, yd = p[:, 1, 0], p[:, 1, 1]
        xdd, ydd = p[:, 2, 0], p[:, 2, 1]
        xddd, yddd = p[:, 3, 0], p[:, 3, 1]
        speed2 = xd * xd + yd * yd
        cross = xd * ydd - yd * xdd  # ẋ ÿ − ẏ ẍ
        dot = xd * xdd + yd * ydd  # ẋ ẍ + ẏ ÿ
        sigma = -1.0 if self.reverse else 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.sqrt(speed2)
            omega = cross / speed2
            v_dot = sigma * dot / speed
            omega_dot = (xd * yddd - yd * xddd) / speed2 - 2.0 * cross * dot / (speed2 * speed2)
        stopped = speed2 == 0.0
        theta = self._tangent(t, xd, yd) + (math.pi if self.reverse else 0.0)
        for arr in (theta, omega, v_dot, omega_dot):
            arr[stopped] = np.nan
        return PathSample(p, theta, sigma * speed, omega, v_dot, omega_dot)

    def sample(self, t: float) -> PathSample:
        """The path at one time (arrays with n_t = 1)."""
        return self.sample_grid(np.array([float(t)]))

    # ------------------------------------------------------------------ the continuous tangent angle
    def _tangent(self, t: np.ndarray, xd: np.ndarray, yd: np.ndarray) -> np.ndarray:
        """The tangent angle atan2(ẏ, ẋ), continued continuously: the estimate + the wrapped rest."""
        local = self._local_tangent(t)
        estimate = (self._tabulated(t) if local is None else local) + self.rotation
        return estimate + _wrap(np.arctan2(yd, xd) - estimate)

    def _tabulated(self, t: np.ndarray) -> np.ndarray:
        """The local tangent angle interpolated from a fine unwrapped table."""
        grid, angle, turns = self._heading_table()
        if self._period is None:
            return np.interp(t, grid, angle)  # held outside the span
        a, span = float(grid[0]), self._period
        k = np.floor((t - a) / span)
        return np.interp(t - k * span, grid, angle) + _TWO_PI * turns * k

    def _heading_table(self):
        """(grid, unwrapped local tangent angle, whole turns per period) over one period or the span."""
        if self._table is None:
            a, b = (self._period_start, self._period_start + self._period) if self._period is not None else self._span()
            n = _TABLE_MIN
            for _ in range(3):  # refine until the tangent turns at most _TABLE_TURN between entries
                grid = np.linspace(a, b, n)
                local = self._local(grid)
                xd, yd = local[:, 1, 0], local[:, 1, 1]
                speed2 = xd * xd + yd * yd
                cross = np.abs(xd * local[:, 2, 1] - yd * local[:, 2, 0])
                rate = np.divide(cross, speed2, out=np.zeros_like(cross), where=speed2 > 0)
                need = math.ceil(float(np.max(rate)) * (b - a) / _TABLE_TURN) + 1
                if need <= n or n >= _TABLE_MAX:
                    break
                n = min(need, _TABLE_MAX)
            angle = np.unwrap(np.arctan2(yd, xd))
            turns = int(round((angle[-1] - angle[0]) / _TWO_PI)) if self._period is not None else 0
            self._table = (grid, angle, turns)
        return self._table

    # ------------------------------------------------------------------ helpers for the driver
    def time_scale(self) -> float:
        """The shortest time over which the path changes appreciably, s (inf if none)."""
        return math.inf if self._period is None else self._period

    def memoised(self, key, compute):
        """``compute()``, remembered under ``key`` (the last four results): what a loop tabulates
        over a whole horizon, shared by the runs and controllers of a study. A path's
        parameters are fixed once built, so its results are too."""
        memo = self.__dict__.setdefault("_memo", {})
        if key not in memo:
            if len(memo) >= 4:
                memo.pop(next(iter(memo)))
            memo[key] = compute()
        return memo[key]

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_table"] = None  # caches, rebuilt where they are needed
        state.pop("_memo", None)
        return state

    def _placement_repr(self) -> str:
        return f"origin={list(self.origin)!r}, rotation={self.rotation!r}, reverse={self.reverse!r}"


# ---------------------------------------------------------------------------- closed-form paths
class Circle(PlanePath):
    """A circle of radius ρ at constant speed: p_local = ρ [cos σΩt, sin σΩt], Ω = speed/ρ.

    ``origin`` is the centre, ``rotation`` the angle of the start point seen from it,
    ``clockwise`` the sense (σ = −1). v_d = ±speed, ω_d = σΩ, Θ_d = ψ + σΩt + σπ/2 exactly.

    Parameters
    ----------
    radius : float
        ρ in m, > 0.
    speed : float
        ‖ṗ‖ in m/s, > 0.
    clockwise : bool
        Turn clockwise (σ = −1) instead of counter-clockwise.
    """

    kind = "circle"

    def __init__(self, radius: float = 1.0, speed: float = 0.5, *, clockwise: bool = False, **placement) -> None:
        super().__init__(**placement)
        self.radius = _number("radius", radius, positive=True)
        self.speed = _number("speed", speed, positive=True)
        self.clockwise = bool(clockwise)
        self._sigma = -1.0 if self.clockwise else 1.0
        self._rate = self.speed / self.radius  # Ω
        self._period = _TWO_PI / self._rate

    def _local(self, t):
        w, s, rho = self._rate, self._sigma, self.radius
        phi = s * w * t
        c, sn = np.cos(phi), np.sin(phi)
        out = np.empty((t.shape[0], 4, 2))
        out[:, 0, 0], out[:, 0, 1] = rho * c, rho * sn
        out[:, 1, 0], out[:, 1, 1] = -rho * s * w * sn, rho * s * w * c
        out[:, 2, 0], out[:, 2, 1] = -rho * w * w * c, -rho * w * w * sn
        out[:, 3, 0], out[:, 3, 1] = rho * s * w**3 * sn, -rho * s * w**3 * c
        return out

    def _local_tangent(self, t):
        return self._sigma * (self._rate * t + 0.5 * math.pi)

    def __repr__(self) -> str:
        return (f"Circle(radius={self.radius!r}, speed={self.speed!r}, clockwise={self.clockwise!r}, "
                f"{self._placement_repr()})")


class FigureEight(PlanePath):
    """A figure-eight, the 1:2 Lissajous curve p_local = [a sin Ωt, b sin 2Ωt], Ω = 2π/T.

    It crosses itself at the origin (heading ±atan(2b/a)), turning one way in the right lobe
    and the other in the left, so its heading is periodic with no net turn.
    ``Lemniscate`` is Gerono's lemniscate, the case b = a/2.

    Parameters
    ----------
    half_width : float
        a in m, > 0: x_d spans [−a, a].
    half_height : float
        b in m, > 0: y_d spans [−b, b].
    period : float
        T in s, > 0: one full eight.
    """

    kind = "figure8"

    def __init__(self, half_width: float = 1.5, half_height: float = 1.0, period: float = 30.0, **placement) -> None:
        super().__init__(**placement)
        self.half_width = _number("half_width", half_width, positive=True)
        self.half_height = _number("half_height", half_height, positive=True)
        self.period = _number("period", period, positive=True)
        self._period = self.period
        self._rate = _TWO_PI / self.period

    def _local(self, t):
        a, b, w = self.half_width, self.half_height, self._rate
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2.0 * w * t), np.cos(2.0 * w * t)
        out = np.empty((t.shape[0], 4, 2))
        out[:, 0, 0], out[:, 0, 1] = a * s1, b * s2
        out[:, 1, 0], out[:, 1, 1] = a * w * c1, 2.0 * b * w * c2
        out[:, 2, 0], out[:, 2, 1] = -a * w * w * s1, -4.0 * b * w * w * s2
        out[:, 3, 0], out[:, 3, 1] = -a * w**3 * c1, -8.0 * b * w**3 * c2
        return out

    def __repr__(self) -> str:
        return (f"FigureEight(half_width={self.half_width!r}, half_height={self.half_height!r}, "
                f"period={self.period!r}, {self._placement_repr()})")


class Lemniscate(FigureEight):
    """Gerono's lemniscate p_local = [a sin Ωt, a sin Ωt cos Ωt] = [a sin Ωt, (a/2) sin 2Ωt].

    Parameters
    ----------
    half_width : float
        a in m, > 0.
    period : float
        T in s, > 0.
    """

    kind = "lemniscate"

    def __init__(self, half_width: float = 1.5, period: float = 30.0, **placement) -> None:
        super().__init__(half_width, 0.5 * _number("half_width", half_width, positive=True), period, **placement)

    def __repr__(self) -> str:
        return f"Lemniscate(half_width={self.half_width!r}, period={self.period!r}, {self._placement_repr()})"


class Line(PlanePath):
    """A straight line at constant speed from ``origin`` along the direction ``rotation``.

    Parameters
    ----------
    speed : float
        m/s, > 0 (``reverse=True`` backs along it).
    """

    kind = "line"

    def __init__(self, speed: float = 0.5, **placement) -> None:
        super().__init__(**placement)
        self.speed = _number("speed", speed, positive=True)

    def _local(self, t):
        out = np.zeros((t.shape[0], 4, 2))
        out[:, 0, 0] = self.speed * t
        out[:, 1, 0] = self.speed
        return out

    def _local_tangent(self, t):
        return np.zeros_like(t)

    def __repr__(self) -> str:
        return f"Line(speed={self.speed!r}, {self._placement_repr()})"


class Sinusoid(PlanePath):
    """A sine weave along the direction ``rotation``: p_local = [u t, A sin(2π u t/λ + φ)].

    The tangent never turns back (its local angle stays within ±π/2), so the local angle 0
    is its estimate.

    Parameters
    ----------
    speed : float
        u, the speed along the direction, m/s, > 0.
    amplitude : float
        A in m (0 is a line).
    wavelength : float
        λ in m, > 0.
    phase : float
        φ in rad.
    """

    kind = "sinusoid"

    def __init__(self, speed: float = 0.5, amplitude: float = 0.5, wavelength: float = 4.0, phase: float = 0.0,
                 **placement) -> None:
        super().__init__(**placement)
        self.speed = _number("speed", speed, positive=True)
        self.amplitude = _number("amplitude", amplitude)
        self.wavelength = _number("wavelength", wavelength, positive=True)
        self.phase = _number("phase", phase)
        self._rate = _TWO_PI * self.speed / self.wavelength  # k u
        self._period = self.wavelength / self.speed

    def _local(self, t):
        A, k, u = self.amplitude, self._rate, self.speed
        arg = k * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        out = np.zeros((t.shape[0], 4, 2))
        out[:, 0, 0], out[:, 1, 0] = u * t, u
        out[:, 0, 1], out[:, 1, 1] = A * s, A * k * c
        out[:, 2, 1], out[:, 3, 1] = -A * k * k * s, -A * k**3 * c
        return out

    def _local_tangent(self, t):
        return np.zeros_like(t)

    def __repr__(self) -> str:
        return (f"Sinusoid(speed={self.speed!r}, amplitude={self.amplitude!r}, wavelength={self.wavelength!r}, "
                f"phase={self.phase!r}, {self._placement_repr()})")


# ---------------------------------------------------------------------------- splines
#: End conditions of :class:`SplinePath` (scipy.interpolate.CubicSpline's names).
PLANE_SPLINE_BOUNDARIES = ("natural", "not-a-knot", "periodic")


class SplinePath(PlanePath):
    """A C² cubic spline through timed waypoints (t_k, x_k, y_k), each coordinate on its own.

    A cubic on each interval with value, ṗ and p̈ continuous at the interior waypoints, so
    ω_d is continuous and ω̇_d bounded (p⃛ steps at the waypoints). Before the first and
    after the last waypoint the end cubics continue; a scenario's horizon must lie within
    [t_0, t_K] (:func:`feasibility` checks the speed everywhere on it).

    Parameters
    ----------
    times : 1-D array, K >= 2 (>= 3 for "periodic")
        t_k in s, strictly increasing.
    x, y : 1-D arrays, length K
        Waypoints in m.
    boundary : {"natural", "not-a-knot", "periodic"}
        End conditions: ``"natural"`` (p̈ = 0 at both ends, the default), ``"not-a-knot"``
        (p⃛ continuous at the second and second-to-last waypoints), ``"periodic"`` (a closed
        loop: the last waypoint must equal the first; the path then repeats with period
        t_K − t_0). A start or end at rest ("clamped") is not offered: a path that stops
        has no heading.

    Notes
    -----
    Coefficients from :class:`scipy.interpolate.CubicSpline` once; evaluation by Horner's
    rule on the interval :func:`numpy.searchsorted` finds: p = ((c₀s + c₁)s + c₂)s + c₃,
    ṗ = (3c₀s + 2c₁)s + c₂, p̈ = 6c₀s + 2c₁, p⃛ = 6c₀ with s = t − t_k.

    References
    ----------
    .. [3] de Boor 2001, ch. IV.
    """

    kind = "spline"

    def __init__(self, times, x, y, *, boundary: str = "natural", **placement) -> None:
        from scipy.interpolate import CubicSpline

        super().__init__(**placement)
        t = np.asarray(times, dtype=float)
        xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        for name, arr in (("times", t), ("x", xs), ("y", ys)):
            if arr.ndim != 1:
                raise ValueError(f"`{name}` must be a 1-D list of waypoint values, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"`{name}` must be finite, got {arr.tolist()!r}")
        if boundary not in PLANE_SPLINE_BOUNDARIES:
            raise ValueError(f"`boundary` must be one of {', '.join(map(repr, PLANE_SPLINE_BOUNDARIES))}, "
                             f"got {boundary!r}")
        least = 3 if boundary == "periodic" else 2
        if t.size < least:
            raise ValueError(f"`times` must hold at least {least} waypoints for boundary {boundary!r}, got {t.size}")
        for name, arr in (("x", xs), ("y", ys)):
            if arr.shape != t.shape:
                raise ValueError(f"`{name}` must have one entry per waypoint time ({t.size}), got {arr.size}")
        steps = np.diff(t)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise ValueError(f"`times` must be strictly increasing, got times[{k}] = {t[k]!r} then "
                             f"times[{k + 1}] = {t[k + 1]!r}")
        if boundary == "periodic" and (xs[0] != xs[-1] or ys[0] != ys[-1]):
            raise ValueError(f"a periodic spline must end where it starts: (x, y) = ({xs[0]!r}, {ys[0]!r}) first, "
                             f"({xs[-1]!r}, {ys[-1]!r}) last")
        self.times, self.x, self.y, self.boundary = t, xs, ys, boundary
        for arr in (self.times, self.x, self.y):
            arr.setflags(write=False)
        spline = CubicSpline(t, np.stack([xs, ys], axis=1), bc_type=boundary, axis=0)
        c = spline.c  # (4, K − 1, 2), highest power first; scipy lowers the degree for tiny K
        if c.shape[0] < 4:
            c = np.concatenate([np.zeros((4 - c.shape[0],) + c.shape[1:]), c], axis=0)
        self._c = np.ascontiguousarray(c)
        self._knots = np.ascontiguousarray(spline.x)
        if boundary == "periodic":
            self._period, self._period_start = float(t[-1] - t[0]), float(t[0])

    def _local(self, t):
        span = self._knots[-1] - self._knots[0]
        if self._period is not None:  # a closed loop repeats
            t = self._knots[0] + np.mod(t - self._knots[0], span)
        k = np.clip(np.searchsorted(self._knots, t, side="right") - 1, 0, self._knots.size - 2)
        s = (t - self._knots[k])[:, None]
        c0, c1, c2, c3 = (self._c[j, k] for j in range(4))
        out = np.empty((t.shape[0], 4, 2))
        out[:, 0] = ((c0 * s + c1) * s + c2) * s + c3
        out[:, 1] = (3.0 * c0 * s + 2.0 * c1) * s + c2
        out[:, 2] = 6.0 * c0 * s + 2.0 * c1
        out[:, 3] = 6.0 * c0
        return out

    def _span(self):
        return float(self._knots[0]), float(self._knots[-1])

    def time_scale(self) -> float:
        return float(np.min(np.diff(self._knots)))

    def __repr__(self) -> str:
        return (f"SplinePath(times={self.times.tolist()!r}, x={self.x.tolist()!r}, y={self.y.tolist()!r}, "
                f"boundary={self.boundary!r}, {self._placement_repr()})")


def read_waypoints(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Timed waypoints (t, x, y) from a CSV file, for :class:`SplinePath`.

    The file has a header naming the columns ``t``, ``x`` and ``y`` (any order, other columns
    ignored; ``t`` may be written ``time``), then one waypoint per line, times in s and
    positions in m. Blank lines and lines starting with ``#`` are skipped.

    Raises
    ------
    ValueError
        Naming the file, the line and the column: a missing column, a value that is not a
        finite number, fewer than two waypoints.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ValueError(f"cannot read the waypoint file {str(path)!r}: {exc.strerror or exc}") from None
    rows = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: no header line: expected the columns t, x, y")
    header_line, header = rows[0]
    names = [name.strip().lower() for name in next(csv.reader([header]))]
    names = ["t" if name == "time" else name for name in names]
    missing = [c for c in ("t", "x", "y") if c not in names]
    if missing:
        raise ValueError(f"{path}, line {header_line}: the header must name the columns t, x, y; missing "
                         f"{', '.join(missing)} (got {', '.join(names) or 'nothing'})")
    where = {c: names.index(c) for c in ("t", "x", "y")}
    values = {c: [] for c in where}
    for n, line in rows[1:]:
        cells = next(csv.reader([line]))
        for c, j in where.items():
            if j >= len(cells):
                raise ValueError(f"{path}, line {n}: no value in column {c!r} (column {j + 1})")
            try:
                value = float(cells[j])
            except ValueError:
                raise ValueError(f"{path}, line {n}: column {c!r} must be a number, got {cells[j].strip()!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"{path}, line {n}: column {c!r} must be finite, got {cells[j].strip()!r}")
            values[c].append(value)
    if len(values["t"]) < 2:
        raise ValueError(f"{path}: at least two waypoints are needed, got {len(values['t'])}")
    return np.array(values["t"]), np.array(values["x"]), np.array(values["y"])


#: Path classes by kind name.
PATHS: dict[str, type[PlanePath]] = {cls.kind: cls for cls in (Circle, FigureEight, Lemniscate, Line, Sinusoid,
                                                                SplinePath)}


# ---------------------------------------------------------------------------- feasibility
@dataclass(frozen=True)
class DriveLimits:
    """What the robot and its floor allow, for :func:`feasibility`; None leaves a quantity unchecked.

    Attributes
    ----------
    max_speed : float, optional
        Largest |v_d|, m/s.
    max_yaw_rate : float, optional
        Largest |ω_d|, rad/s.
    max_acceleration : float, optional
        Largest |v̇_d|, m/s².
    max_yaw_acceleration : float, optional
        Largest |ω̇_d|, rad/s².
    max_wheel_speed : float, optional
        Largest wheel speed |v_d ± R ω_d| / r_w, rad/s (the gear motor's no-load speed).
    torque_limit : float, optional
        The wheel-torque limit, N·m: the torque the path needs (below) must stay within it.
    torque_margin : float
        The share of ``torque_limit`` kept free for feedback, in [0, 1) (0: the path may use it all).
    grip : float, optional
        The tyre–floor friction coefficient μ: each wheel's force stays within μ N_w.
    caster_share : float
        Share of the weight the casters carry, in [0, 1): each drive wheel carries
        N_w = (1 − caster_share) m g / 2.
    min_speed : float
        Smallest ‖ṗ‖, m/s, > 0: below it the heading is ill defined (the path stops or turns back).
    allow_reverse : bool
        Whether v_d < 0 is allowed.
    """

    max_speed: float | None = None
    max_yaw_rate: float | None = None
    max_acceleration: float | None = None
    max_yaw_acceleration: float | None = None
    max_wheel_speed: float | None = None
    torque_limit: float | None = None
    torque_margin: float = 0.0
    grip: float | None = None
    caster_share: float = 0.0
    min_speed: float = 1e-3
    allow_reverse: bool = True

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_yaw_rate", "max_acceleration", "max_yaw_acceleration", "max_wheel_speed",
                     "torque_limit", "grip"):
            value = getattr(self, name)
            if value is not None:
                _number(name, value, positive=True)
        if not 0.0 <= self.torque_margin < 1.0:
            raise ValueError(f"`torque_margin` must lie in [0, 1), got {self.torque_margin!r}")
        if not 0.0 <= self.caster_share < 1.0:
            raise ValueError(f"`caster_share` must lie in [0, 1), got {self.caster_share!r}")
        _number("min_speed", self.min_speed, positive=True)


#: Standard gravity, m/s² (the normal load of the wheels).
GRAVITY = 9.81


class InfeasiblePathError(ValueError):
    """A path the robot cannot follow: the message names the first time and the quantity."""


@dataclass(frozen=True)
class Feasibility:
    """What a path asks of the robot, on a time grid (:func:`feasibility`).

    Attributes
    ----------
    t : (n_t,) array
        The grid, s.
    speed, yaw_rate, acceleration, yaw_acceleration : (n_t,) arrays
        |v_d|, |ω_d|, |v̇_d|, |ω̇_d|.
    wheel_speed : (n_t, 2) array
        Right and left wheel speeds (v_d ± R ω_d)/r_w, rad/s.
    torque : (n_t, 2) array
        The wheel torques the path needs on the robot given (its friction included), N·m:
        τ = (r_w/2)[F + M/R, F − M/R], F = m v̇_d − m d ω_d² + f_v(v_d), M = I ω̇_d + m d ω_d v_d + f_ω(ω_d).
    grip_used : (n_t, 2) array or None
        Per wheel √((τ/r_w)² + (m v_d ω_d / 2)²) / (μ N_w): the share of the friction circle
        the path needs (longitudinal traction and half the centripetal force), None without μ.
    violations : tuple of str
        One line per violated limit, each naming the first time; empty when feasible.
    """

    t: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    acceleration: np.ndarray
    yaw_acceleration: np.ndarray
    wheel_speed: np.ndarray
    torque: np.ndarray
    grip_used: np.ndarray | None
    violations: tuple[str, ...]

    @property
    def feasible(self) -> bool:
        return not self.violations

    def peaks(self) -> dict[str, float]:
        """The largest value of each quantity over the grid."""
        out = {"speed": self.speed, "yaw_rate": self.yaw_rate, "acceleration": self.acceleration,
               "yaw_acceleration": self.yaw_acceleration, "wheel_speed": np.abs(self.wheel_speed),
               "torque": np.abs(self.torque)}
        if self.grip_used is not None:
            out["grip_used"] = self.grip_used
        return {k: float(np.nanmax(v)) for k, v in out.items()}


def _scalar_robot(robot, name: str) -> float:
    value = np.asarray(getattr(robot, name), dtype=float)
    if value.ndim and np.unique(value).size > 1:
        return float(np.max(value))  # a batch: the largest value (the most demanding mass, inertia)
    return float(value.reshape(-1)[0])


def feasibility(path: PlanePath, t_final: float, robot, limits: DriveLimits | None = None, *, h: float = 1e-3,
                names: dict[str, str] | None = None) -> Feasibility:
    """What ``path`` asks of ``robot`` on the grid t_n = n h over [0, t_final], and which limits it breaks.

    Parameters
    ----------
    path : PlanePath
    t_final : float
        Horizon, s.
    robot : fosmc.robot.RobotParams
        The robot (its friction, if any, adds to the torque needed).
    limits : DriveLimits, optional
        What to check (default: only that the path never stops).
    h : float
        Grid step, s (the control period: the controller sees the path there).
    names : dict, optional
        How to name each limit in the messages (e.g. ``{"torque_limit": "actuator.torque_limit"}``).

    Returns
    -------
    Feasibility
    """
    limits = DriveLimits() if limits is None else limits
    t_final = _number("t_final", t_final)
    h = _number("h", h, positive=True)
    if t_final < 0:
        raise ValueError(f"`t_final` must be >= 0, got {t_final!r}")
    n = int(math.floor(t_final / h + 1e-9)) + 1
    t = np.arange(n) * h
    s = path.sample_grid(t)
    speed = np.sqrt(s.p[:, 1, 0] ** 2 + s.p[:, 1, 1] ** 2)
    m, inertia = _scalar_robot(robot, "mass"), _scalar_robot(robot, "inertia")
    rw, R = _scalar_robot(robot, "wheel_radius"), _scalar_robot(robot, "half_axle")
    d = _scalar_robot(robot, "com_offset")
    eps = float(robot.coulomb_smoothing)
    v, w = s.v, s.omega
    with np.errstate(invalid="ignore"):
        f_v = _scalar_robot(robot, "viscous_v") * v + _scalar_robot(robot, "coulomb_v") * np.tanh(v / eps)
        f_w = _scalar_robot(robot, "viscous_omega") * w + _scalar_robot(robot, "coulomb_omega") * np.tanh(w / eps)
        force = m * s.v_dot - m * d * w * w + f_v
        moment = inertia * s.omega_dot + m * d * w * v + f_w
    torque = 0.5 * rw * np.stack([force + moment / R, force - moment / R], axis=1)
    wheel_speed = np.stack([(v + R * w) / rw, (v - R * w) / rw], axis=1)
    grip_used = None
    if limits.grip is not None:
        normal = (1.0 - limits.caster_share) * m * GRAVITY / 2.0
        lateral = 0.5 * m * v * w
        grip_used = np.sqrt((torque / rw) ** 2 + lateral[:, None] ** 2) / (limits.grip * normal)

    label = dict(names or {})
    violations: list[tuple[float, str]] = []

    def first(mask: np.ndarray, text) -> None:
        bad = np.flatnonzero(mask if mask.ndim == 1 else mask.any(axis=1))
        if bad.size:
            i = int(bad[0])
            violations.append((float(t[i]), f"at t = {t[i]:.3f} s {text(i)}"))

    def limit_name(field: str) -> str:
        return label.get(field, field)

    first(~(speed >= limits.min_speed),
          lambda i: f"the path (nearly) stops: ‖ṗ‖ = {speed[i]:.3g} m/s < {limits.min_speed:g} m/s "
                    f"(`{limit_name('min_speed')}`), where its heading is undefined; a path may not stop or turn "
                    "back (split a manoeuvre with a cusp into forward and reversing paths)")
    if not limits.allow_reverse:
        first(v < 0, lambda i: f"the path is driven backwards (v_d = {v[i]:.3g} m/s) and reversing is not allowed "
                               f"(`{limit_name('allow_reverse')}`)")
    checks = (("max_speed", np.abs(v), "|v_d|", "m/s"), ("max_yaw_rate", np.abs(w), "|ω_d|", "rad/s"),
              ("max_acceleration", np.abs(s.v_dot), "|v̇_d|", "m/s²"),
              ("max_yaw_acceleration", np.abs(s.omega_dot), "|ω̇_d|", "rad/s²"),
              ("max_wheel_speed", np.abs(wheel_speed), "the wheel speed", "rad/s"))
    for field, values, what, unit in checks:
        bound = getattr(limits, field)
        if bound is not None:
            first(~(values <= bound), lambda i, values=values, what=what, unit=unit, bound=bound, field=field:
                  f"{what} = {np.max(values[i]):.4g} {unit} exceeds {bound:g} {unit} (`{limit_name(field)}`)")
    if limits.torque_limit is not None:
        usable = limits.torque_limit * (1.0 - limits.torque_margin)
        first(~(np.abs(torque) <= usable),
              lambda i: f"the wheel torque the path needs, {np.max(np.abs(torque[i])):.4g} N·m, exceeds "
                        + (f"{usable:.4g} N·m ({1 - limits.torque_margin:.0%} of `{limit_name('torque_limit')}` = "
                           f"{limits.torque_limit:g} N·m)" if limits.torque_margin else
                           f"`{limit_name('torque_limit')}` = {limits.torque_limit:g} N·m"))
    if grip_used is not None:
        first(~(grip_used <= 1.0),
              lambda i: f"a wheel needs {np.max(grip_used[i]):.3g} × the friction μ N_w the floor gives "
                        f"(`{limit_name('grip')}` μ = {limits.grip:g}): it would slip")
    violations.sort(key=lambda item: item[0])  # stable: at one time, in the order checked
    return Feasibility(t, speed, np.abs(w), np.abs(s.v_dot), np.abs(s.omega_dot), wheel_speed, torque, grip_used,
                       tuple(text for _, text in violations))


def check_feasible(path: PlanePath, t_final: float, robot, limits: DriveLimits | None = None, *, h: float = 1e-3,
                   names: dict[str, str] | None = None) -> Feasibility:
    """:func:`feasibility`, raising :class:`InfeasiblePathError` with the first violation (and the others)."""
    report = feasibility(path, t_final, robot, limits, h=h, names=names)
    if report.violations:
        head, *rest = report.violations
        more = "" if not rest else "; also " + "; ".join(rest)
        raise InfeasiblePathError(f"the {path.kind or type(path).__name__} path is infeasible for this robot: {head}{more}")
    return report
