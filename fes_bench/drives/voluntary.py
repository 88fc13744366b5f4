"""The patient's own drive (the ``voluntary`` block): what the arm does without FES.

Modes:

* ``co_contraction``: a constant excitation ``level`` on the listed muscles;
* ``hold_posture``: the excitations that hold the target posture against gravity, from static
  optimisation with the plant's own muscle model (minimum sum of squared activations subject to
  the muscles' joint moments balancing gravity at zero velocity), computed along the target
  trajectory and interpolated (feed-forward), plus ``level``;
* ``feedforward``: a given excitation pattern per muscle (signals), plus ``level``.

Optionally a slow voluntary ``posture_loop``: a low-gain PD on the angle error with a neural
delay (~100 ms) standing in for the patient's own postural control; its signed output goes to
the agonist/antagonist groups like an FES joint command.

One period's excitation is ``voluntary_kernel`` (numba) over the drive's arrays (the loop's
filtered derivative and previous sample live in small state arrays), called by
``VoluntaryDrive.excitation`` and by the runner's compiled loops
(``fes_bench.run.compiled_loops``), so both paths give the same excitations bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from muscles.jit import kernel

from fes_bench.protocol.voluntary import DEFAULT_LOOP_MAPPING, VoluntaryConfig

from fes_bench.plant.engine import Engine
from fes_bench.protocol.spec import Protocol


#: ``voluntary_kernel``'s constants, in ``blob``: kp, kd, derivative filter time, physics step.
_B_KP, _B_KD, _B_TF, _B_H = range(4)
#: Its integers, in ``ints``: has a posture loop (0/1), the loop's delay (physics steps).
_I_LOOP, _I_DELAY = range(2)


@kernel
def voluntary_kernel(k, src, y, feedforward, targets, pos, neg, ints, blob, prev_k, y_prev, dy):
    """The voluntary excitation for the period starting at physics step ``k`` (a new array).

    ``feedforward[k]``, plus with a posture loop (``ints[0]``) the PD on the true angles ``y``
    of step ``src`` (``k`` minus the delay): the derivative of ``y`` since the previous call
    (``prev_k[0]``, ``y_prev``; ``prev_k[0] < 0`` before the first) low-passed into ``dy`` (both
    updated in place), ``v = clip(kp (targets[src] - y) - kd dy, -1, 1)`` split to the muscles
    as ``u = ff + pos max(v, 0) + neg max(-v, 0)`` (``pos``/``neg`` (muscles, joints)).
    """
    nm = feedforward.shape[1]
    u = feedforward[k].copy()
    if ints[_I_LOOP] == 0:
        return u
    nj = y.shape[0]
    h, tf = blob[_B_H], blob[_B_TF]
    if prev_k[0] < 0:
        prev_k[0] = k
        for j in range(nj):
            y_prev[j] = y[j]
    k0 = prev_k[0]
    if k > k0:
        dt = (k - k0) * h
        alpha = dt / (tf + dt) if tf > 0 else 1.0
        for j in range(nj):
            raw = (y[j] - y_prev[j]) / dt
            dy[j] = dy[j] + alpha * (raw - dy[j])
    prev_k[0] = k
    for j in range(nj):
        y_prev[j] = y[j]
    kp, kd = blob[_B_KP], blob[_B_KD]
    vp = np.empty(nj)
    vn = np.empty(nj)
    for j in range(nj):
        v = kp * (targets[src, j] - y[j]) - kd * dy[j]
        # np.clip: NaN stays NaN
        if v < -1.0:
            v = -1.0
        if v > 1.0:
            v = 1.0
        vp[j] = v if v > 0.0 else 0.0
        vn[j] = -v if -v > 0.0 else 0.0
    for i in range(nm):
        a = 0.0
        b = 0.0
        for j in range(nj):
            a += pos[i, j] * vp[j]
            b += neg[i, j] * vn[j]
        u[i] = u[i] + a + b
    return u


def voluntary_arguments(drive: "VoluntaryDrive | None", n_muscles: int, n_joints: int) -> tuple:
    """The compiled loops' voluntary arguments: ``(has drive, feedforward, targets, pos, neg, ints,
    blob, prev_k, y_prev, dy)``; without a drive, empty arrays of the same types."""
    if drive is not None:
        return (True, drive.feedforward, drive.targets, drive.pos, drive.neg, drive.ints, drive.blob,
                drive.prev_k, drive.y_prev, drive._dy)
    return (False, np.zeros((0, n_muscles)), np.zeros((0, n_joints)), np.zeros((n_muscles, n_joints)),
            np.zeros((n_muscles, n_joints)), np.zeros(2, dtype=np.int64), np.zeros(4), np.full(1, -1, dtype=np.int64),
            np.zeros(n_joints), np.zeros(n_joints))


class VoluntaryDrive:
    """The voluntary excitation per controller period (feed-forward table + delayed PD loop)."""

    def __init__(self, cfg: VoluntaryConfig, protocol: Protocol, engine: Engine, t: np.ndarray):
        self.cfg = cfg
        muscles = engine.muscle_names
        n = len(muscles)
        h = engine.timestep
        joints = engine.joint_names
        posture = protocol.model.initial_posture.radians()
        targets = np.zeros((t.size, len(joints)))
        for i, j in enumerate(joints):
            if cfg.target and j in cfg.target:
                targets[:, i] = cfg.target_radians(j, t)
            else:
                targets[:, i] = posture.get(j, 0.0)
        self.targets = targets
        ff = np.zeros((t.size, n))
        level = np.zeros(n)
        for i, m in enumerate(muscles):
            if not cfg.muscles or m in cfg.muscles:
                level[i] = cfg.level
        if cfg.mode == "hold_posture":
            step = max(1, int(round(1.0 / cfg.hold_samples_hz / h)))
            ks = np.unique(np.r_[np.arange(0, t.size, step), t.size - 1])
            geometry = _Geometry(engine)
            cache: dict[bytes, np.ndarray] = {}
            rows = []
            for k in ks:  # a held posture is solved once, not at every sample
                key = targets[k].tobytes()
                if key not in cache:
                    cache[key] = hold_excitations(engine, targets[k], geometry)
                rows.append(cache[key])
            samples = np.array(rows)
            for i in range(n):
                ff[:, i] = np.interp(np.arange(t.size), ks, samples[:, i])
        elif cfg.mode == "feedforward":
            for i, m in enumerate(muscles):
                if m in cfg.pattern:
                    ff[:, i] = cfg.pattern[m].evaluate(t)[0]
        self.feedforward = ff + level
        self.loop = cfg.posture_loop
        # the loop's state (voluntary_kernel): filtered derivative, previous call's step and angles
        self._dy = np.zeros(len(joints))
        self.prev_k = np.full(1, -1, dtype=np.int64)
        self.y_prev = np.zeros(len(joints))
        self.pos = np.zeros((n, len(joints)))
        self.neg = np.zeros((n, len(joints)))
        self.ints = np.zeros(2, dtype=np.int64)
        self.blob = np.zeros(4)
        if self.loop is not None:
            mapping = dict(DEFAULT_LOOP_MAPPING)
            mapping.update(self.loop.mapping)
            self.pos = np.zeros((n, len(joints)))
            self.neg = np.zeros((n, len(joints)))
            for c, j in enumerate(joints):
                mp = mapping.get(j)
                if mp is None:
                    continue
                for m in mp.agonists:
                    if m in muscles:
                        self.pos[muscles.index(m), c] = 1.0
                for m in mp.antagonists:
                    if m in muscles:
                        self.neg[muscles.index(m), c] = 1.0
            self.delay_steps = int(round(self.loop.delay / h))
            self.h = h
            self.ints[:] = (1, self.delay_steps)
            self.blob[:] = (self.loop.kp, self.loop.kd, self.loop.derivative_filter_time, h)
        self.jidx = list(range(len(joints)))

    def excitation(self, k: int, history: Any, engine: Engine) -> np.ndarray:
        """The voluntary excitation to hold over the period starting at physics step ``k``."""
        if self.loop is None:
            return self.feedforward[k].copy()
        src = max(0, k - self.delay_steps)
        y = np.array(history.all_joints(src) if hasattr(history, "all_joints") else engine.q, dtype=np.float64)
        return voluntary_kernel(k, src, y, self.feedforward, self.targets, self.pos, self.neg, self.ints, self.blob,
                                self.prev_k, self.y_prev, self._dy)


class _Geometry:
    """The plant's gravity and moment-arm evaluators, built once for many postures."""

    def __init__(self, engine: Engine):
        import mujoco

        from arm_models.arm26 import MomentArms

        self.data = mujoco.MjData(engine.model)
        self.moment_arms = MomentArms(engine.arm.spec)


def hold_excitations(engine: Engine, q: np.ndarray, geometry: _Geometry | None = None) -> np.ndarray:
    """Minimum-effort activations holding posture ``q`` (free joints, rad) against gravity.

    Static optimisation: minimise sum a_i^2 subject to sum_i r_ij F_i(a_i) = G_j(q) for every
    free joint j, ``a`` in [minimum activation, 1], with F_i the static-equilibrium tendon force
    of the plant's own muscle model at the posture's MTU lengths and r_ij the moment arms (MuJoCo
    tendon Jacobian). At steady state excitation equals activation. Raises ``ValueError`` when no
    activation pattern can hold the posture.
    """
    from scipy import optimize  # here, not at import: loading a protocol never needs it
    import mujoco

    from arm_models.arm26 import ARM26_JOINTS

    geometry = geometry or _Geometry(engine)
    m = engine.model
    d = geometry.data
    d.qpos[engine._qadr] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    gravity = d.qfrc_bias[engine._dadr].copy()  # generalized force the muscles must supply
    full = np.array([engine.arm.spec.locked_joints.get(j, 0.0) for j in ARM26_JOINTS])
    for i, j in enumerate(engine.joint_names):
        full[ARM26_JOINTS.index(j)] = q[i]
    lengths, arms = geometry.moment_arms.at(full)
    lmt = lengths.copy()
    r = arms[:, [ARM26_JOINTS.index(j) for j in engine.joint_names]].copy()  # (M, J), OpenSim sign
    muscles = engine.muscles
    amin = muscles.params[:, 7]

    def forces(a: np.ndarray) -> np.ndarray:
        return muscles.equilibrium(a, lmt).tendon_force

    def residual(a: np.ndarray) -> np.ndarray:
        return (r.T @ forces(a) - gravity) / 10.0  # N m scaled to ~1

    # SLSQP's line search can stall ("Positive directional derivative for linesearch") at a posture
    # the muscles can hold: its default finite-difference step (1.5e-8) differences equilibrium
    # forces solved to 1e-8 F0, so the constraint Jacobian is noise. The first attempt stays as it
    # always was (shipped results unchanged); a failed one is retried with the Jacobian by central
    # differences of 1e-4 (each force depends on its own muscle's activation only: a diagonal),
    # from several uniform starts. Only when every attempt fails is the posture refused.
    def jacobian(a: np.ndarray) -> np.ndarray:
        h = 1e-4
        lo, hi = np.maximum(a - h, amin), np.minimum(a + h, 1.0)
        slope = (forces(hi) - forces(lo)) / np.maximum(hi - lo, 1e-12)
        return (r.T * slope) / 10.0

    attempts = [(0.1, None), (0.1, jacobian), (0.3, jacobian), (0.05, jacobian), (0.5, jacobian)]
    for start, jac in attempts:
        constraint = {"type": "eq", "fun": residual} if jac is None else {"type": "eq", "fun": residual, "jac": jac}
        res = optimize.minimize(lambda a: float(a @ a), np.full(len(amin), start), jac=lambda a: 2 * a,
                                constraints=[constraint],
                                bounds=list(zip(amin, np.ones_like(amin))), method="SLSQP",
                                options={"ftol": 1e-10, "maxiter": 200})
        if res.success and np.max(np.abs(residual(res.x))) <= 1e-4:
            break
    if not res.success or np.max(np.abs(residual(res.x))) > 1e-4:
        raise ValueError(f"voluntary.hold_posture: no activation pattern holds the posture "
                         f"{np.degrees(q).round(2).tolist()} deg against gravity ({res.message})")
    return np.clip(res.x, 0.0, 1.0)
