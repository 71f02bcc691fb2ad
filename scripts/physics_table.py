"""Success table of physics climbs: agents x controllers x seeds on a route.

    .venv/bin/python scripts/physics_table.py                      # the docs' table, 20 seeds
    .venv/bin/python scripts/physics_table.py --seeds 5 --workers 2 --json out/physics_table.json

Each run is ``stick_mj.climb.climb`` with the physics backend (no video). A row counts the
seeds that reached the finish, with falls and joint-limit violations summed over all seeds,
the median ticks of the finished runs, the worst peak actuator force ratio, saturated ticks
and tracking error, and the failure reasons. Runs are spread over worker processes (one run each).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

DEFAULT_CASES = ("two_arm:nprs-gd", "chain4:nprs-gd", "chain4:csrs-gd")


def one_run(job: tuple[str, str, str, int]) -> dict:
    from stick_mj.agents import load_agent
    from stick_mj.climb import climb
    from stick_mj.routes import load_route

    agent, controller, route, seed = job
    s = climb(load_agent(agent), load_route(route), controller, "physics", seed)
    s.pop("moves")
    return s


def table(rows: list[dict], route: str, seeds: int) -> str:
    head = (f"| agent | controller | finished ({seeds} seeds) | falls | joint-limit violations | median ticks | "
            "peak force / range | saturated ticks (worst run) | max tracking error (rad) | failures |")
    out = [f"Route `{route}`, physics backend:", "", head, "|" + "---|" * 10]
    for r in rows:
        out.append(f"| {r['agent']} | {r['controller']} | {r['finished']}/{r['runs']} | {r['falls']} | "
                   f"{r['joint_limit_violations']} | {r['median_ticks']} | {r['peak_force_ratio']:.2f} | "
                   f"{r['saturated_ticks']} | "
                   f"{r['max_tracking_error_rad']:.3f} | {r['failures'] or '-'} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", default=list(DEFAULT_CASES), help="agent:controller pairs")
    ap.add_argument("--route", default="standard")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, help="also write every run's summary and the rows as JSON")
    args = ap.parse_args(argv)
    cases = [tuple(c.split(":", 1)) for c in args.cases]
    jobs = [(a, c, args.route, seed) for a, c in cases for seed in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        runs = list(pool.map(one_run, jobs))
    rows = []
    for agent, controller in cases:
        mine = [r for r in runs if r["agent"] == agent and r["controller"] == controller]
        done = [r for r in mine if r["reached_finish"]]
        reasons = Counter((r.get("reason") or "").split(":")[0] for r in mine if not r["reached_finish"])
        rows.append({
            "agent": agent, "controller": controller, "runs": len(mine), "finished": len(done),
            "falls": sum(r["falls"] for r in mine),
            "joint_limit_violations": sum(r["joint_limit_violations"] for r in mine),
            "median_ticks": int(statistics.median(r["ticks"] for r in done)) if done else None,
            "peak_force_ratio": max(r["peak_force_ratio"] for r in mine),
            "saturated_ticks": max(r["saturated_ticks"] for r in mine),
            "max_tracking_error_rad": max(r["max_tracking_error_rad"] for r in mine),
            "failures": ", ".join(f"{k} x{v}" for k, v in reasons.items()),
            "failed_seeds": [r["seed"] for r in mine if not r["reached_finish"]],
        })
    print(table(rows, args.route, args.seeds))
    if args.json:
        from stick_mj.atomic import write_text

        write_text(args.json, json.dumps({"rows": rows, "runs": runs}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
