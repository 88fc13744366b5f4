"""First-order activation dynamics: OpenSim's MuscleFirstOrderActivationDynamicModel and eq. 2.32.

References: OpenSim ``MuscleFirstOrderActivationDynamicModel::calcDerivative`` (tau scaled by
0.5 + 1.5 a) and the dissertation's eq. (2.32) (constant time constants).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from muscles import Thelen2003Muscle, Thelen2003Properties
from muscles import activation as act


def _model(dynamics: str) -> Thelen2003Muscle:
    return Thelen2003Muscle([Thelen2003Properties(name="M", max_isometric_force=500, optimal_fiber_length=0.1,
                                                  tendon_slack_length=0.1, activation_time_constant=0.01,
                                                  deactivation_time_constant=0.04, activation_dynamics=dynamics)])


def test_opensim_time_constants():
    p = _model("opensim").params[0]
    assert act.activation_time_constant(p, 0.2, 0.9) == pytest.approx(0.01 * (0.5 + 1.5 * 0.2))
    assert act.activation_time_constant(p, 0.2, 0.1) == pytest.approx(0.04 / (0.5 + 1.5 * 0.2))
    # activation below the minimum is clamped in the rate
    assert act.activation_derivative(p, 0.0, 0.5) == pytest.approx((0.5 - 0.01) / (0.01 * (0.5 + 0.015)))


def test_dissertation_form_is_exact():
    """Eq. 2.32 is linear within a regime, so the exponential step is exact."""
    p = _model("dissertation").params[0]
    a = act.activation_step(p, 0.1, 0.8, 0.005)
    assert a == pytest.approx(0.8 + (0.1 - 0.8) * math.exp(-0.005 / 0.01), rel=1e-14)
    a = act.activation_step(p, 0.6, 0.2, 0.005)
    assert a == pytest.approx(0.2 + (0.6 - 0.2) * math.exp(-0.005 / 0.04), rel=1e-14)


@pytest.mark.parametrize("dynamics", ["opensim", "dissertation"])
@pytest.mark.parametrize("a0,u", [(0.05, 1.0), (0.9, 0.02), (0.3, 0.6), (0.6, 0.3), (0.5, 0.0), (0.005, 0.5)])
def test_step_matches_ode_solution(a0, u, dynamics):
    """The closed-form step equals a tight ODE solution (rtol 1e-11) to 1e-8 at any step."""
    p = _model(dynamics).params[0]
    sol = solve_ivp(lambda t, y: [act.activation_derivative(p, y[0], u)], (0, 0.1), [a0], rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(0, 0.1, 101))
    a, err = a0, 0.0
    for k in range(1, 101):
        a = act.activation_step(p, a, u, 1e-3)
        err = max(err, abs(a - sol.y[0, k]))
    assert err < 1e-8


def test_step_never_overshoots_and_is_stable_for_large_steps():
    p = _model("opensim").params[0]
    for h in (1e-3, 0.05, 1.0):
        assert 0.3 <= act.activation_step(p, 0.3, 0.9, h) <= 0.9
        assert 0.1 <= act.activation_step(p, 0.8, 0.1, h) <= 0.8


def test_inverse_activation_dynamics_is_exact():
    """The excitation giving a commanded da/dt reproduces it exactly (backstepping level 3)."""
    for dyn in ("opensim", "dissertation"):
        p = _model(dyn).params[0]
        for a in (0.02, 0.3, 0.95):
            for rate in (-20.0, -1.0, 0.5, 30.0):
                u = act.excitation_for_activation_rate(p, a, rate)
                assert act.activation_derivative(p, a, u) == pytest.approx(rate, rel=1e-12)
