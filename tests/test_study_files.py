"""Files of a study people load: ``runs.parquet`` beside ``runs.csv``, the same table typed."""

import numpy as np
import pandas as pd

from fosmc.config import apply_overrides, load_scenario
from fosmc.experiments.executors import SerialExecutor
from fosmc.experiments.store import read_table
from fosmc.experiments.study import Study, run_study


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
