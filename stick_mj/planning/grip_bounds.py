"""What one move needs from a bounded grip: the pose optimisations behind ``stick-mj reach``
(:mod:`stick_mj.analysis.reach`, whose docstring states the least moment at rest ``M*``, the
rigid-swing force ``F*`` and the fold) and plan-route's move test for two-effector agents.

Every figure is a minimum over the poses ``q`` (joint ranges respected) whose reaching hand is on
the hold (relative to the pivot), by SLSQP from seeded random starts (:func:`minimum`), so each is
an upper bound of the true minimum. :func:`move_test`, plan-route's edge test, asks for two such
poses under the margins ``torque_share`` and ``force_share`` of the grip's limits ``T`` and ``F``
(``W`` the body's weight, ``m = W / g``): one hanging at rest from the pivot with the hand on the
new hold (the COM at least ``clearance`` below the pivot, its lever arm within
``torque_share T / W``, and ``W <= force_share F``), and one whose rigid swing about the new hold
once the pivot lets go, ``F_g = W (1 + 2 m r_g^2 (1 - cos theta_g) / I_g)`` with ``I_g`` by the
parallel-axis theorem, stays within ``force_share F``. Both are bounds of rigid motions from rest:
sufficient for those, no guarantee that a climber does the move (between the two the body holds
with both hands, and going from one to the other is the climber's to find). The test's margins,
its starts and its walls: docs/mpc.md, "Random walls and plan-route for two-effector agents".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stick_mj.world.grips import GRAVITY, GripLimits
from stick_mj.world.kinematics import Rooting

REACH_TOLERANCE = 1e-4
"""How close (m) the optimised hand must be to its hold for the pose to count as reaching."""




def swing_force(rooting: Rooting, q: np.ndarray, weight: float, about: np.ndarray | None = None,
                brake: float = 0.0) -> float:
    """``F(q) = W (1 + 2 m r^2 (1 - cos theta) / I)`` (:mod:`stick_mj.analysis.reach`), N (``inf``
    for a COM above the hold's horizontal), for a swing about the pivot or about the point
    ``about`` (relative to the pivot: the hold of the other hand, once the pivot lets go; its
    inertia by the parallel-axis theorem).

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


def minimum(rooting: Rooting, objective, *, gradient, pivot: np.ndarray, goal: np.ndarray, vertex: int,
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


def below_pivot(rooting: Rooting, about: np.ndarray | None = None, clearance: float = 0.0) -> dict:
    """SciPy's inequality row ``a_y - clearance - c_y(q) >= 0``: the COM not above the horizontal
    of the pivot (``about``: of that point, relative to the pivot) less ``clearance``. A swing
    past it cannot stay taut (``F`` is infinite there, :func:`swing_objective`'s flat wall): with
    the row the optimiser has a gradient out of the wall (from most random starts it had none, and
    a 22 N swing of the short route was found from 1 start in 256)."""
    top = (0.0 if about is None else float(about[1])) - clearance
    return {"type": "ineq", "fun": lambda q: np.array([top - rooting.com(q, np.zeros(2))[1]]),
            "jac": lambda q: -rooting.com_jacobian(q)[1][None, :]}


def swing_objective(rooting: Rooting, weight: float, about: np.ndarray | None = None, *, brake: float = 0.0):
    """``(F, dF/dq)`` of :func:`swing_force` about the pivot (``about``: about that point, relative
    to the pivot), with its ``brake`` (the wrist's work), as an optimiser's objective and gradient
    (``F`` capped at 1e6 N: a finite wall where the COM is above the point)."""
    mass = weight / GRAVITY
    origin = np.zeros(2)
    point = origin if about is None else np.asarray(about, dtype=float)

    def swing(q: np.ndarray) -> float:
        return min(swing_force(rooting, q, weight, about, brake=brake), 1e6)

    def swing_gradient(q: np.ndarray) -> np.ndarray:
        # F = W + 2 m (W u - b r theta) / I_a with u = r^2 (1 - cos theta) = r^2 + o_y r (o = c - a:
        # the COM's offset from the point), theta = atan2(|o_x|, -o_y) and I_a = I + m (|o|^2 - |c|^2)
        # (parallel axes); F = W (flat) where the brake takes all the energy
        c = rooting.com(q, origin)
        o = c - point
        jc = rooting.com_jacobian(q)
        r = float(np.hypot(*o))
        if swing(q) >= 1e6 or r == 0.0:
            return np.zeros(rooting.n)
        u = r * r + o[1] * r
        du = 2.0 * o @ jc + jc[1] * r + o[1] * (o @ jc) / r
        inertia = float(rooting.inertia(q)) + mass * (float(o @ o) - float(c @ c))
        d_inertia = rooting.inertia_gradient(q) + 2.0 * mass * (o - c) @ jc
        if brake == 0.0:  # the rigid swing's own expression, to the bit
            return weight * 2.0 * mass * (du * inertia - u * d_inertia) / inertia ** 2
        theta = math.atan2(abs(o[0]), -o[1])
        energy = weight * u - brake * r * theta
        if energy <= 0.0:
            return np.zeros(rooting.n)
        d_theta = (-o[1] * math.copysign(1.0, o[0]) * jc[0] + abs(o[0]) * jc[1]) / (r * r)
        d_energy = weight * du - brake * ((o @ jc) / r * theta + r * d_theta)
        return 2.0 * mass * (d_energy * inertia - energy * d_inertia) / inertia ** 2

    return swing, swing_gradient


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


def least_load(rooting: Rooting, vertex: int, *, goal: np.ndarray, weight: float, rng: np.random.Generator,
               starts: int, wrist: float = 0.0) -> tuple[float, float, float, float]:
    """(M*, F*, M* of a hanging body, F* with the work of a wrist of moment ``wrist``) for a hold at
    ``goal`` relative to the pivot (the last ``F*`` when ``wrist`` is 0)."""
    origin = np.zeros(2)

    def lever(q: np.ndarray) -> float:
        return float(rooting.com(q, origin)[0] ** 2)

    def lever_gradient(q: np.ndarray) -> np.ndarray:
        return 2.0 * float(rooting.com(q, origin)[0]) * rooting.com_jacobian(q)[0]

    swing, swing_gradient = swing_objective(rooting, weight)
    below = below_pivot(rooting)
    arm2, _ = minimum(rooting, lever, gradient=lever_gradient, pivot=origin, goal=goal, vertex=vertex, rng=rng,
                      starts=starts)
    force, _ = minimum(rooting, swing, gradient=swing_gradient, pivot=origin, goal=goal, vertex=vertex, rng=rng,
                       starts=starts, constraints=(below,))
    hanging2, _ = minimum(rooting, lever, gradient=lever_gradient, pivot=origin, goal=goal, vertex=vertex, rng=rng,
                          starts=starts, constraints=(below,))
    wrist_force = force
    if wrist > 0.0:
        wrist_swing, wrist_gradient = swing_objective(rooting, weight, brake=wrist)
        wrist_force, _ = minimum(rooting, wrist_swing, gradient=wrist_gradient, pivot=origin, goal=goal,
                                 vertex=vertex, rng=rng, starts=starts, constraints=(below,))
    return (weight * math.sqrt(arm2) if math.isfinite(arm2) else math.inf,
            force if force < 1e6 else math.inf,
            weight * math.sqrt(hanging2) if math.isfinite(hanging2) else math.inf,
            wrist_force if wrist_force < 1e6 else math.inf)



@dataclass(frozen=True)
class MoveTest:
    """What :func:`move_test` found (module docstring; docs/mpc.md): the reaching pose's moment at the pivot
    (N m) and the let-go pose's swing force about the new hold (N); ``inf`` where no pose was found."""

    moment: float
    letgo_force: float

    @property
    def doable(self) -> bool:
        return math.isfinite(self.moment) and math.isfinite(self.letgo_force)


def move_test(rooting: Rooting, vertex: int, *, goal: np.ndarray, weight: float, limits: GripLimits,
              rng: np.random.Generator, torque_share: float, force_share: float, clearance: float,
              starts: int) -> MoveTest:
    """The move test of the module docstring for a hold at ``goal`` (relative to the pivot) reached
    by vertex ``vertex``: each pose from up to ``starts`` seeded random starts, the first found kept
    (a test of existence: the least is not needed)."""
    goal = np.asarray(goal, dtype=float)
    origin = np.zeros(2)
    if weight > force_share * limits.force or float(np.hypot(*goal)) > rooting.reach(vertex):
        return MoveTest(math.inf, math.inf)
    band = torque_share * limits.torque / weight

    def lever(q: np.ndarray) -> float:
        return float(rooting.com(q, origin)[0] ** 2)

    def lever_gradient(q: np.ndarray) -> np.ndarray:
        return 2.0 * float(rooting.com(q, origin)[0]) * rooting.com_jacobian(q)[0]

    within = {"type": "ineq", "fun": lambda q: np.array([band * band - lever(q)]),
              "jac": lambda q: -lever_gradient(q)[None]}
    arm2, _ = minimum(rooting, lever, gradient=lever_gradient, pivot=origin, goal=goal, vertex=vertex, rng=rng,
                      starts=starts, constraints=(within, below_pivot(rooting, clearance=clearance)), enough=1)
    if not math.isfinite(arm2):
        return MoveTest(math.inf, math.inf)
    swing, swing_gradient = swing_objective(rooting, weight, goal)
    cap = {"type": "ineq", "fun": lambda q: np.array([force_share * limits.force - swing(q)]),
           "jac": lambda q: -swing_gradient(q)[None]}
    force, _ = minimum(rooting, swing, gradient=swing_gradient, pivot=origin, goal=goal, vertex=vertex, rng=rng,
                       starts=starts, constraints=(cap, below_pivot(rooting, goal, clearance)), enough=1)
    return MoveTest(weight * math.sqrt(arm2), force if force < 1e6 else math.inf)


def hanging_extent(rooting: Rooting, vertex: int, *, direction: np.ndarray, band: float, clearance: float,
                   rng: np.random.Generator, starts: int) -> float:
    """``max_q d . v(q)`` over the poses hanging as :func:`move_test`'s reaching pose does (the COM
    at least ``clearance`` below the pivot, its lever arm within ``band``), m: how far along the
    unit vector ``d`` a hanging body's hand gets (``-inf``: no start found such a pose). SLSQP from
    ``starts`` seeded random starts; a lower bound of the true maximum."""
    from scipy.optimize import minimize

    d = np.asarray(direction, dtype=float)
    origin = np.zeros(2)
    lo, hi, bounds = search_box(rooting)
    rows = ({"type": "ineq",
             "fun": lambda q: np.array([band - rooting.com(q, origin)[0], band + rooting.com(q, origin)[0]]),
             "jac": lambda q: np.stack([-rooting.com_jacobian(q)[0], rooting.com_jacobian(q)[0]])},
            below_pivot(rooting, clearance=clearance))
    best = -math.inf
    for _ in range(starts):
        q = minimize(lambda q: -float(d @ rooting.point(q, origin, vertex)), rng.uniform(lo, hi),
                     jac=lambda q: -d @ rooting.jacobian(q, vertex), method="SLSQP", bounds=bounds,
                     constraints=rows, options={"maxiter": 200}).x
        if not rooting.violations(q, 1e-6).any() and all((c["fun"](q) >= -1e-6).all() for c in rows):
            best = max(best, float(d @ rooting.point(q, origin, vertex)))
    return best
