"""Segmented quintic Bezier curves (``muscles.bezier``).

Reference: OpenSim 4 source, ``SegmentedQuinticBezierToolkit``, ``SmoothSegmentedFunction``
and ``SmoothSegmentedFunctionFactory`` (M. Millard), and the properties their documentation
states for the default muscle curves (ActiveForceLengthCurve, ForceVelocityCurve,
FiberForceLengthCurve, TendonForceLengthCurve): values and slopes at the anchor points, C2
continuity, linear extrapolation outside the Bezier domain; exact rational arithmetic for
the segments' polynomial evaluation.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from scipy.integrate import quad

from muscles import bezier
from muscles.bezier import SmoothSegmentedFunction


def default_curves() -> dict[str, SmoothSegmentedFunction]:
    """OpenSim's default curves as Millard2012EquilibriumMuscle uses them (damped model)."""
    return {
        # minimum_value 0: the damped model lowers ActiveForceLengthCurve's 0.1 to 0.
        "fal": bezier.fiber_active_force_length_curve(0.47 - 0.0259, 0.73, 1.0, 1.8123, 0.0, 0.8616, 1.0),
        "fv": bezier.fiber_force_velocity_curve(1.4, 0.0, 0.25, 5.0, 0.0, 0.15, 0.6, 0.9),
        "fv_inverse": bezier.fiber_force_velocity_inverse_curve(1.4, 0.125, 0.25, 5.0, 0.075, 0.15, 0.6, 0.9),
        "fpe": bezier.fiber_force_length_curve(0.0, 0.7, 0.2, 2.0 / 0.7, 0.75),
        "fse": bezier.tendon_force_length_curve(0.049, 1.375 / 0.049, 2.0 / 3.0, 0.5),
    }


CURVES = default_curves()


def segment_derivatives(curve: SmoothSegmentedFunction, i: int, u: float) -> tuple[float, float, float, float]:
    """(x, y, dy/dx, d2y/dx2) of segment ``i`` at parameter ``u``, straight from the control points."""
    c = np.concatenate([curve.ctrl_x[i], curve.ctrl_y[i]])
    x, y = (bezier.bezier_derivative_u(u, c, o, 0) for o in (0, 6))
    dx, dy = (bezier.bezier_derivative_u(u, c, o, 1) for o in (0, 6))
    ddx, ddy = (bezier.bezier_derivative_u(u, c, o, 2) for o in (0, 6))
    return x, y, dy / dx, (ddy * dx - dy * ddx) / dx**3


# ----------------------------------------------------------------------------- anchors
def test_active_force_length_anchors() -> None:
    fal = CURVES["fal"]
    # 1 with zero slope at the optimal length; round-off of the u solve only (1e-12).
    assert fal(1.0) == pytest.approx(1.0, abs=1e-12)
    assert fal.derivative(1.0) == pytest.approx(0.0, abs=1e-9)
    # The minimum value (0 here) from the minimum active length down, and from the maximum up.
    np.testing.assert_allclose(fal([0.0, 0.4441, 1.8123, 2.5]), 0.0, atol=1e-12)
    assert fal(0.8) < 1.0 and fal(1.2) < 1.0
    classic = bezier.fiber_active_force_length_curve(0.4441, 0.73, 1.0, 1.8123, 0.1, 0.8616, 1.0)
    np.testing.assert_allclose(classic([0.2, 0.4441, 1.8123, 3.0]), 0.1, atol=1e-12)


def test_force_velocity_anchors_and_asymptotes() -> None:
    fv = CURVES["fv"]
    # 0 at -vmax, 1 isometric with the isometric slope 5, fmaxE = 1.4 at +vmax.
    np.testing.assert_allclose(fv([-1.0, 0.0, 1.0]), [0.0, 1.0, 1.4], atol=1e-12)
    assert fv.derivative(0.0) == pytest.approx(5.0, rel=1e-9)
    # Asymptotes: linear with the end slopes (0 for the damped model) beyond +-vmax.
    np.testing.assert_allclose(fv([-3.0, -1.5, 1.5, 3.0]), [0.0, 0.0, 1.4, 1.4], atol=1e-12)
    np.testing.assert_allclose(fv.derivative([-2.0, 2.0]), 0.0, atol=0.0)
    # Monotone increasing in between.
    v = np.linspace(-1.0, 1.0, 401)
    assert np.all(np.diff(fv(v)) > 0.0)


def test_force_velocity_inverse_is_the_inverse_of_the_matching_curve() -> None:
    # The inverse curve swaps x and y of the f_v curve with the same slopes (the classic
    # Hill model's: end slopes half the near-vmax slopes), so it inverts that curve
    # everywhere, extrapolations included.
    fv = bezier.fiber_force_velocity_curve(1.4, 0.125, 0.25, 5.0, 0.075, 0.15, 0.6, 0.9)
    inv = CURVES["fv_inverse"]
    v = np.linspace(-1.3, 1.3, 261)
    np.testing.assert_allclose(inv(fv(v)), v, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(inv.derivative(fv(v)) * fv.derivative(v), 1.0, rtol=1e-9)
    assert inv.dydx0 == pytest.approx(1 / 0.125) and inv.dydx1 == pytest.approx(1 / 0.075)
    # The damped model's f_v (end slopes 0) shares the shape only roughly: near-vmax
    # points move with the end slopes, so the inverse is just the Newton solver's first guess.
    assert np.abs(inv(CURVES["fv"](v[100:161])) - v[100:161]).max() < 0.05


def test_fiber_force_length_anchors() -> None:
    fpe = CURVES["fpe"]
    # 0 at and below slack (strain 0), 1 at strain 0.7 with slope 2/0.7 (OpenSim's fit).
    np.testing.assert_allclose(fpe([0.5, 0.9, 1.0]), 0.0, atol=0.0)
    assert fpe(1.7) == pytest.approx(1.0, abs=1e-12)
    assert fpe.derivative(1.7) == pytest.approx(2.0 / 0.7, rel=1e-9)
    assert fpe(2.0) == pytest.approx(1.0 + 0.3 * 2.0 / 0.7, abs=1e-12)  # linear beyond


def test_tendon_force_length_anchors() -> None:
    fse = CURVES["fse"]
    np.testing.assert_allclose(fse([0.9, 1.0]), 0.0, atol=0.0)
    # 1 at strain 0.049 (on the linear part, slope 1.375/0.049); 2/3 at the toe end.
    assert fse(1.049) == pytest.approx(1.0, abs=1e-12)
    assert fse.derivative(1.049) == pytest.approx(1.375 / 0.049, rel=1e-12)
    x_toe = fse.x1
    assert fse(x_toe) == pytest.approx(2.0 / 3.0, abs=1e-12)
    assert x_toe == pytest.approx(1.049 - (1 - 2 / 3) / (1.375 / 0.049), rel=1e-15)


# ----------------------------------------------------------------------------- smoothness
@pytest.mark.parametrize("key", sorted(CURVES))
def test_c2_continuity_at_joints_and_domain_ends(key: str) -> None:
    curve = CURVES[key]
    n = curve.n_segments
    for i in range(n - 1):
        left = segment_derivatives(curve, i, 1.0)
        right = segment_derivatives(curve, i + 1, 0.0)
        # Same point, slope and curvature (the corner construction makes both curvatures
        # vanish at a joint): round-off only.
        np.testing.assert_allclose(left, right, rtol=1e-12, atol=1e-9)
    # Joins the linear extrapolations with their value and slope, and zero curvature.
    start = segment_derivatives(curve, 0, 0.0)
    end = segment_derivatives(curve, n - 1, 1.0)
    np.testing.assert_allclose(start, [curve.x0, curve.y0, curve.dydx0, 0.0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(end, [curve.x1, curve.y1, curve.dydx1, 0.0], rtol=1e-12, atol=1e-9)
    # Through the public evaluation just either side of each joint.
    joints = [curve.ctrl_x[i, 5] for i in range(n - 1)] + [curve.x0, curve.x1]
    for xj in joints:
        d = 1e-11 * max(1.0, abs(xj))
        for order in (0, 1, 2):
            lo, hi = curve.derivative([xj - d, xj + d], order)
            # Continuity: the change over 2d is 2d times the next derivative, which stays
            # below 1e6 on these curves (sharpest: the tendon toe), so below 1e-4.
            assert abs(hi - lo) < 1e-4, (key, xj, order, lo, hi)


@pytest.mark.parametrize("key", sorted(CURVES))
def test_value_matches_the_parametric_curve(key: str) -> None:
    # Solving x(u) = x to 100 eps (OpenSim's calcU tolerance) reproduces y(u): sample the
    # segments in u, evaluate at the resulting x, compare with y(u).
    curve = CURVES[key]
    for i in range(curve.n_segments):
        pts = np.array([segment_derivatives(curve, i, u)[:3] for u in np.linspace(0.0, 1.0, 37)])
        x, y, dydx = pts.T
        np.testing.assert_allclose(curve(x), y, rtol=0.0, atol=1e-12 * max(1.0, np.abs(curve.ctrl_y).max()))
        inner = slice(1, -1)  # the segment's end points are shared with its neighbour
        np.testing.assert_allclose(curve.derivative(x[inner]), dydx[inner], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("key", sorted(CURVES))
def test_derivatives_match_finite_differences(key: str) -> None:
    curve = CURVES[key]
    lo, hi = curve.domain
    x = np.linspace(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), 157)
    d = 1e-6 * (hi - lo)
    fd1 = (curve(x + d) - curve(x - d)) / (2 * d)
    scale1 = np.abs(curve.derivative(x)).max()
    # Central differences with step 1e-6 of the domain: truncation O(d^2 y''') plus
    # round-off O(eps y / d); 1e-6 of the slope's range bounds both here.
    np.testing.assert_allclose(curve.derivative(x), fd1, rtol=0.0, atol=1e-6 * scale1)
    # The curves are C2, not C3: y''' jumps at the joints, where the central difference of
    # y' errs by O(d y'''). Compare the curvature away from them.
    joints = np.concatenate([curve.ctrl_x[:, 0], curve.ctrl_x[-1:, 5]])
    away = np.abs(x[:, None] - joints[None, :]).min(axis=1) > 1e3 * d
    xa = x[away]
    fd2 = (curve.derivative(xa + d) - curve.derivative(xa - d)) / (2 * d)
    scale2 = np.abs(curve.derivative(xa, 2)).max()
    np.testing.assert_allclose(curve.derivative(xa, 2), fd2, rtol=0.0, atol=1e-5 * scale2)


@pytest.mark.parametrize("key", ["fpe", "fse"])
def test_integral_is_consistent_with_the_curve(key: str) -> None:
    # OpenSim integrates these two (potential energy). The integral's derivative is the
    # curve, and it matches adaptive quadrature of the curve (independent of the Bezier form).
    curve = CURVES[key]
    x = np.linspace(curve.x0 - 0.05, curve.x1 + 0.2, 23)
    integral = curve.integral(x)
    expected = [quad(lambda t: float(curve(t)), curve.x0, xi, epsabs=1e-13, limit=200)[0] if xi > curve.x0 else 0.0
                for xi in x]
    np.testing.assert_allclose(integral, expected, rtol=1e-9, atol=1e-12)
    d = 1e-6
    fd = (curve.integral(x + d) - curve.integral(x - d)) / (2 * d)
    np.testing.assert_allclose(fd, curve(x), rtol=0.0, atol=1e-7)


# ----------------------------------------------------------------------------- evaluation
def exact_bezier(points: np.ndarray, u: float) -> tuple[float, float]:
    """(value, d/du) of the quintic Bezier in exact rational arithmetic, rounded once."""
    p = [Fraction(float(v)) for v in points]
    t = Fraction(u)
    value = sum(math.comb(5, k) * t**k * (1 - t) ** (5 - k) * p[k] for k in range(6))
    slope = sum(math.comb(4, k) * t**k * (1 - t) ** (4 - k) * 5 * (p[k + 1] - p[k]) for k in range(5))
    return float(value), float(slope)


@pytest.mark.parametrize("key", sorted(CURVES))
def test_power_basis_evaluation_is_exact_to_round_off(key: str) -> None:
    # The kernels evaluate each segment from power-basis coefficients packed with it.
    # Against exact arithmetic they err by round-off only (measured <= 8e-15; OpenSim's
    # expanded Bernstein forms, ``bezier_derivative_u``, by up to 4e-14, so 1e-13 between them).
    curve = CURVES[key]
    packed = np.array(curve.packed)
    for i in range(curve.n_segments):
        ox = bezier.HEADER + bezier.SEGMENT * i
        for u in np.linspace(0.0, 1.0, 11):
            x, dx, y, dy = bezier._power_point(u, packed, ox)
            expected = exact_bezier(curve.ctrl_x[i], u) + exact_bezier(curve.ctrl_y[i], u)
            np.testing.assert_allclose([x, dx, y, dy], np.array(expected)[[0, 1, 2, 3]], rtol=0, atol=1e-14)
            opensim = [bezier.bezier_derivative_u(u, packed, ox + o, d) for o in (0, 6) for d in (0, 1)]
            np.testing.assert_allclose([x, dx, y, dy], opensim, rtol=0, atol=1e-13)


@pytest.mark.parametrize("key", sorted(CURVES))
def test_packed_guess_of_u(key: str) -> None:
    # The piecewise-cubic guess of u(x) that seeds Newton's method: u itself at its knots
    # (to the u solve's tolerance), within 0.05 of it between (measured <= 0.025).
    curve = CURVES[key]
    packed = np.array(curve.packed)
    for i in range(curve.n_segments):
        ox = bezier.HEADER + bezier.SEGMENT * i
        u = np.linspace(0.0, 1.0, 201)
        x = np.array([bezier._power_point(v, packed, ox)[0] for v in u])
        guess = np.array([bezier._u_guess(packed, ox, v) for v in x])
        assert np.abs(guess - u).max() < 0.05
        knots = curve.ctrl_x[i, 0] + (curve.ctrl_x[i, 5] - curve.ctrl_x[i, 0]) * np.arange(9) / 8
        solved = np.array([bezier._solve_u(packed, ox, v) for v in knots])
        np.testing.assert_allclose([bezier._u_guess(packed, ox, v) for v in knots], solved, rtol=0, atol=1e-12)


@pytest.mark.parametrize("key", sorted(CURVES))
def test_iterative_evaluations_match_the_direct_one(key: str) -> None:
    # Solvers evaluate a curve at a converging sequence of x: from the previous solution
    # (``curve_value_and_derivative_near``), or one Newton step of the u solve per call
    # (``curve_newton_step``). A walk through every segment and both extrapolations,
    # with steps small and large.
    curve = CURVES[key]
    packed = np.array(curve.packed)
    lo, hi = curve.domain
    walk = np.concatenate([np.linspace(lo - 0.1, hi + 0.1, 60), np.linspace(hi, lo, 7), lo + (hi - lo) * 0.3
                           + 1e-7 * np.arange(5)])
    seg, x_near, u_near, dxdu_near = -1, 0.0, 0.0, 0.0
    for x in walk:
        y, dydx = bezier.curve_value_and_derivative(packed, 0, x)
        y_near, dydx_near, seg, u_near, dxdu_near = bezier.curve_value_and_derivative_near(
            packed, 0, x, seg, x_near, u_near, dxdu_near)
        x_near = x
        # Both meet |x(u) - x| <= 100 eps from different starts: y differs by at most
        # 2 |dy/dx| 100 eps (plus round-off); the slopes by less than 1e-10 relative.
        assert abs(y_near - y) <= 2 * abs(dydx) * bezier.U_TOLERANCE + 1e-15
        assert dydx_near == pytest.approx(dydx, rel=1e-10, abs=1e-12)
        # Newton steps from the packed guess: |x(u) - x| falls quadratically (measured
        # err_k+1 <= 200 err_k^2) to round-off (a few ulp of x), inside OpenSim's
        # tolerance within 4 steps (measured).
        s, u, errors = -1, 0.0, []
        for _ in range(5):
            y_n, dydx_n, err, s, u, _ = bezier.curve_newton_step(packed, 0, x, s, u)
            errors.append(abs(err))
        assert errors[-1] <= bezier.U_TOLERANCE
        assert all(e1 <= 1e3 * e0 * e0 + 8 * bezier.EPS * max(1.0, abs(x)) for e0, e1 in zip(errors, errors[1:]))
        assert abs(y_n - y) <= 2 * abs(dydx) * bezier.U_TOLERANCE + 1e-15
        assert dydx_n == pytest.approx(dydx, rel=1e-10, abs=1e-12)


# ----------------------------------------------------------------------------- construction
def test_corner_control_points_meet_the_end_tangents() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        x0, y0 = rng.uniform(-1, 1, 2)
        dx, k0 = rng.uniform(0.2, 2.0), rng.uniform(0.0, 0.5)
        k1 = k0 + rng.uniform(0.5, 5.0)
        # A convex corner: the second point lies above the first tangent.
        x1 = x0 + dx
        y1 = y0 + 0.5 * (k0 + k1) * dx
        c = rng.uniform(0.0, 1.0)
        cx, cy = bezier.quintic_bezier_corner_control_points(x0, y0, k0, x1, y1, k1, c)
        curve = SmoothSegmentedFunction(cx, cy, x0, x1, y0, y1, k0, k1)
        start = segment_derivatives(curve, 0, 0.0)
        end = segment_derivatives(curve, 0, 1.0)
        np.testing.assert_allclose(start[:3], [x0, y0, k0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(end[:3], [x1, y1, k1], rtol=1e-12, atol=1e-12)
        # Doubled inner control points (OpenSim's "original code").
        assert cx[1] == cx[2] and cx[3] == cx[4] and cy[1] == cy[2] and cy[3] == cy[4]


def test_packed_layout() -> None:
    fse = CURVES["fse"]
    packed = np.array(fse.packed)  # a writable copy, as muscle parameter rows are
    assert packed.size == bezier.packed_size(2)
    assert packed[0] == 2 and tuple(packed[1:7]) == (fse.x0, fse.x1, fse.y0, fse.y1, fse.dydx0, fse.dydx1)
    np.testing.assert_array_equal(packed[7:13], fse.ctrl_x[0])
    np.testing.assert_array_equal(packed[13:19], fse.ctrl_y[0])
    assert bezier.curve_value(packed, 0, 1.049) == pytest.approx(1.0, abs=1e-12)
    # Offsets: a curve packed after other data evaluates the same.
    row = np.concatenate([np.full(5, np.nan), packed])
    assert bezier.curve_value_and_derivative(row, 5, 1.02) == pytest.approx(
        (float(fse(1.02)), float(fse.derivative(1.02))), rel=1e-15)
    assert math.isnan(bezier.curve_value(packed, 0, math.nan))


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: bezier.fiber_force_velocity_curve(0.9, 0.0, 0.25, 5.0, 0.0, 0.15, 0.6, 0.9), "force multiplier"),
        (lambda: bezier.fiber_force_velocity_inverse_curve(1.4, 0.0, 0.25, 5.0, 0.075, 0.15, 0.6, 0.9),
         "concentric slope at vmax"),
        (lambda: bezier.fiber_active_force_length_curve(0.8, 0.73, 1.0, 1.8, 0.0, 0.8, 1.0), "lce0 < lce1"),
        (lambda: bezier.fiber_force_length_curve(0.0, 0.7, 0.2, 1.0, 0.75), "stiffness at one norm force"),
        (lambda: bezier.tendon_force_length_curve(0.049, 28.0, 1.2, 0.5), "toe end"),
        (lambda: bezier.quintic_bezier_corner_control_points(0, 0, 0, 1, 1, 1, 1.5), "curviness"),
        (lambda: bezier.quintic_bezier_corner_control_points(0, 0, 2, 1, 1, 3, 0.5), "C-shaped"),
        (lambda: CURVES["fse"].derivative(1.0, 3), "order"),
    ],
)
def test_invalid_curve_parameters_raise(make, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=message):
        make()
