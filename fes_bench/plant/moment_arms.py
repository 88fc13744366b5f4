"""A nominal model's MTU lengths and moment arms from compiled code.

``moment_arms_kernel`` is ``arm_models.arm26.MomentArms.at`` through MuJoCo's C functions
(``fes_bench.plant.mujoco_ffi``): the same ``mj_kinematics``, ``mj_comPos`` and ``mj_tendon`` on
the same ``MjData``, then the sparse tendon Jacobian expanded and negated as
``mju_sparse2dense`` and ``np.negative`` do, so the two give identical values bit for bit. A
controller's compiled period calls it at its own posture (the ASMC chain's nominal geometry).
"""

from __future__ import annotations

import numba
import numpy as np

from arm_models.arm26 import MomentArms
from muscles.jit import kernel

from fes_bench.plant.mujoco_ffi import as_float_pointer, mj_comPos, mj_kinematics, mj_tendon

# Layout of ``moment_arm_arguments``: addresses, sizes, then the Jacobian's sparsity structure.
_G_MODEL, _G_DATA, _G_QPOS, _G_TEN_LENGTH, _G_TEN_J, _G_NQ, _G_NTENDON, _G_NV, _G_NJ = range(9)
_G_SIZE = 9


def moment_arm_arguments(geometry: MomentArms) -> np.ndarray:
    """``moment_arms_kernel``'s int64 vector for ``geometry``: the addresses of its ``MjModel``,
    ``MjData`` and their arrays, the sizes (nq, ntendon, nv, nJten) and ``ten_J``'s compressed-row
    structure (``ten_J_rownnz``, ``ten_J_rowadr``, ``ten_J_colind``). Valid while ``geometry`` lives."""
    m, d = geometry.model, geometry.data
    header = [m._address, d._address] + [a.__array_interface__["data"][0] for a in (d.qpos, d.ten_length, d.ten_J)]
    header += [m.nq, m.ntendon, m.nv, m.nJten]
    return np.concatenate([np.array(header, dtype=np.int64),
                           *(np.asarray(a, dtype=np.int64) for a in (m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind))])


@kernel
def moment_arms_kernel(geometry: np.ndarray, q: np.ndarray, lengths: np.ndarray, arms: np.ndarray) -> None:
    """``MomentArms.at(q)`` into ``lengths`` (ntendon,) m and ``arms`` (ntendon, nv) m (OpenSim's sign,
    r = -dL/dq) at the posture ``q`` (nq,) rad; ``geometry`` is ``moment_arm_arguments``."""
    m_ptr, d_ptr = geometry[_G_MODEL], geometry[_G_DATA]
    nq, nt, nv, nj = geometry[_G_NQ], geometry[_G_NTENDON], geometry[_G_NV], geometry[_G_NJ]
    qpos = numba.carray(as_float_pointer(geometry[_G_QPOS]), nq)
    ten_length = numba.carray(as_float_pointer(geometry[_G_TEN_LENGTH]), nt)
    ten_j = numba.carray(as_float_pointer(geometry[_G_TEN_J]), nj)
    for i in range(nq):
        qpos[i] = q[i]
    mj_kinematics(m_ptr, d_ptr)
    mj_comPos(m_ptr, d_ptr)
    mj_tendon(m_ptr, d_ptr)
    rownnz = geometry[_G_SIZE:_G_SIZE + nt]
    rowadr = geometry[_G_SIZE + nt:_G_SIZE + 2 * nt]
    colind = geometry[_G_SIZE + 2 * nt:_G_SIZE + 2 * nt + nj]
    for i in range(nt):
        lengths[i] = ten_length[i]
        for j in range(nv):
            arms[i, j] = -0.0  # np.negative of mju_sparse2dense's structural zero
        for k in range(rowadr[i], rowadr[i] + rownnz[i]):
            arms[i, colind[k]] = -ten_j[k]
