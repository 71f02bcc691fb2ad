"""The climb loop's observers that make pictures and show progress: the video, the rerun log, the bar.

Each is an :class:`~stick_mj.climbers.loop.Observer` of any climber on any body (the rerun log, which
plots the report planner's loss terms, of the route follower and its descendants). They open their
outputs on an :class:`contextlib.ExitStack`, so an interrupted climb leaves no file behind.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import numpy as np

from stick_mj.climbers.base import Climber
from stick_mj.climbers.follower import RouteFollower
from stick_mj.climbers.loop import Observer
from stick_mj.simulation.body import Event, Simulated
from stick_mj.simulation.scene import AGENT_Y
from stick_mj.visual.video import Overlay, VideoOptions, VideoRecorder
from stick_mj.world.routes import Route


def route_points(route: Route) -> np.ndarray:
    """The route polyline: the start hold of the first effector, then the sequence, (k, 2)."""
    first = next(iter(route.start.values()))
    return np.array([route.holds[h] for h in (first, *route.sequence)], dtype=float)


class Grasped(Observer):
    """The holds grasped so far, in order (the overlay's "reached" points)."""

    def __init__(self, route: Route):
        self.route = route
        self.points: list[tuple[float, float]] = []

    def happened(self, climber: Climber, events: list[Event]) -> None:
        self.points += [self.route.position(e.hold) for e in events if e.kind == "grasp"]


def overlay(climber: Climber, label: str, grasped: list[tuple[float, float]]) -> Overlay:
    """What a frame shows beside the body: the goal, the COM, the holds grasped, a text block."""
    body = climber.body
    goal = climber.goal()
    reached, total = climber.progress()
    return Overlay(goal=None if goal is None else tuple(goal), com=tuple(body.com()), reached=grasped,
                   text=[label, f"ticks {climber.ticks}   t {body.time:6.2f} s", f"holds {reached}/{total}"])


class VideoObserver(Grasped):
    """An MP4 of the climb (:class:`~stick_mj.visual.video.VideoRecorder`): the body's own view,
    frame 0 at the start, then at the video's rate."""

    def __init__(self, stack: contextlib.ExitStack, path: Path, climber: Climber, *, label: str,
                 options: VideoOptions | None = None):
        super().__init__(climber.route)
        body = climber.body
        body.view()  # (a kinematic body builds its scene on first view)
        self.label = label
        self.video = stack.enter_context(VideoRecorder(path, body.scene.model, route_points(climber.route),
                                                       options or VideoOptions(), plane_y=AGENT_Y))

    def started(self, climber: Climber) -> None:
        self._frame(climber)

    def ticked(self, climber: Climber) -> None:
        self._frame(climber)

    def _frame(self, climber: Climber) -> None:
        # the view's time is the body's: a kinematic body writes its pose into its view only for a frame
        if self.video.due(climber.body.time):
            self.video.capture(climber.body.view(), overlay(climber, self.label, self.points))


class ProgressObserver(Observer):
    """A tqdm bar of holds reached on stderr, the tick count beside it."""

    def __init__(self, stack: contextlib.ExitStack, climber: Climber):
        from tqdm import tqdm

        self.bar = stack.enter_context(tqdm(total=climber.progress()[1], unit="hold", desc="climb", file=sys.stderr,
                                            dynamic_ncols=True))

    def ticked(self, climber: Climber) -> None:
        if climber.ticks % 25 == 0:
            self.bar.set_postfix_str(f"ticks {climber.ticks}", refresh=False)

    def happened(self, climber: Climber, events: list[Event]) -> None:
        self.bar.n = climber.progress()[0]
        self.bar.refresh()


def follower_scalars(follower: RouteFollower) -> dict[str, float]:
    """The rerun log's scalars of a tick: the blend, the loss terms of the current task, the
    distance to the goal and (physics) the largest grip force and moment at the tick's end."""
    p = follower.planner
    out: dict[str, float] = {"blend_alpha": float(p.blend()[0])}
    if p.task is not None:
        terms = p.loss.terms(p.q, p.pivot, p.task)
        out["loss/end"] = float(terms.end[0])
        out["loss/com_x"] = float(terms.com_x[0])
        out["loss/com_y"] = float(terms.com_y[0])
    goal = follower.goal()
    if goal is not None:
        out["distance_to_goal"] = float(np.linalg.norm(follower.body.effector_position(follower.reacher) - goal))
    if isinstance(follower.body, Simulated):
        monitor = follower.body.monitor
        out["grip/force"] = float(monitor.force.max(initial=0.0))
        out["grip/moment"] = float(monitor.moment.max(initial=0.0))
    return out


class RerunObserver(Observer):
    """A rerun ``.rrd`` log of a route follower's climb (:class:`~stick_mj.visual.rerun_log.RunRecording`)."""

    def __init__(self, stack: contextlib.ExitStack, path: Path, climber: RouteFollower, *, recording_id: str):
        from stick_mj.visual.rerun_log import RunRecording

        route = climber.route
        self.recording = stack.enter_context(RunRecording(path, route.holds, route_points(route),
                                                          recording_id=recording_id))

    def ticked(self, f: RouteFollower) -> None:
        r = f.body.rooting
        q, pivot = f.body.reference_pose()
        links = list(zip(r.link_start.tolist(), r.link_end.tolist(), strict=True))
        self.recording.log_tick(f.ticks, vertices=r.vertices(q, pivot), links=links, com=f.body.com(), goal=f.goal(),
                                grips=[f.route.position(h) for h in f.body.grips().values()],
                                scalars=follower_scalars(f), sim_time=f.body.time)

    started = ticked
