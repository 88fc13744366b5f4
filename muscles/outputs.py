"""The slots of a muscle evaluation's output vector and the quantities they hold.

Every model's ``evaluate`` kernel fills the ``O_*`` slots of an ``N_OUT`` vector;
``MuscleQuantities`` is the same as named arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Slots of the evaluation output vector.
O_TENDON_FORCE = 0
O_FIBER_LENGTH = 1
O_FIBER_VELOCITY = 2
O_PENNATION = 3
O_TENDON_LENGTH = 4
O_ACTIVE_FIBER_FORCE = 5  # a f_al f_v F0 (along the fiber), OpenSim getActiveFiberForce
O_PASSIVE_FIBER_FORCE = 6  # passive (and, for Millard, damping) force along the fiber
O_FAL = 7
O_FV = 8
O_FPE = 9
O_FSE = 10
N_OUT = 11


@dataclass(frozen=True)
class MuscleQuantities:
    """Muscle quantities at a state, each of shape ``(..., n_muscles)`` (SI units)."""

    tendon_force: np.ndarray
    fiber_length: np.ndarray
    fiber_velocity: np.ndarray
    pennation_angle: np.ndarray
    tendon_length: np.ndarray
    active_fiber_force: np.ndarray
    passive_fiber_force: np.ndarray
    active_force_length_multiplier: np.ndarray
    force_velocity_multiplier: np.ndarray
    passive_force_multiplier: np.ndarray
    tendon_force_multiplier: np.ndarray

    @classmethod
    def from_out(cls, out: np.ndarray) -> "MuscleQuantities":
        return cls(*(out[..., k] for k in range(N_OUT)))
