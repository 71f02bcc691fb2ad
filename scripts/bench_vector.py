"""The vectorised suite environment against the same environments stepped one after the other.

    nice -n 10 .venv/bin/python scripts/bench_vector.py [--task two_arm/reach] [--envs 8] [--threads 2]
        [--processes 2] [--steps 1000] [--grip weld|pin|hand] [--rounds 3]

Uniform random actions (seed 0) step ``--envs`` environments of one task ``--steps`` times, four
ways, alternated round by round (``--rounds``; the best round of each is printed):

- *procs*: :class:`tasks.vector_env.SuiteProcessVectorEnv` with ``--processes`` worker processes;
- *vector*: :class:`tasks.vector_env.SuiteVectorEnv` with ``--threads`` threads;
- *sync*: Gymnasium's ``SyncVectorEnv`` of the same :class:`tasks.gymnasium_env.SuiteEnv` s (the
  sequential vector env of the Gymnasium API);
- *loop*: the ``SuiteEnv`` s stepped one by one in a Python loop (resetting after a last step).

Figures are environment steps per second (``envs x steps / wall``) and their ratios to *loop*
(the target: >= 1.6x the sequential rate on 2 cores), and the CPU time of an environment step
(all threads and worker processes). The load average is printed (the machine is shared: a busy
core takes from the parallel ways' gain, not from their CPU time). For *procs* also its CPU
bound on free cores: the loop's CPU time over the busiest process's (this one steps the first
share, the workers the others, at the same time), the speed-up the processes would give were a
core free for each of them.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

from stick_mj.world.grips import GRIPS  # noqa: E402
from tasks import suite  # noqa: E402
from tasks.gymnasium_env import SuiteEnv  # noqa: E402
from tasks.vector_env import SuiteProcessVectorEnv, SuiteVectorEnv  # noqa: E402

WAYS = ("procs", "vector", "sync", "loop")


def _cpu_seconds(pids: list[int]) -> float:
    """User + system CPU time of the processes ``pids`` so far (Linux's /proc; 10 ms ticks)."""
    total = 0
    for pid in pids:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rpartition(")")[2].split()
        total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15 of stat)
    return total / os.sysconf("SC_CLK_TCK")


def rates(domain: str, task: str, *, envs: int, threads: int, processes: int, steps: int,
          grip: str) -> dict[str, tuple[float, float]]:
    """``(environment steps per second, CPU microseconds per environment step)`` of each way
    (module docstring), one round."""
    kwargs = {"grip": grip}
    procs = SuiteProcessVectorEnv(domain, task, envs, processes=processes, task_kwargs=kwargs)
    vector = SuiteVectorEnv(domain, task, envs, threads=threads, task_kwargs=kwargs)
    sync = gymnasium.vector.SyncVectorEnv([lambda: SuiteEnv(domain, task, task_kwargs=kwargs) for _ in range(envs)])
    singles = [SuiteEnv(domain, task, task_kwargs=kwargs) for _ in range(envs)]
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, envs, *vector.single_action_space.shape)
                                               ).astype(np.float32)
    out = {}
    clock, workers = time.perf_counter, [worker.pid for worker in procs._workers]
    for name, env in (("procs", procs), ("vector", vector), ("sync", sync)):
        env.reset(seed=0)
        start, cpu, shares = clock(), time.process_time(), [_cpu_seconds([pid]) for pid in workers]
        for action in actions:
            env.step(action)
        wall, cpu = clock() - start, time.process_time() - cpu
        shares = [_cpu_seconds([pid]) - share for pid, share in zip(workers, shares, strict=True)]
        out[name] = (envs * steps / wall, 1e6 * (cpu + sum(shares)) / (envs * steps))
        if name == "procs":
            critical = 1e6 * max([cpu, *shares]) / (envs * steps)
    procs.close()
    for i, env in enumerate(singles):
        env.reset(seed=i)
    start, cpu = clock(), time.process_time()
    for action in actions:
        for env, a in zip(singles, action, strict=True):
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
    out["loop"] = (envs * steps / (clock() - start), 1e6 * (time.process_time() - cpu) / (envs * steps))
    out["procs_bound"] = (out["loop"][1] / critical, critical)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="two_arm/reach", help="domain/task")
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--steps", type=int, default=1000, help="vector steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--grip", choices=GRIPS, default="hand", help="the tasks' grip kind (default: hand)")
    args = parser.parse_args(argv)
    domain, _, task = args.task.partition("/")
    if (domain, task) not in suite.ALL_TASKS:
        print(f"bench_vector: error: --task: {args.task!r} is not a task (domain/task)", file=sys.stderr)
        return 2
    for name in ("envs", "threads", "processes", "steps", "rounds"):
        if getattr(args, name) < 1:
            print(f"bench_vector: error: --{name}: {getattr(args, name)} must be positive", file=sys.stderr)
            return 2
    load = os.getloadavg()[0]
    rounds = [rates(domain, task, envs=args.envs, threads=args.threads, processes=args.processes, steps=args.steps,
                    grip=args.grip) for _ in range(args.rounds)]
    best = {name: max(r[name] for r in rounds) for name in WAYS}
    print(f"{args.task} x {args.envs}, {args.grip} grips, {args.processes} processes / {args.threads} threads, "
          f"{args.steps} steps, best of {args.rounds} rounds")
    print(f"{'way':8} {'env steps/s':>11} {'/ loop':>7} {'CPU us/step':>11}   (every round's env steps/s)")
    for name in WAYS:
        print(f"{name:8} {best[name][0]:>11.0f} {best[name][0] / best['loop'][0]:>6.2f}x {best[name][1]:>11.0f}   "
              + " ".join(f"{r[name][0]:.0f}" for r in rounds))
    print("procs' CPU bound on free cores (loop CPU / the busiest process's, per env step): "
          + " ".join(f"{r['procs_bound'][0]:.2f}x ({r['procs_bound'][1]:.0f} us)" for r in rounds))
    print(f"(load average {load:.1f} before, {os.getloadavg()[0]:.1f} after, on {os.cpu_count()} cores, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
