"""The registered muscle models: ``Thelen2003Muscle`` and ``Millard2012EquilibriumMuscle``.

Each is a ``MuscleModel`` (``muscles.base``) whose physics are the scalar kernels of its own
module (``muscles.thelen2003``, ``muscles.millard2012``); here each model packs its properties
into the kernels' parameter rows and registers under its name.
"""

from __future__ import annotations

import math
from typing import ClassVar

from .base import MuscleModel, register_muscle_model
from .millard2012 import N_MILLARD, MillardCurves, Millard2012Properties
from .pennation import pennation_constants
from .properties import MuscleProperties
from .thelen2003 import Thelen2003Properties


@register_muscle_model
class Thelen2003Muscle(MuscleModel):
    """OpenSim's Thelen2003Muscle: elastic tendon, fixed-width pennation, Thelen f-v."""

    name: ClassVar[str] = "thelen"
    description: ClassVar[str] = "Thelen 2003 Hill-type muscle as in OpenSim (elastic tendon, pennation)"
    kind: ClassVar[int] = 1
    properties_type: ClassVar[type[MuscleProperties]] = Thelen2003Properties

    @classmethod
    def pack(cls, props: MuscleProperties) -> list[float]:
        if not isinstance(props, Thelen2003Properties):
            raise TypeError(f"muscle {props.name!r}: Thelen2003Muscle needs Thelen2003Properties")
        height, max_sin, lmin, lmin_at = pennation_constants(
            props.optimal_fiber_length, props.pennation_angle_at_optimal, props.maximum_pennation_angle
        )
        e0 = props.fmax_tendon_strain
        t1 = math.exp(3.0)
        e_toe = 99.0 * e0 * t1 / (166.0 * t1 - 67.0)
        k_lin = 0.67 / (e0 - e_toe)
        return props.common_row() + [
            props.fmax_tendon_strain,
            props.fmax_muscle_strain,
            props.kshape_active,
            props.kshape_passive,
            props.af,
            props.flen,
            props.fv_linear_extrap_threshold,
            props.maximum_pennation_angle,
            height,
            max_sin,
            lmin,
            lmin_at,
            e_toe,
            k_lin,
        ]


@register_muscle_model
class Millard2012EquilibriumMuscle(MuscleModel):
    """OpenSim's Millard2012EquilibriumMuscle: Bezier curves, damped fiber, elastic tendon."""

    name: ClassVar[str] = "millard"
    description: ClassVar[str] = (
        "Millard 2012 equilibrium muscle as in OpenSim (Bezier curves, fiber damping, pennation)"
    )
    kind: ClassVar[int] = 2
    properties_type: ClassVar[type[MuscleProperties]] = Millard2012Properties

    @classmethod
    def pack(cls, props: MuscleProperties) -> list[float]:
        if not isinstance(props, Millard2012Properties):
            raise TypeError(f"muscle {props.name!r}: Millard2012EquilibriumMuscle needs Millard2012Properties")
        height, max_sin, pennation_min, pennation_min_at = pennation_constants(
            props.optimal_fiber_length, props.pennation_angle_at_optimal, props.maximum_pennation_angle
        )
        row = props.common_row() + [
            props.fiber_damping_in_use,
            1.0 if props.use_fiber_damping else 0.0,
            1.0 if props.ignore_tendon_compliance else 0.0,
            props.maximum_pennation_angle,
            height,
            max_sin,
            pennation_min,
            pennation_min_at,
            props.minimum_fiber_length(),
        ]
        for curve in props.curves():
            row.extend(curve.packed.tolist())
        if len(row) != N_MILLARD:  # the factory's segment counts are fixed
            raise AssertionError(f"muscle {props.name!r}: packed {len(row)} slots, expected {N_MILLARD}")
        return row

    def curves(self) -> tuple[MillardCurves, ...]:
        """The curves of each muscle (first batch instance), as OpenSim builds them."""
        return tuple(p.curves() for p in self.properties[0])  # type: ignore[attr-defined]
