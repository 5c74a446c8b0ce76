"""Every registered controller against the contract, and the control laws against their equations."""

import numpy as np
import pytest

from fosmc.config import Scenario, parse_scenario
from fosmc.controllers import CONTROLLERS, Measurement, build_controller, switching_function
from fosmc.controllers.ntsmc import NTSMC
from fosmc.controllers.proposed import FOSMC
from fosmc.robot import ChartY, RobotParams
from fosmc.simulation import simulate
from fosmc.trajectories import ReferenceSample

SHORT = {"time": {"final": 1.0}}


def scenario(**overrides) -> Scenario:
    data = {"time": {"final": 1.0}, "initial": {"error": [0.2, 0.2]}}
    for key, value in overrides.items():
        section, _, field = key.partition("__")
        data.setdefault(section, {})[field] = value
    return parse_scenario(data)


#: A plane-path scenario for the pose controllers (task "pose").
POSE = {"time": {"final": 1.0}, "reference": {"kind": "path", "path": {"kind": "lemniscate"}},
        "controllers": ["kanayama_pd"]}


def _inputs(name, B, rng):
    """A scenario, 40 measurements and reference samples of the controller's task."""
    if CONTROLLERS[name].task == "pose":
        from fosmc.paths import Lemniscate
        from fosmc.pose import PoseMeasurement, reference_rows

        s = parse_scenario(POSE)
        pose = np.column_stack([rng.normal(0, 0.2, B), rng.normal(0, 0.2, B), np.pi / 4 + rng.normal(0, 0.2, B)])
        meas = [PoseMeasurement(pose + 0.01 * k, np.full((B, 2), 0.05 * k)) for k in range(40)]
        rows = reference_rows(Lemniscate().sample_grid(np.arange(40) * 1e-3))
        return s, meas, [rows[k:k + 1] for k in range(40)]
    chi = np.column_stack([rng.normal(0, 0.2, B), np.pi / 2 + rng.normal(0, 0.2, B)])
    meas = [Measurement(chi + 0.01 * k, np.full((B, 2), 0.05 * k)) for k in range(40)]
    refs = [ReferenceSample(np.array([[0.0, np.pi / 2]]), np.array([[0.1, 0.0]]), np.array([[0.0, 0.01]]))] * 40
    return scenario(), meas, refs


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_contract(name):
    """Shapes, determinism, replay after init, and checkpoint/restore via state.copy()."""
    rng = np.random.default_rng(3)
    B = 3
    s, meas, refs = _inputs(name, B, rng)
    ctrl = build_controller(name, [s, s, s])
    assert ctrl.task == CONTROLLERS[name].task

    def run(state, start=0):
        out = []
        for k in range(start, 40):
            u, state = ctrl.step(k * ctrl.h, meas[k], refs[k], state)
            assert u.shape == (B, 2) and np.all(np.isfinite(u))
            out.append(u.copy())
        return np.array(out), state

    first, _ = run(ctrl.init(B, meas[0], refs[0]))
    again, _ = run(ctrl.init(B, meas[0], refs[0]))
    np.testing.assert_array_equal(first, again)
    # Checkpoint half way and resume from the copy: identical to the uninterrupted run.
    state = ctrl.init(B, meas[0], refs[0])
    for k in range(20):
        _, state = ctrl.step(k * ctrl.h, meas[k], refs[k], state)
    checkpoint = state.copy()
    tail_a, _ = run(state, 20)
    tail_b, _ = run(checkpoint, 20)
    np.testing.assert_array_equal(tail_a, tail_b)
    np.testing.assert_array_equal(tail_a, first[20:])
    for attr in ctrl.diagnostics:
        assert np.shape(getattr(state, attr))[0] == B
    assert ctrl.describe()["name"] == name


def test_registry_rejects_unknown():
    with pytest.raises(ValueError, match="`controller` must be one of .* got 'pid'"):
        build_controller("pid", Scenario())


def test_switching_functions():
    s = np.array([-1.0, -0.01, 0.0, 0.02, 3.0])
    np.testing.assert_array_equal(switching_function("sign")(s), np.sign(s))
    np.testing.assert_allclose(switching_function("sat", 0.05)(s), [-1, -0.2, 0, 0.4, 1])
    np.testing.assert_allclose(switching_function("tanh", 0.05)(s), np.tanh(s / 0.05))
    with pytest.raises(ValueError, match="`kind`"):
        switching_function("relay")


def test_fosmc_law_matches_equation_3_10():
    """u = Ĥᵀξ + P₁r + P₂ sign(r) + Qχ̄ + r/(2π²) with r = χ̄̇ + Aχ̄ (integer surface, Ĥ = 0 at start)."""
    ctrl = FOSMC(1e-3, A=(2.0, 3.0), P1=(5.0, 7.0), P2=(0.5, 0.25), Q=(11.0, 13.0), attenuation=0.7,
                 network=None, fractional=False)
    meas = Measurement(np.array([[0.1, 1.4]]), np.array([[0.2, -0.1]]))
    ref = ReferenceSample(np.array([[0.3, 1.5]]), np.array([[0.1, 0.05]]), np.zeros((1, 2)))
    u, state = ctrl.step(0.0, meas, ref, ctrl.init(1, meas, ref))
    e = ref.chi - meas.chi
    e_dot = ref.chi_dot - meas.chi_dot
    r = e_dot + np.array([2.0, 3.0]) * e
    expected = np.array([5.0, 7.0]) * r + np.array([0.5, 0.25]) * np.sign(r) + np.array([11.0, 13.0]) * e + r / (2 * 0.7**2)
    np.testing.assert_allclose(u, expected, rtol=1e-14)
    np.testing.assert_allclose(state.r, r, rtol=1e-14)
    # Δ = 0: the same without Qχ̄ + r/(2π²).
    ablation = FOSMC(1e-3, A=(2.0, 3.0), P1=(5.0, 7.0), P2=(0.5, 0.25), Q=(11.0, 13.0), attenuation=0.7,
                     network=None, fractional=False, delta=False)
    u0, _ = ablation.step(0.0, meas, ref, ablation.init(1, meas, ref))
    np.testing.assert_allclose(u0, np.array([5.0, 7.0]) * r + np.array([0.5, 0.25]) * np.sign(r), rtol=1e-14)


def test_fosmc_fractional_term_is_gl_of_the_error():
    """r − χ̄̇ − Aχ̄ equals the GL derivative of order α + 1 of the error history."""
    from fosmc.fractional import gl_derivative

    ctrl = FOSMC(1e-3, alpha=0.4, network=None, derivative_method="full")
    rng = np.random.default_rng(5)
    errors = np.cumsum(rng.normal(0, 1e-3, (50, 1, 2)), axis=0) + 0.1
    ref = ReferenceSample(np.zeros((1, 2)) + [0, 1.5], np.zeros((1, 2)), np.zeros((1, 2)))
    state = None
    frac = []
    for k in range(50):
        meas = Measurement(ref.chi - errors[k], np.zeros((1, 2)))
        state = state or ctrl.init(1, meas, ref)
        _, state = ctrl.step(k * 1e-3, meas, ref, state)
        frac.append(state.r - ctrl.A * errors[k])  # χ̄̇ = 0 here
    np.testing.assert_allclose(np.array(frac)[:, 0], gl_derivative(errors[:, 0], 1.4, 1e-3), rtol=1e-10, atol=1e-9)


def test_fosmc_rejects_bad_gains():
    with pytest.raises(ValueError, match="`alpha` must lie in \\(0, 1\\), got 1.0"):
        FOSMC(1e-3, alpha=1.0)
    with pytest.raises(ValueError, match="`P1` must be > 0"):
        FOSMC(1e-3, P1=(1.0, 0.0))
    with pytest.raises(ValueError, match="`attenuation` must be > 0"):
        FOSMC(1e-3, attenuation=-1)


def test_ntsmc_law_imposes_the_terminal_dynamics():
    """With the exact model, χ̄̈ = −β(q/p) sig(χ̄̇)^{2−p/q} − K sign(s) (Feng et al. 2002, eq. 7)."""
    params = RobotParams(com_offset=0.07)
    ctrl = NTSMC(1e-3, params, beta=(2.0, 3.0), p=5, q=3, gain=(0.4, 0.6))
    chart = ChartY(params)
    rng = np.random.default_rng(9)
    B = 6
    x = np.column_stack([np.zeros(B), rng.normal(0, 0.3, B), rng.uniform(0.8, 2.3, B), rng.normal(0, 0.4, B),
                         rng.normal(0, 0.4, B)])
    chi, chi_dot = chart.from_state(x)
    ref = ReferenceSample(chi + rng.normal(0, 0.1, (B, 2)), chi_dot + rng.normal(0, 0.1, (B, 2)), rng.normal(0, 0.2, (B, 2)))
    u, state = ctrl.step(0.0, Measurement(chi, chi_dot), ref, ctrl.init(B, Measurement(chi, chi_dot), ref))
    # Apply u through the exact chart dynamics (2.6) and read off χ̈.
    tau = chart.wheel_torques(chi[:, 1], u)
    from fosmc.robot import DifferentialDrive

    chi_ddot = DifferentialDrive(params).chart.acceleration(x, tau)
    e_dot = ref.chi_dot - chi_dot
    e = ref.chi - chi
    ratio = 5 / 3
    s = e + np.sign(e_dot) * np.abs(e_dot) ** ratio / np.array([2.0, 3.0])
    np.testing.assert_allclose(state.r, s, rtol=1e-13)
    expected_e_ddot = -np.array([2.0, 3.0]) / ratio * np.sign(e_dot) * np.abs(e_dot) ** (2 - ratio) - np.array([0.4, 0.6]) * np.sign(s)
    np.testing.assert_allclose(ref.chi_ddot - chi_ddot, expected_e_ddot, rtol=1e-10, atol=1e-12)


def test_ntsmc_rejects_bad_exponents():
    with pytest.raises(ValueError, match="`p/q` must lie in \\(1, 2\\)"):
        NTSMC(1e-3, p=7, q=3)
    with pytest.raises(ValueError, match="odd"):
        NTSMC(1e-3, p=4, q=3)


# ---------------------------------------------------------------------------- closed loop
NOMINAL = {"time": {"final": 8.0}, "initial": {"error": [0.2, 0.2]}, "actuator": {"torque_limit": 10.0},
           "controller": {"derivative": {"initial": "caputo"}}}


@pytest.mark.parametrize(
    "name, bound",
    [("ntsmc", 0.05), ("proposed", 0.025), ("proposed_delta0", 0.025), ("proposed_integer", 0.03), ("proposed_no_nn", 0.025)],
)
def test_each_controller_tracks_the_nominal_plant(name, bound):
    """No disturbance, no mismatch, no friction: L² (5.1) below a stated bound and small final error."""
    res = simulate(parse_scenario(NOMINAL), name)
    assert res.all_success
    from fosmc.metrics import l2_norm, max_abs

    l2 = l2_norm(res)[0]
    assert np.all(l2 < bound), l2
    assert np.all(max_abs(res, after=6.0)[0] < 1e-3)


def test_proposed_converges_under_disturbance_and_30_percent_mass_mismatch():
    data = dict(NOMINAL, mismatch={"mass": 0.3}, friction={"viscous_v": 1.0, "coulomb_v": 0.5},
                disturbance={"terms": [{"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]}]})
    res = simulate(parse_scenario(data), "proposed")
    from fosmc.metrics import max_abs

    assert res.all_success
    assert np.all(max_abs(res, after=5.0)[0] < 5e-3)


def test_fosmc_rejects_a_leakage_step_that_flips_the_weights():
    with pytest.raises(ValueError, match="`leakage` × `learning_rate` × h must be <= 1"):
        FOSMC(1e-3, learning_rate=100.0, leakage=20.0, network=None)
    FOSMC(1e-3, learning_rate=100.0, leakage=5.0, network=None)  # 0.5: fine


# ---------------------------------------------------------------------------- built from the Problem
def test_controllers_are_built_from_the_problem():
    """Issue 9.4: the nominal robot, the reference and h come from the Problem, not from rebuilt scenarios."""
    from fosmc.problem import Problem, robots
    from fosmc.trajectories import ConstantReference

    runs = [scenario(robot__mass=m) for m in (8.0, 12.0)]
    problem = Problem.from_scenarios(runs)
    ntsmc = build_controller("ntsmc", problem)
    assert ntsmc.nominal is problem.nominal and ntsmc.h == problem.h
    np.testing.assert_array_equal(robots(runs)[0].mass, [8.0, 12.0])
    np.testing.assert_array_equal(robots(runs)[1].mass, problem.plant.params.mass)
    # the old call form compiles the scenarios into the same problem
    assert build_controller("proposed", runs).describe() == build_controller("proposed", problem).describe()
    # a reference given to the Problem sets the network's input ranges
    own = Problem.from_scenarios(runs[0], reference=ConstantReference(0.3, 1.2))
    lower = build_controller("proposed", own).network.lower
    np.testing.assert_allclose(lower[4:6], [0.3 - 0.1, 1.2 - 0.1])  # χ_d: the constant ± the minimum 0.1
    assert not np.allclose(build_controller("proposed", runs[0]).network.lower[4:6], lower[4:6])


def test_a_batch_that_disagrees_on_a_structural_gain_is_refused_naming_it():
    with pytest.raises(ValueError, match="`controller.alpha` must be the same in every run of a batch"):
        build_controller("proposed", [scenario(), scenario(controller__alpha=0.5)])
    with pytest.raises(ValueError, match="`ntsmc.p` must be the same in every run of a batch"):
        build_controller("ntsmc", [scenario(), scenario(ntsmc__p=5, ntsmc__q=3)])
