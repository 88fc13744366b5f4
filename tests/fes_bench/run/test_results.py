"""``fes_bench.run.results``: what a run folder holds, and that it reproduces the run.

Reference: docs/outputs.md (the run folder's files); ``protocol.resolved.yaml`` re-run must give
the same time series bit for bit.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd

import fes_bench
from fes_bench.run.results import json_safe, versions, write_run

TREE = {
    "name": "results_test",
    "simulation": {"duration": 0.2, "timestep": 0.001, "seed": 3},
    "model": {"locked_joints": ["r_shoulder_elev"],
              "initial_posture": {"units": "deg", "angles": {"r_elbow_flex": 80.0}}},
    "reference": {"r_elbow_flex": {"units": "deg", "signal": {"constant": {"value": 80.0}}}},
    "controller": {"name": "pid", "mapping": {"r_elbow_flex": {"agonists": ["BRA"], "antagonists": ["TRIlat"]}}},
    "sensors": {"noise_std": 0.1},
    "outputs": {"formats": ["parquet", "csv"]},
}


def test_json_safe_turns_numpy_and_non_finite_into_json() -> None:
    out = json_safe({"a": np.float64(1.5), "b": np.int64(2), "c": np.array([1.0, math.nan]), 3: (math.inf,)})
    assert out == {"a": 1.5, "b": 2, "c": [1.0, None], "3": [None]}
    json.dumps(out, allow_nan=False)


def test_versions_name_the_stack() -> None:
    v = versions()
    assert {"python", "numpy", "mujoco", "pandas"} <= set(v) and v["numpy"] == np.__version__


def test_run_folder_holds_everything_and_reproduces(tmp_path) -> None:
    from fes_bench.run.load import protocol_from_tree

    result = fes_bench.run_protocol(protocol_from_tree(TREE, source="<test>"))
    folder = write_run(result, tmp_path / "run")
    names = {p.name for p in folder.iterdir()}
    assert {"timeseries.parquet", "timeseries.csv", "metrics.json", "protocol.resolved.yaml", "run.json"} <= names
    df = pd.read_parquet(folder / "timeseries.parquet")
    pd.testing.assert_frame_equal(df, result.timeseries)
    csv = pd.read_csv(folder / "timeseries.csv")
    np.testing.assert_allclose(csv["q.r_elbow_flex"], df["q.r_elbow_flex"], rtol=1e-15)  # CSV keeps 17 digits
    info = json.loads((folder / "run.json").read_text())
    assert info["seed"] == 3 and info["settings"]["controller"] == "pid" and info["versions"]["numpy"]
    assert json.loads((folder / "metrics.json").read_text())["r_elbow_flex"]["all"]["rms_error_deg"] >= 0
    again = fes_bench.run_protocol(fes_bench.load_protocol(folder / "protocol.resolved.yaml"))
    pd.testing.assert_frame_equal(again.timeseries, result.timeseries, check_exact=True)
