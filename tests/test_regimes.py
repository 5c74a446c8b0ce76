"""Issue 11: gain-matched ablations, regime maps, claims over distributions, sensitivity."""

from __future__ import annotations

import numpy as np
import pytest

from fosmc.config import apply_overrides, load_scenario
from fosmc.controllers import Measurement, build_controller
from fosmc.metrics import l2_norm
from fosmc.simulation import simulate


@pytest.fixture(scope="module")
def short():
    """The paper scenario on a 0.3 s horizon: every piece of the controller is active."""
    return apply_overrides(load_scenario("paper"), {"time.final": 0.3})


# ------------------------------------------------------------------ 11.1 matched ablation
def test_matched_ablation_differs_from_proposed_by_exactly_q_chi_bar(short):
    """u_proposed − u_matched = Qχ̄ at every sample of a recorded closed loop.

    Both controllers see the same measurements; their states (GL memory, Ĥ) do not depend
    on u, so the only difference is the Qχ̄ of Δ — i.e. the two coincide when Q = 0.
    """
    run = simulate(short, "proposed", record=("chi", "chi_dot", "chi_d", "chi_d_dot", "chi_d_ddot"))
    from fosmc.problem import Problem

    reference = Problem.from_scenarios(short).reference
    ctrls = {name: build_controller(name, short) for name in ("proposed", "proposed_delta0_matched", "proposed_delta0")}
    states = {}
    Q = np.array(short.controller.Q)
    worst, gap_delta0 = 0.0, 0.0
    for n, t in enumerate(run.t):
        m = Measurement(run["chi"][n].copy(), run["chi_dot"][n].copy())
        ref = reference.sample(float(t))
        u = {}
        for name, c in ctrls.items():
            if name not in states:
                states[name] = c.init(1, m, ref)
            u[name], states[name] = c.step(float(t), m, ref, states[name])
        e = run["chi_d"][n] - run["chi"][n]
        worst = max(worst, float(np.max(np.abs(u["proposed"] - u["proposed_delta0_matched"] - Q * e))))
        gap_delta0 = max(gap_delta0, float(np.max(np.abs(u["proposed_delta0_matched"] - u["proposed_delta0"]))))
    scale = float(np.max(np.abs(run["chi_d"] - run["chi"]))) * float(Q.max())
    assert worst <= 1e-9 * max(scale, 1.0)
    assert gap_delta0 > 1e-3  # the matched ablation is not the paper's Δ = 0: it keeps r/(2π²)


def test_matched_ablation_equals_proposed_when_q_is_zero(short):
    """Closed loop: proposed with Q = 0 and the matched ablation are the same run, bit for bit.

    Q > 0 is required by the schema (Theorem 4.1 needs QA = 2P > 0), so Q is zeroed on the
    built controller; the matched ablation ignores Q altogether.
    """
    proposed = build_controller("proposed", short)
    proposed.Q = np.zeros_like(proposed.Q)
    a = simulate(short, proposed, record=("error", "u"))
    b = simulate(short, "proposed_delta0_matched", record=("error", "u"))
    np.testing.assert_array_equal(a["u"], b["u"])
    np.testing.assert_array_equal(l2_norm(a, "error"), l2_norm(b, "error"))
    c = simulate(short, "proposed", record=("u",))
    assert np.max(np.abs(c["u"] - a["u"])) > 0  # with the shipped Q the two differ


# ------------------------------------------------------------------ 11.2 regime maps
def test_regime_map_cell_equals_the_point_simulated_alone(short):
    """A map cell (batched with its neighbours, per-run gains) equals that point run alone, bit for bit."""
    from fosmc.experiments.regimes.maps import AXES, axis_values, point_overrides, regime_maps

    maps = regime_maps(short, ("delta",), n=3, final=0.2)
    m = maps["delta"]
    assert m.x.tolist() == axis_values(AXES["attenuation"], short, 3).tolist()
    assert float(short.controller.attenuation) in m.x and 1.0 in m.y  # the shipped gains are a cell
    i, j = 0, 2  # P₁ × 0.01, π = 5: not the shipped point, so the per-run gains matter
    base = apply_overrides(short, {"time.final": 0.2})
    point = apply_overrides(base, point_overrides(base, {"attenuation": m.x[j], "p1_scale": m.y[i]}))
    assert point.controller.P1[0] == pytest.approx(0.01 * short.controller.P1[0])
    alone = {name: l2_norm(simulate(point, name, record=("error",)), "error")[0]
             for name in ("proposed", "proposed_delta0", "proposed_delta0_matched")}
    for name, value in alone.items():
        np.testing.assert_array_equal(m.l2[name][i, j], value)
    np.testing.assert_array_equal(m.ratio("proposed_delta0")[i, j], alone["proposed_delta0"] / alone["proposed"])
    # NTSMC ignores the proposed family's gains: one run, the same in every cell.
    assert np.all(m.l2["ntsmc"] == m.l2["ntsmc"][0, 0])


# ------------------------------------------------------------------ 11.3 bootstrap
def test_bootstrap_interval_covers_a_known_median_at_about_the_nominal_rate():
    """Lognormal ratios with median 0.52: one interval covers it, and ~95 % of 200 intervals do."""
    from fosmc.experiments.regimes.claims import bootstrap_median

    true = 0.52
    rng = np.random.default_rng(11)
    med, lo, hi = bootstrap_median(true * np.exp(0.2 * rng.standard_normal(200)), seed=1)
    assert lo < true < hi and lo < med < hi and hi - lo < 0.05
    covered = 0
    reps = 200
    for k in range(reps):
        x = true * np.exp(0.2 * rng.standard_normal(100))
        _, lo, hi = bootstrap_median(x, n_resamples=400, seed=k)
        covered += lo <= true <= hi
    # Binomial(200, 0.95) lies in [181, 199] with probability > 0.999.
    assert 181 <= covered <= 199, covered
    # Same seed, same interval; the level is honoured.
    assert bootstrap_median(x, seed=3) == bootstrap_median(x, seed=3)
    assert np.ptp(bootstrap_median(x, seed=3, level=0.5)[1:]) < np.ptp(bootstrap_median(x, seed=3, level=0.99)[1:])


def test_bootstrap_interval_agrees_with_scipy_percentile_bootstrap():
    from scipy.stats import bootstrap

    from fosmc.experiments.regimes.claims import bootstrap_median

    x = np.random.default_rng(5).gamma(3.0, size=150)
    _, lo, hi = bootstrap_median(x, n_resamples=20000, seed=2)
    ref = bootstrap((x,), np.median, n_resamples=20000, method="percentile", random_state=np.random.default_rng(9))
    assert lo == pytest.approx(ref.confidence_interval.low, rel=0.03)
    assert hi == pytest.approx(ref.confidence_interval.high, rel=0.03)


# ------------------------------------------------------------------ 11.4 sensitivity
def test_sensitivity_ranks_a_synthetic_case_including_a_non_monotone_input():
    """Y = 3 x₁ + 2 x₂² + 0.3 x₃ + noise, x uniform on [−1, 1]: order x₁, x₂, x₃, then x₄ ≈ 0."""
    from fosmc.experiments.regimes.claims import sensitivity

    rng = np.random.default_rng(4)
    x = {f"x{i}": rng.uniform(-1, 1, 200) for i in range(1, 5)}
    y = 3 * x["x1"] + 2 * x["x2"] ** 2 + 0.3 * x["x3"] + 0.1 * rng.standard_normal(200)
    rows = sensitivity(x, y)
    assert [r["name"] for r in rows] == ["x1", "x2", "x3", "x4"]
    s = {r["name"]: r for r in rows}
    # Analytic first-order indices: Var(3x₁) = 3, Var(2x₂²) = 4·(1/5 − 1/9) = 16/45, Var(0.3x₃) = 0.03.
    total = 3 + 16 / 45 + 0.03 + 0.01
    assert s["x1"]["first_order"] == pytest.approx(3 / total, abs=0.05)
    assert s["x2"]["first_order"] == pytest.approx(16 / 45 / total, abs=0.05)
    assert abs(s["x4"]["first_order"]) < 0.03
    assert s["x1"]["rho"] > 0.9 and abs(s["x2"]["rho"]) < 0.2  # rank correlation misses x₂; the index does not


# ------------------------------------------------------------------ 11.5 the section
def test_section_writes_its_figures_and_the_markdown_renders_as_report_blocks(tmp_path):
    """A tiny section (2 × 2 grids, 6 draws, 0.1 s): every figure exists, the text names each part."""
    from fosmc.experiments.regimes.report import section
    from fosmc.render import parse_markdown, render_html, render_markdown

    md, figs, data = section({"folder": tmp_path, "scenario": "paper", "grid": 2, "draws": 6, "final": 0.1,
                              "workers": 1, "n_resamples": 200})
    assert md.startswith("## Where the paper's pieces matter")
    names = {p.name for p in figs}
    assert {"regimes_paper_delta.png", "regimes_paper_fractional.png", "regimes_claims_paper.png",
            "regimes_sensitivity_paper.png"} <= names
    assert all(p.is_file() and p.stat().st_size > 10_000 for p in figs)
    assert "Horizon shortened to 0.1 s" in md and "verdict over the draws" in md and "(3.9) left / right" in md
    assert "matched on the run" in md and "9 Gaussian nodes" in md  # the network's scope is stated
    assert data["claims_over_draws"]["scenario"] == "paper" and set(data["claims_over_draws"]["claims"]) == set("abcdefg")
    assert (tmp_path / "regimes.json").is_file()
    blocks = parse_markdown(md)
    kinds = [b.kind for b in blocks]
    assert kinds.count("figure") == len(figs) and "table" in kinds
    table = next(b for b in blocks if b.kind == "table" and "claim" in b.headers)
    assert all(len(r) == len(table.headers) for r in table.rows)  # escaped pipes did not split cells
    html = render_html(blocks, tmp_path, "t")
    assert "missing" not in html and html.count("<img") == len(figs)
    assert "Where the paper's pieces matter" in render_markdown(blocks)
    assert section({"folder": tmp_path, "quick": True}) == ("", [], {})


def test_section_survives_runs_that_stop_early(tmp_path):
    """Every map run stops at t = 0 (|χ̄(0)| = 0.3 m > 0.29 m); some draws do not: no warning, NaN shown as n/a."""
    from fosmc.experiments.regimes.report import section

    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.05, "stop.max_error": [0.29, 3.0]})
    md, figs, _ = section({"folder": tmp_path, "scenarios": [scn], "grid": 2, "draws": 4, "workers": 1,
                           "n_resamples": 100})
    assert "no cell of 4" in md and len(figs) >= 4


def test_regimes_command_writes_its_folder_and_refuses_a_users_folder(tmp_path):
    from typer.testing import CliRunner

    from fosmc.cli import app

    out = tmp_path / "reg"
    args = ["regimes", "--out", str(out), "-s", "paper", "--grid", "2", "--draws", "0", "--final", "0.05", "-j", "1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert {"regimes.md", "regimes.json", "regimes_paper_delta.png"} <= {p.name for p in out.iterdir()}
    assert CliRunner().invoke(app, args).exit_code == 0  # its own folder is replaced
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "data.txt").write_text("keep")
    result = CliRunner().invoke(app, ["regimes", "--out", str(mine), "--grid", "2", "--draws", "0", "--final", "0.05"])
    assert result.exit_code == 2 and "did not make" in result.output and (mine / "data.txt").read_text() == "keep"
    assert CliRunner().invoke(app, args[:-4] + ["--final", "-1"]).exit_code == 2


@pytest.mark.parametrize("kind", ["local", "threads"])
def test_maps_and_claims_side_by_side_on_a_shared_executor_equal_the_serial_numbers(tmp_path, kind):
    """With several workers the claims and the maps run at once on the caller's executor; nothing moves."""
    from fosmc.experiments.engine.executors import make_executor
    from fosmc.experiments.regimes.report import RegimesContext, compute, to_json

    sizes = dict(scenarios=("paper",), grid=2, draws=3, final=0.1, n_resamples=50)
    serial = compute(RegimesContext(folder=tmp_path, workers=1, **sizes))
    with make_executor(kind, workers=2) as executor:
        shared = compute(RegimesContext(folder=tmp_path, executor=executor, **sizes))
        assert executor.workers == 2  # still open: the caller closes it
    a, b = to_json(serial), to_json(shared)
    a.pop("timing"), b.pop("timing")
    assert a == b


# ------------------------------------------------------------------ issue 16
def test_the_matched_network_ablation_is_matched_on_the_run():
    """Its learning rate is λ × (median ‖ξ‖² along the cell's proposed run) / (mean along the reference)."""
    from fosmc.experiments.regimes.maps import (MATCHED_PAIR, reference_xi_squared, regime_maps, simulate_l2,
                                           xi_squared_median)

    base = apply_overrides(load_scenario("paper"), {"time.final": 0.5})
    m = regime_maps(base, ["network_rate"], n=2, workers=1)["network_rate"]
    i, j = m.shipped_index()
    run = simulate(base, "proposed", record=("error", "error_rate"))
    xi2 = xi_squared_median(run, [base])[0]
    ref = reference_xi_squared(base)
    assert 0.0 < xi2 < ref  # the run sees less than the reference at zero error
    assert m.matched_gain[i, j] == pytest.approx(xi2 / ref, rel=1e-12)
    pair = simulate_l2((MATCHED_PAIR, [base]))
    assert pair["xi2"][0] == xi2 and np.array_equal(pair["l2"][0], l2_norm(run)[0])
    lam = base.controller.network.learning_rate
    matched = apply_overrides(base, {"controller.network.learning_rate": lam * xi2 / ref})
    got = simulate_l2(("proposed_no_nn_matched", [matched]))["l2"][0]
    assert np.array_equal(pair["l2_matched"][0], got)
    assert np.array_equal(m.l2["proposed_no_nn_matched"][i, j], got)  # the cell is that run, bit for bit
    assert np.array_equal(m.l2["proposed"][i, j], l2_norm(run)[0])


def _claims_result(rows):
    from fosmc.experiments.regimes.claims import ClaimsResult

    return ClaimsResult("s", 10, 0, 1.0, {}, {}, {"x": ["holds"] * 10}, {"x": "x"},
                        [{"claim": "x", **r} for r in rows], [], 0.95)


@pytest.mark.parametrize("rows, want", [
    ([{"measure": "l2", "median": 0.5, "lo": 0.4, "hi": 0.6}], "holds"),
    ([{"measure": "l2", "median": 1.5, "lo": 1.3, "hi": 1.6}], "does not hold"),
    ([{"measure": "l2", "median": 1.0, "lo": 0.995, "hi": 1.002}], "no measurable difference"),
    ([{"measure": "l2", "median": 0.985, "lo": 0.98, "hi": 0.995}], "no measurable difference"),  # CI reaches the band
    ([{"measure": "l2", "median": 0.5, "lo": 0.4, "hi": 0.6}, {"measure": "fluct", "median": 1.5, "lo": 1.34,
      "hi": 1.61}], "partly"),  # claim (c) of issue 16: holds in 24 % of draws, not "holds"
    ([{"measure": "hinf", "median": 1e-6, "lo": 1e-7, "hi": 1e-5},
      {"measure": "hinf_contrast", "median": 1e-6, "lo": 1e-7, "hi": 1e-5}], "does not discriminate"),
    ([{"measure": "hinf", "median": 1e-6, "lo": 1e-7, "hi": 1e-5},
      {"measure": "hinf_contrast", "median": 2.0, "lo": 1.5, "hi": 3.0}], "holds"),
])
def test_the_verdict_over_the_draws_comes_from_the_interval_of_the_median(rows, want):
    assert _claims_result(rows).verdict("x") == want


def test_delta_attribution_splits_the_effect_per_cell():
    """share of r/(2π²) = 1 − (ρ_matched − 1)/(ρ_Δ=0 − 1) where Δ = 0 is worse by more than 1 %."""
    from fosmc.experiments.regimes.maps import MAPS, RegimeMap
    from fosmc.experiments.regimes.report import delta_attribution

    l2p = np.ones((2, 2, 2))
    # rows: P₁ × 0.01, × 1; columns: π = 0.05, 1.17 (shipped)
    d0 = np.array([[[3.0, 2.0], [1.132, 1.16]], [[1.0, 1.005], [1.0, 1.0]]])
    dm = np.array([[[1.0, 1.0], [1.003, 1.108]], [[1.0, 1.0], [1.0, 1.0]]])
    ok = np.ones((2, 2), dtype=bool)
    m = RegimeMap(MAPS["delta"], "s", np.array([0.05, 1.17]), np.array([0.01, 1.0]),
                  {"proposed": l2p, "proposed_delta0": d0, "proposed_delta0_matched": dm},
                  {"proposed": ok, "proposed_delta0": ok, "proposed_delta0_matched": ok}, (1.17, 1.0), 1.0)
    rows = delta_attribution(m)
    shipped = [r for r in rows if r["where"].startswith("shipped")]
    assert [(r["p1_scale"], r["attenuation"]) for r in shipped] == [(0.01, 1.17), (1.0, 1.17)]
    # the issue's numbers at P₁ × 0.01, shipped π: Qχ̄ carries about 2/3 of Δ's Θ benefit
    assert shipped[0]["share_gain"] == [pytest.approx(1 - 0.003 / 0.132), pytest.approx(1 - 0.108 / 0.16)]
    assert 1 - shipped[0]["share_gain"][1] == pytest.approx(0.675)
    assert shipped[1]["share_gain"] == [None, None]  # Δ = 0 not worse by > 1 %: no share
    most = next(r for r in rows if "most" in r["where"])
    assert (most["p1_scale"], most["attenuation"]) == (0.01, 0.05)
    assert most["share_gain"] == [pytest.approx(1.0), pytest.approx(1.0)]


def test_no_cell_is_named_where_delta_matters_most_when_it_matters_in_none():
    """Where Δ = 0 stops (ρ = ∞) or ties everywhere else, no row claims "Δ matters most" (circle's map)."""
    from fosmc.experiments.regimes.maps import MAPS, RegimeMap
    from fosmc.experiments.regimes.report import delta_attribution

    l2p = np.ones((2, 2, 2))
    d0 = np.array([[[np.inf, np.inf], [np.inf, np.inf]], [[1.001, 0.998], [0.9995, 1.002]]])
    dm = np.ones((2, 2, 2))
    ok = np.ones((2, 2), dtype=bool)
    stopped = np.array([[False, False], [True, True]])
    m = RegimeMap(MAPS["delta"], "s", np.array([0.05, 1.17]), np.array([0.01, 1.0]),
                  {"proposed": l2p, "proposed_delta0": d0, "proposed_delta0_matched": dm},
                  {"proposed": ok, "proposed_delta0": stopped, "proposed_delta0_matched": ok}, (1.17, 1.0), 1.0)
    rows = delta_attribution(m)
    assert [r["where"] for r in rows] == ["shipped π", "shipped π"]


def test_figure_labels_use_mathtext():
    from fosmc.experiments.regimes.report import tex

    assert tex("learning rate Λ_H = λ") == r"learning rate $\Lambda_H = \lambda$"
    assert "$D^{\\alpha+1}\\bar\\chi$" in tex("fractional term D^(α+1)χ̄ of (3.1)")


def test_the_claims_refuse_a_plane_path_the_maps_do_not():
    """The claims (a)–(g) are the paper's chart claims; a plane path gets the maps of pose_fosmc's pieces."""
    from fosmc.experiments.regimes.claims import claims_over_draws
    from fosmc.experiments.regimes.maps import POSE_MAPS, maps_for, n_runs

    circle = load_scenario("circle")
    with pytest.raises(ValueError, match="tracks a plane path.*checked on the chart scenarios only"):
        claims_over_draws(circle, draws=2)
    assert maps_for(circle) is POSE_MAPS and all(s.proposed == "pose_fosmc" for s in POSE_MAPS.values())
    assert n_runs(circle, n=2) > 0


# ------------------------------------------------------------------ issue 18 §5: maps on a plane path
@pytest.fixture(scope="module")
def circle_short():
    return apply_overrides(load_scenario("circle"), {"time.final": 0.4})


def test_pose_map_axes_are_pose_fosmc_gains(circle_short):
    from fosmc.experiments.regimes.maps import AXES, point_overrides

    g = circle_short.pose_fosmc
    assert [AXES[k].shipped(circle_short) for k in ("attenuation", "learning_rate", "alpha", "payload")] == [
        g.attenuation, g.network.learning_rate, g.alpha, circle_short.mismatch.mass]
    ov = point_overrides(circle_short, {"p1_scale": 0.5, "attenuation": 2.0, "learning_rate": 3.0, "alpha": 0.6})
    assert ov == {"pose_fosmc.P1": [0.5 * p for p in g.P1], "pose_fosmc.attenuation": 2.0,
                  "pose_fosmc.network.learning_rate": 3.0, "pose_fosmc.alpha": 0.6}
    assert not any(k.startswith("controller.") for k in ov)


def test_pose_regime_map_cell_equals_the_point_simulated_alone(circle_short):
    """A cell of a plane path's map (batched, per-run gains) is that point run alone, bit for bit; ρ is on
    L²[‖p_d − p‖] and L²[e_θ]."""
    from fosmc.experiments.regimes.maps import AXES, axis_values, channel_l2, point_overrides, regime_maps

    maps = regime_maps(circle_short, ("delta", "fractional"), n=2)
    m = maps["delta"]
    assert m.spec.proposed == "pose_fosmc" and set(m.l2) == {"pose_fosmc", "pose_fosmc_delta0",
                                                             "pose_fosmc_delta0_matched"}
    assert m.x.tolist() == axis_values(AXES["attenuation"], circle_short, 2).tolist()
    assert float(circle_short.pose_fosmc.attenuation) in m.x and 1.0 in m.y  # the shipped gains are a cell
    i, j = 0, 1  # P₁ × 0.01, π = 5: not the shipped point
    point = apply_overrides(circle_short, point_overrides(circle_short, {"attenuation": m.x[j], "p1_scale": m.y[i]}))
    assert point.pose_fosmc.P1[0] == pytest.approx(0.01 * circle_short.pose_fosmc.P1[0])
    for name in m.l2:
        alone = simulate(point, name, record=("pose_error", "position_error"))
        want = [l2_norm(alone, "position_error")[0, 0], l2_norm(alone, "pose_error")[0, 2]]
        np.testing.assert_array_equal(m.l2[name][i, j], want, err_msg=name)
        np.testing.assert_array_equal(channel_l2(alone, "pose")[0], want)
    np.testing.assert_array_equal(m.ratio("pose_fosmc_delta0")[i, j],
                                  m.l2["pose_fosmc_delta0"][i, j] / m.l2["pose_fosmc"][i, j])
    f = maps["fractional"]
    assert np.all(f.l2["pose_fosmc_integer"] == f.l2["pose_fosmc_integer"][:, :1])  # α does not change it: shared
    assert np.any(f.l2["pose_fosmc"][:, 0] != f.l2["pose_fosmc"][:, 1])


def test_regimes_command_on_a_plane_path_from_a_fresh_folder(tmp_path, monkeypatch):
    """`fosmc regimes -s circle --grid 2` with a relative --out: the four maps of pose_fosmc's pieces, labelled
    with its channels and symbols, and the claims said to be the chart's."""
    from typer.testing import CliRunner

    from fosmc.cli import app

    monkeypatch.chdir(tmp_path)
    args = ["regimes", "-s", "circle", "--grid", "2", "--final", "0.2", "-j", "1", "--out", "out/reg"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "checked on the chart scenarios only" in result.output
    out = tmp_path / "out" / "reg"
    assert {f"regimes_circle_{k}.png" for k in ("delta", "network_rate", "network_model", "fractional")} <= {
        p.name for p in out.iterdir()}
    md = (out / "regimes.md").read_text(encoding="utf-8")
    assert "On plane paths" in md and "ρ_p" in md and "ρ_θ" in md and "Qζ" in md and "claims (a)–(g)" in md
    assert "## The claims over" not in md and "ρ_y" not in md  # no chart claims, no chart channels
    import json

    data = json.loads((out / "regimes.json").read_text(encoding="utf-8"))
    assert data["maps"]["circle"]["delta"]["proposed"] == "pose_fosmc"
    assert data["maps"]["circle"]["delta"]["channels"] == ["‖p_d − p‖", "e_θ"]
    assert CliRunner().invoke(app, args).exit_code == 0  # its own folder is replaced
