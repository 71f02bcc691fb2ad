"""The main job: climb a route with a controller on a backend, with summary, video and rerun log.

:func:`climb` wires the pieces together: a backend (``physics``: :class:`PhysicsBackend`,
the agent under gravity in MuJoCo; ``kinematic``: the report's exact kinematic body), the
:class:`~stick_mj.climbers.follower.RouteFollower` (route progress, matching hands, pivot
switches, stuck detection, the run record), and per-tick observers:

- the video (:class:`~stick_mj.visual.video.VideoRecorder`) renders the scene's own model; for the
  kinematic backend the pose is written into a scene's MjData just for the picture;
- the rerun log (:class:`~stick_mj.visual.rerun_log.RunRecording`, on the ``tick`` and ``sim_time``
  timelines): links, COM, goal, grips and the scalars ``loss/end``, ``loss/com_x``,
  ``loss/com_y`` (the loss terms of the current task), ``distance_to_goal`` and ``blend_alpha``;
- a tqdm progress bar of holds reached (on a terminal, unless quiet).

Outputs are atomic: an interrupted run (Ctrl-C) leaves neither a video, a recording nor a
summary behind, and re-raises KeyboardInterrupt for the CLI.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from stick_mj.analysis.plan_files import PlanRecorder, write_plan
from stick_mj.climbers.follower import FollowOptions, RouteFollower
from stick_mj.infra.atomic import write_text
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.planner import CONTROLLERS, check_option, make_controller
from stick_mj.simulation.bodies import KinematicBackend
from stick_mj.simulation.physics_body import PhysicsBackend, PhysicsOptions
from stick_mj.simulation.scene import AGENT_Y, SceneOptions, build_scene
from stick_mj.visual.video import Overlay, VideoOptions, VideoRecorder
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route

BACKENDS = ("physics", "kinematic")


def _hang_options():
    from stick_mj.climbers.hanging import HangOptions

    return HangOptions


def _mpc_options():
    from stick_mj.climbers.mpc import MpcOptions

    return MpcOptions


CLIMBERS = {"hang": _hang_options, "mpc": _mpc_options}
"""The climbers beside the report's controllers: name -> their options' dataclass (imported on use)."""
@dataclass(frozen=True)
class ClimbOutputs:
    """Where the results go (None: not written) and how the run talks to the terminal."""

    summary: Path | None = None
    video: Path | None = None
    rerun: Path | None = None
    plan: Path | None = None
    """The kinematic plan (stick_mj.plan/1: per-tick poses and grips) for ``stick-mj check``."""
    video_options: VideoOptions = VideoOptions()
    progress: bool = False


def route_points(route: Route) -> np.ndarray:
    """The route polyline: the start hold of the first effector, then the sequence, (k, 2)."""
    first = next(iter(route.start.values()))
    return np.array([route.holds[h] for h in (first, *route.sequence)], dtype=float)


def make_backend(name: str, agent: Agent, route: Route, scene_options: SceneOptions | None = None,
                 physics_options: PhysicsOptions | None = None, seed: int = 0):
    if name == "physics":
        return PhysicsBackend(agent, route, scene_options, physics_options, seed)
    if name == "kinematic":
        return KinematicBackend(agent, route)
    raise field_error(PlannerError, "--backend", "backend", name, f"must be one of {', '.join(BACKENDS)}")


class _View:
    """MjData showing the backend's body: the physics state itself, or a kinematic pose written in."""

    def __init__(self, backend, agent: Agent, route: Route, scene_options: SceneOptions | None):
        self.backend = backend
        if isinstance(backend, PhysicsBackend):
            self.scene, self.model, self.data = backend.scene, backend.model, backend.data
        else:
            self.scene = build_scene(agent, route, scene_options)
            self.model = self.scene.model
            self.data = mujoco.MjData(self.model)

    def update(self) -> mujoco.MjData:
        if not isinstance(self.backend, PhysicsBackend):
            q, pivot = self.backend.reference_pose()
            self.scene.set_pose(self.data, self.backend.rooting, q, pivot)
            self.data.time = self.backend.time
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)  # cameras and lights follow the pose
        return self.data


def _goal(follower: RouteFollower) -> np.ndarray | None:
    move = follower.move
    return None if move is None else np.asarray(follower.route.position(move.hold), dtype=float)


def _reached_points(follower: RouteFollower) -> list[tuple[float, float]]:
    return [follower.route.position(m.hold) for m in follower.record.moves if m.reached]


def _overlay_text(follower: RouteFollower, label: str) -> list[str]:
    rec = follower.record
    hold = follower.move.hold if follower.move is not None else "-"
    return [label,
            f"ticks {rec.ticks}   t {follower.backend.time:6.2f} s",
            f"holds {rec.holds_reached}/{rec.holds_total}   goal {hold}"]


def _scalars(follower: RouteFollower) -> dict[str, float]:
    p = follower.planner
    out: dict[str, float] = {"blend_alpha": float(p.blend()[0])}
    if p.task is not None:
        terms = p.loss.terms(p.q, p.pivot, p.task)
        out["loss/end"] = float(terms.end[0])
        out["loss/com_x"] = float(terms.com_x[0])
        out["loss/com_y"] = float(terms.com_y[0])
    goal = _goal(follower)
    if goal is not None:
        out["distance_to_goal"] = float(np.linalg.norm(follower.backend.effector_position(follower.reacher) - goal))
    if isinstance(follower.backend, PhysicsBackend):  # what the grips carry at the end of the tick
        monitor = follower.backend.monitor
        out["grip/force"] = float(monitor.force.max(initial=0.0))
        out["grip/moment"] = float(monitor.moment.max(initial=0.0))
    return out


CLIMBER_OPTION_LIMIT = 1e6
"""A climber's option (a speed, share, distance, weight or count) lies in [0, 10^6]."""


def controller_settings(controller: str, agent: Agent, overrides: dict | None = None):
    """``controller``'s settings with ``overrides`` put in: a :class:`~stick_mj.planning.planner.Controller`,
    or for ``hang`` the hanging climber's :class:`~stick_mj.climbers.hanging.HangOptions`; an unknown
    name or option is a one-line :class:`PlannerError`."""
    if controller in CLIMBERS:
        from dataclasses import fields

        options = CLIMBERS[controller]()
        defaults = options()
        known = {f.name for f in fields(options)}
        for key, value in (overrides or {}).items():
            if key not in known:
                raise field_error(PlannerError, "--set", key, value,
                                  f"not an option of the {controller} controller (known: {', '.join(sorted(known))})")
            default = getattr(defaults, key)
            if default is None:  # (an optional number: the options' own check)
                continue
            check_option(f"controller {controller}", key, value, default)
            if not isinstance(value, bool) and not 0 <= value <= CLIMBER_OPTION_LIMIT:
                raise field_error(PlannerError, f"controller {controller}", key, value,
                                  f"must be in [0, {CLIMBER_OPTION_LIMIT:g}]")
        return options(**(overrides or {}))
    if controller not in CONTROLLERS:
        raise field_error(PlannerError, "--controller", "controller", controller,
                          f"unknown (known: {', '.join((*CONTROLLERS, *CLIMBERS))})")
    return make_controller(controller, agent, **(overrides or {}))


def make_follower(body, route: Route, controller: str, seed: int, max_ticks: int | None = None,
                  follow_options: FollowOptions | None = None,
                  controller_overrides: dict | None = None) -> RouteFollower:
    """The route follower of ``controller`` on the backend ``body``, placed at the route's start.

    Calling it again on the same backend starts the climb over (the backend is reset).
    ``controller_overrides`` are fields of :class:`~stick_mj.planning.planner.Controller`.
    """
    follow = follow_options or FollowOptions()
    if max_ticks is not None:
        if max_ticks < 1:
            raise field_error(PlannerError, "--max-ticks", "max_ticks", max_ticks, "must be at least 1")
        follow = replace(follow, max_ticks=max_ticks)
    ctl = controller_settings(controller, body.agent, controller_overrides)
    if controller == "hang":
        from stick_mj.climbers.hanging import HangingFollower

        return HangingFollower(body, route, seed, follow, ctl)
    if controller == "mpc":
        from stick_mj.climbers.mpc import MpcFollower

        return MpcFollower(body, route, seed, follow, ctl)
    return RouteFollower(body, route, ctl, seed, follow)


def climb(
    agent: Agent,
    route: Route,
    controller: str = "nprs-gd",
    backend: str = "physics",
    seed: int = 0,
    max_ticks: int | None = None,
    outputs: ClimbOutputs = ClimbOutputs(),
    scene_options: SceneOptions | None = None,
    physics_options: PhysicsOptions | None = None,
    follow_options: FollowOptions | None = None,
    observer: Callable[[RouteFollower], None] | None = None,
    controller_overrides: dict | None = None,
) -> dict:
    """Run one climb and return its summary (also written to ``outputs.summary``).

    ``controller_overrides`` are fields of :class:`~stick_mj.planning.planner.Controller` (e.g.
    ``com_target="pivot"``).

    ``observer`` is called with the follower at the start, after every tick and after every
    grasp (as the plan recorder is), e.g. to collect per-tick metrics.
    """
    follower = make_follower(make_backend(backend, agent, route, scene_options, physics_options, seed), route,
                             controller, seed, max_ticks, follow_options, controller_overrides)
    with contextlib.ExitStack() as stack:
        observers = _Observers(stack, follower, controller, backend, seed, outputs, scene_options, observer)
        observers.tick(follower)  # the starting pose: frame 0 at t = 0
        rec = follower.run(on_tick=observers.tick, on_move=observers.move)
        if rec.reason == "interrupted":
            raise KeyboardInterrupt  # unwinds the outputs: no partial files
        frames = observers.video.frames if observers.video is not None else 0

    summary = rec.summary(agent=agent.name, route=route.name, controller=controller, backend=backend, seed=seed)
    summary["control_dt_s"] = agent.control_dt
    if observers.plan is not None:
        meta = {k: summary[k] for k in ("controller", "backend", "seed", "reached_finish", "holds_reached")}
        write_plan(observers.plan.plan(meta | {"reason": summary.get("reason")}), outputs.plan)
    return write_summary(summary, outputs, frames)


def write_summary(summary: dict, outputs: ClimbOutputs, frames: int) -> dict:
    """``summary`` with the video's frame count and rate (if there is a video), written to
    ``outputs.summary`` (if given)."""
    if outputs.video is not None:
        summary["video_frames"] = frames
        summary["video_fps"] = outputs.video_options.fps
    if outputs.summary is not None:
        write_text(outputs.summary, json.dumps(summary, indent=2) + "\n")
    return summary


class _Observers:
    """What watches a climb, opened on ``stack`` (closed with it, so an interrupted run leaves
    no file): the plan recorder, the caller's observer, the video, the rerun log and the
    progress bar. :meth:`tick` runs at the start and after every tick, :meth:`move` after
    every grasp."""

    def __init__(self, stack: contextlib.ExitStack, follower: RouteFollower, controller: str, backend: str,
                 seed: int, outputs: ClimbOutputs, scene_options: SceneOptions | None,
                 observer: Callable[[RouteFollower], None] | None):
        agent, route = follower.backend.agent, follower.route
        self.label = f"{agent.name}  {controller}  {backend}"
        self.observer = observer
        self.view = self.video = self.recording = self.bar = None
        points = route_points(route)
        if outputs.video is not None:
            self.view = _View(follower.backend, agent, route, scene_options)
            self.video = stack.enter_context(
                VideoRecorder(outputs.video, self.view.model, points, outputs.video_options, plane_y=AGENT_Y))
        if outputs.rerun is not None:
            from stick_mj.visual.rerun_log import RunRecording

            self.recording = stack.enter_context(RunRecording(outputs.rerun, route.holds, points,
                                                              recording_id=f"{agent.name}-{route.name}-{seed}"))
        if outputs.progress:
            from tqdm import tqdm

            self.bar = stack.enter_context(tqdm(total=len(route.sequence), unit="hold", desc="climb",
                                                file=sys.stderr, dynamic_ncols=True))
        self.plan = PlanRecorder(agent, route) if outputs.plan is not None else None

    def tick(self, f: RouteFollower) -> None:
        self._record_plan(f)
        if self.observer is not None:
            self.observer(f)
        if self.video is not None:
            self._capture_frame(f)
        if self.recording is not None:
            self._log_tick(f)
        if self.bar is not None and f.record.ticks % 25 == 0:
            self.bar.set_postfix_str(f"ticks {f.record.ticks}", refresh=False)

    def move(self, f: RouteFollower) -> None:
        self._record_plan(f)  # the grasp: new grips at the tick it happened
        if self.observer is not None:
            self.observer(f)
        if self.bar is not None:
            self.bar.n = f.record.holds_reached
            self.bar.refresh()

    def _record_plan(self, f: RouteFollower) -> None:
        if self.plan is not None:
            self.plan.observe(f.record.ticks, f.pivot, *f.backend.reference_pose(), f.backend.grips())

    def _capture_frame(self, f: RouteFollower) -> None:
        data = self.view.update()
        if self.video.due(data.time):
            goal = _goal(f)
            self.video.capture(data, Overlay(goal=None if goal is None else tuple(goal), com=tuple(f.backend.com()),
                                             reached=_reached_points(f), text=_overlay_text(f, self.label)))

    def _log_tick(self, f: RouteFollower) -> None:
        r = f.backend.rooting
        q, pivot = f.backend.reference_pose()
        links = list(zip(r.link_start.tolist(), r.link_end.tolist(), strict=True))
        self.recording.log_tick(f.record.ticks, r.vertices(q, pivot), links, f.backend.com(), _goal(f),
                                [f.route.position(h) for h in f.backend.grips().values()], _scalars(f),
                                f.backend.time)


def format_summary(summary: dict) -> str:
    """A one-screen text form of a summary."""
    lines = [
        f"climb: {summary['agent']} on {summary['route']} with {summary['controller']} ({summary['backend']}), "
        f"seed {summary['seed']}" + (f", policy {summary['policy']}" if "policy" in summary else ""),
        f"  finish reached   {'yes' if summary['reached_finish'] else 'no'}"
        + (f"  ({summary['reason']})" if summary.get("reason") else ""),
        f"  holds reached    {summary['holds_reached']}/{summary['holds_total']}  (matches {summary['matches']})",
        f"  ticks            {summary['ticks']}  ({summary['sim_time_s']:.2f} s simulated, "
        f"{summary['wall_time_s']:.2f} s wall)",
    ]
    if "stuck_moves" in summary:  # the route follower's (a learned policy's climb has no such rules)
        lines += [f"  stuck moves      {summary['stuck_moves']}",
                  f"  joint-limit viol {summary['joint_limit_violations']}"]
    if "falls" in summary:
        lines.append(f"  falls            {summary['falls']}")
    if "peak_actuator_force" in summary:
        lines += [
            f"  peak actuator    {summary['peak_actuator_force']:.2f} / {summary['forcerange']:.0f} N m "
            f"(saturated {summary['saturated_ticks']} ticks)",
            f"  max tracking err {summary['max_tracking_error_rad']:.3f} rad",
        ]
    if "divergence" in summary:
        lines.append(f"  divergence       {summary['divergence']}")
    if "video_frames" in summary:
        lines.append(f"  video            {summary['video_frames']} frames at {summary['video_fps']} fps")
    return "\n".join(lines)
