"""The flags and checks several ``stick-mj`` subcommands share: the grip model's flags and their
rule, the agent's help text, and the controller a climb runs when none is given."""

from __future__ import annotations

import argparse

from stick_mj.infra import io_policy as io
from stick_mj.infra.exceptions import SceneError, field_error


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


def check_grip_limits(grip: str, torque: float | None, force: float | None) -> None:
    """``--grip-torque`` only with a ``hand`` grip, ``--grip-force`` with ``pin`` or ``hand``
    (:data:`stick_mj.world.grips.GRIPS_OF_LIMIT`)."""
    from stick_mj.world.grips import GRIPS_OF_LIMIT

    for flag, value in (("--grip-torque", torque), ("--grip-force", force)):
        grips = GRIPS_OF_LIMIT[flag[2:].replace("-", "_")]
        if value is not None and grip not in grips:
            raise field_error(SceneError, flag, flag[2:].replace("-", "_"), value,
                              f"applies to --grip {' or '.join(grips)} only (this run's: --grip {grip})")


AGENT_HELP = "preset (chain4, two_arm, four_limb, humanoid, chain:N) or agent JSON file"
