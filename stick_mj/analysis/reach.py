"""Honest reach: which moves of a route a bounded grip can do at all, at rest or by a swing.

A move hangs the body from one hand (the pivot) while the other hand reaches the next hold.
For each move of a route (the follower's order: hands alternate, and a goal on the wrong side
of the pivot is matched first, :func:`stick_mj.world.rules.wrong_side`) this module asks three
questions of the agent's kinematics, over every pose ``q`` (joint ranges respected) whose
reaching hand ``v(q)`` is on the hold ``g``:

**At rest.** The pivot's hold carries the body's weight ``W`` and the moment
``W |c_x(q) - p_x|`` (the COM's horizontal lever arm about the pivot ``p``). The least moment
of a reaching pose is

    M* = W min_q |c_x(q) - p_x|   subject to   v(q) = g.

With ``M* > grip_torque`` no quasi-static motion can put the hand on the hold: the body turns
about the pivot until its COM hangs under it (a pin is ``grip_torque = 0``).

**Hanging.** The same minimum over the poses whose COM is not above the pivot
(``c_y(q) <= p_y``). A move that only an inverted pose holds (``M* <= grip_torque`` above the
pivot, not below) is balanced on the grip's dry friction, and reaching it from a hanging pose
takes the COM past the pivot within the lever-arm band: only a body folded over its hold gets
there at rest. Its least fold ``W min_q |c(q) - p|`` (the moment the folded body can need, at any
angle) within ``grip_torque`` is the verdict ``"mantle"`` (the hanging climber's, :mod:`stick_mj.climbers.hanging`);
beyond it (the joint ranges keep the COM away from the hand), ``"inverted"``.

**By a swing.** Else the hand can arrive at the turning point of a swing, where the body is at
rest (the softest catch there is). A rigid body of mass ``m`` swinging about the pivot, its COM
at distance ``r`` and angle ``theta`` from straight below, moment of inertia ``I`` about the
pivot, carries at the bottom of a swing whose turning point is ``theta``

    F(q) = W (1 + 2 m r^2 (1 - cos theta) / I)     (energy: I w^2 / 2 = W r (1 - cos theta);
                                                    force: W + m r w^2 at the bottom)

and swings over the pivot (theta > pi / 2) cannot stay taut with a hand's force. The least
bottom force of a reaching pose is ``F* = min_q F(q)`` subject to ``v(q) = g``; with
``F* > grip_force`` a pumped swing in a fixed pose breaks the grip before its turning point
reaches the hold. ``F*`` is the figure of the simplest swing, a rigid body released at rest
from its turning point: **it is not a lower bound**. The swing's energy ``W r (1 - cos theta)`` is
the rigid body must carry through the bottom to rise to the turning point; a wrist turning the
body with up to ``grip_torque`` on the way up adds ``grip_torque * theta`` of it after the bottom,
and a body that changes shape (bending at the bottom, straightening at the top) moves its COM's
radius: both reach the same turning point with less kinetic energy, so less force, at the bottom.
The first is counted (``analyse(..., wrist=grip_torque)``): with the wrist's work
``F_w(q) = W + 2 m r (W r (1 - cos theta) - tau theta)^+ / I`` (``tau`` the moment limit), whose
least is the verdict ``"wrist swing"`` when it is within ``grip_force`` and ``F*`` is not; the
second is not. A move called ``"no"`` here may still be done by a climber that uses momentum (a
shape-changing swing, several swings); ``"rest"``, ``"swing"`` and ``"wrist swing"`` are
sufficient, not necessary.

Both minimisations are smooth, with one equality constraint: SLSQP from ``starts`` seeded
random poses. The maths uses :class:`~stick_mj.world.kinematics.Rooting` (FK, COM, inertia); the
tests check the inertia against MuJoCo's mass matrix, ``F`` against the grip force MuJoCo
measures on a swinging body, and the move order against the route follower's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from stick_mj.infra.exceptions import SummaryError, field_error

# the hanging climber imports the pose searches from here (stick_mj/climbers/hanging.py)
from stick_mj.planning.grip_bounds import (  # noqa: F401
    below_pivot,
    com_distance2,
    least_fold,
    least_load,
    minimum,
    search_box,
    swing_force,
    swing_objective,
)
from stick_mj.world.agents import Agent
from stick_mj.world.grips import GripLimits, body_weight
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route, check_followable
from stick_mj.world.rules import SLACK, pivot_side, wrong_side


@dataclass(frozen=True)
class MoveReach:
    """What one move of a route needs from the pivot's grip (module docstring)."""

    index: int
    """Position of the move in the route's order (matching moves included)."""
    effector: str
    """The reaching hand."""
    pivot_hold: str
    hold: str
    distance: float
    """Pivot hold to target hold, m."""
    static_moment: float
    """``M*``: the least moment on the pivot's hold of a pose reaching the hold at rest, N m
    (``inf``: no pose reaches it)."""
    swing_force: float
    """``F*``: the least bottom-of-swing grip force of a swing whose turning point reaches it, N."""
    hanging_moment: float
    """``M*`` over the poses whose COM is not above the pivot (a hanging body), N m (``inf``: none
    reaches it). Above the pivot only the grip's dry friction holds the body up."""
    fold_moment: float
    """``W min_q |c(q) - p|`` over every pose: the most moment the body folded over the pivot's
    hold needs at any angle, N m (whatever the hold to reach)."""
    weight: float
    """``W``: the force on the pivot's hold of a body at rest, N."""
    wrist_swing_force: float = math.inf
    """``F*`` of a rigid swing whose wrist works with up to ``wrist`` N m against the fall (the same
    energy as working for the rise after the bottom), N."""
    wrist: float = 0.0
    """The wrist moment whose work ``wrist_swing_force`` counts, N m (0: not computed)."""

    def at_rest(self, limits: GripLimits) -> bool:
        return self.static_moment <= limits.torque and self.weight <= limits.force

    def hanging(self, limits: GripLimits) -> bool:
        return self.hanging_moment <= limits.torque and self.weight <= limits.force

    def by_swing(self, limits: GripLimits) -> bool:
        return self.swing_force <= limits.force

    def by_wrist_swing(self, limits: GripLimits) -> bool:
        """The rigid swing with the wrist's work within the force limit, counting no more work than
        the moment limit allows."""
        return 0.0 < self.wrist <= limits.torque + 1e-12 and self.wrist_swing_force <= limits.force

    def folds(self, limits: GripLimits) -> bool:
        return self.fold_moment <= limits.torque

    def verdict(self, limits: GripLimits) -> str:
        """The easiest way a grip within ``limits`` can do it: ``"rest"`` (hanging, the COM not
        above the pivot), ``"swing"``, ``"wrist swing"`` (a swing only with the wrist's work),
        ``"mantle"`` (at rest only with the COM above the pivot,
        balanced on the grip's friction, and the body can fold over its hold to get there),
        ``"inverted"`` (the same, but the body cannot fold: reaching that pose from a hanging one
        needs the COM to pass the pivot within the lever-arm band) or ``"no"``."""
        if self.hanging(limits):
            return "rest"
        if self.by_swing(limits):
            return "swing"
        if self.by_wrist_swing(limits):
            return "wrist swing"
        if not self.at_rest(limits):
            return "no"
        return "mantle" if self.folds(limits) else "inverted"



def route_moves(agent: Agent, route: Route, threshold: float = SLACK) -> list[tuple[str, str, str, str]]:
    """The route's moves as ``(reaching effector, pivot effector, pivot hold, target hold)``, in the
    route follower's order: hands alternate and a goal on the wrong side of the pivot is matched."""
    check_followable(agent, route)  # the follower's moves, or none: one start hold, two hands
    pivot = next(iter(route.start))
    holding = {pivot: route.start[pivot]}
    sides = {e: pivot_side(agent, e) for e in agent.effectors}
    moves = []
    queue = list(route.sequence)
    while queue:
        reacher = next(e for e in agent.effectors if e != pivot)
        hold = queue[0]
        pivot_x = route.position(holding[pivot])[0]
        if wrong_side(sides[pivot], route.position(hold)[0], pivot_x, threshold):
            hold = holding[pivot]
            queue.insert(0, hold)
        moves.append((reacher, pivot, holding[pivot], hold))
        holding = {reacher: hold}
        pivot = reacher
        queue.pop(0)
    return moves


def analyse(agent: Agent, route: Route, seed: int = 0, starts: int = 8,
            progress: Callable[[int, int], None] | None = None, *, wrist: float = 0.0) -> list[MoveReach]:
    """``M*`` and ``F*`` of every move of ``route`` (module docstring), seeded, and with ``wrist`` >
    0 the swing's ``F*`` counting the work of a wrist of that moment; ``progress`` is called with
    (moves done, moves) after each move.

    Moves of the same geometry (hands, and target relative to pivot) are solved once."""
    weight = body_weight(agent)
    rootings: dict[str, Rooting] = {}
    folds: dict[str, float] = {}
    solved: dict[tuple, tuple[float, float, float]] = {}
    out = []
    moves = route_moves(agent, route)
    for index, (reacher, pivot, pivot_hold, hold) in enumerate(moves):
        rooting = rootings.setdefault(pivot, Rooting(agent, pivot))
        if pivot not in folds:  # its own generator: the other figures do not depend on it
            folds[pivot] = weight * least_fold(rooting, np.random.default_rng([seed, 1 << 20, len(folds)]), starts)
        p = np.asarray(route.position(pivot_hold), dtype=float)
        g = np.asarray(route.position(hold), dtype=float)
        key = (reacher, pivot, *np.round(g - p, 9))
        if key not in solved:
            # one generator per geometry: a move's figures do not depend on the moves before it
            rng = np.random.default_rng([seed, len(solved)])
            solved[key] = least_load(rooting, rooting.effector_vertex[reacher], goal=g - p, weight=weight, rng=rng,
                                     starts=starts, wrist=wrist)
        moment, force, hanging, wrist_force = solved[key]
        out.append(MoveReach(index, reacher, pivot_hold, hold, float(np.linalg.norm(g - p)), moment, force, hanging,
                             folds[pivot], weight, wrist_force if wrist > 0.0 else math.inf, wrist))
        if progress is not None:
            progress(index + 1, len(moves))
    return out



def table(moves: list[MoveReach], limits: GripLimits, climbs: dict[str, list[str]] | None = None) -> str:
    """A Markdown table of :func:`analyse`'s moves under ``limits``, with a column per climb of
    ``climbs`` (its name: a cell per move, :func:`climbed`)."""
    climbs = climbs or {}
    lines = [f"| move | hand | from -> to | distance m | least moment at rest N m | hanging N m | "
             f"rigid-swing force N (not a bound) | with the wrist's work N | "
             f"with {limits.torque:.2f} N m / {limits.force:.1f} N |"
             + "".join(f" {name} did |" for name in climbs),
             "|---|---|---|---|---|---|---|---|---|" + "---|" * len(climbs)]
    for m in moves:
        wrist = f"{m.wrist_swing_force:.1f}" if m.wrist > 0.0 else "-"
        lines.append(f"| {m.index} | {m.effector} | {m.pivot_hold} -> {m.hold} | {m.distance:.3f} | "
                     f"{m.static_moment:.3f} | {m.hanging_moment:.3f} | {m.swing_force:.1f} | {wrist} | "
                     f"{m.verdict(limits)} |"
                     + "".join(f" {cells[m.index]} |" for cells in climbs.values()))
    return "\n".join(lines)


def check_climb(summary: object, *, agent: Agent, route: Route, limits: GripLimits, source: str) -> dict:
    """``summary`` (of ``stick-mj climb --summary``, read from ``source``) if it is a climb of
    ``agent`` on ``route`` under a bounded grip with ``limits`` whose moves are well formed, else a
    one-line :class:`SummaryError`: a climb under other limits answers another question."""
    if not isinstance(summary, dict):
        raise field_error(SummaryError, source, "(file)", type(summary).__name__, "a climb summary is a JSON object")
    for name, want in (("agent", agent.name), ("route", route.name)):
        if summary.get(name) != want:
            raise field_error(SummaryError, source, name, summary.get(name), f"the table is of {name} {want!r}")
    if summary.get("grip") not in ("pin", "hand"):
        raise field_error(SummaryError, source, "grip", summary.get("grip"),
                          "a climb under a bounded grip (pin or hand) is needed: the table asks what the grip allows")
    for name, want in (("grip_torque", limits.torque), ("grip_force", limits.force)):
        got = summary.get(name)
        if not isinstance(got, (int, float)) or isinstance(got, bool) or not math.isclose(got, want, rel_tol=1e-6,
                                                                                          abs_tol=1e-9):
            raise field_error(SummaryError, source, name, got, f"the table's limit is {want:.6g} (give the climb's "
                              f"limits with --{name.replace('_', '-')})")
    if not isinstance(summary.get("moves"), list):
        raise field_error(SummaryError, source, "moves", summary.get("moves"), "a list of the climb's moves is needed")
    for k, move in enumerate(summary["moves"]):
        if not (isinstance(move, dict) and isinstance(move.get("effector"), str) and isinstance(move.get("hold"), str)
                and isinstance(move.get("reached"), bool) and isinstance(move.get("ticks"), int)):
            raise field_error(SummaryError, source, f"moves[{k}]", move,
                              "a move is an object with effector, hold, reached and ticks")
    return summary


def climbed(moves: list[MoveReach], summary: dict, *, route: Route, source: str) -> tuple[str, list[str]]:
    """What the climb of ``summary`` (:func:`check_climb`) did on each of ``moves``: the climb's
    name (its controller) and one cell per move.

    The climb's moves (in the route follower's order, as ``moves``) are matched to ``moves`` in
    order by (reaching hand, hold): a move it finished is ``"done (N ticks)"``, the move it stopped
    on ``"stopped (R, N ticks)"`` (``R`` the head of the climb's stop reason), a move it never
    started ``"-"``."""
    reason = str(summary.get("reason") or "").split(":")[0].strip() or "stopped"
    cells = ["-"] * len(moves)
    at = 0
    for k, move in enumerate(summary["moves"]):
        while at < len(moves) and (moves[at].effector, moves[at].hold) != (move["effector"], move["hold"]):
            at += 1
        if at == len(moves):
            raise field_error(SummaryError, source, f"moves[{k}]", f"{move['effector']} -> {move['hold']}",
                              f"not a move of route {route.name!r} in the follower's order after the ones before it")
        cells[at] = f"done ({move['ticks']} ticks)" if move["reached"] else f"stopped ({reason}, {move['ticks']} ticks)"
        at += 1
    return str(summary.get("controller", "climb")), cells


def report(moves: list[MoveReach], limits: GripLimits) -> dict:
    """JSON-ready figures: every move with its verdict under ``limits``, and the counts."""
    rows = [{**asdict(m), "verdict": m.verdict(limits)} for m in moves]
    for row in rows:  # JSON has no infinity: a move no pose reaches is null
        for name in ("static_moment", "swing_force", "hanging_moment", "fold_moment", "wrist_swing_force"):
            row[name] = round(row[name], 6) if math.isfinite(row[name]) else None
    counts = {v: sum(r["verdict"] == v for r in rows)
              for v in ("rest", "swing", "wrist swing", "mantle", "inverted", "no")}
    finite = [m.static_moment for m in moves if math.isfinite(m.static_moment)]
    return {"grip_torque": limits.torque, "grip_force": limits.force, "moves": rows, "counts": counts,
            "largest_static_moment": round(max(finite), 6) if finite else None}
