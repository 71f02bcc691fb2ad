"""The neck policies in MuJoCo physics: one reach per held-out hand goal, policy vs baselines.

    MUJOCO_GL=egl .venv/bin/python scripts/physics_neck_policy.py --goals 100

For each side, the first ``--goals`` held-out goals of scripts/eval_neck_policy.py (same
seed) become routes ending at a goal hold reached from a pivot hold at (0, 0). Left-holding:
the left hand starts on the pivot hold and the right hand reaches the goal. Right-holding:
the physics backend starts every climb holding with the left hand, so the left hand starts
on a hold at (-0.3, 0), the right hand first grabs the pivot hold (a left-holding move) and
then the left hand reaches the goal with the right hand holding; only that second move is
scored. Each is climbed by :func:`stick_mj.climb.climb` on the physics backend (mink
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
from stick_mj.follower import FollowOptions
from stick_mj.neck_episodes import NeckEvaluator
from stick_mj.neck_goals import default_neck_goal
from stick_mj.policy import default_policy, fixed_offset_source, neck_goal_source
from stick_mj.routes import Route


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--goals", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--budget", type=int, default=200, help="ticks the move may take")
    parser.add_argument("--offset", type=float, nargs=2, default=(0.3, -0.1), help="fixed-offset baseline (left), m")
    parser.add_argument("--sources", nargs="+", default=["policy", "heuristic", "offset"],
                        choices=["policy", "heuristic", "offset"], help="neck-goal sources to run")
    opts = parser.parse_args()
    agent = load_agent("two_arm")
    every = {"policy": ("trained policy", neck_goal_source(agent=agent)),
             "heuristic": ("planner heuristic", default_neck_goal(agent)),
             "offset": (f"fixed offset {tuple(opts.offset)}", fixed_offset_source(tuple(opts.offset)))}
    sources = dict(every[k] for k in opts.sources)
    for side in ("left", "right"):
        policy = default_policy(side)
        ev = NeckEvaluator(agent, side, policy.activation)
        goals, _ = ev.sample(opts.goals, np.random.default_rng(opts.seed))
        sign = 1 if side == "left" else -1
        keep = sign * goals[:, 0] >= ev.config.slack
        print(f"{side}-holding: {keep.sum()} of {opts.goals} held-out goals ({(~keep).sum()} across the pivot skipped)")
        for name, source in sources.items():
            start = time.perf_counter()
            reached, ticks, skipped = [], [], 0
            for i, g in enumerate(goals[keep]):
                goal = (float(g[0]), float(g[1]))
                if side == "left":
                    route = Route("probe", {"pivot": (0.0, 0.0), "goal": goal}, {"left_hand": "pivot"}, ("goal",))
                else:
                    route = Route("probe", {"first": (-0.3, 0.0), "pivot": (0.0, 0.0), "goal": goal},
                                  {"left_hand": "first"}, ("pivot", "goal"))
                record = []
                climb(agent, route, backend="physics", seed=i, observer=lambda f, r=record: r.append(f.record),
                      follow_options=FollowOptions(move_budget=opts.budget, neck_goal=source))
                last = record[-1].moves[-1]
                if len(record[-1].moves) < len(route.sequence):
                    skipped += 1  # the preparatory move failed: the goal move never started
                    continue
                reached.append(bool(last.reached))
                if last.reached:
                    ticks.append(last.ticks)
            print(f"  {name:<26} reached {100 * np.mean(reached):5.1f}%  median ticks "
                  f"{np.median(ticks) if ticks else float('nan'):.0f}  of {len(reached)} moves"
                  f"{f' ({skipped} failed to reach the pivot hold first)' if skipped else ''}"
                  f"  ({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
