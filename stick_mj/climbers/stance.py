"""The stance climber: a figure on several holds at once (the humanoid), one limb moving at a time.

A route's ``stances`` (:mod:`stick_mj.world.routes`) are climbed move by move, each taking one
effector ``e`` from its hold to the next: **balance** (the global phase,
:meth:`~stick_mj.planning.stance_planner.StancePlanner.torso`, puts the COM over the stance's
support without ``e``), **check** (:meth:`~stick_mj.planning.stance_planner.StancePlanner.may_start`:
the rest of the stance holds the body within the grip limits), **reach** (``e`` lets go and
travels; a foot up, over and down) and **place**. Between key poses the local phase interpolates
the torso and solves every held limb exactly onto its hold
(:class:`~stick_mj.world.stances.StancePoser`). The climber is a
:class:`~stick_mj.climbers.base.Climber`; each tick's reference is a
:class:`~stick_mj.simulation.body.StancePose` for a body of :mod:`stick_mj.simulation.stance_bodies`.
The rules of each step, the local phase's speeds, the sliding foot and the figures:
docs/humanoid.md, "The stance climber".
"""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass, field, replace

import numpy as np

from stick_mj.climbers.base import Stop
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.stance_planner import StanceOptions, StancePlanner, foot_normal, start_pose
from stick_mj.simulation.body import StancePose
from stick_mj.simulation.scene import LEDGE_HALF_WIDTH, SceneOptions, effector_point
from stick_mj.simulation.stance_bodies import KinematicStanceBody, PhysicsStanceBody, StanceBodyOptions
from stick_mj.world.agents import Agent
from stick_mj.world.grips import default_limits
from stick_mj.world.routes import Route
from stick_mj.world.rules import SLACK, within, wrap
from stick_mj.world.stances import Stance, StanceMove, StancePoser, max_simultaneous_holds, route_stances, stance_moves

__all__ = ["StanceFollower", "StanceOptions", "make_stance_body", "make_stance_climber"]

Ticks = Generator[StancePose, bool, "bool | str | None"]
"""A part of the climb: yields each tick's reference, is sent whether the body realised it, and
returns whether the climb goes on (a path's back-off returns what stopped it)."""


CAREFUL_FOLD = 0.25
"""The held elbows' margin from their most folded (rad) of :attr:`StanceFollower.careful`."""

REACH_VIAS = (0.08, 0.15)
"""Sideways offsets of a reach's via point, m (:meth:`StanceFollower._reach_path`)."""

JUMP = 3.0
"""A reference step above this many times a joint's rate in one tick is a jump (a limb flipping
to its other elbow or knee side): a path with one is not followed, a dwell's aim with one is not
taken (a flipped limb's reference loads the grips many times over, docs/humanoid.md)."""



@dataclass
class MoveRecord:
    effector: str
    source: str | None
    target: str | None
    reached: bool = False
    stuck: bool = False
    ticks: int = 0
    hand_load: float | None = None
    """The statics LP's largest hand-force share of the remaining stance when the move started."""
    retries: int = 0
    """Balances backed off (:attr:`StanceOptions.back_off`)."""
    reseats: int = 0
    """Standing feet put back on their holds' centres during the move (:attr:`StanceOptions.reseat`)."""

    def to_dict(self) -> dict:
        return {"effector": self.effector, "from": self.source, "hold": self.target, "reached": self.reached,
                "stuck": self.stuck, "ticks": self.ticks, "retries": self.retries, "reseats": self.reseats,
                "hand_load": None if self.hand_load is None else round(self.hand_load, 6)}


# --- the climber -------------------------------------------------------------------------------


@dataclass
class StanceRun:
    moves: list[MoveRecord] = field(default_factory=list)
    reached_finish: bool = False
    reason: str | None = None


class StanceFollower:
    """Climb a route's stances on a body, one tick at a time (module docstring; a
    :class:`~stick_mj.climbers.base.Climber`, ``name`` ``stance``)."""

    name = "stance"

    def __init__(self, body: KinematicStanceBody | PhysicsStanceBody, route: Route, *, seed: int = 0,
                 options: StanceOptions | None = None):
        options = options or StanceOptions()
        agent = body.agent
        route.check_agent(agent)
        if not route.stances:
            raise field_error(PlannerError, route.source, "stances", None,
                              f"agent {agent.name} climbs stances: the route needs a stances list")
        limits = default_limits(agent)
        if isinstance(body, PhysicsStanceBody) and body.scene.grip_limits is not None:
            limits = body.scene.grip_limits
        self.planner = StancePlanner(agent, options.sampler, options, limits.force, limits.torque)
        self.careful = StancePlanner(agent, options.sampler, replace(options, fold_margin=max(options.fold_margin,
                                                                                              CAREFUL_FOLD)),
                                     limits.force, limits.torque)
        """The global phase once a path has jumped a limb: held elbows kept from their most folded."""
        self.poser = self.planner.poser
        if isinstance(body, PhysicsStanceBody):
            body.statics = self.planner
        self.body, self.route, self.options = body, route, options
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.stances = route_stances(route)
        self.moves = stance_moves(self.stances)
        self.run_record = StanceRun()
        self.current: MoveRecord | None = None
        """The move under way (the last one once the climb has ended)."""
        self.stance: Stance = dict(self.stances[0])
        self.q = np.zeros(self.poser.rooting.n)
        self.root = np.zeros(2)
        self._ticks = 0
        self._start()
        self._steps = self._climb()
        self._sent: bool | None = None  # what the body said of the last reference (None: none played yet)
        self._pending: StancePose | None = None
        self._stop: Stop | None = None

    # --- the climber protocol ---------------------------------------------------------------

    @property
    def ticks(self) -> int:
        return self._ticks

    def decide(self) -> Stop | None:
        """The climb (:meth:`_climb`, a generator) run on to the next tick's reference: the grasps,
        releases, checks and paths between ticks; why it ended, or None."""
        if self._stop is not None:
            return self._stop
        try:
            self._pending = next(self._steps) if self._sent is None else self._steps.send(self._sent)
        except StopIteration:
            rec = self.run_record
            self._pending = None
            self._stop = Stop(None if rec.reached_finish else rec.reason or self.body.stop_reason)
            return self._stop
        return None

    def tick(self) -> StancePose | Stop:
        """The reference :meth:`decide` reached."""
        return self._stop if self._pending is None else self._pending

    def ticked(self, realised: bool) -> None:
        """The tick's bookkeeping: a standing foot that slid drags its point, the move's and the
        climb's tick counts; a body that can no longer be driven ends the climb (its reason)."""
        self._sent = realised
        self._slid()
        self.current.ticks += 1
        self._ticks += 1
        if not realised:
            self.run_record.reason = self.body.stop_reason

    def over_budget(self) -> str:
        """The move under way has used its ``move_budget`` ticks: it is stuck."""
        move = self.current
        if move is None or move.ticks < self.options.move_budget:
            return ""
        move.stuck = True
        self.run_record.reason = f"stuck: {move.effector} to {move.target} not done in {self.options.move_budget} ticks"
        return self.run_record.reason

    def progress(self) -> tuple[int, int]:
        return sum(m.reached for m in self.run_record.moves), len(self.moves)

    def goal(self) -> np.ndarray | None:
        move = self.current
        if move is None or move.target is None or move.reached:
            return None
        return self.hold(move.target)

    def summary_fields(self) -> dict:
        """``sampler``, ``reached_finish``, ``holds_total`` (moves), ``holds_reached``, ``matches`` (moves onto a
        hold another limb holds), ``max_simultaneous_holds``, ``stuck_moves`` and ``moves``."""
        rec = self.run_record
        reached = [m for m in rec.moves if m.reached]
        held = [dict(self.stances[0])]
        matches = 0
        for m in self.moves[:len(reached)]:
            st = dict(held[-1])
            matches += m.target in {h for e, h in st.items() if e != m.effector}  # onto a held hold
            st.pop(m.effector, None)
            if m.target is not None:
                st[m.effector] = m.target
            held.append(st)
        return {"sampler": self.options.sampler, "reached_finish": rec.reached_finish, "holds_total": len(self.moves),
                "holds_reached": len(reached),
                "matches": matches, "max_simultaneous_holds": max_simultaneous_holds(held),
                "stuck_moves": sum(m.stuck for m in rec.moves), "moves": [m.to_dict() for m in rec.moves]}

    # --- geometry ---------------------------------------------------------------------------

    def hold(self, hold: str) -> np.ndarray:
        return np.array(self.route.holds[hold], dtype=float)

    def target_point(self, effector: str, hold: str) -> np.ndarray:
        """Where ``effector`` goes on ``hold``: :func:`~stick_mj.simulation.scene.effector_point`."""
        return effector_point(self.body.agent, effector, self.hold(hold))

    def held_targets(self) -> dict[str, np.ndarray]:
        """The reference points of the held effectors: where they were placed (a foot pressed in)."""
        out = {}
        for e, hold in self.stance.items():
            p = self.body.placed.get(e, self.target_point(e, hold))
            if e in self.body.agent.feet:
                p = p - self.options.press * foot_normal(p, self.hold(hold))
            out[e] = p
        return out

    def _start(self) -> None:
        q, root = start_pose(self.planner, self.route, self.rng)
        points = {e: self.target_point(e, h) for e, h in self.stance.items()}
        self.q, self.root = self.body.reset(q, root, self.stance, points)

    # --- paths ------------------------------------------------------------------------------

    def _path(self, torso_to: tuple[np.ndarray, float], targets: dict[str, np.ndarray],
              moving: tuple[str, list[np.ndarray]] | None, free_relative: dict[str, np.ndarray],
              torso_by: float = 1.0, torso_via: tuple[np.ndarray, float] | None = None):
        """Reference poses ``(q, root, jump, in_range)``, one per tick, from the current pose to the
        torso ``torso_to``; the torso arrives when the moving effector is ``torso_by`` of the way along
        its path. ``jump``: the largest step of a joint in one tick as a share of its rate, after the
        path has been slowed down to keep it under 1 (above :data:`JUMP`, a limb flips to its other
        elbow or knee side somewhere on the path: no duration makes that smooth). ``in_range``:
        every pose keeps the held limbs (all but the moving one) within their joint ranges and angle
        limits (where one is not, the body stops at the range and the servos squeeze it). With
        ``torso_via``, the torso goes there first, then on to ``torso_to`` (two straight ways)."""
        o, dt = self.options, self.body.agent.control_dt
        neck0, angle0 = self.poser.torso_of(self.q, self.root)
        neck1, angle1 = np.asarray(torso_to[0], dtype=float), float(torso_to[1])
        if torso_via is None:
            duration = max(float(np.hypot(*(neck1 - neck0))) / o.torso_speed, abs(angle1 - angle0) / o.turn_speed,
                           0.1)
        else:
            neck_v, angle_v = np.asarray(torso_via[0], dtype=float), float(torso_via[1])
            duration = max((float(np.hypot(*(neck_v - neck0))) + float(np.hypot(*(neck1 - neck_v)))) / o.torso_speed,
                           (abs(angle_v - angle0) + abs(angle1 - angle_v)) / o.turn_speed, 0.1)
        cum = None
        if moving is not None:
            pts = np.array(moving[1], dtype=float)
            seg = np.hypot(*np.diff(pts, axis=0).T)
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            duration = max(duration, float(cum[-1]) / o.effector_speed)
        max_step = self.poser.rooting.max_step
        for _ in range(6):
            ticks = max(1, int(math.ceil(duration / dt)))
            u = np.arange(1, ticks + 1) / ticks
            s = u * u * u * (u * (6 * u - 15) + 10)  # smootherstep: no jerk at the ends
            st = np.minimum(1.0, s / torso_by)
            if torso_via is None:
                neck = neck0 + st[:, None] * (neck1 - neck0)
                angle = angle0 + st * (angle1 - angle0)
            else:
                first, second = np.minimum(1.0, 2.0 * st), np.maximum(0.0, 2.0 * st - 1.0)
                neck = neck0 + first[:, None] * (neck_v - neck0) + second[:, None] * (neck1 - neck_v)
                angle = angle0 + first * (angle_v - angle0) + second * (angle1 - angle_v)
            tg = {e: np.broadcast_to(p, (ticks, 2)) for e, p in targets.items()}
            if moving is not None:
                along = s * cum[-1]
                tg[moving[0]] = np.stack([np.interp(along, cum, pts[:, k]) for k in range(2)], axis=-1)
            q, root, ok = self.poser.pose(neck, angle, tg, free_relative)
            if moving is not None:  # a moving limb closes no chain: at its range it only stops
                ok = self.poser.pose(neck, angle, {e: p for e, p in tg.items() if e != moving[0]}, free_relative)[2]
            in_range = bool(ok.all())
            # start from the reference as it is (a grab leaves a hand's aim past its hold): the
            # difference fades out over the path
            fade = (1.0 - s)[:, None]
            q = q + fade * wrap(self.q - q[0])
            root = root + fade * (self.root - root[0])
            steps = np.abs(wrap(np.diff(np.vstack([self.q[None], q]), axis=0))).max(axis=0)
            worst = float((steps / max_step).max())
            if worst <= 1.0 or ticks >= o.move_budget:
                return q, root, worst, in_range
            duration = min(duration * worst * 1.1, o.move_budget * dt)
        return q, root, worst, in_range

    VIAS = ((0.0, -0.06), (0.0, -0.12), (-0.06, -0.06), (0.06, -0.06), (0.0, 0.06))
    """Offsets of the via torso (neck x, z from the middle of the way, m) tried when the straight
    path jumps a limb: a limb folded or stretched to its range half way (an arm at its 150 degree
    elbow where the neck passes its hand) has room when the torso goes round, mostly lower."""

    def _path_via(self, torso_to: tuple[np.ndarray, float], targets: dict[str, np.ndarray],
                  free_relative: dict[str, np.ndarray], via: tuple[np.ndarray, float] | None = None):
        """:meth:`_path` of a balance; when it jumps a limb or leaves a range, the first path through
        a via torso (``via``, the global phase's, then :attr:`VIAS`) whose two halves do neither (else
        the straight one)."""
        straight = self._path(torso_to, targets, None, free_relative)
        if straight[2] <= JUMP and straight[3]:
            return straight
        neck0, angle0 = self.poser.torso_of(self.q, self.root)
        middle = 0.5 * (neck0 + np.asarray(torso_to[0], dtype=float))
        start = self.q, self.root
        halfway = 0.5 * (angle0 + float(torso_to[1]))
        for point in ([] if via is None else [via]) + [(middle + np.array(d), halfway) for d in self.VIAS]:
            q1, root1, jump1, ok1 = self._path(point, targets, None, free_relative)
            if jump1 > JUMP or not ok1:
                continue
            self.q, self.root = q1[-1], root1[-1]
            q2, root2, jump2, ok2 = self._path(torso_to, targets, None, free_relative)
            self.q, self.root = start
            if jump2 <= JUMP and ok2:
                return np.vstack([q1, q2]), np.vstack([root1, root2]), max(jump1, jump2), True
        return straight

    def _reach_path(self, e: str, start: np.ndarray, goal: np.ndarray, *, aim: np.ndarray,
                    torso_to: tuple[np.ndarray, float], support: dict[str, np.ndarray],
                    free_relative: dict[str, np.ndarray], torso_via: tuple[np.ndarray, float] | None = None):
        """The reach path ``(q, root, jump, in_range)`` of ``e`` from ``start`` to ``aim`` (a foot: up,
        over and down onto it, the torso arriving once it has lifted, since a moving body would push
        off its new hold); when the straight way jumps a limb or leaves a held limb's range, the first
        way through a via point :data:`REACH_VIAS` m to either side of the middle that does neither
        (else the first that does not jump, else the least jump). ``torso_via``: the torso's via
        (:meth:`_path`)."""
        feet = self.body.agent.feet
        lift = np.array([0.0, self.options.lift])
        d = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
        side = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9)
        middle = 0.5 * (np.asarray(start, dtype=float) + goal)
        best = None
        offsets = (0.0, *(sign * r for r in REACH_VIAS for sign in (1.0, -1.0)))
        for early, offset in ((early, offset) for early in (False, True) for offset in offsets):
            via = [] if offset == 0.0 else [middle + offset * side + (lift if e in feet else 0.0)]
            way = [start, start + lift, *via, goal + lift, aim] if e in feet else [start, *via, goal]
            seg = np.hypot(*np.diff(np.array(way), axis=0).T)
            marks = np.cumsum(seg) / max(float(seg.sum()), 1e-9)
            # early: the torso arrives first (once a foot has lifted, half way for a hand), which
            # gives a rising limb room: a folded knee or elbow flipped where the limb led
            by = (marks[0] if early else marks[-2]) if e in feet else (0.5 if early else 1.0)
            path = self._path(torso_to, support, (e, way), free_relative, torso_by=float(by), torso_via=torso_via)
            if path[2] <= JUMP and path[3]:
                return path
            if best is None or (path[2] <= JUMP) > (best[2] <= JUMP) or (best[2] > JUMP and path[2] < best[2]):
                best = path
        return best

    def _follow(self, q: np.ndarray, root: np.ndarray, *, after_tick=None, back_off: bool = False,
                after_retrace=None, moving: str = "", slide: float | None = None) -> Ticks:
        """Follow the path; False when the climb ends. With ``back_off``, a hand's grip share above
        :attr:`StanceOptions.back_off` (or, with ``slide``, a standing foot but ``moving`` further
        than ``slide`` from its hold's centre) retraces the path followed so far (``after_retrace``
        after each of its ticks) and returns what stopped it."""
        for k in range(len(q)):
            if not (yield from self._tick(q[k], root[k])):
                return False
            if after_tick is not None:
                after_tick()
            share = self.body.grip_share()
            slid = [] if slide is None else self._off_centre(moving, set(), slide)
            if back_off and (share > self.options.back_off or slid):
                for j in range(k - 1, -1, -1):
                    if not (yield from self._tick(q[j], root[j])):
                        return False
                    if after_retrace is not None:
                        after_retrace()
                return f"loaded a hand to {share:.2f} of grip_force" if share > self.options.back_off else \
                    f"{slid[0]} slid {slide * 100:.0f} cm from the centre of {self.stance[slid[0]]}"
        return True

    def _tick(self, q: np.ndarray, root: np.ndarray) -> Ticks:
        """Yields the tick's reference (every standing foot's leg re-solved onto where it stands); is
        sent whether the body realised it, once :meth:`ticked` has done the tick's bookkeeping."""
        q = self._standing(q, root)
        self.q, self.root = q, root
        return (yield StancePose(q, root))

    def _slid(self) -> None:
        """A standing foot more than ``foot_slip`` along its ledge from where it stands drags that
        point along: the point stays ``foot_slip`` behind the foot (the reference moves smoothly),
        and ``foot_edge`` inside the ledge's end (the leg's servo then holds the foot on its ledge)."""
        for e, hold in self.stance.items():
            placed = self.body.placed.get(e)
            if e in self.body.agent.feet and placed is not None:
                x = float(self.body.effector_position(e)[0])
                slip = self.options.foot_slip
                if abs(x - placed[0]) > slip:
                    centre, room = float(self.hold(hold)[0]), LEDGE_HALF_WIDTH - self.options.foot_edge
                    x = float(np.clip(x - math.copysign(slip, x - placed[0]), centre - room, centre + room))
                    self.body.placed[e] = np.array([x, placed[1]])

    def _standing(self, q: np.ndarray, root: np.ndarray) -> np.ndarray:
        """The reference ``q`` with every standing foot's leg re-solved onto where it stands (the
        path was made before a foot slid; the torso and the other limbs are the path's)."""
        targets = self.held_targets()
        feet = [e for e in self.stance if e in self.body.agent.feet and e in targets and
                float(np.abs(self.poser.point(q, root, e) - targets[e]).max()) > 1e-6]
        if not feet:
            return q
        neck, angle = self.poser.torso_of(q, root)
        free = self.poser.free_relative(q)
        qq, _, ok = self.poser.pose(neck[None], np.array([angle]), {e: targets[e] for e in feet}, free)
        if not ok[0]:
            return q
        out = q.copy()
        for e in feet:
            links = list(self.poser.limbs[e].links)
            out[links] = qq[0][links]
        return out

    # --- one move ---------------------------------------------------------------------------

    def _move(self, m: StanceMove, rec: MoveRecord | None = None) -> Ticks:
        """One move of the route; with ``rec``, a re-seat (:meth:`_reseat`): not one of the route's
        moves, and no foot is re-seated before it."""
        reseat = rec is not None
        tries, slide = (0, self.options.reseat_slide) if reseat else (self.options.retries, None)
        if rec is None:
            rec = MoveRecord(m.effector, m.source, m.target)
            self.run_record.moves.append(rec)
        self.current = rec
        agent = self.body.agent
        e = m.effector
        free = self.poser.free_relative(self.q)
        if not {k for k in self.stance if k != e}:
            raise field_error(PlannerError, self.route.source, "stances", e, "a move must leave something held")
        goal = None if m.target is None else self.target_point(e, m.target)
        source = None if m.source is None else self.target_point(e, m.source)

        def move_foot(to: str | None = m.target, point: np.ndarray | None = goal, off: str | None = m.source) -> None:
            if e in agent.feet:
                self.body.move_foot(e, off, to, point)

        def move_back() -> None:  # the reach retraced: the foot's ledges switch back
            move_foot(m.source, source, m.target)

        planner = self.planner
        refused: set[str] = set()  # feet whose re-seat was refused in this move
        while True:  # one try: balance, check, reach; a back-off or a reach that jumps tries again
            for foot in [] if reseat else self._off_centre(e, refused, self.options.reseat):
                done = yield from self._reseat(foot, rec)
                if done is False:
                    return False
                if done is None:
                    refused.add(foot)
            held = self.held_targets()
            support = {k: p for k, p in held.items() if k != e}
            holds = {k: self.hold(h) for k, h in self.stance.items()}
            reach_targets = dict(support)
            if goal is not None:
                reach_targets[e] = goal - (self.options.press * np.array([0.0, 1.0]) if e in agent.feet else 0.0)
            here = self.poser.torso_of(self.q, self.root)
            torso_reach, _ = planner.torso(here, reach_targets, free_relative=free, support=support, holds=holds,
                                           rng=self.rng)
            # balance: the current stance, COM over the support without e, close to the reach torso, by a
            # path from here that keeps every held limb in range
            torso_bal, _, via = planner.torso_path(torso_reach, held, free_relative=free, support=support,
                                                   holds=holds, rng=self.rng, path_from=here,
                                                   onward=None if goal is None else (torso_reach, support))
            q, root, jump, _ = self._path_via(torso_bal, held, free, via)
            done = (yield from self._follow(q, root, back_off=True, moving=e, slide=slide)) if jump <= JUMP else None
            if done is False:
                return False
            if done is not True:
                what = f"a limb jumps on the path ({jump:.1f} x a joint's rate in a tick)" if done is None else done
                if not self._retry(rec, f"balancing for {e} to {m.target}: {what}", tries):
                    return False
                planner = self.careful if done is None else self.planner  # a jump: an arm folded to its limit
                continue
            for _ in range(self.options.settle_ticks):
                if not (yield from self._tick(self.q, self.root)):
                    return False
            actual = {k: self.body.effector_position(k) for k in support}
            may, rec.hand_load = self.planner.may_start(self.body.com(), actual, holds)
            if not may:
                rec.stuck = True
                share = "cannot" if rec.hand_load is None else f"needs {rec.hand_load:.2f} of grip_force to"
                self.run_record.reason = f"stuck: the stance without {e} {share} hold the body (move to {m.target})"
                return False
            if goal is None:
                while m.source is not None and not self.body.release(e, m.source):
                    if not (yield from self._tick(self.q, self.root)):
                        return False
                break
            # reach: the path first (one that jumps a limb is refused before the limb lets go), then let
            # go (a body that lets go by its own rule may take some ticks), travel, place
            start = self.body.effector_position(e)
            q, root, jump, in_range = self._reach_way(e, start, goal, reach_targets, support, holds, free,
                                                      torso_reach)
            if jump > JUMP:
                if not self._retry(rec, f"the path of {e} to {m.target} jumps a limb ({jump:.1f} x a joint's "
                                        f"rate in a tick) by every way tried: refused before letting go", tries):
                    return False
                planner = self.careful
                continue
            if not in_range and rec.retries < tries:
                # a supporting limb leaves its range on the way (the servos would squeeze the body
                # between its holds there): balance anew; the last try goes on, watched by back_off
                rec.retries += 1
                planner = self.planner
                continue
            while m.source is not None and not self.body.release(e, m.source):
                if not (yield from self._tick(self.q, self.root)):
                    return False
            self.stance.pop(e, None)
            done = yield from self._follow(q, root, after_tick=move_foot, back_off=True, after_retrace=move_back,
                                           moving=e, slide=slide)
            if done is False:
                return False
            if done is True:
                placed = yield from self._place(e, m.target, goal, reach_targets[e], support, free, move_foot)
                if placed is None:
                    return False
                if placed:
                    break
                if not (yield from self._follow(q[::-1], root[::-1], after_tick=move_back)):
                    return False
                what = f"{e} did not reach {m.target}"
            else:
                what = f"reaching for {e} to {m.target}: {done}"
            # a hand loaded past back_off while the limb was in the air, or the limb short of its hold:
            # the body has retraced the reach, the limb goes back onto its hold, and the move is tried
            # again from a new balance
            back = reach_targets[e] if source is None else \
                source - (self.options.press * np.array([0.0, 1.0]) if e in agent.feet else 0.0)
            placed = True if m.source is None else (yield from self._place(e, m.source, source, back, support, free,
                                                                           move_back))
            if placed is None:
                return False
            if not placed:
                rec.stuck = True
                self.run_record.reason = f"stuck: {what}, and it did not get back onto {m.source}"
                return False
            if not self._retry(rec, what, tries):
                return False
            planner = self.planner
        if goal is None:
            self.stance.pop(e, None)
            rec.reached = True
            return True
        rec.reached = True
        return (yield from self._seat(free))

    def _off_centre(self, moving: str, skip: set[str], limit: float) -> list[str]:
        """The standing feet but ``moving`` and ``skip`` further than ``limit`` along their ledges
        from their holds' centres."""
        return [f for f, hold in self.stance.items() if f in self.body.agent.feet and f != moving and f not in skip
                and abs(float(self.body.effector_position(f)[0]) - float(self.hold(hold)[0])) > limit]

    def _reseat(self, f: str, move: MoveRecord) -> Ticks:
        """Put a standing foot that has slid along its ledge back on its hold's centre before
        ``move`` goes on: a move of the foot from its hold onto the same hold (balance over the other
        limbs, lift, down onto the centre), tried once: a hand loaded past ``back_off`` or the other
        foot sliding past ``reseat_slide`` retraces it. True when the foot is back on the centre;
        None when the re-seat was refused and the foot is on its hold (the move goes on without it);
        False when the climb has ended."""
        hold = self.stance[f]
        rec = MoveRecord(f, hold, hold)
        done = yield from self._move(StanceMove(f, hold, hold), rec)
        self.current = move
        move.ticks += rec.ticks
        if done:
            move.reseats += 1
            return True
        if self._sent is False or f not in self.stance:
            return False
        self.run_record.reason = None
        return None

    def _retry(self, rec: MoveRecord, what: str, tries: int) -> bool:
        """Count a try of the move; False (the move refused, ``what`` its reason) after ``tries``."""
        if rec.retries >= tries:
            rec.stuck = True
            self.run_record.reason = f"stuck: {what}, {rec.retries + 1} tries"
            return False
        rec.retries += 1
        return True

    def _reach_way(self, e: str, start: np.ndarray, goal: np.ndarray, reach_targets: dict[str, np.ndarray],
                   support: dict[str, np.ndarray], holds: dict[str, np.ndarray], free: dict[str, np.ndarray],
                   planned: tuple[np.ndarray, float]):
        """The reach path ``(q, root, jump, in_range)`` by :meth:`_reach_path`, the first way that neither
        jumps a limb nor takes a supporting limb out of its ranges: to the reach pose chosen by its path
        from here (the global phase's, through its via torso if it has one), to one that keeps the arms
        from their most folded, to ``planned`` (the reach pose the balance was chosen for), or with the
        torso kept where it is (only the limb moves: the support stays in the pose the balance put it
        in, when the limb reaches its hold from there); else the first that does not jump."""
        here = self.poser.torso_of(self.q, self.root)
        best = None
        for planner in (self.planner, self.careful, planned, None):
            via = None
            if isinstance(planner, tuple):
                torso_reach = planner
            elif planner is None:
                neck, angle = here
                if not self.poser.pose(neck[None], np.array([angle]), reach_targets, free)[2][0]:
                    continue
                torso_reach = here
            else:
                torso_reach, _, via = planner.torso_path(here, reach_targets, free_relative=free, support=support,
                                                         holds=holds, rng=self.rng, path_from=here, path_held=support)
            way = self._reach_path(e, start, goal, aim=reach_targets[e], torso_to=torso_reach, support=support,
                                   free_relative=free, torso_via=via)
            if way[2] <= JUMP and way[3]:
                return way
            if best is None or (best[2] > JUMP and way[2] < best[2]):
                best = way
        return best

    def _place(self, e: str, hold: str, goal: np.ndarray, aim: np.ndarray, support: dict[str, np.ndarray],
               free: dict[str, np.ndarray], move_foot) -> Ticks:
        """Bring ``e`` onto ``hold`` (a hand within the reach tolerance of ``goal``, then it grips; a foot
        until it stands) within ``dwell_ticks``: whether it did (None: the climb ended)."""
        feet = self.body.agent.feet
        first = aim.copy()
        aim = aim.copy()
        for _ in range(self.options.dwell_ticks):
            move_foot()
            placed = self.body.landed(e, hold, goal) if e in feet else \
                within(self.body.effector_position(e), goal, SLACK)
            if placed:
                break
            # the servo sags: aim past the goal by the error (bounded), the limb re-solved exactly
            aim = np.clip(aim + 0.3 * (goal - self.body.effector_position(e)), goal - 0.03, goal + 0.03)
            if e in feet:
                aim[1] = min(aim[1], first[1])
            neck, angle = self.poser.torso_of(self.q, self.root)
            qq, rr, ok = self.poser.pose(neck[None], np.array([angle]), {**support, e: aim}, free)
            if not ok[0] or (np.abs(wrap(qq[0] - self.q)) > JUMP * self.poser.rooting.max_step).any():
                qq, rr = self.q[None], self.root[None]  # an aim the limb takes only by a jump: hold still
            if not (yield from self._tick(qq[0], rr[0])):
                return None
        else:
            return False
        if e not in feet:
            self.body.grab(e, hold)
        self.stance[e] = hold
        return True

    def _seat(self, free_relative: dict[str, np.ndarray]) -> Ticks:
        """Ease the reference onto the held points over ``settle_ticks`` (linearly in ``q``, the torso
        kept): a hand grabs with its aim up to 3 cm past its hold (the servo's sag), and a gripped
        hand whose servo still pulls towards that aim is a squeeze between it and the other holds
        (55-63 N on both hands of a development wall's next balance, where the LP asked for 0)."""
        neck, angle = self.poser.torso_of(self.q, self.root)
        q1, root1, ok = self.poser.pose(neck[None], np.array([angle]), self.held_targets(), free_relative)
        if not ok[0] or (np.abs(wrap(q1[0] - self.q)) > JUMP * self.poser.rooting.max_step).any():
            return True
        q0, root0, n = self.q, self.root, self.options.settle_ticks
        for k in range(1, n + 1):
            if not (yield from self._tick(q0 + k / n * wrap(q1[0] - q0), root0 + k / n * (root1[0] - root0))):
                return False
        return True

    def _climb(self) -> Ticks:
        """The climb as a generator: it yields each tick's reference and is sent whether the body
        realised it; it returns once the route is finished or a move has failed."""
        rec = self.run_record
        for m in self.moves:
            if not (yield from self._move(m)):
                return False
        rec.reached_finish = True
        return True


def make_stance_body(agent: Agent, route: Route, *, backend: str = "physics", seed: int = 0,
                     scene_options: SceneOptions | None = None, motor_noise: float = 0.0,
                     options: StanceOptions | None = None, body: type[PhysicsStanceBody] = PhysicsStanceBody
                     ) -> KinematicStanceBody | PhysicsStanceBody:
    """The stance body ``backend`` (``physics``: a ``body``, servos of stiffness ``options.kp``;
    ``kinematic``) of ``agent`` at ``route``'s wall, not yet placed."""
    poser = StancePoser(agent)
    if backend == "physics":
        kp = (options or StanceOptions()).kp
        return body(agent, route, poser, scene_options=replace(scene_options or SceneOptions(), kp=kp),
                    options=StanceBodyOptions(motor_noise=motor_noise), seed=seed)
    if backend == "kinematic":
        return KinematicStanceBody(agent, route, poser, scene_options=scene_options)
    raise field_error(PlannerError, "--backend", "backend", backend, "must be physics or kinematic")


def make_stance_climber(agent: Agent, route: Route, *, backend: str = "physics", seed: int = 0,
                        scene_options: SceneOptions | None = None, motor_noise: float = 0.0,
                        options: StanceOptions | None = None) -> StanceFollower:
    """The stance climber on a new body (:func:`make_stance_body`) at ``route``'s start; run it with
    :func:`~stick_mj.climbers.loop.run_climb`."""
    body = make_stance_body(agent, route, backend=backend, seed=seed, scene_options=scene_options,
                            motor_noise=motor_noise, options=options)
    return StanceFollower(body, route, seed=seed, options=options)
