"""Climbing through stances: several pivots at once, one limb moving at a time.

The report's planner generalised to a figure on two to four holds (the humanoid). A route's
``stances`` (:mod:`stick_mj.world.routes`) are climbed move by move; a move takes one effector
``e`` from its hold to the next:

1. **balance**: the global phase picks a torso pose for the current stance with the COM over
   the support of the stance *without* ``e``; the body moves there with every held effector
   kept on its hold (the poser's closed-form limbs, :class:`~stick_mj.world.stances.StancePoser`).
2. **check**: the move starts only when the remaining stance can hold the body still within
   the grip limits: the statics LP (:func:`~stick_mj.world.stances.static_load`) at the body's COM
   gives the largest hand-force share ``t``, which must be at most ``load_margin``.
3. **reach**: ``e`` lets go (a hand releases its grip, a foot lifts off) and travels to the
   new hold (a foot: up, over the new hold, down onto it), while the torso goes to the
   global phase's pose for the new stance (COM still over the remaining support).
4. **place**: a hand grips once within the reach tolerance; a foot stands once it touches
   its hold (MuJoCo contact: the foot pushes and rubs, never pulls).

**Global phase** (:meth:`StancePlanner.torso`): the pose of a stance is fixed by the torso
(neck position, trunk angle), so the global phase samples torso poses: ``nprs`` draws
``samples`` uniformly in a box around the current torso (+-``torso_box`` m, trunk within
``trunk_box`` rad of upright), ``csrs`` refines around the best in ``rounds`` shrinking
rounds, ``gd`` keeps the current torso (only the moving limb moves). Each sample is scored
by ``((c_x - x*) / 0.03)^2`` (the COM term: ``x*`` is the middle of the feet of the support,
or of its hands when no foot holds), the bend of the held limbs away from straight and
from folded, and its distance from the current torso; samples where a held limb cannot
reach or a range is broken are dropped; of the best ``check_best``, the first the statics
LP holds within ``load_margin`` wins.

**Local phase**: between key poses the torso is interpolated (smootherstep in time; the
duration from ``torso_speed``, ``turn_speed`` and ``effector_speed``, lengthened until no
joint moves faster than its rate, the report's dq clamp), the moving effector follows its
waypoints, and every held limb is solved exactly onto its hold at every tick. A standing foot
that slides drags the point it stands on along, at most ``foot_slip`` behind it, and its leg is
re-solved onto that point (else the legs drag it back while the hands hold on: a squeeze that
breaks grips).

Bodies: :class:`KinematicStanceBody` (the reference is the body) and
:class:`PhysicsStanceBody` (MuJoCo: position servos track the reference, ramped over each
tick; hands on grips of the scene's kind, feet on holds by contact).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import (
    FOOT_FRICTION,
    HAND_RADIUS,
    LEDGE_HALF_WIDTH,
    Scene,
    SceneOptions,
    build_scene,
    effector_point,
    mj_name,
)
from stick_mj.world.agents import Agent
from stick_mj.world.grips import body_weight, default_limits
from stick_mj.world.routes import Route
from stick_mj.world.rules import SLACK, beyond_limits, divergence, fallen, slip, within, wrap
from stick_mj.world.stances import (
    Stance,
    StanceMove,
    StancePoser,
    max_simultaneous_holds,
    route_stances,
    stance_moves,
    static_forces,
)

STANCE_CONTROLLERS = ("nprs-gd", "csrs-gd", "gd")
"""Global phases of the stance planner by the report's controller names (see the module docstring)."""


@dataclass(frozen=True)
class StanceOptions:
    """Parameters of the stance planner (m, rad, m/s, rad/s, ticks)."""

    samples: int = 2000
    rounds: int = 3
    torso_box: float = 0.3
    trunk_box: float = 0.6
    check_best: int = 12
    load_margin: float = 0.8
    """A move starts only when no hand of the remaining stance needs more than this share of grip_force."""
    reach_share: float = 1.0
    """The global phase's poses keep every held limb within this share of its length (the route
    planner asks for less than 1: a margin the servo's sag needs)."""
    fold_margin: float = 0.0
    """The global phase's poses keep every held elbow this far (rad) from its most folded (150
    degrees). The route planner asks for 0.25 (an arm folded to its limit flipped to its other
    side on the next path: random 3 m walls, a 2.9 rad jump of the shoulder); the climber's own
    default is 0 (0.1-0.25 on elbows, or knees, left a foot short of its hold on the ladder)."""
    friction: float = 0.5 * FOOT_FRICTION
    """Foot friction the statics may count on (half the contact's own: a margin for round holds)."""
    torso_speed: float = 0.15
    turn_speed: float = 0.5
    effector_speed: float = 0.3
    lift: float = 0.06
    """A foot first lifts this far, and comes down onto its new hold from this high, m (the leg's
    servo sags: at 4 cm a lifting foot stayed on its old ledge and was dragged 6 cm along it,
    loading a hand to 73 N, once the ledge stayed solid until the foot left it)."""
    press: float = 0.003
    """The reference puts a standing foot this far into its ledge, so it stays loaded, m."""
    kp: float = 150.0
    """The servo's stiffness, N m/rad (the scene's 400 is too stiff for a closed chain: it squeezes
    the body between its holds when it lags; the statics feed-forward carries the weight)."""
    move_budget: int = 2000
    dwell_ticks: int = 150
    """Ticks a hand may take after its path to come within the reach tolerance of its hold."""
    settle_ticks: int = 10
    """Ticks the body settles after balancing, before the statics check."""
    back_off: float = 0.75
    """A hand's grip force above this share of grip_force while the body balances for a move stops
    the balance: the body retraces its path and balances again from a new global-phase draw, at most
    ``retries`` times, then the move is refused (a squeeze between the feet and the hands grew to a
    break by pushing on: random 3 m walls)."""
    retries: int = 2
    foot_slip: float = 0.005
    """A standing foot further than this along its ledge from where it stands drags that point
    along, this far behind it, m: the reference follows a foot that slides (else the legs' servos
    drag it back against the hands' grips: a squeeze between the feet and the hands)."""

    def __post_init__(self) -> None:
        for name in ("samples", "rounds", "check_best", "move_budget", "dwell_ticks"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise field_error(PlannerError, "stance options", name, value, "must be a whole number >= 1")
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or not 0 <= self.retries <= 100:
            raise field_error(PlannerError, "stance options", "retries", self.retries, "must be a whole number 0-100")
        if isinstance(self.fold_margin, bool) or not isinstance(self.fold_margin, (int, float)) or \
                not 0 <= self.fold_margin < 1:
            raise field_error(PlannerError, "stance options", "fold_margin", self.fold_margin, "must be 0-1 rad")
        for name in ("torso_box", "trunk_box", "load_margin", "reach_share", "back_off", "friction",
                     "torso_speed", "turn_speed", "effector_speed", "lift"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise field_error(PlannerError, "stance options", name, value, "must be a positive finite number")


UP = np.array([0.0, 1.0])

CAREFUL_FOLD = 0.25
"""The held elbows' margin from their most folded (rad) of :attr:`StanceFollower.careful`."""

REACH_VIAS = (0.08, 0.15)
"""Sideways offsets of a reach's via point, m (:meth:`StanceFollower._reach_path`)."""

JUMP = 3.0
"""A reference step above this many times a joint's rate in one tick is a jump (a limb flipping
to its other elbow or knee side): a path with one is not followed, a dwell's aim with one is not
taken (a flipped arm's reference put 400-600 N on the grips of 3 m random walls)."""


def foot_normal(foot: np.ndarray, hold: np.ndarray) -> np.ndarray:
    """The unit contact normal of a foot on a hold's ledge: straight up."""
    return UP


FOOTHOLD_DEPTH = 0.005
"""A moving foot's new hold's ledge comes on once the foot is over it no lower than this below
its stand point, m (a standing foot is pressed 3 mm into its ledge; a foot that sagged onto the
hold from the side would otherwise stay in it with its contact off)."""


def foot_ledges(foot: np.ndarray, point: np.ndarray, touching: bool, source_on: bool, target_on: bool
                ) -> tuple[bool, bool]:
    """The ledges of a moving foot at ``foot`` going to the stand point ``point``: ``(the old hold's
    ledge goes off, the new hold's comes on)``. The old one goes off once the foot touches nothing
    (it has lifted off it), the new one comes on once the foot is over it: within
    ``LEDGE_HALF_WIDTH`` of ``point`` across and no lower than :data:`FOOTHOLD_DEPTH` below it.
    One rule for the climber's own body and the suite's stance tasks (the climber switched them
    by where its reference path was, before: a sagging leg's foot is centimetres below that)."""
    off = source_on and not touching
    on = not target_on and abs(foot[0] - point[0]) < LEDGE_HALF_WIDTH and foot[1] >= point[1] - FOOTHOLD_DEPTH
    return off, on


def foot_stands(scene: Scene, model: mujoco.MjModel, data: mujoco.MjData, foot: str, point: np.ndarray) -> bool:
    """Whether ``foot`` stands at ``point`` (its stand point on a hold): it touches a ledge and
    is within twice the reach tolerance of the point."""
    return scene.foot_force(model, data, foot) > 0.0 and within(scene.effector_position(data, foot), point, 2 * SLACK)


def check_stance_controller(controller: str) -> None:
    """A one-line :class:`PlannerError` unless the stance planner knows ``controller``."""
    if controller not in STANCE_CONTROLLERS:
        raise field_error(PlannerError, "--controller", "controller", controller,
                          f"the stance planner knows {', '.join(STANCE_CONTROLLERS)}")


class StancePlanner:
    """The global phase and the statics of one figure (module docstring)."""

    def __init__(self, agent: Agent, controller: str, options: StanceOptions, grip_force: float,
                 grip_torque: float):
        check_stance_controller(controller)
        self.agent = agent
        self.poser = StancePoser(agent)
        self.controller = controller
        self.options = options
        self.weight = body_weight(agent)
        self.grip_force = grip_force
        self.grip_torque = grip_torque

    def support_x(self, points: dict[str, np.ndarray]) -> float:
        """The COM-x target ``x*`` of a support: the middle of its feet, else of its hands."""
        feet = [p for e, p in points.items() if e in self.agent.feet]
        use = feet or list(points.values())
        xs = [float(p[0]) for p in use]
        return 0.5 * (min(xs) + max(xs))

    def load(self, com: np.ndarray, points: dict[str, np.ndarray], holds: dict[str, np.ndarray]) -> float | None:
        """The statics LP for the support ``points`` (effector -> where it is; ``holds``: their holds)."""
        solved = self.forces(com, points, holds)
        return None if solved is None else solved[0]

    def forces(self, com: np.ndarray, points: dict[str, np.ndarray], holds: dict[str, np.ndarray]
               ) -> tuple[float, dict[str, np.ndarray]] | None:
        """:meth:`load` and the support's forces on the body (:func:`~stick_mj.world.stances.static_forces`)."""
        hands = {e: p for e, p in points.items() if e not in self.agent.feet}
        feet = {e: (p - HAND_RADIUS * foot_normal(p, holds[e]),
                    foot_normal(p, holds[e])) for e, p in points.items() if e in self.agent.feet}
        return static_forces(np.asarray(com, dtype=float), self.weight, hands, feet, self.grip_force,
                             self.grip_torque, self.options.friction)

    def may_start(self, com: np.ndarray, support: dict[str, np.ndarray], holds: dict[str, np.ndarray]
                  ) -> tuple[bool, float | None]:
        """Whether a move may start: the remaining ``support`` (effector -> where it is) holds the
        body at ``com`` with no hand above ``load_margin`` of ``grip_force``; and the LP's share."""
        t = self.load(com, support, holds)
        return t is not None and t <= self.options.load_margin, t

    def torso(self, current: tuple[np.ndarray, float], targets: dict[str, np.ndarray],
              free_relative: dict[str, np.ndarray], support: dict[str, np.ndarray],
              holds: dict[str, np.ndarray], rng: np.random.Generator) -> tuple[tuple[np.ndarray, float],
                                                                               float | None]:
        """A torso pose for the stance ``targets`` with the COM over ``support`` and its hand load.

        Returns ``((neck, angle), t)``; ``t`` None when no sample is holdable by the support.
        """
        o = self.options
        neck0, angle0 = np.asarray(current[0], dtype=float), float(current[1])
        x_star = self.support_x(support)
        upright = -0.5 * math.pi

        def score(neck: np.ndarray, angle: np.ndarray):
            q, root, ok = self.poser.pose(neck, angle, targets, free_relative, reach=o.reach_share,
                                          fold=o.fold_margin)
            com = self.poser.com(q, root)
            bends = []
            for e in targets:
                limb = self.poser.limbs[e]
                inner = self.poser.rooting.link_angles(q)[:, limb.links[1]] - \
                    self.poser.rooting.link_angles(q)[:, limb.links[0]]
                bends.append((np.abs(inner) - 0.9) ** 2)
            cost = ((com[:, 0] - x_star) / 0.03) ** 2 + 0.5 * np.sum(bends, axis=0)
            cost += (np.hypot(*(neck - neck0).T) / 0.15) ** 2 + ((angle - angle0) / 0.4) ** 2
            cost = np.where(ok, cost, np.inf)
            return cost, com

        if self.controller == "gd":
            candidates = (neck0[None], np.array([angle0]))
        else:
            n = o.samples
            neck = neck0 + rng.uniform(-o.torso_box, o.torso_box, (n, 2))
            angle = upright + rng.uniform(-o.trunk_box, o.trunk_box, n)
            neck, angle = np.vstack([neck0[None], neck]), np.concatenate([[angle0], angle])
            if self.controller == "csrs-gd":
                radius, turn = o.torso_box, o.trunk_box
                for _ in range(o.rounds):
                    cost, _ = score(neck, angle)
                    best = int(np.argmin(cost))
                    radius, turn = 0.5 * radius, 0.5 * turn
                    neck = np.vstack([neck[best][None], neck[best] + rng.uniform(-radius, radius, (n, 2))])
                    angle = np.concatenate([[angle[best]], angle[best] + rng.uniform(-turn, turn, n)])
            candidates = (neck, angle)
        cost, com = score(*candidates)
        order = np.argsort(cost, kind="stable")[:o.check_best]
        first = None
        for i in order:
            if not np.isfinite(cost[i]):
                break
            pose = (candidates[0][i].copy(), float(candidates[1][i]))
            t = self.load(com[i], support, holds)
            if first is None:
                first = (pose, t)
            if t is not None and t <= o.load_margin:
                return pose, t
        if first is None:
            return (neck0, angle0), None
        return first


def start_pose(planner: StancePlanner, route: Route, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``(q, root)`` of the route's start stance: ``csrs-gd`` over a wide torso box, the COM over
    the whole stance, every limb on its start hold (hands on the holds, feet on top of them)."""
    agent, poser = planner.agent, planner.poser
    holds = {e: np.array(route.holds[h], dtype=float) for e, h in route.start.items()}
    points = {e: effector_point(agent, e, p) for e, p in holds.items()}
    centre = np.mean(list(points.values()), axis=0)
    guess = (centre + np.array([0.0, 0.25]), -0.5 * math.pi)
    free = {e: np.array([0.0, 0.0]) for e in poser.limbs}
    wide = StancePlanner(agent, "csrs-gd", replace(planner.options, torso_box=0.5, trunk_box=0.8),
                         planner.grip_force, planner.grip_torque)
    (neck, angle), _ = wide.torso(guess, points, free, points, holds, rng)
    q, root, ok = poser.pose(neck[None], np.array([angle]), points, free)
    if not ok[0]:
        raise field_error(PlannerError, route.source, "start", route.start,
                          "no pose of the figure holds every start hold")
    return q[0], root[0]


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

    def to_dict(self) -> dict:
        return {"effector": self.effector, "from": self.source, "hold": self.target, "reached": self.reached,
                "stuck": self.stuck, "ticks": self.ticks, "retries": self.retries,
                "hand_load": None if self.hand_load is None else round(self.hand_load, 6)}


# --- bodies -------------------------------------------------------------------------------------


class KinematicStanceBody:
    """The reference pose is the body: effectors are exactly where the planner puts them."""

    name = "kinematic"

    def __init__(self, agent: Agent, route: Route, poser: StancePoser):
        self.agent, self.route, self.poser = agent, route, poser
        self.q = np.zeros(poser.rooting.n)
        self.root = np.zeros(2)
        self.ticks = 0
        self.stop_reason = ""
        self.placed: dict[str, np.ndarray] = {}

    def reset(self, q: np.ndarray, root: np.ndarray, stance: Stance, points: dict[str, np.ndarray]
              ) -> tuple[np.ndarray, np.ndarray]:
        """Put the body in the pose ``(q, root)`` on ``stance``; returns the pose the climb starts from."""
        self.q, self.root = np.asarray(q, dtype=float).copy(), np.asarray(root, dtype=float).copy()
        self.placed = {e: np.asarray(p, dtype=float).copy() for e, p in points.items()}
        self.ticks = 0
        return self.q.copy(), self.root.copy()

    @property
    def time(self) -> float:
        return self.ticks * self.agent.control_dt

    def realise(self, q: np.ndarray, root: np.ndarray) -> bool:
        self.q, self.root = np.asarray(q, dtype=float).copy(), np.asarray(root, dtype=float).copy()
        self.ticks += 1
        return True

    def effector_position(self, node: str) -> np.ndarray:
        return self.poser.point(self.q, self.root, node)

    def com(self) -> np.ndarray:
        return self.poser.com(self.q, self.root)

    def grab(self, hand: str, hold: str) -> None:
        self.placed[hand] = self.effector_position(hand)

    def release(self, effector: str, hold: str) -> bool:
        """Let ``effector`` go of ``hold``; whether it has (a body may let go by its own rule)."""
        self.placed.pop(effector, None)
        return True

    def move_foot(self, foot: str, source: str | None, target: str, point: np.ndarray) -> None:
        return None  # no contacts: nothing to switch

    def landed(self, foot: str, hold: str, point: np.ndarray) -> bool:
        if within(self.effector_position(foot), point, SLACK):
            self.placed[foot] = self.effector_position(foot)
            return True
        return False

    def grip_share(self) -> float:
        """The largest grip force of a hand as a share of its limit (none here)."""
        return 0.0

    def summary_fields(self) -> dict:
        return {"joint_limit_violations": 0}


class PhysicsStanceBody:
    """The figure in MuJoCo: position servos track the reference; hands grip, feet stand."""

    name = "physics"

    def __init__(self, agent: Agent, route: Route, poser: StancePoser, scene_options: SceneOptions | None = None,
                 motor_noise: float = 0.0, seed: int = 0, scene: Scene | None = None,
                 data: mujoco.MjData | None = None):
        """``scene`` and ``data``: an existing simulation to act in (default: a new one of the route)."""
        self.agent, self.route, self.poser = agent, route, poser
        self.scene: Scene = scene or build_scene(agent, route, scene_options)
        self.model = self.scene.model
        self.data = data if data is not None else mujoco.MjData(self.model)
        self.substeps = max(1, round(agent.control_dt / self.model.opt.timestep))
        self.motor_noise = motor_noise
        self._rng = np.random.default_rng(seed)
        self._dofs = self.model.jnt_dofadr[self.model.actuator_trnid[:, 0]]
        self._ramp = (np.arange(1, self.substeps + 1) / self.substeps)[:, None]
        self.stop_reason = ""
        self.ticks = 0
        self.placed: dict[str, np.ndarray] = {}
        self.falls = 0
        self.peak_foot_force = 0.0
        self.violations = 0
        m = self.model
        limited = m.jnt_limited.astype(bool) & (m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        self._limited_adr, self._limited_range = m.jnt_qposadr[limited], m.jnt_range[limited]
        self._tendon_range = m.tendon_range[m.tendon_limited.astype(bool)]
        self._tendon_ids = np.flatnonzero(m.tendon_limited)
        self._kp = m.actuator_gainprm[:, 0].copy()
        self._forcerange = np.abs(m.actuator_forcerange).max(axis=1)
        self.peak_force, self.saturated, self.max_error = 0.0, 0, 0.0
        self.integral_gain = 0.0
        """Per-tick gain of the servo's integral term (the sag of a long chain, hands to feet)."""
        self.max_bias = 0.1
        """Largest integral correction per joint, rad."""
        self.statics: StancePlanner | None = None
        """The planner whose statics LP shares the weight out (set by the follower)."""
        self.on: dict[str, str] = {}
        """The hold each supporting effector is on."""

    def reset(self, q: np.ndarray, root: np.ndarray, stance: Stance, points: dict[str, np.ndarray]
              ) -> tuple[np.ndarray, np.ndarray]:
        m, d, s = self.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        s.release_all(d, m)
        s.clear_footholds(m)
        self._ledges: set[tuple[str, str]] = set()
        self.monitor = s.grip_monitor()
        self._stepper = PhysicsStep(s, m, d, monitor=self.monitor, motor_noise=self.motor_noise, rng=self._rng,
                                    on_break=self._broke)
        d.qpos[:] = s.qpos_from(s.canonical, q, root)
        mujoco.mj_forward(m, d)
        self.placed = {}
        self.on = dict(stance)
        for e, hold in stance.items():
            if e in self.agent.feet:
                self._ledge(e, hold, True)
            else:
                s.grab(m, d, e, hold)
            self.placed[e] = self.effector_position(e)
        self._bias = np.zeros(len(q))
        # ankles stay stiff at the angle they start with: a foot that turned would roll on its hold
        ankles = [mj_name("wrist", foot) for foot in self.agent.feet]
        self._ankles = {m.actuator(w).id: float(d.qpos[m.jnt_qposadr[m.joint(w).id]]) for w in ankles}
        d.ctrl[:] = self._targets(q)
        mujoco.mj_forward(m, d)
        self.ticks = 0
        return np.asarray(q, dtype=float).copy(), np.asarray(root, dtype=float).copy()

    def _targets(self, q: np.ndarray) -> np.ndarray:
        s = self.scene
        actual = s.joint_map(s.canonical).q(self.data.qpos)
        self._bias = np.clip(self._bias + self.integral_gain * wrap(q - actual), -self.max_bias, self.max_bias)
        ctrl = s.ctrl_for(self.data, s.canonical, q + self._bias) + self.feedforward()
        for actuator, angle in self._ankles.items():
            ctrl[actuator] = angle
        return ctrl

    @property
    def time(self) -> float:
        return float(self.data.time)

    def effector_position(self, node: str) -> np.ndarray:
        return self.scene.effector_position(self.data, node)

    def com(self) -> np.ndarray:
        return self.scene.com(self.data)

    def feedforward(self) -> np.ndarray:
        """Actuator target offsets ``tau / kp`` that carry the body's weight as the statics LP
        shares it out (feet first): ``tau = qfrc_bias - sum_i J_i^T F_i`` on the actuated
        joints, ``F_i`` the LP's force of support ``i`` at the body's COM. Through the position
        actuators, so the torques stay within their forcerange."""
        m, d = self.model, self.data
        out = np.zeros(m.nu)
        if self.statics is None or not self.on:
            return out
        points = {e: self.effector_position(e) for e in self.on}
        holds = {e: np.array(self.route.holds[h], dtype=float) for e, h in self.on.items()}
        solved = self.statics.forces(self.com(), points, holds)
        if solved is None:
            return out
        tau = d.qfrc_bias.copy()
        jac = np.zeros((3, m.nv))
        for e, f in solved[1].items():
            site = self.scene.node_site[e]
            mujoco.mj_jacSite(m, d, jac, None, site)
            tau -= jac[0] * f[0] + jac[2] * f[1]
        return tau[self._dofs] / self._kp

    def realise(self, q: np.ndarray, root: np.ndarray) -> bool:
        before = self.data.ctrl.copy()
        after = self._targets(q)
        self._stepper.run(self.substeps, before + (after - before) * self._ramp)
        return self.observe(q)

    def _broke(self, effector: str) -> None:
        """``effector``'s grip broke and let go (:class:`PhysicsStep`)."""
        self.placed.pop(effector, None)
        self.on.pop(effector, None)
        self.stop_reason = f"grip broke: {effector}"

    def observe(self, q: np.ndarray) -> bool:
        """After a tick's physics steps: the peaks, range violations and tracking error against
        the reference ``q``; whether the body is still climbing (no fall, no divergence)."""
        m, d, s = self.model, self.data, self.scene
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        self.ticks += 1
        for foot in self.agent.feet:
            self.peak_foot_force = max(self.peak_foot_force, s.foot_force(m, d, foot))
        bad = beyond_limits(d.qpos[self._limited_adr], self._limited_range)
        if len(self._tendon_ids):
            bad |= beyond_limits(d.ten_length[self._tendon_ids], self._tendon_range)
        self.violations += int(bad)
        force = np.abs(d.actuator_force)
        self.peak_force = max(self.peak_force, float(force.max()))
        self.saturated += bool((force >= 0.999 * self._forcerange).any())
        actual = s.joint_map(s.canonical).q(d.qpos)
        self.max_error = max(self.max_error, float(np.abs(wrap(q - actual)).max()))
        if divergence(d):
            self.stop_reason = "diverged"
        elif self.com()[1] < s.floor_z or fallen(len(self.placed), slip(
                [self.effector_position(e) for e in self.placed], list(self.placed.values()))):
            self.falls += 1
            self.stop_reason = "fell"
        return not self.stop_reason

    def grab(self, hand: str, hold: str) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        self.scene.grab(self.model, self.data, hand, hold)
        self.placed[hand] = self.effector_position(hand)
        self.on[hand] = hold

    def release(self, effector: str, hold: str) -> bool:
        """A hand lets go of its grip; a foot stops carrying weight (its contact goes off once it
        has lifted: :meth:`touch`)."""
        if effector not in self.agent.feet:
            self.scene.release(self.data, effector, self.model)
        self.placed.pop(effector, None)
        self.on.pop(effector, None)
        return True

    def _ledge(self, foot: str, hold: str, on: bool) -> None:
        self.scene.set_foothold(self.model, foot, hold, on)
        (self._ledges.add if on else self._ledges.discard)((foot, hold))

    def move_foot(self, foot: str, source: str | None, target: str, point: np.ndarray) -> None:
        """A moving foot's ledges, by :func:`foot_ledges` (the suite's rule too)."""
        off, on = foot_ledges(self.effector_position(foot), point,
                              self.scene.foot_force(self.model, self.data, foot) > 0.0,
                              (foot, source) in self._ledges, (foot, target) in self._ledges)
        if off:
            self._ledge(foot, source, False)
        if on:
            self._ledge(foot, target, True)

    def landed(self, foot: str, hold: str, point: np.ndarray) -> bool:
        if (foot, hold) in self._ledges and foot_stands(self.scene, self.model, self.data, foot, point):
            for other in [h for f, h in self._ledges if f == foot and h != hold]:  # (the old one, if on)
                self._ledge(foot, other, False)
            self.placed[foot] = self.effector_position(foot)
            self.on[foot] = hold
            return True
        return False

    def grip_share(self) -> float:
        """The largest grip force of a hand at the last step as a share of ``grip_force`` (0 under a weld)."""
        limits = self.scene.grip_limits
        return 0.0 if limits is None else float(self.monitor.force.max(initial=0.0)) / limits.force

    def summary_fields(self) -> dict:
        return {
            "joint_limit_violations": self.violations,
            "falls": self.falls,
            "grip": self.scene.options.grip,
            **self.monitor.summary(),
            "peak_foot_force": round(self.peak_foot_force, 6),
            "peak_actuator_force": round(self.peak_force, 6),
            "forcerange": float(self._forcerange.max()),
            "saturated_ticks": self.saturated,
            "max_tracking_error_rad": round(self.max_error, 6),
            "motor_noise": self.motor_noise,
            "physics_timestep_s": float(self.model.opt.timestep),
        }


# --- the follower -------------------------------------------------------------------------------


@dataclass
class StanceRun:
    moves: list[MoveRecord] = field(default_factory=list)
    ticks: int = 0
    reached_finish: bool = False
    reason: str | None = None


class StanceFollower:
    """Climb a route's stances on a body (module docstring)."""

    def __init__(self, body, route: Route, controller: str = "nprs-gd", seed: int = 0,
                 options: StanceOptions = StanceOptions(), max_ticks: int | None = None):
        agent = body.agent
        route.check_agent(agent)
        if not route.stances:
            raise field_error(PlannerError, route.source, "stances", None,
                              f"agent {agent.name} climbs stances: the route needs a stances list")
        limits = default_limits(agent)
        scene = getattr(body, "scene", None)
        if scene is not None and scene.grip_limits is not None:
            limits = scene.grip_limits
        self.planner = StancePlanner(agent, controller, options, limits.force, limits.torque)
        self.careful = StancePlanner(agent, controller, replace(options, fold_margin=max(options.fold_margin,
                                                                                         CAREFUL_FOLD)),
                                     limits.force, limits.torque)
        """The global phase once a path has jumped a limb: held elbows kept from their most folded."""
        self.poser = self.planner.poser
        if hasattr(body, "statics"):
            body.statics = self.planner
        self.body, self.route, self.options = body, route, options
        self.controller = controller
        self.seed = seed
        self.max_ticks = max_ticks
        self.rng = np.random.default_rng(seed)
        self.stances = route_stances(route)
        self.moves = stance_moves(self.stances)
        self.run_record = StanceRun()
        self.stance: Stance = dict(self.stances[0])
        self.q = np.zeros(self.poser.rooting.n)
        self.root = np.zeros(2)
        self._start()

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
              torso_by: float = 1.0):
        """Reference poses ``(q, root, jump)``, one per tick, from the current pose to the torso
        ``torso_to``; the torso arrives when the moving effector is ``torso_by`` of the way along its
        path. ``jump``: the largest step of a joint in one tick as a share of its rate, after the
        path has been slowed down to keep it under 1 (above :data:`JUMP`, a limb flips to its other
        elbow or knee side somewhere on the path: no duration makes that smooth)."""
        o, dt = self.options, self.body.agent.control_dt
        neck0, angle0 = self.poser.torso_of(self.q, self.root)
        neck1, angle1 = np.asarray(torso_to[0], dtype=float), float(torso_to[1])
        duration = max(float(np.hypot(*(neck1 - neck0))) / o.torso_speed, abs(angle1 - angle0) / o.turn_speed, 0.1)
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
            neck = neck0 + st[:, None] * (neck1 - neck0)
            angle = angle0 + st * (angle1 - angle0)
            tg = {e: np.broadcast_to(p, (ticks, 2)) for e, p in targets.items()}
            if moving is not None:
                along = s * cum[-1]
                tg[moving[0]] = np.stack([np.interp(along, cum, pts[:, k]) for k in range(2)], axis=-1)
            q, root, _ = self.poser.pose(neck, angle, tg, free_relative)
            # start from the reference as it is (a grab leaves a hand's aim past its hold): the
            # difference fades out over the path
            fade = (1.0 - s)[:, None]
            q = q + fade * wrap(self.q - q[0])
            root = root + fade * (self.root - root[0])
            steps = np.abs(wrap(np.diff(np.vstack([self.q[None], q]), axis=0))).max(axis=0)
            worst = float((steps / max_step).max())
            if worst <= 1.0 or ticks >= o.move_budget:
                return q, root, worst
            duration = min(duration * worst * 1.1, o.move_budget * dt)
        return q, root, worst

    VIAS = ((0.0, -0.06), (0.0, -0.12), (-0.06, -0.06), (0.06, -0.06), (0.0, 0.06))
    """Offsets of the via torso (neck x, z from the middle of the way, m) tried when the straight
    path jumps a limb: a limb folded or stretched to its range half way (an arm at its 150 degree
    elbow where the neck passes its hand) has room when the torso goes round, mostly lower."""

    def _path_via(self, torso_to: tuple[np.ndarray, float], targets: dict[str, np.ndarray],
                  free_relative: dict[str, np.ndarray]):
        """:meth:`_path` of a balance; when it jumps a limb, the first path through a via torso
        (:attr:`VIAS`) whose two halves do not."""
        q, root, jump = self._path(torso_to, targets, None, free_relative)
        if jump <= JUMP:
            return q, root, jump
        neck0, angle0 = self.poser.torso_of(self.q, self.root)
        middle = 0.5 * (neck0 + np.asarray(torso_to[0], dtype=float))
        start = self.q, self.root
        for dx, dz in self.VIAS:
            via = (middle + np.array([dx, dz]), 0.5 * (angle0 + float(torso_to[1])))
            q1, root1, jump1 = self._path(via, targets, None, free_relative)
            if jump1 > JUMP:
                continue
            self.q, self.root = q1[-1], root1[-1]
            q2, root2, jump2 = self._path(torso_to, targets, None, free_relative)
            self.q, self.root = start
            if jump2 <= JUMP:
                return np.vstack([q1, q2]), np.vstack([root1, root2]), max(jump1, jump2)
        return q, root, jump

    def _reach_path(self, e: str, start: np.ndarray, goal: np.ndarray, aim: np.ndarray,
                    torso_to: tuple[np.ndarray, float], support: dict[str, np.ndarray],
                    free_relative: dict[str, np.ndarray]):
        """The reach path ``(q, root, jump)`` of ``e`` from ``start`` to ``aim`` (a foot: up, over
        and down onto it, the torso arriving once it has lifted, since a moving body would push off
        its new hold); when the straight way jumps a limb, the first way through a via point
        :data:`REACH_VIAS` m to either side of the middle that does not (else the least jump)."""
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
            path = self._path(torso_to, support, (e, way), free_relative, torso_by=float(by))
            if path[2] <= JUMP:
                return path
            best = path if best is None or path[2] < best[2] else best
        return best

    def _follow(self, q: np.ndarray, root: np.ndarray, move: MoveRecord, on_tick=None, after_tick=None,
                back_off: bool = False):
        """Follow the path; False when the climb ends. With ``back_off``, a hand's grip share above
        :attr:`StanceOptions.back_off` retraces the path followed so far and returns that share."""
        for k in range(len(q)):
            if not (yield from self._tick(q[k], root[k], move, on_tick)):
                return False
            if after_tick is not None:
                after_tick()
            share = self.body.grip_share()
            if back_off and share > self.options.back_off:
                for j in range(k - 1, -1, -1):
                    if not (yield from self._tick(q[j], root[j], move, on_tick)):
                        return False
                return share
        return True

    def _tick(self, q: np.ndarray, root: np.ndarray, move: MoveRecord, on_tick=None):
        """Yields the tick's reference ``(q, root)``; is sent whether the body realised it."""
        rec = self.run_record
        if move.ticks >= self.options.move_budget:
            move.stuck = True
            rec.reason = f"stuck: {move.effector} to {move.target} not done in {self.options.move_budget} ticks"
            return False
        if self.max_ticks is not None and rec.ticks >= self.max_ticks:
            rec.reason = f"max_ticks: {self.max_ticks} ticks used"
            return False
        q = self._standing(q, root)
        self.q, self.root = q, root
        ok = yield q, root
        self._slid()
        move.ticks += 1
        rec.ticks += 1
        if on_tick is not None:
            on_tick(self)
        if not ok:
            rec.reason = self.body.stop_reason
        return ok

    def _slid(self) -> None:
        """A standing foot more than ``foot_slip`` along its ledge from where it stands drags that
        point along: the point stays ``foot_slip`` behind the foot (the reference moves smoothly)."""
        for e in self.stance:
            placed = self.body.placed.get(e)
            if e in self.body.agent.feet and placed is not None:
                x = float(self.body.effector_position(e)[0])
                slip = self.options.foot_slip
                if abs(x - placed[0]) > slip:
                    self.body.placed[e] = np.array([x - math.copysign(slip, x - placed[0]), placed[1]])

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

    def _move(self, m: StanceMove, on_tick=None):
        rec = MoveRecord(m.effector, m.source, m.target)
        self.run_record.moves.append(rec)
        self.current = rec
        agent = self.body.agent
        e = m.effector
        free = self.poser.free_relative(self.q)
        held = self.held_targets()
        support = {k: p for k, p in held.items() if k != e}
        holds = {k: self.hold(h) for k, h in self.stance.items()}
        if not support:
            raise field_error(PlannerError, self.route.source, "stances", e, "a move must leave something held")
        torso_now = self.poser.torso_of(self.q, self.root)
        reach_targets = dict(support)
        if m.target is not None:
            goal = self.target_point(e, m.target)
            reach_targets[e] = goal - (self.options.press * np.array([0.0, 1.0]) if e in agent.feet else 0.0)
        torso_reach, _ = self.planner.torso(torso_now, reach_targets, free, support, holds, self.rng)
        # balance: the current stance, COM over the support without e, close to the reach torso
        torso_bal, _ = self.planner.torso(torso_reach, held, free, support, holds, self.rng)
        while True:
            q, root, jump = self._path_via(torso_bal, held, free)
            done = (yield from self._follow(q, root, rec, on_tick, back_off=True)) if jump <= JUMP else None
            if done is True:
                break
            if done is False:
                return False
            if rec.retries >= self.options.retries:
                rec.stuck = True
                what = f"a limb jumps on the path ({jump:.1f} x a joint's rate in a tick)" if done is None else \
                    f"loaded a hand to {done:.2f} of grip_force"
                self.run_record.reason = (f"stuck: balancing for {e} to {m.target}: {what}, "
                                          f"{rec.retries + 1} tries")
                return False
            rec.retries += 1
            planner = self.careful if done is None else self.planner  # a jump: an arm folded to its limit
            torso_bal, _ = planner.torso(self.poser.torso_of(self.q, self.root), held, free, support, holds, self.rng)
        for _ in range(self.options.settle_ticks):
            if not (yield from self._tick(self.q, self.root, rec, on_tick)):
                return False
        actual = {k: self.body.effector_position(k) for k in support}
        may, rec.hand_load = self.planner.may_start(self.body.com(), actual, holds)
        if not may:
            rec.stuck = True
            share = "cannot" if rec.hand_load is None else f"needs {rec.hand_load:.2f} of grip_force to"
            self.run_record.reason = f"stuck: the stance without {e} {share} hold the body (move to {m.target})"
            return False
        # reach: the path first (one that jumps a limb is refused before the limb lets go), then let
        # go (a body that lets go by its own rule may take some ticks), travel, place
        if m.target is not None:
            goal = self.target_point(e, m.target)
            q, root, jump = self._reach_path(e, self.body.effector_position(e), goal, reach_targets[e], torso_reach,
                                             support, free)
            if jump > JUMP:  # a reach pose that keeps the arms from their most folded, from here
                torso_reach, _ = self.careful.torso(self.poser.torso_of(self.q, self.root), reach_targets, free,
                                                    support, holds, self.rng)
                q, root, jump = self._reach_path(e, self.body.effector_position(e), goal, reach_targets[e],
                                                 torso_reach, support, free)
            if jump > JUMP:
                rec.stuck = True
                self.run_record.reason = (f"stuck: the path of {e} to {m.target} jumps a limb ({jump:.1f} x a "
                                          f"joint's rate in a tick) by every way tried: refused before letting go")
                return False
        while m.source is not None and not self.body.release(e, m.source):
            if not (yield from self._tick(self.q, self.root, rec, on_tick)):
                return False
        self.stance.pop(e, None)
        if m.target is None:
            rec.reached = True
            return True

        def move_foot() -> None:
            if e in agent.feet:
                self.body.move_foot(e, m.source, m.target, goal)

        if not (yield from self._follow(q, root, rec, on_tick, move_foot)):
            return False
        aim = reach_targets[e].copy()
        for _ in range(self.options.dwell_ticks):
            move_foot()
            placed = self.body.landed(e, m.target, goal) if e in agent.feet else \
                within(self.body.effector_position(e), goal, SLACK)
            if placed:
                break
            # the servo sags: aim past the goal by the error (bounded), the limb re-solved exactly
            aim = np.clip(aim + 0.3 * (goal - self.body.effector_position(e)), goal - 0.03, goal + 0.03)
            if e in agent.feet:
                aim[1] = min(aim[1], reach_targets[e][1])
            neck, angle = self.poser.torso_of(self.q, self.root)
            qq, rr, ok = self.poser.pose(neck[None], np.array([angle]), {**support, e: aim}, free)
            if not ok[0] or (np.abs(wrap(qq[0] - self.q)) > JUMP * self.poser.rooting.max_step).any():
                qq, rr = self.q[None], self.root[None]  # an aim the limb takes only by a jump: hold still
            if not (yield from self._tick(qq[0], rr[0], rec, on_tick)):
                return False
        else:
            rec.stuck = True
            self.run_record.reason = f"stuck: {e} did not reach {m.target}"
            return False
        if e not in agent.feet:
            self.body.grab(e, m.target)
        self.stance[e] = m.target
        rec.reached = True
        return True

    def climb(self, on_tick=None, on_move=None):
        """The climb as a generator: it yields each tick's reference ``(q, root)`` and is sent
        whether the body realised it (:meth:`run` drives it on the follower's own body; the
        suite's stance policy drives it through an environment's steps)."""
        rec = self.run_record
        for m in self.moves:
            if not (yield from self._move(m, on_tick)):
                return rec
            if on_move is not None:
                on_move(self)
        rec.reached_finish = True
        return rec

    def run(self, on_tick=None, on_move=None) -> StanceRun:
        """Climb every move, or stop at the first that fails, the tick cap or Ctrl-C."""
        rec = self.run_record
        steps = self.climb(on_tick, on_move)
        try:
            reference = next(steps)
            while True:
                reference = steps.send(self.body.realise(*reference))
        except StopIteration:
            pass
        except KeyboardInterrupt:
            rec.reason = "interrupted"
        return rec

    def summary(self, wall_time: float, **meta: object) -> dict:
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
        out = dict(meta)
        out.update(
            reached_finish=rec.reached_finish,
            holds_total=len(self.moves),
            holds_reached=len(reached),
            matches=matches,
            max_simultaneous_holds=max_simultaneous_holds(held),
            ticks=rec.ticks,
            sim_time_s=round(self.body.time, 6),
            wall_time_s=round(wall_time, 3),
            stuck_moves=sum(m.stuck for m in rec.moves),
        )
        out.update(self.body.summary_fields())
        out["control_dt_s"] = self.body.agent.control_dt
        out["moves"] = [m.to_dict() for m in rec.moves]
        if rec.reason:
            out["reason"] = rec.reason
        return out


def stance_view(follower: StanceFollower, scene: Scene | None = None) -> tuple[Scene, mujoco.MjData]:
    """The scene and MjData that show a stance climb: the physics state, or the kinematic pose written in."""
    body = follower.body
    if isinstance(body, PhysicsStanceBody):
        return body.scene, body.data
    scene = scene or build_scene(body.agent, follower.route)
    data = mujoco.MjData(scene.model)
    return scene, data


def run_stance_climb(agent: Agent, route: Route, controller: str = "nprs-gd", backend: str = "physics",
                     seed: int = 0, max_ticks: int | None = None, summary_path=None, video_path=None,
                     video_options=None, scene_options: SceneOptions | None = None, motor_noise: float = 0.0,
                     options: StanceOptions = StanceOptions()) -> dict:
    """:func:`climb_stances` with the summary and an MP4 written atomically (``stick-mj climb``)."""
    import contextlib
    import json

    from stick_mj.infra.atomic import write_text
    from stick_mj.simulation.scene import AGENT_Y
    from stick_mj.visual.video import Overlay, VideoOptions, VideoRecorder

    with contextlib.ExitStack() as stack:
        state: dict = {}

        def on_tick(f: StanceFollower) -> None:
            if video_path is None:
                return
            if "video" not in state:
                scene, data = stance_view(f)
                points = np.array([route.holds[h] for h in route.sequence], dtype=float)
                state["scene"], state["data"] = scene, data
                state["video"] = stack.enter_context(VideoRecorder(video_path, scene.model, points,
                                                                   video_options or VideoOptions(), plane_y=AGENT_Y))
            scene, data, video = state["scene"], state["data"], state["video"]
            if not isinstance(f.body, PhysicsStanceBody):
                data.qpos[:] = scene.qpos_from(scene.canonical, f.q, f.root)
                data.time = f.body.time
                mujoco.mj_kinematics(scene.model, data)
                mujoco.mj_comPos(scene.model, data)
                mujoco.mj_camlight(scene.model, data)
            if video.due(data.time):
                move = getattr(f, "current", None)
                goal = None if move is None or move.target is None else route.holds[move.target]
                held = [route.holds[h] for h in f.stance.values()]
                text = [f"{agent.name}  {controller}  {backend}", f"ticks {f.run_record.ticks}   t {data.time:6.2f} s",
                        f"moves {sum(m.reached for m in f.run_record.moves)}/{len(f.moves)}   holds held {len(held)}"]
                video.capture(data, Overlay(goal=goal, com=tuple(f.body.com()), reached=held, text=text))

        summary, follower = climb_stances(agent, route, controller, backend, seed, max_ticks, scene_options,
                                          motor_noise, options, on_tick)
        if summary.get("reason") == "interrupted":
            raise KeyboardInterrupt  # unwinds the video: no partial file
        if "video" in state:
            summary["video_frames"] = state["video"].frames
            summary["video_fps"] = (video_options or VideoOptions()).fps
    if summary_path is not None:
        write_text(summary_path, json.dumps(summary, indent=2) + "\n")
    return summary


def climb_stances(agent: Agent, route: Route, controller: str = "nprs-gd", backend: str = "physics", seed: int = 0,
                  max_ticks: int | None = None, scene_options: SceneOptions | None = None, motor_noise: float = 0.0,
                  options: StanceOptions = StanceOptions(), on_tick=None) -> tuple[dict, StanceFollower]:
    """One stance climb; its summary and the follower (for the video and the figures)."""
    poser = StancePoser(agent)
    if backend == "physics":
        scene_options = replace(scene_options or SceneOptions(), kp=options.kp)
        body = PhysicsStanceBody(agent, route, poser, scene_options, motor_noise, seed)
    elif backend == "kinematic":
        body = KinematicStanceBody(agent, route, poser)
    else:
        raise field_error(PlannerError, "--backend", "backend", backend, "must be physics or kinematic")
    wall = time.perf_counter()
    follower = StanceFollower(body, route, controller, seed, options, max_ticks)
    if on_tick is not None:
        on_tick(follower)
    follower.run(on_tick, on_move=on_tick)
    summary = follower.summary(time.perf_counter() - wall, agent=agent.name, route=route.name, controller=controller,
                               backend=backend, seed=seed)
    return summary, follower

