"""The isometric force response of a stimulation model to a constant pulse train."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .base import MAX_STEP, StimulationModel, constant_train, get_stimulation_model, run_packed, stimulation_models

#: Largest accepted pulse width (s): catches widths given in microseconds.
PULSE_WIDTH_LIMIT = 1e-3
#: Largest accepted current (mA).
CURRENT_LIMIT = 200.0
#: Largest accepted train frequency (Hz) and sampling rate (Hz).
FREQUENCY_LIMIT = 1000.0
RATE_LIMIT = 1e6


def _positive_finite(name: str, value: Any, unit: str, upper: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: must be a number ({unit}), got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: must be a finite number > 0 ({unit}), got {value!r}")
    if upper is not None and v > upper:
        raise ValueError(f"{name}: must be <= {upper:g} {unit}, got {value!r}")
    return v


def simulate_train(
    model_name: str,
    *,
    frequency_hz: float,
    duration: float,
    pulse_width: float | None = None,
    current: float | None = None,
    fatigue: bool = False,
    rate_hz: float = 1000.0,
    params: Any = None,
) -> dict[str, np.ndarray]:
    """Isometric response to pulses at ``t = 0, 1/f, 2/f, ...`` while ``t < duration``.

    Args:
        model_name: a registered stimulation model (``stimulation_models()``).
        frequency_hz: train frequency (Hz), in (0, 1000].
        duration: length of the train and of the record (s), > 0.
        pulse_width: pulse width (s, e.g. ``300e-6`` for 300 us), in (0, 1e-3]; only for
            ``"pulse_width"`` models (ding2007). Default: the model's ``pulse_width_max``.
        current: pulse current (mA), in [0, 200]; only for ``"intensity"``/``"current"`` models
            (hmed2018, veltink1992). Default: the model's maximum (``intensity_max`` /
            ``i_saturation``).
        fatigue: evolve the fatigue states.
        rate_hz: sampling rate (Hz) of the record.
        params: the model's ``Params`` (published defaults when omitted).

    Returns:
        ``time`` (s, ``k/rate_hz`` for ``k = 0 .. floor(duration rate_hz)``), ``force`` (N) and each
        of the model's ``state_names`` (``cn, f, a, tau1, km`` or ``a, mu``), each of shape ``(n_samples,)``
        (``(n_samples, n)`` when ``params`` holds per-muscle arrays of length ``n``).
        Samples are taken before a pulse falling exactly on them (the pulse at t = 0 shows from
        the second sample).
    """
    if not isinstance(model_name, str):
        raise ValueError(f"model_name: must be a string, one of {', '.join(sorted(stimulation_models()))}")
    try:
        cls = get_stimulation_model(model_name)
    except KeyError:
        raise ValueError(
            f"model_name: unknown stimulation model {model_name!r}; allowed: {', '.join(sorted(stimulation_models()))}"
        ) from None
    frequency_hz = _positive_finite("frequency_hz", frequency_hz, "Hz", FREQUENCY_LIMIT)
    duration = _positive_finite("duration", duration, "s")
    rate_hz = _positive_finite("rate_hz", rate_hz, "Hz", RATE_LIMIT)
    if not isinstance(fatigue, (bool, np.bool_)):
        raise ValueError(f"fatigue: must be True or False, got {fatigue!r}")
    if params is not None and not isinstance(params, cls.Params):
        raise ValueError(f"params: {model_name} needs {cls.Params.__qualname__}, got {type(params).__name__}")
    model: StimulationModel = cls(params, fatigue=bool(fatigue))
    value = _pulse_value(model, pulse_width, current)

    n_samples = int(math.floor(duration * rate_hz + 1e-9)) + 1
    if n_samples > 50_000_000:
        raise ValueError(f"rate_hz: {n_samples} samples for duration {duration} s is too many (max 5e7)")
    time = np.arange(n_samples) / rate_hz
    pulses = constant_train(frequency_hz, duration)
    state = model.initial_state()
    vals = np.full((pulses.size, state.shape[1]), value)
    # The first sample (t = 0) is the rested state; the kernel records states at the later samples.
    _, out = run_packed(model.kind, model.params.packed, state, t0=0.0, sample_times=time[1:] if n_samples > 1
                        else time, pulse_times=pulses[pulses < time[-1]] if n_samples > 1 else pulses[:0],
                        pulse_values=vals[pulses < time[-1]] if n_samples > 1 else vals[:0],
                        fatigue=model.fatigue, max_step=MAX_STEP, n_rows=len(model.state_rows))
    states = np.concatenate([state[None], out], axis=0) if n_samples > 1 else state[None]  # (S, rows, n)
    squeeze = states.shape[2] == 1  # per-muscle params give (n_samples, n) columns

    def col(a: np.ndarray) -> np.ndarray:
        return a[:, 0].copy() if squeeze else a.copy()

    result: dict[str, np.ndarray] = {"time": time, "force": col(model.force(np.moveaxis(states, 1, 0)))}
    for name in model.state_names:
        result[name] = col(states[:, model.state_rows.index(name), :])
    return result


def _pulse_value(model: StimulationModel, pulse_width: Any, current: Any) -> float:
    """The per-pulse value for ``model`` from the arguments, validated."""
    mod = model.modulation
    if mod == "pulse_times":
        for arg, v in (("pulse_width", pulse_width), ("current", current)):
            if v is not None:
                raise ValueError(f"{arg}: {model.name} is driven by pulse times only; leave {arg} unset")
        return 1.0
    if mod == "pulse_width":
        if current is not None:
            raise ValueError(f"current: {model.name} is pulse-width modulated; pass pulse_width (s) instead")
        if pulse_width is None:
            return float(np.max(model.max_value))
        return _positive_finite("pulse_width", pulse_width, "s (300 us = 300e-6)", PULSE_WIDTH_LIMIT)
    if pulse_width is not None:
        raise ValueError(f"pulse_width: {model.name} is current-modulated; pass current (mA) instead")
    if current is None:
        return float(np.max(model.max_value))
    if isinstance(current, bool) or not isinstance(current, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(current)) or not 0 <= float(current) <= CURRENT_LIMIT:
        raise ValueError(f"current: must be a number in [0, {CURRENT_LIMIT:g}] mA, got {current!r}")
    return float(current)
