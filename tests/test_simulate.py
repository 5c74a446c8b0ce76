"""The closed loop: integrators agree, the grid converges, failures stop cleanly, batches equal singles."""

import json

import numpy as np
import pytest

from fosmc.config import apply_overrides, load_scenario, parse_scenario
from fosmc.metrics import l2_norm
from fosmc.problem import Problem, batch_key
from fosmc.result import Result
from fosmc.simulation import SimulationError, simulate

BASE = {
    "time": {"final": 3.0},
    "initial": {"error": [0.2, 0.15], "error_rate": [0.05, -0.05]},
    "mismatch": {"mass": 0.2},
    "friction": {"viscous_v": 1.0, "coulomb_v": 0.3, "viscous_omega": 0.2},
    "actuator": {"torque_limit": 10.0},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]},
        {"kind": "noise", "std": [0.2, 0.2, 0.1], "cutoff": 5.0},
    ]},
    "controller": {"derivative": {"initial": "caputo"}, "switching": {"kind": "tanh", "boundary": 0.05}},
    "ntsmc": {"switching": {"kind": "tanh", "boundary": 0.05}},
}


def scenario(**changes):
    return apply_overrides(parse_scenario(BASE), changes) if changes else parse_scenario(BASE)


def test_series_shapes_and_identities():
    res = simulate(scenario(), "proposed")
    n_t = 3001
    assert res.t.shape == (n_t,) and res.batch_size == 1 and res.all_success
    assert res.x.shape == (n_t, 1, 5) and res.error.shape == (n_t, 1, 2) and res.tau_d.shape == (n_t, 1, 3)
    np.testing.assert_allclose(res.error, res.chi_d - res.chi, rtol=0, atol=0)
    np.testing.assert_allclose(res.chi[..., 0], res.x[..., 1])
    np.testing.assert_allclose(res.chi_dot[..., 0], res.x[..., 3] * np.sin(res.x[..., 2]))
    assert np.all(np.abs(res.tau) <= 10.0)
    # Initial errors are the scenario's.
    np.testing.assert_allclose(res.error[0, 0], [0.2, 0.15], atol=1e-12)
    np.testing.assert_allclose(res.error_rate[0, 0], [0.05, -0.05], atol=1e-12)
    # x follows ẋ = ẏ cot Θ (the constraint), integrated along the run.
    x_dot = np.gradient(res.x[:, 0, 0], res.t)
    y_dot_cot = res.chi_dot[:, 0, 0] / np.tan(res.x[:, 0, 2])
    np.testing.assert_allclose(x_dot[5:-5], y_dot_cot[5:-5], atol=2e-3)


def test_record_subset_and_every():
    res = simulate(scenario(), "ntsmc", record=("error", "tau"), every=10)
    assert set(res.series) == {"error", "tau"}
    assert res.t.shape == (301,) and res.dt == pytest.approx(0.01)
    full = simulate(scenario(), "ntsmc", record=("error",))
    np.testing.assert_array_equal(res.error, full.error[::10])
    with pytest.raises(ValueError, match="`record` names an unknown series 'weight_norm'"):
        simulate(scenario(), "ntsmc", record=("weight_norm",))


def test_rk4_agrees_with_rk45():
    """Fixed-step RK4 at h = 1 ms against scipy's adaptive RK45 (the paper's ODE45) at tight tolerance."""
    s = scenario(**{"time.final": 1.0})
    a = simulate(s, "proposed")
    b = simulate(apply_overrides(s, {"time.integrator": "rk45"}), "proposed")
    assert b.metadata["integrator"]["name"] == "rk45"
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)
    np.testing.assert_allclose(l2_norm(a), l2_norm(b), rtol=1e-6)


def test_rk45_runs_are_independent_of_the_batch():
    """RK45 adapts its steps per run: a run gives the same bits alone or in a batch."""
    a = scenario(**{"time.final": 0.05, "time.integrator": "rk45"})
    b = apply_overrides(a, {"mismatch.mass": 0.5, "initial.error": [0.25, -0.1], "seed": 4})
    batch = simulate([a, b], "ntsmc", record=("x",))
    for k, run in enumerate((a, b)):
        np.testing.assert_array_equal(batch.x[:, k], simulate(run, "ntsmc", record=("x",)).x[:, 0])


def test_rk4_substeps_converge():
    s = scenario(**{"time.final": 1.0})
    one = simulate(s, "ntsmc", record=("x",)).x
    two = simulate(apply_overrides(s, {"time.substeps": 2}), "ntsmc", record=("x",)).x
    four = simulate(apply_overrides(s, {"time.substeps": 4}), "ntsmc", record=("x",)).x
    # Fourth order: halving the step shrinks the difference about 16-fold.
    ratio = np.abs(one - two).max() / np.abs(two - four).max()
    assert 8 < ratio < 32


@pytest.mark.parametrize("name", ["ntsmc", "proposed", "proposed_delta0"])
def test_halving_the_control_period_changes_l2_by_less_than_2_percent(name):
    s = scenario(**{"controller.switching.kind": "tanh", "ntsmc.switching.kind": "tanh"})
    a = l2_norm(simulate(s, name, record=("error",)))
    b = l2_norm(simulate(apply_overrides(s, {"time.step": 5e-4}), name, record=("error",)))
    np.testing.assert_array_less(np.abs(a - b) / b, 0.02)


def test_divergent_run_stops_with_a_message_and_others_continue():
    # A run pushed by an 80 N load that its 0.5 N·m wheels (20 N) cannot resist drifts away.
    data = dict(BASE, disturbance={"terms": BASE["disturbance"]["terms"] + [{"kind": "step", "amplitude": [0.0, 0.0, 0.0]}]})
    good = parse_scenario(data)
    bad = apply_overrides(good, {"disturbance.terms.2.amplitude": [0.0, 80.0, 0.0], "actuator.torque_limit": 0.5})
    assert batch_key(good) == batch_key(bad)
    res = simulate([good, bad], "proposed")
    assert res.success.tolist() == [True, False]
    assert "tracking error |χ̄_y|" in res.message[1] and "exceeded the bound 5 m" in res.message[1]
    assert "stopped at t = " in res.message[1]
    stop = int(np.argmax(np.isnan(res.error[:, 1, 0])))
    assert stop > 0 and np.all(np.isnan(res.error[stop:, 1])) and np.all(np.isfinite(res.error[:stop, 1]))
    single = simulate(good, "proposed")
    np.testing.assert_allclose(res.error[:, 0], single.error[:, 0], rtol=0, atol=1e-9)
    with pytest.raises(SimulationError, match="run 0 stopped at t = "):
        simulate(bad, "proposed", throw=True)


def test_heading_entering_the_singular_band_stops_the_run():
    """A 5 N·m yaw load that 0.05 N·m wheels cannot resist turns the robot onto sin Θ ≈ 0."""
    data = dict(BASE, disturbance={"terms": [{"kind": "step", "amplitude": [0.0, 0.0, 5.0]}]})
    s = apply_overrides(parse_scenario(data), {"initial.error": [0.0, 1.45], "actuator.torque_limit": 0.05})
    res = simulate(s, "proposed")
    assert not res.success[0]
    assert "singular band |sin Θ| < 0.05" in res.message[0] and "heading Θ = " in res.message[0]
    last = int(np.argmax(np.isnan(res.x[:, 0, 2]))) - 1
    assert last > 0 and abs(np.sin(res.x[last, 0, 2])) >= 0.05  # nothing past the band is recorded


def test_initial_state_in_the_singular_band_is_rejected():
    with pytest.raises(ValueError, match="singular band"):
        Problem.from_scenarios(apply_overrides(scenario(), {"initial.error": [0.0, 1.55]}))


def test_singular_reference_is_rejected_when_the_scenario_is_built():
    data = dict(BASE, reference={"kind": "sinusoid", "y": {"amplitude": [1.0], "frequency": [0.1]},
                                 "theta": {"offset": 1.5707963, "amplitude": [1.5], "frequency": [0.1]}})
    with pytest.raises(ValueError, match=r"at t = .* s"):
        Problem.from_scenarios(parse_scenario(data))


def test_batch_equals_single_runs():
    """B runs with different plants, gains, disturbances and initial errors in one call equal B single calls."""
    runs = [
        scenario(),
        scenario(**{"mismatch.mass": -0.1, "controller.P1": [30.0, 12.0], "initial.error": [0.1, -0.2], "seed": 7}),
        scenario(**{"friction.viscous_v": 2.0, "disturbance.terms.0.amplitude": [0.5, 2.0, 0.1], "seed": 11}),
    ]
    for name in ("proposed", "ntsmc"):
        batch = simulate(runs, name)
        for b, run in enumerate(runs):
            single = simulate(run, name)
            for key in ("x", "u", "tau", "error", "r"):
                # Bit for bit: no reduction in the loop depends on the batch size.
                np.testing.assert_array_equal(batch[key][:, b], single[key][:, 0], err_msg=key)


def test_batches_must_share_their_structure():
    with pytest.raises(ValueError, match="`controller.alpha` must be the same in every run of a batch"):
        simulate([scenario(), scenario(**{"controller.alpha": 0.7})], "proposed")


def test_replay_is_identical_and_seeds_matter():
    a = simulate(scenario(), "proposed", record=("x",))
    b = simulate(scenario(), "proposed", record=("x",))
    np.testing.assert_array_equal(a.x, b.x)
    c = simulate(scenario(seed=99), "proposed", record=("x",))
    assert np.abs(a.x - c.x).max() > 0  # a different noise realisation


def test_sensor_noise_reaches_the_controller_only():
    """The controller acts on noisy measurements; the recorded χ and χ̄ are the true ones."""
    s = scenario(**{"sensor.noise_chi": [0.001, 0.001], "sensor.noise_chi_dot": [0.01, 0.01]})
    res = simulate(s, "ntsmc")
    quiet = simulate(scenario(), "ntsmc")
    assert np.abs(res.u[0] - quiet.u[0]).max() > 0  # the noise is in the first command already
    np.testing.assert_array_equal(res.chi[0], quiet.chi[0])  # same true start, no noise in the record
    # Recorded errors follow the true state exactly: χ̄ = χ_d − [y, Θ] of the plant state.
    np.testing.assert_array_equal(res.error, res.chi_d - res.x[..., 1:3])
    # With noise the first command is off by about the gains times the noise, not more.
    assert np.abs(res.u[0] - quiet.u[0]).max() < 1.0


def test_result_save_load_and_pandas(tmp_path):
    res = simulate(scenario(**{"time.final": 0.5}), "proposed")
    path = res.save(tmp_path / "run")
    assert path.suffix == ".npz" and (tmp_path / "run.json").exists()
    back = Result.load(tmp_path / "run")
    assert back.controller == "proposed" and back.message == res.message
    for name in res.series:
        np.testing.assert_array_equal(back[name], res[name])
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["metadata"]["runs"][0]["controller"]["derivative"]["initial"] == "caputo"
    assert meta["metadata"]["fosmc_version"]
    df = res.to_pandas()
    assert len(df) == res.t.shape[0] and df.index.name == "t (s)"
    np.testing.assert_array_equal(df.index.to_numpy(), res.t)
    assert {"error_y (m)", "error_theta (rad)", "tau_right (N·m)", "tau_left (N·m)", "x_x (m)",
            "weight_norm (N | N·m)"} <= set(df.columns)
    np.testing.assert_array_equal(df["error_y (m)"].to_numpy(), res.error[:, 0, 0])


def test_result_run_accepts_negative_indices_and_save_keeps_dotted_stems(tmp_path):
    res = simulate([scenario(**{"time.final": 0.1}), scenario(**{"time.final": 0.1, "seed": 9})], "ntsmc",
                   record=("error",))
    np.testing.assert_array_equal(res.run(-1).error[:, 0], res.error[:, 1])
    with pytest.raises(IndexError, match="`index` must lie in"):
        res.run(2)
    path = res.save(tmp_path / "alpha_0.5")
    assert path.name == "alpha_0.5.npz" and (tmp_path / "alpha_0.5.json").exists()
    np.testing.assert_array_equal(Result.load(tmp_path / "alpha_0.5").error, res.error)


def test_batch_key_separates_what_a_batch_cannot_share():
    step = dict(BASE, disturbance={"terms": [{"kind": "step", "amplitude": [1.0, 0.0, 0.0], "start": 1.0}]})
    a = parse_scenario(step)
    assert batch_key(a) != batch_key(apply_overrides(a, {"disturbance.terms.0.start": 2.0}))
    assert batch_key(a) == batch_key(apply_overrides(a, {"disturbance.terms.0.amplitude": [3.0, 0.0, 0.0]}))
    noise = parse_scenario(BASE)
    assert batch_key(noise) != batch_key(apply_overrides(noise, {"disturbance.terms.1.cutoff": 2.0}))
    random = apply_overrides(noise, {"controller.network.layout": "random"})
    assert batch_key(random) != batch_key(apply_overrides(random, {"seed": 1}))  # the centres come from the seed
    assert batch_key(noise) == batch_key(apply_overrides(noise, {"seed": 1}))


def test_a_run_rk45_cannot_advance_stops_alone():
    from fosmc.integrators import RK45

    class Failing(RK45):
        """RK45 that gives up on run 1 from t = 0.02 s on (as solve_ivp does on a stiff blow-up)."""

        def step(self, fun, t, x, h):
            out = super().step(fun, t, x, h)
            if t >= 0.02:
                out[1] = np.nan
                self.failures.setdefault(1, "RK45 failed: step size became too small")
            return out

    s = scenario(**{"time.final": 0.05, "time.integrator": "rk45"})
    problem = Problem.from_scenarios([s, s])
    problem = Problem(**{**problem.__dict__, "integrator": Failing()})
    res = simulate(problem, "ntsmc", record=("x",))
    assert res.success.tolist() == [True, False]
    assert "RK45 failed: step size became too small" in res.message[1]
    assert np.all(np.isfinite(res.x[:, 0]))


def test_threads_give_the_same_bits_and_a_run_alone_the_same_as_in_a_batch():
    """simulate(threads=k) shares the runs among numba threads; each run is one run_block, so
    its bits depend neither on the thread count nor on the other runs (per-run masses,
    friction, disturbance phases and frequencies, seeds: a Monte Carlo batch)."""
    from fosmc.config import load_scenario
    from fosmc.experiments.engine.montecarlo import run_scenario

    base = load_scenario("paper").replace({"time.final": 0.3})
    runs = [run_scenario(base, 3, k)[0] for k in range(5)]
    for name in ("proposed", "ntsmc"):
        one_thread = simulate(runs, name, threads=1)
        two_threads = simulate(runs, name, threads=2)
        alone = simulate(runs[3], name)
        assert one_thread.all_success
        for key, values in one_thread.series.items():
            np.testing.assert_array_equal(two_threads.series[key], values, err_msg=key)
            np.testing.assert_array_equal(alone.series[key][:, 0], values[:, 3], err_msg=key)
    for bad in (0, 1.5, True, 10**6):
        with pytest.raises(ValueError, match="`threads` must be an integer from 1 to"):
            simulate(runs[0], "ntsmc", threads=bad)



def test_simulate_takes_a_shipped_name_and_refuses_what_is_not_a_scenario():
    named = simulate("paper", "ntsmc", record=("error",), every=1000)  # as Tracker.from_scenario("paper") takes it
    loaded = simulate(load_scenario("paper"), "ntsmc", record=("error",), every=1000)
    assert named.success[0] and np.array_equal(named["error"], loaded["error"])
    for bad, what in ((None, "NoneType"), (42, "int"), (["paper"], "str")):
        with pytest.raises(TypeError, match=f"`scenario`.*{what}"):
            simulate(bad, "ntsmc")
