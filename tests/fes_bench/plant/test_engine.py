"""The engine's contract: determinism, excitation clipping recorded, divergence detected.

References: the engine docstring (integration scheme, divergence limits) and the output
contract of the engine issue (columns of ``timeseries.parquet``).
"""

import math

import numpy as np
import pytest

from fes_bench.run.load import protocol_from_tree
from fes_bench.plant.engine import DivergenceLimits, Engine, SimulationDiverged
from fes_bench.plant.build import build_engine
from fes_bench.run.protocol_run import run_protocol

MUSCLES = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")


def _tree(**overrides):
    tree = {
        "name": "t",
        "simulation": {"duration": 0.5, "timestep": 0.001},
        "model": {"locked_joints": ["r_shoulder_elev"],
                  "initial_posture": {"units": "deg", "angles": {"r_elbow_flex": 80}}},
        "controller": {"name": "open_loop", "params": {"excitations": {
            "BRA": {"sine": {"offset": 0.3, "amplitude": 0.9, "frequency_hz": 2.0}},
            "TRIlat": {"constant": {"value": 0.1}}}}},
    }
    for k, v in overrides.items():
        tree[k] = v
    return tree


def test_output_columns():
    df = run_protocol(protocol_from_tree(_tree())).timeseries
    for j in ("r_shoulder_elev", "r_elbow_flex"):
        assert f"q.{j}" in df and f"qdot.{j}" in df
    for m in MUSCLES:
        for s in ("excitation", "activation", "fiber_length", "tendon_force", "mtu_length"):
            assert f"{s}.{m}" in df
    assert df["time"].iloc[-1] == pytest.approx(0.5)
    assert len(df) == 501


def test_two_runs_are_identical():
    p = protocol_from_tree(_tree())
    a = run_protocol(p).timeseries
    b = run_protocol(p).timeseries
    assert a.equals(b)


def test_excitation_clipping_is_recorded():
    """BRA's requested 0.3 + 0.9 sin(...) leaves [0, 1]; the applied excitation is clipped."""
    df = run_protocol(protocol_from_tree(_tree())).timeseries
    req = df["excitation_requested.BRA"].to_numpy()
    app = df["excitation.BRA"].to_numpy()
    assert req.max() > 1.0 and req.min() < 0.0
    np.testing.assert_array_equal(app, np.clip(req, 0.0, 1.0))
    clipped = df["excitation_clipped.BRA"].to_numpy().astype(bool)
    np.testing.assert_array_equal(clipped, (req > 1.0) | (req < 0.0))
    assert not df["excitation_clipped.TRIlat"].any()


def test_divergence_stops_with_time_and_state():
    """A huge BRA force (scaled F0) against tight limits: the error names time and state."""
    tree = _tree(model={"locked_joints": ["r_shoulder_elev"], "muscles": {"BRA": {"max_isometric_force": 2e5}},
                        "initial_posture": {"units": "deg", "angles": {"r_elbow_flex": 80}}})
    p = protocol_from_tree(tree)
    engine, _ = build_engine(p, DivergenceLimits(max_joint_speed=50.0))
    engine.reset({"r_elbow_flex": math.radians(80)}, None, 0.05)
    u = np.zeros((501, 6))
    u[:, 5] = 1.0
    with pytest.raises(SimulationDiverged) as err:
        engine.run(u)
    msg = str(err.value)
    assert "qdot.r_elbow_flex" in msg and "t = " in msg and "rad/s" in msg
    assert 0 < err.value.time < 0.5


def test_nan_state_is_caught():
    p = protocol_from_tree(_tree())
    engine, _ = build_engine(p)
    engine.reset({"r_elbow_flex": 1.0}, None, 0.1)
    engine.fiber_length[2] = np.nan
    with pytest.raises(SimulationDiverged, match="TRImed"):
        engine.run(np.full((3, 6), 0.1))


def test_batch_engine_matches_single_runs():
    """Batch mode steps perturbed instances exactly as separate single runs would."""
    from arm_models.arm26 import compile_arm
    from fes_bench.plant.engine import BatchEngine
    from fes_bench.plant.build import arm_spec, muscle_model
    from muscles import Thelen2003Muscle

    p = protocol_from_tree(_tree())
    base = arm_spec(p.model, p.model.initial_posture.radians())
    specs = [base.with_overrides(muscles={"BRA": {"max_isometric_force": f}},
                                 bodies={"r_ulna_radius_hand": {"mass": mass}})
             for f, mass in ((700.0, 1.3), (987.26, 1.534315), (1200.0, 1.8))]
    arms = [compile_arm(s) for s in specs]
    batch = BatchEngine(arms, Thelen2003Muscle([list(muscle_model("thelen", s)) for s in specs]))
    u = np.zeros((301, 6))
    u[:, 5] = 0.4
    u[:, 1] = 0.1
    batch.reset({"r_elbow_flex": 1.2}, None, u[0])
    out = batch.run(u)
    for b, s in enumerate(specs):
        single = Engine(compile_arm(s), muscle_model("thelen", s))
        single.reset({"r_elbow_flex": 1.2}, None, u[0])
        np.testing.assert_array_equal(out[b], single.run(u))
    # the perturbations matter: the strongest BRA flexes the elbow most
    assert out[2, -1, 1] > out[1, -1, 1] > out[0, -1, 1]
