"""Veltink 1992 recruitment + first-order activation, with Riener's fitness (fatigue) state.

Veltink, P. H., Chizeck, H. J., Crago, P. E., & El-Bialy, A. (1992). Nonlinear joint angle
control for artificially stimulated muscle. IEEE Trans. Biomed. Eng. 39(4), 368-380.
Fatigue: Riener's fitness state; cocofest cites Riener, R., & Veltink, P. H. (1998), IEEE Trans.
Biomed. Eng. 45(1), 105-113 for it. The brief's "Riener 1996" is presumably Riener, Quintern &
Schmidt (1996), J. Biomech. 29(9), 1157-1167, where the fitness model is introduced -- not
verified here (neither paper was available).
Reference implementation: cocofest ``cocofest/models/veltink1992/veltink1992.py`` and
``veltink1992_and_riener1998.py``; we follow it::

    (5)  u = clip((I - I_threshold)/(I_saturation - I_threshold), 0, 1)   recruitment (-), I in mA
    (4)  da/dt  = (u - a)/T_a                                             activation (-)
         dmu/dt = (mu_min - mu) a/T_fat + (1 - mu)(1 - a)/T_rec           fitness (-), fatigue only
         F = f_max a mu                                                   force (N)

cocofest writes u without the clip (its comment calls it piecewise); we clip, as a recruited
fraction cannot leave [0, 1]. cocofest drops Riener's frequency factor of the fatigue rate and
so do we. The model reads the stimulation *current*: each pulse sets the held recruitment
``u`` from its current; the hold lasts ``hold_time`` (0.1 s, our choice: trains of >= 10 Hz
count as continuous stimulation) after the last pulse, then ``u`` drops to 0 (a controller that
stops pulsing releases the muscle). The frequency does not enter otherwise.

Without fatigue the activation is advanced by its exact exponential; with fatigue (a, mu) by RK4
(sub-step <= ``max_step``). State layout (``(4, n)``): ``a, mu, u, t_last`` (``kernels.V_*``).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .base import (
    MAX_STEP,
    StimulationModel,
    StimulationParams,
    check_fraction,
    register_stimulation_model,
    run_packed,
)

VELTINK_STATE_ROWS = ("a", "mu", "u", "t_last")
VELTINK_STATE_NAMES = ("a", "mu")


@dataclasses.dataclass(frozen=True, eq=False)
class Veltink1992Params(StimulationParams):
    """Veltink 1992 / Riener parameters (SI, currents in mA). Defaults: cocofest ``veltink1992*.py``."""

    ta: float | np.ndarray = 0.26
    """Activation time constant T_a (s); cocofest: 0.26 s."""
    i_threshold: float | np.ndarray = 20.0
    """Current below which nothing is recruited (mA); cocofest: 20 mA."""
    i_saturation: float | np.ndarray = 60.0
    """Current above which everything is recruited (mA); cocofest: 60 mA."""
    mu_min: float | np.ndarray = 0.2
    """Minimal fitness (-); cocofest: 0.2."""
    t_fat: float | np.ndarray = 30.0
    """Fatigue time constant (s); cocofest: 30 s."""
    t_rec: float | np.ndarray = 50.0
    """Recovery time constant (s); cocofest: 50 s."""
    f_max: float | np.ndarray = 1.0
    """Force at full activation and fitness (N); no published value (cocofest scales a biorbd muscle), 1 N = normalised."""
    hold_time: float | np.ndarray = 0.1
    """How long a pulse's recruitment is held without a new pulse (s); our choice (module doc)."""

    _positive: ClassVar[tuple[str, ...]] = ("ta", "t_fat", "t_rec", "f_max", "hold_time")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not np.all(np.asarray(self.i_saturation) > np.asarray(self.i_threshold)):
            raise ValueError("Veltink1992Params.i_saturation: must exceed i_threshold")
        if not np.all((np.asarray(self.mu_min) >= 0) & (np.asarray(self.mu_min) <= 1)):
            raise ValueError("Veltink1992Params.mu_min: must lie in [0, 1]")

    def _pack_rows(self) -> list:
        return [self.ta, self.i_threshold, self.i_saturation, self.mu_min, self.t_fat, self.t_rec, self.f_max,
                self.hold_time]


Params = Veltink1992Params


def recruitment(current: ArrayLike, params: Veltink1992Params) -> np.ndarray:
    """Recruited fraction u (-) at ``current`` (mA), eq. (5) clipped to [0, 1]."""
    i = np.asarray(current, dtype=np.float64)
    return np.clip((i - params.i_threshold) / (params.i_saturation - params.i_threshold), 0.0, 1.0)


def initial_state(params: Veltink1992Params | None = None, n: int | None = None) -> np.ndarray:
    """Rested state ``(4, n)``: a = 0, mu = 1, nothing held."""
    params = params or Veltink1992Params()
    m = params.n_muscles
    if n is None:
        n = m or 1
    if m is not None and n != m:
        raise ValueError(f"n: the params hold per-muscle arrays of length {m}, got n={n}")
    x = np.zeros((kernels.N_VELTINK_ROWS, n))
    x[kernels.V_MU] = 1.0
    x[kernels.V_TLAST] = -np.inf
    return x


def advance(state: np.ndarray, params: Veltink1992Params, *, t0: float, t1: float, pulse_times: ArrayLike = (),
            pulse_values: ArrayLike | None = None, fatigue: bool = False, max_step: float = MAX_STEP) -> np.ndarray:
    """The state at ``t1`` (s) from ``state`` at ``t0`` (s): a new ``(4, n)`` array.

    Args:
        state: ``(4, n)``; not modified.
        params: per-muscle arrays of length ``n`` or floats.
        pulse_times: ``(n_pulses,)`` non-decreasing times (s) in ``[t0, t1)``, applied exactly.
        pulse_values: currents (mA), ``(n_pulses, n)``, ``(n_pulses,)`` or scalar; ``None`` means
            ``i_saturation``.
        fatigue: evolve the fitness mu; otherwise it stays frozen.
        max_step: largest RK4 sub-step (s) (fatigue only).
    """
    if pulse_values is None:  # the maximum, per muscle ((1, n) broadcasts over the pulses)
        pulse_values = params.i_saturation if type(params.i_saturation) is float else params.i_saturation[None, :]
    x, _ = run_packed(kernels.KIND_VELTINK1992, params.packed, state, t0=t0, sample_times=np.array([float(t1)]),
                      pulse_times=pulse_times, pulse_values=pulse_values, fatigue=fatigue, max_step=max_step,
                      n_rows=kernels.N_VELTINK_ROWS)
    return x


def force(state: np.ndarray, params: Veltink1992Params | None = None) -> np.ndarray:
    """Force ``f_max a mu`` (N) per muscle, shape ``(n,)``."""
    params = params or Veltink1992Params()
    s = np.asarray(state)
    return params.f_max * s[kernels.V_A] * s[kernels.V_MU]


def fused_tetanic_force(params: Veltink1992Params | None = None) -> np.ndarray:
    """F_tet (N) = ``f_max`` (steady a = 1 at saturation, rested mu = 1), shape ``(m,)``."""
    params = params or Veltink1992Params()
    return np.broadcast_to(np.asarray(params.f_max, dtype=np.float64), (params.n_muscles or 1,)).copy()


def intensity_for_force(fraction: ArrayLike, params: Veltink1992Params | None = None, frequency_hz: float = 33.0
                        ) -> np.ndarray:
    """Current (mA) whose steady force is ``fraction`` x F_tet: the inverse of eq. (5).

    Steady a = u, so ``I = I_threshold + fraction (I_saturation - I_threshold)`` at any frequency
    >= 1/hold_time (lower frequencies let the recruitment lapse between pulses: ``ValueError``).
    """
    params = params or Veltink1992Params()
    frac = check_fraction(fraction)
    if not (np.isfinite(frequency_hz) and np.all(frequency_hz >= 1.0 / np.asarray(params.hold_time))):
        raise ValueError(f"frequency_hz: must be >= 1/hold_time = {1.0 / np.min(params.hold_time):g} Hz, "
                         f"got {frequency_hz!r}")
    return params.i_threshold + frac * (params.i_saturation - params.i_threshold)


@register_stimulation_model
class Veltink1992(StimulationModel):
    """Veltink et al. 1992 current recruitment + activation; fatigue = Riener's fitness state."""

    name: ClassVar[str] = "veltink1992"
    description: ClassVar[str] = ("Veltink 1992: current recruitment curve + first-order activation "
                                  "(fatigue: Riener's fitness mu)")
    modulation: ClassVar[str] = "current"
    Params: ClassVar[type[StimulationParams]] = Veltink1992Params
    kind: ClassVar[int] = kernels.KIND_VELTINK1992
    state_rows: ClassVar[tuple[str, ...]] = VELTINK_STATE_ROWS
    state_names: ClassVar[tuple[str, ...]] = VELTINK_STATE_NAMES

    def initial_state(self, n: int | None = None) -> np.ndarray:
        return initial_state(self.params, n)  # type: ignore[arg-type]

    def advance(self, state: np.ndarray, *, t0: float, t1: float, pulse_times: ArrayLike = (),
                pulse_values: ArrayLike | None = None, max_step: float = MAX_STEP) -> np.ndarray:
        return advance(state, self.params, t0=t0, t1=t1, pulse_times=pulse_times,  # type: ignore[arg-type]
                       pulse_values=pulse_values, fatigue=self.fatigue, max_step=max_step)

    def force(self, state: np.ndarray) -> np.ndarray:
        return force(state, self.params)  # type: ignore[arg-type]

    def fused_tetanic_force(self) -> np.ndarray:
        return fused_tetanic_force(self.params)  # type: ignore[arg-type]

    @property
    def max_value(self) -> float | np.ndarray:
        return self.params.i_saturation  # type: ignore[attr-defined]

    def intensity_for_force(self, fraction: ArrayLike, frequency_hz: float) -> np.ndarray:
        return intensity_for_force(fraction, self.params, frequency_hz)  # type: ignore[arg-type]
