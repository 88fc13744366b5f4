"""The chapter-2 chain on the MuJoCo Arm26 (``protocols/asmc_*.yaml``, ``predictor_vs_asmc_elbow``).

References: the dissertation's section 2.2.3 (torque-driven two-link arm of eq. 2.1 with
Table 2.1's physical parameters under the nominal-model ASMC: "converges after 1.5 s") and
section 2.5 (the chain on OpenSim's Arm26: "converge to the reference trajectories after 2 s",
maximum error 1.5 deg with C = diag(3, 11), 0.9/1 deg with C = diag(4, 40) and a 0.1 deg
boundary); ``fes_bench.controllers.two_link`` for eq. 2.1; a linear program on the plant's own
muscles (force bounds at minimum and full activation at the trajectory's MTU speeds, inertia
and gravity from MuJoCo's inverse dynamics) for what the muscles can do, checked against
``fes_bench.plant.feasibility.StaticArm`` at rest. Figures measured on this machine are quoted next
to each tolerance.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy import optimize

from arm_models.arm26 import ARM26_JOINTS, ARM26_MUSCLES, MomentArms, default_spec
from fes_bench.protocol.spec import read_yaml
from fes_bench.run.load import load_protocol, protocol_from_tree
from fes_bench.controllers import two_link
from fes_bench.protocol.schema import to_plain
from fes_bench.controllers.asmc import AsmcController, AsmcParams, AsmcTorqueController
from fes_bench.controllers.grg import STATUS_NAMES
from fes_bench.controllers.backstepping import BacksteppingLaw, fiber_length_from_force
from fes_bench.plant.feasibility import StaticArm
from fes_bench.plant.build import build_engine, muscle_model
from fes_bench.run.runner import make_controller, reference_arrays
from fes_bench.run.protocol_run import run_protocol
from muscles import Thelen2003Muscle, Thelen2003Properties
from muscles import Millard2012EquilibriumMuscle

PROTOCOLS = Path(__file__).resolve().parents[3] / "protocols"
DEG = math.pi / 180.0


def protocol(name: str, variant: str | None = None, sets: list[str] | None = None):
    return load_protocol(PROTOCOLS / f"{name}.yaml", sets, variant=variant)


def errors_deg(result) -> tuple[np.ndarray, np.ndarray]:
    """(t, |q - r| in deg per joint, Arm26 order) of a run."""
    df = result.timeseries
    joints = [j for j in ARM26_JOINTS if f"reference.{j}" in df]
    err = np.column_stack([df[f"q.{j}"] - df[f"reference.{j}"] for j in joints])
    return df["time"].to_numpy(), np.abs(np.degrees(err))


# ----------------------------------------------------------------------------- the torque arm
def test_mujoco_arm_with_table_2_1_bodies_is_the_physical_two_link_arm() -> None:
    # M(q), G(q) and the velocity terms of the MuJoCo skeleton with the protocol's body
    # overrides against eq. 2.1 with Table 2.1's physical parameters, on a 16 x 14 posture grid.
    engine, _ = build_engine(protocol("asmc_two_link_torque"))
    assert engine.joint_names == ARM26_JOINTS and engine.muscle_names == ()
    model, data = engine.model, mujoco.MjData(engine.model)
    worst = {"physical": np.zeros(3), "nominal": np.zeros(3)}
    scale = np.zeros(2)
    speed = np.array([1.5, -2.0])
    for qs in np.radians(np.arange(-30.0, 121.0, 10.0)):
        for qe in np.radians(np.arange(0.0, 131.0, 10.0)):
            q = np.array([qs, qe])
            data.qpos[:], data.qvel[:] = q, 0.0
            mujoco.mj_forward(model, data)
            mass = np.zeros((2, 2))
            mujoco.mj_fullM(model, data, mass)
            gravity = data.qfrc_bias.copy()
            data.qvel[:] = speed
            mujoco.mj_forward(model, data)
            velocity_terms = data.qfrc_bias - gravity
            scale = np.maximum(scale, [np.abs(mass).max(), np.abs(gravity).max()])
            for key, arm in (("physical", two_link.TABLE_2_1_PHYSICAL), ("nominal", two_link.TABLE_2_1_NOMINAL)):
                g_arm = two_link.gravity_torque(arm, q)
                c_arm = two_link.inverse_dynamics(arm, q, speed, np.zeros(2)) - g_arm
                worst[key] = np.maximum(worst[key], [
                    np.abs(mass - two_link.mass_matrix(arm, q)).max(), np.abs(gravity - g_arm).max(),
                    np.abs(velocity_terms - c_arm).max(),
                ])
    # The skeleton keeps Arm26's joint geometry, which eq. 2.1 idealises: the joint axes are
    # 6.5 deg apart and up to 3.4 deg off z, the elbow sits 12 mm off the humerus's plane and
    # l_BD is 0.2904 m, not 0.29. Measured: M 0.50 % of max |M|, G 0.82 % of max |G| (0.080 N m),
    # velocity terms 0.0038 N m at (1.5, -2) rad/s.
    phys = worst["physical"]
    assert phys[0] <= 0.01 * scale[0]
    assert phys[1] <= 0.015 * scale[1]
    assert phys[2] <= 0.01
    # ... while the controller's nominal arm is 36 % / 25 % off (the mismatch the ASMC rejects).
    assert worst["nominal"][0] >= 20.0 * phys[0] and worst["nominal"][1] >= 20.0 * phys[1]


def test_torque_arm_tracks_within_one_degree_after_1_5_s() -> None:
    # Bar 1 (section 2.2.3): |e| <= 1 deg at both joints for t >= 1.5 s despite the parameter
    # mismatch. Measured 0.165 deg shoulder, 0.174 deg elbow (from rest hanging, 30/70 deg off).
    p = protocol("asmc_two_link_torque")
    engine, _ = build_engine(p)
    controller = make_controller(p, engine)
    assert isinstance(controller, AsmcTorqueController)
    assert controller.arm == two_link.TABLE_2_1_NOMINAL  # its own model, not the plant's bodies
    result = run_protocol(p)
    t, err = errors_deg(result)
    assert err[t >= 1.5].max(axis=0).tolist() <= [1.0, 1.0]
    assert err[0].tolist() == pytest.approx([30.0, 70.0])  # the transient is really there


# ----------------------------------------------------------------------------- feasibility
def _margins(engine, arms: MomentArms, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """(2,) N m: how far each joint's achievable net muscle moment, with the other joint's
    equation met, extends beyond the moment the motion ``(q, qd, qdd)`` needs (negative: short).

    The needed moments are MuJoCo's inverse dynamics (inertia, velocity terms, gravity); each
    muscle's force lies between its equilibrium tendon force at minimum and at full activation
    at the MTU speed the motion imposes (force-velocity included); one LP per joint and sign.
    """
    data = mujoco.MjData(engine.model)
    data.qpos[:], data.qvel[:], data.qacc[:] = q, qd, qdd
    mujoco.mj_inverse(engine.model, data)
    need = data.qfrc_inverse.copy()
    lengths, r = arms.at(q)
    lengths, r = lengths.copy(), r.copy()
    speed = -(r @ qd)
    muscles = engine.muscles
    a_min = muscles.params[:, 7]
    lo, hi = np.empty(6), np.empty(6)
    for i in range(6):
        vmt = np.where(np.arange(6) == i, speed, 0.0)
        hi[i] = muscles.equilibrium(np.ones(6), lengths, vmt).tendon_force[i]
        try:
            lo[i] = muscles.equilibrium(a_min, lengths, vmt).tendon_force[i]
        except ValueError:  # a slack, shortening muscle has no equilibrium at a_min: its floor at rest
            lo[i] = muscles.equilibrium(a_min, lengths).tendon_force[i]
    out = np.empty(2)
    for j in range(2):
        other = 1 - j
        reach = []
        for sign in (-1.0, 1.0):
            res = optimize.linprog(sign * r[:, j], A_eq=r[:, [other]].T, b_eq=[need[other]], bounds=list(zip(lo, hi)),
                                   method="highs")
            reach.append(float(r[:, j] @ res.x) if res.status == 0 else math.nan)
        out[j] = min(reach[0] - need[j], need[j] - reach[1])
    return np.nan_to_num(out, nan=-np.inf)


def _trajectory_margins(name: str, variant: str | None, muscle: str, step: float = 0.1) -> np.ndarray:
    """(N, 2) margins along the references of protocol ``name`` (``variant``) over one period,
    4 pi s sampled every ``step`` s, on a plant with ``muscle`` muscles."""
    p = protocol(name, variant, sets=[f"model.muscle_model={muscle}"])
    engine, _ = build_engine(p)
    arms = MomentArms(engine.arm.spec)
    r, rd, rdd = reference_arrays(p, ARM26_JOINTS, np.arange(0.0, 4.0 * math.pi, step))
    return np.array([_margins(engine, arms, q, qd, qdd) for q, qd, qdd in zip(r, rd, rdd)])


def test_margin_lp_at_rest_equals_static_arm() -> None:
    # At zero speed and acceleration the LP is fes_bench.plant.feasibility's static capacity.
    p = protocol("asmc_arm26_tracking")
    engine, _ = build_engine(p)
    static = StaticArm(engine)
    for q in (np.array([5.0, 70.0]) * DEG, np.array([30.0, 70.0]) * DEG, np.array([-3.0, 100.0]) * DEG):
        margin = static.capacity(q).margin
        np.testing.assert_allclose(_margins(engine, MomentArms(engine.arm.spec), q, np.zeros(2), np.zeros(2)),
                                   np.nan_to_num(margin, nan=-np.inf), atol=1e-6)  # N m, LP tolerance


def test_chapter_2_shoulder_reference_is_infeasible_the_reachable_one_is_not() -> None:
    # Section 2.2.3's shoulder 30 + 20 sin(0.5 t) deg: the muscles fall short over most of the
    # period (measured: 63 % of the samples, worst -11.6 N m at the shoulder). The `reachable`
    # references, shared by every asmc_arm26 protocol (shoulder 4 + 6 sin(0.5 t) deg), keep a
    # margin all along (measured >= 2.79 N m shoulder, 8.97 N m elbow on Thelen; 0.77 / 7.50 N m
    # on Millard, least at the shoulder near elbow 98 deg, where 5 + 8 sin(0.5 t) fell short).
    chapter_2 = _trajectory_margins("asmc_arm26_tracking", None, "thelen")
    assert np.mean(chapter_2.min(axis=1) < 0.0) > 0.5
    assert chapter_2[:, 0].min() < -5.0
    reachable = protocol("asmc_arm26_millard", "reachable").reference
    for name, variant in (("asmc_arm26_millard", "force_feedback"), ("asmc_arm26_tracking", "reachable"),
                          ("asmc_arm26_tracking", "cmc"), ("asmc_arm26_tracking_tight", "reachable")):
        assert protocol(name, variant).reference == reachable, (name, variant)
    # Floors (N m): 0.3 N m is about what a 0.5 mm moment-arm error (the geometry's RMS bar
    # against OpenSim, docs/arm26_geometry.md) is worth at BIClong's 624 N, so the Millard margin
    # is not within the fit's error; on Thelen, 1 N m (a third of the measured minimum).
    for muscle, floor in (("thelen", 1.0), ("millard", 0.3)):
        margins = _trajectory_margins("asmc_arm26_millard", "reachable", muscle)
        assert margins.min() > floor, muscle


# ----------------------------------------------------------------------------- the muscle chain
def _assert_excitations_inside(result) -> None:
    """Requested excitations inside [0, 1] (nothing for the runner to clip)."""
    df = result.timeseries
    for m in ARM26_MUSCLES:
        requested = df[f"excitation_requested.{m}"].to_numpy()
        assert 0.0 <= requested.min() and requested.max() <= 1.0, m
        assert not df[f"excitation_clipped.{m}"].any(), m


def test_section_2_5_gains_on_arm26() -> None:
    # Bars 2 and 4 with section 2.5's gains. On the chapter-2 reference the shoulder cannot
    # follow (measured max 41 deg after 2 s, 44 % of the GRG solves infeasible); on the
    # reachable variant max |e| for t >= 2 s is 0.54 deg shoulder, 1.36 deg elbow (bar 1.5),
    # the excitations never leave [0, 1] (nothing for the runner to clip; none at 1 after 2 s), and the
    # GRG takes 2.5 iterations per solve on average at 1 N (bar < 5), all of them feasible.
    infeasible = run_protocol(protocol("asmc_arm26_tracking"))
    t, err = errors_deg(infeasible)
    counts = infeasible.metrics["controller.asmc"]["grg_status_counts"]
    assert err[t >= 2.0, 0].max() > 10.0
    assert counts["infeasible"] > 0.3 * sum(counts.values())

    result = run_protocol(protocol("asmc_arm26_tracking", "reachable"))
    t, err = errors_deg(result)
    assert err[t >= 2.0].max(axis=0).tolist() <= [1.5, 1.5]
    _assert_excitations_inside(result)
    df = result.timeseries
    settled = df["time"].to_numpy() >= 2.0
    for m in ARM26_MUSCLES:
        assert df[f"excitation_requested.{m}"].to_numpy()[settled].max() < 0.999, m  # measured peak 0.72 (BIClong)
    grg = result.metrics["controller.asmc"]
    assert grg["grg_mean_iterations"] < 5.0
    assert grg["grg_status_counts"]["infeasible"] == 0


def test_tight_gains_on_arm26() -> None:
    """Bar 2's tight figure: C = diag(4, 40), 0.1 deg boundary, k_max = Phi / 15 ms, with the
    additions of docs/asmc.md ("Tight gains": K_hat <= 0.1, reaching term q = 15 1/s, disturbance
    estimate 8 1/s, force loop in level 2). Max |e| for t >= 2 s <= 1.0 deg (measured 0.01 deg
    shoulder, 0.07 deg elbow: inside the 0.1 deg boundary), excitations inside [0, 1], none at 1
    after 2 s and at 0 in 3 of 10566 samples (BIClong twice, BICshort once); the GRG's
    infeasible solves are the first 0.15 s of the reach from the hanging start (measured 153),
    none after."""
    result = run_protocol(protocol("asmc_arm26_tracking_tight", "reachable"))
    t, err = errors_deg(result)
    assert err[t >= 2.0].max(axis=0).tolist() <= [1.0, 1.0]
    assert err[t >= 2.0].max(axis=0).tolist() <= [0.2, 0.2]  # regression guard on the measured 0.01 / 0.07 deg
    _assert_excitations_inside(result)
    df = result.timeseries
    requested = np.column_stack([df[f"excitation_requested.{m}"].to_numpy()[t >= 2.0] for m in ARM26_MUSCLES])
    assert requested.max() < 1.0
    assert np.count_nonzero(requested <= 0.0) <= 10  # no chattering to the floor
    status = df["controller.asmc.grg.status"].to_numpy()
    assert not np.any(status[t >= 0.5] == STATUS_NAMES.index("infeasible"))
    d_hat = df["controller.asmc.d_hat.r_elbow_flex"].to_numpy()
    assert 0.5 < np.abs(d_hat).max() < 20.0  # rad/s^2: it carries the mismatch, inside its bound


def test_tight_gains_with_the_text_law_lose_the_elbow() -> None:
    # The text's law with the tight gains (variant ``text_law``) holds the layer through the
    # first elbow descent (measured at 3-8 s: 0.008 deg shoulder, 0.071 deg elbow) but loses the
    # elbow when it descends again (from 8.8 s, up to 19.8 deg at 10.5 s) with k_hat at its
    # projection bound: the nominal-arm mismatch (about 3.7 rad/s^2 at the elbow then) exceeds
    # the switching term k_hat + K_hat |u| that a 0.4 deg/s layer lets the muscle chain follow.
    p = protocol("asmc_arm26_tracking_tight", "text_law")
    params = p.controller.params
    additions = ("reaching_rate", "disturbance_bandwidth", "fiber_state", "backstepping", "big_k_max")
    defaults = to_plain(AsmcParams())  # the resolved params spell every default out
    assert {k: params[k] for k in additions} == {k: defaults[k] for k in additions}
    result = run_protocol(p)
    t, err = errors_deg(result)
    assert err[(t >= 3.0) & (t <= 8.0)].max(axis=0).tolist() <= [0.1, 0.1]
    k_hat = result.timeseries["controller.asmc.k_hat.r_elbow_flex"].to_numpy()
    off = (t >= 3.0) & (err[:, 1] > 1.0)
    assert off.any()  # bar 2 missed, so the check below is not vacuous
    assert np.all(k_hat[off] == pytest.approx(params["k_max"]["r_elbow_flex"], rel=1e-12))


@pytest.mark.parametrize("forearm_mass", [1.23, 1.84])  # Arm26's 1.534 kg -20 % / +20 %
def test_tight_chain_is_robust_to_the_forearm_mass(forearm_mass: float) -> None:
    # The plant's forearm changed, the controller's nominal arm (Table 2.1) and muscles not: the
    # tight chain tracks both plants within their bars (measured max 0.1 / 0.06 deg on Thelen,
    # 0.08 / 0.2 deg on Millard for -20 / +20 %; the text's law and section 2.5's gains lose
    # the elbow on these plants, docs/asmc.md).
    for name, bar in (("asmc_arm26_tracking_tight", 1.0), ("asmc_arm26_millard", 3.0)):
        result = run_protocol(protocol(name, "reachable", [f"model.bodies={{r_ulna_radius_hand: {{mass: {forearm_mass}}}}}"]))
        t, err = errors_deg(result)
        assert err[t >= 2.0].max(axis=0).tolist() <= [bar, bar], name


def test_millard_plant_needs_force_feedback_in_the_backstepping() -> None:
    # Isometric force tracking, 0.2 + 0.1 sin(2 pi t) F0 for 3 s at shoulder 5 / elbow 70 deg,
    # of the Thelen backstepping on each plant muscle model. With the measured fiber lengths the
    # Thelen curves misread a Millard fiber (measured error up to 28 % F0, BRA 82 %); with the
    # fiber state from the measured tendon force it is 6.2 % F0. On Thelen both are exact.
    spec = default_spec()
    lengths, _ = MomentArms(spec).at(np.array([5.0, 70.0]) * DEG)
    lengths = lengths.copy()
    props = [Thelen2003Properties(name=m, **dict(spec.muscle_properties[m])) for m in ARM26_MUSCLES]
    f0 = np.array([p.max_isometric_force for p in props])
    law = BacksteppingLaw.create(props)

    def track(plant_model: str, fiber_state: str) -> np.ndarray:
        plant = muscle_model(plant_model, spec)
        a = np.full(6, 0.05)
        lf = plant.equilibrium(a, lengths).fiber_length.copy()
        state, dt, worst = law.initial_state(), 1e-3, np.zeros(6)
        for k in range(3000):
            target = f0 * (0.2 + 0.1 * math.sin(2.0 * math.pi * k * dt))
            force = plant.tendon_force(a, lf, lengths)
            seen = lf
            if fiber_state == "tendon_force":
                seen = np.empty(6)
                fiber_length_from_force(law.muscles.params, force, lengths, lf, seen)
            out, state = law.step(state, dt, target, lengths, np.zeros(6), seen, a, np.zeros(6))
            if k * dt > 0.5:
                worst = np.maximum(worst, np.abs(force - target) / f0)
            for _ in range(2):
                a = plant.activation_step(a, out.excitation, dt / 2)
                lf = plant.fiber_step(a, lf, lengths, np.zeros(6), dt / 2)
        return worst

    assert track("thelen", "measured").max() < 0.002  # measured 0.1 % F0
    assert track("thelen", "tendon_force").max() < 0.002
    assert track("millard", "measured").max() > 0.15
    assert track("millard", "tendon_force").max() < 0.08


def test_millard_protocols() -> None:
    # Bar 3 on the Millard plant, the tight controller unchanged (the same block as
    # asmc_arm26_tracking_tight's, checked here): max |e| for t >= 2 s <= 3 deg (measured 0.01 deg
    # shoulder, 0.07 deg elbow on the reachable references), excitations inside [0, 1] (none at
    # 1 after 2 s; BICshort, at its floor, requests 0 in 8 % of the samples). The
    # force-feedback variant (section 2.5's gains, fiber state from the tendon force,
    # k_l = 0.5 m/s) stays within 3 deg too (measured 0.32 / 0.77 deg). The controller's nominal
    # muscles stay Thelen.
    assert protocol("asmc_arm26_millard").controller == protocol("asmc_arm26_tracking_tight").controller
    tight = run_protocol(protocol("asmc_arm26_millard", "reachable"))
    t, err = errors_deg(tight)
    assert err[t >= 2.0].max(axis=0).tolist() <= [3.0, 3.0]
    assert err[t >= 2.0].max(axis=0).tolist() <= [0.2, 0.2]  # regression guard on the measured 0.01 / 0.07 deg
    _assert_excitations_inside(tight)
    p = protocol("asmc_arm26_millard", "force_feedback")
    engine, _ = build_engine(p)
    controller = make_controller(p, engine)
    assert isinstance(controller, AsmcController) and isinstance(controller.law.muscles, Thelen2003Muscle)
    assert isinstance(engine.muscles, Millard2012EquilibriumMuscle)
    assert controller.moment_arms.__self__.model is not engine.model
    result = run_protocol(p)
    t, err = errors_deg(result)
    assert err[t >= 2.0].max(axis=0).tolist() <= [3.0, 3.0]


def test_one_controller_for_both_plants() -> None:
    """Bar 3 as worded, "controller unchanged": the ``plant_agnostic`` controller (section 2.5's
    shoulder gain, Fig. 2.7's elbow C = 4, eps = 1 deg, force feedback in the backstepping, the
    disturbance estimate at 2 1/s) is one block, the same in the Thelen and the Millard
    protocol, and it meets bar 2's 1.5 deg on Thelen and bar 3's 3 deg on Millard (measured
    0.12 / 0.12 and 0.13 / 0.23 deg for t >= 2 s; 0.55 / 0.52 and 0.33 / 0.69 deg without the
    estimate), its excitations inside [0, 1] (nothing for the runner to clip)."""
    thelen, millard = (protocol(n, "plant_agnostic") for n in ("asmc_arm26_tracking", "asmc_arm26_millard"))
    assert thelen.controller == millard.controller
    assert (thelen.model.muscle_model, millard.model.muscle_model) == ("thelen", "millard")
    for p, bar in ((thelen, 1.5), (millard, 3.0)):
        result = run_protocol(p)
        t, err = errors_deg(result)
        assert err[t >= 2.0].max(axis=0).tolist() <= [bar, bar], p.model.muscle_model
        for m, effort in result.metrics["effort"].items():
            assert effort["saturated_fraction"] == 0.0, m


# ----------------------------------------------------------------------------- one joint locked
def test_locked_shoulder_reduces_eq_2_1_to_the_elbow_row() -> None:
    # With the shoulder welded at q_s, eq. 2.1 leaves M22 qdd_e + h qd_s^2 + G_e = tau_e with
    # qd_s = 0: the reduced (f, g) against MuJoCo's locked Table-2.1 arm (accelerations under a
    # 1 N m elbow torque), and against the full model's elbow row.
    tree = read_yaml(PROTOCOLS / "asmc_two_link_torque.yaml")
    tree["model"]["locked_joints"] = ["r_shoulder_elev"]
    tree["model"]["initial_posture"]["angles"]["r_shoulder_elev"] = 20.0
    del tree["reference"]["r_shoulder_elev"]
    engine, _ = build_engine(protocol_from_tree(tree, base=PROTOCOLS))
    assert engine.joint_names == ("r_elbow_flex",)
    model, data = engine.model, mujoco.MjData(engine.model)
    arm = two_link.TABLE_2_1_PHYSICAL
    for qe, vel in ((0.3, 0.0), (1.2, 1.5), (2.0, -2.0)):
        q, qd = np.array([20.0 * DEG, qe]), np.array([0.0, vel])
        f, g = two_link.reduced_drift_and_gain(arm, q, qd, [1])
        assert f.shape == (1,) and g.shape == (1, 1)
        m11, m12, m22 = two_link.mass_matrix(arm, q).ravel()[[0, 1, 3]]
        bias = two_link.inverse_dynamics(arm, q, qd, np.zeros(2))[1]
        np.testing.assert_allclose([f[0], g[0, 0]], [-bias / m22, 1.0 / m22], rtol=1e-12)
        data.qpos[:], data.qvel[:], data.ctrl[:] = qe, vel, 0.0
        data.ctrl[engine.arm.motor_ids["r_elbow_flex"]] = 1.0  # N m; the tendon actuators stay idle
        mujoco.mj_forward(model, data)
        # The torque eq. 2.1's elbow row needs for MuJoCo's acceleration, (qdd - f) / g, is the
        # 1 N m applied up to the skeleton-vs-eq. 2.1 gravity difference of the first test
        # (tolerance 0.1 N m as there; measured 0.006 N m).
        assert (data.qacc[0] - f[0]) / g[0, 0] == pytest.approx(1.0, abs=0.1)
    with pytest.raises(ValueError, match="free joints"):
        two_link.reduced_drift_and_gain(arm, np.zeros(2), np.zeros(2), [1, 0])


def test_asmc_tracks_the_elbow_with_the_shoulder_locked() -> None:
    # predictor_vs_asmc_elbow's default (Fig. 5.18's reference, section 2.5's elbow gains):
    # measured max 0.73 deg, RMS 0.50 deg for t >= 2 s, settling (1 deg band) at 1.21 s.
    p = protocol("predictor_vs_asmc_elbow")
    result = run_protocol(p)
    t, err = errors_deg(result)
    assert err[t >= 2.0].max() <= 1.0
    assert result.metrics["r_elbow_flex"]["settling_time_s"] < 2.0
    assert result.info["controller_observes"] == "full_state"
    assert [c for c in result.timeseries.columns if c.startswith("controller.asmc.s.")] == [
        "controller.asmc.s.r_elbow_flex"]


@pytest.mark.parametrize("name", ["tremor_postural_elbow", "tremor_kinetic_elbow", "tremor_postural_arm26"])
def test_tremor_protocols_have_a_full_state_asmc_variant(name: str) -> None:
    p = protocol(name, "asmc")
    assert p.controller.name == "asmc" and p.controller.observes == "full_state"
    engine, _ = build_engine(p)
    controller = make_controller(p, engine)
    assert controller.model_joints == tuple(j for j in ARM26_JOINTS if j in p.controlled_joints)


def test_chain_parameters_for_other_plants_are_checked() -> None:
    p = protocol("asmc_arm26_millard", "force_feedback")
    engine, _ = build_engine(p)
    context = make_controller(p, engine).context
    params = dict(p.controller.params)
    with pytest.raises(ValueError, match="fiber_state = 'length'; allowed: measured, tendon_force"):
        AsmcController({**params, "fiber_state": "length"}, context)
    without = {k: v for k, v in params.items() if k != "nominal_muscle_model"}
    with pytest.raises(ValueError, match="muscle_model 'millard'.*set nominal_muscle_model: thelen"):
        AsmcController(without, context)
    with pytest.raises(ValueError, match="'c' needs exactly the joints r_elbow_flex"):
        elbow = make_controller(protocol("predictor_vs_asmc_elbow"), build_engine(protocol("predictor_vs_asmc_elbow"))[0])
        AsmcController({"c": {"r_shoulder_elev": 11.0, "r_elbow_flex": 3.0}}, elbow.context)
