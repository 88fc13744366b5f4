"""Two-link arm of the dissertation's eq. (2.1) (``fes_bench.controllers.two_link``).

Reference: the Lagrangian two-link model (rigid links, relative joint angles) and eq. 2.1
as printed, with its ``z2`` corrected to include the forearm inertia I1. Checks are
mechanical identities (symmetry, skew-symmetry of dM/dt - 2C, energy conservation), the
text's z/Y form, and Table 2.1's numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fes_bench.controllers import two_link
from fes_bench.controllers.two_link import TABLE_2_1_NOMINAL, TABLE_2_1_PHYSICAL, TwoLinkParameters

RNG = np.random.default_rng(20240601)
STATES = [(RNG.uniform(-1.5, 2.5, 2), RNG.uniform(-3.0, 3.0, 2)) for _ in range(25)]


def eq_2_1_accelerations(p: TwoLinkParameters, alpha: np.ndarray, alpha_dot: np.ndarray, moments: np.ndarray,
                         z2_with_i1: bool = True) -> np.ndarray:
    """Eq. 2.1 as printed, in the text's order alpha = (elbow, shoulder), moments (M1, M2)."""
    m1, i1, l_ab = p.forearm_mass, p.forearm_inertia, p.forearm_com_distance
    m2, i2, l_bd, l_cd = p.upper_arm_mass, p.upper_arm_inertia, p.upper_arm_length, p.upper_arm_com_distance
    p1, p2 = m1 * p.gravity, m2 * p.gravity
    a1, a2 = alpha
    d1, d2 = alpha_dot
    z1 = i1 + m1 * l_ab**2
    z2 = m1 * l_ab * l_bd * math.cos(a1) + m1 * l_ab**2 + (i1 if z2_with_i1 else 0.0)
    z3 = m1 * l_ab * l_bd * math.cos(a1)
    z4 = i2 + m2 * l_cd**2 + m1 * l_bd**2 + m1 * l_ab * l_bd * math.cos(a1)
    y1 = p1 * l_ab * math.sin(a1 + a2) + m1 * l_ab * l_bd * math.sin(a1) * d2**2
    y2 = (p1 * l_bd + p2 * l_cd) * math.sin(a2) - m1 * l_ab * l_bd * math.sin(a1) * (d1 + d2) ** 2
    det = z1 * z4 - z2 * z3
    mm1, mm2 = moments
    return np.array([
        (-z4 * y1 + z2 * y2 + (z2 + z4) * mm1 - z2 * mm2) / det,
        (z3 * y1 - z1 * y2 - (z1 + z3) * mm1 + z1 * mm2) / det,
    ])


def test_table_2_1_values() -> None:
    # Table 2.1 verbatim (physical / nominal rows).
    assert (TABLE_2_1_PHYSICAL.forearm_mass, TABLE_2_1_PHYSICAL.forearm_inertia, TABLE_2_1_PHYSICAL.forearm_com_distance,
            TABLE_2_1_PHYSICAL.upper_arm_mass, TABLE_2_1_PHYSICAL.upper_arm_inertia, TABLE_2_1_PHYSICAL.upper_arm_length,
            TABLE_2_1_PHYSICAL.upper_arm_com_distance) == (1.53, 0.02, 0.14, 1.87, 0.013, 0.29, 0.18)
    assert (TABLE_2_1_NOMINAL.forearm_mass, TABLE_2_1_NOMINAL.forearm_inertia, TABLE_2_1_NOMINAL.forearm_com_distance,
            TABLE_2_1_NOMINAL.upper_arm_mass, TABLE_2_1_NOMINAL.upper_arm_inertia, TABLE_2_1_NOMINAL.upper_arm_length,
            TABLE_2_1_NOMINAL.upper_arm_com_distance) == (1.8, 0.022, 0.16, 2.0, 0.015, 0.31, 0.20)


@pytest.mark.parametrize("q, qd", STATES[:8])
def test_matches_eq_2_1_with_corrected_z2(q: np.ndarray, qd: np.ndarray) -> None:
    tau = RNG.uniform(-5.0, 5.0, 2)
    ours = two_link.forward_dynamics(TABLE_2_1_PHYSICAL, q, qd, tau)
    # text order: alpha = (elbow, shoulder), (M1, M2) = (elbow, shoulder)
    text = eq_2_1_accelerations(TABLE_2_1_PHYSICAL, q[::-1], qd[::-1], tau[::-1])
    np.testing.assert_allclose(ours, text[::-1], rtol=1e-12, atol=1e-12)  # same algebra, rounding only


@pytest.mark.parametrize("q, qd", STATES)
def test_mass_matrix_symmetric_positive_definite(q: np.ndarray, qd: np.ndarray) -> None:
    m = two_link.mass_matrix(TABLE_2_1_NOMINAL, q)
    assert m[0, 1] == m[1, 0]
    assert np.all(np.linalg.eigvalsh(m) > 0.0)


@pytest.mark.parametrize("q, qd", STATES[:10])
def test_mdot_minus_2c_is_skew(q: np.ndarray, qd: np.ndarray) -> None:
    p = TABLE_2_1_PHYSICAL
    h = 1e-6
    mdot = (two_link.mass_matrix(p, q + h * qd) - two_link.mass_matrix(p, q - h * qd)) / (2 * h)
    n = mdot - 2.0 * two_link.coriolis_matrix(p, q, qd)
    # central difference error ~h^2 |M'''| ~ 1e-12; the skew part is O(0.1)
    np.testing.assert_allclose(n + n.T, 0.0, atol=1e-9)


@pytest.mark.parametrize("q, qd", STATES[:10])
def test_forms_agree(q: np.ndarray, qd: np.ndarray) -> None:
    p = TABLE_2_1_NOMINAL
    tau = RNG.uniform(-5.0, 5.0, 2)
    qdd = two_link.forward_dynamics(p, q, qd, tau)
    bias = two_link.coriolis_matrix(p, q, qd) @ qd + two_link.gravity_torque(p, q)
    np.testing.assert_allclose(two_link.mass_matrix(p, q) @ qdd + bias, tau, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(two_link.inverse_dynamics(p, q, qd, qdd), tau, rtol=1e-12, atol=1e-12)
    f, g = two_link.drift_and_gain(p, q, qd)
    np.testing.assert_allclose(f + g @ tau, qdd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g, np.linalg.inv(two_link.mass_matrix(p, q)), rtol=1e-12)


def test_gravity_holds_posture() -> None:
    p = TABLE_2_1_PHYSICAL
    q = np.array([0.5, 1.2])
    np.testing.assert_allclose(two_link.forward_dynamics(p, q, np.zeros(2), two_link.gravity_torque(p, q)), 0.0,
                               atol=1e-12)
    # hanging straight down needs no moment; a horizontal forearm needs m1 g l_AB at the elbow
    np.testing.assert_allclose(two_link.gravity_torque(p, np.zeros(2)), 0.0, atol=1e-15)
    elbow = two_link.gravity_torque(p, np.array([0.0, math.pi / 2]))[1]
    assert elbow == pytest.approx(p.forearm_mass * p.gravity * p.forearm_com_distance, rel=1e-12)


def _energy_drift(z2_with_i1: bool) -> float:
    p = TABLE_2_1_PHYSICAL
    x0 = np.array([0.3, 1.0, 1.5, -2.0])  # shoulder, elbow, rates

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        if z2_with_i1:
            qdd = two_link.forward_dynamics(p, x[:2], x[2:], np.zeros(2))
        else:
            qdd = eq_2_1_accelerations(p, x[1::-1], x[3:1:-1], np.zeros(2), z2_with_i1=False)[::-1]
        return np.concatenate([x[2:], qdd])

    sol = solve_ivp(rhs, (0.0, 3.0), x0, rtol=1e-11, atol=1e-12, method="DOP853")
    energies = [two_link.energy(p, x[:2], x[2:]) for x in sol.y.T]
    return (max(energies) - min(energies)) / abs(energies[0])


def test_energy_conserved_without_torque() -> None:
    # integrator tolerance 1e-11: a conservative model drifts ~1e-9 over 3 s
    assert _energy_drift(True) < 1e-7


def test_printed_z2_is_not_conservative() -> None:
    # Eq. 2.1's z2 without I1 makes the model gain or lose energy: the reason for the correction.
    assert _energy_drift(False) > 1e-3


def test_bad_parameters_are_named() -> None:
    with pytest.raises(ValueError, match="forearm_mass"):
        TABLE_2_1_NOMINAL.replace(forearm_mass=-1.0)
    with pytest.raises(ValueError, match="upper_arm_length"):
        TwoLinkParameters.from_mapping({**{f: 1.0 for f in ("forearm_mass", "forearm_inertia", "forearm_com_distance",
                                                             "upper_arm_mass", "upper_arm_inertia",
                                                             "upper_arm_com_distance")},
                                        "upper_arm_length": float("nan")})
    with pytest.raises(ValueError, match="unknown key.*'mass'"):
        TwoLinkParameters.from_mapping({"mass": 1.0})
