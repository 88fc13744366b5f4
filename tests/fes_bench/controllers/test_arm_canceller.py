"""The whole-arm canceller's blocks (``fes_bench.controllers.arm_canceller``).

References: the module docstring's steps 1-6 (``docs/arm_canceller.md``); the WFLC of Riviere,
Rader & Thakor 1998 (frequency locks onto a sinusoid); the filtered-x LMS with the inverse path
(the residual's phasor decays as ``exp(-t / adaptation_time)`` for every joint at once when the
path is right, however coupled it is). Synthetic plants here are phasor plants: the joint
angles' tremor-frequency component is ``Re((D + G C) e^{j phi})`` for the path ``G`` and the
canceller's current phasors ``C``, so convergence is tested apart from the arm.
"""

from __future__ import annotations

import cmath
import dataclasses
import math
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

from fes_bench.controllers.arm_canceller import (ArmCancellerDesign, ArmCancellerParams, ArmCancellerState,
                                                 arm_canceller_step, initial_state, path_matrix)
from fes_bench.controllers.torque_distribution import least_effort_line
from fes_bench.plant.build import build_engine
from fes_bench.run.load import load_protocol
from fes_bench.run.runner import make_controller
from fes_bench.stimulation import electrode_reach

DT = 0.001
R = (math.radians(10.0), math.radians(90.0))
ZERO = (0.0, 0.0)


@pytest.mark.parametrize("change,key", [
    ({"initial_frequency_hz": 20.0}, "initial_frequency_hz"),
    ({"frequency_min_hz": 8.0, "frequency_max_hz": 4.0}, "frequency_max_hz"),
    ({"highpass_hz": 20.0}, "lowpass_hz"),
    ({"lowpass_hz": 600.0}, "lowpass_hz"),
    ({"adaptation_time": 0.0}, "adaptation_time"),
    ({"torque_max": (1.0, 2.0, 3.0)}, "torque_max"),
    ({"torque_max": (0.0,)}, "torque_max"),
    ({"posture_kp": (-1.0,)}, "posture_kp"),
    ({"frequency_weights": (0.0, 0.0)}, "frequency_weights"),
    ({"path_gain": ((1.0, 0.0, 0.0),) * 8}, "path_gain"),
    ({"path_phase_deg": ((0.0,) * 4,) * 3}, "path_phase_deg"),
    ({"path_frequency_hz": (3.0, 2.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)}, "path_frequency_hz"),
    ({"regularization": -1.0}, "regularization"),
    ({"held_activation": (0.1, 0.2)}, "held_activation"),
    ({"held_activation": (0.0, 0.0, 0.0, 1.0, 0.0, 0.0)}, "held_activation"),
    ({"cancel_direction_deg": float("inf")}, "cancel_direction_deg"),
])
def test_bad_parameters_are_named(change: dict, key: str) -> None:
    problems = ArmCancellerParams(**change).problems(2, DT)
    assert key in [k for k, _ in problems], problems
    with pytest.raises(ValueError, match=key):
        ArmCancellerDesign.from_params(ArmCancellerParams(**change), DT, 2)


def test_defaults_are_valid_for_one_and_two_joints() -> None:
    assert ArmCancellerParams().problems(2, DT) == []
    one = ArmCancellerParams(path_gain=((0.004,),) * 8, path_phase_deg=((-130.0,),) * 8)
    assert one.problems(1, DT) == []


def test_a_cancelling_line_needs_two_joints() -> None:
    one = ArmCancellerParams(path_gain=((0.004,),) * 8, path_phase_deg=((-130.0,),) * 8, cancel_direction_deg=72.0)
    assert "cancel_direction_deg" in [k for k, _ in one.problems(1, DT)]


def test_path_matrix_reads_the_table() -> None:
    p = ArmCancellerParams()
    k = p.path_frequency_hz.index(5.0)
    g = path_matrix(p, 5.0, 2).ravel()
    np.testing.assert_allclose(np.abs(g), p.path_gain[k], rtol=1e-12)
    np.testing.assert_allclose(np.degrees(np.angle(g)), (np.array(p.path_phase_deg[k]) + 180.0) % 360.0 - 180.0,
                               atol=1e-9)
    # between two rows: the gain is interpolated linearly
    g45 = np.abs(path_matrix(p, 4.5, 2).ravel())
    np.testing.assert_allclose(g45, 0.5 * (np.array(p.path_gain[k - 1]) + np.array(p.path_gain[k])), rtol=1e-12)


def test_tabulated_inverse_inverts_the_secondary_path() -> None:
    d = ArmCancellerDesign.from_params(ArmCancellerParams(), DT, 2)
    for omega in 2 * math.pi * np.array([3.0, 4.2, 5.0, 7.7, 12.0]):
        s, m = d.path(omega)
        prod = np.array(m).reshape(2, 2) @ np.array(s).reshape(2, 2)
        # regularisation 1e-3 of tr(S^H S)/2: the product is the identity within a few 1e-3
        np.testing.assert_allclose(prod, np.eye(2), atol=0.02)


def test_wflc_locks_onto_the_tremor_frequency() -> None:
    """From 6 Hz, a 5 Hz tremor of Arm26's size (shoulder 0.1 deg, elbow 1 deg) is found within
    2 % in 3 s (frequency_time 1 s); cancelling frozen."""
    p = ArmCancellerParams(start_time=0.0, adaptation_time=1e12)
    d = ArmCancellerDesign.from_params(p, DT, 2)
    st = initial_state(d, R)
    for k in range(3000):
        t = k * DT
        y = (R[0] + 0.0017 * math.sin(2 * math.pi * 5 * t), R[1] + 0.017 * math.sin(2 * math.pi * 5 * t + 1.0))
        st, out = arm_canceller_step(d, st, y=y, r=R, rdot=ZERO, t=t)
    assert abs(out.frequency_hz - 5.0) < 0.1
    assert all(abs(c) < 1e-6 for c in st.c)  # adaptation_time 1e12: frozen


def _phasor_states(d: ArmCancellerDesign, g: np.ndarray, tremor: np.ndarray, steps: int
                   ) -> Iterator[tuple[int, np.ndarray, ArmCancellerState]]:
    """The canceller on the phasor plant ``y = r + Re((D + G C) e^{j phi})``: per sample ``k``, the
    residual phasor ``D + G C`` it measured and its state after the sample."""
    st = initial_state(d, R)
    for k in range(steps):
        residual = tremor + g @ np.array(st.c)
        rot = cmath.exp(1j * st.phase)
        y = tuple(R[i] + (residual[i] * rot).real for i in range(2))
        st, _ = arm_canceller_step(d, st, y=y, r=R, rdot=ZERO, t=k * DT)
        yield k, residual, st


def _phasor_plant(d: ArmCancellerDesign, g: np.ndarray, tremor: np.ndarray, seconds: float,
                  ) -> tuple[np.ndarray, list[float]]:
    """``_phasor_states`` for ``seconds``: the final residual phasor ``D + G C`` and its norm every 0.5 s."""
    norms = []
    for k, residual, st in _phasor_states(d, g, tremor, int(seconds / DT)):
        if k % 500 == 0:
            norms.append(float(np.linalg.norm(residual)))
    return tremor + g @ np.array(st.c), norms


def test_mimo_lms_cancels_a_coupled_tremor_at_both_joints() -> None:
    """Tremor phasors of Arm26's size through the identified 5 Hz path (the band-pass's response
    included, as the canceller sees it): both joints' residuals fall below 3 % of their tremor in
    3 s (adaptation_time 0.25 s: e^-12 in theory; the ripple of the 2 phi terms and the
    posture loop's share leave a little)."""
    p = ArmCancellerParams(start_time=0.0, initial_frequency_hz=5.0, frequency_time=1e9)
    d = ArmCancellerDesign.from_params(p, DT, 2)
    g = np.array(d.path(2 * math.pi * 5.0)[0]).reshape(2, 2)
    tremor = np.array([0.0017 * cmath.exp(0.4j), 0.017 * cmath.exp(-1.1j)])
    final, norms = _phasor_plant(d, g, tremor, 3.0)
    assert abs(final[0]) < 0.03 * abs(tremor[0]), final
    assert abs(final[1]) < 0.03 * abs(tremor[1]), final
    assert norms[2] < norms[0]  # it decays, not only ends small


def test_the_inverse_path_gives_both_joints_one_rate() -> None:
    """With the coupled path inverted, both joints' residuals decay at the one rate
    ``1 / adaptation_time`` (measured after 1 s = 4 time constants: 3.9 % and 4.0 %). Told a
    diagonal path instead (the coupling G_se, G_es dropped), the LMS still converges on this
    plant, but the shoulder, whose tremor is a tenth of the elbow's and mostly comes through the
    coupling, lags: 16 % left after 1 s, four times the coupled design's."""
    true = ArmCancellerParams(start_time=0.0, initial_frequency_hz=5.0, frequency_time=1e9)
    coupled = ArmCancellerDesign.from_params(true, DT, 2)
    g = np.array(coupled.path(2 * math.pi * 5.0)[0]).reshape(2, 2)
    diagonal_gain = tuple((row[0], 1e-9, 1e-9, row[3]) for row in true.path_gain)
    blind = ArmCancellerDesign.from_params(
        ArmCancellerParams(start_time=0.0, initial_frequency_hz=5.0, frequency_time=1e9, path_gain=diagonal_gain),
        DT, 2)
    tremor = np.array([0.0017 * cmath.exp(0.4j), 0.017 * cmath.exp(-1.1j)])
    left = np.abs(_phasor_plant(coupled, g, tremor, 1.0)[0]) / np.abs(tremor)
    left_blind = np.abs(_phasor_plant(blind, g, tremor, 1.0)[0]) / np.abs(tremor)
    assert np.all(left < 0.06) and 0.5 < left[0] / left[1] < 2.0, left
    assert left_blind[0] > 3.0 * left[0], (left_blind, left)


def test_posture_hold_pushes_back_towards_the_reference() -> None:
    """A 3 deg sag of both joints: the posture torque is positive (flexing), grows with the integral
    and saturates at posture_torque_max; no cancelling torque before start_time."""
    p = ArmCancellerParams(start_time=100.0)
    d = ArmCancellerDesign.from_params(p, DT, 2)
    sag = math.radians(3.0)
    y = (R[0] - sag, R[1] - sag)
    st = initial_state(d, y)
    torques = []
    for k in range(20000):
        st, out = arm_canceller_step(d, st, y=y, r=R, rdot=ZERO, t=k * DT)
        torques.append(out.torque_posture)
        assert out.torque_cancel == (0.0, 0.0)
    torques = np.array(torques)
    assert np.all(torques[100] > 0) and np.all(torques[5000] > torques[100])
    # kp e + the saturated integral
    np.testing.assert_allclose(torques[-1], [p.posture_kp[0] * sag + p.posture_torque_max[0]] * 2, rtol=1e-3)


def test_the_cancelling_line_holds_and_reaches_its_optimum() -> None:
    """Restricted to the line ``d`` (``cancel_direction_deg``), with the rank-one path ``S_d d^T``
    of the plant along it (what ``identify_arm_path.py --direction-deg`` measures): the phasors
    stay on the line at every sample (to rounding), and the residual converges to the best a
    torque on the line can do, ``D - S_d (S_d^H D) / |S_d|^2`` (within 2 % of its norm after 3 s;
    adaptation_time 0.25 s). With the full 2x2 path instead, whose updates leave the line, the
    projection still holds the phasors on it."""
    theta = 72.0
    d_line = np.array([math.cos(math.radians(theta)), math.sin(math.radians(theta))])
    full = ArmCancellerDesign.from_params(ArmCancellerParams(start_time=0.0, initial_frequency_hz=5.0), DT, 2)
    g = np.array(full.path(2 * math.pi * 5.0)[0]).reshape(2, 2)  # the plant (band-pass included)
    h = g[0, 0] / path_matrix(ArmCancellerParams(), 5.0, 2)[0, 0]  # the band-pass's response at 5 Hz
    s_d = g @ d_line / h  # the plant along the line, as the table stores it (before the band-pass)
    rank_one = np.outer(s_d, d_line)
    p = ArmCancellerParams(start_time=0.0, initial_frequency_hz=5.0, frequency_time=1e9, cancel_direction_deg=theta,
                           path_frequency_hz=(4.0, 6.0),
                           path_gain=(tuple(np.abs(rank_one).ravel()),) * 2,
                           path_phase_deg=(tuple(np.degrees(np.angle(rank_one)).ravel()),) * 2)
    d = ArmCancellerDesign.from_params(p, DT, 2)
    tremor = np.array([0.0017 * cmath.exp(0.4j), 0.017 * cmath.exp(-1.1j)])
    normal = np.array([-d_line[1], d_line[0]])
    for k, _, st in _phasor_states(d, g, tremor, 3000):
        c = np.array(st.c)
        assert abs(normal @ c) <= 1e-12 * (1.0 + np.abs(c).max()), (k, c)
    final = tremor + g @ np.array(st.c)
    sd = g @ d_line
    best = tremor - sd * (np.vdot(sd, tremor) / np.vdot(sd, sd))
    assert np.linalg.norm(final - best) < 0.02 * np.linalg.norm(tremor), (final, best)
    assert np.linalg.norm(final) < 0.5 * np.linalg.norm(tremor)  # the line cancels most of this tremor
    projected = ArmCancellerDesign.from_params(
        ArmCancellerParams(start_time=0.0, initial_frequency_hz=5.0, frequency_time=1e9, cancel_direction_deg=theta),
        DT, 2)
    free = ArmCancellerDesign.from_params(ArmCancellerParams(start_time=0.0, initial_frequency_hz=5.0,
                                                             frequency_time=1e9), DT, 2)
    for design, on_line in ((projected, True), (free, False)):
        off = 0.0
        for _, _, st in _phasor_states(design, g, tremor, 1000):
            c = np.array(st.c)
            off = max(off, abs(normal @ c) / (1e-30 + np.abs(c).max()))
        assert (off <= 1e-12) if on_line else (off > 0.1), (on_line, off)


def test_electrode_space_torque_matrix() -> None:
    """Commanding electrodes, the distribution's matrix is ``A diag(1 - a_n) R^T``: each electrode
    the torques of the muscles it reaches, scaled by the headroom the patient's own activation
    leaves them (``a = 1 - (1 - a_n)(1 - a_s)``, docs/stimulation.md). Reference: the same
    controller without a stimulator (``A``, one excitation per muscle) and the protocol's reach."""
    path = Path(__file__).resolve().parents[3] / "protocols" / "tremor_postural_arm26_stim.yaml"
    protocol = load_protocol(path, ["simulation.duration=0.01"])
    engine, _ = build_engine(protocol)
    by_electrode = make_controller(protocol, engine)
    by_muscle = make_controller(dataclasses.replace(protocol, stimulation=None), engine)
    assert by_electrode.context.command_kind == "channel" and by_muscle.context.command_kind == "muscle"
    held = dict(zip(("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"),
                    by_electrode.params.held_activation))
    headroom = np.array([1.0 - held[m] for m in engine.muscle_names])
    reach = electrode_reach(protocol.stimulation, engine.muscle_names)
    for q in ((0.17, 1.57), (0.05, 1.75)):
        a = by_muscle.torque_matrix(q)
        np.testing.assert_allclose(by_electrode.torque_matrix(q), (a * headroom) @ reach.T, rtol=1e-12, atol=1e-12)
    # BIClong (held at 0.745) keeps a quarter of its shoulder flexion on its electrode
    a = by_electrode.torque_matrix((0.17, 1.57))
    assert by_electrode.command_names == ("biceps_long", "biceps_short", "triceps_long", "triceps_lateral")
    assert a.shape == (2, 4) and 0 < a[0, 0] < 0.3 * by_muscle.torque_matrix((0.17, 1.57))[0, 3]


@pytest.mark.parametrize("spill,line", [(0.1, 72.0), (0.2, None), (0.3, None)])
def test_what_the_electrodes_can_make(spill: float, line: float | None) -> None:
    """The stimulated protocol's electrodes at its initial posture, the held activations included
    (docs/arm_canceller.md, "Through the stimulator"): with 10 % spill onto the neighbour head the
    least-effort cancelling line is 72 deg (the protocol's ``cancel_direction_deg``); from 20 %
    the electrodes' torques lie within less than a half-plane, and no sinusoidal torque is
    deliverable in both directions."""
    path = Path(__file__).resolve().parents[3] / "protocols" / "tremor_postural_arm26_stim.yaml"
    protocol = load_protocol(path, ["simulation.duration=0.01"])
    neighbour = {"biceps_long": "BICshort", "biceps_short": "BIClong", "triceps_long": "TRImed",
                 "triceps_lateral": "TRIlong"}
    channels = {name: dataclasses.replace(ch, muscles={**ch.muscles, neighbour[name]: spill})
                for name, ch in protocol.stimulation.channels.items()}
    protocol = dataclasses.replace(protocol, stimulation=dataclasses.replace(protocol.stimulation, channels=channels))
    engine, _ = build_engine(protocol)
    controller = make_controller(protocol, engine)
    q0 = protocol.model.initial_posture.radians()
    theta, effort = least_effort_line(controller.torque_matrix([q0[j] for j in controller.context.joints]))
    if line is None:
        assert math.isnan(theta) and effort == math.inf
    else:
        assert theta == line and 0.05 < effort < 0.2, (theta, effort)
        assert protocol.controller.params["cancel_direction_deg"] == line
