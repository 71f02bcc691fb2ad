"""docs/img/hanging_staircase.png: the hanging climber on the staircase under the hand grip.

    MUJOCO_GL=egl .venv/bin/python scripts/hanging_frames.py [--agent two_arm]

One physics climb (``--controller hang --grip hand``, seed 0); a frame at the start and after
the grasp of every third hold, side by side, one camera on the whole route. Red: the COM (it
hangs below the holding hand), blue: the holds held. Printed per frame: the time, the holds
reached and the peak grip force and moment so far against the grip's limits.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from stick_mj.agents import load_agent  # noqa: E402
from stick_mj.climb import climb  # noqa: E402
from stick_mj.render import Overlay, decorate  # noqa: E402
from stick_mj.routes import load_route  # noqa: E402
from stick_mj.scene import AGENT_Y, SceneOptions  # noqa: E402

HEIGHT, WIDTH = 330, 440
EVERY = 3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="two_arm")
    parser.add_argument("--out", default="docs/img/hanging_staircase.png")
    args = parser.parse_args()
    route = load_route("staircase")
    frames: list[np.ndarray] = []
    shown: set[int] = set()
    state: dict = {}

    def grab(f) -> None:
        reached = sum(m.reached and not m.matching for m in f.record.moves)
        last = f.record.moves[-1] if f.record.moves else None
        just_grasped = f.move is None and last is not None and last.reached and not last.matching
        if reached in shown or (reached and not just_grasped) or reached % EVERY:
            return
        shown.add(reached)
        be = f.backend
        if "renderer" not in state:
            state["renderer"] = mujoco.Renderer(be.model, HEIGHT, WIDTH)
        renderer = state["renderer"]
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        points = np.array(list(route.holds.values()))
        middle = (points.min(axis=0) + points.max(axis=0)) / 2
        camera.lookat[:] = [middle[0] + 0.1, AGENT_Y, middle[1] - 0.12]
        camera.distance, camera.azimuth, camera.elevation = 1.8, 90.0, 0.0
        com = be.com()
        renderer.update_scene(be.data, camera)
        grips = be.grips()
        limits = be.scene.grip_limits
        decorate(renderer.scene, np.array([route.holds[h] for h in route.sequence]),
                 Overlay(goal=None, com=tuple(com), reached=[route.holds[h] for h in grips.values()]), AGENT_Y)
        image = renderer.render().copy()
        frames.append(image)
        state.setdefault("captions", []).append(
            f"t {be.time:4.1f} s  {reached}/{len(route.sequence)}  "
            f"peak F {be.monitor.peak_force.max():.1f}/{limits.force:.1f} N  "
            f"M {be.monitor.peak_moment.max():.2f}/{limits.torque:.2f} N m")

    summary = climb(load_agent(args.agent), route, "hang", "physics", 0, scene_options=SceneOptions(grip="hand"),
                    observer=grab)
    strip = np.concatenate(frames, axis=1)
    imageio.imwrite(args.out, strip)
    for c in state["captions"]:
        print(c)
    print(f"wrote {args.out}: {len(frames)} frames; {summary['holds_reached']}/{summary['holds_total']} holds, "
          f"{summary['grip_breaks']} breaks, {summary['falls']} falls")


if __name__ == "__main__":
    main()
