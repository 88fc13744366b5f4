"""Hmed 2018: the Ding 2003 force model with a force-pulse amplitude (intensity) relationship.

Hmed, A. B., Bakir, T., Garnier, Y. M., Sakly, A., Lepers, R., & Binczak, S. (2018). An approach
to a muscle force model with force-pulse amplitude relationship of human quadriceps muscles.
Computers in Biology and Medicine 101, 218-228.
Reference implementation: cocofest ``cocofest/models/hmed2018/hmed2018.py`` and
``hmed2018_with_fatigue.py`` (which reuse Ding 2003's force and fatigue parameters).

Equations: Ding 2003 eqs. (1), (2), (5), (9), (11) (``muscles.stimulation.ding2003``) with each
pulse's term in the CN sum scaled by its intensity factor::

    lambda_i = ar (tanh(bs (I_i - I_s)) + cr)            I_i: amplitude of pulse i (mA)

Intensities are in mA (the unit of ``I_s`` and ``bs``). ``lambda_i <= 0`` (I_i below
``I_s + artanh(-cr)/bs`` = 17.1 mA with the defaults, cocofest's ``min_pulse_intensity``) recruits
nothing: the pulse is skipped (not added to the sum, not the "previous pulse" of R_i) rather
than subtracting Ca2+.

State layout: as Ding 2003 (``ding2003.DING_STATE_ROWS``; row ``g`` is 1).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .base import MAX_STEP, StimulationParams, check_fraction, register_stimulation_model, run_packed
from .ding2003 import (
    TETANUS_FREQUENCY_HZ,
    DingFamilyModel,
    ding_fused_tetanic_force,
    ding_initial_state,
    ding_steady_mean_force,
)

#: Nodes of the tabulated recruitment curve inverted by ``intensity_for_force``.
N_CURVE_NODES = 257


@dataclasses.dataclass(frozen=True, eq=False)
class Hmed2018Params(StimulationParams):
    """Hmed 2018 parameters (SI, intensities in mA). Defaults: cocofest ``hmed2018*.py``."""

    tau_c: float | np.ndarray = 0.020
    """Time constant of CN (s); Ding 2003."""
    r0_km_relationship: float | np.ndarray = 1.04
    """R0 = Km + r0_km_relationship (-); Ding 2003."""
    a_rest: float | np.ndarray = 3009.0
    """Rested force-scaling factor (N/s); Ding 2003."""
    tau1_rest: float | np.ndarray = 0.050957
    """Rested force decline time constant (s); Ding 2003."""
    tau2: float | np.ndarray = 0.060
    """Cross-bridge friction time constant (s); cocofest's 60 ms (see ``ding2003``)."""
    km_rest: float | np.ndarray = 0.103
    """Rested cross-bridge sensitivity (-); Ding 2003."""
    alpha_a: float | np.ndarray = -0.4
    """Fatigue coefficient of A (s^-2); Ding 2003."""
    alpha_tau1: float | np.ndarray = 2.1e-5
    """Fatigue coefficient of tau1 (N^-1); Ding 2003."""
    alpha_km: float | np.ndarray = 1.9e-5
    """Fatigue coefficient of Km (s^-1 N^-1); Ding 2003."""
    tau_fat: float | np.ndarray = 127.0
    """Fatigue recovery time constant (s); Ding 2003."""
    ar: float | np.ndarray = 0.586
    """Amplitude of the lambda(I) relationship (-); Hmed 2018."""
    bs: float | np.ndarray = 0.026
    """Fiber recruitment constant (mA^-1); Hmed 2018."""
    i_s: float | np.ndarray = 63.1
    """Muscle saturation intensity (mA); Hmed 2018."""
    cr: float | np.ndarray = 0.833
    """Offset of the lambda(I) relationship (-); Hmed 2018."""
    intensity_max: float | np.ndarray = 130.0
    """Largest pulse intensity (mA) = maximum modulation; the top of cocofest's hmed2018 test range."""

    _positive: ClassVar[tuple[str, ...]] = ("tau_c", "a_rest", "tau1_rest", "tau2", "km_rest", "tau_fat", "ar",
                                            "bs", "intensity_max")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not np.all(np.abs(np.asarray(self.cr)) < 1):
            raise ValueError("Hmed2018Params.cr: must lie in (-1, 1) (lambda needs a positive threshold)")
        if not np.all(np.asarray(self.intensity_max) > self.intensity_threshold):
            raise ValueError("Hmed2018Params.intensity_max: must exceed the threshold where lambda = 0")

    @property
    def intensity_threshold(self) -> float | np.ndarray:
        """Intensity (mA) where lambda = 0: ``I_s + artanh(-cr)/bs``."""
        return self.i_s + np.arctanh(-np.asarray(self.cr)) / self.bs

    def _pack_rows(self) -> list:
        return [self.tau_c, self.r0_km_relationship, self.a_rest, self.tau1_rest, self.tau2, self.km_rest,
                self.alpha_a, self.alpha_tau1, self.alpha_km, self.tau_fat, self.ar, self.bs, self.i_s, self.cr]


Params = Hmed2018Params


def intensity_factor(intensity: ArrayLike, params: Hmed2018Params) -> np.ndarray:
    """lambda(I) = ar (tanh(bs (I - I_s)) + cr), clipped at 0 (-); ``intensity`` in mA."""
    i = np.asarray(intensity, dtype=np.float64)
    return np.maximum(params.ar * (np.tanh(params.bs * (i - params.i_s)) + params.cr), 0.0)


def initial_state(params: Hmed2018Params | None = None, n: int | None = None) -> np.ndarray:
    """Rested state, shape ``(8, n)``."""
    params = params or Hmed2018Params()
    return ding_initial_state(params, n, params.a_rest, 1.0)


def advance(state: np.ndarray, params: Hmed2018Params, *, t0: float, t1: float, pulse_times: ArrayLike = (),
            pulse_values: ArrayLike | None = None, fatigue: bool = False, max_step: float = MAX_STEP) -> np.ndarray:
    """The state at ``t1`` (s) from ``state`` at ``t0`` (s): a new ``(8, n)`` array.

    Args:
        state: ``(8, n)``; not modified.
        params: per-muscle arrays of length ``n`` or floats.
        pulse_times: ``(n_pulses,)`` non-decreasing times (s) in ``[t0, t1)``, applied exactly.
        pulse_values: pulse intensities (mA), ``(n_pulses, n)``, ``(n_pulses,)`` or scalar;
            ``None`` means ``intensity_max``. Intensities with lambda <= 0 are no pulse.
        fatigue: evolve A, tau1, Km; otherwise they stay frozen.
        max_step: largest RK4 sub-step (s).
    """
    if pulse_values is None:  # the maximum, per muscle ((1, n) broadcasts over the pulses)
        pulse_values = params.intensity_max if type(params.intensity_max) is float else params.intensity_max[None, :]
    x, _ = run_packed(kernels.KIND_HMED2018, params.packed, state, t0=t0, sample_times=np.array([float(t1)]),
                      pulse_times=pulse_times, pulse_values=pulse_values, fatigue=fatigue, max_step=max_step,
                      n_rows=kernels.N_DING_ROWS)
    return x


def force(state: np.ndarray, params: Hmed2018Params | None = None) -> np.ndarray:
    """Force F (N) per muscle, shape ``(n,)``."""
    return np.asarray(state)[kernels.R_F]


def fused_tetanic_force(params: Hmed2018Params | None = None, *, frequency_hz: float = TETANUS_FREQUENCY_HZ
                        ) -> np.ndarray:
    """F_tet (N): peak steady force at 100 Hz and ``intensity_max``, rested, fatigue off; shape ``(m,)``."""
    params = params or Hmed2018Params()
    return ding_fused_tetanic_force(kernels.KIND_HMED2018, params, initial_state(params), params.intensity_max,
                                    frequency_hz)


def recruitment_curve(params: Hmed2018Params | None = None, frequency_hz: float = 33.0,
                      n_nodes: int = N_CURVE_NODES) -> tuple[np.ndarray, np.ndarray]:
    """(intensities (mA), steady mean force / F_tet) on ``n_nodes`` nodes, each ``(n_nodes, m)``.

    Nodes run from the lambda = 0 threshold to ``intensity_max``; the curve is increasing (CN
    grows with lambda and F with CN, comparison principle on eqs. 1-2).
    """
    params = params or Hmed2018Params()
    m = params.n_muscles or 1
    lo = np.broadcast_to(params.intensity_threshold, (m,))
    hi = np.broadcast_to(params.intensity_max, (m,))
    s = np.linspace(0.0, 1.0, n_nodes)[:, None]
    nodes = lo + (hi - lo) * s  # (n_nodes, m)
    # every (node, muscle) pair as one column of a single vectorised run
    cols = dataclasses.replace(params, **{k: np.tile(np.broadcast_to(v, (m,)), n_nodes)
                                          for k, v in params.as_dict().items()})
    state = initial_state(cols)
    mean = ding_steady_mean_force(kernels.KIND_HMED2018, cols, state, nodes.ravel(), frequency_hz)
    f_tet = fused_tetanic_force(params)
    return nodes, mean.reshape(n_nodes, m) / f_tet


def intensity_for_force(fraction: ArrayLike, params: Hmed2018Params | None = None, frequency_hz: float = 33.0
                        ) -> np.ndarray:
    """Pulse intensity (mA) whose steady mean force at ``frequency_hz`` is ``fraction`` x F_tet.

    Linear interpolation in the tabulated ``recruitment_curve`` (257 nodes): monotone, the
    lambda = 0 threshold at fraction 0, saturating at ``intensity_max`` beyond the curve's top.
    ``fraction`` in [0, 1]; result broadcast as ``fraction`` against the muscles ``(m,)``.
    """
    params = params or Hmed2018Params()
    frac = check_fraction(fraction)
    if not (np.isfinite(frequency_hz) and frequency_hz > 0):
        raise ValueError(f"frequency_hz: must be > 0, got {frequency_hz!r}")
    nodes, curve = recruitment_curve(params, frequency_hz)
    m = nodes.shape[1]
    if m == 1:
        return np.interp(frac, curve[:, 0], nodes[:, 0])
    fb = np.broadcast_to(frac, np.broadcast_shapes(frac.shape, (m,)))
    out = np.empty(fb.shape)
    for j in range(m):
        out[..., j] = np.interp(fb[..., j], curve[:, j], nodes[:, j])
    return out


@register_stimulation_model
class Hmed2018(DingFamilyModel):
    """Hmed et al. 2018: pulse-intensity (and frequency) modulated force, optional fatigue."""

    name: ClassVar[str] = "hmed2018"
    description: ClassVar[str] = "Hmed 2018: Ding 2003 with each pulse scaled by lambda(intensity) (fatigue: A, tau1, Km)"
    modulation: ClassVar[str] = "intensity"
    Params: ClassVar[type[StimulationParams]] = Hmed2018Params
    kind: ClassVar[int] = kernels.KIND_HMED2018

    def initial_state(self, n: int | None = None) -> np.ndarray:
        return initial_state(self.params, n)  # type: ignore[arg-type]

    def advance(self, state: np.ndarray, *, t0: float, t1: float, pulse_times: ArrayLike = (),
                pulse_values: ArrayLike | None = None, max_step: float = MAX_STEP) -> np.ndarray:
        return advance(state, self.params, t0=t0, t1=t1, pulse_times=pulse_times,  # type: ignore[arg-type]
                       pulse_values=pulse_values, fatigue=self.fatigue, max_step=max_step)

    def fused_tetanic_force(self) -> np.ndarray:
        return fused_tetanic_force(self.params)  # type: ignore[arg-type]

    @property
    def max_value(self) -> float | np.ndarray:
        return self.params.intensity_max  # type: ignore[attr-defined]

    def intensity_for_force(self, fraction: ArrayLike, frequency_hz: float) -> np.ndarray:
        return intensity_for_force(fraction, self.params, frequency_hz)  # type: ignore[arg-type]
