"""Stances of a figure on several holds: its closed-chain kinematics, support, and statics.

A **stance** is which effector is on which hold (``{effector: hold}``; effectors left out
are free). For a figure made of a one-link torso between two junctions (the humanoid's
neck and hip) and 2R limbs ending at the effectors, a stance's pose is fixed by the
torso's pose ``(neck x, neck z, trunk angle)``: every held limb is a 2R chain from its
junction to its hold, solved in closed form (the elbow or knee on the side its range
allows), so held effectors are exactly on their holds whatever the torso does. Free limbs
keep their angles relative to the trunk. :class:`StancePoser` does that for a batch of
torso poses at once (numpy), gives the canonical rooting's ``q`` (:mod:`stick_mj.world.kinematics`)
and the COM, and tells which poses respect every joint range and angle limit.

For a 2R limb from base ``b`` with links ``l1, l2`` to a target ``t`` at distance
``d = |t - b|`` (``|l1 - l2| <= d <= l1 + l2``): the first link leaves ``b`` at
``atan2(t - b) -+ acos((l1^2 + d^2 - l2^2) / (2 l1 d))``, one sign per elbow side.

**Statics** (:func:`static_load`): whether the held effectors can hold the body still at a
COM ``c``, and with how much of the grips' force. Unknowns: per held hand a force ``f`` with
``|f| <= t F`` (an inscribed octagon, so conservative) and a moment ``|m| <= T``; per foot a
contact force ``f = f_n n + f_t n^perp`` with ``f_n >= 0``, ``|f_t| <= mu f_n`` (``n`` from
the hold's centre to the foot: feet push and rub, never pull). Equilibrium of the whole
body: ``sum f = (0, W)`` and ``sum (p_i - c) x f_i + sum m = 0`` (joint torques are
internal). The linear programme minimises ``t``: the largest share of ``grip_force`` any
hand needs, None when no forces hold the body.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.world.agents import Agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import Route, stance_change

Stance = dict[str, str]


def route_stances(route: Route) -> list[Stance]:
    """The start stance followed by the route's stances."""
    return [dict(route.start), *(dict(s) for s in route.stances)]


@dataclass(frozen=True)
class StanceMove:
    """One limb's move between two stances: ``effector`` from ``source`` to ``target`` (None: free)."""

    effector: str
    source: str | None
    target: str | None


def stance_moves(stances: list[Stance]) -> list[StanceMove]:
    """The one-limb moves between consecutive stances (validated by :mod:`stick_mj.world.routes`)."""
    out = []
    for before, after in zip(stances, stances[1:], strict=False):
        (effector,) = stance_change(before, after)
        out.append(StanceMove(effector, before.get(effector), after.get(effector)))
    return out


def max_simultaneous_holds(stances: list[Stance]) -> int:
    """The most holds held at once over the stances."""
    return max((len(s) for s in stances), default=0)


def hands_only_route(route: Route, agent_hands: tuple[str, str] = ("left_hand", "right_hand")) -> Route:
    """The same wall for a two-effector climber: its start on the first hand's start hold and
    the hands' targets of the stances in order as the sequence (the two_arm comparison)."""
    first, second = agent_hands
    stances = route_stances(route)
    if first not in stances[0]:
        raise field_error(PlannerError, route.source, f"start.{first}", None, "the hands-only route needs it held")
    sequence = [stances[0][second]] if second in stances[0] else []
    sequence += [m.target for m in stance_moves(stances) if m.effector in agent_hands and m.target is not None]
    return Route(f"{route.name}_hands", dict(route.holds), {first: stances[0][first]}, tuple(sequence),
                 source=route.source)


# --- the poser ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Limb:
    effector: str
    base: str  # the junction node it hangs from
    links: tuple[int, int]  # canonical link indices, base first
    lengths: tuple[float, float]
    reversed: tuple[bool, bool]  # whether each link's canonical direction points towards the base
    interior: tuple[float, float]  # range of the canonical relative angle between the two links
    interior_sign: float  # q_interior = sign * (theta[links[1]] - theta[links[0]]) in canonical order
    limit: tuple[float, float, float] | None  # (sign, lo, hi): sign * (theta_base_link - theta_torso) in range


class StancePoser:
    """Closed-form poses of a torso-and-2R-limbs figure on a stance (module docstring)."""

    def __init__(self, agent: Agent):
        self.agent = agent
        self.rooting = Rooting(agent, agent.root)
        r = self.rooting
        junctions = [n for n in agent.nodes if n not in agent.effectors]
        torso = [i for i, c in enumerate(agent.chains) if c.start in junctions and c.end in junctions]
        if len(torso) != 1 or agent.chains[torso[0]].n != 1:
            raise field_error(PlannerError, agent.name, "chains", [c.name for c in agent.chains],
                              "stances need a figure of a one-link torso between two junctions and 2R limbs "
                              "(the humanoid preset is the four-limb figure that climbs them)")
        offsets = np.cumsum([0] + [c.n for c in agent.chains])
        tc = agent.chains[torso[0]]
        self.top, self.bottom = tc.start, tc.end
        self.torso_link = int(offsets[torso[0]])
        self.torso_length = tc.lengths[0]
        limbs = {}
        for i, c in enumerate(agent.chains):
            if i == torso[0]:
                continue
            effector = c.start if c.start in agent.effectors else c.end
            base = c.end if effector == c.start else c.start
            if c.n != 2 or base not in junctions:
                raise field_error(PlannerError, agent.name, f"chains[{i}]", c.name,
                                  "stances need 2R limbs from the torso's ends to the effectors")
            canonical = [int(offsets[i]), int(offsets[i]) + 1]
            towards_base = effector == c.start
            links = tuple(canonical[::-1]) if towards_base else tuple(canonical)
            lengths = (c.lengths[1], c.lengths[0]) if towards_base else (c.lengths[0], c.lengths[1])
            limit = None
            for a in agent.angle_limits:
                ends = {a.a, a.b}
                if (tc.name, 0) in ends and (c.name, 1 if towards_base else 0) in ends:
                    sign = 1.0 if a.b == (c.name, 1 if towards_base else 0) else -1.0
                    limit = (sign, a.lo, a.hi)
            limbs[effector] = _Limb(effector, base, links, lengths, (towards_base, towards_base), c.ranges[1],
                                    -1.0 if towards_base else 1.0, limit)
        self.limbs = limbs
        self.masses = r.masses
        self.total_mass = r.total_mass

    # vertices of a batch: dict node -> (B, 2), link angles theta (B, n) in the canonical rooting
    def pose(self, neck: np.ndarray, angle: np.ndarray, targets: dict[str, np.ndarray],
             free_relative: dict[str, np.ndarray], *, reach: float = 1.0, fold: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q (B, n), root position (B, 2), ok (B,))`` of torso poses ``neck (B, 2)``, ``angle (B,)``.

        ``targets``: held effectors' points ``(2,)``; ``free_relative``: for each free limb its
        two link angles relative to the trunk ``(2,)`` (canonical directions). ``ok`` is False
        where a held limb cannot reach (or reaches further than ``reach`` of its length, or a held
        arm folds to within ``fold`` rad of its most folded) or a range or angle limit is broken.
        """
        neck = np.atleast_2d(np.asarray(neck, dtype=float))
        angle = np.atleast_1d(np.asarray(angle, dtype=float))
        b = len(angle)
        theta = np.zeros((b, self.rooting.n))
        theta[:, self.torso_link] = angle
        hip = neck + self.torso_length * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        base_of = {self.top: neck, self.bottom: hip}
        ok = np.ones(b, dtype=bool)
        for e, limb in self.limbs.items():
            base = base_of[limb.base]
            l1, l2 = limb.lengths
            if e in targets:
                t = np.asarray(targets[e], dtype=float) - base
                d = np.hypot(t[:, 0], t[:, 1])
                ok &= (d <= min(reach * (l1 + l2), l1 + l2 - 1e-6)) & (d >= abs(l1 - l2) + 1e-6)
                dc = np.clip(d, abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
                alpha = np.arccos(np.clip((l1 * l1 + dc * dc - l2 * l2) / (2 * l1 * dc), -1, 1))
                direction = np.arctan2(t[:, 1], t[:, 0])
                sides = []
                for side in (1.0, -1.0):  # the elbow side whose interior angle is in range (one per sign)
                    a1 = direction + side * alpha
                    elbow = base + l1 * np.stack([np.cos(a1), np.sin(a1)], axis=-1)
                    a2 = np.arctan2(base[:, 1] + t[:, 1] - elbow[:, 1], base[:, 0] + t[:, 0] - elbow[:, 0])
                    sides.append(self._limb_angles(limb, angle, a1, a2))
                pick = sides[1][3] & ~sides[0][3]
                th1, th2, good = (np.where(pick, sides[1][k], sides[0][k]) for k in range(3))
                ok &= good
                if fold and e not in self.agent.feet:  # the elbow kept fold rad short of its most folded
                    bend = np.abs(np.remainder(th2 - th1 + math.pi, 2 * math.pi) - math.pi)
                    ok &= bend <= max(abs(limb.interior[0]), abs(limb.interior[1])) - fold
            else:
                rel = free_relative[e]
                th1, th2 = angle + rel[0], angle + rel[1]
            theta[:, limb.links[0]] = th1
            theta[:, limb.links[1]] = th2
        q = theta.copy()
        for oc in self.rooting.chains:
            s = oc.dofs
            q[:, s.start + 1:s.stop] = theta[:, s.start + 1:s.stop] - theta[:, s.start:s.stop - 1]
        root_limb = self.limbs[self.agent.root]
        root = targets[self.agent.root] if self.agent.root in targets else None
        if root is None:
            base = base_of[root_limb.base]
            root = self._tip(base, theta, root_limb)
        root = np.broadcast_to(np.asarray(root, dtype=float), (b, 2)).copy()
        return q, root, ok

    def _tip(self, base: np.ndarray, theta: np.ndarray, limb: _Limb) -> np.ndarray:
        point = base.copy()
        for link, length, rev in zip(limb.links, limb.lengths, limb.reversed, strict=True):
            a = theta[:, link] + (math.pi if rev else 0.0)
            point = point + length * np.stack([np.cos(a), np.sin(a)], axis=-1)
        return point

    @staticmethod
    def _limb_angles(limb: _Limb, torso: np.ndarray, a1: np.ndarray, a2: np.ndarray):
        """Canonical link angles of a limb from its base-outward directions ``a1, a2``, on the
        branch the angle limit asks for; whether every range holds, and the interior one."""
        rev = math.pi if limb.reversed[0] else 0.0
        raw1, raw2 = a1 + rev, a2 + rev
        good = np.ones(len(torso), dtype=bool)
        rel = np.remainder(raw1 - torso + math.pi, 2 * math.pi) - math.pi
        if limb.limit is not None:
            sign, lo, hi = limb.limit
            value = sign * rel
            mid = 0.5 * (lo + hi)
            value = value + 2 * math.pi * np.round((mid - value) / (2 * math.pi))
            good &= (value >= lo) & (value <= hi)
            rel = sign * value
        th1 = torso + rel
        inner = np.remainder(raw2 - raw1 + math.pi, 2 * math.pi) - math.pi
        th2 = th1 + inner
        lo, hi = limb.interior
        q_int = limb.interior_sign * inner
        side_ok = (q_int >= lo) & (q_int <= hi)
        return th1, th2, good & side_ok, side_ok

    def com(self, q: np.ndarray, root: np.ndarray) -> np.ndarray:
        """Whole-body COM ``(B, 2)`` (the rooting's, hands included)."""
        return self.rooting.com(q, root)

    def point(self, q: np.ndarray, root: np.ndarray, node: str) -> np.ndarray:
        return self.rooting.point(q, root, self.rooting.vertex_of[node])

    def torso_of(self, q: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, float]:
        """The torso pose ``(neck (2,), trunk angle)`` of one pose."""
        return self.point(q, root, self.top), float(self.rooting.link_angles(q)[self.torso_link])

    def free_relative(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Every limb's link angles relative to the trunk, for keeping free limbs as they are."""
        theta = self.rooting.link_angles(q)
        return {e: theta[list(limb.links)] - theta[self.torso_link] for e, limb in self.limbs.items()}


# --- statics ----------------------------------------------------------------------------------


def static_load(com: np.ndarray, weight: float, *, hands: dict[str, np.ndarray], feet: dict[str, tuple[np.ndarray,
                np.ndarray]], grip_force: float, grip_torque: float, friction: float) -> float | None:
    """The least largest hand-force share ``t`` that holds the body at ``com`` (module docstring).

    ``hands``: grip points; ``feet``: ``(contact point, unit normal)``. None: not holdable.
    """
    solved = static_forces(com, weight, hands=hands, feet=feet, grip_force=grip_force, grip_torque=grip_torque,
                           friction=friction)
    return None if solved is None else solved[0]


def static_forces(com: np.ndarray, weight: float, *, hands: dict[str, np.ndarray], feet: dict[str, tuple[np.ndarray,
                  np.ndarray]], grip_force: float, grip_torque: float, friction: float
                  ) -> tuple[float, dict[str, np.ndarray]] | None:
    """:func:`static_load`'s ``t`` and the forces ``(fx, fz)`` the holds put on the body, per effector."""
    hand_points = list(hands.values())
    foot_items = list(feet.values())
    nh, nf = len(hand_points), len(foot_items)
    # variables: per hand fx, fz, m; per foot fn, ft, a >= |ft|; then t; then per hand bx >= |fx|,
    # bz >= |fz|. Minimising t first and the feet's tangential and the hands' forces second keeps
    # the feet's forces inside their cones, not on the edge, and leaves no squeeze: without the
    # hands' term every split of an internal force between hands and feet under the same t was
    # optimal, and the solver's pick (which changed with the solver) went into the feed-forward
    tcol = 3 * nh + 3 * nf
    nv = tcol + 1 + 2 * nh
    c = np.zeros(nv)
    c[tcol] = 1.0
    c[tcol + 1:] = 0.005 / weight
    for k in range(nf):
        c[3 * nh + 3 * k + 2] = 0.05 / weight
    a_eq = np.zeros((3, nv))
    b_eq = np.array([0.0, weight, 0.0])
    bounds: list[tuple[float, float]] = []
    for k, p in enumerate(hand_points):
        r = np.asarray(p, dtype=float) - com
        a_eq[0, 3 * k] = 1.0
        a_eq[1, 3 * k + 1] = 1.0
        a_eq[2, 3 * k] = -r[1]
        a_eq[2, 3 * k + 1] = r[0]
        a_eq[2, 3 * k + 2] = 1.0
        bounds += [(-math.inf, math.inf), (-math.inf, math.inf), (-grip_torque, grip_torque)]
    for k, (p, n) in enumerate(foot_items):
        j = 3 * nh + 3 * k
        r = np.asarray(p, dtype=float) - com
        n = np.asarray(n, dtype=float)
        tangent = np.array([-n[1], n[0]])
        for col, u in ((j, n), (j + 1, tangent)):
            a_eq[0, col] = u[0]
            a_eq[1, col] = u[1]
            a_eq[2, col] = r[0] * u[1] - r[1] * u[0]
        bounds += [(0.0, math.inf), (-math.inf, math.inf), (0.0, math.inf)]
    bounds.append((0.0, math.inf))
    bounds += [(0.0, math.inf)] * (2 * nh)
    rows, rhs = [], []
    for k in range(nh):
        for axis in range(2):
            for sign in (1.0, -1.0):
                row = np.zeros(nv)
                row[3 * k + axis] = sign
                row[tcol + 1 + 2 * k + axis] = -1.0
                rows.append(row)
                rhs.append(0.0)
    shrink = grip_force * math.cos(math.pi / 8)
    for k in range(nh):
        for i in range(8):
            row = np.zeros(nv)
            row[3 * k] = math.cos(i * math.pi / 4)
            row[3 * k + 1] = math.sin(i * math.pi / 4)
            row[tcol] = -shrink
            rows.append(row)
            rhs.append(0.0)
    for k in range(nf):
        j = 3 * nh + 3 * k
        for sign in (1.0, -1.0):
            row = np.zeros(nv)
            row[j + 1] = sign
            row[j] = -friction
            rows.append(row)
            rhs.append(0.0)
            row = np.zeros(nv)
            row[j + 1] = sign
            row[j + 2] = -1.0
            rows.append(row)
            rhs.append(0.0)
    x = _solve_lp(c, np.vstack([np.array(rows).reshape(-1, nv), a_eq]),
                  np.concatenate([np.full(len(rhs), -math.inf), b_eq]), np.concatenate([rhs, b_eq]),
                  np.array(bounds))
    if x is None:
        return None
    forces = {e: np.array([x[3 * k], x[3 * k + 1]]) for k, e in enumerate(hands)}
    for k, (e, (_, n)) in enumerate(feet.items()):
        j = 3 * nh + 3 * k
        n = np.asarray(n, dtype=float)
        forces[e] = x[j] * n + x[j + 1] * np.array([-n[1], n[0]])
    return float(x[tcol]), forces


@functools.cache
def _highs(pid: int):
    """The HiGHS solver of process ``pid``, made once and reused by every solve of that process:
    scipy's ``linprog`` spent three quarters of each of these small solves checking its
    arguments, and a solver per solve pays HiGHS's set-up again. Keyed by the process id because
    a forked worker inherits this cache: it must make its own solver, not drive its parent's."""
    import highspy

    solver = highspy.Highs()
    solver.setOptionValue("output_flag", False)
    return solver


def _solve_lp(cost: np.ndarray, a: np.ndarray, row_lo: np.ndarray, row_hi: np.ndarray, bounds: np.ndarray
              ) -> np.ndarray | None:
    """``min cost x`` subject to ``row_lo <= a x <= row_hi`` and ``bounds[:, 0] <= x <= bounds[:, 1]``
    by HiGHS (the process's solver, :func:`_highs`); None unless optimal."""
    import os

    import highspy

    solver = _highs(os.getpid())
    inf = highspy.kHighsInf
    nz = a.T != 0
    _, rows = np.nonzero(nz)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = a.shape[1], a.shape[0]
    lp.col_cost_ = cost
    lp.col_lower_, lp.col_upper_ = np.clip(bounds[:, 0], -inf, inf), np.clip(bounds[:, 1], -inf, inf)
    lp.row_lower_, lp.row_upper_ = np.clip(row_lo, -inf, inf), np.clip(row_hi, -inf, inf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.concatenate([[0], np.cumsum(nz.sum(axis=1))]).astype(np.int32)
    lp.a_matrix_.index_ = rows.astype(np.int32)
    lp.a_matrix_.value_ = a.T[nz]
    solver.passModel(lp)
    solver.run()
    if solver.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.array(solver.getSolution().col_value)
