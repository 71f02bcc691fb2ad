"""Speed of the model-predictive climber: real-time factor, the share of its time in rollouts, and
the rollouts' step rate beside ``mujoco.batch``'s raw rate on the same scene, in one run.

    .venv/bin/python scripts/bench_mpc.py --agent two_arm --route staircase --ticks 500

The climb runs headless under the ``hand`` grip (``--set KEY=VALUE``: the climber's options, JSON
values); then the same planning model rolls out random targets from the climb's start state, the
same batch size and horizon, to give the bound the climber's rollouts are held against. The load
average is printed: on a shared host every figure but the ratios moves with it.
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


def raw_rate(agent_name: str, route_name: str, options: MpcOptions, repeats: int = 5) -> float:
    """Physics steps per second of the planning model's batch alone (random targets, no cost)."""
    agent, route = load_agent(agent_name), load_route(route_name)
    body = make_body("physics", agent, route, scene_options=SceneOptions(grip="hand"))
    follower = MpcFollower(body, route, 0, FollowOptions(), options)
    rollouts = follower.rollouts
    rollouts.sync(body.model)
    rng = np.random.default_rng(0)
    ctrl = body.data.ctrl + 0.1 * rng.standard_normal((options.samples, follower.horizon_steps, body.model.nu))
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        rollouts.batch.rollout(follower.horizon_steps, control=ctrl, control_spec=int(mujoco.mjtState.mjSTATE_CTRL),
                               record=("qpos",))
        best = max(best, options.samples * follower.horizon_steps / (time.perf_counter() - start))
    return best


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
    start = time.perf_counter()
    s = climb(load_agent(args.agent), load_route(args.route), "mpc", seed=0, max_ticks=args.ticks,
              scene_options=SceneOptions(grip="hand"), controller_overrides=overrides or None)
    wall = time.perf_counter() - start
    rollout_rate = s["mpc_rollout_steps"] / s["mpc_rollout_wall_s"]
    raw = raw_rate(args.agent, args.route, options)
    print(f"{args.agent} on {args.route}: {s['holds_reached']}/{s['holds_total']} holds in {s['sim_time_s']:.2f} s "
          f"simulated, {wall:.2f} s wall: {s['sim_time_s'] / wall:.2f}x real time")
    print(f"  rollouts: {s['mpc_rollout_steps']} steps ({s['mpc_rollout_steps_per_sim_s']:.0f} per simulated s), "
          f"{s['mpc_rollout_wall_s']:.2f} s = {s['mpc_rollout_wall_s'] / wall:.0%} of the wall time")
    print(f"  rollout rate {rollout_rate:.0f} steps/s against the batch's raw {raw:.0f} steps/s "
          f"({rollout_rate / raw:.0%}); load average now {os.getloadavg()[0]:.2f}")
    print(f"  real time at the raw rate with no other cost: {raw / s['mpc_rollout_steps_per_sim_s']:.2f}x")


if __name__ == "__main__":
    main()
