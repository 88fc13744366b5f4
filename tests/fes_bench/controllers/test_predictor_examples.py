"""The predictor-based controller on the dissertation's plant-agnostic examples 5.8.1 and 5.8.2.

References: dissertation section 5.8 (plants, parameters, reference signals); a continuous-time
closed-loop solution (plant + controller ODE with continuous saturation and projection,
written out independently in this file) from SciPy's Radau solver. Plants are simulated
with a fixed-step RK4 (0.5 ms, the controller's command held over each 1 ms sample, as a
zero-order hold does), itself checked against SciPy's DOP853 here.

Figures measured when these tests were written (15 s runs, window t >= 3 s, y_m amplitude
= max |y_m| over the window, 0.967):
  gamma = 1e4: RMS |y - y_m| = 0.0119 (1.23 %), max 0.0262 (2.71 %), saturated 0.17 % after 5 s;
  gamma = 5e5: RMS 0.0086 (0.89 %), max 0.0169 (1.74 %), saturated 0 % after 5 s.
A continuous-time solution over 12 s gave 0.0107 / 0.0272 and 0.0084 / 0.0168 on [3, 12] s.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fes_bench.controllers.lti import poly_from_roots
from fes_bench.controllers.predictor import PredictorDesign, initial_state, predictor_step

DT = 1e-3
PLANT_SUBSTEPS = 2  # RK4 at 0.5 ms: plant poles are below 15 1/s

ALPHA_C = np.array([5.0, -5.0, 2.0, -0.2])
BETA_C = np.array([0.0, 0.0, 6.0, 2.0])
EXAMPLE_581 = {
    "filter_polynomial": poly_from_roots([-1.0] * 4),  # Delta(s) = (s + 1)^4
    "control_polynomial": poly_from_roots([0.0, -0.8, -1.0, -1.2]),  # Lambda(s)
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
    "u_max": 15.0,  # not printed; >= 15 keeps the start-up transient bounded
    "prefilter": [1.0, 2.0, 1.0],  # r passes 1/(s+1)^2 before the reference system
}


def _controller_canonical(denominator: np.ndarray, numerator: np.ndarray):
    """(A, B, C) with A the top-row companion of the denominator (the realisation tracked)."""
    n = denominator.size - 1
    a = np.zeros((n, n))
    a[0] = -denominator[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    b[0] = 1.0
    c = np.zeros(n)
    c[n - numerator.size :] = numerator
    return a, b, c


# Example 5.8.1: G(s) = (5s + 4) / ((s - 0.2)(s - 0.3)(s - 0.4)(s + 6)), relative degree 3.
A1, B1, C1 = _controller_canonical(np.poly([0.2, 0.3, 0.4, -6.0]), np.array([5.0, 4.0]))


def plant_581(t: float, xi: np.ndarray, u: float) -> np.ndarray:
    h = np.array(
        [
            math.cos(2 * t) + math.tanh(xi[1]),
            1 + 0.5 * math.sin(3 * t),
            0.2 * math.cos(0.2 * xi[0]),
            0.3 * math.sin(xi[2]) * math.cos(0.2 * xi[0] * xi[3]),
        ]
    )
    return A1 @ xi + B1 * u + h


# Example 5.8.2: G(s) = (6s + 2) / ((s - 0.5)(s - 0.6)(s - 0.7)) behind Q(s) = 1/(s + 15).
A2, B2, C2 = _controller_canonical(np.poly([0.5, 0.6, 0.7]), np.array([6.0, 2.0]))


def plant_582(t: float, x: np.ndarray, u_bar: float) -> np.ndarray:
    xi, u = x[:3], x[3]
    h = np.array([math.cos(t) * math.tan(xi[2]), 2 + math.sin(1.5 * t), 0.2 * math.cos(xi[1])])
    return np.concatenate([A2 @ xi + B2 * u + h, [-15.0 * u + u_bar]])


def rk4_hold(f: Callable, t: float, x: np.ndarray, u: float, dt: float, substeps: int) -> np.ndarray:
    """Advance ``x' = f(t, x, u)`` over ``dt`` with ``u`` held, by classical RK4."""
    h = dt / substeps
    for j in range(substeps):
        tt = t + j * h
        k1 = f(tt, x, u)
        k2 = f(tt + h / 2, x + h / 2 * k1, u)
        k3 = f(tt + h / 2, x + h / 2 * k2, u)
        k4 = f(tt + h, x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def closed_loop(params: dict, plant: Callable, c: np.ndarray, n_states: int, reference: Callable, horizon: float):
    """Sampled closed loop: at t_k read y_k, step the controller, hold its command over [t_k, t_k+1)."""
    d = PredictorDesign.from_params(params, DT)
    steps = int(round(horizon / DT))
    t = np.arange(steps) * DT
    x = np.zeros(n_states)
    out = {key: np.zeros(steps) for key in ("y", "y_m", "y_hat", "u", "u_s", "plant_input")}
    theta = np.zeros((steps, d.n_params))
    st = initial_state(d, [c @ x[: c.size]], [reference(0.0)])
    applied = np.zeros(1)
    for k in range(steps):
        y = np.array([c @ x[: c.size]])
        st, u_s, it = predictor_step(d, st, y, applied, np.array([reference(t[k])]), DT if k else 0.0)
        out["y"][k], out["y_m"][k], out["y_hat"][k] = y[0], it.y_m[0], it.y_hat[0]
        out["u"][k], out["u_s"][k] = it.u[0], u_s[0]
        out["plant_input"][k] = x[-1]
        theta[k] = it.theta[0]
        applied = u_s
        x = rk4_hold(plant, t[k], x, float(u_s[0]), DT, PLANT_SUBSTEPS)
    out["t"] = t
    out["theta"] = theta
    out["design"] = d
    return out


def _figures(run, start: float = 3.0):
    window = run["t"] >= start
    err = run["y"][window] - run["y_m"][window]
    amplitude = np.max(np.abs(run["y_m"][window]))
    return float(np.sqrt(np.mean(err**2)) / amplitude), float(np.max(np.abs(err)) / amplitude), float(amplitude)


def test_rk4_plant_harness_matches_dop853():
    """The plant integrator is not an error source: 1 s of Example 5.8.1's plant under a
    held input (changed every 0.1 s) agrees with DOP853 (rtol 1e-11) to 1e-9."""
    x = x_ref = np.array([0.1, -0.2, 0.3, 0.05])
    for block in range(10):
        u = 3.0 * math.sin(1.3 * block) + 2.0 * (block % 2)
        for k in range(100 * block, 100 * (block + 1)):
            x = rk4_hold(plant_581, k * DT, x, u, DT, PLANT_SUBSTEPS)
        span = (100 * block * DT, 100 * (block + 1) * DT)
        x_ref = solve_ivp(plant_581, span, x_ref, method="DOP853", rtol=1e-11, atol=1e-13, args=(u,)).y[:, -1]
        np.testing.assert_allclose(x, x_ref, atol=1e-9)


def _reference_581(t: float) -> float:
    return 3.0 * math.sin(2.0 * t)


@pytest.fixture(scope="module")
def runs_581():
    return {gamma: closed_loop({**EXAMPLE_581, "gamma": gamma}, plant_581, C1, 4, _reference_581, 15.0) for gamma in (1e4, 5e5)}


@pytest.mark.parametrize(
    ("gamma", "rms_bar", "max_bar"),
    [(1e4, 0.015, 0.03), (5e5, 0.01, 0.02)],  # the task's bars (1.5 %/3 % and 1 %/2 % of y_m)
)
def test_example_581_tracking(runs_581, gamma, rms_bar, max_bar):
    run = runs_581[gamma]
    rms, peak, amplitude = _figures(run)
    assert amplitude == pytest.approx(0.96, abs=0.02)  # r = 3 sin 2t through 1/(s+1)^2 and the reference model
    assert rms <= rms_bar and peak <= max_bar, (rms, peak)
    late = run["t"] >= 5.0
    assert np.mean(run["u"][late] != run["u_s"][late]) <= 0.02  # saturated <= 2 % of the time after 5 s
    d = run["design"]
    assert np.all(run["theta"] >= d.theta_min[0]) and np.all(run["theta"] <= d.theta_max[0])
    # The prediction error is small against the tracking error (fast adaptation).
    assert np.sqrt(np.mean((run["y"][late] - run["y_hat"][late]) ** 2)) < 1e-3 * amplitude


def test_example_581_transient_saturates_then_settles(runs_581):
    """The start-up transient hits the input limit (why u_max matters), later it does not."""
    run = runs_581[1e4]
    early = run["t"] < 3.0
    assert np.any(np.abs(run["u"][early]) > 15.0)
    assert np.all(np.abs(run["u_s"]) <= 15.0)


def _continuous_581(gamma: float, horizon: float):
    """Plant + controller of Example 5.8.1 in continuous time (saturation, projection and
    the reference modification applied continuously), Radau at rtol 1e-8."""
    d = PredictorDesign.from_params({**EXAMPLE_581, "gamma": gamma}, DT)
    n, q = 4, 9
    lo, hi = d.theta_min[0], d.theta_max[0]
    tau = d.rho_dot_time_constant
    k_c, k_g, u_max = d.k_c[0], d.k_g, d.u_max[0]

    def control(z):
        xi, wy, wu, th, pf = z[:4], z[4:8], z[8:12], z[17:26], z[27:29]
        y = C1 @ xi
        phi = np.concatenate([d.a_p @ wy - d.b_f * y, d.a_p @ wu, [1.0]])
        u = -d.k_f @ wu - k_c * (th @ phi + d.lam[0] * y - k_g * pf[1])
        return y, phi, u, min(max(u, -u_max), u_max)

    def f(t, z):
        xi, wy, wu, xh, th, w, pf, xm = z[:4], z[4:8], z[8:12], z[12:17], z[17:26], z[26], z[27:29], z[29:34]
        y, phi, u, u_s = control(z)
        rho = phi @ phi
        k = d.k_base[0] + max(0.0, (rho - w) / tau / rho)
        x = np.concatenate([wy, [y]])
        g = gamma * phi * (x - xh)[n]
        g = np.where(((th >= hi) & (g > 0)) | ((th <= lo) & (g < 0)), 0.0, g)
        r_mod = pf[1] + (u_s - u) / (k_c * k_g)
        return np.concatenate(
            [
                plant_581(t, xi, u_s),
                d.a_f @ wy - d.b_f * y,
                d.a_f @ wu + d.b_f * u_s,
                d.a_m @ xh + d.b_m * (th @ phi + d.lam[0] * y) + k * (x - xh),
                g,
                [(rho - w) / tau],
                [_reference_581(t) - 2 * pf[0] - pf[1], pf[0]],  # 1/(s+1)^2
                d.a_m @ xm + d.b_m * k_g * r_mod,
            ]
        )

    z0 = np.zeros(34)
    z0[17:26] = d.theta_0[0]
    z0[26] = 1.0  # rho(0) = 1: the filter at rest
    t_eval = np.arange(int(round(horizon / DT))) * DT
    sol = solve_ivp(f, (0.0, t_eval[-1]), z0, method="Radau", rtol=1e-8, atol=1e-9, t_eval=t_eval)
    assert sol.success
    y = sol.y[:4].T @ C1
    return sol.t, y, sol.y[33]


def test_example_581_sampled_matches_continuous_time(runs_581):
    """gamma = 5e5: the 1 ms controller follows the continuous-time closed loop.

    Over t in [3, 6] s the outputs differ by <= 1e-3 rad (4e-4 observed; the start-up
    transient, where the command saturates, is where the two drift apart by ~5e-3).
    """
    t, y, y_m = _continuous_581(5e5, 6.0)
    run = runs_581[5e5]
    window = (t >= 3.0) & (t < 6.0)
    assert np.max(np.abs(run["y"][: t.size][window] - y[window])) <= 1e-3
    assert np.max(np.abs(run["y_m"][: t.size][window] - y_m[window])) <= 1e-3


def _high_frequency_fraction(signal: np.ndarray, cutoff_hz: float) -> float:
    """Share of the signal's (mean-removed) power above ``cutoff_hz``."""
    s = signal - signal.mean()
    power = np.abs(np.fft.rfft(s)) ** 2
    freq = np.fft.rfftfreq(s.size, DT)
    return float(power[freq > cutoff_hz].sum() / power.sum())


def test_example_582_filtered_control_is_smooth():
    """Example 5.8.2: 3rd-order plant with relative degree 2 behind Q(s) = 1/(s+15), seen as
    order 4 / relative degree 3 and driven by Example 5.8.1's controller with the "bad"
    adaptation gamma = 5e4, h0 = 1.

    Deviations (the printed ones diverge here): sigma bounds +-50 (the constant disturbance
    2 + sin 1.5t needs sigma beyond 20) and u_max = 200 on the virtual control (holding the
    unstable plant needs u_bar ~ 100, i.e. u ~ 7 after Q). Reference: 3 sin 2t.

    Measure: share of power above 10 Hz over the 15 s run (the reference is at 0.32 Hz). The
    virtual control switches between its limits during the start-up; the plant input
    u = Q u_bar carries an order of magnitude less high-frequency power.
    """
    params = {**EXAMPLE_581, "gamma": 5e4, "h0": 1.0, "sigma_min": -50.0, "sigma_max": 50.0, "u_max": 200.0}
    run = closed_loop(params, plant_582, C2, 4, _reference_581, 15.0)
    u_bar, u = run["u_s"], run["plant_input"]
    start = run["t"] < 3.0
    assert np.any(np.abs(run["u"][start]) > 200.0)  # the virtual control saturates (bang-bang)
    hf_bar, hf_u = _high_frequency_fraction(u_bar, 10.0), _high_frequency_fraction(u, 10.0)
    assert hf_u < 0.005  # 0.13 % observed
    assert hf_u < 0.2 * hf_bar  # 1.96 % for u_bar: 15x more
    # Total variation per second after the transient: u is as smooth as a 2 rad/s sinusoid
    # of its amplitude (2 A w / pi ~ 4 1/s), not chattering.
    late = run["t"] >= 5.0
    tv_u = np.sum(np.abs(np.diff(u[late]))) / 10.0
    amplitude = (u[late].max() - u[late].min()) / 2
    assert tv_u < 2.0 * (2 * amplitude * 2.0 / math.pi)
    rms, peak, _ = _figures(run, 5.0)
    assert rms < 0.07 and peak < 0.12  # 5.3 % / 9.6 % observed: poorer tuning, poorer tracking
