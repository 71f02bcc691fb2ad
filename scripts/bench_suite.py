"""Environment speed of the task suite against its MuJoCo bound.

    .venv/bin/python scripts/bench_suite.py [--tasks chain4/reach two_arm/reach] [--steps 10000]

For each task: a uniform random policy steps the environment (``env.step``, and ``env.reset``
after every last step, as an RL loop sees it) and, interleaved call by call on a copy of the
same state, the bound: the control step's ``n_sub_steps`` ``mj_step`` s in one call on the raw
model and data. Every call is timed on its own and the figures are medians (and the fastest
tenth), which a shared machine's preemptions move far less than a total; the env rate counts
each step plus its share of the resets. The ratio env / bound is the share of MuJoCo's speed
the environment keeps (target >= 80%). One core.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from tasks import suite  # noqa: E402


def bench(domain: str, task: str, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seconds of every call: ``(env.step, env.reset, bound)``."""
    env = suite.load(domain, task, task_kwargs={"random": 0})
    spec = env.action_spec()
    actions = np.random.RandomState(0).uniform(spec.minimum, spec.maximum, (steps, *spec.shape))
    n_sub_steps = round(env.control_timestep() / env.physics.timestep())
    bound = env.physics.copy()  # the same model and state, stepped by MuJoCo alone
    m, d = bound.model.ptr, bound.data.ptr
    bound.set_control(np.zeros(m.nu))
    step_times, reset_times, bound_times = [], [], np.empty(steps)
    clock = time.perf_counter
    time_step = env.reset()
    for k, action in enumerate(actions):
        start = clock()
        if time_step.last():
            time_step = env.reset()
            reset_times.append(clock() - start)
        else:
            time_step = env.step(action)
            step_times.append(clock() - start)
        start = clock()
        mujoco.mj_step(m, d, n_sub_steps)
        bound_times[k] = clock() - start
    return np.array(step_times), np.array(reset_times), bound_times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["chain4/reach", "two_arm/reach", "four_limb/reach",
                                                       "two_arm/standard_route"], help="domain/task pairs")
    parser.add_argument("--steps", type=int, default=10_000, help="random-policy steps per task")
    args = parser.parse_args(argv)
    if args.steps < 1:
        print(f"bench_suite: error: --steps: {args.steps} must be positive", file=sys.stderr)
        return 2
    pairs = []
    for name in args.tasks:
        domain, _, task = name.partition("/")
        if (domain, task) not in suite.ALL_TASKS:
            print(f"bench_suite: error: --tasks: {name!r} is not a task (domain/task)", file=sys.stderr)
            return 2
        pairs.append((domain, task))
    print(f"{'task':24} {'env steps/s':>11} {'mj_step bound':>13} {'env/bound':>9} {'p10 env':>8} {'p10 bound':>9} "
          f"{'reset ms':>8} {'episode':>7}")
    for domain, task in pairs:
        step_t, reset_t, bound_t = bench(domain, task, args.steps)
        # an RL loop's rate: a step plus its share of the resets (one per episode)
        per_step = np.median(step_t) + (np.median(reset_t) * len(reset_t) / len(step_t) if len(reset_t) else 0.0)
        env_rate, bound_rate = 1 / per_step, 1 / np.median(bound_t)
        p10_env, p10_bound = 1 / np.percentile(step_t, 10), 1 / np.percentile(bound_t, 10)
        episode = len(step_t) / max(len(reset_t), 1)
        print(f"{domain + '/' + task:24} {env_rate:>11.0f} {bound_rate:>13.0f} {env_rate / bound_rate:>9.0%} "
              f"{p10_env:>8.0f} {p10_bound:>9.0f} {1e3 * np.median(reset_t) if len(reset_t) else 0:>8.2f} "
              f"{episode:>7.0f}")
    print(f"(medians of {args.steps} calls each, timed one by one; p10: the fastest tenth; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
