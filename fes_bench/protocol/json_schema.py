"""JSON Schema (draft 2020-12) of protocol and study files, from the same type hints the loader reads.

An editor's YAML support (the YAML language server, VS Code's YAML extension, PyCharm) validates
and completes a file against it as the user types. The schema is derived from the frozen config
dataclasses, so it cannot drift from what ``fes-bench validate`` accepts: every key, type,
``Literal`` choice and default, unknown keys refused (``additionalProperties: false``), tagged
nodes (``{sine: {...}}``) as one-key objects. The controller block's ``params`` follow the
controller ``name`` (one ``if``/``then`` per registered controller). Value checks that need
code (ranges in ``validate``, cross-references between blocks) stay the loader's.

``fes-bench schema protocol`` and ``fes-bench schema study`` print them.
"""

from __future__ import annotations

import collections.abc as cabc
import dataclasses
import types
import typing
from typing import Any, Literal, Mapping, Sequence, Union, get_args, get_origin

from fes_bench.protocol.schema import Tagged, field_type
from fes_bench.protocol.spec import ControllerConfig, Protocol
from fes_bench.protocol.tremor import TREMOR_NODE

DRAFT = "https://json-schema.org/draft/2020-12/schema"


class _Builder:
    """Turns type hints into schema nodes, dataclasses and tagged unions into ``$defs``."""

    def __init__(self) -> None:
        self.defs: dict[str, Any] = {}

    def ref(self, name: str, make: typing.Callable[[], Any]) -> dict[str, Any]:
        if name not in self.defs:
            self.defs[name] = {}  # placeholder: recursive types (signals) refer to themselves
            self.defs[name] = make()
        return {"$ref": f"#/$defs/{name}"}

    def node(self, tp: Any) -> dict[str, Any]:
        if get_origin(tp) is typing.Annotated:
            tp = field_type(tp)
        origin = get_origin(tp)
        if tp is Any:
            return {}
        if isinstance(tp, Tagged):
            return self.tagged(tp)
        if tp is type(None):
            return {"type": "null"}
        if tp is bool:
            return {"type": "boolean"}
        if tp is int:
            return {"type": "integer"}
        if tp is float:
            return {"type": "number"}
        if tp is str:
            return {"type": "string"}
        if origin is Literal:
            return {"enum": list(get_args(tp))}
        if origin in (Union, types.UnionType):
            return {"anyOf": [self.node(a) for a in get_args(tp)]}
        if origin in (tuple, Sequence, list, cabc.Sequence):
            args = get_args(tp)
            if origin is tuple and args and args[-1] is not Ellipsis:
                return {"type": "array", "prefixItems": [self.node(a) for a in args], "minItems": len(args),
                        "maxItems": len(args)}
            return {"type": "array", "items": self.node(args[0]) if args else {}}
        if origin in (dict, Mapping, cabc.Mapping):
            args = get_args(tp)
            return {"type": "object", "additionalProperties": self.node(args[1]) if args else {}}
        if dataclasses.is_dataclass(tp):
            return self.ref(tp.__qualname__, lambda: self.dataclass(tp))
        raise TypeError(f"no JSON Schema for type {tp!r}")

    def dataclass(self, cls: type, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        hints = typing.get_type_hints(cls, include_extras=True)
        props: dict[str, Any] = {}
        required = []
        for f in dataclasses.fields(cls):
            if not f.init or f.name == "source":
                continue
            node = dict(overrides[f.name]) if overrides and f.name in overrides else self.node(hints[f.name])
            if f.default is not dataclasses.MISSING and _plain_default(f.default):
                node["default"] = _plain(f.default)
            elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:  # type: ignore[misc]
                required.append(f.name)
            props[f.name] = node
        out: dict[str, Any] = {"type": "object", "properties": props, "additionalProperties": False}
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        if doc:
            out["description"] = " ".join(doc.split())
        if required:
            out["required"] = required
        return out

    def tagged(self, tp: Tagged) -> dict[str, Any]:
        def make() -> dict[str, Any]:
            alternatives = []
            for name in tp.names():
                cls = tp.lookup(name)
                alternatives.append({"type": "object", "properties": {name: self.node(cls)}, "required": [name],
                                     "additionalProperties": False})
            return {"description": f"a {tp.kind}: one key naming it", "oneOf": alternatives}

        return self.ref(tp.kind.replace(" ", "_"), make)


def _plain_default(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str, tuple)) and not dataclasses.is_dataclass(value)


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def protocol_schema(controllers: Mapping[str, type]) -> dict[str, Any]:
    """The protocol file's schema; ``controllers`` maps each controller name to its class (its
    ``Params`` dataclass types the block's ``params``)."""
    b = _Builder()
    top = b.dataclass(Protocol, overrides={"tremor": b.node(TREMOR_NODE), "variants": {}})
    top["properties"]["tremor"] = {"anyOf": [b.node(TREMOR_NODE), {"type": "null"}]}
    block = b.dataclass(ControllerConfig)
    branches = []
    for name, cls in controllers.items():
        params = getattr(cls, "Params", None)
        if params is None:
            continue
        condition: dict[str, Any] = {"properties": {"name": {"const": name}}}
        if name == ControllerConfig.name:  # the default when no name is given
            condition = {"anyOf": [condition, {"not": {"required": ["name"]}}]}
        branches.append({"if": condition, "then": {"properties": {"params": b.node(params)}}})
    block["properties"]["name"] = {"enum": list(controllers), "default": ControllerConfig.name}
    block["allOf"] = branches
    b.defs["ControllerConfig"] = block
    # a variant replaces whole top-level blocks: the same blocks, none required
    variant = {"type": "object", "properties": {k: v for k, v in top["properties"].items() if k != "variants"},
               "additionalProperties": False}
    top["properties"]["variants"] = {"type": "object", "additionalProperties": variant,
                                     "description": "named partial protocols whose blocks replace the file's"}
    return {"$schema": DRAFT, "title": "fes-bench protocol", **top, "$defs": b.defs}


def dataclass_schema(cls: type, title: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The schema of a file read into dataclass ``cls`` (e.g. a study file)."""
    b = _Builder()
    top = b.dataclass(cls, overrides=overrides)
    return {"$schema": DRAFT, "title": title, **top, "$defs": b.defs}


__all__ = ["DRAFT", "dataclass_schema", "protocol_schema"]
