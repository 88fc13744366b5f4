"""The tremor protocols on the runner's compiled path (issue 17): a noisy, quantised or delayed
sensor (``measure_kernel``) and the voluntary drive with its delayed posture loop
(``voluntary_kernel``) run in the controllers' compiled loops, identical bit for bit to the
Python loop (``Simulation.period`` every period).

A run takes the compiled path when the loop registered for its controller's kernel is called;
it is forced onto the Python path by the controller's ``compiled_step`` returning ``None``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fes_bench.controllers.pid import pid_kernel
from fes_bench.controllers.predictor import predictor_kernel
from fes_bench.controllers import CONTROLLERS
from fes_bench.drives.voluntary import voluntary_kernel
from fes_bench.plant.sensors import measure_kernel
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
PROTOCOLS = ROOT / "protocols"
KERNELS = {"pid": pid_kernel, "predictor": predictor_kernel}

CASES = [
    ("tremor_postural_elbow.yaml", None, []),
    ("tremor_postural_elbow.yaml", "pid", []),
    ("tremor_kinetic_elbow.yaml", "pid", []),
    ("tremor_postural_arm26.yaml", "predictor", []),
    # a slower sensor (sample and hold), a sensor delay and quantisation on top of the noise
    ("tremor_postural_elbow.yaml", "pid", ["sensors.rate_hz=250.0", "sensors.delay=0.003",
                                            "sensors.quantization=0.1"]),
    # through the stimulator (issue 16): its period runs inside the compiled loop too
    ("tremor_postural_elbow_stim.yaml", "pid", []),
    ("tremor_postural_elbow_stim.yaml", "predictor", []),
]


def _run(counted_run, name: str, variant: str | None, sets: list[str], compiled: bool):
    """(result, loop calls) of a 2 s run (no twin) on the compiled or the Python path."""
    protocol = load_protocol(PROTOCOLS / name, ["simulation.duration=2.0", *sets], variant)
    cls = CONTROLLERS[protocol.controller.name]
    res, loops, _ = counted_run(cls, KERNELS[protocol.controller.name], lambda: run_protocol(protocol, twin=False),
                                compiled)
    return res, loops


@pytest.mark.parametrize("name,variant,sets", CASES,
                         ids=["postural_elbow", "postural_elbow_pid", "kinetic_elbow_pid", "postural_arm26",
                              "postural_elbow_pid_slow_delayed_quantised_sensor", "stim_pid", "stim_predictor"])
def test_tremor_compiled_loop_is_the_python_loop_bit_for_bit(name, variant, sets, counted_run) -> None:
    fast, loops = _run(counted_run, name, variant, sets, compiled=True)
    assert loops >= 2  # the loading call and the periods after the first
    slow, loops_py = _run(counted_run, name, variant, sets, compiled=False)
    assert loops_py == 0
    a, b = fast.timeseries, slow.timeseries
    assert list(a.columns) == list(b.columns)
    assert any(c.startswith("excitation_voluntary.") for c in a.columns)
    assert any(c.startswith("measured.") for c in a.columns)
    for c in a.columns:
        assert np.array_equal(a[c].to_numpy(), b[c].to_numpy()), c
    assert json.dumps(fast.metrics, sort_keys=True) == json.dumps(slow.metrics, sort_keys=True)
    pulses = [c for c in a.columns if c.startswith("stim.") and c.endswith(".pulse")]
    if "stim" in name:  # the stimulator did act, in the compiled loop
        assert pulses and sum(int(a[c].sum()) for c in pulses) > 10
    # the loop is live: the measured angle is not the true one (noise), the voluntary drive varies
    joint = fast.protocol.controlled_joints[0]
    assert not np.array_equal(a[f"measured.{joint}"].to_numpy(), a[f"q.{joint}"].to_numpy())
    vol = a[[c for c in a.columns if c.startswith("excitation_voluntary.")]].to_numpy()
    assert np.ptp(vol, axis=0).max() > 0


def test_measure_kernel_is_the_numpy_sensor_bit_for_bit() -> None:
    """Noise then quantisation (half to even, ``np.round``), on ties too."""
    rng = np.random.default_rng(5)
    q, noise, quantum = rng.normal(0.0, 1.0, (500, 2)), rng.normal(0.0, 0.01, (500, 2)), 0.0017
    for i in range(500):
        y = q[i].copy()
        measure_kernel(y, noise, i, quantum)
        assert np.array_equal(y, np.round((q[i] + noise[i]) / quantum) * quantum)
    ties = np.array([0.5, 1.5, 2.5, -0.5, -1.5]) * quantum
    measure_kernel(ties, np.zeros((0, 5)), 0, quantum)
    assert np.array_equal(ties, np.round(np.array([0.5, 1.5, 2.5, -0.5, -1.5])) * quantum)


def test_voluntary_kernel_is_the_numpy_loop_bit_for_bit() -> None:
    """The NumPy posture loop ``voluntary_kernel`` replaced, two joints, a muscle on both."""
    rng = np.random.default_rng(7)
    nsteps, nm, nj, h, delay = 3000, 4, 2, 1e-3, 100
    kp, kd, tf = 0.4, 0.04, 0.01
    ff = rng.uniform(0.0, 0.2, (nsteps + 1, nm))
    targets = rng.uniform(1.0, 1.5, (nsteps + 1, nj))
    pos = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.0, 0.0]])
    neg = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    qs = 1.2 + 0.3 * np.sin(np.arange(nsteps + 1)[:, None] * h * np.array([3.0, 7.0])) + rng.normal(0, 0.01, (nsteps + 1, nj))
    ints, blob = np.array([1, delay], dtype=np.int64), np.array([kp, kd, tf, h])
    prev_k, y_prev, dy = np.full(1, -1, dtype=np.int64), np.zeros(nj), np.zeros(nj)
    dy_ref, prev = np.zeros(nj), None
    for k in range(0, nsteps, 2):
        src = max(0, k - delay)
        y = qs[src].copy()
        u = voluntary_kernel(k, src, y, ff, targets, pos, neg, ints, blob, prev_k, y_prev, dy)
        # the NumPy drive
        if prev is None:
            prev = (k, y)
        k0, y0 = prev
        if k > k0:
            raw = (y - y0) / ((k - k0) * h)
            alpha = (k - k0) * h / (tf + (k - k0) * h)
            dy_ref += alpha * (raw - dy_ref)
        prev = (k, y)
        v = np.clip(kp * (targets[src] - y) - kd * dy_ref, -1.0, 1.0)
        ref = ff[k].copy() + pos @ np.maximum(v, 0.0) + neg @ np.maximum(-v, 0.0)
        assert np.array_equal(u, ref) and np.array_equal(dy, dy_ref), k
    no_loop = voluntary_kernel(5, 0, np.zeros(nj), ff, targets, pos, neg, np.zeros(2, dtype=np.int64), blob,
                               np.full(1, -1, dtype=np.int64), np.zeros(nj), np.zeros(nj))
    assert np.array_equal(no_loop, ff[5])
