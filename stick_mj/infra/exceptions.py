"""Typed exceptions. Every message is one line naming the source (file), the field and the value.

The CLI turns any :class:`StickMjError` into that line on stderr and exit code 2.
"""

from __future__ import annotations


class StickMjError(Exception):
    """Base class of every error stick_mj raises on bad input or a failed run."""


class AgentError(StickMjError, ValueError):
    """An agent description (preset name or JSON file) is invalid."""


class RouteError(StickMjError, ValueError):
    """A route file or built-in route is invalid, or does not fit the agent."""


class SceneError(StickMjError, ValueError):
    """A scene option is invalid."""


class PlannerError(StickMjError, ValueError):
    """A planner or controller option is invalid."""


class PolicyError(StickMjError, ValueError):
    """A policy weights file is missing, corrupt or does not fit the agent."""


class PlanFileError(StickMjError, ValueError):
    """A kinematic plan file is malformed."""


class SummaryError(StickMjError, ValueError):
    """A climb summary file (``stick-mj climb --summary``) is malformed or does not fit its use."""


class CheckError(StickMjError, ValueError):
    """A plausibility-check option is invalid."""


class SweepError(StickMjError, ValueError):
    """A sweep description, its options or its ``runs.csv`` is invalid."""


class ViewerError(StickMjError, RuntimeError):
    """The live viewer cannot run (no display) or was given a bad option."""


class OutputError(StickMjError, ValueError):
    """An output path breaks the output policy (stick_mj.infra.io_policy) or cannot be written."""


def one_line(text: str) -> str:
    """``text`` with line breaks and other unprintable characters escaped, so it stays one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def field_error(cls: type[StickMjError], source: str, field: str, value: object, why: str) -> StickMjError:
    """Build the one-line message ``source: field=value: why`` as an exception of type ``cls``."""
    text = repr(value)
    if len(text) > 80:
        text = text[:77] + "..."
    return cls(one_line(f"{source}: {field}={text}: {why}"))
