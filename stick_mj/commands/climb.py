"""The main job: a climber on a body, with summary, video, rerun log and plan file.

:func:`climb` asks the registry (:mod:`stick_mj.climbers.registry`) for the body (``physics``: the
agent under gravity in MuJoCo; ``kinematic``: the report's exact kinematic body) and the climber,
and runs them through the one loop (:func:`stick_mj.climbers.loop.run_climb`) with its observers:
the video (:class:`~stick_mj.climbers.observers.VideoObserver`), the rerun log
(:class:`~stick_mj.climbers.observers.RerunObserver`), the kinematic plan
(:class:`~stick_mj.analysis.plan_files.PlanRecorder`), a progress bar and the caller's own.

Outputs are atomic: an interrupted run (Ctrl-C) leaves neither a video, a recording, a plan nor a
summary behind, and re-raises KeyboardInterrupt for the CLI.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from stick_mj.analysis.plan_files import PlanRecorder, write_plan
from stick_mj.climbers.base import Climber
from stick_mj.climbers.follower import FollowOptions
from stick_mj.climbers.loop import Callback, Observer, run_climb
from stick_mj.climbers.observers import ProgressObserver, RerunObserver, VideoObserver
from stick_mj.climbers.registry import check_climber, make_climb
from stick_mj.infra.atomic import write_text
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.scene import SceneOptions
from stick_mj.simulation.servo import PhysicsOptions
from stick_mj.visual.video import VideoOptions
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route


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


def climb(
    agent: Agent,
    route: Route,
    controller: str = "nprs-gd",
    *,
    backend: str = "physics",
    seed: int = 0,
    max_ticks: int | None = None,
    outputs: ClimbOutputs = ClimbOutputs(),
    scene_options: SceneOptions | None = None,
    physics_options: PhysicsOptions | None = None,
    follow_options: FollowOptions | None = None,
    observers: Iterable[Observer] = (),
    controller_overrides: dict | None = None,
) -> dict:
    """Run one climb and return its summary (also written to ``outputs.summary``).

    ``controller`` names a climber of the registry; ``controller_overrides`` are its options
    (``--set``, e.g. ``com_target="pivot"`` for a report controller). ``observers`` watch the climb
    beside the outputs' own (e.g. to collect per-tick metrics or the grasps).
    """
    spec = check_climber(controller, agent, route, backend)
    for flag, value in (("rerun", outputs.rerun), ("plan", outputs.plan)):
        if value is not None and spec.climbs(agent, route):
            raise field_error(PlannerError, f"--{flag}", flag, str(value),
                              f"not available for the stance climber of {agent.name}")
    climber = make_climb(controller, agent, route, backend=backend, seed=seed, scene_options=scene_options,
                         physics_options=physics_options, follow_options=follow_options,
                         overrides=controller_overrides)
    plan = PlanRecorder(agent, route) if outputs.plan is not None else None
    summary = run_with_outputs(climber, outputs,
                               observers=[*([Callback(plan.record)] if plan is not None else []), *observers],
                               max_ticks=max_ticks, agent=agent.name, route=route.name, controller=controller,
                               backend=backend, seed=seed)
    if plan is not None:
        meta = {k: summary[k] for k in ("controller", "backend", "seed", "reached_finish", "holds_reached")}
        write_plan(plan.plan(meta | {"reason": summary.get("reason")}), outputs.plan)
    return save_summary(summary, outputs)


def save_summary(summary: dict, outputs: ClimbOutputs) -> dict:
    """``summary``, written to ``outputs.summary`` as JSON (atomically) when that is given."""
    if outputs.summary is not None:
        write_text(outputs.summary, json.dumps(summary, indent=2) + "\n")
    return summary


def run_with_outputs(climber: Climber, outputs: ClimbOutputs, *, observers: Iterable[Observer] = (),
                     max_ticks: int | None = None, **meta: object) -> dict:
    """:func:`~stick_mj.climbers.loop.run_climb` with the video, rerun log and progress bar of
    ``outputs`` (the summary is the caller's to write); the summary has the video's frame count and
    rate. An interrupted climb raises KeyboardInterrupt once the outputs are unwound (no file left)."""
    with contextlib.ExitStack() as stack:
        watching = list(observers)
        video = None
        if outputs.video is not None:
            label = f"{meta.get('agent', '')}  {meta.get('controller', '')}  {meta.get('backend', '')}"
            video = VideoObserver(stack, outputs.video, climber, label=label, options=outputs.video_options)
            watching.append(video)
        if outputs.rerun is not None:
            watching.append(RerunObserver(stack, outputs.rerun, climber,
                                          recording_id=f"{meta.get('agent')}-{meta.get('route')}-{meta.get('seed')}"))
        if outputs.progress:
            watching.append(ProgressObserver(stack, climber))
        summary = run_climb(climber, observers=watching, max_ticks=max_ticks, **meta)
        if summary.get("reason") == "interrupted":
            raise KeyboardInterrupt  # unwinds the outputs: no partial files
        if video is not None:
            summary["video_frames"] = video.video.frames
            summary["video_fps"] = outputs.video_options.fps
    return summary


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
