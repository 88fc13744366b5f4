"""MuJoCo's C functions, callable from numba-compiled code.

The engine's inner loop (rigid body + tendons in MuJoCo, muscle states in ``muscles``) runs
compiled, with no Python between physics steps. It calls ``mj_step1``/``mj_step2`` of the
very library the ``mujoco`` package loaded, on the ``MjModel``/``MjData`` addresses the
bindings expose (``_address``); ``as_float_pointer`` reads an ``MjData`` array (mjtNum) by
its address (``numba.carray(as_float_pointer(address), n)``).
"""

from __future__ import annotations

import glob
import os
import sys

import llvmlite.binding as llvm
import mujoco
from numba import types
from numba.extending import intrinsic


def _library_path() -> str:
    here = os.path.dirname(mujoco.__file__)
    patterns = {"win32": ["mujoco*.dll"], "darwin": ["libmujoco*.dylib"]}.get(sys.platform, ["libmujoco.so*"])
    for pattern in patterns:
        found = sorted(glob.glob(os.path.join(here, pattern)))
        if found:
            return found[-1]
    raise RuntimeError(
        f"cannot find the MuJoCo shared library next to the mujoco package in {here}; "
        f"fes-bench needs a mujoco wheel that ships it (mujoco >= 4.0)"
    )


LIBRARY_PATH = _library_path()
# Make MuJoCo's symbols visible to numba's JIT linker, so compiled code can call them by name
# (and be cached on disk: no function addresses are baked into the machine code).
llvm.load_library_permanently(LIBRARY_PATH)

#: mj_step1(const mjModel*, mjData*): position and velocity stages at the current state.
#: Arguments are the ``_address`` integers of ``MjModel``/``MjData`` (pointer-sized ints).
mj_step1 = types.ExternalFunction("mj_step1", types.void(types.intp, types.intp))
#: mj_step2(const mjModel*, mjData*): forces, acceleration and integration to the next state.
mj_step2 = types.ExternalFunction("mj_step2", types.void(types.intp, types.intp))
#: mj_kinematics(const mjModel*, mjData*): body, site and geom poses from qpos.
mj_kinematics = types.ExternalFunction("mj_kinematics", types.void(types.intp, types.intp))
#: mj_comPos(const mjModel*, mjData*): centre-of-mass frames and DOF motion axes (the Jacobians' input).
mj_comPos = types.ExternalFunction("mj_comPos", types.void(types.intp, types.intp))
#: mj_tendon(const mjModel*, mjData*): tendon lengths, paths and wrap points (after kinematics),
#: and the tendon Jacobian ``ten_J`` (after ``mj_comPos``).
mj_tendon = types.ExternalFunction("mj_tendon", types.void(types.intp, types.intp))


@intrinsic
def as_float_pointer(typingctx, address):
    """An int64 address as a ``float64*`` (MjData arrays are mjtNum = double)."""
    sig = types.CPointer(types.float64)(address)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen
