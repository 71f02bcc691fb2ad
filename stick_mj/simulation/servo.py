"""The physics body's servo: the reference pose, mink's local phase and the actuator targets.

:class:`Servo` keeps the *reference* pose ``q_ref`` (what the controllers see and move) and turns it
into position-actuator targets with an integral term against the sag under gravity;
:class:`MinkLocalPhase` is the report's local phase as one differential-IK step of mink on the
scene's own model (frame, COM and grip tasks, joint and rate limits). The maths and the tick's
order are in docs/physics.md (the physics body); :class:`PhysicsOptions` are their parameters.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.scene import AGENT_Y, ROOT_JOINTS, Scene, mj_name, mj_part
from stick_mj.world.agents import Agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.rules import FALL_DISTANCE, LIMIT_TOLERANCE, MAX_SPEED, SLACK, nearest_branch, wrap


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
    """The reference pose ``q_ref`` and the position servo that tracks it (docs/physics.md, the control loop).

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
