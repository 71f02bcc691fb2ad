"""A scripted policy: the report's planner acting in a suite environment.

:class:`PlannerPolicy` maps a ``TimeStep`` to a normalised action with the same loop as the
physics backend (:class:`stick_mj.physics.PhysicsBackend`), but acting through the
environment's actions instead of stepping the simulation itself:

1. the policy keeps a *reference* pose ``q_ref`` in the current pivot's rooting (the
   planner's intended motion); at the start and after every pivot switch it is the actual
   pose (:meth:`tasks.climbing.Physics.planner_pose`);
2. when the pivot or the target hold changes, *replan*: the controller's global phase (NPRS
   for ``nprs-gd``) solves ``q*`` for the free effector's target (and, for an agent with a
   neck, the neck goal of a :data:`~stick_mj.neck_goals.NeckGoal`);
3. every step, one planner tick moves ``q_ref`` (the report's blend of ``q* - q_ref`` and the
   local phase, dq- and q-clamped). The local phase is the backend's mink step
   (:class:`stick_mj.physics.MinkLocalPhase`, ``local="mink"``, default; started from
   ``q_ref`` placed at the actual pivot with the actual hand angles, as
   ``PhysicsBackend.local_step``) or the planner's kinematic gradient step (``local="gd"``);
4. the servo: ``bias <- clip(bias + k_i (q_ref - q), +-max_bias)`` (the backend's integral
   term, ``PhysicsOptions.integral_gain`` / ``max_bias``, which removes the sag of a pure
   position servo under gravity), ``q_cmd = clamp(q_ref + bias)``; :meth:`Scene.ctrl_for`
   turns ``q_cmd`` into actuator targets (a free hand keeps the wrist angle it had when it
   let go) and :meth:`Physics.ctrl_to_action` into the environment's normalised action.

Grasping is the environment's job (a free hand within the reach tolerance of its goal), so
the policy never touches the grips. When the goal is on the wrong side of the pivot the
policy first *matches hands* (report 3.8): its target is the pivot's own hold, which the
environment lets the free hand grab (see :mod:`tasks.climbing`). The neck goal of
``two_arm`` is the controller's (:attr:`stick_mj.planner.Controller.neck_goal`: for
``controller="cem"``, the report's 3.9 controller, the CEM-trained networks with the
heuristic for matching moves, exactly as ``stick-mj climb --controller cem``), else the
geometric :func:`~stick_mj.neck_goals.default_neck_goal` the route follower uses; a
``neck_goal`` passed here overrides both.
"""

from __future__ import annotations

import dm_env
import numpy as np

from stick_mj.exceptions import PlannerError, field_error
from stick_mj.neck_goals import NeckGoal, default_neck_goal
from stick_mj.physics import MinkLocalPhase, PhysicsOptions, Servo
from stick_mj.planner import Planner, make_controller
from tasks.climbing import Physics

LOCAL_PHASES = ("mink", "gd")


class PlannerPolicy:
    """``policy(time_step) -> action`` for an environment of :mod:`tasks.suite`."""

    def __init__(self, physics: Physics, controller: str = "nprs-gd", seed: int = 0,
                 neck_goal: NeckGoal | None = None, local: str = "mink", options: PhysicsOptions | None = None,
                 **controller_options: object):
        if local not in LOCAL_PHASES:
            raise field_error(PlannerError, "scripted policy", "local", local, f"must be one of {LOCAL_PHASES}")
        agent = physics.scene.agent
        self.physics = physics
        self.options = options or PhysicsOptions()
        self.controller = make_controller(controller, agent, **controller_options)
        self.rng = np.random.default_rng(seed)
        self.neck = next((n for n in agent.nodes if n not in agent.effectors), None)
        self.neck_goal = neck_goal or self.controller.neck_goal or default_neck_goal(agent)
        self.local = MinkLocalPhase(physics.scene, self.options) if local == "mink" else None
        self.servo = Servo(physics.scene, self.options, self.local)
        self._targets: list[tuple[str, np.ndarray]] = []
        self._planners: dict[str, Planner] = {}
        self._plan_key: tuple | None = None
        self._pivot: str | None = None

    def _planner(self, pivot: str) -> Planner:
        if pivot not in self._planners:
            local = {} if self.local is None else {"local_phase": self._mink}
            self._planners[pivot] = Planner(self.physics.rooting(), self.controller, **local)
        return self._planners[pivot]

    def reset(self) -> None:
        """Forget the episode: the next call starts from the body as it is and replans."""
        self._pivot = self._plan_key = None

    def __call__(self, time_step: dm_env.TimeStep | None = None) -> np.ndarray:
        """The action for the environment's current state (a ``FIRST`` step resets the policy)."""
        if time_step is not None and time_step.first():
            self.reset()
        physics, servo = self.physics, self.servo
        data = physics.data.ptr
        rooting = physics.rooting()
        q, pivot_position = physics.planner_pose()
        if rooting.pivot != self._pivot:  # start or pivot switch: take the body as it is
            self._pivot = rooting.pivot
            servo.reset(rooting, q, data, physics.active_holds())
        free = physics.free_effector()
        if physics.goal is not None and free is not None:
            # the report's matching hands: a goal across the pivot is reached via the pivot's hold
            hold = physics.active_holds()[rooting.pivot] if physics.matching() else physics.goal
            planner = self._planner(rooting.pivot)
            side = physics.side(rooting.pivot)
            planner.set_state(servo.q_ref[None], pivot_position[None], side)
            if (rooting.pivot, hold) != self._plan_key:
                goal = physics.hold_position(hold)
                targets = [(free, goal)]
                if self.neck is not None:
                    targets.insert(0, (self.neck, np.asarray(self.neck_goal(pivot_position, goal, side))))
                planner.set_task([(node, g[None]) for node, g in targets])
                self._targets = targets
                planner.replan(self.rng)
                self._plan_key = (rooting.pivot, hold)
            servo.q_ref = planner.step()[0].copy()
        servo.track(q)
        return physics.ctrl_to_action(servo.ctrl(data))

    def _mink(self, planner: Planner) -> np.ndarray:
        """The servo's mink step from the reference placed at the actual pivot (dq, ``(1, n)``)."""
        dq = self.servo.local_step(self.physics.data.ptr, planner.pivot[0], self._targets,
                                   float(planner.task.com_target_x[0]))
        return dq[None]


def run_episode(env, policy: PlannerPolicy) -> tuple[bool, int]:
    """Play one episode; ``(finished, control steps)``."""
    time_step = env.reset()
    steps = 0
    while not time_step.last():
        time_step = env.step(policy(time_step))
        steps += 1
    return env.task.finished, steps
