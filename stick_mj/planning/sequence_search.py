"""A two-effector agent's route (``stick-mj plan-route`` for two_arm, chain4, chain:N): a sequence
of holds whose every move a bounded grip can do hanging.

Weighted A* (:func:`~stick_mj.planning.graph_search.astar`, ordered by ``g + sequence_weight h``
with ``h = max(0, z_finish - z)``, admissible) over nodes *(hold, the effector holding it alone)*,
the route follower's state between moves; the follower's order (:mod:`stick_mj.world.rules`) makes
a hold of the sequence a move, a match, or a match and then the old pivot's reach. An edge costs its
length plus ``load_cost`` times its horizontal part plus ``move_cost`` per move, and is an edge only
if every move passes :func:`~stick_mj.planning.grip_bounds.move_test` (lazily, when the search takes
it; :class:`MoveTests` caches each result by the move's geometry and seeds it from the plan's seed
and that geometry); holds beyond ``reach_share`` of the agent's length or past the hanging hand's
extent (:func:`~stick_mj.planning.grip_bounds.hanging_extent` plus ``EXTENT_SLACK``) are not
listed. The nodes, the costs, the edge test's margins and the walls: docs/mpc.md, "Random walls
and plan-route for two-effector agents".
"""

from __future__ import annotations

import math

import numpy as np

from stick_mj.infra.exceptions import PlannerError, RouteError, field_error
from stick_mj.planning.graph_search import (
    NoRoute,
    PlanOptions,
    Progress,
    RoutePlan,
    already_there,
    astar,
    bounded,
    finish_hold,
    start_of,
)
from stick_mj.planning.grip_bounds import MoveTest, hanging_extent, move_test
from stick_mj.world.agents import Agent
from stick_mj.world.grips import GripLimits, body_weight, default_limits
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import pivot_side, wrong_side

EXTENT_SLACK = 0.02
"""A move is tested only within this much (m) of the hanging hand's extent (up, left, right):
the extent's search is a lower bound of the true one."""
EXTENT_STARTS = 24
"""Random starts of each extent's search (once per pivot and direction)."""
DIRECTIONS = {"up": (0.0, 1.0), "right": (1.0, 0.0), "left": (-1.0, 0.0)}


class MoveTests:
    """The move test of every geometry a search asks about, cached, with the figures of each."""

    def __init__(self, agent: Agent, limits: GripLimits, options: PlanOptions, seed: int):
        self.agent, self.limits, self.options, self.seed = agent, limits, options, seed
        self.weight = body_weight(agent)
        self.rootings = {p: Rooting(agent, p) for p in agent.effectors}
        self.band = options.torque_share * limits.torque / self.weight
        self.results: dict[tuple, MoveTest] = {}
        self._extents: dict[str, dict[str, float]] = {}

    def _rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, *key])

    def extent(self, pivot: str) -> dict[str, float]:
        """How far up, right and left (m) the other hand gets while the body hangs from ``pivot``."""
        if pivot not in self._extents:
            r = self.rootings[pivot]
            reacher = next(e for e in self.agent.effectors if e != pivot)
            k = self.agent.effectors.index(pivot)
            self._extents[pivot] = {
                name: hanging_extent(r, r.effector_vertex[reacher], direction=np.array(d), band=self.band,
                                     clearance=self.options.clearance, rng=self._rng(1 << 20, k, i),
                                     starts=EXTENT_STARTS)
                for i, (name, d) in enumerate(DIRECTIONS.items())}
        return self._extents[pivot]

    def within_extent(self, pivot: str, offset: np.ndarray) -> bool:
        """Whether a hold at ``offset`` (m) from ``pivot``'s is within the hanging hand's extent
        (plus :data:`EXTENT_SLACK`): the cheap part of the test, run when edges are listed."""
        extent = self.extent(pivot)
        dx, dz = (float(c) for c in offset)
        return dz <= extent["up"] + EXTENT_SLACK and dx <= extent["right"] + EXTENT_SLACK \
            and -dx <= extent["left"] + EXTENT_SLACK

    def __call__(self, reacher: str, pivot: str, offset: np.ndarray) -> MoveTest:
        """The test of ``reacher`` reaching the hold at ``offset`` (m) from ``pivot``'s hold."""
        dx, dz = (round(float(c), 4) for c in offset)
        key = (reacher, pivot, dx, dz)
        if key not in self.results:
            if not self.within_extent(pivot, np.array([dx, dz])):
                self.results[key] = MoveTest(math.inf, math.inf)
            else:
                r = self.rootings[pivot]
                o = self.options
                k = self.agent.effectors.index(pivot)
                rng = self._rng(k, int(round(dx * 1e4)) + 10 ** 6, int(round(dz * 1e4)) + 10 ** 6)
                self.results[key] = move_test(r, r.effector_vertex[reacher], goal=np.array([dx, dz]),
                                              weight=self.weight, limits=self.limits, rng=rng,
                                              torque_share=o.torque_share, force_share=o.force_share,
                                              clearance=o.clearance, starts=o.move_starts)
        return self.results[key]


def plan_sequence(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None, *,
                  options: PlanOptions | None = None, limits: GripLimits | None = None, seed: int = 0,
                  progress: Progress | None = None) -> RoutePlan:
    """A two-effector agent's route (``start`` + ``sequence``) from one held hold to ``finish``
    (module docstring) under ``limits`` (default: the agent's ``hand`` grip, ``default_limits``);
    its loads are each move's swing after letting go as a share of ``grip_force``."""
    options = options or PlanOptions()
    limits = limits or default_limits(agent)
    if len(agent.effectors) != 2 or agent.feet:
        raise field_error(PlannerError, agent.name, "effectors", agent.effectors, "plans sequences for two effectors")
    end = finish_hold(wall, finish)
    stance = start_of(agent, wall, start)
    if len(stance) != 1:
        raise field_error(RouteError, "--start-stance" if start is not None else wall.source, "start", stance,
                          "a sequence plan starts with one effector on one hold")
    ((effector, first),) = stance.items()
    if first == end:
        raise already_there(wall, end)
    hop = options.reach_share * agent.total_length
    pos = {h: np.array(p, dtype=float) for h, p in wall.holds.items()}
    near = {h: [k for k in pos if k != h and float(np.hypot(*(pos[k] - p))) <= hop] for h, p in pos.items()}
    sides = {e: pivot_side(agent, e) for e in agent.effectors}
    other = {a: b for a, b in (agent.effectors, agent.effectors[::-1])}
    tests = MoveTests(agent, limits, options, seed)
    z_end = float(pos[end][1])

    def moves(node, nxt) -> list[tuple[str, str, str, str]]:
        """The follower's moves ``(reacher, pivot, from, to)`` from ``node`` to ``nxt``."""
        (hold, pivot), (goal, holder) = node, nxt
        reacher = other[pivot]
        if goal == hold:
            return [(reacher, pivot, hold, hold)]
        if holder == pivot:  # the wrong side: match, then the old pivot's hand reaches
            return [(reacher, pivot, hold, hold), (pivot, reacher, hold, goal)]
        return [(reacher, pivot, hold, goal)]

    def lower_cost(node, nxt) -> float:
        d = pos[nxt[0]] - pos[node[0]]
        return float(np.hypot(*d)) + options.load_cost * abs(float(d[0])) + options.move_cost * len(moves(node, nxt))

    def successors(node):
        hold, pivot = node
        yield (hold, other[pivot]), lower_cost(node, (hold, other[pivot]))
        for goal in near[hold]:
            wrong = wrong_side(sides[pivot], float(pos[goal][0]), float(pos[hold][0]))
            nxt = (goal, pivot if wrong else other[pivot])
            if tests.within_extent(other[pivot] if wrong else pivot, pos[goal] - pos[hold]):
                yield nxt, lower_cost(node, nxt)

    edge_load: dict = {}

    def check(node, nxt) -> float | None:
        found = [tests(e, p, pos[b] - pos[a]) for e, p, a, b in moves(node, nxt)]
        if not all(t.doable for t in found):
            return None
        edge_load[(node, nxt)] = max(t.letgo_force for t in found) / limits.force
        return lower_cost(node, nxt)

    def gap_of(node) -> str:
        return (f"closest hold reached {node[0]} (held by {node[1]}), "
                f"{float(np.hypot(*(pos[end] - pos[node[0]]))):.3f} m short")

    path, closest, stats = bounded(wall, options, gap_of, lambda: astar(
        (first, effector), lambda n: n[0] == end, successors, lambda n: max(0.0, z_end - float(pos[n[0]][1])),
        check=check, weight=options.sequence_weight, max_expansions=options.max_expansions,
        max_tests=options.max_tests, max_seconds=options.max_seconds, progress=progress))
    if path is None:
        raise NoRoute(f"{wall.source}: no route to {end} whose every move holds within {options.torque_share:g} of "
                      f"grip_torque {limits.torque:.3g} N m and lets go within {options.force_share:g} of grip_force "
                      f"{limits.force:.3g} N: {gap_of(closest)}")
    route = Route(f"{wall.name}_planned", dict(wall.holds), {effector: first}, tuple(n[0] for n in path[1:]),
                  source=wall.source)
    return RoutePlan(route, tuple(edge_load[(a, b)] for a, b in zip(path, path[1:], strict=False)), None, stats)
