"""The one climb loop: any climber on any body, with the rules every climb shares and its observers.

:func:`run_climb` lets the climber decide between ticks, checks the move budget and the tick cap,
asks the climber for the tick's reference, has the body play it, and ends at the climber's
:class:`~stick_mj.climbers.base.Stop`, a body that can no longer be driven (divergence,
:func:`stick_mj.world.rules.divergence`; a fall below the floor), the tick cap or a signal
(``interrupted``; the loop never raises on Ctrl-C or SIGTERM). A body that is off the wall when the
climb ends (:func:`stick_mj.world.rules.fallen`) falls on under physics until it comes to rest
(:func:`stick_mj.world.rules.at_rest`) or leaves the wall, so every fall a break causes is simulated
and counted. Observers are told of the start, of every tick and of every
:class:`~stick_mj.simulation.body.Event` (grasp, release, break, fall).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from stick_mj.climbers.base import Climber, Stop
from stick_mj.infra import interrupt
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.body import Event, Falls
from stick_mj.world.rules import FALL_TIME


class Observer:
    """Watches a climb; every method does nothing unless overridden."""

    def started(self, climber: Climber) -> None:
        """The climber stands at the route's start (tick 0)."""

    def ticked(self, climber: Climber) -> None:
        """The body has played a tick (also each tick of a fall after the climb ended)."""

    def happened(self, climber: Climber, events: list[Event]) -> None:
        """``events`` happened to the body (in order), since the last tick or decision."""


class Callback(Observer):
    """An observer that calls ``function(climber)`` at the start, after every tick and after every event."""

    def __init__(self, function: Callable[[Climber], None]):
        self.function = function

    def started(self, climber: Climber) -> None:
        self.function(climber)

    ticked = started

    def happened(self, climber: Climber, events: list[Event]) -> None:
        self.function(climber)


class _Observers:
    def __init__(self, climber: Climber, observers: Iterable[Observer]):
        self.climber, self.observers = climber, list(observers)

    def started(self) -> None:
        for o in self.observers:
            o.started(self.climber)

    def ticked(self) -> None:
        for o in self.observers:
            o.ticked(self.climber)

    def drain(self) -> None:
        events = self.climber.body.drain_events()
        if events:
            for o in self.observers:
                o.happened(self.climber, events)


def run_climb(climber: Climber, *, observers: Iterable[Observer] = (), max_ticks: int | None = None,
              **meta: object) -> dict:
    """Climb until the climber stops, the body cannot go on, ``max_ticks`` or a signal; the summary.

    The summary holds ``meta`` (agent, route, controller, backend, seed), the climber's
    :meth:`~stick_mj.climbers.base.Climber.summary_fields`, ``ticks``, ``sim_time_s``, ``wall_time_s``, the
    body's :meth:`~stick_mj.simulation.body.Body.summary_fields`, ``moves`` and, when the route was not
    finished, ``reason`` (``interrupted`` after a signal: the caller decides whether outputs are kept).
    """
    if max_ticks is not None and (isinstance(max_ticks, bool) or not isinstance(max_ticks, int) or max_ticks < 1):
        raise field_error(PlannerError, "--max-ticks", "max_ticks", max_ticks, "must be a whole number of at least 1")
    body = climber.body
    watch = _Observers(climber, observers)
    wall = time.perf_counter()
    reason: str | None = None
    try:
        watch.started()
        while True:
            interrupt.check()  # a signal whose own exception was swallowed still stops the climb
            stop = climber.decide()
            watch.drain()
            if stop is not None:
                reason = stop.reason
                break
            reason = climber.over_budget() or None
            if reason is not None:
                break
            if max_ticks is not None and climber.ticks >= max_ticks:
                reason = f"max_ticks: {max_ticks} ticks used"
                break
            reference = climber.tick()
            if isinstance(reference, Stop):
                reason = reference.reason
                break
            realised = body.apply(reference)
            climber.ticked(realised)
            watch.drain()
            watch.ticked()
            if not realised:
                reason = body.stop_reason or "diverged"
                break
        _fall_on(body, watch)
    except KeyboardInterrupt:
        reason = "interrupted"
    record = climber.summary_fields()
    moves = record.pop("moves")
    summary = dict(meta)
    summary.update(record)
    summary.update(ticks=climber.ticks, sim_time_s=round(body.time, 6),
                   wall_time_s=round(time.perf_counter() - wall, 3))
    summary.update(body.summary_fields())
    summary["control_dt_s"] = body.agent.control_dt
    summary["moves"] = moves
    if reason is not None:
        summary["reason"] = reason
    return summary


def _fall_on(body, watch: _Observers) -> None:
    """A body off the wall when the climb ends falls on, holding its reference, until it comes to
    rest or leaves the wall (at most :data:`~stick_mj.world.rules.FALL_TIME` s)."""
    if not isinstance(body, Falls):  # (a kinematic body cannot fall)
        return
    end = body.time + FALL_TIME
    while body.falling() and body.time < end:
        interrupt.check()
        realised = body.apply(body.idle())
        watch.drain()
        watch.ticked()
        if not realised:
            return
