"""Pin every shipped closed-loop result to an .npz, and compare a later tree against it.

``python benchmarks/pin_closed_loop.py save PATH`` records, at the checked-out code, every
series of: the scenarios paper, nominal, aggressive and traction × every registry controller
(RK4, the default); paper × proposed and ntsmc with RK45; and a Monte Carlo batch of 8 paper
runs (per-run mass, friction, disturbance scale, frequency and phase, initial errors, seeds)
under proposed and ntsmc. ``... compare PATH`` reruns the same and prints, per case, the
largest |difference| over every series and the moves of the Table 1 L² values: a purely
structural change of the loop must print 0.0 everywhere.
"""

from __future__ import annotations

import sys

import numpy as np

from fosmc.config import load_scenario
from fosmc.experiments.engine.montecarlo import run_scenario
from fosmc.metrics import l2_norm
from fosmc.simulation import simulate

SCENARIOS = ("paper", "nominal", "aggressive", "traction")
SHIPPED = ("proposed", "proposed_delta0", "proposed_integer", "proposed_no_nn", "proposed_delta0_matched",
           "proposed_no_nn_matched", "ntsmc")


def cases():
    """(label, scenarios, controller name) of every pinned run."""
    for name in SCENARIOS:
        for ctrl in SHIPPED:
            yield f"{name}/{ctrl}/rk4", load_scenario(name), ctrl
    rk45 = load_scenario("paper").replace({"time.integrator": "rk45"})
    for ctrl in ("proposed", "ntsmc"):
        yield f"paper/{ctrl}/rk45", rk45, ctrl
    base = load_scenario("paper").replace({"time.final": 5.0})
    batch = [run_scenario(base, 7, k)[0] for k in range(8)]
    for ctrl in ("proposed", "ntsmc"):
        yield f"montecarlo8/{ctrl}/rk4", batch, ctrl


def run_all() -> dict[str, np.ndarray]:
    out = {}
    for label, scenario, ctrl in cases():
        res = simulate(scenario, ctrl)
        for series, values in res.series.items():
            out[f"{label}:{series}"] = values
        out[f"{label}:l2"] = l2_norm(res)
        out[f"{label}:success"] = res.success
        print(label, "done", flush=True)
    return out


def main(argv):
    mode, path = argv[1], argv[2]
    now = run_all()
    if mode == "save":
        np.savez_compressed(path, **now)
        return
    old = np.load(path)
    labels = sorted({k.split(":")[0] for k in now})
    for label in labels:
        keys = [k for k in now if k.startswith(label + ":")]
        worst, where = 0.0, ""
        for k in keys:
            if k.endswith(":success"):
                assert np.array_equal(now[k], old[k]), k
                continue
            a, b = now[k], old[k]
            assert a.shape == b.shape, k
            with np.errstate(invalid="ignore"):
                d = np.where(np.isnan(a) & np.isnan(b), 0.0, np.abs(a - b))
            m = float(np.nanmax(d)) if d.size else 0.0
            if np.isnan(d).any():
                m = np.inf
            if m > worst:
                worst, where = m, k.split(":")[1]
        l2_now, l2_old = now[label + ":l2"], old[label + ":l2"]
        rel = float(np.max(np.abs(l2_now - l2_old) / np.abs(l2_old)))
        err = float(np.nanmax(np.abs(now[label + ":error"] - old[label + ":error"])))
        print(f"{label:40s} max|diff| {worst:.3e} ({where or '-'})  error {err:.3e}  L2 rel move {rel:.3e}")


if __name__ == "__main__":
    main(sys.argv)
