"""The two_arm domain: the report's 2x2R agent, two 2R arms (0.2 m links) joined at a free neck.

Each arm runs from its hand to the neck; the gripping hand is the pivot, the other hand
reaches. Elbow ranges are the original's, (0, pi) in the canonical left-to-right direction
for both elbows. It has five position actuators: the two wrists and the neck (unbounded;
the holding wrist is the report's absolute first joint) and the two elbows.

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

from stick_mj.world.agents import two_arm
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
    """two_arm physics: the climbing accessors plus the neck."""

    def neck_position(self) -> np.ndarray:
        """Where the two arms meet."""
        return self.data.site_xpos[self.scene.node_site["neck"]][[0, 2]].copy()

    def neck_to_pivot(self) -> np.ndarray:
        """The neck relative to the pivot's hold (what the report's neck policy predicts)."""
        return self.neck_position() - self.pivot_position()


@SUITE.add("benchmarking", "easy")
def reach(*, time_limit: float = REACH_TIME_LIMIT, random=None, environment_kwargs=None,
          grip: str = "weld") -> control.Environment:
    """Grab one randomly placed reachable hold from the start hold."""
    agent = two_arm()
    return climbing.environment(agent, layouts.reach_route(agent, REACH_REGION),
                                layout=layouts.reach_layout(agent, REACH_REGION), time_limit=time_limit, random=random,
                                environment_kwargs=environment_kwargs, physics_class=Physics, reward_target="goal",
                                grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def standard_route(*, time_limit: float = ROUTE_TIME_LIMIT, random=None, environment_kwargs=None,
                   grip: str = "weld") -> control.Environment:
    """Climb the report's standard route (Figure 17); only the initial pose is random."""
    return climbing.environment(two_arm(), load_route("standard"), time_limit=time_limit, random=random,
                                environment_kwargs=environment_kwargs, physics_class=Physics, grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def random_route(*, time_limit: float = RANDOM_ROUTE_TIME_LIMIT, random=None, environment_kwargs=None,
                 grip: str = "weld",
                 n_holds: int = RANDOM_ROUTE_HOLDS) -> control.Environment:
    """Climb a reachable zig-zag of ``n_holds`` holds drawn from the task's seed every episode."""
    agent = two_arm()
    template = layouts.random_route(agent, ROUTE_REGION, n_holds, np.random.RandomState(0))
    return climbing.environment(agent, template, layout=layouts.random_route_layout(agent, ROUTE_REGION, n_holds),
                                time_limit=time_limit, random=random, environment_kwargs=environment_kwargs,
                                physics_class=Physics, grip=grip)
