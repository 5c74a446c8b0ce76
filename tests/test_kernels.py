"""The compiled hot path: two drivers, one set of kernels; stops on non-finite control; the
gain-matched ablations; RK45's step budget; the compile cache."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from fosmc.config import apply_overrides, load_scenario, parse_scenario
from fosmc.controllers import Controller, build_controller
from fosmc.integrators import RK45
from fosmc.problem import Problem
from fosmc.simulation import simulate

BASE = {
    "time": {"final": 1.0},
    "initial": {"error": [0.2, 0.15], "error_rate": [0.05, -0.05]},
    "mismatch": {"mass": 0.2},
    "friction": {"viscous_v": 1.0, "coulomb_v": 0.3, "viscous_omega": 0.2},
    "actuator": {"torque_limit": 10.0},
    "sensor": {"noise_chi": [1e-3, 1e-3], "noise_chi_dot": [1e-2, 1e-2]},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]},
        {"kind": "noise", "std": [0.2, 0.2, 0.1], "cutoff": 5.0},
    ]},
}


def scenario(**changes):
    return apply_overrides(parse_scenario(BASE), changes) if changes else parse_scenario(BASE)


class PlainPython(Controller):
    """A controller as a user writes it: only the Python protocol (no compiled block), here
    delegating to a shipped controller so that both drivers must give the same run."""

    def __init__(self, inner):
        super().__init__(inner.h)
        self.inner, self.name, self.diagnostics = inner, inner.name, inner.diagnostics

    def init(self, batch, measurement, reference):
        return self.inner.init(batch, measurement, reference)

    def step(self, t, measurement, reference, state):
        return self.inner.step(t, measurement, reference, state)


@pytest.mark.parametrize(("name", "method"), [("proposed", "fast"), ("proposed", "short"), ("proposed", "full"),
                                              ("proposed_integer", "fast"), ("ntsmc", "fast")])
def test_compiled_and_python_drivers_give_the_same_run(name, method):
    initial = "none" if method == "short" else "caputo"
    common = {"controller.derivative.method": method, "controller.derivative.initial": initial}
    runs = [scenario(**common), scenario(**common, **{"mismatch.mass": 0.4, "seed": 3, "controller.P2": [0.5, 2.0]})]
    problem = Problem.from_scenarios(runs)
    compiled = simulate(problem, build_controller(name, runs), every=3)
    python = simulate(problem, PlainPython(build_controller(name, runs)), every=3)
    assert compiled.metadata["driver"] == "compiled" and python.metadata["driver"] == "python"
    for series in ("x", "u", "tau", "tau_command", "r"):
        a, b = getattr(compiled, series), getattr(python, series)
        assert np.all(np.isfinite(a))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert compiled.message == python.message


def test_python_step_is_the_compiled_step():
    """Stepping the controller from Python over the recorded measurements reproduces u."""
    s = scenario()
    res = simulate(s, "proposed", record=("chi", "chi_dot", "chi_d", "chi_d_dot", "chi_d_ddot", "u"))
    assert res.all_success
    # the recorded χ, χ̇ are the true ones; rerun without sensor noise so the controller saw them
    s = scenario(**{"sensor.noise_chi": [0.0, 0.0], "sensor.noise_chi_dot": [0.0, 0.0]})
    res = simulate(s, "proposed", record=("chi", "chi_dot", "chi_d", "chi_d_dot", "chi_d_ddot", "u"))
    from fosmc.controllers import Measurement
    from fosmc.trajectories import ReferenceSample

    ctrl = build_controller("proposed", s)
    state = None
    for n in range(res.t.shape[0]):
        m = Measurement(res.chi[n].copy(), res.chi_dot[n].copy())
        ref = ReferenceSample(res.chi_d[n].copy(), res.chi_d_dot[n].copy(), res.chi_d_ddot[n].copy())
        if state is None:
            state = ctrl.init(1, m, ref)
        u, state = ctrl.step(n * s.time.step, m, ref, state)
        np.testing.assert_allclose(u, res.u[n], rtol=0, atol=1e-12)


def test_non_finite_control_stops_the_run():
    """Issue 8.5: a controller output or weights that overflow end the run, never success with inf in u."""
    bad = scenario(**{"controller.A": [1e308, 1e308], "allow_implausible": ["controller.A"]})
    good = scenario()
    for driver in ("compiled", "python"):
        ctrl = build_controller("proposed", [bad, good])
        res = simulate([bad, good], ctrl if driver == "compiled" else PlainPython(ctrl), record=("u", "tau"))
        assert res.success.tolist() == [False, True]
        assert "non-finite" in res.message[0] and "stopped at t = 0.0000 s" in res.message[0]
        assert not np.any(np.isinf(res.u)) and np.all(np.isnan(res.u[:, 0]))
        assert np.all(np.isfinite(res.u[:, 1]))


def test_per_run_leakage_batches():
    """Issue 8.7: a sweep over controller.network.leakage runs batched, each run as alone."""
    runs = [scenario(**{"controller.network.leakage": v, "controller.network.learning_rate": 5.0})
            for v in (0.0, 0.5, 2.0)]
    batch = simulate(runs, "proposed", record=("u", "weight_norm"))
    assert batch.all_success
    for k, run in enumerate(runs):
        alone = simulate(run, "proposed", record=("u", "weight_norm"))
        np.testing.assert_array_equal(batch.u[:, k], alone.u[:, 0])
    assert batch.weight_norm[-1, 2] < batch.weight_norm[-1, 0]  # leakage bounds the weights


def test_delta0_matched_equals_proposed_when_q_is_zero():
    """Issue 11.6: the matched Δ ablation drops only Qχ̄, so with Q = 0 it is the proposed controller."""
    s = scenario(**{"controller.Q": [1e-300, 1e-300],  # the schema wants Q > 0: as good as 0 here
                    "allow_implausible": ["controller.Q"]})
    a = simulate(s, "proposed", record=("u", "r"))
    b = simulate(s, "proposed_delta0_matched", record=("u", "r"))
    np.testing.assert_array_equal(a.u, b.u)
    c = simulate(scenario(), "proposed_delta0_matched", record=("u",))
    d = simulate(scenario(), "proposed_delta0", record=("u",))
    e = simulate(scenario(), "proposed", record=("u",))
    assert np.abs(c.u - e.u).max() > 1e-3 and np.abs(c.u - d.u).max() > 1e-3  # it is neither otherwise


def test_no_nn_matched_is_integral_action_of_equal_gain():
    s = scenario()
    res = simulate(s, "proposed_no_nn_matched", record=("r", "h_hat"))
    ctrl = build_controller("proposed_no_nn_matched", s)
    proposed = build_controller("proposed", s)
    from fosmc.controllers import matched_integral_network

    _, gain = matched_integral_network(proposed.network, Problem.from_scenarios(s))
    k_i = s.controller.network.learning_rate * gain
    assert ctrl.learning_rate == pytest.approx(k_i, rel=1e-15) and 0.0 < gain < proposed.network.n_nodes
    # Ĥᵀξ(t_n) = k_I h Σ_{k<n} r_k: forward-Euler integral of r
    h = s.time.step
    integral = k_i * h * np.concatenate([np.zeros((1, 1, 2)), np.cumsum(res.r[:-1], axis=0)])
    np.testing.assert_allclose(res.h_hat, integral, rtol=1e-10, atol=1e-12)


def test_rk45_step_budget_fails_clearly():
    """Issue 8.5: RK45 gives up on a control period after its step budget, with a message."""
    s = scenario(**{"time.final": 0.01, "time.integrator": "rk45"})
    problem = Problem.from_scenarios(s)
    problem = Problem(**{**problem.__dict__, "integrator": RK45(rtol=1e-13, atol=1e-15, max_steps=1)})
    res = simulate(problem, "ntsmc", record=("x",))
    assert not res.success[0]
    assert "step budget of 1 steps" in res.message[0]
    with pytest.raises(ValueError, match="`max_steps` must be an integer >= 1"):
        RK45(max_steps=0)


def test_shipped_table1_values_unchanged():
    """The compiled loop reproduces the numbers of the numpy implementation it replaced
    (README Table 1, 4 digits, from main at b60ea09)."""
    from fosmc.metrics import l2_norm

    s = apply_overrides(load_scenario("paper"), {"time.final": 20.0})
    expect = {"ntsmc": (0.0515, 0.0508), "proposed_delta0": (0.0265, 0.0227), "proposed": (0.0266, 0.0226)}
    for name, (y, theta) in expect.items():
        l2 = l2_norm(simulate(s, name, record=("error",)))[0]
        assert l2[0] == pytest.approx(y, abs=5e-5) and l2[1] == pytest.approx(theta, abs=5e-5)


def test_kernels_cache_in_a_user_folder_keyed_by_their_sources(tmp_path):
    """The compiled kernels go to a per-user folder, whatever the install (a read-only
    site-packages included), named after a hash of every kernel source: here HOME is a
    temporary folder, and a cached index file appears there after a run."""
    home = tmp_path / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env["HOME"] = str(home)
    code = textwrap.dedent("""
        import numpy as np
        from fosmc import kernels
        from fosmc.kernels import plant
        x = np.zeros((1, 5)); out = np.empty((1, 5))
        plant.rhs_batch(x, np.zeros((1, 2)), np.ones((1, plant.N_PLANT)), np.zeros((1, 3)), True, out)
        print(kernels.CACHE_DIR); print(plant.rhs_batch._cache._cache_path)
    """)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    folder, path = out.stdout.split()
    from fosmc import kernels

    assert folder == str(home / ".cache" / "fosmc" / f"kernels-{kernels.source_hash()}")
    assert path.startswith(folder)
    assert any(name.startswith("plant.rhs_batch") and name.endswith(".nbi") for name in os.listdir(path))


def test_editing_any_kernel_changes_the_cache_folder(tmp_path):
    """numba keys a cache entry on its own file; a caller compiled against an older callee in
    another file would be loaded stale. The folder hash covers every kernel source."""
    import shutil

    from fosmc import kernels

    copy = tmp_path / "kernels"
    shutil.copytree(os.path.dirname(kernels.__file__), copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = kernels.source_hash(copy)
    assert before == kernels.source_hash()
    rbf = copy / "rbf.py"
    rbf.write_text(rbf.read_text().replace("decay + g * r[k]", "decay - g * r[k]"))
    assert kernels.source_hash(copy) != before


PLUGIN = '''
"""A user's one-file controller: PD on the chart, in plain Python."""
import numpy as np

from fosmc.controllers import Controller, ControllerSpec


class PD(Controller):
    name = "user_pd"
    diagnostics = ()

    def init(self, batch, measurement, reference):
        return None

    def step(self, t, measurement, reference, state):
        e = reference.chi - measurement.chi
        e_dot = reference.chi_dot - measurement.chi_dot
        return 40.0 * e + 10.0 * e_dot, state


SPEC = ControllerSpec("user_pd", "PD on the chart (a plug-in)", lambda problem: PD(problem.h))
'''


def test_entry_point_plugin_registers_a_controller(tmp_path):
    """A one-file controller declared in the `fosmc.controllers` entry-point group is usable by
    name: from the registry, from a scenario's `controllers`, from the CLI."""
    (tmp_path / "user_pd.py").write_text(PLUGIN)
    info = tmp_path / "user_pd-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: user-pd\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[fosmc.controllers]\nuser_pd = user_pd:SPEC\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = textwrap.dedent("""
        from fosmc.config import load_scenario
        from fosmc.simulation import simulate
        s = load_scenario("paper").replace({"time.final": 0.2, "controllers": ["user_pd", "proposed"]})
        res = simulate(s, "user_pd")
        assert res.all_success and res.metadata["driver"] == "python", res.message
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    cli = subprocess.run([sys.executable, "-m", "fosmc", "controllers"], env=env, capture_output=True, text=True)
    assert "user_pd" in cli.stdout, cli.stdout + cli.stderr


def test_compiled_rk45_is_scipys_rk45():
    """Issue 9.3: the compiled Dormand–Prince with solve_ivp's error control against scipy's RK45
    (through the Python-level driver) on the same closed loop."""

    class ScipyRK45(RK45):
        """The same integrator; a subclass goes through the Python-level driver and solve_ivp."""

    s = scenario(**{"time.final": 0.3, "time.integrator": "rk45", "sensor.noise_chi": [0.0, 0.0],
                    "sensor.noise_chi_dot": [0.0, 0.0], "disturbance.terms": [
                        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]},
                        {"kind": "step", "amplitude": [2.0, 0.0, 1.0], "start": 0.1},
                        {"kind": "decaying", "amplitude": [0.5, 0.5, 0.2], "rate": 2.0},
                        {"kind": "noise", "std": [0.2, 0.2, 0.1], "cutoff": 5.0}]})
    problem = Problem.from_scenarios([s, apply_overrides(s, {"seed": 5, "mismatch.mass": 0.4})])
    compiled = simulate(problem, "proposed", record=("x", "u"))
    scipy_problem = Problem(**{**problem.__dict__, "integrator": ScipyRK45(rtol=s.time.rtol, atol=s.time.atol)})
    reference = simulate(scipy_problem, "proposed", record=("x", "u"))
    assert compiled.metadata["driver"] == "compiled" and reference.metadata["driver"] == "python"
    assert compiled.all_success and reference.all_success
    np.testing.assert_allclose(compiled.x, reference.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled.u, reference.u, rtol=1e-9, atol=1e-9)


def test_kernel_disturbance_equals_sample_grid():
    from fosmc.kernels import disturbance as kd

    s = scenario(**{"disturbance.terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5], "phase": [0.1, 0.2, 0.3]},
        {"kind": "step", "amplitude": [2.0, 0.0, 1.0], "start": 0.1, "stop": 0.7},
        {"kind": "decaying", "amplitude": [0.5, 0.5, 0.2], "rate": 2.0, "frequency": [1.0, 1.0, 2.0]},
        {"kind": "noise", "std": [0.2, 0.2, 0.1], "cutoff": 5.0}]})
    runs = [s, apply_overrides(s, {"seed": 2, "disturbance.terms.0.amplitude": [0.3, 0.2, 0.1],
                                   "disturbance.terms.0.frequency": [0.7, 0.5, 9.0],
                                   "disturbance.terms.0.phase": [0.0, 0.4, 1.0]})]
    problem = Problem.from_scenarios(runs)
    t = np.linspace(0.0, 1.0, 97)
    grid = np.broadcast_to(problem.disturbance.sample_grid(t), (t.size, 2, 3))
    packed = kd.pack(problem.disturbance, 2)
    out = np.empty((2, 3))
    for i, ti in enumerate(t):
        kd.tau_d_batch(ti, *packed, out)
        np.testing.assert_allclose(out, grid[i], rtol=1e-13, atol=1e-14)
    # The RK4 stage-time table (fosmc.loop.tables.BlockTables), run-major: the same formulas but the
    # multisine's and the sinusoid's sines by angle addition, equal to the rounding of ω t + φ. Periods 2 … 49 of
    # h = 0.02 s with 2 substeps: stage j of substep s at t = n h + (2s + j) h/4.
    h, n0, nb = 0.02, 2, 48
    table = np.empty((2, nb, 6, 3))
    kd.tau_d_table(n0, nb, h, 2, *packed, *kd.rotations(packed[0], packed[1], packed[2], h / 4, 4 * nb + 1), table)
    for i in range(nb):
        for s in range(2):
            for j in range(3):
                kd.tau_d_batch((n0 + i) * h + (2 * s + j) * (h / 4), *packed, out)
                np.testing.assert_allclose(table[:, i, 3 * s + j], out, rtol=0, atol=1e-15)


def test_rk4_tables_fall_back_to_sample_grid_for_a_term_without_a_kernel():
    from fosmc.disturbances import Sinusoid
    from fosmc.loop.tables import BlockTables

    class Custom(Sinusoid):  # not a kernel term: pack refuses it, the table uses sample_grid
        pass

    s = scenario(**{"disturbance.terms": [{"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5]}]})
    problem = Problem.from_scenarios([s])
    term = problem.disturbance.terms[0] if hasattr(problem.disturbance, "terms") else problem.disturbance
    custom = Custom(amplitude=term.amplitude, frequency=term.frequency, phase=term.phase)
    kernel = BlockTables(problem, 2).block(3, 50)[1]
    fallback_problem = Problem(**{**problem.__dict__, "disturbance": custom})
    tables = BlockTables(fallback_problem, 2)
    assert tables._pack is None
    np.testing.assert_allclose(tables.block(3, 50)[1], kernel, rtol=1e-13, atol=1e-14)


def test_rk45_with_a_term_without_a_kernel_runs_its_own_formula():
    """A subclass overriding τ_d's formula is not packed for the compiled RK45 (which evaluates
    τ_d between samples): the run goes through the Python-level driver, on the override."""
    from fosmc.disturbances import Sinusoid
    from fosmc.simulation import simulate

    class Doubled(Sinusoid):  # the same parameters, twice the load
        def __call__(self, t):
            return 2.0 * super().__call__(t)

        def sample_grid(self, t):
            return 2.0 * super().sample_grid(t)

    s = scenario(**{"time.final": 0.05, "time.integrator": "rk45",
                    "disturbance.terms": [{"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5],
                                           "frequency": [0.5, 0.5, 0.5]}]})
    problem = Problem.from_scenarios([s])
    term = problem.disturbance.terms[0] if hasattr(problem.disturbance, "terms") else problem.disturbance
    doubled = Doubled(amplitude=term.amplitude, frequency=term.frequency, phase=term.phase)
    overridden = simulate(Problem(**{**problem.__dict__, "disturbance": doubled}), "ntsmc", record=("tau_d", "x"))
    twice = Problem.from_scenarios([apply_overrides(s, {"disturbance.terms.0.amplitude": [2.0, 2.0, 1.0]})])
    expected = simulate(twice, "ntsmc", record=("tau_d", "x"))
    assert overridden.metadata["driver"] == "python" and expected.metadata["driver"] == "compiled"
    np.testing.assert_allclose(overridden.tau_d, expected.tau_d, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(overridden.x, expected.x, rtol=0, atol=1e-9)


@pytest.mark.parametrize("substeps", [1, 3])
def test_rk4_tables_hold_tau_d_at_the_stage_times(substeps):
    """DIST[:, n, 3i + s] = τ_d(t_n + i dt + s dt/2) to rounding; the last stage of a period is the next period's first."""
    from fosmc.loop.tables import BlockTables

    problem = Problem.from_scenarios([load_scenario("paper"), apply_overrides(load_scenario("paper"), {"seed": 5})])
    h, S, n0, nb = problem.h, substeps, 10_001, 40
    dist = BlockTables(problem, S).block(n0, nb)[1]
    dt = h / S
    t = np.arange(n0, n0 + nb) * h
    ti = t[:, None] + np.arange(S)[None, :] * dt
    times = np.stack([ti, ti + 0.5 * dt, ti + dt], axis=2).reshape(-1)
    expected = np.broadcast_to(problem.disturbance.sample_grid(times), (times.size, 2, 3))
    expected = expected.reshape(nb, 3 * S, 2, 3).transpose(2, 0, 1, 3)
    assert dist.shape == (2, nb, 3 * S, 3)
    np.testing.assert_allclose(dist, expected, rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(dist[:, 1:, 0], dist[:, :-1, -1])
