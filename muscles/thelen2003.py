"""OpenSim's Thelen2003Muscle, property for property.

Thelen DG (2003) Adjustment of muscle mechanics model parameters to simulate dynamic
contractions in older adults. J Biomech Eng 125:70-77; as implemented in OpenSim 4
(``OpenSim/Actuators/Thelen2003Muscle.cpp``, M. Millard), which the dissertation's
section 2.4.1 and Table 2.2 describe with the Arm26 values (FmaxTendonStrain 0.033,
FmaxMuscleStrain 0.6, KshapeActive 0.5, KshapePassive 4, Af 0.3, Flen 1.8).

Model (normalised by F0 and l0):

* active force-length ``f_al(l) = exp(-(l - 1)^2 / KshapeActive)``;
* passive force-length ``f_pe(l) = (exp(Kpe (l - 1)/e0M) - 1)/(exp(Kpe) - 1)`` for l > 1,
  else 0 (OpenSim's form; the dissertation's eq. 2.27 differs and is not used);
* tendon ``f_se(eps)``: exponential toe up to ``eps_toe = 99 e0T e^3/(166 e^3 - 67)``, then
  linear with slope ``k_lin = 0.67/(e0T - eps_toe)`` (OpenSim's exact constants; the
  dissertation's Table 2.2 rounds them);
* equilibrium ``f_se = (a f_al f_v + f_pe) cos(alpha)`` solved for the fiber velocity by
  inverting Thelen's eqs. 6-7 (``calcdlceN``), linearly extrapolated beyond
  ``fv_linear_extrap_threshold * Flen`` and below zero force;
* constant-thickness pennation (``muscles.pennation``), activation clamped to
  ``[minimum_activation, 1]``, fiber length floored at the pennation model's minimum,
  where a shortening fiber is held (OpenSim's ``isFiberStateClamped``).

The fiber ODE is stiff (time constants well below 1 ms at high tendon force), so
``fiber_step`` advances it with backward Euler, solved by a safeguarded Newton iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muscles.jit import kernel
from .activation import clamp_activation
from .implicit import make_backward_euler_fiber_step
from .outputs import (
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
from .pennation import pennation_angle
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

# Packed Thelen-specific slots (after the common ones).
T_FMAX_TENDON_STRAIN = N_COMMON + 0
T_FMAX_MUSCLE_STRAIN = N_COMMON + 1
T_KSHAPE_ACTIVE = N_COMMON + 2
T_KSHAPE_PASSIVE = N_COMMON + 3
T_AF = N_COMMON + 4
T_FLEN = N_COMMON + 5
T_FV_EXTRAP = N_COMMON + 6
T_MAX_PENNATION = N_COMMON + 7
# Derived constants, computed once when packing.
T_HEIGHT = N_COMMON + 8
T_MAX_SIN = N_COMMON + 9
T_MIN_FIBER_LENGTH = N_COMMON + 10
T_MIN_FIBER_LENGTH_AT = N_COMMON + 11
T_E_TOE = N_COMMON + 12
T_K_LIN = N_COMMON + 13
N_THELEN = N_COMMON + 14

_K_TOE = 3.0
_F_TOE = 33.0 / 100.0


@dataclass(frozen=True)
class Thelen2003Properties(MuscleProperties):
    """Thelen2003Muscle properties; defaults are OpenSim's (Arm26 overrides most of them).

    Attributes (OpenSim name in brackets):
        fmax_tendon_strain: tendon strain at F0 [FmaxTendonStrain].
        fmax_muscle_strain: passive fiber strain at F0 [FmaxMuscleStrain].
        kshape_active: Gaussian width of active force-length [KshapeActive].
        kshape_passive: exponential shape of passive force-length [KshapePassive].
        af: force-velocity shape factor [Af].
        flen: maximum normalised lengthening force [Flen].
        fv_linear_extrap_threshold: fraction of Flen where f-v turns linear.
        maximum_pennation_angle: rad, bound of the pennation model (acos(0.1)).
    """

    activation_time_constant: float = 0.015
    deactivation_time_constant: float = 0.050
    fmax_tendon_strain: float = 0.04
    fmax_muscle_strain: float = 0.6
    kshape_active: float = 0.45
    kshape_passive: float = 5.0
    af: float = 0.25
    flen: float = 1.4
    fv_linear_extrap_threshold: float = 0.95
    maximum_pennation_angle: float = math.acos(0.1)

    def validate(self) -> None:
        super().validate()
        for prop in ("fmax_tendon_strain", "fmax_muscle_strain", "kshape_active", "kshape_passive", "af"):
            if getattr(self, prop) <= 0.0:
                raise _fail(self.name, prop, getattr(self, prop), "must be > 0")
        if self.flen <= 1.0:
            raise _fail(self.name, "flen", self.flen, "must be > 1")
        if self.fv_linear_extrap_threshold <= 1.0 / self.flen:
            raise _fail(
                self.name, "fv_linear_extrap_threshold", self.fv_linear_extrap_threshold,
                f"must be > 1/flen = {1.0 / self.flen:.6g}",
            )
        if self.minimum_activation < 0.01:
            raise _fail(self.name, "minimum_activation", self.minimum_activation, "must be >= 0.01 (OpenSim)")
        if not 0.0 <= self.maximum_pennation_angle <= math.pi / 2:
            raise _fail(
                self.name, "maximum_pennation_angle", self.maximum_pennation_angle, "must be in [0, pi/2] rad"
            )


# --------------------------------------------------------------------------- curves
@kernel
def active_force_length(p: np.ndarray, lce_norm: float) -> float:
    """f_al: 1 at optimal length (OpenSim ``calcfal``)."""
    x = lce_norm - 1.0
    return math.exp(-x * x / p[T_KSHAPE_ACTIVE])


@kernel
def active_force_length_derivative(p: np.ndarray, lce_norm: float) -> float:
    x = lce_norm - 1.0
    k = p[T_KSHAPE_ACTIVE]
    return -2.0 * x / k * math.exp(-x * x / k)


@kernel
def passive_force_length(p: np.ndarray, lce_norm: float) -> float:
    """f_pe: 0 up to optimal length, 1 at strain FmaxMuscleStrain (OpenSim ``calcfpe``)."""
    if lce_norm > 1.0:
        kpe = p[T_KSHAPE_PASSIVE]
        return (math.exp(kpe * (lce_norm - 1.0) / p[T_FMAX_MUSCLE_STRAIN]) - 1.0) / (math.exp(kpe) - 1.0)
    return 0.0


@kernel
def passive_force_length_derivative(p: np.ndarray, lce_norm: float) -> float:
    if lce_norm > 1.0:
        kpe = p[T_KSHAPE_PASSIVE]
        e0 = p[T_FMAX_MUSCLE_STRAIN]
        return kpe / e0 * math.exp(kpe * (lce_norm - 1.0) / e0) / (math.exp(kpe) - 1.0)
    return 0.0


@kernel
def tendon_force_length(p: np.ndarray, tendon_length_norm: float) -> float:
    """f_se: 0 at slack, 1 at strain FmaxTendonStrain (OpenSim ``calcfse``)."""
    x = tendon_length_norm - 1.0
    e_toe = p[T_E_TOE]
    if x > e_toe:
        return p[T_K_LIN] * (x - e_toe) + _F_TOE
    if x > 0.0:
        return _F_TOE / (math.exp(_K_TOE) - 1.0) * (math.exp(_K_TOE * x / e_toe) - 1.0)
    return 0.0


@kernel
def tendon_force_length_derivative(p: np.ndarray, tendon_length_norm: float) -> float:
    x = tendon_length_norm - 1.0
    e_toe = p[T_E_TOE]
    if x > e_toe:
        return p[T_K_LIN]
    if x > 0.0:
        return _F_TOE / (math.exp(_K_TOE) - 1.0) * (_K_TOE / e_toe) * math.exp(_K_TOE * x / e_toe)
    return 0.0


@kernel
def _fv_b(p: np.ndarray, afl: float, fm: float) -> tuple[float, float]:
    """Denominator b of Thelen's eq. 6 and db/dFm (concentric when fm <= afl)."""
    af = p[T_AF]
    flen = p[T_FLEN]
    if fm <= afl:
        return afl + fm / af, 1.0 / af
    return (2.0 + 2.0 / af) * (afl * flen - fm) / (flen - 1.0), (2.0 + 2.0 / af) * (-1.0) / (flen - 1.0)


@kernel
def normalized_fiber_velocity(p: np.ndarray, a: float, fal: float, a_fal_fv: float) -> float:
    """dlceN from the force-velocity inverse (OpenSim ``calcdlceN``), in l0*vmax units."""
    afl = a * fal
    fm = a_fal_fv
    fm_asy_e = afl * p[T_FLEN]
    thresh = p[T_FV_EXTRAP]
    c = 0.25 + 0.75 * a
    if fm > 0.0 and fm < fm_asy_e * thresh:
        b, _ = _fv_b(p, afl, fm)
        return c * (fm - afl) / b
    # Linear extrapolation from the last point where Thelen's eq. 6 is valid.
    if fm <= 0.0:
        fm0 = 0.0
    else:
        fm0 = thresh * fm_asy_e
    b, db = _fv_b(p, afl, fm0)
    dlce0 = c * (fm0 - afl) / b
    slope = c / b - c * (fm0 - afl) / (b * b) * db
    return dlce0 + slope * (fm - fm0)


@kernel
def normalized_fiber_velocity_derivative(p: np.ndarray, a: float, fal: float, a_fal_fv: float) -> float:
    """d(dlceN)/d(a f_al f_v) (OpenSim ``calcDdlceDaFalFv``)."""
    afl = a * fal
    fm = a_fal_fv
    fm_asy_e = afl * p[T_FLEN]
    thresh = p[T_FV_EXTRAP]
    c = 0.25 + 0.75 * a
    if fm > 0.0 and fm < fm_asy_e * thresh:
        fm0 = fm
    elif fm <= 0.0:
        fm0 = 0.0
    else:
        fm0 = thresh * fm_asy_e
    b, db = _fv_b(p, afl, fm0)
    return c / b - c * (fm0 - afl) / (b * b) * db


@kernel
def force_velocity_inverse(p: np.ndarray, a: float, fal: float, dlce_norm: float) -> float:
    """f_v for a normalised fiber velocity (OpenSim ``calcfvInv``: Newton, tol 1e-6)."""
    if a * fal <= 0.0:
        return 1.0
    fm = a * fal
    for _ in range(100):
        err = normalized_fiber_velocity(p, a, fal, fm) - dlce_norm
        if abs(err) < 1e-12:
            break
        d = normalized_fiber_velocity_derivative(p, a, fal, fm)
        if abs(d) <= 1e-300:
            break
        fm = fm - err / d
    return max(0.0, fm / (a * fal))


# --------------------------------------------------------------------------- state
@kernel
def fiber_pennation(p: np.ndarray, lce: float) -> float:
    return pennation_angle(
        lce, p[P_PENNATION_ANGLE_AT_OPTIMAL], p[T_HEIGHT], p[T_MAX_SIN], p[T_MAX_PENNATION],
        p[T_MIN_FIBER_LENGTH],
    )


@kernel
def fiber_velocity(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float) -> float:
    """dl_f/dt (m/s) of the fiber-length state (OpenSim ``calcFiberVelocityInfo``).

    Thelen's fiber velocity follows from force balance alone, so it does not depend on the
    MTU lengthening speed ``vmt`` (kept in the signature shared by all models).
    """
    lopt = p[P_OPTIMAL_FIBER_LENGTH]
    lmin = p[T_MIN_FIBER_LENGTH]
    lce = max(lf, lmin)
    phi = fiber_pennation(p, lce)
    cosphi = math.cos(phi)
    tl = lmt - lce * cosphi
    fse = tendon_force_length(p, tl / p[P_TENDON_SLACK_LENGTH])
    fal = active_force_length(p, lce / lopt)
    fpe = passive_force_length(p, lce / lopt)
    ac = clamp_activation(p, a)
    dlce_n = normalized_fiber_velocity(p, ac, fal, fse / cosphi - fpe)
    if lf <= lmin and dlce_n <= 0.0:
        return 0.0
    return dlce_n * p[P_MAX_CONTRACTION_VELOCITY] * lopt


@kernel
def tendon_force(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float) -> float:
    """Tendon force (N) at fiber length ``lf`` and MTU length ``lmt``."""
    lce = max(lf, p[T_MIN_FIBER_LENGTH])
    cosphi = math.cos(fiber_pennation(p, lce))
    tl = lmt - lce * cosphi
    return tendon_force_length(p, tl / p[P_TENDON_SLACK_LENGTH]) * p[P_MAX_ISOMETRIC_FORCE]


@kernel
def evaluate(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, out: np.ndarray) -> None:
    """Fill ``out`` (``muscles.base.O_*`` slots) with the muscle's quantities at a state."""
    lopt = p[P_OPTIMAL_FIBER_LENGTH]
    fiso = p[P_MAX_ISOMETRIC_FORCE]
    lce = max(lf, p[T_MIN_FIBER_LENGTH])
    phi = fiber_pennation(p, lce)
    cosphi = math.cos(phi)
    tl = lmt - lce * cosphi
    fse = tendon_force_length(p, tl / p[P_TENDON_SLACK_LENGTH])
    fal = active_force_length(p, lce / lopt)
    fpe = passive_force_length(p, lce / lopt)
    ac = clamp_activation(p, a)
    afalfv = fse / cosphi - fpe
    dlce_n = normalized_fiber_velocity(p, ac, fal, afalfv)
    fv = afalfv / (ac * fal)
    if lf <= p[T_MIN_FIBER_LENGTH] and dlce_n <= 0.0:
        dlce_n = 0.0
        fv = 1.0
    out[O_TENDON_FORCE] = fse * fiso
    out[O_FIBER_LENGTH] = lce
    out[O_FIBER_VELOCITY] = dlce_n * p[P_MAX_CONTRACTION_VELOCITY] * lopt
    out[O_PENNATION] = phi
    out[O_TENDON_LENGTH] = tl
    out[O_ACTIVE_FIBER_FORCE] = ac * fal * fv * fiso
    out[O_PASSIVE_FIBER_FORCE] = fpe * fiso
    out[O_FAL] = fal
    out[O_FV] = fv
    out[O_FPE] = fpe
    out[O_FSE] = fse


@kernel
def fiber_step(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, h: float) -> float:
    """Backward-Euler step of the fiber length: the root of ``g(x) = x - lf - h v(a, x, lmt)``.

    ``a`` and ``lmt`` are the values at the end of the step. The first iterate is the
    linearly implicit Euler step (one Newton step from ``lf``), usually within 1e-11 l0 of
    the root after one more secant step. Secant steps are safeguarded by the bracket that
    the sign of ``g`` builds up (``g`` increases with x wherever the fiber-tendon unit is
    stable), with bisection when a step leaves it.
    """
    return implicit_fiber_step(p, a, lf, lmt, vmt, h)


_backward_euler = make_backward_euler_fiber_step(fiber_velocity)


@kernel
def implicit_fiber_step(p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, h: float) -> float:
    return _backward_euler(p, a, lf, p[T_MIN_FIBER_LENGTH], lmt, vmt, h)


# --------------------------------------------------------------------------- equilibrium
@kernel
def _equilibrium_partials(p: np.ndarray, ma: float, fv: float, fm: float, lce: float, lce_n: float, tl_n: float,
                          phi: float, cosphi: float) -> tuple[float, float, float, float]:
    """OpenSim's partialsFunc: d(FmAT)/dlce, d(FmAT)/dlceAT, dFt/dtl, dFt/dlce."""
    fiso = p[P_MAX_ISOMETRIC_FORCE]
    ofl = p[P_OPTIMAL_FIBER_LENGTH]
    tsl = p[P_TENDON_SLACK_LENGTH]
    vol = p[T_HEIGHT]
    dfm_dlce = ((ma * fv) * active_force_length_derivative(p, lce_n)
                + passive_force_length_derivative(p, lce_n)) * fiso / ofl
    dcosphi_dlce = 0.0
    dphi_dlce = 0.0
    if vol > 0.0 and lce > vol:
        dcosphi_dlce = vol * vol / (lce * lce * lce * math.sqrt(1.0 - vol * vol / (lce * lce)))
        dphi_dlce = -vol / (lce * lce * math.sqrt(1.0 - (vol / lce) ** 2))
    dfmat_dlce = dfm_dlce * cosphi + fm * dcosphi_dlce
    dft_dtl = tendon_force_length_derivative(p, tl_n) * fiso / tsl
    dtl_dlce = -cosphi + lce * math.sin(phi) * dphi_dlce
    dft_dlce = tendon_force_length_derivative(p, tl_n) * dtl_dlce * fiso / tsl
    return dfmat_dlce, dfmat_dlce * cosphi, dft_dtl, dft_dlce


@kernel
def _equilibrium_fv(p: np.ndarray, ma: float, fal: float, dfmat_dlceat: float, dft_dtl: float, tl: float, vmt: float,
                    cosphi: float) -> float:
    """OpenSim's velocityFunc: share vmt between tendon and fiber by stiffness, then f_v."""
    if abs(dfmat_dlceat + dft_dtl) > 2.220446049250313e-14 and tl > p[P_TENDON_SLACK_LENGTH]:
        dtl = dfmat_dlceat / (dfmat_dlceat + dft_dtl) * vmt
    else:
        dtl = vmt
    dlce = (vmt - dtl) * cosphi
    return force_velocity_inverse(p, ma, fal, dlce / (p[P_MAX_CONTRACTION_VELOCITY] * p[P_OPTIMAL_FIBER_LENGTH]))


@kernel
def equilibrium(p: np.ndarray, a: float, lmt: float, vmt: float) -> float:
    """Fiber length in static equilibrium (OpenSim ``Thelen2003Muscle::initMuscleState``).

    A port of OpenSim's Newton iteration with its heuristic split of the MTU velocity
    between fiber and tendon by their stiffnesses; at ``vmt = 0`` it is exactly the root of
    ``(a f_al + f_pe) cos(alpha) = f_se``. Tolerance 1e-8 F0 (OpenSim's), up to 200
    iterations (OpenSim: 20; more costs nothing here and rescues hard starts). Returns NaN
    when it does not converge, the fiber floor when the fiber is at its lower bound.
    """
    if not (math.isfinite(a) and math.isfinite(lmt) and math.isfinite(vmt)):
        return math.nan
    ma = clamp_activation(p, a)
    tsl = p[P_TENDON_SLACK_LENGTH]
    ofl = p[P_OPTIMAL_FIBER_LENGTH]
    fiso = p[P_MAX_ISOMETRIC_FORCE]
    vol = p[T_HEIGHT]
    lmin = p[T_MIN_FIBER_LENGTH]
    tol = max(1e-8 * fiso, 2.220446049250313e-14)
    sig = 2.220446049250313e-14  # SimTK::SignificantReal ~ eps^(7/8); eps-scale suffices
    sqrt_eps = 1.4901161193847656e-08

    # Position level from the tendon at 1% strain.
    tl = tsl * 1.01
    along = lmt - tl
    if along >= p[T_MIN_FIBER_LENGTH_AT]:
        lce = math.sqrt(vol * vol + along * along)
    else:
        lce = lmin

    phi = 0.0
    cosphi = 1.0
    lce_n = lce / ofl
    tl_n = tl / tsl
    fse = 0.0
    fal = 0.0
    fpe = 0.0
    fv = 1.0
    ferr = 1e300
    dfmat_dlce = 0.0
    dft_dtl = 0.0
    dft_dlce = 0.0
    fm = 0.0

    # positionFunc, multipliersFunc
    phi = fiber_pennation(p, lce)
    cosphi = math.cos(phi)
    tl = lmt - lce * cosphi
    lce_n = lce / ofl
    tl_n = tl / tsl
    fse = tendon_force_length(p, tl_n)
    fal = active_force_length(p, lce_n)
    fpe = passive_force_length(p, lce_n)
    fv = 1.0
    for stage in range(2):
        # partialsFunc (OpenSim's first call sees Fm = 0: ferrFunc has not run yet)
        dfmat_dlce, dfmat_dlceat, dft_dtl, dft_dlce = _equilibrium_partials(p, ma, fv, fm, lce, lce_n, tl_n, phi,
                                                                            cosphi)
        if stage == 0:
            # velocityFunc
            fv = _equilibrium_fv(p, ma, fal, dfmat_dlceat, dft_dtl, tl, vmt, cosphi)
            # ferrFunc
            fm = (ma * fal * fv + fpe) * fiso
            ferr = fm * cosphi - fse * fiso

    ferr_prev = ferr
    lce_prev = lce
    it = 0
    while abs(ferr) > tol and it < 200:
        dferr_dlce = dfmat_dlce - dft_dlce
        hstep = 1.0
        while abs(ferr) >= abs(ferr_prev):
            delta = -hstep * ferr_prev / dferr_dlce
            if abs(delta) > sig:
                lce = lce_prev + delta
            else:
                lce = lce_prev - (1.0 if delta > 0 else -1.0) * sqrt_eps
                hstep = 0.0
            if lce < lmin:
                lce = lmin
            phi = fiber_pennation(p, lce)
            cosphi = math.cos(phi)
            tl = lmt - lce * cosphi
            lce_n = lce / ofl
            tl_n = tl / tsl
            fse = tendon_force_length(p, tl_n)
            fal = active_force_length(p, lce_n)
            fpe = passive_force_length(p, lce_n)
            fm = (ma * fal * fv + fpe) * fiso
            ferr = fm * cosphi - fse * fiso
            if hstep <= sqrt_eps:
                break
            hstep = 0.5 * hstep
        ferr_prev = ferr
        lce_prev = lce
        # partialsFunc then velocityFunc
        dfmat_dlce, dfmat_dlceat, dft_dtl, dft_dlce = _equilibrium_partials(p, ma, fv, fm, lce, lce_n, tl_n, phi,
                                                                            cosphi)
        fv = _equilibrium_fv(p, ma, fal, dfmat_dlceat, dft_dtl, tl, vmt, cosphi)
        it += 1
    if abs(ferr) < tol:
        return lce
    if lce <= lmin:
        return lmin
    return math.nan


