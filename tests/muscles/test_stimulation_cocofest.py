"""cocofest's own test numbers, reproduced by ``muscles.stimulation``.

Source: cocofest (github pyomeca/cocofest, HEAD 0eb2354), ``tests/shard1/test_ivp.py`` (force
curves of 1 s trains) and ``tests/shard1/test_models_dynamics_without_bioptim.py`` (derivatives
at given states). The numbers below are copied from those files.

cocofest integrates with RK4 at 10 steps per inter-pulse interval (1/330 s here) and a sum
truncated to the last 10 pulses; we integrate CN exactly and F with RK4 at <= 0.5 ms. A
re-implementation of cocofest's scheme (``cocofest_scheme``) reproduces its numbers to 1e-6 N (1e-9 N at 10 Hz),
which shows that the remaining ~0.03 N between cocofest and us is cocofest's 3 ms RK4 step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from muscles.stimulation import (
    Ding2003Params,
    Ding2007Params,
    Hmed2018Params,
    ding2003,
    ding2007,
    hmed2018,
    kernels,
)
from muscles.stimulation.base import run_packed

STIM = np.linspace(0, 1, 34)  # cocofest test_ivp.py: stim_time = np.linspace(0, 1, 34)

# cocofest test_ivp.py, F at the tested nodes t = k/33 s (k = 0..33).
COCOFEST_F = {
    ("ding2003", False): [
        0.0, 56.30834295477824, 107.87317965806251, 148.17485505144225, 178.73035920955502, 201.6499607806392,
        218.77104245557604, 231.5405877835894, 241.05914647704896, 248.1529497509755, 253.43931150149805,
        257.3786585294478, 260.31420000999896, 262.50171580794563, 264.1318144174064, 265.3465352160571,
        266.2517237252118, 266.9262542210047, 267.42890243490444, 267.80346700703456, 268.08258591117317,
        268.29058038911853, 268.4455742007614, 268.56107285190177, 268.6471404069466, 268.7112764289543,
        268.75906945986844, 268.7946839824481, 268.8212232956977, 268.8409999232289, 268.8557371167964,
        268.86671901317396, 268.87490252840666, 268.88100073943167],
    ("ding2003", True): [
        0.0, 56.30597484805479, 107.85873390605241, 148.1414604844786, 178.67945759630845, 201.59045442765145,
        218.716328484854, 231.5056501251912, 241.05844352897964, 248.19916026990384, 253.54276340362148,
        257.5472232923092, 260.55346579154696, 262.8153013014773, 264.52173135724735, 265.81354370376124,
        266.7956504424266, 267.546260721029, 268.12370121361846, 268.57148892477477, 268.9221053497975,
        269.19980544397566, 269.4227090302129, 269.6043585677413, 269.75487991975274, 269.8818476589967,
        269.99093039266296, 270.08637223755454, 270.17135220287156, 270.24825255735533, 270.318859318314,
        270.3845120962799, 270.4462161371346, 270.5047261349804],
    ("ding2007", False): [
        0.0, 22.775617489789315, 42.34758582223616, 57.93428248212732, 70.69670613158615, 81.51629755778552,
        90.95988236550876, 99.3865944648236, 107.02671827640745, 114.0311192223002, 120.50155510568823,
        126.50921778793361, 132.10608345273684, 137.33187256130657, 142.21832914607666, 146.79186263536624,
        151.0751887631101, 155.08835802815042, 158.84940880752916, 162.3747898807743, 165.67964077705224,
        168.77798397631756, 171.68286201506936, 174.406439742243, 176.96008415362874, 179.35442945938723,
        181.59943212235214, 183.70441882107167, 185.6781291993707, 187.52875459419036, 189.26397352121296,
        190.89098444300765, 192.4165361859368, 193.8469562724926],
    ("ding2007", True): [
        0.0, 22.775556557690887, 42.34881706753852, 57.942068375807814, 70.71989889120825, 81.56613720628856,
        91.04899039889378, 99.52831255841697, 107.23470721327949, 114.31911590039098, 120.8832160386713,
        126.99800794594817, 132.71518973956375, 138.07413274182338, 143.10617268440373, 147.83726224635006,
        152.28962218508616, 156.4827795389792, 160.43422980792235, 164.15986767084058, 167.67427452696046,
        170.99091684886454, 174.12228842083013, 177.08001677524058, 179.87494634772986, 182.5172061083052,
        185.01626650936788, 187.38098880238422, 189.61966867417098, 191.74007547380572, 193.74948787884853,
        195.65472658522458, 197.46218443790778, 199.1778543122337],
    ("hmed2018", False): [
        0.0, 2.931941488405683, 10.343849939688235, 21.555913710024903, 35.42243035947065, 50.98451040876859,
        67.50362133733857, 84.40784058933676, 101.25033615102208, 117.68445078882532, 133.44789449421344,
        148.3508563909385, 162.26560110715675, 175.1166836815902, 186.87164118892403, 197.5322886229341,
        207.12679960435145, 215.70271407635684, 223.3209475243321, 230.05080906740574, 235.96598157007142,
        241.14137937396714, 245.65077756197167, 249.5650980594211, 252.95123896492407, 255.87134104972608,
        258.3823966517354, 260.53611914415416, 262.3790043291961, 263.9525275727038, 265.29343173891436,
        266.4340707760552, 267.40278210028987, 268.224267798157],
    ("hmed2018", True): [
        0.0, 2.931932242446827, 10.343645642459522, 21.554714949147243, 35.418463733219085, 50.975005471405844,
        67.48513662634976, 84.37683464849633, 101.20383555828413, 117.62067137228574, 133.36670927979108,
        148.25405437065473, 162.15692823876867, 175.00169268262854, 186.75739715962365, 197.42698485906618,
        207.0393355329798, 215.64227880921993, 223.29664133033677, 230.07132353513578, 236.03934890712742,
        241.27479297155196, 245.8504798859795, 249.83632799679455, 253.2982286383877, 256.297351415762,
        258.88978151425096, 261.1264081920421, 263.0529971475683, 264.7103920628657, 266.13480185431337,
        267.35813983910134, 268.4083891506616, 269.30997541225105],
}

MODELS = {"ding2003": (ding2003, kernels.KIND_DING2003), "ding2007": (ding2007, kernels.KIND_DING2007),
          "hmed2018": (hmed2018, kernels.KIND_HMED2018)}


def pulse_values(name: str) -> np.ndarray:
    """cocofest's per-pulse values for the 33 intervals (the 34th pulse, at t = 1 s, is never integrated)."""
    if name == "ding2007":
        return np.linspace(0.0002, 0.0006, 33)  # fes_parameters["pulse_width"]
    if name == "hmed2018":
        return np.linspace(20, 130, 33)  # fes_parameters["pulse_intensity"]
    return np.ones(33)


def ours(name: str, fatigue: bool) -> np.ndarray:
    mod, kind = MODELS[name]
    p = mod.Params()
    _, out = run_packed(kind, p.packed, mod.initial_state(p), t0=0.0, sample_times=STIM[1:],
                        pulse_times=STIM[:-1], pulse_values=pulse_values(name), fatigue=fatigue, max_step=5e-4,
                        n_rows=kernels.N_DING_ROWS)
    return np.r_[0.0, out[:, kernels.R_F, 0]]


def cocofest_scheme(name: str, fatigue: bool, stim: np.ndarray = STIM, vals: np.ndarray | None = None,
                    n_steps: int = 10, truncation: int = 10) -> np.ndarray:
    """cocofest's integration, re-implemented: RK4 with ``n_steps`` per interval, CN derivative from the sum
    over the last ``truncation`` pulses (the first of them with R = 1), R0 from km_rest, the interval's
    control held. F at the pulse times ``stim`` (the last one ends the integration)."""
    p = MODELS[name][0].Params()
    n_int = len(stim) - 1
    vals = pulse_values(name) if vals is None else vals
    a_rest = p.a_scale if name == "ding2007" else p.a_rest
    y = np.array([0.0, 0.0, a_rest, p.tau1_rest, p.km_rest])
    r0 = p.km_rest + p.r0_km_relationship
    lam_all = (p.ar * (np.tanh(p.bs * (vals - p.i_s)) + p.cr)) if name == "hmed2018" else np.ones(n_int)

    def rhs(t, yy, stims, lams, pw):
        cn, f, a, tau1, km = yy
        s = 0.0
        for i in range(len(stims)):
            ri = 1.0 if i == 0 else 1 + (r0 - 1) * math.exp(-(stims[i] - stims[i - 1]) / p.tau_c)
            s += ri * math.exp(-(t - stims[i]) / p.tau_c) * lams[i]
        if name == "ding2007":
            a_eff = a * (1 - math.exp(-(pw - p.pd0) / p.pdt))
        else:
            a_eff = a
        x = cn / (km + cn)
        d = np.array([(s - cn) / p.tau_c, a_eff * x - f / (tau1 + p.tau2 * x), 0.0, 0.0, 0.0])
        if fatigue:
            d[2:] = [-(a - a_rest) / p.tau_fat + p.alpha_a * f, -(tau1 - p.tau1_rest) / p.tau_fat + p.alpha_tau1 * f,
                     -(km - p.km_rest) / p.tau_fat + p.alpha_km * f]
        return d

    out = [0.0]
    for k in range(n_int):
        lo = max(0, k + 1 - truncation)
        stims, lams = stim[lo:k + 1], lam_all[lo:k + 1]
        t0, h = stim[k], (stim[k + 1] - stim[k]) / n_steps
        for j in range(n_steps):
            t = t0 + j * h
            k1 = rhs(t, y, stims, lams, vals[k])
            k2 = rhs(t + h / 2, y + h / 2 * k1, stims, lams, vals[k])
            k3 = rhs(t + h / 2, y + h / 2 * k2, stims, lams, vals[k])
            k4 = rhs(t + h, y + h * k3, stims, lams, vals[k])
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(y[1])
    return np.array(out)


@pytest.mark.parametrize("name, fatigue", list(COCOFEST_F))
def test_force_curves_match_cocofest_test_ivp(name, fatigue):
    """Our force at t = k/33 s within 0.06 N (< 0.12 % of the value) of cocofest's ``test_ivp.py`` numbers.

    Measured: max 0.029 N (ding2003), 0.026 N (ding2007), 0.0013 N (hmed2018) without fatigue; with
    fatigue 0.045 / 0.031 / 0.031 N, the extra ~0.03 N being our R0 = Km(t_i) + 1.04 versus
    cocofest's km_rest. Our exact-CN solution itself is within 5e-4 N of a rtol-1e-10 reference
    (``test_stimulation.py``), so the difference is cocofest's RK4 at 1/330 s.
    """
    ref = np.array(COCOFEST_F[(name, fatigue)])
    diff = ours(name, fatigue) - ref
    assert np.abs(diff).max() < 0.06
    assert np.all(np.abs(diff[1:]) / ref[1:] < 1.2e-3)


@pytest.mark.parametrize("name, fatigue", list(COCOFEST_F))
def test_cocofest_scheme_reproduces_its_numbers(name, fatigue):
    """The reference numbers are understood: cocofest's scheme re-implemented gives them to 1e-6 N."""
    ref = np.array(COCOFEST_F[(name, fatigue)])
    assert np.abs(cocofest_scheme(name, fatigue) - ref).max() < 1e-6


def _state_at(name: str, params, values, cn: float, f: float, a: float, tau1: float, km: float) -> np.ndarray:
    """State at t = 0.11 s after pulses at 0 and 0.1 s (values per pulse), then CN, F, A, tau1, Km overridden."""
    mod, _ = MODELS[name]
    x = mod.advance(mod.initial_state(params), params, t0=0.0, t1=0.11, pulse_times=[0.0, 0.1],
                    pulse_values=values)
    x[kernels.R_CN], x[kernels.R_F], x[kernels.R_A], x[kernels.R_TAU1], x[kernels.R_KM] = cn, f, a, tau1, km
    return x


@pytest.mark.parametrize("name, values, state, expected, tol", [
    # test_ding2003_dynamics: system_dynamics(time=0.11, states=[5, 100, 3009, 0.050957, 0.103], stims [0, 0.1])
    ("ding2003", [1.0, 1.0], (5, 100, 3009, 0.050957, 0.103), [-219.4399, 2037.0703, -40, 0.0021, 0.0019], 2e-3),
    # test_ding2007_dynamics: states=[5, 100, 4920, 0.050957, 0.103], controls=[0.0002] (decimal=1)
    ("ding2007", [0.0002, 0.0002], (5, 100, 4920, 0.050957, 0.103), [-417.9, -490.5, -40.0, 2.1759e-03, 2.1677e-03],
     0.1),
    # test_hmed2018_dynamics: states=[5, 100, 3009, 0.050957, 0.103], controls=[30, 50] (decimal=3)
    ("hmed2018", [30.0, 50.0], (5, 100, 3009, 0.050957, 0.103), [-241, 2037.07, -40, 0.0021, 1.9e-03], 2e-2),
])
def test_derivatives_match_cocofest_dynamics_tests(name, values, state, expected, tol):
    """cocofest's derivative numbers, from a forward difference of ``advance`` over 1e-9 s.

    The difference's own error is ~ x'' dt ~ 1e4 x 1e-9 (CN) -- far below cocofest's rounding of the
    expected values (4, 1 and 3 decimals), which sets the tolerances. ding2007's CN uses R0 from
    the state's Km (0.103) where cocofest uses km_rest (0.137): a 4e-6 effect on S.
    """
    mod, _ = MODELS[name]
    p = mod.Params()
    x = _state_at(name, p, values, *state)
    dt = 1e-9
    y = mod.advance(x, p, t0=0.11, t1=0.11 + dt, fatigue=True)
    rows = [kernels.R_CN, kernels.R_F, kernels.R_A, kernels.R_TAU1, kernels.R_KM]
    got = [(y[r, 0] - x[r, 0]) / dt for r in rows]
    assert got[0] == pytest.approx(expected[0], abs=tol)
    assert got[1] == pytest.approx(expected[1], abs=tol)
    assert got[2] == pytest.approx(expected[2], abs=1e-3)
    assert got[3] == pytest.approx(expected[3], abs=1e-5)
    assert got[4] == pytest.approx(expected[4], abs=1e-5)


def test_pulse_functions_match_cocofest_numbers():
    """cocofest: ding2007 ``a_calculation(4920, 0.0002) = 1464.4646488``; hmed2018 ``lambda_i(30) = 0.0799499``;
    ding2003 ``cn_sum_fun(r0=1.05, t=0.11, [0, 0.1]) = 0.6108217697230208`` (our recursive S, with Km = 0.01)."""
    assert 4920 * ding2007.width_factor(0.0002, Ding2007Params()) == pytest.approx(1464.4646488, rel=1e-9)
    assert hmed2018.intensity_factor(30.0, Hmed2018Params()) == pytest.approx(0.0799499, abs=1e-7)
    p = Ding2003Params(km_rest=0.01)  # R0 = 0.01 + 1.04 = 1.05
    x = ding2003.advance(ding2003.initial_state(p), p, t0=0.0, t1=0.11, pulse_times=[0.0, 0.1])
    assert x[kernels.R_S, 0] == pytest.approx(0.6108217697230208, rel=1e-12)


# cocofest test_ivp.py::test_pulse_mode_ivp["single"]: ding2003 with fatigue, pulses at 0, 0.1, ..., 0.9 s,
# F at t = 0, 0.1, ..., 1.0 s (RK4 with 10 steps of 10 ms per interval).
SINGLE = [0.0, 91.41201249507682, 121.29084110441761, 130.64878849132887, 133.6325306398771, 134.63501242329733,
          135.01838738959748, 135.2065215051987, 135.33181981213994, 135.43580597313056, 135.5315562363452]


def test_10hz_train_matches_cocofest_pulse_mode_single():
    """At 10 Hz cocofest's step is 10 ms (half of tau_c), so its RK4 error is larger: we differ by 0.54 N
    (0.4 %). Tolerance 0.6 N, because the difference is shown to be cocofest's step: its scheme
    re-implemented gives its numbers to 1e-9 N, and the same scheme at 100 steps per interval
    (1 ms) comes within 0.01 N of ours.
    """
    t = np.arange(11) * 0.1
    scheme = cocofest_scheme("ding2003", True, stim=t, vals=np.ones(10), truncation=20)
    assert np.abs(scheme - SINGLE).max() < 1e-9
    fine = cocofest_scheme("ding2003", True, stim=t, vals=np.ones(10), n_steps=100, truncation=20)
    p = Ding2003Params()
    _, out = run_packed(kernels.KIND_DING2003, p.packed, ding2003.initial_state(p), t0=0.0, sample_times=t[1:],
                        pulse_times=t[:-1], pulse_values=None, fatigue=True, max_step=5e-4,
                        n_rows=kernels.N_DING_ROWS)
    f = np.r_[0.0, out[:, kernels.R_F, 0]]
    assert np.abs(f - SINGLE).max() < 0.6
    assert np.abs(f - fine).max() < 0.01
