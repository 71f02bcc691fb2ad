"""The chain4 domain: the report's 4R chain (four 0.2 m links) climbing with both ends.

The chain's two ends are its hands; the one gripping a hold is the pivot and the other
reaches. Its interior joint ranges are the original's, (0, pi/2), (-pi/2, pi) and
(0, pi/2) seen from the left hand, so the chain bends one way like a pair of arms. It has
five position actuators: the two wrists (unbounded: the holding wrist is the report's
absolute first joint q_0) and the three interior joints.

Tasks (all tagged ``benchmarking``; see :mod:`tasks.climbing` for observations, reward,
grasping and termination):

- ``reach`` (easy): from the start hold, grab one hold drawn every episode 0.3-0.7 total
  lengths to the right, between 60 degrees below and 60 degrees above the horizontal.
- ``standard_route`` (hard): the report's route (assets/routes/standard.json, 35 holds).
- ``random_route`` (hard): a zig-zag of ``n_holds`` holds drawn every episode.
"""

from __future__ import annotations

import math

import numpy as np
from dm_control.rl import control
from dm_control.utils import containers

from stick_mj.world.agents import chain4
from stick_mj.world.routes import load_route
from tasks import climbing, climbing_physics, layouts

SUITE = containers.TaggedTasks()

REACH_TIME_LIMIT = 10.0
ROUTE_TIME_LIMIT = 300.0
RANDOM_ROUTE_TIME_LIMIT = 40.0
RANDOM_ROUTE_HOLDS = 5
REACH_REGION = layouts.Region(0.3, 0.7, -math.pi / 3, math.pi / 3)
ROUTE_REGION = layouts.Region(0.3, 0.6, -math.pi / 6, math.pi / 3)
"""Holds of a random route go up more than down: a climb, not a traverse."""


class Physics(climbing_physics.Physics):
    """chain4 physics: the climbing accessors plus the chain's vertices."""

    def vertices(self) -> np.ndarray:
        """``(5, 2)`` chain vertices from the pivot to the free end, by the planner's kinematics."""
        q, pivot = self.planner_pose()
        return self.rooting().vertices(q, pivot)

    def bend(self) -> float:
        """Sum of the interior joint angles (how far the chain curls), rad."""
        q, _ = self.planner_pose()
        return float(np.sum(q[~self.rooting().first_joint]))


@SUITE.add("benchmarking", "easy")
def reach(*, time_limit: float = REACH_TIME_LIMIT, random=None, environment_kwargs=None,
          grip: str = "weld") -> control.Environment:
    """Grab one randomly placed reachable hold from the start hold."""
    agent = chain4()
    return climbing.environment(agent, layouts.reach_route(agent, REACH_REGION),
                                layout=layouts.reach_layout(agent, REACH_REGION), time_limit=time_limit, random=random,
                                environment_kwargs=environment_kwargs, physics_class=Physics, reward_target="goal",
                                grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def standard_route(*, time_limit: float = ROUTE_TIME_LIMIT, random=None, environment_kwargs=None,
                   grip: str = "weld") -> control.Environment:
    """Climb the report's standard route (Figure 17); only the initial pose is random."""
    return climbing.environment(chain4(), load_route("standard"), time_limit=time_limit, random=random,
                                environment_kwargs=environment_kwargs, physics_class=Physics, grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def random_route(*, time_limit: float = RANDOM_ROUTE_TIME_LIMIT, random=None, environment_kwargs=None,
                 grip: str = "weld",
                 n_holds: int = RANDOM_ROUTE_HOLDS) -> control.Environment:
    """Climb a reachable zig-zag of ``n_holds`` holds drawn from the task's seed every episode."""
    agent = chain4()
    template = layouts.random_route(agent, ROUTE_REGION, n_holds, np.random.RandomState(0))
    return climbing.environment(agent, template, layout=layouts.random_route_layout(agent, ROUTE_REGION, n_holds),
                                time_limit=time_limit, random=random, environment_kwargs=environment_kwargs,
                                physics_class=Physics, grip=grip)
