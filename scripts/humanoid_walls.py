"""The humanoid on random 3 m climbing walls: planned, then climbed in physics (docs/humanoid.md).

    nice -n 10 .venv/bin/python scripts/humanoid_walls.py --walls 1000-1019 --climb-seeds 0 1 2 --out results/walls3
    nice -n 10 .venv/bin/python scripts/humanoid_walls.py --walls 1000-1019 --climb-seeds 0 --motor-noise 0.05 \
        --out results/walls3

For each wall seed: ``random_wall_plan`` (the wall ``stick-mj random-wall --seed N`` writes and
the route ``plan-route`` finds on it, timed), then one physics climb of that route per climb
seed under ``--grip`` (default ``hand``). Appends one row per climb to ``OUT/climbs.csv``
(``--workers`` processes, at most 2), and prints the per-wall table of docs/humanoid.md and
the totals (finished, breaks, falls per climb seed); ``--table CSV`` prints them for a climbs.csv
already written (a run cut short). ``--draw PNG``: instead, draw the first
four walls and their planned routes (each limb's holds in move order), no climb. ``--draws``:
instead, where each wall's random-wall time goes: every draw not kept (why, its CPU seconds) and
the kept one's search (move tests, CPU seconds), no climb.
"""

from __future__ import annotations

import argparse
import csv
import functools
import os
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

FIELDS = ("wall_seed", "climb_seed", "motor_noise", "grip", "holds", "planned_moves", "plan_s", "plan_cpu_s",
          "random_wall_s", "load1", "worst_load",
          "reached_finish", "holds_reached", "holds_total", "falls", "grip_breaks", "peak_grip_force",
          "peak_foot_force", "reason")


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


@functools.cache
def _plan(seed: int) -> tuple:
    """The wall, its plan and the timings: random-wall's wall time (its draws), and plan-route's
    search on the kept wall in wall and CPU time (the CPU time does not grow with the machine's load).
    Kept per process: a worker's later climb seeds of the same wall reuse the first plan and its timings."""
    from stick_mj.planning.route_search import search_route
    from stick_mj.planning.walls import random_wall_plan
    from stick_mj.world.agents import humanoid

    t0 = time.perf_counter()
    wall, plan = random_wall_plan(humanoid(), seed)
    drawn = time.perf_counter() - t0
    c0, t0 = time.process_time(), time.perf_counter()
    search_route(humanoid(), wall)
    return wall, plan, {"random_wall_s": round(drawn, 2), "plan_s": round(time.perf_counter() - t0, 2),
                        "plan_cpu_s": round(time.process_time() - c0, 2), "load1": round(os.getloadavg()[0], 1)}


def _climb(job: tuple[int, int, float, str]) -> dict:
    from stick_mj.climbers.loop import run_climb
    from stick_mj.climbers.stance import make_stance_climber
    from stick_mj.simulation.scene import SceneOptions
    from stick_mj.world.agents import humanoid

    wall_seed, climb_seed, noise, grip = job
    wall, plan, timing = _plan(wall_seed)
    climber = make_stance_climber(humanoid(), plan.route, seed=climb_seed, scene_options=SceneOptions(grip=grip),
                                  motor_noise=noise)
    summary = run_climb(climber, agent="humanoid", route=plan.route.name, controller="nprs-gd", backend="physics",
                        seed=climb_seed)
    row = {f: summary.get(f, "") for f in FIELDS}
    row.update(wall_seed=wall_seed, climb_seed=climb_seed, motor_noise=noise, grip=grip, holds=len(wall.holds),
               planned_moves=len(plan.route.stances), worst_load=round(plan.worst_load, 3), **timing)
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--walls", type=_seeds, default=_seeds("1000-1019"), help="wall seeds, e.g. 1000-1019")
    p.add_argument("--climb-seeds", type=int, nargs="+", default=[0])
    p.add_argument("--motor-noise", type=float, default=0.0)
    p.add_argument("--grip", default="hand")
    p.add_argument("--workers", type=int, choices=(1, 2), default=2)
    p.add_argument("--out", type=Path, default=None, help="folder of climbs.csv")
    p.add_argument("--draw", type=Path, default=None, help="draw the first four walls' plans into this PNG")
    p.add_argument("--table", type=Path, default=None, help="print the table of this climbs.csv, no climb")
    p.add_argument("--draws", action="store_true", help="print each wall's draws and their CPU time, no climb")
    args = p.parse_args()
    if args.draws:
        for seed in args.walls:
            print(draws(seed), flush=True)
        return 0
    if args.table is not None:
        print(table(read_rows(args.table)))
        return 0
    if args.draw is not None:
        draw([_plan(seed)[:2] for seed in args.walls[:4]], args.draw)
        return 0
    if args.out is None:
        p.error("--out is required unless --draw")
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


def draws(seed: int) -> str:
    """One line: random-wall's draws of wall ``seed``, each not kept (why: no start stance, the search
    exhausted, its bound and the move tests it had run: fewer than 800 is the wall-time bound; its
    CPU s), then the kept one's search (move tests, CPU s) and the total."""
    from stick_mj.planning.walls import random_wall_plan
    from stick_mj.world.agents import humanoid

    parts, t0 = [], time.process_time()
    last = [t0]

    def failed(why: str) -> None:
        now = time.process_time()
        tests = re.search(r"and (\d+) move tests in", why)
        kind = "no start" if why == "no start stance" else f"bound at {tests[1]} tests" if tests else "exhausted"
        parts.append(f"{kind} {now - last[0]:.1f}")
        last[0] = now

    _, plan = random_wall_plan(humanoid(), seed, draws=failed)
    end = time.process_time()
    return (f"wall {seed}: {len(parts) + 1} draws, CPU {end - t0:.1f} s: {', '.join(parts + ['kept'])} "
            f"({plan.stats.edge_tests} move tests, {end - last[0]:.1f} s; {len(plan.route.stances)} moves)")


def read_rows(path: Path) -> list[dict]:
    """The rows of a climbs.csv with the types the climbs wrote them with."""
    floats = {"motor_noise", "plan_s", "plan_cpu_s", "random_wall_s", "load1", "worst_load", "peak_grip_force",
              "peak_foot_force"}
    ints = {"wall_seed", "climb_seed", "holds", "planned_moves", "holds_reached", "holds_total", "falls",
            "grip_breaks"}
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k in floats & r.keys():
            r[k] = float(r[k])
        for k in ints & r.keys():
            r[k] = int(r[k])
        r["reached_finish"] = r["reached_finish"] == "True"
    return rows


def draw(plans: list, path: Path) -> None:
    """The walls (grey holds), their start stance (black rings) and each limb's planned holds in move order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from stick_mj.world.stances import route_stances

    colours = {"left_hand": "tab:orange", "right_hand": "tab:red", "left_foot": "tab:blue", "right_foot": "tab:green"}
    fig, axes = plt.subplots(1, len(plans), figsize=(2.6 * len(plans), 6.0), squeeze=False)
    for ax, (wall, plan) in zip(axes[0], plans, strict=True):
        xz = np.array(list(wall.holds.values()))
        ax.scatter(xz[:, 0], xz[:, 1], s=10, c="0.7")
        stances = route_stances(plan.route)
        for limb, colour in colours.items():
            trail = [stances[0][limb]] + [b[limb] for a, b in zip(stances, stances[1:], strict=False)
                                          if a[limb] != b[limb]]
            pts = np.array([wall.holds[h] for h in trail])
            ax.plot(pts[:, 0], pts[:, 1], "o-", c=colour, ms=3, lw=1, label=limb.replace("_", " "))
        start = np.array([wall.holds[h] for h in stances[0].values()])
        ax.scatter(start[:, 0], start[:, 1], s=60, facecolors="none", edgecolors="k")
        worst = plan.worst_load
        ax.set_title(f"{wall.name}: {len(plan.route.stances)} moves\nworst load {worst:.2f}", fontsize=8)
        ax.set_aspect("equal")
    axes[0][0].legend(fontsize=6, loc="lower right")
    fig.suptitle("humanoid: random 3 m walls and their planned routes", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def table(rows: list[dict]) -> str:
    """The per-wall table (one row per wall and climb seed) and the totals per climb seed."""
    out = ["| wall | climb seed | motor noise | plan s (CPU s, load) | moves | worst planned load | peak grip N "
           "| peak foot N | finished | moves done | reason |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["climb_seed"], r["wall_seed"])):
        out.append(f"| {r['wall_seed']} | {r['climb_seed']} | {r['motor_noise']} | {r['plan_s']} "
                   f"({r['plan_cpu_s']}, {r['load1']}) | "
                   f"{r['planned_moves']} | {r['worst_load']} | {float(r['peak_grip_force']):.1f} | "
                   f"{float(r['peak_foot_force']):.1f} | {r['reached_finish']} | {r['holds_reached']} | "
                   f"{r['reason'] or ''} |")
    out.append("")
    for seed in sorted({r["climb_seed"] for r in rows}):
        some = [r for r in rows if r["climb_seed"] == seed]
        out.append(f"climb seed {seed}: finished {sum(r['reached_finish'] is True for r in some)}/{len(some)}, "
                   f"grip breaks {sum(int(r['grip_breaks'] or 0) for r in some)}, "
                   f"falls {sum(int(r['falls'] or 0) for r in some)}, "
                   f"planned within 10 s {sum(r['plan_s'] <= 10 for r in some)}/{len(some)} "
                   f"(of CPU {sum(r['plan_cpu_s'] <= 10 for r in some)}/{len(some)}, the most "
                   f"{max(r['plan_cpu_s'] for r in some)} s)")
    return "\n".join(out)


if __name__ == "__main__":
    raise SystemExit(main())
