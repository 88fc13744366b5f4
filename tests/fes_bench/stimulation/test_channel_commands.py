"""Controllers that command the electrodes (command kind ``"channel"``; issue 18's stimulated
whole-arm protocol).

References: the stimulator's definitions (``fes_bench/stimulation/stimulator.py`` docstring, step
1: a ``"channel"`` controller gives the channel commands themselves) and the runner's command
kinds (``fes_bench.controllers.base.ControllerContext``); a stimulator fed the same commands as
muscle excitations that every muscle of an electrode shares is the independent reference.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import MappingProxyType
from typing import ClassVar

import numpy as np
import pytest

from fes_bench.controllers import CONTROLLERS, Controller, Observation, ReferenceSample
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol
from fes_bench.stimulation import Stimulator, channel_command_matrix, electrode_reach

ROOT = Path(__file__).resolve().parents[3] / "protocols"
ELECTRODES = ("biceps", "triceps")
COMMANDS = np.array([0.6, 0.25])  # per electrode


class _Constant(Controller):
    """Constant commands; one per electrode when it may command them, else per muscle (the same
    command on every muscle of an electrode, so the weighted mean gives it back exactly)."""

    name: ClassVar[str] = "test_constant_channels"
    description: ClassVar[str] = "test double"
    command_kinds: ClassVar[tuple[str, ...]] = ("channel", "muscle")
    seen: ClassVar[list] = []

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        type(self).seen.append(self.context)
        if self.context.command_kind == "channel":
            return COMMANDS.copy()
        reach = self.context.electrode_reach
        if reach is None:  # no stimulator: nothing to stimulate
            return np.zeros(len(self.context.muscles))
        return np.array([COMMANDS[int(np.argmax(reach[:, m]))] for m in range(reach.shape[1])])


class _MuscleOnly(_Constant):
    name: ClassVar[str] = "test_constant_muscles"
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle",)


@pytest.fixture(scope="module", autouse=True)
def _registered():
    for cls in (_Constant, _MuscleOnly):
        if cls.name not in CONTROLLERS:
            CONTROLLERS.add(cls.name, cls)
    yield


def _run(controller: str, duration: float = 0.3):
    protocol = load_protocol(ROOT / "tremor_postural_elbow_stim.yaml", [f"simulation.duration={duration}"])
    protocol = dataclasses.replace(protocol, controller=dataclasses.replace(
        protocol.controller, name=controller, params=MappingProxyType({}), mapping=MappingProxyType({})))
    return run_protocol(protocol, twin=False), protocol


def test_reach_and_command_matrices() -> None:
    protocol = load_protocol(ROOT / "tremor_postural_arm26_stim.yaml")
    muscles = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")
    reach = electrode_reach(protocol.stimulation, muscles)
    # the triceps_lateral electrode: TRIlat and TRImed whole, 10 % of TRIlong
    np.testing.assert_array_equal(reach[3], [0.1, 1.0, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(channel_command_matrix(protocol.stimulation, muscles), reach / reach.sum(axis=1, keepdims=True))
    s = Stimulator(protocol.stimulation, muscles, np.arange(3) * 1e-3, channel_commands=True)
    np.testing.assert_array_equal(s.command, np.eye(4))


def test_channel_commands_reach_the_stimulator_unchanged() -> None:
    """The pulse widths of a channel-commanding run equal those of a run whose muscle excitations
    share each electrode's command (the weighted mean gives it back exactly), bit for bit; the
    channel run logs each muscle's FES drive ``R^T c`` and its commands per electrode."""
    _Constant.seen.clear()
    channel, protocol = _run(_Constant.name)
    ctx = _Constant.seen[0]
    assert ctx.command_kind == "channel" and ctx.electrodes == ELECTRODES
    reach = electrode_reach(protocol.stimulation, ctx.muscles)
    np.testing.assert_array_equal(ctx.electrode_reach, reach)
    muscle, _ = _run(_MuscleOnly.name)
    assert _MuscleOnly.seen[-1].command_kind == "muscle"
    a, b = channel.timeseries, muscle.timeseries
    for ch in ELECTRODES:
        np.testing.assert_array_equal(a[f"stim.{ch}.pulse_width_us"], b[f"stim.{ch}.pulse_width_us"])
        assert a[f"stim.{ch}.pulse"].sum() > 0
    for m in ctx.muscles:
        np.testing.assert_array_equal(a[f"fes_activation.{m}"], b[f"fes_activation.{m}"])
    np.testing.assert_array_equal(a["q.r_elbow_flex"], b["q.r_elbow_flex"])
    rows = a["time"] > 0.01
    for i, m in enumerate(ctx.muscles):
        np.testing.assert_allclose(a.loc[rows, f"excitation_fes.{m}"], reach[:, i] @ COMMANDS, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a.loc[rows, "command.biceps"], COMMANDS[0])
    assert "command.BIClong" not in a


def test_channel_commands_are_saturated_to_one() -> None:
    """A command above 1 is applied (and logged) as 1, as a muscle excitation is."""
    global COMMANDS
    saved, COMMANDS = COMMANDS, np.array([1.7, -0.2])
    try:
        res, _ = _run(_Constant.name, 0.1)
    finally:
        COMMANDS = saved
    df = res.timeseries
    rows = df["time"] > 0.01
    np.testing.assert_array_equal(df.loc[rows, "command.biceps"], 1.0)
    np.testing.assert_array_equal(df.loc[rows, "command.triceps"], 0.0)
    assert df["stim.triceps.pulse"].sum() == 0


def test_without_a_stimulator_a_channel_capable_controller_commands_muscles() -> None:
    protocol = load_protocol(ROOT / "tremor_postural_elbow.yaml", ["simulation.duration=0.05"])
    assert protocol.stimulation is None
    protocol = dataclasses.replace(protocol, controller=dataclasses.replace(
        protocol.controller, name=_Constant.name, params=MappingProxyType({}), mapping=MappingProxyType({})))
    _Constant.seen.clear()
    run_protocol(protocol, twin=False)
    ctx = _Constant.seen[0]
    assert ctx.command_kind == "muscle" and ctx.electrodes == () and ctx.electrode_reach is None
