"""The chapter-2 ASMC chain on the runner's compiled path (issue 17): the compiled loop
(``controller_periods`` with ``asmc_chain_kernel``, the full-state observation packed by
``full_observation``, the nominal geometry through MuJoCo's C functions) and the Python loop
(``compute`` every period, the geometry from ``MomentArms.at``) give identical results bit for
bit, on every shipped ASMC-chain protocol: both joints and the elbow alone (shoulder locked),
Thelen and Millard plants, the measured fiber state and the one from the tendon forces, the
reaching term and the equivalent-control estimate.

A run takes the compiled path when the loop registered for ``asmc_chain_kernel`` is called; it
is forced onto the Python path by ``AsmcController.compiled_step`` returning ``None``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fes_bench.controllers.asmc import AsmcController, asmc_chain_kernel
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
PROTOCOLS = ROOT / "protocols"
DURATION = 0.5  # s: 500 periods at 1 kHz, past the first adaptation and GRG warm starts


def _run(counted_run, name: str, compiled: bool):
    """(result, loop calls, compute calls) of a short run (no twin) on the compiled or the Python path."""
    protocol = load_protocol(PROTOCOLS / name, [f"simulation.duration={DURATION}"])
    return counted_run(AsmcController, asmc_chain_kernel, lambda: run_protocol(protocol, twin=False), compiled)


@pytest.mark.parametrize("name", ["asmc_arm26_tracking.yaml", "asmc_arm26_tracking_tight.yaml",
                                  "asmc_arm26_millard.yaml", "predictor_vs_asmc_elbow.yaml"])
def test_compiled_loop_is_the_python_loop_bit_for_bit(name: str, counted_run) -> None:
    fast, loops, computes = _run(counted_run, name, compiled=True)
    assert loops >= 1 and computes == 1  # the first period in Python, every later one compiled
    slow, loops_py, computes_py = _run(counted_run, name, compiled=False)
    assert loops_py == 0 and computes_py == round(DURATION * 1000)  # 1 kHz: compute every period
    assert fast.info["controller_observes"] == slow.info["controller_observes"] == "full_state"
    a, b = fast.timeseries, slow.timeseries
    assert list(a.columns) == list(b.columns)
    prefix = "controller.asmc."
    for key in ("fallback", "grg.iterations", "grg.status", "s.r_elbow_flex", "tau.r_elbow_flex",
                "k_hat.r_elbow_flex", "d_hat.r_elbow_flex", "force_d.BRA", "activation_d.BRA", "fiber_length_d.BRA"):
        assert prefix + key in a, key
    for c in a.columns:
        assert np.array_equal(a[c].to_numpy(), b[c].to_numpy(), equal_nan=True), c
    assert json.dumps(fast.metrics, sort_keys=True) == json.dumps(slow.metrics, sort_keys=True)
    # the chain ran: the adaptive gain grew, the GRG solved every sample, the muscles were driven
    t = a["time"].to_numpy()
    assert a[prefix + "k_hat.r_elbow_flex"].to_numpy()[-1] > a[prefix + "k_hat.r_elbow_flex"].to_numpy()[1]
    counts = fast.metrics["controller.asmc"]["grg_status_counts"]
    assert sum(counts.values()) == round(DURATION * 1000)
    assert a["excitation.BRA"].to_numpy()[t > 0.1].max() > 0.0
