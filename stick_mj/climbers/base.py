"""The climber protocol: pull-based, one control tick at a time.

A climber is made on a body and a route (its constructor is its reset: a new climber on the same
body starts the climb over). Before each control tick the one loop
(:func:`stick_mj.climbers.loop.run_climb`) lets it :meth:`~Climber.decide` what happens between
ticks (grasps, releases, the next move; or a :class:`Stop`), applies the rules every climber shares
(the move budget, the tick cap), asks :meth:`~Climber.tick` for the reference the body plays this
tick (or a :class:`Stop` with its reason), has the body play it and tells the climber with
:meth:`~Climber.ticked`; falls, divergence, signals, observers and the summary are the loop's too.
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

    def decide(self) -> Stop | None:
        """What happens before the next tick: grasp a reached hold, let go, take the next move; a
        :class:`Stop` when the climb ends here (the route finished, a move refused), else None."""

    def tick(self) -> Reference | Stop:
        """This tick's reference for the body, or why the climb ends (a move found impossible)."""

    def ticked(self, realised: bool) -> None:
        """The body played this tick's reference (``realised`` False: it can no longer be driven)."""

    def over_budget(self) -> str:
        """Why the current move has used up its tick budget (the move is then recorded stuck), or
        "" while it has not; the loop asks after :meth:`decide`, before :meth:`tick`."""

    def progress(self) -> tuple[int, int]:
        """``(holds reached, holds in the route)`` so far."""

    def goal(self) -> np.ndarray | None:
        """The hold the climber goes for now (a point of the wall plane), None between moves."""

    def summary_fields(self) -> dict:
        """The climber's fields of the summary: ``reached_finish``, ``holds_total``,
        ``holds_reached``, ``matches``, ``stuck_moves``, ``moves`` and any of its own."""
