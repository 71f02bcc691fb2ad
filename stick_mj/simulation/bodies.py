"""Rooted bodies (one pivot at a time, as the route follower drives them) and the kinematic one.

:class:`RootedBody` is the :class:`~stick_mj.simulation.body.Body` the report's route follower and
its descendants (:mod:`stick_mj.climbers`) climb with: the body owns the state and plays joint
displacements (:class:`~stick_mj.simulation.body.JointStep`); the kinematic one is here, the
physics one is :class:`stick_mj.simulation.physics_body.PhysicsBody`.
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.body import Body, Event, EventLog, JointStep, Reference
from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.world.agents import Agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import SLACK, within


class Rootings(dict):
    """An agent's rootings by pivot, each made on first use (every backend keeps one)."""

    def __init__(self, agent: Agent):
        super().__init__()
        self.agent = agent

    def __missing__(self, pivot: str) -> Rooting:
        rooting = self[pivot] = Rooting(self.agent, pivot)
        return rooting


def check_start(route: Route, pivot: str, grips: dict[str, str]) -> None:
    """A body starts with its pivot holding: else a one-line error naming the route's ``start``."""
    if pivot not in grips:
        raise field_error(PlannerError, route.source, "start", grips, f"the pivot {pivot} must hold")


class RootedBody(Body, Protocol):
    """A body with one pivot at a time, as the route follower drives it (report 3.7).

    Coordinates are the current pivot's rooting (``body.rooting``); positions are in the wall plane.
    """

    rooting: Rooting

    def rooting_at(self, pivot: str) -> Rooting: ...

    def reset(self, pivot: str, q: np.ndarray, grips: dict[str, str]) -> None:
        """Place pose ``q`` (pivot's rooting) with the pivot on its hold; grab ``grips``."""

    def reference_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q (n,), pivot position (2,))`` the controllers act on, in the current rooting: the
        body's pose (kinematic) or the reference the servo tracks (physics)."""

    def actual_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, pivot)`` of the body as it is (kinematic: the reference pose itself)."""

    def local_step(self, targets: list[tuple[str, np.ndarray]], com_target_x: float,
                   relaxing: bool) -> np.ndarray | None:
        """The body's own local phase ``dq_local (n,)`` towards ``targets`` (``(node, goal (2,))``
        pairs), or None for the planner's gradient descent on L (physics substitutes mink).
        ``relaxing``: the controller relaxes this tick (``relax-gd`` after a switch)."""

    def reached(self, effector: str, hold: str) -> bool:
        """Whether ``effector`` is within the reach tolerance of ``hold``."""

    def grasp(self, effector: str, hold: str, release: str | None, at_once: bool = False) -> None:
        """Grab ``hold`` with ``effector`` where it is now (no snapping), then release
        ``release``; releasing the pivot switches the pivot to ``effector`` (report 3.7).
        ``at_once``: let go now, even where the body would first balance over the new hold."""


class KinematicBody(EventLog):
    """The report's purely kinematic body: q integrates the clamped update exactly.

    ``apply(JointStep(dq))`` sets ``q := clip(q + clip(dq, -max_step, max_step), lo, hi)`` (the clamps
    are idempotent on the planner's already clamped update); a grasp is allowed when
    ``|end - hold| < slack`` and nothing snaps: the new pivot is where the hand is. The pivot
    switch is :meth:`Rooting.convert`. A joint-limit violation is a commanded step that had
    to be clamped to stay in range (0 with the planner's own clamps).
    """

    name = "kinematic"

    def __init__(self, agent: Agent, route: Route, *, slack: float = SLACK, scene_options: SceneOptions | None = None):
        self.agent = agent
        self.route = route
        self.slack = slack
        self.scene_options = scene_options
        self._rootings = Rootings(agent)
        self.rooting: Rooting = self.rooting_at(agent.effectors[0])
        self.q = np.zeros(self.rooting.n)
        self.pivot = np.zeros(2)
        self._grips: dict[str, str] = {}
        self.ticks = 0
        self.violations = 0
        self.stop_reason = ""  # the kinematic body can always be driven
        self._events: list[Event] = []
        self.scene = None
        """The scene its :meth:`view` writes the pose into (built on first use)."""
        self._view: mujoco.MjData | None = None

    def rooting_at(self, pivot: str) -> Rooting:
        return self._rootings[pivot]

    def reset(self, pivot: str, q: np.ndarray, grips: dict[str, str]) -> None:
        check_start(self.route, pivot, grips)
        self.rooting = self.rooting_at(pivot)
        self.q = np.asarray(q, dtype=float).copy()
        self.pivot = np.array(self.route.position(grips[pivot]), dtype=float)
        self._grips = dict(grips)
        self.ticks = 0
        self.violations = 0
        self._events = [Event("grasp", e, h, 0.0) for e, h in grips.items()]

    @property
    def time(self) -> float:
        return self.ticks * self.agent.control_dt

    def reference_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.q.copy(), self.pivot.copy()

    actual_pose = reference_pose

    def effector_position(self, node: str) -> np.ndarray:
        return self.rooting.point(self.q, self.pivot, self.rooting.vertex_of[node])

    def com(self) -> np.ndarray:
        return self.rooting.com(self.q, self.pivot)

    def grips(self) -> dict[str, str]:
        return dict(self._grips)

    def local_step(self, targets: list[tuple[str, np.ndarray]], com_target_x: float,
                   relaxing: bool) -> None:
        return None  # the planner's own gradient descent on L

    def stands(self) -> dict[str, str]:
        return {}

    def apply(self, reference: Reference) -> bool:
        if not isinstance(reference, JointStep):
            raise field_error(PlannerError, self.name, "reference", type(reference).__name__,
                              "the kinematic body plays joint steps only")
        r = self.rooting
        q = self.q + r.clamp_step(np.asarray(reference.dq, dtype=float))
        self.violations += int(r.violations(q).any())
        self.q = r.clamp(q)
        self.ticks += 1
        return True

    def reached(self, effector: str, hold: str) -> bool:
        return within(self.effector_position(effector), self.route.position(hold), self.slack)

    def grasp(self, effector: str, hold: str, release: str | None, at_once: bool = False) -> None:
        self._grips[effector] = hold
        self._events.append(Event("grasp", effector, hold, self.time))
        if release is not None:
            gone = self._grips.pop(release, None)
            if gone is not None:
                self._events.append(Event("release", release, gone, self.time))
        if release == self.rooting.pivot:
            new = self.rooting_at(effector)
            self.q, self.pivot = self.rooting.convert(self.q, self.pivot, new)
            self.rooting = new

    def summary_fields(self) -> dict:
        return {"joint_limit_violations": self.violations}

    def view(self) -> mujoco.MjData:
        """The pose written into a scene of its own (built on first use), for a video or a viewer."""
        if self._view is None:
            self.scene = build_scene(self.agent, self.route, self.scene_options)
            self._view = mujoco.MjData(self.scene.model)
        data = self._view
        self.scene.set_pose(data, self.rooting, self.q, self.pivot)
        data.time = self.time
        mujoco.mj_kinematics(self.scene.model, data)
        mujoco.mj_comPos(self.scene.model, data)
        mujoco.mj_camlight(self.scene.model, data)  # cameras and lights follow the pose
        return data
