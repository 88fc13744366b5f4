"""Static feasibility: can the plant's own muscles hold a posture against gravity?

At rest (zero joint and fiber velocities) muscle ``i`` at posture ``q`` delivers a tendon force
``F_i`` between its static-equilibrium force at the minimum activation (passive, plus the floor
activation) and at full activation, and the joints see ``tau = R(q)' F`` (``R`` the moment arms,
OpenSim's sign ``r = -dL/dq``). The posture can be held when some ``F`` in that box balances
the generalized force gravity asks for, ``R' F = G(q)`` with ``G = qfrc_bias - qfrc_passive``
at rest (MuJoCo). Whether such an ``F`` exists, and how much net moment each joint has to spare
while the others are balanced, are linear programs (``scipy.optimize.linprog``).

Muscles the controller cannot excite (outside its mapping) stay at their minimum activation:
their passive forces load the joints but they cannot help.

This is what tells a tracking failure from a physically unreachable reference (the Millard
elbow above ~100 deg, the Arm26 shoulder above ~25 deg), in tests and reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Sequence

import mujoco
import numpy as np

from arm_models.arm26 import ARM26_JOINTS, ARM26_MUSCLES, MomentArms
from muscles.properties import P_MINIMUM_ACTIVATION

if TYPE_CHECKING:
    from fes_bench.protocol.spec import Protocol
    from fes_bench.plant.engine import Engine


@dataclass(frozen=True)
class HoldingCapacity:
    """Static moment capacity of the muscles at one posture.

    Attributes:
        joints: the free joints, in the engine's order.
        muscles: the engine's muscles.
        posture: (J,) rad.
        gravity_torque: (J,) N m the muscles must supply to hold the posture at rest.
        moment_arms: (M, J) m, OpenSim's sign.
        mtu_length: (M,) m, musculotendon lengths at the posture.
        force_min, force_max: (M,) N, static tendon force at minimum and at full activation
            (equal for muscles that cannot be excited).
        max_torque, min_torque: (J,) N m, the largest and smallest net muscle moment at each
            joint while every other joint is held in balance (``nan`` when they cannot be).
        holdable: some admissible force pattern balances gravity at every joint.
    """

    joints: tuple[str, ...]
    muscles: tuple[str, ...]
    posture: np.ndarray
    gravity_torque: np.ndarray
    moment_arms: np.ndarray
    mtu_length: np.ndarray
    force_min: np.ndarray
    force_max: np.ndarray
    max_torque: np.ndarray
    min_torque: np.ndarray
    holdable: bool

    @property
    def margin(self) -> np.ndarray:
        """(J,) N m, ``min(max_torque - G, G - min_torque)``: negative where gravity cannot be
        balanced (``nan`` where the other joints cannot be)."""
        return np.minimum(self.max_torque - self.gravity_torque, self.gravity_torque - self.min_torque)


class StaticArm:
    """Static moment capacity of a built plant (``Engine``), posture by posture.

    Args:
        engine: the plant (its model overrides, locked joints and muscle model are used).
        excitable: muscles that may be activated (default: all); the others stay at their
            minimum activation.
    """

    def __init__(self, engine: "Engine", excitable: Sequence[str] | None = None):
        if engine.muscles is None:
            raise ValueError("feasibility: the engine has no muscles (torque-actuated model)")
        self.engine = engine
        self.joints: tuple[str, ...] = tuple(engine.joint_names)
        self.muscles: tuple[str, ...] = tuple(engine.muscle_names)
        names = self.muscles if excitable is None else tuple(excitable)
        unknown = [m for m in names if m not in self.muscles]
        if unknown:
            raise ValueError(f"feasibility: excitable muscle(s) {unknown} not in the plant; muscles: {self.muscles}")
        self.excitable = np.array([m in names for m in self.muscles])
        self._data = mujoco.MjData(engine.model)
        self._arms = MomentArms(engine.arm.spec)
        self._order = np.array([ARM26_MUSCLES.index(m) for m in self.muscles])
        self._jcols = np.array([ARM26_JOINTS.index(j) for j in self.joints])
        self._locked = dict(engine.arm.spec.locked_joints)
        self._a_min = np.asarray(engine.muscles.params[:, P_MINIMUM_ACTIVATION], dtype=float)

    def _posture(self, posture: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
        if isinstance(posture, Mapping):
            missing = [j for j in self.joints if j not in posture]
            extra = [j for j in posture if j not in self.joints]
            if missing or extra:
                raise ValueError(
                    f"feasibility: posture must give every free joint {self.joints} (rad); "
                    f"missing {missing}, not free {extra}"
                )
            q = np.array([float(posture[j]) for j in self.joints])
        else:
            q = np.asarray(posture, dtype=float).reshape(-1)
            if q.shape != (len(self.joints),):
                raise ValueError(f"feasibility: posture must have {len(self.joints)} angles {self.joints} (rad), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"feasibility: posture must be finite, got {q.tolist()}")
        return q

    def gravity_torque(self, posture: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
        """(J,) N m the muscles must supply at rest: ``qfrc_bias - qfrc_passive`` at zero speed."""
        q = self._posture(posture)
        m, d = self.engine.model, self._data
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[self.engine._qadr] = q
        mujoco.mj_forward(m, d)
        dadr = self.engine._dadr
        return d.qfrc_bias[dadr] - d.qfrc_passive[dadr]

    def capacity(self, posture: Mapping[str, float] | Sequence[float] | np.ndarray) -> HoldingCapacity:
        """The static moment capacity at ``posture`` (free joints, rad)."""
        from scipy import optimize  # here, not at import: loading a protocol never needs it
        q = self._posture(posture)
        full = np.array([self._locked.get(j, 0.0) for j in ARM26_JOINTS])
        full[self._jcols] = q
        lengths, arms = self._arms.at(full)
        lmt = lengths[self._order].copy()
        r = arms[np.ix_(self._order, self._jcols)].copy()
        muscles = self.engine.muscles
        f_min = muscles.equilibrium(self._a_min, lmt).tendon_force
        a_full = np.where(self.excitable, 1.0, self._a_min)
        f_max = muscles.equilibrium(a_full, lmt).tendon_force
        g = self.gravity_torque(q)
        bounds = list(zip(f_min, f_max))
        nj = len(self.joints)
        hi = np.full(nj, np.nan)
        lo = np.full(nj, np.nan)
        for j in range(nj):
            others = [k for k in range(nj) if k != j]
            a_eq = r[:, others].T if others else None
            b_eq = g[others] if others else None
            for sign, out in ((-1.0, hi), (1.0, lo)):
                res = optimize.linprog(sign * r[:, j], A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
                if res.status == 0:
                    out[j] = float(r[:, j] @ res.x)
        feasible = optimize.linprog(np.zeros(len(lmt)), A_eq=r.T, b_eq=g, bounds=bounds, method="highs")
        return HoldingCapacity(
            joints=self.joints,
            muscles=self.muscles,
            posture=q,
            gravity_torque=g,
            moment_arms=r,
            mtu_length=lmt,
            force_min=f_min,
            force_max=f_max,
            max_torque=hi,
            min_torque=lo,
            holdable=bool(feasible.status == 0),
        )

    def holdable_range(
        self, joint: str, angles: Sequence[float] | np.ndarray, posture: Mapping[str, float] | None = None
    ) -> tuple[float, float]:
        """The smallest and largest holdable angle (rad) of ``joint`` among ``angles``, the
        other free joints at ``posture`` (rad); ``(nan, nan)`` when none is holdable.

        A scan, so the answer is as fine as ``angles``: holdable angles between the two need
        not form one interval in general (they do for the Arm26 joints examined here).
        """
        if joint not in self.joints:
            raise ValueError(f"feasibility: joint {joint!r} is not free; free joints: {self.joints}")
        base = {j: 0.0 for j in self.joints}
        if posture is not None:
            base.update({j: float(v) for j, v in posture.items()})
        ok = []
        for a in np.asarray(angles, dtype=float):
            ok.append(self.capacity({**base, joint: float(a)}).holdable)
        held = np.asarray(angles, dtype=float)[np.array(ok, dtype=bool)]
        if held.size == 0:
            return math.nan, math.nan
        return float(held.min()), float(held.max())


def static_arm(protocol: "Protocol", excitable: Sequence[str] | None = None) -> StaticArm:
    """A ``StaticArm`` of the protocol's plant; ``excitable`` defaults to the muscles of the
    controller's mapping (all muscles when it has none)."""
    from fes_bench.plant.build import build_engine

    engine, _ = build_engine(protocol)
    if excitable is None and protocol.controller.mapping:
        mapped: list[str] = []
        for mp in protocol.controller.mapping.values():
            mapped += [m for m in (*mp.agonists, *mp.antagonists) if m not in mapped]
        excitable = mapped
    return StaticArm(engine, excitable)
