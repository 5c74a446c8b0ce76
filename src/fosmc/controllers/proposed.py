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

from typing import Any

import numpy as np

from fosmc.controllers.base import Controller, ControllerState, Measurement, stack_pairs, switching_function
from fosmc.fractional import StreamingDerivative
from fosmc.kernels import controllers as _kc
from fosmc.kernels import loop as _kl
from fosmc.rbf import RBFNetwork
from fosmc.trajectories import ReferenceSample

__all__ = ["FOSMC", "FOSMCState"]


class FOSMCState(ControllerState):
    """State of :class:`FOSMC`: fractional-derivative memory, network weights, last signals.

    ``derivative`` is a :class:`~fosmc.fractional.StreamingDerivative` over the (B, 2) error
    whose buffers the compiled step updates in place; ``weights`` is Ĥ (B, N, 2) or None.
    ``kernel_args`` holds the arrays the compiled step reads (gains, tables, network)."""

    def __init__(self, derivative, weights, gains, batch, kernel_args):
        self.derivative = derivative  # StreamingDerivative of χ̄, or None (integer surface)
        self.weights = weights  # Ĥ, (B, N, 2), or None (no network)
        self.gains = gains  # the packed per-run gain rows (B, N_FOSMC) of the kernels
        self.kernel_args = kernel_args
        # the last diagnostics row per run: r, D^{α+1}χ̄, Ĥᵀξ, ‖Ĥ‖_F (see the properties)
        self._diag = np.zeros((batch, _kc.N_DIAG_FOSMC))
        self._step_args = None  # packed arguments of the compiled Python step, built on first use

    @property
    def r(self) -> np.ndarray:
        """Sliding variable r (3.1) of the last step, (B, 2)."""
        return self._diag[:, _kc.D_R:_kc.D_R + 2]

    @property
    def frac(self) -> np.ndarray:
        """D^{α+1} χ̄ of the last step, (B, 2)."""
        return self._diag[:, _kc.D_FRAC:_kc.D_FRAC + 2]

    @property
    def h_hat(self) -> np.ndarray:
        """The network term Ĥᵀξ of the last step, (B, 2)."""
        return self._diag[:, _kc.D_HHAT:_kc.D_HHAT + 2]

    @property
    def weight_norm(self) -> np.ndarray:
        """Frobenius norm of Ĥ per run after the last update, (B,)."""
        return self._diag[:, _kc.D_WNORM]

    def copy(self):
        new = super().copy()
        new.kernel_args = _rebind(new)
        new._step_args = None
        return new


def _fractional_arrays(derivative, batch):
    """The fractional method's kernel code and buffers (views into the StreamingDerivative)."""
    dummy2, dummy1 = np.zeros((1, 1)), np.zeros(1)
    if derivative is None:
        return (_kc.FRAC_NONE, np.zeros((batch, 2, 1)), 0, 0, dummy1, dummy2, dummy2, dummy1,
                np.zeros((batch, 2)), np.zeros((batch, 2)), 0)
    d = derivative
    f0 = (np.zeros((batch, 2)) if d._x0 is None else d._x0.reshape(batch, 2))
    hr = d._hr.reshape(batch, 2)
    if d.method == "fast":
        return (_kc.FRAC_FAST, d._Z.reshape(batch, 2, -1), d.p, d.window, dummy1, d._T, d._E, d._muK, f0, hr, d._mode)
    if d.method == "short":
        return (_kc.FRAC_SHORT, d._ring.reshape(batch, 2, -1), 0, 0, d._w, dummy2, dummy2, dummy1, f0, hr, d._mode)
    return (_kc.FRAC_FULL, d._hist.reshape(batch, 2, -1), 0, 0, d._w, dummy2, dummy2, dummy1, f0, hr, d._mode)


def _rebind(state):
    """Kernel arguments pointing at this state's own buffers (after a copy or a growth)."""
    old = state.kernel_args
    batch = state.r.shape[0]
    frac = _fractional_arrays(state.derivative, batch)
    weights = state.weights if state.weights is not None else old[-2]
    return (old[0], old[1]) + frac + old[13:18] + (weights, old[-1])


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
        if delta not in (True, False, "matched"):
            raise ValueError(f"`delta` must be True, False or 'matched', got {delta!r}")
        self.delta = delta

    # ------------------------------------------------------------------ kernels
    def kernel_gains(self, batch: int) -> np.ndarray:
        """The per-run gain rows (B, N_FOSMC) of :func:`fosmc.kernels.controllers.fosmc_step`.

        With Δ, the r/(2π²) part of Δ joins P₁: (P₁ + 1/(2π²)) r + P₂ sign(r) + Q χ̄ is (3.10).
        ``delta=False`` (the paper's Δ = 0) drops both; ``delta="matched"`` keeps
        (P₁ + 1/(2π²)) r and drops only Qχ̄ (Q = 0 in the row)."""
        full = lambda gain: np.broadcast_to(gain, (batch, 2))  # noqa: E731
        g = np.zeros((batch, _kc.N_FOSMC))
        g[:, _kc.F_A:_kc.F_A + 2] = full(self.A)
        g[:, _kc.F_P1:_kc.F_P1 + 2] = full(self.P1 + self._inv_2pi2) if self.delta in (True, "matched") else full(self.P1)
        g[:, _kc.F_P2:_kc.F_P2 + 2] = full(self.P2)
        g[:, _kc.F_Q:_kc.F_Q + 2] = full(self.Q) if self.delta is True else 0.0
        g[:, _kc.F_INV_PHI:_kc.F_INV_PHI + 2] = full(1.0 / self.boundary)
        g[:, _kc.F_RATE] = np.broadcast_to(self.learning_rate, (batch,))
        g[:, _kc.F_LEAK] = np.broadcast_to(self.leakage, (batch,))
        return g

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
        net = self.network
        weights = None if net is None else net.init_weights(batch, 2)
        gains = self.kernel_gains(batch)
        if net is None:
            net_args = (False, np.zeros(10), np.zeros(10), np.zeros((1, 10)), np.zeros(1))
            w_arg = np.zeros((batch, 1, 2))
        else:
            net_args = (True, np.array(net._mid), np.array(net._scale), np.array(net.centers), np.array(net._inv_w2))
            w_arg = weights
        args = (gains, _kc.SWITCH[self.switching]) + _fractional_arrays(derivative, batch) + net_args + (w_arg, self.h)
        return FOSMCState(derivative, weights, gains, batch, args)

    @staticmethod
    def _pack(state: FOSMCState):
        """The packed arguments of :func:`fosmc.kernels.controllers.fosmc_step_batch`, cached in the state."""
        (G, kind, method, BUF, p, L, w, T, E, muK, F0, HR, mode, use_net, mid, scale, centers, inv_s2, W,
         h) = state.kernel_args
        const, lay = _kc.pack_constants(kind, method, p, L, mode, use_net, w, T, E, muK, mid, scale, centers, inv_s2)
        f0hr = np.ascontiguousarray(np.stack([F0, HR], axis=1))
        state._step_args = (state.kernel_args, (G, BUF, W, f0hr, const, lay, h))
        return state._step_args

    def step(
        self, t: float, measurement: Measurement, reference: ReferenceSample, state: FOSMCState
    ) -> tuple[np.ndarray, FOSMCState]:
        """One sample of (3.1), (3.10), (4.1) for every run: a thin wrapper over the compiled
        :func:`fosmc.kernels.controllers.fosmc_step_batch`."""
        B = measurement.chi.shape[0]
        d = state.derivative
        if d is None:
            n = m = 0
        else:
            n, m = d.n, d._m
            if n >= d.memory and d.method == "full":
                d._grow(n + 1)
                state.kernel_args = _rebind(state)
        args = state._step_args
        if args is None or args[0] is not state.kernel_args:
            args = self._pack(state)
        u = np.empty((B, 2))
        diag = np.empty((B, _kc.N_DIAG_FOSMC))
        m = _kc.fosmc_step_batch(measurement.chi, measurement.chi_dot, reference.chi, reference.chi_dot,
                                 reference.chi_ddot, n, m, u, diag, *args[1])
        if d is not None:
            d.n = n + 1
            d._m = m
        state._diag = diag
        return u, state

    #: Where each diagnostic sits in the kernels' diagnostics row.
    diagnostic_columns = {"r": (0, 2), "frac": (2, 4), "h_hat": (4, 6), "weight_norm": 6}

    def run_block(self, state: FOSMCState, n0: int, nb: int, common: tuple, recording: tuple, threads: int = 1) -> None:
        """Samples n0 … n0 + nb − 1 of the closed loop, compiled (:func:`fosmc.kernels.loop.run`
        with this controller's arguments; ``common`` and ``recording`` come from :mod:`fosmc.simulate`)."""
        d = state.derivative
        if d is not None and d.method == "full" and n0 + nb > d._cap:
            d._grow(n0 + nb)
            state.kernel_args = _rebind(state)
        G, kind, method, BUF, *rest = state.kernel_args
        m0 = d._m if d is not None and d.method == "fast" else 0
        own = (_kl.CTRL_FOSMC, G, kind, method, BUF, m0, *rest) + _kl.NTSMC_PLACEHOLDERS
        _kl.run(common, own, recording, threads)
        if d is not None:
            d.n = n0 + nb
            if d.method == "fast":
                d._m = (m0 + nb) % d.block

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
