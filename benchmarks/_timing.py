"""Shared by the benchmark scripts: the best of repeated runs of one protocol."""

from __future__ import annotations

from typing import Any


def best_run_info(protocol: Any, repeats: int) -> dict[str, Any]:
    """``RunResult.info`` of the fastest of ``repeats`` runs (by the simulation loop's wall time),
    after one warm-up run that compiles or loads the kernels."""
    from fes_bench.run.protocol_run import run_protocol

    run_protocol(protocol)
    best: dict[str, Any] | None = None
    for _ in range(max(1, repeats)):
        info = run_protocol(protocol).info
        if best is None or info["simulation_wall_time_s"] < best["simulation_wall_time_s"]:
            best = info
    assert best is not None
    return best
