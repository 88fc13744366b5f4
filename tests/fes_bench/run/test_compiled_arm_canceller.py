"""The whole-arm canceller on the runner's compiled path (issue 17): the compiled loop
(``arm_canceller_periods`` with ``arm_canceller_kernel``) and the Python loop (``compute`` every
period, which runs the same kernel) give identical results bit for bit, on both whole-arm
tremor protocols (a noisy sensor, the voluntary drive with its delayed posture loop; the kinetic
one's moving reference exercises the reference's rate and the posture grid's interpolation) and
the stimulated one (electrode commands straight to the stimulator, the cancelling line).

A run takes the compiled path when the loop registered for ``arm_canceller_kernel`` is called; it
is forced onto the Python path by ``ArmCanceller.compiled_step`` returning ``None``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fes_bench.controllers.arm_canceller import ArmCanceller, arm_canceller_kernel
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
PROTOCOLS = ROOT / "protocols"
JOINTS = ("r_shoulder_elev", "r_elbow_flex")


def _run(counted_run, name: str, compiled: bool):
    """(result, loop calls, compute calls) of a 2 s run (no twin) on the compiled or the Python path."""
    protocol = load_protocol(PROTOCOLS / name, ["simulation.duration=2.0"])
    return counted_run(ArmCanceller, arm_canceller_kernel, lambda: run_protocol(protocol, twin=False), compiled)


@pytest.mark.parametrize("name", ["tremor_postural_arm26.yaml", "tremor_kinetic_arm26.yaml",
                                  "tremor_postural_arm26_stim.yaml"])
def test_compiled_loop_is_the_python_loop_bit_for_bit(name: str, counted_run) -> None:
    fast, loops, computes = _run(counted_run, name, compiled=True)
    assert loops >= 1 and computes == 1  # the first period in Python, every later one compiled
    slow, loops_py, computes_py = _run(counted_run, name, compiled=False)
    assert loops_py == 0 and computes_py == 2000  # 1 kHz over 2 s: compute every period
    a, b = fast.timeseries, slow.timeseries
    assert list(a.columns) == list(b.columns)
    prefix = "controller.arm_canceller."
    for key in ("frequency_hz", "distribution_residual"):
        assert prefix + key in a, key
    for field in ("torque", "torque_posture", "torque_cancel", "residual", "cancel_amplitude"):
        for j in JOINTS:
            assert f"{prefix}{field}.{j}" in a, (field, j)
    for c in a.columns:
        assert np.array_equal(a[c].to_numpy(), b[c].to_numpy(), equal_nan=True), c
    assert json.dumps(fast.metrics, sort_keys=True) == json.dumps(slow.metrics, sort_keys=True)
    # the canceller ran (after its 1 s start): cancelling torque and excitations on the muscles
    t = a["time"].to_numpy()
    assert np.abs(a[prefix + "torque_cancel.r_elbow_flex"].to_numpy()[t > 1.2]).max() > 0.0
    assert np.all(np.isfinite(a[prefix + "frequency_hz"].to_numpy()[1:]))
