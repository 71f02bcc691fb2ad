"""A learned suite policy beside the scripted planner on the same held-out episodes.

    .venv/bin/python scripts/eval_suite_policy.py runs/chain4/policy.safetensors [--episodes 100] [--seed 10000]

Plays ``--episodes`` episodes (task seeds ``--seed``, ``--seed + 1``, ...; the task's own time
limit) of the policy's task with the learned policy (mean action) and with the scripted
planner (``tasks.scripted.PlannerPolicy``, nprs-gd, mink local phase, seeded like the task);
prints for each the episodes finished and the median control steps of the finished ones.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from stick_mj.exceptions import StickMjError  # noqa: E402
from tasks import suite  # noqa: E402
from tasks.learned import LearnedPolicy  # noqa: E402
from tasks.scripted import PlannerPolicy, run_episode  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="policy file written by python -m train.ppo")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes")
    parser.add_argument("--seed", type=int, default=10_000, help="task seed of the first episode")
    args = parser.parse_args(argv)
    try:
        learned = LearnedPolicy.load(args.policy)
    except StickMjError as exc:
        print(f"eval_suite_policy: error: {exc}", file=sys.stderr)
        return 2
    print(f"{learned.domain}/{learned.task}, seeds {args.seed}-{args.seed + args.episodes - 1}")
    print(f"{'policy':28} {'finished':>10} {'median steps':>12} {'wall s':>7}")
    for name in ("ppo (" + os.path.basename(args.policy) + ")", "planner nprs-gd (mink)"):
        finished, steps = 0, []
        start = time.perf_counter()
        for k in range(args.episodes):
            env = suite.load(learned.domain, learned.task, task_kwargs={"random": args.seed + k})
            learned.check_env(env, args.policy)
            policy = learned if name.startswith("ppo") else PlannerPolicy(env.physics, seed=args.seed + k)
            done, n = run_episode(env, policy)
            finished += done
            if done:
                steps.append(n)
        median = f"{np.median(steps):.0f}" if steps else "-"
        print(f"{name:28} {finished:>4d} / {args.episodes:<3d} {median:>12} {time.perf_counter() - start:>7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
