"""The ``stick-mj`` command line.

Each subcommand is a pair ``add_<name>(subparsers)`` / ``run_<name>(args) -> int``
(:mod:`~stick_mj.commands.climb_commands`, :mod:`~stick_mj.commands.study_commands`); this module
parses and dispatches. Any
:class:`~stick_mj.infra.exceptions.StickMjError` becomes one line on stderr and exit code 2;
Ctrl-C (SIGINT) exits with 130, SIGTERM with 143 and SIGHUP with 129 after the command has cleaned up its
partial outputs and stopped its child processes. Paths, files and numbers follow the input
and output policy of :mod:`stick_mj.infra.io_policy`.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from stick_mj.commands import climb_commands, study_commands
from stick_mj.infra import interrupt
from stick_mj.infra import io_policy as io
from stick_mj.infra.exceptions import SceneError, one_line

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


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _Formatter)
        kwargs.setdefault("epilog", EXIT_CODES)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


_EVERY = {**climb_commands.COMMANDS, **study_commands.COMMANDS}
COMMANDS = {name: _EVERY[name] for name in ("model", "plot-policy", "check", "climb", "experiment", "eval-policy",
                                              "view", "reach", "plan-route", "random-wall")}
"""Every subcommand: name -> (add_<name>, run_<name>), in the order of ``--help``."""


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
    """The command line's exit code (:func:`interrupt.run_command`: from the parsing on, whose
    set-up imports modules too); a command that ran returns its own."""
    code, returned = interrupt.run_command("stick-mj", lambda: _main(argv))
    return code if returned is None else returned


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
