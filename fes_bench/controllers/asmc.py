"""Adaptive sliding-mode control (ASMC) of the arm, and its full muscle chain.

Dissertation section 2.2.2, Theorem 2.2.1, in the implementable form of Remark 2.2.1:

    s = de + C e,   e = q - r                                             (2.4)
    u = -(g_n + S K_hat D_u)^{-1} (f_n - r'' + C de + S k_hat)            (2.17)
    dk_hat/dt = Proj(k_hat, P_alpha |s|),  dK_hat/dt = Proj(K_hat, P_beta |s| |u|')   (2.11)

for ``q'' = f(q, q') + g(q) u + d`` (eq. 2.2), with the nominal ``f_n``, ``g_n`` of the
two-link model (``two_link``, eq. 2.1). ``S = diag(sat(s_i / Phi_i))`` replaces
``sgn(s)`` (Remark 2.2.1) and ``D_u = diag(sgn(u_prev))`` uses the previous command for
``sgn(u)``. Readings of the text:

* eq. 2.13 weights the gain errors by ``P_alpha^{-1}``, ``P_beta^{-1}``, so P_alpha and
  P_beta are the adaptation rates. Section 2.5's "alpha = 0.5, beta = 0.02" are the
  inverses of the captions' "P_alpha = 2, beta = 50" (Figs. 2.6-2.7): the rates are 2 and
  50. Section 2.2.3 uses 100 and 100.
* ``eps = 1 deg`` is quoted as an angle and section 2.5 calls it "the error boundary",
  while s is a rate. It is read as the tracking-error bound of the boundary layer
  (Slotine and Li 1991, sec. 7.2: ``|s| <= Phi`` implies ``|e| <= Phi / C`` in steady
  state), so the layer on s is ``Phi_i = C_i eps`` (rad/s).
* C and the gain vectors of the text are in its order ``x = (elbow, shoulder)``; here they
  are given per joint name, so section 2.5's ``C = diag(3, 11)`` is
  ``{r_elbow_flex: 3, r_shoulder_elev: 11}`` (and ``diag(4, 40)`` elbow 4, shoulder 40).
* Adaptation stops inside the boundary layer (``|s_i|`` replaced by
  ``max(|s_i| - Phi_i, 0)``, Slotine and Li 1991, sec. 7.4): with a boundary layer s does
  not reach zero, and adapting on ``|s|`` would drive every gain to its upper bound.
  ``dead_zone: false`` restores the literal law.
* Proj is the projection onto the box ``[k_min, k_max]`` (and likewise for K_hat); the
  gains are integrated by explicit Euler over the sample, which with a box is a clip.
  The text gives no bounds. Inside the boundary layer the switching term is a gain
  ``k_hat/Phi`` on s, which a sampled loop (period dt) resolves only while
  ``k_hat dt / Phi < 1`` (2 is the stability limit, beyond it s chatters at the sample
  rate). The wrappers' default ``k_max`` is therefore ``Phi/dt`` (122 rad/s^2 for C = 7,
  eps = 1 deg at 1 kHz).
* Eq. 2.10 is implicit in |u| and has a solution only while K_hat is small against the
  control gain g_n (scalar: ``g u - K|u| = -v`` has none for K > g, v < 0). The sign
  pattern predicted from u_prev is checked against the solution, corrected once, and if
  still inconsistent (or ``g_n + S K_hat D_u`` singular) the K_hat term is dropped for
  the sample (flagged ``fallback``). The default bound ``big_k_max`` = 0.5 keeps K_hat
  below the smallest singular value of the nominal g_n (1.8 (rad/s^2)/(N m) for Table
  2.1); the text's claim that K_hat handles a singular g_n is not used.

Two additions, off by default (``disturbance_bandwidth: 0``, ``reaching_rate: 0``: the text's
law bit for bit), in
``u = -(g_n + S K_hat D_u)^{-1} (f_n + d_hat - r'' + q s + C de + S k_hat)``:

* an equivalent-control estimate ``d_hat`` of the disturbance (``disturbance_update``). Inside
  a boundary layer the switching term is a gain ``(k_hat + K_hat |u|) / Phi`` on s; holding a
  thin layer (Fig. 2.7's 0.1 deg) against the nominal-arm mismatch needs more gain than the
  muscle chain follows, while the mismatch itself varies slowly. ``d_hat`` takes over its
  slow part.
* a proportional reaching term ``q s`` (Gao and Hung 1993, "constant plus proportional rate"
  reaching, ``ds/dt = -q s - k sat(s/Phi)`` on the nominal model): outside the layer the text's
  law reaches at the rate of the switching term alone, which a thin layer keeps small; ``q s``
  reaches from a large error in ``~1/q`` while adding only q (<< ``k_hat/Phi``) to the gain in
  the layer. ``reaching_max`` bounds ``|q s|`` (a constant reaching rate far from the layer),
  so that a large initial error does not ask the muscles for moments they cannot give.

Controllers (registered on import):

* ``"asmc_torque"``: the joint moments (N m) of eq. 2.17 for a torque-driven arm; command
  kind ``"joint"`` with one entry per controlled joint, in newton-metres (not the
  normalised [-1, 1] virtual commands of other joint-kind controllers). One sample is
  ``torque_period`` over a state vector, called by ``compute`` and, through ``compiled_step``
  (``asmc_torque_kernel``), by the runner's compiled loop.
* ``"asmc"``: the full chain of section 2.4.2 to six muscle excitations: ASMC moments,
  GRG force distribution (``grg``), backstepping levels 2-3 (``backstepping``) with the
  controller's own nominal Thelen muscles. Observes the full state. When the GRG reports
  the moments infeasible the adaptive gains are held for that sample (anti-windup, not in
  the text: k_hat would otherwise grow on an error the muscles cannot remove). One sample
  runs as a single compiled call (``chain_period`` around ``chain_kernel``) of the same kernels
  as ``asmc_step``, ``ForceDistribution.solve`` and ``BacksteppingLaw.step``, over a state
  vector. ``compute`` calls it with the nominal geometry from ``MomentArms.at``; through
  ``compiled_step`` the runner's compiled loop calls ``asmc_chain_kernel``, which evaluates the
  same geometry with MuJoCo's C functions (``fes_bench.plant.moment_arms``) and then
  ``chain_period``: the two paths give identical results bit for bit.

Both controllers also drive an arm with one of the two joints locked
(``context.locked_joints``, e.g. the shoulder of the elbow protocols): the ASMC then
runs on the free joint's row of eq. 2.1 with the locked angle fixed (``two_link.
reduced_drift_and_gain``), and the GRG distributes that one moment.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Literal, Mapping, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from arm_models.arm26 import MomentArms
from muscles import Thelen2003Properties
from muscles.jit import kernel

from fes_bench.controllers.backstepping import (
    BacksteppingLaw,
    BacksteppingState,
    backstepping_kernel,
    fiber_length_from_force,
    isometric_force_range,
)
from fes_bench.controllers.base import (
    OBSERVES_FULL_STATE,
    CompiledStep,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    full_state_layout,
    register_controller,
)
from fes_bench.controllers.grg import DIRECTIONS, STATUS_INFEASIBLE, STATUS_NAMES, ForceDistribution, grg_kernel, solve_small
from fes_bench.protocol.schema import to_plain
from fes_bench.controllers.two_link import TABLE_2_1_NOMINAL, TABLE_2_1_PHYSICAL, TwoLinkParameters, _reduced_drift_and_gain
from fes_bench.plant.moment_arms import moment_arm_arguments, moment_arms_kernel

DEG = math.pi / 180.0
#: Where the chain's nominal muscles take their fiber lengths from: the measured fiber
#: lengths (the text's full state), or the nominal fiber lengths that carry the measured
#: tendon forces (``backstepping.fiber_length_from_force``; the same on a Thelen plant).
FIBER_STATES = ("measured", "tendon_force")
#: Default bound of the equivalent-control estimate |d_hat| (rad/s^2): half the gravitational
#: acceleration of Table 2.1's nominal forearm about the elbow (m1 g l_AB / (I1 + m1 l_AB^2) = 41).
DEFAULT_DISTURBANCE_MAX = 20.0


# --------------------------------------------------------------------------- the law
@dataclass(frozen=True, eq=False)
class AsmcGains:
    """Gains of Theorem 2.2.1 for n joints (SI units; arrays in the model's joint order).

    Attributes:
        c: diagonal of C (1/s).
        p_alpha: diagonal of P_alpha, adaptation rate of k_hat (1/s^2).
        p_beta: diagonal of P_beta, adaptation rate of K_hat (row i scales joint i's row).
        error_boundary: eps (rad), the tracking-error bound; the layer on s is
            ``boundary_layer = c * eps`` (rad/s).
        k_min, k_max: projection box of k_hat (rad/s^2), (n,).
        big_k_min, big_k_max: projection box of K_hat ((rad/s^2)/(N m)), (n, n).
        disturbance_bandwidth: omega_d (1/s), bandwidth of the equivalent-control estimate
            d_hat (``disturbance_update``); 0, the default, is the text's law.
        disturbance_max: bound of |d_hat| (rad/s^2), (n,).
        reaching_rate: q (1/s), a proportional reaching term ``- q s`` (Gao and Hung 1993);
            0, the default, is the text's law.
        reaching_max: bound of ``|q s|`` (rad/s^2), (n,); inf (the default) leaves it unbounded.
        dead_zone: adapt only outside the boundary layer.
    """

    c: np.ndarray
    p_alpha: np.ndarray
    p_beta: np.ndarray
    error_boundary: np.ndarray
    k_min: np.ndarray
    k_max: np.ndarray
    big_k_min: np.ndarray
    big_k_max: np.ndarray
    disturbance_bandwidth: np.ndarray
    disturbance_max: np.ndarray
    reaching_rate: np.ndarray
    reaching_max: np.ndarray
    dead_zone: bool = True
    #: (n, 10) columns c, Phi, p_alpha, p_beta, k_min, k_max, omega_d, d_max, q, max |q s| for the
    #: compiled law.
    packed: np.ndarray = field(init=False, repr=False)

    @classmethod
    def create(
        cls, n: int, c: ArrayLike, p_alpha: ArrayLike, p_beta: ArrayLike, error_boundary: ArrayLike,
        k_max: ArrayLike = 50.0, big_k_max: ArrayLike = 0.5, k_min: ArrayLike = 0.0, big_k_min: ArrayLike = 0.0,
        dead_zone: bool = True, disturbance_bandwidth: ArrayLike = 0.0,
        disturbance_max: ArrayLike = DEFAULT_DISTURBANCE_MAX, reaching_rate: ArrayLike = 0.0,
        reaching_max: ArrayLike = math.inf,
    ) -> "AsmcGains":
        def vec(value: ArrayLike, name: str, positive: bool, inf_ok: bool = False) -> np.ndarray:
            arr = np.asarray(value, dtype=float)
            arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
            finite = not np.any(np.isnan(arr)) if inf_ok else np.all(np.isfinite(arr))
            if arr.shape != (n,) or not finite or np.any(arr <= 0.0 if positive else arr < 0.0):
                allowed = f"{'> 0' if positive else '>= 0'}{' (inf: unbounded)' if inf_ok else ''}"
                raise ValueError(f"ASMC: {name!r} must be {allowed}, a scalar or {n} values; got {value!r}")
            return np.ascontiguousarray(arr)

        def mat(value: ArrayLike, name: str) -> np.ndarray:
            arr = np.asarray(value, dtype=float)
            arr = np.full((n, n), float(arr)) if arr.ndim == 0 else arr
            if arr.shape != (n, n) or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
                raise ValueError(f"ASMC: {name!r} must be >= 0, a scalar or an {n}x{n} matrix; got {value!r}")
            return np.ascontiguousarray(arr)

        gains = cls(
            vec(c, "c", True), vec(p_alpha, "p_alpha", False), vec(p_beta, "p_beta", False),
            vec(error_boundary, "error_boundary", True), vec(k_min, "k_min", False), vec(k_max, "k_max", False),
            mat(big_k_min, "big_k_min"), mat(big_k_max, "big_k_max"),
            vec(disturbance_bandwidth, "disturbance_bandwidth", False), vec(disturbance_max, "disturbance_max", False),
            vec(reaching_rate, "reaching_rate", False), vec(reaching_max, "reaching_max", True, inf_ok=True),
            bool(dead_zone),
        )
        if np.any(gains.k_min > gains.k_max) or np.any(gains.big_k_min > gains.big_k_max):
            raise ValueError("ASMC: projection bounds need k_min <= k_max and big_k_min <= big_k_max")
        return gains

    @property
    def n(self) -> int:
        return self.c.size

    def __post_init__(self) -> None:
        packed = np.column_stack([
            self.c, self.c * self.error_boundary, self.p_alpha, self.p_beta, self.k_min, self.k_max,
            self.disturbance_bandwidth, self.disturbance_max, self.reaching_rate, self.reaching_max,
        ])
        object.__setattr__(self, "packed", np.ascontiguousarray(packed))

    @property
    def boundary_layer(self) -> np.ndarray:
        """Phi = C eps (rad/s), the width of sat(s/Phi)."""
        return self.packed[:, 1]

    def project(self, state: "AsmcState") -> "AsmcState":
        """The state with its gains (and d_hat) clipped into the projection box."""
        return AsmcState(
            np.clip(state.k_hat, self.k_min, self.k_max), np.clip(state.big_k_hat, self.big_k_min, self.big_k_max),
            state.u_prev.copy(), np.clip(state.d_hat, -self.disturbance_max, self.disturbance_max),
        )


@dataclass(frozen=True, eq=False)
class AsmcState:
    """Adaptive gains, the previous command (for sgn(u) in eq. 2.17) and the disturbance estimate."""

    k_hat: np.ndarray  # (n,) rad/s^2
    big_k_hat: np.ndarray  # (n, n) (rad/s^2)/(N m)
    u_prev: np.ndarray  # (n,) N m
    d_hat: np.ndarray | None = None  # (n,) rad/s^2; None: zeros

    def __post_init__(self) -> None:
        if self.d_hat is None:
            object.__setattr__(self, "d_hat", np.zeros(np.shape(self.k_hat)))

    @classmethod
    def zeros(cls, n: int) -> "AsmcState":
        return cls(np.zeros(n), np.zeros((n, n)), np.zeros(n), np.zeros(n))


def sliding_variable(e: np.ndarray, edot: np.ndarray, c: np.ndarray) -> np.ndarray:
    """s = de + C e (eq. 2.4), C diagonal (rad/s)."""
    return edot + c * e


def saturation(s: np.ndarray, boundary_layer: np.ndarray) -> np.ndarray:
    """sat(s/Phi) in [-1, 1]: sgn(s) outside the boundary layer, linear inside."""
    return np.clip(s / boundary_layer, -1.0, 1.0)


@kernel
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@kernel
def _hadamard_ratio(mat: np.ndarray) -> float:
    """|det| / prod(row norms): 1 for orthogonal rows, 0 for a singular matrix."""
    n = mat.shape[0]
    m = mat.copy()
    ratio = 1.0
    for i in range(n):
        norm = 0.0
        for j in range(n):
            norm += mat[i, j] * mat[i, j]
        ratio /= max(math.sqrt(norm), 1e-300)
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(m[r, c]) > abs(m[p, c]):
                p = r
        if m[p, c] == 0.0:
            return 0.0
        if p != c:
            for j in range(n):
                m[c, j], m[p, j] = m[p, j], m[c, j]
        ratio *= abs(m[c, c])
        for r in range(c + 1, n):
            f = m[r, c] / m[c, c]
            for j in range(c, n):
                m[r, j] -= f * m[c, j]
    return ratio


@kernel
def asmc_kernel(
    f: np.ndarray, g: np.ndarray, e: np.ndarray, edot: np.ndarray, rddot: np.ndarray, c: np.ndarray,
    eps: np.ndarray, k_hat: np.ndarray, big_k_hat: np.ndarray, u_prev: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """(u, s, fallback) of eq. 2.17, sat(s/eps) for sgn(s), sgn(u) predicted from u_prev.

    Eq. 2.10 is implicit in |u|; 2.17 solves it for a predicted sign pattern D. The
    solution is valid only if sgn(u) agrees with D where D is non-zero; if not, the
    pattern of the first solution is tried once more. If that fails too, or
    ``g + S K_hat D`` is singular, there is no valid solution (e.g. a scalar
    ``g u - K|u| = -v`` has none for K > g and v < 0) and the K_hat term is dropped for the
    sample (``fallback``): the conventional SMC law with k_hat.
    """
    n = f.shape[0]
    s = np.empty(n)
    sat = np.empty(n)
    v = np.empty(n)
    for i in range(n):
        s[i] = edot[i] + c[i] * e[i]
        sat[i] = min(max(s[i] / eps[i], -1.0), 1.0)
        v[i] = f[i] - rddot[i] + c[i] * edot[i] + sat[i] * k_hat[i]
    d = np.empty(n)
    for j in range(n):
        d[j] = _sign(u_prev[j])
    gm = np.empty((n, n))
    for _ in range(2):
        for i in range(n):
            for j in range(n):
                gm[i, j] = g[i, j] + sat[i] * big_k_hat[i, j] * d[j]
        if _hadamard_ratio(gm) <= 1e-9:
            break
        u = -solve_small(gm, v)
        consistent = True
        for j in range(n):
            if d[j] != 0.0 and _sign(u[j]) != d[j]:
                consistent = False
        if consistent:
            return u, s, False
        for j in range(n):
            d[j] = _sign(u[j])
    return -solve_small(g, v), s, True


@kernel
def adapt_kernel(
    s: np.ndarray, u: np.ndarray, eps: np.ndarray, p_alpha: np.ndarray, p_beta: np.ndarray,
    k_hat: np.ndarray, big_k_hat: np.ndarray, k_min: np.ndarray, k_max: np.ndarray,
    big_k_min: np.ndarray, big_k_max: np.ndarray, dead_zone: bool, dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One Euler step of eq. 2.11 with projection onto the gain box."""
    n = s.shape[0]
    k_new = np.empty(n)
    big_new = np.empty((n, n))
    for i in range(n):
        mag = max(abs(s[i]) - eps[i], 0.0) if dead_zone else abs(s[i])
        k_new[i] = min(max(k_hat[i] + dt * p_alpha[i] * mag, k_min[i]), k_max[i])
        for j in range(n):
            big = big_k_hat[i, j] + dt * p_beta[i] * mag * abs(u[j])
            big_new[i, j] = min(max(big, big_k_min[i, j]), big_k_max[i, j])
    return k_new, big_new


@kernel
def disturbance_update(
    f: np.ndarray, g: np.ndarray, edot: np.ndarray, rddot: np.ndarray, c: np.ndarray, u: np.ndarray,
    d_hat: np.ndarray, bandwidth: np.ndarray, d_max: np.ndarray, dt: float,
) -> np.ndarray:
    """One Euler step of the equivalent-control estimate ``dd_hat/dt = omega_d w`` (rad/s^2), clipped to +-d_max.

    Not in the text. With ``d_hat`` in eq. 2.17 (``f_n - r'' + d_hat + C de + ...``) the nominal
    closed loop is ``ds/dt = d - d_hat - w``, ``w = r'' - d_hat - C de - f_n - g_n u`` the whole
    switching term ``S (k_hat + K_hat |u|)`` the command applied (exactly, also after a
    ``fallback``). Integrating w makes ``d_hat`` the first-order low-pass filter (bandwidth
    omega_d) of ``d_hat + w``, Utkin's equivalent control: the average of the switching term
    is the disturbance it rejects (Utkin 1992, ch. 2; Slotine and Li 1991, sec. 7.2). In the
    layer ``d_hat`` converges to a slowly varying d, so the switching term only needs to reject
    ``d - d_hat``: a thin layer is held with a switching gain the muscle chain can follow.
    """
    n = f.shape[0]
    out = np.empty(n)
    for i in range(n):
        if bandwidth[i] == 0.0:
            out[i] = d_hat[i]
            continue
        acc = f[i]
        for j in range(n):
            acc += g[i, j] * u[j]
        w = rddot[i] - d_hat[i] - c[i] * edot[i] - acc
        out[i] = min(max(d_hat[i] + dt * bandwidth[i] * w, -d_max[i]), d_max[i])
    return out


@kernel
def _asmc_update(
    f: np.ndarray, g: np.ndarray, e: np.ndarray, edot: np.ndarray, rddot: np.ndarray, packed: np.ndarray,
    big_k_min: np.ndarray, big_k_max: np.ndarray, k_hat: np.ndarray, big_k_hat: np.ndarray, u_prev: np.ndarray,
    d_hat: np.ndarray, dead_zone: bool, dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """``asmc_kernel`` (with ``r'' - q s - d_hat``), ``adapt_kernel`` and ``disturbance_update`` in
    one compiled call (columns of ``AsmcGains.packed``)."""
    c = packed[:, 0].copy()
    phi = packed[:, 1].copy()
    n = f.shape[0]
    reach = np.empty(n)
    rdd = np.empty(n)
    for i in range(n):
        qs = packed[i, 8] * (edot[i] + c[i] * e[i])  # q s, bounded by +-packed[i, 9]
        reach[i] = rddot[i] - min(max(qs, -packed[i, 9]), packed[i, 9])
        rdd[i] = reach[i] - d_hat[i]
    u, s, fallback = asmc_kernel(f, g, e, edot, rdd, c, phi, k_hat, big_k_hat, u_prev)
    k_new, big_new = adapt_kernel(
        s, u, phi, packed[:, 2].copy(), packed[:, 3].copy(), k_hat, big_k_hat, packed[:, 4].copy(),
        packed[:, 5].copy(), big_k_min, big_k_max, dead_zone, dt,
    )
    d_new = disturbance_update(f, g, edot, reach, c, u, d_hat, packed[:, 6].copy(), packed[:, 7].copy(), dt)
    return u, s, k_new, big_new, d_new, fallback


@dataclass(frozen=True, eq=False)
class AsmcOutput:
    """One ASMC sample: the command, the sliding variable and the next state."""

    u: np.ndarray  # N m (joint moments)
    s: np.ndarray  # rad/s
    state: AsmcState
    fallback: bool  # no consistent solution of eq. 2.10: K_hat term dropped this sample


def asmc_step(
    gains: AsmcGains, state: AsmcState, f: np.ndarray, g: np.ndarray, e: np.ndarray, edot: np.ndarray,
    rddot: np.ndarray, dt: float,
) -> AsmcOutput:
    """Eq. 2.17 with the current gains, then eq. 2.11 (and ``disturbance_update``) over the sample ``dt`` (s)."""
    u, s, k_new, big_new, d_new, fallback = _asmc_update(
        f, g, e, edot, rddot, gains.packed, gains.big_k_min, gains.big_k_max, state.k_hat, state.big_k_hat,
        state.u_prev, state.d_hat, gains.dead_zone, dt,
    )
    return AsmcOutput(u, s, AsmcState(k_new, big_new, u, d_new), bool(fallback))


@kernel
def _asmc_sample(
    arm: np.ndarray, q: np.ndarray, qd: np.ndarray, free: np.ndarray, r: np.ndarray, rd: np.ndarray,
    rdd: np.ndarray, gains: np.ndarray, big_k_min: np.ndarray, big_k_max: np.ndarray, k_hat: np.ndarray,
    big_k_hat: np.ndarray, u_prev: np.ndarray, d_hat: np.ndarray, dead_zone: bool, dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """The ASMC's sample shared by the chain and the torque controller: eq. 2.1's drift ``f`` and
    gain ``g`` at ``q``, ``qd`` (both model joints) for the controlled joints ``free``, their errors
    against ``r``, ``rd``, then ``_asmc_update``. Returns ``(g, u, s, k_new, big_k_new, d_new,
    fallback)``."""
    nj = free.shape[0]
    f, g = _reduced_drift_and_gain(arm, q, qd, free)
    e = np.empty(nj)
    edot = np.empty(nj)
    for j in range(nj):
        e[j] = q[free[j]] - r[j]
        edot[j] = qd[free[j]] - rd[j]
    u, s, k_new, big_new, d_new, fallback = _asmc_update(
        f, g, e, edot, rdd, gains, big_k_min, big_k_max, k_hat, big_k_hat, u_prev, d_hat, dead_zone, dt
    )
    return g, u, s, k_new, big_new, d_new, fallback


# --------------------------------------------------------------------------- the chain
@kernel
def chain_kernel(
    arm: np.ndarray, q: np.ndarray, qd: np.ndarray, free: np.ndarray, r: np.ndarray, rd: np.ndarray,
    rdd: np.ndarray,
    gains: np.ndarray, big_k_min: np.ndarray, big_k_max: np.ndarray, dead_zone: bool,
    k_hat: np.ndarray, big_k_hat: np.ndarray, u_prev: np.ndarray, d_hat: np.ndarray,
    arms: np.ndarray, lmt: np.ndarray, lf: np.ndarray, act: np.ndarray, params: np.ndarray,
    f_min: np.ndarray, f_max: np.ndarray, isometric: bool, w1: np.ndarray, w2: np.ndarray,
    force_tolerance: float, max_iterations: int, direction: int,
    f_prev: np.ndarray, bs_gains: np.ndarray, cross: float, a_d_prev: np.ndarray, started: bool,
    anti_windup: bool, dt: float, bs_out: np.ndarray, flags: np.ndarray, record: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool, int, np.ndarray, int]:
    """One sample of the chapter-2 chain, compiled end to end.

    The composition ``two_link.reduced_drift_and_gain`` -> ``asmc_step`` -> isometric bounds ->
    ``ForceDistribution.solve`` -> ``BacksteppingLaw.step`` (with the anti-windup rule of
    ``AsmcController``), in one call so that a 1 kHz controller pays one dispatch.
    Returns ``(u, s, k_new, big_k_new, d_new, u_prev_new, fallback, grg_status, forces,
    grg_iterations)``; ``bs_out``/``flags`` receive the backstepping outputs and ``record``
    the recorded internals in ``AsmcController.internal_names`` order. ``q``, ``qd``
    and ``arms`` (M, 2) cover both model joints (a locked one at its angle, speed 0);
    ``free`` lists the controlled ones (model indices), the order of ``r`` and the gains.
    """
    n_m = lmt.shape[0]
    nj = free.shape[0]
    g, u, s, k_new, big_new, d_new, fallback = _asmc_sample(
        arm, q, qd, free, r, rd, rdd, gains, big_k_min, big_k_max, k_hat, big_k_hat, u_prev, d_hat, dead_zone, dt
    )
    a = np.empty((nj, n_m))
    lmt_dot = np.empty(n_m)
    for i in range(n_m):
        acc = 0.0
        for j in range(arms.shape[1]):
            acc += arms[i, j] * qd[j]
        lmt_dot[i] = -acc  # dl_MT/dt = -r' qd (OpenSim sign)
        for j in range(nj):
            a[j, i] = arms[i, free[j]]
    lo = f_min.copy()
    hi = f_max.copy()
    if isometric:
        iso_lo = np.empty(n_m)
        iso_hi = np.empty(n_m)
        isometric_force_range(params, lf, iso_lo, iso_hi)
        for i in range(n_m):
            lo[i] = max(lo[i], iso_lo[i])
            hi[i] = max(min(hi[i], iso_hi[i]), lo[i])
    status, forces, iterations, achieved, _ = grg_kernel(
        a, u, lo, hi, w1, w2, f_prev, f_prev, force_tolerance, max_iterations, direction
    )
    u_next = u.copy()
    if status == STATUS_INFEASIBLE and anti_windup:
        k_new = k_hat.copy()
        big_new = big_k_hat.copy()
        d_new = d_hat.copy()
        u_next = achieved
    coupling = np.zeros(n_m)
    if cross != 0.0:
        w = np.empty(nj)
        for j in range(nj):
            acc = 0.0
            for i in range(nj):
                acc += g[i, j] * s[i] / (gains[i, 1] * gains[i, 1])
            w[j] = acc
        for i in range(n_m):
            acc = 0.0
            for j in range(nj):
                acc += a[j, i] * w[j]
            coupling[i] = acc
    force_dot = np.zeros(n_m)
    if started:
        for i in range(n_m):
            force_dot[i] = (forces[i] - f_prev[i]) / dt
    backstepping_kernel(
        params, lmt, lmt_dot, lf, act, forces, force_dot, coupling, a_d_prev, started, dt,
        bs_gains[:, 0].copy(), bs_gains[:, 1].copy(), bs_gains[:, 2].copy(), bs_gains[:, 3].copy(),
        cross, bs_out, flags,
    )
    # s, tau, k_hat, K_hat (row-major), d_hat, fallback, GRG iterations and status, F_d, a_d, l_d
    o = 0
    for j in range(nj):
        record[o + j] = s[j]
        record[o + nj + j] = u[j]
        record[o + 2 * nj + j] = k_new[j]
        for k in range(nj):
            record[o + 3 * nj + j * nj + k] = big_new[j, k]
        record[o + 3 * nj + nj * nj + j] = d_new[j]
    o = 4 * nj + nj * nj
    record[o] = 1.0 if fallback else 0.0
    record[o + 1] = iterations
    record[o + 2] = status
    o += 3
    for i in range(n_m):
        record[o + i] = forces[i]
        record[o + n_m + i] = bs_out[i, 1]
        record[o + 2 * n_m + i] = bs_out[i, 2]
    return u, s, k_new, big_new, d_new, u_next, fallback, status, forces, iterations


# --------------------------------------------------------------------------- the compiled periods
# Both controllers keep their state in one vector and their constants in ``ints`` / ``blob``, in one
# layout (the torque controller's chain parts are empty). ``ints``: a header, the state vector's and
# the constants' part offsets, the controlled joints' indices, then the nominal geometry's
# arguments (``moment_arm_arguments``; none for the torque controller or moment arms given as a
# Python callable).
#: Header: n controlled model joints, the lengths of Observation.q and .q_all, the state's
#: identity flag (q_all is (shoulder, elbow)), dead_zone; the chain's: M muscles, the muscle
#: parameters' columns, isometric force bounds, GRG iteration cap and direction, anti-windup, the
#: fiber state from the tendon forces (0 for the torque controller).
(_I_N, _I_NY, _I_NJ, _I_IDENTITY, _I_DEAD_ZONE, _I_M, _I_NPARAM, _I_ISOMETRIC, _I_MAX_ITERATIONS, _I_DIRECTION,
 _I_ANTI_WINDUP, _I_FROM_FORCE) = range(12)
#: The state vector's parts, in order: k_hat (n), K_hat (n x n), u_prev (n), d_hat (n), the record
#: (``internal_names``), the command; the chain's: the previous desired forces (M), desired
#: activations (M), started (1).
_Z_K, _Z_BIG_K, _Z_U_PREV, _Z_D_HAT, _Z_RECORD, _Z_COMMAND, _Z_F_PREV, _Z_A_D, _Z_STARTED = range(9)
#: The constants' parts, in order: the nominal arm (``TwoLinkParameters.packed``), the gains
#: (``AsmcGains.packed``, n x 10), K_hat's bounds (n x n each), the locked posture (2, model
#: order), dt; the chain's: the nominal muscles' parameters (M x P), the GRG's force bounds (M each)
#: and weights (M x M each), the backstepping gains (M x 4), force tolerance and cross coupling.
(_B_ARM, _B_GAINS, _B_BIG_K_MIN, _B_BIG_K_MAX, _B_Q_LOCKED, _B_DT, _B_PARAMS, _B_F_MIN, _B_F_MAX, _B_W1, _B_W2,
 _B_BS, _B_CHAIN) = range(13)
_Z_PARTS, _B_PARTS = 9, 13
_I_Z = 12  # the state's part starts, then its end
_I_B = _I_Z + _Z_PARTS + 1  # the constants' part starts, then their end
_I_INDEX = _I_B + _B_PARTS + 1  # the controlled joints' model indices, q_all indices, reference indices (n each)


def _packed(parts: Sequence[ArrayLike]) -> tuple[np.ndarray, np.ndarray]:
    """The parts flattened (C order) end to end, and their starts with the end (int64)."""
    flat = [np.ravel(np.asarray(a, dtype=np.float64)) for a in parts]
    return np.concatenate(flat), np.cumsum([0] + [a.size for a in flat]).astype(np.int64)


@kernel
def _model_sample(y: np.ndarray, ref: np.ndarray, ints: np.ndarray, blob: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(q, qd, r, rd, rdd)`` of a full-state ``y`` and ``ref`` (``CompiledStep``): both model
    joints' angles and speeds (2,) (``_TwoLinkAsmc._state``: a locked joint at its angle, speed 0)
    and the controlled joints' reference (n,) in model order."""
    n, ny, nj = ints[_I_N], ints[_I_NY], ints[_I_NJ]
    layout = full_state_layout(ny, nj, 0)  # q_all and qdot_all precede the muscles' entries
    o_q, o_qd = layout[1], layout[2]
    free = ints[_I_INDEX:_I_INDEX + n]
    state_index = ints[_I_INDEX + n:_I_INDEX + 2 * n]
    ref_index = ints[_I_INDEX + 2 * n:_I_INDEX + 3 * n]
    if ints[_I_IDENTITY] != 0:
        q = y[o_q:o_q + 2].copy()
        qd = y[o_qd:o_qd + 2].copy()
    else:
        b = ints[_I_B + _B_Q_LOCKED]
        q = blob[b:b + 2].copy()
        qd = np.zeros(2)
        for j in range(n):
            q[free[j]] = y[o_q + state_index[j]]
            qd[free[j]] = y[o_qd + state_index[j]]
    r = np.empty(n)
    rd = np.empty(n)
    rdd = np.empty(n)
    for j in range(n):
        r[j] = ref[ref_index[j]]
        rd[j] = ref[ny + ref_index[j]]
        rdd[j] = ref[2 * ny + ref_index[j]]
    return q, qd, r, rd, rdd


@kernel
def torque_period(z: np.ndarray, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray, rdd: np.ndarray,
                  ints: np.ndarray, blob: np.ndarray) -> None:
    """One sample of ``AsmcTorqueController`` on its state vector ``z`` (advanced in place):
    ``two_link.reduced_drift_and_gain`` at ``q``, ``qd`` (2,) rad, rad/s (both model joints), then
    ``asmc_step`` on the reference ``r``, ``rd``, ``rdd`` (n,) in model order; the joint moments
    (N m) at the command's entries of the controlled joints (``context.joints`` order), zero
    elsewhere."""
    n = ints[_I_N]
    zo = ints[_I_Z:_I_Z + _Z_PARTS + 1]
    bo = ints[_I_B:_I_B + _B_PARTS + 1]
    free = ints[_I_INDEX:_I_INDEX + n]
    ref_index = ints[_I_INDEX + 2 * n:_I_INDEX + 3 * n]
    _, u, s, k_new, big_new, d_new, fallback = _asmc_sample(
        blob[bo[_B_ARM]:bo[_B_ARM + 1]], q, qd, free, r, rd, rdd,
        blob[bo[_B_GAINS]:bo[_B_GAINS + 1]].reshape((n, 10)),
        blob[bo[_B_BIG_K_MIN]:bo[_B_BIG_K_MIN + 1]].reshape((n, n)),
        blob[bo[_B_BIG_K_MAX]:bo[_B_BIG_K_MAX + 1]].reshape((n, n)), z[zo[_Z_K]:zo[_Z_K + 1]],
        z[zo[_Z_BIG_K]:zo[_Z_BIG_K + 1]].reshape((n, n)), z[zo[_Z_U_PREV]:zo[_Z_U_PREV + 1]],
        z[zo[_Z_D_HAT]:zo[_Z_D_HAT + 1]], ints[_I_DEAD_ZONE] != 0, blob[bo[_B_DT]],
    )
    rec = zo[_Z_RECORD]  # s, tau, k_hat, K_hat (row-major), d_hat, fallback
    for j in range(n):
        z[zo[_Z_K] + j] = k_new[j]
        z[zo[_Z_U_PREV] + j] = u[j]
        z[zo[_Z_D_HAT] + j] = d_new[j]
        z[rec + j] = s[j]
        z[rec + n + j] = u[j]
        z[rec + 2 * n + j] = k_new[j]
        z[rec + 3 * n + n * n + j] = d_new[j]
        for k in range(n):
            z[zo[_Z_BIG_K] + j * n + k] = big_new[j, k]
            z[rec + 3 * n + j * n + k] = big_new[j, k]
    z[rec + 4 * n + n * n] = 1.0 if fallback else 0.0
    for c in range(zo[_Z_COMMAND], zo[_Z_COMMAND + 1]):
        z[c] = 0.0
    for j in range(n):
        z[zo[_Z_COMMAND] + ref_index[j]] = u[j]


@kernel
def asmc_torque_kernel(z: np.ndarray, y: np.ndarray, applied: np.ndarray, ref: np.ndarray, integrate: bool,
                       ints: np.ndarray, blob: np.ndarray, acc: np.ndarray) -> None:
    """One controller period of ``AsmcTorqueController`` (``CompiledStep``'s signature, full-state
    ``y`` and ``ref``; ``applied``, ``integrate`` and ``acc`` unused): ``_model_sample``, then
    ``torque_period``."""
    q, qd, r, rd, rdd = _model_sample(y, ref, ints, blob)
    torque_period(z, q, qd, r, rd, rdd, ints, blob)


@kernel
def chain_period(
    z: np.ndarray, q: np.ndarray, qd: np.ndarray, lmt: np.ndarray, arms: np.ndarray, lf: np.ndarray,
    act: np.ndarray, force: np.ndarray, r: np.ndarray, rd: np.ndarray, rdd: np.ndarray, ints: np.ndarray,
    blob: np.ndarray, acc: np.ndarray,
) -> None:
    """One sample of ``AsmcController`` on its state vector ``z`` (advanced in place).

    ``q``, ``qd`` (2,) rad, rad/s: both model joints (a locked one at its angle, speed 0);
    ``lmt`` (M,) m, ``arms`` (M, 2) m the nominal geometry there; ``lf`` (M,) m, ``act`` (M,),
    ``force`` (M,) N the measured fiber lengths, activations and tendon forces; ``r``, ``rd``,
    ``rdd`` (n,) the controlled joints' reference in model order. The fiber state (measured, or
    ``fiber_length_from_force``), then ``chain_kernel``; ``acc`` counts the GRG's iterations (sum,
    max) and its statuses (``STATUS_NAMES`` order from ``acc[2]``).
    """
    n, m, p = ints[_I_N], ints[_I_M], ints[_I_NPARAM]
    zo = ints[_I_Z:_I_Z + _Z_PARTS + 1]
    bo = ints[_I_B:_I_B + _B_PARTS + 1]
    free = ints[_I_INDEX:_I_INDEX + n]
    params = blob[bo[_B_PARAMS]:bo[_B_PARAMS + 1]].reshape((m, p))
    fiber = lf
    if ints[_I_FROM_FORCE] != 0:
        fiber = np.empty(m)
        fiber_length_from_force(params, force, lmt, lf, fiber)
    sc = bo[_B_CHAIN]
    bs_out = np.empty((m, 6))
    flags = np.empty(m, dtype=np.int64)
    u, s, k_new, big_new, d_new, u_next, fallback, status, forces, iterations = chain_kernel(
        blob[bo[_B_ARM]:bo[_B_ARM + 1]], q, qd, free, r, rd, rdd,
        blob[bo[_B_GAINS]:bo[_B_GAINS + 1]].reshape((n, 10)),
        blob[bo[_B_BIG_K_MIN]:bo[_B_BIG_K_MIN + 1]].reshape((n, n)),
        blob[bo[_B_BIG_K_MAX]:bo[_B_BIG_K_MAX + 1]].reshape((n, n)), ints[_I_DEAD_ZONE] != 0,
        z[zo[_Z_K]:zo[_Z_K + 1]], z[zo[_Z_BIG_K]:zo[_Z_BIG_K + 1]].reshape((n, n)),
        z[zo[_Z_U_PREV]:zo[_Z_U_PREV + 1]], z[zo[_Z_D_HAT]:zo[_Z_D_HAT + 1]], arms, lmt, fiber, act, params,
        blob[bo[_B_F_MIN]:bo[_B_F_MIN + 1]], blob[bo[_B_F_MAX]:bo[_B_F_MAX + 1]], ints[_I_ISOMETRIC] != 0,
        blob[bo[_B_W1]:bo[_B_W1 + 1]].reshape((m, m)), blob[bo[_B_W2]:bo[_B_W2 + 1]].reshape((m, m)), blob[sc],
        ints[_I_MAX_ITERATIONS], ints[_I_DIRECTION], z[zo[_Z_F_PREV]:zo[_Z_F_PREV + 1]],
        blob[bo[_B_BS]:bo[_B_BS + 1]].reshape((m, 4)), blob[sc + 1], z[zo[_Z_A_D]:zo[_Z_A_D + 1]],
        z[zo[_Z_STARTED]] != 0.0, ints[_I_ANTI_WINDUP] != 0, blob[bo[_B_DT]], bs_out, flags,
        z[zo[_Z_RECORD]:zo[_Z_RECORD + 1]],
    )
    for j in range(n):
        z[zo[_Z_K] + j] = k_new[j]
        z[zo[_Z_U_PREV] + j] = u_next[j]
        z[zo[_Z_D_HAT] + j] = d_new[j]
        for k in range(n):
            z[zo[_Z_BIG_K] + j * n + k] = big_new[j, k]
    for i in range(m):
        z[zo[_Z_F_PREV] + i] = forces[i]
        z[zo[_Z_A_D] + i] = bs_out[i, 1]
        z[zo[_Z_COMMAND] + i] = bs_out[i, 0]
    z[zo[_Z_STARTED]] = 1.0
    acc[0] += iterations
    acc[1] = max(acc[1], iterations)
    acc[2 + status] += 1.0


@kernel
def asmc_chain_kernel(z: np.ndarray, y: np.ndarray, applied: np.ndarray, ref: np.ndarray, integrate: bool,
                      ints: np.ndarray, blob: np.ndarray, acc: np.ndarray) -> None:
    """One controller period of ``AsmcController`` (``CompiledStep``'s signature, full-state ``y``
    and ``ref``; ``applied`` and ``integrate`` unused): ``_model_sample``, the nominal geometry
    there (``moment_arms_kernel``), then ``chain_period``."""
    n, m, ny, nj = ints[_I_N], ints[_I_M], ints[_I_NY], ints[_I_NJ]
    layout = full_state_layout(ny, nj, m)
    o_act, o_lf, o_force = layout[3], layout[4], layout[5]
    q, qd, r, rd, rdd = _model_sample(y, ref, ints, blob)
    lmt = np.empty(m)
    arms = np.empty((m, 2))
    moment_arms_kernel(ints[_I_INDEX + 3 * n:], q, lmt, arms)
    chain_period(z, q, qd, lmt, arms, y[o_lf:o_lf + m].copy(), y[o_act:o_act + m].copy(),
                 y[o_force:o_force + m].copy(), r, rd, rdd, ints, blob, acc)


# --------------------------------------------------------------------------- wrappers
_ARM26_SHOULDER = "r_shoulder_elev"
_ARM26_ELBOW = "r_elbow_flex"

MomentArmFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


#: A per-joint gain: one number for every joint, a list in ``controller.joints`` order, or
#: ``{joint: value}``; ``None`` (the default) takes the controller's own default.
PerJoint = Union[float, tuple[float, ...], Mapping[str, float], None]


@dataclass(frozen=True)
class ArmParams:
    """A nominal two-link arm: Table 2.1's ``base`` with any ``TwoLinkParameters`` field replaced
    (kg, kg m^2, m, m/s^2; ``None`` keeps the base's value)."""

    base: Literal["nominal", "physical"] = "nominal"
    forearm_mass: float | None = None
    forearm_inertia: float | None = None
    forearm_com_distance: float | None = None
    upper_arm_mass: float | None = None
    upper_arm_inertia: float | None = None
    upper_arm_length: float | None = None
    upper_arm_com_distance: float | None = None
    gravity: float | None = None


@dataclass(frozen=True)
class AsmcTorqueParams:
    """Parameters of the ASMC layer (eq. 2.17), both controllers.

    Per joint (``PerJoint``; ``None``: the controller's default, section 2.2.3 for
    ``asmc_torque``, section 2.5 for ``asmc``): ``c`` (1/s, the sliding surface s = e' + C e),
    ``p_alpha``, ``p_beta`` (adaptation gains), ``error_boundary`` (rad, eps; default 1 deg),
    ``k_max`` (rad/s^2; default C eps / dt), ``k_initial``, ``disturbance_bandwidth`` (1/s,
    default 0: off), ``disturbance_max`` (rad/s^2), ``reaching_rate`` (1/s, default 0: off),
    ``reaching_max`` (rad/s^2, default inf). ``big_k_max`` and ``big_k_initial`` (a number or
    2x2, model order shoulder/elbow); ``dead_zone``; ``arm``: Table 2.1's ``nominal`` or
    ``physical`` arm, or an ``ArmParams`` mapping; the two joints' names.
    """

    shoulder_joint: str = "r_shoulder_elev"
    elbow_joint: str = "r_elbow_flex"
    arm: Union[Literal["nominal", "physical"], ArmParams] = "nominal"
    c: PerJoint = None
    p_alpha: PerJoint = None
    p_beta: PerJoint = None
    error_boundary: PerJoint = None
    k_max: PerJoint = None
    k_initial: PerJoint = None
    disturbance_bandwidth: PerJoint = None
    disturbance_max: PerJoint = None
    reaching_rate: PerJoint = None
    reaching_max: PerJoint = None
    big_k_max: float = 0.5
    big_k_initial: Union[float, tuple[tuple[float, ...], ...]] = 0.0
    dead_zone: bool = True


@dataclass(frozen=True)
class GrgParams:
    """``ForceDistribution.create`` arguments (``None``: its default; ``f_min`` 0 and ``f_max``
    the muscles' isometric forces, N) and ``force_bounds``: ``isometric`` (the bounds follow the
    muscles' isometric force range at the state) or ``constant`` (f_min, f_max as given)."""

    w1: Union[float, tuple[float, ...], tuple[tuple[float, ...], ...], None] = None
    w2: Union[float, tuple[float, ...], tuple[tuple[float, ...], ...], None] = None
    f_min: tuple[float, ...] | None = None
    f_max: tuple[float, ...] | None = None
    force_tolerance: float | None = None
    max_iterations: int | None = None
    direction: str | None = None
    force_bounds: Literal["isometric", "constant"] = "isometric"


@dataclass(frozen=True)
class BacksteppingParams:
    """``BacksteppingLaw.create`` arguments (``None``: its default): level-2 gain and boundary
    on the fiber length (1/s, m), level-3 gain and boundary on the activation (1/s, 1), each a
    number or one per muscle, and ``cross_coupling`` (>= 0)."""

    fiber_length_gain: float | tuple[float, ...] | None = None
    fiber_length_boundary: float | tuple[float, ...] | None = None
    activation_gain: float | tuple[float, ...] | None = None
    activation_boundary: float | tuple[float, ...] | None = None
    cross_coupling: float | None = None


@dataclass(frozen=True)
class AsmcParams(AsmcTorqueParams):
    """``AsmcTorqueParams`` plus the chain's: ``grg``, ``backstepping``, ``anti_windup`` (hold
    the gains on infeasible GRG samples), ``nominal_muscle_model`` (``thelen``; default: the
    plant's) and ``fiber_state`` (``FIBER_STATES``)."""

    grg: GrgParams = GrgParams()
    backstepping: BacksteppingParams = BacksteppingParams()
    anti_windup: bool = True
    nominal_muscle_model: str | None = None
    fiber_state: Literal["measured", "tendon_force"] = "measured"


def _given(params: Any) -> dict[str, Any]:
    """The parameters that were given, as plain data (a ``Params`` dataclass or a mapping, such
    as a resolved protocol's), without the ``None`` entries at every level: ``None`` means "the
    default"."""

    def prune(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {k: prune(v) for k, v in x.items() if v is not None}
        return x

    return prune(to_plain(params) if dataclasses.is_dataclass(params) else dict(params))


def _check_keys(name: str, params: Mapping[str, Any], allowed: Sequence[str]) -> None:
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ValueError(
            f"controller {name!r}: unknown parameter(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(allowed))}"
        )


class _TwoLinkAsmc(Controller):
    """Shared parameter handling and the ASMC layer of both wrappers."""

    observes: ClassVar[str] = OBSERVES_FULL_STATE
    _ASMC_KEYS: ClassVar[tuple[str, ...]] = (
        "shoulder_joint", "elbow_joint", "arm", "c", "p_alpha", "p_beta", "error_boundary",
        "k_max", "big_k_max", "k_initial", "big_k_initial", "dead_zone", "disturbance_bandwidth",
        "disturbance_max", "reaching_rate", "reaching_max",
    )
    #: Defaults of the gains, per joint in model order (shoulder, elbow).
    _DEFAULTS: ClassVar[Mapping[str, Any]] = {"c": (7.0, 7.0), "p_alpha": 100.0, "p_beta": 100.0}

    def __init__(self, params: Mapping[str, Any], context: ControllerContext):
        super().__init__(params, context)
        p = self.params
        if context.command_kind not in self.command_kinds:
            raise ValueError(
                f"controller {self.name!r}: command_kind {context.command_kind!r} is not supported; "
                f"allowed: {', '.join(self.command_kinds)}"
            )
        if context.sample_time <= 0.0:
            raise ValueError(f"controller {self.name!r}: sample_time must be > 0, got {context.sample_time!r}")
        shoulder = str(p.get("shoulder_joint", _ARM26_SHOULDER))
        elbow = str(p.get("elbow_joint", _ARM26_ELBOW))
        locked = dict(context.locked_joints)
        for key, joint in (("shoulder_joint", shoulder), ("elbow_joint", elbow)):
            if joint not in context.joints and joint not in locked:
                raise ValueError(
                    f"controller {self.name!r}: {key} {joint!r} is not a controlled joint; "
                    f"controlled: {', '.join(context.joints)} (the two-link ASMC needs both joints, or the other "
                    "one locked: context.locked_joints)"
                )
        if shoulder not in context.joints and elbow not in context.joints:
            raise ValueError(f"controller {self.name!r}: neither {shoulder!r} nor {elbow!r} is a controlled joint")
        #: The two links' joints (model order) and the controlled ones among them (the
        #: other one locked: eq. 2.1 reduced to the free joint's row).
        self.arm_joints = (shoulder, elbow)
        self.model_joints = tuple(j for j in self.arm_joints if j in context.joints)
        self._free_model = np.array([self.arm_joints.index(j) for j in self.model_joints], dtype=np.int64)
        self._q_locked = np.array([float(locked.get(j, 0.0)) for j in self.arm_joints])
        n = len(self.model_joints)
        # reference/command order (context.joints) <-> model order (shoulder, elbow)
        self._ref_index = np.array([context.joints.index(j) for j in self.model_joints])
        free = tuple(context.free_joints) if context.free_joints is not None else tuple(context.joints)
        missing = [j for j in self.model_joints if j not in free]
        if missing:
            raise ValueError(
                f"controller {self.name!r}: joints {missing} are not in the observed free joints {free}; "
                "set context.free_joints to the order of Observation.q_all"
            )
        self.free_joints = free
        self._state_index = np.array([free.index(j) for j in self.model_joints])
        # Observation.q_all is already (shoulder, elbow): no copy into the model-order vector
        self._state_identity = len(free) == 2 and tuple(free) == self.arm_joints
        self.arm = self._arm_parameters(p.get("arm", "nominal"))
        self.gains = AsmcGains.create(
            n,
            self._per_joint(p, "c", self._DEFAULTS["c"]),
            self._per_joint(p, "p_alpha", self._DEFAULTS["p_alpha"]),
            self._per_joint(p, "p_beta", self._DEFAULTS["p_beta"]),
            self._per_joint(p, "error_boundary", DEG),
            k_max=self._per_joint(p, "k_max", self._default_k_max(p)),
            big_k_max=p.get("big_k_max", 0.5),
            dead_zone=bool(p.get("dead_zone", True)),
            disturbance_bandwidth=self._per_joint(p, "disturbance_bandwidth", 0.0),
            disturbance_max=self._per_joint(p, "disturbance_max", DEFAULT_DISTURBANCE_MAX),
            reaching_rate=self._per_joint(p, "reaching_rate", 0.0),
            reaching_max=self._per_joint(p, "reaching_max", math.inf),
        )
        self._k_initial = self._per_joint(p, "k_initial", 0.0)
        big_k_initial = np.asarray(p.get("big_k_initial", 0.0), dtype=float)
        if big_k_initial.ndim != 0 and big_k_initial.shape != (n, n):
            raise ValueError(
                f"controller {self.name!r}: 'big_k_initial' must be a scalar or {n}x{n}; got {big_k_initial.tolist()}"
            )
        self._big_k_initial = np.broadcast_to(big_k_initial, (n, n)).copy()
        self.dt = float(context.sample_time)
        self.asmc_state = AsmcState.zeros(n)
        self._last = None

    # ------------------------------------------------------------- parameters
    def _default_k_max(self, p: Mapping[str, Any]) -> np.ndarray:
        """Phi/dt = C eps/dt per joint: the largest k_hat whose boundary layer the sampling resolves."""
        c = self._per_joint(p, "c", self._DEFAULTS["c"])
        return c * self._per_joint(p, "error_boundary", DEG) / self.context.sample_time

    def _arm_parameters(self, spec: Any) -> TwoLinkParameters:
        if isinstance(spec, TwoLinkParameters):
            return spec
        if spec == "nominal":
            return TABLE_2_1_NOMINAL
        if spec == "physical":
            return TABLE_2_1_PHYSICAL
        if isinstance(spec, Mapping):
            base = dict(spec)
            start = base.pop("base", "nominal")
            if start not in ("nominal", "physical"):
                raise ValueError(f"controller {self.name!r}: arm.base = {start!r}; allowed: nominal, physical")
            ref = TABLE_2_1_NOMINAL if start == "nominal" else TABLE_2_1_PHYSICAL
            values = {f: getattr(ref, f) for f in ref.__dataclass_fields__}
            unknown = sorted(set(base) - set(values))
            if unknown:
                raise ValueError(
                    f"controller {self.name!r}: unknown arm parameter(s) {', '.join(map(repr, unknown))}; "
                    f"allowed: base, {', '.join(sorted(values))}"
                )
            values.update({k: float(v) for k, v in base.items()})
            return TwoLinkParameters(**values)
        raise ValueError(
            f"controller {self.name!r}: 'arm' = {spec!r}; allowed: 'nominal', 'physical' (Table 2.1) or a mapping "
            "of TwoLinkParameters fields"
        )

    def _per_joint(self, p: Mapping[str, Any], key: str, default: float | tuple[float, float]) -> np.ndarray:
        """A per-joint gain in model order from a scalar, a list in context.joints order or {joint: value}.

        ``default`` (used when ``key`` is absent) is a scalar or a pair in model order
        (shoulder, elbow), of which the controlled joints' entries are taken.
        """
        n = len(self.model_joints)
        if key not in p:
            return np.broadcast_to(np.asarray(default, dtype=float), (2,))[self._free_model].copy()
        value = p[key]
        if isinstance(value, Mapping):
            unknown = sorted(set(value) - set(self.model_joints))
            if unknown or len(value) != n:
                raise ValueError(
                    f"controller {self.name!r}: {key!r} needs exactly the joints {', '.join(self.model_joints)}; got {dict(value)}"
                )
            return np.array([float(value[j]) for j in self.model_joints])
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0:
            return np.full(n, float(arr))
        if arr.shape != (len(self.context.joints),):
            raise ValueError(
                f"controller {self.name!r}: {key!r} = {value!r}; give a scalar, {len(self.context.joints)} values in "
                f"the order {list(self.context.joints)}, or a mapping joint -> value"
            )
        return arr[self._ref_index].astype(float)

    # ------------------------------------------------------------- the state vector
    def _setup_vectors(self, context: ControllerContext, *, n_commands: int,
                       chain_header: Sequence[int] = (0,) * 7, chain_constants: Sequence[ArrayLike] = ((),) * 7,
                       n_muscles: int = 0, geometry: np.ndarray | None = None) -> None:
        """The state vector ``_z`` (parts ``_Z_*``: the chain's of ``n_muscles``), the constants
        ``_ints`` (``chain_header`` after the ASMC's, ``geometry``: ``moment_arm_arguments``) and
        ``_blob`` (``chain_constants`` after the ASMC's), read-only as the other compiled
        controllers' (the compiled loop then compiles once for all of them), and the GRG's counters
        ``_acc``."""
        nj, m = len(self.model_joints), n_muscles
        self._z, self._zo = _packed([np.zeros(nj), np.zeros((nj, nj)), np.zeros(nj), np.zeros(nj),
                                     np.full(len(self.internal_names()), np.nan), np.zeros(n_commands), np.zeros(m),
                                     np.zeros(m), np.zeros(1 if m else 0)])
        gains = self.gains
        self._blob, b_offsets = _packed([self.arm.packed, gains.packed, gains.big_k_min, gains.big_k_max,
                                         self._q_locked, [self.dt], *chain_constants])
        header = [nj, len(context.joints), len(self.free_joints), self._state_identity, gains.dead_zone, *chain_header]
        self._ints = np.concatenate([
            np.array(header, dtype=np.int64), self._zo, b_offsets, np.asarray(self._free_model, dtype=np.int64),
            np.asarray(self._state_index, dtype=np.int64), np.asarray(self._ref_index, dtype=np.int64),
            geometry if geometry is not None else np.zeros(0, dtype=np.int64),
        ])
        self._blob.setflags(write=False)
        self._ints.setflags(write=False)
        self._acc = np.zeros(2 + len(STATUS_NAMES))  # the chain's GRG: iterations' sum and max, count per status
        self._internal_index = np.arange(self._zo[_Z_RECORD], self._zo[_Z_RECORD + 1], dtype=np.int64)
        self._command_index = np.arange(self._zo[_Z_COMMAND], self._zo[_Z_COMMAND + 1], dtype=np.int64)

    def _part(self, which: int) -> np.ndarray:
        """Part ``which`` (``_Z_*``) of the state vector (a view)."""
        return self._z[self._zo[which]:self._zo[which + 1]]

    def _store(self) -> None:
        """``asmc_state`` into the state vector."""
        st = self.asmc_state
        for which, value in ((_Z_K, st.k_hat), (_Z_BIG_K, st.big_k_hat), (_Z_U_PREV, st.u_prev), (_Z_D_HAT, st.d_hat)):
            self._part(which)[:] = np.ravel(value)

    def _load(self) -> None:
        """``asmc_state`` and the last output from the state vector, after a sample (``compute`` or
        the compiled loop's ``finish``)."""
        nj = len(self.model_joints)
        self.asmc_state = AsmcState(self._part(_Z_K).copy(), self._part(_Z_BIG_K).reshape(nj, nj).copy(),
                                    self._part(_Z_U_PREV).copy(), self._part(_Z_D_HAT).copy())
        record = self._part(_Z_RECORD)  # s, tau, k_hat, K_hat, d_hat, fallback, ...
        self._last = AsmcOutput(record[nj:2 * nj].copy(), record[:nj].copy(), self.asmc_state,
                                bool(record[4 * nj + nj * nj]))

    def _compiled_step(self, kernel: Callable[..., None]) -> CompiledStep:
        """``kernel`` over the state vector (the runner's compiled loop, full-state observation)."""
        return CompiledStep(kernel, self._z, self._ints, self._blob, self._acc, self._command_index,
                            self._internal_index, lambda t: self._load(), observes=OBSERVES_FULL_STATE)

    # ------------------------------------------------------------- the ASMC layer
    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        self.asmc_state = self.gains.project(
            AsmcState(self._k_initial.copy(), self._big_k_initial.copy(), np.zeros(len(self.model_joints)),
                      np.zeros(len(self.model_joints)))
        )
        self._last = None
        self._store()
        self._part(_Z_RECORD)[:] = np.nan
        self._acc[:] = 0.0

    def _state(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) of both model joints (shoulder, elbow), a locked one at its angle, speed 0."""
        if obs.q_all is None or obs.qdot_all is None:
            raise ValueError(f"controller {self.name!r} observes the full state; Observation.q_all/qdot_all are missing")
        if self._state_identity:
            return np.ascontiguousarray(obs.q_all, dtype=float), np.ascontiguousarray(obs.qdot_all, dtype=float)
        q = self._q_locked.copy()
        qd = np.zeros(2)
        q[self._free_model] = obs.q_all[self._state_index]
        qd[self._free_model] = obs.qdot_all[self._state_index]
        return q, qd

    def internal_names(self) -> tuple[str, ...]:
        """``s.<joint>``, ``tau.<joint>`` (N m), ``k_hat.<joint>``, ``big_k_hat.<joint>.<joint>``,
        ``d_hat.<joint>`` (rad/s^2), ``fallback`` (1 when eq. 2.10 had no consistent solution),
        model order."""
        j = self.model_joints
        return (
            *(f"s.{a}" for a in j), *(f"tau.{a}" for a in j), *(f"k_hat.{a}" for a in j),
            *(f"big_k_hat.{a}.{b}" for a in j for b in j), *(f"d_hat.{a}" for a in j), "fallback",
        )

    def internal_values(self) -> np.ndarray:
        return self._z[self._internal_index]  # NaN before the first sample

    def internals(self) -> Mapping[str, float]:
        return dict(zip(self.internal_names(), self.internal_values().tolist()))


@register_controller
class AsmcTorqueController(_TwoLinkAsmc):
    """ASMC of eq. 2.17 commanding joint moments (N m) of a torque-driven two-link arm.

    Params: ``c`` (1/s), ``p_alpha``, ``p_beta``, ``error_boundary`` (rad), ``k_max``,
    ``k_initial``, ``disturbance_bandwidth`` (1/s, default 0: off), ``disturbance_max``
    (rad/s^2), ``reaching_rate`` (1/s, default 0: off), ``reaching_max`` (rad/s^2, default inf)
    (per joint: scalar, list in ``context.joints`` order or {joint: value});
    ``big_k_max``, ``big_k_initial`` (scalar or 2x2, model order shoulder/elbow);
    ``dead_zone``; ``arm`` (``"nominal"``, ``"physical"`` or a mapping of
    ``TwoLinkParameters`` fields, optional ``base``); ``shoulder_joint``, ``elbow_joint``.
    Defaults are section 2.2.3's: C = diag(7, 7), P_alpha = P_beta = 100, eps = 1 deg.
    """

    name: ClassVar[str] = "asmc_torque"
    description: ClassVar[str] = "Adaptive sliding-mode control (dissertation eq. 2.17), joint torques in N m"
    command_kinds: ClassVar[tuple[str, ...]] = ("joint",)

    Params = AsmcTorqueParams

    def __init__(self, params: AsmcTorqueParams | Mapping[str, Any], context: ControllerContext):
        params = _given(params)
        _check_keys(self.name, params, self._ASMC_KEYS)
        super().__init__(params, context)
        self._setup_vectors(context, n_commands=len(context.joints))

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        q, qd = self._state(obs)
        i = self._ref_index
        torque_period(self._z, q, qd, ref.r[i], ref.rdot[i], ref.rddot[i], self._ints, self._blob)
        self._load()
        return self._z[self._command_index]

    def compiled_step(self) -> CompiledStep | None:
        """``asmc_torque_kernel`` over the state vector (the runner's compiled loop)."""
        return self._compiled_step(asmc_torque_kernel)

def _arm26_muscle_properties(names: Sequence[str]) -> list[Thelen2003Properties]:
    from importlib.resources import files

    from arm_models.osim import read_osim

    model = read_osim(str(files("arm_models") / "data" / "arm26.osim"))
    known = {m.name: m for m in model.muscles}
    missing = [n for n in names if n not in known]
    if missing:
        raise ValueError(f"controller 'asmc': muscles {missing} are not in Arm26 ({', '.join(known)}); "
                         "pass context.extras['muscle_properties']")
    return [Thelen2003Properties(name=n, **known[n].properties) for n in names]


@register_controller
class AsmcController(_TwoLinkAsmc):
    """The chapter-2 chain: ASMC moments -> GRG forces -> backstepping -> excitations.

    Needs, besides the ASMC params of ``asmc_torque``:

    * moment arms: ``context.extras["moment_arms"]``, a callable ``q -> (mtu_lengths (M,),
      moment_arms (M, 2))`` with q and the columns in model order (shoulder, elbow), rows
      in ``context.muscles`` order, OpenSim's sign (positive when tension rotates the
      coordinate positively, r = -dl_MT/dq); otherwise
      ``arm_models.arm26.MomentArms(context.nominal).at``, which is exactly that for Arm26;
    * nominal muscles: ``context.extras["muscle_properties"]`` (Thelen2003Properties in
      ``context.muscles`` order), else ``context.nominal.muscle_properties`` (an
      ``Arm26Spec``), else Arm26's .osim file.

    ``nominal_muscle_model`` (only ``"thelen"``; default: the plant's model, so a Millard
    plant needs it said explicitly) and ``fiber_state`` (``FIBER_STATES``: ``"measured"``,
    the default, or ``"tendon_force"``: the nominal fiber lengths that carry the measured
    tendon forces, which makes the level-2 error a force error on a plant whose muscle model
    differs from the nominal one; identical on a Thelen plant).

    Params ``grg`` (``ForceDistribution.create`` arguments: ``w1``, ``w2``, ``f_min``,
    ``f_max`` (default the muscles' max isometric forces), ``force_tolerance``,
    ``max_iterations``, ``direction``) and ``backstepping`` (``BacksteppingLaw.create``
    arguments). Defaults for the ASMC layer are section 2.5's: C = diag(3, 11) (elbow,
    shoulder), P_alpha = 2, P_beta = 50, eps = 1 deg.
    """

    name: ClassVar[str] = "asmc"
    description: ClassVar[str] = "ASMC + GRG force distribution + backstepping to excitations (dissertation ch. 2)"
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle",)
    _DEFAULTS: ClassVar[Mapping[str, Any]] = {"c": (11.0, 3.0), "p_alpha": 2.0, "p_beta": 50.0}

    Params = AsmcParams

    def __init__(self, params: AsmcParams | Mapping[str, Any], context: ControllerContext):
        params = _given(params)
        _check_keys(self.name, params, self._ASMC_KEYS + ("grg", "backstepping", "anti_windup", "nominal_muscle_model",
                                                         "fiber_state"))
        super().__init__(params, context)
        self._anti_windup = bool(self.params.get("anti_windup", True))
        self._fiber_state = str(self.params.get("fiber_state", "measured"))
        if self._fiber_state not in FIBER_STATES:
            raise ValueError(
                f"controller 'asmc': fiber_state = {self._fiber_state!r}; allowed: {', '.join(FIBER_STATES)}"
            )
        # The chain inverts Thelen muscles (eqs. 2.25-2.32). A plant of another muscle model is
        # driven through Thelen nominal muscles only when the protocol says so explicitly.
        nominal_model = self.params.get("nominal_muscle_model", context.muscle_model)
        if nominal_model != "thelen":
            hint = ("" if "nominal_muscle_model" in self.params else
                    "; set nominal_muscle_model: thelen to drive this plant through Thelen nominal muscles")
            raise ValueError(f"controller 'asmc': muscle_model {nominal_model!r} unsupported as the nominal model; "
                             f"allowed: thelen{hint}")
        props = context.extras.get("muscle_properties")
        if props is None and hasattr(context.nominal, "muscle_properties"):
            table = context.nominal.muscle_properties
            missing = [m for m in context.muscles if m not in table]
            if missing:
                raise ValueError(f"controller 'asmc': context.nominal has no properties for muscles {missing}")
            props = [Thelen2003Properties(name=m, **dict(table[m])) for m in context.muscles]
        if props is None:
            props = _arm26_muscle_properties(context.muscles)
        props = list(props)
        if [p.name for p in props] != list(context.muscles):
            raise ValueError(
                f"controller 'asmc': muscle_properties names {[p.name for p in props]} differ from context.muscles "
                f"{list(context.muscles)}"
            )
        self.moment_arms = self._moment_arm_function(context)
        bs = dict(self.params.get("backstepping", {}))
        try:
            self.law = BacksteppingLaw.create(props, **bs)
        except TypeError as exc:
            raise ValueError(f"controller 'asmc': bad backstepping parameters {bs}: {exc}") from None
        grg = dict(self.params.get("grg", {}))
        bounds = grg.pop("force_bounds", "isometric")
        if bounds not in ("isometric", "constant"):
            raise ValueError(f"controller 'asmc': grg.force_bounds = {bounds!r}; allowed: isometric, constant")
        self._isometric_bounds = bounds == "isometric"
        grg.setdefault("f_min", np.zeros(len(props)))
        grg.setdefault("f_max", [p.max_isometric_force for p in props])
        try:
            self.distribution = ForceDistribution.create(**grg)
        except TypeError as exc:
            raise ValueError(f"controller 'asmc': bad grg parameters {grg}: {exc}") from None
        n = len(props)
        self._n_muscles = n
        self.bs_state = self.law.initial_state()
        self.f_prev = np.zeros(n)
        self._setup_chain_vectors(context)

    def _setup_chain_vectors(self, context: ControllerContext) -> None:
        """``_setup_vectors`` with the chain's settings and constants (``_I_M`` .., ``_B_PARAMS`` ..)
        and, when the moment arms are a ``MomentArms``' own ``at``, its compiled twin's arguments."""
        law, dist, m = self.law, self.distribution, self._n_muscles
        geometry = getattr(self.moment_arms, "__self__", None)
        self._geometry = (geometry if isinstance(geometry, MomentArms)
                          and getattr(self.moment_arms, "__func__", None) is MomentArms.at else None)
        self._setup_vectors(
            context, n_commands=m, n_muscles=m,
            chain_header=(m, law.muscles.params.shape[1], self._isometric_bounds, dist.max_iterations,
                          DIRECTIONS[dist.direction], self._anti_windup, self._fiber_state == "tendon_force"),
            chain_constants=(law.muscles.params, dist.f_min, dist.f_max, dist.w1, dist.w2,
                             np.column_stack([law.fiber_length_gain, law.fiber_length_boundary, law.activation_gain,
                                              law.activation_boundary]),
                             [dist.force_tolerance, law.cross_coupling]),
            geometry=moment_arm_arguments(self._geometry) if self._geometry is not None else None,
        )

    def _store(self) -> None:
        """``asmc_state``, ``bs_state`` and ``f_prev`` into the state vector."""
        super()._store()
        bs = self.bs_state
        for which, value in ((_Z_F_PREV, self.f_prev), (_Z_A_D, bs.a_d), (_Z_STARTED, float(bs.started))):
            self._part(which)[:] = np.ravel(value)

    def _load(self) -> None:
        super()._load()
        self.f_prev = self._part(_Z_F_PREV).copy()
        self.bs_state = BacksteppingState(self.f_prev.copy(), self._part(_Z_A_D).copy(), bool(self._part(_Z_STARTED)[0]))

    def _moment_arm_function(self, context: ControllerContext) -> MomentArmFunction:
        fn = context.extras.get("moment_arms")
        if fn is not None:
            if not callable(fn):
                raise ValueError("controller 'asmc': context.extras['moment_arms'] must be callable q_all -> (lengths, arms)")
            return fn
        return MomentArms(context.nominal).at

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        super().reset(obs, ref)
        self.bs_state = self.law.initial_state()
        self.f_prev = (np.clip(obs.tendon_force, self.distribution.f_min, self.distribution.f_max)
                       if obs.tendon_force is not None else np.zeros(self._n_muscles))
        self._store()

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        if obs.activation is None or obs.fiber_length is None:
            raise ValueError("controller 'asmc' observes the full state; Observation.activation/fiber_length are missing")
        if self._fiber_state == "tendon_force" and obs.tendon_force is None:
            raise ValueError("controller 'asmc': fiber_state 'tendon_force' needs Observation.tendon_force")
        q, qd = self._state(obs)
        lmt, arms = self.moment_arms(q)
        i = self._ref_index
        lf = np.ascontiguousarray(obs.fiber_length, dtype=float)
        force = lf if obs.tendon_force is None else np.ascontiguousarray(obs.tendon_force, dtype=float)  # unread then
        chain_period(self._z, q, qd, np.ascontiguousarray(lmt, dtype=float), np.ascontiguousarray(arms, dtype=float),
                     lf, np.ascontiguousarray(obs.activation, dtype=float), force, ref.r[i], ref.rdot[i],
                     ref.rddot[i], self._ints, self._blob, self._acc)
        self._load()
        return self._z[self._command_index]

    def compiled_step(self) -> CompiledStep | None:
        """``asmc_chain_kernel`` over the state vector (the runner's compiled loop, full-state
        observation); ``None`` when the moment arms are a Python callable (``context.extras``)
        rather than a ``MomentArms``' own ``at``."""
        return None if self._geometry is None else self._compiled_step(asmc_chain_kernel)

    def internal_names(self) -> tuple[str, ...]:
        """The ASMC's, then ``grg.iterations``, ``grg.status`` (index into ``grg.STATUS_NAMES``),
        ``force_d.<muscle>`` (N), ``activation_d.<muscle>``, ``fiber_length_d.<muscle>`` (m)."""
        m = self.context.muscles
        return (
            *super().internal_names(), "grg.iterations", "grg.status",
            *(f"force_d.{a}" for a in m), *(f"activation_d.{a}" for a in m), *(f"fiber_length_d.{a}" for a in m),
        )

    def metrics(self) -> Mapping[str, Any]:
        counts = self._acc[2:]
        samples = counts.sum()  # integers: exact
        return {
            "grg_mean_iterations": float(self._acc[0] / samples) if samples else 0.0,
            "grg_max_iterations": int(self._acc[1]),
            "grg_status_counts": {name: int(c) for name, c in zip(STATUS_NAMES, counts)},
        }
