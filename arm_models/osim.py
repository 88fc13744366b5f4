"""Read the parts of an OpenSim model file (``.osim`` XML) that Arm26 uses.

Only facts are read here (bodies, joints, coordinates, muscle properties, path points,
wrap objects); turning them into MuJoCo is ``arm_models.arm26``'s job. Supported: bodies
with mass/inertia and wrap objects (cylinder, ellipsoid, sphere), ``WeldJoint`` and
``CustomJoint``s whose rotations are linear in one coordinate, ``Thelen2003Muscle`` and
``Millard2012EquilibriumMuscle`` with ``PathPoint``s and ``PathWrap``s.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

_MUSCLE_TAGS = ("Thelen2003Muscle", "Millard2012EquilibriumMuscle")

# OpenSim property name -> snake_case name used in fes-bench (same meaning, SI units).
MUSCLE_PROPERTY_NAMES = {
    "max_isometric_force": "max_isometric_force",
    "optimal_fiber_length": "optimal_fiber_length",
    "tendon_slack_length": "tendon_slack_length",
    "pennation_angle_at_optimal": "pennation_angle_at_optimal",
    "max_contraction_velocity": "max_contraction_velocity",
    "activation_time_constant": "activation_time_constant",
    "deactivation_time_constant": "deactivation_time_constant",
    "minimum_activation": "minimum_activation",
    "FmaxTendonStrain": "fmax_tendon_strain",
    "FmaxMuscleStrain": "fmax_muscle_strain",
    "KshapeActive": "kshape_active",
    "KshapePassive": "kshape_passive",
    "Af": "af",
    "Flen": "flen",
    "fv_linear_extrap_threshold": "fv_linear_extrap_threshold",
    "maximum_pennation_angle": "maximum_pennation_angle",
}


def _vec(text: str | None) -> np.ndarray:
    return np.array([float(x) for x in (text or "").split()], dtype=float)


def _text(el: ET.Element, tag: str, default: str | None = None) -> str | None:
    child = el.find(tag)
    return child.text.strip() if child is not None and child.text is not None else default


@dataclass(frozen=True)
class WrapObject:
    """An OpenSim wrap surface fixed to a body (``xyz_body_rotation`` is body-fixed XYZ)."""

    name: str
    body: str
    kind: str  # "cylinder", "ellipsoid", "sphere"
    translation: np.ndarray
    xyz_body_rotation: np.ndarray
    quadrant: str
    radius: float = 0.0
    length: float = 0.0
    dimensions: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class Body:
    name: str
    mass: float
    mass_center: np.ndarray
    inertia: np.ndarray  # Ixx Iyy Izz Ixy Ixz Iyz about the mass centre, body frame
    wrap_objects: tuple[WrapObject, ...]


@dataclass(frozen=True)
class Coordinate:
    name: str
    default_value: float
    range: tuple[float, float]
    locked: bool
    clamped: bool


@dataclass(frozen=True)
class Joint:
    """A joint with its offset frames resolved to (body, translation, orientation)."""

    name: str
    kind: str  # "WeldJoint" or "CustomJoint"
    parent_body: str
    parent_translation: np.ndarray
    parent_orientation: np.ndarray
    child_body: str
    child_translation: np.ndarray
    child_orientation: np.ndarray
    coordinates: tuple[Coordinate, ...]
    # Rotation axes (in the parent offset frame, OpenSim's rotation1..3) with the coordinate
    # driving each ("" for a constant-zero axis).
    rotation_axes: tuple[tuple[np.ndarray, str], ...] = ()


@dataclass(frozen=True)
class PathPoint:
    name: str
    body: str
    location: np.ndarray


@dataclass(frozen=True)
class PathWrap:
    wrap_object: str
    method: str
    range: tuple[int, int]


@dataclass(frozen=True)
class Muscle:
    name: str
    model: str  # OpenSim class name
    properties: dict[str, float]  # snake_case fes-bench names
    path: tuple[PathPoint, ...]
    wraps: tuple[PathWrap, ...]


@dataclass(frozen=True)
class OsimModel:
    name: str
    gravity: np.ndarray
    bodies: dict[str, Body]
    joints: tuple[Joint, ...]
    muscles: tuple[Muscle, ...]
    markers: dict[str, tuple[str, np.ndarray]]

    @property
    def coordinates(self) -> tuple[Coordinate, ...]:
        return tuple(c for j in self.joints for c in j.coordinates)

    def muscle(self, name: str) -> Muscle:
        for m in self.muscles:
            if m.name == name:
                return m
        raise KeyError(f"no muscle {name!r}; muscles: {', '.join(m.name for m in self.muscles)}")

    def wrap_object(self, name: str) -> WrapObject:
        for b in self.bodies.values():
            for w in b.wrap_objects:
                if w.name == name:
                    return w
        raise KeyError(f"no wrap object {name!r}")


def _body_name(path: str) -> str:
    return path.rstrip("/").split("/")[-1]


def read_osim(path: str | Path) -> OsimModel:
    """Parse an OpenSim model file (the subset described in the module docstring)."""
    path = Path(path)
    root = ET.parse(path).getroot()
    model = root.find("Model")
    if model is None:
        raise ValueError(f"{path}: no <Model> element")
    gravity = _vec(_text(model, "gravity", "0 -9.80665 0"))

    bodies: dict[str, Body] = {}
    for b in model.iter("Body"):
        wraps = []
        for w in b.iter():
            kind = {"WrapCylinder": "cylinder", "WrapEllipsoid": "ellipsoid", "WrapSphere": "sphere"}.get(w.tag)
            if kind is None:
                continue
            wraps.append(
                WrapObject(
                    name=w.get("name", ""),
                    body=b.get("name", ""),
                    kind=kind,
                    translation=_vec(_text(w, "translation", "0 0 0")),
                    xyz_body_rotation=_vec(_text(w, "xyz_body_rotation", "0 0 0")),
                    quadrant=_text(w, "quadrant", "all") or "all",
                    radius=float(_text(w, "radius", "0") or 0),
                    length=float(_text(w, "length", "0") or 0),
                    dimensions=_vec(_text(w, "dimensions", "0 0 0")),
                )
            )
        bodies[b.get("name", "")] = Body(
            name=b.get("name", ""),
            mass=float(_text(b, "mass", "0") or 0),
            mass_center=_vec(_text(b, "mass_center", "0 0 0")),
            inertia=_vec(_text(b, "inertia", "0 0 0 0 0 0")),
            wrap_objects=tuple(wraps),
        )

    joints = []
    jointset = model.find("JointSet/objects")
    for j in list(jointset) if jointset is not None else []:
        frames = {}
        for f in j.iter("PhysicalOffsetFrame"):
            frames[f.get("name")] = (
                _body_name(_text(f, "socket_parent", "") or ""),
                _vec(_text(f, "translation", "0 0 0")),
                _vec(_text(f, "orientation", "0 0 0")),
            )

        def resolve(socket: str) -> tuple[str, np.ndarray, np.ndarray]:
            name = _text(j, socket, "") or ""
            if name in frames:
                return frames[name]
            return _body_name(name), np.zeros(3), np.zeros(3)

        parent = resolve("socket_parent_frame")
        child = resolve("socket_child_frame")
        coords = []
        for c in j.iter("Coordinate"):
            rng = _vec(_text(c, "range", "0 0"))
            coords.append(
                Coordinate(
                    name=c.get("name", ""),
                    default_value=float(_text(c, "default_value", "0") or 0),
                    range=(float(rng[0]), float(rng[1])),
                    locked=(_text(c, "locked", "false") == "true"),
                    clamped=(_text(c, "clamped", "false") == "true"),
                )
            )
        axes = []
        for ta in j.iter("TransformAxis"):
            if not (ta.get("name") or "").startswith("rotation"):
                continue
            coord = (_text(ta, "coordinates", "") or "").strip()
            if coord:
                fn = ta.find("LinearFunction")
                coeffs = _vec(_text(fn, "coefficients", "1 0")) if fn is not None else np.array([1.0, 0.0])
                if not np.allclose(coeffs, [1.0, 0.0]):
                    raise ValueError(f"{path}: joint {j.get('name')}: only identity LinearFunctions are supported")
            else:
                const = ta.find("Constant")
                if const is not None and float(_text(const, "value", "0") or 0) != 0.0:
                    raise ValueError(f"{path}: joint {j.get('name')}: nonzero constant rotations are not supported")
            axes.append((_vec(_text(ta, "axis", "0 0 1")), coord))
        joints.append(
            Joint(
                name=j.get("name", ""),
                kind=j.tag,
                parent_body=parent[0],
                parent_translation=parent[1],
                parent_orientation=parent[2],
                child_body=child[0],
                child_translation=child[1],
                child_orientation=child[2],
                coordinates=tuple(coords),
                rotation_axes=tuple(axes),
            )
        )

    muscles = []
    for tag in _MUSCLE_TAGS:
        for m in model.iter(tag):
            props = {}
            for osim_name, name in MUSCLE_PROPERTY_NAMES.items():
                value = _text(m, osim_name)
                if value is not None:
                    props[name] = float(value)
            points = tuple(
                PathPoint(
                    name=p.get("name", ""),
                    body=_body_name(_text(p, "socket_parent_frame", "") or _text(p, "body", "") or ""),
                    location=_vec(_text(p, "location", "0 0 0")),
                )
                for p in m.iter("PathPoint")
            )
            wraps = tuple(
                PathWrap(
                    wrap_object=_text(w, "wrap_object", "") or "",
                    method=_text(w, "method", "hybrid") or "hybrid",
                    range=tuple(int(x) for x in _vec(_text(w, "range", "-1 -1"))),  # type: ignore[arg-type]
                )
                for w in m.iter("PathWrap")
            )
            muscles.append(Muscle(m.get("name", ""), tag, props, points, wraps))

    markers = {}
    for mk in model.iter("Marker"):
        markers[mk.get("name", "")] = (
            _body_name(_text(mk, "socket_parent_frame", "") or ""),
            _vec(_text(mk, "location", "0 0 0")),
        )
    return OsimModel(model.get("name", path.stem), gravity, bodies, tuple(joints), tuple(muscles), markers)
