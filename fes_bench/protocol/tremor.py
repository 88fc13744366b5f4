"""The protocol's ``tremor`` block: the tremor-model base type and its registry.

A tremor model is a frozen dataclass (its fields are the block's keys) registered under its
``TAG``; a protocol's ``tremor`` block is one tagged node, ``{oscillatory_drive: {...}}``.
The built-in generators live in ``fes_bench.drives.tremor`` and register on import (the
loader, ``fes_bench.run.load``, imports them); plug-ins register the same way.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Sequence

import numpy as np

from arm_models.arm26 import ARM26_MUSCLES
from fes_bench.protocol.schema import Tagged
from fes_bench.registry import Registry

TREMOR_MODELS: Registry[type["TremorModel"]] = Registry("tremor model", entry_points="fes_bench.tremor_models")
TREMOR_NODE = Annotated[Any, Tagged("tremor model", TREMOR_MODELS.__getitem__, TREMOR_MODELS.names)]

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

    def check(self, protocol: Any) -> list[tuple[str, str]]:
        """Cross-checks against the protocol (a ``fes_bench.protocol.spec.Protocol``): muscle and
        joint names."""
        out = []
        for group in ("agonists", "antagonists"):
            for i, m in enumerate(getattr(self, group, ())):
                if m not in ARM26_MUSCLES:
                    out.append((f"{self.TAG}.{group}[{i}]", f"unknown muscle {m!r}; muscles: {', '.join(ARM26_MUSCLES)}"))
        return out

    @property
    def frequency(self) -> float | None:
        return getattr(self, "frequency_hz", None)
