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

from fes_bench.analysis.compare import to_fes_bench_names
from fes_bench.run.load import load_protocol, protocol_from_tree
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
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


# OpenSim's BIClong path is 1.7 mm longer below shoulder 31.3 deg than above it (its BIClonghh wrap
# solution jumps there: tests/data/opensim_extra/README.md); our continuous path follows OpenSim's
# moment arm and its straight path above 37.5 deg, so at the locked shoulder (0 deg) it is 1.31 mm
# shorter than OpenSim's (docs/arm26_geometry.md). The fast 2 Hz elbow case is the one sensitive
# enough to show it: 1.24 / 1.11 deg elbow RMS (Thelen / Millard) against the 1.0 deg bar. With
# BIClong's length put on OpenSim's branch it meets the bar (test_elbow_fast_on_opensims_biclong_branch):
# the dynamics are right, the difference is OpenSim's wrap discontinuity, which we do not copy.
GEOMETRY_LIMITED = {"elbow_fast"}


def _extra_cases():
    spec = json.loads((EXTRA / "cases.json").read_text())
    for name, case in spec["cases"].items():
        for model in ("thelen", "millard"):
            marks = [pytest.mark.xfail(strict=True, reason="OpenSim's BIClong wrap branch; see GEOMETRY_LIMITED")] \
                if name in GEOMETRY_LIMITED else []
            yield pytest.param(name, model, case, id=f"{name}-{model}", marks=marks)


def _case_tree(name, model, case, muscles=None):
    excitations = {
        m: {"sine": {"offset": e["offset"], "amplitude": e["amplitude"],
                     "frequency_hz": e["frequency_hz"] or 1.0, "phase": e["phase_rad"]}}
        for m, e in case["excitations"].items()
    }
    return {
        "name": f"{name}_{model}",
        "simulation": {"duration": case["duration_s"], "timestep": 0.001},
        "model": {"muscle_model": model, "locked_joints": case["locked_joints"],
                  "initial_posture": {"units": "rad", "angles": case["initial_angles_rad"]},
                  "initial_activation": dict(case["initial_activation"]), "muscles": muscles or {}},
        "controller": {"name": "open_loop", "params": {"excitations": excitations}},
    }


@pytest.mark.parametrize("name,model,case", list(_extra_cases()))
def test_further_opensim_cases(name, model, case):
    result = run_protocol(protocol_from_tree(_case_tree(name, model, case)))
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


@pytest.mark.parametrize("model", ["thelen", "millard"])
def test_elbow_fast_on_opensims_biclong_branch(model):
    """The geometry-limited case meets every bar once BIClong's MTU length is OpenSim's.

    The offset between OpenSim's BIClong length and ours at the case's shoulder angle is measured
    from the dense OpenSim geometry (constant over the elbow range: it is OpenSim's wrap branch, not
    a moment-arm difference) and moved into BIClong's tendon slack length.
    """
    from arm_models.arm26 import default_spec, mtu_geometry

    case = json.loads((EXTRA / "cases.json").read_text())["cases"]["elbow_fast"]
    shoulder = case["initial_angles_rad"]["r_shoulder_elev"]
    dense = pd.read_csv(EXTRA / "arm26_geometry_dense_opensim.csv")
    rows = dense[np.isclose(dense.shoulder_rad, shoulder) & (dense.muscle == "BIClong")].sort_values("elbow_rad")
    ours, _ = mtu_geometry(default_spec(), rows[["shoulder_rad", "elbow_rad"]].to_numpy())
    offset = ours[:, MUSCLES.index("BIClong")] - rows.mtu_length_m.to_numpy()
    assert np.ptp(offset) < 1e-5 and 1e-3 < -offset.mean() < 2e-3  # a constant ~1.3 mm branch offset
    slack = default_spec().muscle_properties["BIClong"]["tendon_slack_length"] + float(offset.mean())
    tree = _case_tree("elbow_fast", model, case, muscles={"BIClong": {"tendon_slack_length": slack}})
    result = run_protocol(protocol_from_tree(tree))
    figures = check_against(result.timeseries, pd.read_csv(EXTRA / case["files"][model]), ["r_elbow_flex"])
    print("elbow_fast on OpenSim's BIClong branch", model, {k: round(v, 4) for k, v in figures.items()})
    assert_bars(figures)
