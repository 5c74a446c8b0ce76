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
``smc``                boundary-layer sliding mode (Slotine & Li 1991) — a rival (issue 19)
``super_twisting``     super-twisting second-order SMC (Levant 1993; Moreno & Osorio 2012)
``ctc_pd``             computed torque with PD feedback in the χ-chart, nominal model
``ctc_pid``            computed torque with PID feedback in the χ-chart, nominal model
``lqr``                LQR on the error dynamics linearised about the reference (python-control)
``nmpc``               nonlinear MPC of the wheel torques, CasADi + IPOPT (optional extra ``nmpc``)
``adaptive_nn_smc``    integer-order adaptive RBF-network SMC (Lewis et al. 1995): the paper's parent
``kanayama_pd``        full pose: Kanayama's velocity law with a PD velocity loop (the baseline)
``backstepping``       full pose: Fierro & Lewis (1997) backstepping with computed torque
``pose_fosmc``         full pose: the paper's FO-SMC on the velocity layer (fosmc's extension)
``pose_fosmc_delta0``  full pose: pose_fosmc with Δ = 0 (no Qζ + r/(2π²))
``pose_fosmc_integer`` full pose: pose_fosmc with an integer-order surface r = e_ν + Aζ
``pose_fosmc_no_nn``   full pose: pose_fosmc with Ĥ ≡ 0 (no neural network)
``pose_fosmc_delta0_matched``  full pose: pose_fosmc without Qζ, (P₁ + 1/(2π²)) r kept
=====================  =============================================================

The rivals (``smc`` … ``adaptive_nn_smc``) are one file each in this package, compiled through
the loop contract (``nmpc``, an optimiser, is a plain-Python controller); ``fosmc tournament``
tunes them against the proposed controller with equal budgets (:mod:`fosmc.experiments.tournament`).

The last seven track a plane path (task ``"pose"``, docs/pose.md); a scenario names only
controllers of its reference's task (``ControllerSpec.task``). The ``pose_fosmc_*`` ablations
remove one piece of ``pose_fosmc`` each, exactly as the ``proposed_*`` ones do on the chart, and
read its gain table ``[pose_fosmc]``; the regime maps of a plane path compare them with it
(:mod:`fosmc.experiments.regimes.maps`). There is no pose counterpart of
``proposed_no_nn_matched``.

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

Each shipped controller declares its gain section with its registry entry, as a plug-in does:
the proposed family ``[controller]`` (:class:`~fosmc.controllers.gains.ProposedSettings`),
NTSMC ``[ntsmc]`` (:class:`~fosmc.controllers.gains.NTSMCSettings`), each rival a table of its
own name (``[smc]``, ``[lqr]``, …; :mod:`fosmc.controllers.gains`). The registry itself is
the leaf module :mod:`fosmc.registry`, re-exported here.

:func:`build_controller` makes a controller for a :class:`~fosmc.problem.Problem` (the
nominal robot, the reference and the control period come from it, the gains from its
scenarios), or for one scenario or a batch of them; in a batch, gains may differ run by run,
but the fields marked structural (α, derivative method, network layout, switching kind,
time grid, reference; :func:`fosmc.config.structural_paths`) must be the same, which
:meth:`~fosmc.problem.Problem.from_scenarios` checks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from fosmc.config import Scenario, get_path, per_run  # per_run: re-exported, the builders' helper
from fosmc.controllers import gains as _gains
from fosmc.controllers.base import (CompiledController, CompiledState, Controller, ControllerState, Measurement,
                                    switching_function)
from fosmc.controllers.gains import NTSMCSettings, ProposedSettings
from fosmc.controllers.pose_gains import BacksteppingSettings, KanayamaPDSettings, PoseFOSMCSettings
from fosmc.registry import CONTROLLERS, ENTRY_POINT_GROUP, ControllerSpec, load_plugins, register

if TYPE_CHECKING:  # imported when a controller is built: validating a scenario loads no kernels
    from fosmc.problem import Problem

__all__ = [
    "CONTROLLERS",
    "CompiledController",
    "CompiledState",
    "Controller",
    "ControllerSpec",
    "ControllerState",
    "ENTRY_POINT_GROUP",
    "Measurement",
    "build_controller",
    "pose_network_for",
    "load_plugins",
    "per_run",
    "register",
    "same_in_batch",
    "switching_function",
]


def build_controller(name: str, problem) -> Controller:
    """Build the registered controller ``name`` for a :class:`~fosmc.problem.Problem`.

    Parameters
    ----------
    name : str
        A registered controller.
    problem : Problem, Scenario or sequence of Scenario
        The batch the controller is for; scenarios are compiled into a Problem first.
    """
    if name not in CONTROLLERS:
        load_plugins()  # a plug-in whose module was mid-import when this module loaded registers now
    if name not in CONTROLLERS:
        raise ValueError(f"`controller` must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    from fosmc.problem import Problem

    if not isinstance(problem, Problem):
        problem = Problem.from_scenarios(problem)
    return CONTROLLERS[name].build(problem)


# ---------------------------------------------------------------------------- builders
def same_in_batch(runs: Sequence[Scenario], path: str):
    """The value at ``path``, which must be equal in every scenario of a batch.

    A builder needs it only for a rule of its own: a field marked
    :data:`~fosmc.config.STRUCTURAL` is checked when the :class:`~fosmc.problem.Problem` is built.
    """
    first = get_path(runs[0], path)
    for i, run in enumerate(runs[1:], start=1):
        other = get_path(run, path)
        if other != first:
            raise ValueError(
                f"`{path}` must be the same in every run of a batch (it fixes the structure), "
                f"got {first!r} in run 0 and {other!r} in run {i}; run them in separate batches"
            )
    return first


def _reference_grid(problem: Problem):
    """The problem's reference sampled at 4001 points over the horizon."""
    return problem.reference.sample_grid(np.linspace(0.0, problem.scenarios[0].time.final, 4001))


def network_for(problem: Problem, settings=None):
    """The RBF network over z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d], normalised by expected ranges.

    χ̄ and χ̄̇ use the configured ranges; the reference signals use their own range over the
    horizon, widened by 10 % and at least ±0.1 wide (so a constant or narrow signal still
    gets a usable scale). ``settings`` is a :class:`~fosmc.controllers.gains.NetworkSettings`
    (default the first scenario's ``[controller.network]``).
    """
    from fosmc.rbf import RBFNetwork

    first = problem.scenarios[0]
    settings = first.controller.network if settings is None else settings
    grid = _reference_grid(problem)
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
        seed=first.seed,
    )


def _shared_or_per_run(values: np.ndarray):
    """A scalar when every run agrees (the cheap path), else the (B,) array."""
    return float(values[0]) if np.all(values == values[0]) else values


def matched_integral_network(network, problem: Problem):
    """The flat one-node network of ``proposed_no_nn_matched`` and its rate factor ‖ξ‖².

    Returns ``(flat, gain)``: ``flat`` has one centre at the normalised origin with a width so
    large that ξ = exp(−d²/σ²) rounds to 1 exactly for any input in range, so (4.1) integrates
    r itself; ``gain`` is the mean of ‖ξ(z)‖² of ``network`` along the reference at zero error.
    """
    from fosmc.rbf import RBFNetwork

    grid = _reference_grid(problem)
    n_t = grid.chi.shape[0]
    z = np.concatenate([np.zeros((n_t, 4)), grid.chi[:, 0], grid.chi_dot[:, 0], grid.chi_ddot[:, 0]], axis=1)
    xi = network.features(z)
    gain = float(np.mean(np.sum(xi * xi, axis=1)))
    flat = RBFNetwork(np.zeros((1, network.n_inputs)), 1e150, network.lower, network.upper, layout="flat")
    return flat, gain


# The builders need no batch checks of their own: Problem.from_scenarios has checked that the
# runs agree on every structural field, the gain sections' included.
def _build_fosmc(problem: Problem, *, name, fractional=True, delta=True, network=True):
    from fosmc.controllers.proposed import FOSMC

    runs = problem.scenarios
    c = runs[0].controller
    net = network_for(problem) if network else None
    rate = per_run(runs, "controller.network.learning_rate")
    if network == "matched":
        net, gain = matched_integral_network(net, problem)
        rate = rate * gain
    return FOSMC(
        problem.h,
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


def _build_ntsmc(problem: Problem):
    from fosmc.controllers.ntsmc import NTSMC

    runs = problem.scenarios
    n = runs[0].ntsmc
    return NTSMC(
        problem.h,
        problem.nominal,
        beta=per_run(runs, "ntsmc.beta"),
        p=n.p,
        q=n.q,
        gain=per_run(runs, "ntsmc.gain"),
        switching=n.switching.kind,
        boundary=per_run(runs, "ntsmc.switching.boundary"),
    )


def _proposed(name: str, summary: str, **ablation) -> ControllerSpec:
    """A registry entry of the proposed family: all read the `[controller]` section."""
    return ControllerSpec(name, summary, lambda problem: _build_fosmc(problem, name=name, **ablation),
                          section="controller", gains=ProposedSettings)


register(_proposed("proposed", "H∞-based adaptive FOSMC (3.1), (3.10), (4.1): the paper's method"))
register(_proposed("proposed_delta0", "the proposed controller with Δ = 0 (no H∞ term): the paper's ablation",
                   delta=False))
register(_proposed("proposed_integer", "the proposed controller with an integer-order surface r = χ̄̇ + Aχ̄",
                   fractional=False))
register(_proposed("proposed_no_nn", "the proposed controller without the RBF network (Ĥ ≡ 0)", network=False))
register(_proposed("proposed_delta0_matched",
                   "the proposed controller without Δ's Qχ̄ but with its r/(2π²): Δ = 0 at equal gain on r",
                   delta="matched"))
register(_proposed("proposed_no_nn_matched",
                   "the proposed controller with the network replaced by the integral action of equal gain",
                   network="matched"))
register(ControllerSpec("ntsmc", "nonsingular terminal SMC, Feng, Yu, Man 2002: the paper's 'existing controller'",
                        _build_ntsmc, section="ntsmc", gains=NTSMCSettings))


def _lazy(module: str, function: str):
    """A builder that imports ``module`` (and its compiled kernels) only when a controller is built."""
    def build(problem):
        import importlib

        return getattr(importlib.import_module(module), function)(problem)

    build.__qualname__ = build.__name__ = f"build_{module.rsplit('.', 1)[-1]}"
    return build


# The rivals of the tournament (issue 19): (name, summary, module, builder, gain model); each
# reads the gain table of its own name.
_RIVALS = (
    ("smc", "boundary-layer sliding mode control, Slotine & Li 1991 §7.2", "smc", "build", _gains.SMCSettings),
    ("super_twisting", "super-twisting second-order SMC, Levant 1993 (Moreno & Osorio 2012 Lyapunov function)",
     "super_twisting", "build", _gains.SuperTwistingSettings),
    ("ctc_pd", "computed torque with PD feedback in the χ-chart, nominal model", "ctc", "build_pd",
     _gains.CTCPDSettings),
    ("ctc_pid", "computed torque with PID feedback in the χ-chart, nominal model", "ctc", "build_pid",
     _gains.CTCPIDSettings),
    ("lqr", "gain-scheduled LQR on the error dynamics linearised about the reference (python-control)", "lqr",
     "build", _gains.LQRSettings),
    ("nmpc", "nonlinear MPC of the wheel torques, CasADi + IPOPT, torque held between solves (extra `nmpc`)",
     "nmpc", "build", _gains.NMPCSettings),
    ("adaptive_nn_smc", "integer-order adaptive RBF-network SMC, Lewis et al. 1995: the law the paper extends",
     "adaptive_nn_smc", "build", _gains.AdaptiveNNSMCSettings),
)
for _name, _summary, _module, _function, _model in _RIVALS:
    register(ControllerSpec(_name, _summary, _lazy(f"fosmc.controllers.{_module}", _function), section=_name,
                            gains=_model))


# ---------------------------------------------------------------------------- the pose task
def _pose_problem(problem: Problem, name: str) -> None:
    if problem.task != "pose":
        raise ValueError(f"`{name}` tracks a plane path in full pose (reference.kind = 'path'); this scenario's "
                         f"reference is the chart's {problem.scenarios[0].reference.kind!r}")


def _kinematic(runs, section: str) -> dict:
    return {k: per_run(runs, f"{section}.kinematic.{k}") for k in ("K_x", "K_y", "K_theta")}


def pose_network_for(problem: Problem):
    """The RBF network of ``pose_fosmc`` over z = [ζ, e_ν, ν_d, ν̇_d], normalised by expected ranges.

    ζ and e_ν use the configured ``zeta_range`` and ``error_range``; v_d, ω_d, v̇_d, ω̇_d their own
    range along the path over the horizon (4001 samples), widened by 10 % and at least ±0.1 wide,
    as :func:`network_for` does for the chart.
    """
    from fosmc.rbf import RBFNetwork

    first = problem.scenarios[0]
    settings = first.pose_fosmc.network
    s = problem.reference.sample_grid(np.linspace(0.0, first.time.final, 4001))
    lower = [-settings.zeta_range[0], -settings.zeta_range[1], -settings.error_range[0], -settings.error_range[1]]
    upper = [-v for v in lower]
    for signal in (s.v, s.omega, s.v_dot, s.omega_dot):
        lo, hi = float(signal.min()), float(signal.max())
        mid, half = (lo + hi) / 2, max((hi - lo) / 2 * 1.1, 0.1)
        lower.append(mid - half)
        upper.append(mid + half)
    return RBFNetwork.from_ranges(np.array(lower), np.array(upper), nodes=settings.nodes, layout=settings.layout,
                                  width=settings.width, seed=first.seed)


def _build_kanayama_pd(problem: Problem):
    from fosmc.controllers.kanayama_pd import KanayamaPD

    _pose_problem(problem, "kanayama_pd")
    runs = problem.scenarios
    return KanayamaPD(problem.h, **_kinematic(runs, "kanayama_pd"), kp=per_run(runs, "kanayama_pd.kp"),
                      kd=per_run(runs, "kanayama_pd.kd"), derivative_filter=per_run(runs, "kanayama_pd.derivative_filter"))


def _build_backstepping(problem: Problem):
    from fosmc.controllers.backstepping import Backstepping

    _pose_problem(problem, "backstepping")
    runs = problem.scenarios
    return Backstepping(problem.h, problem.nominal, **_kinematic(runs, "backstepping"), K4=per_run(runs, "backstepping.K4"))


def _build_pose_fosmc(problem: Problem, *, name="pose_fosmc", fractional=True, delta=True, network=True):
    from fosmc.controllers.pose_fosmc import PoseFOSMC

    _pose_problem(problem, name)
    runs = problem.scenarios
    c = runs[0].pose_fosmc
    return PoseFOSMC(
        problem.h, **_kinematic(runs, "pose_fosmc"), alpha=c.alpha, A=per_run(runs, "pose_fosmc.A"),
        P1=per_run(runs, "pose_fosmc.P1"), P2=per_run(runs, "pose_fosmc.P2"), Q=per_run(runs, "pose_fosmc.Q"),
        attenuation=per_run(runs, "pose_fosmc.attenuation"), network=pose_network_for(problem) if network else None,
        learning_rate=per_run(runs, "pose_fosmc.network.learning_rate"),
        leakage=per_run(runs, "pose_fosmc.network.leakage"), derivative_method=c.derivative.method,
        derivative_initial=c.derivative.initial, derivative_tol=c.derivative.tol, switching=c.switching.kind,
        boundary=per_run(runs, "pose_fosmc.switching.boundary"), fractional=fractional, delta=delta, name=name,
    )


def _pose_fosmc(name: str, summary: str, **ablation) -> ControllerSpec:
    """A registry entry of the pose_fosmc family: all read the `[pose_fosmc]` section."""
    return ControllerSpec(name, summary, lambda problem: _build_pose_fosmc(problem, name=name, **ablation),
                          section="pose_fosmc", gains=PoseFOSMCSettings, task="pose")


register(ControllerSpec("kanayama_pd", "Kanayama's kinematic law with a PD velocity loop: the simple full-pose baseline",
                        _build_kanayama_pd, section="kanayama_pd", gains=KanayamaPDSettings, task="pose"))
register(ControllerSpec("backstepping", "backstepping kinematics into dynamics with computed torque, Fierro & Lewis 1997",
                        _build_backstepping, section="backstepping", gains=BacksteppingSettings, task="pose"))
register(_pose_fosmc("pose_fosmc", "the paper's FO-SMC on the velocity layer of Kanayama's law: fosmc's extension"))
register(_pose_fosmc("pose_fosmc_delta0", "pose_fosmc with Δ = 0 (no H∞ term Qζ + r/(2π²)): the paper's ablation "
                     "in full pose", delta=False))
register(_pose_fosmc("pose_fosmc_integer", "pose_fosmc with an integer-order surface r = e_ν + Aζ", fractional=False))
register(_pose_fosmc("pose_fosmc_no_nn", "pose_fosmc without the RBF network (Ĥ ≡ 0)", network=False))
register(_pose_fosmc("pose_fosmc_delta0_matched",
                     "pose_fosmc without Δ's Qζ but with its r/(2π²): Δ = 0 at equal gain on r", delta="matched"))

load_plugins()
