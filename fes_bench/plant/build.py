"""From a protocol's ``model`` block to a ready engine: spec overrides, compile, muscles.

Parameter overrides edit the ``Arm26Spec`` before compiling (never a live model), which is
also the hook robustness studies use.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

from arm_models.arm26 import Arm26Spec, CompiledArm, compile_arm, default_spec
from muscles import MuscleModel, get_muscle_model

from fes_bench.protocol.spec import ModelConfig, Protocol
from fes_bench.plant.engine import DivergenceLimits, Engine


def arm_spec(model: ModelConfig, locked_angles: Mapping[str, float], motors: bool = False) -> Arm26Spec:
    """The Arm26 spec with the protocol's overrides and locked joints (at ``locked_angles``, rad).

    ``motors`` adds a motor per free joint even for a muscle-driven arm (torque disturbances).
    """
    bodies = {}
    for name, b in model.bodies.items():
        changes = {}
        if b.mass is not None:
            changes["mass"] = b.mass
        if b.inertia_scale is not None:
            changes["inertia_scale"] = b.inertia_scale
        if b.mass_center is not None:
            changes["mass_center"] = list(b.mass_center)
        if b.inertia is not None:
            changes["inertia"] = list(b.inertia)
        bodies[name] = changes
    return default_spec().with_overrides(
        muscles={m: dict(p) for m, p in model.muscles.items()},
        bodies=bodies,
        locked_joints={j: float(locked_angles.get(j, 0.0)) for j in model.locked_joints},
        actuation="torque" if motors else model.actuation,
    )


def muscle_model(name: str, spec: Arm26Spec, activation_dynamics: str = "opensim",
                 names: tuple[str, ...] | None = None) -> MuscleModel:
    """The arm's muscles as model ``name`` (``thelen``, ``millard``, ...).

    Properties the model does not have are left out, the model's own defaults fill the rest:
    swapping Arm26's Thelen muscles for Millard ones keeps F0, l0, lTs, alpha0, vmax and the
    activation time constants, as OpenSim users do (and as the reference data were made).
    """
    cls = get_muscle_model(name)
    fields = {f.name for f in dataclasses.fields(cls.properties_type)}
    props = []
    for m in names or tuple(spec.muscle_properties):
        values = {k: v for k, v in spec.muscle_properties[m].items() if k in fields}
        values["activation_dynamics"] = activation_dynamics
        props.append(cls.properties_type.from_mapping(m, values))
    return cls(props)


def build_engine(protocol: Protocol, limits: DivergenceLimits = DivergenceLimits()) -> tuple[Engine, CompiledArm]:
    """Compile the protocol's arm and couple it with its muscle model."""
    m = protocol.model
    posture = m.initial_posture.radians()
    torque_tremor = protocol.tremor is not None and getattr(protocol.tremor, "TAG", "") == "torque"
    spec = arm_spec(m, posture, motors=torque_tremor)
    arm = compile_arm(spec, timestep=protocol.simulation.timestep)
    muscles = None
    if m.actuation == "muscles":
        muscles = muscle_model(m.muscle_model, spec, m.activation_dynamics, tuple(arm.muscle_names))
    return Engine(arm, muscles, limits), arm
