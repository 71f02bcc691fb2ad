"""The MuJoCo scene of an agent on a route: its options, the compiled model and the names of its
parts, grabbing and letting go of holds, footholds, and the maps between the planner's ``(q,
pivot)`` and ``qpos``. A planar point ``(x, y)`` of the planner is the world point ``(x, AGENT_Y,
y)``. The spec itself is built by :mod:`stick_mj.simulation.scene_spec`; the geometry, kinematic
tree, grips, actuators and joint map, with the reasons for each default, are docs/scene.md's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from stick_mj.infra.exceptions import SceneError, field_error
from stick_mj.simulation.grip_monitor import GripMonitor
from stick_mj.world.agents import Agent
from stick_mj.world.grips import GRIPS, LIMITED_GRIPS, GripLimits, limit_problem, resolve_limits
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import nearest_branch

AGENT_Y = -0.06
"""World y of the agent's plane (in front of the wall face at y = 0), m."""

LINK_RADIUS = 0.015
HAND_RADIUS = 0.025
HOLD_RADIUS = 0.03
GRIP_TIMECONST = 0.005
"""Grip constraint time constant, s: stiffer than MuJoCo's 0.02 so a swinging body stays on
the hold (it must stay above 2 timesteps for stability)."""
GRIP_SOLIMP = [0.95, 0.99, 0.001, 0.5, 2.0]
GRIP_SOLIMP_FRICTION = [0.998, 0.998, 0.001, 0.5, 2.0]
"""Impedance of a ``hand`` grip's moment (its tendon's dry friction). MuJoCo's friction is soft:
below ``frictionloss`` it gives way at a rate proportional to the load, ``v ~ f R / b`` (``R``
the regulariser, ``(1 - d) / d`` times the hand's inverse inertia, the wrist's armature
mostly; ``b`` the time constant's damping). An impedance ``d`` near 1 and the grip's time constant
make that creep small, so a hand turns on its hold only when its moment is at the limit (the creep
with MuJoCo's defaults and with these: docs/physics.md, *Grips*)."""
FOOT_FRICTION = 1.0
"""Sliding friction of a foot on a hold (rubber on resin is about 1)."""
LEDGE_HALF_WIDTH = 0.04
LEDGE_HALF_HEIGHT = 0.008
FOOT_OFFSET = HOLD_RADIUS + HAND_RADIUS
"""A foot standing on a hold's ledge (its top at the peg's top) has its effector this far above
the hold's centre, m."""

ROOT_JOINTS = ("root/x", "root/z", "root/rot")
_KIND_WORDS = frozenset({"hand", "hold", "foothold", "grip", "wrist", "root", "limit"})
"""The first parts of the scene's MuJoCo names (``hand/E``, ``wrist/E``, ``grip/E/H``, ...)."""


def mj_part(name: str) -> str:
    """An agent's or route's name as one part of a MuJoCo name: ``%`` and ``/`` written as
    ``%25`` and ``%2F``, and a name that is one of the kind words (``hold``, ``wrist``, ...) its
    first letter as well. Parts decode back to their names and hold no ``/``, and a chain's
    part is never a kind word, so the scene's names (``kind/part/...``, ``chain/link{m}``,
    ``chain/q{m}``) cannot meet: a chain ``hold`` beside a hold ``link0``, or effectors ``a``
    and ``a/b`` with holds ``b/c`` and ``c``, made one name twice. Names without ``%`` or
    ``/`` that are not kind words are themselves."""
    text = name.replace("%", "%25").replace("/", "%2F")
    return f"%{ord(text[0]):02X}{text[1:]}" if text in _KIND_WORDS else text


def mj_name(kind: str, *names: str) -> str:
    """The MuJoCo name of ``kind``'s element of ``names`` (:func:`mj_part`): ``mj_name("grip",
    effector, hold)`` is ``grip/{effector}/{hold}`` for plain names."""
    return "/".join((kind, *map(mj_part, names)))


def link_name(chain: str, m: int) -> str:
    """Link ``m`` of ``chain``: its body and geom (``{chain}/link{m}`` for a plain name)."""
    return f"{mj_part(chain)}/link{m}"


def effector_point(agent: Agent, effector: str, hold_position: np.ndarray) -> np.ndarray:
    """Where ``effector`` goes on a hold whose centre is ``hold_position`` (m): a hand on the hold's
    centre, a foot standing on its ledge, :data:`FOOT_OFFSET` above it."""
    point = np.array(hold_position, dtype=float)
    if effector in agent.feet:
        point[1] += FOOT_OFFSET
    return point


@dataclass(frozen=True)
class SceneOptions:
    """Physics and look of a scene (units: N m/rad, N m s/rad, N m, s, kg m^2, pixels)."""

    grip: str = "weld"
    grip_torque: float | None = None
    """Largest moment a ``hand`` grip puts on the body, N m (None: the agent's human-derived default)."""
    grip_force: float | None = None
    """Largest sustained force of a ``pin`` or ``hand`` grip before it breaks, N (None: the default)."""
    kp: float = 400.0
    kv: float = 10.0
    forcerange: float = 30.0
    timestep: float = 0.002
    armature: float = 0.002
    allow_falls: bool = True
    """Whether the physics loop lets the agent fall when no hold is held (it stops otherwise)."""
    width: int = 1280
    height: int = 720

    def __post_init__(self) -> None:
        if self.grip not in GRIPS:
            raise field_error(SceneError, "scene options", "grip", self.grip, f"must be one of {', '.join(GRIPS)}")
        for name in ("kp", "kv", "forcerange", "timestep", "armature"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise field_error(SceneError, "scene options", name, value, "must be a positive finite number")
        for name in ("grip_torque", "grip_force"):
            value = getattr(self, name)
            problem = None if value is None else limit_problem(name, value)
            if problem:
                raise field_error(SceneError, "scene options", name, value, problem)
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise field_error(SceneError, "scene options", name, value, "must be a positive whole number")


class Scene:
    """A compiled scene with the maps between planner coordinates and MuJoCo state.

    Attributes: ``agent``, ``route``, ``options``, ``spec`` (the MjSpec), ``model``,
    ``canonical`` (the rooting at ``agent.root`` whose q the kinematic tree realises),
    ``effectors``, ``holds`` (ids in route order).
    """

    def __init__(self, agent: Agent, route: Route, options: SceneOptions, spec: mujoco.MjSpec,
                 hinges: list[tuple[str, int, int]]):
        self.agent = agent
        self.route = route
        self.options = options
        self.spec = spec
        self.model = spec.compile()
        self.canonical = Rooting(agent, agent.root)
        self.effectors = agent.effectors
        self.holds = tuple(route.holds)
        self._index_hinges(hinges)
        self._index_actuators(hinges)
        self._maps: dict[str, _RootingMap] = {}
        self._joint_maps: dict[str, JointMap] = {}
        self._index_grips()
        self.node_site = {node: self.model.site(mj_part(node)).id for node in agent.nodes}
        self.floor_z = float(min(z for _, z in route.holds.values()) - agent.total_length)
        """Height of the floor, m: one agent length below the lowest hold."""

    def _index_hinges(self, hinges: list[tuple[str, int, int]]) -> None:
        """The linear maps between qpos and ``u = [theta, phi, 0]`` (absolute link angles,
        hand angles, a constant 0): hinge values are ``u[plus] - u[minus]``; ``theta = A qpos``
        and ``phi = H qpos`` invert that."""
        m = self.model
        n, n_eff = self.canonical.n, len(self.effectors)
        zero = n + n_eff  # index of a constant 0 in u = [theta, phi, 0]
        qadr = np.array([m.jnt_qposadr[m.joint(name).id] for name, _, _ in hinges])
        self._hinge_qpos = qadr
        plus = np.array([p for _, p, _ in hinges])
        minus = np.array([q for _, _, q in hinges])
        self._root_xz = np.array([m.jnt_qposadr[m.joint(name).id] for name in ROOT_JOINTS[:2]])
        rows = np.zeros((n + n_eff + 1, m.nq))
        done = np.zeros(n + n_eff + 1, dtype=bool)
        done[zero] = True
        while not done.all():  # each u = u[minus] + hinge (or u[plus] - hinge): resolve in tree order
            for adr, a, b in zip(qadr, plus, minus, strict=True):
                if done[b] and not done[a]:
                    rows[a] = rows[b]
                    rows[a, adr] += 1.0
                    done[a] = True
                elif done[a] and not done[b]:
                    rows[b] = rows[a]
                    rows[b, adr] -= 1.0
                    done[b] = True
        self._theta_rows = rows[:n]
        self._phi_rows = rows[n:n + n_eff]
        difference = np.zeros((len(hinges), n + n_eff + 1))
        difference[np.arange(len(hinges)), plus] += 1.0
        difference[np.arange(len(hinges)), minus] -= 1.0
        self._hinge_theta, self._hinge_phi = difference[:, :n], difference[:, n:n + n_eff]
        self._theta_to_q = np.rint(np.linalg.inv(self.canonical.C))

    def _index_actuators(self, hinges: list[tuple[str, int, int]]) -> None:
        """Actuators: one per hinge but ``root/rot``, in hinge order."""
        m = self.model
        act_joint = [m.actuator_trnid[i, 0] for i in range(m.nu)]
        hinge_of_joint = {m.joint(name).id: k for k, (name, _, _) in enumerate(hinges)}
        act_hinge = np.array([hinge_of_joint[j] for j in act_joint])
        # actuator targets = (hinge values of [theta_target, phi_now])[act_hinge], as two products
        self._act_theta = self._hinge_theta[act_hinge]
        self._act_qpos = self._hinge_phi[act_hinge] @ self._phi_rows
        self._wrist_actuators = np.array([m.actuator(mj_name("wrist", e)).id for e in self.effectors])
        self._wrist_of = dict(zip(self.effectors, self._wrist_actuators.tolist(), strict=True))

    def _index_grips(self) -> None:
        """The grip constraints (declared effector-major, so ``eq_active`` reshapes to
        (effector, hold) in :meth:`ctrl_for`), the bodies they join and the grip limits."""
        m, options = self.model, self.options
        self._grip_ids = {
            (e, h): m.equality(mj_name("grip", e, h)).id for e in self.effectors for h in self.holds
        }
        if list(self._grip_ids.values()) != list(range(m.neq)):
            raise SceneError(f"{self.agent.name}: grip constraints are not in effector-major order")
        self._grips_of = {e: np.array([self._grip_ids[e, h] for h in self.holds]) for e in self.effectors}
        self._grip_pair = {i: pair for pair, i in self._grip_ids.items()}
        self._hand_body = {e: m.body(mj_name("hand", e)).id for e in self.effectors}
        self._hold_body = {h: m.body(mj_name("hold", h)).id for h in self.holds}
        self._foot_geom = {f: m.geom(mj_name("hand", f)).id for f in self.agent.feet}
        self._hold_geom = {h: m.geom(mj_name("foothold", h)).id for h in self.holds} if self.agent.feet else {}
        self.grip_limits: GripLimits | None = None
        """The limits of a ``pin`` or ``hand`` grip (None for ``weld``: unlimited)."""
        if options.grip in LIMITED_GRIPS:
            torque = 0.0 if options.grip == "pin" else options.grip_torque
            self.grip_limits = resolve_limits(self.agent, torque, options.grip_force)
        self._moment_tendon = {e: m.tendon(mj_name("grip", e) + "/moment").id for e in self.effectors} \
            if options.grip == "hand" else {}

    def grip_monitor(self, timestep: float | None = None) -> GripMonitor:
        """A :class:`~stick_mj.simulation.grip_monitor.GripMonitor` of this scene's grips, its breaking
        rule for physics steps of ``timestep`` s (None: the scene's)."""
        m = self.model
        eff_index = {e: k for k, e in enumerate(self.effectors)}
        of_eq = np.array([eff_index[self._grip_pair[i][0]] for i in range(m.neq)], dtype=np.int64)
        of_tendon = np.full(m.ntendon, -1, dtype=np.int64)
        for e, t in self._moment_tendon.items():
            of_tendon[t] = eff_index[e]
        return GripMonitor(self.effectors, effector_of_eq=of_eq, tendon_effector=of_tendon,
                           weld=self.options.grip == "weld", limits=self.grip_limits,
                           timestep=float(m.opt.timestep if timestep is None else timestep))

    # --- element look-ups ------------------------------------------------------------------

    def grip_id(self, effector: str, hold: str) -> int:
        """Index of the equality constraint by which ``effector`` grips ``hold``."""
        return self._grip_ids[effector, hold]

    def hold_position(self, hold: str) -> np.ndarray:
        """The hold's planar position ``(x, z)``, m."""
        return np.array(self.route.holds[hold], dtype=float)

    def effector_position(self, data: mujoco.MjData, effector: str) -> np.ndarray:
        """Planar position of an effector from ``site_xpos`` (valid after mj_kinematics), m."""
        return data.site_xpos[self.node_site[effector]][[0, 2]].copy()

    def com(self, data: mujoco.MjData) -> np.ndarray:
        """Planar whole-body COM ``subtree_com[1]`` (valid after mj_comPos / mj_forward), m."""
        return data.subtree_com[1][[0, 2]].copy()

    def to_xml(self) -> str:
        """The scene as an MJCF string, numbers at full precision so it reloads to the same model."""
        from stick_mj.simulation.scene_spec import full_precision_xml

        return full_precision_xml(self.spec, self.model)

    # --- grips -----------------------------------------------------------------------------

    def grab(self, model: mujoco.MjModel, data: mujoco.MjData, effector: str, hold: str) -> None:
        """Grip ``hold`` with ``effector`` where the hand is now, releasing its other grips.

        The constraint's relative pose is written into ``model.eq_data`` (it is per model,
        so simulations sharing a model must not grab the same pair at different poses).
        """
        i = self.grip_id(effector, hold)
        mujoco.mj_kinematics(model, data)  # poses of the current qpos (after mj_step they lag)
        hand, peg = self._hand_body[effector], self._hold_body[hold]
        x1, x2 = data.xpos[hand], data.xpos[peg]
        if self.options.grip == "weld":
            r1 = data.xmat[hand].reshape(3, 3)
            model.eq_data[i, 3:6] = r1.T @ (x2 - x1)  # hold origin in the hand frame
            conj = np.empty(4)
            mujoco.mju_negQuat(conj, data.xquat[hand])
            mujoco.mju_mulQuat(model.eq_data[i, 6:10], conj, data.xquat[peg])
        else:
            r2 = data.xmat[peg].reshape(3, 3)
            model.eq_data[i, 3:6] = r2.T @ (x1 - x2)  # effector point in the hold frame
        data.eq_active[self._grips_of[effector]] = 0
        data.eq_active[i] = 1
        if effector in self._moment_tendon:
            torque = self.grip_limits.torque
            model.tendon_frictionloss[self._moment_tendon[effector]] = torque
            model.actuator_forcerange[self._wrist_of[effector]] = [-torque, torque]

    def release(self, data: mujoco.MjData, effector: str, model: mujoco.MjModel | None = None) -> None:
        """Let go of whatever ``effector`` holds (``model``: the one whose moment tendon to free)."""
        data.eq_active[self._grips_of[effector]] = 0
        if effector in self._moment_tendon:
            model = model or self.model
            model.tendon_frictionloss[self._moment_tendon[effector]] = 0.0
            model.actuator_forcerange[self._wrist_of[effector]] = [-self.options.forcerange, self.options.forcerange]

    def release_all(self, data: mujoco.MjData, model: mujoco.MjModel | None = None) -> None:
        """Let go of every grip, and free every hand's moment tendon and wrist limit in ``model``
        (they live in the model, so a reset of the data alone keeps them)."""
        for effector in self.effectors:
            self.release(data, effector, model)

    def set_foothold(self, model: mujoco.MjModel, foot: str, hold: str, on: bool) -> None:
        """Let ``foot`` touch ``hold`` (or not): contact is on only for the holds a foot stands on
        or steps onto; elsewhere a foot passes holds out of the wall plane, as a climber's does."""
        bit = int(model.geom_contype[self._foot_geom[foot]])
        geom, body = self._hold_geom[hold], self._hold_body[hold]
        if on:  # the body's bits are the broadphase's (compiled as the OR of its geoms')
            model.geom_conaffinity[geom] |= bit
        else:
            model.geom_conaffinity[geom] &= ~bit
        model.body_conaffinity[body] = model.geom_conaffinity[geom]

    def clear_footholds(self, model: mujoco.MjModel) -> None:
        """No foot touches any hold (the model's contact bits, kept across data resets)."""
        for hold, geom in self._hold_geom.items():
            model.geom_conaffinity[geom] = 0
            model.body_conaffinity[self._hold_body[hold]] = 0

    def foot_force(self, model: mujoco.MjModel, data: mujoco.MjData, foot: str) -> float:
        """Total normal force of ``foot``'s contacts now, N."""
        geom = self._foot_geom[foot]
        total = 0.0
        wrench = np.zeros(6)
        for i in range(data.ncon):
            c = data.contact[i]
            if geom in (c.geom1, c.geom2):
                mujoco.mj_contactForce(model, data, i, wrench)
                total += float(wrench[0])
        return total

    def active_grips(self, data: mujoco.MjData) -> dict[str, str]:
        """``{effector: hold}`` for every active grip."""
        return dict(self._grip_pair[int(i)] for i in np.flatnonzero(data.eq_active))

    # --- joint mapping -----------------------------------------------------------------------

    def _affine(self, rooting: Rooting) -> _RootingMap:
        """The angle parts of ``rooting.convert`` to and from the canonical rooting, as affine maps.

        Pivot switching only re-indexes link angles, negates some and shifts them by multiples
        of pi, so ``theta_canonical = M q + b`` and ``q = N theta_canonical + c`` exactly; the
        maps are read off :meth:`Rooting.convert` itself (at 0 and the unit vectors) and cached.
        """
        cached = self._maps.get(rooting.pivot)
        if cached is not None:
            return cached
        n, zero2 = rooting.n, np.zeros(2)
        to_canonical = lambda q: self.canonical.link_angles(rooting.convert(q, zero2, self.canonical)[0])  # noqa: E731
        from_canonical = lambda theta: self.canonical.convert(theta @ self._theta_to_q.T, zero2, rooting)[0]  # noqa: E731
        b, c = to_canonical(np.zeros(n)), from_canonical(np.zeros(n))
        eye = np.eye(n)
        m = np.rint(np.stack([to_canonical(eye[j]) - b for j in range(n)], axis=1))
        k = np.rint(np.stack([from_canonical(eye[j]) - c for j in range(n)], axis=1))
        result = _RootingMap(m, b, k, c, rooting.vertex_of[self.canonical.pivot],
                             self.canonical.vertex_of[rooting.pivot])
        self._maps[rooting.pivot] = result
        return result

    def qpos_from(self, rooting: Rooting, q: np.ndarray, pivot: np.ndarray,
                  hand_angles: np.ndarray | None = None) -> np.ndarray:
        """qpos ``(..., nq)`` of the pose ``(q, pivot)`` of ``rooting``.

        ``hand_angles`` ``(..., n_effectors)`` are the hands' absolute angles in
        ``self.effectors`` order (default 0: every hand level).
        """
        q = np.asarray(q, dtype=float)
        affine = self._affine(rooting)
        theta = q @ affine.m.T + affine.b
        batch = theta.shape[:-1]
        phi = np.zeros((*batch, len(self.effectors))) if hand_angles is None else np.broadcast_to(
            np.asarray(hand_angles, dtype=float), (*batch, len(self.effectors)))
        qpos = np.zeros((*batch, self.model.nq))
        qpos[..., self._hinge_qpos] = theta @ self._hinge_theta.T + phi @ self._hinge_phi.T
        qpos[..., self._root_xz] = rooting.point(q, np.asarray(pivot, dtype=float), affine.root_vertex)
        return qpos

    def q_from(self, rooting: Rooting, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(q, pivot)`` of ``rooting`` for qpos ``(..., nq)``."""
        qpos = np.asarray(qpos, dtype=float)
        affine = self._affine(rooting)
        theta = qpos @ self._theta_rows.T
        pivot = self.canonical.point(theta @ self._theta_to_q.T, qpos[..., self._root_xz], affine.pivot_vertex)
        return theta @ affine.k.T + affine.c, pivot

    def joint_map(self, rooting: Rooting) -> JointMap:
        """The affine maps between ``rooting``'s ``(q, hand angles)`` and qpos (cached per pivot).

        :meth:`q_from` and :meth:`qpos_from` are affine in their arguments (the rooting map
        re-indexes, negates and shifts angles by multiples of pi); their matrices are read
        off the two methods at 0 and the unit vectors, so the maps give the same numbers.
        """
        cached = self._joint_maps.get(rooting.pivot)
        if cached is not None:
            return cached
        nq, n, k = self.model.nq, rooting.n, len(self.effectors)
        q_offset, _ = self.q_from(rooting, np.zeros(nq))
        q_of_qpos = np.stack([self.q_from(rooting, e)[0] - q_offset for e in np.eye(nq)], axis=1)
        qpos_offset = self.qpos_from(rooting, np.zeros(n), np.zeros(2), np.zeros(k))
        qpos_of_q = np.stack([self.qpos_from(rooting, e[:n], np.zeros(2), e[n:]) - qpos_offset
                              for e in np.eye(n + k)], axis=1)
        result = JointMap(q_of_qpos, q_offset, qpos_of_q, qpos_offset, self._root_xz,
                          rooting.vertex_of[self.agent.root])
        self._joint_maps[rooting.pivot] = result
        return result

    def hand_angles(self, qpos: np.ndarray) -> np.ndarray:
        """Absolute hand angles ``(..., n_effectors)`` in ``self.effectors`` order."""
        return np.asarray(qpos, dtype=float) @ self._phi_rows.T

    def set_pose(self, data: mujoco.MjData, rooting: Rooting, q: np.ndarray, pivot: np.ndarray,
                 hand_angles: dict[str, float] | None = None) -> None:
        """Write ``data.qpos`` for the pose ``(q, pivot)`` of ``rooting`` (call mj_forward after).

        Hands keep absolute angle 0 unless ``hand_angles`` gives one; qvel is untouched.
        """
        phi = None
        if hand_angles is not None:
            phi = np.array([hand_angles.get(e, 0.0) for e in self.effectors])
        data.qpos[:] = self.qpos_from(rooting, q, pivot, phi)

    def pose(self, data: mujoco.MjData, rooting: Rooting) -> tuple[np.ndarray, np.ndarray]:
        """``(q, pivot)`` of ``rooting`` for the current ``data.qpos``."""
        return self.q_from(rooting, data.qpos)

    def ctrl_for(self, data: mujoco.MjData, rooting: Rooting, q_target: np.ndarray) -> np.ndarray:
        """Actuator targets ``(nu,)`` that bring the links to the absolute angles of ``q_target``.

        Interior and junction hinges get the target's relative angles. A weld-holding hand's
        wrist gets the angle that puts its link at the target given the hand's current
        (welded) absolute angle; free wrists (and every wrist under a pin grip) target 0.
        """
        affine = self._affine(rooting)
        theta = np.asarray(q_target, dtype=float) @ affine.m.T + affine.b
        # a pivot switch (and convert's round trip) may shift absolute angles by 2 pi: take
        # each link's branch nearest its actual angle, or a hinge target is a whole turn away
        actual = self._theta_rows @ data.qpos
        theta = nearest_branch(theta, actual)
        ctrl = self._act_theta @ theta + self._act_qpos @ data.qpos
        free = np.ones(len(self.effectors), dtype=bool)
        if self.options.grip != "pin":  # grips are declared effector-major: one row per effector
            free = ~data.eq_active.reshape(len(self.effectors), len(self.holds)).any(axis=1)
        ctrl[self._wrist_actuators[free]] = 0.0
        return ctrl


@dataclass(frozen=True)
class JointMap:
    """One rooting's joint mapping as matrices (:meth:`Scene.joint_map`).

    ``q = q_of_qpos @ qpos + q_offset``; ``qpos = qpos_of_q @ [q, hand angles] + qpos_offset``
    for every joint but the planar root's slides (``root_xz``, zero there), which are the
    position of the rooting's vertex ``root_vertex`` (the canonical root), by forward kinematics.
    """

    q_of_qpos: np.ndarray
    q_offset: np.ndarray
    qpos_of_q: np.ndarray
    qpos_offset: np.ndarray
    root_xz: np.ndarray
    root_vertex: int

    def q(self, qpos: np.ndarray) -> np.ndarray:
        """The rooting's ``q`` of ``qpos``."""
        return self.q_of_qpos @ qpos + self.q_offset

    def qpos(self, rooting: Rooting, q: np.ndarray, pivot: np.ndarray, hand_angles: np.ndarray) -> np.ndarray:
        """qpos of the pose ``(q, pivot)`` with the hands at absolute ``hand_angles``."""
        qpos = self.qpos_of_q @ np.concatenate([q, hand_angles]) + self.qpos_offset
        qpos[self.root_xz] = rooting.point(q, pivot, self.root_vertex)
        return qpos


@dataclass(frozen=True)
class _RootingMap:
    """``theta_canonical = m q + b``, ``q = k theta_canonical + c``, and the vertices the pivots sit at."""

    m: np.ndarray
    b: np.ndarray
    k: np.ndarray
    c: np.ndarray
    root_vertex: int  # the canonical root's vertex in the rooting
    pivot_vertex: int  # the rooting's pivot in the canonical rooting


def build_scene(agent: Agent, route: Route, options: SceneOptions | None = None) -> Scene:
    """Build and compile the scene of ``agent`` on ``route`` (docs/scene.md)."""
    options = options or SceneOptions()
    route.check_agent(agent)
    if agent.root not in agent.effectors:
        raise field_error(SceneError, agent.name, "chains[0].start", agent.root,
                          "the root node must be an end effector (it carries the planar root)")
    from stick_mj.simulation import scene_spec  # it reads this module's geometry and options: one way at import

    spec = scene_spec.new_spec(agent, route, options)
    body = scene_spec.AgentBuilder(spec, agent, options)
    body.add_chains(body.add_root())
    scene_spec.add_wall_and_holds(spec, agent, route, options)
    scene_spec.add_grips(spec, agent, route=route, options=options, moment_joints=body.moment_joints,
                         angle_joints=body.angle_joints)
    return Scene(agent, route, options, spec, body.hinges)
