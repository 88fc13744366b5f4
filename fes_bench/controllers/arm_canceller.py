"""Whole-arm tremor canceller: joint-space posture hold + MIMO filtered-x LMS, distributed to muscles.

Stiffening one joint of Arm26 against tremor shakes the other: BIClong, BICshort and TRIlong span
the shoulder and the elbow, and the elbow's reaction torques act on the humerus
(``docs/tremor.md``, "Whole arm"). This controller works in joint space and knows the coupling in
two places (``docs/arm_canceller.md``):

* **Distribution.** Its commands are joint torques ``tau`` (J,) N m, turned into the six
  muscles' excitations by the least-effort static distribution through the nominal model's
  moment arms (``torque_distribution``): a torque about the elbow comes with the biarticular
  pairs that cancel its effect on the shoulder.
* **Cancellation.** The tremor at the joints is cancelled feed-forward at its own frequency
  through the identified 2x2 secondary path ``G(w)`` (joint torque command -> measured angles,
  coupling included), inverted: the cancelling phasors ``C`` (J,) converge to ``-G^{-1} D`` for
  the tremor phasors ``D``, so that each joint's torque also undoes what the other's does.

Per sample ``k`` (``dt`` s; angles in rad, torques in N m), with ``y`` the measured angles:

1. Band-pass (2nd-order Butterworth high-pass ``highpass_hz``, low-pass ``lowpass_hz``):
   ``s = H(z) y``, the residual tremor; low-pass (``posture_lowpass_hz``): ``y_p``, the posture.
2. Posture hold (PID on ``y_p``): ``tau_p = kp (r - y_p) + ki int (r - y_p) dt + kd (rdot - dy_p/dt)``,
   the integral bounded so that ``|ki int| <= posture_torque_max``.
3. One oscillator, phase ``phi`` and frequency ``omega``, shared by the joints (one tremor
   drives both). Secondary path ``S(w) = H(e^{j w dt}) G(w)`` (J, J) complex and its regularised
   inverse ``M = (S^H S + rho I)^{-1} S^H``, ``rho = regularization tr(S^H S) / J``, tabulated
   over the frequency band at start.
4. WFLC (Riviere et al. 1998) on the reconstructed tremor ``d = s - Re(S C e^{j phi})``:
   ``eps = d - Re(W e^{j phi})``, ``W += (2 dt / weight_time) eps e^{-j phi}``,
   ``omega += dt k_w sum_i v_i eps_i Re(j W_i e^{j phi}) / (sum_i v_i |W_i|^2 + a_min^2)``
   with the joints' ``frequency_weights`` ``v``,
   ``k_w = 2 / (weight_time frequency_time)``, clipped to the band.
5. MIMO filtered-x LMS with the inverse path (the SISO canceller's normalised update,
   ``tremor_canceller``, generalised): ``C -= (2 dt / adaptation_time) M s e^{-j phi}``; each
   ``|C_j| <= torque_max``. With the right path, the residual's phasor obeys
   ``dE/dt = -E / adaptation_time``, one rate for both joints however coupled they are.
6. ``phi += omega dt``; ``tau = tau_p + Re(C e^{j phi})`` (one sample ahead, held over the
   period); excitations ``e = min(1, distribute(A(y_p), tau))``, ``A`` the static torque matrix at
   the posture, recomputed every ``distribution_period``.

Pure blocks: ``ArmCancellerDesign.from_params`` (filters, the tabulated path), ``arm_canceller_step``
(one sample; the state is a small NamedTuple of floats and complex numbers) and
``torque_distribution.distribute_torque``.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, NamedTuple, Sequence

import numpy as np

from arm_models.arm26 import MomentArms
from muscles.thelen2003 import Thelen2003Properties

from fes_bench.controllers.base import (
    OBSERVES_JOINT_ANGLE,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    register_controller,
)
from fes_bench.controllers.torque_distribution import (activation_force_gain, distribute_torque_kernel,
                                                      static_torque_matrix)
from fes_bench.controllers.tremor_canceller import Biquad, biquad_step, butterworth2, canceller_problems

Vector = tuple[float, ...]
Rows = tuple[Vector, ...]

#: Joint order of the Arm26 model (``arm_models.arm26.ARM26_JOINTS``): the path table's order.
ARM_JOINTS = ("r_shoulder_elev", "r_elbow_flex")

# Secondary path G of protocols/tremor_postural_arm26.yaml (joint torque command -> measured angle),
# identified with tools/identify_arm_path.py (docs/arm_canceller.md, "Secondary path"). Per
# frequency, row-major (G_ss, G_se, G_es, G_ee): output joint first, command joint second.
PATH_FREQUENCY_HZ: Vector = (3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0)
PATH_GAIN: Rows = (  # rad per N m
    (0.013905, 0.0034673, 0.0017674, 0.0088511),
    (0.0061656, 0.00089557, 0.0019622, 0.0057148),
    (0.0035449, 0.00043772, 0.0017599, 0.0041073),
    (0.0021538, 0.00032605, 0.0016623, 0.003224),
    (0.0014251, 0.00029854, 0.0017008, 0.0027116),
    (0.00098505, 0.00024719, 0.0017561, 0.0024342),
    (0.00063354, 0.00010827, 0.0018572, 0.0021171),
    (0.00055397, 0.00014339, 0.001665, 0.0016539),
)
PATH_PHASE_DEG: Rows = (  # deg, unwrapped along frequency
    (-209.3, -4.9, -327.8, -123.3),
    (-217.5, -10.2, -296.2, -126.5),
    (-220.8, -2.8, -294.9, -133.1),
    (-224.0, 7.6, -289.9, -137.6),
    (-225.9, 16.5, -292.8, -141.8),
    (-223.0, 22.6, -295.6, -147.2),
    (-206.3, 22.5, -316.7, -163.0),
    (-201.1, -37.6, -344.6, -187.1),
)


@dataclass(frozen=True)
class ArmCancellerParams:
    """Parameters of the ``arm_canceller`` (``docs/arm_canceller.md``, "Parameters").

    Per-joint entries are tuples in the controller's joint order (one value: every joint).

    Attributes:
        initial_frequency_hz, frequency_min_hz, frequency_max_hz: the oscillator's start and the
            band of its frequency estimate (Hz).
        highpass_hz, lowpass_hz: corners of the residual's band-pass (Hz).
        weight_time: time constant of the WFLC's weights (s).
        frequency_time: nominal time constant of the WFLC's frequency adaptation (s).
        frequency_weights: each joint's weight in the frequency update (>= 0, not all 0). A joint
            whose tremor is small next to the others' (Arm26's shoulder) carries more of the
            canceller's prediction error than tremor in its reconstructed signal, and pulls the
            estimate away; weight 0 leaves it out.
        adaptation_time: time constant of the cancelling phasors (s).
        amplitude_floor: ``a_min`` of the frequency update's normalisation (rad).
        torque_max: bound of each cancelling phasor's amplitude ``|C_j|`` (N m).
        start_time: time before which the canceller commands nothing and neither its phasors nor its
            frequency adapt (s); the WFLC's weights and the posture hold run from the start. A
            posture transient at start (the patient settling) would otherwise pull the frequency
            estimate to the band's edge, from which it recovers only in seconds.
        posture_lowpass_hz: corner of the posture's 2nd-order Butterworth low-pass (Hz).
        posture_kp (N m/rad), posture_ki (N m/(rad s)), posture_kd (N m s/rad): the posture PID.
        posture_torque_max: bound of the posture integral's torque ``|ki int e|`` (N m).
        distribution_period: how often the static torque matrix follows the posture (s).
        regularization: ``rho`` of the path inverse, relative to ``tr(S^H S) / J``.
        path_frequency_hz: frequencies of the secondary-path table (Hz, increasing).
        path_gain: per frequency, ``|G_ij|`` row-major over (output joint i, command joint j) in
            ``ARM_JOINTS`` order restricted to the controlled joints (rad per N m, >= 0).
        path_phase_deg: per frequency, ``arg G_ij`` (deg, unwrapped along frequency; a lag < 0).
    """

    initial_frequency_hz: float = 6.0
    frequency_min_hz: float = 3.0
    frequency_max_hz: float = 12.0
    highpass_hz: float = 3.0
    lowpass_hz: float = 15.0
    weight_time: float = 0.05
    frequency_time: float = 1.0
    frequency_weights: Vector = (1.0,)
    adaptation_time: float = 0.25
    amplitude_floor: float = 1.0e-4
    torque_max: Vector = (8.0,)
    start_time: float = 1.0
    posture_lowpass_hz: float = 1.0
    posture_kp: Vector = (2.0,)
    posture_ki: Vector = (15.0,)
    posture_kd: Vector = (0.0,)
    posture_torque_max: Vector = (10.0,)
    distribution_period: float = 0.02
    regularization: float = 1.0e-3
    path_frequency_hz: Vector = PATH_FREQUENCY_HZ
    path_gain: Rows = PATH_GAIN
    path_phase_deg: Rows = PATH_PHASE_DEG

    def problems(self, n_joints: int, sample_time: float) -> list[tuple[str, str]]:
        """``(key, message)`` for every value out of range, for ``n_joints`` controlled joints
        and the controller period ``sample_time`` (s)."""
        out = canceller_problems(self, positive=("weight_time", "frequency_time", "adaptation_time", "amplitude_floor",
                                                 "posture_lowpass_hz", "distribution_period"),
                                 nonnegative=("start_time", "regularization"))
        nyquist = 0.5 / sample_time
        for key in ("highpass_hz", "lowpass_hz", "posture_lowpass_hz", "frequency_max_hz"):
            if getattr(self, key) >= nyquist:
                out.append((key, f"must be below the Nyquist frequency {nyquist:g} Hz of the controller rate"))
        for key, positive in (("frequency_weights", False), ("torque_max", True), ("posture_kp", False), ("posture_ki", False),
                              ("posture_kd", False), ("posture_torque_max", True)):
            values = getattr(self, key)
            if len(values) not in (1, n_joints):
                out.append((key, f"needs 1 value or one per controlled joint ({n_joints})"))
            elif any(not math.isfinite(v) or v < 0 or (positive and v == 0) for v in values):
                out.append((key, "entries must be finite and " + ("> 0" if positive else ">= 0")))
        if len(self.frequency_weights) in (1, n_joints) and not any(v > 0 for v in self.frequency_weights):
            out.append(("frequency_weights", "at least one weight must be > 0"))
        n = len(self.path_frequency_hz)
        for key in ("path_gain", "path_phase_deg"):
            rows = getattr(self, key)
            if len(rows) != n:
                out.append((key, f"must have one row per path_frequency_hz ({n})"))
            elif any(len(row) != n_joints * n_joints for row in rows):
                out.append((key, f"each row must hold {n_joints * n_joints} entries (J x J row-major, "
                                 f"J = {n_joints} controlled joints)"))
            elif any(not math.isfinite(v) for row in rows for v in row):
                out.append((key, "entries must be finite"))
        if not out and any(v < 0 for row in self.path_gain for v in row):
            out.append(("path_gain", "entries must be >= 0"))
        return out


def _per_joint(values: Sequence[float], n: int) -> tuple[float, ...]:
    return tuple(float(values[0]) for _ in range(n)) if len(values) == 1 else tuple(float(v) for v in values)


def path_matrix(params: ArmCancellerParams, frequency_hz: float, n: int) -> np.ndarray:
    """The path table's ``G`` (n, n) complex at ``frequency_hz``: gains and unwrapped phases
    interpolated linearly in frequency (held beyond the table's ends)."""
    f = params.path_frequency_hz
    gains = np.asarray(params.path_gain, dtype=float)
    phases = np.radians(np.asarray(params.path_phase_deg, dtype=float))
    g = np.array([np.interp(frequency_hz, f, gains[:, k]) for k in range(n * n)])
    p = np.array([np.interp(frequency_hz, f, phases[:, k]) for k in range(n * n)])
    return (g * np.exp(1j * p)).reshape(n, n)


@dataclass(frozen=True)
class ArmCancellerDesign:
    """What the step needs besides the state: parameters, filters and the tabulated path.

    ``table_omega`` (K,) rad/s is the grid of the tabulated path (0.01 Hz apart over the
    frequency band); ``table_s`` and ``table_inverse`` (K, J, J) complex are ``S`` and ``M`` on it.
    """

    params: ArmCancellerParams
    sample_time: float
    n_joints: int
    highpass: Biquad
    lowpass: Biquad
    posture_lowpass: Biquad
    frequency_weights: tuple[float, ...]
    kp: tuple[float, ...]
    ki: tuple[float, ...]
    kd: tuple[float, ...]
    integral_max: tuple[float, ...]
    torque_max: tuple[float, ...]
    table_omega0: float
    table_step: float
    table_s: tuple[tuple[complex, ...], ...]
    table_inverse: tuple[tuple[complex, ...], ...]

    @classmethod
    def from_params(cls, params: ArmCancellerParams, sample_time: float, n_joints: int) -> "ArmCancellerDesign":
        """Raises ``ValueError`` naming the first bad parameter."""
        if not (math.isfinite(sample_time) and sample_time > 0):
            raise ValueError(f"arm_canceller: sample time must be > 0, got {sample_time}")
        bad = params.problems(n_joints, sample_time)
        if bad:
            raise ValueError("arm_canceller: " + "; ".join(f"{k}: {m}" for k, m in bad))
        dt = float(sample_time)
        hp = butterworth2(params.highpass_hz, dt, "highpass")
        lp = butterworth2(params.lowpass_hz, dt, "lowpass")
        step_hz = 0.01
        grid = np.arange(params.frequency_min_hz, params.frequency_max_hz + 0.5 * step_hz, step_hz)
        s_rows, m_rows = [], []
        for f in grid:
            w = 2.0 * math.pi * f
            h = hp.response(w, dt) * lp.response(w, dt)
            s = h * path_matrix(params, f, n_joints)
            sh = s.conj().T
            gram = sh @ s
            rho = params.regularization * float(np.trace(gram).real) / n_joints
            inv = np.linalg.solve(gram + rho * np.eye(n_joints), sh)
            s_rows.append(tuple(complex(v) for v in s.ravel()))
            m_rows.append(tuple(complex(v) for v in inv.ravel()))
        kp, ki = _per_joint(params.posture_kp, n_joints), _per_joint(params.posture_ki, n_joints)
        integral_max = tuple((m / k if k > 0 else 0.0) for m, k in zip(_per_joint(params.posture_torque_max, n_joints), ki))
        return cls(params, dt, n_joints, hp, lp, butterworth2(params.posture_lowpass_hz, dt, "lowpass"),
                   _per_joint(params.frequency_weights, n_joints), kp, ki,
                   _per_joint(params.posture_kd, n_joints), integral_max, _per_joint(params.torque_max, n_joints),
                   2.0 * math.pi * float(grid[0]), 2.0 * math.pi * step_hz, tuple(s_rows), tuple(m_rows))

    def path(self, omega: float) -> tuple[tuple[complex, ...], tuple[complex, ...]]:
        """``(S, M)`` row-major at the grid point nearest ``omega`` (rad/s)."""
        k = int(round((omega - self.table_omega0) / self.table_step))
        k = min(max(k, 0), len(self.table_s) - 1)
        return self.table_s[k], self.table_inverse[k]


class ArmCancellerState(NamedTuple):
    """The canceller's state; per-joint entries are tuples in joint order."""

    highpass: tuple[tuple[float, float], ...]
    lowpass: tuple[tuple[float, float], ...]
    posture_filter: tuple[tuple[float, float], ...]
    posture: tuple[float, ...]  # y_p, low-passed angle (rad)
    integral: tuple[float, ...]  # int (r - y_p) dt (rad s)
    phase: float  # phi (rad, in [0, 2 pi))
    omega: float  # frequency estimate (rad/s)
    w: tuple[complex, ...]  # WFLC phasors of the reconstructed tremor (rad)
    c: tuple[complex, ...]  # cancelling torque phasors (N m)
    t: float  # time of the last sample (s)


class ArmCancellerOutput(NamedTuple):
    """One sample's joint torques and recorded signals."""

    torque: tuple[float, ...]  # total joint torque command (N m)
    torque_posture: tuple[float, ...]  # tau_p (N m)
    torque_cancel: tuple[float, ...]  # Re(C e^{j phi}) (N m)
    residual: tuple[float, ...]  # s (rad)
    frequency_hz: float


def _biquad_rest(section: Biquad, y0: float) -> tuple[float, float]:
    """Transposed DF-II state at rest on the constant input ``y0``."""
    b0, b1, b2 = section.b
    a1, a2 = section.a
    dc = (b0 + b1 + b2) / (1.0 + a1 + a2)
    out = dc * y0
    return (out - b0 * y0, b2 * y0 - a2 * out)


def initial_state(design: ArmCancellerDesign, y0: Sequence[float], t0: float = 0.0) -> ArmCancellerState:
    """Filters at rest on the angles ``y0`` (rad), phase 0, the initial frequency, no phasors."""
    n = design.n_joints
    y0 = tuple(float(v) for v in y0)
    zero = tuple(0.0 for _ in range(n))
    return ArmCancellerState(
        tuple(_biquad_rest(design.highpass, v) for v in y0), tuple((0.0, 0.0) for _ in range(n)),
        tuple(_biquad_rest(design.posture_lowpass, v) for v in y0), y0, zero, 0.0,
        2.0 * math.pi * design.params.initial_frequency_hz, tuple(0j for _ in range(n)), tuple(0j for _ in range(n)),
        float(t0))


def arm_canceller_step(design: ArmCancellerDesign, state: ArmCancellerState, *, y: Sequence[float],
                       r: Sequence[float], rdot: Sequence[float], t: float
                       ) -> tuple[ArmCancellerState, ArmCancellerOutput]:
    """Advance the canceller to the sample at ``t`` (s): measured angles ``y`` (J,) rad, reference
    ``r`` (J,) rad and its rate ``rdot`` (J,) rad/s. Returns the new state and the joint torques (N m) for the period that starts
    at ``t`` (steps 1-6 of the module docstring). Pure: ``state`` is not modified."""
    p, dt, n = design.params, design.sample_time, design.n_joints
    hp_states, lp_states, pf_states, s, posture = [], [], [], [], []
    for i in range(n):
        v, hs = biquad_step(design.highpass, state.highpass[i], y[i])
        si, ls = biquad_step(design.lowpass, state.lowpass[i], v)
        yp, ps = biquad_step(design.posture_lowpass, state.posture_filter[i], y[i])
        hp_states.append(hs)
        lp_states.append(ls)
        pf_states.append(ps)
        s.append(si)
        posture.append(yp)
    active = t >= p.start_time
    # 2. posture hold
    tau_p, integral = [], []
    for i in range(n):
        e = r[i] - posture[i]
        dyp = (posture[i] - state.posture[i]) / dt
        zmax = design.integral_max[i]
        z = min(max(state.integral[i] + e * dt, -zmax), zmax)
        integral.append(z)
        tau_p.append(design.kp[i] * e + design.ki[i] * z + design.kd[i] * (rdot[i] - dyp))
    # 3. path at the current frequency
    phi, omega = state.phase, state.omega
    rot = cmath.exp(1j * phi)
    sm, mm = design.path(omega)
    c = list(state.c)
    # 4. WFLC on the reconstructed tremor
    w = list(state.w)
    k_w = 2.0 / (p.weight_time * p.frequency_time)
    mu_w = 2.0 * dt / p.weight_time
    num, den = 0.0, p.amplitude_floor ** 2
    eps = []
    for i in range(n):
        sc = sum(sm[i * n + j] * c[j] for j in range(n))
        d = s[i] - (sc * rot).real
        wr = w[i] * rot
        ei = d - wr.real
        eps.append(ei)
        fw = design.frequency_weights[i]
        num += fw * ei * (-wr.imag)
        den += fw * abs(w[i]) ** 2
    if active:
        omega += dt * k_w * num / den
    omega = min(max(omega, 2.0 * math.pi * p.frequency_min_hz), 2.0 * math.pi * p.frequency_max_hz)
    conj_rot = rot.conjugate()
    w = [w[i] + mu_w * eps[i] * conj_rot for i in range(n)]
    # 5. MIMO filtered-x LMS through the inverse path
    if active:
        mu_c = 2.0 * dt / p.adaptation_time
        for j in range(n):
            c[j] -= mu_c * sum(mm[j * n + i] * s[i] for i in range(n)) * conj_rot
            a = abs(c[j])
            if a > design.torque_max[j]:
                c[j] *= design.torque_max[j] / a
    # 6. command one sample ahead
    phi = (phi + omega * dt) % (2.0 * math.pi)
    rot = cmath.exp(1j * phi)
    tau_c = [(c[j] * rot).real if active else 0.0 for j in range(n)]
    torque = tuple(a + b for a, b in zip(tau_p, tau_c))
    new = ArmCancellerState(tuple(hp_states), tuple(lp_states), tuple(pf_states), tuple(posture), tuple(integral),
                            phi, omega, tuple(w), tuple(c), float(t))
    return new, ArmCancellerOutput(torque, tuple(tau_p), tuple(tau_c), tuple(s), omega / (2.0 * math.pi))


@register_controller
class ArmCanceller(Controller):
    """Joint-space posture hold + MIMO feed-forward tremor canceller, distributed to the muscles
    through the nominal model's moment arms (one excitation per muscle)."""

    name: ClassVar[str] = "arm_canceller"
    description: ClassVar[str] = (
        "whole-arm tremor canceller: joint-space posture hold + WFLC/MIMO filtered-x LMS through the "
        "identified coupled path, joint torques distributed to muscles by their moment arms (measured angles only)"
    )
    observes: ClassVar[str] = OBSERVES_JOINT_ANGLE
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle",)
    Params = ArmCancellerParams

    @classmethod
    def validate_params(cls, params: Mapping[str, Any], sample_time: float, joints: tuple[str, ...]) -> list[str]:
        bad = [j for j in joints if j not in ARM_JOINTS]
        if bad:
            return [f"joints {bad} are not Arm26's ({', '.join(ARM_JOINTS)})"]
        return [f"{k}: {m}" for k, m in ArmCancellerParams(**dict(params)).problems(len(joints), sample_time)]

    def __init__(self, params: ArmCancellerParams, context: ControllerContext):
        super().__init__(params, context)
        if context.command_kind != "muscle":
            raise ValueError(f"{self.name}: emits one excitation per muscle (no mapping); got command_kind "
                             f"{context.command_kind!r}")
        spec = context.nominal
        if spec is None or not hasattr(spec, "muscle_properties"):
            raise ValueError(f"{self.name}: needs the nominal Arm26 (context.nominal)")
        self._joint_index = [ARM_JOINTS.index(j) for j in context.joints]
        self.design = ArmCancellerDesign.from_params(params, context.sample_time, len(context.joints))
        self._props = [Thelen2003Properties(name=m, **dict(spec.muscle_properties[m])) for m in context.muscles]
        self._moment_arms = MomentArms(spec)
        self._q_full = np.array([context.locked_joints.get(j, 0.0) for j in ARM_JOINTS], dtype=float)
        self._every = max(1, int(round(params.distribution_period / context.sample_time)))
        self._state: ArmCancellerState | None = None
        self._out: ArmCancellerOutput | None = None
        self._a = np.zeros((len(context.joints), len(context.muscles)))
        self._lam = np.zeros(len(context.joints))
        self._tau = np.zeros(len(context.joints))
        self._e = np.zeros(len(context.muscles))
        self._residual = 0.0
        self._k = 0
        keys = ["frequency_hz", "distribution_residual"]
        for field in ("torque", "torque_posture", "torque_cancel", "residual", "cancel_amplitude"):
            keys += [f"{field}.{j}" for j in context.joints]
        self._keys = tuple(keys)

    def torque_matrix(self, q: Sequence[float]) -> np.ndarray:
        """The static torque matrix ``A`` (J, M) N m per unit activation at the controlled joints'
        angles ``q`` (rad; locked joints at their locked angles)."""
        full = self._q_full.copy()
        full[self._joint_index] = q
        lengths, arms = self._moment_arms.at(full)
        return static_torque_matrix(arms[:, self._joint_index], activation_force_gain(self._props, lengths))

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        self._state = initial_state(self.design, obs.q, float(obs.t))
        self._a = self.torque_matrix(obs.q)
        self._lam[:] = 0.0
        self._k = 0

    def extra_torque(self, t: float) -> np.ndarray | None:
        """Torque (J,) N m added to the command at ``t`` s: none (a path identification adds a probe)."""
        return None

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        if self._state is None:
            self.reset(obs, ref)
        assert self._state is not None
        t = float(obs.t)
        if self._k and self._k % self._every == 0:
            self._a = self.torque_matrix(self._state.posture)
        self._k += 1
        self._state, out = arm_canceller_step(self.design, self._state, y=obs.q.tolist(), r=ref.r.tolist(),
                                                 rdot=ref.rdot.tolist(), t=t)
        self._out = out
        self._tau[:] = out.torque
        extra = self.extra_torque(t)
        if extra is not None:
            self._tau += extra
        self._residual = distribute_torque_kernel(self._a, self._tau, self._lam, self._e, 20)
        return np.minimum(self._e, 1.0)

    @property
    def state(self) -> ArmCancellerState | None:
        """The current state (``None`` before the first sample)."""
        return self._state

    def internals(self) -> Mapping[str, float]:
        """``frequency_hz`` (Hz), ``distribution_residual`` (N m) and per joint ``torque``,
        ``torque_posture``, ``torque_cancel`` (N m), ``residual`` (rad), ``cancel_amplitude`` (N m)."""
        if self._out is None or self._state is None:
            return {k: float("nan") for k in self._keys}
        o = self._out
        values = [o.frequency_hz, self._residual, *self._tau, *o.torque_posture, *o.torque_cancel, *o.residual,
                  *(abs(c) for c in self._state.c)]
        return dict(zip(self._keys, (float(v) for v in values)))

    def internal_names(self) -> tuple[str, ...]:
        return self._keys

    def metrics(self) -> Mapping[str, float]:
        """The final frequency estimate (Hz) and each joint's cancelling amplitude (N m)."""
        if self._state is None:
            return {}
        out = {"frequency_hz": self._state.omega / (2.0 * math.pi)}
        for j, c in zip(self.context.joints, self._state.c):
            out[f"cancel_amplitude.{j}"] = abs(c)
        return out
