"""Figures of merit against closed forms on analytic series (Results built directly)."""

import math

import numpy as np
import pytest

from fosmc import metrics
from fosmc.metrics import METRICS
from fosmc.result import Result

A, B_AMP, OMEGA, T_END = 0.3, 0.2, 2.0, 5.0


def make_result(t, error, tau=None, success=None, **extra):
    """A Result from arrays shaped (n_t, B, k)."""
    series = {"error": np.asarray(error, dtype=float)}
    if tau is not None:
        series["tau"] = np.asarray(tau, dtype=float)
    series.update(extra)
    batch = series["error"].shape[1]
    success = np.ones(batch, bool) if success is None else np.asarray(success)
    return Result(t=t, series=series, success=success, message=tuple("ok" if s else "stopped" for s in success))


def sine_exp(n, T=T_END, amps=((A, B_AMP),)):
    """error = [a sin(ωt), b e^{−t}] for each (a, b) in ``amps`` (one run each)."""
    t = np.linspace(0.0, T, n)
    e = np.stack([np.stack([a * np.sin(OMEGA * t), b * np.exp(-t)], axis=-1) for a, b in amps], axis=1)
    return t, e


def ise_exact(T=T_END, a=A, b=B_AMP):
    return np.array([a**2 * (T / 2 - math.sin(2 * OMEGA * T) / (4 * OMEGA)), b**2 * (1 - math.exp(-2 * T)) / 2])


# ---------------------------------------------------------------- L², ISE, IAE
def test_l2_and_ise_match_closed_forms():
    t, e = sine_exp(5001)
    res = make_result(t, e)
    exact = ise_exact()
    np.testing.assert_allclose(metrics.ise(res), exact[None], rtol=1e-6)
    np.testing.assert_allclose(metrics.l2_norm(res), np.sqrt(exact / T_END)[None], rtol=1e-6)
    # the whole vector: sqrt((1/T) ∫ ‖χ̄‖² dt), eq. (5.1) as printed
    np.testing.assert_allclose(metrics.l2_norm(res, per_channel=False), [math.sqrt(exact.sum() / T_END)], rtol=1e-6)
    assert metrics.l2_norm(res).shape == (1, 2) and metrics.l2_norm(res, per_channel=False).shape == (1,)


def test_trapezoid_converges_at_second_order():
    exact = ise_exact()
    errors = []
    for n in (101, 201, 401, 801):  # h halves each time
        t, e = sine_exp(n)
        errors.append(np.abs(metrics.ise(make_result(t, e))[0] - exact))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 4.0, rtol=0.05)


def test_iae_matches_closed_forms():
    T = 4 * math.pi / OMEGA  # four half periods of the sine
    t, e = sine_exp(8001, T=T)
    got = metrics.iae(make_result(t, e))[0]
    np.testing.assert_allclose(got, [A * 4 * 2 / OMEGA, B_AMP * (1 - math.exp(-T))], rtol=1e-6)


def test_windows_select_the_samples_inside():
    t, e = sine_exp(5001)
    res = make_result(t, e)
    t0, t1 = 1.0, 3.0
    exp_part = B_AMP**2 * (math.exp(-2 * t0) - math.exp(-2 * t1)) / 2
    np.testing.assert_allclose(metrics.ise(res, t_start=t0, t_end=t1)[0, 1], exp_part, rtol=1e-6)
    np.testing.assert_allclose(metrics.l2_norm(res, t_start=t0, t_end=t1)[0, 1], math.sqrt(exp_part / (t1 - t0)), rtol=1e-6)
    # only t_start: to the end of the horizon
    tail = B_AMP**2 * (math.exp(-2 * t0) - math.exp(-2 * T_END)) / 2
    np.testing.assert_allclose(metrics.ise(res, t_start=t0)[0, 1], tail, rtol=1e-6)
    # an endpoint between samples: the kept samples define the interval
    coarse = make_result(*sine_exp(11))  # h = 0.5
    np.testing.assert_array_equal(metrics.ise(coarse, t_start=0.7, t_end=2.2), metrics.ise(coarse, t_start=1.0, t_end=2.0))


# ---------------------------------------------------------------- max, settling, reaching
def test_max_abs_after_a_settling_window():
    t, e = sine_exp(5001)
    res = make_result(t, e)
    got = metrics.max_abs(res, after=2.0)[0]
    np.testing.assert_allclose(got, [A, B_AMP * math.exp(-2.0)], rtol=1e-6)
    np.testing.assert_allclose(metrics.max_abs(res)[0], [A, B_AMP], rtol=1e-6)


@pytest.mark.parametrize("n", [101, 1001])
def test_settling_time_of_a_decaying_exponential(n):
    """|e^{−t}| ≤ 0.05 from t = ln 20 on; found to better than the grid spacing."""
    t = np.linspace(0.0, 6.0, n)
    h = t[1] - t[0]
    e = np.stack([np.exp(-t), -2 * np.exp(-t)], axis=-1)[:, None, :]  # second channel negative
    ts = metrics.settling_time(make_result(t, e), band=(0.05, 0.1))[0]
    np.testing.assert_allclose(ts, math.log(20.0), atol=0.05 * h)  # interpolated: O(h²), ≪ h


def test_settling_time_edge_cases():
    t = np.linspace(0.0, 10.0, 1001)
    e = np.stack([0.001 * np.sin(t), 0.5 * np.cos(3 * t)], axis=-1)[:, None, :]
    ts = metrics.settling_time(make_result(t, e), band=0.01)[0]
    assert ts[0] == 0.0  # never left the band: settled from the start
    assert ts[1] == math.inf  # outside at the end: never settles
    # leaving the band again later resets the settling time ("for good")
    bump = np.exp(-t) + 0.5 * np.exp(-((t - 7.0) ** 2) / 0.01)
    ts_bump = metrics.settling_time(make_result(t, bump[:, None, None]), band=0.05)[0, 0]
    assert 7.0 < ts_bump < 7.5


def test_reaching_time_is_the_first_arrival():
    t = np.linspace(0.0, 5.0, 2001)
    h = t[1] - t[0]
    r = 0.5 * np.exp(-2 * t)
    r = np.where(t > 3.0, 0.02 * np.sign(np.sin(200 * t)), r)  # chattering later does not count
    res = make_result(t, np.zeros((t.size, 1, 2)), r=np.stack([r, np.full_like(r, 1.0)], -1)[:, None, :])
    tr = metrics.reaching_time(res, threshold=0.01)[0]
    np.testing.assert_allclose(tr[0], math.log(50.0) / 2, atol=0.05 * h)
    assert tr[1] == math.inf


# ---------------------------------------------------------------- torque metrics
def test_total_variation_of_a_square_wave_and_its_grid_dependence():
    t = np.linspace(0.0, 1.0, 1000)  # 1000 samples, no sample at a switching instant
    amp, freq = 3.0, 5.0
    square = amp * np.sign(np.sin(2 * math.pi * freq * t + 0.1))
    switches = np.count_nonzero(np.diff(square))
    assert switches == 10  # two per period at 5 Hz over one second (the phase avoids t = 0)
    smooth = amp * np.sin(2 * math.pi * t)
    tau = np.stack([square, smooth], axis=-1)[:, None, :]
    tv = metrics.chattering(make_result(t, np.zeros_like(tau), tau=tau))[0]
    assert tv[0] == pytest.approx(2 * amp * switches, rel=1e-12)
    assert tv[1] == pytest.approx(4 * amp, rel=1e-4)  # ∫|τ̇| dt of one sine period
    # switching every sample: the index grows with the number of samples
    tvs = []
    for n in (100, 200):
        tt = np.linspace(0, 1, n)
        alt = amp * (-1.0) ** np.arange(n)
        tau = np.stack([alt, alt], -1)[:, None, :]
        tvs.append(metrics.chattering(make_result(tt, np.zeros_like(tau), tau=tau))[0, 0])
    np.testing.assert_allclose(tvs, [2 * amp * 99, 2 * amp * 199])


def test_control_energy_and_peak_torque():
    t = np.linspace(0.0, T_END, 5001)
    amp, c = 4.0, -1.5
    tau = np.stack([amp * np.cos(OMEGA * t), np.full_like(t, c)], axis=-1)[:, None, :]
    res = make_result(t, np.zeros_like(tau), tau=tau)
    exact = amp**2 * (T_END / 2 + math.sin(2 * OMEGA * T_END) / (4 * OMEGA)) + c**2 * T_END
    np.testing.assert_allclose(metrics.control_energy(res), [exact], rtol=1e-6)
    np.testing.assert_allclose(metrics.peak_torque(res), [amp], rtol=0)
    tau2 = tau.copy()
    tau2[100, 0, 1] = -9.0
    assert metrics.peak_torque(make_result(t, np.zeros_like(tau), tau=tau2))[0] == 9.0


# ---------------------------------------------------------------- batches, failures, summary
def batch_result(success=(True, True, True)):
    t, e = sine_exp(2001, amps=((0.3, 0.2), (0.1, 0.5), (0.05, 0.05)))
    tau = np.stack([3 * np.cos(t)[:, None] * np.arange(1, 4), np.sign(np.sin(40 * t))[:, None] * np.ones(3)], axis=-1)
    r = 0.4 * np.exp(-3 * t)[:, None, None] * np.ones((1, 3, 2))
    return make_result(t, e, tau=tau, success=np.array(success), r=r)


ALL_METRICS = [
    lambda r: metrics.l2_norm(r),
    lambda r: metrics.l2_norm(r, per_channel=False, t_start=1.0),
    lambda r: metrics.ise(r, t_end=2.0),
    lambda r: metrics.iae(r),
    lambda r: metrics.max_abs(r, after=1.0),
    lambda r: metrics.settling_time(r, band=(0.02, 0.02)),
    lambda r: metrics.reaching_time(r, threshold=0.01),
    lambda r: metrics.control_energy(r),
    lambda r: metrics.chattering(r),
    lambda r: metrics.peak_torque(r),
]


@pytest.mark.parametrize("metric", ALL_METRICS)
def test_a_batch_equals_single_runs(metric):
    res = batch_result()
    batch = metric(res)
    for b in range(res.batch_size):
        np.testing.assert_array_equal(metric(res.run(b)), batch[b : b + 1])


@pytest.mark.parametrize("metric", ALL_METRICS)
def test_a_failed_run_gets_nan_and_leaves_the_others_alone(metric):
    good = batch_result()
    failed = batch_result(success=(True, False, True))
    stop = 700  # the failed run holds NaN after its stop, as the simulator records it
    for values in failed.series.values():
        values[stop:, 1] = np.nan
    got, ref = metric(failed), metric(good)
    assert np.all(np.isnan(got[1]))
    np.testing.assert_array_equal(got[[0, 2]], ref[[0, 2]])


def test_summary_keys_values_and_defaults():
    res = batch_result()
    s = metrics.summary(res, reach=0.01)
    expected = [
        "l2_y", "l2_theta", "ise_y", "ise_theta", "iae_y", "iae_theta", "max_after_settle_y",
        "max_after_settle_theta", "settling_time_y", "settling_time_theta", "control_energy",
        "chattering_right", "chattering_left", "peak_torque", "reaching_time_y", "reaching_time_theta",
    ]
    assert list(s) == expected
    assert set(s) <= set(METRICS) and all(v.shape == (3,) for v in s.values())
    assert all(METRICS[k].unit and METRICS[k].description and METRICS[k].lower_is_better for k in s)
    np.testing.assert_array_equal(s["l2_theta"], metrics.l2_norm(res)[:, 1])
    np.testing.assert_array_equal(s["max_after_settle_y"], metrics.max_abs(res, after=2.0)[:, 0])  # 2 s default
    np.testing.assert_array_equal(s["settling_time_theta"], metrics.settling_time(res, band=(0.01, 0.01))[:, 1])
    np.testing.assert_array_equal(s["chattering_left"], metrics.chattering(res)[:, 1])
    assert "reaching_time_y" not in metrics.summary(res)  # only on request
    # a short horizon caps the settling window at half of it
    t, e = sine_exp(301, T=3.0)
    short = make_result(t, e)
    s_short = metrics.summary(short)
    np.testing.assert_array_equal(s_short["max_after_settle_y"], metrics.max_abs(short, after=1.5)[:, 0])
    assert "control_energy" not in s_short  # no torque series, no torque metrics
    # failed runs: NaN in every entry
    failed = metrics.summary(batch_result(success=(True, False, True)), reach=0.01)
    assert all(np.isnan(v[1]) and not np.isnan(v[0]) for v in failed.values())


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda r: metrics.settling_time(r, band=0.0), "`band` must be finite and > 0"),
        (lambda r: metrics.settling_time(r, band=(0.1, 0.1, 0.1)), r"`band` must be a scalar, one value per channel \(2,\)"),
        (lambda r: metrics.ise(r, t_start=3.0, t_end=2.0), "`t_start` must be < `t_end`, got 3.0 >= 2.0"),
        (lambda r: metrics.l2_norm(r, t_start=4.9999, t_end=4.99995), "holds 0 sample"),
        (lambda r: metrics.ise(r, t_start=float("nan")), "`t_start` must be finite"),
        (lambda r: metrics.max_abs(r, after=6.0), "`after` must not exceed the final time 5.0, got 6.0"),
        (lambda r: metrics.summary(r, settle=-1.0), r"`settle` must lie in \[0, 5.0\] s"),
        (lambda r: metrics.reaching_time(r, threshold=-1.0, name="error"), "`threshold` must be finite and > 0"),
    ],
)
def test_bad_arguments_are_named(call, needle):
    with pytest.raises(ValueError, match=needle):
        call(make_result(*sine_exp(101)))


# ---------------------------------------------------------------- the one-pass kernel, bit for bit
def _numpy_reductions(t, x, after, level):
    """The reductions as numpy spells them on a contiguous (n_t, 1, k) copy of each run (the oracle)."""
    from scipy.integrate import trapezoid

    out = []
    for b in range(x.shape[1]):
        e = np.ascontiguousarray(x[:, b:b + 1])
        a = np.abs(e)
        outside = a > level[b]
        out.append((trapezoid(e * e, x=t, axis=0)[0], trapezoid(a, x=t, axis=0)[0],
                    np.sum(np.abs(np.diff(e, axis=0)), axis=0)[0], np.max(a[after:], axis=0)[0],
                    np.where(outside.any(axis=0), e.shape[0] - 1 - np.argmax(outside[::-1], axis=0), -1)[0],
                    np.isnan(e).any(axis=0)[0]))
    return [np.stack(v) for v in zip(*out)]


@pytest.mark.parametrize("seed", range(6))
def test_one_pass_reductions_are_bit_identical_to_numpy_on_any_layout(seed):
    from fosmc.kernels.metrics import channel_stats

    rng = np.random.default_rng(seed)
    n, batch = int(rng.integers(3, 3000)), int(rng.integers(1, 5))
    t = np.arange(n) * 1e-3
    x = rng.standard_normal((n, batch, 2)) * np.exp(3 * rng.standard_normal((n, batch, 2)))
    if seed % 2:
        x[rng.integers(0, n), 0, 1] = np.nan
        x[rng.integers(0, n), -1, 0] = np.inf
    level = np.full((batch, 2), 0.5)
    after = n // 3
    ref = _numpy_reductions(t, x, after, level)
    wide = np.zeros((n, 2 * batch + 1, 2))
    wide[:, 1::2] = x  # a strided view: the values must not depend on the layout
    for values in (x, wide[:, 1::2]):
        sq, ab, tv, peak, last_out, _, nan_any, _ = channel_stats(t, values, 0, n, after, level)
        for got, want in zip((sq, ab, tv, peak, last_out, nan_any), ref):
            assert got.tobytes() == want.tobytes()


def test_summary_of_a_batch_is_bit_identical_to_each_run_alone():
    rng = np.random.default_rng(7)
    t = np.arange(4001) * 1e-3
    e = rng.standard_normal((4001, 4, 2)) * np.exp(-t / 0.3)[:, None, None] + 1e-3 * rng.standard_normal((4001, 4, 2))
    tau = rng.standard_normal((4001, 4, 2))
    res = make_result(t, e, tau, r=e * 3)
    batch = metrics.summary(res, reach=0.05)
    for b in range(4):
        alone = metrics.summary(make_result(t, e[:, b:b + 1].copy(), tau[:, b:b + 1].copy(), r=3 * e[:, b:b + 1]),
                                reach=0.05)
        for key, value in alone.items():
            assert value.tobytes() == batch[key][b:b + 1].tobytes(), key


# ---------------------------------------------------------------- full-pose runs
def pose_result(n=20001, T=20.0, success=(True, False)):
    """Two runs: e_x = 0.3 e^{−t}, e_y = 0.2 sin(2t), e_θ = 0.1; a position error 1 m before t = 5 s
    and 0.1 + 0.05 sin(πt) after; a cross-track error 0.02 cos(πt/2); τ = [sin t, cos t]."""
    t = np.linspace(0.0, T, n)
    B = len(success)
    pose_error = np.broadcast_to(np.stack([0.3 * np.exp(-t), 0.2 * np.sin(2 * t), np.full_like(t, 0.1)], -1)[:, None],
                                 (n, B, 3)).copy()
    position = np.where(t < 5.0, 1.0, 0.1 + 0.05 * np.sin(np.pi * t))
    cross = 0.02 * np.cos(np.pi * t / 2)
    tau = np.stack([np.sin(t), np.cos(t)], -1)
    series = {"pose_error": pose_error, "position_error": np.repeat(position[:, None], B, 1),
              "cross_track": np.repeat(cross[:, None], B, 1), "tau": np.repeat(tau[:, None], B, 1),
              "grip_used": np.repeat(np.abs(tau)[:, None] * 0.5, B, 1)}
    return Result(t=t, series=series, success=np.array(success), message=("ok", "stopped"))


def test_pose_summary_matches_closed_forms():
    res = pose_result()
    out = metrics.pose_summary(res)
    T = 20.0
    assert set(out) == set(metrics.POSE_METRICS)
    assert out["l2_x"][0] == pytest.approx(math.sqrt(0.09 * (1 - math.exp(-2 * T)) / 2 / T), rel=1e-6)
    assert out["l2_y"][0] == pytest.approx(math.sqrt(0.04 * (T / 2 - math.sin(4 * T) / 8) / T), rel=1e-6)
    assert out["l2_theta"][0] == pytest.approx(0.1, rel=1e-12)
    # after the 5 s transient: the mean of (0.1 + 0.05 sin πt)² over [5, 20], where sin πt averages −2/(15π)
    # and sin² πt averages 1/2
    assert out["rms_position"][0] == pytest.approx(math.sqrt(0.01 - 0.01 * 2 / (15 * math.pi) + 0.05**2 / 2),
                                                   rel=1e-6)
    assert out["max_position"][0] == pytest.approx(0.15, rel=1e-6)
    assert out["rms_heading"][0] == pytest.approx(0.1, rel=1e-12)
    assert out["rms_cross_track"][0] == pytest.approx(0.02 / math.sqrt(2), rel=1e-4)
    assert out["max_cross_track"][0] == pytest.approx(0.02, rel=1e-6)
    assert out["peak_torque"][0] == pytest.approx(1.0, rel=1e-6)
    assert out["peak_grip"][0] == pytest.approx(0.5, rel=1e-6)
    assert all(np.isnan(v[1]) for v in out.values())  # the failed run


def test_pose_summary_settle_window():
    res = pose_result(success=(True, True))
    assert metrics.pose_summary(res, settle=0.0)["max_position"][0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="`settle` must lie in"):
        metrics.pose_summary(res, settle=25.0)
