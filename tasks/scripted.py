"""A scripted policy: the report's planner acting in a suite environment.

:class:`PlannerPolicy` maps a ``TimeStep`` to a normalised action by running the planner on
the environment's *actual* physics state, the way :mod:`stick_mj.physics` closes its loop:

1. read the pose ``q`` of the current pivot's rooting, the pivot's hold and the goal hold
   from the physics (:meth:`tasks.climbing.Physics.planner_pose`);
2. when the pivot or the goal changes, *replan*: the controller's global phase (NPRS for
   ``nprs-gd``) solves ``q*`` for the free effector's goal (and, for an agent with a neck,
   the neck goal of a :data:`~stick_mj.policy.NeckGoalSource`), and the commanded pose is
   reset to the actual one;
3. every tick, one planner tick from the actual pose gives ``dq`` (the report's blend of
   ``q* - q`` and the local phase, dq- and q-clamped). The local phase is the physics
   backend's mink step (:class:`stick_mj.physics.MinkLocalPhase`, ``local="mink"``,
   default) or the planner's kinematic gradient step (``local="gd"``, which stalls a few cm
   short of holds near the edge of the workspace, where the COM terms balance the end
   term). The commanded pose moves by
   it, kept within ``max_lead`` of the actual pose (as ``PhysicsBackend.realise``: a
   sagging arm is pushed on until the *actual* hand arrives, without wind-up);
4. :meth:`Scene.ctrl_for` turns the commanded pose into actuator targets and
   :meth:`Physics.ctrl_to_action` into the environment's normalised action.

Grasping is the environment's job (free hand within the reach tolerance of the goal), so
the policy never touches the grips.

The neck goal of ``two_arm`` defaults to :func:`bisector_neck`, a geometric choice (not the
report's CEM network): the neck sits below the midpoint of pivot and goal, where each arm
is at ``NECK_REACH`` of its length; pass ``neck_goal=stick_mj.policy.neck_goal_source()``
to use the trained networks instead.
"""

from __future__ import annotations

import math

import numpy as np

from stick_mj.physics import MinkLocalPhase, PhysicsOptions
from stick_mj.planner import Planner, make_controller
from stick_mj.policy import NeckGoalSource
from stick_mj.sampling import pivot_side
from tasks.climbing import Physics

NECK_REACH = 0.8
"""Fraction of an arm's length between its ends at the default neck goal."""


def bisector_neck(arm_length: float) -> NeckGoalSource:
    """Neck goal on the perpendicular bisector of pivot -> hand goal, below the line.

    With ``d`` the pivot-goal distance and ``r = NECK_REACH * arm_length``, the neck is the
    midpoint dropped by ``sqrt(max(r^2 - (d/2)^2, 0))`` on the lower side of the line, so
    each arm spans ``r`` (or is straight when the goal is farther than ``2 r``).
    """
    r = NECK_REACH * arm_length

    def source(pivot: np.ndarray, hand_goal: np.ndarray, holding: str) -> np.ndarray:
        pivot, hand_goal = np.asarray(pivot, dtype=float), np.asarray(hand_goal, dtype=float)
        half = 0.5 * (hand_goal - pivot)
        d = float(np.linalg.norm(half))
        normal = np.array([half[1], -half[0]]) / max(d, 1e-12)
        if normal[1] > 0:  # the lower side of the line
            normal = -normal
        return pivot + half + math.sqrt(max(r * r - d * d, 0.0)) * normal

    return source


class PlannerPolicy:
    """``policy(time_step) -> action`` for an environment of :mod:`tasks.suite`."""

    def __init__(self, physics: Physics, controller: str = "nprs-gd", seed: int = 0,
                 neck_goal: NeckGoalSource | None = None, max_lead: float = PhysicsOptions.max_lead,
                 local: str = "mink",
                 **controller_options: object):
        agent = physics.scene.agent
        self.physics = physics
        self.controller = make_controller(controller, agent, **controller_options)
        self.max_lead = max_lead
        self.rng = np.random.default_rng(seed)
        self.neck = next((n for n in agent.nodes if n not in agent.effectors), None)
        if self.neck is not None and neck_goal is None:
            neck_goal = bisector_neck(sum(agent.chains[0].lengths))
        self.neck_goal = neck_goal
        self.local = MinkLocalPhase(physics.scene, PhysicsOptions()) if local == "mink" else None
        self._targets: list[tuple[str, np.ndarray]] = []
        self._planners: dict[str, Planner] = {}
        self._plan_key: tuple | None = None
        self.q_cmd: np.ndarray | None = None

    def _planner(self, pivot: str) -> Planner:
        if pivot not in self._planners:
            if self.local is None:
                self._planners[pivot] = Planner(self.physics.rooting(), self.controller)
            else:
                self._planners[pivot] = Planner(self.physics.rooting(), self.controller, local_phase=self._mink)
        return self._planners[pivot]

    def __call__(self, time_step: object = None) -> np.ndarray:
        physics = self.physics
        rooting = physics.rooting()
        q, pivot_position = physics.planner_pose()
        goal, free = physics.goal_position(), physics.free_effector()
        if goal is None or free is None:  # finished (or nothing to reach): hold the pose
            return physics.ctrl_to_action(physics.scene.ctrl_for(physics.data.ptr, rooting, q))
        planner = self._planner(rooting.pivot)
        planner.set_state(q[None], pivot_position[None], pivot_side(physics.scene.agent, rooting.pivot))
        key = (rooting.pivot, physics.goal)
        if key != self._plan_key:
            targets = [(free, goal[None])]
            if self.neck is not None:
                neck = self.neck_goal(pivot_position, goal, rooting.pivot)
                targets.insert(0, (self.neck, np.asarray(neck)[None]))
            planner.set_task(targets)
            self._targets = [(node, g[0]) for node, g in targets]
            planner.replan(self.rng)
            self._plan_key = key
            self.q_cmd = q.copy()
        dq = planner.step()[0] - q
        self.q_cmd = np.clip(rooting.clamp(self.q_cmd + dq), q - self.max_lead, q + self.max_lead)
        return physics.ctrl_to_action(physics.scene.ctrl_for(physics.data.ptr, rooting, self.q_cmd))


    def _mink(self, planner: Planner) -> np.ndarray:
        q = self.local.step(self.physics.data.ptr, planner.rooting, self._targets, float(planner.task.com_target_x[0]))
        return (q - planner.q[0])[None]


def run_episode(env, policy: PlannerPolicy) -> tuple[bool, int]:
    """Play one episode; ``(finished, control steps)``."""
    time_step = env.reset()
    steps = 0
    while not time_step.last():
        time_step = env.step(policy(time_step))
        steps += 1
    return env.task.finished, steps
