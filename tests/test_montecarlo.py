"""Monte Carlo studies: the [uncertainty] schema, the draws, chunk-size invariance, resume, failures."""

import math
import shutil

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from fosmc.config import ScenarioError, apply_overrides, parse_scenario
from fosmc.experiments.engine.executors import SerialExecutor
from fosmc.experiments.engine.montecarlo import draw, draw_overrides, run_scenario, run_seed_of
from fosmc.experiments.engine.store import StudyFolderError, StudyStore, read_table
from fosmc.outdir import OutputFolderError
from fosmc.experiments.engine.study import (
    ChunkJob,
    Study,
    StudyInterrupted,
    make_chunks,
    plan_study,
    run_chunk,
    run_study,
)
from fosmc.metrics import summary
from fosmc.problem import batch_key
from fosmc.simulation import simulate

UNCERTAINTY = {
    "mass": [-0.2, 0.3],
    "inertia": [-0.1, 0.1],
    "viscous_v": [0.0, 2.0],
    "disturbance_scale": [0.5, 1.5],
    "disturbance_frequency_scale": [0.8, 1.2],
    "disturbance_phase": [0.0, 2 * math.pi],
    "initial_error_theta": {"kind": "normal", "mean": 0.2, "std": 0.1, "range": [0.0, 0.4]},
    "noise_chi_y": [0.0, 0.001],
}
BASE = {
    "name": "mc-test",
    "seed": 5,
    "controllers": ["proposed", "ntsmc"],
    "time": {"final": 0.5},
    "mismatch": {"mass": 0.1},
    "friction": {"viscous_v": 1.0, "coulomb_v": 0.3},
    "actuator": {"torque_limit": 10.0},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5], "phase": [0.0, 1.5, 0.0]},
        {"kind": "step", "amplitude": [2.0, 0.0, 1.0], "start": 0.2},
        {"kind": "noise", "std": [0.2, 0.2, 0.1], "cutoff": 5.0},
    ]},
    "uncertainty": UNCERTAINTY,
}


def base(**changes):
    scenario = parse_scenario(BASE)
    return apply_overrides(scenario, changes) if changes else scenario


def study(runs=8, **kwargs):
    return Study(kind="montecarlo", scenario=kwargs.pop("scenario", base()), runs=runs, seed=kwargs.pop("seed", 11),
                 **kwargs)


# ---------------------------------------------------------------------------- schema
def test_uncertainty_table_accepts_ranges_and_truncated_normals():
    unc = base().uncertainty
    assert unc.mass.kind == "uniform" and unc.mass.range == (-0.2, 0.3)
    assert unc.initial_error_theta.kind == "normal" and unc.initial_error_theta.std == 0.1
    assert unc.coulomb_v is None
    text = base().to_toml()
    assert parse_scenario(__import__("tomllib").loads(text)) == base()


@pytest.mark.parametrize("entry, message", [
    ({"mass": [-1.2, 0.3]}, "`uncertainty.mass` must lie above -1 (true = nominal × (1 + δ)), got [-1.2, 0.3]"),
    ({"mass": [0.3, -0.2]}, "`uncertainty.mass` must be a range [lo, hi] with lo <= hi, got [0.3, -0.2]"),
    ({"viscous_v": [-1.0, 2.0]}, "`uncertainty.viscous_v` must be >= 0, got [-1.0, 2.0]"),
    ({"disturbance_scale": 1.5}, "`uncertainty.disturbance_scale` must be a range [lo, hi] or a table"),
    ({"mass": {"kind": "normal", "range": [0, 1]}}, "`uncertainty.mass` of kind 'normal' needs `mean` and `std`"),
    ({"mass": {"range": [0, 1], "std": 0.1}}, "`uncertainty.mass` of kind 'uniform' takes only `range`"),
    ({"mass": [0.0, float("nan")]}, "`uncertainty.mass.range` must be finite"),
    ({"masss": [0.0, 0.1]}, "`uncertainty.masss` is not a known key; did you mean `mass`?"),
])
def test_bad_uncertainty_entries_name_the_field_and_value(entry, message):
    with pytest.raises(ScenarioError) as info:
        parse_scenario({**BASE, "uncertainty": entry})
    assert message in str(info.value)


# ---------------------------------------------------------------------------- draws
def test_draws_depend_only_on_master_seed_and_run_index():
    unc = base().uncertainty
    a, b = draw(unc, 11, 3), draw(unc, 11, 3)
    assert a == b and list(a) == list(UNCERTAINTY)
    assert draw(unc, 11, 4) != a and draw(unc, 12, 3) != a
    for name, value in a.items():
        lo, hi = getattr(unc, name).range
        assert lo <= value <= hi
    # Each entry has its own stream: removing one leaves the others' values unchanged.
    fewer = base(**{"uncertainty.inertia": None}).uncertainty
    c = draw(fewer, 11, 3)
    assert "inertia" not in c and all(c[k] == a[k] for k in c)
    assert run_seed_of(11, 3) == run_seed_of(11, 3) != run_seed_of(11, 4)
    assert 0 <= run_seed_of(11, 3) < 2**63


def test_truncated_normal_and_uniform_draws_have_the_right_distribution():
    """Against scipy.stats: Kolmogorov–Smirnov on 3000 draws (independent implementation)."""
    unc = base().uncertainty
    values = [draw(unc, 1, i) for i in range(3000)]
    theta = np.array([v["initial_error_theta"] for v in values])
    assert theta.min() >= 0.0 and theta.max() <= 0.4
    truth = stats.truncnorm((0.0 - 0.2) / 0.1, (0.4 - 0.2) / 0.1, loc=0.2, scale=0.1)
    assert stats.kstest(theta, truth.cdf).pvalue > 1e-3
    mass = np.array([v["mass"] for v in values])
    assert stats.kstest(mass, stats.uniform(-0.2, 0.5).cdf).pvalue > 1e-3
    # Entries are independent of each other.
    assert abs(np.corrcoef(mass, theta)[0, 1]) < 0.08


def test_run_scenario_applies_each_draw_as_documented():
    scn = base()
    run, values = run_scenario(scn, 11, 2)
    assert run.mismatch.mass == values["mass"] and run.mismatch.inertia == values["inertia"]
    assert run.mismatch.wheel_radius == scn.mismatch.wheel_radius  # not declared: as the scenario says
    assert run.friction.viscous_v == values["viscous_v"] and run.friction.coulomb_v == scn.friction.coulomb_v
    s, f, phi = values["disturbance_scale"], values["disturbance_frequency_scale"], values["disturbance_phase"]
    sin0, step, noise = run.disturbance.terms
    assert sin0.amplitude == tuple(s * a for a in scn.disturbance.terms[0].amplitude)
    assert sin0.frequency == tuple(f * x for x in scn.disturbance.terms[0].frequency)
    assert sin0.phase == tuple(p + phi for p in scn.disturbance.terms[0].phase)
    assert step.amplitude == tuple(s * a for a in scn.disturbance.terms[1].amplitude) and step.start == 0.2
    assert noise.std == tuple(s * a for a in scn.disturbance.terms[2].std) and noise.cutoff == 5.0
    assert run.initial.error == (scn.initial.error[0], values["initial_error_theta"])
    assert run.sensor.noise_chi == (values["noise_chi_y"], 0.0)
    assert run.seed == run_seed_of(11, 2) and run.uncertainty is None
    assert batch_key(run) == batch_key(scn)  # draws never touch structure
    assert draw_overrides(scn, {}) == {}


def test_batch_of_drawn_runs_equals_single_runs_bitwise():
    runs = [run_scenario(base(), 11, i)[0] for i in range(4)]
    for controller in ("proposed", "ntsmc"):
        batch = simulate(runs, controller, record=("error", "tau"))
        for b, run in enumerate(runs):
            single = simulate(run, controller, record=("error", "tau"))
            np.testing.assert_array_equal(batch.error[:, b], single.error[:, 0])
            np.testing.assert_array_equal(batch.tau[:, b], single.tau[:, 0])


# ---------------------------------------------------------------------------- invariance and resume
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted study with chunk size 1 (one run per simulate call)."""
    folder = tmp_path_factory.mktemp("mc") / "reference"
    result = run_study(study(), folder, SerialExecutor(), chunk_size=1, plot=False)
    return result, (folder / "runs.csv").read_bytes()


def test_table_has_one_row_per_run_and_controller(reference):
    result, _ = reference
    table = result.table
    assert len(table) == 16 and not table.duplicated(["controller", "run"]).any()
    assert list(table["controller"].unique()) == ["proposed", "ntsmc"]
    assert list(table.columns[:4]) == ["controller", "run", "seed", "draw.mass"]
    assert list(table.columns[-2:]) == ["success", "message"]
    assert {"l2_y", "l2_theta", "peak_torque", "control_energy"} <= set(table.columns)
    assert table["success"].all()
    # The seeds and draws are the run's, the same for both controllers.
    by = table.set_index(["controller", "run"])
    for r in range(8):
        assert by.loc[("proposed", r), "seed"] == by.loc[("ntsmc", r), "seed"] == run_seed_of(11, r)
        assert by.loc[("proposed", r), "draw.mass"] == draw(base().uncertainty, 11, r)["mass"]
    # pandas reads runs.csv back to the same table.
    pd.testing.assert_frame_equal(pd.read_csv(result.folder / "runs.csv"), table, check_exact=True)


def test_row_metrics_equal_a_direct_simulation_of_the_run(reference):
    result, _ = reference
    run, _ = run_scenario(base(), 11, 5)
    direct = summary(simulate(run, "ntsmc", record=("error", "tau")))
    row = result.table.set_index(["controller", "run"]).loc[("ntsmc", 5)]
    for key, value in direct.items():
        assert row[key] == value[0] or (np.isnan(row[key]) and np.isnan(value[0])), key


@pytest.mark.parametrize("chunk_size", [3, 5])
def test_chunk_size_does_not_change_a_bit(reference, tmp_path, chunk_size):
    result, data = reference
    other = run_study(study(), tmp_path / "out", SerialExecutor(), chunk_size=chunk_size, plot=False)
    assert other.chunks_run == 2 * math.ceil(8 / chunk_size)
    pd.testing.assert_frame_equal(other.table, result.table, check_exact=True)
    assert (tmp_path / "out" / "runs.csv").read_bytes() == data


def test_resume_after_an_interrupt_equals_the_uninterrupted_study(reference, tmp_path):
    _, data = reference
    folder = tmp_path / "out"

    def ctrl_c_after_two(n, job, output):
        if n == 2:
            raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted, match=r"interrupted: 6 of 16 runs are saved in .*run the same command again"):
        run_study(study(), folder, SerialExecutor(), chunk_size=3, plot=False, on_chunk=ctrl_c_after_two)
    assert len(list((folder / "chunks").glob("*.csv"))) == 2
    assert not (folder / "runs.csv").exists() and (folder / "study.json").exists()
    resumed = run_study(study(), folder, SerialExecutor(), chunk_size=4, plot=False)
    assert resumed.resumed and resumed.runs_skipped == 6 and resumed.chunks_run == 3  # 5 + 5 runs left in chunks of 4
    assert (folder / "runs.csv").read_bytes() == data
    assert not resumed.table.duplicated(["controller", "run"]).any()
    # Nothing left to do: a third call only reassembles.
    again = run_study(study(), folder, SerialExecutor(), plot=False)
    assert again.chunks_run == 0 and again.runs_skipped == 16 and (folder / "runs.csv").read_bytes() == data


def test_lost_chunk_files_are_recomputed_and_duplicates_never_double_rows(reference, tmp_path):
    _, data = reference
    folder = tmp_path / "out"
    run_study(study(), folder, SerialExecutor(), chunk_size=3, plot=False)
    files = sorted((folder / "chunks").glob("*.csv"))
    files[1].unlink()
    shutil.copy(files[0], folder / "chunks" / "zz-copy-of-a-chunk.csv")  # as if a chunk were written twice
    (folder / "chunks" / ".half-written.csv.123.fosmc-tmp").write_text("controller,ru")  # an interrupted atomic write
    (folder / "chunks" / ".my-notes.tmp").write_text("mine")  # a user's file that merely looks temporary
    again = run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False)
    assert again.chunks_run == 2  # the 3 lost runs, in chunks of 2
    assert (folder / "runs.csv").read_bytes() == data
    assert not list((folder / "chunks").glob(".*.fosmc-tmp"))
    assert (folder / "chunks" / ".my-notes.tmp").read_text() == "mine"


def test_another_study_in_the_same_folder_is_refused_unless_forced(reference, tmp_path):
    folder = tmp_path / "out"
    run_study(study(runs=2), folder, SerialExecutor(), plot=False)
    with pytest.raises(StudyFolderError, match=r"holds a different study.*--force[\s\S]*\n  seed: 11 here, 8 now$"):
        run_study(study(runs=2, seed=8), folder, SerialExecutor(), plot=False)  # names the field, nothing else
    forced = run_study(study(runs=3, seed=8), folder, SerialExecutor(), plot=False, force=True)
    assert len(forced.table) == 6 and not forced.resumed
    (tmp_path / "stranger").mkdir()
    (tmp_path / "stranger" / "notes.txt").write_text("mine")
    for force in (False, True):  # a folder fosmc did not make is never written, --force or not
        with pytest.raises(OutputFolderError, match="stranger is a folder fosmc did not make"):
            run_study(study(runs=2), tmp_path / "stranger", SerialExecutor(), plot=False, force=force)
    assert [p.name for p in (tmp_path / "stranger").iterdir()] == ["notes.txt"]


def test_a_finished_study_is_extended_by_its_missing_draws_only(reference, tmp_path):
    """--runs 5 after --runs 3: draws 0-2 are kept (each depends only on the seed and its index), 3-4 run."""
    fresh = run_study(study(runs=5), tmp_path / "fresh", SerialExecutor(), plot=False)
    folder = tmp_path / "out"
    run_study(study(runs=3), folder, SerialExecutor(), plot=False)
    notes = []
    more = run_study(study(runs=5), folder, SerialExecutor(), plot=False, on_note=notes.append)
    assert more.resumed and more.runs_skipped == 3 * len(study().controllers) and any("from 3 to 5 runs" in n for n in notes), notes
    assert (folder / "runs.csv").read_bytes() == (tmp_path / "fresh" / "runs.csv").read_bytes()
    assert len(fresh.table) == len(more.table) == 5 * len(study().controllers)
    again = run_study(study(runs=5), folder, SerialExecutor(), plot=False)  # the extended study now resumes as such
    assert again.chunks_run == 0
    with pytest.raises(StudyFolderError, match=r"different study[\s\S]*\n  runs: 5 here, 4 now$"):
        run_study(study(runs=4), folder, SerialExecutor(), plot=False)  # fewer draws: refused, naming the field
    with pytest.raises(StudyFolderError, match=r"different study[\s\S]*seed: 11 here, 12 now"):
        run_study(study(runs=6, seed=12), folder, SerialExecutor(), plot=False)  # more draws of another seed


# ---------------------------------------------------------------------------- failures are results
def test_diverged_and_unbuildable_runs_are_recorded_never_dropped(tmp_path):
    """Heading errors near π/2 put some robots in the chart's singular band; huge loads push others away."""
    scn = base(**{"uncertainty": {"initial_error_theta": [1.3, 1.56], "disturbance_scale": [1.0, 1000.0]},
                  "actuator.torque_limit": 0.5})
    result = run_study(study(runs=10, scenario=scn, controllers=("proposed",)), tmp_path / "out", SerialExecutor(),
                       chunk_size=5, plot=False)
    table = result.table
    assert len(table) == 10 and list(table["run"]) == list(range(10))
    failed = table[~table["success"]]
    assert len(failed) >= 2
    unbuildable = "not simulated: `initial.error` puts the robot in the chart's singular band"
    assert failed["message"].str.contains(unbuildable).any()
    assert failed["message"].str.contains("stopped at t = ").any()  # diverged in flight
    assert failed["l2_y"].isna().all()
    summary_md = (tmp_path / "out" / "summary.md").read_text()
    assert f"## Failures ({len(failed)})" in summary_md and "not simulated" in summary_md


def test_a_chunk_with_one_unbuildable_run_keeps_the_others_exact():
    good = [run_scenario(base(), 11, i)[0] for i in range(3)]
    bad = apply_overrides(good[1], {"initial.error": [0.0, 1.56]})
    job = ChunkJob("x", "ntsmc", ((0, 0), (0, 1), (0, 2)), (good[0], bad, good[2]), ("error", "tau"), False)
    out = run_chunk(job)
    assert out.success == [True, False, True] and out.message[1].startswith("not simulated: ")
    assert out.metrics[1] == {}
    alone = run_chunk(ChunkJob("y", "ntsmc", ((0, 2),), (good[2],), ("error", "tau"), False))
    assert out.metrics[2] == alone.metrics[0]


def test_a_run_that_breaks_the_integrator_is_a_failed_run_not_a_crashed_study(tmp_path, monkeypatch):
    """RK45 failing on one run (IntegrationError) fails that run only; the study completes."""
    import fosmc.simulation as simulate_module
    from fosmc.integrators import IntegrationError

    plan = plan_study(study(runs=6, controllers=("ntsmc",)))
    culprit = plan.runs[2].scenario.seed
    real = simulate_module.simulate
    calls = []

    def flaky(problem, controller, **kwargs):
        scenarios = problem.scenarios
        calls.append(len(scenarios))
        if any(s.seed == culprit for s in scenarios):
            raise IntegrationError("RK45 failed on [0.1, 0.101] s: Required step size is less than spacing between "
                                   "numbers.")
        return real(problem, controller, **kwargs)

    monkeypatch.setattr(simulate_module, "simulate", flaky)
    result = run_study(study(runs=6, controllers=("ntsmc",)), tmp_path / "out", SerialExecutor(), chunk_size=4,
                       plot=False)
    table = result.table.set_index("run")
    assert len(table) == 6 and table["success"].sum() == 5 and not table.loc[2, "success"]
    assert table.loc[2, "message"].startswith("raised IntegrationError: RK45 failed on [0.1, 0.101] s")
    assert table.loc[2, ["l2_y", "l2_theta"]].isna().all()
    assert calls[:2] == [4, 1]  # the failing batch of 4 is retried run by run (then the last chunk of 2)
    # The other runs of the failed chunk equal the same runs of an undisturbed study, bit for bit.
    monkeypatch.setattr(simulate_module, "simulate", real)
    clean = run_study(study(runs=6, controllers=("ntsmc",)), tmp_path / "clean", SerialExecutor(), chunk_size=3,
                      plot=False).table.set_index("run")
    pd.testing.assert_frame_equal(table.drop(index=2), clean.drop(index=2), check_exact=True)
    # A chunk of one failing run is recorded without simulating it twice.
    calls.clear()
    monkeypatch.setattr(simulate_module, "simulate", flaky)
    job = ChunkJob("z", "ntsmc", ((0, 2),), (plan.runs[2].scenario,), ("error", "tau"), False)
    out = run_chunk(job)
    assert out.success == [False] and out.metrics == [{}] and calls == [1]
    assert "summary.md" in {p.name for p in result.outputs}
    assert "IntegrationError" in (tmp_path / "out" / "summary.md").read_text()


# ---------------------------------------------------------------------------- outputs
def test_summary_figures_and_saved_series(tmp_path):
    folder = tmp_path / "out"
    result = run_study(study(runs=4, save_series=True), folder, SerialExecutor(), chunk_size=3)
    names = {p.name for p in result.outputs}
    assert {"runs.csv", "summary.csv", "summary.md", "l2_distribution.png", "l2_ecdf.png"} <= names
    text = (folder / "summary.md").read_text()
    assert "# Monte Carlo: `mc-test` — 4 runs × 2 controller(s)" in text
    assert "## `proposed` — 4 runs, 0 failed" in text and "| L²[χ̄₁] | m |" in text
    assert "`mass` ~ U[-0.2, 0.3]" in text and "`initial_error_theta` ~ N(0.2, 0.1²) on [0, 0.4]" in text
    stats_table = read_table((folder / "summary.csv").read_bytes())
    row = stats_table[(stats_table.controller == "ntsmc") & (stats_table.metric == "l2_y")].iloc[0]
    values = result.table[result.table.controller == "ntsmc"]["l2_y"].to_numpy()
    assert row["mean"] == np.mean(values) and row["worst"] == values.max() and row["failed"] == 0
    assert row["median"] == np.median(values) and row["p95"] == np.quantile(values, 0.95)
    # The saved series of a run equal a direct simulation of it.
    series = StudyStore(folder).load_series("ntsmc", run=3)
    direct = simulate(run_scenario(base(), 11, 3)[0], "ntsmc", record=("error", "error_rate", "tau"))
    for name in ("error", "error_rate", "tau"):
        np.testing.assert_array_equal(series[name], direct[name][:, 0])
    np.testing.assert_array_equal(series["t"], direct.t)
    assert len(list((folder / "series").glob("*.npz"))) == len(list((folder / "chunks").glob("*.csv")))


def test_plan_validates_and_chunks_group_by_controller():
    plan = plan_study(study())
    assert plan.n_tasks == 16 and len(plan.runs) == 8
    jobs = make_chunks(plan, 3)
    assert [len(j.keys) for j in jobs] == [3, 3, 2, 3, 3, 2]
    assert [j.controller for j in jobs] == ["proposed"] * 3 + ["ntsmc"] * 3
    assert len({j.chunk_id for j in jobs}) == 6
    assert [j.chunk_id for j in make_chunks(plan, 3)] == [j.chunk_id for j in jobs]  # deterministic ids
    with pytest.raises(ValueError, match="`--chunk-size` must be an integer >= 1, got 0"):
        make_chunks(plan, 0)
    with pytest.raises(ValueError, match="needs `--runs` >= 1"):
        Study(kind="montecarlo", scenario=base(), runs=0)
    with pytest.raises(ValueError, match="`--controller` must be one of"):
        Study(kind="montecarlo", scenario=base(), runs=2, controllers=("pid",))


# ---------------------------------------------------------------------------- a plane path
def _pose_base():
    from fosmc.config import load_scenario

    return load_scenario("circle").replace({"time.final": 1.0})


def test_a_monte_carlo_of_a_plane_path_has_pose_metrics_and_its_draws(tmp_path):
    """The offsets are drawn, rows hold pose_summary's metrics, equal to a direct simulation of the run;
    chunking changes no bit."""
    from fosmc.metrics import POSE_METRICS

    base = _pose_base()
    spec = Study("montecarlo", base, controllers=("backstepping", "pose_fosmc"), runs=4, seed=5, save_series=True)
    result = run_study(spec, tmp_path / "one", SerialExecutor(), chunk_size=1, plot=False)
    table = result.table
    assert table["success"].all() and len(table) == 8
    assert set(POSE_METRICS) - {"peak_grip"} <= set(table.columns) and "l2_y" in table.columns
    assert {"draw.initial_offset_x", "draw.initial_offset_theta"} <= set(table.columns)
    run, _ = run_scenario(base, 5, 2)
    assert run.initial.offset[0] == table.set_index(["controller", "run"]).loc[("pose_fosmc", 2), "draw.initial_offset_x"]
    direct = summary(simulate(run, "pose_fosmc", record=("pose_error", "position_error", "cross_track", "tau")))
    row = table.set_index(["controller", "run"]).loc[("pose_fosmc", 2)]
    for key, value in direct.items():
        assert row[key] == value[0], key
    other = run_study(spec, tmp_path / "two", SerialExecutor(), chunk_size=3, plot=False)
    pd.testing.assert_frame_equal(other.table, table, check_exact=True)


def test_an_uncertainty_of_the_other_task_is_refused():
    with pytest.raises(ScenarioError, match=r"`uncertainty.initial_error_y` draws a field of the chart"):
        _pose_base().replace({"uncertainty.initial_error_y": [0.0, 0.1]})
    with pytest.raises(ScenarioError, match=r"`uncertainty.initial_offset_x` draws a field of a plane path"):
        base().replace({"uncertainty.initial_offset_x": [0.0, 0.1]})


def test_a_sweep_over_an_infeasible_path_is_refused_before_it_runs(tmp_path):
    from fosmc.experiments.engine.sweep import parse_grid

    spec = Study("sweep", _pose_base(), controllers=("backstepping",),
                 grid=(parse_grid("reference.path.speed=0.4,3.0", _pose_base()),))
    with pytest.raises(ValueError, match=r"circle path is infeasible .*`reference.limits.max_wheel_speed`"):
        plan_study(spec)
