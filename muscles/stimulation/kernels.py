"""Compiled integrators of the stimulation models (one muscle column at a time).

Every model keeps its state as a float array of shape ``(n_rows, n)`` (one column per
stimulated muscle / motor pool) and its parameters packed as ``(n_par, m)`` with ``m == n``
(per-muscle values) or ``m == 1`` (shared values). ``run`` advances every column from ``t0``
through the increasing ``sample_times``, applying pulse ``k`` (time ``pulse_times[k]``, value
``pulse_values[k, i]`` for column ``i``) at its exact time, and writes the state reached at
each sample time into ``out[j]``. A pulse at exactly a sample time is applied *after* that
sample is recorded (pulses belong to the half-open interval ``[t_prev, t_sample)``).

Ding-family models (``ding2003``, ``ding2007``, ``hmed2018``), rows::

    R_CN   Ca2+-troponin complex CN (-)            R_F      force F (N)
    R_A    force-scaling factor A (N/s)            R_TAU1   tau1 (s)
    R_KM   Km (-)                                  R_S      S(t) = sum_i lambda_i R_i exp(-(t - t_i)/tau_c) (-)
    R_TLAST time of the last applied pulse (s, -inf before any)
    R_G    pulse-width factor of the last pulse (ding2007; 1 for the other two)

The CN sum is kept exactly and recursively: S jumps by lambda_i R_i at pulse i and decays as
exp(-dt/tau_c); R_i = 1 + (R0 - 1) exp(-(t_i - t_{i-1})/tau_c) needs only the previous pulse
time. Between pulses dCN/dt = (S - CN)/tau_c (Ding 2003 eq. 1) has the closed form
``CN(t0 + u) = (CN0 + S0 u/tau_c) exp(-u/tau_c)``, so CN is exact at every time; F (and the
fatigue states) are integrated by classical RK4 with equal sub-steps of at most ``max_step``
inside each inter-pulse segment (the segments end exactly at pulse and sample times).

Veltink 1992 (+ Riener fatigue), rows::

    V_A activation a (-)   V_MU fitness mu (-)   V_U held recruitment u (-)   V_TLAST last pulse time (s)
"""

from __future__ import annotations

import math

import numpy as np

from muscles.jit import kernel

# Model kinds (dispatch inside the compiled loops).
KIND_DING2003 = 0
KIND_DING2007 = 1
KIND_HMED2018 = 2
KIND_VELTINK1992 = 3

# Ding-family state rows.
R_CN, R_F, R_A, R_TAU1, R_KM, R_S, R_TLAST, R_G = range(8)
N_DING_ROWS = 8

# Ding-family packed parameter rows (the model-specific ones last).
P_TAU_C, P_R0_KM, P_A_REST, P_TAU1_REST, P_TAU2, P_KM_REST = range(6)
P_ALPHA_A, P_ALPHA_TAU1, P_ALPHA_KM, P_TAU_FAT = range(6, 10)
P_X0, P_X1, P_X2, P_X3 = range(10, 14)  # ding2007: pd0, pdt; hmed2018: ar, bs, i_s, cr
N_DING_PARAMS = 14

# Veltink state rows and packed parameter rows.
V_A, V_MU, V_U, V_TLAST = range(4)
N_VELTINK_ROWS = 4
Q_TA, Q_I_THRESHOLD, Q_I_SATURATION, Q_MU_MIN, Q_T_FAT, Q_T_REC, Q_F_MAX, Q_HOLD = range(8)
N_VELTINK_PARAMS = 8


@kernel
def _ding_segment(x: np.ndarray, p: np.ndarray, i: int, c: int, L: float, fatigue: bool, max_step: float) -> None:
    """Advance column ``i`` of a Ding-family state over ``L`` s without pulses (params column ``c``)."""
    if L <= 0.0:
        return
    tau_c = p[P_TAU_C, c]
    tau2 = p[P_TAU2, c]
    cn0 = x[R_CN, i]
    s0 = x[R_S, i]
    f = x[R_F, i]
    a = x[R_A, i]
    tau1 = x[R_TAU1, i]
    km = x[R_KM, i]
    g = x[R_G, i]
    m = int(math.ceil(L / max_step - 1e-9))
    if m < 1:
        m = 1
    h = L / m
    if s0 == 0.0 and cn0 == 0.0 and f == 0.0 and not fatigue:
        return  # at rest and nothing to integrate
    a_rest = p[P_A_REST, c]
    tau1_rest = p[P_TAU1_REST, c]
    km_rest = p[P_KM_REST, c]
    alpha_a = p[P_ALPHA_A, c]
    alpha_tau1 = p[P_ALPHA_TAU1, c]
    alpha_km = p[P_ALPHA_KM, c]
    tau_fat = p[P_TAU_FAT, c]
    for j in range(m):
        u0 = j * h
        # CN at the RK4 nodes, exact (closed form from the segment start).
        cn_a = (cn0 + s0 * u0 / tau_c) * math.exp(-u0 / tau_c)
        um = u0 + 0.5 * h
        cn_m = (cn0 + s0 * um / tau_c) * math.exp(-um / tau_c)
        ue = u0 + h
        cn_e = (cn0 + s0 * ue / tau_c) * math.exp(-ue / tau_c)
        if fatigue:
            # stage 1
            xr = cn_a / (km + cn_a)
            k1f = a * g * xr - f / (tau1 + tau2 * xr)
            k1a = -(a - a_rest) / tau_fat + alpha_a * f
            k1t = -(tau1 - tau1_rest) / tau_fat + alpha_tau1 * f
            k1k = -(km - km_rest) / tau_fat + alpha_km * f
            # stage 2
            f2 = f + 0.5 * h * k1f
            a2 = a + 0.5 * h * k1a
            t2 = tau1 + 0.5 * h * k1t
            km2 = km + 0.5 * h * k1k
            xr = cn_m / (km2 + cn_m)
            k2f = a2 * g * xr - f2 / (t2 + tau2 * xr)
            k2a = -(a2 - a_rest) / tau_fat + alpha_a * f2
            k2t = -(t2 - tau1_rest) / tau_fat + alpha_tau1 * f2
            k2k = -(km2 - km_rest) / tau_fat + alpha_km * f2
            # stage 3
            f3 = f + 0.5 * h * k2f
            a3 = a + 0.5 * h * k2a
            t3 = tau1 + 0.5 * h * k2t
            km3 = km + 0.5 * h * k2k
            xr = cn_m / (km3 + cn_m)
            k3f = a3 * g * xr - f3 / (t3 + tau2 * xr)
            k3a = -(a3 - a_rest) / tau_fat + alpha_a * f3
            k3t = -(t3 - tau1_rest) / tau_fat + alpha_tau1 * f3
            k3k = -(km3 - km_rest) / tau_fat + alpha_km * f3
            # stage 4
            f4 = f + h * k3f
            a4 = a + h * k3a
            t4 = tau1 + h * k3t
            km4 = km + h * k3k
            xr = cn_e / (km4 + cn_e)
            k4f = a4 * g * xr - f4 / (t4 + tau2 * xr)
            k4a = -(a4 - a_rest) / tau_fat + alpha_a * f4
            k4t = -(t4 - tau1_rest) / tau_fat + alpha_tau1 * f4
            k4k = -(km4 - km_rest) / tau_fat + alpha_km * f4
            f += h / 6.0 * (k1f + 2.0 * k2f + 2.0 * k3f + k4f)
            a += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            tau1 += h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
            km += h / 6.0 * (k1k + 2.0 * k2k + 2.0 * k3k + k4k)
        else:
            ag = a * g
            xa = cn_a / (km + cn_a)
            xm = cn_m / (km + cn_m)
            xe = cn_e / (km + cn_e)
            ra = 1.0 / (tau1 + tau2 * xa)
            rm = 1.0 / (tau1 + tau2 * xm)
            re = 1.0 / (tau1 + tau2 * xe)
            k1 = ag * xa - f * ra
            k2 = ag * xm - (f + 0.5 * h * k1) * rm
            k3 = ag * xm - (f + 0.5 * h * k2) * rm
            k4 = ag * xe - (f + h * k3) * re
            f += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    x[R_CN, i] = (cn0 + s0 * L / tau_c) * math.exp(-L / tau_c)
    x[R_S, i] = s0 * math.exp(-L / tau_c)
    x[R_F, i] = f
    if fatigue:
        x[R_A, i] = a
        x[R_TAU1, i] = tau1
        x[R_KM, i] = km


@kernel
def _ding_pulse(x: np.ndarray, p: np.ndarray, i: int, c: int, kind: int, t: float, v: float) -> None:
    """Apply one pulse of value ``v`` at time ``t`` to column ``i`` (no-op when it recruits nothing)."""
    lam = 1.0
    if kind == KIND_DING2003:
        if not v > 0.0:
            return
    elif kind == KIND_DING2007:
        gk = 1.0 - math.exp(-(v - p[P_X0, c]) / p[P_X1, c])
        if not gk > 0.0:
            return
        x[R_G, i] = gk
    else:  # hmed2018
        lam = p[P_X0, c] * (math.tanh(p[P_X1, c] * (v - p[P_X2, c])) + p[P_X3, c])
        if not lam > 0.0:
            return
    tau_c = p[P_TAU_C, c]
    r0 = x[R_KM, i] + p[P_R0_KM, c]
    tl = x[R_TLAST, i]
    if tl == -np.inf:
        ri = 1.0
    else:
        ri = 1.0 + (r0 - 1.0) * math.exp(-(t - tl) / tau_c)
    x[R_S, i] += lam * ri
    x[R_TLAST, i] = t


@kernel
def _veltink_segment(x: np.ndarray, p: np.ndarray, i: int, c: int, L: float, fatigue: bool, max_step: float) -> None:
    """Advance column ``i`` of a Veltink state over ``L`` s with the recruitment held."""
    if L <= 0.0:
        return
    ta = p[Q_TA, c]
    u = x[V_U, i]
    a = x[V_A, i]
    if not fatigue:
        x[V_A, i] = u + (a - u) * math.exp(-L / ta)  # exact: linear first-order lag
        return
    mu = x[V_MU, i]
    mu_min = p[Q_MU_MIN, c]
    t_fat = p[Q_T_FAT, c]
    t_rec = p[Q_T_REC, c]
    m = int(math.ceil(L / max_step - 1e-9))
    if m < 1:
        m = 1
    h = L / m
    for _ in range(m):
        k1a = (u - a) / ta
        k1m = (mu_min - mu) * a / t_fat + (1.0 - mu) * (1.0 - a) / t_rec
        a2 = a + 0.5 * h * k1a
        m2 = mu + 0.5 * h * k1m
        k2a = (u - a2) / ta
        k2m = (mu_min - m2) * a2 / t_fat + (1.0 - m2) * (1.0 - a2) / t_rec
        a3 = a + 0.5 * h * k2a
        m3 = mu + 0.5 * h * k2m
        k3a = (u - a3) / ta
        k3m = (mu_min - m3) * a3 / t_fat + (1.0 - m3) * (1.0 - a3) / t_rec
        a4 = a + h * k3a
        m4 = mu + h * k3m
        k4a = (u - a4) / ta
        k4m = (mu_min - m4) * a4 / t_fat + (1.0 - m4) * (1.0 - a4) / t_rec
        a += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
        mu += h / 6.0 * (k1m + 2.0 * k2m + 2.0 * k3m + k4m)
    x[V_A, i] = a
    x[V_MU, i] = mu


@kernel
def _veltink_to(x: np.ndarray, p: np.ndarray, i: int, c: int, t: float, t_end: float, fatigue: bool,
                max_step: float) -> None:
    """Advance column ``i`` from ``t`` to ``t_end``, dropping the held recruitment when it expires."""
    expiry = x[V_TLAST, i] + p[Q_HOLD, c]
    if x[V_U, i] != 0.0 and expiry < t_end:
        if expiry > t:
            _veltink_segment(x, p, i, c, expiry - t, fatigue, max_step)
            t = expiry
        x[V_U, i] = 0.0
    _veltink_segment(x, p, i, c, t_end - t, fatigue, max_step)


@kernel
def run(kind: int, x: np.ndarray, p: np.ndarray, fatigue: bool, t0: float, pulse_times: np.ndarray,
        pulse_values: np.ndarray, sample_times: np.ndarray, max_step: float, out: np.ndarray) -> None:
    """Advance ``x`` (in place) from ``t0`` through ``sample_times``; ``out[j]`` = state at sample ``j``."""
    n = x.shape[1]
    shared = p.shape[1] == 1
    n_pulses = pulse_times.shape[0]
    for i in range(n):
        c = 0 if shared else i
        t = t0
        k = 0
        for j in range(sample_times.shape[0]):
            ts = sample_times[j]
            while k < n_pulses and pulse_times[k] < ts:
                tk = pulse_times[k]
                v = pulse_values[k, i]
                if kind == KIND_VELTINK1992:
                    _veltink_to(x, p, i, c, t, tk, fatigue, max_step)
                    lo = p[Q_I_THRESHOLD, c]
                    u = (v - lo) / (p[Q_I_SATURATION, c] - lo)
                    x[V_U, i] = min(max(u, 0.0), 1.0)
                    x[V_TLAST, i] = tk
                else:
                    _ding_segment(x, p, i, c, tk - t, fatigue, max_step)
                    _ding_pulse(x, p, i, c, kind, tk, v)
                t = tk
                k += 1
            if kind == KIND_VELTINK1992:
                _veltink_to(x, p, i, c, t, ts, fatigue, max_step)
            else:
                _ding_segment(x, p, i, c, ts - t, fatigue, max_step)
            t = ts
            for r in range(x.shape[0]):
                out[j, r, i] = x[r, i]
