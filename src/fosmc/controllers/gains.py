"""The gain sections of the shipped controllers: ``[controller]`` and ``[ntsmc]``.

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

__all__ = ["DerivativeSettings", "NetworkSettings", "NTSMCSettings", "ProposedSettings", "SwitchingSettings"]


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
