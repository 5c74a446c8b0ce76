"""Files people load: `runs.parquet` beside `runs.csv` (the same table, typed), and `metrics.json` with units."""

import numpy as np
import pandas as pd

from fosmc.config import apply_overrides, load_scenario
from fosmc.experiments.engine.executors import SerialExecutor
from fosmc.experiments.engine.store import read_table
from fosmc.experiments.engine.study import Study, run_study


def test_parquet_equals_csv(tmp_path):
    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.2})
    study = Study(kind="montecarlo", scenario=scn, controllers=("proposed", "ntsmc"), runs=3, seed=4)
    result = run_study(study, tmp_path / "mc", SerialExecutor(), plot=False)
    from_csv = read_table(tmp_path / "mc" / "runs.csv")
    from_parquet = pd.read_parquet(tmp_path / "mc" / "runs.parquet")
    pd.testing.assert_frame_equal(from_parquet, from_csv, check_exact=True)
    pd.testing.assert_frame_equal(from_parquet, result.table, check_exact=True)
    assert from_parquet["l2_y"].dtype == np.float64 and from_parquet["success"].dtype == bool
    assert len(from_parquet) == 6


def test_metrics_json_gives_the_unit_of_every_metric(tmp_path):
    import json

    from typer.testing import CliRunner

    from fosmc.cli import app
    from fosmc.metrics import METRICS

    scn = apply_overrides(load_scenario("paper"), {"time.final": 0.1})
    path = tmp_path / "s.toml"
    path.write_text(scn.to_toml(), encoding="utf-8")
    res = CliRunner().invoke(app, ["simulate", str(path), "-c", "proposed", "--out", str(tmp_path / "o"), "--no-plot"])
    assert res.exit_code == 0, res.output
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text(encoding="utf-8"))["proposed"]
    numbers = [k for k in metrics if k in METRICS]
    assert numbers and metrics["units"] == {k: METRICS[k].unit for k in numbers}
    assert metrics["units"]["l2_y"] == "m" and metrics["units"]["control_energy"] == "N²·m²·s"
