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
                          _rule, _Settings)

__all__ = ["DerivativeSettings", "NetworkSettings", "NTSMCSettings", "ProposedSettings", "SwitchingSettings"]


class DerivativeSettings(_Settings):
    """How D^{α+1} χ̄ is computed (Grünwald–Letnikov on the control grid)."""

    method: Literal["full", "short", "fast"] = "fast"
    initial: Literal["none", "caputo"] = Field(
        "none", description="'none' = raw GL as the paper states; 'caputo' = initial-condition corrected"
    )
    tol: Annotated[Number, _rule(lambda v: 1e-12 <= v < 1, "must lie in [1e-12, 1)")] | None = Field(
        None, description="error bound for 'short'/'fast' (units of h^-γ max|f|)"
    )


class NetworkSettings(_Settings):
    """The RBF network (3.6)–(3.7) and its update law (4.1)."""

    nodes: Annotated[Integer, Field(ge=1, le=4096)] = Field(9, json_schema_extra=STRUCTURAL)
    layout: Literal["diagonal", "random", "grid"] = Field("diagonal", json_schema_extra=STRUCTURAL)
    width: Positive | None = Field(None, description="Gaussian width in normalised input units; default from spacing",
                                   json_schema_extra=STRUCTURAL)
    learning_rate: Positive = Field(1.36, description="Λ_H = λ I")
    leakage: NonNegative = Field(0.0, description="σ-modification; 0 = the paper's law")
    error_range: PositivePair = Field((0.5, 0.5), description="expected |χ̄| [m, rad] for input normalisation",
                                      json_schema_extra=STRUCTURAL)
    error_rate_range: PositivePair = Field((1.0, 1.0), description="expected |χ̄̇| [m/s, rad/s]",
                                           json_schema_extra=STRUCTURAL)


class SwitchingSettings(_Settings):
    """The switching function of the sliding-mode term."""

    kind: Literal["sign", "sat", "tanh"] = Field("sign", json_schema_extra=STRUCTURAL)
    boundary: Positive = Field(0.05, description="boundary-layer width φ for 'sat' and 'tanh'")


class ProposedSettings(_Settings):
    """Gains of the proposed H∞-based adaptive FOSMC (3.1), (3.10), (4.1) and its ablations.

    The defaults are the gains tuned for the ``paper`` scenario (see fosmc.experiments.tuning).
    """

    alpha: Fraction = Field(0.25, description="fractional order α of (3.1): r = D^{α+1}χ̄ + χ̄̇ + Aχ̄",
                            json_schema_extra=STRUCTURAL)
    A: PositivePair = Field((46.5, 35.3), description="A = diag(A₁, A₂) of (3.1)")
    P1: PositivePair = Field((112.0, 253.0), description="P₁ of (3.10)")
    P2: NonNegativePair = Field((0.0523, 1.05), description="P₂ of (3.10), switching gain")
    Q: PositivePair = Field((5.64, 166.0), description="Q of Δ = Qχ̄ + r/(2π²)")
    attenuation: Positive = Field(1.17, description="attenuation level π of Δ")
    network: NetworkSettings = Field(default_factory=NetworkSettings)
    derivative: DerivativeSettings = Field(default_factory=DerivativeSettings, json_schema_extra=STRUCTURAL)
    switching: SwitchingSettings = Field(default_factory=SwitchingSettings)


class NTSMCSettings(_Settings):
    """Gains of the nonsingular terminal sliding mode baseline (Feng, Yu, Man 2002).

    The defaults are the gains tuned for the ``paper`` scenario (see fosmc.experiments.tuning).
    """

    beta: PositivePair = Field((1.0, 1.0), description="β of s = χ̄ + β⁻¹ sig(χ̄̇)^{p/q}")
    p: Annotated[Integer, Field(ge=1)] = Field(7, json_schema_extra=STRUCTURAL)
    q: Annotated[Integer, Field(ge=1)] = Field(5, json_schema_extra=STRUCTURAL)
    gain: PositivePair = Field((1.0, 1.0), description="switching gain η + ℓ per channel")
    switching: SwitchingSettings = Field(default_factory=SwitchingSettings)

    @model_validator(mode="after")
    def _exponent(self):
        if self.p % 2 == 0 or self.q % 2 == 0:
            raise ValueError(f"`ntsmc.p` and `ntsmc.q` must be odd (Feng et al. 2002), got p = {self.p}, q = {self.q}")
        if not 1 < self.p / self.q < 2:
            raise ValueError(f"`ntsmc.p / ntsmc.q` must lie in (1, 2) (nonsingular condition), got {self.p}/{self.q}")
        return self
