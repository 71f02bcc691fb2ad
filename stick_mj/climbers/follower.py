"""Route following (report 3.7, 3.8): climb a route's sequence on a backend.

:class:`RouteFollower` climbs a route's sequence on a :class:`~stick_mj.simulation.bodies.Backend`
(the body: :class:`~stick_mj.simulation.bodies.KinematicBackend`, or
:class:`~stick_mj.simulation.physics_body.PhysicsBackend` in MuJoCo). The follower owns route progress, goal
selection, matching hands, the pivot-switch decision, the blend (through a one-agent
:class:`~stick_mj.planning.planner.Planner` per pivot), stuck detection (a per-move tick budget) and
the :class:`RunRecord` / summary; the backend owns the state, realises each tick's clamped
``dq``, grasps and releases. A tree agent's holding-chain tip (the two-arm neck) gets its
goal from a pluggable :data:`~stick_mj.planning.neck_goals.NeckGoal` (the controller's,
:attr:`~stick_mj.planning.planner.Controller.neck_goal`, unless the options give one)::

    follower = RouteFollower(KinematicBackend(agent, route), route, make_controller("nprs-gd", agent), seed=0)
    record = follower.run(on_tick=None, on_move=None)     # never loops forever, never raises on Ctrl-C
    summary = record.summary(agent=agent.name, route=route.name, controller="nprs-gd", backend="kinematic", seed=0)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stick_mj.infra import interrupt
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.neck_goals import NeckGoal, default_neck_goal
from stick_mj.planning.planner import Controller, Planner, gd_local, initial_pose
from stick_mj.simulation.bodies import Backend
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route
from stick_mj.world.rules import SLACK, pivot_side, wrong_side


@dataclass(frozen=True)
class FollowOptions:
    """Route-following parameters (ticks are control ticks)."""

    move_budget: int = 1000
    """Ticks one move may take before it is recorded stuck and the run ends."""
    max_ticks: int | None = None
    """Total tick cap (None: only the per-move budget, which bounds every run)."""
    match_threshold: float = SLACK
    """Matching-hands threshold (report 3.8): goals within this of the pivot's x never match, m."""
    neck_goal: NeckGoal | None = None
    """Neck-goal source for tree agents (default: the controller's, else :func:`default_neck_goal`)."""
    sides: dict[str, int] | None = None
    """Per pivot effector, the side (+1/-1) of the free hand (default :func:`pivot_side`)."""

    def __post_init__(self) -> None:
        if isinstance(self.move_budget, bool) or not isinstance(self.move_budget, int) or self.move_budget < 1:
            raise field_error(PlannerError, "follow options", "move_budget", self.move_budget, "must be an int >= 1")
        if self.max_ticks is not None and (isinstance(self.max_ticks, bool) or not isinstance(self.max_ticks, int)
                                           or self.max_ticks < 1):
            raise field_error(PlannerError, "follow options", "max_ticks", self.max_ticks,
                              "must be None or an int >= 1")
        if not (isinstance(self.match_threshold, (int, float)) and 0 < self.match_threshold < math.inf):
            raise field_error(PlannerError, "follow options", "match_threshold", self.match_threshold,
                              "must be positive and finite")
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


def check_followable(agent: Agent, route: Route) -> None:
    """A :class:`PlannerError` (or :class:`~stick_mj.infra.exceptions.RouteError`) unless the route
    follower can climb ``route`` with ``agent``: one held effector at the start, two effectors."""
    route.check_agent(agent)
    if len(route.start) != 1:
        raise field_error(PlannerError, route.source, "start", route.start,
                          "the route follower starts from exactly one held effector")
    if len(agent.effectors) != 2:
        raise field_error(PlannerError, agent.name, "effectors", agent.effectors,
                          "the route follower alternates two effectors (one holding, one reaching)")


class RouteFollower:
    """Climb a route with a controller on a backend (report 3.7, 3.8; module docstring).

    Each tick: if the free effector has reached its goal hold, grasp it and release the
    pivot (the pivot switch) and take the next hold; a new goal on the wrong side of the
    pivot (``side * (goal_x - pivot_x) < -match_threshold``) first makes the free hand *match*: it
    goes to the pivot's hold (report 3.8), then the switch flips the side. Every new goal
    is a replan (global phase, ticks reset). Otherwise one planner tick is realised. A move
    that exceeds ``move_budget`` ticks is recorded and ends the run with reason ``stuck``.
    """

    release_at_once = False
    """Whether a grasp lets go of the old hold at once (else as the backend balances it)."""

    def __init__(self, backend: Backend, route: Route, controller: Controller, seed: int,
                 options: FollowOptions = FollowOptions()):
        agent = backend.agent
        check_followable(agent, route)
        self.backend = backend
        self.route = route
        self.controller = controller
        self.options = options
        self.rng = np.random.default_rng(seed)
        self.sides = options.sides or {e: pivot_side(agent, e) for e in agent.effectors}
        self.neck_goal = options.neck_goal or controller.neck_goal or default_neck_goal(agent)
        self._planners: dict[str, Planner] = {}
        self.record = RunRecord(holds_total=len(route.sequence))
        self.queue: list[str] = list(route.sequence)
        self.move: Move | None = None
        self.refusal = ""
        """Why the controller cannot do the current move ("" while it can)."""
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
            self._planners[pivot] = Planner(self.backend.rooting, self.controller, local_phase=self._local_phase)
        return self._planners[pivot]

    def _local_phase(self, planner: Planner) -> np.ndarray:
        """The backend's own local step when it has one (physics: mink), else gradient descent on L."""
        relaxing = bool(planner.since_switch[0] < self.controller.relax_ticks)
        dq = self.backend.local_step(self.targets, float(planner.task.com_target_x[0]), relaxing)
        return gd_local(planner) if dq is None else dq[None]

    def _observe(self) -> Planner:
        p = self.planner
        q, pivot = self.backend.reference_pose()
        p.set_state(q[None], pivot[None], self.sides[self.pivot])
        return p

    def _start_move(self) -> None:
        hold = self.queue[0]
        p = self._observe()
        pivot_pos = p.pivot[0]
        goal = np.asarray(self.route.position(hold), dtype=float)
        matching = wrong_side(self.sides[self.pivot], goal[0], pivot_pos[0], self.options.match_threshold)
        if matching:
            hold = self.backend.grips()[self.pivot]
            goal = np.asarray(self.route.position(hold), dtype=float)
            self.queue.insert(0, hold)
        self.move = Move(hold, self.reacher, bool(matching))
        self.record.moves.append(self.move)
        self._plan_move(goal)

    def _move_budget(self) -> int:
        """Ticks the current move may take before it counts as stuck (``move_budget``)."""
        return self.options.move_budget

    def _plan_move(self, goal: np.ndarray) -> None:
        """Set the planner's task for the new move towards ``goal`` and replan."""
        p = self.planner
        pivot_pos = p.pivot[0]
        targets = [(self.reacher, goal)]
        tip = self.backend.rooting.chains[0].end
        if tip != self.reacher:
            targets.insert(0, (tip, self.neck_goal(pivot_pos, goal, self.sides[self.pivot])))
        self.targets = targets
        com_target_x = pivot_pos[None, 0] if self.controller.com_target == "pivot" else None
        p.set_task([(node, g[None]) for node, g in targets], com_target_x)
        p.replan(self.rng)

    def _step(self) -> np.ndarray:
        """One planner tick: the reference's ``dq``. A controller that cannot do the move sets
        :attr:`refusal` instead (the move is recorded stuck, the run ends)."""
        p = self._observe()
        q = p.q[0].copy()
        p.step()
        return p.q[0] - q

    def _reached(self) -> bool:
        """Whether the reaching hand may grasp its hold now (within the reach tolerance)."""
        return self.backend.reached(self.reacher, self.move.hold)

    def _realise(self, step: np.ndarray) -> bool:
        """Play one tick of what :meth:`_step` returned on the body (here the reference's ``dq``)."""
        return self.backend.realise(step)

    def _finish_move(self) -> None:
        self.backend.grasp(self.reacher, self.move.hold, release=self.pivot, at_once=self.release_at_once)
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
                interrupt.check()  # a signal whose own exception was swallowed still stops the climb
                if not self.queue:
                    rec.reached_finish = True
                    break
                if self.move is None:
                    self._start_move()
                if self._reached():
                    self._finish_move()
                    if on_move is not None:
                        on_move(self)
                    continue
                if self.move.ticks >= self._move_budget():
                    self.move.stuck = True
                    rec.reason = f"stuck: hold {self.move.hold} not reached in {self._move_budget()} ticks"
                    break
                if o.max_ticks is not None and rec.ticks >= o.max_ticks:
                    rec.reason = f"max_ticks: {o.max_ticks} ticks used"
                    break
                dq = self._step()
                if self.refusal:
                    self.move.stuck = True
                    rec.reason = f"stuck: {self.refusal}"
                    break
                ok = self._realise(dq)
                self.move.ticks += 1
                rec.ticks += 1
                if on_tick is not None:
                    on_tick(self)
                if not ok:
                    rec.reason = self.backend.stop_reason or "diverged"
                    break
        except KeyboardInterrupt:
            rec.reason = "interrupted"
        rec.sim_time_s = self.backend.time
        rec.wall_time_s = time.perf_counter() - wall
        rec.backend_fields = self.backend.summary_fields()
        return rec
