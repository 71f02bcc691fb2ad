"""Names of the suite's tasks as Gymnasium ids, without importing Gymnasium.

``stick_mj/<domain>-<task>-v0`` names ``suite.load(domain, task)``; :func:`parse_env_id` is
the one reader of such an id (``train.ppo --env-id``, :mod:`tasks.gymnasium_env`).
"""

from __future__ import annotations

import re

from tasks import suite

NAMESPACE = "stick_mj"
VERSION = 0
_ID = re.compile(rf"{NAMESPACE}/([a-z0-9_]+)-([a-z0-9_]+)-v{VERSION}")


def env_id(domain: str, task: str) -> str:
    return f"{NAMESPACE}/{domain}-{task}-v{VERSION}"


def parse_env_id(text: str) -> tuple[str, str] | None:
    """``(domain, task)`` of an id of :func:`env_id`, with or without gymnasium's module prefix
    (``tasks.gymnasium_env:stick_mj/...``); None if it names no task of the suite."""
    text = text.removeprefix("tasks.gymnasium_env:")
    match = _ID.fullmatch(text)
    if match is None or (match[1], match[2]) not in suite.ALL_TASKS:
        return None
    return match[1], match[2]
