"""The protocol file: typed, frozen configuration with strict loading and ``--set`` overrides.

A protocol YAML says what is simulated (``model``, ``simulation``), what the arm should do
(``reference``), how it is controlled and measured (``controller``, ``sensors``,
``excitation``, ``tremor``, ``voluntary``) and what comes out (``outputs``, ``metrics``).
``load_protocol`` parses it with ``yaml.safe_load``, applies ``--set key.path=value``
overrides to the raw tree (so they are validated exactly like the file), converts it with
``fes_bench.protocol.schema`` and then checks cross-references (joint and muscle names, registry
names, controller rate against the physics step, files). Every problem is reported with the
file, the key path and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Literal, Mapping, Sequence

import yaml

from arm_models.arm26 import ARM26_JOINTS, ARM26_MUSCLES, coordinate_ranges

from fes_bench.errors import ConfigError
from fes_bench.protocol.schema import empty_mapping, Problems, convert, convert_dataclass, join, to_plain
from fes_bench.protocol import yaml_io
from fes_bench.protocol.signals import SignalNode
from fes_bench.protocol.stimulation import StimulationConfig, resolve as resolve_stimulation, stimulation_problems
from fes_bench.protocol.tremor import TREMOR_NODE, TremorModel
from fes_bench.protocol.voluntary import VoluntaryConfig

ANGLE_UNITS = ("deg", "rad")


def period_in_steps(rate_hz: float, timestep: float) -> float:
    """A sampler's period in physics steps (whole for a valid protocol: ``check_protocol``)."""
    return 1.0 / rate_hz / timestep


def steps_per_period(rate_hz: float, timestep: float) -> int:
    """Physics steps per period of a ``rate_hz`` sampler (the controller's, the sensor's)."""
    return max(1, int(round(period_in_steps(rate_hz, timestep))))


def _whole_period(rate_hz: float, timestep: float) -> bool:
    ratio = period_in_steps(rate_hz, timestep)
    return ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) <= 1e-6 * max(1.0, ratio)


def to_radians(value: float, units: str) -> float:
    return math.radians(value) if units == "deg" else float(value)


# ----------------------------------------------------------------------------- model
@dataclass(frozen=True)
class BodyOverride:
    """Per-body parameter overrides (body frame, about the centre of mass).

    Attributes:
        mass: kg (the inertia is not rescaled by a mass change; use ``inertia_scale``).
        inertia_scale: factor on the inertia tensor.
        mass_center: centre of mass (x, y, z) in the body frame, m.
        inertia: (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) about the centre of mass, kg m^2 (replaces it;
            ``inertia_scale`` then multiplies it).
    """

    mass: float | None = None
    inertia_scale: float | None = None
    mass_center: tuple[float, float, float] | None = None
    inertia: tuple[float, float, float, float, float, float] | None = None

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.mass is not None and not 0.0 < self.mass <= BODY_MASS_MAX:
            out.append(("mass", f"must be in (0, {BODY_MASS_MAX:g}] kg, got {self.mass!r}"))
        if self.inertia_scale is not None and not 0.0 < self.inertia_scale <= INERTIA_SCALE_MAX:
            out.append(("inertia_scale", f"must be in (0, {INERTIA_SCALE_MAX:g}], got {self.inertia_scale!r}"))
        if self.mass_center is not None and max(abs(c) for c in self.mass_center) > MASS_CENTER_MAX:
            out.append(("mass_center", f"each coordinate must lie within +-{MASS_CENTER_MAX:g} m of the body frame"))
        if self.inertia is not None:
            out += [("inertia", m) for m in inertia_problems(self.inertia)]
        return out


#: Largest body mass (kg) and inertia-scale factor an override may set: a whole adult is ~100 kg.
BODY_MASS_MAX = 500.0
INERTIA_SCALE_MAX = 100.0
#: Largest principal moment of inertia (kg m^2) and centre-of-mass offset (m) of an arm segment.
INERTIA_MAX = 100.0
MASS_CENTER_MAX = 2.0


def inertia_problems(inertia: Sequence[float]) -> list[str]:
    """Why ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` (kg m^2) is not a rigid body's inertia, if it is not.

    A physical inertia tensor is symmetric positive definite and its principal moments satisfy the
    triangle inequality ``A + B >= C`` (MuJoCo's compiler checks both, with its own message).
    """
    import numpy as np

    xx, yy, zz, xy, xz, yz = (float(v) for v in inertia)
    if not all(math.isfinite(v) for v in (xx, yy, zz, xy, xz, yz)):
        return ["every component must be finite"]
    eig = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    text = ", ".join(f"{e:.4g}" for e in eig)
    if eig[0] <= 0.0:
        return [f"must be positive definite; its principal moments are {text} kg m^2"]
    if eig[2] > INERTIA_MAX:
        return [f"principal moments {text} kg m^2 exceed {INERTIA_MAX:g} kg m^2"]
    if eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
        return [f"principal moments {text} kg m^2 violate the triangle inequality A + B >= C"]
    return []


@dataclass(frozen=True)
class Posture:
    """Joint angles (and optionally speeds) with explicit units."""

    units: Literal["deg", "rad"]
    angles: Mapping[str, float] = field(default_factory=empty_mapping)
    speeds: Mapping[str, float] = field(default_factory=empty_mapping)

    def radians(self) -> dict[str, float]:
        return {j: to_radians(v, self.units) for j, v in self.angles.items()}

    def speeds_radians(self) -> dict[str, float]:
        return {j: to_radians(v, self.units) for j, v in self.speeds.items()}


#: Overridable muscle properties and their valid ranges (SI units; lower bound excluded unless
#: it is 0 for the pennation): fibers and tendons shorter than the limb, time constants under a
#: second, pennation below Thelen's and Millard's maximum (~84 deg). The isometric force may go
#: far beyond a human muscle's (~6 kN: robustness studies push it to make runs diverge) up to
#: 1e7 N, where the engine's divergence check (20 F0) still fires before MuJoCo's own control
#: limit (1e10) discards the force; beyond it a run could not be told diverged.
MUSCLE_PROPERTY_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType({
    "max_isometric_force": (0.0, 1.0e7),  # N
    "optimal_fiber_length": (0.0, 1.0),  # m
    "tendon_slack_length": (0.0, 1.0),  # m
    "pennation_angle_at_optimal": (0.0, 1.4),  # rad (80 deg)
    "max_contraction_velocity": (0.0, 50.0),  # optimal fiber lengths per s
    "activation_time_constant": (0.0, 1.0),  # s
    "deactivation_time_constant": (0.0, 1.0),  # s
})
MUSCLE_OVERRIDE_KEYS = tuple(MUSCLE_PROPERTY_RANGES)
#: How far (rad) an initial angle may lie outside the joint's range in the .osim (10 deg).
POSTURE_MARGIN = math.radians(10.0)
#: Most physics steps a run may have: the recorded series take ~1.3 kB per step (about 2.6 GB
#: at the limit, 33 min at the default 1 ms step).
MAX_PHYSICS_STEPS = 2_000_000


@dataclass(frozen=True)
class ModelConfig:
    """The plant.

    Attributes:
        arm: arm model (``arm26``).
        muscle_model: a registered muscle model (``thelen``, ``millard``).
        activation_dynamics: ``opensim`` (tau depends on activation) or ``dissertation`` (eq 2.32).
        actuation: ``muscles`` or ``torque`` (a motor per free joint, no muscles).
        locked_joints: joints held at their initial angle (no DOF).
        muscles: per-muscle property overrides ``{muscle: {property: value}}`` (SI units).
        bodies: per-body overrides (mass, inertia_scale).
        initial_posture: joint angles/speeds at t = 0 (unlisted joints: 0).
        initial_activation: one value for all muscles, a ``{muscle: value}`` mapping (unlisted
            muscles take the excitation at t = 0), or ``excitation`` (each muscle starts at its
            excitation at t = 0, OpenSim's usual set-up). Fibers start at static equilibrium.
    """

    arm: Literal["arm26"] = "arm26"
    muscle_model: str = "thelen"
    activation_dynamics: Literal["opensim", "dissertation"] = "opensim"
    actuation: Literal["muscles", "torque"] = "muscles"
    locked_joints: tuple[str, ...] = ()
    muscles: Mapping[str, Mapping[str, float]] = field(default_factory=empty_mapping)
    bodies: Mapping[str, BodyOverride] = field(default_factory=empty_mapping)
    initial_posture: Posture = Posture(units="deg")
    initial_activation: float | Mapping[str, float] | Literal["excitation"] = "excitation"


@dataclass(frozen=True)
class SimulationConfig:
    """Duration (s), physics step (s) and the run's seed (noise, tremor jitter)."""

    duration: float
    timestep: float = 0.001
    seed: int = 0

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.duration <= 0:
            out.append(("duration", f"must be > 0 s, got {self.duration}"))
        if not 1e-5 <= self.timestep <= 0.01:
            out.append(("timestep", f"must be in [1e-5, 0.01] s, got {self.timestep}"))
        elif self.duration > 0 and self.duration < self.timestep:
            out.append(("duration", f"{self.duration:g} s is shorter than one physics step ({self.timestep:g} s)"))
        elif self.duration > 0 and self.steps > MAX_PHYSICS_STEPS:
            out.append(("duration", f"{self.duration:g} s at {self.timestep:g} s per step is {self.steps:,} physics "
                                    f"steps; the limit is {MAX_PHYSICS_STEPS:,} (the recorded series would not fit "
                                    "in memory)"))
        if self.seed < 0:
            out.append(("seed", "must be >= 0"))
        return out

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.timestep))


# ----------------------------------------------------------------------------- reference
@dataclass(frozen=True)
class ReferenceConfig:
    """Desired trajectory of one joint: a signal node with explicit angle units."""

    units: Literal["deg", "rad"]
    signal: SignalNode


# ----------------------------------------------------------------------------- controller
@dataclass(frozen=True)
class JointMapping:
    """Signed virtual command -> excitations (dissertation section 5.9).

    A positive command ``v`` drives the agonists with ``gain * v``, a negative one the
    antagonists with ``gain * |v|``; the command is saturated to [-1, 1] first.
    """

    agonists: tuple[str, ...]
    antagonists: tuple[str, ...] = ()
    gain: float = 1.0

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if not self.agonists:
            out.append(("agonists", "needs at least one muscle"))
        both = set(self.agonists) & set(self.antagonists)
        if both:
            out.append(("antagonists", f"muscles in both groups: {sorted(both)}"))
        if self.gain <= 0:
            out.append(("gain", "must be > 0"))
        return out


@dataclass(frozen=True)
class ControllerConfig:
    """The controller: a registered name, its parameters, rate, observation and mapping.

    Attributes:
        name: a registered controller (``fes-bench list`` shows them).
        rate_hz: sample rate; its period must be a whole multiple of the physics step.
        joints: controlled joints (default: the joints with a reference).
        observes: what it measures; defaults to the controller's own kind
            (``joint_angle`` for output feedback, ``full_state`` for model-based).
        params: the controller's parameters (validated by the controller).
        mapping: per joint, how a signed virtual command maps to muscles (controllers that
            emit joint commands); per-muscle controllers need none.
    """

    name: str = "open_loop"
    rate_hz: float = 1000.0
    joints: tuple[str, ...] = ()
    observes: Literal["joint_angle", "full_state"] | None = None
    params: Mapping[str, Any] = field(default_factory=empty_mapping)
    mapping: Mapping[str, JointMapping] = field(default_factory=empty_mapping)

    def validate(self) -> list[tuple[str, str]]:
        return [("rate_hz", "must be > 0")] if self.rate_hz <= 0 else []


# ----------------------------------------------------------------------------- sensing, drive
@dataclass(frozen=True)
class SensorConfig:
    """What the controller measures of each controlled joint angle.

    Attributes:
        rate_hz: sampling rate (default: the controller's); the controller sees the last sample.
        noise_std: additive Gaussian noise (std, in ``units``), seeded by the run seed.
        quantization: resolution (in ``units``); 0 for none.
        delay: transport delay (s), a whole number of physics steps.
        units: units of ``noise_std`` and ``quantization``.
    """

    rate_hz: float | None = None
    noise_std: float = 0.0
    quantization: float = 0.0
    delay: float = 0.0
    units: Literal["deg", "rad"] = "deg"

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.rate_hz is not None and self.rate_hz <= 0:
            out.append(("rate_hz", "must be > 0"))
        for key in ("noise_std", "quantization", "delay"):
            if getattr(self, key) < 0:
                out.append((key, "must be >= 0"))
        return out


@dataclass(frozen=True)
class ExcitationConfig:
    """How drives combine: ``clip(baseline + voluntary + tremor + FES, 0, 1)`` per muscle.

    ``baseline`` is a constant drive per muscle (a number applies to every muscle).
    """

    baseline: float | Mapping[str, float] = 0.0


@dataclass(frozen=True)
class OutputsConfig:
    """What a run writes.

    Attributes:
        folder: run folder (``{name}`` expands to the protocol name); ``--out`` overrides it.
        signals: glob patterns of time-series columns to keep (``time`` always kept).
        formats: ``parquet`` is always written; add ``csv`` for a CSV copy.
        rerun: also record a Rerun ``.rrd`` file in the run folder.
        decimation: keep every n-th physics step in the time series.
    """

    folder: str = "runs/{name}"
    signals: tuple[str, ...] = ("*",)
    formats: tuple[Literal["parquet", "csv"], ...] = ("parquet",)
    rerun: bool = False
    decimation: int = 1

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.decimation < 1:
            out.append(("decimation", "must be >= 1"))
        if not self.signals:
            out.append(("signals", "needs at least one pattern"))
        return out


@dataclass(frozen=True)
class MetricsConfig:
    """Metric settings (see ``docs/metrics.md``).

    Attributes:
        settle_window: s; the ``settled`` block starts here.
        settling_band: band (in ``units``) the error must stay within for the settling time.
        tremor_band_hz: band of the tremor power metric.
        units: units of ``settling_band``.
    """

    settle_window: float = 1.0
    settling_band: float = 2.0
    units: Literal["deg", "rad"] = "deg"
    tremor_band_hz: tuple[float, float] = (3.0, 12.0)

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.settle_window < 0:
            out.append(("settle_window", "must be >= 0 s"))
        if self.settling_band <= 0:
            out.append(("settling_band", "must be > 0"))
        lo, hi = self.tremor_band_hz
        if not 0 < lo < hi:
            out.append(("tremor_band_hz", "needs 0 < low < high"))
        return out


# ----------------------------------------------------------------------------- protocol
@dataclass(frozen=True)
class Protocol:
    """A complete experiment. ``source`` is the file it came from (not written back)."""

    name: str
    simulation: SimulationConfig
    description: str = ""
    model: ModelConfig = ModelConfig()
    reference: Mapping[str, ReferenceConfig] = field(default_factory=empty_mapping)
    controller: ControllerConfig = ControllerConfig()
    sensors: SensorConfig = SensorConfig()
    excitation: ExcitationConfig = ExcitationConfig()
    tremor: TremorModel | None = None
    voluntary: VoluntaryConfig | None = None
    stimulation: StimulationConfig | None = None
    variants: Mapping[str, Any] = field(default_factory=empty_mapping)
    outputs: OutputsConfig = OutputsConfig()
    metrics: MetricsConfig = MetricsConfig()
    source: str = field(default="<memory>", compare=False, repr=False)

    @property
    def controlled_joints(self) -> tuple[str, ...]:
        return self.controller.joints or tuple(self.reference)

    @property
    def free_joints(self) -> tuple[str, ...]:
        return tuple(j for j in ARM26_JOINTS if j not in self.model.locked_joints)


_TOP_KEYS = {f.name for f in dataclasses.fields(Protocol)} - {"source"}


# ----------------------------------------------------------------------------- overrides
def parse_set(expr: str) -> tuple[tuple[str, ...], Any]:
    """``a.b.c=value`` -> (("a", "b", "c"), value), the value parsed as a YAML scalar/flow node."""
    if "=" not in expr:
        raise ValueError(f"--set {expr!r}: expected KEY.PATH=VALUE")
    key, raw = expr.split("=", 1)
    parts = tuple(p for p in key.strip().split("."))
    if not all(parts):
        raise ValueError(f"--set {expr!r}: empty key in {key!r}")
    try:
        value = yaml.load(raw, Loader=yaml_io.StrictLoader) if raw.strip() else ""  # noqa: S506 (safe, strict)
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {expr!r}: value is not valid YAML: {exc}") from None
    return parts, value


def apply_sets(tree: Any, sets: list[str], source: str) -> Any:
    """Apply ``--set`` overrides to a raw YAML tree (copied, unless there are none), creating
    missing mappings."""
    if not sets:
        return tree if tree is not None else {}
    tree = yaml_io.copy_tree(tree) if tree is not None else {}
    for expr in sets:
        try:
            parts, value = parse_set(expr)
        except ValueError as exc:
            raise ConfigError(source, [("--set", str(exc))]) from None
        node = tree
        for i, p in enumerate(parts[:-1]):
            if not isinstance(node, dict):
                raise ConfigError(source, [(".".join(parts[:i]), f"--set {expr}: not a mapping, cannot set {p!r}")])
            if p not in node or node[p] is None:
                node[p] = {}
            node = node[p]
        if not isinstance(node, dict):
            raise ConfigError(source, [(".".join(parts[:-1]), f"--set {expr}: not a mapping")])
        node[parts[-1]] = value
    return tree


# ----------------------------------------------------------------------------- loading
def read_yaml(path: str | Path, *, copy: bool = True) -> Any:
    """A configuration file, read strictly (``fes_bench.protocol.yaml_io``): ``ConfigError``
    naming the file and line on anything malformed. ``copy=False``: the parsed tree itself, to
    look at only."""
    return yaml_io.read_yaml(path, copy=copy)


def load_protocol(path: str | Path, sets: list[str] | None = None, variant: str | None = None,
                  plugins: PluginCheck | None = None) -> Protocol:
    """Read, override, convert and check a protocol file. Raises ``ConfigError``.

    ``variant`` names an entry of the file's ``variants`` (a partial protocol tree, e.g. another
    FES controller) merged over the file before the overrides.
    """
    path = Path(path)
    tree = read_yaml(path)
    if variant is not None:
        tree = select_variant(tree, variant, str(path))
    tree = apply_sets(tree, list(sets or []), str(path))
    return protocol_from_tree(tree, source=str(path), base=path.parent, plugins=plugins)


def merge_variant(tree: Mapping[str, Any], variant: Mapping[str, Any] | None) -> dict[str, Any]:
    """``tree`` with the top-level blocks of ``variant`` replacing its own (deep copies)."""
    out = yaml_io.copy_tree(dict(tree))
    for key, value in (variant or {}).items():
        out[key] = yaml_io.copy_tree(value)
    return out


def select_variant(tree: Any, name: str, source: str) -> dict[str, Any]:
    """The protocol tree with variant ``name`` merged in (its ``variants`` kept for reference)."""
    variants = tree.get("variants") if isinstance(tree, Mapping) else None
    if not isinstance(variants, Mapping) or name not in variants:
        names = ", ".join(variants) if isinstance(variants, Mapping) else "(none)"
        raise ConfigError(source, [("variants", f"no variant {name!r}; variants: {names}")])
    return merge_variant(tree, variants[name])


#: The run layer's check of a protocol's plug-in blocks (the controller's, against the registry
#: above this layer): adds problems with their key paths and returns the protocol with the
#: plug-in's defaults made explicit. ``protocol_from_tree`` calls it on the protocol and on
#: every variant, so this layer never imports what sits above it.
PluginCheck = Callable[["Protocol", Problems], "Protocol"]


def protocol_from_tree(tree: Any, source: str = "<memory>", base: Path | None = None,
                       plugins: PluginCheck | None = None) -> Protocol:
    """Convert a plain tree to a checked ``Protocol`` (file paths relative to ``base``).

    ``plugins`` checks the plug-in blocks (``fes_bench.run.load.check_plugins``); without it they
    are parsed but not checked against their plug-ins (use ``fes_bench.load_protocol``).
    """
    problems = Problems()
    if not isinstance(tree, Mapping):
        raise ConfigError(source, [("", f"expected a mapping at the top level, got {type(tree).__name__}")])
    raw = dict(tree)
    tremor_raw = raw.pop("tremor", None)
    voluntary_raw = raw.pop("voluntary", None)
    proto = convert_dataclass(raw, Protocol, "", problems)
    tremor = voluntary = None
    if tremor_raw is not None:
        tremor = convert(tremor_raw, TREMOR_NODE, "tremor", problems)
    if voluntary_raw is not None:
        voluntary = convert_dataclass(voluntary_raw, VoluntaryConfig, "voluntary", problems)
    if problems:
        raise ConfigError(source, problems.items)
    proto = dataclasses.replace(proto, tremor=tremor, voluntary=voluntary, source=source)
    proto = _resolve_paths(proto, base or Path.cwd())
    check_protocol(proto, problems)
    if proto.stimulation is not None:
        found, params = stimulation_problems(proto.stimulation, proto.simulation.timestep)
        for sub, msg in found:
            problems.add(join("stimulation", sub), msg)
        if proto.model.actuation != "muscles":
            problems.add("stimulation", "stimulates muscles: needs model.actuation: muscles")
        if proto.controller.name == "open_loop":
            problems.add("stimulation", "the open_loop controller prescribes excitations, not a stimulator's "
                                        "commands; remove the stimulation block or use a feedback controller")
        if not found:
            proto = dataclasses.replace(proto, stimulation=resolve_stimulation(proto.stimulation, params))
    if plugins is not None:
        proto = plugins(proto, problems)
    if problems:
        raise ConfigError(source, problems.items)
    for name, variant in proto.variants.items():
        if not isinstance(variant, Mapping):
            problems.add(f"variants.{name}", "expected a mapping of protocol blocks to replace")
            continue
        bad = sorted(set(variant) - _TOP_KEYS - {"variants"})
        for key in bad:
            problems.add(f"variants.{name}.{key}", f"unknown key; allowed: {', '.join(sorted(_TOP_KEYS))}")
        if bad or "variants" in variant:
            continue
        try:
            protocol_from_tree(merge_variant({k: v for k, v in tree.items() if k != "variants"}, variant),
                               source=source, base=base, plugins=plugins)
        except ConfigError as exc:
            for path, msg in exc.problems:
                problems.add(f"variants.{name}.{path}", msg)
    if problems:
        raise ConfigError(source, problems.items)
    return proto


def _resolve_paths(p: Protocol, base: Path) -> Protocol:
    refs = {j: dataclasses.replace(r, signal=r.signal.resolve_paths(base)) for j, r in p.reference.items()}
    ctrl_params = dict(p.controller.params)
    return dataclasses.replace(p, reference=MappingProxyType(refs),
                               controller=dataclasses.replace(p.controller, params=MappingProxyType(ctrl_params)))


def check_protocol(p: Protocol, problems: Problems) -> None:
    """Cross-field checks against the arm's names and the muscle-model registry (the controller
    block is the plug-in check's, ``PluginCheck``)."""
    from muscles import muscle_models

    m = p.model
    for i, j in enumerate(m.locked_joints):
        if j not in ARM26_JOINTS:
            problems.add(f"model.locked_joints[{i}]", f"unknown joint {j!r}; joints: {', '.join(ARM26_JOINTS)}")
    if len(set(m.locked_joints)) != len(m.locked_joints):
        problems.add("model.locked_joints", "lists a joint twice")
    if m.actuation == "muscles" and m.muscle_model not in muscle_models():
        problems.add("model.muscle_model", f"unknown muscle model {m.muscle_model!r}; valid: {', '.join(sorted(muscle_models()))}")
    for mus, props in m.muscles.items():
        if mus not in ARM26_MUSCLES:
            problems.add(f"model.muscles.{mus}", f"unknown muscle; muscles: {', '.join(ARM26_MUSCLES)}")
            continue
        for key, value in props.items():
            if key not in MUSCLE_OVERRIDE_KEYS:
                problems.add(f"model.muscles.{mus}.{key}", f"unknown property; allowed: {', '.join(MUSCLE_OVERRIDE_KEYS)}")
            elif not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                problems.add(f"model.muscles.{mus}.{key}", f"expected a number, got {value!r}")
            else:
                lo, hi = MUSCLE_PROPERTY_RANGES[key]
                inside = (lo <= value <= hi) if key == "pennation_angle_at_optimal" else (lo < value <= hi)
                if not inside:
                    bracket = "[" if key == "pennation_angle_at_optimal" else "("
                    problems.add(f"model.muscles.{mus}.{key}", f"{value!r} is outside the valid range "
                                                               f"{bracket}{lo:g}, {hi:g}]")
    from arm_models.arm26 import default_spec

    bodies = tuple(default_spec().bodies)
    for body in m.bodies:
        if body not in bodies:
            problems.add(f"model.bodies.{body}", f"unknown body; bodies: {', '.join(bodies)}")
    for key, values in (("angles", m.initial_posture.angles), ("speeds", m.initial_posture.speeds)):
        for j in values:
            if j not in ARM26_JOINTS:
                problems.add(f"model.initial_posture.{key}.{j}", f"unknown joint; joints: {', '.join(ARM26_JOINTS)}")
    # Arm26's coordinates are not clamped (OpenSim's tutorial kinematics dip 0.13 deg below the
    # elbow's 0), so a start within POSTURE_MARGIN of the .osim range is accepted.
    ranges = coordinate_ranges()
    units = m.initial_posture.units
    for j, v in m.initial_posture.radians().items():
        if j in ranges and not ranges[j][0] - POSTURE_MARGIN <= v <= ranges[j][1] + POSTURE_MARGIN:
            lo, hi = (math.degrees(x) if units == "deg" else x for x in ranges[j])
            problems.add(f"model.initial_posture.angles.{j}", f"{m.initial_posture.angles[j]:g} {units} is outside "
                                                             f"the joint's range [{lo:.4g}, {hi:.4g}] {units} "
                                                             "(arm26.osim) by more than 10 deg")
    for j, v in m.initial_posture.speeds_radians().items():
        if abs(v) > 50.0:  # rad/s; the engine's divergence limit is 200 rad/s
            problems.add(f"model.initial_posture.speeds.{j}", f"{m.initial_posture.speeds[j]:g} {units}/s is beyond "
                                                             "50 rad/s")
    if isinstance(m.initial_activation, float):
        if not 0.0 <= m.initial_activation <= 1.0:
            problems.add("model.initial_activation", "must be in [0, 1]")
    elif isinstance(m.initial_activation, Mapping):
        for mus, v in m.initial_activation.items():
            if mus not in ARM26_MUSCLES:
                problems.add(f"model.initial_activation.{mus}", f"unknown muscle; muscles: {', '.join(ARM26_MUSCLES)}")
            elif not 0.0 <= v <= 1.0:
                problems.add(f"model.initial_activation.{mus}", "must be in [0, 1]")
    if isinstance(p.excitation.baseline, Mapping):
        for mus, v in p.excitation.baseline.items():
            if mus not in ARM26_MUSCLES:
                problems.add(f"excitation.baseline.{mus}", f"unknown muscle; muscles: {', '.join(ARM26_MUSCLES)}")
            elif not 0.0 <= v <= 1.0:
                problems.add(f"excitation.baseline.{mus}", "must be in [0, 1]")
    elif not 0.0 <= p.excitation.baseline <= 1.0:
        problems.add("excitation.baseline", "must be in [0, 1]")

    free = p.free_joints
    for j in p.reference:
        if j not in ARM26_JOINTS:
            problems.add(f"reference.{j}", f"unknown joint; joints: {', '.join(ARM26_JOINTS)}")
        elif j not in free:
            problems.add(f"reference.{j}", "joint is locked (model.locked_joints)")
    for i, j in enumerate(p.controller.joints):
        if j not in free:
            problems.add(f"controller.joints[{i}]", f"{j!r} is not a free joint; free joints: {', '.join(free)}")
    for j, r in p.reference.items():
        for sub, msg in _signal_file_problems(r.signal):
            problems.add(join(f"reference.{j}.signal", sub), msg)

    c = p.controller
    if c.rate_hz > 0 and p.simulation.timestep > 0 and not _whole_period(c.rate_hz, p.simulation.timestep):
        problems.add("controller.rate_hz", f"period {1.0 / c.rate_hz:.6g} s must be a whole multiple of the physics "
                                           f"step simulation.timestep = {p.simulation.timestep:g} s")
    for j, mp in c.mapping.items():
        if j not in free:
            problems.add(f"controller.mapping.{j}", f"not a free joint; free joints: {', '.join(free)}")
        for group in ("agonists", "antagonists"):
            for i, mus in enumerate(getattr(mp, group)):
                if mus not in ARM26_MUSCLES:
                    problems.add(f"controller.mapping.{j}.{group}[{i}]", f"unknown muscle {mus!r}; muscles: {', '.join(ARM26_MUSCLES)}")
    s = p.sensors
    if s.rate_hz is not None and s.rate_hz > 0:
        if not _whole_period(s.rate_hz, p.simulation.timestep):
            problems.add("sensors.rate_hz", "period must be a whole multiple of simulation.timestep")
    d = s.delay / p.simulation.timestep
    if abs(d - round(d)) > 1e-6 * max(1.0, d):
        problems.add("sensors.delay", "must be a whole number of physics steps (simulation.timestep)")
    if s.delay >= p.simulation.duration > 0:
        problems.add("sensors.delay", f"{s.delay:g} s is not shorter than the run ({p.simulation.duration:g} s): "
                                      "the controller would measure nothing but the initial posture")
    if not _SAFE_NAME.match(p.name) or p.name in (".", ".."):
        problems.add("name", f"{p.name[:80]!r}: use letters, digits, '_', '-' and '.' (it names the run folder)")
    for sub, msg in _folder_problems(p.outputs.folder):
        problems.add("outputs.folder", msg)
    for i, pattern in enumerate(p.outputs.signals):
        if not pattern:
            problems.add(f"outputs.signals[{i}]", "empty pattern")
    if p.simulation.timestep > 0 and p.outputs.decimation >= 1:
        _filter_problems(p, problems)
    if p.tremor is not None:
        for sub, msg in p.tremor.check(p):
            problems.add(join("tremor", sub), msg)
    if p.voluntary is not None:
        for sub, msg in p.voluntary.check(p):
            problems.add(join("voluntary", sub), msg)


def _filter_problems(p: Protocol, problems: Problems) -> None:
    """Filter cut-offs against the rate of the series they filter: the metrics' bands and the
    voluntary-preservation low-pass act on the recorded series (``1 / (timestep * decimation)``),
    the tremor generators' filters on the physics step."""
    recorded = 1.0 / (p.simulation.timestep * p.outputs.decimation)
    nyquist = recorded / 2.0
    what = f"the Nyquist frequency {nyquist:.6g} Hz of the recorded series (timestep x outputs.decimation)"
    if p.metrics.tremor_band_hz[1] >= 0.9 * nyquist:
        problems.add("metrics.tremor_band_hz", f"upper edge {p.metrics.tremor_band_hz[1]:g} Hz must lie below 0.9 x {what}")
    if p.voluntary is not None and p.voluntary.preservation_cutoff_hz >= nyquist:
        problems.add("voluntary.preservation_cutoff_hz", f"{p.voluntary.preservation_cutoff_hz:g} Hz must lie below {what}")
    physics = 0.5 / p.simulation.timestep
    if p.tremor is not None:
        for key in ("modulation_bandwidth_hz", "frequency_hz"):
            value = getattr(p.tremor, key, None)
            if isinstance(value, (int, float)) and value >= physics:
                problems.add(f"tremor.{p.tremor.TAG}.{key}", f"{value:g} Hz must lie below the physics step's "
                                                             f"Nyquist frequency {physics:.6g} Hz")
        top = getattr(p.tremor, "frequency_hz", 0.0) + getattr(p.tremor, "bandwidth_hz", 0.0) / 2.0
        if hasattr(p.tremor, "bandwidth_hz") and top >= physics:
            problems.add(f"tremor.{p.tremor.TAG}.bandwidth_hz", f"the band's top {top:g} Hz must lie below the "
                                                                f"physics step's Nyquist frequency {physics:.6g} Hz")


_SAFE_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,200}$")


def _folder_problems(folder: str) -> list[tuple[str, str]]:
    """A run-folder template may use ``{name}`` only (no format spec, conversion or other field)."""
    import string

    out = []
    try:
        fields = [(f, spec, conv) for _, f, spec, conv in string.Formatter().parse(folder) if f is not None]
    except ValueError as exc:
        return [("", f"{folder[:80]!r} is not a valid template: {exc}")]
    for f, spec, conv in fields:
        if f != "name" or spec or conv:
            out.append(("", f"{folder[:80]!r}: the only placeholder allowed is {{name}}, got {{{f}}}"))
    return out


def _signal_file_problems(sig: Any) -> list[tuple[str, str]]:
    out = []
    for sub, msg in sig.validate():
        out.append((f"{sig.TAG}.{sub}" if sub else sig.TAG, msg))
    for f in dataclasses.fields(sig):
        child = getattr(sig, f.name)
        if isinstance(child, tuple) and child and isinstance(child[0], (int, float)):
            continue  # a list of numbers (e.g. a long inline trajectory) holds no signal
        children = child if isinstance(child, tuple) else (child,)
        for i, c in enumerate(children):
            if hasattr(c, "TAG") and hasattr(c, "evaluate"):
                name = f"{sig.TAG}.{f.name}" + (f"[{i}]" if isinstance(child, tuple) else "")
                out += [(f"{name}.{s}", m) for s, m in _signal_file_problems(c)]
    return out


def protocol_to_plain(p: Protocol) -> dict[str, Any]:
    """Every field, defaults included, as plain data (``protocol.resolved.yaml``)."""
    out = {}
    for f in dataclasses.fields(p):
        if f.name == "source":
            continue
        out[f.name] = to_plain(getattr(p, f.name))
    return out


def dump_protocol(p: Protocol) -> str:
    return yaml.safe_dump(protocol_to_plain(p), sort_keys=False, default_flow_style=None, width=100)
