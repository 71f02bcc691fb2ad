"""A stand-in for ``mujoco.viewer.Handle`` (the passive viewer) without a window: what
:class:`stick_mj.commands.viewer.LiveClimb` reads and calls, on MuJoCo's own scene, option,
camera and perturbation structs, closed once ``until()`` says so."""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import mujoco


class FakeViewer:
    """The passive viewer's handle as LiveClimb uses it; ``syncs`` counts the frames it would have drawn."""

    def __init__(self, model: mujoco.MjModel, until: Callable[[], bool], on_sync: Callable[[int], None] | None = None):
        """``on_sync(k)`` is called at the ``k``-th sync (from 1), as the user's hand would act between frames."""
        self.user_scn = mujoco.MjvScene(model, maxgeom=2000)
        self.opt = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.perturb = mujoco.MjvPerturb()
        self.until, self.on_sync = until, on_sync
        self.syncs = 0
        self.texts: list = []
        self.closed = False

    def lock(self):
        return contextlib.nullcontext()

    def is_running(self) -> bool:
        return not self.closed and not self.until()

    def sync(self) -> None:
        self.syncs += 1
        if self.on_sync is not None:
            self.on_sync(self.syncs)

    def set_texts(self, texts: list) -> None:
        self.texts = texts

    def close(self) -> None:
        self.closed = True
