"""Climbers side by side: holds reached, grip loads and speed per route, agent, climber and seed.

    .venv/bin/python scripts/climbers_table.py --routes staircase swing --agents two_arm chain4 \
        --climbers mpc hang --seeds 0 1 --grip hand --workers 1

Each run is ``stick_mj.commands.climb.climb`` in physics under the grip asked (``--set KEY=VALUE`` are the
climbers' options, e.g. ``samples=16``); routes are built-in names or files. One line per run as
it ends, then a markdown table: holds reached (mean over seeds), finished, grip breaks, falls,
peak grip force against the limit, and real-time factor (simulated over wall seconds; each run's line also
over its process's CPU seconds on all threads, less sensitive to the load of a shared host).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import time

from stick_mj.commands.climb import climb
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import load_route


def _run(job: tuple) -> tuple:
    agent_name, route_name, climber, seed, grip, overrides = job
    agent, route = load_agent(agent_name), load_route(route_name)
    start, cpu = time.perf_counter(), time.process_time()
    s = climb(agent, route, climber, seed=seed, scene_options=SceneOptions(grip=grip),
              controller_overrides=overrides.get(climber) or None)
    return job, {**s, "cpu_s": round(time.process_time() - cpu, 3)}, time.perf_counter() - start


def _rollout_rate(s: dict) -> str:
    """The MPC climber's rollout steps per simulated second and its recoveries, for its runs' lines."""
    if "mpc_rollout_steps" not in s:
        return ""
    return f", {s['mpc_rollout_steps_per_sim_s']:.0f} rollout steps per sim s, {s.get('mpc_recoveries', 0)} recoveries"


def _overrides(pairs: list[str], climbers: list[str]) -> dict:
    out: dict = {c: {} for c in climbers}
    for pair in pairs:
        key, value = pair.split("=", 1)
        for c in climbers:
            if c == "mpc":
                out[c][key] = json.loads(value)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--routes", nargs="+", default=["staircase", "swing", "traverse", "mantle", "short"])
    parser.add_argument("--agents", nargs="+", default=["two_arm"])
    parser.add_argument("--climbers", nargs="+", default=["mpc", "hang"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--grip", default="hand", choices=["weld", "pin", "hand"])
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="mpc options (JSON values)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--json", metavar="FILE", help="also write every run's summary (a list of JSON objects)")
    args = parser.parse_args()
    overrides = _overrides(args.set, args.climbers)
    jobs = [(a, r, c, s, args.grip, overrides) for r in args.routes for a in args.agents for c in args.climbers
            for s in args.seeds]
    rows: dict = {}
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        for job, s, wall in pool.imap_unordered(_run, jobs):
            agent, route, climber, seed = job[:4]
            rows[job[:4]] = (s, wall)
            print(f"{route} {agent} {climber} seed {seed}: {s['holds_reached']}/{s['holds_total']} holds, "
                  f"{s['grip_breaks']} breaks, {s['falls']} falls, peak {s['peak_grip_force']:.2f} / "
                  f"{s.get('grip_force', float('nan')):.2f} N, moment {s['peak_grip_moment']:.4f} / "
                  f"{s.get('grip_torque', float('nan')):.4f} N m, {s['sim_time_s']:.1f} s simulated in {wall:.1f} s "
                  f"({s['sim_time_s'] / wall:.2f}x; {s['cpu_s']:.1f} s CPU on all threads: "
                  f"{s['sim_time_s'] / s['cpu_s']:.2f}x; "
                  f"load {os.getloadavg()[0]:.1f}{_rollout_rate(s)}); "
                  f"{s.get('reason') or 'finished'}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump([{"wall_s": wall, **s} for s, wall in rows.values()], f, indent=1,
                      default=str)
    print()
    print("| route | agent | climber | holds (mean) | finished | breaks | falls | peak grip force / limit N "
          "| peak grip moment / limit N m | real time |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for route in args.routes:
        for agent in args.agents:
            for climber in args.climbers:
                runs = [rows[agent, route, climber, seed] for seed in args.seeds]
                summaries = [s for s, _ in runs]
                total = summaries[0]["holds_total"]
                holds = sum(s["holds_reached"] for s in summaries) / len(summaries)
                finished = sum(bool(s["reached_finish"]) for s in summaries)
                peak = max(s["peak_grip_force"] for s in summaries)
                moment = max(s["peak_grip_moment"] for s in summaries)
                rt = sum(s["sim_time_s"] for s in summaries) / sum(w for _, w in runs)
                print(f"| {route} | {agent} | {climber} | {holds:.1f}/{total} | {finished}/{len(summaries)} | "
                      f"{sum(s['grip_breaks'] for s in summaries)} | {sum(s['falls'] for s in summaries)} | "
                      f"{peak:.2f} / {summaries[0].get('grip_force', float('nan')):.2f} | "
                      f"{moment:.4f} / {summaries[0].get('grip_torque', float('nan')):.4f} | {rt:.2f}x |")


if __name__ == "__main__":
    main()
