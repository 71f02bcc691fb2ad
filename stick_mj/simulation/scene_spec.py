"""Building a scene's MjSpec: the wall, holds and footholds, the floor, the agent's kinematic tree
with its hinges and actuators, grips and their moment tendons, cameras and materials; and the
scene written as MJCF at full precision. The structure and its reasons are docs/scene.md's;
:func:`stick_mj.simulation.scene.build_scene` compiles the spec into a :class:`~stick_mj.simulation.scene.Scene`.
"""

from __future__ import annotations

import math
from xml.etree import ElementTree

import mujoco
import numpy as np

from stick_mj.simulation.scene import (
    AGENT_Y,
    FOOT_FRICTION,
    GRIP_SOLIMP,
    GRIP_SOLIMP_FRICTION,
    GRIP_TIMECONST,
    HAND_RADIUS,
    HOLD_RADIUS,
    LEDGE_HALF_HEIGHT,
    LEDGE_HALF_WIDTH,
    LINK_RADIUS,
    SceneOptions,
    link_name,
    mj_name,
    mj_part,
)
from stick_mj.world.agents import Agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route


def new_spec(agent: Agent, route: Route, options: SceneOptions) -> mujoco.MjSpec:
    """An empty spec with the scene's compiler, integrator, offscreen size and materials."""
    spec = mujoco.MjSpec()
    spec.modelname = f"stick_mj_{agent.name}_{route.name}"
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = options.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = options.width
    spec.visual.global_.offheight = options.height
    spec.visual.quality.shadowsize = 0
    _add_assets(spec)
    return spec


class AgentBuilder:
    """Adds the agent's kinematic tree to a spec: hands, links, hinges and their actuators
    (docs/scene.md, *Structure*).

    Hinge values are differences ``u[plus] - u[minus]`` of ``u = [theta, phi, 0]``: the
    canonical absolute link angles, the hand angles and a constant 0.
    """

    def __init__(self, spec: mujoco.MjSpec, agent: Agent, options: SceneOptions):
        self.spec, self.agent, self.options = spec, agent, options
        self.canonical = Rooting(agent, agent.root)
        n = self.canonical.n
        self.phi_index = {e: n + k for k, e in enumerate(agent.effectors)}
        self.zero = n + len(agent.effectors)
        self.hinges: list[tuple[str, int, int]] = []  # (joint name, plus, minus) with value u[plus] - u[minus]
        # every hinge turns about (0, -1, 0), so a body's absolute angle is the sum of the hinges above it
        self.angle_joints: dict[str, list[str]] = {}
        self.moment_joints: dict[str, list[str]] = {}  # effector -> the hinges summing to its hand's absolute angle
        self.foot_bit = {foot: 2 << k for k, foot in enumerate(agent.feet)}  # a contype bit per foot

    def hinge(self, body: mujoco.MjsBody, name: str, *, plus: int, minus: int, lo: float, hi: float,
              actuated: bool = True) -> None:
        options = self.options
        # armature is a motor's rotor inertia: an unactuated hinge (the root hand on the wall) has none
        joint = body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0],
                               armature=options.armature if actuated else 0.0)
        if math.isfinite(lo) and math.isfinite(hi):
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.range = [lo, hi]
        self.hinges.append((name, plus, minus))
        if actuated:
            act = self.spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=options.kp, kv=options.kv)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-options.forcerange, options.forcerange]
            if math.isfinite(lo) and math.isfinite(hi):
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                act.ctrlrange = [lo, hi]
            else:
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    def hand(self, parent: mujoco.MjsBody, effector: str, pos: list[float]) -> mujoco.MjsBody:
        mass = self.agent.hand_mass
        body = parent.add_body(name=mj_name("hand", effector), pos=pos)
        body.explicitinertial = True
        body.mass = mass
        body.ipos = [0, 0, 0]
        body.inertia = [0.4 * mass * HAND_RADIUS**2] * 3
        # a foot stands on its holds by contact (Scene.set_foothold): its own contype bit, no affinity
        body.add_geom(name=mj_name("hand", effector), type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[HAND_RADIUS, 0, 0],
                      material="hand", contype=self.foot_bit.get(effector, 0), conaffinity=0,
                      friction=[FOOT_FRICTION, 0.005, 0.0001])
        body.add_site(name=mj_part(effector), size=[0.5 * HAND_RADIUS, 0, 0], rgba=[1, 0.9, 0.2, 1], group=3)
        return body

    def add_root(self) -> mujoco.MjsBody:
        """Body 1: the root hand on the planar root, with the tracking camera."""
        agent = self.agent
        root = self.hand(self.spec.worldbody, agent.root, [0, AGENT_Y, 0])
        for name, axis in (("root/x", [1, 0, 0]), ("root/z", [0, 0, 1])):
            root.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
        self.hinge(root, "root/rot", plus=self.phi_index[agent.root], minus=self.zero, lo=-math.inf, hi=math.inf,
                   actuated=False)
        self.angle_joints[root.name] = ["root/rot"]
        self.moment_joints[agent.root] = ["root/rot"]
        track = root.add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                                pos=[0.5 * agent.total_length, -3.0 * agent.total_length, 0.0],
                                quat=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0])
        track.fovy = 45.0
        return root

    def add_chains(self, root: mujoco.MjsBody) -> None:
        """Every chain's links in canonical order, a hand at each effector and a site at each junction."""
        agent, phi_index = self.agent, self.phi_index
        end_of: dict[str, tuple[mujoco.MjsBody, list[float], int]] = {agent.root: (root, [0, 0, 0], -1)}
        for oc in self.canonical.chains:
            chain = agent.chains[oc.agent_index]
            parent, pos, parent_link = end_of[oc.start]
            for m in range(chain.n):
                link = oc.dofs.start + m
                body = self.add_link(parent, chain.name, m=m, pos=pos, length=chain.lengths[m], mass=chain.masses[m])
                if m == 0 and parent_link < 0:  # first link on the root hand: the root wrist
                    joint = mj_name("wrist", agent.root)
                    self.hinge(body, joint, plus=link, minus=phi_index[agent.root], lo=-math.inf, hi=math.inf)
                elif m == 0:  # a junction: relative to the parent chain's last link
                    joint = f"{mj_part(chain.name)}/q0"
                    self.hinge(body, joint, plus=link, minus=parent_link, lo=-math.inf, hi=math.inf)
                else:
                    joint = f"{mj_part(chain.name)}/q{m}"
                    self.hinge(body, joint, plus=link, minus=link - 1, lo=chain.ranges[m][0], hi=chain.ranges[m][1])
                self.angle_joints[body.name] = self.angle_joints[parent.name] + [joint]
                body.add_geom(name=link_name(chain.name, m), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                              fromto=[0, 0, 0, chain.lengths[m], 0, 0], size=[LINK_RADIUS, 0, 0], material="link",
                              contype=0, conaffinity=0)
                parent, pos, parent_link = body, [chain.lengths[m], 0, 0], link
            end_of[oc.end] = (parent, pos, parent_link)
            if oc.end in phi_index:
                tip = self.hand(parent, oc.end, pos)
                self.hinge(tip, mj_name("wrist", oc.end), plus=phi_index[oc.end], minus=parent_link, lo=-math.inf,
                           hi=math.inf)
                self.moment_joints[oc.end] = self.angle_joints[parent.name] + [mj_name("wrist", oc.end)]
            else:
                parent.add_site(name=mj_part(oc.end), pos=pos, size=[0.5 * HAND_RADIUS, 0, 0], rgba=[1, 0.9, 0.2, 1],
                                group=3)

    @staticmethod
    def add_link(parent: mujoco.MjsBody, chain: str, *, m: int, pos: list[float], length: float,
                 mass: float) -> mujoco.MjsBody:
        """Link ``m`` of ``chain``: its frame at the start vertex, the rod's explicit inertial."""
        body = parent.add_body(name=link_name(chain, m), pos=pos)
        body.explicitinertial = True
        body.mass = mass
        body.ipos = [0.5 * length, 0, 0]
        rod = mass * (3 * LINK_RADIUS**2 + length**2) / 12
        body.inertia = [0.5 * mass * LINK_RADIUS**2, rod, rod]
        return body


def add_grips(spec: mujoco.MjSpec, agent: Agent, *, route: Route, options: SceneOptions,
               moment_joints: dict[str, list[str]], angle_joints: dict[str, list[str]]) -> None:
    """One inactive grip constraint per (effector, hold), effector-major; the agent's angle
    limits as limited tendons; for ``hand`` grips each hand's moment tendon (its absolute
    angle; frictionloss is set while it holds)."""
    for e in agent.effectors:
        for h in route.holds:
            eq = spec.add_equality(name=mj_name("grip", e, h), objtype=mujoco.mjtObj.mjOBJ_BODY,
                                   name1=mj_name("hand", e), name2=mj_name("hold", h), active=False,
                                   solref=[GRIP_TIMECONST, 1.0], solimp=GRIP_SOLIMP)
            eq.type = mujoco.mjtEq.mjEQ_WELD if options.grip == "weld" else mujoco.mjtEq.mjEQ_CONNECT
            data = np.zeros(len(eq.data))
            data[10] = 1.0  # weld torquescale: full torque
            eq.data = data
    for limit in agent.angle_limits:  # theta_b - theta_a: the hinges above b minus those above a
        coefs: dict[str, float] = {}
        for side, sign in (("a", -1.0), ("b", 1.0)):
            chain, link = getattr(limit, side)
            for joint in angle_joints[link_name(chain, link)]:
                coefs[joint] = coefs.get(joint, 0.0) + sign
        tendon = spec.add_tendon(name=mj_name("limit", limit.name), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                                 range=[limit.lo, limit.hi])
        for joint, coef in coefs.items():
            if coef:
                tendon.wrap_joint(joint, coef)
    if options.grip == "hand":
        for e in agent.effectors:  # frictionloss is set while the hand holds (Scene.grab)
            tendon = spec.add_tendon(name=mj_name("grip", e) + "/moment", frictionloss=0.0,
                                     solref_friction=[GRIP_TIMECONST, 1.0], solimp_friction=GRIP_SOLIMP_FRICTION)
            for joint in moment_joints[e]:
                tendon.wrap_joint(joint, 1.0)


# MJCF attributes rewritten at full precision: (tag, attribute) -> model field (by element name)
_EXACT = {
    "body": {"pos": "body_pos", "quat": "body_quat"},
    "inertial": {"pos": "body_ipos", "mass": "body_mass", "diaginertia": "body_inertia"},
    "joint": {"range": "jnt_range"},
    "geom": {"pos": "geom_pos", "quat": "geom_quat", "size": "geom_size"},
    "site": {"pos": "site_pos"},
    "camera": {"pos": "cam_pos", "quat": "cam_quat"},
    "general": {"ctrlrange": "actuator_ctrlrange", "forcerange": "actuator_forcerange",
                "gainprm": "actuator_gainprm", "biasprm": "actuator_biasprm"},
}
_LOOKUP = {"body": "body", "inertial": "body", "joint": "joint", "geom": "geom", "site": "site",
           "camera": "camera", "general": "actuator"}


def full_precision_xml(spec: mujoco.MjSpec, model: mujoco.MjModel) -> str:
    """``spec.to_xml()`` with the numbers that shape the model written at full precision.

    MuJoCo writes ``%g`` (6 significant digits), which would move e.g. the end of a 0.8/6 m
    link by 3e-7 m and a pi/2 limit by 4e-6 rad. Every attribute in ``_EXACT`` that the
    writer emitted is rewritten from the compiled model (same frames as the MJCF), so the
    file reloads to the same model.
    """
    root = ElementTree.fromstring(spec.to_xml())
    parent_of = {child: parent for parent in root.iter() for child in parent}
    for element in root.iter():
        fields = _EXACT.get(element.tag)
        if fields is None:
            continue
        named = parent_of[element] if element.tag == "inertial" else element
        name = named.get("name")
        if name is None:
            continue
        index = getattr(model, _LOOKUP[element.tag])(name).id
        for attribute, field in fields.items():
            if attribute in element.attrib:
                count = len(element.get(attribute).split())
                values = np.atleast_1d(getattr(model, field)[index])[:count]
                element.set(attribute, " ".join(repr(float(x)) for x in values))
    return ElementTree.tostring(root, encoding="unicode") + "\n"


def _add_assets(spec: mujoco.MjSpec) -> None:
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.55, 0.7, 0.85], rgb2=[0.1, 0.15, 0.25], width=256, height=256)
    spec.add_texture(name="wall", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.82, 0.78, 0.72], rgb2=[0.74, 0.70, 0.64], width=256, height=256)
    wall = spec.add_material(name="wall", texrepeat=[2, 2], texuniform=True, reflectance=0.0)
    wall.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "wall"
    spec.add_material(name="link", rgba=[0.2, 0.45, 0.8, 1], specular=0.3)
    spec.add_material(name="hand", rgba=[0.9, 0.5, 0.2, 1], specular=0.3)
    spec.add_material(name="hold", rgba=[0.25, 0.6, 0.3, 1], specular=0.2)


def _route_frame(agent: Agent, route: Route) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-size (planar x, z) of the holds' bounding box plus half the agent's length."""
    xz = np.array(list(route.holds.values()), dtype=float)
    margin = 0.5 * agent.total_length
    lo, hi = xz.min(axis=0) - margin, xz.max(axis=0) + margin
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def add_wall_and_holds(spec: mujoco.MjSpec, agent: Agent, route: Route, options: SceneOptions) -> None:
    centre, half = _route_frame(agent, route)
    world = spec.worldbody
    # a plane facing -y (its normal is local z, turned by +90 degrees about x) at y = 0
    world.add_geom(name="wall", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[centre[0], 0, centre[1]],
                   quat=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0],
                   size=[2 * half[0], 2 * half[1], 0.5], material="wall", contype=0, conaffinity=0)
    floor_z = min(z for _, z in route.holds.values()) - agent.total_length  # Scene.floor_z
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[centre[0], 0.5 * AGENT_Y, floor_z - 0.01],
                   size=[2 * half[0], -AGENT_Y, 0.01], rgba=[0.35, 0.3, 0.25, 1], contype=0, conaffinity=0)
    for h, (x, z) in route.holds.items():
        body = world.add_body(name=mj_name("hold", h), pos=[x, AGENT_Y, z])
        body.add_geom(name=mj_name("hold", h), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[0, -0.3 * HOLD_RADIUS, 0, 0, -AGENT_Y, 0], size=[HOLD_RADIUS, 0, 0],
                      material="hold", contype=0, conaffinity=0)
        body.add_site(name=mj_name("hold", h), size=[0.5 * HOLD_RADIUS, 0, 0], rgba=[0.2, 0.9, 0.3, 1], group=3)
        if agent.feet:  # a flat ledge on top of the peg to stand on (Scene.set_foothold switches its contacts)
            body.add_geom(name=mj_name("foothold", h), type=mujoco.mjtGeom.mjGEOM_BOX,
                          pos=[0, 0.5 * (-AGENT_Y - 0.3 * HOLD_RADIUS), HOLD_RADIUS - LEDGE_HALF_HEIGHT],
                          size=[LEDGE_HALF_WIDTH, 0.5 * (-AGENT_Y + 0.3 * HOLD_RADIUS), LEDGE_HALF_HEIGHT],
                          material="hold", contype=0, conaffinity=0)

    # the route camera frames every hold with margin, looking +y at the wall
    fovy = 45.0
    tan = math.tan(math.radians(fovy) / 2)
    distance = max(half[1] / tan, half[0] / (tan * options.width / options.height))
    cam = world.add_camera(name="route", pos=[centre[0], AGENT_Y - distance, centre[1]],
                           quat=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0])
    cam.fovy = fovy
    directional = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    world.add_light(name="key", type=directional, pos=[centre[0], -distance, centre[1] + distance],
                    dir=[0.2, 0.6, -0.6], diffuse=[0.7, 0.7, 0.7], specular=[0.2, 0.2, 0.2], castshadow=False)
    world.add_light(name="fill", type=directional, pos=[centre[0], -distance, centre[1]],
                    dir=[-0.3, 1, 0.2], diffuse=[0.3, 0.3, 0.3], specular=[0, 0, 0], castshadow=False)
