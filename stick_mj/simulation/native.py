"""The C half of the physics step (``physics_step.c``), built against the installed MuJoCo on first use.

The library is compiled once per (source, MuJoCo build) into the user's cache directory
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


@functools.cache
def library() -> ctypes.CDLL:
    """The compiled library (built on the first call of a process that finds no cached build)."""
    include, libmujoco = _mujoco_paths()
    source = SOURCE.read_bytes()
    compiler = shlex.split(os.environ.get("CC", "cc"))
    key = hashlib.sha256(source + str(libmujoco.resolve()).encode() + mujoco.__version__.encode()
                         + " ".join(compiler).encode()).hexdigest()[:16]
    target = _cache_dir() / f"physics_step-{key}.so"
    if not target.is_file():
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            built = Path(tmp) / target.name
            command = [*compiler, "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-I", str(include), str(SOURCE),
                       "-o", str(built), str(libmujoco), f"-Wl,-rpath,{libmujoco.parent}", "-lm", "-pthread"]
            try:
                subprocess.run(command, check=True, capture_output=True, text=True)
            except (OSError, subprocess.CalledProcessError) as error:
                why = getattr(error, "stderr", "") or str(error)
                raise NativeBuildError(f"cannot build {SOURCE.name} with {compiler[0]}: "
                                       f"{' '.join(why.split())[:300]}") from None
            os.replace(built, target)  # atomic: a concurrent build of the same key writes the same file
    lib = ctypes.CDLL(str(target))
    lib.stick_measure.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(Grips)]
    lib.stick_measure.restype = ctypes.c_int
    lib.stick_first_breaks.argtypes = [ctypes.POINTER(Grips), ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                       ctypes.c_void_p, ctypes.c_void_p]
    lib.stick_first_breaks.restype = None
    lib.stick_steps.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                ctypes.c_void_p]
    lib.stick_steps.restype = ctypes.c_int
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
