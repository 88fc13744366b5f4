"""Tremor generators and tremor metrics (tremor issue, bar 4).

References: the drive definitions in fes_bench/drives/tremor.py (and the sweep summary of fes_bench/experiments/tremor_sweep.py); Matsuoka K (2011) Analysis of a
neural oscillator, Biol Cybern 104:297-304 (frequency estimate); Welch PSD band power.
"""

import numpy as np
import pandas as pd
import pytest
from scipy.signal import welch

from fes_bench.analysis.metrics import band_power
from fes_bench.protocol.schema import Problems, convert
from fes_bench.drives.tremor import Matsuoka, OscillatoryDrive, TorqueTremor
from fes_bench.experiments.tremor_sweep import last_frequency_above, sweep_summary
from fes_bench.protocol.tremor import TREMOR_NODE

MUSCLES = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")
FS = 1000.0
T = np.arange(0, 20, 1 / FS)


def _peak(x):
    f, p = welch(x - x.mean(), fs=FS, nperseg=min(x.size, int(20 * FS)))
    return f[np.argmax(p)]


@pytest.mark.parametrize("freq", [4.0, 5.0, 6.3, 11.0])
def test_oscillatory_drive_frequency_and_antiphase(freq):
    drive = OscillatoryDrive(frequency_hz=freq, amplitude=0.1, frequency_jitter_hz=0.1, amplitude_modulation=0.1)
    u, tau = drive.generate(T, MUSCLES, ("r_elbow_flex",), np.random.default_rng(3))
    bra, tri = u[:, MUSCLES.index("BRA")], u[:, MUSCLES.index("TRIlat")]
    assert abs(_peak(bra) - freq) <= 0.1  # PSD peak within 0.1 Hz (0.05 Hz resolution here)
    # antiphase half-waves: never both active, and each active half the time after onset
    assert np.all(np.minimum(bra, tri) == 0.0)
    on = T > 1.0
    assert 0.45 < np.mean(bra[on] > 0) < 0.55 and 0.45 < np.mean(tri[on] > 0) < 0.55
    assert np.corrcoef(bra[on], tri[on])[0, 1] < -0.3
    assert np.all(u[:, MUSCLES.index("BIClong")] == bra) and np.all(u[:, MUSCLES.index("TRIlong")] == tri)
    assert u.max() <= 0.1 * (1 + 4 * 0.1) and not tau.any()


def test_onset_and_ramp():
    u, _ = OscillatoryDrive(frequency_hz=5, amplitude=0.1, onset=2.0, ramp=1.0).generate(
        T, MUSCLES, ("r_elbow_flex",), np.random.default_rng(0))
    assert not u[T < 2.0].any() and u[T > 3.0].max() == pytest.approx(0.1, rel=1e-3)


@pytest.mark.parametrize("tau_r,beta,w", [(0.0264, 2.5, 2.0), (0.02, 2.5, 2.0), (0.016, 3.0, 2.0), (0.03, 2.0, 2.0)])
def test_matsuoka_oscillates_at_its_analytic_frequency(tau_r, beta, w):
    m = Matsuoka(tau_r=tau_r, tau_a=2 * tau_r, beta=beta, w=w, gain=0.1)
    u, _ = m.generate(T, MUSCLES, ("r_elbow_flex",), np.random.default_rng(0))
    bra, tri = u[:, MUSCLES.index("BRA")], u[:, MUSCLES.index("TRIlat")]
    f = _peak(bra[T > 2])
    assert f == pytest.approx(m.analytic_frequency_hz, rel=0.05)
    assert np.corrcoef(bra[T > 2], tri[T > 2])[0, 1] < -0.3  # half-centre: antiphase


def test_matsuoka_that_cannot_oscillate_is_rejected():
    problems = Problems()
    convert({"matsuoka": {"beta": 0.1, "w": 2.5}}, TREMOR_NODE, "tremor", problems)
    assert any("too small to oscillate" in m for _, m in problems.items)


def test_same_seed_same_tremor_and_different_seed_differs():
    drive = OscillatoryDrive(frequency_hz=5, amplitude=0.1, frequency_jitter_hz=0.3, amplitude_modulation=0.2)
    a, _ = drive.generate(T, MUSCLES, ("r_elbow_flex",), np.random.default_rng(11))
    b, _ = drive.generate(T, MUSCLES, ("r_elbow_flex",), np.random.default_rng(11))
    c, _ = drive.generate(T, MUSCLES, ("r_elbow_flex",), np.random.default_rng(12))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_torque_tremor_power():
    for kind in ("sine", "band_limited"):
        _, tau = TorqueTremor(amplitude=0.5, frequency_hz=5, kind=kind, ramp=0.0).generate(
            T, MUSCLES, ("r_elbow_flex",), np.random.default_rng(1))
        power, peak, _, _ = band_power(tau[:, 0], FS, (3, 12))
        assert power == pytest.approx(0.5**2 / 2, rel=0.1)  # same power as a 0.5 N m sine
        assert abs(peak - 5) < 1.0


def test_sweep_limit_is_the_first_downward_crossing_interpolated():
    """``last_frequency_above``: linear interpolation between the straddling sweep points."""
    f = np.array([3.0, 4.0, 5.0, 6.0, 7.0])
    r = np.array([96.0, 80.0, 40.0, -20.0, 10.0])
    assert last_frequency_above(f, r, 60.0) == pytest.approx(4.5)
    assert last_frequency_above(f, r, 0.0) == pytest.approx(5.0 + 40.0 / 60.0)  # first crossing, not the last
    assert last_frequency_above(f[::-1], r[::-1], 60.0) == pytest.approx(4.5)  # order-free
    assert last_frequency_above(f, np.full(5, 90.0), 60.0) == 7.0  # never below: the sweep's top
    assert np.isnan(last_frequency_above(f, np.full(5, 10.0), 60.0))  # below from the start


def test_sweep_summary_per_controller():
    table = pd.DataFrame({"controller": ["a"] * 3 + ["b"] * 3, "joint": ["j"] * 6,
                          "frequency_hz": [3.0, 4.0, 5.0] * 2,
                          "reduction_percent": [90.0, 70.0, 50.0, 20.0, -10.0, -30.0]})
    summary = sweep_summary(table).set_index("controller")
    assert summary.loc["a", "meets_bar_up_to_hz"] == pytest.approx(4.5)
    assert summary.loc["a", "helps_up_to_hz"] == 5.0
    assert np.isnan(summary.loc["b", "meets_bar_up_to_hz"])
    assert summary.loc["b", "helps_up_to_hz"] == pytest.approx(3.0 + 20.0 / 30.0)
