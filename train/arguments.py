"""Command lines of the training scripts: a dataclass of documented arguments, as CleanRL's.

Each field has a default and ``metadata={"help": ...}``; :func:`parse` builds the parser
from them (``--snake-case`` flags, ``--x/--no-x`` for booleans, one-line errors with exit 2)
and :func:`resumed` merges a checkpoint's arguments with the ones a resumed run may change.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from stick_mj.exceptions import PolicyError, field_error


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse(cls: type, prog: str, description: str, argv: list[str] | None = None) -> tuple[Any, set[str]]:
    """The dataclass ``cls`` from the command line, and the names of the flags that were given."""
    parser = _Parser(prog=prog, description=description)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=None, help=f.metadata["help"])
        else:
            kind = {"int": int, "float": float, "str": str, "Path": Path}[str(f.type)]
            parser.add_argument(flag, type=kind, default=None, help=f"{f.metadata['help']} (default {f.default})")
    ns = parser.parse_args(argv)
    given = {k for k, v in vars(ns).items() if v is not None}
    return cls(**{k: v for k, v in vars(ns).items() if v is not None}), given


def to_dict(args: Any) -> dict:
    """JSON-able arguments (paths as strings)."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(args).items()}


def resumed(args: Any, given: set[str], saved: dict, resumable: set[str], source: str) -> Any:
    """The checkpoint's arguments ``saved``, with the ``resumable`` ones taken from ``args``; a
    given flag outside ``resumable`` that differs from the checkpoint is a PolicyError."""
    cls = type(args)
    saved = dict(saved)
    names = {f.name for f in dataclasses.fields(cls)}
    if set(saved) != names:
        raise field_error(PolicyError, source, "args", sorted(set(saved) ^ names), "do not match this script's")
    mine = to_dict(args)
    for name in given - resumable:
        if mine[name] != saved[name]:
            raise field_error(PolicyError, source, f"args.{name}", saved[name],
                              f"the checkpoint was trained with this, not {mine[name]!r}")
    for name in resumable:
        saved[name] = getattr(args, name)
    saved["out"] = Path(saved["out"])
    return cls(**saved)
