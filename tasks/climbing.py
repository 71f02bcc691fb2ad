"""Climbing logic shared by every domain of the task suite (dm_control style).

An environment is a :class:`stick_mj.simulation.scene.Scene` wrapped in a dm_control
:class:`Physics` plus a :class:`Climb` task. Its parts:

- **Holds.** The scene is compiled once from a *template* route; each episode the task's
  ``layout`` (a callable of its ``random``) may move the hold bodies (``model.body_pos``), which is how
  ``reach`` and ``random_route`` draw a new layout from the task's seed every episode.
  Hold positions are therefore read from the simulation, never from the route file.
- **Initial pose.** Drawn from the task's ``random``: each chain's absolute first joint
  (seen from the start pivot) in ``HANG_CENTRE +- HANG_SPREAD`` (hanging below the hold),
  every other joint uniformly in the middle ``1 - 2 * RANGE_MARGIN`` of its range, hand
  angles in ``+-HAND_SPREAD``; redrawn (at most ``POSE_DRAWS`` times) while the free
  effector starts within ``MIN_START_DISTANCE`` of the goal. Under a limited grip (``pin``,
  ``hand``) each draw is turned rigidly about the start hold until its COM hangs below it
  (:func:`stick_mj.climbers.hanging.balanced`): such a grip holds no swing, and a body released out of
  balance broke it in 4 of 40 chain4 episodes held still. The start effectors then grab
  their start holds.
- **Grasping follows the physics rule**: after every control step, if the free effector
  (the first effector, in ``Scene.effectors`` order, with no active grip) is within
  ``SLACK`` of the current goal hold, it grabs it (weld at its current relative pose) and
  every other grip is released: the report's pivot switch, done physically. The agent
  therefore only outputs joint targets.
- **Matching hands** (report 3.8) is allowed the same way: while the goal is on the wrong
  side of the pivot (``side * (goal_x - pivot_x) < -SLACK``, ``side`` = +1 for the left
  hand, -1 for the right, :meth:`Physics.side`), a free effector within
  ``SLACK`` of the pivot's hold grabs it and the pivot lets go; the side flips, so the goal
  is then on the right side. This is what lets chain4, whose ``q_0`` sampling window
  keeps it from reaching across its pivot, follow the standard route.
- **Actions** are normalised to ``[-1, 1]`` per actuator. A position actuator with a finite
  ``ctrlrange`` (the joint's range) maps ``-1 .. 1`` linearly onto it. An unbounded joint
  (wrists, the neck of ``two_arm``) has no range to map onto: its target is the joint's
  current angle plus ``UNBOUNDED_SPAN * a``, a window of +-pi around where it is now, so
  the mapping stays valid however many turns the joint has made after pivot switches.
- **Reward**: with ``k`` holds of the ``n``-hold sequence reached and ``d`` the distance of
  the free effector to the next one, ``r = (k + tolerance(d, (0, SLACK), margin)) / n``
  (gaussian sigmoid, ``margin = REWARD_MARGIN * total length``): in ``[0, 1]``, rising
  with progress, ``1`` once the route is finished.
- **Termination**: finishing ends the episode with discount 1 (the finished state is
  treated as absorbing at the maximal reward, so bootstrapping from it is right; a
  discount of 0 would make finishing worth less than hovering next to the last hold);
  falling ends it with discount 0. The agent *falls* when no grip is active or a gripping
  hand has been dragged more than ``stick_mj.world.rules.FALL_DISTANCE`` from where it grabbed
  (the grip failed; :func:`stick_mj.world.rules.slip`, as in the physics backend).
- **Limited grips break** (``grip="pin"`` or ``"hand"``): after every physics step
  :attr:`Physics.grip_monitor` (a climb's :class:`~stick_mj.simulation.grip_monitor.GripMonitor`) reads each
  grip's constraint force; a grip above ``grip_force`` for longer than its break window lets
  go, and with no grip left the agent has fallen.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

import dm_env
import mujoco as mj
import numpy as np
from absl import logging
from dm_control import mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from stick_mj.climbers.hanging import balanced
from stick_mj.climbers.stance import StanceOptions, StancePlanner, foot_ledges, foot_stands, start_pose
from stick_mj.infra.exceptions import RouteError, field_error
from stick_mj.simulation.grip_monitor import GripMonitor
from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import AGENT_Y, Scene, SceneOptions, build_scene, effector_point, mj_name
from stick_mj.world.agents import Agent
from stick_mj.world.grips import default_limits
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import FALL_DISTANCE, SLACK, fallen, pivot_side, planar_slip, wrong_side
from stick_mj.world.stances import route_stances, stance_moves

UNBOUNDED_SPAN = math.pi
"""Half-width of the target window of an unbounded joint around its current angle, rad."""
REWARD_MARGIN = 0.5
"""Distance at which the reach term of the reward has dropped to 0.1, in total lengths."""
HANG_CENTRE = -0.5 * math.pi
HANG_SPREAD = 0.6
RANGE_MARGIN = 0.1
HAND_SPREAD = 0.5 * math.pi
MIN_START_DISTANCE = 0.1
POSE_DRAWS = 100
OBSERVATION_KEYS = ("joint_angles", "joint_velocities", "effectors", "com", "goal", "grips")


@dataclass(frozen=True)
class Region:
    """Where a next hold is drawn, relative to the pivot's hold.

    Distance ``r`` uniform in ``[r_min, r_max] * length`` (the agent's total length unless a
    domain scales by something else, e.g. four_limb's arms); direction ``angle`` uniform
    in ``[angle_min, angle_max]`` (rad) measured from the side the free effector works on:
    ``(cos angle, sin angle)`` when the canonical root (left) hand holds, mirrored in x when
    any other effector does. Every point at most the total length away is kinematically
    reachable by chain4 and two_arm (their joint ranges leave the whole disc reachable).
    """

    r_min: float
    r_max: float
    angle_min: float
    angle_max: float

    def sample(self, random: np.random.RandomState, length: float, side: float) -> np.ndarray:
        r = length * random.uniform(self.r_min, self.r_max)
        angle = random.uniform(self.angle_min, self.angle_max)
        return r * np.array([side * math.cos(angle), math.sin(angle)])


START = (0.0, 0.0)


def reach_route(agent: Agent, region: Region, length: float | None = None) -> Route:
    """Template of ``reach``: the root hand on ``start``; ``goal`` is drawn every episode.

    ``length`` scales the region (default: the agent's total length).
    """
    far = (START[0] + region.r_max * (length or agent.total_length), START[1])
    return Route("reach", {"start": START, "goal": far}, {agent.root: "start"}, ("goal",), source="<reach>")


def reach_layout(agent: Agent, region: Region, length: float | None = None
                 ) -> Callable[[np.random.RandomState], dict]:
    def layout(random: np.random.RandomState) -> dict:
        return {"start": START, "goal": tuple(np.add(START, region.sample(random, length or agent.total_length, 1.0)))}
    return layout


def random_route(agent: Agent, region: Region, n_holds: int, random: np.random.RandomState,
                 length: float | None = None) -> Route:
    """A reachable route of ``n_holds`` holds for two hands taking turns (a zig-zag).

    The root hand starts on ``start``; hold ``h<k>`` is drawn from :class:`Region` around
    ``h<k-1>``, the pivot's hold while ``h<k>`` is the goal: on its right for odd ``k`` (the
    left hand holds) and on its left for even ``k`` (the right hand holds).
    """
    if isinstance(n_holds, bool) or not isinstance(n_holds, int) or n_holds < 1:
        raise field_error(RouteError, "random_route", "n_holds", n_holds, "must be a whole number >= 1")
    holds = {"start": START}
    previous = np.array(START)
    for k in range(1, n_holds + 1):
        previous = previous + region.sample(random, length or agent.total_length, 1.0 if k % 2 else -1.0)
        holds[f"h{k}"] = (float(previous[0]), float(previous[1]))
    return Route(f"random{n_holds}", holds, {agent.root: "start"}, tuple(f"h{k}" for k in range(1, n_holds + 1)),
                 source="<random_route>")


def random_route_layout(agent: Agent, region: Region, n_holds: int, length: float | None = None
                        ) -> Callable[[np.random.RandomState], dict]:
    def layout(random: np.random.RandomState) -> dict:
        return random_route(agent, region, n_holds, random, length).holds
    return layout


_GAUSSIAN_SCALE = math.sqrt(-2.0 * math.log(0.1))


def reach_tolerance(distance: float, margin: float) -> float:
    """``rewards.tolerance(distance, bounds=(0, SLACK), margin=margin)`` (gaussian, 0.1 at the
    margin) on a scalar: 1 within ``SLACK``, else ``exp(-(s (distance - SLACK) / margin)^2 / 2)``
    with ``s = sqrt(-2 ln 0.1)``; math on a float instead of dm_control's arrays (~20 us)."""
    if distance <= SLACK:
        return 1.0
    x = (distance - SLACK) / margin * _GAUSSIAN_SCALE
    return math.exp(-0.5 * x * x)


def _buffer_view(data: mj.MjData, arrays: list[np.ndarray]) -> tuple[np.ndarray, list[int]]:
    """A read-only float64 view over the span of ``data``'s buffer that holds ``arrays`` (float64
    fields of ``data``; MuJoCo allocates all of them in one block, ``mjData.buffer``) and where
    each array starts in it, in elements: one ``take`` of the view reads from all of them."""
    starts = [array.ctypes.data for array in arrays]
    low = min(starts)
    span = max(start + array.nbytes for start, array in zip(starts, arrays, strict=True)) - low
    if span > data.nbuffer or any((start - low) % 8 or array.dtype != np.float64 or not array.flags.c_contiguous
                                  for start, array in zip(starts, arrays, strict=True)):
        raise RuntimeError("MjData fields outside one float64 buffer: this MuJoCo's layout is not supported")
    view = np.lib.stride_tricks.as_strided(arrays[starts.index(low)], shape=(span // 8,), strides=(8,),
                                           writeable=False)
    return view, [(start - low) // 8 for start in starts]


class Physics(mujoco.Physics):
    """A climbing scene with named accessors; planar positions are wall-plane ``(x, z)``.

    Attributes set by :meth:`from_scene`: ``scene`` (the :class:`Scene`) and ``goal`` (the
    id of the hold the free effector must reach next, ``None`` once the route is finished).
    """

    scene: Scene
    goal: str | None
    grip_monitor: GripMonitor | None
    """The loads of a limited grip (``pin``, ``hand``) and the breaking rule, measured after every
    physics step (None for ``weld``: nothing breaks); a new one each episode."""
    _version = 0  # counts steps, forwards, resets, hold moves (dm_control's constructor forwards)
    _frame = None
    motor_noise = 0.0
    """Standard deviation of a Gaussian torque on every actuated joint at every physics step,
    N m (:class:`~stick_mj.simulation.physics_step.PhysicsStep`), drawn from ``noise_random``; taken up by
    the next episode (:meth:`new_episode_loads`)."""
    noise_random: np.random.RandomState | None = None
    action_span: float | None = None
    """None: an action maps onto a bounded joint's range (module docstring); else every joint's
    target is its angle plus ``action_span * a`` rad (relative actions, tasks.benchmark; set it
    with :meth:`relative_actions`)."""

    @classmethod
    def from_scene(cls, scene: Scene) -> Physics:
        physics = cls.from_model(wrapper.MjModel(scene.model))
        physics.scene = scene
        physics.goal = None
        m = scene.model
        physics._hinges = np.array([j for j in range(m.njnt) if m.jnt_type[j] == mj.mjtJoint.mjJNT_HINGE])
        physics._hold = {h: m.body(mj_name("hold", h)).id for h in scene.holds}
        physics._act_qpos = m.jnt_qposadr[m.actuator_trnid[:, 0]]
        physics._act_limited = m.actuator_ctrllimited.astype(bool)
        physics._rootings = {e: Rooting(scene.agent, e) for e in scene.effectors}
        physics._sides = {e: pivot_side(scene.agent, e) for e in scene.effectors}
        physics._grab_offset = np.zeros(2 * len(scene.effectors))
        physics._slots = {e: 2 * k for k, e in enumerate(scene.effectors)}
        physics.grip_monitor = scene.grip_monitor() if scene.grip_limits is not None else None
        physics._index()
        return physics

    _OWN = ("scene", "goal", "_hinges", "_hold", "_act_qpos", "_act_limited", "_rootings", "_sides", "_slots",
            "action_span")

    def _index(self) -> None:
        """Look up once what every step reads: flat indices into this model's and data's arrays
        (views, so nothing is looked up by name or allocated for it per step), and empty the
        grip and frame caches.

        The small reads and writes of every step go through ``memoryview`` s of the data's
        arrays (``qpos`` and the warning counters to lists, ``eq_active`` compared as bytes,
        ``ctrl`` packed by ``struct``): far less code than numpy's conversions, which is what
        a step pays for between two simulations that have pushed it out of the caches."""
        m, d = self.model.ptr, self.data.ptr
        self._m, self._d = m, d
        self._plain_step = m.opt.integrator != mj.mjtIntegrator.mjINT_RK4
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._warning_counts = d.warning.number
        self._site_xpos, self._body_pos = d.site_xpos.reshape(-1), m.body_pos.reshape(-1)
        self._subtree_com, self._eq_active = d.subtree_com.reshape(-1), d.eq_active
        self._qpos_list, self._warnings_list = memoryview(d.qpos).tolist, memoryview(self._warning_counts).tolist
        self._eq_bytes = memoryview(d.eq_active).cast("B")
        self._ctrl_view, self._pack_ctrl = memoryview(d.ctrl), struct.Struct(f"={m.nu}d").pack_into
        self._hinge_qpos, self._hinge_dof = m.jnt_qposadr[self._hinges], m.jnt_dofadr[self._hinges]
        xz = np.array([0, 2])
        effector_xz = (3 * np.array([self.scene.node_site[e] for e in self.scene.effectors])[:, None] + xz).ravel()
        self._hold_xz = {h: 3 * b + xz for h, b in self._hold.items()}
        self._com_xz = 3 + xz  # subtree_com of body 1, the root hand: the whole agent
        # action a -> ctrl = offset + gain * a: the range's middle + half-width (bounded joints),
        # the current angle + UNBOUNDED_SPAN (unbounded ones, offset filled in every step)
        # (with ``action_span``, every target is relative: its joint's angle + action_span * a)
        lo, hi = m.actuator_ctrlrange.T
        absolute = self._act_limited & (self.action_span is None)
        self._ctrl_mid = np.where(absolute, 0.5 * (lo + hi), 0.0)
        self._ctrl_gain = np.where(absolute, 0.5 * (hi - lo), UNBOUNDED_SPAN if self.action_span is None
                                   else self.action_span)
        self._unbounded = np.flatnonzero(~absolute)
        self._unbounded_qpos = self._act_qpos[self._unbounded]
        # the qpos address each target adds (an unbounded joint's angle) or nqpos, the 0.0 appended
        added = np.full(m.nu, m.nq)
        added[self._unbounded] = self._unbounded_qpos
        self._action_io = (self._ctrl_gain.tolist(), self._ctrl_mid.tolist(), added.tolist(), d.ctrl.shape,
                           self._qpos_list, self._pack_ctrl, self._ctrl_view)  # (one attribute read a step)
        self._reward_margin = REWARD_MARGIN * self.scene.agent.total_length
        # the observation: one fresh flat array per step, every key a view of its part
        n_hinges, n_eff = len(self._hinges), len(self.scene.effectors)
        sizes = dict(zip(OBSERVATION_KEYS, (n_hinges, n_hinges, 2 * n_eff, 2, 2, n_eff), strict=True))
        ends = np.cumsum(list(sizes.values())).tolist()
        self._obs_parts = [(key, slice(end - n, end)) for key, n, end in zip(sizes, sizes.values(), ends, strict=True)]
        # what a step reads (hinge angles and velocities, effectors, centre of mass: the observation's
        # first parts, in its order) in one take from MjData's buffer, into the head of `_gathered`;
        # its tail holds the parts fixed by the grips (goal, grip flags), written when they change
        sources = ((d.qpos, self._hinge_qpos), (d.qvel, self._hinge_dof), (d.site_xpos, effector_xz),
                   (d.subtree_com, self._com_xz))
        self._state, offsets = _buffer_view(d, [array for array, _ in sources])
        self._gather = np.concatenate([offset + i for offset, (_, i) in zip(offsets, sources, strict=True)])
        head, positions = len(self._gather), 2 * n_hinges
        self._gathered = np.zeros(ends[-1])
        self._gathered_head, self._gathered_tail = self._gathered[:head], self._gathered[head:]
        self._gather_io = (self._state.take, self._gather, self._gathered_head,
                           memoryview(self._gathered[positions:positions + 2 * n_eff]).tolist)
        self._grips_key, self._grip = None, None
        self._frame = self._holds = None
        self._new_stepper()

    def step(self, nstep: int = 1) -> None:
        """dm_control's legacy step (``mj_step2``, ``nstep - 1`` ``mj_step`` s, ``mj_step1``, so
        the position-dependent fields match ``qpos`` after it) with the pointers looked up once;
        dm_control's own for RK4 models or ``legacy_step = False``."""
        self._version += 1
        if not self.plain_step():
            return super().step(nstep)
        m, d = self._m, self._d
        before = self._warnings_list()  # dm_control's check_invalid_state without the context manager
        if self.grip_monitor is not None or self._stepper.motor_noise:  # a limited grip's loads (as in a
            self._stepper.run(nstep, split=True)  # climb) or motor noise: after every physics step
        else:
            mj.mj_step2(m, d)
            if nstep > 1:
                mj.mj_step(m, d, nstep - 1)
        mj.mj_step1(m, d)
        self.check_warnings(before)

    def plain_step(self) -> bool:
        """Whether :meth:`step` is the legacy step of MuJoCo's own integrators."""
        return self._plain_step and self.legacy_step

    def batchable(self) -> bool:
        """Whether :func:`stick_mj.simulation.physics_step.run_batch` can make :meth:`step` (a plain step without
        motor noise) together with other simulations'."""
        return self.plain_step() and not self._stepper.motor_noise

    def begin_batch_step(self) -> list[int]:
        """Before a step made by :func:`~stick_mj.simulation.physics_step.run_batch` (only if :meth:`batchable`):
        the warning counts that :meth:`check_warnings` compares after it."""
        self._version += 1
        return self._warnings_list()

    def check_warnings(self, before: list[int]) -> None:
        """dm_control's PhysicsError for the MuJoCo warnings counted since ``before``."""
        if self._warnings_list() != before:
            self._raise_warnings(np.array(before))

    def new_episode_loads(self) -> None:
        """Start the grip loads and the breaking rule afresh (each episode), under the scene's grip
        limits and this physics' motor noise as they are now (a task may change them)."""
        monitor, stepper = self.grip_monitor, self._stepper
        if monitor is not None and monitor.limits == self.scene.grip_limits:
            monitor.clear()  # the same rule: a new monitor would only cost its set-up
        elif monitor is not None:
            self.grip_monitor = self.scene.grip_monitor()
        if stepper.monitor is not self.grip_monitor or stepper.motor_noise != self.motor_noise \
                or stepper.rng is not self.noise_random:
            self._new_stepper()

    def _new_stepper(self) -> None:
        """The one physics step (:class:`PhysicsStep`) of this model, data and grip monitor."""
        self._stepper = PhysicsStep(self.scene, self._m, self._d, monitor=self.grip_monitor,
                                    motor_noise=self.motor_noise, rng=self.noise_random)

    @property
    def stepper(self) -> PhysicsStep:
        """The physics step of this simulation (its grips' rule inside)."""
        return self._stepper

    def _raise_warnings(self, before: np.ndarray) -> None:
        """Raise dm_control's PhysicsError (or log it, under ``suppress_physics_errors``) for the
        MuJoCo warnings counted since ``before``."""
        new = self._warning_counts > before
        if new.any():
            names = ", ".join(np.compress(new, list(mj.mjtWarning.__members__)))
            message = f"Physics state is invalid. Warning(s) raised: {names}"
            if self._warnings_cause_exception:
                raise control.PhysicsError(message)
            logging.warning(message)

    def forward(self) -> None:
        self._version += 1
        super().forward()

    def reset(self, keyframe_id: int | None = None) -> None:
        self._version += 1
        super().reset(keyframe_id)

    def copy(self, share_model: bool = False) -> Physics:
        """A copy (dm_control's), keeping the climbing attributes; the grip cache starts empty.

        Every :class:`Scene` method used here takes the model and data explicitly, so a copy
        with its own model stays independent of the original.
        """
        new = super().copy(share_model)
        for name in self._OWN:
            setattr(new, name, getattr(self, name))
        new._grab_offset = self._grab_offset.copy()
        new.grip_monitor = None
        if self.grip_monitor is not None:
            new.grip_monitor = self.scene.grip_monitor()
            new.grip_monitor.set_state(self.grip_monitor.get_state())
        new._index()
        return new

    # --- state -----------------------------------------------------------------------------

    def joint_angles(self) -> np.ndarray:
        """Every hinge angle (``root/rot``, wrists, interior and junction joints), rad."""
        return self._qpos[self._hinge_qpos]

    def joint_velocities(self) -> np.ndarray:
        """Every hinge's angular velocity, rad/s."""
        return self._qvel[self._hinge_dof]

    def effector_positions(self) -> np.ndarray:
        """``(n_effectors, 2)`` effector positions in ``scene.effectors`` order."""
        return np.array(self.frame().effectors).reshape(-1, 2)

    def effector_position(self, effector: str) -> np.ndarray:
        return self.scene.effector_position(self.data.ptr, effector)

    def effector_xz(self, effector: str) -> tuple[float, float]:
        """``effector_position`` as Python floats, from the step's :meth:`frame`."""
        eff, k = self.frame().effectors, self._slots[effector]
        return eff[k], eff[k + 1]

    def center_of_mass(self) -> np.ndarray:
        """Whole-body centre of mass (``subtree_com`` of the root hand's body, as ``Scene.com``)."""
        return self._subtree_com[self._com_xz]

    def hold_position(self, hold: str) -> np.ndarray:
        """Where the hold is in this episode (the task may have moved it)."""
        return self._body_pos[self._hold_xz[hold]]

    def set_hold_position(self, hold: str, position: np.ndarray) -> None:
        """Move a hold (call :meth:`forward` after); holds move only through this and ``set_state``."""
        self._version += 1
        self._holds = self._grips_key = None
        self.model.body_pos[self._hold[hold]] = [position[0], AGENT_Y, position[1]]

    def _hold_positions(self) -> dict[str, tuple[float, float]]:
        """Every hold's ``(x, z)`` as Python floats, read once per move of the holds."""
        if self._holds is None:
            xz = self._body_pos.reshape(-1, 3)[:, [0, 2]].tolist()
            self._holds = {h: tuple(xz[b]) for h, b in self._hold.items()}
        return self._holds

    # --- grips -----------------------------------------------------------------------------

    def _grips(self) -> _Grips:
        """The grip bookkeeping, recomputed only when ``eq_active`` or the goal changed, a hold
        moved or a hand grabbed (a few times an episode)."""
        grip = self._grip
        if self._eq_bytes != self._grips_key or grip.goal_id != self.goal:
            self._grips_key, grip = self._eq_bytes.tobytes(), _Grips(self.scene.active_grips(self.data.ptr), self)
            self._grip = grip
        return grip

    def active_holds(self) -> dict[str, str]:
        """``{effector: hold}`` of every active grip."""
        return dict(self._grips().active)

    def grip_flags(self) -> np.ndarray:
        """1.0 for each effector (``scene.effectors`` order) that grips a hold, else 0.0."""
        return np.array(self._grips().flags)

    def pivot_effector(self) -> str | None:
        """The first gripping effector (the report's pivot), ``None`` when nothing is held."""
        return self._grips().pivot

    def frame(self) -> _Frame:
        """The positions every control step reads (effectors, pivot, goal, distance, slip), as of
        the last step, forward, reset, hold move, grip change or new goal: computed once, however
        often it is read (an edit of ``data`` not followed by :meth:`forward` is not seen)."""
        frame = self._frame
        if frame is None or frame.version != self._version or frame.goal_id != self.goal:
            frame = self._frame = _Frame(self)
        return frame

    def pivot_position(self) -> np.ndarray:
        """Position of the pivot's hold (of the root hand when nothing is held)."""
        return np.array(self.frame().pivot)

    def free_effector(self) -> str | None:
        """The first effector that grips nothing, ``None`` when every effector holds."""
        return self._grips().free

    def goal_position(self) -> np.ndarray | None:
        return None if self.goal is None else self.hold_position(self.goal)

    def goal_distance(self) -> float:
        """Distance from the free effector to the current goal hold (inf if there is none)."""
        return self.frame().goal_distance

    def side(self, pivot: str) -> int:
        """+1 when the hand that reaches while ``pivot`` holds works on its right, else -1."""
        return self._sides[pivot]

    def matching(self) -> bool:
        """Whether the goal is on the wrong side of the pivot, so the free hand may match."""
        return self._grips().matching

    def rooting(self, pivot: str | None = None) -> Rooting:
        """The planner's view from ``pivot`` (default: the current pivot, or the root
        effector when nothing is held)."""
        return self._rootings[pivot or self.pivot_effector() or self.scene.agent.root]

    def planner_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, pivot)`` of the current pose in :meth:`rooting` coordinates."""
        return self.scene.pose(self.data.ptr, self.rooting())

    def grip_slip(self) -> float:
        """How far the gripping hands have moved on their holds since they grabbed
        (:func:`stick_mj.world.rules.slip`; 0 when nothing is held)."""
        return self.frame().slip

    def grab(self, effector: str, hold: str) -> None:
        """``effector`` grips ``hold`` where it is now; every other effector lets go."""
        self.add_grip(effector, hold)
        for other in self.scene.effectors:
            if other != effector:
                self.scene.release(self.data.ptr, other, self.model.ptr)
        self.forward()  # constraint rows of the next step must see the new grips

    def add_grip(self, effector: str, hold: str) -> None:
        """``effector`` grips ``hold`` where it is now, keeping the other grips (call
        :meth:`forward` after); where it grabbed is kept relative to the hold."""
        self.scene.grab(self.model.ptr, self.data.ptr, effector, hold)  # (it updates the positions)
        k = 2 * self.scene.effectors.index(effector)
        self._grab_offset[k:k + 2] = self.effector_position(effector) - self.hold_position(hold)
        self._grips_key = None  # a new grab point, maybe under the same eq_active

    # --- actions ---------------------------------------------------------------------------

    def action_to_ctrl(self, action: np.ndarray) -> np.ndarray:
        """Actuator targets of a normalised action (module docstring, *Actions*)."""
        ctrl = np.empty(self.model.nu)
        self.set_action(action, ctrl)
        return ctrl

    def set_action(self, action: np.ndarray, out: np.ndarray | None = None) -> None:
        """``data.ctrl = action_to_ctrl(action)``, written in place (into ``out`` instead if given)."""
        # out = gain * clip(a, -1, 1) + mid + the angle (unbounded joints), on Python floats: for
        # a handful of actuators a few numpy calls cost more than the arithmetic. A bounded joint adds
        # the 0.0 after qpos, which changes no value (its gain * a + mid is never -0.0)
        gain, mid, added, shape, qpos, pack, ctrl_view = self._action_io
        a = np.asarray(action)
        if a.shape != shape:  # broadcast (or refuse) as numpy does
            a = np.broadcast_to(a, shape)
        q = qpos()
        q.append(0.0)
        ctrl = [g * (1.0 if x > 1.0 else -1.0 if x < -1.0 else x) + c + q[j]
                for x, g, c, j in zip(a.tolist(), gain, mid, added, strict=True)]
        if out is None:
            pack(ctrl_view, 0, *ctrl)
        else:
            out[:] = ctrl

    def observation(self, last_hold: str) -> collections.OrderedDict:
        """The task's observation (:data:`OBSERVATION_KEYS`): one new flat float64 array whose
        parts are the keys' arrays; positions relative to the pivot's hold, the goal ``last_hold``
        once the route is finished."""
        frame = self.frame()
        grips = frame.grips
        cached = grips.observation
        if cached is None or cached[0] != last_hold or grips.pivot_xz is None:  # (no hold: a moving pivot)
            cached = grips.observation = (last_hold, self._observation_subtrahend(frame, last_hold))
        flat, observation = np.subtract(self._gathered, cached[1]), collections.OrderedDict()
        for key, part in self._obs_parts:  # (faster than OrderedDict of an iterable)
            observation[key] = flat[part]
        return observation

    def _observation_subtrahend(self, frame: _Frame, last_hold: str) -> np.ndarray:
        """``s`` with ``observation = _gathered - s``: the pivot's ``(x, z)`` under every position,
        0 under the joint state and the tail, into which it writes the goal relative to the pivot
        and the grip flags."""
        px, pz = frame.pivot
        gx, gz = frame.goal if frame.goal is not None else self._hold_positions()[last_hold]
        self._gathered_tail[:] = [gx - px, gz - pz, *frame.grips.flags]
        subtrahend = np.zeros(len(self._gathered))
        start, end = 2 * len(self._hinges), len(self._gather)
        subtrahend[start:end] = [px, pz] * ((end - start) // 2)
        return subtrahend

    def relative_actions(self, span: float | None) -> None:
        """Make every actuator target relative to its joint's angle, ``span`` rad at ``a = 1``
        (None: the default mapping); MuJoCo clamps a bounded joint's target to its range."""
        self.action_span = span
        self._index()

    def ctrl_to_action(self, ctrl: np.ndarray) -> np.ndarray:
        """The normalised action closest to the actuator targets ``ctrl`` (clipped to [-1, 1])."""
        offset = self._ctrl_mid.copy()
        offset[self._unbounded] = self._qpos[self._unbounded_qpos]
        return np.clip((np.asarray(ctrl, dtype=float) - offset) / self._ctrl_gain, -1.0, 1.0)


class _Grips:
    """What the active grips, the goal, the holds and the grab points determine, computed once
    per change of one of them (:meth:`Physics._grips`): the pivot and free effector, the free
    one's ``x`` in the frame's effector list, the pivot's and the goal's holds' ``(x, z)``
    (``pivot_xz`` is ``None`` when nothing is held: the pivot is then the root hand, which moves),
    whether the free hand matches first, the terms of the grip slip and the observation's
    subtrahend (made on first use)."""

    def __init__(self, active: dict[str, str], physics: Physics):
        effectors = physics.scene.effectors
        slot = {e: 2 * k for k, e in enumerate(effectors)}  # x of the effector in the flat x, z list
        holds = physics._hold_positions()
        self.active = active
        self.flags = [float(e in active) for e in effectors]
        self.pivot = next((e for e in effectors if e in active), None)
        self.free = next((e for e in effectors if e not in active), None)
        self.free_x = None if self.free is None else slot[self.free]
        self.root_x = slot[physics.scene.agent.root]
        self.pivot_hold = None if self.pivot is None else active[self.pivot]
        self.pivot_xz = None if self.pivot_hold is None else holds[self.pivot_hold]
        self.goal_id = physics.goal
        self.goal = None if self.goal_id is None else holds[self.goal_id]
        self.matching = (self.pivot is not None and self.goal is not None
                         and wrong_side(physics._sides[self.pivot], self.goal[0], self.pivot_xz[0]))
        # (x of the hand, its hold's x, z, where it grabbed relative to the hold): rules.slip's terms
        offsets = physics._grab_offset.tolist()
        self.slip_terms = [(slot[e], *holds[h], *offsets[slot[e]:slot[e] + 2]) for e, h in active.items()]
        self.observation: tuple[str, np.ndarray] | None = None


class _Frame:
    """One read of the state a control step needs (:meth:`Physics.frame`): one ``take`` from
    MjData into ``Physics._gathered`` (the observation's joint state and positions), then Python
    floats (``effectors``: the flat ``x, z`` list in ``scene.effectors`` order; ``pivot`` and
    ``goal``: ``(x, z)``)."""

    __slots__ = ("grips", "version", "goal_id", "effectors", "pivot", "goal", "goal_distance", "slip")

    def __init__(self, physics: Physics):
        g = self.grips = physics._grips()
        self.version, self.goal_id, goal = physics._version, g.goal_id, g.goal
        take, gather, head, effectors = physics._gather_io
        take(gather, out=head)
        eff = self.effectors = effectors()
        self.pivot = g.pivot_xz if g.pivot_xz is not None else (eff[g.root_x], eff[g.root_x + 1])
        self.goal = goal
        if g.free_x is None or goal is None:
            self.goal_distance = math.inf
        else:
            dx, dz = eff[g.free_x] - goal[0], eff[g.free_x + 1] - goal[1]
            self.goal_distance = math.sqrt(dx * dx + dz * dz)
        moves = []  # (hand - hold) - (grabbed - hold) of every grip
        for x, hx, hz, ox, oz in g.slip_terms:
            moves += [eff[x] - hx - ox, eff[x + 1] - hz - oz]
        self.slip = planar_slip(moves)


class Climb(base.Task):
    """Reach the route's holds in order, starting from its start grips.

    ``layout(random) -> {hold: (x, z)}`` draws where the holds are each episode (``None``:
    where the route file puts them).
    """

    def __init__(self, route: Route, layout: Callable[[np.random.RandomState], dict] | None = None,
                 random: int | np.random.RandomState | None = None, reward_colours: bool = False):
        self._route = route
        self._layout = layout
        self._progress = 0
        self._n_holds, self._last_hold = len(route.sequence), route.sequence[-1]
        self._reward_colours = reward_colours
        self._observation_spec: collections.OrderedDict | None = None
        super().__init__(random=random)

    @property
    def route(self) -> Route:
        return self._route

    @property
    def layout(self) -> Callable[[np.random.RandomState], dict] | None:
        """Where each episode puts the holds (``None``: the route file's positions)."""
        return self._layout

    @layout.setter
    def layout(self, layout: Callable[[np.random.RandomState], dict] | None) -> None:
        self._layout = layout

    @property
    def visualize_reward(self) -> bool:
        return self._visualize_reward

    @visualize_reward.setter
    def visualize_reward(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise ValueError(f"visualize_reward must be a bool, got {type(value).__name__}")
        if value and not self._reward_colours:
            raise ValueError(f"{self._route.name}: the task does not visualise its reward (no_reward_visualization)")
        self._visualize_reward = value

    def seed(self, seed: int | np.random.RandomState | None) -> None:
        """Draw every later episode from ``seed`` (a new ``RandomState``, as the constructor's)."""
        self._random = seed if isinstance(seed, np.random.RandomState) else np.random.RandomState(seed)

    @property
    def progress(self) -> int:
        """Number of holds of the sequence reached in this episode."""
        return self._progress

    @property
    def finished(self) -> bool:
        return self._progress >= self._n_holds

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """One float32 action in [-1, 1] per actuator (array bounds of shape ``(nu,)``, as dm_control's)."""
        nu = physics.model.nu
        return specs.BoundedArray(shape=(nu,), dtype=np.float32, minimum=np.full(nu, -1.0, np.float32),
                                  maximum=np.full(nu, 1.0, np.float32),
                                  name="\t".join(physics.model.id2name(i, "actuator") for i in range(nu)))

    def observation_spec(self, physics: Physics) -> collections.OrderedDict:
        """float64 arrays; the grip flags are bounded to [0, 1], everything else is unbounded."""
        if self._observation_spec is None:  # shapes are the scene's: the same every episode
            self._observation_spec = collections.OrderedDict(
                (name, specs.BoundedArray(value.shape, value.dtype, 0.0, 1.0, name=name) if name == "grips"
                 else specs.Array(value.shape, value.dtype, name=name))
                for name, value in self.get_observation(physics).items())
        return self._observation_spec

    def initialize_episode(self, physics: Physics) -> None:
        layout = self._layout(self.random) if self._layout is not None else self._route.holds
        for hold, position in layout.items():
            physics.set_hold_position(hold, np.asarray(position, dtype=float))
        self._progress = 0
        physics.goal = self._route.sequence[0]
        physics.new_episode_loads()
        scene, data = physics.scene, physics.data.ptr
        pivot, start_hold = next(iter(self._route.start.items()))
        rooting = physics.rooting(pivot)
        q = self._initial_pose(physics, rooting, physics.hold_position(start_hold))
        for effector, hold in self._route.start.items():
            physics.add_grip(effector, hold)
        physics.set_control(scene.ctrl_for(data, rooting, q))
        super().initialize_episode(physics)

    def _initial_pose(self, physics: Physics, rooting: Rooting, pivot: np.ndarray) -> np.ndarray:
        first = rooting.first_joint  # the only unbounded joints: they get the hanging window
        lo, hi = np.where(first, 0.0, rooting.lo), np.where(first, 0.0, rooting.hi)
        lo, hi = lo + RANGE_MARGIN * (hi - lo), hi - RANGE_MARGIN * (hi - lo)
        lo = np.where(first, HANG_CENTRE - HANG_SPREAD, lo)
        hi = np.where(first, HANG_CENTRE + HANG_SPREAD, hi)
        n_eff = len(physics.scene.effectors)
        free = next(e for e in physics.scene.effectors if e not in self._route.start)
        for _ in range(POSE_DRAWS):  # a hanging pose is almost never near the goal
            q = self.random.uniform(lo, hi)
            if physics.grip_monitor is not None:  # a limited grip holds no swing: the COM starts under the hold
                q = balanced(rooting, q)
            hands = dict(zip(physics.scene.effectors, self.random.uniform(-HAND_SPREAD, HAND_SPREAD, n_eff),
                             strict=True))
            physics.scene.set_pose(physics.data.ptr, rooting, q, pivot, hands)
            mj.mj_kinematics(physics.model.ptr, physics.data.ptr)
            if np.linalg.norm(physics.effector_position(free) - physics.goal_position()) > MIN_START_DISTANCE:
                break
        return q  # (a route whose goal every hanging pose touches starts with the grab)

    def before_step(self, action: np.ndarray, physics: Physics) -> None:
        physics.set_action(action)

    def after_step(self, physics: Physics) -> None:
        frame = physics.frame()
        grips = frame.grips
        if frame.goal_distance < SLACK and self._progress < self._n_holds:
            physics.grab(grips.free, physics.goal)
            self._progress += 1
            physics.goal = None if self.finished else self._route.sequence[self._progress]
        elif grips.free is not None and grips.matching:
            held = grips.pivot_hold
            if np.linalg.norm(physics.effector_position(grips.free) - physics.hold_position(held)) < SLACK:
                physics.grab(grips.free, held)
        if self._visualize_reward:  # dm_control's colouring by the reward
            super().after_step(physics)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """Joint state, and positions relative to the pivot's hold (module docstring)."""
        return physics.observation(self._last_hold)

    def get_reward(self, physics: Physics) -> float:
        if self._progress >= self._n_holds:
            return 1.0
        reach = reach_tolerance(physics.frame().goal_distance, physics._reward_margin)
        return (self._progress + reach) / self._n_holds

    def get_termination(self, physics: Physics) -> float | None:
        if self._progress >= self._n_holds:
            return 1.0
        frame = physics.frame()
        if fallen(len(frame.grips.active), frame.slip, FALL_DISTANCE):
            return 0.0
        return None


STILL_SPEED = 0.05
"""A move of a stance task starts only while the COM moves slower than this, m/s (a body at rest)."""
START_SHIFT = 0.02
START_TURN = 0.05
"""Initial pose of a stance task: the start pose's torso moved by up to START_SHIFT m and turned
by up to START_TURN rad, every limb still on its start hold."""


class StanceClimb(Climb):
    """Climb a route's stances (:mod:`stick_mj.world.stances`): one limb at a time, hands on grips,
    feet standing on holds by contact. The environment applies the stance climber's rules
    (:mod:`stick_mj.climbers.stance`), so an agent only outputs joint targets:

    - **a move starts** (its effector lets go: a hand's grip goes off, a foot stops counting as
      standing) once the body is at rest (COM slower than :data:`STILL_SPEED`) and the rest of
      the stance holds it within ``load_margin`` of the grip force
      (:meth:`~stick_mj.climbers.stance.StancePlanner.may_start`, the statics LP);
    - a moving **hand grips** its target hold once within ``SLACK`` of it (the other grips stay);
    - a moving **foot's** new hold's ledge lets it touch once the foot is over it, its old ledge
      stops once the foot has left it (:func:`~stick_mj.climbers.stance.foot_ledges`, the climber's
      own rule); the foot **stands** when it touches within twice ``SLACK`` of its stand point
      (:func:`~stick_mj.climbers.stance.foot_stands`).

    Progress is moves done; the reward's distance is the moving effector's to where it goes
    (a foot: its stand point on the hold). The ``grips`` observation flags every effector
    that holds (a hand gripping, a foot standing). Falling: nothing held or a grip slipped.
    """

    def __init__(self, route: Route, agent: Agent, layout: Callable[[np.random.RandomState], dict] | None = None,
                 random: int | np.random.RandomState | None = None, reward_colours: bool = False,
                 options: StanceOptions | None = None):
        super().__init__(route, layout, random, reward_colours)
        limits = default_limits(agent)
        self.planner = StancePlanner(agent, "csrs-gd", options or StanceOptions(), limits.force, limits.torque)
        self._moves = stance_moves(route_stances(route))
        self._start_poses: dict[None, tuple[np.ndarray, np.ndarray]] = {}
        self.held: dict[str, str] = {}
        """Effector -> hold of every effector that holds now (the environment's stance)."""
        self.started = False
        """Whether the current move's effector has let go."""
        self._ledges: set[tuple[str, str]] = set()
        self._target: tuple[int, dict, tuple[float, float] | None] | None = None
        self._flags: tuple[tuple[bool, ...], np.ndarray] | None = None  # (stance, observation)

    @property
    def moves(self):
        """The route's one-limb moves (:class:`~stick_mj.world.stances.StanceMove`)."""
        return self._moves

    @property
    def finished(self) -> bool:
        return self._progress >= len(self._moves)

    def route_now(self, physics: Physics) -> Route:
        """The route with the holds where this episode put them."""
        return dataclasses.replace(self._route, holds={h: tuple(physics.hold_position(h).tolist())
                                                       for h in self._route.holds})

    def target_point(self, physics: Physics, effector: str, hold: str) -> np.ndarray:
        """Where ``effector`` goes on ``hold`` as this episode placed it
        (:func:`~stick_mj.simulation.scene.effector_point`)."""
        return effector_point(self.planner.agent, effector, physics.hold_position(hold))

    def _move_target(self, physics: Physics) -> tuple[float, float] | None:
        """:meth:`target_point` of the current move as Python floats (None: a move with no target),
        computed once per move and per move of the holds."""
        holds = physics._hold_positions()  # a new dict once a hold moved
        cached = self._target
        if cached is None or cached[0] != self._progress or cached[1] is not holds:
            move = self._moves[self._progress]
            point = None if move.target is None else \
                tuple(self.target_point(physics, move.effector, move.target).tolist())
            cached = self._target = (self._progress, holds, point)
        return cached[2]

    def _held_flags(self, physics: Physics) -> np.ndarray:
        """The ``grips`` observation: 1.0 for each effector that holds (an array made once per stance)."""
        held = tuple(e in self.held for e in physics.scene.effectors)
        if self._flags is None or self._flags[0] != held:
            self._flags = (held, np.array(held, dtype=float))
        return self._flags[1]

    def _ledge(self, physics: Physics, foot: str, hold: str, on: bool) -> None:
        physics.scene.set_foothold(physics.model.ptr, foot, hold, on)
        (self._ledges.add if on else self._ledges.discard)((foot, hold))

    def initialize_episode(self, physics: Physics) -> None:
        layout = self._layout(self.random) if self._layout is not None else self._route.holds
        for hold, position in layout.items():
            physics.set_hold_position(hold, np.asarray(position, dtype=float))
        scene, m, d = physics.scene, physics.model.ptr, physics.data.ptr
        route = self.route_now(physics)
        poser = self.planner.poser
        points = {e: self.target_point(physics, e, h) for e, h in route.start.items()}
        # the torso of the template's start pose (the planner's, seeded: the same every time) on
        # this layout's holds; the planner's own start pose of the layout where that does not fit
        if None not in self._start_poses:
            self._start_poses[None] = start_pose(self.planner, self._route, np.random.default_rng(0))
        q0, root0 = self._start_poses[None]
        neck0, angle0 = poser.torso_of(q0, root0)
        free = poser.free_relative(q0)
        q0, root0, ok = poser.pose(neck0[None], np.array([angle0]), points, free)
        if not ok[0]:
            q0, root0 = start_pose(self.planner, route, np.random.default_rng(0))
            neck0, angle0 = poser.torso_of(q0, root0)
        else:
            q0, root0 = q0[0], root0[0]
        q, root = q0, root0
        for _ in range(POSE_DRAWS):
            neck = neck0 + self.random.uniform(-START_SHIFT, START_SHIFT, 2)
            angle = angle0 + self.random.uniform(-START_TURN, START_TURN)
            qs, roots, ok = poser.pose(neck[None], np.array([angle]), points, free)
            if ok[0]:
                q, root = qs[0], roots[0]
                break
        scene.release_all(d, m)
        scene.clear_footholds(m)
        physics.new_episode_loads()
        self._ledges = set()
        d.qpos[:] = scene.qpos_from(scene.canonical, q, root)
        d.qvel[:] = 0.0
        physics.forward()
        self.held = dict(route.start)
        for e, hold in route.start.items():
            if e in self.planner.agent.feet:
                self._ledge(physics, e, hold, True)
            else:
                physics.add_grip(e, hold)
        self._progress, self.started = 0, False
        physics.goal = self._moves[0].target if self._moves else None
        physics.set_control(scene.ctrl_for(d, scene.canonical, q))
        physics.forward()
        base.Task.after_step(self, physics)  # base's reset hook, the reward colours: no move starts before a step

    def after_step(self, physics: Physics) -> None:
        if self.finished:
            base.Task.after_step(self, physics)
            return
        move = self._moves[self._progress]
        e, feet = move.effector, self.planner.agent.feet
        m, d, scene = physics._m, physics._d, physics.scene
        if physics.grip_monitor is not None:  # a hand whose grip broke holds nothing any more
            active = physics._grips().active
            for hand in [h for h in self.held if h not in feet and h not in active]:
                del self.held[hand]
        if not self.started:
            mj.mj_subtreeVel(m, d)
            vx, _, vz = d.subtree_linvel[1].tolist()
            if math.hypot(vx, vz) < STILL_SPEED:
                support = {k: physics.effector_position(k) for k in self.held if k != e}
                holds = {k: physics.hold_position(h) for k, h in self.held.items()}
                if support and self.planner.may_start(physics.center_of_mass(), support, holds)[0]:
                    self.started = True
                    self.held.pop(e, None)
                    if e not in feet:
                        scene.release(d, e, m)
                        physics.forward()
        elif move.target is None:
            self._advance(physics)
        elif e in feet:
            point = self._move_target(physics)
            off, on = foot_ledges(physics.effector_xz(e), point, scene.foot_force(m, d, e) > 0.0,
                                  (e, move.source) in self._ledges, (e, move.target) in self._ledges)
            if off:
                self._ledge(physics, e, move.source, False)
            if on:
                self._ledge(physics, e, move.target, True)
            elif (e, move.target) in self._ledges and foot_stands(scene, m, d, e, point):
                if (e, move.source) in self._ledges:
                    self._ledge(physics, e, move.source, False)
                self.held[e] = move.target
                self._advance(physics)
        elif self.goal_distance(physics) < SLACK:  # (the hand-over-hand tasks' grab rule)
            physics.add_grip(e, move.target)
            physics.forward()
            self.held[e] = move.target
            self._advance(physics)
        base.Task.after_step(self, physics)

    def _advance(self, physics: Physics) -> None:
        self._progress += 1
        self.started = False
        physics.goal = None if self.finished else self._moves[self._progress].target

    def goal_distance(self, physics: Physics) -> float:
        """The moving effector's distance to where it goes (inf once finished)."""
        if self.finished:
            return math.inf
        target = self._move_target(physics)
        if target is None:
            return math.inf
        x, z = physics.effector_xz(self._moves[self._progress].effector)
        dx, dz = x - target[0], z - target[1]
        return math.sqrt(dx * dx + dz * dz)  # (np.linalg.norm's sum, as the hand-over-hand frame's)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        obs = physics.observation(self._route.sequence[-1])
        obs["grips"][:] = self._held_flags(physics)
        return obs

    def get_reward(self, physics: Physics) -> float:
        if self.finished:
            return 1.0
        reach = reach_tolerance(self.goal_distance(physics), physics._reward_margin)
        return (self._progress + reach) / len(self._moves)

    def get_termination(self, physics: Physics) -> float | None:
        if self.finished:
            return 1.0
        frame = physics.frame()
        supports = len(frame.grips.active)
        if not supports:  # (the feet's contacts count only when no hand grips)
            m, d, scene = physics._m, physics._d, physics.scene
            supports = sum(scene.foot_force(m, d, e) > 0.0 for e in self.held if e in self.planner.agent.feet)
        if fallen(supports, frame.slip, FALL_DISTANCE):
            return 0.0
        return None

    def extra_state(self, physics: Physics) -> dict[str, np.ndarray]:
        """What :meth:`Environment.get_state` needs beyond :class:`Climb`'s: the stance, whether
        the move has started, and the footholds' contact bits."""
        m = physics.model.ptr
        effectors = physics.scene.effectors
        holds = list(self._route.holds)
        return {"stance": np.array([holds.index(self.held[e]) if e in self.held else -1 for e in effectors]),
                "started": np.array([self.started]), "geom_conaffinity": m.geom_conaffinity.copy(),
                "body_conaffinity": m.body_conaffinity.copy(),
                "ledges": np.array([[effectors.index(f), holds.index(h)] for f, h in sorted(self._ledges)],
                                   dtype=np.int64).reshape(-1, 2)}

    def set_extra_state(self, physics: Physics, state: dict[str, np.ndarray]) -> None:
        m = physics.model.ptr
        effectors, holds = physics.scene.effectors, list(self._route.holds)
        self.held = {e: holds[int(k)] for e, k in zip(effectors, state["stance"], strict=True) if k >= 0}
        self._target = None
        self.started = bool(state["started"][0])
        m.geom_conaffinity[:] = state["geom_conaffinity"]
        m.body_conaffinity[:] = state["body_conaffinity"]
        self._ledges = {(effectors[int(f)], holds[int(h)]) for f, h in state["ledges"]}


_time_step = functools.partial(tuple.__new__, dm_env.TimeStep)
"""``_time_step((step_type, reward, discount, observation))`` is ``dm_env.TimeStep(...)``: what its
generated ``__new__`` does, without that Python call."""


class Environment(control.Environment):
    """``control.Environment`` whose flat observation spec is the flattened task spec.

    dm_control uses a task's ``observation_spec`` as it is even with ``flat_observation``;
    the climbing task's spec is per key (for the grip bounds), so the flat one is built here.
    """

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        """``control.Environment.step``: the same calls of the task and the physics in the same
        order and the same time steps, with the attributes read once."""
        if self._reset_next_step:
            return self.reset()
        self._task.before_step(action, self._physics)
        self._physics.step(self._n_sub_steps)
        return self.after_physics()

    @property
    def n_sub_steps(self) -> int:
        """Physics steps per control step."""
        return self._n_sub_steps

    def after_physics(self) -> dm_env.TimeStep:
        """The rest of :meth:`step` once the physics has stepped (the task's ``before_step`` and
        ``physics.step`` done by the caller: :class:`tasks.vector_env.SuiteVectorEnv` steps the
        physics of many environments in one call)."""
        task, physics = self._task, self._physics
        task.after_step(physics)
        reward = task.get_reward(physics)
        observation = task.get_observation(physics)
        if self._flat_observation:
            observation = control.flatten_observation(observation)
        self._step_count += 1
        discount = 1.0 if self._step_count >= self._step_limit else task.get_termination(physics)
        if discount is None:
            return _time_step((dm_env.StepType.MID, reward, 1.0, observation))
        self._reset_next_step = True
        return _time_step((dm_env.StepType.LAST, reward, discount, observation))

    def observation_spec(self) -> collections.OrderedDict:
        spec = self._task.observation_spec(self._physics)
        if not self._flat_observation:
            return spec
        size = sum(int(np.prod(s.shape)) for s in spec.values())
        key = control.FLAT_OBSERVATION_KEY
        return collections.OrderedDict([(key, specs.Array((size,), np.float64, name=key))])

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything the rest of the run depends on, as arrays (for checkpoints): MuJoCo's full
        integration state (``mjSTATE_INTEGRATION``: time, qpos, qvel, ctrl, warm start, grips),
        the hold positions and grip poses of the model, the task's random state and progress,
        the step counter and where each hand grabbed. :meth:`set_state` of it continues bit for bit."""
        physics, task = self._physics, self._task
        m, d = physics.model.ptr, physics.data.ptr
        sim = np.empty(mj.mj_stateSize(m, mj.mjtState.mjSTATE_INTEGRATION))
        mj.mj_getState(m, d, sim, mj.mjtState.mjSTATE_INTEGRATION)
        _, keys, pos, has_gauss, gauss = task.random.get_state()
        extra = task.extra_state(physics) if isinstance(task, StanceClimb) else {}
        loads = {} if physics.grip_monitor is None else {"grip_loads": physics.grip_monitor.get_state()}
        limits = physics.scene.grip_limits
        # what an episode's randomised physics may change (tasks.benchmark): masses, gravity,
        # friction, the grip's limits, the motor noise
        varied = {"body_mass": m.body_mass.copy(), "body_inertia": m.body_inertia.copy(),
                  "body_subtreemass": m.body_subtreemass.copy(),
                  "gravity": m.opt.gravity.copy(), "geom_friction": m.geom_friction.copy(),
                  "motor_noise": np.array([physics.motor_noise]),
                  "grip_limits": np.array([] if limits is None else [limits.torque, limits.force])}
        return {"sim": sim, "body_pos": m.body_pos.copy(), "eq_data": m.eq_data.copy(), "random_keys": keys.copy(),
                # a hand grip's moment limit lives in the model: the held hands' tendons and wrists
                "tendon_frictionloss": m.tendon_frictionloss.copy(),
                "actuator_forcerange": m.actuator_forcerange.copy(),
                "random": np.array([pos, has_gauss, gauss], dtype=float), "grab_offset": physics._grab_offset.copy(),
                "counters": np.array([self._step_count, self._reset_next_step, task._progress], dtype=np.int64),
                **loads, **varied, **{f"task/{k}": v for k, v in extra.items()}}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        physics, task = self._physics, self._task
        m, d = physics.model.ptr, physics.data.ptr
        m.body_pos[:] = state["body_pos"]
        m.eq_data[:] = state["eq_data"]
        m.tendon_frictionloss[:] = state["tendon_frictionloss"]
        m.actuator_forcerange[:] = state["actuator_forcerange"]
        physics._grab_offset[:] = state["grab_offset"]
        m.body_mass[:], m.body_inertia[:] = state["body_mass"], state["body_inertia"]
        m.body_subtreemass[:] = state["body_subtreemass"]
        m.opt.gravity[:], m.geom_friction[:] = state["gravity"], state["geom_friction"]
        physics.motor_noise = float(state["motor_noise"][0])
        if physics.scene.grip_limits is not None:
            torque, force = (float(x) for x in state["grip_limits"])
            physics.scene.grip_limits = dataclasses.replace(physics.scene.grip_limits, torque=torque, force=force)
        physics.noise_random = task.random if physics.motor_noise else None
        physics.new_episode_loads()  # the monitor of these limits, the stepper of this noise
        if physics.grip_monitor is not None:
            physics.grip_monitor.set_state(state["grip_loads"])
        mj.mj_setState(m, d, np.asarray(state["sim"], dtype=float), mj.mjtState.mjSTATE_INTEGRATION)
        pos, has_gauss, gauss = state["random"]
        task.random.set_state(("MT19937", np.asarray(state["random_keys"], dtype=np.uint32), int(pos),
                               int(has_gauss), float(gauss)))
        self._step_count, reset_next, task._progress = (int(x) for x in state["counters"])
        self._reset_next_step = bool(reset_next)
        if isinstance(task, StanceClimb):
            task.set_extra_state(physics, {k[5:]: v for k, v in state.items() if k.startswith("task/")})
            physics.goal = None if task.finished else task.moves[task._progress].target
        else:
            sequence = task.route.sequence
            physics.goal = sequence[task._progress] if task._progress < len(sequence) else None
        mj.mj_forward(m, d)  # the derived fields (positions) of the restored state
        physics._version += 1
        physics._holds = physics._grips_key = None


REWARD_MATERIALS = {"self": "link", "effector": "hand", "target": "hold"}
"""dm_control's reward-coloured materials (``suite.base``) and the scene material each replaces."""
REWARD_HIGHLIGHT = {"self": (0.3, 0.75, 0.45, 1.0), "effector": (1.0, 0.8, 0.2, 1.0), "target": (1.0, 0.85, 0.1, 1.0)}


def colour_by_reward(scene: Scene, target: str) -> None:
    """Give ``scene`` dm_control's reward materials: links ``self``, hands ``effector``, hold ``target``.

    Each material and its ``_default`` have the colour of the scene material it replaces
    (so nothing looks different until the reward is visualised); ``_highlight`` is the
    colour at reward 1 (``suite.base`` blends by ``reward ** 4``). Only materials change, so
    every element id (and every index the :class:`Scene` holds) stays as it was.
    """
    spec = scene.spec
    for name, replaced in REWARD_MATERIALS.items():
        rgba = np.array(spec.material(replaced).rgba)
        for suffix, colour in (("", rgba), ("_default", rgba), ("_highlight", REWARD_HIGHLIGHT[name])):
            spec.add_material(name=name + suffix, rgba=colour)
    for geom in spec.geoms:
        if geom.material in ("link", "hand"):
            geom.material = "self" if geom.material == "link" else "effector"
    spec.geom(mj_name("hold", target)).material = "target"
    scene.model = spec.compile()


def environment(agent: Agent, route: Route, layout: Callable[[np.random.RandomState], dict] | None,
                time_limit: float, random: int | np.random.RandomState | None,
                environment_kwargs: dict | None, physics_class: type[Physics] = Physics,
                scene_options: SceneOptions | None = None, reward_target: str | None = None,
                grip: str = "weld") -> Environment:
    """An :class:`Environment` stepping at the agent's control rate (``agent.control_dt``).

    ``grip``: the grip kind of the scene (``weld``, ``pin`` or the honest ``hand``, whose moment
    on the hold is bounded: stick_mj.world.grips; its default limits), unless ``scene_options`` say.
    A route with ``stances`` is a :class:`StanceClimb` (its servos at the stance climber's
    ``StanceOptions.kp``), else a :class:`Climb`.

    ``reward_target``: the hold coloured by the reward when ``task.visualize_reward`` is on
    (``None``: the task cannot visualise its reward).
    """
    if scene_options is None:
        scene_options = SceneOptions(grip=grip, **({"kp": StanceOptions().kp} if route.stances else {}))
    scene = build_scene(agent, route, scene_options)
    if reward_target is not None:
        colour_by_reward(scene, reward_target)
    physics = physics_class.from_scene(scene)
    if route.stances:
        task = StanceClimb(route, agent, layout, random=random, reward_colours=reward_target is not None)
    else:
        task = Climb(route, layout, random=random, reward_colours=reward_target is not None)
    kwargs = dict(environment_kwargs or {})
    if "n_sub_steps" not in kwargs:
        kwargs.setdefault("control_timestep", agent.control_dt)
    return Environment(physics, task, time_limit=time_limit, **kwargs)
