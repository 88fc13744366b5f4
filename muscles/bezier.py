"""Segmented quintic Bezier curves, OpenSim's ``SmoothSegmentedFunction`` family.

A port of OpenSim's ``SegmentedQuinticBezierToolkit`` (control points of a "corner" and
Bezier evaluation), ``SmoothSegmentedFunction`` (a C2-continuous curve y(x) made of quintic
Bezier segments, linearly extrapolated outside [x0, x1]) and the curve formulas of
``SmoothSegmentedFunctionFactory`` used by ``Millard2012EquilibriumMuscle``
(M. Millard, ``OpenSim/Common/*.cpp``; Millard et al. 2013, J Biomech Eng 135:021005).

Each segment is the parametric curve ``(x(u), y(u))``, ``u in [0, 1]``, with six control
points per coordinate. To evaluate y at x: find the segment whose x-range holds x, solve
``x(u) = x`` for u (Newton on the quintic, safeguarded by bisection since x(u) is monotone
on a corner segment; polished to ``|x(u) - x| <= 100 eps`` like OpenSim's ``calcU``), then
evaluate ``y(u)`` and ``dy/dx = y'(u) / x'(u)``. OpenSim seeds that Newton iteration from a
cubic-spline fit of u(x); here each segment packs a piecewise-cubic (Hermite) fit of u(x)
on 8 cells, within 0.03 of u, from which Newton needs 2-4 steps. The converged u, and so y,
agree to round-off with any seed. The kernels evaluate x(u), y(u) and their slopes from
power-basis coefficients packed with each segment (Horner's rule, exact to round-off: more
accurate than OpenSim's expanded Bernstein forms, which ``bezier_derivative_u`` keeps).

Solvers that evaluate curves at a converging sequence of x use ``curve_value_and_derivative_near``
(the u solve started from the previous solution) or ``curve_newton_step`` (one Newton step of
the u solve per call, so that u converges along with the solver's own unknown).

The curves live in flat float arrays (``SmoothSegmentedFunction.packed``) so that the
compiled muscle kernels can evaluate them from a muscle's parameter row: at offset ``o``,
``[n, x0, x1, y0, y1, dydx0, dydx1]`` then, per segment (``SEGMENT`` floats), 6 x and 6 y
control points, 6 power-basis coefficients of x(u) and of y(u), and the guess of u(x).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from muscles.jit import kernel

EPS = 2.220446049250313e-16
SQRT_EPS = math.sqrt(EPS)
#: OpenSim's ``UTOL``: tolerance on |x(u) - x| when solving for u.
U_TOLERANCE = EPS * 1e2
_MAX_U_ITERATIONS = 60

HEADER = 7  # n, x0, x1, y0, y1, dydx0, dydx1
#: Cells of the piecewise-cubic first guess of u(x) packed with each segment.
U_GUESS_CELLS = 8
# A packed segment: 6 x and 6 y control points, the power-basis coefficients of x(u) and
# y(u), then the guess of u(x) (scale, and (u, du/ds) at U_GUESS_CELLS + 1 knots).
_X_POWER = 12
_Y_POWER = 18
_U_GUESS = 24
SEGMENT = _U_GUESS + 1 + 2 * (U_GUESS_CELLS + 1)  # floats per packed segment


def packed_size(n_segments: int) -> int:
    """Number of floats a curve of ``n_segments`` segments takes when packed."""
    return HEADER + SEGMENT * n_segments


# --------------------------------------------------------------------------- Bezier
@kernel
def bezier_derivative_u(u: float, c: np.ndarray, o: int, order: int) -> float:
    """d^order/du^order of the quintic Bezier with control points ``c[o:o+6]``, order 0..2.

    The expanded polynomial forms of OpenSim's ``calcQuinticBezierCurveDerivU``.
    """
    p0 = c[o]
    p1 = c[o + 1]
    p2 = c[o + 2]
    p3 = c[o + 3]
    p4 = c[o + 4]
    p5 = c[o + 5]
    if order == 0:
        u4 = u
        u3 = u4 * u
        u2 = u3 * u
        u1 = u2 * u
        u0 = u1 * u
        t2 = u1 * 5.0
        t3 = u2 * 10.0
        t4 = u3 * 10.0
        t5 = u4 * 5.0
        t9 = u0 * 5.0
        t10 = u1 * 20.0
        t11 = u2 * 30.0
        t15 = u0 * 10.0
        return (p0 * (u0 * (-1.0) + t2 - t3 + t4 - t5 + 1.0)
                + p1 * (t9 - t10 + t11 + u3 * (-20.0) + t5)
                + p2 * (-t15 + u1 * 30.0 - t11 + t4)
                + p3 * (t15 - t10 + t3)
                + p4 * (-t9 + t2) + p5 * u0)
    if order == 1:
        t1 = u * u
        t2 = t1 * t1
        t4 = t1 * u
        t5 = t4 * 20.0
        t6 = t1 * 30.0
        t7 = u * 20.0
        t10 = t2 * 25.0
        t11 = t4 * 80.0
        t12 = t1 * 90.0
        t16 = t2 * 50.0
        return (p0 * (t2 * (-5.0) + t5 - t6 + t7 - 5.0)
                + p1 * (t10 - t11 + t12 + u * (-40.0) + 5.0)
                + p2 * (-t16 + t4 * 120.0 - t12 + t7)
                + p3 * (t16 - t11 + t6)
                + p4 * (-t10 + t5)
                + p5 * t2 * 5.0)
    if order == 2:
        t1 = u * u
        t2 = t1 * u
        t4 = t1 * 60.0
        t5 = u * 60.0
        t8 = t2 * 100.0
        t9 = t1 * 240.0
        t10 = u * 180.0
        t13 = t2 * 200.0
        return (p0 * (t2 * (-20.0) + t4 - t5 + 20.0)
                + p1 * (t8 - t9 + t10 - 40.0)
                + p2 * (-t13 + t1 * 360.0 - t10 + 20.0)
                + p3 * (t13 - t9 + t5)
                + p4 * (-t8 + t4)
                + p5 * t2 * 20.0)
    return math.nan


@kernel
def _power_point(u: float, c: np.ndarray, ox: int) -> tuple[float, float, float, float]:
    """(x, dx/du, y, dy/du) at u of the packed segment at ``ox``, from its power-basis form."""
    a = ox + _X_POWER
    b = ox + _Y_POWER
    x = c[a] + u * (c[a + 1] + u * (c[a + 2] + u * (c[a + 3] + u * (c[a + 4] + u * c[a + 5]))))
    dx = c[a + 1] + u * (2.0 * c[a + 2] + u * (3.0 * c[a + 3] + u * (4.0 * c[a + 4] + u * (5.0 * c[a + 5]))))
    y = c[b] + u * (c[b + 1] + u * (c[b + 2] + u * (c[b + 3] + u * (c[b + 4] + u * c[b + 5]))))
    dy = c[b + 1] + u * (2.0 * c[b + 2] + u * (3.0 * c[b + 3] + u * (4.0 * c[b + 4] + u * (5.0 * c[b + 5]))))
    return x, dx, y, dy


@kernel
def _power_x(u: float, c: np.ndarray, ox: int) -> tuple[float, float]:
    """(x, dx/du) at u of the packed segment at ``ox``."""
    a = ox + _X_POWER
    x = c[a] + u * (c[a + 1] + u * (c[a + 2] + u * (c[a + 3] + u * (c[a + 4] + u * c[a + 5]))))
    dx = c[a + 1] + u * (2.0 * c[a + 2] + u * (3.0 * c[a + 3] + u * (4.0 * c[a + 4] + u * (5.0 * c[a + 5]))))
    return x, dx


@kernel
def _power_d2(u: float, c: np.ndarray, a: int) -> float:
    """d2/du2 of the power-basis quintic at ``a``."""
    return 2.0 * c[a + 2] + u * (6.0 * c[a + 3] + u * (12.0 * c[a + 4] + u * (20.0 * c[a + 5])))


@kernel
def _segment(c: np.ndarray, o: int, x: float) -> int:
    """Index of the segment whose x-range holds ``x`` (OpenSim ``calcIndex``), -1 if none."""
    n = int(c[o])
    for i in range(n):
        base = o + HEADER + SEGMENT * i
        if c[base] <= x < c[base + 5]:
            return i
    if x == c[o + HEADER + SEGMENT * (n - 1) + 5]:
        return n - 1
    return -1


@kernel
def _on_segment(c: np.ndarray, o: int, i: int, x: float) -> bool:
    """True if segment ``i`` (>= 0) is the one ``_segment`` finds for ``x``."""
    ox = o + HEADER + SEGMENT * i
    return c[ox] <= x < c[ox + 5] or (x == c[ox + 5] and i == int(c[o]) - 1)


@kernel
def _u_guess(c: np.ndarray, ox: int, x: float) -> float:
    """First guess of u(x) on the segment at ``ox``: its packed piecewise-cubic fit."""
    g = ox + _U_GUESS
    t = (x - c[ox]) * c[g]
    k = min(max(int(t), 0), U_GUESS_CELLS - 1)
    s = t - k
    q = g + 1 + 2 * k
    u0, m0, u1, m1 = c[q], c[q + 1], c[q + 2], c[q + 3]
    return u0 + s * (m0 + s * ((3.0 * (u1 - u0) - 2.0 * m0 - m1) + s * (2.0 * (u0 - u1) + m0 + m1)))


@kernel
def _polish_u(c: np.ndarray, ox: int, x: float, u: float) -> float:
    """u in [0, 1] with x(u) = x on the segment at ``ox``, by Newton's method from ``u``.

    Kept inside a bisection bracket (x(u) increases on a corner segment); stops at
    ``|x(u) - x| <= U_TOLERANCE`` as OpenSim's ``calcU``.
    """
    lo = 0.0
    hi = 1.0
    u = min(max(u, 0.0), 1.0)
    for _ in range(_MAX_U_ITERATIONS):
        xu, df = _power_x(u, c, ox)
        f = xu - x
        if abs(f) <= U_TOLERANCE:
            break
        if f > 0.0:
            hi = u
        else:
            lo = u
        un = u - f / df if df > 0.0 else -1.0
        if not lo < un < hi:
            un = 0.5 * (lo + hi)
        if un == u:
            break
        u = un
    return u


@kernel
def _solve_u(c: np.ndarray, ox: int, x: float) -> float:
    """u in [0, 1] with x(u) = x on the segment at ``ox``, from the packed guess."""
    return _polish_u(c, ox, x, _u_guess(c, ox, x))


@kernel
def curve_derivative(c: np.ndarray, o: int, x: float, order: int) -> float:
    """d^order y/dx^order (order 0, 1 or 2) of the packed curve at offset ``o``."""
    if x < c[o + 1]:
        if order == 0:
            return c[o + 3] + c[o + 5] * (x - c[o + 1])
        return c[o + 5] if order == 1 else 0.0
    if x > c[o + 2]:
        if order == 0:
            return c[o + 4] + c[o + 6] * (x - c[o + 2])
        return c[o + 6] if order == 1 else 0.0
    i = _segment(c, o, x)
    if i < 0:
        return math.nan
    ox = o + HEADER + SEGMENT * i
    u = _solve_u(c, ox, x)
    _, dxdu, y, dydu = _power_point(u, c, ox)
    if order == 0:
        return y
    if order == 1:
        return dydu / dxdu
    t1 = 1.0 / dxdu
    return (_power_d2(u, c, ox + _Y_POWER) * t1 - dydu / (dxdu * dxdu) * _power_d2(u, c, ox + _X_POWER)) * t1


@kernel
def curve_value(c: np.ndarray, o: int, x: float) -> float:
    """y(x) of the packed curve at offset ``o``."""
    return curve_derivative(c, o, x, 0)


@kernel
def curve_value_and_derivative(c: np.ndarray, o: int, x: float) -> tuple[float, float]:
    """(y, dy/dx) at x with one solve for u (OpenSim ``calcValueAndFirstDerivative``)."""
    if x < c[o + 1]:
        return c[o + 3] + c[o + 5] * (x - c[o + 1]), c[o + 5]
    if x > c[o + 2]:
        return c[o + 4] + c[o + 6] * (x - c[o + 2]), c[o + 6]
    i = _segment(c, o, x)
    if i < 0:
        return math.nan, math.nan
    ox = o + HEADER + SEGMENT * i
    _, dxdu, y, dydu = _power_point(_solve_u(c, ox, x), c, ox)
    return y, dydu / dxdu


@kernel
def curve_value_and_derivative_near(
    c: np.ndarray, o: int, x: float, seg: int, x_near: float, u_near: float, dxdu_near: float
) -> tuple[float, float, int, float, float]:
    """(y, dy/dx, segment, u, dx/du) at x, the u solve started from a nearby solution.

    ``(seg, u_near, dxdu_near)`` is what this function returned for an earlier ``x_near``;
    when x lies on the same segment, Newton starts from the tangent prediction
    ``u_near + (x - x_near) / dxdu_near``, else from the packed guess (``seg = -1``: none).
    The result is polished to the tolerance of ``curve_value_and_derivative``. Outside the
    Bezier domain the returned segment is -1.
    """
    if x < c[o + 1]:
        return c[o + 3] + c[o + 5] * (x - c[o + 1]), c[o + 5], -1, 0.0, 0.0
    if x > c[o + 2]:
        return c[o + 4] + c[o + 6] * (x - c[o + 2]), c[o + 6], -1, 0.0, 0.0
    if seg >= 0 and _on_segment(c, o, seg, x):
        ox = o + HEADER + SEGMENT * seg
        u = _polish_u(c, ox, x, u_near + (x - x_near) / dxdu_near if dxdu_near > 0.0 else u_near)
    else:
        seg = _segment(c, o, x)
        if seg < 0:
            return math.nan, math.nan, -1, 0.0, 0.0
        ox = o + HEADER + SEGMENT * seg
        u = _solve_u(c, ox, x)
    _, dxdu, y, dydu = _power_point(u, c, ox)
    return y, dydu / dxdu, seg, u, dxdu


@kernel
def curve_newton_step(
    c: np.ndarray, o: int, x: float, seg: int, u: float
) -> tuple[float, float, float, int, float, float]:
    """One Newton step of the u solve at x, for solvers that converge u along with x.

    From the guess ``u`` on segment ``seg`` (the packed guess when ``seg = -1`` or x lies
    on another segment) returns ``(y, dy/dx, err, seg, u_new, du/dx)``: ``err = x(u) - x``,
    ``y`` corrected to first order in err (``y(u) - y'(u) err / x'(u)``), ``u_new`` the
    Newton iterate and ``du/dx = 1 / x'(u)``. As err goes to 0 these converge
    quadratically to ``curve_value_and_derivative``'s values. Outside the Bezier domain
    the curve is linear: exact values, err 0, segment -1.
    """
    if x < c[o + 1]:
        return c[o + 3] + c[o + 5] * (x - c[o + 1]), c[o + 5], 0.0, -1, 0.0, 0.0
    if x > c[o + 2]:
        return c[o + 4] + c[o + 6] * (x - c[o + 2]), c[o + 6], 0.0, -1, 0.0, 0.0
    if seg < 0 or not _on_segment(c, o, seg, x):
        seg = _segment(c, o, x)
        if seg < 0:
            return math.nan, math.nan, math.nan, -1, 0.0, 0.0
        u = _u_guess(c, o + HEADER + SEGMENT * seg, x)
    ox = o + HEADER + SEGMENT * seg
    xu, dxdu, y, dydu = _power_point(min(max(u, 0.0), 1.0), c, ox)
    err = xu - x
    dudx = 1.0 / dxdu
    dydx = dydu * dudx
    return y - dydx * err, dydx, err, seg, min(max(u, 0.0), 1.0) - err * dudx, dudx


@kernel
def _curve_many(c: np.ndarray, x: np.ndarray, order: int, out: np.ndarray) -> None:
    for k in range(x.shape[0]):
        out[k] = curve_derivative(c, 0, x[k], order)


@kernel
def _u_many(c: np.ndarray, x: np.ndarray, seg: np.ndarray, u: np.ndarray) -> None:
    for k in range(x.shape[0]):
        i = _segment(c, 0, x[k])
        seg[k] = i
        u[k] = _solve_u(c, HEADER + SEGMENT * i, x[k]) if i >= 0 else math.nan


@kernel
def _fill_u_guess(c: np.ndarray) -> None:
    """Write each segment's ``_u_guess`` data into the packed curve ``c`` (offset 0).

    For M cells evenly spaced in x over the segment: the scale M / (x_b - x_a), then u and
    du/ds (s: position in a cell, 0..1) at the M + 1 knots, u solved to OpenSim's tolerance.
    Only a starting point for Newton's method: a degenerate segment (x_b <= x_a) keeps
    zeros (the guess u = 0).
    """
    m = U_GUESS_CELLS
    for i in range(int(c[0])):
        ox = HEADER + SEGMENT * i
        width = c[ox + 5] - c[ox]
        if not width > 0.0:
            continue
        g = ox + _U_GUESS
        c[g] = m / width
        for j in range(m + 1):
            u = _polish_u(c, ox, c[ox] + width * j / m, j / m)
            dxdu = _power_x(u, c, ox)[1]
            c[g + 1 + 2 * j] = u
            c[g + 2 + 2 * j] = width / (m * dxdu) if dxdu > 0.0 else 0.0


# a_k = C(5, k) sum_i (-1)^(k - i) C(k, i) p_i: the power basis of a quintic Bezier.
_POWER_BASIS = np.array([[math.comb(5, k) * (-1) ** (k - i) * math.comb(k, i) if i <= k else 0 for i in range(6)]
                         for k in range(6)], dtype=np.float64)


def _power_coefficients(p: np.ndarray) -> np.ndarray:
    """Power-basis coefficients a_0..a_5 of the quintic Bezier with control points ``p``.

    The rows of ``_POWER_BASIS`` past the first sum to zero, so they act on ``p_i - p_0``
    instead, which keeps the cancellation small; ``a_0 = p_0``.
    """
    out = _POWER_BASIS @ (p - p[0])
    out[0] = p[0]
    return out


# --------------------------------------------------------------------------- curve
@dataclass(frozen=True, eq=False)
class SmoothSegmentedFunction:
    """A C2 curve y(x) of quintic Bezier segments, linear outside ``[x0, x1]``.

    Attributes:
        ctrl_x, ctrl_y: control points, shape ``(n_segments, 6)``.
        x0, x1: domain of the Bezier part; y0, y1 and dydx0, dydx1: value and slope of
            the linear extrapolations at its ends.
        name: a label used in error messages.
    """

    ctrl_x: np.ndarray
    ctrl_y: np.ndarray
    x0: float
    x1: float
    y0: float
    y1: float
    dydx0: float
    dydx1: float
    name: str = "curve"

    def __post_init__(self) -> None:
        cx = np.array(self.ctrl_x, dtype=np.float64).reshape(-1, 6)
        cy = np.array(self.ctrl_y, dtype=np.float64).reshape(-1, 6)
        if cx.shape != cy.shape or cx.shape[0] == 0:
            raise ValueError(f"{self.name}: ctrl_x and ctrl_y need the same shape (n_segments, 6)")
        cx.setflags(write=False)
        cy.setflags(write=False)
        object.__setattr__(self, "ctrl_x", cx)
        object.__setattr__(self, "ctrl_y", cy)
        packed = np.concatenate(
            [[cx.shape[0], self.x0, self.x1, self.y0, self.y1, self.dydx0, self.dydx1],
             np.hstack([cx, cy, [_power_coefficients(r) for r in cx], [_power_coefficients(r) for r in cy],
                        np.zeros((cx.shape[0], SEGMENT - _U_GUESS))]).ravel()]
        ).astype(np.float64)
        _fill_u_guess(packed)
        # Kept writable for the kernels (numba compiles read-only arrays separately);
        # the public ``packed`` is a read-only view.
        object.__setattr__(self, "_kernel_data", packed)
        view = packed.view()
        view.setflags(write=False)
        object.__setattr__(self, "_packed", view)

    @property
    def n_segments(self) -> int:
        return int(self.ctrl_x.shape[0])

    @property
    def packed(self) -> np.ndarray:
        """Flat layout read by the kernels (``curve_value(packed, 0, x)``), read-only."""
        return self._packed  # type: ignore[attr-defined]

    @property
    def domain(self) -> tuple[float, float]:
        """x-range of the Bezier segments (OpenSim ``getCurveDomain``)."""
        return float(self.ctrl_x[0, 0]), float(self.ctrl_x[-1, -1])

    def derivative(self, x: ArrayLike, order: int = 1) -> np.ndarray:
        """d^order y / dx^order at ``x`` (order 0, 1 or 2), same shape as ``x``."""
        if order not in (0, 1, 2):
            raise ValueError(f"{self.name}: derivative order {order!r} is invalid; allowed: 0, 1, 2")
        xa = np.asarray(x, dtype=np.float64)
        flat = np.ascontiguousarray(xa.ravel())
        out = np.empty_like(flat)
        _curve_many(self._kernel_data, flat, order, out)  # type: ignore[attr-defined]
        return out.reshape(xa.shape)

    def __call__(self, x: ArrayLike) -> np.ndarray:
        """y(x)."""
        return self.derivative(x, 0)

    value = __call__

    def integral(self, x: ArrayLike) -> np.ndarray:
        """Integral of y from ``x0`` to ``x`` (OpenSim ``calcIntegral``, left to right).

        Exact: on a segment ``y dx = y(u) x'(u) du`` is a degree-9 polynomial in u, which
        5-point Gauss-Legendre quadrature integrates without error. (OpenSim splines a
        numerical integral; for x < x0 its extrapolation drops a factor (x - x0) from the
        slope term, which vanishes for its default muscle curves, whose dydx0 is 0.)
        """
        xa = np.asarray(x, dtype=np.float64)
        flat = np.ascontiguousarray(np.clip(xa.ravel(), self.x0, self.x1))
        seg = np.empty(flat.size, dtype=np.int64)
        u = np.empty(flat.size)
        _u_many(self._kernel_data, flat, seg, u)  # type: ignore[attr-defined]
        nodes, weights = np.polynomial.legendre.leggauss(5)
        full = np.array([self._segment_integral(i, 1.0, nodes, weights) for i in range(self.n_segments)])
        before = np.concatenate([[0.0], np.cumsum(full)])
        total = np.array(
            [before[s] + self._segment_integral(s, uk, nodes, weights) for s, uk in zip(seg, u)]
        ).reshape(xa.shape)
        below = xa < self.x0
        above = xa > self.x1
        d0 = xa - self.x0
        d1 = xa - self.x1
        total = np.where(below, self.y0 * d0 + 0.5 * self.dydx0 * d0 * d0, total)
        total = np.where(above, before[-1] + self.y1 * d1 + 0.5 * self.dydx1 * d1 * d1, total)
        return total

    def _segment_integral(self, i: int, u_end: float, nodes: np.ndarray, weights: np.ndarray) -> float:
        uq = 0.5 * u_end * (nodes + 1.0)
        c = np.ascontiguousarray(np.concatenate([self.ctrl_x[i], self.ctrl_y[i]]))
        y = np.array([bezier_derivative_u(float(v), c, 6, 0) for v in uq])
        dx = np.array([bezier_derivative_u(float(v), c, 0, 1) for v in uq])
        return float(0.5 * u_end * np.sum(weights * y * dx))


# --------------------------------------------------------------------------- factory
def scale_curviness(curviness: float) -> float:
    """Map curviness in [0, 1] to the corner control-point fraction 0.1..0.9 (OpenSim)."""
    return 0.1 + 0.8 * curviness


def quintic_bezier_corner_control_points(
    x0: float, y0: float, dydx0: float, x1: float, y1: float, dydx1: float, curviness: float,
    name: str = "curve",
) -> tuple[np.ndarray, np.ndarray]:
    """Control points (x, y) of a C-shaped corner between two points and slopes.

    OpenSim ``calcQuinticBezierCornerControlPoints``: the middle control points sit a
    fraction ``curviness`` of the way from each end towards the intersection of the end
    tangents (the "original code", with two doubled control points).
    """
    if not 0.0 <= curviness <= 1.0:
        raise ValueError(f"{name}: corner curviness {curviness!r} must be in [0, 1]")
    if abs(dydx0 - dydx1) > SQRT_EPS:
        xc = (y1 - y0 - x1 * dydx1 + x0 * dydx0) / (dydx0 - dydx1)
    else:
        xc = (x1 + x0) / 2
    yc = (xc - x1) * dydx1 + y1
    a = (xc - x0) ** 2 + (yc - y0) ** 2
    b = (xc - x1) ** 2 + (yc - y1) ** 2
    c = (x1 - x0) ** 2 + (y1 - y0) ** 2
    if not (c > a and c > b):
        raise ValueError(
            f"{name}: the end tangents from ({x0:.6g}, {y0:.6g}) slope {dydx0:.6g} to "
            f"({x1:.6g}, {y1:.6g}) slope {dydx1:.6g} do not form a C-shaped corner"
        )
    x0m = x0 + curviness * (xc - x0)
    y0m = y0 + curviness * (yc - y0)
    x1m = x1 + curviness * (xc - x1)
    y1m = y1 + curviness * (yc - y1)
    return (np.array([x0, x0m, x0m, x1m, x1m, x1]), np.array([y0, y0m, y0m, y1m, y1m, y1]))


def _join(corners: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([cx for cx, _ in corners]), np.array([cy for _, cy in corners])


def _require(ok: bool, name: str, message: str) -> None:
    if not ok:
        raise ValueError(f"{name}: {message}")


@functools.lru_cache(maxsize=256)  # pure and immutable: a study rebuilds the same curves
def fiber_active_force_length_curve(
    x0: float, x1: float, x2: float, x3: float, ylow: float, dydx: float, curviness: float,
    name: str = "ActiveForceLengthCurve",
) -> SmoothSegmentedFunction:
    """Active force-length (OpenSim ``createFiberActiveForceLengthCurve``), 5 segments.

    x0: minimum active normalised length, x1: transition length, x2: optimal length (1),
    x3: maximum active length, ylow: minimum value, dydx: shallow ascending slope.
    """
    root_eps = SQRT_EPS
    _require(x0 >= 0 and x1 > x0 + root_eps and x2 > x1 + root_eps and x3 > x2 + root_eps,
             name, "needs 0 <= lce0 < lce1 < lce2 < lce3")
    _require(ylow >= 0, name, "minimum value must be >= 0")
    upper = (1 - ylow) / (x2 - x1)
    _require(0 <= dydx < upper, name, f"shallow ascending slope must be in [0, {upper:.6g})")
    _require(0 <= curviness <= 1, name, "curviness must be in [0, 1]")
    c = scale_curviness(curviness)
    x_delta = 0.05 * x2
    xs = x2 - x_delta
    y0 = 0.0
    dydx0 = 0.0
    y1 = 1 - dydx * (xs - x1)
    dydx01 = 1.25 * (y1 - y0) / (x1 - x0)
    x01 = x0 + 0.5 * (x1 - x0)
    y01 = y0 + 0.5 * (y1 - y0)
    x1s = x1 + 0.5 * (xs - x1)
    y1s = y1 + 0.5 * (1 - y1)
    dydx1s = dydx
    y2 = 1.0
    dydx2 = 0.0
    y3 = 0.0
    dydx3 = 0.0
    x23 = (x2 + x_delta) + 0.5 * (x3 - (x2 + x_delta))
    y23 = y2 + 0.5 * (y3 - y2)
    dydx23 = (y3 - y2) / ((x3 - x_delta) - (x2 + x_delta))
    cx, cy = _join([
        quintic_bezier_corner_control_points(x0, ylow, dydx0, x01, y01, dydx01, c, name),
        quintic_bezier_corner_control_points(x01, y01, dydx01, x1s, y1s, dydx1s, c, name),
        quintic_bezier_corner_control_points(x1s, y1s, dydx1s, x2, y2, dydx2, c, name),
        quintic_bezier_corner_control_points(x2, y2, dydx2, x23, y23, dydx23, c, name),
        quintic_bezier_corner_control_points(x23, y23, dydx23, x3, ylow, dydx3, c, name),
    ])
    return SmoothSegmentedFunction(cx, cy, x0, x3, ylow, ylow, 0.0, 0.0, name)


def _force_velocity_corners(
    fmax_e: float, dydx_c: float, dydx_near_c: float, dydx_iso: float, dydx_e: float,
    dydx_near_e: float, conc_curviness: float, ecc_curviness: float, name: str,
) -> tuple[np.ndarray, np.ndarray]:
    cc = scale_curviness(conc_curviness)
    ce = scale_curviness(ecc_curviness)
    xc, yc = -1.0, 0.0
    x_near_c = -0.9
    y_near_c = yc + 0.5 * dydx_near_c * (x_near_c - xc) + 0.5 * dydx_c * (x_near_c - xc)
    x_iso, y_iso = 0.0, 1.0
    xe, ye = 1.0, fmax_e
    x_near_e = 0.9
    y_near_e = ye + 0.5 * dydx_near_e * (x_near_e - xe) + 0.5 * dydx_e * (x_near_e - xe)
    return _join([
        quintic_bezier_corner_control_points(xc, yc, dydx_c, x_near_c, y_near_c, dydx_near_c, cc, name),
        quintic_bezier_corner_control_points(x_near_c, y_near_c, dydx_near_c, x_iso, y_iso, dydx_iso, cc, name),
        quintic_bezier_corner_control_points(x_iso, y_iso, dydx_iso, x_near_e, y_near_e, dydx_near_e, ce, name),
        quintic_bezier_corner_control_points(x_near_e, y_near_e, dydx_near_e, xe, ye, dydx_e, ce, name),
    ])


@functools.lru_cache(maxsize=256)  # pure and immutable: a study rebuilds the same curves
def fiber_force_velocity_curve(
    fmax_e: float, dydx_c: float, dydx_near_c: float, dydx_iso: float, dydx_e: float,
    dydx_near_e: float, conc_curviness: float, ecc_curviness: float, name: str = "ForceVelocityCurve",
) -> SmoothSegmentedFunction:
    """Force-velocity f_v(v), v in l0*vmax units (OpenSim ``createFiberForceVelocityCurve``).

    0 at v = -1, 1 at v = 0, ``fmax_e`` at v = 1; slopes ``dydx_c``/``dydx_e`` at +-vmax,
    ``dydx_near_c``/``dydx_near_e`` at v = -0.9/0.9 and ``dydx_iso`` at 0. 4 segments.
    """
    _require(fmax_e > 1.0, name, "max eccentric force multiplier must be > 1")
    _require(0.0 <= dydx_c < 1, name, "concentric slope at vmax must be in [0, 1)")
    _require(dydx_c < dydx_near_c <= 1, name, "concentric slope near vmax must be in (slope at vmax, 1]")
    _require(dydx_iso > 1, name, "isometric slope must be > 1")
    _require(0.0 <= dydx_e < fmax_e - 1, name, f"eccentric slope at vmax must be in [0, {fmax_e - 1:.6g})")
    _require(dydx_e <= dydx_near_e < fmax_e - 1, name,
             f"eccentric slope near vmax must be in [slope at vmax, {fmax_e - 1:.6g})")
    _require(0 <= conc_curviness <= 1 and 0 <= ecc_curviness <= 1, name, "curviness must be in [0, 1]")
    cx, cy = _force_velocity_corners(fmax_e, dydx_c, dydx_near_c, dydx_iso, dydx_e, dydx_near_e,
                                     conc_curviness, ecc_curviness, name)
    return SmoothSegmentedFunction(cx, cy, -1.0, 1.0, 0.0, fmax_e, dydx_c, dydx_e, name)


@functools.lru_cache(maxsize=256)  # pure and immutable: a study rebuilds the same curves
def fiber_force_velocity_inverse_curve(
    fmax_e: float, dydx_c: float, dydx_near_c: float, dydx_iso: float, dydx_e: float,
    dydx_near_e: float, conc_curviness: float, ecc_curviness: float,
    name: str = "ForceVelocityInverseCurve",
) -> SmoothSegmentedFunction:
    """v(f_v): the force-velocity curve with x and y swapped (OpenSim
    ``createFiberForceVelocityInverseCurve``); its end slopes must be > 0 to be invertible."""
    sig = EPS ** 0.875
    _require(fmax_e > 1.0, name, "max eccentric force multiplier must be > 1")
    _require(sig < dydx_c < 1, name, "concentric slope at vmax must be in (0, 1)")
    _require(dydx_c < dydx_near_c < 1, name, "concentric slope near vmax must be in (slope at vmax, 1)")
    _require(dydx_iso > 1, name, "isometric slope must be > 1")
    _require(sig < dydx_e < fmax_e - 1, name, f"eccentric slope at vmax must be in (0, {fmax_e - 1:.6g})")
    _require(dydx_e <= dydx_near_e < fmax_e - 1, name,
             f"eccentric slope near vmax must be in [slope at vmax, {fmax_e - 1:.6g})")
    _require(0 <= conc_curviness <= 1 and 0 <= ecc_curviness <= 1, name, "curviness must be in [0, 1]")
    cx, cy = _force_velocity_corners(fmax_e, dydx_c, dydx_near_c, dydx_iso, dydx_e, dydx_near_e,
                                     conc_curviness, ecc_curviness, name)
    return SmoothSegmentedFunction(cy, cx, 0.0, fmax_e, -1.0, 1.0, 1 / dydx_c, 1 / dydx_e, name)


@functools.lru_cache(maxsize=256)  # pure and immutable: a study rebuilds the same curves
def fiber_force_length_curve(
    e_zero: float, e_iso: float, k_low: float, k_iso: float, curviness: float,
    name: str = "FiberForceLengthCurve",
) -> SmoothSegmentedFunction:
    """Passive fiber force-length (OpenSim ``createFiberForceLengthCurve``), 2 segments.

    0 up to strain ``e_zero``, 1 at strain ``e_iso`` with slope ``k_iso``; ``k_low`` is the
    slope at the low-force end of the toe.
    """
    _require(e_iso > e_zero, name, "strain at one norm force must exceed strain at zero force")
    _require(k_iso > 1.0 / (e_iso - e_zero), name,
             f"stiffness at one norm force must be > 1/(e_iso - e_zero) = {1.0 / (e_iso - e_zero):.6g}")
    _require(0.0 < k_low < 1 / (e_iso - e_zero), name,
             f"stiffness at low force must be in (0, {1.0 / (e_iso - e_zero):.6g})")
    _require(0 <= curviness <= 1, name, "curviness must be in [0, 1]")
    c = scale_curviness(curviness)
    x_zero = 1 + e_zero
    y_zero = 0.0
    x_iso = 1 + e_iso
    y_iso = 1.0
    delta_x = min(0.1 * (1.0 / k_iso), 0.1 * (x_iso - x_zero))
    x_low = x_zero + delta_x
    x_foot = x_zero + 0.5 * (x_low - x_zero)
    y_foot = 0.0
    y_low = y_foot + k_low * (x_low - x_foot)
    cx, cy = _join([
        quintic_bezier_corner_control_points(x_zero, y_zero, 0, x_low, y_low, k_low, c, name),
        quintic_bezier_corner_control_points(x_low, y_low, k_low, x_iso, y_iso, k_iso, c, name),
    ])
    return SmoothSegmentedFunction(cx, cy, x_zero, x_iso, y_zero, y_iso, 0.0, k_iso, name)


@functools.lru_cache(maxsize=256)  # pure and immutable: a study rebuilds the same curves
def tendon_force_length_curve(
    e_iso: float, k_iso: float, f_toe: float, curviness: float, name: str = "TendonForceLengthCurve",
) -> SmoothSegmentedFunction:
    """Tendon force-length (OpenSim ``createTendonForceLengthCurve``), 2 segments.

    0 at slack length, toe up to force ``f_toe``, then linear with slope ``k_iso`` through
    force 1 at strain ``e_iso``.
    """
    _require(e_iso > 0, name, "strain at one norm force must be > 0")
    _require(0 < f_toe < 1, name, "norm force at toe end must be in (0, 1)")
    _require(k_iso > 1 / e_iso, name, f"stiffness at one norm force must be > 1/e_iso = {1 / e_iso:.6g}")
    _require(0 <= curviness <= 1, name, "curviness must be in [0, 1]")
    c = scale_curviness(curviness)
    x0 = 1.0
    y0 = 0.0
    dydx0 = 0.0
    x_iso = 1.0 + e_iso
    y_iso = 1.0
    y_toe = f_toe
    x_toe = (y_toe - 1) / k_iso + x_iso
    x_foot = 1.0 + (x_toe - 1.0) / 10.0
    y_foot = 0.0
    y_toe_mid = y_toe * 0.5
    x_toe_mid = (y_toe_mid - y_iso) / k_iso + x_iso
    dydx_toe_mid = (y_toe_mid - y_foot) / (x_toe_mid - x_foot)
    x_toe_ctrl = x_foot + 0.5 * (x_toe_mid - x_foot)
    y_toe_ctrl = y_foot + dydx_toe_mid * (x_toe_ctrl - x_foot)
    cx, cy = _join([
        quintic_bezier_corner_control_points(x0, y0, dydx0, x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, c, name),
        quintic_bezier_corner_control_points(x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, x_toe, y_toe, k_iso, c, name),
    ])
    return SmoothSegmentedFunction(cx, cy, x0, x_toe, y0, y_toe, dydx0, k_iso, name)
