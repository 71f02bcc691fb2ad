"""Per-call cost of the scene's hot paths: mj_step with a grip, ctrl_for, pose, set_pose, build.

    .venv/bin/python scripts/bench_scene.py [--agent two_arm] [--route standard] [--grip weld]

Prints the best of 5 repeats (microseconds per call): the least disturbed by other load on a
shared machine; still expect noise.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.world.agents import load_agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route


def per_call(fn, calls: int) -> float:
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls)
    return min(times) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="two_arm")
    parser.add_argument("--route", default="standard")
    parser.add_argument("--grip", default="weld", choices=["weld", "pin"])
    args = parser.parse_args()
    agent, route = load_agent(args.agent), load_route(args.route)
    options = SceneOptions(grip=args.grip)

    build_us = per_call(lambda: build_scene(agent, route, options), 5)
    scene = build_scene(agent, route, options)
    model, data = scene.model, mujoco.MjData(scene.model)
    pivot = next(iter(route.start))
    rooting = Rooting(agent, pivot)
    q = np.clip(np.full(rooting.n, 0.4), rooting.lo, rooting.hi)
    scene.set_pose(data, rooting, q, scene.hold_position(route.start[pivot]))
    scene.grab(model, data, pivot, route.start[pivot])
    data.ctrl[:] = scene.ctrl_for(data, rooting, q)

    figures = {
        "build_scene": build_us,
        "mj_step (1 grip active)": per_call(lambda: mujoco.mj_step(model, data), 2000),
        "ctrl_for": per_call(lambda: scene.ctrl_for(data, rooting, q), 2000),
        "pose": per_call(lambda: scene.pose(data, rooting), 2000),
        "set_pose": per_call(lambda: scene.set_pose(data, rooting, q, np.zeros(2)), 2000),
        "qpos_from, batch of 1000 (per pose)": per_call(
            lambda: scene.qpos_from(rooting, np.tile(q, (1000, 1)), np.zeros(2)), 20) / 1000,
    }
    print(f"{args.agent} on {args.route} ({model.neq} grip constraints, grip {args.grip}), "
          f"timestep {model.opt.timestep} s")
    for name, us in figures.items():
        print(f"  {name:40s} {us:10.2f} us")


if __name__ == "__main__":
    main()
