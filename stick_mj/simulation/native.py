"""The C half of the physics step (``physics_step.c``), built against the installed MuJoCo on first use.

:func:`build` builds it and the project's other C (the planner's kernels). A library is compiled
once per (source, flags, MuJoCo build) into the user's cache directory
(``$XDG_CACHE_HOME/stick_mj``, default ``~/.cache/stick_mj``) with the system's C compiler
(``$CC``, default ``cc``) and MuJoCo's own headers and shared library from its wheel; it links
to the very ``libmujoco`` the Python bindings have loaded, so it steps their ``MjModel`` and
``MjData`` through their addresses. See docs/physics.md (Speed) for why it exists.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shlex
import subprocess
import tempfile
from pathlib import Path

import mujoco

from stick_mj.infra.exceptions import StickMjError

SOURCE = Path(__file__).with_name("physics_step.c")

_double_p = ctypes.POINTER(ctypes.c_double)
_int_p = ctypes.POINTER(ctypes.c_int)


class Grips(ctypes.Structure):
    """``grips`` of ``physics_step.c``: the grips' layout, limits and state (see there)."""

    _fields_ = [("k", ctypes.c_int), ("weld", ctypes.c_int), ("eq_effector", _int_p),
                ("tendon_effector", _int_p), ("limited", ctypes.c_int), ("limit_force", ctypes.c_double),
                ("decay", ctypes.c_double), ("gain", ctypes.c_double), ("threshold", ctypes.c_double),
                ("state", _double_p), ("broken", _int_p),
                ("nbroken", ctypes.c_int)]


class ControlIO(ctypes.Structure):
    """``control_io`` of ``physics_step.c``: a suite environment's action map, grips and gather (see there)."""

    _fields_ = [("m", ctypes.c_void_p), ("d", ctypes.c_void_p), ("g", ctypes.c_void_p), ("gain", _double_p),
                ("mid", _double_p), ("added", _int_p), ("action", _double_p), ("ngather", ctypes.c_int),
                ("gather", _int_p), ("base", ctypes.c_void_p), ("gathered", _double_p),
                ("warnings", ctypes.c_int * int(mujoco.mjtWarning.mjNWARNING)),
                ("finished", ctypes.c_int)]


class NativeBuildError(StickMjError, RuntimeError):
    """``physics_step.c`` could not be compiled (no C compiler, or MuJoCo's headers missing): the
    CLI reports it in one line, as any failed run."""


def _mujoco_paths() -> tuple[Path, Path]:
    """MuJoCo's include directory and shared library, from its wheel."""
    root = Path(mujoco.__file__).parent
    libraries = sorted(root.glob("libmujoco.so*")) + sorted(root.glob("libmujoco*.dylib"))
    if not (root / "include" / "mujoco" / "mujoco.h").is_file() or not libraries:
        raise NativeBuildError(f"MuJoCo's headers or library not found under {root}")
    return root / "include", libraries[0]


def _cache_dir() -> Path:
    """``$XDG_CACHE_HOME/stick_mj`` (default ``~/.cache/stick_mj``), or one in the temporary
    directory when that cannot be made (a read-only home)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    for folder in (Path(base) / "stick_mj", Path(tempfile.gettempdir()) / f"stick_mj-{os.getuid()}"):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(folder, os.W_OK):
            return folder
    raise NativeBuildError(f"no writable cache directory for {SOURCE.name} (tried {base} and the temp dir)")


def build(source: Path, *, mujoco_linked: bool, flags: tuple[str, ...] = ("-O2",)) -> ctypes.CDLL:
    """The compiled ``source``, loaded: built once per (source, flags, compiler and, when
    ``mujoco_linked``, MuJoCo build) into the cache directory, with ``-ffp-contract=off`` (the
    same IEEE expressions as written) and, when ``mujoco_linked``, MuJoCo's headers and library."""
    text = source.read_bytes()
    compiler = shlex.split(os.environ.get("CC", "cc"))
    linked: list[str] = []
    key_parts = text + " ".join([*compiler, *flags]).encode()
    if mujoco_linked:
        include, libmujoco = _mujoco_paths()
        linked = ["-I", str(include), str(libmujoco), f"-Wl,-rpath,{libmujoco.parent}"]
        key_parts += str(libmujoco.resolve()).encode() + mujoco.__version__.encode()
    key = hashlib.sha256(key_parts).hexdigest()[:16]
    target = _cache_dir() / f"{source.stem}-{key}.so"
    if not target.is_file():
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            built = Path(tmp) / target.name
            command = [*compiler, *flags, "-ffp-contract=off", "-fPIC", "-shared", str(source), "-o", str(built),
                       *linked, "-lm", "-pthread"]
            try:
                subprocess.run(command, check=True, capture_output=True, text=True)
            except (OSError, subprocess.CalledProcessError) as error:
                why = getattr(error, "stderr", "") or str(error)
                raise NativeBuildError(f"cannot build {source.name} with {compiler[0]}: "
                                       f"{' '.join(why.split())[:300]}") from None
            os.replace(built, target)  # atomic: a concurrent build of the same key writes the same file
    return ctypes.CDLL(str(target))


@functools.cache
def library() -> ctypes.CDLL:
    """The compiled physics step (built on the first call of a process that finds no cached build)."""
    lib = build(SOURCE, mujoco_linked=True)
    lib.stick_measure.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(Grips)]
    lib.stick_measure.restype = ctypes.c_int
    lib.stick_first_breaks.argtypes = [ctypes.POINTER(Grips), ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                       ctypes.c_void_p, ctypes.c_void_p]
    lib.stick_first_breaks.restype = None
    lib.stick_steps.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                ctypes.c_void_p]
    lib.stick_steps.restype = ctypes.c_int
    lib.stick_set_action.argtypes = [ctypes.c_void_p]
    lib.stick_set_action.restype = None
    lib.stick_control_step.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    lib.stick_control_step.restype = ctypes.c_int
    lib.stick_steps_batch.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                      ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_int]
    lib.stick_steps_batch.restype = None
    lib.stick_steps_batch_start.argtypes = lib.stick_steps_batch.argtypes
    lib.stick_steps_batch_start.restype = ctypes.c_int
    lib.stick_steps_batch_wait.argtypes = []
    lib.stick_steps_batch_wait.restype = None
    lib.stick_steps_batch_wait_one.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.stick_steps_batch_wait_one.restype = None
    return lib
