"""Planned routes on random walls, climbed in physics (docs/humanoid.md, Route planning).

    .venv/bin/python scripts/plan_walls.py --agent two_arm --walls 20 --out results/walls
    .venv/bin/python scripts/plan_walls.py --agent humanoid --walls 20 --out results/walls

For each wall seed: ``random_wall`` (a wall with a solution), the planner's route on it
(``plan_route``), then a physics climb of that route (two_arm: cem; humanoid: the stance
planner, nprs-gd) under ``--grip``. Appends one row per wall to ``OUT/walls.csv`` and draws
``OUT/walls_<agent>.png`` (the first four walls: holds, planned holds in order, the COM path
climbed). Prints progress.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from stick_mj.climbers.loop import Callback, Observer, run_climb
from stick_mj.climbers.stance import make_stance_climber
from stick_mj.commands.climb import climb
from stick_mj.planning.walls import default_height, random_wall
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import load_agent

FIELDS = ("agent", "wall_seed", "grip", "holds", "planned_moves", "plan_s", "reached_finish", "holds_reached",
          "holds_total", "falls", "grip_breaks", "peak_grip_moment", "peak_grip_force", "reason")


class ComPath(Observer):
    """The COM at the start and after every tick of a climb, into ``path``."""

    def __init__(self, path: list):
        self.path = path

    def started(self, climber) -> None:
        self.path.append(climber.body.com())

    ticked = started


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="two_arm")
    p.add_argument("--walls", type=int, default=20)
    p.add_argument("--first", type=int, default=0)
    p.add_argument("--height", type=float, default=None, help="wall height, m (default: route_planning.default_height)")
    p.add_argument("--grip", default=None, help="default: hand for the humanoid, weld for two-effector agents")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    agent = load_agent(args.agent)
    grip = args.grip or ("hand" if agent.feet else "weld")
    height = args.height or default_height(agent)
    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "walls.csv"
    new = not csv_path.exists()
    drawn = []
    with open(csv_path, "a", newline="") as fh:
        writer = csv.DictWriter(fh, FIELDS)
        if new:
            writer.writeheader()
        for seed in range(args.first, args.first + args.walls):
            t0 = time.perf_counter()
            wall, route = random_wall(agent, seed, height)
            plan_s = time.perf_counter() - t0
            path: list[np.ndarray] = []
            options = SceneOptions(grip=grip)
            if agent.feet:
                climber = make_stance_climber(agent, route, seed=seed, scene_options=options)
                summary = run_climb(climber, observers=[ComPath(path)], agent=agent.name, route=route.name,
                                    controller="nprs-gd", backend="physics", seed=seed)
            else:
                summary = climb(agent, route, "cem" if len(agent.chains) == 2 else "nprs-gd", seed=seed,
                                scene_options=options,
                                observers=[Callback(lambda f, path=path: path.append(f.body.com()))])
            row = {f: summary.get(f, "") for f in FIELDS}
            row.update(agent=agent.name, wall_seed=seed, grip=grip, holds=len(wall.holds),
                       planned_moves=len(route.stances) if route.stances else len(route.sequence),
                       plan_s=round(plan_s, 2))
            writer.writerow(row)
            fh.flush()
            print(f"wall {seed}: {len(wall.holds)} holds, {row['planned_moves']} planned moves ({plan_s:.1f} s), "
                  f"finished {summary['reached_finish']} ({summary.get('reason', '')})", file=sys.stderr, flush=True)
            if len(drawn) < 4:
                drawn.append((wall, route, np.array(path), summary["reached_finish"]))
    _draw(drawn, agent.name, args.out / f"walls_{agent.name}.png")
    with open(csv_path) as fh:
        rows = [r for r in csv.DictReader(fh) if r["agent"] == agent.name and r["grip"] == grip]
    done = sum(r["reached_finish"] == "True" for r in rows)
    line = (f"| {agent.name} | {grip} | {len(rows)}/{len(rows)} | "
            f"{np.mean([int(r['planned_moves']) for r in rows]):.1f} | "
            f"{np.median([float(r['plan_s']) for r in rows]):.1f} | "
            f"{done}/{len(rows)} | {sum(int(r['falls'] or 0) for r in rows)} | "
            f"{sum(int(r['grip_breaks'] or 0) for r in rows)} |")
    print("| agent | grip | walls planned | planned moves (mean) | plan s (median) | climbed to the finish | falls "
          "| grip breaks |\n|---|---|---|---|---|---|---|---|\n" + line)
    return 0


def _draw(drawn, name: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(drawn), figsize=(3.2 * len(drawn), 4.2), squeeze=False)
    for ax, (wall, route, com, done) in zip(axes[0], drawn, strict=True):
        xz = np.array(list(wall.holds.values()))
        ax.scatter(xz[:, 0], xz[:, 1], s=18, c="0.6", label="holds")
        planned = np.array([wall.holds[h] for h in route.sequence])
        ax.plot(planned[:, 0], planned[:, 1], "o--", c="tab:orange", ms=4, label="planned holds, in order")
        if len(com):
            ax.plot(com[:, 0], com[:, 1], c="tab:blue", lw=1, label="COM climbed")
        ax.set_title(f"{wall.name}: {'finished' if done else 'not finished'}", fontsize=9)
        ax.set_aspect("equal")
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{name}: random walls, planned routes, climbed in physics", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
