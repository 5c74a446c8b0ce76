"""τ_d(t) at any time, for one run: what an adaptive integrator needs between the tabulated
times (the fixed-step RK4 loop uses :meth:`fosmc.disturbances.Disturbance.sample_grid`
tables instead; ``tests/test_kernels.py`` holds both equal to rounding).

The terms of a :class:`~fosmc.disturbances.Sum` are packed by :func:`pack` into ``KIND``
(n_terms,), ``PAR`` (n_terms, B or 1, 3, W) and ``SHARED`` (n_terms, 2, W)::

    sinusoid   a sin(ω t + φ)                    PAR[..., :3] = a, ω, φ
    step       a for start ≤ t < stop            PAR[..., :3] = a, start, stop
    decaying   a e^(−λ t) sin(ω t + φ)           PAR[..., :4] = a, −λ, ω, φ
    multisine  Σ_k c_k sin(ω_k t + φ_k)          PAR[..., :2K] = c;  SHARED = ω, φ (band-limited noise)
"""

from __future__ import annotations

import math

import numpy as np

from fosmc.kernels._jit import njit

SINUSOID, STEP, DECAYING, MULTISINE = 0, 1, 2, 3


@njit
def tau_d_run(t, b, KIND, PAR, SHARED, out):
    """τ_d(t) = Σ terms of run b, into out (3,), the terms added in order."""
    for i in range(3):
        out[i] = 0.0
    for j in range(KIND.shape[0]):
        p = PAR[j, b if PAR.shape[1] > 1 else 0]
        kind = KIND[j]
        for i in range(3):
            if kind == SINUSOID:
                v = math.sin(t * p[i, 1] + p[i, 2]) * p[i, 0]
            elif kind == STEP:
                v = p[i, 0] if (p[i, 1] <= t and t < p[i, 2]) else 0.0
            elif kind == DECAYING:
                v = math.exp(t * p[i, 1]) * math.sin(t * p[i, 2] + p[i, 3]) * p[i, 0]
            else:
                v = 0.0
                for k in range(SHARED.shape[2]):
                    v += math.sin(SHARED[j, 0, k] * t + SHARED[j, 1, k]) * p[i, k]
            out[i] += v


def pack(disturbance, batch: int):
    """``KIND, PAR, SHARED`` for :func:`tau_d_run` from a Disturbance (None: no terms)."""
    from fosmc.disturbances import BandLimitedNoise, Decaying, Sinusoid, Step, Sum

    terms = [] if disturbance is None else (list(disturbance.terms) if isinstance(disturbance, Sum) else [disturbance])
    width = max([4] + [t._omega2.size for t in terms if isinstance(t, BandLimitedNoise)])
    runs = 1 if all((t.batch_size or 1) == 1 for t in terms) else batch
    kind = np.zeros(max(len(terms), 1), dtype=np.int64)
    par = np.zeros((max(len(terms), 1), runs, 3, width))
    shared = np.zeros((max(len(terms), 1), 2, width))
    full = lambda a: np.broadcast_to(np.asarray(a, dtype=float), (runs, 3))  # noqa: E731
    for j, term in enumerate(terms):
        if isinstance(term, Sinusoid):
            kind[j] = SINUSOID
            par[j, :, :, 0], par[j, :, :, 1], par[j, :, :, 2] = full(term._a), full(term._omega), full(term._phase)
        elif isinstance(term, Step):
            kind[j] = STEP
            if term._per_run_times:
                start, stop = term._start_col, term._stop_col
            else:
                start, stop = term.start, term.stop
            par[j, :, :, 0] = full(term._a)
            par[j, :, :, 1] = np.broadcast_to(np.asarray(start, dtype=float).reshape(-1, 1), (runs, 3))
            par[j, :, :, 2] = np.broadcast_to(np.asarray(stop, dtype=float).reshape(-1, 1), (runs, 3))
        elif isinstance(term, Decaying):
            kind[j] = DECAYING
            par[j, :, :, 0], par[j, :, :, 1] = full(term._a), full(term._neg_rate)
            par[j, :, :, 2], par[j, :, :, 3] = full(term._omega), full(term._phase)
        elif isinstance(term, BandLimitedNoise):
            kind[j] = MULTISINE
            K2 = term._omega2.size
            coef = term._coef.reshape(term._shape + (K2,))  # (runs, 3, 2K)
            par[j, :, :, :K2] = np.broadcast_to(coef, (runs, 3, K2))
            shared[j, 0, :K2], shared[j, 1, :K2] = term._omega2, term._phase2
        else:
            raise TypeError(f"no kernel for the disturbance term {term!r}")
    if not terms:
        kind[0] = STEP  # a zero step: τ_d = 0
    return kind, par, shared


@njit
def tau_d_batch(t, KIND, PAR, SHARED, out):
    """``tau_d_run`` for every run at one time: out (B, 3)."""
    for b in range(out.shape[0]):
        tau_d_run(t, b, KIND, PAR, SHARED, out[b])
