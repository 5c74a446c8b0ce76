"""Your own reference trajectory: waypoints from TOML, and a Reference subclass in Python.

1. ``[reference] kind = "waypoints"``: a C² cubic spline through (t, y, Θ) points, with
   analytic χ̇_d and χ̈_d, validated when the scenario loads (times increasing, the heading
   away from the chart's singular set sin Θ = 0).
2. A :class:`fosmc.Reference` subclass implementing ``sample_grid`` only, handed to
   :meth:`fosmc.Problem.from_scenarios`.

    python examples/custom_trajectory.py --final 4
"""

import argparse
import tomllib

import numpy as np

import fosmc

WAYPOINTS = """
name = "waypoints-demo"
controllers = ["ntsmc", "proposed"]
[time]
final = {final}
[initial]
error = [0.1, 0.1]
[actuator]
torque_limit = 10.0
[reference]
kind = "waypoints"
[reference.waypoints]
times = {times}
y     = {y}
theta = {theta}
boundary = "clamped"    # start and end at rest
"""


class Weave(fosmc.Reference):
    """y_d = a sin(ω t), Θ_d = π/2 + b sin(ω t / 2): only sample_grid is written, the base derives the rest."""

    def __init__(self, a=0.3, b=0.3, frequency=0.2):
        self.a, self.b, self.w = a, b, 2 * np.pi * frequency

    def sample_grid(self, ts):
        ts = np.asarray(ts, dtype=float)
        w, a, b = self.w, self.a, self.b
        chi = np.stack([a * np.sin(w * ts), np.pi / 2 + b * np.sin(w * ts / 2)], axis=-1)
        dot = np.stack([a * w * np.cos(w * ts), b * w / 2 * np.cos(w * ts / 2)], axis=-1)
        ddot = np.stack([-a * w**2 * np.sin(w * ts), -b * w**2 / 4 * np.sin(w * ts / 2)], axis=-1)
        return fosmc.ReferenceSample(chi[:, None], dot[:, None], ddot[:, None])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--final", type=float, default=10.0, help="horizon in s")
    args = parser.parse_args(argv)
    T = args.final

    times = [0.0, 0.25 * T, 0.5 * T, 0.75 * T, T]
    text = WAYPOINTS.format(final=T, times=times, y=[0.0, 0.4, 0.0, -0.4, 0.0], theta=[1.57, 1.2, 1.57, 1.9, 1.57])
    scenario = fosmc.parse_scenario(tomllib.loads(text))
    for name in scenario.controllers:
        res = fosmc.simulate(scenario, name)
        print(f"waypoints  {name:10s} L² = {fosmc.metrics.l2_norm(res)[0].round(4)}  {res.message[0]}")

    problem = fosmc.Problem.from_scenarios(scenario, reference=Weave())
    res = fosmc.simulate(problem, "ntsmc")
    print(f"Weave      ntsmc      L² = {fosmc.metrics.l2_norm(res)[0].round(4)}  {res.message[0]}")


if __name__ == "__main__":
    main()
