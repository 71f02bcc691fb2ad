"""The hanging climber's poses and paths: balanced poses, reaching, folding and swing poses, legs.

The maths (the hanging manifold, the balanced angle, the pose searches, the minimum-jerk legs and
the swing's force bound) is explained in docs/physics.md (the hanging climber);
:mod:`stick_mj.climbers.hanging` climbs with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stick_mj.analysis.reach import below_pivot, com_distance2, minimum, search_box, swing_force, swing_objective
from stick_mj.world.kinematics import Rooting
from stick_mj.world.rules import wrap

ORIGIN = np.zeros(2)
ENOUGH_POSES = 3
"""The reaching-pose search's random starts stop once this many poses are found."""
SEARCH_ITERATIONS = 120
"""The most SLSQP iterations of one start of a pose search. On random walls 0-7 (two_arm) every
start that converged took at most 109; the starts that found nothing ran on to the old limit of
300 and took 58 % of the planning time. With 120 the climbs of walls 0-7 and the swing,
staircase, mantle, short and traverse routes (both agents) are the same, summaries identical,
in 26 % less time in all."""


def balanced(rooting: Rooting, q: np.ndarray, offset: float = 0.0, above: bool = False) -> np.ndarray:
    """``q`` turned rigidly about the pivot so the COM hangs below it (``above``: stands over it)
    with lever arm ``offset`` (m)."""
    c = rooting.com(q, ORIGIN)
    r = float(np.hypot(c[0], c[1]))
    o = float(np.clip(offset, -r, r))
    want = math.atan2(math.copysign(math.sqrt(max(r * r - o * o, 0.0)), 1.0 if above else -1.0), o)
    return q + wrap(want - math.atan2(c[1], c[0])) * rooting.first_joint


def hanging_pose(rooting: Rooting, vertex: int, goal: np.ndarray, *, q_from: np.ndarray, band: float,
                 clearance: float, rng: np.random.Generator, starts: int,
                 letting_go: tuple[float, float] | None = None, above: bool = False,
                 inset: float = 0.0) -> np.ndarray | None:
    """The pose nearest in shape to ``q_from`` with vertex ``vertex`` at ``goal`` (relative to the
    pivot), the COM at least ``clearance`` below the pivot (``above``: over it) and its lever arm
    within ``band``: SLSQP
    from ``q_from``, then (only if that fails) from up to ``starts`` random poses until
    :data:`ENOUGH_POSES` are found, the nearest of them; None when none finds one.

    ``letting_go = (weight, force)``: also, once the pivot lets go and the body swings about the
    hold at ``goal``, the swing's grip force (:func:`stick_mj.analysis.reach.swing_force`) stays within ``force``.
    ``inset``: the joints stay this far (rad) inside their ranges."""
    from scipy.optimize import minimize

    shape = ~rooting.first_joint
    lo, hi, bounds = search_box(rooting, inset)
    goal = np.asarray(goal, dtype=float)

    def cost(q: np.ndarray) -> float:
        d = (q - q_from)[shape]
        return float(d @ d) + 100.0 * float(rooting.com(q, ORIGIN)[0]) ** 2

    def cost_gradient(q: np.ndarray) -> np.ndarray:
        g = 2.0 * (q - q_from) * shape
        return g + 200.0 * float(rooting.com(q, ORIGIN)[0]) * rooting.com_jacobian(q)[0]

    side = 1.0 if above else -1.0

    def com_rows(q: np.ndarray) -> np.ndarray:
        c = rooting.com(q, ORIGIN)
        return np.array([band - c[0], band + c[0], side * c[1] - clearance])

    def com_rows_jacobian(q: np.ndarray) -> np.ndarray:
        j = rooting.com_jacobian(q)
        return np.stack([-j[0], j[0], side * j[1]])

    constraints = [
        {"type": "eq", "fun": lambda q: rooting.point(q, ORIGIN, vertex) - goal,
         "jac": lambda q: rooting.jacobian(q, vertex)},
        {"type": "ineq", "fun": com_rows, "jac": com_rows_jacobian},
    ]
    if letting_go is not None:
        swing_row = _letting_go_row(rooting, goal, *letting_go)
        constraints.append({"type": "ineq", "fun": swing_row})
    def meets(q: np.ndarray) -> bool:
        return (np.linalg.norm(rooting.point(q, ORIGIN, vertex) - goal) <= 1e-4
                and (com_rows(q) >= -1e-6).all() and not rooting.violations(q, 1e-6).any())

    best, best_cost, found = None, math.inf, 0
    for k in range(starts + 1):
        q0 = np.asarray(q_from, dtype=float) if k == 0 else rng.uniform(lo, hi)
        if letting_go is not None:
            # the hand and COM rows alone first (analytic Jacobians, milliseconds): a start that cannot
            # meet them is dropped, one that does starts the search with the swing's row (whose
            # Jacobian is by differences, most of the search's time: 4.5 s a failing move before)
            q0 = minimize(cost, q0, jac=cost_gradient, method="SLSQP", bounds=bounds, constraints=constraints[:2],
                          options={"maxiter": SEARCH_ITERATIONS}).x
            if not meets(q0):
                continue
        q = minimize(cost, q0, jac=cost_gradient, method="SLSQP", bounds=bounds, constraints=constraints,
                     options={"maxiter": SEARCH_ITERATIONS}).x
        if meets(q) and (letting_go is None or swing_row(q)[0] >= -1e-6):
            found += 1
            if cost(q) < best_cost:
                best, best_cost = q, cost(q)
        if found and k == 0 or found >= ENOUGH_POSES:
            break  # the current pose's own solution is the nearest in shape; else the nearest of a few
    return best


def _letting_go_row(rooting: Rooting, goal: np.ndarray, weight: float, force: float, brake: float = 0.0):
    """The constraint row ``force - F_goal(q) >= 0``: the swing about the hold at ``goal`` once the
    pivot lets go within ``force`` (:func:`stick_mj.analysis.reach.swing_force`, its wrist braking with
    ``brake``; capped at ten times ``force``, finite for the optimiser's differences)."""
    def row(q: np.ndarray) -> np.ndarray:
        return np.array([force - min(swing_force(rooting, q, weight, about=goal, brake=brake), 10.0 * force)])
    return row


def fold_pose(rooting: Rooting, q_from: np.ndarray, *, radius: float, rng: np.random.Generator,
              starts: int) -> np.ndarray | None:
    """The shape nearest to ``q_from`` whose COM is within ``radius`` (m) of the pivot (the body
    folded over its hold, docs/physics.md, the hanging climber: Mantle): SLSQP from ``q_from``, then (only if that
    fails) from up to ``starts`` random poses until :data:`ENOUGH_POSES` are found, the nearest;
    None when none finds one (a chain whose joint ranges keep its mass away from its hand)."""
    from scipy.optimize import minimize

    shape = ~rooting.first_joint
    lo, hi, bounds = search_box(rooting)

    def cost(q: np.ndarray) -> float:
        d = (q - q_from)[shape]
        return float(d @ d)

    distance2, distance2_gradient = com_distance2(rooting)

    def fold_row(q: np.ndarray) -> np.ndarray:
        return np.array([radius * radius - distance2(q)])

    constraints = [{"type": "ineq", "fun": fold_row, "jac": lambda q: -distance2_gradient(q)[None]}]
    best, best_cost, found = None, math.inf, 0
    for k in range(starts + 1):
        q0 = np.asarray(q_from, dtype=float) if k == 0 else rng.uniform(lo, hi)
        q = minimize(cost, q0, jac=lambda q: 2.0 * (q - q_from) * shape, method="SLSQP", bounds=bounds,
                     constraints=constraints, options={"maxiter": SEARCH_ITERATIONS}).x
        if fold_row(q)[0] >= -1e-9 and not rooting.violations(q, 1e-6).any():
            found += 1
            if cost(q) < best_cost:
                best, best_cost = q, cost(q)
        if found and k == 0 or found >= ENOUGH_POSES:
            break
    return best


def swing_pose(rooting: Rooting, vertex: int, goal: np.ndarray, *, q_from: np.ndarray, weight: float,
               force: float, brake: float, rng: np.random.Generator, starts: int,
               radius: float = 0.0) -> np.ndarray | None:
    """The reaching pose ``R`` of a swing (docs/physics.md, the hanging climber: Swing): the least bottom-of-swing force
    ``F(q)`` of :mod:`stick_mj.analysis.reach` with vertex ``vertex`` at ``goal`` (relative to the pivot),
    ``F(R) <= force`` and, once the pivot lets go, the swing about the hold within ``force`` too
    (its wrist braking the swing with ``brake``), the COM at least ``radius`` (m) from the pivot (a
    compact body has the least force, but gravity's moment ``W r`` hardly steers it:
    :attr:`HangOptions.swing_radius`);
    :func:`stick_mj.analysis.reach.minimum` from ``q_from`` (so the nearest minimum in shape comes first),
    then up to ``starts`` random poses until :data:`ENOUGH_POSES` are found; None when none is."""
    objective, gradient = swing_objective(rooting, weight)
    goal = np.asarray(goal, dtype=float)

    distance2, distance2_gradient = com_distance2(rooting)
    constraints = ({"type": "ineq", "fun": lambda q: np.array([force - objective(q)]),
                    "jac": lambda q: -gradient(q)[None]},
                   {"type": "ineq", "fun": lambda q: np.array([distance2(q) - radius * radius]),
                    "jac": lambda q: distance2_gradient(q)[None]},
                   {"type": "ineq", "fun": _letting_go_row(rooting, goal, weight, force, brake)},
                   below_pivot(rooting))
    _, pose = minimum(rooting, objective, gradient=gradient, pivot=ORIGIN, goal=goal, vertex=vertex, rng=rng,
                      starts=starts, first=q_from, constraints=constraints, enough=ENOUGH_POSES)
    return pose


@dataclass(frozen=True)
class Leg:
    """A stretch of a move's path: the shape from ``q_from`` to ``q_to`` on the minimum-jerk
    profile over ``ticks``, each tick's pose turned to hang below the pivot (``balance="below"``)
    or stand over it (``"above"``) with the lever arm from ``offset_from`` to ``offset_to``, or
    (``None``) turned as planned: the folded body's turn over the top.

    ``balance_span``: outside it the body's angle goes from the turn of the span's end, kept
    rigidly, at the leg's end to the balanced angle at the span's edge on a cubic that meets it
    with its rate. Near the fold the COM is a centimetre from the pivot, and where it points
    turns fast with the shape: the balanced angle would spin the body (by 2.5 rad in a few ticks,
    measured), while any angle holds a COM that close."""

    q_from: np.ndarray
    q_to: np.ndarray
    offset_from: float
    offset_to: float
    ticks: int
    balance: str | None
    balance_span: tuple[float, float] = (0.0, 1.0)

    def frozen(self, s: float) -> bool:
        """Whether the pose at ``s`` keeps the turn of its balance span's end (the COM too close to
        the pivot for the balanced angle to mean anything: any angle holds there)."""
        return self.balance is not None and not self.balance_span[0] <= s <= self.balance_span[1]

    def offset(self, s: float) -> float:
        """The lever arm at ``s`` in [0, 1] along the leg, m."""
        return self.offset_from + s * (self.offset_to - self.offset_from)

    def shape(self, s: float) -> np.ndarray:
        """The unturned pose at ``s`` in [0, 1] along the leg."""
        return self.q_from + s * (self.q_to - self.q_from)

    def pose(self, rooting: Rooting, s: float) -> np.ndarray:
        """The reference at ``s`` in [0, 1] along the leg (before the minimum-jerk profile)."""
        shape = self.shape(s)
        if self.balance is None:
            return shape
        above = self.balance == "above"
        if not self.frozen(s):
            return balanced(rooting, shape, self.offset(s), above)
        # outside the span the body's angle goes from the leg's end to the span's edge on a cubic
        # that meets the balanced angle there with its rate: a rigid turn kept from the edge stops
        # or starts there at once, an acceleration beyond what the grip's moment can give
        first = rooting.first_joint
        k = int(np.flatnonzero(first)[0])
        lo, hi = self.balance_span
        at, end = (lo, 0.0) if s < lo else (hi, 1.0)  # the span's edge, the leg's end
        inward = min(1e-3, 0.5 * (hi - lo)) * (1.0 if s < lo else -1.0)

        def angle(x: float) -> float:  # the balanced angle at x in the span
            return float(balanced(rooting, self.shape(x), self.offset(x), above)[k])

        edge = angle(at)
        rate = (angle(at + inward) - edge) / inward if inward else 0.0
        start = float(self.shape(end)[k]) + edge - float(self.shape(at)[k])  # the kept turn's angle at the end
        u, width = (s - end) / (at - end), at - end  # 0 at the leg's end, 1 at the edge
        secant = edge - start
        turned = ((2 * u ** 3 - 3 * u ** 2 + 1) * start + (u ** 3 - 2 * u ** 2 + u) * secant
                  + (-2 * u ** 3 + 3 * u ** 2) * edge + (u ** 3 - u ** 2) * rate * width)
        return shape + (turned - float(shape[k])) * first


@dataclass
class Swing:
    """A swing move under way: the reaching pose ``R``, the COM's angle ``angle`` from straight below
    the pivot and distance ``radius`` in it, and the pump's energy target ``W r (1 - cos angle)``."""

    pose: np.ndarray
    angle: float
    radius: float
    energy_target: float
    theta: float | None = None
    """The actual COM's angle about the pivot at the last pump tick (None before the first)."""
    omega: float = 0.0
    """Its rate over the last tick, rad/s."""
    energy: float = 0.0
    """The body's energy about the bottom of its swing at the last tick, ``I w^2 / 2 + W r (1 - cos theta)``, J."""
    torque: float = 0.0
    """The wrist torque the pump asked for at the last tick, N m."""
    tick: int | None = None
    """The control tick of the last measurement."""
    pumping: bool = False
    """Whether the pump has started (the shape is ``R``'s)."""


@dataclass
class Transfer:
    """A two-hand transfer under way: the reaching hand's hold ``closure`` relative to the pivot,
    the COM's x from ``com_from`` to the hold's (``closure[0]``, both relative to the pivot) over
    ``ticks`` at the nominal rate."""

    closure: np.ndarray
    com_from: float
    ticks: int
    pose: np.ndarray
    """The path's last pose (the closure and the COM's x solved), where the next tick's solve starts."""
    progress: float = 0.0
    """How far along its path the COM's reference is, 0 to 1."""
    rate: float = 0.0
    """Its progress per tick."""
    held: int = 0
    """Ticks the transfer has (all but) waited for its holds' load."""
    ramp: int = 0
    """Ticks of the pivot wrist's torque being let go of."""


def closure_pose(rooting: Rooting, q: np.ndarray, vertex: int, closure: np.ndarray, com_x: float,
                 iterations: int = 3) -> np.ndarray:
    """A pose near ``q`` with vertex ``vertex`` at ``closure`` and the COM's x at ``com_x`` (both
    relative to the pivot): ``iterations`` Gauss-Newton steps, least-norm, clamped to the joints'
    ranges (a two-hand transfer's path: both hands on their holds while the COM moves over)."""
    for _ in range(iterations):
        error = np.concatenate([closure - rooting.point(q, ORIGIN, vertex), [com_x - float(rooting.com(q, ORIGIN)[0])]])
        jacobian = np.vstack([rooting.jacobian(q, vertex), rooting.com_jacobian(q)[0]])
        q = rooting.clamp(q + np.linalg.lstsq(jacobian, error, rcond=None)[0])
    return q


def com_angle(com: np.ndarray, pivot: np.ndarray) -> tuple[float, float]:
    """``(theta, r)`` of the COM about the pivot: ``theta`` from straight below, positive towards +x."""
    c = np.asarray(com, dtype=float) - pivot
    return math.atan2(float(c[0]), -float(c[1])), float(np.hypot(c[0], c[1]))


def towards(rooting: Rooting, want: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``want - q`` with the absolute angles on the nearest branch as one body: the turn of the
    first chain wrapped to ``(-pi, pi]``, the other chains' angles relative to it too (wrapping each
    on its own can put two chains a whole turn apart, a junction 2 pi away)."""
    d = np.asarray(want, dtype=float) - q
    first = rooting.first_joint
    turn = d[first][0]
    d[first] = wrap(turn) + wrap(d[first] - turn)
    return d


def min_jerk(t: float) -> float:
    """``10 t^3 - 15 t^4 + 6 t^5`` on ``[0, 1]``: zero speed and acceleration at both ends."""
    t = min(max(t, 0.0), 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
