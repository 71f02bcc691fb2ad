"""Kinematic plan files (``stick_mj.plan/1``): what a kinematic climb did, tick by tick, for replay in physics.

A plan is the agent, the route, ``control_dt``, ``T + 1`` poses in the canonical coordinates
``kinematics.Rooting(agent, agent.root)`` (complete whatever the pivot is) and the grab and
release events; a move ends at each grab after tick 0. :func:`read_plan` and
:func:`plan_from_dict` validate a plan (one-line errors), :func:`write_plan` writes one,
:func:`from_pivot_rooted` turns the planner's per-tick pivot-rooted ``q`` into canonical poses
(unwrapping the absolute angles, which a pivot switch shifts by multiples of 2 pi) and
:class:`PlanRecorder` builds a plan from a climb (``stick-mj climb --plan``). The fields, the
coordinates, the events and an example: docs/plausibility.md, "The plan file".
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from stick_mj.infra.atomic import write_text
from stick_mj.infra.exceptions import AgentError, PlanFileError, RouteError, field_error
from stick_mj.infra.io_policy import COORDINATE_LIMIT, PLAN_ANGLE_LIMIT
from stick_mj.infra.jsonfile import read_json
from stick_mj.world.agents import Agent, agent_from_dict
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route, route_from_dict

FORMAT = "stick_mj.plan/1"
UNITS = {"angle": "rad", "length": "m", "time": "s"}
EVENT_TYPES = ("grab", "release")


@dataclass(frozen=True)
class PlanEvent:
    """``effector`` grabs or releases ``hold`` once pose ``tick`` is reached."""

    tick: int
    type: str
    effector: str
    hold: str


@dataclass(frozen=True)
class Move:
    """Ticks ``start_tick .. end_tick`` of a plan, ending when ``effector`` grabs ``hold``.

    The last move of a plan that ends between grabs has ``hold = effector = None``.
    """

    index: int
    start_tick: int
    end_tick: int
    effector: str | None
    hold: str | None

    @property
    def reached(self) -> bool:
        return self.hold is not None


@dataclass(frozen=True)
class Plan:
    agent: Agent
    route: Route
    control_dt: float
    q: np.ndarray  # (T + 1, n) canonical joint angles, rad
    root: np.ndarray  # (T + 1, 2) canonical root effector position, m
    events: tuple[PlanEvent, ...]
    meta: dict = field(default_factory=dict)
    source: str = "<plan>"

    @property
    def ticks(self) -> int:
        """Number of control ticks T (the plan has T + 1 poses)."""
        return len(self.q) - 1

    def events_at(self, tick: int) -> list[PlanEvent]:
        return self._by_tick.get(tick, [])

    def grips(self, tick: int) -> list[tuple[str, str]]:
        """The (effector, hold) grips active after the events of ``tick``."""
        return list(self._grips[tick])

    @cached_property
    def _by_tick(self) -> dict[int, list[PlanEvent]]:
        out: dict[int, list[PlanEvent]] = {}
        for e in self.events:
            out.setdefault(e.tick, []).append(e)
        return out

    @cached_property
    def _grips(self) -> list[tuple[tuple[str, str], ...]]:
        active: list[tuple[str, str]] = []
        out = []
        for t in range(self.ticks + 1):
            for e in self.events_at(t):
                if e.type == "grab":
                    active.append((e.effector, e.hold))
                else:
                    active.remove((e.effector, e.hold))
            out.append(tuple(active))
        return out

    def moves(self) -> list[Move]:
        out: list[Move] = []
        start = 0
        for e in self.events:
            if e.type == "grab" and e.tick > 0:
                out.append(Move(len(out), start, e.tick, e.effector, e.hold))
                start = e.tick
        if start < self.ticks or not out:
            out.append(Move(len(out), start, self.ticks, None, None))
        return out

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "units": dict(UNITS),
            "agent": self.agent.to_dict(),
            "route": self.route.to_dict(),
            "control_dt": self.control_dt,
            "trajectory": {"q": self.q.tolist(), "root": self.root.tolist()},
            "events": [{"tick": e.tick, "type": e.type, "effector": e.effector, "hold": e.hold} for e in self.events],
            "meta": self.meta,
        }


def write_plan(plan: Plan, path: str | Path) -> None:
    """Write ``plan`` atomically as JSON (no NaN: :func:`read_plan` would reject it)."""
    write_text(path, json.dumps(plan.to_dict(), allow_nan=False) + "\n")


def from_pivot_rooted(
    agent: Agent,
    route: Route,
    *,
    pivots: Sequence[str],
    qs: np.ndarray,
    pivot_positions: np.ndarray,
    events: Sequence[PlanEvent],
    meta: dict | None = None,
) -> Plan:
    """A plan from per-tick pivot-rooted poses: ``qs[t]`` in ``Rooting(agent, pivots[t])``
    coordinates with that pivot at ``pivot_positions[t]`` (x, z)."""
    qs = np.asarray(qs, dtype=float)
    pivot_positions = np.asarray(pivot_positions, dtype=float)
    canonical = Rooting(agent, agent.root)
    q = np.empty((len(pivots), canonical.n))
    root = np.empty((len(pivots), 2))
    for pivot in sorted(set(pivots)):
        rows = np.array([p == pivot for p in pivots])
        q[rows], root[rows] = Rooting(agent, pivot).convert(qs[rows], pivot_positions[rows], canonical)
    q[:, canonical.first_joint] = np.unwrap(q[:, canonical.first_joint], axis=0)
    plan = Plan(agent, route, agent.control_dt, q, root, tuple(events), dict(meta or {}))
    _check_events(plan.events, agent, route, plan.ticks, "<plan>")
    return plan


class PlanRecorder:
    """Collects a plan from a climb, one observation per tick (``climb --plan``; :meth:`record` a
    route follower's climb).

    :meth:`observe` takes the tick number, the pivot, the pose ``(q, pivot position)`` in
    the pivot's rooting and the active grips ``{effector: hold}``. The first observation of a
    tick records its pose; a change of grips since the previous observation becomes events of
    the current tick (grabs before releases, as a pivot switch grabs before letting go).
    """

    def __init__(self, agent: Agent, route: Route):
        self.agent, self.route = agent, route
        self.pivots: list[str] = []
        self.qs: list[np.ndarray] = []
        self.positions: list[np.ndarray] = []
        self.events: list[PlanEvent] = []
        self._grips: dict[str, str] = {}

    def observe(self, tick: int, pivot: str, q: np.ndarray, pivot_position: np.ndarray,
                grips: dict[str, str]) -> None:
        if tick == len(self.qs):
            self.pivots.append(pivot)
            self.qs.append(np.array(q, dtype=float))
            self.positions.append(np.array(pivot_position, dtype=float))
        gone = [(e, h) for e, h in self._grips.items() if grips.get(e) != h]
        new = [(e, h) for e, h in grips.items() if self._grips.get(e) != h]
        moved = {e for e, _ in new}
        # a hand moving from one hold to another lets go first; otherwise grab before release
        self.events += [PlanEvent(tick, "release", e, h) for e, h in gone if e in moved]
        self.events += [PlanEvent(tick, "grab", e, h) for e, h in new]
        self.events += [PlanEvent(tick, "release", e, h) for e, h in gone if e not in moved]
        self._grips = dict(grips)

    def record(self, climber) -> None:
        """:meth:`observe` a route follower's climb as it is now (its body's reference pose and
        grips): at the start, after every tick and after every event, as a
        :class:`stick_mj.climbers.loop.Callback` calls it."""
        self.observe(climber.ticks, climber.pivot, *climber.body.reference_pose(), climber.body.grips())

    def plan(self, meta: dict | None = None) -> Plan:
        return from_pivot_rooted(self.agent, self.route, pivots=self.pivots, qs=np.array(self.qs),
                                 pivot_positions=np.array(self.positions),
                                 events=self.events, meta=meta)


# --- reading and validation -------------------------------------------------------------


def read_plan(path: str | Path) -> Plan:
    """Read and validate a plan file; any problem is a one-line :class:`PlanFileError`."""
    source = str(path)
    data = read_json(path, PlanFileError, source)
    return plan_from_dict(data, source)


def plan_from_dict(data: object, source: str = "<plan>") -> Plan:
    """Validate a decoded plan; every error names the source, the field and the value."""
    if not isinstance(data, dict):
        raise field_error(PlanFileError, source, "(top level)", type(data).__name__, "must be a JSON object")
    # the format first: a file of another kind (a route, a summary) is named as such
    if data.get("format") != FORMAT:
        raise field_error(PlanFileError, source, "format", data.get("format"), f"must be {FORMAT!r}")
    for key in ("agent", "route", "control_dt", "trajectory", "events"):
        if key not in data:
            raise field_error(PlanFileError, source, key, None, "is required")
    units = data.get("units", UNITS)
    if units != UNITS:
        raise field_error(PlanFileError, source, "units", units, f"must be {UNITS} (no conversion is done)")

    try:
        agent = agent_from_dict(data["agent"], f"{source}: agent")
        route = route_from_dict(data["route"], f"{source}: route")
        route.check_agent(agent)
    except (AgentError, RouteError) as exc:
        raise PlanFileError(str(exc)) from None

    control_dt = data["control_dt"]
    if isinstance(control_dt, bool) or not isinstance(control_dt, (int, float)) or not 0 < control_dt <= 1e300:
        raise field_error(PlanFileError, source, "control_dt", control_dt, "must be a positive finite number (s)")
    if not math.isclose(control_dt, agent.control_dt, rel_tol=1e-9):
        raise field_error(PlanFileError, source, "control_dt", control_dt,
                          f"must be the plan's agent's control_dt {agent.control_dt} (poses are its ticks)")

    trajectory = data["trajectory"]
    if not isinstance(trajectory, dict):
        raise field_error(PlanFileError, source, "trajectory", trajectory, "must be an object with q and root")
    n = agent.n_links
    q = _matrix(trajectory.get("q"), n, source=source, where="trajectory.q", what=f"{n} joint angles (rad)",
                limit=PLAN_ANGLE_LIMIT)
    root = _matrix(trajectory.get("root"), 2, source=source, where="trajectory.root", what="[x, z] (m)",
                   limit=COORDINATE_LIMIT)
    if len(q) != len(root):
        raise field_error(PlanFileError, source, "trajectory.root", f"{len(root)} rows",
                          f"needs one row per pose ({len(q)}, as trajectory.q)")
    if len(q) < 2:
        raise field_error(PlanFileError, source, "trajectory.q", f"{len(q)} rows", "needs at least 2 poses")

    events_data = data["events"]
    if not isinstance(events_data, list):
        raise field_error(PlanFileError, source, "events", events_data, "must be a list of event objects")
    events = tuple(_event(e, i, source) for i, e in enumerate(events_data))
    _check_events(events, agent, route, len(q) - 1, source)

    meta = data.get("meta", {})
    if not isinstance(meta, dict):
        raise field_error(PlanFileError, source, "meta", meta, "must be an object")
    return Plan(agent, route, float(control_dt), q, root, events, meta, source)


def _matrix(rows: object, width: int, *, source: str, where: str, what: str, limit: float) -> np.ndarray:
    if not isinstance(rows, list):
        raise field_error(PlanFileError, source, where, rows, f"must be a list of rows of {what}")
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != width:
            raise field_error(PlanFileError, source, f"{where}[{i}]", row, f"must be {what}")
        for j, x in enumerate(row):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not -limit <= x <= limit:  # NaN fails too
                raise field_error(PlanFileError, source, f"{where}[{i}][{j}]", x,
                                  f"must be a finite number in [{-limit:g}, {limit:g}]")
    return np.array(rows, dtype=float).reshape(len(rows), width)


def _event(e: object, i: int, source: str) -> PlanEvent:
    where = f"events[{i}]"
    if not isinstance(e, dict):
        raise field_error(PlanFileError, source, where, e, "must be an object {tick, type, effector, hold}")
    tick = e.get("tick")
    if isinstance(tick, bool) or not isinstance(tick, int):
        raise field_error(PlanFileError, source, f"{where}.tick", tick, "must be a whole number")
    if e.get("type") not in EVENT_TYPES:
        raise field_error(PlanFileError, source, f"{where}.type", e.get("type"), f"must be one of {EVENT_TYPES}")
    for key in ("effector", "hold"):
        if not isinstance(e.get(key), str):
            raise field_error(PlanFileError, source, f"{where}.{key}", e.get(key), "must be a string")
    return PlanEvent(tick, e["type"], e["effector"], e["hold"])


def _check_events(events: Sequence[PlanEvent], agent: Agent, route: Route, ticks: int, source: str) -> None:
    """Events in tick order, naming real effectors and holds, consistent with the grips."""
    active: set[tuple[str, str]] = set()
    gripping: set[str] = set()
    previous = 0
    for i, e in enumerate(events):
        where = f"events[{i}]"
        if not 0 <= e.tick <= ticks:
            raise field_error(PlanFileError, source, f"{where}.tick", e.tick, f"must be in 0..{ticks} (the poses)")
        if e.tick < previous:
            raise field_error(PlanFileError, source, f"{where}.tick", e.tick, "events must be in tick order")
        previous = e.tick
        if e.effector not in agent.effectors:
            raise field_error(PlanFileError, source, f"{where}.effector", e.effector,
                              f"agent {agent.name} has no such effector ({', '.join(agent.effectors)})")
        if e.hold not in route.holds:
            raise field_error(PlanFileError, source, f"{where}.hold", e.hold, "no such hold in the plan's route")
        if e.type == "grab":
            if e.effector in gripping:
                raise field_error(PlanFileError, source, f"{where}.effector", e.effector, "already holds a hold")
            active.add((e.effector, e.hold))
            gripping.add(e.effector)
        else:
            if (e.effector, e.hold) not in active:
                raise field_error(PlanFileError, source, where, f"release {e.effector} {e.hold}",
                                  "that grip is not active")
            active.remove((e.effector, e.hold))
            gripping.remove(e.effector)
    if not any(e.tick == 0 and e.type == "grab" for e in events):
        raise field_error(PlanFileError, source, "events", "no grab at tick 0", "a plan must start holding a hold")
