"""Bad input is refused before any work, with exit 2, the file and key named, nothing written;
run-time faults stop with a named state (issue 15, the part built so far).

Reference: issue 15's reproductions. Each case runs ``fes-bench validate`` (or ``run``) in
process on a shipped protocol changed by ``--set`` or on a written file.
"""

from __future__ import annotations

import os
import time
import tracemalloc
from pathlib import Path

import pytest

from fes_bench.cli import main
from fes_bench.errors import ConfigError
from fes_bench.protocol.yaml_io import MAX_ALIAS_NODES, parse_yaml

ROOT = Path(__file__).resolve().parents[3]
PID = ROOT / "protocols" / "pid_elbow_sine.yaml"

SETS = [
    ("elbow start beyond its range", "model.initial_posture.angles.r_elbow_flex=500", "r_elbow_flex: 500 deg is outside"),
    ("shoulder start beyond its range", "model.initial_posture.angles.r_shoulder_elev=-150", "outside the joint's range"),
    ("huge initial speed", "model.initial_posture.speeds={r_elbow_flex: 10000}", "beyond 50 rad/s"),
    ("run shorter than a step", "simulation.duration=0.0004", "shorter than one physics step"),
    ("run too long for memory", "simulation.duration=1.0e+12", "the limit is 2,000,000"),
    ("zero duration", "simulation.duration=0", "must be > 0 s"),
    ("step too large", "simulation.timestep=0.5", "timestep: must be in"),
    ("YAML 1.2 float accepted, then range", "simulation.timestep=1e-7", "timestep: must be in [1e-5, 0.01] s, got 1e-07"),
    ("string duration", "simulation.duration=ten", "simulation.duration: expected a number, got 'ten'"),
    ("negative seed", "simulation.seed=-1", "seed: must be >= 0"),
    ("huge isometric force", "model.muscles={BRA: {max_isometric_force: 1.0e+12}}", "outside the valid range (0, 1e+07]"),
    ("zero isometric force", "model.muscles={BRA: {max_isometric_force: 0}}", "outside the valid range"),
    ("pennation beyond the model", "model.muscles={BRA: {pennation_angle_at_optimal: 3.0}}", "outside the valid range [0, 1.4]"),
    ("negative pennation", "model.muscles={BRA: {pennation_angle_at_optimal: -0.1}}", "outside the valid range"),
    ("fiber longer than the arm", "model.muscles={TRIlong: {optimal_fiber_length: 5.0}}", "outside the valid range (0, 1]"),
    ("slow activation", "model.muscles={BRA: {activation_time_constant: 10}}", "outside the valid range"),
    ("infinite tendon", "model.muscles={BRA: {tendon_slack_length: .inf}}", "expected a finite number, got inf"),
    ("unknown muscle property", "model.muscles={BRA: {stiffness: 3}}", "unknown property"),
    ("unknown muscle", "model.muscles={BRAX: {max_isometric_force: 10}}", "unknown muscle"),
    ("non-positive body mass", "model.bodies={r_humerus: {mass: -1}}", "must be in (0, 500] kg, got -1"),
    ("absurd body mass", "model.bodies={r_humerus: {mass: 1.0e+6}}", "must be in (0, 500] kg"),
    ("inertia not positive definite", "model.bodies={r_humerus: {inertia: [0.01, 0.01, 0.01, 0.02, 0, 0]}}",
     "must be positive definite; its principal moments are -0.01"),
    ("inertia violating A + B >= C", "model.bodies={r_humerus: {inertia: [0.001, 0.001, 0.01, 0, 0, 0]}}",
     "violate the triangle inequality"),
    ("infinite inertia product", "model.bodies={r_humerus: {inertia: [0.01, 0.01, 0.01, .inf, 0, 0]}}",
     "expected a finite number"),
    ("zero inertia scale", "model.bodies={r_humerus: {inertia_scale: 0}}", "inertia_scale: must be in (0, 100]"),
    ("centre of mass off the body", "model.bodies={r_humerus: {mass_center: [10, 0, 0]}}", "within +-2 m"),
    ("unknown body", "model.bodies={r_femur: {mass: 1}}", "unknown body"),
    ("tremor band above Nyquist", "metrics.tremor_band_hz=[3, 480]", "must lie below 0.9 x the Nyquist frequency 500 Hz"),
    ("decimation below the tremor band", "outputs.decimation=100", "metrics.tremor_band_hz: upper edge 12 Hz"),
    ("sensor delay longer than the run", "sensors.delay=1000", "not shorter than the run"),
    ("sensor delay off the step grid", "sensors.delay=0.0005", "whole number of physics steps"),
    ("negative noise", "sensors.noise_std=-1", "must be >= 0"),
    ("unknown folder placeholder", "outputs.folder=runs/{nope}", "the only placeholder allowed is {name}"),
    ("format spec in the folder", "outputs.folder=runs/{name:>10}", "the only placeholder allowed is {name}"),
    ("broken folder template", "outputs.folder=runs/{name", "not a valid template"),
    ("name escaping the runs folder", "name=../../x", "name: '../../x'"),
    ("name with a separator", "name=a/b", "it names the run folder"),
    ("controller none keeping a mapping", "controller.name=none", "takes no mapping"),
    ("params for a controller that takes none", "controller.params.kp=1", None),  # with name=none below
    ("controller rate off the step grid", "controller.rate_hz=300", "whole multiple of the physics step"),
    ("unknown controller", "controller.name=pdi", "unknown controller 'pdi'"),
    ("unknown top-level key", "simulaton.duration=1", "simulaton: unknown key"),
    ("bad --set syntax", "simulation.duration", "expected KEY.PATH=VALUE"),
]


TREMOR = ROOT / "protocols" / "tremor_postural_elbow.yaml"
KINETIC = ROOT / "protocols" / "tremor_kinetic_elbow.yaml"
#: Filter cut-offs against the rates they filter at (issue 15: "filter cut-offs against the sample rate").
TREMOR_SETS = [
    ("modulation bandwidth above the step's Nyquist", TREMOR, "tremor.oscillatory_drive.modulation_bandwidth_hz=600",
     "tremor.oscillatory_drive.modulation_bandwidth_hz: 600 Hz must lie below the physics step's Nyquist"),
    ("preservation low-pass above Nyquist", KINETIC, "voluntary.preservation_cutoff_hz=600",
     "voluntary.preservation_cutoff_hz: 600 Hz must lie below the Nyquist frequency 500 Hz"),
    ("preservation low-pass above a decimated Nyquist", KINETIC, "outputs.decimation=250",
     "voluntary.preservation_cutoff_hz: 2 Hz must lie below the Nyquist frequency 2 Hz"),
]


@pytest.mark.parametrize("case,path,expr,fragment", TREMOR_SETS, ids=[s[0] for s in TREMOR_SETS])
def test_filter_cutoffs_are_checked_against_their_rates(capsys, case, path, expr, fragment) -> None:
    assert main(["validate", str(path), "--set", expr]) == 2
    err = capsys.readouterr().err
    assert fragment in err and str(path) in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("case,expr,fragment", SETS, ids=[s[0] for s in SETS])
def test_bad_sets_are_refused_at_validate(capsys, case, expr, fragment) -> None:
    sets = ["--set", expr]
    if case == "params for a controller that takes none":
        sets = ["--set", "controller.name=none", "--set", "controller.mapping={}", "--set", "controller.params={kp: 1}"]
        fragment = "controller.params.kp: unknown key; this block takes no keys"
    assert main(["validate", str(PID), *sets]) == 2
    err = capsys.readouterr().err
    assert fragment in err, err
    assert "Traceback" not in err and len(err) < 2000


FILES = [
    ("duplicate key", "name: a\nsimulation: {duration: 1}\nsimulation: {seed: 3}\n", "duplicate key 'simulation'"),
    ("malformed YAML", "name: [a\n", "malformed YAML"),
    ("not a mapping", "- a\n- b\n", "expected a mapping at the top level"),
    ("latin-1 bytes", b"name: caf\xe9\nsimulation: {duration: 1}\n", "not UTF-8 text (byte 0xe9 at offset 9)"),
    ("binary file", b"\x00\x01\x02 name", "is binary"),
    ("alias bomb", "a: &a [x,x,x,x,x,x,x,x,x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(9)),
     f"expand the document by more than {MAX_ALIAS_NODES:,} nodes"),
]


@pytest.mark.parametrize("case,content,fragment", FILES, ids=[f[0] for f in FILES])
def test_bad_files_are_refused_and_the_rest_still_validated(tmp_path, capsys, case, content, fragment) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(content if isinstance(content, bytes) else content.encode())
    assert main(["validate", str(bad), str(PID)]) == 2
    captured = capsys.readouterr()
    assert fragment in captured.err and str(bad) in captured.err, captured.err
    assert f"{PID}: ok" in captured.out  # the next file was still checked
    assert len(captured.err) < 2000


def test_a_fifo_is_refused_without_hanging(tmp_path, capsys) -> None:
    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)
    assert main(["validate", str(fifo)]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_alias_bomb_is_refused_fast_and_small() -> None:
    text = "a: &a [x,x,x,x,x,x,x,x,x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(9))
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(ConfigError):
        parse_yaml(text, "bomb.yaml")
    seconds, peak = time.perf_counter() - t0, tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # issue 15 bar 5: under 1 s and 100 MB (measured ~0.07 s and < 1 MB; the margin is the machine's load)
    assert seconds < 1.0 and peak < 100e6


def test_yaml_floats_follow_yaml_1_2() -> None:
    tree = parse_yaml("a: 1e-7\nb: 2E+3\nc: 10\nd: '1e-7'\ne: 1.5e3\n", "t.yaml")
    assert tree == {"a": 1e-7, "b": 2000.0, "c": 10, "d": "1e-7", "e": 1500.0}
    assert isinstance(tree["c"], int)


def _csv_protocol(tmp_path: Path, csv_text: str | bytes, **extra: object) -> Path:
    data = tmp_path / "ref.csv"
    data.write_bytes(csv_text if isinstance(csv_text, bytes) else csv_text.encode())
    text = PID.read_text()
    proto = tmp_path / "p.yaml"
    import yaml

    tree = yaml.safe_load(text)
    tree["reference"]["r_elbow_flex"]["signal"] = {"csv": {"path": "ref.csv", "column": "elbow", **extra}}
    proto.write_text(yaml.safe_dump(tree))
    return proto


CSVS = [
    ("NaN row", "time,elbow\n0,1\n1,nan\n2,3\n", "NaN or infinite"),
    ("text value", "time,elbow\n0,1\n1,abc\n", "non-numeric"),
    ("time going back", "time,elbow\n0,1\n2,1\n1,1\n", "must increase strictly"),
    ("duplicate time", "time,elbow\n0,1\n1,1\n1,2\n", "must increase strictly"),
    ("header only", "time,elbow\n", "0 data row(s)"),
    ("one row", "time,elbow\n0,1\n", "1 data row(s)"),
    ("absurd value", "time,elbow\n0,1\n1,1e308\n", "beyond 1e6"),
    ("missing column", "time,shoulder\n0,1\n1,2\n", "no column 'elbow'"),
    # a line merely containing 'endheader' is no storage header (was StopIteration): a plain CSV
    ("endheader inside a line", "not endheader here\ntime,elbow\n0,1\n1,2\n", "no column 'time' in ref.csv"),
    ("binary", b"time,elbow\n\x00\x00", "is binary"),
    ("latin-1", b"time,elbow\n0,1\n1,2 \xe9\n", "not UTF-8"),
]


_TEN_HZ = "time,elbow\n" + "".join(f"{i / 10:g},{i}\n" for i in range(20))
LOWPASS = [
    ("low-pass above the file's Nyquist", _TEN_HZ, 8.0, "8 Hz is not below the Nyquist frequency 5 Hz of ref.csv"),
    ("negative low-pass", _TEN_HZ, -1.0, "lowpass_hz: -1.0 Hz must be > 0"),
    ("low-pass on too few rows", "time,elbow\n0,1\n0.1,2\n0.2,3\n", 1.0, "the zero-phase low-pass needs at least 10"),
]


@pytest.mark.parametrize("case,content,cutoff,fragment", LOWPASS, ids=[c[0] for c in LOWPASS])
def test_reference_lowpass_is_checked_against_the_file_rate(tmp_path, capsys, case, content, cutoff, fragment) -> None:
    proto = _csv_protocol(tmp_path, content, lowpass_hz=cutoff)
    code = main(["validate", str(proto)])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "reference.r_elbow_flex.signal.csv.lowpass_hz" in err, err


def test_a_valid_lowpass_passes_validate(tmp_path, capsys) -> None:
    assert main(["validate", str(_csv_protocol(tmp_path, _TEN_HZ, lowpass_hz=2.0))]) == 0, capsys.readouterr().err


@pytest.mark.parametrize("case,content,fragment", CSVS, ids=[c[0] for c in CSVS])
def test_reference_csv_contents_are_checked_at_validate(tmp_path, capsys, case, content, fragment) -> None:
    proto = _csv_protocol(tmp_path, content)
    code = main(["validate", str(proto)])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "reference.r_elbow_flex.signal.csv" in err, err


def test_an_earlier_run_is_refused_unless_overwrite(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    args = ["run", str(PID), "--set", "simulation.duration=0.05", "--out", str(out), "--quiet"]
    assert main(args) == 0
    (out / "timeseries.csv").write_text("stale")  # an older run's file the new one does not write
    assert main(args) == 2
    assert "holds an earlier run" in capsys.readouterr().err
    assert main([*args, "--overwrite"]) == 0
    assert not (out / "timeseries.csv").exists()  # cleared: no stale file beside the new ones
    assert (out / "timeseries.parquet").exists()


def test_a_folder_path_that_is_a_file_is_refused_before_the_simulation(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    t0 = time.perf_counter()
    assert main(["run", str(PID), "--out", str(blocker / "run"), "--quiet"]) == 2
    assert "cannot write the run folder" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 30  # refused up front, not after the 10 s run


def test_a_huge_isometric_force_run_stops_with_a_named_state(tmp_path, capsys) -> None:
    """Issue 15 bar 2: MuJoCo zeroes a huge control and warns; that is divergence, named."""
    from fes_bench.errors import SimulationDiverged
    from fes_bench.protocol import spec
    from fes_bench.run.protocol_run import run_protocol
    from fes_bench.run.load import check_plugins

    p = spec.load_protocol(PID, ["simulation.duration=0.2"], plugins=check_plugins)
    import dataclasses
    from types import MappingProxyType

    # past validation (which refuses 1e12 N): the run-time check is the engine's own
    model = dataclasses.replace(p.model, muscles=MappingProxyType({"BRA": MappingProxyType({"max_isometric_force": 1e12})}))
    with pytest.raises(SimulationDiverged, match="mjWARN_BADCTRL.*muscle BRA"):
        run_protocol(dataclasses.replace(p, model=model))


def _study(tmp_path: Path, perturb: dict, sampling: dict) -> Path:
    import yaml

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"name": "s", "base": str(PID), "perturb": perturb, "sampling": sampling}))
    return path


@pytest.mark.parametrize("case,perturb,sampling,fragment", [
    ("a billion patients", {"muscles.BRA.max_isometric_force": {"relative": [-0.1, 0.1]}},
     {"method": "monte_carlo", "runs": 1_000_000_000}, "more than 100,000 sampled patients"),
    ("pennation perturbed beyond the model", {"muscles.BRA.pennation_angle_at_optimal": {"range": [0.0, 3.0]}},
     {"method": "monte_carlo", "runs": 10}, "outside the valid range [0, 1.4]"),
    ("a grid too large", {f"muscles.{m}.max_isometric_force": {"relative": [-0.1, 0.1], "levels": 20}
                          for m in ("BRA", "TRIlat", "TRImed", "BIClong", "BICshort")},
     {"method": "grid"}, "points, more than 100,000"),
], ids=["runs", "pennation", "grid"])
def test_bad_studies_are_refused_at_validate(tmp_path, capsys, case, perturb, sampling, fragment) -> None:
    t0 = time.perf_counter()
    assert main(["validate", str(_study(tmp_path, perturb, sampling))]) == 2
    assert fragment in capsys.readouterr().err
    assert time.perf_counter() - t0 < 30  # refused before building the design


def test_an_unwritable_study_folder_is_refused(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    path = _study(tmp_path, {"muscles.BRA.max_isometric_force": {"relative": [-0.1, 0.1]}},
                  {"method": "monte_carlo", "runs": 2})
    assert main(["study", str(path), "--out", str(blocker / "out"), "--executor", "serial", "--quiet"]) == 2
    assert "cannot write the study folder" in capsys.readouterr().err
