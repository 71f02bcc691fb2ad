"""Scripted policies: the project's climbers acting in a suite environment, one control step per tick.

:class:`PlannerPolicy` is the route follower (:class:`~stick_mj.climbers.follower.RouteFollower`,
any report controller of the registry, :func:`~stick_mj.climbers.registry.make_climber`) driven
through the climber protocol (``decide`` / ``over_budget`` / ``tick`` / ``ticked``, what the one
climb loop does) on :class:`EnvironmentRootedBody`, a rooted body over the environment's
:class:`~tasks.climbing.Physics`: the climber's goal selection, matching hands, neck goals, replans
and blend are the follower's own, the body's servo (:class:`~stick_mj.simulation.servo.Servo`:
``bias <- clip(bias + k_i (q_ref - q), +-max_bias)``, ``q_cmd = clamp(q_ref + bias)``) and local phase
(:class:`~stick_mj.simulation.servo.MinkLocalPhase`, ``local="mink"``; ``local="gd"``: the
planner's gradient step) are the physics body's. Playing a tick's reference only records the servo's
actuator targets; :meth:`tasks.climbing_physics.Physics.ctrl_to_action` makes them the action, and the
environment steps the simulation when the action is played. Grasping is the environment's rule (a
free hand within the reach tolerance of its goal, or of the pivot's hold when the goal is across
the pivot): the body reports a hold *reached* once the environment has taken it, and the
follower's grasp only switches the body's pivot (the reference restarts from the actual pose in the
new pivot's rooting).

The hanging climber (``hang``) and the model-predictive one (``mpc``) are refused with a one-line
:class:`~stick_mj.infra.exceptions.PlannerError`: they control the body inside a control tick (a
wrist torque over the physics steps and a catch at the step the hand turns; actuator targets per
physics step), which one action per control step cannot express.

:class:`StancePolicy` is the stance climber (:mod:`stick_mj.climbers.stance`) acting in a stance
task (:class:`tasks.climbing.StanceClimb`, the four_limb domain): the same
:class:`~stick_mj.climbers.stance.StanceFollower` and the same servo with its statics feed-forward
(:class:`~stick_mj.simulation.stance_bodies.PhysicsStanceBody`), driven one environment step per
tick through the same protocol; the environment grips, lets go and stands by the same rules, so
the policy only waits for a limb to be let go of and reads where it stands.
:func:`scripted_policy` picks the policy a task needs.
"""

from __future__ import annotations

import math
from dataclasses import replace

import dm_env
import mujoco
import numpy as np

from stick_mj.climbers.base import Stop
from stick_mj.climbers.follower import FollowOptions, RouteFollower
from stick_mj.climbers.registry import check_climber, climber_options, make_climber
from stick_mj.climbers.stance import StanceFollower, StanceOptions
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.neck_goals import NeckGoal
from stick_mj.simulation.body import JointStep, Reference
from stick_mj.simulation.scene import mj_name
from stick_mj.simulation.servo import MinkLocalPhase, PhysicsOptions, Servo
from stick_mj.simulation.stance_bodies import PhysicsStanceBody
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import beyond_limits
from tasks.climbing import Physics, StanceClimb, placed_route
from tasks.climbing_physics import SuiteBodyState

LOCAL_PHASES = ("mink", "gd")

WITHIN_TICK = {
    "hang": "a wrist torque over the physics steps of a tick and a catch at the step the hand turns",
    "mpc": "actuator targets planned for every physics step",
}
"""The climbers that control the body inside a control tick, and what they need there."""


def check_scripted(controller: str) -> None:
    """A one-line :class:`PlannerError` for a climber the suite's actions cannot drive (:data:`WITHIN_TICK`),
    and for ``ppo``, which is a suite policy already."""
    if controller == "ppo":
        raise field_error(PlannerError, "scripted policy", "controller", controller,
                          "is a learned suite policy: play tasks.learned.LearnedPolicy.load(FILE) in the environment")
    if controller in WITHIN_TICK:
        raise field_error(PlannerError, "scripted policy", "controller", controller,
                          f"needs {WITHIN_TICK[controller]}, which one suite action per control step cannot express")


class EnvironmentRootedBody(SuiteBodyState):
    """A :class:`~stick_mj.simulation.bodies.RootedBody` over a suite environment's physics: the route
    follower's body when the environment steps the simulation (module docstring).

    :meth:`apply` of a :class:`JointStep` moves the reference and records the servo's actuator
    targets in :attr:`ctrl` (the action the policy plays); :meth:`reached` is True once the
    environment's own grasp rule has put ``effector`` on ``hold``, and :meth:`grasp` checks that it
    did and switches the pivot.
    """

    name = "physics"

    def __init__(self, physics: Physics, route: Route, *, options: PhysicsOptions | None = None,
                 local: str = "mink"):
        if local not in LOCAL_PHASES:
            raise field_error(PlannerError, "scripted policy", "local", local, f"must be one of {LOCAL_PHASES}")
        self.physics, self.route = physics, route
        self.scene = physics.scene
        self.agent = physics.scene.agent
        self.options = options or PhysicsOptions()
        self.local = MinkLocalPhase(self.scene, self.options) if local == "mink" else None
        self.servo = Servo(self.scene, self.options, self.local)
        self.rooting: Rooting | None = None
        self.ctrl: np.ndarray | None = None
        """The actuator targets of the last tick played (None before the first)."""
        self.stop_reason = ""  # the environment ends the episode, not the body
        self.violations = 0
        """Ticks that found an actual joint beyond its range by more than ``options.limit_tolerance``."""
        m = physics.model.ptr
        limited = m.jnt_limited.astype(bool) & (m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        self._limited_adr, self._limited_range = m.jnt_qposadr[limited], m.jnt_range[limited]
        self.start_events()

    @property
    def data(self) -> mujoco.MjData:
        return self.physics.data.ptr

    def rooting_at(self, pivot: str) -> Rooting:
        return self.physics.rooting(pivot)

    def reset(self, pivot: str, q: np.ndarray, grips: dict[str, str]) -> None:
        """Take the body as the environment placed it (``q`` is not used: the environment drew the
        start pose), the reference on the actual pose."""
        held = self.physics.active_holds()
        if held.get(pivot) != grips.get(pivot):
            raise field_error(PlannerError, "scripted policy", "start", grips,
                              f"the environment holds {held}, not the pivot {pivot} on {grips.get(pivot)}")
        self.rooting = self.rooting_at(pivot)
        self.servo.reset(self.rooting, self.actual_pose()[0], self.data, held)
        self.start_events()
        self.ctrl = None
        self.violations = 0

    def reference_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.servo.q_ref.copy(), self.effector_position(self.rooting.pivot)

    def actual_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.scene.pose(self.data, self.rooting)

    def local_step(self, targets: list[tuple[str, np.ndarray]], com_target_x: float,
                   relaxing: bool) -> np.ndarray | None:
        """The mink step from the reference placed at the actual pivot (None with ``local="gd"``)."""
        if self.local is None:
            return None
        pivot = self.effector_position(self.rooting.pivot)
        return self.servo.local_step(self.data, pivot, [] if relaxing else targets, com_target_x)

    def reached(self, effector: str, hold: str) -> bool:
        """Whether the environment has let ``effector`` take ``hold`` (its grasp rule)."""
        return self.physics.active_holds().get(effector) == hold

    def grasp(self, effector: str, hold: str, release: str | None, at_once: bool = False) -> None:
        """The environment's grasp, taken: ``effector`` holds ``hold``; releasing the pivot switches
        it to ``effector`` (the reference restarts from the actual pose in its rooting)."""
        if not self.reached(effector, hold):
            raise field_error(PlannerError, "scripted policy", "grasp", f"{effector} on {hold}",
                              "only the environment grasps: it has not taken that hold")
        self.note_grips()
        if release == self.rooting.pivot:
            self.rooting = self.rooting_at(effector)
            self.servo.reset(self.rooting, self.actual_pose()[0], self.data, self.physics.active_holds())

    def in_step(self, effector: str | None, hold: str | None) -> bool:
        """Whether the environment's grips are the climber's: the pivot holds, or ``effector`` has
        just taken ``hold`` (the grasp the climber is about to take). False when the environment
        grasped or let go on its own (a matching grab the climber did not plan, a broken grip)."""
        held = self.physics.active_holds()
        return self.rooting.pivot in held or (effector is not None and held.get(effector) == hold)

    def apply(self, reference: Reference) -> bool:
        """Move the reference by the step's ``dq`` and record the servo's targets (:attr:`ctrl`);
        the environment plays them."""
        if not isinstance(reference, JointStep):
            raise field_error(PlannerError, "scripted policy", "reference", type(reference).__name__,
                              "a suite action per control step plays joint steps only")
        self.servo.move(np.asarray(reference.dq, dtype=float))
        self.servo.track(self.actual_pose()[0])
        self.ctrl = self.servo.ctrl(self.data)
        self.note_grips()
        self.violations += beyond_limits(self.data.qpos[self._limited_adr], self._limited_range,
                                         self.options.limit_tolerance)
        return True

    def idle(self) -> JointStep:
        return JointStep(np.zeros_like(self.servo.q_ref))

    def summary_fields(self) -> dict:
        failures = 0 if self.local is None else self.local.failures
        return {"joint_limit_violations": self.violations, "mink_failures": failures, "grip": self.scene.options.grip}


class PlannerPolicy:
    """``policy(time_step) -> action`` for an environment of :mod:`tasks.suite`: a route follower
    of the registry, one tick per step (module docstring). ``follower``: the current episode's climber."""

    def __init__(self, physics: Physics, controller: str = "nprs-gd", seed: int = 0,
                 neck_goal: NeckGoal | None = None, local: str = "mink", options: PhysicsOptions | None = None,
                 **controller_options: object):
        check_scripted(controller)
        route = physics.scene.route
        check_climber(controller, physics.scene.agent, route)
        climber_options(controller, physics.scene.agent, controller_options or None)  # bad options fail here
        self.physics, self.controller, self.seed = physics, controller, seed
        self.overrides = dict(controller_options) or None
        self.follow = FollowOptions(neck_goal=neck_goal)
        self.body = EnvironmentRootedBody(physics, route, options=options, local=local)
        self.follower: RouteFollower | None = None
        self._climbing = False

    def reset(self) -> None:
        """Forget the episode: the next call starts a new climb from the body as it is."""
        self.follower = None
        self._climbing = False

    def _start(self, sequence: tuple[str, ...] | None = None) -> None:
        """A new climb from the environment's state: its holds, its grips, the goals left (all of
        the route's at an episode's start)."""
        physics = self.physics
        route = placed_route(physics.scene.route, physics)
        route = replace(route, start=physics.active_holds(), sequence=route.sequence if sequence is None else sequence)
        self.body.route = route
        self.follower = make_climber(self.controller, self.body, route, seed=self.seed, follow_options=self.follow,
                                     overrides=self.overrides)
        self._climbing = True

    def _left(self) -> tuple[str, ...]:
        """The goals the environment has not yet given: the follower's queue without its matching
        move, and without the goal the environment already took."""
        f = self.follower
        queue = list(f.queue[1:] if f.move is not None and f.move.matching else f.queue)
        if queue and queue[0] != self.physics.goal:
            queue.pop(0)
        return tuple(queue)

    def _advance(self) -> None:
        """Play the follower's next tick; once it has stopped (finished, stuck, out of its move
        budget) the last reference is held."""
        f, body = self.follower, self.body
        if self._climbing and f.decide() is None and not f.over_budget():
            reference = f.tick()
            if not isinstance(reference, Stop):
                body.apply(reference)
                return
        self._climbing = False
        body.apply(body.idle())

    def __call__(self, time_step: dm_env.TimeStep | None = None) -> np.ndarray:
        """The action for the environment's current state (a ``FIRST`` step starts a new climb)."""
        if time_step is not None and time_step.first() or self.follower is None:
            self._start()
        else:
            f = self.follower
            if self._climbing:
                f.ticked(True)
            effector, hold = (None, None) if f.move is None else (f.move.effector, f.move.hold)
            if self.physics.active_holds() and not self.body.in_step(effector, hold):
                self._start(self._left())  # the environment grasped on its own: climb on from where it is
        self._advance()
        return self.physics.ctrl_to_action(self.body.ctrl)


def run_episode(env, policy) -> tuple[bool, int]:
    """Play one episode; ``(finished, control steps)``."""
    time_step = env.reset()
    steps = 0
    while not time_step.last():
        time_step = env.step(policy(time_step))
        steps += 1
    return env.task.finished, steps


class _StanceEnvironmentBody(PhysicsStanceBody):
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
        # no re-seats: the environment lets go of the route's next limb only, so a foot lifted off
        # the hold it stands on would wait for a release that never comes
        self.options = replace(options or StanceOptions(), sampler=controller, reseat=math.inf)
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
        body = _StanceEnvironmentBody(physics, task, route, task.planner.poser)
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
    """The scripted policy of ``env``'s task and ``controller`` (a climber of the registry):
    :class:`StancePolicy` for a stance task (``controller`` is its sampler, ``stance`` the default
    one), else :class:`PlannerPolicy` on its physics; a climber that needs control inside a tick
    (:data:`WITHIN_TICK`) or does not climb the task's route is a one-line :class:`PlannerError`."""
    check_scripted(controller)
    if isinstance(env.task, StanceClimb):
        sampler = StanceOptions().sampler if controller == "stance" else controller
        return StancePolicy(env, sampler, seed)
    return PlannerPolicy(env.physics, controller, seed)
