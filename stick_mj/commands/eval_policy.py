"""Quality of the neck policies on held-out seeded hand goals, against baselines (``stick-mj eval-policy``).

:func:`evaluate_kinematic` plays each network's neck goals in the training episode itself
(:mod:`stick_mj.analysis.neck_episodes`: start pose, NPRS, ``ticks`` ticks of nprs-gd) on
``episodes`` goals of a seed no training uses, success being the hand within the reach tolerance
at some tick, over all goals and over those the arms can reach; the baselines are the best fixed
neck offset (tuned on a separate set, seed + 1) and the planner's heuristic
:func:`~stick_mj.planning.neck_goals.default_neck_goal`. :func:`evaluate_physics` climbs the first
``goals`` of them as one-move routes on the physics backend with nprs-gd, success being the grab
within ``budget`` ticks (goals across the pivot skipped: they test matching). How the episodes,
the right-holding routes and the baselines are built, and the results: docs/policy.md, "Quality".
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from stick_mj.analysis.neck_episodes import EpisodeConfig, NeckEvaluator, Outcome
from stick_mj.planning.neck_goals import NeckGoal, default_neck_goal
from stick_mj.planning.neck_policy import NeckPolicy, default_policy, fixed_offset_source, neck_goal_source
from stick_mj.world.agents import Agent, load_agent
from stick_mj.world.routes import Route

OFFSETS = list(itertools.product([0.0, 0.1, 0.2, 0.3], [-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]))
"""The fixed-offset grid the kinematic baseline is tuned on (left-holding, m)."""
SOURCES = ("policy", "heuristic", "offset")

Print = Callable[[str], None]


def _summary(name: str, out: Outcome, reachable: np.ndarray) -> str:
    median = np.median(out.first_reach[out.reached]) if out.reached.any() else float("nan")
    return (f"  {name:<28} reached {100 * out.reached.mean():5.1f}% of all goals, "
            f"{100 * out.reached[reachable].mean():5.1f}% of reachable ones; "
            f"median ticks {median:.0f}; mean reward {out.reward.mean():7.1f}")


def _best_offset(ev: NeckEvaluator, holding: str, seed: int) -> tuple[float, float]:
    """The offset of :data:`OFFSETS` that reaches most of 200 tuning goals (seed + 1)."""
    tune_goals, tune_q0 = ev.sample(200, np.random.default_rng(seed + 1))
    best = None
    for off in OFFSETS:
        neck = fixed_offset_source(off)(np.zeros(2), tune_goals, holding)
        rate = ev.rollout(neck, tune_goals, tune_q0, np.random.default_rng([seed + 1, 1])).reached.mean()
        if best is None or rate > best[0]:
            best = (rate, off)
    return best[1]


def evaluate_kinematic(policy: NeckPolicy, agent: Agent, *, episodes: int, seed: int, ticks: int,
                       out: Print = print) -> None:
    """The network against the tuned fixed offset and the planner's heuristic (module docstring)."""
    policy.check_agent(agent)
    ev = NeckEvaluator(agent, policy.holding, policy.activation, EpisodeConfig(ticks=ticks))
    goals, q0 = ev.sample(episodes, np.random.default_rng(seed))
    reachable = np.linalg.norm(goals, axis=1) < ev.total_length - ev.config.slack
    pivot = np.zeros(2)
    out(f"{policy.holding}-holding network ({policy.activation}, training score {policy.score:.1f}): "
        f"{episodes} held-out goals (seed {seed}), {100 * reachable.mean():.1f}% reachable")
    trained = ev.rollout(policy(pivot, goals), goals, q0, np.random.default_rng([seed, 1]))
    out(_summary("trained policy", trained, reachable))
    best = _best_offset(ev, policy.holding, seed)
    neck = fixed_offset_source(best)(pivot, goals, policy.holding)
    baseline = ev.rollout(neck, goals, q0, np.random.default_rng([seed, 1]))
    side = 1 if policy.holding == "left" else -1
    out(_summary(f"fixed offset ({side * best[0]:+.1f}, {best[1]:+.1f}) m", baseline, reachable))
    heuristic = ev.rollout(default_neck_goal(agent)(pivot, goals, side), goals, q0, np.random.default_rng([seed, 1]))
    out(_summary("planner heuristic", heuristic, reachable))


def _probe_route(side: str, goal: tuple[float, float]) -> Route:
    """The route of one physics probe (docs/policy.md, "Quality": the right-holding probe's two moves)."""
    if side == "left":
        return Route("probe", {"pivot": (0.0, 0.0), "goal": goal}, {"left_hand": "pivot"}, ("goal",))
    return Route("probe", {"first": (-0.3, 0.0), "pivot": (0.0, 0.0), "goal": goal},
                 {"left_hand": "first"}, ("pivot", "goal"))


def _probe_source(agent: Agent, side: str, goals: np.ndarray, source: NeckGoal, budget: int
                  ) -> tuple[list[bool], list[int], int]:
    """Climb every goal with one neck-goal source: ``(reached per move, ticks of reached moves, skipped)``."""
    from stick_mj.climbers.follower import FollowOptions
    from stick_mj.climbers.loop import Callback
    from stick_mj.commands.climb import climb

    reached, ticks, skipped = [], [], 0
    for i, g in enumerate(goals):
        route = _probe_route(side, (float(g[0]), float(g[1])))
        record = []
        climb(agent, route, backend="physics", seed=i, observers=[Callback(lambda f, r=record: r.append(f.record))],
              follow_options=FollowOptions(move_budget=budget, neck_goal=source))
        if len(record[-1].moves) < len(route.sequence):
            skipped += 1  # the preparatory move failed: the goal move never started
            continue
        last = record[-1].moves[-1]
        reached.append(bool(last.reached))
        if last.reached:
            ticks.append(last.ticks)
    return reached, ticks, skipped


def evaluate_physics(goals: int, *, seed: int, budget: int, offset: tuple[float, float],
                     sources: Sequence[str] = SOURCES, out: Print = print) -> None:
    """One physics reach per held-out goal and side, per neck-goal source (module docstring)."""
    agent = load_agent("two_arm")
    every = {"policy": ("trained policy", lambda: neck_goal_source(agent=agent)),
             "heuristic": ("planner heuristic", lambda: default_neck_goal(agent)),
             "offset": (f"fixed offset {tuple(offset)}", lambda: fixed_offset_source(tuple(offset)))}
    chosen = {every[k][0]: every[k][1]() for k in sources}
    for side in ("left", "right"):
        ev = NeckEvaluator(agent, side, default_policy(side).activation)
        drawn, _ = ev.sample(goals, np.random.default_rng(seed))
        sign = 1 if side == "left" else -1
        keep = sign * drawn[:, 0] >= ev.config.slack
        out(f"{side}-holding: {keep.sum()} of {goals} held-out goals ({(~keep).sum()} across the pivot skipped)")
        for name, source in chosen.items():
            start = time.perf_counter()
            reached, ticks, skipped = _probe_source(agent, side, drawn[keep], source, budget)
            out(f"  {name:<26} reached {100 * np.mean(reached):5.1f}%  median ticks "
                f"{np.median(ticks) if ticks else float('nan'):.0f}  of {len(reached)} moves"
                f"{f' ({skipped} failed to reach the pivot hold first)' if skipped else ''}"
                f"  ({time.perf_counter() - start:.0f} s)")


def evaluate_weights(paths: Sequence[Path], agent: str, *, episodes: int, seed: int, ticks: int,
                     out: Print = print) -> None:
    """:func:`evaluate_kinematic` for each weights file (all of them read and checked first)."""
    body = load_agent(agent)
    policies = [NeckPolicy.load(path) for path in paths]
    for policy in policies:
        policy.check_agent(body)
    for policy in policies:
        evaluate_kinematic(policy, body, episodes=episodes, seed=seed, ticks=ticks, out=out)
