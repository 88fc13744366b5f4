"""Strict loading of YAML into frozen, typed dataclasses.

Every protocol and study file is parsed with ``yaml.safe_load`` and then converted here into
frozen dataclasses by their type hints: unknown keys, wrong types and out-of-range values are
reported with the file, the key path (``controller.params.k_c``) and what is allowed. Nothing
is ``eval``-ed. The reverse direction, ``to_plain``, writes every field (defaults included),
which is how ``protocol.resolved.yaml`` makes a run reproducible from its outputs alone.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``, ``Optional``,
``tuple[X, ...]``, ``Mapping[str, X]``, nested dataclasses, unions of those, and *tagged*
types (a mapping with exactly one key naming a registered variant, e.g. ``{sine: {...}}``),
declared with ``Tagged(registry)``.
"""

from __future__ import annotations

import collections.abc as cabc
import dataclasses
import functools
import math
import types
import typing
from dataclasses import dataclass
from typing import Any, Callable, Literal, Mapping, Sequence, Union, get_args, get_origin


def empty_mapping() -> Mapping[str, Any]:
    """A read-only empty mapping: the default of mapping-valued config fields."""
    return types.MappingProxyType({})


class Problems:
    """Collects (key path, message) pairs while a tree is converted."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def add(self, path: str, message: str) -> None:
        self.items.append((path, message))

    def __bool__(self) -> bool:
        return bool(self.items)


def join(path: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


@dataclass(frozen=True)
class Tagged:
    """Marker for a tagged union: ``{name: {fields}}`` where ``name`` picks a dataclass.

    ``lookup(name)`` returns the dataclass for ``name`` or raises ``KeyError`` with the valid
    names; ``names()`` lists them.
    """

    kind: str
    lookup: Callable[[str], type]
    names: Callable[[], Sequence[str]]


def tag_of(obj: Any) -> str:
    """The tag a tagged dataclass instance is written under (its ``TAG`` class attribute)."""
    return type(obj).TAG  # type: ignore[attr-defined]


_NUMBER_TYPES = (int, float)


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (tuple, Sequence, list, cabc.Sequence) or tp in (tuple, list):
        return "a list"
    if origin in (dict, Mapping, cabc.Mapping) or tp is dict:
        return "a mapping"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    if isinstance(tp, Tagged):
        return f"a {tp.kind} ({', '.join(tp.names())})"
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp) if a is not type(None))
    return str(tp)


def convert(value: Any, tp: Any, path: str, problems: Problems) -> Any:
    """Convert ``value`` (plain YAML data) to type ``tp``; record problems instead of raising."""
    if get_origin(tp) is typing.Annotated:
        tp = field_type(tp)
    origin = get_origin(tp)
    if tp is Any:
        return value
    if isinstance(tp, Tagged):
        return _convert_tagged(value, tp, path, problems)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        candidates = [a for a in args if a is not type(None)]
        # Try each alternative silently; report against the first if all fail.
        for a in candidates:
            trial = Problems()
            out = convert(value, a, path, trial)
            if not trial:
                return out
        if len(candidates) == 1:
            return convert(value, candidates[0], path, problems)
        # Prefer the error of a structurally matching alternative (mapping vs scalar).
        for a in candidates:
            if isinstance(value, Mapping) and (dataclasses.is_dataclass(a) or isinstance(a, Tagged) or get_origin(a) in (dict, Mapping, cabc.Mapping)):
                return convert(value, a, path, problems)
            if isinstance(value, list) and get_origin(a) in (tuple, list, Sequence, cabc.Sequence):
                return convert(value, a, path, problems)
        problems.add(path, f"expected {_type_name(tp)}, got {value!r}")
        return None
    if tp is bool:
        if isinstance(value, bool):
            return value
        problems.add(path, f"expected true or false, got {value!r}")
        return None
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        problems.add(path, f"expected an integer, got {value!r}")
        return None
    if tp is float:
        if isinstance(value, _NUMBER_TYPES) and not isinstance(value, bool):
            f = float(value)
            if not math.isfinite(f):
                problems.add(path, f"expected a finite number, got {value!r}")
                return None
            return f
        problems.add(path, f"expected a number, got {value!r}")
        return None
    if tp is str:
        if isinstance(value, str):
            return value
        problems.add(path, f"expected a string, got {value!r}")
        return None
    if origin is Literal:
        if value in get_args(tp) and not isinstance(value, bool):
            return value
        problems.add(path, f"expected one of {', '.join(repr(a) for a in get_args(tp))}, got {value!r}")
        return None
    if origin in (tuple, Sequence, list, cabc.Sequence):
        if not isinstance(value, (list, tuple)):
            problems.add(path, f"expected a list, got {value!r}")
            return None
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                problems.add(path, f"expected a list of {len(args)} items, got {len(value)}")
                return None
            return tuple(convert(v, a, join(path, i), problems) for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else Any
        if item is float and all(type(v) is float or type(v) is int for v in value):
            # fast path for long numeric lists (an inline trajectory): one pass, no per-item paths
            numbers = tuple(map(float, value))
            if all(map(math.isfinite, numbers)):
                return numbers
        return tuple(convert(v, item, join(path, i), problems) for i, v in enumerate(value))
    if origin in (dict, Mapping, cabc.Mapping):
        if not isinstance(value, Mapping):
            problems.add(path, f"expected a mapping, got {value!r}")
            return None
        kt, vt = get_args(tp) or (str, Any)
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                problems.add(join(path, str(k)), "keys must be strings")
                continue
            out[k] = convert(v, vt, join(path, k), problems)
        return types.MappingProxyType(out)
    if dataclasses.is_dataclass(tp):
        return convert_dataclass(value, tp, path, problems)
    raise TypeError(f"unsupported schema type {tp!r} at {path}")


def _convert_tagged(value: Any, tp: Tagged, path: str, problems: Problems) -> Any:
    if not isinstance(value, Mapping) or len(value) != 1:
        problems.add(path, f"expected a {tp.kind}: a mapping with exactly one key, one of {', '.join(tp.names())}")
        return None
    (name, body), = value.items()
    try:
        cls = tp.lookup(name)
    except KeyError:
        problems.add(join(path, name), f"unknown {tp.kind} {name!r}; valid: {', '.join(tp.names())}")
        return None
    if body is None:
        body = {}
    return convert_dataclass(body, cls, join(path, name), problems)


@functools.lru_cache(maxsize=None)
def _dataclass_fields(cls: type) -> tuple[dict[str, Any], dict[str, dataclasses.Field]]:
    """Resolved type hints and init fields of a config dataclass (cached: a study builds
    hundreds of protocols, and resolving the hints is most of a conversion's cost)."""
    hints = typing.get_type_hints(cls, include_extras=True)
    return hints, {f.name: f for f in dataclasses.fields(cls) if f.init}


def convert_dataclass(value: Any, cls: type, path: str, problems: Problems) -> Any:
    """Build dataclass ``cls`` from a mapping: unknown keys and missing required keys reported."""
    if not isinstance(value, Mapping):
        problems.add(path, f"expected a mapping, got {value!r}")
        return None
    hints, fields = _dataclass_fields(cls)
    unknown = [k for k in value if k not in fields]
    for k in unknown:
        problems.add(join(path, k), f"unknown key; allowed: {', '.join(fields)}" if fields else
                     "unknown key; this block takes no keys")
    kwargs = {}
    for name, f in fields.items():
        if name in value:
            kwargs[name] = convert(value[name], field_type(hints[name]), join(path, name), problems)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:  # type: ignore[misc]
            problems.add(join(path, name), f"required key missing ({_type_name(field_type(hints[name]))})")
    if problems:
        return None
    try:
        obj = cls(**kwargs)
    except (ValueError, TypeError) as exc:
        problems.add(path, str(exc))
        return None
    check = getattr(obj, "validate", None)
    if callable(check):
        for sub, msg in check() or ():
            problems.add(join(path, sub) if sub else path, msg)
    return obj


def field_type(hint: Any) -> Any:
    if get_origin(hint) is typing.Annotated:
        meta = [m for m in get_args(hint)[1:] if isinstance(m, Tagged)]
        if meta:
            return meta[0]
        return get_args(hint)[0]
    return hint


def to_plain(obj: Any) -> Any:
    """Plain YAML-ready data of a converted tree, every field included (tagged -> ``{tag: ...}``)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        body = {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
        tag = getattr(type(obj), "TAG", None)
        return {tag: body} if tag else body
    if isinstance(obj, Mapping):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (tuple, list)):
        return [to_plain(v) for v in obj]
    return obj
