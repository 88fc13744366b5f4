"""OpenSim's Arm26 rebuilt over MuJoCo: rigid bodies, hinges, spatial tendons, force actuators.

Everything numeric comes from ``arm_models/data/arm26.osim`` (Holzbaur, Murray & Delp 2005;
adapted by the OpenSim team, CC BY 3.0) read by :func:`arm_models.osim.read_osim`: body masses,
centres of mass and full inertias (about the centre of mass, body frame), joint offset frames
and rotation axes, and the muscle path points. OpenSim's frames and gravity (0, -9.8066, 0) are
kept as they are (Y up, no Z-up conversion), so positions and lengths compare one to one with
OpenSim. There are no joint limits, no joint damping and no contacts, as in OpenSim's Arm26
(its coordinates are not clamped). A locked joint is a weld at the locked angle (no DOF), as an
OpenSim locked coordinate.

Each muscle is a MuJoCo spatial tendon through sites at OpenSim's path points. MuJoCo wraps
tendons around spheres and cylinders only, and one wrap geom between two sites, so OpenSim's
wrap objects are replaced by the surfaces in ``arm_models/data/arm26_wraps.json`` (made by
``tools/fit_arm26_wraps.py``; see ``docs/arm26_geometry.md``):

- ``TRI`` (WrapCylinder on the humerus, r = 16 mm): used as is for TRIlong, TRIlat, TRImed
  (segment P4-P5) and BRA (P1-P2);
- ``TRIlonghh`` (WrapEllipsoid) and ``TRIlongglen`` (WrapCylinder), which OpenSim chains on
  TRIlong's P1-P2 segment: one fitted sphere on the humerus, ``TRIlong_shoulder`` (centre
  (-5.8, -21.7, -12.4) mm, radius 19.1 mm) with side site ``TRIlong_shoulder_side``;
- ``BIClonghh`` (WrapEllipsoid, BIClong's P2-P3 segment): one fitted cylinder on the humerus,
  ``BIClong_shoulder`` (centre (-7.7, 11.0, -15.0) mm, radius 6.9 mm, axis (0.566, 0.458,
  0.686)) with side site ``BIClong_shoulder_side``.

The surrogates reproduce OpenSim's moment arms (RMS 0.44 mm TRIlong, 0.21 mm BIClong at the
shoulder over -30..120 deg on OpenSim's 5 deg grid), not the humeral head's shape; they are
smooth where OpenSim's own wrap solutions jump (docs/arm26_geometry.md).

Each muscle drives its tendon through a gear-1 force actuator (force = ctrl, N, unlimited, no
dynamics); MuJoCo's tendon force pulls when negative, so a muscle tension ``T`` is
``ctrl = -T``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import mujoco
import numpy as np
from dm_control import mjcf

from .osim import MUSCLE_PROPERTY_NAMES, Joint, OsimModel, read_osim
from .sparse import tendon_jacobian

ARM26_JOINTS: tuple[str, ...] = ("r_shoulder_elev", "r_elbow_flex")
ARM26_MUSCLES: tuple[str, ...] = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")

DATA_DIR = Path(__file__).resolve().parent / "data"
OSIM_PATH = DATA_DIR / "arm26.osim"
WRAPS_PATH = DATA_DIR / "arm26_wraps.json"

ACTUATIONS: tuple[str, ...] = ("muscles", "torque")
BODY_OVERRIDE_KEYS: tuple[str, ...] = ("mass", "inertia_scale", "mass_center", "inertia")
ALLOWED_MUSCLE_PROPERTIES: tuple[str, ...] = tuple(MUSCLE_PROPERTY_NAMES.values())

# Visual groups: 1 for bones, 3 for wrapping surfaces and side sites (hidden by default).
_BONE_GROUP = 1
_WRAP_GROUP = 3


def _frozen_array(values: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.array(values, dtype=float)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: expected {shape[0]} finite numbers, got {values!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class BodySpec:
    """One rigid body as in the .osim (kg, m, kg m^2).

    Attributes:
        name: OpenSim body name.
        mass: kg.
        mass_center: centre of mass in the body frame, m.
        inertia: (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) about the centre of mass, body frame, kg m^2.
    """

    name: str
    mass: float
    mass_center: np.ndarray
    inertia: np.ndarray

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass) and self.mass > 0.0):
            raise ValueError(f"body {self.name!r}: mass must be a positive number of kg, got {self.mass!r}")
        object.__setattr__(self, "mass_center", _frozen_array(self.mass_center, (3,), f"body {self.name!r}: mass_center"))
        object.__setattr__(self, "inertia", _frozen_array(self.inertia, (6,), f"body {self.name!r}: inertia"))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BodySpec):
            return NotImplemented
        return (
            self.name == other.name
            and self.mass == other.mass
            and np.array_equal(self.mass_center, other.mass_center)
            and np.array_equal(self.inertia, other.inertia)
        )

    def key(self) -> tuple:
        return (self.name, self.mass, tuple(self.mass_center), tuple(self.inertia))


def _check_keys(given: Mapping[str, Any], allowed: tuple[str, ...] | Mapping[str, Any], what: str) -> None:
    for key in given:
        if key not in allowed:
            raise ValueError(f"unknown {what} {key!r}; allowed: {', '.join(allowed)}")


def _finite(value: Any, what: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{what}: expected a finite number, got {value!r}")
    return out


@dataclass(frozen=True)
class Arm26Spec:
    """Everything that defines one Arm26 instance before compiling; perturbations edit this.

    Attributes:
        bodies: the moving bodies (``r_humerus``, ``r_ulna_radius_hand``; OpenSim's ``base`` is
            massless and welded to ground).
        muscle_properties: per muscle, the snake_case OpenSim properties from the .osim.
        locked_joints: joint -> locked angle (rad); a locked joint has no DOF.
        actuation: ``"muscles"`` (a force actuator per tendon) or ``"torque"`` (additionally a
            motor per free joint; the tendon actuators stay so the muscle indices never move).
    """

    bodies: Mapping[str, BodySpec]
    muscle_properties: Mapping[str, Mapping[str, float]]
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    actuation: str = "muscles"

    def __post_init__(self) -> None:
        object.__setattr__(self, "bodies", MappingProxyType(dict(self.bodies)))
        object.__setattr__(
            self,
            "muscle_properties",
            MappingProxyType({m: MappingProxyType(dict(p)) for m, p in self.muscle_properties.items()}),
        )
        locked = {}
        for joint, angle in self.locked_joints.items():
            if joint not in ARM26_JOINTS:
                raise ValueError(f"unknown joint {joint!r} in locked_joints; allowed: {', '.join(ARM26_JOINTS)}")
            locked[joint] = _finite(angle, f"locked_joints[{joint!r}] (rad)")
        object.__setattr__(self, "locked_joints", MappingProxyType(locked))
        if self.actuation not in ACTUATIONS:
            raise ValueError(f"unknown actuation {self.actuation!r}; allowed: {', '.join(ACTUATIONS)}")
        if tuple(self.muscle_properties) != ARM26_MUSCLES:
            raise ValueError(f"muscle_properties must list {', '.join(ARM26_MUSCLES)} in that order")

    def key(self) -> tuple:
        """A hashable summary (for caches)."""
        return (
            tuple(b.key() for b in self.bodies.values()),
            tuple((m, tuple(sorted(p.items()))) for m, p in self.muscle_properties.items()),
            tuple(sorted(self.locked_joints.items())),
            self.actuation,
        )

    def with_overrides(
        self,
        *,
        muscles: Mapping[str, Mapping[str, float]] | None = None,
        bodies: Mapping[str, Mapping[str, Any]] | None = None,
        locked_joints: Mapping[str, float] | None = None,
        actuation: str | None = None,
    ) -> "Arm26Spec":
        """A new spec with some numbers changed (this one is left as it is).

        Args:
            muscles: ``{muscle: {property: value}}``, merged into the muscle's properties
                (snake_case OpenSim names, SI units).
            bodies: ``{body: {"mass": kg, "inertia_scale": s, "mass_center": xyz,
                "inertia": (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)}}``; ``inertia`` replaces the
                inertia, then ``inertia_scale`` multiplies it. Changing the mass alone does not
                rescale the inertia.
            locked_joints: replaces the locked set (``{}`` unlocks every joint).
            actuation: ``"muscles"`` or ``"torque"``.

        Raises:
            ValueError: unknown muscle, body, property or joint (the message lists what is
                allowed), or a value that is not finite.
        """
        new_muscles = {m: dict(p) for m, p in self.muscle_properties.items()}
        for muscle, props in (muscles or {}).items():
            if muscle not in new_muscles:
                raise ValueError(f"unknown muscle {muscle!r}; allowed: {', '.join(ARM26_MUSCLES)}")
            _check_keys(props, ALLOWED_MUSCLE_PROPERTIES, f"property of muscle {muscle!r}:")
            for prop, value in props.items():
                new_muscles[muscle][prop] = _finite(value, f"muscle {muscle!r} property {prop!r}")

        new_bodies = dict(self.bodies)
        for name, changes in (bodies or {}).items():
            if name not in new_bodies:
                raise ValueError(f"unknown body {name!r}; allowed: {', '.join(self.bodies)}")
            _check_keys(changes, BODY_OVERRIDE_KEYS, f"override of body {name!r}:")
            body = new_bodies[name]
            mass = _finite(changes.get("mass", body.mass), f"body {name!r} mass (kg)")
            mass_center = changes.get("mass_center", body.mass_center)
            inertia = np.array(changes.get("inertia", body.inertia), dtype=float)
            if "inertia_scale" in changes:
                scale = _finite(changes["inertia_scale"], f"body {name!r} inertia_scale")
                if scale <= 0.0:
                    raise ValueError(f"body {name!r} inertia_scale must be positive, got {scale!r}")
                inertia = inertia * scale
            new_bodies[name] = BodySpec(name, mass, np.asarray(mass_center, dtype=float), inertia)

        return Arm26Spec(
            bodies=new_bodies,
            muscle_properties=new_muscles,
            locked_joints=dict(self.locked_joints if locked_joints is None else locked_joints),
            actuation=self.actuation if actuation is None else actuation,
        )


_OSIM_CACHE: dict[str, OsimModel] = {}


def _osim() -> OsimModel:
    key = str(OSIM_PATH)
    if key not in _OSIM_CACHE:
        _OSIM_CACHE[key] = read_osim(OSIM_PATH)
    return _OSIM_CACHE[key]


def coordinate_ranges() -> dict[str, tuple[float, float]]:
    """Each Arm26 coordinate's range (rad) in the .osim: the anatomical range of the joint."""
    return {c.name: c.range for c in _osim().coordinates if c.name in ARM26_JOINTS}


def default_spec() -> Arm26Spec:
    """The Arm26 spec as in ``arm_models/data/arm26.osim`` (no joint locked, muscle actuation)."""
    osim = _osim()
    bodies = {
        name: BodySpec(name, b.mass, b.mass_center, b.inertia) for name, b in osim.bodies.items() if b.mass > 0.0
    }
    muscles = {name: dict(osim.muscle(name).properties) for name in ARM26_MUSCLES}
    locked = {c.name: c.default_value for c in osim.coordinates if c.locked}
    return Arm26Spec(bodies=bodies, muscle_properties=muscles, locked_joints=locked)


# ---------------------------------------------------------------------------------------------
# Wrapping surfaces (fitted numbers in data/arm26_wraps.json)


@dataclass(frozen=True)
class WrapSurface:
    """A MuJoCo wrapping geom (sphere or infinite cylinder along its local z).

    ``xyz_body_rotation`` is a body-fixed X-Y-Z rotation (rad), OpenSim's convention.
    """

    name: str
    body: str
    kind: str  # "sphere" | "cylinder"
    pos: tuple[float, float, float]
    xyz_body_rotation: tuple[float, float, float]
    radius: float
    length: float  # drawing only: MuJoCo wraps cylinders as infinite
    approximates: str = ""


@dataclass(frozen=True)
class SideSite:
    """A site choosing the side a tendon wraps (MuJoCo ``sidesite``), in its body frame."""

    name: str
    body: str
    pos: tuple[float, float, float]


@dataclass(frozen=True)
class PathWrapSpec:
    """Wrap ``surface`` between OpenSim path points ``after_point`` and ``after_point + 1`` (1-based)."""

    after_point: int
    surface: str
    side_site: str | None = None


@dataclass(frozen=True)
class WrapSet:
    surfaces: Mapping[str, WrapSurface]
    side_sites: Mapping[str, SideSite]
    muscle_wraps: Mapping[str, tuple[PathWrapSpec, ...]]
    provenance: str = ""


def load_wraps(path: str | Path = WRAPS_PATH) -> WrapSet:
    """Read the wrapping surfaces, side sites and per-muscle wraps from a JSON file."""
    raw = json.loads(Path(path).read_text())
    surfaces = {
        name: WrapSurface(
            name=name,
            body=s["body"],
            kind=s["kind"],
            pos=tuple(float(x) for x in s["pos"]),  # type: ignore[arg-type]
            xyz_body_rotation=tuple(float(x) for x in s.get("xyz_body_rotation", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
            radius=float(s["radius"]),
            length=float(s.get("length", 0.0)),
            approximates=s.get("approximates", ""),
        )
        for name, s in raw["surfaces"].items()
    }
    for s in surfaces.values():
        if s.kind not in ("sphere", "cylinder") or s.radius <= 0.0:
            raise ValueError(f"{path}: surface {s.name!r}: kind must be sphere/cylinder with a positive radius")
    sides = {
        name: SideSite(name, s["body"], tuple(float(x) for x in s["pos"]))  # type: ignore[arg-type]
        for name, s in raw.get("side_sites", {}).items()
    }
    wraps: dict[str, tuple[PathWrapSpec, ...]] = {}
    for muscle, items in raw["muscle_wraps"].items():
        if muscle not in ARM26_MUSCLES:
            raise ValueError(f"{path}: unknown muscle {muscle!r}; allowed: {', '.join(ARM26_MUSCLES)}")
        specs = tuple(PathWrapSpec(int(w["after_point"]), w["surface"], w.get("side_site")) for w in items)
        for w in specs:
            if w.surface not in surfaces:
                raise ValueError(f"{path}: muscle {muscle!r}: unknown surface {w.surface!r}")
            if w.side_site is not None and w.side_site not in sides:
                raise ValueError(f"{path}: muscle {muscle!r}: unknown side site {w.side_site!r}")
        if len({w.after_point for w in specs}) != len(specs):
            raise ValueError(f"{path}: muscle {muscle!r}: MuJoCo allows one wrap geom between two sites")
        wraps[muscle] = specs
    return WrapSet(MappingProxyType(surfaces), MappingProxyType(sides), MappingProxyType(wraps), raw.get("provenance", ""))


# ---------------------------------------------------------------------------------------------
# Frames


def rotation_xyz(angles: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """Rotation matrix of a body-fixed X-Y-Z rotation (OpenSim's ``orientation``)."""
    a, b, c = angles
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx @ ry @ rz


def rotation_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a (normalised here) axis by ``angle`` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * kx @ kx


def _quat(rot: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot).ravel())
    return q


def _joint_axis(joint: Joint) -> tuple[str, np.ndarray]:
    driven = [(coord, axis) for axis, coord in joint.rotation_axes if coord]
    if len(driven) != 1:
        raise ValueError(f"joint {joint.name!r}: only one coordinate-driven rotation is supported")
    coord, axis = driven[0]
    return coord, np.asarray(axis, dtype=float) / np.linalg.norm(axis)


def _child_pose(joint: Joint, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Child body frame in the parent body frame at coordinate ``angle``: (pos, rot).

    X_PB = X_PF * R(axis, angle) * inv(X_BM), F and M the parent and child offset frames;
    OpenSim's CustomJoint axes are expressed in F, and M coincides with F at angle 0.
    """
    r_pf = rotation_xyz(joint.parent_orientation)
    r_bm = rotation_xyz(joint.child_orientation)
    r_fm = np.eye(3)
    if joint.kind != "WeldJoint":
        _, axis = _joint_axis(joint)
        r_fm = rotation_axis_angle(axis, angle)
    rot = r_pf @ r_fm @ r_bm.T
    pos = joint.parent_translation - rot @ joint.child_translation
    return pos, rot


# ---------------------------------------------------------------------------------------------
# MJCF


def build_mjcf(spec: Arm26Spec, wraps: WrapSet | None = None) -> mjcf.RootElement:
    """The MJCF model of ``spec`` (bodies, hinges or welds, sites, wrap geoms, tendons, actuators).

    Args:
        spec: the instance to build.
        wraps: wrapping surfaces; default ``arm_models/data/arm26_wraps.json`` (the fitting
            script passes candidates here).
    """
    osim = _osim()
    wraps = load_wraps() if wraps is None else wraps
    root = mjcf.RootElement(model="arm26")
    root.compiler.angle = "radian"
    root.compiler.inertiafromgeom = "false"
    root.compiler.autolimits = True
    root.option.gravity = osim.gravity
    root.option.integrator = "Euler"
    root.visual.map.znear = 0.01  # the model is ~0.6 m; default clipping is set for metres-to-tens

    bodies: dict[str, Any] = {"ground": root.worldbody}
    pending = list(osim.joints)
    while pending:  # parents before children, whatever the file order
        joint = next(j for j in pending if j.parent_body in bodies)
        pending.remove(joint)
        parent = bodies[joint.parent_body]
        coord = _joint_axis(joint)[0] if joint.kind != "WeldJoint" else None
        locked = coord is not None and coord in spec.locked_joints
        angle = spec.locked_joints.get(coord, 0.0) if coord is not None else 0.0
        pos, rot = _child_pose(joint, angle if locked else 0.0)
        body = parent.add("body", name=joint.child_body, pos=pos, quat=_quat(rot))
        bodies[joint.child_body] = body
        if coord is not None and not locked:
            _, axis_f = _joint_axis(joint)
            body.add(
                "joint",
                name=coord,
                type="hinge",
                pos=joint.child_translation,
                axis=rotation_xyz(joint.child_orientation) @ axis_f,
                limited=False,
                damping=0.0,
                armature=0.0,
            )
        b = spec.bodies.get(joint.child_body)
        if b is not None:
            body.add("inertial", pos=b.mass_center, mass=b.mass, fullinertia=b.inertia)

    _add_bone_visuals(osim, bodies)

    for surface in wraps.surfaces.values():
        kw: dict[str, Any] = dict(
            name=surface.name,
            pos=surface.pos,
            quat=_quat(rotation_xyz(surface.xyz_body_rotation)),
            group=_WRAP_GROUP,
            contype=0,
            conaffinity=0,
            rgba=(0.3, 0.5, 0.9, 0.3),
        )
        if surface.kind == "sphere":
            bodies[surface.body].add("geom", type="sphere", size=[surface.radius], **kw)
        else:
            bodies[surface.body].add("geom", type="cylinder", size=[surface.radius, 0.5 * surface.length], **kw)
    for side in wraps.side_sites.values():
        bodies[side.body].add("site", name=side.name, pos=side.pos, size=[0.002], group=_WRAP_GROUP, rgba=(0.9, 0.9, 0.2, 1))

    for name in ARM26_MUSCLES:
        muscle = osim.muscle(name)
        for point in muscle.path:
            bodies[point.body].add("site", name=point.name, pos=point.location, size=[0.003], rgba=(0.8, 0.2, 0.2, 1))
        tendon = root.tendon.add("spatial", name=name, width=0.002, rgba=(0.8, 0.2, 0.2, 1))
        wrap_after = {w.after_point: w for w in wraps.muscle_wraps.get(name, ())}
        for i, point in enumerate(muscle.path, start=1):
            tendon.add("site", site=point.name)
            w = wrap_after.get(i)
            if w is not None and i < len(muscle.path):
                kw = {"sidesite": w.side_site} if w.side_site else {}
                tendon.add("geom", geom=w.surface, **kw)

    for name in ARM26_MUSCLES:
        root.actuator.add("motor", name=name, tendon=name, gear=[1.0])
    if spec.actuation == "torque":
        for joint in ARM26_JOINTS:
            if joint not in spec.locked_joints:
                root.actuator.add("motor", name=f"{joint}_motor", joint=joint, gear=[1.0])
    return root


def _add_bone_visuals(osim: OsimModel, bodies: Mapping[str, Any]) -> None:
    """Capsules from each joint centre to the next (humerus) or to the radius styloid (forearm)."""
    kw = dict(type="capsule", group=_BONE_GROUP, contype=0, conaffinity=0, rgba=(0.9, 0.88, 0.8, 1))
    elbow = next(j for j in osim.joints if j.child_body == "r_ulna_radius_hand")
    bodies["r_humerus"].add("geom", name="r_humerus_bone", fromto=[0, 0, 0, *elbow.parent_translation], size=[0.012], **kw)
    styloid = osim.markers["r_radius_styloid"][1]
    bodies["r_ulna_radius_hand"].add("geom", name="r_forearm_bone", fromto=[0, 0, 0, *styloid], size=[0.01], **kw)


# ---------------------------------------------------------------------------------------------
# Compiled model


@dataclass(frozen=True)
class CompiledArm:
    """A compiled Arm26 and the indices the engine needs.

    Attributes:
        model: the MuJoCo model.
        spec: what it was built from.
        joint_names: all coordinates, OpenSim order (``ARM26_JOINTS``).
        free_joints: those not locked, i.e. present in qpos.
        qpos_index: free joint -> qpos address (== dof address for hinges).
        muscle_names: ``ARM26_MUSCLES``; tendon i and actuator i belong to muscle i.
        tendon_ids: per muscle.
        actuator_ids: per muscle, the gear-1 tendon force actuator (force = ctrl; tension = -ctrl).
        motor_ids: free joint -> motor actuator when ``spec.actuation == "torque"``, else empty.
        wraps: the wrapping surfaces it was built with (``None``: the shipped
            ``arm_models/data/arm26_wraps.json``).
    """

    model: mujoco.MjModel
    spec: Arm26Spec
    joint_names: tuple[str, ...]
    free_joints: tuple[str, ...]
    qpos_index: Mapping[str, int]
    muscle_names: tuple[str, ...]
    tendon_ids: np.ndarray
    actuator_ids: np.ndarray
    motor_ids: Mapping[str, int]
    wraps: WrapSet | None = None


_TEMPLATES: dict[tuple, mujoco.MjSpec] = {}


def compile_model(spec: Arm26Spec, timestep: float = 0.001, wraps: WrapSet | None = None) -> mujoco.MjModel:
    """Compile :func:`build_mjcf` to a ``mujoco.MjModel`` with the given physics step (s).

    The MJCF of a structure (locked joints, actuation, wrap set, timestep) is built with
    ``dm_control.mjcf`` once and kept as a ``mujoco.MjSpec`` template; each spec then sets its
    bodies' inertial values on a copy of the template before compiling. Only those values
    differ between specs of one structure (the muscle properties are not in the MJCF), so the
    result equals compiling ``build_mjcf(spec)`` (tested), in ~1 ms instead of ~30 ms: robustness
    studies compile one perturbed model per run.
    """
    if not (math.isfinite(timestep) and timestep > 0.0):
        raise ValueError(f"timestep must be a positive number of seconds, got {timestep!r}")
    key = (tuple(sorted(spec.locked_joints.items())), spec.actuation, repr(wraps) if wraps is not None else None,
           float(timestep))
    template = _TEMPLATES.get(key)
    if template is None:
        root = build_mjcf(spec, wraps)
        root.option.timestep = timestep
        template = mujoco.MjSpec.from_string(root.to_xml_string(), assets=root.get_assets())
        if len(_TEMPLATES) > 32:
            _TEMPLATES.clear()
        _TEMPLATES[key] = template
    edited = template.copy()
    for name, body in spec.bodies.items():
        b = edited.body(name)
        b.mass = float(body.mass)
        b.ipos = np.asarray(body.mass_center, dtype=float)
        b.fullinertia = np.asarray(body.inertia, dtype=float)
    return edited.compile()


def compile_arm(spec: Arm26Spec, timestep: float = 0.001, wraps: WrapSet | None = None) -> CompiledArm:
    """Compile ``spec`` and collect the joint, tendon and actuator indices."""
    model = compile_model(spec, timestep, wraps)
    free = tuple(j for j in ARM26_JOINTS if j not in spec.locked_joints)
    qpos_index = {j: int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]) for j in free}
    tendon_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, m) for m in ARM26_MUSCLES], dtype=int)
    actuator_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, m) for m in ARM26_MUSCLES], dtype=int)
    motor_ids = (
        {j: int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_motor")) for j in free}
        if spec.actuation == "torque"
        else {}
    )
    tendon_ids.setflags(write=False)
    actuator_ids.setflags(write=False)
    return CompiledArm(
        model=model,
        spec=spec,
        joint_names=ARM26_JOINTS,
        free_joints=free,
        qpos_index=MappingProxyType(qpos_index),
        muscle_names=ARM26_MUSCLES,
        tendon_ids=tendon_ids,
        actuator_ids=actuator_ids,
        motor_ids=MappingProxyType(motor_ids),
        wraps=wraps,
    )


# ---------------------------------------------------------------------------------------------
# Geometry


def _geometry_spec(arm: CompiledArm | Arm26Spec) -> Arm26Spec:
    spec = arm.spec if isinstance(arm, CompiledArm) else arm
    if not isinstance(spec, Arm26Spec):
        raise ValueError(f"expected a CompiledArm or an Arm26Spec, got {type(arm).__name__}")
    return dataclasses.replace(spec, locked_joints={}, actuation="muscles")


class MomentArms:
    """MTU lengths and moment arms at one posture, cheaply, for controllers (own ``MjData``).

    Evaluated on an unlocked copy of the model, so every coordinate has a moment arm.
    ``at(q)`` runs MuJoCo's kinematics and tendon stages only and returns
    ``(lengths (M,) m, moment_arms (M, 2) m)`` with OpenSim's sign (r = -dL/dq, from MuJoCo's
    tendon Jacobian). The returned arrays are owned by this object and overwritten by the
    next call; copy them to keep them.
    """

    def __init__(self, arm: CompiledArm | Arm26Spec):
        spec = _geometry_spec(arm)
        self.model = compile_model(spec, wraps=arm.wraps if isinstance(arm, CompiledArm) else None)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qadr = np.array(
            [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM26_JOINTS], dtype=int
        )
        self._dadr = np.array(
            [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM26_JOINTS], dtype=int
        )
        self._tid = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, t) for t in ARM26_MUSCLES], dtype=int)
        identity = (
            np.array_equal(self._qadr, np.arange(2))
            and np.array_equal(self._dadr, np.arange(2))
            and np.array_equal(self._tid, np.arange(len(ARM26_MUSCLES)))
        )
        if not identity:  # build_mjcf orders joints and tendons as ARM26_*; guard the fast path
            raise RuntimeError("unexpected joint/tendon order in the compiled Arm26")
        self._lengths = self.data.ten_length
        self._jac = tendon_jacobian(m, self.data)  # checks the layout once; ``at`` refills it
        self._sparse = (self.data.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
        self._moment = np.empty((m.ntendon, m.nv))

    def at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lengths (M,), moment_arms (M, 2))`` at posture ``q = (shoulder, elbow)`` rad."""
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_tendon(self.model, d)
        mujoco.mju_sparse2dense(self._jac, *self._sparse)  # tendon_jacobian's expansion, arguments bound
        np.negative(self._jac, out=self._moment)
        return self._lengths, self._moment


def mtu_geometry(arm: CompiledArm | Arm26Spec, postures: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MTU lengths and moment arms of every muscle at every posture.

    Args:
        arm: a compiled arm or a spec (locked joints are unlocked for this).
        postures: (N, 2) rad, columns ordered as ``ARM26_JOINTS``.

    Returns:
        ``mtu_length`` (N, M) m and ``moment_arm`` (N, M, 2) m, muscles ordered as
        ``ARM26_MUSCLES``; OpenSim's sign: a positive moment arm rotates the coordinate
        positively (r = -dL/dq, from MuJoCo's tendon Jacobian).
    """
    q = np.asarray(postures, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(ARM26_JOINTS):
        raise ValueError(f"postures: expected shape (N, {len(ARM26_JOINTS)}) ordered as {ARM26_JOINTS}, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("postures: every angle must be finite")
    ma = MomentArms(arm)
    lengths = np.empty((q.shape[0], len(ARM26_MUSCLES)))
    moments = np.empty((q.shape[0], len(ARM26_MUSCLES), len(ARM26_JOINTS)))
    for i, qi in enumerate(q):
        lengths[i], moments[i] = ma.at(qi)
    return lengths, moments
