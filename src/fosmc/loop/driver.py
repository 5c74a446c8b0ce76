"""The closed loop one sample at a time, in Python, over any plant of the protocol.

The sequence every driver runs, on the control grid t_n = n h, n = 0 … N (docs/design.md,
"The loop")::

    stop?     the plant's own reasons, then the task's test on the true state
    measure   the task's measurement from the plant (χ, χ̇; or the pose and ν), plus the sensor noise
    control   u = controller.step(t_n, measurement, the reference at t_n, state)
    stop?     u (or a diagnostic) non-finite
    actuate   τ = sat(the task's torque map of u) with the nominal robot and the torque limit
    record    x, u, τ, τ_cmd, the diagnostics and the plant's own series, every ``every`` samples
    advance   the plant over [t_n, t_n + h) with τ held

Here it is written once for the plants of :mod:`fosmc.loop.protocol` (MuJoCo; the model plant
with a controller written in plain Python or an integrator that is not compiled), over a
:class:`fosmc.loop.stepper.Stepper` — the sequence's stop tests, measurement, control
(:func:`fosmc.loop.control.control_step`, which the :class:`~fosmc.tracker.Tracker` also runs)
and advance, which the gymnasium environment drives too — with the recording and the stop log
added here. :mod:`fosmc.loop.compiled` is the model plant's
fast path of the same sequence, the whole loop compiled. A stopped run keeps its state at the
previous sample (the plant holds it) and its series become NaN from the stop on; the other
runs go on.
"""

from __future__ import annotations

import numpy as np

from fosmc.controllers.base import CompiledState
from fosmc.kernels.stops import Stop
from fosmc.loop.recording import LOOP_SERIES, LoopOutput, loop_buffers, split
from fosmc.loop.stepper import Stepper
from fosmc.loop.stops import SimulationError, StopLog

__all__ = ["run"]


_RUNNING, _NONFINITE_CONTROL = int(Stop.RUNNING), int(Stop.NONFINITE_CONTROL)  # plain ints: no enum look-up per sample


def _nonfinite(u: np.ndarray, state, diagnostics):
    """(B,) bool of the runs whose u or diagnostics are not finite (the compiled loop's test), or None."""
    rows = [u, state.diag] if isinstance(state, CompiledState) else \
        [u] + [np.asarray(getattr(state, name)) for name in diagnostics]
    bad = None
    for value in rows:
        flat = value.reshape(value.shape[0], -1)
        if np.isfinite(flat.sum()):  # NaN and ±inf propagate through the sum: one call when all is well
            continue
        these = ~np.isfinite(flat).all(axis=1)
        bad = these if bad is None else bad | these
    return bad


def run(problem, ctrl, plant, names, inside, every: int, throw: bool = False, progress=None) -> LoopOutput:
    """The loop of ``ctrl`` on ``plant`` for every run of ``problem`` (module docstring).

    Parameters
    ----------
    problem : fosmc.problem.Problem
    ctrl : Controller
    plant : a plant of :mod:`fosmc.loop.protocol`
    names, inside : sequences of str
        Every requested series, and the ones recorded inside the loop
        (:func:`fosmc.loop.recording.series_names`).
    every : int
        Keep every ``every``-th sample.
    throw : bool
        Raise :class:`~fosmc.loop.stops.SimulationError` at the first run that stops.
    progress : callable, optional
        ``progress(done, total)``, about a hundred times.
    """
    B, N, h = problem.batch_size, problem.n_steps, problem.h
    n_rec = N // every + 1
    loop = Stepper(problem, plant)  # the tables, the stop tests, the measurement, the control and the advance
    task = loop.task
    rec, _ = loop_buffers([n for n in inside if n in LOOP_SERIES], n_rec, B, {})
    diagnostics = tuple(getattr(ctrl, "diagnostics", ()))
    kept_diag = [n for n in inside if n in diagnostics]
    wanted = set(names) | ({"chi_dot"} if "error_rate" in names else set())
    own = {name: np.full((n_rec, B) + tuple(shape), np.nan) for name, shape in plant.records.items() if name in wanted}
    diag: dict[str, np.ndarray] = {}
    stops = StopLog(B, task.ref_width)
    running = np.ones(B, dtype=bool)
    loop.reset()
    state = None
    report_every = max(1, N // 100)

    def stop(runs, n, codes, x, ref_chi, details=None):
        stops.stop(runs, n, codes, x, ref_chi, details)
        running[runs] = False
        if throw:
            raise SimulationError(f"run {int(runs[0])} {stops.message(int(runs[0]), problem)}")

    for n in range(N + 1):
        # stop? the plant's own reasons (and what it could not advance last period), then the task's
        codes, details = loop.check()
        if codes.any():
            new = np.flatnonzero(running & (codes != _RUNNING))
            if new.size:
                stop(new, n, codes, plant.state(), loop.stop_reference(), details)
                plant.hold(new)  # the last valid state; its series become NaN
        # measure, control, actuate
        measurement = loop.measure()
        if state is None:
            state = ctrl.init(B, type(measurement)(*(m.copy() for m in measurement)), loop.reference())
        u, tau_command, tau, state = loop.control(ctrl, state, measurement)
        nonfinite = _nonfinite(u, state, diagnostics)
        if nonfinite is not None:
            bad = np.flatnonzero(running & nonfinite)
            if bad.size:
                codes[bad] = _NONFINITE_CONTROL
                stop(bad, n, codes, plant.state(), loop.stop_reference())
        # record
        if n % every == 0:
            k = n // every
            for name, value in (("x", plant.state()), ("u", u), ("tau", tau), ("tau_command", tau_command)):
                if rec[name].shape[1]:
                    rec[name][:, k] = value
            for name in kept_diag:
                value = np.asarray(getattr(state, name))
                if name not in diag:
                    diag[name] = np.full((n_rec,) + value.shape, np.nan)
                diag[name][k] = value
            if own:
                plant.record(k, own)
        if n == N:
            break
        # advance
        loop.advance(tau, running)
        if progress is not None and n % report_every == 0:
            progress(n, N)
    buffers = {**split(rec, None, [n for n in inside if n in LOOP_SERIES], {}), **diag, **own}
    return LoopOutput(buffers, stops, loop.tables.reference.grid if every == 1 else None)
