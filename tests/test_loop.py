"""fosmc.loop: one sequence over a plant protocol — the Python-level driver and the compiled
fast path give the same bits; every stop reason has one message; the plants follow the protocol."""

import numpy as np
import pytest

from fosmc.config import apply_overrides, load_scenario, parse_scenario
from fosmc.controllers import CONTROLLERS, Controller, build_controller
from fosmc.kernels.stops import Stop
from fosmc.loop import stops
from fosmc.loop.protocol import Plant
from fosmc.plants.model import ModelPlant
from fosmc.problem import Problem
from fosmc.simulation import simulate

SHIPPED = ("proposed", "proposed_delta0", "proposed_integer", "proposed_no_nn", "proposed_delta0_matched",
           "proposed_no_nn_matched", "ntsmc")

# Everything the loop does around the controller, at once: mismatch, friction, a torque limit that
# binds, sensor noise, a sinusoidal and a noise disturbance, per-run gains.
BASE = {
    "time": {"final": 0.6},
    "initial": {"error": [0.2, 0.15], "error_rate": [0.05, -0.05]},
    "mismatch": {"mass": 0.2},
    "friction": {"viscous_v": 1.0, "coulomb_v": 0.3, "viscous_omega": 0.2},
    "actuator": {"torque_limit": 0.3},
    "sensor": {"noise_chi": [1e-3, 1e-3], "noise_chi_dot": [1e-2, 1e-2]},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]},
        {"kind": "noise", "std": [0.2, 0.2, 0.1], "cutoff": 5.0},
    ]},
}


class PlainPython(Controller):
    """A shipped controller seen only through the Python protocol: the Python-level driver runs it."""

    def __init__(self, inner):
        super().__init__(inner.h)
        self.inner, self.name, self.diagnostics, self.task = inner, inner.name, inner.diagnostics, inner.task

    def init(self, batch, measurement, reference):
        return self.inner.init(batch, measurement, reference)

    def step(self, t, measurement, reference, state):
        return self.inner.step(t, measurement, reference, state)


def _runs(**changes):
    base = apply_overrides(parse_scenario(BASE), changes) if changes else parse_scenario(BASE)
    return [base, base.replace({"mismatch.mass": 0.4, "seed": 3})]


def _same_bits(runs, name, every=1):
    problem = Problem.from_scenarios(runs)
    fast = simulate(problem, build_controller(name, runs), every=every)
    slow = simulate(problem, PlainPython(build_controller(name, runs)), every=every)
    assert fast.metadata["driver"] == "compiled" and slow.metadata["driver"] == "python"
    assert fast.series.keys() == slow.series.keys()
    for key, values in fast.series.items():
        np.testing.assert_array_equal(slow.series[key], values, err_msg=f"{name}: {key}")
    assert fast.message == slow.message and fast.success.tolist() == slow.success.tolist()
    return fast


@pytest.mark.parametrize("name", SHIPPED)
def test_the_python_driver_and_the_compiled_loop_give_the_same_bits(name):
    assert set(SHIPPED) <= set(CONTROLLERS)
    res = _same_bits(_runs(), name)
    assert res.all_success
    assert np.max(np.abs(res.tau_command)) > 0.3  # the torque limit bound somewhere: both drivers clipped alike


@pytest.mark.parametrize(("method", "initial"), [("full", "caputo"), ("short", "none"), ("fast", "caputo")])
def test_the_same_bits_for_every_fractional_memory(method, initial):
    # 1100 samples: the full memory's history grows past its first 1024 columns inside the run
    runs = _runs(**{"controller.derivative.method": method, "controller.derivative.initial": initial,
                    "time.final": 1.1})
    _same_bits(runs, "proposed", every=3)


def test_a_stopped_run_stops_alike_in_both_drivers():
    """The task's stop test (error bound, here) and the message are the same sequence in both drivers."""
    runs = _runs(**{"stop.max_error": [0.05, 3.0]})
    res = _same_bits(runs, "ntsmc")
    assert not res.success.any()
    assert all("exceeded the bound 0.05 m (stop.max_error)" in m for m in res.message)


def test_a_stopped_run_never_reads_the_samples_the_loop_did_not_write(monkeypatch):
    """The compiled loop leaves a stopped run's later samples unwritten (np.empty). Poison them
    with inf: deriving the error from them would warn (inf − inf) and the series would keep inf."""
    import fosmc.loop.compiled as compiled

    def poisoned(*args, **kwargs):
        rec, rec_diag = original(*args, **kwargs)
        for buffer in (*rec.values(), rec_diag):
            buffer.fill(np.inf)
        return rec, rec_diag

    original = compiled.loop_buffers
    monkeypatch.setattr(compiled, "loop_buffers", poisoned)
    # |χ̄_y| grows from 0.05 to 0.0523 (run 0) and 0.0528 (run 1, the heavier robot): run 1 stops mid-run
    runs = _runs(**{"initial.error": [0.05, 0.05], "stop.max_error": [0.0525, 3.0]})
    res = simulate(Problem.from_scenarios(runs), build_controller("ntsmc", runs),
                   record=("chi", "error", "error_rate", "tau", "u"))  # -W error: a warning fails the test
    assert res.metadata["driver"] == "compiled" and res.success.tolist() == [True, False]
    first = int(np.argmax(np.isnan(res["error"][:, 1, 0])))
    assert 0 < first < res.t.size - 1
    for name in ("chi", "error", "error_rate", "tau", "u"):
        assert np.isnan(res[name][first:, 1]).all() and np.isfinite(res[name][:first, 1]).all(), name
        assert np.isfinite(res[name][:, 0]).all(), name


def test_every_stop_reason_has_its_message():
    problem = Problem.from_scenarios(load_scenario("paper"))
    x, ref = np.array([0.0, 0.1, 1.2, 0.3, 0.0]), np.array([0.2, 1.2])
    details = {Stop.WHEEL_SLIP: (1, -0.75, 0.5), Stop.INTEGRATOR_FAILED: "RK45 failed: the solver said so"}
    texts = {}
    for code in Stop:
        if code == Stop.RUNNING:
            continue
        texts[code] = stops.message(code, 0.25, problem, x, ref, 0, details.get(code))
        assert texts[code].startswith("stopped at t = 0.2500 s: ")
    assert len(set(texts.values())) == len(texts)  # one message per reason
    assert "the left wheel lost traction: it slips at -0.75 m/s" in texts[Stop.WHEEL_SLIP]
    assert texts[Stop.INTEGRATOR_FAILED].endswith("RK45 failed: the solver said so")
    assert "tracking error |χ̄_y| = 0.1 m exceeded" in texts[Stop.ERROR_BOUND]


def test_the_plants_follow_the_protocol():
    problem = Problem.from_scenarios(load_scenario("paper").replace({"time.final": 0.01}))
    plant = ModelPlant(problem)
    assert isinstance(plant, Plant)
    np.testing.assert_array_equal(plant.state(), problem.x0)
    chi, chi_dot = plant.measure(np.zeros((1, 4)))
    np.testing.assert_array_equal(chi, problem.x0[:, 1:3])
    pytest.importorskip("mujoco")
    from fosmc.plants.mujoco import MujocoPlant

    mj = MujocoPlant(Problem.from_scenarios(load_scenario("paper").replace({"time.final": 0.01,
                                                                            "plant.kind": "mujoco"})))
    assert isinstance(mj, Plant)
    np.testing.assert_allclose(mj.state()[:, :3], problem.x0[:, :3], atol=1e-6)


# ---------------------------------------------------------------------------- the pose task (fosmc.loop.tasks)
POSE = ("kanayama_pd", "backstepping", "pose_fosmc")
#: pose_fosmc's ablations: settings of the same compiled step (gain row, kernel state), as the chart's.
POSE_ABLATIONS = ("pose_fosmc_delta0", "pose_fosmc_delta0_matched", "pose_fosmc_integer", "pose_fosmc_no_nn")
#: A plane path with everything at once: mismatch, friction, a binding limit, pose sensor noise, τ_d.
POSE_BASE = {
    "time": {"final": 0.6}, "controllers": list(POSE),
    "reference": {"kind": "path", "path": {"kind": "lemniscate", "half_width": 1.5, "period": 20.0}},
    "initial": {"offset": [0.1, -0.2, 0.3], "velocity": [0.1, 0.0]},
    "mismatch": {"mass": 0.2},
    "friction": {"viscous_v": 1.0, "coulomb_v": 0.3, "viscous_omega": 0.2},
    "actuator": {"torque_limit": 0.3},
    "sensor": {"noise_pose": [1e-3, 1e-3, 1e-3], "noise_nu": [1e-2, 1e-2]},
    "disturbance": BASE["disturbance"],
}


def _pose_runs(**changes):
    base = apply_overrides(parse_scenario(POSE_BASE), changes) if changes else parse_scenario(POSE_BASE)
    return [base, base.replace({"mismatch.mass": 0.4, "seed": 3, "initial.offset": [-0.1, 0.1, -0.2]})]


@pytest.mark.parametrize("name", POSE + POSE_ABLATIONS)
def test_the_drivers_give_the_same_bits_on_a_plane_path(name):
    res = _same_bits(_pose_runs(), name)
    assert res.all_success
    assert np.max(np.abs(res.tau_command)) > 0.3  # the limit bound: both drivers clipped alike
    assert set(res.series) >= {"pose_d", "pose_error", "position_error", "cross_track", "grip_used", "nu_c"}


@pytest.mark.parametrize(("method", "initial"), [("full", "caputo"), ("short", "none"), ("fast", "caputo")])
def test_the_same_bits_for_every_memory_of_pose_fosmc(method, initial):
    runs = _pose_runs(**{"pose_fosmc.derivative.method": method, "pose_fosmc.derivative.initial": initial,
                         "time.final": 1.1})
    _same_bits(runs, "pose_fosmc", every=3)


def test_a_plane_path_run_stops_alike_in_both_drivers():
    res = _same_bits(_pose_runs(**{"stop.max_error": [0.2, 3.0]}), "kanayama_pd")
    assert not res.success[0]  # run 0 starts 0.22 m off the path
    assert res.message[0] == ("stopped at t = 0.0000 s: position error ‖p_d − p‖ = 0.2236 m exceeded the bound "
                              "0.2 m (stop.max_error)")
    res = _same_bits(_pose_runs(**{"stop.max_error": [3.0, 0.25]}), "kanayama_pd")
    assert "heading error |Θ_d − Θ| = 0.3 rad exceeded the bound 0.25 rad" in res.message[0]


def test_a_controller_of_the_other_task_is_refused():
    with pytest.raises(ValueError, match="solves the chart task, but the scenario's reference is a plane path"):
        simulate(_pose_runs(), build_controller("ntsmc", load_scenario("paper")))
