"""The closed loop: plant, controller, integrator and recorder meet here and nowhere else.

Sampled-data loop on the control grid t_n = n h, n = 0 … N::

    measure   χ, χ̇ from the plant state (plus sensor noise)
    control   u = controller.step(t_n, measurement, χ_d(t_n), state)
    actuate   τ = sat((TᵀB)⁻¹ u)  with the nominal chart and the torque limit
    record    every requested series at t_n
    advance   x(t_{n+1}) from x(t_n) with τ held, by the integrator

A run that leaves the valid region (non-finite state, heading in the chart's singular band,
tracking error beyond ``stop.max_error``) is stopped: its state is frozen, its series hold
NaN from that sample on, ``success`` is False and ``message`` says when and why. Other runs
of the batch go on. ``throw=True`` raises :class:`SimulationError` instead.
"""

from __future__ import annotations

import time as _time
from typing import Callable, Sequence

import numpy as np

from fosmc._version import __version__
from fosmc.config import Scenario
from fosmc.controllers import Controller, Measurement, build_controller
from fosmc.problem import Problem
from fosmc.result import Result

__all__ = ["simulate", "SimulationError", "DEFAULT_SERIES"]

#: Series recorded when ``record`` is not given (plus the controller's diagnostics).
DEFAULT_SERIES = (
    "x", "chi", "chi_dot", "chi_d", "chi_d_dot", "chi_d_ddot", "error", "error_rate", "u", "tau", "tau_command",
    "tau_d", "x_d",
)
# Saved inside the loop; everything else is derived from them (and the reference and
# disturbance, which are functions of t alone) after the loop, vectorised over time.
_LOOP_SERIES = {"x": 5, "u": 2, "tau": 2, "tau_command": 2}
_NEEDS_STATE = {"x", "chi", "chi_dot", "error", "error_rate"}


class SimulationError(RuntimeError):
    """A run stopped before the final time (raised only with ``throw=True``)."""


class _DisturbanceTable:
    """τ_d(t) for the integrator, tabulated ahead for blocks of control periods.

    τ_d depends on t alone, so its values at every stage time of the next ``block`` periods
    come from one vectorised ``sample_grid`` call instead of a call per stage. The table is
    keyed by the exact float times the integrator will ask for (``stage_times``); any other
    time (an adaptive integrator) falls back to a direct call.
    """

    def __init__(self, disturbance, integrator, h: float, n_steps: int, batch: int, block: int = 250):
        self._fn = disturbance
        self._integrator, self._h, self._n_steps, self._block = integrator, h, n_steps, block
        self._table: dict[float, np.ndarray] = {}
        self._end = 0
        self._tabulate = disturbance is not None and integrator.stage_times(0.0, h) is not None

    def prepare(self, n: int) -> None:
        """Make sure the stage times of period ``n`` are tabulated."""
        if not self._tabulate or n < self._end:
            return
        end = min(n + self._block, self._n_steps)
        times = sorted({s for k in range(n, end) for s in self._integrator.stage_times(k * self._h, self._h)})
        values = self._fn.sample_grid(np.array(times))
        self._table = dict(zip(times, values))
        self._end = end

    def __call__(self, t: float) -> np.ndarray | None:
        if self._fn is None:
            return None  # the plant then skips the disturbance terms
        value = self._table.get(t)
        return self._fn(t) if value is None else value


def _why(problem: Problem, x: np.ndarray, error: np.ndarray, b: int, t: float) -> str:
    if b in problem.integrator.failures:
        return f"stopped at t = {t:.4f} s: {problem.integrator.failures[b]}"
    if not np.all(np.isfinite(x[b])):
        return f"stopped at t = {t:.4f} s: the state became non-finite"
    theta = x[b, 2]
    if abs(np.sin(theta)) < problem.min_abs_sin:
        return (f"stopped at t = {t:.4f} s: heading Θ = {theta:.4f} rad ({np.degrees(theta):.1f}°) entered the singular "
                f"band |sin Θ| < {problem.min_abs_sin:g} of the chart χ = [y, Θ]")
    bound = problem.max_error[b]
    over = np.abs(error[b]) > bound
    label = ("y", "Θ")[int(np.argmax(over))] if over.any() else "y"
    k = 0 if label == "y" else 1
    unit = ("m", "rad")[k]
    return (f"stopped at t = {t:.4f} s: tracking error |χ̄_{label}| = {abs(error[b, k]):.4g} {unit} exceeded the bound "
            f"{bound[k]:g} {unit} (stop.max_error)")


def simulate(
    scenario: Scenario | Sequence[Scenario] | Problem,
    controller: str | Controller | None = None,
    *,
    record: Sequence[str] | None = None,
    every: int = 1,
    throw: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Result:
    """Simulate the closed loop for one scenario or a batch of scenarios.

    Parameters
    ----------
    scenario : Scenario, sequence of Scenario, or Problem
        One run, or B runs simulated together along the batch axis.
    controller : str or Controller, optional
        A registry name (built for these scenarios), a ready controller, or None for the
        first of ``scenario.controllers``.
    record : sequence of str, optional
        Series to keep (default :data:`DEFAULT_SERIES` plus the controller's diagnostics).
        Asking for fewer saves memory in large batches.
    every : int
        Keep every ``every``-th sample (1 keeps the whole control grid).
    throw : bool
        Raise :class:`SimulationError` at the first run that stops early.
    progress : callable, optional
        ``progress(done, total)`` called about a hundred times during the run.

    Returns
    -------
    Result
        Series shaped (n_t, B, ...), ``success`` and ``message`` per run, and metadata
        (scenarios, controller and integrator description, version, wall time).

    Notes
    -----
    The recorded χ, χ̇ and χ̄ are the true ones; the controller sees them through the sensor
    noise, if any. ``tau_command`` is the torque before the actuator limit, ``tau`` after.
    Every series holds the sample at t_N = T too: the controller is stepped there as at any
    sample, so u and τ at T are what it commands at the final time (they are recorded, and
    count in the torque metrics, but no plant step follows them).
    """
    problem = scenario if isinstance(scenario, Problem) else Problem.from_scenarios(scenario)
    if controller is None:
        controller = problem.scenarios[0].controllers[0]
    ctrl = build_controller(controller, problem.scenarios) if isinstance(controller, str) else controller
    if not isinstance(ctrl, Controller):
        raise TypeError(f"`controller` must be a registry name or a Controller, got {type(controller).__name__}")
    if problem.scenarios[0].plant.kind == "mujoco":  # the robot on a physics engine: fosmc.plants.mujoco
        from fosmc.plants.mujoco import simulate_mujoco

        return simulate_mujoco(problem, ctrl, record=record, every=every, throw=throw, progress=progress)
    if int(every) != every or every < 1:
        raise ValueError(f"`every` must be an integer >= 1, got {every!r}")
    names = tuple(DEFAULT_SERIES + ctrl.diagnostics) if record is None else tuple(record)
    known = set(DEFAULT_SERIES) | set(ctrl.diagnostics)
    for name in names:
        if name not in known:
            raise ValueError(f"`record` names an unknown series {name!r}; known: {', '.join(sorted(known))}")
    loop_names = [n for n in names if n in _LOOP_SERIES or n in ctrl.diagnostics]
    if _NEEDS_STATE.intersection(names) and "x" not in loop_names:
        loop_names.append("x")

    from fosmc.memory import check_simulation  # refuse what would not fit, before allocating (fosmc.memory)
    check_simulation(problem, ctrl, names, every)

    B, N, h = problem.batch_size, problem.n_steps, problem.h
    plant, chart, reference, integrator = problem.plant, problem.chart, problem.reference, problem.integrator
    disturbance = _DisturbanceTable(problem.disturbance, integrator, h, N, B)
    integrator.reset()
    sensor = problem.sensor
    if sensor is not None:
        sensor.reset()
    limit = None if problem.torque_limit is None else np.ascontiguousarray(np.broadcast_to(problem.torque_limit, (B, 2)))
    neg_limit = None if limit is None else -limit
    max_error, min_abs_sin = problem.max_error, problem.min_abs_sin

    n_rec = N // every + 1
    buffers: dict[str, np.ndarray] = {}
    x = problem.x0.copy()
    x_prev = x
    alive = np.ones(B, dtype=bool)
    stop_index = np.full(B, n_rec, dtype=np.int64)
    messages = ["reached the final time"] * B
    frozen: np.ndarray | None = None
    state = None
    t0 = _time.perf_counter()
    report_every = max(1, N // 100)

    with np.errstate(all="ignore"):  # failures are detected explicitly below
        for n in range(N + 1):
            t = n * h
            chi, chi_dot = chart.from_state(x, check=False)
            ref = reference.sample(t).batched(B)
            error = ref.chi - chi
            # A run leaves the valid region: stop it, keep the rest going. NaN fails both tests.
            if not (np.abs(np.sin(x[:, 2])).min() >= min_abs_sin and (np.abs(error) <= max_error).all()):
                ok = (np.abs(np.sin(x[:, 2])) >= min_abs_sin) & (np.abs(error) <= max_error).all(axis=1)
                bad = ~ok & alive
                for b in np.flatnonzero(bad):
                    messages[b] = _why(problem, x, error, b, t)
                    stop_index[b] = -(-n // every)  # first recorded sample at or after n
                    if throw:
                        raise SimulationError(f"run {b} {messages[b]}")
                alive &= ok
                frozen = ~alive
                x[frozen] = x_prev[frozen]  # hold the last valid state; its series become NaN
                chi, chi_dot = chart.from_state(x, check=False)
                error = ref.chi - chi
            if sensor is None:
                measurement = Measurement(chi, chi_dot)
            else:
                noise_chi, noise_rate = sensor.next()
                measurement = Measurement(chi + noise_chi, chi_dot + noise_rate)
            if state is None:
                state = ctrl.init(B, measurement, ref)
            u, state = ctrl.step(t, measurement, ref, state)
            tau_command = chart.wheel_torques(measurement.chi[:, 1], u)  # τ = (TᵀB)⁻¹ u, nominal
            tau = tau_command if limit is None else np.minimum(np.maximum(tau_command, neg_limit), limit)
            if n % every == 0:
                if not buffers:
                    buffers = _allocate(loop_names, n_rec, B, state)
                    diagnostics = [(buffers[name], name) for name in buffers if name not in _LOOP_SERIES]
                    rec_x, rec_u = buffers.get("x"), buffers.get("u")
                    rec_tau, rec_command = buffers.get("tau"), buffers.get("tau_command")
                k = n // every
                if rec_x is not None:
                    rec_x[k] = x
                if rec_u is not None:
                    rec_u[k] = u
                if rec_tau is not None:
                    rec_tau[k] = tau
                if rec_command is not None:
                    rec_command[k] = tau_command
                for buf, name in diagnostics:
                    buf[k] = getattr(state, name)
            if n == N:
                break
            x_prev = x
            disturbance.prepare(n)
            held = plant.held(tau)  # zero-order hold over [t_n, t_n + h)
            x = integrator.step(lambda s, y: held(s, y, disturbance(s)), t, x, h)
            if frozen is not None:
                x[frozen] = x_prev[frozen]
            if progress is not None and n % report_every == 0:
                progress(n, N)
    if progress is not None:
        progress(N, N)
    wall = _time.perf_counter() - t0

    t_grid = np.arange(n_rec) * (h * every)
    series = _derive(names, buffers, t_grid, problem)
    for b in np.flatnonzero(~alive):
        for values in series.values():
            values[stop_index[b]:, b] = np.nan
    metadata = {
        "fosmc_version": __version__,
        "controller": ctrl.describe(),
        "integrator": problem.integrator.describe(),
        "h": h,
        "every": every,
        "wall_time_s": wall,
        "seeds": [s.seed for s in problem.scenarios],
        "runs": [s.to_dict() for s in problem.scenarios],
    }
    return Result(t=t_grid, series=series, success=alive, message=tuple(messages), controller=ctrl.name,
                  metadata=metadata)


def _allocate(names, n_rec, B, state) -> dict[str, np.ndarray]:
    buffers = {}
    for name in names:
        shape = (_LOOP_SERIES[name],) if name in _LOOP_SERIES else np.shape(getattr(state, name))[1:]
        buffers[name] = np.full((n_rec, B) + tuple(shape), np.nan)
    return buffers


def _derive(names, buffers, t_grid, problem: Problem) -> dict[str, np.ndarray]:
    """The requested series, derived from the recorded ones where they are not recorded."""
    series: dict[str, np.ndarray] = {}
    B = problem.batch_size
    x = buffers.get("x")
    ref = problem.reference.sample_grid(t_grid) if {"chi_d", "chi_d_dot", "chi_d_ddot", "error", "error_rate"} & set(names) else None
    chi = chi_dot = None
    if x is not None:
        chi = x[:, :, 1:3].copy()
        chi_dot = np.stack([x[:, :, 3] * np.sin(x[:, :, 2]), x[:, :, 4]], axis=-1)
    shape = (t_grid.shape[0], B, 2)
    for name in names:
        if name in buffers:
            series[name] = buffers[name]
        elif name == "chi":
            series[name] = chi
        elif name == "chi_dot":
            series[name] = chi_dot
        elif name in ("chi_d", "chi_d_dot", "chi_d_ddot"):
            field = {"chi_d": "chi", "chi_d_dot": "chi_dot", "chi_d_ddot": "chi_ddot"}[name]
            series[name] = np.broadcast_to(getattr(ref, field), shape).copy()
        elif name == "error":
            series[name] = ref.chi - chi
        elif name == "error_rate":
            series[name] = ref.chi_dot - chi_dot
        elif name == "tau_d":
            if problem.disturbance is None:
                series[name] = np.zeros((t_grid.shape[0], B, 3))
            else:
                series[name] = np.broadcast_to(problem.disturbance.sample_grid(t_grid), (t_grid.shape[0], B, 3)).copy()
        elif name == "x_d":
            # x_d(t) = x(0) + ∫ ẏ_d cot Θ_d: where x goes if χ tracks χ_d exactly from the start.
            x_d = problem.reference.x_position(t_grid, 0.0)[:, None] + problem.x0[None, :, 0]
            series[name] = x_d[:, :, None]
    if "x" not in names:
        series.pop("x", None)
    return series


# `import fosmc; fosmc.simulate(...)`: the package's `simulate` is this module (importing it
# binds the name, whatever the import order), so the module is made callable as the function.
class _CallableModule(__import__("types").ModuleType):
    def __call__(self, *args, **kwargs):
        return simulate(*args, **kwargs)


__import__("sys").modules[__name__].__class__ = _CallableModule
