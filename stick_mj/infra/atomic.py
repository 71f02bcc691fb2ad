"""Atomic output files: written to a temporary file beside the target, then renamed.

A run that fails or is interrupted never leaves a half-written output behind. The target is
checked by the output policy (:func:`stick_mj.infra.io_policy.check_output`: a regular file or a
new one, in an existing folder) first; an error creating, writing or renaming the file is a
one-line :class:`~stick_mj.infra.exceptions.OutputError`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from stick_mj.infra import interrupt
from stick_mj.infra.exceptions import OutputError, field_error
from stick_mj.infra.io_policy import check_output


def _failed(target: Path, exc: OSError) -> OutputError:
    return field_error(OutputError, str(target), "path", str(target), f"cannot write: {exc.strerror or exc}")


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success rename it onto ``target``."""
    target = check_output(target)
    tmp_path: Path | None = None
    try:
        with interrupt.deferred():  # a Ctrl-C cannot land between making the file and naming it
            try:
                fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
            except OSError as exc:
                raise _failed(target, exc) from None
            tmp_path = Path(tmp)
        os.close(fd)
        yield tmp_path
        check_output(target)  # the target may have changed kind during the run
        umask = os.umask(0)
        os.umask(umask)
        try:
            # after the writer: mkstemp makes 0600, and a writer that replaces the file (safetensors) 0600 again
            os.chmod(tmp_path, 0o666 & ~umask)
            os.replace(tmp_path, target)
        except OSError as exc:
            raise _failed(target, exc) from None
    finally:
        if tmp_path is not None:
            tmp_path.unlink(missing_ok=True)


def write_text(target: str | Path, text: str) -> None:
    write_bytes(target, text.encode("utf-8"))


def write_bytes(target: str | Path, data: bytes) -> None:
    with atomic_path(target) as tmp:
        try:
            tmp.write_bytes(data)
        except OSError as exc:
            raise _failed(Path(target), exc) from None
