"""The model-predictive climber (``--controller mpc``): predictive sampling over the MuJoCo model itself.

Each move of the route (the follower's: next hold, matching hands) is re-planned every
``replan_ticks`` control ticks: the actuators' targets over a ``horizon`` as a spline of
``knots`` knots, the nominal (the plan being played, going on) and ``samples - 1`` others (the
body held still, a ramp to a seed pose from the existing planners, Gaussian perturbations) rolled
out from the body's state (:class:`~stick_mj.simulation.rollouts.Rollouts`, grips carried, all
cores); the cheapest of those that keep every held grip within ``1 - limit_margin`` of its force
limit is played, and when none does, the least loaded (the body backs off). A grasp is taken, and
the old hold let go, only when a rollout of what follows keeps every grip within its margin. The
cost, the seeds and the figures: docs/mpc.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stick_mj.climbers.follower import FollowOptions, RouteFollower
from stick_mj.climbers.hanging import HangOptions, LegPlanner
from stick_mj.climbers.hanging_poses import ORIGIN, closure_pose, hanging_pose, swing_pose
from stick_mj.climbers.mpc_rule import check_limit_margin, choose, grip_terms, near_limit
from stick_mj.climbers.mpc_swing import SHAPE_NOISE, PumpedSwing, stepped, swing_energy, turning_energy
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.planner import make_controller
from stick_mj.simulation.body import ActuatorPlan, Driven, Simulated
from stick_mj.simulation.rollouts import RolloutResult, Rollouts
from stick_mj.world.grips import body_weight
from stick_mj.world.routes import Route

NOISE_SCALES = np.array([1.0, 0.3, 0.1])
"""Perturbation scales of the samples, as fractions of ``noise`` (round robin)."""
ARRIVAL_LENGTH = 0.02
"""Distance over which the arrival term fades in, m."""
SEED_CLEARANCE = 0.02
"""The hanging seed's COM at least this far below the pivot, m."""
SEED_STARTS = 8
"""Random starts of the hanging seed's pose search."""
TRACK_EVERY = 0.05
"""A mantle's tracking cost compares the rollout with the legs' reference this often, s."""
SEED_SHORT = 0.5
"""Where no swing reaches the hold itself, the swing seed aims this share of the grasp's slack short
of it, towards the pivot (a hand within the slack takes its hold; a catch within the slack leaves
the pivot that far from its hold, and the next move that much longer)."""


@dataclass(frozen=True)
class MpcOptions:
    """Parameters of the model-predictive climber (units: s, m, N, rad)."""

    horizon: float = 0.6
    """How far ahead a plan looks, s."""
    knots: int = 4
    """Knots of the targets' spline over the horizon (linear between them)."""
    samples: int = 24
    """Rollouts per replan (the nominal, the still body, the global phase's ramp, perturbations)."""
    replan_ticks: int = 3
    """Control ticks between replans."""
    noise: float = 0.3
    """Standard deviation of a knot's perturbation, rad (actuator targets)."""
    margin: float = 0.1
    """Share of a grip's force limit a plan keeps free (the grip cost's knee; a grasp's and a let-go's checks)."""
    limit_margin: float = 0.05
    """Share of a grip's force limit no plan played may enter: a candidate whose rollout takes a held
    grip past ``(1 - limit_margin) F_max`` is infeasible, played only when every candidate is (the
    body then backs off: the least peak). Also a swing's catch that lets go of the old hold at once:
    the hanging climber plans that swing within 0.97 of the limit (its ``swing_margin``), the swing
    pose's rigid bound is near it, and the check is exact."""
    catch_speed: float = 0.1
    """A hand takes its hold only slower than this, m/s."""
    w_reach: float = 1.0
    w_end: float = 2.0
    w_arrive: float = 0.5
    w_grip: float = 1000.0
    w_smooth: float = 0.01
    w_energy: float = 1.0
    """Weight of the swing's energy shortfall (moves out of reach at rest: the body pumps a swing)."""
    w_release: float = 5.0
    """While both hands hold: weight of the swing a let-go would start about the new hold (its
    energy over the body's weight, m; the least over the horizon and at its end)."""
    threads: int = 2
    """Rollout threads."""
    lock_arrival: bool = False
    """Play a plan that brings the reaching hand to its hold (within the slack, slower than
    ``catch_speed``) to that tick without replanning, while the body follows its prediction."""
    release_seed: bool = True
    """Seek the move's seed pose first among those from which letting go of the pivot swings the
    body about the new hold within the let-go check's margin (the ramp heads for the release), and
    where there is none, swing (the catch lets go at a turning point) before taking any hanging
    pose; False: any hanging pose, else a swing."""
    mantle: bool = True
    """Where no hanging pose and no swing reaches a hold above the pivot, follow the hanging climber's
    mantle (fold over the hold, turn over the top, stand on it: its legs in time) as the seed and the
    reference of a tracking cost; False: the global phase's pose."""
    w_track: float = 10.0
    """Weight of a mantle's tracking cost (the squared distance of the rollout's pose from the legs'
    reference, rad^2, mean over the horizon); while the legs last it replaces the reach terms."""
    track_tolerance: float = 1e-3
    """How far (rad or m, any qpos) the body may be from the plan's prediction before it replans."""
    plan_timestep: float | None = None
    """The planning rollouts' physics timestep, s (None: the body's; a coarser one is faster and less
    exact). The grasp's and the let-go's checks always roll out at the body's timestep."""

    def __post_init__(self) -> None:
        check_options(self, positive=("horizon", "noise", "catch_speed", "track_tolerance"),
                      nonnegative=("margin", "limit_margin", "w_reach", "w_end", "w_arrive", "w_grip",
                                   "w_smooth", "w_energy", "w_release", "w_track"))
        check_limit_margin(self)
        if self.plan_timestep is not None and (isinstance(self.plan_timestep, bool)
                                               or not isinstance(self.plan_timestep, (int, float))
                                               or not 1e-4 <= self.plan_timestep <= 0.01):
            raise field_error(PlannerError, "mpc options", "plan_timestep", self.plan_timestep,
                              "must be None or a number in [0.0001, 0.01] s")


def check_options(options, *, positive: tuple[str, ...], nonnegative: tuple[str, ...]) -> None:
    """An MPC's options: ``positive`` fields finite and > 0, ``nonnegative`` ones (``margin`` among
    them, below 1) finite and >= 0, and the counts ``knots``, ``samples``, ``replan_ticks``,
    ``threads`` whole numbers in range; else a one-line :class:`PlannerError` naming the field."""
    for names, low_ok, rule in ((positive, lambda v: v > 0, "must be a positive finite number"),
                                (nonnegative, lambda v: v >= 0, "must be >= 0 and finite")):
        for name in names:
            value = getattr(options, name)
            number = not isinstance(value, bool) and isinstance(value, (int, float))
            if not number or not (low_ok(value) and value < math.inf):
                raise field_error(PlannerError, "mpc options", name, value, rule)
    if not options.margin < 1:
        raise field_error(PlannerError, "mpc options", "margin", options.margin, "must be below 1")
    for name, least in (("knots", 2), ("samples", 4), ("replan_ticks", 1), ("threads", 1)):
        value = getattr(options, name)
        if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= 4096:
            raise field_error(PlannerError, "mpc options", name, value, f"must be a whole number in [{least}, 4096]")


def spline(knots: np.ndarray, knot_times: np.ndarray, times: np.ndarray) -> np.ndarray:
    """The plan's spline ``(..., len(times), nu)`` at ``times`` (s from the plan's start) of
    ``knots`` ``(..., len(knot_times), nu)``: ``k_j + (k_{j+1} - k_j) (t - t_j) / (t_{j+1} - t_j)``
    on ``t_j <= t < t_{j+1}``, ``t`` clipped to the last knot (``np.interp``'s arithmetic)."""
    kt = knot_times
    t = np.clip(times, 0.0, kt[-1])
    j = np.minimum(np.searchsorted(kt, t, side="right") - 1, len(kt) - 2)
    slope = (knots[..., j + 1, :] - knots[..., j, :]) / (kt[j + 1] - kt[j])[:, None]
    out = slope * (t - kt[j])[:, None] + knots[..., j, :]
    out[..., t == kt[-1], :] = knots[..., -1:, :]  # the last knot exactly, as np.interp gives it
    return out


class MpcFollower(RouteFollower):
    """The route follower whose every tick is played from a model-predictive plan (module docstring)."""

    def __init__(self, body, route: Route, seed: int, options: FollowOptions | None = None,
                 mpc: MpcOptions | None = None):
        if not isinstance(body, (Simulated, Driven)):
            raise field_error(PlannerError, "--controller", "controller", "mpc",
                              "plans in MuJoCo: it needs the physics backend")
        self.mpc = mpc or MpcOptions()
        controller = make_controller("nprs-gd", body.agent, com_target="pivot")
        super().__init__(body, route, controller, seed, options or FollowOptions())
        self.name = "mpc"
        self.scene = body.scene
        o, m = self.mpc, body.model
        self.substeps = body.substeps
        self.body_dt = float(m.opt.timestep)
        self.plan_dt = o.plan_timestep or self.body_dt
        self.horizon_steps = max(1, round(o.horizon / self.plan_dt))
        self.knot_times = np.linspace(0.0, self.horizon_steps * self.plan_dt, o.knots)
        self.rollouts = Rollouts(self.scene, samples=o.samples, threads=o.threads, timestep=self.plan_dt)
        # the checks that take a hold or let one go are exact: the body's own timestep
        self.checks = self.rollouts if self.plan_dt == self.body_dt else \
            Rollouts(self.scene, samples=o.samples, threads=o.threads)
        self.limits = self.scene.grip_limits
        lo, hi = m.actuator_ctrlrange.T
        limited = m.actuator_ctrllimited.astype(bool)
        self._lo = np.where(limited, lo, -np.inf)
        self._hi = np.where(limited, hi, np.inf)
        self._wrists = {e: self.body.servo.wrist(e) for e in self.scene.effectors}
        self._actuated_qpos = m.jnt_qposadr[m.actuator_trnid[:, 0]]
        self._effector_index = {e: k for k, e in enumerate(self.scene.effectors)}
        self.nominal: np.ndarray | None = None  # (knots, nu): the plan's targets at its knots
        self._since_plan = 0
        self._plan_steps = 0  # the body's physics steps of the nominal played so far
        self._expected: np.ndarray | None = None  # (steps, nq): the nominal's rollout
        self._expected_dt = self.plan_dt  # its timestep, s
        self._expected_from = 0  # the nominal's step at which its rollout starts
        self._recovering = False  # the last plan was the least bad of infeasible candidates
        self.recoveries = 0  # replans at which no candidate kept the grips within limit_margin
        self._check_steps = 0  # rollout steps of the grasp's and let-go's checks
        self._replan_after = self.mpc.replan_ticks  # ticks of the nominal played before the next replan
        self._tick_dt = self.substeps * self.body_dt
        self.slack = body.options.slack
        self.holding_both = False
        self._let_go = False
        self.pump: PumpedSwing | None = None
        self.mantle_path: list | None = None  # a mantle move's legs (the hanging climber's)
        self._mantle_tick = 0  # control ticks of the mantle played
        self._played: np.ndarray | None = None  # (steps, nu): a closed-loop plan's targets, as played
        self._track = self._track_speed = None  # its rollout's reaching hand: positions, speeds
        self._grasp_at: tuple[str, str, int, str | None] | None = None  # the tick's catch
        self._catch_ahead: int | None = None  # the plan's step of a catch it predicts
        self.catches = {"let go": 0, "held": 0}  # swings caught inside a tick, by what followed

    # --- the follower's hooks ------------------------------------------------------------------

    def _plan_move(self, goal: np.ndarray) -> None:
        super()._plan_move(goal)  # the report's global phase (NPRS): a pose for the move
        self.goal_point = np.asarray(goal, dtype=float)
        # the seed (release_seed): a hanging pose whose let-go swings within the margin, else a swing
        # (its catch lets go at a turning point, the COM swung towards the new hold), else any hanging
        # pose (the two-hand part of the move then shifts the COM before letting go), else the global phase
        self.pump: PumpedSwing | None = None  # a swing move's pump (closed-loop candidates)
        self.mantle_path, self._mantle_tick = None, 0
        self.seed_pose = None
        self.seed_lets_go = False  # the seed pose lets go of the pivot within the margin
        if self.limits is not None:
            self.seed_pose = self._hanging_seed(letting_go=self.mpc.release_seed)
            self.seed_lets_go = self.mpc.release_seed and self.seed_pose is not None
            if self.seed_pose is None:
                self.pump = self._swing_seed() or self._swing_seed(short=SEED_SHORT * self.slack)
                if self.pump is not None:
                    self.seed_pose = self.pump.pose
                elif self.mpc.release_seed:
                    self.seed_pose = self._hanging_seed(letting_go=False)
            mantle = self._mantle_seed() if self.seed_pose is None and self.mpc.mantle else None
            if mantle is not None:
                self.mantle_path, transfer = mantle
                self.seed_pose = LegPlanner.path_pose(self.body.rooting, self.mantle_path, math.inf)
                self.seed_lets_go = not transfer
        if self.seed_pose is None:
            self.seed_pose = self.planner.q_star[0].copy()
        self.holding_both = False
        self._let_go = False
        self._since_plan = self._replan_after = self.mpc.replan_ticks  # plan now

    def _reached(self) -> bool:
        """The move is done: the old hold was let go (the pivot switched to the new one)."""
        return self._let_go

    def _finish_move(self) -> None:
        self.move.reached = True
        self.queue.pop(0)
        self.move = None
        self.planner.since_switch[...] = 0
        self._let_go = self.holding_both = False
        self._since_plan = self._replan_after = self.mpc.replan_ticks
        self._played = self._catch_ahead = None

    def _switch(self) -> None:
        """Let go of the old hold now: the new one becomes the pivot."""
        self.body.hand_over(self.reacher)
        self._let_go = True

    def _step(self) -> np.ndarray:
        b = self.body
        grips = b.grips()
        if self.holding_both and grips.get(self.reacher) != self.move.hold:
            self.holding_both = False  # the new grip broke: reach again
        elif self.holding_both and self.pivot not in grips:
            self._switch()  # the old grip broke while both held: the new hold is the pivot now
        reachable = not self.holding_both and b.reached(self.reacher, self.move.hold) \
            and b.effector_speed(self.reacher) < self.mpc.catch_speed
        committed = self._catch_ahead is not None and self._plan_steps <= self._catch_ahead
        due = (self._since_plan >= self._replan_after and not committed) or not self._on_track() \
            or self._near_limit()
        if due or reachable:
            self._replan(try_grasp=reachable)
        self._since_plan += 1
        self._mantle_tick += 1
        self._grasp_at = None
        if self._played is not None:  # a pumped swing's plan: the targets its closed-loop rollout played
            first = self._plan_steps
            rows = np.minimum(np.arange(first, first + self.substeps), len(self._played) - 1)
            self._plan_steps += self.substeps
            ctrl = self._played[rows]
            return self._catch(ctrl, first) if self._swinging() else ctrl
        times = self.body_dt * (self._plan_steps + np.arange(1, self.substeps + 1))
        self._plan_steps += self.substeps
        return self._targets(self.nominal, times)

    def ticked(self, realised: bool) -> None:
        super().ticked(realised)
        if self._grasp_at is not None and self._grasp_at[3] is not None:
            self._let_go = True  # the tick's catch let go of the old hold: the move is done

    def _reference(self, step: np.ndarray) -> ActuatorPlan:
        r = self.body.rooting
        return ActuatorPlan(step, self.scene.joint_map(r).q(self._expected[self._expected_index()]),
                            grasp=self._grasp_at)

    def _expected_index(self) -> int:
        """The record of the nominal's rollout that is the body's state now."""
        steps = round((self._plan_steps - self._expected_from) * self.body_dt / self._expected_dt)
        return min(max(steps, 1), len(self._expected)) - 1

    def _swinging(self) -> bool:
        """A pumped swing is under way: a swing move, the pivot's hand alone holding."""
        return self.pump is not None and not self.holding_both and len(self.body.grips()) == 1

    def _catch(self, ctrl: np.ndarray, first: int) -> np.ndarray:
        """The catch at a turning point, inside the tick (a swinging hand is slow only for
        milliseconds there, docs/physics.md): where the plan's rollout has the hand within the
        reach tolerance of its hold and slower than ``catch_speed`` after ``j`` of the tick's physics
        steps (the slowest such), the body's state there (stepped exactly) is grasped in the check's
        rollouts, first letting go of the old hold at once (the move done, as the hanging climber's
        swing does), else holding both; the first of the two in which some plan keeps every grip
        within its margin is played: ``j`` steps of the swing, the grasp (``ActuatorPlan.grasp``),
        and that plan's first steps. ``ctrl`` the tick's targets, ``first`` the plan's step the tick
        starts at."""
        b = self.body
        j = np.arange(self.substeps)
        index = np.minimum(first + j, len(self._track) - 1)
        catchable = self._catchable(self._track[index], self._track_speed[index])
        if not catchable.any():
            return ctrl
        steps = int(j[catchable][np.argmin(self._track_speed[index][catchable])])
        there = stepped(b.model, b.data, ctrl[:steps])
        for release in (self.pivot, None):
            grips = {self.reacher: self.move.hold} if release else {**b.grips(), self.reacher: self.move.hold}
            relaxed = self._candidates(relaxed=True, data=there, grips=grips)
            state = self.checks.grabbed(there, self.reacher, self.move.hold)
            if release:
                state = self.checks.released(state, release)
            holding = self._check(state, relaxed)
            cost, load = self._cost(holding, relaxed, list(grips))
            within = load <= 1.0 - (self.mpc.limit_margin if release else self.mpc.margin)
            self.checks.sync(b.model)
            if within.any():
                break
        else:
            self._catch_ahead = None  # not this catch: replan
            return ctrl
        best = int(np.argmin(np.where(within, cost, np.inf)))
        after = self._controls(relaxed[best:best + 1], self.checks)[0, :self.substeps - steps]
        self._recovering = False
        self._adopt(relaxed, holding, best, self.checks)
        self._plan_steps = self.substeps - steps
        self.holding_both = release is None
        self._grasp_at = (self.reacher, self.move.hold, steps, release)
        self.catches["let go" if release else "held"] += 1
        return np.concatenate([ctrl[:steps], after])

    def _catchable(self, position: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """Where a reaching hand at ``position`` ``(..., 2)`` moving at ``speed`` may take its hold."""
        near = np.linalg.norm(position - self.goal_point, axis=-1) < self.body.options.slack
        return near & (speed < self.mpc.catch_speed)

    # --- planning --------------------------------------------------------------------------------

    def _swing_seed(self, short: float = 0.0) -> PumpedSwing | None:
        """For a hold out of reach at rest: the pump of a swing to it (:mod:`~stick_mj.climbers.mpc_swing`),
        its turning-point pose that of the hanging climber's least-force swing putting the hand on
        the hold, or ``short`` (m) short of it towards the pivot
        (:func:`~stick_mj.climbers.hanging_poses.swing_pose`, the COM ``swing_radius`` from the
        pivot, else ``swing_radius_least``), or None when no swing reaches it."""
        b = self.body
        r = b.rooting
        q, pivot = b.actual_pose()
        vertex = r.effector_vertex[self.reacher]
        span = float(np.linalg.norm(self.goal_point - pivot))
        if span - short > r.reach(vertex):
            return None
        target = (self.goal_point - pivot) * (1.0 - short / span)
        weight = body_weight(b.agent)
        hang = HangOptions()  # the hanging climber's swing: its force share, wrist brake and COM radii
        for radius in dict.fromkeys((hang.swing_radius, hang.swing_radius_least)):
            pose = swing_pose(r, vertex, target, q_from=q, weight=weight,
                              force=hang.swing_margin * self.limits.force, brake=hang.pump_share * self.limits.torque,
                              rng=self.rng, starts=hang.starts, radius=radius)
            if pose is not None:
                break
        else:
            return None
        energy, _ = turning_energy(r.com(pose, np.zeros(2)), weight)
        jm = self.scene.joint_map(r)
        first = int(np.flatnonzero(r.first_joint)[0])
        o = self.scene.options
        return PumpedSwing(pose=pose, energy=energy, weight=weight, torque=self.limits.torque,
                           drive=b.servo.wrist_drive(r), rate_row=jm.q_of_qpos[first],
                           pivot_site=self.scene.node_site[self.pivot], kp=o.kp, kv=o.kv, shape=~r.first_joint)

    def _mantle_seed(self) -> tuple[list, bool] | None:
        """For a hold above the pivot that no hanging pose and no swing reaches: the hanging climber's
        mantle legs (:meth:`~stick_mj.climbers.hanging.LegPlanner.mantle`, its options; the standing
        pose lets go within this climber's margin, else one for a transfer: True), or None."""
        b = self.body
        q, pivot = b.actual_pose()
        if self.goal_point[1] <= pivot[1]:
            return None
        hang, weight = HangOptions(), body_weight(b.agent)
        planner = LegPlanner(b, hang, hang.margin * self.limits.torque / weight, hang.pump_share * self.limits.torque)
        found = planner.mantle(q, b.rooting.effector_vertex[self.reacher], self.goal_point - pivot, rng=self.rng,
                               letting_go=(weight, (1.0 - self.mpc.margin) * self.limits.force))
        return found

    def _hanging_seed(self, *, letting_go: bool) -> np.ndarray | None:
        """The hanging climber's pose for the move (the hand on the hold, the COM below the pivot
        within the grip's moment; ``letting_go``: and the rigid swing about the new hold once the old
        one is let go within the grip's margin, :func:`~stick_mj.planning.grip_bounds.swing_force`),
        or None when it has none."""
        r = self.body.rooting
        q, pivot = self.body.actual_pose()
        vertex = r.effector_vertex[self.reacher]
        if float(np.linalg.norm(self.goal_point - pivot)) > r.reach(vertex):
            return None
        weight = body_weight(self.body.agent)
        band = 0.5 * self.limits.torque / weight
        release = (weight, (1.0 - self.mpc.margin) * self.limits.force) if letting_go else None
        return hanging_pose(r, vertex, self.goal_point - pivot, q_from=q, band=band, clearance=SEED_CLEARANCE,
                            rng=self.rng, starts=SEED_STARTS, letting_go=release)

    def _targets(self, knots: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The plan's targets ``(..., len(times), nu)`` at ``times`` (s) of ``knots`` (:func:`spline`)."""
        return spline(knots, self.knot_times, times)

    def _candidates(self, *, relaxed: bool = False, data=None, grips=None) -> np.ndarray:
        """``(samples, knots, nu)``: the nominal shifted, the body held still, the ramp to the
        move's seed pose, and perturbations of the first (and of the ramp). ``relaxed``: the
        nominal is the joints' angles as they are (no servo pulls: what a grasp starts from).
        ``data``, ``grips``: of a state other than the body's now (a catch's inside a tick)."""
        o, d = self.mpc, self.body.data if data is None else data
        grips = self.body.grips() if grips is None else grips
        now = d.ctrl.copy()
        for e, (actuator, adr) in self._wrists.items():
            if e not in grips:  # a free hand's wrist keeps its angle (it only turns the hand)
                now[actuator] = d.qpos[adr]
        still = np.repeat(now[None], o.knots, axis=0)
        if self.nominal is None or relaxed:  # the joints' angles as they are: no servo pulls against a new grip
            still[:] = d.qpos[self._actuated_qpos]
            nominal = still.copy()
        else:
            nominal = self._targets(self.nominal, self._plan_steps * self.body_dt + self.knot_times)
        nominal[0] = now
        if self._tracking():  # the mantle's legs at the knots' times
            r = self.body.rooting
            ramp = np.stack([now] + [self.scene.ctrl_for(d, r, LegPlanner.path_pose(r, self.mantle_path, tick))
                                     for tick in self._mantle_tick + self.knot_times[1:] / self._tick_dt])
        elif data is None and self.holding_both and not self.seed_lets_go:
            ramp = now[None] + self._transfer_offsets()
        else:
            ramp_to = self.scene.ctrl_for(d, self.body.rooting, self.seed_pose)
            ramp = now[None] + np.linspace(0.0, 1.0, o.knots)[:, None] * (ramp_to - now)[None]
        free = np.zeros(len(now), dtype=bool)
        for e, (actuator, _) in self._wrists.items():
            if e not in grips:
                free[actuator] = True
        ramp[:, free] = now[free]
        n = o.samples
        # three scales of perturbation: coarse ones find a new motion, fine ones converge on the hold
        swinging = self.pump is not None and not relaxed and len(grips) == 1
        scale = (SHAPE_NOISE if swinging else o.noise) * NOISE_SCALES[np.arange(n) % len(NOISE_SCALES)]
        noise = self.rng.standard_normal((n, o.knots, len(now))) * scale[:, None, None]
        noise[:, 0] = 0.0
        noise[:, :, free] = 0.0
        base = np.empty((n, o.knots, len(now)))
        base[:] = nominal
        base[n // 2 + n // 4:] = ramp
        out = base + noise
        out[0], out[1], out[2] = nominal, still, ramp
        return np.clip(out, self._lo, self._hi)

    def _cost(self, r: RolloutResult, knots: np.ndarray, held: list[str], *,
              closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Each rollout's cost and its load: the peak force of the ``held`` grips over the force
        limit (0 without limits); ``closed``: rollouts of the pump's closed-loop candidates."""
        o = self.mpc
        k = self._effector_index[self.reacher]
        distance = np.linalg.norm(r.effector[:, :, k] - self.goal_point, axis=-1)
        # the closest approach over the horizon, not the mean: a swing that brings the hand nearer
        # at its next turning point is progress (pumping), though the hand is farther on average
        if closed:  # a pumped swing's rollouts: their own reach and energy terms (mpc_swing)
            q = r.qpos @ self.scene.joint_map(self.body.rooting).q_of_qpos.T
            cost = self.pump.cost(r, reacher=k, pivot=self._effector_index[self.pivot], goal=self.goal_point, q=q,
                                  w_reach=o.w_reach, w_energy=o.w_energy)
        else:
            cost = o.w_reach * distance.min(axis=1) + o.w_end * distance[:, -1]
            cost += o.w_arrive * (r.effector_speed[:, :, k] ** 2 * np.exp(-distance / ARRIVAL_LENGTH)).mean(axis=1)
        if not closed and self._tracking():
            legs_left = self._mantle_tick < sum(leg.ticks for leg in self.mantle_path)
            cost = o.w_track * self._tracking_error(r) + (0.0 if legs_left else cost)
        load = np.zeros(len(cost))
        if self.limits is not None and held:
            penalty, load = grip_terms(r.grip_force[:, :, [self._effector_index[e] for e in held]],
                                       self.limits.force, o.margin)
            cost += o.w_grip * penalty
        cost += o.w_smooth * (np.diff(knots, axis=1) ** 2).sum(axis=(1, 2))
        return cost, load

    def _transfer_offsets(self) -> np.ndarray:
        """``(knots, nu)``: with both hands on and a seed that does not let go, the targets' change
        at the knots along the hanging climber's transfer (both hands kept where they are, the COM's
        x towards the new hold's vertical at ``transfer_speed``: letting go there starts no swing,
        :func:`~stick_mj.climbers.hanging_poses.closure_pose`), from the targets of the pose now."""
        b = self.body
        r = b.rooting
        q, pivot = b.actual_pose()
        vertex = r.effector_vertex[self.reacher]
        closure = b.effector_position(self.reacher) - pivot
        com_x = float(r.com(q, ORIGIN)[0])
        step = HangOptions().transfer_speed * self.knot_times
        base = self.scene.ctrl_for(b.data, r, q)
        out = np.zeros((len(self.knot_times), len(base)))
        for j, x in enumerate(com_x + np.clip(float(closure[0]) - com_x, -step, step)):
            if j:
                q = closure_pose(r, q, vertex, closure, float(x))
                out[j] = self.scene.ctrl_for(b.data, r, q) - base
        return out

    def _tracking(self) -> bool:
        """Whether the plan follows a mantle's legs (one hand holding: until the grasp)."""
        return self.mantle_path is not None and not self.holding_both

    def _tracking_error(self, r: RolloutResult) -> np.ndarray:
        """``(samples,)``: the mean squared distance (rad^2, every joint of the rooting, the absolute
        angle's wrapped) of the rollouts' poses from the mantle's legs, every ``TRACK_EVERY`` s of the
        horizon (each record a step's start state, its time from the tick's)."""
        rooting = self.body.rooting
        steps = r.qpos.shape[1]
        dt = self.knot_times[-1] / steps
        index = np.unique(np.round(np.arange(0.0, steps * dt, TRACK_EVERY) / dt).astype(int))
        ref = np.stack([LegPlanner.path_pose(rooting, self.mantle_path, self._mantle_tick + i * dt / self._tick_dt)
                        for i in index])
        jm = self.scene.joint_map(rooting)
        error = r.qpos[:, index] @ jm.q_of_qpos.T + jm.q_offset - ref
        error = (error + math.pi) % (2.0 * math.pi) - math.pi
        return (error ** 2).sum(axis=-1).mean(axis=1)

    def _choose(self, cost: np.ndarray, load: np.ndarray) -> int:
        """The plan to play: the cheapest of the feasible candidates (their load within
        ``1 - limit_margin``); when none is, the body backs off: the least load (a recovery, replanned
        at every tick until a plan is feasible again)."""
        best, self._recovering = choose(cost, load, self.mpc.limit_margin)
        self.recoveries += self._recovering
        return best

    def _controls(self, candidates: np.ndarray, rollouts: Rollouts, *, continued: bool = False) -> np.ndarray:
        """``(samples, steps, nu)``: the candidates' targets at every physics step of ``rollouts``.
        ``continued``: candidate 0 is the plan being played, on from where it is (its own spline,
        not the re-knotted nominal's), so that its rollout is the body's future if nothing changes."""
        dt = float(rollouts.model.opt.timestep)
        steps = np.arange(1, round(self.knot_times[-1] / dt) + 1)
        out = self._targets(candidates, dt * steps)
        if continued and self._continues():  # at the times the body's ticks play it (:meth:`_step`)
            out[0] = self._targets(self.nominal, dt * (self._plan_steps * self.body_dt / dt + steps))
        return out

    def _continues(self) -> bool:
        """Whether candidate 0 can be the open-loop plan being played (not a swing's closed-loop plan)."""
        return self.nominal is not None and self._played is None

    def _replan(self, *, try_grasp: bool = False) -> None:
        """Roll the candidates out and keep the cheapest. ``try_grasp``: the hand is at its hold:
        take it now if some plan keeps every grip within its margin once it holds."""
        b = self.body
        self.rollouts.sync(b.model)
        if self.checks is not self.rollouts:
            self.checks.sync(b.model)
        candidates = self._candidates()
        held = list(b.grips())
        if try_grasp:
            relaxed = self._candidates(relaxed=True)
            grabbed = self.checks.grabbed(b.data, self.reacher, self.move.hold)
            holding = self._check(grabbed, relaxed)
            cost, load = self._cost(holding, relaxed, [*held, self.reacher])
            within = load <= 1.0 - self.mpc.margin
            if within.any():
                b.grasp(self.reacher, self.move.hold, release=None)
                self.holding_both = True
                self._recovering = False
                self._adopt(relaxed, holding, int(np.argmin(np.where(within, cost, np.inf))), self.checks)
                return
            self.checks.sync(b.model)
        if self._swinging():
            self._replan_swing(candidates, held)
            return
        continued = self._continues()
        releasing = self.holding_both and not self._let_go
        if releasing:
            # the let-go's check first: when some plan lets go within the margin, it is played at once
            # and the plan of the body holding on is not needed
            old = self.pivot
            free = self._check(self.checks.released(b.data, old), candidates, continued=continued)
            after, load = self._cost(free, candidates, [e for e in held if e != old])
            within = load <= 1.0 - self.mpc.margin
            if within.any():
                self._switch()
                self._recovering = False
                self._adopt(candidates, free, int(np.argmin(np.where(within, after, np.inf))), self.checks,
                            continued=continued)
                return
            self.checks.sync(b.model)
        kept = self.rollouts.run(b.data, self._controls(candidates, self.rollouts, continued=continued))
        cost, load = self._cost(kept, candidates, held)
        if releasing:  # none lets go now: hold on with the plan that leads to a let-go (w_release)
            cost = cost + self.mpc.w_release * self._release_swing(kept)
        self._adopt(candidates, kept, self._choose(cost, load), self.rollouts, continued=continued)

    def _release_swing(self, r: RolloutResult) -> np.ndarray:
        """``(samples,)``: the swing about the new hold that letting go of the old one would start,
        least over the horizon plus at its end, as a height (its energy over the weight, m): the
        two-hand part of a move leads the body to where the let-go's check can pass (a COM straight
        below the new hold and at rest lets go into no swing)."""
        weight = body_weight(self.body.agent)
        k = self._effector_index[self.reacher]
        height = swing_energy(r.kinetic, r.com, r.effector[:, :, k], weight) / weight
        return height.min(axis=1) + height[:, -1]

    def _check(self, data, candidates: np.ndarray, *, continued: bool = False) -> RolloutResult:
        """The candidates rolled out exactly (the body's timestep) from ``data``: a grasp's or a
        let-go's check (``continued``: :meth:`_controls`')."""
        controls = self._controls(candidates, self.checks, continued=continued)
        self._check_steps += controls.shape[0] * controls.shape[1]
        return self.checks.run(data, controls)

    def _replan_swing(self, candidates: np.ndarray, held: list[str]) -> None:
        """A swing move's replan: the candidates' shapes with pumps (:mod:`~stick_mj.climbers.mpc_swing`)
        rolled out closed-loop at the body's timestep (the targets they played are the plan); the
        nominal plays the rest of the plan being played first. A plan whose hand is catchable
        ahead (within the reach tolerance of its hold, slower than ``catch_speed``) is kept, not
        replanned, until its catch: it is exact, and a resampled one would lose the catch."""
        rest = None if self._played is None else self._played[self._plan_steps:]
        pump = self.pump.params(self.rng, len(candidates), seeded=2)  # candidate 2: the ramp to R's shape
        targets = self._controls(candidates, self.checks)
        law = self.pump.policy(targets, pump, fixed=rest)
        result, played = self.checks.run_closed(self.body.data, targets.shape[1], law)
        cost, load = self._cost(result, candidates, held, closed=True)
        best = self._choose(cost, load)
        self.pump.nominal = pump.take(best)
        self._adopt(candidates, result, best, self.checks)
        k = self._effector_index[self.reacher]
        self._played = played[best]
        self._track, self._track_speed = result.effector[best, :, k], result.effector_speed[best, :, k]
        catchable = np.flatnonzero(self._catchable(self._track, self._track_speed)[1:]) + 1
        # a plan is kept to its catch only while it is feasible (a recovery replans at every tick)
        self._catch_ahead = int(catchable[0]) if len(catchable) and not self._recovering else None

    def _adopt(self, candidates: np.ndarray, rollouts: RolloutResult, best: int, source: Rollouts, *,
               continued: bool = False) -> None:
        """Play candidate ``best`` of ``rollouts`` (``continued`` and 0: the plan being played goes on)."""
        if not (continued and best == 0):
            self.nominal = candidates[best]
            self._plan_steps = 0
        self._expected = rollouts.qpos[best]
        self._expected_dt = float(source.model.opt.timestep)
        self._expected_from = self._plan_steps
        self._since_plan = 0
        self._replan_after = 1 if self._recovering else self.mpc.replan_ticks
        self._played = self._catch_ahead = None
        if self.mpc.lock_arrival and not self.holding_both and not self._recovering:
            self._replan_after = max(self._replan_after, self._arrival(rollouts, best))

    def _arrival(self, r: RolloutResult, best: int) -> int:
        """The first tick ``k >= 1`` at whose start rollout ``best`` has the reaching hand within the
        slack of its hold and slower than ``catch_speed`` (where the body would try the grasp), or 0
        when none in the horizon does. The rollouts record each step's start state, so tick ``k``'s
        state is record ``k tick_dt / dt``."""
        dt = self._expected_dt
        index = np.round(np.arange(1, int(len(r.qpos[best]) * dt / self._tick_dt) + 1) * self._tick_dt / dt)
        index = index[index < len(r.qpos[best])].astype(int)
        k = self._effector_index[self.reacher]
        near = np.linalg.norm(r.effector[best, index, k] - self.goal_point, axis=-1) < self.slack
        slow = r.effector_speed[best, index, k] < self.mpc.catch_speed
        arrives = near & slow
        return int(np.argmax(arrives)) + 1 if arrives.any() else 0

    def _on_track(self) -> bool:
        """Whether the body's joints are where the nominal's rollout put them now (within
        ``track_tolerance``): a plan kept past its replan interval (a locked arrival, a swing kept to
        its catch) is played only while they are."""
        kept = self._replan_after > self.mpc.replan_ticks or self._catch_ahead is not None
        if self._expected is None or not kept:
            return True
        return float(np.abs(self.body.data.qpos - self._expected[self._expected_index()]).max()) \
            <= self.mpc.track_tolerance

    def _near_limit(self) -> bool:
        """Whether a held grip's force at the body's last physics step is past ``1 - limit_margin`` of
        its limit (replan at once: the plan predicted otherwise, or it is a recovery's)."""
        if self.limits is None:
            return False
        return near_limit(self.body.monitor.force, self.limits.force, self.mpc.limit_margin)

    def summary_fields(self) -> dict:
        """The follower's fields, with the planning's figures (rollout steps in all, of them the
        grasp's and let-go's checks, and per simulated second, and the wall time spent in rollouts)."""
        sim = max(self.body.time, 1e-9)
        batches = {id(r): r for r in (self.rollouts, self.checks)}.values()
        steps = sum(r.steps for r in batches)
        return {**super().summary_fields(), "mpc_rollout_steps": int(steps),
                "mpc_check_steps": self._check_steps,
                "mpc_swing_catches": self.catches["let go"], "mpc_swing_catches_held": self.catches["held"],
                "mpc_recoveries": self.recoveries,
                "mpc_rollout_steps_per_sim_s": round(steps / sim, 1),
                "mpc_rollout_wall_s": round(sum(r.seconds for r in batches), 3)}
