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
A move called ``"no"`` here may still be done by a climber that uses momentum; ``"rest"`` and
``"swing"`` are sufficient, not necessary.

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

from stick_mj.climbers.follower import check_followable
from stick_mj.world.agents import Agent
from stick_mj.world.grips import GRAVITY, GripLimits, body_weight
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route
from stick_mj.world.rules import SLACK, pivot_side, wrong_side

REACH_TOLERANCE = 1e-4
"""How close (m) the optimised hand must be to its hold for the pose to count as reaching."""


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

    def at_rest(self, limits: GripLimits) -> bool:
        return self.static_moment <= limits.torque and self.weight <= limits.force

    def hanging(self, limits: GripLimits) -> bool:
        return self.hanging_moment <= limits.torque and self.weight <= limits.force

    def by_swing(self, limits: GripLimits) -> bool:
        return self.swing_force <= limits.force

    def folds(self, limits: GripLimits) -> bool:
        return self.fold_moment <= limits.torque

    def verdict(self, limits: GripLimits) -> str:
        """The easiest way a grip within ``limits`` can do it: ``"rest"`` (hanging, the COM not
        above the pivot), ``"swing"``, ``"mantle"`` (at rest only with the COM above the pivot,
        balanced on the grip's friction, and the body can fold over its hold to get there),
        ``"inverted"`` (the same, but the body cannot fold: reaching that pose from a hanging one
        needs the COM to pass the pivot within the lever-arm band) or ``"no"``."""
        if self.hanging(limits):
            return "rest"
        if self.by_swing(limits):
            return "swing"
        if not self.at_rest(limits):
            return "no"
        return "mantle" if self.folds(limits) else "inverted"


def swing_force(rooting: Rooting, q: np.ndarray, weight: float, about: np.ndarray | None = None,
                brake: float = 0.0) -> float:
    """``F(q)`` of the module docstring, N (``inf`` for a COM above the hold's horizontal), for a
    swing about the pivot or about the point ``about`` (relative to the pivot: the hold of the
    other hand, once the pivot lets go; its inertia by the parallel-axis theorem).

    ``brake``: a moment (N m) resisting the turn all the way down (a damping wrist) takes
    ``brake * theta`` of the energy, so the bottom force is ``W + 2 m r E_b / I`` with
    ``E_b = max(W r (1 - cos theta) - brake theta, 0)`` (``brake = 0``: the formula above)."""
    c = rooting.com(q, np.zeros(2))
    mass = weight / GRAVITY
    inertia = float(rooting.inertia(q))
    offset = c
    if about is not None:
        offset = c - np.asarray(about, dtype=float)
        inertia += mass * (float(offset @ offset) - float(c @ c))
    r2 = float(offset @ offset)
    if r2 == 0.0:
        return weight
    r = math.sqrt(r2)
    cos_theta = -float(offset[1]) / r  # theta from straight below the hold
    if cos_theta < 0.0:
        return math.inf
    energy = max(weight * r * (1.0 - cos_theta) - brake * math.acos(min(cos_theta, 1.0)), 0.0)
    return weight + 2.0 * mass * r * energy / inertia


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


def search_box(rooting: Rooting, inset: float = 0.0) -> tuple[np.ndarray, np.ndarray,
                                                              list[tuple[float | None, float | None]]]:
    """Where random starts are drawn (``lo``, ``hi``: an unbounded joint in [-pi, pi]) and the
    joint ranges as SciPy bounds (None where unbounded), each range narrowed by ``inset`` (rad)
    at its finite ends (a range finite at both ends never past its middle)."""
    joint_lo, joint_hi = rooting.lo + inset, rooting.hi - inset
    both = np.isfinite(rooting.lo) & np.isfinite(rooting.hi)
    middle = 0.5 * (rooting.lo[both] + rooting.hi[both])
    joint_lo[both] = np.minimum(joint_lo[both], middle)
    joint_hi[both] = np.maximum(joint_hi[both], middle)
    lo = np.where(np.isfinite(joint_lo), joint_lo, -math.pi)
    hi = np.where(np.isfinite(joint_hi), joint_hi, math.pi)
    bounds = [(float(a) if math.isfinite(a) else None, float(b) if math.isfinite(b) else None)
              for a, b in zip(joint_lo, joint_hi, strict=True)]
    return lo, hi, bounds


def minimum(rooting: Rooting, objective, gradient, pivot: np.ndarray, goal: np.ndarray, vertex: int,
            rng: np.random.Generator, starts: int, first: np.ndarray | None = None,
            constraints: tuple[dict, ...] = (), enough: int | None = None) -> tuple[float, np.ndarray | None]:
    """``(min objective(q), argmin)`` over the poses with vertex ``vertex`` at ``goal`` (joint
    ranges respected, and SciPy ``constraints`` besides: their rows >= 0): SLSQP from ``first``
    (when given) and ``starts`` seeded random poses, stopping once ``enough`` poses are found;
    ``(inf, None)`` when no start finds one."""
    from scipy.optimize import minimize

    lo, hi, bounds = search_box(rooting)
    reach = {"type": "eq", "fun": lambda q: rooting.point(q, pivot, vertex) - goal,
             "jac": lambda q: rooting.jacobian(q, vertex)}
    best, best_q, found = math.inf, None, 0
    initial = [] if first is None else [np.asarray(first, dtype=float)]
    for k in range(len(initial) + starts):
        q0 = initial[k] if k < len(initial) else rng.uniform(lo, hi)
        result = minimize(objective, q0, jac=gradient, method="SLSQP", bounds=bounds,
                          constraints=[reach, *constraints], options={"maxiter": 200, "ftol": 1e-12})
        q = result.x
        if np.linalg.norm(rooting.point(q, pivot, vertex) - goal) <= REACH_TOLERANCE \
                and not rooting.violations(q, 1e-6).any() \
                and all((np.atleast_1d(c["fun"](q)) >= -1e-6).all() for c in constraints):
            found += 1
            if float(objective(q)) < best:
                best, best_q = float(objective(q)), q
            if enough is not None and found >= enough:
                break
    return best, best_q


def below_pivot(rooting: Rooting) -> dict:
    """SciPy's inequality row ``-c_y(q) >= 0``: the COM not above the pivot's horizontal. A swing
    past it cannot stay taut (``F`` is infinite there, :func:`swing_objective`'s flat wall): with
    the row the optimiser has a gradient out of the wall (from most random starts it had none, and
    a 22 N swing of the short route was found from 1 start in 256)."""
    return {"type": "ineq", "fun": lambda q: np.array([-rooting.com(q, np.zeros(2))[1]]),
            "jac": lambda q: -rooting.com_jacobian(q)[1][None, :]}


def swing_objective(rooting: Rooting, weight: float):
    """``(F, dF/dq)`` of :func:`swing_force` about the pivot, as an optimiser's objective and
    gradient (``F`` capped at 1e6 N: a finite wall where the COM is above the pivot)."""
    mass = weight / GRAVITY
    origin = np.zeros(2)

    def swing(q: np.ndarray) -> float:
        return min(swing_force(rooting, q, weight), 1e6)

    def swing_gradient(q: np.ndarray) -> np.ndarray:
        # F = W (1 + 2 m u / I) with u = r^2 (1 - cos theta) = r^2 + c_y r (c: COM offset)
        c = rooting.com(q, origin)
        jc = rooting.com_jacobian(q)
        r = float(np.hypot(*c))
        if swing(q) >= 1e6 or r == 0.0:
            return np.zeros(rooting.n)
        u = r * r + c[1] * r
        du = 2.0 * c @ jc + jc[1] * r + c[1] * (c @ jc) / r
        inertia = float(rooting.inertia(q))
        return weight * 2.0 * mass * (du * inertia - u * rooting.inertia_gradient(q)) / inertia ** 2

    return swing, swing_gradient


def analyse(agent: Agent, route: Route, seed: int = 0, starts: int = 8,
            progress: Callable[[int, int], None] | None = None) -> list[MoveReach]:
    """``M*`` and ``F*`` of every move of ``route`` (module docstring), seeded; ``progress`` is
    called with (moves done, moves) after each move.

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
            solved[key] = _least_load(rooting, rooting.effector_vertex[reacher], g - p, weight, rng, starts)
        moment, force, hanging = solved[key]
        out.append(MoveReach(index, reacher, pivot_hold, hold, float(np.linalg.norm(g - p)), moment, force, hanging,
                             folds[pivot], weight))
        if progress is not None:
            progress(index + 1, len(moves))
    return out


def com_distance2(rooting: Rooting):
    """``(|c(q)|^2, its gradient)``: the squared distance of the COM from the pivot, as an
    optimiser's objective or constraint row and its Jacobian."""
    origin = np.zeros(2)

    def distance2(q: np.ndarray) -> float:
        c = rooting.com(q, origin)
        return float(c @ c)

    def distance2_gradient(q: np.ndarray) -> np.ndarray:
        return 2.0 * rooting.com(q, origin) @ rooting.com_jacobian(q)

    return distance2, distance2_gradient


def least_fold(rooting: Rooting, rng: np.random.Generator, starts: int) -> float:
    """``min_q |c(q)|``: how close the body can bring its COM to the pivot, joint ranges respected
    (SLSQP from ``starts`` seeded random poses and the zero pose), m."""
    from scipy.optimize import minimize

    lo, hi, bounds = search_box(rooting)
    distance2, distance2_gradient = com_distance2(rooting)

    best = math.inf
    for k in range(starts + 1):
        q0 = rooting.clamp(np.zeros(rooting.n)) if k == 0 else rng.uniform(lo, hi)
        q = minimize(distance2, q0, jac=distance2_gradient, method="SLSQP", bounds=bounds,
                     options={"maxiter": 200, "ftol": 1e-14}).x
        if not rooting.violations(q, 1e-6).any():
            best = min(best, distance2(q))
    return math.sqrt(best)


def _least_load(rooting: Rooting, vertex: int, goal: np.ndarray, weight: float, rng: np.random.Generator,
                starts: int) -> tuple[float, float, float]:
    """(M*, F*, M* of a hanging body) for a hold at ``goal`` relative to the pivot."""
    origin = np.zeros(2)

    def lever(q: np.ndarray) -> float:
        return float(rooting.com(q, origin)[0] ** 2)

    def lever_gradient(q: np.ndarray) -> np.ndarray:
        return 2.0 * float(rooting.com(q, origin)[0]) * rooting.com_jacobian(q)[0]

    swing, swing_gradient = swing_objective(rooting, weight)
    below = below_pivot(rooting)
    arm2, _ = minimum(rooting, lever, lever_gradient, origin, goal, vertex, rng, starts)
    force, _ = minimum(rooting, swing, swing_gradient, origin, goal, vertex, rng, starts, constraints=(below,))
    hanging2, _ = minimum(rooting, lever, lever_gradient, origin, goal, vertex, rng, starts, constraints=(below,))
    return (weight * math.sqrt(arm2) if math.isfinite(arm2) else math.inf,
            force if force < 1e6 else math.inf,
            weight * math.sqrt(hanging2) if math.isfinite(hanging2) else math.inf)


def table(moves: list[MoveReach], limits: GripLimits) -> str:
    """A Markdown table of :func:`analyse`'s moves under ``limits``."""
    lines = [f"| move | hand | from -> to | distance m | least moment at rest N m | hanging N m | "
             f"rigid-swing force N (not a bound) | with {limits.torque:.2f} N m / {limits.force:.1f} N |",
             "|---|---|---|---|---|---|---|---|"]
    for m in moves:
        lines.append(f"| {m.index} | {m.effector} | {m.pivot_hold} -> {m.hold} | {m.distance:.3f} | "
                     f"{m.static_moment:.3f} | {m.hanging_moment:.3f} | {m.swing_force:.1f} | {m.verdict(limits)} |")
    return "\n".join(lines)


def report(moves: list[MoveReach], limits: GripLimits) -> dict:
    """JSON-ready figures: every move with its verdict under ``limits``, and the counts."""
    rows = [{**asdict(m), "verdict": m.verdict(limits)} for m in moves]
    for row in rows:  # JSON has no infinity: a move no pose reaches is null
        for name in ("static_moment", "swing_force", "hanging_moment", "fold_moment"):
            row[name] = round(row[name], 6) if math.isfinite(row[name]) else None
    counts = {v: sum(r["verdict"] == v for r in rows) for v in ("rest", "swing", "mantle", "inverted", "no")}
    finite = [m.static_moment for m in moves if math.isfinite(m.static_moment)]
    return {"grip_torque": limits.torque, "grip_force": limits.force, "moves": rows, "counts": counts,
            "largest_static_moment": round(max(finite), 6) if finite else None}
