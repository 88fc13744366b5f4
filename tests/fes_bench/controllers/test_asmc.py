"""ASMC (``fes_bench.controllers.asmc``, dissertation Theorem 2.2.1, eqs. 2.4, 2.10-2.11, 2.17).

References: the equations themselves on hand-checkable cases; section 2.2.3's simulation
(Table 2.1 physical arm under the nominal-model controller, C = diag(7, 7),
P_alpha = P_beta = 100, eps = 1 deg, shoulder 30 + 20 sin(0.5 t) deg, elbow
70 + 30 sin(t) deg: "converges after 1.5 s"), run with SciPy's ``solve_ivp`` between
1 kHz zero-order-hold samples; and the full chain on the muscle-driven test arm of
``asmc_test_plant`` (Arm26 muscles and geometry on Table 2.1's arm).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from asmc_test_plant import ARM26_JOINTS, ARM26_MUSCLES, MuscleArmPlant, feasible_reference, muscle_context, \
    run_closed_loop, sine_reference
from fes_bench.controllers import two_link
from fes_bench.controllers.asmc import (
    AsmcController,
    AsmcGains,
    AsmcState,
    AsmcTorqueController,
    adapt_kernel,
    asmc_kernel,
    asmc_step,
    disturbance_update,
    saturation,
    sliding_variable,
)
from fes_bench.controllers.backstepping import BacksteppingState, isometric_force_range
from fes_bench.controllers.base import CONTROLLERS, OBSERVES_FULL_STATE, ControllerContext, Observation, \
    ReferenceSample

DEG = math.pi / 180.0


def torque_context(joints=ARM26_JOINTS) -> ControllerContext:
    return ControllerContext(joints=tuple(joints), muscles=(), sample_time=1e-3, command_kind="joint")


# ----------------------------------------------------------------------------- the law
def test_sliding_variable_and_saturation() -> None:
    s = sliding_variable(np.array([0.1, -0.2]), np.array([0.3, 0.4]), np.array([2.0, 5.0]))
    np.testing.assert_allclose(s, [0.5, -0.6], rtol=1e-15)  # s = de + C e
    np.testing.assert_allclose(saturation(np.array([0.05, -0.6, 3.0]), np.array([0.1, 0.1, 0.1])), [0.5, -1.0, 1.0])


def test_conventional_law_without_big_k() -> None:
    # K_hat = 0: u = -g^-1 (f - r'' + C de + sat(s/Phi) k_hat)   (eq. 2.6 with sat)
    f, g = np.array([1.0, -2.0]), np.array([[2.0, 0.5], [0.5, 4.0]])
    e, ed, rdd = np.array([0.01, -0.3]), np.array([0.2, 0.1]), np.array([0.5, 0.0])
    c, phi, k = np.array([3.0, 11.0]), np.array([0.1, 0.2]), np.array([4.0, 6.0])
    u, s, fallback = asmc_kernel(f, g, e, ed, rdd, c, phi, k, np.zeros((2, 2)), np.array([1.0, -1.0]))
    s_hand = ed + c * e  # (0.23, -3.2)
    sat = np.array([1.0, -1.0])
    np.testing.assert_allclose(s, s_hand, rtol=1e-15)
    np.testing.assert_allclose(u, -np.linalg.solve(g, f - rdd + c * ed + sat * k), rtol=1e-13)
    assert not fallback


def test_eq_2_10_holds_and_nominal_sliding_dynamics() -> None:
    # With a consistent sign prediction, u of eq. 2.17 solves the implicit eq. 2.10,
    # g u = -(f - r'' + C de + S k_hat) - S K_hat |u|, so on the nominal plant
    # ds/dt = f + g u - r'' + C de = -S (k_hat + K_hat |u|)   (eq. 2.12 with zero mismatch).
    p = two_link.TABLE_2_1_NOMINAL
    q, qd = np.array([0.5, 1.2]), np.array([0.2, -0.4])
    f, g = two_link.drift_and_gain(p, q, qd)
    e, ed, rdd = np.array([0.02, -0.01]), np.array([0.1, 0.3]), np.array([0.4, -1.0])
    c, phi, k = np.array([7.0, 7.0]), np.array([7.0, 7.0]) * DEG, np.array([5.0, 8.0])
    big_k = np.array([[0.3, 0.1], [0.2, 0.4]])
    u0, _, _ = asmc_kernel(f, g, e, ed, rdd, c, phi, k, np.zeros((2, 2)), np.zeros(2))
    u, s, fallback = asmc_kernel(f, g, e, ed, rdd, c, phi, k, big_k, u0)  # sgn(u) predicted from u0
    assert not fallback and np.all(np.sign(u) == np.sign(u0))
    sat = np.clip(s / phi, -1.0, 1.0)
    np.testing.assert_allclose(g @ u, -(f - rdd + c * ed + sat * k) - sat * (big_k @ np.abs(u)), rtol=1e-12)
    sdot = f + g @ u - rdd + c * ed
    np.testing.assert_allclose(sdot, -sat * (k + big_k @ np.abs(u)), rtol=1e-12, atol=1e-12)


def test_no_solution_falls_back_to_conventional_law() -> None:
    # Scalar g u - K|u| = -v with K > g and v < 0 has no solution: the K_hat term is dropped.
    f, g = np.array([-3.0]), np.array([[1.0]])
    e, ed, rdd = np.array([-0.5]), np.array([0.0]), np.array([0.0])
    c, phi, k = np.array([1.0]), np.array([0.1]), np.array([0.0])  # s = -0.5, sat = -1, v = -3
    u, _, fallback = asmc_kernel(f, g, e, ed, rdd, c, phi, k, np.array([[2.0]]), np.array([1.0]))
    assert fallback
    np.testing.assert_allclose(u, [3.0], rtol=1e-15)  # -g^-1 v


def test_adaptation_step_and_dead_zone() -> None:
    s, u = np.array([0.5, 0.01]), np.array([2.0, -3.0])
    phi = np.array([0.1, 0.1])
    k, big = np.array([1.0, 1.0]), np.zeros((2, 2))
    lo, hi, blo, bhi = np.zeros(2), np.full(2, 100.0), np.zeros((2, 2)), np.full((2, 2), 100.0)
    # dead zone: |s| - Phi outside the layer, nothing inside (joint 2)
    k1, big1 = adapt_kernel(s, u, phi, np.array([10.0, 10.0]), np.array([20.0, 20.0]), k, big, lo, hi, blo, bhi, True, 1e-3)
    np.testing.assert_allclose(k1, [1.0 + 1e-3 * 10.0 * 0.4, 1.0], rtol=1e-15)
    np.testing.assert_allclose(big1, [[1e-3 * 20.0 * 0.4 * 2.0, 1e-3 * 20.0 * 0.4 * 3.0], [0.0, 0.0]], rtol=1e-15)
    # literal eq. 2.11: P |s| dt and P |s| |u|' dt
    k2, big2 = adapt_kernel(s, u, phi, np.array([10.0, 10.0]), np.array([20.0, 20.0]), k, big, lo, hi, blo, bhi, False, 1e-3)
    np.testing.assert_allclose(k2, 1.0 + 1e-3 * 10.0 * np.abs(s), rtol=1e-15)
    np.testing.assert_allclose(big2, 1e-3 * 20.0 * np.outer(np.abs(s), np.abs(u)), rtol=1e-15)


def test_projection_keeps_gains_in_bounds() -> None:
    gains = AsmcGains.create(2, c=7.0, p_alpha=1e4, p_beta=1e4, error_boundary=DEG, k_max=[3.0, 5.0],
                             big_k_max=[[0.2, 0.1], [0.1, 0.3]], k_min=0.5)
    state = gains.project(AsmcState(np.zeros(2), np.full((2, 2), 9.0), np.zeros(2)))
    np.testing.assert_array_equal(state.k_hat, [0.5, 0.5])  # raised to k_min
    np.testing.assert_array_equal(state.big_k_hat, gains.big_k_max)
    p = two_link.TABLE_2_1_NOMINAL
    rng = np.random.default_rng(5)
    for _ in range(500):  # huge errors and rates: the gains would run away without Proj
        q, qd = rng.uniform(-1, 2, 2), rng.uniform(-5, 5, 2)
        f, g = two_link.drift_and_gain(p, q, qd)
        out = asmc_step(gains, state, f, g, rng.normal(size=2), rng.normal(size=2) * 10, rng.normal(size=2), 1e-3)
        state = out.state
        assert np.all(state.k_hat >= 0.5) and np.all(state.k_hat <= [3.0, 5.0])
        assert np.all(state.big_k_hat >= 0.0) and np.all(state.big_k_hat <= gains.big_k_max)
    np.testing.assert_array_equal(state.k_hat, [3.0, 5.0])  # and they did reach the bounds


def test_disturbance_estimate_integrates_the_whole_switching_term() -> None:
    # w = r'' - d_hat - C de - f - g u is what eq. 2.17 applies beyond the nominal feedback:
    # sat(s/Phi) (k_hat + K_hat |u|) when the sign pattern is consistent.
    f, g = np.array([1.0, -2.0]), np.array([[2.0, 0.5], [0.5, 4.0]])
    e, ed, rdd = np.array([0.001, -0.002]), np.array([0.002, 0.01]), np.array([0.5, 0.3])
    c, phi, k = np.array([3.0, 11.0]), np.array([0.01, 0.05]), np.array([4.0, 6.0])
    big = np.array([[0.2, 0.1], [0.05, 0.3]])
    d_hat, omega, dt = np.array([0.7, -0.4]), np.array([5.0, 2.0]), 1e-3
    u, s, fallback = asmc_kernel(f, g, e, ed, rdd - d_hat, c, phi, k, big, np.array([-1.0, -1.0]))
    assert not fallback
    sat = np.clip(s / phi, -1.0, 1.0)
    assert 0.0 < np.abs(sat).min() and np.abs(sat).max() < 1.0  # inside the layer: a non-trivial S
    w = sat * (k + big @ np.abs(u))
    d_new = disturbance_update(f, g, ed, rdd, c, u, d_hat, omega, np.full(2, 20.0), dt)
    np.testing.assert_allclose(d_new, d_hat + dt * omega * w, rtol=1e-12)
    # bandwidth 0 leaves it alone; the bound clips it
    np.testing.assert_array_equal(disturbance_update(f, g, ed, rdd, c, u, d_hat, np.zeros(2), np.full(2, 20.0), dt), d_hat)
    np.testing.assert_allclose(disturbance_update(f, g, ed, rdd, c, u, d_hat, np.full(2, 1e6), np.full(2, 0.5), dt),
                               np.sign(w) * 0.5)


def test_reaching_rate_adds_a_proportional_term_outside_the_estimate() -> None:
    # q > 0: u = -g^-1 (f - r'' + q s + C de + sat(s/Phi) k_hat) (Gao and Hung 1993's constant
    # plus proportional reaching law ds/dt = -q s - k sat(s/Phi) on the nominal model); the
    # disturbance estimate integrates only the switching term, not q s.
    f, g = np.array([1.0, -2.0]), np.array([[2.0, 0.5], [0.5, 4.0]])
    e, ed, rdd = np.array([0.01, -0.3]), np.array([0.2, 0.1]), np.array([0.5, 0.0])
    c, q, k, eps = np.array([3.0, 11.0]), np.array([5.0, 2.0]), np.array([4.0, 6.0]), 0.05
    gains = AsmcGains.create(2, c=c, p_alpha=0.0, p_beta=0.0, error_boundary=eps, k_max=10.0, big_k_max=0.0,
                             reaching_rate=q, disturbance_bandwidth=3.0)
    state = AsmcState(k.copy(), np.zeros((2, 2)), np.ones(2), np.array([0.2, -0.1]))
    out = asmc_step(gains, state, f, g, e, ed, rdd, 1e-3)
    s = ed + c * e
    sat = np.clip(s / (c * eps), -1.0, 1.0)
    np.testing.assert_allclose(out.u, -np.linalg.solve(g, f + state.d_hat - rdd + q * s + c * ed + sat * k), rtol=1e-13)
    np.testing.assert_allclose(out.state.d_hat, state.d_hat + 1e-3 * 3.0 * sat * k, rtol=1e-12)
    # reaching_max bounds |q s| (here q s = (1.15, -6.4) rad/s^2 against 0.5)
    bounded = AsmcGains.create(2, c=c, p_alpha=0.0, p_beta=0.0, error_boundary=eps, k_max=10.0, big_k_max=0.0,
                               reaching_rate=q, reaching_max=0.5)
    out_b = asmc_step(bounded, state, f, g, e, ed, rdd, 1e-3)
    np.testing.assert_allclose(out_b.u, -np.linalg.solve(g, f + state.d_hat - rdd + np.clip(q * s, -0.5, 0.5) + c * ed
                                                         + sat * k), rtol=1e-13)
    # q = 0 is the text's law exactly
    literal = AsmcGains.create(2, c=c, p_alpha=0.0, p_beta=0.0, error_boundary=eps, k_max=10.0, big_k_max=0.0)
    plain = asmc_step(literal, AsmcState(k.copy(), np.zeros((2, 2)), np.ones(2)), f, g, e, ed, rdd, 1e-3)
    u_hand, _, _ = asmc_kernel(f, g, e, ed, rdd, c, c * eps, k, np.zeros((2, 2)), np.ones(2))
    np.testing.assert_array_equal(plain.u, u_hand)


def _disturbed_plant_errors(bandwidth: float, d: np.ndarray, d_max: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Regulate ``q'' = f + g u + d`` (f, g the nominal model, constant d) to 0 from q = 0.1 rad
    for 4 s at 1 kHz, zero-order hold, exact integration; k_max = 0.5 rad/s^2 < |d|.
    Returns (max |e| over the last second, final d_hat)."""
    f, g = np.zeros(2), np.array([[2.0, 0.3], [0.3, 4.0]])
    gains = AsmcGains.create(2, c=4.0, p_alpha=2.0, p_beta=0.0, error_boundary=0.1 * DEG, k_max=0.5, big_k_max=0.0,
                             disturbance_bandwidth=bandwidth, disturbance_max=d_max)
    state, q, qd, dt, worst = AsmcState.zeros(2), np.full(2, 0.1), np.zeros(2), 1e-3, np.zeros(2)
    for k in range(4000):
        out = asmc_step(gains, state, f, g, q, qd, np.zeros(2), dt)
        state = out.state
        acc = f + g @ out.u + d
        q, qd = q + qd * dt + 0.5 * acc * dt * dt, qd + acc * dt
        if k >= 3000:
            worst = np.maximum(worst, np.abs(q))
    return worst, state.d_hat


def test_disturbance_estimate_holds_a_thin_layer_against_a_constant_disturbance() -> None:
    # The text's law cannot: its switching term is capped at k_max = 0.5 rad/s^2 against
    # |d| = 1 and 1.5 rad/s^2, so s leaves the layer and the error keeps growing (measured
    # 34 / 52 deg over the last of 4 s). With the estimate (bandwidth 10 1/s) d_hat converges
    # to d and the error to well inside the 0.1 deg boundary (measured 0.002 / 0.006 deg over
    # the last second). (The estimate moves at most omega_d k_max per second outside the layer:
    # against 3 and 5 rad/s^2 the same loop is still oscillating after 4 s, 4 / 27 deg.)
    d = np.array([1.0, -1.5])
    literal, d_literal = _disturbed_plant_errors(0.0, d)
    assert np.all(literal > 10.0 * DEG) and np.all(d_literal == 0.0)
    held, d_hat = _disturbed_plant_errors(10.0, d)
    assert np.all(held < 0.05 * DEG)
    np.testing.assert_allclose(d_hat, d, rtol=1e-4)
    # d_max bounds it: at 0.2 rad/s^2 the estimate stops there, the rest exceeds k_max again
    # (measured 24 / 43 deg)
    clipped, d_clipped = _disturbed_plant_errors(10.0, d, d_max=0.2)
    np.testing.assert_array_equal(d_clipped, [0.2, -0.2])
    assert np.all(clipped > 10.0 * DEG)


def test_disturbance_parameters_are_checked() -> None:
    with pytest.raises(ValueError, match="disturbance_bandwidth"):
        AsmcGains.create(2, c=4.0, p_alpha=2.0, p_beta=0.0, error_boundary=DEG, disturbance_bandwidth=-1.0)
    with pytest.raises(ValueError, match="disturbance_max"):
        CONTROLLERS["asmc_torque"]({"disturbance_max": [1.0, 2.0, 3.0]}, torque_context())
    with pytest.raises(ValueError, match="reaching_rate"):
        AsmcGains.create(2, c=4.0, p_alpha=2.0, p_beta=0.0, error_boundary=DEG, reaching_rate=-5.0)
    with pytest.raises(ValueError, match="reaching_max"):
        AsmcGains.create(2, c=4.0, p_alpha=2.0, p_beta=0.0, error_boundary=DEG, reaching_max=0.0)


# ----------------------------------------------------------------------------- bar 1
def test_torque_arm_tracks_within_one_degree_after_1_5_s() -> None:
    """Section 2.2.3: physical arm, nominal controller, ZOH at 1 kHz, solve_ivp in between."""
    controller = CONTROLLERS["asmc_torque"](
        {"c": 7.0, "p_alpha": 100.0, "p_beta": 100.0, "error_boundary": DEG}, torque_context()
    )
    plant = two_link.TABLE_2_1_PHYSICAL

    def rhs(t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], two_link.forward_dynamics(plant, x[:2], x[2:], tau)])

    dt = 1e-3
    n = int(round(4 * math.pi / dt))  # one period of the shoulder reference (two of the elbow's)
    x = np.zeros(4)  # at rest, hanging: 30 and 70 deg initial errors
    errors = np.empty((n, 2))
    torques = np.empty((n, 2))
    for k in range(n):
        t = k * dt
        obs = Observation(t=t, q=x[:2].copy(), applied=np.zeros(2), q_all=x[:2].copy(), qdot_all=x[2:].copy())
        ref = sine_reference(t)
        if k == 0:
            controller.reset(obs, ref)
        tau = controller.compute(obs, ref)
        errors[k] = x[:2] - ref.r
        torques[k] = tau
        x = solve_ivp(rhs, (t, t + dt), x, args=(tau,), rtol=1e-8, atol=1e-10).y[:, -1]
    t = np.arange(n) * dt
    late = np.abs(errors[t >= 1.5]).max(axis=0)
    assert np.all(late <= 1.0 * DEG), late / DEG  # the bar (measured 0.18, 0.16 deg)
    assert np.abs(errors[0]).max() > 60 * DEG  # it did start far away
    # no chattering: with k_max = Phi/dt the moment changes by well under 0.1 N m per sample
    assert np.abs(np.diff(torques[t >= 1.5], axis=0)).max() < 0.1


# ----------------------------------------------------------------------------- wrappers
def test_registered_and_documented() -> None:
    assert CONTROLLERS["asmc_torque"] is AsmcTorqueController
    assert CONTROLLERS["asmc"] is AsmcController
    assert AsmcController.observes == AsmcTorqueController.observes == OBSERVES_FULL_STATE
    assert AsmcTorqueController.command_kinds == ("joint",) and AsmcController.command_kinds == ("muscle",)


def test_torque_commands_follow_context_joint_order() -> None:
    obs = Observation(t=0.0, q=np.zeros(2), applied=np.zeros(2), q_all=np.array([0.4, 1.1]),
                      qdot_all=np.array([0.1, -0.2]))
    ref = ReferenceSample(np.array([0.5, 1.0]), np.array([0.0, 0.1]), np.array([0.2, 0.0]))
    forward = AsmcTorqueController({}, torque_context())
    forward.reset(obs, ref)
    u = forward.compute(obs, ref)
    flipped = ARM26_JOINTS[::-1]
    backward = AsmcTorqueController({}, ControllerContext(
        joints=flipped, muscles=(), sample_time=1e-3, command_kind="joint", free_joints=ARM26_JOINTS))
    ref_flipped = ReferenceSample(ref.r[::-1], ref.rdot[::-1], ref.rddot[::-1])
    backward.reset(obs, ref_flipped)
    np.testing.assert_allclose(backward.compute(obs, ref_flipped), u[::-1], rtol=1e-14)
    # section 2.5's C = diag(3, 11) in the text's (elbow, shoulder) order, by joint name
    named = AsmcTorqueController({"c": {"r_elbow_flex": 3.0, "r_shoulder_elev": 11.0}}, torque_context())
    np.testing.assert_array_equal(named.gains.c, [11.0, 3.0])  # model order (shoulder, elbow)


def test_wrapper_errors_are_named() -> None:
    with pytest.raises(ValueError, match="unknown parameter.*'gain'"):
        AsmcTorqueController({"gain": 1.0}, torque_context())
    with pytest.raises(ValueError, match="command_kind 'muscle'"):
        AsmcTorqueController({}, ControllerContext(joints=ARM26_JOINTS, muscles=(), sample_time=1e-3))
    with pytest.raises(ValueError, match="shoulder_joint 'r_shoulder_elev' is not a controlled joint"):
        AsmcTorqueController({}, torque_context(joints=("r_elbow_flex", "wrist")))
    with pytest.raises(ValueError, match="'c'"):
        AsmcTorqueController({"c": [1.0, 2.0, 3.0]}, torque_context())
    with pytest.raises(ValueError, match="arm parameter.*'mass'"):
        AsmcTorqueController({"arm": {"mass": 2.0}}, torque_context())
    with pytest.raises(ValueError, match="muscle_model 'millard'"):
        AsmcController({}, ControllerContext(joints=ARM26_JOINTS, muscles=ARM26_MUSCLES, sample_time=1e-3,
                                             muscle_model="millard", extras={"moment_arms": lambda q: None}))


# ----------------------------------------------------------------------------- the chain
CHAIN_PARAMS = {"arm": "physical", "p_alpha": 20.0, "p_beta": 20.0, "k_max": 5.0}


def test_chain_step_equals_the_composed_pure_functions() -> None:
    """The compiled chain = drift_and_gain -> asmc_step -> GRG -> BacksteppingLaw.step."""
    ctx = muscle_context()
    controller = AsmcController(CHAIN_PARAMS, ctx)
    plant = MuscleArmPlant(feasible_reference(0.0).r)
    geometry = ctx.extras["moment_arms"]
    applied = np.zeros(6)
    for k in range(60):
        t = 1e-3 * k
        obs, ref = plant.observation(t, applied), feasible_reference(t)
        if k == 0:
            controller.reset(obs, ref)
        before = (controller.asmc_state, controller.bs_state, controller.f_prev.copy())
        u = controller.compute(obs, ref)
        # the same sample, by hand
        state, bstate, f_prev = before
        f, g = two_link.drift_and_gain(controller.arm, obs.q_all, obs.qdot_all)
        out = asmc_step(controller.gains, state, f, g, obs.q_all - ref.r, obs.qdot_all - ref.rdot, ref.rddot, 1e-3)
        lmt, arms = geometry(obs.q_all)
        a = arms.T.copy()
        lo, hi = np.empty(6), np.empty(6)
        isometric_force_range(controller.law.muscles.params, obs.fiber_length, lo, hi)
        grg = controller.distribution.solve(a, out.u, f_prev, f_prev, np.maximum(lo, 0.0),
                                            np.maximum(np.minimum(hi, controller.distribution.f_max), lo))
        bs_out, _ = controller.law.step(bstate, 1e-3, grg.forces, lmt.copy(), -(arms @ obs.qdot_all),
                                        obs.fiber_length, obs.activation, np.zeros(6))
        np.testing.assert_allclose(u, bs_out.excitation, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(controller.f_prev, grg.forces, rtol=1e-12, atol=1e-9)
        if grg.status != "infeasible":
            np.testing.assert_allclose(controller.asmc_state.k_hat, out.state.k_hat, rtol=1e-14)
        plant.step(u, 1e-3)
        applied = u
    assert isinstance(controller.bs_state, BacksteppingState) and controller.bs_state.started


def test_chain_tracks_on_the_muscle_arm_with_an_accurate_model() -> None:
    # Nominal arm = plant arm (the mismatch case is reported in docs/asmc.md): the chain
    # must close the loop through the muscles' force, activation and fiber dynamics.
    controller = AsmcController(CHAIN_PARAMS, muscle_context())
    plant = MuscleArmPlant(feasible_reference(0.0).r)
    t, errors, u = run_closed_loop(controller, plant, 4.0, feasible_reference)
    late = np.abs(errors[t >= 2.0]).max(axis=0)
    assert np.all(late <= 1.0 * DEG), late / DEG  # measured 0.36 deg shoulder, 0.58 deg elbow
    metrics = controller.metrics()
    assert metrics["grg_status_counts"]["infeasible"] == 0
    assert metrics["grg_mean_iterations"] < 5.0
    assert np.all((u >= 0.0) & (u <= 1.0))
    internals = controller.internals()
    assert {"s.r_elbow_flex", "tau.r_shoulder_elev", "grg.iterations", "force_d.BRA"} <= set(internals)


def test_internals_are_a_fixed_vector() -> None:
    # The runner asks for the names once and the values every sample.
    controller = AsmcController(CHAIN_PARAMS, muscle_context())
    plant = MuscleArmPlant(feasible_reference(0.0).r)
    obs, ref = plant.observation(0.0, np.zeros(6)), feasible_reference(0.0)
    controller.reset(obs, ref)
    names = controller.internal_names()
    # s, tau, k_hat (2 each), K_hat (4), d_hat (2), fallback; GRG iterations, status; F_d, a_d, l_d
    assert len(names) == 13 + 2 + 3 * 6 and np.all(np.isnan(controller.internal_values()))
    controller.compute(obs, ref)
    assert controller.internal_names() == names
    values = dict(zip(names, controller.internal_values()))
    assert values["tau.r_elbow_flex"] == controller._last.u[1]
    assert values["force_d.BRA"] == controller.f_prev[ARM26_MUSCLES.index("BRA")]
    assert values["d_hat.r_elbow_flex"] == 0.0  # the estimate is off by default
    assert controller.internals() == pytest.approx(values)


def test_nominal_muscles_default_to_the_arm26_osim() -> None:
    ctx = muscle_context()
    extras = {k: v for k, v in ctx.extras.items() if k != "muscle_properties"}
    bare = AsmcController({}, ControllerContext(joints=ctx.joints, muscles=ctx.muscles, sample_time=1e-3,
                                                free_joints=ctx.free_joints, extras=extras))
    np.testing.assert_array_equal(bare.law.muscles.params, AsmcController({}, ctx).law.muscles.params)
