"""Unit tests of the adaptive predictor-based controller (fes_bench.controllers.predictor, .lti).

References: dissertation ch. 5 (eqs 5.2-5.12, 5.25, 5.38-5.39, 5.50) and the matrices printed
in Example 5.8.1, section 5.9 and section 6.3.1, reproduced after resolving the typos listed in
the module docstring; continuous-time reference solutions from SciPy's Radau solver at tight
tolerances (independent re-implementation of the controller ODE written in this file).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from scipy.integrate import solve_ivp

from fes_bench.controllers.base import CONTROLLERS, ControllerContext, Observation, ReferenceSample
from fes_bench.controllers.lti import companion, discretize_hold, monic_polynomial, poly_from_roots
from fes_bench.controllers.predictor import (
    PredictorController,
    PredictorDesign,
    PredictorMimoController,
    initial_state,
    predictor_step,
)

# Example 5.8.1 (dissertation): Delta = (s+1)^4, Lambda = s(s+0.8)(s+1)(s+1.2), k_p = 1, P = I,
# gamma = 1e4, h0 = 35, k_C = 150, bounds centre +- 80 %. u_max is not printed (15 suffices).
ALPHA_C = np.array([5.0, -5.0, 2.0, -0.2])
BETA_C = np.array([0.0, 0.0, 6.0, 2.0])
EXAMPLE_581 = {
    "filter_polynomial": poly_from_roots([-1.0] * 4),
    "control_polynomial": poly_from_roots([0.0, -0.8, -1.0, -1.2]),
    "k_p": 1.0,
    "gamma": 1e4,
    "h0": 35.0,
    "k_c": 150.0,
    "alpha_min": ALPHA_C - 0.8 * np.abs(ALPHA_C),
    "alpha_max": ALPHA_C + 0.8 * np.abs(ALPHA_C),
    "alpha_0": [3.2, -3.5, 2.0, -0.15],
    "beta_min": BETA_C - 0.8 * np.abs(BETA_C),
    "beta_max": BETA_C + 0.8 * np.abs(BETA_C),
    "beta_0": [0.0, 0.0, 4.0, 1.5],
    "sigma_min": -20.0,
    "sigma_max": 20.0,
    "sigma_0": 0.0,
    "u_max": 15.0,
    "prefilter": [1.0, 2.0, 1.0],
}
DT = 1e-3


def design(**overrides) -> PredictorDesign:
    return PredictorDesign.from_params({**EXAMPLE_581, **overrides}, DT)


# ------------------------------------------------------------------------------ lti helpers


def test_companion_realises_the_polynomial():
    c = poly_from_roots([-1.0, -2.0, -3.0 + 1j, -3.0 - 1j])
    a, b = companion(c)
    np.testing.assert_allclose(np.poly(a), c, atol=1e-12)
    # (sI - A)^{-1} B = S(s) / Delta(s), S = [s^3 s^2 s 1] (eq. 5.5, 5.28)
    s = 0.7 + 0.3j
    lhs = np.linalg.solve(s * np.eye(4) - a, b)
    np.testing.assert_allclose(lhs, s ** np.arange(3, -1, -1) / np.polyval(c, s), rtol=1e-12)


def test_discretize_hold_is_exact_for_linear_input():
    a = np.array([[-4.0, -6.0], [1.0, 0.0]])
    b = np.array([1.0, 0.0])
    h = 0.05
    ad, g0, g1 = discretize_hold(a, b, h)
    v0, v1, x0 = 0.3, -1.2, np.array([0.5, -0.25])
    sol = solve_ivp(lambda t, x: a @ x + b * (v0 + (v1 - v0) * t / h), (0, h), x0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ad @ x0 + g0 * v0 + g1 * v1, sol.y[:, -1], atol=1e-11)
    np.testing.assert_allclose(ad, scipy.linalg.expm(a * h), atol=1e-14)


def test_monic_polynomial_validation():
    np.testing.assert_allclose(monic_polynomial([2.0, 4.0, 2.0], "x", "k"), [1.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="x: k must be Hurwitz"):
        monic_polynomial([1.0, -1.0, 2.0], "x", "k")
    with pytest.raises(ValueError, match="x: k must be Hurwitz"):
        monic_polynomial([1.0, 1.0, 0.0], "x", "k")  # root at 0 only allowed on request
    np.testing.assert_allclose(monic_polynomial([1.0, 1.0, 0.0], "x", "k", allow_origin=True), [1.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="at most one simple root at s = 0"):
        monic_polynomial([1.0, 0.0, 0.0], "x", "k", allow_origin=True)
    with pytest.raises(ValueError, match="degree 4"):
        monic_polynomial([1.0, 1.0], "x", "k", degree=4)


# -------------------------------------------------------------------- printed matrices


def test_example_581_matrices():
    """Example 5.8.1: lambda, A_m (first row typo resolved), k_g, K_f, the (5.38) term."""
    d = design()
    np.testing.assert_allclose(d.lam, [4.0, 6.0, 4.0, 1.0])  # printed with the wrong sign
    printed_a_m = np.array(
        [
            [-4, -6, -4, -1, -1],  # printed [-4 -6 -1 -1 -1]: third entry is -lambda_2 = -4
            [1, 0, 0, 0, 0],
            [0, 1, 0, 0, 0],
            [0, 0, 1, 0, 0],
            [6, 14, 11, 3, -1],
        ],
        dtype=float,
    )
    np.testing.assert_allclose(d.a_m, printed_a_m, atol=1e-12)
    assert d.k_g == pytest.approx(4.0, rel=1e-12)  # -(C_m A_m^-1 B_m)^-1 = lambda_{n-1}
    assert d.k_g == pytest.approx(d.lam[0], rel=1e-12)
    np.testing.assert_allclose(d.k_f, [-1.0, -3.04, -3.04, -1.0], atol=1e-12)
    np.testing.assert_allclose(np.poly(d.a_f - np.outer(d.b_f, d.k_f)), d.control_polynomial, atol=1e-12)
    # With P = I, B_m' P A_m (B_m' P)^+ = -k_p: k_base = 2 sqrt(gamma h0) - k_p.
    assert d.k_base[0] == pytest.approx(2.0 * math.sqrt(1e4 * 35.0) - 1.0, rel=1e-12)


def test_section_59_matrices():
    """Section 5.9 (the defaults): A_m and K_f = [-36 -595 -3998 -1e4] (printed rounded)."""
    d = PredictorDesign.from_params({"h0": 1.0}, DT)
    printed_a_m = np.array(
        [
            [-40, -600, -4000, -1e4, -1],
            [1, 0, 0, 0, 0],
            [0, 1, 0, 0, 0],
            [0, 0, 1, 0, 0],
            [960, 19400, 146000, 39e4, -1],
        ]
    )
    np.testing.assert_allclose(d.a_m, printed_a_m, rtol=1e-12)
    np.testing.assert_allclose(d.k_f, [-36.0, -595.0, -3998.0, -1e4], atol=0.5)  # printed to integers
    assert d.k_g == pytest.approx(40.0, rel=1e-12)


def test_section_631_mimo_matrices():
    """Section 6.3.1: n = 2, (s+6)^2, two outputs: the printed 6x6 A_m, A_x, A_u and k_g = 12."""
    params = {
        "filter_polynomial": [1.0, 12.0, 36.0],
        "control_polynomial": [1.0, 6.0, 0.0],  # s (s + 6): K_f = [-6 -36]
        "alpha_min": [-288.0, -36.0],
        "alpha_max": [192.0, 24.0],
        "alpha_0": [-48.0, -6.0],
        "beta_min": [[0.0, 0.64, 0.0, 4.8], [0.0, 0.12, 0.0, 2.0]],
        "beta_max": [[0.0, 2.56, 0.0, 19.2], [0.0, 0.48, 0.0, 8.0]],
        "beta_0": [[0.0, 1.6, 0.0, 12.0], [0.0, 0.3, 0.0, 5.0]],
        "h0": 2.0,
        "gamma": 3000.0,
        "k_c": 40.0,
    }
    d = PredictorDesign.from_params(params, 0.005, n_outputs=2)
    a_m, b_m, c_m = d.augmented_matrices()
    printed = np.array(
        [
            [-12, -36, 0, 0, -1, 0],
            [1, 0, 0, 0, 0, 0],
            [0, 0, -12, -36, 0, -1],
            [0, 0, 1, 0, 0, 0],
            [96, 396, 0, 0, -1, 0],
            [0, 0, 96, 396, 0, -1],
        ],
        dtype=float,
    )
    np.testing.assert_allclose(a_m, printed, atol=1e-12)
    np.testing.assert_allclose(b_m[4:], np.eye(2))  # printed 5x2: the 6x2 [0; I_2]
    np.testing.assert_allclose(c_m, b_m.T)
    assert d.k_g == pytest.approx(12.0, rel=1e-12)
    np.testing.assert_allclose(np.hstack([d.a_p, -d.b_f[:, None]]), [[-11, -36, -1], [1, 1, 0]])  # A_x
    np.testing.assert_allclose(d.k_f, [-6.0, -36.0], atol=1e-12)
    np.testing.assert_array_equal(d.relative_degree, [2, 2])


# ---------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"gama": 1.0}, r"unknown parameter\(s\) \['gama'\]"),
        ({"filter_polynomial": [1.0, -4.0, 6.0, 4.0, 1.0]}, "filter_polynomial must be Hurwitz"),
        ({"control_polynomial": [1.0, 3.0, 2.0, 0.0, 0.0]}, "control_polynomial must be Hurwitz"),
        ({"control_polynomial": [1.0, 3.0, 1.0]}, "control_polynomial must have degree 4"),
        ({"alpha_min": [0.0, 0.0, 0.0]}, r"alpha_min must have shape \(4,\)"),
        ({"alpha_0": [20.0, -3.5, 2.0, -0.15]}, r"alpha_0 must lie within \[alpha_min, alpha_max\]"),
        ({"beta_min": [-1.0, 0.0, 1.2, 0.4]}, "beta_min/beta_max must fix the first beta entry"),
        ({"sigma_max": -30.0}, "sigma_min must not exceed sigma_max"),
        ({"gamma": -1.0}, "gamma must be a positive number"),
        ({"h0": None}, "parameter h0 is required"),
        ({"k_c": [1.0, 2.0]}, "k_c must be a number or a list of 1"),
        ({"p_matrix": -np.eye(5)}, "p_matrix must be symmetric positive definite"),
        ({"substeps": 0}, "substeps must be a positive integer"),
        ({"prefilter": [1.0, -1.0]}, "prefilter must be Hurwitz"),
    ],
)
def test_bad_parameters_name_the_key(overrides, message):
    with pytest.raises(ValueError, match="predictor: " + message):
        design(**overrides)


def test_mimo_needs_beta_bounds_that_decouple():
    base = {k: v for k, v in EXAMPLE_581.items() if not k.startswith("beta")}
    with pytest.raises(ValueError, match="parameter beta_min is required"):
        PredictorDesign.from_params(base, DT, n_outputs=2)
    beta = {
        "beta_min": [[0, 0, -1, 1, 0, 0, 1, 1], [0, 0, 1, 1, 0, 0, 1, 1]],
        "beta_max": [[0, 0, 5, 5, 0, 0, 5, 5], [0, 0, 5, 5, 0, 0, 5, 5]],
        "beta_0": [[0, 0, 2, 2, 0, 0, 2, 2], [0, 0, 2, 2, 0, 0, 2, 2]],
    }
    with pytest.raises(ValueError, match="must exclude 0 so that F"):
        PredictorDesign.from_params({**base, **beta}, DT, n_outputs=2)
    beta["beta_min"][0][2] = 0.5
    d = PredictorDesign.from_params({**base, **beta}, DT, n_outputs=2)
    np.testing.assert_array_equal(d.relative_degree, [3, 3])


# ------------------------------------------------------------ control law and internals


def _phi(d: PredictorDesign, wy: np.ndarray, wu: np.ndarray, y: float) -> np.ndarray:
    """Regressor [Phi_x; Phi_u; 1] of (5.7), (5.11), written out independently."""
    return np.concatenate([d.a_p @ wy - d.b_f * y, (wu @ d.a_p.T).ravel(), [1.0]])


def _drive(d: PredictorDesign, steps: int, amplitude: float = 0.5, feed_back: bool = True):
    """Run the controller on a prescribed output, feeding its own command back as applied."""
    t = np.arange(steps + 1) * DT
    y = amplitude * np.sin(2.0 * t) + 0.2 * np.sin(7.0 * t)
    r = 1.5 * np.sin(1.3 * t)
    st = initial_state(d, y[:1], r[:1])
    st, u, _ = predictor_step(d, st, y[:1], np.zeros(1), r[:1], 0.0)
    states = [st]
    for k in range(1, steps + 1):
        applied = u if feed_back else np.zeros(1)
        st, u, _ = predictor_step(d, st, y[k : k + 1], applied, r[k : k + 1], DT)
        states.append(st)
    return t, y, r, states


def test_initial_state_is_at_rest():
    d = design()
    st = initial_state(d, [0.3], [0.2], [0.5])
    wy, wu = st.omega_y[0], st.omega_u[0]
    np.testing.assert_allclose(d.a_f @ wy - d.b_f * 0.3, 0.0, atol=1e-15)  # (5.4a) at rest
    np.testing.assert_allclose(d.a_f @ wu + d.b_f * 0.5, 0.0, atol=1e-15)  # (5.4b) at rest
    np.testing.assert_allclose(st.x_hat[0], np.concatenate([wy, [0.3]]))
    np.testing.assert_allclose(st.x_m[0], st.x_hat[0])
    # The reference model at rest for input y0: A_m x + B_m k_g y0 = 0.
    np.testing.assert_allclose(d.a_m @ st.x_m[0] + d.b_m * d.k_g * 0.3, 0.0, atol=1e-14)


def test_control_law_k_rule_and_modified_reference():
    """(5.25), (5.38)-(5.39) and (5.50) recomputed from the state at every sample."""
    d = design(u_max=4.0, k_max=1190.0)
    t, y, r, states = _drive(d, 1500)
    tau = d.rho_dot_time_constant
    saturated = k_capped = 0
    for k, st in enumerate(states):
        wy, wu, th = st.omega_y[0], st.omega_u[0], st.theta[0]
        phi = _phi(d, wy, wu, y[k])
        mu_eta = th @ phi + d.lam[0] * y[k]
        u = -d.k_f @ wu - d.k_c[0] * (mu_eta - d.k_g * st.r_filtered[0])
        assert st.u[0] == pytest.approx(u, rel=1e-12, abs=1e-12)
        u_s = min(max(st.u[0], -4.0), 4.0)
        assert st.u_saturated[0] == pytest.approx(u_s, rel=1e-12, abs=1e-12)
        v_s = u_s + d.k_f @ wu  # (5.50b)
        r_mod = (v_s + d.k_c[0] * mu_eta) / (d.k_c[0] * d.k_g)  # (5.50a)
        assert st.r_modified[0] == pytest.approx(r_mod, rel=1e-9, abs=1e-12)
        if u_s == st.u[0]:
            assert st.r_modified[0] == pytest.approx(st.r_filtered[0], abs=1e-12)
        saturated += u_s != st.u[0]
        if k == 0:
            continue
        rho = phi @ phi  # (5.39)
        w = st.vector[st.layout.rho_filter][0]
        k_rule = d.k_base[0] + max(0.0, (rho - w) / tau / rho)  # (5.38) with s/(tau s + 1) rho
        assert st.k[0] == pytest.approx(min(k_rule, 1190.0), rel=1e-12)
        k_capped += k_rule > 1190.0
    # Both branches of the saturation and of the k cap were exercised.
    assert 0 < saturated < len(states)
    assert 0 < k_capped < len(states) - 1


def test_rho_dot_filter_is_the_filtered_derivative():
    """rhodot = s / (tau s + 1) rho (Example 5.8.1): the state reproduces lsim of that filter."""
    d = design()
    _, y, _, states = _drive(d, 600)
    rho = np.array([(lambda p: p @ p)(_phi(d, s.omega_y[0], s.omega_u[0], y[k])) for k, s in enumerate(states)])
    w = np.array([s.vector[s.layout.rho_filter][0] for s in states])
    est = (rho - w) / d.rho_dot_time_constant
    tau = d.rho_dot_time_constant
    t = np.arange(rho.size) * DT
    _, ref, _ = scipy.signal.lsim(([1.0, 0.0], [tau, 1.0]), rho - rho[0], t)  # rho at rest before t = 0
    # lsim interpolates rho linearly between 1 ms samples, the controller between its
    # 0.1 ms sub-steps: they differ by ~dt^2 |rho''| / 8; 1 % of the peak rate bounds that.
    assert np.max(np.abs(est - ref)) <= 0.01 * np.max(np.abs(ref))
    assert np.max(np.abs(ref)) > 100.0  # rho really moved


def test_projection_keeps_parameters_in_bounds():
    """Tight bounds, a large prediction error: parameters reach their bounds, never pass them."""
    d = design(gamma=5e5, sigma_min=-0.5, sigma_max=0.5)
    _, _, _, states = _drive(d, 1000, amplitude=2.0, feed_back=False)
    theta = np.array([s.theta[0] for s in states])
    assert np.all(theta >= d.theta_min[0]) and np.all(theta <= d.theta_max[0])
    on_bound = np.isclose(theta, d.theta_min[0]) | np.isclose(theta, d.theta_max[0])
    free = d.theta_min[0] < d.theta_max[0]
    # sigma and at least two more free parameters sat on a bound at some sample.
    assert on_bound[:, -1].any()
    assert np.count_nonzero(on_bound[:, free].any(axis=0)) >= 3
    # Entries fixed by the relative degree (beta_1 = beta_2 = 0) never move.
    np.testing.assert_array_equal(theta[:, 4:6], 0.0)


# ----------------------------------------------------- sub-stepped integration accuracy


def _y_signal(t):
    return 0.5 * np.sin(2.0 * t) + 0.2 * np.sin(5.0 * t + 1.0)


HOLD = 0.05  # s: the applied command changes every 50 samples


def _u_signal(k: int) -> float:
    return 3.0 * math.sin(3.0 * (k // 50) * HOLD) + 1.0


def _continuous_reference(d: PredictorDesign, horizon: float) -> np.ndarray:
    """The controller ODE (5.4), (5.10)-(5.12), (5.38)-(5.39) with continuous projection,
    driven by the smooth y(t) and the held u, integrated by Radau (rtol 1e-9)."""
    n, q = d.n, d.n_params
    lo, hi = d.theta_min[0], d.theta_max[0]
    tau = d.rho_dot_time_constant

    def f(t, z, u):
        wy, wu, xh, th, w = z[:n], z[n : 2 * n], z[2 * n : 3 * n + 1], z[3 * n + 1 : 3 * n + 1 + q], z[-1]
        y = _y_signal(t)
        phi = _phi(d, wy, wu[None, :], y)
        rho = phi @ phi
        k = d.k_base[0] + max(0.0, (rho - w) / tau / rho)
        x = np.concatenate([wy, [y]])
        e = d.p_row @ (x - xh)
        g = d.gamma * phi * e
        g = np.where(((th >= hi) & (g > 0)) | ((th <= lo) & (g < 0)), 0.0, g)
        dxh = d.a_m @ xh + d.b_m * (th @ phi + d.lam[0] * y) + k * (x - xh)
        return np.concatenate([d.a_f @ wy - d.b_f * y, d.a_f @ wu + d.b_f * u, dxh, g, [(rho - w) / tau]])

    st = initial_state(d, [_y_signal(0.0)], [0.0], [_u_signal(0)])
    z = np.concatenate([st.omega_y[0], st.omega_u[0], st.x_hat[0], st.theta[0], st.vector[st.layout.rho_filter]])
    per = int(round(HOLD / DT))
    out = []
    for j in range(int(round(horizon / HOLD))):
        t_eval = (j * per + np.arange(1, per + 1)) * DT
        sol = solve_ivp(f, (j * HOLD, (j + 1) * HOLD), z, method="Radau", rtol=1e-9, atol=1e-11,
                        t_eval=t_eval, args=(_u_signal(j * per),))
        assert sol.success
        out.append(sol.y.T)
        z = sol.y[:, -1]
    return np.concatenate(out)


def _sampled(d: PredictorDesign, steps: int) -> np.ndarray:
    st = initial_state(d, [_y_signal(0.0)], [0.0], [_u_signal(0)])
    out = []
    for k in range(steps):
        y = np.array([_y_signal((k + 1) * DT)])
        st, _, _ = predictor_step(d, st, y, np.array([_u_signal(k)]), np.zeros(1), DT)
        out.append(np.concatenate([st.omega_y[0], st.omega_u[0], st.x_hat[0], st.theta[0], st.vector[st.layout.rho_filter]]))
    return np.array(out)


@pytest.mark.parametrize("gamma", [1e4, 5e5])
def test_substepped_integration_matches_continuous_solution(gamma):
    """The 1 ms controller (backward Euler sub-steps, exact filters) against Radau.

    The bounds are tightened so the projection is active (sigma, alpha_3 and beta_3 reach a
    bound); the error is first order in the sub-step (halving it halves the theta error).
    """
    horizon = 0.5
    params = {"gamma": gamma, "sigma_min": -1.0, "sigma_max": 1.0}
    ref = _continuous_reference(design(**params), horizon)
    n = 4
    theta = slice(3 * n + 1, 3 * n + 10)
    assert np.isclose(ref[:, theta.stop - 1], -1.0, atol=1e-6).any()  # projection was active
    errors = {}
    for substeps in (5, 10, 20):
        sampled = _sampled(design(substeps=substeps, **params), ref.shape[0])
        err = np.abs(sampled - ref)
        errors[substeps] = err[:, theta].max()
        if substeps == 10:  # the default
            # omega: exact discretisation; the residual is the linear interpolation of the
            # smooth y across 1 ms (~ dt^2 |y''| / 8 through the filter): 2e-7 is 3x margin.
            assert err[:, : 2 * n].max() < 2e-7
            assert err[:, 2 * n : 3 * n + 1].max() < 2e-6  # y_hat, 2-4x margin
            # theta: 1.2-1.5e-4 observed (rates ~ sqrt(gamma h0) against 0.1 ms sub-steps).
            assert errors[substeps] < 3e-4
    assert errors[20] < 0.6 * errors[10] < 0.36 * errors[5]


# ---------------------------------------------------------------------------- wrapper


def _context(joints=("r_elbow_flex",), sample_time=DT, kind="joint") -> ControllerContext:
    return ControllerContext(joints=joints, muscles=("TRIlong", "BRA"), sample_time=sample_time, command_kind=kind)


def test_registered_and_wrapper_matches_pure_step():
    assert CONTROLLERS["predictor"] is PredictorController
    assert CONTROLLERS["predictor_mimo"] is PredictorMimoController
    params = {**EXAMPLE_581, "u_max": 1.0}
    ctrl = PredictorController(params, _context())
    d = ctrl.design
    y0, r0 = np.array([0.2]), np.array([0.6])
    ref = ReferenceSample(r0, np.zeros(1), np.zeros(1))
    obs = Observation(t=0.0, q=y0, applied=np.zeros(1))
    ctrl.reset(obs, ref)
    u = ctrl.compute(obs, ref)
    st = initial_state(d, y0, r0)
    st, u_pure, _ = predictor_step(d, st, y0, np.zeros(1), r0, 0.0)
    assert u[0] == u_pure[0]
    for k in range(1, 200):
        y = np.array([0.2 + 0.1 * math.sin(0.01 * k)])
        t = k * DT * (1.0 + 1e-9)  # runner clocks may jitter; snapped onto the sample time
        u = ctrl.compute(Observation(t=t, q=y, applied=u), ref)
        st, u_pure, it = predictor_step(d, st, y, u_pure, r0, DT)
        np.testing.assert_array_equal(u, u_pure)
    assert np.all(np.abs(u) <= 1.0)
    internals = ctrl.internals()
    assert internals["reference_model.r_elbow_flex"] == it.y_m[0]
    assert internals["prediction.r_elbow_flex"] == it.y_hat[0]
    assert internals["r_modified.r_elbow_flex"] == it.r_modified[0]
    assert internals["k"] == it.k[0]
    assert [internals[f"theta.{c}"] for c in range(9)] == it.theta[0].tolist()
    metrics = ctrl.metrics()
    assert set(metrics) == {"saturated_fraction", "prediction_error_rms", "model_following_error_rms"}
    assert 0.0 <= metrics["saturated_fraction"]["r_elbow_flex"] <= 1.0
    np.testing.assert_array_equal(ctrl.state.vector, st.vector)


def test_wrapper_rejects_wrong_context():
    with pytest.raises(ValueError, match="predictor: controls exactly one joint"):
        PredictorController({"h0": 1.0}, _context(joints=("a", "b")))
    with pytest.raises(ValueError, match="predictor: command_kind must be one of"):
        PredictorController({"h0": 1.0}, _context(kind="muscle"))
    with pytest.raises(ValueError, match="predictor_mimo: parameter beta_min is required"):
        PredictorMimoController({"h0": 1.0}, _context(joints=("a", "b")))
    ctrl = PredictorController({"h0": 1.0}, _context())
    ref = ReferenceSample(np.zeros(1), np.zeros(1), np.zeros(1))
    ctrl.reset(Observation(t=1.0, q=np.zeros(1), applied=np.zeros(1)), ref)
    with pytest.raises(ValueError, match="time went backwards"):
        ctrl.compute(Observation(t=0.5, q=np.zeros(1), applied=np.zeros(1)), ref)


def test_other_sample_intervals_use_their_own_discretisation():
    """A 2 ms step of a 1 ms design is exactly a step of the 2 ms design (same sub-steps)."""
    d1 = design()
    d2 = PredictorDesign.from_params(EXAMPLE_581, 2e-3)
    y, u, r = np.array([0.3]), np.array([0.5]), np.array([0.4])
    s1 = s2 = initial_state(d1, [0.1], [0.2])
    for _ in range(20):
        s1, u1, _ = predictor_step(d1, s1, y, u, r, 2e-3)
        s2, u2, _ = predictor_step(d2, s2, y, u, r, 2e-3)
    np.testing.assert_array_equal(s1.vector, s2.vector)
    s3, _, _ = predictor_step(d1, s1, y, u, r, 1e-3)
    assert not np.array_equal(s3.vector, s1.vector)
    s4, u4, _ = predictor_step(d1, s1, y, u, r, 0.0)  # dt = 0 recomputes the command only
    np.testing.assert_array_equal(s4.theta, s1.theta)
    np.testing.assert_array_equal(s4.x_hat, s1.x_hat)
    with pytest.raises(ValueError, match="dt must be >= 0"):
        predictor_step(d1, s1, y, u, r, -1e-3)
