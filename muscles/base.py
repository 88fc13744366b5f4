"""The muscle-model interface, its registry, and vectorised evaluation.

A ``MuscleModel`` is a set of muscles of one formulation (e.g. the six Arm26 muscles as
``Thelen2003Muscle``), optionally a batch of perturbed instances of that set. Its physics
lives in scalar kernels, one muscle at a time, with one signature shared by every model::

    fiber_step(p, a, lf, lmt, vmt, h) -> lf_new      # implicit step of the fiber state
    fiber_velocity(p, a, lf, lmt, vmt) -> dlf/dt
    tendon_force(p, a, lf, lmt, vmt) -> N
    evaluate(p, a, lf, lmt, vmt, out) -> None        # fills the O_* slots of out
    equilibrium(p, a, lmt, vmt) -> lf                # static equilibrium fiber length

``p`` is the muscle's packed property row (``MuscleModel.params``); ``muscles.kernels``
dispatches on the model's integer ``kind`` so that compiled callers (the simulation engine)
reach every model without Python in the loop. The methods here broadcast over any leading
batch shape: inputs of shape ``(..., n_muscles)``.
"""

from __future__ import annotations

import abc
from typing import Callable, ClassVar, Iterator, Mapping, Sequence, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .outputs import N_OUT, MuscleQuantities
from .properties import MuscleProperties

_REGISTRY: dict[str, type["MuscleModel"]] = {}
M = TypeVar("M", bound=type["MuscleModel"])


def register_muscle_model(cls: M) -> M:
    """Class decorator adding a muscle model to the registry under ``cls.name``."""
    if cls.name in _REGISTRY:
        raise ValueError(f"muscle model {cls.name!r} is already registered ({_REGISTRY[cls.name].__qualname__})")
    kinds = {c.kind: c for c in _REGISTRY.values()}
    if cls.kind in kinds:
        raise ValueError(f"muscle model kind {cls.kind} is taken by {kinds[cls.kind].name!r}")
    _REGISTRY[cls.name] = cls
    return cls


def get_muscle_model(name: str) -> type["MuscleModel"]:
    """The registered model class called ``name``; the error lists the valid names."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(
            f"unknown muscle model {name!r}; registered: {', '.join(sorted(_REGISTRY))}"
        ) from None


def muscle_models() -> Mapping[str, type["MuscleModel"]]:
    """Name -> class of every registered muscle model."""
    return dict(_REGISTRY)


class MuscleModel(abc.ABC):
    """A set of ``n_muscles`` muscles of one formulation, vectorised.

    Args:
        properties: one properties object per muscle (``properties_type``), or a sequence
            of such sequences for a batch of instances (all with the same muscle names).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    kind: ClassVar[int]
    properties_type: ClassVar[type[MuscleProperties]]

    def __init__(self, properties: Sequence[MuscleProperties] | Sequence[Sequence[MuscleProperties]]):
        rows = list(properties)
        if not rows:
            raise ValueError(f"{type(self).__name__}: no muscles given")
        is_batch = not isinstance(rows[0], MuscleProperties)
        batch = [list(r) for r in rows] if is_batch else [rows]
        names = tuple(p.name for p in batch[0])
        if not names:
            raise ValueError(f"{type(self).__name__}: no muscles given")
        if len(set(names)) != len(names):
            raise ValueError(f"{type(self).__name__}: duplicate muscle names in {names}")
        for inst in batch:
            if tuple(p.name for p in inst) != names:
                raise ValueError(f"{type(self).__name__}: every batch instance needs the muscles {names}")
            for p in inst:
                if not isinstance(p, self.properties_type):
                    raise TypeError(
                        f"muscle {p.name!r}: {type(self).__name__} needs {self.properties_type.__name__}, "
                        f"got {type(p).__name__}"
                    )
        self._names = names
        self._is_batch = is_batch
        self.properties: tuple[tuple[MuscleProperties, ...], ...] = tuple(tuple(i) for i in batch)
        params = np.array([[self.pack(p) for p in inst] for inst in batch], dtype=np.float64)
        self.params: np.ndarray = params if is_batch else params[0]

    # ----------------------------------------------------------------- description
    @classmethod
    @abc.abstractmethod
    def pack(cls, props: MuscleProperties) -> list[float]:
        """Packed property row of one muscle (common slots first, then the model's)."""

    @classmethod
    def default_properties(cls, name: str, **values: float) -> MuscleProperties:
        """Properties of a muscle called ``name`` with ``values``, validated."""
        return cls.properties_type.from_mapping(name, values)

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    @property
    def n_muscles(self) -> int:
        return len(self._names)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """``(B,)`` for a batch of instances, ``()`` for a single set."""
        return self.params.shape[:-2]

    def __iter__(self) -> Iterator[MuscleProperties]:
        return iter(self.properties[0])

    def __repr__(self) -> str:
        batch = f", batch={len(self.properties)}" if self._is_batch else ""
        return f"{type(self).__name__}({', '.join(self._names)}{batch})"

    # ----------------------------------------------------------------- vectorised API
    def _broadcast(self, *arrays: ArrayLike) -> tuple[tuple[int, ...], np.ndarray, list[np.ndarray]]:
        arrs = [np.asarray(a, dtype=np.float64) for a in arrays]
        shape = np.broadcast_shapes(self.params.shape[:-1], *(a.shape for a in arrs))
        params = np.broadcast_to(self.params, shape + self.params.shape[-1:]).reshape(-1, self.params.shape[-1])
        # Writable C-contiguous copies: one array type per kernel loop (numba compiles once).
        flat = [np.require(np.broadcast_to(a, shape).ravel(), np.float64, ["C", "W"]) for a in arrs]
        return shape, np.require(params, np.float64, ["C", "W"]), flat

    def evaluate(
        self, activation: ArrayLike, fiber_length: ArrayLike, mtu_length: ArrayLike, mtu_velocity: ArrayLike = 0.0
    ) -> MuscleQuantities:
        """Every muscle quantity at the given state (inputs broadcast to ``(..., n_muscles)``)."""
        shape, params, (a, lf, lmt, vmt) = self._broadcast(activation, fiber_length, mtu_length, mtu_velocity)
        out = np.empty((a.size, N_OUT))
        kernels.evaluate_many(self.kind, params, a, lf, lmt, vmt, out)
        return MuscleQuantities.from_out(out.reshape(shape + (N_OUT,)))

    def equilibrium(
        self, activation: ArrayLike, mtu_length: ArrayLike, mtu_velocity: ArrayLike = 0.0
    ) -> MuscleQuantities:
        """Static equilibrium: fiber length (and every quantity) at activation, MTU length/velocity.

        Raises ``ValueError`` naming the muscle when no equilibrium exists.
        """
        shape, params, (a, lmt, vmt) = self._broadcast(activation, mtu_length, mtu_velocity)
        lf = np.empty(a.size)
        kernels.equilibrium_many(self.kind, params, a, lmt, vmt, lf)
        bad = np.flatnonzero(~np.isfinite(lf))
        if bad.size:
            i = bad[0]
            name = self._names[i % self.n_muscles]
            raise ValueError(
                f"muscle {name!r}: no static equilibrium at activation {a[i]:.4g}, "
                f"MTU length {lmt[i]:.6g} m, MTU velocity {vmt[i]:.4g} m/s"
            )
        out = np.empty((a.size, N_OUT))
        kernels.evaluate_many(self.kind, params, a, lf, lmt, vmt, out)
        return MuscleQuantities.from_out(out.reshape(shape + (N_OUT,)))

    def fiber_velocity(
        self, activation: ArrayLike, fiber_length: ArrayLike, mtu_length: ArrayLike, mtu_velocity: ArrayLike = 0.0
    ) -> np.ndarray:
        """dl_f/dt (m/s), the right-hand side of the fiber-length ODE."""
        return self.evaluate(activation, fiber_length, mtu_length, mtu_velocity).fiber_velocity

    def tendon_force(
        self, activation: ArrayLike, fiber_length: ArrayLike, mtu_length: ArrayLike, mtu_velocity: ArrayLike = 0.0
    ) -> np.ndarray:
        """Tendon force (N)."""
        return self.evaluate(activation, fiber_length, mtu_length, mtu_velocity).tendon_force

    def fiber_step(
        self,
        activation: ArrayLike,
        fiber_length: ArrayLike,
        mtu_length: ArrayLike,
        mtu_velocity: ArrayLike,
        dt: float,
    ) -> np.ndarray:
        """Fiber length after an implicit step of ``dt`` s (end-of-step a, MTU length/velocity)."""
        shape, params, (a, lf, lmt, vmt) = self._broadcast(activation, fiber_length, mtu_length, mtu_velocity)
        new = np.empty(a.size)
        kernels.fiber_step_many(self.kind, params, a, lf, lmt, vmt, float(dt), new)
        return new.reshape(shape)

    def activation_step(self, activation: ArrayLike, excitation: ArrayLike, dt: float) -> np.ndarray:
        """Activation after ``dt`` s of constant excitation (``muscles.activation``)."""
        shape, params, (a, u) = self._broadcast(activation, excitation)
        new = np.empty(a.size)
        kernels.activation_step_many(params, a, u, float(dt), new)
        return new.reshape(shape)

    def activation_derivative(self, activation: ArrayLike, excitation: ArrayLike) -> np.ndarray:
        """da/dt (1/s)."""
        shape, params, (a, u) = self._broadcast(activation, excitation)
        new = np.empty(a.size)
        kernels.activation_derivative_many(params, a, u, new)
        return new.reshape(shape)


def properties_from_overrides(
    base: Sequence[MuscleProperties], overrides: Mapping[str, Mapping[str, float]],
    make: Callable[[MuscleProperties, Mapping[str, float]], MuscleProperties] | None = None,
) -> list[MuscleProperties]:
    """Apply per-muscle property overrides ``{muscle: {property: value}}`` (names checked)."""
    names = [p.name for p in base]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ValueError(f"unknown muscle(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(names)}")
    out = []
    for p in base:
        changes = dict(overrides.get(p.name, {}))
        out.append(make(p, changes) if make else p.replace(**changes))
    return out
