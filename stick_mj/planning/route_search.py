"""Route planning on a wall of holds (``stick-mj plan-route``): a figure's stances or a two-effector
agent's sequence.

A *wall* is a route file without a sequence: holds and a start. :func:`search_route` plans how
to climb from the start to a finish hold by graph search
(:func:`~stick_mj.planning.graph_search.astar`): over stances for a figure with feet
(:mod:`stick_mj.planning.stance_search`), over holds held by one hand for two-effector agents,
whose every move is tested against the grip's limits (:mod:`stick_mj.planning.sequence_search`).
Random walls: :mod:`stick_mj.planning.walls`.
"""

from __future__ import annotations

from stick_mj.planning.graph_search import PlanOptions, Progress, RoutePlan
from stick_mj.planning.sequence_search import plan_sequence
from stick_mj.planning.stance_search import plan_stances
from stick_mj.world.agents import Agent
from stick_mj.world.grips import GripLimits
from stick_mj.world.routes import Route


def search_route(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None, *,
                 options: PlanOptions | None = None, limits: GripLimits | None = None, seed: int = 0,
                 progress: Progress | None = None) -> RoutePlan:
    """:func:`~stick_mj.planning.stance_search.plan_stances` for figures with feet,
    :func:`~stick_mj.planning.sequence_search.plan_sequence` for two-effector agents, under the
    grip ``limits`` (default the agent's ``hand`` grip)."""
    options = options or PlanOptions()
    if agent.feet:
        return plan_stances(agent, wall, finish, start, options=options, limits=limits, seed=seed, progress=progress)
    return plan_sequence(agent, wall, finish, start, options=options, limits=limits, seed=seed, progress=progress)


def plan_route(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None, *,
               options: PlanOptions | None = None, seed: int = 0) -> Route:
    """The route of :func:`search_route`."""
    return search_route(agent, wall, finish, start, options=options, seed=seed).route


def planned_route_dict(route: Route) -> dict:
    """The planned route as a route file object (``sequence`` derived from the stances if any)."""
    data = route.to_dict()
    if route.stances:
        data.pop("sequence")
    return data

