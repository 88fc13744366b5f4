"""The chapter-6 MIMO predictor-based controller (``predictor_mimo``) on a coupled 2x2 plant.

References: dissertation section 6.2, eqs (6.1)-(6.8) (decoupling matrix F(t), W_ij filters,
per-output gains) with the resolutions listed in ``fes_bench.controllers.predictor``; the
decoupling identity mu_i(s) = F_ii(s) tau_i(s) of the proof of Lemma 6.2.1 checked against
``scipy.signal.lsim``; the test plant below (chosen for this test, not from the dissertation).

Plant (two joints, "muscle-like" first-order actuators, cross-coupled, nonlinear):

    a_j' = lambda_j (u_j - a_j),  lambda = (2, 3) 1/s
    q1'' = 0.5 q1 - q1' + 2.5 (a1 + 0.4 a2) + 0.5 sin(q2) q2' + 0.3 sin(2t)     (unstable)
    q2'' = -2 q2 - 1.5 q2' + 2.0 (0.3 a1 + a2) - 0.8 tanh(q1) + 0.2 cos(3t)
    y = (q1, q2)

Every input reaches every output with relative degree 3; per output the linear part is of
order 4 with numerators 5(s+3), 3(s+2) (output 1) and 1.2(s+3), 6(s+2) (output 2), so the
W filters are first order and non-zero: W_12 = -1/(s+3), W_21 = 1/(s+2).

Bar (set for this plant): after 5 s each output follows its reference model within 5 % RMS
and 10 % peak of the model's amplitude (observed 2.9-3.0 % / 5.8-7.5 %), unsaturated, and
the decoupled law beats two independent SISO predictors (each blind to the other input) by
at least 25 % in RMS (observed 50 %): the coupling is strong enough that decoupling matters.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from fes_bench.controllers.base import ControllerContext, Observation, ReferenceSample
from fes_bench.controllers.lti import poly_from_roots
from fes_bench.controllers.predictor import (
    PredictorController,
    PredictorDesign,
    PredictorMimoController,
    initial_state,
    predictor_step,
)

DT = 1e-3
JOINTS = ("shoulder", "elbow")


def plant(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    q1, w1, q2, w2, a1, a2 = x
    return np.array(
        [
            w1,
            0.5 * q1 - w1 + 2.5 * (a1 + 0.4 * a2) + 0.5 * math.sin(q2) * w2 + 0.3 * math.sin(2 * t),
            w2,
            -2.0 * q2 - 1.5 * w2 + 2.0 * (0.3 * a1 + a2) - 0.8 * math.tanh(q1) + 0.2 * math.cos(3 * t),
            2.0 * (u[0] - a1),
            3.0 * (u[1] - a2),
        ]
    )


def rk4_hold(t: float, x: np.ndarray, u: np.ndarray, substeps: int = 2) -> np.ndarray:
    h = DT / substeps
    for j in range(substeps):
        tt = t + j * h
        k1 = plant(tt, x, u)
        k2 = plant(tt + h / 2, x + h / 2 * k1, u)
        k3 = plant(tt + h / 2, x + h / 2 * k2, u)
        k4 = plant(tt + h, x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _box(centre, fraction=0.8):
    c = np.asarray(centre, dtype=float)
    return (c - fraction * np.abs(c)).tolist(), (c + fraction * np.abs(c)).tolist()


# Rough guesses of the linearised coefficients (true: alpha_1 = [6 10.5 3.5 -3],
# alpha_2 = [6.5 15.5 19 12]; beta as in the module docstring), +-80 % like Example 5.8.1.
ALPHA_C = [[5.0, 10.0, 3.0, -3.0], [6.0, 15.0, 20.0, 10.0]]
BETA_C = [[0, 0, 4.0, 12.0, 0, 0, 3.0, 5.0], [0, 0, 1.0, 3.0, 0, 0, 5.0, 10.0]]
MIMO = {
    "filter_polynomial": poly_from_roots([-1.0] * 4),
    # Lambda(s) = s(s+1)(s+2.5)(s+25): C_i(s) = k_C P_ii / (Lambda + k_C P_ii) stays well damped
    # for zeros near -2..-3 (Example 5.8.1's Lambda would make it unstable for this plant).
    "control_polynomial": poly_from_roots([0.0, -1.0, -2.5, -25.0]),
    "k_p": 1.0,
    "gamma": 5e4,
    "h0": 35.0,
    "k_c": 150.0,
    "alpha_min": [_box(a)[0] for a in ALPHA_C],
    "alpha_max": [_box(a)[1] for a in ALPHA_C],
    "alpha_0": ALPHA_C,
    "beta_min": [_box(b)[0] for b in BETA_C],
    "beta_max": [_box(b)[1] for b in BETA_C],
    "beta_0": BETA_C,
    "sigma_min": -20.0,
    "sigma_max": 20.0,
    "u_max": 15.0,  # the start-up transient saturates; after 5 s the command stays near 1
    "prefilter": [1.0, 2.0, 1.0],
}


def reference(t: float) -> np.ndarray:
    return np.array([1.0 * math.sin(t), 0.8 * math.sin(0.7 * t + 0.5)])


def _siso_params(i: int) -> dict:
    """Output i's own SISO predictor: only its own input's beta block."""
    own = slice(4 * i, 4 * i + 4)
    p = {k: v for k, v in MIMO.items()}
    p.update(
        alpha_min=MIMO["alpha_min"][i], alpha_max=MIMO["alpha_max"][i], alpha_0=MIMO["alpha_0"][i],
        beta_min=MIMO["beta_min"][i][own], beta_max=MIMO["beta_max"][i][own], beta_0=MIMO["beta_0"][i][own],
    )
    return p


def _run(controllers, horizon: float = 20.0):
    """Closed loop through the Controller interface: Observation(q, applied) -> command."""
    steps = int(round(horizon / DT))
    t = np.arange(steps) * DT
    x = np.zeros(6)
    y_log = np.zeros((steps, 2))
    ym_log = np.zeros((steps, 2))
    u_log = np.zeros((steps, 2))
    applied = np.zeros(2)
    for k in range(steps):
        y = x[[0, 2]]
        r = reference(t[k])
        cmd = np.zeros(2)
        for ctrl, idx in controllers:
            obs = Observation(t=t[k], q=y[idx], applied=applied[idx])
            ref = ReferenceSample(r[idx], np.zeros(len(idx)), np.zeros(len(idx)))
            if k == 0:
                ctrl.reset(obs, ref)
            cmd[idx] = ctrl.compute(obs, ref)
            internals = ctrl.internals()
            for i, j in zip(idx, np.array(JOINTS)[idx]):
                ym_log[k, i] = internals[f"reference_model.{j}"]
                u_log[k, i] = internals[f"u_unsaturated.{j}"]
        y_log[k] = y
        applied = cmd
        x = rk4_hold(t[k], x, cmd)
    return t, y_log, ym_log, u_log


def _context(joints):
    return ControllerContext(joints=joints, muscles=(), sample_time=DT, command_kind="joint")


@pytest.fixture(scope="module")
def closed_loops():
    mimo = PredictorMimoController(MIMO, _context(JOINTS))
    siso = [PredictorController(_siso_params(i), _context(JOINTS[i : i + 1])) for i in range(2)]
    return {
        "mimo": (_run([(mimo, [0, 1])]), mimo),
        "siso": (_run([(siso[0], [0]), (siso[1], [1])]), None),
    }


def _errors(result):
    t, y, y_m, _ = result
    late = t >= 5.0
    amplitude = np.max(np.abs(y_m[late]), axis=0)
    err = y[late] - y_m[late]
    return np.sqrt(np.mean(err**2, axis=0)) / amplitude, np.max(np.abs(err), axis=0) / amplitude


def test_both_outputs_follow_their_reference_models(closed_loops):
    (result, ctrl) = closed_loops["mimo"]
    rms, peak = _errors(result)
    assert np.all(rms <= 0.05) and np.all(peak <= 0.10), (rms, peak)
    t, _, _, u = result
    # Unsaturated after the start-up, so the reference model is driven by the desired
    # reference itself (under saturation (5.50) would pull y_m towards y).
    assert np.all(np.abs(u[t >= 5.0]) < 15.0)
    metrics = ctrl.metrics()
    assert set(metrics["prediction_error_rms"]) == set(JOINTS)
    internals = ctrl.internals()
    assert {"k.shoulder", "k.elbow", "theta.elbow.12", "r_modified.shoulder"} <= set(internals)
    d = ctrl.design
    theta = ctrl.state.theta
    assert np.all(theta >= d.theta_min) and np.all(theta <= d.theta_max)


def test_decoupling_beats_independent_siso_loops(closed_loops):
    rms_mimo, _ = _errors(closed_loops["mimo"][0])
    rms_siso, _ = _errors(closed_loops["siso"][0])
    assert np.all(rms_mimo <= 0.75 * rms_siso), (rms_mimo, rms_siso)


def test_decoupling_identity_mu_equals_f_ii_tau():
    """With the parameters frozen (bounds min = max), mu_i = beta_i' Phi_u must equal the SISO
    filter F_ii(s) = P_ii(s) / Lambda(s) applied to tau_i (proof of Lemma 6.2.1), whatever
    the outputs do: the F(t)^{-1} and W_ij terms cancel the other input's contribution."""
    frozen = {**MIMO, "u_max": 1e6}
    for key in ("alpha", "beta", "sigma"):
        centre = MIMO[f"{key}_0"] if key != "sigma" else 0.0
        frozen[f"{key}_min"] = frozen[f"{key}_max"] = centre
    d = PredictorDesign.from_params(frozen, DT, n_outputs=2)
    steps = 3000
    t = np.arange(steps) * DT
    y = np.stack([0.4 * np.sin(1.1 * t), 0.3 * np.cos(0.6 * t) - 0.3], axis=1)
    r = np.stack([np.sin(0.8 * t), 0.5 * np.sin(1.7 * t)], axis=1)
    st = initial_state(d, y[0], r[0])
    st, u, _ = predictor_step(d, st, y[0], np.zeros(2), r[0], 0.0)
    tau = np.zeros((steps, 2))
    mu = np.zeros((steps, 2))
    cross = np.zeros((steps, 2))
    for k in range(steps):
        if k:
            st, u, _ = predictor_step(d, st, y[k], u, r[k], DT)
        wu = st.omega_u
        phi_u = (wu @ d.a_p.T).ravel()
        for i in range(2):
            th = st.theta[i]
            phi = np.concatenate([d.a_p @ st.omega_y[i] - d.b_f * y[k, i], phi_u, [1.0]])
            tau[k, i] = -d.k_c[i] * (th @ phi + d.lam[0] * y[k, i] - d.k_g * st.r_filtered[i])
            mu[k, i] = th[4:12] @ phi_u
            other = 1 - i
            cross[k, i] = th[4 + 4 * other : 8 + 4 * other] @ (d.a_p @ wu[other])
    big_lambda = d.control_polynomial
    for i in range(2):
        beta_ii = np.asarray(BETA_C[i][4 * i : 4 * i + 4], dtype=float)
        p_ii = np.polymul([1.0, d.k_p], np.trim_zeros(beta_ii, "f"))  # P_ii = (s + k_p) N_ii(s)
        _, expected, _ = scipy.signal.lsim((p_ii, big_lambda), tau[:, i], t, X0=None)
        # mu starts from the filters at rest, lsim from zero state: compare increments.
        got = mu[:, i] - mu[0, i]
        want = expected - expected[0]
        scale = np.max(np.abs(got))
        # The command is held over each 1 ms sample, so v_j differs from the continuous-time
        # v_hat_j by O(dt), and the W filters step by backward Euler: 8e-5 of the signal
        # observed, 1e-3 allowed.
        assert np.max(np.abs(got - want)) <= 1e-3 * scale
        # ...while the other input's share of mu_i is ~60 % of it: the cancellation is real.
        assert np.max(np.abs(cross[:, i] - cross[0, i])) > 0.3 * scale


def test_single_output_mimo_is_the_siso_law():
    """predictor_mimo with one joint computes exactly what predictor computes."""
    params = _siso_params(1)
    a = PredictorController(params, _context(("elbow",)))
    b = PredictorMimoController(params, _context(("elbow",)))
    ref = ReferenceSample(np.array([0.3]), np.zeros(1), np.zeros(1))
    applied = np.zeros(1)
    for k in range(300):
        obs = Observation(t=k * DT, q=np.array([0.1 * math.sin(3 * k * DT)]), applied=applied)
        if k == 0:
            a.reset(obs, ref)
            b.reset(obs, ref)
        ua, ub = a.compute(obs, ref), b.compute(obs, ref)
        np.testing.assert_array_equal(ua, ub)
        applied = ua
    assert a.internals()["theta.8"] == b.internals()["theta.8"]
