"""A scripted policy: the report's planner acting in a suite environment.

:class:`PlannerPolicy` maps a ``TimeStep`` to a normalised action by running the planner on
the environment's *actual* physics state, the way :mod:`stick_mj.physics` closes its loop:

1. read the pose ``q`` of the current pivot's rooting, the pivot's hold and the goal hold
   from the physics (:meth:`tasks.climbing.Physics.planner_pose`);
2. when the pivot or the goal changes, *replan*: the controller's global phase (NPRS for
   ``nprs-gd``) solves ``q*`` for the free effector's goal (and, for an agent with a neck,
   the neck goal of a :data:`~stick_mj.planner.NeckGoal`), and the commanded pose is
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

When the goal is on the wrong side of the pivot the policy first *matches hands* (report
3.8): its target is the pivot's own hold, which the environment lets the free hand grab
(see :mod:`tasks.climbing`). The neck goal of ``two_arm`` is the planner's
:func:`~stick_mj.planner.default_neck_goal` (a geometric heuristic, as the route follower
uses, not the report's CEM network); any :data:`~stick_mj.planner.NeckGoal` can be passed.
"""

from __future__ import annotations

import numpy as np

from stick_mj.physics import MinkLocalPhase, PhysicsOptions
from stick_mj.planner import NeckGoal, Planner, default_neck_goal, make_controller
from stick_mj.sampling import pivot_side
from tasks.climbing import Physics


class PlannerPolicy:
    """``policy(time_step) -> action`` for an environment of :mod:`tasks.suite`."""

    def __init__(self, physics: Physics, controller: str = "nprs-gd", seed: int = 0,
                 neck_goal: NeckGoal | None = None, max_lead: float = PhysicsOptions.max_lead,
                 local: str = "mink",
                 **controller_options: object):
        agent = physics.scene.agent
        self.physics = physics
        self.controller = make_controller(controller, agent, **controller_options)
        self.max_lead = max_lead
        self.rng = np.random.default_rng(seed)
        self.neck = next((n for n in agent.nodes if n not in agent.effectors), None)
        self.neck_goal = neck_goal or default_neck_goal(agent)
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
        free = physics.free_effector()
        if physics.goal is None or free is None:  # finished (or nothing to reach): hold the pose
            return physics.ctrl_to_action(physics.scene.ctrl_for(physics.data.ptr, rooting, q))
        # the report's matching hands: a goal across the pivot is reached via the pivot's hold
        hold = physics.active_holds()[rooting.pivot] if physics.matching() else physics.goal
        goal = physics.hold_position(hold)
        planner = self._planner(rooting.pivot)
        side = pivot_side(physics.scene.agent, rooting.pivot)
        planner.set_state(q[None], pivot_position[None], side)
        key = (rooting.pivot, hold)
        if key != self._plan_key:
            targets = [(free, goal[None])]
            if self.neck is not None:
                neck = self.neck_goal(pivot_position, goal, side)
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
