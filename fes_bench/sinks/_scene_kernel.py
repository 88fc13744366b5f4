"""The 3D scene's per-frame MuJoCo evaluations, compiled (the Rerun sink's hot loop).

For each posture: set the joint angles, ``mj_kinematics`` and ``mj_tendon`` (positions only,
no ``mj_comPos``), and copy what the scene draws. The ``MjData`` arrays are passed as the
bindings' NumPy views of its memory, so the C calls and the copies see the same buffers. Called
from Python per frame this costs ~15-25 us of interpreter overhead; here it is the C work alone.
"""

from __future__ import annotations

import numba
import numpy as np

from fes_bench.plant.mujoco_ffi import mj_kinematics, mj_tendon


@numba.njit(cache=True, nogil=True)
def scene_frames(m_ptr: int, d_ptr: int, qpos: np.ndarray, qpos_adr: np.ndarray, q: np.ndarray,
                 xpos: np.ndarray, xquat: np.ndarray, site_xpos: np.ndarray, geom_xpos: np.ndarray,
                 geom_xmat: np.ndarray, wrap_xpos: np.ndarray, wrap_obj: np.ndarray, ten_wrapadr: np.ndarray,
                 ten_wrapnum: np.ndarray, bodies: np.ndarray, geoms: np.ndarray, tendons: bool,
                 pos: np.ndarray, quat: np.ndarray, sites: np.ndarray, gpos: np.ndarray, gmat: np.ndarray,
                 wxpos: np.ndarray, wobj: np.ndarray, wadr: np.ndarray, wnum: np.ndarray) -> None:
    """Fill frame f of the outputs at posture ``q[f]`` (rad, in ``qpos_adr`` order); body poses
    only (``pos``, ``quat`` as MuJoCo's wxyz) unless ``tendons``."""
    for f in range(q.shape[0]):
        for j in range(qpos_adr.shape[0]):
            qpos[qpos_adr[j]] = q[f, j]
        mj_kinematics(m_ptr, d_ptr)
        for b in range(bodies.shape[0]):
            pos[f, b, :] = xpos[bodies[b]]
            quat[f, b, :] = xquat[bodies[b]]
        if not tendons:
            continue
        mj_tendon(m_ptr, d_ptr)
        sites[f] = site_xpos
        for g in range(geoms.shape[0]):
            gpos[f, g, :] = geom_xpos[geoms[g]]
            gmat[f, g, :] = geom_xmat[geoms[g]]
        wxpos[f] = wrap_xpos
        wobj[f] = wrap_obj
        wadr[f] = ten_wrapadr
        wnum[f] = ten_wrapnum
