"""Ding 2003: the pulse-time-driven force model with fatigue (and the Ding-family machinery).

Ding, J., Wexler, A. S., & Binder-Macleod, S. A. (2003). Mathematical models for fatigue
minimization during functional electrical stimulation. J. Electromyogr. Kinesiol. 13(6), 575-588.
Reference implementation: cocofest ``cocofest/models/ding2003/ding2003.py`` and
``ding2003_with_fatigue.py`` (github pyomeca/cocofest).

Equations (SI units; ``x = CN/(Km + CN)``)::

    (1)  dCN/dt = (1/tau_c) sum_i lambda_i R_i exp(-(t - t_i)/tau_c) - CN/tau_c
         R_i = 1 + (R0 - 1) exp(-(t_i - t_{i-1})/tau_c),  R_1 = 1,  R0 = Km + r0_km_relationship
    (2)  dF/dt = A x - F/(tau1 + tau2 x)
    (5)  dA/dt    = -(A - A_rest)/tau_fat + alpha_A F              (fatigue only)
    (9)  dtau1/dt = -(tau1 - tau1_rest)/tau_fat + alpha_tau1 F     (fatigue only)
    (11) dKm/dt   = -(Km - Km_rest)/tau_fat + alpha_Km F           (fatigue only)

``lambda_i = 1`` here (Hmed 2018 makes it a function of the pulse intensity); Ding 2007 scales
``A`` by a pulse-width factor. The sum in (1) is kept exactly and recursively
(``muscles.stimulation.kernels``): no truncation to the last N pulses, pulses at their exact
times. ``R0`` uses the *current* Km (the fatigue state), as eq. (1) is written with Km;
cocofest evaluates it at ``km_rest`` -- the two differ only under fatigue, by < 0.1 N over
cocofest's 1 s test train (``tests/muscles/test_stimulation_cocofest.py``).

State layout (rows of a ``(8, n)`` float array): ``cn, f, a, tau1, km, cn_sum, t_last, g`` --
see ``kernels.R_*``. With ``fatigue=False`` the rows ``a, tau1, km`` are frozen (the rest
values of ``initial_state``).

**tau2.** cocofest's default is 60 ms ("close value from Ding's experimentation"); a secondary
source quoting Ding 2003's Table (Bioelectron. Med. 9:3 (2023), Table 2, PMC9936668) lists
100 ms; the paper itself could not be consulted here. We keep cocofest's 60 ms because it is the
value cocofest's own published numbers were produced with: its maximal force
``fmax = 315.5 N at 100 Hz`` is reproduced by ``fused_tetanic_force`` only with tau2 = 60 ms
(100 ms gives ~ 420 N) -- asserted by the tests.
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
    register_stimulation_model,
    run_packed,
    steady_state_samples,
)

#: Names of the Ding-family state rows (``kernels.R_*`` order).
DING_STATE_ROWS = ("cn", "f", "a", "tau1", "km", "cn_sum", "t_last", "g")
#: The physical Ding-family states.
DING_STATE_NAMES = ("cn", "f", "a", "tau1", "km")
#: Frequency (Hz) of the fused tetanus that defines ``fused_tetanic_force``.
TETANUS_FREQUENCY_HZ = 100.0


@dataclasses.dataclass(frozen=True, eq=False)
class Ding2003Params(StimulationParams):
    """Ding 2003 parameters (SI). Defaults: Ding et al. 2003 via cocofest's ``ding2003*.py``."""

    tau_c: float | np.ndarray = 0.020
    """Time constant of the rise and decay of CN (s); Ding 2003: 20 ms."""
    r0_km_relationship: float | np.ndarray = 1.04
    """R0 = Km + r0_km_relationship (-); Ding 2003: 1.04."""
    a_rest: float | np.ndarray = 3009.0
    """Rested force-scaling factor A (N/s); Ding 2003: 3.009 N/ms."""
    tau1_rest: float | np.ndarray = 0.050957
    """Rested time constant of force decline without cross-bridges (s); Ding 2003: 50.957 ms."""
    tau2: float | np.ndarray = 0.060
    """Time constant of force decline due to cross-bridge friction (s); cocofest's 60 ms (module doc)."""
    km_rest: float | np.ndarray = 0.103
    """Rested cross-bridge sensitivity to CN (-); Ding 2003: 0.103."""
    alpha_a: float | np.ndarray = -0.4
    """Fatigue coefficient of A (s^-2); Ding 2003: -4.0e-7 ms^-2 (cocofest: -4.0 * 10e-2, "corrected in" Doll 2015)."""
    alpha_tau1: float | np.ndarray = 2.1e-5
    """Fatigue coefficient of tau1 (N^-1); Ding 2003: 2.1e-5 (cocofest: 2.1 * 10e-6)."""
    alpha_km: float | np.ndarray = 1.9e-5
    """Fatigue coefficient of Km (s^-1 N^-1); Ding 2003: 1.9e-8 ms^-1 N^-1 (cocofest: 1.9 * 10e-6)."""
    tau_fat: float | np.ndarray = 127.0
    """Recovery time constant of the fatigue states (s); Ding 2003: 127 s."""

    _positive: ClassVar[tuple[str, ...]] = ("tau_c", "a_rest", "tau1_rest", "tau2", "km_rest", "tau_fat")

    def _pack_rows(self) -> list:
        return [self.tau_c, self.r0_km_relationship, self.a_rest, self.tau1_rest, self.tau2, self.km_rest,
                self.alpha_a, self.alpha_tau1, self.alpha_km, self.tau_fat, 0.0, 0.0, 0.0, 0.0]


Params = Ding2003Params


def ding_initial_state(params: StimulationParams, n: int | None, a_rest: ArrayLike, g: float) -> np.ndarray:
    """Rested Ding-family state ``(8, n)``: CN = F = S = 0, no pulse yet, A/tau1/Km at rest."""
    m = params.n_muscles
    if n is None:
        n = m or 1
    if m is not None and n != m:
        raise ValueError(f"n: the params hold per-muscle arrays of length {m}, got n={n}")
    x = np.zeros((kernels.N_DING_ROWS, n))
    x[kernels.R_A] = a_rest
    x[kernels.R_TAU1] = params.tau1_rest  # type: ignore[attr-defined]
    x[kernels.R_KM] = params.km_rest  # type: ignore[attr-defined]
    x[kernels.R_TLAST] = -np.inf
    x[kernels.R_G] = g
    return x


def ding_fused_tetanic_force(kind: int, params: StimulationParams, state: np.ndarray, value: ArrayLike,
                             frequency_hz: float = TETANUS_FREQUENCY_HZ) -> np.ndarray:
    """Peak force (N) over one period of the steady train at ``frequency_hz`` and per-pulse ``value``."""
    out = steady_state_samples(kind, params, state, frequency_hz=frequency_hz, value=value)
    return out[:, kernels.R_F, :].max(axis=0)


def ding_steady_mean_force(kind: int, params: StimulationParams, state: np.ndarray, value: ArrayLike,
                           frequency_hz: float) -> np.ndarray:
    """Mean force (N) over one period of the steady (rested, no fatigue) train."""
    out = steady_state_samples(kind, params, state, frequency_hz=frequency_hz, value=value)
    return out[:, kernels.R_F, :].mean(axis=0)


def initial_state(params: Ding2003Params | None = None, n: int | None = None) -> np.ndarray:
    """Rested state, shape ``(8, n)`` (rows ``DING_STATE_ROWS``)."""
    params = params or Ding2003Params()
    return ding_initial_state(params, n, params.a_rest, 1.0)


def advance(state: np.ndarray, params: Ding2003Params, *, t0: float, t1: float, pulse_times: ArrayLike = (),
            pulse_values: ArrayLike | None = None, fatigue: bool = False, max_step: float = MAX_STEP) -> np.ndarray:
    """The state at ``t1`` (s) from ``state`` at ``t0`` (s): a new ``(8, n)`` array.

    Args:
        state: ``(8, n)`` (rows ``DING_STATE_ROWS``); not modified.
        params: per-muscle arrays of length ``n`` or floats.
        pulse_times: ``(n_pulses,)`` non-decreasing times (s) in ``[t0, t1)``, applied exactly.
        pulse_values: ``(n_pulses, n)``, ``(n_pulses,)`` (shared by the muscles) or scalar; a value
            > 0 delivers the pulse to that muscle, <= 0 skips it. ``None``: every pulse to every muscle.
        fatigue: evolve A, tau1, Km (eqs. 5, 9, 11); otherwise they stay frozen.
        max_step: largest RK4 sub-step (s) for F and the fatigue states.
    """
    x, _ = run_packed(kernels.KIND_DING2003, params.packed, state, t0=t0, sample_times=np.array([float(t1)]),
                      pulse_times=pulse_times, pulse_values=pulse_values, fatigue=fatigue, max_step=max_step,
                      n_rows=kernels.N_DING_ROWS)
    return x


def force(state: np.ndarray, params: Ding2003Params | None = None) -> np.ndarray:
    """Force F (N) per muscle, shape ``(n,)``."""
    return np.asarray(state)[kernels.R_F]


def fused_tetanic_force(params: Ding2003Params | None = None, *, frequency_hz: float = TETANUS_FREQUENCY_HZ
                        ) -> np.ndarray:
    """F_tet (N): the peak steady force of a 100 Hz train (rested, fatigue off), shape ``(m,)``.

    The steady state is reached after 2 s (the slowest time constant, tau1 + tau2 ~ 0.11 s,
    leaves < 1e-7 of the transient); the peak is taken over 400 samples of the last period.
    The engine drives a Hill muscle with ``F / F_tet`` (in [0, 1] for trains up to 100 Hz).
    """
    params = params or Ding2003Params()
    return ding_fused_tetanic_force(kernels.KIND_DING2003, params, initial_state(params), 1.0, frequency_hz)


class DingFamilyModel(StimulationModel):
    """Shared behaviour of the Ding-family models (state layout, force)."""

    state_rows: ClassVar[tuple[str, ...]] = DING_STATE_ROWS
    state_names: ClassVar[tuple[str, ...]] = DING_STATE_NAMES

    def force(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state)[kernels.R_F]


@register_stimulation_model
class Ding2003(DingFamilyModel):
    """Ding et al. 2003: force from pulse times (frequency-modulated), optional fatigue."""

    name: ClassVar[str] = "ding2003"
    description: ClassVar[str] = "Ding 2003 Ca2+-troponin/force model driven by pulse times (fatigue: A, tau1, Km)"
    modulation: ClassVar[str] = "pulse_times"
    Params: ClassVar[type[StimulationParams]] = Ding2003Params
    kind: ClassVar[int] = kernels.KIND_DING2003

    def initial_state(self, n: int | None = None) -> np.ndarray:
        return initial_state(self.params, n)  # type: ignore[arg-type]

    def fused_tetanic_force(self) -> np.ndarray:
        return fused_tetanic_force(self.params)  # type: ignore[arg-type]

    @property
    def max_value(self) -> float:
        return 1.0
