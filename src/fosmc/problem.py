"""From validated scenarios to the numeric objects a simulation needs, for a batch of runs.

One scenario is one run; a list of B scenarios is one batch, simulated together along the
batch axis. Numeric values (robot parameters, mismatch, friction, gains, disturbance
amplitudes, initial errors, noise levels, torque limits, seeds) may differ run by run.
What fixes the structure of the computation must be the same in every run of a batch: the
fields the schema marks structural (:func:`fosmc.config.structural_paths`: the time grid and
integrator, the reference, the controllers' structural options, ...) and the kinds of
disturbance terms; :func:`batch_key` groups scenarios accordingly.

Randomness is seeded per run from ``scenario.seed`` and a fixed stream number, so a run
sees the same noise whichever batch, chunk or worker it lands in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fosmc.config import Scenario, get_path, per_run, structural_fields, structural_paths
from fosmc.disturbances import (
    BandLimitedNoise,
    Decaying,
    Disturbance,
    Mismatch,
    PoseSensorNoise,
    SensorNoise,
    Sinusoid,
    Step,
    Sum,
)
from fosmc.integrators import Integrator, make_integrator
from fosmc.robot import ChartY, DifferentialDrive, RobotParams
from fosmc.trajectories import PRESETS, ConstantReference, Reference, SinusoidalReference, WaypointReference

__all__ = ["Problem", "build_reference", "build_path", "check_reference", "batch_key", "robots", "run_seed",
           "STRUCTURAL_PATHS"]


def __getattr__(name: str):
    # STRUCTURAL_PATHS stays importable; it is computed, since plug-in gain sections add to it.
    if name == "STRUCTURAL_PATHS":
        return structural_paths()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# Stream numbers of the per-run random generators.
_STREAM_SENSOR = 1
_STREAM_DISTURBANCE = 2


def run_seed(seed: int, stream: int, index: int = 0) -> int:
    """A 63-bit seed for one random stream of one run, from the run's scenario seed."""
    return int(np.random.SeedSequence([int(seed), stream, index]).generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def batch_key(scenario: Scenario) -> tuple:
    """Scenarios with equal keys can be simulated in one batch (the structure agrees)."""
    # Per term: its kind and the fields a batch must share (step times, noise band and size).
    terms = tuple(
        (term.kind,) + tuple(getattr(term, field) for field in structural_fields(type(term)))
        for term in scenario.disturbance.terms
    )
    values = tuple(repr(get_path(scenario, p)) for p in structural_paths())
    random = "random" in (scenario.controller.network.layout, scenario.pose_fosmc.network.layout)
    random_centres = scenario.seed if random else None
    return values + (terms, scenario.actuator.torque_limit is None, random_centres)


def robots(scenarios: Sequence[Scenario]) -> tuple[RobotParams, RobotParams]:
    """The nominal robot the controllers know and the true robot of the plant, batched over runs.

    Parameters
    ----------
    scenarios : sequence of Scenario
        B runs; they must share ``friction.smoothing`` (structural).

    Returns
    -------
    nominal : RobotParams
        ``[robot]``, each field a (B,) array.
    true : RobotParams
        The nominal robot × (1 + ``[mismatch]``), with the friction of ``[friction]``.
    """
    col = lambda path: per_run(scenarios, path)  # noqa: E731
    nominal = RobotParams(
        mass=col("robot.mass"), inertia=col("robot.inertia"), wheel_radius=col("robot.wheel_radius"),
        half_axle=col("robot.half_axle"), com_offset=col("robot.com_offset"),
    )
    mismatch = Mismatch(mass=col("mismatch.mass"), inertia=col("mismatch.inertia"),
                        wheel_radius=col("mismatch.wheel_radius"))
    true = mismatch.apply(nominal).replace(
        viscous_v=col("friction.viscous_v"), viscous_omega=col("friction.viscous_omega"),
        coulomb_v=col("friction.coulomb_v"), coulomb_omega=col("friction.coulomb_omega"),
        coulomb_smoothing=scenarios[0].friction.smoothing,
    )
    return nominal, true


def build_reference(settings) -> Reference:
    """The :class:`~fosmc.trajectories.Reference` a ``[reference]`` table describes.

    The shipped references are immutable and memoise their costly results (x_d, the chart
    check), so equal tables get the same object: repeated runs of one scenario, and the
    chunks of a study, pay for those once per process.
    """
    key = settings.model_dump_json()
    reference = _REFERENCES.get(key)
    if reference is None:
        if len(_REFERENCES) >= 32:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        reference = _REFERENCES[key] = _new_reference(settings)
    return reference


#: References built by :func:`build_reference`, by their table's JSON (the oldest dropped first).
_REFERENCES: dict[str, Reference] = {}


def _new_reference(settings) -> Reference:
    if settings.kind in PRESETS:
        return PRESETS[settings.kind]()
    if settings.kind == "waypoints":
        w = settings.waypoints
        return WaypointReference(w.times, w.y, w.theta, boundary=w.boundary)
    y, th = settings.y, settings.theta
    if settings.kind == "constant":
        return ConstantReference(y.offset, th.offset)
    phase = lambda hs: hs.phase if hs.phase is not None else [0.0] * len(hs.amplitude)  # noqa: E731
    return SinusoidalReference(
        y_offset=y.offset, y_amplitudes=y.amplitude, y_frequencies=y.frequency, y_phases=phase(y),
        theta_offset=th.offset, theta_amplitudes=th.amplitude, theta_frequencies=th.frequency, theta_phases=phase(th),
    )


def build_path(settings):
    """The :class:`~fosmc.paths.PlanePath` a ``[reference.path]`` table describes (memoised as
    :func:`build_reference` memoises: a path keeps its heading table)."""
    from fosmc.paths import PATHS

    key = "path:" + settings.model_dump_json()
    path = _REFERENCES.get(key)
    if path is None:
        if len(_REFERENCES) >= 32:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        params = settings.model_dump(exclude={"kind", "file"})
        path = _REFERENCES[key] = PATHS[settings.kind](**params)
    return path


#: How :func:`fosmc.paths.feasibility` names each limit, as the scenario does.
_LIMIT_NAMES = {"torque_limit": "actuator.torque_limit", "grip": "plant.wheel_friction",
                **{name: f"reference.limits.{name}" for name in ("max_speed", "max_yaw_rate", "max_acceleration",
                                                                  "max_yaw_acceleration", "max_wheel_speed",
                                                                  "torque_margin", "min_speed", "allow_reverse")}}


def _check_path(path, first: Scenario, true: RobotParams) -> None:
    """The path against what the robot (the true one: its payload and friction) and its floor allow."""
    from fosmc.paths import DriveLimits, check_feasible

    limits = first.reference.limits
    given = {} if limits is None else limits.model_dump()
    check_feasible(path, first.time.final, true,
                   DriveLimits(**given, torque_limit=first.actuator.torque_limit, grip=first.plant.wheel_friction,
                               caster_share=first.plant.caster_share), h=first.time.step, names=_LIMIT_NAMES)


def check_reference(scenario: Scenario) -> None:
    """The reference of one scenario against what its task needs, as :meth:`Problem.from_scenarios`
    checks it: the chart's margin from sin Θ = 0, or a plane path's feasibility for the true robot.

    Raises
    ------
    ValueError
        :class:`~fosmc.trajectories.SingularReferenceError` or :class:`~fosmc.paths.InfeasiblePathError`.
    """
    if scenario.reference.task == "pose":
        _check_path(build_path(scenario.reference.path), scenario, robots([scenario])[1])
    else:
        build_reference(scenario.reference).check_chart(scenario.time.final, min_abs_sin=scenario.reference.min_abs_sin)


def _pose_start(path, runs: Sequence[Scenario]) -> np.ndarray:
    """x(0) of every run: the path's start pose plus ``initial.offset``, moving at ``initial.velocity``."""
    s = path.sample(0.0)
    start = np.array([s.p[0, 0, 0], s.p[0, 0, 1], s.theta[0], 0.0, 0.0])
    x0 = np.repeat(start[None], len(runs), axis=0)
    x0[:, :3] += per_run(runs, "initial.offset")
    x0[:, 3:] = per_run(runs, "initial.velocity")
    return x0


def _build_disturbance(runs: Sequence[Scenario]) -> Disturbance | None:
    terms = []
    for k, first in enumerate(runs[0].disturbance.terms):
        column = [r.disturbance.terms[k] for r in runs]
        stack = lambda field: np.array([getattr(t, field) for t in column], dtype=float)  # noqa: E731
        if first.kind == "sinusoid":
            terms.append(Sinusoid(stack("amplitude"), stack("frequency"), stack("phase")))
        elif first.kind == "step":
            starts, stops = sorted({t.start for t in column}), sorted({t.stop for t in column}, key=str)
            if len(starts) > 1 or len(stops) > 1:
                raise ValueError(f"`disturbance.terms.{k}.start` and `.stop` must be the same in every run of a batch, "
                                 f"got starts {starts} and stops {stops}; group runs with fosmc.problem.batch_key")
            terms.append(Step(stack("amplitude"), first.start, first.stop))
        elif first.kind == "noise":
            cutoffs = sorted({t.cutoff for t in column})
            if len(cutoffs) > 1:
                raise ValueError(f"`disturbance.terms.{k}.cutoff` must be the same in every run of a batch, got "
                                 f"{cutoffs}; group runs with fosmc.problem.batch_key")
            seeds = np.array([run_seed(r.seed, _STREAM_DISTURBANCE, k) for r in runs], dtype=np.int64)
            terms.append(BandLimitedNoise(stack("std"), first.cutoff, seeds, components=first.components))
        elif first.kind == "decaying":
            terms.append(Decaying(stack("amplitude"), stack("rate")[:, None] * np.ones(3), stack("frequency"), stack("phase")))
        else:  # pragma: no cover - the schema admits no other kind
            raise ValueError(f"unknown disturbance kind {first.kind!r}")
    if not terms:
        return None
    return terms[0] if len(terms) == 1 else Sum(terms)


def _runs(scenarios) -> tuple[Scenario, ...]:
    """The scenarios of a batch: a Scenario, a sequence of them, or a shipped name / TOML path (loaded)."""
    import os

    from fosmc.config import load_scenario

    if isinstance(scenarios, Scenario):
        return (scenarios,)
    if isinstance(scenarios, (str, os.PathLike)):  # "paper", "my.toml": as Tracker.from_scenario takes them
        return (load_scenario(scenarios),)
    try:
        runs = tuple(scenarios)
    except TypeError:
        raise TypeError(f"`scenario` must be a Scenario, a sequence of Scenarios, a shipped scenario name or a TOML "
                        f"path, got {type(scenarios).__name__}") from None
    if not runs:
        raise ValueError("`scenarios` must hold at least one scenario")
    for i, run in enumerate(runs):
        if not isinstance(run, Scenario):
            raise TypeError(f"`scenario` {i} of the batch must be a Scenario (fosmc.load_scenario makes one), got "
                            f"{type(run).__name__}")
    return runs


@dataclass(frozen=True)
class Problem:
    """Everything numeric that B scenarios describe, ready for :func:`fosmc.simulation.simulate`.

    Attributes
    ----------
    scenarios : tuple of Scenario
        The B runs.
    plant : DifferentialDrive
        The true robot (nominal × (1 + mismatch), with friction), batched.
    nominal : RobotParams
        The robot the controllers know, batched.
    chart : ChartY
        The nominal chart: turns controller outputs into wheel torques τ = (TᵀB)⁻¹ u (its
        r_w/2 and 1/R serve the pose task's τ = (r_w/2)[F ± M/R] too).
    reference : Reference or PlanePath
        χ_d(t) with its derivatives; for the pose task the plane path (:mod:`fosmc.paths`).
    disturbance : Disturbance or None
        τ_d(t) in q-coordinates.
    sensor : SensorNoise or None
        Measurement noise on χ and χ̇.
    x0 : (B, 5) array
        Initial plant state.
    torque_limit : (B, 1) array or None
        Symmetric wheel-torque limit in N·m.
    max_error : (B, 2) array
        Divergence bound on |χ̄|.
    min_abs_sin : float
        Stop a run whose |sin Θ| falls below this.
    integrator : Integrator
    h : float
        Control period.
    n_steps : int
        Number of control periods to the final time.
    task : str
        "chart" (the paper's χ = [y, Θ]) or "pose" (a plane path, ``reference.kind = "path"``).
    """

    scenarios: tuple
    plant: DifferentialDrive
    nominal: RobotParams
    chart: ChartY
    reference: Reference
    disturbance: Disturbance | None
    sensor: SensorNoise | None
    x0: np.ndarray
    torque_limit: np.ndarray | None
    max_error: np.ndarray
    min_abs_sin: float
    integrator: Integrator
    h: float
    n_steps: int
    task: str = "chart"

    @property
    def batch_size(self) -> int:
        return len(self.scenarios)

    @classmethod
    def from_scenarios(cls, scenarios: Scenario | Sequence[Scenario], *, reference: Reference | None = None) -> "Problem":
        """Compile one scenario or a batch of them (see the module docstring).

        ``scenarios`` is a :class:`~fosmc.config.Scenario`, a sequence of them, or a shipped
        scenario's name or a TOML path (loaded with :func:`fosmc.config.load_scenario`).

        ``reference`` replaces the scenario's ``[reference]`` with a trajectory of your own
        (any :class:`~fosmc.trajectories.Reference`); it is checked against the chart on the
        horizon like a configured one.
        """
        runs = _runs(scenarios)
        keys = {batch_key(r) for r in runs}
        if len(keys) > 1:
            first = runs[0]
            for path in structural_paths():
                for i, r in enumerate(runs):
                    if get_path(r, path) != get_path(first, path):
                        raise ValueError(
                            f"`{path}` must be the same in every run of a batch, got {get_path(first, path)!r} in run 0 "
                            f"and {get_path(r, path)!r} in run {i}; group runs with fosmc.problem.batch_key"
                        )
            raise ValueError("the runs of a batch must have the same disturbance terms (kinds, step times, noise "
                             "band), torque-limit presence and, with random RBF centres, seed; group runs with "
                             "fosmc.problem.batch_key")
        first = runs[0]
        col = lambda path: per_run(runs, path)  # noqa: E731

        nominal, true = robots(runs)
        if first.reference.task == "pose":
            return cls._pose(runs, nominal, true, reference)
        reference = build_reference(first.reference) if reference is None else reference
        reference.check_chart(first.time.final, min_abs_sin=first.reference.min_abs_sin)

        # Initial state: χ(0) = χ_d(0) − χ̄(0), χ̇(0) = χ̇_d(0) − χ̄̇(0).
        ref0 = reference.sample(0.0)
        chi0 = ref0.chi - col("initial.error")
        chi_dot0 = ref0.chi_dot - col("initial.error_rate")
        chart = ChartY(nominal, min_abs_sin=first.stop.min_abs_sin)  # to_state is geometry only
        try:
            x0 = chart.to_state(chi0, chi_dot0, col("initial.x"))
        except ValueError as exc:
            raise ValueError(f"`initial.error` puts the robot in the chart's singular band: {exc}") from None

        noise_chi, noise_rate = col("sensor.noise_chi"), col("sensor.noise_chi_dot")
        sensor = None
        if np.any(noise_chi) or np.any(noise_rate):
            seeds = np.array([run_seed(r.seed, _STREAM_SENSOR) for r in runs], dtype=np.int64)
            sensor = SensorNoise(noise_chi, noise_rate, seeds)

        limits = [r.actuator.torque_limit for r in runs]
        torque_limit = None if limits[0] is None else np.array(limits, dtype=float)[:, None]

        t = first.time
        integrator = (make_integrator("rk4", substeps=t.substeps) if t.integrator == "rk4"
                      else make_integrator("rk45", rtol=t.rtol, atol=t.atol))
        return cls(
            scenarios=runs,
            plant=DifferentialDrive(true),
            nominal=nominal,
            chart=chart,
            reference=reference,
            disturbance=_build_disturbance(runs),
            sensor=sensor,
            x0=x0,
            torque_limit=torque_limit,
            max_error=col("stop.max_error"),
            min_abs_sin=first.stop.min_abs_sin,
            integrator=integrator,
            h=t.step,
            n_steps=t.n_steps,
        )

    @classmethod
    def _pose(cls, runs, nominal: RobotParams, true: RobotParams, path=None) -> "Problem":
        """The pose task's problem: a plane path (``reference.kind = "path"``, or ``path`` given)."""
        from fosmc.paths import PlanePath

        first = runs[0]
        col = lambda name: per_run(runs, name)  # noqa: E731
        if path is None:
            path = build_path(first.reference.path)
        elif not isinstance(path, PlanePath):
            raise ValueError(f"a pose scenario (reference.kind = 'path') takes a fosmc.paths.PlanePath as `reference`, "
                             f"got {type(path).__name__}")
        _check_path(path, first, true)
        sensor = None
        noise_pose, noise_nu = col("sensor.noise_pose"), col("sensor.noise_nu")
        if np.any(noise_pose) or np.any(noise_nu):
            seeds = np.array([run_seed(r.seed, _STREAM_SENSOR) for r in runs], dtype=np.int64)
            sensor = PoseSensorNoise(noise_pose, noise_nu, seeds)
        limits = [r.actuator.torque_limit for r in runs]
        t = first.time
        integrator = (make_integrator("rk4", substeps=t.substeps) if t.integrator == "rk4"
                      else make_integrator("rk45", rtol=t.rtol, atol=t.atol))
        return cls(
            scenarios=runs,
            plant=DifferentialDrive(true),
            nominal=nominal,
            chart=ChartY(nominal, min_abs_sin=first.stop.min_abs_sin),
            reference=path,
            disturbance=_build_disturbance(runs),
            sensor=sensor,
            x0=_pose_start(path, runs),
            torque_limit=None if limits[0] is None else np.array(limits, dtype=float)[:, None],
            max_error=col("stop.max_error"),
            min_abs_sin=first.stop.min_abs_sin,
            integrator=integrator,
            h=t.step,
            n_steps=t.n_steps,
            task="pose",
        )
