"""Controllers: the registry and the built-in ones (importing this registers them)."""

from fes_bench.controllers.base import (
    CONTROLLERS,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    register_controller,
)
import os as _os

import muscles as _muscles
from muscles.jit import invalidate_stale_caches as _invalidate

# The controllers' compiled kernels (ASMC chain, backstepping, GRG, predictor) inline the muscle
# kernels and each other; numba re-validates a cache against its own file only.
_HERE = _os.path.dirname(_os.path.abspath(__file__))
_invalidate([_HERE], [_os.path.dirname(_os.path.abspath(_muscles.__file__)), _HERE],
            stamp_name="controllers-numba-sources.sha256")

from fes_bench.controllers import arm_canceller, asmc, cmc, none, open_loop, pid, predictor, tremor_canceller  # noqa: E402,F401  (registration)

__all__ = ["CONTROLLERS", "Controller", "ControllerContext", "Observation", "ReferenceSample", "register_controller"]
