"""The ``stick-mj`` command line.

Each subcommand is a pair ``add_<name>(subparsers)`` / ``run_<name>(args) -> int``. Any
:class:`~stick_mj.exceptions.StickMjError` becomes one line on stderr and exit code 2;
Ctrl-C exits with 130 after the command has cleaned up its partial outputs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stick_mj.exceptions import StickMjError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def add_model(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="write the MuJoCo scene (MJCF) for an agent on a route")
    p.add_argument("--agent", default="two_arm", help="preset (chain4, two_arm, chain:N) or agent JSON file")
    p.add_argument("--route", default="standard", help="built-in route name or route JSON file")
    p.add_argument("--grip", default="weld", choices=["weld", "pin"], help="how a hand holds a hold")
    p.add_argument("-o", "--out", type=Path, required=True, help="MJCF file to write")


def run_model(args: argparse.Namespace) -> int:
    from stick_mj.agents import load_agent
    from stick_mj.atomic import write_text
    from stick_mj.routes import load_route

    agent = load_agent(args.agent)
    route = load_route(args.route)
    route.check_agent(agent)
    from stick_mj.scene import SceneOptions, build_scene  # after validation: errors come fast

    scene = build_scene(agent, route, SceneOptions(grip=args.grip))
    write_text(args.out, scene.to_xml())
    print(f"wrote {args.out}: {scene.model.nbody} bodies, {scene.model.njnt} joints, "
          f"{scene.model.nu} actuators, {scene.model.neq} grip constraints")
    return 0


def add_plot_policy(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot-policy", help="draw a neck policy: distance, direction and texture maps (PNG)")
    p.add_argument("--weights", type=Path, required=True, help="policy weights (.safetensors)")
    p.add_argument("--out", type=Path, required=True, help="directory for distance.png, direction.png, texture.png")
    p.add_argument("--stripe", type=float, default=0.1, help="texture stripe width, m (the original used 1)")


def run_plot_policy(args: argparse.Namespace) -> int:
    from stick_mj.exceptions import PolicyError, field_error
    from stick_mj.policy import NeckPolicy
    from stick_mj.policy_plots import plot_policy

    if not args.stripe > 0:
        raise field_error(PolicyError, "--stripe", "stripe", args.stripe, "must be positive")
    policy = NeckPolicy.load(args.weights)
    for path in plot_policy(policy, args.out, args.stripe):
        print(f"wrote {path}")
    return 0


COMMANDS = {"model": (add_model, run_model)}

COMMANDS["plot-policy"] = (add_plot_policy, run_plot_policy)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="stick-mj", description="Wall-climbing stick agents in MuJoCo physics.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add, _ in COMMANDS.values():
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command][1](args)
    except StickMjError as exc:
        print(f"stick-mj: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stick-mj: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
