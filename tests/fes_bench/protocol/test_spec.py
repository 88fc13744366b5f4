"""Protocol validation: broken files are rejected by the CLI with exit code 2 and the key path.

Reference: the protocol-system issue, bar 2 (at least 20 broken protocol files; each message
must name the offending key; no traceback).
"""

from pathlib import Path

import pytest
import yaml

from fes_bench.cli import main
from fes_bench.run.load import load_protocol

GOOD = {
    "name": "pid_elbow",
    "simulation": {"duration": 1.0, "timestep": 0.001, "seed": 1},
    "model": {"muscle_model": "thelen", "locked_joints": ["r_shoulder_elev"],
              "initial_posture": {"units": "deg", "angles": {"r_elbow_flex": 90}}},
    "reference": {"r_elbow_flex": {"units": "deg", "signal": {"sine": {"amplitude": 25, "angular_frequency": 1.0,
                                                                        "offset": 90}}}},
    "controller": {"name": "pid", "rate_hz": 500, "params": {"kp": 2.0},
                   "mapping": {"r_elbow_flex": {"agonists": ["BRA"], "antagonists": ["TRIlat", "TRImed"]}}},
    "sensors": {"noise_std": 0.1, "units": "deg"},
}


def _set(tree, path, value):
    tree = yaml.safe_load(yaml.safe_dump(tree))
    node = tree
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return tree


_DELETE = object()

# (id, key path to change, new value, fragment the message must contain)
BROKEN = [
    ("unknown top-level key", "colour", "blue", "colour: unknown key"),
    ("unknown nested key", "simulation.durations", 1.0, "simulation.durations: unknown key"),
    ("misspelt controller", "controller.name", "pdi", "controller.name: unknown controller 'pdi'"),
    ("duration wrong type", "simulation.duration", "long", "simulation.duration: expected a number"),
    ("negative duration", "simulation.duration", -1.0, "simulation.duration: must be > 0"),
    ("missing duration", "simulation.duration", _DELETE, "simulation.duration: required key missing"),
    ("rate not multiple", "controller.rate_hz", 300.0, "controller.rate_hz: period"),
    ("mapping unknown muscle", "controller.mapping.r_elbow_flex.agonists", ["BRAX"], "controller.mapping.r_elbow_flex.agonists[0]"),
    ("unknown muscle model", "model.muscle_model", "hill", "model.muscle_model: unknown muscle model 'hill'"),
    ("unknown locked joint", "model.locked_joints", ["r_wrist"], "model.locked_joints[0]: unknown joint 'r_wrist'"),
    ("reference on locked joint", "reference.r_shoulder_elev",
     {"units": "deg", "signal": {"constant": {"value": 1}}}, "reference.r_shoulder_elev: joint is locked"),
    ("units missing", "reference.r_elbow_flex.units", _DELETE, "reference.r_elbow_flex.units: required key missing"),
    ("bad units", "reference.r_elbow_flex.units", "grad", "reference.r_elbow_flex.units: expected one of 'deg', 'rad'"),
    ("unknown signal", "reference.r_elbow_flex.signal", {"sawtooth": {"amplitude": 1}}, "unknown signal 'sawtooth'"),
    ("signal two keys", "reference.r_elbow_flex.signal", {"sine": {}, "constant": {}}, "exactly one key"),
    ("sine both frequencies", "reference.r_elbow_flex.signal.sine.frequency_hz", 1.0,
     "reference.r_elbow_flex.signal.sine: give exactly one of frequency_hz"),
    ("missing csv", "reference.r_elbow_flex.signal", {"csv": {"path": "nowhere.csv", "column": "x"}},
     "reference.r_elbow_flex.signal.csv.path: file not found"),
    ("controller param unknown", "controller.params.k_c", 150, "controller.params.k_c: unknown key"),
    ("controller param type", "controller.params.kp", "high", "controller.params.kp: expected a number"),
    ("muscle override unknown property", "model.muscles", {"BRA": {"strength": 2}}, "model.muscles.BRA.strength: unknown property"),
    ("muscle override unknown muscle", "model.muscles", {"DELT": {"max_isometric_force": 2}}, "model.muscles.DELT: unknown muscle"),
    ("body override negative", "model.bodies", {"r_ulna_radius_hand": {"mass": -1}}, "model.bodies.r_ulna_radius_hand.mass: must be in (0, 500] kg, got -1"),
    ("unknown body", "model.bodies", {"r_hand": {"mass": 1}}, "model.bodies.r_hand: unknown body"),
    ("activation out of range", "model.initial_activation", 1.5, "model.initial_activation: must be in [0, 1]"),
    ("sensor delay fraction of step", "sensors.delay", 0.0005, "sensors.delay: must be a whole number"),
    ("negative noise", "sensors.noise_std", -0.1, "sensors.noise_std: must be >= 0"),
    ("bool where number", "simulation.seed", True, "simulation.seed: expected an integer"),
    ("output format", "outputs", {"formats": ["xlsx"]}, "outputs.formats[0]: expected one of 'parquet', 'csv'"),
    ("joint mapping missing", "controller.mapping", {}, "controller.mapping.r_elbow_flex: required"),
]


def _write(tmp_path: Path, tree) -> Path:
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(tree) if not isinstance(tree, str) else tree)
    return p


def test_good_protocol_validates(tmp_path, capsys):
    assert main(["validate", str(_write(tmp_path, GOOD))]) == 0
    assert "ok" in capsys.readouterr().out


@pytest.mark.parametrize("case,path,value,fragment", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_protocol_is_rejected(tmp_path, capsys, case, path, value, fragment):
    f = _write(tmp_path, _set(GOOD, path, value))
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert str(f) in err, err
    assert fragment in err, err
    assert "Traceback" not in err


def test_malformed_yaml(tmp_path, capsys):
    f = _write(tmp_path, "name: x\nsimulation: {duration: 1\n")
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert "malformed YAML at line" in err and str(f) in err


def test_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read file" in capsys.readouterr().err


def test_run_rejects_bad_set_with_exit_2(tmp_path, capsys):
    f = _write(tmp_path, GOOD)
    assert main(["run", str(f), "--set", "controller.params.kp=abc", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "controller.params.kp: expected a number" in err
    assert not (tmp_path / "r").exists()


def test_set_overrides_are_validated_and_applied(tmp_path):
    f = _write(tmp_path, GOOD)
    p = load_protocol(f, ["simulation.duration=2.5", "controller.params.kd=0.1", "model.muscle_model=millard"])
    assert p.simulation.duration == 2.5
    assert p.controller.params["kd"] == 0.1
    assert p.model.muscle_model == "millard"
