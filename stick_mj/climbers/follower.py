"""Route following (report 3.7, 3.8): the report's climber, a route's sequence on a rooted body.

:class:`RouteFollower` is a :class:`~stick_mj.climbers.base.Climber` of a body with one pivot at a
time (:class:`~stick_mj.simulation.bodies.RootedBody`: the kinematic body, or
:class:`~stick_mj.simulation.physics_body.PhysicsBody` in MuJoCo). It owns route progress, goal
selection, matching hands, the pivot-switch decision, the blend (through a one-agent
:class:`~stick_mj.planning.planner.Planner` per pivot), the move budget and the run record; the body
owns the state, plays each tick's clamped ``dq`` (a :class:`~stick_mj.simulation.body.JointStep`),
grasps and releases. A tree agent's holding-chain tip (the two-arm neck) gets its goal from a
pluggable :data:`~stick_mj.planning.neck_goals.NeckGoal`. The climb itself is
:func:`stick_mj.climbers.loop.run_climb`::

    follower = RouteFollower(KinematicBody(agent, route), route, make_controller("nprs-gd", agent), seed=0)
    summary = run_climb(follower, agent=agent.name, route=route.name, controller="nprs-gd", seed=0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stick_mj.climbers.base import Stop
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.neck_goals import NeckGoal, default_neck_goal
from stick_mj.planning.planner import Controller, Planner, gd_local, initial_pose
from stick_mj.simulation.bodies import RootedBody
from stick_mj.simulation.body import JointStep, Reference
from stick_mj.world.routes import Route, check_followable
from stick_mj.world.rules import SLACK, pivot_side, wrong_side


@dataclass(frozen=True)
class FollowOptions:
    """Route-following parameters (ticks are control ticks)."""

    move_budget: int = 1000
    """Ticks one move may take before it is recorded stuck and the run ends."""
    match_threshold: float = SLACK
    """Matching-hands threshold (report 3.8): goals within this of the pivot's x never match, m."""
    neck_goal: NeckGoal | None = None
    """Neck-goal source for tree agents (default: the controller's, else :func:`default_neck_goal`)."""
    sides: dict[str, int] | None = None
    """Per pivot effector, the side (+1/-1) of the free hand (default :func:`pivot_side`)."""

    def __post_init__(self) -> None:
        if isinstance(self.move_budget, bool) or not isinstance(self.move_budget, int) or self.move_budget < 1:
            raise field_error(PlannerError, "follow options", "move_budget", self.move_budget, "must be an int >= 1")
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

    @property
    def holds_reached(self) -> int:
        return sum(m.reached and not m.matching for m in self.moves)

    @property
    def stuck_moves(self) -> int:
        return sum(m.stuck for m in self.moves)

    def fields(self) -> dict:
        """The climber's fields of the run summary (:meth:`~stick_mj.climbers.base.Climber.record`)."""
        return {"reached_finish": self.reached_finish, "holds_total": self.holds_total,
                "holds_reached": self.holds_reached, "matches": sum(m.matching and m.reached for m in self.moves),
                "stuck_moves": self.stuck_moves, "moves": [m.to_dict() for m in self.moves]}


TIMING_FIELDS = ("wall_time_s",)
"""Summary fields that differ between runs with the same seed."""

class RouteFollower:
    """Climb a route with a controller on a rooted body (report 3.7, 3.8; module docstring).

    Each tick: if the free effector has reached its goal hold, grasp it and release the
    pivot (the pivot switch) and take the next hold; a new goal on the wrong side of the
    pivot (``side * (goal_x - pivot_x) < -match_threshold``) first makes the free hand *match*: it
    goes to the pivot's hold (report 3.8), then the switch flips the side. Every new goal
    is a replan (global phase, ticks reset). Otherwise one planner tick is realised. A move
    that exceeds ``move_budget`` ticks is recorded and ends the run with reason ``stuck``.
    """

    release_at_once = False
    """Whether a grasp lets go of the old hold at once (else as the backend balances it)."""

    def __init__(self, body: RootedBody, route: Route, controller: Controller, seed: int,
                 options: FollowOptions = FollowOptions()):
        agent = body.agent
        check_followable(agent, route)
        self.name = controller.name
        self.body = body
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
        body.reset(pivot, initial_pose(body.rooting_at(pivot)), dict(route.start))

    @property
    def pivot(self) -> str:
        return self.body.rooting.pivot

    @property
    def reacher(self) -> str:
        return next(e for e in self.body.agent.effectors if e != self.pivot)

    @property
    def planner(self) -> Planner:
        pivot = self.pivot
        if pivot not in self._planners:
            self._planners[pivot] = Planner(self.body.rooting, self.controller, local_phase=self._local_phase)
        return self._planners[pivot]

    def _local_phase(self, planner: Planner) -> np.ndarray:
        """The backend's own local step when it has one (physics: mink), else gradient descent on L."""
        relaxing = bool(planner.since_switch[0] < self.controller.relax_ticks)
        dq = self.body.local_step(self.targets, float(planner.task.com_target_x[0]), relaxing)
        return gd_local(planner) if dq is None else dq[None]

    def _observe(self) -> Planner:
        p = self.planner
        q, pivot = self.body.reference_pose()
        p.set_state(q[None], pivot[None], self.sides[self.pivot])
        return p

    def _start_move(self) -> None:
        hold = self.queue[0]
        p = self._observe()
        pivot_pos = p.pivot[0]
        goal = np.asarray(self.route.position(hold), dtype=float)
        matching = wrong_side(self.sides[self.pivot], goal[0], pivot_pos[0], self.options.match_threshold)
        if matching:
            hold = self.body.grips()[self.pivot]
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
        tip = self.body.rooting.chains[0].end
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
        return self.body.reached(self.reacher, self.move.hold)

    def _reference(self, step: np.ndarray) -> Reference:
        """What the body plays of what :meth:`_step` returned (here the reference's ``dq``)."""
        return JointStep(step)

    def _finish_move(self) -> None:
        self.body.grasp(self.reacher, self.move.hold, release=self.pivot, at_once=self.release_at_once)
        self.move.reached = True
        self.queue.pop(0)
        self.move = None
        self.planner.since_switch[...] = 0

    # --- the climber protocol (stick_mj.climbers.base.Climber) ---------------------------------

    @property
    def ticks(self) -> int:
        return self.record.ticks

    def decide(self) -> Stop | None:
        """Grasp a reached hold (the pivot switch) and take the next move."""
        while True:
            if not self.queue:
                self.record.reached_finish = True
                return Stop()
            if self.move is None:
                self._start_move()
            if not self._reached():
                return None
            self._finish_move()

    def tick(self) -> Reference | Stop:
        """One planner tick (a controller that cannot do the move refuses it: a stop)."""
        step = self._step()
        if self.refusal:
            self.move.stuck = True
            self.record.reason = f"stuck: {self.refusal}"
            return Stop(self.record.reason)
        return self._reference(step)

    def ticked(self, realised: bool) -> None:
        self.move.ticks += 1
        self.record.ticks += 1

    def over_budget(self) -> str:
        budget = self._move_budget()
        if self.move is None or self.move.ticks < budget:
            return ""
        self.move.stuck = True
        return f"stuck: hold {self.move.hold} not reached in {budget} ticks"

    def progress(self) -> tuple[int, int]:
        return self.record.holds_reached, self.record.holds_total

    def goal(self) -> np.ndarray | None:
        return None if self.move is None else np.asarray(self.route.position(self.move.hold), dtype=float)

    def summary_fields(self) -> dict:
        return self.record.fields()
