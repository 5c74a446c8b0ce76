"""The gain sections of the full-pose controllers: ``[kanayama_pd]``, ``[backstepping]``, ``[pose_fosmc]``.

Each is a pydantic model declared with its controller's registry entry (as
:mod:`fosmc.controllers.gains` does for the chart controllers), and each starts with the
kinematic layer's gains, ``[<section>.kinematic]`` (Kanayama's K_x, K_y, K_θ), tuned per
controller by one procedure (:mod:`fosmc.experiments.tuning`). This module imports only the
schema's number types: validating a scenario loads no kernels.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from fosmc.config import (STRUCTURAL, Fraction, Integer, NonNegative, NonNegativePair, Positive, PositivePair, Settings,
                          physical)
from fosmc.controllers.gains import DerivativeSettings, SwitchingSettings

#: Why a gain is bounded at all: the loop runs at 1 kHz with wheel torques of about a newton-metre.
_GAIN_WHY = "a gain that far from the tuned ones (fosmc.experiments.tuning) is a typo more often than a choice"

__all__ = ["KinematicSettings", "KanayamaPDSettings", "BacksteppingSettings", "PoseFOSMCSettings",
           "PoseNetworkSettings"]


class KinematicSettings(Settings):
    """Kanayama's velocity law: v_c = v_d cos e_θ + K_x e_x, ω_c = ω_d + K_y v_d e_y + K_θ |v_d| sin e_θ."""

    K_x: Positive = physical(2.0, "1/s; the along-track gain", plausible=(1e-3, 1e3),
                             why="the along-track error decays like e^(−K_x t): 17 min to 1 ms")
    K_y: Positive = physical(4.0, "1/m²; the cross-track gain", plausible=(1e-3, 1e4), why=_GAIN_WHY)
    K_theta: Positive = physical(4.0, "1/m; the heading gain", plausible=(1e-3, 1e3), why=_GAIN_WHY)


class KanayamaPDSettings(Settings):
    """Kanayama's law with a PD loop on the velocity error (fosmc.controllers.kanayama_pd)."""

    kinematic: KinematicSettings = Field(default_factory=KinematicSettings)
    kp: PositivePair = physical((100.0, 50.0), "K_P per channel [v, ω]: N/(m/s), N·m/(rad/s)", plausible=(1e-3, 1e6),
                                why=_GAIN_WHY)
    kd: NonNegativePair = physical((1.0, 0.5), "K_D per channel: N/(m/s²), N·m/(rad/s²)", plausible=(0.0, 1e4),
                                   why=_GAIN_WHY)
    derivative_filter: Positive = physical(0.01, "T_f of the derivative's first-order filter, s", plausible=(1e-4, 10.0),
                                           why="from a tenth of the 1 kHz loop's period to 10 s")


class BacksteppingSettings(Settings):
    """Fierro & Lewis (1997) backstepping with computed torque (fosmc.controllers.backstepping)."""

    kinematic: KinematicSettings = Field(default_factory=KinematicSettings)
    K4: PositivePair = physical((10.0, 10.0), "K₄ per channel [v, ω] of ν̇_c + K₄(ν_c − ν), 1/s",
                                plausible=(1e-3, 1e4), why="the velocity error decays like e^(−K₄ t): 17 min to 0.1 ms")


class PoseNetworkSettings(Settings):
    """The RBF network of pose_fosmc over z = [ζ, e_ν, ν_d, ν̇_d] and its update law (4.1)."""

    nodes: Annotated[Integer, Field(ge=1, le=4096)] = Field(9, json_schema_extra=STRUCTURAL)
    layout: Literal["diagonal", "random", "grid"] = Field("diagonal", json_schema_extra=STRUCTURAL)
    width: Positive | None = physical(None, "Gaussian width in normalised input units; default from spacing",
                                      plausible=(1e-3, 1e3), why="the inputs are normalised to [−1, 1]: a narrower "
                                      "Gaussian never fires between the centres, a wider one is flat",
                                      json_schema_extra=STRUCTURAL)
    learning_rate: Positive = physical(5.0, "Λ_H = λ I", plausible=(1e-6, 1e4), why=_GAIN_WHY)
    leakage: NonNegative = physical(0.0, "σ-modification; 0 = the paper's law", plausible=(0.0, 1e3), why=_GAIN_WHY)
    zeta_range: PositivePair = physical((0.05, 0.05), "expected |ζ| = |∫e_ν| [m, rad] for input normalisation",
                                        plausible=(1e-6, 1e3), why="the integrated velocity errors the network is "
                                        "meant to see", json_schema_extra=STRUCTURAL)
    error_range: PositivePair = physical((0.5, 0.5), "expected |e_ν| [m/s, rad/s]", plausible=(1e-6, 1e4),
                                         why="the velocity errors the network is meant to see",
                                         json_schema_extra=STRUCTURAL)


class PoseFOSMCSettings(Settings):
    """Gains of pose_fosmc, the paper's FO-SMC on the velocity layer (fosmc.controllers.pose_fosmc)."""

    kinematic: KinematicSettings = Field(default_factory=KinematicSettings)
    alpha: Fraction = Field(0.5, description="fractional order α: r = D^{α+1}ζ + ζ̇ + Aζ, ζ = ∫e_ν",
                            json_schema_extra=STRUCTURAL)
    A: PositivePair = physical((2.0, 2.0), "A of (3.1) on ζ, 1/s", plausible=(1e-3, 1e4),
                               why="ζ decays like e^(−A t): a time constant from 17 min to 0.1 ms")
    P1: PositivePair = physical((50.0, 20.0), "P₁ of (3.10): N/(m/s), N·m/(rad/s)", plausible=(1e-3, 1e6),
                                why=_GAIN_WHY)
    P2: NonNegativePair = physical((0.1, 0.1), "P₂ of (3.10), switching gain: N, N·m", plausible=(0.0, 1e4),
                                   why=_GAIN_WHY)
    Q: PositivePair = physical((5.0, 5.0), "Q of Δ = Qζ + r/(2π²): N/m, N·m/rad", plausible=(1e-3, 1e6), why=_GAIN_WHY)
    attenuation: Positive = physical(1.0, "attenuation level π of Δ", plausible=(1e-3, 1e3),
                                     why="r/(2π²) is 5e5 r at π = 1e-3, nothing at 1e3")
    network: PoseNetworkSettings = Field(default_factory=PoseNetworkSettings)
    derivative: DerivativeSettings = Field(default_factory=DerivativeSettings, json_schema_extra=STRUCTURAL)
    switching: SwitchingSettings = Field(default_factory=SwitchingSettings)
