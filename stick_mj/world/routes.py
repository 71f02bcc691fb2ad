"""Route files: holds on the wall and the order the free effector must reach them (report 1.3).

A route is JSON::

    {"name": "standard",
     "holds": {"start": [0.0, -0.1], "h0": [0.0, 0.0], ...},   # id -> [x, z] in metres
     "start": {"left_hand": "start"},                           # effector -> hold at t = 0
     "sequence": ["h0", "c1", ...]}                             # holds to reach, last = finish

Positions are in the wall plane (x right, z up). Agents with several limbs on holds at once
(the humanoid) climb an optional ``stances`` list instead: each stance is an object
``effector -> hold id or null`` (null or left out: free), and each differs from the one
before it (the first from ``start``) in exactly one effector, since one limb moves at a
time. A route with ``stances`` may leave out ``sequence`` (it is then the holds the moves
go to); with both, two-effector agents climb the ``sequence`` and the humanoid the stances.
Other keys are kept in :attr:`Route.extra`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from stick_mj.infra.exceptions import PlannerError, RouteError, field_error
from stick_mj.infra.io_policy import COORDINATE_LIMIT, MAX_HOLDS, MAX_SEQUENCE, check_name, check_number, path_exists
from stick_mj.infra.jsonfile import read_json
from stick_mj.world.agents import Agent

ROUTES_DIR = Path(__file__).resolve().parents[2] / "assets" / "routes"


@dataclass(frozen=True)
class Route:
    name: str
    holds: dict[str, tuple[float, float]]
    start: dict[str, str]
    sequence: tuple[str, ...]
    extra: dict = field(default_factory=dict)
    source: str = "<route>"
    stances: tuple[dict[str, str], ...] = ()
    """The stances to climb through (held effectors only), after ``start``; () for a sequence route."""

    def position(self, hold: str) -> tuple[float, float]:
        return self.holds[hold]

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "holds": {k: list(v) for k, v in self.holds.items()},
            "start": dict(self.start),
            "sequence": list(self.sequence),
            **({"stances": [dict(st) for st in self.stances]} if self.stances else {}),
            **self.extra,
        }

    def check_agent(self, agent: Agent) -> None:
        """Raise :class:`RouteError` if the route names an effector the agent does not have."""
        named = [(f"start.{e}", e) for e in self.start]
        named += [(f"stances[{i}].{e}", e) for i, st in enumerate(self.stances) for e in st]
        for where, effector in named:
            if effector not in agent.effectors:
                raise field_error(
                    RouteError, self.source, where, effector,
                    f"agent {agent.name} has no such effector (it has {', '.join(agent.effectors)})",
                )


def builtin_routes() -> list[str]:
    return sorted(p.stem for p in ROUTES_DIR.glob("*.json"))


def builtin_route_file(name: str | Path) -> Path | None:
    """The file of the built-in route ``name`` (``assets/routes/NAME.json``), or None."""
    text = str(name)
    builtin = ROUTES_DIR / f"{text}.json"
    if "/" not in text and not text.endswith(".json") and path_exists(builtin):
        return builtin
    return None


def load_route(name_or_path: str | Path) -> Route:
    """A built-in route by name (``assets/routes/NAME.json``) or a route file."""
    text = str(name_or_path)
    builtin = builtin_route_file(text)
    if builtin is not None:
        return route_from_file(builtin, source=text)
    path = Path(text)
    if not path_exists(path):
        raise field_error(
            RouteError, "--route", "route", text,
            f"no such file and no built-in route of that name (built-in: {', '.join(builtin_routes())})",
        )
    return route_from_file(path)


def route_from_file(path: Path, source: str | None = None, wall: bool = False) -> Route:
    source = source or str(path)
    data = read_json(path, RouteError, source)
    return route_from_dict(data, source, wall)


def route_from_dict(data: object, source: str = "<route>", wall: bool = False) -> Route:
    """Validate a decoded route; every error names the source, the field and the value.

    ``wall``: a wall of holds with its start (``stick-mj plan-route``): ``sequence`` may be left out.
    """
    if not isinstance(data, dict):
        raise field_error(RouteError, source, "(top level)", type(data).__name__, "must be a JSON object")
    for key in ("name", "holds", "start") + (() if "stances" in data or wall else ("sequence",)):
        if key not in data:
            raise field_error(RouteError, source, key, None, "is required")
    name = check_name(data["name"], RouteError, source, "name")

    holds_data = data["holds"]
    if not isinstance(holds_data, dict) or not holds_data:
        raise field_error(RouteError, source, "holds", holds_data, "must be a non-empty object of id: [x, z]")
    if len(holds_data) > MAX_HOLDS:
        raise field_error(RouteError, source, "holds", f"{len(holds_data)} holds", f"a route has at most {MAX_HOLDS}")
    holds: dict[str, tuple[float, float]] = {}
    for hold_id, pos in holds_data.items():
        if not hold_id:
            raise field_error(RouteError, source, "holds", hold_id, "hold ids must be non-empty")
        check_name(hold_id, RouteError, source, "holds (id)")
        where = f"holds.{hold_id}"
        if not isinstance(pos, list) or len(pos) != 2:
            raise field_error(RouteError, source, where, pos, "must be [x, z]")
        for axis, x in zip("xz", pos, strict=True):
            if isinstance(x, float) and not math.isfinite(x):
                raise field_error(RouteError, source, f"{where}.{axis}", x, "must be finite")
            check_number(x, RouteError, source=source, field=f"{where}.{axis}",
                         bounds=(-COORDINATE_LIMIT, COORDINATE_LIMIT), unit="m")
        holds[hold_id] = (float(pos[0]), float(pos[1]))

    start_data = data["start"]
    if not isinstance(start_data, dict) or not start_data:
        raise field_error(RouteError, source, "start", start_data, "must be a non-empty object of effector: hold id")
    start: dict[str, str] = {}
    for effector, hold_id in start_data.items():
        check_name(effector, RouteError, source, "start (effector)")
        if not isinstance(hold_id, str) or hold_id not in holds:
            raise field_error(RouteError, source, f"start.{effector}", hold_id, "unknown hold id")
        start[effector] = hold_id

    stances = _check_stances(data.get("stances"), start, holds, source)
    if "sequence" not in data and wall and not stances:
        sequence_data = []
    elif "sequence" not in data:
        sequence_data = [hold for prev, st in zip((start, *stances), stances, strict=False)
                         for e, hold in st.items() if prev.get(e) != hold]
    else:
        sequence_data = data["sequence"]
    if not isinstance(sequence_data, list) or not (sequence_data or wall):
        raise field_error(RouteError, source, "sequence", sequence_data, "must be a non-empty list of hold ids")
    if len(sequence_data) > MAX_SEQUENCE:
        raise field_error(RouteError, source, "sequence", f"{len(sequence_data)} holds",
                          f"a route's sequence has at most {MAX_SEQUENCE}")
    for i, hold_id in enumerate(sequence_data):
        if not isinstance(hold_id, str) or hold_id not in holds:
            raise field_error(RouteError, source, f"sequence[{i}]", hold_id, "unknown hold id")

    extra = {k: v for k, v in data.items() if k not in ("name", "holds", "start", "sequence", "stances")}
    return Route(name, holds, start, tuple(sequence_data), extra, source, stances)


def stance_change(before: dict[str, str], after: dict[str, str]) -> list[str]:
    """The effectors whose hold differs between two stances (a move changes exactly one)."""
    return [e for e in sorted(set(before) | set(after)) if before.get(e) != after.get(e)]


def _check_stances(data: object, start: dict[str, str], holds: dict, source: str) -> tuple[dict[str, str], ...]:
    """Validate the optional ``stances`` list; every stance keeps only its held effectors."""
    if data is None:
        return ()
    if not isinstance(data, list) or not data:
        raise field_error(RouteError, source, "stances", data, "must be a non-empty list of stance objects")
    if len(data) > MAX_SEQUENCE:
        raise field_error(RouteError, source, "stances", f"{len(data)} stances",
                          f"a route has at most {MAX_SEQUENCE}")
    out: list[dict[str, str]] = []
    before = start
    for i, st in enumerate(data):
        where = f"stances[{i}]"
        if not isinstance(st, dict):
            raise field_error(RouteError, source, where, st, "must be an object of effector: hold id or null")
        stance: dict[str, str] = {}
        for effector, hold_id in st.items():
            check_name(effector, RouteError, source, f"{where} (effector)")
            if hold_id is None:
                continue
            if not isinstance(hold_id, str) or hold_id not in holds:
                raise field_error(RouteError, source, f"{where}.{effector}", hold_id, "unknown hold id (or null: free)")
            stance[effector] = hold_id
        if not stance:
            raise field_error(RouteError, source, where, st, "a stance must hold at least one hold")
        changed = stance_change(before, stance)
        if len(changed) != 1:
            raise field_error(RouteError, source, where, st,
                              f"must differ from the stance before it in exactly one effector (one limb moves at "
                              f"a time), not {len(changed)}: {', '.join(changed) or 'none'}")
        out.append(stance)
        before = stance
    return tuple(out)


def check_followable(agent: Agent, route: Route) -> None:
    """A :class:`PlannerError` (or :class:`~stick_mj.infra.exceptions.RouteError`) unless the route
    follower can climb ``route`` with ``agent``: one held effector at the start, two effectors."""
    route.check_agent(agent)
    if len(route.start) != 1:
        raise field_error(PlannerError, route.source, "start", route.start,
                          "the route follower starts from exactly one held effector")
    if len(agent.effectors) != 2:
        raise field_error(PlannerError, agent.name, "effectors", agent.effectors,
                          "the route follower alternates two effectors (one holding, one reaching)")
