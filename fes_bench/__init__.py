"""fes-bench: a musculoskeletal simulation workbench for FES controller design.

The Python API, for notebooks and scripts (the same as ``fes-bench run``)::

    import fes_bench

    protocol = fes_bench.load_protocol("protocols/tremor_postural_elbow.yaml", variant="pid",
                                       sets=["simulation.duration=5.0"])
    result = fes_bench.run_protocol(protocol)
    result.timeseries            # pandas.DataFrame, one row per physics step (SI units)
    result.metrics["tremor"]     # the metrics.json content
    result.companions["no_fes"]  # the no-FES twin of a tremor protocol
    fes_bench.write_run(result, "runs/my_run")

The names are imported on first use, so ``import fes_bench`` stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = ["ConfigError", "RunResult", "load_protocol", "run_protocol", "write_run"]

if TYPE_CHECKING:
    from fes_bench.errors import ConfigError
    from fes_bench.run.load import load_protocol
    from fes_bench.run.protocol_run import run_protocol
    from fes_bench.run.results import write_run
    from fes_bench.run.runner import RunResult

_WHERE = {
    "ConfigError": "fes_bench.errors",
    "load_protocol": "fes_bench.run.load",
    "run_protocol": "fes_bench.run.protocol_run",
    "RunResult": "fes_bench.run.runner",
    "write_run": "fes_bench.run.results",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'fes_bench' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
