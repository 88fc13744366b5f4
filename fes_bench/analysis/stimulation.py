"""Stimulation metrics of a run (the ``stimulation`` block of ``metrics.json``).

Per channel: the pulses sent, the pulse slots (``frequency x duration``), the mean delivered pulse
value and the mean over every slot (a slot without a pulse counts as 0: the stimulator's mean
output, the figure a charge budget is about). Per muscle: the stimulated activation's mean and
peak, and the force capacity left (``fatigue.<m>``: 1 = rested) at its lowest and at the end.
Definitions in ``docs/metrics.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fes_bench.protocol.spec import Protocol


def stimulation_metrics(protocol: Protocol, df) -> dict[str, Any]:
    """The ``stimulation`` block for a run with a stimulator (empty without one)."""
    s = protocol.stimulation
    if s is None:
        return {}
    t = df["time"].to_numpy()
    slots = int(math.ceil(float(t[-1]) * s.frequency_hz - 1e-9)) if t.size else 0
    quantity = s.quantity
    channels: dict[str, Any] = {}
    for ch in s.channels:
        pulse = df[f"stim.{ch}.pulse"].to_numpy() if f"stim.{ch}.pulse" in df else np.zeros(t.size)
        sent = pulse > 0
        block: dict[str, Any] = {"pulses": int(sent.sum()), "pulse_slots": slots,
                                 "duty": float(sent.sum() / slots) if slots else 0.0}
        if quantity is not None and f"stim.{ch}.{quantity}" in df:
            values = df[f"stim.{ch}.{quantity}"].to_numpy()[sent]
            block[f"mean_{quantity}"] = float(values.mean()) if values.size else 0.0
            block[f"mean_{quantity}_per_slot"] = float(values.sum() / slots) if slots else 0.0
            block[f"max_{quantity}"] = float(values.max()) if values.size else 0.0
        channels[ch] = block
    muscles: dict[str, Any] = {}
    for col in (c for c in df.columns if c.startswith("fatigue.")):
        m = col.split(".", 1)[1]
        cap = df[col].to_numpy()
        act = df[f"fes_activation.{m}"].to_numpy()
        muscles[m] = {"min_capacity": float(cap.min()), "final_capacity": float(cap[-1]),
                      "mean_fes_activation": float(act.mean()), "peak_fes_activation": float(act.max())}
    return {"model": s.model, "fatigue": s.fatigue, "frequency_hz": s.frequency_hz, "channels": channels,
            "muscles": muscles}
