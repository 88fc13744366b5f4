"""The one plug-in registry type (controllers, reference signals, tremor models).

A ``Registry`` is a read-only ``Mapping`` from a name to a class. Adding a name twice is an
error, and a lookup miss (``registry[name]``) lists the valid names, so a misspelt protocol key
is reported helpfully. Plug-ins add themselves with ``add`` (or the ``register`` decorator) when
their module is imported.

Plug-ins from other packages register through an entry-point group (``fes_bench.controllers``,
``fes_bench.signals``, ``fes_bench.tremor_models``): each entry point names a plug-in and points
at its class, e.g. in the plug-in package's ``pyproject.toml``::

    [project.entry-points."fes_bench.controllers"]
    bang_bang = "my_package.controller:BangBang"

The group is read once, on the registry's first lookup; loading an entry point imports its
module (which may register the class itself: the same object under the same name is fine).
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import metadata
from typing import Callable, Iterator, TypeVar

T = TypeVar("T")


class Registry(Mapping[str, T]):
    """Name -> plug-in, read-only as a mapping; fails on duplicates, lists valid names on a miss."""

    def __init__(self, kind: str, entry_points: str | None = None):
        self.kind = kind
        self.entry_points = entry_points
        self._items: dict[str, T] = {}
        self._loaded = entry_points is None

    def _plugins(self) -> dict[str, T]:
        """The items, after reading the entry-point group once."""
        if not self._loaded:
            self._loaded = True
            for ep in metadata.entry_points(group=self.entry_points):
                try:
                    obj = ep.load()
                except Exception as exc:  # noqa: BLE001 - a broken plug-in names itself
                    raise ImportError(f"{self.kind} plug-in {ep.name!r} ({ep.value}, entry point group "
                                      f"{self.entry_points}) failed to load: {exc}") from exc
                if self._items.get(ep.name) is not obj:
                    self.add(ep.name, obj)
        return self._items

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator registering the decorated object under ``name``."""

        def add(obj: T) -> T:
            self.add(name, obj)
            return obj

        return add

    def add(self, name: str, obj: T) -> None:
        """Register ``obj`` under ``name`` (``ValueError`` if the name is empty or taken)."""
        if not name or not isinstance(name, str):
            raise ValueError(f"{self.kind} names must be non-empty strings, got {name!r}")
        if name in self._items:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._items[name] = obj

    def __getitem__(self, name: str) -> T:
        try:
            return self._plugins()[name]
        except KeyError:
            raise KeyError(f"unknown {self.kind} {name!r}; valid: {', '.join(self.names())}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._plugins()))

    def __len__(self) -> int:
        return len(self._plugins())

    def names(self) -> tuple[str, ...]:
        """The registered names, sorted."""
        return tuple(sorted(self._plugins()))

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self.names())})"
