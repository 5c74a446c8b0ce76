"""Plane paths: exact derivatives against finite differences, closed forms, splines, CSV, feasibility."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from fosmc.paths import (PATHS, Circle, DriveLimits, FigureEight, InfeasiblePathError, Lemniscate, Line, Sinusoid,
                         SplinePath, check_feasible, feasibility, read_waypoints)
from fosmc.robot import RobotParams

LOOP = dict(times=[0.0, 5.0, 10.0, 15.0, 20.0], x=[0.0, 2.0, 0.0, -2.0, 0.0], y=[-1.0, 0.0, 1.0, 0.0, -1.0])
ALL = {
    "circle": Circle(1.2, 0.6, origin=(1.0, -2.0), rotation=0.7),
    "circle-cw-reverse": Circle(0.8, 0.3, clockwise=True, reverse=True),
    "figure8": FigureEight(2.0, 1.5, 25.0, rotation=-1.0),
    "lemniscate": Lemniscate(1.5, 20.0, origin=(0.5, 0.5)),
    "line": Line(0.4, rotation=2.0, origin=(3.0, 1.0)),
    "line-reverse": Line(0.4, rotation=-0.5, reverse=True),
    "sinusoid": Sinusoid(0.5, 0.4, 3.0, phase=0.3, rotation=math.pi / 2),
    "spline-periodic": SplinePath(**LOOP, boundary="periodic"),
    "spline-natural": SplinePath([0.0, 4.0, 9.0, 13.0, 20.0], [0.0, 1.5, 3.0, 4.5, 6.0], [0.0, 1.0, -0.5, 0.5, 0.0]),
}


@pytest.mark.parametrize("name", list(ALL))
def test_derivatives_match_central_differences(name):
    """Each row of p is the derivative of the previous one: central differences, O(δ²)."""
    path = ALL[name]
    t = np.linspace(0.3, 19.7, 97)
    if isinstance(path, SplinePath):
        knots = path.times
        t = t[np.min(np.abs(t[:, None] - knots[None, :]), axis=1) > 1e-2]  # p⃛ steps at the knots
    delta = 1e-4
    plus, minus, mid = path.positions(t + delta), path.positions(t - delta), path.positions(t)
    for k in range(3):
        fd = (plus[:, k] - minus[:, k]) / (2 * delta)
        scale = 1.0 + np.max(np.abs(mid[:, k + 1]))
        np.testing.assert_allclose(fd, mid[:, k + 1], atol=2e-6 * scale, err_msg=f"row {k + 1}")


@pytest.mark.parametrize("name", list(ALL))
def test_pose_derivatives_match_central_differences(name):
    """Θ̇ = ω, v̇ and ω̇ against central differences; ṗ = v_d [cos Θ_d, sin Θ_d] exactly."""
    path = ALL[name]
    t = np.linspace(0.3, 19.7, 97)
    if isinstance(path, SplinePath):
        t = t[np.min(np.abs(t[:, None] - path.times[None, :]), axis=1) > 1e-2]
    delta = 1e-5
    plus, minus, s = path.sample_grid(t + delta), path.sample_grid(t - delta), path.sample_grid(t)
    for name_rate, value, rate in (("ω", s.theta, s.omega), ("v̇", s.v, s.v_dot), ("ω̇", s.omega, s.omega_dot)):
        field = {"ω": "theta", "v̇": "v", "ω̇": "omega"}[name_rate]
        fd = (getattr(plus, field) - getattr(minus, field)) / (2 * delta)
        np.testing.assert_allclose(fd, rate, atol=1e-6 * (1.0 + np.max(np.abs(rate))), err_msg=name_rate)
    np.testing.assert_allclose(s.v * np.cos(s.theta), s.p[:, 1, 0], atol=1e-14)
    np.testing.assert_allclose(s.v * np.sin(s.theta), s.p[:, 1, 1], atol=1e-14)


def test_circle_closed_form_over_a_long_horizon():
    """Θ_d = ψ + σΩt + σπ/2, never wrapped, and ν_d constant, for a thousand turns."""
    for clockwise in (False, True):
        path = Circle(2.0, 0.5, clockwise=clockwise, rotation=0.4)
        sigma = -1.0 if clockwise else 1.0
        t = np.linspace(0.0, 1000 * 2 * math.pi * 4.0, 200_001)
        s = path.sample_grid(t)
        np.testing.assert_allclose(s.theta, 0.4 + sigma * (0.25 * t + math.pi / 2), rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.v, 0.5, rtol=1e-14)
        np.testing.assert_allclose(s.omega, sigma * 0.25, rtol=1e-12)
        np.testing.assert_allclose(s.v_dot, 0.0, atol=1e-14)
        np.testing.assert_allclose(s.omega_dot, 0.0, atol=1e-13)
        np.testing.assert_allclose(np.hypot(s.p[:, 0, 0], s.p[:, 0, 1]), 2.0, rtol=1e-14)


def test_lemniscate_heading_at_its_quarter_points_and_no_net_turn():
    """Gerono with a = 1.5, T = 20 s: Θ_d = π/4, −π/2, −5π/4, −π/2, π/4 at 0, T/4, T/2, 3T/4, T (the right
    lobe clockwise, the left counter-clockwise), and the same after 50 periods."""
    path = Lemniscate(1.5, 20.0)
    quarter = np.array([0.0, 5.0, 10.0, 15.0, 20.0])
    expected = np.array([math.pi / 4, -math.pi / 2, -5 * math.pi / 4, -math.pi / 2, math.pi / 4])
    for k in (0, 50):
        np.testing.assert_allclose(path.sample_grid(quarter + 20.0 * k).theta, expected, atol=1e-12)
    t = np.linspace(0.0, 40.0, 40_001)
    s = path.sample_grid(t)
    assert np.max(np.abs(np.diff(s.theta))) < 0.01  # continuous
    w = 2 * math.pi / 20.0
    np.testing.assert_allclose(s.p[:, 0, 1], 1.5 * np.sin(w * t) * np.cos(w * t), atol=1e-12)  # y = a sin cos


def test_figure_eight_crosses_at_the_closed_form_angle():
    """x = a sin Ωt, y = b sin 2Ωt crosses the origin with heading atan(2b/a) at t = 0."""
    a, b = 2.0, 1.5
    s = FigureEight(a, b, 25.0).sample(0.0)
    assert s.theta[0] == pytest.approx(math.atan(2 * b / a), abs=1e-14)
    assert s.v[0] == pytest.approx(2 * math.pi / 25.0 * math.hypot(a, 2 * b), rel=1e-14)


def test_line_and_reverse_and_sinusoid_closed_forms():
    t = np.linspace(0.0, 30.0, 301)
    s = Line(0.4, rotation=2.0).sample_grid(t)
    np.testing.assert_allclose(s.theta, 2.0, atol=1e-15)
    np.testing.assert_allclose(s.v, 0.4)
    back = Line(0.4, rotation=2.0, reverse=True).sample_grid(t)
    np.testing.assert_allclose(back.theta, 2.0 + math.pi, atol=1e-15)
    np.testing.assert_allclose(back.v, -0.4)
    np.testing.assert_allclose(back.p, s.p)  # the same path, driven backwards
    # a sine weave: the heading is ψ + atan(dy/dx) with dy/dx = A k cos(k x + φ)
    A, lam, phase, psi = 0.4, 3.0, 0.3, 0.9
    w = Sinusoid(0.5, A, lam, phase=phase, rotation=psi).sample_grid(t)
    k = 2 * math.pi / lam
    np.testing.assert_allclose(w.theta, psi + np.arctan(A * k * np.cos(k * 0.5 * t + phase)), atol=1e-13)


def test_spline_interpolates_and_is_c2_at_the_knots():
    path = ALL["spline-natural"]
    knots = path.times
    p = path.positions(knots)
    np.testing.assert_allclose(p[:, 0, 0], path.x, atol=1e-13)
    np.testing.assert_allclose(p[:, 0, 1], path.y, atol=1e-13)
    eps = 1e-9
    left, right = path.positions(knots[1:-1] - eps), path.positions(knots[1:-1] + eps)
    for k in range(3):  # p, ṗ, p̈ continuous
        np.testing.assert_allclose(left[:, k], right[:, k], atol=1e-6)
    np.testing.assert_allclose(path.positions(knots[[0, -1]])[:, 2], 0.0, atol=1e-12)  # natural ends


def test_periodic_spline_repeats_and_turns_once_per_lap():
    path = ALL["spline-periodic"]  # a loop around the origin, counter-clockwise
    t = np.linspace(0.0, 20.0, 2001)
    one, two = path.sample_grid(t), path.sample_grid(t + 20.0)
    np.testing.assert_allclose(two.p, one.p, atol=1e-12)
    np.testing.assert_allclose(two.theta - one.theta, 2 * math.pi, atol=1e-9)
    np.testing.assert_allclose(path.sample_grid(t + 200.0).theta - one.theta, 20 * math.pi, atol=1e-8)


@pytest.mark.parametrize("kwargs, match", [
    ({"times": [0.0, 1.0], "x": [0.0], "y": [0.0, 1.0]}, "`x` must have one entry per waypoint time"),
    ({"times": [0.0, 2.0, 1.0], "x": [0, 1, 2], "y": [0, 1, 2]}, r"`times` must be strictly increasing, got times\[1\]"),
    ({"times": [0.0], "x": [0.0], "y": [0.0]}, "at least 2 waypoints"),
    ({"times": [0.0, 1.0, 2.0], "x": [0, 1, 2], "y": [0, 1, 0], "boundary": "periodic"}, "must end where it starts"),
    ({"times": [0.0, 1.0], "x": [0, 1], "y": [0, 1], "boundary": "clamped"}, "`boundary` must be one of"),
    ({"times": [0.0, float("nan")], "x": [0, 1], "y": [0, 1]}, "`times` must be finite"),
])
def test_spline_refuses_bad_waypoints_naming_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SplinePath(**kwargs)


@pytest.mark.parametrize("cls, kwargs, match", [
    (Circle, {"radius": 0.0}, "`radius` must be > 0"),
    (Circle, {"speed": -1.0}, "`speed` must be > 0"),
    (Line, {"origin": (1.0,)}, "`origin` must be a finite pair"),
    (Lemniscate, {"period": float("inf")}, "`period` must be > 0"),
    (Sinusoid, {"wavelength": 0.0}, "`wavelength` must be > 0"),
    (Line, {"reverse": "yes"}, "`reverse` must be true or false"),
])
def test_paths_refuse_bad_parameters(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


def test_read_waypoints_from_csv(tmp_path):
    f = tmp_path / "route.csv"
    f.write_text("# a route\ny, time ,x\n0.0, 0, 0\n1.0, 5, 2\n\n0.5, 10, 4\n", encoding="utf-8")
    t, x, y = read_waypoints(f)
    np.testing.assert_array_equal(t, [0.0, 5.0, 10.0])
    np.testing.assert_array_equal(x, [0.0, 2.0, 4.0])
    np.testing.assert_array_equal(y, [0.0, 1.0, 0.5])
    SplinePath(t, x, y)  # usable as is


@pytest.mark.parametrize("text, match", [
    ("t,x\n0,0\n1,1\n", "line 1: the header must name the columns t, x, y; missing y"),
    ("t,x,y\n0,0,0\n1,abc,1\n", "line 3: column 'x' must be a number, got 'abc'"),
    ("t,x,y\n0,0,0\n1,1\n", "line 3: no value in column 'y'"),
    ("t,x,y\n0,0,0\n", "at least two waypoints"),
    ("t,x,y\n0,0,0\n1,inf,0\n", "line 3: column 'x' must be finite"),
    ("", "no header line"),
])
def test_read_waypoints_names_the_line_and_column(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=match):
        read_waypoints(f)


def test_read_waypoints_missing_file(tmp_path):
    with pytest.raises(ValueError, match="cannot read the waypoint file"):
        read_waypoints(tmp_path / "nope.csv")


def test_paths_pickle_and_rebuild_their_heading_table():
    path = ALL["figure8"]
    t = np.linspace(0.0, 60.0, 601)
    before = path.sample_grid(t).theta
    clone = pickle.loads(pickle.dumps(path))
    np.testing.assert_array_equal(clone.sample_grid(t).theta, before)


def test_registry_names_every_kind():
    assert set(PATHS) == {"circle", "figure8", "lemniscate", "line", "sinusoid", "spline"}
    assert all(cls.kind == name for name, cls in PATHS.items())


# ---------------------------------------------------------------------------- feasibility
ROBOT = RobotParams(viscous_v=1.0, viscous_omega=0.2, coulomb_v=0.5, coulomb_omega=0.1)


def test_feasibility_torque_of_a_circle_is_its_friction():
    """At constant speed and turn rate the wheels only fight friction: F = f_v(v), M = f_ω(ω)."""
    rep = feasibility(Circle(1.0, 0.5), 10.0, ROBOT, DriveLimits(grip=0.8, caster_share=0.2))
    f_v = 1.0 * 0.5 + 0.5 * math.tanh(0.5 / 0.01)
    f_w = 0.2 * 0.5 + 0.1 * math.tanh(0.5 / 0.01)
    np.testing.assert_allclose(rep.torque[:, 0], 0.025 * (f_v + f_w / 0.5), rtol=1e-10)
    np.testing.assert_allclose(rep.torque[:, 1], 0.025 * (f_v - f_w / 0.5), rtol=1e-10)
    normal = 0.8 * 10.0 * 9.81 / 2
    lateral = 10.0 * 0.5 * 0.5 / 2  # half the centripetal force m v ω per wheel
    np.testing.assert_allclose(rep.grip_used[:, 0], math.hypot(rep.torque[0, 0] / 0.05, lateral) / (0.8 * normal),
                               rtol=1e-10)
    np.testing.assert_allclose(rep.wheel_speed, [[(0.5 + 0.5 * 0.5) / 0.05, (0.5 - 0.5 * 0.5) / 0.05]] * rep.t.size)
    assert rep.feasible and rep.peaks()["speed"] == pytest.approx(0.5)


def test_feasibility_names_the_first_infeasible_time():
    """A sine weave y = A sin(k x) at u m/s along x turns at ω = u y''/(1 + y'²) (curvature × speed),
    fastest on its crests: the first sample of the control grid where |ω| > 1 rad/s is named."""
    A, lam, u = 0.5, 2.0, 1.0
    path = Sinusoid(u, A, lam)
    k = 2 * math.pi / lam
    t = np.arange(10001) * 1e-3
    slope, bend = A * k * np.cos(k * u * t), -A * k * k * np.sin(k * u * t)
    omega = u * bend / (1.0 + slope**2)
    first = t[np.argmax(np.abs(omega) > 1.0)]
    with pytest.raises(InfeasiblePathError, match=rf"at t = {first:.3f} s \|ω_d\| = .* exceeds 1 rad/s \(`max_yaw_rate`\)"):
        check_feasible(path, 10.0, ROBOT, DriveLimits(max_yaw_rate=1.0))
    rep = feasibility(path, 10.0, ROBOT, DriveLimits(max_yaw_rate=1.0, max_speed=1.2))
    # the speed u √(1 + y'²) exceeds 1.2 m/s first near the axis (t = 0), before the first crest's turn
    assert rep.violations[0].startswith("at t = 0.000 s |v_d|") and "|ω_d|" in rep.violations[1]


def test_feasibility_torque_limit_and_grip_are_named_as_configured():
    path = Circle(0.5, 1.5)  # 1.5 m/s on a 0.5 m circle: 4.5 m/s² sideways
    with pytest.raises(InfeasiblePathError, match=r"needs .* the friction μ N_w .*`plant.wheel_friction` μ = 0\.4"):
        check_feasible(path, 5.0, ROBOT, DriveLimits(grip=0.4), names={"grip": "plant.wheel_friction"})
    fast = Lemniscate(1.5, 6.0)
    with pytest.raises(InfeasiblePathError, match=r"wheel torque the path needs, .* exceeds `actuator.torque_limit`"):
        check_feasible(fast, 6.0, ROBOT, DriveLimits(torque_limit=0.5), names={"torque_limit": "actuator.torque_limit"})
    with pytest.raises(InfeasiblePathError, match=r"80% of `torque_limit`"):
        check_feasible(fast, 6.0, ROBOT, DriveLimits(torque_limit=2.0, torque_margin=0.2))


def test_feasibility_refuses_a_path_that_stops_and_reversing_when_not_allowed():
    stops = SplinePath([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0], boundary="not-a-knot")
    # x goes 0 → 1 → 1 → 0 along a line: it stops and turns back between t = 1 and 2
    with pytest.raises(InfeasiblePathError, match=r"the path \(nearly\) stops"):
        check_feasible(stops, 3.0, ROBOT)
    with pytest.raises(InfeasiblePathError, match=r"driven backwards .* reversing is not allowed"):
        check_feasible(Line(0.3, reverse=True), 2.0, ROBOT, DriveLimits(allow_reverse=False))
    check_feasible(Line(0.3, reverse=True), 2.0, ROBOT)  # reversing is supported by default


def test_drive_limits_validate():
    with pytest.raises(ValueError, match="`max_speed` must be > 0"):
        DriveLimits(max_speed=0.0)
    with pytest.raises(ValueError, match="`torque_margin` must lie in"):
        DriveLimits(torque_margin=1.0)


@pytest.mark.parametrize("name, said", [
    ("circle", {"ω_d = 0.314 rad/s": ("yaw_rate", "{:.3f}"), "needs 12.8 rad/s": ("wheel_speed", "{:.1f}"),
                "it needs 0.03 N·m": ("torque", "{:.2f}")}),
    ("lemniscate", {"|ω_d| up to 1.0 rad/s": ("yaw_rate", "{:.1f}"), "needs 16.5 rad/s": ("wheel_speed", "{:.1f}"),
                    "it needs 0.25 N·m": ("torque", "{:.2f}")}),
])
def test_the_shipped_plane_scenarios_say_what_their_paths_ask(name, said):
    """The numbers the scenario files' comments give are the feasibility check's, for the true robot."""
    from importlib import resources

    from fosmc.config import load_scenario
    from fosmc.problem import build_path, robots

    s = load_scenario(name)
    text = (resources.files("fosmc") / "scenarios" / f"{name}.toml").read_text(encoding="utf-8")
    peaks = feasibility(build_path(s.reference.path), s.time.final, robots([s])[1]).peaks()
    for phrase, (key, fmt) in said.items():
        assert phrase in text, phrase
        number = phrase.split("= ")[-1].split("to ")[-1].split("needs ")[-1].split()[0]
        assert fmt.format(peaks[key]) == number, (phrase, peaks[key])
    if name == "lemniscate":
        speed = feasibility(build_path(s.reference.path), s.time.final, robots([s])[1]).speed
        assert f"v_d {speed.min():.2f}–{speed.max():.2f} m/s" in text
