"""docs/img/humanoid_frame.png: the humanoid on the ladder in physics (hand grip, seed 0, tick 560).

    MUJOCO_GL=egl .venv/bin/python scripts/humanoid_frame.py

A free camera 1.9 m from the wall looks at the COM; red: the COM, yellow: the moving limb's
goal, blue dots: the holds held.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from stick_mj.climbers.loop import Observer, run_climb  # noqa: E402
from stick_mj.climbers.stance import make_stance_climber  # noqa: E402
from stick_mj.simulation.scene import AGENT_Y, SceneOptions  # noqa: E402
from stick_mj.visual.video import Overlay, decorate  # noqa: E402
from stick_mj.world.agents import humanoid  # noqa: E402
from stick_mj.world.routes import load_route  # noqa: E402

TICK = 560


def main() -> None:
    route = load_route("ladder")
    image = {}

    class Frame(Observer):
        def ticked(self, climber) -> None:
            if climber.ticks == TICK and not image:
                grab(climber)

    def grab(f) -> None:
        body = f.body
        renderer = mujoco.Renderer(body.model, 480, 640)
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        com = body.com()
        camera.lookat[:] = [com[0], AGENT_Y, com[1] + 0.1]
        camera.distance, camera.azimuth, camera.elevation = 1.9, 90.0, 0.0
        renderer.update_scene(body.data, camera)
        decorate(renderer.scene, np.zeros((1, 2)), Overlay(goal=route.holds[f.current.target], com=tuple(com),
                                                           reached=[route.holds[h] for h in f.stance.values()]),
                 AGENT_Y)
        image["frame"] = renderer.render()

    climber = make_stance_climber(humanoid(), route, seed=0, scene_options=SceneOptions(grip="hand"))
    run_climb(climber, observers=[Frame()], max_ticks=TICK + 1)
    imageio.imwrite("docs/img/humanoid_frame.png", image["frame"])
    print("wrote docs/img/humanoid_frame.png")


if __name__ == "__main__":
    main()
