"""OpenSim's Millard2012EquilibriumMuscle, property for property.

Millard M, Uchida T, Seth A, Delp SL (2013) Flexing computational muscle: modeling and
simulation of musculotendon dynamics. J Biomech Eng 135:021005; as implemented in OpenSim 4
(``OpenSim/Actuators/Millard2012EquilibriumMuscle.cpp``).

Model (normalised by F0, l0 and l0*vmax):

* curves are segmented quintic Bezier curves (``muscles.bezier``) built from the
  ActiveForceLengthCurve, ForceVelocityCurve, FiberForceLengthCurve and
  TendonForceLengthCurve parameters exactly as OpenSim's factory builds them, including
  the adjustments OpenSim makes when the muscle is finalised: with a damped fiber or a
  rigid tendon the active force-length minimum and the force-velocity end slopes are
  lowered to 0; with the undamped elastic ("classic Hill") model they are raised to 0.1
  and to half the near-vmax slopes. The inverse force-velocity curve (the undamped state
  derivative, and the damped solver's first guess) uses half the near-vmax slopes;
* damped fiber (``fiber_damping >= 0.001``, OpenSim's default 0.1): the fiber velocity
  solves ``F0 (a f_al f_v(v) + f_pe + beta v) cos(alpha) = F0 f_se`` (Millard eq. 8) by
  Newton's method from the inverse-curve guess (``calcDampedNormFiberVelocity``,
  tolerance 1e-10 F0; kept inside a bisection bracket, which the monotone residual allows);
* undamped elastic tendon: ``v = f_v^-1((f_se/cos(alpha) - f_pe)/(a f_al))`` (Millard eq. 6);
* rigid tendon (``ignore_tendon_compliance``): fiber kinematics from the MTU path, tendon
  force = fiber force along the tendon (damping saturated so the fiber never pushes);
* fixed-width pennation; fiber length floored at ``max(min active length * l0,
  pennation minimum)``, where a shortening fiber is held and produces no force
  (OpenSim's ``isFiberStateClamped``);
* reported passive fiber force = elastic + damping force (OpenSim ``getPassiveFiberForce``).

The fiber ODE is stiff (time constants below 1 ms), so ``fiber_step`` is backward Euler;
for the damped model it is solved as one scalar equation in the end-of-step fiber velocity
(the force balance at the end-of-step length), not as a velocity solve nested in a solve
for the length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from . import bezier
from muscles.jit import kernel
from .activation import clamp_activation
from .implicit import make_backward_euler_fiber_step
from .outputs import (
    N_OUT,
    O_ACTIVE_FIBER_FORCE,
    O_FAL,
    O_FIBER_LENGTH,
    O_FIBER_VELOCITY,
    O_FPE,
    O_FSE,
    O_FV,
    O_PASSIVE_FIBER_FORCE,
    O_PENNATION,
    O_TENDON_FORCE,
    O_TENDON_LENGTH,
)
from .bezier import (
    curve_derivative,
    curve_newton_step,
    curve_value,
    curve_value_and_derivative_near,
    packed_size,
)
from .pennation import fiber_length_from_tendon, pennation_angle, pennation_constants
from .properties import (
    N_COMMON,
    P_MAX_CONTRACTION_VELOCITY,
    P_MAX_ISOMETRIC_FORCE,
    P_OPTIMAL_FIBER_LENGTH,
    P_PENNATION_ANGLE_AT_OPTIMAL,
    P_TENDON_SLACK_LENGTH,
    MuscleProperties,
    _fail,
)

SIGNIFICANT_REAL = 2.220446049250313e-16 ** 0.875  # SimTK::SignificantReal
SQRT_EPS = 1.4901161193847656e-08  # SimTK::SqrtEps
MIN_NONZERO_DAMPING_COEFFICIENT = 0.001
# fiber_step's stopping rules. A Newton step moving the fiber by at most 1e-13 l0 ends the
# solve (the bar is 1e-12 l0 from the exact root). A u solve with |x(u) - x| <= 1e-9 is one
# Newton step from OpenSim's 100 eps: that step lands within K 1e-18 of x, K = |x''| / 2x'^2
# <= 216 on OpenSim's default curves. The velocity's Newton iteration is taken to converge
# as err_next <= K err^2 with K = |R''| / 2R' <= 1e3, and K estimated from the last two steps
# must agree: over 4e5 random states (steps up to 30 ms) the roots so accepted are within
# 5e-14 l0 of the safeguarded solver's (which stops at a step of 1e-13 l0).
_STEP_TOLERANCE = 1e-13
_U_NEAR_CONVERGED = 1e-9
_NEWTON_K = 1e3

# Packed Millard-specific slots (after the common ones).
M_FIBER_DAMPING = N_COMMON + 0  # beta in use: 0 for the undamped model
M_USE_DAMPING = N_COMMON + 1
M_RIGID_TENDON = N_COMMON + 2
M_MAX_PENNATION = N_COMMON + 3
M_HEIGHT = N_COMMON + 4
M_MAX_SIN = N_COMMON + 5
M_PENNATION_MIN_FIBER_LENGTH = N_COMMON + 6
M_PENNATION_MIN_FIBER_LENGTH_AT = N_COMMON + 7
M_MIN_FIBER_LENGTH = N_COMMON + 8
# Curves, packed by ``muscles.bezier`` (fixed segment counts: 5, 4, 4, 2, 2).
C_FAL = N_COMMON + 9
C_FV = C_FAL + packed_size(5)
C_FV_INVERSE = C_FV + packed_size(4)
C_FPE = C_FV_INVERSE + packed_size(4)
C_FSE = C_FPE + packed_size(2)
N_MILLARD = C_FSE + packed_size(2)


class MillardCurves(NamedTuple):
    """The curves a Millard2012EquilibriumMuscle uses, as OpenSim finalises them."""

    active_force_length: bezier.SmoothSegmentedFunction
    force_velocity: bezier.SmoothSegmentedFunction
    force_velocity_inverse: bezier.SmoothSegmentedFunction
    fiber_force_length: bezier.SmoothSegmentedFunction
    tendon_force_length: bezier.SmoothSegmentedFunction


@dataclass(frozen=True)
class Millard2012Properties(MuscleProperties):
    """Millard2012EquilibriumMuscle properties; defaults are OpenSim's.

    Curve parameters are OpenSim's curve properties flattened into the muscle. Those of
    FiberForceLengthCurve and TendonForceLengthCurve whose names collide carry a
    ``fiber_``/``tendon_`` prefix (``FiberForceLengthCurve.curviness`` is
    ``fiber_curviness``). Their optional parameters are ``None`` when unset, in which case
    OpenSim's fitted values are used (all of a curve's optional parameters are set, or none).

    Attributes (beyond ``MuscleProperties``):
        fiber_damping: beta, normalised damping; below 0.001 the undamped model is used.
        default_activation: initial activation of the state (OpenSim 0.05).
        maximum_pennation_angle: rad, bound of the pennation model (acos(0.1)).
        ignore_tendon_compliance: rigid tendon (no fiber-length state).
        min_norm_active_fiber_length .. minimum_value: ActiveForceLengthCurve.
        concentric_slope_at_vmax .. eccentric_curviness: ForceVelocityCurve.
        fiber_strain_at_zero_force .. fiber_curviness: FiberForceLengthCurve.
        tendon_strain_at_one_norm_force .. tendon_curviness: TendonForceLengthCurve.
    """

    fiber_damping: float = 0.1
    default_activation: float = 0.05
    maximum_pennation_angle: float = math.acos(0.1)
    ignore_tendon_compliance: bool = False
    # ActiveForceLengthCurve (0.47 - 0.0259: OpenSim widens the curve for its corner)
    min_norm_active_fiber_length: float = 0.47 - 0.0259
    transition_norm_fiber_length: float = 0.73
    max_norm_active_fiber_length: float = 1.8123
    shallow_ascending_slope: float = 0.8616
    minimum_value: float = 0.1
    # ForceVelocityCurve
    concentric_slope_at_vmax: float = 0.0
    concentric_slope_near_vmax: float = 0.25
    isometric_slope: float = 5.0
    eccentric_slope_at_vmax: float = 0.0
    eccentric_slope_near_vmax: float = 0.15
    max_eccentric_velocity_force_multiplier: float = 1.4
    concentric_curviness: float = 0.6
    eccentric_curviness: float = 0.9
    # FiberForceLengthCurve
    fiber_strain_at_zero_force: float = 0.0
    fiber_strain_at_one_norm_force: float = 0.7
    fiber_stiffness_at_low_force: float | None = None
    fiber_stiffness_at_one_norm_force: float | None = None
    fiber_curviness: float | None = None
    # TendonForceLengthCurve
    tendon_strain_at_one_norm_force: float = 0.049
    tendon_stiffness_at_one_norm_force: float | None = None
    tendon_norm_force_at_toe_end: float | None = None
    tendon_curviness: float | None = None

    _FIBER_OPTIONAL: ClassVar[tuple[str, ...]] = (
        "fiber_stiffness_at_low_force", "fiber_stiffness_at_one_norm_force", "fiber_curviness",
    )
    _TENDON_OPTIONAL: ClassVar[tuple[str, ...]] = (
        "tendon_stiffness_at_one_norm_force", "tendon_norm_force_at_toe_end", "tendon_curviness",
    )

    # ------------------------------------------------------------------ OpenSim's choices
    @property
    def use_fiber_damping(self) -> bool:
        """True for the damped model (OpenSim: damping >= 0.001)."""
        return self.fiber_damping >= MIN_NONZERO_DAMPING_COEFFICIENT

    @property
    def fiber_damping_in_use(self) -> float:
        """beta as OpenSim uses it: set to 0 for the undamped model."""
        return self.fiber_damping if self.use_fiber_damping else 0.0

    @property
    def classic_hill(self) -> bool:
        """Undamped fiber with an elastic tendon (Millard eq. 6: singular at a = 0)."""
        return not self.ignore_tendon_compliance and not self.use_fiber_damping

    def _fal_minimum_in_use(self) -> float:
        if self.classic_hill:
            return max(self.minimum_value, 0.1)
        return 0.0 if self.minimum_value > 0.0 else self.minimum_value

    def _fv_end_slopes_in_use(self) -> tuple[float, float]:
        con, ecc = self.concentric_slope_at_vmax, self.eccentric_slope_at_vmax
        if self.classic_hill:
            return max(con, 0.5 * self.concentric_slope_near_vmax), max(ecc, 0.5 * self.eccentric_slope_near_vmax)
        return (0.0 if con > 0.0 else con), (0.0 if ecc > 0.0 else ecc)

    def _fiber_optional_in_use(self) -> tuple[float, float, float]:
        """(stiffness at low force, stiffness at one norm force, curviness)."""
        if self.fiber_curviness is None:
            e0, e1 = self.fiber_strain_at_zero_force, self.fiber_strain_at_one_norm_force
            return 0.2, 2.0 / (e1 - e0), 0.75
        given = (self.fiber_stiffness_at_low_force, self.fiber_stiffness_at_one_norm_force, self.fiber_curviness)
        return tuple(float(v) for v in given)  # type: ignore[return-value,arg-type]

    def _tendon_optional_in_use(self) -> tuple[float, float, float]:
        """(stiffness at one norm force, norm force at toe end, curviness)."""
        if self.tendon_curviness is None:
            return 1.375 / self.tendon_strain_at_one_norm_force, 2.0 / 3.0, 0.5
        given = (self.tendon_stiffness_at_one_norm_force, self.tendon_norm_force_at_toe_end, self.tendon_curviness)
        return tuple(float(v) for v in given)  # type: ignore[return-value,arg-type]

    def curves(self) -> MillardCurves:
        """The five curves, built as OpenSim's ``extendFinalizeFromProperties`` does."""
        con_at, ecc_at = self._fv_end_slopes_in_use()
        fv_shape = (self.concentric_slope_near_vmax, self.isometric_slope)
        k_low, k_fiber, c_fiber = self._fiber_optional_in_use()
        k_tendon, f_toe, c_tendon = self._tendon_optional_in_use()
        n = self.name
        return MillardCurves(
            bezier.fiber_active_force_length_curve(
                self.min_norm_active_fiber_length, self.transition_norm_fiber_length, 1.0,
                self.max_norm_active_fiber_length, self._fal_minimum_in_use(),
                self.shallow_ascending_slope, 1.0, f"{n}_ActiveForceLengthCurve",
            ),
            bezier.fiber_force_velocity_curve(
                self.max_eccentric_velocity_force_multiplier, con_at, *fv_shape, ecc_at,
                self.eccentric_slope_near_vmax, self.concentric_curviness, self.eccentric_curviness,
                f"{n}_ForceVelocityCurve",
            ),
            bezier.fiber_force_velocity_inverse_curve(
                self.max_eccentric_velocity_force_multiplier, 0.5 * self.concentric_slope_near_vmax,
                *fv_shape, 0.5 * self.eccentric_slope_near_vmax, self.eccentric_slope_near_vmax,
                self.concentric_curviness, self.eccentric_curviness, f"{n}_ForceVelocityInverseCurve",
            ),
            bezier.fiber_force_length_curve(
                self.fiber_strain_at_zero_force, self.fiber_strain_at_one_norm_force, k_low, k_fiber,
                c_fiber, f"{n}_FiberForceLengthCurve",
            ),
            bezier.tendon_force_length_curve(
                self.tendon_strain_at_one_norm_force, k_tendon, f_toe, c_tendon, f"{n}_TendonForceLengthCurve",
            ),
        )

    def minimum_fiber_length(self) -> float:
        """Fiber-length floor (m): the larger of the active-curve and pennation minima."""
        _, _, pennation_min, _ = pennation_constants(
            self.optimal_fiber_length, self.pennation_angle_at_optimal, self.maximum_pennation_angle
        )
        active_min = self.min_norm_active_fiber_length * self.optimal_fiber_length
        return max(SIGNIFICANT_REAL, max(active_min, pennation_min))

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Raise ``ValueError`` naming the muscle and property (OpenSim's and its factory's checks)."""
        super().validate()
        fail = self._bad
        if not isinstance(self.ignore_tendon_compliance, bool):
            raise fail("ignore_tendon_compliance", "expected True or False")
        for group in (self._FIBER_OPTIONAL, self._TENDON_OPTIONAL):
            unset = [getattr(self, prop) is None for prop in group]
            if any(unset) and not all(unset):
                raise fail(group[unset.index(False)], f"set all of {', '.join(group)} or none of them")
            for prop in group:
                value = getattr(self, prop)
                if value is not None and (
                    not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value)
                ):
                    raise fail(prop, "expected a finite real number or None")
        if self.fiber_damping < 0.0:
            raise fail("fiber_damping", "must be >= 0 (below 0.001 the undamped model is used)")
        if not 0.0 <= self.default_activation <= 1.0:
            raise fail("default_activation", "must be in [0, 1]")
        if not 0.0 <= self.maximum_pennation_angle <= math.pi / 2:
            raise fail("maximum_pennation_angle", "must be in [0, pi/2] rad")
        if self.classic_hill and self.minimum_activation < 0.01:
            raise fail("minimum_activation", "must be >= 0.01 for the undamped model with an elastic tendon")
        self._validate_curves()
        try:
            self.curves()
        except ValueError as err:
            raise ValueError(f"muscle {self.name!r}: {err}") from None

    def _bad(self, prop: str, allowed: str) -> ValueError:
        return _fail(self.name, prop, getattr(self, prop), allowed)

    def _validate_curves(self) -> None:
        fail = self._bad
        root_eps = SQRT_EPS
        x0, x1, x3 = (self.min_norm_active_fiber_length, self.transition_norm_fiber_length,
                      self.max_norm_active_fiber_length)
        checks = [
            (x0 >= 0.0, "min_norm_active_fiber_length", "must be >= 0"),
            (x1 > x0 + root_eps, "transition_norm_fiber_length", "must exceed min_norm_active_fiber_length"),
            (1.0 > x1 + root_eps, "transition_norm_fiber_length", "must be < 1 (optimal length)"),
            (x3 > 1.0 + root_eps, "max_norm_active_fiber_length", "must be > 1 (optimal length)"),
            (0.0 <= self.minimum_value < 1.0, "minimum_value", "must be in [0, 1)"),
        ]
        for ok, prop, allowed in checks:
            if not ok:
                raise fail(prop, allowed)
        upper = (1.0 - self._fal_minimum_in_use()) / (1.0 - x1)
        if not 0.0 <= self.shallow_ascending_slope < upper:
            raise fail("shallow_ascending_slope", f"must be in [0, {upper:.6g})")
        fmax = self.max_eccentric_velocity_force_multiplier
        con_at, ecc_at = self._fv_end_slopes_in_use()
        checks = [
            (fmax > 1.0, "max_eccentric_velocity_force_multiplier", "must be > 1"),
            (SQRT_EPS <= self.concentric_slope_near_vmax < 1.0, "concentric_slope_near_vmax",
             "must be in [1.49e-8, 1)"),
            (0.0 <= con_at < self.concentric_slope_near_vmax, "concentric_slope_at_vmax",
             "must be in [0, concentric_slope_near_vmax)"),
            (self.isometric_slope > 1.0, "isometric_slope", "must be > 1"),
            (SQRT_EPS <= self.eccentric_slope_near_vmax < fmax - 1.0, "eccentric_slope_near_vmax",
             "must be in [1.49e-8, max_eccentric_velocity_force_multiplier - 1)"),
            (0.0 <= ecc_at <= self.eccentric_slope_near_vmax, "eccentric_slope_at_vmax",
             "must be in [0, eccentric_slope_near_vmax]"),
            (0.0 <= self.concentric_curviness <= 1.0, "concentric_curviness", "must be in [0, 1]"),
            (0.0 <= self.eccentric_curviness <= 1.0, "eccentric_curviness", "must be in [0, 1]"),
        ]
        for ok, prop, allowed in checks:
            if not ok:
                raise fail(prop, allowed)
        e0, e1 = self.fiber_strain_at_zero_force, self.fiber_strain_at_one_norm_force
        if not e1 > e0:
            raise fail("fiber_strain_at_one_norm_force", "must exceed fiber_strain_at_zero_force")
        k_low, k_fiber, c_fiber = self._fiber_optional_in_use()
        checks = [
            (k_fiber > 1.0 / (e1 - e0), "fiber_stiffness_at_one_norm_force",
             f"must be > 1/(strain range) = {1.0 / (e1 - e0):.6g}"),
            (0.0 < k_low < 1.0 / (e1 - e0), "fiber_stiffness_at_low_force",
             f"must be in (0, {1.0 / (e1 - e0):.6g})"),
            (0.0 <= c_fiber <= 1.0, "fiber_curviness", "must be in [0, 1]"),
        ]
        et = self.tendon_strain_at_one_norm_force
        if not et > 0.0:
            raise fail("tendon_strain_at_one_norm_force", "must be > 0")
        k_tendon, f_toe, c_tendon = self._tendon_optional_in_use()
        checks += [
            (k_tendon > 1.0 / et, "tendon_stiffness_at_one_norm_force", f"must be > 1/strain = {1.0 / et:.6g}"),
            (0.0 < f_toe < 1.0, "tendon_norm_force_at_toe_end", "must be in (0, 1)"),
            (0.0 <= c_tendon <= 1.0, "tendon_curviness", "must be in [0, 1]"),
        ]
        for ok, prop, allowed in checks:
            if not ok:
                raise fail(prop, allowed)


# --------------------------------------------------------------------------- kinematics
@kernel
def _pennation(p: np.ndarray, lce: float) -> float:
    return pennation_angle(
        lce, p[P_PENNATION_ANGLE_AT_OPTIMAL], p[M_HEIGHT], p[M_MAX_SIN], p[M_MAX_PENNATION],
        p[M_PENNATION_MIN_FIBER_LENGTH],
    )


@kernel
def _geometric_fiber_length(p: np.ndarray, lmt: float, tendon_length: float) -> float:
    """Fiber length for a given tendon length, clamped (OpenSim ``calcFiberLength``)."""
    lce = fiber_length_from_tendon(
        lmt, tendon_length, p[M_HEIGHT], p[M_PENNATION_MIN_FIBER_LENGTH], p[M_PENNATION_MIN_FIBER_LENGTH_AT]
    )
    return max(lce, p[M_MIN_FIBER_LENGTH])


@kernel
def _lengths(p: np.ndarray, lf: float, lmt: float) -> tuple[float, float, float, float, float]:
    """(lce, alpha, cos alpha, sin alpha, tendon length) (OpenSim ``calcMuscleLengthInfo``)."""
    if p[M_RIGID_TENDON] != 0.0:
        lce = _geometric_fiber_length(p, lmt, p[P_TENDON_SLACK_LENGTH])
    else:
        lce = max(lf, p[M_MIN_FIBER_LENGTH])
    phi = _pennation(p, lce)
    cosphi = math.cos(phi)
    return lce, phi, cosphi, math.sin(phi), lmt - lce * cosphi


@kernel
def _dpennation_dlce(p: np.ndarray, lce: float) -> float:
    """d alpha / d l_f (OpenSim ``calc_DPennationAngle_DfiberLength``)."""
    h = p[M_HEIGHT]
    if h <= 0.0 or lce <= h:
        return 0.0
    h_over_l = h / lce
    return (-h_over_l / lce) / math.sqrt(1.0 - h_over_l * h_over_l)


# --------------------------------------------------------------------------- velocity
@kernel
def _ieee_divide(num: float, den: float) -> float:
    """num / den with C's IEEE result (+-inf, NaN) where numba and Python raise."""
    if den != 0.0:
        return num / den
    if num == 0.0 or num != num:
        return math.nan
    return math.copysign(math.inf, num) * math.copysign(1.0, den)


@kernel
def _fiber_force(fiso: float, a: float, fal: float, fv: float, fpe: float, dlce_n: float, beta: float) -> float:
    """Active + elastic + damping fiber force (N), OpenSim ``calcFiberForce``."""
    return fiso * (a * fal * fv) + (fiso * fpe + fiso * beta * dlce_n)


@kernel
def damped_norm_fiber_velocity(
    p: np.ndarray, a: float, fal: float, fpe: float, fse: float, cosphi: float
) -> tuple[float, float, bool]:
    """(v, f_v(v), converged): v solves the damped balance (Millard eq. 8), l0*vmax units.

    OpenSim ``calcDampedNormFiberVelocity``: Newton from the inverse-curve guess clamped to
    [-1, 1], tolerance 1e-10 F0. The residual increases with v (f_v' >= 0, beta > 0), so a
    bisection bracket catches any Newton step that overshoots; OpenSim stops after 20
    iterations and throws, here up to 100 are allowed.
    """
    fiso = p[P_MAX_ISOMETRIC_FORCE]
    beta = p[M_FIBER_DAMPING]
    tol = max(1.0e-10 * fiso, SIGNIFICANT_REAL * 100)
    fv_guess = (fse / max(cosphi, 0.01) - fpe) / (max(a, 0.01) * max(fal, 0.01))
    v = min(max(curve_value(p, C_FV_INVERSE, fv_guess), -1.0), 1.0)
    lo = -math.inf
    hi = math.inf
    seg, v_near, u_near, dxdu_near = -1, 0.0, 0.0, 0.0  # warm start of the next u solve
    for _ in range(100):
        fv, dfv, seg, u_near, dxdu_near = curve_value_and_derivative_near(p, C_FV, v, seg, v_near, u_near, dxdu_near)
        v_near = v
        err = _fiber_force(fiso, a, fal, fv, fpe, v, beta) * cosphi - fse * fiso
        if abs(err) <= tol:
            return v, fv, True
        if err > 0.0:
            hi = v
        else:
            lo = v
        vn = v - err / (fiso * (a * fal * dfv + beta) * cosphi)
        if not lo < vn < hi:
            vn = 0.5 * (lo + hi)
        v = vn
    return math.nan, math.nan, False


@kernel
def _velocity(
    p: np.ndarray, ac: float, lce: float, cosphi: float, tl: float, fal: float, fpe: float, fse: float,
    vmt: float,
) -> tuple[float, float, float, bool]:
    """(dl_f/dt m/s, normalised velocity, f_v, clamped) (OpenSim ``calcFiberVelocityInfo``)."""
    lopt = p[P_OPTIMAL_FIBER_LENGTH]
    vmax = p[P_MAX_CONTRACTION_VELOCITY]
    if p[M_RIGID_TENDON] != 0.0:
        if tl < p[P_TENDON_SLACK_LENGTH] - SIGNIFICANT_REAL:
            dlce, dlce_n, fv = 0.0, 0.0, 1.0  # buckling tendon
        else:
            dlce = vmt * cosphi
            dlce_n = dlce / (lopt * vmax)
            fv = curve_value(p, C_FV, dlce_n)
    elif p[M_USE_DAMPING] == 0.0:
        if cosphi <= SIGNIFICANT_REAL or ac <= SIGNIFICANT_REAL or fal <= SIGNIFICANT_REAL:
            return math.nan, math.nan, math.nan, False  # OpenSim: singular, throws
        fv = (fse / cosphi - fpe) / (ac * fal)
        dlce_n = curve_value(p, C_FV_INVERSE, fv)
        dlce = dlce_n * vmax * lopt
    else:
        dlce_n, fv, _ = damped_norm_fiber_velocity(p, ac, fal, fpe, fse, cosphi)
        dlce = dlce_n * lopt * vmax
    lmin = p[M_MIN_FIBER_LENGTH]
    if (lce <= lmin and dlce <= 0.0) or lce < lmin:
        return 0.0, 0.0, 1.0, True
    return dlce, dlce_n, fv, False


@kernel
def fiber_velocity(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float) -> float:
    """dl_f/dt (m/s) of the fiber-length state (for a rigid tendon: from the MTU speed)."""
    lce, _, cosphi, _, tl = _lengths(p, lf, lmt)
    lce_n = lce / p[P_OPTIMAL_FIBER_LENGTH]
    fal = curve_value(p, C_FAL, lce_n)
    fpe = curve_value(p, C_FPE, lce_n)
    fse = curve_value(p, C_FSE, tl / p[P_TENDON_SLACK_LENGTH]) if p[M_RIGID_TENDON] == 0.0 else math.nan
    return _velocity(p, clamp_activation(p, a), lce, cosphi, tl, fal, fpe, fse, vmt)[0]


# --------------------------------------------------------------------------- forces
@kernel
def evaluate(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, out: np.ndarray) -> None:
    """Fill ``out`` (``muscles.base.O_*`` slots) as OpenSim's ``calcMuscleDynamicsInfo``."""
    fiso = p[P_MAX_ISOMETRIC_FORCE]
    rigid = p[M_RIGID_TENDON] != 0.0
    lce, phi, cosphi, _, tl = _lengths(p, lf, lmt)
    lce_n = lce / p[P_OPTIMAL_FIBER_LENGTH]
    fal = curve_value(p, C_FAL, lce_n)
    fpe = curve_value(p, C_FPE, lce_n)
    fse = math.nan if rigid else curve_value(p, C_FSE, tl / p[P_TENDON_SLACK_LENGTH])
    ac = clamp_activation(p, a)
    dlce, dlce_n, fv, clamped = _velocity(p, ac, lce, cosphi, tl, fal, fpe, fse, vmt)
    active = 0.0
    passive = 0.0
    fm_along = 0.0
    if not clamped:
        active = fiso * (ac * fal * fv)
        elastic = fiso * fpe
        damping = fiso * p[M_FIBER_DAMPING] * dlce_n
        fm = active + (elastic + damping)
        if rigid and fm < 0.0:
            fm = 0.0
            damping = -active - elastic  # the fiber cannot push
        passive = elastic + damping
        fm_along = fm * cosphi
    if rigid:
        fse = fm_along / fiso
    out[O_TENDON_FORCE] = fse * fiso
    out[O_FIBER_LENGTH] = lce
    out[O_FIBER_VELOCITY] = dlce
    out[O_PENNATION] = phi
    out[O_TENDON_LENGTH] = tl
    out[O_ACTIVE_FIBER_FORCE] = active
    out[O_PASSIVE_FIBER_FORCE] = passive
    out[O_FAL] = fal
    out[O_FV] = fv
    out[O_FPE] = fpe
    out[O_FSE] = fse


@kernel
def tendon_force(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float) -> float:
    """Tendon force (N); for an elastic tendon it depends on lengths only."""
    if p[M_RIGID_TENDON] != 0.0:
        out = np.empty(N_OUT)
        evaluate(p, a, lf, lmt, vmt, out)
        return out[O_TENDON_FORCE]
    _, _, _, _, tl = _lengths(p, lf, lmt)
    return curve_value(p, C_FSE, tl / p[P_TENDON_SLACK_LENGTH]) * p[P_MAX_ISOMETRIC_FORCE]


# --------------------------------------------------------------------------- stepping
@kernel
def fiber_step(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, h: float) -> float:
    """Backward-Euler step of the fiber length: the root of ``x = lf + h v(a, x, lmt, vmt)``.

    ``a``, ``lmt`` and ``vmt`` are end-of-step values. The damped model solves the step as
    one scalar equation in the end-of-step velocity (``_damped_fiber_step``); the undamped
    one by safeguarded secant steps on the fiber length (``_undamped_fiber_step``). With a
    rigid tendon there is no fiber state: the fiber length follows the MTU.
    """
    if p[M_RIGID_TENDON] != 0.0:
        return _lengths(p, lf, lmt)[0]
    if p[M_USE_DAMPING] != 0.0:
        return _damped_fiber_step(p, a, lf, lmt, h)
    return _undamped_fiber_step(p, a, lf, lmt, vmt, h)


@kernel
def _pennation_terms(p: np.ndarray, x: float) -> tuple[float, float, float, bool]:
    """(sin alpha, cos alpha, -d alpha/dx, alpha varies with x) at fiber length x (m).

    Fixed-width pennation: ``sin alpha = h / x``, so ``-d alpha/dx = tan(alpha) / x``, the
    same angle as ``_pennation`` (by sqrt rather than asin/cos). At the maximum angle (x at
    the pennation floor) alpha no longer varies with x.
    """
    if p[P_PENNATION_ANGLE_AT_OPTIMAL] <= 2.220446049250313e-16:
        return 0.0, 1.0, 0.0, True
    height = p[M_HEIGHT]
    if x > p[M_PENNATION_MIN_FIBER_LENGTH] and height / x < p[M_MAX_SIN]:
        sinphi = height / x
        cosphi = math.sqrt(1.0 - sinphi * sinphi)
        return sinphi, cosphi, sinphi / (cosphi * x), True
    return p[M_MAX_SIN], math.cos(p[M_MAX_PENNATION]), 0.0, False


@kernel
def _damped_fiber_step(p: np.ndarray, a: float, lf: float, lmt: float, h: float) -> float:
    """Backward Euler of the damped model as one root in the normalised velocity v.

    With ``x = lf + h l0 vmax v`` the end-of-step fiber length (``lf`` floored), v solves
    the damped force balance (Millard eq. 8, normalised by F0) at x::

        R(v) = (a f_al(x / l0) f_v(v) + f_pe(x / l0) + beta v) cos(alpha(x)) - f_se(l_T(x) / lTs) = 0,

    with ``l_T(x) = lmt - x cos(alpha(x))``: the root of the nested formulation (the
    velocity solve inside a solve for x), without the nesting. Newton's method from v = 0
    (so the first iterate is the linearly implicit Euler step), with the curves' analytic
    slopes::

        dR/dv = (a f_al f_v' + beta) cos(alpha)
                + h l0 vmax [(a f_al' f_v + f_pe') cos(alpha) / l0 + F tan(alpha) sin(alpha) / x
                             + f_se' / (lTs cos(alpha))],

    F the bracket of R. Each curve's u solve takes one Newton step per iteration (from the
    tangent prediction of the last), so u and v converge together, quadratically. Anything
    unusual (the floor reached, dR/dv <= 0, no convergence in 16 iterations) hands over to
    ``_damped_fiber_step_safeguarded``, which also handles the fiber floor.
    """
    lopt = p[P_OPTIMAL_FIBER_LENGTH]
    lts = p[P_TENDON_SLACK_LENGTH]
    beta = p[M_FIBER_DAMPING]
    lmin = p[M_MIN_FIBER_LENGTH]
    ac = clamp_activation(p, a)
    x0 = max(lf, lmin)
    dxdv = h * lopt * p[P_MAX_CONTRACTION_VELOCITY]  # m of fiber length per unit of v
    v_floor = (lmin - x0) / dxdv  # <= 0: the velocity that lands on the floor
    tol_v = _STEP_TOLERANCE * lopt / dxdv
    # Each curve's u iterate: segment, u, and the x and du/dx of the step that gave it.
    s_al, u_al, t_al, k_al = -1, 0.0, 0.0, 0.0
    s_pe, u_pe, t_pe, k_pe = -1, 0.0, 0.0, 0.0
    s_se, u_se, t_se, k_se = -1, 0.0, 0.0, 0.0
    s_v, u_v, t_v, k_v = -1, 0.0, 0.0, 0.0
    v = 0.0
    previous = math.inf  # size of the previous Newton step
    for _ in range(16 if v_floor < 0.0 else 0):
        x = x0 + dxdv * v
        sinphi, cosphi, tan_over_x, varies = _pennation_terms(p, x)
        if not varies:
            break
        xn = x / lopt
        tn = (lmt - x * cosphi) / lts
        fal, dfal, e_al, s_al, u_al, k_al = curve_newton_step(p, C_FAL, xn, s_al, u_al + (xn - t_al) * k_al)
        fpe, dfpe, e_pe, s_pe, u_pe, k_pe = curve_newton_step(p, C_FPE, xn, s_pe, u_pe + (xn - t_pe) * k_pe)
        fse, dfse, e_se, s_se, u_se, k_se = curve_newton_step(p, C_FSE, tn, s_se, u_se + (tn - t_se) * k_se)
        fv, dfv, e_v, s_v, u_v, k_v = curve_newton_step(p, C_FV, v, s_v, u_v + (v - t_v) * k_v)
        t_al, t_pe, t_se, t_v = xn, xn, tn, v
        fm = ac * fal * fv + fpe + beta * v
        r = fm * cosphi - fse
        dfdx = ((ac * dfal * fv + dfpe) / lopt) * cosphi + fm * sinphi * tan_over_x + dfse / (cosphi * lts)
        dr = (ac * fal * dfv + beta) * cosphi + dfdx * dxdv
        if not dr > 0.0:
            break
        step = -r / dr
        # Accept v + step when every u solve is within one Newton step of OpenSim's
        # tolerance (the values above include that step to first order) and v + step is
        # within tol_v of the root: the step is that small, or the next one, K step^2,
        # would be, both for K = |R''| / 2R' up to _NEWTON_K and for K estimated from the
        # last two steps (K ~ |step| / |previous step|^2).
        size = abs(step)
        if max(max(abs(e_al), abs(e_pe)), max(abs(e_se), abs(e_v))) <= _U_NEAR_CONVERGED and (
            size <= tol_v
            or (_NEWTON_K * size * size <= tol_v and size * size * size <= tol_v * previous * previous)
        ):
            return x0 + dxdv * (v + step)
        previous = size
        v += step
        if not v > v_floor:
            break
    return _damped_fiber_step_safeguarded(p, a, lf, lmt, h)


@kernel
def _damped_fiber_step_safeguarded(p: np.ndarray, a: float, lf: float, lmt: float, h: float) -> float:
    """``_damped_fiber_step``'s root by Newton's method safeguarded by bisection.

    R increases with v (f_v' >= 0, beta > 0, stiff tendon), so the sign of R builds a
    bracket that catches every step that overshoots; the curves are evaluated to OpenSim's
    u tolerance at every iterate (each u solve starting from the previous iterate's). x
    cannot go below the fiber floor: when R >= 0 there, the fiber is held at the floor
    (OpenSim's clamped state). Stops when a Newton step moves x by at most 1e-13 l0.
    """
    lopt = p[P_OPTIMAL_FIBER_LENGTH]
    lts = p[P_TENDON_SLACK_LENGTH]
    beta = p[M_FIBER_DAMPING]
    lmin = p[M_MIN_FIBER_LENGTH]
    ac = clamp_activation(p, a)
    lf = max(lf, lmin)
    dxdv = h * lopt * p[P_MAX_CONTRACTION_VELOCITY]
    v_floor = (lmin - lf) / dxdv
    tol_v = _STEP_TOLERANCE * lopt / dxdv
    lo = v_floor  # R(lo) < 0, or lo is the floor not yet evaluated
    hi = math.inf  # R(hi) > 0
    floor_checked = False
    # Warm starts of the four curves' u solves (segment, x, u, dx/du).
    s_al, x_al, u_al, d_al = -1, 0.0, 0.0, 0.0
    s_pe, x_pe, u_pe, d_pe = -1, 0.0, 0.0, 0.0
    s_se, x_se, u_se, d_se = -1, 0.0, 0.0, 0.0
    s_v, x_v, u_v, d_v = -1, 0.0, 0.0, 0.0
    v = 0.0
    for _ in range(100):
        at_floor = v <= v_floor
        if at_floor:
            v = v_floor
        x = lmin if at_floor else lf + dxdv * v
        sinphi, cosphi, tan_over_x, _ = _pennation_terms(p, x)
        xn = x / lopt
        tn = (lmt - x * cosphi) / lts
        fal, dfal, s_al, u_al, d_al = curve_value_and_derivative_near(p, C_FAL, xn, s_al, x_al, u_al, d_al)
        fpe, dfpe, s_pe, u_pe, d_pe = curve_value_and_derivative_near(p, C_FPE, xn, s_pe, x_pe, u_pe, d_pe)
        fse, dfse, s_se, u_se, d_se = curve_value_and_derivative_near(p, C_FSE, tn, s_se, x_se, u_se, d_se)
        fv, dfv, s_v, u_v, d_v = curve_value_and_derivative_near(p, C_FV, v, s_v, x_v, u_v, d_v)
        x_al, x_pe, x_se, x_v = xn, xn, tn, v
        fm = ac * fal * fv + fpe + beta * v
        r = fm * cosphi - fse
        if at_floor:
            if r >= 0.0:
                return lmin  # the root lies at or below the floor: the fiber is held there
            floor_checked = True
        elif r > 0.0:
            hi = v
        elif r < 0.0:
            lo = v
        else:
            return x
        dfdx = ((ac * dfal * fv + dfpe) / lopt) * cosphi + fm * sinphi * tan_over_x + dfse / (cosphi * lts)
        dr = (ac * fal * dfv + beta) * cosphi + dfdx * dxdv
        step = -r / dr if dr > 0.0 else math.nan
        if abs(step) <= tol_v:
            return max(lf + dxdv * (v + step), lmin)
        vn = v + step
        if not lo < vn < hi:
            if hi == math.inf:  # R < 0 so far: the root lies above
                vn = v + max(1.0, 2.0 * abs(v))
            elif vn <= lo and lo == v_floor and not floor_checked:
                vn = v_floor
            else:
                vn = 0.5 * (lo + hi)
            if hi - lo <= tol_v:
                return max(lf + dxdv * vn, lmin)
        v = vn
    return max(lf + dxdv * v, lmin)


_backward_euler = make_backward_euler_fiber_step(fiber_velocity)


@kernel
def _undamped_fiber_step(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, h: float) -> float:
    """Backward Euler of the undamped model: the root of ``g(x) = x - lf - h v(a, x, lmt, vmt)``.

    As ``thelen2003.fiber_step``: the first iterate is the linearly implicit Euler step,
    then secant steps safeguarded by the bracket the sign of ``g`` builds up (``g``
    increases with x wherever the fiber-tendon unit is stable), bisecting when a step
    leaves it.
    """
    lmin = p[M_MIN_FIBER_LENGTH]
    return _backward_euler(p, a, max(lf, lmin), lmin, lmt, vmt, h)


# --------------------------------------------------------------------------- equilibrium
@kernel
def _eq_position(p: np.ndarray, lce: float, lmt: float) -> tuple[float, float, float, float, float, float, float]:
    """positionFunc + multipliersFunc: (cos, sin, tendon length N, lceN, fal, fpe, fse)."""
    phi = _pennation(p, lce)
    cosphi = math.cos(phi)
    tl_n = (lmt - lce * cosphi) / p[P_TENDON_SLACK_LENGTH]
    lce_n = lce / p[P_OPTIMAL_FIBER_LENGTH]
    return (cosphi, math.sin(phi), tl_n, lce_n, curve_value(p, C_FAL, lce_n), curve_value(p, C_FPE, lce_n),
            curve_value(p, C_FSE, tl_n))


@kernel
def _eq_partials(
    p: np.ndarray, ma: float, fv: float, fm: float, lce: float, lce_n: float, tl_n: float, sinphi: float,
    cosphi: float,
) -> tuple[float, float, float, float]:
    """partialsFunc: (dFmAT/dlce, dFmAT/dlceAT, dFt/dtl, dFt/dlce)."""
    fiso = p[P_MAX_ISOMETRIC_FORCE]
    ofl = p[P_OPTIMAL_FIBER_LENGTH]
    tsl = p[P_TENDON_SLACK_LENGTH]
    dfm_dlce = fiso * (ma * (curve_derivative(p, C_FAL, lce_n, 1) / ofl) * fv
                       + curve_derivative(p, C_FPE, lce_n, 1) / ofl)
    dphi = _dpennation_dlce(p, lce)
    dfmat_dlce = dfm_dlce * cosphi + fm * (-sinphi * dphi)
    dfmat_dlceat = dfmat_dlce * (1.0 / (cosphi - lce * sinphi * dphi))
    dft_dtl = curve_derivative(p, C_FSE, tl_n, 1) * fiso / tsl
    dft_dlce = dft_dtl * (lce * sinphi * dphi - cosphi)
    return dfmat_dlce, dfmat_dlceat, dft_dtl, dft_dlce


@kernel
def _eq_velocity(
    p: np.ndarray, dfmat_dlceat: float, dft_dtl: float, tl_n: float, cosphi: float, vmt: float
) -> tuple[float, float]:
    """velocityFunc: share the MTU speed between fiber and tendon by stiffness; (dlceN, f_v)."""
    if abs(dfmat_dlceat + dft_dtl) > SIGNIFICANT_REAL and tl_n > 1.0:
        dtl = dfmat_dlceat / (dfmat_dlceat + dft_dtl) * vmt
    else:
        dtl = vmt
    dlce_n = (vmt - dtl) * cosphi / (p[P_MAX_CONTRACTION_VELOCITY] * p[P_OPTIMAL_FIBER_LENGTH])
    return dlce_n, curve_value(p, C_FV, dlce_n)


@kernel
def equilibrium(p: np.ndarray, a: float, lmt: float, vmt: float) -> float:
    """Fiber length in equilibrium (OpenSim ``estimateMuscleFiberState``).

    Newton on ``F_m cos(alpha) - F_t`` over the fiber length with step halving, from the
    fiber length at 1% tendon strain; tolerance 1e-8 F0, 200 iterations (OpenSim's). At
    ``vmt != 0`` the MTU speed is shared between fiber and tendon in proportion to their
    stiffnesses (OpenSim's heuristic); at ``vmt = 0`` the fiber is static (f_v = 1).
    Returns the floor when the fiber ends at its minimum length, NaN if no convergence.
    With a rigid tendon the fiber length follows from the MTU length.
    """
    lmin = p[M_MIN_FIBER_LENGTH]
    if p[M_RIGID_TENDON] != 0.0:
        return _geometric_fiber_length(p, lmt, p[P_TENDON_SLACK_LENGTH])
    static = abs(vmt) < SIGNIFICANT_REAL
    ma = clamp_activation(p, a)
    fiso = p[P_MAX_ISOMETRIC_FORCE]
    beta = p[M_FIBER_DAMPING]
    tol = max(1e-8 * fiso, SIGNIFICANT_REAL * 10)

    lce = _geometric_fiber_length(p, lmt, p[P_TENDON_SLACK_LENGTH] * 1.01)
    dlce_n = 0.0
    cosphi, sinphi, tl_n, lce_n, fal, fpe, fse = _eq_position(p, lce, lmt)
    fv = 1.0
    fm = _fiber_force(fiso, ma, fal, fv, fpe, dlce_n, beta)
    dfmat_dlce, dfmat_dlceat, dft_dtl, dft_dlce = _eq_partials(p, ma, fv, fm, lce, lce_n, tl_n, sinphi, cosphi)
    if not static:
        dlce_n, fv = _eq_velocity(p, dfmat_dlceat, dft_dtl, tl_n, cosphi, vmt)
    fm = _fiber_force(fiso, ma, fal, fv, fpe, dlce_n, beta)
    ferr = fm * cosphi - fse * fiso
    dfmat_dlce, dfmat_dlceat, dft_dtl, dft_dlce = _eq_partials(p, ma, fv, fm, lce, lce_n, tl_n, sinphi, cosphi)

    ferr_prev = ferr
    lce_prev = lce
    it = 0
    while abs(ferr) > tol and it < 200:
        dferr_dlce = dfmat_dlce - dft_dlce
        h = 1.0
        while abs(ferr) >= abs(ferr_prev):
            delta = _ieee_divide(-h * ferr_prev, dferr_dlce)  # inf when the unit is slack: lands on the floor
            if abs(delta) > SIGNIFICANT_REAL:
                lce = lce_prev + delta
            else:
                # Stagnated: approach from the other side, then refresh the derivatives.
                lce = lce_prev - (1.0 if delta > 0.0 else (-1.0 if delta < 0.0 else 0.0)) * SQRT_EPS
                h = 0.0
            if lce < lmin:
                lce = lmin
            cosphi, sinphi, tl_n, lce_n, fal, fpe, fse = _eq_position(p, lce, lmt)
            fm = _fiber_force(fiso, ma, fal, fv, fpe, dlce_n, beta)
            ferr = fm * cosphi - fse * fiso
            if h <= SQRT_EPS:
                break
            h = 0.5 * h
        ferr_prev = ferr
        lce_prev = lce
        dfmat_dlce, dfmat_dlceat, dft_dtl, dft_dlce = _eq_partials(p, ma, fv, fm, lce, lce_n, tl_n, sinphi, cosphi)
        if not static:
            dlce_n, fv = _eq_velocity(p, dfmat_dlceat, dft_dtl, tl_n, cosphi, vmt)
        it += 1
    if abs(ferr) < tol:
        return max(lce, lmin)
    if lce <= lmin:
        return lmin
    return math.nan


__all__ = [
    "Millard2012Properties",
    "MillardCurves",
    "damped_norm_fiber_velocity",
    "equilibrium",
    "evaluate",
    "fiber_step",
    "fiber_velocity",
    "tendon_force",
]
