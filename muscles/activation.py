"""First-order activation dynamics (excitation u -> activation a).

Two forms, chosen per muscle by ``MuscleProperties.activation_dynamics``:

* ``"opensim"``: OpenSim's ``MuscleFirstOrderActivationDynamicModel`` (also used by
  ``Thelen2003Muscle``)::

      da/dt = (u - a_c) / tau,  tau = t_act (0.5 + 1.5 a_c)   if u > a_c
                                tau = t_deact / (0.5 + 1.5 a_c) otherwise

  with ``a_c = clamp(a, minimum_activation, 1)``.
* ``"dissertation"``: eq. (2.32) of the dissertation, constant time constants
  ``tau = t_act`` if ``u > a`` else ``t_deact``.

``activation_step`` advances the state over one step with the excitation held. It is an
exponential integrator: exact for the dissertation form, and second order for the
OpenSim form (the time constant is re-evaluated at the exponential midpoint). It cannot
overshoot the excitation and is stable for any step, unlike explicit Euler.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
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
def activation_step(p: np.ndarray, a: float, u: float, h: float) -> float:
    """Activation after ``h`` seconds with excitation ``u`` held constant."""
    amin = p[P_MINIMUM_ACTIVATION]
    if a < amin or a > 1.0 or (a == amin and u < amin):
        # Outside the clamp the rate is constant in a (OpenSim evaluates it at the clamped
        # value); take the exact linear step up to the clamp boundary.
        # OpenSim lets the state fall below the clamp when u < minimum_activation; here it
        # falls no further than the excitation itself, so it stays in [0, 1]. Forces use the
        # clamped value either way, so the dynamics are OpenSim's.
        ac = min(max(a, amin), 1.0)
        rate = (u - ac) / activation_time_constant(p, a, u)
        a_new = a + h * rate
        if (a < amin and a_new > amin) or (a > 1.0 and a_new < 1.0):
            return ac
        if rate < 0.0 and a_new < u:
            return u
        return a_new
    tau0 = activation_time_constant(p, a, u)
    a_mid = u + (a - u) * math.exp(-0.5 * h / tau0)
    tau1 = activation_time_constant(p, a_mid, u)
    return u + (a - u) * math.exp(-h / tau1)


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
