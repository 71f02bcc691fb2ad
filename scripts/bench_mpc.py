"""Speed of the model-predictive climber: real-time factor, the share of its time in rollouts, and
the rollouts' step rate beside ``mujoco.batch``'s raw rate on the same scene, in one run.

    .venv/bin/python scripts/bench_mpc.py --agent two_arm --route staircase --ticks 500
    .venv/bin/python scripts/bench_mpc.py --ticks 500 --set plan_timestep=0.004 samples=16

The climb runs headless under the ``hand`` grip (``--set KEY=VALUE``: the climber's options, JSON
values); then the same planning model rolls out random targets from the climb's start state, the
same batch size and horizon, to give the bound the climber's rollouts are held against. The load
average is printed: on a shared host every figure but the ratios moves with it; the CPU time
(every thread's) is less sensitive to the load: ``sim / cpu`` is the real-time factor on one
core of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import mujoco
import numpy as np

from stick_mj.climbers.follower import FollowOptions
from stick_mj.climbers.mpc import MpcFollower, MpcOptions
from stick_mj.climbers.registry import make_body
from stick_mj.commands.climb import climb
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import load_route


def raw_rates(agent_name: str, route_name: str, options: MpcOptions, repeats: int = 5) -> tuple[float, float]:
    """Physics steps per second of the planning batch and of the checks' batch alone (random
    targets from the climb's start state, the climber's batch size and horizon, no cost)."""
    agent, route = load_agent(agent_name), load_route(route_name)
    body = make_body("physics", agent, route, scene_options=SceneOptions(grip="hand"))
    follower = MpcFollower(body, route, 0, FollowOptions(), options)
    rng = np.random.default_rng(0)
    rates = []
    for rollouts in (follower.rollouts, follower.checks):
        rollouts.sync(body.model)
        steps = round(options.horizon / rollouts.model.opt.timestep)
        ctrl = body.data.ctrl + 0.1 * rng.standard_normal((options.samples, steps, body.model.nu))
        best = 0.0
        for _ in range(repeats):
            start = time.perf_counter()
            rollouts.batch.rollout(steps, control=ctrl, control_spec=int(mujoco.mjtState.mjSTATE_CTRL),
                                   record=("qpos",))
            best = max(best, options.samples * steps / (time.perf_counter() - start))
        rates.append(best)
    return rates[0], rates[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="two_arm")
    parser.add_argument("--route", default="staircase")
    parser.add_argument("--ticks", type=int, default=500)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    overrides = {k: json.loads(v) for k, v in (pair.split("=", 1) for pair in args.set)}
    options = MpcOptions(**overrides)
    print(f"load average {os.getloadavg()[0]:.2f}; mpc options {overrides or 'defaults'}", flush=True)
    start, cpu = time.perf_counter(), time.process_time()
    s = climb(load_agent(args.agent), load_route(args.route), "mpc", seed=0, max_ticks=args.ticks,
              scene_options=SceneOptions(grip="hand"), controller_overrides=overrides or None)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    rollout_rate = s["mpc_rollout_steps"] / s["mpc_rollout_wall_s"]
    raw, raw_check = raw_rates(args.agent, args.route, options)
    sim, checks = s["sim_time_s"], s["mpc_check_steps"]
    plan = s["mpc_rollout_steps"] - checks
    print(f"{args.agent} on {args.route}: {s['holds_reached']}/{s['holds_total']} holds in {sim:.2f} s "
          f"simulated, {wall:.2f} s wall: {sim / wall:.2f}x real time; {cpu:.2f} s CPU on all threads: "
          f"{sim / cpu:.2f}x of one core's time")
    print(f"  rollouts: {s['mpc_rollout_steps']} steps ({s['mpc_rollout_steps_per_sim_s']:.0f} per simulated s; "
          f"{checks / sim:.0f} of them the grasp's and let-go's checks at the body's timestep), "
          f"{s['mpc_rollout_wall_s']:.2f} s = {s['mpc_rollout_wall_s'] / wall:.0%} of the wall time")
    bound = plan / raw + checks / raw_check  # the rollouts' wall time at the raw rates, s
    print(f"  rollout rate {rollout_rate:.0f} steps/s; the raw rates {raw:.0f} steps/s (planning) and "
          f"{raw_check:.0f} (checks): the rollouts ran at {bound / s['mpc_rollout_wall_s']:.0%} of them; "
          f"load average now {os.getloadavg()[0]:.2f}")
    print(f"  real time at the raw rates with no other cost: {sim / bound:.2f}x")

if __name__ == "__main__":
    main()
