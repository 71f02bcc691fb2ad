"""Controllers and the batched kinematic planner (report 3.1, 3.3-3.6).

A controller (:func:`make_controller`: ``gd``, ``relax-gd``, ``nprs-gd``, ``csrs-gd``, ``cem``) has a
global phase (NPRS or CSRS, a pose ``q*`` solved when a goal is set: :mod:`stick_mj.planning.sampling`)
and a local phase (by default :func:`gd_local`, descent on :mod:`stick_mj.planning.loss`).
:class:`Planner` runs ``B`` agents in lockstep with one rooting; each tick it blends
``dq = a (q* - q) + (1 - a) local(q)`` with ``a = (1 + t)^-blend_power`` (``t`` ticks since the
last replan), clamps ``dq`` and then ``q`` per joint. ``local_phase`` is pluggable (a physics body
substitutes its own IK). The update law, the controllers' defaults, the departures from the
original with their measurements, and the API are docs/planner.md's; route following is
:mod:`stick_mj.climbers.follower`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace

import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.loss import Goals, Loss, LossWeights, make_goals
from stick_mj.planning.neck_goals import NeckGoal, cem_neck_goal
from stick_mj.planning.sampling import Sampler, SampleWeights
from stick_mj.world.agents import Agent
from stick_mj.world.kinematics import Rooting


@dataclass(frozen=True)
class Controller:
    """A controller's parameters (the laws: docs/planner.md, *The maths*)."""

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
    com_target: str = "midpoint"
    """The COM-x target ``x*``: ``midpoint`` of pivot and goal (the report) or ``pivot`` (the
    COM over the holding hand: the only static pose for a grip that carries little moment)."""
    neck_goal: NeckGoal | None = None
    """Where a tree agent's neck goes for a hand goal (None: the follower's default heuristic)."""

    def loss_weights(self) -> LossWeights:
        return LossWeights(end_gain=self.end_gain, com_x_gain=self.com_x_gain, com_y_gain=self.com_y_gain,
                           com_discount=self.com_discount)


CONTROLLERS = ("gd", "relax-gd", "nprs-gd", "csrs-gd", "cem")


def check_option(source: str, key: str, value: object, default: object) -> None:
    """A controller option's value must be like its default: the same type for a flag or a
    name, a finite number for a number (whole for a whole one); else a one-line PlannerError."""
    if isinstance(default, bool) or isinstance(default, str):
        ok = type(value) is type(default)
    elif isinstance(default, (int, float)):
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
        ok = ok and (isinstance(value, numbers.Integral) or not isinstance(default, int))
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise field_error(PlannerError, source, key, value, f"must be like {default!r}")


def make_controller(name: str, agent: Agent | None = None, **overrides: object) -> Controller:
    """A controller by name with the original's defaults for ``agent``, fields overridden."""
    if name == "gd":
        c = Controller("gd", None, end_step=0.03, com_x_gain=0.2, com_y_gain=0.1, com_y_mode="hinge")
    elif name == "relax-gd":
        c = Controller("relax-gd", None, end_step=0.03, com_x_gain=0.2, com_y_gain=0.1, com_y_mode="hinge",
                       relax_ticks=50)
    elif name in ("nprs-gd", "csrs-gd"):
        c = Controller(name, name.split("-")[0], blend_power=0.8)
    elif name == "cem":
        if agent is None or len(agent.chains) != 2:
            raise field_error(PlannerError, "--controller", "controller", name,
                              f"the neck policy needs a two-arm agent, not {agent.name if agent else None}")
        c = Controller(name, "nprs", neck_goal=cem_neck_goal(agent))
    else:
        known = ", ".join(CONTROLLERS)
        raise field_error(PlannerError, "--controller", "controller", name, f"unknown (known: {known})")
    if agent is not None and len(agent.chains) > 1:
        c = replace(c, sample_weights=SampleWeights(end=10.0), blend_power=0.5, own_chain=True)
    options = {f.name for f in fields(Controller)} - {"name", "global_phase", "neck_goal"}
    for key, value in overrides.items():
        if key not in options:
            known = ", ".join(sorted(options))
            raise field_error(PlannerError, "controller", key, value, f"unknown option (known: {known})")
        if key == "end_step" and value is None:
            continue
        check_option(f"controller {name}", key, value, getattr(c, key))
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
    if c.com_target not in ("midpoint", "pivot"):
        raise bad("com_target", "must be 'midpoint' or 'pivot'")


LocalPhase = Callable[["Planner"], np.ndarray]


def gd_local(planner: Planner) -> np.ndarray:
    """Gradient descent on L (docs/planner.md, *Update law*): the default local phase, ``(B, n)``."""
    c = planner.controller
    if c.com_y_mode == "decay":
        k_y = c.com_y_gain / (1.0 + planner.ticks)
    else:
        k_y = c.com_y_gain
    dq = planner.loss.descent(planner.q, planner.pivot, task=planner.task, end_gain=c.end_gain, end_step=c.end_step,
                              com_x_gain=c.com_x_gain, com_y_gain=k_y,
                              com_y_hinge=c.com_y_mode == "hinge", own_chain=c.own_chain,
                              bounds=planner.bounds if c.project_end else None)
    if c.relax_ticks:
        relaxing = planner.since_switch < c.relax_ticks
        if relaxing.any():
            relax = planner.loss.descent(planner.q, planner.pivot, task=planner.task, end_gain=0.0, end_step=None,
                                         com_x_gain=c.relax_com_x_gain, com_y_gain=c.relax_com_y_gain)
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
        self.task: Goals | None = None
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
        self.task = make_goals(self.rooting, targets, self.pivot, com_target_x)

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
        NPRS draws one shared sample set for the call (see :mod:`stick_mj.planning.sampling`).
        """
        if self.task is None:
            raise PlannerError("planner: set_task before replan")
        idx = np.arange(self.batch) if agents is None else np.asarray(agents)
        c = self.controller
        if c.global_phase is None:
            self.q_star[idx] = self.q[idx]
        else:
            sub = Goals(self.task.vertices, self.task.goals[idx], self.task.com_target_x[idx])
            if c.global_phase == "nprs":
                self.q_star[idx] = self.sampler.nprs(self.q[idx], self.pivot[idx], task=sub, side=self.side[idx],
                                                     rng=rng, n_samples=c.n_samples)
            else:
                self.q_star[idx] = self.sampler.csrs(self.q[idx], self.pivot[idx], task=sub, side=self.side[idx],
                                                     rng=rng, n_samples=c.n_samples, radius=c.csrs_radius,
                                                     rounds=c.csrs_rounds, shrink=c.csrs_shrink)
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
