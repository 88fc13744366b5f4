"""Joint torques to muscle excitations through the muscles' moment arms (static, least effort).

A joint-space controller commands torques; the muscles that make them cross one or two joints
(Arm26's BIClong, BICshort and TRIlong span the shoulder and the elbow). Here the torque ``tau``
(2,) N m is distributed to the excitations ``e`` (M,) that produce it in the static model with
the least effort (the GRG's criterion for the ASMC, ``docs/asmc.md``, without its dynamics):

    minimise 1/2 |e|^2  subject to  A e = tau,  e >= 0,                               (1)

where ``A`` (2, M) is the static torque per unit activation, ``A[k, m] = r_km (F_m(1) - F_m(0))``:
moment arm ``r_km`` (m, OpenSim's sign) times the tendon force the muscle gains from activation
0 to 1 in isometric static equilibrium at the current MTU length (N). A torque about one joint
thus comes with whatever biarticular pairs cancel its side effect on the other joint.

(1) is solved through its dual: the KKT conditions give ``e = max(0, A^T lam)`` for the
multiplier ``lam`` (2,) that solves ``A max(0, A^T lam) = tau``, a piecewise-linear monotone
equation: the gradient of the dual objective, which Newton's method with a line search minimises
(exact once the active set is right: a few iterations, one from a warm start). The solution is positively homogeneous and piecewise linear in
``tau``, and ``A e = tau`` holds exactly whenever ``tau`` lies in the cone the muscles can
produce (``distribute_torque`` reports the residual otherwise).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from muscles.jit import kernel
from muscles.models import Thelen2003Muscle
from muscles.thelen2003 import Thelen2003Properties, equilibrium, tendon_force


def activation_force_gain(props: Sequence[Thelen2003Properties], lengths: np.ndarray) -> np.ndarray:
    """Tendon force gained from activation 0 to 1 (N), per muscle, at MTU lengths ``lengths`` (m).

    Static (``v_MT = 0``) Thelen 2003 equilibrium of each muscle at the two activations
    (``muscles.thelen2003.equilibrium``); the passive force cancels in the difference.
    """
    out = np.empty(len(props))
    for m, (p, lmt) in enumerate(zip(props, lengths)):
        row = np.asarray(Thelen2003Muscle.pack(p), dtype=float)
        forces = []
        for a in (1.0, 0.0):
            lf = equilibrium(row, a, float(lmt), 0.0)
            if not math.isfinite(lf):
                raise ValueError(f"torque distribution: no static equilibrium for muscle {p.name!r} "
                                 f"at MTU length {lmt:.4g} m, activation {a}")
            forces.append(tendon_force(row, a, lf, float(lmt), 0.0))
        out[m] = forces[0] - forces[1]
    return out


def static_torque_matrix(moment_arms: np.ndarray, force_gain: np.ndarray) -> np.ndarray:
    """``A`` (J, M) of (1): moment arms (M, J) m times the force gains (M,) N, in N m per unit
    activation."""
    return np.ascontiguousarray((np.asarray(moment_arms, dtype=float) * np.asarray(force_gain, dtype=float)[:, None]).T)


@kernel
def distribute_torque_kernel(a, tau, lam, e, max_iterations):
    """Compiled core of ``distribute_torque``: ``lam`` (J,) warm start, updated in place; ``e``
    (M,) receives the excitations. Returns the residual ``|A e - tau|`` (N m).

    Newton's method on the dual of (1), ``min_lam phi(lam) = 1/2 |max(0, A^T lam)|^2 - tau . lam``
    (convex, piecewise quadratic; gradient ``A e - tau``, Hessian ``A_act A_act^T`` over the
    active muscles, regularised by ``1e-9 tr(A A^T) / J``), with a backtracking (Armijo) line
    search on ``phi``: it converges from any start when the muscles' torques positively span
    the joints' space, exactly once the active set is right.
    """
    j, m = a.shape
    tnorm = 0.0
    for k in range(j):
        tnorm += tau[k] * tau[k]
    tnorm = math.sqrt(tnorm)
    if tnorm == 0.0:
        lam[:] = 0.0
        e[:] = 0.0
        return 0.0
    gram = a @ a.T
    scale = 0.0
    for k in range(j):
        scale += gram[k, k]
    scale /= j
    lnorm = 0.0
    for k in range(j):
        lnorm += abs(lam[k])
    if lnorm == 0.0:
        # start on the unconstrained least-norm solution's multiplier (all muscles active)
        lam[:] = np.linalg.solve(gram, tau)
    r = np.empty(j)
    phi = _evaluate(a, tau, lam, e, r)
    lam_new = np.empty(j)
    e_new = np.empty(m)
    r_new = np.empty(j)
    jac = np.empty((j, j))
    for _ in range(max_iterations):
        res = 0.0
        for k in range(j):
            res += r[k] * r[k]
        if math.sqrt(res) <= 1e-12 * (1.0 + tnorm):
            break
        for p in range(j):
            for q in range(j):
                acc = 1e-9 * scale if p == q else 0.0
                for i in range(m):
                    if e[i] > 0.0:
                        acc += a[p, i] * a[q, i]
                jac[p, q] = acc
        step = np.linalg.solve(jac, -r)
        slope = 0.0
        for k in range(j):
            slope += r[k] * step[k]
        t = 1.0
        improved = False
        for _halving in range(60):
            for k in range(j):
                lam_new[k] = lam[k] + t * step[k]
            phi_new = _evaluate(a, tau, lam_new, e_new, r_new)
            if phi_new <= phi + 1e-4 * t * slope:
                improved = True
                break
            t *= 0.5
        if not improved:
            break
        lam[:] = lam_new
        e[:] = e_new
        r[:] = r_new
        phi = phi_new
    out = 0.0
    for k in range(j):
        out += r[k] * r[k]
    return math.sqrt(out)


@kernel
def _evaluate(a, tau, lam, e, r):
    """``e = max(0, A^T lam)`` and ``r = A e - tau`` in place; returns the dual objective
    ``1/2 |e|^2 - tau . lam``."""
    j, m = a.shape
    phi = 0.0
    for i in range(m):
        acc = 0.0
        for k in range(j):
            acc += a[k, i] * lam[k]
        e[i] = acc if acc > 0.0 else 0.0
        phi += 0.5 * e[i] * e[i]
    for k in range(j):
        acc = -tau[k]
        for i in range(m):
            acc += a[k, i] * e[i]
        r[k] = acc
        phi -= tau[k] * lam[k]
    return phi


def distribute_torque(a: np.ndarray, tau: np.ndarray, *, lam0: np.ndarray | None = None,
                      max_iterations: int = 20) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-effort non-negative excitations for the joint torques ``tau`` (J,) N m, (1).

    ``a`` (J, M) the static torque matrix (N m per unit activation), ``lam0`` (J,) a warm start
    (the previous call's multiplier; zeros or ``None``: start on the unconstrained least-norm
    solution). Returns ``(e (M,), lam (J,), residual)``: the excitations (>= 0; not clipped to 1,
    the caller saturates), the multiplier and ``|A e - tau|`` (N m), 0 up to rounding when
    ``tau`` is producible. Semismooth Newton on ``A max(0, A^T lam) = tau``; a step that does not
    reduce the residual is halved (``distribute_torque_kernel``).
    """
    a = np.ascontiguousarray(a, dtype=float)
    tau = np.ascontiguousarray(tau, dtype=float)
    if a.ndim != 2 or tau.shape != (a.shape[0],):
        raise ValueError(f"distribute_torque: A must be (J, M) and tau (J,), got {a.shape} and {tau.shape}")
    lam = np.zeros(a.shape[0]) if lam0 is None else np.array(lam0, dtype=float)
    e = np.zeros(a.shape[1])
    res = distribute_torque_kernel(a, tau, lam, e, int(max_iterations))
    return e, lam, float(res)


def least_effort_line(a: np.ndarray, *, step_deg: float = 1.0, tolerance: float = 1e-6) -> tuple[float, float]:
    """The torque line along which the commands of ``a`` (2, M) make a sinusoidal torque most
    cheaply: ``(theta, effort)``, ``theta`` (deg, in [0, 180), ``step_deg`` apart) the line's
    direction ``d = (cos theta, sin theta)`` in the two joints' torque plane and ``effort`` the
    command norm per N m its worse direction needs, ``max(|e(d)|, |e(-d)|)`` from
    ``distribute_torque``. A sinusoidal torque on a line needs both of its directions; a direction
    the commands cannot make (residual above ``tolerance`` N m per N m) costs infinitely much, so
    ``effort`` is ``inf`` (and ``theta`` nan) when no line has both: the commands' torques then
    lie within less than a half-plane. Used to choose ``arm_canceller``'s ``cancel_direction_deg``
    behind electrodes (``docs/arm_canceller.md``, "Through the stimulator")."""
    a = np.ascontiguousarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != 2:
        raise ValueError(f"least_effort_line: A must be (2, M), got {a.shape}")
    best = (math.inf, math.nan)
    for theta in np.arange(0.0, 180.0, step_deg):
        d = np.array([math.cos(math.radians(theta)), math.sin(math.radians(theta))])
        worst = 0.0
        for sign in (1.0, -1.0):
            e, _, residual = distribute_torque(a, sign * d)
            worst = max(worst, math.inf if residual > tolerance else float(np.linalg.norm(e)))
        if worst < best[0]:
            best = (worst, float(theta))
    return best[1], best[0]
