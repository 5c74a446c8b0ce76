"""The robot and fosmc's controllers as python-control I/O systems, and the linearised error
dynamics about a reference.

=========================  ====================================================================
``plant(scenario)``         the true robot (2.1) as a continuous ``control.NonlinearIOSystem``:
                            states x, y, Θ, v, ω (m, m, rad, m/s, rad/s), inputs τ_R, τ_L (N·m),
                            outputs x, y, Θ, ẏ, Θ̇ (the chart measurement χ, χ̇ and x), with the
                            scenario's disturbance τ_d(t); on a plane path (the full-pose task,
                            ``reference.kind = "path"``) outputs x, y, Θ, v, ω, the pose
                            controllers' measurement
``plant(scenario, dt=h)``   the same robot sampled with a zero-order hold: one step is RK4 over
                            [t_n, t_n + h) with τ held, exactly the plant step of ``simulate``
``controller(scenario, n)``  any registered controller of the scenario's task as a discrete-time
                            system (dt = h): inputs y, Θ, ẏ, Θ̇ (a plane path: x, y, Θ, v, ω),
                            outputs τ_R, τ_L (after the torque limit)
``closed_loop(scenario, n)``  the two joined by ``control.interconnect``
``error_dynamics(s, t)``    (A, B) of the error χ̄ = χ_d − χ linearised about the reference at t
``error_system(scenario)``  those error dynamics as a nonlinear system, for ``control.linearize``
                            (the chart only)
=========================  ====================================================================

Round trip. ``control.input_output_response(closed_loop(s, name), T)`` on T = n h reproduces
``fosmc.simulate(s, name)`` to rounding (``tests/test_interop_control.py``): the same
controller arithmetic, the same torque map and limit (the chart's (TᵀB)⁻¹ at the measured
heading, or the pose task's τ = (r_w/2)[F + M/R, F − M/R]), the same RK4 and τ_d. A controller
of the other task (``controller("circle", "proposed")``) is refused with a message naming
``controller``. python-control joins systems of one time base only, so the loop uses the
sampled plant; the continuous one serves analysis (``control.linearize``,
``control.find_eqpt``, open-loop responses). Not modelled here: sensor noise (the systems see the true state) and the stop rules.

The controller's state. A fosmc controller's state (the fractional derivative's memory, the
network weights, …) is an object, not a vector of floats, so it lives *outside*
python-control's state vector: the system's one state is the sample index n. Its output at
(n, measurement) is computed on a copy of the state after sample n − 1 (``state.copy()``, the
controller contract's checkpoint), and the update to n + 1 keeps that copy. python-control
evaluates outputs several times per sample while it settles an interconnection (with other
inputs first); those evaluations change nothing. The consequence: a simulation must start at
n = 0 (the state is built from the first measurement there, as ``simulate`` does) and move
forward one sample at a time — asking for an earlier sample than the last one raises.

Error dynamics. With the nominal model the controllers know (friction and τ_d are unknown to
them) and the chart dynamics (2.6) solved for χ̈::

    ÿ = s² u₁ / m + Θ̇ ẏ c / s + d s Θ̇²,      Θ̈ = (u₂ − m d Θ̇ ẏ / s) / I,     s, c = sin Θ, cos Θ

(u = Tᵀ B τ, the controllers' output), the error e = [χ̄, χ̄̇] obeys ė = [χ̄̇, χ̈_d − χ̈]; about
e = 0 with the feed-forward u_ff(t) that makes the reference exact::

    A = [[0, I], [∂χ̈/∂χ, ∂χ̈/∂χ̇]],      B = [[0], [−∂χ̈/∂u]]

(``input="tau"``: the input is τ instead, through Tᵀ B(Θ)). This is what an LQR design on the
error uses.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.1)–(2.6).
.. [2] python-control documentation, "Nonlinear system models" and "Interconnected I/O systems"
   (``NonlinearIOSystem``, ``interconnect``, ``input_output_response``, ``linearize``).
.. [3] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389 (the pose
   controllers' measurement and torque map, :mod:`fosmc.kernels.pose`).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from fosmc.config import Scenario, load_scenario
from fosmc.controllers import Controller, Measurement, build_controller
from fosmc.kernels import chart as _chart
from fosmc.kernels import plant as _kp
from fosmc.kernels import pose as _pose
from fosmc.pose import PathTable, PoseMeasurement
from fosmc.problem import Problem
from fosmc.trajectories import ReferenceTable

__all__ = [
    "PLANT_STATES", "PLANT_INPUTS", "PLANT_OUTPUTS", "POSE_OUTPUTS", "ERROR_STATES", "outputs_of",
    "plant", "controller", "closed_loop", "initial_state", "error_dynamics", "error_system", "feedforward",
]

#: Names of the plant's states, inputs and outputs (SI units: m, rad, m/s, rad/s, N·m).
PLANT_STATES = ("x", "y", "theta", "v", "omega")
PLANT_INPUTS = ("tau_R", "tau_L")
PLANT_OUTPUTS = ("x", "y", "theta", "y_dot", "theta_dot")
#: The plant's outputs on a plane path (the pose controllers' measurement: the pose and ν = [v, ω]).
POSE_OUTPUTS = ("x", "y", "theta", "v", "omega")
#: The error state e = [χ̄, χ̄̇] (m, rad, m/s, rad/s).
ERROR_STATES = ("error_y", "error_theta", "error_rate_y", "error_rate_theta")
_MEASUREMENT = PLANT_OUTPUTS[1:]


def _problem(scenario: str | Scenario) -> Problem:
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return Problem.from_scenarios(scn)


# ---------------------------------------------------------------------------- the plant
def _outputs(x: np.ndarray) -> np.ndarray:
    """[x, y, Θ, ẏ, Θ̇] of a state (5,): ẏ = v sin Θ (2.4)."""
    return np.array([x[0], x[1], x[2], x[3] * math.sin(x[2]), x[4]])


def _pose_outputs(x: np.ndarray) -> np.ndarray:
    """[x, y, Θ, v, ω] of a state (5,): the state itself."""
    return np.array(x, dtype=float).reshape(5)


def outputs_of(scenario: str | Scenario) -> tuple[str, ...]:
    """The plant's output names for a scenario: :data:`PLANT_OUTPUTS` on the chart, :data:`POSE_OUTPUTS` on a plane path."""
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return POSE_OUTPUTS if scn.reference.task == "pose" else PLANT_OUTPUTS


def plant(scenario: str | Scenario, *, dt: float | None = None, disturbance: bool = True,
          name: str = "plant") -> ct.NonlinearIOSystem:
    """The scenario's true robot as a python-control system.

    Parameters
    ----------
    scenario : str or Scenario
        A shipped name, a TOML path or a Scenario (one run).
    dt : float, optional
        None: the continuous system ẋ = f(t, x, τ). ``h`` (the scenario's ``time.step``): the
        robot sampled under a zero-order hold, one step being the scenario's RK4 over a control
        period (``time.substeps`` steps), as ``simulate`` integrates it.
    disturbance : bool
        Include the scenario's τ_d(t) (default) or leave it out.
    name : str
        The system's name in an interconnection.

    Returns
    -------
    control.NonlinearIOSystem
        States :data:`PLANT_STATES`, inputs :data:`PLANT_INPUTS`, outputs :data:`PLANT_OUTPUTS`
        (a plane path: :data:`POSE_OUTPUTS`).
    """
    problem = _problem(scenario)
    d = problem.disturbance if disturbance else None
    pose = problem.task == "pose"
    outputs = POSE_OUTPUTS if pose else PLANT_OUTPUTS
    common = dict(states=list(PLANT_STATES), inputs=list(PLANT_INPUTS), outputs=list(outputs), name=name)
    measure = _pose_outputs if pose else _outputs
    out = lambda t, x, u, params=None: measure(x)  # noqa: E731
    if dt is None:
        rhs = problem.plant.rhs

        def update(t, x, u, params=None):
            dist = None if d is None else np.asarray(d(t), dtype=float).reshape(1, 3)
            return rhs(t, np.asarray(x, dtype=float).reshape(1, 5), np.asarray(u, dtype=float).reshape(1, 2), dist)[0]

        return ct.NonlinearIOSystem(update, out, dt=0, **common)

    h = problem.h
    if not (isinstance(dt, (int, float)) and abs(dt - h) <= 1e-12 * h):
        raise ValueError(f"`dt` must be None (continuous) or the scenario's control period {h!r} s, got {dt!r}")
    if problem.scenarios[0].time.integrator != "rk4":
        raise ValueError("the sampled plant steps RK4: the scenario's `time.integrator` must be 'rk4', got "
                         f"{problem.scenarios[0].time.integrator!r}")
    S = problem.integrator.substeps
    pp = problem.plant.kernel_constants(1)
    half = 0.5 * (h / S)
    stage = (2 * np.arange(S)[:, None] + np.arange(3)).reshape(-1)  # stage times q δ of each substep

    def step(t, x, u, params=None):
        n = round(t / h)
        if abs(t - n * h) > 1e-9 * h:
            raise ValueError(f"the sampled plant steps on t = n h; got t = {t!r} s")
        X = np.array(x, dtype=float).reshape(1, 5)
        tau = np.ascontiguousarray(np.asarray(u, dtype=float).reshape(1, 2))
        if d is None:
            dist = np.zeros((1, 3 * S, 3))
        else:
            # the stage times as simulate tabulates them: t_n + q δ, and t_{n+1} = (n + 1) h itself
            times = np.append(n * h + np.arange(2 * S) * half, (n + 1) * h)
            dist = np.ascontiguousarray(np.asarray(d.sample_grid(times))[stage, 0][None])
        _kp.rk4_batch(X, tau, pp, dist, d is not None, h, S)
        return X[0]

    return ct.NonlinearIOSystem(step, out, dt=h, **common)


# ---------------------------------------------------------------------------- the controller
class _SampledController:
    """A fosmc controller behind python-control's (t, x, u) calls; its state object is kept here
    and advanced once per sample (see the module docstring). The chart's measurement and torque
    map; :class:`_SampledPoseController` the pose task's."""

    inputs = _MEASUREMENT

    def __init__(self, ctrl: Controller, problem: Problem) -> None:
        self.ctrl, self.problem, self.h = ctrl, problem, problem.h
        self.table = self._table(problem)
        half_rw, inv_R = problem.chart.torque_constants(1)
        self.half_rw, self.inv_R = half_rw, inv_R
        self.limit = np.full(1, np.inf) if problem.torque_limit is None else problem.torque_limit[:, 0].copy()
        self.has_limit = problem.torque_limit is not None
        self.state, self.n = None, -1  # the state after sample n (n = −1: nothing yet)
        self._trial: dict = {}

    # ---- the task's part
    @staticmethod
    def _table(problem: Problem):
        return ReferenceTable(problem.reference, problem.h)

    def _reference(self, n: int):
        return self.table.sample(n).batched(1)

    def _measurement(self, y: np.ndarray):
        """The controller's measurement of the inputs y, or None where it cannot act (non-finite, or
        python-control's first all-zero guess while it settles an interconnection: a heading in the
        chart's singular band)."""
        if not (np.all(np.isfinite(y)) and abs(math.sin(y[1])) >= self.problem.min_abs_sin):
            return None
        return Measurement(np.array([[y[0], y[1]]]), np.array([[y[2], y[3]]]))

    def _first(self, measurement):
        return Measurement(measurement.chi.copy(), measurement.chi_dot.copy())

    def _torques(self, measurement, u: np.ndarray) -> np.ndarray:
        tau_cmd, tau = np.empty((1, 2)), np.empty((1, 2))
        _chart.actuate_rows(np.ascontiguousarray(measurement.chi[:, 1]), u, self.half_rw, self.inv_R, self.limit,
                            self.has_limit, tau_cmd, tau)
        return tau

    # ---- the sample bookkeeping
    def _sample(self, t, x) -> int:
        n = int(round(float(np.asarray(x).reshape(-1)[0])))
        if abs(t - n * self.h) > 0.25 * self.h:
            raise ValueError(f"the controller's sample index n = {n} does not match t = {t!r} s (t = n h, h = {self.h!r} s)")
        if n not in (0, self.n + 1):
            raise ValueError(f"the controller's memory is held outside python-control's state vector and moves "
                             f"forward one sample at a time: it is at sample {self.n}, asked for sample {n}; "
                             "start a new simulation at sample 0")
        return n

    def _compute(self, n: int, u: np.ndarray):
        key = (n, np.asarray(u, dtype=float).tobytes())
        hit = self._trial.get(key)
        if hit is not None:
            return hit
        measurement = self._measurement(np.asarray(u, dtype=float).reshape(len(self.inputs)))
        if measurement is None:
            # no controller step, and a finite placeholder (a NaN would never compare equal, and
            # python-control would report an algebraic loop)
            hit = (np.zeros(2), None)
        else:
            ref = self._reference(n)
            with np.errstate(all="ignore"):
                state = self.ctrl.init(1, self._first(measurement), ref) if n == 0 else self.state.copy()
                u_task, state = self.ctrl.step(n * self.h, measurement, ref, state)
            hit = (self._torques(measurement, np.ascontiguousarray(u_task, dtype=np.float64))[0].copy(), state)
        if len(self._trial) > 8:
            self._trial.clear()
        self._trial[key] = hit
        return hit

    def output(self, t, x, u, params=None):
        return self._compute(self._sample(t, x), u)[0]

    def update(self, t, x, u, params=None):
        n = self._sample(t, x)
        tau, state = self._compute(n, u)
        if state is None:
            raise ValueError(f"the controller got the measurement {np.asarray(u).tolist()} at sample {n}: "
                             "non-finite or a heading in the chart's singular band")
        self.state, self.n = state, n
        self._trial.clear()
        return np.array([n + 1.0])


class _SampledPoseController(_SampledController):
    """The same for a pose controller on a plane path: inputs x, y, Θ, v, ω; u = [F, M] and
    τ = sat((r_w/2)[F + M/R, F − M/R]) (:func:`fosmc.kernels.pose.torque_batch`)."""

    inputs = POSE_OUTPUTS

    @staticmethod
    def _table(problem: Problem):
        return PathTable(problem.reference, problem.h)

    def _reference(self, n: int):
        return self.table.sample(n)

    def _measurement(self, y: np.ndarray):
        if not np.all(np.isfinite(y)):
            return None
        return PoseMeasurement(np.array([y[:3]]), np.array([y[3:]]))

    def _first(self, measurement):
        return PoseMeasurement(measurement.pose.copy(), measurement.nu.copy())

    def _torques(self, measurement, u: np.ndarray) -> np.ndarray:
        tau_cmd, tau = np.empty((1, 2)), np.empty((1, 2))
        _pose.torque_batch(u, self.half_rw, self.inv_R, self.limit, self.has_limit, tau_cmd, tau)
        return tau


def controller(scenario: str | Scenario, name: str | None = None, *, sysname: str = "controller") -> ct.NonlinearIOSystem:
    """A registered controller as a discrete-time python-control system (dt = h).

    Parameters
    ----------
    scenario : str or Scenario
        Its gains, nominal robot, reference, control period and torque limit.
    name : str, optional
        A registered controller (default: the scenario's first ``controllers`` entry).
    sysname : str
        The system's name in an interconnection.

    Returns
    -------
    control.NonlinearIOSystem
        State ``sample`` (the index n; the controller's own state is kept outside, see the
        module docstring; start it at 0), inputs ``y, theta, y_dot, theta_dot`` (m, rad, m/s,
        rad/s; a plane path: ``x, y, theta, v, omega`` in m, m, rad, m/s, rad/s), outputs
        ``tau_R, tau_L`` (N·m, after the torque limit).

    Raises
    ------
    ValueError
        ``name`` is not registered, or solves the other task than the scenario's (a chart
        controller on a plane path, or the reverse).
    """
    from fosmc.registry import for_task

    problem = _problem(scenario)
    name = name or problem.scenarios[0].controllers[0]
    for_task(name, problem.task, problem.scenarios[0].name)
    ctrl = build_controller(name, problem)
    sampled = (_SampledPoseController if problem.task == "pose" else _SampledController)(ctrl, problem)
    return ct.NonlinearIOSystem(sampled.update, sampled.output, dt=problem.h, states=["sample"],
                                inputs=list(sampled.inputs), outputs=list(PLANT_INPUTS), name=sysname)


def closed_loop(scenario: str | Scenario, name: str | None = None) -> ct.InterconnectedSystem:
    """The sampled plant and the controller joined by signal name (``control.interconnect``).

    No inputs; outputs the plant's :data:`PLANT_OUTPUTS` (a plane path: :data:`POSE_OUTPUTS`)
    and the torques ``tau_R, tau_L``; states the plant's five and the controller's sample
    index. The initial state is ``np.append(problem.x0[0], 0.0)`` (see :func:`initial_state`).
    """
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    ctrl = controller(scn, name)
    robot = plant(scn, dt=scn.time.step)
    signals = list(outputs_of(scn)) + list(PLANT_INPUTS)
    return ct.interconnect([robot, ctrl], inplist=[], outlist=signals, outputs=signals, name=f"{scn.name} closed loop")


def initial_state(scenario: str | Scenario) -> np.ndarray:
    """The closed loop's initial state: the scenario's x(0) (5,) and the sample index 0."""
    return np.append(_problem(scenario).x0[0], 0.0)



# ---------------------------------------------------------------------------- error dynamics
def _chart_problem(scenario: str | Scenario) -> Problem:
    problem = _problem(scenario)
    if problem.task == "pose":
        raise ValueError(f"`scenario` {problem.scenarios[0].name!r} is a plane path (the full-pose task): the "
                         "linearised error dynamics here are the chart's χ̄ = χ_d − χ; linearise the pose plant "
                         "(plant(scenario)) with control.linearize instead")
    return problem


def _nominal(problem: Problem) -> tuple[float, float, float, float, float]:
    p = problem.nominal
    val = lambda v: float(np.asarray(v, dtype=float).reshape(-1)[0])  # noqa: E731
    return val(p.mass), val(p.inertia), val(p.wheel_radius), val(p.half_axle), val(p.com_offset)


def _accel(chi, chi_dot, u, m, inertia, d):
    """χ̈ of the nominal chart dynamics for the χ-space input u (module docstring)."""
    s, c = math.sin(chi[1]), math.cos(chi[1])
    yd, thd = chi_dot
    return np.array([s * s * u[0] / m + thd * yd * c / s + d * s * thd * thd,
                     (u[1] - m * d * thd * yd / s) / inertia])


def _tau_to_u(theta, tau, rw, R):
    """u = Tᵀ B τ = (1/r_w) [(τ_R + τ_L) / sin Θ, R (τ_R − τ_L)]."""
    return np.array([(tau[0] + tau[1]) / (rw * math.sin(theta)), R * (tau[0] - tau[1]) / rw])


def _check_input(input: str) -> None:
    if input not in ("u", "tau"):
        raise ValueError(f"`input` must be 'u' (the controllers' χ-space output) or 'tau' (wheel torques), got {input!r}")


def feedforward(scenario: str | Scenario, t: float, *, input: str = "u") -> np.ndarray:
    """The nominal input that makes the reference exact at time t: u_ff (or τ_ff), shape (2,).

    u_ff = M̄(χ_d) χ̈_d + V̄(χ_d, χ̇_d) χ̇_d with the nominal robot (2.6) (no friction, no τ_d).
    """
    _check_input(input)
    problem = _chart_problem(scenario)
    return _feedforward(problem, float(t), input)


def _feedforward(problem: Problem, t: float, input: str) -> np.ndarray:
    m, inertia, rw, R, d = _nominal(problem)
    ref = problem.reference.sample(t)
    (y, th), (yd, thd), (ydd, thdd) = ref.chi[0], ref.chi_dot[0], ref.chi_ddot[0]
    s, c = math.sin(th), math.cos(th)
    u = np.array([m / (s * s) * (ydd - thd * yd * c / s - d * s * thd * thd), inertia * thdd + m * d * thd * yd / s])
    if input == "u":
        return u
    # τ = (TᵀB)⁻¹ u = (r_w/2) [sin Θ u₁ + u₂/R, sin Θ u₁ − u₂/R]
    return 0.5 * rw * np.array([s * u[0] + u[1] / R, s * u[0] - u[1] / R])


def error_dynamics(scenario: str | Scenario, t: float, *, input: str = "u") -> tuple[np.ndarray, np.ndarray]:
    """The tracking-error dynamics linearised about the reference at time t.

    Parameters
    ----------
    scenario : str or Scenario
        Its nominal robot and reference.
    t : float
        The reference time, s.
    input : {"u", "tau"}
        The input: the controllers' χ-space output u = Tᵀ B τ (default) or the wheel torques τ.

    Returns
    -------
    A : (4, 4) array
        ∂ė/∂e at e = 0, the input at its feed-forward value (:func:`feedforward`); the state
        is :data:`ERROR_STATES`.
    B : (4, 2) array
        ∂ė/∂(input) there.

    References
    ----------
    .. [1] Kumar & Chaudhary 2025, eq. (2.6) (M̄, V̄, Tᵀ B).
    """
    _check_input(input)
    problem = _chart_problem(scenario)
    m, inertia, rw, R, d = _nominal(problem)
    ref = problem.reference.sample(float(t))
    th = ref.chi[0, 1]
    yd, thd = ref.chi_dot[0]
    s, c = math.sin(th), math.cos(th)
    u = _feedforward(problem, float(t), "u")
    md = m * d
    # ∂χ̈/∂χ (y does not enter), ∂χ̈/∂χ̇ and ∂χ̈/∂u of the nominal chart dynamics (module docstring)
    J_chi = np.array([[0.0, 2 * s * c * u[0] / m - thd * yd / (s * s) + d * c * thd * thd],
                      [0.0, md * thd * yd * c / (s * s * inertia)]])
    J_rate = np.array([[thd * c / s, yd * c / s + 2 * d * s * thd],
                       [-md * thd / (s * inertia), -md * yd / (s * inertia)]])
    J_u = np.array([[s * s / m, 0.0], [0.0, 1.0 / inertia]])
    if input == "tau":
        # u = Tᵀ B(Θ) τ: ∂u/∂τ = Tᵀ B, and u₁ = (τ_R + τ_L)/(r_w sin Θ) also moves with Θ
        tau = _feedforward(problem, float(t), "tau")
        TB = np.array([[1 / (rw * s), 1 / (rw * s)], [R / rw, -R / rw]])
        du1_dth = -(tau[0] + tau[1]) * c / (rw * s * s)
        J_chi = J_chi + np.outer(J_u[:, 0], [0.0, du1_dth])
        J_u = J_u @ TB
    A = np.zeros((4, 4))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 0:2] = J_chi  # ė₂ = χ̈_d − χ̈(χ_d − e₁, χ̇_d − e₂): the two minus signs cancel
    A[2:4, 2:4] = J_rate
    B = np.zeros((4, 2))
    B[2:4] = -J_u
    return A, B


def error_system(scenario: str | Scenario, *, input: str = "u", name: str = "error") -> ct.NonlinearIOSystem:
    """The nominal tracking-error dynamics ė = [χ̄̇, χ̈_d(t) − χ̈(χ_d − χ̄, χ̇_d − χ̄̇, input)] as a
    continuous python-control system (states :data:`ERROR_STATES`, inputs ``u_y, u_theta`` or
    ``tau_R, tau_L``, outputs the states): ``control.linearize(sys, 0, feedforward(s, t), t=t)``
    gives :func:`error_dynamics` (to the finite differences' accuracy)."""
    _check_input(input)
    problem = _chart_problem(scenario)
    m, inertia, rw, R, d = _nominal(problem)
    reference = problem.reference

    def update(t, e, v, params=None):
        ref = reference.sample(float(t))
        chi = ref.chi[0] - np.asarray(e[0:2], dtype=float)
        chi_dot = ref.chi_dot[0] - np.asarray(e[2:4], dtype=float)
        u = np.asarray(v, dtype=float) if input == "u" else _tau_to_u(chi[1], v, rw, R)
        return np.concatenate([e[2:4], ref.chi_ddot[0] - _accel(chi, chi_dot, u, m, inertia, d)])

    inputs = ["u_y", "u_theta"] if input == "u" else list(PLANT_INPUTS)
    return ct.NonlinearIOSystem(update, lambda t, e, v, params=None: np.asarray(e, dtype=float), dt=0,
                                states=list(ERROR_STATES), inputs=inputs, outputs=list(ERROR_STATES), name=name)
