"""The layered house: imports go only downward, with no cycle and no private name across packages.

Reference: issue 14, bar 1, and the layer order in README.md's tour. The import graph is
``tools/import_graph.py``'s: every import anywhere in a module, function-level and
``TYPE_CHECKING`` ones included.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
graph = importlib.util.module_from_spec(_spec)
sys.modules["import_graph"] = graph
_spec.loader.exec_module(graph)

#: Bottom to top. A module may import its own layer and the layers below.
LAYERS = ("muscles", "arm_models", "fes_bench.errors", "fes_bench.registry", "fes_bench.protocol", "fes_bench.plant",
          "fes_bench.drives", "fes_bench.stimulation", "fes_bench.controllers", "fes_bench.analysis", "fes_bench.run", "fes_bench.sinks",
          "fes_bench.experiments", "fes_bench.studies", "fes_bench.cli", "fes_bench")


def layer(module: str) -> int:
    best = max((name for name in LAYERS if module == name or module.startswith(name + ".")), key=len)
    return LAYERS.index(best)


@pytest.fixture(scope="module")
def edges() -> list:
    return graph.edges(ROOT)


def test_the_graph_sees_every_module_and_function_level_imports(edges) -> None:
    mods = graph.modules(ROOT)
    assert "fes_bench.run.runner" in mods and "muscles.models" in mods
    # a function-level import (the CLI imports its commands lazily) is an edge too
    assert any(e.source == "fes_bench.cli" and e.target == "fes_bench.run.protocol_run" for e in edges)


def test_no_import_cycle(edges) -> None:
    assert graph.cycles(edges) == []


def test_no_private_name_crosses_a_package(edges) -> None:
    assert [(e.source, e.target, e.names) for e in graph.private_imports(edges)] == []


def test_imports_only_go_downward(edges) -> None:
    upward = [(e.source, e.target, e.line) for e in edges if layer(e.target) > layer(e.source)]
    assert upward == []


def test_every_module_is_in_a_layer() -> None:
    for mod in graph.modules(ROOT):
        assert layer(mod) >= 0, mod
