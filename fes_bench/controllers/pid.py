"""A baseline PID on each controlled joint angle, emitting a signed virtual command.

``v = kp e + ki \\int e dt + kd de_f/dt`` with ``e = r - y`` (rad) and the derivative of the
measurement low-passed (first order, ``derivative_filter_time`` s) so sensor noise is not
amplified; derivative on the measurement (no kick on reference steps); the integrator is
frozen while the command saturates (conditional integration anti-windup). The command is
saturated to [-1, 1] and mapped to agonist/antagonist excitations by the protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fes_bench.controllers.base import Controller, ControllerContext, Observation, ReferenceSample, register_controller


@dataclass(frozen=True)
class PIDParams:
    """Gains per radian of angle error: kp (1/rad), ki (1/(rad s)), kd (s/rad).

    ``feedforward`` is a constant added to the command (e.g. the gravity-holding level).
    """

    kp: float = 2.0
    ki: float = 4.0
    kd: float = 0.05
    derivative_filter_time: float = 0.01
    feedforward: float = 0.0
    limit: float = 1.0

    def validate(self) -> list[tuple[str, str]]:
        out = [(k, "must be >= 0") for k in ("kp", "ki", "kd", "derivative_filter_time") if getattr(self, k) < 0]
        if not 0 < self.limit <= 1:
            out.append(("limit", "must be in (0, 1]"))
        return out


@register_controller
class PID(Controller):
    name: ClassVar[str] = "pid"
    description: ClassVar[str] = "PID on the measured joint angle -> signed agonist/antagonist command"
    command_kinds: ClassVar[tuple[str, ...]] = ("joint",)
    Params = PIDParams

    def __init__(self, params: PIDParams, context: ControllerContext):
        super().__init__(params, context)
        self.p = params
        n = len(context.joints)
        self._integral = np.zeros(n)
        self._y_prev = np.zeros(n)
        self._dy = np.zeros(n)
        self._v = np.zeros(n)
        self._e = np.zeros(n)

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        self._y_prev = obs.q.copy()
        self._dy[:] = 0.0
        self._integral[:] = 0.0

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        p, dt = self.p, self.context.sample_time
        e = ref.r - obs.q
        raw = (obs.q - self._y_prev) / dt
        alpha = dt / (p.derivative_filter_time + dt) if p.derivative_filter_time > 0 else 1.0
        self._dy += alpha * (raw - self._dy)
        self._y_prev = obs.q.copy()
        unsat = p.kp * e + p.ki * (self._integral + e * dt) - p.kd * self._dy + p.feedforward
        v = np.clip(unsat, -p.limit, p.limit)
        # conditional integration: integrate unless saturated and the error pushes further out
        grow = ~((np.abs(unsat) > p.limit) & (np.sign(e) == np.sign(unsat)))
        self._integral += np.where(grow, e * dt, 0.0)
        self._v, self._e = v, e
        return v

    def internals(self):
        out = {}
        for i, j in enumerate(self.context.joints):
            out[f"integral.{j}"] = float(self._integral[i])
            out[f"error.{j}"] = float(self._e[i])
        return out
