"""Environment speed of the task suite against its MuJoCo bound.

    nice -n 10 .venv/bin/python scripts/bench_suite.py [--tasks chain4/reach two_arm/reach] [--steps 10000]
        [--phases] [--bound-first] [--grip weld|pin|hand] [--clock wall|cpu]

For each task a uniform random policy steps the environment; interleaved call by call, the
*same-state* bound runs the step's ``n_sub_steps`` ``mj_step`` s on a shadow copy of the
environment's MjData with the step's actuator targets (the physics the environment cannot
avoid), and the *idle copy* steps a copy made before the first reset with zero targets (the
figure used before). Medians of calls timed one by one, on one core. An RL loop's step counts
its share of the resets (one per episode), and so does the bound: a reset's own physics
(``mj_resetData``, the reset state written, ``mj_forward``) on the shadow. env / bound is the share
of MuJoCo's speed the loop keeps (target >= 80% of the same-state bound), step / bound the same
without the resets on either side; ``ep steps`` the random policy's mean episode. ``--phases``
times the calls of ``control.Environment.step`` one by one. ``--clock cpu`` times every call by
the thread's CPU time instead of the wall clock: on a host other sessions load, a call the
scheduler preempts keeps its own time (both sides pay the caches the others share). The call
order, ``--bound-first`` and the figures: docs/rl.md, "Env speed".
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from stick_mj.world.grips import GRIPS  # noqa: E402
from tasks import suite  # noqa: E402

CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def bench(domain: str, task: str, steps: int, bound_first: bool = False, grip: str = "weld",
          clock: str = "wall") -> dict[str, np.ndarray]:
    """Seconds of every call (``step``, ``reset``, ``bound``: same state, ``idle``: idle copy) and
    the constraint rows of the environment's and the idle copy's states (``nefc``, ``idle_nefc``);
    ``bound_first``: the same-state bound is timed before the environment's step; ``grip``: the
    tasks' grip kind (a limited one runs the breaking rule after every physics step); ``clock``:
    of :data:`CLOCKS`."""
    env = suite.load(domain, task, task_kwargs={"random": 0, "grip": grip})
    spec = env.action_spec()
    actions = np.random.RandomState(0).uniform(spec.minimum, spec.maximum, (steps, *spec.shape)).astype(spec.dtype)
    physics = env.physics
    n_sub_steps = round(env.control_timestep() / physics.timestep())
    idle = physics.copy()  # the figure used before: the same model, stepped by MuJoCo alone
    m, d, di = physics.model.ptr, physics.data.ptr, idle.data.ptr
    idle.set_control(np.zeros(m.nu))
    shadow = mujoco.MjData(m)
    out = {name: [] for name in ("step", "reset", "bound", "reset_bound", "idle", "nefc", "idle_nefc", "episode")}
    clock = CLOCKS[clock]
    time_step = env.reset()
    steps = 0
    for action in actions:
        if time_step.last():
            out["episode"].append(steps)
            start = clock()
            time_step = env.reset()
            out["reset"].append(clock() - start)
            steps = 0
            start = clock()  # what MuJoCo itself does for a reset to that state
            mujoco.mj_resetData(m, shadow)
            shadow.qpos[:], shadow.qvel[:], shadow.ctrl[:] = d.qpos, d.qvel, d.ctrl
            shadow.eq_active[:] = d.eq_active
            mujoco.mj_forward(m, shadow)
            out["reset_bound"].append(clock() - start)
            continue
        steps += 1
        mujoco.mj_copyData(shadow, m, d)
        shadow.ctrl[:] = physics.action_to_ctrl(action)
        if bound_first:
            start = clock()
            mujoco.mj_step(m, shadow, n_sub_steps)
            out["bound"].append(clock() - start)
        start = clock()
        time_step = env.step(action)
        out["step"].append(clock() - start)
        if not bound_first:
            start = clock()
            mujoco.mj_step(m, shadow, n_sub_steps)
            out["bound"].append(clock() - start)
        start = clock()
        mujoco.mj_step(m, di, n_sub_steps)
        out["idle"].append(clock() - start)
        out["nefc"].append(d.nefc)
        out["idle_nefc"].append(di.nefc)
    return {k: np.array(v) for k, v in out.items()}


PHASES = ("before_step", "physics.step", "after_step", "get_reward", "get_observation", "get_termination")


def phases(domain: str, task: str, steps: int, grip: str = "weld", clock: str = "wall") -> dict[str, float]:
    """Median seconds of each call of a control step (``PHASES``), made in ``control.Environment.step``'s order."""
    env = suite.load(domain, task, task_kwargs={"random": 0, "grip": grip})
    spec = env.action_spec()
    actions = np.random.RandomState(0).uniform(spec.minimum, spec.maximum, (steps, *spec.shape)).astype(spec.dtype)
    physics, climb = env.physics, env.task
    n_sub_steps = round(env.control_timestep() / physics.timestep())
    calls = (lambda a: climb.before_step(a, physics), lambda a: physics.step(n_sub_steps),
             lambda a: climb.after_step(physics), lambda a: climb.get_reward(physics),
             lambda a: climb.get_observation(physics), lambda a: climb.get_termination(physics))
    times = np.empty((steps, len(calls)))
    clock = CLOCKS[clock]
    env.reset()
    for k, action in enumerate(actions):
        for j, call in enumerate(calls):
            start = clock()
            result = call(action)
            times[k, j] = clock() - start
        if result is not None:  # the episode ended (a fall or the finish)
            env.reset()
    return dict(zip(PHASES, np.median(times, axis=0).tolist(), strict=True))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["chain4/reach", "two_arm/reach", "four_limb/reach",
                                                       "two_arm/standard_route"], help="domain/task pairs")
    parser.add_argument("--steps", type=int, default=10_000, help="random-policy steps per task")
    parser.add_argument("--phases", action="store_true", help="also time each call of a step (medians, us)")
    parser.add_argument("--bound-first", action="store_true", help="time the same-state bound before the env's step")
    parser.add_argument("--grip", choices=GRIPS, default="weld", help="the tasks' grip kind (default: weld)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                        help="time calls by the wall clock or the thread's CPU time (default: wall)")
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
    print(f"{'task':24} {'env steps/s':>11} {'bound':>7} {'env/bound':>9} {'step/bound':>10} {'p10 env':>8} "
          f"{'p10 bound':>9} {'idle bound':>10} {'env/idle':>8} {'nefc':>5} {'idle nefc':>9} {'ep steps':>8} "
          f"{'reset ms':>8} {'its bound':>9}")
    for domain, task in pairs:
        t = bench(domain, task, args.steps, args.bound_first, args.grip, args.clock)
        # an RL loop's rate: a step plus its share of the resets (one per episode); the bound's too
        share = len(t["reset"]) / len(t["step"])
        reset, reset_bound = (float(np.median(t[k])) if len(t[k]) else 0.0 for k in ("reset", "reset_bound"))
        step, bound_step = np.median(t["step"]), np.median(t["bound"])
        env_rate, bound = 1 / (step + share * reset), 1 / (bound_step + share * reset_bound)
        idle = 1 / np.median(t["idle"])
        p10_env, p10_bound = 1 / np.percentile(t["step"], 10), 1 / np.percentile(t["bound"], 10)
        episode = np.mean(t["episode"]) if len(t["episode"]) else float(len(t["step"]))
        print(f"{domain + '/' + task:24} {env_rate:>11.0f} {bound:>7.0f} {env_rate / bound:>9.0%} "
              f"{bound_step / step:>10.0%} {p10_env:>8.0f} {p10_bound:>9.0f} {idle:>10.0f} {env_rate / idle:>8.0%} "
              f"{t['nefc'].mean():>5.1f} {t['idle_nefc'].mean():>9.1f} {episode:>8.1f} {1e3 * reset:>8.2f} "
              f"{1e3 * reset_bound:>9.3f}")
    order = "before" if args.bound_first else "after"
    print(f"({args.grip} grips; medians of {args.steps} calls each, timed one by one by {args.clock} time; "
          f"bound: the same state's mj_steps, timed {order} "
          f"the env's step; p10: the fastest tenth; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")
    if args.phases:
        print(f"\n{'task (us per call)':24} " + " ".join(f"{name:>15}" for name in PHASES))
        for domain, task in pairs:
            split = phases(domain, task, args.steps, args.grip, args.clock)
            print(f"{domain + '/' + task:24} " + " ".join(f"{1e6 * split[name]:>15.1f}" for name in PHASES))
    return 0


if __name__ == "__main__":
    sys.exit(main())
