"""The climbing tasks every domain of the suite shares (dm_control style): :class:`Climb` (hands take
turns along a route's holds: grasping by the physics rule, matching hands, reward, termination),
:class:`StanceClimb` (four_limb: a route of stances, feet standing on ledges), and the
:class:`Environment` around a :class:`~tasks.climbing_physics.Physics` that :func:`environment`
builds. Hold positions are read from the simulation (a task's ``layout`` moves them every
episode), never from the route file. The rules, their constants and the reasons are docs/tasks.md's.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
from collections.abc import Callable

import dm_env
import mujoco as mj
import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from stick_mj.climbers.hanging_poses import balanced
from stick_mj.planning.stance_planner import StanceOptions, StancePlanner, start_pose
from stick_mj.simulation.scene import Scene, SceneOptions, build_scene, effector_point, mj_name
from stick_mj.simulation.stance_bodies import foot_ledges, foot_stands
from stick_mj.world.agents import Agent
from stick_mj.world.grips import default_limits
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import FALL_DISTANCE, SLACK, fallen
from stick_mj.world.stances import route_stances, stance_moves
from tasks.climbing_physics import Physics

HANG_CENTRE = -0.5 * math.pi
HANG_SPREAD = 0.6
RANGE_MARGIN = 0.1
HAND_SPREAD = 0.5 * math.pi
MIN_START_DISTANCE = 0.1
POSE_DRAWS = 100


_GAUSSIAN_SCALE = math.sqrt(-2.0 * math.log(0.1))


def reach_tolerance(distance: float, margin: float) -> float:
    """``rewards.tolerance(distance, bounds=(0, SLACK), margin=margin)`` (gaussian, 0.1 at the
    margin) on a scalar: 1 within ``SLACK``, else ``exp(-(s (distance - SLACK) / margin)^2 / 2)``
    with ``s = sqrt(-2 ln 0.1)``; math on a float instead of dm_control's arrays (~20 us)."""
    if distance <= SLACK:
        return 1.0
    x = (distance - SLACK) / margin * _GAUSSIAN_SCALE
    return math.exp(-0.5 * x * x)


def placed_route(route: Route, physics: Physics) -> Route:
    """``route`` with its holds where the episode put them (read from the simulation)."""
    return dataclasses.replace(route, holds={h: tuple(physics.hold_position(h).tolist()) for h in route.holds})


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
        self._box: tuple | None = None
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

    def _pose_box(self, physics: Physics, rooting: Rooting) -> tuple[np.ndarray, np.ndarray, str]:
        """The box the initial pose is drawn from (each joint's range inset by ``RANGE_MARGIN`` of
        it, the unbounded first joints the hanging window) and the free effector: the same every
        episode of a rooting, so computed once."""
        cached = self._box
        if cached is None or cached[0] is not rooting:
            first = rooting.first_joint  # the only unbounded joints: they get the hanging window
            lo, hi = np.where(first, 0.0, rooting.lo), np.where(first, 0.0, rooting.hi)
            lo, hi = lo + RANGE_MARGIN * (hi - lo), hi - RANGE_MARGIN * (hi - lo)
            lo = np.where(first, HANG_CENTRE - HANG_SPREAD, lo)
            hi = np.where(first, HANG_CENTRE + HANG_SPREAD, hi)
            free = next(e for e in physics.scene.effectors if e not in self._route.start)
            cached = self._box = (rooting, lo, hi, free)
        return cached[1:]

    def _initial_pose(self, physics: Physics, rooting: Rooting, pivot: np.ndarray) -> np.ndarray:
        lo, hi, free = self._pose_box(physics, rooting)
        n_eff = len(physics.scene.effectors)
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
        """Joint state, and positions relative to the pivot's hold (docs/tasks.md, *What the agent sees and does*)."""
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


_SET_ACTION = Climb.before_step
"""Climb's ``before_step`` (``set_action``), which ``Environment.step`` makes in C with the physics
step; a task that overrides it (or a patch of it) is called instead."""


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
      (:meth:`~stick_mj.planning.stance_planner.StancePlanner.may_start`, the statics LP);
    - a moving **hand grips** its target hold once within ``SLACK`` of it (the other grips stay);
    - a moving **foot's** new hold's ledge lets it touch once the foot is over it, its old ledge
      stops once the foot has left it (:func:`~stick_mj.simulation.stance_bodies.foot_ledges`, the climber's
      own rule); the foot **stands** when it touches within twice ``SLACK`` of its stand point
      (:func:`~stick_mj.simulation.stance_bodies.foot_stands`).

    Progress is moves done; the reward's distance is the moving effector's to where it goes
    (a foot: its stand point on the hold). The ``grips`` observation flags every effector
    that holds (a hand gripping, a foot standing). Falling: nothing held or a grip slipped.
    """

    def __init__(self, route: Route, agent: Agent, *, layout: Callable[[np.random.RandomState], dict] | None = None,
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
        return placed_route(self._route, physics)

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
        # the template's torso and the first draw about it in one batch of the (elementwise)
        # pose: the draw comes first from the random state, as nothing else draws before it
        shift, turn = self.random.uniform(-START_SHIFT, START_SHIFT, 2), self.random.uniform(-START_TURN, START_TURN)
        qs, roots, ok = poser.pose(np.stack([neck0, neck0 + shift]), np.array([angle0, angle0 + turn]), points, free)
        if not ok[0]:
            q0, root0 = start_pose(self.planner, route, np.random.default_rng(0))
            neck0, angle0 = poser.torso_of(q0, root0)
            qs, roots, ok = poser.pose((neck0 + shift)[None], np.array([angle0 + turn]), points, free)
        else:
            q0, root0, qs, roots, ok = qs[0], roots[0], qs[1:], roots[1:], ok[1:]
        for _ in range(POSE_DRAWS - 1):  # the other draws while none fits
            if ok[0]:
                break
            neck = neck0 + self.random.uniform(-START_SHIFT, START_SHIFT, 2)
            angle = angle0 + self.random.uniform(-START_TURN, START_TURN)
            qs, roots, ok = poser.pose(neck[None], np.array([angle]), points, free)
        q, root = (qs[0], roots[0]) if ok[0] else (q0, root0)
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
            off, on = foot_ledges(physics.effector_xz(e), point, touching=scene.foot_force(m, d, e) > 0.0,
                                  source_on=(e, move.source) in self._ledges,
                                  target_on=(e, move.target) in self._ledges)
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

    def reset(self) -> dm_env.TimeStep:
        """``control.Environment.reset``: the same calls in the same order, without the context
        manager of ``physics.reset_context`` and without its forward of the model's reset state,
        which the tasks' ``initialize_episode`` overwrites unread (:meth:`Physics.reset_data`)."""
        self._reset_next_step = False
        self._step_count = 0
        task, physics = self._task, self._physics
        physics.reset_data()
        task.initialize_episode(physics)
        physics.after_reset()
        observation = task.get_observation(physics)
        if self._flat_observation:
            observation = control.flatten_observation(observation)
        return _time_step((dm_env.StepType.FIRST, None, None, observation))

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        """``control.Environment.step``: the same calls of the task and the physics in the same
        order and the same time steps, with the attributes read once."""
        if self._reset_next_step:
            return self.reset()
        task, physics = self._task, self._physics
        if type(task).before_step is _SET_ACTION:  # (Climb's own): with the step, one call into C
            physics.act_and_step(action, self._n_sub_steps)
        else:
            task.before_step(action, physics)
            physics.step(self._n_sub_steps)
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


def environment(agent: Agent, route: Route, *, time_limit: float, random: int | np.random.RandomState | None,
                layout: Callable[[np.random.RandomState], dict] | None = None,
                environment_kwargs: dict | None = None, physics_class: type[Physics] = Physics,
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
        task = StanceClimb(route, agent, layout=layout, random=random, reward_colours=reward_target is not None)
    else:
        task = Climb(route, layout, random=random, reward_colours=reward_target is not None)
    kwargs = dict(environment_kwargs or {})
    if "n_sub_steps" not in kwargs:
        kwargs.setdefault("control_timestep", agent.control_dt)
    return Environment(physics, task, time_limit=time_limit, **kwargs)
