"""Metric functions on signals with known answers (definitions in docs/metrics.md)."""

import math

import numpy as np
import pytest

from fes_bench.analysis import metrics as M


def test_error_block_of_a_sinusoid():
    t = np.linspace(0, 10, 100001)
    e = math.radians(2.0) * np.sin(2 * np.pi * t)  # 2 deg amplitude
    b = M.error_block(e)
    assert b["rms_error_deg"] == pytest.approx(2 / math.sqrt(2), rel=1e-4)
    assert b["max_abs_error_deg"] == pytest.approx(2.0, rel=1e-6)
    assert b["mean_abs_error_deg"] == pytest.approx(4 / math.pi, rel=1e-4)  # mean |sin| = 2/pi
    assert b["std_abs_error_deg"] == pytest.approx(math.sqrt(2 - (4 / math.pi) ** 2), rel=1e-3)


def test_overshoot_of_a_step_response():
    """Output rising to a 1 rad step and passing it by 0.2 rad: overshoot = 0.2 rad in deg."""
    t = np.linspace(0, 5, 5001)
    y = 1 - np.exp(-2 * t) * np.cos(4 * t)  # underdamped step response
    r = np.ones_like(t)
    e = r - y
    expected = math.degrees(np.max(y - 1))
    assert M.error_block(e, direction=1.0)["overshoot_deg"] == pytest.approx(expected)
    assert M.error_block(np.abs(e), direction=1.0)["overshoot_deg"] == 0.0


def test_settling_time():
    t = np.linspace(0, 10, 1001)
    e = np.exp(-t)  # crosses 0.05 at t = ln(20)
    assert M.settling_time(t, e, 0.05) == pytest.approx(math.log(20), abs=0.011)
    assert M.settling_time(t, np.ones_like(t), 0.5) is None
    assert M.settling_time(t, np.zeros_like(t), 0.5) == 0.0


def test_tracking_metrics_blocks():
    t = np.linspace(0, 4, 4001)
    r = np.zeros_like(t)
    y = np.where(t < 1.0, 0.1, 0.001)  # large error in the first second only
    out = M.tracking_metrics(t, y, r, settle_window=1.0, settling_band=math.radians(1.0))
    assert out["all"]["max_abs_error_deg"] == pytest.approx(math.degrees(0.1))
    assert out["settled"]["max_abs_error_deg"] == pytest.approx(math.degrees(0.001))
    assert out["settling_time_s"] == pytest.approx(1.0)


def test_effort_and_smoothness():
    x = np.array([0.0, 0.5, 1.0, 1.0, 0.5])
    eff = M.effort_metrics(x, np.array([0, 0, 1, 1, 0]))
    assert eff == {"mean_excitation": 0.6, "peak_excitation": 1.0, "saturated_fraction": 0.4}
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert M.total_variation_rate(t, x) == pytest.approx(1.5 / 4)


def test_band_power_recovers_a_sinusoid():
    """A 5 Hz sinusoid of amplitude A has power A^2/2 in 3-12 Hz; a 1 Hz one contributes none."""
    fs = 1000.0
    t = np.arange(0, 20, 1 / fs)
    a = 0.03
    x = a * np.sin(2 * np.pi * 5 * t) + 0.5 * np.sin(2 * np.pi * 1.0 * t) + 2.0
    power, peak, _, _ = M.band_power(x, fs, (3, 12))
    assert power == pytest.approx(a * a / 2, rel=0.02)  # Hann-window leakage at 0.25 Hz resolution
    assert peak == pytest.approx(5.0, abs=0.25)


def test_peak_to_peak_and_lowpass():
    fs = 1000.0
    t = np.arange(0, 10, 1 / fs)
    x = 0.02 * np.sin(2 * np.pi * 5 * t) + 0.3 * np.sin(2 * np.pi * 0.2 * t)
    assert M.peak_to_peak(x, fs, (3, 12)) == pytest.approx(0.04, rel=0.02)
    slow = M.lowpass(x, fs, 2.0)
    assert np.max(np.abs(slow - 0.3 * np.sin(2 * np.pi * 0.2 * t))[1000:-1000]) < 1e-3


def test_co_contraction_index():
    assert M.co_contraction_index(np.array([0.2, 0.2]), np.array([0.2, 0.0])) == pytest.approx(0.5)
    assert M.co_contraction_index(np.zeros(3), np.zeros(3)) == 0.0
