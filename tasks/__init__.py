"""The climbing task suite in the style of dm_control.suite: ``from tasks import suite``.

"report 3.8" and the like cite the report of :mod:`stick_mj` (Patkuri, *Stick Solo*, 2022).

On Linux with no display (neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``) ``MUJOCO_GL`` defaults
to ``egl`` here, before dm_control loads MuJoCo's GL backend, so ``physics.render`` works in a
headless shell as it does under ``./run``; a value already set is kept (MuJoCo reads it once,
when it is first imported: set it before importing ``mujoco`` yourself).
"""

import os as _os
import sys as _sys

if _sys.platform.startswith("linux") and not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")
