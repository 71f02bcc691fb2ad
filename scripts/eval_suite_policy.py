"""A learned suite policy beside the scripted planner on the same held-out episodes.

    .venv/bin/python scripts/eval_suite_policy.py runs/chain4/policy.safetensors [--episodes 100] [--seed 10000]
        [--grip hand]

Plays ``--episodes`` episodes (task seeds ``--seed``, ``--seed + 1``, ...; the task's own time
limit) of the policy's task with the learned policy (mean action) and with the scripted
planner (``tasks.scripted.scripted_policy``: nprs-gd, the mink local phase or the stance climber, seeded like the task),
both under the same grip (``--grip``; default: the one the policy was trained with); prints
for each the episodes finished, the median control steps of the finished ones and the holds
of the route reached per episode (median, range).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from stick_mj.infra.exceptions import StickMjError  # noqa: E402
from stick_mj.world.grips import GRIPS  # noqa: E402
from tasks import suite  # noqa: E402
from tasks.learned import LearnedPolicy  # noqa: E402
from tasks.scripted import run_episode, scripted_policy  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="policy file written by python -m train.ppo")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes")
    parser.add_argument("--seed", type=int, default=10_000, help="task seed of the first episode")
    parser.add_argument("--grip", choices=GRIPS, default=None, help="the task's grip (default: the policy's)")
    parser.add_argument("--no-planner", action="store_true", help="only the learned policy")
    args = parser.parse_args(argv)
    try:
        learned = LearnedPolicy.load(args.policy)
    except StickMjError as exc:
        print(f"eval_suite_policy: error: {exc}", file=sys.stderr)
        return 2
    grip = args.grip or learned.info.get("args", {}).get("grip", "weld")
    print(f"{learned.domain}/{learned.task}, {grip} grip, seeds {args.seed}-{args.seed + args.episodes - 1}")
    print(f"{'policy':28} {'finished':>10} {'median steps':>12} {'holds (median, range)':>22} {'wall s':>7}")
    names = ["ppo (" + os.path.basename(args.policy) + ")"] + ([] if args.no_planner else ["planner nprs-gd (mink)"])
    for name in names:
        finished, steps, holds = 0, [], []
        start = time.perf_counter()
        for k in range(args.episodes):
            env = suite.load(learned.domain, learned.task, task_kwargs={"random": args.seed + k, "grip": grip})
            learned.check_env(env, args.policy)
            policy = learned if name.startswith("ppo") else scripted_policy(env, seed=args.seed + k)
            done, n = run_episode(env, policy)
            finished += done
            holds.append(env.task.progress)
            if done:
                steps.append(n)
        median = f"{np.median(steps):.0f}" if steps else "-"
        n_holds = len(env.task.route.sequence)
        reached = f"{np.median(holds):g} of {n_holds} ({min(holds)}-{max(holds)})"
        print(f"{name:28} {finished:>4d} / {args.episodes:<3d} {median:>12} {reached:>22} "
              f"{time.perf_counter() - start:>7.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
