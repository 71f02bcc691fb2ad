"""Test-wide set-up: offscreen rendering through EGL.

MuJoCo picks its GL backend when it is first imported, so MUJOCO_GL must be set before any
test module imports mujoco (the CLI and ``./run`` set it for themselves).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
