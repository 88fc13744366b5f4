"""Reading configuration files: strict, bounded YAML.

``read_yaml`` is ``yaml.safe_load`` made strict where PyYAML is lenient, every problem a
``ConfigError`` naming the file (and line):

* only regular files, read once, as UTF-8 (a byte-order mark is allowed); anything else is
  reported with the offending byte's offset;
* duplicate keys in a mapping are refused (PyYAML keeps the last silently: a second
  ``simulation:`` block would replace the first);
* numbers in exponent form without a dot (``1e-7``, YAML 1.2's core schema) are floats, not
  strings as in PyYAML's YAML 1.1;
* aliases may not add more than ``MAX_ALIAS_NODES`` nodes to the document when expanded (an
  "alias bomb" of a few kilobytes expands to gigabytes when anything walks it). A large document
  without aliases is bounded by ``MAX_BYTES`` instead: its size is the file's.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from fes_bench.errors import ConfigError

#: Most nodes the aliases of a document may add when expanded (the shipped protocols use none;
#: a protocol reusing a block through anchors adds a few hundred).
MAX_ALIAS_NODES = 200_000
#: Largest file read (bytes); the shipped protocols are < 10 kB.
MAX_BYTES = 20_000_000

_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


#: libyaml's C parser when PyYAML was built with it (about 10x faster on large files), with the
#: same safe constructor and resolver; PyYAML's pure-Python parser otherwise.
_BASE_LOADER: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class StrictLoader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """``yaml.safe_load``'s loader refusing duplicate keys and reading ``1e-7`` as a float."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: SafeLoader reports it below
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first at line {first.start_mark.line + 1})",
                    key_node.start_mark)
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789"))


def node_counts(node: yaml.Node, cap: int) -> tuple[int, int]:
    """(distinct nodes, nodes with every alias expanded) of a composed document.

    Linear in the distinct nodes (each node's expanded size is memoised); expanded sizes are capped
    at ``cap`` (+1) so that a bomb's count stays a small integer. A cycle counts as unbounded.
    """
    memo: dict[int, int] = {}

    def size(n: yaml.Node) -> int:
        key = id(n)
        if key in memo:
            return memo[key]
        memo[key] = cap + 1  # a cycle counts as unbounded
        if isinstance(n, yaml.MappingNode):
            total = 1 + sum(size(k) + size(v) for k, v in n.value)
        elif isinstance(n, yaml.SequenceNode):
            total = 1 + sum(size(v) for v in n.value)
        else:
            total = 1
        memo[key] = min(total, cap + 1)
        return memo[key]

    expanded = size(node)
    return len(memo), expanded


def parse_yaml(text: str, source: str) -> Any:
    """Parse ``text`` strictly (see the module docstring); ``source`` names it in errors."""
    loader = StrictLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        # an alias needs an anchor, an anchor an '&': a text without one cannot expand (the count
        # would cost ~15 % of the parse of a large inline trajectory)
        distinct, expanded = node_counts(node, cap=MAX_BYTES + MAX_ALIAS_NODES) if "&" in text else (0, 0)
        if expanded - distinct > MAX_ALIAS_NODES:
            raise ConfigError(source, [("", f"its aliases expand the document by more than {MAX_ALIAS_NODES:,} nodes "
                                            "(YAML anchors and aliases); refused")])
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(source, [("", f"malformed YAML{where}: {problem}")]) from None
    finally:
        loader.dispose()


def read_text(path: str | Path, what: str = "file") -> str:
    """A regular file's UTF-8 text, read once; ``ConfigError`` naming the file otherwise."""
    path = Path(path)
    try:
        if not path.is_file():
            reason = "no such file" if not path.exists() else "not a regular file"
            raise ConfigError(str(path), [("", f"cannot read {what}: {reason}")])
        with path.open("rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(str(path), [("", f"cannot read {what}: {exc.strerror or exc}")]) from None
    if len(data) > MAX_BYTES:
        raise ConfigError(str(path), [("", f"{what} larger than {MAX_BYTES:,} bytes; refused")])
    nul = data.find(b"\x00")
    if nul >= 0:
        raise ConfigError(str(path), [("", f"{what} is binary (a NUL byte at offset {nul}); expected text")])
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), [("", f"{what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                                           f"{exc.start})")]) from None


_PARSED: dict[tuple[str, int, int, int], Any] = {}


def read_yaml(path: str | Path, *, copy: bool = True) -> Any:
    """Read and parse a configuration file strictly (``read_text`` + ``parse_yaml``).

    A file is parsed once per change: the tree is kept by path, inode, size and modification
    time, and each call returns a fresh copy (callers may edit it), so checking a study and its
    base, or a file and then its variants, reads nothing twice. ``copy=False`` returns the kept
    tree itself, for a caller that only looks (it must not edit it).
    """
    import os

    path = Path(path)
    try:
        st = os.stat(path)
        key: tuple[str, int, int, int] | None = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns)
    except OSError:
        key = None  # read_text names the problem
    if key is not None and key in _PARSED:
        return copy_tree(_PARSED[key]) if copy else _PARSED[key]
    tree = parse_yaml(read_text(path), str(path))
    if key is not None:
        if len(_PARSED) >= 64:
            _PARSED.pop(next(iter(_PARSED)))
        _PARSED[key] = tree
    return copy_tree(tree) if copy else tree


#: Immutable scalars a safe-loaded YAML tree holds (shared between copies).
_SCALARS = (str, int, float, bool, type(None), bytes)
_SCALAR_SET = frozenset(_SCALARS)


def copy_tree(tree: Any) -> Any:
    """A copy of a safe-loaded YAML tree whose mappings and lists may be edited freely.

    ``copy.deepcopy`` for plain data, ~10x faster on long lists of numbers: scalars are immutable
    and shared, a list of scalars is copied in one call. (Aliases become independent copies,
    which an editing caller wants.) Dates and other non-plain leaves are deep-copied.
    """
    if isinstance(tree, dict):
        return {k: copy_tree(v) for k, v in tree.items()}
    if isinstance(tree, list):
        if set(map(type, tree)) <= _SCALAR_SET:  # one C-level pass over a long list of numbers
            return list(tree)
        return [copy_tree(v) for v in tree]
    if type(tree) in _SCALARS:
        return tree
    import copy

    return copy.deepcopy(tree)
