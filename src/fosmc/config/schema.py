"""The scenario schema: every table of a scenario file, validated by pydantic, immutable once built.

The tables (``[time]``, ``[robot]``, ``[mismatch]``, ``[friction]``, ``[reference]``,
``[initial]``, ``[disturbance]``, ``[sensor]``, ``[actuator]``, ``[stop]``, ``[plant]``,
``[uncertainty]``) and :class:`Scenario`, which also carries the gain sections the registered
controllers declare (:func:`gain_sections`). Value rules come from :mod:`fosmc.config.rules`,
error text from :mod:`fosmc.config.errors`.
"""

from __future__ import annotations

import difflib
import functools
import math
import types
import typing
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import BaseModel, BeforeValidator, Field, PrivateAttr, Strict, ValidationError, model_validator

from fosmc import registry
from fosmc.config.errors import error_details, raise_readable
from fosmc.config.paths import apply_overrides
from fosmc.config.rules import (MAX_ENGINE_SUBSTEPS, MAX_NAME, MAX_SEED, MAX_STEPS, MAX_TEXT, STRUCTURAL, Finite,
                                FinitePair, FiniteTriple, Integer, NonNegative, NonNegativePair,
                                NonNegativeTriple, Number, Positive, PositivePair, RelativeError, ScenarioError,
                                Settings, is_finite, physical, rule)
from fosmc.config.toml_writer import to_toml

__all__ = [
    "ActuatorSettings",
    "CirclePath",
    "DecayingTerm",
    "Distribution",
    "DisturbanceSettings",
    "DisturbanceTerm",
    "FigureEightPath",
    "Flag",
    "FrictionSettings",
    "HarmonicsSettings",
    "InitialSettings",
    "LemniscatePath",
    "LinePath",
    "MismatchSettings",
    "NoiseTerm",
    "PathLimitSettings",
    "PathSettings",
    "PlantSettings",
    "ReferenceSettings",
    "RobotSettings",
    "Scenario",
    "SensorSettings",
    "SinusoidPath",
    "SinusoidTerm",
    "SplinePath",
    "StepTerm",
    "StopSettings",
    "TimeSettings",
    "UncertainValue",
    "UncertaintySettings",
    "WaypointSettings",
    "gain_sections",
    "plausible_fields",
    "plausible_paths",
    "structural_fields",
    "structural_paths",
]


_MISMATCH_WHY = "true = nominal × (1 + δ): a tenth of the nominal to eleven times it; beyond, the model is another robot"
_FORCE_WHY = "1e5 N is twice the weight of a 5 t cart"
_FREQUENCY_WHY = "10 kHz, ten times the shipped 1 kHz control rate"


class TimeSettings(Settings):
    """The time grid and the plant integrator."""

    step: Annotated[Number, rule(lambda v: 0 < v <= 0.1, "must lie in (0, 0.1] s")] = Field(
        1e-3, description="control period h in s; the Grünwald–Letnikov derivative needs this uniform grid"
    )
    final: Positive = Field(20.0, description="final time in s")
    integrator: Literal["rk4", "rk45"] = Field("rk4", description="fixed-step RK4, or scipy's RK45 (the paper's ODE45)")
    substeps: Annotated[Integer, Field(ge=1, le=1000)] = Field(1, description="RK4 steps per control period")
    rtol: Annotated[Number, rule(lambda v: 0 < v < 1, "must lie in (0, 1)")] = Field(1e-9, description="RK45 relative tolerance")
    atol: Positive = Field(1e-11, description="RK45 absolute tolerance")

    @model_validator(mode="after")
    def _whole_steps(self):
        ratio = self.final / self.step  # inf for final = 1e308 or step = 5e-324: refused, not an OverflowError
        if not ratio <= MAX_STEPS:
            raise ValueError(f"`time.final` / `time.step` must be at most {MAX_STEPS:.0e} control periods, got "
                             f"{self.final!r} / {self.step!r} = {ratio:.3g}")
        n = round(ratio)
        if n < 2 or abs(n * self.step - self.final) > 1e-9 * self.final:
            raise ValueError(f"`time.final` must be a whole number (>= 2) of control periods `time.step`, got {self.final} / {self.step}")
        return self

    @property
    def n_steps(self) -> int:
        """Number of control periods."""
        return round(self.final / self.step)


class RobotSettings(Settings):
    """The nominal robot: what the controllers know (Fierro & Lewis 1997 by default)."""

    mass: Positive = physical(10.0, "kg", plausible=(0.05, 5000.0),
                              why="from a palm-sized robot to a loaded industrial cart")
    inertia: Positive = physical(5.0, "kg·m² about the axle midpoint", plausible=(1e-5, 1e4),
                                 why="m (size)²/12 for those masses and sizes")
    wheel_radius: Positive = physical(0.05, "m", plausible=(0.005, 1.0), why="from a toy's wheel to a tractor's")
    half_axle: Positive = physical(0.5, "m; half the wheel separation", plausible=(0.01, 5.0),
                                   why="from a palm-sized robot to a road vehicle")
    com_offset: Finite = physical(0.0, "m; centre of mass ahead of the axle", plausible=(-5.0, 5.0),
                                  why="within a vehicle's length of the axle")


class FrictionSettings(Settings):
    """Friction of the true plant (unknown to the controllers)."""

    viscous_v: NonNegative = physical(0.0, "N·s/m", plausible=(0.0, 1e4),
                                      why="1e4 N·s/m stops a 5 t cart in half a second")
    viscous_omega: NonNegative = physical(0.0, "N·m·s/rad", plausible=(0.0, 1e4), why="as `viscous_v`, for turning")
    coulomb_v: NonNegative = physical(0.0, "N", plausible=(0.0, 1e5), why="twice the weight of a 5 t cart")
    coulomb_omega: NonNegative = physical(0.0, "N·m", plausible=(0.0, 1e5), why="as `coulomb_v`, for turning")
    smoothing: Positive = physical(0.01, "velocity scale of the tanh-smoothed Coulomb law", plausible=(1e-6, 10.0),
                                   why="finer than 1e-6 is a discontinuity the integrator cannot resolve, coarser "
                                       "than 10 is no longer Coulomb friction", json_schema_extra=STRUCTURAL)


class MismatchSettings(Settings):
    """Relative parameter errors of the true plant: true = nominal × (1 + δ)."""

    mass: RelativeError = physical(0.0, plausible=(-0.9, 10.0), why=_MISMATCH_WHY)
    inertia: RelativeError = physical(0.0, plausible=(-0.9, 10.0), why=_MISMATCH_WHY)
    wheel_radius: RelativeError = physical(0.0, plausible=(-0.9, 10.0), why=_MISMATCH_WHY)


class HarmonicsSettings(Settings):
    """offset + Σ amplitude_k sin(2π frequency_k t + phase_k)."""

    offset: Finite = physical(0.0, plausible=(-1e6, 1e6), why="1000 km (in m) or 1e6 rad of heading")
    amplitude: list[Finite] = physical(default_factory=list, plausible=(-1e6, 1e6),
                                       why="1000 km (in m) or 1e6 rad of heading")
    frequency: list[NonNegative] = Field(default_factory=list, description="Hz")
    phase: list[Finite] | None = Field(None, description="rad; zeros when omitted")

    @model_validator(mode="after")
    def _lengths(self):
        n = len(self.amplitude)
        if len(self.frequency) != n or (self.phase is not None and len(self.phase) != n):
            raise ValueError(
                f"`amplitude`, `frequency` and `phase` must have one entry per harmonic, got lengths "
                f"{n}, {len(self.frequency)}, {len(self.phase) if self.phase is not None else n}"
            )
        return self


class WaypointSettings(Settings):
    """Waypoints (t_k, y_k, Θ_k) of a C² cubic-spline reference (``kind = "waypoints"``).

    See :class:`fosmc.trajectories.WaypointReference`. The times must increase strictly and
    cover the horizon [0, ``time.final``]; the spline's heading must keep
    |sin Θ_d| >= ``reference.min_abs_sin`` between the waypoints too (checked densely).
    """

    times: list[Finite] = Field(description="t_k in s, strictly increasing, from <= 0 to >= time.final")
    y: list[Finite] = physical(description="y_k in m, one per time", plausible=(-1e6, 1e6),
                               why="1000 km; beyond it a float position loses the millimetre")
    theta: list[Finite] = physical(description="Θ_k in rad, one per time, away from sin Θ = 0", plausible=(-1e4, 1e4),
                                   why="1600 turns")
    boundary: Literal["clamped", "natural", "not-a-knot"] = Field(
        "clamped", description="spline end conditions: 'clamped' starts and ends at rest (χ̇_d = 0)"
    )


Flag = Annotated[bool, Strict()]
_POSITION_WHY = "1000 km; beyond it a float position loses the millimetre"
_LENGTH_WHY = "a millimetre to 10 km: a robot's path, not a typo"
_SPEED_WHY = "a millimetre a second to 360 km/h"
_PERIOD_WHY = "10 ms to 11 days for one figure"


class _PathPlacement(Settings):
    """Where a plane path's local curve goes in the plane, and the direction it is driven."""

    origin: FinitePair = physical((0.0, 0.0), "m; where the local origin goes (a circle's centre, a figure-eight's "
                                  "crossing, a line's start)", plausible=(-1e6, 1e6), why=_POSITION_WHY)
    rotation: Finite = Field(0.0, description="rad; rotation of the local curve about its origin (a line's direction)")
    reverse: Flag = Field(False, description="drive the path backwards: the robot faces away from the travel (v_d < 0)")


class CirclePath(_PathPlacement):
    """A circle at constant speed (fosmc.paths.Circle); ``rotation`` is the start point's angle."""

    kind: Literal["circle"]
    radius: Positive = physical(1.0, "m", plausible=(1e-3, 1e4), why=_LENGTH_WHY)
    speed: Positive = physical(0.5, "m/s along the path", plausible=(1e-3, 100.0), why=_SPEED_WHY)
    clockwise: Flag = Field(False, description="turn clockwise instead of counter-clockwise")


class FigureEightPath(_PathPlacement):
    """x = a sin Ωt, y = b sin 2Ωt, Ω = 2π/period (fosmc.paths.FigureEight)."""

    kind: Literal["figure8"]
    half_width: Positive = physical(1.5, "a, m", plausible=(1e-3, 1e4), why=_LENGTH_WHY)
    half_height: Positive = physical(1.0, "b, m", plausible=(1e-3, 1e4), why=_LENGTH_WHY)
    period: Positive = physical(30.0, "s for one eight", plausible=(1e-2, 1e6), why=_PERIOD_WHY)


class LemniscatePath(_PathPlacement):
    """Gerono's lemniscate x = a sin Ωt, y = a sin Ωt cos Ωt (fosmc.paths.Lemniscate)."""

    kind: Literal["lemniscate"]
    half_width: Positive = physical(1.5, "a, m", plausible=(1e-3, 1e4), why=_LENGTH_WHY)
    period: Positive = physical(30.0, "s for one figure", plausible=(1e-2, 1e6), why=_PERIOD_WHY)


class LinePath(_PathPlacement):
    """A straight line from ``origin`` along the direction ``rotation`` (fosmc.paths.Line)."""

    kind: Literal["line"]
    speed: Positive = physical(0.5, "m/s", plausible=(1e-3, 100.0), why=_SPEED_WHY)


class SinusoidPath(_PathPlacement):
    """A sine weave along the direction ``rotation``: lateral A sin(2π s/λ + φ) (fosmc.paths.Sinusoid)."""

    kind: Literal["sinusoid"]
    speed: Positive = physical(0.5, "m/s along the direction", plausible=(1e-3, 100.0), why=_SPEED_WHY)
    amplitude: Finite = physical(0.5, "A, m", plausible=(-1e4, 1e4), why=_LENGTH_WHY)
    wavelength: Positive = physical(4.0, "λ, m", plausible=(1e-3, 1e4), why=_LENGTH_WHY)
    phase: Finite = Field(0.0, description="φ, rad")


class SplinePath(_PathPlacement):
    """A C² cubic spline through timed waypoints (t_k, x_k, y_k) (fosmc.paths.SplinePath).

    Give the waypoints as ``times``, ``x``, ``y``, or as ``file``: a CSV with the columns t, x, y
    (fosmc.paths.read_waypoints; a relative name is relative to the scenario file), read when
    the scenario is loaded (the scenario then holds the waypoints; ``file`` is not kept).
    The times must cover the horizon [0, time.final].
    """

    kind: Literal["spline"]
    times: list[Finite] = Field(default_factory=list, description="t_k in s, strictly increasing")
    x: list[Finite] = physical(list, "x_k in m, one per time", plausible=(-1e6, 1e6), why=_POSITION_WHY)
    y: list[Finite] = physical(list, "y_k in m, one per time", plausible=(-1e6, 1e6), why=_POSITION_WHY)
    file: str | None = Field(None, description="a CSV of the waypoints (columns t, x, y) instead of the lists")
    boundary: Literal["natural", "not-a-knot", "periodic"] = Field(
        "natural", description="end conditions; 'periodic' closes the loop (the last waypoint equals the first)")

    @model_validator(mode="before")
    @classmethod
    def _read_file(cls, data):
        if isinstance(data, dict) and data.get("file") is not None:
            from fosmc.paths import read_waypoints

            if any(data.get(k) for k in ("times", "x", "y")):
                raise ValueError("`reference.path.file` and `reference.path.times`/`x`/`y` are alternatives: give one")
            if not isinstance(data["file"], str):
                raise ValueError(f"`reference.path.file` must be a file name, got {data['file']!r}")
            t, x, y = read_waypoints(data["file"])
            data = {**data, "times": t.tolist(), "x": x.tolist(), "y": y.tolist(), "file": None}
        return data

    @model_validator(mode="after")
    def _waypoints(self):
        from fosmc.paths import SplinePath as _Spline

        try:
            _Spline(self.times, self.x, self.y, boundary=self.boundary)
        except ValueError as exc:
            raise ValueError(str(exc).replace("`", "`reference.path.", 1)) from None
        return self


PathSettings = Annotated[Union[CirclePath, FigureEightPath, LemniscatePath, LinePath, SinusoidPath, SplinePath],
                         Field(discriminator="kind")]


class PathLimitSettings(Settings):
    """What a plane path may ask of the robot (fosmc.paths.DriveLimits), checked on the control grid
    when a run is built; each absent limit is not checked. The wheel torque the path needs is held to
    ``actuator.torque_limit`` × (1 − ``torque_margin``), the grip to ``plant.wheel_friction``."""

    max_speed: Positive | None = physical(None, "|v_d|, m/s", plausible=(1e-3, 100.0), why=_SPEED_WHY)
    max_yaw_rate: Positive | None = physical(None, "|ω_d|, rad/s", plausible=(1e-3, 1e3),
                                             why="160 turns a second is a spinning top, not a robot")
    max_acceleration: Positive | None = physical(None, "|v̇_d|, m/s²", plausible=(1e-3, 1e3),
                                                 why="100 g: no wheel grips that")
    max_yaw_acceleration: Positive | None = physical(None, "|ω̇_d|, rad/s²", plausible=(1e-3, 1e4),
                                                     why="as the linear bound, at a lever of a decimetre")
    max_wheel_speed: Positive | None = physical(None, "|v_d ± R ω_d| / r_w, rad/s (the gear motor's speed)",
                                                plausible=(1e-2, 1e4), why="100 000 rpm: beyond a motor's")
    torque_margin: Annotated[Number, rule(lambda v: 0 <= v < 1, "must lie in [0, 1)")] = Field(
        0.0, description="share of the torque limit kept for feedback")
    min_speed: Positive = physical(1e-3, "m/s; a path slower than this has no defined heading", plausible=(1e-9, 10.0),
                                   why="a nanometre a second is stopped; 36 km/h is a speed, not a stop")
    allow_reverse: Flag = Field(True, description="whether v_d < 0 is allowed")


class ReferenceSettings(Settings):
    """The desired trajectory: χ_d(t) = [y_d, Θ_d] on the paper's chart, or a plane path (kind = "path")."""

    kind: Literal["paper", "aggressive", "sinusoid", "constant", "waypoints", "path"] = "paper"
    y: HarmonicsSettings | None = Field(None, description="for kind = 'sinusoid' / 'constant'")
    theta: HarmonicsSettings | None = Field(None, description="for kind = 'sinusoid' / 'constant'")
    min_abs_sin: Annotated[Number, rule(lambda v: 0 < v < 1, "must lie in (0, 1)")] = Field(
        0.2, description="reject a reference whose |sin Θ_d| comes below this (the chart is singular at 0)"
    )

    waypoints: WaypointSettings | None = Field(None, description="for kind = 'waypoints'")
    path: PathSettings | None = Field(None, description="for kind = 'path': a plane path, tracked in full pose "
                                                        "(x, y, Θ) by the pose controllers (docs/pose.md)")
    limits: PathLimitSettings | None = Field(None, description="for kind = 'path': what the path may ask of the robot")

    @property
    def task(self) -> str:
        """The task a run of this reference is: "pose" for a plane path, else "chart"."""
        return "pose" if self.kind == "path" else "chart"

    @model_validator(mode="after")
    def _needs_path(self):
        if (self.kind == "path") != (self.path is not None):
            raise ValueError("`reference.path` is required for kind = 'path'" if self.kind == "path"
                             else f"`reference.path` must not be given for kind = {self.kind!r}")
        if self.limits is not None and self.kind != "path":
            raise ValueError(f"`reference.limits` applies to kind = 'path' only, got kind = {self.kind!r}")
        return self

    @model_validator(mode="after")
    def _needs_harmonics(self):
        if self.kind in ("sinusoid", "constant") and (self.y is None or self.theta is None):
            raise ValueError(f"`reference.y` and `reference.theta` are required for kind = {self.kind!r}")
        if self.kind in ("paper", "aggressive", "waypoints", "path") and (self.y is not None or self.theta is not None):
            what = "the preset kind" if self.kind != "waypoints" else "kind"
            raise ValueError(f"`reference.y` / `reference.theta` must not be given for {what} {self.kind!r}"
                             + (" (give `reference.waypoints.y` and `.theta`)" if self.kind == "waypoints" else ""))
        if (self.kind == "waypoints") != (self.waypoints is not None):
            raise ValueError("`reference.waypoints` is required for kind = 'waypoints'" if self.kind == "waypoints"
                             else f"`reference.waypoints` must not be given for kind = {self.kind!r}")
        if self.waypoints is not None:
            _check_waypoints(self.waypoints, self.min_abs_sin)
        return self


def _check_waypoints(w: WaypointSettings, min_abs_sin: float) -> None:
    """Waypoint rules the field types cannot say: lengths, order, and the chart along the spline."""
    from fosmc.trajectories import MAX_CHART_GRID, ReferenceGridTooLarge, SingularReferenceError, WaypointReference

    where = "`reference.waypoints"
    n = len(w.times)
    if n < 2:
        raise ValueError(f"{where}.times` must hold at least two waypoints, got {n}")
    for name in ("y", "theta"):
        if len(getattr(w, name)) != n:
            raise ValueError(f"{where}.{name}` must have one entry per time ({n}), got {len(getattr(w, name))}")
    for k in range(n - 1):
        if not w.times[k + 1] > w.times[k]:
            raise ValueError(f"{where}.times` must be strictly increasing, got times.{k} = {w.times[k]!r} "
                             f"then times.{k + 1} = {w.times[k + 1]!r}")
    for k, theta in enumerate(w.theta):
        if abs(math.sin(theta)) < min_abs_sin:
            raise ValueError(f"{where}.theta.{k}` = {theta!r} rad is too near the chart's singular set sin Θ = 0: "
                             f"|sin Θ| = {abs(math.sin(theta)):.3g} < reference.min_abs_sin = {min_abs_sin:g}")
    span = max(w.times[-1], 0.0)  # the chart is checked on [0, span]
    gaps = [b - a for a, b in zip(w.times, w.times[1:])]
    k = min(range(n - 1), key=gaps.__getitem__)
    if not 40.0 * span / gaps[k] + 1.0 <= MAX_CHART_GRID:  # before the spline is even built
        error = ReferenceGridTooLarge(40.0 * span / gaps[k] + 1.0, span, gaps[k])
        raise ValueError(f"{where}.times`: times.{k} = {w.times[k]!r} and times.{k + 1} = {w.times[k + 1]!r} are only "
                         f"{gaps[k]:.3g} s apart: {error}. Keep consecutive waypoints at least "
                         f"{40.0 * span / (MAX_CHART_GRID - 1):.3g} s apart (resample a log's timestamps)")
    reference = WaypointReference(w.times, w.y, w.theta, boundary=w.boundary)
    try:
        reference.check_chart(max(w.times[-1], 0.0), min_abs_sin=min_abs_sin)
    except SingularReferenceError as exc:
        raise ValueError(f"{where}.theta`: the spline between the waypoints overshoots: {exc}; add waypoints or "
                         "choose headings further from 0 and π") from None


def _check_waypoint_horizon(scenario: "Scenario") -> None:
    """The waypoints must cover [0, time.final]: the spline is not extrapolated into the run."""
    w = scenario.reference.waypoints
    if w is not None and (w.times[0] > 0.0 or w.times[-1] < scenario.time.final):
        raise ValueError(f"`reference.waypoints.times` must cover the horizon [0, time.final = {scenario.time.final:g}] s, "
                         f"got [{w.times[0]:g}, {w.times[-1]:g}] s")
    p = scenario.reference.path
    if p is not None and p.kind == "spline" and p.boundary != "periodic" and (
            p.times[0] > 0.0 or p.times[-1] < scenario.time.final):
        raise ValueError(f"`reference.path.times` must cover the horizon [0, time.final = {scenario.time.final:g}] s "
                         f"(or make the spline periodic), got [{p.times[0]:g}, {p.times[-1]:g}] s")


def _check_task_fields(scenario: "Scenario") -> None:
    """Fields of the other task must not be set: they would be ignored silently."""
    sensor, initial, drawn = scenario.sensor, scenario.initial, scenario.uncertainty
    chart_draws = ("initial_error_y", "initial_error_theta", "initial_error_rate_y", "initial_error_rate_theta",
                   "noise_chi_y", "noise_chi_theta", "noise_chi_dot_y", "noise_chi_dot_theta")
    pose_draws = ("initial_offset_x", "initial_offset_y", "initial_offset_theta")
    for name in (pose_draws if scenario.reference.task == "chart" else chart_draws):
        if drawn is not None and getattr(drawn, name) is not None:
            task = "a plane path (reference.kind = 'path')" if name in pose_draws else "the chart"
            raise ValueError(f"`uncertainty.{name}` draws a field of {task}, not of this scenario's reference")
    if scenario.reference.task == "pose":
        if any(sensor.noise_chi) or any(sensor.noise_chi_dot):
            raise ValueError("`sensor.noise_chi` / `sensor.noise_chi_dot` apply to the chart; on a plane path give "
                             "`sensor.noise_pose` and `sensor.noise_nu`")
    else:
        if any(sensor.noise_pose) or any(sensor.noise_nu):
            raise ValueError("`sensor.noise_pose` / `sensor.noise_nu` apply to a plane path (reference.kind = 'path'); "
                             "on the chart give `sensor.noise_chi` and `sensor.noise_chi_dot`")
        if any(initial.offset) or any(initial.velocity):
            raise ValueError("`initial.offset` / `initial.velocity` apply to a plane path (reference.kind = 'path'); "
                             "on the chart give `initial.error` and `initial.error_rate`")


class InitialSettings(Settings):
    """Initial tracking errors χ̄(0) = χ_d(0) − χ(0) and χ̄̇(0) (chart); the start pose and speed (plane path)."""

    error: FinitePair = physical((0.2, 0.2), "[m, rad]", plausible=((-1e3, 1e3), (-2 * math.pi, 2 * math.pi)),
                                 why="1 km off the reference; a turn either way")
    error_rate: FinitePair = physical((0.0, 0.0), "[m/s, rad/s]", plausible=((-100.0, 100.0), (-100.0, 100.0)),
                                      why="360 km/h; 16 turns a second")
    x: Finite = physical(0.0, "initial x position, m (the chart does not hold x)", plausible=(-1e6, 1e6),
                         why="1000 km; beyond it a float position loses the millimetre")
    offset: FiniteTriple = physical((0.0, 0.0, 0.0), "[m, m, rad]; plane path: the robot's start pose minus the path's "
                                    "[Δx, Δy, ΔΘ]", plausible=((-1e3, 1e3), (-1e3, 1e3), (-2 * math.pi, 2 * math.pi)),
                                    why="1 km off the path; a turn either way")
    velocity: FinitePair = physical((0.0, 0.0), "[m/s, rad/s]; plane path: the robot's start [v, ω]",
                                    plausible=((-100.0, 100.0), (-100.0, 100.0)), why="360 km/h; 16 turns a second")


class SinusoidTerm(Settings):
    kind: Literal["sinusoid"]
    amplitude: FiniteTriple = physical(description="[N, N, N·m]", plausible=(-1e5, 1e5), why=_FORCE_WHY)
    frequency: NonNegativeTriple = physical(description="Hz", plausible=(0.0, 1e4), why=_FREQUENCY_WHY)
    phase: FiniteTriple = (0.0, 0.0, 0.0)


class StepTerm(Settings):
    kind: Literal["step"]
    amplitude: FiniteTriple = physical(plausible=(-1e5, 1e5), why=_FORCE_WHY)
    start: NonNegative = Field(0.0, json_schema_extra=STRUCTURAL)
    stop: NonNegative | None = Field(None, json_schema_extra=STRUCTURAL)

    @model_validator(mode="after")
    def _order(self):
        if self.stop is not None and self.stop <= self.start:
            raise ValueError(f"`stop` must be > `start`, got stop = {self.stop!r}, start = {self.start!r}")
        return self


class NoiseTerm(Settings):
    kind: Literal["noise"]
    std: NonNegativeTriple = physical(description="RMS per channel [N, N, N·m]", plausible=(0.0, 1e5), why=_FORCE_WHY)
    cutoff: Positive = physical(description="band limit, Hz", plausible=(1e-3, 1e4), why=_FREQUENCY_WHY,
                                json_schema_extra=STRUCTURAL)
    components: Annotated[Integer, Field(ge=1, le=1024)] = Field(32, json_schema_extra=STRUCTURAL)


class DecayingTerm(Settings):
    kind: Literal["decaying"]
    amplitude: FiniteTriple = physical(plausible=(-1e5, 1e5), why=_FORCE_WHY)
    rate: Positive = physical(description="1/s; e^(−rate t) keeps τ_d in L²[0, ∞) (Property 2)", plausible=(1e-6, 1e6),
                              why="from a decay of 11 days to one of a microsecond")
    frequency: NonNegativeTriple = physical((0.0, 0.0, 0.0), "Hz", plausible=(0.0, 1e4), why=_FREQUENCY_WHY)
    phase: FiniteTriple = Field((math.pi / 2,) * 3, description="rad; π/2 with frequency 0 is a plain exponential")


DisturbanceTerm = Annotated[Union[SinusoidTerm, StepTerm, NoiseTerm, DecayingTerm], Field(discriminator="kind")]


class DisturbanceSettings(Settings):
    """τ_d(t) in q-coordinates, a sum of terms (``[[disturbance.terms]]`` in TOML)."""

    terms: list[DisturbanceTerm] = Field(default_factory=list)


class SensorSettings(Settings):
    """Additive Gaussian measurement noise (standard deviations)."""

    noise_chi: NonNegativePair = physical((0.0, 0.0), "[m, rad]", plausible=((0.0, 10.0), (0.0, math.pi)),
                                          why="a sensor noisier than that measures nothing")
    noise_chi_dot: NonNegativePair = physical((0.0, 0.0), "[m/s, rad/s]", plausible=((0.0, 100.0), (0.0, 100.0)),
                                              why="a sensor noisier than that measures nothing")
    noise_pose: NonNegativeTriple = physical((0.0, 0.0, 0.0), "[m, m, rad]; plane path: on the measured [x, y, Θ]",
                                             plausible=((0.0, 10.0), (0.0, 10.0), (0.0, math.pi)),
                                             why="a sensor noisier than that measures nothing")
    noise_nu: NonNegativePair = physical((0.0, 0.0), "[m/s, rad/s]; plane path: on the measured [v, ω]",
                                         plausible=((0.0, 100.0), (0.0, 100.0)),
                                         why="a sensor noisier than that measures nothing")


class ActuatorSettings(Settings):
    """Symmetric wheel-torque limit, the same for every controller."""

    torque_limit: Positive | None = physical(None, "N·m per wheel; none = unlimited", plausible=(1e-3, 1e5),
                                             why="from a toy's motor to a tractor's")


class StopSettings(Settings):
    """When a run is declared diverged and stopped."""

    max_error: PositivePair = physical((5.0, 3.0), "|χ̄| bound [m, rad]; on a plane path the position error "
                                       "‖p_d − p‖ (m) and the heading error (rad)",
                                       plausible=((1e-6, 1e6), (1e-6, 1e6)),
                                       why="from a micrometre to 1000 km (in m), or as many rad")
    min_abs_sin: Annotated[Number, rule(lambda v: 0 < v < 1, "must lie in (0, 1)")] = Field(
        0.05, description="stop when the heading's |sin Θ| falls below this (the chart's singular band)",
        json_schema_extra=STRUCTURAL,
    )


class PlantSettings(Settings):
    """Which plant the controllers drive, and the physics-engine options (fosmc.plants.mujoco).

    ``kind = "model"`` integrates fosmc's own (v, ω) plant; ``kind = "mujoco"`` drives an
    MJCF robot generated from the true robot on MuJoCo, with wheels that grip by friction.
    The other fields matter only for ``"mujoco"``; each choice is explained in
    :mod:`fosmc.plants.mujoco`.
    """

    kind: Literal["model", "mujoco"] = Field("model", description="the plant: fosmc's model or MuJoCo",
                                             json_schema_extra=STRUCTURAL)
    wheel_friction: Annotated[Number, rule(lambda v: is_finite(v) and 0 < v <= 100, "must lie in (0, 100]")] = Field(
        20.0, description="sliding friction μ of the wheel tread on the floor (the floor carries 0: MuJoCo takes the max)"
    )
    timestep: Annotated[Number, rule(lambda v: is_finite(v) and 0 < v <= 0.01, "must lie in (0, 0.01] s")] = Field(
        2.5e-4, description="MuJoCo time step in s; must divide `time.step` into whole substeps"
    )
    integrator: Literal["Euler", "implicitfast", "RK4"] = Field("implicitfast", description="MuJoCo integrator")
    cone: Literal["elliptic", "pyramidal"] = Field(
        "elliptic", description="friction cone; pyramidal cones soften the normal contact at large μ"
    )
    solver: Literal["Newton", "CG", "PGS"] = Field("Newton", description="MuJoCo constraint solver")
    iterations: Annotated[Integer, Field(ge=1, le=1000)] = Field(100, description="solver iterations")
    tolerance: Annotated[Number, rule(lambda v: is_finite(v) and 0 <= v < 1, "must lie in [0, 1)")] = Field(
        1e-8, description="solver tolerance (MuJoCo's default)"
    )
    noslip_iterations: Annotated[Integer, Field(ge=0, le=1000)] = Field(
        0, description="MuJoCo's no-slip post-pass iterations (0: off; removes the soft-contact creep)"
    )
    impratio: Annotated[Number, rule(lambda v: is_finite(v) and v >= 1, "must be >= 1")] = physical(
        1.0, "friction-to-normal impedance ratio (elliptic cones)", plausible=(1.0, 1e3),
        why="MuJoCo's documentation uses values up to 100"
    )
    contact_timeconst: Annotated[Number, rule(lambda v: is_finite(v) and 0 < v <= 1, "must lie in (0, 1] s")] | None = Field(
        None, description="solref[0] of the contacts, s; none = 2 × `timestep`, the stiffest MuJoCo allows"
    )
    contact_dampratio: Annotated[Number, rule(lambda v: is_finite(v) and 0 < v <= 10, "must lie in (0, 10]")] = Field(
        1.0, description="solref[1] of the wheel contacts (1 = critically damped, no bounce)"
    )
    max_wheel_slip: Annotated[Number, rule(lambda v: is_finite(v) and v > 0, "must be > 0")] = physical(
        0.5, "stop a run whose wheel slips (rim speed − ground speed) faster than this, m/s: traction lost",
        plausible=(1e-4, 100.0), why="from creep to a wheel spinning at 360 km/h"
    )
    caster_share: Annotated[Number, rule(lambda v: 0 <= v < 1, "must lie in [0, 1)")] = Field(
        0.2, description="share of the weight the two sprung casters carry at rest (the wheels carry the rest)"
    )
    caster_distance: Annotated[Number, rule(lambda v: is_finite(v) and v > 0, "must be > 0")] = physical(
        0.4, "casters sit this far ahead of and behind the axle, m", plausible=(0.01, 10.0),
        why="within a vehicle's length of the axle"
    )
    wheel_mass: Annotated[Number, rule(lambda v: is_finite(v) and v > 0, "must be > 0")] = physical(
        0.1, "mass of each wheel, kg (part of `robot.mass`)", plausible=(1e-4, 1e3),
        why="from a toy's wheel to a tractor's"
    )
    wheel_spin_inertia: NonNegative | None = physical(
        None, "spin inertia of each wheel, kg·m²; none = a uniform disc, wheel_mass · r_w² / 2", plausible=(0.0, 1e3),
        why="a 1000 kg wheel of 1.4 m radius"
    )

    @model_validator(mode="after")
    def _timeconst(self):
        if self.contact_timeconst is not None and self.contact_timeconst < 2.0 * self.timestep:
            raise ValueError(f"`plant.contact_timeconst` must be >= 2 × `plant.timestep` (MuJoCo's stability rule), got "
                             f"{self.contact_timeconst!r} < 2 × {self.timestep!r}")
        return self


# ---------------------------------------------------------------------------- uncertainty (Monte Carlo)
def _as_distribution(value):
    """``[lo, hi]`` is shorthand for ``{kind = "uniform", range = [lo, hi]}``."""
    if isinstance(value, (list, tuple)):
        return {"kind": "uniform", "range": value}
    if value is None or isinstance(value, (dict, BaseModel)):
        return value
    raise ValueError('must be a range [lo, hi] or a table {kind = "normal", mean = ..., std = ..., range = [lo, hi]}')


class Distribution(Settings):
    """One uncertain quantity of ``[uncertainty]``: uniform on ``range``, or a normal truncated to it."""

    kind: Literal["uniform", "normal"] = "uniform"
    range: FinitePair = Field(description="[lo, hi], lo <= hi: the support (lo = hi fixes the value)")
    mean: Finite | None = Field(None, description="for kind = 'normal'")
    std: Positive | None = Field(None, description="for kind = 'normal'")


UncertainValue = Annotated[Distribution | None, BeforeValidator(_as_distribution)]


class UncertaintySettings(Settings):
    """What ``fosmc montecarlo`` randomises per run (each entry optional; absent = as the scenario says).

    ``[lo, hi]`` draws uniformly; ``{kind = "normal", mean, std, range}`` draws a normal
    truncated to ``range``. How each draw enters the run's scenario is documented in
    :mod:`fosmc.experiments.engine.montecarlo`.
    """

    mass: UncertainValue = Field(None, description="relative δ, sets `mismatch.mass` (true = nominal × (1 + δ))")
    inertia: UncertainValue = Field(None, description="relative δ, sets `mismatch.inertia`")
    wheel_radius: UncertainValue = Field(None, description="relative δ, sets `mismatch.wheel_radius`")
    viscous_v: UncertainValue = Field(None, description="N·s/m, sets `friction.viscous_v`")
    viscous_omega: UncertainValue = Field(None, description="N·m·s/rad, sets `friction.viscous_omega`")
    coulomb_v: UncertainValue = Field(None, description="N, sets `friction.coulomb_v`")
    coulomb_omega: UncertainValue = Field(None, description="N·m, sets `friction.coulomb_omega`")
    disturbance_scale: UncertainValue = Field(None, description="multiplies every disturbance amplitude and noise std")
    disturbance_frequency_scale: UncertainValue = Field(None, description="multiplies sinusoid/decaying frequencies")
    disturbance_phase: UncertainValue = Field(None, description="rad, added to every sinusoid phase")
    initial_error_y: UncertainValue = Field(None, description="m, sets `initial.error.0`")
    initial_error_theta: UncertainValue = Field(None, description="rad, sets `initial.error.1`")
    initial_error_rate_y: UncertainValue = Field(None, description="m/s, sets `initial.error_rate.0`")
    initial_error_rate_theta: UncertainValue = Field(None, description="rad/s, sets `initial.error_rate.1`")
    noise_chi_y: UncertainValue = Field(None, description="m, sets `sensor.noise_chi.0`")
    noise_chi_theta: UncertainValue = Field(None, description="rad, sets `sensor.noise_chi.1`")
    noise_chi_dot_y: UncertainValue = Field(None, description="m/s, sets `sensor.noise_chi_dot.0`")
    noise_chi_dot_theta: UncertainValue = Field(None, description="rad/s, sets `sensor.noise_chi_dot.1`")
    initial_offset_x: UncertainValue = Field(None, description="m, sets `initial.offset.0` (plane path)")
    initial_offset_y: UncertainValue = Field(None, description="m, sets `initial.offset.1` (plane path)")
    initial_offset_theta: UncertainValue = Field(None, description="rad, sets `initial.offset.2` (plane path)")

    @model_validator(mode="after")
    def _ranges(self):
        relative = {"mass", "inertia", "wheel_radius"}
        non_negative = {"viscous_v", "viscous_omega", "coulomb_v", "coulomb_omega", "disturbance_scale",
                        "disturbance_frequency_scale", "noise_chi_y", "noise_chi_theta", "noise_chi_dot_y",
                        "noise_chi_dot_theta"}
        for name in type(self).model_fields:
            dist = getattr(self, name)
            if dist is None:
                continue
            lo, hi = dist.range
            where = f"`uncertainty.{name}`"
            if lo > hi:
                raise ValueError(f"{where} must be a range [lo, hi] with lo <= hi, got [{lo!r}, {hi!r}]")
            if name in relative and lo <= -1:
                raise ValueError(f"{where} must lie above -1 (true = nominal × (1 + δ)), got [{lo!r}, {hi!r}]")
            if name in non_negative and lo < 0:
                raise ValueError(f"{where} must be >= 0, got [{lo!r}, {hi!r}]")
            if dist.kind == "normal" and (dist.mean is None or dist.std is None):
                raise ValueError(f"{where} of kind 'normal' needs `mean` and `std`")
            if dist.kind == "uniform" and (dist.mean is not None or dist.std is not None):
                raise ValueError(f"{where} of kind 'uniform' takes only `range` (use kind = 'normal' for mean/std)")
        return self


# ---------------------------------------------------------------------------- gain sections
def gain_sections() -> dict[str, type[BaseModel]]:
    """The gain sections the registered controllers declare: table name -> pydantic model."""
    registry.load()
    return dict(registry.GAIN_SECTIONS)


def _plausible_fields(model: type[BaseModel], prefix: str):
    """(path, FieldInfo) of every field with a plausible range in ``model`` and its tables (lists of tables too)."""
    for name, info in model.model_fields.items():
        path = prefix + name
        if "plausible" in (info.json_schema_extra or {}):
            yield path, info
        for table in _models_in(info.annotation):
            yield from _plausible_fields(table, path + ".")


def _models_in(annotation) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def plausible_fields() -> dict[str, Any]:
    """Every field with a plausible range: dotted path (tables of a list without an index) -> its ``FieldInfo``.

    The fixed schema's and the declared gain sections'. ``info.json_schema_extra`` holds
    ``plausible`` ((lo, hi), or one per entry) and ``plausible_why``; the description says both.
    """
    out = dict(_plausible_fields(Scenario, ""))
    for section, model in gain_sections().items():
        out.update(_plausible_fields(model, section + "."))
    return out


def plausible_paths() -> dict[str, tuple]:
    """Every field with a plausible range: dotted path -> (lo, hi), or one (lo, hi) per entry."""
    return {path: info.json_schema_extra["plausible"] for path, info in plausible_fields().items()}


def _implausible(model: BaseModel, prefix: str):
    """(path, value, (lo, hi), why) of each value of ``model`` (and its tables) outside its plausible range."""
    for name, info in type(model).model_fields.items():
        value, path = model.__dict__[name], prefix + name
        extra = info.json_schema_extra or {}
        if "plausible" in extra and value is not None:
            ranges = extra["plausible"]
            many = isinstance(value, (list, tuple))
            for i, v in enumerate(value if many else (value,)):
                lo, hi = ranges[i] if isinstance(ranges[0], (list, tuple)) else ranges
                if not lo <= v <= hi:
                    yield (f"{path}.{i}" if many else path), v, (lo, hi), extra["plausible_why"]
        elif isinstance(value, BaseModel):
            yield from _implausible(value, path + ".")
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                if isinstance(item, BaseModel):
                    yield from _implausible(item, f"{path}.{i}.")


def _check_plausible(scenario: "Scenario", gains: dict) -> None:
    """Refuse a value outside its field's plausible range unless ``allow_implausible`` names the field."""
    known = None
    allowed = scenario.allow_implausible
    if allowed:
        known = plausible_paths()
        for entry in allowed:
            if not any(p == entry or p.startswith(entry + ".") for p in known):
                hint = difflib.get_close_matches(entry, list(known), n=1)
                raise ValueError(f"`allow_implausible` names {entry!r}, which is not a field with a plausible range"
                                 + (f"; did you mean {hint[0]!r}?" if hint else ""))
    found = list(_implausible(scenario, ""))
    for section, model in gains.items():
        found += list(_implausible(model, section + "."))
    for path, value, (lo, hi), why in found:
        field = ".".join(part for part in path.split(".") if not part.isdigit())  # disturbance.terms.0.rate -> ...
        if any(e in (path, field) or path.startswith(e + ".") or field.startswith(e + ".") for e in allowed):
            continue
        raise ValueError(f"`{path}` = {value!r} lies outside its plausible range [{lo:g}, {hi:g}] ({why}); if you "
                         f"mean it, add {field!r} to the top-level list `allow_implausible`")


class Scenario(Settings):
    """A complete, validated simulation scenario (see the module docstring)."""

    #: The declared gain sections are top-level tables of a scenario (error text looks them up).
    takes_gain_sections: ClassVar[bool] = True
    _gains: dict = PrivateAttr(default_factory=dict)

    name: Annotated[str, rule(lambda v: 1 <= len(v) <= MAX_NAME and v.isprintable(),
                               f"must be 1 to {MAX_NAME} printable characters (it titles tables and figures)")] = Field(
        "custom", description=f"titles the results; at most {MAX_NAME} characters")
    description: Annotated[str, rule(lambda v: len(v) <= MAX_TEXT, f"must be at most {MAX_TEXT} characters")] = Field(
        "", description=f"one line for `fosmc scenarios`; at most {MAX_TEXT} characters")
    seed: Annotated[Integer, Field(ge=0, le=MAX_SEED)] = Field(
        0, description="seeds the disturbance and sensor noise; at most 2⁶³ − 1, what every output writer "
                       "(Parquet's int64) stores")
    allow_implausible: list[str] = Field(
        default_factory=list, description="dotted paths (`robot.inertia`, `controller.A`) whose values may lie outside "
        "their plausible range; each must name a field that has one")
    controllers: list[str] = Field(default_factory=lambda: ["ntsmc", "proposed_delta0", "proposed"],
                                   json_schema_extra=STRUCTURAL)
    time: TimeSettings = Field(default_factory=TimeSettings, json_schema_extra=STRUCTURAL)
    robot: RobotSettings = Field(default_factory=RobotSettings)
    friction: FrictionSettings = Field(default_factory=FrictionSettings)
    mismatch: MismatchSettings = Field(default_factory=MismatchSettings)
    reference: ReferenceSettings = Field(default_factory=ReferenceSettings, json_schema_extra=STRUCTURAL)
    initial: InitialSettings = Field(default_factory=InitialSettings)
    disturbance: DisturbanceSettings = Field(default_factory=DisturbanceSettings)
    sensor: SensorSettings = Field(default_factory=SensorSettings)
    actuator: ActuatorSettings = Field(default_factory=ActuatorSettings)
    stop: StopSettings = Field(default_factory=StopSettings)
    plant: PlantSettings = Field(default_factory=PlantSettings)
    uncertainty: UncertaintySettings | None = Field(None, description="Monte Carlo distributions (fosmc montecarlo)")

    @model_validator(mode="after")
    def _resolved_reference(self):
        # A harmonic above the Nyquist frequency 1/(2h) of the control grid cannot be tracked or
        # even seen by the controller; far above it (1e308 Hz) the chart check overflows.
        nyquist = 0.5 / self.time.step
        for channel in ("y", "theta"):
            harmonics = getattr(self.reference, channel)
            for k, f in enumerate(harmonics.frequency if harmonics is not None else ()):
                if f > nyquist:
                    raise ValueError(f"`reference.{channel}.frequency.{k}` must be at most the Nyquist frequency "
                                     f"1/(2 time.step) = {nyquist:g} Hz of the control grid, got {f!r}")
        return self

    @model_validator(mode="after")
    def _bounded_engine_steps(self):
        # plant.timestep = 2.5e-12 would make 4·10⁸ MuJoCo steps per control period: a run that never ends.
        if self.plant.kind == "mujoco" and not self.time.step / self.plant.timestep <= MAX_ENGINE_SUBSTEPS:
            raise ValueError(f"`plant.timestep` must give at most {MAX_ENGINE_SUBSTEPS} MuJoCo steps per control period "
                             f"`time.step`, got {self.time.step!r} / {self.plant.timestep!r} = "
                             f"{self.time.step / self.plant.timestep:.3g}")
        if self.plant.kind == "mujoco" and not self.time.final / self.plant.timestep <= MAX_STEPS:
            raise ValueError(f"`plant.timestep` must give at most {MAX_STEPS:.0e} MuJoCo steps per run (time.final / "
                             f"plant.timestep), got {self.time.final!r} / {self.plant.timestep!r} = "
                             f"{self.time.final / self.plant.timestep:.3g}")
        return self

    @model_validator(mode="after")
    def _known_controllers(self):
        registry.load()
        known = registry.CONTROLLERS
        if any(name not in known for name in self.controllers):
            registry.load_plugins()  # a plug-in whose module was mid-import at first may register now
        for name in self.controllers:
            if name not in known:
                raise ValueError(f"`controllers` names an unknown controller {name!r}; known: {', '.join(known)}")
        task = self.reference.task
        for name in self.controllers:
            if known[name].task != task:
                fitting = [n for n, spec in known.items() if spec.task == task]
                where = "a plane path (reference.kind = 'path')" if task == "pose" else "the chart χ = [y, Θ]"
                raise ValueError(f"`controllers` names {name!r}, a {known[name].task} controller, but this scenario "
                                 f"tracks {where}; its controllers: {', '.join(fitting)}")
        if not self.controllers:
            raise ValueError("`controllers` must name at least one controller")
        _check_waypoint_horizon(self)
        _check_task_fields(self)
        return self

    @model_validator(mode="wrap")
    @classmethod
    def _declared_gain_sections(cls, data, handler):
        # Top-level tables declared by registered controllers are validated by their own model;
        # any other unknown key stays an `extra_forbidden` error of the fixed schema.
        if not isinstance(data, dict):
            return handler(data)
        declared = gain_sections()
        if any(k not in cls.model_fields and k not in declared for k in data):
            registry.load_plugins()  # a plug-in whose module was mid-import at first may declare it now
            declared = gain_sections()
        rest = {k: v for k, v in data.items() if k not in declared}
        errors, gains, scenario = [], {}, None
        try:
            scenario = handler(rest)
        except ValidationError as exc:
            errors.append((exc, ()))
        for name, model in declared.items():
            value = data.get(name, {})
            try:
                gains[name] = model.model_validate(value)
            except ValidationError as exc:
                if name in data:
                    errors.append((exc, (name,)))
        if errors:
            if len(errors) == 1 and not errors[0][1]:
                raise errors[0][0]
            details = [d for exc, prefix in errors for d in error_details(exc.errors(), prefix)]
            raise ValidationError.from_exception_data(cls.__name__, details)
        scenario.__pydantic_private__["_gains"] = gains
        _check_plausible(scenario, gains)
        return scenario

    def __getattr__(self, name: str):
        # A declared gain section reads like a field of the schema: scenario.controller.alpha.
        try:
            sections = object.__getattribute__(self, "__pydantic_private__")["_gains"]
        except (AttributeError, KeyError, TypeError):  # mid-construction: no private attributes yet
            sections = {}
        if name in sections:
            return sections[name]
        if not name.startswith("_") and name in registry.GAIN_SECTIONS:
            return self.gains(name)
        return super().__getattr__(name)

    @classmethod
    def from_dict(cls, data: dict, source: str = "") -> "Scenario":
        """Validate a dict (its nesting already checked) into a scenario; raise :class:`ScenarioError`."""
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise_readable(exc, cls, source)
            raise  # unreachable

    def declared_gains(self) -> dict[str, BaseModel]:
        """The gain sections validated with this scenario: table name -> its gains (do not modify).

        Read straight from pydantic's private storage: ``self._gains`` would go through
        ``Scenario.__getattr__`` and pydantic's (~5 µs a call), and Monte Carlo batches ask
        :func:`~fosmc.config.paths.get_path` for tens of paths per run.
        """
        return self.__pydantic_private__["_gains"]

    def gains(self, section: str) -> BaseModel:
        """The validated gains of a controller's declared section (``[section]`` in TOML).

        A section declared after this scenario was built gives its model's defaults.
        """
        if section in self._gains:
            return self._gains[section]
        declared = gain_sections()
        if section not in declared:
            raise ScenarioError(f"`{section}` is not a declared gain section (declared: {', '.join(declared) or 'none'})")
        try:
            return declared[section].model_validate({})
        except ValidationError as exc:
            raise_readable(ValidationError.from_exception_data("Scenario", error_details(exc.errors(), (section,))),
                   Scenario, "")
            raise  # unreachable

    def replace(self, overrides: dict[str, Any]) -> "Scenario":
        """A copy with dotted-path fields changed, validated again (see :func:`apply_overrides`)."""
        return apply_overrides(self, overrides)

    def to_dict(self) -> dict:
        """JSON-compatible dict of every field (the form stored in result metadata)."""
        data = self.model_dump(mode="json")
        for name, gains in self._gains.items():
            data[name] = gains.model_dump(mode="json")
        return data

    def to_toml(self) -> str:
        """The scenario as TOML text that :func:`parse_scenario` reads back to an equal scenario."""
        return to_toml(self.to_dict())


registry.reserve_sections(Scenario.model_fields)


# ---------------------------------------------------------------------------- batch structure
# Cached: models are classes, fixed once defined, and batch_key asks for every run of a study.
@functools.cache
def structural_fields(model: type[BaseModel]) -> tuple[str, ...]:
    """Names of the fields of ``model`` marked :data:`STRUCTURAL`."""
    return tuple(name for name, info in model.model_fields.items()
                 if (info.json_schema_extra or {}).get("structural"))


def _table_model(annotation) -> type[BaseModel] | None:
    """The model of a field holding one table (``Model`` or ``Model | None``), else None (lists, values)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if typing.get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:  # Model | None
            return _table_model(args[0])
    return None


@functools.cache
def _structural_paths_of(model: type[BaseModel], prefix: str) -> tuple[str, ...]:
    marked = structural_fields(model)
    paths: tuple[str, ...] = ()
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        if name in marked:
            paths += (path,)
        elif (table := _table_model(info.annotation)) is not None:
            paths += _structural_paths_of(table, path + ".")
    return paths


def structural_paths() -> tuple[str, ...]:
    """Dotted paths of every field that must be equal across a batch, in schema order.

    The fields marked :data:`STRUCTURAL` in the fixed schema, then in each declared gain
    section (those of the registered controllers, shipped and plug-in). What lies in lists
    (the disturbance terms) is compared term by term by :func:`fosmc.problem.batch_key`.
    """
    paths = _structural_paths_of(Scenario, "")
    for name, model in gain_sections().items():
        paths += _structural_paths_of(model, name + ".")
    return paths


