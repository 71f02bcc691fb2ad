"""Quality of the neck policies on held-out seeded hand goals, against a fixed-offset baseline.

    .venv/bin/python scripts/eval_neck_policy.py                   # the shipped weights, both sides
    .venv/bin/python scripts/eval_neck_policy.py --weights runs/left/left.safetensors

For each network: ``--episodes`` hand goals drawn uniformly in its side's training region
and start poses (seed ``--seed``, which no training uses: training draws from the seed
sequences ``(seed, 0..4, ...)``), the network's neck goals, the planner's NPRS and
``--ticks`` ticks of nprs-gd, exactly as in training (:mod:`stick_mj.neck_episodes`).
Success is the hand coming within the reach tolerance (0.01 m) at some tick, which is when
the route follower would switch. It is reported over all goals and over the goals the arms
can reach at all (``|goal - pivot| < L - slack``; the region's corners lie beyond ``L``).

Baselines: the neck goal at a fixed offset from the pivot (mirrored for the right hand), the
best offset of a grid chosen on a separate tuning set of goals (seed + 1); and the planner's
geometric heuristic :func:`stick_mj.planner.default_neck_goal` (the apex of the isosceles
triangle of side 0.3 m under the pivot-goal line), the route follower's default.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import itertools  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from stick_mj.agents import load_agent  # noqa: E402
from stick_mj.neck_episodes import EpisodeConfig, NeckEvaluator, Outcome  # noqa: E402
from stick_mj.neck_goals import default_neck_goal  # noqa: E402
from stick_mj.policy import POLICIES_DIR, NeckPolicy, fixed_offset_source  # noqa: E402

OFFSETS = list(itertools.product([0.0, 0.1, 0.2, 0.3], [-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]))


def summary(name: str, out: Outcome, reachable: np.ndarray) -> str:
    return (f"  {name:<28} reached {100 * out.reached.mean():5.1f}% of all goals, "
            f"{100 * out.reached[reachable].mean():5.1f}% of reachable ones; "
            f"median ticks {np.median(out.first_reach[out.reached]) if out.reached.any() else float('nan'):.0f}; "
            f"mean reward {out.reward.mean():7.1f}")


def evaluate(policy: NeckPolicy, agent_name: str, episodes: int, seed: int, ticks: int) -> None:
    agent = load_agent(agent_name)
    policy.check_agent(agent)
    ev = NeckEvaluator(agent, policy.holding, policy.activation, EpisodeConfig(ticks=ticks))
    goals, q0 = ev.sample(episodes, np.random.default_rng(seed))
    reachable = np.linalg.norm(goals, axis=1) < ev.total_length - ev.config.slack
    pivot = np.zeros(2)
    print(f"{policy.holding}-holding network ({policy.activation}, training score {policy.score:.1f}): "
          f"{episodes} held-out goals (seed {seed}), {100 * reachable.mean():.1f}% reachable")
    trained = ev.rollout(policy(pivot, goals), goals, q0, np.random.default_rng([seed, 1]))
    print(summary("trained policy", trained, reachable))

    tune_goals, tune_q0 = ev.sample(200, np.random.default_rng(seed + 1))
    best = None
    for off in OFFSETS:
        neck = fixed_offset_source(off)(pivot, tune_goals, policy.holding)
        rate = ev.rollout(neck, tune_goals, tune_q0, np.random.default_rng([seed + 1, 1])).reached.mean()
        if best is None or rate > best[0]:
            best = (rate, off)
    neck = fixed_offset_source(best[1])(pivot, goals, policy.holding)
    baseline = ev.rollout(neck, goals, q0, np.random.default_rng([seed, 1]))
    side = 1 if policy.holding == "left" else -1
    print(summary(f"fixed offset ({side * best[1][0]:+.1f}, {best[1][1]:+.1f}) m", baseline, reachable))
    heuristic = ev.rollout(default_neck_goal(agent)(pivot, goals, side), goals, q0, np.random.default_rng([seed, 1]))
    print(summary("planner heuristic", heuristic, reachable))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--weights", type=Path, nargs="*",
                        default=[POLICIES_DIR / "left.safetensors", POLICIES_DIR / "right.safetensors"])
    parser.add_argument("--agent", default="two_arm")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--ticks", type=int, default=200)
    opts = parser.parse_args()
    for path in opts.weights:
        evaluate(NeckPolicy.load(path), opts.agent, opts.episodes, opts.seed, opts.ticks)
    return 0


if __name__ == "__main__":
    sys.exit(main())
