"""The runner's compiled loops over whole controller periods, one per controller kernel.

A controller that offers ``compiled_step`` (see ``CompiledStep``) gets every period after the
first run here, in one numba call (or one per chunk when a progress bar or a live viewer
watches): each period reads the controlled angles (ideal sensor), advances the controller's
state with its kernel, takes the command at ``command_index``, then the runner's drive
combination and physics (``runner.combine_advance``), the engine clock and the internals'
rows -- the operations of the runner's Python loop, in the same order, so the results are
identical bit for bit.

Each loop is a module-level function that calls its kernel by name: numba caches such a
function on disk, while a closure over a kernel would be recompiled in every process (the
closure's cell, a dispatcher, pickles differently each time, so the cache key never
matches). A new compiled controller adds its loop to ``LOOPS``; without one, it runs in the
Python loop.
"""

from __future__ import annotations

from typing import Callable

import numba
import numpy as np

from fes_bench.controllers.pid import pid_kernel
from fes_bench.controllers.predictor import predictor_kernel
from fes_bench.plant.engine import state_views as _engine_views
from fes_bench.run.kernels import combine_advance


@numba.njit(cache=True, nogil=True)
def predictor_periods(k0, k1, every, nsteps, cstate, ints, blob, acc, command_index, internal_index, internal_log,
                      r, applied_cmd, mode, pos, neg, passive, vol, requested, applied, cmd_log, fes_log,
                      addr, idx, params, state, torque, tremor_torque, h, t, out, limits, meas_log, qadr):
    """Periods ``k0, k0 + every, ... < k1`` of a predictor-controlled run.

    Returns ``(status, steps, index, k, t, applied_cmd)``: on a divergence, the period ``k`` that
    diverged and the engine clock before it.
    """
    qpos = _engine_views(addr, idx)[0]
    p = qadr.shape[0]
    no_stimulation = np.zeros((0, passive.shape[1]))  # a stimulated run takes the Python loop
    for k in range(k0, k1, every):
        n = min(every, nsteps - k)
        stop = k + n + 1 if k + n == nsteps else k + n
        y = np.empty(p)
        for j in range(p):
            y[j] = qpos[qadr[j]]
        predictor_kernel(cstate, y, applied_cmd, r[k], True, ints, blob, acc)
        cmd = cstate[command_index]
        status, steps, index, applied_cmd = combine_advance(
            mode, cmd, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop, n,
            addr, idx, params, state, torque, tremor_torque, False, h, t, out, limits, y, meas_log, no_stimulation)
        if status != 0:
            return status, steps, index, k, t, applied_cmd
        t += steps * h
        for c in range(internal_index.shape[0]):
            v = cstate[internal_index[c]]
            for row in range(k, stop):
                internal_log[row, c] = v
    return 0, 0, 0, k1, t, applied_cmd


@numba.njit(cache=True, nogil=True)
def pid_periods(k0, k1, every, nsteps, cstate, ints, blob, acc, command_index, internal_index, internal_log,
                r, applied_cmd, mode, pos, neg, passive, vol, requested, applied, cmd_log, fes_log,
                addr, idx, params, state, torque, tremor_torque, h, t, out, limits, meas_log, qadr):
    """Periods ``k0, k0 + every, ... < k1`` of a PID-controlled run (``predictor_periods`` with
    ``pid_kernel``)."""
    qpos = _engine_views(addr, idx)[0]
    p = qadr.shape[0]
    no_stimulation = np.zeros((0, passive.shape[1]))  # a stimulated run takes the Python loop
    for k in range(k0, k1, every):
        n = min(every, nsteps - k)
        stop = k + n + 1 if k + n == nsteps else k + n
        y = np.empty(p)
        for j in range(p):
            y[j] = qpos[qadr[j]]
        pid_kernel(cstate, y, applied_cmd, r[k], True, ints, blob, acc)
        cmd = cstate[command_index]
        status, steps, index, applied_cmd = combine_advance(
            mode, cmd, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop, n,
            addr, idx, params, state, torque, tremor_torque, False, h, t, out, limits, y, meas_log, no_stimulation)
        if status != 0:
            return status, steps, index, k, t, applied_cmd
        t += steps * h
        for c in range(internal_index.shape[0]):
            v = cstate[internal_index[c]]
            for row in range(k, stop):
                internal_log[row, c] = v
    return 0, 0, 0, k1, t, applied_cmd


#: Controller kernel -> its compiled loop.
LOOPS: dict[Callable, Callable] = {predictor_kernel: predictor_periods, pid_kernel: pid_periods}


def compiled_loop(kernel: Callable) -> Callable | None:
    """The compiled loop for a controller kernel, or ``None`` (the runner's Python loop)."""
    return LOOPS.get(kernel)
