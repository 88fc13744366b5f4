"""The stimulator: FES excitations -> channel commands -> pulses -> twitch responses -> activation.

Per controller period ``[t_k, t_k+n)`` (``Stimulator.advance``):

1. Channel commands: each channel's command is the weighted mean of the FES excitations the
   controller asks of the muscles it reaches, ``c_ch = sum_m w_ch,m u_m / sum_m w_ch,m`` (a
   controller commanding every muscle of an electrode alike gets exactly its command).
2. Pulse values, updated once per pulse: a pulse sent at ``t_i = i / f`` carries the value of the
   command at ``t_i``: ``inverse_recruitment`` maps ``c`` (a fraction of the fused tetanic force)
   through the inverse of the model's steady recruitment curve at ``f``, otherwise linearly
   ``threshold + c (max - threshold)``; then at least ``threshold``, at most ``max``, rounded to
   ``resolution``. A channel whose command is 0 sends no pulse.
3. Electromechanical delay: a pulse sent at ``t_i`` acts on the muscles at ``t_i + delay``, at
   that exact time (not rounded to the physics step).
4. Twitch dynamics: one state column of the stimulation model per (channel, muscle) pair, all
   advanced in one call over the period with the exact pulse times (the Ding CN sum kept exactly).
5. Stimulated activation per muscle: ``a_s,m = clip(sum_ch w_ch,m F_ch,m / F_tet, 0, 1)``: each
   pair's force as a fraction of the model's fused tetanic force, weighted by the fraction of the
   muscle's motor units the electrode reaches. ``fatigue.m`` is the force capacity left (the
   fatigued over the rested force-scaling factor A, or Riener's fitness for ``veltink1992``),
   the pairs' weighted mean; 1 for a muscle no electrode reaches.

Rows ``k .. k+n-1`` get the values at the step times ``t_k .. t_k+n-1`` (the engine holds each
step's stimulated activation over the step, as it holds the excitation).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from fes_bench.protocol.stimulation import StimulationConfig
from muscles.stimulation import get_stimulation_model
from muscles.stimulation.base import run_packed

#: Scale from a protocol's pulse quantity to the model's unit (pulse width: us -> s; current: mA).
TO_MODEL_UNITS = {"pulse_width_us": 1e-6, "current_ma": 1.0, None: 1.0}
#: Points of the tabulated inverse recruitment curve (commands 0..1), interpolated linearly.
INVERSE_TABLE_POINTS = 1001


def channel_command_matrix(config: StimulationConfig, muscles: Sequence[str]) -> np.ndarray:
    """(channels, muscles) matrix ``C`` with ``c = C @ u``: each row the channel's weights over the
    muscles it reaches, normalised to sum 1."""
    names = list(config.channels)
    out = np.zeros((len(names), len(muscles)))
    for k, name in enumerate(names):
        for m, w in config.channels[name].muscles.items():
            if m in muscles:
                out[k, list(muscles).index(m)] = w
        total = out[k].sum()
        if total > 0:
            out[k] /= total
    return out


class Stimulator:
    """The protocol's stimulator for one run (state: the pairs' twitch states, pending pulses).

    Args:
        config: the resolved ``stimulation`` block (every model parameter listed).
        muscles: the engine's muscle names, in order.
        times: the run's physics-step times (s), shape (N + 1,).
    """

    def __init__(self, config: StimulationConfig, muscles: Sequence[str], times: np.ndarray):
        self.config = config
        self.muscles = tuple(muscles)
        self.times = times
        cls = get_stimulation_model(config.model)
        self.model = cls(cls.Params(**dict(config.params)), fatigue=config.fatigue)
        self.channels = tuple(config.channels)
        pairs = [(k, self.muscles.index(m), w) for k, ch in enumerate(self.channels)
                 for m, w in config.channels[ch].muscles.items() if m in self.muscles]
        self.pair_channel = np.array([p[0] for p in pairs], dtype=np.int64)
        self.pair_muscle = np.array([p[1] for p in pairs], dtype=np.int64)
        self.pair_weight = np.array([p[2] for p in pairs], dtype=float)
        nm, npairs = len(self.muscles), len(pairs)
        self.mix = np.zeros((nm, npairs))  # a_s = clip(mix @ (F / F_tet))
        self.mix[self.pair_muscle, np.arange(npairs)] = self.pair_weight
        weight_sum = self.mix.sum(axis=1)
        self.reached = weight_sum > 0
        self.fatigue_mix = np.divide(self.mix, weight_sum[:, None], out=np.zeros_like(self.mix),
                                     where=weight_sum[:, None] > 0)
        self.command = channel_command_matrix(config, self.muscles)
        self.state = self.model.initial_state(npairs)
        rows = self.model.state_rows
        self.capacity_row = rows.index("mu") if "mu" in rows else rows.index("a")
        self.rested = self.state[self.capacity_row].copy()
        self.f_tet = np.broadcast_to(np.asarray(self.model.fused_tetanic_force(), float), (npairs,)).copy()
        self.quantity = config.quantity
        self.to_model = TO_MODEL_UNITS[self.quantity]
        self.frequency = float(config.frequency_hz)
        self.delay = float(config.delay)
        rng = config.intensity
        self.value_max = rng.max if rng is not None else 1.0
        self.threshold = rng.threshold if rng is not None else 0.0
        self.resolution = rng.resolution if rng is not None else 0.0
        self.inverse_table: tuple[np.ndarray, np.ndarray] | None = None
        if config.inverse_recruitment and self.quantity is not None:
            grid = np.linspace(0.0, 1.0, INVERSE_TABLE_POINTS)
            values = np.asarray(self.model.intensity_for_force(grid, self.frequency), float).reshape(grid.size, -1)[:, 0]
            self.inverse_table = (grid, values / self.to_model)
        self.next_pulse = 0  # index i of the next scheduled pulse time i / f
        self.pending_times: list[float] = []
        self.pending_values: list[np.ndarray] = []
        n = times.size
        self.activation = np.zeros((n, nm))  # stimulated activation per step, the engine's input
        self.fatigue = np.ones((n, nm))
        self.pulse = np.zeros((n, len(self.channels)), dtype=np.int8)
        self.value = np.zeros((n, len(self.channels)))
        self.pulses_sent = np.zeros(len(self.channels), dtype=np.int64)
        self._now_activation, self._now_capacity = self._outputs(self.state[None])
        self._last_value = np.zeros(len(self.channels))

    # ------------------------------------------------------------------ per period
    def channel_values(self, fes: np.ndarray) -> np.ndarray:
        """Pulse value per channel (the protocol's unit; 0 = no pulse) for FES excitations ``fes``
        (muscles,) in [0, 1]."""
        c = np.clip(self.command @ fes, 0.0, 1.0)
        if self.quantity is None:
            return (c > 0.0).astype(float)
        if self.inverse_table is not None:
            v = np.interp(c, *self.inverse_table)
        else:
            v = self.threshold + c * (self.value_max - self.threshold)
        v = np.clip(np.maximum(v, self.threshold), 0.0, self.value_max)
        if self.resolution > 0.0:
            v = np.minimum(np.round(v / self.resolution) * self.resolution, self.value_max)
        return np.where(c > 0.0, v, 0.0)

    def advance(self, k: int, n: int, stop: int, fes: np.ndarray) -> None:
        """Period from step ``k`` over ``n`` steps with FES excitations ``fes`` (muscles,): fills
        rows ``k:stop`` of the logs (``stop`` is ``k + n``, or ``k + n + 1`` for the last period)."""
        t = self.times
        t_start, t_end = t[k], t[k + n]
        values = self.channel_values(fes)
        h = t[1] - t[0] if t.size > 1 else 1.0
        eps = 1e-9 * h  # a pulse within round-off of a step time belongs to that step
        while self.next_pulse / self.frequency < t_end - eps:
            ti = self.next_pulse / self.frequency
            self.next_pulse += 1
            row = min(k + n - 1, max(k, k + int(math.floor((ti - t_start) / h + 1e-6))))
            sent = values > 0.0
            self.pulse[row, sent] = 1
            self.pulses_sent += sent
            self._last_value = np.where(sent, values, self._last_value)
            if sent.any():
                self.pending_times.append(ti + self.delay)
                self.pending_values.append(values[self.pair_channel] * self.to_model)
        self.value[k:stop] = self._last_value
        due = 0
        while due < len(self.pending_times) and self.pending_times[due] < t_end:
            due += 1
        p_times = np.array(self.pending_times[:due], dtype=float)
        p_values = (np.stack(self.pending_values[:due]) if due else np.zeros((0, self.pair_channel.size)))
        del self.pending_times[:due], self.pending_values[:due]
        p_times = np.maximum(p_times, t_start)  # (round-off only: deliveries never precede the period)
        self.state, states = run_packed(self.model.kind, self.model.params.packed, self.state, t0=float(t_start),
                                        sample_times=np.ascontiguousarray(t[k + 1:k + n + 1], dtype=float),
                                        pulse_times=p_times, pulse_values=p_values, fatigue=self.model.fatigue,
                                        max_step=5e-4, n_rows=len(self.model.state_rows))
        act, cap = self._outputs(states)
        self.activation[k] = self._now_activation
        self.fatigue[k] = self._now_capacity
        self.activation[k + 1:stop] = act[:stop - k - 1]
        self.fatigue[k + 1:stop] = cap[:stop - k - 1]
        self._now_activation, self._now_capacity = act[-1], cap[-1]

    def _outputs(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(stimulated activation, capacity), each (samples, muscles), of pair states (samples, rows, pairs)."""
        forces = np.stack([self.model.force(s) for s in states]) if states.shape[0] else np.zeros((0, self.f_tet.size))
        act = np.clip((forces / self.f_tet) @ self.mix.T, 0.0, 1.0)
        cap = (states[:, self.capacity_row, :] / self.rested) @ self.fatigue_mix.T
        cap[:, ~self.reached] = 1.0
        return act, cap

    # ------------------------------------------------------------------ outputs
    def columns(self, rows: slice) -> dict[str, np.ndarray]:
        """The time-series columns (``docs/outputs.md``) over ``rows``."""
        cols: dict[str, np.ndarray] = {}
        unit = self.quantity or "pulse"
        for c, ch in enumerate(self.channels):
            cols[f"stim.{ch}.pulse"] = self.pulse[rows, c]
            if self.quantity is not None:
                cols[f"stim.{ch}.{unit}"] = self.value[rows, c]
        for i, m in enumerate(self.muscles):
            cols[f"fes_activation.{m}"] = self.activation[rows, i]
            cols[f"fatigue.{m}"] = self.fatigue[rows, i]
        return cols
