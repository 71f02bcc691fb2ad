"""The ``stick-mj`` subcommands that build, climb and replay: ``model``, ``climb``, ``view``,
``check`` and ``experiment``, each a pair ``add_<name>(subparsers)`` / ``run_<name>(args) -> int``
(:mod:`stick_mj.commands.cli` dispatches)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stick_mj.commands.cli_flags import (
    AGENT_HELP,
    add_grip_options,
    check_grip_limits,
    grip_scene_options,
)
from stick_mj.infra import io_policy as io
from stick_mj.infra.exceptions import field_error


def add_model(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="write the MuJoCo scene (MJCF) for an agent on a route, with the start "
                                     "pose as keyframe 'start' and the start grip active")
    p.add_argument("--agent", default="two_arm", help=AGENT_HELP)
    p.add_argument("--route", default="standard", help="built-in route name or route JSON file")
    p.add_argument("-o", "--out", type=io.output_file("--out"), required=True, help="MJCF file to write")
    add_grip_options(p, noise=False)


def run_model(args: argparse.Namespace) -> int:
    from stick_mj.infra.atomic import write_text
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    agent = load_agent(args.agent)
    route = load_route(args.route)
    route.check_agent(agent)
    import mujoco  # after validation: errors come fast

    from stick_mj.commands.export import START_KEY, start_mjcf
    from stick_mj.simulation.scene import SceneOptions

    xml = start_mjcf(agent, route, SceneOptions(**grip_scene_options(args)))
    model = mujoco.MjModel.from_xml_string(xml)
    write_text(args.out, xml)
    print(f"wrote {args.out}: {model.nbody} bodies, {model.njnt} joints, {model.nu} actuators, "
          f"{model.neq} grip constraints ({int(model.eq_active0.sum())} active), keyframe {START_KEY!r}: "
          f"the start pose on hold {route.start[next(iter(route.start))]!r}")
    return 0


def add_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="replay a kinematic plan in physics and judge whether it is plausible")
    p.add_argument("plan", type=Path, help="plan JSON (stick_mj.plan/1, see docs/plausibility.md)")
    p.add_argument("--summary", type=io.output_file("--summary"),
                   help="write the per-move and overall metrics and the verdict as JSON")
    add_grip_options(p)
    # defaults None = SceneOptions / Thresholds defaults (docs/plausibility.md), not imported here:
    # mujoco would slow every command's start
    for name, help_text in [
        ("kp", "actuator stiffness, N m/rad"),
        ("kv", "actuator damping, N m s/rad"),
        ("forcerange", "actuator torque limit, N m"),
        ("max_error", "largest tolerated tracking error, rad"),
        ("max_rms_error", "largest tolerated RMS tracking error, rad"),
        ("max_saturated_fraction", "largest tolerated fraction of ticks with a saturated actuator"),
        ("max_ideal_torque_ratio", "largest tolerated perfect-tracker torque / forcerange"),
        ("max_unsupported", "largest tolerated force no grip can supply / body weight"),
        ("max_hold_drift", "largest tolerated drift of a held effector on its hold, m"),
        ("grab_tolerance", "a grab farther than this from its hold is missed, m"),
    ]:
        p.add_argument(f"--{name.replace('_', '-')}", type=io.float_flag(0.0, 1e6, lo_open=True), default=None,
                       help=help_text)
    p.add_argument("--continuous", action="store_true",
                   help="replay the whole plan in one go (default: each move from its planned start)")
    p.add_argument("--quiet", action="store_true", help="print only the verdict line")


def run_check(args: argparse.Namespace) -> int:
    from dataclasses import fields

    from stick_mj.analysis.plan_files import read_plan
    from stick_mj.analysis.plausibility import Thresholds, check_plan, format_report
    from stick_mj.infra.atomic import write_text
    from stick_mj.simulation.scene import SceneOptions

    def given(cls: type) -> dict:
        return {f.name: getattr(args, f.name) for f in fields(cls) if getattr(args, f.name, None) is not None}

    check_grip_limits(args.grip, args.grip_torque, args.grip_force)
    thresholds = Thresholds(**given(Thresholds))
    options = SceneOptions(**given(SceneOptions))
    plan = read_plan(args.plan)
    summary = check_plan(plan, options, thresholds=thresholds, continuous=args.continuous, motor_noise=args.motor_noise)
    if args.summary:
        import json

        write_text(args.summary, json.dumps(summary, indent=1) + "\n")
    print(format_report(summary, verbose=not args.quiet))
    return 0 if summary["verdict"] == "plausible" else 1


def add_climb(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("climb", help="climb a route (the main job): physics by default, with summary, video, rerun")
    p.add_argument("--agent", default=None,
                   help=AGENT_HELP + " (default: two_arm; with --controller ppo: the policy's)")
    p.add_argument("--route", default="standard", help="built-in route name or route JSON file")
    p.add_argument("--controller", type=io.name_flag, default=None,
                   help="cem (two-arm agents: NPRS-GD with the CEM neck policy), gd, relax-gd, nprs-gd, csrs-gd, "
                        "hang (the hanging climber for honest grips, docs/physics.md), "
                        "mpc (the model-predictive climber: plans in MuJoCo itself, physics only, docs/mpc.md), "
                        "stance (a figure with feet on a route's stances: several limbs on holds, one moves), "
                        "ppo (a policy trained by `python -m train.ppo`, with --policy) "
                        "(default: stance for stances; hang under --grip pin or hand; else cem for an agent of "
                        "two chains, nprs-gd otherwise)")
    p.add_argument("--sampler", default=None, choices=["nprs-gd", "csrs-gd", "gd"],
                   help="with the stance climber: its global phase over torso poses (default nprs-gd)")
    p.add_argument("--policy", default=None, metavar="FILE",
                   help="with --controller ppo: the trained policy (.safetensors; physics only, summary and video)")
    p.add_argument("--backend", default="physics", choices=["physics", "kinematic"],
                   help="physics: MuJoCo under gravity; kinematic: the report's exact kinematic body")
    p.add_argument("--seed", type=io.int_flag(*io.SEED_RANGE), default=0, help="seed of every random choice")
    p.add_argument("--max-ticks", type=io.int_flag(*io.TICKS_RANGE), default=None,
                   help="stop after this many control ticks")
    p.add_argument("--summary", type=io.output_file("--summary"), help="write the run summary as JSON")
    p.add_argument("--video", type=io.output_file("--video", ".mp4"),
                   help="write an MP4 (.mp4) of the climb (offscreen, MUJOCO_GL=egl)")
    p.add_argument("--rerun", type=io.output_file("--rerun"),
                   help="write a rerun recording (.rrd; open with `rerun FILE`)")
    p.add_argument("--plan", type=io.output_file("--plan"),
                   help="write the joint trajectory and grips as a plan for `stick-mj check`")
    p.add_argument("--camera", default="track", choices=["track", "route"],
                   help="video camera: follow the agent or show the whole route")
    p.add_argument("--fps", type=io.int_flag(*io.FPS_RANGE), default=30, help="video frames per second")
    add_grip_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary on stdout")


def run_climb(args: argparse.Namespace) -> int:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from stick_mj.visual.video import VideoOptions
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    if (args.controller == "ppo") != (args.policy is not None):
        from stick_mj.infra.exceptions import PolicyError, field_error

        if args.policy is None:
            raise field_error(PolicyError, "--controller", "controller", "ppo", "needs --policy FILE")
        raise field_error(PolicyError, "--policy", "policy", args.policy, "needs --controller ppo")
    if args.controller == "ppo":
        return _climb_policy(args)
    agent = load_agent(args.agent or "two_arm")
    route = load_route(args.route)
    from stick_mj.climbers.registry import default_climber
    from stick_mj.commands.climb import ClimbOutputs, climb, format_summary  # after validation: errors come fast
    from stick_mj.infra.exceptions import PlannerError, field_error
    from stick_mj.simulation.scene import SceneOptions
    from stick_mj.simulation.servo import PhysicsOptions

    scene_options = SceneOptions(**grip_scene_options(args))
    if args.backend == "kinematic":  # a plan's poses: no physics to grip, nor motors to be noisy
        for flag, value, default in (("--grip", args.grip, "weld"), ("--motor-noise", args.motor_noise, 0.0)):
            if value != default:
                raise field_error(PlannerError, flag, flag[2:].replace("-", "_"), value,
                                  "needs --backend physics (the kinematic backend has no grips or motors)")
    physics_options = PhysicsOptions(motor_noise=args.motor_noise)
    video_options = VideoOptions(fps=args.fps, camera=args.camera)
    video_options.check()
    outputs = ClimbOutputs(summary=args.summary, video=args.video, rerun=args.rerun, plan=args.plan,
                           video_options=video_options,
                           progress=not args.quiet and sys.stderr.isatty())
    controller = default_climber(agent, route, args.grip) if args.controller is None else args.controller
    overrides = None
    if args.sampler is not None:
        if controller != "stance":
            raise field_error(PlannerError, "--sampler", "sampler", args.sampler,
                              f"is an option of the stance climber, not of {controller}")
        overrides = {"sampler": args.sampler}
    summary = climb(agent, route, controller, backend=args.backend, seed=args.seed, max_ticks=args.max_ticks,
                    outputs=outputs, scene_options=scene_options, physics_options=physics_options,
                    controller_overrides=overrides)
    if not args.quiet:
        print(format_summary(summary))
    return 0 if summary["reached_finish"] else 1


def _climb_policy(args: argparse.Namespace) -> int:
    """``climb --controller ppo --policy FILE``: the learned policy in a suite environment on the route."""
    from stick_mj.infra.exceptions import PolicyError
    from stick_mj.visual.video import VideoOptions
    from stick_mj.world.routes import load_route

    for flag, value, default in (("--backend", args.backend, "physics"), ("--rerun", args.rerun, None),
                                 ("--plan", args.plan, None), ("--motor-noise", args.motor_noise, 0.0)):
        if value != default:
            raise field_error(PolicyError, flag, flag.lstrip("-").replace("-", "_"), str(value),
                              "is not available with --controller ppo")
    route = load_route(args.route)
    from stick_mj.climbers.ppo import CONTROLLER, load_route_policy, make_policy_climber
    from stick_mj.commands.climb import ClimbOutputs, format_summary, run_with_outputs, save_summary
    from stick_mj.simulation.scene import SceneOptions

    policy = load_route_policy(args.policy, args.agent)
    video_options = VideoOptions(fps=args.fps, camera=args.camera)
    video_options.check()
    outputs = ClimbOutputs(summary=args.summary, video=args.video, video_options=video_options,
                           progress=not args.quiet and sys.stderr.isatty())
    climber = make_policy_climber(policy, route, seed=args.seed, max_ticks=args.max_ticks,
                                  scene_options=SceneOptions(**grip_scene_options(args)), source=str(args.policy))
    summary = save_summary(run_with_outputs(climber, outputs, agent=climber.body.agent.name, route=route.name,
                                            controller=CONTROLLER, backend="physics", seed=args.seed), outputs)
    if not args.quiet:
        print(format_summary(summary))
    return 0 if summary["reached_finish"] else 1


def add_view(sub: argparse._SubParsersAction) -> None:
    from stick_mj.commands.keymap import SPEEDS, keys_help
    p = sub.add_parser("view", help="watch and steer a climb live in MuJoCo's viewer (needs a display)",
                       description="The climb of `stick-mj climb` live in MuJoCo's viewer (MUJOCO_GL=glfw, "
                                   "a display; without one, use `stick-mj climb --video FILE`). Keys:\n"
                                   + keys_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", default="two_arm", help=AGENT_HELP)
    p.add_argument("--route", default="standard", help="built-in route name or route JSON file")
    p.add_argument("--controller", type=io.name_flag, default=None,
                   help="cem, gd, relax-gd, nprs-gd, csrs-gd (default: cem for an agent of two chains, nprs-gd "
                        "otherwise; with --task: the scripted planner policy's controller, default nprs-gd)")
    p.add_argument("--seed", type=io.int_flag(*io.SEED_RANGE), default=0, help="seed of every random choice")
    p.add_argument("--max-ticks", type=io.int_flag(*io.TICKS_RANGE), default=None,
                   help="stop the route after this many control ticks")
    p.add_argument("--camera", default="track", choices=["track", "route"], help="the camera at the start")
    p.add_argument("--speed", type=io.float_flag(min(SPEEDS), max(SPEEDS)), default=1.0,
                   help=f"simulated seconds per wall second, one of {', '.join(f'{s:g}' for s in SPEEDS)}")
    p.add_argument("--paused", action="store_true", help="start paused (Space runs)")
    p.add_argument("--ui", action="store_true", help="show MuJoCo's side panels (Tab / Shift-Tab in the viewer)")
    p.add_argument("--task", type=io.name_flag, default=None, metavar="DOMAIN/TASK",
                   help="instead: dm_control's viewer on a suite task (e.g. two_arm/reach), the planner acting")
    p.add_argument("--policy", default=None, metavar="FILE",
                   help="with --task: a trained policy (.safetensors from `python -m train.ppo`) acts instead")


def run_view(args: argparse.Namespace) -> int:
    import os

    os.environ["MUJOCO_GL"] = "glfw"  # the viewer's windows: GLFW on the display, not offscreen EGL
    os.environ.pop("PYOPENGL_PLATFORM", None)  # set to egl by an offscreen parent: dm_control's viewer draws in GLX
    import glfw

    glfw.ERROR_REPORTING = "ignore"  # importing dm_control inits GLFW; no display is reported below, in one line
    from stick_mj.commands.viewer import ViewOptions, view, view_task
    from stick_mj.infra.exceptions import ViewerError

    if args.policy is not None and args.task is None:
        raise field_error(ViewerError, "--policy", "policy", args.policy, "needs --task DOMAIN/TASK")
    if args.task is not None:
        domain, _, task = args.task.partition("/")
        from tasks import suite

        if (domain, task) not in suite.ALL_TASKS:
            known = ", ".join(f"{d}/{t}" for d, t in suite.ALL_TASKS)
            raise field_error(ViewerError, "--task", "task", args.task, f"unknown (known: {known})")
        view_task(domain, task, "nprs-gd" if args.controller is None else args.controller, args.seed, args.policy)
        return 0
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    agent = load_agent(args.agent)
    route = load_route(args.route)
    options = ViewOptions(speed=args.speed, camera=args.camera, paused=args.paused, show_ui=args.ui)
    from stick_mj.climbers.registry import default_climber

    controller = default_climber(agent, route, "weld") if args.controller is None else args.controller
    view(agent, route, controller, args.seed, args.max_ticks, options)
    return 0


GRID_FLAGS = ("seeds", "route", "controllers", "backends", "set", "move_budget", "grip", "grip_torque", "grip_force",
              "motor_noise")
"""``stick-mj experiment``'s flags that describe the grid (a shorthand for a sweep file)."""


def add_experiment(sub: argparse._SubParsersAction) -> None:
    from stick_mj.commands.engines import ENGINES, RETRIES_RANGE
    from stick_mj.commands.experiment import OUTPUT_NAMES, TABLE_NAMES

    p = sub.add_parser("experiment", help="the report's experiments, or any sweep: controllers x backends x "
                                          "grip options x seeds, on this machine or a Ray cluster; CSV + tables")
    p.add_argument("--out", type=io.output_dir("--out", *OUTPUT_NAMES),
                   help="directory for runs.csv (appended as runs end), sweep.json, table.csv, table.md, "
                        "experiments.png (created if missing)")
    p.add_argument("--report", type=io.output_dir("--report", *TABLE_NAMES), metavar="DIR",
                   help="only redo table.csv, table.md and experiments.png from DIR/runs.csv and DIR/sweep.json")
    p.add_argument("--sweep", type=Path, metavar="FILE",
                   help="the grid as a JSON sweep file (docs/experiments.md) instead of the flags below")
    p.add_argument("--seeds", type=io.int_flag(*io.SEEDS_RANGE), default=None,
                   help="seeds 0 .. N-1 per configuration and backend (default: 20)")
    p.add_argument("--route", default=None, help="built-in route name or route JSON file (default: standard)")
    p.add_argument("--controllers", nargs="+", help="only these controllers (names or configuration labels)")
    p.add_argument("--backends", nargs="+", help="only these backends (kinematic, physics)")
    p.add_argument("--set", nargs="+", default=None, metavar="KEY=VALUE",
                   help="a controller option for every configuration, e.g. blend_power=0.5 end_step=None")
    p.add_argument("--move-budget", type=io.int_flag(*io.TICKS_RANGE), default=None,
                   help="ticks one move may take before the run ends stuck (default: 1000)")
    add_grip_options(p)
    p.set_defaults(grip=None, motor_noise=None)  # unset: a --sweep file may not be combined with them
    p.add_argument("--resume", action="store_true",
                   help="go on with the runs.csv in --out: skip the runs already in it")
    p.add_argument("--engine", choices=ENGINES, default="local",
                   help="local: a process per run on this machine; ray: Ray tasks (pip install '.[ray]')")
    p.add_argument("--address", default=None,
                   help="with --engine ray: the cluster to join (auto, HOST:PORT, ray://HOST:PORT; "
                        "default: start a local Ray instance of --workers CPUs)")
    p.add_argument("--workers", type=io.int_flag(*io.WORKERS_RANGE), default=None,
                   help="runs at a time on this machine (default: all cores)")
    p.add_argument("--max-retries", type=io.int_flag(*RETRIES_RANGE), default=3,
                   help="times a run is started again after its worker process died; then it is a failure row")
    p.add_argument("--quiet", action="store_true", help="no progress and no table on stdout")


def run_experiment(args: argparse.Namespace) -> int:
    import os
    import shlex

    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # torch, imported later: one thread per run, as in Ray's workers
    from stick_mj.commands.experiment import Settings, parse_overrides
    from stick_mj.commands.sweep import load_sweep, report, report_sweep, run_sweep
    from stick_mj.infra.exceptions import SweepError

    given = [f"--{name.replace('_', '-')}" for name in GRID_FLAGS if getattr(args, name) is not None]
    if args.report is not None:
        for flag, value in [("--out", args.out), ("--sweep", args.sweep), *((f, True) for f in given)]:
            if value is not None:
                raise field_error(SweepError, "--report", "with", flag, "--report only redoes the tables")
        rows, paths = report(args.report)
        out = args.report
    else:
        if args.out is None:
            raise field_error(SweepError, "experiment", "--out", None, "is required (or --report DIR)")
        if args.sweep is not None:
            if given:
                raise field_error(SweepError, "--sweep", "with", given[0], "the sweep file describes the grid")
            sweep, notes = load_sweep(args.sweep), []
        else:
            from stick_mj.world.routes import load_route

            route = args.route or "standard"
            load_route(route)  # a bad route fails here, not in every worker
            check_grip_limits(args.grip or "weld", args.grip_torque, args.grip_force)
            settings = Settings(grip=args.grip or "weld", grip_torque=args.grip_torque, grip_force=args.grip_force,
                                motor_noise=args.motor_noise or 0.0, overrides=parse_overrides(args.set or []),
                                move_budget=args.move_budget or 1000)
            sweep, notes = report_sweep(args.seeds or 20, route, args.controllers, args.backends, settings)
        for note in notes:
            print(f"stick-mj experiment: {note}", file=sys.stderr)
        command = "stick-mj experiment " + shlex.join(sys.argv[2:] if sys.argv[1:2] == ["experiment"] else [])
        rows, paths = run_sweep(sweep, args.out, engine=args.engine, workers=args.workers, address=args.address,
                                max_retries=args.max_retries, resume=args.resume, progress=not args.quiet,
                                command=command.strip(), notes=notes)
        out = args.out
    failed = sum(r["status"] == "failed" for r in rows)
    if not args.quiet:
        print((out / "table.md").read_text(), end="")
        print("wrote " + ", ".join(str(p) for p in paths))
    if failed:
        print(f"stick-mj experiment: {failed} of {len(rows)} runs failed (runs.csv, status failed)", file=sys.stderr)
    return 1 if failed else 0


COMMANDS = {"model": (add_model, run_model), "check": (add_check, run_check), "climb": (add_climb, run_climb),
            "experiment": (add_experiment, run_experiment), "view": (add_view, run_view)}
