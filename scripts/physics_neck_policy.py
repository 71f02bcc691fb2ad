"""The neck policies in MuJoCo physics: one reach per held-out hand goal, policy vs baselines.

    MUJOCO_GL=egl .venv/bin/python scripts/physics_neck_policy.py --goals 100

For each side, the first ``--goals`` held-out goals of scripts/eval_neck_policy.py (same
seed) become one-move routes: a start hold at the pivot (0, 0) held by the holding hand and
a goal hold. Each is climbed by :func:`stick_mj.climb.climb` on the physics backend (mink
local phase, position actuators, weld grips) with the nprs-gd controller, the neck goal
coming from the trained network, from the planner's heuristic (the follower's default) or
from a fixed offset. Goals across the pivot (``side * x < slack``) would make the follower
match hands first, which tests matching rather than the neck goal: they are skipped and
counted. Success is the hand grabbing the goal hold within ``--budget`` ticks.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from stick_mj.agents import load_agent
from stick_mj.climb import climb
from stick_mj.neck_episodes import NeckEvaluator
from stick_mj.planner import FollowOptions, default_neck_goal
from stick_mj.policy import default_policy, fixed_offset_source, neck_goal_source
from stick_mj.routes import Route


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--goals", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--budget", type=int, default=200, help="ticks the move may take")
    parser.add_argument("--offset", type=float, nargs=2, default=(0.3, -0.1), help="fixed-offset baseline (left), m")
    opts = parser.parse_args()
    agent = load_agent("two_arm")
    sources = {"trained policy": neck_goal_source(agent=agent), "planner heuristic": default_neck_goal(agent),
               f"fixed offset {tuple(opts.offset)}": fixed_offset_source(tuple(opts.offset))}
    for side in ("left", "right"):
        policy = default_policy(side)
        ev = NeckEvaluator(agent, side, policy.activation)
        goals, _ = ev.sample(opts.goals, np.random.default_rng(opts.seed))
        sign = 1 if side == "left" else -1
        keep = sign * goals[:, 0] >= ev.config.slack
        print(f"{side}-holding: {keep.sum()} of {opts.goals} held-out goals ({(~keep).sum()} across the pivot skipped)")
        for name, source in sources.items():
            start = time.perf_counter()
            reached, ticks = [], []
            for i, g in enumerate(goals[keep]):
                route = Route("probe", {"start": (0.0, 0.0), "goal": (float(g[0]), float(g[1]))},
                              {f"{side}_hand": "start"}, ("goal",))
                s = climb(agent, route, backend="physics", seed=i,
                          follow_options=FollowOptions(move_budget=opts.budget, neck_goal=source))
                reached.append(bool(s["reached_finish"]))
                if s["reached_finish"]:
                    ticks.append(s["ticks"])
            print(f"  {name:<26} reached {100 * np.mean(reached):5.1f}%  median ticks "
                  f"{np.median(ticks) if ticks else float('nan'):.0f}  ({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
