"""Shared fixture of the compiled-path tests: run a protocol on the compiled or the Python path,
counting the compiled loop's calls and the controller's Python ``compute`` calls."""

from __future__ import annotations

from typing import Any, Callable

import pytest

from fes_bench.run import compiled_loops


@pytest.fixture
def counted_run(monkeypatch: pytest.MonkeyPatch) -> Callable[..., tuple[Any, int, int]]:
    """``counted_run(cls, kernel, run, compiled)`` -> ``(run(), loop calls, compute calls)``.

    ``kernel`` is the controller's compiled kernel (its loop in ``compiled_loops.LOOPS`` is
    counted); ``compiled=False`` forces the Python path by making ``cls.compiled_step`` return
    ``None``. The patches last for the call only.
    """

    def run_counted(cls: type, kernel: Callable, run: Callable[[], Any], compiled: bool) -> tuple[Any, int, int]:
        calls = {"loop": 0, "compute": 0}
        loop = compiled_loops.LOOPS[kernel]
        compute = cls.compute

        def counted_loop(*args: Any) -> Any:
            calls["loop"] += 1
            return loop(*args)

        def counted_compute(self: Any, obs: Any, ref: Any) -> Any:
            calls["compute"] += 1
            return compute(self, obs, ref)

        with monkeypatch.context() as m:
            m.setitem(compiled_loops.LOOPS, kernel, counted_loop)
            m.setattr(cls, "compute", counted_compute)
            if not compiled:
                m.setattr(cls, "compiled_step", lambda self: None)
            result = run()
        return result, calls["loop"], calls["compute"]

    return run_counted
