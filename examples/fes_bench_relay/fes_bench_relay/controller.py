"""``relay``: a bang-bang FES controller with hysteresis, as a user's own plug-in.

The command on each controlled joint is ``feedforward + level`` once the angle error
``e = r - y`` exceeds ``+band``, ``feedforward - level`` once it falls below ``-band``, and keeps
its last value in between (hysteresis, so sensor noise does not chatter the stimulator);
``feedforward`` is the level that holds the arm against gravity. The protocol's mapping splits
the signed command into agonist and antagonist excitations.

How a plug-in is written: a frozen, typed ``Params`` dataclass (parsed by fes-bench's strict
loader, so unknown keys and wrong types are refused at ``fes-bench validate`` with the key
path), a ``Controller`` subclass, and an entry point in the ``fes_bench.controllers`` group
(this package's ``pyproject.toml``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fes_bench.controllers.base import Controller, ControllerContext, Observation, ReferenceSample


@dataclass(frozen=True)
class RelayParams:
    """``level``: relay amplitude in [0, 1]; ``band``: hysteresis half-width, rad;
    ``feedforward``: constant command in [-1, 1] the relay switches about."""

    level: float = 0.1
    band: float = math.radians(1.0)
    feedforward: float = 0.0

    def validate(self) -> list[tuple[str, str]]:
        out = []
        if not 0.0 < self.level <= 1.0:
            out.append(("level", "must be in (0, 1]"))
        if self.band < 0.0:
            out.append(("band", "must be >= 0 rad"))
        if not -1.0 <= self.feedforward <= 1.0:
            out.append(("feedforward", "must be in [-1, 1]"))
        return out


class Relay(Controller):
    name: ClassVar[str] = "relay"
    description: ClassVar[str] = "relay with hysteresis on the joint angle (example plug-in)"
    command_kinds: ClassVar[tuple[str, ...]] = ("joint",)
    Params = RelayParams

    def __init__(self, params: RelayParams, context: ControllerContext):
        super().__init__(params, context)
        self._v = np.zeros(len(context.joints))

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        self._v[:] = 0.0

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        e = ref.r - obs.q
        p = self.params
        self._v = np.where(e > p.band, p.level, np.where(e < -p.band, -p.level, self._v))
        return p.feedforward + self._v
