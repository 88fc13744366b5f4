"""Reference signals: typed YAML nodes that compose, with analytic derivatives.

A signal is written as a one-key mapping naming its type, e.g.::

    tanh: {amplitude: -20, gain: 4, offset: 30,
           of: {sine: {amplitude: 1, angular_frequency: 2, phase: 1.5707963}}}

which is the dissertation's ``-20 tanh(4 cos(2t)) + 30``. Every signal evaluates on a time
grid to ``(value, first derivative, second derivative)``; controllers that need the desired
velocity and acceleration (ASMC, CMC) get exact ones. Units (deg or rad) are declared by the
reference entry that holds the signal, never guessed. Nothing is ``eval``-ed.

Signals register in ``SIGNALS``; the error for a misspelt type lists the valid ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Mapping, Sequence

import numpy as np

from fes_bench.registry import Registry
from fes_bench.protocol.schema import Tagged

SIGNALS: Registry[type["Signal"]] = Registry("signal", entry_points="fes_bench.signals")

Trajectory = tuple[np.ndarray, np.ndarray, np.ndarray]

#: Field type for a nested signal node.
SignalNode = Annotated[Any, Tagged("signal", SIGNALS.__getitem__, SIGNALS.names)]


def register_signal(cls: type["Signal"]) -> type["Signal"]:
    SIGNALS.add(cls.TAG, cls)
    return cls


class Signal:
    """Base of all signal nodes: ``evaluate(t) -> (y, dy/dt, d2y/dt2)`` on a time array (s)."""

    TAG: ClassVar[str]
    description: ClassVar[str]

    def evaluate(self, t: np.ndarray) -> Trajectory:
        raise NotImplementedError

    def validate(self) -> list[tuple[str, str]]:
        return []

    def resolve_paths(self, base: Path) -> "Signal":
        """A copy whose file paths are absolute (relative ones are relative to ``base``)."""
        return self


def _omega(frequency_hz: float | None, angular_frequency: float | None) -> float:
    return 2.0 * math.pi * frequency_hz if frequency_hz is not None else float(angular_frequency)


def _one_frequency(frequency_hz: float | None, angular_frequency: float | None) -> list[tuple[str, str]]:
    if (frequency_hz is None) == (angular_frequency is None):
        return [("", "give exactly one of frequency_hz (Hz) or angular_frequency (rad/s)")]
    return []


@register_signal
@dataclass(frozen=True)
class Constant(Signal):
    TAG: ClassVar[str] = "constant"
    description: ClassVar[str] = "constant value"
    value: float

    def evaluate(self, t: np.ndarray) -> Trajectory:
        z = np.zeros_like(t, dtype=float)
        return z + self.value, z, z.copy()


@dataclass(frozen=True)
class _Harmonic(Signal):
    """``offset + amplitude f(w t + phase)``, f = sin or cos; ``w`` in Hz or rad/s."""

    amplitude: float
    frequency_hz: float | None = None
    angular_frequency: float | None = None
    phase: float = 0.0
    offset: float = 0.0
    COSINE: ClassVar[bool] = False

    def validate(self) -> list[tuple[str, str]]:
        return _one_frequency(self.frequency_hz, self.angular_frequency)

    def evaluate(self, t: np.ndarray) -> Trajectory:
        w = _omega(self.frequency_hz, self.angular_frequency)
        arg = w * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        if self.COSINE:  # cos x = sin(x + pi/2): value c, slope -s, curvature -c
            s, c = c, -s
        return self.offset + self.amplitude * s, self.amplitude * w * c, -self.amplitude * w * w * s


@register_signal
@dataclass(frozen=True)
class Sine(_Harmonic):
    """``offset + amplitude sin(w t + phase)``; ``w`` from frequency_hz or angular_frequency."""

    TAG: ClassVar[str] = "sine"
    description: ClassVar[str] = "offset + amplitude*sin(w t + phase), w in Hz or rad/s"


@register_signal
@dataclass(frozen=True)
class Cosine(_Harmonic):
    """``offset + amplitude cos(w t + phase)`` (the dissertation writes several references so)."""

    TAG: ClassVar[str] = "cosine"
    description: ClassVar[str] = "offset + amplitude*cos(w t + phase)"
    COSINE: ClassVar[bool] = True


@register_signal
@dataclass(frozen=True)
class Tanh(Signal):
    """``offset + amplitude tanh(gain * of(t))``: a smoothed square wave when ``of`` is a sine."""

    TAG: ClassVar[str] = "tanh"
    description: ClassVar[str] = "offset + amplitude*tanh(gain*of(t))"
    of: SignalNode
    amplitude: float = 1.0
    gain: float = 1.0
    offset: float = 0.0

    def evaluate(self, t: np.ndarray) -> Trajectory:
        x, dx, ddx = self.of.evaluate(t)
        th = np.tanh(self.gain * x)
        sech2 = 1.0 - th * th
        d1 = self.amplitude * self.gain * sech2 * dx
        d2 = self.amplitude * self.gain * (sech2 * ddx - 2.0 * self.gain * th * sech2 * dx * dx)
        return self.offset + self.amplitude * th, d1, d2

    def resolve_paths(self, base: Path) -> "Signal":
        return Tanh(self.of.resolve_paths(base), self.amplitude, self.gain, self.offset)


@register_signal
@dataclass(frozen=True)
class Square(Signal):
    """Square wave between ``offset - amplitude`` and ``offset + amplitude`` (derivatives 0)."""

    TAG: ClassVar[str] = "square"
    description: ClassVar[str] = "square wave (duty cycle), zero derivatives"
    amplitude: float
    frequency_hz: float
    offset: float = 0.0
    duty: float = 0.5
    phase: float = 0.0

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if self.frequency_hz <= 0:
            out.append(("frequency_hz", "must be > 0"))
        if not 0.0 < self.duty < 1.0:
            out.append(("duty", "must be in (0, 1)"))
        return out

    def evaluate(self, t: np.ndarray) -> Trajectory:
        frac = np.mod(self.frequency_hz * t + self.phase / (2 * math.pi), 1.0)
        y = self.offset + np.where(frac < self.duty, self.amplitude, -self.amplitude)
        z = np.zeros_like(y)
        return y, z, z.copy()


@register_signal
@dataclass(frozen=True)
class Steps(Signal):
    """Piecewise constant: ``values[i]`` from ``times[i]`` on (before ``times[0]``: ``initial``)."""

    TAG: ClassVar[str] = "steps"
    description: ClassVar[str] = "piecewise-constant steps at given times"
    times: tuple[float, ...]
    values: tuple[float, ...]
    initial: float = 0.0

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if len(self.times) != len(self.values):
            out.append(("values", f"needs one value per time ({len(self.times)}), got {len(self.values)}"))
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            out.append(("times", "must be strictly increasing"))
        return out

    def evaluate(self, t: np.ndarray) -> Trajectory:
        levels = np.r_[self.initial, self.values]
        y = levels[np.searchsorted(np.asarray(self.times), t, side="right")]
        z = np.zeros_like(y, dtype=float)
        return y.astype(float), z, z.copy()


@register_signal
@dataclass(frozen=True)
class Ramp(Signal):
    """Linear from ``start_value`` at ``start_time`` to ``end_value`` at ``end_time``, flat outside."""

    TAG: ClassVar[str] = "ramp"
    description: ClassVar[str] = "linear ramp between two times, constant outside"
    start_time: float
    end_time: float
    start_value: float
    end_value: float

    def validate(self) -> list[tuple[str, str]]:
        return [("end_time", "must be > start_time")] if self.end_time <= self.start_time else []

    def evaluate(self, t: np.ndarray) -> Trajectory:
        slope = (self.end_value - self.start_value) / (self.end_time - self.start_time)
        inside = (t >= self.start_time) & (t < self.end_time)
        y = np.clip(self.start_value + slope * (t - self.start_time),
                    min(self.start_value, self.end_value), max(self.start_value, self.end_value))
        y = np.where(t < self.start_time, self.start_value, np.where(t >= self.end_time, self.end_value, y))
        return y, np.where(inside, slope, 0.0), np.zeros_like(y)


@register_signal
@dataclass(frozen=True)
class SmoothStep(Signal):
    """Quintic smooth step from ``start_value`` to ``end_value`` over ``[time, time + duration]``.

    ``s = 10 x^3 - 15 x^4 + 6 x^5`` with ``x = (t - time)/duration``: continuous up to the
    second derivative, so controllers fed its acceleration see no impulse.
    """

    TAG: ClassVar[str] = "smooth_step"
    description: ClassVar[str] = "quintic smooth step (C2) between two values"
    time: float
    duration: float
    start_value: float
    end_value: float

    def validate(self) -> list[tuple[str, str]]:
        return [("duration", "must be > 0")] if self.duration <= 0 else []

    def evaluate(self, t: np.ndarray) -> Trajectory:
        x = np.clip((t - self.time) / self.duration, 0.0, 1.0)
        inside = (t > self.time) & (t < self.time + self.duration)
        d = self.end_value - self.start_value
        s = x**3 * (10 - 15 * x + 6 * x * x)
        ds = np.where(inside, 30 * x * x * (1 - x) ** 2, 0.0) / self.duration
        dds = np.where(inside, 60 * x * (1 - x) * (1 - 2 * x), 0.0) / self.duration**2
        return self.start_value + d * s, d * ds, d * dds


@register_signal
@dataclass(frozen=True)
class Sum(Signal):
    """Sum of signals (``terms``), each optionally scaled by the matching ``gains`` entry."""

    TAG: ClassVar[str] = "sum"
    description: ClassVar[str] = "sum of signals"
    terms: tuple[SignalNode, ...]
    gains: tuple[float, ...] = ()

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if not self.terms:
            out.append(("terms", "needs at least one signal"))
        if self.gains and len(self.gains) != len(self.terms):
            out.append(("gains", f"needs one gain per term ({len(self.terms)})"))
        return out

    def evaluate(self, t: np.ndarray) -> Trajectory:
        gains = self.gains or (1.0,) * len(self.terms)
        y = np.zeros_like(t, dtype=float)
        d1 = np.zeros_like(y)
        d2 = np.zeros_like(y)
        for g, term in zip(gains, self.terms):
            a, b, c = term.evaluate(t)
            y, d1, d2 = y + g * a, d1 + g * b, d2 + g * c
        return y, d1, d2

    def resolve_paths(self, base: Path) -> "Signal":
        return Sum(tuple(x.resolve_paths(base) for x in self.terms), self.gains)


@register_signal
@dataclass(frozen=True)
class Filtered(Signal):
    """A signal through a proper LTI filter ``numerator(s)/denominator(s)`` (unity DC gain advised).

    E.g. the dissertation's pre-filter ``1/(s+1)^2``: ``numerator: [1], denominator: [1, 2, 1]``
    (coefficients in descending powers of s). The filter starts at rest at the input's initial
    value (steady state), is simulated exactly on the time grid (zero-order hold of the input
    between grid points; use a grid finer than the signal's content), and its first two
    derivatives come from the state-space output ``C x``, ``C A x + C B u``, ... for filters of
    relative degree >= 2 (numerically differentiated otherwise).
    """

    TAG: ClassVar[str] = "filtered"
    description: ClassVar[str] = "signal through an LTI filter num(s)/den(s), e.g. 1/(s+1)^2"
    of: SignalNode
    numerator: tuple[float, ...]
    denominator: tuple[float, ...]

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if not self.denominator or self.denominator[0] == 0:
            out.append(("denominator", "leading coefficient must be nonzero"))
        elif len(self.numerator) > len(self.denominator):
            out.append(("numerator", "filter must be proper (numerator degree <= denominator degree)"))
        elif np.any(np.real(np.roots(self.denominator)) >= 0):
            out.append(("denominator", f"filter must be stable (Hurwitz); roots {np.roots(self.denominator)}"))
        return out

    def evaluate(self, t: np.ndarray) -> Trajectory:
        from scipy import signal as sps  # here, not at import: protocol validation never needs it

        u, _, _ = self.of.evaluate(t)
        A, B, C, D = sps.tf2ss(self.numerator, self.denominator)
        n = A.shape[0]
        dc = float(np.polyval(self.numerator, 0.0) / np.polyval(self.denominator, 0.0))
        # Initial state: steady state for the initial input.
        x0 = -np.linalg.solve(A, B[:, 0] * u[0]) if n else np.zeros(0)
        if t.size < 2:
            y = C @ x0 + D[:, 0] * u[0] if n else dc * u
            return np.atleast_1d(y).astype(float), np.zeros_like(t, dtype=float), np.zeros_like(t, dtype=float)
        dt = np.diff(t)
        if not np.allclose(dt, dt[0], rtol=1e-9, atol=1e-12):
            raise ValueError("filtered signals need a uniform time grid")
        Ad, Bd, *_ = sps.cont2discrete((A, B, C, D), float(dt[0]), method="zoh")
        xs = np.empty((t.size, n))
        x = x0
        for k in range(t.size):
            xs[k] = x
            x = Ad @ x + Bd[:, 0] * u[k]
        y = xs @ C[0] + D[0, 0] * u
        rel_degree = len(self.denominator) - len(np.trim_zeros(np.asarray(self.numerator, float), "f"))
        if rel_degree >= 2:
            d1 = xs @ (C @ A)[0]
            d2 = xs @ (C @ A @ A)[0] + (C @ A @ B)[0, 0] * u
        else:
            d1 = np.gradient(y, t)
            d2 = np.gradient(d1, t)
        return y, d1, d2

    def resolve_paths(self, base: Path) -> "Signal":
        return Filtered(self.of.resolve_paths(base), self.numerator, self.denominator)


@register_signal
@dataclass(frozen=True)
class CsvTrajectory(Signal):
    """A trajectory read from a CSV (or OpenSim ``.mot``/``.sto``) file, interpolated.

    ``column`` names the value column, ``time_column`` the time column (default ``time``).
    ``interpolation: cubic`` (default) gives continuous first and second derivatives; ``linear``
    holds piecewise-constant slopes. Outside the file's time span the end values are held.
    Relative paths are relative to the protocol file. ``lowpass_hz`` optionally filters the data
    first (zero-phase 2nd-order Butterworth, as OpenSim's tools low-pass kinematics).
    """

    TAG: ClassVar[str] = "csv"
    description: ClassVar[str] = "trajectory from a CSV/.mot file, interpolated"
    path: str
    column: str
    time_column: str = "time"
    interpolation: Literal["cubic", "linear"] = "cubic"
    lowpass_hz: float | None = None

    def validate(self) -> list[tuple[str, str]]:
        p = Path(self.path)
        if not p.is_absolute():
            return []  # checked once resolved against the protocol's folder
        if not p.exists():
            return [("path", f"file not found: {p}")]
        try:
            table = read_table(p)
        except ValueError as exc:
            return [("path", str(exc))]
        out = table_problems(table, self.time_column, self.column, p.name)
        if not out and self.lowpass_hz is not None:
            out = lowpass_problems(np.asarray(table[self.time_column], float), self.lowpass_hz, p.name)
        return out

    def resolve_paths(self, base: Path) -> "Signal":
        p = Path(self.path)
        if p.is_absolute():
            return self
        return CsvTrajectory(str((base / p).resolve()), self.column, self.time_column, self.interpolation,
                             self.lowpass_hz)

    def evaluate(self, t: np.ndarray) -> Trajectory:
        from scipy import interpolate, signal as sps  # here, not at import: validation never needs it

        table = read_table(Path(self.path))
        tt = np.asarray(table[self.time_column], float)
        yy = np.asarray(table[self.column], float)
        if self.lowpass_hz is not None:
            fs = 1.0 / float(np.median(np.diff(tt)))
            b, a = sps.butter(2, self.lowpass_hz / (fs / 2.0))
            yy = sps.filtfilt(b, a, yy)
        tc = np.clip(t, tt[0], tt[-1])
        inside = (t >= tt[0]) & (t <= tt[-1])
        if self.interpolation == "cubic":
            spline = interpolate.CubicSpline(tt, yy, bc_type="natural")
            return spline(tc), np.where(inside, spline(tc, 1), 0.0), np.where(inside, spline(tc, 2), 0.0)
        y = np.interp(tc, tt, yy)
        slope = np.gradient(yy, tt)
        return y, np.where(inside, np.interp(tc, tt, slope), 0.0), np.zeros_like(y)


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV file or an OpenSim storage (``.mot``/``.sto``: header up to a line
    ``endheader``). ``ValueError`` with a short message (no file contents beyond column names)
    when the file cannot be read as a table."""
    from io import StringIO

    import pandas as pd

    from fes_bench.errors import ConfigError
    from fes_bench.protocol.yaml_io import read_text

    try:
        text = read_text(path, "table")
    except ConfigError as exc:
        raise ValueError(exc.problems[0][1]) from None
    lines = text.splitlines()
    header_end = next((i for i, line in enumerate(lines[:1000]) if line.strip() == "endheader"), None)
    try:
        if header_end is not None:
            df = pd.read_csv(StringIO("\n".join(lines[header_end + 1:])), sep=r"\s+")
        else:
            df = pd.read_csv(StringIO(text))
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ValueError(f"cannot read {path.name} as a table: {str(exc)[:200]}") from None
    return {str(c): df[c].to_numpy() for c in df.columns}


def _names(columns: Sequence[str]) -> str:
    shown = [c if len(c) <= 40 else c[:37] + "..." for c in list(columns)[:20]]
    return ", ".join(shown) + (f" (and {len(columns) - 20} more)" if len(columns) > 20 else "")


def lowpass_problems(times: np.ndarray, lowpass_hz: float, name: str) -> list[tuple[str, str]]:
    """Why ``lowpass_hz`` cannot filter a series sampled at ``times`` (s): the cut-off must be
    positive and below the Nyquist frequency of the median sample interval, and the zero-phase
    filter (``filtfilt`` of a 2nd-order Butterworth) needs more than 9 samples."""
    fs = 1.0 / float(np.median(np.diff(times)))
    if not lowpass_hz > 0.0:
        return [("lowpass_hz", f"{lowpass_hz!r} Hz must be > 0")]
    if lowpass_hz >= fs / 2.0:
        return [("lowpass_hz", f"{lowpass_hz:g} Hz is not below the Nyquist frequency {fs / 2.0:.6g} Hz of {name} "
                               f"(sampled at {fs:.6g} Hz)")]
    if times.size < 10:
        return [("lowpass_hz", f"{name} has {times.size} rows; the zero-phase low-pass needs at least 10")]
    return []


def table_problems(table: Mapping[str, np.ndarray], time_column: str, column: str, name: str
                   ) -> list[tuple[str, str]]:
    """What makes a trajectory table unusable: missing or non-numeric columns, fewer than two
    rows, non-finite or absurd (> 1e6) values, times not strictly increasing."""
    out = []
    for key, col in (("time_column", time_column), ("column", column)):
        if col not in table:
            out.append((key, f"no column {col[:40]!r} in {name}; columns: {_names(tuple(table))}"))
    if out:
        return out
    arrays = {}
    for key, col in (("time_column", time_column), ("column", column)):
        try:
            a = np.asarray(table[col], dtype=float)
        except (TypeError, ValueError):
            out.append((key, f"column {col!r} of {name} holds non-numeric values"))
            continue
        if a.size < 2:
            out.append((key, f"{name} has {a.size} data row(s); a trajectory needs at least 2"))
        elif not np.all(np.isfinite(a)):
            out.append((key, f"column {col!r} of {name} holds NaN or infinite values (row {int(np.argmin(np.isfinite(a))) + 1})"))
        elif np.max(np.abs(a)) > 1e6:
            out.append((key, f"column {col!r} of {name} holds values beyond 1e6 (max |x| = {np.max(np.abs(a)):.3g})"))
        arrays[key] = a
    tt = arrays.get("time_column")
    if tt is not None and tt.size >= 2 and np.all(np.isfinite(tt)) and not np.all(np.diff(tt) > 0):
        i = int(np.argmin(np.diff(tt) > 0))
        out.append(("time_column", f"times in {name} must increase strictly (row {i + 2}: {tt[i + 1]:g} after {tt[i]:g})"))
    return out
