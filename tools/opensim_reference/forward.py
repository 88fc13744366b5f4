"""Forward simulations of Arm26 in OpenSim 4.6 under prescribed sinusoidal excitations.

For each case and muscle model (``thelen``: the model as shipped; ``millard``: each
Thelen2003Muscle swapped for a Millard2012EquilibriumMuscle, see ``_common.load_millard``) this
writes ``forward_<case>_<model>_opensim.csv`` with the columns of the shipped
``forward_elbow_slow_*_opensim.csv``, and writes ``cases.json`` describing every case.

Set-up, as for the shipped files: excitations u(t) = offset + amplitude * sin(2 pi f t + phase)
from a PrescribedController (``Sine`` / ``Constant``); the locked joints' coordinates locked at
their initial value; zero initial speeds; initial activation of each muscle = its excitation
offset; fibers at static equilibrium (``Model.equilibrateMuscles``); OpenSim Manager,
Runge-Kutta-Merson, accuracy 1e-6, every internal step recorded (steps capped at 1 ms, see
README), tendon force from ``Muscle.getTendonForce`` at each recorded state (realized to
Dynamics), then every column resampled at 1 kHz by linear interpolation. Floats are written with
8 significant digits (rounding 5e-9 relative, far below the integrator's 1e-6 accuracy) to keep
each file under 1 MB and the folder under 8 MB. Wall times are measured by ``speed.py``.

``--verify`` first reruns the shipped ``elbow_slow`` case for both models and stops unless it
matches the shipped files within the tolerances in ``VERIFY_TOLERANCE``.

Run (OpenSim venv; pins itself to one core; about a minute)::

    /work/osim-venv/bin/python tools/opensim_reference/forward.py --verify \
        --out tests/data/opensim_extra
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import opensim as osim

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    ELBOW,
    MUSCLES,
    SHOULDER,
    SHOULDER_PATH_JUMPS_DEG,
    load,
    parse_args,
    pin_one_core,
    quiet_logs,
)

SAMPLE_INTERVAL_S: float = 1e-3
MAX_STEP_S: float = 1e-3
ACCURACY: float = 1e-6
MODELS: tuple[str, ...] = ("thelen", "millard")
COLUMNS: tuple[str, ...] = (
    "time",
    f"{SHOULDER}.value",
    f"{SHOULDER}.speed",
    f"{ELBOW}.value",
    f"{ELBOW}.speed",
    *(f"{m}.{v}" for m in MUSCLES for v in ("activation", "fiber_length")),
    *(f"{m}.tendon_force" for m in MUSCLES),
)
# Shipped elbow_slow reproduced within: 1e-5 rad, 1e-3 rad/s, 1e-5 m, 0.5 N (measured: 2e-6 rad,
# 1.1e-4 rad/s, 1e-6 m, 0.11 N; the remaining gap is at the Thelen force-velocity kinks, where
# this script's run agrees with an accuracy-1e-10 solution to 2e-6 rad/s).
VERIFY_TOLERANCE: dict[str, float] = {"value": 1e-5, "speed": 1e-3, "activation": 1e-5,
                                      "fiber_length": 1e-5, "tendon_force": 0.5}


@dataclass(frozen=True)
class Excitation:
    """u(t) = offset + amplitude * sin(2 pi frequency_hz t + phase_rad), dimensionless."""

    offset: float
    amplitude: float = 0.0
    frequency_hz: float = 0.0
    phase_rad: float = 0.0

    def function(self) -> osim.Function:
        """The OpenSim Function for this excitation (``Constant`` when amplitude is zero)."""
        if self.amplitude == 0.0:
            return osim.Constant(self.offset)
        return osim.Sine(self.amplitude, 2.0 * math.pi * self.frequency_hz, self.phase_rad, self.offset)


@dataclass(frozen=True)
class Case:
    """One forward simulation: excitations, initial angles (rad), locked joints, duration (s)."""

    name: str
    excitations: dict[str, Excitation]
    initial_rad: dict[str, float]
    locked: tuple[str, ...]
    duration_s: float
    description: str = ""
    shipped: bool = False
    notes: list[str] = field(default_factory=list)


def _ex(offset: float, amplitude: float = 0.0, frequency_hz: float = 0.0, phase_rad: float = 0.0) -> Excitation:
    return Excitation(offset, amplitude, frequency_hz, phase_rad)


CASES: dict[str, Case] = {
    case.name: case
    for case in (
        Case(
            "elbow_slow",
            {"BRA": _ex(0.30, 0.20, 0.5), "TRIlat": _ex(0.12), "TRImed": _ex(0.12),
             "TRIlong": _ex(0.05), "BIClong": _ex(0.05), "BICshort": _ex(0.05)},
            {SHOULDER: 0.0, ELBOW: math.radians(60.0)},
            (SHOULDER,),
            4.0,
            "shipped reference case (tests/data/forward_elbow_slow_*), rerun only to verify the set-up",
            shipped=True,
        ),
        Case(
            "elbow_fast",
            {"BRA": _ex(0.25, 0.20, 2.0), "TRIlat": _ex(0.15, 0.10, 2.0, math.pi), "TRImed": _ex(0.15),
             "TRIlong": _ex(0.05), "BIClong": _ex(0.05), "BICshort": _ex(0.05)},
            {SHOULDER: 0.0, ELBOW: math.radians(90.0)},
            (SHOULDER,),
            3.0,
            "2 Hz BRA / TRIlat drive in antiphase, shoulder locked",
        ),
        Case(
            "elbow_tremor",
            {**{m: _ex(0.15, 0.10, 5.0) for m in ("BRA", "BIClong", "BICshort")},
             **{m: _ex(0.15, 0.10, 5.0, math.pi) for m in ("TRIlat", "TRImed", "TRIlong")}},
            {SHOULDER: 0.0, ELBOW: math.radians(100.0)},
            (SHOULDER,),
            3.0,
            "tremor-like 5 Hz flexor / extensor drive in antiphase, shoulder locked",
        ),
        Case(
            "shoulder_free",
            {"BIClong": _ex(0.30, 0.15, 0.5), "BICshort": _ex(0.25), "BRA": _ex(0.30),
             "TRIlong": _ex(0.20, 0.10, 0.7), "TRIlat": _ex(0.10), "TRImed": _ex(0.10)},
            {SHOULDER: math.radians(20.0), ELBOW: math.radians(60.0)},
            (),
            3.0,
            "both joints free; biarticular BIClong (0.5 Hz) and TRIlong (0.7 Hz) modulated",
        ),
        Case(
            "shoulder_free_in_range",
            {"BIClong": _ex(0.22, 0.10, 0.5), "BICshort": _ex(0.10), "BRA": _ex(0.20, 0.10, 0.5),
             "TRIlong": _ex(0.20, 0.10, 0.7), "TRIlat": _ex(0.19), "TRImed": _ex(0.19)},
            {SHOULDER: math.radians(-45.0), ELBOW: math.radians(80.0)},
            (),
            3.0,
            "not in the brief: both joints free, tuned so that the elbow stays in 0..130 deg and the "
            "shoulder inside -78.4..-16.6 deg, free of OpenSim's path jumps (shoulder_free leaves both)",
        ),
        Case(
            "elbow_low_start",
            {"BRA": _ex(0.40, 0.30, 1.0), "TRIlat": _ex(0.10), "TRImed": _ex(0.10),
             "TRIlong": _ex(0.05), "BIClong": _ex(0.10), "BICshort": _ex(0.10)},
            {SHOULDER: 0.0, ELBOW: math.radians(20.0)},
            (SHOULDER,),
            3.0,
            "elbow starts nearly extended; large 1 Hz BRA drive, shoulder locked",
        ),
    )
}


@dataclass(frozen=True)
class Run:
    """One OpenSim integration: resampled table, wall time (s) and integrator statistics."""

    table: np.ndarray
    wall_time_s: float
    opensim_real_time_s: float
    steps_taken: int
    steps_attempted: int
    recorded_states: int


def build(kind: str, model_path: Path, case: Case) -> tuple[osim.Model, osim.State]:
    """Model with the case's controller and locks, in its equilibrated initial state."""
    model = load(kind, model_path)
    controller = osim.PrescribedController()
    controller.setName("prescribed_excitations")
    for name in MUSCLES:
        controller.addActuator(model.getMuscles().get(name))
        controller.prescribeControlForActuator(name, case.excitations[name].function())
    model.addController(controller)
    coords = model.updCoordinateSet()
    for name in (SHOULDER, ELBOW):
        coords.get(name).setDefaultValue(case.initial_rad[name])
        coords.get(name).setDefaultSpeedValue(0.0)
        coords.get(name).setDefaultLocked(name in case.locked)
    state = model.initSystem()
    for name in MUSCLES:
        model.getMuscles().get(name).setActivation(state, case.excitations[name].offset)
    model.equilibrateMuscles(state)
    return model, state


def _log_number(log: str, pattern: str) -> float:
    match = re.search(pattern, log)
    if match is None:
        raise RuntimeError(f"OpenSim log has no line matching {pattern!r}:\n{log}")
    return float(match.group(1))


@contextlib.contextmanager
def _console_silenced() -> Iterator[None]:
    """Mute OpenSim's console log sink (C-level stdout); the StringLogSink still captures it."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


def integrate(
    model: osim.Model,
    state: osim.State,
    duration_s: float,
    accuracy: float,
    max_step_s: float | None,
    record: bool = True,
) -> tuple[osim.Manager, float, str]:
    """Run the Manager (RK-Merson); return it, the wall time (s) and OpenSim's own log.

    ``record`` keeps a StatesTrajectory (every internal step) besides the Manager's usual
    states storage.
    """
    manager = osim.Manager(model)
    manager.setIntegratorMethod(osim.Manager.IntegratorMethod_RungeKuttaMerson)
    manager.setIntegratorAccuracy(accuracy)
    if max_step_s is not None:
        manager.setIntegratorMaximumStepSize(max_step_s)
    manager.setRecordStatesTrajectory(record)
    state.setTime(0.0)
    manager.initialize(state)
    sink = osim.StringLogSink()
    osim.Logger.addSink(sink)
    with _console_silenced():
        osim.Logger.setLevelString("info")
        try:
            start = time.perf_counter()
            manager.integrate(duration_s)
            wall = time.perf_counter() - start
        finally:
            osim.Logger.setLevelString("error")
            osim.Logger.removeSink(sink)
    log = sink.getString()
    if "Integration failed" in log:
        raise RuntimeError(f"OpenSim integration failed:\n{log}")
    return manager, wall, log


def simulate(kind: str, model_path: Path, case: Case, accuracy: float = ACCURACY) -> Run:
    """Integrate ``case`` and resample every column of ``COLUMNS`` at 1 kHz."""
    model, state = build(kind, model_path, case)
    manager, wall, log = integrate(model, state, case.duration_s, accuracy, MAX_STEP_S)
    times = np.asarray(manager.getStatesTable().getIndependentColumn())
    trajectory = manager.getStatesTrajectory()
    coords = model.getCoordinateSet()
    shoulder, elbow = coords.get(SHOULDER), coords.get(ELBOW)
    muscles = [model.getMuscles().get(name) for name in MUSCLES]
    raw = np.empty((trajectory.getSize(), len(COLUMNS)))
    for i in range(trajectory.getSize()):
        s = trajectory.get(i)
        model.realizeDynamics(s)
        raw[i] = (
            s.getTime(),
            shoulder.getValue(s),
            shoulder.getSpeedValue(s),
            elbow.getValue(s),
            elbow.getSpeedValue(s),
            *(v for m in muscles for v in (m.getActivation(s), m.getFiberLength(s))),
            *(m.getTendonForce(s) for m in muscles),
        )
    if not np.array_equal(raw[:, 0], times):
        raise RuntimeError("states trajectory and states table disagree on the time column")
    n_samples = int(round(case.duration_s / SAMPLE_INTERVAL_S)) + 1
    grid = np.round(np.arange(n_samples) * SAMPLE_INTERVAL_S, 10)
    table = np.column_stack([grid] + [np.interp(grid, raw[:, 0], raw[:, j]) for j in range(1, raw.shape[1])])
    steps = re.search(r"number of steps taken / attempted: (\d+) / (\d+)", log)
    if steps is None:
        raise RuntimeError(f"OpenSim log has no step statistics:\n{log}")
    return Run(
        table=table,
        wall_time_s=wall,
        opensim_real_time_s=_log_number(log, r"real time elapsed: ([0-9.eE+-]+) s"),
        steps_taken=int(steps.group(1)),
        steps_attempted=int(steps.group(2)),
        recorded_states=raw.shape[0],
    )


def write_csv(path: Path, table: np.ndarray) -> None:
    """CSV with ``COLUMNS``; time with repr, values with 8 significant digits."""
    with path.open("w") as f:
        f.write(",".join(COLUMNS) + "\n")
        for row in table:
            f.write(repr(float(row[0])) + "," + ",".join(f"{v:.8g}" for v in row[1:]) + "\n")


def verify_shipped(model_path: Path, shipped_dir: Path) -> dict[str, dict[str, float]]:
    """Rerun ``elbow_slow`` and compare with the shipped files; stop when out of tolerance."""
    report: dict[str, dict[str, float]] = {}
    for kind in MODELS:
        shipped_path = shipped_dir / f"forward_elbow_slow_{kind}_opensim.csv"
        with shipped_path.open() as f:
            header = f.readline().strip().split(",")
        if tuple(header) != COLUMNS:
            raise SystemExit(f"{shipped_path}: columns {header}, expected {COLUMNS}")
        shipped = np.loadtxt(shipped_path, delimiter=",", skiprows=1)
        run = simulate(kind, model_path, CASES["elbow_slow"])
        if not np.array_equal(run.table[:, 0], shipped[:, 0]):
            raise SystemExit(f"{shipped_path}: time grid differs")
        worst: dict[str, float] = {}
        for j, column in enumerate(COLUMNS[1:], start=1):
            quantity = column.split(".")[1]
            worst[quantity] = max(worst.get(quantity, 0.0), float(np.max(np.abs(run.table[:, j] - shipped[:, j]))))
        for quantity, err in worst.items():
            if err > VERIFY_TOLERANCE[quantity]:
                raise SystemExit(f"{kind} elbow_slow {quantity}: max |diff| {err:.3g} > {VERIFY_TOLERANCE[quantity]}")
        print(f"{kind} elbow_slow matches {shipped_path.name}: " + ", ".join(f"{q} {e:.2g}" for q, e in worst.items()))
        report[kind] = worst
    return report


def validity(table: np.ndarray) -> dict[str, object]:
    """Where a run leaves the model's elbow range or crosses one of OpenSim's path jumps.

    The elbow range is the coordinate's 0..130 deg (not clamped in the model, no joint limit
    force); past it the forearm passes through the arm. A shoulder path jump makes the MTU length
    of TRIlong or BIClong jump, so its tendon force spikes.
    """
    time_s = table[:, 0]
    elbow_deg = np.degrees(table[:, 3])
    shoulder_deg = np.degrees(table[:, 1])
    outside = np.flatnonzero((elbow_deg < 0.0) | (elbow_deg > 130.0))
    crossings = []
    lo_pair = np.minimum(shoulder_deg[:-1], shoulder_deg[1:])
    hi_pair = np.maximum(shoulder_deg[:-1], shoulder_deg[1:])
    for muscle, lo, hi in SHOULDER_PATH_JUMPS_DEG:
        hits = np.flatnonzero((lo_pair <= hi) & (hi_pair >= lo))
        if hits.size:
            crossings.append({"muscle": muscle, "shoulder_deg": [lo, hi],
                              "times_s": [round(float(time_s[i + 1]), 3) for i in hits]})
    return {
        "elbow_range_deg": [round(float(elbow_deg.min()), 2), round(float(elbow_deg.max()), 2)],
        "shoulder_range_deg": [round(float(shoulder_deg.min()), 2), round(float(shoulder_deg.max()), 2)],
        "elbow_leaves_0_130_deg_at_s": round(float(time_s[outside[0]]), 3) if outside.size else None,
        "shoulder_path_jump_crossings": crossings,
    }


def case_json(case: Case, runs: dict[str, Run]) -> dict[str, object]:
    """The machine-readable description of ``case`` written to cases.json."""
    return {
        "description": case.description,
        "excitation_formula": "u(t) = offset + amplitude * sin(2*pi*frequency_hz*t + phase_rad)",
        "excitations": {
            name: {"offset": e.offset, "amplitude": e.amplitude, "frequency_hz": e.frequency_hz, "phase_rad": e.phase_rad}
            for name, e in case.excitations.items()
        },
        "initial_activation": {name: e.offset for name, e in case.excitations.items()},
        "initial_angles_rad": dict(case.initial_rad),
        "initial_speeds_rad_per_s": {SHOULDER: 0.0, ELBOW: 0.0},
        "locked_joints": list(case.locked),
        "duration_s": case.duration_s,
        "sample_interval_s": SAMPLE_INTERVAL_S,
        "files": {kind: f"forward_{case.name}_{kind}_opensim.csv" for kind in runs},
        "opensim_integrator_steps": {
            kind: {"taken": run.steps_taken, "attempted": run.steps_attempted} for kind, run in runs.items()
        },
        "validity": {kind: validity(run.table) for kind, run in runs.items()},
    }


def main() -> None:
    args = parse_args(
        __doc__,
        lambda p: p.add_argument("--verify", action="store_true", help="first rerun the shipped elbow_slow case"),
    )
    quiet_logs()
    pin_one_core()
    if args.verify:
        verify_shipped(args.model, args.shipped)
    cases_out: dict[str, object] = {
        "model": "arm26.osim (opensim-models Models/Arm26); millard = Thelen2003Muscle swapped for "
        "Millard2012EquilibriumMuscle, see README",
        "opensim_version": osim.GetVersionAndDate(),
        "integrator": {"method": "RungeKuttaMerson", "accuracy": ACCURACY, "maximum_step_size_s": MAX_STEP_S},
        "cases": {},
    }
    for case in CASES.values():
        if case.shipped:
            continue
        runs: dict[str, Run] = {}
        for kind in MODELS:
            run = simulate(kind, args.model, case)
            path = args.out / f"forward_{case.name}_{kind}_opensim.csv"
            write_csv(path, run.table)
            runs[kind] = run
            elbow = np.degrees(run.table[:, 3])
            shoulder = np.degrees(run.table[:, 1])
            print(
                f"{case.name} {kind}: wall {run.wall_time_s:.2f} s ({case.duration_s / run.wall_time_s:.2f}x real time), "
                f"steps {run.steps_taken}/{run.steps_attempted}, elbow {elbow.min():.1f}..{elbow.max():.1f} deg, "
                f"shoulder {shoulder.min():.2f}..{shoulder.max():.2f} deg, "
                f"max tendon force {run.table[:, -6:].max():.1f} N, {path.stat().st_size / 1e6:.2f} MB"
            )
        cases_out["cases"][case.name] = case_json(case, runs)  # type: ignore[index]
    with (args.out / "cases.json").open("w") as f:
        json.dump(cases_out, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
