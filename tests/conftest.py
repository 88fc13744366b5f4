"""Test-wide settings: no display is needed (dm_control's glfw import must not warn)."""

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")
warnings.filterwarnings("ignore", message=".*DISPLAY environment variable.*")
