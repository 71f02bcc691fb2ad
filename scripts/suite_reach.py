"""Figures of the task suite: the scripted planner on ``reach``, and environment speed.

    .venv/bin/python scripts/suite_reach.py [--seeds 20] [--route-seeds 3]

For every domain (``--domains``): how many of the seeds the planner (``nprs-gd`` with the
mink local phase, and with the kinematic GD local phase; four_limb: the stance policy,
``tasks.scripted.StancePolicy``, which has no local phase to choose) finishes ``reach`` in
(the task's default time limit), the median control steps to the grab, and the wall time;
then the same planner on the route tasks (``--route-seeds``); then control steps per second
of every task under a uniform random policy and the time of its MuJoCo substeps alone (one
core; noisy on a shared machine).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from tasks import suite  # noqa: E402
from tasks.climbing import StanceClimb  # noqa: E402
from tasks.scripted import PlannerPolicy, StancePolicy, run_episode  # noqa: E402


def policy_for(env, controller: str, seed: int, local: str = "mink"):
    if isinstance(env.task, StanceClimb):
        return StancePolicy(env, controller, seed)
    return PlannerPolicy(env.physics, controller, seed=seed, local=local)


def stance_domain(domain: str) -> bool:
    return isinstance(suite.load(domain, "reach").task, StanceClimb)


def reach_table(seeds: int, domains: list[str]) -> None:
    print(f"{'domain':9} {'controller':10} {'local':5} {'finished':>9} {'median steps':>12} {'wall s':>7}")
    runs = [(domain, "nprs-gd", local) for domain in domains
            for local in (("-",) if stance_domain(domain) else ("mink", "gd"))]
    if "two_arm" in domains:
        runs.append(("two_arm", "cem", "mink"))  # the shipped neck policies
    for domain, controller, local in runs:
        finished, steps = 0, []
        start = time.perf_counter()
        for seed in range(seeds):
            env = suite.load(domain, "reach", task_kwargs={"random": seed})
            done, n = run_episode(env, policy_for(env, controller, seed, local))
            finished += done
            if done:
                steps.append(n)
        wall = time.perf_counter() - start
        median = f"{np.median(steps):.0f}" if steps else "-"
        print(f"{domain:9} {controller:10} {local:5} {finished:>4d} / {seeds:<3d} {median:>12} {wall:>7.1f}")


def route_table(seeds: int, domains: list[str]) -> None:
    print(f"\n{'task':24} {'controller':10} {'finished':>9} {'holds reached (median)':>23} {'wall s':>7}")
    runs = [(domain, task, "nprs-gd") for domain in domains for task in ("random_route", "standard_route")]
    if "two_arm" in domains:
        runs += [("two_arm", task, "cem") for task in ("random_route", "standard_route")]
    for domain, task, controller in runs:
        finished, holds = 0, []
        start = time.perf_counter()
        for seed in range(seeds):
            env = suite.load(domain, task, task_kwargs={"random": seed})
            finished += run_episode(env, policy_for(env, controller, seed))[0]
            holds.append(env.task.progress)
        total = len(env.task.route.sequence)
        wall = time.perf_counter() - start
        print(f"{domain + '/' + task:24} {controller:10} {finished:>4d} / {seeds:<3d} "
              f"{np.median(holds):>16.0f} / {total:<4d} {wall:>7.1f}")


def speed_table(domains: list[str], steps: int = 2000) -> None:
    print(f"\n{'task':24} {'steps/s':>8} {'x real time':>11} {'MuJoCo us/step':>14}")
    for domain, task in [(d, t) for d, t in suite.ALL_TASKS if d in domains]:
        env = suite.load(domain, task, task_kwargs={"random": 0})
        spec = env.action_spec()
        random = np.random.RandomState(0)
        actions = random.uniform(spec.minimum, spec.maximum, (steps, *spec.shape))
        time_step = env.reset()
        start = time.perf_counter()
        for action in actions:
            time_step = env.step(action) if not time_step.last() else env.reset()
        rate = steps / (time.perf_counter() - start)
        n_sub_steps = round(env.control_timestep() / env.physics.timestep())
        start = time.perf_counter()
        for _ in range(steps):
            env.physics.step(n_sub_steps)  # the physics alone, without the task's Python
        physics_us = 1e6 * (time.perf_counter() - start) / steps
        print(f"{domain + '/' + task:24} {rate:>8.0f} {rate * env.control_timestep():>11.0f} {physics_us:>14.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds of reach per domain and local phase")
    parser.add_argument("--route-seeds", type=int, default=3, help="seeds of the route tasks (0: skip them)")
    parser.add_argument("--domains", nargs="+", default=list(suite.TASKS_BY_DOMAIN), choices=list(suite.DOMAINS))
    args = parser.parse_args()
    reach_table(args.seeds, args.domains)
    if args.route_seeds:
        route_table(args.route_seeds, args.domains)
    speed_table(args.domains)


if __name__ == "__main__":
    main()
