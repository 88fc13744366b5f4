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
   the posture (interpolated in its table), updated every ``distribution_period``.

Pure blocks: ``ArmCancellerDesign.from_params`` (filters, the tabulated path), ``arm_canceller_step``
(one sample: ``arm_core_kernel`` on a copy of the state vector, read through the NamedTuple
``ArmCancellerState``) and ``torque_distribution.distribute_torque``.

Compiled path (issue 17): one controller period is ``arm_canceller_kernel`` (numba) over a flat
state vector, which ``ArmCanceller.compute`` calls and the runner's compiled loop
(``fes_bench.run.compiled_loops``) runs, so both paths agree bit for bit. In it, the sample's
time is ``t0 + k dt`` (``t0`` the first sample's), the reference's rate ``rdot`` is the backward
difference of ``r`` (0 at the first sample: the compiled loop passes ``r`` only), and ``A(y_p)``
is interpolated (multilinear) in a table of the MuJoCo moment arms' torque matrix computed at
construction on a ``ArmCanceller.TORQUE_GRID_DEG`` grid over the controlled joints' anatomical
ranges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping, NamedTuple, Sequence

import numpy as np

from arm_models.arm26 import ARM26_MUSCLES, MomentArms, coordinate_ranges
from muscles.jit import kernel
from muscles.thelen2003 import Thelen2003Properties

from fes_bench.controllers.base import (
    OBSERVES_JOINT_ANGLE,
    CompiledStep,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    register_controller,
)
from fes_bench.controllers.torque_distribution import (activation_force_gain, distribute_torque_kernel,
                                                      static_torque_matrix)
from fes_bench.controllers.tremor_canceller import Biquad, butterworth2, canceller_problems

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
        cancel_direction_deg: two joints only: restrict the cancelling torque to the line of
            direction ``d = (cos theta, sin theta)`` in the (first joint, second joint) torque
            plane (deg), ``C = d (d . C)`` after every update (``None``: each joint its own
            phasor). Behind electrodes whose torques do not positively span the plane, a sinusoidal
            torque is deliverable only along a line whose both directions they make
            (``docs/arm_canceller.md``, "Through the stimulator"); identify the path along it
            (``tools/identify_arm_path.py --direction-deg``).
        held_activation: commanding electrodes, the patient's own (neural) activation of each
            muscle at the held posture, in Arm26's muscle order (empty: 0). A stimulated
            activation ``a_s`` adds only ``(1 - a_n) a_s`` to it (``docs/stimulation.md``), so the
            distribution scales each muscle's column by ``1 - a_n``; a patient co-contracting a
            muscle at 0.7 to hold the posture leaves its electrode 30 % of its effect. Identified
            with the path (``tools/identify_arm_path.py``); unused with one excitation per muscle
            (FES then adds to the neural excitation itself).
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
    held_activation: Vector = ()
    cancel_direction_deg: float | None = None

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
        if self.cancel_direction_deg is not None:
            if n_joints != 2:
                out.append(("cancel_direction_deg", f"needs two controlled joints, got {n_joints}"))
            elif not math.isfinite(self.cancel_direction_deg):
                out.append(("cancel_direction_deg", "must be finite"))
        if len(self.held_activation) not in (0, len(ARM26_MUSCLES)):
            out.append(("held_activation", f"needs one value per muscle ({', '.join(ARM26_MUSCLES)}) or none"))
        elif any(not 0.0 <= v < 1.0 for v in self.held_activation):
            out.append(("held_activation", "entries must be in [0, 1)"))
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
    blob: np.ndarray = field(repr=False, compare=False)  # arm_core_kernel's constant floats (read-only)
    ints: np.ndarray = field(repr=False, compare=False)  # its constant integers: J, K (read-only)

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
        fw, kd, torque_max = (_per_joint(params.frequency_weights, n_joints), _per_joint(params.posture_kd, n_joints),
                              _per_joint(params.torque_max, n_joints))
        omega0, table_step = 2.0 * math.pi * float(grid[0]), 2.0 * math.pi * step_hz
        pf = butterworth2(params.posture_lowpass_hz, dt, "lowpass")
        scalars = [dt, params.start_time, 2.0 / (params.weight_time * params.frequency_time), 2.0 * dt / params.weight_time,
                   params.amplitude_floor ** 2, 2.0 * dt / params.adaptation_time, 2.0 * math.pi * params.frequency_min_hz,
                   2.0 * math.pi * params.frequency_max_hz, omega0, table_step]
        for section in (hp, lp, pf):
            scalars += [*section.b, *section.a]
        tables = [np.array([[v.real, v.imag] for row in rows for v in row]).ravel() for rows in (s_rows, m_rows)]
        direction = np.zeros(n_joints)  # zeros: no restriction
        if params.cancel_direction_deg is not None:
            theta = math.radians(params.cancel_direction_deg)
            direction = np.array([math.cos(theta), math.sin(theta)])
        blob = np.concatenate([np.array(scalars, dtype=float), fw, kp, ki, kd, integral_max, torque_max, direction,
                               *tables])
        ints = np.array([n_joints, len(s_rows)], dtype=np.int64)
        blob.setflags(write=False)
        ints.setflags(write=False)
        return cls(params, dt, n_joints, hp, lp, pf, fw, kp, ki, kd, integral_max, torque_max,
                   omega0, table_step, tuple(s_rows), tuple(m_rows), blob, ints)

    def path(self, omega: float) -> tuple[tuple[complex, ...], tuple[complex, ...]]:
        """``(S, M)`` row-major at the grid point nearest ``omega`` (rad/s)."""
        k = int(round((omega - self.table_omega0) / self.table_step))
        k = min(max(k, 0), len(self.table_s) - 1)
        return self.table_s[k], self.table_inverse[k]


# --------------------------------------------------------------------------------------------
# The compiled step (numba). The state is one float vector ``z``; complex numbers are (re, im)
# pairs. The core part (``n`` joints; ``_core_offsets``): high-pass, low-pass and posture filters'
# states (2 n each), posture y_p (n), integral (n), phase, omega, W (2 n), C (2 n), t, then the
# recorded outputs: frequency (Hz), distribution residual, torque, torque_posture, torque_cancel,
# residual s, |C| (n each) -- the controller's internals in ``internal_names`` order.
# --------------------------------------------------------------------------------------------

#: ``design.blob``'s scalars: dt, start_time, k_w, mu_w, a_min^2, mu_c, omega_min, omega_max,
#: the table's omega0 and step, then the three biquads (b0, b1, b2, a1, a2 each); per joint
#: frequency weights, kp, ki, kd, integral bound, torque_max, cancelling direction (n each; the
#: direction all zeros: none); then ``S`` and ``M``
#: (K n n (re, im) each, row-major).
_B_DT, _B_START, _B_KW, _B_MUW, _B_AMIN2, _B_MUC, _B_WMIN, _B_WMAX, _B_OMEGA0, _B_TSTEP = range(10)
_B_HP, _B_LP, _B_PF = 10, 15, 20
_B_JOINTS = 25


@kernel
def _core_offsets(n):
    """Where each part of the core state of ``n`` joints starts (the layout above, defined once):
    high-pass, low-pass, posture filter, posture, integral, phase, omega, W, C, t, frequency_hz,
    distribution residual, torque, torque_posture, torque_cancel, residual, |C|; then the size."""
    freq = 12 * n + 3
    return (0, 2 * n, 4 * n, 6 * n, 7 * n, 8 * n, 8 * n + 1, 8 * n + 2, 10 * n + 2, 12 * n + 2,
            freq, freq + 1, freq + 2, freq + 2 + n, freq + 2 + 2 * n, freq + 2 + 3 * n, freq + 2 + 4 * n,
            freq + 2 + 5 * n)


class CoreLayout(NamedTuple):
    """``_core_offsets`` by name, for the Python side."""

    highpass: int
    lowpass: int
    posture_filter: int
    posture: int
    integral: int
    phase: int
    omega: int
    w: int
    c: int
    t: int
    frequency: int
    distribution_residual: int
    torque: int
    torque_posture: int
    torque_cancel: int
    residual: int
    cancel_amplitude: int
    size: int

    @classmethod
    def of(cls, n: int) -> "CoreLayout":
        return cls(*_core_offsets(n))


@kernel
def _biquad_z(z, k, blob, b, x):
    """One sample of the biquad ``blob[b:b + 5]`` on the state ``z[k:k + 2]`` (transposed DF-II)."""
    b0, b1, b2, a1, a2 = blob[b], blob[b + 1], blob[b + 2], blob[b + 3], blob[b + 4]
    s1, s2 = z[k], z[k + 1]
    out = b0 * x + s1
    z[k] = b1 * x - a1 * out + s2
    z[k + 1] = b2 * x - a2 * out
    return out


@kernel
def arm_core_kernel(z, y, r, rdot, t, ints, blob):
    """Steps 1-6 of the module docstring for the sample at ``t`` (s), in place on the core state
    ``z``: measured angles ``y``, reference ``r`` (rad) and its rate ``rdot`` (rad/s). The joint
    torques go to ``z``'s torque (posture + cancelling, N m), torque_posture, torque_cancel."""
    n, kt = ints[0], ints[1]
    dt = blob[_B_DT]
    (o_hp, o_lp, o_pf, o_post, o_int, o_phase, o_omega, o_w, o_c, o_t, o_freq, _, o_tau, o_taup, o_tauc, o_res,
     o_camp, _) = _core_offsets(n)
    b_fw, b_kp, b_ki, b_kd, b_zmax, b_tmax = (_B_JOINTS, _B_JOINTS + n, _B_JOINTS + 2 * n, _B_JOINTS + 3 * n,
                                              _B_JOINTS + 4 * n, _B_JOINTS + 5 * n)
    b_dir = _B_JOINTS + 6 * n
    b_s = _B_JOINTS + 7 * n
    b_m = b_s + kt * n * n * 2
    # 1. band-pass (the residual s) and the posture's low-pass
    for i in range(n):
        v = _biquad_z(z, o_hp + 2 * i, blob, _B_HP, y[i])
        z[o_res + i] = _biquad_z(z, o_lp + 2 * i, blob, _B_LP, v)
    active = t >= blob[_B_START]
    # 2. posture hold
    for i in range(n):
        yp = _biquad_z(z, o_pf + 2 * i, blob, _B_PF, y[i])
        e = r[i] - yp
        dyp = (yp - z[o_post + i]) / dt
        zmax = blob[b_zmax + i]
        zi = min(max(z[o_int + i] + e * dt, -zmax), zmax)
        z[o_int + i] = zi
        z[o_post + i] = yp
        z[o_taup + i] = blob[b_kp + i] * e + blob[b_ki + i] * zi + blob[b_kd + i] * (rdot[i] - dyp)
    # 3. path at the current frequency (the grid point nearest omega)
    phi, omega = z[o_phase], z[o_omega]
    rot_re, rot_im = math.cos(phi), math.sin(phi)
    k = int(round((omega - blob[_B_OMEGA0]) / blob[_B_TSTEP]))
    k = min(max(k, 0), kt - 1)
    s_row, m_row = b_s + k * n * n * 2, b_m + k * n * n * 2
    # 4. WFLC on the reconstructed tremor
    num, den = 0.0, blob[_B_AMIN2]
    eps = np.empty(n)
    for i in range(n):
        sc_re, sc_im = 0.0, 0.0
        for j in range(n):
            g_re, g_im = blob[s_row + 2 * (i * n + j)], blob[s_row + 2 * (i * n + j) + 1]
            c_re, c_im = z[o_c + 2 * j], z[o_c + 2 * j + 1]
            sc_re += g_re * c_re - g_im * c_im
            sc_im += g_re * c_im + g_im * c_re
        d = z[o_res + i] - (sc_re * rot_re - sc_im * rot_im)
        w_re, w_im = z[o_w + 2 * i], z[o_w + 2 * i + 1]
        wr_re, wr_im = w_re * rot_re - w_im * rot_im, w_re * rot_im + w_im * rot_re
        ei = d - wr_re
        eps[i] = ei
        fw = blob[b_fw + i]
        num += fw * ei * (-wr_im)
        den += fw * (w_re * w_re + w_im * w_im)
    if active:
        omega += dt * blob[_B_KW] * num / den
    omega = min(max(omega, blob[_B_WMIN]), blob[_B_WMAX])
    mu_w = blob[_B_MUW]
    for i in range(n):  # w += mu_w eps conj(rot)
        z[o_w + 2 * i] += mu_w * eps[i] * rot_re
        z[o_w + 2 * i + 1] -= mu_w * eps[i] * rot_im
    # 5. MIMO filtered-x LMS through the inverse path
    if active:
        mu_c = blob[_B_MUC]
        for j in range(n):
            ms_re, ms_im = 0.0, 0.0
            for i in range(n):
                ms_re += blob[m_row + 2 * (j * n + i)] * z[o_res + i]
                ms_im += blob[m_row + 2 * (j * n + i) + 1] * z[o_res + i]
            # c -= mu_c (M s) conj(rot)
            c_re = z[o_c + 2 * j] - mu_c * (ms_re * rot_re + ms_im * rot_im)
            c_im = z[o_c + 2 * j + 1] - mu_c * (ms_im * rot_re - ms_re * rot_im)
            a = math.hypot(c_re, c_im)
            tmax = blob[b_tmax + j]
            if a > tmax:
                c_re *= tmax / a
                c_im *= tmax / a
            z[o_c + 2 * j] = c_re
            z[o_c + 2 * j + 1] = c_im
        norm = 0.0
        for j in range(n):
            norm += blob[b_dir + j] * blob[b_dir + j]
        if norm > 0.0:  # onto the cancelling line: C = d (d . C)
            p_re, p_im = 0.0, 0.0
            for j in range(n):
                p_re += blob[b_dir + j] * z[o_c + 2 * j]
                p_im += blob[b_dir + j] * z[o_c + 2 * j + 1]
            for j in range(n):
                z[o_c + 2 * j] = blob[b_dir + j] * p_re
                z[o_c + 2 * j + 1] = blob[b_dir + j] * p_im
    # 6. command one sample ahead
    phi = (phi + omega * dt) % (2.0 * math.pi)
    rot_re, rot_im = math.cos(phi), math.sin(phi)
    z[o_phase] = phi
    z[o_omega] = omega
    z[o_t] = t
    z[o_freq] = omega / (2.0 * math.pi)
    for j in range(n):
        c_re, c_im = z[o_c + 2 * j], z[o_c + 2 * j + 1]
        tc = (c_re * rot_re - c_im * rot_im) if active else 0.0
        z[o_tauc + j] = tc
        z[o_tau + j] = z[o_taup + j] + tc
        z[o_camp + j] = math.hypot(c_re, c_im)


@kernel
def torque_matrix_kernel(q, ints, blob, a):
    """The tabulated static torque matrix at the posture ``q`` (n,) rad into ``a`` (n, m):
    multilinear in the grid (``ArmCanceller.__init__``), held beyond its ends."""
    n, m = ints[0], ints[2]
    b_lo = ints[5]
    b_step, b_val = b_lo + n, b_lo + 2 * n
    base = np.empty(n, dtype=np.int64)
    frac = np.empty(n)
    for j in range(n):
        g = ints[6 + j]
        u = (q[j] - blob[b_lo + j]) / blob[b_step + j]
        i = int(math.floor(u)) if u == u else 0
        i = min(max(i, 0), g - 2)
        f = min(max(u - i, 0.0), 1.0)
        base[j] = i
        frac[j] = f
    a[:, :] = 0.0
    for corner in range(1 << n):
        w = 1.0
        index = 0
        for j in range(n):
            up = (corner >> j) & 1
            w *= frac[j] if up else 1.0 - frac[j]
            index = index * ints[6 + j] + base[j] + up
        off = b_val + index * n * m
        for jj in range(n):
            for mm in range(m):
                a[jj, mm] += w * blob[off + jj * m + mm]


@kernel
def arm_canceller_kernel(z, y, applied, r, integrate, ints, blob, metrics):
    """One controller period (``CompiledStep``'s signature; ``applied``, ``integrate`` and
    ``metrics`` unused): the sample's time ``t0 + k dt`` and the reference's rate (backward
    difference, 0 at the first sample) from the state, the tabulated torque matrix at the posture
    every ``distribution_period``, ``arm_core_kernel``, the extra torque, the distribution; the
    excitations ``min(1, e)`` at the state's command slots."""
    n, m, every, max_it = ints[0], ints[2], ints[3], ints[4]
    dt = blob[_B_DT]
    layout = _core_offsets(n)
    o_post, o_dres, o_tau, core = layout[3], layout[11], layout[12], layout[17]
    o_k, o_t0, o_rprev = core, core + 1, core + 2
    o_extra, o_lam, o_a = o_rprev + n, o_rprev + 2 * n, o_rprev + 3 * n
    o_e = o_a + n * m
    o_cmd = o_e + m
    k = int(z[o_k])
    t = z[o_t0] + k * dt
    a = z[o_a:o_a + n * m].reshape((n, m))
    if k > 0 and k % every == 0:
        torque_matrix_kernel(z[o_post:o_post + n], ints, blob, a)
    rdot = np.empty(n)
    for i in range(n):
        rdot[i] = (r[i] - z[o_rprev + i]) / dt if k > 0 else 0.0
        z[o_rprev + i] = r[i]
    z[o_k] = k + 1
    arm_core_kernel(z, y, r, rdot, t, ints, blob)
    for i in range(n):
        z[o_tau + i] += z[o_extra + i]
    e = z[o_e:o_e + m]
    z[o_dres] = distribute_torque_kernel(a, z[o_tau:o_tau + n], z[o_lam:o_lam + n], e, max_it)
    for i in range(m):
        z[o_cmd + i] = min(e[i], 1.0)


class ArmCancellerState(NamedTuple):
    """The canceller's state: the core state vector ``z`` (``arm_core_kernel``) of ``n`` joints,
    read through the properties below (per-joint entries are tuples in joint order)."""

    z: np.ndarray
    n: int

    @property
    def layout(self) -> CoreLayout:
        return CoreLayout.of(self.n)

    def _pairs(self, o: int) -> tuple[tuple[float, float], ...]:
        return tuple((float(self.z[o + 2 * i]), float(self.z[o + 2 * i + 1])) for i in range(self.n))

    def _complex(self, o: int) -> tuple[complex, ...]:
        return tuple(complex(self.z[o + 2 * i], self.z[o + 2 * i + 1]) for i in range(self.n))

    def _floats(self, o: int) -> tuple[float, ...]:
        return tuple(float(v) for v in self.z[o:o + self.n])

    @property
    def highpass(self) -> tuple[tuple[float, float], ...]:
        return self._pairs(self.layout.highpass)

    @property
    def lowpass(self) -> tuple[tuple[float, float], ...]:
        return self._pairs(self.layout.lowpass)

    @property
    def posture_filter(self) -> tuple[tuple[float, float], ...]:
        return self._pairs(self.layout.posture_filter)

    @property
    def posture(self) -> tuple[float, ...]:
        """y_p, the low-passed angles (rad)."""
        return self._floats(self.layout.posture)

    @property
    def integral(self) -> tuple[float, ...]:
        """int (r - y_p) dt (rad s)."""
        return self._floats(self.layout.integral)

    @property
    def phase(self) -> float:
        """phi (rad, in [0, 2 pi))."""
        return float(self.z[self.layout.phase])

    @property
    def omega(self) -> float:
        """The frequency estimate (rad/s)."""
        return float(self.z[self.layout.omega])

    @property
    def w(self) -> tuple[complex, ...]:
        """The WFLC phasors of the reconstructed tremor (rad)."""
        return self._complex(self.layout.w)

    @property
    def c(self) -> tuple[complex, ...]:
        """The cancelling torque phasors (N m)."""
        return self._complex(self.layout.c)

    @property
    def t(self) -> float:
        """Time of the last sample (s)."""
        return float(self.z[self.layout.t])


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


def _initial_core(design: ArmCancellerDesign, y0: Sequence[float], t0: float, z: np.ndarray) -> None:
    """Filters at rest on ``y0``, phase 0, the initial frequency, no phasors, into ``z[:core]``."""
    o = CoreLayout.of(design.n_joints)
    z[:o.size] = 0.0
    for i, v in enumerate(float(v) for v in y0):
        z[o.highpass + 2 * i:o.highpass + 2 * i + 2] = _biquad_rest(design.highpass, v)
        z[o.posture_filter + 2 * i:o.posture_filter + 2 * i + 2] = _biquad_rest(design.posture_lowpass, v)
        z[o.posture + i] = v
    z[o.omega] = 2.0 * math.pi * design.params.initial_frequency_hz
    z[o.t] = float(t0)


def initial_state(design: ArmCancellerDesign, y0: Sequence[float], t0: float = 0.0) -> ArmCancellerState:
    """Filters at rest on the angles ``y0`` (rad), phase 0, the initial frequency, no phasors."""
    n = design.n_joints
    z = np.zeros(CoreLayout.of(n).size)
    _initial_core(design, y0, t0, z)
    return ArmCancellerState(z, n)


def _output(z: np.ndarray, n: int) -> ArmCancellerOutput:
    o = CoreLayout.of(n)
    part = [tuple(float(v) for v in z[k:k + n]) for k in (o.torque, o.torque_posture, o.torque_cancel, o.residual)]
    return ArmCancellerOutput(*part, float(z[o.frequency]))


def arm_canceller_step(design: ArmCancellerDesign, state: ArmCancellerState, *, y: Sequence[float],
                       r: Sequence[float], rdot: Sequence[float], t: float
                       ) -> tuple[ArmCancellerState, ArmCancellerOutput]:
    """Advance the canceller to the sample at ``t`` (s): measured angles ``y`` (J,) rad, reference
    ``r`` (J,) rad and its rate ``rdot`` (J,) rad/s. Returns the new state and the joint torques (N m) for the period that starts
    at ``t`` (steps 1-6 of the module docstring; ``arm_core_kernel``). Pure: ``state`` is not modified."""
    n = design.n_joints
    z = state.z.copy()
    arm_core_kernel(z, np.asarray(y, dtype=np.float64), np.asarray(r, dtype=np.float64),
                    np.asarray(rdot, dtype=np.float64), float(t), design.ints, design.blob)
    return ArmCancellerState(z, n), _output(z, n)


#: Muscle-space torque matrices on the posture grid, by nominal arm, joints and muscles: they depend
#: on the nominal model alone, which every run of a study shares (a grid is ~9,000 equilibria,
#: about 1 s). The oldest of more than ``_MUSCLE_GRIDS_KEPT`` is dropped.
_MUSCLE_GRIDS: dict[str, np.ndarray] = {}
_MUSCLE_GRIDS_KEPT = 4


@register_controller
class ArmCanceller(Controller):
    """Joint-space posture hold + MIMO feed-forward tremor canceller, distributed to the muscles
    through the nominal model's moment arms (one excitation per muscle; behind a stimulator, one
    command per electrode, through the muscles each reaches).

    One period is ``arm_canceller_kernel`` (numba) over a state vector, called by ``compute`` and,
    through ``compiled_step``, by the runner's compiled loop: both paths run the same compiled
    operations, so their results are identical bit for bit. The static torque matrix is
    tabulated at construction on a ``TORQUE_GRID_DEG`` grid over the controlled joints'
    anatomical ranges (once per nominal arm in a process) and interpolated at the posture
    (``torque_matrix_kernel``)."""

    name: ClassVar[str] = "arm_canceller"
    description: ClassVar[str] = (
        "whole-arm tremor canceller: joint-space posture hold + WFLC/MIMO filtered-x LMS through the "
        "identified coupled path, joint torques distributed to muscles by their moment arms (measured angles only)"
    )
    observes: ClassVar[str] = OBSERVES_JOINT_ANGLE
    command_kinds: ClassVar[tuple[str, ...]] = ("muscle", "channel")
    Params = ArmCancellerParams
    #: Spacing of the torque matrix's posture grid (deg).
    TORQUE_GRID_DEG: ClassVar[float] = 2.0

    @classmethod
    def validate_params(cls, params: Mapping[str, Any], sample_time: float, joints: tuple[str, ...]) -> list[str]:
        bad = [j for j in joints if j not in ARM_JOINTS]
        if bad:
            return [f"joints {bad} are not Arm26's ({', '.join(ARM_JOINTS)})"]
        return [f"{k}: {m}" for k, m in ArmCancellerParams(**dict(params)).problems(len(joints), sample_time)]

    def __init__(self, params: ArmCancellerParams, context: ControllerContext):
        super().__init__(params, context)
        if context.command_kind not in self.command_kinds:
            raise ValueError(f"{self.name}: emits one excitation per muscle (no mapping) or one command per "
                             f"electrode; got command_kind {context.command_kind!r}")
        if context.command_kind == "channel" and context.electrode_reach is None:
            raise ValueError(f"{self.name}: command_kind 'channel' needs the electrodes' reach (context.electrode_reach)")
        spec = context.nominal
        if spec is None or not hasattr(spec, "muscle_properties"):
            raise ValueError(f"{self.name}: needs the nominal Arm26 (context.nominal)")
        self._joint_index = [ARM_JOINTS.index(j) for j in context.joints]
        self.design = d = ArmCancellerDesign.from_params(params, context.sample_time, len(context.joints))
        self._props = [Thelen2003Properties(name=m, **dict(spec.muscle_properties[m])) for m in context.muscles]
        self._moment_arms = MomentArms(spec)
        self._q_full = np.array([context.locked_joints.get(j, 0.0) for j in ARM_JOINTS], dtype=float)
        held = dict(zip(ARM26_MUSCLES, params.held_activation))
        self._headroom = np.array([1.0 - held.get(m, 0.0) for m in context.muscles])
        self._every = max(1, int(round(params.distribution_period / context.sample_time)))
        n, m = len(context.joints), len(self.command_names)
        # the torque matrix on the posture grid
        ranges = coordinate_ranges()
        step = math.radians(self.TORQUE_GRID_DEG)
        axes = []
        for j in context.joints:
            lo, hi = ranges[j]
            axes.append(lo + step * np.arange(max(2, int(math.ceil((hi - lo) / step - 1e-9)) + 1)))
        key = repr((spec, tuple(context.joints), tuple(context.muscles), sorted(context.locked_joints.items()),
                    self.TORQUE_GRID_DEG))
        values = _MUSCLE_GRIDS.get(key)
        if values is None:
            values = np.empty(tuple(len(a) for a in axes) + (n, len(context.muscles)))
            for index in np.ndindex(*values.shape[:n]):
                values[index] = self._muscle_torque_matrix([axes[j][i] for j, i in enumerate(index)])
            values.setflags(write=False)
            while len(_MUSCLE_GRIDS) >= _MUSCLE_GRIDS_KEPT:
                _MUSCLE_GRIDS.pop(next(iter(_MUSCLE_GRIDS)))
            _MUSCLE_GRIDS[key] = values
        if context.command_kind == "channel":
            values = self._per_electrode(values)
        self._blob = np.concatenate([d.blob, [a[0] for a in axes], [step] * n, values.ravel()])
        self._ints = np.array([n, d.ints[1], m, self._every, 20, d.blob.size, *(len(a) for a in axes)], dtype=np.int64)
        self._blob.setflags(write=False)
        self._ints.setflags(write=False)
        self._acc = np.zeros(0)
        self._layout = layout = CoreLayout.of(n)
        core = layout.size
        self._o_k, self._o_t0, self._o_rprev = core, core + 1, core + 2
        self._o_extra, self._o_lam, self._o_a = core + 2 + n, core + 2 + 2 * n, core + 2 + 3 * n
        self._o_cmd = self._o_a + n * m + m
        self._z = np.zeros(self._o_cmd + m)
        self._n = n
        self._started = False
        keys = ["frequency_hz", "distribution_residual"]
        for kind in ("torque", "torque_posture", "torque_cancel", "residual", "cancel_amplitude"):
            keys += [f"{kind}.{j}" for j in context.joints]
        self._keys = tuple(keys)
        self._internal_index = np.arange(layout.frequency, layout.frequency + len(keys), dtype=np.int64)
        self._command_index = np.arange(self._o_cmd, self._o_cmd + m, dtype=np.int64)
        # load the compiled kernels now, not in the run's first period (on a scratch state)
        scratch = self._z.copy()
        _initial_core(d, self._moment_q(), 0.0, scratch)
        q = scratch[layout.posture:layout.posture + n]
        torque_matrix_kernel(q, self._ints, self._blob, scratch[self._o_a:self._o_a + n * m].reshape(n, m))
        arm_canceller_kernel(scratch, q.copy(), self._acc, q.copy(), True,
                             self._ints, self._blob, self._acc)

    def _moment_q(self) -> np.ndarray:
        """The controlled joints' angles of ``_q_full`` (rad)."""
        return self._q_full[self._joint_index].copy()

    def torque_matrix(self, q: Sequence[float]) -> np.ndarray:
        """The static torque matrix ``A`` (J, M) N m per unit activation at the controlled joints'
        angles ``q`` (rad; locked joints at their locked angles), from MuJoCo's moment arms (the
        grid's entries; ``torque_matrix_kernel`` interpolates them). Commanding electrodes
        (``command_kind`` ``"channel"``), ``A diag(1 - a_n) R^T`` (J, electrodes) with ``R`` the
        electrodes' reach:
        N m per unit channel command (a fraction of the fused tetanic force), so that the
        distribution works in electrode space (an electrode's spill-over onto a muscle of the other
        joint is in its column), each muscle's share scaled by the headroom ``1 - a_n`` its held
        activation leaves it (``held_activation``)."""
        a = self._muscle_torque_matrix(q)
        return self._per_electrode(a) if self.context.command_kind == "channel" else a

    def _muscle_torque_matrix(self, q: Sequence[float]) -> np.ndarray:
        """``A`` (J, muscles) at the controlled joints' angles ``q`` (rad)."""
        full = self._q_full.copy()
        full[self._joint_index] = q
        lengths, arms = self._moment_arms.at(full)
        return static_torque_matrix(arms[:, self._joint_index], activation_force_gain(self._props, lengths))

    def _per_electrode(self, a: np.ndarray) -> np.ndarray:
        """``A diag(1 - a_n) R^T`` (..., J, electrodes) of muscle-space matrices ``a`` (..., J, muscles)."""
        return (a * self._headroom) @ self.context.electrode_reach.T

    def reset(self, obs: Observation, ref: ReferenceSample) -> None:
        n, m, z = self._n, len(self.command_names), self._z
        z[:] = 0.0
        _initial_core(self.design, obs.q, float(obs.t), z)
        z[self._o_t0] = float(obs.t)
        torque_matrix_kernel(np.asarray(obs.q, dtype=np.float64), self._ints, self._blob,
                             z[self._o_a:self._o_a + n * m].reshape(n, m))
        self._started = False

    def extra_torque(self, t: float) -> np.ndarray | None:
        """Torque (J,) N m added to the command at ``t`` s: none (a path identification adds a probe;
        such a controller runs on the Python path)."""
        return None

    def compute(self, obs: Observation, ref: ReferenceSample) -> np.ndarray:
        if not self._started:
            self.reset(obs, ref)
        self._started = True
        n, z = self._n, self._z
        extra = self.extra_torque(float(obs.t))
        z[self._o_extra:self._o_extra + n] = 0.0 if extra is None else extra
        arm_canceller_kernel(z, np.asarray(obs.q, dtype=np.float64), self._acc, np.asarray(ref.r, dtype=np.float64),
                             True, self._ints, self._blob, self._acc)
        return z[self._command_index]

    def compiled_step(self) -> CompiledStep | None:
        """``arm_canceller_kernel`` over the state vector (the runner's compiled loop); ``None``
        for a subclass that adds an ``extra_torque`` (Python)."""
        if type(self).extra_torque is not ArmCanceller.extra_torque:
            return None
        return CompiledStep(arm_canceller_kernel, self._z, self._ints, self._blob, self._acc, self._command_index,
                            self._internal_index, lambda t: None)

    @property
    def state(self) -> ArmCancellerState | None:
        """The current core state (a copy; ``None`` before the first sample)."""
        return ArmCancellerState(self._z[:self._layout.size].copy(), self._n) if self._started else None

    def internals(self) -> Mapping[str, float]:
        """``frequency_hz`` (Hz), ``distribution_residual`` (N m) and per joint ``torque``,
        ``torque_posture``, ``torque_cancel`` (N m), ``residual`` (rad), ``cancel_amplitude`` (N m)."""
        if not self._started:
            return {k: float("nan") for k in self._keys}
        return dict(zip(self._keys, (float(v) for v in self._z[self._internal_index])))

    def internal_names(self) -> tuple[str, ...]:
        return self._keys

    def internal_values(self) -> np.ndarray:
        if not self._started:
            return np.full(len(self._keys), np.nan)
        return self._z[self._internal_index]

    def metrics(self) -> Mapping[str, float]:
        """The final frequency estimate (Hz) and each joint's cancelling amplitude (N m)."""
        if not self._started:
            return {}
        st = ArmCancellerState(self._z, self._n)
        out = {"frequency_hz": st.omega / (2.0 * math.pi)}
        for j, c in zip(self.context.joints, st.c):
            out[f"cancel_amplitude.{j}"] = abs(c)
        return out
