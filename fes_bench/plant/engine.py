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
all in one compiled loop (``advance_steps``) with no Python between steps.

Divergence (non-finite or physically impossible states) stops the run with
``SimulationDiverged`` naming the time and the offending state.
"""

from __future__ import annotations

import os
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

from fes_bench.errors import SimulationDiverged
from fes_bench.plant.mujoco_ffi import as_float_pointer, mj_step1, mj_step2

import os as _os

import muscles as _muscles
from muscles.jit import invalidate_stale_caches, kernel

_HERE = _os.path.dirname(_os.path.abspath(__file__))
# The compiled kernels of this package inline the muscle kernels (numba checks only its own file).
invalidate_stale_caches([_HERE], [_os.path.dirname(_os.path.abspath(_muscles.__file__)), _HERE])

# Quantities recorded per muscle, in column order.
MUSCLE_SIGNALS = ("excitation", "activation", "fiber_length", "tendon_force", "mtu_length", "mtu_velocity")

_OK = 0
_BAD_Q = 1
_BAD_QDOT = 2
_BAD_FIBER = 3
_BAD_FORCE = 4



#: Environment variable that poisons recording buffers with NaN (``FES_BENCH_DEBUG=1``), so that a
#: row the simulation never wrote cannot pass for data (issue 15: no uninitialised rows).
DEBUG_ENV = "FES_BENCH_DEBUG"


def record_buffer(shape: tuple[int, ...]) -> np.ndarray:
    """A float64 buffer for recorded samples: ``np.empty`` normally (every row is written before
    it is read), filled with NaN when ``FES_BENCH_DEBUG`` is set to anything but ``0``/empty."""
    if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
        return np.full(shape, np.nan)
    return np.empty(shape)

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


# Layout of the int64 ``idx`` vector handed to the kernels: a header of sizes, then index lists.
_H_NJ, _H_NM, _H_NMOT, _H_NQ, _H_NV, _H_NU, _H_NTEN = range(7)
_H_SIZE = 7
# Rows of the float64 ``state`` array (per muscle).
S_ACTIVATION, S_FIBER_LENGTH, S_TENDON_FORCE, S_MTU_LENGTH, S_MTU_VELOCITY, S_STIMULATED = range(6)
#: Rows of the muscle ``state`` array.
N_STATE_ROWS = 6
# Slots of the int64 ``addr`` vector.
_A_MODEL, _A_DATA, _A_QPOS, _A_QVEL, _A_CTRL, _A_TEN_LENGTH, _A_TEN_VELOCITY = range(7)


@kernel
def state_views(addr, idx):
    qpos = numba.carray(as_float_pointer(addr[_A_QPOS]), idx[_H_NQ])
    qvel = numba.carray(as_float_pointer(addr[_A_QVEL]), idx[_H_NV])
    ctrl = numba.carray(as_float_pointer(addr[_A_CTRL]), idx[_H_NU])
    ten_len = numba.carray(as_float_pointer(addr[_A_TEN_LENGTH]), idx[_H_NTEN])
    ten_vel = numba.carray(as_float_pointer(addr[_A_TEN_VELOCITY]), idx[_H_NTEN])
    nj, nm, nmot = idx[_H_NJ], idx[_H_NM], idx[_H_NMOT]
    o = _H_SIZE
    qadr = idx[o:o + nj]
    dadr = idx[o + nj:o + 2 * nj]
    tendon_ids = idx[o + 2 * nj:o + 2 * nj + nm]
    act_ids = idx[o + 2 * nj + nm:o + 2 * nj + 2 * nm]
    motor_ids = idx[o + 2 * nj + 2 * nm:o + 2 * nj + 2 * nm + nmot]
    kinds = idx[o + 2 * nj + 2 * nm + nmot:o + 2 * nj + 3 * nm + nmot]
    return qpos, qvel, ctrl, ten_len, ten_vel, qadr, dadr, tendon_ids, act_ids, motor_ids, kinds


@kernel
def total_activation(neural, stimulated):
    """Activation of a muscle driven by its own neural drive and by FES at once (both in [0, 1]).

    ``a = a_n + a_s - a_n a_s = 1 - (1 - a_n)(1 - a_s)``: the stimulated and the voluntarily
    recruited motor units are taken as independent fractions of the pool, so their union never
    exceeds 1 and either alone gives itself (``a_s = 0`` returns ``a_n`` exactly, bit for bit).
    """
    return neural + stimulated - neural * stimulated


@kernel
def _update_muscles_after_step(kinds, params, state, ten_len, ten_vel, tendon_ids, u, h):
    a = state[S_ACTIVATION]
    s = state[S_STIMULATED]
    lf = state[S_FIBER_LENGTH]
    for i in range(a.shape[0]):
        a[i] = activation_step(params[i], a[i], u[i], h)
        act = total_activation(a[i], s[i])
        lmt = ten_len[tendon_ids[i]]
        vmt = ten_vel[tendon_ids[i]]
        state[S_MTU_LENGTH, i] = lmt
        state[S_MTU_VELOCITY, i] = vmt
        lf[i] = mk.fiber_step(kinds[i], params[i], act, lf[i], lmt, vmt, h)
        state[S_TENDON_FORCE, i] = mk.tendon_force(kinds[i], params[i], act, lf[i], lmt, vmt)


@kernel
def _check(qpos, qvel, qadr, dadr, params, state, limits):
    for j in range(qadr.shape[0]):
        if not np.isfinite(qpos[qadr[j]]):
            return _BAD_Q, j
        v = qvel[dadr[j]]
        if not np.isfinite(v) or abs(v) > limits[0]:
            return _BAD_QDOT, j
    for i in range(state.shape[1]):
        lf = state[S_FIBER_LENGTH, i]
        force = state[S_TENDON_FORCE, i]
        if not np.isfinite(lf) or lf > limits[1] * params[i, P_OPTIMAL_FIBER_LENGTH]:
            return _BAD_FIBER, i
        if not np.isfinite(force) or abs(force) > limits[2] * params[i, P_MAX_ISOMETRIC_FORCE]:
            return _BAD_FORCE, i
    return _OK, 0


@kernel
def _record(out, row, t, qpos, qvel, qadr, dadr, u, state, torque):
    nj = qadr.shape[0]
    nm = state.shape[1]
    out[row, 0] = t
    for j in range(nj):
        out[row, 1 + j] = qpos[qadr[j]]
        out[row, 1 + nj + j] = qvel[dadr[j]]
    c = 1 + 2 * nj
    for i in range(nm):
        out[row, c + i] = u[i]
        out[row, c + nm + i] = total_activation(state[S_ACTIVATION, i], state[S_STIMULATED, i])
        out[row, c + 2 * nm + i] = state[S_FIBER_LENGTH, i]
        out[row, c + 3 * nm + i] = state[S_TENDON_FORCE, i]
        out[row, c + 4 * nm + i] = state[S_MTU_LENGTH, i]
        out[row, c + 5 * nm + i] = state[S_MTU_VELOCITY, i]
    c += 6 * nm
    for j in range(torque.shape[0]):
        out[row, c + j] = torque[j]


@kernel
def advance_steps(addr, idx, params, state, u, stimulated, torque, nsteps, h, t0, out, row0, limits, record_every):
    """Advance ``nsteps`` physics steps; row ``row0 + k`` of ``out`` gets the state at t_k.

    ``addr`` holds the MjModel/MjData addresses and the addresses of the MjData arrays used,
    ``idx`` the sizes and index lists (see ``state_views``), ``state`` the muscle states (rows
    ``S_*``). ``u`` (rows >= nsteps) holds the applied (neural) excitations, ``torque`` the motor
    torques. ``stimulated`` (rows >= nsteps, or none) holds the FES-stimulated activation of each
    muscle per step (``fes_bench.stimulation``), combined with the neural one by
    ``total_activation``; with no rows the stimulated activation stays as it is (0 unless set).
    The recorded ``activation`` is the total. If ``u`` has ``nsteps + 1`` rows, the state after the last step is recorded too.
    With ``record_every = n > 1`` only every n-th state is recorded (row ``row0 + k // n``).
    Returns (status, step, index): status 0 when every state stayed finite and in range.
    """
    qpos, qvel, ctrl, ten_len, ten_vel, qadr, dadr, tendon_ids, act_ids, motor_ids, kinds = state_views(addr, idx)
    m_ptr = addr[_A_MODEL]
    d_ptr = addr[_A_DATA]
    nm = state.shape[1]
    stim = stimulated.shape[0] > 0
    for k in range(nsteps):
        if stim:
            for i in range(nm):
                state[S_STIMULATED, i] = stimulated[k, i]
        if k % record_every == 0:
            _record(out, row0 + k // record_every, t0 + k * h, qpos, qvel, qadr, dadr, u[k], state, torque[k])
        for i in range(nm):
            ctrl[act_ids[i]] = -state[S_TENDON_FORCE, i]
        for j in range(motor_ids.shape[0]):
            ctrl[motor_ids[j]] = torque[k, j]
        mj_step2(m_ptr, d_ptr)
        mj_step1(m_ptr, d_ptr)
        _update_muscles_after_step(kinds, params, state, ten_len, ten_vel, tendon_ids, u[k], h)
        status, index = _check(qpos, qvel, qadr, dadr, params, state, limits)
        if status != _OK:
            return status, k + 1, index
    if u.shape[0] > nsteps and nsteps % record_every == 0:
        if stim and stimulated.shape[0] > nsteps:
            for i in range(nm):
                state[S_STIMULATED, i] = stimulated[nsteps, i]
        _record(out, row0 + nsteps // record_every, t0 + nsteps * h, qpos, qvel, qadr, dadr, u[nsteps], state,
                torque[min(nsteps, torque.shape[0] - 1)])
    return _OK, nsteps, 0


@kernel(parallel=True)
def advance_batch(addr, idx, params, state, u, torque, nsteps, h, t0, out, limits, record_every, status):
    """``advance_steps`` for every instance b in parallel (``addr``, ``params``, ``state`` per instance)."""
    none = np.zeros((0, state.shape[2]))
    for i in numba.prange(addr.shape[0]):
        b = np.int64(i)
        code, step, index = advance_steps(addr[b], idx, params[b], state[b], u[b], none, torque[b], nsteps, h, t0, out[b],
                                     int(0), limits, record_every)  # int(0): not a literal (one specialisation)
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
            kinds = [muscles.kind] * len(arm.muscle_names)
            n = len(arm.muscle_names)
        else:
            self._params = np.zeros((0, 1))
            kinds = []
            n = 0
        m = self.model
        self.joint_names: tuple[str, ...] = tuple(arm.free_joints)
        self.muscle_names: tuple[str, ...] = tuple(arm.muscle_names) if muscles is not None else ()
        self.motor_names: tuple[str, ...] = tuple(arm.motor_ids)
        self._qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in self.joint_names], dtype=np.int64)
        self._dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in self.joint_names], dtype=np.int64)
        self._tendons = np.asarray(arm.tendon_ids, dtype=np.int64)[:n]
        header = [len(self.joint_names), n, len(self.motor_names), m.nq, m.nv, m.nu, m.ntendon]
        self._idx = np.array(
            header + list(self._qadr) + list(self._dadr) + list(self._tendons)
            + list(np.asarray(arm.actuator_ids)[:n]) + [arm.motor_ids[j] for j in self.motor_names] + kinds,
            dtype=np.int64,
        )
        d = self.data
        self._addr = np.array([m._address, d._address] + [a.__array_interface__["data"][0] for a in
                              (d.qpos, d.qvel, d.ctrl, d.ten_length, d.ten_velocity)], dtype=np.int64)
        self._limits = np.array([limits.max_joint_speed, limits.max_fiber_length_ratio, limits.max_force_ratio])
        self._state = np.zeros((N_STATE_ROWS, n))
        self._no_stimulation = np.zeros((0, n))
        self._no_torque = np.zeros((1, len(self.motor_names)))
        self.time = 0.0
        self.columns: tuple[str, ...] = (
            ("time",)
            + tuple(f"q.{j}" for j in self.joint_names)
            + tuple(f"qdot.{j}" for j in self.joint_names)
            + tuple(f"{s}.{m}" for s in MUSCLE_SIGNALS for m in self.muscle_names)
            + tuple(f"torque.{j}" for j in self.motor_names)
        )
        self._ready = False

    # Muscle states (live views: the compiled loop updates them in place).
    @property
    def activation(self) -> np.ndarray:
        return self._state[S_ACTIVATION]

    @property
    def stimulated_activation(self) -> np.ndarray:
        """FES-stimulated activation per muscle (0 without stimulation); the force uses
        ``total_activation(activation, stimulated_activation)``."""
        return self._state[S_STIMULATED]

    @property
    def fiber_length(self) -> np.ndarray:
        return self._state[S_FIBER_LENGTH]

    @property
    def tendon_force(self) -> np.ndarray:
        return self._state[S_TENDON_FORCE]

    @property
    def mtu_length(self) -> np.ndarray:
        return self._state[S_MTU_LENGTH]

    @property
    def mtu_velocity(self) -> np.ndarray:
        return self._state[S_MTU_VELOCITY]

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def q(self) -> np.ndarray:
        """Angles of the free joints (rad)."""
        return self.data.qpos[self._qadr]

    @property
    def qdot(self) -> np.ndarray:
        return self.data.qvel[self._dadr]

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
        self._state[S_STIMULATED] = 0.0
        self.mtu_length[:] = self.data.ten_length[self._tendons]
        self.mtu_velocity[:] = self.data.ten_velocity[self._tendons]
        if n:
            eq = self.muscles.equilibrium(a, self.mtu_length, self.mtu_velocity)
            self.fiber_length[:] = eq.fiber_length
            self.tendon_force[:] = eq.tendon_force
        self.time = 0.0
        self.data.time = 0.0
        self._ready = True
        self._warnings = self._warning_counts()
        self._warnings_total = int(self._warnings.sum())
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

        ``excitation`` is a C-contiguous (rows, n_muscles) float array, ``torque`` likewise
        (rows, n_motors) when the arm has motors. Rows ``row .. row+nsteps-1`` of ``out``
        receive the state at the start of each step (``self.columns``); one more row when
        ``excitation`` has ``nsteps + 1`` rows. Returns the number of rows written. Raises
        ``SimulationDiverged``.
        """
        if not self._ready:
            raise RuntimeError("call reset() before advance()")
        status, steps, index = advance_steps(
            self._addr, self._idx, self._params, self._state, excitation, self._no_stimulation,
            self._no_torque if torque is None else torque, nsteps, self.model.opt.timestep, self.time, out, row,
            self._limits, 1,
        )
        self.time += steps * self.model.opt.timestep
        self.data.time = self.time
        if status != 0:
            raise SimulationDiverged(self.time, self._describe(status, index))
        self.check_warnings()
        return nsteps + (1 if excitation.shape[0] > nsteps else 0)

    def kernel_arguments(self) -> tuple:
        """``(addr, idx, params, state, no_torque, limits)`` for callers that fuse their own
        per-period work with ``advance_steps`` in one compiled call (the runner's fast path); they
        must report back through ``finish_advance``."""
        if not self._ready:
            raise RuntimeError("call reset() before advance()")
        return self._addr, self._idx, self._params, self._state, self._no_torque, self._limits

    def finish_advance(self, steps: int, status: int, index: int) -> None:
        """Account for ``steps`` steps taken by a fused ``advance_steps`` call (raises on divergence)."""
        self.time += steps * self.model.opt.timestep
        self.data.time = self.time
        if status != 0:
            raise SimulationDiverged(self.time, self._describe(status, index))
        self.check_warnings()

    def _warning_counts(self) -> np.ndarray:
        # the struct list's vectorised field (one array; iterating the list costs ~0.2-1 ms a call)
        return np.array(self.data.warning.number, dtype=np.int64)

    def check_warnings(self) -> None:
        """MuJoCo's warnings are divergence: raise ``SimulationDiverged`` naming the first one
        raised since the last check (a non-finite or huge control names its muscle or motor).

        MuJoCo answers a bad state by warning and repairing it (a huge control is zeroed, a bad
        acceleration resets the state), which would otherwise run on silently.
        """
        counts = self.data.warning.number
        if counts.sum() == self._warnings_total:  # the per-period fast path: nothing new
            return
        counts = np.array(counts, dtype=np.int64)
        self._warnings_total = int(counts.sum())
        fired = np.flatnonzero(counts > self._warnings)
        self._warnings = counts
        if fired.size == 0:
            return
        kind = int(fired[0])
        info = int(self.data.warning.lastinfo[kind])
        what = mujoco.mjtWarning(kind).name
        detail = {
            int(mujoco.mjtWarning.mjWARN_BADCTRL): "non-finite or huge control (|ctrl| > 1e10) of actuator "
                                                   f"{self._actuator_name(info)}",
            int(mujoco.mjtWarning.mjWARN_BADQACC): f"non-finite or huge acceleration (DOF {info})",
            int(mujoco.mjtWarning.mjWARN_BADQPOS): f"non-finite or huge position (DOF {info})",
            int(mujoco.mjtWarning.mjWARN_BADQVEL): f"non-finite or huge velocity (DOF {info})",
        }.get(kind, f"info {info}")
        raise SimulationDiverged(self.time, f"MuJoCo warning {what}: {detail}; MuJoCo repaired the state, "
                                            "so the run stops here")

    def _actuator_name(self, index: int) -> str:
        name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, index) if 0 <= index < self.model.nu else None
        kind = "muscle" if name in self.muscle_names else "motor"
        return f"{index} ({kind} {name})" if name else str(index)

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
        out = record_buffer((nsteps + 1, len(self.columns)))
        tq = None if torque is None else np.ascontiguousarray(torque, dtype=np.float64)
        self.advance(u, nsteps, out, 0, tq)
        return out


class BatchEngine:
    """Many instances of one arm structure, stepped together on all cores.

    Each instance has its own compiled model (bodies may be perturbed: specs edited before
    compiling; instances with equal specs may share one ``MjModel``, which MuJoCo only reads
    while stepping), its own ``MjData`` and muscle properties (a batch ``MuscleModel``). One
    compiled call advances every instance over the whole excitation sequence, in parallel
    (numba ``prange``, one thread per core).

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
            if e.columns != first.columns or e.timestep != first.timestep or not np.array_equal(e._idx, first._idx):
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
        out = record_buffer((B, nsteps // record_every + 1, len(self.columns)))
        f = self.single[0]
        status = np.zeros((B, 3), dtype=np.int64)
        torque = np.zeros((B, max(nsteps, 1), len(f.motor_names)))
        addr = np.stack([e._addr for e in self.single])
        params = np.ascontiguousarray(np.stack([e._params for e in self.single]))
        state = np.ascontiguousarray(np.stack([e._state for e in self.single]))
        advance_batch(addr, f._idx, params, state, u, torque, nsteps, f.timestep, 0.0, out, self._limits,
                       record_every, status)
        for b, e in enumerate(self.single):
            e._state[:] = state[b]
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
