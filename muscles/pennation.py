"""Constant-thickness (fixed-width) pennation, OpenSim's ``MuscleFixedWidthPennationModel``.

The fiber keeps a constant parallelogram height ``h = l0 sin(alpha0)``, so
``sin(alpha) = h / l_f``. The fiber length has a floor: the length at the maximum pennation
angle, ``h / sin(alpha_max)``, when ``alpha_max > 0`` (zero for an unpennated muscle, exactly
as in OpenSim), and 1% of ``l0`` when ``alpha_max = 0``.
"""

from __future__ import annotations

import math

from muscles.jit import kernel


def pennation_constants(
    optimal_fiber_length: float, pennation_angle_at_optimal: float, maximum_pennation_angle: float
) -> tuple[float, float, float, float]:
    """(height, max sin(alpha), minimum fiber length, minimum fiber length along tendon)."""
    height = optimal_fiber_length * math.sin(pennation_angle_at_optimal)
    max_sin = math.sin(maximum_pennation_angle)
    if maximum_pennation_angle > 1e-8:
        min_length = height / max_sin
    else:
        min_length = 0.01 * optimal_fiber_length
    return height, max_sin, min_length, min_length * math.cos(maximum_pennation_angle)


@kernel
def pennation_angle(
    fiber_length: float,
    pennation_angle_at_optimal: float,
    height: float,
    max_sin: float,
    maximum_pennation_angle: float,
    min_fiber_length: float,
) -> float:
    """Pennation angle (rad) at ``fiber_length`` (m)."""
    if pennation_angle_at_optimal <= 2.220446049250313e-16:
        return 0.0
    if fiber_length > min_fiber_length:
        s = height / fiber_length
        if s < max_sin:
            return math.asin(s)
    return maximum_pennation_angle


@kernel
def fiber_length_from_tendon(
    mtu_length: float, tendon_length: float, height: float, min_fiber_length: float,
    min_fiber_length_along_tendon: float,
) -> float:
    """Fiber length given MTU and tendon lengths (OpenSim ``calcFiberLength``)."""
    along = mtu_length - tendon_length
    if along >= min_fiber_length_along_tendon:
        return math.sqrt(height * height + along * along)
    return min_fiber_length
