"""A frame strip of the humanoid climbing a random 3 m wall (docs/img/humanoid_strip.png).

    MUJOCO_GL=egl nice -n 10 .venv/bin/python scripts/humanoid_strip.py --wall 1000 --seed 0 \
        --out docs/img/humanoid_strip.png

The wall of ``stick-mj random-wall --seed WALL`` and the route plan-route finds on it, climbed
in physics under the ``hand`` grip; ``--frames`` frames evenly spaced over the climb, taken by
the video's ``track`` view (stick_mj.visual.video.Framing: the body filling the frame, the route
faded), side by side, each captioned with its time and moves done. Prints the climb's outcome.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from stick_mj.climbers.loop import Observer, run_climb  # noqa: E402
from stick_mj.climbers.stance import make_stance_climber  # noqa: E402
from stick_mj.planning.walls import random_wall_plan  # noqa: E402
from stick_mj.simulation.scene import AGENT_Y, SceneOptions  # noqa: E402
from stick_mj.visual.video import Overlay, VideoOptions, VideoRecorder, save_png  # noqa: E402
from stick_mj.world.agents import humanoid  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--wall", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--every", type=int, default=100, help="ticks between the frames kept to choose from")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    agent = humanoid()
    wall, plan = random_wall_plan(agent, args.wall)
    route = plan.route
    options = VideoOptions(width=320, height=400)
    points = np.array([route.holds[h] for h in route.sequence], dtype=float)
    kept: list[tuple[int, np.ndarray]] = []
    state: dict = {}

    class Strip(Observer):
        def started(self, climber) -> None:
            self.ticked(climber)

        def ticked(self, climber) -> None:
            body = climber.body  # (its ticks go on through a fall after the climb)
            if body.ticks % args.every:
                return
            if "recorder" not in state:
                state["recorder"] = VideoRecorder(args.out.with_suffix(".unused.mp4"), body.model, points, options,
                                                  plane_y=AGENT_Y)
            goal = climber.goal()
            done, total = climber.progress()
            text = [f"t {body.data.time:5.1f} s", f"moves {done}/{total}"]
            held = [route.holds[h] for h in {**body.grips(), **body.stands()}.values()]
            kept.append((body.ticks, state["recorder"].frame(body.data, Overlay(
                goal=None if goal is None else tuple(goal), com=tuple(body.com()), reached=held, text=text))))

    climber = make_stance_climber(agent, route, seed=args.seed, scene_options=SceneOptions(grip="hand"))
    summary = run_climb(climber, observers=[Strip()], agent=agent.name, route=route.name, controller="nprs-gd",
                        backend="physics", seed=args.seed)
    if "recorder" in state:
        state["recorder"].close()
    pick = np.linspace(0, len(kept) - 1, min(args.frames, len(kept))).round().astype(int)
    strip = np.concatenate([kept[i][1] for i in pick], axis=1)
    save_png(args.out, strip)
    print(f"wrote {args.out}: wall {args.wall}, climb seed {args.seed}: {summary['holds_reached']}/"
          f"{summary['holds_total']} moves, finished {summary['reached_finish']}, "
          f"peak grip {summary['peak_grip_force']:.1f} N, breaks {summary['grip_breaks']}, "
          f"{summary.get('reason', '')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
