"""The stance planner: the global phase and the statics of a figure on several holds at once.

A stance (effector -> hold) is held when every held limb reaches its hold and the statics LP
(:func:`~stick_mj.world.stances.static_forces`) carries the body's weight at its COM within the
grip limits: :meth:`StancePlanner.may_start` asks for no hand above ``load_margin`` of
``grip_force``. The pose of a stance is fixed by the torso (neck position, trunk angle), so the
global phase (:meth:`StancePlanner.torso`) samples torso poses: ``nprs`` draws ``samples``
uniformly in a box around the current torso (+-``torso_box`` m, trunk within ``trunk_box`` rad of
upright), ``csrs`` refines around the best in ``rounds`` shrinking rounds, ``gd`` keeps the current
torso (only the moving limb moves). Each sample is scored by ``((c_x - x*) / 0.03)^2`` (the COM
term: ``x*`` is the middle of the feet of the support, or of its hands when no foot holds), the
bend of the held limbs away from straight and from folded, and its distance from the current
torso; samples where a held limb cannot reach or a range is broken are dropped; of the best
``check_best``, the first the statics LP holds within ``load_margin`` wins. The stance climber
(:mod:`stick_mj.climbers.stance`), the route planner (:mod:`stick_mj.planning.route_search`) and
the suite's stance tasks use it; docs/humanoid.md explains the maths and the figures.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.scene import FOOT_FRICTION, HAND_RADIUS, effector_point
from stick_mj.world.agents import Agent
from stick_mj.world.grips import body_weight
from stick_mj.world.routes import Route
from stick_mj.world.stances import StancePoser, static_forces

STANCE_SAMPLERS = ("nprs-gd", "csrs-gd", "gd")
"""Global phases of the stance planner, by the report's controller names (module docstring)."""

PATH_CHECKS = 16
"""Poses at which :meth:`StancePlanner.path_in_range` samples a torso path (a 0.3 m path: every 2 cm)."""
PATH_CHUNK = 64
"""The best samples of :meth:`StancePlanner.torso_path` tried through a via."""
PATH_VIAS = 32
"""Via torsos :meth:`StancePlanner.torso_path` tries for each of them."""


@dataclass(frozen=True)
class StanceOptions:
    """Parameters of the stance planner and its climber (m, rad, m/s, rad/s, ticks)."""

    sampler: str = "nprs-gd"
    """The global phase (:data:`STANCE_SAMPLERS`)."""
    samples: int = 2000
    rounds: int = 3
    torso_box: float = 0.3
    trunk_box: float = 0.6
    check_best: int = 12
    load_margin: float = 0.8
    """A move starts only when no hand of the remaining stance needs more than this share of grip_force."""
    reach_share: float = 1.0
    """The global phase's poses keep every held limb within this share of its length (the route
    planner asks for less than 1: a margin the servo's sag needs)."""
    fold_margin: float = 0.0
    """The global phase's poses keep every held elbow this far (rad) from its most folded (150
    degrees): an arm folded to its limit flips to its other side on the next path. The route
    planner asks for 0.25; the climber's own default is 0, since a margin costs reach
    (docs/humanoid.md, Route planning)."""
    range_margin: float = 0.1
    """The global phase's poses keep every held limb's joint ranges and angle limits this far (rad)
    from their ends (:meth:`StancePlanner.range_margin`): a pose at a range leaves it on almost
    every path out (a hip at its 110 degrees, the trunk tilted towards the other side)."""
    friction: float = 0.5 * FOOT_FRICTION
    """Foot friction the statics may count on (half the contact's own: a margin for round holds)."""
    torso_speed: float = 0.15
    turn_speed: float = 0.5
    effector_speed: float = 0.3
    lift: float = 0.06
    """A foot first lifts this far, and comes down onto its new hold from this high, m (the leg's
    servo sags: a lower lift leaves the foot on its old ledge, dragged along it, docs/humanoid.md)."""
    press: float = 0.003
    """The reference puts a standing foot this far into its ledge, so it stays loaded, m."""
    kp: float = 150.0
    """The servo's stiffness, N m/rad (the scene's 400 is too stiff for a closed chain: it squeezes
    the body between its holds when it lags; the statics feed-forward carries the weight)."""
    move_budget: int = 2000
    dwell_ticks: int = 150
    """Ticks a hand may take after its path to come within the reach tolerance of its hold."""
    settle_ticks: int = 10
    """Ticks the body settles after balancing, before the statics check."""
    back_off: float = 0.75
    """A hand's grip force above this share of grip_force while the body balances for a move stops
    the balance: the body retraces its path and balances again from a new global-phase draw, at most
    ``retries`` times, then the move is refused (a squeeze between the feet and the hands grows to a
    break when the balance pushes on)."""
    retries: int = 2
    foot_slip: float = 0.005
    """A standing foot further than this along its ledge from where it stands drags that point
    along, this far behind it, m: the reference follows a foot that slides (else the legs' servos
    drag it back against the hands' grips: a squeeze between the feet and the hands)."""
    foot_edge: float = 0.01
    """A dragged stand point stays this far inside its ledge's end, m (``LEDGE_HALF_WIDTH`` from the
    hold): a point dragged on past it took the foot off its ledge (random wall 1006, climb seed 0:
    both feet slid 6.4 cm out from their holds and dropped off, a fall with no grip broken)."""
    reseat: float = 0.02
    """A standing foot further than this from its hold's centre (along the ledge) before a move is
    lifted and put back on the centre first, m: feet slide 1-2 cm along their ledges in most moves
    and nothing else brings them back, so they walk to the ledge's end and off it. ``inf``: never
    (the suite's stance tasks, whose rules let only the route's next limb go)."""
    reseat_slide: float = 0.03
    """A re-seat whose balance or lift slides the other standing foot further than this from its
    hold's centre is retraced and given up (the move goes on without it), m: the balance puts the
    COM over that foot, which can slide out 4-6 cm (the ladder, climb seed 19: to 6 cm)."""

    def __post_init__(self) -> None:
        check_stance_sampler(self.sampler)
        if isinstance(self.reseat, bool) or not isinstance(self.reseat, (int, float)) or not self.reseat > 0:
            raise field_error(PlannerError, "stance options", "reseat", self.reseat, "must be a positive number, m")
        for name in ("samples", "rounds", "check_best", "move_budget", "dwell_ticks"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise field_error(PlannerError, "stance options", name, value, "must be a whole number >= 1")
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or not 0 <= self.retries <= 100:
            raise field_error(PlannerError, "stance options", "retries", self.retries, "must be a whole number 0-100")
        for name in ("fold_margin", "range_margin"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < 1:
                raise field_error(PlannerError, "stance options", name, value, "must be 0-1 rad")
        for name in ("torso_box", "trunk_box", "load_margin", "reach_share", "back_off", "friction",
                     "torso_speed", "turn_speed", "effector_speed", "lift", "foot_edge", "reseat_slide"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise field_error(PlannerError, "stance options", name, value, "must be a positive finite number")


UP = np.array([0.0, 1.0])


def foot_normal(foot: np.ndarray, hold: np.ndarray) -> np.ndarray:
    """The unit contact normal of a foot on a hold's ledge: straight up."""
    return UP


def check_stance_sampler(sampler: object, source: str = "stance options", field: str = "sampler") -> None:
    """A one-line :class:`PlannerError` (naming ``source`` and ``field``) unless the stance planner
    knows ``sampler``."""
    if sampler not in STANCE_SAMPLERS:
        raise field_error(PlannerError, source, field, sampler,
                          f"the stance planner knows {', '.join(STANCE_SAMPLERS)}")


class StancePlanner:
    """The global phase and the statics of one figure (module docstring)."""

    def __init__(self, agent: Agent, sampler: str, options: StanceOptions, grip_force: float,
                 grip_torque: float):
        check_stance_sampler(sampler, "stance planner")
        self.agent = agent
        self.poser = StancePoser(agent)
        self.sampler = sampler
        self.options = options
        self.weight = body_weight(agent)
        self.grip_force = grip_force
        self.grip_torque = grip_torque

    def support_x(self, points: dict[str, np.ndarray]) -> float:
        """The COM-x target ``x*`` of a support: the middle of its feet, else of its hands."""
        feet = [p for e, p in points.items() if e in self.agent.feet]
        use = feet or list(points.values())
        xs = [float(p[0]) for p in use]
        return 0.5 * (min(xs) + max(xs))

    def load(self, com: np.ndarray, points: dict[str, np.ndarray], holds: dict[str, np.ndarray]) -> float | None:
        """The statics LP for the support ``points`` (effector -> where it is; ``holds``: their holds)."""
        solved = self.forces(com, points, holds)
        return None if solved is None else solved[0]

    def forces(self, com: np.ndarray, points: dict[str, np.ndarray], holds: dict[str, np.ndarray]
               ) -> tuple[float, dict[str, np.ndarray]] | None:
        """:meth:`load` and the support's forces on the body (:func:`~stick_mj.world.stances.static_forces`)."""
        hands = {e: p for e, p in points.items() if e not in self.agent.feet}
        feet = {e: (p - HAND_RADIUS * foot_normal(p, holds[e]),
                    foot_normal(p, holds[e])) for e, p in points.items() if e in self.agent.feet}
        return static_forces(np.asarray(com, dtype=float), self.weight, hands=hands, feet=feet,
                             grip_force=self.grip_force, grip_torque=self.grip_torque, friction=self.options.friction)

    def may_start(self, com: np.ndarray, support: dict[str, np.ndarray], holds: dict[str, np.ndarray]
                  ) -> tuple[bool, float | None]:
        """Whether a move may start: the remaining ``support`` (effector -> where it is) holds the
        body at ``com`` with no hand above ``load_margin`` of ``grip_force``; and the LP's share."""
        t = self.load(com, support, holds)
        return t is not None and t <= self.options.load_margin, t

    def range_margin(self, q: np.ndarray, held: Iterable[str]) -> np.ndarray:
        """The least distance (rad) of a ``held`` limb's joint from an end of its range or angle
        limit, per pose of ``q (B, n)``: the elbow's or knee's interior angle within its
        ``interior`` range, the shoulder's or hip's ``sign (theta_link - theta_torso)`` within its
        limit (taken on the branch nearest the limit's middle, as the poser does)."""
        theta = self.poser.rooting.link_angles(np.atleast_2d(q))
        torso = theta[:, self.poser.torso_link]
        least = np.full(len(theta), np.inf)
        for e in held:
            limb = self.poser.limbs[e]
            inner = np.remainder(theta[:, limb.links[1]] - theta[:, limb.links[0]] + math.pi, 2 * math.pi) - math.pi
            value = limb.interior_sign * inner
            lo, hi = limb.interior
            least = np.minimum(least, np.minimum(value - lo, hi - value))
            if limb.limit is not None:
                sign, lo, hi = limb.limit
                value = sign * (theta[:, limb.links[0]] - torso)
                value = value + 2 * math.pi * np.round((0.5 * (lo + hi) - value) / (2 * math.pi))
                least = np.minimum(least, np.minimum(value - lo, hi - value))
        return least

    def path_in_range(self, start: tuple[np.ndarray, float], neck: np.ndarray, angle: np.ndarray,
                      held: dict[str, np.ndarray], free_relative: dict[str, np.ndarray]) -> np.ndarray:
        """Whether the straight torso path from ``start`` to each torso ``neck (B, 2)``, ``angle (B,)``
        keeps every ``held`` limb on its point within its joint ranges and angle limits, ``(B,)``.

        The path is ``neck(u) = (1 - u) n0 + u n1``, ``angle(u) = (1 - u) a0 + u a1`` (the climber's
        paths, whatever their timing), sampled at ``u = k / PATH_CHECKS``, ``k = 1..PATH_CHECKS``;
        its poses are the closed-form ones of :class:`~stick_mj.world.stances.StancePoser`. A path with
        a pose out of range is one the body cannot follow: it stops at the range and the servos
        squeeze it between its holds (docs/humanoid.md, "Why the balances back off")."""
        neck = np.atleast_2d(np.asarray(neck, dtype=float))
        angle = np.atleast_1d(np.asarray(angle, dtype=float))
        n0, a0 = np.asarray(start[0], dtype=float), float(start[1])
        u = np.arange(1, PATH_CHECKS + 1) / PATH_CHECKS
        b = len(angle)
        necks = n0 + u[None, :, None] * (neck[:, None, :] - n0)
        angles = a0 + u[None, :] * (angle[:, None] - a0)
        free = {e: free_relative.get(e, np.zeros(2)) for e in self.poser.limbs if e not in held}
        _, _, ok = self.poser.pose(necks.reshape(-1, 2), angles.reshape(-1), held, free)
        return ok.reshape(b, PATH_CHECKS).all(axis=1)

    def torso(self, current: tuple[np.ndarray, float], targets: dict[str, np.ndarray], *,
              free_relative: dict[str, np.ndarray], support: dict[str, np.ndarray],
              holds: dict[str, np.ndarray], rng: np.random.Generator,
              path_from: tuple[np.ndarray, float] | None = None,
              path_held: dict[str, np.ndarray] | None = None) -> tuple[tuple[np.ndarray, float], float | None]:
        """A torso pose for the stance ``targets`` with the COM over ``support`` and its hand load:
        :meth:`torso_path` without the via."""
        pose, t, _ = self.torso_path(current, targets, free_relative=free_relative, support=support, holds=holds,
                                     rng=rng, path_from=path_from, path_held=path_held)
        return pose, t

    def torso_path(self, current: tuple[np.ndarray, float], targets: dict[str, np.ndarray], *,
                   free_relative: dict[str, np.ndarray], support: dict[str, np.ndarray],
                   holds: dict[str, np.ndarray], rng: np.random.Generator,
                   path_from: tuple[np.ndarray, float] | None = None,
                   path_held: dict[str, np.ndarray] | None = None,
                   onward: tuple[tuple[np.ndarray, float], dict[str, np.ndarray]] | None = None
                   ) -> tuple[tuple[np.ndarray, float], float | None, tuple[np.ndarray, float] | None]:
        """A torso pose for the stance ``targets`` with the COM over ``support``, its hand load and
        the via torso of its path.

        Returns ``((neck, angle), t, via)``; ``t`` None when no sample is holdable by the support.
        Without ``path_from``, the best sample by the score the statics LP holds (``via`` None). With
        ``path_from`` (the torso the body is at), samples are taken by their path too
        (:meth:`path_in_range`, the limbs of ``path_held``, default ``targets``): first those whose
        straight path from there stays in range (``via`` None), then those joined to it by two straight
        paths through a via, one of the samples of the first kind (at most :data:`PATH_VIAS` of them,
        spread by their distance from ``path_from``), then, when neither is holdable, any (a path that
        breaks a range somewhere: the caller finds out). ``onward``: ``(torso, held)``, the next pose
        and the limbs held on the way there (a balance's reach pose and its support): among the
        samples of the first kind, those whose straight path on to it keeps ``held`` in range too are
        taken first (the reach from the balance is then one the body can follow).
        """
        o = self.options
        neck0, angle0 = np.asarray(current[0], dtype=float), float(current[1])
        x_star = self.support_x(support)
        upright = -0.5 * math.pi

        def score(neck: np.ndarray, angle: np.ndarray):
            q, root, ok = self.poser.pose(neck, angle, targets, free_relative, reach=o.reach_share,
                                          fold=o.fold_margin)
            com = self.poser.com(q, root)
            bends = []
            for e in targets:
                limb = self.poser.limbs[e]
                inner = self.poser.rooting.link_angles(q)[:, limb.links[1]] - \
                    self.poser.rooting.link_angles(q)[:, limb.links[0]]
                bends.append((np.abs(inner) - 0.9) ** 2)
            cost = ((com[:, 0] - x_star) / 0.03) ** 2 + 0.5 * np.sum(bends, axis=0)
            cost += (np.hypot(*(neck - neck0).T) / 0.15) ** 2 + ((angle - angle0) / 0.4) ** 2
            if o.range_margin:
                ok &= self.range_margin(q, targets) >= o.range_margin
            cost = np.where(ok, cost, np.inf)
            return cost, com

        if self.sampler == "gd":
            candidates = (neck0[None], np.array([angle0]))
        else:
            n = o.samples
            neck = neck0 + rng.uniform(-o.torso_box, o.torso_box, (n, 2))
            angle = upright + rng.uniform(-o.trunk_box, o.trunk_box, n)
            neck, angle = np.vstack([neck0[None], neck]), np.concatenate([[angle0], angle])
            if self.sampler == "csrs-gd":
                radius, turn = o.torso_box, o.trunk_box
                for _ in range(o.rounds):
                    cost, _ = score(neck, angle)
                    best = int(np.argmin(cost))
                    radius, turn = 0.5 * radius, 0.5 * turn
                    neck = np.vstack([neck[best][None], neck[best] + rng.uniform(-radius, radius, (n, 2))])
                    angle = np.concatenate([[angle[best]], angle[best] + rng.uniform(-turn, turn, n)])
            candidates = (neck, angle)
        cost, com = score(*candidates)
        order = np.argsort(cost, kind="stable")
        order = order[np.isfinite(cost[order])]
        if not len(order):
            return (neck0, angle0), None, None
        fallback = None
        if path_from is not None:
            held = targets if path_held is None else path_held
            nk, an = candidates
            direct = self.path_in_range(path_from, nk[order], an[order], held, free_relative)
            if onward is not None:
                both = direct & self.path_in_range(onward[0], nk[order], an[order], onward[1], free_relative)
                found = self._holdable(order[both][:o.check_best], candidates, com, support, holds)
                if both.any() and found[1] is not None and found[1] <= o.load_margin:
                    return (*found, None)
            found = self._holdable(order[direct][:o.check_best], candidates, com, support, holds)
            if found[1] is not None and found[1] <= o.load_margin:
                return (*found, None)
            fallback = found if direct.any() else None
            vias = order[direct]
            if len(vias):
                far = vias[np.argsort(-np.hypot(*(nk[vias] - path_from[0]).T), kind="stable")]
                vias = far[np.unique(np.linspace(0, len(far) - 1, min(len(far), PATH_VIAS)).astype(int))]
                joined = []
                for i in order[~direct][:PATH_CHUNK]:
                    through = self.path_in_range((nk[i], an[i]), nk[vias], an[vias], held, free_relative)
                    if through.any():
                        joined.append((i, int(vias[np.argmax(through)])))
                        pose, t = self._holdable(np.array([i]), candidates, com, support, holds)
                        if t is not None and t <= o.load_margin:
                            v = joined[-1][1]
                            return pose, t, (nk[v].copy(), float(an[v]))
                        if len(joined) >= o.check_best:
                            break
        found = self._holdable(order[:o.check_best], candidates, com, support, holds)
        if found[1] is not None and found[1] <= o.load_margin:
            return (*found, None)
        return (*(fallback or found), None)

    def _holdable(self, order: np.ndarray, candidates, com: np.ndarray, support: dict[str, np.ndarray],
                  holds: dict[str, np.ndarray]) -> tuple[tuple[np.ndarray, float], float | None]:
        """The first of ``order`` the statics LP holds within ``load_margin``, else the first."""
        first = None
        for i in order:
            pose = (candidates[0][i].copy(), float(candidates[1][i]))
            t = self.load(com[i], support, holds)
            if first is None:
                first = (pose, t)
            if t is not None and t <= self.options.load_margin:
                return pose, t
        return first if first is not None else ((candidates[0][0].copy(), float(candidates[1][0])), None)


def start_pose(planner: StancePlanner, route: Route, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``(q, root)`` of the route's start stance: ``csrs-gd`` over a wide torso box, the COM over
    the whole stance, every limb on its start hold (hands on the holds, feet on top of them)."""
    agent, poser = planner.agent, planner.poser
    holds = {e: np.array(route.holds[h], dtype=float) for e, h in route.start.items()}
    points = {e: effector_point(agent, e, p) for e, p in holds.items()}
    centre = np.mean(list(points.values()), axis=0)
    guess = (centre + np.array([0.0, 0.25]), -0.5 * math.pi)
    free = {e: np.array([0.0, 0.0]) for e in poser.limbs}
    wide = StancePlanner(agent, "csrs-gd", replace(planner.options, torso_box=0.5, trunk_box=0.8),
                         planner.grip_force, planner.grip_torque)
    (neck, angle), _ = wide.torso(guess, points, free_relative=free, support=points, holds=holds, rng=rng)
    q, root, ok = poser.pose(neck[None], np.array([angle]), points, free)
    if not ok[0]:
        raise field_error(PlannerError, route.source, "start", route.start,
                          "no pose of the figure holds every start hold")
    return q[0], root[0]

