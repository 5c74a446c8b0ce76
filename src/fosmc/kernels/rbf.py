"""The RBF network of the proposed controller: features (3.7), output Ĥᵀξ (3.6) and the
update law (4.1), per run.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (3.6), (3.7), (4.1).
.. [2] P. A. Ioannou, J. Sun, Robust Adaptive Control, Prentice Hall 1996, §8.5 (leakage).
"""

from __future__ import annotations

import math

from fosmc.kernels._jit import njit

__all__ = ["features_run", "output_run", "update_run", "features", "output", "update"]


@njit(inline="always")
def features_run(z, mid, scale, centers, inv_sigma2, xi):
    """ξ_i = exp(−‖ẑ − c_i‖² / σ_i²) (3.7), with ẑ_d = (z_d − mid_d) · scale_d the input mapped
    from its expected range to [−1, 1]. z (D,), centers (N, D), inv_sigma2 = 1/σ_i² (N,)."""
    N, D = centers.shape
    for i in range(N):
        xi[i] = 0.0
    # ‖ẑ − c_i‖² summed over d in order for every node at once, so that ẑ_d is mapped once
    for d in range(D):
        z_hat = (z[d] - mid[d]) * scale[d]
        for i in range(N):
            diff = z_hat - centers[i, d]  # ẑ_d − c_id
            xi[i] += diff * diff
    for i in range(N):
        xi[i] = math.exp(-xi[i] * inv_sigma2[i])


@njit(inline="always")
def output_run(H, xi, out):
    """ĥ_k = Σ_i Ĥ_ik ξ_i, the network term Ĥᵀξ of (3.6)/(3.10). H (N, k), xi (N,), out (k,)."""
    for k in range(H.shape[1]):
        y = 0.0
        for i in range(H.shape[0]):
            y += H[i, k] * xi[i]
        out[k] = y


@njit(inline="always")
def update_run(H, xi, r, rate, h, leakage):
    """One forward-Euler step of (4.1) with Λ_H = λ I and σ-modification, in place:
    Ĥ ← (1 − h λ σ) Ĥ + h λ ξ rᵀ (σ = 0 is the paper's law, the exact integral of the held
    ξ rᵀ over the period)."""
    hl = h * rate
    decay = 1.0 - hl * leakage
    for i in range(H.shape[0]):
        g = xi[i] * hl
        for k in range(H.shape[1]):
            H[i, k] = H[i, k] * decay + g * r[k]


@njit
def features(Z, mid, scale, centers, inv_sigma2, XI):
    """``features_run`` for every run: Z (B, D) → XI (B, N)."""
    for b in range(Z.shape[0]):
        features_run(Z[b], mid, scale, centers, inv_sigma2, XI[b])


@njit
def output(W, XI, out):
    """``output_run`` for every run: W (B, N, k), XI (B, N) → out (B, k)."""
    for b in range(W.shape[0]):
        output_run(W[b], XI[b], out[b])


@njit
def update(W, XI, R, rate, h, leakage):
    """``update_run`` for every run, with per-run λ and σ (B,)."""
    for b in range(W.shape[0]):
        update_run(W[b], XI[b], R[b], rate[b], h, leakage[b])
