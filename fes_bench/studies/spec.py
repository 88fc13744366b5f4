"""Parameter-perturbation robustness studies: one protocol over many perturbed patients.

A study file names a ``base`` protocol, the parameters to ``perturb`` (by protocol path:
muscle properties, body masses, the muscle model, sensor noise, tremor parameters), how to
``sample`` them and the ``controllers`` that face the same sampled patients. ``load_study``
checks it as strictly as a protocol (unknown keys, muscles, properties and impossible values
are reported with the file, the key path and what is allowed). Every run is the base
protocol tree with the sampled values written into it (model spec overrides, before the
model is compiled) and its own seed; ``run_study`` runs them on an executor
(``fes_bench.studies.execute``), appends one row per finished run to ``DIR/runs.parquet``
(``fes_bench.studies.store``) and writes ``DIR/summary.md`` (``fes_bench.studies.summary``).
See ``docs/studies.md``.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Literal, Mapping

import numpy as np

from fes_bench.errors import ConfigError
from fes_bench.protocol.schema import empty_mapping, Problems, convert_dataclass
from fes_bench.studies.execute import RunTask
from fes_bench.studies.sampling import Dimension, grid_size, protocol_seeds, sobol_base_points, sobol_run_counts, unit_design



# ----------------------------------------------------------------------------- the file
@dataclass(frozen=True)
class PerturbSpec:
    """How one parameter varies: exactly one of ``relative``, ``range`` or ``values``.

    Attributes:
        relative: [low, high] relative change of the default (``[-0.3, 0.3]``: -30 % .. +30 %).
        range: [low, high] absolute values (SI units, or the units of the protocol key).
        values: a list of values (numbers or names, e.g. ``[thelen, millard]``).
        per_muscle: for ``muscles.*`` paths: ``independent`` (one parameter per muscle, the
            default) or ``together`` (one value for every muscle).
        levels: grid points of a range (``sampling.method: grid``; default ``sampling.levels``).
    """

    relative: tuple[float, float] | None = None
    range: tuple[float, float] | None = None
    values: tuple[float | str, ...] | None = None
    per_muscle: Literal["independent", "together"] | None = None
    levels: int | None = None

    def validate(self) -> list[tuple[str, str]]:
        given = [k for k in ("relative", "range", "values") if getattr(self, k) is not None]
        if len(given) != 1:
            return [("", "give exactly one of relative: [low, high], range: [low, high] or values: [...]"
                     + (f" (got {', '.join(given)})" if given else ""))]
        out = []
        for k in ("relative", "range"):
            bounds = getattr(self, k)
            if bounds is not None and not bounds[0] < bounds[1]:
                out.append((k, f"needs low < high, got {list(bounds)}"))
        if self.relative is not None and self.relative[0] <= -1.0:
            out.append(("relative", f"the low end must be > -1 (a -100 % change leaves nothing), got {self.relative[0]}"))
        if self.values is not None:
            if not self.values:
                out.append(("values", "needs at least one value"))
            elif len({isinstance(v, str) for v in self.values}) > 1:
                out.append(("values", "mixes numbers and names"))
            elif len(set(self.values)) != len(self.values):
                out.append(("values", "lists a value twice"))
        if self.levels is not None:
            if self.values is not None:
                out.append(("levels", "only for relative or range perturbations (a list gives its own values)"))
            elif self.levels < 2:
                out.append(("levels", "must be >= 2"))
        return out


#: Most sampled patients in one study (its design and task list are built in memory at validate).
MAX_RUNS = 100_000


@dataclass(frozen=True)
class SamplingSpec:
    """How the perturbed parameters are sampled (``fes_bench.studies.sampling``).

    Attributes:
        method: ``grid``, ``monte_carlo``, ``latin_hypercube`` or ``sobol``.
        runs: number of sampled patients (``grid``: the factorial size, may be omitted;
            ``sobol``: N (d + 2) with N a power of two, d the number of parameters).
        seed: study seed; every sampled value and every run's ``simulation.seed`` derive from it.
        levels: grid points per range for ``grid`` (a perturbation's ``levels`` wins).
    """

    method: Literal["grid", "monte_carlo", "latin_hypercube", "sobol"]
    runs: int | None = None
    seed: int = 0
    levels: int = 3

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.runs is not None and self.runs < 1:
            out.append(("runs", "must be >= 1"))
        elif self.runs is not None and self.runs > MAX_RUNS:
            out.append(("runs", f"{self.runs:,} is more than {MAX_RUNS:,} sampled patients; split the study"))
        if self.runs is None and self.method != "grid":
            out.append(("runs", f"required for method {self.method}"))
        if self.seed < 0:
            out.append(("seed", "must be >= 0"))
        if self.levels < 2:
            out.append(("levels", "must be >= 2"))
        return out


@dataclass(frozen=True)
class SummarySpec:
    """What the summary ranks and reports.

    Attributes:
        rank_by: the metric the worst runs are ranked by (a flattened ``metrics.json`` name,
            e.g. ``r_elbow_flex.settled.rms_error_deg``); default: the first summarised metric.
        worse: whether ``higher`` or ``lower`` values of ``rank_by`` are worse.
        worst: how many worst runs per controller the summary lists (and writes protocols of).
        metrics: the metrics summarised, as names or ``fnmatch`` patterns (default: tracking
            error, settling time, smoothness and tremor metrics, those present).
        scatter: the metrics plotted against every parameter (default: ``rank_by``).
    """

    rank_by: str | None = None
    worse: Literal["higher", "lower"] = "higher"
    worst: int = 5
    metrics: tuple[str, ...] = ()
    scatter: tuple[str, ...] = ()

    def validate(self) -> list[tuple[str, str]]:
        return [("worst", "must be >= 0")] if self.worst < 0 else []


@dataclass(frozen=True)
class StudyFile:
    """A study file as written (see ``docs/studies.md``).

    Attributes:
        base: the protocol file, relative to the study file.
        perturb: parameters by protocol path and how each varies.
        sampling: the sampling method, number of runs and seed.
        name: study name (default: the file's stem).
        description: free text.
        overrides: a partial protocol tree merged key by key onto the base before anything
            else (e.g. ``{simulation: {duration: 5.0}}``).
        controllers: controller names, or ``{name, params, label, ...}`` blocks merged into
            the base protocol's ``controller`` (default: the base's controller alone).
        summary: what the summary ranks and reports.
    """

    base: str
    perturb: Mapping[str, PerturbSpec]
    sampling: SamplingSpec
    name: str | None = None
    description: str = ""
    overrides: Mapping[str, Any] = field(default_factory=empty_mapping)
    controllers: tuple[str | Mapping[str, Any], ...] = ()
    summary: SummarySpec = SummarySpec()

    def validate(self) -> list[tuple[str, str]]:
        return [] if self.perturb else [("perturb", "needs at least one parameter")]


# ----------------------------------------------------------------------------- loaded study
@dataclass(frozen=True)
class StudyController:
    """One controller of a study: its label (unique), registered name and full protocol tree."""

    label: str
    name: str
    tree: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class Study:
    """A checked study: its parameters, controllers and the sampled design.

    ``unit`` is the design in the unit cube (runs x dimensions), ``seeds`` the protocol seed of
    each sample. ``tasks()`` lists one run per (sample, controller).
    """

    name: str
    description: str
    source: str
    base_path: Path
    dimensions: tuple[Dimension, ...]
    controllers: tuple[StudyController, ...]
    sampling: SamplingSpec
    summary: SummarySpec
    unit: np.ndarray
    seeds: tuple[int, ...]

    @property
    def runs(self) -> int:
        """Sampled patients (each faces every controller)."""
        return int(self.unit.shape[0])

    @property
    def sobol_base_points(self) -> int | None:
        return sobol_base_points(self.runs, len(self.dimensions)) if self.sampling.method == "sobol" else None

    def sample_values(self, i: int) -> dict[str, Any]:
        """The sampled value of every dimension for sample ``i`` (relative changes as fractions)."""
        return {d.name: _plain_number(d.coordinate(float(self.unit[i, j]))) for j, d in enumerate(self.dimensions)}

    def tasks(self, samples: Iterable[int] | None = None) -> list[RunTask]:
        """Every run (sample x controller), or only those of ``samples`` (sample indices)."""
        out = []
        base_dir = str(self.base_path.parent)
        for i in (range(self.runs) if samples is None else sorted(set(samples))):
            values = self.sample_values(i)
            for c in self.controllers:
                tree = perturbed_tree(c.tree, self.dimensions, values)
                tree.setdefault("simulation", {})["seed"] = self.seeds[i]
                out.append(RunTask(run_id=run_id(i, c.label), sample=i, controller=c.label, controller_name=c.name,
                                   seed=self.seeds[i], study_seed=self.sampling.seed, params=values, tree=tree,
                                   base_dir=base_dir, source=str(self.base_path)))
        return out

    def fingerprint(self, tasks: list[RunTask] | None = None) -> str:
        """A hash of every run's protocol tree: resuming needs the same study."""
        tasks = self.tasks() if tasks is None else tasks
        blob = json.dumps([(t.run_id, t.tree) for t in tasks], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()

    def describe(self) -> dict[str, Any]:
        """Plain description written to ``DIR/study.json``."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "base": str(self.base_path),
            "sampling": dataclasses.asdict(self.sampling),
            "runs": self.runs,
            "sobol_base_points": self.sobol_base_points,
            "controllers": [{"label": c.label, "name": c.name} for c in self.controllers],
            "dimensions": [{"name": d.name, "key": d.key, "kind": d.kind, "low": d.low, "high": d.high,
                            "values": list(d.values), "targets": [".".join(t) for t in d.targets],
                            "defaults": list(d.defaults)} for d in self.dimensions],
            "summary": {"rank_by": self.summary.rank_by, "worse": self.summary.worse, "worst": self.summary.worst,
                        "metrics": list(self.summary.metrics), "scatter": list(self.summary.scatter)},
        }


def run_id(sample: int, label: str) -> str:
    """The run id of sample ``sample`` under controller ``label`` (stable across resumes)."""
    return f"{sample:04d}-{label}"


def run_sample(rid: str) -> int:
    """The sample index of run id ``rid`` (inverse of :func:`run_id`)."""
    return int(rid.split("-", 1)[0])


def _plain_number(v: Any) -> Any:
    return float(v) if isinstance(v, (float, np.floating)) else v


def perturbed_tree(tree: Mapping[str, Any], dims: tuple[Dimension, ...], values: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of a protocol tree with every dimension's sampled value written in."""
    out = copy.deepcopy(dict(tree))
    for d in dims:
        for path, v in d.assignments(values[d.name]):
            set_path(out, path, _plain_number(v))
    return out


def set_path(tree: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    """``tree[p0][p1]...[pn] = value``, creating (or replacing ``None`` by) mappings on the way."""
    node = tree
    for p in path[:-1]:
        if not isinstance(node.get(p), dict):
            node[p] = {}
        node = node[p]
    node[path[-1]] = value


def deep_merge(base: Any, over: Any) -> Any:
    """``over`` merged onto ``base`` mapping by mapping (other values replaced), copied."""
    if isinstance(base, Mapping) and isinstance(over, Mapping):
        out = {k: copy.deepcopy(v) for k, v in base.items()}
        for k, v in over.items():
            out[k] = deep_merge(out[k], v) if k in out else _thaw(v)
        return out
    return _thaw(over)


def _thaw(v: Any) -> Any:
    """Plain dicts/lists of a converted (read-only) tree."""
    if isinstance(v, Mapping):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_thaw(x) for x in v]
    return v


# ----------------------------------------------------------------------------- loading
#: Protocol keys a study may not perturb, and why.
_FORBIDDEN = {
    "name": "the protocol name is not a patient parameter",
    "description": "the description is not a patient parameter",
    "outputs": "outputs say what is written, not who the patient is",
    "simulation.seed": "every run gets its own seed from sampling.seed",
    "controller": "controllers face the same patients; list variants under controllers: instead",
}

_CONTROLLER_ENTRY_KEYS = ("label", "name", "rate_hz", "joints", "observes", "params", "mapping")


def load_study(path: str | Path, sets: list[str] | None = None) -> Study:
    """Read, override (``--set`` applies to the study file), check and sample a study file.

    Raises ``ConfigError`` naming the file and key path of every problem.
    """
    from fes_bench.protocol.spec import apply_sets, read_yaml

    path = Path(path)
    source = str(path)
    tree = apply_sets(read_yaml(path), list(sets or []), source)
    problems = Problems()
    if not isinstance(tree, Mapping):
        raise ConfigError(source, [("", f"expected a mapping at the top level, got {type(tree).__name__}")])
    spec = convert_dataclass(dict(tree), StudyFile, "", problems)
    if problems:
        raise ConfigError(source, problems.items)
    base_path = (path.parent / spec.base).resolve() if not Path(spec.base).is_absolute() else Path(spec.base)
    if not base_path.is_file():
        raise ConfigError(source, [("base", f"protocol file not found: {base_path}")])
    merged = deep_merge(read_yaml(base_path), _thaw(spec.overrides))
    base_protocol = _check_protocol_tree(merged, base_path, source, "overrides", set(_leaf_paths(spec.overrides)))
    controllers = _controllers(spec, merged, base_path, source, problems)
    if problems:
        raise ConfigError(source, problems.items)
    from fes_bench.protocol.spec import protocol_to_plain

    plain = protocol_to_plain(base_protocol)
    dims: list[Dimension] = []
    for key, p in spec.perturb.items():
        dims += _dimensions(key, p, plain, spec.sampling, problems)
    names = [d.name for d in dims]
    for n in sorted({n for n in names if names.count(n) > 1}):
        problems.add("perturb", f"parameter {n} is perturbed twice")
    targets = [".".join(t) for d in dims for t in d.targets]
    for t in sorted({t for t in targets if targets.count(t) > 1}):
        problems.add("perturb", f"protocol key {t} is set by two perturbations")
    if problems:
        raise ConfigError(source, problems.items)
    _check_extremes(tuple(dims), controllers[0].tree, base_path, problems)
    s = spec.sampling
    if s.method == "grid" and grid_size(tuple(dims)) > MAX_RUNS:
        problems.add("sampling", f"the grid has {grid_size(tuple(dims)):,} points, more than {MAX_RUNS:,}; use fewer "
                                 "levels or another method")
        raise ConfigError(source, problems.items)
    if s.method == "grid" and s.runs is not None and s.runs != grid_size(tuple(dims)):
        problems.add("sampling.runs", f"a grid of these levels has {grid_size(tuple(dims))} runs, got {s.runs} "
                                      "(omit runs for a grid)")
    if s.method == "sobol" and s.runs is not None and sobol_base_points(s.runs, len(dims)) is None:
        problems.add("sampling.runs", f"sobol needs runs = N (d + 2) with N a power of two >= 2; with d = {len(dims)} "
                                      f"parameters: {', '.join(map(str, sobol_run_counts(len(dims))))}, ...")
    if spec.summary.rank_by is not None and not spec.summary.rank_by.strip():
        problems.add("summary.rank_by", "empty metric name")
    if problems:
        raise ConfigError(source, problems.items)
    unit = unit_design(s.method, tuple(dims), s.runs, s.seed)
    return Study(
        name=spec.name or path.stem,
        description=spec.description,
        source=source,
        base_path=base_path,
        dimensions=tuple(dims),
        controllers=tuple(controllers),
        sampling=s,
        summary=spec.summary,
        unit=unit,
        seeds=protocol_seeds(s.seed, unit.shape[0]),
    )


def _leaf_paths(tree: Any, prefix: str = "") -> list[str]:
    if isinstance(tree, Mapping) and tree:
        return [p for k, v in tree.items() for p in _leaf_paths(v, f"{prefix}.{k}" if prefix else str(k))]
    return [prefix]


def _check_protocol_tree(tree: Any, base_path: Path, source: str, where: str, owned: set[str]) -> Any:
    """``protocol_from_tree`` with problems re-reported under the study key that caused them.

    Problems at a key the study set (``owned``, paths below ``where``) are the study's;
    others are the base protocol's (reported as ``base: <file>: <key>``).
    """
    from fes_bench.run.load import protocol_from_tree

    try:
        return protocol_from_tree(tree, source=str(base_path), base=base_path.parent)
    except ConfigError as exc:
        items = []
        for p, msg in exc.problems:
            if any(p == o or p.startswith(o + ".") or o.startswith(p + ".") for o in owned):
                items.append((f"{where}.{p}" if where else p, msg))
            else:
                items.append(("base", f"{base_path}: {p or '<top>'}: {msg}"))
        raise ConfigError(source, items) from None


def _controllers(spec: StudyFile, merged: dict[str, Any], base_path: Path, source: str,
                 problems: Problems) -> list[StudyController]:
    base_ctrl = dict(merged.get("controller") or {})
    entries = spec.controllers or (base_ctrl.get("name", "open_loop"),)
    out: list[StudyController] = []
    for i, entry in enumerate(entries):
        where = f"controllers[{i}]"
        if isinstance(entry, str):
            entry = {"name": entry}
        entry = _thaw(entry)
        unknown = [k for k in entry if k not in _CONTROLLER_ENTRY_KEYS]
        for k in unknown:
            problems.add(f"{where}.{k}", f"unknown key; allowed: {', '.join(_CONTROLLER_ENTRY_KEYS)}")
        if "name" not in entry or not isinstance(entry["name"], str):
            problems.add(f"{where}.name", "required: a registered controller name")
            continue
        if unknown:
            continue
        label = entry.pop("label", entry["name"])
        if not isinstance(label, str) or not label or any(not (ch.isalnum() or ch in "_.") for ch in label):
            problems.add(f"{where}.label", f"expected a name of letters, digits, '_' or '.', got {label!r}")
            continue
        if any(c.label == label for c in out):
            problems.add(f"{where}.label", f"label {label!r} used twice; give each variant its own label")
            continue
        ctrl = dict(base_ctrl)
        if entry["name"] != base_ctrl.get("name"):
            ctrl.pop("params", None)  # the base's parameters belong to its own controller
        params = deep_merge(ctrl.get("params") or {}, entry.pop("params", None) or {})
        ctrl.update(entry)
        ctrl["params"] = params
        tree = dict(merged)
        tree["controller"] = ctrl
        try:
            _check_protocol_tree(tree, base_path, source, where, {"controller"})
        except ConfigError as exc:
            for p, msg in exc.problems:
                problems.add(p.replace(f"{where}.controller", where, 1), msg)
            continue
        out.append(StudyController(label=label, name=entry["name"], tree=MappingProxyType(tree)))
    return out


def _dimensions(key: str, p: PerturbSpec, plain: Mapping[str, Any], sampling: SamplingSpec,
                problems: Problems) -> list[Dimension]:
    """The dimension(s) of one ``perturb`` entry, or [] with problems recorded."""
    from arm_models.arm26 import default_spec

    from arm_models.arm26 import ARM26_MUSCLES
    from fes_bench.protocol.spec import MUSCLE_OVERRIDE_KEYS

    where = f"perturb.{key}"
    parts = tuple(key.split("."))
    if not all(parts):
        problems.add(where, "empty name in the key path")
        return []
    if parts[0] in ("muscles", "bodies"):
        full = ("model",) + parts
    else:
        full = parts
    kind = "relative" if p.relative is not None else "range" if p.range is not None else "values"
    low, high = (p.relative or p.range or (0.0, 0.0))
    values = tuple(p.values or ())
    levels = p.levels or sampling.levels
    is_muscle_star = full[:3] == ("model", "muscles", "*")
    if p.per_muscle is not None and not is_muscle_star:
        problems.add(f"{where}.per_muscle", "only for muscles.* paths")
        return []
    spec = default_spec()

    def number_default(path: tuple[str, ...], fallback: Any) -> Any:
        return _lookup(plain, path, fallback)

    def is_number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    def make(name: str, targets: list[tuple[str, ...]], defaults: list[Any]) -> Dimension | None:
        for t, dflt in zip(targets, defaults):
            if kind == "relative" and not (is_number(dflt) and dflt != 0):
                problems.add(f"{where}.relative", f"{'.'.join(t)} has no nonzero numeric default "
                                                  f"(it is {dflt!r}); use range: [low, high]")
                return None
            if kind == "range" and dflt is not None and not is_number(dflt):
                problems.add(f"{where}.range", f"{'.'.join(t)} is not a number (it is {dflt!r}); use values: [...]")
                return None
        return Dimension(name=name, key=key, kind=kind, targets=tuple(targets),
                         defaults=tuple(float(d) for d in defaults) if kind == "relative" else (),
                         low=float(low), high=float(high), values=values, levels=levels)

    if full[:2] == ("model", "muscles"):
        if len(full) != 4:
            problems.add(where, "expected muscles.<muscle or *>.<property>")
            return []
        _, _, mus, prop = full
        if mus != "*" and mus not in ARM26_MUSCLES:
            problems.add(where, f"unknown muscle {mus!r}; muscles: {', '.join(ARM26_MUSCLES)} or * for all")
            return []
        if prop not in MUSCLE_OVERRIDE_KEYS:
            problems.add(where, f"unknown muscle property {prop!r}; allowed: {', '.join(MUSCLE_OVERRIDE_KEYS)}")
            return []
        muscles = ARM26_MUSCLES if mus == "*" else (mus,)
        targets = [("model", "muscles", m, prop) for m in muscles]
        defaults = [number_default(t, spec.muscle_properties[m][prop]) for t, m in zip(targets, muscles)]
        if mus == "*" and (p.per_muscle or "independent") == "independent":
            dims = [make(key.replace("*", m, 1), [t], [dflt]) for m, t, dflt in zip(muscles, targets, defaults)]
            return [d for d in dims if d is not None]
        d = make(key, targets, defaults)
        return [d] if d else []
    if full[:2] == ("model", "bodies"):
        if len(full) != 4:
            problems.add(where, "expected bodies.<body>.<mass or inertia_scale>")
            return []
        _, _, body, prop = full
        if body not in spec.bodies:
            problems.add(where, f"unknown body {body!r}; bodies: {', '.join(spec.bodies)}")
            return []
        if prop not in ("mass", "inertia_scale"):
            problems.add(where, f"unknown body property {prop!r}; allowed: mass, inertia_scale")
            return []
        fallback = spec.bodies[body].mass if prop == "mass" else 1.0
        dflt = number_default(full, fallback)
        d = make(key, [full], [fallback if dflt is None else dflt])
        return [d] if d else []
    if full[0] == "tremor":
        tremor = plain.get("tremor")
        if not isinstance(tremor, Mapping) or len(tremor) != 1:
            problems.add(where, "the base protocol has no tremor block to perturb")
            return []
        (tag,) = tremor
        if len(full) == 2:
            full = ("tremor", tag, full[1])
        elif full[1] != tag:
            problems.add(where, f"the base protocol's tremor model is {tag!r}; write tremor.<parameter> "
                                f"or tremor.{tag}.<parameter>")
            return []
    dotted = ".".join(full)
    for bad, why in _FORBIDDEN.items():
        if dotted == bad or dotted.startswith(bad + "."):
            problems.add(where, f"cannot be perturbed: {why}")
            return []
    node: Any = plain
    for i, part in enumerate(full):
        if not isinstance(node, Mapping):
            problems.add(where, f"{'.'.join(full[:i])} is a single value, it has no key {part!r}")
            return []
        if part not in node:
            allowed = ", ".join(str(k) for k in node) or "(none)"
            problems.add(where, f"unknown key {part!r} under {'.'.join(full[:i]) or 'the protocol'}; allowed: {allowed}")
            return []
        node = node[part]
    if isinstance(node, (Mapping, list, tuple)):
        problems.add(where, f"{dotted} is not a single value; perturb one of its keys")
        return []
    d = make(key, [full], [node])
    return [d] if d else []


def _lookup(tree: Any, path: tuple[str, ...], default: Any) -> Any:
    node = tree
    for p in path:
        if not isinstance(node, Mapping) or p not in node or node[p] is None:
            return default
        node = node[p]
    return node


def _candidates(d: Dimension) -> list[Any]:
    return list(d.values) if d.kind == "values" else [d.low, d.high]


def _check_extremes(dims: tuple[Dimension, ...], tree: Mapping[str, Any], base_path: Path, problems: Problems) -> None:
    """The protocol must be valid at both ends of every range and at every listed value.

    Checked a few protocols at a time (round r sets every parameter to its r-th candidate:
    building a protocol builds its controller's design, tens of ms); a round that fails is
    checked again one parameter at a time, so each problem is reported under its own key.
    """
    failed: list[tuple[str, str]] = []
    for r in range(max(len(_candidates(d)) for d in dims)):
        values = {d.name: _candidates(d)[min(r, len(_candidates(d)) - 1)] for d in dims}
        failed = _protocol_problems(perturbed_tree(tree, dims, values), base_path)
        if failed:
            break
    if not failed:
        return
    before = len(problems.items)
    for d in dims:
        for v in _candidates(d):
            found = _protocol_problems(perturbed_tree(tree, (d,), {d.name: v}), base_path)
            shown = f"{v * 100:+g} %" if d.kind == "relative" else repr(v)
            for p, msg in found:
                problems.add(f"perturb.{d.key}", f"at {shown}: {p}: {msg}")
            if found:
                break
    if len(problems.items) == before:  # only a combination fails
        problems.add("perturb", "the protocol is invalid with the parameters at these ends together: "
                     + "; ".join(f"{p}: {m}" for p, m in failed))


def _protocol_problems(tree: Mapping[str, Any], base_path: Path) -> list[tuple[str, str]]:
    from fes_bench.run.load import protocol_from_tree

    try:
        protocol_from_tree(dict(tree), source=str(base_path), base=base_path.parent)
    except ConfigError as exc:
        return list(exc.problems)
    return []
