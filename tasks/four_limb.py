"""The four_limb domain: the human-like stick figure climbing on four limbs (docs/humanoid.md).

The figure is ``stick_mj.world.agents.humanoid`` (torso, two 2R arms at the neck, two 2R legs at
the hip, human proportions and joint ranges; 1 m tall) and the rules are the stance
climber's (:class:`tasks.climbing.StanceClimb`): every task is a route of *stances*, one
limb moving at a time; hands hold by grips, feet stand on holds by contact (they push and
rub, never pull); a move starts once the rest of the stance holds the body. Its actuators are
the wrists and ankles, the neck and hip junctions (unbounded) and the elbows and knees
(bounded); the shoulders and hips are limited by angle-limit tendons.

Tasks (all tagged ``benchmarking`` and ``hard``): ``reach`` (one move of the right hand from the
ladder's start stance to a goal drawn every episode), ``standard_route`` (the ladder,
assets/routes/ladder.json, 12 moves), ``random_route`` (a ladder of ``n_holds`` moves jittered
every episode) and ``random_wall`` (the wall of ``stick-mj random-wall --seed wall_seed --height
height`` along the stances plan-route finds on it, :func:`stick_mj.planning.walls.random_wall_plan`,
planned once per process and wall). Their holds, goals, jitters and time limits: the four_limb
table of docs/tasks.md.
"""

from __future__ import annotations

import functools

import numpy as np
from dm_control.rl import control
from dm_control.utils import containers

from stick_mj.infra.exceptions import RouteError, field_error
from stick_mj.infra.io_policy import SEED_RANGE
from stick_mj.planning.walls import LADDER_START, ladder_holds, ladder_route, random_wall_plan
from stick_mj.world.agents import humanoid
from stick_mj.world.routes import Route, load_route
from tasks import climbing, climbing_physics

SUITE = containers.TaggedTasks()

REACH_TIME_LIMIT = 20.0
ROUTE_TIME_LIMIT = 300.0
RANDOM_ROUTE_TIME_LIMIT = 100.0
RANDOM_ROUTE_HOLDS = 4
RANDOM_WALL_TIME_LIMIT = 600.0
"""A 3 m wall's 55-65 moves at ~1.2 s each, with room."""
REACH_RISE = (0.08, 0.18)
REACH_SIDE = 0.05
"""Where reach's goal is drawn: this far above the right hand's start hold (m), and across."""


class Physics(climbing_physics.Physics):
    """four_limb physics: the climbing accessors plus the neck and the hip."""

    def neck_position(self) -> np.ndarray:
        """Where the arms and the torso meet."""
        return self.data.site_xpos[self.scene.node_site["neck"]][[0, 2]].copy()

    def hip_position(self) -> np.ndarray:
        """Where the torso and the legs meet."""
        return self.data.site_xpos[self.scene.node_site["hip"]][[0, 2]].copy()


def reach_route() -> Route:
    """Template of ``reach``: the ladder's start holds and a ``goal`` for the right hand."""
    ladder = ladder_holds(6)
    holds = {h: tuple(ladder[h]) for h in LADDER_START.values()}
    start_hold = holds[LADDER_START["right_hand"]]
    holds["goal"] = (start_hold[0], start_hold[1] + REACH_RISE[1])
    return Route("reach", holds, dict(LADDER_START), ("goal",), source="<reach>",
                 stances=({**LADDER_START, "right_hand": "goal"},))


def reach_layout(random: np.random.RandomState) -> dict:
    holds = dict(reach_route().holds)
    x, z = holds[LADDER_START["right_hand"]]
    holds["goal"] = (x + random.uniform(-REACH_SIDE, REACH_SIDE), z + random.uniform(*REACH_RISE))
    return holds


@SUITE.add("benchmarking", "hard")
def reach(*, time_limit: float = REACH_TIME_LIMIT, random=None, environment_kwargs=None,
          grip: str = "weld") -> control.Environment:
    """Move the right hand to one randomly placed hold, the other three limbs holding."""
    return climbing.environment(humanoid(), reach_route(), layout=reach_layout, time_limit=time_limit, random=random,
                                environment_kwargs=environment_kwargs, physics_class=Physics, reward_target="goal",
                                grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def standard_route(*, time_limit: float = ROUTE_TIME_LIMIT, random=None, environment_kwargs=None,
                   grip: str = "weld") -> control.Environment:
    """Climb the standard humanoid route (ladder.json, 12 moves); only the initial pose is random."""
    return climbing.environment(humanoid(), load_route("ladder"), time_limit=time_limit, random=random,
                                environment_kwargs=environment_kwargs, physics_class=Physics, grip=grip)


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def random_route(*, time_limit: float = RANDOM_ROUTE_TIME_LIMIT, random=None, environment_kwargs=None,
                 grip: str = "weld",
                 n_holds: int = RANDOM_ROUTE_HOLDS) -> control.Environment:
    """Climb a ladder of ``n_holds`` moves whose holds are jittered from the task's seed every episode."""
    if isinstance(n_holds, bool) or not isinstance(n_holds, int) or n_holds < 1:
        raise field_error(RouteError, "random_route", "n_holds", n_holds, "must be a whole number >= 1")
    template = ladder_route(n_holds, name=f"random{n_holds}")
    rows = len(template.holds) // 2

    def layout(random: np.random.RandomState) -> dict:
        return {h: tuple(p) for h, p in ladder_holds(rows, random).items()}

    return climbing.environment(humanoid(), template, layout=layout, time_limit=time_limit, random=random,
                                environment_kwargs=environment_kwargs, physics_class=Physics, grip=grip)


@functools.lru_cache(maxsize=8)
def planned_wall(wall_seed: int, height: float) -> Route:
    """The planned route of the random wall ``wall_seed`` (cached: the conformance tests load a task
    many times)."""
    return random_wall_plan(humanoid(), wall_seed, height)[1].route


@SUITE.add("benchmarking", "hard", "no_reward_visualization")
def random_wall(*, time_limit: float = RANDOM_WALL_TIME_LIMIT, random=None, environment_kwargs=None, grip: str = "weld",
                wall_seed: int = 0, height: float = 3.0) -> control.Environment:
    """Climb the random climbing wall ``wall_seed`` along its planned stances; only the initial pose is random."""
    lo, hi = SEED_RANGE
    if isinstance(wall_seed, bool) or not isinstance(wall_seed, int) or not lo <= wall_seed <= hi:
        raise field_error(RouteError, "random_wall", "wall_seed", wall_seed, f"must be a whole number {lo}-{hi}")
    if isinstance(height, bool) or not isinstance(height, (int, float)) or not 0.5 <= height <= 20.0:
        raise field_error(RouteError, "random_wall", "height", height, "must be 0.5-20 m")
    return climbing.environment(humanoid(), planned_wall(wall_seed, float(height)), time_limit=time_limit,
                                random=random, environment_kwargs=environment_kwargs, physics_class=Physics, grip=grip)
