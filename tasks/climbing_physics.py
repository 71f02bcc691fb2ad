"""The climbing ``Physics`` every domain of the task suite shares (dm_control style): the scene in a
dm_control Physics, the physics step with its grips, the normalised actions, the observation and the
state of grips and holds a task reads (docs/tasks.md, *What the agent sees and does*).
"""

from __future__ import annotations

import collections
import ctypes
import math
import struct

import mujoco as mj
import numpy as np
from absl import logging
from dm_control import mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control

from stick_mj.simulation import native
from stick_mj.simulation.body import Event, EventLog
from stick_mj.simulation.grip_monitor import GripMonitor
from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import AGENT_Y, Scene, mj_name
from stick_mj.world.kinematics import Rooting
from stick_mj.world.rules import pivot_side, planar_slip, wrong_side

UNBOUNDED_SPAN = math.pi
"""Half-width of the target window of an unbounded joint around its current angle, rad."""


REWARD_MARGIN = 0.5
"""Distance at which the reach term of the reward has dropped to 0.1, in total lengths."""


OBSERVATION_KEYS = ("joint_angles", "joint_velocities", "effectors", "com", "goal", "grips")

_NO_ACTUATION = int(mj.mjtDisableBit.mjDSBL_ACTUATION)
_C_ACTIONS = (np.dtype(np.float32), np.dtype(np.float64))
"""Action dtypes C maps (their values are doubles exactly); numpy converts any other."""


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
    _gathered_version = -1  # the _version at which the C step last read the frame's state
    _frame = None
    _m = None  # the model's and data's pointers, set by _index
    motor_noise = 0.0
    """Standard deviation of a Gaussian torque on every actuated joint at every physics step,
    N m (:class:`~stick_mj.simulation.physics_step.PhysicsStep`), drawn from ``noise_random``; taken up by
    the next episode (:meth:`new_episode_loads`)."""
    noise_random: np.random.RandomState | None = None
    action_span: float | None = None
    """None: an action maps onto a bounded joint's range (docs/tasks.md, *Actions*); else every joint's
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
        # the same action map and gather for C (physics_step.c's control_io), one call a step
        self._io_arrays = (np.array(self._ctrl_gain, dtype=float), np.array(self._ctrl_mid, dtype=float),
                           np.array(added, dtype=np.intc), np.zeros(m.nu), np.array(self._gather, dtype=np.intc))
        gain, mid, adds, action, gather = self._io_arrays
        self._io = io = native.ControlIO(m=m._address, d=d._address, g=None, ngather=len(gather),
                                         base=self._state.ctypes.data)
        for name, array in (("gain", gain), ("mid", mid), ("added", adds), ("action", action), ("gather", gather),
                            ("gathered", self._gathered_head)):
            setattr(io, name, array.ctypes.data_as(type(getattr(io, name))))
        lib = native.library()
        self._control = (ctypes.addressof(io), lib.stick_control_step, lib.stick_set_action, action.__setitem__,
                         (m.nu,))
        self._grips_key, self._grip = None, None
        self._frame = self._holds = None
        self._gathered_version = -1
        self._new_stepper()

    def step(self, nstep: int = 1) -> None:
        """dm_control's legacy step (``mj_step2``, ``nstep - 1`` ``mj_step`` s, ``mj_step1``, so
        the position-dependent fields match ``qpos`` after it) with the pointers looked up once;
        dm_control's own for RK4 models or ``legacy_step = False``."""
        self.act_and_step(None, nstep)

    def act_and_step(self, action: np.ndarray | None, nstep: int) -> None:
        """:meth:`set_action` of ``action`` (None: the targets as they are), then :meth:`step`: one call
        into C (``stick_control_step``: the action map, the substeps with the grips' rule, ``mj_step1``,
        dm_control's check of the warnings and the read of the next :meth:`frame`'s state) unless
        the step is dm_control's own or has motor noise; Python finishes a step at which a grip broke."""
        self._version += 1
        if not self.plain_step() or self._stepper.motor_noise:
            if action is not None:
                self.set_action(action)
            if not self.plain_step():
                return super().step(nstep)
            before = self._warnings_list()  # dm_control's check_invalid_state without the context manager
            self._stepper.run(nstep, split=True)  # the noise drawn for every physics step
            mj.mj_step1(self._m, self._d)
            self.check_warnings(before)
            return
        address, control_step = self._control[:2]
        act = action is not None and self._action_in(action)
        if action is not None and not act:  # (another dtype or shape: numpy's conversions)
            self.set_action(action)
        done = control_step(address, act, nstep)
        if self._io.finished:
            self._gathered_version = self._version
            return
        before = list(self._io.warnings)
        self._stepper.resume(done, nstep)  # a grip broke: let go and do the rest (or only check the warnings)
        self.check_warnings(before)

    def _action_in(self, action: np.ndarray) -> bool:
        """Whether ``action`` is one C maps (``nu`` float32 or float64), copied into its input if so;
        any other is :meth:`set_action`'s Python's, as numpy converts it."""
        if isinstance(action, np.ndarray) and action.shape == self._control[4] and action.dtype in _C_ACTIONS:
            self._control[3](slice(None), action)
            return True
        return False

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
        self._io.g = self._stepper.batch_entry()[2] or None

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
        """``mj_forward`` and dm_control's check of the warnings it raised, without its context manager."""
        self._version += 1
        if self._m is None:  # (dm_control's constructor forwards before the look-ups exist)
            return super().forward()
        before = self._warnings_list()
        mj.mj_forward(self._m, self._d)
        self.check_warnings(before)

    def reset(self, keyframe_id: int | None = None) -> None:
        """dm_control's reset (``mj_resetData``, then a forward with the actuation disabled), its
        context managers spelled out."""
        self._version += 1
        if keyframe_id is not None or self._m is None:
            return super().reset(keyframe_id)
        mj.mj_resetData(self._m, self._d)
        self._forward_unactuated()

    def reset_data(self) -> None:
        """``mj_resetData`` without :meth:`reset`'s forward, for a reset whose task then writes the
        episode's state and forwards it (``Environment.reset``): the derived fields of the model's
        reset state would be overwritten unread (the task computes the positions it reads itself)."""
        self._version += 1
        mj.mj_resetData(self._m, self._d)

    def after_reset(self) -> None:
        """dm_control's: a forward with the actuation disabled."""
        if self._m is None:
            return super().after_reset()
        self._forward_unactuated()

    def _forward_unactuated(self) -> None:
        """:meth:`forward` under dm_control's ``model.disable('actuation')``: the flag set, then restored."""
        opt = self._m.opt
        flags = opt.disableflags
        opt.disableflags = flags | _NO_ACTUATION
        try:
            self.forward()
        finally:
            opt.disableflags = flags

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
        """Actuator targets of a normalised action (docs/tasks.md, *Actions*)."""
        ctrl = np.empty(self.model.nu)
        self.set_action(action, ctrl)
        return ctrl

    def set_action(self, action: np.ndarray, out: np.ndarray | None = None) -> None:
        """``data.ctrl = action_to_ctrl(action)``, written in place (into ``out`` instead if given)."""
        # out = gain * clip(a, -1, 1) + mid + the angle (unbounded joints), on Python floats: for
        # a handful of actuators a few numpy calls cost more than the arithmetic. A bounded joint adds
        # the 0.0 after qpos, which changes no value (its gain * a + mid is never -0.0)
        if out is None and self._action_in(action):  # the same expression in C
            self._control[2](self._control[0])
            return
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
        if physics._gathered_version != self.version:  # (else the C step has just read it)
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


class SuiteBodyState(EventLog):
    """The state half of a :class:`~stick_mj.simulation.body.Body` in a suite environment, read off
    its :class:`Physics` (``self.physics``): time, positions, grips, the MjData to render, and the
    environment's grasps and releases, seen between two reads (:meth:`note_grips`), as events."""

    physics: Physics

    def start_events(self) -> None:
        """The grips held now are the climb's first events (grasps at the current time)."""
        self._grips = self.physics.active_holds()
        self._events = [Event("grasp", e, h, self.time) for e, h in self._grips.items()]

    def note_grips(self) -> None:
        """Events of the grips the environment took or let go of since the last call."""
        grips, t = self.physics.active_holds(), self.time
        self._events += [Event("release", e, h, t) for e, h in self._grips.items() if grips.get(e) != h]
        self._events += [Event("grasp", e, h, t) for e, h in grips.items() if self._grips.get(e) != h]
        self._grips = grips

    @property
    def time(self) -> float:
        return float(self.physics.data.time)

    def effector_position(self, node: str) -> np.ndarray:
        return self.physics.effector_position(node)

    def com(self) -> np.ndarray:
        return self.physics.center_of_mass()

    def grips(self) -> dict[str, str]:
        return self.physics.active_holds()

    def stands(self) -> dict[str, str]:
        return {}

    def view(self) -> mj.MjData:
        return self.physics.data.ptr
