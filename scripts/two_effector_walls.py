"""Two-effector agents on random walls: plan-route, then the MPC, hanging and report climbers under the hand grip.

    nice -n 10 .venv/bin/python scripts/two_effector_walls.py --walls 2000-2019 --out results/walls2000

For every agent and wall seed: ``stick-mj random-wall --agent A --seed N`` (the wall, kept when
plan-route solves it; the plan's moves and search time are recorded), then ``stick-mj climb
--agent A --route ROUTE --grip hand --controller C --seed 0`` for each climber ``C`` (``mpc``,
``hang``, and the report's planner of the agent: ``cem`` for two_arm, ``nprs-gd`` for chain4),
run in-process. Each finished climb is a line of ``OUT/runs.jsonl`` (a rerun skips the lines
there: resumable); at the end, and with ``--table`` alone, one markdown table of every line:
per wall the planned moves and search time, and per climber holds reached (finished), breaks,
falls, peak grip force and moment against the limits. The host's load average is recorded
with every line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

REPORT = {"two_arm": "cem", "chain4": "nprs-gd"}
"""The report's planner of each agent (README: two_arm's CEM neck policy, chain4's NPRS + GD)."""


def seeds_of(text: str) -> list[int]:
    """``2000-2019`` or ``0,3,5``: the wall seeds."""
    if "-" in text:
        lo, hi = (int(x) for x in text.split("-", 1))
        return list(range(lo, hi + 1))
    return [int(x) for x in text.split(",")]


def climber_name(agent: str, climber: str) -> str:
    return REPORT.get(agent, "nprs-gd") if climber == "report" else climber


def run_wall(agent_name: str, seed: int, climbers: list[str], climb_seed: int, max_ticks: int | None) -> list[dict]:
    """Plan one wall and climb it with every climber: one row per climber."""
    from stick_mj.commands.climb import climb
    from stick_mj.planning.walls import random_wall_plan
    from stick_mj.simulation.scene import SceneOptions
    from stick_mj.world.agents import load_agent
    from stick_mj.world.grips import default_limits

    agent = load_agent(agent_name)
    limits = default_limits(agent)
    c0, t0, load0 = time.process_time(), time.perf_counter(), os.getloadavg()[0]
    wall, plan = random_wall_plan(agent, seed)
    planned = {"agent": agent_name, "wall": seed, "holds_on_wall": len(wall.holds),
               "moves_planned": len(plan.route.sequence), "plan_search_s": round(plan.stats.seconds, 2),
               "random_wall_s": round(time.perf_counter() - t0, 2),
               "random_wall_cpu_s": round(time.process_time() - c0, 2), "move_tests": plan.stats.edge_tests,
               "worst_planned_load": round(plan.worst_load, 3), "grip_torque": limits.torque,
               "grip_force": limits.force}
    rows = []
    for climber in climbers:
        controller = climber_name(agent_name, climber)
        t1, load1 = time.perf_counter(), os.getloadavg()[0]
        s = climb(agent, plan.route, controller, seed=climb_seed, max_ticks=max_ticks,
                  scene_options=SceneOptions(grip="hand"))
        rows.append({**planned, "climber": climber, "controller": controller, "climb_seed": climb_seed,
                     **{k: s.get(k) for k in ("holds_reached", "holds_total", "reached_finish", "grip_breaks", "falls",
                                              "peak_grip_force", "peak_grip_moment", "sim_time_s", "reason")},
                     "climb_wall_s": round(time.perf_counter() - t1, 1),
                     "load": [round(load0, 1), round(load1, 1), round(os.getloadavg()[0], 1)]})
    return rows


def table(rows: list[dict], climbers: list[str]) -> str:
    """The markdown table: a row per agent and wall, a column group per climber."""
    head = "| agent | wall | moves planned | plan s | " + " | ".join(
        f"{c}: holds, breaks, falls, peak N / N m" for c in climbers) + " |"
    lines = [head, "|---|---|---|---|" + "---|" * len(climbers)]
    by = {(r["agent"], r["wall"], r["climber"]): r for r in rows}
    keys = sorted({(r["agent"], r["wall"]) for r in rows})
    for agent, wall in keys:
        some = next(r for r in rows if (r["agent"], r["wall"]) == (agent, wall))
        cells = []
        for c in climbers:
            r = by.get((agent, wall, c))
            if r is None:
                cells.append("not run")
                continue
            done = "**finished**" if r["reached_finish"] else (r["reason"] or "")
            cells.append(f"{r['holds_reached']}/{r['holds_total']} {done}, {r['grip_breaks']}, {r['falls']}, "
                         f"{r['peak_grip_force']:.1f} / {r['peak_grip_moment']:.2f}")
        lines.append(f"| {agent} | {wall} | {some['moves_planned']} | {some['plan_search_s']:.1f} | "
                     + " | ".join(cells) + " |")
    lines.append("")
    for agent in sorted({r["agent"] for r in rows}):
        walls = sorted({r["wall"] for r in rows if r["agent"] == agent})
        some = next(r for r in rows if r["agent"] == agent)
        parts = []
        for c in climbers:
            mine = [by[(agent, w, c)] for w in walls if (agent, w, c) in by]
            if mine:
                parts.append(f"{c} finished {sum(bool(r['reached_finish']) for r in mine)}/{len(mine)}, "
                             f"{sum(r['grip_breaks'] for r in mine)} breaks, {sum(r['falls'] for r in mine)} falls, "
                             f"peak {max(r['peak_grip_force'] for r in mine):.2f} / {some['grip_force']:.2f} N, "
                             f"{max(r['peak_grip_moment'] for r in mine):.3f} / {some['grip_torque']:.3f} N m")
        loads = [x for r in rows if r["agent"] == agent for x in r["load"]]
        lines.append(f"- **{agent}** ({len(walls)} walls): " + "; ".join(parts)
                     + f"; host load average {min(loads):.1f}-{max(loads):.1f}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", nargs="+", default=["two_arm", "chain4"])
    parser.add_argument("--walls", type=seeds_of, default=seeds_of("2000-2019"), help="wall seeds: 2000-2019 or 1,2,3")
    parser.add_argument("--climbers", nargs="+", default=["mpc", "hang", "report"], choices=["mpc", "hang", "report"])
    parser.add_argument("--seed", type=int, default=0, help="the climbs' seed")
    parser.add_argument("--max-ticks", type=int, default=None, help="a climb's tick budget (default: the follower's)")
    parser.add_argument("--workers", type=int, default=2, help="walls climbed at once")
    parser.add_argument("--out", type=Path, required=True, help="directory of runs.jsonl")
    parser.add_argument("--table", action="store_true", help="only print the table of OUT/runs.jsonl")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    runs = args.out / "runs.jsonl"
    rows = [json.loads(line) for line in runs.read_text().splitlines()] if runs.exists() else []
    if not args.table:
        done = {(r["agent"], r["wall"]) for r in rows}
        todo = [(a, w) for w in args.walls for a in args.agents if (a, w) not in done]
        with ProcessPoolExecutor(args.workers) as pool, runs.open("a") as out:
            futures = {pool.submit(run_wall, a, w, args.climbers, args.seed, args.max_ticks): (a, w) for a, w in todo}
            for future in as_completed(futures):
                for row in future.result():
                    rows.append(row)
                    out.write(json.dumps(row) + "\n")
                    out.flush()
                    print(f"{row['agent']} wall {row['wall']} {row['climber']}: {row['holds_reached']}/"
                          f"{row['holds_total']}, {row['grip_breaks']} breaks, {row['falls']} falls, peak "
                          f"{row['peak_grip_force']:.2f} N, {row['climb_wall_s']:.0f} s; {row['reason'] or 'finished'}",
                          file=sys.stderr, flush=True)
    print(table([r for r in rows if r["wall"] in args.walls and r["agent"] in args.agents], args.climbers))


if __name__ == "__main__":
    main()
