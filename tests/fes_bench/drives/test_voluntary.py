"""``fes_bench.drives.voluntary``: the patient's own drive.

Reference: static optimisation (``hold_excitations``: minimum sum of squared activations whose
muscle moments balance gravity at the posture) checked against the plant itself: the arm,
driven by the holding excitations alone (no FES), stays where it was put; and the ``level`` and
``feedforward`` modes add exactly what they say.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fes_bench
from fes_bench.drives.voluntary import hold_excitations
from fes_bench.plant.build import build_engine
from fes_bench.run.load import protocol_from_tree


def tree(voluntary, elbow_deg: float = 80.0, duration: float = 1.0) -> dict:
    return {
        "name": "voluntary_test",
        "simulation": {"duration": duration, "timestep": 0.001},
        "model": {"locked_joints": ["r_shoulder_elev"],
                  "initial_posture": {"units": "deg", "angles": {"r_elbow_flex": elbow_deg}}},
        "controller": {"name": "none", "joints": ["r_elbow_flex"]},
        "voluntary": voluntary,
    }


@pytest.mark.parametrize("elbow_deg", [40.0, 90.0])
def test_holding_excitations_hold_the_posture(elbow_deg) -> None:
    result = fes_bench.run_protocol(protocol_from_tree(tree({"mode": "hold_posture"}, elbow_deg), source="<test>"))
    q = np.degrees(result.timeseries["q.r_elbow_flex"].to_numpy())
    # Static: the pattern balances gravity at the posture; the arm starts at rest with the
    # fibers at equilibrium, and the tendons' settling moves it a little. Measured: largest
    # excursion 1.0 deg (40) / 1.8 deg (90), over the last 0.5 s 0.03 / 0.74 deg off.
    assert np.max(np.abs(q - elbow_deg)) < 2.5
    assert abs(np.mean(q[len(q) // 2:]) - elbow_deg) < 1.0


def test_holding_excitations_are_minimal_and_in_range() -> None:
    p = protocol_from_tree(tree({"mode": "hold_posture"}), source="<test>")
    engine, _ = build_engine(p)
    u = hold_excitations(engine, np.array([math.radians(80.0)]))
    assert u.shape == (len(engine.muscle_names),) and np.all((u >= 0) & (u <= 1))
    flexors = [engine.muscle_names.index(m) for m in ("BRA", "BIClong", "BICshort")]
    extensors = [engine.muscle_names.index(m) for m in ("TRIlat", "TRImed", "TRIlong")]
    # gravity pulls the forearm into extension: the minimum-effort pattern lifts with the
    # flexors and leaves the extensors at Thelen's minimum activation (0.01)
    assert np.all(u[flexors] > 0.04)
    np.testing.assert_allclose(u[extensors], 0.01, rtol=0, atol=1e-6)


def test_level_and_feedforward_add_what_they_say() -> None:
    muscles = ["BRA", "TRIlat"]
    vol = {"mode": "co_contraction", "level": 0.07, "muscles": muscles}
    df = fes_bench.run_protocol(protocol_from_tree(tree(vol, duration=0.1), source="<test>")).timeseries
    for m in ("BRA", "TRIlat", "BICshort"):
        expected = 0.07 if m in muscles else 0.0
        np.testing.assert_array_equal(df[f"excitation_voluntary.{m}"].to_numpy()[:-1], expected)
    ff = {"mode": "feedforward", "pattern": {"BRA": {"constant": {"value": 0.2}}}, "level": 0.05, "muscles": ["BRA"]}
    df = fes_bench.run_protocol(protocol_from_tree(tree(ff, duration=0.1), source="<test>")).timeseries
    np.testing.assert_allclose(df["excitation_voluntary.BRA"].to_numpy()[:-1], 0.25, rtol=0, atol=1e-15)
