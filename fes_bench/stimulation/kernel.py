"""The stimulator's period, compiled: one numba call per controller period.

``stimulator_period`` does ``Stimulator.advance``'s five steps (``fes_bench.stimulation.stimulator``)
for one period: channel commands, once-per-pulse values, delayed pulses through a ring buffer, the
response model's compiled integrator (``muscles.stimulation.kernels.run``) over the period, and the
stimulated activation and capacity per muscle at every step. Python per period would cost ~10x
the physics it drives (``benchmarks/bench_stimulation.py``).
"""

from __future__ import annotations

import math
import os as _os

import numpy as np

import muscles as _muscles
from muscles.jit import invalidate_stale_caches, kernel
from muscles.stimulation import kernels as sk

_HERE = _os.path.dirname(_os.path.abspath(__file__))
invalidate_stale_caches([_HERE], [_os.path.dirname(_os.path.abspath(_muscles.__file__)), _HERE])

#: How a pair's force is read from its state: Ding family (row F) or Veltink (f_max a mu).
FORCE_DING, FORCE_VELTINK = 0, 1
# Slots of the int64 ``counters`` vector.
C_NEXT_PULSE, C_HEAD, C_COUNT = range(3)


@kernel
def channel_values(fes, command, inverse_grid, inverse_values, use_inverse, has_quantity, threshold, vmax,
                   resolution):
    """Pulse value per channel (the protocol's unit, 0 = no pulse) for FES excitations ``fes``
    (muscles,): ``command`` (channels, muscles) mixes them; see the module docstring of
    ``fes_bench.stimulation.stimulator`` for the mapping."""
    nch = command.shape[0]
    out = np.zeros(nch)
    for ch in range(nch):
        c = 0.0
        for m in range(fes.shape[0]):
            c += command[ch, m] * fes[m]
        c = min(max(c, 0.0), 1.0)
        if c <= 0.0:
            continue
        if not has_quantity:
            out[ch] = 1.0
            continue
        if use_inverse:
            v = np.interp(c, inverse_grid, inverse_values)
        else:
            v = threshold + c * (vmax - threshold)
        v = min(max(max(v, threshold), 0.0), vmax)
        if resolution > 0.0:
            v = min(np.rint(v / resolution) * resolution, vmax)
        out[ch] = v
    return out


@kernel
def stimulator_period(k, n, stop, fes, t, command, inverse_grid, inverse_values, use_inverse, has_quantity,
                      threshold, vmax, resolution, to_model, frequency, delay, pair_channel, mix, fatigue_mix,
                      reached, f_tet, force_kind, f_max, capacity_row, rested, kind, x, packed, fatigue, max_step,
                      counters, pending_t, pending_v, last_value, now, act_log, cap_log, pulse_log, value_log, sent):
    """One period from step ``k`` over ``n`` steps (rows ``k:stop`` of the logs).

    ``t`` (steps + 1,) step times (s); ``fes`` (muscles,) FES excitations; ``x`` (rows, pairs) the
    pairs' response-model states, ``packed`` its parameters (``kernels.run``); ``counters`` =
    (next pulse index, ring-buffer head, pending count), ``pending_t`` (cap,) and ``pending_v``
    (cap, pairs) the pulses sent but not yet acting (model units); ``last_value`` (channels,) the
    value of each channel's last pulse; ``now`` (2, muscles) the stimulated activation and capacity
    at ``t[k]``. Logs: ``act_log``, ``cap_log`` (steps + 1, muscles), ``pulse_log`` (int8) and
    ``value_log`` (steps + 1, channels), ``sent`` (channels,) pulses sent so far.
    """
    nm = mix.shape[0]
    npairs = mix.shape[1]
    nch = command.shape[0]
    cap = pending_t.shape[0]
    t_start = t[k]
    t_end = t[k + n]
    h = t[1] - t[0] if t.shape[0] > 1 else 1.0
    eps = 1e-9 * h  # a pulse within round-off of a step time belongs to that step
    values = channel_values(fes, command, inverse_grid, inverse_values, use_inverse, has_quantity, threshold,
                            vmax, resolution)
    while counters[C_NEXT_PULSE] / frequency < t_end - eps:
        ti = counters[C_NEXT_PULSE] / frequency
        counters[C_NEXT_PULSE] += 1
        row = min(k + n - 1, max(k, k + int(math.floor((ti - t_start) / h + 1e-6))))
        any_sent = False
        for ch in range(nch):
            if values[ch] > 0.0:
                pulse_log[row, ch] = 1
                sent[ch] += 1
                last_value[ch] = values[ch]
                any_sent = True
        if any_sent:
            if counters[C_COUNT] >= cap:
                raise ValueError("stimulator: more pulses in flight than the delay allows")
            slot = (counters[C_HEAD] + counters[C_COUNT]) % cap
            pending_t[slot] = ti + delay
            for p in range(npairs):
                pending_v[slot, p] = values[pair_channel[p]] * to_model
            counters[C_COUNT] += 1
    for row in range(k, stop):
        for ch in range(nch):
            value_log[row, ch] = last_value[ch]
    due = 0
    while due < counters[C_COUNT] and pending_t[(counters[C_HEAD] + due) % cap] < t_end:
        due += 1
    times = np.empty(due)
    vals = np.empty((due, npairs))
    for d in range(due):
        slot = (counters[C_HEAD] + d) % cap
        times[d] = max(pending_t[slot], t_start)
        for p in range(npairs):
            vals[d, p] = pending_v[slot, p]
    counters[C_HEAD] = (counters[C_HEAD] + due) % cap
    counters[C_COUNT] -= due
    samples = t[k + 1:k + n + 1].copy()
    out = np.empty((n, x.shape[0], npairs))
    sk.run(kind, x, packed, fatigue, t_start, times, vals, samples, max_step, out)
    for m in range(nm):
        act_log[k, m] = now[0, m]
        cap_log[k, m] = now[1, m]
    frac = np.empty(npairs)
    for j in range(n):
        for p in range(npairs):
            if force_kind == FORCE_DING:
                force = out[j, sk.R_F, p]
            else:
                force = f_max[p] * out[j, sk.V_A, p] * out[j, sk.V_MU, p]
            frac[p] = force / f_tet[p]
        for m in range(nm):
            a = 0.0
            c = 0.0
            for p in range(npairs):
                a += mix[m, p] * frac[p]
                c += fatigue_mix[m, p] * out[j, capacity_row, p] / rested[p]
            a = min(max(a, 0.0), 1.0)
            if not reached[m]:
                c = 1.0
            if j == n - 1:
                now[0, m] = a
                now[1, m] = c
            row = k + 1 + j
            if row < stop:
                act_log[row, m] = a
                cap_log[row, m] = c
