"""Planar two-link arm of the dissertation's eq. (2.1): the ASMC's nominal model.

Joint order here is Arm26's, ``q = (shoulder, elbow)`` (``r_shoulder_elev``,
``r_elbow_flex``), both flexion-positive, zero with the arm hanging straight down. The
dissertation writes the same model in the order ``x = (alpha_1, alpha_2) = (elbow,
shoulder)`` with moments ``(M_1, M_2) = (elbow, shoulder)``; its eq. (2.1) is the elbow
equation and the shoulder-minus-elbow equation of the Lagrangian model

    M(q) qdd + C(q, qd) qd + G(q) = tau,

    M11 = I1 + I2 + m2 lCD^2 + m1 (lBD^2 + lAB^2 + 2 lBD lAB cos q_e)
    M12 = I1 + m1 (lAB^2 + lBD lAB cos q_e),     M22 = I1 + m1 lAB^2
    h   = m1 lBD lAB sin q_e
    C   = h [[-qd_e, -(qd_s + qd_e)], [qd_s, 0]]
    G   = g [(m1 lBD + m2 lCD) sin q_s + m1 lAB sin(q_s + q_e),  m1 lAB sin(q_s + q_e)]

with ``z1 = M22``, ``z2 = M12``, ``z3 = M12 - M22``, ``z4 = M11 - M12`` and ``Y1``, ``Y2`` the
elbow and shoulder-minus-elbow bias terms. The text's ``z2 = m1 lAB lBD cos a1 + m1 lAB^2``
lacks the forearm inertia ``I1`` (and is labelled ``z2(alpha_2)`` in the matrix): with it
the model does not conserve energy, so ``z2 = M12`` above is used (tested). ``tau`` are the
joint moments (N m) as generalised forces of the relative joint angles, which is what
muscle moment arms produce (``tau = R(q)^T F``).

In the form of eq. (2.2), ``qdd = f(q, qd) + g(q) tau`` with ``f = -M^{-1}(C qd + G)`` and
``g = M^{-1}``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Mapping

import numpy as np

from muscles.jit import kernel

SHOULDER = 0
ELBOW = 1
#: Standard gravity (m/s^2), Arm26's value.
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class TwoLinkParameters:
    """Inertial and geometric parameters of the two-link arm (Table 2.1 symbols in brackets).

    Attributes:
        forearm_mass: kg [m1], forearm and hand.
        forearm_inertia: kg m^2 [I1], about the forearm's centre of mass.
        forearm_com_distance: m [l_AB], elbow to forearm centre of mass.
        upper_arm_mass: kg [m2].
        upper_arm_inertia: kg m^2 [I2], about the upper arm's centre of mass.
        upper_arm_length: m [l_BD], shoulder to elbow.
        upper_arm_com_distance: m [l_CD], shoulder to upper-arm centre of mass.
        gravity: m/s^2 (the text's P_i = m_i g).
    """

    forearm_mass: float
    forearm_inertia: float
    forearm_com_distance: float
    upper_arm_mass: float
    upper_arm_inertia: float
    upper_arm_length: float
    upper_arm_com_distance: float
    gravity: float = STANDARD_GRAVITY

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"TwoLinkParameters: {f.name!r} = {value!r} is invalid; expected a finite number")
            if f.name != "gravity" and value <= 0.0:
                raise ValueError(f"TwoLinkParameters: {f.name!r} = {value!r} is invalid; must be > 0")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "TwoLinkParameters":
        """Build from a mapping of field names, rejecting unknown keys."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"TwoLinkParameters: unknown key(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(known))}"
            )
        return cls(**{k: float(v) for k, v in values.items()})

    def replace(self, **changes: float) -> "TwoLinkParameters":
        return dataclasses.replace(self, **changes)

    @cached_property
    def packed(self) -> np.ndarray:
        """The fields as a float array (``_P_*`` order) for the compiled dynamics."""
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)], dtype=float)


#: Table 2.1, "Physical": the simulated arm of section 2.2.3.
TABLE_2_1_PHYSICAL = TwoLinkParameters(
    forearm_mass=1.53, forearm_inertia=0.02, forearm_com_distance=0.14,
    upper_arm_mass=1.87, upper_arm_inertia=0.013, upper_arm_length=0.29, upper_arm_com_distance=0.18,
)
#: Table 2.1, "Nominal": the controller's model.
TABLE_2_1_NOMINAL = TwoLinkParameters(
    forearm_mass=1.8, forearm_inertia=0.022, forearm_com_distance=0.16,
    upper_arm_mass=2.0, upper_arm_inertia=0.015, upper_arm_length=0.31, upper_arm_com_distance=0.20,
)


def mass_matrix(p: TwoLinkParameters, q: np.ndarray) -> np.ndarray:
    """M(q) (kg m^2), symmetric positive definite, (shoulder, elbow) order."""
    m1, l_ab, l_bd = p.forearm_mass, p.forearm_com_distance, p.upper_arm_length
    c = m1 * l_bd * l_ab * math.cos(q[ELBOW])
    m22 = p.forearm_inertia + m1 * l_ab * l_ab
    m12 = m22 + c
    m11 = m22 + p.upper_arm_inertia + p.upper_arm_mass * p.upper_arm_com_distance ** 2 + m1 * l_bd * l_bd + 2.0 * c
    return np.array([[m11, m12], [m12, m22]])


def coriolis_matrix(p: TwoLinkParameters, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """C(q, qd) (kg m^2/s) such that dM/dt - 2C is skew-symmetric."""
    h = p.forearm_mass * p.upper_arm_length * p.forearm_com_distance * math.sin(q[ELBOW])
    return h * np.array([[-qdot[ELBOW], -(qdot[SHOULDER] + qdot[ELBOW])], [qdot[SHOULDER], 0.0]])


def gravity_torque(p: TwoLinkParameters, q: np.ndarray) -> np.ndarray:
    """G(q) (N m): the joint moments gravity demands to hold posture ``q``."""
    g = p.gravity
    fore = p.forearm_mass * g * p.forearm_com_distance * math.sin(q[SHOULDER] + q[ELBOW])
    upper = (p.forearm_mass * p.upper_arm_length + p.upper_arm_mass * p.upper_arm_com_distance) * g * math.sin(q[SHOULDER])
    return np.array([upper + fore, fore])


_P_M1, _P_I1, _P_LAB, _P_M2, _P_I2, _P_LBD, _P_LCD, _P_G = range(8)


@kernel
def _terms(p: np.ndarray, q: np.ndarray, qdot: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """(M11, M12, M22, b_s, b_e, det M) with bias b = C qd + G, from packed parameters."""
    m1, l_ab, l_bd = p[_P_M1], p[_P_LAB], p[_P_LBD]
    qs, qe = q[SHOULDER], q[ELBOW]
    vs, ve = qdot[SHOULDER], qdot[ELBOW]
    k = m1 * l_bd * l_ab
    c = k * math.cos(qe)
    h = k * math.sin(qe)
    m22 = p[_P_I1] + m1 * l_ab * l_ab
    m12 = m22 + c
    m11 = m22 + p[_P_I2] + p[_P_M2] * p[_P_LCD] * p[_P_LCD] + m1 * l_bd * l_bd + 2.0 * c
    g = p[_P_G]
    fore = m1 * g * l_ab * math.sin(qs + qe)
    upper = (m1 * l_bd + p[_P_M2] * p[_P_LCD]) * g * math.sin(qs)
    b_s = -h * (2.0 * vs * ve + ve * ve) + upper + fore
    b_e = h * vs * vs + fore
    return m11, m12, m22, b_s, b_e, m11 * m22 - m12 * m12


@kernel
def _drift_and_gain(p: np.ndarray, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m11, m12, m22, b_s, b_e, det = _terms(p, q, qdot)
    g = np.empty((2, 2))
    g[0, 0] = m22 / det
    g[0, 1] = -m12 / det
    g[1, 0] = -m12 / det
    g[1, 1] = m11 / det
    f = np.empty(2)
    f[0] = -(m22 * b_s - m12 * b_e) / det
    f[1] = -(m11 * b_e - m12 * b_s) / det
    return f, g


@kernel
def _reduced_drift_and_gain(
    p: np.ndarray, q: np.ndarray, qdot: np.ndarray, free: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(f, g) of the free joints ``free`` (model indices) with the other joint locked.

    Both free: eq. (2.2) of the whole arm. One free (j): the locked joint's constraint
    moment absorbs its own row, leaving ``M_jj qdd_j + b_j = tau_j`` with the locked
    joint's speed zero in ``qdot``: ``f = -b_j / M_jj``, ``g = 1 / M_jj``.
    """
    if free.shape[0] == 2:
        return _drift_and_gain(p, q, qdot)
    m11, m12, m22, b_s, b_e, _ = _terms(p, q, qdot)
    f = np.empty(1)
    g = np.empty((1, 1))
    if free[0] == SHOULDER:
        f[0] = -b_s / m11
        g[0, 0] = 1.0 / m11
    else:
        f[0] = -b_e / m22
        g[0, 0] = 1.0 / m22
    return f, g


def _bias_and_mass(p: TwoLinkParameters, q: np.ndarray, qdot: np.ndarray) -> tuple[float, float, float, float, float, float]:
    return _terms(p.packed, np.asarray(q, dtype=float), np.asarray(qdot, dtype=float))


def inverse_dynamics(p: TwoLinkParameters, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
    """Joint moments tau (N m) producing accelerations ``qddot`` at state (q, qd)."""
    m11, m12, m22, b_s, b_e, _ = _bias_and_mass(p, q, qdot)
    return np.array([m11 * qddot[0] + m12 * qddot[1] + b_s, m12 * qddot[0] + m22 * qddot[1] + b_e])


def forward_dynamics(p: TwoLinkParameters, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Joint accelerations (rad/s^2) under joint moments ``tau`` (N m)."""
    m11, m12, m22, b_s, b_e, det = _bias_and_mass(p, q, qdot)
    r_s = tau[0] - b_s
    r_e = tau[1] - b_e
    return np.array([(m22 * r_s - m12 * r_e) / det, (m11 * r_e - m12 * r_s) / det])


def drift_and_gain(p: TwoLinkParameters, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f, g) of eq. (2.2), ``qdd = f + g tau``: f = -M^{-1}(C qd + G) (rad/s^2), g = M^{-1}."""
    return _drift_and_gain(p.packed, np.asarray(q, dtype=float), np.asarray(qdot, dtype=float))


def reduced_drift_and_gain(
    p: TwoLinkParameters, q: np.ndarray, qdot: np.ndarray, free: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(f, g) of the joints ``free`` (model indices, ascending) with the other one locked at ``q``.

    ``q``, ``qdot`` are full (shoulder, elbow) vectors; a locked joint's speed must be 0.
    """
    idx = np.asarray(free, dtype=np.int64)
    if idx.ndim != 1 or not 1 <= idx.size <= 2 or np.any(np.diff(idx) <= 0) or np.any((idx < 0) | (idx > 1)):
        raise ValueError(f"two_link: free joints must be 1 or 2 ascending indices in {{0, 1}}, got {free!r}")
    return _reduced_drift_and_gain(p.packed, np.asarray(q, dtype=float), np.asarray(qdot, dtype=float), idx)


def energy(p: TwoLinkParameters, q: np.ndarray, qdot: np.ndarray) -> float:
    """Kinetic plus potential energy (J), potential zero with the arm hanging (q = 0)."""
    qd = np.asarray(qdot, dtype=float)
    kinetic = 0.5 * float(qd @ mass_matrix(p, q) @ qd)
    g = p.gravity
    m1, m2 = p.forearm_mass, p.upper_arm_mass
    elbow_height = -p.upper_arm_length * math.cos(q[SHOULDER])
    potential = (
        m2 * g * p.upper_arm_com_distance * (1.0 - math.cos(q[SHOULDER]))
        + m1 * g * (elbow_height - p.forearm_com_distance * math.cos(q[SHOULDER] + q[ELBOW])
                    + p.upper_arm_length + p.forearm_com_distance)
    )
    return kinetic + potential
