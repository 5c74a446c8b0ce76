"""The gain sections of the shipped controllers: ``[controller]``, ``[ntsmc]`` and the rivals'.

The rivals of ``fosmc tournament`` (issue 19) each have their own table: ``[smc]``,
``[super_twisting]``, ``[ctc_pd]``, ``[ctc_pid]``, ``[lqr]``, ``[nmpc]``, ``[adaptive_nn_smc]``;
their defaults are untuned starting points (``fosmc tournament`` writes tuned tables).

Each is a pydantic model declared with its controller's registry entry
(``ControllerSpec(section=..., gains=...)`` in :mod:`fosmc.controllers`), exactly as a plug-in
declares its own: the scenario schema (:mod:`fosmc.config`) knows neither. This module
imports only the schema's number types, so validating a scenario does not load the
compiled kernels. Fields marked :data:`~fosmc.config.STRUCTURAL` fix the structure of a
batch (every run of a batch must agree on them); the others may differ run by run.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from fosmc.config import (STRUCTURAL, Fraction, Integer, NonNegative, NonNegativePair, Number, Positive, PositivePair,
                          rule, Settings, physical)

#: Why a gain is bounded at all: the loop runs at 1 kHz with |τ| of a few N·m; far outside, a gain is a typo.
_GAIN_WHY = "a gain that far from the tuned ones (fosmc.experiments.tuning) is a typo more often than a choice"

__all__ = ["AdaptiveNNSMCSettings", "CTCPDSettings", "CTCPIDSettings", "DerivativeSettings", "LQRSettings",
           "NMPCSettings", "NetworkSettings", "NTSMCSettings", "ProposedSettings", "SMCSettings",
           "SuperTwistingSettings", "SwitchingSettings"]


class DerivativeSettings(Settings):
    """How D^{α+1} χ̄ is computed (Grünwald–Letnikov on the control grid)."""

    method: Literal["full", "short", "fast"] = "fast"
    initial: Literal["none", "caputo"] = Field(
        "none", description="'none' = raw GL as the paper states; 'caputo' = initial-condition corrected"
    )
    tol: Annotated[Number, rule(lambda v: 1e-12 <= v < 1, "must lie in [1e-12, 1)")] | None = Field(
        None, description="error bound for 'short'/'fast' (units of h^-γ max|f|)"
    )


class NetworkSettings(Settings):
    """The RBF network (3.6)–(3.7) and its update law (4.1)."""

    nodes: Annotated[Integer, Field(ge=1, le=4096)] = Field(9, json_schema_extra=STRUCTURAL)
    layout: Literal["diagonal", "random", "grid"] = Field("diagonal", json_schema_extra=STRUCTURAL)
    width: Positive | None = physical(None, "Gaussian width in normalised input units; default from spacing",
                                      plausible=(1e-3, 1e3), why="the inputs are normalised to [−1, 1]: a narrower "
                                      "Gaussian never fires between the centres, a wider one is flat",
                                      json_schema_extra=STRUCTURAL)
    learning_rate: Positive = physical(1.36, "Λ_H = λ I", plausible=(1e-6, 1e4), why=_GAIN_WHY)
    leakage: NonNegative = physical(0.0, "σ-modification; 0 = the paper's law", plausible=(0.0, 1e3), why=_GAIN_WHY)
    error_range: PositivePair = physical((0.5, 0.5), "expected |χ̄| [m, rad] for input normalisation",
                                         plausible=(1e-6, 1e3), why="the errors the network is meant to see",
                                         json_schema_extra=STRUCTURAL)
    error_rate_range: PositivePair = physical((1.0, 1.0), "expected |χ̄̇| [m/s, rad/s]", plausible=(1e-6, 1e4),
                                              why="the error rates the network is meant to see",
                                              json_schema_extra=STRUCTURAL)


class SwitchingSettings(Settings):
    """The switching function of the sliding-mode term."""

    kind: Literal["sign", "sat", "tanh"] = Field("sign", json_schema_extra=STRUCTURAL)
    boundary: Positive = physical(0.05, "boundary-layer width φ for 'sat' and 'tanh'", plausible=(1e-6, 100.0),
                                  why=_GAIN_WHY)


class ProposedSettings(Settings):
    """Gains of the proposed H∞-based adaptive FOSMC (3.1), (3.10), (4.1) and its ablations.

    The defaults are the gains tuned for the ``paper`` scenario (see fosmc.experiments.tuning).
    """

    alpha: Fraction = Field(0.25, description="fractional order α of (3.1): r = D^{α+1}χ̄ + χ̄̇ + Aχ̄",
                            json_schema_extra=STRUCTURAL)
    A: PositivePair = physical((46.5, 35.3), "A = diag(A₁, A₂) of (3.1), 1/s", plausible=(1e-3, 1e4),
                               why="the error decays like e^(−A t): a time constant from 17 min to 0.1 ms, faster than the 1 kHz loop")
    P1: PositivePair = physical((112.0, 253.0), "P₁ of (3.10)", plausible=(1e-3, 1e6), why=_GAIN_WHY)
    P2: NonNegativePair = physical((0.0523, 1.05), "P₂ of (3.10), switching gain", plausible=(0.0, 1e4), why=_GAIN_WHY)
    Q: PositivePair = physical((5.64, 166.0), "Q of Δ = Qχ̄ + r/(2π²)", plausible=(1e-3, 1e6), why=_GAIN_WHY)
    attenuation: Positive = physical(1.17, "attenuation level π of Δ", plausible=(1e-3, 1e3),
                                     why="r/(2π²) is 5e5 r at π = 1e-3, nothing at 1e3")
    network: NetworkSettings = Field(default_factory=NetworkSettings)
    derivative: DerivativeSettings = Field(default_factory=DerivativeSettings, json_schema_extra=STRUCTURAL)
    switching: SwitchingSettings = Field(default_factory=SwitchingSettings)


class NTSMCSettings(Settings):
    """Gains of the nonsingular terminal sliding mode baseline (Feng, Yu, Man 2002).

    The defaults are the gains tuned for the ``paper`` scenario (see fosmc.experiments.tuning).
    """

    beta: PositivePair = physical((1.0, 1.0), "β of s = χ̄ + β⁻¹ sig(χ̄̇)^{p/q}", plausible=(1e-3, 1e3), why=_GAIN_WHY)
    p: Annotated[Integer, Field(ge=1)] = Field(7, json_schema_extra=STRUCTURAL)
    q: Annotated[Integer, Field(ge=1)] = Field(5, json_schema_extra=STRUCTURAL)
    gain: PositivePair = physical((1.0, 1.0), "switching gain η + ℓ per channel", plausible=(1e-4, 1e5), why=_GAIN_WHY)
    switching: SwitchingSettings = Field(default_factory=SwitchingSettings)

    @model_validator(mode="after")
    def _exponent(self):
        if self.p % 2 == 0 or self.q % 2 == 0:
            raise ValueError(f"`ntsmc.p` and `ntsmc.q` must be odd (Feng et al. 2002), got p = {self.p}, q = {self.q}")
        if not 1 < self.p / self.q < 2:
            raise ValueError(f"`ntsmc.p / ntsmc.q` must lie in (1, 2) (nonsingular condition), got {self.p}/{self.q}")
        return self


# ---------------------------------------------------------------------------- the rivals (issue 19)
# Each plausible range holds the tournament's search box for the gain (fosmc.experiments.tournament.ENTRANTS)
# with a decade or more to spare.
_BANDWIDTH_WHY = "a bandwidth of 1e-3 to 1e4 1/s: a time constant from 17 min to 0.1 ms, faster than the 1 kHz loop"
_ACCEL_WHY = "an acceleration from 1e-5 to 1e4 m/s² (or rad/s²): far outside, the robot or the gain is not this one"
_WEIGHT_WHY = "a quadratic weight far outside its decades is a typo more often than a choice (only ratios matter)"


class SMCSettings(Settings):
    """Gains of the boundary-layer sliding mode controller ``smc`` (Slotine & Li 1991, §7.2)."""

    lam: PositivePair = physical((5.0, 5.0), "λ of s = χ̄̇ + λχ̄, 1/s", plausible=(1e-3, 1e4), why=_BANDWIDTH_WHY)
    gain: PositivePair = physical((1.0, 1.0), "switching gain k (m/s², rad/s²): must exceed the uncertainty in χ̈",
                                  plausible=(1e-5, 1e4), why=_ACCEL_WHY)
    boundary: PositivePair = physical((0.05, 0.05), "boundary-layer width φ on s (m/s, rad/s); the steady error is at "
                                      "most φ/λ", plausible=(1e-6, 100.0), why=_GAIN_WHY)


class SuperTwistingSettings(Settings):
    """Gains of the super-twisting controller ``super_twisting`` (Levant 1993; Moreno & Osorio 2012)."""

    lam: PositivePair = physical((5.0, 5.0), "λ of s = χ̄̇ + λχ̄, 1/s", plausible=(1e-3, 1e4), why=_BANDWIDTH_WHY)
    k1: PositivePair = physical((1.0, 1.0), "k₁ on |s|^½ sign(s)", plausible=(1e-5, 1e4), why=_GAIN_WHY)
    k2: PositivePair = physical((1.0, 1.0), "k₂ of ẇ = k₂ sign(s) (m/s³, rad/s³)", plausible=(1e-5, 1e5),
                                why=_GAIN_WHY)


class CTCPDSettings(Settings):
    """Gains of computed torque with PD feedback ``ctc_pd``: χ̄̈ + K_d χ̄̇ + K_p χ̄ = 0 on the nominal plant."""

    kp: PositivePair = physical((25.0, 25.0), "K_p, 1/s²", plausible=(1e-4, 1e7), why="√K_p is the bandwidth: "
                                "1e-2 to 3e3 rad/s, past the 1 kHz loop")
    kd: PositivePair = physical((10.0, 10.0), "K_d, 1/s", plausible=(1e-4, 1e4), why=_BANDWIDTH_WHY)


class CTCPIDSettings(Settings):
    """Gains of computed torque with PID feedback ``ctc_pid`` (stable on the nominal plant if K_d K_p > K_i)."""

    kp: PositivePair = physical((25.0, 25.0), "K_p, 1/s²", plausible=(1e-4, 1e7), why="√K_p is the bandwidth: "
                                "1e-2 to 3e3 rad/s, past the 1 kHz loop")
    kd: PositivePair = physical((10.0, 10.0), "K_d, 1/s", plausible=(1e-4, 1e4), why=_BANDWIDTH_WHY)
    ki: NonNegativePair = physical((10.0, 10.0), "K_i, 1/s³ (0: the PD law)", plausible=(0.0, 1e8),
                                   why="∛K_i is a bandwidth: up to 460 rad/s")


class LQRSettings(Settings):
    """Weights of ``lqr``: LQR on the error dynamics linearised about the reference (python-control's ``lqr``).

    The cost is ∫ x̃ᵀ Q x̃ + δuᵀ R δu dt with x̃ = [χ̄, χ̄̇], Q = diag(q_error, q_rate),
    R = diag(r); δu is u − u_d in the units of u (N for the y channel, N·m for Θ).
    """

    q_error: PositivePair = physical((625.0, 625.0), "Q on χ̄ (1/m², 1/rad²)", plausible=(1e-6, 1e12), why=_WEIGHT_WHY)
    q_rate: PositivePair = physical((25.0, 25.0), "Q on χ̄̇ (s²/m², s²/rad²)", plausible=(1e-8, 1e10), why=_WEIGHT_WHY)
    r: PositivePair = physical((0.01, 0.01), "R on δu (1/N², 1/(N·m)²)", plausible=(1e-8, 1e8), why=_WEIGHT_WHY)
    schedule_step: Annotated[Number, rule(lambda v: 1e-3 <= v <= 10.0, "must lie in [0.001, 10] s")] = Field(
        0.5, description="spacing of the gain schedule along the reference, s (gains interpolated between)",
        json_schema_extra=STRUCTURAL)


class NMPCSettings(Settings):
    """Weights and options of ``nmpc``: nonlinear MPC on the nominal chart model (CasADi + IPOPT).

    Stage cost q_error χ̄² + q_rate χ̄̇² (per channel) + r_torque ‖τ‖², terminal cost
    ``terminal`` × the state part, over ``horizon`` steps of 1/``rate`` s; the torque of each
    solve is held until the next one.
    """

    rate: Annotated[Number, rule(lambda v: 0.5 <= v <= 1000.0, "must lie in [0.5, 1000] Hz")] = Field(
        20.0, description="solves per second; the torque is held between solves", json_schema_extra=STRUCTURAL)
    horizon: Annotated[Integer, Field(ge=1, le=200)] = Field(
        10, description="prediction steps of 1/rate s each", json_schema_extra=STRUCTURAL)
    q_error: PositivePair = physical((100.0, 100.0), "weight on χ̄² (1/m², 1/rad²)", plausible=(1e-6, 1e9),
                                     why=_WEIGHT_WHY)
    q_rate: PositivePair = physical((1.0, 1.0), "weight on χ̄̇²", plausible=(1e-8, 1e7), why=_WEIGHT_WHY)
    r_torque: Positive = physical(0.01, "weight on ‖τ‖², 1/(N·m)²", plausible=(1e-9, 1e5), why=_WEIGHT_WHY)
    terminal: Positive = physical(10.0, "terminal cost as a multiple of the stage state cost", plausible=(1e-4, 1e5),
                                  why=_WEIGHT_WHY)
    max_iter: Annotated[Integer, Field(ge=1, le=3000)] = Field(
        50, description="IPOPT iterations per solve (its last iterate is used if it stops there)",
        json_schema_extra=STRUCTURAL)


class AdaptiveNNSMCSettings(Settings):
    """Gains of ``adaptive_nn_smc``: integer-order adaptive RBF-network SMC (Lewis et al. 1995).

    u = Ĥᵀξ(z) + K_v r + K_s sat(r/φ), r = χ̄̇ + λχ̄, dĤ/dt = λ_H (ξ rᵀ − σ Ĥ); the network
    table is the proposed controller's (same inputs, nodes and update law).
    """

    lam: PositivePair = physical((5.0, 5.0), "λ of r = χ̄̇ + λχ̄, 1/s", plausible=(1e-3, 1e4), why=_BANDWIDTH_WHY)
    kv: PositivePair = physical((50.0, 20.0), "K_v on r (N·s/m, N·m·s/rad)", plausible=(1e-3, 1e6), why=_GAIN_WHY)
    ks: NonNegativePair = physical((1.0, 1.0), "K_s of the robust term (N, N·m)", plausible=(0.0, 1e4), why=_GAIN_WHY)
    boundary: PositivePair = physical((0.05, 0.05), "boundary-layer width φ of sat(r/φ) (m/s, rad/s)",
                                      plausible=(1e-6, 100.0), why=_GAIN_WHY)
    network: NetworkSettings = Field(default_factory=NetworkSettings)
