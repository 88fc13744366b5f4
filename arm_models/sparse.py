"""MuJoCo's sparse arrays read through their documented structure.

Since MuJoCo 3.6 the tendon Jacobian ``mjData.ten_J`` is always stored sparse (compressed
rows): the structure ``ten_J_rownnz``, ``ten_J_rowadr``, ``ten_J_colind`` lives on ``mjModel``
and is fixed at compile time, and ``ten_J`` holds only the structurally non-zero entries
(``mjModel.nJten`` of them). How many entries a row keeps is the compiler's choice and changes
between versions: MuJoCo 4.0.1 kept every DOF of a tendon's kinematic chain (12 entries for
Arm26), 4.2.0 keeps only the DOFs the tendon actually spans (9). Reading ``ten_J`` as a dense
``(ntendon, nv)`` block is therefore wrong; these helpers expand it with ``mju_sparse2dense``
so callers see the same dense matrix whatever the layout.
"""

from __future__ import annotations

import mujoco
import numpy as np


def tendon_jacobian(model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
    """Dense tendon Jacobian ``dL/dq`` (ntendon, nv), m/rad for hinges, after ``mj_tendon``.

    Args:
        model: the compiled model (owns the sparsity structure).
        data: its data, with ``mj_tendon`` (or a full forward pass) already run.
        out: optional C-contiguous float64 (ntendon, nv) array to fill; allocated if omitted.

    Returns:
        ``out``, every entry written (structural zeros included).
    """
    shape = (model.ntendon, model.nv)
    if out is None:
        out = np.empty(shape)
    elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out: expected a C-contiguous float64 array of shape {shape}, got {out.dtype} {out.shape}")
    if model.ntendon == 0 or model.nv == 0:
        out[...] = 0.0
        return out
    mujoco.mju_sparse2dense(out, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
    return out
