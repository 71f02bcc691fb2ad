"""The input and output policy every command follows (docs/io-policy.md).

An output is a regular file or a path that does not exist yet (a device, FIFO, socket, folder or
symbolic link there is refused, never followed), written beside its target and renamed onto it
(:mod:`stick_mj.infra.atomic`); an input is a regular file of at most :data:`MAX_INPUT_BYTES`,
opened without blocking; ids and names are printable strings of at most :data:`MAX_NAME_CHARS`
characters (:func:`check_name`), and every number of an agent, route, plan or weights file has a
range, a ``*_RANGE`` constant, checked when the file is read (:func:`check_number`).
:func:`int_flag` and :func:`float_flag` are argparse ``type=`` functions (a value out of range is
one line naming the flag, exit 2); :func:`check_gl` checks ``MUJOCO_GL`` where a command renders
and :func:`neutral_gl` makes one that never renders independent of it. Every rule, with its
reason and its error message: docs/io-policy.md.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import stat
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path

from stick_mj.infra.exceptions import OutputError, StickMjError, field_error

MAX_INPUT_BYTES = 64 * 2**20
"""Largest input file, bytes (a plan of 10^5 ticks of a 64-link agent is about 60 MB)."""

MAX_NAME_CHARS = 100
"""Longest id or name (holds, effectors, nodes, chains, agents, routes)."""

# ranges of the numbers in agent, route, plan and weights files (closed intervals)
CONTROL_DT_RANGE = (1e-3, 1.0)
"""Control timestep, s: 1 ms to 1 s (the physics does control_dt / 2 ms steps per tick)."""
LENGTH_RANGE = (1e-3, 10.0)
"""Link length, m."""
MASS_RANGE = (1e-3, 1e3)
"""Link mass and hand mass, kg."""
RATE_RANGE = (1e-3, 100.0)
"""Joint rate limit, rad/s."""
ANGLE_LIMIT = 2 * math.pi
"""Joint range bounds lie in [-2 pi, 2 pi], rad (or null: unbounded)."""
COORDINATE_LIMIT = 1e3
"""Hold coordinates and plan root positions lie in [-1000, 1000], m."""
PLAN_ANGLE_LIMIT = 1e4
"""Plan joint angles lie in [-10^4, 10^4] rad (unwrapped absolute angles may pass 2 pi)."""
WEIGHT_LIMIT = 1e4
"""Neck-policy network weights lie in [-10^4, 10^4]."""
MAX_LINKS = 64
"""Most links of an agent (``chain:N`` takes N <= 64)."""
MAX_HOLDS = 1000
"""Most holds of a route."""
MAX_SEQUENCE = 10_000
"""Longest hold sequence of a route."""

# ranges of command-line numbers
SEED_RANGE = (0, 2**32 - 1)
WORKERS_RANGE = (1, 1024)
FPS_RANGE = (1, 240)
TICKS_RANGE = (1, 10_000_000)
SEEDS_RANGE = (1, 100_000)
EPISODES_RANGE = (1, 100_000)
"""``eval-policy --episodes``: held-out goals per network (one batched rollout of that many)."""
EPISODE_TICKS_RANGE = (1, 100_000)
"""``eval-policy --ticks``: planner ticks per kinematic episode."""
GOALS_RANGE = (1, 10_000)
"""``eval-policy --goals``: held-out goals per side, one physics climb each."""
OFFSET_LIMIT = 10.0
"""``eval-policy --offset``: each coordinate in [-10, 10] m (the longest link)."""

GL_WORKING = ("egl (offscreen, the default; Mesa's software renderer works), osmesa (needs libOSMesa), "
              "glx (needs an X display)")


# --- names and numbers in input files ----------------------------------------------------


def check_name(value: object, error: type[StickMjError], source: str, field: str) -> str:
    """``value`` if it is a valid id or name: a non-empty printable string of at most
    :data:`MAX_NAME_CHARS` characters; else a one-line ``error`` showing it escaped."""
    if not isinstance(value, str) or not value:
        raise field_error(error, source, field, value, "must be a non-empty string")
    if not value.isprintable():
        raise field_error(error, source, field, value, "must be printable (no NUL, tab or line break)")
    if len(value) > MAX_NAME_CHARS:
        raise field_error(error, source, field, value, f"is longer than {MAX_NAME_CHARS} characters")
    return value


def check_number(value: object, error: type[StickMjError], *, source: str, field: str,
                 bounds: tuple[float, float], unit: str = "") -> float:
    """``float(value)`` if it is a JSON number in the closed interval ``bounds = (lo, hi)``; else a
    one-line ``error`` naming ``source``, ``field`` and the interval (in ``unit``)."""
    lo, hi = bounds
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise field_error(error, source, field, value, "must be a number")
    try:
        x = float(value)
    except OverflowError:  # an int beyond the float range
        x = math.inf if value > 0 else -math.inf
    if not lo <= x <= hi:
        raise field_error(error, source, field, value, f"must be in [{lo:g}, {hi:g}]{unit and ' ' + unit}")
    return x


# --- input files ----------------------------------------------------------------------------

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISREG, "a regular file"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def read_input(path: str | Path, error: type[StickMjError], source: str | None = None,
               limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file ``path`` (at most ``limit``); anything else is one line of
    ``error``. The file is opened without blocking and checked on the open descriptor, so a
    FIFO or device is refused, never read."""
    source = source or str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise field_error(error, source, "file", str(path), "no such file") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise field_error(error, source, "file", str(path), f"cannot read: {_why(exc)}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise field_error(error, source, "file", str(path), f"is {_kind(st.st_mode)}, not a regular file")
    with os.fdopen(fd, "rb") as f:
        if st.st_size > limit:
            raise field_error(error, source, "file", str(path), f"is {st.st_size} bytes, more than the {limit} allowed")
        try:
            data = f.read(limit + 1)
        except OSError as exc:
            raise field_error(error, source, "file", str(path), f"cannot read: {_why(exc)}") from None
    if len(data) > limit:
        raise field_error(error, source, "file", str(path), f"is more than the {limit} bytes allowed")
    return data


def _why(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or str(exc)


# --- outputs ------------------------------------------------------------------------------


def _path_text(path: str | Path, source: str | None) -> tuple[str, str]:
    text = os.fspath(path)
    source = source or text
    if not text:
        raise field_error(OutputError, source, "path", text, "is empty")
    if "\0" in text:
        raise field_error(OutputError, source, "path", text, "contains a NUL byte")
    return text, source


def check_output(path: str | Path, source: str | None = None) -> Path:
    """``Path(path)`` if the output policy lets a command write it, else a one-line
    :class:`OutputError` naming ``source`` (the flag) or the path."""
    text, source = _path_text(path, source)
    if text.endswith(os.sep) or Path(text).name in ("", ".", ".."):
        raise field_error(OutputError, source, "path", text, "names a folder, not a file")
    p = Path(text)
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        st = None
    except OSError as exc:  # a file as a parent (ENOTDIR), a name too long, no permission
        raise field_error(OutputError, source, "path", text, f"cannot be written: {_why(exc)}") from None
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise field_error(OutputError, source, "path", text,
                              "is a symbolic link (outputs replace only regular files: give the link's target)")
        if not stat.S_ISREG(st.st_mode):
            raise field_error(OutputError, source, "path", text, f"is {_kind(st.st_mode)} (outputs are regular files)")
    _check_parent(p, source)
    return p


def check_output_dir(path: str | Path, source: str | None = None) -> Path:
    """``Path(path)`` if it is an existing folder (a link to a folder is followed: the files
    go inside it) or a new one whose parent exists; else a one-line :class:`OutputError`."""
    text, source = _path_text(path, source)
    p = Path(text)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        if p.is_symlink():
            raise field_error(OutputError, source, "path", text, "is a dangling symbolic link") from None
        _check_parent(p, source)
        return p
    except OSError as exc:
        raise field_error(OutputError, source, "path", text, f"cannot be written: {_why(exc)}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise field_error(OutputError, source, "path", text, f"is {_kind(st.st_mode)}, not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise field_error(OutputError, source, "path", text, "is a folder that is not writable")
    return p


def make_output_dir(path: str | Path, source: str | None = None) -> Path:
    """Check ``path`` with :func:`check_output_dir` and create it (one level) if missing."""
    p = check_output_dir(path, source)
    try:
        p.mkdir(exist_ok=True)
    except OSError as exc:
        raise field_error(OutputError, source or str(p), "path", str(p), f"cannot create: {_why(exc)}") from None
    return p


def _check_parent(p: Path, source: str) -> None:
    parent = p.parent
    try:
        st = os.stat(parent)
    except FileNotFoundError:
        raise field_error(OutputError, source, "path", str(p),
                          f"the folder {str(parent)!r} does not exist (create it first)") from None
    except OSError as exc:
        raise field_error(OutputError, source, "path", str(p), f"cannot be written: {_why(exc)}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise field_error(OutputError, source, "path", str(p), f"{str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise field_error(OutputError, source, "path", str(p), f"the folder {str(parent)!r} is not writable")


def path_exists(path: str | Path) -> bool:
    """Whether anything is at ``path``; a path no file can have (too long, a NUL) is not an error."""
    try:
        os.stat(path)
    except (OSError, ValueError):
        return False
    return True


def _identity(path: Path) -> str | tuple[int, int]:
    """What makes two paths one file: its device and inode if it exists (hard links too), else
    the resolved path."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return os.path.realpath(os.path.abspath(path))
    return st.st_dev, st.st_ino


def check_distinct(outputs: Mapping[str, Iterable[Path]], inputs: Mapping[str, Iterable[Path]] | None = None) -> None:
    """Raise :class:`OutputError` if two outputs (flag -> the files it writes) name the same
    file, or an output names one of the ``inputs`` (flag -> the files it reads)."""
    seen: dict[str | tuple[int, int], str] = {}
    for flag, paths in outputs.items():
        for p in paths:
            key = _identity(p)
            if key in seen and seen[key] != flag:
                raise field_error(OutputError, flag, "path", str(p), f"is also the output of {seen[key]}")
            seen[key] = flag
    for flag, p in ((flag, p) for flag, paths in (inputs or {}).items() for p in paths):
        if path_exists(p) and _identity(Path(p)) in seen:
            raise field_error(OutputError, seen[_identity(Path(p))], "path", str(p),
                              f"is the input file of {flag}: an output would overwrite it")


class OutputFile(type(Path())):
    """A path given as an output file on the command line (:func:`output_file`)."""


class OutputDir(type(Path())):
    """A path given as an output folder, and the names of the files written into it."""

    names: tuple[str, ...] = ()

    def files(self) -> list[Path]:
        return [Path(self) / n for n in self.names]


def output_file(flag: str, *suffixes: str):
    """argparse ``type=`` for an output file: checked by :func:`check_output`, named by ``flag``;
    with ``suffixes``, the file name must end in one of them (the format follows the name)."""

    def parse(text: str) -> OutputFile:
        try:
            check_output(text, flag)
        except OutputError as exc:
            raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[1]) from None
        if suffixes and Path(text).suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(
                f"path={text!r}: the file name must end in {' or '.join(suffixes)}")
        return OutputFile(text)

    return parse


def output_dir(flag: str, *names: str):
    """argparse ``type=`` for an output folder into which the files ``names`` are written."""

    def parse(text: str) -> OutputDir:
        try:
            p = check_output_dir(text, flag)
            for name in names:
                if (p / name).exists() or (p / name).is_symlink():
                    check_output(p / name, flag)
        except OutputError as exc:
            raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[1]) from None
        out = OutputDir(text)
        out.names = names
        return out

    return parse


def outputs_of(namespace: argparse.Namespace | Mapping) -> dict[str, list[Path]]:
    """The output files a parsed command line names: flag -> files."""
    items = vars(namespace).items() if isinstance(namespace, argparse.Namespace) else namespace.items()
    out: dict[str, list[Path]] = {}
    for dest, value in items:
        flag = "--" + dest.replace("_", "-")
        if isinstance(value, OutputDir):
            out[flag] = value.files()
        elif isinstance(value, OutputFile):
            out[flag] = [Path(value)]
    return out


# --- command-line numbers -----------------------------------------------------------------


_WHOLE = re.compile(r"[+-]?[0-9]{1,30}")


def int_flag(lo: int, hi: int):
    """argparse ``type=``: a whole number in ``[lo, hi]``."""

    def parse(text: str) -> int:
        value = parse_whole(text)
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number from {lo} to {hi}")
        return value

    parse.__name__ = "whole number"
    return parse


def name_flag(text: str) -> str:
    """argparse ``type=`` of a name flag (``--controller``, ``--task``): :func:`check_name`'s rule,
    so an empty value is refused rather than read as the default."""
    try:
        return check_name(text, StickMjError, "flag", "value")
    except StickMjError as exc:
        raise argparse.ArgumentTypeError(f"{text[:80]!r}: {str(exc).rsplit(': ', 1)[1]}") from None


name_flag.__name__ = "name"

_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")


def parse_whole(text: str) -> int | None:
    """``text`` as a whole number written in ASCII digits (at most 30), else None: Python's
    ``int`` also reads ``1_0``, ``" 5"`` and other scripts' digits."""
    return int(text) if _WHOLE.fullmatch(text) else None


def parse_number(text: str) -> float | None:
    """``text`` as a decimal number written in ASCII (``0.5``, ``-2``, ``1e-3``), else None:
    Python's ``float`` also reads ``1_0``, ``" 0.5"``, other scripts' digits, ``inf`` and ``nan``."""
    if not _DECIMAL.fullmatch(text):
        return None
    return float(text) + 0.0  # (-0 is 0)


def float_flag(lo: float, hi: float, lo_open: bool = False):
    """argparse ``type=``: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"

    def parse(text: str) -> float:
        value = parse_number(text)
        if value is None or not (lo < value if lo_open else lo <= value) or not value <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: must be a number in {interval}")
        return value

    parse.__name__ = "number"
    return parse


# --- MUJOCO_GL ----------------------------------------------------------------------------


def neutral_gl() -> None:
    """For a command that never renders: any ``MUJOCO_GL`` but ``egl`` becomes ``disable``, so
    a value that would fail MuJoCo's import (``bogus``, ``osmesa`` without its library) does
    not matter."""
    if os.environ.get("MUJOCO_GL", "egl") != "egl":
        os.environ["MUJOCO_GL"] = "disable"


def check_gl(error: type[StickMjError]) -> None:
    """For a command that renders: ``MUJOCO_GL`` (default ``egl``) must make an offscreen GL
    context here; else one line naming the variable, its value and the working values."""
    value = os.environ.setdefault("MUJOCO_GL", "egl")
    where = "environment"
    if value.lower().strip() not in ("egl", "osmesa", "glx"):
        raise field_error(error, where, "MUJOCO_GL", value, f"offscreen rendering needs one of: {GL_WORKING}")
    if value.lower().strip() == "glx" and not os.environ.get("DISPLAY"):
        raise field_error(error, where, "MUJOCO_GL", value, f"glx needs an X display (DISPLAY is not set); "
                          f"working values: {GL_WORKING}")
    try:
        import mujoco

        with warnings.catch_warnings():
            warnings.simplefilter("error")  # GLFW reports a missing display as warnings
            if value.lower().strip() == "glx":  # before a GLContext, whose __del__ fails if it fails
                import glfw

                glfw.init()
            context = mujoco.GLContext(16, 16)
            try:
                context.make_current()
            finally:
                context.free()
    except Exception as exc:  # noqa: BLE001 - every GL backend fails in its own way
        why = " ".join(str(exc).split())[:120] or type(exc).__name__
        raise field_error(error, where, "MUJOCO_GL", value,
                          f"cannot make an offscreen GL context ({why}); working values: {GL_WORKING}") from None
