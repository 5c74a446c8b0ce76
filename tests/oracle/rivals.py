"""The rival controllers of the tournament written out literally, in plain Python, for the oracle tests.

Each oracle follows the controller protocol (``init``/``step`` on a Measurement and a
ReferenceSample) and keeps, per run, the size of the terms it summed (``size_u``), so that a
test can hold the shipped controller to a tolerance relative to the arithmetic it does (as
tests/oracle/test_oracle.py does for the proposed controller). The nominal model is the
literal (2.6) of docs/design.md, "The model": M̄₀ = diag(m/sin²Θ, I) and
V̄₀ = [[−m Θ̇ cosΘ/sin³Θ, −m d Θ̇/sinΘ], [m d Θ̇/sinΘ, 0]] — not the kernels' arithmetic.

:func:`lockstep` drives the model plant with an oracle (:func:`reference.closed_loop`) and
steps the shipped controller on the same samples; u and the named internals are compared.
"""

from __future__ import annotations

import math

import numpy as np

from fosmc.controllers import Controller, build_controller
from fosmc.problem import Problem

from .reference import closed_loop

__all__ = ["ORACLES", "PlainPython", "lockstep", "nominal_u", "OracleRBF"]


def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def _sat(x: float) -> float:
    return max(-1.0, min(1.0, x))


def nominal_u(accel, theta, y_dot, theta_dot, m, inertia, d):
    """u = M̄₀(Θ) a + V̄₀(Θ, Θ̇) χ̇ and the sizes Σ|terms| per channel (docs/design.md, "The model")."""
    sin, cos = math.sin(theta), math.cos(theta)
    md = m * d
    M0 = [[m / sin**2, 0.0], [0.0, inertia]]
    V0 = [[-m * theta_dot * cos / sin**3, -md * theta_dot / sin], [md * theta_dot / sin, 0.0]]
    chi_dot = [y_dot, theta_dot]
    u, size = [0.0, 0.0], [0.0, 0.0]
    for i in range(2):
        for j in range(2):
            u[i] += M0[i][j] * accel[j] + V0[i][j] * chi_dot[j]
            size[i] += abs(M0[i][j] * accel[j]) + abs(V0[i][j] * chi_dot[j])
    return u, size


def _errors(measurement, reference, b):
    chi_d = [float(v) for v in np.atleast_2d(reference.chi)[0 if np.shape(reference.chi)[0] == 1 else b]]
    chi_d_dot = [float(v) for v in np.atleast_2d(reference.chi_dot)[0 if np.shape(reference.chi_dot)[0] == 1 else b]]
    chi_d_ddot = [float(v) for v in np.atleast_2d(reference.chi_ddot)[0 if np.shape(reference.chi_ddot)[0] == 1
                                                                       else b]]
    chi = [float(v) for v in measurement.chi[b]]
    chi_dot = [float(v) for v in measurement.chi_dot[b]]
    e = [chi_d[j] - chi[j] for j in range(2)]
    e_dot = [chi_d_dot[j] - chi_dot[j] for j in range(2)]
    return e, e_dot, chi, chi_dot, chi_d, chi_d_dot, chi_d_ddot


class _Oracle:
    """Per-run dicts; ``law`` returns (u, sizes, internals) for one run."""

    section = ""

    def __init__(self, scenarios) -> None:
        self.scenarios = list(scenarios)
        self.h = self.scenarios[0].time.step

    def gains(self, b):
        return self.scenarios[b].gains(self.section)

    def init(self, batch, measurement, reference):
        return {"runs": [self.fresh(b) for b in range(batch)], "n": 0}

    def fresh(self, b) -> dict:
        return {}

    def step(self, t, measurement, reference, state):
        out = []
        for b, run in enumerate(state["runs"]):
            s = self.scenarios[b]
            u, size = self.law(b, run, t, measurement, reference, s)
            run["size_u"] = size
            out.append(u)
        state["n"] += 1
        return np.array(out), state


class OracleSMC(_Oracle):
    """s = χ̄̇ + λχ̄,  u = M̄₀ (χ̈_d + λχ̄̇ + k sat(s/φ)) + V̄₀ χ̇  (Slotine & Li 1991, §7.2)."""

    section = "smc"

    def law(self, b, run, t, measurement, reference, s):
        g = self.gains(b)
        e, e_dot, chi, chi_dot, _, _, ddot = _errors(measurement, reference, b)
        sv = [e_dot[j] + g.lam[j] * e[j] for j in range(2)]
        accel = [ddot[j] + g.lam[j] * e_dot[j] + g.gain[j] * _sat(sv[j] / g.boundary[j]) for j in range(2)]
        run["r"] = sv
        return nominal_u(accel, chi[1], chi_dot[0], chi_dot[1], s.robot.mass, s.robot.inertia, s.robot.com_offset)


class OracleSuperTwisting(_Oracle):
    """a = χ̈_d + λχ̄̇ + k₁|s|^½ sign(s) + w,  then w ← w + h k₂ sign(s)  (Levant 1993)."""

    section = "super_twisting"

    def fresh(self, b):
        return {"w": [0.0, 0.0]}

    def law(self, b, run, t, measurement, reference, s):
        g = self.gains(b)
        e, e_dot, chi, chi_dot, _, _, ddot = _errors(measurement, reference, b)
        sv = [e_dot[j] + g.lam[j] * e[j] for j in range(2)]
        w = run["w"]
        accel = [ddot[j] + g.lam[j] * e_dot[j] + g.k1[j] * math.sqrt(abs(sv[j])) * _sign(sv[j]) + w[j]
                 for j in range(2)]
        run["r"], run["w_used"] = sv, list(w)
        run["w"] = [w[j] + self.h * g.k2[j] * _sign(sv[j]) for j in range(2)]
        return nominal_u(accel, chi[1], chi_dot[0], chi_dot[1], s.robot.mass, s.robot.inertia, s.robot.com_offset)


class OracleCTC(_Oracle):
    """a = χ̈_d + K_d χ̄̇ + K_p χ̄ + K_i ι, then ι ← ι + h χ̄ (K_i = 0: PD)."""

    def __init__(self, scenarios, section: str) -> None:
        super().__init__(scenarios)
        self.section = section

    def fresh(self, b):
        return {"iota": [0.0, 0.0]}

    def law(self, b, run, t, measurement, reference, s):
        g = self.gains(b)
        ki = getattr(g, "ki", (0.0, 0.0))
        e, e_dot, chi, chi_dot, _, _, ddot = _errors(measurement, reference, b)
        iota = run["iota"]
        accel = [ddot[j] + g.kd[j] * e_dot[j] + g.kp[j] * e[j] + ki[j] * iota[j] for j in range(2)]
        run["iota_used"] = list(iota)
        run["iota"] = [iota[j] + self.h * e[j] for j in range(2)]
        return nominal_u(accel, chi[1], chi_dot[0], chi_dot[1], s.robot.mass, s.robot.inertia, s.robot.com_offset)


class OracleRBF:
    """ξ_i(z) = exp(−‖ẑ − c_i‖²/σ²), ẑ = (z − mid)/half, over the ranges and centres of a network."""

    def __init__(self, network) -> None:
        self.lower, self.upper = [float(v) for v in network.lower], [float(v) for v in network.upper]
        self.centers = [[float(v) for v in row] for row in network.centers]
        self.sigma = [float(v) for v in network.widths]

    def features(self, z):
        z_hat = [(z[d] - (self.lower[d] + self.upper[d]) / 2) / ((self.upper[d] - self.lower[d]) / 2)
                 for d in range(len(z))]
        return [math.exp(-sum((z_hat[d] - c[d]) ** 2 for d in range(len(z))) / s**2)
                for c, s in zip(self.centers, self.sigma)]


class OracleAdaptiveNNSMC(_Oracle):
    """r = χ̄̇ + λχ̄,  u = Ĥᵀξ + K_v r + K_s sat(r/φ),  then Ĥ ← Ĥ + h λ_H (ξ rᵀ − σĤ)  (Lewis et al. 1995)."""

    section = "adaptive_nn_smc"

    def __init__(self, scenarios, network) -> None:
        super().__init__(scenarios)
        self.network = OracleRBF(network)

    def fresh(self, b):
        return {"H": [[0.0, 0.0] for _ in self.network.centers]}

    def law(self, b, run, t, measurement, reference, s):
        g = self.gains(b)
        e, e_dot, chi, chi_dot, chi_d, chi_d_dot, ddot = _errors(measurement, reference, b)
        r = [e_dot[j] + g.lam[j] * e[j] for j in range(2)]
        z = e + e_dot + [chi_d[0], chi_d[1], chi_d_dot[0], chi_d_dot[1], ddot[0], ddot[1]]
        xi = self.network.features(z)
        H = run["H"]
        h_hat = [sum(H[i][k] * xi[i] for i in range(len(xi))) for k in range(2)]
        u = [h_hat[j] + g.kv[j] * r[j] + g.ks[j] * _sat(r[j] / g.boundary[j]) for j in range(2)]
        size = [sum(abs(H[i][j] * xi[i]) for i in range(len(xi))) + abs(g.kv[j] * r[j]) + abs(g.ks[j])
                for j in range(2)]
        rate, leak = g.network.learning_rate, g.network.leakage
        run["H"] = [[H[i][k] + self.h * rate * (xi[i] * r[k] - leak * H[i][k]) for k in range(2)]
                    for i in range(len(xi))]
        run["r"], run["h_hat"] = r, h_hat
        return u, size


def ORACLES(name: str, scenarios, shipped=None):
    """The oracle of a rival by registry name (``shipped``: its built controller, for the network's layout)."""
    if name == "smc":
        return OracleSMC(scenarios)
    if name == "super_twisting":
        return OracleSuperTwisting(scenarios)
    if name in ("ctc_pd", "ctc_pid"):
        return OracleCTC(scenarios, name)
    if name == "adaptive_nn_smc":
        return OracleAdaptiveNNSMC(scenarios, shipped.network)
    if name == "lqr":
        return OracleLQR(scenarios, shipped.gain_schedule(len(scenarios)))
    raise ValueError(f"no rival oracle for {name!r}")


def lockstep(name: str, runs, internals=()) -> dict:
    """The oracle of ``name`` drives the plant; the shipped controller steps on the same samples.

    ``internals`` maps shipped diagnostic names to oracle run keys, e.g. ``{"r": "r"}``.
    Returns ``{"shipped": {"u": (n_t, B, 2), name: ...}, "oracle": {...}, "size_u": (n_t, B, 2)}``.
    """
    problem = Problem.from_scenarios(runs)
    shipped = build_controller(name, runs)
    oracle = ORACLES(name, runs, shipped)
    rec = {"u": []} | {k: [] for k in dict(internals)}
    orec = {"u": [], "size_u": []} | {k: [] for k in dict(internals)}
    holder = {}

    class Recorded:
        def init(self, batch, measurement, reference):
            return oracle.init(batch, measurement, reference)

        def step(self, t, measurement, reference, state):
            u, state = oracle.step(t, measurement, reference, state)
            orec["u"].append(u)
            orec["size_u"].append(np.array([run["size_u"] for run in state["runs"]]))
            for key, okey in dict(internals).items():
                orec[key].append(np.array([run[okey] for run in state["runs"]]))
            return u, state

    def on_sample(n, t, measurement, reference):
        if n == 0:
            holder["state"] = shipped.init(len(runs), measurement, reference)
        u, holder["state"] = shipped.step(t, measurement, reference, holder["state"])
        rec["u"].append(np.array(u, copy=True))
        for key in dict(internals):
            rec[key].append(np.array(getattr(holder["state"], key), copy=True))

    closed_loop(problem, Recorded(), on_sample=on_sample)
    return {"shipped": {k: np.array(v) for k, v in rec.items()}, "oracle": {k: np.array(v) for k, v in orec.items()},
            "controller": shipped}


class PlainPython(Controller):
    """A compiled controller behind the plain-Python protocol: runs through the Python-level driver."""

    def __init__(self, inner):
        super().__init__(inner.h)
        self.inner, self.name, self.diagnostics = inner, inner.name, inner.diagnostics

    def init(self, batch, measurement, reference):
        return self.inner.init(batch, measurement, reference)

    def step(self, t, measurement, reference, state):
        return self.inner.step(t, measurement, reference, state)


class OracleLQR(_Oracle):
    """u = u_d + K(t) x̃ with x̃ = [χ̄, χ̄̇], u_d = M̄₀(Θ_d) χ̈_d + V̄₀(Θ_d, Θ̇_d) χ̇_d and K linear in t
    between the schedule's gains (``table`` (B, n_k, 2, 4), checked against python-control apart)."""

    section = "lqr"

    def __init__(self, scenarios, table) -> None:
        super().__init__(scenarios)
        self.table = table

    def law(self, b, run, t, measurement, reference, s):
        g = self.gains(b)
        e, e_dot, chi, chi_dot, chi_d, chi_d_dot, ddot = _errors(measurement, reference, b)
        x = e + e_dot
        pos = t / g.schedule_step
        k = min(int(math.floor(pos)), self.table.shape[1] - 2)
        f = min(pos - k, 1.0)
        K = [[(1 - f) * float(self.table[b, k, i, j]) + f * float(self.table[b, k + 1, i, j]) for j in range(4)]
             for i in range(2)]
        feedback = [sum(K[i][j] * x[j] for j in range(4)) for i in range(2)]
        u_d, size = nominal_u(ddot, chi_d[1], chi_d_dot[0], chi_d_dot[1], s.robot.mass, s.robot.inertia,
                              s.robot.com_offset)
        run["feedback"] = feedback
        size = [size[i] + sum(abs(K[i][j] * x[j]) for j in range(4)) for i in range(2)]
        return [u_d[i] + feedback[i] for i in range(2)], size
