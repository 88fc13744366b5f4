"""The feed-forward tremor canceller (``fes_bench.controllers.tremor_canceller``, docs/tremor_canceller.md).

Blocks in isolation (the band-pass, the WFLC's frequency tracking from a wrong guess, the
filtered-x LMS on a synthetic pure-delay loop with the lead right, 60 deg off and 180 deg off,
the posture left alone), the parameters' checks, and one short run of
``protocols/tremor_postural_elbow_stim.yaml`` against the issue's bar (>= 60 % tremor band-power
reduction in 3-12 Hz against the no-FES twin, aim 80 %; mean pulse width <= 40 % of 500 us).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fes_bench.controllers import CONTROLLERS
from fes_bench.controllers.tremor_canceller import (
    CancellerDesign,
    TremorCanceller,
    TremorCancellerParams,
    butterworth2,
    canceller_step,
    initial_state,
)
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
DT = 1e-3


def rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def test_registered_with_typed_frozen_params() -> None:
    assert CONTROLLERS["tremor_canceller"] is TremorCanceller
    assert TremorCanceller.Params is TremorCancellerParams
    assert TremorCancellerParams().validate() == []
    with pytest.raises(Exception):
        TremorCancellerParams().u_max = 0.5  # type: ignore[misc]


@pytest.mark.parametrize("change,key", [
    ({"u_max": 0.0}, "u_max"),
    ({"u_max": 1.5}, "u_max"),
    ({"adaptation_time": 0.0}, "adaptation_time"),
    ({"weight_time": -1.0}, "weight_time"),
    ({"frequency_time": float("nan")}, "frequency_time"),
    ({"leak_time": -1.0}, "leak_time"),
    ({"balance": 1.0}, "balance"),
    ({"balance": -1.0}, "balance"),
    ({"frequency_min_hz": 8.0, "frequency_max_hz": 4.0}, "frequency_max_hz"),
    ({"initial_frequency_hz": 20.0}, "initial_frequency_hz"),
    ({"highpass_hz": 20.0, "lowpass_hz": 15.0}, "lowpass_hz"),
    ({"path_gain": (0.1, 0.2)}, "path_gain"),
    ({"path_frequency_hz": (5.0, 4.0), "path_gain": (0.1, 0.1), "path_phase_deg": (0.0, 0.0)}, "path_frequency_hz"),
    ({"path_frequency_hz": (5.0,), "path_gain": (0.0,), "path_phase_deg": (0.0,)}, "path_gain"),
    ({"path_frequency_hz": (), "path_gain": (), "path_phase_deg": ()}, "path_frequency_hz"),
])
def test_params_validation_rejects_bad_values(change, key) -> None:
    problems = replace(TremorCancellerParams(), **change).validate()
    assert key in [k for k, _ in problems], problems


def test_corner_above_nyquist_is_refused_with_the_sample_time() -> None:
    assert TremorCanceller.validate_params({}, DT, ("r_elbow_flex",)) == []
    msgs = TremorCanceller.validate_params({"lowpass_hz": 60.0}, 0.01, ("r_elbow_flex",))
    assert msgs and "corner 60" in msgs[0]


def test_butterworth_sections_have_the_corner_and_the_passband() -> None:
    for kind, inside, outside in (("highpass", 50.0, 0.1), ("lowpass", 0.1, 200.0)):
        section = butterworth2(5.0, DT, kind)
        assert abs(section.response(2 * math.pi * 5.0, DT)) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
        assert abs(section.response(2 * math.pi * inside, DT)) == pytest.approx(1.0, abs=0.02)
        assert abs(section.response(2 * math.pi * outside, DT)) < 0.01


def run_loop(params: TremorCancellerParams, duration: float, disturbance, *, delay_steps: int = 0,
             gain: float = 0.0, offset: float = 1.5):
    """The canceller on the synthetic loop ``y_k = offset + d(t_k) + gain u_{k - 1 - delay_steps}``
    (the command computed at ``t_j`` acts from ``t_{j+1}``, delayed by ``delay_steps`` samples)."""
    design = CancellerDesign.from_params(params, DT)
    n = int(round(duration / DT))
    t = np.arange(n) * DT
    state = initial_state(design, offset)
    u = np.zeros(n)
    y = np.zeros(n)
    freq = np.zeros(n)
    for k in range(n):
        j = k - 1 - delay_steps
        y[k] = offset + disturbance(t[k]) + (gain * u[j] if j >= 0 else 0.0)
        state, u[k], info = canceller_step(design, state, y=y[k], t=t[k])
        freq[k] = info.frequency_hz
    return t, y, u, freq


@pytest.mark.parametrize("initial", [3.5, 6.5, 9.0])
def test_wflc_tracks_a_5_hz_sinusoid_from_a_wrong_guess(initial: float) -> None:
    """No cancelling (start_time beyond the run): within 2 % of 5 Hz after 2 s, from 3.5/6.5/9 Hz,
    with 0.05 deg of sensor noise on a 1.5 deg tremor."""
    rng = np.random.default_rng(0)
    params = TremorCancellerParams(initial_frequency_hz=initial, start_time=100.0)
    amp = math.radians(1.5)
    noise = math.radians(0.05)
    t, _, u, freq = run_loop(params, 4.0, lambda s: amp * math.sin(2 * math.pi * 5.0 * s) + noise * rng.standard_normal())
    assert np.all(u == 0.0)
    late = t >= 2.0
    assert np.max(np.abs(freq[late] - 5.0)) < 0.1, (freq[late].min(), freq[late].max())


def test_wflc_follows_a_frequency_change() -> None:
    """5 -> 6 Hz at 2 s: within 2 % of 6 Hz 1.5 s later."""
    amp = math.radians(1.5)
    t, _, _, freq = run_loop(TremorCancellerParams(initial_frequency_hz=5.0, start_time=100.0), 4.0,
                             lambda s: amp * math.sin(2 * math.pi * (5.0 * s + max(s - 2.0, 0.0))))
    assert np.max(np.abs(freq[t >= 3.5] - 6.0)) < 0.12


def delay_table(delay: float, gain: float, phase_error_deg: float = 0.0) -> dict:
    f = (3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0)
    return {"path_frequency_hz": f, "path_gain": (gain,) * len(f),
            "path_phase_deg": tuple(-360.0 * fi * delay + phase_error_deg for fi in f)}


# A pure delay of 80 ms: 144 deg of lag at 5 Hz, well over a quarter period (a feedback or an
# un-advanced canceller is on the wrong side of +-90 deg).
DELAY_STEPS = 79  # + the 1-sample hold = 80 ms
DELAY = (DELAY_STEPS + 1) * DT
PATH_GAIN = 0.1  # rad per unit command


@pytest.mark.parametrize("phase_error_deg,expected", [(0.0, "cancelled"), (45.0, "cancelled"), (-45.0, "cancelled"),
                                                      (180.0, "not")])
def test_fxlms_lead_cancels_a_known_pure_delay(phase_error_deg: float, expected: str) -> None:
    """A 5 Hz, 1.5 deg disturbance on y = d + 0.1 u(t - 80 ms), default adaptation: with the delay's
    phase in the path table the residual over 4-5 s is below 3 % of the disturbance (measured
    1.1 %), with the phase 45 deg off below 10 % (measured 3.1 % and 3.4 %: filtered-x LMS converges
    while the error is within +-90 deg, the more slowly the larger it is); with the phase 180 deg
    off (the command pushes with the tremor) it does not cancel (measured 474 %)."""
    amp = math.radians(1.5)
    params = TremorCancellerParams(initial_frequency_hz=5.0, u_max=1.0, **delay_table(DELAY, PATH_GAIN, phase_error_deg))
    d = lambda s: amp * math.sin(2 * math.pi * 5.0 * s)  # noqa: E731
    t, y, u, _ = run_loop(params, 5.0, d, delay_steps=DELAY_STEPS, gain=PATH_GAIN, offset=0.0)
    late = t >= 4.0
    ratio = rms(y[late]) / rms([d(s) for s in t[late]])
    print(f"phase error {phase_error_deg} deg: residual / disturbance {ratio:.4f}")
    if expected == "cancelled":
        assert ratio < (0.03 if phase_error_deg == 0.0 else 0.1), ratio
        # the command is the advanced inverse of the disturbance: amplitude |d| / gain
        assert np.max(np.abs(u[late])) == pytest.approx(amp / PATH_GAIN, rel=0.15)
    else:
        assert ratio > 0.9, ratio


def test_balance_scales_the_half_waves() -> None:
    """beta = 0.2: the positive half-wave of the command is 1 - beta, the negative 1 + beta, of the
    cancelling sinusoid's amplitude."""
    amp = math.radians(1.5)
    params = TremorCancellerParams(initial_frequency_hz=5.0, u_max=1.0, balance=0.2, **delay_table(DELAY, PATH_GAIN))
    t, _, u, _ = run_loop(params, 5.0, lambda s: amp * math.sin(2 * math.pi * 5.0 * s), delay_steps=DELAY_STEPS,
                          gain=PATH_GAIN, offset=0.0)
    late = u[t >= 4.0]
    assert late.max() / -late.min() == pytest.approx(0.8 / 1.2, rel=0.05)


def test_slow_posture_changes_are_left_alone() -> None:
    """A 10 deg posture ramp over 2 s and then a hold: the command stays below 0.02 (the band-pass
    keeps the posture out of the canceller)."""
    params = TremorCancellerParams(initial_frequency_hz=5.0)
    ramp = lambda s: math.radians(10.0) * min(s / 2.0, 1.0)  # noqa: E731
    _, _, u, _ = run_loop(params, 4.0, ramp, delay_steps=DELAY_STEPS, gain=PATH_GAIN)
    assert np.max(np.abs(u)) < 0.02


def test_step_is_pure() -> None:
    design = CancellerDesign.from_params(TremorCancellerParams(), DT)
    s0 = initial_state(design, 1.0)
    s1, u1, i1 = canceller_step(design, s0, y=1.01, t=0.001)
    s2, u2, i2 = canceller_step(design, s0, y=1.01, t=0.001)
    assert s0 == initial_state(design, 1.0) and s1 == s2 and u1 == u2 and i1 == i2


def stim_pulse_widths(result) -> tuple[float, float]:
    """(mean over every pulse slot of both channels, 0 where no pulse; mean over delivered pulses), us."""
    ts = result.timeseries
    duration = float(ts["time"].iloc[-1])
    slots, widths = 0, []
    for ch in ("biceps", "triceps"):
        sent = ts[f"stim.{ch}.pulse"].to_numpy().astype(bool)
        widths.append(ts[f"stim.{ch}.pulse_width_us"].to_numpy()[sent])
        slots += int(round(duration * 40.0))
    delivered = np.concatenate(widths)
    return float(delivered.sum() / slots), float(delivered.mean())


def test_stim_protocol_default_meets_the_bar() -> None:
    """The protocol as shipped (default controller, 10 s, seed 1; ~10 s of test time with the no-FES
    twin): measured 96.2 % reduction, 78 us mean pulse width per slot (156 us per delivered pulse).
    Asserted: >= 80 % (the issue's aim; its bar is 60 %) and <= 200 us (40 % of 500 us)."""
    protocol = load_protocol(ROOT / "protocols" / "tremor_postural_elbow_stim.yaml")
    assert protocol.controller.name == "tremor_canceller"
    result = run_protocol(protocol)
    tremor = result.metrics["tremor"]["r_elbow_flex"]
    per_slot, per_pulse = stim_pulse_widths(result)
    print(f"reduction {tremor['reduction_percent']:.1f} %, pulse width {per_slot:.1f} us per slot, "
          f"{per_pulse:.1f} us per pulse")
    assert tremor["reduction_percent"] >= 80.0, tremor
    assert per_slot <= 200.0 and per_pulse <= 500.0, (per_slot, per_pulse)
    freq = result.timeseries["controller.tremor_canceller.frequency_hz.r_elbow_flex"].to_numpy()
    assert abs(freq[-1] - 5.0) < 0.3
