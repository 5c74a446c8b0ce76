"""Controllers in the χ-chart, one file each, and the registry that builds them by name.

=====================  =============================================================
name                   what it is
=====================  =============================================================
``proposed``           H∞-based adaptive FOSMC (3.1), (3.10), (4.1) — the paper's method
``proposed_delta0``    the same with Δ = 0 — the paper's ablation
``proposed_integer``   the same with an integer-order surface r = χ̄̇ + Aχ̄
``proposed_no_nn``     the same with Ĥ ≡ 0 (no neural network)
``ntsmc``              nonsingular terminal SMC (Feng, Yu, Man 2002) — the paper's baseline
=====================  =============================================================

:func:`build_controller` makes a controller for one scenario or a batch of scenarios; in a
batch, gains may differ run by run, but the structure (α, derivative method, network
layout, switching kind, time step, reference) must be the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from fosmc.controllers.base import Controller, ControllerState, Measurement, switching_function

if TYPE_CHECKING:
    from fosmc.config import Scenario

__all__ = [
    "CONTROLLERS",
    "Controller",
    "ControllerSpec",
    "ControllerState",
    "Measurement",
    "build_controller",
    "register",
    "switching_function",
]


@dataclass(frozen=True)
class ControllerSpec:
    """A registry entry: a name, a one-line summary and a builder from scenarios."""

    name: str
    summary: str
    build: Callable[[Sequence["Scenario"]], Controller]


CONTROLLERS: dict[str, ControllerSpec] = {}


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller to the registry (names are unique)."""
    if spec.name in CONTROLLERS:
        raise ValueError(f"a controller named {spec.name!r} is already registered")
    CONTROLLERS[spec.name] = spec
    return spec


def build_controller(name: str, scenarios: "Scenario | Sequence[Scenario]") -> Controller:
    """Build the registered controller ``name`` for one scenario or a batch of them."""
    if name not in CONTROLLERS:
        raise ValueError(f"`controller` must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    from fosmc.config import Scenario

    runs = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    if not runs:
        raise ValueError("`scenarios` must hold at least one scenario")
    return CONTROLLERS[name].build(runs)


# ---------------------------------------------------------------------------- builders
def same_in_batch(runs: Sequence["Scenario"], path: str):
    """The value at ``path``, which must be equal in every scenario of a batch."""
    from fosmc.config import get_path

    first = get_path(runs[0], path)
    for i, run in enumerate(runs[1:], start=1):
        other = get_path(run, path)
        if other != first:
            raise ValueError(
                f"`{path}` must be the same in every run of a batch (it fixes the structure), "
                f"got {first!r} in run 0 and {other!r} in run {i}; run them in separate batches"
            )
    return first


def per_run(runs: Sequence["Scenario"], path: str) -> np.ndarray:
    """The value at ``path`` of each scenario, stacked along a leading batch axis."""
    from fosmc.config import get_path

    return np.array([get_path(run, path) for run in runs], dtype=float)


def network_for(runs: Sequence["Scenario"]):
    """The RBF network over z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d], normalised by expected ranges.

    χ̄ and χ̄̇ use the configured ranges; the reference signals use their own range over the
    horizon, widened by 10 % and at least ±0.1 wide (so a constant or narrow signal still
    gets a usable scale).
    """
    from fosmc.problem import build_reference
    from fosmc.rbf import RBFNetwork

    settings = runs[0].controller.network
    for path in ("controller.network.nodes", "controller.network.layout", "controller.network.width",
                 "controller.network.error_range", "controller.network.error_rate_range", "reference", "time.final",
                 "seed" if settings.layout == "random" else "reference"):
        same_in_batch(runs, path)
    reference = build_reference(runs[0].reference)
    grid = reference.sample_grid(np.linspace(0.0, runs[0].time.final, 4001))
    lower, upper = [], []
    err, rate = np.array(settings.error_range), np.array(settings.error_rate_range)
    lower += list(-err) + list(-rate)
    upper += list(err) + list(rate)
    for signal in (grid.chi, grid.chi_dot, grid.chi_ddot):
        lo, hi = signal.min(axis=(0, 1)), signal.max(axis=(0, 1))
        mid, half = (lo + hi) / 2, np.maximum((hi - lo) / 2 * 1.1, 0.1)
        lower += list(mid - half)
        upper += list(mid + half)
    return RBFNetwork.from_ranges(
        np.array(lower), np.array(upper), nodes=settings.nodes, layout=settings.layout, width=settings.width,
        seed=runs[0].seed,
    )


def _shared_or_per_run(values: np.ndarray):
    """A scalar when every run agrees (the cheap path), else the (B,) array."""
    return float(values[0]) if np.all(values == values[0]) else values


def _build_fosmc(runs, *, name, fractional=True, delta=True, network=True):
    from fosmc.controllers.proposed import FOSMC

    for path in ("controller.alpha", "controller.derivative", "controller.switching.kind", "time.step"):
        same_in_batch(runs, path)
    c = runs[0].controller
    return FOSMC(
        runs[0].time.step,
        alpha=c.alpha,
        A=per_run(runs, "controller.A"),
        P1=per_run(runs, "controller.P1"),
        P2=per_run(runs, "controller.P2"),
        Q=per_run(runs, "controller.Q"),
        attenuation=per_run(runs, "controller.attenuation"),
        network=network_for(runs) if network else None,
        learning_rate=_shared_or_per_run(per_run(runs, "controller.network.learning_rate")),
        leakage=_shared_or_per_run(per_run(runs, "controller.network.leakage")),
        derivative_method=c.derivative.method,
        derivative_initial=c.derivative.initial,
        derivative_tol=c.derivative.tol,
        switching=c.switching.kind,
        boundary=per_run(runs, "controller.switching.boundary"),
        fractional=fractional,
        delta=delta,
        name=name,
    )


def _build_ntsmc(runs):
    from fosmc.controllers.ntsmc import NTSMC
    from fosmc.robot import RobotParams

    for path in ("ntsmc.p", "ntsmc.q", "ntsmc.switching.kind", "time.step"):
        same_in_batch(runs, path)
    nominal = RobotParams.stack(
        [RobotParams(**{k: getattr(r.robot, k) for k in ("mass", "inertia", "wheel_radius", "half_axle", "com_offset")})
         for r in runs]
    )
    n = runs[0].ntsmc
    return NTSMC(
        runs[0].time.step,
        nominal,
        beta=per_run(runs, "ntsmc.beta"),
        p=n.p,
        q=n.q,
        gain=per_run(runs, "ntsmc.gain"),
        switching=n.switching.kind,
        boundary=per_run(runs, "ntsmc.switching.boundary"),
    )


register(ControllerSpec("proposed", "H∞-based adaptive FOSMC (3.1), (3.10), (4.1): the paper's method",
                        lambda runs: _build_fosmc(runs, name="proposed")))
register(ControllerSpec("proposed_delta0", "the proposed controller with Δ = 0 (no H∞ term): the paper's ablation",
                        lambda runs: _build_fosmc(runs, name="proposed_delta0", delta=False)))
# [science stand-in for issue 11.1 until speed's controllers land; speed's registration wins]
register(ControllerSpec("proposed_delta0_matched", "the proposed controller without Qχ̄ but with (P₁ + 1/(2π²)) r: Δ = 0 at equal proportional gain",
                        lambda runs: _build_fosmc(runs, name="proposed_delta0_matched", delta="matched")))
register(ControllerSpec("proposed_integer", "the proposed controller with an integer-order surface r = χ̄̇ + Aχ̄",
                        lambda runs: _build_fosmc(runs, name="proposed_integer", fractional=False)))
register(ControllerSpec("proposed_no_nn", "the proposed controller without the RBF network (Ĥ ≡ 0)",
                        lambda runs: _build_fosmc(runs, name="proposed_no_nn", network=False)))
register(ControllerSpec("ntsmc", "nonsingular terminal SMC, Feng, Yu, Man 2002: the paper's 'existing controller'",
                        _build_ntsmc))
