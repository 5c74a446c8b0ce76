"""Benchmark of fosmc.fractional: streaming cost per update, offline cost, accuracy.

Compared side by side, in the same run, with the public packages ``fracmem`` (streaming
sum-of-exponentials filter, one channel) and ``differint`` (offline GL by circular FFT).
``run()`` returns a markdown section; see ``benchmarks/run.py``.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
from scipy.special import gamma

from fosmc import fractional as fr

ORDER = 1.5
H = 1e-3
NS = (10**4, 10**5, 10**6)
CHANNELS = (1, 1000)
TARGET_FAST_1CH_US = 5.0
TARGET_FAST_PER_CH_US = 0.05
TARGET_OFFLINE_MS = 30.0


def _median_time(fn, repeats: int, number: int) -> float:
    """Median over ``repeats`` of the mean time of ``number`` calls, in seconds."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - t0) / number)
    return float(np.median(out))


def _prefill(d: fr.StreamingDerivative, n: int, C: int, rng) -> str:
    """Bring ``d`` to ``n`` samples seen; returns a note on how."""
    chunk = rng.standard_normal((min(n, 8192 if C > 1 else 65536), C)).reshape(-1, *d.shape)
    if d.method == "full":
        # the O(n) sum costs the same for any values: allocate the history (zeros, i.e. the
        # state after n zero samples) instead of pushing n samples at O(n) each
        d._grow(n + 64)
        d.n = n
        return "history allocated (zeros)"
    if d.method == "short":
        # the state of "short" is only its last window - 1 samples plus the counter
        m = min(n, 4 * d.window)
        while d.n < m:
            d.update_block(chunk[: min(len(chunk), m - d.n)])
        d.n = n
        return "last samples pushed, counter set"
    if d.method == "fast" and C > 1:
        # the state of "fast" is bounded (modes, window, block) and its cost per update does
        # not depend on n or on the values: push 2e4 samples (1250 blocks, every mode filled)
        # instead of 1e9 channel-samples (~40 s), then set the counter
        m = min(n, 20000)
        while d.n < m:
            d.update_block(chunk[: min(len(chunk), m - d.n)])
        d.n = n
        return "2e4 samples pushed, counter set"
    while d.n < n:
        d.update_block(chunk[: min(len(chunk), n - d.n)])
    return "pushed"


def _update_cost(method: str, n: int, C: int, rng) -> tuple[float, str]:
    d = fr.StreamingDerivative(ORDER, H, (C,), method=method)
    if method == "full" and C > 1 and n > 10**5:
        return math.nan, f"skipped: {n * C * 8 / 1e9:.0f} GB of history"
    note = _prefill(d, n, C, rng)
    xs = [rng.standard_normal(C) for _ in range(16)]
    it = iter(range(1 << 62))

    def step():
        d.update(xs[next(it) & 15])

    per = {("full", 1): 200, ("short", 1): 5000, ("fast", 1): 20000}.get((method, C))
    if per is None:
        per = {"full": max(2, 10**8 // (n * C * 10)), "short": 20, "fast": 2000}[method]
    if method == "full" and C == 1:
        per = max(20, 10**7 // n)
    if method == "full":
        d._grow(d.n + 7 * per + 1)  # no buffer doubling inside the timed loop
    return _median_time(step, 7 if per > 4 else 3, per), note


def _finite_check_cost() -> str:
    rows = []
    for C in (1, 2, 1000):
        x = np.ones(C)
        t_dot = _median_time(lambda: math.isfinite(x.dot(x)), 7, 20000)
        t_np = _median_time(lambda: np.isfinite(x).all(), 7, 20000)
        rows.append(f"| {C} | {t_dot * 1e6:.2f} | {t_np * 1e6:.2f} |")
    return "\n".join(
        ["| channels | `math.isfinite(x @ x)` (used) µs | `np.isfinite(x).all()` µs |", "|---|---|---|"] + rows
    )


def _soe_table() -> str:
    rows = []
    block = fr.StreamingDerivative(ORDER, H, (1000,), method="fast").block
    for order in (0.3, 0.5, 0.9, 1.2, 1.5, 1.9):
        fr.soe._soe_tail_cached.cache_clear()
        t0 = time.perf_counter()
        s = fr.soe_tail(order, 8, 1e-9, 10**7)
        dt = time.perf_counter() - t0
        rows.append(
            f"| {order} | 8 | {block} | {s.p} | {s.n_nodes} | {s.l1_error:.2e} | {s.error_bound:.2e} "
            f"| {s.l1_error_10x:.1e} | {s.beyond_horizon:.1e} | {dt * 1e3:.0f} |"
        )
    return "\n".join(
        [
            "| order | L (exact lags) | K (block) | p (exponentials) | trapezoid nodes "
            "| l1 error to 1e7 | error_bound | l1 error to 1e8 | beyond_horizon (any n) | build ms |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        + rows
    )


def _accuracy(n: int):
    """Offline and streaming errors for f = (t/T)^3 (GL is uniformly O(h) for it)."""
    t = np.arange(n) * H
    T = t[-1]
    f = (t / T) ** 3
    exact = gamma(4) / gamma(4 - ORDER) * T**-3 * t ** (3 - ORDER)
    scale = np.max(np.abs(exact))
    res = {}

    def rel(y):
        e = np.abs(np.asarray(y) - exact)
        return float(np.max(e) / scale), float(e[-1] / abs(exact[-1]))

    y_gl = fr.gl_derivative(f, ORDER, H)
    res["gl"] = rel(y_gl)
    res["lubich2"] = rel(fr.gl_derivative(f, ORDER, H, weights="lubich2"))
    for method in ("short", "fast"):
        d = fr.StreamingDerivative(ORDER, H, (1,), method=method)
        y = d.update_block(f[:, None])[:, 0]
        res[method] = rel(y) + (float(np.max(np.abs(y - y_gl)) / (H**-ORDER)),)
    return exact, scale, res


def run() -> str:
    rng = np.random.default_rng(0)
    out = ["## fractional — `fosmc.fractional`", ""]
    d_short = fr.StreamingDerivative(ORDER, H, (1,), method="short")
    d_fast1 = fr.StreamingDerivative(ORDER, H, (1,), method="fast")
    d_fastC = fr.StreamingDerivative(ORDER, H, (1000,), method="fast")
    out += [
        "Run with `--blas-threads 1`: with the default multi-threaded OpenBLAS on this loaded 2-core "
        "machine single BLAS calls stalled for ~8 ms at random (e.g. a 1e5-element dot product: "
        "8 ms instead of 20 µs), which swamps the medians. Simulation workers should pin BLAS to "
        "one thread too.",
        "",
        f"Order {ORDER}, h = {H:g} s. Defaults: `short` tol 1e-6 → window {d_short.window} "
        f"(error_bound {d_short.error_bound:.2e}); `fast` tol 1e-9, horizon 1e7 → L = {d_fast1.window} exact lags, "
        f"p = {d_fast1.p} exponentials, block K = {d_fast1.block} (any number of channels: {d_fastC.block} at 1000), "
        f"error_bound {d_fast1.error_bound:.2e}. Error unit: tol · h^-order · max|f|.",
        "",
        "### Cost of one `update` after n samples (median of repeats)",
        "",
        "| method | channels | n = 1e4 | n = 1e5 | n = 1e6 | memory (floats/channel at 1e6) |",
        "|---|---|---|---|---|---|",
    ]
    costs = {}
    notes = set()
    for method in ("full", "short", "fast"):
        for C in CHANNELS:
            cells = []
            for n in NS:
                t, note = _update_cost(method, n, C, rng)
                costs[method, C, n] = t
                notes.add(f"{method}/{C} ch: {note}")
                if math.isnan(t):
                    cells.append(note)
                elif C == 1:
                    cells.append(f"{t * 1e6:.2f} µs")
                else:
                    cells.append(f"{t * 1e6:.0f} µs ({t * 1e6 / C * 1e3:.1f} ns/ch)")
            mem = {"full": "n (history)", "short": str(fr.StreamingDerivative(ORDER, H, (C,), method="short").memory),
                   "fast": str(fr.StreamingDerivative(ORDER, H, (C,), method="fast").memory)}[method]
            out.append(f"| {method} | {C} | " + " | ".join(cells) + f" | {mem} |")
    out += ["", "State preparation: " + "; ".join(sorted(notes)) + ".", ""]

    # ---- offline
    n_off = 10**5
    t = np.arange(n_off) * H
    f = (t / t[-1]) ** 3
    t_gl = _median_time(lambda: fr.gl_derivative(f, ORDER, H), 7, 3)
    fr.weights._lubich_weights_cached.cache_clear()
    t0 = time.perf_counter()
    fr.gl_derivative(f, ORDER, H, weights="lubich2")
    t_lub_cold = time.perf_counter() - t0
    t_lub = _median_time(lambda: fr.gl_derivative(f, ORDER, H, weights="lubich2"), 7, 3)
    f8 = np.tile(f[:, None], (1, 8))
    t_gl8 = _median_time(lambda: fr.gl_derivative(f8, ORDER, H), 5, 1)

    exact, scale, acc = _accuracy(n_off)
    lines = [
        "### Offline, n = 1e5, f = (t/T)³ on [0, T], T = (n-1) h",
        "",
        "Errors are against the analytic D^1.5 f = Γ(4)/Γ(2.5) T⁻³ t^1.5, relative to its maximum "
        "(whole grid) and to its value at T (last point).",
        "",
        "| implementation | time | max error, whole grid | error at last point |",
        "|---|---|---|---|",
        f"| fosmc `gl_derivative` (GL, zero-padded FFT) | {t_gl * 1e3:.1f} ms | {acc['gl'][0]:.2e} | {acc['gl'][1]:.2e} |",
        f"| fosmc `gl_derivative`, 8 channels | {t_gl8 * 1e3:.1f} ms | same | same |",
        f"| fosmc `gl_derivative(weights='lubich2')` | {t_lub * 1e3:.1f} ms (first call {t_lub_cold * 1e3:.0f} ms: Miller recursion, then cached) "
        f"| {acc['lubich2'][0]:.2e} | {acc['lubich2'][1]:.2e} |",
    ]
    try:
        from differint import differint as _di

        T = float(t[-1])
        t_di = _median_time(lambda: _di.GL(ORDER, f, 0.0, T, n_off), 5, 1)
        y_di = np.asarray(_di.GL(ORDER, f, 0.0, T, n_off))
        e = np.abs(y_di - exact)
        lines.append(
            f"| differint `GL` (circular FFT) | {t_di * 1e3:.1f} ms | {np.max(e) / scale:.2e} | {e[-1] / abs(exact[-1]):.2e} |"
        )
    except ImportError:
        lines.append("| differint | not installed | | |")
    for method in ("short", "fast"):
        lines.append(
            f"| fosmc streaming `{method}` via `update_block` | — | {acc[method][0]:.2e} | {acc[method][1]:.2e} |"
        )
    unit = H**-ORDER
    lines += [
        "",
        f"Streaming vs exact GL on this signal, in units of h^-1.5·max|f| = {unit:.3g}·max|f|: short "
        f"{acc['short'][2]:.1e}, fast {acc['fast'][2]:.1e} (bounds {d_short.error_bound:.1e}, "
        f"{d_fast1.error_bound:.1e}). This slow, one-signed signal is close to the worst case for "
        f"truncation: its derivative is only {exact[-1]:.2g} at T, while short memory's tolerance allows "
        f"{d_short.error_bound * unit:.2g} absolute, so `short` is useless here; `fast` stays at "
        f"{acc['fast'][2] * unit:.1g} absolute.",
        "",
    ]
    out += lines

    # ---- fracmem, streaming one channel
    out += ["### Streaming, one channel, versus fracmem", ""]
    try:
        import fracmem

        rows = []
        n_fm = 20000
        tt = np.arange(n_fm) * H
        for order in (ORDER, 0.5):
            x = (tt / tt[-1]) ** 3
            ex = gamma(4) / gamma(4 - order) * tt[-1] ** -3 * tt ** (3 - order)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                filt = fracmem.CompressedFractionalFilter.from_analytic(order, H, 32, 16, j_max=n_fm)
            filt.reset_stream()
            it = iter(x.tolist())
            t_fm = _median_time(lambda: filt.step(next(it)), 5, 2000)
            filt.reset_stream()
            y_fm = np.array([filt.step(v) for v in x])
            d = fr.StreamingDerivative(order, H, (), method="fast")
            xs = [np.float64(v) for v in x]
            it2 = iter(range(1 << 62))
            t_f = _median_time(lambda: d.update(xs[next(it2) % n_fm]), 5, 2000)
            d.reset()
            y_f = np.array([d.update(v) for v in xs])
            y_ref = fr.gl_derivative(x, order, H)
            for name, y, tm in (("fracmem `step` (L=32, p=16, j_max=n)", y_fm, t_fm), ("fosmc `fast` `update`", y_f, t_f)):
                e = np.abs(y - ex)
                rows.append(
                    f"| {order} | {name} | {tm * 1e6:.2f} µs | {np.max(e) / np.max(np.abs(ex)):.2e} | "
                    f"{e[-1] / abs(ex[-1]):.2e} | {np.max(np.abs(y - y_ref)) / H ** -order:.1e} |"
                )
        out += [
            f"n = {n_fm} steps, f = (t/T)³; errors vs the analytic derivative (relative, as above) and vs the exact GL "
            "sum (units of h^-order·max|f|). fracmem accepts order 1.5 but its analytic construction "
            "does not reproduce the GL sum there (see the error); 0.5 is inside its documented use.",
            "",
            "| order | implementation | per step | max error, whole grid | error at last point | vs exact GL |",
            "|---|---|---|---|---|---|",
        ] + rows + [""]
    except ImportError:
        out += ["fracmem not installed.", ""]

    # ---- targets
    f1 = costs["fast", 1, 10**6]
    fC = costs["fast", 1000, 10**6] / 1000
    out += [
        "### Targets (order 1.5, n = 1e6, default tolerance)",
        "",
        "| target | measured | status |",
        "|---|---|---|",
        _target("`fast`, 1 channel, per update", f1 * 1e6, TARGET_FAST_1CH_US, "µs"),
        _target("`fast`, 1000 channels, per channel-sample", fC * 1e6, TARGET_FAST_PER_CH_US, "µs"),
        _target("offline `gl_derivative`, n = 1e5", t_gl * 1e3, TARGET_OFFLINE_MS, "ms"),
        "",
        "Since the numba kernels (fosmc.kernels.fractional) replaced the numpy sums, an `update` is one "
        "compiled call: the 1-channel time is mostly the Python-to-numba call, the 1000-channel time the "
        "arithmetic itself (a sequential sum per channel). The previous numpy numbers (2026-12-12, "
        "quiet machine): fast 1 channel 2.6-3.7 µs, 1000 channels 34-39 ns/ch.",
        "",
        f"Ratios at n = 1e6, 1 channel: full/fast = {costs['full', 1, 10**6] / f1:.0f}×, short/fast = "
        f"{costs['short', 1, 10**6] / f1:.1f}×; 1000 channels: short/fast = "
        f"{costs['short', 1000, 10**6] / costs['fast', 1000, 10**6]:.0f}×.",
        "",
        "### Batch-size independence (bit for bit)",
        "",
        "A run computed inside a batch of B runs must equal the same run computed alone to the last bit "
        "(order 1.5, `initial=\"caputo\"` with per-run rates; runs 0, B/2 and B-1 compared over every step). "
        "Every sum over time or over the exponential modes is a plain sequential loop per channel in a "
        "numba kernel (no BLAS, no reduction across channels), and `update_block` is the same kernel "
        "called sample after sample, so a channel's value cannot depend on the other channels.",
        "",
        _batch_exactness(),
        "",
        "### Cost of exactness (history): BLAS implementation → the numpy fixed-order sums it was replaced by",
        "",
        "The previous implementation reduced with BLAS `dot`/`gemv`/`gemm` (fused multiply-add, cache "
        "blocking) and differed by ~1e-15 relative between batch sizes; the fixed-order sums are numpy "
        "elementwise products plus a separate summation pass, about 2× the work and memory traffic, and "
        "numpy's small-array overhead on top (both are now replaced by the numba kernels). Recorded once, "
        "not re-measured by this run: both versions "
        "timed alternately, configuration by configuration, in one process (best of 3 rounds; "
        f"{_EXACTNESS_COST_DATE}); the numpy version suffers more from a loaded machine than BLAS "
        "(`fast`, 1000 channels: 34-39 ns/ch, best of 11, when the machine was quiet). `fast` now uses one block length K = 16 for every "
        "channel count (before: 64 up to 16 channels, else 16; the block decides which lags are exact, so "
        "a channel-dependent default made results depend on the batch size).",
        "",
        _cost_of_exactness(),
        "",
        "### Sum-of-exponentials tail, tol 1e-9, horizon 1e7",
        "",
        _soe_table(),
        "",
        "### Per-step finite check",
        "",
        _finite_check_cost(),
    ]
    return "\n".join(out)


# Cost of exactness, measured once: per-update time in µs of the previous implementation
# (reductions through BLAS dot/gemv/gemm, results differing by ~1e-15 between batch sizes)
# and of this one, timed alternately configuration by configuration in one process with this
# module's _update_cost (best of 3 rounds each; BLAS threads 1), so that both saw the same
# machine load. Keys (method, channels); values per n = 1e4, 1e5, 1e6: (before, now).
_EXACTNESS_COST_DATE = "2026-12-12 08:42 UTC, load average 0.9-2.5 during the run"
_EXACTNESS_COST = {
    ("full", 1): ((5.092, 12.39), (23.32, 63.94), (244.4, 1203)),
    ("full", 1000): ((4797, 1.043e+04), (4.277e+04, 7.981e+04), (math.nan, math.nan)),
    ("short", 1): ((3.179, 8.385), (2.861, 6.14), (3.164, 7.031)),
    ("short", 1000): ((1558, 4812), (1639, 4593), (1593, 3747)),
    ("fast", 1): ((1.733, 3.333), (1.872, 3.692), (1.682, 3.372)),
    ("fast", 1000): ((8.66, 49.77), (7.068, 48.71), (7.575, 43.8)),
}


def _batch_exactness() -> str:
    """Largest difference between run b inside a batch of B runs and run b alone."""
    rng = np.random.default_rng(3)
    rows = []
    for method in ("full", "short", "fast"):
        for B, n in ((7, 2000), (64, 2000), (1000, 200)):
            f = 1.0 + rng.standard_normal((n, B, 2)).cumsum(axis=0) * 1e-2
            rate = rng.standard_normal((B, 2))
            worst = {}
            t0 = time.perf_counter()
            for how in ("update", "update_block"):
                def stream(shape, x, r):
                    d = fr.StreamingDerivative(ORDER, H, shape, method=method, initial="caputo", initial_rate=r)
                    if how == "update":
                        return np.array([d.update(v) for v in x])
                    cuts = [0, 1, 40, n // 3, n]
                    return np.concatenate([d.update_block(x[a:b]) for a, b in zip(cuts[:-1], cuts[1:])])

                y = stream((B, 2), f, rate)
                worst[how] = max(float(np.max(np.abs(y[:, b: b + 1] - stream((1, 2), f[:, b: b + 1], rate[b: b + 1]))))
                                 for b in (0, B // 2, B - 1))
            dt = time.perf_counter() - t0
            rows.append(f"| {method} | {B} | {n} | {worst['update']:.1e} | {worst['update_block']:.1e} | {dt:.1f} s |")
    return "\n".join(
        ["| method | B (runs, 2 channels each) | steps | max abs diff, `update` | max abs diff, `update_block` (chunks 1, 39, …) | check time |",
         "|---|---|---|---|---|---|"] + rows
    )


def _cost_of_exactness() -> str:
    rows = []
    for method in ("full", "short", "fast"):
        for C in CHANNELS:
            cells = []
            for old, new in _EXACTNESS_COST[method, C]:
                if math.isnan(old) or math.isnan(new):
                    cells.append("—")
                elif C == 1:
                    cells.append(f"{old:.3g} → {new:.3g} µs ({new / old:.1f}×)")
                else:
                    cells.append(f"{old / C * 1e3:.3g} → {new / C * 1e3:.3g} ns/ch ({new / old:.1f}×)")
            rows.append(f"| {method} | {C} | " + " | ".join(cells) + " |")
    return "\n".join(
        ["| method | channels | n = 1e4 | n = 1e5 | n = 1e6 |", "|---|---|---|---|---|"] + rows
    )


def _target(name: str, value: float, limit: float, unit: str) -> str:
    if value <= limit:
        status = f"met ({value / limit:.0%} of target)"
    else:
        status = f"missed by {value / limit - 1:.0%}"
    return f"| {name} ≤ {limit:g} {unit} | {value:.3g} {unit} | {status} |"


if __name__ == "__main__":
    print(run())
