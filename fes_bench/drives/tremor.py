"""The built-in tremor generators (``fes_bench.protocol.tremor`` holds their base and registry).

Tremor models (registry ``TREMOR_MODELS``; a protocol's ``tremor`` block is one tagged node):

* ``oscillatory_drive``: involuntary neural drive added to the excitations: half-wave rectified
  sines in antiphase between an agonist and an antagonist group, with slow seeded frequency
  jitter and amplitude modulation, from an onset time (with a short ramp).
* ``matsuoka``: a Matsuoka (1985) half-centre oscillator (two mutually inhibiting neurons with
  adaptation) generating the antiphase drive, the classic central tremor-generator model.
* ``torque``: a sinusoidal or band-limited joint torque disturbance, for comparison.

Every generator is a pure function of the time grid and the run's seeded generator, so the
same protocol and seed give the same tremor whatever the controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Sequence

import numpy as np

from fes_bench.protocol.tremor import EXTENSORS, FLEXORS, TremorModel, register_tremor


def _onset_ramp(t: np.ndarray, onset: float, ramp: float) -> np.ndarray:
    """0 before ``onset``, a raised-cosine ramp over ``ramp`` s, then 1."""
    if ramp <= 0:
        return (t >= onset).astype(float)
    x = np.clip((t - onset) / ramp, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _slow_noise(t: np.ndarray, bandwidth_hz: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, unit-std Gaussian noise low-passed to ``bandwidth_hz`` (slow modulation)."""
    from scipy import signal as sps  # here, not at import: loading a protocol never needs it
    if t.size < 8:
        return np.zeros_like(t)
    dt = float(t[1] - t[0])
    white = rng.standard_normal(t.size)
    sos = sps.butter(2, min(bandwidth_hz * 2 * dt, 0.99), output="sos")
    x = sps.sosfiltfilt(sos, white)
    std = np.std(x)
    return x / std if std > 0 else x


def _split(muscles: Sequence[str], agonists: Sequence[str], antagonists: Sequence[str],
           ago: np.ndarray, anta: np.ndarray) -> np.ndarray:
    out = np.zeros((ago.size, len(muscles)))
    for i, m in enumerate(muscles):
        if m in agonists:
            out[:, i] = ago
        elif m in antagonists:
            out[:, i] = anta
    return out


@register_tremor
@dataclass(frozen=True)
class OscillatoryDrive(TremorModel):
    """Half-wave rectified sines in antiphase: agonists get ``A(t) max(sin phi, 0)``,
    antagonists ``A(t) max(-sin phi, 0)``, with ``phi' = 2 pi f(t)``.

    Attributes:
        frequency_hz: mean tremor frequency (Parkinsonian rest/postural 4-6 Hz, essential up to 12).
        amplitude: peak drive in excitation units.
        agonists, antagonists: the two groups (default elbow flexors against extensors).
        onset: s; the drive ramps in over ``ramp`` s (raised cosine).
        frequency_jitter_hz: std of the slow frequency wander f(t) - f0.
        amplitude_modulation: relative std of the slow amplitude modulation A(t)/A - 1.
        modulation_bandwidth_hz: bandwidth of both slow modulations.
    """

    TAG: ClassVar[str] = "oscillatory_drive"
    description: ClassVar[str] = "antiphase half-wave rectified sine drive, seeded jitter/modulation"
    frequency_hz: float = 5.0
    amplitude: float = 0.1
    agonists: tuple[str, ...] = FLEXORS
    antagonists: tuple[str, ...] = EXTENSORS
    onset: float = 0.0
    ramp: float = 0.5
    frequency_jitter_hz: float = 0.0
    amplitude_modulation: float = 0.0
    modulation_bandwidth_hz: float = 0.3

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if not 0 < self.frequency_hz < 50:
            out.append(("frequency_hz", "must be in (0, 50) Hz"))
        if not 0 <= self.amplitude <= 1:
            out.append(("amplitude", "must be in [0, 1] (excitation units)"))
        for key in ("onset", "ramp", "frequency_jitter_hz", "amplitude_modulation"):
            if getattr(self, key) < 0:
                out.append((key, "must be >= 0"))
        if self.modulation_bandwidth_hz <= 0:
            out.append(("modulation_bandwidth_hz", "must be > 0"))
        return out

    def drive(self, t: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(agonist drive, antagonist drive) on the time grid."""
        f = self.frequency_hz + self.frequency_jitter_hz * _slow_noise(t, self.modulation_bandwidth_hz, rng)
        dt = float(t[1] - t[0]) if t.size > 1 else 0.0
        phase = 2 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * dt)])
        amp = self.amplitude * np.maximum(
            0.0, 1.0 + self.amplitude_modulation * _slow_noise(t, self.modulation_bandwidth_hz, rng))
        amp = amp * _onset_ramp(t, self.onset, self.ramp)
        s = np.sin(phase)
        return amp * np.maximum(s, 0.0), amp * np.maximum(-s, 0.0)

    def generate(self, t, muscles, joints, rng):
        ago, anta = self.drive(t, rng)
        return _split(muscles, self.agonists, self.antagonists, ago, anta), np.zeros((t.size, len(joints)))


@register_tremor
@dataclass(frozen=True)
class Matsuoka(TremorModel):
    """Matsuoka (1985) half-centre oscillator driving the antiphase groups.

    ``tau_r x_i' = -x_i - beta v_i - w y_j + tonic``, ``tau_a v_i' = -v_i + y_i``,
    ``y_i = max(x_i, 0)``; agonists get ``gain * y_1``, antagonists ``gain * y_2``.
    Its frequency is close to Matsuoka's (2011) estimate
    ``omega = (1/tau_a) sqrt(((tau_r + tau_a) beta - tau_r w) / (tau_r w))``
    (within a few % for tau_a ~ 2 tau_r; ``analytic_frequency_hz``). Integrated with RK4 on
    the run's time grid (steps of 1 ms are ~25x below tau_r for 5 Hz).
    """

    TAG: ClassVar[str] = "matsuoka"
    description: ClassVar[str] = "Matsuoka half-centre oscillator (central tremor generator)"
    tau_r: float = 0.0264
    tau_a: float = 0.0528
    beta: float = 2.5
    w: float = 2.0
    tonic: float = 1.0
    gain: float = 0.1
    agonists: tuple[str, ...] = FLEXORS
    antagonists: tuple[str, ...] = EXTENSORS
    onset: float = 0.0
    ramp: float = 0.5

    def validate(self) -> list[tuple[str, str]]:
        out = [(k, "must be > 0") for k in ("tau_r", "tau_a", "beta", "w", "tonic") if getattr(self, k) <= 0]
        if not 0 <= self.gain <= 1:
            out.append(("gain", "must be in [0, 1] (excitation per unit neuron output)"))
        if not out and (self.tau_r + self.tau_a) * self.beta <= self.tau_r * self.w:
            out.append(("beta", "too small to oscillate: needs (tau_r + tau_a) beta > tau_r w"))
        if not out and self.w <= 1 + self.tau_r / self.tau_a:
            out.append(("w", "mutual inhibition too weak for a half-centre oscillation: needs w > 1 + tau_r/tau_a"))
        return out

    @property
    def analytic_frequency_hz(self) -> float:
        tr, ta, b, w = self.tau_r, self.tau_a, self.beta, self.w
        return math.sqrt(((tr + ta) * b - tr * w) / (tr * w)) / ta / (2 * math.pi)

    @property
    def frequency(self) -> float:
        return self.analytic_frequency_hz

    def outputs(self, t: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        z = np.array([0.1 + 0.01 * rng.standard_normal(), 0.0, 0.0, 0.0])

        def rhs(z: np.ndarray) -> np.ndarray:
            y1, y2 = max(z[0], 0.0), max(z[1], 0.0)
            return np.array([(-z[0] - self.beta * z[2] - self.w * y2 + self.tonic) / self.tau_r,
                             (-z[1] - self.beta * z[3] - self.w * y1 + self.tonic) / self.tau_r,
                             (-z[2] + y1) / self.tau_a, (-z[3] + y2) / self.tau_a])

        y = np.zeros((t.size, 2))
        dt = float(t[1] - t[0]) if t.size > 1 else 0.0
        for k in range(t.size):
            y[k] = np.maximum(z[:2], 0.0)
            k1 = rhs(z)
            k2 = rhs(z + 0.5 * dt * k1)
            k3 = rhs(z + 0.5 * dt * k2)
            k4 = rhs(z + dt * k3)
            z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        env = _onset_ramp(t, self.onset, self.ramp)
        return self.gain * y[:, 0] * env, self.gain * y[:, 1] * env

    def generate(self, t, muscles, joints, rng):
        ago, anta = self.outputs(t, rng)
        return _split(muscles, self.agonists, self.antagonists, ago, anta), np.zeros((t.size, len(joints)))


@register_tremor
@dataclass(frozen=True)
class TorqueTremor(TremorModel):
    """A joint torque disturbance: ``amplitude sin(2 pi f t)`` or band-limited noise (N m).

    ``kind: band_limited`` draws seeded Gaussian noise band-passed to
    ``frequency_hz +- bandwidth_hz/2`` and scaled to ``amplitude`` RMS * sqrt(2) (the same
    power as the sine). The torque acts through a motor on ``joint`` (the arm is built with
    motors for it; muscles stay as they are).
    """

    TAG: ClassVar[str] = "torque"
    description: ClassVar[str] = "sinusoidal or band-limited joint torque disturbance"
    joint: str = "r_elbow_flex"
    amplitude: float = 0.5
    frequency_hz: float = 5.0
    kind: str = "sine"
    bandwidth_hz: float = 2.0
    onset: float = 0.0
    ramp: float = 0.5

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.kind not in ("sine", "band_limited"):
            out.append(("kind", "expected 'sine' or 'band_limited'"))
        if self.amplitude < 0:
            out.append(("amplitude", "must be >= 0 N m"))
        if not 0 < self.frequency_hz < 50:
            out.append(("frequency_hz", "must be in (0, 50) Hz"))
        if self.bandwidth_hz <= 0:
            out.append(("bandwidth_hz", "must be > 0"))
        return out

    def check(self, protocol):
        if self.joint not in protocol.free_joints:
            return [(f"{self.TAG}.joint", f"{self.joint!r} is not a free joint; free: {', '.join(protocol.free_joints)}")]
        return []

    def generate(self, t, muscles, joints, rng):
        from scipy import signal as sps  # here, not at import: loading a protocol never needs it
        env = _onset_ramp(t, self.onset, self.ramp)
        if self.kind == "sine":
            tau = self.amplitude * np.sin(2 * np.pi * self.frequency_hz * t)
        else:
            dt = float(t[1] - t[0])
            lo = max(self.frequency_hz - self.bandwidth_hz / 2, 0.05)
            hi = self.frequency_hz + self.bandwidth_hz / 2
            sos = sps.butter(4, [lo * 2 * dt, hi * 2 * dt], btype="band", output="sos")
            x = sps.sosfiltfilt(sos, rng.standard_normal(t.size))
            tau = self.amplitude * x / max(np.std(x), 1e-12) / math.sqrt(2.0)
        out = np.zeros((t.size, len(joints)))
        out[:, list(joints).index(self.joint)] = tau * env
        return np.zeros((t.size, len(muscles))), out
