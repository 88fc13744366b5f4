"""The compiled nominal geometry (``moment_arms_kernel``) is ``MomentArms.at`` bit for bit: the same
MuJoCo stages on the same ``MjData``, the sparse tendon Jacobian expanded and negated alike
(structural zeros included, as -0.0), on a spread of postures of both joints."""

from __future__ import annotations

import numpy as np

from arm_models.arm26 import MomentArms, default_spec
from fes_bench.plant.moment_arms import moment_arm_arguments, moment_arms_kernel


def test_compiled_geometry_is_moment_arms_at_bit_for_bit() -> None:
    geometry = MomentArms(default_spec())
    args = moment_arm_arguments(geometry)
    m, nv = geometry.model.ntendon, geometry.model.nv
    # the Jacobian is sparse here: some entries are structural zeros the expansion must write
    assert geometry.model.nJten < m * nv
    rng = np.random.default_rng(0)
    for q in rng.uniform([-1.5, 0.0], [3.0, 2.5], size=(20, 2)):
        lengths, arms = (a.copy() for a in geometry.at(q))
        out_l, out_a = np.full(m, np.nan), np.full((m, nv), np.nan)
        geometry.at(q[::-1])  # another posture in between: the kernel must set its own
        moment_arms_kernel(args, q, out_l, out_a)
        assert np.array_equal(out_l, lengths) and np.array_equal(out_a, arms)
        assert np.array_equal(np.signbit(out_a), np.signbit(arms))  # -0.0 where MomentArms has it
