"""Broken ``stimulation:`` blocks are refused at validate, exit 2, the key named (issue 16 bar 6).

Reference: the ranges in ``fes_bench.protocol.stimulation`` (documented in
``docs/stimulation.md``). Each case changes the shipped ``tremor_postural_elbow_stim.yaml`` by
``--set``; every one must name its key path under ``stimulation`` and write nothing.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from fes_bench.cli import main
from fes_bench.protocol.spec import load_protocol

ROOT = Path(__file__).resolve().parents[3]
STIM = ROOT / "protocols" / "tremor_postural_elbow_stim.yaml"

CASES = [
    ("pulse width above the stimulator's limit", ["stimulation.pulse_width_us.max=2000"],
     "stimulation.pulse_width_us.max: must be in (0, 1000] us"),
    ("zero pulse width range", ["stimulation.pulse_width_us.max=0"], "stimulation.pulse_width_us.max"),
    ("threshold above the range", ["stimulation.pulse_width_us.threshold=600"],
     "stimulation.pulse_width_us.threshold: must be in [0, max = 500)"),
    ("negative resolution", ["stimulation.pulse_width_us.resolution=-1"], "stimulation.pulse_width_us.resolution"),
    ("zero frequency", ["stimulation.frequency_hz=0"], "stimulation.frequency_hz: must be in [1, 100] Hz"),
    ("negative frequency", ["stimulation.frequency_hz=-40"], "stimulation.frequency_hz"),
    ("frequency beyond FES", ["stimulation.frequency_hz=400"], "stimulation.frequency_hz: must be in [1, 100] Hz"),
    ("negative delay", ["stimulation.delay_ms=-5"], "stimulation.delay_ms: must be in [0, 200] ms"),
    ("unknown muscle on an electrode", ["stimulation.channels.biceps.muscles={BRAX: 1.0}"],
     "stimulation.channels.biceps.muscles.BRAX: unknown muscle"),
    ("weight above 1", ["stimulation.channels.biceps.muscles={BRA: 1.5}"],
     "stimulation.channels.biceps.muscles.BRA: weight must be in (0, 1]"),
    ("zero weight", ["stimulation.channels.triceps.muscles={TRIlat: 0}"], "weight must be in (0, 1], got 0"),
    ("negative weight", ["stimulation.channels.triceps.muscles={TRIlat: -0.3}"], "weight must be in (0, 1]"),
    ("no channel", ["stimulation.channels={}"], "stimulation.channels: at least one channel"),
    ("an electrode reaching nothing", ["stimulation.channels.biceps.muscles={}"],
     "stimulation.channels.biceps.muscles: an electrode must reach at least one muscle"),
    ("unknown stimulation model", ["stimulation.model=ding2099"],
     "stimulation.model: unknown stimulation model 'ding2099'; registered: ding2003, ding2007, hmed2018, veltink1992"),
    ("current for a width-modulated model", ["stimulation.current_ma={max: 50}"],
     "stimulation.current_ma: ding2007 is modulated by pulse_width; give pulse_width_us"),
    ("width for a current-modulated model", ["stimulation.model=hmed2018"],
     "stimulation.current_ma: required: hmed2018 is modulated by intensity"),
    ("inverse recruitment of a pulse-times model", ["stimulation.model=ding2003", "stimulation.pulse_width_us=null"],
     "stimulation.inverse_recruitment: ding2003 has no recruitment curve"),
    ("unknown model parameter", ["stimulation.params={tau_x: 1.0}"],
     "stimulation.params.tau_x: unknown parameter of ding2007"),
    ("model parameter out of range", ["stimulation.params={tau_fat: -1.0}"], "stimulation.params: Ding2007Params.tau_fat: must be > 0"),
    ("misspelt key", ["stimulation.frequncy_hz=40"], "stimulation.frequncy_hz: unknown key"),
    ("text for a number", ["stimulation.delay_ms=twenty"], "stimulation.delay_ms: expected a number, got 'twenty'"),
    ("fatigue not a flag", ["stimulation.fatigue=sometimes"], "stimulation.fatigue: expected true or false"),
    ("stimulating a torque-driven arm", ["model.actuation=torque", "controller.name=pid", "controller.mapping={}"],
     "stimulation: stimulates muscles: needs model.actuation: muscles"),
]


@pytest.mark.parametrize("case,sets,fragment", CASES, ids=[c[0] for c in CASES])
def test_broken_stimulation_blocks_are_refused(tmp_path, capsys, case, sets, fragment) -> None:
    out = tmp_path / "run"
    args = [a for s in sets for a in ("--set", s)]
    assert main(["validate", str(STIM), *args]) == 2
    err = capsys.readouterr().err
    assert fragment in err and str(STIM) in err, err
    assert "Traceback" not in err and len(err) < 3000
    assert main(["run", str(STIM), *args, "--out", str(out), "--quiet"]) == 2
    assert not out.exists()


def test_the_shipped_block_resolves_every_model_parameter() -> None:
    """Every parameter of the model is listed after loading, so that studies can perturb any."""
    from muscles.stimulation import Ding2007Params
    import dataclasses

    p = load_protocol(STIM)
    assert set(p.stimulation.params) == {f.name for f in dataclasses.fields(Ding2007Params)}
    assert p.stimulation.params["tau_fat"] == 127.0


def test_stimulation_parameters_are_perturbable_in_studies(tmp_path, capsys) -> None:
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump({
        "name": "s", "base": str(STIM), "overrides": {"simulation": {"duration": 0.3}},
        "perturb": {"stimulation.params.tau_fat": {"relative": [-0.2, 0.2]},
                    "stimulation.channels.biceps.muscles.BRA": {"range": [0.1, 0.5]},
                    "stimulation.delay_ms": {"range": [10.0, 30.0]},
                    "stimulation.pulse_width_us.threshold": {"range": [0.0, 100.0]}},
        "sampling": {"method": "monte_carlo", "runs": 2, "seed": 1}}))
    assert main(["validate", str(study)]) == 0, capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({
        "name": "s", "base": str(STIM), "perturb": {"stimulation.channels.nope.muscles.BRA": {"range": [0.1, 0.5]}},
        "sampling": {"method": "monte_carlo", "runs": 2}}))
    assert main(["validate", str(bad)]) == 2
    assert "unknown key 'nope' under stimulation.channels; allowed: biceps, triceps" in capsys.readouterr().err
    weights = tmp_path / "w.yaml"
    weights.write_text(yaml.safe_dump({
        "name": "s", "base": str(STIM), "perturb": {"stimulation.channels.biceps.muscles.BRA": {"range": [0.5, 1.5]}},
        "sampling": {"method": "monte_carlo", "runs": 2}}))
    assert main(["validate", str(weights)]) == 2
    assert "weight must be in (0, 1]" in capsys.readouterr().err
