"""fosmc's extension of the paper to full pose: the H∞-based adaptive FO-SMC on the velocity layer.

The paper (Kumar & Chaudhary 2025) slides on the chart χ = [y, Θ], which is singular where
the robot drives along x. Here the kinematic layer is Kanayama's velocity law ν_c = [v_c, ω_c]
(:mod:`fosmc.kernels.kinematic`), valid at every heading, and the paper's controller moves,
piece by piece, to the dynamic layer, where the robot's ν = [v, ω] must follow ν_c. The
derivation is in docs/pose.md ("pose_fosmc"); in short, with the velocity error
e_ν = ν_c − ν and its integral ζ = ∫₀ᵗ e_ν, the nominal dynamics M̄ ν̇ = u − f − d (M̄ =
diag(m, I)) read M̄ ζ̈ = h_ν(t) − u with h_ν = M̄ ν̇_c + f + d: the paper's error dynamics with
χ̄ → ζ (and V̄ = 0). So, term by term as in (3.1), (3.10), (4.1):

    r = D^{α+1} ζ + ζ̇ + A ζ = D^{α+1} ζ + e_ν + A ζ          (3.1) on ζ; = D^α e_ν + e_ν + A∫e_ν
    u = [F, M] = Ĥᵀ ξ(z) + P₁ r + P₂ sign(r) + Δ,   Δ = Q ζ + r / (2π²)          (3.10)
    dĤ/dt = Λ_H ξ rᵀ                                                                 (4.1)

with the network input z = [ζ, e_ν, ν_d, ν̇_d] ∈ ℝ⁸ (the velocity layer's χ̄, χ̄̇ and the
path's velocities and accelerations, which h_ν depends on), each normalised by an expected
range. No robot model: like the paper's law, the network learns h_ν. On the control grid
ζ_n = ζ_{n−1} + h e_n (backward rectangle), and D^{α+1} is the project's Grünwald–Letnikov
kernel on ζ (:mod:`fosmc.kernels.fractional`, full, short or fast memory, raw or Caputo): the
GL sum of order α + 1 of these ζ_n equals the GL sum of order α of e_n exactly (the weights
of order α + 1 are those of order α convolved with [1, −1]), the discrete form of
D^{α+1}∫e = D^α e. The Caputo form subtracts ζ₀ + t e_ν(0).

Ablations (same gains and gain table ``[pose_fosmc]``, one piece removed), as the chart's:
``delta=False`` is Δ = 0 (``pose_fosmc_delta0``); ``delta="matched"`` drops only Qζ and keeps
(P₁ + 1/(2π²)) r (``pose_fosmc_delta0_matched``); ``fractional=False`` drops D^{α+1}ζ, the
integer-order surface r = e_ν + Aζ (``pose_fosmc_integer``); ``network=None`` fixes Ĥ ≡ 0
(``pose_fosmc_no_nn``). Each is a setting of the same compiled step: Δ's parts are columns of
the gain row (zeroed), the fractional term's memory method FRAC_NONE in the kernel state.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (3.1), (3.6)–(3.7), (3.10), (4.1).
.. [2] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389.
.. [3] R. Fierro, F. L. Lewis, J. Robotic Systems 14(3):149–163, 1997 (the velocity layer).
.. [4] I. Podlubny, Fractional Differential Equations, Academic Press 1999, §2.2.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fosmc.controllers.base import stack_pairs, switching_function
from fosmc.controllers.pose import PoseController, per_run_column
from fosmc.fractional import StreamingDerivative, grow_history
from fosmc.kernels._jit import njit
from fosmc.kernels.controllers import FRAC_FAST, FRAC_FULL, FRAC_NONE, FRAC_SHORT, SWITCH, switch
from fosmc.kernels.fractional import fast_push, full_push, short_push
from fosmc.kernels.kinematic import kanayama, pose_error
from fosmc.kernels.pose import R_V, R_VDOT, R_W, R_WDOT
from fosmc.kernels.rbf import features_run, output_run, update_run
from fosmc.rbf import RBFNetwork

__all__ = ["PoseFOSMC", "PoseFOSMCState", "pose_fosmc_begin", "pose_fosmc_step", "N_INPUTS", "INPUT_NAMES"]

#: Inputs of the network: z = [ζ, e_ν, ν_d, ν̇_d].
N_INPUTS = 8
#: Their names, in order.
INPUT_NAMES = ("zeta_v", "zeta_omega", "e_v", "e_omega", "v_d", "omega_d", "v_dot_d", "omega_dot_d")

# Columns of the gain row: K_x, K_y, K_θ (kernels.kinematic), A, P₁ (+ 1/(2π²)), P₂, Q, 1/φ, λ, σ.
_A, _P1, _P2, _Q, _PHI, _RATE, _LEAK = 3, 5, 7, 9, 11, 13, 14
_N_GAINS = 15
#: The kernels' code of each derivative method.
_METHODS = {"full": FRAC_FULL, "short": FRAC_SHORT, "fast": FRAC_FAST}


class PoseFOSMCState(NamedTuple):
    """The compiled step's state: ζ, the fractional memory and the network weights (the scratch is
    made per run and block by :func:`pose_fosmc_begin`)."""

    G: np.ndarray  #: (B, 15) gain rows
    ZETA: np.ndarray  #: (B, 2) ζ = ∫ e_ν
    method: int  #: FRAC_FULL, FRAC_SHORT, FRAC_FAST (kernels.controllers)
    BUF: np.ndarray  #: (B, 2, ·) the memory of ζ (kernels.fractional)
    p: int  #: exponentials (fast)
    L: int  #: exact lags (fast)
    K: int  #: block length (fast): the phase of sample n is n mod K
    w: np.ndarray  #: GL weights × h^{−γ} (full, short)
    T: np.ndarray  #: fast tables (fosmc.fractional.GLKernelState)
    E: np.ndarray
    muK: np.ndarray
    F0: np.ndarray  #: (B, 2) ζ₀ for the Caputo form
    HR: np.ndarray  #: (B, 2) h ζ̇(0) = h e_ν(0) for the Caputo form
    mode: int  #: 0 raw GL, 2 Caputo (kernels.fractional.shift)
    kind: int  #: switching function (kernels.controllers.SWITCH)
    use_net: bool
    mid: np.ndarray  #: (8,) centre of the input ranges
    scale: np.ndarray  #: (8,) 2 / (upper − lower)
    centers: np.ndarray  #: (N, 8) normalised centres
    inv_s2: np.ndarray  #: (N,) 1/σ_i²
    W: np.ndarray  #: (B, N, 2) Ĥ
    h: float


@njit(inline="always")
def pose_fosmc_begin(state, b):
    """Run b's rows and its scratch (z, ξ and D^{α+1}ζ, r, Ĥᵀξ), once per block: nothing is looked
    up or allocated per sample."""
    memory = (state.method, state.BUF[b], state.p, state.L, state.K, state.w, state.T, state.E, state.muK, state.F0[b],
              state.HR[b], state.mode)
    net = (state.use_net, state.mid, state.scale, state.centers, state.inv_s2, state.W[b])
    scratch = (np.empty(N_INPUTS), np.empty(state.centers.shape[0]), np.empty(6))
    return state.G[b], state.ZETA[b], state.kind, memory, net, scratch, state.h


@njit(inline="always")
def pose_fosmc_step(run, b, n, meas, ref, row, diag):
    """Kanayama's ν_c and the FO-SMC of the velocity error for run b at sample n: returns (F, M)."""
    g, zeta, kind, memory, net, scratch, h = run
    method, buf, p, L, K, w, T, E, muK, f0, hr, mode = memory
    use_net, mid, scale, centers, inv_s2, H = net
    z, xi, scr = scratch
    e_x, e_y, sin_e, cos_e, _ = pose_error(meas, ref, row)
    v_c, w_c = kanayama(e_x, e_y, sin_e, cos_e, ref[row, R_V], ref[row, R_W], g)
    e0, e1 = v_c - meas[3], w_c - meas[4]  # e_ν = ν_c − ν
    z0 = zeta[0] + h * e0  # ζ_n = ζ_{n−1} + h e_n
    z1 = zeta[1] + h * e1
    zeta[0], zeta[1] = z0, z1
    z[0], z[1] = z0, z1
    frac = scr[0:2]
    # D^{α+1} ζ, Grünwald–Letnikov on the control grid, from ζ = z[0:2] (the pushes read 2 channels)
    if method == FRAC_FULL:
        full_push(buf, n, z, f0, hr, mode, w, frac)
    elif method == FRAC_SHORT:
        short_push(buf, n, z, f0, hr, mode, w, frac)
    elif method == FRAC_FAST:
        fast_push(buf, n, n % K, p, L, T, E, muK, z, f0, hr, mode, frac)
    else:  # FRAC_NONE: the integer-order surface r = e_ν + Aζ (pose_fosmc_integer)
        frac[0], frac[1] = 0.0, 0.0
    r0 = frac[0] + e0 + g[_A] * z0  # r = D^{α+1}ζ + ζ̇ + Aζ  (3.1)
    r1 = frac[1] + e1 + g[_A + 1] * z1
    # (3.10): u = Ĥᵀξ + P₁ r + P₂ sign(r) + Δ, Δ = Qζ + r/(2π²) (the r/(2π²) part is in g[_P1])
    u0 = g[_P1] * r0
    u0 += g[_P2] * switch(kind, r0, g[_PHI])
    u0 += g[_Q] * z0
    u1 = g[_P1 + 1] * r1
    u1 += g[_P2 + 1] * switch(kind, r1, g[_PHI + 1])
    u1 += g[_Q + 1] * z1
    hh0, hh1, wnorm = 0.0, 0.0, 0.0
    if use_net:
        z[2], z[3] = e0, e1
        z[4], z[5], z[6], z[7] = ref[row, R_V], ref[row, R_W], ref[row, R_VDOT], ref[row, R_WDOT]
        hh = scr[4:6]
        features_run(z, mid, scale, centers, inv_s2, xi)  # ξ(z) (3.7)
        output_run(H, xi, hh)  # Ĥᵀξ (3.6)
        hh0, hh1 = hh[0], hh[1]
        u0 += hh0
        u1 += hh1
        r = scr[2:4]
        r[0], r[1] = r0, r1
        update_run(H, xi, r, g[_RATE], h, g[_LEAK])  # (4.1) after u: Ĥ(t_n) acted at this sample
        s = 0.0
        for i in range(H.shape[0]):
            s += H[i, 0] * H[i, 0] + H[i, 1] * H[i, 1]
        wnorm = math.sqrt(s)
    diag[0], diag[1], diag[2], diag[3] = v_c, w_c, e0, e1
    diag[4], diag[5], diag[6], diag[7] = r0, r1, frac[0], frac[1]
    diag[8], diag[9], diag[10] = hh0, hh1, wnorm
    diag[11], diag[12] = z0, z1
    return u0, u1


class PoseFOSMC(PoseController):
    """The paper's H∞-based adaptive FO-SMC on the velocity layer of a Kanayama kinematic loop.

    Parameters
    ----------
    h : float
        Control period in s.
    K_x, K_y, K_theta : float or (B,) array
        Kanayama's gains (1/s, 1/m², 1/m).
    alpha : float
        Fractional order α ∈ (0, 1): the surface uses D^{α+1} ζ.
    A, P1, P2, Q : pair or (B, 2) array
        The diagonal gains of (3.1) and (3.10) per channel [v, ω] (A > 0 in 1/s; P₁, Q > 0; P₂ >= 0).
    attenuation : float or (B,) array
        π > 0 of Δ = Qζ + r/(2π²).
    network : RBFNetwork or None
        Over the 8 inputs [ζ, e_ν, ν_d, ν̇_d]; None fixes Ĥ ≡ 0.
    learning_rate, leakage : float or (B,) array
        λ of Λ_H = λ I (> 0) and the σ-modification (>= 0; 0 is the paper's law).
    derivative_method : {"full", "short", "fast"}
    derivative_initial : {"none", "caputo"}
    derivative_tol : float, optional
        As for the proposed controller (:class:`fosmc.fractional.StreamingDerivative`).
    switching : {"sign", "sat", "tanh"}
    boundary : float or (B,) array
        Boundary-layer width φ for "sat"/"tanh".
    fractional : bool
        Include D^{α+1}ζ in r (False: the integer-order surface r = e_ν + Aζ).
    delta : {True, False, "matched"}
        The H∞ term Δ = Qζ + r/(2π²): all of it, none (Δ = 0), or only its r/(2π²) ("matched":
        Qζ dropped, (P₁ + 1/(2π²)) r kept).
    name : str
        Registry name reported in results.
    """

    diagnostics = ("nu_c", "e_nu", "r", "frac", "h_hat", "weight_norm", "zeta")
    diagnostic_columns = {"nu_c": (0, 2), "e_nu": (2, 4), "r": (4, 6), "frac": (6, 8), "h_hat": (8, 10),
                          "weight_norm": 10, "zeta": (11, 13)}
    step_kernel = pose_fosmc_step
    begin_kernel = pose_fosmc_begin

    def __init__(self, h: float, *, K_x=2.0, K_y=4.0, K_theta=4.0, alpha: float = 0.5, A=(2.0, 2.0),
                 P1=(50.0, 20.0), P2=(0.1, 0.1), Q=(5.0, 5.0), attenuation=1.0, network: RBFNetwork | None = None,
                 learning_rate=5.0, leakage=0.0, derivative_method: str = "fast", derivative_initial: str = "none",
                 derivative_tol: float | None = None, switching: str = "sign", boundary=0.05, fractional: bool = True,
                 delta=True, name: str = "pose_fosmc") -> None:
        super().__init__(h, K_x=K_x, K_y=K_y, K_theta=K_theta)
        if delta not in (True, False, "matched"):
            raise ValueError(f"`delta` must be True, False or 'matched', got {delta!r}")
        self.name, self.fractional, self.delta = name, bool(fractional), delta
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"`alpha` must lie in (0, 1), got {alpha!r}")
        self.alpha = float(alpha)
        self.A, self.P1, self.P2, self.Q = (stack_pairs(v, n) for v, n in ((A, "A"), (P1, "P1"), (P2, "P2"), (Q, "Q")))
        for label, gain in (("A", self.A), ("P1", self.P1), ("Q", self.Q)):
            if np.any(gain <= 0):
                raise ValueError(f"`{label}` must be > 0 in both channels, got {gain.tolist()}")
        if np.any(self.P2 < 0):
            raise ValueError(f"`P2` must be >= 0, got {self.P2.tolist()}")
        self.attenuation = per_run_column(attenuation, "attenuation")
        if network is not None and network.n_inputs != N_INPUTS:
            raise ValueError(f"`network` must take the {N_INPUTS} inputs [ζ, e_ν, ν_d, ν̇_d], got {network.n_inputs}")
        self.network = network
        self.learning_rate = per_run_column(learning_rate, "learning_rate")
        self.leakage = per_run_column(leakage, "leakage", allow_zero=True)
        if self.h * np.max(self.learning_rate) * np.max(self.leakage) > 1.0:
            raise ValueError(f"`leakage` × `learning_rate` × h must be <= 1, got {np.max(self.leakage)!r} × "
                             f"{np.max(self.learning_rate)!r} × {self.h!r}")
        if derivative_method not in ("full", "short", "fast"):
            raise ValueError(f"`derivative_method` must be 'full', 'short' or 'fast', got {derivative_method!r}")
        if derivative_initial not in ("none", "caputo"):
            raise ValueError(f"`derivative_initial` must be 'none' or 'caputo', got {derivative_initial!r}")
        self.derivative_method, self.derivative_initial, self.derivative_tol = (derivative_method, derivative_initial,
                                                                                 derivative_tol)
        StreamingDerivative(self.alpha + 1.0, self.h, 2, method=derivative_method, tol=derivative_tol)  # validates tol
        self.switching = switching
        self.boundary = per_run_column(boundary, "boundary")
        switching_function(switching, self.boundary)  # validates kind and boundary

    # ------------------------------------------------------------------ kernels
    def kernel_gains(self, batch: int) -> np.ndarray:
        """The (B, 15) gain rows of :func:`pose_fosmc_step` (P₁ + 1/(2π²): the r/(2π²) of Δ joins P₁).

        ``delta=False`` (Δ = 0) drops both parts of Δ; ``delta="matched"`` keeps (P₁ + 1/(2π²)) r
        and drops only Qζ (Q = 0 in the row)."""
        full = lambda gain: np.broadcast_to(gain, (batch, 2))  # noqa: E731
        col = lambda value: np.broadcast_to(value, (batch,))  # noqa: E731
        g = np.empty((batch, _N_GAINS))
        g[:, :3] = self.kinematic_row(batch)
        g[:, _A:_A + 2] = full(self.A)
        if self.delta in (True, "matched"):
            g[:, _P1:_P1 + 2] = full(self.P1) + (1.0 / (2.0 * col(self.attenuation) ** 2))[:, None]
        else:
            g[:, _P1:_P1 + 2] = full(self.P1)
        g[:, _P2:_P2 + 2] = full(self.P2)
        g[:, _Q:_Q + 2] = full(self.Q) if self.delta is True else 0.0
        g[:, _PHI:_PHI + 2] = (1.0 / col(self.boundary))[:, None]
        g[:, _RATE], g[:, _LEAK] = col(self.learning_rate), col(self.leakage)
        return g

    def kernel_state(self, batch: int, measurement, reference) -> PoseFOSMCState:
        """The initial state for ``batch`` runs from the first measurement and reference rows.

        ζ starts at 0 and its memory empty (the buffers and tables of the project's derivative,
        :meth:`fosmc.fractional.StreamingDerivative.kernel_state`); the Caputo form subtracts
        ζ₀ + t e_ν(0), with e_ν(0) from the kinematic law at this first sample and ζ₀ = h e_ν(0).
        Without the fractional term the memory is a placeholder of the same types (FRAC_NONE)."""
        if self.fractional:
            e_nu = self.first_velocity_error(measurement, reference) if self.derivative_initial == "caputo" else None
            d = StreamingDerivative(self.alpha + 1.0, self.h, (batch, 2), method=self.derivative_method,
                                    initial=self.derivative_initial, tol=self.derivative_tol,
                                    initial_value=None if e_nu is None else self.h * e_nu,
                                    initial_rate=e_nu).kernel_state()
            memory = (_METHODS[self.derivative_method], d.buffer.reshape(batch, 2, -1), d.p, d.window, d.block,
                      d.weights, d.T, d.E, d.muK, d.f0.reshape(batch, 2), d.h_rate.reshape(batch, 2), d.mode)
        else:
            memory = (FRAC_NONE, np.zeros((batch, 2, 1)), 0, 0, 1, np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)),
                      np.zeros(1), np.zeros((batch, 2)), np.zeros((batch, 2)), 0)
        net = self.network
        if net is None:
            network = (False, np.zeros(N_INPUTS), np.zeros(N_INPUTS), np.zeros((1, N_INPUTS)), np.zeros(1),
                       np.zeros((batch, 1, 2)))
        else:  # copies: the compiled loop takes writable arrays (one signature for every controller)
            network = (True, np.array(net.mid), np.array(net.scale), np.array(net.centers), np.array(net.inv_sigma2),
                       net.init_weights(batch, 2))
        return PoseFOSMCState(self.kernel_gains(batch), np.zeros((batch, 2)), *memory, SWITCH[self.switching],
                              *network, self.h)

    def first_velocity_error(self, measurement, reference) -> np.ndarray:
        """e_ν = ν_c − ν at a sample (B, 2), the kinematic law applied to a PoseMeasurement and reference rows."""
        from fosmc.kernels.kinematic import kanayama_batch
        from fosmc.kernels.pose import N_MEAS, measurement_rows

        pose = np.ascontiguousarray(measurement.pose, dtype=np.float64)
        nu = np.ascontiguousarray(measurement.nu, dtype=np.float64)
        meas = np.empty((pose.shape[0], N_MEAS))
        measurement_rows(pose, nu, meas)
        nu_c = np.empty((pose.shape[0], 2))
        kanayama_batch(meas, np.ascontiguousarray(reference, dtype=np.float64), self.kinematic_row(pose.shape[0]), nu_c)
        return nu_c - nu

    def before_block(self, state, n0: int, nb: int) -> None:
        """Full memory: grow the history (capacity doubled) to hold samples up to n0 + nb − 1."""
        f = state.fields
        if f.method == FRAC_FULL and n0 + nb > f.BUF.shape[2]:
            batch = f.BUF.shape[0]
            history, w = grow_history(self.alpha + 1.0, self.h, f.BUF.reshape(2 * batch, -1), n0 + nb)
            state.fields = f._replace(BUF=history.reshape(batch, 2, -1), w=w)

    def state_bytes(self, samples: int, batch: int) -> int:
        """The full memory keeps every sample of ζ: samples × B × 2 floats (the other methods a fixed window)."""
        return samples * batch * 2 * 8 if self.fractional and self.derivative_method == "full" else 0

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name, **self._kinematic_describe(), "alpha": self.alpha, "A": self.A.tolist(),
            "P1": self.P1.tolist(), "P2": self.P2.tolist(), "Q": self.Q.tolist(),
            "attenuation": self.attenuation.tolist(), "learning_rate": self.learning_rate.tolist(),
            "leakage": self.leakage.tolist(), "network": None if self.network is None else self.network.to_dict(),
            "derivative": {"method": self.derivative_method, "initial": self.derivative_initial,
                           "tol": self.derivative_tol} if self.fractional else None,
            "switching": {"kind": self.switching, "boundary": self.boundary.tolist()},
            "fractional": self.fractional, "delta": self.delta,
        }
