"""What a controller measures: sampled, delayed, noisy, quantised joint angles.

The measurement a controller reads at physics step ``s`` is the latest sensor sample: the
sensor samples every ``every`` physics steps (its rate), each sample is the true angle
``delay`` seconds earlier, plus Gaussian noise, rounded to the quantisation step. The noise
of every sample is drawn up front from the run's seeded ``numpy.random.Generator``, so a run
is deterministic given its seed whatever the controller does.
"""

from __future__ import annotations

import math

import numpy as np

from fes_bench.protocol.spec import SensorConfig, steps_per_period


class AngleSensor:
    """Angle measurement of ``n`` joints, read from the recorded true angles.

    Args:
        config: the protocol's ``sensors`` block.
        n: number of joints measured.
        timestep: physics step (s).
        nsteps: physics steps in the run.
        default_rate_hz: sensor rate when the config gives none (the controller's).
        rng: the run's random generator (noise).
    """

    def __init__(self, config: SensorConfig, n: int, timestep: float, nsteps: int, default_rate_hz: float,
                 rng: np.random.Generator):
        rate = config.rate_hz or default_rate_hz
        self.every = steps_per_period(rate, timestep)
        self.delay_steps = int(round(config.delay / timestep))
        scale = math.radians(1.0) if config.units == "deg" else 1.0
        self.noise_std = config.noise_std * scale
        self.quantum = config.quantization * scale
        #: True when the measurement is the true angle of the current step.
        self.ideal = self.every == 1 and self.delay_steps == 0 and self.noise_std == 0 and self.quantum == 0
        samples = nsteps // self.every + 2
        self._noise = rng.normal(0.0, self.noise_std, size=(samples, n)) if self.noise_std > 0 else None

    def measure(self, q_true: np.ndarray, step: int) -> np.ndarray:
        """The measurement at physics step ``step``; ``q_true[k]`` is the true angle at step k."""
        i = step // self.every
        src = max(0, i * self.every - self.delay_steps)
        y = np.array(q_true[src], dtype=float)
        if self._noise is not None:
            y += self._noise[i]
        if self.quantum > 0:
            y = np.round(y / self.quantum) * self.quantum
        return y
