"""References χ_d checked against independent truth: finite differences, quadrature, closed forms."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import IntegrationWarning, quad

from fosmc.trajectories import (
    PRESETS,
    REFERENCES,
    ConstantReference,
    PolynomialReference,
    Reference,
    SingularReferenceError,
    ReferenceSample,
    SinusoidalReference,
    aggressive_reference,
    paper_reference,
)

# 6th-order central difference for a first derivative: error ~ h⁶ f⁽⁷⁾ / 140.
_FD_OFFSETS = np.array([-3, -2, -1, 1, 2, 3], dtype=float)
_FD_WEIGHTS = np.array([-1 / 60, 3 / 20, -3 / 4, 3 / 4, -3 / 20, 1 / 60])


def central_difference(fun, t, h):
    """d/dt of fun (vectorised over a 1-D grid, returning (n_t, ...)) at the times t."""
    pts = (t[:, None] + h * _FD_OFFSETS).ravel()
    vals = fun(pts).reshape(t.size, _FD_OFFSETS.size, *fun(t[:1]).shape[1:])
    return np.einsum("k,tk...->t...", _FD_WEIGHTS, vals) / h


def check_derivatives(ref, t, h=1e-2, tol=1e-9):
    g = ref.sample_grid(t)
    fd_dot = central_difference(lambda s: ref.sample_grid(s).chi, t, h)
    fd_ddot = central_difference(lambda s: ref.sample_grid(s).chi_dot, t, h)
    scale = max(1.0, np.abs(g.chi_dot).max(), np.abs(g.chi_ddot).max())
    np.testing.assert_allclose(g.chi_dot, fd_dot, rtol=0, atol=tol * scale)
    np.testing.assert_allclose(g.chi_ddot, fd_ddot, rtol=0, atol=tol * scale)


def quad_x(ref, t, x0=0.0):
    def rate(s):
        smp = ref.sample(s)
        return smp.chi_dot[0, 0] * math.cos(smp.chi[0, 1]) / math.sin(smp.chi[0, 1])

    # QUADPACK on 1 s pieces; its round-off warnings at this tolerance are expected and harmless
    # (agreement of two independent methods to 1e-10 is what the tests assert).
    edges = np.linspace(0.0, t, max(2, int(abs(t)) + 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        return x0 + sum(quad(rate, a, b, epsabs=1e-14, epsrel=1e-14, limit=200)[0]
                        for a, b in zip(edges[:-1], edges[1:]))


T_TEST = np.linspace(0.0, 40.0, 97)


# ---------------------------------------------------------------- derivatives
@pytest.mark.parametrize("factory", [paper_reference, aggressive_reference])
def test_preset_derivatives_match_finite_differences(factory):
    check_derivatives(factory(), T_TEST)


def test_analytic_values_of_the_paper_reference():
    ref = paper_reference()
    t = 3.7
    w1, w2 = 2 * np.pi * 0.05, 2 * np.pi * 0.1
    s = ref.sample(t)
    np.testing.assert_allclose(s.chi, [[np.sin(w1 * t), np.pi / 2 + 0.5 * np.sin(w2 * t)]], rtol=1e-15)
    np.testing.assert_allclose(s.chi_dot, [[w1 * np.cos(w1 * t), 0.5 * w2 * np.cos(w2 * t)]], rtol=1e-14)
    np.testing.assert_allclose(s.chi_ddot, [[-w1**2 * np.sin(w1 * t), -0.5 * w2**2 * np.sin(w2 * t)]], rtol=1e-14)
    assert s.chi.shape == s.chi_dot.shape == s.chi_ddot.shape == (1, 2)
    assert isinstance(s, ReferenceSample)


@settings(max_examples=40, deadline=None)
@given(
    amps=st.lists(st.floats(-2, 2), min_size=0, max_size=4),
    freqs=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
    phases=st.lists(st.floats(-np.pi, np.pi), min_size=4, max_size=4),
    split=st.integers(0, 4),
    offsets=st.tuples(st.floats(-3, 3), st.floats(0.5, 2.5)),
)
def test_random_sinusoids_derivatives(amps, freqs, phases, split, offsets):
    k = len(amps)
    split = min(split, k)
    ref = SinusoidalReference(
        y_amplitudes=amps[:split], y_frequencies=freqs[:split], y_phases=phases[:split], y_offset=offsets[0],
        theta_amplitudes=amps[split:], theta_frequencies=freqs[split:k], theta_phases=phases[split:k],
        theta_offset=offsets[1],
    )
    check_derivatives(ref, np.linspace(-5.0, 5.0, 11), h=5e-3, tol=1e-9)


def test_polynomial_derivatives_and_values():
    ref = PolynomialReference([0.1, -0.4, 0.03, 0.002], [1.2, 0.05])
    t = np.array([0.0, 0.5, 2.0, 7.0])
    g = ref.sample_grid(t)
    np.testing.assert_allclose(g.chi[:, 0, 0], 0.1 - 0.4 * t + 0.03 * t**2 + 0.002 * t**3, rtol=1e-14)
    np.testing.assert_allclose(g.chi_dot[:, 0, 0], -0.4 + 0.06 * t + 0.006 * t**2, rtol=1e-14)
    np.testing.assert_allclose(g.chi_ddot[:, 0, 0], 0.06 + 0.012 * t, rtol=1e-14)
    np.testing.assert_allclose(g.chi[:, 0, 1], 1.2 + 0.05 * t, rtol=1e-15)
    np.testing.assert_allclose(g.chi_dot[:, 0, 1], 0.05)
    np.testing.assert_array_equal(g.chi_ddot[:, 0, 1], 0.0)
    check_derivatives(ref, t)


def test_constant_reference():
    ref = ConstantReference(0.3, 1.0)
    s = ref.sample(12.0)
    np.testing.assert_array_equal(s.chi, [[0.3, 1.0]])
    np.testing.assert_array_equal(s.chi_dot, 0.0)
    np.testing.assert_array_equal(s.chi_ddot, 0.0)
    assert ref(3.0) is s  # free: the same read-only sample every time
    with pytest.raises(ValueError):
        s.chi[0, 0] = 1.0
    g = ref.sample_grid(np.arange(4.0))
    assert g.chi.shape == (4, 1, 2)
    np.testing.assert_array_equal(g.chi, np.broadcast_to([[0.3, 1.0]], (4, 1, 2)))
    np.testing.assert_allclose(ref.x_position(np.array([5.0]), 2.0), [2.0])


# ---------------------------------------------------------------- sample vs sample_grid
@pytest.mark.parametrize(
    "ref",
    [paper_reference(), aggressive_reference(), PolynomialReference([1, 2, 3], [1.5, 0.01, -0.001]),
     ConstantReference(), SinusoidalReference()],
    ids=["paper", "aggressive", "polynomial", "constant", "empty-sinusoid"],
)
def test_sample_equals_sample_grid(ref):
    t = np.array([0.0, 0.001, 1.5, 33.3, 99.999, -2.0])
    g = ref.sample_grid(t)
    for name in ("chi", "chi_dot", "chi_ddot"):
        grid = getattr(g, name)
        assert grid.shape == (t.size, 1, 2)
        single = np.stack([getattr(ref.sample(ti), name) for ti in t])
        np.testing.assert_allclose(single, grid, rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(np.stack([getattr(ref(ti), name) for ti in t]), single)


# ---------------------------------------------------------------- x_position
@pytest.mark.parametrize("factory", [paper_reference, aggressive_reference])
def test_x_position_against_quad(factory):
    ref = factory()
    t = np.array([7.3, 0.4, 23.0, -3.1, 61.7, 0.0])  # unsorted, with a negative time and zero
    got = ref.x_position(t, x0=0.25)
    expected = [quad_x(ref, ti, 0.25) for ti in t]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10)
    assert got[-1] == 0.25


def test_x_position_closed_form_linear_y_constant_theta():
    """ẏ_d = 0.7 m/s, Θ_d = 1.1 rad: x_d = x₀ + 0.7 cot(1.1) t."""
    ref = PolynomialReference([0.2, 0.7], [1.1])
    t = np.linspace(-10.0, 100.0, 23)
    np.testing.assert_allclose(ref.x_position(t, -1.0), -1.0 + 0.7 / np.tan(1.1) * t, rtol=1e-13, atol=1e-12)


def test_x_position_closed_form_sinusoidal_y_constant_theta():
    """Θ_d constant: x_d = x₀ + cot Θ_d (y_d(t) − y_d(0))."""
    ref = SinusoidalReference(y_amplitudes=[0.8, 0.1], y_frequencies=[0.2, 1.3], y_phases=[0.3, -1.0],
                              theta_offset=2.0)
    t = np.linspace(0.0, 50.0, 1001)
    y = ref.sample_grid(t).chi[:, 0, 0]
    np.testing.assert_allclose(ref.x_position(t, 3.0), 3.0 + (y - y[0]) / np.tan(2.0), rtol=0, atol=1e-11)


def test_x_position_on_a_fine_grid_is_cumulative_and_consistent():
    ref = aggressive_reference()
    t = np.arange(0.0, 20.0, 1e-3)
    x = ref.x_position(t)
    # Coarse sub-grid gives the same values (the integral does not depend on the cut points).
    np.testing.assert_allclose(ref.x_position(t[::997]), x[::997], rtol=0, atol=1e-11)
    assert abs(x[-1] - quad_x(ref, t[-1])) < 1e-10


def test_x_position_refuses_a_reference_through_the_singularity():
    ref = PolynomialReference([0.0, 1.0], [0.5, -0.1])  # Θ_d crosses 0 at t = 5 s
    with pytest.raises(SingularReferenceError, match=r"reaches the chart's singular set sin Θ = 0 near t = 5\.000 s"):
        ref.x_position(np.array([10.0]))
    with pytest.raises(SingularReferenceError, match=r"near t = 5\.000 s"):
        ref.x_position(np.linspace(0.0, 10.0, 11))  # a node exactly at the crossing


# ---------------------------------------------------------------- the chart
@pytest.mark.parametrize("factory, lo, hi", [(paper_reference, np.pi / 4, 3 * np.pi / 4),
                                              (aggressive_reference, np.pi / 6, 5 * np.pi / 6)])
def test_presets_stay_inside_the_chart(factory, lo, hi):
    ref = factory()
    theta = ref.sample_grid(np.linspace(0, 100, 20001)).chi[:, 0, 1]
    assert lo < theta.min() and theta.max() < hi
    ref.check_chart(100.0)
    value, _ = ref.min_abs_sin(100.0)
    amplitude = float(ref.theta_amplitudes[0])
    assert value == pytest.approx(np.cos(amplitude), abs=1e-10)


def test_registry_and_presets():
    assert REFERENCES["sinusoid"] is SinusoidalReference
    assert REFERENCES["constant"] is ConstantReference
    assert REFERENCES["polynomial"] is PolynomialReference
    assert all(issubclass(cls, Reference) and cls.kind == name for name, cls in REFERENCES.items())
    assert set(PRESETS) == {"paper", "aggressive"}
    assert isinstance(PRESETS["paper"](), SinusoidalReference)
    assert issubclass(SingularReferenceError, ValueError)


def test_min_abs_sin_finds_the_exact_minimum_and_its_time():
    """Θ_d = π/2 + 1.45 sin(2π 0.1 t): on [0, 4] s the minimum is cos 1.45 at t = 2.5 s."""
    ref = SinusoidalReference(theta_amplitudes=[1.45], theta_frequencies=[0.1])
    value, time = ref.min_abs_sin(4.0)
    assert value == pytest.approx(np.cos(1.45), abs=1e-12)
    assert time == pytest.approx(2.5, abs=1e-5)


def test_check_chart_rejects_a_dip_and_says_when():
    ref = SinusoidalReference(theta_amplitudes=[1.45], theta_frequencies=[0.1])
    with pytest.raises(SingularReferenceError, match=r"\|sin Θ_d\| = 0\.121 < 0\.2 at t = 2\.500 s \(Θ_d = 3\.021 rad = 173\.1°\)"):
        ref.check_chart(4.0)
    ref.check_chart(4.0, min_abs_sin=0.1)  # passes with a smaller margin
    with pytest.raises(SingularReferenceError, match="singular set sin Θ = 0"):
        ref.check_chart(100.0)


def test_narrow_dip_between_grid_points_is_caught():
    """A small 20 Hz ripple on a slow swing dips below 0.2 for a few ms per ripple period.

    A uniform 2001-point grid on [0, 100] s samples the ripple exactly at its zeros (aliasing).
    """
    ref = SinusoidalReference(theta_amplitudes=[1.2, 0.25], theta_frequencies=[0.05, 20.0])
    t_final = 100.0
    # Truth: brute force on a 10 µs grid near the swing's peaks (the dip can only be there).
    peaks = np.concatenate([np.arange(4.0, 6.0, 1e-5), np.arange(14.0, 16.0, 1e-5)])
    peaks = np.concatenate([peaks + 20.0 * k for k in range(5)])
    truth = np.abs(np.sin(ref.sample_grid(peaks).chi[:, 0, 1])).min()
    assert truth < 0.2
    # A naive uniform grid (2001 points) misses the dip altogether ...
    coarse = np.abs(np.sin(ref.sample_grid(np.linspace(0, t_final, 2001)).chi[:, 0, 1])).min()
    assert coarse > 0.2
    # ... the checker does not.
    value, time = ref.min_abs_sin(t_final)
    assert value == pytest.approx(truth, abs=1e-8)
    assert abs(np.sin(ref.sample(time).chi[0, 1])) == pytest.approx(value, abs=1e-12)
    with pytest.raises(SingularReferenceError, match=r"at t = \d+\.\d{3} s"):
        ref.check_chart(t_final)


def test_grid_follows_the_heading_rate_when_no_time_scale_is_declared():
    """Without a declared time scale the search grid still keeps Θ_d steps <= 0.02 rad."""
    sizes = []

    class NoScale(SinusoidalReference):
        def _time_scale(self):
            return math.inf

        def _grid(self, t):
            sizes.append(t.size)
            return super()._grid(t)

    kw = dict(theta_amplitudes=[1.2, 0.25], theta_frequencies=[0.05, 20.0])
    ref = NoScale(**kw)
    value, _ = ref.min_abs_sin(100.0)
    max_rate = 1.2 * 2 * np.pi * 0.05 + 0.25 * 2 * np.pi * 20.0
    assert max(sizes) >= 0.95 * max_rate * 100.0 / 0.02
    assert value == pytest.approx(SinusoidalReference(**kw).min_abs_sin(100.0)[0], abs=1e-10)


class _GaussianDip(Reference):
    """Θ_d = π/2 − 1.45 exp(−((t − 37.3137)/0.01)²): a 10 ms dip off any round grid; declares its time scale."""

    def sample(self, t):
        g = self._grid(np.array([t]))
        return ReferenceSample(g[:, 0:2], g[:, 2:4], g[:, 4:6])

    def _grid(self, t):
        u = (t - 37.3137) / 0.01
        e = np.exp(-(u**2))
        out = np.zeros((t.size, 6))
        out[:, 1] = np.pi / 2 - 1.45 * e
        out[:, 3] = 1.45 * e * 2 * u / 0.01
        out[:, 5] = 1.45 * e * (2 - 4 * u**2) / 0.01**2
        return out

    def _time_scale(self):
        return 0.01


def test_a_subclass_with_a_narrow_dip_is_caught():
    ref = _GaussianDip()
    check_derivatives(ref, np.linspace(37.26, 37.36, 21), h=1e-4, tol=1e-7)
    value, time = ref.min_abs_sin(100.0)
    assert value == pytest.approx(np.cos(1.45), abs=1e-12)
    assert time == pytest.approx(37.3137, abs=1e-6)
    with pytest.raises(SingularReferenceError, match=r"t = 37\.314 s"):
        ref.check_chart(100.0)


# ---------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(theta_amplitudes=[0.1], theta_frequencies=[-1.0]), "`theta_frequencies` must be >= 0, got -1.0"),
        (dict(y_amplitudes=[0.1, 0.2], y_frequencies=[1.0]), "`y_frequencies` must have the length of `y_amplitudes` (2), got 1"),
        (dict(y_amplitudes=[0.1], y_frequencies=[1.0], y_phases=[0, 1]), "`y_phases` must have the length of `y_amplitudes` (1), got 2"),
        (dict(y_amplitudes=[np.nan], y_frequencies=[1.0]), "`y_amplitudes` must be finite"),
        (dict(theta_amplitudes=[[0.1]], theta_frequencies=[[1.0]]), "`theta_amplitudes` must be a scalar or a 1-D array"),
        (dict(theta_offset=np.inf), "`theta_offset` must be finite, got inf"),
        (dict(y_offset="a"), "`y_offset` must be a real number"),
    ],
)
def test_bad_sinusoid_parameters_are_named(kwargs, needle):
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        SinusoidalReference(**kwargs)


def test_bad_arguments_elsewhere_are_named():
    with pytest.raises(ValueError, match="`y_coefficients` must hold at least one coefficient"):
        PolynomialReference([], [1.0])
    with pytest.raises(ValueError, match=r"`min_abs_sin` must lie in \(0, 1\), got 1.5"):
        paper_reference().check_chart(10.0, min_abs_sin=1.5)
    with pytest.raises(ValueError, match="`t_final` must be >= 0, got -1.0"):
        paper_reference().min_abs_sin(-1.0)
    with pytest.raises(ValueError, match=r"`t` must be a 1-D array of times, got shape \(2, 2\)"):
        paper_reference().sample_grid(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="`t` must be finite"):
        paper_reference().x_position(np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="`theta` must be finite"):
        ConstantReference(theta=np.nan)


def test_amplitudes_of_either_sign_and_zero_harmonics():
    ref = SinusoidalReference(y_amplitudes=[-0.5], y_frequencies=[0.0], y_phases=[np.pi / 2], theta_offset=1.0)
    s = ref.sample(5.0)
    np.testing.assert_allclose(s.chi, [[-0.5, 1.0]], rtol=1e-15)
    np.testing.assert_array_equal(s.chi_dot, 0.0)
    assert ref.min_abs_sin(0.0) == (pytest.approx(np.sin(1.0)), 0.0)


# ---------------------------------------------------------------- x_position: fast path and memo
@pytest.mark.parametrize("factory", [paper_reference, aggressive_reference])
def test_x_position_fixed_order_pass_matches_the_adaptive_routine(factory, monkeypatch):
    """On a 1 ms grid the 4-point pass (checked by a 2-point rule) equals the adaptive result to rounding."""
    import fosmc.trajectories as traj

    t = np.arange(0.0, 20.0 + 5e-4, 1e-3)
    calls = []
    adaptive = traj._adaptive_gauss_legendre
    monkeypatch.setattr(traj, "_adaptive_gauss_legendre", lambda *a: calls.append(a[1].size) or adaptive(*a))
    fast = factory().x_position(t, 0.3)
    assert calls == []  # every 1 ms interval was accepted by the fixed-order pass
    monkeypatch.setattr(traj, "_FIXED_ORDER_MAX_PIECE", 0.0)  # adaptive routine only
    slow = factory().x_position(t, 0.3)
    assert calls == [t.size - 1]
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-13)
    assert abs(fast[-1] - quad_x(factory(), t[-1], 0.3)) < 1e-10


def test_x_position_falls_back_where_the_check_fails(monkeypatch):
    """Intervals the 2-point check rejects go through the adaptive routine (50 ms steps: G₂ is off by ~1e-9)."""
    import fosmc.trajectories as traj

    ref = aggressive_reference()
    t = np.linspace(0.0, 3.0, 61)  # 50 ms <= time scale / 64 = 52 ms: tried by the fixed-order pass
    sizes = []
    adaptive = traj._adaptive_gauss_legendre
    monkeypatch.setattr(traj, "_adaptive_gauss_legendre", lambda *a: sizes.append(a[1].size) or adaptive(*a))
    x = ref.x_position(t)
    assert sizes and 0 < sizes[0] <= t.size - 1
    assert abs(x[-1] - quad_x(ref, t[-1])) < 1e-10


def test_x_position_memo_returns_equal_independent_copies():
    ref = paper_reference()
    t = np.linspace(0.0, 5.0, 5001)
    first = ref.x_position(t, 1.0)
    first[:] = np.nan  # the caller's copy, not the memo
    again = ref.x_position(t, 1.0)
    assert np.all(np.isfinite(again))
    np.testing.assert_array_equal(again, paper_reference().x_position(t, 1.0))
    assert again.flags.writeable
    np.testing.assert_allclose(ref.x_position(t, 2.0), again + 1.0, rtol=0, atol=1e-15)  # x0 is in the key
    import pickle

    assert "_x_memo" not in pickle.loads(pickle.dumps(ref)).__dict__


def test_x_position_of_a_user_reference_is_not_memoised():
    class Mutable(SinusoidalReference):  # inherits the flag's value, not the permission
        pass

    ref = Mutable(y_amplitudes=[1.0], y_frequencies=[0.05], theta_offset=1.0)
    t = np.linspace(0.0, 2.0, 201)
    ref.x_position(t)
    assert "_x_memo" not in ref.__dict__
    assert paper_reference()._x_memoisable
