"""Optimal distribution of joint moments over muscles by the Generalized Reduced Gradient.

Section 2.3 of the dissertation: find muscle forces F (N) that minimise

    f(F) = 1/2 F' W1 F + 1/2 (F - F_prev)' W2 (F - F_prev)

subject to the joint moments ``A F = b`` (eq. 2.19, ``A = R(q)^T`` with OpenSim-signed moment
arms, joints x muscles) and ``F_min <= F <= F_max``. The reduced-gradient iteration of the
text: partition F into m basic and n - m non-basic forces (eq. 2.20) with B nonsingular and
the basic forces preferably strictly inside their bounds; eliminate the basics through
``delta_B = -B^{-1} N delta_N`` (eq. 2.21); the reduced gradient
``gamma_N = grad_N f - N' B^{-T} grad_B f`` (eq. 2.22); a direction that is zero for a
non-basic force at a bound the gradient pushes it against; the exact minimising step on the
quadratic, capped by the largest feasible step (eqs. 2.23-2.24). It stops when
``||Gamma_N|| = 0`` (the KKT conditions, to a tolerance), when ``||F_{k+1} - F_k|| < eps_F``,
or when no nonsingular B exists (rank-deficient moment arms). The step rule counts only
steps that no bound cut short: a short step ending on a newly active bound changes the
face and says nothing about convergence (taken literally, the rule stops warm-started
solves on such steps, 3-10 % above the optimum in closed loop).

Choices the text leaves open, made here:

* Direction. ``"steepest"`` is the text's ``Gamma_N = -gamma_N``; it converges linearly
  and slowly when the reduced Hessian is ill-conditioned (Arm26's moment arms differ by a
  factor of ten). ``"newton"`` (default) scales the same reduced gradient by the inverse
  reduced Hessian ``Z' (W1 + W2) Z`` over the free non-basic forces, the usual GRG choice
  (Abadie-Carpentier, Lasdon's GRG2 use quasi-Newton), which is exact on a quadratic: each
  iteration either reaches the optimum of the current face or adds a bound. The line
  search of eq. 2.23 is unchanged.
* Basis changes. When the step is cut by a basic force reaching its bound, that force
  leaves the basis and the non-basic force with the largest usable pivot enters.
* Phase 1. GRG needs a feasible start. The warm start is completed through the basic
  forces; when that violates a bound, a bounded-variable simplex minimises the summed
  moment error (artificial variables, Bland's rule). A positive minimum proves the moments
  infeasible; the solver then distributes the L1-nearest achievable moments optimally and
  reports ``status == "infeasible"`` with the moment residual.

The numerics are scalar loops compiled with numba (``muscles._jit.kernel``): a solve costs
a few microseconds, which the 1 kHz controller needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from muscles.jit import kernel

from fes_bench.controllers.linalg import solve_in_place

STATUS_OPTIMAL = 0
STATUS_STEP_TOLERANCE = 1
STATUS_MAX_ITERATIONS = 2
STATUS_NO_BASIS = 3
STATUS_INFEASIBLE = 4
_STATUS_BAD_INPUT = -1
STATUS_NAMES = ("optimal", "step_tolerance", "max_iterations", "no_basis", "infeasible")

DIRECTIONS = {"steepest": 0, "newton": 1}

# Relative tolerances (of the force and moment scales of the problem). Rounding in the
# 2 x 6 eliminations is ~1e-15 relative, so these are safely above it.
_FEASIBILITY_RTOL = 1e-10
_BOUND_RTOL = 1e-12
_PIVOT_RTOL = 1e-9
_MAX_PHASE1_PIVOTS = 200


# --------------------------------------------------------------------------- kernels
# Small dense algebra as plain loops (``linalg``): numba's BLAS/LAPACK wrappers cost a
# microsecond or more per call on these 2 x 2 to 6 x 6 systems, more than the arithmetic.
@kernel
def solve_small(mat: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with ``mat x = rhs`` (``linalg.solve_in_place`` on copies); NaN if singular."""
    k = rhs.shape[0]
    m = mat.copy()
    x = np.empty((k, 1))
    x[:, 0] = rhs
    if not solve_in_place(m, x):
        x[:, 0] = np.nan
    return x[:, 0]


@kernel
def _matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        acc = 0.0
        for j in range(a.shape[1]):
            acc += a[i, j] * x[j]
        out[i] = acc
    return out


@kernel
def _quadratic_cost(w1: np.ndarray, w2: np.ndarray, x: np.ndarray, f_prev: np.ndarray) -> float:
    """f(F) = 1/2 F' W1 F + 1/2 (F - F_prev)' W2 (F - F_prev)."""
    n = x.shape[0]
    c = 0.0
    for i in range(n):
        for j in range(n):
            c += x[i] * w1[i, j] * x[j] + (x[i] - f_prev[i]) * w2[i, j] * (x[j] - f_prev[j])
    return 0.5 * c


@kernel
def _interiority(x: float, lo: float, hi: float) -> float:
    """Distance to the nearer bound over the range (0 at a bound, 0.5 in the middle)."""
    rng = hi - lo
    if rng <= 0.0:
        return 0.0
    return max(0.0, min(x - lo, hi - x) / rng)


@kernel
def _select_basis(a: np.ndarray, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, basis: np.ndarray) -> bool:
    """Choose m basic columns giving a well-conditioned B, preferring interior forces.

    Gaussian elimination row by row; in each row the candidates are the columns whose
    pivot is at least 1e-3 of the row's largest, scored by interiority times pivot size.
    Returns False when the rows are (numerically) dependent: no nonsingular B exists.
    """
    m, n = a.shape
    work = a.copy()
    used = np.zeros(n, dtype=np.bool_)
    anorm = 0.0
    for k in range(m):
        for j in range(n):
            anorm = max(anorm, abs(a[k, j]))
    if anorm == 0.0:
        return False
    for k in range(m):
        rowmax = 0.0
        for j in range(n):
            if not used[j]:
                rowmax = max(rowmax, abs(work[k, j]))
        if rowmax <= _PIVOT_RTOL * anorm:
            return False
        best = -1
        best_score = -1.0
        for j in range(n):
            if used[j]:
                continue
            piv = abs(work[k, j]) / rowmax
            if piv < 1e-3:
                continue
            score = (_interiority(x[j], lo[j], hi[j]) + 1e-9) * piv
            if score > best_score:
                best_score = score
                best = j
        basis[k] = best
        used[best] = True
        for r in range(k + 1, m):
            fac = work[r, best] / work[k, best]
            for j in range(n):
                work[r, j] -= fac * work[k, j]
    return True


@kernel
def _basis_matrices(a: np.ndarray, basis: np.ndarray, is_basic: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, T = B^{-1} A) for the current basis (T's basic columns are unit vectors)."""
    m, n = a.shape
    bmat = np.empty((m, m))
    for k in range(m):
        for r in range(m):
            bmat[r, k] = a[r, basis[k]]
    t = np.empty((m, n))
    for j in range(n):
        col = solve_small(bmat, a[:, j].copy())
        for k in range(m):
            t[k, j] = col[k]
    for j in range(n):
        is_basic[j] = False
    for k in range(m):
        is_basic[basis[k]] = True
    return bmat, t


@kernel
def _complete_basics(
    a: np.ndarray, b: np.ndarray, x: np.ndarray, basis: np.ndarray, bmat: np.ndarray,
    lo: np.ndarray, hi: np.ndarray, btol: np.ndarray,
) -> bool:
    """Set x_B = B^{-1}(b - N x_N) (eq. 2.20); True if the basics are within their bounds."""
    m, n = a.shape
    rhs = b.copy()
    for j in range(n):
        basic = False
        for k in range(m):
            if basis[k] == j:
                basic = True
        if not basic:
            for r in range(m):
                rhs[r] -= a[r, j] * x[j]
    xb = solve_small(bmat, rhs)
    ok = True
    for k in range(m):
        j = basis[k]
        v = xb[k]
        if v < lo[j] - btol[j] or v > hi[j] + btol[j]:
            ok = False
        x[j] = min(max(v, lo[j]), hi[j])
    return ok


@kernel
def _phase1(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray, btol: np.ndarray) -> float:
    """Bounded-variable simplex minimising sum |b - A x| from x (modified in place).

    Two artificial variables per moment, ``y_k+`` and ``y_k-`` >= 0 with columns ``+e_k``
    and ``-e_k`` (so the residual may change sign on the way); the one matching the sign of
    the start residual is basic at ``|r_k|``. Real variables start non-basic at their
    (clipped) warm-start values, possibly interior. Bland's rule (lowest index enters and
    leaves) prevents cycling. Returns the minimum of the summed moment error (0 when the
    moments are feasible): the L1 distance to the achievable moments.
    """
    m, n = a.shape
    nv = n + 2 * m
    r = b - _matvec(a, x)
    sigma = np.empty(nv)  # column sign of each artificial (n + k: +e_k, n + m + k: -e_k)
    for k in range(m):
        sigma[n + k] = 1.0
        sigma[n + m + k] = -1.0
    val = np.zeros(nv)
    val[:n] = x
    basis = np.empty(m, dtype=np.int64)
    bmat = np.zeros((m, m))
    for k in range(m):
        basis[k] = n + k if r[k] >= 0.0 else n + m + k
        val[basis[k]] = abs(r[k])
        bmat[k, k] = sigma[basis[k]]
    dtol = 1e-12
    for _ in range(_MAX_PHASE1_PIVOTS):
        cb = np.zeros(m)
        for k in range(m):
            if basis[k] >= n:
                cb[k] = 1.0
        pi = solve_small(bmat.T.copy(), cb)
        enter = -1
        direction = 0.0
        for j in range(nv):
            basic = False
            for k in range(m):
                if basis[k] == j:
                    basic = True
            if basic:
                continue
            if j < n:
                if hi[j] - lo[j] <= btol[j]:
                    continue
                d = 0.0
                for k in range(m):
                    d -= pi[k] * a[k, j]
                at_lo = val[j] <= lo[j] + btol[j]
                at_hi = val[j] >= hi[j] - btol[j]
                if d < -dtol and not at_hi:
                    enter, direction = j, 1.0
                elif d > dtol and not at_lo:
                    enter, direction = j, -1.0
            else:
                k = (j - n) % m
                d = 1.0 - pi[k] * sigma[j]
                if d < -dtol:
                    enter, direction = j, 1.0
            if enter >= 0:
                break
        if enter < 0:
            break
        col = np.zeros(m)
        if enter < n:
            for k in range(m):
                col[k] = a[k, enter]
            own = hi[enter] - val[enter] if direction > 0.0 else val[enter] - lo[enter]
        else:
            col[(enter - n) % m] = sigma[enter]
            own = np.inf
        w = solve_small(bmat, col)
        t = own
        leave = -1
        leave_to_upper = False
        for k in range(m):
            rate = -direction * w[k]
            var = basis[k]
            if abs(rate) <= 1e-14:
                continue
            lower = lo[var] if var < n else 0.0
            upper = hi[var] if var < n else np.inf
            if rate < 0.0:
                lim = max(val[var] - lower, 0.0) / -rate
                to_upper = False
            else:
                if upper == np.inf:
                    continue
                lim = max(upper - val[var], 0.0) / rate
                to_upper = True
            if lim < t or (lim == t and leave >= 0 and var < basis[leave]):
                t = lim
                leave = k
                leave_to_upper = to_upper
        if t == np.inf:
            break  # cannot happen: the objective is bounded below by zero
        val[enter] += direction * t
        for k in range(m):
            val[basis[k]] -= direction * t * w[k]
        if leave >= 0:
            var = basis[leave]
            if var < n:
                val[var] = hi[var] if leave_to_upper else lo[var]
            else:
                val[var] = 0.0
            basis[leave] = enter
            for rr in range(m):
                bmat[rr, leave] = col[rr]
    resid = 0.0
    for j in range(n):
        x[j] = min(max(val[j], lo[j]), hi[j])
    rr2 = b - _matvec(a, x)
    for k in range(m):
        resid += abs(rr2[k])
    return resid


@kernel
def _newton_direction(
    t: np.ndarray, h: np.ndarray, gamma: np.ndarray, free: np.ndarray, is_basic: np.ndarray,
    basis: np.ndarray, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, btol: np.ndarray, out: np.ndarray,
) -> None:
    """Gamma_N = -(Z_J' H Z_J)^{-1} gamma_J over the free non-basic set J (others zero).

    Z_J's columns are the feasible directions of the free non-basic forces (unit in j,
    -T[:, j] on the basics). A force at a bound whose Newton component points out of the
    box is fixed and the direction recomputed, so the result is a descent direction.
    """
    m, n = t.shape
    for _ in range(n):
        idx = np.empty(n, dtype=np.int64)
        nf = 0
        for j in range(n):
            out[j] = 0.0
            if free[j]:
                idx[nf] = j
                nf += 1
        if nf == 0:
            return
        z = np.zeros((n, nf))
        for c in range(nf):
            j = idx[c]
            z[j, c] = 1.0
            for k in range(m):
                z[basis[k], c] = -t[k, j]
        hz = np.zeros((n, nf))
        for r in range(n):
            for c in range(nf):
                acc = 0.0
                for q in range(n):
                    acc += h[r, q] * z[q, c]
                hz[r, c] = acc
        hr = np.zeros((nf, nf))
        for r in range(nf):
            for c in range(nf):
                acc = 0.0
                for q in range(n):
                    acc += z[q, r] * hz[q, c]
                hr[r, c] = acc
        g = np.empty(nf)
        for c in range(nf):
            g[c] = -gamma[idx[c]]
        d = solve_small(hr, g)
        changed = False
        for c in range(nf):
            j = idx[c]
            if (d[c] < 0.0 and x[j] <= lo[j] + btol[j]) or (d[c] > 0.0 and x[j] >= hi[j] - btol[j]):
                free[j] = False
                changed = True
        if not changed:
            for c in range(nf):
                out[idx[c]] = d[c]
            return


@kernel
def grg_kernel(
    a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, w1: np.ndarray, w2: np.ndarray,
    f_prev: np.ndarray, f_start: np.ndarray, force_tolerance: float, max_iterations: int, direction: int,
) -> tuple[int, np.ndarray, int, np.ndarray, float]:
    """GRG on one problem: (status code, forces, iterations, achieved moments A F, cost)."""
    m, n = a.shape
    finite = 0.0
    for k in range(m):
        finite += b[k]
        for j in range(n):
            finite += a[k, j]
    for j in range(n):
        finite += f_start[j] + f_prev[j] + lo[j] + hi[j]
        if lo[j] > hi[j]:
            finite = np.nan
    if not math.isfinite(finite):
        return _STATUS_BAD_INPUT, f_start.copy(), 0, b.copy(), np.nan
    h = w1 + w2
    fscale = 1.0
    for j in range(n):
        fscale = max(fscale, abs(lo[j]), abs(hi[j]))
    btol = np.empty(n)
    for j in range(n):
        btol[j] = _BOUND_RTOL * fscale
    mscale = 0.0
    for k in range(m):
        row = 0.0
        for j in range(n):
            row += abs(a[k, j]) * max(abs(lo[j]), abs(hi[j]))
        mscale = max(mscale, row, abs(b[k]))
    gtol = 1e-10 * fscale * max(1.0, np.abs(h).max())

    x = np.empty(n)
    for j in range(n):
        x[j] = min(max(f_start[j], lo[j]), hi[j])
    basis = np.empty(m, dtype=np.int64)
    is_basic = np.zeros(n, dtype=np.bool_)
    if not _select_basis(a, x, lo, hi, basis):
        return STATUS_NO_BASIS, x, 0, _matvec(a, x), _quadratic_cost(w1, w2, x, f_prev)
    bmat, t = _basis_matrices(a, basis, is_basic)
    infeasible = False
    target = b.copy()
    if not _complete_basics(a, target, x, basis, bmat, lo, hi, btol):
        for j in range(n):
            x[j] = min(max(f_start[j], lo[j]), hi[j])
        resid = _phase1(a, target, lo, hi, x, btol)
        if resid > _FEASIBILITY_RTOL * max(mscale, 1e-300):
            infeasible = True
            target = _matvec(a, x)
        if not _select_basis(a, x, lo, hi, basis):
            return STATUS_NO_BASIS, x, 0, _matvec(a, x), _quadratic_cost(w1, w2, x, f_prev)
        bmat, t = _basis_matrices(a, basis, is_basic)
        _complete_basics(a, target, x, basis, bmat, lo, hi, btol)

    status = STATUS_MAX_ITERATIONS
    it = 0
    free = np.empty(n, dtype=np.bool_)
    gam_n = np.zeros(n)
    step_dir = np.zeros(n)
    grad = np.empty(n)
    stalled = 0
    while it < max_iterations:
        for j in range(n):
            acc = 0.0
            for q in range(n):
                acc += w1[j, q] * x[q] + w2[j, q] * (x[q] - f_prev[q])
            grad[j] = acc
        gb = np.empty(m)
        for k in range(m):
            gb[k] = grad[basis[k]]
        # gamma_N = grad_N - N' B^{-T} grad_B = grad_N - T_N' grad_B  (eq. 2.22)
        gnorm = 0.0
        for j in range(n):
            gam_n[j] = 0.0
            free[j] = False
            if is_basic[j]:
                continue
            gj = grad[j]
            for k in range(m):
                gj -= t[k, j] * gb[k]
            blocked = (x[j] <= lo[j] + btol[j] and gj > 0.0) or (x[j] >= hi[j] - btol[j] and gj < 0.0)
            if hi[j] - lo[j] <= btol[j]:
                blocked = True
            if not blocked:
                free[j] = True
                gam_n[j] = gj
                gnorm = max(gnorm, abs(gj))
        if gnorm <= gtol:
            status = STATUS_OPTIMAL
            break
        if direction == 1:
            _newton_direction(t, h, gam_n, free, is_basic, basis, x, lo, hi, btol, step_dir)
        else:
            for j in range(n):
                step_dir[j] = -gam_n[j] if free[j] else 0.0
        # Gamma_B = -T_N Gamma_N (eq. 2.21)
        for k in range(m):
            s = 0.0
            for j in range(n):
                if not is_basic[j]:
                    s += t[k, j] * step_dir[j]
            step_dir[basis[k]] = -s
        slope = 0.0
        for j in range(n):
            slope += grad[j] * step_dir[j]
        if slope >= 0.0:
            status = STATUS_OPTIMAL  # no descent left at rounding level
            break
        curv = 0.0
        for j in range(n):
            for q in range(n):
                curv += step_dir[j] * h[j, q] * step_dir[q]
        alpha = -slope / curv if curv > 0.0 else np.inf
        # largest feasible step (eq. 2.24) and the force that limits it
        block = -1
        for j in range(n):
            dj = step_dir[j]
            if dj > 0.0:
                lim = max(hi[j] - x[j], 0.0) / dj
            elif dj < 0.0:
                lim = max(x[j] - lo[j], 0.0) / -dj
            else:
                continue
            if lim < alpha:
                alpha = lim
                block = j
        if alpha == np.inf:
            status = STATUS_OPTIMAL  # unbounded descent cannot occur with W1 > 0
            break
        step = 0.0
        for j in range(n):
            dx = alpha * step_dir[j]
            x[j] += dx
            step += dx * dx
        step = math.sqrt(step)
        if block >= 0:
            x[block] = hi[block] if step_dir[block] > 0.0 else lo[block]
        if block >= 0 and is_basic[block]:
            # the basic force at its bound leaves; the best usable non-basic enters
            k_out = 0
            for k in range(m):
                if basis[k] == block:
                    k_out = k
            tmax = 0.0
            for j in range(n):
                if not is_basic[j]:
                    tmax = max(tmax, abs(t[k_out, j]))
            enter = -1
            best = -1.0
            for j in range(n):
                if is_basic[j] or abs(t[k_out, j]) < 1e-3 * tmax or tmax == 0.0:
                    continue
                score = (_interiority(x[j], lo[j], hi[j]) + 1e-9) * abs(t[k_out, j]) / tmax
                if score > best:
                    best = score
                    enter = j
            if enter < 0:
                status = STATUS_NO_BASIS
                it += 1
                break
            basis[k_out] = enter
            bmat, t = _basis_matrices(a, basis, is_basic)
            _complete_basics(a, target, x, basis, bmat, lo, hi, btol)
        it += 1
        # Degenerate pivots (zero steps) at a vertex: give up after n in a row.
        stalled = stalled + 1 if step <= btol[0] else 0
        if stalled > n:
            status = STATUS_OPTIMAL if gnorm <= 1e3 * gtol else STATUS_MAX_ITERATIONS
            break
        # ||F_{k+1} - F_k|| < eps_F, for a step no bound cut short: a short step that
        # activates a bound (or pivots) changes the face, not a sign of convergence.
        if step < force_tolerance and block < 0:
            status = STATUS_STEP_TOLERANCE
            break
    if infeasible:
        status = STATUS_INFEASIBLE
    return status, x, it, _matvec(a, x), _quadratic_cost(w1, w2, x, f_prev)


# --------------------------------------------------------------------------- Python API
@dataclass(frozen=True, eq=False)
class GrgResult:
    """Outcome of one force distribution.

    Attributes:
        status: ``"optimal"`` (reduced gradient zero), ``"step_tolerance"``
            (``||F_{k+1} - F_k|| < eps_F``), ``"max_iterations"``, ``"no_basis"`` (no
            nonsingular B: rank-deficient moment arms), or ``"infeasible"`` (the moments
            are outside what the muscles can produce; ``forces`` then distribute the
            L1-nearest achievable moments optimally).
        forces: muscle forces (N), always within the bounds.
        iterations: reduced-gradient iterations (line searches).
        cost: f(forces).
        moment_residual: ``A forces - b`` (N m); zero to rounding unless infeasible.
    """

    status: str
    forces: np.ndarray
    iterations: int
    cost: float
    moment_residual: np.ndarray

    @property
    def success(self) -> bool:
        return self.status in ("optimal", "step_tolerance")


def _weight_matrix(w: ArrayLike, n: int, name: str) -> np.ndarray:
    arr = np.asarray(w, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.ndim == 1:
        if arr.shape != (n,):
            raise ValueError(f"GRG: {name!r} has {arr.shape[0]} diagonal entries, expected {n} (one per muscle)")
        arr = np.diag(arr)
    if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
        raise ValueError(f"GRG: {name!r} must be a scalar, {n} diagonal entries or an {n}x{n} finite matrix")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"GRG: {name!r} must be symmetric")
    return np.ascontiguousarray(arr)


@dataclass(frozen=True, eq=False)
class ForceDistribution:
    """Settings of the optimal force distribution (section 2.3), validated once.

    Attributes:
        f_min, f_max: force bounds (N), one per muscle (the text: F_i^min, F_i^max = F0).
        w1: weight of the force magnitude (W1 > 0), n x n.
        w2: weight of the change from the previous solution (W2 >= 0), n x n.
        force_tolerance: eps_F (N) of the step stopping rule (the text: 1 N).
        max_iterations: iteration cap.
        direction: ``"newton"`` or ``"steepest"`` (see the module docstring).
    """

    f_min: np.ndarray
    f_max: np.ndarray
    w1: np.ndarray
    w2: np.ndarray
    force_tolerance: float = 1.0
    max_iterations: int = 50
    direction: Literal["newton", "steepest"] = "newton"

    @classmethod
    def create(
        cls, f_min: ArrayLike, f_max: ArrayLike, w1: ArrayLike = 1.0, w2: ArrayLike = 1.0,
        force_tolerance: float = 1.0, max_iterations: int = 50, direction: str = "newton",
    ) -> "ForceDistribution":
        lo = np.ascontiguousarray(np.asarray(f_min, dtype=float).ravel())
        hi = np.ascontiguousarray(np.asarray(f_max, dtype=float).ravel())
        if lo.shape != hi.shape:
            raise ValueError(f"GRG: 'f_min' has {lo.size} entries and 'f_max' {hi.size}; need one per muscle each")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo > hi):
            raise ValueError("GRG: force bounds must be finite with f_min <= f_max")
        n = lo.size
        m1 = _weight_matrix(w1, n, "w1")
        m2 = _weight_matrix(w2, n, "w2")
        try:
            np.linalg.cholesky(m1)
        except np.linalg.LinAlgError:
            raise ValueError("GRG: 'w1' must be positive definite (W1 > 0, section 2.3)") from None
        if np.linalg.eigvalsh(m2).min() < -1e-12 * max(1.0, np.abs(m2).max()):
            raise ValueError("GRG: 'w2' must be positive semi-definite")
        if not force_tolerance > 0.0:
            raise ValueError(f"GRG: 'force_tolerance' = {force_tolerance!r} must be > 0 (N)")
        if int(max_iterations) < 1:
            raise ValueError(f"GRG: 'max_iterations' = {max_iterations!r} must be >= 1")
        if direction not in DIRECTIONS:
            raise ValueError(f"GRG: 'direction' = {direction!r}; allowed: {', '.join(DIRECTIONS)}")
        return cls(lo, hi, m1, m2, float(force_tolerance), int(max_iterations), direction)  # type: ignore[arg-type]

    @property
    def n_muscles(self) -> int:
        return self.f_min.size

    def cost(self, forces: np.ndarray, f_prev: np.ndarray) -> float:
        """f(F) of section 2.3."""
        return float(_quadratic_cost(self.w1, self.w2, np.asarray(forces, dtype=float), np.asarray(f_prev, dtype=float)))

    def solve(
        self, a: ArrayLike, moments: ArrayLike, f_prev: ArrayLike | None = None, f_start: ArrayLike | None = None,
        f_min: ArrayLike | None = None, f_max: ArrayLike | None = None,
    ) -> GrgResult:
        """Distribute ``moments`` (m,) N m over the muscles with moment-arm matrix ``a`` (m, n).

        ``f_prev`` is F(t - dt) of the cost (zeros if None); ``f_start`` the warm start
        (``f_prev`` if None); ``f_min``/``f_max`` replace the bounds for this solve
        (state-dependent bounds).
        """
        n = self.f_min.shape[0]
        a = np.ascontiguousarray(a, dtype=float)
        b = np.ascontiguousarray(moments, dtype=float)
        if a.ndim != 2 or a.shape[1] != n or b.shape != (a.shape[0],) or a.shape[0] > n:
            raise ValueError(
                f"GRG: moment-arm matrix {a.shape} and moments {b.shape} do not fit; expected (m, {n}) and (m,), m <= {n}"
            )
        prev = np.zeros(n) if f_prev is None else np.ascontiguousarray(f_prev, dtype=float)
        start = prev if f_start is None else np.ascontiguousarray(f_start, dtype=float)
        lo = self.f_min if f_min is None else np.ascontiguousarray(f_min, dtype=float)
        hi = self.f_max if f_max is None else np.ascontiguousarray(f_max, dtype=float)
        if prev.shape != (n,) or start.shape != (n,) or lo.shape != (n,) or hi.shape != (n,):
            raise ValueError(f"GRG: 'f_prev', 'f_start', 'f_min' and 'f_max' need {n} entries (one per muscle)")
        code, forces, iterations, achieved, cost = grg_kernel(
            a, b, lo, hi, self.w1, self.w2, prev, start,
            self.force_tolerance, self.max_iterations, DIRECTIONS[self.direction],
        )
        if code == _STATUS_BAD_INPUT:
            raise ValueError("GRG: moment arms, moments, forces and bounds must be finite, with f_min <= f_max")
        return GrgResult(STATUS_NAMES[code], forces, int(iterations), float(cost), achieved - b)
