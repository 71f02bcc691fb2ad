"""SIGINT, SIGTERM and SIGHUP, handled alike: the command unwinds as on Ctrl-C and leaves no trace.

:func:`handled` makes the three signals raise :class:`Interrupted` (a ``KeyboardInterrupt``, so
every clean-up written for Ctrl-C, temporary files, workers, encoders, runs for a scheduler's or
``timeout``'s SIGTERM and a closed terminal's SIGHUP too). Only the first signal raises: a second
one during the clean-up is remembered but does not cut it short. :func:`exit_code` is ``128 +
signal``: 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP; :func:`exit_now` ends the process with
it. Worker processes call :func:`worker_signals`: they ignore SIGINT (the parent handles Ctrl-C and
stops them) and die on SIGTERM and SIGHUP.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import TypeVar

from stick_mj.infra.exceptions import StickMjError, one_line

T = TypeVar("T")

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""The signals a command stops on (a terminal's hang-up included: its workers must not be left)."""
_received: list[int] = []


class Interrupted(KeyboardInterrupt):
    """One of :data:`SIGNALS` arrived (``signum``)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_deferring: list[int] = []
"""Signals that arrived within :func:`deferred` blocks, raised when the outermost ends."""
_depth = [0]


_retrying: list[int] = []
"""The first signal, when its raise waits for Python to leave code that would lose it (:func:`_loses`)."""
RETRY_SECONDS = 0.002


def _loses(frame: FrameType | None) -> bool:
    """Whether an exception raised in ``frame`` would be lost, turned into another, or leave a
    module half made: ``__del__`` methods and weakref callbacks (printed as "Exception ignored in
    ..." and dropped), and any frame inside an import, the module's own code included (a failed C
    extension's import becomes "ImportError: initialization failed"; torch interrupted in the
    middle of its ``__init__`` aborted the process, SIGABRT, with no clean-up), so a signal in an
    import waits until the outermost import has finished."""
    if frame is None:
        return False
    code = frame.f_code
    if code.co_name == "__del__" or os.path.basename(code.co_filename) in ("weakref.py", "_weakrefset.py"):
        return True
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _handler(signum: int, frame: FrameType | None) -> None:
    if _retrying:
        signum = _retrying.pop()
    else:
        _received.append(signum)
        if len(_received) > 1:
            return  # a second signal during the clean-up: on record, the clean-up goes on
    if _depth[0]:
        _deferring.append(signum)
        return
    if _loses(frame):  # raise it a moment later, in ordinary code (another thread sends it again)
        _retrying.append(signum)
        timer = threading.Timer(RETRY_SECONDS, _resend, (signum,))
        timer.daemon = True
        timer.start()
        return
    raise Interrupted(signum)


def _resend(signum: int) -> None:
    if _retrying:  # not yet raised another way (:func:`_consume`)
        signal.pthread_kill(threading.main_thread().ident, signum)


def _consume() -> None:
    """The first signal is being raised or reported: a retry of it still on its way is a second
    signal (on record, not raised), so it cannot cut short the clean-up or the report it started
    (a retried SIGHUP raised again inside ``run_command``'s own ``PROG: interrupted`` line)."""
    _retrying.clear()


def check() -> None:
    """Raise :class:`Interrupted` if a signal has arrived (outside :func:`deferred` blocks): for
    a work loop to call at each step. The handler's own raise can be lost: landing in a callback
    whose exceptions Python ignores (a weakref callback of the import system, "Exception ignored
    in ... _get_module_lock"), it was swallowed and a climb ran on after its SIGINT."""
    if _received and not _depth[0]:
        _consume()
        raise Interrupted(_received[0])


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within the block a first SIGINT or SIGTERM waits; it is raised as :class:`Interrupted`
    when the block ends (e.g. between creating a temporary file and knowing its name). The
    handler runs in the main thread whichever thread the signal hit, so this holds with
    other threads running too, where blocking the signal in one thread would not."""
    _depth[0] += 1
    try:
        yield
    finally:
        _depth[0] -= 1
        if not _depth[0] and _deferring:
            raise Interrupted(_deferring.pop())


@contextlib.contextmanager
def handled() -> Iterator[None]:
    """Within the block, :data:`SIGNALS` to this (main) process raise :class:`Interrupted`;
    the previous handlers come back after it."""
    _received.clear()
    _deferring.clear()
    _retrying.clear()
    previous = {signum: signal.signal(signum, _handler) for signum in SIGNALS}
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def run_command(prog: str, job: Callable[[], T]) -> tuple[int, T | None]:
    """``(exit code, result)`` of a command's ``job`` within :func:`handled`: 0 and its result; a
    usage error's (argparse's ``SystemExit``) code; an interrupt, ``128 + signal`` and the line
    ``PROG: interrupted``; a :class:`StickMjError`, exit code 2 and ``PROG: error: ...`` on one
    line (the result is then None). Any other exception is a bug and propagates, unless a signal
    arrived first: then it is the signal's exception turned into another (in an import, mujoco's
    "initialization failed"; in C code that reports it as its own error, torch's tensor from a
    safetensors file: "not a readable safetensors file") and reported as the interrupt."""
    with handled():
        try:
            return 0, job()
        except SystemExit as exc:
            return int(exc.code or 0), None
        except KeyboardInterrupt as exc:
            _consume()
            print(f"{prog}: interrupted", file=sys.stderr)
            return exit_code(exc), None
        except Exception as exc:
            _consume()
            if received():
                print(f"{prog}: interrupted", file=sys.stderr)
                return exit_code(), None
            if not isinstance(exc, StickMjError):
                raise
            print(f"{prog}: error: {one_line(str(exc))}", file=sys.stderr)
            return 2, None


def received() -> bool:
    """Whether a signal has arrived within :func:`handled` (its exception may have become another)."""
    return bool(_received)


def exit_at_once(prog: str) -> None:
    """Until :func:`handled`: :data:`SIGNALS` end the process at once with ``128 + signal`` and the
    line ``PROG: interrupted``. For a command's first lines, before its imports (a signal
    there raised in the middle of them: a traceback, or mujoco's "initialization failed"),
    when nothing is there to clean up yet; :func:`handled` comes back to it after its block."""
    line = f"{prog}: interrupted\n".encode()

    def stop(signum: int, frame: FrameType | None) -> None:
        os.write(2, line)
        os._exit(128 + signum)

    for signum in SIGNALS:
        signal.signal(signum, stop)


def exit_code(exc: BaseException | None = None) -> int:
    """The exit status of a run stopped by ``exc`` (a KeyboardInterrupt): 128 + the first signal."""
    if isinstance(exc, Interrupted):
        return 128 + exc.signum
    return 128 + (_received[0] if _received else signal.SIGINT)


def worker_signals() -> None:
    """In a worker process: ignore SIGINT, die on SIGTERM and SIGHUP (undo :func:`handled` after a
    fork), with no signal on record (the parent's, forked with it, made every run of a sweep
    raise in its first :func:`check`: the parent handles its own signals)."""
    _received.clear()
    _deferring.clear()
    _retrying.clear()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def exit_now(code: int) -> None:
    """Exit with ``code``; after an interrupt (``code >= 128``: every output and worker is
    already cleaned up) without the interpreter's teardown, which takes a second or more once
    torch is imported, so a stopped command ends at once. Else the command has ended: the
    signals are ignored during that teardown (Python's would restore their default actions
    first, so one there was death by the signal), and the exit code is the command's."""
    if code < 128:
        for signum in SIGNALS:
            signal.signal(signum, signal.SIG_IGN)
        sys.exit(code)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
