"""One protocol run: engine + controller + reference + sensors + drives -> recorded signals.

The runner owns the loop at the controller's rate. Each controller period it builds the
controller's observation (measured angles through the sensor model; the full state only for
model-based controllers), asks for a command, maps it to FES excitations, adds the patient's
own drives (baseline, voluntary, tremor), clips the total to [0, 1] per muscle (recording
the clipping) and lets the engine advance the physics steps of the period in one compiled
call. Everything recorded ends up in one ``pandas.DataFrame``; ``fes_bench.results`` writes it.
"""

from __future__ import annotations

import fnmatch
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from .config import Protocol
from .controllers import CONTROLLERS, Controller, ControllerContext, Observation, ReferenceSample
from .controllers.base import OBSERVES_FULL_STATE
from .engine import Engine
from .metrics import effort_metrics, total_variation_rate, tracking_metrics
from .plant import build_engine
from .schema import Problems, convert_dataclass
from .sensors import AngleSensor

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
    cls = CONTROLLERS.get(c.name)
    params: Any = dict(c.params)
    params_type = getattr(cls, "Params", None)
    if params_type is not None:
        problems = Problems()
        params = convert_dataclass(params, params_type, "controller.params", problems)
        if problems:
            from .schema import ConfigError

            raise ConfigError(protocol.source, problems.items)
    if protocol.model.actuation == "torque":
        kind = "joint"
    elif "muscle" in cls.command_kinds and not c.mapping:
        kind = "muscle"
    else:
        kind = "joint"
    from .plant import arm_spec

    context = ControllerContext(
        joints=protocol.controlled_joints,
        muscles=engine.muscle_names or tuple(engine.arm.muscle_names),
        sample_time=1.0 / c.rate_hz,
        command_kind=kind,
        nominal=arm_spec(protocol.model, protocol.model.initial_posture.radians()),
        muscle_model=protocol.model.muscle_model,
        extras={"free_joints": engine.joint_names, "timestep": engine.timestep,
                "locked_joints": dict(engine.arm.spec.locked_joints)},
    )
    return cls(params, context)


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
            self.voluntary = protocol.voluntary.build(protocol, engine, t)


def run_protocol(protocol: Protocol, progress: Callable[[float], None] | None = None,
                 twin: bool = True) -> RunResult:
    """Simulate ``protocol``; returns the recorded time series, metrics and run info.

    With ``twin`` and a tremor protocol under FES, the same protocol without FES (same seed,
    same tremor) runs too, so the tremor reduction is reported by one command.
    """
    wall0 = time.perf_counter()
    engine, arm = build_engine(protocol)
    sim = protocol.simulation
    h = engine.timestep
    nsteps = sim.steps
    t = np.arange(nsteps + 1) * h
    rng = np.random.default_rng(sim.seed)
    joints = protocol.controlled_joints
    muscles = engine.muscle_names
    nm = len(muscles)

    controller = make_controller(protocol, engine)
    ctrl_kind = controller.context.command_kind
    observes_full = controller.observes == OBSERVES_FULL_STATE or protocol.controller.observes == OBSERVES_FULL_STATE
    every = int(round(controller.context.sample_time / h))
    r, rd, rdd = reference_arrays(protocol, joints, t)
    pos, neg = mapping_matrices(protocol, joints, muscles)
    drives = _Drives(protocol, engine, t, rng)
    sensor = AngleSensor(protocol.sensors, len(joints), h, nsteps, protocol.controller.rate_hz, rng)

    # Initial state.
    posture = protocol.model.initial_posture
    q0 = posture.radians()
    qd0 = posture.speeds_radians()
    init = protocol.model.initial_activation
    u0 = np.clip(drives.baseline + drives.tremor[0], 0.0, 1.0)
    open_loop_cmd = None
    if hasattr(controller, "precompute"):
        open_loop_cmd = controller.precompute(t)
        if ctrl_kind == "muscle":
            u0 = np.clip(u0 + open_loop_cmd[0], 0.0, 1.0)
        if drives.voluntary is None:
            every = max(nsteps, 1)  # nothing feeds back: one compiled call for the whole run
    if isinstance(init, str):
        a0 = u0.copy()
    elif isinstance(init, Mapping):
        a0 = np.array([float(init.get(m, u0[i])) for i, m in enumerate(muscles)])
    else:
        a0 = np.full(nm, float(init))
    engine.reset({j: q0.get(j, 0.0) for j in engine.joint_names},
                 {j: qd0.get(j, 0.0) for j in engine.joint_names}, a0 if nm else 0.0)

    loop0 = time.perf_counter()
    jidx = [engine.joint_names.index(j) for j in joints]
    cols = engine.columns
    out = np.empty((nsteps + 1, len(cols)))
    qcol = 1  # q columns start after time
    ncmd = len(controller.command_names)
    cmd_log = np.zeros((nsteps + 1, ncmd))
    fes_log = np.zeros((nsteps + 1, nm))
    vol_log = np.zeros((nsteps + 1, nm))
    req_log = np.zeros((nsteps + 1, nm))
    meas_log = np.zeros((nsteps + 1, len(joints)))
    internals: dict[str, np.ndarray] = {}
    torque_cols = len(engine.motor_names)
    applied_cmd = np.zeros(ncmd)

    def q_true(step: int) -> np.ndarray:
        return out[step, qcol:qcol + len(engine.joint_names)][jidx] if step < k_now else engine.q[jidx]

    class _History:
        def __getitem__(self, step: int) -> np.ndarray:
            return q_true(step)

    history = _History()
    k_now = 0
    first = True
    report_every = max(1, nsteps // 200)
    for k in range(0, nsteps, every):
        k_now = k
        n = min(every, nsteps - k)
        y = sensor.measure(history, k)
        obs_kwargs: dict[str, Any] = {}
        if observes_full:
            obs_kwargs = dict(q_all=engine.q, qdot_all=engine.qdot, activation=engine.activation.copy(),
                              fiber_length=engine.fiber_length.copy(), tendon_force=engine.tendon_force.copy())
        obs = Observation(t=float(t[k]), q=y, applied=applied_cmd.copy(), **obs_kwargs)
        ref = ReferenceSample(r[k], rd[k], rdd[k])
        if first:
            controller.reset(obs, ref)
            first = False
        if open_loop_cmd is not None:
            cmd = open_loop_cmd[k]
        else:
            cmd = np.asarray(controller.compute(obs, ref), dtype=float)
        if ctrl_kind == "joint" and protocol.model.actuation == "muscles":
            v = np.clip(cmd, -1.0, 1.0)
            fes = pos @ np.maximum(v, 0.0) + neg @ np.maximum(-v, 0.0)
            applied_cmd = v
        elif ctrl_kind == "muscle":
            fes = cmd
            applied_cmd = np.clip(cmd, 0.0, 1.0)
        else:
            fes = np.zeros(nm)
            applied_cmd = cmd
        rows = slice(k, k + n + (1 if k + n == nsteps else 0))
        nrows = rows.stop - rows.start
        vol = np.zeros(nm)
        if drives.voluntary is not None:
            vol = drives.voluntary.excitation(k, history, engine)
        if open_loop_cmd is not None and ctrl_kind == "muscle":
            requested = drives.baseline + vol + drives.tremor[rows] + open_loop_cmd[rows]
        else:
            requested = drives.baseline + vol + drives.tremor[rows] + fes
        applied = np.clip(requested, 0.0, 1.0)
        torque = None
        if torque_cols:
            torque = np.repeat(applied_cmd[None, :], nrows, axis=0) + drives.tremor_torque[rows]
        elif drives.tremor_torque.any():
            raise ValueError("torque tremor needs a torque-actuated model")
        engine.advance(applied, n, out, k, torque)
        cmd_log[rows] = applied_cmd if open_loop_cmd is None else open_loop_cmd[rows]
        fes_log[rows] = fes if open_loop_cmd is None else open_loop_cmd[rows]
        vol_log[rows] = vol
        req_log[rows] = requested
        meas_log[rows] = y
        for key, value in controller.internals().items():
            arr = internals.get(key)
            if arr is None:
                arr = internals[key] = np.full(nsteps + 1, np.nan)
            arr[rows] = value
        if progress is not None and (k // every) % report_every == 0:
            progress(k / nsteps)
    loop_wall = time.perf_counter() - loop0
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)

    df = assemble(protocol, engine, controller, out, r, cmd_log, fes_log, vol_log, req_log, drives, meas_log,
                  internals, joints)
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
    result = RunResult(protocol, df, metrics, info)
    if twin and protocol.tremor is not None and protocol.controller.name not in ("none", "open_loop"):
        from .tremor import attach_tremor_comparison

        attach_tremor_comparison(result)
    elif protocol.tremor is not None:
        from .tremor import tremor_metrics

        result.metrics["tremor"] = tremor_metrics(protocol, df, joints, None)
    return result


def assemble(protocol, engine, controller, out, r, cmd_log, fes_log, vol_log, req_log, drives, meas_log,
             internals, joints) -> pd.DataFrame:
    """The run's time series with the documented column names (``docs/outputs.md``)."""
    cols: dict[str, np.ndarray] = {}
    for i, c in enumerate(engine.columns):
        cols[c] = out[:, i]
    t = out[:, 0]
    for j, angle in engine.arm.spec.locked_joints.items():
        cols[f"q.{j}"] = np.full(t.size, angle)
        cols[f"qdot.{j}"] = np.zeros(t.size)
    for i, j in enumerate(joints):
        if j in protocol.reference:
            cols[f"reference.{j}"] = r[:, i]
        cols[f"measured.{j}"] = meas_log[:, i]
    for i, name in enumerate(controller.command_names):
        cols[f"command.{name}"] = cmd_log[:, i]
    for i, m in enumerate(engine.muscle_names):
        cols[f"excitation_fes.{m}"] = fes_log[:, i]
        if protocol.voluntary is not None:
            cols[f"excitation_voluntary.{m}"] = vol_log[:, i]
        if protocol.tremor is not None:
            cols[f"excitation_tremor.{m}"] = drives.tremor[:, i]
        cols[f"excitation_baseline.{m}"] = np.full(t.size, drives.baseline[i])
        cols[f"excitation_requested.{m}"] = req_log[:, i]
        cols[f"excitation_clipped.{m}"] = (np.abs(req_log[:, i] - out[:, engine.columns.index(f'excitation.{m}')]) > 0).astype(np.int8)
    for key, arr in internals.items():
        name = key if key.startswith(TOP_LEVEL_INTERNALS) else f"controller.{controller.name}.{key}"
        cols[name] = arr
    df = pd.DataFrame(cols)
    keep = ["time"] + [c for c in df.columns if c != "time" and any(fnmatch.fnmatchcase(c, p) for p in protocol.outputs.signals)]
    df = df[keep]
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
