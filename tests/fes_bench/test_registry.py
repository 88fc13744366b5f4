"""``fes_bench.registry.Registry``: one plug-in registry type, a read-only mapping.

Reference: issue 14 ("one registry type, a read-only Mapping that fails on duplicates and lists
the names on a miss"); the three registries built on it.
"""

from __future__ import annotations

from collections.abc import Mapping

import pytest

import fes_bench.drives.tremor  # noqa: F401  (registers the built-in tremor models)
from fes_bench.controllers import CONTROLLERS
from fes_bench.protocol.signals import SIGNALS
from fes_bench.protocol.tremor import TREMOR_MODELS
from fes_bench.registry import Registry


def test_registry_is_a_sorted_read_only_mapping() -> None:
    reg: Registry[int] = Registry("widget")
    reg.add("b", 2)
    reg.register("a")(1)
    assert isinstance(reg, Mapping)
    assert list(reg) == ["a", "b"] and dict(reg) == {"a": 1, "b": 2} and len(reg) == 2
    assert reg.names() == ("a", "b") and "a" in reg and "c" not in reg
    assert reg.get("c") is None  # the Mapping protocol; a protocol lookup uses reg[name]
    with pytest.raises(TypeError):
        reg["c"] = 3  # type: ignore[index]


def test_duplicates_and_bad_names_fail() -> None:
    reg: Registry[int] = Registry("widget")
    reg.add("a", 1)
    with pytest.raises(ValueError, match="widget 'a' is already registered"):
        reg.add("a", 2)
    with pytest.raises(ValueError, match="non-empty strings"):
        reg.add("", 3)
    assert reg["a"] == 1


def test_a_miss_lists_the_valid_names() -> None:
    reg: Registry[int] = Registry("widget")
    reg.add("beta", 1)
    reg.add("alpha", 2)
    with pytest.raises(KeyError, match="unknown widget 'gamma'; valid: alpha, beta"):
        reg["gamma"]


def test_the_plugin_registries_are_registries() -> None:
    for reg, some in ((CONTROLLERS, "pid"), (SIGNALS, "sine"), (TREMOR_MODELS, "oscillatory_drive")):
        assert isinstance(reg, Registry) and some in reg
