"""Watch and steer a climb live in MuJoCo's own viewer (``stick-mj view``).

:class:`LiveClimb` runs the climb of ``stick-mj climb``, any climber of the registry on the physics
body it climbs with (:func:`~stick_mj.climbers.registry.make_climb`: the route follower's report
controllers, the hanging and model-predictive climbers on a
:class:`~stick_mj.simulation.physics_body.PhysicsBody`, the stance climber on its stance body), in
``mujoco.viewer.launch_passive`` on the scene's own model and MjData: this thread steps the
physics, the viewer's thread draws it. The climb is the one loop
(:func:`~stick_mj.climbers.loop.run_climb`) with the viewer as one of its observers, which paces
the simulation against the wall clock (real time times a speed factor), syncs the viewer and
handles the keys; pausing blocks inside the observer, so nothing of the loop is duplicated. When the
route is over (finished, stuck, diverged) the body keeps being servoed to its last reference pose, so
it can still be pulled about.

**Free-goal mode** (the original's manual examples; the route follower's report controllers only,
other climbers log a one-line refusal and climb on): the free hand's goal is a point the user
moves (WASD, ``GOAL_STEP`` per press) or puts on the wall with a left double-click; for a
tree agent IJKL move the neck goal (the planner's neck-goal source places it until the user
moves it). Every change re-solves the planner (a new task and its global phase, as a new
move of the route does) and every tick is one planner tick realised by the backend, without
grasping. Leaving the mode gives the route's move back its own goal.

**Perturbations**: the viewer's own drag (double-click a body to select it, then Ctrl + right
drag) writes ``data.xfrc_applied`` at each sync; it acts on the physics during the next
control tick's substeps. MuJoCo's reset (Backspace, or the Reset button) resets the MjData
behind the backend's back (no grip, the start of a fall): it is detected after the sync and
the climb is started over properly.

Overlays are decoration geoms in the viewer's ``user_scn`` (the video's route, goal, COM and
reached holds, :func:`stick_mj.visual.video.decorate`, plus the held holds and the neck goal) and
text in its corners: the run's state and the key table :data:`KEYS`. MuJoCo's viewer binds
render and visual flags to letters (W wireframe, S shadow, D static bodies, ...); a key this
module handles has such a flag put back, so WASD/IJKL steer instead of restyling the scene.
Events go to stdout as ``view: ...`` lines (a transcript for scripts and tests).

The viewer needs GLFW and a display (X11 ``DISPLAY``; ``MUJOCO_GL=glfw``): without one,
:func:`check_display` raises a one-line :class:`~stick_mj.infra.exceptions.ViewerError`.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from stick_mj.climbers.base import Climber
from stick_mj.climbers.follower import RouteFollower
from stick_mj.climbers.loop import Observer, run_climb
from stick_mj.climbers.observers import Grasped, route_points
from stick_mj.climbers.registry import check_climber, make_climb, make_climber
from stick_mj.commands.keymap import GOAL_STEP, KEYS, SPEEDS
from stick_mj.infra.exceptions import ViewerError, field_error
from stick_mj.planning.planner import CONTROLLERS
from stick_mj.simulation.body import JointStep
from stick_mj.simulation.scene import AGENT_Y, SceneOptions, mj_name
from stick_mj.simulation.servo import PhysicsOptions
from stick_mj.visual.video import CAMERAS, Overlay, decorate
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route

SYNC_PERIOD = 1 / 20
"""Least wall time between two viewer syncs, s: a sync waits for the viewer's thread, which draws
slowly in software GL, so syncing at every control tick (50 Hz) would hold the climb back."""
MAX_LAG = 0.2
"""A simulation this far behind the wall clock (s) is re-synced instead of catching up."""
GRIP_RGBA = np.array([1.0, 0.5, 0.1, 1.0], dtype=np.float32)
NECK_RGBA = np.array([0.3, 0.9, 0.9, 1.0], dtype=np.float32)

_MOVES = {ord("W"): (0.0, 1.0), ord("A"): (-1.0, 0.0), ord("S"): (0.0, -1.0), ord("D"): (1.0, 0.0)}
_NECK_MOVES = {ord("I"): (0.0, 1.0), ord("J"): (-1.0, 0.0), ord("K"): (0.0, -1.0), ord("L"): (1.0, 0.0)}
_SPACE, _PERIOD, _MINUS, _EQUAL = 32, 46, 45, 61
_CAMERA, _FREE = ord("C"), ord("G")
_HANDLED = {_SPACE, _PERIOD, _MINUS, _EQUAL, _CAMERA, _FREE, *_MOVES, *_NECK_MOVES}
FLAG_GUARD = 1.0
"""Seconds around one of our keys during which the viewer's flags bound to our letters are held, s."""


def check_viewable(controller: str, agent: Agent, route: Route) -> None:
    """A one-line error unless ``controller`` is a climber of the registry that climbs ``route`` with
    ``agent`` (``ppo`` is watched in a suite task instead)."""
    if controller == "ppo":
        raise field_error(ViewerError, "--controller", "controller", controller,
                          "a learned policy acts in a suite task: watch it with `stick-mj view --task DOMAIN/TASK "
                          "--policy FILE` (dm_control's viewer)")
    check_climber(controller, agent, route)


def check_display() -> None:
    """Raise :class:`ViewerError` (one line) unless GLFW can open windows on this machine."""
    hint = "run on a machine with a display (or under Xvfb), or write a video with `stick-mj climb --video FILE`"
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise ViewerError(f"stick-mj view needs a display: DISPLAY is not set (MUJOCO_GL=glfw); {hint}")
    import glfw

    glfw.ERROR_REPORTING = "ignore"  # the reason is reported below, in one line
    if not glfw.init():
        raise ViewerError(f"stick-mj view needs a display: GLFW cannot open DISPLAY={os.environ.get('DISPLAY')!r} "
                          f"(MUJOCO_GL=glfw); {hint}")
    glfw.ERROR_REPORTING = "warn"


def _shortcut_flags(key: int) -> tuple[list[int], list[int]]:
    """The viewer's visual and render flags bound to the letter ``key`` (mjVISSTRING / mjRNDSTRING)."""
    char = chr(key) if 32 < key < 127 else ""
    vis = [i for i, (_, _, k) in enumerate(mujoco.mjVISSTRING) if char and k == char]
    rnd = [i for i, (_, _, k) in enumerate(mujoco.mjRNDSTRING) if char and k == char]
    return vis, rnd


_GUARDED = tuple(sorted({i for key in _HANDLED for i in _shortcut_flags(key)[k]}) for k in (0, 1))
"""Indices of the visual and render flags that MuJoCo's viewer binds to the letters we handle."""


@dataclass(frozen=True)
class ViewOptions:
    """How the live climb starts."""

    speed: float = 1.0
    camera: str = "track"
    paused: bool = False
    show_ui: bool = False
    """Show MuJoCo's own side panels (Tab / Shift-Tab toggle them in the viewer too)."""
    shadows: bool = False
    """Shadows and reflections (off: a software-GL frame costs a fraction; the Rendering panel turns them on)."""

    def check(self) -> None:
        if self.speed not in SPEEDS:
            raise field_error(ViewerError, "--speed", "speed", self.speed,
                              f"must be one of {', '.join(f'{s:g}' for s in SPEEDS)}")
        if self.camera not in CAMERAS:
            raise field_error(ViewerError, "--camera", "camera", self.camera, f"must be one of {', '.join(CAMERAS)}")


class _Leave(Exception):
    """Raised from the tick callback to leave the climb loop (reset, free-goal mode, closing)."""


class _Watch(Observer):
    """The viewer as an observer of the climb loop: after every tick, pace, sync and handle the keys."""

    def __init__(self, live: LiveClimb):
        self.live = live

    def ticked(self, climber) -> None:
        self.live._on_tick()


class LiveClimb:
    """A climb in the passive viewer: pause, step, reset, speed, camera, free goals, perturbations."""

    def __init__(self, agent: Agent, route: Route, controller: str, seed: int = 0, max_ticks: int | None = None,
                 options: ViewOptions = ViewOptions(), scene_options: SceneOptions | None = None,
                 physics_options: PhysicsOptions | None = None, log: Callable[[str], None] | None = None):
        options.check()
        check_viewable(controller, agent, route)
        self.agent, self.route, self.controller, self.seed, self.max_ticks = agent, route, controller, seed, max_ticks
        self.options = options
        climber = make_climb(controller, agent, route, seed=seed, scene_options=scene_options,
                             physics_options=physics_options)
        self.body = climber.body
        self.model, self.data = self.body.model, self.body.data
        self.points = route_points(route)
        self._log = log or (lambda line: print(f"view: {line}", flush=True))
        self._keys: queue.SimpleQueue[int] = queue.SimpleQueue()
        self.viewer = None
        self.paused = options.paused
        self.speed = options.speed
        self.camera = options.camera
        self.ticks = 0
        """Control ticks realised since the last reset (route, free-goal and holding ticks)."""
        self.summary: dict | None = None
        """The summary of the last climb that ended (:func:`~stick_mj.climbers.loop.run_climb`'s)."""
        self.free = False
        self.hand_goal: np.ndarray | None = None
        self.neck_goal: np.ndarray | None = None
        self._neck_manual = False
        self._route_targets = None
        self._steps = 0
        self._last_click = None
        self._pulled = 0
        self._pull_peak = 0.0
        self._synced = 0.0
        self._restart(climber)

    # --- the climb ---------------------------------------------------------------------------

    def _restart(self, climber: Climber | None = None) -> None:
        """Start the climb over on the same body (or start ``climber``, new at the route's start)."""
        self.climber = climber or make_climber(self.controller, self.body, self.route, seed=self.seed)
        self.grasped = Grasped(self.route)
        self.climbing = True
        self.ended = ""
        self.ticks = 0
        self.free = False
        self.hand_goal = self.neck_goal = None
        self._route_targets = None
        self._resync()

    @property
    def follower(self) -> RouteFollower:
        """The climber as the route follower of the free-goal mode (:meth:`free_goals`)."""
        return self.climber

    def free_goals(self) -> bool:
        """Whether the climber has the free-goal mode (the route follower's report controllers); else
        the refusal is logged in one line."""
        if self.controller in CONTROLLERS:
            return True
        self._log(f"free-goal mode is the route follower's (controllers {', '.join(CONTROLLERS)}), "
                  f"not the {self.controller} climber's t={self.time:.3f}")
        return False

    def _tip(self) -> str:
        """The node the holding chain ends at (the neck of a tree agent, else the free hand)."""
        return self.follower.body.rooting.chains[0].end

    def _set_free_targets(self) -> None:
        """Re-solve the planner for the free goals (a new task and its global phase)."""
        f = self.follower
        p = f.planner
        q, pivot = f.body.reference_pose()
        p.set_state(q[None], pivot[None], f.sides[f.pivot])
        targets = [(f.reacher, self.hand_goal.copy())]
        if self._tip() != f.reacher:
            if not self._neck_manual:
                self.neck_goal = np.asarray(f.neck_goal(pivot, self.hand_goal, f.sides[f.pivot]), dtype=float)
            targets.insert(0, (self._tip(), self.neck_goal.copy()))
        f.targets = targets
        p.set_task([(node, g[None]) for node, g in targets])
        p.replan(f.rng)

    def set_free(self, on: bool, hand_goal: np.ndarray | None = None) -> None:
        """Enter or leave free-goal mode (entering: the goal is ``hand_goal`` or the current one)."""
        if on and not self.free_goals():
            return
        f = self.follower
        if on:
            if not self.free:
                self._route_targets = list(f.targets) if f.move is not None else None
                self._neck_manual = False
                goal = f.goal()
                self.hand_goal = np.array(goal if goal is not None else f.body.effector_position(f.reacher))
            if hand_goal is not None:
                self.hand_goal = np.asarray(hand_goal, dtype=float)
            self.free = True
            self._set_free_targets()
            self._log(f"free-goal on: hand goal ({self.hand_goal[0]:.3f}, {self.hand_goal[1]:.3f}) t={self.time:.3f}")
        elif self.free:
            self.free = False
            self.hand_goal = self.neck_goal = None
            if self._route_targets is not None and f.move is not None:  # the route's move gets its goal back
                p = f.planner
                q, pivot = f.body.reference_pose()
                p.set_state(q[None], pivot[None], f.sides[f.pivot])
                f.targets = self._route_targets
                p.set_task([(node, g[None]) for node, g in f.targets])
                p.replan(f.rng)
            self._log(f"free-goal off t={self.time:.3f}")

    def move_goal(self, which: str, direction: tuple[float, float]) -> None:
        """Move the free hand's (``"hand"``) or the neck's goal one step; enters free-goal mode."""
        if not self.free:
            self.set_free(True)
        if not self.free:  # (refused: not a route follower)
            return
        step = GOAL_STEP * np.asarray(direction, dtype=float)
        if which == "neck":
            if self.neck_goal is None:
                return
            self.neck_goal = self.neck_goal + step
            self._neck_manual = True
        else:
            self.hand_goal = self.hand_goal + step
        self._set_free_targets()
        goal = self.neck_goal if which == "neck" else self.hand_goal
        self._log(f"{which} goal ({goal[0]:.3f}, {goal[1]:.3f}) t={self.time:.3f}")

    @property
    def time(self) -> float:
        return self.body.time

    def _own_tick(self) -> None:
        """One tick outside the route: a planner tick towards the free goals, or holding the pose."""
        b = self.body
        if self.free:
            f = self.follower
            p = f.planner
            q, pivot = b.reference_pose()
            p.set_state(q[None], pivot[None], f.sides[f.pivot])
            p.step()
            ok = b.apply(JointStep(p.q[0] - q))
        else:
            ok = b.apply(b.idle())
        self.ticks += ok

    # --- the loop ------------------------------------------------------------------------------

    def run(self, viewer=None) -> None:
        """Open the viewer (or use ``viewer``, a ``mujoco.viewer.Handle``) and run until it is closed."""
        ui_threads: set[threading.Thread] = set()
        if viewer is None:
            from mujoco import viewer as passive  # (not `import mujoco.viewer`: it would make `mujoco` local here)

            before = set(threading.enumerate())
            viewer = passive.launch_passive(self.model, self.data, key_callback=self._keys.put,
                                                  show_left_ui=self.options.show_ui,
                                                  show_right_ui=self.options.show_ui)
            ui_threads = set(threading.enumerate()) - before
        self.viewer = viewer
        with viewer.lock():  # shadows and reflections cost several times the rest of a frame in software GL
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                viewer.user_scn.flags[flag] = self.options.shadows
        self._flags = self._seen = self._read_flags()
        self._seen_at = self._guard_until = time.perf_counter()
        self._set_camera()
        self._sync()
        self._log(f"ready t={self.time:.3f} {'paused' if self.paused else 'running'} speed {self.speed:g} "
                  f"camera {self.camera}")
        try:
            try:
                self._wait_and_handle()  # --paused: not even the first tick
            except _Leave:
                pass
            while viewer.is_running():
                if self.climbing and not self.free:
                    try:
                        summary = run_climb(self.climber, observers=[self.grasped, _Watch(self)],
                                            max_ticks=self.max_ticks)
                    except _Leave:
                        continue
                    if summary.get("reason") == "interrupted":
                        raise KeyboardInterrupt  # Ctrl-C, caught by the loop: close the viewer
                    self.climbing, self.summary = False, summary
                    self.ended = "finished" if summary["reached_finish"] else (summary.get("reason") or "ended")
                    self._log(f"climb ended: {self.ended} t={self.time:.3f} holds {summary['holds_reached']}/"
                              f"{summary['holds_total']}")
                else:
                    try:
                        self._wait_and_handle()
                        self._own_tick()
                        self._after_tick()
                    except _Leave:
                        continue
        finally:
            self._log(f"closed t={self.time:.3f} ticks {self.ticks}")
            viewer.close()
            for thread in ui_threads:  # the window is gone before GLFW terminates at exit (else a crash)
                thread.join(timeout=10)

    def _on_tick(self) -> None:
        self.ticks += 1
        self._after_tick()
        if self.free or not self.viewer.is_running():
            raise _Leave
        self._wait_and_handle()

    def _after_tick(self) -> None:
        self._pace()
        if time.perf_counter() - self._synced >= SYNC_PERIOD:
            self._sync()

    def _wait_and_handle(self) -> None:
        """Handle the keys and clicks; while paused, keep the viewer alive until a tick is wanted."""
        while True:
            if not self.viewer.is_running():
                raise _Leave
            step = self._handle_input()
            if not self.paused or step:
                return
            time.sleep(1 / 60)
            self._sync()
            self._resync()

    def _handle_input(self) -> bool:
        """Apply the pending keys and a new wall double-click; True if a single step was asked for."""
        step = False
        while True:
            try:
                key = self._keys.get_nowait()
            except queue.Empty:
                break
            if key in _HANDLED:
                self._guard_until = time.perf_counter() + FLAG_GUARD
            step |= self._key(key)
        click = self._wall_click()
        if click is not None:
            self.set_free(True, click)
        return step

    def _key(self, key: int) -> bool:
        if key == _SPACE:
            self.paused = not self.paused
            self._resync()
            self._log(f"{'paused' if self.paused else 'resumed'} t={self.time:.3f} {self._hand()}")
        elif key == _PERIOD:
            if self.paused:
                self._log(f"step t={self.time:.3f}")
                return True
            self.paused = True
            self._log(f"paused t={self.time:.3f} {self._hand()}")
        elif key in (_MINUS, _EQUAL):
            k = SPEEDS.index(self.speed) + (1 if key == _EQUAL else -1)
            self.speed = SPEEDS[min(max(k, 0), len(SPEEDS) - 1)]
            self._resync()
            self._log(f"speed {self.speed:g}")
        elif key == _CAMERA:
            self.camera = CAMERAS[(CAMERAS.index(self.camera) + 1) % len(CAMERAS)]
            self._set_camera()
            self._log(f"camera {self.camera}")
        elif key == _FREE:
            was = self.free
            self.set_free(not self.free)
            if was and not self.free and self.climbing:
                raise _Leave  # back into the climb loop
        elif key in _MOVES:
            self.move_goal("hand", _MOVES[key])
        elif key in _NECK_MOVES:
            self.move_goal("neck", _NECK_MOVES[key])
        if self.free and self.climbing and key in (_FREE, *_MOVES, *_NECK_MOVES):
            raise _Leave  # out of the climb loop: free-goal ticks do not grasp
        return False

    def _hand(self) -> str:
        """The reaching hand of a route follower and where it is (else the centre of mass)."""
        c = self.climber
        if isinstance(c, RouteFollower):
            x, z = c.body.effector_position(c.reacher)
            return f"{c.reacher} ({x:.3f}, {z:.3f})"
        x, z = c.body.com()
        return f"com ({x:.3f}, {z:.3f})"

    def _wall_click(self) -> np.ndarray | None:
        """The wall point (x, z) of a new left double-click on the wall or a hold, else None."""
        pert = self.viewer.perturb
        body = int(pert.select)
        click = (body, *np.round(pert.localpos, 9))
        if click == self._last_click:
            return None
        self._last_click = click
        holds = {mj_name("hold", h) for h in self.body.scene.holds}
        if body != 0 and self.model.body(body).name not in holds:
            self._log(f"selected {self.model.body(body).name} t={self.time:.3f}")
            return None  # a body of the agent: selected for dragging
        if body == 0 and not np.any(pert.localpos):
            return None
        d = self.data
        point = d.xpos[body] + d.xmat[body].reshape(3, 3) @ pert.localpos
        return np.array([point[0], point[2]])

    # --- viewer plumbing ---------------------------------------------------------------------

    def _read_flags(self) -> np.ndarray:
        vis, rnd = _GUARDED
        return np.concatenate([np.array(self.viewer.opt.flags)[vis], np.array(self.viewer.user_scn.flags)[rnd]])

    def _guard_flags(self) -> None:
        """Put back the viewer's flags bound to our letters, toggled by MuJoCo's shortcuts (after a sync).

        The viewer toggles a flag when it sees the key, and hands us the key a little later: a
        flag state counts as the user's only once it has been stable for ``FLAG_GUARD`` seconds
        with none of our keys pressed; within ``FLAG_GUARD`` of one of our keys it is enforced.
        A render flag is written into ``user_scn``, whose changes the viewer adopts at the next sync.
        """
        flags, now = self._read_flags(), time.perf_counter()
        if now < self._guard_until:
            if not np.array_equal(flags, self._flags):
                vis, rnd = _GUARDED
                with self.viewer.lock():
                    self.viewer.opt.flags[vis] = self._flags[: len(vis)]
                    self.viewer.user_scn.flags[rnd] = self._flags[len(vis):]
            return
        if not np.array_equal(flags, self._seen):
            self._seen, self._seen_at = flags, now
        elif now - self._seen_at > FLAG_GUARD:
            self._flags = flags

    def _set_camera(self) -> None:
        with self.viewer.lock():
            cam = self.viewer.cam
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = self.model.camera(self.camera).id

    def _resync(self) -> None:
        self._wall0, self._sim0 = time.perf_counter(), self.time

    def _pace(self) -> None:
        """Sleep until the wall clock catches up with ``speed`` times the simulated time."""
        ahead = self._wall0 + (self.time - self._sim0) / self.speed - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -MAX_LAG:
            self._resync()

    def _overlay(self) -> Overlay:
        c = self.climber
        goal = self.hand_goal if self.free else c.goal()
        held = [*c.body.grips().values(), *c.body.stands().values()]
        marks = [(self.route.position(h), 1.0, GRIP_RGBA) for h in held]
        if self.free and self.neck_goal is not None:
            marks.append((tuple(self.neck_goal), 1.2, NECK_RGBA))
        return Overlay(goal=None if goal is None else tuple(goal), com=tuple(c.body.com()),
                       reached=self.grasped.points, marks=marks)

    def _texts(self) -> list:
        c = self.climber
        reached, total = c.progress()
        state = "paused" if self.paused else "running"
        mode = "free goal" if self.free else ("route" if self.climbing else f"route {self.ended}")
        goal = None if self.free else c.goal()
        hold = "-" if goal is None else f"({goal[0]:.2f}, {goal[1]:.2f})"
        if isinstance(c, RouteFollower) and c.move is not None and not self.free:
            hold = c.move.hold
        left = "\n".join([f"{self.agent.name}  {self.controller}", "time", "speed", "holds", "goal", "mode"])
        right = "\n".join([state, f"{self.time:.2f} s  ({self.ticks} ticks)", f"{self.speed:g}x",
                           f"{reached}/{total}", hold, mode])
        keys, actions = "\n".join(KEYS), "\n".join(KEYS.values())
        grid = mujoco.mjtGridPos
        return [(None, grid.mjGRID_TOPLEFT, left, right),
                (mujoco.mjtFontScale.mjFONTSCALE_100, grid.mjGRID_BOTTOMLEFT, keys, actions)]

    def _sync(self) -> None:
        """Draw the overlays, sync the viewer, and start over if MuJoCo's own reset fired."""
        v = self.viewer
        if not v.is_running():
            raise _Leave
        scn = v.user_scn
        scn.ngeom = 0
        decorate(scn, self.points, self._overlay(), AGENT_Y)
        if self._steps % 5 == 0:
            v.set_texts(self._texts())
        self._steps += 1
        before = (self.time, self.data.eq_active.copy())
        v.sync()
        self._synced = time.perf_counter()
        self._guard_flags()
        pulled = int(v.perturb.select) if v.perturb.active else 0
        if pulled:
            self._pull_peak = max(self._pull_peak, float(np.linalg.norm(self.data.xfrc_applied[pulled, :3])))
        if pulled != self._pulled:
            if pulled:
                self._log(f"pull {self.model.body(pulled).name} t={self.time:.3f}")
            else:
                self._log(f"pull released t={self.time:.3f} peak force {self._pull_peak:.2f} N")
                self._pull_peak = 0.0
            self._pulled = pulled
        if self.time < before[0] or not np.array_equal(self.data.eq_active, before[1]):
            self._log(f"viewer reset at t={before[0]:.3f}: the climb starts over")
            self._restart()
            raise _Leave


def view(agent: Agent, route: Route, controller: str, seed: int = 0, max_ticks: int | None = None,
         options: ViewOptions = ViewOptions()) -> None:
    """``stick-mj view``: the live climb until the window is closed (needs a display)."""
    options.check()
    check_viewable(controller, agent, route)
    check_display()
    LiveClimb(agent, route, controller, seed, max_ticks, options).run()


def view_task(domain: str, task: str, controller: str, seed: int = 0, policy_file: str | None = None) -> None:
    """``stick-mj view --task DOMAIN/TASK [--policy FILE]``: dm_control's viewer on a suite task,
    the planner acting, or a trained policy (``tasks.learned``, e.g. from ``train.ppo``)."""
    learned = None
    if policy_file is not None:  # a bad file or a policy of another task fails before any window
        from tasks.learned import LearnedPolicy

        learned = LearnedPolicy.load(policy_file)
        if (learned.domain, learned.task) != (domain, task):
            raise field_error(ViewerError, policy_file, "metadata.task", f"{learned.domain}/{learned.task}",
                              f"the policy was trained on another task than {domain}/{task}")
    check_display()
    from dm_control import viewer as dm_viewer

    from tasks import suite
    from tasks.scripted import scripted_policy

    env = suite.load(domain, task, task_kwargs={"random": seed})
    if learned is None:
        policy, what = scripted_policy(env, controller=controller, seed=seed), f"the {controller} planner policy"
    else:
        policy, what = learned, f"the learned policy {policy_file}"
    print(f"view: dm_control viewer on {domain}/{task} with {what}", file=sys.stderr)
    dm_viewer.launch(env, policy=policy)
