"""What any climber may ask of a body, the references a body plays, and what it reports happening.

A *body* owns the climbing figure's state (kinematic, or simulated in MuJoCo): time, effector
positions, the centre of mass, which effector holds what, and one control tick at a time it plays a
:data:`Reference`. The one climb loop (:func:`stick_mj.climbers.loop.run_climb`) and every climber
talk to it through :class:`Body`; what only some bodies can do is its own small protocol, checked
with ``isinstance`` (they are ``runtime_checkable``): :class:`Simulated` (a MuJoCo state and its grip
monitor), :class:`Swinging` (a hanging body whose holding wrist can be driven by torque, and a catch
timed within a tick), :class:`Driven` (actuator targets planned per physics step, as the
model-predictive climber plays them), :class:`Falls` (a body that can come off the wall and fall
on after the climb ends). A body tells what happened to it as :class:`Event` s (grasp,
release, break, fall), which the loop hands to its observers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import mujoco
import numpy as np

from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route


@dataclass(frozen=True)
class JointStep:
    """The report's reference: a displacement ``dq`` of the reference pose, in the body's current
    pivot rooting, already clamped by the planner (report 3.2)."""

    dq: np.ndarray


@dataclass(frozen=True)
class ActuatorPlan:
    """Actuator targets for each physics step of the tick, ``ctrl`` (substeps, nu), and the pose the
    plan expects at the tick's end, ``reference`` (the current rooting's q): what the tracking error
    is measured against."""

    ctrl: np.ndarray
    reference: np.ndarray
    grasp: tuple[str, str, int, str | None] | None = None
    """``(effector, hold, j, release)``: ``effector`` grasps ``hold`` where it is after the tick's
    first ``j`` physics steps (a swing caught at its turning point, inside the tick); ``release``
    None, or the pivot, let go of at the same step (``effector`` becomes the pivot)."""


@dataclass(frozen=True)
class StancePose:
    """A whole-figure reference: the canonical rooting's ``q`` and the root's position ``root`` (a
    figure standing on several holds has no single pivot)."""

    q: np.ndarray
    root: np.ndarray


@dataclass(frozen=True)
class PolicyAction:
    """A suite environment's normalised action, as a learned policy gives it (the environment
    applies it for a control tick)."""

    action: np.ndarray


Reference = JointStep | ActuatorPlan | StancePose | PolicyAction
"""What a climber asks a body to play for one control tick."""

EventKind = Literal["grasp", "release", "break", "fall"]


@dataclass(frozen=True)
class Event:
    """Something that happened to a body: ``effector`` took (``grasp``) or let go of (``release``)
    ``hold``, its grip broke (``break``), or the body came off the wall (``fall``: ``effector`` and
    ``hold`` empty), at simulated ``time`` s."""

    kind: EventKind
    effector: str
    hold: str
    time: float


class EventLog:
    """What a body reports happening, kept until drained: every body's :meth:`Body.drain_events`
    over its ``_events`` list (which the body fills and resets)."""

    _events: list[Event]

    def drain_events(self) -> list[Event]:
        """What happened since the last call, oldest first (the list is emptied)."""
        events, self._events = self._events, []
        return events


class Body(Protocol):
    """What a simulated or kinematic body offers any climber and the climb loop."""

    name: str
    """``physics`` or ``kinematic``: the summary's ``backend``."""
    agent: Agent
    route: Route
    stop_reason: str
    """Why :meth:`apply` returned False (e.g. ``diverged``, ``fell``); "" while it has not."""

    @property
    def time(self) -> float:
        """Simulated time, s."""

    def effector_position(self, node: str) -> np.ndarray:
        """Where ``node`` (an effector or a chain tip) is, in the wall plane (2,)."""

    def com(self) -> np.ndarray:
        """The centre of mass in the wall plane (2,)."""

    def grips(self) -> dict[str, str]:
        """Effector -> hold of every hand that holds (feet stand: :meth:`stands`)."""

    def stands(self) -> dict[str, str]:
        """Foot -> hold of every foot that stands on its hold ({} for a figure without feet)."""

    def apply(self, reference: Reference) -> bool:
        """Play ``reference`` for one control tick; False once the body can no longer be driven
        (:attr:`stop_reason` says why)."""

    def drain_events(self) -> list[Event]:
        """What happened since the last call, oldest first (the list is emptied)."""

    def summary_fields(self) -> dict:
        """The body's fields of the run summary; they include ``joint_limit_violations``."""

    def view(self) -> mujoco.MjData:
        """The MjData of :attr:`scene` that shows the body now (the simulation's own, or a
        kinematic pose written in), kinematics current: what a video frame or the viewer renders."""


@runtime_checkable
class Simulated(Protocol):
    """A body in MuJoCo: its scene, model and data, and the monitor of its grips' loads."""

    scene: object
    model: mujoco.MjModel
    data: mujoco.MjData
    monitor: object


@runtime_checkable
class Swinging(Protocol):
    """A hanging body with dynamics a climber can pump a swing with."""

    def let_hang(self) -> None:
        """From now on the holding wrists only damp: the body turns about its holds as gravity and
        the grip's moment let it."""

    def wrist_torque(self, torque: float) -> None:
        """For the next tick, the pivot's wrist turns the body about the pivot with ``torque`` (N m,
        counterclockwise positive) within its actuator's limit, instead of only damping."""

    def catch(self, effector: str, hold: str, speed: float) -> None:
        """During the next tick, grab ``hold`` with ``effector`` and let go of the pivot at the first
        physics step the hand is within reach and slower than ``speed`` m/s (a swing's turning point)."""


@runtime_checkable
class Driven(Protocol):
    """A body that plays :class:`ActuatorPlan` s: targets planned per physics step."""

    substeps: int

    def effector_speed(self, effector: str) -> float:
        """The effector's speed now, m/s."""

    def hand_over(self, effector: str) -> None:
        """The pivot lets go; ``effector``, which holds already, becomes the pivot."""



@runtime_checkable
class Falls(Protocol):
    """A body that can come off the wall (:func:`stick_mj.world.rules.fallen`) and fall on."""

    def falling(self) -> bool:
        """Off the wall, above the floor and not yet at rest (:func:`stick_mj.world.rules.at_rest`)."""

    def idle(self) -> Reference:
        """The reference that holds the body's commanded pose still for a tick."""
