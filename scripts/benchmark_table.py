"""The benchmark's baseline table (docs/rl.md): methods scored on the same test levels.

    .venv/bin/python scripts/benchmark_table.py two_arm/reach [chain4/holds5 ...] [--episodes 100]
        [--policy runs/x/policy.safetensors ...] [--grip hand] [--physics nominal|random]

Each task (``domain/task`` of :data:`tasks.benchmark.TASKS`) is played on test levels
``0 .. episodes - 1`` (:func:`tasks.benchmark.score`: level ``2^31 + k``, seed ``k``) by the
scripted climber of its domain (``tasks.scripted.scripted_policy``: the planner, nprs-gd with
the mink local phase, for chain4 and two_arm; the stance climber for four_limb; seed 0) and
by every ``--policy`` of that domain and task. One markdown row per method: the
episodes finished, holds reached per episode (mean, and how many episodes reached at least 5),
the median steps of the finished episodes and the wall time.

``--reach-bound`` adds, for each ``reach`` task of a two-effector domain, the quasi-static bound of
the same levels: how many of their moves :mod:`stick_mj.analysis.reach` calls doable at rest
(hanging, the COM not above the pivot), by a rigid swing, by one with the wrist's work (up to the
grip's moment limit), only inverted or mantled, or not at all under the level's grip limits
(:meth:`~stick_mj.analysis.reach.MoveReach.verdict`; the least loads by SLSQP from 8 seeded
starts per level). No quasi-static motion reaches a hold whose least
moment at rest is over the grip's limit, so ``rest + mantle + inverted`` bounds what a quasi-static
climber can finish, as far as the search sees (a local least moment: a pose it missed would add a
level); the others need momentum.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from stick_mj.analysis.reach import MoveReach  # noqa: E402
from stick_mj.infra.exceptions import StickMjError  # noqa: E402
from stick_mj.infra.io_policy import int_flag  # noqa: E402
from stick_mj.planning.grip_bounds import least_fold, least_load  # noqa: E402
from stick_mj.world.grips import GRIPS  # noqa: E402
from tasks import benchmark  # noqa: E402
from tasks.learned import LearnedPolicy  # noqa: E402
from tasks.scripted import scripted_policy  # noqa: E402


def row(name: str, rows: list[dict], seconds: float) -> str:
    finished = sum(r["finished"] for r in rows)
    holds = [r["holds"] for r in rows]
    steps = [r["steps"] for r in rows if r["finished"]]
    median = f"{np.median(steps):.0f}" if steps else "-"
    return (f"| {name} | {len(rows)} | **{finished} / {len(rows)}** | {np.mean(holds):.2f} | "
            f"{sum(h >= 5 for h in holds)} | {median} | {seconds:.0f} s |")


VERDICTS = ("rest", "swing", "wrist swing", "mantle", "inverted", "no")


def reach_bound(domain: str, episodes: int, grip: str, physics) -> dict[str, int]:
    """How many of test levels ``0 .. episodes - 1`` of ``domain``'s reach have each verdict (module docstring)."""
    verdicts: dict[str, int] = {}
    folds: dict[str, float] = {}
    for k in range(episodes):
        env = benchmark.load(domain, "reach", split="test", random=k, level=benchmark.scored_level(k), grip=grip,
                             physics=physics)
        env.reset()
        p = env.physics
        rooting, (_, pivot), free = p.rooting(), p.planner_pose(), p.free_effector()
        weight = float(p.model.body_subtreemass[1] * np.linalg.norm(p.model.opt.gravity))  # the level's m g
        if rooting.pivot not in folds:
            folds[rooting.pivot] = least_fold(rooting, np.random.default_rng([0, 1 << 20]), 8)  # m
        limits = p.scene.grip_limits
        moment, force, hanging, wrist_force = least_load(
            rooting, rooting.effector_vertex[free], goal=p.goal_position() - pivot, weight=weight,
            rng=np.random.default_rng([0, k]), starts=8, wrist=float(limits.torque))
        move = MoveReach(0, free, "", p.goal, 0.0, moment, force, hanging, weight * folds[rooting.pivot], weight,
                         wrist_force, float(limits.torque))
        verdict = move.verdict(limits)
        verdicts[verdict] = verdicts.get(verdict, 0) + 1
    return verdicts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", nargs="+", help="domain/task of the benchmark")
    parser.add_argument("--episodes", type=int_flag(1, 100_000), default=100, help="test levels scored")
    parser.add_argument("--policy", action="append", default=[], help="a policy file of train.ppo --benchmark")
    parser.add_argument("--grip", choices=GRIPS, default="hand")
    parser.add_argument("--physics", choices=("nominal", "random"), default="nominal")
    parser.add_argument("--actions", choices=benchmark.ACTIONS, default="absolute",
                        help="the scripted climber's actions (a policy plays with those it was trained with)")
    parser.add_argument("--no-scripted", action="store_true", help="only the policies")
    parser.add_argument("--reach-bound", action="store_true",
                        help="also the quasi-static bound of chain4's and two_arm's reach (module docstring)")
    args = parser.parse_args(argv)
    if args.reach_bound and args.grip == "weld":
        print(f"benchmark_table: error: --grip: {args.grip!r}: a weld has no limits, --reach-bound needs pin or hand",
              file=sys.stderr)
        return 2
    physics = benchmark.PhysicsRanges() if args.physics == "random" else None
    try:
        policies = [(p, LearnedPolicy.load(p)) for p in args.policy]
        print("| method | episodes | finished | holds (mean) | episodes >= 5 holds | median steps | time |")
        print("|---|---|---|---|---|---|---|")
        for name in args.tasks:
            domain, _, task = name.partition("/")
            methods = [] if args.no_scripted else [(f"scripted ({args.actions} actions)", args.actions,
                                                    lambda env: scripted_policy(env, seed=0))]
            mine = [(p, pol) for p, pol in policies if (pol.domain, pol.task) == (domain, task)]
            methods += [(p, pol.info["args"].get("actions", "absolute"), lambda env, pol=pol: pol) for p, pol in mine]
            for label, actions, make in methods:
                start = time.perf_counter()
                rows = benchmark.score(make, domain, task, episodes=args.episodes, grip=args.grip, physics=physics,
                                       actions=actions)
                print(row(f"{name} {label}", rows, time.perf_counter() - start), flush=True)
            if args.reach_bound and task == "reach" and domain != "four_limb":
                start = time.perf_counter()
                counts = reach_bound(domain, args.episodes, args.grip, physics)
                named = ", ".join(f"{v} {counts.get(v, 0)}" for v in VERDICTS)
                static = sum(counts.get(v, 0) for v in ("rest", "mantle", "inverted"))
                print(f"| {name} quasi-static bound ({named}) | {args.episodes} | **<= {static} / "
                      f"{args.episodes}** at rest | - | - | - | {time.perf_counter() - start:.0f} s |", flush=True)
    except StickMjError as exc:
        print(f"benchmark_table: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
