"""``compile_model`` edits a cached MjSpec template: the result equals compiling the MJCF anew.

Reference: ``build_mjcf`` (dm_control.mjcf) compiled directly with ``MjModel.from_xml_string``.
"""

import mujoco
import numpy as np
import pytest

from arm_models.arm26 import build_mjcf, compile_model, default_spec


@pytest.mark.parametrize("locked", [{}, {"r_shoulder_elev": 0.3}])
def test_template_compile_equals_direct_compile(locked):
    base = default_spec().with_overrides(locked_joints=locked)
    compile_model(base)  # make the template from the unperturbed spec
    spec = base.with_overrides(bodies={"r_ulna_radius_hand": {"mass": 1.9, "inertia_scale": 1.2,
                                                              "mass_center": [0.001, -0.2, 0.002]},
                                       "r_humerus": {"mass": 2.2}})
    fast = compile_model(spec)
    root = build_mjcf(spec)
    root.option.timestep = 0.001
    direct = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    for field in ("body_mass", "body_ipos", "body_inertia", "body_iquat", "body_pos", "body_quat", "jnt_axis",
                  "site_pos", "geom_size", "geom_pos", "tendon_num"):
        np.testing.assert_array_equal(getattr(fast, field), getattr(direct, field), err_msg=field)
    assert fast.body_mass[-1] == 1.9  # the perturbation is really there
    d0, d1 = mujoco.MjData(direct), mujoco.MjData(fast)
    for d, m in ((d0, direct), (d1, fast)):
        d.qpos[:] = 0.7
        mujoco.mj_forward(m, d)
    np.testing.assert_array_equal(d0.ten_length, d1.ten_length)
    np.testing.assert_array_equal(d0.qfrc_bias, d1.qfrc_bias)
