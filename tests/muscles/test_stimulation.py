"""The FES stimulation models (``muscles.stimulation``): exactness, defaults, fatigue, normalisation, API.

References: Ding et al. 2003 (J. Electromyogr. Kinesiol. 13:575), Ding et al. 2007 (Muscle Nerve
36:214), Hmed et al. 2018 (Comput. Biol. Med. 101:218), Veltink et al. 1992 (IEEE TBME 39:368),
Riener & Veltink 1998 (IEEE TBME 45:105), and cocofest (github pyomeca/cocofest) ``cocofest/models``.
cocofest's own test numbers are reproduced in ``test_stimulation_cocofest.py``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from muscles import stimulation as st
from muscles.stimulation import (
    Ding2003Params,
    Ding2007Params,
    Hmed2018Params,
    StimulationModel,
    Veltink1992Params,
    ding2003,
    ding2007,
    get_stimulation_model,
    hmed2018,
    kernels,
    register_stimulation_model,
    simulate_train,
    stimulation_models,
    veltink1992,
)

MODULES = {"ding2003": ding2003, "ding2007": ding2007, "hmed2018": hmed2018}


# ----------------------------------------------------------------------------- reference
def reference_ding(name: str, params, pulse_times, values, t_eval, fatigue: bool) -> np.ndarray:
    """F at ``t_eval`` from Ding 2003 eqs. 1-2 (+5, 9, 11) with CN's derivative written as cocofest writes it:
    the sum over *all* pulses so far, ``(1/tau_c) sum_i lambda_i R_i exp(-(t - t_i)/tau_c) - CN/tau_c``,
    integrated by ``solve_ivp`` (DOP853, rtol 1e-10) piecewise between pulses. R0 = Km(t_i) + 1.04.
    """
    p = params
    a0 = p.a_scale if name == "ding2007" else p.a_rest
    y = np.array([0.0, 0.0, a0, p.tau1_rest, p.km_rest])
    applied_t: list[float] = []
    applied_w: list[float] = []  # lambda_i R_i
    g = 0.0 if name == "ding2007" else 1.0
    out = np.full(len(t_eval), np.nan)
    t_eval = np.asarray(t_eval)

    def rhs(t, yy, g):
        cn, f, a, tau1, km = yy
        ssum = sum(w * math.exp(-(t - ti) / p.tau_c) for ti, w in zip(applied_t, applied_w))
        x = cn / (km + cn)
        d = [(ssum - cn) / p.tau_c, a * g * x - f / (tau1 + p.tau2 * x), 0.0, 0.0, 0.0]
        if fatigue:
            d[2] = -(a - a0) / p.tau_fat + p.alpha_a * f
            d[3] = -(tau1 - p.tau1_rest) / p.tau_fat + p.alpha_tau1 * f
            d[4] = -(km - p.km_rest) / p.tau_fat + p.alpha_km * f
        return d

    edges = list(pulse_times) + [t_eval[-1] + 1e-12]
    t = 0.0
    for k, te in enumerate(edges):
        if te > t:
            sel = (t_eval >= t) & (t_eval < te) if k < len(pulse_times) else (t_eval >= t)
            sol = solve_ivp(rhs, (t, te), y, method="DOP853", rtol=1e-10, atol=1e-10, args=(g,),
                            t_eval=t_eval[sel], dense_output=False)
            out[sel] = sol.y[1]
            y = solve_ivp(rhs, (t, te), y, method="DOP853", rtol=1e-10, atol=1e-10, args=(g,)).y[:, -1]
            t = te
        if k == len(pulse_times):
            break
        v = values[k]
        lam = 1.0
        if name == "ding2007":
            gk = 1 - math.exp(-(v - p.pd0) / p.pdt)
            if gk <= 0:
                continue
            g = gk
        elif name == "hmed2018":
            lam = p.ar * (math.tanh(p.bs * (v - p.i_s)) + p.cr)
            if lam <= 0:
                continue
        r0 = y[4] + p.r0_km_relationship
        ri = 1.0 if not applied_t else 1 + (r0 - 1) * math.exp(-(te - applied_t[-1]) / p.tau_c)
        applied_t.append(te)
        applied_w.append(lam * ri)
    return out


def run(name: str, params, pulse_times, values, t_eval, fatigue=False, max_step=st.MAX_STEP) -> np.ndarray:
    """F at ``t_eval`` from the model, advanced sample to sample with ``advance`` (1-muscle state)."""
    mod = MODULES[name]
    x = mod.initial_state(params)
    pulse_times = np.asarray(pulse_times, float)
    values = np.asarray(values, float)
    out = []
    t = 0.0
    for te in t_eval:
        sel = (pulse_times >= t) & (pulse_times < te)
        x = mod.advance(x, params, t0=t, t1=te, pulse_times=pulse_times[sel], pulse_values=values[sel],
                        fatigue=fatigue, max_step=max_step)
        t = te
        out.append(x[kernels.R_F, 0])
    return np.array(out)


IRREGULAR = np.array([0.0, 0.0123, 0.0173, 0.0504, 0.09, 0.0907, 0.14, 0.2, 0.2333, 0.31, 0.3355])
VALUES = {
    "ding2003": np.ones(IRREGULAR.size),
    "ding2007": np.array([600, 200, 450, 100, 300, 350, 600, 250, 500, 150, 400]) * 1e-6,  # 100 us: no pulse
    "hmed2018": np.array([130, 40, 90, 10, 60, 70, 130, 50, 100, 30, 80.0]),  # 10 mA: below threshold
}


# ----------------------------------------------------------------------------- exactness
@pytest.mark.parametrize("fatigue", [False, True])
@pytest.mark.parametrize("name", ["ding2003", "ding2007", "hmed2018"])
def test_recursive_cn_matches_the_all_pulses_sum(name, fatigue):
    """The recursive, exact CN sum + RK4 (0.5 ms) agrees with the all-pulses sum integrated at rtol 1e-10.

    Irregular train (doublet at 0.09/0.0907 s, simultaneous-ish pulses, sub-threshold pulses), sampled at
    1 kHz plus off-grid times. Tolerance 5e-4 N on forces of 150-230 N (~2e-6 relative): the fastest
    time scale of eq. 2 is right after a pulse, where x = CN/(Km + CN) saturates within
    ~Km tau_c ~ 1.5-2 ms, and RK4 at h = 0.5 ms leaves 5e-5 N (ding2003, hmed2018) to 1.9e-4 N
    (ding2007, tau_c = 11 ms) there; at h = 0.1 ms all cases drop to the reference's own ~2e-7 N floor
    (measured), i.e. the difference is RK4's, not the CN sum's. A transducer resolves ~0.1 N.
    """
    params = MODULES[name].Params()
    t_eval = np.sort(np.r_[np.arange(1, 501) * 1e-3, 0.01234567, 0.0907001, 0.2000004])
    ours = run(name, params, IRREGULAR, VALUES[name], t_eval, fatigue)
    ref = reference_ding(name, params, IRREGULAR, VALUES[name], t_eval, fatigue)
    assert np.abs(ours - ref).max() < 5e-4
    assert ref.max() > 50  # a real response was compared


def test_rk4_converges_at_fourth_order():
    """Halving the sub-step divides the error by ~16 (RK4); at the default 0.5 ms the error is < 1e-4 N.

    Error against a 0.01 ms run of a fatiguing 33 Hz train (forces ~250 N; measured 1.8e-5 N at
    0.5 ms, < 1e-7 relative). The ratio approaches 16 from below (13.6 between 0.5 and 0.25 ms):
    the asymptotic regime is reached once h is well below the ~2 ms post-pulse time scale.
    """
    params = Ding2003Params()
    times = np.arange(0, 0.5, 1 / 33)
    t_eval = np.array([0.1, 0.25, 0.5])
    fine = run("ding2003", params, times, np.ones(times.size), t_eval, True, max_step=1e-5)
    errs = [np.abs(run("ding2003", params, times, np.ones(times.size), t_eval, True, max_step=h) - fine).max()
            for h in (1e-3, 5e-4, 2.5e-4, 1.25e-4)]
    ratios = [errs[i] / errs[i + 1] for i in range(3)]
    assert all(12 < r < 20 for r in ratios[1:]), (errs, ratios)
    assert errs[1] < 1e-4


def test_pulses_between_samples_act_at_their_exact_time():
    """A single twitch from rest is time-invariant: a pulse at 0.1 ms gives F(t) = F_0(t - 0.1 ms).

    F_0 (pulse at t = 0) is sampled off-grid at t - 0.1 ms; tolerance 1e-7 N (RK4 only). The shift
    itself changes the 1 kHz samples by F' x 0.1 ms (> 0.1 N on the rising edge), so rounding the
    pulse to the grid would fail the first assertion.
    """
    params = Ding2003Params()
    grid = np.arange(1, 201) * 1e-3
    shifted = run("ding2003", params, [1e-4], [1.0], grid)
    reference = run("ding2003", params, [0.0], [1.0], grid - 1e-4)
    on_grid = run("ding2003", params, [0.0], [1.0], grid)
    assert np.abs(shifted - reference).max() < 1e-7
    assert np.abs(shifted - on_grid).max() > 0.1


def test_chunked_advance_equals_one_shot_train():
    """1 ms controller periods chained through ``advance`` equal ``simulate_train`` at the same samples."""
    r = simulate_train("ding2007", frequency_hz=37.0, duration=0.3, pulse_width=350e-6, fatigue=True)
    f = run("ding2007", Ding2007Params(), np.arange(12) / 37.0, np.full(12, 350e-6), r["time"][1:], True)
    np.testing.assert_allclose(f, r["force"][1:], rtol=0, atol=1e-9)


def test_advance_is_pure_and_vectorised_over_muscles():
    """Per-muscle params: column j of a 3-muscle run equals a 1-muscle run with muscle j's values."""
    a = np.array([2500.0, 3009.0, 3500.0])
    km = np.array([0.09, 0.103, 0.12])
    multi = Ding2003Params(a_rest=a, km_rest=km)
    x0 = ding2003.initial_state(multi)
    assert x0.shape == (8, 3)
    times = np.array([0.0, 0.01, 0.03, 0.05])
    vals = np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1.0]])  # 0: that muscle gets no pulse
    x = ding2003.advance(x0, multi, t0=0.0, t1=0.08, pulse_times=times, pulse_values=vals, fatigue=True)
    assert np.all(x0[kernels.R_F] == 0)  # the input state is not modified
    for j in range(3):
        pj = Ding2003Params(a_rest=a[j], km_rest=km[j])
        sel = vals[:, j] > 0
        xj = ding2003.advance(ding2003.initial_state(pj), pj, t0=0.0, t1=0.08, pulse_times=times[sel],
                              fatigue=True)
        np.testing.assert_allclose(x[:, j], xj[:, 0], rtol=1e-13, atol=0)


def test_advance_rejects_bad_arguments():
    p = Ding2003Params()
    x = ding2003.initial_state(p, 2)
    with pytest.raises(ValueError, match="pulse_times"):
        ding2003.advance(x, p, t0=0.0, t1=0.001, pulse_times=[0.001])  # t1 belongs to the next period
    with pytest.raises(ValueError, match="pulse_times"):
        ding2003.advance(x, p, t0=0.0, t1=0.01, pulse_times=[0.005, 0.002])
    with pytest.raises(ValueError, match="state"):
        ding2003.advance(x[:5], p, t0=0.0, t1=0.001)
    with pytest.raises(ValueError, match="pulse_values"):
        ding2003.advance(x, p, t0=0.0, t1=0.01, pulse_times=[0.0, 0.001], pulse_values=np.ones((2, 3)))
    with pytest.raises(ValueError, match="params"):
        ding2003.advance(x, Ding2003Params(a_rest=[1.0, 2.0, 3.0]), t0=0.0, t1=0.001)
    with pytest.raises(ValueError, match="tau_c"):
        Ding2003Params(tau_c=0.0)
    with pytest.raises(ValueError, match="different lengths"):
        Ding2003Params(a_rest=[1.0, 2.0], km_rest=[0.1, 0.1, 0.1])
    assert Ding2003Params(a_rest=[1.0, 2.0]) == Ding2003Params(a_rest=np.array([1.0, 2.0]))


# ----------------------------------------------------------------------------- defaults
PUBLISHED = {
    # Ding 2003 (Table of parameters) as cocofest ding2003.py / ding2003_with_fatigue.py encode them, in SI.
    Ding2003Params: dict(tau_c=0.020, r0_km_relationship=1.04, a_rest=3009.0, tau1_rest=0.050957, tau2=0.060,
                         km_rest=0.103, alpha_a=-4.0 * 10e-2, alpha_tau1=2.1 * 10e-6, alpha_km=1.9 * 10e-6,
                         tau_fat=127.0),
    # Ding 2007 via cocofest ding2007.py (+ Ding 2003 fatigue coefficients, ding2007_with_fatigue.py).
    Ding2007Params: dict(tau_c=0.011, r0_km_relationship=1.04, a_scale=4920.0, pd0=0.000131405, pdt=0.000194138,
                         tau1_rest=0.060601, tau2=0.001, km_rest=0.137, alpha_a=-0.4, alpha_tau1=2.1e-5,
                         alpha_km=1.9e-5, tau_fat=127.0, pulse_width_max=600e-6),
    # Hmed 2018 via cocofest hmed2018.py (force/fatigue parameters inherited from Ding 2003).
    Hmed2018Params: dict(tau_c=0.020, a_rest=3009.0, tau1_rest=0.050957, tau2=0.060, km_rest=0.103, ar=0.586,
                         bs=0.026, i_s=63.1, cr=0.833, tau_fat=127.0),
    # Veltink 1992 + Riener fatigue via cocofest veltink1992.py / veltink1992_and_riener1998.py.
    Veltink1992Params: dict(ta=0.26, i_threshold=20.0, i_saturation=60.0, mu_min=0.2, t_fat=30.0, t_rec=50.0),
}


@pytest.mark.parametrize("cls", list(PUBLISHED))
def test_defaults_are_the_published_values(cls):
    p = cls()
    first = dataclasses.fields(p)[0].name
    assert p == cls() and p != dataclasses.replace(p, **{first: getattr(p, first) * 2})
    for k, v in PUBLISHED[cls].items():
        assert getattr(p, k) == pytest.approx(v, rel=1e-12), k


def test_ding2003_tau2_choice_reproduces_cocofest_fmax():
    """tau2 = 60 ms (cocofest), not 100 ms (secondary source): cocofest's ``fmax = 315.5 N at 100 Hz`` holds.

    Our F_tet is the peak of the exact steady 100 Hz response: 311.0 N, 1.4 % below 315.5 N
    (cocofest's figure comes from its own truncated-sum RK4 runs; tolerance 2 %). With 100 ms it
    would be > 25 % off, so the documented reason for the choice is checked.
    """
    assert Ding2003Params().tau2 == 0.060
    assert "60 ms" in ding2003.__doc__ and "315.5" in ding2003.__doc__
    assert ding2003.fused_tetanic_force()[0] == pytest.approx(315.5, rel=0.02)
    assert abs(ding2003.fused_tetanic_force(Ding2003Params(tau2=0.100))[0] / 315.5 - 1) > 0.25
    # Ding 2007: cocofest's ``fmax = 248 N at 100 Hz and 600 us`` (tolerance 1 %; measured 246.8 N).
    assert ding2007.fused_tetanic_force()[0] == pytest.approx(248.0, rel=0.01)


def test_hmed2018_threshold_is_cocofest_min_pulse_intensity():
    """cocofest ``min_pulse_intensity`` = artanh(-cr)/bs + Is: lambda vanishes there (17.09 mA)."""
    p = Hmed2018Params()
    assert p.intensity_threshold == pytest.approx(math.atanh(-0.833) / 0.026 + 63.1, rel=1e-12)
    assert hmed2018.intensity_factor(p.intensity_threshold, p) == pytest.approx(0.0, abs=1e-12)
    assert hmed2018.intensity_factor(p.intensity_threshold - 1, p) == 0.0  # clipped, never negative


# ----------------------------------------------------------------------------- fatigue
def test_ding2003_fatigue_over_a_long_train():
    """120 s at 33 Hz (Ding 2003's protocol scale): force decays; A falls, tau1 and Km rise (eqs. 5, 9, 11).

    Signs: alpha_A < 0, alpha_tau1 > 0, alpha_Km > 0 with F > 0. Without fatigue the force plateau
    is steady and A, tau1, Km stay exactly at rest.
    """
    r = simulate_train("ding2003", frequency_hz=33.0, duration=120.0, fatigue=True, rate_hz=100.0)
    peaks = [r["force"][(r["time"] >= t) & (r["time"] < t + 1)].max() for t in (1, 30, 60, 119)]
    assert peaks[0] > peaks[1] > peaks[2] > peaks[3]
    assert peaks[3] < 0.5 * peaks[0]
    assert np.all(np.diff(r["a"][1:]) < 0) and r["a"][-1] < 0.5 * 3009
    assert np.all(np.diff(r["tau1"][1:]) > 0) and np.all(np.diff(r["km"][1:]) > 0)
    off = simulate_train("ding2003", frequency_hz=33.0, duration=120.0, fatigue=False, rate_hz=100.0)
    assert np.all(off["a"] == 3009.0) and np.all(off["tau1"] == 0.050957) and np.all(off["km"] == 0.103)
    last = [off["force"][(off["time"] >= t) & (off["time"] < t + 1)].max() for t in (10, 119)]
    assert last[0] == pytest.approx(last[1], rel=1e-9)


@pytest.mark.parametrize("name, kwargs, fatigue_state, direction", [
    ("ding2007", dict(pulse_width=400e-6), "a", -1),
    ("hmed2018", dict(current=90.0), "a", -1),
    ("veltink1992", dict(current=50.0), "mu", -1),
])
def test_fatigue_reduces_force(name, kwargs, fatigue_state, direction):
    on = simulate_train(name, frequency_hz=33.0, duration=60.0, fatigue=True, rate_hz=100.0, **kwargs)
    off = simulate_train(name, frequency_hz=33.0, duration=60.0, fatigue=False, rate_hz=100.0, **kwargs)
    assert on["force"][-1] < 0.9 * off["force"][-1]
    s = on[fatigue_state][1:]
    assert np.all(direction * np.diff(s[50:]) > 0)
    assert np.all(off[fatigue_state] == off[fatigue_state][0])


def test_veltink_derivatives_match_cocofest_numbers():
    """cocofest tests/shard1/test_models_dynamics_without_bioptim.py::test_veltink1992_dynamics:
    a_dot(a=0.6, u=0.75) = 0.576923, mu_dot(a=0.6, mu=0.09) = 0.00948, normalize_current(50) = 0.75.
    Finite difference over 1e-7 s (error ~1e-7 relative)."""
    p = Veltink1992Params()
    assert veltink1992.recruitment(50.0, p) == pytest.approx(0.75)
    x = veltink1992.initial_state(p)
    x[kernels.V_A], x[kernels.V_MU], x[kernels.V_U], x[kernels.V_TLAST] = 0.6, 0.09, 0.75, 0.0
    dt = 1e-7
    y = veltink1992.advance(x, p, t0=0.0, t1=dt, fatigue=True)
    assert (y[kernels.V_A, 0] - 0.6) / dt == pytest.approx(0.576923076923077, rel=1e-5)
    assert (y[kernels.V_MU, 0] - 0.09) / dt == pytest.approx(0.00948, rel=1e-5)


def test_veltink_recruitment_lapses_without_pulses():
    """The held recruitment lasts ``hold_time`` after the last pulse, then the activation decays with T_a."""
    p = Veltink1992Params()
    x = veltink1992.advance(veltink1992.initial_state(p), p, t0=0.0, t1=1.0, pulse_times=np.arange(0, 1, 0.02),
                            pulse_values=60.0)
    a1 = x[kernels.V_A, 0]
    assert a1 == pytest.approx(1 - math.exp(-1.0 / 0.26), rel=1e-9)  # exact exponential lag
    y = veltink1992.advance(x, p, t0=1.0, t1=2.0)
    # held until 0.98 + 0.1 s, then decays for 0.92 s
    expect = 1 - (1 - a1) * math.exp(-0.08 / 0.26)
    assert y[kernels.V_A, 0] == pytest.approx(expect * math.exp(-0.92 / 0.26), rel=1e-9)
    assert y[kernels.V_U, 0] == 0.0


# ----------------------------------------------------------------------------- normalisation
@pytest.mark.parametrize("name", ["ding2003", "ding2007", "hmed2018", "veltink1992"])
def test_normalised_force_stays_below_one(name):
    """Constant rested trains at 1-100 Hz (max modulation, ripple included) never exceed F_tet.

    F_tet is the *peak* of the steady 100 Hz tetanus; the Ding-family force grows with frequency
    (CN summation, R_i enhancement), so every lower frequency peaks lower. 1 ms sampling; the
    20-50 Hz band (normal FES) is where the engine works. Tolerance: none (strict <= 1 + 1e-9).
    """
    model = get_stimulation_model(name)()
    f_tet = model.fused_tetanic_force()[0]
    for f in (1, 5, 10, 20, 25, 30, 33, 40, 50, 70, 100):
        r = simulate_train(name, frequency_hz=f, duration=2.0, rate_hz=2000.0)
        assert r["force"].max() / f_tet <= 1 + 1e-9, f
    r = simulate_train(name, frequency_hz=20, duration=2.0, rate_hz=2000.0)
    assert r["force"].max() / f_tet > 0.3  # the check is not vacuous
    if name != "veltink1992":  # above 100 Hz the Ding family exceeds F_tet (2-4 %): hence the clip in the coupling
        assert simulate_train(name, frequency_hz=150, duration=2.0, rate_hz=3000.0)["force"].max() / f_tet > 1.01


@pytest.mark.parametrize("name, tol", [("ding2007", 1e-6), ("hmed2018", 5e-5), ("veltink1992", 1e-9)])
def test_intensity_for_force_round_trip(name, tol):
    """value = intensity_for_force(fraction) gives a steady mean force of fraction x F_tet at 33 Hz.

    Tolerances: ding2007 is exact in closed form (force linear in A), so only the steady-state
    window (1e-6); hmed2018 interpolates a 257-node table (error ~ curvature x spacing^2 ~ 1e-4);
    veltink1992 is exact. The fractions stay below the 33 Hz maximum (~0.85 of F_tet).
    """
    model = get_stimulation_model(name)()
    f_tet = model.fused_tetanic_force()[0]
    fractions = np.array([0.05, 0.2, 0.4, 0.6, 0.75])
    values = model.intensity_for_force(fractions, 33.0)
    assert np.all(np.diff(values) > 0)
    for frac, v in zip(fractions, values):
        kw = {"pulse_width": float(v)} if name == "ding2007" else {"current": float(v)}
        # veltink1992 settles with T_a = 0.26 s: 6 s leave e^-23 of the transient
        duration = 6.0 if name == "veltink1992" else 3.0
        r = simulate_train(name, frequency_hz=33.0, duration=duration, rate_hz=33.0 * 200, **kw)
        last = r["time"] >= duration - 1 / 33.0
        mean = r["force"][last][:-1].mean() if name != "veltink1992" else r["force"][-1]
        assert mean / f_tet == pytest.approx(frac, abs=tol), (frac, v)
    # beyond the reachable maximum the value saturates at the model's maximum
    assert model.intensity_for_force(1.0, 33.0) == pytest.approx(model.max_value)
    with pytest.raises(ValueError, match="fraction"):
        model.intensity_for_force(1.2, 33.0)


def test_ding2003_has_no_recruitment_curve():
    with pytest.raises(NotImplementedError, match="pulse_times"):
        st.Ding2003().intensity_for_force(0.5, 33.0)


# ----------------------------------------------------------------------------- registry
def test_registry_names_and_modulations():
    models = stimulation_models()
    assert sorted(models) == ["ding2003", "ding2007", "hmed2018", "veltink1992"]
    assert {n: c.modulation for n, c in models.items()} == {
        "ding2003": "pulse_times", "ding2007": "pulse_width", "hmed2018": "intensity", "veltink1992": "current"}
    for cls in models.values():
        assert issubclass(cls, StimulationModel) and dataclasses.is_dataclass(cls.Params)
        with pytest.raises(dataclasses.FrozenInstanceError):
            cls.Params().tau_fat = 1.0  # type: ignore[misc]
        m = cls(fatigue=True)
        assert m.fatigue is True and m.initial_state(6).shape == (len(cls.state_rows), 6)


def test_registry_rejects_duplicates_and_lists_names_on_a_miss():
    with pytest.raises(ValueError, match="already registered"):
        register_stimulation_model(type("Dup", (st.Ding2003,), {}))
    with pytest.raises(KeyError, match="ding2003, ding2007, hmed2018, veltink1992"):
        get_stimulation_model("ding2004")


# ----------------------------------------------------------------------------- simulate_train
def test_simulate_train_shapes_and_grid():
    r = simulate_train("ding2003", frequency_hz=33.0, duration=0.5)
    assert set(r) == {"time", "force", "cn", "f", "a", "tau1", "km"}
    assert r["time"].shape == (501,) and all(v.shape == (501,) for v in r.values())
    np.testing.assert_array_equal(r["time"], np.arange(501) / 1000.0)
    assert r["force"][0] == 0.0 and r["force"][1] > 0  # pulse at t = 0 shows from the second sample
    np.testing.assert_array_equal(r["force"], r["f"])
    v = simulate_train("veltink1992", frequency_hz=40, duration=0.25, current=45.0, rate_hz=200.0)
    assert set(v) == {"time", "force", "a", "mu"} and v["time"].shape == (51,)
    multi = simulate_train("ding2003", frequency_hz=20, duration=0.1, params=Ding2003Params(a_rest=[2000., 3000.]))
    assert multi["force"].shape == (101, 2)


@pytest.mark.parametrize("kwargs, argument", [
    (dict(model_name="ding2004"), "model_name"),
    (dict(frequency_hz=0.0), "frequency_hz"),
    (dict(frequency_hz=float("nan")), "frequency_hz"),
    (dict(frequency_hz=5000.0), "frequency_hz"),
    (dict(duration=-1.0), "duration"),
    (dict(duration="1"), "duration"),
    (dict(rate_hz=0), "rate_hz"),
    (dict(fatigue="yes"), "fatigue"),
    (dict(pulse_width=300e-6), "pulse_width"),  # ding2003 reads pulse times only
    (dict(model_name="ding2007", pulse_width=300.0), "pulse_width"),  # microseconds by mistake
    (dict(model_name="ding2007", current=30.0), "current"),
    (dict(model_name="hmed2018", current=-5.0), "current"),
    (dict(model_name="hmed2018", pulse_width=3e-4), "pulse_width"),
    (dict(params=Ding2007Params()), "params"),
])
def test_simulate_train_rejects_bad_inputs(kwargs, argument):
    args = dict(model_name="ding2003", frequency_hz=33.0, duration=1.0)
    args.update(kwargs)
    name = args.pop("model_name")
    with pytest.raises(ValueError, match=f"^{argument}:"):
        simulate_train(name, **args)
