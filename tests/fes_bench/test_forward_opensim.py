"""Forward simulations against OpenSim 4.6 (engine issue, bar 3).

References: ``tests/data/forward_elbow_slow_{thelen,millard}_opensim.csv`` (the shipped
validation cases, reproduced by ``protocols/validation/*.yaml``) and the further cases in
``tests/data/opensim_extra/`` (other postures, faster and tremor-like excitations, the shoulder
free; both muscle models), made the same way with OpenSim's Manager (Runge-Kutta-Merson,
accuracy 1e-6) by ``tools/opensim_reference/forward.py``; see the READMEs there. Each extra case
is compared while OpenSim's own solution is valid (elbow within its range, no crossing of
OpenSim's wrap jumps; ``cases.json`` records when that ends).

Bars: joint angle RMS error <= 1.0 deg and max <= 3 deg; every muscle's activation RMS error
<= 0.005; tendon force RMS error <= 2% of its max isometric force.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fes_bench.compare import to_fes_bench_names
from fes_bench.config import load_protocol, protocol_from_tree
from fes_bench.runner import run_protocol

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
EXTRA = DATA / "opensim_extra"
MUSCLES = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")
F0 = {"TRIlong": 798.52, "TRIlat": 624.3, "TRImed": 624.3, "BIClong": 624.3, "BICshort": 435.56, "BRA": 987.26}


def check_against(df: pd.DataFrame, ref: pd.DataFrame, joints, until: float | None = None) -> dict[str, float]:
    ref = to_fes_bench_names(ref)
    t = df["time"].to_numpy()
    assert np.allclose(ref["time"].to_numpy()[: len(t)], t, atol=1e-9), "reference and run sampled differently"
    ref = ref.iloc[: len(t)]
    if until is not None:
        keep = t <= until
        df, ref = df[keep], ref[keep]
    figures = {}
    for j in joints:
        e = np.degrees(df[f"q.{j}"].to_numpy() - ref[f"q.{j}"].to_numpy())
        figures[f"{j}.rms_deg"] = float(np.sqrt(np.mean(e**2)))
        figures[f"{j}.max_deg"] = float(np.max(np.abs(e)))
    for m in MUSCLES:
        da = df[f"activation.{m}"].to_numpy() - ref[f"activation.{m}"].to_numpy()
        df_ = df[f"tendon_force.{m}"].to_numpy() - ref[f"tendon_force.{m}"].to_numpy()
        figures[f"{m}.activation_rms"] = float(np.sqrt(np.mean(da**2)))
        figures[f"{m}.force_rms_pct"] = float(100 * np.sqrt(np.mean(df_**2)) / F0[m])
    return figures


def assert_bars(figures: dict[str, float]) -> None:
    for key, value in figures.items():
        if key.endswith(".rms_deg"):
            assert value <= 1.0, (key, value)
        elif key.endswith(".max_deg"):
            assert value <= 3.0, (key, value)
        elif key.endswith(".activation_rms"):
            assert value <= 0.005, (key, value)
        elif key.endswith(".force_rms_pct"):
            assert value <= 2.0, (key, value)


@pytest.mark.parametrize("model", ["thelen", "millard"])
def test_shipped_validation_protocol(model):
    proto = load_protocol(ROOT / "protocols" / "validation" / f"opensim_elbow_slow_{model}.yaml")
    result = run_protocol(proto)
    ref = pd.read_csv(DATA / f"forward_elbow_slow_{model}_opensim.csv")
    figures = check_against(result.timeseries, ref, ["r_elbow_flex"])
    print(model, {k: round(v, 4) for k, v in figures.items()})
    assert_bars(figures)


def _extra_cases():
    spec = json.loads((EXTRA / "cases.json").read_text())
    for name, case in spec["cases"].items():
        for model in ("thelen", "millard"):
            yield pytest.param(name, model, case, id=f"{name}-{model}")


@pytest.mark.parametrize("name,model,case", list(_extra_cases()))
def test_further_opensim_cases(name, model, case):
    excitations = {
        m: {"sine": {"offset": e["offset"], "amplitude": e["amplitude"],
                     "frequency_hz": e["frequency_hz"] or 1.0, "phase": e["phase_rad"]}}
        for m, e in case["excitations"].items()
    }
    tree = {
        "name": f"{name}_{model}",
        "simulation": {"duration": case["duration_s"], "timestep": 0.001},
        "model": {"muscle_model": model, "locked_joints": case["locked_joints"],
                  "initial_posture": {"units": "rad", "angles": case["initial_angles_rad"]},
                  "initial_activation": dict(case["initial_activation"])},
        "controller": {"name": "open_loop", "params": {"excitations": excitations}},
    }
    result = run_protocol(protocol_from_tree(tree))
    ref = pd.read_csv(EXTRA / case["files"][model])
    joints = [j for j in ("r_shoulder_elev", "r_elbow_flex") if j not in case["locked_joints"]]
    # OpenSim's ground truth holds while the elbow stays in its 0..130 deg range and the shoulder
    # does not cross one of OpenSim's own TRIlong/BIClong wrap jumps (cases.json "validity").
    validity = case["validity"][model]
    ends = [validity["elbow_leaves_0_130_deg_at_s"]] + [c["times_s"][0] for c in validity["shoulder_path_jump_crossings"]]
    ends = [e for e in ends if e is not None]
    until = min(ends) if ends else None
    figures = check_against(result.timeseries, ref, joints, until)
    print(name, model, {k: round(v, 4) for k, v in figures.items()})
    assert_bars(figures)
