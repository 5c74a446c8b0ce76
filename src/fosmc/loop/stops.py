"""Why and when each run stopped, and the one table of stop messages every plant uses.

A plant or task reports a stop as a :class:`~fosmc.kernels.stops.Stop` code at a sample,
with the true state there and, for the reasons only it knows (a wheel slipping, an
integrator's own failure text), a detail; :class:`StopLog` keeps them per run and
:func:`message` turns them into the run's message, the same text whatever the plant and
the driver (docs/design.md, "Stop reasons").
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from fosmc.kernels.stops import Stop

__all__ = ["SimulationError", "Stop", "StopLog", "message", "REACHED", "REASONS"]

#: The message of a run that reached the final time.
REACHED = "reached the final time"


class SimulationError(RuntimeError):
    """A run stopped before the final time (raised only with ``throw=True``)."""


class StopLog:
    """The stop of every run of a batch: sample, code, state, reference χ and detail.

    Attributes
    ----------
    STOP : (B, 2) int64
        Stop sample and :class:`Stop` code per run (code 0 while running); the compiled loop
        writes it in place.
    XBAD : (B, 5)
        The true state [x, y, Θ, v, ω] at the stop sample.
    ref_chi : (B, 2), or (B, 3) on a plane path
        The reference at the stop sample: χ_d, or [x_d, y_d, Θ_d] (the task's ``ref_width``).
    details : dict
        Run → the plant's detail for the message (its code's table entry says what).
    """

    def __init__(self, batch: int, ref_width: int = 2):
        self.STOP = np.zeros((batch, 2), dtype=np.int64)
        self.XBAD = np.full((batch, 5), np.nan)
        self.ref_chi = np.full((batch, ref_width), np.nan)
        self.details: dict[int, Any] = {}

    @property
    def running(self) -> np.ndarray:
        """(B,) bool: the runs that have not stopped."""
        return self.STOP[:, 1] == Stop.RUNNING

    def stop(self, runs, n: int, codes, x, ref_chi, details=None) -> None:
        """Record that ``runs`` stopped at sample n with ``codes[b]``, state ``x[b]`` and the reference
        ``ref_chi`` ((k,) shared or (B, k), k = ``ref_width``); ``details`` maps a run to its detail."""
        ref = np.broadcast_to(ref_chi, self.ref_chi.shape)
        for b in runs:
            self.STOP[b] = n, codes[b]
            self.XBAD[b] = x[b]
            self.ref_chi[b] = ref[b]
            if details and b in details:
                self.details[b] = details[b]

    def message(self, b: int, problem) -> str:
        """Run b's message (:func:`message`)."""
        n, code = self.STOP[b]
        if code == Stop.RUNNING:
            return REACHED
        return message(Stop(int(code)), n * problem.h, problem, self.XBAD[b], self.ref_chi[b], b,
                       self.details.get(b))


def _rk45_small(ctx) -> str:
    t, h = ctx["t"], ctx["problem"].h
    return (f"RK45 failed on [{t - h:.6g}, {t:.6g}] s: Required step size is less than spacing between numbers.")


def _rk45_budget(ctx) -> str:
    t, h = ctx["t"], ctx["problem"].h
    steps = getattr(ctx["problem"].integrator, "max_steps", "?")
    return (f"RK45 exceeded its step budget of {steps} steps inside the control period [{t - h:.6g}, {t:.6g}] s "
            f"(a stiff or diverging run; loosen time.rtol/time.atol or use rk4)")


def _singular(ctx) -> str:
    theta, band = ctx["x"][2], ctx["problem"].min_abs_sin
    return (f"heading Θ = {theta:.4f} rad ({math.degrees(theta):.1f}°) entered the singular band |sin Θ| < "
            f"{band:g} of the chart χ = [y, Θ]")


def _error_bound(ctx) -> str:
    bound = ctx["problem"].max_error[ctx["b"]]
    if getattr(ctx["problem"], "task", "chart") == "pose":  # a plane path: the position or the heading error
        ref, x = ctx["ref_chi"], ctx["x"]
        position = math.hypot(ref[0] - x[0], ref[1] - x[1])
        if not position <= bound[0]:
            return (f"position error ‖p_d − p‖ = {position:.4g} m exceeded the bound {bound[0]:g} m (stop.max_error)")
        heading = abs((ref[2] - x[2] + math.pi) % (2 * math.pi) - math.pi)
        return (f"heading error |Θ_d − Θ| = {heading:.4g} rad exceeded the bound {bound[1]:g} rad (stop.max_error)")
    error = ctx["ref_chi"] - ctx["x"][1:3]
    over = np.abs(error) > bound
    k = int(np.argmax(over)) if over.any() else 0
    label, unit = ("y", "Θ")[k], ("m", "rad")[k]
    return (f"tracking error |χ̄_{label}| = {abs(error[k]):.4g} {unit} exceeded the bound {bound[k]:g} {unit} "
            f"(stop.max_error)")


def _wheel_slip(ctx) -> str:
    wheel, slip, limit = ctx["detail"]
    return (f"the {('right', 'left')[wheel]} wheel lost traction: it slips at {slip:+.3g} m/s (rim speed − ground "
            f"speed), beyond `plant.max_wheel_slip` = {limit:g} m/s; the controller asks the floor for more than μ N r_w")


#: One line per stop reason, without the run's numbers (what a step-by-step caller reports:
#: ``fosmc.interop.gym``'s ``info["stop"]``); :func:`message` below gives the run's full message.
REASONS: dict[Stop, str] = {
    Stop.RUNNING: "",
    Stop.NONFINITE_STATE: "the state became non-finite",
    Stop.SINGULAR: "the heading entered the chart's singular band |sin Θ| < stop.min_abs_sin",
    Stop.ERROR_BOUND: "the tracking error exceeded stop.max_error",
    Stop.NONFINITE_CONTROL: "the controller output became non-finite",
    Stop.RK45_TOO_SMALL_STEP: "RK45 could not take a step larger than the spacing of floating-point numbers",
    Stop.RK45_BUDGET: "RK45 exceeded its step budget inside the control period",
    Stop.WHEEL_SLIP: "a wheel slipped faster than plant.max_wheel_slip (lost traction)",
    Stop.PLANT_UNSTABLE: "MuJoCo reported an unstable step",
    Stop.INTEGRATOR_FAILED: "the integrator gave up on the control period",
}

#: One message per stop reason: ctx holds t, problem, x (the state at the stop), ref_chi, b and
#: the plant's detail.
_TABLE: dict[Stop, Callable[[dict], str]] = {
    Stop.NONFINITE_STATE: lambda ctx: "the state became non-finite",
    Stop.SINGULAR: _singular,
    Stop.ERROR_BOUND: _error_bound,
    Stop.NONFINITE_CONTROL: lambda ctx: ("the controller output u or the network weights became non-finite (gains "
                                         "too large for this step or model? e.g. controller.A, P1, learning_rate)"),
    Stop.RK45_TOO_SMALL_STEP: _rk45_small,
    Stop.RK45_BUDGET: _rk45_budget,
    Stop.WHEEL_SLIP: _wheel_slip,
    Stop.PLANT_UNSTABLE: lambda ctx: "MuJoCo reported an unstable step (non-finite or huge accelerations)",
    Stop.INTEGRATOR_FAILED: lambda ctx: str(ctx["detail"]),
}


def message(code: Stop, t: float, problem, x, ref_chi, b: int = 0, detail=None) -> str:
    """The message of a run that stopped at time t for reason ``code``.

    Parameters
    ----------
    code : Stop
    t : float
        The stop sample's time, s.
    problem : fosmc.problem.Problem
        Its bounds (``max_error``, ``min_abs_sin``), h and integrator.
    x : (5,) array
        The true state [x, y, Θ, v, ω] at the stop sample.
    ref_chi : (2,) array, or (3,) on a plane path
        χ_d, or [x_d, y_d, Θ_d], at the stop sample.
    b : int
        The run (its row of per-run bounds).
    detail : optional
        What the plant adds: (wheel, slip, limit) for ``WHEEL_SLIP``, the integrator's own text
        for ``INTEGRATOR_FAILED``.
    """
    text = _TABLE[Stop(code)]({"t": t, "problem": problem, "x": np.asarray(x), "ref_chi": np.asarray(ref_chi),
                               "b": b, "detail": detail})
    return f"stopped at t = {t:.4f} s: {text}"
