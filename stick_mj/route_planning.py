"""Route planning on a wall of holds (``stick-mj plan-route``) and random walls (``random-wall``).

A *wall* is a route file without a sequence: holds and a start. The planner finds how to
climb from the start to a finish hold by graph search:

- **figures with feet** (the humanoid): nodes are stances with every limb on a hold; an
  edge moves one limb to another hold. An edge exists when the stance planner's global
  phase (:class:`~stick_mj.stance_climb.StancePlanner`, ``samples`` torso poses) finds a pose
  of the new stance, with the COM over the three other limbs, that those limbs hold within
  ``load_margin`` of the grip force (the statics LP), and a pose of the old stance that
  balances on them too: the two poses a move of the stance climber goes through. Its cost
  is the move's length plus ``load_cost`` times the LP's hand-force share plus ``move_cost``;
  moves longer than ``max_move`` are not tried (the quasi-static climber's comfortable step).
  Goal: a hand on the finish hold.
- **two-effector agents** (two_arm, chain4, chain:N: the route follower's ``sequence``, the
  hands taking turns): nodes are holds; an edge joins two holds closer than ``reach_share``
  of the agent's length, cost the distance plus ``load_cost`` times its horizontal part
  (the moment a hand must hold while reaching sideways) plus ``move_cost``. Goal: the finish hold.

Search is A* with the admissible heuristic ``max(0, z_finish - z_top)`` (a move raises the
top hand at most by its own length; the extra costs are non-negative). With no path the
error names the stance (or hold) that got closest to the finish and the gap left.

Random walls (:func:`random_wall`) are drawn from a seed: a solution first (a jittered
ladder of four-limb stances for the humanoid, a zig-zag of holds for two-effector agents),
then ``distractors`` holds anywhere on the wall; the wall is kept only if the planner
solves it (else the next draw of the same seed's generator), so it is solvable by
construction and by check.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from stick_mj.agents import Agent
from stick_mj.exceptions import PlannerError, RouteError, field_error
from stick_mj.grips import default_limits
from stick_mj.routes import Route
from stick_mj.scene import effector_point
from stick_mj.stance_climb import StanceOptions, StancePlanner


@dataclass(frozen=True)
class PlanOptions:
    """Costs and limits of the graph search."""

    load_cost: float = 0.3
    move_cost: float = 0.05
    samples: int = 300
    max_move: float = 0.32
    """Longest move of one limb of a figure, m: the quasi-static stance climber's comfortable step."""
    reach_share: float = 0.7
    max_expansions: int = 4000


class NoRoute(PlannerError):
    """No stance sequence reaches the finish (the message names the closest and the gap)."""


def finish_hold(wall: Route, finish: str | None) -> str:
    """The finish hold: the given one (checked) or the wall's highest."""
    if finish is None:
        return max(wall.holds, key=lambda h: (wall.holds[h][1], h))
    if finish not in wall.holds:
        raise field_error(RouteError, "--finish", "finish", finish, f"no such hold on the wall {wall.name}")
    return finish


def _astar(start, goal, neighbours, heuristic, max_expansions: int):
    """A*: ``(path, closest)``; ``path`` None when the goal is not reached."""
    frontier = [(heuristic(start), 0.0, 0, start)]
    came: dict = {start: None}
    cost = {start: 0.0}
    closest = start
    count = 0
    expansions = 0
    while frontier and expansions < max_expansions:
        _, g, _, node = heapq.heappop(frontier)
        if g > cost[node]:
            continue
        expansions += 1
        if heuristic(node) < heuristic(closest):
            closest = node
        if goal(node):
            path = [node]
            while came[path[-1]] is not None:
                path.append(came[path[-1]])
            return path[::-1], node
        for nxt, step in neighbours(node):
            new = g + step
            if new < cost.get(nxt, math.inf):
                cost[nxt] = new
                came[nxt] = node
                count += 1
                heapq.heappush(frontier, (new + heuristic(nxt), new, count, nxt))
    return None, closest


def plan_sequence(agent: Agent, wall: Route, finish: str | None = None, start_hold: str | None = None,
                  options: PlanOptions = PlanOptions()) -> Route:
    """A two-effector agent's route (``start`` + ``sequence``) from the wall's start to ``finish``."""
    if len(agent.effectors) != 2 or agent.feet:
        raise field_error(PlannerError, agent.name, "effectors", agent.effectors, "plans sequences for two effectors")
    end = finish_hold(wall, finish)
    effector, first = next(iter(wall.start.items())) if start_hold is None else (agent.root, start_hold)
    if first not in wall.holds:
        raise field_error(RouteError, "--start-stance", "hold", first, "no such hold on the wall")
    reach = options.reach_share * agent.total_length
    pos = {h: np.array(p, dtype=float) for h, p in wall.holds.items()}
    z_end = pos[end][1]

    def neighbours(h):
        for k, p in pos.items():
            d = p - pos[h]
            dist = float(np.hypot(*d))
            if k != h and dist <= reach:
                yield k, dist + options.load_cost * abs(float(d[0])) + options.move_cost

    path, closest = _astar(first, lambda h: h == end, neighbours, lambda h: max(0.0, z_end - pos[h][1]),
                           options.max_expansions)
    if path is None:
        gap = float(np.hypot(*(pos[end] - pos[closest])))
        raise NoRoute(f"{wall.source}: no route to {end}: closest hold reached {closest}, {gap:.3f} m short "
                      f"(reach {reach:.3f} m)")
    return Route(f"{wall.name}_planned", dict(wall.holds), {effector: first}, tuple(path[1:]), source=wall.source)


def plan_stances(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None,
                 options: PlanOptions = PlanOptions(), seed: int = 0) -> Route:
    """A figure's route (``start`` + ``stances``) from the start stance to a hand on ``finish``."""
    if not agent.feet:
        raise field_error(PlannerError, agent.name, "feet", agent.feet, "plans stances for a figure with feet")
    end = finish_hold(wall, finish)
    start = dict(start or wall.start)
    effectors = agent.effectors
    if set(start) != set(effectors):
        raise field_error(RouteError, wall.source, "start", start,
                          f"a stance plan starts with every limb on a hold ({', '.join(effectors)})")
    for e, h in start.items():
        if h not in wall.holds:
            raise field_error(RouteError, "--start-stance", e, h, "no such hold on the wall")
    limits = default_limits(agent)
    planner = StancePlanner(agent, "nprs-gd", StanceOptions(samples=options.samples, torso_box=0.35, check_best=4),
                            limits.force, limits.torque)
    pos = {h: np.array(p, dtype=float) for h, p in wall.holds.items()}
    hands = agent.hands
    z_end = pos[end][1]
    arm = max(sum(c.lengths) for c in agent.chains for h in hands if h in (c.start, c.end))
    rng = np.random.default_rng(seed)

    def point(e: str, h: str) -> np.ndarray:
        return effector_point(agent, e, pos[h])

    def top(state) -> float:
        return max(pos[h][1] for e, h in zip(effectors, state, strict=True) if e in hands)

    def heuristic(state) -> float:
        return max(0.0, z_end - top(state))

    def feasible(state, e: str, h: str) -> float | None:
        held = dict(zip(effectors, state, strict=True))
        support = {k: point(k, v) for k, v in held.items() if k != e}
        holds = {k: pos[v] for k, v in held.items()}
        new = {**support, e: point(e, h)}
        centre = np.mean(list(new.values()), axis=0)
        guess = (np.array([centre[0], max(pos[held[k]][1] for k in hands if k != e) - 0.1]), -0.5 * math.pi)
        (torso, t) = planner.torso(guess, new, {}, support, holds, rng)
        if t is None or t > planner.options.load_margin:
            return None
        _, t_old = planner.torso(torso, {k: point(k, v) for k, v in held.items()}, {}, support, holds, rng)
        if t_old is None or t_old > planner.options.load_margin:
            return None
        return max(t, t_old)

    def neighbours(state):
        held = dict(zip(effectors, state, strict=True))
        feet_z = max(pos[held[f]][1] for f in agent.feet)
        hands_z = min(pos[held[k]][1] for k in hands)
        for i, e in enumerate(effectors):
            others = [point(k, v) for k, v in held.items() if k != e]
            for h, p in pos.items():
                if h == held[e] or np.hypot(*(point(e, h) - point(e, held[e]))) > options.max_move \
                        or any(np.hypot(*(point(e, h) - o)) > 2.2 * arm + 0.4 for o in others):
                    continue
                if e in hands and p[1] < feet_z + 0.3 or e in agent.feet and p[1] > hands_z - 0.3:
                    continue
                if e in agent.feet and h in (held[k] for k in agent.feet):
                    continue
                t = feasible(state, e, h)
                if t is None:
                    continue
                nxt = state[:i] + (h,) + state[i + 1:]
                length = float(np.hypot(*(point(e, h) - point(e, held[e]))))
                yield nxt, length + options.load_cost * t + options.move_cost

    first = tuple(start[e] for e in effectors)
    path, closest = _astar(first, lambda s: end in (h for e, h in zip(effectors, s, strict=True) if e in hands),
                           neighbours, heuristic, options.max_expansions)
    if path is None:
        stance = dict(zip(effectors, closest, strict=True))
        gap = float(min(np.hypot(*(pos[end] - pos[stance[k]])) for k in hands))
        raise NoRoute(f"{wall.source}: no stance sequence to {end}: furthest stance "
                      f"{', '.join(f'{k}={v}' for k, v in stance.items())}, its nearest hand {gap:.3f} m short")
    stances = tuple(dict(zip(effectors, s, strict=True)) for s in path[1:])
    sequence = tuple(b[i] for a, b in zip(path, path[1:], strict=False) for i in range(len(b)) if a[i] != b[i])
    return Route(f"{wall.name}_planned", dict(wall.holds), dict(start), sequence, source=wall.source,
                 stances=stances)


def plan_route(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None,
               options: PlanOptions = PlanOptions(), seed: int = 0) -> Route:
    """:func:`plan_stances` for figures with feet, :func:`plan_sequence` for two-effector agents."""
    if agent.feet:
        return plan_stances(agent, wall, finish, start, options, seed)
    hold = None if start is None else start.get(agent.root) or next(iter(start.values()))
    return plan_sequence(agent, wall, finish, hold, options)


def planned_route_dict(route: Route) -> dict:
    """The planned route as a route file object (``sequence`` derived from the stances if any)."""
    data = route.to_dict()
    if route.stances:
        data.pop("sequence")
    return data


LADDER_STEP = 0.15
"""Rise between the rows of a ladder wall, m (assets/routes/ladder.json's)."""
LADDER_X = 0.2
LADDER_START = {"left_hand": "L5", "right_hand": "R5", "left_foot": "L0", "right_foot": "R0"}
LADDER_ORDER = ("right_hand", "left_foot", "left_hand", "right_foot")
"""The limb order of a ladder climb: each moves one row up in turn (assets/routes/ladder.json)."""


def ladder_holds(rows: int, rng=None, jitter: tuple[float, float] = (0.04, 0.02)) -> dict[str, list[float]]:
    """Two columns ``L<k>``, ``R<k>`` at ``x = -+LADDER_X``, ``z = k LADDER_STEP`` for ``k < rows``;
    with ``rng`` (numpy ``Generator`` or ``RandomState``) each hold moved by up to ``jitter``
    (across, up), m."""
    holds: dict[str, list[float]] = {}
    for k in range(rows):
        for side, x0 in (("L", -LADDER_X), ("R", LADDER_X)):
            dx, dz = (0.0, 0.0) if rng is None else (float(rng.uniform(-jitter[0], jitter[0])),
                                                     float(rng.uniform(-jitter[1], jitter[1])))
            holds[f"{side}{k}"] = [round(x0 + dx, 4), round(k * LADDER_STEP + dz, 4)]
    return holds


def ladder_stances(moves: int) -> list[dict[str, str]]:
    """The stances of a ladder climb of ``moves`` moves from :data:`LADDER_START`: the limbs
    of :data:`LADDER_ORDER` in turn, each one row up (assets/routes/ladder.json is 12 of them)."""
    stance, out = dict(LADDER_START), []
    for k in range(moves):
        e = LADDER_ORDER[k % len(LADDER_ORDER)]
        side, row = stance[e][0], int(stance[e][1:])
        stance = {**stance, e: f"{side}{row + 1}"}
        out.append(stance)
    return out


def ladder_route(moves: int, rng=None, name: str | None = None) -> Route:
    """A ladder wall climbed by :func:`ladder_stances` (holds jittered with ``rng``, else straight)."""
    stances = ladder_stances(moves)
    rows = 1 + max(int(h[1:]) for st in stances for h in st.values()) if stances else 6
    sequence = tuple(b[e] for a, b in zip([LADDER_START, *stances], stances, strict=False) for e in b if a[e] != b[e])
    return Route(name or f"ladder{moves}", {h: tuple(p) for h, p in ladder_holds(rows, rng).items()},
                 dict(LADDER_START), sequence, source=f"<ladder of {moves} moves>", stances=tuple(stances))


def random_wall(agent: Agent, seed: int, height: float, distractors: int = 6, attempts: int = 20,
                options: PlanOptions = PlanOptions()) -> tuple[Route, Route]:
    """A random wall of holds ``height`` m tall with a solution, and the planner's route on it."""
    if not 0.5 <= height <= 20.0:
        raise field_error(RouteError, "--height", "height", height, "must be 0.5-20 m")
    rng = np.random.default_rng(seed)
    for _ in range(attempts):
        holds: dict[str, list[float]] = {}
        if agent.feet:
            holds = ladder_holds(max(6, int(round(height / LADDER_STEP)) + 1), rng)
            start = dict(LADDER_START)
            lo_x, hi_x = -0.5, 0.5
        else:
            x, z = 0.0, 0.0
            holds["h0"] = [0.0, 0.0]
            k = 0
            while z < height:
                k += 1
                x = float(np.clip(x + rng.choice([-1, 1]) * rng.uniform(0.15, 0.35), -0.6, 0.6))
                z += float(rng.uniform(0.15, 0.35))
                holds[f"h{k}"] = [round(x, 4), round(z, 4)]
            start = {agent.root: "h0"}
            lo_x, hi_x = -0.8, 0.8
        top = max(p[1] for p in holds.values())
        for k in range(distractors):
            holds[f"x{k}"] = [round(float(rng.uniform(lo_x, hi_x)), 4), round(float(rng.uniform(0.1, top - 0.1)), 4)]
        wall = Route(f"wall{seed}", {h: tuple(p) for h, p in holds.items()}, start, (), source=f"<wall {seed}>")
        try:
            return wall, plan_route(agent, wall, None, None, options, seed)
        except NoRoute:
            continue
    raise field_error(PlannerError, "random-wall", "seed", seed, f"no solvable wall in {attempts} draws")
