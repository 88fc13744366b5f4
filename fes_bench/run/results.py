"""Writing a run's outputs: time series, metrics, run info and the resolved protocol.

The run folder holds ``timeseries.parquet`` (and ``timeseries.csv`` if asked),
``metrics.json``, ``protocol.resolved.yaml`` (every default explicit: re-running it
reproduces the time series bit for bit) and ``run.json`` (package versions, seed, wall
time, real-time factor, settings).
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from fes_bench.errors import UsageError
from fes_bench.protocol.spec import Protocol, dump_protocol
from fes_bench.run.runner import RunResult

PACKAGES = ("fes-bench", "numpy", "scipy", "numba", "mujoco", "dm_control", "pandas", "pyarrow", "rerun-sdk")


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def json_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    return obj


#: What a run writes into its folder (besides one subfolder per companion, e.g. ``no_fes/``).
RUN_FILES = ("timeseries.parquet", "timeseries.csv", "metrics.json", "protocol.resolved.yaml", "run.json", "run.rrd")
#: Companion subfolders a run may write (the no-FES twin).
COMPANION_FOLDERS = ("no_fes",)


def prepare_folder(folder: str | Path, overwrite: bool = False) -> Path:
    """Check and create a run folder before anything runs: ``UsageError`` if it holds an earlier
    run (unless ``overwrite``, which removes what a run writes, and only that) or cannot be
    written. Nothing is lost after a simulation for want of a folder, and no stale file of an
    earlier run stays beside the new ones."""
    import shutil

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{folder}: exists and is not a folder")
    earlier = [n for n in RUN_FILES + COMPANION_FOLDERS if (folder / n).exists()]
    if earlier and not overwrite:
        raise UsageError(f"{folder} holds an earlier run ({', '.join(earlier)}); use --overwrite to replace it, "
                         "or --out for another folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for n in earlier:
            target = folder / n
            shutil.rmtree(target) if target.is_dir() else target.unlink()
        probe = folder / f".fes-bench-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"{folder}: cannot write the run folder: {exc.strerror or exc}") from None
    return folder


def run_folder(protocol: Protocol, out: str | Path | None) -> Path:
    if out is not None:
        return Path(out)
    return Path(protocol.outputs.folder.format(name=protocol.name))


def write_run(result: RunResult, folder: str | Path) -> Path:
    """Write ``result`` into ``folder`` (created); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p = result.protocol
    result.timeseries.to_parquet(folder / "timeseries.parquet", index=False)
    if "csv" in p.outputs.formats:
        result.timeseries.to_csv(folder / "timeseries.csv", index=False)
    (folder / "metrics.json").write_text(json.dumps(json_safe(result.metrics), indent=2) + "\n")
    (folder / "protocol.resolved.yaml").write_text(
        f"# Resolved from {p.source}: every default explicit; `fes-bench run` on this file reproduces the run.\n"
        + dump_protocol(p)
    )
    info = dict(result.info)
    info.update({
        "protocol": p.name,
        "source": p.source,
        "versions": versions(),
        "platform": platform.platform(),
        "command": sys.argv,
        "settings": {
            "timestep_s": p.simulation.timestep,
            "duration_s": p.simulation.duration,
            "muscle_model": p.model.muscle_model,
            "controller": p.controller.name,
            "controller_rate_hz": p.controller.rate_hz,
            "integrator": "MuJoCo semi-implicit Euler + backward-Euler fibers + exponential activation",
        },
    })
    (folder / "run.json").write_text(json.dumps(json_safe(info), indent=2) + "\n")
    for name, companion in result.companions.items():
        write_run(companion, folder / name)
    return folder
