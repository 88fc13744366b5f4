"""Thelen2003Muscle against OpenSim 4.6: curve anchors and static equilibrium.

Reference: ``tests/data/arm26_equilibrium_opensim.csv`` (``Model.equilibrateMuscles`` on
Arm26, model=thelen rows; see tests/data/README.md) and the curve definitions of OpenSim's
``Thelen2003Muscle.cpp`` (Thelen 2003 with OpenSim's exact toe constants).
"""

import math

import numpy as np
import pandas as pd
import pytest

from arm_models.osim import read_osim
from muscles import Thelen2003Muscle, Thelen2003Properties
from muscles import thelen2003 as th

DATA = __import__("pathlib").Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def arm26_thelen() -> Thelen2003Muscle:
    osim = read_osim(__import__("arm_models").__path__[0] + "/data/arm26.osim")
    return Thelen2003Muscle([Thelen2003Properties(name=m.name, **m.properties) for m in osim.muscles])


def test_curve_anchors(arm26_thelen):
    p = arm26_thelen.params[0]
    assert th.active_force_length(p, 1.0) == pytest.approx(1.0, abs=1e-15)
    # Gaussian width KshapeActive = 0.5: f_al(1 +- sqrt(0.5)) = exp(-1)
    assert th.active_force_length(p, 1.0 + math.sqrt(0.5)) == pytest.approx(math.exp(-1.0), rel=1e-12)
    assert th.passive_force_length(p, 1.0) == 0.0
    assert th.passive_force_length(p, 1.6) == pytest.approx(1.0, rel=1e-12)  # 1 at FmaxMuscleStrain 0.6
    assert th.tendon_force_length(p, 1.0) == 0.0
    assert th.tendon_force_length(p, 1.033) == pytest.approx(1.0, rel=1e-12)  # 1 at FmaxTendonStrain
    # toe-to-linear transition at F_toe = 0.33, continuous in value and slope
    e_toe = p[th.T_E_TOE]
    lo, hi = th.tendon_force_length(p, 1 + e_toe - 1e-9), th.tendon_force_length(p, 1 + e_toe + 1e-9)
    assert lo == pytest.approx(0.33, rel=1e-6) and hi == pytest.approx(0.33, rel=1e-6)
    assert th.tendon_force_length_derivative(p, 1 + e_toe - 1e-12) == pytest.approx(p[th.T_K_LIN], rel=1e-6)


def test_force_velocity_anchors(arm26_thelen):
    p = arm26_thelen.params[5]  # BRA
    a, fal = 0.7, 0.9
    # isometric: zero velocity at a f_al f_v = a f_al, f_v(0) = 1
    assert th.normalized_fiber_velocity(p, a, fal, a * fal) == pytest.approx(0.0, abs=1e-15)
    assert th.force_velocity_inverse(p, a, fal, 0.0) == pytest.approx(1.0, abs=1e-9)
    # concentric Thelen eq. 6 at zero force: dlceN = -(0.25 + 0.75 a) (max shortening speed)
    assert th.normalized_fiber_velocity(p, a, fal, 0.0) == pytest.approx(-(0.25 + 0.75 * a), rel=1e-12)
    # inverse f-v undoes f-v over the concentric and eccentric branches
    for v in (-0.5, -0.1, 0.05, 0.3):
        fv = th.force_velocity_inverse(p, a, fal, v)
        assert th.normalized_fiber_velocity(p, a, fal, a * fal * fv) == pytest.approx(v, abs=1e-9)
    # lengthening force grows towards Flen = 1.8, then continues linearly (extrapolation)
    assert 1.0 < th.force_velocity_inverse(p, a, fal, 0.3) < 1.8


def test_equilibrium_matches_opensim(arm26_thelen):
    """Bar 2 (Thelen): tendon force within 0.5% F0 and fiber length within 0.5 mm, every row.

    A faithful port reaches ~1e-9 relative (same Newton iteration as OpenSim's
    initMuscleState); we assert 1e-6 F0 and 1e-6 mm so a regression shows.
    """
    ref = pd.read_csv(DATA / "arm26_equilibrium_opensim.csv")
    ref = ref[ref.model == "thelen"].reset_index(drop=True)
    names = list(arm26_thelen.names)
    idx = np.array([names.index(m) for m in ref.muscle])
    n = len(ref)
    A = np.repeat(ref.activation.to_numpy()[:, None], 6, 1)
    L = np.repeat(ref.mtu_length_m.to_numpy()[:, None], 6, 1)
    q = arm26_thelen.equilibrium(A, L)
    rows = np.arange(n)
    fmax = arm26_thelen.params[idx, 0]
    force_err = np.abs(q.tendon_force[rows, idx] - ref.tendon_force_n) / fmax
    length_err = np.abs(q.fiber_length[rows, idx] - ref.fiber_length_m)
    assert force_err.max() < 1e-6
    assert length_err.max() < 1e-9
    assert np.abs(q.pennation_angle[rows, idx] - ref.pennation_rad).max() < 1e-9
    assert np.abs(q.active_fiber_force[rows, idx] - ref.active_fiber_force_n).max() / 1000 < 1e-6
    assert np.abs(q.passive_fiber_force[rows, idx] - ref.passive_fiber_force_n).max() / 1000 < 1e-6


def test_equilibrium_is_a_fixed_point_of_the_dynamics(arm26_thelen):
    """At static equilibrium the fiber velocity is zero and an implicit step stays put."""
    a = np.full(6, 0.4)
    lmt = arm26_thelen.params[:, 1] + arm26_thelen.params[:, 2] * 1.01
    q = arm26_thelen.equilibrium(a, lmt)
    v = arm26_thelen.fiber_velocity(a, q.fiber_length, lmt)
    assert np.abs(v).max() < 1e-7  # m/s; equilibrium tolerance 1e-8 F0 over the fiber's damping
    step = arm26_thelen.fiber_step(a, q.fiber_length, lmt, 0.0, 1e-3)
    assert np.abs(step - q.fiber_length).max() < 1e-10


@pytest.mark.parametrize("h", [1e-4, 1e-3, 2e-3])
def test_fiber_step_solves_backward_euler(arm26_thelen, h):
    """The step is the backward-Euler root at any h, even far from equilibrium (stiff ODE)."""
    p = arm26_thelen.params
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(0.01, 1.0, 6)
        lmt = p[:, 1] * rng.uniform(0.7, 1.2, 6) + p[:, 2] * rng.uniform(1.0, 1.03, 6)
        lf = p[:, 1] * rng.uniform(0.6, 1.3, 6)
        new = arm26_thelen.fiber_step(a, lf, lmt, 0.0, h)
        v = arm26_thelen.fiber_velocity(a, new, lmt)
        floor = p[:, th.T_MIN_FIBER_LENGTH]
        free = new > floor
        np.testing.assert_allclose((new - lf)[free], h * v[free], atol=1e-9)


def test_batch_broadcast_matches_single(arm26_thelen):
    """A batch of instances gives, per instance, what a single model gives."""
    base = list(arm26_thelen)
    strong = [p.replace(max_isometric_force=1.3 * p.max_isometric_force) for p in base]
    batch = Thelen2003Muscle([base, strong])
    assert batch.batch_shape == (2,)
    lmt = np.array([p.optimal_fiber_length + p.tendon_slack_length * 1.02 for p in base])
    qb = batch.equilibrium(0.5, lmt)
    q0 = Thelen2003Muscle(base).equilibrium(0.5, lmt)
    q1 = Thelen2003Muscle(strong).equilibrium(0.5, lmt)
    np.testing.assert_array_equal(qb.tendon_force[0], q0.tendon_force)
    np.testing.assert_array_equal(qb.tendon_force[1], q1.tendon_force)
    assert np.all(q1.tendon_force > q0.tendon_force)


@pytest.mark.parametrize("prop, value, fragment", [
    ("max_isometric_force", -1.0, "'max_isometric_force'"),
    ("optimal_fiber_length", 0.0, "'optimal_fiber_length'"),
    ("pennation_angle_at_optimal", 1.6, "'pennation_angle_at_optimal'"),
    ("flen", 0.9, "'flen'"),
    ("minimum_activation", 0.001, "'minimum_activation'"),
    ("af", float("nan"), "'af'"),
])
def test_invalid_properties_name_muscle_and_property(prop, value, fragment):
    values = dict(max_isometric_force=987.26, optimal_fiber_length=0.0858, tendon_slack_length=0.0535)
    values[prop] = value
    with pytest.raises(ValueError) as err:
        Thelen2003Properties(name="BRA", **values)
    assert "'BRA'" in str(err.value) and fragment in str(err.value)


def test_no_equilibrium_is_reported():
    m = Thelen2003Muscle([Thelen2003Properties(name="X", max_isometric_force=100, optimal_fiber_length=0.1,
                                               tendon_slack_length=0.1)])
    with pytest.raises(ValueError, match="'X'"):
        m.equilibrium(0.5, [np.nan])
