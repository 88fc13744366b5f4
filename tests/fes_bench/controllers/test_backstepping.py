"""Backstepping levels 2-3 (``fes_bench.controllers.backstepping``, dissertation sec. 2.4.2).

Reference: OpenSim's Thelen2003Muscle as ported in ``muscles.thelen2003`` (the model the
laws invert) and ``muscles.activation`` (activation dynamics). Every block is checked as
an exact inverse of the forward model at random Arm26 states (geometry from
``arm_models.arm26.MomentArms``, properties from Arm26's .osim), then the two levels
together track desired forces on a plant-side muscle at fixed posture.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_models.arm26 import ARM26_MUSCLES, MomentArms, default_spec
from fes_bench.controllers import backstepping as bs
from muscles import Thelen2003Muscle, Thelen2003Properties
from muscles import thelen2003 as th
from muscles.activation import activation_derivative

DEG = math.pi / 180.0
PROPS = [Thelen2003Properties(name=m, **dict(default_spec().muscle_properties[m])) for m in ARM26_MUSCLES]
MUSCLES = Thelen2003Muscle(PROPS)
P = MUSCLES.params


@pytest.fixture(scope="module")
def states() -> list[tuple[int, float, float]]:
    """(muscle, fiber length, MTU length) near equilibrium over Arm26's workspace."""
    geometry = MomentArms(default_spec())
    rng = np.random.default_rng(11)
    out = []
    for _ in range(60):
        lmt, _ = geometry.at(np.array([rng.uniform(-0.3, 1.6), rng.uniform(0.0, 2.2)]))
        lmt = lmt.copy()
        a = rng.uniform(0.02, 1.0, 6)
        lf = MUSCLES.equilibrium(a, lmt).fiber_length * rng.uniform(0.97, 1.03, 6)
        out += [(i, float(lf[i]), float(lmt[i])) for i in range(6)]
    return out


def test_tendon_curve_inverse_is_exact() -> None:
    for p in P:
        # toe region, then linear region (the slope differs by 2e-5 across the junction at
        # f_se = 0.33, where a central difference would straddle the kink)
        for fse in np.r_[0.0, np.geomspace(1e-6, 0.329, 40), np.linspace(0.331, 1.8, 30)]:
            strain, dstrain = bs.tendon_strain_for_force(p, fse)
            assert th.tendon_force_length(p, 1.0 + strain) == pytest.approx(fse, rel=1e-12, abs=1e-15)
            h = 1e-7  # central difference of the forward curve, O(h^2) ~ 1e-14 relative
            if fse > 1e-5:
                slope = (th.tendon_force_length(p, 1.0 + strain + h) - th.tendon_force_length(p, 1.0 + strain - h)) / (2 * h)
                assert dstrain == pytest.approx(1.0 / slope, rel=1e-6)


def test_desired_fiber_length_inverts_the_tendon(states) -> None:
    rng = np.random.default_rng(12)
    for i, lf, lmt in states:
        p = P[i]
        force = rng.uniform(0.0, 1.2) * p[0]
        ld, dld_df, dld_dlmt, flag = bs.desired_fiber_length(p, force, lmt)
        if flag != bs.FLAG_OK:  # the MTU is too short for this force: fiber at its floor
            assert th.tendon_force(p, 0.5, ld, lmt, 0.0) < force
            continue
        # exact inversion: tendon force at l_d is the desired force (activation is irrelevant)
        assert th.tendon_force(p, 0.5, ld, lmt, 0.0) == pytest.approx(force, rel=1e-10, abs=1e-9)
        h = 1e-6 * p[0]  # central difference: truncation ~(58 h/F0)^2, rounding ~1e-10 relative
        num_f = (bs.desired_fiber_length(p, force + h, lmt)[0] - bs.desired_fiber_length(p, force - h, lmt)[0]) / (2 * h)
        num_l = (bs.desired_fiber_length(p, force, lmt + 1e-7)[0] - bs.desired_fiber_length(p, force, lmt - 1e-7)[0]) / 2e-7
        if force > 2 * h:
            assert dld_df == pytest.approx(num_f, rel=1e-6)
        assert dld_dlmt == pytest.approx(num_l, rel=1e-6)


def test_force_slope_is_the_secant_of_eq_2_35(states) -> None:
    for i, lf, lmt in states[:120]:
        p = P[i]
        force = 0.3 * p[0]
        ld, dld_df, _, flag = bs.desired_fiber_length(p, force, lmt)
        if flag != bs.FLAG_OK:
            continue
        grad = bs.force_length_slope(p, lf, ld, lmt, dld_df)
        f_actual = th.tendon_force(p, 0.5, lf, lmt, 0.0)
        # F(l) = F(l_d) + grad F (l - l_d), exactly
        assert force + grad * (lf - ld) == pytest.approx(f_actual, rel=1e-9, abs=1e-8)
        # at zero error the slope is dF/dl (inverse of dl_d/dF)
        assert bs.force_length_slope(p, ld, ld, lmt, dld_df) == pytest.approx(1.0 / dld_df, rel=1e-12)


def test_desired_activation_gives_the_commanded_fiber_velocity(states) -> None:
    rng = np.random.default_rng(13)
    solved = saturated = 0
    for i, lf, lmt in states:
        p = P[i]
        target_a = rng.uniform(0.01, 1.0)
        v = th.fiber_velocity(p, target_a, lf, lmt, 0.0)  # reachable by construction
        a_d, flag = bs.activation_for_fiber_velocity(p, lf, lmt, v)
        assert 0.01 <= a_d <= 1.0
        if flag == bs.FLAG_OK:
            solved += 1
            # the inverse of eq. 2.37: Psi_1(l, a_d) = v to rounding (velocities ~1 m/s)
            assert th.fiber_velocity(p, a_d, lf, lmt, 0.0) == pytest.approx(v, abs=1e-10)
        else:  # only with a slack tendon, where v(a) rises then falls and [a*, 1] is used
            assert bs._force_balance(p, lf, lmt)[1] < 0.0
            saturated += 1
    assert solved > 0.9 * len(states)


def test_unreachable_velocities_saturate_with_a_flag(states) -> None:
    i, lf, lmt = states[3]
    p = P[i]
    fast_shortening = th.fiber_velocity(p, 1.0, lf, lmt, 0.0) - 0.5
    a_d, flag = bs.activation_for_fiber_velocity(p, lf, lmt, fast_shortening)
    assert (a_d, flag) == (1.0, bs.FLAG_ACTIVATION_HIGH)
    fast_lengthening = th.fiber_velocity(p, 0.01, lf, lmt, 0.0) + 0.5
    a_d, flag = bs.activation_for_fiber_velocity(p, lf, lmt, fast_lengthening)
    assert (a_d, flag) == (0.01, bs.FLAG_ACTIVATION_LOW)


def test_velocity_slope_is_the_secant_of_eq_2_38(states) -> None:
    for i, lf, lmt in states[:60]:
        p = P[i]
        a, a_d = 0.6, 0.35
        grad = bs.velocity_activation_slope(p, lf, lmt, a, a_d)
        v_a, v_d = th.fiber_velocity(p, a, lf, lmt, 0.0), th.fiber_velocity(p, a_d, lf, lmt, 0.0)
        if lf > P[i][th.T_MIN_FIBER_LENGTH]:
            assert v_d + grad * (a - a_d) == pytest.approx(v_a, abs=1e-12)


def test_isometric_force_range(states) -> None:
    lf = np.array([s[1] for s in states[:6]])
    lmt = np.array([s[2] for s in states[:6]])
    lo, hi = np.empty(6), np.empty(6)
    bs.isometric_force_range(P, lf, lo, hi)
    q = MUSCLES.evaluate(np.ones(6), lf, lmt)
    cos = np.cos(q.pennation_angle)
    f0 = P[:, 0]
    np.testing.assert_allclose(hi, f0 * (q.active_force_length_multiplier + q.passive_force_multiplier) * cos, rtol=1e-12)
    np.testing.assert_allclose(lo, f0 * (0.01 * q.active_force_length_multiplier + q.passive_force_multiplier) * cos,
                               rtol=1e-12)


def test_level_laws_compose_as_written(states) -> None:
    # One sample by hand: v* = dl_d/dt - k_l sat(e_l/eps_l), a_d = Psi_1^-1(v*),
    # z = da_d/dt - k_u sat(e_a/eps_a), and u inverts the activation dynamics: da/dt = z.
    law = bs.BacksteppingLaw.create(PROPS, fiber_length_gain=0.02, fiber_length_boundary=2e-4,
                                    activation_gain=10.0, activation_boundary=0.2)
    idx = [states[k] for k in (0, 7, 14, 21, 28, 35)]  # one state of each muscle, in order
    assert [s[0] for s in idx] == list(range(6))
    lf = np.array([s[1] for s in idx])
    lmt = np.array([s[2] for s in idx])
    act = np.full(6, 0.3)
    force_now = MUSCLES.tendon_force(act, lf, lmt)
    force_d = force_now * 1.05
    vmt = np.full(6, 0.01)
    state = bs.BacksteppingState(force_now.copy(), np.full(6, 0.25), True)
    dt = 1e-3
    out, new_state = law.step(state, dt, force_d, lmt, vmt, lf, act, np.zeros(6))
    for k in range(6):
        p = P[k]
        ld, dld_df, dld_dlmt, _ = bs.desired_fiber_length(p, force_d[k], lmt[k])
        ld_dot = dld_df * (force_d[k] - force_now[k]) / dt + dld_dlmt * vmt[k]
        assert out.fiber_length_d[k] == pytest.approx(ld, rel=1e-14)
        assert out.fiber_velocity_d[k] == pytest.approx(ld_dot, rel=1e-12, abs=1e-15)
        e_l = lf[k] - ld
        v_cmd = ld_dot - 0.02 * np.clip(e_l / 2e-4, -1.0, 1.0)
        a_d, flag = bs.activation_for_fiber_velocity(p, lf[k], lmt[k], v_cmd)
        assert out.activation_d[k] == pytest.approx(a_d, rel=1e-14)
        z = (a_d - 0.25) / dt - 10.0 * np.clip((act[k] - a_d) / 0.2, -1.0, 1.0)
        u = out.excitation[k]
        if 0.0 < u < 1.0:  # inside the excitation range the inverse is exact
            assert activation_derivative(p, act[k], u) == pytest.approx(z, rel=1e-12, abs=1e-12)
        else:  # clipped: the requested rate was beyond what u in [0, 1] gives
            assert (z > activation_derivative(p, act[k], 1.0)) if u == 1.0 else (z < activation_derivative(p, act[k], 0.0))
    np.testing.assert_array_equal(new_state.a_d, out.activation_d)
    np.testing.assert_array_equal(new_state.force_d, force_d)


def test_levels_2_3_track_desired_forces_isometrically() -> None:
    # A plant-side muscle set (its own object) at a fixed posture, desired forces 1 Hz sines
    # above every muscle's passive force: levels 2-3 alone must make the tendon force follow.
    geometry = MomentArms(default_spec())
    lmt, _ = geometry.at(np.array([10.0, 60.0]) * DEG)
    lmt = lmt.copy()
    plant = Thelen2003Muscle(PROPS)
    law = bs.BacksteppingLaw.create(PROPS)
    a = np.full(6, 0.05)
    lf = plant.equilibrium(a, lmt).fiber_length.copy()
    f0 = P[:, 0]
    passive = plant.tendon_force(np.full(6, 0.01), plant.equilibrium(np.full(6, 0.01), lmt).fiber_length, lmt)
    base = np.maximum(0.15 * f0, passive + 0.1 * f0)
    state = law.initial_state()
    dt = 1e-3
    worst = np.zeros(6)
    for k in range(1500):
        t = k * dt
        force_d = base + 0.1 * f0 * np.sin(2 * np.pi * t + np.arange(6))
        out, state = law.step(state, dt, force_d, lmt, np.zeros(6), lf, a, np.zeros(6))
        if t >= 0.3:
            worst = np.maximum(worst, np.abs(plant.tendon_force(a, lf, lmt) - force_d) / f0)
        for _ in range(2):
            a = plant.activation_step(a, out.excitation, dt / 2)
            lf = plant.fiber_step(a, lf, lmt, np.zeros(6), dt / 2)
    # after 0.3 s within 1 % of F0 at every sample (measured ~0.1 %): a sampled loop with
    # activation lag follows a 1 Hz, 10 %-of-F0 sine closely but not exactly
    assert np.all(worst < 0.01), worst


def test_bad_gains_are_named() -> None:
    with pytest.raises(ValueError, match="fiber_length_boundary"):
        bs.BacksteppingLaw.create(PROPS, fiber_length_boundary=0.0)
    with pytest.raises(ValueError, match="activation_gain.*6 values"):
        bs.BacksteppingLaw.create(PROPS, activation_gain=[1.0, 2.0])
    with pytest.raises(ValueError, match="cross_coupling"):
        bs.BacksteppingLaw.create(PROPS, cross_coupling=-1.0)
