"""Controllers and the batched kinematic planner (report 3.1, 3.3-3.6).

A **controller** has a *global phase* (NPRS or CSRS: a pose ``q*`` solved when a goal is
set, :mod:`stick_mj.sampling`) and a *local phase* (by default gradient descent on the loss
of :mod:`stick_mj.loss`). One control tick of a planner does, for every agent ``b``:

    a  = (1 + t_b) ** -blend_power        (0 for controllers without a global phase)
    dq = a (q* - q) + (1 - a) local(q)     (report 3.6, t_b = ticks since the last replan)
    dq = clip(dq, -max_step, max_step)      (per-joint dq clamp, report 3.1)
    q  = clip(q + dq, lo, hi)               (per-joint q clamp, report 3.1)

The default local phase is :func:`gd_local`:

    local = end_gain * u - com_x_gain * d(c_x - x*)^2/dq - k_y * d c_y/dq

with ``u = sum_t J_t^T (g_t - v_t)`` (projected off active joint limits when
``project_end``, then raw or rescaled to norm ``end_step``) and
``k_y = com_y_gain / (1 + t)`` (``com_y_mode = "decay"``) or
``com_y_gain * max(c_y - p_y, 0)`` (``"hinge"``, the original's plain-GD law). For
``relax_ticks`` ticks after each pivot switch, ``relax-gd`` replaces it by the relaxation
``-relax_com_x_gain d(c_x - x*)^2/dq - relax_com_y_gain d c_y/dq``.

Controllers by name (:func:`make_controller`; every field can be overridden):

======== ============ ===================================================================
name     global phase local phase (defaults: the original's route examples, [2020] units)
======== ============ ===================================================================
gd       none         end_step 0.03, com_x_gain 0.2, com_y 0.1 hinge
relax-gd none         as gd, plus 50 relaxation ticks (gains 1 and 5) after each switch
nprs-gd  NPRS         end_step 0.01, com_x_gain 0.1, com_y 0.1 decay; blend power 0.8
csrs-gd  CSRS         as nprs-gd; radius 3.0 rad, 3 rounds, shrink 0.5
======== ============ ===================================================================

For a single chain the blend power is the original chain examples' 0.8. For an agent of
several chains (the two-arm couple) the defaults follow the original's couple: the report's
3.6 schedule ``a = (1 + t)^-0.5``, sampling weight ``w_end = 10`` and ``own_chain`` (each
arm chases its own goal: the holding arm the neck goal, the reaching arm the hand goal).
Two deliberate departures, both measured in docs/planner.md: the end term is always
*projected* off active joint limits and rescaled to ``end_step`` (the original couple used a
raw ``J^T``, whose pull vanishes near the goal so the COM terms hold the hand 1-2 cm short),
and the local phase is multiplied by ``1 - a`` in every controller (the original chain law
added its ``0.01 / |J^T|`` term unblended). With the report's 0.5 a single chain stays
pinned near an inexact ``q*`` for too long (also measured).

**Batched planner.** :class:`Planner` runs ``B`` agents in lockstep with one rooting (one
pivot effector for the batch), each with its own pose, pivot position, side, goals and tick
counter::

    planner = Planner(Rooting(two_arm(), "left_hand"), make_controller("nprs-gd", agent), batch=1000)
    planner.set_state(q0, pivot)                        # (B, n), (B, 2)
    planner.set_task([("neck", neck_goal), ("right_hand", hand_goal)])   # goals (B, 2)
    planner.replan(rng)                                 # global phase for every agent
    for _ in range(200):
        q = planner.step()                              # one tick, (B, n)

``local_phase`` is pluggable (a callable ``(planner) -> (B, n)`` returning the local-phase
dq before blending), so a physics backend can substitute its own IK (e.g. mink).

**Route following** (report 3.7, 3.8). :class:`RouteFollower` climbs a route's sequence on
a :class:`Backend` (the body: :class:`KinematicBackend` here, ``stick_mj.physics`` in
MuJoCo). The follower owns route progress, goal selection, matching hands, the pivot-switch
decision, the blend (through a one-agent :class:`Planner` per pivot), stuck detection (a
per-move tick budget) and the :class:`RunRecord` / summary; the backend owns the state,
realises each tick's clamped ``dq``, grasps and releases. A tree agent's holding-chain tip
(the two-arm neck) gets its goal from a pluggable :data:`NeckGoal` callable (default: the
fixed-offset :func:`default_neck_goal`; the CEM policy plugs in there)::

    follower = RouteFollower(KinematicBackend(agent, route), route, make_controller("nprs-gd", agent), seed=0)
    record = follower.run(on_tick=None, on_move=None)     # never loops forever, never raises on Ctrl-C
    summary = record.summary(agent=agent.name, route=route.name, controller="nprs-gd", backend="kinematic", seed=0)
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Protocol

import numpy as np

from stick_mj.agents import Agent
from stick_mj.exceptions import PlannerError, field_error
from stick_mj.kinematics import Rooting
from stick_mj.loss import Loss, LossWeights, Task, make_task
from stick_mj.routes import Route
from stick_mj.rules import SLACK, pivot_side, within, wrong_side
from stick_mj.sampling import Sampler, SampleWeights


@dataclass(frozen=True)
class Controller:
    """A controller's parameters (see the module docstring for the laws)."""

    name: str
    global_phase: str | None  # "nprs", "csrs" or None
    n_samples: int = 10_000
    csrs_radius: float = 3.0
    csrs_rounds: int = 3
    csrs_shrink: float = 0.5
    sample_weights: SampleWeights = field(default_factory=SampleWeights)
    blend_power: float = 0.5
    end_gain: float = 1.0
    end_step: float | None = 0.01
    com_x_gain: float = 0.1
    com_y_gain: float = 0.1
    com_y_mode: str = "decay"
    com_discount: float = 1.0
    own_chain: bool = False
    project_end: bool = True
    relax_ticks: int = 0
    relax_com_x_gain: float = 1.0
    relax_com_y_gain: float = 5.0

    def loss_weights(self) -> LossWeights:
        return LossWeights(alpha=self.end_gain, beta=self.com_x_gain, gamma=self.com_y_gain,
                           com_discount=self.com_discount)


CONTROLLERS = ("gd", "relax-gd", "nprs-gd", "csrs-gd")


def make_controller(name: str, agent: Agent | None = None, **overrides: object) -> Controller:
    """A controller by name with the original's defaults for ``agent``, fields overridden."""
    if name == "gd":
        c = Controller("gd", None, end_step=0.03, com_x_gain=0.2, com_y_gain=0.1, com_y_mode="hinge")
    elif name == "relax-gd":
        c = Controller("relax-gd", None, end_step=0.03, com_x_gain=0.2, com_y_gain=0.1, com_y_mode="hinge",
                       relax_ticks=50)
    elif name in ("nprs-gd", "csrs-gd"):
        c = Controller(name, name.split("-")[0], blend_power=0.8)
    else:
        known = ", ".join(CONTROLLERS)
        raise field_error(PlannerError, "--controller", "controller", name, f"unknown (known: {known})")
    if agent is not None and len(agent.chains) > 1:
        c = replace(c, sample_weights=SampleWeights(end=10.0), blend_power=0.5, own_chain=True)
    options = {f.name for f in fields(Controller)} - {"name", "global_phase"}
    for key, value in overrides.items():
        if key not in options:
            known = ", ".join(sorted(options))
            raise field_error(PlannerError, "controller", key, value, f"unknown option (known: {known})")
        default = getattr(c, key)
        if key == "end_step" and value is None:
            continue
        if isinstance(default, bool) or isinstance(default, str):
            ok = type(value) is type(default)
        elif isinstance(default, (int, float)):
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and (isinstance(value, numbers.Integral) or not isinstance(default, int))
        else:
            ok = isinstance(value, type(default))
        if not ok:
            raise field_error(PlannerError, f"controller {name}", key, value, f"must be like {default!r}")
    c = replace(c, **overrides)
    _check(c)
    return c


def _check(c: Controller) -> None:
    def bad(key: str, why: str) -> PlannerError:
        return field_error(PlannerError, f"controller {c.name}", key, getattr(c, key), why)

    if c.n_samples < 1:
        raise bad("n_samples", "must be at least 1")
    if c.csrs_rounds < 1:
        raise bad("csrs_rounds", "must be at least 1")
    for key in ("csrs_radius", "csrs_shrink", "com_discount"):
        if not getattr(c, key) > 0:
            raise bad(key, "must be positive")
    if not c.blend_power >= 0:
        raise bad("blend_power", "must be non-negative")
    if c.end_step is not None and not c.end_step > 0:
        raise bad("end_step", "must be positive or None")
    if c.com_y_mode not in ("decay", "hinge"):
        raise bad("com_y_mode", "must be 'decay' or 'hinge'")
    if c.relax_ticks < 0:
        raise bad("relax_ticks", "must be non-negative")


LocalPhase = Callable[["Planner"], np.ndarray]


def gd_local(planner: Planner) -> np.ndarray:
    """Gradient descent on L (module docstring): the default local phase, ``(B, n)``."""
    c = planner.controller
    if c.com_y_mode == "decay":
        k_y = c.com_y_gain / (1.0 + planner.ticks)
    else:
        k_y = c.com_y_gain
    dq = planner.loss.descent(planner.q, planner.pivot, planner.task, c.end_gain, c.end_step, c.com_x_gain, k_y,
                              com_y_hinge=c.com_y_mode == "hinge", own_chain=c.own_chain,
                              bounds=planner.bounds if c.project_end else None)
    if c.relax_ticks:
        relaxing = planner.since_switch < c.relax_ticks
        if relaxing.any():
            relax = planner.loss.descent(planner.q, planner.pivot, planner.task, 0.0, None,
                                         c.relax_com_x_gain, c.relax_com_y_gain)
            dq[relaxing] = relax[relaxing]
    return dq


class Planner:
    """``B`` agents in lockstep with one rooting: the global phase, the blend, the clamps."""

    def __init__(
        self,
        rooting: Rooting,
        controller: Controller,
        batch: int = 1,
        local_phase: LocalPhase = gd_local,
    ):
        self.rooting = rooting
        self.controller = controller
        self.batch = batch
        self.local_phase = local_phase
        dt = rooting.dtype
        n = rooting.n
        self.q = np.zeros((batch, n), dtype=dt)
        self.pivot = np.zeros((batch, 2), dtype=dt)
        self.q_star = np.zeros((batch, n), dtype=dt)
        self.side = np.ones(batch, dtype=np.int8)
        self.ticks = np.zeros(batch, dtype=dt)
        """Ticks since each agent's last replan (float for the schedules)."""
        self.since_switch = np.zeros(batch, dtype=np.int64)
        """Ticks since each agent's last pivot switch (for relax-gd); the caller resets it."""
        self.task: Task | None = None
        self._losses: dict[tuple[int, ...], Loss] = {}
        self._samplers: dict[tuple[int, ...], Sampler] = {}
        self._max_step = rooting.max_step.astype(dt)
        self._lo = rooting.lo.astype(dt)
        self._hi = rooting.hi.astype(dt)
        self.bounds = (self._lo, self._hi)
        """Joint ranges, for the projected end term of :func:`gd_local`."""
        # the clamps at full size (B, n): numpy is several times slower on (B, n) op (n,)
        full = (batch, n)
        self._clamps = tuple(np.ascontiguousarray(np.broadcast_to(v, full))
                             for v in (-self._max_step, self._max_step, self._lo, self._hi))

    # --- state and task -------------------------------------------------------------------

    def set_state(self, q: np.ndarray, pivot: np.ndarray, side: np.ndarray | int | None = None) -> None:
        """Set every agent's pose ``(B, n)``, pivot position ``(B, 2)`` and side (+1/-1)."""
        self.q[...] = q
        self.pivot[...] = pivot
        if side is not None:
            self.side[...] = side

    def set_task(self, targets: list[tuple[int | str, np.ndarray]], com_target_x: np.ndarray | None = None) -> None:
        """Goals for every agent: ``(vertex or node name, goal (B, 2))`` pairs, reaching one last.

        The COM-x target defaults to the midpoint of each agent's pivot and last goal.
        """
        self.task = make_task(self.rooting, targets, self.pivot, com_target_x)

    @property
    def loss(self) -> Loss:
        key = self.task.vertices
        if key not in self._losses:
            self._losses[key] = Loss(self.rooting, self.controller.loss_weights(), key)
        return self._losses[key]

    @property
    def sampler(self) -> Sampler:
        key = self.task.vertices
        if key not in self._samplers:
            self._samplers[key] = Sampler(self.rooting, key, self.controller.sample_weights)
        return self._samplers[key]

    # --- global phase and ticks ------------------------------------------------------------

    def replan(self, rng: np.random.Generator, agents: np.ndarray | None = None) -> None:
        """Solve q* for ``agents`` (default all) with the global phase; reset their ticks.

        Without a global phase q* is the current pose (it is never used: the blend is 0).
        NPRS draws one shared sample set for the call (see :mod:`stick_mj.sampling`).
        """
        if self.task is None:
            raise PlannerError("planner: set_task before replan")
        idx = np.arange(self.batch) if agents is None else np.asarray(agents)
        c = self.controller
        if c.global_phase is None:
            self.q_star[idx] = self.q[idx]
        else:
            sub = Task(self.task.vertices, self.task.goals[idx], self.task.com_target_x[idx])
            if c.global_phase == "nprs":
                self.q_star[idx] = self.sampler.nprs(self.q[idx], self.pivot[idx], sub, self.side[idx], rng,
                                                     c.n_samples)
            else:
                self.q_star[idx] = self.sampler.csrs(self.q[idx], self.pivot[idx], sub, self.side[idx], rng,
                                                     c.n_samples, c.csrs_radius, c.csrs_rounds, c.csrs_shrink)
        self.ticks[idx] = 0

    def blend(self) -> np.ndarray:
        """The global-phase weight ``a = (1 + t)^-blend_power`` per agent, ``(B,)``."""
        if self.controller.global_phase is None:
            return np.zeros_like(self.ticks)
        return (1.0 + self.ticks) ** -self.controller.blend_power

    def target(self) -> np.ndarray:
        """The next joint targets ``(B, n)`` of one tick (clamped), without applying them."""
        a = self.blend()[:, None]
        local = self.local_phase(self)
        dq = a * (self.q_star - self.q) + (1.0 - a) * local
        step_lo, step_hi, lo, hi = self._clamps
        # np.clip(x, lo, hi) is exactly minimum(maximum(x, lo), hi); this pair is faster
        np.maximum(dq, step_lo, out=dq)
        np.minimum(dq, step_hi, out=dq)
        dq += self.q
        np.maximum(dq, lo, out=dq)
        np.minimum(dq, hi, out=dq)
        return dq

    def step(self) -> np.ndarray:
        """One tick for every agent: ``q := target()``, ticks += 1. Returns ``q`` (B, n)."""
        self.q[...] = self.target()
        self.ticks += 1
        self.since_switch += 1
        return self.q


def initial_pose(rooting: Rooting) -> np.ndarray:
    """A hanging start pose ``(n,)``: every chain's joint 0 straight down (-pi/2) and every
    other joint at the value of its range nearest 0 (the body hangs from the pivot)."""
    q = np.clip(np.zeros(rooting.n), rooting.lo, rooting.hi)
    q[rooting.first_joint] = -math.pi / 2
    return q.astype(rooting.dtype)


# --- route following (report 3.7, 3.8) ---------------------------------------------------------
#
# The follower owns everything that is not the body: route progress, goal selection,
# matching hands, when to switch pivots, the blend schedule (through a Planner), stuck
# detection, the run record and the summary. A *backend* owns the body's state and realises
# joint displacements; the kinematic one is below, the physics one is stick_mj.physics.


class Backend(Protocol):
    """What the route follower needs from a body (kinematic or simulated).

    Coordinates are the current pivot's rooting (``backend.rooting``); positions are in the
    wall plane. A backend may also offer ``local_step(targets, com_target_x) -> dq_local``
    (``targets`` = ``(node, goal (2,))`` pairs): the follower then uses it as the planner's
    local phase instead of gradient descent on L (physics substitutes mink this way).
    """

    name: str
    agent: Agent
    rooting: Rooting

    def rooting_at(self, pivot: str) -> Rooting: ...

    def reset(self, pivot: str, q: np.ndarray, grips: dict[str, str]) -> None:
        """Place pose ``q`` (pivot's rooting) with the pivot on its hold; grab ``grips``."""

    @property
    def time(self) -> float:
        """Simulated time, s."""

    def pose(self, rooting: Rooting | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Actual ``(q (n,), pivot position (2,))`` in ``rooting`` (default: the current one)."""

    def effector_position(self, node: str) -> np.ndarray: ...

    def com(self) -> np.ndarray: ...

    def grips(self) -> dict[str, str]:
        """Effector -> hold id of every active grip (any number may be active)."""

    def realise(self, dq: np.ndarray) -> bool:
        """Move the body by the (already clamped) ``dq`` for one control tick; False if the
        body can no longer be driven (e.g. diverged): the run then ends."""

    def reached(self, effector: str, hold: str) -> bool:
        """Whether ``effector`` is within the reach tolerance of ``hold``."""

    def grasp(self, effector: str, hold: str, release: str | None) -> None:
        """Grab ``hold`` with ``effector`` where it is now (no snapping), then release
        ``release``; releasing the pivot switches the pivot to ``effector`` (report 3.7)."""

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
        self._rootings: dict[str, Rooting] = {}
        self.rooting: Rooting = self.rooting_at(agent.effectors[0])
        self.q = np.zeros(self.rooting.n)
        self.pivot = np.zeros(2)
        self._grips: dict[str, str] = {}
        self.ticks = 0
        self.violations = 0

    def rooting_at(self, pivot: str) -> Rooting:
        if pivot not in self._rootings:
            self._rootings[pivot] = Rooting(self.agent, pivot)
        return self._rootings[pivot]

    def reset(self, pivot: str, q: np.ndarray, grips: dict[str, str]) -> None:
        if pivot not in grips:
            raise field_error(PlannerError, self.route.source, "start", grips, f"the pivot {pivot} must hold")
        self.rooting = self.rooting_at(pivot)
        self.q = np.asarray(q, dtype=float).copy()
        self.pivot = np.array(self.route.position(grips[pivot]), dtype=float)
        self._grips = dict(grips)
        self.ticks = 0
        self.violations = 0

    @property
    def time(self) -> float:
        return self.ticks * self.agent.control_dt

    def pose(self, rooting: Rooting | None = None) -> tuple[np.ndarray, np.ndarray]:
        if rooting is None or rooting is self.rooting:
            return self.q.copy(), self.pivot.copy()
        return self.rooting.convert(self.q, self.pivot, rooting)

    def effector_position(self, node: str) -> np.ndarray:
        return self.rooting.point(self.q, self.pivot, self.rooting.vertex_of[node])

    def com(self) -> np.ndarray:
        return self.rooting.com(self.q, self.pivot)

    def grips(self) -> dict[str, str]:
        return dict(self._grips)

    def realise(self, dq: np.ndarray) -> bool:
        r = self.rooting
        q = self.q + r.clamp_step(np.asarray(dq, dtype=float))
        self.violations += int(r.violations(q).any())
        self.q = r.clamp(q)
        self.ticks += 1
        return True

    def reached(self, effector: str, hold: str) -> bool:
        return within(self.effector_position(effector), self.route.position(hold), self.slack)

    def grasp(self, effector: str, hold: str, release: str | None) -> None:
        self._grips[effector] = hold
        if release is not None:
            self._grips.pop(release, None)
        if release == self.rooting.pivot:
            new = self.rooting_at(effector)
            self.q, self.pivot = self.rooting.convert(self.q, self.pivot, new)
            self.rooting = new

    def summary_fields(self) -> dict:
        return {"joint_limit_violations": self.violations}


NeckGoal = Callable[[np.ndarray, np.ndarray, int], np.ndarray]
"""``(pivot (..., 2), hand goal (..., 2), side) -> neck goal (..., 2)``: where the tip of the
holding chain should go for a tree agent (the CEM policy plugs in here)."""


def offset_neck_goal(radius: float) -> NeckGoal:
    """The fixed-offset heuristic: the neck ``radius`` from both the pivot and the hand goal,
    below the line between them (the apex of an isosceles triangle hanging under it); on the
    line when they are more than ``2 radius`` apart."""

    def neck_goal(pivot: np.ndarray, hand_goal: np.ndarray, side: int) -> np.ndarray:
        pivot, hand_goal = np.asarray(pivot, dtype=float), np.asarray(hand_goal, dtype=float)
        d = hand_goal - pivot
        half = 0.5 * np.hypot(d[..., 0], d[..., 1])
        h = np.sqrt(np.maximum(radius * radius - half * half, 0.0))
        normal = np.stack([d[..., 1], -d[..., 0]], axis=-1)
        normal = np.where(normal[..., 1:2] > 0, -normal, normal)  # the perpendicular pointing down
        length = np.hypot(normal[..., 0], normal[..., 1])[..., None]
        # a hand goal at (or near) the pivot, as when matching hands: hang the neck straight down
        down = np.where(length > 0.25 * radius, normal / np.maximum(length, 1e-12), np.array([0.0, -1.0]))
        return pivot + 0.5 * d + h[..., None] * down

    return neck_goal


def default_neck_goal(agent: Agent) -> NeckGoal:
    """:func:`offset_neck_goal` at 3/4 of the shorter arm's reach."""
    return offset_neck_goal(0.75 * min(sum(c.lengths) for c in agent.chains))


@dataclass(frozen=True)
class FollowOptions:
    """Route-following parameters (ticks are control ticks)."""

    move_budget: int = 1000
    """Ticks one move may take before it is recorded stuck and the run ends."""
    max_ticks: int | None = None
    """Total tick cap (None: only the per-move budget, which bounds every run)."""
    slack: float = SLACK
    """Matching-hands threshold (report 3.8): goals within this of the pivot's x never match."""
    neck_goal: NeckGoal | None = None
    """Neck-goal source for tree agents (default :func:`default_neck_goal`)."""
    sides: dict[str, int] | None = None
    """Per pivot effector, the side (+1/-1) of the free hand (default :func:`pivot_side`)."""

    def __post_init__(self) -> None:
        if isinstance(self.move_budget, bool) or not isinstance(self.move_budget, int) or self.move_budget < 1:
            raise field_error(PlannerError, "follow options", "move_budget", self.move_budget, "must be an int >= 1")
        if self.max_ticks is not None and (isinstance(self.max_ticks, bool) or not isinstance(self.max_ticks, int)
                                           or self.max_ticks < 1):
            raise field_error(PlannerError, "follow options", "max_ticks", self.max_ticks,
                              "must be None or an int >= 1")
        if not (isinstance(self.slack, (int, float)) and 0 < self.slack < math.inf):
            raise field_error(PlannerError, "follow options", "slack", self.slack, "must be positive and finite")
        if self.sides is not None and any(v not in (1, -1) for v in self.sides.values()):
            raise field_error(PlannerError, "follow options", "sides", self.sides, "each side must be +1 or -1")


@dataclass
class Move:
    hold: str
    effector: str
    matching: bool
    reached: bool = False
    stuck: bool = False
    ticks: int = 0

    def to_dict(self) -> dict:
        return {"hold": self.hold, "effector": self.effector, "matching": self.matching,
                "reached": self.reached, "stuck": self.stuck, "ticks": self.ticks}


@dataclass
class RunRecord:
    """What a run did: its moves, totals and, when it ended early, why."""

    holds_total: int
    moves: list[Move] = field(default_factory=list)
    ticks: int = 0
    reached_finish: bool = False
    reason: str | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    backend_fields: dict = field(default_factory=dict)

    @property
    def holds_reached(self) -> int:
        return sum(m.reached and not m.matching for m in self.moves)

    @property
    def stuck_moves(self) -> int:
        return sum(m.stuck for m in self.moves)

    def summary(self, **meta: object) -> dict:
        """The summary JSON object; ``meta`` (agent, route, controller, backend, seed) first."""
        out = dict(meta)
        out.update(
            reached_finish=self.reached_finish,
            holds_total=self.holds_total,
            holds_reached=self.holds_reached,
            matches=sum(m.matching and m.reached for m in self.moves),
            ticks=self.ticks,
            sim_time_s=round(self.sim_time_s, 6),
            wall_time_s=round(self.wall_time_s, 3),
            stuck_moves=self.stuck_moves,
        )
        out.update(self.backend_fields)
        out["moves"] = [m.to_dict() for m in self.moves]
        if self.reason is not None:
            out["reason"] = self.reason
        return out


TIMING_FIELDS = ("wall_time_s",)
"""Summary fields that differ between runs with the same seed."""

TickCallback = Callable[["RouteFollower"], None]


class RouteFollower:
    """Climb a route with a controller on a backend (report 3.7, 3.8; module docstring).

    Each tick: if the free effector has reached its goal hold, grasp it and release the
    pivot (the pivot switch) and take the next hold; a new goal on the wrong side of the
    pivot (``side * (goal_x - pivot_x) < -slack``) first makes the free hand *match*: it
    goes to the pivot's hold (report 3.8), then the switch flips the side. Every new goal
    is a replan (global phase, ticks reset). Otherwise one planner tick is realised. A move
    that exceeds ``move_budget`` ticks is recorded and ends the run with reason ``stuck``.
    """

    def __init__(self, backend: Backend, route: Route, controller: Controller, seed: int,
                 options: FollowOptions = FollowOptions()):
        agent = backend.agent
        route.check_agent(agent)
        if len(route.start) != 1:
            raise field_error(PlannerError, route.source, "start", route.start,
                              "the route follower starts from exactly one held effector")
        if len(agent.effectors) != 2:
            raise field_error(PlannerError, agent.name, "effectors", agent.effectors,
                              "the route follower alternates two effectors (one holding, one reaching)")
        self.backend = backend
        self.route = route
        self.controller = controller
        self.options = options
        self.rng = np.random.default_rng(seed)
        self.sides = options.sides or {e: pivot_side(agent, e) for e in agent.effectors}
        self.neck_goal = options.neck_goal or default_neck_goal(agent)
        self._planners: dict[str, Planner] = {}
        self.record = RunRecord(holds_total=len(route.sequence))
        self.queue: list[str] = list(route.sequence)
        self.move: Move | None = None
        self.targets: list[tuple[str, np.ndarray]] = []
        pivot = next(iter(route.start))
        backend.reset(pivot, initial_pose(backend.rooting_at(pivot)), dict(route.start))

    @property
    def pivot(self) -> str:
        return self.backend.rooting.pivot

    @property
    def reacher(self) -> str:
        return next(e for e in self.backend.agent.effectors if e != self.pivot)

    @property
    def planner(self) -> Planner:
        pivot = self.pivot
        if pivot not in self._planners:
            p = Planner(self.backend.rooting, self.controller)
            local_step = getattr(self.backend, "local_step", None)
            if callable(local_step):
                p.local_phase = lambda planner: local_step(self.targets, float(planner.task.com_target_x[0]))[None]
            self._planners[pivot] = p
        return self._planners[pivot]

    def _observe(self) -> Planner:
        p = self.planner
        q, pivot = self.backend.pose()
        p.set_state(q[None], pivot[None], self.sides[self.pivot])
        return p

    def _start_move(self) -> None:
        hold = self.queue[0]
        p = self._observe()
        pivot_pos = p.pivot[0]
        goal = np.asarray(self.route.position(hold), dtype=float)
        matching = wrong_side(self.sides[self.pivot], goal[0], pivot_pos[0], self.options.slack)
        if matching:
            hold = self.backend.grips()[self.pivot]
            goal = np.asarray(self.route.position(hold), dtype=float)
            self.queue.insert(0, hold)
        self.move = Move(hold, self.reacher, bool(matching))
        self.record.moves.append(self.move)
        targets = [(self.reacher, goal)]
        tip = self.backend.rooting.chains[0].end
        if tip != self.reacher:
            targets.insert(0, (tip, self.neck_goal(pivot_pos, goal, self.sides[self.pivot])))
        self.targets = targets
        p.set_task([(node, g[None]) for node, g in targets])
        p.replan(self.rng)

    def _finish_move(self) -> None:
        self.backend.grasp(self.reacher, self.move.hold, release=self.pivot)
        self.move.reached = True
        self.queue.pop(0)
        self.move = None
        self.planner.since_switch[...] = 0

    def run(self, on_tick: TickCallback | None = None, on_move: TickCallback | None = None) -> RunRecord:
        """Follow the route to the end, a stuck move, the tick cap or Ctrl-C; never raises on those."""
        rec, o = self.record, self.options
        wall = time.perf_counter()
        try:
            while True:
                if not self.queue:
                    rec.reached_finish = True
                    break
                if self.move is None:
                    self._start_move()
                if self.backend.reached(self.reacher, self.move.hold):
                    self._finish_move()
                    if on_move is not None:
                        on_move(self)
                    continue
                if self.move.ticks >= o.move_budget:
                    self.move.stuck = True
                    rec.reason = f"stuck: hold {self.move.hold} not reached in {o.move_budget} ticks"
                    break
                if o.max_ticks is not None and rec.ticks >= o.max_ticks:
                    rec.reason = f"max_ticks: {o.max_ticks} ticks used"
                    break
                p = self._observe()
                q = p.q[0].copy()
                p.step()
                ok = self.backend.realise(p.q[0] - q)
                self.move.ticks += 1
                rec.ticks += 1
                if on_tick is not None:
                    on_tick(self)
                if not ok:
                    rec.reason = "diverged"
                    break
        except KeyboardInterrupt:
            rec.reason = "interrupted"
        rec.sim_time_s = self.backend.time
        rec.wall_time_s = time.perf_counter() - wall
        rec.backend_fields = self.backend.summary_fields()
        return rec
