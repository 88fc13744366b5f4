"""The chapter-2 ASMC controllers on the runner's compiled path (issue 17): the compiled loop
(``asmc_periods`` / ``asmc_torque_periods`` with ``asmc_chain_kernel`` or ``asmc_torque_kernel``, the full-state
observation packed by ``full_observation``, the chain's nominal geometry through MuJoCo's C
functions) and the Python loop (``compute`` every period, the geometry from ``MomentArms.at``)
give identical results bit for bit, on every shipped ASMC protocol: the chain on both joints and
on the elbow alone (shoulder locked), Thelen and Millard plants, the measured fiber state and the
one from the tendon forces, the reaching term and the equivalent-control estimate; the torque
controller on its torque-driven arm (the command as the motors' torque).

A run takes the compiled path when the loop registered for the controller's kernel is called; it
is forced onto the Python path by the controller's ``compiled_step`` returning ``None``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fes_bench.controllers.asmc import AsmcController, AsmcTorqueController, asmc_chain_kernel, asmc_torque_kernel
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
PROTOCOLS = ROOT / "protocols"
DURATION = 0.5  # s: 500 periods at 1 kHz, past the first adaptation and GRG warm starts


def _run(counted_run, name: str, compiled: bool, cls: type = AsmcController, kernel=asmc_chain_kernel):
    """(result, loop calls, compute calls) of a short run (no twin) on the compiled or the Python path."""
    protocol = load_protocol(PROTOCOLS / name, [f"simulation.duration={DURATION}"])
    return counted_run(cls, kernel, lambda: run_protocol(protocol, twin=False), compiled)


def _assert_identical(fast, slow) -> None:
    """Every time-series column and every metric equal, exactly (NaN where NaN)."""
    assert fast.info["controller_observes"] == slow.info["controller_observes"] == "full_state"
    a, b = fast.timeseries, slow.timeseries
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        assert np.array_equal(a[c].to_numpy(), b[c].to_numpy(), equal_nan=True), c
    assert json.dumps(fast.metrics, sort_keys=True) == json.dumps(slow.metrics, sort_keys=True)


@pytest.mark.parametrize("name", ["asmc_arm26_tracking.yaml", "asmc_arm26_tracking_tight.yaml",
                                  "asmc_arm26_millard.yaml", "predictor_vs_asmc_elbow.yaml"])
def test_compiled_loop_is_the_python_loop_bit_for_bit(name: str, counted_run) -> None:
    fast, loops, computes = _run(counted_run, name, compiled=True)
    assert loops >= 1 and computes == 1  # the first period in Python, every later one compiled
    slow, loops_py, computes_py = _run(counted_run, name, compiled=False)
    assert loops_py == 0 and computes_py == round(DURATION * 1000)  # 1 kHz: compute every period
    _assert_identical(fast, slow)
    a = fast.timeseries
    prefix = "controller.asmc."
    for key in ("fallback", "grg.iterations", "grg.status", "s.r_elbow_flex", "tau.r_elbow_flex",
                "k_hat.r_elbow_flex", "d_hat.r_elbow_flex", "force_d.BRA", "activation_d.BRA", "fiber_length_d.BRA"):
        assert prefix + key in a, key
    # the chain ran: the adaptive gain grew, the GRG solved every sample, the muscles were driven
    t = a["time"].to_numpy()
    assert a[prefix + "k_hat.r_elbow_flex"].to_numpy()[-1] > a[prefix + "k_hat.r_elbow_flex"].to_numpy()[1]
    counts = fast.metrics["controller.asmc"]["grg_status_counts"]
    assert sum(counts.values()) == round(DURATION * 1000)
    assert a["excitation.BRA"].to_numpy()[t > 0.1].max() > 0.0


def test_torque_controller_compiled_loop_is_the_python_loop_bit_for_bit(counted_run) -> None:
    args = ("asmc_two_link_torque.yaml", AsmcTorqueController, asmc_torque_kernel)
    fast, loops, computes = _run(counted_run, args[0], True, *args[1:])
    assert loops >= 1 and computes == 1
    slow, loops_py, computes_py = _run(counted_run, args[0], False, *args[1:])
    assert loops_py == 0 and computes_py == round(DURATION * 1000)
    _assert_identical(fast, slow)
    a = fast.timeseries
    # the command drove the motors: the recorded joint torque is the ASMC's moment
    for j in ("r_shoulder_elev", "r_elbow_flex"):
        tau = a[f"controller.asmc_torque.tau.{j}"].to_numpy()
        np.testing.assert_array_equal(a[f"torque.{j}"].to_numpy()[1:], a[f"command.{j}"].to_numpy()[1:])
        assert np.abs(tau[1:]).max() > 0.1  # N m
