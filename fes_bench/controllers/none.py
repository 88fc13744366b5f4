"""``none``: no FES at all (the patient alone), e.g. the no-FES twin of a tremor protocol."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fes_bench.controllers.base import Controller, Observation, ReferenceSample, register_controller


@dataclass(frozen=True)
class NoParams:
    """``none`` takes no parameters (any key is refused)."""


@register_controller
class NoFES(Controller):
    name: ClassVar[str] = "none"
    description: ClassVar[str] = "no stimulation (zero FES excitation)"
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle",)
    needs_reference: ClassVar[bool] = False
    Params = NoParams

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        return np.zeros(len(self.context.muscles))
