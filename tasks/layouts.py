"""Where the suite's holds are: the region a next hold is drawn from, the reach route and the
random zig-zag routes, and their per-episode layouts (docs/tasks.md, *Domains and tasks*).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stick_mj.infra.exceptions import RouteError, field_error
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route


@dataclass(frozen=True)
class Region:
    """Where a next hold is drawn, relative to the pivot's hold.

    Distance ``r`` uniform in ``[r_min, r_max] * length`` (the agent's total length unless a
    domain scales by something else, e.g. four_limb's arms); direction ``angle`` uniform
    in ``[angle_min, angle_max]`` (rad) measured from the side the free effector works on:
    ``(cos angle, sin angle)`` when the canonical root (left) hand holds, mirrored in x when
    any other effector does. Every point at most the total length away is kinematically
    reachable by chain4 and two_arm (their joint ranges leave the whole disc reachable).
    """

    r_min: float
    r_max: float
    angle_min: float
    angle_max: float

    def sample(self, random: np.random.RandomState, length: float, side: float) -> np.ndarray:
        r = length * random.uniform(self.r_min, self.r_max)
        angle = random.uniform(self.angle_min, self.angle_max)
        return r * np.array([side * math.cos(angle), math.sin(angle)])


START = (0.0, 0.0)


def reach_route(agent: Agent, region: Region, length: float | None = None) -> Route:
    """Template of ``reach``: the root hand on ``start``; ``goal`` is drawn every episode.

    ``length`` scales the region (default: the agent's total length).
    """
    far = (START[0] + region.r_max * (length or agent.total_length), START[1])
    return Route("reach", {"start": START, "goal": far}, {agent.root: "start"}, ("goal",), source="<reach>")


def reach_layout(agent: Agent, region: Region, length: float | None = None
                 ) -> Callable[[np.random.RandomState], dict]:
    def layout(random: np.random.RandomState) -> dict:
        return {"start": START, "goal": tuple(np.add(START, region.sample(random, length or agent.total_length, 1.0)))}
    return layout


def random_route(agent: Agent, region: Region, n_holds: int, random: np.random.RandomState,
                 length: float | None = None) -> Route:
    """A reachable route of ``n_holds`` holds for two hands taking turns (a zig-zag).

    The root hand starts on ``start``; hold ``h<k>`` is drawn from :class:`Region` around
    ``h<k-1>``, the pivot's hold while ``h<k>`` is the goal: on its right for odd ``k`` (the
    left hand holds) and on its left for even ``k`` (the right hand holds).
    """
    if isinstance(n_holds, bool) or not isinstance(n_holds, int) or n_holds < 1:
        raise field_error(RouteError, "random_route", "n_holds", n_holds, "must be a whole number >= 1")
    holds = {"start": START}
    previous = np.array(START)
    for k in range(1, n_holds + 1):
        previous = previous + region.sample(random, length or agent.total_length, 1.0 if k % 2 else -1.0)
        holds[f"h{k}"] = (float(previous[0]), float(previous[1]))
    return Route(f"random{n_holds}", holds, {agent.root: "start"}, tuple(f"h{k}" for k in range(1, n_holds + 1)),
                 source="<random_route>")


def random_route_layout(agent: Agent, region: Region, n_holds: int, length: float | None = None
                        ) -> Callable[[np.random.RandomState], dict]:
    def layout(random: np.random.RandomState) -> dict:
        return random_route(agent, region, n_holds, random, length).holds
    return layout
