"""Graph search on a wall of holds: a bounded weighted A* with lazy edge tests, and what every route
search shares (its options and bounds, the plan it returns, the wall's start and finish).

:func:`astar` orders its frontier by ``g + weight h`` (``weight`` 1 is A*, which returns a
cheapest route when ``h`` is admissible; ``w`` returns a route at most ``w`` times the cheapest
and expands far fewer nodes). With a ``check``, the cost ``successors`` lists is a lower bound
and the edge's true cost (or None: no edge) is computed only when the edge is first taken off
the frontier (lazy weighted A*: most listed edges never are).

**Bounds**: a search stops after ``max_expansions`` nodes, ``max_tests`` lazy edge tests or
``max_seconds`` of wall time with a one-line :class:`SearchLimit` naming them (:func:`bounded`);
a search that runs out of nodes names the node that got closest to the finish and the gap
left. ``progress`` callbacks get the search's figures twice a second.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass

from stick_mj.infra.exceptions import PlannerError, RouteError, field_error
from stick_mj.infra.io_policy import check_number
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route


@dataclass(frozen=True)
class PlanOptions:
    """Costs and bounds of the graph search (m, s)."""

    load_cost: float = 0.3
    move_cost: float = 0.05
    samples: int = 300
    max_move: float = 0.26
    """Longest move of one limb of a figure, m: the quasi-static stance climber's comfortable step."""
    reach_share: float = 0.7
    """Two-effector agents: the longest hop listed, as a share of the agent's length (the move test
    decides which are moves)."""
    torque_share: float = 0.5
    """Two-effector agents: a planned reaching pose's COM lever arm needs at most this share of
    grip_torque from the pivot (the MPC climber's hanging seed pose keeps the same band)."""
    force_share: float = 0.8
    """Two-effector agents: the swing after letting go of the old hold needs at most this share of
    grip_force (the MPC climber lets go within 0.9 of it: the rest is the plan's margin)."""
    clearance: float = 0.02
    """Two-effector agents: a planned pose's COM at least this far below the hold it hangs from, m."""
    move_starts: int = 6
    """Two-effector agents: random starts of each of the move test's two pose searches."""
    sequence_weight: float = 1.5
    """Two-effector agents' heuristic weight (their move test is ~0.1-0.5 s: fewer expansions)."""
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
            check_number(getattr(self, name), PlannerError, source="plan options", field=name, bounds=(lo, hi))
        for name in ("rise", "spread"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or len(value) != 2:
                raise field_error(PlannerError, "plan options", name, value, "must be a (low, high) pair, m")
            for k, x in enumerate(value):
                check_number(x, PlannerError, source="plan options", field=f"{name}[{k}]", bounds=(-10.0, 10.0),
                             unit="m")
            if value[0] > value[1]:
                raise field_error(PlannerError, "plan options", name, value, "must be (low, high) with low <= high")
        for name in ("samples", "max_expansions", "max_tests", "move_starts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise field_error(PlannerError, "plan options", name, value, "must be a whole number >= 1")


_PLAN_RANGES = {"load_cost": (0.0, 1e3), "move_cost": (0.0, 1e3), "max_move": (1e-3, 10.0), "reach_share": (1e-3, 1.0),
                "load_margin": (1e-3, 1.0), "reach_share_limb": (0.5, 1.0), "fold_margin": (0.0, 1.0),
                "weight": (1.0, 100.0), "sequence_weight": (1.0, 100.0), "torque_share": (1e-3, 1.0),
                "force_share": (1e-3, 1.0), "clearance": (0.0, 1.0),
                "max_seconds": (1e-3, 1e6)}
"""The plan options' ranges (m, s, shares)."""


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


def bounded(wall: Route, options: PlanOptions, describe: Callable[[Hashable], str], run):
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


def start_of(agent: Agent, wall: Route, start: dict[str, str] | None) -> dict[str, str]:
    """The start stance (``start`` or the wall's), its effectors and holds checked."""
    stance = dict(wall.start if start is None else start)
    for e, h in stance.items():
        if e not in agent.effectors:
            raise field_error(RouteError, "--start-stance", e, h,
                              f"agent {agent.name} has no such effector ({', '.join(agent.effectors)})")
        if h not in wall.holds:
            raise field_error(RouteError, "--start-stance", e, h, "no such hold on the wall")
    return stance


def already_there(wall: Route, end: str) -> RouteError:
    return field_error(RouteError, "--finish", "finish", end,
                       f"is held at the start of {wall.source}: there is nothing to plan (name a higher hold)")


@dataclass(frozen=True)
class RoutePlan:
    """A planned route with its figures: each move's largest planned hand-force share (a figure's
    statics LP; a two-effector agent's swing after letting go), so the plan's margin is
    ``1 - worst_load`` of the grip force, and the search's."""

    route: Route
    loads: tuple[float, ...]
    start_load: float | None
    stats: SearchStats

    @property
    def worst_load(self) -> float | None:
        values = [x for x in (self.start_load, *self.loads) if x is not None]
        return max(values) if values else None

