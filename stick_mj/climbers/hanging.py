"""The hanging climber (``--controller hang``): moves a bounded grip can hold, the body hanging balanced.

Under an honest grip the holding hand puts at most ``grip_torque`` on the body, so the body's
absolute angle is gravity's, not the controller's. :class:`HangingFollower` plans on the *hanging
manifold* (every reference pose turned so that its COM hangs below the pivot within the grip's
moment, :mod:`stick_mj.climbers.hanging_poses`), with the pivot's wrist holding the body's angle;
where no hanging pose reaches, it swings (the wrist pumps within the grip, the hand is caught at
the turning point), mantles (fold over the hold, turn over the top, stand on it) or transfers with
both hands on. The method, its maths and its figures: docs/physics.md (the hanging climber).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from stick_mj.analysis.reach import swing_force
from stick_mj.climbers.follower import FollowOptions, RouteFollower
from stick_mj.climbers.hanging_poses import (
    ORIGIN,
    Leg,
    Swing,
    Transfer,
    balanced,
    closure_pose,
    com_angle,
    fold_pose,
    hanging_pose,
    min_jerk,
    swing_pose,
    towards,
)
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.planner import make_controller
from stick_mj.simulation.bodies import RootedBody
from stick_mj.simulation.body import Simulated, Swinging
from stick_mj.world.grips import body_weight, default_limits
from stick_mj.world.routes import Route
from stick_mj.world.rules import SLACK, wrap


@dataclass(frozen=True)
class HangOptions:
    """Parameters of the hanging climber (docs/physics.md, the hanging climber)."""

    rate: float = 0.6
    """Largest joint speed of the shape's motion, rad/s (slow: the body stays quasi-static)."""
    margin: float = 0.3
    """The COM's lever arm stays within ``margin * grip_torque / W`` (1: the grip's limit; the
    holding wrists only damp, so a lever arm is held by the hold's friction alone)."""
    clearance: float = 0.05
    """The COM stays at least this far below the pivot, m (above it the balance is unstable; in a
    mantle's standing pose, this far above it)."""
    starts: int = 32
    """Most random starts of the reaching-pose search besides the current pose (it stops at the
    third pose found; a single start finds one about a quarter of the time on the staircase, so
    12 starts missed a pose that exists in 1 of 20 seeds)."""
    grab_speed: float = 0.01
    """A hand grasps its hold only moving slower than this, m/s: the hold stops the body's motion
    at the grasp, and at 5 cm/s that catch loaded it 10-12 % over ``grip_force`` for ~10 ms."""
    approach_gain: float = 0.05
    """After the path, the share of the hand's remaining error its shape corrects per tick."""
    settle_speed: float = 0.05
    """After letting go, the next move starts once the COM moves slower than this, m/s."""
    settle_ticks: int = 150
    """... or after this many ticks of waiting."""
    release_margin: float = 1.0
    """Letting go of the old hold, the swing about the new one loads it with at most this share
    of ``grip_force`` (the reaching pose is chosen so)."""
    swing: bool = True
    """Where no hanging pose reaches the hold, swing to it (docs/physics.md, Swing moves); False: refuse."""
    swing_radius: float = 0.1
    """A swing's reaching pose has its COM at least this far from the pivot, m: gravity's moment
    ``W r`` steers the swing, and with the COM 2.9 and 5 cm from the pivot the pump set a compact
    body turning by half a radian to a radian each way while its hand passed the hold 1-2 cm away
    at every turning point, never caught (random walls 3 and 6; with 7 cm the first moves of both
    timed out too)."""
    swing_radius_least: float = 0.07
    """... but where no swing pose keeps ``swing_radius``, one that keeps this will do, m: the
    short route's hold ``a`` has only swing poses with the COM 7.8 cm out (caught, 22.3 N)."""
    swing_margin: float = 0.97
    """A swing move's forces (the pumped swing's bottom, the swing after letting go) are planned
    within this share of ``grip_force``: with ``--motor-noise 0.02`` the swing after letting go
    peaked 0.5 N (2 %) above its noiseless figure, over the limit at a planned 1.0."""
    pump_share: float = 0.8
    """The pump's largest wrist torque, a share of ``grip_torque`` (the hold's friction resists up
    to ``grip_torque``: the rest is a margin for the hand's own inertia)."""
    pump_band: float = 0.05
    """The energy error (J) under which the pump's torque falls off linearly to zero."""
    mantle: bool = True
    """Where neither a hanging pose nor a swing reaches the hold, mantle to it (docs/physics.md, the hanging climber,
    Mantle); False: refuse."""
    turn_share: float = 0.25
    """A leg's turn is timed so its acceleration needs at most this share of ``grip_torque`` at the
    wrist (the rest: gravity's moment within the lever-arm band, 0.3, and the feedback)."""
    transfer: bool = True
    """Where a mantle's standing pose would let go into a swing over ``grip_force``, hold both holds
    and move the COM towards the new one before letting go (docs/physics.md, the hanging climber: Transfer)."""
    transfer_speed: float = 0.05
    """The COM's mean horizontal speed during a transfer, m/s."""
    transfer_load: float = 0.85
    """A transfer moves on while both grips' forces stay under this share of ``grip_force``, and
    waits above it (refused after ``settle_ticks`` of waiting)."""
    transfer_slack: float = 0.15
    """A transfer's standing pose keeps its joints this far inside their ranges, rad: a joint at its
    range is locked, and a chain locked rigid between two holds has no motion left but stretching
    (two_arm's elbows straight on random wall 4: its servo's errors broke both grips)."""
    hold_frequency: float = 8.0
    """The natural frequency of the wrist's hold on the body's angle along a move's legs, rad/s."""

    def __post_init__(self) -> None:
        checks = {"rate": 0 < self.rate < math.inf, "margin": 0 <= self.margin <= 1,
                  "release_margin": 0 < self.release_margin <= 1, "swing_margin": 0 < self.swing_margin <= 1,
                  "settle_speed": 0 < self.settle_speed < math.inf,
                  "grab_speed": 0 < self.grab_speed < math.inf,
                  "approach_gain": 0 < self.approach_gain <= 1,
                  "pump_share": 0 < self.pump_share <= 1, "pump_band": 0 < self.pump_band < math.inf,
                  "swing": isinstance(self.swing, bool), "mantle": isinstance(self.mantle, bool),
                  "transfer": isinstance(self.transfer, bool), "transfer_speed": 0 < self.transfer_speed < math.inf,
                  "transfer_slack": 0 <= self.transfer_slack < math.inf,
                  "transfer_load": 0 < self.transfer_load <= 1,
                  "hold_frequency": 0 < self.hold_frequency < math.inf, "turn_share": 0 < self.turn_share <= 1,
                  "settle_ticks": isinstance(self.settle_ticks, int) and self.settle_ticks >= 0,
                  "clearance": 0 <= self.clearance < math.inf,
                  "swing_radius": 0 <= self.swing_radius < math.inf,
                  "swing_radius_least": 0 <= self.swing_radius_least <= self.swing_radius,
                  "starts": isinstance(self.starts, int) and not isinstance(self.starts, bool) and self.starts >= 0}
        for name, ok in checks.items():
            value = getattr(self, name)
            flag = name in ("swing", "mantle", "transfer")
            if (isinstance(value, bool) and not flag) or not isinstance(value, (int, float)) or not ok:
                raise field_error(PlannerError, "hang options", name, value, "out of range")


class LegPlanner:
    """The hanging climber's legs (:class:`~stick_mj.climbers.hanging_poses.Leg`): their timing and a
    mantle's three, for ``body`` under ``hang``'s options, the COM's lever arm within ``band`` (m)
    and the body's turns within the wrist's ``pump_torque`` (N m). The hanging climber plays them;
    the model-predictive climber follows a mantle's as its seed (docs/mpc.md)."""

    def __init__(self, body: RootedBody, hang: HangOptions, band: float, pump_torque: float):
        self.body, self.hang, self.band, self.pump_torque = body, hang, band, pump_torque

    def leg_to(self, q_from: np.ndarray, q_to: np.ndarray, offset_from: float, offset_to: float,
               balance: str | None) -> Leg:
        """A leg from ``q_from`` to ``q_to`` (its turn on the nearest branch), no faster than ``rate``
        and no shorter than its turn needs (:meth:`turn_ticks`)."""
        first = self.body.rooting.first_joint
        q_to = q_to.copy()
        q_to[first] = q_from[first] + wrap(q_to[first] - q_from[first])
        d = q_to - q_from  # the shape's change: its joints, and each chain's turn relative to the first's
        span = max(float(np.abs(d[~first]).max(initial=0.0)), float(np.abs(d[first] - d[first][0]).max()))
        if balance is None:  # the body turns as a whole too
            span = max(span, abs(float(d[first][0])))
        ticks = max(1, math.ceil(span / (self.hang.rate * self.body.agent.control_dt)))
        leg = Leg(q_from, q_to, offset_from, offset_to, ticks, balance)
        if balance is not None:
            # the leg's ends whose COM comes within 2 bands of the pivot keep the turn they enter with
            grid = np.linspace(0.0, 1.0, 101)
            far = [bool(np.hypot(*self.body.rooting.com(leg.shape(s), ORIGIN)) >= 2.0 * self.band) for s in grid]
            if any(far):
                lo, hi = far.index(True), len(far) - 1 - far[::-1].index(True)
                leg = replace(leg, balance_span=(float(grid[lo]), float(grid[hi])))
        return replace(leg, ticks=max(leg.ticks, self.turn_ticks(leg)))

    def turn_ticks(self, leg: Leg) -> int:
        """The fewest ticks in which the body's turn along ``leg`` (the reference's absolute angle
        ``theta(s)`` on the minimum-jerk profile) needs no more than ``turn_share * grip_torque`` of
        the wrist for its acceleration, ``I |theta'' s'^2 + theta' s''| <= turn_share grip_torque``, and
        turns no faster than the body's joints may (``rates``): the balanced angle turns fast where
        the COM passes near the pivot, and a wrist asked for more falls behind (a perfect tracker
        of such a leg needs 0.8-3.9 N m of grip moment, stick-mj check). Duration ``T``: the
        minimum-jerk ``s'`` scales as ``1 / T`` and ``s''`` as ``1 / T^2``."""
        r = self.body.rooting
        k = int(np.flatnonzero(r.first_joint)[0])
        grid = np.linspace(0.0, 1.0, 201)
        poses = [leg.pose(r, x) for x in grid]
        theta = np.unwrap([float(p[k]) for p in poses])
        slope = np.gradient(theta, grid)
        curve = np.gradient(slope, grid)
        tau = grid  # the profile's time, 0 to 1
        s = np.array([min_jerk(t) for t in tau])
        speed = 30 * tau ** 2 * (1 - tau) ** 2  # s' T, of min_jerk
        push = 60 * tau * (1 - tau) * (1 - 2 * tau)  # s'' T^2
        slope_t, curve_t = np.interp(s, grid, slope), np.interp(s, grid, curve)
        inertia = np.interp(s, grid, [float(r.inertia(p)) for p in poses])
        duration = float(np.abs(slope_t * speed).max()) / float(r.rates[k])
        budget = self.hang.turn_share * self.pump_torque / self.hang.pump_share
        if budget > 0:
            duration = max(duration, math.sqrt(float((inertia * np.abs(curve_t * speed ** 2 + slope_t * push)).max())
                                               / budget))
        return math.ceil(duration / self.body.agent.control_dt - 1e-9)

    @staticmethod
    def path_pose(rooting, legs: list[Leg], tick: float) -> np.ndarray:
        """The reference of the path ``legs`` at ``tick`` (control ticks from its start, any real
        number): each leg on its minimum-jerk profile over its ticks, the last leg's end after them."""
        for leg in legs:
            if tick < leg.ticks:
                return leg.pose(rooting, min_jerk(max(tick, 0.0) / leg.ticks))
            tick -= leg.ticks
        return legs[-1].pose(rooting, 1.0)

    def mantle(self, q_start: np.ndarray, vertex: int, goal: np.ndarray, *, rng: np.random.Generator,
               letting_go: tuple[float, float]) -> tuple[list[Leg], bool] | None:
        """The mantle's legs (fold, turn over the top, stand) to a standing pose that reaches ``goal``
        (relative to the pivot) and lets go into a swing within ``letting_go`` (``(W, force)``), and
        whether the move needs a transfer (no such standing pose: one kept ``transfer_slack`` inside
        the joints' ranges instead); None when the body has no mantle there."""
        r = self.body.rooting
        hang = self.hang
        stand = hanging_pose(r, vertex, goal, q_from=q_start, band=self.band, clearance=hang.clearance,
                             rng=rng, starts=hang.starts, letting_go=letting_go, above=True)
        transfer = False
        if stand is None and hang.transfer:
            stand = hanging_pose(r, vertex, goal, q_from=q_start, band=self.band, clearance=hang.clearance,
                                 rng=rng, starts=hang.starts, above=True, inset=hang.transfer_slack)
            transfer = stand is not None
        if stand is None:
            return None
        fold = fold_pose(r, q_start, radius=self.band, rng=rng, starts=hang.starts)
        if fold is None:
            return None
        folding = self.leg_to(q_start, fold, float(r.com(q_start, ORIGIN)[0]), 0.0, "below")
        standing = self.leg_to(fold, stand, 0.0, float(r.com(stand, ORIGIN)[0]), "above")
        turning = self.leg_to(folding.pose(r, 1.0), standing.pose(r, 0.0), 0.0, 0.0, None)
        return [folding, turning, standing], transfer


class HangingFollower(RouteFollower):
    """The route follower with the hanging climber's moves (docs/physics.md, the hanging climber); the route
    order, matching, grasps and the record are :class:`~stick_mj.climbers.follower.RouteFollower`'s."""

    def __init__(self, body: RootedBody, route: Route, seed: int, options: FollowOptions | None = None,
                 hang: HangOptions | None = None):
        self.hang = hang = hang or HangOptions()
        limits = (body.scene.grip_limits if isinstance(body, Simulated) else None) or default_limits(body.agent)
        weight = body_weight(body.agent)
        self.band = hang.margin * limits.torque / weight
        """The largest lever arm of the COM about the pivot, m."""
        self.letting_go = (weight, hang.release_margin * limits.force)
        """``(W, the largest grip force of the swing after letting go)``, N."""
        self.swing_force = hang.swing_margin * limits.force
        """The largest planned grip force of a swing move, N."""
        self.pump_torque = hang.pump_share * limits.torque
        """The pump's largest wrist torque, N m."""
        self.legs = LegPlanner(body, hang, self.band, self.pump_torque)
        self.swing: Swing | None = None
        """The swing move under way, if the current move is one."""
        self._path: list[Leg] | None = None
        """The move's legs (one; a mantle's three), planned at its first tick with one hold held."""
        self.mantle = False
        """Whether the current move is a mantle (docs/physics.md, the hanging climber: Mantle)."""
        self._leg = 0
        self._tick = 0
        self._angle: tuple[float, int] | None = None  # the body's actual angle at a tick, for its rate
        self._waited = 0
        self._transfer: Transfer | None = None
        """The two-hand transfer under way (both holds held), if any."""
        self._wrist_held = 0.0  # the pivot wrist's last torque holding the body's angle, N m
        self._transfer_planned = False
        super().__init__(body, route, make_controller("gd", body.agent), seed, options or FollowOptions())
        self.name = "hang"
        if isinstance(body, Swinging):
            body.let_hang()
        self._speeds = _Speeds(body, self.reacher)  # the start pose may swing too: the first move waits as well

    @property
    def transferring(self) -> bool:
        """Whether a two-hand transfer is under way (both holds held while the COM moves over)."""
        return self._transfer is not None

    @property
    def leg(self) -> int:
        """The current leg of the move's path (a mantle's: 0 fold, 1 turn over the top, 2 stand)."""
        return self._leg

    def _plan_move(self, goal: np.ndarray) -> None:
        self.targets = [(self.reacher, goal)]
        self._path = None  # planned at the first tick with one hold held (after the backend let go)

    def _plan_path(self) -> None:
        r = self.body.rooting
        goal = self.targets[0][1]
        q_start, pivot = self.body.reference_pose()
        vertex = r.effector_vertex[self.reacher]
        distance = float(np.linalg.norm(goal - pivot))
        if distance > r.reach(vertex) + SLACK:  # (no pose search: it would take seconds to find nothing)
            self.refusal = (f"hold {self.move.hold} is {distance:.3f} m from the pivot, beyond the body's reach "
                            f"({r.reach(vertex):.3f} m from {r.pivot} to {self.reacher})")
            return
        target = hanging_pose(r, vertex, goal - pivot, q_from=q_start, band=self.band, clearance=self.hang.clearance,
                              rng=self.rng, starts=self.hang.starts, letting_go=self.letting_go)
        if target is None and self.hang.swing:
            target = self._swing_to(q_start, vertex, goal - pivot, self.hang.swing_radius)
        # a mantle reaches above the hold, and a grip that holds no moment cannot stand a body over it
        if target is None and not self.refusal and self.hang.mantle and goal[1] > pivot[1] and self.band > 0:
            mantle = self.legs.mantle(q_start, vertex, goal - pivot, rng=self.rng, letting_go=self.letting_go)
            self._transfer_planned = mantle is not None and mantle[1]
            if mantle is not None:
                self._path, self._leg, self._tick, self.mantle = mantle[0], 0, 0, True
                return
        if target is None and not self.refusal and self.hang.swing \
                and self.hang.swing_radius_least < self.hang.swing_radius:
            # a compact swing, gravity steering it less: where neither a swing the COM steers nor a
            # mantle does (its pump failed to catch where a mantle would have: random wall 6)
            target = self._swing_to(q_start, vertex, goal - pivot, self.hang.swing_radius_least)
        if self.refusal:
            return
        if target is None:
            swing = (f"; no swing reaches it with its grip forces within {self.swing_force:.1f} N"
                     if self.hang.swing else "")
            mantle = "; no mantle either (folded over the hold, or standing over it)" if self.hang.mantle else ""
            self.refusal = (f"no hanging pose puts {self.reacher} on hold {self.move.hold} with the COM's lever "
                            f"arm within {self.band:.4f} m of the pivot and the swing after letting go within "
                            f"{self.letting_go[1]:.1f} N{swing}{mantle} (stick-mj reach: the moment it needs)")
            return
        offset_end = 0.0 if self.swing is not None else float(r.com(target, ORIGIN)[0])
        self._path = [self.legs.leg_to(q_start, target, float(r.com(q_start, ORIGIN)[0]), offset_end, "below")]
        self._leg, self._tick = 0, 0

    def _swing_to(self, q_start: np.ndarray, vertex: int, goal: np.ndarray, radius: float) -> np.ndarray | None:
        """The balanced pose a swing to ``goal`` (relative to the pivot) starts from, its reaching
        pose's COM at least ``radius`` from the pivot (:func:`swing_pose`; :attr:`swing` set), or
        None: none found, or (:attr:`refusal` set) the body has no dynamics to pump one."""
        r = self.body.rooting
        pose = swing_pose(r, vertex, goal, q_from=q_start, weight=self.letting_go[0], force=self.swing_force,
                          brake=self.pump_torque, rng=self.rng, starts=self.hang.starts, radius=radius)
        if pose is None:
            return None
        if not isinstance(self.body, Swinging):
            self.refusal = (f"no hanging pose puts {self.reacher} on hold {self.move.hold}: it needs a swing, "
                            f"and the {self.body.name} body has no dynamics to pump one")
            return None
        angle, com_radius = com_angle(r.com(pose, ORIGIN), ORIGIN)
        self.swing = Swing(pose, angle, com_radius, self.letting_go[0] * com_radius * (1.0 - math.cos(angle)))
        return balanced(r, pose)  # R's shape, hanging still: then the pump

    def _move_budget(self) -> int:
        """``move_budget`` plus the ticks spent waiting for the swing after letting go to die down
        (at most ``settle_ticks``): a bounded pause before the move is planned, not a move that is
        stuck (random wall 5's mantle to ``h4``, 19.6 s of legs and approaches after a 3 s wait, ran
        out of its 20 s 0.1 s before its transfer ended)."""
        return self.options.move_budget + self._waited

    def _settled(self) -> bool:
        """Whether the swing after letting go has died down: the COM slow and over the pivot
        within the lever-arm band (a swing starts at rest, away from it), or the waiting has lasted."""
        be = self.body
        self._waited += 1
        lever = abs(float(be.com()[0] - be.effector_position(be.rooting.pivot)[0]))
        return (self._speeds.com < self.hang.settle_speed and lever <= self.band) \
            or self._waited > self.hang.settle_ticks

    def _step(self) -> np.ndarray:
        q_ref = self.body.reference_pose()[0]
        if self._transfer is not None:
            return self._transfer_step(q_ref)
        if len(self.body.grips()) > 1:  # the old hold is still held: the backend balances, then lets go
            return np.zeros_like(q_ref)
        if self._path is None and not self._settled():
            # hang balanced in the current shape while the swing dies down
            return towards(self.body.rooting, balanced(self.body.rooting, q_ref), q_ref)
        if self._path is None:
            self._plan_path()
            if self._path is None:
                return np.zeros_like(q_ref)
            ticks = self.move.ticks + sum(leg.ticks for leg in self._path)
            if ticks > self._move_budget():
                # (a turn the wrist can drive only slowly: under a grip_torque of 1e-300 the move
                # waited out the budget without a word of why)
                self.refusal = (f"the path to hold {self.move.hold} takes {ticks} ticks, over the move budget of "
                                f"{self._move_budget()} (no joint faster than {self.hang.rate} rad/s, and "
                                f"the body's turns within the wrist's {self.pump_torque:.3g} N m)")
                self._path = None
                return np.zeros_like(q_ref)
        r = self.body.rooting
        leg = self._path[self._leg]
        if self._tick >= leg.ticks and self._leg + 1 < len(self._path):
            self._leg, self._tick = self._leg + 1, 0
            leg = self._path[self._leg]
        if self._tick >= leg.ticks:
            if self.swing is None:
                return self._hold_angle(self._approach(q_ref), q_ref)
            self.swing.pumping = True
            return self._pump(q_ref)
        self._tick += 1
        at = min_jerk(self._tick / leg.ticks)
        return self._hold_angle(towards(r, leg.pose(r, at), q_ref), q_ref, follow=not leg.frozen(at))

    def _hold_angle(self, dq: np.ndarray, q_ref: np.ndarray, follow: bool = False) -> np.ndarray:
        """``dq``, and the pivot's wrist holds the body at the reference's angle for the tick (module
        docstring, Move): ``u = W (c_x - p_x) + k_p e + k_d (w_ref - w)``, ``e`` the angle error of
        the reference after ``dq``, ``w`` the body's rate, ``w_ref`` the reference's (``follow``;
        else 0), ``k_p = I w_n^2 + W r`` (``W r`` cancels the
        toppling of a body over its hold), ``k_d = 2 I w_n``, clipped to the pump's torque; a body
        without dynamics is where its plan puts it, and a pinned hand (no moment) only damps."""
        be = self.body
        if not isinstance(be, Swinging) or not self.pump_torque:
            return dq
        r = be.rooting
        first = int(np.flatnonzero(r.first_joint)[0])
        q_actual = be.actual_pose()[0]
        angle, tick = float(q_actual[first]), self.record.ticks
        rate = 0.0
        if self._angle is not None and self._angle[1] == tick - 1:
            rate = wrap(angle - self._angle[0]) / be.agent.control_dt
        self._angle = (angle, tick)
        com, pivot = be.com(), be.effector_position(r.pivot)
        weight, inertia = self.letting_go[0], float(r.inertia(q_actual))
        w_n = self.hang.hold_frequency
        gain = inertia * w_n * w_n + weight * float(np.hypot(*(com - pivot)))
        error = wrap(float(q_ref[first] + dq[first]) - angle)
        # ``follow``: the damping acts on the rate's error, as the reference turns (damping the body's
        # own rate lags a turning reference by 2 w_ref / w_n). Not where the leg keeps its turn: the
        # reference turns there with the shape's interpolation, and a body spun up to follow it
        # overshoots where the balance takes over again (docs/physics.md, measured reasons)
        rate_error = (float(dq[first]) / be.agent.control_dt if follow else 0.0) - rate
        torque = weight * float(com[0] - pivot[0]) + gain * error + 2.0 * inertia * w_n * rate_error
        self._wrist_held = float(np.clip(torque, -self.pump_torque, self.pump_torque))
        be.wrist_torque(self._wrist_held)
        return dq

    def _measure_swing(self) -> None:
        """The swing's angle, rate and energy at this control tick (once per tick, by differencing)."""
        be, r, sw = self.body, self.body.rooting, self.swing
        if sw.tick == self.record.ticks:
            return
        theta, radius = com_angle(be.com(), be.effector_position(r.pivot))
        sw.omega = 0.0 if sw.theta is None else wrap(theta - sw.theta) / be.agent.control_dt
        sw.theta, sw.tick = theta, self.record.ticks
        inertia = float(r.inertia(be.actual_pose()[0]))
        sw.energy = 0.5 * inertia * sw.omega ** 2 + self.letting_go[0] * radius * (1.0 - math.cos(theta))

    def _pump(self, q_ref: np.ndarray) -> np.ndarray:
        """One tick of the swing's energy pump (docs/physics.md, the hanging climber: Swing): the wrist torque
        ``u = u_max sat((E* - E) / band) sign(w)`` and the reference in ``R``'s shape, turned to the
        body's actual angle (the wrist, not the servo, turns the body)."""
        be, r, sw = self.body, self.body.rooting, self.swing
        self._measure_swing()
        # at rest (the first tick) the pump starts towards the hold
        direction = math.copysign(1.0, sw.omega if sw.omega else sw.angle)
        sw.torque = self.pump_torque * float(np.clip((sw.energy_target - sw.energy) / self.hang.pump_band,
                                                     -1.0, 1.0)) * direction
        be.wrist_torque(sw.torque)
        be.catch(self.reacher, self.move.hold, self.hang.grab_speed)
        return towards(r, balanced(r, sw.pose, sw.radius * math.sin(sw.theta)), q_ref)

    def _approach(self, q_ref: np.ndarray) -> np.ndarray:
        """After the path, the hand's last centimetres by shape alone: ``dq = k J_s^+ e`` on the
        shape joints (``e`` the hand's error, ``J_s`` its Jacobian, both of the actual body). The
        path ends on the plan's pose, but the hold's friction keeps whatever absolute angle the
        body settled at within the lever-arm band: the hand can stop a centimetre short. A shape
        change of that size moves the COM millimetres (within the band), so the body's angle
        stays; ``k`` makes the hand slow down as it closes in, for the grasp."""
        r = self.body.rooting
        shape = ~r.first_joint
        q_actual = self.body.actual_pose()[0]
        error = self.targets[0][1] - self.body.effector_position(self.reacher)
        full = r.jacobian(q_actual, r.effector_vertex[self.reacher])
        jacobian = full[:, shape]
        dq = np.zeros_like(q_ref)
        limit = self.hang.rate * self.body.agent.control_dt
        step = np.clip(self.hang.approach_gain * np.linalg.lstsq(jacobian, error, rcond=None)[0], -limit, limit)
        dq[shape] = step
        blocked = ((q_ref + dq > r.hi) & (dq > 0)) | ((q_ref + dq < r.lo) & (dq < 0))
        if blocked.any():
            # a joint at its range that the step pushes further stays where it is; the others, the
            # other chains' turns relative to the pivot's chain included, make up for it (a clamped
            # step leaves the hand off its hold, held there by the wrist, until the move times out)
            free = ~blocked
            free[int(np.flatnonzero(r.first_joint)[0])] = False
            dq = np.zeros_like(q_ref)
            dq[free] = np.clip(self.hang.approach_gain * np.linalg.lstsq(full[:, free], error, rcond=None)[0],
                               -limit, limit)
        return dq

    def _reached(self) -> bool:
        # a hand takes its hold at rest: slow itself, on a still body (a moving body caught by
        # a hold is a force spike on it); the minimum-jerk path ends at zero speed
        self._speeds.update(self.record.ticks)
        if self.swing is not None and self.swing.pumping:
            # a swing's hand passes the hold at speed but for its turning point, where the body is
            # at rest: the backend grabs within the tick, when slow (docs/physics.md, the hanging climber: Swing)
            return self.body.grips().get(self.reacher) == self.move.hold
        if self._transfer is not None:
            if len(self.body.grips()) < 2:
                self.refusal = f"a grip let go during the two-hand transfer onto {self.move.hold}"
                return False
            if self._lets_go_within():
                return True
            if self._transfer.progress >= 1.0 or self._transfer.held > self.hang.settle_ticks:
                self.refusal = (f"the two-hand transfer onto {self.move.hold} ended with the swing after letting go "
                                f"over {self.letting_go[1]:.1f} N")
            return False
        if not (self._speeds.hand < self.hang.grab_speed and super()._reached()):
            return False
        if self._lets_go_within():
            return True
        if self._transfer_planned:
            self._start_transfer()
        return False

    def _start_transfer(self) -> None:
        """Take the hold without letting go of the pivot's: both hands hold while the COM moves under the new one."""
        be, r = self.body, self.body.rooting
        be.grasp(self.reacher, self.move.hold, release=None)
        pivot = be.effector_position(r.pivot)
        closure = be.effector_position(self.reacher) - pivot
        # the path starts from the body as it is, on the holds as they are: from the reference (the
        # servo's lag away) the closure's solution chases that lag along the chain's free motion
        q_actual = be.actual_pose()[0]
        com_from = float(r.com(q_actual, ORIGIN)[0])
        ticks = max(1, math.ceil(abs(float(closure[0]) - com_from) / (self.hang.transfer_speed * be.agent.control_dt)))
        self._transfer = Transfer(closure, com_from, ticks, q_actual.copy())

    def _transfer_step(self, q_ref: np.ndarray) -> np.ndarray:
        """One tick of the transfer: the reference's COM a step further towards the new hold's
        vertical at a rate that falls to zero as the larger grip force nears ``transfer_load *
        grip_force`` (and changes by at most a share of its nominal value per tick: a step in the
        reference's rate loads the closed chain), the reaching hand kept on its hold
        (Gauss-Newton on the closure and the COM's x, least-norm steps)."""
        r, tr = self.body.rooting, self._transfer
        half_second = max(1, round(0.5 / self.body.agent.control_dt))  # ticks
        if isinstance(self.body, Swinging) and self._wrist_held:
            # the standing pose's wrist torque, let go of over half a second: cut at once, the step
            # loads the closed chain past a grip's force
            self._wrist_held *= max(0.0, 1.0 - (1.0 + tr.ramp) / half_second)
            tr.ramp += 1
            self.body.wrist_torque(self._wrist_held)
        load = float(self.body.monitor.force.max(initial=0.0)) if isinstance(self.body, Simulated) else 0.0
        most_load = self.hang.transfer_load * self.letting_go[1]
        nominal = 1.0 / tr.ticks
        want = nominal * float(np.clip((most_load - load) / (0.2 * most_load), 0.0, 1.0))
        step = nominal / half_second  # from rest to the nominal rate in half a second
        tr.rate = float(np.clip(want, tr.rate - step, tr.rate + step))
        tr.progress = min(tr.progress + tr.rate, 1.0)
        tr.held += tr.rate < 0.1 * nominal
        x = tr.com_from + tr.progress * (float(tr.closure[0]) - tr.com_from)
        vertex = r.effector_vertex[self.reacher]
        q = closure_pose(r, tr.pose, vertex, tr.closure, x)
        # no joint faster than ``rate``: where the COM's x hardly moves with the chain's free motion
        # the solve turns the joints fast; the COM's progress waits for them
        change = towards(r, q, tr.pose)
        fastest = float(np.abs(change).max(initial=0.0))
        most_turn = self.hang.rate * self.body.agent.control_dt
        if fastest > most_turn:
            share = most_turn / fastest
            q = tr.pose + share * change
            tr.progress -= (1.0 - share) * tr.rate
            tr.rate *= share
        tr.pose = q
        return towards(r, q, q_ref)

    def _lets_go_within(self) -> bool:
        """Whether the swing about the reaching hand, once the pivot lets go of the pose the body
        has now, loads the hand's hold within ``release_margin * grip_force``
        (:func:`stick_mj.analysis.reach.swing_force`, braked as planned). The plan holds its own pose to
        that, but a hand can come within the reach tolerance before the plan ends, in a pose that
        swings harder: on the swing route chain4's hand took ``w2`` three ticks early, and the swing
        after letting go (24.5 N by the bound) peaked at 23.9 N, at 24.4 N with motor noise, over
        the 24.3 N grip; the move goes on to its planned pose instead."""
        be = self.body
        q, pivot = be.actual_pose()
        about = be.effector_position(self.reacher) - pivot
        weight, force = self.letting_go
        return swing_force(be.rooting, q, weight, about=about, brake=self.pump_torque) <= force

    release_at_once = True
    """Two holds make a stiff closed chain (a servo's hundredth of a radian is tens of newtons on
    them): the old hold is let go at once, and the small swing about the new one settles (but for
    a transfer, docs/physics.md)."""

    def _finish_move(self) -> None:
        super()._finish_move()
        self._path = None
        self.swing = None
        self.mantle = False
        self._angle = None
        self._waited = 0
        self._transfer, self._transfer_planned = None, False
        self._speeds = _Speeds(self.body, self.reacher)


class _Speeds:
    """The COM's and the reaching hand's speeds over the last control tick (m/s), by differencing
    their positions once per tick (any backend: a kinematic plan has no velocities of its own)."""

    def __init__(self, body: RootedBody, hand: str):
        self._body, self._hand = body, hand
        self._com, self._hand_at = body.com(), body.effector_position(hand)
        self._tick: int | None = None
        self.com = self.hand = 0.0

    def update(self, tick: int) -> None:
        """Measure at control tick ``tick`` (again within the same tick: no change)."""
        if tick == self._tick:
            return
        be, dt = self._body, self._body.agent.control_dt
        com, hand = be.com(), be.effector_position(self._hand)
        self.com = float(np.linalg.norm(com - self._com)) / dt
        self.hand = float(np.linalg.norm(hand - self._hand_at)) / dt
        self._com, self._hand_at, self._tick = com, hand, tick
