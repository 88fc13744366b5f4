"""GRG optimal force distribution (``fes_bench.controllers.grg``, dissertation section 2.3).

References: a 2 x 3 problem solved by hand (KKT conditions); SciPy's SLSQP at tight
tolerances on 200 random feasible Arm26 problems (moment arms from
``arm_models.arm26.MomentArms``, Arm26's max isometric forces); SciPy's ``linprog`` for the
L1-nearest achievable moments of infeasible problems; OpenSim's moment-arm signs from
``tests/data/arm26_geometry_opensim.csv`` (provenance in ``tests/data/README.md``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import linprog, minimize

from arm_models.arm26 import ARM26_MUSCLES, MomentArms, default_spec
from fes_bench.controllers import two_link
from fes_bench.controllers.grg import ForceDistribution

DATA = Path(__file__).resolve().parents[2] / "data"
F_MAX = np.array([default_spec().muscle_properties[m]["max_isometric_force"] for m in ARM26_MUSCLES])


@pytest.fixture(scope="module")
def geometry() -> MomentArms:
    return MomentArms(default_spec())


def moment_matrix(geometry: MomentArms, q: np.ndarray) -> np.ndarray:
    """Eq. 2.19's A (joints x muscles) at posture q = (shoulder, elbow)."""
    _, arms = geometry.at(q)
    return np.ascontiguousarray(arms.T)


def slsqp(fd: ForceDistribution, a: np.ndarray, b: np.ndarray, f_prev: np.ndarray) -> tuple[float, np.ndarray]:
    """SciPy's SLSQP on the same problem, in forces scaled by F_max (well-conditioned)."""
    scale = fd.f_max
    c0 = max(1.0, fd.cost(0.25 * scale, f_prev))

    def fun(y: np.ndarray) -> float:
        return fd.cost(y * scale, f_prev) / c0

    def jac(y: np.ndarray) -> np.ndarray:
        f = y * scale
        return (fd.w1 @ f + fd.w2 @ (f - f_prev)) * scale / c0

    best = None
    for start in (np.full(6, 0.25), np.clip(f_prev / scale, 0.0, 1.0)):  # two starts guard a local stall
        res = minimize(fun, start, jac=jac, method="SLSQP", bounds=[(0.0, 1.0)] * 6,
                       constraints=[{"type": "eq", "fun": lambda y: a @ (y * scale) - b,
                                     "jac": lambda y: a * scale}],
                       options={"ftol": 1e-13, "maxiter": 2000})
        # status 8 ("positive directional derivative") is SLSQP at the limit of its precision
        assert res.status in (0, 8), res.message
        assert np.abs(a @ (res.x * scale) - b).max() < 1e-8 * np.abs(b).max()
        if best is None or res.fun < best.fun:
            best = res
    return float(best.fun) * c0, best.x * scale


# ----------------------------------------------------------------------------- hand-computed
def test_two_by_three_interior() -> None:
    # min 1/2 |F|^2, F1 + F2 + F3 = 3, F2 - F3 = 1: F = A'(AA')^-1 b = (1, 1.5, 0.5)
    a = np.array([[1.0, 1.0, 1.0], [0.0, 1.0, -1.0]])
    fd = ForceDistribution.create(np.zeros(3), np.full(3, 10.0), w1=1.0, w2=0.0, force_tolerance=1e-12)
    res = fd.solve(a, [3.0, 1.0])
    assert res.status == "optimal"
    np.testing.assert_allclose(res.forces, [1.0, 1.5, 0.5], atol=1e-12)
    assert res.cost == pytest.approx(0.5 * (1 + 2.25 + 0.25), rel=1e-12)


def test_two_by_three_upper_bound_active() -> None:
    # F2 <= 1.2 binds: F2 = 1.2, F1 + F3 = 1.8, F3 = 0.2 -> F = (1.6, 1.2, 0.2);
    # KKT: F = A' lambda - mu e2 with lambda = (1.6, 1.4), mu = 1.8 >= 0.
    a = np.array([[1.0, 1.0, 1.0], [0.0, 1.0, -1.0]])
    fd = ForceDistribution.create(np.zeros(3), [10.0, 1.2, 10.0], w1=1.0, w2=0.0, force_tolerance=1e-12)
    for start in ([0.0, 0.0, 0.0], [5.0, 1.2, 0.0], [0.0, 1.0, 10.0]):
        res = fd.solve(a, [3.0, 1.0], f_start=start)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.forces, [1.6, 1.2, 0.2], atol=1e-12)


def test_two_by_three_change_weight() -> None:
    # W1 = W2 = I, F_prev = (2, 2, 2): minimise |F|^2 + |F - F_prev|^2 = 2|F - 1|^2 + const,
    # i.e. the minimum-norm correction of (1, 1, 1): F = 1 + A'(AA')^-1 (b - A 1).
    a = np.array([[1.0, 1.0, 1.0], [0.0, 1.0, -1.0]])
    b = np.array([6.0, 1.0])
    expected = 1.0 + a.T @ np.linalg.solve(a @ a.T, b - a @ np.ones(3))
    fd = ForceDistribution.create(np.zeros(3), np.full(3, 10.0), w1=1.0, w2=1.0, force_tolerance=1e-12)
    res = fd.solve(a, b, f_prev=np.full(3, 2.0))
    np.testing.assert_allclose(res.forces, expected, atol=1e-12)


# ----------------------------------------------------------------------------- against SciPy
def random_feasible_problems(geometry: MomentArms, n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.array([rng.uniform(-0.5, 2.0), rng.uniform(0.0, 2.2)])
        a = moment_matrix(geometry, q)
        f_true = rng.uniform(0.0, 1.0, 6) * F_MAX * rng.uniform(0.05, 1.0)  # feasible by construction
        yield a, a @ f_true, rng.uniform(0.0, 0.5, 6) * F_MAX, rng.uniform(0.0, 2.0)


def test_matches_slsqp_on_200_arm26_problems(geometry: MomentArms) -> None:
    worst_cost = 0.0
    worst_residual = 0.0
    for a, b, f_prev, w2 in random_feasible_problems(geometry, 200, seed=1):
        fd = ForceDistribution.create(np.zeros(6), F_MAX, w1=1.0, w2=w2, force_tolerance=1e-9, max_iterations=200)
        res = fd.solve(a, b, f_prev)
        assert res.status == "optimal"
        assert np.all(res.forces >= 0.0) and np.all(res.forces <= F_MAX)
        ref_cost, _ = slsqp(fd, a, b, f_prev)
        worst_cost = max(worst_cost, (res.cost - ref_cost) / ref_cost)
        worst_residual = max(worst_residual, np.abs(a @ res.forces - b).max() / np.abs(b).max())
    assert worst_cost < 1e-3  # the bar: within 0.1 % of SLSQP (measured ~1e-10)
    assert worst_residual < 1e-6  # the bar: constraints to 1e-6 relative (measured ~1e-15)


def test_steepest_direction_of_the_text_also_converges(geometry: MomentArms) -> None:
    # Gamma_N = -gamma_N converges linearly; given enough iterations it reaches the same optimum.
    for a, b, f_prev, w2 in random_feasible_problems(geometry, 20, seed=2):
        kw = dict(w1=1.0, w2=w2, force_tolerance=1e-10)
        newton = ForceDistribution.create(np.zeros(6), F_MAX, max_iterations=200, **kw).solve(a, b, f_prev)
        steep = ForceDistribution.create(np.zeros(6), F_MAX, direction="steepest", max_iterations=20000,
                                         **kw).solve(a, b, f_prev)
        assert steep.cost == pytest.approx(newton.cost, rel=1e-6)
        assert steep.iterations > newton.iterations


# ----------------------------------------------------------------------------- infeasible
def test_infeasible_moments_are_reported(geometry: MomentArms) -> None:
    rng = np.random.default_rng(3)
    fd = ForceDistribution.create(np.zeros(6), F_MAX, force_tolerance=1e-9, max_iterations=200)
    for _ in range(20):
        q = np.array([rng.uniform(-0.5, 2.0), rng.uniform(0.0, 2.2)])
        a = moment_matrix(geometry, q)
        direction = rng.normal(size=2)
        # the largest moment the muscles make along `direction`, times 1.5: out of reach
        reach = a @ np.where(direction @ a > 0.0, F_MAX, 0.0)
        b = 1.5 * reach
        res = fd.solve(a, b)
        assert res.status == "infeasible" and not res.success
        assert np.all(res.forces >= 0.0) and np.all(res.forces <= F_MAX)
        # the residual is the L1-smallest achievable one (LP: min sum t, -t <= A F - b <= t)
        lp = linprog(np.r_[np.zeros(6), 1.0, 1.0],
                     A_ub=np.block([[a, -np.eye(2)], [-a, -np.eye(2)]]), b_ub=np.r_[b, -b],
                     bounds=[*zip(np.zeros(6), F_MAX), (0, None), (0, None)], method="highs")
        assert np.abs(res.moment_residual).sum() == pytest.approx(lp.fun, rel=1e-9, abs=1e-9)


def test_no_basis_for_rank_deficient_moment_arms() -> None:
    a = np.zeros((2, 6))
    res = ForceDistribution.create(np.zeros(6), F_MAX).solve(a, [0.0, 0.0])
    assert res.status == "no_basis"


# ----------------------------------------------------------------------------- warm starts
def test_warm_started_trajectory_needs_few_iterations(geometry: MomentArms) -> None:
    # The dissertation: "less than 5 iterations on average, with a tolerance of 1 N".
    # Moments: inverse dynamics of Table 2.1's arm along section 2.2.3's reference, 1 kHz.
    fd = ForceDistribution.create(np.zeros(6), F_MAX, w1=1.0, w2=1.0, force_tolerance=1.0)
    tight = ForceDistribution.create(np.zeros(6), F_MAX, w1=1.0, w2=1.0, force_tolerance=1e-9, max_iterations=200)
    f_prev = np.zeros(6)
    iterations = []
    worst = 0.0
    for k in range(2000):
        t = 1e-3 * k
        deg = math.pi / 180.0
        q = np.array([30 + 20 * math.sin(0.5 * t), 70 + 30 * math.sin(t)]) * deg
        qd = np.array([10 * math.cos(0.5 * t), 30 * math.cos(t)]) * deg
        qdd = np.array([-5 * math.sin(0.5 * t), -30 * math.sin(t)]) * deg
        tau = two_link.inverse_dynamics(two_link.TABLE_2_1_PHYSICAL, q, qd, qdd)
        a = moment_matrix(geometry, q)
        res = fd.solve(a, tau, f_prev)
        assert res.success
        if k % 100 == 0:  # the 1 N rule stops close to the optimum of the same problem
            worst = max(worst, (res.cost - tight.solve(a, tau, f_prev).cost) / res.cost)
        iterations.append(res.iterations)
        f_prev = res.forces
    assert np.mean(iterations) < 5.0  # measured ~2
    assert worst < 1e-3


# ----------------------------------------------------------------------------- conventions, errors
def test_elbow_flexion_is_made_by_the_flexors() -> None:
    # OpenSim's sign: positive moment arm = tension rotates the coordinate positively.
    grid = pd.read_csv(DATA / "arm26_geometry_opensim.csv")
    rows = grid[np.isclose(grid.shoulder_rad, 0.0) & np.isclose(grid.elbow_rad, math.radians(90))]
    rows = rows.set_index("muscle").loc[list(ARM26_MUSCLES)]
    a = np.vstack([rows.moment_arm_shoulder_m, rows.moment_arm_elbow_m])
    res = ForceDistribution.create(np.zeros(6), F_MAX, w2=0.0, force_tolerance=1e-9).solve(a, [0.0, 10.0])
    forces = dict(zip(ARM26_MUSCLES, res.forces))
    assert forces["BRA"] > 10.0 and forces["BICshort"] + forces["BIClong"] > 10.0
    assert forces["TRIlat"] < 1e-9 and forces["TRImed"] < 1e-9  # pure elbow extensors stay off


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="w1.*positive definite"):
        ForceDistribution.create(np.zeros(6), F_MAX, w1=0.0)
    with pytest.raises(ValueError, match="f_min <= f_max"):
        ForceDistribution.create(np.ones(6), np.zeros(6))
    with pytest.raises(ValueError, match="direction.*allowed: steepest, newton"):
        ForceDistribution.create(np.zeros(6), F_MAX, direction="bfgs")
    fd = ForceDistribution.create(np.zeros(6), F_MAX)
    with pytest.raises(ValueError, match=r"moment-arm matrix \(2, 5\)"):
        fd.solve(np.zeros((2, 5)), [1.0, 1.0])
    with pytest.raises(ValueError, match="finite"):
        fd.solve(np.full((2, 6), np.nan), [1.0, 1.0])
