"""A baseline PID on each controlled joint angle, emitting a signed virtual command.

``v = kp e + ki \\int e dt + kd de_f/dt`` with ``e = r - y`` (rad) and the derivative of the
measurement low-passed (first order, ``derivative_filter_time`` s) so sensor noise is not
amplified; derivative on the measurement (no kick on reference steps); the integrator is
frozen while the command saturates (conditional integration anti-windup). The command is
saturated to [-1, 1] and mapped to agonist/antagonist excitations by the protocol.

One period is ``pid_kernel`` (numba) over a state vector, called by ``compute`` and, through
``compiled_step``, by the runner's compiled loop (``fes_bench.run.compiled_loops``): both paths
run the same compiled operations, so their results are identical bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from muscles.jit import kernel

from fes_bench.controllers.base import (CompiledStep, Controller, ControllerContext, Observation, ReferenceSample,
                                        register_controller)

#: ``pid_kernel``'s constants, in ``blob``: kp, ki, kd, the derivative filter's alpha, dt,
#: feedforward, limit.
_B_KP, _B_KI, _B_KD, _B_ALPHA, _B_DT, _B_FF, _B_LIMIT = range(7)
#: The state vector, ``n`` joints: integral, previous measurement, filtered derivative of the
#: measurement, command (saturated), error; each ``n`` long, in this order.
_Z_INTEGRAL, _Z_Y_PREV, _Z_DY, _Z_V, _Z_E = range(5)


@kernel
def _sign(x):
    """``np.sign`` of a float (NaN for NaN)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@kernel
def pid_kernel(z, y, applied, r, integrate, ints, blob, metrics):
    """One PID sample: advance the state vector ``z`` (5 n: integral, y_prev, dy, v, e) in place.

    ``y`` the measured angles (rad), ``r`` the reference (rad); ``applied``, ``integrate``,
    ``ints`` and ``metrics`` are unused (``CompiledStep``'s signature). Per joint:
    ``e = r - y``; the measurement's derivative low-passed (``dy += alpha (raw - dy)``);
    ``unsat = kp e + ki (integral + e dt) - kd dy + feedforward`` saturated to the limit;
    the integral grows by ``e dt`` unless the command saturates and ``e`` pushes further out.
    """
    n = y.shape[0]
    kp, ki, kd = blob[_B_KP], blob[_B_KI], blob[_B_KD]
    alpha, dt, ff, limit = blob[_B_ALPHA], blob[_B_DT], blob[_B_FF], blob[_B_LIMIT]
    for i in range(n):
        yi = y[i]
        e = r[i] - yi
        raw = (yi - z[_Z_Y_PREV * n + i]) / dt
        dy = z[_Z_DY * n + i]
        dy = dy + alpha * (raw - dy)
        z[_Z_DY * n + i] = dy
        z[_Z_Y_PREV * n + i] = yi
        integral = z[_Z_INTEGRAL * n + i]
        unsat = kp * e + ki * (integral + e * dt) - kd * dy + ff
        # np.clip: NaN stays NaN
        v = unsat
        if v < -limit:
            v = -limit
        if v > limit:
            v = limit
        # conditional integration: integrate unless saturated and the error pushes further out
        grow = not ((abs(unsat) > limit) and (_sign(e) == _sign(unsat)))
        z[_Z_INTEGRAL * n + i] = integral + (e * dt if grow else 0.0)
        z[_Z_V * n + i] = v
        z[_Z_E * n + i] = e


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
        self.p = p = params
        n = self._n = len(context.joints)
        dt = context.sample_time
        alpha = dt / (p.derivative_filter_time + dt) if p.derivative_filter_time > 0 else 1.0
        self._blob = np.array([p.kp, p.ki, p.kd, alpha, dt, p.feedforward, p.limit], dtype=np.float64)
        self._ints = np.zeros(0, dtype=np.int64)
        # read-only, as the predictor's: the controllers' compiled loop (one for every kernel) and
        # the kernels then compile once for both (a writable array is another type to numba)
        self._blob.setflags(write=False)
        self._ints.setflags(write=False)
        self._acc = np.zeros(0)
        self._z = np.zeros(5 * n)
        # views of the state vector
        self._integral, self._y_prev, self._dy, self._v, self._e = (self._z[s * n:(s + 1) * n] for s in range(5))
        self._internal_index = np.array([[_Z_INTEGRAL * n + i, _Z_E * n + i] for i in range(n)],
                                        dtype=np.int64).reshape(-1)
        # load the compiled kernel now, not in the run's first period (on a scratch state)
        pid_kernel(np.zeros(5 * n), np.zeros(n), self._acc, np.zeros(n), True, self._ints, self._blob, self._acc)

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        self._y_prev[:] = obs.q
        self._dy[:] = 0.0
        self._integral[:] = 0.0

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        pid_kernel(self._z, np.asarray(obs.q, dtype=np.float64), self._acc, np.asarray(ref.r, dtype=np.float64),
                   True, self._ints, self._blob, self._acc)
        return self._v.copy()

    def compiled_step(self) -> CompiledStep | None:
        """``pid_kernel`` over the state vector (the runner's compiled loop)."""
        n = self._n
        return CompiledStep(pid_kernel, self._z, self._ints, self._blob, self._acc,
                            np.arange(_Z_V * n, (_Z_V + 1) * n, dtype=np.int64), self._internal_index,
                            lambda t: None)

    def internals(self):
        out = {}
        for i, j in enumerate(self.context.joints):
            out[f"integral.{j}"] = float(self._integral[i])
            out[f"error.{j}"] = float(self._e[i])
        return out

    def internal_values(self) -> np.ndarray:
        return self._z[self._internal_index]
