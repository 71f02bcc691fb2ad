"""The four_limb domain: a human-like stick figure, two 2R arms and a torso meeting at the
neck and two 2R legs at the hip (``stick_mj.agents.four_limb``, 2.3 m of links in all).

It climbs with its hands: the reaching effector is always the first effector without a
grip in the agent's order (left hand, right hand, left foot, right foot), so the hands take
turns and the feet hang free (the grasp rule is :mod:`tasks.climbing`'s). Its actuators are
the wrists and ankles, the neck and hip junctions (unbounded) and the elbows, the waist and
the knees (bounded).

Tasks (all tagged ``benchmarking`` and ``hard``: the 4.8 kg body saturates the actuators
when it has to be held out sideways, so even ``reach`` is not reliably solved by the scripted
planner; distances in lengths of the *arms*, 0.8 m, since the hands do the reaching):

- ``reach``: from the start hold, grab one hold drawn every episode 0.3-0.7 arm
  lengths to the right, between 60 degrees below and 60 degrees above the horizontal.
- ``standard_route``: the report's route (assets/routes/standard.json, 35 holds).
- ``random_route``: a zig-zag of ``n_holds`` holds drawn every episode.
"""

from __future__ import annotations

import math

import numpy as np
from dm_control.rl import control
from dm_control.utils import containers

from stick_mj.agents import four_limb
from stick_mj.routes import load_route
from tasks import climbing

SUITE = containers.TaggedTasks()

REACH_TIME_LIMIT = 10.0
ROUTE_TIME_LIMIT = 300.0
RANDOM_ROUTE_TIME_LIMIT = 40.0
RANDOM_ROUTE_HOLDS = 5
ARMS = 0.8
"""Both arms' length, m: what the reach regions are scaled by."""
REACH_REGION = climbing.Region(0.3, 0.7, -math.pi / 3, math.pi / 3)
ROUTE_REGION = climbing.Region(0.3, 0.6, -math.pi / 6, math.pi / 3)
"""Holds of a random route go up more than down: a climb, not a traverse."""


class Physics(climbing.Physics):
    """four_limb physics: the climbing accessors plus the neck and the hip."""

    def neck_position(self) -> np.ndarray:
        """Where the arms and the torso meet."""
        return self.data.site_xpos[self.scene.node_site["neck"]][[0, 2]].copy()

    def hip_position(self) -> np.ndarray:
        """Where the torso and the legs meet."""
        return self.data.site_xpos[self.scene.node_site["hip"]][[0, 2]].copy()


@SUITE.add("benchmarking", "hard")
def reach(time_limit: float = REACH_TIME_LIMIT, random=None, environment_kwargs=None,
          grip: str = "weld") -> control.Environment:
    """Grab one randomly placed reachable hold from the start hold."""
    agent = four_limb()
    return climbing.environment(agent, climbing.reach_route(agent, REACH_REGION, ARMS),
                                climbing.reach_layout(agent, REACH_REGION, ARMS), time_limit, random,
                                environment_kwargs, Physics, reward_target="goal", grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def standard_route(time_limit: float = ROUTE_TIME_LIMIT, random=None, environment_kwargs=None,
                   grip: str = "weld") -> control.Environment:
    """Climb the report's standard route (Figure 17) hand over hand; only the initial pose is random."""
    return climbing.environment(four_limb(), load_route("standard"), None, time_limit, random, environment_kwargs,
                                Physics, grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def random_route(time_limit: float = RANDOM_ROUTE_TIME_LIMIT, random=None, environment_kwargs=None, grip: str = "weld",
                 n_holds: int = RANDOM_ROUTE_HOLDS) -> control.Environment:
    """Climb a reachable zig-zag of ``n_holds`` holds drawn from the task's seed every episode."""
    agent = four_limb()
    template = climbing.random_route(agent, ROUTE_REGION, n_holds, np.random.RandomState(0), ARMS)
    return climbing.environment(agent, template, climbing.random_route_layout(agent, ROUTE_REGION, n_holds, ARMS),
                                time_limit, random, environment_kwargs, Physics, grip=grip)
