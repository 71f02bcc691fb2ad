"""The humanoid on random 3 m climbing walls: planned, then climbed in physics (docs/humanoid.md).

    nice -n 10 .venv/bin/python scripts/humanoid_walls.py --walls 1000-1019 --climb-seeds 0 1 2 --out results/walls3
    nice -n 10 .venv/bin/python scripts/humanoid_walls.py --walls 1000-1019 --climb-seeds 0 --motor-noise 0.05 \
        --out results/walls3

For each wall seed: ``random_wall_plan`` (the wall ``stick-mj random-wall --seed N`` writes and
the route ``plan-route`` finds on it, timed), then one physics climb of that route per climb
seed under ``--grip`` (default ``hand``). Appends one row per climb to ``OUT/climbs.csv``
(``--workers`` processes, at most 2), and prints the per-wall table of docs/humanoid.md and
the totals (finished, breaks, falls per climb seed).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

FIELDS = ("wall_seed", "climb_seed", "motor_noise", "grip", "holds", "planned_moves", "plan_s", "worst_load",
          "reached_finish", "holds_reached", "holds_total", "falls", "grip_breaks", "peak_grip_force",
          "peak_foot_force", "reason")


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def _plan(seed: int) -> tuple:
    from stick_mj.agents import humanoid
    from stick_mj.route_planning import random_wall_plan

    t0 = time.perf_counter()
    wall, plan = random_wall_plan(humanoid(), seed)
    return wall, plan, time.perf_counter() - t0


def _climb(job: tuple[int, int, float, str]) -> dict:
    from stick_mj.agents import humanoid
    from stick_mj.scene import SceneOptions
    from stick_mj.stance_climb import climb_stances

    wall_seed, climb_seed, noise, grip = job
    wall, plan, plan_s = _plan(wall_seed)
    summary, _ = climb_stances(humanoid(), plan.route, "nprs-gd", "physics", climb_seed,
                               scene_options=SceneOptions(grip=grip), motor_noise=noise)
    row = {f: summary.get(f, "") for f in FIELDS}
    row.update(wall_seed=wall_seed, climb_seed=climb_seed, motor_noise=noise, grip=grip, holds=len(wall.holds),
               planned_moves=len(plan.route.stances), plan_s=round(plan_s, 2),
               worst_load=round(plan.worst_load, 3))
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--walls", type=_seeds, default=_seeds("1000-1019"), help="wall seeds, e.g. 1000-1019")
    p.add_argument("--climb-seeds", type=int, nargs="+", default=[0])
    p.add_argument("--motor-noise", type=float, default=0.0)
    p.add_argument("--grip", default="hand")
    p.add_argument("--workers", type=int, choices=(1, 2), default=2)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "climbs.csv"
    new = not path.exists()
    jobs = [(w, c, args.motor_noise, args.grip) for c in args.climb_seeds for w in args.walls]
    rows = []
    with open(path, "a", newline="") as fh, ProcessPoolExecutor(args.workers) as pool:
        writer = csv.DictWriter(fh, FIELDS)
        if new:
            writer.writeheader()
        for row in pool.map(_climb, jobs):
            writer.writerow(row)
            fh.flush()
            rows.append(row)
            print(f"wall {row['wall_seed']} climb seed {row['climb_seed']}: {row['holds_reached']}/"
                  f"{row['holds_total']} moves, finished {row['reached_finish']} ({row['reason']})",
                  file=sys.stderr, flush=True)
    print(table(rows))
    return 0


def table(rows: list[dict]) -> str:
    """The per-wall table (one row per wall and climb seed) and the totals per climb seed."""
    out = ["| wall | climb seed | motor noise | plan s | moves | worst planned load | peak grip N | peak foot N "
           "| finished | moves done | reason |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["climb_seed"], r["wall_seed"])):
        out.append(f"| {r['wall_seed']} | {r['climb_seed']} | {r['motor_noise']} | {r['plan_s']} | "
                   f"{r['planned_moves']} | {r['worst_load']} | {float(r['peak_grip_force']):.1f} | "
                   f"{float(r['peak_foot_force']):.1f} | {r['reached_finish']} | {r['holds_reached']} | "
                   f"{r['reason'] or ''} |")
    out.append("")
    for seed in sorted({r["climb_seed"] for r in rows}):
        some = [r for r in rows if r["climb_seed"] == seed]
        out.append(f"climb seed {seed}: finished {sum(r['reached_finish'] is True for r in some)}/{len(some)}, "
                   f"grip breaks {sum(int(r['grip_breaks'] or 0) for r in some)}, "
                   f"falls {sum(int(r['falls'] or 0) for r in some)}, "
                   f"planned within 10 s {sum(r['plan_s'] <= 10 for r in some)}/{len(some)}")
    return "\n".join(out)


if __name__ == "__main__":
    raise SystemExit(main())
