"""Hand fuzz: mutated scenario files (structure and bytes) through the CLI (in process), counting outcomes.

Usage: python tests/fuzz_by_hand/scenarios.py SEED N MODE [WORKDIR]
MODE: mixed (structural + byte-level mutations; simulate, montecarlo, sweep), extreme (numbers scaled by
10^±k), uncertainty (mutated [uncertainty]; montecarlo), mujoco (mutated [plant] on MuJoCo).
Counts exit codes; TRACEBACK (an exception escaped the CLI), HANG (> 90 s), SILENTLY WRONG (exit 0 with
a non-finite metric or series of a run reported successful, or metrics.json that is not strict JSON).
Not collected by pytest (no test_ prefix); run by hand, it takes minutes.
"""
import json, math, os, random, signal, sys, traceback, collections, tomllib, re, tempfile
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import numpy as np
from typer.testing import CliRunner
from fosmc.cli import app
from fosmc.config import to_toml
import test_fuzz as tf

rng = random.Random(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
N = int(sys.argv[2]) if len(sys.argv) > 2 else 300
MODE = sys.argv[3] if len(sys.argv) > 3 else "mixed"
runner = CliRunner()
root = sys.argv[4] if len(sys.argv) > 4 else tempfile.mkdtemp(prefix="fosmc-fuzz-")
counts = collections.Counter()
bad = []

class Hang(Exception):
    pass

def alarm(*_):
    raise Hang()
signal.signal(signal.SIGALRM, alarm)

WILD = [0, -1, 1, 2, 0.5, 1e308, -1e308, 5e-324, 1e-300, 1e300, float("nan"), float("inf"), -float("inf"), True, False,
        "0.5", "", "[/x]", "a:b:3", ":smile:", "\x00", "é", None, [], [1.0], [1.0, 2.0], [1.0, 2.0, 3.0], [[1.0]], {},
        {"kind": "normal"}, 2**63 - 1, -(2**63), 7, 9, 4096, 4097, 0.1, 0.0999, 1e-12, 3.0, 1.56, 3.1416]

def value():
    r = rng.random()
    if r < 0.6:
        return rng.choice(WILD)
    if r < 0.8:
        return rng.uniform(-10, 10) * 10 ** rng.randint(-6, 6)
    return [rng.uniform(-5, 5) for _ in range(rng.randint(0, 4))]

UNC = {"mass": [-0.2, 0.3], "viscous_v": [0.0, 2.0], "disturbance_scale": [0.5, 1.5],
       "disturbance_phase": [0.0, 6.28], "initial_error_theta": {"kind": "normal", "mean": 0.2, "std": 0.1, "range": [0.0, 0.4]},
       "noise_chi_y": [0.0, 0.001], "disturbance_frequency_scale": [0.8, 1.2], "wheel_radius": [-0.1, 0.1]}
BASE_U = dict(tf._copy(tf.BASE), uncertainty=UNC)
PATHS_U = [p for p in tf._leaves(BASE_U) if p[0] == "uncertainty"] + tf.PATHS

PLANT = {"kind": "mujoco", "wheel_friction": 20.0, "timestep": 2.5e-4, "integrator": "implicitfast", "cone": "elliptic",
         "solver": "Newton", "iterations": 100, "tolerance": 1e-8, "noslip_iterations": 0, "impratio": 1.0,
         "contact_timeconst": 0.001, "contact_dampratio": 1.0, "max_wheel_slip": 0.5, "caster_share": 0.2,
         "caster_distance": 0.4, "wheel_mass": 0.1, "wheel_spin_inertia": 1e-4}

def structural():
    if MODE == "mujoco":
        data = dict(tf._copy(tf.BASE), plant=dict(PLANT))
        data["time"]["final"] = 0.01
        for _ in range(rng.randint(1, 3)):
            key = rng.choice(list(PLANT) + ["robot", "controller"])
            if key in PLANT:
                old = PLANT[key]
                data["plant"][key] = rng.choice([value(), value(), (old * 10.0 ** rng.choice([-8, -3, 3, 8])) if isinstance(old, float) else value()])
            else:
                tf._mutate(data, ("set", rng.choice([p for p in tf.PATHS if p[0] == key]), value()))
        try:
            text = to_toml(data); tomllib.loads(text); return text.encode()
        except Exception:
            return None
    if MODE == "uncertainty":
        data = tf._copy(BASE_U)
        data["time"]["final"] = 0.02
        for _ in range(rng.randint(1, 3)):
            tf._mutate(data, (rng.choice(["set", "set", "delete", "add"]), rng.choice(PATHS_U[:40]), value()))
        try:
            text = to_toml(data); tomllib.loads(text); return text.encode()
        except Exception:
            return None
    data = tf._copy(tf.BASE)
    data["time"]["final"] = 0.02
    for _ in range(rng.randint(1, 4)):
        path = rng.choice(tf.PATHS)
        tf._mutate(data, (rng.choice(["set", "set", "set", "delete", "add"]), path, value()))
    try:
        text = to_toml(data)
        tomllib.loads(text)
        return text.encode()
    except Exception:
        return None

NUMERIC = [p for p in tf.PATHS if isinstance(tf._copy(tf.BASE) and __import__("functools").reduce(lambda n, k: n[k], p, tf.BASE), (int, float)) and not isinstance(__import__("functools").reduce(lambda n, k: n[k], p, tf.BASE), bool)]

def extreme():
    data = tf._copy(tf.BASE)
    data["time"]["final"] = 0.02
    for _ in range(rng.randint(1, 3)):
        path = rng.choice(NUMERIC)
        node = data
        for k in path[:-1]:
            node = node[k]
        old = node[path[-1]]
        if isinstance(old, int) and not isinstance(old, bool):
            node[path[-1]] = rng.choice([1, 3, 5, 7, 9, 11, 13, 99, 1023, 4096, 2**31 - 1])
        else:
            node[path[-1]] = float(old or 1.0) * 10.0 ** rng.choice([-300, -100, -20, -8, -3, 3, 8, 20, 100, 300, 307])
    try:
        text = to_toml(data)
        tomllib.loads(text)
        return text.encode()
    except Exception:
        return None

def textual():
    data = tf._copy(tf.BASE)
    data["time"]["final"] = 0.02
    text = to_toml(data).encode()
    op = rng.choice(["flip", "cut", "dup", "insert", "latin1", "deep", "swap"])
    b = bytearray(text)
    if op == "flip":
        for _ in range(rng.randint(1, 5)):
            i = rng.randrange(len(b)); b[i] = rng.randrange(256)
    elif op == "cut":
        b = b[: rng.randrange(len(b))]
    elif op == "dup":
        lines = bytes(b).split(b"\n"); i = rng.randrange(len(lines)); lines.insert(i, lines[i]); b = bytearray(b"\n".join(lines))
    elif op == "insert":
        i = rng.randrange(len(b)); b[i:i] = rng.choice([b"[", b"]", b"=", b"\"", b"{", b"[[x]]\n", b"\n[time]\n", b"1e999"])
    elif op == "latin1":
        b += "name = \"café\"\n".encode("latin-1")
    elif op == "deep":
        d = rng.choice([10, 40, 200, 1000, 5000]); b = bytearray(b"x = " + b"[" * d + b"]" * d + b"\n")
    elif op == "swap":
        lines = bytes(b).split(b"\n"); rng.shuffle(lines); b = bytearray(b"\n".join(lines))
    return bytes(b)

def check_outputs(out, res):
    """Silently wrong: success reported with non-finite numbers, or an unreadable metrics.json."""
    path = os.path.join(out, "metrics.json")
    if not os.path.exists(path):
        return "exit 0 without metrics.json"
    try:
        m = json.loads(open(path).read(), parse_constant=lambda t: (_ for _ in ()).throw(ValueError(t)))
    except ValueError as e:
        return f"metrics.json not strict JSON: {e}"
    for name, rec in m.items():
        if rec["success"]:
            for k in ("l2_y", "l2_theta", "peak_torque", "control_energy"):
                if rec.get(k) is None or not math.isfinite(rec[k]):
                    return f"{name} success with {k} = {rec.get(k)}"
            from fosmc.result import Result
            r = Result.load(os.path.join(out, name))
            for s in ("u", "tau", "error", "x"):
                if s in r and not np.all(np.isfinite(r[s])):
                    return f"{name} success with non-finite {s}"
    return None

for i in range(N):
    kind = MODE if MODE != "mixed" else ("structural" if i % 2 == 0 else "textual")
    data = {"structural": structural, "textual": textual, "extreme": extreme, "uncertainty": structural, "mujoco": structural}[kind]()
    if data is None:
        counts["skipped (not TOML-writable)"] += 1
        continue
    path = os.path.join(root, f"f{i}.toml")
    with open(path, "wb") as fh:
        fh.write(data)
    out = os.path.join(root, f"out{i}")
    cmd = ["montecarlo", path, "--runs", "3", "--executor", "serial", "--no-plot", "--out", out] if MODE == "uncertainty" else (["simulate", path, "--no-plot", "--out", out] if MODE == "mujoco" else None) or rng.choice([["simulate", path, "--no-plot", "--out", out]] * 6 +
                     [["montecarlo", path, "--runs", "2", "--executor", "serial", "--no-plot", "--out", out]] * 2 +
                     [["sweep", path, "--grid", rng.choice(["controller.alpha=0.2,0.5", "controller.network.leakage=0,0.1",
                      "robot.mass=1:10:2", "controller.A.0=true", "x=1", "controller.alpha=0:1:3", "time.final=0.01,0.02",
                      "initial.error.1=0.1,1.56", "controller.network.nodes=3,5"]),
                       "--executor", "serial", "--no-plot", "--out", out]])
    signal.alarm(90)
    try:
        res = runner.invoke(app, cmd, catch_exceptions=True)
        signal.alarm(0)
    except Hang:
        counts["HANG"] += 1
        bad.append((path, cmd[0], "hang"))
        continue
    exc = res.exception
    if isinstance(exc, Hang):
        counts["HANG"] += 1; bad.append((path, cmd[0], "hang")); continue
    if exc is not None and not isinstance(exc, SystemExit):
        counts["TRACEBACK"] += 1
        bad.append((path, cmd[0], "".join(traceback.format_exception(exc))[-600:]))
        continue
    code = res.exit_code
    if code == 2:
        if res.output.count("error:") != 1:
            counts["exit 2, not one message"] += 1; bad.append((path, cmd[0], res.output[-400:]))
        else:
            counts["exit 2 (clean error)"] += 1
    elif code == 0:
        why = check_outputs(out, res) if cmd[0] == "simulate" else None
        if why:
            counts["SILENTLY WRONG"] += 1; bad.append((path, cmd[0], why))
        else:
            counts["exit 0"] += 1
    elif code == 1:
        counts["exit 1 (a run failed, reported)"] += 1
    else:
        counts[f"exit {code}"] += 1; bad.append((path, cmd[0], res.output[-400:]))
print(dict(counts))
for b in bad[:40]:
    print("----", b[0], b[1]); print(b[2])
