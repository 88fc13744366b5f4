"""The protocol's ``stimulation`` block: electrodes, the stimulator and the muscle-response model.

Without the block, a controller's FES excitation drives the Hill muscles directly, as a neural
excitation (a perfect, delay-free, fatigue-free drive). With it, ``fes_bench.stimulation`` turns
the excitations into pulse trains per channel and the twitch response of a registered stimulation
model (``muscles.stimulation``) into each muscle's stimulated activation::

    stimulation:
      model: ding2007          # ding2003 | ding2007 | hmed2018 | veltink1992
      fatigue: true
      frequency_hz: 40.0
      delay_ms: 20.0           # electromechanical delay
      pulse_width_us: {max: 500.0, threshold: 0.0, resolution: 1.0}
      channels:
        biceps: {muscles: {BIClong: 1.0, BICshort: 1.0, BRA: 0.3}}
        triceps: {muscles: {TRIlong: 1.0, TRIlat: 1.0, TRImed: 1.0}}

What each key means, and how the stimulated and the neural activation combine, is in
``docs/stimulation.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from arm_models.arm26 import ARM26_MUSCLES
from fes_bench.protocol.schema import empty_mapping

#: Physical limits of a surface stimulator: pulse width (us) and current (mA).
PULSE_WIDTH_LIMIT_US = 1000.0
CURRENT_LIMIT_MA = 200.0
#: Pulse frequencies a protocol may ask for (Hz): FES uses 20-50 Hz; 1-100 Hz is allowed.
FREQUENCY_RANGE_HZ = (1.0, 100.0)
#: Longest electromechanical delay (ms); measured EMDs of stimulated muscle are 10-50 ms.
MAX_DELAY_MS = 200.0


@dataclass(frozen=True)
class IntensityRange:
    """The modulated pulse quantity (pulse width in us, or current in mA) of the stimulator.

    Attributes:
        max: largest value the stimulator delivers (a command of 1 without inverse recruitment).
        threshold: smallest value delivered for a nonzero command (below it a pulse recruits
            nothing); a command ``c`` in (0, 1] maps to ``threshold + c (max - threshold)``
            without inverse recruitment, and to at least ``threshold`` with it.
        resolution: the stimulator's step (values are rounded to multiples of it); 0 for none.
    """

    max: float
    threshold: float = 0.0
    resolution: float = 0.0

    def problems(self, limit: float, unit: str) -> list[tuple[str, str]]:
        out = []
        if not 0.0 < self.max <= limit:
            out.append(("max", f"must be in (0, {limit:g}] {unit}, got {self.max!r}"))
        if not 0.0 <= self.threshold < self.max:
            out.append(("threshold", f"must be in [0, max = {self.max:g}) {unit}, got {self.threshold!r}"))
        if not 0.0 <= self.resolution <= 0.5 * (self.max - self.threshold):
            out.append(("resolution", f"must be in [0, (max - threshold) / 2] {unit}, got {self.resolution!r}"))
        return out


@dataclass(frozen=True)
class ChannelConfig:
    """One electrode: the muscles it reaches, each with the fraction of its motor units in
    reach (1 for the target muscle; a spill-over, e.g. a biceps electrode reaching BRA, < 1)."""

    muscles: Mapping[str, float]


@dataclass(frozen=True)
class StimulationConfig:
    """The stimulator, its electrodes and the muscles' response model.

    Attributes:
        model: a registered stimulation model (``muscles.stimulation``).
        fatigue: whether the model's fatigue states evolve.
        frequency_hz: pulse frequency of every channel (pulses at 0, 1/f, 2/f, ... s).
        delay_ms: electromechanical delay: a pulse acts on the muscle this long after it is sent.
        pulse_width_us: the modulated pulse width (width-modulated models, ``ding2007``).
        current_ma: the modulated current (``hmed2018``, ``veltink1992``).
        inverse_recruitment: map a channel's command (a fraction of the fused tetanic force) to
            the pulse value through the inverse of the model's steady recruitment curve at
            ``frequency_hz``; otherwise linearly between ``threshold`` and ``max``.
        channels: electrodes by name.
        params: overrides of the model's parameters (its ``Params`` field names, SI units);
            resolved with every default filled in, so each is perturbable in studies.
    """

    channels: Mapping[str, ChannelConfig]
    model: str = "ding2007"
    fatigue: bool = False
    frequency_hz: float = 40.0
    delay_ms: float = 0.0
    pulse_width_us: IntensityRange | None = None
    current_ma: IntensityRange | None = None
    inverse_recruitment: bool = True
    params: Mapping[str, float] = field(default_factory=empty_mapping)

    @property
    def quantity(self) -> str | None:
        """``pulse_width_us``, ``current_ma`` or ``None`` (pulse times only)."""
        if self.pulse_width_us is not None:
            return "pulse_width_us"
        if self.current_ma is not None:
            return "current_ma"
        return None

    @property
    def intensity(self) -> IntensityRange | None:
        return self.pulse_width_us if self.pulse_width_us is not None else self.current_ma

    @property
    def delay(self) -> float:
        """Electromechanical delay (s)."""
        return self.delay_ms * 1e-3


#: The block each model's modulation needs.
QUANTITY_OF_MODULATION = {"pulse_times": None, "pulse_width": "pulse_width_us", "intensity": "current_ma",
                          "current": "current_ma"}


def stimulation_problems(s: StimulationConfig, timestep: float) -> tuple[list[tuple[str, str]], dict[str, float]]:
    """(problems as (key path below ``stimulation``, message), the model's parameters with every
    default filled in). ``timestep`` is the physics step (s)."""
    from muscles.stimulation import get_stimulation_model, stimulation_models

    out: list[tuple[str, str]] = []
    try:
        model = get_stimulation_model(s.model)
    except KeyError:
        return [("model", f"unknown stimulation model {s.model!r}; registered: {', '.join(sorted(stimulation_models()))}")], {}
    wanted = QUANTITY_OF_MODULATION[model.modulation]
    for key in ("pulse_width_us", "current_ma"):
        given = getattr(s, key) is not None
        if given and key != wanted:
            what = f"{wanted}" if wanted else "neither (it reads the pulse times only)"
            out.append((key, f"{s.model} is modulated by {model.modulation}; give {what}"))
        elif not given and key == wanted:
            out.append((key, f"required: {s.model} is modulated by {model.modulation} ({key}: {{max: ...}})"))
    if s.pulse_width_us is not None:
        out += [(f"pulse_width_us.{k}", m) for k, m in s.pulse_width_us.problems(PULSE_WIDTH_LIMIT_US, "us")]
    if s.current_ma is not None:
        out += [(f"current_ma.{k}", m) for k, m in s.current_ma.problems(CURRENT_LIMIT_MA, "mA")]
    lo, hi = FREQUENCY_RANGE_HZ
    if not lo <= s.frequency_hz <= hi:
        out.append(("frequency_hz", f"must be in [{lo:g}, {hi:g}] Hz, got {s.frequency_hz!r}"))
    elif timestep > 0 and s.frequency_hz > 0.5 / timestep:
        out.append(("frequency_hz", f"{s.frequency_hz:g} Hz: at most one pulse per two physics steps "
                                    f"({0.5 / timestep:g} Hz at simulation.timestep = {timestep:g} s)"))
    if not 0.0 <= s.delay_ms <= MAX_DELAY_MS:
        out.append(("delay_ms", f"must be in [0, {MAX_DELAY_MS:g}] ms, got {s.delay_ms!r}"))
    if not s.channels:
        out.append(("channels", "at least one channel (electrode) is needed"))
    for name, ch in s.channels.items():
        if not ch.muscles:
            out.append((f"channels.{name}.muscles", "an electrode must reach at least one muscle"))
        for m, w in ch.muscles.items():
            if m not in ARM26_MUSCLES:
                out.append((f"channels.{name}.muscles.{m}", f"unknown muscle; muscles: {', '.join(ARM26_MUSCLES)}"))
            elif not 0.0 < w <= 1.0:
                out.append((f"channels.{name}.muscles.{m}", f"weight must be in (0, 1], got {w!r}"))
    if s.inverse_recruitment and model.modulation == "pulse_times":
        out.append(("inverse_recruitment", f"{s.model} has no recruitment curve (pulse times only); set false"))
    fields = {f.name: f for f in dataclasses.fields(model.Params)}
    params: dict[str, float] = {}
    for key, value in s.params.items():
        if key not in fields:
            out.append((f"params.{key}", f"unknown parameter of {s.model}; parameters: {', '.join(fields)}"))
        elif not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
            out.append((f"params.{key}", f"expected a finite number, got {value!r}"))
        else:
            params[key] = float(value)
    if out:
        return out, {}
    try:
        resolved = model.Params(**params)
    except ValueError as exc:
        return [("params", str(exc)[:300])], {}
    return [], {k: float(v) for k, v in resolved.as_dict().items()}


def resolve(s: StimulationConfig, params: Mapping[str, Any]) -> StimulationConfig:
    """``s`` with every model parameter listed (defaults filled in)."""
    from types import MappingProxyType

    return dataclasses.replace(s, params=MappingProxyType(dict(params)))
