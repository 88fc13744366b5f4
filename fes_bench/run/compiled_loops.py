"""The runner's compiled loop over whole controller periods, for every controller kernel.

A controller that offers ``compiled_step`` (see ``CompiledStep``) gets every period after the
first run here, in one numba call (or one per chunk when a progress bar or a live viewer
watches): each period measures the controlled angles (the sensor's ``measure_kernel``, or the
live angles of an ideal sensor), computes the voluntary excitation (``voluntary_kernel``, when
the protocol has a voluntary drive), builds a full-state kernel's observation vector
(``full_observation``), advances the controller's state with its kernel, takes the command at
``command_index``, then the runner's drive combination and physics (``runner.combine_advance``),
the engine clock and the internals' rows -- the operations of the runner's Python loop, in the
same order, so the results are identical bit for bit.

The loop's body is written once (``_periods``), over the arguments as one tuple, and calls the
kernels by name, chosen by an integer. Each controller kernel has its own module-level loop
(``predictor_periods``, ...) that inlines the body with its constant: the other kernels' branches
are pruned before typing, so a run compiles only its own controller's kernel (a cold start of a
predictor run no longer compiles the ASMC chain), and numba caches each loop on disk. A closure
over a kernel would be recompiled in every process instead (the closure's cell, a dispatcher,
pickles differently each time, so the cache key never matches). A new compiled controller adds
its kernel's branch, its loop and its ``LOOPS`` entry; without one, it runs in the Python loop.
"""

from __future__ import annotations

import os as _os
from typing import Callable

import numpy as np

from fes_bench.controllers.arm_canceller import arm_canceller_kernel
from fes_bench.controllers.asmc import asmc_chain_kernel, asmc_torque_kernel
from fes_bench.controllers.base import full_state_layout
from fes_bench.controllers.pid import pid_kernel
from fes_bench.controllers.predictor import predictor_kernel
from fes_bench.drives.voluntary import voluntary_kernel
from fes_bench.plant.engine import S_ACTIVATION, S_FIBER_LENGTH, S_TENDON_FORCE
from fes_bench.plant.engine import state_views as _engine_views
from fes_bench.plant.sensors import measure_kernel, sample_source
from fes_bench.run.kernels import combine_advance, stimulator_input
from fes_bench.stimulation.kernel import stimulator_period
from muscles.jit import inline_kernel, invalidate_stale_caches, kernel

_HERE = _os.path.dirname(_os.path.abspath(__file__))
# The loops inline the voluntary drive's kernel, which ``fes_bench.run.kernels``' fingerprint
# does not cover (its own stamp, and only this module's cache files).
invalidate_stale_caches([_HERE], [_os.path.join(_os.path.dirname(_HERE), "drives"), _os.path.abspath(__file__)],
                        prefix="compiled_loops.", stamp_name="numba-compiled-loops.sha256")


@kernel
def observe(k, qpos, qadr, out, qcols, sensor_ideal, sensor_every, sensor_delay, noise, quantum, has_vol,
            vol_ff, vol_targets, vol_pos, vol_neg, vol_ints, vol_blob, vol_prev_k, vol_y_prev, vol_dy, qadr_all,
            vol_default):
    """The runner's measurement and voluntary excitation at the period starting at physics step
    ``k`` (``Simulation.period``): ``(y, vol)``. A past step's true angles are the recorded rows
    of ``out`` (columns ``qcols``, or ``1 ..`` for every free joint), the current step's the live
    ``qpos``."""
    p = qadr.shape[0]
    y = np.empty(p)
    if sensor_ideal:
        for j in range(p):
            y[j] = qpos[qadr[j]]
    else:
        i, src = sample_source(k, sensor_every, sensor_delay)
        if src < k:
            for j in range(p):
                y[j] = out[src, qcols[j]]
        else:
            for j in range(p):
                y[j] = qpos[qadr[j]]
        measure_kernel(y, noise, i, quantum)
    if not has_vol:
        return y, vol_default
    nj = qadr_all.shape[0]
    src = k - vol_ints[1]
    if src < 0:
        src = 0
    yv = np.empty(nj)
    if vol_ints[0] != 0:
        if src < k:
            for j in range(nj):
                yv[j] = out[src, 1 + j]
        else:
            for j in range(nj):
                yv[j] = qpos[qadr_all[j]]
    vol = voluntary_kernel(k, src, yv, vol_ff, vol_targets, vol_pos, vol_neg, vol_ints, vol_blob, vol_prev_k,
                           vol_y_prev, vol_dy)
    return y, vol


@kernel
def full_observation(y, qpos, qvel, qadr, dadr, muscles, applied, k):
    """The full-state observation vector (``controllers.base.full_state_layout``) at the period
    starting at physics step ``k``, as ``Simulation.period`` builds its ``Observation``: the
    measured angles ``y``, the free joints' live angles and speeds (``qpos``/``qvel`` at ``qadr``/
    ``dadr``), each muscle's activation, fiber length and tendon force (the engine's ``state``
    rows) and the excitation ``applied`` over the step before (the first step's at ``k = 0``)."""
    p, nj, nm = y.shape[0], qadr.shape[0], muscles.shape[1]
    o = full_state_layout(p, nj, nm)
    obs = np.empty(o[7])
    for j in range(p):
        obs[j] = y[j]
    for j in range(nj):
        obs[o[1] + j] = qpos[qadr[j]]
        obs[o[2] + j] = qvel[dadr[j]]
    row = k - 1 if k > 0 else 0
    for i in range(nm):
        obs[o[3] + i] = muscles[S_ACTIVATION, i]
        obs[o[4] + i] = muscles[S_FIBER_LENGTH, i]
        obs[o[5] + i] = muscles[S_TENDON_FORCE, i]
        obs[o[6] + i] = applied[row, i]
    return obs


#: The controller kernels ``_periods`` runs, by its first argument.
KERNEL_PREDICTOR, KERNEL_PID, KERNEL_ARM_CANCELLER, KERNEL_ASMC, KERNEL_ASMC_TORQUE = 0, 1, 2, 3, 4


@inline_kernel
def _periods(which, args):
    """Periods ``k0, k0 + every, ... < k1`` of a run whose controller kernel is ``which``, the
    arguments ``args`` the tuple ``(k0, k1, every, nsteps, cstate, ..., stimulated)`` unpacked
    below (``KERNEL_PREDICTOR``: ``predictor_kernel``, ``KERNEL_PID``: ``pid_kernel``,
    ``KERNEL_ARM_CANCELLER``: ``arm_canceller_kernel``, ``KERNEL_ASMC``: ``asmc_chain_kernel``,
    ``KERNEL_ASMC_TORQUE``: ``asmc_torque_kernel``; they share ``CompiledStep``'s signature).

    ``full_state`` is the kernel's ``CompiledStep.observes``: true for a full-state kernel, which
    gets ``full_observation`` for the measured angles and the rows of ``r`` are then
    ``(r, rdot, rddot)``. ``command_torque``: the command is the motors' torque (a torque-driven
    arm, ``combine_advance``).

    The sensor's arguments (``qcols``, the controlled joints' angle columns of ``out``, to
    ``quantum``) are ``AngleSensor.kernel_arguments``; the voluntary drive's (``has_vol`` to
    ``vol_dy``) ``voluntary_arguments``, its excitation logged in ``vol_log`` (``vol``, zeros,
    stands in without a drive); ``qadr_all`` the free joints' ``qpos`` addresses.
    Returns ``(status, steps, index, k, t, applied_cmd)``: on a divergence, the period ``k`` that
    diverged and the engine clock before it.
    """
    (k0, k1, every, nsteps, cstate, ints, blob, acc, command_index, internal_index, internal_log, r, full_state,
     applied_cmd, mode, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, addr, idx, params, state, torque,
     tremor_torque, command_torque, h, t, out, limits, meas_log, qadr, qcols, sensor_ideal, sensor_every, sensor_delay,
     noise, quantum, has_vol, vol_ff, vol_targets, vol_pos, vol_neg, vol_ints, vol_blob, vol_prev_k, vol_y_prev, vol_dy,
     qadr_all, vol_log, has_stim, stim, stimulated) = args
    views = _engine_views(addr, idx)
    qpos, qvel, dadr = views[0], views[1], views[6]
    no_stimulation = np.zeros((0, passive.shape[1]))
    for k in range(k0, k1, every):
        n = min(every, nsteps - k)
        stop = k + n + 1 if k + n == nsteps else k + n
        y, vol_k = observe(k, qpos, qadr, out, qcols, sensor_ideal, sensor_every, sensor_delay, noise, quantum,
                           has_vol, vol_ff, vol_targets, vol_pos, vol_neg, vol_ints, vol_blob, vol_prev_k, vol_y_prev,
                           vol_dy, qadr_all, vol)
        if has_vol:
            for row in range(k, stop):
                vol_log[row, :] = vol_k
        # Flags as run-time bools (``bool(...)``), not literals: the kernels are also called from
        # Python (the first period, ``combine_advance`` from the Python loop), where a flag is a
        # plain bool, and a literal would compile each of them a second time (cold start).
        obs = full_observation(y, qpos, qvel, qadr_all, dadr, state, applied, k) if full_state else y
        if which == KERNEL_PREDICTOR:
            predictor_kernel(cstate, obs, applied_cmd, r[k], bool(True), ints, blob, acc)
        elif which == KERNEL_PID:
            pid_kernel(cstate, obs, applied_cmd, r[k], bool(True), ints, blob, acc)
        elif which == KERNEL_ARM_CANCELLER:
            arm_canceller_kernel(cstate, obs, applied_cmd, r[k], bool(True), ints, blob, acc)
        elif which == KERNEL_ASMC:
            asmc_chain_kernel(cstate, obs, applied_cmd, r[k], bool(True), ints, blob, acc)
        else:
            asmc_torque_kernel(cstate, obs, applied_cmd, r[k], bool(True), ints, blob, acc)
        cmd = cstate[command_index]
        if has_stim:  # the stimulator's period (Simulation.period's order: after the command)
            stimulator_period(k, n, stop, stimulator_input(mode, cmd, pos, neg), *stim)
        status, steps, index, applied_cmd = combine_advance(
            mode, cmd, pos, neg, passive, vol_k, requested, applied, cmd_log, fes_log, k, stop, n,
            addr, idx, params, state, torque, tremor_torque, command_torque, h, t, out, limits, y, meas_log,
            stimulated if has_stim else no_stimulation)
        if status != 0:
            return status, steps, index, k, t, applied_cmd
        t += steps * h
        for c in range(internal_index.shape[0]):
            v = cstate[internal_index[c]]
            for row in range(k, stop):
                internal_log[row, c] = v
    return 0, 0, 0, k1, t, applied_cmd


@kernel
def predictor_periods(args):
    """``_periods`` of ``predictor_kernel``."""
    return _periods(KERNEL_PREDICTOR, args)


@kernel
def pid_periods(args):
    """``_periods`` of ``pid_kernel``."""
    return _periods(KERNEL_PID, args)


@kernel
def arm_canceller_periods(args):
    """``_periods`` of ``arm_canceller_kernel``."""
    return _periods(KERNEL_ARM_CANCELLER, args)


@kernel
def asmc_periods(args):
    """``_periods`` of ``asmc_chain_kernel``."""
    return _periods(KERNEL_ASMC, args)


@kernel
def asmc_torque_periods(args):
    """``_periods`` of ``asmc_torque_kernel``."""
    return _periods(KERNEL_ASMC_TORQUE, args)


def _packed(loop: Callable) -> Callable:
    """``loop`` called with its arguments as the runner passes them, one by one."""
    return lambda *args: loop(args)


#: Controller kernel -> its compiled loop.
LOOPS: dict[Callable, Callable] = {predictor_kernel: _packed(predictor_periods),
                                   pid_kernel: _packed(pid_periods),
                                   arm_canceller_kernel: _packed(arm_canceller_periods),
                                   asmc_chain_kernel: _packed(asmc_periods),
                                   asmc_torque_kernel: _packed(asmc_torque_periods)}


def compiled_loop(kernel: Callable) -> Callable | None:
    """The compiled loop for a controller kernel, or ``None`` (the runner's Python loop)."""
    return LOOPS.get(kernel)
