"""One protocol run: engine + controller + reference + sensors + drives -> recorded signals.

The runner owns the loop at the controller's rate. Each controller period it builds the
controller's observation (measured angles through the sensor model; the full state only for
model-based controllers), asks for a command, maps it to FES excitations, adds the patient's
own drives (baseline, voluntary, tremor), clips the total to [0, 1] per muscle (recording
the clipping) and lets the engine advance the physics steps of the period in one compiled
call. Everything recorded ends up in one ``pandas.DataFrame``; ``fes_bench.run.results`` writes it.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
import time
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from fes_bench.protocol.spec import Protocol
from fes_bench.controllers import CONTROLLERS, Controller, ControllerContext, Observation, ReferenceSample
from fes_bench.controllers.base import OBSERVES_FULL_STATE
from fes_bench.drives.voluntary import VoluntaryDrive
from fes_bench.plant.engine import Engine
from fes_bench.analysis.metrics import effort_metrics, total_variation_rate, tracking_metrics
from fes_bench.plant.build import arm_spec, build_engine
from fes_bench.plant.sensors import AngleSensor
from fes_bench.run.compiled_loops import compiled_loop
from fes_bench.run.load import controller_params, protocol_from_tree
from fes_bench.run.kernels import MODE_JOINT, MODE_MUSCLE, MODE_OPEN_LOOP, MODE_OTHER, combine, combine_advance

#: Controller internals recorded as top-level columns (not under ``controller.<name>``).
TOP_LEVEL_INTERNALS = ("reference_model.", "prediction.")


@dataclass
class RunResult:
    """Everything a run produced (before or after writing it)."""

    protocol: Protocol
    timeseries: pd.DataFrame
    metrics: dict[str, Any]
    info: dict[str, Any]
    companions: dict[str, "RunResult"] = field(default_factory=dict)


def reference_arrays(protocol: Protocol, joints: tuple[str, ...], t: np.ndarray) -> tuple[np.ndarray, ...]:
    """(r, rdot, rddot) in rad, shape (len(t), len(joints))."""
    n = len(joints)
    r = np.zeros((t.size, n))
    rd = np.zeros_like(r)
    rdd = np.zeros_like(r)
    for i, j in enumerate(joints):
        ref = protocol.reference.get(j)
        if ref is None:
            continue
        y, dy, ddy = ref.signal.evaluate(t)
        scale = math.pi / 180.0 if ref.units == "deg" else 1.0
        r[:, i], rd[:, i], rdd[:, i] = y * scale, dy * scale, ddy * scale
    return r, rd, rdd


def mapping_matrices(protocol: Protocol, joints: tuple[str, ...], muscles: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(P, N), each (n_muscles, n_joints): fes = P @ max(v, 0) + N @ max(-v, 0)."""
    pos = np.zeros((len(muscles), len(joints)))
    neg = np.zeros_like(pos)
    for k, j in enumerate(joints):
        mp = protocol.controller.mapping.get(j)
        if mp is None:
            continue
        for m in mp.agonists:
            pos[muscles.index(m), k] += mp.gain
        for m in mp.antagonists:
            neg[muscles.index(m), k] += mp.gain
    return pos, neg


def make_controller(protocol: Protocol, engine: Engine) -> Controller:
    c = protocol.controller
    cls = CONTROLLERS[c.name]
    params = controller_params(protocol, cls)
    if protocol.model.actuation == "torque":
        kind = "joint"
    elif "muscle" in cls.command_kinds and not c.mapping:
        kind = "muscle"
    else:
        kind = "joint"
    context = ControllerContext(
        joints=protocol.controlled_joints,
        muscles=engine.muscle_names or tuple(engine.arm.muscle_names),
        sample_time=1.0 / c.rate_hz,
        command_kind=kind,
        # The controller's own model: Arm26 as published with the protocol's structure (locked
        # joints, actuation), never the plant's parameter overrides (a study perturbs those).
        nominal=arm_spec(dataclasses.replace(protocol.model, muscles=MappingProxyType({}), bodies=MappingProxyType({})),
                         protocol.model.initial_posture.radians()),
        muscle_model=protocol.model.muscle_model,
        free_joints=tuple(engine.joint_names),
        locked_joints=MappingProxyType(dict(engine.arm.spec.locked_joints)),
        timestep=engine.timestep,
    )
    return cls(params, context)


def _compiled_periods(loop: Callable, step: Any, engine: Engine, times: list[float], nsteps: int, every: int,
                      chunk: int, before: tuple, middle: tuple, after: tuple, applied_cmd: np.ndarray,
                      report: Callable[[int, int], None]) -> None:
    """Periods ``every, 2 every, ...`` of a run in the controller kernel's compiled ``loop``.

    ``chunk`` physics steps per call; after each call the engine clock and the controller's
    sample time are brought up to date and ``report(k_last, rows_done)`` is told how far the
    run got. The loop's arguments are ``(k0, k1, every, nsteps, *before, applied_cmd, *middle,
    t, *after)`` (``fes_bench.run.compiled_loops``). A divergence raises ``SimulationDiverged`` as
    the Python loop does.
    """
    k_next = every
    while k_next < nsteps:
        k_end = min(nsteps, k_next + chunk)
        status, steps, index, k_at, t_end, applied_cmd = loop(k_next, k_end, every, nsteps, *before, applied_cmd,
                                                              *middle, engine.time, *after)
        engine.time = t_end
        engine.data.time = t_end
        if status != 0:
            step.finish(times[k_at])
            engine.finish_advance(steps, status, index)  # raises
        k_last = ((k_end - 1) // every) * every
        step.finish(times[k_last])
        k_next = k_last + every
        report(k_last, min(nsteps + 1, k_next + (1 if k_next >= nsteps else 0)))


class _TrueAngles:
    """True angles of the controlled joints by physics step: recorded rows, or the live state."""

    def __init__(self, out: np.ndarray, qcols: np.ndarray, engine: Engine, jidx: np.ndarray):
        self.out, self.qcols, self.engine, self.jidx = out, qcols, engine, jidx
        self.now = 0

    def __getitem__(self, step: int) -> np.ndarray:
        if step < self.now:
            return self.out[step, self.qcols]
        return self.engine.q[self.jidx]

    def all_joints(self, step: int) -> np.ndarray:
        """True angles of every free joint at ``step``."""
        if step < self.now:
            return self.out[step, 1:1 + len(self.engine.joint_names)]
        return self.engine.q


class _Drives:
    """Patient-side drives per physics step: baseline (+ voluntary, tremor when configured)."""

    def __init__(self, protocol: Protocol, engine: Engine, t: np.ndarray, rng: np.random.Generator):
        muscles = engine.muscle_names
        n = len(muscles)
        base = protocol.excitation.baseline
        if isinstance(base, Mapping):
            self.baseline = np.array([float(base.get(m, 0.0)) for m in muscles])
        else:
            self.baseline = np.full(n, float(base))
        self.tremor = np.zeros((t.size, n))
        self.tremor_torque = np.zeros((t.size, len(engine.joint_names)))
        if protocol.tremor is not None and n:
            self.tremor, self.tremor_torque = protocol.tremor.generate(t, muscles, engine.joint_names, rng)
        self.voluntary = None
        if protocol.voluntary is not None:
            self.voluntary = VoluntaryDrive(protocol.voluntary, protocol, engine, t)


def simulate(protocol: Protocol, progress: Callable[[float], None] | None = None,
             observer: "RunObserver | None" = None) -> RunResult:
    """Simulate ``protocol`` once; returns the recorded time series, metrics and run info.

    ``progress`` gets the fraction done; ``observer`` (a live sink) reads rows as they are
    recorded (its ``finish`` is the caller's: ``fes_bench.run.protocol_run.run_protocol``
    adds the no-FES twin first).
    """
    wall0 = time.perf_counter()
    engine, arm = build_engine(protocol)
    sim = protocol.simulation
    h = engine.timestep
    nsteps = sim.steps
    t = np.arange(nsteps + 1) * h
    # Independent streams per component, so changing one (e.g. the sensor) leaves the others
    # (e.g. the tremor) as they were for the same seed.
    rng_tremor, rng_sensor, rng_controller = (np.random.default_rng(s) for s in np.random.SeedSequence(sim.seed).spawn(3))
    joints = protocol.controlled_joints
    muscles = engine.muscle_names
    nm = len(muscles)

    controller = make_controller(protocol, engine)
    ctrl_kind = controller.context.command_kind
    observes_full = controller.observes == OBSERVES_FULL_STATE or protocol.controller.observes == OBSERVES_FULL_STATE
    every = int(round(controller.context.sample_time / h))
    r, rd, rdd = reference_arrays(protocol, joints, t)
    pos, neg = mapping_matrices(protocol, joints, muscles)
    drives = _Drives(protocol, engine, t, rng_tremor)
    sensor = AngleSensor(protocol.sensors, len(joints), h, nsteps, protocol.controller.rate_hz, rng_sensor)

    # Initial state.
    posture = protocol.model.initial_posture
    q0 = posture.radians()
    qd0 = posture.speeds_radians()
    init = protocol.model.initial_activation
    u0 = np.clip(drives.baseline + drives.tremor[0], 0.0, 1.0)
    open_loop_cmd = controller.precompute(t)
    if open_loop_cmd is not None:
        if ctrl_kind == "muscle":
            u0 = np.clip(u0 + open_loop_cmd[0], 0.0, 1.0)
        if drives.voluntary is None:
            # nothing feeds back: one compiled call for the whole run (0.1 s chunks when a live
            # observer wants rows as they come)
            every = max(nsteps, 1) if observer is None else max(1, int(round(0.1 / h)))
    if isinstance(init, str):
        a0 = u0.copy()
    elif isinstance(init, Mapping):
        a0 = np.array([float(init.get(m, u0[i])) for i, m in enumerate(muscles)])
    else:
        a0 = np.full(nm, float(init))
    engine.reset({j: q0.get(j, 0.0) for j in engine.joint_names},
                 {j: qd0.get(j, 0.0) for j in engine.joint_names}, a0 if nm else 0.0)

    jidx = np.array([engine.joint_names.index(j) for j in joints], dtype=np.int64)
    qcols = 1 + jidx  # q columns start after time
    out = np.empty((nsteps + 1, len(engine.columns)))
    ncmd = len(controller.command_names)
    cmd_log = np.zeros((nsteps + 1, ncmd))
    fes_log = np.zeros((nsteps + 1, nm))
    vol_log = np.zeros((nsteps + 1, nm))
    meas_log = np.zeros((nsteps + 1, len(joints)))
    internals: dict[str, np.ndarray] = {}
    torque_cols = len(engine.motor_names)
    if drives.tremor_torque.any() and not torque_cols:
        raise ValueError("a torque tremor needs a torque-actuated model (model.actuation: torque)")
    applied_cmd = np.zeros(ncmd)
    # Patient drives that do not depend on the state, per physics step.
    passive = drives.baseline + drives.tremor
    if open_loop_cmd is not None and ctrl_kind == "muscle":
        passive = passive + open_loop_cmd
    requested = passive.copy()  # the voluntary and FES terms are added period by period
    applied = np.empty_like(requested)
    torque = None
    if torque_cols:
        torque = np.zeros((nsteps + 1, torque_cols))
        for c, j in enumerate(engine.motor_names):
            torque[:, c] = drives.tremor_torque[:, engine.joint_names.index(j)]
        tremor_torque = torque.copy()
    joint_to_muscles = ctrl_kind == "joint" and protocol.model.actuation == "muscles"

    logs = _Logs(out, r, cmd_log, fes_log, vol_log, requested, drives.tremor, drives.baseline, meas_log, internals)
    live = LiveRecord(protocol, engine, controller, joints, logs)
    if observer is not None:
        observer.start(protocol, arm, live)
    history = _TrueAngles(out, qcols, engine, jidx)
    report_every = max(1, nsteps // 200)
    full = None
    int_state: dict[str, Any] = {}

    def _record_internals(ctrl: Controller, k: int, stop: int) -> None:
        log = int_state.get("log")
        if log is None:
            names = tuple(ctrl.internal_names())
            log = int_state["log"] = np.full((nsteps + 1, len(names)), np.nan)
            for i, key in enumerate(names):
                internals[key] = log[:, i]
        if log.shape[1]:
            log[k:stop] = ctrl.internal_values()

    def report(k_done: int, rows: int, tick: bool = True) -> None:
        """Rows below ``rows`` are recorded: tell the live observer; the progress bar on ``tick``."""
        if progress is not None and tick:
            progress(k_done / nsteps)
        if observer is not None:
            live.rows_done = rows
            observer.update(live)

    qadr_ctrl = engine._qadr[jidx]
    ideal_sensor = sensor.ideal
    data_qpos = engine.data.qpos
    mode = MODE_JOINT if joint_to_muscles else (MODE_MUSCLE if ctrl_kind == "muscle" else MODE_OTHER)
    zeros_m = np.zeros(nm)
    kargs = engine.kernel_arguments()
    ka0, ka1, ka2, ka3, ka4, ka5 = kargs
    if open_loop_cmd is None and torque is None:  # load the fused kernel before the clock runs
        combine_advance(mode, np.zeros(ncmd), pos, neg, passive, zeros_m, requested, applied, cmd_log, fes_log,
                         0, 0, 0, *kargs[:5], h, engine.time, out, kargs[5], np.zeros(len(joints)), meas_log)
    times = t.tolist()

    # Periods after the first may run as one compiled loop when nothing in Python takes part
    # (the controller offers a compiled step; ideal sensor; no voluntary, open-loop or torque
    # drive; an output-feedback controller).
    compilable = (open_loop_cmd is None and torque is None and drives.voluntary is None and ideal_sensor
                  and not observes_full)
    advance = combine_advance
    compute = controller.compute
    loop0 = time.perf_counter()
    for k in range(0, nsteps, every):
        history.now = k
        n = min(every, nsteps - k)
        stop = k + n + 1 if k + n == nsteps else k + n
        y = data_qpos[qadr_ctrl] if ideal_sensor else sensor.measure(history, k)
        if observes_full:
            full = dict(q_all=engine.q, qdot_all=engine.qdot, activation=engine.activation.copy(),
                        fiber_length=engine.fiber_length.copy(), tendon_force=engine.tendon_force.copy(),
                        excitation=applied[k - 1].copy() if k else applied[0].copy())
            obs = Observation(times[k], y, applied_cmd, **full)
        else:
            # applied_cmd is a fresh array every period (never written in place): no copy
            obs = Observation(times[k], y, applied_cmd)
        ref = ReferenceSample(r[k], rd[k], rdd[k])
        if k == 0:
            controller.reset(obs, ref)
        vol = zeros_m
        if drives.voluntary is not None:
            vol = drives.voluntary.excitation(k, history, engine)
            vol_log[k:stop] = vol
        if open_loop_cmd is not None:
            cmd_log[k:stop] = open_loop_cmd[k:stop]
            if ctrl_kind == "muscle":
                fes_log[k:stop] = open_loop_cmd[k:stop]
            combine(MODE_OPEN_LOOP, zeros_m, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop)
        elif torque is None:
            # fast path: drive combination, logging and the physics steps in one compiled call
            cmd = np.asarray(compute(obs, ref), dtype=np.float64)
            status, steps, index, applied_cmd = advance(
                mode, cmd, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop, n,
                ka0, ka1, ka2, ka3, ka4, h, engine.time, out, ka5, y, meas_log)
            engine.finish_advance(steps, status, index)
            _record_internals(controller, k, stop)
            report(k, stop, (k // every) % report_every == 0)
            step = controller.compiled_step() if k == 0 and compilable else None
            loop = compiled_loop(step.kernel) if step is not None else None
            if loop is not None and step.internal_index.shape[0] == int_state["log"].shape[1]:
                # every later period in one compiled loop (chunks when someone watches)
                _compiled_periods(
                    loop, step, engine, times, nsteps, every,
                    nsteps if progress is None and observer is None else every * report_every,
                    (step.state, step.ints, step.blob, step.metrics, step.command_index, step.internal_index,
                     int_state["log"], r),
                    (mode, pos, neg, passive, zeros_m, requested, applied, cmd_log, fes_log, ka0, ka1, ka2, ka3,
                     ka4, h),
                    (out, ka5, meas_log, qadr_ctrl), applied_cmd, report)
                break
            continue
        else:
            cmd = np.asarray(controller.compute(obs, ref), dtype=np.float64)
            applied_cmd = combine(mode, cmd, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop)
        tq = None
        if torque is not None:
            tq = torque[k:stop]
            if open_loop_cmd is None and protocol.model.actuation == "torque":
                tq[:] = tremor_torque[k:stop] + applied_cmd
        engine.advance(applied[k:stop], n, out, k, tq)
        meas_log[k:stop] = y
        _record_internals(controller, k, stop)
        report(k, stop, (k // every) % report_every == 0)
    loop_wall = time.perf_counter() - loop0
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)

    df = assemble(protocol, engine, controller, joints, logs)
    metrics = compute_metrics(protocol, df, controller, joints, muscles)
    info = {
        "wall_time_s": wall,
        "setup_time_s": wall - loop_wall,
        "simulation_wall_time_s": loop_wall,
        "simulated_time_s": float(t[-1]),
        # simulated seconds per wall second of the simulation loop (model compiled, muscles
        # equilibrated and numba kernels loaded beforehand)
        "real_time_factor": float(t[-1] / loop_wall) if loop_wall > 0 else math.inf,
        "seed": sim.seed,
        "physics_steps": nsteps,
        "controller": controller.name,
        "controller_observes": "full_state" if observes_full else "joint_angle",
    }
    return RunResult(protocol, df, metrics, info)


@dataclass
class _Logs:
    """Everything recorded during a run, by physics step (full-length arrays)."""

    out: np.ndarray
    r: np.ndarray
    cmd: np.ndarray
    fes: np.ndarray
    vol: np.ndarray
    requested: np.ndarray
    tremor: np.ndarray
    baseline: np.ndarray
    measured: np.ndarray
    internals: dict[str, np.ndarray]


def _columns(protocol: Protocol, engine: Engine, controller: Controller, joints: tuple[str, ...], logs: _Logs,
             rows: slice) -> dict[str, np.ndarray]:
    """The time-series columns (documented names, ``docs/outputs.md``) over ``rows``."""
    cols: dict[str, np.ndarray] = {}
    out = logs.out[rows]
    for i, c in enumerate(engine.columns):
        cols[c] = out[:, i]
    n = out.shape[0]
    for j, angle in engine.arm.spec.locked_joints.items():
        cols[f"q.{j}"] = np.full(n, angle)
        cols[f"qdot.{j}"] = np.zeros(n)
    for i, j in enumerate(joints):
        if j in protocol.reference:
            cols[f"reference.{j}"] = logs.r[rows, i]
        cols[f"measured.{j}"] = logs.measured[rows, i]
    for i, name in enumerate(controller.command_names):
        cols[f"command.{name}"] = logs.cmd[rows, i]
    for i, m in enumerate(engine.muscle_names):
        cols[f"excitation_fes.{m}"] = logs.fes[rows, i]
        if protocol.voluntary is not None:
            cols[f"excitation_voluntary.{m}"] = logs.vol[rows, i]
        if protocol.tremor is not None:
            cols[f"excitation_tremor.{m}"] = logs.tremor[rows, i]
        cols[f"excitation_baseline.{m}"] = np.full(n, logs.baseline[i])
        req = logs.requested[rows, i]
        cols[f"excitation_requested.{m}"] = req
        cols[f"excitation_clipped.{m}"] = (req != cols[f"excitation.{m}"]).astype(np.int8)
    for key, arr in list(logs.internals.items()):
        name = key if key.startswith(TOP_LEVEL_INTERNALS) else f"controller.{controller.name}.{key}"
        cols[name] = arr[rows]
    return cols


class LiveRecord:
    """What a run observer may read while the run goes on: the columns recorded so far."""

    def __init__(self, protocol, engine, controller, joints, logs: _Logs):
        self._args = (protocol, engine, controller, joints, logs)
        self.rows_done = 0

    def columns(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """Columns over rows ``start:stop`` (default: up to the last recorded row)."""
        stop = self.rows_done if stop is None else min(stop, self.rows_done)
        return _columns(*self._args, rows=slice(start, stop))


class RunObserver:
    """Hook for live sinks (Rerun): told when a run starts, as rows are recorded, and at the end.

    Observers only read recorded signals; they cannot change the run.
    """

    def start(self, protocol: Protocol, arm: Any, record: LiveRecord) -> None:
        pass

    def update(self, record: LiveRecord) -> None:
        pass

    def finish(self, result: "RunResult") -> None:
        pass


def assemble(protocol: Protocol, engine: Engine, controller: Controller, joints: tuple[str, ...],
             logs: _Logs) -> pd.DataFrame:
    """The run's time series as a DataFrame, filtered and decimated as ``outputs`` says."""
    cols = _columns(protocol, engine, controller, joints, logs, slice(None))
    keep = ["time"] + [c for c in cols if c != "time" and any(fnmatch.fnmatchcase(c, p) for p in protocol.outputs.signals)]
    df = pd.DataFrame({c: cols[c] for c in keep})  # filtered before building: one copy of the data
    if protocol.outputs.decimation > 1:
        df = df.iloc[:: protocol.outputs.decimation].reset_index(drop=True)
    return df


def compute_metrics(protocol: Protocol, df: pd.DataFrame, controller: Controller, joints, muscles) -> dict[str, Any]:
    """The ``metrics.json`` contract (``docs/metrics.md``)."""
    mc = protocol.metrics
    band = math.radians(mc.settling_band) if mc.units == "deg" else mc.settling_band
    t = df["time"].to_numpy()
    out: dict[str, Any] = {}
    for j in joints:
        if f"reference.{j}" in df and f"q.{j}" in df:
            out[j] = tracking_metrics(t, df[f"q.{j}"].to_numpy(), df[f"reference.{j}"].to_numpy(),
                                      mc.settle_window, band)
    effort = {}
    for m in muscles:
        if f"excitation.{m}" in df:
            clipped = df[f"excitation_clipped.{m}"].to_numpy() if f"excitation_clipped.{m}" in df else np.zeros(len(df))
            effort[m] = effort_metrics(df[f"excitation.{m}"].to_numpy(), clipped)
    out["effort"] = effort
    out["smoothness"] = {c[len("command."):]: total_variation_rate(t, df[c].to_numpy())
                         for c in df.columns if c.startswith("command.")}
    extra = controller.metrics()
    if extra:
        out[f"controller.{controller.name}"] = dict(extra)
    return out


_WARM = False


def warm_up() -> None:
    """Load the compiled kernels now (numba's first use costs ~0.5 s in a fresh process).

    Study workers call it while the parent prepares the study, so that the first run does
    not pay for it (once per process: a worker forked from a warmed fork server skips it).
    """
    global _WARM
    if _WARM:
        return

    for model in ("thelen", "millard"):
        tree = {"name": "warm_up", "simulation": {"duration": 0.002},
                "model": {"muscle_model": model, "locked_joints": ["r_shoulder_elev"]},
                "reference": {"r_elbow_flex": {"units": "deg", "signal": {"constant": {"value": 0.0}}}},
                "controller": {"name": "pid", "mapping": {"r_elbow_flex": {"agonists": ["BRA"]}}}}
        simulate(protocol_from_tree(tree))
    _WARM = True
