"""No path writes uninitialised rows (issue 15, bar 2).

With ``FES_BENCH_DEBUG=1`` every recording buffer starts as NaN (``plant.engine.record_buffer``),
so a row the simulation never wrote shows up as NaN in the time series instead of passing for
data. Each shipped protocol kind runs for a duration that is not a whole number of controller
periods (the last, partial period is where a row is most easily left unwritten).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fes_bench.plant.engine import DEBUG_ENV, record_buffer
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3] / "protocols"


def test_debug_buffers_are_poisoned(monkeypatch) -> None:
    monkeypatch.setenv(DEBUG_ENV, "1")
    assert np.isnan(record_buffer((3, 2))).all()
    monkeypatch.setenv(DEBUG_ENV, "0")
    assert record_buffer((3, 2)).shape == (3, 2)


CASES = [
    ("pid_elbow_sine.yaml", None),
    ("predictor_elbow_sine.yaml", None),
    ("predictor_arm26_mimo.yaml", None),
    ("tremor_postural_elbow.yaml", None),  # with its no-FES twin
    ("tremor_kinetic_elbow.yaml", "pid"),
    ("asmc_two_link_torque.yaml", None),
    ("validation/opensim_elbow_slow_millard.yaml", None),
]


@pytest.mark.parametrize("name,variant", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("duration", [0.0017, 0.1234])
def test_every_recorded_row_is_written(monkeypatch, name, variant, duration) -> None:
    monkeypatch.setenv(DEBUG_ENV, "1")
    p = load_protocol(ROOT / name, [f"simulation.duration={duration}"], variant)
    result = run_protocol(p)
    for label, r in {"run": result, **result.companions}.items():
        values = r.timeseries.to_numpy(dtype=float)
        rows = np.flatnonzero(~np.isfinite(values).all(axis=1))
        assert rows.size == 0, f"{name} {label}: rows {rows[:5]} hold unwritten (NaN) values"
        steps = int(round(duration / p.simulation.timestep))
        assert len(r.timeseries) in (steps + 1, steps // p.outputs.decimation + 1)
