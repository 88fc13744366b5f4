"""The stimulator: FES excitations -> channel commands -> pulses -> twitch responses -> activation.

Per controller period ``[t_k, t_k+n)`` (``Stimulator.advance``):

1. Channel commands: each channel's command is the weighted mean of the FES excitations the
   controller asks of the muscles it reaches, ``c_ch = sum_m w_ch,m u_m / sum_m w_ch,m`` (a
   controller commanding every muscle of an electrode alike gets exactly its command). A
   controller of command kind ``"channel"`` gives the channel commands themselves.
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
from fes_bench.stimulation import kernel
from muscles.stimulation import MAX_STEP, get_stimulation_model

#: Scale from a protocol's pulse quantity to the model's unit (pulse width: us -> s; current: mA).
TO_MODEL_UNITS = {"pulse_width_us": 1e-6, "current_ma": 1.0, None: 1.0}
#: Points of the tabulated inverse recruitment curve (commands 0..1), interpolated linearly.
INVERSE_TABLE_POINTS = 1001


def electrode_reach(config: StimulationConfig, muscles: Sequence[str]) -> np.ndarray:
    """(channels, muscles) fraction of each muscle's motor units an electrode reaches (its weight
    in the ``channels`` block; 0 where it reaches none)."""
    index = {m: i for i, m in enumerate(muscles)}
    out = np.zeros((len(config.channels), len(muscles)))
    for k, channel in enumerate(config.channels.values()):
        for m, w in channel.muscles.items():
            if m in index:
                out[k, index[m]] = w
    return out


def channel_command_matrix(config: StimulationConfig, muscles: Sequence[str]) -> np.ndarray:
    """(channels, muscles) matrix ``C`` with ``c = C @ u``: each row the channel's weights over the
    muscles it reaches, normalised to sum 1."""
    out = electrode_reach(config, muscles)
    total = out.sum(axis=1, keepdims=True)
    return np.divide(out, total, out=np.zeros_like(out), where=total > 0)


class Stimulator:
    """The protocol's stimulator for one run (state: the pairs' twitch states, pending pulses).

    Args:
        config: the resolved ``stimulation`` block (every model parameter listed).
        muscles: the engine's muscle names, in order.
        times: the run's physics-step times (s), shape (N + 1,).
        channel_commands: the controller commands the channels themselves (command kind
            ``"channel"``): ``advance`` then takes one command per channel, and step 1 is the
            identity; otherwise one FES excitation per muscle, mixed as step 1 says.
    """

    def __init__(self, config: StimulationConfig, muscles: Sequence[str], times: np.ndarray, *,
                 channel_commands: bool = False):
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
        self.command = (np.eye(len(self.channels)) if channel_commands
                        else channel_command_matrix(config, self.muscles))
        self.state = self.model.initial_state(npairs)
        self.packed = np.array(self.model.params.packed)  # writable: one array type for every caller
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
        n = times.size
        self.activation = np.zeros((n, nm))  # stimulated activation per step, the engine's input
        self.fatigue = np.ones((n, nm))
        self.pulse = np.zeros((n, len(self.channels)), dtype=np.int8)
        self.value = np.zeros((n, len(self.channels)))
        self.pulses_sent = np.zeros(len(self.channels), dtype=np.int64)
        self._last_value = np.zeros(len(self.channels))
        self._now = np.zeros((2, nm))  # stimulated activation and capacity now (rested: 0 and 1)
        self._now[1] = 1.0
        self.force_kind = kernel.FORCE_VELTINK if "mu" in rows else kernel.FORCE_DING
        f_max = getattr(self.model.params, "f_max", 1.0)
        self.f_max = np.broadcast_to(np.asarray(f_max, float), (npairs,)).copy()
        self._inverse = self.inverse_table or (np.zeros(2), np.zeros(2))
        # sent pulses wait at most the delay: a ring buffer of that many pulses (and some)
        capacity = int(math.ceil(self.delay * self.frequency)) + 4
        self.counters = np.zeros(3, dtype=np.int64)
        self.pending_t = np.zeros(capacity)
        self.pending_v = np.zeros((capacity, npairs))

    # ------------------------------------------------------------------ per period
    def channel_values(self, fes: np.ndarray) -> np.ndarray:
        """Pulse value per channel (the protocol's unit; 0 = no pulse) for FES excitations ``fes``
        (muscles,) in [0, 1] (channel commands (channels,) with ``channel_commands``)."""
        grid, values = self._inverse
        return kernel.channel_values(np.asarray(fes, float), self.command, grid, values, self.inverse_table is not None,
                                     self.quantity is not None, self.threshold, self.value_max, self.resolution)

    def advance(self, k: int, n: int, stop: int, fes: np.ndarray) -> None:
        """Period from step ``k`` over ``n`` steps with FES excitations ``fes`` (muscles,; the
        channel commands (channels,) with ``channel_commands``): fills
        rows ``k:stop`` of the logs (``stop`` is ``k + n``, or ``k + n + 1`` for the last period).
        One compiled call (``fes_bench.stimulation.kernel.stimulator_period``)."""
        self.ensure_capacity(self.times[k + n] - self.times[k])
        kernel.stimulator_period(k, n, stop, np.asarray(fes, float), *self.kernel_arguments())

    def kernel_arguments(self) -> tuple:
        """The arguments of ``kernel.stimulator_period`` after ``(k, n, stop, fes)``, for a caller
        that runs the period itself (the runner's compiled loops); the arrays are the live state.
        Call ``ensure_capacity`` for the longest period first."""
        grid, values = self._inverse
        return (self.times, self.command, grid, values, self.inverse_table is not None, self.quantity is not None,
                float(self.threshold), float(self.value_max), float(self.resolution), float(self.to_model),
                self.frequency, self.delay, self.pair_channel, self.mix, self.fatigue_mix, self.reached, self.f_tet,
                int(self.force_kind), self.f_max, int(self.capacity_row), self.rested, int(self.model.kind), self.state,
                self.packed, bool(self.model.fatigue), float(MAX_STEP), self.counters, self.pending_t, self.pending_v,
                self._last_value, self._now, self.activation, self.fatigue, self.pulse, self.value, self.pulses_sent)

    def ensure_capacity(self, period: float) -> None:
        """Room in the ring buffer for every pulse in flight: those sent over a period of
        ``period`` s plus those still waiting out the delay."""
        need = int(math.ceil((period + self.delay) * self.frequency)) + 4
        cap = self.pending_t.size
        if need <= cap:
            return
        head, count = int(self.counters[kernel.C_HEAD]), int(self.counters[kernel.C_COUNT])
        order = (head + np.arange(count)) % cap
        times, values = np.zeros(need), np.zeros((need, self.pending_v.shape[1]))
        times[:count], values[:count] = self.pending_t[order], self.pending_v[order]
        self.pending_t, self.pending_v = times, values
        self.counters[kernel.C_HEAD] = 0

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


def no_stimulator_arguments(n_muscles: int) -> tuple:
    """Stand-ins of ``Stimulator.kernel_arguments`` for a run without a stimulator: the same
    types (one compiled loop for both), never used."""
    f = np.zeros(0)
    f2 = np.zeros((0, 0))
    i = np.zeros(0, dtype=np.int64)
    return (f, f2, f, f, False, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, i, f2, f2, np.zeros(0, dtype=np.bool_), f, 0, f, 0,
            f, 0, f2, f2, False, 0.0, np.zeros(3, dtype=np.int64), f, f2, f, np.zeros((2, n_muscles)),
            np.zeros((0, n_muscles)), np.zeros((0, n_muscles)), np.zeros((0, 0), dtype=np.int8), f2, i)
