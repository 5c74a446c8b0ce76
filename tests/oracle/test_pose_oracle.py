"""The full-pose controllers stepped beside their literal oracle (pose_reference.py), sample by sample.

Both come from the same scenarios: the shipped controller through the registry
(``build_controller(name, problem)``, so the builders' reading of the gain sections is under
test too), the oracle from the validated gain sections, the path and the robot, directly.
The oracle drives the model plant (:func:`pose_reference.closed_loop`); at every sample the
shipped controller gets the same measurement and reference rows through its public
``init``/``step`` (which run the compiled step through the generated ``step_batch``). u is
compared at every step, and ν_c, ν̇_c and pose_fosmc's r.

Tolerance: ``|shipped − oracle| ≤ RTOL · S`` with S the sum of the absolute values of the
terms the quantity is made of (rounding happens at the size of the terms; for pose_fosmc's
fractional term the GL sums of both routes, see pose_reference.py), RTOL = 1e-12 as in
test_oracle.py: a reordered sum passes, a wrong term, sign or index fails by orders of
magnitude (test_a_wrong_gain_fails: a 1 % gain error is far outside).
"""

from __future__ import annotations

import numpy as np
import pytest

from fosmc.config import parse_scenario
from fosmc.controllers import build_controller
from fosmc.problem import Problem

from .pose_reference import OracleBackstepping, OracleKanayamaPD, OraclePoseFOSMC, OraclePoseNetwork, closed_loop

RTOL = 1e-12
#: Two runs starting off the path on either side, heading off by ±0.3 rad, one of them moving.
RUNS = ({"initial": {"offset": [0.2, -0.15, 0.3]}},
        {"initial": {"offset": [-0.1, 0.2, -0.3], "velocity": [0.2, -0.1]}})
PATHS = {
    "circle": {"kind": "circle", "radius": 1.0, "speed": 0.5},
    "lemniscate": {"kind": "lemniscate", "half_width": 1.5, "period": 20.0},
    "reversing-line": {"kind": "line", "speed": 0.4, "rotation": 2.5, "reverse": True},
}
GAINS = {
    "kanayama_pd": [{"kinematic": {"K_x": 3.0, "K_y": 5.0, "K_theta": 3.5}, "kp": [80.0, 40.0], "kd": [2.0, 0.7],
                     "derivative_filter": 0.02},
                    {"kinematic": {"K_x": 2.0, "K_y": 4.0, "K_theta": 2.5}, "kp": [60.0, 30.0], "kd": [1.0, 0.2],
                     "derivative_filter": 0.01}],
    "backstepping": [{"kinematic": {"K_x": 2.5, "K_y": 6.0, "K_theta": 4.0}, "K4": [8.0, 12.0]},
                     {"kinematic": {"K_x": 1.5, "K_y": 3.0, "K_theta": 2.0}, "K4": [5.0, 6.0]}],
    "pose_fosmc": [{"kinematic": {"K_x": 2.0, "K_y": 5.0, "K_theta": 3.0}, "alpha": 0.4, "A": [3.0, 2.0],
                    "P1": [40.0, 25.0], "P2": [0.2, 0.1], "Q": [6.0, 4.0], "attenuation": 0.9,
                    "network": {"learning_rate": 3000.0}, "derivative": {"method": "full", "initial": "none"}},
                   {"kinematic": {"K_x": 1.0, "K_y": 3.0, "K_theta": 2.0}, "alpha": 0.4, "A": [2.0, 1.0],
                    "P1": [30.0, 20.0], "P2": [0.1, 0.3], "Q": [3.0, 5.0], "attenuation": 1.3,
                    "network": {"learning_rate": 2000.0}, "derivative": {"method": "full", "initial": "none"}}],
}


def merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


#: pose_fosmc's ablations and the oracle's switches that remove the same piece.
ABLATIONS = {"pose_fosmc_delta0": {"delta": False}, "pose_fosmc_delta0_matched": {"delta": "matched"},
             "pose_fosmc_integer": {"fractional": False}, "pose_fosmc_no_nn": {"network": None}}


def scenarios(name, path="lemniscate", final=2.0, **changes):
    """Two runs of a pose scenario on ``path`` with the paper's friction, mismatch and a disturbance
    (``name`` a pose_fosmc ablation: its gains are pose_fosmc's, in the [pose_fosmc] table)."""
    base = {
        "time": {"final": final}, "controllers": [name],
        "reference": {"kind": "path", "path": PATHS[path]},
        "mismatch": {"mass": 0.2, "inertia": 0.2, "wheel_radius": -0.02},
        "friction": {"viscous_v": 1.0, "viscous_omega": 0.2, "coulomb_v": 0.5, "coulomb_omega": 0.1},
        "disturbance": {"terms": [{"kind": "sinusoid", "amplitude": [0.5, 0.5, 0.2], "frequency": [0.16, 0.16, 0.32],
                                   "phase": [0.0, 1.5707963267948966, 0.0]}]},
        "actuator": {"torque_limit": 5.0},
    }
    section = "pose_fosmc" if name in ABLATIONS else name
    return [parse_scenario(merge(merge(base, RUNS[b]), {section: merge(GAINS[section][b], changes)}))
            for b in range(2)]


def oracle_for(name, runs):
    h = runs[0].time.step
    sections = [r.gains("pose_fosmc" if name in ABLATIONS else name) for r in runs]
    if name == "kanayama_pd":
        return OracleKanayamaPD(h, sections)
    if name == "backstepping":
        nominal = [{"mass": r.robot.mass, "inertia": r.robot.inertia, "com_offset": r.robot.com_offset} for r in runs]
        return OracleBackstepping(h, sections, nominal)
    switches = dict(ABLATIONS.get(name, {}))
    network = switches.pop("network", OraclePoseNetwork.for_scenario(runs[0]))
    return OraclePoseFOSMC(h, sections, network, **switches)


def lockstep(name, runs, keys=("nu_c",)):
    """Drive the plant with the oracle; step the shipped controller on the same samples."""
    problem = Problem.from_scenarios(runs)
    shipped = build_controller(name, problem)
    oracle = oracle_for(name, runs)
    rec = {"u": [], **{k: [] for k in keys}}
    orec = {"u": [], "size_u": [], "size_r": [], **{k: [] for k in keys}}
    holder = {}

    class Recorded:
        def init(self, batch, measurement, reference):
            return oracle.init(batch, measurement, reference)

        def step(self, t, measurement, reference, state):
            u, state = oracle.step(t, measurement, reference, state)
            orec["u"].append(u)
            for k in orec:
                if k != "u" and k in state["runs"][0]:
                    orec[k].append(np.array([run[k] for run in state["runs"]]))
            return u, state

    def on_sample(n, t, measurement, reference):
        if n == 0:
            holder["state"] = shipped.init(measurement.pose.shape[0], measurement, reference)
        u, holder["state"] = shipped.step(t, measurement, reference, holder["state"])
        rec["u"].append(u.copy())
        for k in keys:
            if k in shipped.diagnostic_columns:
                rec[k].append(np.array(getattr(holder["state"], k), copy=True))

    first = runs[0]
    closed_loop(problem.reference, Recorded(), start(runs, problem.reference), first.time.final, first.time.step,
                problem.plant, first.robot, torque_limit=first.actuator.torque_limit,
                disturbance=lambda t: problem.disturbance(t), on_sample=on_sample)
    return {k: np.array(v) for k, v in rec.items()}, {k: np.array(v) for k, v in orec.items() if v}


def start(runs, path):
    """x(0): the path's start pose plus each run's offset, moving at its initial velocity (the scenario's rule)."""
    s = path.sample(0.0)
    out = []
    for r in runs:
        dx, dy, dth = r.initial.offset
        v, w = r.initial.velocity
        out.append([s.p[0, 0, 0] + dx, s.p[0, 0, 1] + dy, s.theta[0] + dth, v, w])
    return np.array(out)


def assert_agree(shipped, oracle, scale, what):
    worst = np.max(np.abs(shipped - oracle) / np.maximum(scale, 1e-300))
    assert worst <= RTOL, f"{what}: largest |shipped − oracle| / scale = {worst:.3g} > {RTOL:g}"
    return worst


@pytest.mark.parametrize("path", list(PATHS))
def test_kanayama_pd_equals_oracle(path):
    shipped, oracle = lockstep("kanayama_pd", scenarios("kanayama_pd", path))
    assert_agree(shipped["u"], oracle["u"], oracle["size_u"], "u")
    assert_agree(shipped["nu_c"], oracle["nu_c"], np.abs(oracle["nu_c"]) + 1.0, "ν_c")


@pytest.mark.parametrize("path", list(PATHS))
def test_backstepping_equals_oracle(path):
    shipped, oracle = lockstep("backstepping", scenarios("backstepping", path), keys=("nu_c", "nu_c_dot"))
    assert_agree(shipped["u"], oracle["u"], oracle["size_u"], "u")
    assert_agree(shipped["nu_c_dot"], oracle["nu_c_dot"], oracle["size_u"] / 5.0, "ν̇_c")


@pytest.mark.parametrize("changes", [
    {},
    {"derivative": {"initial": "caputo"}},
    {"switching": {"kind": "sat", "boundary": 0.05}},
    {"network": {"leakage": 0.2}},
], ids=["raw", "caputo", "sat", "leakage"])
def test_pose_fosmc_equals_oracle(changes):
    shipped, oracle = lockstep("pose_fosmc", scenarios("pose_fosmc", **changes), keys=("nu_c", "r", "h_hat"))
    assert_agree(shipped["u"], oracle["u"], oracle["size_u"], "u")
    assert_agree(shipped["r"], oracle["r"], oracle["size_r"], "r")
    # the network must matter here: Ĥᵀξ reaches a tenth of u after the first 0.5 s
    assert np.max(np.abs(oracle["h_hat"])) > 0.1 * np.max(np.abs(oracle["u"][500:]))


@pytest.mark.parametrize("name", list(ABLATIONS))
def test_pose_fosmc_ablation_equals_oracle_without_its_piece(name):
    """Each ablation against the oracle's pose_fosmc with that piece written out; the raw and Caputo
    forms (the integer surface has no memory to correct)."""
    changes = {} if name == "pose_fosmc_integer" else {"derivative": {"initial": "caputo"}}
    shipped, oracle = lockstep(name, scenarios(name, final=1.0, **changes), keys=("nu_c", "r", "h_hat"))
    assert_agree(shipped["u"], oracle["u"], oracle["size_u"], "u")
    assert_agree(shipped["r"], oracle["r"], oracle["size_r"], "r")
    if name == "pose_fosmc_no_nn":
        assert np.all(shipped["h_hat"] == 0.0)


@pytest.mark.parametrize("method", ["short", "fast"])
def test_pose_fosmc_fast_memory_within_its_bound(method):
    """The short and fast memories differ from the full GL sum by at most tol · h^{−γ} max_{k≤n} |ζ_k|
    (src/fosmc/fractional/streaming.py, ``error_bound``): so does r at the first sample where they
    could differ, and through the network the difference stays bounded by the same order."""
    runs = scenarios("pose_fosmc", "circle", final=1.5, derivative={"method": method, "tol": 1e-8},
                     network={"learning_rate": 1e-3})
    shipped, oracle = lockstep("pose_fosmc", runs, keys=("r", "zeta"))
    gamma = runs[0].pose_fosmc.alpha + 1.0
    bound = 1e-8 * runs[0].time.step ** (-gamma) * np.maximum.accumulate(np.abs(oracle["zeta"]), axis=0)
    err = np.abs(shipped["r"] - oracle["r"])
    assert np.all(err <= bound + RTOL * oracle["size_r"])
    assert np.max(err) > 0.0  # the approximation is not the full sum: the test sees it


def test_a_wrong_gain_fails():
    """The comparison has teeth: a 1 % change of one gain of the shipped controller is far outside."""
    runs = scenarios("kanayama_pd", "circle", final=0.5)
    problem = Problem.from_scenarios([r.replace({"kanayama_pd.kp.0": r.kanayama_pd.kp[0] * 1.01}) for r in runs])
    shipped = build_controller("kanayama_pd", problem)
    oracle = oracle_for("kanayama_pd", runs)
    rec, orec = [], []
    holder = {}

    class Recorded:
        def init(self, batch, measurement, reference):
            return oracle.init(batch, measurement, reference)

        def step(self, t, measurement, reference, state):
            u, state = oracle.step(t, measurement, reference, state)
            orec.append((u, np.array([run["size_u"] for run in state["runs"]])))
            return u, state

    def on_sample(n, t, measurement, reference):
        if n == 0:
            holder["s"] = shipped.init(2, measurement, reference)
        u, holder["s"] = shipped.step(t, measurement, reference, holder["s"])
        rec.append(u.copy())

    first = runs[0]
    closed_loop(problem.reference, Recorded(), start(runs, problem.reference), 0.5, first.time.step, problem.plant,
                first.robot, torque_limit=5.0, on_sample=on_sample)
    with pytest.raises(AssertionError):
        assert_agree(np.array(rec), np.array([o[0] for o in orec]), np.array([o[1] for o in orec]), "u")
