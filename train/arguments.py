"""Command lines of the training scripts: a dataclass of documented arguments, as CleanRL's.

Each field is made by :func:`arg`: a default, a help text and, for numbers, the documented
:class:`Range` (docs/io-policy.md), for strings the allowed ``choices``. :func:`parse` builds
the parser from them (``--snake-case`` flags, ``--x/--no-x`` for booleans; a whole number is
ASCII digits, a real number a finite decimal, as every ``stick-mj`` flag) and every error is
one line with exit code 2. :func:`check` applies the same rules to values that did not come
from the command line (a library call, a checkpoint's arguments), and :func:`resumed` merges a
checkpoint's arguments with the ones a resumed run may change. :func:`run` is every script's
``main``: SIGTERM handled as Ctrl-C, an error one line with exit code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stick_mj.infra import interrupt
from stick_mj.infra.exceptions import PolicyError, field_error
from stick_mj.infra.io_policy import parse_number, parse_whole


@dataclass(frozen=True)
class Range:
    """A closed interval, or open at either end."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    def holds(self, x: float) -> bool:
        return (self.lo < x if self.lo_open else self.lo <= x) and (x < self.hi if self.hi_open else x <= self.hi)

    def text(self, whole: bool) -> str:
        if whole:
            return f"must be a whole number from {self.lo} to {self.hi}"
        left, right = "([" [not self.lo_open], ")]" [not self.hi_open]
        return f"must be a number in {left}{self.lo:g}, {self.hi:g}{right}"


def arg(default: Any, help: str, *, range: Range | None = None, choices: tuple[str, ...] | None = None):
    """A dataclass field of a training script's arguments."""
    return dataclasses.field(default=default, metadata={"help": help, "range": range, "choices": choices})


def _reason(f: dataclasses.Field, value: object) -> str | None:
    """Why ``value`` is not a valid value of the field ``f`` (None: it is)."""
    kind, rng, choices = str(f.type), f.metadata.get("range"), f.metadata.get("choices")
    if kind == "bool":
        return None if isinstance(value, bool) else "must be true or false"
    if kind in ("str", "Path"):
        if not isinstance(value, str):
            return "must be a string"
        if choices is not None and value not in choices:
            return f"must be one of {', '.join(choices)}"
        return None
    if isinstance(value, bool) or not isinstance(value, int if kind == "int" else (int, float)):
        return rng.text(kind == "int") if rng else f"must be a {'whole ' if kind == 'int' else ''}number"
    if kind == "float" and not math.isfinite(value):
        return rng.text(False) if rng else "must be a finite number"
    if rng is not None and not rng.holds(value):
        return rng.text(kind == "int")
    return None


def _flag_type(f: dataclasses.Field) -> Callable[[str], Any]:
    kind = str(f.type)

    def parse(text: str) -> Any:
        value: Any = text  # text that is not a number fails the number's check
        if kind == "int" and parse_whole(text) is not None:
            value = parse_whole(text)
        elif kind == "float" and parse_number(text) is not None:
            value = parse_number(text)
        why = _reason(f, value)
        if why is not None:
            raise argparse.ArgumentTypeError(f"{text!r}: {why}")
        return Path(value) if kind == "Path" else value

    parse.__name__ = {"int": "whole number", "float": "number"}.get(kind, "value")
    return parse


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse(cls: type, prog: str, description: str, argv: list[str] | None = None) -> tuple[Any, set[str]]:
    """The dataclass ``cls`` from the command line, and the names of the flags that were given."""
    parser = _Parser(prog=prog, description=description, allow_abbrev=False)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        if str(f.type) == "bool":
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=None, help=f.metadata["help"])
        else:
            rng, choices = f.metadata.get("range"), f.metadata.get("choices")
            rule = rng.text(str(f.type) == "int") if rng else f"must be one of {', '.join(choices)}" if choices else ""
            parser.add_argument(flag, type=_flag_type(f), default=None,
                                help=f"{f.metadata['help']} (default {f.default}{'; ' + rule if rule else ''})")
    ns = parser.parse_args(argv)
    given = {k for k, v in vars(ns).items() if v is not None}
    return cls(**{k: v for k, v in vars(ns).items() if v is not None}), given


def check(args: Any, source: str) -> None:
    """Every argument of the dataclass ``args`` has its field's type, range and choices; else
    one line naming ``source`` and the flag (the rules :func:`parse` applies to the command line)."""
    for f in dataclasses.fields(args):
        value = getattr(args, f.name)
        why = _reason(f, str(value) if isinstance(value, Path) else value)
        if why is not None:
            raise field_error(PolicyError, source, "--" + f.name.replace("_", "-"), value, why)


def to_dict(args: Any) -> dict:
    """JSON-able arguments (paths as strings)."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(args).items()}


def resumed(args: Any, given: set[str], saved: object, resumable: set[str], source: str) -> Any:
    """The checkpoint's arguments ``saved``, with the ``resumable`` ones taken from ``args``; a
    given flag outside ``resumable`` that differs from the checkpoint, or a saved argument of
    the wrong type or out of its range, is a PolicyError naming ``source``."""
    cls = type(args)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if not isinstance(saved, dict):
        raise field_error(PolicyError, source, "args", type(saved).__name__, "must be a dictionary of arguments")
    if set(saved) != set(fields):
        raise field_error(PolicyError, source, "args", sorted(set(saved) ^ set(fields), key=str),
                          "do not match this script's")
    for name, f in fields.items():
        why = _reason(f, saved[name])
        if why is not None:
            raise field_error(PolicyError, source, f"args.{name}", saved[name], why)
    saved = dict(saved)
    mine = to_dict(args)
    for name in sorted(given - resumable):
        if mine[name] != saved[name]:
            raise field_error(PolicyError, source, f"args.{name}", saved[name],
                              f"the checkpoint was trained with this, not {mine[name]!r}")
    for name in resumable:
        saved[name] = getattr(args, name)
    saved["out"] = Path(saved["out"])
    return cls(**saved)


def run_and_report(prog: str, job: Callable[[], Any], report: Callable[..., str]) -> int:
    """The exit code of a script's ``job`` (:func:`stick_mj.infra.interrupt.run_command`: SIGINT,
    SIGTERM and SIGHUP raise as Ctrl-C, so the script checkpoints and unwinds, exit code 128 + the
    signal; a usage error or a :class:`StickMjError` is one line on stderr and exit code 2); a
    job that finished prints ``report(*result)``."""
    code, done = interrupt.run_command(prog, job)
    if done is not None:
        print(report(*done))
    return code


def wrote_policy(args: Any, policy: Any) -> str:
    """The last line of a run that wrote ``OUT/policy.safetensors`` (a :class:`tasks.learned.LearnedPolicy`)."""
    info = policy.info
    amount = f"{info['steps']} steps" if "steps" in info else f"{info['pairs']} pairs"
    return (f"wrote {args.out / 'policy.safetensors'}: {amount} in {info['train_minutes']} min, "
            f"success {info['success']:.0%} over {args.eval_episodes} held-out episodes")
