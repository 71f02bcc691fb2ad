"""The humanoid on its stance route against two_arm on the same hand holds (docs/humanoid.md).

    .venv/bin/python scripts/humanoid_table.py --seeds 20 --out results/humanoid

Runs, one after the other (one core): the humanoid (stance planner, nprs-gd) under the
``hand`` grip for every seed and under ``weld`` for the first ``--weld-seeds``; two_arm (cem)
on the route's hand holds (``stances.hands_only_route``) under both grips for the first
``--weld-seeds``. Writes ``runs.csv`` (one row per run) and ``table.md`` (finished, falls,
breaks, peak grip moment and force per configuration); prints progress.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

from stick_mj.climbers.loop import run_climb
from stick_mj.climbers.stance import make_stance_climber
from stick_mj.commands.climb import climb
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import humanoid, two_arm
from stick_mj.world.routes import load_route
from stick_mj.world.stances import hands_only_route

FIELDS = ("agent", "controller", "grip", "seed", "reached_finish", "holds_reached", "holds_total", "falls",
          "grip_breaks", "peak_grip_moment", "peak_grip_force", "grip_torque", "grip_force", "max_simultaneous_holds",
          "joint_limit_violations", "ticks", "reason")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--weld-seeds", type=int, default=5)
    p.add_argument("--route", default="ladder")
    p.add_argument("--agents", nargs="+", default=["two_arm", "humanoid"], help="which agents to run")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    route = load_route(args.route)
    hands = hands_only_route(route)
    runs = [("two_arm", g, s) for g in ("hand", "weld") for s in range(args.weld_seeds)]
    runs += [("humanoid", "hand", s) for s in range(args.seeds)]
    runs += [("humanoid", "weld", s) for s in range(args.weld_seeds)]
    runs = [r for r in runs if r[0] in args.agents]
    rows = []
    for k, (agent_name, grip, seed) in enumerate(runs):
        options = SceneOptions(grip=grip)
        if agent_name == "humanoid":
            climber = make_stance_climber(humanoid(), route, seed=seed, scene_options=options)
            summary = run_climb(climber, agent="humanoid", route=route.name, controller="nprs-gd", backend="physics",
                                seed=seed)
            controller = "nprs-gd (stances)"
        else:
            summary = climb(two_arm(), hands, "cem", seed=seed, scene_options=options)
            controller = "cem"
        row = {f: summary.get(f, "") for f in FIELDS}
        row.update(agent=agent_name, controller=controller, grip=grip, seed=seed)
        rows.append(row)
        print(f"[{k + 1}/{len(runs)}] {agent_name} {grip} seed {seed}: finished {summary['reached_finish']}, "
              f"{summary['holds_reached']}/{summary['holds_total']}, falls {summary.get('falls')}, breaks "
              f"{summary.get('grip_breaks')}, peak moment {summary.get('peak_grip_moment')}",
              file=sys.stderr, flush=True)
    with open(args.out / "runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(rows)
    lines = ["| agent, controller | grip | finished | moves done (mean) | falls | grip breaks | peak grip moment, "
             "N m (median, max) | moment limit | peak grip force, N (median, max) | force limit |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for agent_name, grip in (("humanoid", "hand"), ("humanoid", "weld"), ("two_arm", "hand"), ("two_arm", "weld")):
        sel = [r for r in rows if r["agent"] == agent_name and r["grip"] == grip]
        if not sel:
            continue
        moments = [float(r["peak_grip_moment"]) for r in sel]
        forces = [float(r["peak_grip_force"]) for r in sel]
        finished = sum(bool(r["reached_finish"]) for r in sel)
        lines.append(
            f"| {agent_name}, {sel[0]['controller']} | {grip} | {finished}/{len(sel)} "
            f"| {statistics.mean(int(r['holds_reached']) for r in sel):.1f}/{sel[0]['holds_total']} "
            f"| {sum(int(r['falls']) for r in sel)} | {sum(int(r['grip_breaks']) for r in sel)} "
            f"| {statistics.median(moments):.2f}, {max(moments):.2f} | {sel[0]['grip_torque'] or 'none'} "
            f"| {statistics.median(forces):.1f}, {max(forces):.1f} | {sel[0]['grip_force'] or 'none'} |")
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
