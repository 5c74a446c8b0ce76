"""A literal, readable reference implementation of the full-pose controllers: their test oracle.

Written to be read beside the papers, like reference.py: every line of a law carries its
source, runs and channels are plain Python loops over floats, nothing is vectorised or
reordered. Built from the gain *settings* (the validated configuration models of
src/fosmc/controllers/pose_gains.py) and the path, never from the shipped controller object.

Independent routes where the shipped code takes a shortcut:

* the heading error's sine and cosine by ``math.sin(Θ_d − Θ)`` (the kernels use angle addition
  with the tabulated cos Θ_d, sin Θ_d);
* pose_fosmc's fractional term as the Grünwald–Letnikov derivative of order α of e_ν itself
  (raw: of e_ν; Caputo: of e_ν − e_ν(0)), where the shipped controller takes the GL derivative
  of order α + 1 of ζ = Σ h e_ν (the two agree exactly in exact arithmetic: docs/pose.md);
* backstepping's ν̇_c from the error dynamics written out here.

Shared with fosmc, because it is not under test: the path (src/fosmc/paths.py) and, in
:func:`closed_loop`, the plant's right-hand side and the disturbance.

References
----------
.. [1] Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, Proc. IEEE ICRA 1990, 384–389, eq. (3)–(4).
.. [2] R. Fierro, F. L. Lewis, J. Robotic Systems 14(3):149–163, 1997, §3–4.
.. [3] Kumar & Chaudhary 2025, eq. (3.1), (3.6)–(3.7), (3.10), (4.1).
"""

from __future__ import annotations

import math

import numpy as np

from fosmc.problem import build_path

from .reference import gl_weights, network_layout, switch

__all__ = ["OracleKanayamaPD", "OracleBackstepping", "OraclePoseFOSMC", "closed_loop", "kanayama"]


def _run_value(value, b):
    """A per-run entry: a scalar shared by every run, or entry b of a sequence."""
    arr = np.asarray(value, dtype=float)
    return float(arr) if arr.ndim == 0 else float(arr[b])


def _run_pair(value, b):
    arr = np.asarray(value, dtype=float)
    return [float(arr[0]), float(arr[1])] if arr.ndim == 1 else [float(arr[b, 0]), float(arr[b, 1])]


def _reference(ref, b):
    """(x_d, y_d, Θ_d, v_d, ω_d, v̇_d, ω̇_d) of run b from reference rows (1 or B, ≥ 7)."""
    row = ref[0 if ref.shape[0] == 1 else b]
    return [float(row[k]) for k in range(7)]


def pose_error(pose, ref_values):
    """Kanayama's (3): [e_x, e_y] = R(Θ)ᵀ (p_d − p), e_θ = Θ_d − Θ (not wrapped: only its sine, cosine are used)."""
    x, y, th = pose
    x_d, y_d, th_d = ref_values[0], ref_values[1], ref_values[2]
    e_x = math.cos(th) * (x_d - x) + math.sin(th) * (y_d - y)
    e_y = -math.sin(th) * (x_d - x) + math.cos(th) * (y_d - y)
    return e_x, e_y, th_d - th


def kanayama(e, v_d, w_d, K):
    """Kanayama's (4) with |v_d| in the heading term: v_c = v_d cos e_θ + K_x e_x,
    ω_c = ω_d + K_y v_d e_y + K_θ |v_d| sin e_θ."""
    e_x, e_y, e_th = e
    v_c = v_d * math.cos(e_th) + K["K_x"] * e_x
    w_c = w_d + K["K_y"] * v_d * e_y + K["K_theta"] * abs(v_d) * math.sin(e_th)
    size = [abs(v_d * math.cos(e_th)) + abs(K["K_x"] * e_x),
            abs(w_d) + abs(K["K_y"] * v_d * e_y) + abs(K["K_theta"] * v_d * math.sin(e_th))]
    return v_c, w_c, size


def _kinematic(settings, b):
    k = settings.kinematic
    return {"K_x": _run_value(k.K_x, b), "K_y": _run_value(k.K_y, b), "K_theta": _run_value(k.K_theta, b)}


def _rows(measurement, b):
    pose = [float(measurement.pose[b, j]) for j in range(3)]
    nu = [float(measurement.nu[b, j]) for j in range(2)]
    return pose, nu


class OracleKanayamaPD:
    """Kanayama's law and a PD loop on e_ν = ν_c − ν with the derivative filtered (T_f ḋ + d = ė_ν):
    d_n = (T_f d_{n−1} + e_n − e_{n−1}) / (T_f + h), d_0 = 0;  u = K_P e_ν + K_D d."""

    def __init__(self, h, settings_per_run) -> None:
        self.h, self.settings = h, list(settings_per_run)

    def init(self, batch, measurement, reference):
        return {"n": 0, "runs": [{"e_prev": [0.0, 0.0], "d": [0.0, 0.0]} for _ in range(batch)]}

    def step(self, t, measurement, reference, state):
        u_all = []
        for b, run in enumerate(state["runs"]):
            s = self.settings[b]
            pose, nu = _rows(measurement, b)
            ref = _reference(reference, b)
            v_c, w_c, size_c = kanayama(pose_error(pose, ref), ref[3], ref[4], _kinematic(s, b))
            e = [v_c - nu[0], w_c - nu[1]]
            d = [0.0, 0.0]
            if state["n"] > 0:
                for j in range(2):
                    d[j] = (s.derivative_filter * run["d"][j] + (e[j] - run["e_prev"][j])) / (s.derivative_filter + self.h)
            u = [s.kp[j] * e[j] + s.kd[j] * d[j] for j in range(2)]
            run["size_u"] = [s.kp[j] * (size_c[j] + abs(nu[j])) + abs(s.kd[j] * d[j])
                             + s.kd[j] * (size_c[j] + abs(nu[j])) / (s.derivative_filter + self.h) for j in range(2)]
            run["nu_c"], run["e_prev"], run["d"] = [v_c, w_c], e, d
            u_all.append(u)
        state["n"] += 1
        return np.array(u_all), state


class OracleBackstepping:
    """Fierro & Lewis: u = M̄ (ν̇_c + K₄ (ν_c − ν)) + V̄ ν on the nominal robot, ν̇_c from the error dynamics."""

    def __init__(self, h, settings_per_run, nominal_per_run) -> None:
        self.h, self.settings, self.nominal = h, list(settings_per_run), list(nominal_per_run)

    def init(self, batch, measurement, reference):
        return {"n": 0, "runs": [{} for _ in range(batch)]}

    def step(self, t, measurement, reference, state):
        u_all = []
        for b, run in enumerate(state["runs"]):
            s, nom = self.settings[b], self.nominal[b]
            K = _kinematic(s, b)
            pose, nu = _rows(measurement, b)
            v, w = nu
            ref = _reference(reference, b)
            v_d, w_d, a_d, b_d = ref[3], ref[4], ref[5], ref[6]
            e_x, e_y, e_th = pose_error(pose, ref)
            v_c, w_c, size_c = kanayama((e_x, e_y, e_th), v_d, w_d, K)
            # the error dynamics along the robot's motion (Kanayama 1990, (7))
            de_x = w * e_y - v + v_d * math.cos(e_th)
            de_y = -w * e_x + v_d * math.sin(e_th)
            de_th = w_d - w
            sgn = 0.0 if v_d == 0 else math.copysign(1.0, v_d)
            v_c_dot = a_d * math.cos(e_th) - v_d * math.sin(e_th) * de_th + K["K_x"] * de_x
            w_c_dot = (b_d + K["K_y"] * (a_d * e_y + v_d * de_y)
                       + K["K_theta"] * (sgn * a_d * math.sin(e_th) + abs(v_d) * math.cos(e_th) * de_th))
            m, inertia, d = nom["mass"], nom["inertia"], nom["com_offset"]
            acc = [v_c_dot + s.K4[0] * (v_c - v), w_c_dot + s.K4[1] * (w_c - w)]
            u = [m * acc[0] - m * d * w * w, inertia * acc[1] + m * d * w * v]  # M̄ ν̇_ref + V̄ ν (Fierro & Lewis §2)
            size_rate = [abs(a_d) + abs(v_d * de_th) + K["K_x"] * (abs(w * e_y) + abs(v) + abs(v_d)),
                         abs(b_d) + K["K_y"] * (abs(a_d * e_y) + abs(v_d) * (abs(w * e_x) + abs(v_d)))
                         + K["K_theta"] * (abs(a_d) + abs(v_d) * (abs(w_d) + abs(w)))]
            run["size_u"] = [m * (size_rate[0] + s.K4[0] * (size_c[0] + abs(v))) + abs(m * d * w * w),
                             inertia * (size_rate[1] + s.K4[1] * (size_c[1] + abs(w))) + abs(m * d * w * v)]
            run["nu_c"], run["nu_c_dot"] = [v_c, w_c], [v_c_dot, w_c_dot]
            u_all.append(u)
        state["n"] += 1
        return np.array(u_all), state


class OraclePoseNetwork:
    """ξ_i = exp(−‖ẑ − c_i‖²/σ²) (3.7) over z = [ζ, e_ν, ν_d, ν̇_d], ẑ = (z − mid)/half, centres as reference.py."""

    def __init__(self, settings, lower, upper, seed=0) -> None:
        self.lower, self.upper = [float(v) for v in lower], [float(v) for v in upper]
        self.centers, self.sigma = network_layout(settings, len(self.lower), seed)

    @classmethod
    def for_scenario(cls, scenario):
        """Input ranges as ``pose_network_for`` (src/fosmc/controllers/__init__.py): ±zeta_range for ζ,
        ±error_range for e_ν, and for v_d, ω_d, v̇_d, ω̇_d their own range along the path over the
        horizon (4001 samples), widened by 10 % and at least ±0.1 wide."""
        settings = scenario.pose_fosmc.network
        path = build_path(scenario.reference.path)
        s = path.sample_grid(np.linspace(0.0, scenario.time.final, 4001))
        lower = [-settings.zeta_range[0], -settings.zeta_range[1], -settings.error_range[0], -settings.error_range[1]]
        upper = [settings.zeta_range[0], settings.zeta_range[1], settings.error_range[0], settings.error_range[1]]
        for signal in (s.v, s.omega, s.v_dot, s.omega_dot):
            values = [float(v) for v in signal]
            lo, hi = min(values), max(values)
            mid, half = (lo + hi) / 2, max((hi - lo) / 2 * 1.1, 0.1)
            lower.append(mid - half)
            upper.append(mid + half)
        return cls(settings, lower, upper, seed=scenario.seed)

    @property
    def n_nodes(self):
        return len(self.centers)

    def features(self, z):
        z_hat = [(z[d] - (self.lower[d] + self.upper[d]) / 2) / ((self.upper[d] - self.lower[d]) / 2)
                 for d in range(len(z))]
        out = []
        for c in self.centers:
            dist2 = 0.0
            for d in range(len(z)):
                dist2 += (z_hat[d] - c[d]) ** 2
            out.append(math.exp(-dist2 / self.sigma**2))
        return out


class OraclePoseFOSMC:
    """The paper's (3.1), (3.10), (4.1) on the velocity layer of Kanayama's law (docs/pose.md):

    e_ν = ν_c − ν,  ζ_n = ζ_{n−1} + h e_n,  r = D^α e_ν + e_ν + A ζ  (= D^{α+1}ζ + ζ̇ + Aζ),
    u = Ĥᵀξ + P₁ r + P₂ sign(r) + Q ζ + r/(2π²),  Ĥ ← (1 − hλσ) Ĥ + hλ ξ rᵀ.

    D^α by the full Grünwald–Letnikov sum of order α of e_ν (Caputo: of e_ν − e_ν(0)).

    The ablations, each with its piece written out of the law above: ``fractional=False`` drops
    D^α e_ν (r = e_ν + Aζ); ``delta=False`` drops Δ; ``delta="matched"`` keeps only r/(2π²) of Δ;
    ``network=None`` is Ĥ ≡ 0."""

    def __init__(self, h, settings_per_run, network: OraclePoseNetwork | None, *, fractional=True,
                 delta=True) -> None:
        self.h, self.settings = h, list(settings_per_run)
        self.fractional, self.delta = fractional, delta
        first = self.settings[0]
        self.alpha = first.alpha
        self.initial = first.derivative.initial
        self.switching = first.switching.kind
        self.network = network
        self.weights = gl_weights(self.alpha, 1)

    def init(self, batch, measurement, reference):
        return {"n": 0, "runs": [{"zeta": [0.0, 0.0], "zeta_max": [0.0, 0.0], "e": [[], []], "e0": None,
                                  "H": None if self.network is None else [[0.0, 0.0] for _ in self.network.centers]}
                                 for _ in range(batch)]}

    def _gl(self, run, j, n):
        """D^α e_ν,j(t_n) ≈ h^{−α} Σ_{k=0}^{n} w_k g_{n−k}, g = e_ν,j (raw) or e_ν,j − e_ν,j(0) (Caputo)."""
        if len(self.weights) < n + 1:
            self.weights = gl_weights(self.alpha, 2 * (n + 1))
        total, size = 0.0, 0.0
        for k in range(n + 1):
            g = run["e"][j][n - k] - (run["e0"][j] if self.initial == "caputo" else 0.0)
            total += self.weights[k] * g
            size += abs(self.weights[k] * g)
        return self.h ** (-self.alpha) * total, self.h ** (-self.alpha) * size

    def step(self, t, measurement, reference, state):
        n = state["n"]
        u_all = []
        for b, run in enumerate(state["runs"]):
            s = self.settings[b]
            pose, nu = _rows(measurement, b)
            ref = _reference(reference, b)
            v_c, w_c, size_c = kanayama(pose_error(pose, ref), ref[3], ref[4], _kinematic(s, b))
            e = [v_c - nu[0], w_c - nu[1]]
            if run["e0"] is None:
                run["e0"] = list(e)
            r, size_r, frac = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
            for j in range(2):
                run["zeta"][j] = run["zeta"][j] + self.h * e[j]
                run["zeta_max"][j] = max(run["zeta_max"][j], abs(run["zeta"][j]))
                run["e"][j].append(e[j])
                gl_size = 0.0
                if self.fractional:
                    frac[j], gl_size = self._gl(run, j, n)
                    # the shipped ζ-route's GL sum of order γ = α + 1 rounds at the size of its terms:
                    # Σ_k |w_k| = 2γ < 4 for 1 < γ < 2, so at most 4 h^{−γ} max|ζ|
                    gl_size += 4.0 * self.h ** (-self.alpha - 1.0) * run["zeta_max"][j]
                r[j] = frac[j] + e[j] + s.A[j] * run["zeta"][j]  # (3.1) on ζ (integer order: frac = 0)
                size_r[j] = gl_size + size_c[j] + abs(nu[j]) + abs(s.A[j] * run["zeta"][j])
            h_hat, xi = [0.0, 0.0], None
            if self.network is not None:
                xi = self.network.features([run["zeta"][0], run["zeta"][1], e[0], e[1], ref[3], ref[4], ref[5], ref[6]])
                for j in range(2):
                    for i in range(len(xi)):
                        h_hat[j] += run["H"][i][j] * xi[i]
            u, size_u = [0.0, 0.0], [0.0, 0.0]
            for j in range(2):
                q_zeta = s.Q[j] * run["zeta"][j] if self.delta is True else 0.0
                gain = 1.0 / (2.0 * s.attenuation**2) if self.delta in (True, "matched") else 0.0
                delta = q_zeta + r[j] * gain  # Δ = Qζ + r/(2π²), or its part the ablation keeps
                sw = s.P2[j] * switch(self.switching, r[j], s.switching.boundary)
                u[j] = h_hat[j] + s.P1[j] * r[j] + sw + delta  # (3.10)
                size_u[j] = (sum(abs(run["H"][i][j] * xi[i]) for i in range(len(xi))) if xi else 0.0) \
                    + (s.P1[j] + gain) * size_r[j] + abs(sw) + abs(q_zeta)
            if self.network is not None:  # (4.1), forward Euler after u
                step = self.h * s.network.learning_rate
                for i in range(len(xi)):
                    for j in range(2):
                        run["H"][i][j] = run["H"][i][j] * (1.0 - step * s.network.leakage) + (xi[i] * step) * r[j]
            run.update(r=r, frac=frac, h_hat=h_hat, nu_c=[v_c, w_c], size_r=size_r, size_u=size_u)
            u_all.append(u)
        state["n"] = n + 1
        return np.array(u_all), state


def closed_loop(path, controller, x0, final, h, plant, nominal, *, torque_limit=None, disturbance=None,
                on_sample=None):
    """Drive the model plant with ``controller`` under zero-order hold, written out in full.

    Per sample t_n = n h: measure the pose [x, y, Θ] and ν = [v, ω] from x (exact sensors);
    the reference rows of the path; u = controller.step(...); τ = (r_w/2)[F + M/R, F − M/R] with
    the nominal r_w, R; τ clipped to ±torque_limit; then one classical RK4 step of
    ``plant.rhs`` with τ held and τ_d(t) at the stage times. ``on_sample(n, t, measurement,
    reference)`` is called at every sample (to step the shipped controllers on the same inputs).
    """
    from fosmc.pose import PoseMeasurement, reference_rows

    x = np.array(x0, dtype=float)
    B, N = x.shape[0], int(round(final / h))
    rw, R = float(nominal.wheel_radius), float(nominal.half_axle)
    out = {k: [] for k in ("t", "x", "u", "tau", "ref")}
    state = None
    for n in range(N + 1):
        t = n * h
        measurement = PoseMeasurement(x[:, :3].copy(), x[:, 3:].copy())
        reference = reference_rows(path.sample(t))
        if state is None:
            state = controller.init(B, measurement, reference)
        u, state = controller.step(t, measurement, reference, state)
        tau = np.zeros((B, 2))
        for b in range(B):
            right, left = rw / 2 * (u[b, 0] + u[b, 1] / R), rw / 2 * (u[b, 0] - u[b, 1] / R)
            tau[b] = [right, left] if torque_limit is None else [max(-torque_limit, min(torque_limit, right)),
                                                                  max(-torque_limit, min(torque_limit, left))]
        if on_sample is not None:
            on_sample(n, t, measurement, reference)
        for key, value in (("t", t), ("x", x.copy()), ("u", u), ("tau", tau), ("ref", reference[0])):
            out[key].append(value)
        if n == N:
            break

        def f(s, y):
            return plant.rhs(s, y, tau, None if disturbance is None else disturbance(s))

        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return {k: np.array(v) for k, v in out.items()}
