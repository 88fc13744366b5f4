"""OpenSim 4.6 wall time and real-time factor on the Arm26 forward cases, one thread.

Writes ``opensim_speed.json``. Each figure is the median of ``--repeats`` (default 3) runs of
``Manager.integrate`` alone (model building and ``equilibrateMuscles`` excluded, as in
OpenSim's own "real time elapsed" report, which is stored too), with the process pinned to one
CPU. Real-time factor = simulated seconds / wall-clock seconds.

Two Manager settings are timed:
- ``default``: what a user gets: Runge-Kutta-Merson at the given accuracy, OpenSim's own step
  control, the Manager's usual states storage;
- ``as_generated``: the settings used for the data files (steps capped at 1 ms and a
  StatesTrajectory recorded besides the storage).

Cases: the shipped ``elbow_slow`` (Thelen and Millard, accuracy 1e-6 and 1e-5, both settings)
and the extra cases of ``forward.py`` (accuracy 1e-6, both settings). The machine is shared:
the load average before and after is recorded; figures taken under load are slower.

Run (OpenSim venv; about 10 minutes on one core)::

    /work/osim-venv/bin/python tools/opensim_reference/speed.py --out tests/data/opensim_extra
"""

from __future__ import annotations

import json
import os
import platform
import re
import statistics
import sys
from pathlib import Path

import opensim as osim

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse_args, pin_one_core, quiet_logs  # noqa: E402
from forward import CASES, MAX_STEP_S, MODELS, Case, build, integrate  # noqa: E402

SETTINGS: dict[str, tuple[float | None, bool]] = {"default": (None, False), "as_generated": (MAX_STEP_S, True)}


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def time_case(kind: str, model_path: Path, case: Case, accuracy: float, setting: str, repeats: int) -> dict[str, object]:
    """Median wall time (s) and real-time factor of ``repeats`` integrations of ``case``."""
    max_step, record = SETTINGS[setting]
    walls: list[float] = []
    reported: list[float] = []
    steps = ""
    for _ in range(repeats):
        model, state = build(kind, model_path, case)
        _, wall, log = integrate(model, state, case.duration_s, accuracy, max_step, record)
        walls.append(wall)
        match = re.search(r"real time elapsed: ([0-9.eE+-]+) s", log)
        if match:
            reported.append(float(match.group(1)))
        found = re.search(r"number of steps taken / attempted: (\d+ / \d+)", log)
        steps = found.group(1) if found else ""
    median = statistics.median(walls)
    return {
        "simulated_s": case.duration_s,
        "wall_time_s_median": round(median, 4),
        "real_time_factor": round(case.duration_s / median, 3),
        "wall_time_s_min": round(min(walls), 4),
        "wall_times_s": [round(w, 4) for w in walls],
        "opensim_reported_real_time_s": [round(r, 4) for r in reported],
        "steps_taken_attempted": steps,
    }


def main() -> None:
    args = parse_args(__doc__, lambda p: p.add_argument("--repeats", type=int, default=3, help="runs per figure"))
    repeats: int = args.repeats
    quiet_logs()
    pin_one_core()
    result: dict[str, object] = {
        "opensim_version": osim.GetVersionAndDate(),
        "machine": {
            "cpu": _cpu_name(),
            "cores": os.cpu_count(),
            "pinned_to_cpu": sorted(os.sched_getaffinity(0)),
            "load_average_start": [round(x, 2) for x in os.getloadavg()],
        },
        "method": "median of %d runs of Manager.integrate (Runge-Kutta-Merson), build and "
        "equilibrateMuscles excluded; real_time_factor = simulated_s / wall_time_s_median; "
        "the machine is shared, so see load_average (1, 5, 15 min) and wall_time_s_min" % repeats,
        "settings": {
            "default": "OpenSim's own step control, usual states storage",
            "as_generated": f"maximum step {MAX_STEP_S} s and a StatesTrajectory recorded (settings of the data files)",
        },
        "shipped_cases": {},
        "extra_cases": {},
    }
    for case in CASES.values():
        group = "shipped_cases" if case.shipped else "extra_cases"
        accuracies = (1e-6, 1e-5) if case.shipped else (1e-6,)
        entry: dict[str, object] = {}
        for kind in MODELS:
            per_kind: dict[str, object] = {}
            for accuracy in accuracies:
                per_kind[f"accuracy_{accuracy:g}"] = {
                    setting: time_case(kind, args.model, case, accuracy, setting, repeats) for setting in SETTINGS
                }
                default = per_kind[f"accuracy_{accuracy:g}"]["default"]  # type: ignore[index]
                print(f"{case.name} {kind} accuracy {accuracy:g}: default {default['wall_time_s_median']} s "
                      f"({default['real_time_factor']}x real time)", flush=True)
            entry[kind] = per_kind
        result[group][case.name] = entry  # type: ignore[index]
    result["machine"]["load_average_end"] = [round(x, 2) for x in os.getloadavg()]  # type: ignore[index]
    out = args.out / "opensim_speed.json"
    with out.open("w") as f:
        json.dump(result, f, indent=2)
        f.write("\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
