"""Disturbances, mismatch, sensor noise and torque limits checked against analytic values and each other."""

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import IntegrationWarning, quad

from fosmc.disturbances import (
    BandLimitedNoise,
    Decaying,
    Disturbance,
    Mismatch,
    NoDisturbance,
    SensorNoise,
    Sinusoid,
    Step,
    Sum,
    saturate,
)
from fosmc.robot import DifferentialDrive, RobotParams

T_GRID = np.array([0.0, 0.013, 0.5, 1.25, 3.7, 10.0, 99.99])


def assert_grid_matches_calls(d: Disturbance, t=T_GRID, exact=True):
    grid = d.sample_grid(t)
    calls = np.stack([np.broadcast_to(d(ti), grid.shape[1:]) for ti in t])
    assert grid.shape == (t.size, d.batch_size or 1, 3)
    if exact:
        np.testing.assert_array_equal(grid, calls)
    else:
        np.testing.assert_allclose(grid, calls, rtol=1e-13, atol=1e-15 * max(1.0, np.abs(calls).max()))


# ---------------------------------------------------------------- deterministic terms
def test_sinusoid_values_shapes_and_grid():
    d = Sinusoid([1.0, -2.0, 0.5], [0.5, 0.0, 2.0], [0.0, 0.3, -1.0])
    t = 0.37
    expected = [1.0 * np.sin(np.pi * t), -2.0 * np.sin(0.3), 0.5 * np.sin(4 * np.pi * t - 1.0)]
    np.testing.assert_allclose(d(t), [expected], rtol=1e-15)
    assert d(t).shape == (1, 3) and d.batch_size is None
    assert_grid_matches_calls(d)


def test_sinusoid_batch_equals_single_runs():
    rng = np.random.default_rng(1)
    a, f, p = rng.normal(size=(4, 3)), rng.uniform(0, 3, (4, 3)), rng.uniform(-3, 3, (4, 3))
    batch = Sinusoid(a, f, p)
    assert batch.batch_size == 4 and batch(1.0).shape == (4, 3)
    for b in range(4):
        single = Sinusoid(a[b], f[b], p[b])
        for t in T_GRID:
            np.testing.assert_array_equal(batch(t)[b], single(t)[0])
    assert_grid_matches_calls(batch)
    # A scalar amplitude applies to all three channels; a shared frequency with per-run amplitudes broadcasts.
    mixed = Sinusoid(a, 0.4)
    np.testing.assert_allclose(mixed(0.9), a * np.sin(2 * np.pi * 0.4 * 0.9), rtol=1e-15)


def test_step_on_and_off():
    d = Step([1.0, 2.0, 3.0], start=1.0, stop=2.0)
    np.testing.assert_array_equal(d(0.999), 0.0)
    np.testing.assert_array_equal(d(1.0), [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(d(1.999), [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(d(2.0), 0.0)
    assert not d(1.5).flags.writeable  # shared constant, returned without a copy
    assert_grid_matches_calls(d, np.array([0.0, 1.0, 1.5, 2.0, 2.5]))
    forever = Step([0.0, 0.0, 1.0], start=0.5)
    np.testing.assert_array_equal(forever(1e9), [[0.0, 0.0, 1.0]])


def test_step_with_per_run_times():
    d = Step([1.0, 0.0, -1.0], start=np.array([0.0, 1.0, 2.0]), stop=np.array([5.0, 1.5, np.inf]))
    assert d.batch_size == 3
    np.testing.assert_array_equal(d(1.2), [[1, 0, -1], [1, 0, -1], [0, 0, 0]])
    np.testing.assert_array_equal(d(3.0), [[1, 0, -1], [0, 0, 0], [1, 0, -1]])
    assert_grid_matches_calls(d, np.array([0.0, 1.0, 1.2, 1.5, 2.0, 5.0, 50.0]))


def test_decaying_values_and_the_constant_case():
    plain = Decaying([2.0, 0.0, 1.0], rate=0.5)  # frequency 0, phase π/2: a e^(−λt)
    np.testing.assert_allclose(plain(3.0), [[2.0 * np.exp(-1.5), 0.0, np.exp(-1.5)]], rtol=1e-15)
    osc = Decaying([1.0, 1.0, 1.0], rate=[0.2, 1.0, 3.0], frequency=[1.0, 0.5, 0.0], phase=0.3)
    t = 0.77
    expected = np.exp(-np.array([0.2, 1.0, 3.0]) * t) * np.sin(2 * np.pi * np.array([1.0, 0.5, 0.0]) * t + 0.3)
    np.testing.assert_allclose(osc(t), [expected], rtol=1e-14)
    assert_grid_matches_calls(osc, exact=False)
    assert_grid_matches_calls(plain, exact=False)


def _quad_l2(a, lam, f, phi, t_final):
    fun = lambda t: (a * np.exp(-lam * t) * np.sin(2 * np.pi * f * t + phi)) ** 2  # noqa: E731
    upper = t_final if math.isfinite(t_final) else 60.0 / lam  # e^(−120): the tail is below 1e-52
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntegrationWarning)
        return quad(fun, 0.0, upper, epsabs=1e-14, epsrel=1e-12, limit=2000)[0]


@pytest.mark.parametrize("t_final", [math.inf, 0.8, 7.5])
def test_decaying_l2_norm_against_quadrature(t_final):
    a = np.array([[1.5, -0.7, 2.0], [0.3, 1.0, 1.0]])
    lam = np.array([[0.4, 2.0, 1.0], [5.0, 0.1, 0.25]])
    f = np.array([[0.0, 1.3, 0.25], [2.0, 0.0, 0.6]])
    phi = np.array([[np.pi / 2, 0.0, -1.2], [0.7, 0.4, 0.0]])
    d = Decaying(a, lam, f, phi)
    got = d.l2_norm_squared(t_final)
    expected = np.vectorize(_quad_l2)(a, lam, f, phi, t_final)
    np.testing.assert_allclose(got, expected, rtol=1e-10)
    # Pure exponential: a² / (2λ).
    np.testing.assert_allclose(Decaying([1.0, 2.0, 3.0], 0.5).l2_norm_squared(), [1.0, 4.0, 9.0], rtol=1e-14)
    assert Decaying([1.0, 2.0, 3.0], 0.5).l2_norm_squared().shape == (3,)


def test_no_disturbance_and_sums():
    z = NoDisturbance()
    assert z.is_zero and z.batch_size is None
    np.testing.assert_array_equal(z(3.0), np.zeros((1, 3)))
    s1 = Sinusoid([1.0, 0.0, 0.5], 0.5)
    s2 = Step([0.0, 2.0, 0.0], start=1.0)
    d3 = Decaying(0.3, 2.0)
    total = s1 + s2 + z + d3
    assert isinstance(total, Sum) and len(total.terms) == 3  # flattened, zero dropped
    for t in T_GRID:
        np.testing.assert_allclose(total(t), s1(t) + s2(t) + d3(t), rtol=1e-15)
    assert_grid_matches_calls(total, exact=False)
    assert isinstance(sum([s1, s2, d3]), Sum)
    np.testing.assert_allclose(sum([s1, s2, d3])(2.0), total(2.0), rtol=1e-15)
    empty = Sum([z])
    assert empty.is_zero
    np.testing.assert_array_equal(empty(1.0), 0.0)
    assert empty.sample_grid(T_GRID).shape == (T_GRID.size, 1, 3)


def test_sum_batch_sizes_broadcast_and_conflict():
    shared = Sinusoid([1.0, 1.0, 1.0], 0.5)
    one = Sinusoid(np.ones((1, 3)), 0.5)
    three = Step(np.ones((3, 3)), start=0.0)
    total = shared + one + three
    assert total.batch_size == 3 and total(1.0).shape == (3, 3)
    assert total.sample_grid(T_GRID).shape == (T_GRID.size, 3, 3)
    with pytest.raises(ValueError, match=r"batch sizes \[3, 4\]"):
        three + Step(np.ones((4, 3)), start=0.0)
    with pytest.raises(ValueError, match="`terms` must hold Disturbance objects"):
        Sum([shared, 3.0])


def test_disturbance_feeds_the_plant():
    """A shared (1, 3) τ_d broadcasts in the plant; a force along +x decelerates a robot heading along +x."""
    plant = DifferentialDrive()
    x = np.zeros((2, 5))
    tau_d = Step([2.0, 0.0, 0.5], start=0.0)(0.0)
    x_dot = plant.rhs(0.0, x, np.zeros((2, 2)), tau_d)
    np.testing.assert_allclose(x_dot[:, 3], -2.0 / 10.0)
    np.testing.assert_allclose(x_dot[:, 4], -0.5 / 5.0)


# ---------------------------------------------------------------- band-limited noise
def test_band_limited_noise_rms_and_frequencies():
    std = np.array([0.5, 2.0, 0.1])
    cutoff = 3.0
    d = BandLimitedNoise(std, cutoff, seed=7, components=32)
    f = d.frequencies
    assert f.shape == (32,) and np.all(f > 0) and np.all(f <= cutoff)
    # One frequency in each of the 32 equal bands (stratified).
    np.testing.assert_array_equal(np.ceil(f / cutoff * 32 - 1e-12), np.arange(1, 33))
    np.testing.assert_allclose(d.mean_square, std**2)
    t = np.arange(0.0, 2000.0, 0.05)
    x = d.sample_grid(t)[:, 0, :]
    rms = np.sqrt(np.mean(x**2, axis=0))
    np.testing.assert_allclose(rms, std, rtol=0.05)
    np.testing.assert_allclose(np.mean(x, axis=0), 0.0, atol=0.05 * std.max())


def test_band_limited_noise_spectrum_is_band_limited():
    cutoff = 2.0
    d = BandLimitedNoise(1.0, cutoff, seed=3, components=48)
    fs, n = 32.0 * cutoff, 1 << 15
    x = d.sample_grid(np.arange(n) / fs)[:, 0, :]
    spectrum = np.abs(np.fft.rfft(x * np.hanning(n)[:, None], axis=0)) ** 2
    freq = np.fft.rfftfreq(n, 1 / fs)
    above = spectrum[freq > 1.15 * cutoff].sum(axis=0) / spectrum.sum(axis=0)
    assert np.all(above < 1e-8), above
    # ... and the band is filled: every quarter of (0, cutoff] carries a fair share of the power.
    for lo in np.arange(4) * cutoff / 4:
        share = spectrum[(freq > lo) & (freq <= lo + cutoff / 4)].sum(axis=0) / spectrum.sum(axis=0)
        assert np.all(share > 0.15), share


def test_band_limited_noise_is_a_deterministic_function_of_t():
    d = BandLimitedNoise([1.0, 1.0, 1.0], 5.0, seed=11)
    later, earlier = d(7.25), d(0.125)
    fresh = BandLimitedNoise([1.0, 1.0, 1.0], 5.0, seed=11)
    np.testing.assert_array_equal(fresh(0.125), earlier)
    np.testing.assert_array_equal(fresh(7.25), later)
    np.testing.assert_array_equal(d(7.25), later)
    assert not np.allclose(BandLimitedNoise([1.0, 1.0, 1.0], 5.0, seed=12)(7.25), later)
    assert_grid_matches_calls(d, exact=False)


def test_band_limited_noise_batch_equals_single_runs():
    seeds = np.array([5, 6, 7])
    std = np.array([[1.0, 0.5, 0.2], [2.0, 1.0, 0.0], [0.3, 0.3, 0.3]])
    batch = BandLimitedNoise(std, 4.0, seed=seeds)
    assert batch.batch_size == 3 and batch(0.3).shape == (3, 3)
    for b, s in enumerate(seeds):
        single = BandLimitedNoise(std[b], 4.0, seed=int(s))
        assert single.batch_size is None
        for t in T_GRID:  # bit for bit: a run's τ_d does not depend on its batch
            np.testing.assert_array_equal(batch(t)[b], single(t)[0])
    assert_grid_matches_calls(batch, exact=False)
    big = BandLimitedNoise(np.full((300, 3), 0.7), 4.0, seed=np.arange(300))
    np.testing.assert_array_equal(big(2.5)[[0, 17, 299]], np.concatenate(
        [BandLimitedNoise([0.7, 0.7, 0.7], 4.0, seed=s)(2.5) for s in (0, 17, 299)]))
    np.testing.assert_array_equal(batch(1.0)[1, 2], 0.0)  # std 0 channel


def test_band_limited_noise_int_seed_with_a_batch_spawns():
    """An int seed with B runs gives run b the stream SeedSequence(seed, spawn_key=(b,))."""
    std = np.ones((4, 3))
    batch = BandLimitedNoise(std, 4.0, seed=21)
    runs = [batch(2.0)[b] for b in range(4)]
    assert not np.allclose(runs[0], runs[1])
    replay = BandLimitedNoise(std[2:3], 4.0, seed=[np.random.SeedSequence(21, spawn_key=(2,))])
    np.testing.assert_array_equal(replay(2.0)[0], runs[2])
    # Spawned children do not depend on the batch size.
    np.testing.assert_array_equal(BandLimitedNoise(np.ones((3, 3)), 4.0, seed=21)(2.0), np.stack(runs[:3]))


# ---------------------------------------------------------------- mismatch
def test_mismatch_plus_30_percent_mass():
    nominal = RobotParams()
    true = Mismatch(mass=0.3).apply(nominal)
    assert true.mass == pytest.approx(13.0, rel=1e-15)
    assert (true.inertia, true.wheel_radius, true.half_axle) == (nominal.inertia, nominal.wheel_radius, nominal.half_axle)
    assert Mismatch().apply(nominal) is nominal


def test_mismatch_per_run():
    delta = np.array([-0.2, 0.0, 0.5])
    m = Mismatch(mass=delta, inertia=0.1, wheel_radius=-0.05)
    assert m.batch_size == 3
    true = m.apply(RobotParams())
    np.testing.assert_allclose(true.mass, 10.0 * (1 + delta))
    assert true.inertia == pytest.approx(5.5) and true.wheel_radius == pytest.approx(0.0475)
    assert true.batch_size == 3
    stacked = RobotParams.stack([RobotParams(mass=9.0), RobotParams(mass=11.0)])
    np.testing.assert_allclose(Mismatch(mass=np.array([0.1, -0.1])).apply(stacked).mass, [9.9, 9.9])
    with pytest.raises(ValueError, match="`nominal` has 2 runs but the mismatch has 3"):
        m.apply(stacked)


@pytest.mark.parametrize(
    "kwargs, needle",
    [(dict(mass=-1.0), "`mass` must be > -1 (a relative error), got -1.0"),
     (dict(inertia=np.array([0.1, -1.5])), "`inertia` must be > -1 (a relative error), got -1.5"),
     (dict(wheel_radius=np.nan), "`wheel_radius` must be finite"),
     (dict(mass=np.zeros(2), inertia=np.zeros(3)), "same number of runs"),
     (dict(mass=np.zeros((2, 2))), "`mass` must be a scalar or a (B,) array")],
)
def test_bad_mismatch_is_named(kwargs, needle):
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        Mismatch(**kwargs)


# ---------------------------------------------------------------- sensor noise
def draw(noise, n):
    out = [noise.next() for _ in range(n)]
    return np.stack([c for c, _ in out]), np.stack([d for _, d in out])


def test_sensor_noise_batch_equals_single_runs_bit_for_bit():
    seeds = np.array([101, 202, 303])
    std_chi = np.array([[0.01, 0.02], [0.03, 0.0], [0.5, 0.5]])
    std_dot = np.array([0.1, 0.2])
    batch = SensorNoise(std_chi, std_dot, seed=seeds, chunk=64)
    assert batch.batch_size == 3
    chi_b, dot_b = draw(batch, 150)  # crosses chunk boundaries
    assert chi_b.shape == (150, 3, 2)
    for b, s in enumerate(seeds):
        single = SensorNoise(std_chi[b], std_dot, seed=int(s), chunk=64)
        assert single.batch_size is None
        chi_s, dot_s = draw(single, 150)
        np.testing.assert_array_equal(chi_b[:, b], chi_s[:, 0])
        np.testing.assert_array_equal(dot_b[:, b], dot_s[:, 0])


def test_sensor_noise_does_not_depend_on_chunk_or_other_channel():
    a = SensorNoise([0.01, 0.02], [0.1, 0.2], seed=np.array([4, 5]), chunk=7)
    b = SensorNoise([0.01, 0.02], [0.1, 0.2], seed=np.array([4, 5]), chunk=1024)
    ca, da = draw(a, 40)
    cb, db = draw(b, 40)
    np.testing.assert_array_equal(ca, cb)
    np.testing.assert_array_equal(da, db)
    c = SensorNoise([0.01, 0.02], 0.0, seed=np.array([4, 5]), chunk=13)
    cc, dc = draw(c, 40)
    np.testing.assert_array_equal(cc, ca)
    np.testing.assert_array_equal(dc, 0.0)


def test_sensor_noise_statistics_reset_and_grid():
    noise = SensorNoise([0.01, 0.02], [0.3, 0.0], seed=9, chunk=256)
    chi, dot = draw(noise, 4000)
    np.testing.assert_allclose(chi.std(axis=0)[0], [0.01, 0.02], rtol=0.05)
    np.testing.assert_allclose(dot.std(axis=0)[0], [0.3, 0.0], rtol=0.05)
    assert abs(np.corrcoef(chi[:, 0, 0], chi[:, 0, 1])[0, 1]) < 0.05
    grid_chi, grid_dot = noise.sample_grid(4000)
    np.testing.assert_array_equal(grid_chi, chi)
    np.testing.assert_array_equal(grid_dot, dot)
    noise.reset()
    again, _ = draw(noise, 300)
    np.testing.assert_array_equal(again, chi[:300])
    first, _ = noise.next()
    with pytest.raises(ValueError):
        first[0, 0] = 1.0  # read-only views into the drawn block


def test_sensor_noise_int_seed_with_a_batch_and_zero_case():
    noise = SensorNoise(0.01, 0.1, seed=3, batch_size=4)
    chi, _ = draw(noise, 5)
    assert chi.shape == (5, 4, 2)
    assert not np.allclose(chi[:, 0], chi[:, 1])
    replay = SensorNoise(0.01, 0.1, seed=[np.random.SeedSequence(3, spawn_key=(2,))])
    np.testing.assert_array_equal(draw(replay, 5)[0][:, 0], chi[:, 2])
    zero = SensorNoise.zero(batch_size=3)
    assert zero.is_zero and zero._generators == []
    c, d = zero.next()
    assert c.shape == d.shape == (3, 2) and not c.any() and not d.any()
    assert next(iter(SensorNoise.zero()))[0].shape == (1, 2)


# ---------------------------------------------------------------- saturation
def test_saturate():
    tau = np.array([[3.0, -4.0], [0.5, -0.2], [10.0, 10.0]])
    np.testing.assert_array_equal(saturate(tau, 1.0), [[1.0, -1.0], [0.5, -0.2], [1.0, 1.0]])
    np.testing.assert_array_equal(saturate(tau, np.array([2.0, np.inf, 5.0])), [[2.0, -2.0], [0.5, -0.2], [5.0, 5.0]])
    np.testing.assert_array_equal(saturate(tau, np.array([[2.0], [np.inf], [5.0]])), saturate(tau, np.array([2.0, np.inf, 5.0])))
    assert saturate(tau, math.inf) is tau
    with pytest.raises(ValueError, match=r"`limit` must be a scalar, a \(B,\) or a \(B, 1\) array of runs, got shape \(3, 2\)"):
        saturate(tau, np.ones((3, 2)))
    np.testing.assert_array_equal(saturate(tau, np.float64(3.5)), np.clip(tau, -3.5, 3.5))
    with pytest.raises(ValueError, match=r"`limit` must be > 0 \(inf for none\), got 0.0"):
        saturate(tau, 0.0)
    with pytest.raises(ValueError, match=r"`limit` must be > 0 \(inf for none\), got nan"):
        saturate(tau, np.array([1.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match=r"`limit` must have one entry per run \(3\), got 2"):
        saturate(tau, np.array([1.0, 2.0]))


# ---------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda: Sinusoid([1.0, 1.0], 1.0), "`amplitude` must be a scalar, shape (3,) or (B, 3), got shape (2,)"),
        (lambda: Sinusoid(1.0, -1.0), "`frequency` must be >= 0, got -1.0"),
        (lambda: Sinusoid(1.0, 1.0, [0.0, np.inf, 0.0]), "`phase` must be finite"),
        (lambda: Sinusoid(np.ones((2, 3)), np.ones((3, 3))), "`amplitude` has 2, `frequency` has 3"),
        (lambda: Step(1.0, start=2.0, stop=1.0), "`stop` must be > `start`"),
        (lambda: Step(1.0, start=np.nan), "`start` must be finite"),
        (lambda: Decaying(1.0, rate=0.0), "`rate` must be > 0, got 0.0"),
        (lambda: Decaying(1.0, rate=1.0, frequency=-2.0), "`frequency` must be >= 0, got -2.0"),
        (lambda: BandLimitedNoise(-1.0, 1.0, seed=0), "`std` must be >= 0, got -1.0"),
        (lambda: BandLimitedNoise(1.0, 0.0, seed=0), "`cutoff` must be a finite frequency > 0 Hz, got 0.0"),
        (lambda: BandLimitedNoise(1.0, 1.0, seed=0, components=0), "`components` must be an int >= 1, got 0"),
        (lambda: BandLimitedNoise(1.0, 1.0, seed=1.5), "`seed` must be an int or a 1-D array of ints"),
        (lambda: BandLimitedNoise(1.0, 1.0, seed=-3), "`seed` must be >= 0, got -3"),
        (lambda: BandLimitedNoise(np.ones((2, 3)), 1.0, seed=[1, 2, 3]), "`seed` must hold one seed per run (2), got 3"),
        (lambda: SensorNoise([0.1, -0.1], 0.0), "`std_chi` must be >= 0, got -0.1"),
        (lambda: SensorNoise(0.1, np.ones((3, 3))), "`std_chi_dot` must be a scalar, shape (2,) or (B, 2), got shape (3, 3)"),
        (lambda: SensorNoise(0.1, 0.1, chunk=0), "`chunk` must be an int >= 1, got 0"),
        (lambda: SensorNoise(np.ones((2, 2)), 0.1, batch_size=3), "`std_chi` has 2, `batch_size` has 3"),
    ],
)
def test_bad_inputs_are_named(make, needle):
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        make()


def test_grid_rejects_non_1d_times():
    with pytest.raises(ValueError, match=r"`t` must be a 1-D array of times, got shape \(2, 2\)"):
        Sinusoid(1.0, 1.0).sample_grid(np.zeros((2, 2)))


def test_pose_sensor_noise_has_five_channels_and_the_seed_rule():
    """[x, y, Θ] and [v, ω]: the stds per channel, a run's stream the same alone or in a batch."""
    from fosmc.disturbances import PoseSensorNoise

    std_pose, std_nu = [0.01, 0.02, 0.03], [0.1, 0.2]
    both = PoseSensorNoise(std_pose, std_nu, seed=[5, 6], chunk=7)
    draws = [both.next() for _ in range(20_000)]
    pose = np.array([d[0] for d in draws])
    nu = np.array([d[1] for d in draws])
    assert pose.shape == (20_000, 2, 3) and nu.shape == (20_000, 2, 2)
    np.testing.assert_allclose(pose.std(axis=0), [std_pose] * 2, rtol=0.03)
    np.testing.assert_allclose(nu.std(axis=0), [std_nu] * 2, rtol=0.03)
    alone = PoseSensorNoise(std_pose, std_nu, seed=[6], chunk=1024)
    np.testing.assert_array_equal(np.array([alone.next()[0][0] for _ in range(50)]), pose[:50, 1])
    grid_pose, grid_nu = both.sample_grid(30)
    np.testing.assert_array_equal(grid_pose, pose[:30])
    np.testing.assert_array_equal(grid_nu, nu[:30])
    zero = PoseSensorNoise(batch_size=4)
    assert zero.is_zero and zero.next()[0].shape == (4, 3)
    with pytest.raises(ValueError, match="`std_pose`"):
        PoseSensorNoise([0.1, 0.1], 0.0)
