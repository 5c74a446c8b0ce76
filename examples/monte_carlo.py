"""A small Monte Carlo study: the paper scenario's [uncertainty] table, every controller on each draw.

Runs on local processes by default; ``--executor dask`` starts a local Dask cluster, and
``fosmc.experiments.engine.executors.make_executor("dask", scheduler="tcp://HOST:8786")`` uses
an existing one. The folder holds runs.csv, summary.md and figures; rerunning resumes.

    python examples/monte_carlo.py --runs 20 --final 5
"""

import argparse
from pathlib import Path

import fosmc
from fosmc.experiments.engine.executors import make_executor
from fosmc.experiments.engine.study import Study, run_study


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--final", type=float, default=20.0, help="horizon in s")
    parser.add_argument("--executor", default="local", choices=("serial", "local", "dask"))
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--out", type=Path, default=Path("results/examples/montecarlo"))
    parser.add_argument("--no-plot", action="store_true")
    args = parser.parse_args(argv)

    scenario = fosmc.load_scenario("paper").replace({"time.final": args.final})
    study = Study(kind="montecarlo", scenario=scenario, controllers=("ntsmc", "proposed"), runs=args.runs)
    workers = None if args.executor == "serial" else args.workers
    result = run_study(study, args.out, make_executor(args.executor, workers=workers), force=True,
                       plot=not args.no_plot)
    table = result.table  # one row per (controller, run): draws, metrics, success
    print(table.groupby("controller")[["l2_y", "l2_theta"]].describe().T.round(4))
    print(f"wrote {result.folder}")


if __name__ == "__main__":  # the guard local worker processes need (they are spawned)
    main()
