"""Integer-order adaptive RBF-network sliding mode control: the classical law the paper extends.

Lewis, Liu & Yeşildirek (1995) (and, with Gaussian RBF networks, Liu 2013, ch. 8) control
``M̄ χ̈ + V̄ χ̇ + F̄ + τ̄_d = u`` with the filtered tracking error r = χ̄̇ + λχ̄ (χ̄ = χ_d − χ),
for which (2.6) becomes

    M̄ ṙ = −V̄ r + f(z) − u,    f = M̄ (χ̈_d + λχ̄̇) + V̄ (χ̇_d + λχ̄) + F̄ + τ̄_d,

and approximate the unknown f by a network Ĥᵀξ(z) that adapts online::

    u = Ĥᵀξ(z) + K_v r + K_s sat(r / φ),     dĤ/dt = Λ_H (ξ rᵀ − σ Ĥ),   Λ_H = λ_H I.

With ideal weights H (f = Hᵀξ exactly), H̃ = H − Ĥ and Property 3 (M̄̇ − 2V̄ skew), the
Lyapunov function V = ½ rᵀ M̄ r + ½ tr(H̃ᵀ Λ_H⁻¹ H̃) has, for σ = 0,

    V̇ = −rᵀ K_v r − K_s rᵀ sat(r/φ) ≤ 0,

so r → 0 and the weights stay bounded; with an approximation error ε (f = Hᵀξ + ε) r is
ultimately bounded, ‖r‖ ≲ (‖ε‖ + ‖τ̄_d‖) / K_v (Lewis et al. 1995, Theorem 3.1). The paper
(Kumar & Chaudhary 2025) keeps this network, its input z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d] and its
update (4.1), and replaces the integer-order surface by r = D^{α+1}χ̄ + χ̄̇ + Aχ̄ (3.1) and adds
the H∞ term Δ: this controller is the proposed one with α-term and Δ removed and a boundary
layer on its switching term. It reuses the project's network (:func:`fosmc.controllers.network_for`,
the kernels of :mod:`fosmc.kernels.rbf`): same features, same forward-Euler update after u.

References
----------
.. [1] F. L. Lewis, K. Liu, A. Yeşildirek, "Neural net robot controller with guaranteed
   tracking performance", IEEE Transactions on Neural Networks 6(3):703–715, 1995.
.. [2] J. Liu, "Radial Basis Function (RBF) Neural Network Control for Mechanical Systems",
   Springer 2013, ch. 8 (RBF adaptive sliding mode control of manipulators).
.. [3] P. A. Ioannou, J. Sun, "Robust Adaptive Control", Prentice Hall 1996, §8.5 (σ-modification).
.. [4] Kumar & Chaudhary 2025, eq. (3.1), (3.6)–(3.7), (3.10), (4.1).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fosmc.config import per_run
from fosmc.controllers import network_for, same_in_batch
from fosmc.controllers.base import CompiledController, Measurement, gain_rows, require_positive, stack_pairs
from fosmc.kernels._jit import njit
from fosmc.kernels.rbf import features_run, output_run, update_run
from fosmc.trajectories import ReferenceSample

__all__ = ["AdaptiveNNSMC", "AdaptiveNNSMCKernel", "adaptive_nn_smc_step", "build"]

# Columns of the gain row: λ, K_v, K_s, 1/φ per channel, λ_H, σ.
G_LAM, G_KV, G_KS, G_INV_PHI = 0, 2, 4, 6
G_RATE, G_LEAK = 8, 9
N_G = 10


class AdaptiveNNSMCKernel(NamedTuple):
    """The compiled state: gain rows, the network's constants and each run's weights and scratch."""

    G: np.ndarray  #: (B, N_G) per-run gain rows
    H: np.ndarray  #: (B, N, 2) weight estimates Ĥ, updated in place
    MID: np.ndarray  #: (D,) middle of each input's expected range
    SCALE: np.ndarray  #: (D,) 2 / (upper − lower): the range mapped to [−1, 1]
    CENTERS: np.ndarray  #: (N, D) node centres, normalised units
    INV_S2: np.ndarray  #: (N,) 1 / σ_i²
    Z: np.ndarray  #: (B, D) scratch: the network input of each run
    XI: np.ndarray  #: (B, N) scratch: the features
    R: np.ndarray  #: (B, 2) scratch: r for the update
    HH: np.ndarray  #: (B, 2) scratch: Ĥᵀξ
    h: float  #: control period, s


@njit(inline="always")
def adaptive_nn_smc_step(state, b, n, meas, ref, row, diag):
    """One sample of run b (module docstring); diag = [r (2), Ĥᵀξ (2), ‖Ĥ‖_F]."""
    g = state.G[b]
    z, xi, r, hh, H = state.Z[b], state.XI[b], state.R[b], state.HH[b], state.H[b]
    y, theta, y_dot, theta_dot, sin_theta, cos_theta = meas
    e0 = ref[row, 0, 0] - y  # χ̄ = χ_d − χ
    e1 = ref[row, 0, 1] - theta
    de0 = ref[row, 1, 0] - y_dot  # χ̄̇
    de1 = ref[row, 1, 1] - theta_dot
    r0 = de0 + g[G_LAM] * e0
    r1 = de1 + g[G_LAM + 1] * e1
    # z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d], the proposed controller's network input
    z[0], z[1], z[2], z[3] = e0, e1, de0, de1
    for j in range(3):
        z[4 + 2 * j] = ref[row, j, 0]
        z[5 + 2 * j] = ref[row, j, 1]
    features_run(z, state.MID, state.SCALE, state.CENTERS, state.INV_S2, xi)
    output_run(H, xi, hh)
    u0 = hh[0] + g[G_KV] * r0 + g[G_KS] * min(max(r0 * g[G_INV_PHI], -1.0), 1.0)
    u1 = hh[1] + g[G_KV + 1] * r1 + g[G_KS + 1] * min(max(r1 * g[G_INV_PHI + 1], -1.0), 1.0)
    diag[0], diag[1], diag[2], diag[3] = r0, r1, hh[0], hh[1]
    # dĤ/dt = λ_H (ξ rᵀ − σ Ĥ) after u: Ĥ(t_n) acted at this sample, Ĥ(t_{n+1}) acts at the next
    r[0], r[1] = r0, r1
    update_run(H, xi, r, g[G_RATE], state.h, g[G_LEAK])
    s = 0.0
    for i in range(H.shape[0]):
        s += H[i, 0] * H[i, 0] + H[i, 1] * H[i, 1]
    diag[4] = math.sqrt(s)
    return u0, u1


class AdaptiveNNSMC(CompiledController):
    """Adaptive RBF-network sliding mode control with an integer-order surface (module docstring).

    Parameters
    ----------
    h : float
        Control period in s.
    network : fosmc.rbf.RBFNetwork
        The network over z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d] (D = 10 inputs).
    lam, kv : pair or (B, 2) array
        λ > 0 of r = χ̄̇ + λχ̄ and K_v > 0.
    ks : pair or (B, 2) array
        K_s ≥ 0 of the robust term.
    boundary : pair or (B, 2) array
        φ > 0 of sat(r/φ).
    learning_rate, leakage : float or (B,) array
        λ_H > 0 and σ ≥ 0 of the update law.
    """

    name = "adaptive_nn_smc"
    diagnostics = ("r", "h_hat", "weight_norm")
    step_kernel = adaptive_nn_smc_step
    diagnostic_columns = {"r": (0, 2), "h_hat": (2, 4), "weight_norm": 4}

    def __init__(self, h: float, network, *, lam=(5.0, 5.0), kv=(50.0, 20.0), ks=(1.0, 1.0), boundary=(0.05, 0.05),
                 learning_rate=1.0, leakage=0.0) -> None:
        super().__init__(h)
        if network.n_inputs != 10:
            raise ValueError(f"`network` must take the 10 inputs z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d], got {network.n_inputs}")
        self.network = network
        self.lam, self.kv = stack_pairs(lam, "lam"), stack_pairs(kv, "kv")
        self.ks, self.boundary = stack_pairs(ks, "ks"), stack_pairs(boundary, "boundary")
        require_positive(lam=self.lam, kv=self.kv, boundary=self.boundary)
        if np.any(self.ks < 0):
            raise ValueError(f"`ks` must be >= 0, got {self.ks.tolist()}")
        self.learning_rate = np.asarray(learning_rate, dtype=float).reshape(-1)
        self.leakage = np.asarray(leakage, dtype=float).reshape(-1)
        if np.any(~np.isfinite(self.learning_rate)) or np.any(self.learning_rate <= 0):
            raise ValueError(f"`learning_rate` must be > 0, got {self.learning_rate.tolist()}")
        if np.any(~np.isfinite(self.leakage)) or np.any(self.leakage < 0):
            raise ValueError(f"`leakage` must be >= 0, got {self.leakage.tolist()}")

    def kernel_gains(self, batch: int) -> np.ndarray:
        """The per-run gain rows (B, N_G) of :func:`adaptive_nn_smc_step`."""
        return gain_rows(batch, N_G, {G_LAM: self.lam, G_KV: self.kv, G_KS: self.ks, G_INV_PHI: 1.0 / self.boundary},
                         {G_RATE: self.learning_rate, G_LEAK: self.leakage})

    def kernel_state(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> AdaptiveNNSMCKernel:
        net = self.network
        lower, upper = np.asarray(net.lower, dtype=float), np.asarray(net.upper, dtype=float)
        n_nodes, d = net.n_nodes, net.n_inputs
        widths = np.asarray(net.widths, dtype=float)
        return AdaptiveNNSMCKernel(
            self.kernel_gains(batch), np.zeros((batch, n_nodes, 2)), 0.5 * (lower + upper), 2.0 / (upper - lower),
            np.ascontiguousarray(net.centers, dtype=float), 1.0 / widths**2, np.zeros((batch, d)),
            np.zeros((batch, n_nodes)), np.zeros((batch, 2)), np.zeros((batch, 2)), self.h)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "lam": self.lam.tolist(), "kv": self.kv.tolist(), "ks": self.ks.tolist(),
                "boundary": self.boundary.tolist(), "learning_rate": self.learning_rate.tolist(),
                "leakage": self.leakage.tolist(), "network": repr(self.network)}


def build(problem) -> AdaptiveNNSMC:
    """The registry builder: gains per run from ``[adaptive_nn_smc]``, the network from its ``network`` table."""
    runs = problem.scenarios
    settings = runs[0].adaptive_nn_smc.network
    if settings.layout == "random":
        same_in_batch(runs, "seed")  # random centres are seeded by the run's seed: one set per batch
    return AdaptiveNNSMC(
        problem.h, network_for(problem, settings), lam=per_run(runs, "adaptive_nn_smc.lam"),
        kv=per_run(runs, "adaptive_nn_smc.kv"), ks=per_run(runs, "adaptive_nn_smc.ks"),
        boundary=per_run(runs, "adaptive_nn_smc.boundary"),
        learning_rate=per_run(runs, "adaptive_nn_smc.network.learning_rate"),
        leakage=per_run(runs, "adaptive_nn_smc.network.leakage"))
