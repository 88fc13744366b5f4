"""The protocol's ``voluntary`` block: the patient's own drive, as configuration.

What each mode does is in ``fes_bench.drives.voluntary`` (the drive built from this block for
a run): ``co_contraction``, ``hold_posture``, ``feedforward``, plus an optional slow
``posture_loop``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Mapping

import numpy as np

from arm_models.arm26 import ARM26_JOINTS, ARM26_MUSCLES
from fes_bench.protocol.schema import empty_mapping
from fes_bench.protocol.signals import SignalNode



@dataclass(frozen=True)
class LoopMapping:
    agonists: tuple[str, ...]
    antagonists: tuple[str, ...] = ()


#: The posture loop's default muscle groups: the elbow through its monoarticular muscles, the
#: shoulder through BIClong against TRIlong (in Arm26 BICshort depresses the shoulder above ~8 deg
#: elevation, so it is no elevator).
DEFAULT_LOOP_MAPPING = {"r_elbow_flex": LoopMapping(("BRA",), ("TRIlat", "TRImed")),
                        "r_shoulder_elev": LoopMapping(("BIClong",), ("TRIlong",))}


@dataclass(frozen=True)
class PostureLoop:
    """Low-gain PD on the delayed angle error: excitation per rad (kp) and per rad/s (kd)."""

    kp: float = 0.4
    kd: float = 0.04
    delay: float = 0.1
    derivative_filter_time: float = 0.03
    mapping: Mapping[str, LoopMapping] = field(default_factory=empty_mapping)

    def validate(self) -> list[tuple[str, str]]:
        return [(k, "must be >= 0") for k in ("kp", "kd", "delay", "derivative_filter_time") if getattr(self, k) < 0]


@dataclass(frozen=True)
class TargetConfig:
    """Intended trajectory of one joint (units explicit), for holding and for the loop."""

    units: Literal["deg", "rad"]
    signal: SignalNode


@dataclass(frozen=True)
class VoluntaryConfig:
    """The ``voluntary`` block (see module docstring).

    Attributes:
        mode: ``co_contraction``, ``hold_posture`` or ``feedforward``.
        level: constant excitation added to ``muscles`` (all muscles when empty).
        muscles: muscles ``level`` applies to.
        target: intended trajectory per joint (default: the initial posture, held).
        pattern: feed-forward excitation signal per muscle (mode ``feedforward``).
        posture_loop: optional slow PD loop with neural delay.
        hold_samples_hz: rate at which the holding excitations are computed along the target.
        preservation_cutoff_hz: low-pass cutoff separating voluntary motion from tremor in the
            voluntary-preservation metric.
    """

    mode: Literal["co_contraction", "hold_posture", "feedforward"] = "hold_posture"
    level: float = 0.0
    muscles: tuple[str, ...] = ()
    target: Mapping[str, TargetConfig] | None = None
    pattern: Mapping[str, SignalNode] = field(default_factory=empty_mapping)
    posture_loop: PostureLoop | None = None
    hold_samples_hz: float = 20.0
    preservation_cutoff_hz: float = 2.0

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if not 0 <= self.level <= 1:
            out.append(("level", "must be in [0, 1]"))
        if self.hold_samples_hz <= 0:
            out.append(("hold_samples_hz", "must be > 0"))
        if self.preservation_cutoff_hz <= 0:
            out.append(("preservation_cutoff_hz", "must be > 0"))
        if self.mode == "feedforward" and not self.pattern:
            out.append(("pattern", "mode feedforward needs a pattern (signal per muscle)"))
        return out

    def check(self, protocol: Any) -> list[tuple[str, str]]:
        """Cross-checks against the protocol (a ``fes_bench.protocol.spec.Protocol``)."""
        out = []
        for i, m in enumerate(self.muscles):
            if m not in ARM26_MUSCLES:
                out.append((f"muscles[{i}]", f"unknown muscle {m!r}; muscles: {', '.join(ARM26_MUSCLES)}"))
        for m in self.pattern:
            if m not in ARM26_MUSCLES:
                out.append((f"pattern.{m}", f"unknown muscle; muscles: {', '.join(ARM26_MUSCLES)}"))
        for j in (self.target or {}):
            if j not in protocol.free_joints:
                out.append((f"target.{j}", f"not a free joint; free joints: {', '.join(protocol.free_joints)}"))
        if self.posture_loop is not None:
            for j, mp in self.posture_loop.mapping.items():
                if j not in ARM26_JOINTS:
                    out.append((f"posture_loop.mapping.{j}", "unknown joint"))
                for g in ("agonists", "antagonists"):
                    for i, m in enumerate(getattr(mp, g)):
                        if m not in ARM26_MUSCLES:
                            out.append((f"posture_loop.mapping.{j}.{g}[{i}]", f"unknown muscle {m!r}"))
        return out

    def target_radians(self, joint: str, t: np.ndarray) -> np.ndarray:
        tc = (self.target or {})[joint]
        y = tc.signal.evaluate(t)[0]
        return np.radians(y) if tc.units == "deg" else y
