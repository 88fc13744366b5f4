"""The least-effort static torque distribution (``fes_bench.controllers.torque_distribution``).

References: the KKT conditions of ``min 1/2 |e|^2 s.t. A e = tau, e >= 0`` (checked against
SciPy's SLSQP on the same problem); Arm26's moment-arm signs (OpenSim's convention: BRA flexes
the elbow, TRIlong extends the shoulder and the elbow, BIClong flexes both).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from arm_models.arm26 import ARM26_MUSCLES, MomentArms, default_spec
from fes_bench.controllers.torque_distribution import (activation_force_gain, distribute_torque, least_effort_line,
                                                      static_torque_matrix)
from muscles.thelen2003 import Thelen2003Properties

SHOULDER, ELBOW = 0, 1


@pytest.fixture(scope="module")
def torque_matrix() -> np.ndarray:
    spec = default_spec()
    lengths, arms = MomentArms(spec).at(np.radians([10.0, 90.0]))
    props = [Thelen2003Properties(name=m, **dict(spec.muscle_properties[m])) for m in ARM26_MUSCLES]
    return static_torque_matrix(arms.copy(), activation_force_gain(props, lengths.copy()))


def test_torque_matrix_has_arm26s_signs(torque_matrix: np.ndarray) -> None:
    a = dict(zip(ARM26_MUSCLES, torque_matrix.T))
    assert a["BRA"][ELBOW] > 0 and abs(a["BRA"][SHOULDER]) < 1e-9  # monoarticular elbow flexor
    assert a["TRIlat"][ELBOW] < 0 and abs(a["TRIlat"][SHOULDER]) < 1e-9
    assert a["TRIlong"][ELBOW] < 0 and a["TRIlong"][SHOULDER] < 0  # biarticular extensor
    assert a["BIClong"][ELBOW] > 0 and a["BIClong"][SHOULDER] > 0  # biarticular flexor
    # N m per unit activation: Arm26's F0 (~600-1000 N) times 2-5 cm moment arms
    assert 5.0 < np.abs(torque_matrix).max() < 60.0


def _slsqp(a: np.ndarray, tau: np.ndarray) -> np.ndarray:
    res = optimize.minimize(lambda e: 0.5 * e @ e, np.full(a.shape[1], 0.1), jac=lambda e: e,
                            constraints=[{"type": "eq", "fun": lambda e: a @ e - tau, "jac": lambda e: a}],
                            bounds=[(0.0, None)] * a.shape[1], method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    assert res.success, res.message
    return res.x


@pytest.mark.parametrize("tau", [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (8.6, -13.0), (2.0, 5.0),
                                 (-3.0, 0.5)])
def test_solution_is_the_least_effort_one(torque_matrix: np.ndarray, tau: tuple[float, float]) -> None:
    tau = np.array(tau)
    e, lam, residual = distribute_torque(torque_matrix, tau)
    assert residual < 1e-9 * (1 + np.linalg.norm(tau))
    assert np.all(e >= 0.0)
    np.testing.assert_allclose(torque_matrix @ e, tau, atol=1e-9)
    reference = _slsqp(torque_matrix, tau)
    # same optimum (SLSQP's tolerance ~1e-7 relative)
    assert 0.5 * e @ e <= 0.5 * reference @ reference * (1 + 1e-6)
    np.testing.assert_allclose(e, reference, atol=1e-5 * max(1.0, reference.max()))
    # KKT: e = max(0, A^T lam)
    np.testing.assert_allclose(e, np.maximum(torque_matrix.T @ lam, 0.0), atol=1e-12)


def test_a_pure_elbow_torque_leaves_the_shoulder_alone(torque_matrix: np.ndarray) -> None:
    """The biarticular BIClong joins the elbow flexion (it is the strongest flexor here), and
    TRIlong cancels its shoulder torque: the distribution knows which muscles span which joint."""
    e, _, _ = distribute_torque(torque_matrix, np.array([0.0, 2.0]))
    by_name = dict(zip(ARM26_MUSCLES, e))
    assert by_name["BIClong"] > 0 and by_name["TRIlong"] > 0
    assert abs(torque_matrix[SHOULDER] @ e) < 1e-9


def test_homogeneous_and_warm_start_independent(torque_matrix: np.ndarray) -> None:
    rng = np.random.default_rng(7)
    lam = np.zeros(2)
    worst = 0.0
    for _ in range(2000):
        tau = rng.normal(size=2) * 10.0
        e_cold, _, r_cold = distribute_torque(torque_matrix, tau)
        e_warm, lam, r_warm = distribute_torque(torque_matrix, tau, lam0=lam)
        e_double, _, _ = distribute_torque(torque_matrix, 2.0 * tau)
        worst = max(worst, r_cold / np.linalg.norm(tau), r_warm / np.linalg.norm(tau))
        np.testing.assert_allclose(e_warm, e_cold, atol=1e-8)
        np.testing.assert_allclose(e_double, 2.0 * e_cold, atol=1e-8)
    assert worst < 1e-7


def test_zero_torque_and_bad_shapes(torque_matrix: np.ndarray) -> None:
    e, lam, residual = distribute_torque(torque_matrix, np.zeros(2))
    assert not e.any() and not lam.any() and residual == 0.0
    with pytest.raises(ValueError, match=r"A must be \(J, M\) and tau \(J,\)"):
        distribute_torque(torque_matrix, np.zeros(3))


def test_least_effort_line_on_known_matrices() -> None:
    """Commands making +-2 N m about the first joint and +-1 N m about the second: the cheapest
    line is the first joint's axis, 0.5 command per N m both ways. Commands whose torques all lie
    in the upper half-plane make no line in both directions: ``(nan, inf)``."""
    theta, effort = least_effort_line(np.array([[2.0, 0.0, -2.0, 0.0], [0.0, 1.0, 0.0, -1.0]]))
    assert theta == 0.0 and effort == pytest.approx(0.5, rel=1e-9)
    theta, effort = least_effort_line(np.array([[1.0, -1.0, 0.2], [1.0, 1.0, 0.1]]))
    assert math.isnan(theta) and effort == math.inf
    with pytest.raises(ValueError, match="least_effort_line"):
        least_effort_line(np.ones((3, 4)))
