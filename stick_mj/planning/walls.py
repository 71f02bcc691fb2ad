"""Walls of holds: ladder walls and their stances, and random walls kept when plan-route solves them.

A figure's random wall (:func:`climbing_wall`): irregular holds, ``density`` per square metre
at least ``spacing`` apart over the wall's width, with ``gaps`` blank discs; the start stance on
the lowest holds (the feet on the floor's band, the hands a standing reach above them). A
two-effector agent's (:func:`sequence_wall`, docs/mpc.md, Random walls): irregular holds at a
density and spacing of their own, the start hold low. Either is kept only if the planner
(:func:`~stick_mj.planning.route_search.search_route`) finds a route to the highest hold within
its bounds (else the seed's generator draws again).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stick_mj.infra.exceptions import PlannerError, RouteError, field_error
from stick_mj.planning.graph_search import NoRoute, PlanOptions, Progress, RoutePlan
from stick_mj.planning.route_search import search_route
from stick_mj.planning.sequence_search import MoveTests
from stick_mj.world.agents import Agent
from stick_mj.world.grips import GripLimits, default_limits
from stick_mj.world.routes import Route

LADDER_STEP = 0.15
"""Rise between the rows of a ladder wall, m (assets/routes/ladder.json's)."""
LADDER_X = 0.2
LADDER_START = {"left_hand": "L5", "right_hand": "R5", "left_foot": "L0", "right_foot": "R0"}
LADDER_ORDER = ("right_hand", "left_foot", "left_hand", "right_foot")
"""The limb order of a ladder climb: each moves one row up in turn (assets/routes/ladder.json)."""


def ladder_holds(rows: int, rng=None, jitter: tuple[float, float] = (0.04, 0.02)) -> dict[str, list[float]]:
    """Two columns ``L<k>``, ``R<k>`` at ``x = -+LADDER_X``, ``z = k LADDER_STEP`` for ``k < rows``;
    with ``rng`` (numpy ``Generator`` or ``RandomState``) each hold moved by up to ``jitter``
    (across, up), m."""
    holds: dict[str, list[float]] = {}
    for k in range(rows):
        for side, x0 in (("L", -LADDER_X), ("R", LADDER_X)):
            dx, dz = (0.0, 0.0) if rng is None else (float(rng.uniform(-jitter[0], jitter[0])),
                                                     float(rng.uniform(-jitter[1], jitter[1])))
            holds[f"{side}{k}"] = [round(x0 + dx, 4), round(k * LADDER_STEP + dz, 4)]
    return holds


def ladder_stances(moves: int) -> list[dict[str, str]]:
    """The stances of a ladder climb of ``moves`` moves from :data:`LADDER_START`: the limbs
    of :data:`LADDER_ORDER` in turn, each one row up (assets/routes/ladder.json is 12 of them)."""
    stance, out = dict(LADDER_START), []
    for k in range(moves):
        e = LADDER_ORDER[k % len(LADDER_ORDER)]
        side, row = stance[e][0], int(stance[e][1:])
        stance = {**stance, e: f"{side}{row + 1}"}
        out.append(stance)
    return out


def ladder_route(moves: int, rng=None, name: str | None = None) -> Route:
    """A ladder wall climbed by :func:`ladder_stances` (holds jittered with ``rng``, else straight)."""
    stances = ladder_stances(moves)
    rows = 1 + max(int(h[1:]) for st in stances for h in st.values()) if stances else 6
    sequence = tuple(b[e] for a, b in zip([LADDER_START, *stances], stances, strict=False) for e in b if a[e] != b[e])
    return Route(name or f"ladder{moves}", {h: tuple(p) for h, p in ladder_holds(rows, rng).items()},
                 dict(LADDER_START), sequence, source=f"<ladder of {moves} moves>", stances=tuple(stances))


@dataclass(frozen=True)
class WallOptions:
    """How a figure's random wall is drawn (m, holds per m^2; docs/humanoid.md, Random walls)."""

    width: float = 1.2
    density: float = 36.0
    spacing: float = 0.12
    """Least distance between two holds, m."""
    gaps: int = 2
    """Blank discs on the wall above the start (routes must go round them)."""
    gap_radius: tuple[float, float] = (0.15, 0.3)
    floor_band: float = 0.2
    """The feet start on holds at most this high, m."""
    stance_rise: tuple[float, float] = (0.55, 0.85)
    """The start's hands are this much above its feet, m (a standing reach with bent arms)."""
    stance_width: tuple[float, float] = (0.2, 0.55)
    """Across between the start's two feet, and between its two hands, m."""


def _dart_holds(rng: np.random.Generator, height: float, w: WallOptions) -> np.ndarray:
    """Holds thrown at the wall: uniform, kept when at least ``spacing`` from every hold kept
    and outside the gaps, until ``density`` per m^2 (or 30 throws per hold)."""
    want = int(round(w.density * w.width * height))
    gaps = [(np.array([rng.uniform(-0.5 * w.width, 0.5 * w.width), rng.uniform(1.0, max(1.0, height - 0.3))]),
             float(rng.uniform(*w.gap_radius))) for _ in range(w.gaps)]
    kept: list[np.ndarray] = []
    for _ in range(30 * want):
        if len(kept) >= want:
            break
        p = np.array([rng.uniform(-0.5 * w.width, 0.5 * w.width), rng.uniform(0.0, height)])
        if any(np.hypot(*(p - c)) < r for c, r in gaps) or kept and \
                np.hypot(*(np.array(kept) - p).T).min() < w.spacing:
            continue
        kept.append(p)
    xy = np.round(np.array(kept), 4)
    return xy[np.lexsort((xy[:, 0], xy[:, 1]))]


def _start_stance(agent: Agent, xy: np.ndarray, w: WallOptions) -> dict[str, str] | None:
    """The start on the lowest holds: the lowest pair of holds in the floor band apart as feet are,
    then the pair of holds a standing reach above them, centred over them; None if none fits."""
    names = [f"h{k}" for k in range(len(xy))]
    low = [k for k in range(len(xy)) if xy[k, 1] <= w.floor_band]
    pairs = [(max(xy[a, 1], xy[b, 1]), a, b) for a in low for b in low
             if w.stance_width[0] <= xy[b, 0] - xy[a, 0] <= w.stance_width[1]]
    if not pairs:
        return None
    _, lf, rf = min(pairs)
    foot_z, mid = max(xy[lf, 1], xy[rf, 1]), 0.5 * (xy[lf, 0] + xy[rf, 0])
    up = [k for k in range(len(xy)) if w.stance_rise[0] <= xy[k, 1] - foot_z <= w.stance_rise[1]]
    pairs = [(abs(0.5 * (xy[a, 0] + xy[b, 0]) - mid) + abs(xy[b, 0] - xy[a, 0] - 0.4), a, b) for a in up for b in up
             if w.stance_width[0] <= xy[b, 0] - xy[a, 0] <= w.stance_width[1]]
    if not pairs or min(pairs)[0] > 0.3:
        return None
    _, lh, rh = min(pairs)
    left_hand, right_hand = agent.hands
    left_foot, right_foot = agent.feet
    return {left_hand: names[lh], right_hand: names[rh], left_foot: names[lf], right_foot: names[rf]}


def climbing_wall(agent: Agent, rng: np.random.Generator, height: float, name: str, options: WallOptions = WallOptions()
                  ) -> Route | None:
    """One draw of a figure's wall: holds by :func:`_dart_holds`, the start on the lowest ones
    (None when no start stance fits the draw)."""
    xy = _dart_holds(rng, height, options)
    start = _start_stance(agent, xy, options)
    if start is None:
        return None
    holds = {f"h{k}": (float(x), float(z)) for k, (x, z) in enumerate(xy)}
    return Route(name, holds, start, (), source=f"<wall {name}>")


HOLDS_PER_REACH = 2.0
SPACING_SHARE = 0.4
"""A two-effector agent's random wall (:func:`sequence_wall_options`) has ``HOLDS_PER_REACH / u^2``
holds per m^2 at least ``SPACING_SHARE u`` apart, ``u`` the height its hand reaches above the
hold it hangs from (plan-route's move test, :meth:`~stick_mj.planning.sequence_search.MoveTests.extent`):
about two holds in every square of side ``u``, so the next hold up is usually within a hanging reach."""


def sequence_wall_options(agent: Agent, limits: GripLimits | None = None) -> WallOptions:
    """A two-effector agent's wall (:data:`HOLDS_PER_REACH`, :data:`SPACING_SHARE`): 1 m wide, no
    gaps, the start hold the lowest within ``floor_band`` = 0.15 m of the bottom nearest the middle
    (two_arm: u = 0.26 m, 30 holds per m^2 0.10 m apart; chain4: u = 0.13 m, 124 per m^2 0.05 m
    apart, under the default ``hand`` grip)."""
    up = MoveTests(agent, limits or default_limits(agent), PlanOptions(), 0).extent(agent.root)["up"]
    if not up > 0.0:
        raise field_error(PlannerError, agent.name, "hanging reach", up,
                          "its hand gets no higher than the hold it hangs from: no wall can be climbed")
    return WallOptions(width=1.0, density=round(HOLDS_PER_REACH / up ** 2, 1), spacing=round(SPACING_SHARE * up, 3),
                       gaps=0, floor_band=0.15)


def sequence_wall(agent: Agent, rng: np.random.Generator, height: float, name: str, options: WallOptions) -> Route:
    """One draw of a two-effector agent's wall: holds by :func:`_dart_holds`, the agent's root hand
    on the start hold (the one nearest the middle of those at most ``floor_band`` up)."""
    xy = _dart_holds(rng, height, options)
    low = [k for k in range(len(xy)) if xy[k, 1] <= xy[:, 1].min() + options.floor_band]
    first = min(low, key=lambda k: (abs(float(xy[k, 0])), k))
    holds = {f"h{k}": (float(x), float(z)) for k, (x, z) in enumerate(xy)}
    return Route(name, holds, {agent.root: f"h{first}"}, (), source=f"<wall {name}>")


def default_height(agent: Agent) -> float:
    """A random wall's default height: 3 m for a figure with feet (three standing heights of the
    1 m humanoid), 1.2 m (one and a half 0.8 m body lengths) for two-effector agents, m."""
    return 3.0 if agent.feet else 1.2


WALL_SEARCH = PlanOptions(max_tests=800, max_seconds=1e6)
"""A random wall's search: a draw whose route takes more than 800 move tests is redrawn. The bound
is work only (800 tests, ~10 s of CPU at ~12 ms a test; Ctrl-C stops it): a wall-time bound would
redraw a wall on a loaded host, so a seed's wall would depend on the machine's load."""


def random_wall_plan(agent: Agent, seed: int, height: float | None = None, *, attempts: int = 20,
                     options: PlanOptions = WALL_SEARCH, wall_options: WallOptions | None = None,
                     limits: GripLimits | None = None, progress: Progress | None = None,
                     draws: Callable[[str], None] | None = None) -> tuple[Route, RoutePlan]:
    """A random wall of holds ``height`` m tall (default :func:`default_height`) that the
    planner solves under the grip ``limits`` (default the agent's ``hand`` grip), and its plan:
    at most ``attempts`` draws, each search within ``options``' bounds (``wall_options``: default
    :class:`WallOptions` for a figure, :func:`sequence_wall_options` for a two-effector agent).
    ``draws`` gets why each draw that was not kept was not (no start stance, or the search's
    message: where random-wall's time goes, docs/humanoid.md)."""
    height = default_height(agent) if height is None else height
    if not 0.5 <= height <= 20.0:
        raise field_error(RouteError, "--height", "height", height, "must be 0.5-20 m")
    if agent.feet and len(agent.hands) != 2 or agent.feet and len(agent.feet) != 2:
        raise field_error(PlannerError, agent.name, "effectors", agent.effectors,
                          "random walls start a figure on two hands and two feet")
    if not agent.feet and wall_options is None:
        wall_options = sequence_wall_options(agent, limits)
    rng = np.random.default_rng(seed)
    last = "no draw had a start stance"
    for _ in range(attempts):
        if agent.feet:
            wall = climbing_wall(agent, rng, height, f"wall{seed}", wall_options or WallOptions())
            if wall is None:
                if draws is not None:
                    draws("no start stance")
                continue
        else:
            wall = sequence_wall(agent, rng, height, f"wall{seed}", wall_options)
        try:  # plan-route's default seed: it finds the same route on the written wall
            return wall, search_route(agent, wall, options=options, limits=limits, seed=0, progress=progress)
        except NoRoute as exc:
            last = str(exc)
            if draws is not None:
                draws(last)
            continue
    raise field_error(PlannerError, "random-wall", "seed", seed,
                      f"no solvable wall of {height:g} m in {attempts} draws (the last: {last})")


def random_wall(agent: Agent, seed: int, height: float | None = None, *, attempts: int = 20,
                options: PlanOptions = WALL_SEARCH) -> tuple[Route, Route]:
    """:func:`random_wall_plan`'s wall and route."""
    wall, plan = random_wall_plan(agent, seed, height, attempts=attempts, options=options)
    return wall, plan.route
