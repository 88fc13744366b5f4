"""Adaptive predictor-based output-feedback controller (dissertation ch. 5, MIMO form 6.2).

The controller measures only the controlled outputs ``y`` (joint angles, rad) and the
command it applied. It builds autoregressive regressors from both (eqs 5.4-5.5), runs an
adaptive output predictor with fast adaptation and damping ``k(t)`` (5.10-5.12, 5.38-5.39),
and drives the *predictor* to follow the reference model (5.2, 5.8) with the simple law
(5.25); the plant follows because the prediction error is small. Under input saturation
the reference fed to the reference model is modified (5.50). With several outputs the
virtual controls are decoupled through ``F(t)`` and the ``W_ij`` filters (6.1-6.8).

Per output ``i`` (``n`` = assumed plant order, ``m`` inputs), in the dissertation's symbols:

    omega_y_i' = A_f omega_y_i - B_f y_i,        omega_u_j' = A_f omega_u_j + B_f u_j
    Phi_x_i = A_p omega_y_i - B_f y_i,           Phi_u = [A_p omega_u_1; ...; A_p omega_u_m]
    phi_i = [Phi_x_i; Phi_u; 1],  theta_i = [alpha_i; beta_i; sigma_i],  rho_i = |phi_i|^2
    x_i = [omega_y_i; y_i],  e_i = B_m' P (x_i - xhat_i)
    xhat_i' = A_m xhat_i + B_m (theta_i . phi_i + lambda_{n-1} y_i) + k_i (x_i - xhat_i)
    theta_i' = gamma Proj(theta_i, phi_i e_i)
    k_i = min(k_max, 2 sqrt(gamma h0_i) + B_m' P A_m (B_m' P)^+ + max(0, rhodot_i / rho_i))
    tau_i = -k_C,i (theta_i . phi_i + lambda_{n-1} y_i - k_g r_i)
    u = -(I_m (x) K_f) omega_u + F^{-1} (tau - zeta),   u_s = Sat(u, u_max)
    r_mod = r + (K_C k_g)^{-1} F (u_s - u)   (feeds only the reference model x_m)

with ``A_p = A_f + k_p I`` and ``K_f`` such that ``det(sI - (A_f - B_f K_f)) = Lambda(s)``.
For one output and one input ``F = 1`` and ``zeta = 0``: the SISO law (5.25).

Resolutions of the printed text (each checked in ``tests/fes_bench/controllers``):

* ``lambda`` holds the coefficients of ``Delta(s)`` with their sign: ``(s+1)^4`` gives
  ``lambda = [4 6 4 1]`` (Example 5.8.1 prints the negatives; its ``A_f``, ``A_m`` use +).
* The first row of Example 5.8.1's ``A_m`` is ``[-4 -6 -4 -1 -1]`` (printed third entry -1).
* ``k_g = -(C_m A_m^{-1} B_m)^{-1}`` (unit DC gain of the reference model) equals
  ``lambda_{n-1}`` for the structure (5.8); it is computed, and checked to be that.
* With ``P = I`` the term ``B_m' P A_m (B_m' P)^+`` of (5.38) is ``-k_p``.
* ``r`` in (5.25b) is the desired (pre-filtered) reference; the modified ``r`` of (5.50)
  equals it while unsaturated and only feeds the reference model, which the control law
  never reads.
* Chapter 6: ``K_f`` bar is ``I_m (x) K_f`` (block diagonal, as the proof of (6.5) needs;
  the printed ``1_m (x) K_f`` would couple the input filters). ``F`` is normalised by the
  diagonal ``p_ii`` as in the worked example of section 6.3.1 (``F = [[1, p12], [p21, 1]]``),
  which needs a square system (``m = p``). ``P_ij(s) = beta_ij' A_p S(s)`` equals
  ``(s + k_p) N_ij(s)`` with ``N_ij(s) = beta_ij' S(s)``; the common factor cancels in
  ``W_ij``, leaving ``W_ij = (Nbar_ij - Nbar_ii) / Nbar_ii`` of order ``l_i = n - r_i``
  (the printed realisation size ``l_i - 1`` is a typo), zero when ``r_i = n``. The ``W``
  filters are driven by the applied virtual control ``v_s = u_s + K_f omega_u``.
* Each output has its own ``alpha_i``, ``h0_i`` and ``k_i`` (chapter 6 shares one
  ``alpha``; per-output parameters keep the outputs' predictors independent and contain
  the shared case).

Integration (the adaptive loop is stiff: rates ~ sqrt(gamma h0), 600-8000 1/s here): each
controller period is split into ``substeps`` sub-steps; the new measurement is read first
and ``y`` is interpolated linearly across the period (the applied command is held, as it
was). The regressor filters, the ``rho`` filter, the pre-filter and the reference model are
linear and advance by their exact discretisation (first-order hold for ``y``, ``r``, ``rho``,
zero-order hold for ``u``). The predictor and the adaptive laws advance together by
backward Euler (L-stable, linear here, solved in closed form); the projection onto the
parameter box is enforced inside the implicit step by an active-set iteration, so the
parameters never leave their bounds. ``tests/fes_bench/controllers`` compare the 1 ms
controller with a continuous-time stiff-solver solution.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple, Sequence, Union

import numpy as np

from muscles.jit import kernel

from fes_bench.controllers.base import (
    OBSERVES_JOINT_ANGLE,
    CompiledStep,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    register_controller,
)
from fes_bench.controllers.linalg import solve_in_place
from fes_bench.controllers.lti import companion, discretize_hold, monic_polynomial
from fes_bench.protocol.schema import to_plain

# --------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------

#: Parameter defaults: the elbow set-up of section 5.9 (``h0`` is not printed there and has
#: no default). Polynomials are coefficients in descending powers of s.
DEFAULTS: Mapping[str, Any] = {
    "filter_polynomial": [1.0, 40.0, 600.0, 4000.0, 10000.0],  # Delta(s) = (s + 10)^4
    "control_polynomial": [1.0, 4.0, 5.31, 2.34, 0.0],  # Lambda(s) = s(s+1.2)(s+1.3)(s+1.5)
    "k_p": 1.0,
    "gamma": 5.0e5,
    "h0": None,
    "k_c": 100.0,
    "k_max": None,
    "rho_dot_time_constant": 0.01,  # s; rhodot = s / (0.01 s + 1) rho (Example 5.8.1)
    "p_matrix": None,  # identity
    "alpha_min": [-100.0, -100.0, -100.0, -100.0],
    "alpha_max": [100.0, 100.0, 100.0, 100.0],
    "alpha_0": [-4.0, 6.0, -4.0, 1.0],
    "beta_min": [0.0, 0.0, 0.0, -100.0],
    "beta_max": [0.0, 0.0, 0.0, 100.0],
    "beta_0": [0.0, 0.0, 0.0, 1.0],
    "sigma_min": -30.0,
    "sigma_max": 30.0,
    "sigma_0": 0.0,
    "u_max": 1.0,
    "prefilter": None,  # denominator of a unit-DC-gain reference pre-filter, e.g. [1, 2, 1]
    "substeps": 10,
}

Vector = tuple[float, ...]
#: One value for every output (input), or one per output.
PerOutput = Union[float, Vector]
#: One row for every output, or one row per output.
Rows = Union[Vector, tuple[Vector, ...]]


@dataclass(frozen=True)
class PredictorParams:
    """The ``predictor`` controller's parameters (keys and defaults of ``DEFAULTS``; section 5.9).

    Types only: ``PredictorDesign.from_params`` checks the values (Hurwitz polynomials, bounds
    containing the initial values, relative degree >= 2) when the sample time and the number
    of outputs are known (``validate_params``). Polynomials are coefficients in descending
    powers of s; ``h0`` has no default (section 5.9 does not print it).
    """

    filter_polynomial: Vector = tuple(DEFAULTS["filter_polynomial"])
    control_polynomial: Vector = tuple(DEFAULTS["control_polynomial"])
    k_p: float = DEFAULTS["k_p"]
    gamma: float = DEFAULTS["gamma"]
    h0: PerOutput | None = None
    k_c: PerOutput = DEFAULTS["k_c"]
    k_max: float | None = None
    rho_dot_time_constant: float = DEFAULTS["rho_dot_time_constant"]
    p_matrix: tuple[Vector, ...] | None = None
    alpha_min: Rows = tuple(DEFAULTS["alpha_min"])
    alpha_max: Rows = tuple(DEFAULTS["alpha_max"])
    alpha_0: Rows = tuple(DEFAULTS["alpha_0"])
    beta_min: Rows | None = tuple(DEFAULTS["beta_min"])
    beta_max: Rows | None = tuple(DEFAULTS["beta_max"])
    beta_0: Rows | None = tuple(DEFAULTS["beta_0"])
    sigma_min: PerOutput = DEFAULTS["sigma_min"]
    sigma_max: PerOutput = DEFAULTS["sigma_max"]
    sigma_0: PerOutput = DEFAULTS["sigma_0"]
    u_max: PerOutput = DEFAULTS["u_max"]
    prefilter: Vector | None = None
    substeps: int = DEFAULTS["substeps"]


@dataclass(frozen=True)
class PredictorMimoParams(PredictorParams):
    """``predictor_mimo``: as ``PredictorParams``, but the ``beta`` bounds and initial values
    (one row of ``n m`` per output, with the decoupling) have no default."""

    beta_min: Rows | None = None
    beta_max: Rows | None = None
    beta_0: Rows | None = None


def params_mapping(params: Any) -> dict[str, Any]:
    """A ``PredictorParams`` as the plain mapping ``PredictorDesign.from_params`` takes (a mapping
    is passed through)."""
    return to_plain(params) if dataclasses.is_dataclass(params) else dict(params)


#: Keys without a default for several outputs (the SISO bounds above do not decouple).
_MIMO_REQUIRED = ("beta_min", "beta_max", "beta_0")
#: Keys whose ``None`` default means "none" rather than "required".
_OPTIONAL = ("k_max", "p_matrix", "prefilter")


def _as_array(value: Any, owner: str, key: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {key} must be numeric, got {value!r}") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{owner}: {key} must be finite, got {value!r}")
    return a


def _positive(value: Any, owner: str, key: str) -> float:
    a = _as_array(value, owner, key)
    if a.ndim != 0 or not a > 0.0:
        raise ValueError(f"{owner}: {key} must be a positive number, got {value!r}")
    return float(a)


def _per(value: Any, count: int, owner: str, key: str, *, positive: bool = False) -> np.ndarray:
    """A scalar (broadcast) or one value per output/input."""
    a = _as_array(value, owner, key)
    if a.ndim == 0:
        a = np.full(count, float(a))
    if a.shape != (count,):
        raise ValueError(f"{owner}: {key} must be a number or a list of {count}, got shape {a.shape}")
    if positive and not np.all(a > 0.0):
        raise ValueError(f"{owner}: {key} must be positive, got {a.tolist()}")
    return a


def _rows(value: Any, rows: int, cols: int, owner: str, key: str, *, broadcast: bool = True) -> np.ndarray:
    """A (rows, cols) array, or one (cols,) row (used for every row if ``broadcast``)."""
    a = _as_array(value, owner, key)
    if a.shape == (cols,) and (broadcast or rows == 1):
        return np.tile(a, (rows, 1))
    if a.shape != (rows, cols):
        want = f"({cols},) or ({rows}, {cols})" if broadcast or rows == 1 else f"({rows}, {cols})"
        raise ValueError(f"{owner}: {key} must have shape {want}, got {a.shape}")
    return a.copy()


# --------------------------------------------------------------------------------------
# Design
# --------------------------------------------------------------------------------------


class _Layout(NamedTuple):
    """Offsets of the named blocks inside ``PredictorState.vector``."""

    omega_y: slice
    omega_u: slice
    x_hat: slice
    theta: slice
    rho_filter: slice
    rho_prev: slice
    k: slice
    prefilter: slice
    x_m: slice
    vartheta: slice
    y_prev: slice
    r_prev: slice
    r_filtered: slice
    r_modified: slice
    u: slice
    u_saturated: slice
    size: int


def _make_layout(n: int, p: int, m: int, q: int, n_pf: int, n_w: int) -> _Layout:
    sizes = (
        ("omega_y", p * n),
        ("omega_u", m * n),
        ("x_hat", p * (n + 1)),
        ("theta", p * q),
        ("rho_filter", p),
        ("rho_prev", p),
        ("k", p),
        ("prefilter", p * n_pf),
        ("x_m", p * (n + 1)),
        ("vartheta", p * m * n_w),
        ("y_prev", p),
        ("r_prev", p),
        ("r_filtered", p),
        ("r_modified", p),
        ("u", m),
        ("u_saturated", m),
    )
    out: dict[str, slice] = {}
    start = 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    return _Layout(size=start, **out)


# Integer header of the kernel's parameter block (``PredictorDesign.ints``).
_I_N, _I_P, _I_M, _I_Q, _I_NPF, _I_NW, _I_SUB = range(7)
# Scalar header of the float block (``PredictorDesign.blob_for``), then matrices.
_F_H, _F_GAMMA, _F_KMAX, _F_KG, _F_LAM0, _F_RA, _F_RB0, _F_RB1, _F_TAU, _F_PFC0 = range(10)
_N_SCALARS = 10


@dataclass(frozen=True)
class PredictorDesign:
    """Every constant of the controller, built from validated parameters (``from_params``).

    Attributes (``n`` assumed plant order, ``p`` outputs, ``m`` inputs, ``q = n + n m + 1``
    adaptive parameters per output, ordered ``[alpha (n), beta_1 .. beta_m (n each), sigma]``):
        filter_polynomial: monic ``Delta(s)``; ``lam`` its coefficients below the leading 1.
        a_f, b_f: companion filter (5.5); ``a_p = a_f + k_p I``.
        a_m, b_m, c_m: one output's reference model (5.8), state ``[omega_y_i; y_i]``.
        k_g: reference-model DC gain compensation (5.2), equal to ``lam[0]``.
        k_f: ``Lambda(s) = det(sI - (A_f - B_f K_f))`` (5.27).
        gamma, h0, k_c, k_max, rho_dot_time_constant: adaptation, damping and control gains.
        k_base: the constant part of (5.38), ``2 sqrt(gamma h0) + B_m' P A_m (B_m' P)^+``.
        p_matrix: ``P`` of one output's block; ``p_row = B_m' P``.
        theta_min, theta_max, theta_0: (p, q) projection bounds and initial values.
        relative_degree: (p,) ``r_i``, from the zero pattern of the beta bounds.
        u_max: (m,) input saturation; ``prefilter``: monic denominator or None.
        sample_time, substeps: controller period (s) and implicit sub-steps per period.
    """

    n: int
    n_outputs: int
    n_inputs: int
    filter_polynomial: np.ndarray
    control_polynomial: np.ndarray
    lam: np.ndarray
    a_f: np.ndarray
    b_f: np.ndarray
    a_p: np.ndarray
    a_m: np.ndarray
    b_m: np.ndarray
    c_m: np.ndarray
    k_p: float
    k_g: float
    k_f: np.ndarray
    gamma: float
    h0: np.ndarray
    k_c: np.ndarray
    k_max: float
    rho_dot_time_constant: float
    k_base: np.ndarray
    p_matrix: np.ndarray
    p_row: np.ndarray
    theta_min: np.ndarray
    theta_max: np.ndarray
    theta_0: np.ndarray
    relative_degree: np.ndarray
    u_max: np.ndarray
    prefilter: np.ndarray | None
    sample_time: float
    substeps: int
    layout: _Layout = field(repr=False)
    ints: np.ndarray = field(repr=False)
    _blobs: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_params(self) -> int:
        """Adaptive parameters per output, ``q = n + n m + 1``."""
        return self.n + self.n * self.n_inputs + 1

    @classmethod
    def from_params(
        cls,
        params: Mapping[str, Any],
        sample_time: float,
        n_outputs: int = 1,
        owner: str = "predictor",
    ) -> PredictorDesign:
        """Validate ``params`` (keys of ``DEFAULTS``) and build every matrix.

        Designs are cached by their parameters (building one costs several matrix
        exponentials; a study builds the same design hundreds of times). A design is read-only
        apart from its per-period blob cache, so controllers may share it.

        Raises:
            ValueError: as ``build``.
        """
        try:
            key = (json.dumps(params, sort_keys=True, default=_jsonable), float(sample_time), int(n_outputs), owner)
        except (TypeError, ValueError):
            key = None
        if key is not None and key in _DESIGN_CACHE:
            return _DESIGN_CACHE[key]
        design = cls.build(params, sample_time, n_outputs, owner)
        if key is not None:
            if len(_DESIGN_CACHE) >= 64:
                _DESIGN_CACHE.pop(next(iter(_DESIGN_CACHE)))
            _DESIGN_CACHE[key] = design
        return design

    @classmethod
    def build(
        cls,
        params: Mapping[str, Any],
        sample_time: float,
        n_outputs: int = 1,
        owner: str = "predictor",
    ) -> PredictorDesign:
        """Validate ``params`` and build every matrix (uncached ``from_params``).

        Raises:
            ValueError: unknown key, missing ``h0``, wrong shape, non-Hurwitz polynomial,
                bounds not containing the initial values, or a relative degree below 2.
        """
        unknown = sorted(set(params) - set(DEFAULTS))
        if unknown:
            raise ValueError(f"{owner}: unknown parameter(s) {unknown}; valid: {sorted(DEFAULTS)}")
        p = int(n_outputs)
        if p < 1:
            raise ValueError(f"{owner}: needs at least one output, got {n_outputs}")
        m = p
        required = [key for key in DEFAULTS if DEFAULTS[key] is None and key not in _OPTIONAL]
        if p > 1:
            required += _MIMO_REQUIRED
        for key in required:
            if params.get(key) is None:
                raise ValueError(f"{owner}: parameter {key} is required")
        par = {**DEFAULTS, **params}
        dt = _positive(sample_time, owner, "sample_time")

        delta = monic_polynomial(par["filter_polynomial"], owner, "filter_polynomial")
        n = delta.size - 1
        if n < 2:
            raise ValueError(f"{owner}: filter_polynomial must have degree >= 2 (relative degree >= 2), got {n}")
        big_lambda = monic_polynomial(par["control_polynomial"], owner, "control_polynomial", degree=n, allow_origin=True)
        lam = delta[1:].copy()
        a_f, b_f = companion(delta)
        k_p = _positive(par["k_p"], owner, "k_p")
        a_p = a_f + k_p * np.eye(n)
        a_m = np.zeros((n + 1, n + 1))
        a_m[:n, :n] = a_f
        a_m[:n, n] = -b_f
        a_m[n, :n] = -lam @ a_p
        a_m[n, n] = -k_p
        b_m = np.zeros(n + 1)
        b_m[n] = 1.0
        c_m = b_m.copy()
        k_g = float(-1.0 / (c_m @ np.linalg.solve(a_m, b_m)))
        k_f = big_lambda[1:] - lam

        gamma = _positive(par["gamma"], owner, "gamma")
        h0 = _per(par["h0"], p, owner, "h0", positive=True)
        k_c = _per(par["k_c"], p, owner, "k_c", positive=True)
        k_max = math.inf if par["k_max"] is None else _positive(par["k_max"], owner, "k_max")
        tau = _positive(par["rho_dot_time_constant"], owner, "rho_dot_time_constant")

        if par["p_matrix"] is None:
            p_matrix = np.eye(n + 1)
        else:
            p_matrix = _as_array(par["p_matrix"], owner, "p_matrix")
            if p_matrix.shape != (n + 1, n + 1):
                raise ValueError(f"{owner}: p_matrix must have shape ({n + 1}, {n + 1}), got {p_matrix.shape}")
            if not np.allclose(p_matrix, p_matrix.T) or np.min(np.linalg.eigvalsh(p_matrix)) <= 0.0:
                raise ValueError(f"{owner}: p_matrix must be symmetric positive definite")
        p_row = b_m @ p_matrix
        p_row_pinv = p_row / (p_row @ p_row)
        k_base = 2.0 * np.sqrt(gamma * h0) + float(p_row @ a_m @ p_row_pinv)

        q = n + n * m + 1
        lo = np.zeros((p, q))
        hi = np.zeros((p, q))
        th0 = np.zeros((p, q))
        lo[:, :n] = _rows(par["alpha_min"], p, n, owner, "alpha_min")
        hi[:, :n] = _rows(par["alpha_max"], p, n, owner, "alpha_max")
        th0[:, :n] = _rows(par["alpha_0"], p, n, owner, "alpha_0")
        lo[:, n : q - 1] = _rows(par["beta_min"], p, n * m, owner, "beta_min", broadcast=False)
        hi[:, n : q - 1] = _rows(par["beta_max"], p, n * m, owner, "beta_max", broadcast=False)
        th0[:, n : q - 1] = _rows(par["beta_0"], p, n * m, owner, "beta_0", broadcast=False)
        lo[:, q - 1] = _per(par["sigma_min"], p, owner, "sigma_min")
        hi[:, q - 1] = _per(par["sigma_max"], p, owner, "sigma_max")
        th0[:, q - 1] = _per(par["sigma_0"], p, owner, "sigma_0")
        groups = (("alpha", slice(0, n)), ("beta", slice(n, q - 1)), ("sigma", slice(q - 1, q)))
        for name, sl in groups:
            if np.any(lo[:, sl] > hi[:, sl]):
                raise ValueError(f"{owner}: {name}_min must not exceed {name}_max")
            if np.any(th0[:, sl] < lo[:, sl]) or np.any(th0[:, sl] > hi[:, sl]):
                raise ValueError(f"{owner}: {name}_0 must lie within [{name}_min, {name}_max]")

        relative_degree = np.zeros(p, dtype=np.int64)
        for i in range(p):
            degrees = []
            for j in range(m):
                blk = slice(n + j * n, n + (j + 1) * n)
                free = np.flatnonzero((lo[i, blk] != 0.0) | (hi[i, blk] != 0.0))
                if free.size == 0:
                    raise ValueError(f"{owner}: beta bounds of output {i}, input {j} are all zero")
                degrees.append(int(free[0]) + 1)
            if min(degrees) < 2:
                raise ValueError(
                    f"{owner}: beta_min/beta_max must fix the first beta entry of every input block at 0 "
                    f"(relative degree >= 2, Lemma 5.4.2); output {i} has relative degrees {degrees}"
                )
            if len(set(degrees)) != 1:
                raise ValueError(
                    f"{owner}: every input must have the same relative degree for output {i} "
                    f"(Assumption 6.2.1); beta bounds give {degrees}"
                )
            relative_degree[i] = degrees[0]
            if p > 1:
                lead = n + i * n + degrees[0] - 1
                if lo[i, lead] <= 0.0 <= hi[i, lead]:
                    raise ValueError(
                        f"{owner}: beta bounds of the diagonal high-frequency gain (output {i}, input {i}, "
                        f"entry {degrees[0] - 1}) must exclude 0 so that F(t) is defined (6.2a)"
                    )

        u_max = _per(par["u_max"], m, owner, "u_max", positive=True)
        prefilter = None
        if par["prefilter"] is not None:
            prefilter = monic_polynomial(par["prefilter"], owner, "prefilter")
        substeps = par["substeps"]
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ValueError(f"{owner}: substeps must be a positive integer, got {substeps!r}")

        n_pf = 0 if prefilter is None else prefilter.size - 1
        n_w = int(n - relative_degree.min()) if p > 1 else 0
        layout = _make_layout(n, p, m, q, n_pf, n_w)
        ints = np.array([n, p, m, q, n_pf, n_w, int(substeps)] + relative_degree.tolist(), dtype=np.int64)
        design = cls(
            n=n,
            n_outputs=p,
            n_inputs=m,
            filter_polynomial=delta,
            control_polynomial=big_lambda,
            lam=lam,
            a_f=a_f,
            b_f=b_f,
            a_p=a_p,
            a_m=a_m,
            b_m=b_m,
            c_m=c_m,
            k_p=k_p,
            k_g=k_g,
            k_f=k_f,
            gamma=gamma,
            h0=h0,
            k_c=k_c,
            k_max=k_max,
            rho_dot_time_constant=tau,
            k_base=k_base,
            p_matrix=p_matrix,
            p_row=p_row,
            theta_min=lo,
            theta_max=hi,
            theta_0=th0,
            relative_degree=relative_degree,
            u_max=u_max,
            prefilter=prefilter,
            sample_time=dt,
            substeps=int(substeps),
            layout=layout,
            ints=ints,
        )
        for arr in (delta, big_lambda, lam, a_f, b_f, a_p, a_m, b_m, c_m, k_f, h0, k_c, k_base, p_matrix, p_row, lo, hi, th0, relative_degree, u_max, ints):
            arr.setflags(write=False)
        design.blob_for(dt)
        return design

    def augmented_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The full reference model ``(A_m, B_m, C_m)`` of (5.8), state ``[vec(omega_y); y]``."""
        n, p = self.n, self.n_outputs
        a = np.zeros((n * p + p, n * p + p))
        a[: n * p, : n * p] = np.kron(np.eye(p), self.a_f)
        a[: n * p, n * p :] = -np.kron(np.eye(p), self.b_f.reshape(n, 1))
        a[n * p :, : n * p] = -np.kron(np.eye(p), (self.lam @ self.a_p).reshape(1, n))
        a[n * p :, n * p :] = -self.k_p * np.eye(p)
        b = np.zeros((n * p + p, p))
        b[n * p :, :] = np.eye(p)
        return a, b, b.T.copy()

    def blob_for(self, dt: float) -> np.ndarray:
        """The kernel's float block for a controller period ``dt`` (cached per ``dt``)."""
        key = float(dt)
        blob = self._blobs.get(key)
        if blob is None:
            blob = _pack_blob(self, key)
            self._blobs[key] = blob
        return blob


_DESIGN_CACHE: dict[tuple, PredictorDesign] = {}


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return dict(value)
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"not serialisable: {type(value).__name__}")


def _pack_blob(d: PredictorDesign, dt: float) -> np.ndarray:
    """Scalars, then matrices in the order ``predictor_kernel`` unpacks them."""
    h = dt / d.substeps
    ad_f, g0_f, g1_f = discretize_hold(d.a_f, d.b_f, h)
    tau = d.rho_dot_time_constant
    ra = math.exp(-h / tau)
    # First-order hold of w' = (rho - w) / tau over one sub-step.
    rb1 = 1.0 - (tau / h) * (1.0 - ra)
    rb0 = (tau / h) * (1.0 - ra) - ra
    ad_m, g0_m, g1_m = discretize_hold(d.a_m, d.b_m, dt)
    if d.prefilter is None:
        ad_pf = g0_pf = g1_pf = np.zeros(0)
        pf_c0 = 1.0
    else:
        a_pf, b_pf = companion(d.prefilter)
        ad_pf, g0_pf, g1_pf = discretize_hold(a_pf, b_pf, dt)
        pf_c0 = float(d.prefilter[-1])
    scalars = np.zeros(_N_SCALARS)
    scalars[_F_H] = h
    scalars[_F_GAMMA] = d.gamma
    scalars[_F_KMAX] = d.k_max
    scalars[_F_KG] = d.k_g
    scalars[_F_LAM0] = d.lam[0]
    scalars[_F_RA], scalars[_F_RB0], scalars[_F_RB1], scalars[_F_TAU] = ra, rb0, rb1, tau
    scalars[_F_PFC0] = pf_c0
    parts = [
        scalars,
        ad_f.ravel(),
        g0_f,
        g1_f,
        d.a_p.ravel(),
        d.a_m.ravel(),
        d.p_row,
        d.theta_min.ravel(),
        d.theta_max.ravel(),
        d.k_f,
        d.u_max,
        d.k_c,
        d.k_base,
        np.asarray(ad_pf).ravel(),
        np.asarray(g0_pf).ravel(),
        np.asarray(g1_pf).ravel(),
        ad_m.ravel(),
        g0_m,
        g1_m,
    ]
    blob = np.concatenate(parts).astype(np.float64)
    blob.setflags(write=False)
    return blob


# --------------------------------------------------------------------------------------
# State
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PredictorState:
    """The controller's state at one sample, packed in ``vector`` (see ``_Layout``).

    Named views (read-only copies are cheap: use them for inspection and tests):
    ``omega_y`` (p, n), ``omega_u`` (m, n), ``x_hat`` (p, n+1), ``theta`` (p, q), ``x_m``
    (p, n+1), ``k`` (p,), ``r_filtered``, ``r_modified`` (p,), ``u``, ``u_saturated`` (m,).
    """

    vector: np.ndarray
    layout: _Layout = field(repr=False)

    def _block(self, name: str, rows: int) -> np.ndarray:
        return self.vector[getattr(self.layout, name)].reshape(rows, -1)

    @property
    def omega_y(self) -> np.ndarray:
        return self._block("omega_y", self._p)

    @property
    def omega_u(self) -> np.ndarray:
        return self._block("omega_u", self._m)

    @property
    def x_hat(self) -> np.ndarray:
        return self._block("x_hat", self._p)

    @property
    def theta(self) -> np.ndarray:
        return self._block("theta", self._p)

    @property
    def x_m(self) -> np.ndarray:
        return self._block("x_m", self._p)

    @property
    def k(self) -> np.ndarray:
        return self.vector[self.layout.k]

    @property
    def r_filtered(self) -> np.ndarray:
        return self.vector[self.layout.r_filtered]

    @property
    def r_modified(self) -> np.ndarray:
        return self.vector[self.layout.r_modified]

    @property
    def u(self) -> np.ndarray:
        return self.vector[self.layout.u]

    @property
    def u_saturated(self) -> np.ndarray:
        return self.vector[self.layout.u_saturated]

    @property
    def _p(self) -> int:
        return self.layout.k.stop - self.layout.k.start

    @property
    def _m(self) -> int:
        return self.layout.u.stop - self.layout.u.start


class PredictorInternals(NamedTuple):
    """Signals of one sample (views into the state; rad unless stated)."""

    y_m: np.ndarray  # (p,) reference-model output
    y_hat: np.ndarray  # (p,) predictor output
    theta: np.ndarray  # (p, q) adaptive parameters [alpha, beta, sigma]
    k: np.ndarray  # (p,) damping k(t) (1/s)
    r_filtered: np.ndarray  # (p,) pre-filtered desired reference
    r_modified: np.ndarray  # (p,) reference fed to the reference model (5.50)
    u: np.ndarray  # (m,) unsaturated control (5.25 / 6.1)


def initial_state(
    design: PredictorDesign,
    y0: Sequence[float] | np.ndarray,
    r0: Sequence[float] | np.ndarray,
    u0: Sequence[float] | np.ndarray | None = None,
) -> PredictorState:
    """The state at ``t = 0``: every filter at rest for the measured ``y0``, desired ``r0``
    and applied command ``u0`` (default 0); ``xhat(0) = x(0)``, ``x_m(0) = x(0)`` (the
    reference model starts from the measured posture), ``theta(0) = theta_0``."""
    d = design
    n, p, m, L = d.n, d.n_outputs, d.n_inputs, d.layout
    y0 = _vector(y0, p, "y0")
    r0 = _vector(r0, p, "r0")
    u0 = np.zeros(m) if u0 is None else _vector(u0, m, "u0")
    z = np.zeros(L.size)
    # At rest: A_f w = B_f y  =>  w = -e_n y / lambda_0 (and +e_n u / lambda_0 for omega_u).
    wy = np.zeros((p, n))
    wy[:, n - 1] = -y0 / d.lam[-1]
    wu = np.zeros((m, n))
    wu[:, n - 1] = u0 / d.lam[-1]
    z[L.omega_y] = wy.ravel()
    z[L.omega_u] = wu.ravel()
    x0 = np.concatenate([wy, y0[:, None]], axis=1)
    z[L.x_hat] = x0.ravel()
    z[L.x_m] = x0.ravel()
    z[L.theta] = d.theta_0.ravel()
    phi_u = (wu @ d.a_p.T).ravel()
    rho = np.empty(p)
    for i in range(p):
        phi_x = d.a_p @ wy[i] - d.b_f * y0[i]
        rho[i] = phi_x @ phi_x + phi_u @ phi_u + 1.0
    z[L.rho_filter] = rho
    z[L.rho_prev] = rho
    z[L.k] = np.minimum(d.k_base, d.k_max)
    if d.prefilter is not None:
        n_pf = d.prefilter.size - 1
        pf = np.zeros((p, n_pf))
        pf[:, -1] = r0 / d.prefilter[-1]
        z[L.prefilter] = pf.ravel()
    z[L.y_prev] = y0
    z[L.r_prev] = r0
    z[L.r_filtered] = r0
    z[L.r_modified] = r0
    z[L.u] = u0
    z[L.u_saturated] = u0
    return PredictorState(z, L)


def _vector(value: Any, size: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape != (size,):
        raise ValueError(f"predictor: {name} must have {size} entries, got {a.shape}")
    return a


def predictor_step(
    design: PredictorDesign,
    state: PredictorState,
    y_measured: np.ndarray,
    u_applied: np.ndarray,
    r_desired: np.ndarray,
    dt: float,
) -> tuple[PredictorState, np.ndarray, PredictorInternals]:
    """Advance the controller by ``dt`` to the new sample and return its command.

    Args:
        y_measured: (p,) outputs measured at the new sample (rad).
        u_applied: (m,) command applied (after saturation) since the previous sample.
        r_desired: (p,) desired reference at the new sample (before the pre-filter).
        dt: time since the previous sample (s); 0 only recomputes the command (first sample).

    Returns:
        The new state, the saturated command ``u_s`` (m,) for the next period, internals.
    """
    z = state.vector.copy()
    u = _advance(design, z, y_measured, u_applied, r_desired, dt)
    new = PredictorState(z, design.layout)
    return new, u, _internals(design, z)


_NO_METRICS = np.zeros(0)


def _advance(
    design: PredictorDesign,
    z: np.ndarray,
    y_measured: np.ndarray,
    u_applied: np.ndarray,
    r_desired: np.ndarray,
    dt: float,
) -> np.ndarray:
    """In-place ``predictor_step`` on the state vector ``z``; returns a copy of ``u_s``."""
    if dt < 0.0 or not math.isfinite(dt):
        raise ValueError(f"predictor: dt must be >= 0, got {dt}")
    blob = design.blob_for(design.sample_time if dt == 0.0 else dt)
    predictor_kernel(
        z,
        np.asarray(y_measured, dtype=np.float64),
        np.asarray(u_applied, dtype=np.float64),
        np.asarray(r_desired, dtype=np.float64),
        dt > 0.0,
        design.ints,
        blob,
        _NO_METRICS,
    )
    return z[design.layout.u_saturated].copy()


def _internals(design: PredictorDesign, z: np.ndarray) -> PredictorInternals:
    L, n, p = design.layout, design.n, design.n_outputs
    x_hat = z[L.x_hat].reshape(p, n + 1)
    x_m = z[L.x_m].reshape(p, n + 1)
    return PredictorInternals(
        y_m=x_m[:, n],
        y_hat=x_hat[:, n],
        theta=z[L.theta].reshape(p, -1),
        k=z[L.k],
        r_filtered=z[L.r_filtered],
        r_modified=z[L.r_modified],
        u=z[L.u],
    )


# --------------------------------------------------------------------------------------
# Compiled kernel
# --------------------------------------------------------------------------------------


@kernel
def _regressor(
    phi: np.ndarray, a_p: np.ndarray, wy: np.ndarray, y: float, wu: np.ndarray, n: int, m: int
) -> float:
    """``phi = [A_p w_y - B_f y; A_p w_u1; ...; A_p w_um; 1]``; returns ``rho = |phi|^2``."""
    for r in range(n):
        s = 0.0
        for c in range(n):
            s += a_p[r, c] * wy[c]
        phi[r] = s
    phi[0] -= y
    for j in range(m):
        for r in range(n):
            s = 0.0
            for c in range(n):
                s += a_p[r, c] * wu[j * n + c]
            phi[n + j * n + r] = s
    phi[n + n * m] = 1.0
    rho = 0.0
    for r in range(n + n * m + 1):
        rho += phi[r] * phi[r]
    return rho


@kernel
def predictor_kernel(
    z: np.ndarray,
    y_new: np.ndarray,
    u_app: np.ndarray,
    r_new: np.ndarray,
    integrate: bool,
    ints: np.ndarray,
    blob: np.ndarray,
    metrics: np.ndarray,
) -> None:
    """Advance the state vector ``z`` in place (see ``predictor_step``).

    ``metrics`` (empty, or ``1 + 3 p`` long) accumulates run metrics: samples, saturated
    samples per input, squared prediction and model-following errors per output.
    """
    n = ints[_I_N]
    p = ints[_I_P]
    m = ints[_I_M]
    q = ints[_I_Q]
    n_pf = ints[_I_NPF]
    n_w = ints[_I_NW]
    n_sub = ints[_I_SUB]
    rel = ints[7 : 7 + p]
    n1 = n + 1
    h = blob[_F_H]
    gamma = blob[_F_GAMMA]
    k_max = blob[_F_KMAX]
    k_g = blob[_F_KG]
    lam0 = blob[_F_LAM0]
    ra = blob[_F_RA]
    rb0 = blob[_F_RB0]
    rb1 = blob[_F_RB1]
    tau = blob[_F_TAU]
    pf_c0 = blob[_F_PFC0]
    o = _N_SCALARS
    ad_f = blob[o : o + n * n].reshape((n, n))
    o += n * n
    g0_f = blob[o : o + n]
    o += n
    g1_f = blob[o : o + n]
    o += n
    a_p = blob[o : o + n * n].reshape((n, n))
    o += n * n
    a_m = blob[o : o + n1 * n1].reshape((n1, n1))
    o += n1 * n1
    p_row = blob[o : o + n1]
    o += n1
    th_min = blob[o : o + p * q].reshape((p, q))
    o += p * q
    th_max = blob[o : o + p * q].reshape((p, q))
    o += p * q
    k_f = blob[o : o + n]
    o += n
    u_max = blob[o : o + m]
    o += m
    k_c = blob[o : o + p]
    o += p
    k_base = blob[o : o + p]
    o += p
    ad_pf = blob[o : o + n_pf * n_pf].reshape((n_pf, n_pf))
    o += n_pf * n_pf
    g0_pf = blob[o : o + n_pf]
    o += n_pf
    g1_pf = blob[o : o + n_pf]
    o += n_pf
    ad_m = blob[o : o + n1 * n1].reshape((n1, n1))
    o += n1 * n1
    g0_m = blob[o : o + n1]
    o += n1
    g1_m = blob[o : o + n1]

    # State blocks (views into z), in _make_layout order.
    o = 0
    wy = z[o : o + p * n]
    o += p * n
    wu = z[o : o + m * n]
    o += m * n
    xh = z[o : o + p * n1]
    o += p * n1
    th = z[o : o + p * q]
    o += p * q
    rho_w = z[o : o + p]
    o += p
    rho_prev = z[o : o + p]
    o += p
    k_now = z[o : o + p]
    o += p
    pf = z[o : o + p * n_pf]
    o += p * n_pf
    xm = z[o : o + p * n1]
    o += p * n1
    vt = z[o : o + p * m * n_w]
    o += p * m * n_w
    y_prev = z[o : o + p]
    o += p
    r_prev = z[o : o + p]
    o += p
    r_f = z[o : o + p]
    o += p
    r_mod = z[o : o + p]
    o += p
    u_out = z[o : o + m]
    o += m
    u_sat = z[o : o + m]

    # One scratch allocation, carved into the work arrays.
    nt = max(n1, n_pf)
    nw1 = max(n_w, 1)
    work = np.empty(3 * q + nt + 3 * n1 + n1 * n1 + nw1 * nw1 + nw1 + 2 * p + 2 * p * m + m)
    o = 0
    phi = work[o : o + q]
    o += q
    th_old = work[o : o + q]
    o += q
    tmp = work[o : o + nt]
    o += nt
    x = work[o : o + n1]
    o += n1
    emat = work[o : o + n1 * n1].reshape((n1, n1))
    o += n1 * n1
    rhs = work[o : o + 2 * n1].reshape((n1, 2))
    o += 2 * n1
    wmat = work[o : o + nw1 * nw1].reshape((nw1, nw1))
    o += nw1 * nw1
    wrhs = work[o : o + nw1].reshape((nw1, 1))
    o += nw1
    tau_c = work[o : o + p]
    o += p
    r_mod_prev = work[o : o + p]
    o += p
    fmat = work[o : o + p * m].reshape((p, m))
    o += p * m
    fcopy = work[o : o + p * m].reshape((p, m))
    o += p * m
    v_hat = work[o : o + m].reshape((m, 1))
    o += m
    free = work[o : o + q]  # 1.0 while a parameter is free in the active-set iteration

    if integrate:
        for s in range(n_sub):
            f0 = s / n_sub
            f1 = (s + 1) / n_sub
            # Regressor filters (5.4): exact, y linear over the period, u held.
            for i in range(p):
                ya = y_prev[i] + f0 * (y_new[i] - y_prev[i])
                yb = y_prev[i] + f1 * (y_new[i] - y_prev[i])
                for r in range(n):
                    acc = 0.0
                    for c in range(n):
                        acc += ad_f[r, c] * wy[i * n + c]
                    tmp[r] = acc - g0_f[r] * ya - g1_f[r] * yb
                for r in range(n):
                    wy[i * n + r] = tmp[r]
            for j in range(m):
                for r in range(n):
                    acc = 0.0
                    for c in range(n):
                        acc += ad_f[r, c] * wu[j * n + c]
                    tmp[r] = acc + (g0_f[r] + g1_f[r]) * u_app[j]
                for r in range(n):
                    wu[j * n + r] = tmp[r]
            # Predictor and adaptive laws (5.10)-(5.12): backward Euler at t_{s+1}.
            for i in range(p):
                yb = y_prev[i] + f1 * (y_new[i] - y_prev[i])
                rho = _regressor(phi, a_p, wy[i * n : (i + 1) * n], yb, wu, n, m)
                w = ra * rho_w[i] + rb0 * rho_prev[i] + rb1 * rho
                rho_w[i] = w
                rho_prev[i] = rho
                rho_dot = (rho - w) / tau
                k = k_base[i] + max(0.0, rho_dot / rho)
                if k > k_max:
                    k = k_max
                k_now[i] = k
                for r in range(n):
                    x[r] = wy[i * n + r]
                x[n] = yb
                xhi = xh[i * n1 : (i + 1) * n1]
                thi = th[i * q : (i + 1) * q]
                thphi = 0.0
                for c in range(q):
                    thphi += thi[c] * phi[c]
                for r in range(n1):
                    for c in range(n1):
                        emat[r, c] = -h * a_m[r, c]
                    emat[r, r] += 1.0 + h * k
                    rhs[r, 0] = xhi[r] + h * k * x[r]
                    rhs[r, 1] = 0.0
                rhs[n, 0] += h * (thphi + lam0 * yb)
                rhs[n, 1] = 1.0
                solve_in_place(emat, rhs)
                pa = 0.0
                pc = 0.0
                px = 0.0
                for r in range(n1):
                    pa += p_row[r] * rhs[r, 0]
                    pc += p_row[r] * rhs[r, 1]
                    px += p_row[r] * x[r]
                # Active set for the projection: parameters that would leave the box are
                # held on their bound and the implicit step is re-solved without them.
                for c in range(q):
                    th_old[c] = thi[c]
                    free[c] = 1.0
                rho_free = rho
                s_fix = 0.0
                kappa = 0.0
                s_tot = 0.0
                pi = 0.0
                e = 0.0
                for _ in range(q + 1):
                    kappa = h * h * gamma * rho_free
                    s_tot = kappa * px + h * s_fix
                    pi = (pa + pc * s_tot) / (1.0 + kappa * pc)
                    e = px - pi
                    changed = False
                    for c in range(q):
                        if free[c] != 0.0:
                            cand = th_old[c] + h * gamma * phi[c] * e
                            lo = th_min[i, c]
                            hi = th_max[i, c]
                            if cand > hi or cand < lo:
                                bound = hi if cand > hi else lo
                                free[c] = 0.0
                                s_fix += (bound - th_old[c]) * phi[c]
                                rho_free -= phi[c] * phi[c]
                                thi[c] = bound
                                changed = True
                    if not changed:
                        break
                for c in range(q):
                    if free[c] != 0.0:
                        thi[c] = th_old[c] + h * gamma * phi[c] * e
                for r in range(n1):
                    xhi[r] = rhs[r, 0] + rhs[r, 1] * (s_tot - kappa * pi)
            # W_ij filters (6.3), backward Euler, driven by v_s = u_s + K_f omega_u.
            if n_w > 0:
                for i in range(p):
                    l = n - rel[i]
                    if l == 0:
                        continue
                    lead = n + i * n + rel[i] - 1
                    p_ii = th[i * q + lead]
                    for j in range(m):
                        if j == i:
                            continue
                        v = u_app[j]
                        for c in range(n):
                            v += k_f[c] * wu[j * n + c]
                        for r in range(l):
                            for c in range(l):
                                wmat[r, c] = 0.0
                            wmat[r, r] = 1.0
                        for c in range(l):
                            wmat[0, c] += h * th[i * q + lead + 1 + c] / p_ii
                        for r in range(1, l):
                            wmat[r, r - 1] = -h
                        base = (i * m + j) * n_w
                        for r in range(l):
                            wrhs[r, 0] = vt[base + r]
                        wrhs[0, 0] += h * v
                        solve_in_place(wmat[:l, :l], wrhs[:l, :])
                        for r in range(l):
                            vt[base + r] = wrhs[r, 0]
        for i in range(p):
            y_prev[i] = y_new[i]

    # Pre-filter (exact, r linear over the period).
    if n_pf == 0:
        for i in range(p):
            r_f[i] = r_new[i]
    elif integrate:
        for i in range(p):
            for r in range(n_pf):
                acc = 0.0
                for c in range(n_pf):
                    acc += ad_pf[r, c] * pf[i * n_pf + c]
                tmp[r] = acc + g0_pf[r] * r_prev[i] + g1_pf[r] * r_new[i]
            for r in range(n_pf):
                pf[i * n_pf + r] = tmp[r]
            r_f[i] = pf_c0 * pf[i * n_pf + n_pf - 1]
    for i in range(p):
        r_prev[i] = r_new[i]

    # Control law (5.25) / (6.1).
    for i in range(p):
        rho = _regressor(phi, a_p, wy[i * n : (i + 1) * n], y_new[i], wu, n, m)
        thphi = 0.0
        for c in range(q):
            thphi += th[i * q + c] * phi[c]
        tau_c[i] = -k_c[i] * (thphi + lam0 * y_new[i] - k_g * r_f[i])
    if p == 1:
        fmat[0, 0] = 1.0
        v_hat[0, 0] = tau_c[0]
    else:
        for i in range(p):
            lead = n + i * n + rel[i] - 1
            p_ii = th[i * q + lead]
            zeta = 0.0
            l = n - rel[i]
            for j in range(m):
                p_ij = th[i * q + lead + j * n - i * n]
                fmat[i, j] = p_ij / p_ii
                fcopy[i, j] = fmat[i, j]
                if j != i and l > 0:
                    base = (i * m + j) * n_w
                    for c in range(l):
                        c_ij = (th[i * q + lead + j * n - i * n + 1 + c] - p_ij * th[i * q + lead + 1 + c] / p_ii) / p_ii
                        zeta += c_ij * vt[base + c]
            v_hat[i, 0] = tau_c[i] - zeta
        if not solve_in_place(fcopy, v_hat):
            # Singular F(t): fall back to the diagonal (decoupling off for this sample).
            for i in range(p):
                v_hat[i, 0] = tau_c[i]
    for j in range(m):
        acc = v_hat[j, 0]
        for c in range(n):
            acc -= k_f[c] * wu[j * n + c]
        u_out[j] = acc
        u_sat[j] = min(max(acc, -u_max[j]), u_max[j])
    # Modified reference (5.50): r_mod = r + (K_C k_g)^{-1} F (u_s - u).
    for i in range(p):
        r_mod_prev[i] = r_mod[i]
        acc = 0.0
        for j in range(m):
            acc += fmat[i, j] * (u_sat[j] - u_out[j])
        r_mod[i] = r_f[i] + acc / (k_c[i] * k_g)

    # Reference model (5.2), exact with r_mod linear over the period.
    if integrate:
        for i in range(p):
            for r in range(n1):
                acc = 0.0
                for c in range(n1):
                    acc += ad_m[r, c] * xm[i * n1 + c]
                tmp[r] = acc + k_g * (g0_m[r] * r_mod_prev[i] + g1_m[r] * r_mod[i])
            for r in range(n1):
                xm[i * n1 + r] = tmp[r]

    if metrics.size > 0:
        metrics[0] += 1.0
        for j in range(m):
            if u_out[j] != u_sat[j]:
                metrics[1 + j] += 1.0
        for i in range(p):
            metrics[1 + p + i] += (y_new[i] - xh[i * n1 + n]) ** 2
            metrics[1 + 2 * p + i] += (y_new[i] - xm[i * n1 + n]) ** 2


# --------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------

#: Relative tolerance for snapping a sample interval onto the design's ``sample_time``.
_DT_SNAP = 1e-6
#: Other sample intervals whose discretisation is kept (beyond the design's own).
_MAX_BLOBS = 8


class _PredictorBase(Controller):
    """Shared wrapper: one signed virtual command per controlled joint, in [-u_max, u_max]
    (``u_max = 1`` by default: with muscle actuation the command splits into agonist and
    antagonist excitations, section 5.9; the mapping is the runner's)."""

    observes = OBSERVES_JOINT_ANGLE
    command_kinds = ("joint",)

    def __init__(self, params: Mapping[str, Any], context: ControllerContext):
        super().__init__(params, context)
        if context.command_kind not in self.command_kinds:
            raise ValueError(
                f"{self.name}: command_kind must be one of {self.command_kinds}, got {context.command_kind!r}"
            )
        self._check_joints(context.joints)
        self.params = params_mapping(params)
        self.design = PredictorDesign.from_params(self.params, context.sample_time, len(context.joints), self.name)
        d = self.design
        self._blob = d.blob_for(d.sample_time)
        self._z: np.ndarray | None = None
        self._t = 0.0
        self._acc = np.zeros(1 + 3 * d.n_outputs)
        joints = context.joints
        L, n, p, q = d.layout, d.n, d.n_outputs, d.n_params
        keys: list[str] = []
        index: list[int] = []
        for i, j in enumerate(joints):
            keys += [f"reference_model.{j}", f"prediction.{j}", f"r_filtered.{j}", f"r_modified.{j}", f"u_unsaturated.{j}"]
            index += [
                L.x_m.start + i * (n + 1) + n,
                L.x_hat.start + i * (n + 1) + n,
                L.r_filtered.start + i,
                L.r_modified.start + i,
                L.u.start + i,
            ]
        for i, j in enumerate(joints):
            keys.append("k" if p == 1 else f"k.{j}")
            index.append(L.k.start + i)
        for i, j in enumerate(joints):
            keys += [f"theta.{c}" if p == 1 else f"theta.{j}.{c}" for c in range(q)]
            index += list(range(L.theta.start + i * q, L.theta.start + (i + 1) * q))
        self._internal_keys = tuple(keys)
        self._internal_index = np.array(index, dtype=np.int64)

    def _check_joints(self, joints: tuple[str, ...]) -> None:
        if len(joints) < 1:
            raise ValueError(f"{self.name}: needs at least one controlled joint")

    @classmethod
    def validate_params(cls, params: Mapping[str, Any], sample_time: float, joints: tuple[str, ...]) -> list[str]:
        """Problems with ``params`` for these joints (empty when the design can be built)."""
        try:
            cls._check_joints(cls, joints)  # type: ignore[arg-type]
            PredictorDesign.from_params(params, sample_time, len(joints), cls.name)
        except ValueError as exc:
            return [str(exc)]
        return []

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        """Filters at rest for the measured posture, ``theta = theta_0`` (``initial_state``)."""
        self._z = initial_state(self.design, obs.q, ref.r, obs.applied).vector.copy()
        self._t = float(obs.t)
        self._acc[:] = 0.0

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        """Integrate from the previous sample with the new ``q`` and the applied command."""
        if self._z is None:
            self.reset(obs, ref)
        z = self._z
        assert z is not None
        d = self.design
        t = float(obs.t)
        dt = t - self._t
        blob = self._blob
        if abs(dt - d.sample_time) > _DT_SNAP * d.sample_time and dt != 0.0:
            if dt < 0.0:
                raise ValueError(f"{self.name}: time went backwards ({self._t} -> {t})")
            if len(d._blobs) > _MAX_BLOBS:
                d._blobs.clear()
            blob = d.blob_for(dt)
        predictor_kernel(
            z,
            np.asarray(obs.q, dtype=np.float64),
            np.asarray(obs.applied, dtype=np.float64),
            np.asarray(ref.r, dtype=np.float64),
            dt != 0.0,
            d.ints,
            blob,
            self._acc,
        )
        self._t = t
        return z[d.layout.u_saturated].copy()

    def compiled_step(self) -> CompiledStep | None:
        """``predictor_kernel`` over the state vector, at the design's sample time."""
        if self._z is None:
            return None
        sl = self.design.layout.u_saturated

        def finish(t: float) -> None:
            self._t = float(t)

        return CompiledStep(predictor_kernel, self._z, self.design.ints, self._blob, self._acc,
                            np.arange(sl.start, sl.stop, dtype=np.int64), self._internal_index, finish)

    @property
    def state(self) -> PredictorState:
        """A copy of the current controller state."""
        if self._z is None:
            raise ValueError(f"{self.name}: no state before reset()")
        return PredictorState(self._z.copy(), self.design.layout)

    def internals(self) -> Mapping[str, float]:
        """``reference_model.<joint>`` (y_m, rad), ``prediction.<joint>`` (y_hat, rad),
        ``r_filtered``/``r_modified.<joint>`` (rad), ``u_unsaturated.<joint>``, ``k`` (1/s)
        and ``theta.<c>`` = ``[alpha_0..alpha_{n-1}, beta (n per input), sigma]`` (with
        several joints ``k.<joint>``, ``theta.<joint>.<c>``)."""
        if self._z is None:
            return {}
        return dict(zip(self._internal_keys, self._z[self._internal_index].tolist()))

    def internal_names(self) -> tuple[str, ...]:
        return self._internal_keys

    def internal_values(self) -> np.ndarray:
        if self._z is None:
            return np.full(len(self._internal_keys), np.nan)
        return self._z[self._internal_index]

    def metrics(self) -> Mapping[str, Any]:
        """Per joint: fraction of samples with a saturated command, RMS prediction error
        ``y - y_hat`` and RMS model-following error ``y - y_m`` (rad), over the run."""
        p = self.design.n_outputs
        acc = self._acc
        count = max(acc[0], 1.0)
        joints = self.context.joints
        return {
            "saturated_fraction": {j: float(acc[1 + i] / count) for i, j in enumerate(joints)},
            "prediction_error_rms": {j: float(np.sqrt(acc[1 + p + i] / count)) for i, j in enumerate(joints)},
            "model_following_error_rms": {j: float(np.sqrt(acc[1 + 2 * p + i] / count)) for i, j in enumerate(joints)},
        }


@register_controller
class PredictorController(_PredictorBase):
    """SISO adaptive predictor-based output feedback for one joint (ch. 5, section 5.9)."""

    name = "predictor"
    Params = PredictorParams
    description = (
        "Adaptive predictor-based output feedback (dissertation ch. 5): measured joint angle and "
        "applied command only; one signed virtual command per joint"
    )

    def _check_joints(self, joints: tuple[str, ...]) -> None:
        if len(joints) != 1:
            raise ValueError(
                f"{self.name}: controls exactly one joint, got {len(joints)} {joints}; use 'predictor_mimo'"
            )


@register_controller
class PredictorMimoController(_PredictorBase):
    """MIMO adaptive predictor-based output feedback, one command per joint (ch. 6.2)."""

    name = "predictor_mimo"
    Params = PredictorMimoParams
    description = (
        "Adaptive predictor-based output feedback for several joints (dissertation 6.2): "
        "decoupling F(t) and W_ij filters, per-joint gains; one signed virtual command per joint"
    )
