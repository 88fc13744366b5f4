"""The import graph of ``muscles``, ``arm_models`` and ``fes_bench``, function-level imports included.

Every ``import`` and ``from ... import`` anywhere in a module (top level, inside functions,
under ``if TYPE_CHECKING``) is an edge, resolved to a module of the three packages
(``from .x import y`` is an edge to ``pkg.x.y`` if that is a module, else to ``pkg.x``).

    python tools/import_graph.py            # cycles (strongly connected components) and private imports
    python tools/import_graph.py --edges    # every edge

Used by ``tests/test_architecture.py``.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("muscles", "arm_models", "fes_bench")


@dataclass(frozen=True)
class Edge:
    source: str  # importing module
    target: str  # imported module
    names: tuple[str, ...]  # names taken (``from m import a, b``); empty for ``import m``
    line: int


def modules(root: Path = REPO) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _resolve(mod: str, is_pkg: bool, level: int, name: str | None) -> str:
    if level == 0:
        return name or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def edges(root: Path = REPO) -> list[Edge]:
    mods = modules(root)
    out: list[Edge] = []
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    target = alias.name
                    while target and target not in mods:
                        target = target.rpartition(".")[0]
                    if target:
                        out.append(Edge(mod, target, (), node.lineno))
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(mod, is_pkg, node.level, node.module)
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    if full in mods:
                        out.append(Edge(mod, full, (), node.lineno))
                    else:
                        target = base
                        while target and target not in mods:
                            target = target.rpartition(".")[0]
                        if target:
                            out.append(Edge(mod, target, (alias.name,), node.lineno))
    return [e for e in out if e.source != e.target]


def cycles(edge_list: list[Edge]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for e in edge_list:
        graph.setdefault(e.source, set()).add(e.target)
        graph.setdefault(e.target, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(10000)

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _package(mod: str) -> str:
    """The package a module belongs to (a subpackage counts as its own package)."""
    mods = modules()
    path = mods[mod]
    return mod if path.name == "__init__.py" else mod.rpartition(".")[0]


def private_imports(edge_list: list[Edge]) -> list[Edge]:
    """Edges taking a ``_name`` (or importing a ``_module``) from a module of another package."""
    out = []
    for e in edge_list:
        private = [n for n in e.names if n.startswith("_") and not n.startswith("__")]
        private_module = e.target.rpartition(".")[2].startswith("_")
        if (private or private_module) and _package(e.source) != _package(e.target):
            out.append(e)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--edges", action="store_true")
    args = ap.parse_args()
    el = edges()
    if args.edges:
        for e in sorted(el, key=lambda e: (e.source, e.target)):
            print(f"{e.source} -> {e.target} {','.join(e.names)} (line {e.line})")
    cyc = cycles(el)
    for c in cyc:
        print(f"cycle of {len(c)}: {' '.join(c)}")
    priv = private_imports(el)
    for e in priv:
        print(f"private: {e.source} takes {e.target}.{','.join(e.names) or '(module)'} (line {e.line})")
    print(f"{len(modules())} modules, {len(el)} edges, {len(cyc)} cycles, {len(priv)} private imports across packages")
    return 1 if cyc or priv else 0


if __name__ == "__main__":
    raise SystemExit(main())
