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
from numba.core import event as numba_event

from fes_bench.protocol.spec import Protocol, steps_per_period
from fes_bench.controllers import CONTROLLERS, Controller, ControllerContext, Observation, ReferenceSample
from fes_bench.controllers.base import OBSERVES_FULL_STATE
from fes_bench.drives.voluntary import VoluntaryDrive, voluntary_arguments
from fes_bench.plant.engine import Engine, record_buffer
from fes_bench.analysis.metrics import effort_metrics, total_variation_rate, tracking_metrics
from fes_bench.analysis.stimulation import stimulation_metrics
from fes_bench.plant.build import arm_spec, build_engine
from fes_bench.plant.sensors import AngleSensor
from fes_bench.run.compiled_loops import compiled_loop
from fes_bench.run.load import controller_params, protocol_from_tree
from fes_bench.run.kernels import (MODE_CHANNEL, MODE_JOINT, MODE_MUSCLE, MODE_OPEN_LOOP, MODE_OTHER, combine_advance,
                                   stimulator_input)
from fes_bench.stimulation import Stimulator, electrode_reach, no_stimulator_arguments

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
    stimulation = protocol.stimulation
    muscles = engine.muscle_names or tuple(engine.arm.muscle_names)
    if protocol.model.actuation == "torque":
        kind = "joint"
    elif "channel" in cls.command_kinds and stimulation is not None and not c.mapping:
        kind = "channel"  # a controller that can command the electrodes does, when there are some
    elif "muscle" in cls.command_kinds and not c.mapping:
        kind = "muscle"
    else:
        kind = "joint"
    context = ControllerContext(
        joints=protocol.controlled_joints,
        muscles=muscles,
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
        electrodes=() if stimulation is None else tuple(stimulation.channels),
        electrode_reach=None if stimulation is None else electrode_reach(stimulation, muscles),
    )
    return cls(params, context)


def _compiled_periods(loop: Callable, step: Any, engine: Engine, times: list[float], nsteps: int, every: int,
                      chunk: int, before: tuple, middle: tuple, after: tuple, applied_cmd: np.ndarray,
                      report: Callable[[int, int], None]) -> float:
    """Periods ``every, 2 every, ...`` of a run in the controller kernel's compiled ``loop``;
    returns the seconds spent loading the loop (set-up, not simulation).

    ``chunk`` physics steps per call; after each call the engine clock and the controller's
    sample time are brought up to date and ``report(k_last, rows_done)`` is told how far the
    run got. The loop's arguments are ``(k0, k1, every, nsteps, *before, applied_cmd, *middle,
    t, *after)`` (``fes_bench.run.compiled_loops``). A divergence raises ``SimulationDiverged`` as
    the Python loop does.
    """
    k_next = every
    # load the loop (numba's disk cache) with an empty call, apart from the timed periods
    t_load = time.perf_counter()
    loop(k_next, k_next, every, nsteps, *before, applied_cmd, *middle, engine.time, *after)
    load = time.perf_counter() - t_load
    while k_next < nsteps:
        k_end = min(nsteps, k_next + chunk)
        status, steps, index, k_at, t_end, applied_cmd = loop(k_next, k_end, every, nsteps, *before, applied_cmd,
                                                              *middle, engine.time, *after)
        engine.time = t_end
        engine.data.time = t_end
        if status != 0:
            step.finish(times[k_at])
            engine.finish_advance(steps, status, index)  # raises
        engine.check_warnings()
        k_last = ((k_end - 1) // every) * every
        step.finish(times[k_last])
        k_next = k_last + every
        report(k_last, min(nsteps + 1, k_next + (1 if k_next >= nsteps else 0)))
    return load


class _KernelTime(numba_event.Listener):
    """Seconds numba holds its compiler lock (``s``) while installed: loading kernels from its
    cache or compiling them, which a run counts as set-up, not simulation, wherever it happens
    (the first period's kernels compile on a cold cache)."""

    def __init__(self) -> None:
        self.depth, self.t0, self.s = 0, 0.0, 0.0

    def on_start(self, event) -> None:
        if self.depth == 0:
            self.t0 = time.perf_counter()
        self.depth += 1

    def on_end(self, event) -> None:
        self.depth -= 1
        if self.depth == 0:
            self.s += time.perf_counter() - self.t0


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


class Simulation:
    """One run of a protocol, in the manner of dm_control's ``Environment``: everything is built
    once (engine, controller and its context, drives, sensor, logs, the periods), then the run
    is one loop of ``period(k)``: measure, command, drives, combine, advance, record.

    ``period`` is the only stepping path. When nothing in Python takes part in a period (the
    controller offers a compiled step, no open-loop input; the sensor, the voluntary
    drive and the stimulator are compiled kernels, and a full-state controller's observation is
    packed by the loop), every period after the first runs in the controller's compiled loop
    (``fes_bench.run.compiled_loops``): the same operations in the same order, compiled, so the
    results are identical bit for bit.
    """

    def __init__(self, protocol: Protocol, progress: Callable[[float], None] | None = None,
                 observer: "RunObserver | None" = None):
        self.wall0 = time.perf_counter()
        self.protocol, self.progress, self.observer = protocol, progress, observer
        engine, self.arm = build_engine(protocol)
        self.engine = engine
        sim = protocol.simulation
        h = self.h = engine.timestep
        nsteps = self.nsteps = sim.steps
        t = self.t = np.arange(nsteps + 1) * h
        # Independent streams per component, so changing one (e.g. the sensor) leaves the others
        # (e.g. the tremor) as they were for the same seed.
        rng_tremor, rng_sensor, _ = (np.random.default_rng(s) for s in np.random.SeedSequence(sim.seed).spawn(3))
        joints = self.joints = protocol.controlled_joints
        muscles = engine.muscle_names
        nm = len(muscles)

        controller = self.controller = make_controller(protocol, engine)
        ctrl_kind = self.ctrl_kind = controller.context.command_kind
        self.observes_full = (controller.observes == OBSERVES_FULL_STATE
                              or protocol.controller.observes == OBSERVES_FULL_STATE)
        self.every = steps_per_period(protocol.controller.rate_hz, h)
        self.r, self.rd, self.rdd = reference_arrays(protocol, joints, t)
        self.pos, self.neg = mapping_matrices(protocol, joints, muscles)
        drives = self.drives = _Drives(protocol, engine, t, rng_tremor)
        self.sensor = AngleSensor(protocol.sensors, len(joints), h, nsteps, protocol.controller.rate_hz, rng_sensor)

        # Initial state.
        posture = protocol.model.initial_posture
        q0 = posture.radians()
        qd0 = posture.speeds_radians()
        init = protocol.model.initial_activation
        u0 = np.clip(drives.baseline + drives.tremor[0], 0.0, 1.0)
        self.open_loop_cmd = controller.precompute(t)
        if self.open_loop_cmd is not None:
            if ctrl_kind == "muscle":
                u0 = np.clip(u0 + self.open_loop_cmd[0], 0.0, 1.0)
            if drives.voluntary is None:
                # nothing feeds back: one compiled call for the whole run (0.1 s chunks when a live
                # observer wants rows as they come)
                self.every = max(nsteps, 1) if observer is None else max(1, int(round(0.1 / h)))
        if isinstance(init, str):
            a0 = u0.copy()
        elif isinstance(init, Mapping):
            a0 = np.array([float(init.get(m, u0[i])) for i, m in enumerate(muscles)])
        else:
            a0 = np.full(nm, float(init))
        engine.reset({j: q0.get(j, 0.0) for j in engine.joint_names},
                     {j: qd0.get(j, 0.0) for j in engine.joint_names}, a0 if nm else 0.0)

        jidx = np.array([engine.joint_names.index(j) for j in joints], dtype=np.int64)
        self.out = out = record_buffer((nsteps + 1, len(engine.columns)))
        ncmd = len(controller.command_names)
        self.cmd_log = np.zeros((nsteps + 1, ncmd))
        self.fes_log = np.zeros((nsteps + 1, nm))
        self.vol_log = np.zeros((nsteps + 1, nm))
        self.meas_log = np.zeros((nsteps + 1, len(joints)))
        self.internals: dict[str, np.ndarray] = {}
        self.internal_log: np.ndarray | None = None
        motors = engine.motor_names
        if drives.tremor_torque.any() and not motors:
            raise ValueError("a torque tremor needs a torque-actuated model (model.actuation: torque)")
        self.applied_cmd = np.zeros(ncmd)
        # Patient drives that do not depend on the state, per physics step.
        self.passive = drives.baseline + drives.tremor
        if self.open_loop_cmd is not None and ctrl_kind == "muscle":
            self.passive = self.passive + self.open_loop_cmd
        self.requested = self.passive.copy()  # the voluntary and FES terms are added period by period
        self.applied = np.empty_like(self.requested)
        # Motor torques per physics step (no columns without motors): the tremor torque, to which
        # a controller of a torque-driven arm adds its command.
        self.torque = np.zeros((nsteps + 1, len(motors)))
        for c, j in enumerate(motors):
            self.torque[:, c] = drives.tremor_torque[:, engine.joint_names.index(j)]
        self.tremor_torque = self.torque.copy()
        self.command_torque = self.open_loop_cmd is None and protocol.model.actuation == "torque"
        joint_to_muscles = ctrl_kind == "joint" and protocol.model.actuation == "muscles"
        self.mode = MODE_JOINT if joint_to_muscles else (MODE_MUSCLE if ctrl_kind == "muscle" else MODE_OTHER)
        if ctrl_kind == "channel":
            # the electrodes' commands go to the stimulator; each muscle's FES excitation (a log) is
            # the drive its electrodes give it
            self.mode = MODE_CHANNEL
            self.pos, self.neg = controller.context.electrode_reach.T.copy(), np.zeros((nm, ncmd))
        if self.open_loop_cmd is not None:
            self.mode = MODE_OPEN_LOOP

        # The stimulator between the controller and the muscles (the protocol's stimulation block).
        self.stimulator = None
        self.stimulated = np.zeros((0, nm))
        if protocol.stimulation is not None and nm:
            self.stimulator = Stimulator(protocol.stimulation, muscles, t, channel_commands=self.mode == MODE_CHANNEL)
            self.stimulated = self.stimulator.activation

        self.logs = _Logs(out, self.r, self.cmd_log, self.fes_log, self.vol_log, self.requested, drives.tremor,
                          drives.baseline, self.meas_log, self.internals, self.stimulator)
        self.live = LiveRecord(protocol, engine, controller, joints, self.logs)
        if observer is not None:
            observer.start(protocol, self.arm, self.live)
        self.history = _TrueAngles(out, 1 + jidx, engine, jidx)  # q columns start after time
        self.report_every = max(1, nsteps // 200)
        self.qadr_ctrl = engine._qadr[jidx]
        self.zeros_m = np.zeros(nm)
        self.kargs = engine.kernel_arguments()
        # load the fused kernel before the clock runs
        combine_advance(self.mode, np.zeros(ncmd), self.pos, self.neg, self.passive, self.zeros_m, self.requested,
                        self.applied, self.cmd_log, self.fes_log, 0, 0, 0, *self.kargs[:4], self.torque,
                        self.tremor_torque, False, h, engine.time, out, self.kargs[5], np.zeros(len(joints)),
                        self.meas_log, self.stimulated[:0])
        self.times = t.tolist()
        self.loop_load_s = 0.0  # loading the compiled loop, counted as set-up
        self.compilable = self.open_loop_cmd is None
        # the true angles' columns in ``out`` (after time), for the compiled loops' sensor
        self.qcols = 1 + jidx

    # ------------------------------------------------------------------ the stepping path
    def period(self, k: int) -> None:
        """Controller period starting at physics step ``k``: measure, command, drives, combine,
        advance the physics over the period, record."""
        engine, ctrl = self.engine, self.controller
        self.history.now = k
        n = min(self.every, self.nsteps - k)
        stop = k + n + 1 if k + n == self.nsteps else k + n
        y = engine.data.qpos[self.qadr_ctrl] if self.sensor.ideal else self.sensor.measure(self.history, k)
        if self.observes_full:
            applied = self.applied
            obs = Observation(self.times[k], y, self.applied_cmd, q_all=engine.q, qdot_all=engine.qdot,
                              activation=engine.activation.copy(), fiber_length=engine.fiber_length.copy(),
                              tendon_force=engine.tendon_force.copy(),
                              excitation=applied[k - 1].copy() if k else applied[0].copy())
        else:
            # applied_cmd is a fresh array every period (never written in place): no copy
            obs = Observation(self.times[k], y, self.applied_cmd)
        ref = ReferenceSample(self.r[k], self.rd[k], self.rdd[k])
        if k == 0:
            ctrl.reset(obs, ref)
        vol = self.zeros_m
        if self.drives.voluntary is not None:
            vol = self.drives.voluntary.excitation(k, self.history, engine)
            self.vol_log[k:stop] = vol
        if self.open_loop_cmd is not None:
            self.cmd_log[k:stop] = self.open_loop_cmd[k:stop]
            if self.ctrl_kind == "muscle":
                self.fes_log[k:stop] = self.open_loop_cmd[k:stop]
            cmd = self.zeros_m
        else:
            cmd = np.asarray(ctrl.compute(obs, ref), dtype=np.float64)
        if self.stimulator is not None:
            self.stimulator.advance(k, n, stop, stimulator_input(self.mode, cmd, self.pos, self.neg))
        ka = self.kargs
        status, steps, index, self.applied_cmd = combine_advance(
            self.mode, cmd, self.pos, self.neg, self.passive, vol, self.requested, self.applied, self.cmd_log,
            self.fes_log, k, stop, n, ka[0], ka[1], ka[2], ka[3], self.torque, self.tremor_torque,
            self.command_torque, self.h, engine.time, self.out, ka[5], y, self.meas_log, self.stimulated)
        engine.finish_advance(steps, status, index)
        self._record_internals(k, stop)
        self.report(k, stop, (k // self.every) % self.report_every == 0)

    def _record_internals(self, k: int, stop: int) -> None:
        if self.internal_log is None:
            names = tuple(self.controller.internal_names())
            self.internal_log = np.full((self.nsteps + 1, len(names)), np.nan)
            for i, key in enumerate(names):
                self.internals[key] = self.internal_log[:, i]
        if self.internal_log.shape[1]:
            self.internal_log[k:stop] = self.controller.internal_values()

    def report(self, k_done: int, rows: int, tick: bool = True) -> None:
        """Rows below ``rows`` are recorded: tell the live observer; the progress bar on ``tick``."""
        if self.progress is not None and tick:
            self.progress(k_done / self.nsteps)
        if self.observer is not None:
            self.live.rows_done = rows
            self.observer.update(self.live)

    def _compiled_rest(self) -> bool:
        """After the first period: every later one in the controller's compiled loop, if it has
        one (``period``'s operations, compiled). True when it ran them."""
        if not self.compilable:
            return False
        step = self.controller.compiled_step()
        loop = compiled_loop(step.kernel) if step is not None else None
        if loop is None or step.internal_index.shape[0] != self.internal_log.shape[1]:
            return False
        ka = self.kargs
        chunk = self.nsteps if self.progress is None and self.observer is None else self.every * self.report_every
        # a full-state kernel observes the whole state and the reference with its derivatives
        full = step.observes == OBSERVES_FULL_STATE
        ref = np.ascontiguousarray(np.hstack((self.r, self.rd, self.rdd))) if full else self.r
        self.loop_load_s = _compiled_periods(
            loop, step, self.engine, self.times, self.nsteps, self.every, chunk,
            (step.state, step.ints, step.blob, step.metrics, step.command_index, step.internal_index,
             self.internal_log, ref, full),
            (self.mode, self.pos, self.neg, self.passive, self.zeros_m, self.requested, self.applied, self.cmd_log,
             self.fes_log, ka[0], ka[1], ka[2], ka[3], self.torque, self.tremor_torque, self.command_torque, self.h),
            (self.out, ka[5], self.meas_log, self.qadr_ctrl, self.qcols, *self.sensor.kernel_arguments(),
             *voluntary_arguments(self.drives.voluntary, len(self.engine.muscle_names), len(self.engine.joint_names)),
             self.engine._qadr, self.vol_log, *self._stimulator_arguments()), self.applied_cmd, self.report)
        return True

    def _stimulator_arguments(self) -> tuple:
        """``(has_stim, stim, stimulated)`` of the compiled loops."""
        if self.stimulator is None:
            return False, no_stimulator_arguments(len(self.engine.muscle_names)), self.stimulated
        self.stimulator.ensure_capacity(self.every * self.h)
        return True, self.stimulator.kernel_arguments(), self.stimulated

    def run(self) -> RunResult:
        """Every period, then the time series, metrics and run info."""
        kernels = _KernelTime()  # numba's loading and compiling in the loop: set-up
        loop0 = time.perf_counter()
        with numba_event.install_listener("numba:compiler_lock", kernels):
            for k in range(0, self.nsteps, self.every):
                self.period(k)
                if k == 0 and self._compiled_rest():
                    break
        # the compiled loop's loading call (``loop_load_s``) is numba's loading, inside ``kernels``
        # when numba loads or compiles: the larger of the two, neither counted twice
        loop_wall = time.perf_counter() - loop0 - max(kernels.s, self.loop_load_s)
        wall = time.perf_counter() - self.wall0
        if self.progress is not None:
            self.progress(1.0)
        protocol, controller, t = self.protocol, self.controller, self.t
        df = assemble(protocol, self.engine, controller, self.joints, self.logs)
        metrics = compute_metrics(protocol, df, controller, self.joints, self.engine.muscle_names)
        info = {
            "wall_time_s": wall,
            "setup_time_s": wall - loop_wall,
            "simulation_wall_time_s": loop_wall,
            "simulated_time_s": float(t[-1]),
            # simulated seconds per wall second of the simulation loop (model compiled, muscles
            # equilibrated and numba kernels loaded beforehand)
            "real_time_factor": float(t[-1] / loop_wall) if loop_wall > 0 else math.inf,
            "seed": protocol.simulation.seed,
            "physics_steps": self.nsteps,
            "controller": controller.name,
            "controller_observes": "full_state" if self.observes_full else "joint_angle",
        }
        return RunResult(protocol, df, metrics, info)


def simulate(protocol: Protocol, progress: Callable[[float], None] | None = None,
             observer: "RunObserver | None" = None) -> RunResult:
    """Simulate ``protocol`` once; returns the recorded time series, metrics and run info.

    ``progress`` gets the fraction done; ``observer`` (a live sink) reads rows as they are
    recorded (its ``finish`` is the caller's: ``fes_bench.run.protocol_run.run_protocol``
    adds the no-FES twin first).
    """
    return Simulation(protocol, progress=progress, observer=observer).run()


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
    stimulator: Stimulator | None = None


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
    if logs.stimulator is not None:
        cols.update(logs.stimulator.columns(rows))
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
    if protocol.stimulation is not None:
        out["stimulation"] = stimulation_metrics(protocol, df)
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
