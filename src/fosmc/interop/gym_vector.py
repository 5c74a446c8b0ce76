"""B robots of the tracking task stepped in one compiled call: a ``gymnasium.vector.VectorEnv``.

``gymnasium.make_vec("fosmc/Tracking-v0", num_envs=B, scenario=...)`` (after ``import
fosmc.interop.gym``) builds this environment: the task of :class:`fosmc.interop.gym.TrackingEnv`
— the same observation, action, reward, stop rules and truncation — for B independent robots
on fosmc's model plant, with direct torque actions (``controller=None``), on the chart or on a
plane path (``scenario="circle"``: the full-pose task's observation, cost and stop test,
:func:`fosmc.kernels.pose.check` and :func:`fosmc.kernels.kinematic.pose_error`). Each sub-environment
keeps its own clock: it resets on its own, gymnasium's *next-step* autoreset (the step after
an episode ends returns the new episode's first observation with reward 0).

One :meth:`TrackingVectorEnv.step` is one compiled call over the B robots (numba; the robots
shared among ``threads`` threads, the same bits for any thread count and any neighbours): per
robot the action scaled and saturated, τ_d at the RK4 stage times of its own episode time,
one control period of RK4 (:func:`fosmc.kernels.plant.rk4_period`), the stop test
(:func:`fosmc.kernels.chart.stop_code`; on a path :func:`fosmc.kernels.pose.check`), the
measurement (:func:`fosmc.kernels.plant.measure`; on a path the pose plus its noise), the
observation and the reward. No Python runs per robot.

τ_d. The band-limited noise (a multisine, most of τ_d's cost) is evaluated as ``simulate``
tabulates it: its sines by libm at an anchor every :data:`BLOCK` periods of the robot's own
clock and by angle addition in between, with the shared table of
:func:`fosmc.kernels.disturbance.rotations`; the other terms by
:func:`fosmc.kernels.disturbance.tau_d_run` (both from the documented pack of
:func:`fosmc.kernels.disturbance.pack`). The stage time that ends a period starts the next
one, so each period evaluates τ_d at 2S times, not 3S.

Episodes. A reset sub-environment takes the next *realisation* of a pool: the scenario with
its own seed (its disturbance noise and sensor noise), and with ``randomize=True`` its own draw
from ``[uncertainty]`` — initial state, true robot, τ_d — compiled in one batch by
:class:`fosmc.problem.Problem` (a pool of ``pool`` ≥ B realisations, max(B, 64) by default,
drawn again when used up). The pool's scenario seeds come from the generator that
``reset(seed=s)`` seeds, so a seed and the actions fix every episode of every
sub-environment bit for bit (:attr:`TrackingVectorEnv.episode_seeds` names them). A
sub-environment whose realisation has scenario seed k runs the episode of ``TrackingEnv``
reset with ``options={"scenario_seed": k}``, to rounding (the multisine's sines by angle
addition there by libm: states within 10⁻¹² over 1.5 s, ``tests/test_interop_gym.py``).
Sensor noise, when the scenario has any, is drawn per step from the environment's generator
(not from the scenario seed's stream as ``TrackingEnv`` does).

Not here: a residual on a shipped controller (a controller's state cannot be restarted run
by run) and MuJoCo (one model per robot, stepped from Python): use
``gymnasium.make_vec(..., vectorization_mode="sync")`` over :class:`~fosmc.interop.gym.TrackingEnv`.

References
----------
.. [1] Gymnasium documentation, "Vector environments" and "Autoreset modes".
.. [2] Kumar & Chaudhary 2025, eq. (2.1)–(2.6).
"""

from __future__ import annotations

import math
import threading
from typing import Any

import gymnasium
import numba
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from fosmc.config import Scenario, per_run
from fosmc.interop.gym import TrackingTask, scenario_for
from fosmc.kernels import chart as _chart
from fosmc.kernels import disturbance as _kd
from fosmc.kernels import kinematic as _kin
from fosmc.kernels import plant as _kp
from fosmc.kernels import pose as _pose
from fosmc.kernels._jit import njit
from fosmc.kernels.stops import Stop
from fosmc.problem import Problem

__all__ = ["TrackingVectorEnv"]

N_OBS = 10
#: Control periods between the multisine's anchors (libm), angle addition in between: simulate's
#: block (:mod:`fosmc.loop.tables`), so a robot's multisine sines round as simulate's do.
BLOCK = 512


@njit(inline="always")
def _observe(OBS, b, n, N, chi0, chi1, rate0, rate1, REF, LOW, HIGH):
    """The observation of :meth:`fosmc.interop.gym.TrackingTask.observation` into OBS[b] (10,) float32."""
    v = (REF[n, 0, 0] - chi0, REF[n, 0, 1] - chi1, REF[n, 1, 0] - rate0, REF[n, 1, 1] - rate1, rate0, rate1, chi1,
         REF[n, 2, 0], REF[n, 2, 1], n / N)
    for j in range(10):
        value = np.float32(v[j]) if math.isfinite(v[j]) else np.float32(0.0)
        OBS[b, j] = min(max(value, LOW[j]), HIGH[j])


@njit(inline="always")
def _tau_d(t, q, b, KR, PR, SR, PM, ROT, ANCHOR, out):
    """τ_d(t) of robot b into out (3,): the multisine terms by angle addition from the robot's
    anchor (``ANCHOR[b]``: sin, cos of every sine at its block start, ``q`` stage times δ
    before t; ``ROT`` from :func:`fosmc.kernels.disturbance.rotations`), the other terms by
    :func:`fosmc.kernels.disturbance.tau_d_run` (pack ``KR, PR, SR``)."""
    _kd.tau_d_run(t, b, KR, PR, SR, out)
    for j in range(PM.shape[0]):
        v0, v1, v2 = 0.0, 0.0, 0.0
        for k in range(PM.shape[3]):
            sine = ANCHOR[b, j, k, 0] * ROT[j, q, 0, k] + ANCHOR[b, j, k, 1] * ROT[j, q, 1, k]
            v0 += sine * PM[j, b, 0, k]
            v1 += sine * PM[j, b, 1, k]
            v2 += sine * PM[j, b, 2, k]
        out[0] += v0
        out[1] += v1
        out[2] += v2


@njit(inline="always")
def _anchor(t, b, SM, ANCHOR):
    """sin θ₀, cos θ₀ of every multisine sine at t (θ₀ = ω t + φ), by libm."""
    for j in range(SM.shape[0]):
        for k in range(SM.shape[2]):
            theta = SM[j, 0, k] * t + SM[j, 1, k]
            ANCHOR[b, j, k, 0], ANCHOR[b, j, k, 1] = math.sin(theta), math.cos(theta)


@njit(inline="always")
def _copy_rows(POOL, k, OUT, b):
    """OUT[:, b] = POOL[:, k] (or POOL[:, 0] when the pool has one row for all) for (terms, rows, 3, W) packs."""
    kp = k if POOL.shape[1] > 1 else 0
    for q in range(OUT.shape[0]):
        for i in range(3):
            for j in range(OUT.shape[3]):
                OUT[q, b, i, j] = POOL[q, kp, i, j]


@njit(inline="always")
def _restart(b, POOL_IDX, POOL_X0, POOL_PP, POOL_PR, POOL_PM, POOL_MAXERR, POOL_LIMIT, X, PP, PR, PM, MAXERR, LIMIT,
             STEP, RESET, has_d, KR, SR, SM, ROT, ANCHOR, DLAST, REW, TERM, TRUNC):
    """Sub-environment b takes its next realisation of the pool (state, robot, τ_d, bounds), sample 0."""
    k = POOL_IDX[b]
    for j in range(5):
        X[b, j] = POOL_X0[k, j]
    for j in range(PP.shape[1]):
        PP[b, j] = POOL_PP[k, j]
    _copy_rows(POOL_PR, k, PR, b)
    _copy_rows(POOL_PM, k, PM, b)
    MAXERR[b, 0], MAXERR[b, 1] = POOL_MAXERR[k, 0], POOL_MAXERR[k, 1]
    LIMIT[b] = POOL_LIMIT[k]
    STEP[b] = 0
    RESET[b] = False
    if has_d:
        _anchor(0.0, b, SM, ANCHOR)
        _tau_d(0.0, 0, b, KR, PR, SR, PM, ROT, ANCHOR, DLAST[b])
    REW[b], TERM[b], TRUNC[b] = 0.0, False, False


@njit(inline="always")
def _period(b, n, x, tau0, tau1, PP, PR, PM, KR, SR, SM, ROT, ANCHOR, block, has_d, h, S, DIST, DLAST):
    """One control period of robot b from sample n, τ held: τ_d at its stage times, then RK4; the new state."""
    if has_d:
        # τ_d at the stage times t_n + q δ, δ = h / (2S), q = 0 … 2S, of the robot's own episode time
        # (the times simulate tabulates): q = 0 is the last period's end, kept; q = 2S is t_{n+1} = (n + 1) h.
        # The multisine's anchor moves every `block` periods, as simulate's tables do.
        offset = 2 * S * (n % block)
        delta = 0.5 * (h / S)
        t_n = n * h
        for i in range(S):
            for j in range(3):
                q = 2 * i + j
                if q == 0:
                    for c in range(3):
                        DIST[b, 0, c] = DLAST[b, c]
                elif j == 0:  # the previous substep's end: the same time
                    for c in range(3):
                        DIST[b, 3 * i, c] = DIST[b, 3 * i - 1, c]
                else:
                    _tau_d((n + 1) * h if q == 2 * S else t_n + q * delta, offset + q, b, KR, PR, SR, PM, ROT, ANCHOR,
                           DIST[b, 3 * i + j])
        for c in range(3):
            DLAST[b, c] = DIST[b, 3 * S - 1, c]
        if (n + 1) % block == 0:
            _anchor((n + 1) * h, b, SM, ANCHOR)
    return _kp.rk4_period(x, math.sin(x[2]), math.cos(x[2]), tau0, tau1, PP[b], DIST, b, has_d, h, S)


@njit(inline="always")
def _torques(ACTION, b, scale, limit):
    """τ = sat(s a) of robot b's action (clipped to [−1, 1])."""
    a0 = min(max(np.float64(ACTION[b, 0]), -1.0), 1.0)
    a1 = min(max(np.float64(ACTION[b, 1]), -1.0), 1.0)
    return min(max(scale * a0, -limit), limit), min(max(scale * a1, -limit), limit)


@njit
def _run_range(lo, hi, args):
    """One step of sub-environments lo … hi − 1 (a reset for those flagged), on the chart.

    The arguments are unpacked once for the range: unpacked per robot, numba counts a reference
    to each of the ~40 arrays at every robot-step, which cost more than the robot's physics.
    """
    (ACTION, X, STEP, RESET, POOL_IDX, POOL_X0, POOL_PP, POOL_PR, POOL_PM, POOL_MAXERR, POOL_LIMIT,
     PP, PR, PM, MAXERR, LIMIT, KR, SR, SM, ROT, ANCHOR, block, has_d, REF, N, h, S, scale, NOISE, has_noise,
     w0, w1, lam, min_abs_sin, LOW, HIGH, DIST, DLAST, OBS, REW, TERM, TRUNC) = args
    for b in range(lo, hi):
        bn = b if has_noise else 0
        if RESET[b]:
            _restart(b, POOL_IDX, POOL_X0, POOL_PP, POOL_PR, POOL_PM, POOL_MAXERR, POOL_LIMIT, X, PP, PR, PM, MAXERR,
                     LIMIT, STEP, RESET, has_d, KR, SR, SM, ROT, ANCHOR, DLAST, REW, TERM, TRUNC)
            x = (X[b, 0], X[b, 1], X[b, 2], X[b, 3], X[b, 4])
            chi0, chi1, rate0, rate1 = _kp.measure(x, math.sin(x[2]), NOISE[bn, 0], NOISE[bn, 1], NOISE[bn, 2],
                                                   NOISE[bn, 3])
            _observe(OBS, b, 0, N, chi0, chi1, rate0, rate1, REF, LOW, HIGH)
            continue
        n = STEP[b]
        tau0, tau1 = _torques(ACTION, b, scale, LIMIT[b])
        x = (X[b, 0], X[b, 1], X[b, 2], X[b, 3], X[b, 4])
        x = _period(b, n, x, tau0, tau1, PP, PR, PM, KR, SR, SM, ROT, ANCHOR, block, has_d, h, S, DIST, DLAST)
        n += 1
        STEP[b] = n
        for j in range(5):
            X[b, j] = x[j]
        sin_theta = math.sin(x[2])
        code = _chart.stop_code(x, sin_theta, REF[n, 0, 0] - x[1], REF[n, 0, 1] - x[2], min_abs_sin, MAXERR[b, 0],
                                MAXERR[b, 1])
        effort = lam * (tau0 * tau0 + tau1 * tau1)
        if code != Stop.RUNNING:
            bound = w0 * MAXERR[b, 0] * MAXERR[b, 0] + w1 * MAXERR[b, 1] * MAXERR[b, 1]
            REW[b] = -h * (effort + (N - n + 1) * bound)
        else:
            e0, e1 = REF[n, 0, 0] - x[1], REF[n, 0, 1] - x[2]
            REW[b] = -h * ((w0 * e0 * e0 + w1 * e1 * e1) + effort)
        TERM[b] = code != Stop.RUNNING
        TRUNC[b] = code == Stop.RUNNING and n == N
        RESET[b] = TERM[b] or TRUNC[b]  # next-step autoreset
        chi0, chi1, rate0, rate1 = _kp.measure(x, sin_theta, NOISE[bn, 0], NOISE[bn, 1], NOISE[bn, 2], NOISE[bn, 3])
        _observe(OBS, b, n, N, chi0, chi1, rate0, rate1, REF, LOW, HIGH)


@njit(inline="always")
def _observe_pose(OBS, b, n, N, x, sin_theta, NOISE, bn, REF, LOW, HIGH):
    """The observation of :meth:`fosmc.interop.gym.TrackingTask.pose_observation` into OBS[b] (10,) float32:
    the measured pose (the state plus the noise row, :func:`fosmc.kernels.pose.measure`) against row n."""
    theta = x[2] + NOISE[bn, 2]
    sin_m = sin_theta if theta == x[2] else math.sin(theta)
    meas = (x[0] + NOISE[bn, 0], x[1] + NOISE[bn, 1], theta, x[3] + NOISE[bn, 3], x[4] + NOISE[bn, 4], sin_m,
            math.cos(theta))
    e_x, e_y, _, _, e_t = _kin.pose_error(meas, REF, n)
    v = (e_x, e_y, e_t, meas[3], meas[4], REF[n, 3], REF[n, 4], REF[n, 5], REF[n, 6], n / N)
    for j in range(10):
        value = np.float32(v[j]) if math.isfinite(v[j]) else np.float32(0.0)
        OBS[b, j] = min(max(value, LOW[j]), HIGH[j])


@njit
def _run_range_pose(lo, hi, args):
    """``_run_range`` on a plane path: the pose task's stop test (:func:`fosmc.kernels.pose.check`),
    measurement, observation and cost."""
    (ACTION, X, STEP, RESET, POOL_IDX, POOL_X0, POOL_PP, POOL_PR, POOL_PM, POOL_MAXERR, POOL_LIMIT,
     PP, PR, PM, MAXERR, LIMIT, KR, SR, SM, ROT, ANCHOR, block, has_d, REF, N, h, S, scale, NOISE, has_noise,
     w0, w1, lam, min_abs_sin, LOW, HIGH, DIST, DLAST, OBS, REW, TERM, TRUNC) = args
    for b in range(lo, hi):
        bn = b if has_noise else 0
        if RESET[b]:
            _restart(b, POOL_IDX, POOL_X0, POOL_PP, POOL_PR, POOL_PM, POOL_MAXERR, POOL_LIMIT, X, PP, PR, PM, MAXERR,
                     LIMIT, STEP, RESET, has_d, KR, SR, SM, ROT, ANCHOR, DLAST, REW, TERM, TRUNC)
            x = (X[b, 0], X[b, 1], X[b, 2], X[b, 3], X[b, 4])
            _observe_pose(OBS, b, 0, N, x, math.sin(x[2]), NOISE, bn, REF, LOW, HIGH)
            continue
        n = STEP[b]
        tau0, tau1 = _torques(ACTION, b, scale, LIMIT[b])
        x = (X[b, 0], X[b, 1], X[b, 2], X[b, 3], X[b, 4])
        x = _period(b, n, x, tau0, tau1, PP, PR, PM, KR, SR, SM, ROT, ANCHOR, block, has_d, h, S, DIST, DLAST)
        n += 1
        STEP[b] = n
        for j in range(5):
            X[b, j] = x[j]
        sin_theta, cos_theta = math.sin(x[2]), math.cos(x[2])
        code = _pose.check(x, sin_theta, cos_theta, (REF, REF, MAXERR[b, 0], MAXERR[b, 1], 0.0, 0.0), n)
        effort = lam * (tau0 * tau0 + tau1 * tau1)
        if code != Stop.RUNNING:
            bound = w0 * MAXERR[b, 0] * MAXERR[b, 0] + w1 * MAXERR[b, 1] * MAXERR[b, 1]
            REW[b] = -h * (effort + (N - n + 1) * bound)
        else:
            e_x, e_y, _, _, e_t = _kin.pose_error((x[0], x[1], x[2], x[3], x[4], sin_theta, cos_theta), REF, n)
            REW[b] = -h * ((w0 * (e_x * e_x + e_y * e_y) + w1 * e_t * e_t) + effort)
        TERM[b] = code != Stop.RUNNING
        TRUNC[b] = code == Stop.RUNNING and n == N
        RESET[b] = TERM[b] or TRUNC[b]  # next-step autoreset
        _observe_pose(OBS, b, n, N, x, sin_theta, NOISE, bn, REF, LOW, HIGH)


@njit
def step_all(args):
    """Every sub-environment, one after another (args[1] is X (B, 5)), on the chart."""
    _run_range(0, args[1].shape[0], args)


@njit
def step_all_pose(args):
    """``step_all`` on a plane path."""
    _run_range_pose(0, args[1].shape[0], args)


@njit(parallel=True)
def step_all_parallel(args, chunks):
    """``step_all`` with the sub-environments shared among numba's threads, ``chunks`` ranges."""
    B = args[1].shape[0]
    size = (B + chunks - 1) // chunks
    for c in numba.prange(chunks):
        lo = np.int64(c) * size
        _run_range(lo, min(lo + size, B), args)


@njit(parallel=True)
def step_all_pose_parallel(args, chunks):
    """``step_all_parallel`` on a plane path."""
    B = args[1].shape[0]
    size = (B + chunks - 1) // chunks
    for c in numba.prange(chunks):
        lo = np.int64(c) * size
        _run_range_pose(lo, min(lo + size, B), args)


#: numba's thread pool is process-wide: one parallel step at a time, whatever the Python threads.
_PARALLEL = threading.Lock()


class TrackingVectorEnv(gymnasium.vector.VectorEnv):
    """B robots of :class:`fosmc.interop.gym.TrackingEnv`, stepped in one compiled call.

    Parameters
    ----------
    num_envs : int
        B, the number of robots.
    scenario : str or Scenario
        As for ``TrackingEnv`` (the model plant; RK4 time stepping).
    controller : None
        Only None (direct torque actions); see the module docstring.
    randomize, action_scale, error_weights, torque_weight, velocity_bound
        As for ``TrackingEnv``.
    threads : int
        numba threads sharing the robots of a step (1, the default: a serial kernel in the calling
        thread). As for ``fosmc.simulate``: with numba's OpenMP layer a process that used
        threads > 1 must not fork workers that do too (use ``spawn``); on a shared machine
        ``OMP_WAIT_POLICY=PASSIVE`` keeps the idle threads from spinning between steps.
    pool : int, optional
        Realisations compiled at a time, >= B (default max(B, 64)).

    Attributes
    ----------
    task : TrackingTask
        The spaces, the reference table and the cost (shared with ``TrackingEnv``).
    episode_seeds : (B,) int64 array
        The scenario seed of each robot's current episode.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario: str | Scenario = "paper", controller: str | None = None, *,
                 plant: str | None = None, randomize: bool = False, action_scale: float | None = None,
                 error_weights=(1.0, 1.0), torque_weight: float = 1e-3, velocity_bound: float = 10.0,
                 threads: int = 1, pool: int | None = None, render_mode: str | None = None) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"`num_envs` must be an int >= 1, got {num_envs!r}")
        if controller is not None:
            raise ValueError(f"`controller` must be None in the batched environment (got {controller!r}): a "
                             "controller's state cannot be restarted robot by robot; for a residual use "
                             "gymnasium.make_vec(..., vectorization_mode='sync')")
        if render_mode is not None:
            raise ValueError(f"`render_mode` must be None (this environment does not render), got {render_mode!r}")
        scn = scenario_for(scenario, plant)
        if scn.plant.kind != "model":
            raise ValueError("the batched environment runs fosmc's model plant (`plant.kind` = 'model'); for MuJoCo use "
                             "gymnasium.make_vec(..., vectorization_mode='sync')")
        if scn.time.integrator != "rk4":
            raise ValueError(f"the batched environment steps RK4; `time.integrator` must be 'rk4', got "
                             f"{scn.time.integrator!r}")
        if randomize and scn.uncertainty is None:
            raise ValueError(f"`randomize` needs an [uncertainty] table, and scenario {scn.name!r} has none")
        if not (isinstance(threads, (int, np.integer)) and 1 <= threads <= numba.config.NUMBA_NUM_THREADS):
            raise ValueError(f"`threads` must be an int in [1, {numba.config.NUMBA_NUM_THREADS}], got {threads!r}")
        B = int(num_envs)
        if pool is not None and not (isinstance(pool, (int, np.integer)) and pool >= B):
            raise ValueError(f"`pool` must be an int >= `num_envs` = {B}, got {pool!r}")
        self.pool_size = max(B, 64) if pool is None else int(pool)
        self.task = task = TrackingTask.from_scenario(scn, action_scale=action_scale, error_weights=error_weights,
                                                      torque_weight=torque_weight, velocity_bound=velocity_bound)
        self.scenario, self.randomize, self.threads = scn, bool(randomize), int(threads)
        self._pose = task.task == "pose"
        self.num_envs = B
        self.render_mode = None
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.single_observation_space = spaces.Box(task.low, task.high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(B, 2), dtype=np.float32)
        self.observation_space = spaces.Box(np.tile(task.low, (B, 1)), np.tile(task.high, (B, 1)), dtype=np.float32)
        # The structure every realisation shares (τ_d's term kinds and shared frequencies), from one compile.
        probe = Problem.from_scenarios(scn)
        self._has_d = probe.disturbance is not None
        kind, par, shared = _kd.pack(probe.disturbance, 1)
        self._ms = kind == _kd.MULTISINE  # the terms evaluated by angle addition (the bulk of τ_d's cost)
        if self._ms.all():  # no other term: a zero step for tau_d_run, as pack gives for no terms
            self._kind_rest, self._shared_rest = np.array([_kd.STEP]), np.zeros((1, 2, shared.shape[2]))
        else:
            self._kind_rest, self._shared_rest = kind[~self._ms], shared[~self._ms]
        self._shared_ms = np.ascontiguousarray(shared[self._ms])
        S = scn.time.substeps
        # cos/sin(ω q δ), δ = h/(2S), for the stage times of one block of periods after its anchor
        self._rot, _ = _kd.rotations(kind[self._ms], par[self._ms], self._shared_ms, 0.5 * (scn.time.step / S),
                                     2 * S * BLOCK + 1)
        self._x = np.zeros((B, 5))
        self._step = np.zeros(B, dtype=np.int64)
        self._reset = np.ones(B, dtype=np.bool_)
        self._pool_idx = np.zeros(B, dtype=np.int64)
        self._pp = np.zeros((B, _kp.N_PLANT))
        self._par_rest = np.zeros((len(self._kind_rest), B, 3, par.shape[3]))
        self._par_ms = np.zeros((int(self._ms.sum()), B, 3, par.shape[3]))
        self._anchor = np.zeros((B, int(self._ms.sum()), par.shape[3], 2))
        self._maxerr = np.zeros((B, 2))
        self._limit = np.zeros(B)
        self._dist = np.zeros((B, 3 * scn.time.substeps, 3))
        self._dlast = np.zeros((B, 3))  # τ_d at each robot's current sample time
        width = 5 if self._pose else 4
        self._noise_zero = np.zeros((1, width))
        self._std = np.zeros((B, width))  # each robot's sensor-noise standard deviations [y, Θ, ẏ, Θ̇] ([x, y, Θ, v, ω])
        self._noisy = False
        self._pool = None
        self._pool_next = 0
        self.episode_seeds = np.zeros(B, dtype=np.int64)
        self._started = False

    # ------------------------------------------------------------------ realisations
    def _draw_pool(self) -> None:
        """Compile the next ``pool_size`` realisations in one batch."""
        seeds = self.np_random.integers(0, 2**63 - 1, size=self.pool_size)
        if self.randomize:
            from fosmc.experiments.engine.montecarlo import run_scenario

            runs = [run_scenario(self.scenario, int(s), 0)[0] for s in seeds]
        else:
            # Only the seed changes (an int >= 0, as the schema requires): no revalidation needed.
            runs = [self.scenario.model_copy(update={"seed": int(s)}) for s in seeds]
        problem = Problem.from_scenarios(runs)
        P = problem.batch_size
        # The term kinds and the multisine's frequencies are the base scenario's (structural; a draw
        # from [uncertainty] changes amplitudes, phases and the sinusoids' own frequencies only).
        _, par, _ = _kd.pack(problem.disturbance, P)
        limit = np.full(P, np.inf) if problem.torque_limit is None else problem.torque_limit[:, 0].copy()
        fields = ("sensor.noise_pose", "sensor.noise_nu") if self._pose else ("sensor.noise_chi", "sensor.noise_chi_dot")
        std = np.concatenate([per_run(runs, f) for f in fields], axis=1)
        rest = par[~self._ms] if not self._ms.all() else np.zeros((1,) + par.shape[1:])
        self._pool = dict(x0=np.ascontiguousarray(problem.x0), pp=np.ascontiguousarray(problem.plant.kernel_constants(P)),
                          par_rest=np.ascontiguousarray(rest), par_ms=np.ascontiguousarray(par[self._ms]),
                          maxerr=np.ascontiguousarray(np.broadcast_to(problem.max_error, (P, 2))),
                          limit=np.minimum(limit, self.task.torque_limit), seeds=seeds, std=std)
        self._min_abs_sin = problem.min_abs_sin
        self._pool_next = 0

    def _assign(self) -> None:
        """Give each sub-environment due for a reset the next realisation."""
        due = np.flatnonzero(self._reset)
        if not due.size:
            return
        if self._pool is None or self._pool_next + due.size > self.pool_size:
            self._draw_pool()
        idx = self._pool_next + np.arange(due.size)
        self._pool_idx[due] = idx
        self.episode_seeds[due] = self._pool["seeds"][idx]
        self._std[due] = self._pool["std"][idx]
        self._noisy = bool(np.any(self._std))
        self._pool_next = int(idx[-1]) + 1

    # ------------------------------------------------------------------ the compiled step
    def _noise(self) -> tuple[np.ndarray, bool]:
        if not self._noisy:
            return self._noise_zero, False
        std = self._std
        return np.ascontiguousarray(self.np_random.standard_normal(std.shape) * std), True

    def _call(self, actions: np.ndarray):
        task = self.task
        B = self.num_envs
        obs = np.empty((B, N_OBS), dtype=np.float32)
        rew, term, trunc = np.zeros(B), np.zeros(B, dtype=np.bool_), np.zeros(B, dtype=np.bool_)
        noise, has_noise = self._noise()
        pool = self._pool
        args = (actions, self._x, self._step, self._reset, self._pool_idx, pool["x0"], pool["pp"], pool["par_rest"],
                pool["par_ms"], pool["maxerr"], pool["limit"], self._pp, self._par_rest, self._par_ms, self._maxerr,
                self._limit, self._kind_rest, self._shared_rest, self._shared_ms, self._rot, self._anchor, BLOCK,
                self._has_d, task.reference, task.n_steps, task.h, self.scenario.time.substeps,
                task.action_scale, noise, has_noise, float(task.error_weights[0]), float(task.error_weights[1]),
                task.torque_weight, self._min_abs_sin, task.low, task.high, self._dist, self._dlast, obs, rew, term, trunc)
        if self.threads == 1:
            (step_all_pose if self._pose else step_all)(args)
        else:
            with _PARALLEL:
                numba.set_num_threads(self.threads)
                # a few ranges per thread: a late thread takes fewer
                (step_all_pose_parallel if self._pose else step_all_parallel)(args, 8 * self.threads)
        return obs, rew, term, trunc

    # ------------------------------------------------------------------ the API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"`options` are not used by the batched environment, got {sorted(options)}")
        self._pool = None
        self._reset[:] = True
        self._assign()
        obs, _, _, _ = self._call(np.zeros((self.num_envs, 2), dtype=np.float32))
        self._started = True
        return obs, {}

    def step(self, actions):
        if not self._started:
            raise RuntimeError("TrackingVectorEnv.step called before reset")
        actions = np.ascontiguousarray(actions, dtype=np.float32)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"`actions` must have shape ({self.num_envs}, 2), got {actions.shape}")
        self._assign()
        obs, rew, term, trunc = self._call(actions)
        return obs, rew, term, trunc, {}

    @property
    def episode_steps(self) -> np.ndarray:
        """Steps taken in each sub-environment's current episode, (B,) (a copy)."""
        return self._step.copy()

    @property
    def state(self) -> np.ndarray:
        """The true plant state [x, y, Θ, v, ω] of each robot, (B, 5) (a copy)."""
        return self._x.copy()
