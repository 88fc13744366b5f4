"""The PID on the runner's compiled path (issue 17): the compiled loop (``pid_periods`` with ``pid_kernel``) and the
Python loop (``compute`` every period) give identical results bit for bit, and ``pid_kernel``
is the NumPy PID it replaced, bit for bit.

A run takes the compiled path when the loop registered for ``pid_kernel`` is called; it is
forced onto the Python path by ``PID.compiled_step`` returning ``None``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fes_bench.controllers.base import ControllerContext, Observation, ReferenceSample
from fes_bench.controllers.pid import PID, PIDParams, pid_kernel
from fes_bench.run.load import load_protocol
from fes_bench.run.runner import simulate

ROOT = Path(__file__).resolve().parents[3]
PROTOCOL = ROOT / "protocols" / "pid_elbow_sine.yaml"
#: Feedforward, a limit < 1, no derivative filter (alpha = 1), a large ki and a reference the
#: limited command cannot follow: about a third of the samples saturate, the integral freezes.
VARIANT = ["controller.params.feedforward=0.1", "controller.params.limit=0.4",
           "controller.params.derivative_filter_time=0.0", "controller.params.ki=20.0",
           "reference.r_elbow_flex.signal.sine.amplitude=50.0"]


def _run(counted_run, sets: list[str], compiled: bool):
    """(result, loop calls, compute calls) of a 2 s run on the compiled or the Python path."""
    protocol = load_protocol(PROTOCOL, ["simulation.duration=2.0", *sets])
    return counted_run(PID, pid_kernel, lambda: simulate(protocol), compiled)


@pytest.mark.parametrize("sets", [[], VARIANT], ids=["default", "feedforward_limit_saturating"])
def test_compiled_loop_is_the_python_loop_bit_for_bit(sets, counted_run) -> None:
    fast, loops, computes = _run(counted_run, sets, compiled=True)
    assert loops >= 1 and computes == 1  # the first period in Python, every later one compiled
    slow, loops_py, computes_py = _run(counted_run, sets, compiled=False)
    assert loops_py == 0 and computes_py == 2000  # 1 kHz over 2 s: compute every period
    a, b = fast.timeseries, slow.timeseries
    assert list(a.columns) == list(b.columns)
    assert "controller.pid.integral.r_elbow_flex" in a and "controller.pid.error.r_elbow_flex" in a
    for c in a.columns:
        assert np.array_equal(a[c].to_numpy(), b[c].to_numpy()), c
    assert json.dumps(fast.metrics, sort_keys=True) == json.dumps(slow.metrics, sort_keys=True)
    if sets:  # the anti-windup engaged: saturated samples, some with the integral frozen
        cmd = a["command.r_elbow_flex"].to_numpy()
        integral = a["controller.pid.integral.r_elbow_flex"].to_numpy()
        error = a["controller.pid.error.r_elbow_flex"].to_numpy()
        saturated = np.abs(cmd) == 0.4
        assert 0.1 < saturated.mean() < 0.9
        frozen = (np.diff(integral) == 0.0) & (error[1:] != 0.0)
        assert frozen.sum() > 100


def _numpy_pid(p: PIDParams, dt: float, ys: np.ndarray, rs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The NumPy PID ``pid_kernel`` replaced: (commands, integrals) per sample (sample 0 resets)."""
    integral = np.zeros(ys.shape[1])
    y_prev = ys[0].copy()
    dy = np.zeros(ys.shape[1])
    vs, integrals = [], []
    for y, r in zip(ys, rs):
        e = r - y
        raw = (y - y_prev) / dt
        alpha = dt / (p.derivative_filter_time + dt) if p.derivative_filter_time > 0 else 1.0
        dy += alpha * (raw - dy)
        y_prev = y.copy()
        unsat = p.kp * e + p.ki * (integral + e * dt) - p.kd * dy + p.feedforward
        v = np.clip(unsat, -p.limit, p.limit)
        grow = ~((np.abs(unsat) > p.limit) & (np.sign(e) == np.sign(unsat)))
        integral += np.where(grow, e * dt, 0.0)
        vs.append(v)
        integrals.append(integral.copy())
    return np.array(vs), np.array(integrals)


@pytest.mark.parametrize("params", [PIDParams(), PIDParams(kp=5.0, ki=30.0, kd=0.3, derivative_filter_time=0.0,
                                                           feedforward=-0.2, limit=0.5)])
def test_pid_kernel_is_the_numpy_pid_bit_for_bit(params) -> None:
    """Two joints (the state vector's layout), noisy measurements, saturation both ways."""
    rng = np.random.default_rng(3)
    dt, n = 1e-3, 3000
    t = np.arange(n) * dt
    ys = np.stack([1.5 + 0.3 * np.sin(2 * t), -0.2 + 0.1 * np.cos(5 * t)], axis=1) + rng.normal(0, 0.01, (n, 2))
    rs = np.stack([1.5 + 0.6 * np.sin(2 * t + 1.0), np.where(t > 1.0, 0.8, -0.8)], axis=1)
    joints = ("a", "b")
    ctrl = PID(params, ControllerContext(joints=joints, muscles=(), sample_time=dt, command_kind="joint"))
    vs, integrals = [], []
    for k in range(n):
        obs, ref = Observation(float(t[k]), ys[k].copy(), np.zeros(2)), ReferenceSample(rs[k], np.zeros(2), np.zeros(2))
        if k == 0:
            ctrl.reset(obs, ref)
        vs.append(ctrl.compute(obs, ref))
        integrals.append(ctrl.internal_values()[0::2])
        assert list(ctrl.internal_names()) == ["integral.a", "error.a", "integral.b", "error.b"]
        assert np.array_equal(ctrl.internal_values(), np.fromiter(ctrl.internals().values(), dtype=float))
    v_ref, i_ref = _numpy_pid(params, dt, ys, rs)
    assert np.array_equal(np.array(vs), v_ref) and np.array_equal(np.array(integrals), i_ref)
    assert (np.abs(v_ref) == params.limit).any(axis=0).all()  # each joint saturates somewhere
