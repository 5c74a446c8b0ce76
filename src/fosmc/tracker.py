"""A public one-sample control loop: measurement in, wheel torques out.

:class:`Tracker` runs any fosmc controller one control period at a time, for a plant that
fosmc does not integrate: MuJoCo (:mod:`fosmc.plants.mujoco`), a real robot, a notebook, a
test harness; :class:`PoseTracker` does the same for the full-pose controllers on a plane path
(pose and velocities in, wheel torques out, or the velocity command (v_c, ω_c) for a robot
whose motor drivers take velocities). Each call does what :func:`fosmc.simulation.simulate` does around its plant, in
the same order and with the same arithmetic (:func:`fosmc.loop.control.control_step`, the
control and actuation of the Python-level driver)::

    measurement  χ = [y, Θ], χ̇ = [ẏ, Θ̇]                  (you give them)
    reference    χ_d(t_n), χ̇_d(t_n), χ̈_d(t_n)              (the Tracker samples it)
    control      u = controller.step(t_n, measurement, reference, state)
    actuate      τ = sat((TᵀB)⁻¹ u) with the nominal chart and the torque limit

Driving fosmc's own plant with it (RK4 under zero-order hold) reproduces ``simulate`` to
1e-12 (``tests/test_tracker.py``).

Timing. The controllers' Grünwald–Letnikov derivative and their discrete update law assume
a uniform grid t_n = t₀ + n h. The Tracker therefore counts samples: the n-th call of
:meth:`Tracker.step` is sample n and the controller is given t_n, never the wall-clock time.
The ``t`` you pass is only checked: it must lie within ``jitter`` · h of t_n (default a
quarter period). A late or early sample within that band is used as sample n (its timing
error is the price of a fixed-rate law); outside it — a missed sample, a stalled loop, a
clock that runs at the wrong rate — :class:`TimingError` is raised and nothing changes, so
the caller can stop the robot or :meth:`Tracker.init` again.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (3.1), (3.10), (4.1) (the control law the controllers implement).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from fosmc.controllers import Controller, Measurement, build_controller
from fosmc.loop.control import TorqueMap, control_step, pose_control_step
from fosmc.robot import SINGULAR_SIN_THRESHOLD, ChartY, RobotParams, SingularChartError
from fosmc.trajectories import ReferenceTable

if TYPE_CHECKING:
    from fosmc.config import Scenario
    from fosmc.problem import Problem
    from fosmc.trajectories import Reference

__all__ = ["Tracker", "PoseTracker", "TimingError", "SingularChartError"]


class TimingError(ValueError):
    """``step`` was called at a time that is not the next control sample (within the jitter band)."""


class Tracker:
    """Run a controller one control period at a time: ``step(t, y, Θ, ẏ, Θ̇) -> (τ_R, τ_L)``.

    Parameters
    ----------
    controller : Controller
        A built controller (see :func:`fosmc.controllers.build_controller`); its control
        period must equal ``h``.
    nominal : RobotParams
        The robot the controller knows: the chart τ = (TᵀB)⁻¹ u uses its wheel radius and half axle.
    reference : Reference
        χ_d(t) with its derivatives (:mod:`fosmc.trajectories`).
    h : float
        Control period in s (1e-3 for the shipped scenarios: a 1 kHz loop).
    torque_limit : float or (B,) or (B, 1) array, optional
        Symmetric wheel-torque limit in N·m (None: no limit).
    min_abs_sin : float
        Refuse a measured heading with |sin Θ| below this: the chart χ = [y, Θ] is singular at sin Θ = 0.
    jitter : float
        Accepted timing error of a sample, as a fraction of ``h`` (in [0, 0.5)).

    Attributes
    ----------
    batch : int or None
        Number of runs (robots) since :meth:`init`; None before.
    u, tau_command, tau : (B, 2) arrays
        The last controller output, the torque before the limit and after it.
    state : ControllerState
        The controller's state (NN weights, fractional memory); ``state.copy()`` checkpoints it.

    Examples
    --------
    A 1 kHz loop on a real robot (``read_sensors`` and ``send_torques`` are yours)::

        from fosmc import Tracker
        tracker = Tracker.from_scenario("paper", "proposed")
        y, th, yd, thd = read_sensors()
        tracker.init(y, th, yd, thd)
        for n in itertools.count():
            t = n * tracker.h                 # or your clock, within a quarter period
            tau_r, tau_l = tracker.step(t, y, th, yd, thd)
            send_torques(tau_r, tau_l)
            wait_until_next_tick()
            y, th, yd, thd = read_sensors()
    """

    def __init__(self, controller: Controller, nominal: RobotParams, reference: "Reference", h: float, *,
                 torque_limit=None, min_abs_sin: float = SINGULAR_SIN_THRESHOLD, jitter: float = 0.25) -> None:
        if not isinstance(controller, Controller):
            raise TypeError(f"`controller` must be a Controller, got {type(controller).__name__}")
        if not (isinstance(h, (int, float, np.floating)) and math.isfinite(h) and h > 0):
            raise ValueError(f"`h` must be a positive control period in s, got {h!r}")
        if abs(controller.h - h) > 1e-12 * h:
            raise ValueError(f"`h` = {h!r} s differs from the controller's control period {controller.h!r} s")
        if not (0.0 <= jitter < 0.5):
            raise ValueError(f"`jitter` must lie in [0, 0.5) control periods, got {jitter!r}")
        if not isinstance(nominal, RobotParams):
            raise TypeError(f"`nominal` must be a RobotParams, got {type(nominal).__name__}")
        from fosmc.trajectories import Reference

        if not isinstance(reference, Reference):
            raise TypeError(f"`reference` must be a fosmc.trajectories.Reference (e.g. WaypointReference), got "
                            f"{type(reference).__name__}")
        self.controller, self.nominal, self.reference = controller, nominal, reference
        self.h, self.jitter = float(h), float(jitter)
        self.chart = ChartY(nominal, min_abs_sin=min_abs_sin)
        self.min_abs_sin = float(min_abs_sin)
        if torque_limit is None:
            self._limit_spec = None
        else:
            lim = _numbers("torque_limit", torque_limit, "N·m")
            if lim.ndim > 2 or (lim.ndim == 2 and lim.shape[1] != 1) or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
                raise ValueError(f"`torque_limit` must be positive and finite, a scalar or one value per run, got {torque_limit!r}")
            self._limit_spec = lim.reshape(-1) if lim.ndim else lim
        self.batch: int | None = None
        self.state: Any = None
        self.u = self.tau_command = self.tau = None
        self._scalar = False
        self._n = 0
        self._t0 = 0.0

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_problem(cls, problem: "Problem", controller: str | Controller | None = None, **options) -> "Tracker":
        """A Tracker for a compiled :class:`~fosmc.problem.Problem` (what ``simulate`` runs); a
        :class:`PoseTracker` for a plane path (``reference.kind = "path"``)."""
        if problem.task == "pose" and cls is Tracker:
            return PoseTracker.from_problem(problem, controller, **options)
        if controller is None:
            controller = problem.scenarios[0].controllers[0]
        ctrl = build_controller(controller, problem) if isinstance(controller, str) else controller
        limit = None if problem.torque_limit is None else problem.torque_limit[:, 0]
        options.setdefault("min_abs_sin", problem.min_abs_sin)
        return cls(ctrl, problem.nominal, problem.reference, problem.h, torque_limit=limit, **options)

    @classmethod
    def from_scenario(cls, scenario: "str | Scenario", controller: str | None = None, **options) -> "Tracker":
        """A Tracker for a scenario (a shipped name, a TOML path or a :class:`~fosmc.config.Scenario`).

        ``controller`` is a registry name (default: the scenario's first controller). The
        scenario's robot is the nominal model, its reference, control period, torque limit and
        singular band are used; its plant, disturbance and noise are not (the real robot has its own).
        """
        from fosmc.config import Scenario, load_scenario
        from fosmc.problem import Problem

        scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        return cls.from_problem(Problem.from_scenarios(scn), controller, **options)

    # ------------------------------------------------------------------ the loop
    def init(self, y, theta, y_dot, theta_dot, *, t0: float = 0.0, batch: int | None = None) -> None:
        """Start (or restart) the loop from the first measurement, taken at time ``t0``.

        Parameters
        ----------
        y, theta, y_dot, theta_dot : float or (B,) arrays
            The measured χ = [y, Θ] (m, rad) and χ̇ = [ẏ, Θ̇] (m/s, rad/s) at ``t0``. All four
            have one shape: scalars are one robot (``step`` then takes and returns floats),
            (B,) arrays are B robots.
        t0 : float
            Time of this first sample; sample n is due at t0 + n h.
        batch : int, optional
            The number of robots you mean; given, the shapes must agree with it.

        Notes
        -----
        The first :meth:`step` must then be called at ``t0`` with the same measurement (as
        ``simulate`` does at t = 0): ``init`` builds the controller state, ``step`` controls.
        """
        _check_t0(t0, self.h)
        chi, chi_dot, scalar = self._arrays((y, theta, y_dot, theta_dot), expect=None)
        B = chi.shape[0]
        if batch is not None and batch != B:
            raise ValueError(f"`batch` = {batch!r} but the measurements describe {B} run(s) (shape {np.shape(y)}); "
                             f"pass one scalar or one (B,) array per quantity")
        limit = None
        if self._limit_spec is not None:
            spec = self._limit_spec
            if spec.ndim == 1 and spec.shape[0] not in (1, B):
                raise ValueError(f"`torque_limit` gives {spec.shape[0]} values for {B} run(s)")
            limit = np.ascontiguousarray(np.broadcast_to(spec.reshape(-1, 1) if spec.ndim else spec, (B, 2)))
        self._guard(chi[:, 1])
        self.batch, self._scalar, self._limit = B, scalar, limit
        self._torque = TorqueMap.of(self.chart, B, None if limit is None else limit[:, 0])
        self._n, self._t0 = 0, float(t0)
        # the reference tabulated a few hundred samples ahead by sample_grid, as simulate samples it
        self._table = ReferenceTable(self.reference, self.h, t0=self._t0)
        self.state = self.controller.init(B, Measurement(chi, chi_dot), self._table.sample(0).batched(B))
        self.u = self.tau_command = self.tau = None

    def step(self, t, y, theta, y_dot, theta_dot):
        """One control period: the wheel torques for the measurement taken at ``t``.

        Parameters
        ----------
        t : float
            The sample time in s; must be within ``jitter`` · h of the next sample t₀ + n h.
        y, theta, y_dot, theta_dot : float or (B,) arrays
            The measurement, in the shape given to :meth:`init`.

        Returns
        -------
        (τ_R, τ_L)
            Right and left wheel torques in N·m after the torque limit: floats for one robot
            started with scalars, else two (B,) arrays.

        Raises
        ------
        RuntimeError
            Before :meth:`init`.
        ValueError
            A measurement of the wrong shape or non-finite.
        TimingError
            ``t`` is not the next sample.
        SingularChartError
            A measured heading lies in the chart's singular band |sin Θ| < ``min_abs_sin``.
        """
        if self.batch is None:
            raise RuntimeError("Tracker.step called before Tracker.init: call init(y, Θ, ẏ, Θ̇) with the first "
                               "measurement first")
        values = (y, theta, y_dot, theta_dot)
        if self._scalar and all(type(v) in (float, int) and math.isfinite(v) for v in values):
            # one robot, plain numbers (the hot path of a 1 kHz loop): no numpy validation
            chi, chi_dot = np.array([[float(y), float(theta)]]), np.array([[float(y_dot), float(theta_dot)]])
        else:
            chi, chi_dot, _ = self._arrays(values, expect=self.batch)
        tau = self._step(t, chi, chi_dot, True)  # validated above
        if self._scalar:
            return float(tau[0, 0]), float(tau[0, 1])
        return tau[:, 0].copy(), tau[:, 1].copy()

    def step_arrays(self, t, chi: np.ndarray, chi_dot: np.ndarray, *, check: bool = True) -> np.ndarray:
        """:meth:`step` on (B, 2) arrays χ, χ̇, returning τ (B, 2); ``check=False`` skips the singular guard.

        The fast path for drivers that already hold arrays (the MuJoCo loop, which stops
        a run in the singular band itself, as ``simulate`` does). ``chi`` and ``chi_dot`` may
        be any (B, 2) arrays of numbers; one that is not, or holds NaN or inf, is refused as
        :meth:`step` refuses it, and the controller state is left as it was.
        """
        if self.batch is None:
            raise RuntimeError("Tracker.step called before Tracker.init: call init(y, Θ, ẏ, Θ̇) with the first "
                               "measurement first")
        chi, chi_dot = _numbers("chi", chi), _numbers("chi_dot", chi_dot)
        if chi.shape != (self.batch, 2) or chi_dot.shape != (self.batch, 2):
            raise ValueError(f"`chi` and `chi_dot` must have shape ({self.batch}, 2), got {chi.shape} and {chi_dot.shape}")
        for name, a in (("chi", chi), ("chi_dot", chi_dot)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"`{name}` must be finite, got {a.tolist()!r}; the controller state is unchanged")
        return self._step(t, chi, chi_dot, check)

    def _step(self, t, chi: np.ndarray, chi_dot: np.ndarray, check: bool) -> np.ndarray:
        """:meth:`step_arrays` on validated (B, 2) float arrays."""
        t_n = _due(t, self._t0, self._n, self.h, self.jitter)
        if check:
            self._guard(chi[:, 1])
        ref = self._table.sample(self._n).batched(self.batch)
        u, tau_command, tau, self.state = control_step(self.controller, self.state, t_n, chi, chi_dot, ref,
                                                       self._torque)
        self.u, self.tau_command, self.tau = u, tau_command, tau
        self._n += 1
        return tau

    @property
    def sample(self) -> int:
        """Index n of the next sample (0 right after :meth:`init`)."""
        return self._n

    # ------------------------------------------------------------------ checks
    def _guard(self, theta: np.ndarray) -> None:
        if theta.shape == (1,) and abs(math.sin(theta[0])) >= self.min_abs_sin:
            return  # one robot: the same test without numpy's per-call overhead
        if not np.all(np.abs(np.sin(theta)) >= self.min_abs_sin):
            raise SingularChartError(self.chart.describe_singular(theta) + ": the controller cannot act there "
                                     "(M̄ = diag(m / sin²Θ, I) blows up); steer the robot out of it by other means")

    @staticmethod
    def _arrays(values, expect: int | None):
        columns, scalar = measurement_columns(
            ("y", "theta", "y_dot", "theta_dot"), values, expect,
            shape_hint="; pass y, Θ, ẏ, Θ̇ as four separate arguments, not a [y, Θ] vector",
            count_hint="; a flat [y, Θ] is not two robots: pass y, Θ, ẏ, Θ̇ separately")
        return np.stack(columns[:2], axis=1), np.stack(columns[2:], axis=1), scalar


def measurement_columns(names, values, expect: int | None, *, shape_hint: str = "", count_hint: str = ""):
    """One sample's measurements, one argument per quantity, as (B,) columns; ``(columns, scalar)``.

    Each value is a scalar (one robot) or a (B,) array (B robots), all of one shape, finite, and
    B is ``expect`` when the tracker already runs B robots. Every refusal names the argument.
    """
    arrays = []
    for name, value in zip(names, values):
        arr = _numbers(name, value)
        if arr.ndim > 1:
            raise ValueError(f"`{name}` must be a scalar or a (B,) array (one value per robot), got shape "
                             f"{arr.shape}{shape_hint}")
        arrays.append(arr)
    shapes = {a.shape for a in arrays}
    if len(shapes) > 1:
        listed = ", ".join(f"`{n}`" for n in names)
        raise ValueError(f"{listed} must share one shape (scalars for one robot, (B,) for B robots), got "
                         f"{', '.join(f'{n} {a.shape}' for n, a in zip(names, arrays))}")
    shape = arrays[0].shape
    B = 1 if shape == () else shape[0]
    if B == 0:
        raise ValueError("the measurements are empty arrays: give at least one robot")
    if expect is not None and B != expect:
        raise ValueError(f"the tracker was started for {expect} robot(s) but the measurements describe {B} "
                         f"(shape {shape}){count_hint}")
    for name, a in zip(names, arrays):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"`{name}` must be finite, got {a.tolist()!r}")
    return [np.broadcast_to(a, (B,)) for a in arrays], shape == ()


def _due(t, t0: float, n: int, h: float, jitter: float) -> float:
    """t_n = t₀ + n h, the sample ``t`` must be (within ``jitter`` · h); else :class:`TimingError`."""
    t_n = t0 + n * h
    if not _is_number(t):
        raise ValueError(f"`t` must be the sample time in s (a number), got {type(t).__name__} {t!r:.40}")
    if not abs(t - t_n) <= jitter * h:
        raise TimingError(
            f"`t` = {t!r} s is not sample {n} of the {1 / h:g} Hz loop, due at {t_n!r} s "
            f"(accepted within ±{jitter:g} h = ±{jitter * h:g} s); a missed or stalled sample "
            f"breaks the controller's fixed-rate memory: call init again to restart")
    return t_n


def _check_t0(t0, h: float) -> None:
    if not (_is_number(t0) and math.isfinite(t0)):
        raise ValueError(f"`t0` must be a finite time in s, got {t0!r}")
    if np.spacing(abs(float(t0)) + 1e3 * h) > 1e-3 * h:
        raise ValueError(f"`t0` = {t0!r} s is too large for a {1 / h:g} Hz loop: floats that large are "
                         f"{np.spacing(abs(float(t0))):.3g} s apart, too coarse to tell one sample (h = {h:g} s) "
                         "from the next; count time from a nearer origin (e.g. t0 = 0)")


def _is_number(value) -> bool:
    """An int or float (numpy's too), never a bool: ``True`` is not a time."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _numbers(name: str, value, unit: str = "") -> np.ndarray:
    """``value`` as a float array if it holds ints or floats only; else a ValueError naming ``name``.

    Strings ("0"), booleans (True) and other number types (Decimal, Fraction) are refused,
    not converted: a measurement that arrives as text is a bug upstream, not a value.
    """
    if isinstance(value, (str, bytes, bool, np.bool_)):
        kind = "text" if isinstance(value, (str, bytes)) else "a boolean"
        raise ValueError(f"`{name}` must be a number or an array of numbers{f' in {unit}' if unit else ''}, not "
                         f"{kind}: got {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        arr = None
    if arr is None or arr.dtype.kind not in "iuf":
        raise ValueError(f"`{name}` must be a number or an array of numbers{f' in {unit}' if unit else ''} (ints or "
                         f"floats), got {type(value).__name__} {value!r:.80}")
    return arr.astype(float, copy=False)


class PoseTracker:
    """Run a full-pose controller one control period at a time, for a robot on a plane path.

    ``step(t, x, y, Θ, v, ω) -> (τ_R, τ_L)`` for a robot whose motors take torques;
    ``velocity(t, x, y, Θ, v, ω) -> (v_c, ω_c)`` for one whose motor drivers take velocity
    commands (the ``cmd_vel`` interface of ROS 2's ``diff_drive_controller``: linear.x = v_c,
    angular.z = ω_c): the controller's kinematic layer, Kanayama's ν_c (docs/pose.md). Each
    call is one sample of what :func:`fosmc.simulation.simulate` does around its plant on a
    plane path, with the same arithmetic::

        measurement  the pose [x, y, Θ] and ν = [v, ω]      (you give them)
        reference    the path's row at t_n                  (the tracker tabulates it)
        control      u = [F, M] = controller.step(t_n, measurement, reference, state)
        actuate      τ = sat((r_w/2)[F + M/R, F − M/R]) with the nominal robot and the torque limit

    ``velocity`` runs the same step (the controller's state moves on as in ``step``) and
    returns its ν_c instead of the torques. Timing as :class:`Tracker`: the n-th call is sample
    n, ``t`` must lie within ``jitter`` · h of t₀ + n h (else :class:`TimingError`). No singular
    band: any heading is fine.

    Parameters
    ----------
    controller : Controller
        A built pose controller (task ``"pose"``: ``kanayama_pd``, ``backstepping``, ``pose_fosmc``).
    nominal : RobotParams
        The robot the controller knows: the torque map uses its wheel radius and half axle.
    path : fosmc.paths.PlanePath
        The path to follow.
    h : float
        Control period, s.
    torque_limit : float or (B,) array, optional
        Symmetric wheel-torque limit, N·m.
    jitter : float
        Accepted timing error of a sample, a fraction of h in [0, 0.5).

    Attributes
    ----------
    batch : int or None
        Robots since :meth:`init`.
    u, tau_command, tau, nu_c : (B, 2) arrays
        The last [F, M], the torques before and after the limit, and the velocity command ν_c.
    state : the controller's state

    Examples
    --------
    A 1 kHz loop on a velocity-commanded robot (``read_odometry`` and ``send_cmd_vel`` are yours)::

        from fosmc.tracker import PoseTracker
        tracker = PoseTracker.from_scenario("circle", "pose_fosmc")
        x, y, th, v, w = read_odometry()
        tracker.init(x, y, th, v, w)
        for n in itertools.count():
            v_c, w_c = tracker.velocity(n * tracker.h, x, y, th, v, w)
            send_cmd_vel(v_c, w_c)
            wait_until_next_tick()
            x, y, th, v, w = read_odometry()
    """

    _NAMES = ("x", "y", "theta", "v", "omega")

    def __init__(self, controller: Controller, nominal: RobotParams, path, h: float, *, torque_limit=None,
                 jitter: float = 0.25) -> None:
        from fosmc.paths import PlanePath

        if not isinstance(controller, Controller):
            raise TypeError(f"`controller` must be a Controller, got {type(controller).__name__}")
        if controller.task != "pose":
            raise ValueError(f"`controller` {controller.name!r} solves the {controller.task} task; a PoseTracker runs "
                             "a pose controller (kanayama_pd, backstepping, pose_fosmc)")
        if not isinstance(path, PlanePath):
            raise TypeError(f"`path` must be a fosmc.paths.PlanePath (e.g. Circle), got {type(path).__name__}")
        if not (_is_number(h) and math.isfinite(h) and h > 0):
            raise ValueError(f"`h` must be a positive control period in s, got {h!r}")
        if abs(controller.h - h) > 1e-12 * h:
            raise ValueError(f"`h` = {h!r} s differs from the controller's control period {controller.h!r} s")
        if not (0.0 <= jitter < 0.5):
            raise ValueError(f"`jitter` must lie in [0, 0.5) control periods, got {jitter!r}")
        if not isinstance(nominal, RobotParams):
            raise TypeError(f"`nominal` must be a RobotParams, got {type(nominal).__name__}")
        self.controller, self.nominal, self.path = controller, nominal, path
        self.h, self.jitter = float(h), float(jitter)
        self.chart = ChartY(nominal)  # its r_w/2 and 1/R: the torque constants of the pose map too
        if torque_limit is None:
            self._limit_spec = None
        else:
            lim = _numbers("torque_limit", torque_limit, "N·m").reshape(-1)
            if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
                raise ValueError(f"`torque_limit` must be positive and finite, a scalar or one value per run, got "
                                 f"{torque_limit!r}")
            self._limit_spec = lim
        self.batch: int | None = None
        self.state: Any = None
        self.u = self.tau_command = self.tau = self.nu_c = None
        self._scalar, self._n, self._t0 = False, 0, 0.0

    @classmethod
    def from_problem(cls, problem: "Problem", controller: str | Controller | None = None, **options) -> "PoseTracker":
        """A PoseTracker for a compiled :class:`~fosmc.problem.Problem` of a plane path."""
        if problem.task != "pose":
            raise ValueError("a PoseTracker follows a plane path (reference.kind = 'path'); this scenario's reference "
                             "is the chart's: use Tracker")
        if controller is None:
            controller = problem.scenarios[0].controllers[0]
        ctrl = build_controller(controller, problem) if isinstance(controller, str) else controller
        limit = None if problem.torque_limit is None else problem.torque_limit[:, 0]
        return cls(ctrl, problem.nominal, problem.reference, problem.h, torque_limit=limit, **options)

    @classmethod
    def from_scenario(cls, scenario: "str | Scenario", controller: str | None = None, **options) -> "PoseTracker":
        """A PoseTracker for a plane-path scenario (a shipped name, a TOML path or a Scenario): its
        nominal robot, path, control period and torque limit (its plant, disturbance and noise are not used)."""
        from fosmc.config import Scenario, load_scenario
        from fosmc.problem import Problem

        scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        return cls.from_problem(Problem.from_scenarios(scn), controller, **options)

    # ------------------------------------------------------------------ the loop
    def init(self, x, y, theta, v, omega, *, t0: float = 0.0, batch: int | None = None) -> None:
        """Start (or restart) from the first measurement, taken at ``t0`` (the first step is then due at ``t0``).

        ``x, y, theta, v, omega``: scalars for one robot (then ``step`` takes and returns
        floats) or (B,) arrays for B robots, in m, m, rad, m/s, rad/s."""
        from fosmc.pose import PathTable, PoseMeasurement

        _check_t0(t0, self.h)
        pose, nu, scalar = self._arrays((x, y, theta, v, omega), expect=None)
        B = pose.shape[0]
        if batch is not None and batch != B:
            raise ValueError(f"`batch` = {batch!r} but the measurements describe {B} robot(s)")
        limit = None
        if self._limit_spec is not None:
            if self._limit_spec.shape[0] not in (1, B):
                raise ValueError(f"`torque_limit` gives {self._limit_spec.shape[0]} values for {B} robot(s)")
            limit = np.broadcast_to(self._limit_spec, (B,))
        self.batch, self._scalar = B, scalar
        self._torque = TorqueMap.of(self.chart, B, limit)
        self._n, self._t0 = 0, float(t0)
        self._table = PathTable(self.path, self.h, t0=self._t0)
        self.state = self.controller.init(B, PoseMeasurement(pose, nu), self._table.sample(0))
        self.u = self.tau_command = self.tau = self.nu_c = None

    def step(self, t, x, y, theta, v, omega):
        """One control period: the wheel torques (τ_R, τ_L) in N·m for the measurement taken at ``t``
        (floats for one robot started with scalars, else two (B,) arrays)."""
        tau = self._sample(t, (x, y, theta, v, omega))
        return (float(tau[0, 0]), float(tau[0, 1])) if self._scalar else (tau[:, 0].copy(), tau[:, 1].copy())

    def velocity(self, t, x, y, theta, v, omega):
        """One control period for a velocity-commanded robot: the command (v_c, ω_c) in m/s and rad/s."""
        self._sample(t, (x, y, theta, v, omega))
        nu = self.nu_c
        return (float(nu[0, 0]), float(nu[0, 1])) if self._scalar else (nu[:, 0].copy(), nu[:, 1].copy())

    def step_arrays(self, t, pose: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """:meth:`step` on a (B, 3) pose and (B, 2) ν, returning τ (B, 2)."""
        pose, nu = _numbers("pose", pose), _numbers("nu", nu)
        if pose.shape != (self._require(), 3) or nu.shape != (self.batch, 2):
            raise ValueError(f"`pose` and `nu` must have shapes ({self.batch}, 3) and ({self.batch}, 2), got "
                             f"{pose.shape} and {nu.shape}")
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(nu))):
            raise ValueError("`pose` and `nu` must be finite; the controller state is unchanged")
        return self._control(t, pose, nu)

    @property
    def sample(self) -> int:
        """Index n of the next sample."""
        return self._n

    def _require(self) -> int:
        if self.batch is None:
            raise RuntimeError("PoseTracker.step called before init: call init(x, y, Θ, v, ω) with the first "
                               "measurement first")
        return self.batch

    def _sample(self, t, values) -> np.ndarray:
        self._require()
        if self._scalar and all(type(v) in (float, int) and math.isfinite(v) for v in values):
            pose, nu = np.array([values[:3]], dtype=float), np.array([values[3:]], dtype=float)  # the 1 kHz fast path
        else:
            pose, nu, _ = self._arrays(values, expect=self.batch)
        return self._control(t, pose, nu)

    def _control(self, t, pose: np.ndarray, nu: np.ndarray) -> np.ndarray:
        from fosmc.pose import PoseMeasurement

        t_n = _due(t, self._t0, self._n, self.h, self.jitter)
        u, tau_command, tau, self.state = pose_control_step(self.controller, self.state, t_n, PoseMeasurement(pose, nu),
                                                            self._table.sample(self._n), self._torque)
        self.u, self.tau_command, self.tau = u, tau_command, tau
        self.nu_c = np.array(self.state.nu_c, copy=True)
        self._n += 1
        return tau

    def _arrays(self, values, expect: int | None):
        columns, scalar = measurement_columns(self._NAMES, values, expect)
        return np.stack(columns[:3], axis=1), np.stack(columns[3:], axis=1), scalar
