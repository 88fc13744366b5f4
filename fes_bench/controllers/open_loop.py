"""Open-loop excitation patterns: one signal per muscle (e.g. the engine's validation cases)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Mapping

import numpy as np

from fes_bench.protocol.schema import empty_mapping
from fes_bench.protocol.signals import SignalNode
from fes_bench.controllers.base import Controller, ControllerContext, Observation, ReferenceSample, register_controller


@dataclass(frozen=True)
class OpenLoopParams:
    """``excitations``: per muscle a signal of time in excitation units (e.g.
    ``{sine: {offset: 0.3, amplitude: 0.2, frequency_hz: 0.5}}``); unlisted muscles get 0."""

    excitations: Mapping[str, SignalNode] = field(default_factory=empty_mapping)

    def validate(self) -> list[tuple[str, str]]:
        from arm_models.arm26 import ARM26_MUSCLES

        return [(f"excitations.{m}", f"unknown muscle; muscles: {', '.join(ARM26_MUSCLES)}")
                for m in self.excitations if m not in ARM26_MUSCLES]


@register_controller
class OpenLoop(Controller):
    """Prescribed excitations ``u_i(t)``; no feedback (it observes nothing)."""

    name: ClassVar[str] = "open_loop"
    description: ClassVar[str] = "prescribed per-muscle excitation patterns (no feedback)"
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle",)
    needs_reference: ClassVar[bool] = False
    Params = OpenLoopParams

    def __init__(self, params: OpenLoopParams, context: ControllerContext):
        super().__init__(params, context)
        self.p = params

    def precompute(self, t: np.ndarray) -> np.ndarray:
        """Commands on the whole time grid at once, shape (len(t), n_muscles)."""
        out = np.zeros((t.size, len(self.context.muscles)))
        for i, m in enumerate(self.context.muscles):
            if m in self.p.excitations:
                out[:, i] = self.p.excitations[m].evaluate(t)[0]
        return out

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        return self.precompute(np.array([obs.t]))[0]
