"""``arm_models.sparse``: MuJoCo's sparse tendon Jacobian read through its structure.

Reference: central finite differences of ``mjData.ten_length`` (MuJoCo's own tendon lengths),
which do not depend on how ``ten_J`` is stored. MuJoCo >= 4.2 prunes the structural zeros of a
tendon that spans fewer joints than its kinematic chain holds (issue 13: ``reshape(ntendon, nv)``
broke on it), so the models below are built to have such rows.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from arm_models.arm26 import MomentArms, default_spec, mtu_geometry
from arm_models.sparse import tendon_jacobian

# Two hinges in a chain. "both" runs from the base to the second link (spans both joints);
# "distal" runs from the first link to the second (spans the second joint only: its row has a
# structural zero in the first column); "proximal" from the base to the first link.
TWO_LINK = """
<mujoco>
  <worldbody>
    <site name="base" pos="0.05 0 0"/>
    <body name="upper">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
      <site name="upper_a" pos="0.1 0.03 0"/>
      <site name="upper_b" pos="0.25 0.03 0"/>
      <body name="lower" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02"/>
        <site name="lower_a" pos="0.08 0.02 0"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="both"><site site="base"/><site site="upper_a"/><site site="lower_a"/></spatial>
    <spatial name="distal"><site site="upper_b"/><site site="lower_a"/></spatial>
    <spatial name="proximal"><site site="base"/><site site="upper_a"/></spatial>
  </tendon>
</mujoco>
"""

MUJOCO_PRUNES = tuple(int(x) for x in mujoco.__version__.split(".")[:2]) >= (4, 2)


def _lengths(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_tendon(model, data)
    return data.ten_length.copy()


def _finite_difference_jacobian(model: mujoco.MjModel, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the tendon lengths, (ntendon, nv); truncation error O(h^2 L''')."""
    data = mujoco.MjData(model)
    jac = np.empty((model.ntendon, model.nv))
    for j in range(model.nv):
        dq = np.zeros(model.nv)
        dq[j] = h
        jac[:, j] = (_lengths(model, data, q + dq) - _lengths(model, data, q - dq)) / (2 * h)
    return jac


@pytest.fixture(scope="module")
def two_link() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(TWO_LINK)


def test_two_link_layout_is_sparse(two_link: mujoco.MjModel) -> None:
    """The structure is on the model; a pruned row keeps fewer entries than nv."""
    m = two_link
    assert m.ten_J_rownnz.shape == (m.ntendon,) and m.ten_J_rowadr.shape == (m.ntendon,)
    assert int(m.ten_J_rownnz.sum()) == m.nJten
    if MUJOCO_PRUNES:  # 4.2 keeps only spanned DOFs: "distal" and "proximal" have one each
        assert m.nJten < m.ntendon * m.nv
        assert list(m.ten_J_rownnz) == [2, 1, 1]


@pytest.mark.parametrize("q", [(0.0, 0.0), (0.4, -0.9), (-1.2, 1.7)])
def test_two_link_jacobian_matches_finite_differences(two_link: mujoco.MjModel, q: tuple[float, float]) -> None:
    m = two_link
    d = mujoco.MjData(m)
    qv = np.array(q)
    _lengths(m, d, qv)
    jac = tendon_jacobian(m, d, out=np.full((m.ntendon, m.nv), np.nan))  # every entry written
    # Tolerance: the difference's truncation error, h^2 / 6 * L''' with L''' ~ 0.3 m, h = 1e-6,
    # is ~1e-13 m; round-off of lengths ~0.3 m over 2h is ~1e-10 m. 1e-8 m leaves margin.
    np.testing.assert_allclose(jac, _finite_difference_jacobian(m, qv), rtol=0, atol=1e-8)
    # The distal tendon does not move with the first joint; the proximal one not with the second:
    # a pruned entry (MuJoCo >= 4.2) is exactly 0, a dense layout's computed one is round-off.
    assert abs(jac[1, 0]) <= 1e-15 and abs(jac[2, 1]) <= 1e-15
    if MUJOCO_PRUNES:
        assert jac[1, 0] == 0.0 and jac[2, 1] == 0.0
    assert abs(jac[0, 0]) > 1e-3 and abs(jac[0, 1]) > 1e-3 and abs(jac[1, 1]) > 1e-3


def test_tendon_jacobian_allocates_and_checks_out(two_link: mujoco.MjModel) -> None:
    d = mujoco.MjData(two_link)
    mujoco.mj_forward(two_link, d)
    assert tendon_jacobian(two_link, d).shape == (3, 2)
    with pytest.raises(ValueError, match="shape"):
        tendon_jacobian(two_link, d, out=np.empty((2, 3)))
    with pytest.raises(ValueError, match="float64"):
        tendon_jacobian(two_link, d, out=np.empty((3, 2), dtype=np.float32))


@pytest.mark.parametrize("q", [(0.0, 0.0), (0.5, 1.2), (1.4, 0.2), (-0.4, 2.2)])
def test_arm26_moment_arms_match_finite_differences(q: tuple[float, float]) -> None:
    """Arm26's moment arms (r = -dL/dq) against differences of its MTU lengths.

    TRIlat, TRImed and BRA span the elbow only: their shoulder column is a pruned structural
    zero on MuJoCo >= 4.2. Tolerance 1e-7 m (1e-4 mm): the wrap paths are smooth here (no
    wrap transition within h = 1e-6 rad of these postures), so the difference is exact to
    round-off of ~1e-10 m.
    """
    h = 1e-6
    qv = np.array(q)
    grid = np.array([qv, qv + (h, 0), qv - (h, 0), qv + (0, h), qv - (0, h)])
    lengths, moments = mtu_geometry(default_spec(), grid)
    fd = -np.stack([(lengths[1] - lengths[2]) / (2 * h), (lengths[3] - lengths[4]) / (2 * h)], axis=1)
    np.testing.assert_allclose(moments[0], fd, rtol=0, atol=1e-7)
    shoulder_of_elbow_muscles = moments[0][[1, 2, 5], 0]  # TRIlat, TRImed, BRA span the elbow only
    assert np.all(np.abs(shoulder_of_elbow_muscles) <= 1e-15)  # dense layouts: round-off
    if MUJOCO_PRUNES:
        assert np.all(shoulder_of_elbow_muscles == 0.0)
    assert np.all(np.abs(moments[0][:, 1]) > 1e-3)  # every muscle crosses the elbow
    ma = MomentArms(default_spec())
    np.testing.assert_array_equal(ma.at(qv)[1], moments[0])
