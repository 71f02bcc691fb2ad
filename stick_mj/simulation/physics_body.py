"""The physics body: a climbing figure with one pivot at a time in MuJoCo, under gravity.

:class:`PhysicsBody` is the :class:`~stick_mj.simulation.bodies.RootedBody` the route follower
and its descendants climb with in physics: it plays joint steps through the servo
(:mod:`stick_mj.simulation.servo`: reference pose, mink's local phase, actuator targets) or
actuator plans, advances the one physics step (:mod:`stick_mj.simulation.physics_step`: substeps,
grip loads and breaks, motor noise, effort), grasps and releases (the pivot switch done
physically), and applies the fall and divergence rules of :mod:`stick_mj.world.rules`. The control
tick, the grasp and the metrics are explained in docs/physics.md (the physics body).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.bodies import Rootings, check_start
from stick_mj.simulation.body import ActuatorPlan, Event, EventLog, JointStep, Reference
from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.simulation.servo import MinkLocalPhase, PhysicsOptions, Servo
from stick_mj.world.agents import Agent
from stick_mj.world.grips import body_weight
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import at_rest, beyond_limits, divergence, fallen, nearest_branch, slip, within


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


class PhysicsBody(EventLog):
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
        """The reference ``(q_ref, pivot)``: what the controllers act on (docs/physics.md, the control loop);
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
            return self._drive(reference.ctrl, reference.reference, grasp=reference.grasp)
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
        # do: a torque stepped at the tick's start is a force spike on the hold
        start = None if drive is None else drive[3] * float(self.data.actuator_force[drive[0]])
        if torque is None and self._catch is None:  # nothing happens between the physics steps: one call
            self.stepper.run(self.substeps, before + (after - before) * self._ramp if smooth
                             else np.broadcast_to(after, (self.substeps, len(after))))
        else:
            torque = self._torque_or_catch(before, after, torque=torque, drive=drive, start=start, smooth=smooth)
        self._catch = None
        if torque is not None:
            # the next tick's ramp starts from a damping target again, the wrist's angle now: the
            # tick-start angle is a spring's worth behind a turning wrist (a torque step on a closed
            # chain)
            self.data.ctrl[pivot_wrist] = servo.ctrl(self.data)[pivot_wrist]
        # mj_step leaves positions of the state before its last step: bring sites and COM up to date
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        self._actual = None
        self.ticks += 1
        return self._check()

    def _torque_or_catch(self, before: np.ndarray, after: np.ndarray, *, torque: float | None,
                         drive: tuple[int, int, int, float] | None, start: float | None,
                         smooth: bool) -> float | None:
        """A tick whose physics steps are interleaved with the pivot wrist's torque or a catch; the
        torque still driven at its end (None once a catch has ended the pump)."""
        for k in range(1, self.substeps + 1):
            # limited grips: the targets ramp over the tick instead of stepping at its start (a step
            # of the target is a torque step of kp times it, several body weights on the hold)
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

    def _drive(self, ctrl: np.ndarray, reference: np.ndarray, *, grasp: tuple[str, str, int] | None = None) -> bool:
        """One control tick of actuator targets planned per physics step, ``ctrl`` (substeps, nu),
        e.g. by the model-predictive climber, instead of the servo's; ``reference`` (the current
        rooting's q) is the pose the plan expects at the tick's end, what :meth:`reference_pose`
        reports and the tracking error is measured against; ``grasp`` (:class:`ActuatorPlan`) a
        grasp between two of the tick's physics steps, and a let-go of the pivot with it. False once
        the run cannot go on."""
        if self.metrics.diverged or self.metrics.fell:
            return False
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (self.substeps, self.model.nu):
            raise PlannerError(f"drive: ctrl of shape {ctrl.shape}, not ({self.substeps}, {self.model.nu})")
        self.servo.q_ref = np.asarray(reference, dtype=float).copy()
        if grasp is None:
            self.stepper.run(self.substeps, ctrl)
        else:
            effector, hold, j, release = grasp
            if not 0 <= j < self.substeps:
                raise PlannerError(f"drive: a grasp after {j} of the tick's {self.substeps} physics steps")
            if release not in (None, self.rooting.pivot):
                raise PlannerError(f"drive: a catch lets go of the pivot {self.rooting.pivot} or of nothing, "
                                   f"not {release}")
            if j:
                self.stepper.run(j, ctrl[:j])
            self.grasp(effector, hold, release=None)
            if release is not None:
                self.hand_over(effector)
            self.stepper.run(self.substeps - j, ctrl[j:])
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
        # the turning point the hand's speed changes by about the catch's threshold per step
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
        """The physics fields of the run summary (docs/physics.md, Summary)."""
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
