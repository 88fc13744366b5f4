"""The musculoskeletal engine: MuJoCo rigid bodies and tendons coupled with Hill muscles.

MuJoCo gives each muscle's MTU length and lengthening speed (its spatial tendon) and turns
the tendon tension back into joint torques through a gear-1 force actuator on the tendon.
The muscles' states (activation, fiber length) live here and advance with the rigid body.

Integration scheme, per physics step ``h`` (state at ``t_k`` consistent at the start):

1. tendon force ``F_k`` from ``(a_k, l_f,k, l_MT(q_k))`` is applied over the step;
2. MuJoCo advances the rigid body (semi-implicit Euler): ``q_k -> q_{k+1}``;
3. activation: exponential step with the excitation held (``muscles.activation``);
4. MuJoCo's position/velocity stage at ``q_{k+1}`` gives ``l_MT,k+1``, ``v_MT,k+1``;
5. fiber length: backward Euler ``l_f,k+1 = l_f,k + h v_f(a_{k+1}, l_f,k+1, l_MT,k+1)``.

The fiber ODE is stiff (time constants down to ~0.1 ms at high tendon force), which is why
explicit Euler is only stable below about 1 ms; backward Euler is L-stable, so the fast
fiber-tendon mode relaxes at any step. The rigid-body coupling is explicit in the force,
stable while ``h`` is small against the tendon-stiffness oscillation period (~10 ms here).
Each step costs one ``mj_step`` (split into ``mj_step1``/``mj_step2``) plus the muscle kernels,
all in one compiled loop (``_advance``) with no Python between steps.

Divergence (non-finite or physically impossible states) stops the run with
``SimulationDiverged`` naming the time and the offending state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import mujoco
import numba
import numpy as np

from arm_models.arm26 import CompiledArm
from muscles import MuscleModel
from muscles import kernels as mk
from muscles.activation import activation_step
from muscles.properties import P_MAX_ISOMETRIC_FORCE, P_OPTIMAL_FIBER_LENGTH

from .mujoco_ffi import mj_step1, mj_step2

import os as _os

import muscles as _muscles
from muscles._jit import invalidate_stale_caches

_HERE = _os.path.dirname(_os.path.abspath(__file__))
invalidate_stale_caches([_HERE], [_HERE, _os.path.dirname(_os.path.abspath(_muscles.__file__))])

# Quantities recorded per muscle, in column order.
MUSCLE_SIGNALS = ("excitation", "activation", "fiber_length", "tendon_force", "mtu_length", "mtu_velocity")

_OK = 0
_BAD_Q = 1
_BAD_QDOT = 2
_BAD_FIBER = 3
_BAD_FORCE = 4


@dataclass(frozen=True)
class DivergenceLimits:
    """Bounds beyond which a state is declared diverged (far outside any human arm's).

    Attributes:
        max_joint_speed: rad/s.
        max_fiber_length_ratio: fiber length / optimal fiber length.
        max_force_ratio: tendon force / max isometric force.
    """

    max_joint_speed: float = 200.0
    max_fiber_length_ratio: float = 5.0
    max_force_ratio: float = 20.0


class SimulationDiverged(RuntimeError):
    """The simulation left the physical range; the message names time and state."""

    def __init__(self, time: float, what: str):
        self.time = time
        self.what = what
        super().__init__(f"simulation diverged at t = {time:.6g} s: {what}")


@numba.njit(cache=True, nogil=True)
def _update_muscles_after_step(kinds, params, a, lf, force, lmt, vmt, ten_len, ten_vel, tendon_ids, u, h):
    for i in range(a.shape[0]):
        a[i] = activation_step(params[i], a[i], u[i], h)
        lmt[i] = ten_len[tendon_ids[i]]
        vmt[i] = ten_vel[tendon_ids[i]]
        lf[i] = mk.fiber_step(kinds[i], params[i], a[i], lf[i], lmt[i], vmt[i], h)
        force[i] = mk.tendon_force(kinds[i], params[i], a[i], lf[i], lmt[i], vmt[i])


@numba.njit(cache=True, nogil=True)
def _check(qpos, qvel, qadr, dadr, params, lf, force, limits):
    for j in range(qadr.shape[0]):
        if not np.isfinite(qpos[qadr[j]]):
            return _BAD_Q, j
        v = qvel[dadr[j]]
        if not np.isfinite(v) or abs(v) > limits[0]:
            return _BAD_QDOT, j
    for i in range(lf.shape[0]):
        lopt = params[i, P_OPTIMAL_FIBER_LENGTH]
        if not np.isfinite(lf[i]) or lf[i] > limits[1] * lopt:
            return _BAD_FIBER, i
        if not np.isfinite(force[i]) or abs(force[i]) > limits[2] * params[i, P_MAX_ISOMETRIC_FORCE]:
            return _BAD_FORCE, i
    return _OK, 0


@numba.njit(cache=True, nogil=True)
def _record(out, row, t, qpos, qvel, qadr, dadr, u, a, lf, force, lmt, vmt, torque):
    nj = qadr.shape[0]
    nm = a.shape[0]
    out[row, 0] = t
    for j in range(nj):
        out[row, 1 + j] = qpos[qadr[j]]
        out[row, 1 + nj + j] = qvel[dadr[j]]
    c = 1 + 2 * nj
    for i in range(nm):
        out[row, c + i] = u[i]
        out[row, c + nm + i] = a[i]
        out[row, c + 2 * nm + i] = lf[i]
        out[row, c + 3 * nm + i] = force[i]
        out[row, c + 4 * nm + i] = lmt[i]
        out[row, c + 5 * nm + i] = vmt[i]
    c += 6 * nm
    for j in range(torque.shape[0]):
        out[row, c + j] = torque[j]


@numba.njit(cache=True, nogil=True)
def _advance(
    m_ptr, d_ptr, qpos, qvel, ctrl, ten_len, ten_vel,
    qadr, dadr, tendon_ids, act_ids, motor_ids,
    kinds, params, a, lf, force, lmt, vmt,
    u, torque, nsteps, h, t0, out, row0, limits, record_every=1,
):
    """Advance ``nsteps`` physics steps; row ``row0 + k`` of ``out`` gets the state at t_k.

    ``u`` (rows >= nsteps) holds the applied excitations, ``torque`` the motor torques. If
    ``u`` has ``nsteps + 1`` rows, the state after the last step is recorded too. With
    ``record_every = n > 1`` only every n-th state is recorded (row ``row0 + k // n``).
    Returns (status, step, index): status 0 when every state stayed finite and in range.
    """
    nm = a.shape[0]
    for k in range(nsteps):
        t = t0 + k * h
        if k % record_every == 0:
            _record(out, row0 + k // record_every, t, qpos, qvel, qadr, dadr, u[k], a, lf, force, lmt, vmt,
                    torque[k])
        for i in range(nm):
            ctrl[act_ids[i]] = -force[i]
        for j in range(motor_ids.shape[0]):
            ctrl[motor_ids[j]] = torque[k, j]
        mj_step2(m_ptr, d_ptr)
        mj_step1(m_ptr, d_ptr)
        _update_muscles_after_step(kinds, params, a, lf, force, lmt, vmt, ten_len, ten_vel, tendon_ids, u[k], h)
        status, index = _check(qpos, qvel, qadr, dadr, params, lf, force, limits)
        if status != _OK:
            return status, k + 1, index
    if u.shape[0] > nsteps and nsteps % record_every == 0:
        _record(out, row0 + nsteps // record_every, t0 + nsteps * h, qpos, qvel, qadr, dadr, u[nsteps], a, lf,
                force, lmt, vmt, torque[min(nsteps, torque.shape[0] - 1)])
    return _OK, nsteps, 0


@numba.njit(cache=True, nogil=True, parallel=True)
def _advance_batch(
    m_ptrs, d_ptrs, qpos, qvel, ctrl, ten_len, ten_vel,
    qadr, dadr, tendon_ids, act_ids, motor_ids,
    kinds, params, a, lf, force, lmt, vmt,
    u, torque, nsteps, h, t0, out, limits, record_every, status,
):
    """``_advance`` for every instance b (in parallel): MjData views come as typed lists."""
    for i in numba.prange(m_ptrs.shape[0]):
        b = np.int64(i)
        code, step, index = _advance(
            m_ptrs[b], d_ptrs[b], qpos[b], qvel[b], ctrl[b], ten_len[b], ten_vel[b],
            qadr, dadr, tendon_ids, act_ids, motor_ids,
            kinds, params[b], a[b], lf[b], force[b], lmt[b], vmt[b],
            u[b], torque[b], nsteps, h, t0, out[b], 0, limits, record_every,
        )
        status[b, 0] = code
        status[b, 1] = step
        status[b, 2] = index


class Engine:
    """One Arm26-like instance: MuJoCo skeleton and tendons, muscle states, a compiled loop.

    Args:
        arm: the compiled arm (``arm_models.arm26.compile_arm``); its timestep is the physics step.
        muscles: the muscle model for the arm's muscles (same names, same order), or ``None``
            for a torque-driven arm (``arm.motor_ids``).
        limits: divergence bounds.
    """

    def __init__(self, arm: CompiledArm, muscles: MuscleModel | None, limits: DivergenceLimits = DivergenceLimits()):
        self.arm = arm
        self.model = arm.model
        self.data = mujoco.MjData(self.model)
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.muscles = muscles
        if muscles is not None:
            if tuple(muscles.names) != tuple(arm.muscle_names):
                raise ValueError(f"muscle model names {muscles.names} differ from the arm's {arm.muscle_names}")
            if muscles.batch_shape:
                raise ValueError("Engine takes one muscle set; use BatchEngine for a batch of instances")
            self._params = np.ascontiguousarray(muscles.params)
            self._kinds = np.full(len(arm.muscle_names), muscles.kind, dtype=np.int64)
            n = len(arm.muscle_names)
        else:
            self._params = np.zeros((0, 32))
            self._kinds = np.zeros(0, dtype=np.int64)
            n = 0
        self.joint_names: tuple[str, ...] = tuple(arm.free_joints)
        self.muscle_names: tuple[str, ...] = tuple(arm.muscle_names) if muscles is not None else ()
        self.motor_names: tuple[str, ...] = tuple(arm.motor_ids)
        self._qadr = np.array([self.model.jnt_qposadr[self.model.joint(j).id] for j in self.joint_names], dtype=np.int64)
        self._dadr = np.array([self.model.jnt_dofadr[self.model.joint(j).id] for j in self.joint_names], dtype=np.int64)
        self._tendons = np.asarray(arm.tendon_ids, dtype=np.int64)[:n]
        self._acts = np.asarray(arm.actuator_ids, dtype=np.int64)[:n]
        self._motors = np.array([arm.motor_ids[j] for j in self.motor_names], dtype=np.int64)
        self._limits = np.array([limits.max_joint_speed, limits.max_fiber_length_ratio, limits.max_force_ratio])
        self.activation = np.zeros(n)
        self.fiber_length = np.zeros(n)
        self.tendon_force = np.zeros(n)
        self.mtu_length = np.zeros(n)
        self.mtu_velocity = np.zeros(n)
        self.time = 0.0
        self.columns: tuple[str, ...] = (
            ("time",)
            + tuple(f"q.{j}" for j in self.joint_names)
            + tuple(f"qdot.{j}" for j in self.joint_names)
            + tuple(f"{s}.{m}" for s in MUSCLE_SIGNALS for m in self.muscle_names)
            + tuple(f"torque.{j}" for j in self.motor_names)
        )
        self._ready = False

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def q(self) -> np.ndarray:
        """Angles of the free joints (rad)."""
        return self.data.qpos[self._qadr].copy()

    @property
    def qdot(self) -> np.ndarray:
        return self.data.qvel[self._dadr].copy()

    def reset(
        self,
        q: Mapping[str, float] | Sequence[float] | None = None,
        qdot: Mapping[str, float] | Sequence[float] | None = None,
        activation: Sequence[float] | float = 0.05,
    ) -> None:
        """Set the posture, speeds and activations; fibers start at static equilibrium.

        The equilibrium uses the MTU velocity at the initial speeds (OpenSim's
        ``equilibrateMuscles``); with zero speeds it is the static equilibrium.
        """
        mujoco.mj_resetData(self.model, self.data)
        for values, adr, label in ((q, self._qadr, "q"), (qdot, self._dadr, "qdot")):
            if values is None:
                continue
            vec = self._joint_vector(values, label)
            (self.data.qpos if label == "q" else self.data.qvel)[adr] = vec
        mujoco.mj_step1(self.model, self.data)
        n = len(self.muscle_names)
        a = np.broadcast_to(np.asarray(activation, dtype=float), (n,)).copy()
        if np.any((a < 0) | (a > 1)):
            raise ValueError(f"initial activations must be in [0, 1], got {a}")
        self.activation[:] = a
        self.mtu_length[:] = self.data.ten_length[self._tendons]
        self.mtu_velocity[:] = self.data.ten_velocity[self._tendons]
        if n:
            eq = self.muscles.equilibrium(a, self.mtu_length, self.mtu_velocity)
            self.fiber_length[:] = eq.fiber_length
            self.tendon_force[:] = eq.tendon_force
        self.time = 0.0
        self.data.time = 0.0
        self._ready = True
        # Load (or compile) the stepping kernel now, so that timing the run measures stepping.
        self.advance(np.zeros((0, n)), 0, np.empty((0, len(self.columns))))

    def _joint_vector(self, values: Mapping[str, float] | Sequence[float], label: str) -> np.ndarray:
        if isinstance(values, Mapping):
            unknown = sorted(set(values) - set(self.arm.joint_names))
            if unknown:
                raise ValueError(f"{label}: unknown joint(s) {unknown}; joints: {', '.join(self.arm.joint_names)}")
            return np.array([float(values.get(j, 0.0)) for j in self.joint_names])
        vec = np.asarray(values, dtype=float)
        if vec.shape != (len(self.joint_names),):
            raise ValueError(f"{label}: expected {len(self.joint_names)} values for {self.joint_names}, got {vec.shape}")
        return vec

    def advance(
        self,
        excitation: np.ndarray,
        nsteps: int,
        out: np.ndarray,
        row: int = 0,
        torque: np.ndarray | None = None,
    ) -> int:
        """Run ``nsteps`` steps with excitations ``excitation`` (rows >= nsteps, already in [0, 1]).

        Rows ``row .. row+nsteps-1`` of ``out`` receive the state at the start of each step
        (``self.columns``); one more row when ``excitation`` has ``nsteps + 1`` rows. Returns
        the number of rows written. Raises ``SimulationDiverged``.
        """
        if not self._ready:
            raise RuntimeError("call reset() before advance()")
        u = np.ascontiguousarray(excitation, dtype=np.float64).reshape(-1, len(self.muscle_names))
        if torque is None:
            tq = np.zeros((max(nsteps, 1), len(self.motor_names)))
        else:
            tq = np.ascontiguousarray(torque, dtype=np.float64).reshape(-1, len(self.motor_names))
        d = self.data
        status, steps, index = _advance(
            self.model._address, d._address, d.qpos, d.qvel, d.ctrl, d.ten_length, d.ten_velocity,
            self._qadr, self._dadr, self._tendons, self._acts, self._motors,
            self._kinds, self._params, self.activation, self.fiber_length, self.tendon_force,
            self.mtu_length, self.mtu_velocity,
            u, tq, nsteps, self.timestep, self.time, out, row, self._limits,
        )
        self.time += steps * self.timestep
        self.data.time = self.time
        if status != 0:
            raise SimulationDiverged(self.time, self._describe(status, index))
        return nsteps + (1 if u.shape[0] > nsteps else 0)

    def _describe(self, status: int, index: int) -> str:
        if status in (_BAD_Q, _BAD_QDOT):
            j = self.joint_names[index]
            value = self.data.qpos[self._qadr[index]] if status == _BAD_Q else self.data.qvel[self._dadr[index]]
            what = f"q.{j}" if status == _BAD_Q else f"qdot.{j}"
            bound = "" if status == _BAD_Q else f" (limit {self._limits[0]:g} rad/s)"
            return f"{what} = {value:.6g}{bound}"
        m = self.muscle_names[index]
        if status == _BAD_FIBER:
            return (f"fiber_length.{m} = {self.fiber_length[index]:.6g} m "
                    f"(limit {self._limits[1]:g} x optimal fiber length)")
        return (f"tendon_force.{m} = {self.tendon_force[index]:.6g} N "
                f"(limit {self._limits[2]:g} x max isometric force)")

    def run(self, excitation: np.ndarray, torque: np.ndarray | None = None) -> np.ndarray:
        """Open-loop run: ``excitation`` has one row per recorded sample (N+1 rows for N steps).

        Returns the recorded array (N+1, len(columns)); excitations must be in [0, 1].
        """
        u = np.ascontiguousarray(excitation, dtype=np.float64)
        nsteps = u.shape[0] - 1
        out = np.empty((nsteps + 1, len(self.columns)))
        self.advance(u, nsteps, out, 0, torque)
        return out


class BatchEngine:
    """Many instances of one arm structure, stepped together on all cores.

    Each instance has its own compiled model (bodies may be perturbed: specs edited before
    compiling; instances with equal specs share one ``MjModel``, which MuJoCo only reads while
    stepping), its own ``MjData`` and muscle properties (a batch ``MuscleModel``). One compiled
    call advances every instance over the whole excitation sequence, in parallel (numba
    ``prange``, one thread per core).

    Args:
        arms: one compiled arm per instance (same joints, muscles and actuators).
        muscles: a batch muscle model with ``batch_shape == (len(arms),)``.
    """

    def __init__(self, arms: Sequence[CompiledArm], muscles: MuscleModel,
                 limits: DivergenceLimits = DivergenceLimits()):
        if muscles.batch_shape != (len(arms),):
            raise ValueError(f"muscle batch shape {muscles.batch_shape} does not match {len(arms)} arms")
        self.single = [Engine(arm, _instance(muscles, b), limits) for b, arm in enumerate(arms)]
        first = self.single[0]
        for e in self.single[1:]:
            if e.columns != first.columns or e.timestep != first.timestep:
                raise ValueError("every instance of a batch needs the same joints, muscles and timestep")
        self.columns = first.columns
        self._limits = first._limits

    @property
    def size(self) -> int:
        return len(self.single)

    def reset(self, q, qdot=None, activation: Sequence[float] | float = 0.05) -> None:
        for e in self.single:
            e.reset(q, qdot, activation)

    def run(self, excitation: np.ndarray, record_every: int = 1) -> np.ndarray:
        """Open-loop run of every instance: ``excitation`` (N+1, M) or (B, N+1, M) in [0, 1].

        Returns the recorded states, shape (B, N // record_every + 1, len(columns)). Raises
        ``SimulationDiverged`` for the first diverged instance (the others completed).
        """
        B = self.size
        u = np.asarray(excitation, dtype=np.float64)
        if u.ndim == 2:
            u = np.broadcast_to(u, (B,) + u.shape)
        u = np.ascontiguousarray(u)
        nsteps = u.shape[1] - 1
        rows = nsteps // record_every + 1
        out = np.empty((B, rows, len(self.columns)))
        f = self.single[0]
        L = numba.typed.List
        datas = [e.data for e in self.single]
        status = np.zeros((B, 3), dtype=np.int64)
        torque = np.zeros((B, max(nsteps, 1), len(f.motor_names)))
        _advance_batch(
            np.array([e.model._address for e in self.single], dtype=np.int64),
            np.array([d._address for d in datas], dtype=np.int64),
            L([d.qpos for d in datas]), L([d.qvel for d in datas]), L([d.ctrl for d in datas]),
            L([d.ten_length for d in datas]), L([d.ten_velocity for d in datas]),
            f._qadr, f._dadr, f._tendons, f._acts, f._motors, f._kinds,
            np.ascontiguousarray(np.stack([e._params for e in self.single])),
            L([e.activation for e in self.single]), L([e.fiber_length for e in self.single]),
            L([e.tendon_force for e in self.single]), L([e.mtu_length for e in self.single]),
            L([e.mtu_velocity for e in self.single]),
            u, torque, nsteps, f.timestep, 0.0, out, self._limits, record_every, status,
        )
        for b, e in enumerate(self.single):
            e.time = status[b, 1] * e.timestep
            e.data.time = e.time
        bad = np.flatnonzero(status[:, 0] != _OK)
        if bad.size:
            b = int(bad[0])
            e = self.single[b]
            raise SimulationDiverged(e.time, f"instance {b}: " + e._describe(int(status[b, 0]), int(status[b, 2])))
        return out


def _instance(muscles: MuscleModel, b: int) -> MuscleModel:
    """Instance ``b`` of a batch muscle model, as a single model."""
    return type(muscles)(list(muscles.properties[b]))
