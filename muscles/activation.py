"""First-order activation dynamics (excitation u -> activation a).

Two forms, chosen per muscle by ``MuscleProperties.activation_dynamics``:

* ``"opensim"``: OpenSim's ``MuscleFirstOrderActivationDynamicModel`` (also used by
  ``Thelen2003Muscle``)::

      da/dt = (u - a_c) / tau,  tau = t_act (0.5 + 1.5 a_c)   if u > a_c
                                tau = t_deact / (0.5 + 1.5 a_c) otherwise

  with ``a_c = clamp(a, minimum_activation, 1)``.
* ``"dissertation"``: eq. (2.32) of the dissertation, constant time constants
  ``tau = t_act`` if ``u > a`` else ``t_deact``.

``activation_step`` advances the state over one step with the excitation held, exactly: both
forms have closed-form solutions (a Bernoulli equation for OpenSim's deactivation, a
separable one solved by Newton for its activation, exponentials for eq. 2.32). It cannot
overshoot the excitation and is stable for any step, unlike explicit Euler.
"""

from __future__ import annotations

import math

import numpy as np

from muscles.jit import kernel
from .properties import (
    ACTIVATION_OPENSIM,
    P_ACTIVATION_DYNAMICS,
    P_ACTIVATION_TIME_CONSTANT,
    P_DEACTIVATION_TIME_CONSTANT,
    P_MINIMUM_ACTIVATION,
)


@kernel
def clamp_activation(p: np.ndarray, a: float) -> float:
    """Activation clamped to [minimum_activation, 1], as OpenSim uses it in forces."""
    return min(max(a, p[P_MINIMUM_ACTIVATION]), 1.0)


@kernel
def activation_time_constant(p: np.ndarray, a: float, u: float) -> float:
    """Time constant (s) of da/dt = (u - a)/tau at activation ``a`` and excitation ``u``."""
    ac = min(max(a, p[P_MINIMUM_ACTIVATION]), 1.0)
    if p[P_ACTIVATION_DYNAMICS] == ACTIVATION_OPENSIM:
        if u > ac:
            return p[P_ACTIVATION_TIME_CONSTANT] * (0.5 + 1.5 * ac)
        return p[P_DEACTIVATION_TIME_CONSTANT] / (0.5 + 1.5 * ac)
    if u > ac:
        return p[P_ACTIVATION_TIME_CONSTANT]
    return p[P_DEACTIVATION_TIME_CONSTANT]


@kernel
def activation_derivative(p: np.ndarray, a: float, u: float) -> float:
    """da/dt (1/s)."""
    ac = min(max(a, p[P_MINIMUM_ACTIVATION]), 1.0)
    return (u - ac) / activation_time_constant(p, a, u)


@kernel
def _opensim_closed_form(p: np.ndarray, a: float, u: float, h: float) -> float:
    """Exact solution of OpenSim's activation ODE over ``h`` (a, u in [amin, 1]).

    Deactivation (u < a): with x = a - u and c = 0.5 + 1.5 u, dx/dt = -x (c + 1.5 x)/t_deact
    is a Bernoulli equation: 1/x = (1/x0 + 1.5/c) exp(c h/t_deact) - 1.5/c.
    Activation (u > a): separable, t/t_act = -1.5 (a - a0) - c ln((u - a)/(u - a0)), solved for
    a by Newton (the left side is monotone in a on (a0, u)).
    """
    c = 0.5 + 1.5 * u
    if u < a:
        td = p[P_DEACTIVATION_TIME_CONSTANT]
        y = (1.0 / (a - u) + 1.5 / c) * math.exp(c * h / td) - 1.5 / c
        return u + 1.0 / y
    if u == a:
        return a
    ta = p[P_ACTIVATION_TIME_CONSTANT]
    target = h / ta
    # Newton in z = ln(u - a): g(z) = 1.5 (e^z - d0) - c (z - z0) - target, g' = 1.5 e^z - c < 0.
    d0 = u - a
    z0 = math.log(d0)
    z = z0 - target / c
    for _ in range(50):
        ez = math.exp(z)
        g = 1.5 * (ez - d0) - c * (z - z0) - target
        dz = g / (1.5 * ez - c)
        z -= dz
        if abs(dz) < 1e-14:
            break
    return u - math.exp(z)


@kernel
def activation_step(p: np.ndarray, a: float, u: float, h: float) -> float:
    """Activation after ``h`` seconds with excitation ``u`` held constant (exact).

    Both forms are integrated in closed form, so the step is exact for any ``h``. Below the
    minimum activation OpenSim's rate is constant (it uses the clamped activation); the state
    then moves linearly, but here never below the excitation itself, so it stays in [0, 1]
    (forces use the clamped value either way, so the dynamics are OpenSim's).
    """
    amin = p[P_MINIMUM_ACTIVATION]
    opensim = p[P_ACTIVATION_DYNAMICS] == ACTIVATION_OPENSIM
    if a < amin or a > 1.0:
        ac = min(max(a, amin), 1.0)
        rate = (u - ac) / activation_time_constant(p, a, u)
        a_new = a + h * rate
        if a < amin and a_new > amin:
            # reach the clamp, then continue from it for the rest of the step
            t_reach = (amin - a) / rate
            return activation_step(p, amin, u, h - t_reach) if h - t_reach > 0.0 else amin
        if a > 1.0 and a_new < 1.0:
            t_reach = (a - 1.0) / -rate
            return activation_step(p, 1.0, u, h - t_reach) if h - t_reach > 0.0 else 1.0
        if rate < 0.0 and a_new < u:
            return u
        return a_new
    if u < amin:
        # towards u, crossing the clamp at amin: exact to the crossing, then linear
        if opensim:
            td = p[P_DEACTIVATION_TIME_CONSTANT]
            c = 0.5 + 1.5 * u
            y0 = 1.0 / (a - u)
            ys = 1.0 / (amin - u)
            t_cross = td / c * math.log((ys + 1.5 / c) / (y0 + 1.5 / c)) if a > amin else 0.0
        else:
            t_cross = p[P_DEACTIVATION_TIME_CONSTANT] * math.log((a - u) / (amin - u)) if a > amin else 0.0
        if t_cross >= h:
            if opensim:
                return _opensim_closed_form(p, a, u, h)
            return u + (a - u) * math.exp(-h / p[P_DEACTIVATION_TIME_CONSTANT])
        rate = (u - amin) / activation_time_constant(p, amin, u)
        return max(amin + (h - t_cross) * rate, u)
    if opensim:
        return _opensim_closed_form(p, a, min(u, 1.0), h)
    tau = activation_time_constant(p, a, u)
    return u + (a - u) * math.exp(-h / tau)


@kernel
def excitation_for_activation_rate(p: np.ndarray, a: float, rate: float) -> float:
    """Inverse activation dynamics: the excitation u giving da/dt = ``rate`` at ``a``.

    Exact inverse of ``activation_derivative`` (used by backstepping controllers). For the
    OpenSim form, u > a_c requires tau = t_act (0.5 + 1.5 a_c), otherwise t_deact/(...).
    """
    ac = min(max(a, p[P_MINIMUM_ACTIVATION]), 1.0)
    if p[P_ACTIVATION_DYNAMICS] == ACTIVATION_OPENSIM:
        tau_up = p[P_ACTIVATION_TIME_CONSTANT] * (0.5 + 1.5 * ac)
        tau_down = p[P_DEACTIVATION_TIME_CONSTANT] / (0.5 + 1.5 * ac)
    else:
        tau_up = p[P_ACTIVATION_TIME_CONSTANT]
        tau_down = p[P_DEACTIVATION_TIME_CONSTANT]
    if rate > 0.0:
        return ac + rate * tau_up
    return ac + rate * tau_down
