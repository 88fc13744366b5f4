"""``fes_bench.plant.sensors.AngleSensor``: sampled, delayed, noisy, quantised joint angles.

Reference: the sensor model's definition (module docstring): sample-and-hold at the sensor
rate, the true angle ``delay`` earlier, Gaussian noise from the run's generator, rounding to the
quantum. Checked on a ramp, whose true value at every step is known exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fes_bench.plant.sensors import AngleSensor
from fes_bench.protocol.spec import SensorConfig

H = 0.001
N = 1000
RAMP = np.arange(N + 1, dtype=float)[:, None] * np.array([[0.001, -0.002]])  # rad, step k -> k mrad


def sensor(**kw) -> AngleSensor:
    return AngleSensor(SensorConfig(**kw), 2, H, N, 1000.0, np.random.default_rng(0))


def test_ideal_sensor_reads_the_true_angle() -> None:
    s = sensor()
    assert s.ideal
    for k in (0, 1, 517, N):
        np.testing.assert_array_equal(s.measure(RAMP, k), RAMP[k])


def test_rate_holds_and_delay_shifts() -> None:
    s = sensor(rate_hz=100.0, delay=0.005)  # a sample every 10 steps, 5 steps old
    assert not s.ideal and s.every == 10 and s.delay_steps == 5
    np.testing.assert_array_equal(s.measure(RAMP, 3), RAMP[0])  # before the delay: the first angle
    np.testing.assert_array_equal(s.measure(RAMP, 10), RAMP[5])
    np.testing.assert_array_equal(s.measure(RAMP, 19), RAMP[5])  # held until the next sample
    np.testing.assert_array_equal(s.measure(RAMP, 20), RAMP[15])


def test_quantisation_rounds_to_the_quantum() -> None:
    s = sensor(quantization=0.5, units="deg")
    q = math.radians(0.5)
    y = s.measure(RAMP, 700)  # 0.7 rad = 40.1 deg, -1.4 rad
    np.testing.assert_allclose(y / q, np.round(RAMP[700] / q), rtol=0, atol=1e-9)
    assert np.all(np.abs(y - RAMP[700]) <= q / 2 + 1e-12)


def test_noise_is_seeded_gaussian_and_fixed_per_sample() -> None:
    a, b = sensor(noise_std=0.2), sensor(noise_std=0.2)
    ya = np.array([a.measure(RAMP, k) - RAMP[k] for k in range(N)])
    yb = np.array([b.measure(RAMP, k) - RAMP[k] for k in range(N)])
    np.testing.assert_array_equal(ya, yb)  # same seed, same noise
    # std 0.2 deg; 2000 samples: the sample std is within 10 % (about 6 standard errors)
    assert np.std(ya) == pytest.approx(math.radians(0.2), rel=0.1)
    other = AngleSensor(SensorConfig(noise_std=0.2), 2, H, N, 1000.0, np.random.default_rng(1))
    assert not np.array_equal(other.measure(RAMP, 5), a.measure(RAMP, 5))
