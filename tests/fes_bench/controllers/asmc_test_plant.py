"""A small muscle-driven arm for the ASMC tests, independent of the simulation engine.

The two-link arm of the dissertation's Table 2.1 ("physical" parameters) driven by the six
Arm26 muscles: Arm26's MTU lengths and moment arms (``arm_models.arm26.MomentArms``),
the plant's own ``Thelen2003Muscle`` with Arm26's properties, activation and fiber states
advanced by the muscle package's step functions, the arm by semi-implicit Euler. It is a
test fixture (the real plant is the MuJoCo Arm26 of ``fes_bench.plant.engine``), good enough to
check that the chain ASMC -> GRG -> backstepping closes the loop through real muscle
dynamics.
"""

from __future__ import annotations

import math

import numpy as np

from arm_models.arm26 import ARM26_JOINTS, ARM26_MUSCLES, MomentArms, default_spec
from fes_bench.controllers import two_link
from fes_bench.controllers.base import ControllerContext, Observation, ReferenceSample
from muscles import Thelen2003Muscle, Thelen2003Properties

DEG = math.pi / 180.0


def arm26_properties() -> list[Thelen2003Properties]:
    """Arm26's Thelen properties, in ``ARM26_MUSCLES`` order."""
    spec = default_spec()
    return [Thelen2003Properties(name=m, **dict(spec.muscle_properties[m])) for m in ARM26_MUSCLES]


def sine_reference(t: float) -> ReferenceSample:
    """Section 2.2.3's task: shoulder 30 + 20 sin(0.5 t) deg, elbow 70 + 30 sin(t) deg."""
    r = np.array([30.0 + 20.0 * math.sin(0.5 * t), 70.0 + 30.0 * math.sin(t)]) * DEG
    rd = np.array([10.0 * math.cos(0.5 * t), 30.0 * math.cos(t)]) * DEG
    rdd = np.array([-5.0 * math.sin(0.5 * t), -30.0 * math.sin(t)]) * DEG
    return ReferenceSample(r, rd, rdd)


class MuscleArmPlant:
    """Table 2.1's physical arm with Arm26 muscles; ``step(u, dt)`` holds excitations u."""

    def __init__(self, q0: np.ndarray, activation0: float = 0.05, substeps: int = 2):
        self.arm = two_link.TABLE_2_1_PHYSICAL
        self.muscles = Thelen2003Muscle(arm26_properties())
        self.geometry = MomentArms(default_spec())
        self.substeps = substeps
        self.q = np.array(q0, dtype=float)
        self.qd = np.zeros(2)
        self.a = np.full(6, activation0)
        lmt, _ = self.geometry.at(self.q)
        self.lf = self.muscles.equilibrium(self.a, lmt.copy()).fiber_length.copy()
        self.tendon_force = self.muscles.tendon_force(self.a, self.lf, lmt.copy())

    def observation(self, t: float, applied: np.ndarray) -> Observation:
        return Observation(
            t=t, q=self.q.copy(), applied=applied, q_all=self.q.copy(), qdot_all=self.qd.copy(),
            activation=self.a.copy(), fiber_length=self.lf.copy(), tendon_force=self.tendon_force.copy(),
        )

    def step(self, u: np.ndarray, dt: float) -> None:
        h = dt / self.substeps
        for _ in range(self.substeps):
            self.a = self.muscles.activation_step(self.a, u, h)
            lmt, arms = self.geometry.at(self.q)
            lmt, arms = lmt.copy(), arms.copy()
            vmt = -(arms @ self.qd)
            self.lf = self.muscles.fiber_step(self.a, self.lf, lmt, vmt, h)
            self.tendon_force = self.muscles.tendon_force(self.a, self.lf, lmt, vmt)
            tau = arms.T @ self.tendon_force
            self.qd = self.qd + h * two_link.forward_dynamics(self.arm, self.q, self.qd, tau)
            self.q = self.q + h * self.qd


def muscle_context(sample_time: float = 1e-3, moment_arms=None) -> ControllerContext:
    """Context for the ``asmc`` controller on this plant (own nominal geometry object)."""
    geometry = MomentArms(default_spec()) if moment_arms is None else moment_arms
    return ControllerContext(
        joints=ARM26_JOINTS, muscles=ARM26_MUSCLES, sample_time=sample_time, command_kind="muscle",
        free_joints=ARM26_JOINTS, extras={"moment_arms": geometry.at, "muscle_properties": arm26_properties()},
    )


def run_closed_loop(controller, plant: MuscleArmPlant, duration: float, reference=sine_reference):
    """Run ``controller`` on ``plant``; returns (t, error (N, 2) rad, excitations (N, 6))."""
    dt = controller.context.sample_time
    n = int(round(duration / dt))
    errors = np.empty((n, 2))
    excitations = np.empty((n, 6))
    applied = np.zeros(6)
    for k in range(n):
        t = k * dt
        obs = plant.observation(t, applied)
        ref = reference(t)
        if k == 0:
            controller.reset(obs, ref)
        u = np.clip(controller.compute(obs, ref), 0.0, 1.0)
        errors[k] = plant.q - ref.r
        excitations[k] = u
        plant.step(u, dt)
        applied = u
    return np.arange(n) * dt, errors, excitations



def feasible_reference(t: float) -> ReferenceSample:
    """A task the Arm26 muscles can hold on Table 2.1's arm: shoulder 10 + 5 sin(0.5 t) deg,
    elbow 60 + 20 sin(t) deg (at shoulder 30 deg, elbow 70 deg TRIlong's passive force
    leaves the shoulder flexors short of the static gravity moment)."""
    r = np.array([10.0 + 5.0 * math.sin(0.5 * t), 60.0 + 20.0 * math.sin(t)]) * DEG
    rd = np.array([2.5 * math.cos(0.5 * t), 20.0 * math.cos(t)]) * DEG
    rdd = np.array([-1.25 * math.sin(0.5 * t), -20.0 * math.sin(t)]) * DEG
    return ReferenceSample(r, rd, rdd)
