"""The bodies a route is climbed with: the :class:`Backend` protocol and the kinematic body.

The route follower (:mod:`stick_mj.climbers.follower`) owns everything that is not the body: route
progress, goal selection, matching hands, when to switch pivots, the blend schedule (through
a :class:`~stick_mj.planning.planner.Planner`), stuck detection, the run record and the summary. A
*backend* owns the body's state and realises joint displacements; the kinematic one is
here, the physics one is :class:`stick_mj.simulation.physics_body.PhysicsBackend`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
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


class Backend(Protocol):
    """What the route follower needs from a body (kinematic or simulated).

    Coordinates are the current pivot's rooting (``backend.rooting``); positions are in the
    wall plane.
    """

    name: str
    agent: Agent
    rooting: Rooting
    stop_reason: str
    """Why :meth:`realise` returned False (e.g. ``diverged``, ``fell``); "" while it has not."""

    def rooting_at(self, pivot: str) -> Rooting: ...

    def reset(self, pivot: str, q: np.ndarray, grips: dict[str, str]) -> None:
        """Place pose ``q`` (pivot's rooting) with the pivot on its hold; grab ``grips``."""

    @property
    def time(self) -> float:
        """Simulated time, s."""

    def reference_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q (n,), pivot position (2,))`` the controllers act on, in the current rooting: the
        body's pose (kinematic) or the reference the servo tracks (physics)."""

    def actual_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, pivot)`` of the body as it is (kinematic: the reference pose itself)."""

    def effector_position(self, node: str) -> np.ndarray: ...

    def com(self) -> np.ndarray: ...

    def grips(self) -> dict[str, str]:
        """Effector -> hold id of every active grip (any number may be active)."""

    def local_step(self, targets: list[tuple[str, np.ndarray]], com_target_x: float,
                   relaxing: bool) -> np.ndarray | None:
        """The body's own local phase ``dq_local (n,)`` towards ``targets`` (``(node, goal (2,))``
        pairs), or None for the planner's gradient descent on L (physics substitutes mink).
        ``relaxing``: the controller relaxes this tick (``relax-gd`` after a switch)."""

    def realise(self, dq: np.ndarray) -> bool:
        """Move the body by the (already clamped) ``dq`` for one control tick; False if the
        body can no longer be driven (e.g. diverged): the run then ends."""

    def reached(self, effector: str, hold: str) -> bool:
        """Whether ``effector`` is within the reach tolerance of ``hold``."""

    def let_hang(self) -> None:
        """Leave the body's absolute angle to gravity from now on: the holding hands only damp
        (for controllers that plan hanging poses, :mod:`stick_mj.climbers.hanging`)."""

    swings: bool
    """Whether the body has dynamics a controller can pump a swing with (:meth:`wrist_torque`)."""

    def wrist_torque(self, torque: float) -> None:
        """For the next tick, the pivot's wrist turns the body about the pivot with ``torque`` (N m,
        positive counterclockwise) instead of only damping, within its actuator's limit (a hanging
        body, :meth:`let_hang`); only where :attr:`swings`."""

    def catch(self, effector: str, hold: str, speed: float) -> None:
        """During the next tick, grab ``hold`` with ``effector`` and let go of the pivot at the first
        instant the hand is within the reach tolerance and slower than ``speed`` (m/s); :meth:`grasp`
        completes the switch after the tick (a swing's turning point); only where :attr:`swings`."""

    def grasp(self, effector: str, hold: str, release: str | None, at_once: bool = False) -> None:
        """Grab ``hold`` with ``effector`` where it is now (no snapping), then release
        ``release``; releasing the pivot switches the pivot to ``effector`` (report 3.7).
        ``at_once``: let go now, even where the backend would first balance over the new hold."""

    def summary_fields(self) -> dict:
        """Backend-specific summary fields; must include ``joint_limit_violations``."""


class KinematicBackend:
    """The report's purely kinematic body: q integrates the clamped update exactly.

    ``realise(dq)`` sets ``q := clip(q + clip(dq, -max_step, max_step), lo, hi)`` (the clamps
    are idempotent on the planner's already clamped update); a grasp is allowed when
    ``|end - hold| < slack`` and nothing snaps: the new pivot is where the hand is. The pivot
    switch is :meth:`Rooting.convert`. A joint-limit violation is a commanded step that had
    to be clamped to stay in range (0 with the planner's own clamps).
    """

    name = "kinematic"

    def __init__(self, agent: Agent, route: Route, slack: float = SLACK):
        self.agent = agent
        self.route = route
        self.slack = slack
        self._rootings = Rootings(agent)
        self.rooting: Rooting = self.rooting_at(agent.effectors[0])
        self.q = np.zeros(self.rooting.n)
        self.pivot = np.zeros(2)
        self._grips: dict[str, str] = {}
        self.ticks = 0
        self.violations = 0
        self.stop_reason = ""  # the kinematic body can always be driven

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

    def realise(self, dq: np.ndarray) -> bool:
        r = self.rooting
        q = self.q + r.clamp_step(np.asarray(dq, dtype=float))
        self.violations += int(r.violations(q).any())
        self.q = r.clamp(q)
        self.ticks += 1
        return True

    def reached(self, effector: str, hold: str) -> bool:
        return within(self.effector_position(effector), self.route.position(hold), self.slack)

    def let_hang(self) -> None:
        """The kinematic body has no gravity: its poses are what the controller plans."""

    swings = False
    """No dynamics, so no swing: a controller refuses a move that needs one."""

    def wrist_torque(self, torque: float) -> None:
        raise field_error(PlannerError, self.name, "wrist_torque", torque,
                          "the kinematic body has no dynamics: a swing cannot be pumped")

    def catch(self, effector: str, hold: str, speed: float) -> None:
        raise field_error(PlannerError, self.name, "catch", hold,
                          "the kinematic body has no dynamics: there is no swing to catch")

    def grasp(self, effector: str, hold: str, release: str | None, at_once: bool = False) -> None:
        self._grips[effector] = hold
        if release is not None:
            self._grips.pop(release, None)
        if release == self.rooting.pivot:
            new = self.rooting_at(effector)
            self.q, self.pivot = self.rooting.convert(self.q, self.pivot, new)
            self.rooting = new

    def summary_fields(self) -> dict:
        return {"joint_limit_violations": self.violations}
