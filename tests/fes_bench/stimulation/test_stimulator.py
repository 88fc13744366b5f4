"""The stimulation layer (issue 16): channel commands, pulse values, exact delayed pulses, the
coupling to the Hill muscles, and stimulation off changing nothing.

References: the stimulator's definitions (``fes_bench/stimulation/stimulator.py`` docstring,
``docs/stimulation.md``); the standalone models of ``muscles.stimulation`` (themselves checked
against cocofest in ``tests/muscles``) as the reference the stimulator must reproduce.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

from fes_bench.plant.engine import total_activation
from fes_bench.protocol.stimulation import ChannelConfig, IntensityRange, StimulationConfig, stimulation_problems
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol
from fes_bench.stimulation import Stimulator, channel_command_matrix
from muscles.stimulation import get_stimulation_model
from muscles.stimulation.base import run_packed

ROOT = Path(__file__).resolve().parents[3] / "protocols"
MUSCLES = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")


def _config(**kw) -> StimulationConfig:
    base = dict(
        model="ding2007", fatigue=False, frequency_hz=40.0, delay_ms=20.0,
        pulse_width_us=IntensityRange(max=500.0, threshold=0.0, resolution=0.0), inverse_recruitment=False,
        channels=MappingProxyType({
            "biceps": ChannelConfig(MappingProxyType({"BIClong": 1.0, "BICshort": 1.0, "BRA": 0.3})),
            "triceps": ChannelConfig(MappingProxyType({"TRIlong": 1.0, "TRIlat": 1.0, "TRImed": 1.0})),
        }),
    )
    base.update(kw)
    cfg = StimulationConfig(**base)
    problems, params = stimulation_problems(cfg, 0.001)
    assert not problems, problems
    return dataclasses.replace(cfg, params=MappingProxyType(params))


def test_channel_command_is_the_weighted_mean_of_its_muscles() -> None:
    c = channel_command_matrix(_config(), MUSCLES)
    np.testing.assert_allclose(c.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    u = np.array([0.2, 0.2, 0.2, 0.7, 0.7, 0.7])  # every muscle of an electrode alike
    np.testing.assert_allclose(c @ u, [0.7, 0.2], rtol=0, atol=1e-15)
    u = np.array([0, 0, 0, 0, 0, 1.0])  # BRA only: the biceps electrode's weight on BRA is 0.3 of 2.3
    np.testing.assert_allclose(c @ u, [0.3 / 2.3, 0.0], rtol=0, atol=1e-15)


def test_linear_values_respect_threshold_range_and_resolution() -> None:
    cfg = _config(pulse_width_us=IntensityRange(max=500.0, threshold=150.0, resolution=10.0))
    s = Stimulator(cfg, MUSCLES, np.arange(11) * 0.001)
    for cmd, want in ((0.0, 0.0), (1e-6, 150.0), (0.52, 330.0), (1.0, 500.0), (0.51, 330.0), (0.12, 190.0)):
        fes = np.array([0, 0, 0, cmd, cmd, cmd])
        assert s.channel_values(fes)[0] == pytest.approx(want, abs=1e-9), cmd


def test_inverse_recruitment_gives_the_commanded_steady_force() -> None:
    """At a steady 40 Hz train, the pulse width for a command c yields a mean force of c F_tet
    (within the 1 us quantisation of a 1001-point table: < 1 % of F_tet)."""
    cfg = _config(inverse_recruitment=True)
    s = Stimulator(cfg, MUSCLES, np.arange(3) * 0.001)
    model = get_stimulation_model("ding2007")()
    widths = np.array([s.channel_values(np.full(6, c))[0] for c in (0.1, 0.3, 0.5)])
    assert np.all(np.diff(widths) > 0)
    for c, w in zip((0.1, 0.3, 0.5), widths):
        direct = float(np.asarray(model.intensity_for_force(c, 40.0)).ravel()[0]) * 1e6
        assert w == pytest.approx(direct, abs=0.5)


def test_pulses_act_at_their_exact_delayed_times() -> None:
    """The stimulator's pair response equals the standalone model driven by pulses at
    i / f + delay (not rounded to the 1 ms step): same integrator, so agreement to round-off of
    the sub-step split (< 1e-6 of F_tet)."""
    delay_ms = 17.3  # off the step grid on purpose
    cfg = _config(delay_ms=delay_ms, channels=MappingProxyType({"b": ChannelConfig(MappingProxyType({"BRA": 1.0}))}))
    t = np.arange(301) * 0.001
    s = Stimulator(cfg, MUSCLES, t)
    fes = np.zeros(6)
    fes[5] = 1.0
    for k in range(300):
        s.advance(k, 1, k + 2 if k == 299 else k + 1, fes)
    model = s.model
    times = np.arange(0, 0.3, 1 / 40.0) + delay_ms * 1e-3
    times = times[times < t[-1]]
    _, states = run_packed(model.kind, model.params.packed, model.initial_state(1), t0=0.0, sample_times=t[1:],
                           pulse_times=times, pulse_values=np.full(times.size, 500e-6), fatigue=False,
                           max_step=5e-4, n_rows=len(model.state_rows))
    ref = np.r_[0.0, np.array([model.force(x)[0] for x in states]) / s.f_tet[0]]
    np.testing.assert_allclose(s.activation[:, 5], ref, rtol=0, atol=1e-6)
    # the first delivered pulse is 17.3 ms late: no force before it, force right after it
    assert np.all(s.activation[t <= delay_ms * 1e-3, 5] == 0.0) and s.activation[19, 5] > 0.0
    # the sent pulse is logged at its emission row (every 25 ms), with its width
    assert np.flatnonzero(s.pulse[:, 0]).tolist() == list(range(0, 300, 25))
    assert np.all(s.value[:, 0] == 500.0)


def test_spill_over_weights_the_neighbour_and_fatigue_is_tracked() -> None:
    cfg = _config(fatigue=True)
    t = np.arange(2001) * 0.001
    s = Stimulator(cfg, MUSCLES, t)
    fes = np.array([0, 0, 0, 0.8, 0.8, 0.8])
    s.advance(0, 2000, 2001, fes)
    bic, bra = s.activation[:, 3], s.activation[:, 5]
    np.testing.assert_allclose(bra, 0.3 * bic, rtol=0, atol=1e-15)  # one pair each, same train
    assert bic.max() > 0.3 and np.all(s.activation[:, :3] == 0.0)
    assert s.fatigue[-1, 3] < 1.0 and s.fatigue[-1, 3] == s.fatigue[-1, 5]
    assert np.all(s.fatigue[:, :3] == 1.0)  # the triceps was never stimulated


@pytest.mark.parametrize("neural", np.linspace(0, 1, 11))
def test_total_activation_never_exceeds_one(neural) -> None:
    stimulated = np.linspace(0, 1, 101)
    total = np.array([total_activation(neural, s) for s in stimulated])
    assert np.all(total <= 1.0) and np.all(total >= max(neural, 0.0) - 1e-15)
    assert total_activation(neural, 0.0) == neural  # exact: stimulation off changes nothing
    assert total_activation(0.0, 0.37) == 0.37


def test_a_saturating_run_keeps_every_activation_at_most_one() -> None:
    """Full voluntary drive (baseline 1) plus full FES through the stimulator."""
    p = load_protocol(ROOT / "tremor_postural_elbow_stim.yaml",
                      ["simulation.duration=0.5", "excitation.baseline=1.0",
                       "controller.params.k_c=100.0", "reference.r_elbow_flex.signal={constant: {value: 150.0}}"],
                      "predictor")
    r = run_protocol(p, twin=False)
    act = r.timeseries[[f"activation.{m}" for m in MUSCLES]].to_numpy()
    fes = r.timeseries[[f"fes_activation.{m}" for m in MUSCLES]].to_numpy()
    assert fes.max() > 0.3  # the stimulator did act
    assert act.max() <= 1.0


def test_stimulation_off_changes_nothing_bit_for_bit() -> None:
    """A stimulator that no controller commands sends no pulse: the run equals the same protocol
    without a stimulation block, bit for bit (``total_activation(a, 0) == a``)."""
    sets = ["simulation.duration=0.4"]
    with_stim = run_protocol(load_protocol(ROOT / "tremor_postural_elbow_stim.yaml", sets, "none"), twin=False)
    without = run_protocol(load_protocol(ROOT / "tremor_postural_elbow.yaml", sets, "none"), twin=False)
    a, b = with_stim.timeseries, without.timeseries
    shared = [c for c in b.columns]
    assert set(shared) <= set(a.columns)
    for c in shared:
        assert np.array_equal(a[c].to_numpy(), b[c].to_numpy()), c
    assert a["stim.biceps.pulse"].sum() == 0 and (a["fes_activation.BRA"] == 0).all()
