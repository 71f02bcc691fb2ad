"""The ``stick-mj`` subcommands that study routes and neck policies: ``reach``, ``plan-route``,
``random-wall``, ``plot-policy`` and ``eval-policy``, each a pair ``add_<name>(subparsers)`` /
``run_<name>(args) -> int`` (:mod:`stick_mj.commands.cli` dispatches)."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from stick_mj.commands.cli_flags import AGENT_HELP, add_grip_limit_options
from stick_mj.infra import io_policy as io
from stick_mj.infra.exceptions import field_error


def add_plot_policy(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot-policy", help="draw a neck policy: distance, direction and texture maps (PNG)")
    p.add_argument("--weights", type=Path, required=True, help="policy weights (.safetensors)")
    p.add_argument("--out", type=io.output_dir("--out", "distance.png", "direction.png", "texture.png"), required=True,
                   help="directory for distance.png, direction.png, texture.png (created if missing)")
    p.add_argument("--stripe", type=io.float_flag(0.0, 10.0, lo_open=True), default=0.1,
                   help="texture stripe width, m (the original used 1)")


def run_plot_policy(args: argparse.Namespace) -> int:
    from stick_mj.infra.exceptions import PolicyError
    from stick_mj.planning.neck_policy import NeckPolicy
    from stick_mj.visual.neck_plots import plot_policy

    if not args.stripe > 0:
        raise field_error(PolicyError, "--stripe", "stripe", args.stripe, "must be positive")
    policy = NeckPolicy.load(args.weights)
    for path in plot_policy(policy, args.out, args.stripe):
        print(f"wrote {path}")
    return 0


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
        policy_eval.evaluate_physics(args.goals, seed=args.seed, budget=args.budget, offset=tuple(args.offset),
                                     sources=args.sources)
    else:
        weights = args.weights or [POLICIES_DIR / "left.safetensors", POLICIES_DIR / "right.safetensors"]
        policy_eval.evaluate_weights(weights, args.agent, episodes=args.episodes, seed=args.seed, ticks=args.ticks)
    return 0


def add_reach(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reach", help="which moves of a route a bounded grip can do: at rest, by a swing, or not")
    p.add_argument("--agent", default="two_arm", help=AGENT_HELP)
    p.add_argument("--route", default="standard", help="built-in route name or route JSON file")
    add_grip_limit_options(p)
    p.add_argument("--seed", type=io.int_flag(0, 2**32 - 1), default=0, help="seed of the optimiser's starts")
    p.add_argument("--starts", type=io.int_flag(1, 1000), default=8, help="random starts per optimisation")
    p.add_argument("--json", type=io.output_file("--json"), default=None, help="write the figures as JSON")
    p.add_argument("--climbed", action="append", default=[], metavar="SUMMARY",
                   help="a column of what a climb did on each move: its `stick-mj climb --summary` file (of the "
                        "same agent, route and grip limits; repeat for several climbs)")


def run_reach(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from stick_mj.analysis import reach
    from stick_mj.infra.atomic import write_text
    from stick_mj.infra.exceptions import SummaryError
    from stick_mj.infra.jsonfile import read_json
    from stick_mj.world.agents import load_agent
    from stick_mj.world.grips import resolve_limits
    from stick_mj.world.routes import load_route

    agent = load_agent(args.agent)
    route = load_route(args.route)
    route.check_agent(agent)
    limits = resolve_limits(agent, args.grip_torque, args.grip_force)
    reach.route_moves(agent, route)  # a wrong agent is an error before the progress bar
    summaries = [(path, reach.check_climb(read_json(path, SummaryError, f"--climbed {path}"), agent=agent, route=route,
                                          limits=limits, source=f"--climbed {path}")) for path in args.climbed]
    with tqdm(total=None, unit="move", desc="reach", file=sys.stderr, dynamic_ncols=True) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        moves = reach.analyse(agent, route, seed=args.seed, starts=args.starts, progress=progress, wrist=limits.torque)
    climbs: dict[str, list[str]] = {}
    for path, summary in summaries:
        name, cells = reach.climbed(moves, summary, route=route, source=f"--climbed {path}")
        climbs[name if name not in climbs else f"{name} ({path})"] = cells
    figures = reach.report(moves, limits)
    if args.json is not None:
        write_text(args.json, json.dumps({"agent": agent.name, "route": route.name, "seed": args.seed,
                                          "starts": args.starts, **figures, "climbs": climbs}, indent=2) + "\n")
    print(reach.table(moves, limits, climbs))
    c = figures["counts"]
    print(f"{agent.name} on {route.name}: {c['rest']} of {len(moves)} moves at rest, {c['swing']} by a swing, "
          f"{c['wrist swing']} by a swing only with the wrist's work, "
          f"{c['mantle']} by a mantle (at rest only with the COM above the hold, folded over it to get there), "
          f"{c['inverted']} only at rest with the COM above the hold and no fold, "
          f"{c['no']} not at all with {limits.torque:.3g} N m / {limits.force:.3g} N; "
          f"the hardest move at rest needs {figures['largest_static_moment']} N m")
    for name, cells in climbs.items():
        done = [m for m, cell in zip(moves, cells, strict=True) if cell.startswith("done")]
        print(f"{name} did {len(done)} of the {len(moves)} moves, "
              f"{sum(m.verdict(limits) == 'no' for m in done)} of them called 'no' above")
    return 0


def add_plan_route(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan-route", help="plan a route on a wall of holds by graph search over stances (A*)")
    p.add_argument("wall", type=Path, help="wall JSON: a route file whose sequence may be left out")
    p.add_argument("--agent", default="humanoid", help=AGENT_HELP)
    p.add_argument("--start-stance", default=None,
                   help="effector=hold pairs separated by commas (default: the wall's start)")
    p.add_argument("--finish", default=None, help="the hold to reach (default: the wall's highest)")
    p.add_argument("--seed", type=io.int_flag(*io.SEED_RANGE), default=0, help="seed of the global phase's samples")
    add_grip_limit_options(p)  # the limits every planned move is tested against (default: the agent's hand grip)
    p.add_argument("-o", "--out", type=io.output_file("--out"), required=True, help="route JSON to write")


def _start_stance(text: str | None) -> dict[str, str] | None:
    from stick_mj.infra.exceptions import RouteError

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
    from stick_mj.world.grips import resolve_limits

    limits = resolve_limits(agent, args.grip_torque, args.grip_force)
    with _search_progress("plan-route") as progress:
        plan = search_route(agent, wall, args.finish, start, limits=limits, seed=args.seed, progress=progress)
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
                   help="height of the wall, m (default: 3 for a figure with feet, 1.2 for two-effector agents)")
    p.add_argument("--agent", default="humanoid", help=AGENT_HELP)
    add_grip_limit_options(p)
    p.add_argument("-o", "--out", type=io.output_file("--out"), required=True, help="wall JSON to write")


def run_random_wall(args: argparse.Namespace) -> int:
    import json

    from stick_mj.infra.atomic import write_text
    from stick_mj.world.agents import load_agent

    agent = load_agent(args.agent)
    from stick_mj.planning.walls import random_wall_plan
    from stick_mj.world.grips import resolve_limits

    limits = resolve_limits(agent, args.grip_torque, args.grip_force)
    with _search_progress("random-wall") as progress:
        wall, plan = random_wall_plan(agent, args.seed, args.height, limits=limits, progress=progress)
    data = wall.to_dict()
    data.pop("sequence")
    write_text(args.out, json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out}: {len(wall.holds)} holds, solved by plan-route in {_plan_line(agent, plan)}")
    return 0


COMMANDS = {"plot-policy": (add_plot_policy, run_plot_policy), "eval-policy": (add_eval_policy, run_eval_policy),
            "reach": (add_reach, run_reach), "plan-route": (add_plan_route, run_plan_route),
            "random-wall": (add_random_wall, run_random_wall)}
