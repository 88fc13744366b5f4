"""Pure metric functions on recorded signals (definitions in ``docs/metrics.md``).

All functions take plain arrays. Angles come in radians and errors are reported in degrees
(the ``*_deg`` keys), matching the ``metrics.json`` contract.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np


def error_block(e: np.ndarray, direction: float = 0.0) -> dict[str, float]:
    """Statistics of a tracking error ``e = r - y`` (rad) -> degrees.

    ``overshoot_deg`` is the largest excursion of the output beyond the reference on the far
    side of the initial error: ``max(0, max(-sign(direction) * e))``; with ``direction = 0``
    (no initial error) it is 0.
    """
    if e.size == 0:
        return {k: math.nan for k in ("rms_error_deg", "mean_abs_error_deg", "std_abs_error_deg",
                                      "max_abs_error_deg", "overshoot_deg")}
    d = np.degrees(e)
    a = np.abs(d)
    if direction != 0.0:
        overshoot = float(max(0.0, np.max(-np.sign(direction) * d)))
    else:
        overshoot = 0.0
    return {
        "rms_error_deg": float(np.sqrt(np.mean(d * d))),
        "mean_abs_error_deg": float(np.mean(a)),
        "std_abs_error_deg": float(np.std(a)),
        "max_abs_error_deg": float(np.max(a)),
        "overshoot_deg": overshoot,
    }


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float | None:
    """First time after which ``|e| <= band`` for the rest of the record (same units as e).

    ``None`` when the error is outside the band at the last sample (never settles).
    """
    outside = np.abs(e) > band
    if not outside.any():
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    if last == e.size - 1:
        return None
    return float(t[last + 1])


def tracking_metrics(t: np.ndarray, y: np.ndarray, r: np.ndarray, settle_window: float,
                     settling_band: float) -> dict[str, Any]:
    """The per-joint ``metrics.json`` block: ``all``, ``settled`` and ``settling_time_s``.

    ``y`` and ``r`` in rad; ``settling_band`` in rad.
    """
    e = r - y
    direction = float(np.sign(e[0])) if e.size and abs(e[0]) > 1e-12 else 0.0
    settled = t >= t[0] + settle_window
    return {
        "all": error_block(e, direction),
        "settled": error_block(e[settled], direction),
        "settling_time_s": settling_time(t, e, settling_band),
    }


def effort_metrics(excitation: np.ndarray, clipped: np.ndarray) -> dict[str, float]:
    """Mean and peak excitation and the share of time the requested drive was clipped."""
    return {
        "mean_excitation": float(np.mean(excitation)),
        "peak_excitation": float(np.max(excitation)),
        "saturated_fraction": float(np.mean(clipped)),
    }


def total_variation_rate(t: np.ndarray, x: np.ndarray) -> float:
    """Total variation of ``x`` per second: sum |x[k+1] - x[k]| / duration."""
    duration = float(t[-1] - t[0])
    if duration <= 0 or x.size < 2:
        return 0.0
    return float(np.sum(np.abs(np.diff(x))) / duration)


def band_power(x: np.ndarray, fs: float, band: Sequence[float], nperseg: int | None = None
               ) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Power of ``x`` in ``band`` (Hz) from Welch's PSD, and the peak frequency in the band.

    The mean is removed (detrended); the PSD is one-sided (``density``), so the band power is
    the integral of the PSD over the band in x's units squared: a sinusoid of amplitude A
    inside the band gives A^2/2. Returns (power, peak_hz, f, psd).
    """
    from scipy import signal as sps  # here, not at import (~2 s): most importers never filter
    x = np.asarray(x, float)
    if nperseg is None:
        nperseg = int(min(x.size, max(256, round(4 * fs))))  # 0.25 Hz resolution when long enough
    f, p = sps.welch(x, fs=fs, nperseg=nperseg, detrend="constant", window="hann")
    lo, hi = band
    sel = (f >= lo) & (f <= hi)
    if not sel.any():
        return 0.0, math.nan, f, p
    power = float(np.trapezoid(p[sel], f[sel])) if sel.sum() > 1 else float(p[sel][0] * (f[1] - f[0]))
    peak = float(f[sel][np.argmax(p[sel])])
    return power, peak, f, p


class TrailingBandPower:
    """Trailing-window power of a band of several signals, chunk by chunk (a live estimate).

    ``band_power`` is the run's figure (Welch's PSD over the whole analysis window); this is its
    causal, streaming counterpart for a live view: each signal goes through a causal
    Butterworth band-pass (order 2 per edge, i.e. 4th order; the filter starts in steady state
    at the first sample, so an initial offset is no step), then the squared output is averaged
    over the trailing ``window_s`` (over the samples so far during the first window). A
    sinusoid of amplitude A inside the band settles at A^2/2, as in ``band_power``.
    """

    def __init__(self, rate_hz: float, n: int, band: Sequence[float], window_s: float = 1.0):
        from scipy import signal as sps  # here, not at import (~2 s): most importers never filter
        if not rate_hz > 2.0 * band[1]:
            raise ValueError(f"band power: the row rate {rate_hz:g} Hz must exceed twice the band's "
                             f"upper edge ({band[1]:g} Hz)")
        self.sos = sps.butter(2, tuple(band), btype="bandpass", fs=rate_hz, output="sos")
        self.window = max(1, int(round(window_s * rate_hz)))
        self.zi: np.ndarray | None = None
        self.tail = np.zeros((0, n))
        self.seen = 0

    def push(self, rows: np.ndarray) -> np.ndarray:
        """Band power (N, n), in the signals' units squared, at each new row of ``rows`` (N, n)."""
        from scipy import signal as sps  # here, not at import (~2 s): most importers never filter
        x = np.asarray(rows, dtype=float)
        if len(x) == 0:
            return np.zeros_like(x)
        if self.zi is None:
            self.zi = sps.sosfilt_zi(self.sos)[:, :, None] * x[0][None, None, :]
        y, self.zi = sps.sosfilt(self.sos, x, axis=0, zi=self.zi)
        buf = np.concatenate([self.tail, y * y])
        csum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(buf, axis=0)])
        k = len(self.tail) + np.arange(len(x))  # index of each new sample in buf
        count = np.minimum(self.window, self.seen + np.arange(len(x)) + 1)
        power = (csum[k + 1] - csum[k + 1 - count]) / count[:, None]
        self.seen += len(x)
        self.tail = buf[-(self.window - 1):] if self.window > 1 else buf[:0]
        return power


def peak_to_peak(x: np.ndarray, fs: float, band: Sequence[float]) -> float:
    """Peak-to-peak amplitude of ``x`` band-passed to ``band`` (zero-phase Butterworth, order 4).

    The median over 1 s windows of (max - min) of the band-passed signal, robust to the
    filter's edge transients (the first and last 0.5 s are dropped when the record allows).
    """
    from scipy import signal as sps  # here, not at import (~2 s): most importers never filter
    lo, hi = band
    nyq = fs / 2.0
    hi = min(hi, 0.95 * nyq)
    sos = sps.butter(4, [lo / nyq, hi / nyq], btype="band", output="sos")
    y = sps.sosfiltfilt(sos, np.asarray(x, float))
    trim = int(0.5 * fs)
    if y.size > 4 * trim:
        y = y[trim:-trim]
    win = int(fs)
    if y.size < win:
        return float(np.ptp(y))
    spans = [np.ptp(y[i:i + win]) for i in range(0, y.size - win + 1, win)]
    return float(np.median(spans))


def lowpass(x: np.ndarray, fs: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass (voluntary component of a trajectory)."""
    from scipy import signal as sps  # here, not at import (~2 s): most importers never filter
    sos = sps.butter(4, cutoff_hz / (fs / 2.0), btype="low", output="sos")
    return sps.sosfiltfilt(sos, np.asarray(x, float))


def co_contraction_index(agonist: np.ndarray, antagonist: np.ndarray) -> float:
    """Co-contraction index: mean of 2 min(a, b) / (a + b) over samples where a + b > 0."""
    s = agonist + antagonist
    ok = s > 1e-9
    if not ok.any():
        return 0.0
    return float(np.mean(2.0 * np.minimum(agonist, antagonist)[ok] / s[ok]))


def summary_rows(metrics: Mapping[str, Any], joints: Sequence[str]) -> list[tuple[str, str, str]]:
    """(joint, metric, value) rows for the terminal summary table."""
    rows = []
    for j in joints:
        m = metrics.get(j)
        if not m:
            continue
        for block in ("all", "settled"):
            b = m[block]
            rows.append((j, f"{block} rms / max error (deg)",
                         f"{b['rms_error_deg']:.3f} / {b['max_abs_error_deg']:.3f}"))
        st = m["settling_time_s"]
        rows.append((j, "settling time (s)", "never" if st is None else f"{st:.3f}"))
    return rows
