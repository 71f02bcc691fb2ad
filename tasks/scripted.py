"""A scripted policy: the report's planner acting in a suite environment.

:class:`PlannerPolicy` maps a ``TimeStep`` to a normalised action with the same loop as the
physics backend (:class:`stick_mj.simulation.physics_body.PhysicsBody`), but acting through the
environment's actions instead of stepping the simulation itself:

1. the policy keeps a *reference* pose ``q_ref`` in the current pivot's rooting (the
   planner's intended motion); at the start and after every pivot switch it is the actual
   pose (:meth:`tasks.climbing.Physics.planner_pose`);
2. when the pivot or the target hold changes, *replan*: the controller's global phase (NPRS
   for ``nprs-gd``) solves ``q*`` for the free effector's target (and, for an agent with a
   neck, the neck goal of a :data:`~stick_mj.planning.neck_goals.NeckGoal`);
3. every step, one planner tick moves ``q_ref`` (the report's blend of ``q* - q_ref`` and the
   local phase, dq- and q-clamped). The local phase is the backend's mink step
   (:class:`stick_mj.simulation.physics_body.MinkLocalPhase`, ``local="mink"``, default; started from
   ``q_ref`` placed at the actual pivot with the actual hand angles, as
   ``PhysicsBody.local_step``) or the planner's kinematic gradient step (``local="gd"``);
4. the servo: ``bias <- clip(bias + k_i (q_ref - q), +-max_bias)`` (the backend's integral
   term, ``PhysicsOptions.integral_gain`` / ``max_bias``, which removes the sag of a pure
   position servo under gravity), ``q_cmd = clamp(q_ref + bias)``; :meth:`Scene.ctrl_for`
   turns ``q_cmd`` into actuator targets (a free hand keeps the wrist angle it had when it
   let go) and :meth:`Physics.ctrl_to_action` into the environment's normalised action.

Grasping is the environment's job (a free hand within the reach tolerance of its goal), so
the policy never touches the grips. When the goal is on the wrong side of the pivot the
policy first *matches hands* (report 3.8): its target is the pivot's own hold, which the
environment lets the free hand grab (see :mod:`tasks.climbing`). The neck goal of
``two_arm`` is the controller's (:attr:`stick_mj.planning.planner.Controller.neck_goal`: for
``controller="cem"``, the report's 3.9 controller, the CEM-trained networks with the
heuristic for matching moves, exactly as ``stick-mj climb --controller cem``), else the
geometric :func:`~stick_mj.planning.neck_goals.default_neck_goal` the route follower uses; a
``neck_goal`` passed here overrides both.

:class:`StancePolicy` is the stance climber (:mod:`stick_mj.climbers.stance`) acting in a stance
task (:class:`tasks.climbing.StanceClimb`, the four_limb domain): the same
:class:`~stick_mj.climbers.stance.StanceFollower` (its global phase, paths, statics check and
placing) and the same servo with its statics feed-forward
(:class:`~stick_mj.simulation.stance_bodies.PhysicsStanceBody`), driven one environment step per
tick through the climber protocol (``tick`` / ``ticked``); the environment steps the
simulation and applies the grips and footholds by the same rules, so the policy only waits
for a limb to be let go of and reads where it stands. :func:`scripted_policy` picks the
policy a task needs.
"""

from __future__ import annotations

from dataclasses import replace

import dm_env
import numpy as np

from stick_mj.climbers.stance import StanceFollower, StanceOptions
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.neck_goals import NeckGoal, default_neck_goal
from stick_mj.planning.planner import Planner, make_controller
from stick_mj.simulation.physics_body import MinkLocalPhase, PhysicsOptions, Servo
from stick_mj.simulation.scene import mj_name
from stick_mj.simulation.stance_bodies import PhysicsStanceBody
from tasks.climbing import Physics, StanceClimb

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


class _EnvironmentBody(PhysicsStanceBody):
    """The stance climber's physics body inside an environment: the environment steps the
    simulation and grips, lets go and stands by its rules (:class:`StanceClimb`); the body
    turns references into actuator targets (servo and statics feed-forward) and reads the state."""

    def __init__(self, physics: Physics, task: StanceClimb, follower_route, poser):
        super().__init__(physics.scene.agent, follower_route, poser, scene=physics.scene, data=physics.data.ptr)
        self.model = physics.model.ptr
        self.task = task
        self.monitor = physics.scene.grip_monitor()

    def reset(self, q, root, stance, points):
        d, s = self.data, self.scene
        self.on, self.placed = dict(self.task.held), {e: self.effector_position(e) for e in self.task.held}
        self._bias = np.zeros(len(q))
        self._ankles = {self.model.actuator(mj_name("wrist", foot)).id:
                        float(d.qpos[self.model.jnt_qposadr[self.model.joint(mj_name("wrist", foot)).id]])
                        for foot in self.agent.feet}
        self.ticks = 0
        return s.pose(d, s.canonical)

    def targets(self, q: np.ndarray) -> np.ndarray:
        """Actuator targets for the reference ``q``, the feed-forward over what the environment holds."""
        self.on = dict(self.task.held)
        return self._targets(q)

    def release(self, effector: str, hold: str) -> bool:
        if effector in self.task.held:
            return False  # the environment lets go once the rest of the stance holds the body
        self.placed.pop(effector, None)
        return True

    def grab(self, hand: str, hold: str) -> None:
        self.placed[hand] = self.effector_position(hand)

    def move_foot(self, foot: str, source: str | None, target: str, point: np.ndarray) -> None:
        return None  # the environment switches the footholds, by the same rule

    def landed(self, foot: str, hold: str, point: np.ndarray) -> bool:
        if self.task.held.get(foot) == hold:
            self.placed[foot] = self.effector_position(foot)
            return True
        return False


class StancePolicy:
    """``policy(time_step) -> action`` for a stance task: the stance climber, one tick per step
    (module docstring). ``run_record`` of the last episode: :attr:`follower`'s."""

    def __init__(self, env, controller: str = "nprs-gd", seed: int = 0, options: StanceOptions | None = None):
        if not isinstance(env.task, StanceClimb):
            raise field_error(PlannerError, "stance policy", "task", type(env.task).__name__,
                              "needs a stance task (a route with stances)")
        self.env, self.seed = env, seed
        self.options = replace(options or StanceOptions(), sampler=controller)
        self.follower: StanceFollower | None = None
        self._climbing = False
        self._reference: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the episode: the next call starts a new climb from the body as it is."""
        self.follower = self._reference = None
        self._climbing = False

    def _start(self) -> None:
        physics, task = self.env.physics, self.env.task
        route = task.route_now(physics)
        body = _EnvironmentBody(physics, task, route, task.planner.poser)
        self.follower = StanceFollower(body, route, seed=self.seed, options=self.options)
        self._climbing = True
        self._advance()

    def _advance(self) -> None:
        """The climber's next reference; once it stops (finished, stuck, out of its move budget) the
        last one is held."""
        climber = self.follower
        if climber.decide() is not None or climber.over_budget():
            self._climbing = False
        else:
            self._reference = climber.tick().q

    def __call__(self, time_step: dm_env.TimeStep | None = None) -> np.ndarray:
        """The action for the environment's current state (a ``FIRST`` step starts a new climb)."""
        if time_step is not None and time_step.first() or self.follower is None:
            self.reset()
            self._start()
        elif self._climbing:
            self.follower.ticked(self.follower.body.observe(self._reference))
            self._advance()
        body = self.follower.body
        return self.env.physics.ctrl_to_action(body.targets(self._reference))


def scripted_policy(env, controller: str = "nprs-gd", seed: int = 0):
    """The scripted policy of ``env``'s task: :class:`StancePolicy` for a stance task, else
    :class:`PlannerPolicy` on its physics."""
    if isinstance(env.task, StanceClimb):
        return StancePolicy(env, controller, seed)
    return PlannerPolicy(env.physics, controller, seed)
