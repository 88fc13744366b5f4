"""The compiled Arm26 against its source, ``arm_models/data/arm26.osim`` (OpenSim 4 Arm26 model).

Reference: the .osim's own numbers (read with ``arm_models.osim.read_osim``): masses, centres of
mass, full inertias, joint frames and axes, gravity, path points. Also the contract the engine
relies on (tendon/actuator layout), spec overrides and locked joints.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from arm_models.arm26 import (
    ARM26_JOINTS,
    ARM26_MUSCLES,
    OSIM_PATH,
    MomentArms,
    WrapSet,
    build_mjcf,
    compile_arm,
    default_spec,
    load_wraps,
    mtu_geometry,
    rotation_axis_angle,
    rotation_xyz,
)
from arm_models.osim import read_osim

OSIM = read_osim(OSIM_PATH)


@pytest.fixture(scope="module")
def arm():
    return compile_arm(default_spec())


def _full_inertia(model: mujoco.MjModel, body_id: int) -> np.ndarray:
    """Body-frame inertia about the COM from MuJoCo's principal inertia and its frame."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[body_id])
    rot = rot.reshape(3, 3)
    return rot @ np.diag(model.body_inertia[body_id]) @ rot.T


def test_bodies_match_osim(arm) -> None:
    m = arm.model
    for name in ("r_humerus", "r_ulna_radius_hand"):
        src = OSIM.bodies[name]
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        # MuJoCo stores float64 copies of the XML numbers: equal to round-off only.
        assert m.body_mass[bid] == pytest.approx(src.mass, rel=1e-12)
        np.testing.assert_allclose(m.body_ipos[bid], src.mass_center, atol=1e-12)
        ixx, iyy, izz, ixy, ixz, iyz = src.inertia
        expected = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        # The eigen-decomposition MuJoCo does at compile time costs ~1e-16 relative.
        np.testing.assert_allclose(_full_inertia(m, bid), expected, atol=1e-12)


def test_gravity_frames_and_axes_match_osim(arm) -> None:
    m = arm.model
    np.testing.assert_array_equal(m.opt.gravity, OSIM.gravity)
    np.testing.assert_array_equal(m.opt.gravity, [0.0, -9.8066, 0.0])
    for joint in OSIM.joints[1:]:  # the shoulder and the elbow (the first is the ground weld)
        coord = joint.coordinates[0].name
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, coord)
        bid = m.jnt_bodyid[jid]
        assert m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        axis = next(a for a, c in joint.rotation_axes if c == coord)
        np.testing.assert_allclose(m.jnt_axis[jid], axis / np.linalg.norm(axis), atol=1e-12)
        np.testing.assert_allclose(m.body_pos[bid], joint.parent_translation, atol=1e-12)
        np.testing.assert_allclose(m.body_quat[bid], [1, 0, 0, 0], atol=1e-12)
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.body_parentid[bid]) == joint.parent_body
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")
    np.testing.assert_allclose(m.body_pos[base], [0.0, 0.8, 0.0], atol=1e-12)


def test_world_positions_follow_opensim_kinematics(arm) -> None:
    """Marker-free check of the chain: the radius styloid path in ground at a posture."""
    m = arm.model
    d = mujoco.MjData(m)
    q = np.array([0.7, 1.1])
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    shoulder, elbow = OSIM.joints[1], OSIM.joints[2]
    ax_s = shoulder.rotation_axes[0][0]
    ax_e = elbow.rotation_axes[0][0]
    p_base = np.array([0.0, 0.8, 0.0])
    r_hum = rotation_axis_angle(ax_s, q[0])
    r_fore = r_hum @ rotation_axis_angle(ax_e, q[1])
    site = "BRA-P2"
    local = OSIM.muscle("BRA").path[1].location
    expected = p_base + shoulder.parent_translation + r_hum @ elbow.parent_translation + r_fore @ local
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
    np.testing.assert_allclose(d.site_xpos[sid], expected, atol=1e-12)


def test_no_limits_damping_or_contacts(arm) -> None:
    m = arm.model
    assert not np.any(m.jnt_limited)
    assert not np.any(m.dof_damping)
    assert not np.any(m.dof_armature)
    assert not np.any(m.geom_contype) and not np.any(m.geom_conaffinity)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def test_sites_at_opensim_path_points(arm) -> None:
    m = arm.model
    for name in ARM26_MUSCLES:
        for point in OSIM.muscle(name).path:
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, point.name)
            assert sid >= 0, point.name
            assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.site_bodyid[sid]) == point.body
            np.testing.assert_array_equal(m.site_pos[sid], point.location)


def test_tendon_and_actuator_layout(arm) -> None:
    m = arm.model
    assert arm.muscle_names == ARM26_MUSCLES
    assert arm.joint_names == ARM26_JOINTS
    assert arm.free_joints == ARM26_JOINTS
    assert dict(arm.qpos_index) == {"r_shoulder_elev": 0, "r_elbow_flex": 1}
    for i, name in enumerate(ARM26_MUSCLES):
        tid, aid = arm.tendon_ids[i], arm.actuator_ids[i]
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TENDON, tid) == name
        assert m.actuator_trntype[aid] == mujoco.mjtTrn.mjTRN_TENDON
        assert m.actuator_trnid[aid, 0] == tid
        assert m.actuator_gear[aid, 0] == 1.0
        assert m.actuator_dyntype[aid] == mujoco.mjtDyn.mjDYN_NONE
        assert m.actuator_gainprm[aid, 0] == 1.0 and not np.any(m.actuator_biasprm[aid])
        assert not m.actuator_ctrllimited[aid] and not m.actuator_forcelimited[aid]
    assert dict(arm.motor_ids) == {}
    assert m.nu == len(ARM26_MUSCLES)


def test_tendon_force_is_minus_ctrl(arm) -> None:
    """A tension T applied as ctrl = -T pulls: the elbow flexor BRA gives a flexing torque."""
    m = arm.model
    d = mujoco.MjData(m)
    d.qpos[:] = [0.0, 1.0]
    tension = 100.0
    d.ctrl[arm.actuator_ids[ARM26_MUSCLES.index("BRA")]] = -tension
    mujoco.mj_forward(m, d)
    _, moments = MomentArms(arm).at(d.qpos)
    r_elbow = moments[ARM26_MUSCLES.index("BRA"), 1]
    assert r_elbow > 0.0
    # qfrc_actuator = J^T ctrl exactly (gear 1), so the torque is tension * moment arm.
    assert d.qfrc_actuator[1] == pytest.approx(tension * r_elbow, rel=1e-12)


def test_torque_actuation_adds_motors() -> None:
    arm = compile_arm(default_spec().with_overrides(actuation="torque"))
    assert set(arm.motor_ids) == set(ARM26_JOINTS)
    for joint, aid in arm.motor_ids.items():
        assert arm.model.actuator_trntype[aid] == mujoco.mjtTrn.mjTRN_JOINT
        assert mujoco.mj_id2name(arm.model, mujoco.mjtObj.mjOBJ_JOINT, arm.model.actuator_trnid[aid, 0]) == joint
    np.testing.assert_array_equal(arm.actuator_ids, np.arange(len(ARM26_MUSCLES)))


def test_timestep_option() -> None:
    assert compile_arm(default_spec(), timestep=0.0005).model.opt.timestep == 0.0005
    with pytest.raises(ValueError, match="timestep"):
        compile_arm(default_spec(), timestep=0.0)


def test_visual_bones_in_their_own_group(arm) -> None:
    m = arm.model
    bones = [i for i in range(m.ngeom) if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    wraps = [i for i in range(m.ngeom) if m.geom_type[i] != mujoco.mjtGeom.mjGEOM_CAPSULE]
    assert len(bones) == 2 and wraps
    assert {int(m.geom_group[i]) for i in bones} == {1}
    assert 1 not in {int(m.geom_group[i]) for i in wraps}


# --- overrides ---------------------------------------------------------------------------------


def test_default_spec_numbers_are_the_osim_numbers() -> None:
    spec = default_spec()
    assert set(spec.bodies) == {"r_humerus", "r_ulna_radius_hand"}
    for name, body in spec.bodies.items():
        assert body.mass == OSIM.bodies[name].mass
        np.testing.assert_array_equal(body.inertia, OSIM.bodies[name].inertia)
    for name in ARM26_MUSCLES:
        assert dict(spec.muscle_properties[name]) == OSIM.muscle(name).properties
    assert dict(spec.locked_joints) == {}
    assert spec.actuation == "muscles"


def test_body_overrides_change_the_compiled_model() -> None:
    base = default_spec()
    spec = base.with_overrides(
        bodies={"r_ulna_radius_hand": {"mass": 2.0, "inertia_scale": 1.5, "mass_center": [0.0, -0.2, 0.01]}}
    )
    assert base.bodies["r_ulna_radius_hand"].mass == OSIM.bodies["r_ulna_radius_hand"].mass  # unchanged
    m = compile_arm(spec).model
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "r_ulna_radius_hand")
    assert m.body_mass[bid] == 2.0
    np.testing.assert_allclose(m.body_ipos[bid], [0.0, -0.2, 0.01], atol=1e-15)
    np.testing.assert_allclose(
        np.sort(m.body_inertia[bid]), np.sort(1.5 * OSIM.bodies["r_ulna_radius_hand"].inertia[:3]), rtol=1e-12
    )
    full = [0.01, 0.002, 0.011, 0.0001, 0.0, 0.0]
    m2 = compile_arm(base.with_overrides(bodies={"r_humerus": {"inertia": full}})).model
    hid = mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_BODY, "r_humerus")
    expected = np.array([[0.01, 0.0001, 0.0], [0.0001, 0.002, 0.0], [0.0, 0.0, 0.011]])
    np.testing.assert_allclose(_full_inertia(m2, hid), expected, atol=1e-15)


def test_muscle_overrides() -> None:
    spec = default_spec().with_overrides(muscles={"BRA": {"max_isometric_force": 500.0}})
    assert spec.muscle_properties["BRA"]["max_isometric_force"] == 500.0
    assert spec.muscle_properties["TRIlat"]["max_isometric_force"] == OSIM.muscle("TRIlat").properties["max_isometric_force"]


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"muscles": {"BRAX": {"max_isometric_force": 1.0}}}, "'BRAX'"),
        ({"muscles": {"BRA": {"max_force": 1.0}}}, "'max_force'"),
        ({"muscles": {"BRA": {"max_isometric_force": float("nan")}}}, "'max_isometric_force'"),
        ({"bodies": {"forearm": {"mass": 1.0}}}, "'forearm'"),
        ({"bodies": {"r_humerus": {"weight": 1.0}}}, "'weight'"),
        ({"bodies": {"r_humerus": {"mass": -1.0}}}, "mass"),
        ({"bodies": {"r_humerus": {"inertia": [1.0, 2.0]}}}, "inertia"),
        ({"locked_joints": {"r_wrist": 0.0}}, "'r_wrist'"),
        ({"actuation": "springs"}, "'springs'"),
    ],
)
def test_bad_overrides_name_the_key(kwargs, named) -> None:
    with pytest.raises(ValueError, match=named) as err:
        default_spec().with_overrides(**kwargs)
    if "unknown" in str(err.value):
        assert "allowed" in str(err.value)


def test_spec_is_frozen() -> None:
    spec = default_spec()
    with pytest.raises(TypeError):
        spec.muscle_properties["BRA"]["max_isometric_force"] = 1.0  # type: ignore[index]
    with pytest.raises(ValueError):
        spec.bodies["r_humerus"].inertia[0] = 1.0


# --- locked joints -----------------------------------------------------------------------------


def test_locked_joint_removes_the_dof_and_holds_the_angle() -> None:
    angle = 0.4
    locked = compile_arm(default_spec().with_overrides(locked_joints={"r_shoulder_elev": angle}))
    free = compile_arm(default_spec())
    assert locked.model.nq == 1 and locked.model.nv == 1
    assert locked.free_joints == ("r_elbow_flex",)
    assert dict(locked.qpos_index) == {"r_elbow_flex": 0}
    assert mujoco.mj_name2id(locked.model, mujoco.mjtObj.mjOBJ_JOINT, "r_shoulder_elev") == -1
    dl, df = mujoco.MjData(locked.model), mujoco.MjData(free.model)
    dl.qpos[:] = [0.9]
    df.qpos[:] = [angle, 0.9]
    mujoco.mj_forward(locked.model, dl)
    mujoco.mj_forward(free.model, df)
    # Same kinematics and tendon lengths as the free model held at the locked angle.
    np.testing.assert_allclose(dl.site_xpos, df.site_xpos, atol=1e-12)
    np.testing.assert_allclose(dl.ten_length, df.ten_length, atol=1e-12)
    torque = compile_arm(locked.spec.with_overrides(actuation="torque"))
    assert set(torque.motor_ids) == {"r_elbow_flex"}


def test_geometry_unlocks_a_locked_spec() -> None:
    spec = default_spec().with_overrides(locked_joints={"r_shoulder_elev": 0.0, "r_elbow_flex": 1.0})
    q = np.array([[0.3, 0.5], [1.0, 2.0]])
    lengths, moments = mtu_geometry(spec, q)
    ref_l, ref_m = mtu_geometry(default_spec(), q)
    np.testing.assert_array_equal(lengths, ref_l)
    np.testing.assert_array_equal(moments, ref_m)
    assert lengths.shape == (2, 6) and moments.shape == (2, 6, 2)


def test_moment_arms_class_matches_mtu_geometry(arm) -> None:
    ma = MomentArms(arm)
    q = np.array([[0.1, 0.2], [1.5, 0.3], [-0.5, 2.0]])
    lengths, moments = mtu_geometry(arm, q)
    for i, qi in enumerate(q):
        li, ri = ma.at(qi)
        np.testing.assert_array_equal(li, lengths[i])
        np.testing.assert_array_equal(ri, moments[i])


def test_mtu_geometry_rejects_bad_postures(arm) -> None:
    with pytest.raises(ValueError, match="postures"):
        mtu_geometry(arm, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        mtu_geometry(arm, np.array([[0.0, np.nan]]))


def test_build_mjcf_names() -> None:
    root = build_mjcf(default_spec())
    assert [t.name for t in root.find_all("tendon")] == list(ARM26_MUSCLES)
    assert rotation_xyz((0.0, 0.0, 0.0)).tolist() == np.eye(3).tolist()


def test_geometry_uses_the_arms_own_wraps() -> None:
    """An arm compiled with other wraps keeps them in mtu_geometry and MomentArms."""
    shipped = load_wraps()
    no_biclong = WrapSet(shipped.surfaces, shipped.side_sites, {k: v for k, v in shipped.muscle_wraps.items() if k != "BIClong"})
    arm = compile_arm(default_spec(), wraps=no_biclong)
    q = np.array([[0.0, 0.0]])
    lengths, _ = mtu_geometry(arm, q)
    path = OSIM.muscle("BIClong").path
    d = mujoco.MjData(arm.model)
    mujoco.mj_kinematics(arm.model, d)
    pts = [d.site_xpos[mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_SITE, p.name)] for p in path]
    straight = sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:]))
    assert lengths[0, ARM26_MUSCLES.index("BIClong")] == pytest.approx(straight, abs=1e-12)
    # ... while the shipped wraps bend BIClong over the humeral head at shoulder 0 (longer path).
    assert mtu_geometry(default_spec(), q)[0][0, ARM26_MUSCLES.index("BIClong")] > straight + 1e-3
