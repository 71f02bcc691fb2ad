"""Success table of the controllers on a route in the kinematic backend (report section 4).

    .venv/bin/python scripts/route_table.py [--agent chain4] [--route standard] [--seeds 20]
        [--controllers gd,relax-gd,nprs-gd,csrs-gd] [--workers 2] [--set KEY=VALUE ...]

Each (controller, seed) is one climb through the route follower (as ``stick-mj climb
--backend kinematic``), run in ``--workers`` processes. ``--set`` overrides a controller
option for every controller (e.g. ``--set blend_power=0.5``). Prints a Markdown table:
finishes out of seeds, mean holds reached, median ticks of the finished runs, ticks per
reached move (excluding a stuck move: the speed of progress), and where runs got stuck.
"""

from __future__ import annotations

import argparse
import ast
import collections
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from stick_mj.agents import load_agent
from stick_mj.backends import KinematicBackend
from stick_mj.follower import FollowOptions, RouteFollower
from stick_mj.planner import CONTROLLERS, make_controller
from stick_mj.routes import load_route


def run_one(job: tuple[str, str, str, int, dict, int]) -> dict:
    agent_name, route_name, controller, seed, overrides, budget = job
    agent, route = load_agent(agent_name), load_route(route_name)
    ctl = make_controller(controller, agent, **overrides)
    rec = RouteFollower(KinematicBackend(agent, route), route, ctl, seed, FollowOptions(move_budget=budget)).run()
    return rec.summary(controller=controller, seed=seed)


def parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent", default="chain4")
    ap.add_argument("--route", default="standard")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--move-budget", type=int, default=FollowOptions().move_budget)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    overrides = parse_set(args.set)
    controllers = args.controllers.split(",")
    jobs = [(args.agent, args.route, c, s, overrides, args.move_budget) for c in controllers for s in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_one, jobs))

    extra = f", options {overrides}" if overrides else ""
    print(f"{args.agent} on {args.route}, kinematic backend, {args.seeds} seeds, move budget {args.move_budget}"
          f" ticks{extra}\n")
    print("| controller | finished | holds reached (mean) | ticks to finish (median) | ticks per move | "
          "stuck at |")
    print("|---|---|---|---|---|---|")
    for c in controllers:
        rows = [r for r in results if r["controller"] == c]
        done = [r for r in rows if r["reached_finish"]]
        total = rows[0]["holds_total"]
        reached_moves = [m["ticks"] for r in rows for m in r["moves"] if m["reached"]]
        stuck = collections.Counter(m["hold"] for r in rows for m in r["moves"] if m["stuck"])
        median = f"{np.median([r['ticks'] for r in done]):.0f}" if done else "-"
        where = ", ".join(f"{h} ({n})" for h, n in stuck.most_common(3)) or "-"
        print(f"| {c} | {len(done)}/{len(rows)} | {np.mean([r['holds_reached'] for r in rows]):.1f}/{total} | "
              f"{median} | {np.mean(reached_moves):.0f} | {where} |")


if __name__ == "__main__":
    main()
