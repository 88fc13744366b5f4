"""Loading a protocol for a run: the protocol layer's parser plus the plug-in checks.

``fes_bench.protocol`` parses and checks everything that does not depend on a plug-in; the
controller block is checked here, against ``fes_bench.controllers.CONTROLLERS`` (above the
protocol layer), through the ``PluginCheck`` hook the parser calls on the protocol and on
every variant. Importing this module registers the built-in controllers and tremor models,
so ``load_protocol`` here (also ``fes_bench.load_protocol``) is the one to call.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import MappingProxyType
from typing import Any

import fes_bench.drives.tremor  # noqa: F401  (registers the built-in tremor models)
from fes_bench.controllers import CONTROLLERS, Controller
from fes_bench.errors import ConfigError
from fes_bench.protocol import spec
from fes_bench.protocol.schema import Problems, convert_dataclass, to_plain
from fes_bench.protocol.spec import Protocol


def controller_params(protocol: Protocol, cls: type[Controller]) -> Any:
    """The controller block's ``params`` as the controller takes them: its ``Params`` dataclass
    (strictly converted: unknown keys, wrong types and ranges raise ``ConfigError`` with the key
    path) or, for a controller without one, a plain dict."""
    params = dict(protocol.controller.params)
    if cls.Params is None:
        return params
    problems = Problems()
    converted = convert_dataclass(params, cls.Params, "controller.params", problems)
    if problems:
        raise ConfigError(protocol.source, problems.items)
    return converted


def check_plugins(p: Protocol, problems: Problems) -> Protocol:
    """``PluginCheck`` of the controller block; returns ``p`` with its params' defaults explicit."""
    c = p.controller
    if c.name not in CONTROLLERS:
        problems.add("controller.name", f"unknown controller {c.name!r}; valid: {', '.join(CONTROLLERS.names())}")
        return p
    cls = CONTROLLERS[c.name]
    if c.observes is not None and c.observes != cls.observes and cls.observes == "full_state":
        problems.add("controller.observes", f"{c.name} is model-based and needs full_state")
    filled = None
    if cls.Params is not None:
        own = Problems()  # convert_dataclass gives up on any problem already in its list
        params = convert_dataclass(dict(c.params), cls.Params, "controller.params", own)
        problems.items.extend(own.items)
        if not own:
            filled = MappingProxyType(to_plain(params))
    if c.rate_hz > 0 and (cls.Params is None or filled is not None):
        for msg in cls.validate_params(dict(c.params), 1.0 / c.rate_hz, p.controlled_joints):
            problems.add("controller.params", msg)
    if "joint" in cls.command_kinds and "muscle" not in cls.command_kinds and p.model.actuation == "muscles":
        for j in p.controlled_joints:
            if j not in c.mapping:
                problems.add(f"controller.mapping.{j}", "required: how the joint command maps to muscles "
                                                      "(agonists, antagonists)")
    if c.mapping and "joint" not in cls.command_kinds and p.model.actuation == "muscles":
        problems.add("controller.mapping", f"controller {c.name} emits one excitation per muscle and takes no "
                                           "mapping; remove controller.mapping")
    if cls.needs_reference and not p.controlled_joints:
        problems.add("reference", f"controller {c.name} needs a reference for at least one joint")
    if filled is None:
        return p
    return dataclasses.replace(p, controller=dataclasses.replace(c, params=filled))


def protocol_from_tree(tree: Any, source: str = "<memory>", base: Path | None = None) -> Protocol:
    """``fes_bench.protocol.spec.protocol_from_tree`` with the plug-in checks."""
    return spec.protocol_from_tree(tree, source=source, base=base, plugins=check_plugins)


def load_protocol(path: str | Path, sets: list[str] | None = None, variant: str | None = None) -> Protocol:
    """Read, override (``--set``), select a variant, convert and check a protocol file.

    Raises ``ConfigError`` naming the file, the key path and what is allowed.
    """
    return spec.load_protocol(path, sets, variant, plugins=check_plugins)
