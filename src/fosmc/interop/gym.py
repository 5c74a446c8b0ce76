"""The tracking task as a gymnasium environment: ``gymnasium.make("fosmc/Tracking-v0", ...)``.

One robot follows a scenario's reference χ_d(t) = [y_d, Θ_d] on fosmc's model plant (RK4
under zero-order hold, the plant :func:`fosmc.simulate` integrates) or on MuJoCo
(``plant="mujoco"``, :mod:`fosmc.plants.mujoco`). One environment step is one control
period h (1 ms in the shipped scenarios); an episode is the scenario's horizon, N = T / h
steps.

Registration. Importing this module registers ``fosmc/Tracking-v0`` (and its batched
vector entry point, :class:`fosmc.interop.gym_vector.TrackingVectorEnv`). Gymnasium ≥ 1.0
has no plug-in entry points any more, so without an import name the module in the id::

    env = gymnasium.make("fosmc.interop.gym:fosmc/Tracking-v0", scenario="paper")
    envs = gymnasium.make_vec("fosmc.interop.gym:fosmc/Tracking-v0", num_envs=4096)

Action a ∈ [−1, 1]² (float32), scaled by ``action_scale`` (N·m; default the scenario's
``actuator.torque_limit``)::

    controller=None      τ = sat(s a)                        wheel torques [τ_R, τ_L]
    controller="name"    τ = sat(τ_c + s a)                  a residual on a shipped controller

τ_c is what the controller commands for the measurement, through :class:`fosmc.Tracker`
(exactly what ``simulate`` applies: with a ≡ 0 the episode reproduces ``fosmc simulate``);
sat is the scenario's symmetric torque limit.

Observation (float32, :data:`OBSERVATION` names and units), from the measurement the
controller sees (χ, χ̇ plus the scenario's sensor noise) and the reference at t_n::

    0, 1   χ̄ = χ_d − χ            tracking errors              m, rad
    2, 3   χ̄̇ = χ̇_d − χ̇           tracking-error rates         m/s, rad/s
    4, 5   χ̇ = [ẏ, Θ̇]             velocities                   m/s, rad/s
    6      Θ                       heading (the chart's conditioning is sin Θ)   rad
    7, 8   χ̈_d                     reference acceleration       m/s², rad/s²
    9      t / T                   elapsed share of the horizon  1

Each component is clipped to the Box (errors to ``stop.max_error``, rates and velocities to
± ``velocity_bound``, Θ to ±2π, χ̈_d to 1.1 × its largest magnitude + 0.1); a non-finite one
(the state diverged: the episode terminates there) is reported as 0.

Reward (a negative cost, from the *true* state at t_{n+1} and the applied τ_n)::

    r_n = −h (w_y χ̄_y² + w_Θ χ̄_Θ² + λ (τ_R² + τ_L²))

with ``error_weights`` (w_y, w_Θ) in m⁻², rad⁻² (default 1, 1) and ``torque_weight`` λ in
(N·m)⁻² (default 10⁻³); the return is then −(∫‖χ̄‖²_W dt + λ ∫‖τ‖² dt), the squared L² norm
(5.1) times T plus a torque price. A step that ends the episode by a stop rule costs instead
−h (λ ‖τ‖² + (N − n) ‖χ̄_max‖²_W): the error at the bound ``stop.max_error`` for every
remaining sample, so stopping early never pays more than tracking on.

Termination: the stop rules of ``simulate`` on the true state (non-finite state, heading in
the chart's singular band |sin Θ| < ``stop.min_abs_sin``, |χ̄| beyond ``stop.max_error``, a
non-finite controller output; on MuJoCo also a wheel slipping faster than
``plant.max_wheel_slip`` and an unstable MuJoCo step); ``info["stop"]`` says which.
Truncation: at t_N = T.

Seeding. ``reset(seed=s)`` seeds the environment's generator, which draws the episode's
scenario seed; that seed fixes the disturbance and sensor-noise realisations exactly as in
``simulate`` (:func:`fosmc.problem.run_seed`), and with ``randomize=True`` also the draw from
the scenario's ``[uncertainty]`` table (:func:`fosmc.experiments.engine.montecarlo.run_scenario`:
mismatch, friction, disturbance scale and phase, initial errors). The same seed and
actions give the same episode bit for bit. ``reset(options={"scenario_seed": k})`` runs the
scenario with seed k instead (k = the scenario's own ``seed`` is the episode ``fosmc
simulate`` runs).

``info``: ``t`` (s), ``x`` the true state [x, y, Θ, v, ω] (m, m, rad, m/s, rad/s), ``tau``
the applied torques (N·m), ``error`` the true χ̄ (m, rad), ``stop`` ("" while running), and
with a controller ``tau_controller`` (N·m).

The chart scenarios only (χ = [y, Θ]); the full-pose task (x, y, Θ paths) is not here yet.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.1)–(2.6) (plant, chart), (5.1) (the L² norm).
.. [2] Gymnasium documentation, "Make your own custom environment" and
   ``gymnasium.utils.env_checker.check_env`` (the API this environment passes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from fosmc.config import Scenario, load_scenario
from fosmc.kernels import chart as _chart
from fosmc.kernels import plant as _kp
from fosmc.kernels.stops import Stop
from fosmc.loop.stops import REASONS
from fosmc.problem import Problem, build_reference
from fosmc.trajectories import ReferenceTable

__all__ = ["ENV_ID", "OBSERVATION", "STOP_REASONS", "TrackingEnv", "TrackingTask", "scenario_for"]

#: The registered id.
ENV_ID = "fosmc/Tracking-v0"

#: Observation components: (name, SI unit), in order.
OBSERVATION: tuple[tuple[str, str], ...] = (
    ("error_y", "m"), ("error_theta", "rad"),
    ("error_rate_y", "m/s"), ("error_rate_theta", "rad/s"),
    ("y_dot", "m/s"), ("theta_dot", "rad/s"),
    ("theta", "rad"),
    ("ref_accel_y", "m/s²"), ("ref_accel_theta", "rad/s²"),
    ("time_fraction", "1"),
)

#: ``info["stop"]`` by stop code (:class:`fosmc.kernels.stops.Stop`): the one table of :mod:`fosmc.loop.stops`.
STOP_REASONS = REASONS


def scenario_for(scenario: str | Scenario, plant: str | None = None) -> Scenario:
    """The scenario an environment runs: a shipped name, a TOML path or a Scenario, with
    ``plant.kind`` set from ``plant`` ("model" or "mujoco") when given."""
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if plant is not None:
        if plant not in ("model", "mujoco"):
            raise ValueError(f"`plant` must be 'model' or 'mujoco', got {plant!r}")
        scn = scn.replace({"plant.kind": plant})
    return scn


@dataclass(frozen=True)
class TrackingTask:
    """What both environments share: the time grid, the reference table, the spaces' bounds,
    the action scaling and the cost (see the module docstring).

    Attributes
    ----------
    scenario : Scenario
    h : float
        Control period (one environment step), s.
    n_steps : int
        Steps per episode, N = T / h.
    reference : (N + 1, 3, 2) array
        χ_d, χ̇_d, χ̈_d at t_n = n h (rows), from the reference's ``sample_grid``.
    torque_limit : float
        Symmetric wheel-torque limit in N·m (inf without one).
    action_scale : float
        N·m per unit of action.
    error_weights : (2,) array
        w_y (m⁻²), w_Θ (rad⁻²).
    torque_weight : float
        λ in (N·m)⁻².
    max_error : (2,) array
        ``stop.max_error`` (m, rad).
    low, high : (10,) float32 arrays
        The observation Box.
    """

    scenario: Scenario
    h: float
    n_steps: int
    reference: np.ndarray
    torque_limit: float
    action_scale: float
    error_weights: np.ndarray
    torque_weight: float
    max_error: np.ndarray
    low: np.ndarray
    high: np.ndarray

    @classmethod
    def from_scenario(cls, scenario: Scenario, *, action_scale: float | None = None,
                      error_weights=(1.0, 1.0), torque_weight: float = 1e-3,
                      velocity_bound: float = 10.0) -> "TrackingTask":
        """Check the options and tabulate the reference over the horizon."""
        limit = scenario.actuator.torque_limit
        if action_scale is None:
            if limit is None:
                raise ValueError("`action_scale` (N·m per unit action) is needed: the scenario has no "
                                 "`actuator.torque_limit` to scale the actions by")
            action_scale = limit
        _positive("action_scale", action_scale)
        _positive("velocity_bound", velocity_bound)
        weights = np.asarray(error_weights, dtype=float)
        if weights.shape != (2,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise ValueError(f"`error_weights` must be two finite weights >= 0 (1/m², 1/rad²), got {error_weights!r}")
        if not (math.isfinite(torque_weight) and torque_weight >= 0):
            raise ValueError(f"`torque_weight` must be a finite weight >= 0 in 1/(N·m)², got {torque_weight!r}")
        t = scenario.time
        n_steps = t.n_steps
        table = ReferenceTable(build_reference(scenario.reference), t.step, chunk=n_steps + 1, n_total=n_steps + 1)
        reference = np.array(table.rows(0, n_steps + 1))
        max_error = np.asarray(scenario.stop.max_error, dtype=float)
        accel = 1.1 * np.max(np.abs(reference[:, 2]), axis=0) + 0.1
        vb = float(velocity_bound)
        high = np.array([max_error[0], max_error[1], vb, vb, vb, vb, 2 * math.pi, accel[0], accel[1], 1.0])
        low = -high
        low[-1] = 0.0
        return cls(scenario=scenario, h=t.step, n_steps=n_steps, reference=reference,
                   torque_limit=math.inf if limit is None else float(limit), action_scale=float(action_scale),
                   error_weights=weights, torque_weight=float(torque_weight), max_error=max_error,
                   low=low.astype(np.float32), high=high.astype(np.float32))

    def observation(self, n: int, chi: np.ndarray, chi_dot: np.ndarray) -> np.ndarray:
        """The observation (10,) float32 at sample n from the measured χ, χ̇ (2,) each."""
        ref = self.reference[n]
        obs = np.empty(10)
        obs[0:2] = ref[0] - chi
        obs[2:4] = ref[1] - chi_dot
        obs[4:6] = chi_dot
        obs[6] = chi[1]
        obs[7:9] = ref[2]
        obs[9] = n / self.n_steps
        obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
        return np.clip(obs, self.low, self.high)

    def torque(self, action, tau_controller: np.ndarray | None) -> np.ndarray:
        """τ (1, 2) from an action (clipped to [−1, 1]) and the controller's torque, if any."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        tau = self.action_scale * a
        if tau_controller is not None:
            tau = tau_controller.reshape(2) + tau
        return np.clip(tau, -self.torque_limit, self.torque_limit).reshape(1, 2)

    def reward(self, error: np.ndarray, tau: np.ndarray, stopped: bool, remaining: int) -> float:
        """r_n of the module docstring; ``remaining`` = N − n, the samples the episode had left."""
        w, lam = self.error_weights, self.torque_weight
        effort = lam * float(tau[0] * tau[0] + tau[1] * tau[1])
        if stopped:
            bound = float(w[0] * self.max_error[0] ** 2 + w[1] * self.max_error[1] ** 2)
            return -self.h * (effort + remaining * bound)
        return -self.h * (float(w[0] * error[0] * error[0] + w[1] * error[1] * error[1]) + effort)


def _positive(name: str, value) -> None:
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise ValueError(f"`{name}` must be a positive finite number, got {value!r}")


# ---------------------------------------------------------------------------- plants
class _ModelPlant:
    """fosmc's (v, ω) plant for one run: RK4 by the compiled kernel (τ_d tabulated at the
    stage times by the disturbance's ``sample_grid``), or the scenario's RK45 integrator."""

    kind = "model"

    def reset(self, problem: Problem) -> None:
        from fosmc.integrators import RK4

        self.problem = problem
        self.x = problem.x0.copy()
        self.pp = problem.plant.kernel_constants(1)
        self.h = problem.h
        self.substeps = problem.integrator.substeps if type(problem.integrator) is RK4 else None
        self._table, self._start = None, 0
        if self.substeps is None:
            problem.integrator.reset()

    def measure(self):
        """The true state x (1, 5) and χ, χ̇ (1, 2) each."""
        chi, chi_dot = np.empty((1, 2)), np.empty((1, 2))
        _kp.measure_batch(self.x, np.zeros((1, 4)), chi, chi_dot)
        return self.x, chi, chi_dot

    def _dist(self, n: int) -> np.ndarray:
        """τ_d at the RK4 stage times of period n, (1, 3 S, 3), from a table of 256 periods."""
        S, h, d = self.substeps, self.h, self.problem.disturbance
        if d is None:
            return np.zeros((1, 3 * S, 3))
        if self._table is None or not (self._start <= n < self._start + 256):
            self._start = n
            half = 0.5 * (h / S)
            ends = (n + np.arange(257)) * h
            times = (ends[:256, None] + np.arange(2 * S)[None, :] * half).reshape(-1)
            self._table = np.asarray(d.sample_grid(np.concatenate([times, ends[256:]])))[:, 0]  # (n_t, 3)
        k = n - self._start
        idx = 2 * S * k + (2 * np.arange(S)[:, None] + np.arange(3)).reshape(-1)
        return np.ascontiguousarray(self._table[idx])[None]

    def advance(self, tau: np.ndarray, n: int) -> int:
        """Hold τ over [t_n, t_{n+1}); returns a stop code of the plant's own (RUNNING here)."""
        p = self.problem
        if self.substeps is not None:
            _kp.rk4_batch(self.x, tau, self.pp, self._dist(n), p.disturbance is not None, self.h, self.substeps)
            return Stop.RUNNING
        held = p.plant.held(tau.copy())
        d = p.disturbance
        fun = (lambda s, y: held(s, y)) if d is None else (lambda s, y: held(s, y, d(s)))
        self.x = np.ascontiguousarray(p.integrator.step(fun, n * self.h, self.x, self.h))
        if p.integrator.failures:
            return Stop.INTEGRATOR_FAILED
        return Stop.RUNNING


class _MujocoPlant:
    """The robot on MuJoCo (:class:`fosmc.plants.mujoco.MujocoRobot`), one run."""

    kind = "mujoco"

    def __init__(self) -> None:
        self.robot, self._key = None, None

    def reset(self, problem: Problem) -> None:
        from fosmc.plants.mujoco import MujocoRobot

        settings = problem.scenarios[0].plant
        self.substeps = round(problem.h / settings.timestep)
        if self.substeps < 1 or abs(self.substeps * settings.timestep - problem.h) > 1e-9 * problem.h:
            raise ValueError(f"`plant.timestep` must divide `time.step` into whole substeps, got "
                             f"{settings.timestep!r} s into {problem.h!r} s")
        params = _scalar_robot(problem.plant.params)
        key = (tuple(sorted(params.items())), settings.model_dump_json())
        if key != self._key:  # building (and calibrating) the model is the costly part: only when it changes
            self.robot, self._key = MujocoRobot(params, settings), key
        self.robot.place(*map(float, problem.x0[0]))
        self.problem, self.h, self.dt = problem, problem.h, settings.timestep
        self.max_slip = settings.max_wheel_slip

    def measure(self):
        x, y, theta, xd, yd, thd = self.robot.measure()
        c, s = math.cos(theta), math.sin(theta)
        state = np.array([[x, y, theta, c * xd + s * yd, thd]])
        return state, np.array([[y, theta]]), np.array([[yd, thd]])

    def advance(self, tau: np.ndarray, n: int) -> int:
        d = self.problem.disturbance
        dist = None
        if d is not None:
            times = (n * self.substeps + np.arange(self.substeps)) * self.dt
            dist = np.asarray(d.sample_grid(times))[:, 0]
        self.robot.advance((float(tau[0, 0]), float(tau[0, 1])), dist, self.substeps)
        if self.robot.unstable:
            return Stop.PLANT_UNSTABLE
        if np.any(np.abs(self.robot.wheel_slip(self.robot.measure())) > self.max_slip):
            return Stop.WHEEL_SLIP
        return Stop.RUNNING


def _scalar_robot(params) -> dict[str, float]:
    """One run's robot as the floats :class:`~fosmc.plants.mujoco.MujocoRobot` takes."""
    names = ("mass", "inertia", "wheel_radius", "half_axle", "com_offset", "viscous_v", "viscous_omega",
             "coulomb_v", "coulomb_omega", "coulomb_smoothing")
    return {name: float(np.asarray(getattr(params, name), dtype=float).reshape(-1)[0]) for name in names}


# ---------------------------------------------------------------------------- the environment
class TrackingEnv(gymnasium.Env):
    """One robot tracking a scenario's reference (see the module docstring for the spaces,
    the reward, the stop rules and the seeding).

    Parameters
    ----------
    scenario : str or Scenario
        A shipped scenario name, a TOML path or a Scenario (default ``"paper"``).
    controller : str, optional
        A registered controller: the action is then a residual on its torques.
    plant : {"model", "mujoco"}, optional
        Default: the scenario's ``plant.kind``.
    randomize : bool
        Draw each episode's plant, disturbance and initial error from the scenario's
        ``[uncertainty]`` table (it must have one).
    action_scale : float, optional
        N·m per unit of action (default ``actuator.torque_limit``).
    error_weights : (2,) floats
        w_y in 1/m², w_Θ in 1/rad².
    torque_weight : float
        λ in 1/(N·m)².
    velocity_bound : float
        Bound of the rates and velocities in the observation Box (m/s and rad/s).
    render_mode : None
        No rendering (``fosmc animate`` draws a saved run).
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: str | Scenario = "paper", controller: str | None = None, *, plant: str | None = None,
                 randomize: bool = False, action_scale: float | None = None, error_weights=(1.0, 1.0),
                 torque_weight: float = 1e-3, velocity_bound: float = 10.0, render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ValueError(f"`render_mode` must be None (this environment does not render), got {render_mode!r}")
        scn = scenario_for(scenario, plant)
        if controller is not None:
            from fosmc.controllers import CONTROLLERS, load_plugins

            if controller not in CONTROLLERS:
                load_plugins()
            if controller not in CONTROLLERS:
                raise ValueError(f"`controller` must be None or one of {', '.join(CONTROLLERS)}, got {controller!r}")
        if randomize and scn.uncertainty is None:
            raise ValueError(f"`randomize` needs an [uncertainty] table, and scenario {scn.name!r} has none")
        self.task = TrackingTask.from_scenario(scn, action_scale=action_scale, error_weights=error_weights,
                                               torque_weight=torque_weight, velocity_bound=velocity_bound)
        self.scenario, self.controller, self.randomize = scn, controller, bool(randomize)
        self.render_mode = None
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(self.task.low, self.task.high, dtype=np.float32)
        self._plant = _MujocoPlant() if scn.plant.kind == "mujoco" else _ModelPlant()
        self._n = None
        self.problem: Problem | None = None
        self.tracker = None

    # ------------------------------------------------------------------ episodes
    def episode_scenario(self, seed: int) -> Scenario:
        """The concrete scenario of an episode whose scenario seed is ``seed``."""
        if self.randomize:
            from fosmc.experiments.engine.montecarlo import run_scenario

            return run_scenario(self.scenario, seed, 0)[0]
        return self.scenario if seed == self.scenario.seed else self.scenario.replace({"seed": seed})

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"scenario_seed"}
        if unknown:
            raise ValueError(f"`options` may hold only 'scenario_seed', got {sorted(unknown)}")
        k = options.get("scenario_seed")
        if k is None:
            k = int(self.np_random.integers(0, 2**63 - 1))
        elif not (isinstance(k, (int, np.integer)) and k >= 0):
            raise ValueError(f"`options['scenario_seed']` must be an int >= 0, got {k!r}")
        self.problem = Problem.from_scenarios(self.episode_scenario(int(k)))
        self._plant.reset(self.problem)
        self._n = 0
        x, chi, chi_dot = self._plant.measure()
        code = np.zeros(1, dtype=np.int64)
        _chart.check_rows(x, self.task.reference, 0, self.problem.max_error, self.problem.min_abs_sin, code)
        if code[0] != Stop.RUNNING:
            raise ValueError(f"the episode's initial state already breaks a stop rule: {STOP_REASONS[Stop(int(code[0]))]}")
        self._measured = self._measure(chi, chi_dot)
        if self.controller is not None:
            from fosmc.tracker import Tracker

            self.tracker = Tracker.from_problem(self.problem, self.controller)
            m_chi, m_rate = self._measured
            self.tracker.init(m_chi[:, 0], m_chi[:, 1], m_rate[:, 0], m_rate[:, 1], t0=0.0)
        obs = self.task.observation(0, self._measured[0][0], self._measured[1][0])
        return obs, {"t": 0.0, "scenario_seed": int(k)}

    def _measure(self, chi: np.ndarray, chi_dot: np.ndarray):
        """The measurement the controller sees: the true χ, χ̇ plus this sample's sensor noise."""
        sensor = self.problem.sensor
        if sensor is None:
            return chi.copy(), chi_dot.copy()
        noise_chi, noise_rate = sensor.next()
        return chi + noise_chi, chi_dot + noise_rate

    def step(self, action):
        if self._n is None:
            raise RuntimeError("TrackingEnv.step called before reset")
        if self._n >= self.task.n_steps:
            raise RuntimeError("the episode has ended (truncated at the horizon): call reset")
        task, n = self.task, self._n
        info: dict[str, Any] = {}
        code = Stop.RUNNING
        tau_c = None
        if self.tracker is not None:
            m_chi, m_rate = self._measured
            tau_c = self.tracker.step_arrays(n * task.h, m_chi, m_rate, check=False)
            info["tau_controller"] = tau_c[0].copy()
            if not np.all(np.isfinite(tau_c)):
                code = Stop.NONFINITE_CONTROL
        tau = task.torque(action, tau_c if code == Stop.RUNNING else None)
        if code == Stop.RUNNING:
            code = self._plant.advance(tau, n)
        self._n = n = n + 1
        x, chi, chi_dot = self._plant.measure()
        if code == Stop.RUNNING:
            codes = np.zeros(1, dtype=np.int64)
            _chart.check_rows(x, task.reference, n, self.problem.max_error, self.problem.min_abs_sin, codes)
            code = int(codes[0])
        error = task.reference[n, 0] - chi[0]
        terminated = code != Stop.RUNNING
        reward = task.reward(error, tau[0], terminated, task.n_steps - n + 1)
        self._measured = self._measure(chi, chi_dot)
        obs = task.observation(n, self._measured[0][0], self._measured[1][0])
        truncated = (not terminated) and n == task.n_steps
        if terminated:
            self._n = task.n_steps  # no step after a stop
        info.update(t=n * task.h, x=x[0].copy(), tau=tau[0].copy(), error=error.copy(), stop=STOP_REASONS[Stop(code)])
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self._plant = type(self._plant)()  # drop the MuJoCo model; the environment can be reset again
        super().close()


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="fosmc.interop.gym:TrackingEnv",
                           vector_entry_point="fosmc.interop.gym_vector:TrackingVectorEnv")


_register()
