"""The public one-sample loop: equal to simulate on fosmc's plant, and strict about its input."""

import numpy as np
import pytest

from fosmc import Tracker
from fosmc.config import load_scenario
from fosmc.problem import Problem
from fosmc.robot import SingularChartError
from fosmc.simulation import simulate
from fosmc.tracker import TimingError


def _short(name="paper", final=0.3):
    return load_scenario(name).replace({"time.final": final})


@pytest.mark.parametrize("controller", ["proposed", "ntsmc"])
def test_tracker_driving_the_model_plant_equals_simulate(controller):
    """Tracker + fosmc's plant rhs + RK4 under zero-order hold reproduces simulate to 1e-12."""
    scn = _short()
    expected = simulate(scn, controller, record=("x", "tau", "u"))
    problem = Problem.from_scenarios(scn)
    tracker = Tracker.from_problem(problem, controller)
    x = problem.x0.copy()
    h, plant, integrator, dist = problem.h, problem.plant, problem.integrator, problem.disturbance
    states, torques = [], []
    for n in range(problem.n_steps + 1):
        t = n * h
        y, th, v, w = x[0, 1], x[0, 2], x[0, 3], x[0, 4]
        if n == 0:
            tracker.init(y, th, v * np.sin(th), w)
        tau_r, tau_l = tracker.step(t, y, th, v * np.sin(th), w)
        assert isinstance(tau_r, float)
        states.append(x[0].copy())
        torques.append((tau_r, tau_l))
        if n == problem.n_steps:
            break
        held = plant.held(np.array([[tau_r, tau_l]]))
        x = integrator.step(lambda s, z: held(s, z, dist(s)), t, x, h)
    np.testing.assert_allclose(np.array(states), expected["x"][:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(torques), expected["tau"][:, 0], rtol=0, atol=1e-12)


def test_tracker_applies_the_torque_limit_and_batches():
    scn = _short()
    tracker = Tracker.from_scenario(scn, "proposed")
    # A large initial error makes the controller ask for more than the 10 N·m limit.
    tracker.init(np.array([0.0, 0.5]), np.array([1.2, 1.6]), np.zeros(2), np.zeros(2))
    tau_r, tau_l = tracker.step(0.0, np.array([0.0, 0.5]), np.array([1.2, 1.6]), np.zeros(2), np.zeros(2))
    assert tau_r.shape == (2,) and tau_l.shape == (2,)
    assert np.all(np.abs(tracker.tau) <= 10.0 + 1e-15)
    assert np.max(np.abs(tracker.tau_command)) > 10.0
    np.testing.assert_array_equal(np.clip(tracker.tau_command, -10, 10), tracker.tau)


def test_tracker_refuses_step_before_init():
    tracker = Tracker.from_scenario(_short(), "ntsmc")
    with pytest.raises(RuntimeError, match="before Tracker.init"):
        tracker.step(0.0, 0.0, 1.2, 0.0, 0.0)


def test_tracker_shape_errors():
    tracker = Tracker.from_scenario(_short(), "ntsmc")
    with pytest.raises(ValueError, match="share one shape"):
        tracker.init(np.array([0.0, 1.2]), 1.2, 0.0, 0.0)  # a flat [y, Θ] given as y
    with pytest.raises(ValueError, match=r"scalar or a \(B,\) array"):
        tracker.init(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="`batch`"):
        tracker.init(np.zeros(2), np.full(2, 1.2), np.zeros(2), np.zeros(2), batch=1)
    tracker.init(0.0, 1.2, 0.0, 0.0)
    with pytest.raises(ValueError, match="flat \\[y, Θ\\] is not two robots"):
        tracker.step(0.0, np.array([0.0, 1.2]), np.array([0.0, 1.2]), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="`y_dot` must be finite"):
        tracker.step(0.0, 0.0, 1.2, np.nan, 0.0)
    assert tracker.sample == 0  # nothing was consumed by the refused calls
    tracker.step(0.0, 0.0, 1.2, 0.0, 0.0)
    assert tracker.sample == 1


def test_tracker_rate_checks():
    tracker = Tracker.from_scenario(_short(), "proposed")
    h = tracker.h
    tracker.init(0.0, 1.2, 0.0, 0.0, t0=5.0)
    tracker.step(5.0, 0.0, 1.2, 0.0, 0.0)
    tracker.step(5.0 + h + 0.2 * h, 0.0, 1.2, 0.0, 0.0)  # within the quarter-period jitter band: used as sample 1
    with pytest.raises(TimingError, match="not sample 2"):
        tracker.step(5.0 + 3 * h, 0.0, 1.2, 0.0, 0.0)  # a missed sample
    with pytest.raises(TimingError, match="not sample 2"):
        tracker.step(5.0 + h, 0.0, 1.2, 0.0, 0.0)  # the same sample twice
    tracker.step(5.0 + 2 * h, 0.0, 1.2, 0.0, 0.0)  # the loop goes on after a refused call
    assert tracker.sample == 3


def test_tracker_singular_band():
    tracker = Tracker.from_scenario(_short(), "proposed")
    with pytest.raises(SingularChartError, match="singular band"):
        tracker.init(0.0, 0.01, 0.0, 0.0)
    tracker.init(0.0, 1.2, 0.0, 0.0)
    with pytest.raises(SingularChartError, match="run 1"):
        Tracker.from_scenario(_short(), "proposed").init(np.zeros(2), np.array([1.0, np.pi + 0.02]), np.zeros(2),
                                                          np.zeros(2))
    with pytest.raises(SingularChartError, match="singular band"):
        tracker.step(0.0, 0.0, -0.03, 0.0, 0.0)


def test_tracker_checks_its_parts():
    problem = Problem.from_scenarios(_short())
    tracker = Tracker.from_problem(problem, "ntsmc")
    with pytest.raises(ValueError, match="differs from the controller"):
        Tracker(tracker.controller, problem.nominal, problem.reference, 2e-3)
    with pytest.raises(TypeError, match="must be a Controller"):
        Tracker("ntsmc", problem.nominal, problem.reference, 1e-3)
    with pytest.raises(ValueError, match="`jitter`"):
        Tracker(tracker.controller, problem.nominal, problem.reference, 1e-3, jitter=0.5)


# ---------------------------------------------------------------------------- bad input (issue 16 §4)
def _drive(tracker, steps, *, poison_at=None):
    """Drive ``tracker`` on a fixed measurement sequence; at ``poison_at`` first try a NaN through step_arrays."""
    tracker.init(0.0, 1.2, 0.0, 0.0)
    out = []
    for n in range(steps):
        chi = np.array([[0.01 * n, 1.2 + 0.001 * n]])
        chi_dot = np.array([[0.1, -0.02]])
        if n == poison_at:
            bad = chi.copy()
            bad[0, 0] = np.nan
            with pytest.raises(ValueError, match="`chi` must be finite.*state is unchanged"):
                tracker.step_arrays(n * tracker.h, bad, chi_dot)
            with pytest.raises(ValueError, match="`chi_dot` must be finite"):
                tracker.step_arrays(n * tracker.h, chi, np.array([[np.inf, 0.0]]))
        out.append(tracker.step_arrays(n * tracker.h, chi, chi_dot).copy())
    return np.array(out), tracker.state


@pytest.mark.parametrize("controller", ["proposed", "ntsmc"])
def test_a_nan_through_step_arrays_is_refused_and_changes_nothing(controller):
    """The next valid steps equal those of a fresh replay that never saw the NaN, bit for bit."""
    fresh, _ = _drive(Tracker.from_scenario(_short(), controller), 40)
    poisoned, _ = _drive(Tracker.from_scenario(_short(), controller), 40, poison_at=17)
    assert np.all(np.isfinite(poisoned)) and np.array_equal(poisoned, fresh)


def test_step_arrays_takes_array_likes_of_numbers_only():
    tracker = Tracker.from_scenario(_short(), "ntsmc")
    tracker.init(0.0, 1.2, 0.0, 0.0)
    tau = tracker.step_arrays(0.0, [[0.0, 1.2]], [[0.0, 0.0]])  # a list is fine
    assert tau.shape == (1, 2) and np.all(np.isfinite(tau))
    for bad in ([["0", "1.2"]], np.array([[True, False]]), [[0.0]], "chi"):
        with pytest.raises(ValueError, match="`chi`"):
            tracker.step_arrays(tracker.h, bad, [[0.0, 0.0]])
    assert tracker.sample == 1


def test_api_errors_name_the_argument():
    from decimal import Decimal
    from fractions import Fraction

    problem = Problem.from_scenarios(_short())
    tracker = Tracker.from_problem(problem, "ntsmc")
    with pytest.raises(TypeError, match="`reference` must be a fosmc.trajectories.Reference"):
        Tracker(tracker.controller, problem.nominal, None, 1e-3)
    for limit in ("ten", True, [1.0, "2"]):
        with pytest.raises(ValueError, match="`torque_limit` must be a number"):
            Tracker(tracker.controller, problem.nominal, problem.reference, 1e-3, torque_limit=limit)
    for bad in ("0", True, Decimal("0.1"), Fraction(1, 10), None, [0.0, "1"], np.array(["0.1"])):
        with pytest.raises(ValueError, match="`y` must be a number or an array of numbers"):
            tracker.init(bad, 1.2, 0.0, 0.0)
    for t0 in (1e300, -1e300, 1e15):  # floats there are too coarse to count 1 kHz samples
        with pytest.raises(ValueError, match="`t0` .* too large"):
            tracker.init(0.0, 1.2, 0.0, 0.0, t0=t0)
    tracker.init(0.0, 1.2, 0.0, 0.0, t0=1.7e9)  # a Unix time is fine: floats there are 2.4e-7 s apart
    with pytest.raises(ValueError, match="`t` must be the sample time in s"):
        tracker.step(True, 0.0, 1.2, 0.0, 0.0)
    with pytest.raises(ValueError, match="`t0` must be a finite time"):
        tracker.init(0.0, 1.2, 0.0, 0.0, t0=False)



# ---------------------------------------------------------------------------- a plane path (PoseTracker)
@pytest.mark.parametrize("controller", ["kanayama_pd", "backstepping", "pose_fosmc"])
def test_pose_tracker_on_the_model_plant_gives_simulates_bits(controller):
    """PoseTracker + the model plant's RK4 with τ_d at its stage times gives simulate's torques bit for bit."""
    from fosmc.kernels import plant as kp
    from fosmc.loop.tables import BlockTables
    from fosmc.tracker import PoseTracker

    scn = _short("lemniscate", 0.6)
    expected = simulate(scn, controller, record=("x", "tau"))
    problem = Problem.from_scenarios(scn)
    tracker = Tracker.from_scenario(scn, controller)  # a plane path: the Tracker builder gives a PoseTracker
    assert isinstance(tracker, PoseTracker)
    x, pp = problem.x0.copy(), problem.plant.kernel_constants(1)
    tables = BlockTables(problem, 1)
    torques = []
    for n0 in range(0, problem.n_steps + 1, 512):
        nb = min(512, problem.n_steps + 1 - n0)
        _, dist, _ = tables.block(n0, nb)
        for i in range(nb):
            n = n0 + i
            if n == 0:
                tracker.init(*map(float, x[0]))
            tau = tracker.step(n * problem.h, *map(float, x[0]))
            assert isinstance(tau[0], float)
            torques.append(tau)
            if n == problem.n_steps:
                break
            kp.rk4_batch(x, np.array([tau]), pp, dist[:, i], True, problem.h, 1)
    np.testing.assert_array_equal(np.array(torques), expected.tau[:, 0])
    np.testing.assert_array_equal(x[0], expected.x[-1, 0])


def test_pose_tracker_velocity_mode_steers_a_velocity_commanded_robot_onto_the_path():
    """The cmd_vel mode: a unicycle that moves exactly at the commanded (v_c, ω_c), as a robot whose motor
    drivers hold velocities does, converges onto the lemniscate from 0.3 m and 0.3 rad off."""
    from fosmc.tracker import PoseTracker

    tracker = PoseTracker.from_scenario("lemniscate", "backstepping")
    s = tracker.path.sample(0.0)
    x, y, th = s.p[0, 0, 0], s.p[0, 0, 1] - 0.3, s.theta[0] + 0.3
    v = w = 0.0
    tracker.init(x, y, th, v, w)
    h = tracker.h
    for n in range(12_000):
        v, w = tracker.velocity(n * h, x, y, th, v, w)
        x, y, th = x + h * v * np.cos(th), y + h * v * np.sin(th), th + h * w  # the drivers hold ν = ν_c
    ref = tracker.path.sample(12_000 * h)
    assert np.hypot(ref.p[0, 0, 0] - x, ref.p[0, 0, 1] - y) < 0.005
    np.testing.assert_allclose(tracker.nu_c[0], [v, w])


def test_pose_tracker_refuses_what_it_cannot_use():
    from fosmc.tracker import PoseTracker

    tracker = PoseTracker.from_scenario("circle", "pose_fosmc")
    with pytest.raises(RuntimeError, match="before init"):
        tracker.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    tracker.init(0.0, -1.5, 0.0, 0.0, 0.0)
    with pytest.raises(TimingError, match="not sample 0"):
        tracker.step(0.01, 0.0, -1.5, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="`v` must be a number"):
        tracker.step(0.0, 0.0, -1.5, 0.0, "fast", 0.0)
    with pytest.raises(ValueError, match="must share one shape"):
        tracker.step(0.0, np.zeros(2), -1.5, 0.0, 0.0, 0.0)
    assert tracker.sample == 0  # nothing refused moved the loop on
    with pytest.raises(ValueError, match="solves the chart task"):
        PoseTracker(Tracker.from_scenario("paper", "proposed").controller, tracker.nominal, tracker.path, 1e-3)
    with pytest.raises(ValueError, match="follows a plane path"):
        PoseTracker.from_scenario("paper", "proposed")
