"""Tremor generators, tremor metrics, the no-FES twin and the frequency sweep.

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

import copy
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Sequence

import numpy as np
from scipy import signal as sps

from .metrics import band_power, co_contraction_index, lowpass, peak_to_peak
from .registry import Registry
from .schema import Tagged

if TYPE_CHECKING:
    import pandas as pd

    from .config import Protocol
    from .runner import RunResult

TREMOR_MODELS: Registry[type["TremorModel"]] = Registry("tremor model")
TREMOR_NODE = Annotated[Any, Tagged("tremor model", TREMOR_MODELS.get, TREMOR_MODELS.names)]

FLEXORS = ("BRA", "BIClong", "BICshort")
#: Upper edge of the "above the tremor band" power figure (Hz).
HIGH_BAND_TOP_HZ = 100.0
EXTENSORS = ("TRIlat", "TRImed", "TRIlong")


def register_tremor(cls: type["TremorModel"]) -> type["TremorModel"]:
    TREMOR_MODELS.add(cls.TAG, cls)
    return cls


class TremorModel:
    """A tremor generator: excitation drive (N+1, muscles) and joint torque (N+1, joints)."""

    TAG: ClassVar[str]
    description: ClassVar[str]

    def generate(self, t: np.ndarray, muscles: Sequence[str], joints: Sequence[str], rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def validate(self) -> list[tuple[str, str]]:
        return []

    def check(self, protocol: "Protocol") -> list[tuple[str, str]]:
        """Cross-checks against the protocol (muscle and joint names)."""
        from .config import ARM_MUSCLES

        out = []
        for group in ("agonists", "antagonists"):
            for i, m in enumerate(getattr(self, group, ())):
                if m not in ARM_MUSCLES:
                    out.append((f"{self.TAG}.{group}[{i}]", f"unknown muscle {m!r}; muscles: {', '.join(ARM_MUSCLES)}"))
        return out

    @property
    def frequency(self) -> float | None:
        return getattr(self, "frequency_hz", None)


def _onset_ramp(t: np.ndarray, onset: float, ramp: float) -> np.ndarray:
    """0 before ``onset``, a raised-cosine ramp over ``ramp`` s, then 1."""
    if ramp <= 0:
        return (t >= onset).astype(float)
    x = np.clip((t - onset) / ramp, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _slow_noise(t: np.ndarray, bandwidth_hz: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, unit-std Gaussian noise low-passed to ``bandwidth_hz`` (slow modulation)."""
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


# ----------------------------------------------------------------------------- metrics
def tremor_metrics(protocol: "Protocol", df, joints: Sequence[str], twin_df) -> dict[str, Any]:
    """Tremor block of ``metrics.json``: per joint band power (deg^2), peak frequency,
    peak-to-peak amplitude (deg), reduction against the no-FES twin (% and dB), voluntary
    preservation for kinetic protocols; FES cost and co-contraction.

    The analysis window starts after the tremor onset ramp and the metrics settle window.
    """
    band = protocol.metrics.tremor_band_hz
    t = df["time"].to_numpy()
    fs = 1.0 / float(t[1] - t[0])
    tr = protocol.tremor
    start = max(protocol.metrics.settle_window, getattr(tr, "onset", 0.0) + getattr(tr, "ramp", 0.0))
    if t[-1] - start < 1.0:  # a short run (e.g. a smoke test): analyse its second half
        start = float(t[-1]) / 2.0
    sel = t >= start
    out: dict[str, Any] = {"band_hz": list(band), "analysis_start_s": start}
    target_joints = [j for j in (joints or protocol.free_joints) if f"q.{j}" in df]
    for j in target_joints:
        q = np.degrees(df[f"q.{j}"].to_numpy()[sel])
        power, peak, _, _ = band_power(q, fs, band)
        above = (band[1], min(HIGH_BAND_TOP_HZ, 0.45 * fs))
        block: dict[str, Any] = {"band_power_deg2": power, "peak_frequency_hz": peak,
                                 "peak_to_peak_deg": peak_to_peak(q, fs, band),
                                 "mean_angle_deg": float(np.mean(q)),
                                 # power above the tremor band: a controller must not trade
                                 # tremor for faster ringing the band does not see
                                 "above_band_power_deg2": band_power(q, fs, above)[0]}
        if twin_df is not None:
            q0 = np.degrees(twin_df[f"q.{j}"].to_numpy()[sel])
            p0, peak0, _, _ = band_power(q0, fs, band)
            block["no_fes_above_band_power_deg2"] = band_power(q0, fs, above)[0]
            block["no_fes_band_power_deg2"] = p0
            block["no_fes_peak_to_peak_deg"] = peak_to_peak(q0, fs, band)
            block["no_fes_peak_frequency_hz"] = peak0
            block["reduction_percent"] = 100.0 * (1.0 - power / p0) if p0 > 0 else None
            block["reduction_db"] = 10.0 * math.log10(p0 / power) if p0 > 0 and power > 0 else None
        if protocol.voluntary is not None and protocol.voluntary.target is not None and j in protocol.voluntary.target:
            intended = np.degrees(protocol.voluntary.target_radians(j, t))[sel]
            slow = lowpass(q, fs, protocol.voluntary.preservation_cutoff_hz)
            block["voluntary_rms_error_deg"] = float(np.sqrt(np.mean((slow - intended) ** 2)))
        out[j] = block
    fes = {}
    for m in (c.split(".", 1)[1] for c in df.columns if c.startswith("excitation_fes.")):
        x = df[f"excitation_fes.{m}"].to_numpy()[sel]
        fes[m] = {"mean_excitation": float(np.mean(x)), "peak_excitation": float(np.max(x))}
    out["fes"] = fes
    if all(f"excitation.{m}" in df for m in FLEXORS + EXTENSORS):
        flex = sum(df[f"excitation.{m}"].to_numpy()[sel] for m in FLEXORS) / 3
        ext = sum(df[f"excitation.{m}"].to_numpy()[sel] for m in EXTENSORS) / 3
        out["co_contraction_index"] = co_contraction_index(flex, ext)
    return out


def no_fes_twin(protocol: "Protocol") -> "Protocol":
    """The same protocol (same seed, same tremor, same patient drives) with no FES controller."""
    from .config import ControllerConfig

    ctrl = ControllerConfig(name="none", rate_hz=protocol.controller.rate_hz, joints=protocol.controlled_joints)
    return dataclasses.replace(protocol, controller=ctrl, name=protocol.name + "_no_fes")


def attach_tremor_comparison(result: "RunResult") -> None:
    """Run the no-FES twin and add the tremor metrics (with reductions) to ``result``."""
    from .runner import run_protocol

    twin = run_protocol(no_fes_twin(result.protocol), twin=False)
    result.companions["no_fes"] = twin
    # every free joint: a controller on one joint can shake (or steady) the other
    result.metrics["tremor"] = tremor_metrics(result.protocol, result.timeseries, result.protocol.free_joints,
                                              twin.timeseries)


# ----------------------------------------------------------------------------- sweep
def parse_frequencies(spec: str) -> np.ndarray:
    """``START:STOP:STEP`` (inclusive) or a comma list, in Hz."""
    from .cli import UsageError

    try:
        if ":" in spec:
            a, b, c = (float(x) for x in spec.split(":"))
            if c <= 0 or b < a:
                raise ValueError
            return np.round(np.arange(a, b + c / 2, c), 10)
        return np.array([float(x) for x in spec.split(",") if x.strip()])
    except ValueError:
        raise UsageError(f"--frequencies {spec!r}: expected START:STOP:STEP (Hz) or a comma-separated list") from None


def tremor_sweep(protocol_path: str, frequencies: str, controllers: str | None, out: str,
                 sets: Sequence[str], quiet: bool = False) -> int:
    """Suppression against tremor frequency for each controller: ``sweep.csv`` + ``sweep.png``."""
    import pandas as pd

    from .cli import UsageError
    from .config import apply_sets, protocol_from_tree, read_yaml
    from .runner import run_protocol

    freqs = parse_frequencies(frequencies)
    tree = apply_sets(read_yaml(protocol_path), list(sets), protocol_path)
    base = protocol_from_tree(copy.deepcopy(tree), source=protocol_path, base=Path(protocol_path).parent)
    if base.tremor is None or not hasattr(base.tremor, "frequency_hz"):
        raise UsageError(f"{protocol_path}: the sweep needs a tremor block with a frequency_hz")
    variants = dict(base.variants)
    names = [c.strip() for c in controllers.split(",")] if controllers else [v for v in variants if v != "none"]
    if not names:
        names = [base.controller.name]
    rows = []
    for name in names:
        for f in freqs:
            sub = copy.deepcopy(tree)
            sub = _select_variant(sub, name, protocol_path)
            (tag, body), = sub["tremor"].items()
            body = dict(body or {})
            body["frequency_hz"] = float(f)
            sub["tremor"] = {tag: body}
            p = protocol_from_tree(sub, source=protocol_path, base=Path(protocol_path).parent)
            res = run_protocol(p)
            for j in p.free_joints:
                blk = res.metrics.get("tremor", {}).get(j)
                if not blk:
                    continue
                rows.append({"controller": name, "frequency_hz": float(f), "joint": j,
                             "band_power_deg2": blk["band_power_deg2"],
                             "no_fes_band_power_deg2": blk.get("no_fes_band_power_deg2"),
                             "reduction_percent": blk.get("reduction_percent"),
                             "reduction_db": blk.get("reduction_db"),
                             "peak_to_peak_deg": blk["peak_to_peak_deg"]})
            if not quiet:
                last = rows[-1] if rows else {}
                print(f"{name:>10s} {f:5.2f} Hz: reduction {last.get('reduction_percent', float('nan')):6.1f} %")
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame(rows)
    table.to_csv(folder / "sweep.csv", index=False)
    summary = sweep_summary(table)
    summary.to_csv(folder / "sweep_summary.csv", index=False)
    _plot_sweep(table, summary, folder / "sweep.png")
    if not quiet:
        for row in summary.itertuples():
            print(f"{row.controller:>10s} ({row.joint}): "
                  f"{_describe_limit(row.meets_bar_up_to_hz, row.bar_percent, row.sweep_max_hz)}; "
                  f"{_describe_limit(row.helps_up_to_hz, 0.0, row.sweep_max_hz)}")
        print(f"wrote {folder / 'sweep.csv'}, {folder / 'sweep_summary.csv'} and {folder / 'sweep.png'}")
    return 0


SWEEP_BAR_PERCENT = 60.0
"""Reduction the postural bar asks for (issue 6, bar 1); the sweep reports where each controller
stays above it, and where it stops helping at all (reduction 0 %)."""


def last_frequency_above(frequency_hz: np.ndarray, reduction_percent: np.ndarray, level: float) -> float:
    """Highest frequency (Hz) up to which ``reduction_percent`` stays at or above ``level``.

    Scans upwards from the lowest frequency and returns the first downward crossing, linearly
    interpolated between the two sweep points that straddle it; the top of the sweep if the
    reduction never falls below ``level``, NaN if it is below ``level`` from the start.
    """
    f = np.asarray(frequency_hz, dtype=float)
    r = np.asarray(reduction_percent, dtype=float)
    order = np.argsort(f)
    f, r = f[order], r[order]
    if f.size == 0 or not r[0] >= level:
        return float("nan")
    below = np.flatnonzero(~(r >= level))
    if below.size == 0:
        return float(f[-1])
    i = int(below[0])
    return float(f[i - 1] + (level - r[i - 1]) * (f[i] - f[i - 1]) / (r[i] - r[i - 1]))


def sweep_summary(table: pd.DataFrame, bar_percent: float = SWEEP_BAR_PERCENT) -> pd.DataFrame:
    """Per controller and joint: where the reduction stays >= ``bar_percent`` and >= 0 %.

    Columns ``meets_bar_up_to_hz`` and ``helps_up_to_hz`` (see :func:`last_frequency_above`),
    plus the sweep's range, so "up to the top of the sweep" reads as such.
    """
    import pandas as pd

    out = []
    if not table.empty:
        for (name, joint), g in table.groupby(["controller", "joint"], sort=False):
            f, r = g["frequency_hz"].to_numpy(), g["reduction_percent"].to_numpy(dtype=float)
            out.append({"controller": name, "joint": joint, "bar_percent": bar_percent,
                        "meets_bar_up_to_hz": last_frequency_above(f, r, bar_percent),
                        "helps_up_to_hz": last_frequency_above(f, r, 0.0),
                        "sweep_min_hz": float(f.min()), "sweep_max_hz": float(f.max()),
                        "min_reduction_percent": float(np.nanmin(r))})
    return pd.DataFrame(out, columns=["controller", "joint", "bar_percent", "meets_bar_up_to_hz",
                                      "helps_up_to_hz", "sweep_min_hz", "sweep_max_hz",
                                      "min_reduction_percent"])


def _describe_limit(up_to_hz: float, level: float, sweep_max_hz: float) -> str:
    what = "helps (reduction > 0 %)" if level == 0.0 else f"reduction >= {level:g} %"
    if np.isnan(up_to_hz):
        return f"{what} nowhere in the sweep"
    if up_to_hz >= sweep_max_hz:
        return f"{what} over the whole sweep (to {sweep_max_hz:.2f} Hz)"
    return f"{what} up to {up_to_hz:.2f} Hz"


def _select_variant(tree: dict, name: str, source: str) -> dict:
    from .cli import UsageError

    variants = tree.get("variants") or {}
    if name not in variants:
        raise UsageError(f"{source}: no variant {name!r}; variants: {', '.join(variants) or '(none)'}")
    return merge_variant(tree, variants[name])


def merge_variant(tree: dict, variant: dict) -> dict:
    """``tree`` with ``variant`` (a partial protocol tree) merged over it; blocks it names replace."""
    out = copy.deepcopy(tree)
    for key, value in (variant or {}).items():
        out[key] = copy.deepcopy(value)
    return out


def _plot_sweep(table: pd.DataFrame, summary: pd.DataFrame, path: Path) -> None:
    """Reduction against frequency per controller; a marker where each one stops helping."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    limits = {(row.controller, row.joint): row for row in summary.itertuples()}
    if not table.empty:
        for (name, joint), g in table.groupby(["controller", "joint"]):
            (line,) = ax.plot(g["frequency_hz"], g["reduction_percent"], "o-", label=f"{name} ({joint})")
            row = limits[(name, joint)]
            if row.helps_up_to_hz < row.sweep_max_hz:
                ax.axvline(row.helps_up_to_hz, color=line.get_color(), lw=0.8, ls=":")
                ax.annotate(f"{name} stops helping\nabove {row.helps_up_to_hz:.1f} Hz",
                            (row.helps_up_to_hz, 0.0), xytext=(-8, -30), textcoords="offset points",
                            ha="right", fontsize=8, color=line.get_color())
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(SWEEP_BAR_PERCENT, color="0.5", lw=0.8, ls="--", label=f"{SWEEP_BAR_PERCENT:g} % (postural bar)")
    ax.set_xlabel("tremor frequency (Hz)")
    ax.set_ylabel("tremor band power reduction (%)")
    ax.set_title("FES tremor suppression against frequency (below 0: FES amplifies tremor)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
