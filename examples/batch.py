"""One batched simulation: five robot masses side by side along the batch axis.

A list of scenarios is simulated in one call when their structure agrees (same time grid,
reference, controller options); numbers such as masses and gains may differ run by run.
Every series comes back shaped (n_t, B, ...).

    python examples/batch.py --final 2
"""

import argparse

import numpy as np

import fosmc


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--final", type=float, default=20.0, help="horizon in s")
    args = parser.parse_args(argv)

    base = fosmc.load_scenario("paper").replace({"time.final": args.final})
    mismatches = np.linspace(-0.3, 0.5, 5)  # true mass = nominal × (1 + δ)
    runs = [base.replace({"mismatch.mass": float(d)}) for d in mismatches]
    result = fosmc.simulate(runs, "proposed", record=("error", "tau"))
    assert result.error.shape[1] == len(runs)
    l2 = fosmc.metrics.l2_norm(result)
    print(" mass error   L²[χ̄₁] (m)   L²[χ̄₂] (rad)   ok")
    for d, row, ok in zip(mismatches, l2, result.success):
        print(f"   {d:+5.0%}      {row[0]:9.4g}     {row[1]:9.4g}    {ok}")


if __name__ == "__main__":
    main()
