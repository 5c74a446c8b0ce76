"""Tests for fosmc.fractional against independent truth.

Truth used here: scipy/mpmath binomials and Gamma functions, mpmath Taylor series and
tanh-sinh quadrature of the Caputo integral, closed-form derivatives of monomials and of
power series (exp, sin), a direct O(n^2) sum, convergence rates, and the exact l1 identities
behind the stated error bounds (attained by worst-case sign signals).
"""

import copy
import math
import pickle

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import binom, gamma, rgamma

from fosmc.fractional import (
    StreamingDerivative,
    gl_derivative,
    gl_weights,
    lubich_weights,
    podlubny_window,
    short_memory_bound,
    soe_tail,
)
from fosmc.fractional.weights import _gl_weight_at

ORDERS = [0.3, 0.5, 0.9, 1.2, 1.5, 1.9]


# ------------------------------------------------------------------------------- weights
@pytest.mark.parametrize("order", ORDERS + [1.0, -0.5, 2.7])
def test_gl_weights_are_signed_binomials(order):
    w = gl_weights(order, 300)
    k = np.arange(300)
    ref = (-1.0) ** k * binom(order, k)
    np.testing.assert_allclose(w, ref, rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("order", ORDERS)
def test_gl_partial_sums_and_one_signed_tail(order):
    n = 5000
    w = gl_weights(order, n)
    # partial sums of order-g weights are the order-(g-1) weights
    np.testing.assert_allclose(np.cumsum(w), gl_weights(order - 1.0, n), rtol=1e-10, atol=1e-15)
    # the tail (k >= 2) has one sign; sum of all weights -> 0 like N^-g / |Gamma(1-g)|
    tail_sign = -1.0 if order < 1 else 1.0
    assert np.all(np.sign(w[2:]) == tail_sign)
    N = n - 1
    assert abs(np.sum(w)) == pytest.approx(N**-order / abs(gamma(1 - order)), rel=2e-3)
    # exact identity sum_{k>=W} |w_k| = |s_{W-1}|, checked on a finite range
    for W in (2, 3, 17, 400):
        finite = np.sum(np.abs(w[W:]))
        assert finite == pytest.approx(
            short_memory_bound(order, W) - short_memory_bound(order, n), rel=1e-10
        )


@pytest.mark.parametrize("order", [0.3, 1.5, 1.9])
def test_closed_form_weights_at_large_k_vs_mpmath(order):
    ks = np.array([2.0**17, 10**6, 10**7, 10**9])
    got = _gl_weight_at(order, ks)
    with mpmath.workdps(40):
        g = mpmath.mpf(order)
        ref = [float(mpmath.gamma(k - g) / (mpmath.gamma(-g) * mpmath.gamma(k + 1))) for k in ks]
    np.testing.assert_allclose(got, ref, rtol=1e-13)
    # and consistency with the recursion
    assert _gl_weight_at(order, np.array([2.0**17]))[0] == pytest.approx(
        gl_weights(order, 2**17 + 1)[-1], rel=1e-12
    )


@pytest.mark.parametrize("order", [0.3, 0.9, 1.0, 1.5, 1.9])
def test_lubich_weights_match_mpmath_taylor(order):
    n = 40
    with mpmath.workdps(30):
        g = mpmath.mpf(order)
        ref = mpmath.taylor(lambda z: (mpmath.mpf(3) / 2 - 2 * z + z**2 / 2) ** g, 0, n - 1)
    ref = np.array([float(c) for c in ref])
    np.testing.assert_allclose(lubich_weights(order, n), ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("order", [0.5, 1.5])
def test_lubich_weights_match_cauchy_integral_on_circle(order):
    # b_k = (1/N) sum_j F(rho w^j) w^{-jk} / rho^k, aliasing ~ rho^N, on radius rho < 1
    n, N = 2000, 2**16
    rho = 1.0 - 1.0 / 2000
    z = rho * np.exp(2j * np.pi * np.arange(N) / N)
    F = (1.5 - 2 * z + 0.5 * z**2) ** order
    ref = (np.fft.fft(F) / N)[:n].real / rho ** np.arange(n)
    b = lubich_weights(order, n)
    assert np.max(np.abs(b - ref)) <= 1e-12 * np.max(np.abs(b))


def test_lubich_cache_is_not_mutable_by_caller():
    b = lubich_weights(1.5, 10)
    b[:] = 0
    assert lubich_weights(1.5, 10)[0] == pytest.approx(1.5**1.5)


# ---------------------------------------------------------------- offline: analytic truth
def _monomial_constant(beta, g):
    """sup_n |err_n| / (h t_n^(beta-g-1)) for t^beta: max of the n=1 value and the limit.

    The ratio is h-independent (scale invariance); at n=1 it is 1 - Gamma(beta+1)/
    Gamma(beta+1-g), for n -> inf it tends to the leading error term of
    -(g h / 2) D^{g+1} t^beta, i.e. -(g/2) Gamma(beta+1)/Gamma(beta-g).
    """
    first = abs(1.0 - gamma(beta + 1) * rgamma(beta + 1 - g))
    lead = abs(0.5 * g * gamma(beta + 1) * rgamma(beta - g))
    return max(first, lead)


@pytest.mark.parametrize("beta", [1.0, 2.0, 3.0, 2.5])
@pytest.mark.parametrize("order", ORDERS)
def test_gl_derivative_monomials_on_whole_grid(beta, order):
    N = 2000
    h = 1.0 / N
    t = np.arange(N + 1) * h
    y = gl_derivative(t**beta, order, h)
    err = y[1:] - gamma(beta + 1) * rgamma(beta + 1 - order) * t[1:] ** (beta - order)
    assert abs(y[0]) <= 1e-14 * h**-order  # t^beta(0) = 0: FFT rounding only
    # every grid point: |err_n| <= C h t_n^(beta-order-1); uniform O(h) iff beta >= order+1
    bound = 1.02 * _monomial_constant(beta, order) * h * t[1:] ** (beta - order - 1)
    assert np.all(np.abs(err) <= bound)
    # and the error is the predicted leading term (first-order GL really is first order)
    lead = -0.5 * order * gamma(beta + 1) * rgamma(beta - order)
    assert err[-1] / h == pytest.approx(lead, rel=1e-2)


def _series_truth(t, order, powers, coeffs):
    """sum_j c_j D^g t^j = sum_j c_j Gamma(j+1)/Gamma(j+1-g) t^(j-g)."""
    out = np.zeros_like(t)
    for j, c in zip(powers, coeffs):
        out += c * gamma(j + 1) * rgamma(j + 1 - order) * t ** (j - order)
    return out


def _series_bound_constant(order, powers, coeffs):
    return 1.02 * sum(abs(c) * _monomial_constant(j, order) for j, c in zip(powers, coeffs))


def _case(name, order):
    """(f, initial, f'(0), powers, coefficients) of the signal the GL sum really sees."""
    J = np.arange(0, 30)
    fact = np.array([math.factorial(j) for j in J], dtype=float)
    if name == "exp-1":  # raw GL of e^t - 1
        f, init, rate, lo = (lambda t: np.expm1(t)), "none", None, 1
        powers, coeffs = J[lo:], 1.0 / fact[lo:]
    elif name == "exp-caputo":  # Caputo of e^t: e^t - 1 (- t)
        f, init, rate = np.exp, "caputo", 1.0
        lo = 2 if order > 1 else 1
        powers, coeffs = J[lo:], 1.0 / fact[lo:]
    elif name == "sin":  # raw GL of sin t
        f, init, rate = np.sin, "none", None
        powers = J[1::2]
        coeffs = np.array([(-1.0) ** (j // 2) for j in powers]) / fact[1::2]
    else:  # Caputo of sin t: sin t (- t)
        f, init, rate = np.sin, "caputo", 1.0
        powers = J[1::2]
        coeffs = np.array([(-1.0) ** (j // 2) for j in powers]) / fact[1::2]
        if order > 1:
            powers, coeffs = powers[1:], coeffs[1:]
    return f, init, rate, powers.astype(float), coeffs


@pytest.mark.parametrize("name", ["exp-1", "exp-caputo", "sin", "sin-caputo"])
@pytest.mark.parametrize("order", ORDERS)
def test_gl_derivative_exp_sin_on_whole_grid(name, order):
    f, init, rate, powers, coeffs = _case(name, order)
    N = 1000
    h = 1.0 / N
    t = np.arange(N + 1) * h
    y = gl_derivative(f(t), order, h, initial=init, initial_rate=rate)
    err = y[1:] - _series_truth(t[1:], order, powers, coeffs)
    assert abs(y[0]) <= 1e-14 * h**-order  # the sum sees g(0) = 0: FFT rounding only
    # t <= 1: every term's bound C_j h t^(j-g-1) is <= C_j h t^(j0-g-1), j0 = lowest power
    bound = _series_bound_constant(order, powers, coeffs) * h * t[1:] ** (powers[0] - order - 1)
    assert np.all(np.abs(err) <= bound)


@pytest.mark.parametrize("order", [0.3, 0.9, 1.2, 1.9])
def test_sin_series_truth_matches_caputo_quadrature(order):
    """Independent check of the truth used above: mpmath.quad of the Caputo integral."""
    m = math.ceil(order)
    a = m - order
    deriv = {1: mpmath.cos, 2: lambda s: -mpmath.sin(s)}[m]
    _, _, _, powers, coeffs = _case("sin-caputo", order)
    with mpmath.workdps(25):
        for tv in (0.05, 0.4, 1.0):
            # int_0^t (t-s)^(a-1) phi(s) ds with v = (t-s)^a: a smooth integrand
            tv = mpmath.mpf(tv)
            integral = mpmath.quad(lambda v: deriv(tv - v ** (1 / a)), [0, tv**a]) / a
            ref = float(integral / mpmath.gamma(a))
            tv = float(tv)
            got = _series_truth(np.array([tv]), order, powers, coeffs)[0]
            assert got == pytest.approx(ref, rel=1e-12, abs=1e-14)


def _direct_sum(g, order, h, w):
    n = g.shape[0]
    y = np.zeros_like(g)
    for i in range(n):
        for k in range(i + 1):
            y[i] += w[k] * g[i - k]
    return y * h**-order


@pytest.mark.parametrize("weights", ["gl", "lubich2"])
@pytest.mark.parametrize("initial", ["none", "caputo"])
@pytest.mark.parametrize("order", [0.4, 1.0, 1.6])
def test_gl_derivative_equals_direct_sum(weights, initial, order):
    rng = np.random.default_rng(3)
    n, h = 150, 0.01  # > 64 points: the FFT path
    f = rng.standard_normal((n, 3)).cumsum(axis=0)
    rate = np.array([0.5, -1.0, 2.0])
    g = f.copy()
    if initial == "caputo":
        g = f - f[0]
        if order > 1:
            g = g - np.outer(np.arange(n) * h, rate)
    w = gl_weights(order, n) if weights == "gl" else lubich_weights(order, n)
    ref = _direct_sum(g, order, h, w)
    y = gl_derivative(f, order, h, initial=initial, initial_rate=rate, weights=weights)
    scale = h**-order * np.max(np.abs(g)) * np.sum(np.abs(w))
    assert np.max(np.abs(y - ref)) <= 1e-12 * scale
    # time on another axis; and the small-grid (direct) path
    y_t = gl_derivative(f.T, order, h, axis=1, initial=initial, initial_rate=rate, weights=weights)
    np.testing.assert_allclose(y_t.T, y, rtol=0, atol=1e-12 * scale)
    # a 40-point grid takes the direct (non-FFT) path; the shift then uses only 40 samples
    ys = gl_derivative(f[:40], order, h, initial=initial, initial_rate=rate, weights=weights)
    assert np.max(np.abs(ys - _direct_sum(g[:40], order, h, w))) <= 1e-12 * scale


def test_gl_derivative_estimates_initial_rate_to_second_order():
    order, h = 1.5, 1e-3
    t = np.arange(2001) * h
    f = np.exp(t)
    est = gl_derivative(f, order, h, initial="caputo")
    given_rate = gl_derivative(f, order, h, initial="caputo", initial_rate=1.0)
    # rate error ~ h^2/3 (second-order difference) enters as d t^(1-g)/Gamma(2-g)
    d = (-3 * f[0] + 4 * f[1] - f[2]) / (2 * h) - 1.0
    assert 0 < abs(d) <= h**2
    # linearity: the difference is the GL derivative of -d t, ~ -d t^(1-g)/Gamma(2-g)
    expected = -d * gl_derivative(t, order, h)
    fft_noise = 1e-13 * h**-order * np.max(np.abs(f))
    assert np.max(np.abs(expected)) > 100 * fft_noise
    np.testing.assert_allclose(est - given_rate, expected, rtol=0, atol=fft_noise)


def _fitted_slope(order, beta, weights, initial="none"):
    hs = np.array([1 / 100, 1 / 200, 1 / 400, 1 / 800, 1 / 1600])
    errs = []
    for h in hs:
        t = np.arange(round(1 / h) + 1) * h
        # the Caputo form removes f(0) and, for order > 1, t f'(0)
        f = t**beta + (1.0 + (2.0 * t if order > 1 else 0.0) if initial == "caputo" else 0.0)
        y = gl_derivative(f, order, h, weights=weights, initial=initial, initial_rate=2.0)
        errs.append(np.max(np.abs(y - gamma(beta + 1) * rgamma(beta + 1 - order) * t ** (beta - order))))
    return np.polyfit(np.log(hs), np.log(errs), 1)[0]


@pytest.mark.parametrize("order", [0.3, 0.9, 1.5, 1.9])
def test_convergence_order_gl_is_one(order):
    assert _fitted_slope(order, 3.0, "gl") == pytest.approx(1.0, abs=0.15)


@pytest.mark.parametrize("order", [0.3, 0.9, 1.5, 1.9])
@pytest.mark.parametrize("initial", ["none", "caputo"])
def test_convergence_order_lubich_is_two(order, initial):
    # t^4 (and 1 + 2t + t^4 in Caputo form) vanish fast enough at 0 for uniform O(h^2);
    # t^3 would give only h^(3-order) near t = h for order > 1
    assert _fitted_slope(order, 4.0, "lubich2", initial) == pytest.approx(2.0, abs=0.15)


@settings(max_examples=30, deadline=None)
@given(
    a=st.floats(-1e3, 1e3, allow_nan=False),
    b=st.floats(-1e3, 1e3, allow_nan=False),
    order=st.sampled_from([0.3, 1.0, 1.5, 1.9]),
    seed=st.integers(0, 2**32 - 1),
)
def test_linearity(a, b, order, seed):
    rng = np.random.default_rng(seed)
    f, g = rng.standard_normal((2, 100))
    h = 0.01
    lhs = gl_derivative(a * f + b * g, order, h, initial="caputo")
    rhs = a * gl_derivative(f, order, h, initial="caputo") + b * gl_derivative(g, order, h, initial="caputo")
    scale = h**-order * (abs(a) + abs(b) + 1e-300) * 4 * 4
    assert np.max(np.abs(lhs - rhs)) <= 1e-13 * scale
    d = StreamingDerivative(order, h, (3,), method="fast", initial="none")
    X = rng.standard_normal((200, 3))
    y = d.update_block(a * X)
    d.reset()
    y2 = d.update_block(X)
    assert np.max(np.abs(y - a * y2)) <= 1e-13 * h**-order * (abs(a) + 1e-300) * 16


def test_differint_gl_wraps_around_but_ours_does_not():
    differint = pytest.importorskip("differint.differint")
    order, n = 0.5, 1000
    T = 1.0
    t = np.linspace(0, T, n)
    h = t[1] - t[0]
    f = t**2
    exact = 2 * rgamma(3 - order) * t ** (2 - order)
    theirs = np.asarray(differint.GL(order, f, 0.0, T, n))
    ours = gl_derivative(f, order, h)
    # same value at the last point (no wrap-around there) ...
    assert theirs[-1] == pytest.approx(ours[-1], rel=1e-10)
    # ... but circular convolution is wrong everywhere else, ours is O(h) everywhere
    err_ours = np.abs(ours - exact)
    err_theirs = np.abs(theirs - exact)
    assert np.max(err_ours) < 2 * h
    assert np.all(err_theirs[: n // 2] > 100 * np.max(err_ours))


# --------------------------------------------------------------------------- streaming
def _run(d, X):
    return np.array([d.update(x) for x in X])


@pytest.mark.parametrize("initial", ["none", "caputo"])
@pytest.mark.parametrize("order", [0.3, 1.0, 1.5, 1.9])
def test_streaming_full_equals_offline(initial, order):
    rng = np.random.default_rng(11)
    h, n = 1e-3, 2500  # crosses the 1024 and 2048 buffer doublings
    f = 1.0 + rng.standard_normal((n, 2, 2)).cumsum(axis=0) * 0.01
    rate = rng.standard_normal((2, 2))
    ref = gl_derivative(f, order, h, initial=initial, initial_rate=rate)
    d = StreamingDerivative(order, h, (2, 2), method="full", initial=initial, initial_rate=rate)
    y = _run(d, f)
    g = f - f[0] - (np.arange(n) * h)[:, None, None] * rate * (order > 1) if initial == "caputo" else f
    unit = h**-order * np.max(np.abs(g))
    assert np.max(np.abs(y - ref)) <= 1e-12 * unit
    assert d.n == n and d.memory >= n and d.error_bound == 0.0


def _random_signal(rng, n, shape):
    """Smooth drift plus noise: mixes slow components (tail-sensitive) and fast ones."""
    t = np.arange(n)[:, None] / n
    drift = np.sin(2 * np.pi * 3 * t + rng.uniform(0, 6, size=(1, int(np.prod(shape)))))
    noise = rng.standard_normal((n, int(np.prod(shape)))).cumsum(axis=0) / np.sqrt(n)
    return (1.0 + drift + noise).reshape((n,) + shape)


@pytest.mark.parametrize("method", ["short", "fast"])
@pytest.mark.parametrize("initial", ["none", "caputo"])
@pytest.mark.parametrize("order", [0.3, 0.5, 1.5, 1.9])
def test_streaming_approx_within_stated_bound(method, initial, order):
    rng = np.random.default_rng(5)
    h, n, shape = 1e-3, 20000, (2, 3)
    f = _random_signal(rng, n, shape)
    rate = rng.standard_normal(shape)
    kw = {"window": 256} if (method == "short" and order < 1) else {}
    d = StreamingDerivative(order, h, shape, method=method, initial=initial, initial_rate=rate, **kw)
    y = d.update_block(f)
    ref = gl_derivative(f, order, h, initial=initial, initial_rate=rate)
    g = f - f[0] - (np.arange(n) * h)[:, None, None] * rate * (order > 1) if initial == "caputo" else f
    running_max = np.maximum.accumulate(np.abs(g).reshape(n, -1).max(axis=1))
    err = np.abs(y - ref).reshape(n, -1).max(axis=1)
    fft_noise = 1e-13 * h**-order * np.max(np.abs(g))  # the reference's own rounding
    assert np.all(err <= d.error_bound * h**-order * running_max + fft_noise)
    assert err.max() > 10 * fft_noise  # not the exact sum in disguise
    if method == "short" and order > 1:
        assert d.error_bound <= 1e-6  # default tol honoured by the automatic window
        assert d.window == podlubny_window(order, 1e-6)
    if method == "fast":
        assert d.error_bound <= 1e-9


@pytest.mark.parametrize("order", [0.3, 1.5, 1.9])
def test_short_memory_bound_is_attained_by_worst_case_signal(order):
    h, n = 1e-3, 30000
    W = podlubny_window(order, 1e-4) if order > 1 else 64
    d = StreamingDerivative(order, h, (), method="short", window=W)
    # sign of the (one-signed) dropped weights on every dropped lag, zero on the kept ones
    g = np.full(n, 1.0 if order > 1 else -1.0)
    g[n - W:] = 0.0
    y = d.update_block(g)
    ref = gl_derivative(g, order, h)
    achieved = abs(y[-1] - ref[-1]) / h**-order
    predicted = short_memory_bound(order, W) - short_memory_bound(order, n)
    assert achieved == pytest.approx(predicted, rel=1e-6)
    assert achieved <= d.error_bound
    if order > 1:
        assert d.error_bound <= 1e-4
        # one sample less of memory violates the tolerance on this signal
        W2 = W - 1
        d2 = StreamingDerivative(order, h, (), method="short", window=W2)
        g2 = g.copy()
        g2[n - W: n - W2] = g[0]
        y2 = d2.update_block(g2)
        assert abs(y2[-1] - gl_derivative(g2, order, h)[-1]) / h**-order > 1e-4


@pytest.mark.parametrize("order", [0.3, 1.5, 1.9])
def test_fast_error_equals_soe_weight_error_on_worst_case_signal(order):
    h = 1e-3
    d = StreamingDerivative(order, h, (), method="fast")
    L, K = d.window, d.block
    n = 2**17  # a multiple of K: the last step is phase 0 (exact lags 0..L-1 only)
    assert n % K == 0
    k = np.arange(L, n + 1)
    e = d.soe.weights(k) - gl_weights(order, n + 1)[L:]
    g = np.zeros(n + 1)
    g[n - k] = np.sign(e)  # lag k sees sign(e_k): every error term adds up
    y = d.update_block(g)
    ref = gl_derivative(g, order, h)
    achieved = abs(y[-1] - ref[-1]) / h**-order
    predicted = np.sum(np.abs(e))
    assert achieved == pytest.approx(predicted, rel=1e-3)
    assert 0 < achieved <= d.error_bound <= 1e-9
    # the quadrature estimate of the l1 error agrees with a dense sum
    s = soe_tail(order, L, 1e-9, n)
    assert s.l1_error == pytest.approx(np.sum(np.abs(s.weights(k) - gl_weights(order, n + 1)[L:])), rel=0.02)


@pytest.mark.parametrize("order", [0.3, 1.5, 1.9])
def test_fast_over_a_million_steps_against_offline_fft(order):
    rng = np.random.default_rng(2)
    h, n = 1e-3, 10**6
    f = _random_signal(rng, n, (1,))
    d = StreamingDerivative(order, h, (1,), method="fast", initial="caputo", initial_rate=[0.3])
    y = d.update_block(f)
    ref = gl_derivative(f, order, h, initial="caputo", initial_rate=[0.3])
    g = f - f[0] - (np.arange(n) * h)[:, None] * 0.3 * (order > 1)
    running_max = np.maximum.accumulate(np.abs(g[:, 0]))
    err = np.abs(y - ref)[:, 0]
    fft_noise = 1e-13 * h**-order * np.max(np.abs(g))
    assert d.error_bound <= 1e-9
    assert np.all(err <= d.error_bound * h**-order * running_max + fft_noise)
    assert err.max() > 10 * fft_noise
    assert d.memory == d.p + d.window - 1 + d.block  # bounded, independent of n


@pytest.mark.parametrize("order", [0.5, 1.5])
def test_fast_beyond_its_horizon(order):
    h, horizon, n = 1e-3, 4096, 60000
    d = StreamingDerivative(order, h, (), method="fast", horizon=horizon)
    f = np.ones(n)  # constant signal: one-signed tail, errors beyond the horizon add up
    err = np.abs(d.update_block(f) - gl_derivative(f, order, h)) / h**-order
    fft_noise = 1e-13
    assert np.all(err[: horizon + 1] <= d.error_bound + fft_noise)
    assert np.all(err <= d.error_bound + d.soe.beyond_horizon + fft_noise)
    if order < 1:  # slowly decaying weights: the horizon is a real limit
        assert err.max() > 10 * d.error_bound


@pytest.mark.parametrize("method", ["full", "short", "fast"])
@pytest.mark.parametrize("initial", ["none", "caputo"])
def test_update_equals_update_block(method, initial):
    rng = np.random.default_rng(8)
    h, n, shape = 1e-3, 3000, (2, 2)
    f = _random_signal(rng, n, shape)
    rate = np.ones(shape)
    kw = {"window": 100} if method == "short" else {}
    a = StreamingDerivative(1.5, h, shape, method=method, initial=initial, initial_rate=rate, **kw)
    b = a.copy()
    ya = _run(a, f)
    cuts = [0, 1, 7, 70, 71, 1100, 2048, 2999, n]  # odd chunk sizes, across block boundaries
    yb = np.concatenate([b.update_block(f[i:j]) for i, j in zip(cuts[:-1], cuts[1:])])
    unit = h**-1.5 * np.max(np.abs(f)) * 10
    assert np.max(np.abs(ya - yb)) <= 1e-13 * unit
    assert a.n == b.n == n
    # and the states agree: continuing both gives the same next value
    x = f[-1]
    assert np.max(np.abs(a.update(x) - b.update(x))) <= 1e-13 * unit


@pytest.mark.parametrize("method", ["full", "short", "fast"])
@pytest.mark.parametrize("shape", [(4, 2), (1,), (1000,), ()])
def test_batch_shapes_are_independent_channels(method, shape):
    rng = np.random.default_rng(4)
    n = 300
    f = _random_signal(rng, n, shape)
    d = StreamingDerivative(1.5, 1e-3, shape, method=method, window=50 if method == "short" else None)
    y = d.update_block(f[:-1])
    last = d.update(f[-1])
    assert y.shape == (n - 1,) + shape and last.shape == shape
    y = np.concatenate([y, last[None]]).reshape(n, -1)
    flat = f.reshape(n, -1)
    for c in [0, flat.shape[1] - 1]:
        # same block length: the phase decides which lags are exact, so it must match
        s = StreamingDerivative(1.5, 1e-3, (), method=method, window=50 if method == "short" else None,
                                block=d.block)
        ys = s.update_block(flat[:, c])
        np.testing.assert_allclose(y[:, c], ys, rtol=0, atol=1e-12 * 1e3**1.5 * 4)


# ------------------------------------------------------- batch-size independence (exact)
# A Monte Carlo run computed inside a batch of B runs must equal the same run computed alone
# to the last bit, for any B, sample shape, method, initial form, update or update_block.

_CUTS = (0, 1, 8, 15, 47, 300, 2100)  # update_block chunks: 1, 7, 7, 32, 253, 1800 samples


def _outputs(d, X, how):
    if how == "update":
        return _run(d, X)
    cuts = [c for c in _CUTS if c < len(X)] + [len(X)]
    return np.concatenate([d.update_block(X[a:b]) for a, b in zip(cuts[:-1], cuts[1:])])


def _stream(method, initial, shape, x0, rate, order=1.5, **kw):
    if method == "short":
        kw.setdefault("window", 40)
    return StreamingDerivative(order, 1e-3, shape, method=method, initial=initial,
                               initial_value=x0 if initial == "caputo" else None,
                               initial_rate=rate, **kw)


def _batch_signal(rng, n, B):
    f = 1.0 + rng.standard_normal((n, B, 2)).cumsum(axis=0) * 1e-2
    x0 = f[0] + 0.1 * rng.standard_normal((B, 2))  # per-run f(0), not the first sample
    rate = rng.standard_normal((B, 2))
    return f, x0, rate


@pytest.mark.parametrize("how", ["update", "update_block"])
@pytest.mark.parametrize("initial", ["none", "caputo"])
@pytest.mark.parametrize("method", ["full", "short", "fast"])
def test_batched_runs_equal_single_runs_bit_for_bit(method, initial, how):
    # 2100 steps: across the 1024 and 2048 history doublings of "full", 131 blocks of "fast";
    # the update_block chunks take every branch (direct, lag loop and FFT for "short" with
    # window 40, update loop, direct and FFT for "full", partial and whole blocks for "fast")
    rng = np.random.default_rng(21)
    n = 2100
    f, x0, rate = _batch_signal(rng, n, 64)
    checked = (0, 1, 2, 6, 15, 63)
    alone = {b: _outputs(_stream(method, initial, (1, 2), x0[b: b + 1], rate[b: b + 1]), f[:, b: b + 1], how)
             for b in checked}
    for B in (1, 2, 3, 7, 16, 64):
        y = _outputs(_stream(method, initial, (B, 2), x0[:B], rate[:B]), f[:, :B], how)
        assert y.shape == (n, B, 2)
        for b in checked:
            if b < B:
                assert np.array_equal(y[:, b: b + 1], alone[b]), f"B={B}, run {b}"
        if B == 7:
            y7 = y
    # the same channels grouped differently: flat (14,), one run (2,), one scalar channel ()
    flat = _outputs(_stream(method, initial, (14,), x0[:7].ravel(), rate[:7].ravel()), f[:, :7].reshape(n, 14), how)
    assert np.array_equal(flat.reshape(n, 7, 2), y7)
    pair = _outputs(_stream(method, initial, (2,), x0[2], rate[2]), f[:, 2], how)
    assert np.array_equal(pair, alone[2][:, 0])
    scalar = _outputs(_stream(method, initial, (), x0[6, 1], rate[6, 1]), f[:, 6, 1], how)
    assert np.array_equal(scalar, alone[6][:, 0, 1])


@pytest.mark.parametrize("method", ["full", "short", "fast"])
def test_thousand_runs_equal_single_runs_bit_for_bit(method):
    # B = 1000 (2000 channels): "fast" then broadcasts its weights instead of storing them
    # at full width, and update_block goes sample by sample; the bits must not change
    rng = np.random.default_rng(22)
    n, B = 150, 1000
    f, x0, rate = _batch_signal(rng, n, B)
    for how in ("update", "update_block"):
        y = _outputs(_stream(method, "caputo", (B, 2), x0, rate), f, how)
        for b in (0, 517, 999):
            one = _outputs(_stream(method, "caputo", (1, 2), x0[b: b + 1], rate[b: b + 1]), f[:, b: b + 1], how)
            assert np.array_equal(y[:, b: b + 1], one), f"{how}, run {b}"


@pytest.mark.parametrize("how", ["update", "update_block"])
def test_short_default_window_batch_exact(how):
    # window 4303 > steps: per-row sums of update(), the per-step path of update_block, FFT
    rng = np.random.default_rng(23)
    n = 700
    f, x0, rate = _batch_signal(rng, n, 9)
    y = _outputs(StreamingDerivative(1.5, 1e-3, (9, 2), method="short"), f, how)
    for b in (0, 8):
        one = _outputs(StreamingDerivative(1.5, 1e-3, (2,), method="short"), f[:, b], how)
        assert np.array_equal(y[:, b], one)


@pytest.mark.parametrize(
    "order, window, block",
    [(0.3, 8, 16), (1.0, 8, 16), (1.9, 2, 1), (1.2, 5, 7), (0.7, 12, 40), (0.9, 12, 3)],
)
def test_fast_parameters_batch_exact_and_block_equals_update(order, window, block):
    # B = 8 is the first batch (16 channels) where update_block switches from vectorised
    # whole blocks to the per-sample path; B = 600 broadcasts the weights; block < window - 1
    # overlaps the rows kept for the next block
    rng = np.random.default_rng(24)
    n, h = 400, 1e-3
    f, x0, rate = _batch_signal(rng, n, 600)
    kw = dict(order=order, window=window, block=block)
    ref = {how: _outputs(_stream("fast", "none", (1, 2), None, None, **kw), f[:, 3:4], how)
           for how in ("update", "update_block")}
    # with initial="none" update_block performs the operations of update(): same bits
    assert np.array_equal(ref["update"], ref["update_block"])
    # and it is the GL derivative to the stated bound
    d = _stream("fast", "none", (1, 2), None, None, **kw)
    exact = gl_derivative(f[:, 3:4], order, h)
    running_max = np.maximum.accumulate(np.abs(f[:, 3]).max(axis=1))
    assert np.all(np.abs(ref["update"] - exact).reshape(n, -1).max(axis=1)
                  <= d.error_bound * h**-order * running_max + 1e-13 * h**-order * np.abs(f[:, 3]).max())
    for B in (5, 8, 600):
        for how in ("update", "update_block"):
            y = _outputs(_stream("fast", "none", (B, 2), None, None, **kw), f[:, :B], how)
            assert np.array_equal(y[:, 3:4], ref[how]), f"B={B}, {how}"


def test_fast_order_one_stays_a_backward_difference_after_the_first_block():
    # regression: with p = 0 exponentials the rows that held tail read-outs kept old samples
    rng = np.random.default_rng(25)
    f = rng.standard_normal(200)
    expect = np.diff(f, prepend=0.0) / 0.1
    d = StreamingDerivative(1.0, 0.1, (), method="fast")
    assert d.p == 0
    np.testing.assert_allclose(_run(d, f), expect, rtol=1e-13, atol=1e-12)
    d.reset()
    np.testing.assert_allclose(d.update_block(f), expect, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("method", ["full", "short", "fast"])
def test_copy_replays_identically(method):
    rng = np.random.default_rng(9)
    f = _random_signal(rng, 2500, (2,))
    d = StreamingDerivative(1.2, 1e-3, (2,), method=method, initial="caputo", initial_rate=[1.0, 2.0],
                            window=40 if method == "short" else None)
    _run(d, f[:1234])
    snap = d.copy()
    deep = copy.deepcopy(d)
    pick = pickle.loads(pickle.dumps(d))
    rest = _run(d, f[1234:])
    for other in (snap, deep, pick):
        assert other.n == 1234
        np.testing.assert_array_equal(_run(other, f[1234:]), rest)
    # the copy is independent of the original
    snap2 = d.copy()
    d.update(f[0])
    assert snap2.n == d.n - 1


@pytest.mark.parametrize("method", ["full", "short", "fast"])
@pytest.mark.parametrize("order", [0.5, 1.5])
def test_caputo_is_bounded_at_zero_while_raw_gl_spikes(method, order):
    h, e0 = 1e-3, 0.8
    n = 500
    t = np.arange(n) * h
    f = e0 + np.sin(t)
    kw = {"window": 64} if method == "short" else {}  # short: error_bound 0.07 at order 0.5
    raw = StreamingDerivative(order, h, (), method=method, **kw)
    cap = StreamingDerivative(order, h, (), method=method, initial="caputo", initial_rate=1.0, **kw)
    y_raw = raw.update_block(f)
    y_cap = _run(cap, f)
    assert y_raw[0] == pytest.approx(h**-order * e0, rel=1e-14)  # the torque spike
    assert y_cap[0] == 0.0
    # Caputo derivative of e0 + sin t: bounded, O(h) close to the analytic value
    _, _, _, powers, coeffs = _case("sin-caputo", order)
    exact = _series_truth(t, order, powers, coeffs)
    gl_bound = _series_bound_constant(order, powers, coeffs) * h * t[1:] ** (powers[0] - order - 1)
    memory_bound = cap.error_bound * h**-order * np.max(np.abs(np.sin(t)))
    assert np.all(np.abs(y_cap[1:] - exact[1:]) <= gl_bound + memory_bound + 1e-12)
    assert np.max(np.abs(y_cap)) < 2.0 < h**-order * e0


def test_reset_and_initial_values():
    d = StreamingDerivative(1.5, 0.01, (2,), method="fast", initial="caputo", initial_rate=[0.0, 1.0])
    f = np.array([[1.0, 2.0], [1.5, 2.5], [1.7, 2.0]])
    y1 = d.update_block(f)
    d.reset()
    y2 = _run(d, f)
    np.testing.assert_allclose(y1, y2, rtol=1e-14)
    d.reset(initial_value=[0.0, 0.0], initial_rate=[0.0, 0.0])
    y3 = d.update_block(f)
    np.testing.assert_allclose(y3, gl_derivative(f, 1.5, 0.01), rtol=1e-12)
    # order < 1: the rate is not needed, the first sample is the initial value
    e = StreamingDerivative(0.5, 0.01, (2,), initial="caputo")
    assert np.all(e.update(f[0]) == 0.0)


def test_order_one_is_backward_difference():
    f = np.array([1.0, 3.0, 2.0, 7.0, 7.5])
    expect = np.diff(f, prepend=0.0) / 0.1
    np.testing.assert_allclose(gl_derivative(f, 1.0, 0.1), expect, rtol=1e-13)
    for method in ("full", "short", "fast"):
        d = StreamingDerivative(1.0, 0.1, (), method=method)
        np.testing.assert_allclose(d.update_block(f), expect, rtol=1e-13)
        assert d.error_bound <= 1e-12
    assert StreamingDerivative(1.0, 0.1, (), method="fast").p == 0


def test_soe_tail_properties():
    for order in (0.3, 1.5, 1.9):
        s = soe_tail(order, 8, 1e-9, 10**7)
        assert 0 < s.p < 45
        assert np.all((s.lam > 0) & (s.lam < 1))
        assert np.all(np.sign(s.coef) == (1 if order > 1 else -1))
        assert s.l1_error <= s.error_bound <= 1e-9
    # tighter tolerance needs more exponentials, a longer horizon too
    assert soe_tail(1.5, 8, 1e-11, 10**7).p > soe_tail(1.5, 8, 1e-9, 10**7).p
    assert soe_tail(1.5, 8, 1e-9, 10**9).p > soe_tail(1.5, 8, 1e-9, 10**5).p


# -------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"order": 2.5}, r"`order` must lie in \(0, 2\), got 2.5"),
        ({"order": 0.0}, r"`order` must lie in \(0, 2\), got 0.0"),
        ({"order": -1}, r"`order` must lie in \(0, 2\), got -1"),
        ({"order": float("nan")}, r"`order` must lie in \(0, 2\), got nan"),
        ({"order": "1.5"}, r"`order` must lie in \(0, 2\), got '1.5'"),
        ({"h": 0.0}, r"`h` must be a positive finite number, got 0.0"),
        ({"h": -1e-3}, r"`h` must be a positive finite number, got -0.001"),
        ({"h": float("inf")}, r"`h` must be a positive finite number, got inf"),
        ({"method": "exact"}, r"`method` must be one of 'full', 'short', 'fast', got 'exact'"),
        ({"initial": "rl"}, r"`initial` must be one of 'none', 'caputo', got 'rl'"),
        ({"shape": (2, 0)}, r"`shape` must contain positive integers, got \(2, 0\)"),
        ({"method": "short", "window": 1}, r"`window` must be an integer >= 2, got 1"),
        ({"method": "fast", "tol": 0.0}, r"`tol` must lie in \(0, 1\), got 0.0"),
        ({"method": "fast", "tol": 1e-14}, r"`tol` must be >= 1e-12"),
        ({"method": "fast", "horizon": 3}, r"`horizon` must be an integer >= 8, got 3"),
        ({"method": "fast", "block": 0}, r"`block` must be an integer >= 1, got 0"),
        ({"method": "short", "tol": 1e-9, "order": 0.5}, r"`max_window` = 1048576"),
        ({"initial": "caputo"}, r"`initial_rate` is required .*order 1.5"),
        ({"initial": "caputo", "initial_rate": [1.0, 2.0, 3.0]}, r"`initial_rate` must broadcast to shape \(2,\), got shape \(3,\)"),
        ({"initial_value": [np.nan, 0.0]}, r"`initial_value` contains non-finite values"),
    ],
)
def test_constructor_rejects_bad_input(kwargs, match):
    args = {"order": 1.5, "h": 1e-3, "shape": (2,)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        StreamingDerivative(**args)


@pytest.mark.parametrize("method", ["full", "short", "fast"])
def test_update_rejects_bad_samples(method):
    d = StreamingDerivative(1.5, 1e-3, (2,), method=method, window=10 if method == "short" else None)
    d.update([1.0, 2.0])
    with pytest.raises(ValueError, match=r"`sample` must have shape \(2,\), got \(3,\)"):
        d.update([1.0, 2.0, 3.0])
    for bad in ([np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]):
        with pytest.raises(ValueError, match="`sample` contains non-finite values"):
            d.update(bad)
    with pytest.raises(ValueError, match=r"`samples` must have shape \(K, 2,\), got \(4, 3\)"):
        d.update_block(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="`samples` contains non-finite values"):
        d.update_block(np.array([[0.0, 1.0], [np.nan, 0.0]]))
    # rejected samples leave the state untouched
    assert d.n == 1
    ref = StreamingDerivative(1.5, 1e-3, (2,), method=method, window=10 if method == "short" else None)
    ref.update([1.0, 2.0])
    np.testing.assert_array_equal(d.update([0.5, 0.5]), ref.update([0.5, 0.5]))


def test_reset_requires_rate_and_offline_rejects_bad_input():
    d = StreamingDerivative(1.5, 1e-3, (), initial="caputo", initial_rate=0.0)
    d.reset(initial_rate=1.0)
    with pytest.raises(ValueError, match="`order` must lie in"):
        gl_derivative(np.ones(5), 2.0, 0.1)
    with pytest.raises(ValueError, match="`h` must be a positive finite number, got nan"):
        gl_derivative(np.ones(5), 1.5, float("nan"))
    with pytest.raises(ValueError, match="`f` contains non-finite values"):
        gl_derivative(np.array([1.0, np.inf]), 1.5, 0.1)
    with pytest.raises(ValueError, match=r"`axis` must be an integer in \[-1, 1\), got 1"):
        gl_derivative(np.ones(5), 1.5, 0.1, axis=1)
    with pytest.raises(ValueError, match="`weights` must be one of 'gl', 'lubich2', got 'bdf3'"):
        gl_derivative(np.ones(5), 1.5, 0.1, weights="bdf3")
    with pytest.raises(ValueError, match="`initial` must be one of 'none', 'caputo', got 'x'"):
        gl_derivative(np.ones(5), 1.5, 0.1, initial="x")
    with pytest.raises(ValueError, match="`f` must contain at least one sample"):
        gl_derivative(np.ones((0, 2)), 1.5, 0.1)
    with pytest.raises(ValueError, match=r"`n` must be an integer >= 0, got -1"):
        gl_weights(0.5, -1)
    with pytest.raises(ValueError, match=r"`window` must be an integer >= 2, got 1"):
        short_memory_bound(0.5, 1)
