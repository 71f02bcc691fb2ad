"""Route planning on a wall of holds (``stick-mj plan-route``) and random walls (``random-wall``).

A *wall* is a route file without a sequence: holds and a start. The planner finds how to
climb from the start to a finish hold by graph search (:func:`astar`, documented below):

- **figures with feet** (the humanoid): a node is a stance with every limb on a hold (a tuple
  of hold ids in ``agent.effectors`` order); an edge moves one limb to another hold. Its cost
  is the move's length plus ``load_cost`` times the statics LP's hand-force share plus
  ``move_cost``. Goal: a hand on the finish hold.
- **two-effector agents** (two_arm, chain4, chain:N: the route follower's ``sequence``, the
  hands taking turns): a node is a hold; an edge joins two holds closer than ``reach_share``
  of the agent's length, cost the distance plus ``load_cost`` times its horizontal part
  (the moment a hand must hold while reaching sideways) plus ``move_cost``. Goal: the finish hold.

**The edge test of a figure** has two parts. Cheap, when a node's edges are listed: the moving
limb goes at most ``max_move`` (the quasi-static climber's comfortable step) to a hold no limb
of the stance's other side holds (a foot not onto the other foot's hold), hands stay 0.3 m
above the feet and feet 0.3 m below the hands, and every pair of limbs stays within the
length of the tree path between them (the figure cannot be longer than its links). Expensive,
*lazily*: only when the search takes an edge off its frontier (lazy weighted A*: most listed
edges never are), the stance planner's global phase (:class:`~stick_mj.climbers.stance.StancePlanner`,
``samples`` torso poses) must find the two poses a move of the stance climber goes through:
the **balance** pose of the old stance with the COM over the three other limbs (once per
stance and limb, whatever the new hold) and the **reach** pose of the new stance, each
within the figure's joint ranges and angle limits, every held limb at most ``reach_share_limb``
of its length from its junction, and held by those three limbs with no hand above
``load_margin`` of the grip force (the statics LP). An edge that fails is dropped; the
node may still be reached through another.

**Heuristic** (admissible: it never exceeds the cost left): a hand ``k`` must travel to the
finish, at least its straight distance ``d_k``, and every other limb ``j`` must end within
the tree path length ``R_jk`` of that hand, so it travels at least ``max(0, |p_j - p_F| -
R_jk)``; each limb needs at least ``ceil(distance / max_move)`` moves of ``move_cost``. The
heuristic is the least over the hands of the sum. Two-effector agents keep
``max(0, z_finish - z)``. The search orders its frontier by ``g + weight h`` (``weight`` 1 is
A*, which returns a cheapest route; a figure's default ``weight`` of 1.5 returns a route at most
1.5 times the cheapest and expands far fewer stances).

**Bounds**: a search stops after ``max_expansions`` nodes or ``max_seconds`` of wall time with
a one-line :class:`SearchLimit` naming both; before any search, a finish no chain of holds at
most ``max_move`` apart (a hand's moves) joins to the start's hands is refused at once
(:class:`NoRoute`); a search that runs out of nodes names the node that got closest to the
finish and the gap left. ``progress`` callbacks get the search's figures twice a second.

Random walls (:func:`random_wall`) are drawn from a seed. For a figure with feet
(:func:`climbing_wall`): irregular holds, ``density`` per square metre at least ``spacing``
apart over the wall's width, with ``gaps`` blank discs; the start stance on the lowest holds
(the feet on the floor's band, the hands a standing reach above them); the wall is kept only
if the planner finds a route to the highest hold within its bounds (else the seed's generator
draws again). For two-effector agents a zig-zag of holds and ``distractors`` holds anywhere,
kept as for figures.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass, replace

import numpy as np

from stick_mj.infra.exceptions import PlannerError, RouteError, field_error
from stick_mj.infra.io_policy import check_number
from stick_mj.planning.stance_planner import StanceOptions, StancePlanner
from stick_mj.simulation.scene import effector_point
from stick_mj.world.agents import Agent
from stick_mj.world.grips import default_limits
from stick_mj.world.routes import Route
from stick_mj.world.rules import wrap


@dataclass(frozen=True)
class PlanOptions:
    """Costs and bounds of the graph search (m, s)."""

    load_cost: float = 0.3
    move_cost: float = 0.05
    samples: int = 300
    max_move: float = 0.26
    """Longest move of one limb of a figure, m: the quasi-static stance climber's comfortable step."""
    reach_share: float = 0.7
    """Two-effector agents: the longest hop, as a share of the agent's length."""
    load_margin: float = 0.7
    """A figure's planned poses need at most this share of grip_force from any hand (the climber
    starts a move at up to 0.8: the rest is the plan's margin)."""
    reach_share_limb: float = 0.97
    """A figure's held limb in a planned pose reaches at most this share of its length."""
    fold_margin: float = 0.25
    """A figure's held elbow in a planned pose stays this far from its most folded, rad (an arm
    folded to its limit flips to its other side on the climber's next path)."""
    rise: tuple[float, float] = (0.55, 0.95)
    """A figure's every hand this much above its every foot, m (hold to hold): the stance climber's
    comfortable stances (the ladder's are 0.6-0.9 m)."""
    spread: tuple[float, float] = (0.2, 0.45)
    """Across from the left hand to the right one, and from the left foot to the right one, m
    (``agent.hands`` and ``agent.feet`` are left first): limbs do not cross."""
    alternate_feet: bool = True
    """A figure moves no foot right after a foot (a hand moves between): a foot's balance puts the
    COM over the other foot, a hand's over the middle of the feet, so the COM crosses at most half
    the feet's spread in one balance (two feet in a row, the whole: hands squeezed to a break)."""
    weight: float = 3.0
    """A figure's heuristic weight (1: A*, a cheapest route; w: at most w times the cheapest)."""
    max_expansions: int = 20_000
    max_tests: int = 4000
    """Lazy edge tests (the search's work: a figure's test runs the global phase twice, ~5 ms)."""
    max_seconds: float = 60.0
    """Wall time, s: a safety net (the work bounds above make a search the same on any machine; at a
    load of 12 on 2 cores a 3 m wall's search of ~2 s of CPU took 10-20 s)."""

    def __post_init__(self) -> None:
        for name, (lo, hi) in _PLAN_RANGES.items():
            check_number(getattr(self, name), PlannerError, "plan options", name, lo, hi)
        for name in ("rise", "spread"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or len(value) != 2:
                raise field_error(PlannerError, "plan options", name, value, "must be a (low, high) pair, m")
            for k, x in enumerate(value):
                check_number(x, PlannerError, "plan options", f"{name}[{k}]", -10.0, 10.0, "m")
            if value[0] > value[1]:
                raise field_error(PlannerError, "plan options", name, value, "must be (low, high) with low <= high")
        for name in ("samples", "max_expansions", "max_tests"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise field_error(PlannerError, "plan options", name, value, "must be a whole number >= 1")


_PLAN_RANGES = {"load_cost": (0.0, 1e3), "move_cost": (0.0, 1e3), "max_move": (1e-3, 10.0), "reach_share": (1e-3, 1.0),
                "load_margin": (1e-3, 1.0), "reach_share_limb": (0.5, 1.0), "fold_margin": (0.0, 1.0),
                "weight": (1.0, 100.0),
                "max_seconds": (1e-3, 1e6)}
"""The plan options' ranges (m, s, shares)."""


PATH_SAMPLES = 24
PATH_STEP = 0.5
"""A planned move's reach path is sampled at 24 poses; a joint turning more than 0.5 rad between
two of them is a limb flipping to its other side (the climber refuses such a path)."""


class NoRoute(PlannerError):
    """No sequence reaches the finish (the message names the closest and the gap)."""


class SearchLimit(NoRoute):
    """The search reached its bound of nodes or seconds before the finish."""


@dataclass(frozen=True)
class SearchStats:
    """What a search did: nodes expanded, lazy edge tests run, wall time, the closest node's heuristic."""

    expansions: int
    edge_tests: int
    seconds: float
    closest_h: float


Progress = Callable[[SearchStats], None]


def astar(start: Hashable, is_goal: Callable[[Hashable], bool],
          successors: Callable[[Hashable], Iterable[tuple[Hashable, float]]],
          heuristic: Callable[[Hashable], float], *, check: Callable[[Hashable, Hashable], float | None] | None = None,
          weight: float = 1.0, max_expansions: int = 20_000, max_tests: int = 20_000,
          max_seconds: float = math.inf, progress: Progress | None = None) -> tuple[list | None, Hashable, SearchStats]:
    """Weighted A* with lazy edge tests (module docstring): ``(path, closest, stats)``.

    ``successors(node)`` lists ``(next, cost)``; with ``check``, that cost is a lower bound and
    ``check(node, next)`` (the edge's true cost, None: no edge) runs when the edge is first
    taken off the frontier. ``path`` is None when the frontier empties; a bound reached raises
    :class:`SearchLimit` with the closest node and the figures in ``args[1:]``.
    """
    t0 = time.perf_counter()
    h_cache: dict = {}

    def h(node) -> float:
        if node not in h_cache:
            h_cache[node] = heuristic(node)
        return h_cache[node]

    frontier = [(weight * h(start), 0.0, 0, start, None, True)]
    verified = {start: 0.0}
    closed: dict = {}
    closest = start
    count = expansions = tests = 0
    report_at = t0 + 0.5

    def stats() -> SearchStats:
        return SearchStats(expansions, tests, time.perf_counter() - t0, h(closest))

    while frontier:
        now = time.perf_counter()
        if expansions >= max_expansions or tests >= max_tests or now - t0 > max_seconds:
            raise SearchLimit("search bound", closest, stats())
        if progress is not None and now >= report_at:
            progress(stats())
            report_at = now + 0.5
        _, g, _, node, parent, checked = heapq.heappop(frontier)
        if node in closed:
            continue
        if not checked:
            tests += 1
            step = check(parent, node)
            if step is None:
                continue
            g = closed[parent][0] + step
            if g < verified.get(node, math.inf):
                verified[node] = g
                count += 1
                heapq.heappush(frontier, (g + weight * h(node), g, count, node, parent, True))
            continue
        closed[node] = (g, parent)
        expansions += 1
        if h(node) < h(closest):
            closest = node
        if is_goal(node):
            path = [node]
            while closed[path[-1]][1] is not None:
                path.append(closed[path[-1]][1])
            return path[::-1], node, stats()
        for nxt, step in successors(node):
            new = g + step
            if nxt not in closed and new < verified.get(nxt, math.inf):
                if check is None:
                    verified[nxt] = new
                count += 1
                heapq.heappush(frontier, (new + weight * h(nxt), new, count, nxt, node, check is None))
    return None, closest, stats()


def finish_hold(wall: Route, finish: str | None) -> str:
    """The finish hold: the given one (checked) or the wall's highest."""
    if finish is None:
        return max(wall.holds, key=lambda h: (wall.holds[h][1], h))
    if finish not in wall.holds:
        raise field_error(RouteError, "--finish", "finish", finish, f"no such hold on the wall {wall.name}")
    return finish


def _bounded(wall: Route, options: PlanOptions, describe: Callable[[Hashable], str], run):
    """``run()``, a :class:`SearchLimit` turned into its one-line message (the closest node by ``describe``)."""
    try:
        return run()
    except SearchLimit as exc:
        if len(exc.args) != 3:
            raise
        _, closest, s = exc.args
        raise SearchLimit(f"{wall.source}: the search reached its bound ({options.max_expansions} nodes, "
                          f"{options.max_tests} move tests or {options.max_seconds:g} s) after {s.expansions} nodes "
                          f"and {s.edge_tests} move tests in {s.seconds:.1f} s: {describe(closest)}") from None


def hand_chain_gap(pos: dict[str, np.ndarray], starts: Iterable[str], end: str, hop: float) -> tuple[str, float] | None:
    """None when a chain of holds at most ``hop`` apart joins ``end`` to one of ``starts``; else
    the hold of that chain nearest ``end`` and its distance (a hand moves hold to hold)."""
    names = list(pos)
    xy = np.array([pos[n] for n in names], dtype=float)
    index = {n: i for i, n in enumerate(names)}
    seen = np.zeros(len(names), dtype=bool)
    todo = [index[s] for s in starts]
    seen[todo] = True
    while todo:
        i = todo.pop()
        near = np.flatnonzero(~seen & (np.hypot(*(xy - xy[i]).T) <= hop + 1e-12))
        seen[near] = True
        todo.extend(near.tolist())
    if seen[index[end]]:
        return None
    gaps = np.where(seen, np.hypot(*(xy - xy[index[end]]).T), np.inf)
    k = int(np.argmin(gaps))
    return names[k], float(gaps[k])


def _start_of(agent: Agent, wall: Route, start: dict[str, str] | None) -> dict[str, str]:
    """The start stance (``start`` or the wall's), its effectors and holds checked."""
    stance = dict(wall.start if start is None else start)
    for e, h in stance.items():
        if e not in agent.effectors:
            raise field_error(RouteError, "--start-stance", e, h,
                              f"agent {agent.name} has no such effector ({', '.join(agent.effectors)})")
        if h not in wall.holds:
            raise field_error(RouteError, "--start-stance", e, h, "no such hold on the wall")
    return stance


def _already_there(wall: Route, end: str) -> RouteError:
    return field_error(RouteError, "--finish", "finish", end,
                       f"is held at the start of {wall.source}: there is nothing to plan (name a higher hold)")


def plan_sequence(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None,
                  options: PlanOptions = PlanOptions(), progress: Progress | None = None) -> Route:
    """A two-effector agent's route (``start`` + ``sequence``) from one held hold to ``finish``."""
    if len(agent.effectors) != 2 or agent.feet:
        raise field_error(PlannerError, agent.name, "effectors", agent.effectors, "plans sequences for two effectors")
    end = finish_hold(wall, finish)
    stance = _start_of(agent, wall, start)
    if len(stance) != 1:
        raise field_error(RouteError, "--start-stance" if start is not None else wall.source, "start", stance,
                          "a sequence plan starts with one effector on one hold")
    ((effector, first),) = stance.items()
    if first == end:
        raise _already_there(wall, end)
    reach = options.reach_share * agent.total_length
    pos = {h: np.array(p, dtype=float) for h, p in wall.holds.items()}
    z_end = pos[end][1]

    def neighbours(h):
        for k, p in pos.items():
            d = p - pos[h]
            dist = float(np.hypot(*d))
            if k != h and dist <= reach:
                yield k, dist + options.load_cost * abs(float(d[0])) + options.move_cost

    def gap_of(h: str) -> str:
        return f"closest hold reached {h}, {float(np.hypot(*(pos[end] - pos[h]))):.3f} m short (reach {reach:.3f} m)"

    path, closest, _ = _bounded(wall, options, gap_of, lambda: astar(
        first, lambda h: h == end, neighbours, lambda h: max(0.0, z_end - pos[h][1]),
        max_expansions=options.max_expansions, max_seconds=options.max_seconds, progress=progress))
    if path is None:
        raise NoRoute(f"{wall.source}: no route to {end}: {gap_of(closest)}")
    return Route(f"{wall.name}_planned", dict(wall.holds), {effector: first}, tuple(path[1:]), source=wall.source)


def limb_spans(agent: Agent) -> dict[tuple[str, str], float]:
    """For every pair of effectors the length of the tree path between them: the farthest
    apart any pose can put them, m."""
    links: dict[str, list[tuple[str, float]]] = {n: [] for n in agent.nodes}
    for c in agent.chains:
        links[c.start].append((c.end, sum(c.lengths)))
        links[c.end].append((c.start, sum(c.lengths)))
    out = {}
    for a in agent.effectors:
        far, todo = {a: 0.0}, [a]
        while todo:
            n = todo.pop()
            for m, length in links[n]:
                if m not in far:
                    far[m] = far[n] + length
                    todo.append(m)
        out.update({(a, b): far[b] for b in agent.effectors})
    return out


@dataclass(frozen=True)
class RoutePlan:
    """A planned route with its figures: the statics LP's largest hand-force share of each move
    (the plan's margin is ``1 - worst_load`` of the grip force) and the search's."""

    route: Route
    loads: tuple[float, ...]
    start_load: float | None
    stats: SearchStats

    @property
    def worst_load(self) -> float | None:
        values = [x for x in (self.start_load, *self.loads) if x is not None]
        return max(values) if values else None


def plan_stances(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None,
                 options: PlanOptions = PlanOptions(), seed: int = 0, progress: Progress | None = None) -> RoutePlan:
    """A figure's route (``start`` + ``stances``) from the start stance to a hand on ``finish``."""
    if not agent.feet:
        raise field_error(PlannerError, agent.name, "feet", agent.feet, "plans stances for a figure with feet")
    end = finish_hold(wall, finish)
    stance = _start_of(agent, wall, start)
    effectors, hands, feet = agent.effectors, agent.hands, agent.feet
    if set(stance) != set(effectors):
        raise field_error(RouteError, "--start-stance" if start is not None else wall.source, "start", stance,
                          f"a stance plan starts with every limb on a hold ({', '.join(effectors)})")
    if end in (stance[k] for k in hands):
        raise _already_there(wall, end)
    pos = {h: np.array(p, dtype=float) for h, p in wall.holds.items()}
    gap = hand_chain_gap(pos, [stance[k] for k in hands], end, options.max_move)
    if gap is not None:
        raise NoRoute(f"{wall.source}: no stance sequence to {end}: no chain of holds at most "
                      f"{options.max_move:g} m apart (a hand's moves) joins it to the start's hands; the nearest "
                      f"such hold is {gap[0]}, {gap[1]:.3f} m short")
    limits = default_limits(agent)
    planner = StancePlanner(agent, "nprs-gd", StanceOptions(samples=options.samples, torso_box=0.35, check_best=4,
                                                            load_margin=options.load_margin,
                                                            reach_share=options.reach_share_limb,
                                                            fold_margin=options.fold_margin),
                            limits.force, limits.torque)
    spans = limb_spans(agent)
    rng = np.random.default_rng(seed)
    upright = -0.5 * math.pi
    mc, step = options.move_cost, options.max_move

    def point(e: str, h: str) -> np.ndarray:
        return effector_point(agent, e, pos[h])

    def travel(d: float) -> float:
        return d + mc * math.ceil(d / step - 1e-9) if d > 0 else 0.0

    # effector points as floats: the search's cheap geometry is scalar (numpy's per-call cost was
    # most of an expansion)
    xz = {(e, h): tuple(float(c) for c in point(e, h)) for e in effectors for h in pos}
    fx, fz = (float(c) for c in pos[end])
    foot_offset = float(point(feet[0], end)[1] - pos[end][1])  # rise and spread compare holds, not points

    def heuristic(state) -> float:
        to_end = {e: math.hypot(xz[e, h][0] - fx, xz[e, h][1] - fz) for e, h in zip(effectors, state, strict=True)}
        return min(travel(to_end[k]) + sum(travel(max(0.0, to_end[j] - spans[(j, k)])) for j in effectors if j != k)
                   for k in hands)

    def pose_load(guess, targets: dict, support: dict, holds: dict):
        torso, t = planner.torso(guess, targets, {}, support, holds, rng)
        return torso, (None if t is None or t > options.load_margin else t)

    balance_cache: dict = {}

    def balance(state, e: str):
        """The old stance's pose with the COM over the limbs but ``e``: (torso, load) or (None, None)."""
        if (state, e) not in balance_cache:
            held = dict(zip(effectors, state, strict=True))
            pts = {k: point(k, v) for k, v in held.items()}
            support = {k: p for k, p in pts.items() if k != e}
            centre = np.mean(list(pts.values()), axis=0)
            guess = (np.array([centre[0], max(pos[held[k]][1] for k in hands if k != e) - 0.1]), upright)
            balance_cache[(state, e)] = pose_load(guess, pts, support, {k: pos[v] for k, v in held.items()})
        return balance_cache[(state, e)]

    edge_load: dict = {}

    def check(state, nxt) -> float | None:
        (i,) = [i for i in range(len(state)) if state[i] != nxt[i]]
        e = effectors[i]
        torso, t_old = balance(state, e)
        if t_old is None:
            return None
        held = dict(zip(effectors, nxt, strict=True))
        pts = {k: point(k, v) for k, v in held.items()}
        support = {k: p for k, p in pts.items() if k != e}
        reach, t_new = pose_load(torso, pts, support, {k: pos[v] for k, v in held.items()})
        if t_new is None or not smooth_reach(torso, reach, support, e, point(e, state[i]), pts[e]):
            return None
        t = max(t_old, t_new)
        edge_load[(state, nxt)] = t
        length = float(np.hypot(*(pos[nxt[i]] - pos[state[i]])))
        return length + options.load_cost * t + mc

    lift = np.array([0.0, planner.options.lift])
    u = np.linspace(0.0, 1.0, PATH_SAMPLES)

    def smooth_reach(torso0, torso1, support: dict, e: str, start, goal) -> bool:
        """Whether the climber's reach path (the torso from the balance pose to the reach pose, the
        limb along its waypoints: a foot up, over and down) keeps every held limb on its hold within
        reach and the ranges, and no limb flips to its other elbow or knee side on the way."""
        way = np.array([start, start + lift, goal + lift, goal] if e in feet else [start, goal])
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(way, axis=0).T))])
        along = u * cum[-1]
        targets = {**{k: np.broadcast_to(p, (len(u), 2)) for k, p in support.items()},
                   e: np.stack([np.interp(along, cum, way[:, k]) for k in range(2)], axis=-1)}
        neck = torso0[0] + u[:, None] * (np.asarray(torso1[0]) - torso0[0])
        q, _, ok = planner.poser.pose(neck, torso0[1] + u * (torso1[1] - torso0[1]), targets, {})
        return float(np.abs(wrap(np.diff(q, axis=0))).max()) <= PATH_STEP

    near = {h: [(k, float(np.hypot(*(pos[k] - p)))) for k in pos if k != h and np.hypot(*(pos[k] - p)) <= step]
            for h, p in pos.items()}

    def shape_ok(held: dict[str, str]) -> bool:
        """The climber's comfortable stance (:class:`PlanOptions` ``rise``, ``spread``)."""
        if len(set(held.values())) < len(held):
            return False
        rise = [xz[k, held[k]][1] - xz[f, held[f]][1] + foot_offset for k in hands for f in feet]
        if min(rise) < options.rise[0] or max(rise) > options.rise[1]:
            return False
        return all(options.spread[0] <= xz[b, held[b]][0] - xz[a, held[a]][0] <= options.spread[1]
                   for a, b in (hands, feet))

    def successors(node):
        state, after_foot = node
        held = dict(zip(effectors, state, strict=True))
        for i, e in enumerate(effectors):
            if e in feet and after_foot and options.alternate_feet:
                continue
            for h, length in near[held[e]]:
                if not shape_ok({**held, e: h}):
                    continue
                p = xz[e, h]
                if any(math.hypot(p[0] - xz[j, held[j]][0], p[1] - xz[j, held[j]][1]) > spans[(e, j)]
                       for j in effectors if j != e):
                    continue
                yield (state[:i] + (h,) + state[i + 1:], e in feet), length + mc

    first = (tuple(stance[e] for e in effectors), False)
    start_pts = {e: point(e, h) for e, h in stance.items()}
    centre = np.mean(list(start_pts.values()), axis=0)
    wide = StancePlanner(agent, "csrs-gd", replace(planner.options, samples=2000, torso_box=0.5, trunk_box=0.8,
                                                   check_best=12), limits.force, limits.torque)
    _, start_load = wide.torso((centre + np.array([0.0, 0.25]), upright), start_pts, {}, start_pts,
                               {e: pos[h] for e, h in stance.items()}, rng)
    if start_load is None or start_load > options.load_margin:
        share = "cannot" if start_load is None else f"needs {start_load:.2f} of grip_force to"
        raise NoRoute(f"{wall.source}: the start stance {', '.join(f'{k}={v}' for k, v in stance.items())} "
                      f"{share} hold the body (the plan allows {options.load_margin:g})")

    def describe(state) -> str:
        held = dict(zip(effectors, state, strict=True))
        short = min(float(np.hypot(*(pos[end] - pos[held[k]]))) for k in hands)
        return f"furthest stance {', '.join(f'{k}={v}' for k, v in held.items())}, its nearest hand {short:.3f} m short"

    path, closest, stats = _bounded(wall, options, lambda n: describe(n[0]), lambda: astar(
        first, lambda n: end in (h for e, h in zip(effectors, n[0], strict=True) if e in hands), successors,
        lambda n: heuristic(n[0]), check=lambda a, b: check(a[0], b[0]), weight=options.weight,
        max_expansions=options.max_expansions, max_tests=options.max_tests, max_seconds=options.max_seconds,
        progress=progress))
    if path is None:
        raise NoRoute(f"{wall.source}: no stance sequence to {end}: {describe(closest[0])}")
    path = [n[0] for n in path]
    stances = tuple(dict(zip(effectors, s, strict=True)) for s in path[1:])
    sequence = tuple(b[i] for a, b in zip(path, path[1:], strict=False) for i in range(len(b)) if a[i] != b[i])
    route = Route(f"{wall.name}_planned", dict(wall.holds), dict(stance), sequence, source=wall.source,
                  stances=stances)
    return RoutePlan(route, tuple(edge_load[(a, b)] for a, b in zip(path, path[1:], strict=False)), start_load, stats)


def search_route(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None,
                 options: PlanOptions = PlanOptions(), seed: int = 0, progress: Progress | None = None) -> RoutePlan:
    """:func:`plan_stances` for figures with feet; :func:`plan_sequence` for two-effector agents
    (its loads empty: the sequence planner has no statics)."""
    if agent.feet:
        return plan_stances(agent, wall, finish, start, options, seed, progress)
    t0 = time.perf_counter()
    route = plan_sequence(agent, wall, finish, start, options, progress)
    return RoutePlan(route, (), None, SearchStats(0, 0, time.perf_counter() - t0, 0.0))


def plan_route(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None,
               options: PlanOptions = PlanOptions(), seed: int = 0) -> Route:
    """The route of :func:`search_route`."""
    return search_route(agent, wall, finish, start, options, seed).route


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


@dataclass(frozen=True)
class WallOptions:
    """How a figure's random wall is drawn (m, holds per m^2; docs/humanoid.md, Random walls)."""

    width: float = 1.2
    density: float = 36.0
    spacing: float = 0.12
    """Least distance between two holds, m."""
    gaps: int = 2
    """Blank discs on the wall above the start (routes must go round them)."""
    gap_radius: tuple[float, float] = (0.15, 0.3)
    floor_band: float = 0.2
    """The feet start on holds at most this high, m."""
    stance_rise: tuple[float, float] = (0.55, 0.85)
    """The start's hands are this much above its feet, m (a standing reach with bent arms)."""
    stance_width: tuple[float, float] = (0.2, 0.55)
    """Across between the start's two feet, and between its two hands, m."""


def _dart_holds(rng: np.random.Generator, height: float, w: WallOptions) -> np.ndarray:
    """Holds thrown at the wall: uniform, kept when at least ``spacing`` from every hold kept
    and outside the gaps, until ``density`` per m^2 (or 30 throws per hold)."""
    want = int(round(w.density * w.width * height))
    gaps = [(np.array([rng.uniform(-0.5 * w.width, 0.5 * w.width), rng.uniform(1.0, max(1.0, height - 0.3))]),
             float(rng.uniform(*w.gap_radius))) for _ in range(w.gaps)]
    kept: list[np.ndarray] = []
    for _ in range(30 * want):
        if len(kept) >= want:
            break
        p = np.array([rng.uniform(-0.5 * w.width, 0.5 * w.width), rng.uniform(0.0, height)])
        if any(np.hypot(*(p - c)) < r for c, r in gaps) or kept and \
                np.hypot(*(np.array(kept) - p).T).min() < w.spacing:
            continue
        kept.append(p)
    xy = np.round(np.array(kept), 4)
    return xy[np.lexsort((xy[:, 0], xy[:, 1]))]


def _start_stance(agent: Agent, xy: np.ndarray, w: WallOptions) -> dict[str, str] | None:
    """The start on the lowest holds: the lowest pair of holds in the floor band apart as feet are,
    then the pair of holds a standing reach above them, centred over them; None if none fits."""
    names = [f"h{k}" for k in range(len(xy))]
    low = [k for k in range(len(xy)) if xy[k, 1] <= w.floor_band]
    pairs = [(max(xy[a, 1], xy[b, 1]), a, b) for a in low for b in low
             if w.stance_width[0] <= xy[b, 0] - xy[a, 0] <= w.stance_width[1]]
    if not pairs:
        return None
    _, lf, rf = min(pairs)
    foot_z, mid = max(xy[lf, 1], xy[rf, 1]), 0.5 * (xy[lf, 0] + xy[rf, 0])
    up = [k for k in range(len(xy)) if w.stance_rise[0] <= xy[k, 1] - foot_z <= w.stance_rise[1]]
    pairs = [(abs(0.5 * (xy[a, 0] + xy[b, 0]) - mid) + abs(xy[b, 0] - xy[a, 0] - 0.4), a, b) for a in up for b in up
             if w.stance_width[0] <= xy[b, 0] - xy[a, 0] <= w.stance_width[1]]
    if not pairs or min(pairs)[0] > 0.3:
        return None
    _, lh, rh = min(pairs)
    left_hand, right_hand = agent.hands
    left_foot, right_foot = agent.feet
    return {left_hand: names[lh], right_hand: names[rh], left_foot: names[lf], right_foot: names[rf]}


def climbing_wall(agent: Agent, rng: np.random.Generator, height: float, name: str, options: WallOptions = WallOptions()
                  ) -> Route | None:
    """One draw of a figure's wall: holds by :func:`_dart_holds`, the start on the lowest ones
    (None when no start stance fits the draw)."""
    xy = _dart_holds(rng, height, options)
    start = _start_stance(agent, xy, options)
    if start is None:
        return None
    holds = {f"h{k}": (float(x), float(z)) for k, (x, z) in enumerate(xy)}
    return Route(name, holds, start, (), source=f"<wall {name}>")


def default_height(agent: Agent) -> float:
    """A random wall's default height: 3 m for a figure with feet (three standing heights of the
    1 m humanoid), 2 m for two-effector agents, m."""
    return 3.0 if agent.feet else 2.0


WALL_SEARCH = PlanOptions(max_tests=800, max_seconds=60.0)
"""A random wall's search: a draw whose route takes more than 800 move tests is redrawn (a bound
in work, not time, so that a seed gives the same wall on any machine; 60 s is the safety net)."""


def random_wall_plan(agent: Agent, seed: int, height: float | None = None, distractors: int = 6,
                     attempts: int = 20, options: PlanOptions = WALL_SEARCH,
                     wall_options: WallOptions = WallOptions(), progress: Progress | None = None
                     ) -> tuple[Route, RoutePlan]:
    """A random wall of holds ``height`` m tall (default :func:`default_height`) that the
    planner solves, and its plan: at most ``attempts`` draws, each search within ``options``'
    bounds."""
    height = default_height(agent) if height is None else height
    if not 0.5 <= height <= 20.0:
        raise field_error(RouteError, "--height", "height", height, "must be 0.5-20 m")
    if agent.feet and len(agent.hands) != 2 or agent.feet and len(agent.feet) != 2:
        raise field_error(PlannerError, agent.name, "effectors", agent.effectors,
                          "random walls start a figure on two hands and two feet")
    rng = np.random.default_rng(seed)
    last = "no draw had a start stance"
    for _ in range(attempts):
        if agent.feet:
            wall = climbing_wall(agent, rng, height, f"wall{seed}", wall_options)
            if wall is None:
                continue
        else:
            holds: dict[str, list[float]] = {"h0": [0.0, 0.0]}
            x, z, k = 0.0, 0.0, 0
            while z < height:
                k += 1
                x = float(np.clip(x + rng.choice([-1, 1]) * rng.uniform(0.15, 0.35), -0.6, 0.6))
                z += float(rng.uniform(0.15, 0.35))
                holds[f"h{k}"] = [round(x, 4), round(z, 4)]
            top = max(p[1] for p in holds.values())
            for k in range(distractors):
                holds[f"x{k}"] = [round(float(rng.uniform(-0.8, 0.8)), 4), round(float(rng.uniform(0.1, top - 0.1)), 4)]
            wall = Route(f"wall{seed}", {h: tuple(p) for h, p in holds.items()}, {agent.root: "h0"}, (),
                         source=f"<wall {seed}>")
        try:
            return wall, search_route(agent, wall, None, None, options, 0, progress)  # plan-route's default seed
        except NoRoute as exc:
            last = str(exc)
            continue
    raise field_error(PlannerError, "random-wall", "seed", seed,
                      f"no solvable wall of {height:g} m in {attempts} draws (the last: {last})")


def random_wall(agent: Agent, seed: int, height: float | None = None, distractors: int = 6, attempts: int = 20,
                options: PlanOptions = WALL_SEARCH) -> tuple[Route, Route]:
    """:func:`random_wall_plan`'s wall and route."""
    wall, plan = random_wall_plan(agent, seed, height, distractors, attempts, options)
    return wall, plan.route
