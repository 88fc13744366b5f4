"""Robustness studies: strict study files, deterministic sampling, executors, resume, summary.

References: the study contract of issue 8 and ``docs/studies.md`` (bars 2-4: a killed study
resumes losing and repeating nothing, diverging runs are recorded as failed and counted,
local and Dask executors give identical rows); McKay et al. 1979 for the Latin hypercube
property (one point per stratum per axis); for Sobol indices the analytic values of a linear
model with independent uniform inputs, S1_i = ST_i = a_i^2 / sum_j a_j^2.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from arm_models.arm26 import default_spec
from fes_bench.cli import main
from fes_bench.errors import ConfigError
from fes_bench.studies.run import run_study
from fes_bench.studies.spec import load_study
from fes_bench.studies.execute import VOLATILE_COLUMNS, RunTask, flatten_metrics, run_task
from fes_bench.studies.store import RunStore

BASE = {
    "name": "pid_elbow_short",
    "simulation": {"duration": 0.3, "timestep": 0.001, "seed": 0},
    "model": {"muscle_model": "thelen", "locked_joints": ["r_shoulder_elev"], "initial_activation": 0.05,
              "initial_posture": {"units": "deg", "angles": {"r_elbow_flex": 90.0}}},
    "reference": {"r_elbow_flex": {"units": "deg", "signal": {"sine": {"amplitude": 25.0, "angular_frequency": 1.0,
                                                                        "offset": 90.0}}}},
    "controller": {"name": "pid", "rate_hz": 1000.0, "params": {"kp": 3.0, "ki": 6.0, "kd": 0.15},
                   "mapping": {"r_elbow_flex": {"agonists": ["BRA"], "antagonists": ["TRIlat", "TRImed"]}}},
    "sensors": {"noise_std": 0.05, "units": "deg"},
}

#: 1e7 N per muscle makes the elbow exceed the engine's 200 rad/s divergence bound within
#: 2 ms at either forearm mass and gain (measured); 700 N is a normal arm.
STUDY = {
    "name": "small",
    "base": "base.yaml",
    "perturb": {
        "muscles.*.max_isometric_force": {"values": [700.0, 1.0e7], "per_muscle": "together"},
        "bodies.r_ulna_radius_hand.mass": {"relative": [-0.2, 0.2], "levels": 3},
    },
    "sampling": {"method": "grid", "seed": 3},
    "controllers": ["pid", {"name": "pid", "label": "pid_soft", "params": {"kp": 1.5}}],
    "summary": {"rank_by": "r_elbow_flex.all.rms_error_deg", "worst": 2},
}


def write_study(folder: Path, study: dict | None = None, base: dict | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text(yaml.safe_dump(base or BASE))
    path = folder / "study.yaml"
    path.write_text(yaml.safe_dump(study or STUDY, sort_keys=False))
    return path


def comparable(table: pd.DataFrame) -> pd.DataFrame:
    """Rows by run id without the columns that depend on where and how fast a run ran."""
    return table.drop(columns=list(VOLATILE_COLUMNS)).sort_values("run_id").reset_index(drop=True)


# ----------------------------------------------------------------------------- loading
def test_dimensions_defaults_and_run_trees(tmp_path):
    study = load_study(write_study(tmp_path, {
        **STUDY, "perturb": {
            "muscles.*.optimal_fiber_length": {"relative": [-0.1, 0.1]},
            "muscles.BRA.max_isometric_force": {"relative": [-0.3, 0.3]},
            "muscles.*.tendon_slack_length": {"relative": [-0.05, 0.05], "per_muscle": "together"},
            "bodies.r_ulna_radius_hand.mass": {"range": [1.2, 1.8]},
            "model.muscle_model": {"values": ["thelen", "millard"]},
            "sensors.noise_std": {"relative": [-0.5, 0.5]},
        }, "sampling": {"method": "monte_carlo", "runs": 5, "seed": 11}}))
    spec = default_spec()
    names = [d.name for d in study.dimensions]
    # independent (default): one parameter per muscle; together: one for all six
    assert names[:6] == [f"muscles.{m}.optimal_fiber_length" for m in spec.muscle_properties]
    assert "muscles.*.tendon_slack_length" in names and len(names) == 6 + 1 + 1 + 1 + 1 + 1
    tasks = study.tasks()
    assert [t.run_id for t in tasks[:4]] == ["0000-pid", "0000-pid_soft", "0001-pid", "0001-pid_soft"]
    t = tasks[0]
    rel = t.params["muscles.BRA.max_isometric_force"]
    assert -0.3 <= rel <= 0.3
    muscles = t.tree["model"]["muscles"]
    # relative changes apply to the Arm26 defaults (exact arithmetic: default * (1 + change))
    assert muscles["BRA"]["max_isometric_force"] == spec.muscle_properties["BRA"]["max_isometric_force"] * (1 + rel)
    together = t.params["muscles.*.tendon_slack_length"]
    for m, props in spec.muscle_properties.items():
        assert muscles[m]["tendon_slack_length"] == props["tendon_slack_length"] * (1 + together)
    assert t.tree["model"]["muscle_model"] == t.params["model.muscle_model"]
    assert t.tree["sensors"]["noise_std"] == 0.05 * (1 + t.params["sensors.noise_std"])
    # every controller of a sample faces the same patient with the same seed
    a, b = tasks[0], tasks[1]
    assert a.seed == b.seed and a.params == b.params
    assert {k: v for k, v in a.tree.items() if k != "controller"} == {k: v for k, v in b.tree.items() if k != "controller"}
    assert a.tree["controller"]["params"]["kp"] == 3.0 and b.tree["controller"]["params"]["kp"] == 1.5
    assert len({t.seed for t in tasks}) == study.runs  # one seed per sample
    # the perturbation reaches the compiled model (spec overrides, compiled per run)
    from fes_bench.run.load import protocol_from_tree
    from fes_bench.plant.build import build_engine

    engine, arm = build_engine(protocol_from_tree(dict(t.tree), "t", tmp_path))
    assert arm.spec.muscle_properties["BRA"]["max_isometric_force"] == muscles["BRA"]["max_isometric_force"]
    assert arm.spec.bodies["r_ulna_radius_hand"].mass == t.tree["model"]["bodies"]["r_ulna_radius_hand"]["mass"]


@pytest.mark.parametrize("method,runs", [("monte_carlo", 7), ("latin_hypercube", 7), ("sobol", 16), ("grid", None)])
def test_sampling_is_deterministic_given_the_seed(tmp_path, method, runs):
    study = {**STUDY, "perturb": {"muscles.BRA.max_isometric_force": {"relative": [-0.3, 0.3]},
                                  "bodies.r_ulna_radius_hand.mass": {"relative": [-0.2, 0.2]}},
             "sampling": {"method": method, "seed": 5, **({"runs": runs} if runs else {})}}
    path = write_study(tmp_path, study)
    a, b = load_study(path), load_study(path)
    assert np.array_equal(a.unit, b.unit) and a.seeds == b.seeds
    assert [t.tree for t in a.tasks()] == [t.tree for t in b.tasks()]
    other = load_study(path, ["sampling.seed=6"])
    assert other.seeds != a.seeds
    if method != "grid":
        assert not np.array_equal(other.unit, a.unit)


def test_design_properties(tmp_path):
    perturb = {"muscles.BRA.max_isometric_force": {"relative": [-0.3, 0.3]},
               "bodies.r_ulna_radius_hand.mass": {"range": [1.0, 2.0]},
               "model.muscle_model": {"values": ["thelen", "millard"]}}
    lhs = load_study(write_study(tmp_path / "lhs", {**STUDY, "perturb": perturb,
                                                    "sampling": {"method": "latin_hypercube", "runs": 10}}))
    # one point in each of the 10 strata of every axis
    for j in range(3):
        assert sorted(np.floor(lhs.unit[:, j] * 10).astype(int)) == list(range(10))
    grid = load_study(write_study(tmp_path / "grid", {**STUDY, "perturb": perturb,
                                                      "sampling": {"method": "grid", "levels": 3}}))
    assert grid.runs == 3 * 3 * 2
    masses = sorted({t.params["bodies.r_ulna_radius_hand.mass"] for t in grid.tasks()})
    assert masses == [1.0, 1.5, 2.0]  # ends included
    sob = load_study(write_study(tmp_path / "sobol", {**STUDY, "perturb": perturb,
                                                      "sampling": {"method": "sobol", "runs": 4 * 5}}))
    n, d = 4, 3
    a, b = sob.unit[:n], sob.unit[n:2 * n]
    for i in range(d):  # Saltelli layout: A with column i from B
        ab = sob.unit[(2 + i) * n:(3 + i) * n]
        assert np.array_equal(np.delete(ab, i, axis=1), np.delete(a, i, axis=1))
        assert np.array_equal(ab[:, i], b[:, i])


def test_studies_sharing_seed_runs_and_names_sample_the_same_patients(tmp_path):
    patients = {"muscles.*.max_isometric_force": {"relative": [-0.3, 0.3]},
                "bodies.r_ulna_radius_hand.mass": {"relative": [-0.2, 0.2]}}
    sampling = {"method": "latin_hypercube", "runs": 12, "seed": 4}
    a = load_study(write_study(tmp_path / "a", {**STUDY, "perturb": patients, "sampling": sampling}))
    b = load_study(write_study(tmp_path / "b", {**STUDY, "sampling": sampling,
                                                "perturb": {**patients, "sensors.noise_std": {"range": [0.0, 0.2]}}}))
    d = len(a.dimensions)
    assert [x.name for x in b.dimensions[:d]] == [x.name for x in a.dimensions]
    assert np.array_equal(a.unit, b.unit[:, :d]) and a.seeds == b.seeds
    assert len(set(b.unit[:, d])) == 12  # the extra parameter is sampled too


BAD = [
    ({"perturb": {"muscles.FOO.max_isometric_force": {"relative": [-0.1, 0.1]}}}, "perturb.muscles.FOO.max_isometric_force", "unknown muscle"),
    ({"perturb": {"muscles.*.strength": {"relative": [-0.1, 0.1]}}}, "perturb.muscles.*.strength", "unknown muscle property"),
    ({"perturb": {"bodies.r_femur.mass": {"relative": [-0.1, 0.1]}}}, "perturb.bodies.r_femur.mass", "unknown body"),
    ({"perturb": {"sensors.gain": {"relative": [-0.1, 0.1]}}}, "perturb.sensors.gain", "unknown key 'gain'"),
    ({"perturb": {"simulation.seed": {"values": [1, 2]}}}, "perturb.simulation.seed", "own seed"),
    ({"perturb": {"controller.params.kp": {"relative": [-0.1, 0.1]}}}, "perturb.controller.params.kp", "controllers:"),
    ({"perturb": {"muscles.BRA.max_isometric_force": {"relative": [-0.1, 0.1], "range": [1, 2]}}},
     "perturb.muscles.BRA.max_isometric_force", "exactly one of"),
    ({"perturb": {"muscles.BRA.max_isometric_force": {"relative": [0.1, -0.1]}}},
     "perturb.muscles.BRA.max_isometric_force.relative", "low < high"),
    ({"perturb": {"muscles.BRA.max_isometric_force": {"relative": [-1.5, 0.1]}}},
     "perturb.muscles.BRA.max_isometric_force.relative", "> -1"),
    ({"perturb": {"muscles.BRA.max_isometric_force": {"relative": [-0.1, 0.1], "per_muscle": "together"}}},
     "perturb.muscles.BRA.max_isometric_force.per_muscle", "only for muscles.*"),
    ({"perturb": {"muscles.BRA.max_isometric_force": {"range": [-10, 100]}}},
     "perturb.muscles.BRA.max_isometric_force", "outside the valid range (0, 1e+07]"),
    ({"perturb": {"model.muscle_model": {"values": ["thelen", "hill1938"]}}}, "perturb.model.muscle_model",
     "unknown muscle model"),
    ({"perturb": {"sensors.delay": {"relative": [-0.1, 0.1]}}}, "perturb.sensors.delay.relative", "nonzero numeric default"),
    ({"perturb": {"tremor.frequency_hz": {"range": [4, 8]}}}, "perturb.tremor.frequency_hz", "no tremor block"),
    ({"perturb": {}}, "perturb", "at least one"),
    ({"sampling": {"method": "halton", "runs": 4}}, "sampling.method", "expected one of"),
    ({"sampling": {"method": "monte_carlo"}}, "sampling.runs", "required"),
    ({"sampling": {"method": "sobol", "runs": 10}}, "sampling.runs", "N (d + 2)"),
    ({"sampling": {"method": "grid", "runs": 5}}, "sampling.runs", "has 6 runs"),
    ({"controllers": ["pid", "fuzzy"]}, "controllers[1].name", "unknown controller"),
    ({"controllers": [{"name": "pid", "params": {"kq": 1.0}}]}, "controllers[0].params.kq", "unknown key"),
    ({"controllers": ["pid", "pid"]}, "controllers[1].label", "used twice"),
    ({"controllers": [{"name": "pid", "gains": {}}]}, "controllers[0].gains", "unknown key"),
    ({"overrides": {"simulation": {"duration": -1.0}}}, "overrides.simulation.duration", "must be > 0"),
    ({"base": "missing.yaml"}, "base", "not found"),
    ({"runs": 10}, "runs", "unknown key"),
]


@pytest.mark.parametrize("change,key,message", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_study_files_name_the_key(tmp_path, change, key, message):
    path = write_study(tmp_path, {**STUDY, **change})
    with pytest.raises(ConfigError) as info:
        load_study(path)
    keys = [p for p, _ in info.value.problems]
    assert key in keys, info.value
    assert message in str(info.value)


def test_validate_command_exits_2_on_a_bad_study(tmp_path, capsys):
    bad = write_study(tmp_path / "bad", {**STUDY, "perturb": {"muscles.FOO.max_isometric_force": {"range": [1, 2]}}})
    good = write_study(tmp_path / "good")
    assert main(["validate", str(good)]) == 0
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "perturb.muscles.FOO.max_isometric_force" in err and "Traceback" not in err
    assert main(["study", str(bad), "--out", str(tmp_path / "out"), "--executor", "serial"]) == 2
    assert main(["study", str(good), "--out", str(tmp_path / "out"), "--executor", "ray"]) == 2


# ----------------------------------------------------------------------------- rows, store
def test_flatten_metrics():
    flat = flatten_metrics({"j": {"all": {"rms_error_deg": 1.5}, "settling_time_s": None}, "effort": {"BRA": {"x": 2}},
                            "tag": "thelen", "spectrum": [1.0, 2.0]})
    assert flat["metric.j.all.rms_error_deg"] == 1.5 and flat["metric.effort.BRA.x"] == 2.0
    assert np.isnan(flat["metric.j.settling_time_s"]) and flat["metric.tag"] == "thelen"
    assert "metric.spectrum" not in flat


def test_store_keeps_every_column_readable_and_ignores_cut_writes(tmp_path):
    store = RunStore(tmp_path, {"p": "float64"})
    base = {"sample": 0, "controller": "c", "controller_name": "pid", "seed": 1, "study_seed": 0,
            "wall_time_s": 0.1, "cpu_time_s": 0.1, "worker": "w", "param.p": 0.5}
    store.append([{**base, "run_id": "0000-c", "status": "diverged", "error": "boom"}])
    store.append([{**base, "run_id": "0001-c", "status": "ok", "error": None, "metric.a": 1.0}])
    store.append([{**base, "run_id": "0002-c", "status": "ok", "error": None, "metric.a": 2.0, "metric.b": 3.0}])
    (store.path / ".part-000003.parquet.tmp").write_bytes(b"PAR1 cut short")  # a write killed midway
    table = pd.read_parquet(store.path)  # plain pandas sees every column of every part
    assert list(table["run_id"]) == ["0000-c", "0001-c", "0002-c"]
    assert {"metric.a", "metric.b"} <= set(table.columns)
    assert table["metric.b"].isna().tolist() == [True, True, False]
    reopened = RunStore(tmp_path, {"p": "float64"})
    assert reopened.run_ids() == {"0000-c", "0001-c", "0002-c"} and reopened.failed_count() == 1
    assert not list(store.path.glob(".*.tmp"))
    # compaction: one part, same rows; a compaction cut short after its rename is completed
    parts = sorted(store.path.glob("part-*.parquet"))
    saved = {p.name: p.read_bytes() for p in parts}
    reopened.compact()
    assert [p.name for p in store.path.glob("part-*.parquet")] == ["part-000003.parquet"]
    pd.testing.assert_frame_equal(pd.read_parquet(store.path), table)
    for name, data in saved.items():  # as if killed before deleting the merged parts
        (store.path / name).write_bytes(data)
    again = RunStore(tmp_path, {"p": "float64"})
    assert [p.name for p in store.path.glob("part-*.parquet")] == ["part-000003.parquet"]
    assert again.run_ids() == {"0000-c", "0001-c", "0002-c"} and again.failed_count() == 1
    again.append([{**base, "run_id": "0003-c", "status": "ok", "error": None, "metric.a": 4.0}])
    assert list(pd.read_parquet(store.path)["run_id"]) == ["0000-c", "0001-c", "0002-c", "0003-c"]


def test_failing_runs_become_rows(tmp_path):
    study = load_study(write_study(tmp_path))
    task = next(t for t in study.tasks() if t.params["muscles.*.max_isometric_force"] == 1.0e7)
    row = run_task(task)
    assert row["status"] == "diverged" and "diverged at t = " in row["error"]
    broken = RunTask(**{**task.__dict__, "tree": {**task.tree, "simulation": {"duration": -1.0}}})
    row = run_task(broken)
    assert row["status"] == "error" and "simulation.duration" in row["error"]


# ----------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The small study (6 patients x 2 controllers, 0.3 s runs, half diverge) on the local process pool."""
    folder = tmp_path_factory.mktemp("local")
    path = write_study(folder / "in")
    study = load_study(path)
    outcome = run_study(study, folder / "out", executor="local", workers=2)
    return study, outcome


def test_local_study_end_to_end_records_failures_and_summarises(local_run):
    study, outcome = local_run
    table = pd.read_parquet(outcome.folder / "runs.parquet")
    assert len(table) == 12 and table["run_id"].is_unique and outcome.ran == 12
    diverged = table["param.muscles.*.max_isometric_force"] == 1.0e7
    assert (table.loc[diverged, "status"] == "diverged").all()
    assert table.loc[diverged, "error"].str.contains("qdot.r_elbow_flex").all()
    assert (table.loc[~diverged, "status"] == "ok").all()
    assert table.loc[~diverged, "metric.r_elbow_flex.all.rms_error_deg"].notna().all()
    assert table.loc[diverged, "metric.r_elbow_flex.all.rms_error_deg"].isna().all()
    md = (outcome.folder / "summary.md").read_text()
    assert "| pid | 6 | 3 | 3 | 0 | 50.0 % |" in md and "| pid_soft | 6 | 3 | 3 | 0 | 50.0 % |" in md
    assert "Failed runs (3)" in md and "Spearman" in md
    assert "pid: 3/6 ok (50.0 %), 3 diverged, 0 errors" in outcome.summary
    assert (outcome.folder / "plots" / "distributions.png").stat().st_size > 1000
    assert (outcome.folder / "plots" / "r_elbow_flex.all.rms_error_deg_vs_parameters.png").is_file()
    worst = sorted(p.name for p in (outcome.folder / "worst").glob("*.yaml"))
    assert len(worst) == 4  # 2 per controller
    meta = json.loads((outcome.folder / "study.json").read_text())
    assert meta["tasks"] == 12 and meta["fingerprint"] == study.fingerprint()


def test_worst_run_protocol_replays_the_recorded_metrics(local_run, tmp_path):
    from fes_bench.run.load import load_protocol
    from fes_bench.run.protocol_run import run_protocol

    study, outcome = local_run
    table = pd.read_parquet(outcome.folder / "runs.parquet").set_index("run_id")
    first = sorted((outcome.folder / "worst").glob("*.yaml"))[0]
    result = run_protocol(load_protocol(first))
    # same protocol, same seed: bit for bit
    assert result.metrics["r_elbow_flex"]["all"]["rms_error_deg"] == \
        table.loc[first.stem, "metric.r_elbow_flex.all.rms_error_deg"]


def test_executors_give_identical_rows(local_run, tmp_path):
    study, outcome = local_run
    local = comparable(pd.read_parquet(outcome.folder / "runs.parquet"))
    serial = run_study(study, tmp_path / "serial", executor="serial", summarize=False)
    dask = run_study(study, tmp_path / "dask", executor="dask", workers=1, summarize=False)
    pd.testing.assert_frame_equal(comparable(serial.table), local)
    pd.testing.assert_frame_equal(comparable(dask.table), local)
    assert (serial.table["worker"].str.split(":").str[-1] == str(os.getpid())).all()
    assert not (local["controller"].isna()).any()


def test_a_lost_worker_loses_only_its_runs_in_flight(local_run):
    from fes_bench.studies.execute import LocalExecutor

    study, outcome = local_run
    tasks = [t for t in study.tasks() if t.params["muscles.*.max_isometric_force"] == 700.0]
    rows: list[dict] = []
    with LocalExecutor(1) as ex:
        for got in ex.run(tasks):
            if not rows:
                os.kill(int(got[0]["worker"].rsplit(":", 1)[1]), signal.SIGKILL)  # mid-run of the next
            rows += got
    assert sorted(r["run_id"] for r in rows) == sorted(t.run_id for t in tasks)  # each exactly once
    assert all(r["status"] == "ok" for r in rows) and len({r["worker"] for r in rows}) == 2
    # the retried run gives the same numbers as on the study's own workers
    recorded = pd.read_parquet(outcome.folder / "runs.parquet").set_index("run_id")
    again = pd.DataFrame(rows).set_index("run_id")
    cols = [c for c in again.columns if c.startswith(("metric.", "param."))]
    pd.testing.assert_frame_equal(again[cols], recorded.loc[again.index, cols], check_dtype=False)


def test_rerunning_into_a_used_folder_needs_resume(local_run, capsys):
    from fes_bench.studies.store import StudyMismatch

    study, outcome = local_run
    with pytest.raises(StudyMismatch, match="--resume"):
        run_study(study, outcome.folder, executor="serial")
    again = run_study(study, outcome.folder, executor="serial", resume=True, summarize=False)
    assert again.ran == 0 and again.skipped == 12
    assert "warning" not in capsys.readouterr().err
    meta_path = outcome.folder / "study.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "code": "older code"}))
    run_study(study, outcome.folder, executor="serial", resume=True, summarize=False)
    assert "simulation code changed" in capsys.readouterr().err
    changed = load_study(Path(study.source), ["overrides.simulation.duration=0.2"])
    with pytest.raises(StudyMismatch, match="different study"):
        run_study(changed, outcome.folder, executor="serial", resume=True)


def test_sobol_indices_of_a_linear_model(tmp_path):
    from fes_bench.studies.summary import sobol_table, spearman_table

    study = load_study(write_study(tmp_path, {
        **STUDY, "controllers": ["pid"],
        "perturb": {"muscles.BRA.max_isometric_force": {"relative": [-0.3, 0.3]},
                    "bodies.r_ulna_radius_hand.mass": {"relative": [-0.2, 0.2]},
                    "sensors.noise_std": {"relative": [-0.5, 0.5]}},
        "sampling": {"method": "sobol", "runs": 256 * 5, "seed": 2}}))
    u = study.unit
    y = 1.0 * u[:, 0] + 2.0 * u[:, 1]  # the third parameter has no effect
    table = pd.DataFrame({"sample": np.arange(study.runs), "status": "ok", "metric.y": y,
                          **{f"param.{d.name}": [t.params[d.name] for t in study.tasks()] for d in study.dimensions}})
    tab, note = sobol_table(study, table, "y")
    # analytic: S_i = a_i^2 / sum a^2 = 0.2, 0.8, 0; Saltelli 2010 estimators with N = 256
    # scrambled Sobol points are within a few 1e-2 of it (observed error < 0.02)
    np.testing.assert_allclose(tab["S1"], [0.2, 0.8, 0.0], atol=0.05)
    np.testing.assert_allclose(tab["ST"], [0.2, 0.8, 0.0], atol=0.05)
    rho = spearman_table(study, table, ["y"])["y"]
    assert rho.iloc[1] > rho.iloc[0] > 0.3 and abs(rho.iloc[2]) < 0.1
    table.loc[3, "status"] = "diverged"
    assert sobol_table(study, table, "y")[0] is None  # a hole in the design: no indices


# ----------------------------------------------------------------------------- interrupt, resume
def _cli(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "fes_bench.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _parts(folder: Path) -> int:
    d = folder / "runs.parquet"
    return len(list(d.glob("part-*.parquet"))) if d.is_dir() else 0


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited (nobody may reap an orphan here)


def _stop_after(proc: subprocess.Popen, folder: Path, parts: int, sig: int) -> None:
    deadline = time.monotonic() + 60
    while _parts(folder) < parts and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the study finished before it could be interrupted"
    proc.send_signal(sig)
    proc.wait(30)


def test_killed_study_resumes_losing_and_repeating_nothing(tmp_path):
    # 12 runs of 0.6 s on one worker, about 0.05 s each: time to kill the CLI midway
    study = {**STUDY, "perturb": {"bodies.r_ulna_radius_hand.mass": {"relative": [-0.2, 0.2]}},
             "sampling": {"method": "latin_hypercube", "runs": 12, "seed": 9}, "controllers": ["pid"],
             "overrides": {"simulation": {"duration": 0.6}}}
    path = write_study(tmp_path / "in", study)
    out = tmp_path / "out"
    args = ("study", str(path), "--out", str(out), "--workers", "1")
    proc = _cli(*args)
    _stop_after(proc, out, 3, signal.SIGKILL)  # no chance to clean up
    before = pd.read_parquet(out / "runs.parquet")
    assert 3 <= len(before) < 12
    # the orphaned worker sees its pipe close and exits
    worker = int(before["worker"].iloc[0].rsplit(":", 1)[1])
    deadline = time.monotonic() + 20
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker)

    proc = _cli(*args[:-2], "--executor", "serial", "--resume")  # any executor resumes
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert f"{12 - len(before)} runs in" in stdout and f"({len(before)} already done)" in stdout
    final = pd.read_parquet(out / "runs.parquet")
    assert sorted(final["run_id"]) == sorted(t.run_id for t in load_study(path).tasks())
    assert (final["status"] == "ok").all()
    # rows recorded before the kill are untouched (a repeated run would have a new wall time
    # and worker, or a second row)
    kept = final.set_index("run_id").loc[before["run_id"]].reset_index()
    pd.testing.assert_frame_equal(kept, before)


def test_interrupted_study_keeps_finished_runs_and_exits_130(tmp_path, monkeypatch, capsys):
    import fes_bench.studies.execute as studies_exec

    path = write_study(tmp_path / "in")
    out = tmp_path / "out"
    real, calls = studies_exec.run_task, []

    def run_then_interrupt(task):
        row = real(task)
        calls.append(task.run_id)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the third run finishes
        return row

    monkeypatch.setattr(studies_exec, "run_task", run_then_interrupt)
    assert main(["study", str(path), "--out", str(out), "--executor", "serial"]) == 130
    assert "3 of 12 runs are recorded" in capsys.readouterr().err
    assert sorted(pd.read_parquet(out / "runs.parquet")["run_id"]) == sorted(calls)
    assert not (out / "summary.md").exists()
    calls.clear()
    monkeypatch.setattr(studies_exec, "run_task", real)
    assert main(["study", str(path), "--out", str(out), "--executor", "serial", "--resume", "--quiet"]) == 0
    final = pd.read_parquet(out / "runs.parquet")
    assert len(final) == 12 and final["run_id"].is_unique and (out / "summary.md").is_file()


def test_record_worst_writes_rerun_recordings(local_run, tmp_path):
    from fes_bench.studies.summary import record_worst

    study, outcome = local_run
    lines = record_worst(study, outcome.table, tmp_path, 1)
    # one per controller: the successful run with the highest rank metric
    ok = outcome.table[outcome.table["status"] == "ok"]
    expected = ok.loc[ok.groupby("controller")["metric.r_elbow_flex.all.rms_error_deg"].idxmax(), "run_id"]
    assert sorted(line.split()[1] for line in lines) == sorted(expected)
    for rid in expected:
        rrd = tmp_path / "worst" / rid / "run.rrd"
        assert rrd.stat().st_size > 1000 and (tmp_path / "worst" / rid / "metrics.json").is_file()


def test_shipped_studies_load_and_share_their_patients():
    protocols = Path(__file__).resolve().parents[3] / "protocols"
    elbow = load_study(protocols / "study_predictor_elbow.yaml")
    tremor = load_study(protocols / "study_tremor.yaml")
    assert elbow.runs == 200 and len(elbow.dimensions) == 6 * 3 + 2
    assert [c.name for c in tremor.controllers] == ["pid", "predictor", "cmc"]
    freq = next(d for d in tremor.dimensions if d.name == "tremor.frequency_hz")
    assert freq.targets == (("tremor", "oscillatory_drive", "frequency_hz"),) and (freq.low, freq.high) == (4.0, 8.0)
    # the tremor study's patients are the tracking study's (its docstring says so)
    shared = [d.name for d in elbow.dimensions]
    assert [d.name for d in tremor.dimensions[:len(shared)]] == shared
    assert np.array_equal(elbow.unit, tremor.unit[:, :len(shared)]) and elbow.seeds == tremor.seeds


def test_a_second_study_on_the_same_folder_is_refused_and_the_first_keeps_every_row(tmp_path, capsys):
    """Issue 15 bar 3: the folder is locked for the study's lifetime; the second writer gets exit
    2 naming the holder, and the first finishes with all its rows."""
    study = {**STUDY, "perturb": {"bodies.r_ulna_radius_hand.mass": {"relative": [-0.2, 0.2]}},
             "sampling": {"method": "latin_hypercube", "runs": 12, "seed": 9}, "controllers": ["pid"],
             "overrides": {"simulation": {"duration": 0.6}}}
    path = write_study(tmp_path / "in", study)
    out = tmp_path / "out"
    first = _cli("study", str(path), "--out", str(out), "--workers", "1")
    deadline = time.monotonic() + 60
    while _parts(out) < 1 and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert first.poll() is None, "the first study finished before the second could try"
    assert main(["study", str(path), "--out", str(out), "--executor", "serial", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is in use by another study (pid " in err, err
    _, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    table = pd.read_parquet(out / "runs.parquet")
    assert sorted(table["run_id"]) == sorted(t.run_id for t in load_study(path).tasks())
    assert (table["status"] == "ok").all() and len(table) == 12
