"""Controllers in the χ-chart, one file each, and the registry that builds them by name.

=====================  =============================================================
name                   what it is
=====================  =============================================================
``proposed``           H∞-based adaptive FOSMC (3.1), (3.10), (4.1) — the paper's method
``proposed_delta0``    the same with Δ = 0 — the paper's ablation
``proposed_integer``   the same with an integer-order surface r = χ̄̇ + Aχ̄
``proposed_no_nn``     the same with Ĥ ≡ 0 (no neural network)
``proposed_delta0_matched``  Δ's Qχ̄ dropped, its r/(2π²) kept: (P₁ + 1/(2π²)) r stays (issue 11)
``proposed_no_nn_matched``   the network replaced by the integral action of equal gain (below)
``ntsmc``              nonsingular terminal SMC (Feng, Yu, Man 2002) — the paper's baseline
=====================  =============================================================

Gain-matched ablations. The paper's "Δ = 0" removes Δ = Qχ̄ + r/(2π²), and r/(2π²) is just
more proportional gain on r; ``proposed_delta0_matched`` keeps it and drops only the Qχ̄
part, so a difference is the H∞ structure, not a smaller gain (it equals ``proposed`` when
Q = 0). For the network, "equal gain" means the gain the adaptive term has as a
controller: with ξ frozen, (4.1) makes Ĥᵀξ = λ ‖ξ‖² ∫₀ᵗ r ds, an integral action on r with
gain λ ‖ξ‖². ``proposed_no_nn_matched`` replaces the network by exactly that integral
action, with ‖ξ‖² averaged along the reference at zero error (z = [0, 0, χ_d, χ̇_d, χ̈_d],
4001 samples over the horizon); it is built as a one-node network whose node is flat
(ξ ≡ 1) and whose rate is λ ‖ξ‖². A difference from ``proposed`` is then what the
state-dependent basis adds beyond integral action.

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
    """A registry entry: a name, a one-line summary and a builder from scenarios.

    A controller with gains of its own declares them as ``section`` (the top-level scenario
    table, e.g. ``"my_controller"``) and ``gains`` (a pydantic model validating it; use the
    strict number types of :mod:`fosmc.config` such as ``Positive`` for the schema's error
    messages). Scenarios may then carry ``[my_controller]``; the builder reads the validated
    values with ``runs[0].gains("my_controller")`` or, run by run,
    ``per_run(runs, "my_controller.gain")``.
    """

    name: str
    summary: str
    build: Callable[[Sequence["Scenario"]], Controller]
    section: str | None = None
    gains: type | None = None


CONTROLLERS: dict[str, ControllerSpec] = {}


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller to the registry (names are unique)."""
    if spec.name in CONTROLLERS:
        raise ValueError(f"a controller named {spec.name!r} is already registered")
    if (spec.section is None) != (spec.gains is None):
        raise ValueError(f"controller {spec.name!r}: `section` and `gains` are declared together (both or neither)")
    if spec.section is not None:
        from fosmc.config import register_gain_section

        register_gain_section(spec.section, spec.gains)
    CONTROLLERS[spec.name] = spec
    return spec


def build_controller(name: str, scenarios) -> Controller:
    """Build the registered controller ``name`` for one scenario, a batch of them, or a
    :class:`~fosmc.problem.Problem` (its scenarios)."""
    if name not in CONTROLLERS:
        load_plugins()  # a plug-in whose module was mid-import when this module loaded registers now
    if name not in CONTROLLERS:
        raise ValueError(f"`controller` must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    from fosmc.config import Scenario
    from fosmc.problem import Problem

    if isinstance(scenarios, Problem):
        scenarios = scenarios.scenarios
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


def matched_integral_network(network, runs):
    """The flat one-node network of ``proposed_no_nn_matched`` and its rate factor ‖ξ‖².

    Returns ``(flat, gain)``: ``flat`` has one centre at the normalised origin with a width so
    large that ξ = exp(−d²/σ²) rounds to 1 exactly for any input in range, so (4.1) integrates
    r itself; ``gain`` is the mean of ‖ξ(z)‖² of ``network`` along the reference at zero error.
    """
    from fosmc.problem import build_reference
    from fosmc.rbf import RBFNetwork

    reference = build_reference(runs[0].reference)
    grid = reference.sample_grid(np.linspace(0.0, runs[0].time.final, 4001))
    n_t = grid.chi.shape[0]
    z = np.concatenate([np.zeros((n_t, 4)), grid.chi[:, 0], grid.chi_dot[:, 0], grid.chi_ddot[:, 0]], axis=1)
    xi = network.features(z)
    gain = float(np.mean(np.sum(xi * xi, axis=1)))
    flat = RBFNetwork(np.zeros((1, network.n_inputs)), 1e150, network.lower, network.upper, layout="flat")
    return flat, gain


def _build_fosmc(runs, *, name, fractional=True, delta=True, network=True):
    from fosmc.controllers.proposed import FOSMC

    for path in ("controller.alpha", "controller.derivative", "controller.switching.kind", "time.step"):
        same_in_batch(runs, path)
    c = runs[0].controller
    net = network_for(runs) if network else None
    rate = per_run(runs, "controller.network.learning_rate")
    if network == "matched":
        net, gain = matched_integral_network(net, runs)
        rate = rate * gain
    return FOSMC(
        runs[0].time.step,
        alpha=c.alpha,
        A=per_run(runs, "controller.A"),
        P1=per_run(runs, "controller.P1"),
        P2=per_run(runs, "controller.P2"),
        Q=per_run(runs, "controller.Q"),
        attenuation=per_run(runs, "controller.attenuation"),
        network=net,
        learning_rate=_shared_or_per_run(rate),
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
register(ControllerSpec("proposed_integer", "the proposed controller with an integer-order surface r = χ̄̇ + Aχ̄",
                        lambda runs: _build_fosmc(runs, name="proposed_integer", fractional=False)))
register(ControllerSpec("proposed_no_nn", "the proposed controller without the RBF network (Ĥ ≡ 0)",
                        lambda runs: _build_fosmc(runs, name="proposed_no_nn", network=False)))
register(ControllerSpec("proposed_delta0_matched",
                        "the proposed controller without Δ's Qχ̄ but with its r/(2π²): Δ = 0 at equal gain on r",
                        lambda runs: _build_fosmc(runs, name="proposed_delta0_matched", delta="matched")))
register(ControllerSpec("proposed_no_nn_matched",
                        "the proposed controller with the network replaced by the integral action of equal gain",
                        lambda runs: _build_fosmc(runs, name="proposed_no_nn_matched", network="matched")))
register(ControllerSpec("ntsmc", "nonsingular terminal SMC, Feng, Yu, Man 2002: the paper's 'existing controller'",
                        _build_ntsmc))


# ---------------------------------------------------------------------------- plug-ins
#: Entry-point group through which an installed package registers controllers.
ENTRY_POINT_GROUP = "fosmc.controllers"


def load_plugins() -> list[str]:
    """Register the controllers other packages declare in the ``fosmc.controllers`` entry-point group.

    A one-file controller becomes usable by name from the CLI, scenario files and spawned or
    Dask workers (each process imports this module, hence loads the plug-ins) once its
    package declares, e.g. in ``pyproject.toml``::

        [project.entry-points."fosmc.controllers"]
        my_pid = "my_pid:SPEC"

    The object named may be a :class:`ControllerSpec`, or a callable ``build(runs) ->
    Controller`` (registered under the entry point's name, its docstring's first line as the
    summary). A plug-in that fails to load is skipped with a warning naming it; a name that
    is already registered is an error. Called once when this module is imported; returns the
    names it registered.
    """
    import sys
    import warnings
    from importlib.metadata import entry_points

    added = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in CONTROLLERS and CONTROLLERS[ep.name].__dict__.get("_plugin") == ep.value:
            continue  # loaded already
        module = sys.modules.get(ep.module)
        if module is not None and getattr(getattr(module, "__spec__", None), "_initializing", False):
            # The plug-in's module is being imported right now and imported fosmc.controllers on its
            # way (e.g. a worker unpickling its gain model): it registers on the next call, once loaded.
            continue
        try:
            obj = ep.load()
        except Exception as exc:  # a broken plug-in must not break fosmc
            warnings.warn(f"controller plug-in {ep.name!r} ({ep.value}) failed to load: {exc}", RuntimeWarning,
                          stacklevel=2)
            continue
        if isinstance(obj, ControllerSpec):
            spec = obj
        elif callable(obj):
            doc = (getattr(obj, "__doc__", None) or "").strip().splitlines()
            spec = ControllerSpec(ep.name, doc[0] if doc else f"plug-in {ep.value}", obj)
        else:
            warnings.warn(f"controller plug-in {ep.name!r} ({ep.value}) is neither a ControllerSpec nor callable",
                          RuntimeWarning, stacklevel=2)
            continue
        register(spec)
        object.__setattr__(spec, "_plugin", ep.value)
        added.append(spec.name)
    return added


load_plugins()
