"""The controller interface and registry.

A controller is sampled: every ``sample_time`` seconds the runner hands it an
``Observation`` (what it may measure) and a ``ReferenceSample`` (the desired trajectory of
its controlled joints) and applies the returned command vector, held until the next
sample. Commands are either per-muscle excitations or one signed virtual command per
joint; the protocol's excitation mapping turns them into muscle excitations. Controllers
know nothing of the engine, the sinks or the protocol file: they get plain arrays and a
``ControllerContext`` describing the arm (names, the nominal model they may use).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Mapping, NamedTuple

import numpy as np

from muscles.jit import kernel

from fes_bench.registry import Registry

#: Output-feedback controllers see only the measured angles of their joints.
OBSERVES_JOINT_ANGLE = "joint_angle"
#: Model-based controllers see the full plant state (labelled as such in results).
OBSERVES_FULL_STATE = "full_state"


@dataclass(frozen=True)
class ControllerContext:
    """What a controller knows about the arm it drives.

    Attributes:
        joints: controlled joints (a subset of the arm's free joints), e.g. ``("r_elbow_flex",)``.
        muscles: all muscles of the arm, in engine order.
        sample_time: controller period (s).
        command_kind: ``"muscle"`` (one excitation per muscle), ``"joint"`` (one signed
            virtual command per controlled joint, split by the excitation mapping) or
            ``"channel"`` (one command in [0, 1] per electrode, straight to the stimulator: a
            fraction of the fused tetanic force with ``inverse_recruitment``).
        nominal: the controller's own nominal model description (an
            ``arm_models.arm26.Arm26Spec`` and muscle-model name for model-based controllers);
            never the plant's objects, so the plant may differ.
        muscle_model: the plant's muscle model name (``thelen``, ``millard``).
        free_joints: every free joint of the arm, in the order of ``Observation.q_all``
            (``None``: the controlled joints).
        locked_joints: each locked joint and its angle (rad).
        timestep: the physics step (s), for controllers that predict the plant over it
            (``None``: not given; a controller that needs it says so).
        extras: controller-specific hooks a controller documents (e.g. the ASMC chain's
            ``moment_arms`` and ``muscle_properties`` test doubles); the runner passes none.
        electrodes: with a stimulator between the controller and the muscles (the protocol's
            ``stimulation`` block), its channels (electrodes) in order; empty without one.
        electrode_reach: (electrodes, muscles) fraction of each muscle's motor units an electrode
            reaches (the block's channel weights, 0 where it reaches none): what a clinician knows
            of the electrodes placed. ``None`` without a stimulator.
    """

    joints: tuple[str, ...]
    muscles: tuple[str, ...]
    sample_time: float
    command_kind: str = "muscle"
    nominal: Any = None
    muscle_model: str = "thelen"
    free_joints: tuple[str, ...] | None = None
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    timestep: float | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)
    electrodes: tuple[str, ...] = ()
    electrode_reach: np.ndarray | None = None


class Observation(NamedTuple):
    """One sample of what the controller measures (immutable; a NamedTuple: built every
    controller period, so it must be cheap).

    ``q`` is always present (measured angles of the controlled joints, rad, after the sensor
    model). The full-state fields are ``None`` for output-feedback controllers.
    ``applied`` is the command the runner actually applied over the previous period (after
    saturation), which output-feedback adaptive laws need.
    """

    t: float
    q: np.ndarray
    applied: np.ndarray
    q_all: np.ndarray | None = None  # every free joint, rad (full state only)
    qdot_all: np.ndarray | None = None
    activation: np.ndarray | None = None
    fiber_length: np.ndarray | None = None
    tendon_force: np.ndarray | None = None
    excitation: np.ndarray | None = None


class ReferenceSample(NamedTuple):
    """Desired angle (rad) of each controlled joint and its first two time derivatives."""

    r: np.ndarray
    rdot: np.ndarray
    rddot: np.ndarray


class Controller(abc.ABC):
    """A sampled controller. Subclasses set the class attributes and implement ``compute``."""

    name: ClassVar[str]
    description: ClassVar[str]
    observes: ClassVar[str] = OBSERVES_JOINT_ANGLE
    #: The command kinds this controller can emit ("muscle", "joint").
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle",)

    #: Optional dataclass of the parameters; when set, the protocol's ``controller.params``
    #: is validated and converted to it (defaults filled) before the controller is built.
    Params: ClassVar[type | None] = None
    #: Whether the protocol must give a reference for at least one controlled joint.
    needs_reference: ClassVar[bool] = True

    @classmethod
    def validate_params(cls, params: Mapping[str, Any], sample_time: float, joints: tuple[str, ...]) -> list[str]:
        """Problems with ``params`` that need the sample time (s) or the controlled joints.

        Checked at ``validate`` after ``Params`` (if any) accepted the keys and types; an empty
        list means the controller can be built. The default finds none.
        """
        return []

    def precompute(self, t: np.ndarray) -> np.ndarray | None:
        """The whole command trajectory (len(t), n_commands) on the time grid ``t`` (s), for a
        controller that does not depend on the measurements (open loop); ``None`` otherwise."""
        return None

    def __init__(self, params: Any, context: ControllerContext):
        self.params = params if self.Params is not None else dict(params)
        self.context = context

    @property
    def command_names(self) -> tuple[str, ...]:
        """Names of the command vector's entries (muscles, joints or electrodes)."""
        if self.context.command_kind == "joint":
            return self.context.joints
        if self.context.command_kind == "channel":
            return self.context.electrodes
        return self.context.muscles

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        """Called once before the first sample (t = 0)."""

    @abc.abstractmethod
    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        """The command for the next period (excitations in [0, 1] or virtual commands in [-1, 1])."""

    def internals(self) -> Mapping[str, float]:
        """Internal signals to record this sample (``controller.<name>.<key>`` columns)."""
        return {}

    def internal_names(self) -> tuple[str, ...]:
        """Names of the recorded internals (fixed after ``reset``), in ``internal_values`` order."""
        return tuple(self.internals())

    def internal_values(self) -> np.ndarray:
        """The internals as one vector (the runner's fast path; override when cheaper)."""
        return np.fromiter(self.internals().values(), dtype=float)

    def metrics(self) -> Mapping[str, Any]:
        """Extra controller-specific metrics for ``metrics.json`` (at the end of a run)."""
        return {}

    def compiled_step(self) -> "CompiledStep | None":
        """This controller's period as a compiled kernel, for the runner's compiled loop.

        ``None`` (the default): the runner calls ``compute`` every period. Called after the
        first ``compute``; every later period must then be exactly what the kernel does. The
        runner uses it only when ``fes_bench.run.compiled_loops`` has a loop for the kernel.
        """
        return None


class CompiledStep(NamedTuple):
    """A controller period as a numba kernel over a state vector (``Controller.compiled_step``).

    ``kernel(state, y, applied, r, integrate, ints, blob, metrics)`` advances ``state`` in place
    by one sample period: ``applied`` the command applied over the period that ends now,
    ``integrate`` always true here. What ``y`` and ``r`` hold is the kernel's ``observes``:

    * ``OBSERVES_JOINT_ANGLE``: ``y`` the measured angles of the controlled joints (p,) rad and
      ``r`` their reference (p,) rad;
    * ``OBSERVES_FULL_STATE``: ``y`` the whole ``Observation`` as one vector, laid out as
      ``full_state_layout`` says, and ``r`` the ``ReferenceSample`` as one vector
      ``(r, rdot, rddot)`` (3 p,) rad, rad/s, rad/s^2.

    The next command is then ``state[command_index]``, the recorded internals
    ``state[internal_index]``. ``ints``, ``blob`` and ``metrics`` are the kernel's constant
    integers, constant floats and run-metric accumulators. ``finish(t)`` tells the controller
    the time of the last sample the kernel took, so that its Python side agrees.
    """

    kernel: Callable[..., None]
    state: np.ndarray
    ints: np.ndarray
    blob: np.ndarray
    metrics: np.ndarray
    command_index: np.ndarray
    internal_index: np.ndarray
    finish: Callable[[float], None]
    observes: str = OBSERVES_JOINT_ANGLE


@kernel
def full_state_layout(p: int, n_joints: int, n_muscles: int) -> tuple[int, int, int, int, int, int, int, int]:
    """Offsets of a full-state observation vector (``CompiledStep``) and its size: ``q`` (p,) rad
    measured, ``q_all``, ``qdot_all`` (n_joints,) rad, rad/s, ``activation``, ``fiber_length`` (m),
    ``tendon_force`` (N), ``excitation`` (n_muscles,) each, in ``Observation``'s order."""
    q_all = p
    qdot_all = q_all + n_joints
    activation = qdot_all + n_joints
    fiber_length = activation + n_muscles
    tendon_force = fiber_length + n_muscles
    excitation = tendon_force + n_muscles
    return 0, q_all, qdot_all, activation, fiber_length, tendon_force, excitation, excitation + n_muscles


CONTROLLERS: Registry[type[Controller]] = Registry("controller", entry_points="fes_bench.controllers")


def register_controller(cls: type[Controller]) -> type[Controller]:
    """Class decorator adding a controller to ``CONTROLLERS`` under ``cls.name``."""
    CONTROLLERS.add(cls.name, cls)
    return cls
