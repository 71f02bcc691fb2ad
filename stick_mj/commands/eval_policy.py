"""Quality of the neck policies on held-out seeded hand goals, against baselines (``stick-mj eval-policy``).

**Kinematic** (:func:`evaluate_kinematic`): for each network, ``episodes`` hand goals drawn
uniformly in its side's training region and start poses (seed ``seed``, which no training
uses: training draws from the seed sequences ``(seed, 0..4, ...)``), the network's neck
goals, the planner's NPRS and ``ticks`` ticks of nprs-gd, exactly as in training
(:mod:`stick_mj.analysis.neck_episodes`). Success is the hand coming within the reach tolerance
(0.01 m) at some tick, which is when the route follower would switch. It is reported over
all goals and over the goals the arms can reach at all (``|goal - pivot| < L - slack``; the
region's corners lie beyond ``L``). Baselines: the neck goal at a fixed offset from the
pivot (mirrored for the right hand), the best offset of a grid chosen on a separate tuning
set of goals (seed + 1); and the planner's geometric heuristic
:func:`~stick_mj.planning.neck_goals.default_neck_goal` (the apex of the isosceles triangle of side
0.3 m under the pivot-goal line), the route follower's default.

**Physics** (:func:`evaluate_physics`): for each side, the first ``goals`` held-out goals
(same seed) become routes ending at a goal hold reached from a pivot hold at (0, 0).
Left-holding: the left hand starts on the pivot hold and the right hand reaches the goal.
Right-holding: the physics backend starts every climb holding with the left hand, so the
left hand starts on a hold at (-0.3, 0), the right hand first grabs the pivot hold (a
left-holding move) and then the left hand reaches the goal with the right hand holding;
only that second move is scored. Each is climbed by :func:`stick_mj.commands.climb.climb` on the
physics backend with the nprs-gd controller, the neck goal coming from the trained network,
from the planner's heuristic or from a fixed offset. Goals across the pivot (``side * x <
slack``) would make the follower match hands first, which tests matching rather than the
neck goal: they are skipped and counted. Success is the hand grabbing the goal hold within
``budget`` ticks.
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
    """The route of one physics probe (module docstring)."""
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
