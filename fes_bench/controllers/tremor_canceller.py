"""Feed-forward tremor canceller: a WFLC tracks the tremor, filtered-x LMS cancels it.

The tremor is quasi-periodic (one frequency that drifts slowly, an amplitude that breathes), and
the stimulated force lags the command by far more than a quarter period at tremor frequencies
(Ding 2007 twitch dynamics, the electromechanical delay, once-per-pulse updates and the arm:
~260 deg at 5 Hz on ``tremor_postural_elbow_stim``), so feedback on the measured angle cannot
cancel it. This controller learns the tremor instead and emits a sinusoid at its frequency with
the amplitude and phase that cancel it at the joint (``docs/tremor_canceller.md``). Per joint,
every sample ``k`` (``dt`` s; angles in rad):

1. Band-pass the measured angle (2nd-order Butterworth high-pass at ``highpass_hz`` then
   low-pass at ``lowpass_hz``, bilinear transform with pre-warping): ``s_k = H(z) y_k``, the
   residual tremor; the slow posture is the patient's and never reaches the canceller.
2. Secondary path ``S(w) = H(e^{jw dt}) G(w)``: ``G`` (command -> measured angle, identified
   offline on the protocol, the ``path_*`` table, interpolated linearly in frequency) times the
   band-pass's own response, computed exactly at the current frequency estimate.
3. Reference: the oscillator phase ``phi`` with ``x = [sin phi, cos phi]`` and its filtered-x
   ``x' = |S| [sin(phi + arg S), cos(phi + arg S)]``: what a unit of each cancelling weight
   produces in ``s`` once through the path.
4. Cancelling weights ``c = [c1, c2]`` (filtered-x LMS, normalised):
   ``c <- (1 - dt / leak_time) c - (2 dt / adaptation_time) s_k x' / |S|^2``, then
   ``|c| <= u_max``. It converges when the phase of ``G`` is right within +-90 deg; with the
   right gain the residual's phasor decays as ``exp(-t / adaptation_time)``.
5. WFLC (Riviere et al. 1998, one harmonic) on the reconstructed tremor
   ``d_k = s_k - c . x'`` (the residual minus the canceller's predicted share: it stays at the
   full tremor amplitude while the residual is cancelled, so the frequency stays locked):
   ``eps = d_k - w . x``, ``w <- w + (2 dt / weight_time) eps x``,
   ``omega <- omega + dt k_w eps (w1 x2 - w2 x1) / (|w|^2 + a_min^2)``, clipped to the band,
   with ``k_w = 2 / (weight_time frequency_time)`` (the frequency error then decays with time
   constant ~``frequency_time``).
6. Command (held over the next period): ``u = c . x(phi + omega dt)``, one sample ahead;
   ``phi <- phi + omega dt``; then the flexor/extensor balance ``beta``: ``u (1 - beta)`` when
   ``u > 0``, ``u (1 + beta)`` otherwise, so that the two half-waves (one electrode each, of
   unequal strength) leave no net slow torque.

The command is a signed joint command in [-u_max, u_max] (the protocol's mapping splits it into
agonist/antagonist excitations). It carries the tremor frequency only: no slow term.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, NamedTuple

import numpy as np

from fes_bench.controllers.base import (
    OBSERVES_JOINT_ANGLE,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    register_controller,
)

Vector = tuple[float, ...]

# Secondary path G (joint command -> measured elbow angle) of protocols/tremor_postural_elbow_stim.yaml,
# identified offline (docs/tremor_canceller.md, "Secondary path"): probe command 0.2 sin(2 pi f t),
# tremor off, least-squares fit of the measured angle over 2-4 s. Phase unwrapped (deg, a lag < 0).
PATH_FREQUENCY_HZ: Vector = (3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0)
PATH_GAIN: Vector = (0.6127, 0.2368, 0.1306, 0.0784, 0.0561, 0.0442, 0.0294, 0.0135)  # rad per unit command
PATH_PHASE_DEG: Vector = (-217.4, -243.7, -262.2, -278.9, -298.6, -326.0, -383.7, -425.0)


def canceller_problems(params: Any, *, positive: tuple[str, ...], nonnegative: tuple[str, ...]
                       ) -> list[tuple[str, str]]:
    """``(key, message)`` problems the cancellers' parameters share (this one and
    ``arm_canceller``'s): the ``positive`` and ``nonnegative`` scalar keys finite and in range, the
    frequency band (``frequency_min_hz`` < ``frequency_max_hz``, the start within it, all > 0),
    the band-pass corners (``highpass_hz`` < ``lowpass_hz``, both > 0) and the secondary path's
    frequencies (finite, > 0, strictly increasing)."""
    out: list[tuple[str, str]] = []
    band = ("initial_frequency_hz", "frequency_min_hz", "frequency_max_hz", "highpass_hz", "lowpass_hz")
    for key in band + positive:
        value = getattr(params, key)
        if not (math.isfinite(value) and value > 0):
            out.append((key, "must be a finite number > 0"))
    for key in nonnegative:
        value = getattr(params, key)
        if not (math.isfinite(value) and value >= 0):
            out.append((key, "must be a finite number >= 0"))
    if params.frequency_min_hz >= params.frequency_max_hz:
        out.append(("frequency_max_hz", "must be > frequency_min_hz"))
    elif not params.frequency_min_hz <= params.initial_frequency_hz <= params.frequency_max_hz:
        out.append(("initial_frequency_hz", "must be within [frequency_min_hz, frequency_max_hz]"))
    if params.highpass_hz >= params.lowpass_hz:
        out.append(("lowpass_hz", "must be > highpass_hz"))
    f = params.path_frequency_hz
    if len(f) < 1:
        out.append(("path_frequency_hz", "needs at least one frequency"))
    elif any(not math.isfinite(v) or v <= 0 for v in f) or any(b <= a for a, b in zip(f, f[1:])):
        out.append(("path_frequency_hz", "must be finite, > 0 and strictly increasing"))
    return out


@dataclass(frozen=True)
class TremorCancellerParams:
    """Parameters of the ``tremor_canceller`` (``docs/tremor_canceller.md``, "Parameters").

    Attributes:
        initial_frequency_hz: the oscillator's frequency at start (Hz).
        frequency_min_hz: lower bound of the frequency estimate (Hz).
        frequency_max_hz: upper bound of the frequency estimate (Hz).
        highpass_hz: corner of the 2nd-order Butterworth high-pass on the measured angle (Hz).
        lowpass_hz: corner of the 2nd-order Butterworth low-pass on the measured angle (Hz);
            below the Nyquist frequency.
        weight_time: time constant of the WFLC's amplitude/phase weights (s).
        frequency_time: nominal time constant of the WFLC's frequency adaptation (s).
        adaptation_time: time constant of the filtered-x LMS cancelling weights (s).
        leak_time: leakage time constant of the cancelling weights (s); 0 = no leakage.
        amplitude_floor: amplitude (rad) below which the frequency update is damped
            (the ``a_min`` of the normalisation ``|w|^2 + a_min^2``).
        u_max: bound of the command amplitude ``|c|`` (unit command, in (0, 1]).
        start_time: time (s) before which the command is 0 and the weights do not adapt (the
            WFLC runs from t = 0).
        balance: ``beta`` in (-1, 1): positive commands are scaled by ``1 - beta``, negative ones
            by ``1 + beta`` (> 0 when the agonists' electrode is the stronger: their half-wave
            would flex the joint on average).
        path_frequency_hz: frequencies of the secondary-path table (Hz, increasing).
        path_gain: gain of the path command -> measured angle at those frequencies (rad per
            unit command, > 0).
        path_phase_deg: phase of the path at those frequencies (deg, unwrapped; a lag is < 0).
    """

    initial_frequency_hz: float = 6.0
    frequency_min_hz: float = 3.0
    frequency_max_hz: float = 12.0
    highpass_hz: float = 2.0
    lowpass_hz: float = 15.0
    weight_time: float = 0.05
    frequency_time: float = 0.5
    adaptation_time: float = 0.8
    leak_time: float = 0.0
    amplitude_floor: float = 1.0e-4
    u_max: float = 0.6
    start_time: float = 0.0
    balance: float = 0.0
    path_frequency_hz: Vector = PATH_FREQUENCY_HZ
    path_gain: Vector = PATH_GAIN
    path_phase_deg: Vector = PATH_PHASE_DEG

    def validate(self) -> list[tuple[str, str]]:
        out = canceller_problems(self, positive=("weight_time", "frequency_time", "adaptation_time", "amplitude_floor"),
                                 nonnegative=("leak_time", "start_time"))
        if not 0 < self.u_max <= 1:
            out.append(("u_max", "must be in (0, 1]"))
        if not -1 < self.balance < 1:
            out.append(("balance", "must be in (-1, 1)"))
        n = len(self.path_frequency_hz)
        for key in ("path_gain", "path_phase_deg"):
            if len(getattr(self, key)) != n:
                out.append((key, f"must have one entry per path_frequency_hz ({n})"))
        if any(not (math.isfinite(g) and g > 0) for g in self.path_gain):
            out.append(("path_gain", "entries must be finite and > 0"))
        if any(not math.isfinite(p) for p in self.path_phase_deg):
            out.append(("path_phase_deg", "entries must be finite"))
        return out


# --------------------------------------------------------------------------------------
# Blocks
# --------------------------------------------------------------------------------------


class Biquad(NamedTuple):
    """A discrete 2nd-order section ``(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``."""

    b: tuple[float, float, float]
    a: tuple[float, float]

    def response(self, omega: float, dt: float) -> complex:
        """Frequency response at ``omega`` (rad/s) for sample time ``dt`` (s)."""
        z1 = cmath.exp(-1j * omega * dt)
        b0, b1, b2 = self.b
        a1, a2 = self.a
        return (b0 + b1 * z1 + b2 * z1 * z1) / (1.0 + a1 * z1 + a2 * z1 * z1)


def butterworth2(corner_hz: float, dt: float, kind: str) -> Biquad:
    """2nd-order Butterworth ``kind`` (``"lowpass"``/``"highpass"``) section, corner ``corner_hz``
    (Hz), bilinear transform pre-warped at the corner, for sample time ``dt`` (s)."""
    if not 0 < corner_hz < 0.5 / dt:
        raise ValueError(f"tremor_canceller: corner {corner_hz} Hz must be in (0, {0.5 / dt:g}) Hz")
    k = math.tan(math.pi * corner_hz * dt)
    q = math.sqrt(2.0)
    norm = 1.0 / (1.0 + q * k + k * k)
    a = ((2.0 * (k * k - 1.0)) * norm, (1.0 - q * k + k * k) * norm)
    if kind == "lowpass":
        g = k * k * norm
        return Biquad((g, 2.0 * g, g), a)
    if kind == "highpass":
        return Biquad((norm, -2.0 * norm, norm), a)
    raise ValueError(f"tremor_canceller: unknown filter kind {kind!r}")


def biquad_step(section: Biquad, state: tuple[float, float], x: float) -> tuple[float, tuple[float, float]]:
    """One sample of ``section`` (transposed direct form II): output and new ``state``."""
    b0, b1, b2 = section.b
    a1, a2 = section.a
    s1, s2 = state
    y = b0 * x + s1
    return y, (b1 * x - a1 * y + s2, b2 * x - a2 * y)


def path_response(params: TremorCancellerParams, omega: float) -> complex:
    """The secondary-path table's ``G`` at ``omega`` (rad/s): gain and unwrapped phase interpolated
    linearly in frequency (held constant beyond the table's ends)."""
    f = omega / (2.0 * math.pi)
    gain = float(np.interp(f, params.path_frequency_hz, params.path_gain))
    phase = math.radians(float(np.interp(f, params.path_frequency_hz, params.path_phase_deg)))
    return cmath.rect(gain, phase)


@dataclass(frozen=True)
class CancellerDesign:
    """What the step needs besides the state: the parameters, the sample time and the filters."""

    params: TremorCancellerParams
    sample_time: float
    highpass: Biquad
    lowpass: Biquad

    @classmethod
    def from_params(cls, params: TremorCancellerParams, sample_time: float) -> "CancellerDesign":
        """Raises ``ValueError`` when a corner frequency is at or above the Nyquist frequency."""
        if not (math.isfinite(sample_time) and sample_time > 0):
            raise ValueError(f"tremor_canceller: sample time must be > 0, got {sample_time}")
        return cls(params, float(sample_time), butterworth2(params.highpass_hz, sample_time, "highpass"),
                   butterworth2(params.lowpass_hz, sample_time, "lowpass"))

    def secondary_path(self, omega: float) -> complex:
        """``S(omega) = H(e^{j omega dt}) G(omega)``: from the command to the band-passed angle."""
        dt = self.sample_time
        return self.highpass.response(omega, dt) * self.lowpass.response(omega, dt) * path_response(self.params, omega)


class CancellerState(NamedTuple):
    """One joint's canceller state (angles in rad, frequency in rad/s)."""

    highpass: tuple[float, float]
    lowpass: tuple[float, float]
    phase: float  # oscillator phase phi (rad, in [0, 2 pi))
    omega: float  # frequency estimate (rad/s)
    w: tuple[float, float]  # WFLC weights: reconstructed tremor ~ w1 sin phi + w2 cos phi (rad)
    c: tuple[float, float]  # cancelling weights: command = c1 sin phi + c2 cos phi (unit command)
    t: float  # time of the last sample (s)


class CancellerInternals(NamedTuple):
    """Recorded signals of one sample."""

    frequency_hz: float  # frequency estimate
    amplitude: float  # WFLC amplitude |w| of the reconstructed tremor (rad)
    residual: float  # band-passed measured angle s (rad)
    tremor_estimate: float  # reconstructed tremor d = s - c . x' (rad)
    command: float  # cancelling command u (unit command)
    command_amplitude: float  # |c| (unit command)
    path_phase_deg: float  # arg S at the frequency estimate (deg, in (-180, 180])


def initial_state(design: CancellerDesign, y0: float, t0: float = 0.0) -> CancellerState:
    """Filters at rest on the angle ``y0`` (rad), phase 0, the initial frequency, zero weights."""
    # transposed DF-II at rest on the constant input y0 (the high-pass's output is then 0, and the
    # low-pass sees 0): s1 = -b0 y0, s2 = b2 y0
    hp = design.highpass
    state_hp = (-hp.b[0] * y0, hp.b[2] * y0)
    return CancellerState(state_hp, (0.0, 0.0), 0.0, 2.0 * math.pi * design.params.initial_frequency_hz,
                          (0.0, 0.0), (0.0, 0.0), float(t0))


def canceller_step(design: CancellerDesign, state: CancellerState, *, y: float, t: float
                   ) -> tuple[CancellerState, float, CancellerInternals]:
    """Advance one joint's canceller to the sample at ``t`` (s) with the measured angle ``y`` (rad).

    Returns the new state, the command (unit command in [-1, 1], within ``u_max (1 + |beta|)``, for
    the period that starts at ``t``) and the sample's internals. Pure: ``state`` is not modified.
    """
    p, dt = design.params, design.sample_time
    # 1. band-pass
    v, hp = biquad_step(design.highpass, state.highpass, y)
    s, lp = biquad_step(design.lowpass, state.lowpass, v)
    # 2-3. reference and filtered reference at the current phase
    phi, omega = state.phase, state.omega
    x1, x2 = math.sin(phi), math.cos(phi)
    S = design.secondary_path(omega)
    gain, theta = abs(S), cmath.phase(S)
    xf1, xf2 = gain * math.sin(phi + theta), gain * math.cos(phi + theta)
    c1, c2 = state.c
    # 5. WFLC on the reconstructed tremor (before the weights move: the canceller's share of s)
    d = s - (c1 * xf1 + c2 * xf2)
    w1, w2 = state.w
    eps = d - (w1 * x1 + w2 * x2)
    k_w = 2.0 / (p.weight_time * p.frequency_time)
    omega += dt * k_w * eps * (w1 * x2 - w2 * x1) / (w1 * w1 + w2 * w2 + p.amplitude_floor ** 2)
    omega = min(max(omega, 2.0 * math.pi * p.frequency_min_hz), 2.0 * math.pi * p.frequency_max_hz)
    mu_w = 2.0 * dt / p.weight_time
    w1, w2 = w1 + mu_w * eps * x1, w2 + mu_w * eps * x2
    # 4. filtered-x LMS on the residual
    active = t >= p.start_time
    if active:
        mu_c = 2.0 * dt / (p.adaptation_time * gain * gain)
        leak = 1.0 - dt / p.leak_time if p.leak_time > 0 else 1.0
        c1, c2 = leak * c1 - mu_c * s * xf1, leak * c2 - mu_c * s * xf2
        norm = math.hypot(c1, c2)
        if norm > p.u_max:
            c1, c2 = c1 * p.u_max / norm, c2 * p.u_max / norm
    # 6. command one sample ahead
    phi = (phi + omega * dt) % (2.0 * math.pi)
    u = (c1 * math.sin(phi) + c2 * math.cos(phi)) if active else 0.0
    u = min(max(u * (1.0 - p.balance if u > 0.0 else 1.0 + p.balance), -1.0), 1.0)
    new = CancellerState(hp, lp, phi, omega, (w1, w2), (c1, c2), float(t))
    internals = CancellerInternals(omega / (2.0 * math.pi), math.hypot(w1, w2), s, d, u, math.hypot(c1, c2),
                                   math.degrees(theta))
    return new, u, internals


# --------------------------------------------------------------------------------------
# Controller
# --------------------------------------------------------------------------------------


@register_controller
class TremorCanceller(Controller):
    """WFLC + filtered-x LMS feed-forward tremor canceller, one signed command per joint."""

    name: ClassVar[str] = "tremor_canceller"
    description: ClassVar[str] = (
        "feed-forward tremor canceller: WFLC frequency tracking + filtered-x LMS with an identified "
        "secondary path (measured joint angle only); one signed virtual command per joint"
    )
    observes: ClassVar[str] = OBSERVES_JOINT_ANGLE
    command_kinds: ClassVar[tuple[str, ...]] = ("joint",)
    needs_reference: ClassVar[bool] = False
    Params = TremorCancellerParams

    @classmethod
    def validate_params(cls, params: Mapping[str, Any], sample_time: float, joints: tuple[str, ...]) -> list[str]:
        """The filter corners must lie below the Nyquist frequency of ``sample_time`` (s)."""
        try:
            CancellerDesign.from_params(TremorCancellerParams(**dict(params)), sample_time)
        except ValueError as exc:
            return [str(exc)]
        return []

    def __init__(self, params: TremorCancellerParams, context: ControllerContext):
        super().__init__(params, context)
        if context.command_kind not in self.command_kinds:
            raise ValueError(f"{self.name}: command_kind must be 'joint', got {context.command_kind!r}")
        self.design = CancellerDesign.from_params(params, context.sample_time)
        self._states: list[CancellerState] | None = None
        self._internals: list[CancellerInternals] = []
        keys = []
        for j in context.joints:
            keys += [f"{field}.{j}" for field in CancellerInternals._fields]
        self._keys = tuple(keys)

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        self._states = [initial_state(self.design, float(q), float(obs.t)) for q in obs.q]
        self._internals = []

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        if self._states is None:
            self.reset(obs, ref)
        assert self._states is not None
        out = np.zeros(len(self._states))
        internals = []
        t = float(obs.t)
        for i, (state, q) in enumerate(zip(self._states, obs.q)):
            self._states[i], out[i], info = canceller_step(self.design, state, y=float(q), t=t)
            internals.append(info)
        self._internals = internals
        return out

    @property
    def states(self) -> tuple[CancellerState, ...]:
        """The joints' current states."""
        return tuple(self._states or ())

    def internals(self) -> Mapping[str, float]:
        """Per joint: ``frequency_hz`` (Hz), ``amplitude`` (rad), ``residual`` (rad),
        ``tremor_estimate`` (rad), ``command``, ``command_amplitude`` (unit command) and
        ``path_phase_deg`` (deg)."""
        if not self._internals:
            return {k: float("nan") for k in self._keys}
        values = [float(v) for info in self._internals for v in info]
        return dict(zip(self._keys, values))

    def internal_names(self) -> tuple[str, ...]:
        return self._keys

    def metrics(self) -> Mapping[str, float]:
        """Per joint: the final frequency estimate (Hz) and command amplitude."""
        out: dict[str, float] = {}
        for j, state in zip(self.context.joints, self._states or ()):
            out[f"frequency_hz.{j}"] = state.omega / (2.0 * math.pi)
            out[f"command_amplitude.{j}"] = math.hypot(*state.c)
        return out
