"""The study workers' set-up: preloaded by the pool's fork server (``multiprocessing``
``forkserver``), imported by a spawned worker itself.

The fork server imports the simulation stack and loads its compiled kernels once; every study
worker forked from it starts with both, instead of each spawned worker importing them again
(about 2 s of imports and 0.5 s of kernel loading per worker, measured). The fork server is a
fresh single-threaded process (numba's thread pool never starts there), so forking it is safe.
"""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")
warnings.filterwarnings("ignore", message=".*DISPLAY environment variable.*")
warnings.filterwarnings("ignore", category=UserWarning, module="glfw")

import fes_bench.run.runner  # noqa: E402  (after the environment above)

fes_bench.run.runner.warm_up()
