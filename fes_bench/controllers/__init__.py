"""Controllers: the registry and the built-in ones (importing this registers them)."""

from fes_bench.controllers.base import (
    CONTROLLERS,
    Controller,
    ControllerContext,
    Observation,
    ReferenceSample,
    register_controller,
)
from fes_bench.controllers import asmc, cmc, none, open_loop, pid, predictor  # noqa: F401  (registration)

__all__ = ["CONTROLLERS", "Controller", "ControllerContext", "Observation", "ReferenceSample", "register_controller"]
