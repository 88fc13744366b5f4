"""Reference signals: values and analytic derivatives against finite differences."""

import math

import numpy as np
import pytest

from fes_bench.protocol.schema import Problems, convert
from fes_bench.protocol.signals import SIGNALS, SignalNode


def node(tree):
    problems = Problems()
    sig = convert(tree, SignalNode, "signal", problems)
    assert not problems, problems.items
    return sig


def _check_derivatives(sig, t, tol=1e-5):
    y, d1, d2 = sig.evaluate(t)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(y, h)[2:-2], d1[2:-2], atol=tol * max(1, np.abs(d1).max()))
    np.testing.assert_allclose(np.gradient(d1, h)[2:-2], d2[2:-2], atol=tol * max(1, np.abs(d2).max()) * 10)


def test_dissertation_tanh_reference():
    """-20 tanh(4 cos(2t)) + 30 (dissertation section 5.9) as typed nodes."""
    sig = node({"tanh": {"amplitude": -20, "gain": 4, "offset": 30,
                         "of": {"cosine": {"amplitude": 1, "angular_frequency": 2}}}})
    t = np.linspace(0, 6, 60001)
    y, _, _ = sig.evaluate(t)
    np.testing.assert_allclose(y, -20 * np.tanh(4 * np.cos(2 * t)) + 30, atol=1e-12)
    _check_derivatives(sig, t)


def test_sine_sum_and_steps():
    s = node({"sum": {"terms": [{"sine": {"amplitude": 25, "angular_frequency": 1, "offset": 90}},
                                {"steps": {"times": [1.0, 2.0], "values": [5.0, -5.0]}}]}})
    t = np.array([0.0, 0.5, 1.5, 2.5])
    y, _, _ = s.evaluate(t)
    np.testing.assert_allclose(y, 25 * np.sin(t) + 90 + np.array([0, 0, 5, -5]))


def test_smooth_step_is_c2():
    sig = node({"smooth_step": {"time": 1.0, "duration": 2.0, "start_value": 10.0, "end_value": 40.0}})
    t = np.linspace(0, 4, 40001)
    y, d1, d2 = sig.evaluate(t)
    assert y[0] == 10.0 and y[-1] == 40.0
    assert d1.max() == pytest.approx(30 / 2 * 1.875, rel=1e-3)  # peak slope 15/8 * (span/duration)
    # C2: the second derivative vanishes at both ends (no acceleration impulse) ...
    assert abs(d2[np.searchsorted(t, 1.0)]) < 1e-9 and abs(d2[np.searchsorted(t, 3.0)]) < 1e-9
    assert np.max(np.abs(np.diff(d2))) < 0.03  # ... and jumps nowhere (max |d2| is ~43 deg/s^2)
    inside = (t > 1.01) & (t < 2.99)  # finite differences only away from the kinks of d2
    _check_derivatives(sig.__class__(1.0, 2.0, 10.0, 40.0), t[inside])


def test_prefilter_unity_gain_and_derivatives():
    """1/(s+1)^2 of a step from rest: y = 1 - (1 + t) e^-t, y' = t e^-t, y'' = (1 - t) e^-t."""
    sig = node({"filtered": {"numerator": [1.0], "denominator": [1.0, 2.0, 1.0],
                             "of": {"steps": {"times": [1.0], "values": [1.0], "initial": 0.0}}}})
    t = np.arange(0, 10, 1e-3)
    y, d1, d2 = sig.evaluate(t)
    s = np.clip(t - 1.0, 0.0, None)
    # the filter starts at rest at the input's initial value (0) and sees the step at t = 1 s;
    # exact ZOH discretisation, so only the step's placement within one sample (1 ms) differs
    np.testing.assert_allclose(y, 1 - (1 + s) * np.exp(-s), atol=1e-3)
    np.testing.assert_allclose(d1, s * np.exp(-s), atol=1e-3)
    np.testing.assert_allclose(d2[t > 1.002], ((1 - s) * np.exp(-s))[t > 1.002], atol=2e-3)
    assert y[-1] == pytest.approx(1 - (1 + s[-1]) * math.exp(-s[-1]), abs=1e-5)  # tends to 1: unity DC gain


def test_csv_trajectory(tmp_path):
    tt = np.linspace(0, 2, 201)
    (tmp_path / "traj.csv").write_text("time,angle\n" + "\n".join(f"{a},{math.sin(a)}" for a in tt))
    sig = node({"csv": {"path": str(tmp_path / "traj.csv"), "column": "angle"}})
    t = np.linspace(0.1, 1.9, 50)
    y, d1, d2 = sig.evaluate(t)
    np.testing.assert_allclose(y, np.sin(t), atol=1e-6)
    np.testing.assert_allclose(d1, np.cos(t), atol=1e-3)


def test_registry_lists_valid_names_on_a_miss():
    with pytest.raises(KeyError, match="valid: .*sine"):
        SIGNALS["sinus"]
