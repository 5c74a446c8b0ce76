"""The tracking task as a gymnasium environment: ``gymnasium.make("fosmc/Tracking-v0", ...)``.

One robot follows a scenario's reference — the paper's chart χ_d(t) = [y_d, Θ_d], or a plane
path (x_d, y_d, Θ_d)(t) in full pose (``reference.kind = "path"``: ``scenario="circle"``,
``"lemniscate"``; docs/pose.md) — on fosmc's model plant (RK4 under zero-order hold, the plant
:func:`fosmc.simulate` integrates) or on MuJoCo (``plant="mujoco"``, :mod:`fosmc.plants.mujoco`).
One environment step is one control period h (1 ms in the shipped scenarios); an episode is
the scenario's horizon, N = T / h steps. The environment drives the plant through the plant
protocol (:mod:`fosmc.loop.protocol`) with :class:`fosmc.loop.stepper.Stepper`: the reference,
τ_d, sensor noise, stop tests and torque map are the ones ``simulate`` uses.

Registration. Importing this module registers ``fosmc/Tracking-v0`` (and its batched
vector entry point, :class:`fosmc.interop.gym_vector.TrackingVectorEnv`). Gymnasium ≥ 1.0
has no plug-in entry points any more, so without an import name the module in the id::

    env = gymnasium.make("fosmc.interop.gym:fosmc/Tracking-v0", scenario="paper")
    envs = gymnasium.make_vec("fosmc.interop.gym:fosmc/Tracking-v0", num_envs=4096)

Action a ∈ [−1, 1]² (float32), scaled by ``action_scale`` (N·m; default the scenario's
``actuator.torque_limit``)::

    controller=None      τ = sat(s a)                        wheel torques [τ_R, τ_L]
    controller="name"    τ = sat(τ_c + s a)                  a residual on a shipped controller

τ_c is what the controller commands for the measurement (its step and the task's torque map,
:meth:`fosmc.loop.stepper.Stepper.control`: exactly what ``simulate`` applies, so with a ≡ 0 the
episode reproduces ``fosmc simulate``); sat is the scenario's symmetric torque limit. The
controller must solve the scenario's task (chart: ``proposed``, ``ntsmc``, …; plane path:
``kanayama_pd``, ``backstepping``, ``pose_fosmc``); another is refused naming ``controller``.

Observation on the chart (float32, :data:`OBSERVATION` names and units), from the measurement the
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

Observation on a plane path (float32, :data:`POSE_OBSERVATION`), from the measured pose and
ν = [v, ω] (sensor noise included) and the path's row at t_n; the pose error in the robot frame
is Kanayama's, as the pose controllers compute it (:func:`fosmc.kernels.kinematic.pose_error`)::

    0, 1, 2   [e_x, e_y] = R(Θ)ᵀ (p_d − p), e_θ = Θ_d − Θ wrapped     m, m, rad
    3, 4      ν = [v, ω]                   velocities                  m/s, rad/s
    5, 6      ν_d = [v_d, ω_d]             the path's velocities       m/s, rad/s
    7, 8      ν̇_d                          the path's accelerations    m/s², rad/s²
    9         t / T                        elapsed share of the horizon 1

clipped to the Box (e_x, e_y to the position bound ``stop.max_error[0]``, e_θ to ±π, ν to
± ``velocity_bound``, ν_d and ν̇_d to 1.1 × their largest magnitude + 0.1).

Reward (a negative cost, from the *true* state at t_{n+1} and the applied τ_n)::

    r_n = −h (w_y χ̄_y² + w_Θ χ̄_Θ² + λ (τ_R² + τ_L²))

with ``error_weights`` (w_y, w_Θ) in m⁻², rad⁻² (default 1, 1) and ``torque_weight`` λ in
(N·m)⁻² (default 10⁻³); the return is then −(∫‖χ̄‖²_W dt + λ ∫‖τ‖² dt), the squared L² norm
(5.1) times T plus a torque price. A step that ends the episode by a stop rule costs instead
−h (λ ‖τ‖² + (N − n) ‖χ̄_max‖²_W): the error at the bound ``stop.max_error`` for every
remaining sample, so stopping early never pays more than tracking on. On a plane path the
error term is w_p (e_x² + e_y²) + w_θ e_θ² of the true pose error ((w_p, w_θ) = ``error_weights``
in m⁻², rad⁻²; the bound's ‖·‖²_W is w_p ``max_error[0]``² + w_θ ``max_error[1]``²).

Termination: the stop rules of ``simulate`` on the true state (non-finite state, heading in
the chart's singular band |sin Θ| < ``stop.min_abs_sin``, |χ̄| beyond ``stop.max_error``, a
non-finite controller output; on a plane path the position error ‖p_d − p‖ or the wrapped
heading error beyond ``stop.max_error`` instead of the chart's tests; on MuJoCo also a wheel
slipping faster than ``plant.max_wheel_slip`` and an unstable MuJoCo step); ``info["stop"]``
says which.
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
the applied torques (N·m), ``error`` the true χ̄ (m, rad; on a plane path the true
[e_x, e_y, e_θ], m, m, rad), ``stop`` ("" while running), and with a controller
``tau_controller`` (N·m).

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.1)–(2.6) (plant, chart), (5.1) (the L² norm).
.. [2] Gymnasium documentation, "Make your own custom environment" and
   ``gymnasium.utils.env_checker.check_env`` (the API this environment passes).
.. [3] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389, eq. (3)
   (the pose error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from fosmc.config import Scenario, load_scenario
from fosmc.kernels.stops import Stop
from fosmc.loop.stepper import Stepper
from fosmc.loop.stops import REASONS
from fosmc.problem import Problem, build_reference
from fosmc.trajectories import ReferenceTable

__all__ = ["ENV_ID", "OBSERVATION", "POSE_OBSERVATION", "STOP_REASONS", "TrackingEnv", "TrackingTask", "scenario_for"]

#: The registered id.
ENV_ID = "fosmc/Tracking-v0"

#: Observation components on the chart: (name, SI unit), in order.
OBSERVATION: tuple[tuple[str, str], ...] = (
    ("error_y", "m"), ("error_theta", "rad"),
    ("error_rate_y", "m/s"), ("error_rate_theta", "rad/s"),
    ("y_dot", "m/s"), ("theta_dot", "rad/s"),
    ("theta", "rad"),
    ("ref_accel_y", "m/s²"), ("ref_accel_theta", "rad/s²"),
    ("time_fraction", "1"),
)

#: Observation components on a plane path (the full-pose task): (name, SI unit), in order.
POSE_OBSERVATION: tuple[tuple[str, str], ...] = (
    ("error_x", "m"), ("error_y", "m"), ("error_theta", "rad"),
    ("v", "m/s"), ("omega", "rad/s"),
    ("v_d", "m/s"), ("omega_d", "rad/s"),
    ("v_dot_d", "m/s²"), ("omega_dot_d", "rad/s²"),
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
    task : {"chart", "pose"}
        The scenario's task (a plane path: "pose").
    h : float
        Control period (one environment step), s.
    n_steps : int
        Steps per episode, N = T / h.
    reference : (N + 1, 3, 2) or (N + 1, 9) array
        Chart: χ_d, χ̇_d, χ̈_d at t_n = n h (rows), from the reference's ``sample_grid``. Pose:
        the path's rows at t_n (:data:`fosmc.pose.REF_COLUMNS`).
    torque_limit : float
        Symmetric wheel-torque limit in N·m (inf without one).
    action_scale : float
        N·m per unit of action.
    error_weights : (2,) array
        w_y (m⁻²), w_Θ (rad⁻²); on a plane path w_p (m⁻², on e_x² + e_y²), w_θ (rad⁻²).
    torque_weight : float
        λ in (N·m)⁻².
    max_error : (2,) array
        ``stop.max_error`` (m, rad).
    low, high : (10,) float32 arrays
        The observation Box.
    """

    scenario: Scenario
    task: str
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
        task = scenario.reference.task
        weights = np.asarray(error_weights, dtype=float)
        units = "1/m², 1/rad²"
        if weights.shape != (2,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise ValueError(f"`error_weights` must be two finite weights >= 0 ({units}), got {error_weights!r}")
        if not (math.isfinite(torque_weight) and torque_weight >= 0):
            raise ValueError(f"`torque_weight` must be a finite weight >= 0 in 1/(N·m)², got {torque_weight!r}")
        t = scenario.time
        n_steps = t.n_steps
        max_error = np.asarray(scenario.stop.max_error, dtype=float)
        vb = float(velocity_bound)
        if task == "pose":
            from fosmc.pose import PathTable

            path = Problem.from_scenarios(scenario).reference
            # the rows simulate tabulates (one chunk of the whole horizon, remembered by the path)
            reference = np.array(PathTable(path, t.step, chunk=n_steps + 1, n_total=n_steps + 1).rows(0, n_steps + 1))
            ref_bound = 1.1 * np.max(np.abs(reference[:, 3:7]), axis=0) + 0.1  # v_d, ω_d, v̇_d, ω̇_d
            high = np.array([max_error[0], max_error[0], math.pi, vb, vb, *ref_bound, 1.0])
        else:
            table = ReferenceTable(build_reference(scenario.reference), t.step, chunk=n_steps + 1, n_total=n_steps + 1)
            reference = np.array(table.rows(0, n_steps + 1))
            accel = 1.1 * np.max(np.abs(reference[:, 2]), axis=0) + 0.1
            high = np.array([max_error[0], max_error[1], vb, vb, vb, vb, 2 * math.pi, accel[0], accel[1], 1.0])
        low = -high
        low[-1] = 0.0
        return cls(scenario=scenario, task=task, h=t.step, n_steps=n_steps, reference=reference,
                   torque_limit=math.inf if limit is None else float(limit), action_scale=float(action_scale),
                   error_weights=weights, torque_weight=float(torque_weight), max_error=max_error,
                   low=low.astype(np.float32), high=high.astype(np.float32))

    @property
    def names(self) -> tuple[tuple[str, str], ...]:
        """The observation's components (name, SI unit)."""
        return POSE_OBSERVATION if self.task == "pose" else OBSERVATION

    def observation(self, n: int, chi: np.ndarray, chi_dot: np.ndarray) -> np.ndarray:
        """The chart's observation (10,) float32 at sample n from the measured χ, χ̇ (2,) each."""
        ref = self.reference[n]
        obs = np.empty(10)
        obs[0:2] = ref[0] - chi
        obs[2:4] = ref[1] - chi_dot
        obs[4:6] = chi_dot
        obs[6] = chi[1]
        obs[7:9] = ref[2]
        obs[9] = n / self.n_steps
        return self._box(obs)

    def pose_observation(self, n: int, pose: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """The plane path's observation (10,) float32 at sample n from the measured pose (3,) and ν (2,)."""
        ref = self.reference[n]
        obs = np.empty(10)
        obs[0:3] = self.pose_error(n, pose)
        obs[3:5] = nu
        obs[5:9] = ref[3:7]
        obs[9] = n / self.n_steps
        return self._box(obs)

    def observe(self, n: int, measurement) -> np.ndarray:
        """The observation at sample n of a run's measurement (the task's tuple of (1, k) arrays)."""
        if self.task == "pose":
            return self.pose_observation(n, measurement.pose[0], measurement.nu[0])
        return self.observation(n, measurement.chi[0], measurement.chi_dot[0])

    def _box(self, obs: np.ndarray) -> np.ndarray:
        obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
        return np.clip(obs, self.low, self.high)

    def pose_error(self, n: int, pose: np.ndarray) -> np.ndarray:
        """[e_x, e_y, e_θ] (3,) of a pose [x, y, Θ] against the path's row n, as the pose controllers
        compute it (:func:`fosmc.kernels.kinematic.pose_error`)."""
        from fosmc.kernels.kinematic import pose_error_batch
        from fosmc.kernels.pose import measurement_rows

        meas, out = np.empty((1, 7)), np.empty((1, 3))
        measurement_rows(np.ascontiguousarray(pose, dtype=float).reshape(1, 3), np.zeros((1, 2)), meas)
        pose_error_batch(meas, self.reference[n:n + 1], out)
        return out[0]

    def error(self, n: int, x: np.ndarray) -> np.ndarray:
        """The true tracking error at sample n of the state x (5,): χ̄ (2,) or [e_x, e_y, e_θ] (3,)."""
        if self.task == "pose":
            return self.pose_error(n, x[:3])
        return self.reference[n, 0] - x[1:3]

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
        if self.task == "pose":
            cost = float(w[0] * (error[0] * error[0] + error[1] * error[1]) + w[1] * error[2] * error[2])
        else:
            cost = float(w[0] * error[0] * error[0] + w[1] * error[1] * error[1])
        return -self.h * (cost + effort)


def _positive(name: str, value) -> None:
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise ValueError(f"`{name}` must be a positive finite number, got {value!r}")


# ---------------------------------------------------------------------------- the environment
class TrackingEnv(gymnasium.Env):
    """One robot tracking a scenario's reference (see the module docstring for the spaces,
    the reward, the stop rules and the seeding).

    Parameters
    ----------
    scenario : str or Scenario
        A shipped scenario name, a TOML path or a Scenario (default ``"paper"``); a plane-path
        scenario (``"circle"``, ``"lemniscate"``) runs the full-pose task.
    controller : str, optional
        A registered controller of the scenario's task: the action is then a residual on its torques.
    plant : {"model", "mujoco"}, optional
        Default: the scenario's ``plant.kind``.
    randomize : bool
        Draw each episode's plant, disturbance and initial error from the scenario's
        ``[uncertainty]`` table (it must have one).
    action_scale : float, optional
        N·m per unit of action (default ``actuator.torque_limit``).
    error_weights : (2,) floats
        w_y in 1/m², w_Θ in 1/rad² (a plane path: w_p on e_x² + e_y² in 1/m², w_θ in 1/rad²).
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
            from fosmc.registry import for_task

            for_task(controller, scn.reference.task, scn.name)
        if randomize and scn.uncertainty is None:
            raise ValueError(f"`randomize` needs an [uncertainty] table, and scenario {scn.name!r} has none")
        self.task = TrackingTask.from_scenario(scn, action_scale=action_scale, error_weights=error_weights,
                                               torque_weight=torque_weight, velocity_bound=velocity_bound)
        self.scenario, self.controller, self.randomize = scn, controller, bool(randomize)
        self.render_mode = None
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(self.task.low, self.task.high, dtype=np.float32)
        self._plant = None  # the last episode's plant (its MuJoCo models serve the next one)
        self._n = None
        self.problem: Problem | None = None
        self.loop: Stepper | None = None
        self._ctrl = self._state = None

    # ------------------------------------------------------------------ episodes
    def episode_scenario(self, seed: int) -> Scenario:
        """The concrete scenario of an episode whose scenario seed is ``seed``."""
        if self.randomize:
            from fosmc.experiments.engine.montecarlo import run_scenario

            return run_scenario(self.scenario, seed, 0)[0]
        return self.scenario if seed == self.scenario.seed else self.scenario.replace({"seed": seed})

    def _plant_for(self, problem: Problem):
        """The plant of the protocol for this episode's problem."""
        if self.scenario.plant.kind == "mujoco":
            from fosmc.plants.mujoco import MujocoPlant

            return MujocoPlant(problem, reuse=self._plant)
        from fosmc.plants.model import ModelPlant

        return ModelPlant(problem)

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
        self._plant = self._plant_for(self.problem)
        self.loop = loop = Stepper(self.problem, self._plant)
        loop.reset()
        self._n = 0
        codes, details = loop.check()
        if codes[0] != Stop.RUNNING:
            raise ValueError(f"the episode's initial state already breaks a stop rule: {STOP_REASONS[Stop(int(codes[0]))]}")
        self._measured = loop.measure()
        self._ctrl = self._state = None
        if self.controller is not None:
            from fosmc.controllers import build_controller

            self._ctrl = build_controller(self.controller, self.problem)
            first = type(self._measured)(*(m.copy() for m in self._measured))
            self._state = self._ctrl.init(1, first, loop.reference())
        obs = self.task.observe(0, self._measured)
        return obs, {"t": 0.0, "scenario_seed": int(k)}

    def step(self, action):
        if self._n is None:
            raise RuntimeError("TrackingEnv.step called before reset")
        if self._n >= self.task.n_steps:
            raise RuntimeError("the episode has ended (truncated at the horizon): call reset")
        task, n, loop = self.task, self._n, self.loop
        info: dict[str, Any] = {}
        code = Stop.RUNNING
        tau_c = None
        if self._ctrl is not None:
            _, _, tau_c, self._state = loop.control(self._ctrl, self._state, self._measured)
            info["tau_controller"] = tau_c[0].copy()
            if not np.all(np.isfinite(tau_c)):
                code = Stop.NONFINITE_CONTROL
        tau = task.torque(action, tau_c if code == Stop.RUNNING else None)
        if code == Stop.RUNNING:
            loop.advance(tau)
            self._n = n = n + 1
            codes, _ = loop.check()
            code = int(codes[0])
        else:
            self._n = n = n + 1  # the plant is not advanced past a non-finite command
        x = loop.plant.state()[0].copy()
        error = task.error(n, x)
        terminated = code != Stop.RUNNING
        reward = task.reward(error, tau[0], terminated, task.n_steps - n + 1)
        if loop.n == n:
            self._measured = loop.measure()
        obs = task.observe(n, self._measured)
        truncated = (not terminated) and n == task.n_steps
        if terminated:
            self._n = task.n_steps  # no step after a stop
        info.update(t=n * task.h, x=x, tau=tau[0].copy(), error=error.copy(), stop=STOP_REASONS[Stop(code)])
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self._plant = None  # drop the MuJoCo models; the environment can be reset again
        super().close()


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="fosmc.interop.gym:TrackingEnv",
                           vector_entry_point="fosmc.interop.gym_vector:TrackingVectorEnv")


_register()
