"""A literal, readable reference implementation of fosmc's controllers: the test oracle.

Written to be read beside the paper, PythonRobotics style: every line of a control law
carries its equation number, runs and channels are plain Python loops over floats, and
nothing is vectorised, cached, folded or reordered for speed. It exists so that the shipped
controllers (``fosmc.controllers``, which are free to be fast: numpy today, compiled kernels
tomorrow) can be stepped beside it and compared sample by sample (``test_oracle.py``).

Everything here is built from the *scenario* (the validated configuration), never from the
shipped controller object, so a change to how the shipped code reads its gains is caught.
What is shared with fosmc is only what is not under test: the reference trajectory χ_d(t)
(:func:`fosmc.problem.build_reference`), and in :func:`closed_loop` the plant right-hand
side and the disturbance τ_d(t).

The choices the paper leaves open are mirrored from the shipped code, with the place cited:

* network input z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d] ∈ ℝ¹⁰, each entry normalised to [−1, 1] by an
  expected range (``network_for`` in src/fosmc/controllers/__init__.py; RBFNetwork in
  src/fosmc/rbf.py), centre layouts and the default width rule of ``RBFNetwork.from_ranges``;
* (4.1) integrated by forward Euler on the control grid, after u has been formed with Ĥ_n,
  with the optional σ-modification (leakage): Ĥ_{n+1} = (1 − hλσ) Ĥ_n + hλ ξ_n r_nᵀ
  (``RBFNetwork.update`` in src/fosmc/rbf.py, the two lines ``weights *= 1.0 - hl * leakage``
  and ``np.add(weights, g[:, :, None] * r[:, None, :], out=weights)`` with g = ξ hλ);
* D^{α+1}χ̄ as the full-memory Grünwald–Letnikov sum on the control grid, raw
  (``initial = "none"``, as the paper states) or applied to χ̄ − χ̄(0) − t χ̄̇(0)
  (``initial = "caputo"``), src/fosmc/fractional.py;
* NTSMC: the law of src/fosmc/controllers/ntsmc.py (Feng, Yu, Man 2002 on the nominal
  chart model).

References
----------
.. [1] N. Kumar, K. S. Chaudhary, "Position tracking control of nonholonomic mobile robots
   via H∞-based adaptive fractional-order sliding mode controller", Mathematical Modelling
   and Control 5(1):121–130, 2025, eq. (3.1), (3.6)–(3.7), (3.10), (4.1).
.. [2] I. Podlubny, Fractional Differential Equations, Academic Press 1999, eq. (2.54).
.. [3] Y. Feng, X. Yu, Z. Man, "Non-singular terminal sliding mode control of rigid
   manipulators", Automatica 38(12):2159–2167, 2002.
.. [4] A. Sakai et al., PythonRobotics, https://github.com/AtsushiSakai/PythonRobotics (the style).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from fosmc.problem import build_reference

__all__ = ["OracleFOSMC", "OracleNTSMC", "OracleNetwork", "gl_weights", "network_layout", "switch", "closed_loop",
           "oracle_for"]


# ----------------------------------------------------------------------------- helpers
def gl_weights(order: float, n: int) -> list[float]:
    """Grünwald–Letnikov weights w_0 … w_{n−1}: w_0 = 1, w_k = w_{k−1} (1 − (γ + 1)/k)  [2, (2.54)]."""
    w = [1.0]
    for k in range(1, n):
        w.append(w[k - 1] * (1.0 - (order + 1.0) / k))
    return w


def switch(kind: str, s: float, boundary: float) -> float:
    """The switching term: sign(s) as (3.10) writes it, or the boundary-layer sat(s/φ), tanh(s/φ)."""
    if kind == "sign":
        return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    if kind == "sat":
        return max(-1.0, min(1.0, s / boundary))
    if kind == "tanh":
        return math.tanh(s / boundary)
    raise ValueError(f"unknown switching kind {kind!r}")


def _measured(measurement, reference, b: int):
    """χ̄ = χ_d − χ and χ̄̇ = χ̇_d − χ̇ of run b, and the reference signals, as lists of floats."""
    ref_row = 0 if reference.chi.shape[0] == 1 else b
    chi_d = [float(reference.chi[ref_row, j]) for j in range(2)]
    chi_d_dot = [float(reference.chi_dot[ref_row, j]) for j in range(2)]
    chi_d_ddot = [float(reference.chi_ddot[ref_row, j]) for j in range(2)]
    e = [chi_d[j] - float(measurement.chi[b, j]) for j in range(2)]  # χ̄ = χ_d − χ
    e_dot = [chi_d_dot[j] - float(measurement.chi_dot[b, j]) for j in range(2)]  # χ̄̇ = χ̇_d − χ̇
    return e, e_dot, chi_d, chi_d_dot, chi_d_ddot


def network_layout(settings, D: int, seed: int):
    """Centres (N lists of D) and the width σ of a network's ``layout`` in normalised units, as
    ``RBFNetwork.from_ranges`` places them (src/fosmc/rbf.py); the default σ = √2 × spacing."""
    N = settings.nodes
    if settings.layout == "diagonal":  # c_i = (−1 + 2i/(N−1)) 1_D  (Liu 2013)
        levels = [0.0] if N == 1 else [-1.0 + 2.0 * i / (N - 1) for i in range(N)]
        centers = [[c] * D for c in levels]
        spacing = math.sqrt(D) if N == 1 else 2.0 * math.sqrt(D) / (N - 1)
    elif settings.layout == "grid":  # every combination of N levels per dimension
        levels = [0.0] if N == 1 else [-1.0 + 2.0 * i / (N - 1) for i in range(N)]
        centers = [list(c) for c in itertools.product(levels, repeat=D)]
        spacing = math.sqrt(D) if N == 1 else 2.0 / (N - 1)
    elif settings.layout == "random":  # seeded Latin hypercube (McKay et al. 1979), as rbf.py draws it
        from scipy.stats import qmc

        sampler = qmc.LatinHypercube(d=D, rng=np.random.default_rng(seed))
        centers = [[-1.0 + 2.0 * float(v) for v in row] for row in sampler.random(N)]
        spacing = math.sqrt(D) if N == 1 else 2.0 * N ** (-1.0 / D)
    else:
        raise ValueError(f"unknown layout {settings.layout!r}")
    return centers, (math.sqrt(2.0) * spacing if settings.width is None else float(settings.width))


# ----------------------------------------------------------------------------- RBF network
class OracleNetwork:
    """The Gaussian RBF network (3.6)–(3.7) over z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d], from a scenario.

    Input ranges as ``network_for`` (src/fosmc/controllers/__init__.py): ±error_range for χ̄,
    ±error_rate_range for χ̄̇, and for each reference signal its own range over the horizon
    (sampled at 4001 points), widened by 10 % and at least ±0.1 wide. Centres and the default
    width σ = √2 × spacing as ``RBFNetwork.from_ranges`` (src/fosmc/rbf.py).
    """

    def __init__(self, scenario) -> None:
        settings = scenario.controller.network
        lower, upper = [], []
        for j in range(2):  # χ̄
            lower.append(-settings.error_range[j])
            upper.append(settings.error_range[j])
        for j in range(2):  # χ̄̇
            lower.append(-settings.error_rate_range[j])
            upper.append(settings.error_rate_range[j])
        reference = build_reference(scenario.reference)
        grid = reference.sample_grid(np.linspace(0.0, scenario.time.final, 4001))
        for signal in (grid.chi, grid.chi_dot, grid.chi_ddot):  # χ_d, χ̇_d, χ̈_d
            for j in range(2):
                values = [float(v) for v in signal[:, 0, j]]
                lo, hi = min(values), max(values)
                mid = (lo + hi) / 2
                half = max((hi - lo) / 2 * 1.1, 0.1)
                lower.append(mid - half)
                upper.append(mid + half)
        self.lower, self.upper = lower, upper
        self.centers, self.sigma = network_layout(settings, len(lower), scenario.seed)

    @property
    def n_nodes(self) -> int:
        return len(self.centers)

    def features(self, z: list[float]) -> list[float]:
        """ξ_i = exp(−‖ẑ − c_i‖² / σ_i²)  (3.7), ẑ_d = (z_d − mid_d) / half_d the normalised input."""
        z_hat = []
        for d in range(len(z)):
            mid = (self.lower[d] + self.upper[d]) / 2
            half = (self.upper[d] - self.lower[d]) / 2
            z_hat.append((z[d] - mid) / half)
        xi = []
        for c in self.centers:
            dist2 = 0.0
            for d in range(len(z)):
                dist2 += (z_hat[d] - c[d]) ** 2
            xi.append(math.exp(-dist2 / self.sigma**2))  # (3.7)
        return xi


# ----------------------------------------------------------------------------- the proposed controller
class OracleFOSMC:
    """The proposed H∞-based adaptive FOSMC (3.1), (3.10), (4.1) and its ablations, literally.

    Parameters
    ----------
    scenarios : list of Scenario
        One per run of the batch; every gain is read from here (per run).
    fractional, delta, network : bool
        ``fractional=False``: r = χ̄̇ + Aχ̄ (``proposed_integer``); ``delta=False``: Δ = 0
        (``proposed_delta0``); ``network=False``: Ĥ ≡ 0 (``proposed_no_nn``).

    The state is a plain dict of lists; after each step it holds, per run, ``r``, ``H`` (Ĥ
    used at the *next* sample), ``h_hat`` (Ĥᵀξ used in this u), ``xi`` and ``g_max`` (the
    largest |g| the GL sum has seen per channel, for the error bounds of the fast methods),
    ``terms_u`` (each term of (3.10) separately), and ``size_r``/``size_u``, the sums of the
    absolute values of the terms of (3.1) and (3.10): bookkeeping for the comparison
    tolerances only (rounding happens at the size of the terms), not part of the law.
    """

    def __init__(self, scenarios, *, fractional: bool = True, delta: bool = True, network: bool = True) -> None:
        self.scenarios = list(scenarios)
        first = self.scenarios[0]
        self.h = first.time.step
        self.alpha = first.controller.alpha
        self.order = self.alpha + 1.0  # D^{α+1} of (3.1)
        self.initial = first.controller.derivative.initial
        self.switching = first.controller.switching.kind
        self.fractional, self.delta = fractional, delta
        self.network = OracleNetwork(first) if network else None
        self.weights = gl_weights(self.order, first.time.n_steps + 2)

    def init(self, batch, measurement, reference) -> dict:
        runs = []
        for b in range(batch):
            c = self.scenarios[b].controller
            e, e_dot, *_ = _measured(measurement, reference, b)
            runs.append({
                "A": list(c.A), "P1": list(c.P1), "P2": list(c.P2), "Q": list(c.Q), "pi": c.attenuation,
                "boundary": c.switching.boundary, "lam": c.network.learning_rate, "sigma": c.network.leakage,
                "e0": e, "e0_dot": e_dot,  # χ̄(0), χ̄̇(0) for the Caputo form
                "g": [[], []],  # the history the GL sum runs over, per channel
                "g_max": [0.0, 0.0],
                "H": None if self.network is None else [[0.0, 0.0] for _ in range(self.network.n_nodes)],  # Ĥ(0) = 0
                "r": [0.0, 0.0], "h_hat": [0.0, 0.0], "xi": None,
                "gl_size": [0.0, 0.0], "size_r": [0.0, 0.0], "size_u": [0.0, 0.0], "terms_u": None,
            })
        return {"n": 0, "runs": runs}

    def _gl(self, run: dict, j: int, e_j: float, n: int) -> float:
        """D^{α+1} χ̄_j(t_n) ≈ h^{−γ} Σ_{k=0}^{n} w_k g_{n−k}, g = χ̄ (raw) or χ̄ − χ̄(0) − t χ̄̇(0) (Caputo)."""
        if self.initial == "none":
            g_n = e_j
        else:
            g_n = e_j - run["e0"][j] - (n * self.h) * run["e0_dot"][j]
        run["g"][j].append(g_n)
        run["g_max"][j] = max(run["g_max"][j], abs(g_n))
        total, size = 0.0, 0.0
        for k in range(n + 1):
            total += self.weights[k] * run["g"][j][n - k]
            size += abs(self.weights[k] * run["g"][j][n - k])
        run["gl_size"][j] = self.h ** (-self.order) * size  # Σ|terms|: the scale at which the sum rounds
        return self.h ** (-self.order) * total

    def step(self, t, measurement, reference, state):
        n = state["n"]
        u_all = []
        for b, run in enumerate(state["runs"]):
            e, e_dot, chi_d, chi_d_dot, chi_d_ddot = _measured(measurement, reference, b)
            # (3.1) r = D^{α+1}χ̄ + χ̄̇ + Aχ̄
            r = [0.0, 0.0]
            for j in range(2):
                frac = self._gl(run, j, e[j], n) if self.fractional else 0.0
                r[j] = frac + e_dot[j] + run["A"][j] * e[j]
                run["size_r"][j] = (run["gl_size"][j] if self.fractional else 0.0) + abs(e_dot[j]) + abs(run["A"][j] * e[j])
            # (3.6)–(3.7) ξ(z), z = [χ̄, χ̄̇, χ_d, χ̇_d, χ̈_d]; output Ĥᵀξ
            h_hat = [0.0, 0.0]
            if self.network is not None:
                xi = self.network.features(e + e_dot + chi_d + chi_d_dot + chi_d_ddot)
                for j in range(2):
                    for i in range(len(xi)):
                        h_hat[j] += run["H"][i][j] * xi[i]
                run["xi"] = xi
            # (3.10) u = Ĥᵀξ + P₁r + P₂ sign(r) + Δ,  Δ = Qχ̄ + r/(2π²)
            u = [0.0, 0.0]
            terms_u = []
            for j in range(2):
                Q_chi = run["Q"][j] * e[j] if self.delta else 0.0  # Qχ̄ of Δ
                r_att = r[j] / (2.0 * run["pi"] ** 2) if self.delta else 0.0  # r/(2π²) of Δ
                Delta = Q_chi + r_att
                P1_r = run["P1"][j] * r[j]
                P2_sw = run["P2"][j] * switch(self.switching, r[j], run["boundary"])
                u[j] = h_hat[j] + P1_r + P2_sw + Delta
                terms_u.append({"H^T xi": h_hat[j], "P1 r": P1_r, "P2 sign(r)": P2_sw, "Q chi": Q_chi, "r/(2 pi^2)": r_att})
                size_h = sum(abs(run["H"][i][j] * xi[i]) for i in range(len(xi))) if self.network is not None else 0.0
                run["size_u"][j] = size_h + abs(P1_r) + abs(P2_sw) + abs(Q_chi) + abs(r_att)
            run["terms_u"] = terms_u
            # (4.1) dĤ/dt = Λ_H ξ rᵀ (Λ_H = λI; σ-modification −λσĤ if leakage), forward Euler after u:
            # Ĥ_{n+1} = (1 − hλσ) Ĥ_n + hλ ξ_n r_nᵀ   (src/fosmc/rbf.py, RBFNetwork.update)
            if self.network is not None:
                step = self.h * run["lam"]
                for i in range(len(xi)):
                    for j in range(2):
                        run["H"][i][j] = run["H"][i][j] * (1.0 - step * run["sigma"]) + (xi[i] * step) * r[j]
            run["r"], run["h_hat"] = r, h_hat
            u_all.append(u)
        state["n"] = n + 1
        return np.array(u_all), state


# ----------------------------------------------------------------------------- the baseline
class OracleNTSMC:
    """Nonsingular terminal SMC (Feng, Yu, Man 2002) on the nominal chart model, literally.

    s = χ̄ + β⁻¹ sig(χ̄̇)^{p/q},  sig(x)^a = |x|^a sign(x),  1 < p/q < 2
    u = M̄₀(Θ) (χ̈_d + β (q/p) sig(χ̄̇)^{2−p/q} + K sign(s)) + V̄₀(Θ, Θ̇) χ̇,
    M̄₀ = diag(m/sin²Θ, I),  V̄₀ = [[−m Θ̇ cosΘ/sin³Θ, −m d Θ̇/sinΘ], [m d Θ̇/sinΘ, 0]]  (2.6)
    """

    def __init__(self, scenarios) -> None:
        self.scenarios = list(scenarios)
        first = self.scenarios[0].ntsmc
        self.p, self.q = first.p, first.q
        self.switching = first.switching.kind

    def init(self, batch, measurement, reference) -> dict:
        runs = []
        for b in range(batch):
            s = self.scenarios[b]
            runs.append({"beta": list(s.ntsmc.beta), "K": list(s.ntsmc.gain), "boundary": s.ntsmc.switching.boundary,
                         "m": s.robot.mass, "I": s.robot.inertia, "d": s.robot.com_offset, "r": [0.0, 0.0]})
        return {"runs": runs}

    def step(self, t, measurement, reference, state):
        pq = self.p / self.q
        u_all = []
        for b, run in enumerate(state["runs"]):
            e, e_dot, _, _, chi_d_ddot = _measured(measurement, reference, b)
            s = [0.0, 0.0]
            accel = [0.0, 0.0]
            for j in range(2):
                sgn = 1.0 if e_dot[j] > 0 else (-1.0 if e_dot[j] < 0 else 0.0)
                s[j] = e[j] + (1.0 / run["beta"][j]) * abs(e_dot[j]) ** pq * sgn  # s = χ̄ + β⁻¹ sig(χ̄̇)^{p/q}
                accel[j] = (chi_d_ddot[j] + run["beta"][j] * (self.q / self.p) * abs(e_dot[j]) ** (2.0 - pq) * sgn
                            + run["K"][j] * switch(self.switching, s[j], run["boundary"]))
            theta = float(measurement.chi[b, 1])
            y_dot, theta_dot = float(measurement.chi_dot[b, 0]), float(measurement.chi_dot[b, 1])
            m, inertia, md = run["m"], run["I"], run["m"] * run["d"]
            sin, cos = math.sin(theta), math.cos(theta)
            M0 = [[m / sin**2, 0.0], [0.0, inertia]]  # M̄₀ = TᵀMT
            V0 = [[-m * theta_dot * cos / sin**3, -md * theta_dot / sin], [md * theta_dot / sin, 0.0]]  # V̄₀
            chi_dot = [y_dot, theta_dot]
            u = [0.0, 0.0]
            size_u = [0.0, 0.0]
            for i in range(2):
                for j in range(2):
                    u[i] += M0[i][j] * accel[j] + V0[i][j] * chi_dot[j]
                    size_u[i] += abs(M0[i][j] * accel[j]) + abs(V0[i][j] * chi_dot[j])
            run["r"] = s
            run["size_r"] = [abs(e[j]) + abs(s[j] - e[j]) for j in range(2)]
            run["size_u"] = size_u
            u_all.append(u)
        return np.array(u_all), state


def oracle_for(name: str, scenarios):
    """The oracle of a registered controller name."""
    if name == "proposed":
        return OracleFOSMC(scenarios)
    if name == "proposed_delta0":
        return OracleFOSMC(scenarios, delta=False)
    if name == "proposed_integer":
        return OracleFOSMC(scenarios, fractional=False)
    if name == "proposed_no_nn":
        return OracleFOSMC(scenarios, network=False)
    if name == "ntsmc":
        return OracleNTSMC(scenarios)
    raise ValueError(f"no oracle for {name!r}")


# ----------------------------------------------------------------------------- the loop
def closed_loop(problem, controller, *, on_sample=None) -> dict:
    """Drive the model plant with ``controller`` under zero-order hold, written out in full.

    Per sample t_n = n h: measure χ = [y, Θ], χ̇ = [v sinΘ, ω] from x = [x, y, Θ, v, ω];
    u = controller.step(...); wheel torques τ = (TᵀB)⁻¹u = (r_w/2)[sinΘ u₁ + u₂/R,
    sinΘ u₁ − u₂/R] with the *nominal* r_w, R of the scenario; τ clipped to ±torque_limit;
    then one classical RK4 step per substep of the plant ``problem.plant.rhs`` with τ held
    and τ_d(t) at the stage times. Exact sensors only (the scenario must have no noise).

    ``on_sample(n, t, measurement, reference)`` is called at every sample (to step other
    controllers on the same measurements). Returns arrays t, chi, chi_dot, u, tau, tau_command
    shaped (n_t, B, ...).
    """
    from fosmc.controllers.base import Measurement

    runs = problem.scenarios
    for s in runs:
        if any(s.sensor.noise_chi) or any(s.sensor.noise_chi_dot):
            raise ValueError("closed_loop models exact sensors only")
    B, N, h = len(runs), problem.n_steps, problem.h
    x = np.array(problem.x0, dtype=float)
    out = {k: [] for k in ("t", "chi", "chi_dot", "u", "tau", "tau_command")}
    state = None
    for n in range(N + 1):
        t = n * h
        chi = np.array([[x[b, 1], x[b, 2]] for b in range(B)])
        chi_dot = np.array([[x[b, 3] * math.sin(x[b, 2]), x[b, 4]] for b in range(B)])
        measurement = Measurement(chi, chi_dot)
        reference = problem.reference.sample(t)
        if state is None:
            state = controller.init(B, measurement, reference)
        u, state = controller.step(t, measurement, reference, state)
        command = np.zeros((B, 2))
        tau = np.zeros((B, 2))
        for b in range(B):
            rw, R = runs[b].robot.wheel_radius, runs[b].robot.half_axle  # the nominal chart
            along, turn = math.sin(chi[b, 1]) * u[b, 0], u[b, 1] / R
            command[b] = [rw / 2 * (along + turn), rw / 2 * (along - turn)]  # τ = (TᵀB)⁻¹ u
            limit = runs[b].actuator.torque_limit
            for w in range(2):
                tau[b, w] = command[b, w] if limit is None else max(-limit, min(limit, command[b, w]))
        if on_sample is not None:
            on_sample(n, t, measurement, reference)
        for key, value in (("t", t), ("chi", chi), ("chi_dot", chi_dot), ("u", u), ("tau", tau),
                           ("tau_command", command)):
            out[key].append(value)
        if n == N:
            break
        substeps = runs[0].time.substeps
        dt = h / substeps
        for i in range(substeps):  # classical RK4 (Hairer, Nørsett, Wanner 1993, §II.1)
            ti = t + i * dt

            def f(s, y):
                d = None if problem.disturbance is None else problem.disturbance(s)
                return problem.plant.rhs(s, y, tau, d)

            k1 = f(ti, x)
            k2 = f(ti + dt / 2, x + dt / 2 * k1)
            k3 = f(ti + dt / 2, x + dt / 2 * k2)
            k4 = f(ti + dt, x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return {k: np.array(v) for k, v in out.items()}
