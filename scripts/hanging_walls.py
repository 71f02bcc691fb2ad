"""The hanging climber on unseen walls: holds reached on the first random walls, per agent.

    .venv/bin/python scripts/hanging_walls.py --walls 8 --agents two_arm chain4 --grip hand

Each wall is ``walls.random_wall(agent, seed, height)`` (the planned route of a random
wall, as ``stick-mj random-wall`` makes it), climbed once by ``--controller hang`` in physics
under the grip asked; one line per climb, then a table of holds reached per wall and agent.
"""

from __future__ import annotations

import argparse
import time

from stick_mj.commands.climb import climb
from stick_mj.planning.walls import random_wall
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import load_agent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--walls", type=int, default=8, help="walls seeded 0 .. N-1")
    parser.add_argument("--height", type=float, default=2.0, help="wall height, m")
    parser.add_argument("--agents", nargs="+", default=["two_arm", "chain4"])
    parser.add_argument("--grip", default="hand", choices=["weld", "pin", "hand"])
    parser.add_argument("--seed", type=int, default=0, help="the climb's seed (the wall's is its index)")
    args = parser.parse_args()
    rows = {}
    for name in args.agents:
        agent = load_agent(name)
        for wall in range(args.walls):
            route = random_wall(agent, wall, args.height)[1]
            start = time.perf_counter()
            s = climb(agent, route, "hang", seed=args.seed, scene_options=SceneOptions(grip=args.grip))
            rows[name, wall] = s
            print(f"{name} wall {wall}: {s['holds_reached']}/{s['holds_total']} holds, {s['grip_breaks']} breaks, "
                  f"{s['falls']} falls, peak {s['peak_grip_force']:.2f} N / {s['peak_grip_moment']:.3f} N m, "
                  f"{s['sim_time_s']:.1f} s simulated in {time.perf_counter() - start:.1f} s; "
                  f"{s.get('reason') or 'finished'}", flush=True)
    print()
    print("| agent | " + " | ".join(f"wall {w}" for w in range(args.walls)) + " | finished | peak grip force N |")
    print("|---|" + "---|" * (args.walls + 2))
    for name in args.agents:
        runs = [rows[name, w] for w in range(args.walls)]
        cells = [f"{s['holds_reached']}/{s['holds_total']}" for s in runs]
        finished = sum(bool(s["reached_finish"]) for s in runs)
        peak = max(s["peak_grip_force"] for s in runs)
        print(f"| {name} | " + " | ".join(cells) + f" | {finished}/{args.walls} | {peak:.2f} |")


if __name__ == "__main__":
    main()
