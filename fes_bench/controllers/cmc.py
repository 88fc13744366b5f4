"""OpenSim's Computed Muscle Control (CMC), the tool OpenSim users compare controllers with.

Every ``cmc_time_window`` T (OpenSim's default 0.010 s) starting at ``t``:

1. Desired accelerations of the tracked coordinates (``CMC_Joint::computeDesiredAccelerations``,
   reference acceleration at the end of the window, errors at its start)::

       qdd* = qdd_ref(t + T) + kv (qd_ref(t) - qd(t)) + kp (q_ref(t) - q(t))

2. Window kinematics (``CMCActuatorSubsystem``): over the window the coordinates follow the
   reference shifted by the current error, ``q(t + s) = q(t) + q_ref(t + s) - q_ref(t)`` (the
   same for speeds); the MTU lengths and speeds along that path (exact geometry at both ends,
   cubic Hermite in time between) drive each muscle's own activation and fiber dynamics,
   integrated with the plant's scheme and step.
3. Force bounds (``CMC::computeControls``): each muscle's tendon force at ``t + T`` for the
   excitation held at its lower and at its upper bound, ``F_lo`` and ``F_hi``. A muscle whose
   range is below ``min_force_range`` (1 N, OpenSim's "small force range") is held at its lower
   bound. Between the two the force is taken as linear in the excitation,
   ``F(u) = F_lo + g (u - u_lo)`` with ``g = (F_hi - F_lo) / (u_hi - u_lo)`` ("fast" target).
4. Static optimisation: with the equations of motion at the end-of-window state,
   ``M(q) qdd = R(q)^T F + tau_res + tau_passive - bias(q, qd)``, the tracked accelerations are
   linear in ``u``::

       minimise  sum u_i^2 (+ reserve_weight sum x_j^2)
       subject to  S M^-1 (R^T F(u) + reserve_optimal_force x + tau_passive - bias) = qdd*,
                   u_lo <= u <= u_hi

   The constraints' feasibility is decided exactly first (the reachable accelerations form a
   zonotope); only when they are infeasible are the reserve actuators ``x`` (one per tracked
   coordinate, CoordinateActuators of ``reserve_optimal_force`` N m per unit control) added.
   The QP is solved through its dual by a semismooth Newton method with a line search.
5. Exact forces (``RootSolver`` on ``VectorFunctionForActuators``): each excitation is
   refined by a bracketed root solve so that the window dynamics, not their linearisation,
   deliver the force the optimisation chose (tolerance ``force_tolerance``, OpenSim's 4e-3 N).

The excitations are held over the window. Differences from OpenSim (docs/cmc.md): the objective is the
sum of squared excitations (OpenSim's fast target weighs each actuator force by its
isokinetic force at full activation, ~ squared end-of-window activation); the reference
over the window is its second-order Taylor expansion from the sample (the controller sees
the reference only at its samples; the acceleration at ``t + T`` is extrapolated linearly
from the last two samples); the reserves are not applied to the plant (a muscle-driven
arm has no torque actuators): their use is reported, per window, instead; OpenSim keeps them
in every optimisation, here they enter only when the muscles cannot reach ``qdd*``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import mujoco
import numba
import numpy as np

from muscles import kernels as mk
from muscles.jit import invalidate_stale_caches, kernel
from muscles.activation import activation_step

from fes_bench.controllers.base import (
    OBSERVES_FULL_STATE,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    register_controller,
)


def _drop_stale_caches() -> None:
    """Drop this module's numba caches when a muscle kernel they inline has changed.

    numba re-validates a cached function against its own file only; the window integration
    inlines ``muscles`` kernels, so a fingerprint of those sources guards the cache.
    """
    import muscles

    here = os.path.dirname(os.path.abspath(__file__))
    invalidate_stale_caches([here], [os.path.abspath(__file__), os.path.dirname(os.path.abspath(muscles.__file__))],
                            prefix="cmc.", stamp_name="cmc-numba-sources.sha256")


_drop_stale_caches()

_jit = kernel


# ----------------------------------------------------------------------------- control law
def desired_accelerations(
    q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray, rdd_end: np.ndarray, kp: float, kv: float
) -> np.ndarray:
    """``qdd* = qdd_ref(t + T) + kv (qd_ref - qd) + kp (q_ref - q)`` (rad/s^2), OpenSim's CMC_Joint."""
    return rdd_end + kv * (rd - qd) + kp * (r - q)


def window_state(q: np.ndarray, qd: np.ndarray, rows: np.ndarray, rd: np.ndarray, rdd: np.ndarray,
                 s: float) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates (rad) and speeds (rad/s) of the free joints ``s`` seconds into the window.

    Tracked coordinates (``rows``) follow the reference shifted by the current error,
    ``q(t + s) = q(t) + q_ref(t + s) - q_ref(t)``, expanded to second order in ``s`` from the
    reference's speed ``rd`` and acceleration ``rdd``; the others keep their speed.
    """
    vel, acc = qd.copy(), np.zeros_like(qd)
    vel[rows], acc[rows] = rd, rdd
    return q + (vel + 0.5 * acc * s) * s, qd + acc * s


# ----------------------------------------------------------------------------- window dynamics
@_jit
def mtu_path(l0: np.ndarray, v0: np.ndarray, l1: np.ndarray, v1: np.ndarray, window: float, n: int,
             lmt: np.ndarray, vmt: np.ndarray) -> None:
    """MTU lengths (m) and speeds (m/s) at the ends of the ``n`` sub-steps of the window.

    Cubic Hermite interpolation in time between the exact geometry at both ends of the window
    (lengths ``l0``, ``l1`` and speeds ``v0``, ``v1``); over 10 ms its error is far below a
    micrometre, while sampling the geometry at every sub-step would cost ten times as much.
    """
    for j in range(n):
        s = (j + 1) / n
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
        for i in range(l0.shape[0]):
            lmt[j, i] = h00 * l0[i] + h10 * window * v0[i] + h01 * l1[i] + h11 * window * v1[i]
            vmt[j, i] = (d00 * l0[i] + d01 * l1[i]) / window + d10 * v0[i] + d11 * v1[i]


@_jit
def _muscle_window(kind: int, p: np.ndarray, a: float, lf: float, lmt: np.ndarray, vmt: np.ndarray, u: float,
                   h: float) -> float:
    """Tendon force (N) of one muscle after ``len(lmt)`` steps of ``h`` s with ``u`` held."""
    n = lmt.shape[0]
    for j in range(n):
        a = activation_step(p, a, u, h)
        lf = mk.fiber_step(kind, p, a, lf, lmt[j], vmt[j], h)
    return mk.tendon_force(kind, p, a, lf, lmt[n - 1], vmt[n - 1])


@_jit
def window_forces(kind: int, params: np.ndarray, a0: np.ndarray, lf0: np.ndarray, lmt: np.ndarray, vmt: np.ndarray,
                  u: np.ndarray, h: float, out: np.ndarray) -> None:
    """Every muscle's tendon force at the end of the window, excitation ``u[i]`` held.

    ``lmt``, ``vmt`` (n_steps, n_muscles): MTU length (m) and lengthening speed (m/s) at the
    end of each step; the scheme is the engine's (exact activation step, then a backward
    Euler fiber step at the end-of-step activation and MTU state).
    """
    for i in range(a0.shape[0]):
        out[i] = _muscle_window(kind, params[i], a0[i], lf0[i], lmt[:, i], vmt[:, i], u[i], h)


@_jit
def window_excitations(kind: int, params: np.ndarray, a0: np.ndarray, lf0: np.ndarray, lmt: np.ndarray,
                       vmt: np.ndarray, h: float, target: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray,
                       f_lo: np.ndarray, f_hi: np.ndarray, u_start: np.ndarray, tol: float, max_iter: int,
                       u_out: np.ndarray, f_out: np.ndarray) -> float:
    """Excitations whose window force is ``target`` (N), by the Illinois method per muscle.

    ``[u_lo, u_hi]`` brackets the root (forces ``f_lo``, ``f_hi`` there; the window force grows
    with the excitation); targets outside the bracket give its end. ``u_start`` is the first
    iterate (the linearised solution). Returns the largest remaining force error (N).
    """
    worst = 0.0
    for i in range(a0.shape[0]):
        lo, hi, flo, fhi, goal = u_lo[i], u_hi[i], f_lo[i], f_hi[i], target[i]
        if hi <= lo or goal <= flo:
            u_out[i] = lo
            f_out[i] = flo
            continue
        if goal >= fhi:
            u_out[i] = hi
            f_out[i] = fhi
            continue
        p = params[i]
        x = min(max(u_start[i], lo), hi)
        f = _muscle_window(kind, p, a0[i], lf0[i], lmt[:, i], vmt[:, i], x, h)
        side = 0
        for _ in range(max_iter):
            if abs(f - goal) <= tol:
                break
            if f < goal:
                lo, flo = x, f
                if side == -1:
                    fhi = goal + 0.5 * (fhi - goal)
                side = -1
            else:
                hi, fhi = x, f
                if side == 1:
                    flo = goal + 0.5 * (flo - goal)
                side = 1
            x = lo + (goal - flo) * (hi - lo) / (fhi - flo)
            f = _muscle_window(kind, p, a0[i], lf0[i], lmt[:, i], vmt[:, i], x, h)
        u_out[i] = x
        f_out[i] = f
        worst = max(worst, abs(f - goal))
    return worst


# ----------------------------------------------------------------------------- static optimisation
@_jit
def reachable(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float) -> bool:
    """Whether ``A x = b`` has a solution with ``lo <= x <= hi`` (``A`` has 1 or 2 rows).

    ``{A x}`` over the box is a zonotope with centre ``c = A (lo + hi)/2`` and generators
    ``a_i (hi_i - lo_i)/2``; ``b`` is inside iff ``|d.(b - c)| <= sum_i |d.a_i| (hi_i - lo_i)/2``
    for every facet normal ``d``: in 2-D the normals of the generators (and, for a segment,
    the generators themselves). ``margin`` (relative) asks for a point strictly inside.
    """
    m, n = A.shape
    half = 0.5 * (hi - lo)
    e = b - A @ (0.5 * (lo + hi))
    if m == 1:
        return abs(e[0]) <= (1.0 - margin) * np.sum(np.abs(A[0]) * half)
    scale = 0.0
    for k in range(n):
        scale = max(scale, (abs(A[0, k]) + abs(A[1, k])) * half[k])
    if scale == 0.0:
        return abs(e[0]) + abs(e[1]) == 0.0
    for k in range(n):
        if (abs(A[0, k]) + abs(A[1, k])) * half[k] <= 1e-12 * scale:
            continue
        for rot in range(2):
            if rot == 0:
                d0, d1 = -A[1, k], A[0, k]
            else:
                d0, d1 = A[0, k], A[1, k]
            support = 0.0
            for i in range(n):
                support += abs(d0 * A[0, i] + d1 * A[1, i]) * half[i]
            if abs(d0 * e[0] + d1 * e[1]) > (1.0 - margin) * support:
                return False
    return True


@_jit
def _dual(A: np.ndarray, b: np.ndarray, w: np.ndarray, lo: np.ndarray, hi: np.ndarray, lam: np.ndarray,
          x: np.ndarray) -> float:
    """Dual function ``min_box sum w x^2 - lam.(A x - b)``; fills its minimiser ``x``."""
    z = A.T @ lam
    val = lam @ b
    for i in range(x.shape[0]):
        x[i] = min(max(z[i] / (2.0 * w[i]), lo[i]), hi[i])
        val += w[i] * x[i] * x[i] - z[i] * x[i]
    return val


@_jit
def least_squares_qp(A: np.ndarray, b: np.ndarray, w: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float,
                     max_iter: int, x: np.ndarray) -> int:
    """``min sum w_i x_i^2`` s.t. ``A x = b``, ``lo <= x <= hi``; the solution goes in ``x``.

    Dual semismooth Newton: ``x(lam) = clip(A^T lam / 2w, lo, hi)`` and the dual gradient is
    ``b - A x(lam)``; the Newton matrix sums ``a_i a_i^T / 2w_i`` over the free variables
    (lightly regularised), with an Armijo line search on the concave dual. Returns the number
    of iterations, or -1 when ``|A x - b|`` did not fall below ``tol`` (needs a feasible problem).
    """
    m, n = A.shape
    c = 1.0 / (2.0 * w)
    full = (A * c) @ A.T
    eps = 1e-13 * np.trace(full) + 1e-300
    lam = np.linalg.solve(full + eps * np.eye(m), b)  # every variable free
    trial = np.empty(n)
    val = _dual(A, b, w, lo, hi, lam, x)
    for it in range(max_iter):
        r = b - A @ x
        if np.max(np.abs(r)) <= tol:
            return it
        z = A.T @ lam
        J = eps * np.eye(m)
        for i in range(n):
            if lo[i] < z[i] * c[i] < hi[i]:
                for p in range(m):
                    for q in range(m):
                        J[p, q] += c[i] * A[p, i] * A[q, i]
        d = np.linalg.solve(J, r)
        slope = d @ r
        t = 1.0
        for _ in range(80):
            if _dual(A, b, w, lo, hi, lam + t * d, trial) >= val + 1e-4 * t * slope:
                break
            t *= 0.5
        lam = lam + t * d
        val = _dual(A, b, w, lo, hi, lam, x)
    return max_iter if np.max(np.abs(b - A @ x)) <= tol else -1


#: ``solve_window`` status codes.
REACHABLE, WITH_RESERVES, UNREACHABLE, QP_FAILED = 0, 1, 2, 3


@_jit
def solve_window(kind: int, params: np.ndarray, a0: np.ndarray, lf0: np.ndarray, l0: np.ndarray, v0: np.ndarray,
                 l1: np.ndarray, v1: np.ndarray, window: float, lmt: np.ndarray, vmt: np.ndarray, mass: np.ndarray,
                 generalized: np.ndarray, R: np.ndarray, rows: np.ndarray, qdd_star: np.ndarray, u_lo: np.ndarray,
                 u_hi: np.ndarray, reserve_optimal_force: float, reserve_weight: float, use_reserves: bool,
                 min_force_range: float, exact_forces: bool, force_tol: float, u: np.ndarray, reserve: np.ndarray,
                 forces: np.ndarray) -> tuple[int, int, float]:
    """Steps 2-5 of the module docstring for one window.

    Inputs: the muscle state ``a0``, ``lf0``; MTU lengths/speeds at both ends of the window;
    at its end the mass matrix ``mass`` (nf, nf), ``generalized = tau_passive - bias`` (nf,)
    and the moment arms ``R`` (nm, nf); the tracked rows ``rows`` and their ``qdd_star``.
    ``lmt``, ``vmt`` (n_steps, nm) receive the MTU path. Fills ``u`` (excitations),
    ``reserve`` (reserve controls) and the rows of ``forces`` (F_lo, F_hi, target, achieved).
    Returns (status, QP iterations, largest force error N).
    """
    n_steps = lmt.shape[0]
    h = window / n_steps
    mtu_path(l0, v0, l1, v1, window, n_steps, lmt, vmt)
    minv = np.linalg.inv(mass)
    m = rows.shape[0]
    G = np.empty((m, minv.shape[1]))
    G_res = np.empty((m, m))
    for k in range(m):
        G[k] = minv[rows[k]]
        for j in range(m):
            G_res[k, j] = minv[rows[k], rows[j]] * reserve_optimal_force
    GR = G @ R.T  # tracked accelerations per newton of each tendon
    b0 = qdd_star - G @ generalized
    nm = a0.shape[0]
    f_lo, f_hi, target, achieved = forces[0], forces[1], forces[2], forces[3]
    window_forces(kind, params, a0, lf0, lmt, vmt, u_lo, h, f_lo)
    window_forces(kind, params, a0, lf0, lmt, vmt, u_hi, h, f_hi)
    slope = (f_hi - f_lo) / (u_hi - u_lo)
    hi = u_hi.copy()
    for i in range(nm):
        if f_hi[i] - f_lo[i] < min_force_range:
            hi[i] = u_lo[i]  # OpenSim's "small force range": hold the lower bound
    A = GR * slope
    b = b0 - GR @ (f_lo - slope * u_lo)
    tol = 1e-9 * (1.0 + np.max(np.abs(b)))
    reserve[:] = 0.0
    status = REACHABLE
    iterations = -1
    if reachable(A, b, u_lo, hi, 1e-9):
        iterations = least_squares_qp(A, b, np.ones(nm), u_lo, hi, tol, 100, u)
    if iterations < 0:
        if not use_reserves:
            return UNREACHABLE, -1, 0.0
        status = WITH_RESERVES
        A_res = np.empty((m, nm + m))
        A_res[:, :nm] = A
        A_res[:, nm:] = G_res
        w = np.ones(nm + m)
        w[nm:] = reserve_weight
        lo_r = np.full(nm + m, -np.inf)
        hi_r = np.full(nm + m, np.inf)
        lo_r[:nm] = u_lo
        hi_r[:nm] = hi
        x = np.empty(nm + m)
        iterations = least_squares_qp(A_res, b, w, lo_r, hi_r, tol, 100, x)
        if iterations < 0:
            return QP_FAILED, -1, 0.0
        u[:] = x[:nm]
        reserve[:] = x[nm:]
    for i in range(nm):
        target[i] = f_lo[i] + slope[i] * (u[i] - u_lo[i])
    if not exact_forces:
        achieved[:] = target
        return status, iterations, 0.0
    start = u.copy()
    err = window_excitations(kind, params, a0, lf0, lmt, vmt, h, target, u_lo, hi, f_lo, f_hi, start,
                             force_tol, 50, u, achieved)
    return status, iterations, err


# ----------------------------------------------------------------------------- the controller
@dataclass(frozen=True)
class CMCParams:
    """CMC settings, named as in OpenSim's CMCTool / CMC_Joint.

    Attributes:
        cmc_time_window: T (s); must equal the controller period (``rate_hz = 1 / T``).
        kp: position gain (1/s^2), every tracked coordinate.
        kv: velocity gain (1/s); critical damping is ``kv = 2 sqrt(kp)``.
        min_excitation, max_excitation: excitation bounds (the tutorial's constraints use 0.02).
        reserves: add reserve actuators when the accelerations are unreachable; without them
            an unreachable window stops the run, as OpenSim's fast target does.
        reserve_optimal_force: N m per unit reserve control (OpenSim's CoordinateActuator).
        reserve_weight: weight of each squared reserve control against a squared excitation.
        force_tolerance: N, root-solve tolerance on each window force (OpenSim: 4e-3).
        min_force_range: N; a muscle whose window force range is smaller is held at its
            lower bound (OpenSim: 1).
        exact_forces: refine the linearised excitations by the root solve (OpenSim does).
    """

    cmc_time_window: float = 0.010
    kp: float = 100.0
    kv: float = 20.0
    min_excitation: float = 0.0
    max_excitation: float = 1.0
    reserves: bool = True
    reserve_optimal_force: float = 1.0
    reserve_weight: float = 1.0
    force_tolerance: float = 4e-3
    min_force_range: float = 1.0
    exact_forces: bool = True

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if not self.cmc_time_window > 0:
            out.append(("cmc_time_window", f"must be > 0 s, got {self.cmc_time_window}"))
        for key in ("kp", "kv"):
            if not getattr(self, key) >= 0:
                out.append((key, "must be >= 0"))
        if not 0.0 <= self.min_excitation < self.max_excitation <= 1.0:
            out.append(("min_excitation", "needs 0 <= min_excitation < max_excitation <= 1"))
        for key in ("reserve_optimal_force", "reserve_weight", "force_tolerance", "min_force_range"):
            if not getattr(self, key) > 0:
                out.append((key, "must be > 0"))
        return out


class CMCInfeasible(RuntimeError):
    """The desired accelerations are out of the muscles' reach and reserves are off."""


@dataclass(frozen=True)
class WindowSolution:
    """One window's result (arrays in the controller's joint and muscle order).

    Attributes:
        excitation: held over the window, one per muscle.
        desired_acceleration: qdd* of the tracked joints (rad/s^2).
        reserve: reserve torques (N m) per tracked joint; zero when reachable.
        reachable: whether the muscles alone reach qdd* (window forces linear in u).
        force_lo, force_hi: window forces at the excitation bounds (N).
        force_target: forces the static optimisation chose (N).
        force: window forces of the returned excitations (N).
        force_error: largest |force - force_target| (N).
        qp_iterations: Newton iterations of the static optimisation.
    """

    excitation: np.ndarray
    desired_acceleration: np.ndarray
    reserve: np.ndarray
    reachable: bool
    force_lo: np.ndarray
    force_hi: np.ndarray
    force_target: np.ndarray
    force: np.ndarray
    force_error: float
    qp_iterations: int


class CMCModel:
    """The controller's own model of the arm: muscles, geometry and rigid-body dynamics.

    Built from ``context.nominal`` (an ``Arm26Spec``) and ``context.muscle_model``, never
    from the plant; the window is integrated in ``window_steps`` equal steps (the plant's).
    ``solve`` runs one CMC window from a full state.
    """

    def __init__(self, context: ControllerContext, params: CMCParams, window_steps: int):
        from arm_models.arm26 import ARM26_JOINTS, Arm26Spec, MomentArms, compile_arm

        from fes_bench.plant.build import muscle_model

        spec = context.nominal
        if not isinstance(spec, Arm26Spec):
            raise ValueError(f"controller 'cmc': context.nominal must be an Arm26Spec, got {type(spec).__name__}")
        if spec.actuation != "muscles":
            raise ValueError(f"controller 'cmc': context.nominal.actuation = {spec.actuation!r}; allowed: muscles")
        self.params = params
        self.muscles = muscle_model(context.muscle_model, spec, names=tuple(context.muscles))
        self.kind = int(self.muscles.kind)
        self.mparams = np.require(self.muscles.params, np.float64, ["C", "W"])
        self.arm = compile_arm(spec)
        self.data = mujoco.MjData(self.arm.model)
        self.free = tuple(self.arm.free_joints)
        unknown = [j for j in context.joints if j not in self.free]
        if unknown:
            raise ValueError(f"controller 'cmc': joints {unknown} are not free in the nominal model; free: {self.free}")
        self.joints = tuple(context.joints)
        if not 1 <= len(self.joints) <= 2:
            raise ValueError(f"controller 'cmc': tracks 1 or 2 joints (the feasibility test is planar), got {self.joints}")
        self.rows = np.array([self.free.index(j) for j in self.joints], dtype=np.int64)
        self.geometry = MomentArms(spec)
        self.full_q = np.array([float(spec.locked_joints.get(j, 0.0)) for j in ARM26_JOINTS])
        self.free_in_full = np.array([ARM26_JOINTS.index(j) for j in self.free], dtype=np.int64)
        self.qadr = np.array([self.arm.qpos_index[j] for j in self.free], dtype=np.int64)
        self.window = params.cmc_time_window
        nm = len(context.muscles)
        self.u_lo = np.full(nm, params.min_excitation)
        self.u_hi = np.full(nm, params.max_excitation)
        self.lmt = np.empty((window_steps, nm))
        self.vmt = np.empty((window_steps, nm))
        self.mass = np.empty((self.arm.model.nv, self.arm.model.nv))
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile) the kernels now, so that timing a run measures control, not numba."""
        nf, nm = len(self.free), self.u_lo.shape[0]
        lf = self.muscles.equilibrium(0.05, self.geometry.at(self.full_q)[0].copy()).fiber_length
        try:
            self.solve(np.zeros(nf), np.zeros(nf), np.full(nm, 0.05), lf, *(np.zeros(len(self.rows)),) * 4)
        except CMCInfeasible:
            pass

    def geometry_at(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """MTU lengths (m), lengthening speeds (m/s) and moment arms ``R`` (nm, nf) at a state."""
        full = self.full_q.copy()
        full[self.free_in_full] = q
        lengths, arms = self.geometry.at(full)
        r = arms[:, self.free_in_full]
        return lengths.copy(), -(r @ qd), r.copy()

    def end_dynamics(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M (nf, nf), tau_passive - bias (nf,))`` at a state of the free joints."""
        m, d = self.arm.model, self.data
        d.qpos[self.qadr] = q
        d.qvel[self.qadr] = qd
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, self.mass)
        return self.mass[np.ix_(self.qadr, self.qadr)], (d.qfrc_passive - d.qfrc_bias)[self.qadr]

    def solve(self, q: np.ndarray, qd: np.ndarray, activation: np.ndarray, fiber_length: np.ndarray,
              r: np.ndarray, rd: np.ndarray, rdd: np.ndarray, rdd_end: np.ndarray) -> WindowSolution:
        """One CMC window from the full state (free joints; rad, rad/s; activations, fiber
        lengths m) and the reference of the tracked joints (rad and its derivatives at ``t``;
        ``rdd_end`` at ``t + T``)."""
        p, rows, T = self.params, self.rows, self.window
        nm = activation.shape[0]
        qdd_star = desired_accelerations(q[rows], qd[rows], r, rd, rdd_end, p.kp, p.kv)
        q_end, qd_end = window_state(q, qd, rows, rd, rdd, T)
        l0, v0, _ = self.geometry_at(q, qd)
        l1, v1, R = self.geometry_at(q_end, qd_end)
        mass, generalized = self.end_dynamics(q_end, qd_end)
        u, x = np.empty(nm), np.empty(len(rows))
        forces = np.empty((4, nm))
        status, iterations, err = solve_window(
            self.kind, self.mparams, np.ascontiguousarray(activation, dtype=np.float64),
            np.ascontiguousarray(fiber_length, dtype=np.float64), l0, v0, l1, v1, T, self.lmt, self.vmt,
            mass, generalized, R, rows, qdd_star, self.u_lo, self.u_hi, p.reserve_optimal_force, p.reserve_weight,
            p.reserves, p.min_force_range, p.exact_forces, p.force_tolerance, u, x, forces)
        if status == UNREACHABLE:
            raise CMCInfeasible(
                f"controller 'cmc': the muscles cannot reach the desired accelerations {qdd_star} rad/s^2 over "
                "this window; set controller.params.reserves: true to add reserve actuators"
            )
        if status == QP_FAILED:
            raise CMCInfeasible(f"controller 'cmc': the static optimisation did not converge (qdd* = {qdd_star})")
        return WindowSolution(u, qdd_star, x * p.reserve_optimal_force, status == REACHABLE, forces[0].copy(),
                              forces[1].copy(), forces[2].copy(), forces[3].copy(), float(err), int(iterations))


def initial_activations(context: ControllerContext, params: CMCParams, q: np.ndarray, qd: np.ndarray,
                        qdd: np.ndarray) -> np.ndarray:
    """Activations of a static optimisation at the initial state, muscles in equilibrium.

    The steady-state version of a CMC window, to start a run where OpenSim's CMC starts from
    its own initial solution: ``min sum a^2`` s.t. the tracked accelerations equal ``qdd``
    (rad/s^2) with every fiber in equilibrium (``MuscleModel.equilibrium`` at the MTU speed of
    ``qd``), forces linear in ``a`` between the excitation bounds, then each activation
    bisected so that its equilibrium force is the chosen one. ``q``, ``qd``: free joints.
    """
    model = CMCModel(context, params, 1)
    nm = len(context.muscles)
    lmt, vmt, R = model.geometry_at(np.asarray(q, float), np.asarray(qd, float))
    lo = np.full(nm, params.min_excitation)
    hi = np.full(nm, params.max_excitation)
    f_lo = model.muscles.equilibrium(lo, lmt, vmt).tendon_force
    f_hi = model.muscles.equilibrium(hi, lmt, vmt).tendon_force
    slope = (f_hi - f_lo) / (hi - lo)
    mass, generalized = model.end_dynamics(q, qd)
    G = np.linalg.inv(mass)[model.rows]
    A = G @ (R.T * slope)
    b = np.asarray(qdd, float) - G @ (R.T @ (f_lo - slope * lo) + generalized)
    x = np.empty(nm)
    if not reachable(A, b, lo, hi, 1e-9) or least_squares_qp(A, b, np.ones(nm), lo, hi,
                                                              1e-9 * (1.0 + np.max(np.abs(b))), 100, x) < 0:
        raise ValueError(f"controller 'cmc': the muscles cannot hold the initial accelerations {qdd} rad/s^2")
    target = f_lo + slope * (x - lo)
    a_lo, a_hi = lo.copy(), hi.copy()
    for _ in range(60):  # bisection: the equilibrium force grows with the activation
        mid = 0.5 * (a_lo + a_hi)
        low = model.muscles.equilibrium(mid, lmt, vmt).tendon_force < target
        a_lo = np.where(low, mid, a_lo)
        a_hi = np.where(low, a_hi, mid)
    return 0.5 * (a_lo + a_hi)


def window_steps(sample_time: float, cmc_time_window: float, timestep: float) -> int:
    """Sub-steps of the window integration; checks window == period == multiple of the step."""
    if abs(sample_time - cmc_time_window) > 1e-9 * cmc_time_window:
        raise ValueError(
            f"controller 'cmc': params.cmc_time_window = {cmc_time_window} s must equal the controller "
            f"period 1/rate_hz = {sample_time} s (set rate_hz: {1.0 / cmc_time_window:g})"
        )
    n = int(round(cmc_time_window / timestep))
    if n < 1 or abs(n * timestep - cmc_time_window) > 1e-9 * cmc_time_window:
        raise ValueError(
            f"controller 'cmc': params.cmc_time_window = {cmc_time_window} s must be a whole number of "
            f"physics steps ({timestep} s)"
        )
    return n


@register_controller
class CMC(Controller):
    """OpenSim's Computed Muscle Control with the fast target (see the module docstring)."""

    name: ClassVar[str] = "cmc"
    description: ClassVar[str] = (
        "OpenSim's Computed Muscle Control: kp/kv desired accelerations, static optimisation of the "
        "window excitations through the muscles' dynamics"
    )
    observes: ClassVar[str] = OBSERVES_FULL_STATE
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle",)
    Params = CMCParams

    def __init__(self, params: CMCParams, context: ControllerContext):
        super().__init__(params, context)
        if context.command_kind != "muscle":
            raise ValueError("controller 'cmc': emits one excitation per muscle; remove controller.mapping")
        if context.timestep is None:
            raise ValueError("controller 'cmc': needs the physics step (context.timestep) to predict the plant")
        step = float(context.timestep)
        self.model = CMCModel(context, params, window_steps(context.sample_time, params.cmc_time_window, step))
        free = tuple(context.free_joints) if context.free_joints is not None else self.model.free
        if free != self.model.free:
            raise ValueError(f"controller 'cmc': context.free_joints {free} differ from the nominal model's {self.model.free}")
        self._rdd_prev: np.ndarray | None = None
        self.last: WindowSolution | None = None
        self._windows = 0
        self._unreachable = 0
        self._reserve_max = np.zeros(len(context.joints))
        self._reserve_sq = np.zeros(len(context.joints))
        self._force_error_max = 0.0

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        self._rdd_prev = None

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        if obs.q_all is None or obs.qdot_all is None or obs.activation is None or obs.fiber_length is None:
            raise ValueError("controller 'cmc' observes the full state; Observation.q_all/qdot_all/activation/"
                             "fiber_length are missing")
        rdd = np.asarray(ref.rddot, dtype=float)
        # qdd_ref(t + T), extrapolated from the last two samples (one window apart)
        rdd_end = rdd if self._rdd_prev is None else 2.0 * rdd - self._rdd_prev
        self._rdd_prev = rdd.copy()
        sol = self.model.solve(np.asarray(obs.q_all, float), np.asarray(obs.qdot_all, float), obs.activation,
                               obs.fiber_length, np.asarray(ref.r, float), np.asarray(ref.rdot, float), rdd, rdd_end)
        self.last = sol
        self._windows += 1
        self._unreachable += 0 if sol.reachable else 1
        self._reserve_max = np.maximum(self._reserve_max, np.abs(sol.reserve))
        self._reserve_sq += sol.reserve ** 2
        self._force_error_max = max(self._force_error_max, sol.force_error)
        return sol.excitation

    def internals(self) -> Mapping[str, float]:
        sol = self.last
        if sol is None:
            return {}
        out = {"reachable": float(sol.reachable), "force_error": sol.force_error}
        for i, j in enumerate(self.context.joints):
            out[f"desired_acceleration.{j}"] = float(sol.desired_acceleration[i])
            out[f"reserve.{j}"] = float(sol.reserve[i])
        for i, m in enumerate(self.context.muscles):  # predicted tendon force at the window's end
            out[f"predicted_force.{m}"] = float(sol.force[i])
        return out

    def metrics(self) -> Mapping[str, Any]:
        n = max(self._windows, 1)
        return {
            "windows": self._windows,
            "unreachable_windows": self._unreachable,
            "reserve_max_abs_nm": {j: float(self._reserve_max[i]) for i, j in enumerate(self.context.joints)},
            "reserve_rms_nm": {j: float(math.sqrt(self._reserve_sq[i] / n)) for i, j in enumerate(self.context.joints)},
            "max_force_error_n": self._force_error_max,
        }
