"""Reading the project's JSON inputs (agent, route and plan files) with one-line errors.

Every failure (missing, not a regular file, too large, unreadable, not UTF-8, malformed,
nested too deeply, or a key twice in one object, which ``json.loads`` would silently resolve
by keeping the last) raises the caller's typed error naming the file, the field and the value.
The file is read under the input policy (:func:`stick_mj.infra.io_policy.read_input`).
"""

from __future__ import annotations

import json
from pathlib import Path

from stick_mj.infra.exceptions import StickMjError, field_error, one_line
from stick_mj.infra.io_policy import read_input


class _DuplicateKey(Exception):
    def __init__(self, key: str):
        self.key = key


def _no_duplicate_keys(pairs: list[tuple[str, object]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def read_json(path: str | Path, error: type[StickMjError], source: str | None = None) -> object:
    """The decoded content of the JSON file ``path``; any problem is one line of ``error``."""
    source = source or str(path)
    data = read_input(path, error, source)
    try:
        return json.loads(data.decode("utf-8"), object_pairs_hook=_no_duplicate_keys)
    except UnicodeDecodeError as exc:
        raise field_error(error, source, "file", str(path), f"not UTF-8: {exc}") from None
    except json.JSONDecodeError as exc:
        raise error(f"{source}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise error(f"{source}: malformed JSON: {one_line(str(exc))[:100]}") from None
    except _DuplicateKey as exc:
        raise field_error(error, source, "(object)", exc.key, "duplicate key (ids must be unique)") from None
    except RecursionError:
        raise error(f"{source}: malformed JSON: nested too deeply") from None
