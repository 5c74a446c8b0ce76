"""The proposed H∞-based adaptive fractional-order sliding mode controller, and its ablations.

Sliding variable (3.1) on the tracking error χ̄ = χ_d − χ::

    r = D^{α+1} χ̄ + χ̄̇ + A χ̄,            0 < α < 1, A = diag(A₁, A₂) > 0

Control (3.10) and H∞ term::

    u = Ĥᵀ ξ(z) + P₁ r + P₂ sign(r) + Δ,    Δ = Q χ̄ + r / (2π²)

with π the attenuation level, and the weight update (4.1) ``dĤ/dt = Λ_H ξ rᵀ`` integrated by
forward Euler on the control grid (the weights are a sampled-data controller state).

The paper writes ξ(t); here the network input is z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d] ∈ ℝ¹⁰, the
signals the unknown function h(t) of (3.5) depends on (Lewis, Yesildirek, Liu 1996), each
normalised by its expected range: ±``error_range`` for χ̄, ±``error_rate_range`` for χ̄̇, and
the reference's own range over the horizon for χ_d, χ̇_d, χ̈_d.

D^{α+1} is the Grünwald–Letnikov derivative of order γ = α + 1 ∈ (1, 2) on the control grid,
either raw (``initial="none"``, as the paper states; it carries χ̄(0) t^{-γ}/Γ(1-γ), a spike
at t = 0 when χ̄(0) ≠ 0) or initial-condition corrected (``initial="caputo"``).

Ablations (same gains, one piece removed): ``delta=False`` is the paper's "Δ = 0" case;
``fractional=False`` drops D^{α+1}χ̄ (an integer-order surface r = χ̄̇ + Aχ̄);
``network=None`` fixes Ĥ ≡ 0.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (3.1), (3.6)–(3.7), (3.10), (4.1).
.. [2] F. L. Lewis, A. Yesildirek, K. Liu, "Multilayer neural-net robot controller with
   guaranteed tracking performance", IEEE Trans. Neural Networks 7(2):388–399, 1996.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from fosmc.controllers.base import Controller, ControllerState, Measurement, stack_pairs, switching_function
from fosmc.fractional import StreamingDerivative
from fosmc.rbf import RBFNetwork
from fosmc.trajectories import ReferenceSample

__all__ = ["FOSMC", "FOSMCState"]


class FOSMCState(ControllerState):
    """State of :class:`FOSMC`: fractional-derivative memory, network weights, last signals."""

    def __init__(self, derivative, weights, gains, switch, batch):
        self.derivative = derivative  # StreamingDerivative of χ̄, or None (integer surface)
        self.weights = weights  # Ĥ, (B, N, 2), or None (no network)
        self.gains = gains  # the gain matrices broadcast to (B, 2), contiguous
        self.switch = switch  # the switching function, its boundary broadcast to (B, 2)
        self.r = np.zeros((batch, 2))  # sliding variable (3.1)
        self.frac = np.zeros((batch, 2))  # D^{α+1} χ̄
        self.h_hat = np.zeros((batch, 2))  # Ĥᵀ ξ

    @property
    def weight_norm(self) -> np.ndarray:
        """Frobenius norm of Ĥ per run, (B,)."""
        if self.weights is None:
            return np.zeros(self.r.shape[0])
        return np.sqrt(np.einsum("bnk,bnk->b", self.weights, self.weights))


class FOSMC(Controller):
    """H∞-based adaptive fractional-order sliding mode controller (3.1), (3.10), (4.1).

    Parameters
    ----------
    h : float
        Control period in s.
    alpha : float
        Fractional order α ∈ (0, 1); the surface uses D^{α+1}.
    A, P1, P2, Q : pair or (B, 2) array
        Diagonal gain matrices of (3.1) and (3.10), per channel [y, Θ] (per run if (B, 2)).
    attenuation : float or (B,) array
        Attenuation level π > 0 of the H∞ term Δ = Qχ̄ + r/(2π²).
    network : RBFNetwork or None
        The RBF network over z (10 inputs); None fixes Ĥ ≡ 0.
    learning_rate : float or (B,) array
        Λ_H = λ I of (4.1).
    leakage : float or (B,) array
        σ-modification of (4.1); 0 is the paper's law.
    derivative_method : {"full", "short", "fast"}
        How D^{α+1}χ̄ is evaluated (see :class:`fosmc.fractional.StreamingDerivative`).
    derivative_initial : {"none", "caputo"}
        Raw GL (the paper) or the initial-condition-corrected (Caputo) form.
    derivative_tol : float, optional
        Error bound of the "short"/"fast" methods.
    switching : {"sign", "sat", "tanh"}
        Switching function of the P₂ term; "sign" as in the paper.
    boundary : float or (B,) array
        Boundary-layer width φ for "sat"/"tanh".
    fractional : bool
        Include D^{α+1}χ̄ in r (False: integer-order surface).
    delta : bool
        Include the H∞ term Δ (False: the paper's "Δ = 0" ablation).
    name : str
        Registry name reported in results.

    Notes
    -----
    The constructor's defaults are the untuned starting gains of the tuning procedure
    (:data:`fosmc.experiments.tuning.START`); the scenario schema's defaults are the gains
    tuned for the ``paper`` scenario, which is what :func:`fosmc.controllers.build_controller`
    uses.
    """

    diagnostics = ("r", "frac", "h_hat", "weight_norm")

    def __init__(
        self,
        h: float,
        *,
        alpha: float = 0.5,
        A=(2.0, 2.0),
        P1=(20.0, 10.0),
        P2=(1.0, 1.0),
        Q=(10.0, 10.0),
        attenuation=0.5,
        network: RBFNetwork | None = None,
        learning_rate=5.0,
        leakage=0.0,
        derivative_method: str = "fast",
        derivative_initial: str = "none",
        derivative_tol: float | None = None,
        switching: str = "sign",
        boundary=0.05,
        fractional: bool = True,
        delta: bool = True,
        name: str = "proposed",
    ) -> None:
        super().__init__(h)
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"`alpha` must lie in (0, 1), got {alpha!r}")
        self.name = name
        self.alpha = float(alpha)
        self.A = stack_pairs(A, "A")
        self.P1 = stack_pairs(P1, "P1")
        self.P2 = stack_pairs(P2, "P2")
        self.Q = stack_pairs(Q, "Q")
        for label, gain in (("A", self.A), ("P1", self.P1), ("Q", self.Q)):
            if np.any(gain <= 0):
                raise ValueError(f"`{label}` must be > 0 in both channels, got {gain.tolist()}")
        if np.any(self.P2 < 0):
            raise ValueError(f"`P2` must be >= 0, got {self.P2.tolist()}")
        pi = np.asarray(attenuation, dtype=float).reshape(-1, 1)
        if np.any(pi <= 0):
            raise ValueError(f"`attenuation` must be > 0, got {attenuation!r}")
        self.attenuation = pi
        self._inv_2pi2 = 1.0 / (2.0 * pi**2)  # (B or 1, 1)
        self.network = network
        if network is not None and network.n_inputs != 10:
            raise ValueError(f"`network` must take the 10 inputs [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d], got {network.n_inputs}")
        self.learning_rate = np.asarray(learning_rate, dtype=float)
        self.leakage = np.asarray(leakage, dtype=float)
        # Scalars stay Python floats on the hot path; per-run values stay (B,) arrays.
        self._rate = float(self.learning_rate) if self.learning_rate.ndim == 0 else self.learning_rate
        self._leakage = float(self.leakage) if self.leakage.ndim == 0 else self.leakage
        if isinstance(self._leakage, np.ndarray) and not isinstance(self._rate, np.ndarray):
            self._rate = np.full(self._leakage.shape, self._rate)  # per-run leakage needs per-run rates
        if self.h * np.max(self.learning_rate) * np.max(self.leakage) > 1.0:
            # The Euler step of the σ-modification multiplies Ĥ by 1 − hλσ: it must not go negative.
            raise ValueError(f"`leakage` × `learning_rate` × h must be <= 1, got {np.max(self.leakage)!r} × "
                             f"{np.max(self.learning_rate)!r} × {self.h!r}")
        if np.any(self.learning_rate <= 0):
            raise ValueError(f"`learning_rate` must be > 0, got {learning_rate!r}")
        if np.any(self.leakage < 0):
            raise ValueError(f"`leakage` must be >= 0, got {leakage!r}")
        self.derivative_method = derivative_method
        self.derivative_initial = derivative_initial
        self.derivative_tol = derivative_tol
        self.switching = switching
        self.boundary = np.asarray(boundary, dtype=float).reshape(-1, 1)
        switching_function(switching, self.boundary)  # validates kind and boundary
        self.fractional = bool(fractional)
        # [science stand-in for issue 11.1 until speed's controllers land; speed's version wins]
        # delta="matched": keep the r/(2π²) part of Δ inside P₁, drop only Qχ̄ (gain-matched ablation).
        if delta not in (True, False, "matched"):
            raise ValueError(f"`delta` must be True, False or 'matched', got {delta!r}")
        self.delta = delta if delta == "matched" else bool(delta)

    # ------------------------------------------------------------------ contract
    def init(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> FOSMCState:
        derivative = None
        if self.fractional:
            e0 = np.broadcast_to(reference.chi - measurement.chi, (batch, 2))
            e0_dot = np.broadcast_to(reference.chi_dot - measurement.chi_dot, (batch, 2))
            caputo = self.derivative_initial == "caputo"
            # The Caputo form subtracts χ̄(0) + t χ̄̇(0): both are known at the first sample.
            derivative = StreamingDerivative(
                self.alpha + 1.0,
                self.h,
                (batch, 2),
                method=self.derivative_method,
                initial=self.derivative_initial,
                tol=self.derivative_tol,
                initial_value=np.array(e0) if caputo else None,
                initial_rate=np.array(e0_dot) if caputo else None,
            )
        weights = None if self.network is None else self.network.init_weights(batch, 2)
        full = lambda gain: np.ascontiguousarray(np.broadcast_to(gain, (batch, 2)))  # noqa: E731
        # With Δ, the r/(2π²) part of Δ joins P₁: (P₁ + 1/(2π²)) r + P₂ sign(r) + Q χ̄ is (3.10).
        gains = SimpleNamespace(
            A=full(self.A),
            P1=full(self.P1 + self._inv_2pi2) if self.delta in (True, "matched") else full(self.P1),
            P2=full(self.P2),
            Q=full(self.Q),
        )
        switch = switching_function(self.switching, full(self.boundary))
        return FOSMCState(derivative, weights, gains, switch, batch)

    def step(
        self, t: float, measurement: Measurement, reference: ReferenceSample, state: FOSMCState
    ) -> tuple[np.ndarray, FOSMCState]:
        k = state.gains
        reference = reference.batched(measurement.chi.shape[0])
        e = reference.chi - measurement.chi  # χ̄
        e_dot = reference.chi_dot - measurement.chi_dot  # χ̄̇
        r = k.A * e
        r += e_dot
        if state.derivative is not None:
            state.frac = state.derivative.update(e)  # D^{α+1} χ̄, Grünwald–Letnikov
            r += state.frac  # (3.1)
        u = k.P1 * r  # P₁ r (+ r/(2π²) of Δ)
        u += k.P2 * state.switch(r)
        if self.delta is True:  # not in the "matched" ablation
            u += k.Q * e  # Qχ̄ of Δ
        if state.weights is not None:
            z = np.concatenate([e, e_dot, reference.chi, reference.chi_dot, reference.chi_ddot], axis=1)
            xi = self.network.features(z)  # (3.7)
            state.h_hat = self.network.output(state.weights, xi)
            u += state.h_hat  # Ĥᵀξ of (3.10)
            # (4.1) after u: Ĥ(t_n) acted at this sample, Ĥ(t_{n+1}) acts at the next.
            self.network.update(state.weights, xi, r, self._rate, self.h, self._leakage, check=False)
        state.r = r
        return u, state

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "alpha": self.alpha,
            "A": self.A.tolist(),
            "P1": self.P1.tolist(),
            "P2": self.P2.tolist(),
            "Q": self.Q.tolist(),
            "attenuation": self.attenuation.ravel().tolist(),
            "learning_rate": np.ravel(self.learning_rate).tolist(),
            "leakage": np.ravel(self.leakage).tolist(),
            "network": None if self.network is None else self.network.to_dict(),
            "derivative": {
                "method": self.derivative_method,
                "initial": self.derivative_initial,
                "tol": self.derivative_tol,
            }
            if self.fractional
            else None,
            "switching": {"kind": self.switching, "boundary": self.boundary.ravel().tolist()},
            "fractional": self.fractional,
            "delta": self.delta,
        }
