"""The runner's per-period kernels: drive combination and the engine's advance, compiled.

``combine`` turns a controller command into FES excitations and the clipped total drive;
``combine_advance`` does that and advances the physics over the period in one numba call.
The Python loop and the compiled loops (``fes_bench.run.compiled_loops``) call the same two
kernels, which is why their results are identical bit for bit.
"""

from __future__ import annotations

import os as _os

import numpy as np

import muscles as _muscles
from fes_bench.plant.engine import advance_steps
from muscles.jit import invalidate_stale_caches, kernel

_HERE = _os.path.dirname(_os.path.abspath(__file__))
_PACKAGE = _os.path.dirname(_HERE)
# These kernels (and the compiled loops beside them) inline the engine's, the muscles' and the
# controllers' kernels; numba re-validates a cache against its own file only.
invalidate_stale_caches([_HERE], [_os.path.dirname(_os.path.abspath(_muscles.__file__)), _HERE,
                                  _os.path.join(_PACKAGE, "plant"), _os.path.join(_PACKAGE, "controllers")])

#: Command modes of ``combine``.
MODE_JOINT, MODE_MUSCLE, MODE_OTHER, MODE_OPEN_LOOP, MODE_CHANNEL = 0, 1, 2, 3, 4


@kernel
def fes_excitation(mode, cmd, pos, neg):
    """(applied command, FES excitation per muscle) of a controller command.

    ``mode`` 0: signed joint commands saturated to [-1, 1], split by the mapping matrices;
    1: per-muscle excitations saturated to [0, 1]; 2: joint torques (no FES term); 3: open loop;
    4: electrode (channel) commands saturated to [0, 1], the stimulator's input, and as each
    muscle's FES excitation (a log) the drive its electrodes give it, ``pos @ c`` with ``pos``
    (muscles, channels) the electrodes' reach.
    """
    nm = pos.shape[0]
    fes = np.zeros(nm)
    if mode == 0:
        applied_cmd = np.minimum(np.maximum(cmd, -1.0), 1.0)
        for i in range(nm):
            acc = 0.0
            for j in range(applied_cmd.shape[0]):
                v = applied_cmd[j]
                acc += pos[i, j] * v if v > 0.0 else -neg[i, j] * v
            fes[i] = acc
    elif mode == 1:
        applied_cmd = np.minimum(np.maximum(cmd, 0.0), 1.0)
        fes[:] = cmd
    elif mode == 4:
        applied_cmd = np.minimum(np.maximum(cmd, 0.0), 1.0)
        for i in range(nm):
            acc = 0.0
            for j in range(applied_cmd.shape[0]):
                acc += pos[i, j] * applied_cmd[j]
            fes[i] = acc
    else:
        applied_cmd = cmd.copy()
    return applied_cmd, fes


@kernel
def stimulator_input(mode, cmd, pos, neg):
    """What the stimulator takes for a controller command: the channel commands (``mode`` 4),
    otherwise the FES excitation per muscle (``fes_excitation``)."""
    applied_cmd, fes = fes_excitation(mode, cmd, pos, neg)
    return applied_cmd if mode == 4 else fes


@kernel
def combine(mode, cmd, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop, stimulated):
    """Command -> FES excitations -> total drive, clipped; logs filled for rows k:stop.

    The FES excitations (``fes_excitation``) join the patient's drives in the neural excitation,
    unless ``stimulated``: a stimulator (``fes_bench.stimulation``) then turns them into pulses and
    a stimulated activation of its own, and the excitation is the patient's drive alone.
    Returns the applied (saturated) command.
    """
    nm = passive.shape[1]
    applied_cmd, fes = fes_excitation(mode, cmd, pos, neg)
    for row in range(k, stop):
        if mode != 3:
            cmd_log[row, :] = applied_cmd
        if mode < 2 or mode == 4:
            fes_log[row, :] = fes
        for i in range(nm):
            x = passive[row, i] + vol[i] if stimulated else passive[row, i] + vol[i] + fes[i]
            requested[row, i] = x
            applied[row, i] = min(max(x, 0.0), 1.0)
    return applied_cmd


@kernel
def combine_advance(mode, cmd, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop, n,
                    addr, idx, params, state, torque, tremor_torque, command_torque, h, t0, out, limits, y, meas_log,
                    stimulated):
    """One controller period: ``combine``, the measurement logged, the motor torques (the
    tremor torque plus, with ``command_torque``, the applied command: a torque-driven arm), then
    the engine's ``advance_steps`` over the period's ``n`` steps, in one compiled call.

    ``torque`` and ``tremor_torque`` are (steps + 1, motors) N m, zero columns without motors.
    ``stimulated`` is the stimulated activation per physics step (steps + 1, muscles) from the
    stimulator, or no rows without one.
    Returns ``(status, steps, index, applied_cmd)`` (``Engine.finish_advance`` takes the first three).
    """
    stim = stimulated.shape[0] > 0
    applied_cmd = combine(mode, cmd, pos, neg, passive, vol, requested, applied, cmd_log, fes_log, k, stop, stim)
    for row in range(k, stop):
        meas_log[row, :] = y
    if command_torque:
        for row in range(k, stop):
            for c in range(torque.shape[1]):
                torque[row, c] = tremor_torque[row, c] + applied_cmd[c]
    # ``int(1)``: a run-time int, as ``Engine.advance`` passes from Python (a literal 1 would
    # compile ``advance_steps`` a second time)
    status, steps, index = advance_steps(addr, idx, params, state, applied[k:stop], stimulated[k:stop],
                                         torque[k:stop], n, h, t0, out, k, limits, int(1))
    return status, steps, index, applied_cmd
