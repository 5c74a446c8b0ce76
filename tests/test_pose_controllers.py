"""The full-pose controllers checked by their own theory, and their closed loops on the model plant.

* Kanayama's kinematic loop: its small-error linearisation has the closed-form characteristic
  polynomial (s + K_x)(s² + |v|K_θ s + v²K_y) + ω²(s + |v|K_θ), and a unicycle driven by the
  shipped law follows the linear prediction to second order in the initial error;
* backstepping: on the nominal robot without disturbance, the Lyapunov function of docs/pose.md
  decreases along the run;
* the pose plant and the chart plant agree where both apply (|sin Θ| away from 0);
* each controller tracks a circle, a lemniscate and a reversing path on the mismatched robot.

(That a batch's runs are the runs alone, that both drivers give the same bits and the stop rules
are tested for every controller in tests/test_loop.py.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from fosmc.config import parse_scenario
from fosmc.kernels.kinematic import kanayama_batch, kanayama_rate
from fosmc.kernels.pose import N_MEAS, measurement_rows
from fosmc.paths import Circle, Lemniscate
from fosmc.pose import pose_error, reference_rows
from fosmc.robot import ChartY, DifferentialDrive, RobotParams
from fosmc.simulation import simulate

H = 1e-3


def scenario(path: dict, final: float, controller: str, *, nominal: bool = False, **fields):
    """A plane-path scenario; ``nominal``: the true robot is the nominal one (no mismatch, no friction,
    no disturbance, no torque limit), else the paper's mismatch, friction and a disturbance."""
    data = {"time": {"final": final}, "controllers": [controller], "reference": {"kind": "path", "path": path}}
    if not nominal:
        data |= {"mismatch": {"mass": 0.2, "inertia": 0.2, "wheel_radius": -0.02},
                 "friction": {"viscous_v": 1.0, "viscous_omega": 0.2, "coulomb_v": 0.5, "coulomb_omega": 0.1},
                 "disturbance": {"terms": [{"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5],
                                            "frequency": [0.16, 0.16, 0.16], "phase": [0.0, 1.5707963267948966, 0.0]}]},
                 "actuator": {"torque_limit": 3.0}}
    for key, value in fields.items():
        section, _, name = key.partition("__")
        data.setdefault(section, {})[name] = value
    return parse_scenario(data)


CIRCLE = {"kind": "circle", "radius": 1.0, "speed": 0.5, "rotation": -1.5707963267948966}
LEMNISCATE = {"kind": "lemniscate", "half_width": 1.5, "period": 20.0}
REVERSING = {"kind": "line", "speed": 0.3, "rotation": -2.0, "reverse": True}


def kinematic_velocity(pose, ref_row, gains):
    """ν_c of the shipped compiled law for one pose (3,) against one reference row (9,)."""
    meas = np.empty((1, N_MEAS))
    measurement_rows(np.array([pose], dtype=float), np.zeros((1, 2)), meas)
    out = np.empty((1, 2))
    kanayama_batch(meas, np.ascontiguousarray(ref_row[None]), np.array([gains], dtype=float), out)
    return out[0]


def error_dynamics(e, v_d, w_d, gains):
    """ė of Kanayama's pose error for a unicycle that moves exactly at ν_c(e) (a robot at the origin
    heading 0, the reference posture placed at e in its frame)."""
    ref = np.array([e[0], e[1], e[2], v_d, w_d, 0.0, 0.0, math.cos(e[2]), math.sin(e[2])])
    v, w = kinematic_velocity((0.0, 0.0, 0.0), ref, gains)
    return np.array([w * e[1] - v + v_d * math.cos(e[2]), -w * e[0] + v_d * math.sin(e[2]), w_d - w])


@pytest.mark.parametrize("v_d, w_d", [(0.5, 0.0), (0.5, 0.5), (0.8, -0.3), (-0.4, 0.2)],
                         ids=["line", "circle", "clockwise", "reversing"])
def test_kinematic_linearisation_has_the_closed_form_poles(v_d, w_d):
    gains = (2.0, 6.0, 3.0)
    K_x, K_y, K_th = gains
    J = np.empty((3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = 1e-6
        J[:, j] = (error_dynamics(d, v_d, w_d, gains) - error_dynamics(-d, v_d, w_d, gains)) / 2e-6
    a = abs(v_d)
    # det(sI − A) = (s + K_x)(s² + |v| K_θ s + v² K_y) + ω² (s + |v| K_θ)
    poly = np.polyadd(np.polymul([1.0, K_x], [1.0, a * K_th, v_d**2 * K_y]), np.polymul([w_d**2], [1.0, a * K_th]))
    want = np.sort_complex(np.roots(poly))
    got = np.sort_complex(np.linalg.eigvals(J))
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.all(want.real < 0)  # stable, reversing included (|v_d| in the heading term)


def test_unicycle_under_the_shipped_law_follows_the_linear_prediction():
    """Integrate the unicycle ẋ = v cos Θ, … with ν = ν_c(pose error) against a circle, from an
    error of size ε: the error follows expm(A t) e₀ up to O(ε²)."""
    gains = (2.0, 6.0, 3.0)
    path = Circle(1.0, 0.5)
    v_d, w_d = 0.5, 0.5
    K_x, K_y, K_th = gains
    A = np.array([[-K_x, w_d, 0.0], [-w_d, 0.0, v_d], [0.0, -v_d * K_y, -v_d * K_th]])
    gaps = []
    for eps in (1e-2, 5e-3):
        e0 = eps * np.array([1.0, -0.6, 0.8])
        s = path.sample(0.0)
        th = s.theta[0] - e0[2]
        c, sn = math.cos(th), math.sin(th)
        p = np.array([s.p[0, 0, 0] - (c * e0[0] - sn * e0[1]), s.p[0, 0, 1] - (sn * e0[0] + c * e0[1]), th])

        def f(t, q):
            v, w = kinematic_velocity(q, reference_rows(path.sample(t))[0], gains)
            return np.array([v * math.cos(q[2]), v * math.sin(q[2]), w])

        h, worst = 2e-3, 0.0
        for n in range(2000):
            t = n * h
            k1 = f(t, p)
            k2 = f(t + h / 2, p + h / 2 * k1)
            k3 = f(t + h / 2, p + h / 2 * k2)
            k4 = f(t + h, p + h * k3)
            p = p + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if (n + 1) % 100 == 0:
                ref = path.sample((n + 1) * h)
                e = pose_error(p, [ref.p[0, 0, 0], ref.p[0, 0, 1], ref.theta[0]])
                worst = max(worst, np.max(np.abs(e - expm(A * (n + 1) * h) @ e0)))
        gaps.append(worst / eps)
    assert gaps[0] < 0.05  # a few % of ε at ε = 1 cm
    assert gaps[1] < 0.6 * gaps[0]  # and the gap relative to ε shrinks like ε: second order


def test_kanayama_rate_is_the_derivative_of_the_law_along_the_motion():
    """ν̇_c of kernels.kinematic against a central difference of ν_c along a unicycle moving at (v, ω)."""
    path = Lemniscate(1.5, 20.0)
    gains = np.array([2.0, 6.0, 3.0])
    v, w = 0.4, -0.3
    q0 = np.array([0.1, -0.2, 0.9])

    def pose_at(t):  # the unicycle at constant ν from q0 at t = 1 s
        s = t - 1.0
        th = q0[2] + w * s
        return np.array([q0[0] + v / w * (math.sin(th) - math.sin(q0[2])),
                         q0[1] - v / w * (math.cos(th) - math.cos(q0[2])), th])

    def nu_c(t):
        return kinematic_velocity(pose_at(t), reference_rows(path.sample(t))[0], gains)

    d = 1e-5
    fd = (nu_c(1.0 + d) - nu_c(1.0 - d)) / (2 * d)
    ref = reference_rows(path.sample(1.0))
    e = pose_error(q0, ref[0, :3])
    got = kanayama_rate(e[0], e[1], math.sin(e[2]), math.cos(e[2]), v, w, ref, 0, gains)
    np.testing.assert_allclose(got, fd, rtol=1e-7, atol=1e-9)


def test_backstepping_lyapunov_function_decreases_on_the_nominal_robot():
    """V = ½(e_x² + e_y²) + (1 − cos e_θ)/K_y + (c/2)‖e_c‖², c = 2 max(1/(2 K_x k₄ᵥ), 1/(2 K_y K_θ v_min k₄ω)):
    V̇ ≤ 0 along the closed loop on the nominal robot without disturbance (docs/pose.md). Sampled at
    1 kHz with the torque held, V must still fall at every sample; the kinematic part alone does not."""
    K_x, K_y, K_th, K4 = 2.0, 6.0, 3.0, (8.0, 8.0)
    scn = scenario({"kind": "circle", "radius": 1.0, "speed": 0.5}, 10.0, "backstepping", nominal=True,
                   initial__offset=[0.3, -0.2, 0.4],
                   initial__velocity=[0.1, -0.2], backstepping__K4=list(K4),
                   backstepping__kinematic={"K_x": K_x, "K_y": K_y, "K_theta": K_th})
    out = simulate(scn, "backstepping", record=("pose_error", "e_nu"))
    assert out.all_success
    e, e_c = out.pose_error[:, 0], out.e_nu[:, 0]
    c = 2.0 * max(1 / (2 * K_x * K4[0]), 1 / (2 * K_y * K_th * 0.5 * K4[1]))
    V = 0.5 * (e[:, 0] ** 2 + e[:, 1] ** 2) + (1 - np.cos(e[:, 2])) / K_y + 0.5 * c * np.sum(e_c**2, axis=1)
    rises = np.diff(V)
    assert np.max(rises) <= 1e-9 * V[0]  # never up (here it falls at every sample)
    assert V[-1] < 1e-6 * V[0]  # and it goes to zero
    V_kinematic = V - 0.5 * c * np.sum(e_c**2, axis=1)
    assert np.max(np.diff(V_kinematic)) > 1e-5 * V[0]  # the e_c term is needed: the kinematic part alone rises


def test_pose_plant_is_the_chart_plant_where_both_apply():
    """Along a pose-task run on the nominal robot (no friction, no disturbance), the state satisfies the
    chart's reduced dynamics (2.6) M̄χ̈ + V̄χ̇ = TᵀBτ wherever |sin Θ| ≥ 0.3: χ̈ by central differences
    of χ̇ = [v sin Θ, ω], against ChartY.acceleration with the recorded torques. And for the same
    torques the pose map τ = (r_w/2)[F ± M/R] and the chart's τ = (TᵀB)⁻¹u agree for u = [F/sin Θ, M]."""
    nominal = RobotParams()
    scn = scenario(LEMNISCATE, 20.0, "backstepping", nominal=True, initial__offset=[0.1, 0.1, 0.2])
    out = simulate(scn, "backstepping", record=("x", "u", "tau", "tau_command"))
    x, tau = out.x[:, 0], out.tau[:, 0]
    chart = ChartY(nominal, min_abs_sin=1e-9)
    chi_dot = np.stack([x[:, 3] * np.sin(x[:, 2]), x[:, 4]], axis=1)
    # χ̈ at t_n from the samples around it: the torque held over [t_{n−1}, t_n) and [t_n, t_{n+1})
    # differs, so average the model's accelerations of the two periods
    chi_ddot_fd = (chi_dot[2:] - chi_dot[:-2]) / (2 * H)
    mid = np.abs(np.sin(x[1:-1, 2])) >= 0.3
    assert mid.mean() > 0.5  # the lemniscate spends most of its time there, the rest near sin Θ = 0
    model = 0.5 * (chart.acceleration(x[1:-1], tau[:-2]) + chart.acceleration(x[1:-1], tau[1:-1]))
    np.testing.assert_allclose(chi_ddot_fd[mid], model[mid], atol=2e-4 * np.max(np.abs(model[mid])))
    # the two torque maps
    u_pose, theta = out.u[:, 0], x[:, 2]
    ok = np.abs(np.sin(theta)) >= 0.3
    u_chart = np.stack([u_pose[:, 0] / np.sin(theta), u_pose[:, 1]], axis=1)[ok]
    np.testing.assert_allclose(chart.wheel_torques(theta[ok], u_chart), out.tau_command[:, 0][ok], rtol=1e-12,
                               atol=1e-14)


def test_pose_plant_is_the_chart_plant_at_random_states():
    """The (v, ω) model's χ̈ = [v̇ sin Θ + v ω cos Θ, ω̇] equals (2.6)'s for random states and torques."""
    rng = np.random.default_rng(7)
    robot = RobotParams(com_offset=0.05)
    plant, chart = DifferentialDrive(robot), ChartY(robot, min_abs_sin=1e-9)
    x = np.column_stack([rng.normal(size=50), rng.normal(size=50), rng.uniform(0.3, 2.8, 50), rng.normal(size=50),
                         rng.normal(size=50)])
    tau = rng.normal(size=(50, 2))
    xd = plant.rhs(0.0, x, tau)
    pose_chi_ddot = np.stack([xd[:, 3] * np.sin(x[:, 2]) + x[:, 3] * x[:, 4] * np.cos(x[:, 2]), xd[:, 4]], axis=1)
    np.testing.assert_allclose(pose_chi_ddot, chart.acceleration(x, tau), rtol=1e-10, atol=1e-12)


# ---------------------------------------------------------------------------- closed loops
@pytest.mark.parametrize("path", [CIRCLE, LEMNISCATE, REVERSING], ids=["circle", "lemniscate", "reversing"])
@pytest.mark.parametrize("name", ["kanayama_pd", "backstepping", "pose_fosmc"])
def test_each_controller_tracks_on_the_mismatched_disturbed_robot(name, path):
    """From 0.28 m and 0.3 rad off, at the section's default gains, on the mismatched robot with friction and
    a disturbance: within 5 cm and 0.1 rad after 10 s, reversing included (|v_d| in the heading term)."""
    scn = scenario(path, 15.0, name, initial__offset=[0.2, -0.2, 0.3], pose_fosmc__derivative={"initial": "caputo"})
    out = simulate(scn, name, record=("position_error", "pose_error"))
    assert out.all_success, out.message
    position, heading = out.position_error[:, 0], np.abs(out.pose_error[:, 0, 2])
    assert position[0] == pytest.approx(math.hypot(0.2, 0.2))
    assert np.max(position[10_000:]) < 0.05
    assert np.max(heading[10_000:]) < 0.1


# ---------------------------------------------------------------------------- pose_fosmc's ablations
def _circle_run(final=1.0):
    from fosmc.config import load_scenario

    return load_scenario("circle").replace({"time.final": final})


def test_delta0_is_pose_fosmc_with_q_zero_and_pi_infinite():
    """Δ = Qζ + r/(2π²) → 0 as Q → 0 and π → ∞: pose_fosmc so set (on the built controller; the schema
    wants Q > 0, π finite) is pose_fosmc_delta0, bit for bit; with Q = 0 alone it is the gain-matched Δ = 0."""
    from fosmc.controllers import build_controller

    scn = _circle_run()
    record = ("u", "r", "pose_error")
    limit = build_controller("pose_fosmc", scn)
    limit.Q = np.zeros_like(limit.Q)
    limit.attenuation = np.array([np.inf])  # 1/(2π²) = 0 exactly
    a, b = simulate(scn, limit, record=record), simulate(scn, "pose_fosmc_delta0", record=record)
    for key in record:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    q_zero = build_controller("pose_fosmc", scn)
    q_zero.Q = np.zeros_like(q_zero.Q)
    c, d = simulate(scn, q_zero, record=record), simulate(scn, "pose_fosmc_delta0_matched", record=record)
    for key in record:
        np.testing.assert_array_equal(c[key], d[key], err_msg=key)
    shipped = simulate(scn, "pose_fosmc", record=("u",))
    assert np.max(np.abs(shipped["u"] - b["u"])) > 1e-3 and np.max(np.abs(d["u"] - b["u"])) > 1e-3  # neither is trivial


def test_ablations_remove_their_piece_and_keep_the_rest():
    """no_nn: Ĥᵀξ ≡ 0; integer: D^{α+1}ζ ≡ 0 with r = e_ν + Aζ; each reads [pose_fosmc] and names itself."""
    from fosmc.controllers import CONTROLLERS, build_controller

    scn = _circle_run(0.5)
    no_nn = simulate(scn, "pose_fosmc_no_nn", record=("h_hat", "weight_norm"))
    assert np.all(no_nn["h_hat"] == 0.0) and np.all(no_nn["weight_norm"] == 0.0)
    integer = simulate(scn, "pose_fosmc_integer", record=("frac", "r", "e_nu", "zeta"))
    A = np.array(scn.pose_fosmc.A)
    assert np.all(integer["frac"] == 0.0)
    np.testing.assert_allclose(integer["r"], integer["e_nu"] + A * integer["zeta"], rtol=1e-13, atol=1e-15)
    for name in ("pose_fosmc_delta0", "pose_fosmc_delta0_matched", "pose_fosmc_integer", "pose_fosmc_no_nn"):
        spec = CONTROLLERS[name]
        assert (spec.section, spec.task, spec.gains) == ("pose_fosmc", "pose", CONTROLLERS["pose_fosmc"].gains)
        assert build_controller(name, scn).describe()["name"] == name
