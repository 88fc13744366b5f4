"""Open-loop study runs of one model structure stepped together (``BatchEngine``). (stub)"""

from __future__ import annotations

from typing import Any, Sequence


def structure_key(task: Any) -> Any:
    return None


def run_batchable(tasks: Sequence[Any]) -> tuple[list[dict[str, Any]], list[Any]]:
    return [], list(tasks)
