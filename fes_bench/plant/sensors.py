"""What a controller measures: sampled, delayed, noisy, quantised joint angles.

The measurement a controller reads at physics step ``s`` is the latest sensor sample: the
sensor samples every ``every`` physics steps (its rate), each sample is the true angle
``delay`` seconds earlier, plus Gaussian noise, rounded to the quantisation step. The noise
of every sample is drawn up front from the run's seeded ``numpy.random.Generator``, so a run
is deterministic given its seed whatever the controller does.

The noise and the quantisation are ``measure_kernel`` (numba), called by ``AngleSensor.measure``
and by the runner's compiled loops (``fes_bench.run.compiled_loops``), so both paths measure
the same angles bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from muscles.jit import kernel

from fes_bench.protocol.spec import SensorConfig, steps_per_period


@kernel
def sample_source(step, every, delay_steps):
    """(sample index, source step) of the measurement at physics step ``step``: the latest sample
    ``i = step // every``, the true angle ``delay_steps`` before it (step 0 at the earliest)."""
    i = step // every
    src = i * every - delay_steps
    return i, (src if src > 0 else 0)


@kernel
def measure_kernel(y, noise, i, quantum):
    """The true angles ``y`` of sample ``i`` into the measurement, in place: plus the sample's
    noise row ``noise[i]`` (no rows: no noise), rounded to ``quantum`` (half to even, as
    ``np.round``) when it is > 0."""
    n = y.shape[0]
    if noise.shape[0] > 0:
        for j in range(n):
            y[j] = y[j] + noise[i, j]
    if quantum > 0:
        for j in range(n):
            y[j] = np.rint(y[j] / quantum) * quantum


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
        #: ``measure_kernel``'s noise argument (no rows without noise).
        self.noise_rows = self._noise if self._noise is not None else np.zeros((0, n))

    def measure(self, q_true: np.ndarray, step: int) -> np.ndarray:
        """The measurement at physics step ``step``; ``q_true[k]`` is the true angle at step k."""
        i, src = sample_source(step, self.every, self.delay_steps)
        y = np.array(q_true[src], dtype=np.float64)
        measure_kernel(y, self.noise_rows, i, float(self.quantum))
        return y

    def kernel_arguments(self) -> tuple:
        """The compiled loops' sensor arguments: ``(ideal, every, delay_steps, noise rows, quantum)``."""
        return (bool(self.ideal), int(self.every), int(self.delay_steps), self.noise_rows, float(self.quantum))
