"""Backstepping from desired muscle forces to excitations (dissertation section 2.4.2).

The arm-muscle cascade (eq. 2.33) is: joint accelerations driven by tendon forces
``F_i(l_i)``, fiber lengths driven by activations (``dl_i/dt = Psi_1(l_i, a_i)``), activations
driven by excitations (``da_i/dt = Psi_2(a_i, u_i)``). Given the desired forces ``F_d`` of the
force distribution (section 2.3), each muscle gets:

* the desired fiber length ``l_d`` with ``F(l_d) = F_d``: OpenSim's Thelen tendon curve
  inverted exactly at the current MTU length (eqs. 2.25-2.26; ``desired_fiber_length``);
* level 2 (eqs. 2.35-2.37): the desired activation ``a_d`` with
  ``Psi_1(l, a_d) = v*``, ``v* = dl_d/dt - k_l sat(e_l/eps_l) - eps_l^2 sigma' r_i grad F_i``
  (``activation_for_fiber_velocity``);
* level 3: the excitation ``u = Psi_2^{-1}(a, z)`` with
  ``z = da_d/dt - k_u sat(e_a/eps_a) - (eps_a/eps_l)^2 e_l grad Psi_1``
  (``muscles.activation.excitation_for_activation_rate``).

Readings of the text (equation numbers of the dissertation):

* The model inverted is OpenSim's Thelen2003Muscle (``muscles.thelen2003``), the plant's
  formulation, not the text's eqs. 2.27 and 2.30: OpenSim's passive curve, its fiber
  velocity ``(0.25 + 0.75 a) vmax l0 dlceN`` (the text's ``(5 + 5a) l0`` is Thelen's
  paper) and its force-velocity inverse with linear extrapolation (eq. 2.30's ``xi``
  regularisation is not OpenSim's). It is the controller's own nominal
  ``Thelen2003Muscle``, never the plant's objects.
* ``r_i(x) = [r_i^(1) r_i^(1)]`` under eq. 2.36 is a typo for ``[r_i^(1) r_i^(2)]``: the
  moment arms of muscle i at both joints (OpenSim sign, ``r = -dl_MT/dq``).
* ``grad F_i`` (eq. 2.35) and ``grad Psi_1`` (eq. 2.38) are the secant slopes of the text
  (exact: ``u = u_d + sum r_i grad F_i e_l``), the derivative when the error vanishes.
* V_2 and V_3 add squared errors in different units (rad^2/s^2, m^2, 1), so the cross
  terms of eqs. 2.36-2.37 and of the level-3 law are not dimensionally consistent as
  printed. Each error is weighted here by its boundary layer,
  ``V_3 = 1/2 sum (s_j/eps_s,j)^2 + 1/2 sum (e_l/eps_l)^2 + 1/2 sum (e_a/eps_a)^2``, which is
  dimensionless and fixes the cross-term gains: ``sigma = g_n' (s / eps_s^2)``, the factor
  ``eps_l^2`` in level 2 and ``(eps_a/eps_l)^2`` in level 3. ``cross_coupling`` scales both
  (1: the Lyapunov design; 0, the default: decoupled loops, since on a muscle-driven arm the
  cross terms feed s back through the muscle lag at high gain and drive the excitations
  bang-bang, see docs/asmc.md).
* The level-3 law printed as ``u = T_act (a + z)`` is dimensionally wrong: the inverse of
  ``da/dt = (u - a)/T`` is ``u = a + T z``, with T the activation or deactivation time
  constant as z > 0 or not (OpenSim's activation-dependent T for the OpenSim form).
* ``sgn`` is replaced by a saturation with boundary layers ``eps_l``, ``eps_a`` (as the
  text does for the ASMC, Remark 2.2.1); the time derivatives of ``F_d`` and ``a_d`` that
  the text assumes available are backward differences over the sample.
* "(2.37) can be approximated by a quadratic equation in a_d": with OpenSim's piecewise
  force-velocity inverse it is exactly quadratic on each branch; ``a_d`` is the closed-form
  root on the branch the target velocity selects (``activation_for_fiber_velocity``).
  Where the fiber velocity cannot reach ``v*`` for any ``a`` in ``[minimum_activation, 1]``,
  ``a_d`` saturates at the nearer end (flagged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from muscles import Thelen2003Muscle, Thelen2003Properties
from muscles.jit import kernel
from muscles.activation import excitation_for_activation_rate
from muscles.properties import (
    P_MAX_CONTRACTION_VELOCITY,
    P_MAX_ISOMETRIC_FORCE,
    P_MINIMUM_ACTIVATION,
    P_OPTIMAL_FIBER_LENGTH,
    P_TENDON_SLACK_LENGTH,
)
from muscles.thelen2003 import (
    T_AF,
    T_E_TOE,
    T_FLEN,
    T_FV_EXTRAP,
    T_HEIGHT,
    T_K_LIN,
    T_MIN_FIBER_LENGTH,
    T_MIN_FIBER_LENGTH_AT,
    fiber_pennation,
    active_force_length,
    normalized_fiber_velocity,
    passive_force_length,
    tendon_force_length,
)

_K_TOE = 3.0
_F_TOE = 33.0 / 100.0

#: Flags of ``desired_fiber_length`` / the level-2 solve.
FLAG_OK = 0
FLAG_FORCE_UNREACHABLE = 1  # F_d needs a fiber shorter than its floor at this MTU length
FLAG_ACTIVATION_LOW = 2  # v* above the fiber velocity at minimum activation: a_d = a_min
FLAG_ACTIVATION_HIGH = 4  # v* below the fiber velocity at full activation: a_d = 1


# --------------------------------------------------------------------------- level 2 blocks
@kernel
def tendon_strain_for_force(p: np.ndarray, fse: float) -> tuple[float, float]:
    """Inverse of Thelen's tendon curve: strain and d(strain)/d(f_se) at normalised force."""
    e_toe = p[T_E_TOE]
    if fse >= _F_TOE:
        return e_toe + (fse - _F_TOE) / p[T_K_LIN], 1.0 / p[T_K_LIN]
    c = (math.exp(_K_TOE) - 1.0) / _F_TOE
    if fse > 0.0:
        return e_toe / _K_TOE * math.log1p(fse * c), e_toe / _K_TOE * c / (1.0 + fse * c)
    return 0.0, e_toe / _K_TOE * c


@kernel
def desired_fiber_length(p: np.ndarray, force: float, lmt: float) -> tuple[float, float, float, int]:
    """Fiber length l_d (m) at which the tendon force is ``force`` (N) at MTU length ``lmt``.

    Returns ``(l_d, dl_d/dF, dl_d/dl_MT, flag)``. Tendon length from the inverse tendon
    curve, then the fixed-width pennation geometry ``l_d = sqrt(h^2 + (l_MT - l_T)^2)``.
    A non-positive force maps to the slack tendon. When the fiber would have to be shorter
    than its floor, returns the floor with zero slopes and ``FLAG_FORCE_UNREACHABLE``.
    """
    lts = p[P_TENDON_SLACK_LENGTH]
    strain, dstrain = tendon_strain_for_force(p, force / p[P_MAX_ISOMETRIC_FORCE])
    along = lmt - lts * (1.0 + strain)
    if along < p[T_MIN_FIBER_LENGTH_AT] or along <= 0.0:
        return p[T_MIN_FIBER_LENGTH], 0.0, 0.0, FLAG_FORCE_UNREACHABLE
    h = p[T_HEIGHT]
    ld = math.sqrt(h * h + along * along)
    cos_alpha = along / ld
    dld_dforce = -cos_alpha * lts * dstrain / p[P_MAX_ISOMETRIC_FORCE] if force > 0.0 else 0.0
    return ld, dld_dforce, cos_alpha, FLAG_OK


@kernel
def _tendon_force_at(p: np.ndarray, lf: float, lmt: float) -> float:
    lce = max(lf, p[T_MIN_FIBER_LENGTH])
    tl = lmt - lce * math.cos(fiber_pennation(p, lce))
    return tendon_force_length(p, tl / p[P_TENDON_SLACK_LENGTH]) * p[P_MAX_ISOMETRIC_FORCE]


@kernel
def force_length_slope(p: np.ndarray, lf: float, ld: float, lmt: float, dld_dforce: float) -> float:
    """grad F_i of eq. 2.35 (N/m): ``(F(l) - F(l_d)) / (l - l_d)``, dF/dl at l_d as l -> l_d."""
    e = lf - ld
    if abs(e) > 1e-9 * p[P_OPTIMAL_FIBER_LENGTH]:
        return (_tendon_force_at(p, lf, lmt) - _tendon_force_at(p, ld, lmt)) / e
    if dld_dforce != 0.0:
        return 1.0 / dld_dforce
    return 0.0


@kernel
def _force_balance(p: np.ndarray, lf: float, lmt: float) -> tuple[float, float]:
    """(f_al, a f_al f_v = f_se/cos(alpha) - f_pe) at a fiber and MTU length."""
    lopt = p[P_OPTIMAL_FIBER_LENGTH]
    lce = max(lf, p[T_MIN_FIBER_LENGTH])
    cosphi = math.cos(fiber_pennation(p, lce))
    fse = tendon_force_length(p, (lmt - lce * cosphi) / p[P_TENDON_SLACK_LENGTH])
    return active_force_length(p, lce / lopt), fse / cosphi - passive_force_length(p, lce / lopt)


@kernel
def _velocity_at(p: np.ndarray, a: float, fal: float, fm: float) -> float:
    """Fiber velocity (m/s) at activation a (clamped as OpenSim does) and force balance."""
    ac = min(max(a, p[P_MINIMUM_ACTIVATION]), 1.0)
    return normalized_fiber_velocity(p, ac, fal, fm) * p[P_MAX_CONTRACTION_VELOCITY] * p[P_OPTIMAL_FIBER_LENGTH]


@kernel
def _quadratic_root(qa: float, qb: float, qc: float, lo: float, hi: float) -> float:
    """The root of ``qa x^2 + qb x + qc`` in [lo, hi] (the larger if both), NaN if none."""
    tol = 1e-12
    if qa == 0.0:
        if qb == 0.0:
            return np.nan
        r = -qc / qb
        return r if lo - tol <= r <= hi + tol else np.nan
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return np.nan
    sq = math.sqrt(disc)
    qq = -0.5 * (qb + sq) if qb >= 0.0 else -0.5 * (qb - sq)  # cancellation-free pair
    r1 = qq / qa
    r2 = qc / qq if qq != 0.0 else r1
    best = np.nan
    for r in (r1, r2):
        if lo - tol <= r <= hi + tol and not r <= best:
            best = r
    return best


@kernel
def activation_for_fiber_velocity(p: np.ndarray, lf: float, lmt: float, velocity: float) -> tuple[float, int]:
    """Psi_1^{-1} of eq. 2.37: the activation a_d with fiber velocity ``velocity`` (m/s).

    At fixed fiber and MTU lengths the contractile force ``fm = f_se/cos - f_pe`` is fixed
    and OpenSim's fiber velocity ``c(a) (fm - a f_al) / b(a)`` (``c = 0.25 + 0.75 a``) is,
    on each branch of its piecewise force-velocity inverse (concentric, eccentric, and the
    two linear extrapolations), such that ``b(a) v`` or ``a v`` is quadratic in a: the
    text's "quadratic equation in a_d", exact branch by branch. The branch is picked from
    the target velocity (v falls with a; v = 0 at ``a = fm/f_al``), the root solved in
    closed form and checked; a bracketed Illinois search is the fallback. With a slack
    tendon (fm < 0) v rises with a up to ``a* = sqrt(-(1 + 1/Af) fm / (3 f_al))`` and falls
    after; only ``[a*, 1]`` is used. Returns ``(a_d, flag)``; velocities out of reach
    saturate a_d at the nearer end of ``[minimum_activation, 1]`` (flagged).
    """
    amin = p[P_MINIMUM_ACTIVATION]
    af = p[T_AF]
    flen = p[T_FLEN]
    thr = p[T_FV_EXTRAP]
    vscale = p[P_MAX_CONTRACTION_VELOCITY] * p[P_OPTIMAL_FIBER_LENGTH]
    fal, fm = _force_balance(p, lf, lmt)
    lo = amin
    if fm < 0.0 and fal > 0.0:
        a_star = math.sqrt(-(1.0 + 1.0 / af) * fm / (3.0 * fal))
        lo = min(max(a_star, amin), 1.0)
    hi = 1.0
    g_lo = _velocity_at(p, lo, fal, fm) - velocity
    if g_lo <= 0.0:
        return lo, FLAG_ACTIVATION_LOW if g_lo < 0.0 else FLAG_OK
    g_hi = _velocity_at(p, hi, fal, fm) - velocity
    if g_hi >= 0.0:
        return hi, FLAG_ACTIVATION_HIGH if g_hi > 0.0 else FLAG_OK
    v = velocity / vscale  # normalised target, dlceN
    if fm <= 0.0:
        w = (1.0 + 1.0 / af) * fm / fal
        a = _quadratic_root(0.75, 0.25 - 0.75 * w + v, -0.25 * w, lo, hi)
    elif v <= 0.0:  # concentric: a >= fm / f_al
        a = _quadratic_root(0.75 * fal, v * fal + 0.25 * fal - 0.75 * fm, v * fm / af - 0.25 * fm, lo, hi)
    else:
        k = (2.0 + 2.0 / af) / (flen - 1.0)
        a2 = fm / (thr * flen * fal)  # below a2 the curve is extrapolated linearly
        if a2 <= lo or v <= _velocity_at(p, a2, fal, fm) / vscale:  # eccentric
            a = _quadratic_root(0.75 * fal, v * k * fal * flen + 0.25 * fal - 0.75 * fm, -(v * k + 0.25) * fm, lo, hi)
        else:
            phi = thr * flen * fal
            beta = k * fal * flen * (1.0 - thr)
            mm = 1.0 / beta + k * (phi - fal) / (beta * beta)
            z = (phi - fal) / beta - mm * phi
            a = _quadratic_root(0.75 * z, 0.25 * z + 0.75 * mm * fm - v, 0.25 * mm * fm, lo, hi)
    if math.isfinite(a):
        a = min(max(a, lo), hi)
        if abs(_velocity_at(p, a, fal, fm) - velocity) <= 1e-11 * vscale:
            return a, FLAG_OK
    # fallback: Illinois regula falsi on the bracket (one evaluation per step)
    side = 0
    a = lo
    for _ in range(100):
        a = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        g = _velocity_at(p, a, fal, fm) - velocity
        if abs(g) <= 1e-13 * vscale or hi - lo <= 1e-15:
            break
        if g > 0.0:
            lo, g_lo = a, g
            if side == 1:
                g_hi *= 0.5
            side = 1
        else:
            hi, g_hi = a, g
            if side == -1:
                g_lo *= 0.5
            side = -1
    return a, FLAG_OK


@kernel
def velocity_activation_slope(p: np.ndarray, lf: float, lmt: float, a: float, a_d: float) -> float:
    """grad Psi_1 of eq. 2.38 (m/s per unit activation): secant in a, derivative at a_d."""
    fal, fm = _force_balance(p, lf, lmt)
    amin = p[P_MINIMUM_ACTIVATION]
    ac = min(max(a, amin), 1.0)
    adc = min(max(a_d, amin), 1.0)
    if abs(ac - adc) > 1e-6:
        return (_velocity_at(p, ac, fal, fm) - _velocity_at(p, adc, fal, fm)) / (ac - adc)
    h = 1e-6
    lo = max(adc - h, amin)
    hi = min(adc + h, 1.0)
    return (_velocity_at(p, hi, fal, fm) - _velocity_at(p, lo, fal, fm)) / (hi - lo)


@kernel
def isometric_force_range(params: np.ndarray, lf: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Tendon forces (N) in isometric balance at the current fiber lengths, a = a_min and 1.

    ``F = F0 (a f_al + f_pe) cos(alpha)`` at zero fiber velocity: the force range a muscle
    can hold at its present length, used as state-dependent GRG bounds (a passively
    stretched muscle cannot go below its passive force, nor above ``f_al + f_pe``).
    """
    for i in range(lf.shape[0]):
        p = params[i]
        lopt = p[P_OPTIMAL_FIBER_LENGTH]
        lce = max(lf[i], p[T_MIN_FIBER_LENGTH])
        cosphi = math.cos(fiber_pennation(p, lce))
        fal = active_force_length(p, lce / lopt)
        fpe = passive_force_length(p, lce / lopt)
        f0 = p[P_MAX_ISOMETRIC_FORCE] * cosphi
        lo[i] = f0 * (p[P_MINIMUM_ACTIVATION] * fal + fpe)
        hi[i] = f0 * (fal + fpe)


@kernel
def fiber_length_from_force(params: np.ndarray, force: np.ndarray, lmt: np.ndarray, lf: np.ndarray,
                            out: np.ndarray) -> None:
    """The nominal fiber lengths (m) that carry the measured tendon forces ``force`` (N).

    ``desired_fiber_length`` at the measured force: the fiber state the nominal muscle
    model attributes to what the tendon is actually pulling. Equal to the measured fiber
    length ``lf`` when plant and nominal muscles are the same model; for another plant
    model (Millard) it makes the level-2 error a force error, ``e_l ~ (F - F_d) / grad F``.
    A slack tendon (``force <= 0``) or an unreachable force leaves the measured length
    (capped at the slack boundary, where the nominal tendon starts to pull).
    """
    for i in range(lf.shape[0]):
        p = params[i]
        ld, _, _, flag = desired_fiber_length(p, force[i], lmt[i])
        if flag != FLAG_OK:
            out[i] = lf[i]
        elif force[i] > 0.0:
            out[i] = ld
        else:
            out[i] = min(lf[i], ld)


# --------------------------------------------------------------------------- the laws
@kernel
def _sat(x: float) -> float:
    return min(max(x, -1.0), 1.0)


@kernel
def backstepping_kernel(
    params: np.ndarray, lmt: np.ndarray, lmt_dot: np.ndarray, lf: np.ndarray, act: np.ndarray,
    force_d: np.ndarray, force_d_dot: np.ndarray, coupling_l: np.ndarray, a_d_prev: np.ndarray,
    has_prev: bool, dt: float, k_l: np.ndarray, eps_l: np.ndarray, k_u: np.ndarray, eps_a: np.ndarray,
    cross: float, out: np.ndarray, flags: np.ndarray,
) -> None:
    """Levels 2 and 3 for every muscle. ``out[i] = (u, a_d, l_d, dl_d/dt, e_l, e_a)``.

    ``coupling_l[i] = sigma' r_i`` (1/(N s)) is the level-1 coupling of muscle i (see
    ``BacksteppingLaw.step``); ``cross`` scales the cross terms.
    """
    for i in range(lmt.shape[0]):
        p = params[i]
        ld, dld_df, dld_dlmt, flag = desired_fiber_length(p, force_d[i], lmt[i])
        ld_dot = dld_df * force_d_dot[i] + dld_dlmt * lmt_dot[i]
        e_l = lf[i] - ld
        grad_f = force_length_slope(p, lf[i], ld, lmt[i], dld_df)
        v_cmd = (ld_dot - k_l[i] * _sat(e_l / eps_l[i])
                 - cross * eps_l[i] * eps_l[i] * coupling_l[i] * grad_f)
        a_d, aflag = activation_for_fiber_velocity(p, lf[i], lmt[i], v_cmd)
        a_d_dot = (a_d - a_d_prev[i]) / dt if has_prev else 0.0
        e_a = act[i] - a_d
        grad_psi = velocity_activation_slope(p, lf[i], lmt[i], act[i], a_d)
        ratio = eps_a[i] / eps_l[i]
        z = a_d_dot - k_u[i] * _sat(e_a / eps_a[i]) - cross * ratio * ratio * e_l * grad_psi
        u = excitation_for_activation_rate(p, act[i], z)
        out[i, 0] = min(max(u, 0.0), 1.0)
        out[i, 1] = a_d
        out[i, 2] = ld
        out[i, 3] = ld_dot
        out[i, 4] = e_l
        out[i, 5] = e_a
        flags[i] = flag | aflag


# --------------------------------------------------------------------------- Python API
def _per_muscle(value: ArrayLike, n: int, name: str, positive: bool = True) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0.0)):
        raise ValueError(
            f"backstepping: {name!r} must be a {'positive ' if positive else ''}finite scalar or {n} values "
            f"(one per muscle), got {value!r}"
        )
    return np.ascontiguousarray(arr)


@dataclass(frozen=True, eq=False)
class BacksteppingState:
    """What the laws remember between samples (for the backward differences)."""

    force_d: np.ndarray  # N, previous desired forces
    a_d: np.ndarray  # previous desired activations
    started: bool = False


@dataclass(frozen=True, eq=False)
class BacksteppingOutput:
    """One sample of levels 2-3 (arrays over muscles)."""

    excitation: np.ndarray  # u in [0, 1]
    activation_d: np.ndarray  # a_d
    fiber_length_d: np.ndarray  # l_d (m)
    fiber_velocity_d: np.ndarray  # dl_d/dt (m/s)
    fiber_length_error: np.ndarray  # e_l = l - l_d (m)
    activation_error: np.ndarray  # e_a = a - a_d
    flags: np.ndarray  # FLAG_* bits


@dataclass(frozen=True, eq=False)
class BacksteppingLaw:
    """Levels 2 and 3 of section 2.4.2 for a set of muscles with a nominal Thelen model.

    Attributes:
        muscles: the controller's own nominal ``Thelen2003Muscle``.
        fiber_length_gain: k_l (m/s), per muscle.
        fiber_length_boundary: eps_l (m), per muscle.
        activation_gain: k_u (1/s), per muscle.
        activation_boundary: eps_a (dimensionless), per muscle.
        cross_coupling: scale of the Lyapunov cross terms (1 = the design, 0 = off, the
            default: on the test arm the cross terms, a high-gain feedback of s through
            the muscles, drive the excitations bang-bang).
    """

    muscles: Thelen2003Muscle
    fiber_length_gain: np.ndarray
    fiber_length_boundary: np.ndarray
    activation_gain: np.ndarray
    activation_boundary: np.ndarray
    cross_coupling: float = 0.0

    @classmethod
    def create(
        cls, properties: Sequence[Thelen2003Properties], fiber_length_gain: ArrayLike = 0.05,
        fiber_length_boundary: ArrayLike = 5e-4, activation_gain: ArrayLike = 20.0,
        activation_boundary: ArrayLike = 0.1, cross_coupling: float = 0.0,
    ) -> "BacksteppingLaw":
        muscles = Thelen2003Muscle(list(properties))
        n = muscles.n_muscles
        if not (math.isfinite(cross_coupling) and cross_coupling >= 0.0):
            raise ValueError(f"backstepping: 'cross_coupling' = {cross_coupling!r} must be >= 0")
        return cls(
            muscles,
            _per_muscle(fiber_length_gain, n, "fiber_length_gain"),
            _per_muscle(fiber_length_boundary, n, "fiber_length_boundary"),
            _per_muscle(activation_gain, n, "activation_gain"),
            _per_muscle(activation_boundary, n, "activation_boundary"),
            float(cross_coupling),
        )

    @property
    def n_muscles(self) -> int:
        return self.muscles.n_muscles

    def initial_state(self) -> BacksteppingState:
        n = self.n_muscles
        return BacksteppingState(np.zeros(n), np.zeros(n), False)

    def step(
        self, state: BacksteppingState, dt: float, force_d: np.ndarray, mtu_length: np.ndarray,
        mtu_velocity: np.ndarray, fiber_length: np.ndarray, activation: np.ndarray,
        coupling: np.ndarray,
    ) -> tuple[BacksteppingOutput, BacksteppingState]:
        """Excitations for desired forces ``force_d`` (N) at the measured muscle state.

        ``coupling[i] = sigma' r_i`` with ``sigma = g_n' (s / eps_s^2)`` of the ASMC, the
        level-1 term of eq. 2.36 (zeros to decouple).
        """
        n = self.n_muscles
        force_d_dot = (force_d - state.force_d) / dt if state.started else np.zeros(n)
        out = np.empty((n, 6))
        flags = np.empty(n, dtype=np.int64)
        backstepping_kernel(
            self.muscles.params, mtu_length, mtu_velocity, fiber_length, activation, force_d,
            force_d_dot, coupling, state.a_d, state.started, dt, self.fiber_length_gain,
            self.fiber_length_boundary, self.activation_gain, self.activation_boundary,
            self.cross_coupling, out, flags,
        )
        result = BacksteppingOutput(out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4], out[:, 5], flags)
        return result, BacksteppingState(force_d.copy(), out[:, 1].copy(), True)
