"""The ``stick-mj`` command line.

Each subcommand is a pair ``add_<name>(subparsers)`` / ``run_<name>(args) -> int``. Any
:class:`~stick_mj.infra.exceptions.StickMjError` becomes one line on stderr and exit code 2;
Ctrl-C (SIGINT) exits with 130, SIGTERM with 143 and SIGHUP with 129 after the command has cleaned up its
partial outputs and stopped its child processes. Paths, files and numbers follow the input
and output policy of :mod:`stick_mj.infra.io_policy`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from stick_mj.infra import interrupt
from stick_mj.infra import io_policy as io
from stick_mj.infra.exceptions import SceneError, StickMjError, field_error, one_line

EXIT_CODES = """exit codes:
  0    success (climb: the finish was reached; check: the plan is plausible)
  1    the run ended but did not succeed (climb: finish not reached; check: implausible;
       experiment: a run failed)
  2    bad input: usage, a file, a field or a value (one line on stderr names it)
  130  interrupted by Ctrl-C (SIGINT); 143: stopped by SIGTERM; 129: by SIGHUP. No partial
       output is left."""


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Help with each option's default (when it has one) and the epilog kept as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if all(action.default is not x for x in (None, False, argparse.SUPPRESS)) and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


def add_grip_options(p: argparse.ArgumentParser, noise: bool = True) -> None:
    """The grip model's flags (docs/physics.md, Grips); None = the agent's human-derived default."""
    p.add_argument("--grip", default="weld", choices=["weld", "pin", "hand"],
                   help="how a hand holds a hold: weld (any force and moment), pin (force, no moment), "
                        "hand (force up to --grip-force, moment up to --grip-torque)")
    add_grip_limit_options(p)
    if noise:
        p.add_argument("--motor-noise", type=io.float_flag(0.0, 1e3), default=0.0,
                       help="std of a Gaussian torque on every actuated joint, N m, seeded")


def _grip_limit_flag(name: str):
    """argparse ``type=`` of ``--grip-torque`` / ``--grip-force``: :func:`stick_mj.world.grips.limit_problem`'s rule."""
    def parse(text: str) -> float:
        from stick_mj.world.grips import limit_problem  # (mujoco: not at the CLI's start)

        value = io.parse_number(text)
        problem = limit_problem(name, text if value is None else value)
        if problem:
            raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
        return value

    parse.__name__ = "number"
    return parse


def add_grip_limit_options(p: argparse.ArgumentParser) -> None:
    """``--grip-torque`` and ``--grip-force``: a limited grip's moment and force (None: the defaults)."""
    p.add_argument("--grip-torque", type=_grip_limit_flag("grip_torque"), default=None,
                   help="largest moment a hand grip puts on the body, N m (default: from human figures)")
    p.add_argument("--grip-force", type=_grip_limit_flag("grip_force"), default=None,
                   help="a pin or hand grip loaded above this for 0.1 s breaks, N (default: from human figures)")


def grip_scene_options(args: argparse.Namespace) -> dict:
    """SceneOptions keywords of :func:`add_grip_options`' flags; a limit the grip has not is an
    error (a weld takes any moment and force, a pin no moment), not an option dropped."""
    check_grip_limits(args.grip, args.grip_torque, args.grip_force)
    return {"grip": args.grip, "grip_torque": args.grip_torque, "grip_force": args.grip_force}


def default_controller(agent, grip: str) -> str:
    """``climb``'s controller when none is given: under a ``pin`` or ``hand`` grip the hanging
    climber (the report's controllers command the body's absolute angle, which a grip of bounded
    moment cannot hold: they break grips and fall, docs/physics.md's grip curve); else ``cem``
    for an agent of two chains (the report's neck policy), ``nprs-gd`` otherwise."""
    if grip in ("pin", "hand"):
        return "hang"
    return "cem" if len(agent.chains) == 2 else "nprs-gd"


def check_grip_limits(grip: str, torque: float | None, force: float | None) -> None:
    """``--grip-torque`` only with a ``hand`` grip, ``--grip-force`` with ``pin`` or ``hand``
    (:data:`stick_mj.world.grips.GRIPS_OF_LIMIT`)."""
    from stick_mj.world.grips import GRIPS_OF_LIMIT

    for flag, value in (("--grip-torque", torque), ("--grip-force", force)):
        grips = GRIPS_OF_LIMIT[flag[2:].replace("-", "_")]
        if value is not None and grip not in grips:
            raise field_error(SceneError, flag, flag[2:].replace("-", "_"), value,
                              f"applies to --grip {' or '.join(grips)} only (this run's: --grip {grip})")


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _Formatter)
        kwargs.setdefault("epilog", EXIT_CODES)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


AGENT_HELP = "preset (chain4, two_arm, four_limb, humanoid, chain:N) or agent JSON file"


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


def add_plot_policy(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot-policy", help="draw a neck policy: distance, direction and texture maps (PNG)")
    p.add_argument("--weights", type=Path, required=True, help="policy weights (.safetensors)")
    p.add_argument("--out", type=io.output_dir("--out", "distance.png", "direction.png", "texture.png"), required=True,
                   help="directory for distance.png, direction.png, texture.png (created if missing)")
    p.add_argument("--stripe", type=io.float_flag(0.0, 10.0, lo_open=True), default=0.1,
                   help="texture stripe width, m (the original used 1)")


def run_plot_policy(args: argparse.Namespace) -> int:
    from stick_mj.infra.exceptions import PolicyError, field_error
    from stick_mj.planning.neck_policy import NeckPolicy
    from stick_mj.visual.neck_plots import plot_policy

    if not args.stripe > 0:
        raise field_error(PolicyError, "--stripe", "stripe", args.stripe, "must be positive")
    policy = NeckPolicy.load(args.weights)
    for path in plot_policy(policy, args.out, args.stripe):
        print(f"wrote {path}")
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
    summary = check_plan(plan, options, thresholds, args.continuous, motor_noise=args.motor_noise)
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
                        "ppo (a policy trained by `python -m train.ppo`, with --policy) "
                        "(default: hang under --grip pin or hand; else cem for an agent of two chains, "
                        "nprs-gd otherwise)")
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
    from stick_mj.commands.climb import ClimbOutputs, climb, format_summary  # after validation: errors come fast
    from stick_mj.infra.exceptions import PlannerError, field_error
    from stick_mj.simulation.physics_body import PhysicsOptions
    from stick_mj.simulation.scene import SceneOptions

    scene_options = SceneOptions(**grip_scene_options(args))
    if args.backend == "kinematic":  # a plan's poses: no physics to grip, nor motors to be noisy
        for flag, value, default in (("--grip", args.grip, "weld"), ("--motor-noise", args.motor_noise, 0.0)):
            if value != default:
                raise field_error(PlannerError, flag, flag[2:].replace("-", "_"), value,
                                  "needs --backend physics (the kinematic backend has no grips or motors)")
    physics_options = PhysicsOptions(motor_noise=args.motor_noise)
    video_options = VideoOptions(fps=args.fps, camera=args.camera)
    video_options.check()
    if agent.feet or route.stances:  # several limbs on holds at once: the stance climber
        from stick_mj.climbers.stance import run_stance_climb

        for flag in ("rerun", "plan"):
            if getattr(args, flag) is not None:
                raise field_error(PlannerError, f"--{flag}", flag, str(getattr(args, flag)),
                                  f"not available for the stance climber of {agent.name}")
        route.check_agent(agent)
        controller = "nprs-gd" if args.controller is None else args.controller
        summary = run_stance_climb(agent, route, controller, args.backend, args.seed, args.max_ticks, args.summary,
                                   args.video, video_options, scene_options, args.motor_noise)
        if not args.quiet:
            print(format_summary(summary))
        return 0 if summary["reached_finish"] else 1
    outputs = ClimbOutputs(summary=args.summary, video=args.video, rerun=args.rerun, plan=args.plan,
                           video_options=video_options,
                           progress=not args.quiet and sys.stderr.isatty())
    controller = default_controller(agent, args.grip) if args.controller is None else args.controller
    summary = climb(agent, route, controller, args.backend, args.seed, args.max_ticks, outputs,
                    scene_options=scene_options, physics_options=physics_options)
    if not args.quiet:
        print(format_summary(summary))
    return 0 if summary["reached_finish"] else 1


def _climb_policy(args: argparse.Namespace) -> int:
    """``climb --controller ppo --policy FILE``: the learned policy in a suite environment on the route."""
    from stick_mj.infra.exceptions import PolicyError, field_error
    from stick_mj.visual.video import VideoOptions
    from stick_mj.world.routes import load_route

    for flag, value, default in (("--backend", args.backend, "physics"), ("--rerun", args.rerun, None),
                                 ("--plan", args.plan, None), ("--motor-noise", args.motor_noise, 0.0)):
        if value != default:
            raise field_error(PolicyError, flag, flag.lstrip("-").replace("-", "_"), str(value),
                              "is not available with --controller ppo")
    route = load_route(args.route)
    from stick_mj.climbers.ppo import climb_with_policy, load_route_policy
    from stick_mj.commands.climb import ClimbOutputs, format_summary
    from stick_mj.simulation.scene import SceneOptions

    policy = load_route_policy(args.policy, args.agent)
    video_options = VideoOptions(fps=args.fps, camera=args.camera)
    video_options.check()
    outputs = ClimbOutputs(summary=args.summary, video=args.video, video_options=video_options,
                           progress=not args.quiet and sys.stderr.isatty())
    summary = climb_with_policy(policy, route, args.seed, args.max_ticks, outputs,
                                SceneOptions(**grip_scene_options(args)), source=str(args.policy))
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
    from stick_mj.infra.exceptions import ViewerError, field_error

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
    controller = default_controller(agent, "weld") if args.controller is None else args.controller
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
    from stick_mj.infra.exceptions import SweepError, field_error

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
        rows, paths = run_sweep(sweep, args.out, args.engine, args.workers, args.address, args.max_retries,
                                args.resume, progress=not args.quiet, command=command.strip(), notes=notes)
        out = args.out
    failed = sum(r["status"] == "failed" for r in rows)
    if not args.quiet:
        print((out / "table.md").read_text(), end="")
        print("wrote " + ", ".join(str(p) for p in paths))
    if failed:
        print(f"stick-mj experiment: {failed} of {len(rows)} runs failed (runs.csv, status failed)", file=sys.stderr)
    return 1 if failed else 0


def add_eval_policy(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval-policy", help="neck policies on held-out hand goals vs baselines (kinematic or physics)")
    p.add_argument("--weights", type=Path, nargs="+", help="networks to evaluate (default: the shipped left and right)")
    p.add_argument("--agent", default="two_arm", help="agent preset or file the networks drive")
    p.add_argument("--episodes", type=io.int_flag(*io.EPISODES_RANGE), default=1000,
                   help="held-out goals per network (kinematic)")
    p.add_argument("--seed", type=io.int_flag(*io.SEED_RANGE), default=2026,
                   help="seed of the held-out goals (no training uses it)")
    p.add_argument("--ticks", type=io.int_flag(*io.EPISODE_TICKS_RANGE), default=200,
                   help="planner ticks per episode (kinematic)")
    p.add_argument("--physics", action="store_true",
                   help="climb each goal in MuJoCo physics instead (shipped networks, two_arm)")
    p.add_argument("--goals", type=io.int_flag(*io.GOALS_RANGE), default=100, help="held-out goals per side (physics)")
    p.add_argument("--budget", type=io.int_flag(*io.TICKS_RANGE), default=200,
                   help="ticks the goal move may take (physics)")
    p.add_argument("--offset", type=io.float_flag(-io.OFFSET_LIMIT, io.OFFSET_LIMIT), nargs=2, default=(0.3, -0.1),
                   help="fixed-offset baseline (left), m")
    p.add_argument("--sources", nargs="+", default=["policy", "heuristic", "offset"],
                   choices=["policy", "heuristic", "offset"], help="neck-goal sources to run (physics)")


def run_eval_policy(args: argparse.Namespace) -> int:
    import os

    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # the rollouts are many small matrix products
    os.environ.setdefault("MUJOCO_GL", "egl")
    from stick_mj.commands import eval_policy as policy_eval
    from stick_mj.planning.neck_policy import POLICIES_DIR

    if args.physics:
        policy_eval.evaluate_physics(args.goals, args.seed, args.budget, tuple(args.offset), args.sources)
    else:
        weights = args.weights or [POLICIES_DIR / "left.safetensors", POLICIES_DIR / "right.safetensors"]
        policy_eval.evaluate_weights(weights, args.agent, args.episodes, args.seed, args.ticks)
    return 0


def add_reach(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reach", help="which moves of a route a bounded grip can do: at rest, by a swing, or not")
    p.add_argument("--agent", default="two_arm", help=AGENT_HELP)
    p.add_argument("--route", default="standard", help="built-in route name or route JSON file")
    add_grip_limit_options(p)
    p.add_argument("--seed", type=io.int_flag(0, 2**32 - 1), default=0, help="seed of the optimiser's starts")
    p.add_argument("--starts", type=io.int_flag(1, 1000), default=8, help="random starts per optimisation")
    p.add_argument("--json", type=io.output_file("--json"), default=None, help="write the figures as JSON")


def run_reach(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from stick_mj.analysis import reach
    from stick_mj.infra.atomic import write_text
    from stick_mj.world.agents import load_agent
    from stick_mj.world.grips import resolve_limits
    from stick_mj.world.routes import load_route

    agent = load_agent(args.agent)
    route = load_route(args.route)
    route.check_agent(agent)
    limits = resolve_limits(agent, args.grip_torque, args.grip_force)
    reach.route_moves(agent, route)  # a wrong agent is an error before the progress bar
    with tqdm(total=None, unit="move", desc="reach", file=sys.stderr, dynamic_ncols=True) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        moves = reach.analyse(agent, route, seed=args.seed, starts=args.starts, progress=progress)
    figures = reach.report(moves, limits)
    if args.json is not None:
        write_text(args.json, json.dumps({"agent": agent.name, "route": route.name, "seed": args.seed,
                                          "starts": args.starts, **figures}, indent=2) + "\n")
    print(reach.table(moves, limits))
    c = figures["counts"]
    print(f"{agent.name} on {route.name}: {c['rest']} of {len(moves)} moves at rest, {c['swing']} by a swing, "
          f"{c['mantle']} by a mantle (at rest only with the COM above the hold, folded over it to get there), "
          f"{c['inverted']} only at rest with the COM above the hold and no fold, "
          f"{c['no']} not at all with {limits.torque:.3g} N m / {limits.force:.3g} N; "
          f"the hardest move at rest needs {figures['largest_static_moment']} N m")
    return 0


def add_plan_route(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan-route", help="plan a route on a wall of holds by graph search over stances (A*)")
    p.add_argument("wall", type=Path, help="wall JSON: a route file whose sequence may be left out")
    p.add_argument("--agent", default="humanoid", help=AGENT_HELP)
    p.add_argument("--start-stance", default=None,
                   help="effector=hold pairs separated by commas (default: the wall's start)")
    p.add_argument("--finish", default=None, help="the hold to reach (default: the wall's highest)")
    p.add_argument("--seed", type=io.int_flag(*io.SEED_RANGE), default=0, help="seed of the global phase's samples")
    p.add_argument("-o", "--out", type=io.output_file("--out"), required=True, help="route JSON to write")


def _start_stance(text: str | None) -> dict[str, str] | None:
    from stick_mj.infra.exceptions import RouteError, field_error

    if text is None:
        return None
    out = {}
    for part in text.split(","):
        effector, sep, hold = part.strip().partition("=")
        if not sep or not effector or not hold:
            raise field_error(RouteError, "--start-stance", "stance", text,
                              "must be effector=hold pairs, comma-separated")
        if effector in out:
            raise field_error(RouteError, "--start-stance", effector, text, "names the effector twice")
        out[effector] = hold
    return out


@contextlib.contextmanager
def _search_progress(desc: str):
    """A progress line on stderr for a route search (nodes expanded, move tests, the gap left)."""
    from tqdm import tqdm

    with tqdm(total=None, unit="node", desc=desc, file=sys.stderr, dynamic_ncols=True, delay=0.5) as bar:
        def progress(stats) -> None:
            bar.n = stats.expansions  # a new draw of random-wall starts its count again
            bar.set_postfix_str(f"{stats.edge_tests} move tests, {stats.closest_h:.2f} left")

        yield progress


def run_plan_route(args: argparse.Namespace) -> int:
    import json

    from stick_mj.infra.atomic import write_text
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import route_from_file

    agent = load_agent(args.agent)
    wall = route_from_file(args.wall, wall=True)
    start = _start_stance(args.start_stance)
    from stick_mj.planning.route_search import planned_route_dict, search_route

    with _search_progress("plan-route") as progress:
        plan = search_route(agent, wall, args.finish, start, seed=args.seed, progress=progress)
    route = plan.route
    write_text(args.out, json.dumps(planned_route_dict(route), indent=1) + "\n")
    print(f"wrote {args.out}: {_plan_line(agent, plan)} to {route.sequence[-1]}")
    return 0


def _plan_line(agent, plan) -> str:
    route = plan.route
    moves = len(route.stances) if route.stances else len(route.sequence)
    worst = "" if plan.worst_load is None else \
        f", worst planned hand load {plan.worst_load:.2f} of grip_force (margin {1 - plan.worst_load:.2f})"
    return f"{moves} moves for {agent.name} in {plan.stats.seconds:.1f} s{worst}"


def add_random_wall(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("random-wall", help="a random wall of holds with a solution (plan-route checks it)")
    p.add_argument("--seed", type=io.int_flag(*io.SEED_RANGE), required=True, help="seed of the wall")
    p.add_argument("--height", type=io.float_flag(0.5, 20.0), default=None,
                   help="height of the wall, m (default: 3 for a figure with feet, 2 for two-effector agents)")
    p.add_argument("--agent", default="humanoid", help=AGENT_HELP)
    p.add_argument("-o", "--out", type=io.output_file("--out"), required=True, help="wall JSON to write")


def run_random_wall(args: argparse.Namespace) -> int:
    import json

    from stick_mj.infra.atomic import write_text
    from stick_mj.world.agents import load_agent

    agent = load_agent(args.agent)
    from stick_mj.planning.route_search import random_wall_plan

    with _search_progress("random-wall") as progress:
        wall, plan = random_wall_plan(agent, args.seed, args.height, progress=progress)
    data = wall.to_dict()
    data.pop("sequence")
    write_text(args.out, json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out}: {len(wall.holds)} holds, solved by plan-route in {_plan_line(agent, plan)}")
    return 0


COMMANDS = {"model": (add_model, run_model)}

COMMANDS["plot-policy"] = (add_plot_policy, run_plot_policy)
COMMANDS["check"] = (add_check, run_check)
COMMANDS["climb"] = (add_climb, run_climb)
COMMANDS["experiment"] = (add_experiment, run_experiment)
COMMANDS["eval-policy"] = (add_eval_policy, run_eval_policy)
COMMANDS["view"] = (add_view, run_view)
COMMANDS["reach"] = (add_reach, run_reach)
COMMANDS["plan-route"] = (add_plan_route, run_plan_route)
COMMANDS["random-wall"] = (add_random_wall, run_random_wall)


def build_parser() -> argparse.ArgumentParser:
    from stick_mj import __version__

    parser = _Parser(prog="stick-mj", description="Wall-climbing stick agents in MuJoCo physics.")
    parser.add_argument("--version", action="version", version=f"stick-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add, _ in COMMANDS.values():
        add(sub)
    return parser


INPUTS = {"agent": "--agent", "route": "--route", "plan": "plan", "weights": "--weights", "policy": "--policy",
          "wall": "wall", "sweep": "--sweep"}


def _mujoco_warnings_to_stderr() -> None:
    """MuJoCo's warnings (e.g. a step gone unstable) as one line each on stderr, once per text:
    its default handler also writes MUJOCO_LOG.TXT into the working folder, an output nobody asked
    for (the runs read ``data.warning`` themselves and end with reason ``diverged``)."""
    import mujoco  # (after MUJOCO_GL is settled)

    seen: set[str] = set()

    def warn(text: str) -> None:
        if text not in seen:
            seen.add(text)
            print(f"stick-mj: MuJoCo warning: {one_line(text)}", file=sys.stderr)

    mujoco.set_mju_user_warning(warn)


def _main(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # usage errors (2), --help and --version (0)
        return int(exc.code or 0)
    from stick_mj.world.routes import builtin_route_file

    inputs = {flag: [Path(p) for p in (value if isinstance(value, list) else [value])]
              for dest, flag in INPUTS.items() if (value := getattr(args, dest, None)) is not None}
    if getattr(args, "route", None) is not None:
        inputs["--route"] = [builtin_route_file(args.route) or Path(args.route)]
    io.check_distinct(io.outputs_of(args), inputs)
    if getattr(args, "video", None) is not None:
        io.check_gl(SceneError)
    else:
        io.neutral_gl()
    _mujoco_warnings_to_stderr()
    return COMMANDS[args.command][1](args)


def main(argv: list[str] | None = None) -> int:
    with interrupt.handled():  # from the parsing on: the parser's set-up imports modules too
        try:
            return _main(argv)
        except StickMjError as exc:
            print(f"stick-mj: error: {one_line(str(exc))}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:
            print("stick-mj: interrupted", file=sys.stderr)
            return interrupt.exit_code(exc)
        except Exception:
            if not interrupt.received():
                raise
            # the signal's exception became another in an import (mujoco: "initialization failed")
            print("stick-mj: interrupted", file=sys.stderr)
            return interrupt.exit_code()


def entry() -> None:
    """The console script: :func:`main`, then exit with its code. Standard output that cannot
    be written (a full disk, a closed pipe) is one line and exit code 2, as any output."""
    interrupt.exit_at_once("stick-mj")  # (``python -m stick_mj`` did so before importing this module)
    try:
        code = main()
        sys.stdout.flush()
    except OSError as exc:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit's flush would fail again
        print(f"stick-mj: error: standard output: cannot write: {exc.strerror or exc}", file=sys.stderr)
        code = 2
    interrupt.exit_now(code)


if __name__ == "__main__":
    entry()
