"""FES tremor suppression with the predictor controller (its ``predictor`` protocol variants).

References: the bars of issue 6 (postural elbow, 5 Hz: 3-12 Hz band power of the elbow angle
reduced >= 60 % against the no-FES twin, mean FES excitation <= 0.3 on every muscle, mean
posture within 2 deg of 90 deg; kinetic elbow: reduction >= 50 %, voluntary trajectory RMS
error <= 3 deg); metric definitions in docs/metrics.md (``fes_bench.drives.tremor``), the no-FES twin
simulated by the runner. The controller sees only the measured angle (1 kHz, 0.05 deg noise).

Runs are shortened to 6 s (analysis window 1-6 s) and the patient's holding excitations are
sampled at 0.5 Hz instead of 20 Hz: the postural target is constant, so the feed-forward is
the same (the kinetic protocol's 0.2 Hz target at 2 Hz: PID figures change by < 0.1 %).

Figures of the full 10 s protocols (docs/tremor.md, on the Arm26 wraps fitted to OpenSim):
* postural, 5 Hz: predictor 96.3 % (PID baseline 66.1 %, section-5.9 predictor 92.0 % but mean
  FES 0.74), mean FES <= 0.093, posture 90.01 deg, 12-100 Hz power 0.0061 deg^2 (no FES 0.0013);
* sweep 3-10 Hz: predictor 87-99 %, PID 96 % at 3 Hz down to -253 % at 10 Hz;
* kinetic: predictor 95.6 %, voluntary RMS error 0.47 deg (PID 60.2 %, 1.11 deg).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fes_bench.run.load import load_protocol
from fes_bench.analysis.metrics import band_power
from fes_bench.run.runner import RunResult
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
ELBOW = "r_elbow_flex"
SHORT = ["simulation.duration=6.0", "voluntary.hold_samples_hz=0.5"]


def run(name: str, variant: str, sets: list[str] = ()) -> RunResult:
    return run_protocol(load_protocol(ROOT / "protocols" / f"{name}.yaml", SHORT + list(sets), variant))


@pytest.fixture(scope="module")
def postural() -> RunResult:
    return run("tremor_postural_elbow", "predictor")


def test_postural_tremor_bars(postural: RunResult) -> None:
    tremor = postural.metrics["tremor"]
    assert tremor[ELBOW]["reduction_percent"] >= 60.0
    assert abs(tremor[ELBOW]["mean_angle_deg"] - 90.0) <= 2.0
    assert set(tremor["fes"]) == {"TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"}
    for muscle, fes in tremor["fes"].items():
        assert fes["mean_excitation"] <= 0.3, muscle


def test_no_ringing_beyond_the_tremor_band(postural: RunResult) -> None:
    """A loop pushed to its stability limit rings at 15-20 Hz, outside the 3-12 Hz metric (a PID
    with kd = 0.45 s/rad reaches 96.5 % in band with 160 times the no-FES power above 12 Hz).
    The tuned predictor stays within 10 times the no-FES power there (measured 4.5 times)."""
    twin = postural.companions["no_fes"].timeseries
    t = postural.timeseries["time"].to_numpy()
    window = t >= postural.metrics["tremor"]["analysis_start_s"]
    fs = 1.0 / (t[1] - t[0])

    def high(df) -> float:
        return band_power(np.degrees(df[f"q.{ELBOW}"].to_numpy()[window]), fs, (12.0, 100.0))[0]

    assert high(postural.timeseries) <= 10.0 * high(twin)


def test_predictor_beats_the_pid_baseline(postural: RunResult) -> None:
    pid = run("tremor_postural_elbow", "pid")
    assert postural.metrics["tremor"][ELBOW]["reduction_percent"] > pid.metrics["tremor"][ELBOW]["reduction_percent"] + 20.0


def test_section_5_9_parameters_blow_the_effort_bar() -> None:
    """k_C = 100 and the slow Lambda of section 5.9 suppress the tremor by chattering: the
    command is bang-bang, the extensors' mean FES excitation is above the 0.3 bar."""
    res = run("tremor_postural_elbow", "predictor_5_9")
    fes = res.metrics["tremor"]["fes"]
    assert max(f["mean_excitation"] for f in fes.values()) > 0.3


@pytest.mark.parametrize("frequency_hz", [3.0, 9.0])
def test_suppression_across_tremor_frequencies(frequency_hz: float) -> None:
    """Not tuned to 5 Hz: >= 60 % at 3 and 9 Hz too (full runs: 99.2 % and 92.3 %), where the
    PID baseline's gains amplify a 9 Hz tremor (full run: -59 %)."""
    res = run("tremor_postural_elbow", "predictor", [f"tremor.oscillatory_drive.frequency_hz={frequency_hz}"])
    assert res.metrics["tremor"][ELBOW]["reduction_percent"] >= 60.0


def test_kinetic_tremor_bars() -> None:
    res = run("tremor_kinetic_elbow", "predictor", ["voluntary.hold_samples_hz=2.0"])
    block = res.metrics["tremor"][ELBOW]
    assert block["reduction_percent"] >= 50.0
    assert block["voluntary_rms_error_deg"] <= 3.0
    for muscle, fes in res.metrics["tremor"]["fes"].items():
        assert fes["mean_excitation"] <= 0.3, muscle


def test_whole_arm_scores_every_free_joint() -> None:
    """With FES on the elbow only, the shoulder is scored too (a controller on one joint can
    shake the other): both joints carry band power and the no-FES comparison. Bars as the
    postural elbow's for the controlled joint (full run: elbow 81.9 %, shoulder -393 % of a
    0.0075 deg^2 tremor, docs/tremor.md)."""
    res = run("tremor_postural_arm26", "predictor")
    tremor = res.metrics["tremor"]
    for joint in ("r_shoulder_elev", ELBOW):
        assert tremor[joint]["no_fes_band_power_deg2"] > 0.0, joint
        assert tremor[joint]["reduction_percent"] is not None, joint
    assert tremor[ELBOW]["reduction_percent"] >= 60.0
    assert abs(tremor[ELBOW]["mean_angle_deg"] - 90.0) <= 2.0


# ---------------------------------------------------------------------------------------------
# Whole-arm suppression with the arm_canceller (issue 18; docs/arm_canceller.md, docs/tremor.md).
# Full 10 s protocols: the posture bar is a mean over the 1-10 s window.
# ---------------------------------------------------------------------------------------------

SHOULDER = "r_shoulder_elev"
ARM_JOINTS = (SHOULDER, ELBOW)


@pytest.fixture(scope="module")
def arm_postural() -> RunResult:
    return run_protocol(load_protocol(ROOT / "protocols" / "tremor_postural_arm26.yaml"))


@pytest.fixture(scope="module")
def arm_kinetic() -> RunResult:
    return run_protocol(load_protocol(ROOT / "protocols" / "tremor_kinetic_arm26.yaml"))


def _power_12_30(result: RunResult, joint: str, twin: bool) -> float:
    df = (result.companions["no_fes"] if twin else result).timeseries
    t = df["time"].to_numpy()
    window = t >= result.metrics["tremor"]["analysis_start_s"]
    return band_power(np.degrees(df[f"q.{joint}"].to_numpy()[window]), 1.0 / (t[1] - t[0]), (12.0, 30.0))[0]


def test_whole_arm_postural_bars(arm_postural: RunResult) -> None:
    """Issue 18 bar 1: elbow >= 90 % and shoulder >= 50 % against the no-FES twin, neither joint's
    12-30 Hz power above 2x the twin's, the shoulder's mean within 1 deg of its 10 deg posture,
    every muscle's mean FES <= 0.3 (measured: shoulder 83.5 %, elbow 95.4 %, 12-30 Hz 1.6x / 0.8x
    the twin's, 9.82 deg, 0.165)."""
    tremor = arm_postural.metrics["tremor"]
    assert tremor[ELBOW]["reduction_percent"] >= 90.0
    assert tremor[SHOULDER]["reduction_percent"] >= 50.0
    for joint in ARM_JOINTS:
        assert _power_12_30(arm_postural, joint, False) <= 2.0 * _power_12_30(arm_postural, joint, True), joint
    assert abs(tremor[SHOULDER]["mean_angle_deg"] - 10.0) <= 1.0
    assert abs(tremor[ELBOW]["mean_angle_deg"] - 90.0) <= 2.0
    for muscle, fes in tremor["fes"].items():
        assert fes["mean_excitation"] <= 0.3, muscle


def test_whole_arm_canceller_beats_the_elbow_predictor_at_the_shoulder(arm_postural: RunResult) -> None:
    """The elbow predictor (the former default) makes the shoulder worse than no FES (-393 %); the
    canceller calms it (docs/tremor.md)."""
    predictor = run_protocol(load_protocol(ROOT / "protocols" / "tremor_postural_arm26.yaml", SHORT[:1], "predictor"))
    assert predictor.metrics["tremor"][SHOULDER]["reduction_percent"] < 0.0
    assert arm_postural.metrics["tremor"][SHOULDER]["reduction_percent"] > 50.0


def test_whole_arm_kinetic_bars(arm_kinetic: RunResult) -> None:
    """Issue 18 bar 2: both joints >= 70 % while both move, voluntary tracking RMS <= 3 deg per
    joint (measured 84.4 % and 96.5 %, 1.60 and 2.09 deg; no FES tracks at 4.97 and 15.8 deg),
    every muscle's mean FES <= 0.3 (0.153)."""
    tremor = arm_kinetic.metrics["tremor"]
    twin = arm_kinetic.companions["no_fes"].metrics["tremor"]
    for joint in ARM_JOINTS:
        assert tremor[joint]["reduction_percent"] >= 70.0, joint
        assert tremor[joint]["voluntary_rms_error_deg"] <= 3.0, joint
        assert tremor[joint]["voluntary_rms_error_deg"] < twin[joint]["voluntary_rms_error_deg"], joint
    for muscle, fes in tremor["fes"].items():
        assert fes["mean_excitation"] <= 0.3, muscle


# ---------------------------------------------------------------------------------------------
# Whole-arm suppression through the stimulator (issue 18's last item; docs/arm_canceller.md,
# "Through the stimulator"): the arm canceller commands four selective electrodes.
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm_stimulated() -> RunResult:
    return run_protocol(load_protocol(ROOT / "protocols" / "tremor_postural_arm26_stim.yaml"))


def test_whole_arm_stimulated_bars(arm_stimulated: RunResult) -> None:
    """Bar 1 through the stimulator, lowered only where the physics forces it: elbow >= 90 %,
    shoulder >= 50 %, 12-30 Hz <= 2x the twin's, mean FES <= 0.3 as without a stimulator
    (measured 93.3 %, 79.9 %, 1.18x / 1.28x, 0.276); the shoulder's mean within 1 deg of the
    twin's (4.93 against 5.25 deg) instead of the 10 deg posture: the patient holds it with BIClong
    at 0.75, so its electrode keeps a quarter of its effect, and lifting it cost a mean FES of
    0.97 (docs)."""
    tremor = arm_stimulated.metrics["tremor"]
    twin = arm_stimulated.companions["no_fes"].metrics["tremor"]
    assert tremor[ELBOW]["reduction_percent"] >= 90.0
    assert tremor[SHOULDER]["reduction_percent"] >= 50.0
    for joint in ARM_JOINTS:
        assert _power_12_30(arm_stimulated, joint, False) <= 2.0 * _power_12_30(arm_stimulated, joint, True), joint
        assert abs(tremor[joint]["mean_angle_deg"] - twin[joint]["mean_angle_deg"]) <= 1.0, joint
    for muscle, fes in tremor["fes"].items():
        assert fes["mean_excitation"] <= 0.3, muscle
    # every pulse went through the electrodes: the stimulator's channels, not the muscles, were commanded
    df = arm_stimulated.timeseries
    assert [c for c in df.columns if c.startswith("command.")] == [
        f"command.{ch}" for ch in ("biceps_long", "biceps_short", "triceps_long", "triceps_lateral")]
    assert df["stim.biceps_long.pulse"].sum() > 0 and df["stim.triceps_lateral.pulse"].sum() > 0


def test_whole_arm_stimulated_needs_the_cancelling_line(arm_stimulated: RunResult) -> None:
    """With one phasor per joint (variant ``joints``) the canceller asks the electrodes for torque
    directions they make only at several times the line's effort: the shoulder ends worse than
    without FES (measured -466 %, mean FES 0.60) where the line calms it (79.9 %)."""
    joints = run_protocol(load_protocol(ROOT / "protocols" / "tremor_postural_arm26_stim.yaml", variant="joints"))
    assert joints.metrics["tremor"][SHOULDER]["reduction_percent"] < 0.0
    assert arm_stimulated.metrics["tremor"][SHOULDER]["reduction_percent"] > 50.0
