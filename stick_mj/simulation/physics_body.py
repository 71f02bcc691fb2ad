"""Climbing in MuJoCo physics: mink local phase, position actuators, grasp and release.

The planner's controllers think in a pivot-rooted ``q`` (:class:`~stick_mj.world.kinematics.Rooting`);
here that ``q`` is realised by a simulated body under gravity. The backend keeps a
*reference* pose ``q_ref`` (what the controllers see and move: the planner's intended
motion) and servos the body to it. One *control tick* (``agent.control_dt``, 50 Hz by
default) is:

1. **local phase** (:class:`MinkLocalPhase`): one differential-IK step of mink on the
   scene's *own* MjModel, from the reference placed at the actual pivot with the actual hand
   angles: a position-only FrameTask pulls each target site (the free effector, and the
   neck when a neck goal is given) to its goal, a ComTask pulls the COM towards
   ``(x*, p_y - total_length)`` (the loss's COM-x target and its downward COM-y push), an
   EqualityConstraintTask keeps every *active* grip (``equalities=None``: whatever
   ``eq_active`` says, copied into mink's own MjData), the joint ranges are a
   ConfigurationLimit and the per-tick dq clamp is a VelocityLimit of ``rate`` rad/s. The
   step is mapped back to the rooting's ``q`` (``q = M qpos + c``, the scene's joint map is
   affine): ``dq_local``.
2. **blend** (report 3.6, done by the planner's controller): ``dq = clamp(alpha (q* - q_ref)
   + (1 - alpha) dq_local)`` with ``alpha = (1 + ticks)^-p`` (the controller's blend power);
   ``q_ref <- clamp(q_ref + dq)``.
3. **servo** (:meth:`PhysicsBody.realise`): position actuators get ``q_cmd = clamp(q_ref +
   b)`` (:meth:`Scene.ctrl_for`), where the integral term ``b <- clip(b + k_i (q_ref - q),
   +-max_bias)`` removes the steady sag under gravity of a pure position servo; then
   ``mj_step`` advances ``control_dt / timestep`` physics steps (500 Hz by default). Driving
   the planner loop from the *actual* pose instead (mink steps added to the command while
   the body lags) makes a limit cycle: the body overshoots and swings about the hold.

**Grasp** (:meth:`PhysicsBody.grasp`): when the *actual* free effector is within the reach
tolerance of its goal hold, that (effector, hold) weld is activated with the relative pose
the hand has now (no jump), then the previous pivot is released: the report's pivot switch
(3.7) done physically. ``q_ref`` and ``q_cmd`` are converted to the new rooting
(:meth:`Rooting.convert`, on the 2 pi branch of the actual pose), so the targets do not
jump; a released hand keeps its wrist angle. The agent always holds at least one hold; any
number may be active.

**Falls and divergence.** A fall is the agent coming off the wall: no grip active, or a
held hand more than ``fall_distance`` from where it grabbed (the constraint gave way);
each such episode counts once. A non-finite state, a MuJoCo warning (e.g. bad qacc) or an
absurd velocity marks the run ``diverged``; the backend then stops stepping instead of
raising.

**Metrics** (for the summary): falls, peak ``|actuator_force|`` and its ratio to the
forcerange, ticks ending with an actuator at its forcerange (saturated), the largest
tracking error ``|q_ref - q|`` (radians, in the pivot's coordinates), and ticks with an
*actual* joint outside its range by more than ``limit_tolerance``.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.bodies import Rootings, check_start
from stick_mj.simulation.body import ActuatorPlan, Event, JointStep, Reference
from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import AGENT_Y, ROOT_JOINTS, Scene, SceneOptions, build_scene, mj_name, mj_part
from stick_mj.world.agents import Agent
from stick_mj.world.grips import body_weight
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import (
    FALL_DISTANCE,
    LIMIT_TOLERANCE,
    MAX_SPEED,
    SLACK,
    at_rest,
    beyond_limits,
    divergence,
    fallen,
    nearest_branch,
    slip,
    within,
    wrap,
)


@dataclass(frozen=True)
class PhysicsOptions:
    """Parameters of the physics control loop (units: m, rad, rad/s, s)."""

    frame_cost: float = 1.0
    """mink FrameTask position cost of the reaching effector (the last target)."""
    junction_cost: float = 1.0
    """mink FrameTask position cost of a junction target (the two-arm neck goal)."""
    com_cost: float = 0.1
    """mink ComTask cost (x and z) of the COM terms (0: no COM task)."""
    grip_cost: float = 100.0
    """mink EqualityConstraintTask cost of the active grips."""
    damping: float = 1e-3
    """Levenberg-Marquardt damping of mink's QP."""
    slack: float = SLACK
    """Reach tolerance: the free effector must be closer than this to its goal hold, m."""
    integral_gain: float = 0.1
    """Per-tick gain of the servo's integral term (sag compensation), 1/tick."""
    max_bias: float = 0.25
    """Largest integral correction per joint, rad (anti wind-up)."""
    fall_distance: float = FALL_DISTANCE
    """A held hand farther than this from where it grabbed counts as a fall, m."""
    limit_tolerance: float = LIMIT_TOLERANCE
    """An actual joint beyond its range by more than this is a joint-limit violation, rad."""
    max_speed: float = MAX_SPEED
    """Any |qvel| above this is divergence (rad/s or m/s)."""
    motor_noise: float = 0.0
    """Standard deviation of a Gaussian torque added to every actuated joint, N m, drawn anew at
    every physics step from the run's seed (the report's "precision of motors, noise")."""
    smooth: bool = True
    """Limited grips: ramp the actuator targets over each tick, limit the reference's
    acceleration and let go of the old hold only once balanced (the three fields below)."""
    max_acceleration: float = 10.0
    """Limited grips: largest change of the reference's joint rate, rad/s^2. The report's dq
    clamp bounds the rate only; starting a move at the full 2 rad/s in one tick jerks the
    hold with several body weights."""
    balance_ticks: int = 100
    """Limited grips (pin, hand): after a grab the old hold is let go only once the COM is over
    the new one (its moment within half the grip's limit), or after this many ticks."""

    def __post_init__(self) -> None:
        for name in ("frame_cost", "junction_cost", "grip_cost", "slack", "integral_gain", "max_bias",
                     "fall_distance", "limit_tolerance", "max_speed", "max_acceleration"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise field_error(PlannerError, "physics options", name, value, "must be a positive finite number")
        for name in ("damping", "motor_noise", "com_cost"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise field_error(PlannerError, "physics options", name, value, "must be >= 0 and finite")
        if isinstance(self.balance_ticks, bool) or not isinstance(self.balance_ticks, int) or self.balance_ticks < 0:
            raise field_error(PlannerError, "physics options", "balance_ticks", self.balance_ticks,
                              "must be a whole number >= 0")


def _grip_task(model: mujoco.MjModel, cost: float):
    """mink's EqualityConstraintTask over every grip, whichever are active (``equalities=None``).

    Every equality of the scene is a grip with the same cost, so the active rows are simply
    the equality rows of the constraint set: this skips mink's general per-call id lookup
    (``np.isin`` over all (effector, hold) pairs, twice per solve), a third of a solve here.
    """
    import mink

    equality = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)  # an int: comparing arrays to the enum is slow

    class GripTask(mink.EqualityConstraintTask):
        def _update_active_constraints(self, configuration: mink.Configuration) -> None:
            self._mask = configuration.data.efc_type == equality
            self.cost = np.full(int(self._mask.sum()), self._cost[0])

    return GripTask(model, cost=cost, equalities=None)


def _joint_limits(model: mujoco.MjModel, rate: dict[str, float]):
    """mink's ConfigurationLimit and VelocityLimit of ``model`` as one limit: the rows ``solve_ik``
    stacks from the two, in their order and computed as they compute them, the constant matrix
    built once (the planar scene has no ball joints)."""
    import mink

    position, velocity = mink.ConfigurationLimit(model), mink.VelocityLimit(model, rate)
    indices, gain, nv = position.indices, position.gain, model.nv
    bounded = position.projection_matrix is not None  # None: no joint has a range (an agent file without ranges)

    class JointLimits(mink.Limit):
        G = np.vstack([*((position.projection_matrix, -position.projection_matrix) if bounded else ()),
                       velocity.projection_matrix, -velocity.projection_matrix])

        def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
            rate = dt * velocity.limit
            if not bounded:
                return mink.Constraint(G=self.G, h=np.hstack([rate, rate]))
            q = configuration.q
            to_upper, from_lower = np.empty(nv), np.empty(nv)
            mujoco.mj_differentiatePos(model, to_upper, 1.0, q, position.upper)
            mujoco.mj_differentiatePos(model, from_lower, 1.0, position.lower, q)
            return mink.Constraint(G=self.G, h=np.hstack([gain * to_upper[indices], gain * from_lower[indices],
                                                          rate, rate]))

    return JointLimits()


class MinkLocalPhase:
    """The local phase in physics: one mink differential-IK step on the scene's own model."""

    def __init__(self, scene: Scene, options: PhysicsOptions):
        import mink

        self._mink = mink
        logging.getLogger("mink").setLevel(logging.ERROR)
        self.scene = scene
        self.options = options
        # mink works on its own copy: the physics model's grip friction rows (hand grips) are
        # not constraints for IK; the grips' relative poses are copied in at every step
        m = copy.deepcopy(scene.model)
        m.tendon_frictionloss[:] = 0.0
        self._physics_model = scene.model
        self.configuration = mink.Configuration(m)
        hinges = [m.joint(j).name for j in range(m.njnt)
                  if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and m.joint(j).name not in ROOT_JOINTS]
        rate = {name: self._rate(scene.agent, name) for name in hinges}
        self.limits = [_joint_limits(m, rate)]
        def cost(node: str) -> float:
            return options.frame_cost if node in scene.agent.effectors else options.junction_cost

        self.frame_tasks = {node: mink.FrameTask(mj_part(node), "site", position_cost=[cost(node), 0.0, cost(node)],
                                                 orientation_cost=0.0)
                            for node in scene.agent.nodes}
        self.com_task = mink.ComTask(cost=[options.com_cost, 0.0, options.com_cost])
        self._targets: dict[str, tuple[float, float]] = {}
        self.grip_task = _grip_task(m, options.grip_cost)
        self.dt = scene.agent.control_dt
        self.failures = 0
        """Ticks at which mink's QP had no solution (the local phase then holds still)."""
        limited = m.jnt_limited.astype(bool) & (m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        self._limited_adr = m.jnt_qposadr[limited]
        self._limited_range = m.jnt_range[limited]

    @staticmethod
    def _rate(agent: Agent, joint: str) -> float:
        # a chain joint keeps its own rate; wrists and junctions get the fastest rate they drive
        chain, _, tail = joint.partition("/")
        for c in agent.chains:
            if c.name == chain and tail.startswith("q"):
                return float(c.rates[int(tail[1:])])
        return float(max(max(c.rates) for c in agent.chains))

    def step(self, qpos: np.ndarray, eq_active: np.ndarray, rooting: Rooting, targets: list[tuple[str, np.ndarray]],
             com_target_x: float) -> np.ndarray:
        """The pose ``q`` of ``rooting`` one mink step from ``qpos`` towards the targets.

        ``targets`` are ``(node, goal (x, z))`` pairs; the COM is pulled towards
        ``(com_target_x, pivot_z - total_length)``; ``eq_active`` are the grips to keep.
        """
        mink = self._mink
        cfg = self.configuration
        cfg.model.eq_data[:] = self._physics_model.eq_data
        cfg.data.eq_active[:] = eq_active
        # a joint a hair past its range would make the ConfigurationLimit infeasible
        qpos = np.array(qpos, dtype=float)
        qpos[self._limited_adr] = np.clip(qpos[self._limited_adr], self._limited_range[:, 0],
                                          self._limited_range[:, 1])
        cfg.update(qpos)
        tasks = [self.grip_task, self.com_task] if self.options.com_cost else [self.grip_task]
        for node, goal in targets:
            task = self.frame_tasks[node]
            xz = (float(goal[0]), float(goal[1]))
            if self._targets.get(node) != xz:  # a goal stays put for a move: its SE3 is built once
                task.set_target(mink.SE3.from_translation(np.array([goal[0], AGENT_Y, goal[1]])))
                self._targets[node] = xz
            tasks.append(task)
        pivot_z = float(cfg.data.site_xpos[self.scene.node_site[rooting.pivot], 2])
        self.com_task.set_target(np.array([com_target_x, AGENT_Y, pivot_z - self.scene.agent.total_length]))
        try:
            v = mink.solve_ik(cfg, tasks, self.dt, "daqp", damping=self.options.damping, limits=self.limits,
                              safety_break=False)
        except mink.exceptions.NoSolutionFound:
            self.failures += 1
            v = np.zeros(cfg.model.nv)
        return self.scene.joint_map(rooting).q(cfg.integrate(v, self.dt))


class Servo:
    """The reference pose ``q_ref`` and the position servo that tracks it (module docstring).

    The controllers move ``q_ref``; :meth:`track` adds the integral term ``b <- clip(b +
    k_i (q_ref - q), +-max_bias)`` and gives ``q_cmd = clamp(q_ref + b)``; :meth:`ctrl` turns
    it into actuator targets, a free hand keeping the wrist angle it let go with
    (:meth:`Scene.ctrl_for` would straighten it, a whole-forcerange kick on the nearly
    massless hand at every release). :meth:`local_step` is the mink local phase started from
    the reference. Used by :class:`PhysicsBody` and the suite's scripted policy alike.
    """

    def __init__(self, scene: Scene, options: PhysicsOptions, local: MinkLocalPhase | None = None):
        self.scene = scene
        self.options = options
        self.local = local
        m = scene.model
        self._wrist = {e: (m.actuator(mj_name("wrist", e)).id, int(m.jnt_qposadr[m.joint(mj_name("wrist", e)).id]))
                       for e in scene.effectors}
        self.rooting: Rooting | None = None
        self.q_ref: np.ndarray | None = None
        """The reference pose the controllers move (the rooting's coordinates)."""
        self.bias: np.ndarray | None = None
        """The integral correction: actuator targets are ``clamp(q_ref + bias)``."""
        self.q_cmd: np.ndarray | None = None
        self.free_wrist: dict[str, float] = {}
        """Wrist angle each free hand holds (the angle it let go with)."""
        self.last_dq: np.ndarray | None = None
        """The reference's last step (its rate times the tick), for the acceleration limit."""
        self.hanging = False
        """Holding wrists only follow (damp), as on a pin: :meth:`PhysicsBody.let_hang`."""

    def reset(self, rooting: Rooting, q_ref: np.ndarray, data: mujoco.MjData, grips: dict[str, str]) -> None:
        """Start from the reference ``q_ref`` with no integral term; free hands keep their wrists."""
        self.rooting = rooting
        self.q_ref = np.asarray(q_ref, dtype=float).copy()
        self.bias = np.zeros_like(self.q_ref)
        self.q_cmd = self.q_ref.copy()
        self.last_dq = np.zeros_like(self.q_ref)
        self.free_wrist = {e: float(data.qpos[adr]) for e, (_, adr) in self._wrist.items() if e not in grips}

    def move(self, dq: np.ndarray, max_change: float | None = None) -> None:
        """``q_ref <- clamp(q_ref + dq)``; ``max_change`` bounds how much the step may differ
        from the last one (an acceleration limit of ``max_change / tick^2``). A hanging body's
        angle is gravity's (:meth:`PhysicsBody.let_hang`): there only its shape is limited, the
        joints relative to the pivot's chain, whose turn is left as the controller asks (clipped
        per joint, a turn would bend the body's junctions)."""
        if max_change is not None:
            turn = np.zeros_like(dq)
            if self.hanging:
                first = self.rooting.first_joint
                turn = first * dq[first][0]
                last = self.last_dq - first * self.last_dq[first][0]
            else:
                last = self.last_dq
            dq = turn + np.clip(dq - turn, last - max_change, last + max_change)
        before = self.q_ref
        self.q_ref = self.rooting.clamp(self.q_ref + dq)
        self.last_dq = self.q_ref - before

    def track(self, q_actual: np.ndarray) -> np.ndarray:
        """One integral step towards ``q_ref`` from the actual pose; the command ``q_cmd``."""
        o = self.options
        self.bias = np.clip(self.bias + o.integral_gain * (self.q_ref - q_actual), -o.max_bias, o.max_bias)
        self.q_cmd = self.rooting.clamp(self.q_ref + self.bias)
        return self.q_cmd

    def ctrl(self, data: mujoco.MjData) -> np.ndarray:
        """Actuator targets ``(nu,)`` of ``q_cmd``."""
        ctrl = self.scene.ctrl_for(data, self.rooting, self.q_cmd)
        for e, angle in self.free_wrist.items():
            ctrl[self._wrist[e][0]] = angle
        if self.scene.options.grip == "pin" or self.hanging:
            # a pinned hand turns freely on its hold: its wrist only follows (a target away from
            # the current angle would spin the hand and kick the body with the reaction); a
            # hanging body's holding wrists only damp (kv): the body's angle is gravity's
            for e in self.scene.active_grips(data):
                actuator, adr = self._wrist[e]
                ctrl[actuator] = data.qpos[adr]
        return ctrl

    def wrist(self, effector: str) -> tuple[int, int]:
        """``(actuator, qpos address)`` of ``effector``'s wrist."""
        return self._wrist[effector]

    def wrist_drive(self, rooting: Rooting) -> tuple[int, int, int, float]:
        """``(actuator, qpos address, dof address, sign)`` of the pivot's wrist in ``rooting``:
        ``sign`` is how the pivot chain's absolute angle turns per radian of the wrist while the
        hand holds still: the model's root hand is the wrist's parent, so it is the wrist's
        coefficient in that angle (+-1); any other hand is the wrist's child (hand angle = link angle
        + wrist, the wrist absent from the link's angle), so it is -1."""
        actuator, adr = self._wrist[rooting.pivot]
        m = self.scene.model
        dof = int(m.jnt_dofadr[m.actuator_trnid[actuator, 0]])
        row = self.scene.joint_map(rooting).q_of_qpos[int(np.flatnonzero(rooting.first_joint)[0])]
        return actuator, adr, dof, float(np.sign(row[adr])) if row[adr] else -1.0

    def grab(self, effector: str) -> None:
        """``effector`` grips: its wrist follows the grip again."""
        self.free_wrist.pop(effector, None)

    def release(self, effector: str, data: mujoco.MjData) -> None:
        """``effector`` lets go: its wrist holds the angle it has now."""
        self.free_wrist[effector] = float(data.qpos[self._wrist[effector][1]])

    def switch(self, rooting: Rooting, q_actual: np.ndarray) -> None:
        """Convert reference and command to the new pivot's ``rooting`` (the pivot switch).

        The switch may shift absolute angles by 2 pi (report 3.7): both take the branch of
        the actual pose ``q_actual`` (in ``rooting``), or the pivot wrist's target would be a
        whole turn away; the integral term is what keeps the actuator targets from jumping.
        """
        first = rooting.first_joint

        def switched(x: np.ndarray) -> np.ndarray:
            y, _ = self.rooting.convert(x, np.zeros(2), rooting)
            y[first] = nearest_branch(y[first], q_actual[first])
            return y

        moved = switched(self.q_ref + self.last_dq)
        self.q_ref, self.q_cmd = switched(self.q_ref), switched(self.q_cmd)
        self.bias = self.q_cmd - self.q_ref
        self.last_dq = wrap(moved - self.q_ref)  # the reference's rate in the new rooting (affine map)
        self.rooting = rooting

    def local_step(self, data: mujoco.MjData, pivot: np.ndarray, targets: list[tuple[str, np.ndarray]],
                   com_target_x: float) -> np.ndarray:
        """The mink step's ``dq_local`` of the reference placed at ``pivot`` with the actual hand angles.

        The mink step starts from qpos (the scene's joint map) and ends in qpos mapped back:
        the round trip may land on another 2 pi branch of the absolute angles; a step is small.
        """
        r = self.rooting
        qpos = self.scene.joint_map(r).qpos(r, self.q_ref, pivot, self.scene.hand_angles(data.qpos))
        dq = self.local.step(qpos, data.eq_active, r, targets, com_target_x) - self.q_ref
        dq[r.first_joint] = wrap(dq[r.first_joint])
        return dq


@dataclass
class PhysicsMetrics:
    """What the summary reports about the physics of a run."""

    falls: int = 0
    peak_force: float = 0.0
    peak_force_ratio: float = 0.0
    saturated_ticks: int = 0
    max_tracking_error: float = 0.0
    joint_limit_violations: int = 0
    diverged: bool = False
    divergence: str = ""
    fell: bool = False


class PhysicsBody:
    """The state of a climb in MuJoCo: a scene, its MjData, the commanded pose and metrics."""

    name = "physics"

    def __init__(self, agent: Agent, route: Route, scene_options: SceneOptions | None = None,
                 options: PhysicsOptions | None = None, seed: int = 0):
        self.agent = agent
        self.route = route
        self.options = options or PhysicsOptions()
        self.scene = build_scene(agent, route, scene_options)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        timestep = self.model.opt.timestep
        self.substeps = max(1, round(agent.control_dt / timestep))
        if abs(self.substeps * timestep - agent.control_dt) > 1e-9:
            raise field_error(PlannerError, agent.name, "control_dt", agent.control_dt,
                              f"must be a whole multiple of the physics timestep {timestep}")
        self.local = MinkLocalPhase(self.scene, self.options)
        self.servo = Servo(self.scene, self.options, self.local)
        self.metrics = PhysicsMetrics()
        self.monitor = self.scene.grip_monitor()
        """The grips' loads, peaks and breaks (a new one at every :meth:`reset`)."""
        self.rooting: Rooting | None = None
        self._actual: tuple[np.ndarray, np.ndarray] | None = None
        self.ticks = 0
        self._rootings = Rootings(agent)
        self._forcerange = np.abs(self.model.actuator_forcerange).max(axis=1)
        self._inv_forcerange = 1.0 / self._forcerange
        self._limited = self.model.jnt_limited.astype(bool) & (self.model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        self._limited_adr = self.model.jnt_qposadr[self._limited]
        self._limited_range = self.model.jnt_range[self._limited]
        self._seed = seed
        self._ramp = (np.arange(1, self.substeps + 1) / self.substeps)[:, None]
        """The share of the tick's target change at each physics step (the limited grips' ramp)."""
        self._weight = body_weight(agent)
        self._pivot_torque: float | None = None
        self._catch: tuple[str, str, float] | None = None
        self._velocity = np.zeros(6)
        self.stop_reason = ""
        """Why realise returned False: "diverged" or "fell" ("" while the run goes on)."""

    # --- set-up ------------------------------------------------------------------------------

    def rooting_at(self, pivot: str) -> Rooting:
        return self._rootings[pivot]

    def reset(self, pivot: str, q: np.ndarray, grips: dict[str, str]) -> None:
        """Place the pose ``q`` of ``pivot``'s rooting with the pivot on its hold and grab ``grips``."""
        rooting = self.rooting_at(pivot)
        check_start(self.route, pivot, grips)
        mujoco.mj_resetData(self.model, self.data)
        self.scene.release_all(self.data, self.model)
        self.monitor = self.scene.grip_monitor()
        self.stepper = PhysicsStep(self.scene, self.model, self.data, monitor=self.monitor,
                                   motor_noise=self.options.motor_noise, rng=np.random.default_rng(self._seed),
                                   effort=True,
                                   on_break=self._broke)
        self._letting_go: str | None = None
        self._balance = 0
        self.stop_reason = ""
        self.scene.set_pose(self.data, rooting, np.asarray(q, dtype=float), self.scene.hold_position(grips[pivot]))
        mujoco.mj_forward(self.model, self.data)
        self._grabbed_at = {}
        self._held: dict[str, str] = {}
        self._events: list[Event] = []
        self._fallen = False
        for effector, hold in grips.items():
            self._take(effector, hold)
        self.rooting = rooting
        self._actual = None
        # the reference on the actual pose's 2 pi branch: the qpos map may land a whole turn away
        # (e.g. when the pivot is not the model's root), which would wind up the servo's integral
        q_actual, _ = self.actual_pose()
        q_ref = np.asarray(q, dtype=float).copy()
        first = rooting.first_joint
        q_ref[first] = nearest_branch(q_ref[first], q_actual[first])
        self.servo.reset(rooting, q_ref, self.data, grips)
        self.data.ctrl[:] = self.servo.ctrl(self.data)
        mujoco.mj_forward(self.model, self.data)
        self.metrics = PhysicsMetrics()
        self.ticks = 0

    # --- state ---------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reference_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The reference ``(q_ref, pivot)``: what the controllers act on (module docstring);
        :meth:`actual_pose` is the body's."""
        return self.servo.q_ref.copy(), self.effector_position(self.rooting.pivot)

    def actual_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The body's actual ``(q, pivot)`` in the current rooting (cached per tick)."""
        if self._actual is None:
            self._actual = self._pose_in(self.rooting)
        return self._actual

    def _pose_in(self, rooting: Rooting) -> tuple[np.ndarray, np.ndarray]:
        # Scene.pose, from its affine map and the pivot's site (kinematics are kept current)
        return self.scene.joint_map(rooting).q(self.data.qpos), self.effector_position(rooting.pivot)

    def effector_position(self, node: str) -> np.ndarray:
        return self.scene.effector_position(self.data, node)

    def com(self) -> np.ndarray:
        return self.scene.com(self.data)

    def grips(self) -> dict[str, str]:
        return self.scene.active_grips(self.data)

    # --- the loop ------------------------------------------------------------------------------

    def local_step(self, targets: list[tuple[str, np.ndarray]], com_target_x: float,
                   relaxing: bool = False) -> np.ndarray:
        """The local phase's displacement ``dq_local`` of the reference pose (see MinkLocalPhase).

        mink starts from the reference placed at the actual pivot with the actual hand
        angles, and keeps the active grips. While ``relaxing`` (``relax-gd``'s ticks after a
        switch) the targets are dropped: only the COM task acts, the relaxation of the
        report's 3.1 in mink's terms.
        """
        if relaxing:
            targets = []
        return self.servo.local_step(self.data, self.effector_position(self.rooting.pivot), targets, com_target_x)

    def apply(self, reference: Reference) -> bool:
        """Play one control tick of ``reference``: a :class:`JointStep` through the servo
        (:meth:`_step_reference`), an :class:`ActuatorPlan` as it is (:meth:`_drive`)."""
        if isinstance(reference, JointStep):
            return self._step_reference(reference.dq)
        if isinstance(reference, ActuatorPlan):
            return self._drive(reference.ctrl, reference.reference)
        raise field_error(PlannerError, self.name, "reference", type(reference).__name__,
                          "the physics body plays joint steps and actuator plans")

    def _step_reference(self, dq: np.ndarray) -> bool:
        """Move the reference by ``dq``, servo the body to it for one control tick.

        While an old hold is still held after a grab (limited grips: :attr:`PhysicsOptions.balance_ticks`)
        the planner's step is replaced by a mink step that only moves the COM over the new pivot.
        False once the run cannot go on (:attr:`stop_reason`).
        """
        if self.metrics.diverged or self.metrics.fell:
            return False
        if self._letting_go is not None:
            dq = self._balance_step()
        servo, o = self.servo, self.options
        smooth = o.smooth and self.scene.grip_limits is not None
        servo.move(np.asarray(dq, dtype=float), o.max_acceleration * self.agent.control_dt ** 2 if smooth else None)
        servo.track(self.actual_pose()[0])
        before = self.data.ctrl.copy()
        after = servo.ctrl(self.data)
        torque, self._pivot_torque = self._pivot_torque, None
        pivot_wrist = self.servo.wrist(self.rooting.pivot)[0]
        drive = None if torque is None else self.servo.wrist_drive(self.rooting)  # (the tick's pivot)
        # the wrist's torque ramps over the tick from what it puts on the body now, as the targets
        # do: stepped at its start, the hold of a body 0.28 m off the new hold (4.6 N m, at a
        # release under a 30 N m grip) put 27 N on a 24.3 N hold for a step
        start = None if drive is None else drive[3] * float(self.data.actuator_force[drive[0]])
        if torque is None and self._catch is None:  # nothing happens between the physics steps: one call
            self.stepper.run(self.substeps, before + (after - before) * self._ramp if smooth
                             else np.broadcast_to(after, (self.substeps, len(after))))
        else:
            torque = self._torque_or_catch(before, after, torque, drive, start, smooth)
        self._catch = None
        if torque is not None:
            # the next tick's ramp starts from a damping target again, the wrist's angle now: the
            # tick-start angle is a spring's worth behind a turning wrist (a 7 N m step on the
            # closed chain of a transfer under a 30 N m grip, 29.7 N on a 24.3 N hold)
            self.data.ctrl[pivot_wrist] = servo.ctrl(self.data)[pivot_wrist]
        # mj_step leaves positions of the state before its last step: bring sites and COM up to date
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        self._actual = None
        self.ticks += 1
        return self._check()

    def _torque_or_catch(self, before: np.ndarray, after: np.ndarray, torque: float | None,
                         drive: tuple[int, int, int, float] | None, start: float | None,
                         smooth: bool) -> float | None:
        """A tick whose physics steps are interleaved with the pivot wrist's torque or a catch; the
        torque still driven at its end (None once a catch has ended the pump)."""
        for k in range(1, self.substeps + 1):
            # limited grips: the targets ramp over the tick instead of stepping at its start (a
            # 0.04 rad step is a 16 N m torque step, ~10 body weights on the hold for a few ms)
            self.data.ctrl[:] = before + (after - before) * (k / self.substeps) if smooth else after
            if torque is not None:
                self._torque_wrist(drive, start + (torque - start) * (k / self.substeps) if smooth else torque)
            self.stepper.run(1)
            if self._catch is not None:
                for actuator, adr in self._caught():
                    # the pivot has let go (its pump ends with it): for the rest of the tick both
                    # wrists hold the angles they have (the old pivot's is free, the new one damps)
                    torque = None
                    before[actuator] = after[actuator] = self.data.qpos[adr]
        return torque

    def _drive(self, ctrl: np.ndarray, reference: np.ndarray) -> bool:
        """One control tick of actuator targets planned per physics step, ``ctrl`` (substeps, nu),
        e.g. by the model-predictive climber, instead of the servo's; ``reference`` (the current
        rooting's q) is the pose the plan expects at the tick's end, what :meth:`reference_pose`
        reports and the tracking error is measured against. False once the run cannot go on."""
        if self.metrics.diverged or self.metrics.fell:
            return False
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (self.substeps, self.model.nu):
            raise PlannerError(f"drive: ctrl of shape {ctrl.shape}, not ({self.substeps}, {self.model.nu})")
        self.servo.q_ref = np.asarray(reference, dtype=float).copy()
        self.stepper.run(self.substeps, ctrl)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        self._actual = None
        self.ticks += 1
        return self._check()

    def effector_speed(self, effector: str) -> float:
        """The effector's speed now, m/s (velocities of the current state)."""
        m, d = self.model, self.data
        mujoco.mj_comVel(m, d)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self.scene.node_site[effector], self._velocity, 0)
        return float(np.linalg.norm(self._velocity[3:]))

    def _torque_wrist(self, drive: tuple[int, int, int, float], torque: float) -> None:
        """The pivot wrist's position target that makes its actuator's force ``torque`` on the body
        (``kp (ctrl - qpos) - kv qvel = s torque``, ``s`` the sign of the wrist in the pivot chain's
        absolute angle, ``drive`` = :meth:`Servo.wrist_drive`; the forcerange clips it as any force)."""
        actuator, adr, dof, sign = drive
        o = self.scene.options
        self.data.ctrl[actuator] = self.data.qpos[adr] + (sign * torque + o.kv * self.data.qvel[dof]) / o.kp

    def _caught(self) -> list[tuple[int, int]]:
        """The catch of :meth:`catch` at this physics step, if the hand is there and slow enough:
        the (actuator, qpos address) of the two wrists whose grips changed ([] if no catch)."""
        effector, hold, speed = self._catch
        m, d = self.model, self.data
        if not self.reached(effector, hold):  # (mj_step left the positions of the step before: a pre-filter)
            return []
        # the hand's speed now: mj_step's velocities are those of the state before the step, and near
        # the turning point the hand's speed changes by ~1 cm/s per step (a catch judged 0.6 cm/s on
        # them was 1.1 cm/s and put 25.7 N on a 24.3 N hold for a step)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self.scene.node_site[effector], self._velocity, 0)
        if float(np.linalg.norm(self._velocity[3:])) >= speed or not self.reached(effector, hold):
            return []
        self._take(effector, hold)
        pivot = self.rooting.pivot
        self._let_go(pivot)
        self._catch = None
        return [self.servo.wrist(pivot), self.servo.wrist(effector)]

    def _take(self, effector: str, hold: str) -> None:
        """``effector`` grips ``hold`` where it is now (the scene's constraint, the servo's wrist)."""
        self._events.append(Event("grasp", effector, hold, self.time))
        self._held[effector] = hold
        self.scene.grab(self.model, self.data, effector, hold)
        self._grabbed_at[effector] = self.effector_position(effector)
        self.servo.grab(effector)

    def _let_go(self, effector: str) -> None:
        """``effector`` lets go of its hold (the scene's constraint and moment limit, the servo's wrist)."""
        self._events.append(Event("release", effector, self._held.pop(effector, ""), self.time))
        self.scene.release(self.data, effector, self.model)
        self.servo.release(effector, self.data)

    def _broke(self, effector: str) -> None:
        """A grip broke and let go (:class:`PhysicsStep`): the servo's wrist holds its angle."""
        self._events.append(Event("break", effector, self._held.pop(effector, ""), self.time))
        self.servo.release(effector, self.data)
        if self._letting_go == effector:
            self._letting_go = None

    def _balance_step(self) -> np.ndarray:
        """Both holds held: let go of the old one once the COM is over the new pivot, else move it there."""
        pivot = self.effector_position(self.rooting.pivot)
        offset = abs(float(self.com()[0] - pivot[0]))
        limits = self.scene.grip_limits
        self._balance += 1
        if offset * self._weight <= 0.5 * limits.torque or self._balance > self.options.balance_ticks:
            effector, self._letting_go = self._letting_go, None
            self._let_go(effector)
            return np.zeros_like(self.servo.q_ref)
        return self.local_step([], float(pivot[0]))

    def _check(self) -> bool:
        d, o = self.data, self.options
        problem = divergence(d, o.max_speed)
        if problem:
            self.stop_reason = "diverged"
            self.metrics.diverged = True
            self.metrics.divergence = f"tick {self.ticks}: {problem}"
            return False
        mt = self.metrics
        if self.com()[1] < self.scene.floor_z:
            mt.fell = True
            self.stop_reason = "fell"
            return False
        force = np.abs(d.actuator_force)
        mt.peak_force = max(mt.peak_force, float(force.max()))
        ratio = float((force * self._inv_forcerange).max())
        mt.peak_force_ratio = max(mt.peak_force_ratio, ratio)
        mt.saturated_ticks += ratio > 0.999
        q, _ = self.actual_pose()
        mt.max_tracking_error = max(mt.max_tracking_error, float(np.abs(self.servo.q_ref - q).max()))
        mt.joint_limit_violations += beyond_limits(d.qpos[self._limited_adr], self._limited_range, o.limit_tolerance)
        grips = self.grips()
        dragged = slip([self.effector_position(e) for e in grips], [self._grabbed_at[e] for e in grips])
        off = fallen(len(grips), dragged, o.fall_distance)
        if off and not self._fallen:
            mt.falls += 1
            self._events.append(Event("fall", "", "", self.time))
        self._fallen = off
        if not grips and not self.scene.options.allow_falls:
            self.stop_reason = "diverged"
            mt.diverged = True  # the run cannot go on: the loop ends (reported like a divergence)
            mt.divergence = f"tick {self.ticks}: no hold is held and the scene does not allow falling"
            return False
        return True

    def stands(self) -> dict[str, str]:
        return {}

    def drain_events(self) -> list[Event]:
        events, self._events = self._events, []
        return events

    def view(self) -> mujoco.MjData:
        """The simulation's own MjData (kinematics are kept current after every tick)."""
        return self.data

    def falling(self) -> bool:
        """Off the wall (:func:`~stick_mj.world.rules.fallen`, counted in :attr:`metrics`), above the
        floor, not at rest, and still simulated."""
        mt = self.metrics
        return self._fallen and not (mt.fell or mt.diverged) and not at_rest(self.data.qvel)

    def idle(self) -> JointStep:
        return JointStep(np.zeros_like(self.servo.q_ref))

    def summary_fields(self) -> dict:
        """The physics fields of the run summary (see the module docstring, Metrics)."""
        mt = self.metrics
        out = {
            "joint_limit_violations": mt.joint_limit_violations,
            "falls": mt.falls,
            "peak_actuator_force": round(mt.peak_force, 6),
            "forcerange": float(self._forcerange.max()),
            "peak_force_ratio": round(mt.peak_force_ratio, 6),
            "saturated_ticks": mt.saturated_ticks,
            "max_tracking_error_rad": round(mt.max_tracking_error, 6),
            "mink_failures": self.local.failures,
            "physics_timestep_s": float(self.model.opt.timestep),
            "grip": self.scene.options.grip,
            **self.monitor.summary(),
            "effort_work_j": round(self.stepper.work, 6),
            "effort_torque_sq": round(self.stepper.torque_sq, 6),
            "motor_noise": self.options.motor_noise,
        }
        if mt.diverged:
            out["divergence"] = mt.divergence
        return out

    def let_hang(self) -> None:
        """From now on the holding wrists only damp: the body turns about its holds as gravity
        and the grip's moment let it (a position target on a wrist limited to ``grip_torque``
        saturates at a thousandth of a radian and pumps the swing like a relay)."""
        self.servo.hanging = True

    swings = True
    """A simulated body has dynamics: a hanging body can pump a swing (:meth:`wrist_torque`)."""

    def wrist_torque(self, torque: float) -> None:
        """For the next tick, the pivot's wrist turns the body about the pivot with ``torque`` (N m,
        positive counterclockwise: the absolute angles' direction) instead of damping; its actuator's
        forcerange bounds it (``grip_torque`` under a hand grip, so the hold's friction, which resists
        up to ``grip_torque``, keeps the hand from turning on it)."""
        self._pivot_torque = float(torque)

    def catch(self, effector: str, hold: str, speed: float) -> None:
        """During the next tick, at the first physics step where ``effector`` is within the reach
        tolerance of ``hold`` and slower than ``speed`` (m/s), grab ``hold`` and let go of the pivot
        (:meth:`grasp` then completes the switch): a swinging hand is that slow only within
        milliseconds of its turning point, which a control tick's grasp would miss by up to a tick."""
        self._catch = (effector, hold, float(speed))

    def reached(self, effector: str, hold: str) -> bool:
        """Whether ``effector`` is within the reach tolerance of ``hold`` (never while it still holds)."""
        if effector == self._letting_go:
            return False
        return within(self.effector_position(effector), self.scene.hold_position(hold), self.options.slack)

    def grasp(self, effector: str, hold: str, release: str | None, at_once: bool = False) -> None:
        """Grab ``hold`` with ``effector`` where the hand is now, then release ``release`` (under
        limited grips once the COM is over the new hold, :meth:`_balance_step`, unless ``at_once``).

        With ``release`` the current pivot, this is the pivot switch: ``effector`` becomes
        the pivot and the commanded pose is converted to its rooting.
        """
        mujoco.mj_kinematics(self.model, self.data)
        self._take(effector, hold)
        if release is not None and self.scene.grip_limits is not None and self.options.smooth \
                and self.options.balance_ticks and not at_once:
            self._letting_go, self._balance = release, 0  # let go once balanced (_balance_step)
        elif release is not None:
            self._let_go(release)
        if release == self.rooting.pivot:
            self._switch_to(effector)
        mujoco.mj_forward(self.model, self.data)
        self._actual = None

    def hand_over(self, effector: str) -> None:
        """The pivot lets go and ``effector``, which holds already, becomes the pivot (its grip as it
        is: a grasp would re-take the hold where the hand is now, and a loaded grip's anchor is
        where the hand was when it took the hold, the constraint's give apart)."""
        self._let_go(self.rooting.pivot)
        self._switch_to(effector)
        mujoco.mj_forward(self.model, self.data)
        self._actual = None

    def _switch_to(self, effector: str) -> None:
        """The pivot switch: ``effector`` becomes the pivot, the reference converted to its rooting."""
        new = self.rooting_at(effector)
        self.servo.switch(new, self._pose_in(new)[0])
        self.rooting = new
