"""The climber protocol: pull-based, one control tick at a time.

A climber is made on a body and a route (its constructor is its reset: a new climber on the same
body starts the climb over). Each :meth:`Climber.tick` returns the reference the body plays this
tick, or a :class:`Stop` with its reason; the one loop (:func:`stick_mj.climbers.loop.run_climb`)
plays the reference, tells the climber with :meth:`Climber.ticked`, and applies the rules every
climber shares (the signal check, the tick cap, the move budget, falls and divergence, the summary).
So the CLI, the viewer and the suite's scripted policy drive any climber the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from stick_mj.simulation.body import Body, Reference
from stick_mj.world.routes import Route


@dataclass(frozen=True)
class Stop:
    """The climb ends: ``reason`` None when the route is finished, else why not (``stuck: ...``)."""

    reason: str | None = None


class Climber(Protocol):
    """What the climb loop, the viewer and the suite's scripted policy drive."""

    name: str
    """The climber's name in the registry (:mod:`stick_mj.climbers.registry`): the summary's ``controller``."""
    body: Body
    route: Route

    @property
    def ticks(self) -> int:
        """Control ticks played so far."""

    def tick(self) -> Reference | Stop:
        """This tick's reference for the body, or why the climb ends (grasps and releases the
        climber decides on happen here, before the body plays the tick)."""

    def ticked(self, realised: bool) -> None:
        """The body played this tick's reference (``realised`` False: it can no longer be driven)."""

    def over_budget(self) -> str:
        """Why the current move has used up its tick budget (the move is then recorded stuck), or
        "" while it has not; the loop asks before each tick is played."""

    def progress(self) -> tuple[int, int]:
        """``(holds reached, holds in the route)`` so far."""

    def goal(self) -> np.ndarray | None:
        """The hold the climber goes for now (a point of the wall plane), None between moves."""

    def summary_fields(self) -> dict:
        """The climber's fields of the summary: ``reached_finish``, ``holds_total``,
        ``holds_reached``, ``matches``, ``stuck_moves``, ``moves`` and any of its own."""
