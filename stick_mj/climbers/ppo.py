"""A learned suite policy climbing a route in physics (``stick-mj climb --controller ppo --policy FILE``).

The policy (:class:`tasks.learned.LearnedPolicy`, from ``python -m train.ppo``) acts in a suite
environment of its domain built on the route (:func:`tasks.climbing.environment`: the
domain's ``Physics``, the route's holds where the file puts them, the initial pose drawn from
``seed``), so it sees exactly the observations it was trained on, and the task's rules do the
rest: a free hand within the reach tolerance of its goal grabs it (pivot switch), matching hands
across the pivot, the fall rule. One tick is one control step (``agent.control_dt``).

:class:`PolicyClimber` on a :class:`SuiteBody` is a climber of the one loop
(:func:`stick_mj.climbers.loop.run_climb`). The climb ends when the route is finished, the agent
falls (no grip, or a gripping hand dragged off its hold) or the time limit passes: ``max_ticks``
control steps, by default the domain's ``ROUTE_TIME_LIMIT``. The summary has the fields of a
planner climb's that apply plus ``policy``.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from stick_mj.climbers.base import Stop
from stick_mj.infra.exceptions import PolicyError, field_error
from stick_mj.simulation.body import Event, PolicyAction, Reference
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import Route
from stick_mj.world.rules import beyond_limits
from tasks import climbing, suite
from tasks.climbing_physics import SuiteBodyState
from tasks.learned import LearnedPolicy

CONTROLLER = "ppo"


def route_environment(policy: LearnedPolicy, route: Route, seed: int, time_limit: float | None = None,
                      scene_options: SceneOptions | None = None) -> climbing.Environment:
    """The environment of ``policy``'s domain on ``route`` (time limit default: the domain's route limit)."""
    domain = suite.DOMAINS[policy.domain]
    agent = load_agent(policy.domain)
    route.check_agent(agent)
    limit = domain.ROUTE_TIME_LIMIT if time_limit is None else time_limit
    return climbing.environment(agent, route, time_limit=limit, random=seed, physics_class=domain.Physics,
                                scene_options=scene_options)


def load_route_policy(path: str | Path, agent: str | None = None) -> LearnedPolicy:
    """The policy file, checked to drive a suite domain (and ``agent``, when one is given)."""
    policy = LearnedPolicy.load(path)
    if policy.domain not in suite.DOMAINS:
        raise field_error(PolicyError, str(path), "metadata.domain", policy.domain,
                          f"is not a suite domain ({', '.join(suite.DOMAINS)})")
    if agent is not None and agent != policy.domain:
        raise field_error(PolicyError, str(path), "metadata.domain", policy.domain,
                          f"the policy drives {policy.domain}, not --agent {agent}")
    return policy


class SuiteBody(SuiteBodyState):
    """A body in a suite environment of its domain: it plays a learned policy's actions as
    environment steps, and the task applies the grips, the matching of hands and the fall rule
    (so the policy acts on what it was trained on). A :class:`~stick_mj.simulation.body.Body`."""

    name = "physics"

    def __init__(self, env: climbing.Environment, route: Route):
        self.env, self.route = env, route
        physics = env.physics
        self.physics, self.task = physics, env.task
        self.agent = physics.scene.agent
        self.scene, self.model = physics.scene, physics.model.ptr
        self.stop_reason = ""
        self.time_step = env.reset()
        self.start_events()
        self.fell = False
        m = self.model
        limited = m.jnt_limited.astype(bool) & (m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        self._limited_adr, self._limited_range = m.jnt_qposadr[limited], m.jnt_range[limited]
        self.violations = 0

    def apply(self, reference: Reference) -> bool:
        """One environment step of the action; False once the episode ended by a fall or its time
        limit (a finished route ends it too, which the climber reports)."""
        if not isinstance(reference, PolicyAction):
            raise field_error(PolicyError, "suite body", "reference", type(reference).__name__,
                              "a suite environment plays policy actions only")
        self.time_step = self.env.step(reference.action)
        self.violations += beyond_limits(self.physics.data.qpos[self._limited_adr], self._limited_range)
        self.note_grips()
        if not self.time_step.last() or self.task.finished:
            return True
        self.fell = self.time_step.discount == 0.0
        self.stop_reason = "fell" if self.fell else "time limit"
        if self.fell:
            self._events.append(Event("fall", "", "", self.time))
        return False

    def summary_fields(self) -> dict:
        return {"joint_limit_violations": self.violations, "falls": int(self.fell), "grip": self.scene.options.grip}


class PolicyClimber:
    """A learned suite policy as a :class:`~stick_mj.climbers.base.Climber` of a :class:`SuiteBody`."""

    name = CONTROLLER

    def __init__(self, policy: LearnedPolicy, body: SuiteBody, route: Route, *, source: str):
        self.policy, self.body, self.route, self.source = policy, body, route, source
        self._ticks = self.matches = 0
        self.moves: list[dict] = []
        self._progress, self._pivot = body.task.progress, body.physics.pivot_effector()

    @property
    def ticks(self) -> int:
        return self._ticks

    def decide(self) -> Stop | None:
        return Stop() if self.body.task.finished else None

    def tick(self) -> PolicyAction:
        task, physics = self.body.task, self.body.physics
        self._progress, self._pivot = task.progress, physics.pivot_effector()
        return PolicyAction(self.policy(self.body.time_step))

    def ticked(self, realised: bool) -> None:
        self._ticks += 1
        task, physics = self.body.task, self.body.physics
        if task.progress > self._progress:
            self.moves.append({"hold": self.route.sequence[self._progress], "reached": True, "tick": self._ticks})
        elif physics.pivot_effector() not in (self._pivot, None):
            self.matches += 1  # a grab that is not the goal's: the free hand matched the pivot's hold

    def over_budget(self) -> str:
        return ""  # the episode's time limit bounds the climb

    def progress(self) -> tuple[int, int]:
        return self.body.task.progress, len(self.route.sequence)

    def goal(self) -> np.ndarray | None:
        return self.body.physics.goal_position()

    def summary_fields(self) -> dict:
        task = self.body.task
        moves = list(self.moves)
        if not task.finished:
            moves.append({"hold": self.body.physics.goal, "reached": False, "tick": self._ticks})
        return {"policy": self.source, "reached_finish": task.finished, "holds_total": len(self.route.sequence),
                "holds_reached": task.progress, "matches": self.matches, "moves": moves}


def make_policy_climber(policy: LearnedPolicy, route: Route, *, seed: int = 0, max_ticks: int | None = None,
                        scene_options: SceneOptions | None = None, source: str = "<policy>") -> PolicyClimber:
    """The policy on the route in its domain's environment; ``max_ticks`` control steps are the
    episode's time limit (default: the domain's ``ROUTE_TIME_LIMIT``)."""
    if max_ticks is not None and max_ticks < 1:
        raise field_error(PolicyError, "--max-ticks", "max_ticks", max_ticks, "must be at least 1")
    agent = load_agent(policy.domain)
    limit = None if max_ticks is None else max_ticks * agent.control_dt
    env = route_environment(policy, route, seed, limit, scene_options)
    policy.check_env(env, source)
    return PolicyClimber(policy, SuiteBody(env, route), route, source=source)
