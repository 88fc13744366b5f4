"""Ding 2007: the Ding 2003 force model with a pulse-width-dependent force-scaling factor.

Ding, J., Chou, L.-W., Kesar, T. M., Lee, S. C. K., Johnston, T. E., Wexler, A. S., &
Binder-Macleod, S. A. (2007). Mathematical model that predicts the force-intensity and
force-frequency relationships after spinal cord injuries. Muscle & Nerve 36(2), 214-222.
Reference implementation: cocofest ``cocofest/models/ding2007/ding2007.py`` and
``ding2007_with_fatigue.py``.

Equations: Ding 2003 eqs. (1), (2) (``muscles.stimulation.ding2003``) with ``A`` replaced by::

    A(pw) = a_scale (1 - exp(-(pw - pd0)/pdt))           pw: width of the last pulse (s)

As in cocofest, ``A`` follows the width of the most recent pulse (held until the next one).
A pulse with ``pw <= pd0`` recruits nothing: it is skipped (it neither adds to the CN sum nor
counts as the previous pulse of R_i). With fatigue, the fatigue state is ``a_scale`` itself
(cocofest: ``dA/dt = -(A - a_scale)/tau_fat + alpha_A F``, eqs. 9 and 11 for tau1, Km), with
Ding 2003's fatigue coefficients.

Pulse widths are in seconds (``300e-6`` = 300 us). Force is linear in ``A`` for a given CN
(eq. 2 is linear in A and F with F(0) = 0), so the steady recruitment curve at any frequency is
``F(pw) = A(pw)/A(pw_max) F(pw_max)`` and ``intensity_for_force`` inverts it in closed form.

State layout: as Ding 2003 (``ding2003.DING_STATE_ROWS``); row ``a`` holds the (fatigued)
``a_scale`` and row ``g`` the factor ``1 - exp(-(pw - pd0)/pdt)`` of the last pulse (0 before any).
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


@dataclasses.dataclass(frozen=True, eq=False)
class Ding2007Params(StimulationParams):
    """Ding 2007 parameters (SI). Defaults: cocofest ``ding2007.py`` (Ding 2007 / Ding 2003 values)."""

    tau_c: float | np.ndarray = 0.011
    """Time constant of CN (s); Ding 2007: 11 ms."""
    r0_km_relationship: float | np.ndarray = 1.04
    """R0 = Km + r0_km_relationship (-); Ding 2003: 1.04."""
    a_scale: float | np.ndarray = 4920.0
    """Rested maximal force-scaling factor (N/s); Ding 2007: 4.920 N/ms."""
    pd0: float | np.ndarray = 0.000131405
    """Pulse width below which no force is produced (s); Ding 2007: 131.405 us."""
    pdt: float | np.ndarray = 0.000194138
    """Pulse-width scale of the A(pw) saturation (s); Ding 2007: 194.138 us."""
    tau1_rest: float | np.ndarray = 0.060601
    """Rested force decline time constant (s); cocofest: 60.601 ms."""
    tau2: float | np.ndarray = 0.001
    """Cross-bridge friction time constant (s); Ding 2007 (via cocofest): 1 ms."""
    km_rest: float | np.ndarray = 0.137
    """Rested cross-bridge sensitivity (-); Ding 2007: 0.137."""
    alpha_a: float | np.ndarray = -0.4
    """Fatigue coefficient of a_scale (s^-2); Ding 2003."""
    alpha_tau1: float | np.ndarray = 2.1e-5
    """Fatigue coefficient of tau1 (N^-1); Ding 2003."""
    alpha_km: float | np.ndarray = 1.9e-5
    """Fatigue coefficient of Km (s^-1 N^-1); Ding 2003."""
    tau_fat: float | np.ndarray = 127.0
    """Fatigue recovery time constant (s); Ding 2003."""
    pulse_width_max: float | np.ndarray = 0.0006
    """Largest pulse width (s) = maximum modulation; cocofest's fmax is given at 600 us."""

    _positive: ClassVar[tuple[str, ...]] = ("tau_c", "a_scale", "pd0", "pdt", "tau1_rest", "tau2", "km_rest",
                                            "tau_fat", "pulse_width_max")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not np.all(np.asarray(self.pulse_width_max) > np.asarray(self.pd0)):
            raise ValueError("Ding2007Params.pulse_width_max: must exceed pd0")

    def _pack_rows(self) -> list:
        return [self.tau_c, self.r0_km_relationship, self.a_scale, self.tau1_rest, self.tau2, self.km_rest,
                self.alpha_a, self.alpha_tau1, self.alpha_km, self.tau_fat, self.pd0, self.pdt, 0.0, 0.0]


Params = Ding2007Params


def width_factor(pulse_width: ArrayLike, params: Ding2007Params) -> np.ndarray:
    """``1 - exp(-(pw - pd0)/pdt)`` clipped at 0 (-): A(pw)/a_scale."""
    g = 1.0 - np.exp(-(np.asarray(pulse_width, dtype=np.float64) - params.pd0) / params.pdt)
    return np.maximum(g, 0.0)


def initial_state(params: Ding2007Params | None = None, n: int | None = None) -> np.ndarray:
    """Rested state, shape ``(8, n)``; row ``a`` = a_scale, ``g`` = 0 (no pulse yet)."""
    params = params or Ding2007Params()
    return ding_initial_state(params, n, params.a_scale, 0.0)


def advance(state: np.ndarray, params: Ding2007Params, *, t0: float, t1: float, pulse_times: ArrayLike = (),
            pulse_values: ArrayLike | None = None, fatigue: bool = False, max_step: float = MAX_STEP) -> np.ndarray:
    """The state at ``t1`` (s) from ``state`` at ``t0`` (s): a new ``(8, n)`` array.

    Args:
        state: ``(8, n)``; not modified.
        params: per-muscle arrays of length ``n`` or floats.
        pulse_times: ``(n_pulses,)`` non-decreasing times (s) in ``[t0, t1)``, applied exactly.
        pulse_values: pulse widths (s), ``(n_pulses, n)``, ``(n_pulses,)`` or scalar; widths <= pd0
            are no pulse for that muscle. ``None`` means ``pulse_width_max``.
        fatigue: evolve a_scale, tau1, Km; otherwise they stay frozen.
        max_step: largest RK4 sub-step (s).
    """
    if pulse_values is None:  # the maximum, per muscle ((1, n) broadcasts over the pulses)
        pulse_values = params.pulse_width_max if type(params.pulse_width_max) is float else params.pulse_width_max[None, :]
    x, _ = run_packed(kernels.KIND_DING2007, params.packed, state, t0=t0, sample_times=np.array([float(t1)]),
                      pulse_times=pulse_times, pulse_values=pulse_values, fatigue=fatigue, max_step=max_step,
                      n_rows=kernels.N_DING_ROWS)
    return x


def force(state: np.ndarray, params: Ding2007Params | None = None) -> np.ndarray:
    """Force F (N) per muscle, shape ``(n,)``."""
    return np.asarray(state)[kernels.R_F]


def fused_tetanic_force(params: Ding2007Params | None = None, *, frequency_hz: float = TETANUS_FREQUENCY_HZ
                        ) -> np.ndarray:
    """F_tet (N): peak steady force at 100 Hz and ``pulse_width_max``, rested, fatigue off; shape ``(m,)``."""
    params = params or Ding2007Params()
    return ding_fused_tetanic_force(kernels.KIND_DING2007, params, initial_state(params), params.pulse_width_max,
                                    frequency_hz)


def intensity_for_force(fraction: ArrayLike, params: Ding2007Params | None = None, frequency_hz: float = 33.0
                        ) -> np.ndarray:
    """Pulse width (s) whose steady mean force at ``frequency_hz`` is ``fraction`` x F_tet.

    Inverse of ``F_mean(pw) = A(pw)/A(pw_max) F_mean(pw_max, f)`` (exact, module doc): monotone
    increasing, ``pd0`` at fraction 0, saturating at ``pulse_width_max`` when the fraction is
    beyond what the frequency can give. ``fraction`` in [0, 1], broadcast against the muscles.
    """
    params = params or Ding2007Params()
    frac = check_fraction(fraction)
    if not (np.isfinite(frequency_hz) and frequency_hz > 0):
        raise ValueError(f"frequency_hz: must be > 0, got {frequency_hz!r}")
    state = initial_state(params)
    f_tet = fused_tetanic_force(params)
    f_max = ding_steady_mean_force(kernels.KIND_DING2007, params, state, params.pulse_width_max, frequency_hz)
    g_max = width_factor(params.pulse_width_max, params)
    g = np.minimum(frac * f_tet * g_max / f_max, g_max)
    return params.pd0 - params.pdt * np.log1p(-g)


@register_stimulation_model
class Ding2007(DingFamilyModel):
    """Ding et al. 2007: pulse-width (and frequency) modulated force, optional fatigue."""

    name: ClassVar[str] = "ding2007"
    description: ClassVar[str] = "Ding 2007: Ding 2003 with A scaled by the pulse width (fatigue: a_scale, tau1, Km)"
    modulation: ClassVar[str] = "pulse_width"
    Params: ClassVar[type[StimulationParams]] = Ding2007Params
    kind: ClassVar[int] = kernels.KIND_DING2007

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
        return self.params.pulse_width_max  # type: ignore[attr-defined]

    def intensity_for_force(self, fraction: ArrayLike, frequency_hz: float) -> np.ndarray:
        return intensity_for_force(fraction, self.params, frequency_hz)  # type: ignore[arg-type]
