"""Tremor metrics of a run against its no-FES twin (the ``tremor`` block of ``metrics.json``).

Definitions in ``docs/metrics.md``: band power (deg^2) by Welch's method, peak frequency,
peak-to-peak amplitude, power above the band, reduction against the twin (% and dB), voluntary
preservation on kinetic tasks, FES cost and co-contraction.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from fes_bench.analysis.metrics import band_power, co_contraction_index, lowpass, peak_to_peak
from fes_bench.protocol.spec import Protocol
from fes_bench.protocol.tremor import EXTENSORS, FLEXORS, HIGH_BAND_TOP_HZ

#: Fewest samples a tremor analysis window may hold (the order-4 zero-phase filters pad 27).
MIN_ANALYSIS_SAMPLES = 64


def tremor_metrics(protocol: Protocol, df, joints: Sequence[str], twin_df) -> dict[str, Any]:
    """Tremor block of ``metrics.json``: per joint band power (deg^2), peak frequency,
    peak-to-peak amplitude (deg), reduction against the no-FES twin (% and dB), voluntary
    preservation for kinetic protocols; FES cost and co-contraction.

    The analysis window starts after the tremor onset ramp and the metrics settle window.
    """
    band = protocol.metrics.tremor_band_hz
    t = df["time"].to_numpy()
    fs = 1.0 / float(t[1] - t[0])
    tr = protocol.tremor
    start = max(protocol.metrics.settle_window, getattr(tr, "onset", 0.0) + getattr(tr, "ramp", 0.0))
    if t[-1] - start < 1.0:  # a short run (e.g. a smoke test): analyse its second half
        start = float(t[-1]) / 2.0
    sel = t >= start
    out: dict[str, Any] = {"band_hz": list(band), "analysis_start_s": start}
    needed = max(fs / band[0], MIN_ANALYSIS_SAMPLES)
    if sel.sum() < needed:
        # a band power needs at least one period of the band's low edge (and the zero-phase
        # filters more samples than their pad length): no figure rather than a wrong one
        out["skipped"] = (f"the analysis window holds {int(sel.sum())} samples; the tremor figures need "
                          f"{int(math.ceil(needed))} (one period of {band[0]:g} Hz)")
        return out
    target_joints = [j for j in (joints or protocol.free_joints) if f"q.{j}" in df]
    for j in target_joints:
        q = np.degrees(df[f"q.{j}"].to_numpy()[sel])
        power, peak, _, _ = band_power(q, fs, band)
        above = (band[1], min(HIGH_BAND_TOP_HZ, 0.45 * fs))
        block: dict[str, Any] = {"band_power_deg2": power, "peak_frequency_hz": peak,
                                 "peak_to_peak_deg": peak_to_peak(q, fs, band),
                                 "mean_angle_deg": float(np.mean(q)),
                                 # power above the tremor band: a controller must not trade
                                 # tremor for faster ringing the band does not see
                                 "above_band_power_deg2": band_power(q, fs, above)[0]}
        if twin_df is not None:
            q0 = np.degrees(twin_df[f"q.{j}"].to_numpy()[sel])
            p0, peak0, _, _ = band_power(q0, fs, band)
            block["no_fes_above_band_power_deg2"] = band_power(q0, fs, above)[0]
            block["no_fes_band_power_deg2"] = p0
            block["no_fes_peak_to_peak_deg"] = peak_to_peak(q0, fs, band)
            block["no_fes_peak_frequency_hz"] = peak0
            block["reduction_percent"] = 100.0 * (1.0 - power / p0) if p0 > 0 else None
            block["reduction_db"] = 10.0 * math.log10(p0 / power) if p0 > 0 and power > 0 else None
        if protocol.voluntary is not None and protocol.voluntary.target is not None and j in protocol.voluntary.target:
            intended = np.degrees(protocol.voluntary.target_radians(j, t))[sel]
            slow = lowpass(q, fs, protocol.voluntary.preservation_cutoff_hz)
            block["voluntary_rms_error_deg"] = float(np.sqrt(np.mean((slow - intended) ** 2)))
        out[j] = block
    fes = {}
    for m in (c.split(".", 1)[1] for c in df.columns if c.startswith("excitation_fes.")):
        x = df[f"excitation_fes.{m}"].to_numpy()[sel]
        fes[m] = {"mean_excitation": float(np.mean(x)), "peak_excitation": float(np.max(x))}
    out["fes"] = fes
    if all(f"excitation.{m}" in df for m in FLEXORS + EXTENSORS):
        flex = sum(df[f"excitation.{m}"].to_numpy()[sel] for m in FLEXORS) / 3
        ext = sum(df[f"excitation.{m}"].to_numpy()[sel] for m in EXTENSORS) / 3
        out["co_contraction_index"] = co_contraction_index(flex, ext)
    return out
