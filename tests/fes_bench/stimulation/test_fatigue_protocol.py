"""``predictor_elbow_fatigue``: the adaptive predictor keeps tracking while the stimulated muscle
fatigues (issue 16, bar 4; the full 300 s figures are in docs/stimulation.md).

A 60 s run keeps the suite's time in bounds: it checks the mechanism (capacity falling, the
tracking error not growing with it) with the bar's limits; the 300 s run measured BRA's capacity
at 0.53 and the predictor's RMS at 0.24 deg (5-35 s) and 0.22 deg (last 30 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

PROTOCOL = Path(__file__).resolve().parents[3] / "protocols" / "predictor_elbow_fatigue.yaml"


def test_the_predictor_tracks_while_the_brachialis_fatigues() -> None:
    p = load_protocol(PROTOCOL, ["simulation.duration=60"])
    r = run_protocol(p, twin=False)
    df = r.timeseries
    t = df["time"].to_numpy()
    e = np.degrees(df["q.r_elbow_flex"].to_numpy() - df["reference.r_elbow_flex"].to_numpy())

    def rms(a: float, b: float) -> float:
        sel = (t >= a) & (t < b)
        return float(np.sqrt(np.mean(e[sel] ** 2)))

    early, late = rms(5.0, 30.0), rms(35.0, 60.1)
    cap = df["fatigue.BRA"].to_numpy()
    # capacity falls measurably in 60 s (it recovers a little whenever the force is low: dA/dt
    # has a -(A - A_rest)/tau_fat term, so it is not monotone within a cycle)
    assert cap[-1] < cap[int(30 / 0.001)] < 1.0 and cap[-1] < 0.9
    # the bar's limits: <= 1.0 deg, and the late error within 1.5x the early one
    assert late <= 1.0 and early <= 1.0, (early, late)
    assert late <= 1.5 * early, (early, late)
    m = r.metrics["stimulation"]
    assert m["muscles"]["BRA"]["min_capacity"] == cap.min()
    assert 0 < m["channels"]["brachialis"]["mean_pulse_width_us"] <= 500.0
