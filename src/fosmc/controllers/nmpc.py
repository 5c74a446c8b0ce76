"""Nonlinear model predictive control on the nominal chart model, with CasADi and IPOPT.

At the solve times t_j = j / ``rate`` the controller measures ξ = [y, Θ, ẏ, Θ̇] and solves,
over ``horizon`` = N steps of Δ = 1 / ``rate``, the optimal control problem (multiple
shooting, one RK4 step per interval; Rawlings, Mayne & Diehl 2017, ch. 8)::

    min  Σ_{k<N} [ χ̄_kᵀ Q_e χ̄_k + χ̄̇_kᵀ Q_r χ̄̇_k + r ‖τ_k‖² ] + w_N (χ̄_Nᵀ Q_e χ̄_N + χ̄̇_Nᵀ Q_r χ̄̇_N)
    s.t. ξ_0 = ξ(t_j),  ξ_{k+1} = RK4_Δ(ξ_k, τ_k),  |τ_k| ≤ τ_max (each wheel),
         Θ_k inside the chart branch of Θ(t_j) (|sin Θ| ≥ ``stop.min_abs_sin``),

with χ̄_k = χ_d(t_j + kΔ) − χ_k (the reference is known ahead: an advantage the other
controllers of the tournament do not have), the nominal dynamics (2.6) χ̈ = M̄₀⁻¹(u − V̄₀χ̇)
and the nominal torque map u = TᵀB τ. The decision variable is the pair of **wheel
torques** τ = [τ_R, τ_L], so the shared torque limit is a constraint the optimiser knows,
not a clip after the fact. The first torque τ_0 is **held** until the next solve (zero-order
hold at ``rate``); between solves the controller returns u = TᵀB(Θ) τ_0 at the measured
heading, which the loop's torque map turns back into exactly τ_0. Each solve is
**warm-started** from the previous solution shifted by one interval (states, torques and
IPOPT's multipliers), with IPOPT's adaptive barrier update (two iterations per solve where
the monotone one takes five, the same optimum). The solve is taken to be instantaneous (the
torque acts at t_j).

This is a plain-Python controller (the ``init``/``step`` protocol): it runs through the
Python-level driver and the Tracker (MuJoCo), one IPOPT solve per run and solve time. Its
cost per solve (wall time, iterations) is kept in :attr:`NMPC.solve_log` and reported by
``describe()``; it does not affect u.

Needs the optional extra ``nmpc`` (``pip install "fosmc[nmpc]"``: CasADi with IPOPT).

References
----------
.. [1] J. B. Rawlings, D. Q. Mayne, M. M. Diehl, "Model Predictive Control: Theory,
   Computation, and Design", 2nd ed., Nob Hill 2017, ch. 8 (multiple shooting, warm starts).
.. [2] J. A. E. Andersson, J. Gillis, G. Horn, J. B. Rawlings, M. Diehl, "CasADi: a software
   framework for nonlinear optimization and optimal control", Mathematical Programming
   Computation 11(1):1–36, 2019.
.. [3] A. Wächter, L. T. Biegler, "On the implementation of an interior-point filter
   line-search algorithm for large-scale nonlinear programming", Mathematical Programming
   106(1):25–57, 2006 (IPOPT).
.. [4] Kumar & Chaudhary 2025, eq. (2.6).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fosmc._blas import BlasPin
from fosmc.config import per_run
from fosmc.controllers.base import Controller, ControllerState, Measurement, stack_pairs
from fosmc.controllers.nominal import describe_nominal
from fosmc.robot import RobotParams
from fosmc.trajectories import ReferenceSample

__all__ = ["NMPC", "NMPCState", "SolveLog", "build", "casadi_available"]

#: IPOPT statuses that count as converged.
_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: Weights per run in the parameter vector: q_e (2), q_r (2), r, w_N.
_N_WEIGHTS = 6
#: Nominal robot per run in the parameter vector: m, I, m d, r_w, R.
_N_ROBOT = 5


def casadi_available() -> bool:
    """Whether CasADi (the optional extra ``nmpc``) can be imported."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class SolveLog:
    """The cost of the solves since the last ``init``: wall time (s), IPOPT iterations, convergence."""

    seconds: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    converged: list = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """Count, median and 95th percentile of the wall time (ms), median iterations, non-converged count."""
        if not self.seconds:
            return {"solves": 0}
        ms = 1e3 * np.asarray(self.seconds)
        return {"solves": len(ms), "median_ms": float(np.median(ms)), "p95_ms": float(np.quantile(ms, 0.95)),
                "max_ms": float(ms.max()), "total_s": float(ms.sum() / 1e3),
                "median_iterations": float(np.median(self.iterations)),
                "not_converged": int(len(self.converged) - sum(self.converged))}


class NMPCState(ControllerState):
    """Per run: the held torque, the warm start (solution and multipliers) and the next solve sample."""

    def __init__(self, batch: int, n_var: int, n_con: int):
        self.tau = np.zeros((batch, 2))
        self.guess = np.zeros((batch, n_var))
        self.lam_x = np.zeros((batch, n_var))
        self.lam_g = np.zeros((batch, n_con))
        self.warm = np.zeros(batch, dtype=bool)
        self.n = 0

    @property
    def tau_held(self) -> np.ndarray:
        """The torque being held, (B, 2), N·m."""
        return self.tau


_SOLVERS = threading.local()  # CasADi solvers are not shared between threads


def _solver(N: int, dt: float, max_iter: int):
    """The NLP solver for N steps of Δ = dt (built once per thread and shape; parameters carry the rest)."""
    cache = getattr(_SOLVERS, "cache", None)
    if cache is None:
        cache = _SOLVERS.cache = {}
    key = (N, dt, max_iter)
    if key in cache:
        return cache[key]
    import casadi as ca

    n_p = 4 + 4 * (N + 1) + _N_WEIGHTS + _N_ROBOT
    P = ca.SX.sym("p", n_p)
    X = ca.SX.sym("x", 4, N + 1)
    U = ca.SX.sym("tau", 2, N)
    x0, ref = P[0:4], ca.reshape(P[4:4 + 4 * (N + 1)], 4, N + 1)
    w = P[4 + 4 * (N + 1):4 + 4 * (N + 1) + _N_WEIGHTS]
    m, inertia, md, rw, half_axle = (P[n_p - _N_ROBOT + i] for i in range(_N_ROBOT))

    def f(x, tau):
        s, c = ca.sin(x[1]), ca.cos(x[1])
        u0 = (tau[0] + tau[1]) / (rw * s)  # u = TᵀB τ with the nominal robot
        u1 = half_axle * (tau[0] - tau[1]) / rw
        y_dot, theta_dot = x[2], x[3]
        # χ̈ = M̄₀⁻¹ (u − V̄₀ χ̇), as fosmc.kernels.chart_model.forward
        u0 = u0 + md * theta_dot * theta_dot / s
        u1 = u1 - md * theta_dot * y_dot / s
        return ca.vertcat(y_dot, theta_dot, s * s * u0 / m + theta_dot * c / s * y_dot, u1 / inertia)

    def rk4(x, tau):
        k1 = f(x, tau)
        k2 = f(x + 0.5 * dt * k1, tau)
        k3 = f(x + 0.5 * dt * k2, tau)
        k4 = f(x + dt * k3, tau)
        return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def state_cost(k):
        e = ref[:, k] - X[:, k]
        return w[0] * e[0] ** 2 + w[1] * e[1] ** 2 + w[2] * e[2] ** 2 + w[3] * e[3] ** 2

    J = 0
    g = [X[:, 0] - x0]
    for k in range(N):
        J += state_cost(k) + w[4] * ca.sumsqr(U[:, k])
        g.append(X[:, k + 1] - rk4(X[:, k], U[:, k]))
    J += w[5] * state_cost(N)
    z = ca.vertcat(ca.reshape(X, -1, 1), ca.reshape(U, -1, 1))
    options = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
               "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-5, "ipopt.mu_strategy": "adaptive",
               "ipopt.warm_start_init_point": "yes",
               "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9}
    solver = ca.nlpsol("fosmc_nmpc", "ipopt", {"x": z, "f": J, "g": ca.vertcat(*g), "p": P}, options)
    cache[key] = (solver, int(z.shape[0]), 4 * (N + 1))
    return cache[key]


class NMPC(Controller):
    """Nonlinear MPC of the wheel torques on the nominal chart model (module docstring).

    Parameters
    ----------
    h : float
        Control period in s.
    nominal : RobotParams
        The model the controller knows (mass, inertia, com_offset, wheel radius, half axle).
    reference : fosmc.trajectories.Reference
        The reference, previewed over the horizon at each solve.
    torque_limit : (B,) array or None
        The wheel-torque limit (a constraint of the problem); None for none.
    min_abs_sin : float
        The prediction keeps |sin Θ| above this (the chart's singular band).
    rate : float
        Solves per second; ``1 / (rate h)`` must be a whole number of control periods.
    horizon : int
        Prediction steps of 1/rate s.
    q_error, q_rate : pair or (B, 2) array
        Weights on χ̄² and χ̄̇² per channel (> 0).
    r_torque, terminal : float or (B,) array
        Weight on ‖τ‖² and the terminal multiple (> 0).
    max_iter : int
        IPOPT iterations per solve.
    """

    name = "nmpc"
    diagnostics = ("tau_held",)

    def __init__(self, h: float, nominal: RobotParams, reference, *, torque_limit=None, min_abs_sin: float = 0.05,
                 rate: float = 20.0, horizon: int = 10, q_error=(100.0, 100.0), q_rate=(1.0, 1.0), r_torque=0.01,
                 terminal=10.0, max_iter: int = 50) -> None:
        super().__init__(h)
        if not casadi_available():
            raise ValueError("controller `nmpc` needs CasADi: install the optional extra with "
                             "pip install \"fosmc[nmpc]\"")
        hold = 1.0 / (rate * h)
        if not (math.isfinite(hold) and round(hold) >= 1 and abs(round(hold) - hold) <= 1e-9 * hold):
            raise ValueError(f"`nmpc.rate` must divide the control rate 1/time.step = {1.0 / h:g} Hz into whole "
                             f"control periods, got {rate!r} Hz")
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"`nmpc.horizon` must be an integer >= 1, got {horizon!r}")
        self.nominal, self.reference = nominal, reference
        self.rate, self.hold, self.horizon, self.max_iter = float(rate), int(round(hold)), int(horizon), int(max_iter)
        self.q_error, self.q_rate = stack_pairs(q_error, "q_error"), stack_pairs(q_rate, "q_rate")
        self.r_torque = np.asarray(r_torque, dtype=float).reshape(-1)
        self.terminal = np.asarray(terminal, dtype=float).reshape(-1)
        for label, value in (("q_error", self.q_error), ("q_rate", self.q_rate), ("r_torque", self.r_torque),
                             ("terminal", self.terminal)):
            if np.any(~np.isfinite(value)) or np.any(value <= 0):
                raise ValueError(f"`nmpc.{label}` must be > 0, got {value.tolist()}")
        self.torque_limit = None if torque_limit is None else np.asarray(torque_limit, dtype=float).reshape(-1)
        self.min_abs_sin = float(min_abs_sin)
        self.solve_log = SolveLog()

    # ------------------------------------------------------------------ the problem of one run
    def _robot(self, batch: int) -> np.ndarray:
        nom = self.nominal
        run = lambda v: np.broadcast_to(np.asarray(v, dtype=float).reshape(-1), (batch,))  # noqa: E731
        m = run(nom.mass)
        return np.stack([m, run(nom.inertia), m * run(nom.com_offset), run(nom.wheel_radius), run(nom.half_axle)],
                        axis=1)

    def _weights(self, batch: int) -> np.ndarray:
        pair = lambda v: np.broadcast_to(v, (batch, 2))  # noqa: E731
        run = lambda v: np.broadcast_to(v, (batch,))  # noqa: E731
        return np.column_stack([pair(self.q_error), pair(self.q_rate), run(self.r_torque), run(self.terminal)])

    def init(self, batch: int, measurement: Measurement, reference: ReferenceSample) -> NMPCState:
        _, n_var, n_con = _solver(self.horizon, 1.0 / self.rate, self.max_iter)
        self._robot_rows, self._weight_rows = self._robot(batch), self._weights(batch)
        self._limits = None if self.torque_limit is None else np.broadcast_to(self.torque_limit, (batch,))
        self.solve_log = SolveLog()
        self._blas = BlasPin()  # found now, with CasADi's libraries loaded
        return NMPCState(batch, n_var, n_con)

    def _solve(self, state: NMPCState, b: int, xi: np.ndarray, ref: np.ndarray) -> None:
        """One solve for run b from the measured ξ with the previewed reference ``ref`` (4, N+1)."""
        N = self.horizon
        solver, n_var, _ = _solver(N, 1.0 / self.rate, self.max_iter)
        n_x = 4 * (N + 1)
        lbx, ubx = np.full(n_var, -np.inf), np.full(n_var, np.inf)
        branch = math.floor(xi[1] / math.pi)  # keep the predicted heading on the measured side of sin Θ = 0
        margin = math.asin(self.min_abs_sin)
        lbx[1:n_x:4], ubx[1:n_x:4] = branch * math.pi + margin, (branch + 1) * math.pi - margin
        if self._limits is not None:
            lbx[n_x:], ubx[n_x:] = -self._limits[b], self._limits[b]
        if not state.warm[b]:  # cold start: the reference as the state guess, no torque
            guess = np.concatenate([ref.T.reshape(-1), np.zeros(2 * N)])
            guess[:4] = xi
            state.guess[b] = np.clip(guess, lbx, ubx)
        p = np.concatenate([xi, ref.T.reshape(-1), self._weight_rows[b], self._robot_rows[b]])
        start = time.perf_counter()
        sol = solver(x0=state.guess[b], p=p, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0, lam_x0=state.lam_x[b],
                     lam_g0=state.lam_g[b])
        seconds = time.perf_counter() - start
        stats = solver.stats()
        z = np.asarray(sol["x"], dtype=float).ravel()
        ok = bool(np.all(np.isfinite(z)))
        self.solve_log.seconds.append(seconds)
        self.solve_log.iterations.append(int(stats.get("iter_count", 0)))
        self.solve_log.converged.append(ok and stats.get("return_status") in _CONVERGED)
        if not ok:  # keep the held torque and start the next solve cold
            state.warm[b] = False
            return
        X, U = z[:n_x].reshape(N + 1, 4), z[n_x:].reshape(N, 2)
        state.tau[b] = U[0]
        # warm start of the next solve: everything shifted by one interval (the last one repeated)
        state.guess[b] = np.concatenate([np.vstack([X[1:], X[-1:]]).ravel(), np.vstack([U[1:], U[-1:]]).ravel()])
        state.lam_x[b] = np.asarray(sol["lam_x"], dtype=float).ravel()
        state.lam_g[b] = np.asarray(sol["lam_g"], dtype=float).ravel()
        state.warm[b] = True

    def step(self, t: float, measurement: Measurement, reference: ReferenceSample, state: NMPCState):
        chi, chi_dot = np.asarray(measurement.chi, dtype=float), np.asarray(measurement.chi_dot, dtype=float)
        B = chi.shape[0]
        if state.n % self.hold == 0:
            times = t + np.arange(self.horizon + 1) / self.rate
            sample = self.reference.sample_grid(times)
            ref = np.concatenate([sample.chi[:, 0], sample.chi_dot[:, 0]], axis=1).T  # (4, N+1): y, Θ, ẏ, Θ̇
            with self._blas:  # IPOPT's linear algebra: the same bits whatever the process's threads
                for b in range(B):
                    self._solve(state, b, np.concatenate([chi[b], chi_dot[b]]), ref)
        state.n += 1
        # u = TᵀB(Θ) τ_held: the loop's map τ = (TᵀB)⁻¹ u gives back τ_held
        robot = self._robot_rows
        rw, half_axle = robot[:, 3], robot[:, 4]
        u = np.empty((B, 2))
        u[:, 0] = (state.tau[:, 0] + state.tau[:, 1]) / (rw * np.sin(chi[:, 1]))
        u[:, 1] = half_axle * (state.tau[:, 0] - state.tau[:, 1]) / rw
        return u, state

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "rate_hz": self.rate, "horizon": self.horizon, "q_error": self.q_error.tolist(),
                "q_rate": self.q_rate.tolist(), "r_torque": self.r_torque.tolist(), "terminal": self.terminal.tolist(),
                "max_iter": self.max_iter, "nominal": describe_nominal(self.nominal),
                "solves": self.solve_log.summary()}


def build(problem) -> NMPC:
    """The registry builder: weights per run from the scenarios' ``[nmpc]`` tables."""
    runs = problem.scenarios
    first = runs[0].nmpc
    limit = None if problem.torque_limit is None else np.asarray(problem.torque_limit, dtype=float).reshape(-1)
    return NMPC(problem.h, problem.nominal, problem.reference, torque_limit=limit, min_abs_sin=problem.min_abs_sin,
                rate=first.rate, horizon=first.horizon, q_error=per_run(runs, "nmpc.q_error"),
                q_rate=per_run(runs, "nmpc.q_rate"), r_torque=per_run(runs, "nmpc.r_torque"),
                terminal=per_run(runs, "nmpc.terminal"), max_iter=first.max_iter)
