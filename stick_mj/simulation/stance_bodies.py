"""The stance climber's two bodies: a figure on several holds at once, kinematic or in MuJoCo.

Both are :class:`~stick_mj.simulation.body.Body` s that play :class:`~stick_mj.simulation.body.StancePose`
references (the canonical rooting's ``q`` and the root's position). :class:`KinematicStanceBody`
is its reference. :class:`PhysicsStanceBody` tracks it with position servos, the targets ramped
over each tick, plus a feed-forward ``tau / kp`` that carries the weight as the statics LP shares
it out; hands hold by grips of the scene's kind, feet stand on their holds' ledges by contact (the
foot pushes and rubs, never pulls), switched by :func:`foot_ledges`, the rule the suite's stance
tasks use too. The physics body applies the climbing rules of :mod:`stick_mj.world.rules`: a fall
(:func:`~stick_mj.world.rules.fallen`, the slip of each effector from where it was placed) or a
broken grip ends the climb on it, after which it is :class:`~stick_mj.simulation.body.Falls`: it
falls on under physics until it is at rest, below the floor or diverged
(:func:`~stick_mj.world.rules.divergence`), and a fall is counted once. docs/humanoid.md has the
servo's maths and figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.body import Event, EventLog, StancePose
from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import LEDGE_HALF_WIDTH, Scene, SceneOptions, build_scene, mj_name
from stick_mj.world.agents import Agent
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
    slip,
    within,
    wrap,
)
from stick_mj.world.stances import Stance, StancePoser

FOOTHOLD_DEPTH = 0.005
"""A moving foot's new hold's ledge comes on once the foot is over it no lower than this below
its stand point, m (a standing foot is pressed 3 mm into its ledge; a foot that sagged onto the
hold from the side would otherwise stay in it with its contact off)."""


def foot_ledges(foot: np.ndarray, point: np.ndarray, *, touching: bool, source_on: bool, target_on: bool
                ) -> tuple[bool, bool]:
    """The ledges of a moving foot at ``foot`` going to the stand point ``point``: ``(the old hold's
    ledge goes off, the new hold's comes on)``. The old one goes off once the foot touches nothing
    (it has lifted off it), the new one comes on once the foot is over it: within
    ``LEDGE_HALF_WIDTH`` of ``point`` across and no lower than :data:`FOOTHOLD_DEPTH` below it.
    One rule for the climber's own body and the suite's stance tasks (a sagging leg's foot is
    centimetres below its reference path, so the switch follows the foot, not the path)."""
    off = source_on and not touching
    on = not target_on and abs(foot[0] - point[0]) < LEDGE_HALF_WIDTH and foot[1] >= point[1] - FOOTHOLD_DEPTH
    return off, on


def foot_stands(scene: Scene, model: mujoco.MjModel, data: mujoco.MjData, foot: str, point: np.ndarray) -> bool:
    """Whether ``foot`` stands at ``point`` (its stand point on a hold): it touches a ledge and
    is within twice the reach tolerance of the point."""
    return scene.foot_force(model, data, foot) > 0.0 and within(scene.effector_position(data, foot), point, 2 * SLACK)


class Statics(Protocol):
    """What the physics body's feed-forward asks of the stance planner
    (:class:`~stick_mj.planning.stance_planner.StancePlanner`)."""

    def forces(self, com: np.ndarray, points: dict[str, np.ndarray], holds: dict[str, np.ndarray]
               ) -> tuple[float, dict[str, np.ndarray]] | None:
        """The largest hand-force share and each support's force on the body, None when no force
        distribution holds the body at ``com``."""


class _Supports(EventLog):
    """What both stance bodies keep of the effectors that hold: where each was placed, on which
    hold, and the events of placing and letting go."""

    agent: Agent
    placed: dict[str, np.ndarray]
    """Where each supporting effector was placed (the fall rule's slip is measured from it)."""
    on: dict[str, str]
    """The hold each supporting effector is on."""

    def _place(self, effector: str, hold: str) -> None:
        self.placed[effector] = self.effector_position(effector)
        self.on[effector] = hold
        self._events.append(Event("grasp", effector, hold, self.time))

    def _let_go(self, effector: str, hold: str) -> None:
        self.placed.pop(effector, None)
        if self.on.pop(effector, None) is not None:
            self._events.append(Event("release", effector, hold, self.time))

    def grips(self) -> dict[str, str]:
        return {e: h for e, h in self.on.items() if e not in self.agent.feet}

    def stands(self) -> dict[str, str]:
        return {e: h for e, h in self.on.items() if e in self.agent.feet}


class KinematicStanceBody(_Supports):
    """The reference pose is the body: effectors are exactly where the climber puts them."""

    name = "kinematic"

    def __init__(self, agent: Agent, route: Route, poser: StancePoser, *, scene_options: SceneOptions | None = None):
        self.agent, self.route, self.poser = agent, route, poser
        self.scene_options = scene_options
        self.q = np.zeros(poser.rooting.n)
        self.root = np.zeros(2)
        self.ticks = 0
        self.stop_reason = ""  # the kinematic body can always be driven
        self.placed: dict[str, np.ndarray] = {}
        self.on: dict[str, str] = {}
        self._events: list[Event] = []
        self.scene: Scene | None = None
        """The scene :meth:`view` writes the pose into (built on first use)."""
        self._view: mujoco.MjData | None = None

    def reset(self, q: np.ndarray, root: np.ndarray, stance: Stance, points: dict[str, np.ndarray]
              ) -> tuple[np.ndarray, np.ndarray]:
        """Put the body in the pose ``(q, root)`` on ``stance``; returns the pose the climb starts from."""
        self.q, self.root = np.asarray(q, dtype=float).copy(), np.asarray(root, dtype=float).copy()
        self.placed = {e: np.asarray(p, dtype=float).copy() for e, p in points.items()}
        self.on = dict(stance)
        self._events = [Event("grasp", e, h, 0.0) for e, h in stance.items()]
        self.ticks = 0
        return self.q.copy(), self.root.copy()

    @property
    def time(self) -> float:
        return self.ticks * self.agent.control_dt

    def apply(self, reference: StancePose) -> bool:
        if not isinstance(reference, StancePose):
            raise field_error(PlannerError, self.name, "reference", type(reference).__name__,
                              "the stance body plays stance poses only")
        self.q, self.root = np.asarray(reference.q, dtype=float).copy(), np.asarray(reference.root, dtype=float).copy()
        self.ticks += 1
        return True

    def effector_position(self, node: str) -> np.ndarray:
        return self.poser.point(self.q, self.root, node)

    def com(self) -> np.ndarray:
        return self.poser.com(self.q, self.root)

    def grab(self, hand: str, hold: str) -> None:
        self._place(hand, hold)

    def release(self, effector: str, hold: str) -> bool:
        """Let ``effector`` go of ``hold``; whether it has (a body may let go by its own rule)."""
        self._let_go(effector, hold)
        return True

    def move_foot(self, foot: str, source: str | None, target: str, point: np.ndarray) -> None:
        return None  # no contacts: nothing to switch

    def landed(self, foot: str, hold: str, point: np.ndarray) -> bool:
        if within(self.effector_position(foot), point, SLACK):
            self._place(foot, hold)
            return True
        return False

    def grip_share(self) -> float:
        """The largest grip force of a hand as a share of its limit (none here)."""
        return 0.0

    def summary_fields(self) -> dict:
        return {"joint_limit_violations": 0}

    def view(self) -> mujoco.MjData:
        """The pose written into a scene of its own (built on first use), for a video or a viewer."""
        if self._view is None:
            self.scene = build_scene(self.agent, self.route, self.scene_options)
            self._view = mujoco.MjData(self.scene.model)
        scene, data = self.scene, self._view
        data.qpos[:] = scene.qpos_from(scene.canonical, self.q, self.root)
        data.time = self.time
        mujoco.mj_kinematics(scene.model, data)
        mujoco.mj_comPos(scene.model, data)
        mujoco.mj_camlight(scene.model, data)  # cameras and lights follow the pose
        return data


@dataclass(frozen=True)
class StanceBodyOptions:
    """The physics stance body's rules and noise (m, rad/s or m/s, rad, N m)."""

    motor_noise: float = 0.0
    """Standard deviation of a Gaussian torque on every actuated joint at every physics step, N m."""
    max_speed: float = MAX_SPEED
    """Any ``|qvel|`` above this is divergence (:func:`~stick_mj.world.rules.divergence`)."""
    fall_distance: float = FALL_DISTANCE
    """An effector farther than this from where it was placed is off the wall, m
    (:func:`~stick_mj.world.rules.fallen`)."""
    limit_tolerance: float = LIMIT_TOLERANCE
    """A joint or tendon beyond its range by more than this is a joint-limit violation, rad or m."""

    def __post_init__(self) -> None:
        for name in ("motor_noise", "max_speed", "fall_distance", "limit_tolerance"):
            value = getattr(self, name)
            low_ok = value >= 0 if name == "motor_noise" else value > 0
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (low_ok and value < math.inf):
                raise field_error(PlannerError, "stance body options", name, value,
                                  "must be a finite number, > 0 (motor_noise >= 0)")


class PhysicsStanceBody(_Supports):
    """The figure in MuJoCo: position servos track the reference; hands grip, feet stand (module docstring)."""

    name = "physics"

    def __init__(self, agent: Agent, route: Route, poser: StancePoser, *, scene_options: SceneOptions | None = None,
                 options: StanceBodyOptions | None = None, seed: int = 0, scene: Scene | None = None,
                 data: mujoco.MjData | None = None):
        """``scene`` and ``data``: an existing simulation to act in (default: a new one of the route)."""
        self.agent, self.route, self.poser = agent, route, poser
        self.options = options or StanceBodyOptions()
        self.scene: Scene = scene or build_scene(agent, route, scene_options)
        self.model = self.scene.model
        self.data = data if data is not None else mujoco.MjData(self.model)
        self.substeps = max(1, round(agent.control_dt / self.model.opt.timestep))
        self.motor_noise = self.options.motor_noise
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
        self.statics: Statics | None = None
        """The planner whose statics LP shares the weight out (set by the climber)."""
        self.on: dict[str, str] = {}
        self._events: list[Event] = []
        self._reference: StancePose | None = None
        self._broken = ""  # the grip that broke during this tick
        self._fallen = False
        self._ended = ""  # diverged or below the floor: the body cannot be driven any more
        self.divergence = ""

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
        self._events = [Event("grasp", e, h, 0.0) for e, h in stance.items()]
        self._bias = np.zeros(len(q))
        # ankles stay stiff at the angle they start with: a foot that turned would roll on its hold
        ankles = [mj_name("wrist", foot) for foot in self.agent.feet]
        self._ankles = {m.actuator(w).id: float(d.qpos[m.jnt_qposadr[m.joint(w).id]]) for w in ankles}
        d.ctrl[:] = self._targets(q)
        mujoco.mj_forward(m, d)
        self.ticks = 0
        self._reference = StancePose(np.asarray(q, dtype=float).copy(), np.asarray(root, dtype=float).copy())
        return self._reference.q.copy(), self._reference.root.copy()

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

    def apply(self, reference: StancePose) -> bool:
        """One tick of physics towards ``reference`` (targets ramped from the last tick's); False when
        it ends the climb: a grip broke or the body fell this tick, or the body cannot be driven any
        more (diverged, below the floor). After the climb has ended the body plays on (the fall)."""
        if not isinstance(reference, StancePose):
            raise field_error(PlannerError, self.name, "reference", type(reference).__name__,
                              "the stance body plays stance poses only")
        if self._ended:
            return False
        before = self.data.ctrl.copy()
        after = self._tick_targets(before, self._targets(reference.q))
        self._stepper.run(self.substeps, before + (after - before) * self._ramp)
        self._reference = reference
        return self.observe(reference.q)

    def _tick_targets(self, before: np.ndarray, proposal: np.ndarray) -> np.ndarray:
        """The actuator targets this tick ramps to from ``before``, given the reference's own
        ``proposal`` (here the proposal itself; a planning body adds its plan)."""
        return proposal

    def _broke(self, effector: str) -> None:
        """``effector``'s grip broke and let go (:class:`PhysicsStep`)."""
        self.placed.pop(effector, None)
        self._events.append(Event("break", effector, self.on.pop(effector, ""), self.time))
        self._broken = self._broken or effector

    def observe(self, q: np.ndarray) -> bool:
        """After a tick's physics steps: the peaks, range violations and tracking error against
        the reference ``q``, the fall and divergence rules; whether the climb goes on (see :meth:`apply`)."""
        m, d, s = self.model, self.data, self.scene
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        self.ticks += 1
        for foot in self.agent.feet:
            self.peak_foot_force = max(self.peak_foot_force, s.foot_force(m, d, foot))
        tolerance = self.options.limit_tolerance
        bad = beyond_limits(d.qpos[self._limited_adr], self._limited_range, tolerance)
        if len(self._tendon_ids):
            bad |= beyond_limits(d.ten_length[self._tendon_ids], self._tendon_range, tolerance)
        self.violations += int(bad)
        force = np.abs(d.actuator_force)
        self.peak_force = max(self.peak_force, float(force.max()))
        self.saturated += bool((force >= 0.999 * self._forcerange).any())
        actual = s.joint_map(s.canonical).q(d.qpos)
        self.max_error = max(self.max_error, float(np.abs(wrap(q - actual)).max()))
        climbing, broken, self._broken = not self.stop_reason, self._broken, ""
        problem = divergence(d, self.options.max_speed)
        if problem:
            self.divergence = f"tick {self.ticks}: {problem}"
            self._ended = self.stop_reason = "diverged"
            return False
        below = self.com()[1] < s.floor_z
        if not self._fallen and (below or fallen(len(self.placed), slip(
                [self.effector_position(e) for e in self.placed], list(self.placed.values())),
                self.options.fall_distance)):
            self._fallen = True
            self.falls += 1
            self._events.append(Event("fall", "", "", self.time))
        if below:
            self._ended = self.stop_reason = "fell"
            return False
        if climbing and (self._fallen or broken):
            self.stop_reason = "fell" if self._fallen else f"grip broke: {broken}"
            return False
        return True

    def falling(self) -> bool:
        """A grip broke or the body is off the wall, it is above the floor, not diverged and not yet
        at rest (:func:`~stick_mj.world.rules.at_rest`): the rest of its stance may catch it or not."""
        broke = bool(self.monitor.breaks.any())
        return (broke or self._fallen) and not self._ended and not at_rest(self.data.qvel)

    def idle(self) -> StancePose:
        """The last reference played: the servos hold that pose."""
        return self._reference

    def grab(self, hand: str, hold: str) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        self.scene.grab(self.model, self.data, hand, hold)
        self._place(hand, hold)

    def release(self, effector: str, hold: str) -> bool:
        """A hand lets go of its grip; a foot stops carrying weight (its contact goes off once it
        has lifted: :meth:`move_foot`)."""
        if effector not in self.agent.feet:
            self.scene.release(self.data, effector, self.model)
        self._let_go(effector, hold)
        return True

    def _ledge(self, foot: str, hold: str, on: bool) -> None:
        self.scene.set_foothold(self.model, foot, hold, on)
        (self._ledges.add if on else self._ledges.discard)((foot, hold))

    def move_foot(self, foot: str, source: str | None, target: str, point: np.ndarray) -> None:
        """A moving foot's ledges, by :func:`foot_ledges` (the suite's rule too); a foot re-seated on
        the hold it stands on keeps that ledge (it lifts off it and comes back down onto it)."""
        if source == target:
            return
        off, on = foot_ledges(self.effector_position(foot), point,
                              touching=self.scene.foot_force(self.model, self.data, foot) > 0.0,
                              source_on=(foot, source) in self._ledges, target_on=(foot, target) in self._ledges)
        if off:
            self._ledge(foot, source, False)
        if on:
            self._ledge(foot, target, True)

    def landed(self, foot: str, hold: str, point: np.ndarray) -> bool:
        if (foot, hold) in self._ledges and foot_stands(self.scene, self.model, self.data, foot, point):
            for other in [h for f, h in self._ledges if f == foot and h != hold]:  # (the old one, if on)
                self._ledge(foot, other, False)
            self._place(foot, hold)
            return True
        return False

    def grip_share(self) -> float:
        """The largest grip force of a hand at the last step as a share of ``grip_force`` (0 under a weld)."""
        limits = self.scene.grip_limits
        return 0.0 if limits is None else float(self.monitor.force.max(initial=0.0)) / limits.force

    def view(self) -> mujoco.MjData:
        """The simulation's own MjData (kinematics are kept current after every tick)."""
        return self.data

    def summary_fields(self) -> dict:
        out = {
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
        if self.divergence:
            out["divergence"] = self.divergence
        return out
