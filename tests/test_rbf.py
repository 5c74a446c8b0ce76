"""The RBF network (3.6)–(3.7) and update law (4.1) against independent truth."""

import json
import math

import numpy as np
import pytest

from fosmc.rbf import MAX_GRID_NODES, RBFNetwork

RNG = np.random.default_rng(20250309)


def random_net(n=7, d=3, rng=RNG):
    centers = rng.uniform(-1.2, 1.2, (n, d))
    widths = rng.uniform(0.3, 1.5, n)
    lower = rng.uniform(-5.0, 5.0, d)
    upper = lower + rng.uniform(0.1, 4.0, d)
    return RBFNetwork(centers, widths, lower, upper)


def direct_features(net, z):
    """ξ_i = exp(−‖ẑ − c_i‖²/σ_i²) by an explicit loop over runs and nodes (3.7)."""
    mid = (net.lower + net.upper) / 2
    half = (net.upper - net.lower) / 2
    out = np.empty((z.shape[0], net.n_nodes))
    for b in range(z.shape[0]):
        zn = (z[b] - mid) / half
        for i in range(net.n_nodes):
            out[b, i] = math.exp(-float(np.sum((zn - net.centers[i]) ** 2)) / net.widths[i] ** 2)
    return out


def box_samples(net, n, rng=RNG, margin=0.0):
    span = net.upper - net.lower
    return rng.uniform(net.lower - margin * span, net.upper + margin * span, (n, net.n_inputs))


# ---------------------------------------------------------------- features
def test_features_equal_a_direct_loop_over_nodes():
    net = random_net()
    z = box_samples(net, 50, margin=0.3)
    np.testing.assert_allclose(net.features(z), direct_features(net, z), rtol=1e-12, atol=1e-300)


def test_features_lie_in_unit_interval_and_equal_one_at_a_centre():
    net = random_net(n=11, d=4)
    xi = net.features(box_samples(net, 200))
    assert xi.shape == (200, 11) and np.all(xi > 0) and np.all(xi <= 1.0)
    mid, half = (net.lower + net.upper) / 2, (net.upper - net.lower) / 2
    at_centres = net.features(mid + half * net.centers)  # row i is the input at centre i
    np.testing.assert_allclose(np.diag(at_centres), 1.0, rtol=0, atol=1e-14)
    assert np.all(at_centres <= 1.0)
    # Far outside the box the features decay to 0 but never go negative or NaN.
    far = net.features(np.full((1, 4), 1e6))
    assert np.all(far == 0.0)


def test_normalisation_maps_the_box_to_minus_one_one():
    net = random_net(d=5)
    np.testing.assert_allclose(net.normalise(np.stack([net.lower, net.upper])), [[-1.0] * 5, [1.0] * 5], atol=1e-15)


def test_jacobian_matches_central_differences():
    net = random_net(n=6, d=3)
    z = box_samples(net, 5)
    jac = net.jacobian(z)
    assert jac.shape == (5, 6, 3)
    span = net.upper - net.lower
    fd = np.empty_like(jac)
    for d in range(3):
        step = 1e-6 * span[d]
        dz = np.zeros(3)
        dz[d] = step
        fd[:, :, d] = (net.features(z + dz) - net.features(z - dz)) / (2 * step)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-8 * np.abs(jac).max())


# ---------------------------------------------------------------- layouts
def test_diagonal_layout_spacing_width_and_overlap():
    d, n = 10, 9
    lower, upper = -np.arange(1.0, 11.0), np.arange(1.0, 11.0) * 2
    net = RBFNetwork.from_ranges(lower, upper, nodes=n)
    levels = -1 + 2 * np.arange(n) / (n - 1)
    np.testing.assert_allclose(net.centers, np.repeat(levels[:, None], d, axis=1), atol=1e-15)
    spacing = 2 * math.sqrt(d) / (n - 1)
    np.testing.assert_allclose(net.widths, math.sqrt(2) * spacing, rtol=1e-15)
    mid, half = (lower + upper) / 2, (upper - lower) / 2
    xi = net.features(mid + half * net.centers)
    # neighbour overlap e^{-1/2}, second neighbour e^{-2}, along the diagonal
    np.testing.assert_allclose(np.diag(xi, 1), math.exp(-0.5), rtol=1e-13)
    np.testing.assert_allclose(np.diag(xi, 2), math.exp(-2.0), rtol=1e-13)
    assert net.n_nodes == 9 and net.n_inputs == 10 and net.layout == "diagonal"


def test_single_node_sits_in_the_middle():
    net = RBFNetwork.from_ranges([0.0, 0.0], [2.0, 4.0], nodes=1)
    np.testing.assert_array_equal(net.centers, [[0.0, 0.0]])
    # the box corner (distance √D from the centre) sees e^{-1/2}
    np.testing.assert_allclose(net.features(np.array([[2.0, 4.0]])), [[math.exp(-0.5)]], rtol=1e-14)


def test_grid_layout_and_its_size_limit():
    net = RBFNetwork.from_ranges([0.0, -1.0], [1.0, 1.0], nodes=4, layout="grid")
    assert net.n_nodes == 16
    levels = np.linspace(-1, 1, 4)
    assert {tuple(c) for c in net.centers.round(12)} == {(a, b) for a in levels.round(12) for b in levels.round(12)}
    np.testing.assert_allclose(net.widths, math.sqrt(2) * 2 / 3)
    assert RBFNetwork.from_ranges(-np.ones(12), np.ones(12), nodes=2, layout="grid").n_nodes == MAX_GRID_NODES
    with pytest.raises(ValueError, match=r"3\*\*10 = 59049 centres, more than the 4096"):
        RBFNetwork.from_ranges(-np.ones(10), np.ones(10), nodes=3, layout="grid")


def test_random_layout_is_a_seeded_latin_hypercube():
    n, d = 12, 4
    a = RBFNetwork.from_ranges(-np.ones(d), np.ones(d), nodes=n, layout="random", seed=3)
    b = RBFNetwork.from_ranges(-np.ones(d), np.ones(d), nodes=n, layout="random", seed=3)
    c = RBFNetwork.from_ranges(-np.ones(d), np.ones(d), nodes=n, layout="random", seed=4)
    np.testing.assert_array_equal(a.centers, b.centers)
    assert not np.array_equal(a.centers, c.centers)
    # Latin hypercube: in every dimension each of the n strata of [-1, 1] holds one centre.
    strata = np.floor((a.centers + 1) / 2 * n).astype(int)
    for k in range(d):
        assert sorted(strata[:, k]) == list(range(n))
    np.testing.assert_allclose(a.widths, math.sqrt(2) * 2 * n ** (-1 / d), rtol=1e-14)  # cell-size rule


def test_explicit_width_overrides_the_rule():
    net = RBFNetwork.from_ranges([0, 0], [1, 1], nodes=5, width=0.25)
    np.testing.assert_array_equal(net.widths, 0.25)


# ---------------------------------------------------------------- approximation
def _fit_error(net, func, rng):
    z_fit = box_samples(net, 3000, rng)
    z_test = box_samples(net, 2000, rng)
    phi = net.features(z_fit)
    w, *_ = np.linalg.lstsq(phi, func(z_fit), rcond=None)
    pred = RBFNetwork.output(np.broadcast_to(w, (z_test.shape[0],) + w.shape), net.features(z_test))
    return float(np.sqrt(np.mean((pred - func(z_test)) ** 2)))


def smooth_2d(z):
    y, th = z[:, 0], z[:, 1]
    return np.stack([np.sin(1.5 * y) * np.cos(th) + 0.3 * y * th, np.exp(-0.5 * th) - 0.2 * y**2], axis=1)


@pytest.mark.parametrize(
    "layout, sizes, final",
    [("grid", (3, 5, 9), 0.04), ("random", (10, 40, 160), 0.08)],
)
def test_least_squares_fit_improves_with_nodes(layout, sizes, final):
    """Universal approximation (Park & Sandberg 1991) in practice: more nodes, smaller error.

    With the default width (std = spacing) the error is limited by the box edges, about 2–4 %
    of the function's RMS at these sizes; the test pins the trend and the level.
    """
    lower, upper = np.array([-2.0, -1.0]), np.array([2.0, 3.0])
    scale = float(np.sqrt(np.mean(smooth_2d(box_samples(RBFNetwork.from_ranges(lower, upper), 2000)) ** 2)))
    errors = [
        _fit_error(RBFNetwork.from_ranges(lower, upper, nodes=n, layout=layout, seed=1), smooth_2d, np.random.default_rng(7)) / scale
        for n in sizes
    ]
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < final, errors
    assert errors[0] > 3 * errors[2], errors  # a real improvement, not noise


# ---------------------------------------------------------------- the adaptive law (4.1)
def test_update_is_the_euler_step_of_the_law():
    net = random_net(n=5, d=2)
    B, k, h, lam, sigma = 4, 2, 1e-3, 7.0, 0.3
    W = RNG.normal(size=(B, 5, k))
    xi = net.features(box_samples(net, B))
    r = RNG.normal(size=(B, k))
    expected = W + h * lam * (xi[:, :, None] * r[:, None, :] - sigma * W)
    out = net.update(W, xi, r, lam, h, leakage=sigma)
    assert out is W  # in place
    np.testing.assert_allclose(W, expected, rtol=1e-14, atol=1e-16)
    frozen = W.copy()
    net.update(W, xi, r, 0.0, h)
    np.testing.assert_array_equal(W, frozen)


def _adaptive_error_system(h, T, lam=50.0):
    """Euler-simulate M ṙ = Hᵀξ − Ĥᵀξ − K r, dĤ/dt = λ ξ rᵀ (Ĥ by RBFNetwork.update).

    Returns V_n, the exact increments predicted for forward Euler, ∫ rᵀKr dt, and max |r|
    over the last second.
    """
    net = RBFNetwork.from_ranges([-1.2, -1.2], [1.2, 1.2], nodes=4, layout="grid")
    H = np.random.default_rng(5).normal(size=(net.n_nodes, 2))
    M, K = np.array([2.0, 0.5]), np.array([3.0, 1.0])
    r = np.array([[0.5, -0.3]])
    W = net.init_weights(1, 2)
    steps = int(round(T / h))
    V, predicted, r_late, dissipated = np.empty(steps + 1), np.empty(steps), 0.0, 0.0
    for n in range(steps + 1):
        Ht = H - W[0]
        V[n] = 0.5 * float(np.sum(M * r**2)) + 0.5 * float(np.sum(Ht * Ht)) / lam
        if n == steps:
            break
        t = n * h
        xi = net.features(np.array([[math.sin(t), math.cos(math.sqrt(2) * t)]]))
        rhs = (Ht.T @ xi[0])[None] - K * r
        # ΔV = −h rᵀKr + ½h² [(a − Kr)ᵀ M⁻¹ (a − Kr) + λ ‖ξ‖² ‖r‖²],  a = H̃ᵀξ
        predicted[n] = -h * float(np.sum(K * r**2)) + 0.5 * h**2 * (
            float(np.sum(rhs**2 / M)) + lam * float(np.sum(xi**2)) * float(np.sum(r**2))
        )
        dissipated += h * float(np.sum(K * r**2))
        net.update(W, xi, r, lam, h)
        r = r + h * rhs / M
        if t >= T - 1.0:
            r_late = max(r_late, float(np.abs(r).max()))
    return V, predicted, dissipated, r_late


def test_lyapunov_function_decreases_under_the_adaptive_law():
    """V = ½ rᵀMr + ½ tr(H̃ᵀΛ⁻¹H̃) has V̇ = −rᵀKr under (4.1) (proof of Theorem 4.1).

    With forward Euler for both r and Ĥ the increment is exactly
    ΔV = −h rᵀKr + ½h² [(a − Kr)ᵀ M⁻¹ (a − Kr) + λ ‖ξ‖² ‖r‖²],  a = H̃ᵀξ:
    V falls at the continuous rate up to a step error O(h²), and the energy balance
    V(0) − V(T) = ∫ rᵀKr dt holds to O(h).
    """
    runs = {h: _adaptive_error_system(h, T=8.0) for h in (1e-3, 5e-4)}
    mismatch, rise = {}, {}
    for h, (V, predicted, dissipated, r_late) in runs.items():
        # The update is exactly the Euler step of (4.1): ΔV matches the identity to rounding.
        np.testing.assert_allclose(np.diff(V), predicted, rtol=0, atol=1e-13 * V[0])
        rise[h] = np.max(np.diff(V)) / V[0]
        mismatch[h] = abs(V[0] - V[-1] - dissipated) / V[0]
        assert rise[h] < 2e-5 and V[-1] < 0.5 * V[0]
        assert r_late < 0.05 * 0.5  # r → small (|r(0)| = 0.5; ≈ 0.013 at T = 8 s)
    assert rise[1e-3] > 3 * rise[5e-4]  # the rises are step error: second order
    assert 1.7 < mismatch[1e-3] / mismatch[5e-4] < 2.3  # energy balance: first order


def test_euler_adaptation_has_the_predicted_step_limit():
    """With ξ frozen, m ṙ = −ξᵀH̃ − k r, dH̃/dt = −λ ξ r is an oscillator s² + (k/m)s + λ‖ξ‖²/m;
    forward Euler of an underdamped one is stable iff h < k / (λ ‖ξ‖²)."""
    net = RBFNetwork.from_ranges([-1.0], [1.0], nodes=3)
    xi = net.features(np.array([[0.2]]))
    m, k, lam = 1.0, 2.0, 400.0
    h_limit = k / (lam * float(np.sum(xi**2)))
    assert lam * float(np.sum(xi**2)) / m > (k / (2 * m)) ** 2  # underdamped
    growth = {}
    for factor in (0.5, 1.5):
        h = factor * h_limit
        W, r = np.ones((1, 3, 1)), np.zeros((1, 1))
        for _ in range(10000):
            r_next = r + h * (-float(xi[0] @ W[0, :, 0]) - k * r) / m
            net.update(W, xi, r, lam, h)
            r = r_next
        growth[factor] = abs(float(xi[0] @ W[0, :, 0])) + abs(float(r[0, 0]))  # the coupled mode p = ξᵀĤ
    p0 = float(np.sum(xi))
    assert growth[0.5] < 1e-2 * p0 and growth[1.5] > 1e3 * p0


def test_leakage_shrinks_weights_geometrically_when_r_is_zero():
    net = random_net(n=4, d=2)
    W0 = RNG.normal(size=(3, 4, 2))
    W = W0.copy()
    xi = net.features(box_samples(net, 3))
    rates = np.array([1.0, 5.0, 20.0])
    for _ in range(100):
        net.update(W, xi, np.zeros((3, 2)), rates, 1e-3, leakage=2.0)
    np.testing.assert_allclose(W, W0 * ((1 - 1e-3 * rates * 2.0) ** 100)[:, None, None], rtol=1e-12)
    W = W0.copy()
    net.update(W, xi, np.zeros((3, 2)), rates, 1e-3)  # the paper's law: no drift without r
    np.testing.assert_array_equal(W, W0)


# ---------------------------------------------------------------- batching
def test_a_batch_equals_single_runs_bit_for_bit():
    net = RBFNetwork.from_ranges(-np.arange(1, 11.0), np.arange(1, 11.0), nodes=9)
    B = 200
    z = box_samples(net, B, margin=0.2)
    W = RNG.normal(size=(B, 9, 2))
    r = RNG.normal(size=(B, 2))
    rates = RNG.uniform(0.5, 50.0, B)
    xi = net.features(z)
    out = net.output(W, xi)
    W_batch = net.update(W.copy(), xi, r, rates, 1e-3, leakage=0.1)
    for b in range(B):
        one = slice(b, b + 1)
        xi_b = net.features(z[one])
        np.testing.assert_array_equal(xi_b, xi[one])
        np.testing.assert_array_equal(net.output(W[one], xi_b), out[one])
        np.testing.assert_array_equal(net.update(W[one].copy(), xi_b, r[one], float(rates[b]), 1e-3, leakage=0.1), W_batch[one])


def test_output_is_h_transpose_xi():
    W = RNG.normal(size=(3, 5, 2))
    xi = RNG.uniform(size=(3, 5))
    np.testing.assert_allclose(RBFNetwork.output(W, xi), [W[b].T @ xi[b] for b in range(3)], rtol=1e-14)
    net = RBFNetwork.from_ranges([0.0], [1.0], nodes=5)
    assert net.init_weights(3).shape == (3, 5, 2) and not net.init_weights(2, outputs=1).any()


# ---------------------------------------------------------------- validation and metadata
@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(nodes=0), "`nodes` must be an integer >= 1, got 0"),
        (dict(nodes=2.5), "`nodes` must be an integer >= 1, got 2.5"),
        (dict(layout="hex"), "`layout` must be one of 'diagonal', 'random', 'grid', got 'hex'"),
        (dict(width=-1.0), "`width` must be a finite scalar > 0, got -1.0"),
        (dict(seed=-3), "`seed` must be an integer >= 0, got -3"),
        (dict(lower=[0.0, 1.0]), r"`lower` must be < `upper` in every dimension, got lower\[1\] = 1.0 >= upper\[1\] = 1.0"),
        (dict(upper=[1.0, np.inf]), "`upper` must be finite"),
        (dict(upper=[1.0, 1.0, 1.0]), "`upper` must have the shape of `lower`"),
    ],
)
def test_bad_construction_arguments_are_named(kwargs, needle):
    args = dict(lower=[0.0, 0.0], upper=[1.0, 1.0])
    args.update(kwargs)
    with pytest.raises(ValueError, match=needle):
        RBFNetwork.from_ranges(**args)


@pytest.mark.parametrize(
    "args, needle",
    [
        ((np.zeros(3), 1.0, [0], [1]), r"`centers` must be shaped \(N, D\)"),
        ((np.zeros((2, 1)), [1.0, 0.0], [0], [1]), "`widths` must be > 0, got 0.0"),
        ((np.zeros((2, 1)), [1.0, 1.0, 1.0], [0], [1]), r"`widths` must be a scalar or shaped \(N,\) = \(2,\)"),
        ((np.full((2, 1), np.nan), 1.0, [0], [1]), "`centers` must be finite"),
        ((np.zeros((2, 2)), 1.0, [0], [1]), r"`lower` and `upper` must be shaped \(D,\) = \(2,\)"),
    ],
)
def test_bad_network_arguments_are_named(args, needle):
    with pytest.raises(ValueError, match=needle):
        RBFNetwork(*args)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(rate=-1.0), "`rate` must be finite and >= 0, got -1.0"),
        (dict(rate=np.array([1.0, -2.0])), "`rate` must be finite and >= 0, got -2.0"),
        (dict(rate=np.ones(3)), r"`rate` must be a scalar or shaped \(B,\) = \(2,\)"),
        (dict(h=0.0), "`h` must be a finite number > 0, got 0.0"),
        (dict(leakage=-0.1), "`leakage` must be a finite number >= 0, got -0.1"),
        (dict(rate=100.0, leakage=20.0), "h·rate·leakage must be <= 1, got 2.0"),
    ],
)
def test_bad_update_arguments_are_named(kwargs, needle):
    args = dict(rate=1.0, h=1e-3, leakage=0.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=needle):
        RBFNetwork.update(np.zeros((2, 3, 2)), np.ones((2, 3)), np.ones((2, 2)), **args)


def test_json_round_trip_is_exact():
    for net in (random_net(), RBFNetwork.from_ranges(-np.ones(3), [2.0, 3.0, 4.0], nodes=6, layout="random", seed=11)):
        back = RBFNetwork.from_dict(json.loads(json.dumps(net.to_dict())))
        for name in ("centers", "widths", "lower", "upper"):
            np.testing.assert_array_equal(getattr(back, name), getattr(net, name))
        assert (back.layout, back.seed) == (net.layout, net.seed)
        z = box_samples(net, 10)
        np.testing.assert_array_equal(back.features(z), net.features(z))
    with pytest.raises(ValueError, match="unknown key"):
        RBFNetwork.from_dict({**net.to_dict(), "colour": "red"})


def test_arrays_are_read_only():
    net = random_net()
    with pytest.raises(ValueError):
        net.centers[0, 0] = 5.0


def test_per_run_leakage_in_the_update_equals_runs_one_by_one():
    """Issue 8.7: a (B,) leakage used to raise 'truth value ... ambiguous'; each run must see its own σ."""
    from fosmc.rbf import RBFNetwork

    rng = np.random.default_rng(4)
    net = RBFNetwork(rng.normal(size=(5, 3)), np.full(5, 1.2), -np.ones(3), np.ones(3))
    weights = rng.normal(size=(3, 5, 2))
    xi, r = rng.random((3, 5)), rng.normal(size=(3, 2))
    leakage, rate = np.array([0.0, 0.5, 2.0]), 1.5
    together = net.update(weights.copy(), xi, r, rate, 1e-3, leakage)
    for b in range(3):
        alone = net.update(weights[b:b + 1].copy(), xi[b:b + 1], r[b:b + 1], rate, 1e-3, float(leakage[b]))
        np.testing.assert_array_equal(together[b], alone[0])
    with pytest.raises(ValueError, match=r"h·rate·leakage must be <= 1, got 1.5"):  # the per-run product, not max × max
        net.update(weights.copy(), xi, r, np.array([1000.0, 1.0, 1.0]), 1e-3, np.array([1.5, 900.0, 0.0]))
    net.update(weights.copy(), xi, r, np.array([1000.0, 1.0, 1.0]), 1e-3, np.array([0.5, 900.0, 0.0]))  # all <= 1
