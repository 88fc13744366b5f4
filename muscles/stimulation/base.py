"""The stimulation-model interface, its registry, and the shared pulse-train driver.

A ``StimulationModel`` turns a train of electrical pulses into muscle force (N) for ``n``
stimulated muscles (motor pools) at once. Which per-pulse quantity it reads is its
``modulation``:

* ``"pulse_times"``: only the pulse times (Ding 2003); a pulse value > 0 means "delivered".
* ``"pulse_width"``: the pulse width in seconds (Ding 2007; 300 us = ``300e-6``).
* ``"intensity"``: the pulse amplitude in mA, scaling each pulse's Ca2+ release (Hmed 2018).
* ``"current"``: the stimulation current in mA, a recruitment level held between pulses
  (Veltink 1992).

States are float arrays of shape ``(n_rows, n)`` (layout in ``StimulationModel.state_rows``
and ``muscles.stimulation.kernels``); parameters are frozen dataclasses whose fields are
floats or per-muscle arrays of shape ``(n,)``. Register models with
``register_stimulation_model``; look them up with ``get_stimulation_model(name)``.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from typing import Any, ClassVar, Mapping, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from . import kernels

#: The per-pulse quantities a model may read.
MODULATIONS = ("pulse_times", "pulse_width", "current", "intensity")
#: Default largest RK4 sub-step (s) between pulse events; see ``tests/muscles/test_stimulation.py``.
MAX_STEP = 5e-4

_REGISTRY: dict[str, type["StimulationModel"]] = {}
S = TypeVar("S", bound=type["StimulationModel"])


def register_stimulation_model(cls: S) -> S:
    """Class decorator adding a stimulation model to the registry under ``cls.name``."""
    if cls.name in _REGISTRY:
        raise ValueError(
            f"stimulation model {cls.name!r} is already registered ({_REGISTRY[cls.name].__qualname__})"
        )
    if cls.modulation not in MODULATIONS:
        raise ValueError(f"stimulation model {cls.name!r}: modulation {cls.modulation!r} not in {MODULATIONS}")
    _REGISTRY[cls.name] = cls
    return cls


def get_stimulation_model(name: str) -> type["StimulationModel"]:
    """The registered model class called ``name``; the error lists the valid names."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise KeyError(
            f"unknown stimulation model {name!r}; registered: {', '.join(sorted(_REGISTRY))}"
        ) from None


def stimulation_models() -> Mapping[str, type["StimulationModel"]]:
    """Name -> class of every registered stimulation model."""
    return dict(_REGISTRY)


# --------------------------------------------------------------------------- parameters
@dataclasses.dataclass(frozen=True, eq=False)
class StimulationParams:
    """Base of the models' parameter dataclasses: floats or per-muscle arrays of shape ``(n,)``.

    Subclasses (``@dataclasses.dataclass(frozen=True, eq=False)``) list ``_positive`` (fields
    that must be > 0) and implement ``_pack_rows`` (the kernel's packed order).
    """

    _positive: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        sizes = set()
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            arr = np.asarray(v, dtype=np.float64)
            if arr.ndim > 1:
                raise ValueError(f"{type(self).__qualname__}.{f.name}: a float or a 1-D per-muscle array")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{type(self).__qualname__}.{f.name}: must be finite, got {v!r}")
            if f.name in self._positive and not np.all(arr > 0):
                raise ValueError(f"{type(self).__qualname__}.{f.name}: must be > 0, got {v!r}")
            if arr.ndim == 1:
                sizes.add(arr.size)
                own = arr.copy()
                own.flags.writeable = False
                object.__setattr__(self, f.name, own)
            else:
                object.__setattr__(self, f.name, float(arr))
        if len(sizes) > 1:
            raise ValueError(f"{type(self).__qualname__}: per-muscle arrays of different lengths {sorted(sizes)}")

    def __eq__(self, other: object) -> bool:
        """Same type and equal fields (arrays compared elementwise)."""
        if type(other) is not type(self):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in dataclasses.fields(self))

    __hash__ = None  # type: ignore[assignment]  # fields may be arrays

    def _pack_rows(self) -> list[Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def n_muscles(self) -> int | None:
        """Length of the per-muscle arrays, ``None`` when every field is a float."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                return int(v.size)
        return None

    @functools.cached_property
    def packed(self) -> np.ndarray:
        """Parameters packed for ``kernels.run``: shape ``(n_par, m)``, ``m`` = 1 or ``n``."""
        m = self.n_muscles or 1
        rows = [np.broadcast_to(np.asarray(r, dtype=np.float64), (m,)) for r in self._pack_rows()]
        out = np.ascontiguousarray(np.stack(rows))
        out.flags.writeable = False
        return out

    def as_dict(self) -> dict[str, Any]:
        """Field name -> value."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


# --------------------------------------------------------------------------- driver
def run_packed(
    kind: int,
    packed: np.ndarray,
    state: np.ndarray,
    *,
    t0: float,
    sample_times: np.ndarray,
    pulse_times: ArrayLike,
    pulse_values: ArrayLike | None,
    fatigue: bool,
    max_step: float,
    n_rows: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Validate and run ``kernels.run``: (final state, states at ``sample_times`` ``(S, n_rows, n)``)."""
    x = np.array(state, dtype=np.float64, order="C")  # a copy: the caller's state is never modified
    if x.ndim != 2 or x.shape[0] != n_rows:
        raise ValueError(f"state: expected shape ({n_rows}, n), got {np.shape(state)}")
    n = x.shape[1]
    if packed.shape[1] != 1 and packed.shape[1] != n:
        raise ValueError(f"params: per-muscle arrays of length {packed.shape[1]} for a state of {n} muscles")
    times = pulse_times if type(pulse_times) is np.ndarray and pulse_times.dtype == np.float64 \
        else np.asarray(pulse_times, dtype=np.float64)
    if times.ndim != 1:
        times = times.reshape(-1)
    n_pulses = times.shape[0]
    vals = np.empty((n_pulses, n))
    if n_pulses:
        if times[0] < t0 or times[-1] >= sample_times[-1]:
            raise ValueError(
                f"pulse_times: must lie in [t0, t1) = [{t0!r}, {sample_times[-1]!r}), got {times[0]!r}..{times[-1]!r}"
            )
        if n_pulses > 1 and np.any(times[1:] < times[:-1]):
            raise ValueError("pulse_times: must be non-decreasing")
        if pulse_values is None:
            vals.fill(1.0)
        else:
            v = np.asarray(pulse_values, dtype=np.float64)
            try:
                vals[...] = v[:, None] if v.ndim == 1 else v  # 1-D: one value per pulse, shared by the muscles
            except (ValueError, IndexError):
                raise ValueError(
                    f"pulse_values: shape {np.shape(pulse_values)} does not broadcast to (n_pulses, n) = "
                    f"{(n_pulses, n)}"
                ) from None
    if not max_step > 0:
        raise ValueError(f"max_step: must be > 0 s, got {max_step!r}")
    out = np.empty((sample_times.shape[0],) + x.shape)
    kernels.run(kind, x, packed, bool(fatigue), float(t0), times, vals, sample_times, float(max_step), out)
    return x, out


def check_fraction(fraction: ArrayLike) -> np.ndarray:
    """``fraction`` as a float array, checked to lie in [0, 1]."""
    frac = np.asarray(fraction, dtype=np.float64)
    if not np.all((frac >= 0) & (frac <= 1)):
        raise ValueError(f"fraction: must lie in [0, 1] (a fraction of the fused tetanic force), got {fraction!r}")
    return frac


def constant_train(frequency_hz: float, duration: float, t0: float = 0.0) -> np.ndarray:
    """Pulse times ``t0, t0 + 1/f, ...`` strictly before ``t0 + duration`` (s)."""
    k = np.arange(int(math.ceil(duration * frequency_hz)) + 1)
    times = k / float(frequency_hz)
    return t0 + times[times < duration]


def steady_state_samples(
    kind: int, params: StimulationParams, state: np.ndarray, *, frequency_hz: float, value: ArrayLike,
    settle: float = 2.0, n_samples: int = 400, max_step: float = MAX_STEP, fatigue: bool = False,
) -> np.ndarray:
    """States over one period of a constant train at ``frequency_hz`` after ``settle`` s.

    ``value`` is the per-pulse value, broadcast to the columns of ``state``. Returns
    ``(n_samples, n_rows, n)``, samples uniformly over the period ``[T, T + 1/f)`` with ``T``
    the first pulse time >= ``settle``.
    """
    period = 1.0 / frequency_hz
    n_before = int(math.ceil(settle / period))
    t_start = n_before * period
    times = np.arange(n_before + 1) * period  # the last pulse is at t_start
    n = state.shape[1]
    vals = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,))
    vals = np.ascontiguousarray(np.broadcast_to(vals, (times.size, n)))
    samples = t_start + np.arange(1, n_samples + 1) * (period / n_samples)  # (T, T + period], pulse at T applied
    _, out = run_packed(kind, params.packed, state, t0=0.0, sample_times=samples, pulse_times=times,
                        pulse_values=vals, fatigue=fatigue, max_step=max_step, n_rows=state.shape[0])
    return out


# --------------------------------------------------------------------------- interface
class StimulationModel(abc.ABC):
    """A stimulation -> force model for ``n`` muscles, with its parameters and fatigue flag.

    Args:
        params: the model's ``Params`` (published defaults when omitted).
        fatigue: whether the fatigue states evolve (``False`` freezes them at their values).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    modulation: ClassVar[str]
    Params: ClassVar[type[StimulationParams]]
    kind: ClassVar[int]
    #: Names of the rows of the state array, in order.
    state_rows: ClassVar[tuple[str, ...]]
    #: The physical states (reported by ``simulate_train``), a subset of ``state_rows``.
    state_names: ClassVar[tuple[str, ...]]

    def __init__(self, params: StimulationParams | None = None, *, fatigue: bool = False):
        if params is None:
            params = self.Params()
        if not isinstance(params, self.Params):
            raise TypeError(f"params: {type(self).__name__} needs {self.Params.__qualname__}, got {type(params).__name__}")
        self.params = params
        self.fatigue = bool(fatigue)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(fatigue={self.fatigue})"

    @abc.abstractmethod
    def initial_state(self, n: int | None = None) -> np.ndarray:
        """The rested state, shape ``(len(state_rows), n)`` (``n`` defaults to the params' length or 1)."""

    def advance(self, state: np.ndarray, *, t0: float, t1: float, pulse_times: ArrayLike = (),
                pulse_values: ArrayLike | None = None, max_step: float = MAX_STEP) -> np.ndarray:
        """The state at ``t1`` from ``state`` at ``t0`` given the pulses in ``[t0, t1)`` (see the model's ``advance``)."""
        x, _ = run_packed(self.kind, self.params.packed, state, t0=t0, sample_times=np.array([float(t1)]),
                          pulse_times=pulse_times, pulse_values=pulse_values, fatigue=self.fatigue,
                          max_step=max_step, n_rows=len(self.state_rows))
        return x

    @abc.abstractmethod
    def force(self, state: np.ndarray) -> np.ndarray:
        """Force (N) per muscle at ``state``, shape ``(n,)``."""

    @abc.abstractmethod
    def fused_tetanic_force(self) -> np.ndarray:
        """Peak steady force (N) of a fused tetanus at the maximum modulation, rested; shape ``(m,)``."""

    @property
    @abc.abstractmethod
    def max_value(self) -> float | np.ndarray:
        """The largest per-pulse value the model is meant for (its ``modulation``'s unit)."""

    def intensity_for_force(self, fraction: ArrayLike, frequency_hz: float) -> np.ndarray:
        """Per-pulse value whose steady mean force at ``frequency_hz`` is ``fraction`` x F_tet."""
        raise NotImplementedError(
            f"{self.name} is modulated by {self.modulation!r}; it has no pulse width/current recruitment curve"
        )
