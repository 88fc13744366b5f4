"""Muscle properties shared by every Hill-type model, and their packed layout.

Property names follow OpenSim's ``Muscle`` and ``Thelen2003Muscle`` (snake_case, SI units:
newtons, metres, radians, seconds). Each model packs one muscle's properties into one row
of floats (``MuscleModel.params``) so that the scalar kernels, which the simulation engine
compiles into its stepping loop, read them by fixed index. The first ``N_COMMON`` slots are
the same for every model; a model appends its own from ``N_COMMON`` on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

# Packed layout, common part.
P_MAX_ISOMETRIC_FORCE = 0
P_OPTIMAL_FIBER_LENGTH = 1
P_TENDON_SLACK_LENGTH = 2
P_PENNATION_ANGLE_AT_OPTIMAL = 3
P_MAX_CONTRACTION_VELOCITY = 4
P_ACTIVATION_TIME_CONSTANT = 5
P_DEACTIVATION_TIME_CONSTANT = 6
P_MINIMUM_ACTIVATION = 7
P_ACTIVATION_DYNAMICS = 8  # ACTIVATION_OPENSIM or ACTIVATION_DISSERTATION
N_COMMON = 9

#: OpenSim's MuscleFirstOrderActivationDynamicModel: tau scales with activation.
ACTIVATION_OPENSIM = 0.0
#: Dissertation eq. (2.32): constant activation and deactivation time constants.
ACTIVATION_DISSERTATION = 1.0
ACTIVATION_DYNAMICS = {"opensim": ACTIVATION_OPENSIM, "dissertation": ACTIVATION_DISSERTATION}


def _fail(muscle: str, prop: str, value: Any, allowed: str) -> ValueError:
    return ValueError(f"muscle {muscle!r}: property {prop!r} = {value!r} is invalid; {allowed}")


@dataclass(frozen=True)
class MuscleProperties:
    """Properties every muscle model has (OpenSim ``Muscle`` base class).

    Attributes:
        name: muscle name, e.g. ``"BRA"``.
        max_isometric_force: F0, N.
        optimal_fiber_length: l0, m.
        tendon_slack_length: lTs, m.
        pennation_angle_at_optimal: alpha0, rad, in [0, pi/2).
        max_contraction_velocity: vmax, optimal fiber lengths per second.
        activation_time_constant: s.
        deactivation_time_constant: s.
        minimum_activation: lower bound of activation (OpenSim: >= 0.01 for Thelen).
        activation_dynamics: ``"opensim"`` (time constant depends on activation) or
            ``"dissertation"`` (eq. 2.32, constant time constants).
    """

    name: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle_at_optimal: float = 0.0
    max_contraction_velocity: float = 10.0
    activation_time_constant: float = 0.01
    deactivation_time_constant: float = 0.04
    minimum_activation: float = 0.01
    activation_dynamics: str = "opensim"

    #: Properties a protocol or a study may override by name.
    OVERRIDABLE: ClassVar[tuple[str, ...]] = (
        "max_isometric_force",
        "optimal_fiber_length",
        "tendon_slack_length",
        "pennation_angle_at_optimal",
        "max_contraction_velocity",
        "activation_time_constant",
        "deactivation_time_constant",
    )

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the muscle and the property if a value is invalid."""
        for f in dataclasses.fields(self):
            if f.type in ("float", float):
                value = getattr(self, f.name)
                if not isinstance(value, (int, float)) or isinstance(value, bool):
                    raise _fail(self.name, f.name, value, "expected a real number")
                if not math.isfinite(value):
                    raise _fail(self.name, f.name, value, "expected a finite number")
        positive = (
            "max_isometric_force",
            "optimal_fiber_length",
            "tendon_slack_length",
            "max_contraction_velocity",
            "activation_time_constant",
            "deactivation_time_constant",
        )
        for prop in positive:
            value = getattr(self, prop)
            if value <= 0.0:
                raise _fail(self.name, prop, value, "must be > 0")
        if not 0.0 <= self.pennation_angle_at_optimal < math.pi / 2:
            raise _fail(
                self.name, "pennation_angle_at_optimal", self.pennation_angle_at_optimal,
                "must be in [0, pi/2) rad",
            )
        if not 0.0 <= self.minimum_activation < 1.0:
            raise _fail(self.name, "minimum_activation", self.minimum_activation, "must be in [0, 1)")
        if self.activation_dynamics not in ACTIVATION_DYNAMICS:
            raise _fail(
                self.name, "activation_dynamics", self.activation_dynamics,
                f"allowed: {', '.join(ACTIVATION_DYNAMICS)}",
            )

    def replace(self, **changes: Any) -> "MuscleProperties":
        """A copy with ``changes`` applied (validated); unknown names are rejected."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(
                f"muscle {self.name!r}: unknown propert{'y' if len(unknown) == 1 else 'ies'} "
                f"{', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(known - {'name'}))}"
            )
        return dataclasses.replace(self, **changes)

    def common_row(self) -> list[float]:
        """The first ``N_COMMON`` packed slots."""
        return [
            float(self.max_isometric_force),
            float(self.optimal_fiber_length),
            float(self.tendon_slack_length),
            float(self.pennation_angle_at_optimal),
            float(self.max_contraction_velocity),
            float(self.activation_time_constant),
            float(self.deactivation_time_constant),
            float(self.minimum_activation),
            ACTIVATION_DYNAMICS[self.activation_dynamics],
        ]

    @classmethod
    def from_mapping(cls, name: str, values: Mapping[str, Any]) -> "MuscleProperties":
        """Build from a name and a mapping of property values, rejecting unknown keys."""
        known = {f.name for f in dataclasses.fields(cls)} - {"name"}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"muscle {name!r}: unknown propert{'y' if len(unknown) == 1 else 'ies'} "
                f"{', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(known))}"
            )
        return cls(name=name, **values)
