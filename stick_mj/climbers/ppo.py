"""A learned suite policy climbing a route in physics (``stick-mj climb --controller ppo --policy FILE``).

The policy (:class:`tasks.learned.LearnedPolicy`, from ``python -m train.ppo``) acts in a suite
environment of its domain built on the route (:func:`tasks.climbing.environment`: the
domain's ``Physics``, the route's holds where the file puts them, the initial pose drawn from
``seed``), so it sees exactly the observations it was trained on, and the task's rules do the
rest: a free hand within the reach tolerance of its goal grabs it (pivot switch), matching hands
across the pivot, the fall rule. One tick is one control step (``agent.control_dt``).

The run ends when the route is finished, the agent falls (no grip, or a gripping hand dragged
off its hold) or the time limit passes: ``max_ticks`` control steps, by default the domain's
``ROUTE_TIME_LIMIT``. The summary has the fields of a planner climb's that apply
(``reached_finish``, ``holds_total``, ``holds_reached``, ``matches``, ``ticks``,
``sim_time_s``, ``wall_time_s``, ``falls``, ``moves``, ``reason``) plus ``policy``.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from stick_mj.commands.climb import ClimbOutputs, route_points, write_summary
from stick_mj.infra.exceptions import PolicyError, field_error
from stick_mj.simulation.scene import AGENT_Y, SceneOptions
from stick_mj.visual.video import Overlay, VideoRecorder
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import Route
from tasks import climbing, suite
from tasks.learned import LearnedPolicy

CONTROLLER = "ppo"


def route_environment(policy: LearnedPolicy, route: Route, seed: int, time_limit: float | None = None,
                      scene_options: SceneOptions | None = None) -> climbing.Environment:
    """The environment of ``policy``'s domain on ``route`` (time limit default: the domain's route limit)."""
    domain = suite.DOMAINS[policy.domain]
    agent = load_agent(policy.domain)
    route.check_agent(agent)
    limit = domain.ROUTE_TIME_LIMIT if time_limit is None else time_limit
    return climbing.environment(agent, route, None, limit, seed, None, domain.Physics, scene_options)


def load_route_policy(path: str | Path, agent: str | None = None) -> LearnedPolicy:
    """The policy file, checked to drive a suite domain (and ``agent``, when one is given)."""
    policy = LearnedPolicy.load(path)
    if policy.domain not in suite.DOMAINS:
        raise field_error(PolicyError, str(path), "metadata.domain", policy.domain,
                          f"is not a suite domain ({', '.join(suite.DOMAINS)})")
    if agent is not None and agent != policy.domain:
        raise field_error(PolicyError, str(path), "metadata.domain", policy.domain,
                          f"the policy drives {policy.domain}, not --agent {agent}")
    return policy


def climb_with_policy(policy: LearnedPolicy, route: Route, seed: int = 0, max_ticks: int | None = None,
                      outputs: ClimbOutputs | None = None, scene_options: SceneOptions | None = None,
                      source: str = "<policy>") -> dict:
    """Run the policy on the route; return the summary (also written to ``outputs.summary``).

    Outputs are atomic: Ctrl-C leaves neither video nor summary and re-raises KeyboardInterrupt.
    """
    outputs = outputs or ClimbOutputs()
    if max_ticks is not None and max_ticks < 1:
        raise field_error(PolicyError, "--max-ticks", "max_ticks", max_ticks, "must be at least 1")
    agent = load_agent(policy.domain)
    limit = None if max_ticks is None else max_ticks * agent.control_dt
    env = route_environment(policy, route, seed, limit, scene_options)
    policy.check_env(env, source)
    physics, task = env.physics, env.task
    points = route_points(route)
    moves: list[dict] = []
    frames, matches, reason = 0, 0, "time limit"
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        video = bar = None
        if outputs.video is not None:
            video = stack.enter_context(VideoRecorder(outputs.video, physics.model.ptr, points,
                                                      outputs.video_options, plane_y=AGENT_Y))
        if outputs.progress:
            from tqdm import tqdm

            bar = stack.enter_context(tqdm(total=len(route.sequence), unit="hold", desc="climb", file=sys.stderr,
                                           dynamic_ncols=True))

        def capture(ticks: int) -> None:
            if video is None or not video.due(physics.data.time):
                return
            goal = physics.goal_position()
            reached = [tuple(physics.hold_position(h)) for h in route.sequence[:task.progress]]
            text = [f"{agent.name}  {CONTROLLER}  physics", f"ticks {ticks}   t {physics.data.time:6.2f} s",
                    f"holds {task.progress}/{len(route.sequence)}   goal {physics.goal or '-'}"]
            video.capture(physics.data.ptr, Overlay(goal=None if goal is None else tuple(goal),
                                                    com=tuple(physics.center_of_mass()), reached=reached, text=text))

        time_step = env.reset()
        ticks = 0
        capture(ticks)
        while not time_step.last():
            progress, pivot = task.progress, physics.pivot_effector()
            time_step = env.step(policy(time_step))
            ticks += 1
            if task.progress > progress:
                moves.append({"hold": route.sequence[progress], "reached": True, "tick": ticks})
                if bar is not None:
                    bar.update(task.progress - progress)
            elif physics.pivot_effector() not in (pivot, None):
                matches += 1  # a grab that is not the goal's: the free hand matched the pivot's hold
            capture(ticks)
        if task.finished:
            reason = "finished"
        elif time_step.discount == 0.0:
            reason = "fell"
        if not task.finished:
            moves.append({"hold": physics.goal, "reached": False, "tick": ticks})
        if video is not None:
            frames = video.frames

    summary = {"agent": agent.name, "route": route.name, "controller": CONTROLLER, "policy": source,
               "backend": "physics", "seed": seed, "reached_finish": task.finished,
               "holds_total": len(route.sequence), "holds_reached": task.progress, "matches": matches,
               "ticks": ticks, "sim_time_s": round(float(physics.data.time), 6),
               "wall_time_s": round(time.perf_counter() - start, 3), "falls": int(reason == "fell"),
               "grip": physics.scene.options.grip, "control_dt_s": agent.control_dt, "moves": moves}
    if reason != "finished":
        summary["reason"] = reason
    return write_summary(summary, outputs, frames)

