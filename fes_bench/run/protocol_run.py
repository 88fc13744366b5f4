"""One protocol run as a user asks for it: the simulation, its no-FES twin and the tremor metrics.

``run_protocol`` is what ``fes-bench run`` (and ``fes_bench.run_protocol``) does: simulate the
protocol; for a tremor protocol under FES also the same protocol without FES (same seed, same
tremor: ``fes_bench.run.twin``), so one command reports the tremor reduction; then hand the
finished result to the live observer, if any.
"""

from __future__ import annotations

from typing import Callable

from fes_bench.analysis.tremor import tremor_metrics
from fes_bench.run.runner import RunObserver, RunResult, simulate
from fes_bench.run.twin import no_fes_twin
from fes_bench.protocol.spec import Protocol

#: Controllers that are no FES at all: their runs are their own twins.
NO_FES_CONTROLLERS = ("none", "open_loop")


def run_protocol(protocol: Protocol, progress: Callable[[float], None] | None = None,
                 twin: bool = True, observer: RunObserver | None = None) -> RunResult:
    """Simulate ``protocol``; returns the recorded time series, metrics and run info.

    ``progress`` gets the fraction done; ``observer`` (a live sink) reads rows as they are
    recorded and gets the finished result (companions included).

    With ``twin`` and a tremor protocol under FES, the same protocol without FES (same seed,
    same tremor) runs too, as the result's ``companions["no_fes"]``, and the tremor metrics
    report the reduction against it.
    """
    result = simulate(protocol, progress=progress, observer=observer)
    if protocol.tremor is not None:
        twin_df = None
        joints = protocol.controlled_joints
        if twin and protocol.controller.name not in NO_FES_CONTROLLERS:
            companion = run_protocol(no_fes_twin(protocol), twin=False)
            result.companions["no_fes"] = companion
            twin_df = companion.timeseries
            # every free joint: a controller on one joint can shake (or steady) the other
            joints = protocol.free_joints
        result.metrics["tremor"] = tremor_metrics(protocol, result.timeseries, joints, twin_df)
    if observer is not None:
        observer.finish(result)
    return result
