"""A figure's route (``stick-mj plan-route`` for agents with feet, the humanoid): stances by A*.

A node is a stance with every limb on a hold (hold ids in ``agent.effectors`` order, and whether
the last move was a foot's); an edge moves one limb, its cost the move's length plus
``load_cost`` times the statics LP's hand-force share plus ``move_cost``; the goal is a hand on
the finish hold. :func:`~stick_mj.planning.graph_search.astar` orders its frontier by
``g + weight h``. An edge has a cheap test when a node's edges are listed (the step, the stance's
comfort, the limbs' spans: :func:`limb_spans`) and an expensive one only when the search takes it
(the stance planner's balance and reach poses, held within ``load_margin`` by the statics LP, and a
reach path that flips no limb). The heuristic is admissible: per hand, its distance to the finish
and every other limb's distance beyond its tree-path span from that hand, in moves of ``max_move``
at ``move_cost`` each; the least over the hands. A finish no chain of hand moves joins to the start
is refused before any search (:func:`hand_chain_gap`). The tests, the heuristic, the bounds and
the figures: docs/humanoid.md, "Route planning".
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from stick_mj.infra.exceptions import PlannerError, RouteError, field_error
from stick_mj.planning.graph_search import (
    NoRoute,
    PlanOptions,
    Progress,
    RoutePlan,
    already_there,
    astar,
    bounded,
    finish_hold,
    start_of,
)
from stick_mj.planning.stance_planner import StanceOptions, StancePlanner
from stick_mj.simulation.scene import effector_point
from stick_mj.world.agents import Agent
from stick_mj.world.grips import GripLimits, default_limits
from stick_mj.world.routes import Route
from stick_mj.world.rules import wrap
from stick_mj.world.stances import StancePoser

PATH_SAMPLES = 24
PATH_STEP = 0.5
"""A planned move's reach path is sampled at 24 poses; a joint turning more than 0.5 rad between
two of them is a limb flipping to its other side (the climber refuses such a path)."""


def reach_path_ok(poser: StancePoser, torso0: tuple[np.ndarray, float], torso1: tuple[np.ndarray, float], *,
                  support: dict[str, np.ndarray], e: str, start: np.ndarray, goal: np.ndarray, lift: float) -> bool:
    """Whether the climber's reach path can be followed: the torso from ``torso0`` (the balance
    pose) to ``torso1`` (the reach pose) in a straight line, ``e`` along its waypoints (a foot up
    ``lift``, over and down; a hand straight), sampled at :data:`PATH_SAMPLES` poses ``u = k / 23``.
    Every pose must keep each ``support`` limb on its point within its joint ranges and angle
    limits (a held limb out of range stops the body there and the servos squeeze it between its
    holds), and no joint may turn more than :data:`PATH_STEP` between two samples (a limb flipping
    to its other elbow or knee side). The moving limb's own range is not asked: it closes no chain."""
    feet = poser.agent.feet
    up = np.array([0.0, lift])
    way = np.array([start, start + up, goal + up, goal] if e in feet else [start, goal], dtype=float)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(way, axis=0).T))])
    u = np.linspace(0.0, 1.0, PATH_SAMPLES)
    along = u * cum[-1]
    held = {k: np.broadcast_to(p, (len(u), 2)) for k, p in support.items()}
    targets = {**held, e: np.stack([np.interp(along, cum, way[:, k]) for k in range(2)], axis=-1)}
    n0, n1 = np.asarray(torso0[0], dtype=float), np.asarray(torso1[0], dtype=float)
    neck = n0 + u[:, None] * (n1 - n0)
    angle = float(torso0[1]) + u * (float(torso1[1]) - float(torso0[1]))
    q, _, _ = poser.pose(neck, angle, targets, {})
    _, _, ok = poser.pose(neck, angle, held, {e: np.zeros(2)})
    return bool(ok.all()) and float(np.abs(wrap(np.diff(q, axis=0))).max()) <= PATH_STEP


def hand_chain_gap(pos: dict[str, np.ndarray], starts: Iterable[str], end: str, hop: float) -> tuple[str, float] | None:
    """None when a chain of holds at most ``hop`` apart joins ``end`` to one of ``starts``; else
    the hold of that chain nearest ``end`` and its distance (a hand moves hold to hold)."""
    names = list(pos)
    xy = np.array([pos[n] for n in names], dtype=float)
    index = {n: i for i, n in enumerate(names)}
    seen = np.zeros(len(names), dtype=bool)
    todo = [index[s] for s in starts]
    seen[todo] = True
    while todo:
        i = todo.pop()
        near = np.flatnonzero(~seen & (np.hypot(*(xy - xy[i]).T) <= hop + 1e-12))
        seen[near] = True
        todo.extend(near.tolist())
    if seen[index[end]]:
        return None
    gaps = np.where(seen, np.hypot(*(xy - xy[index[end]]).T), np.inf)
    k = int(np.argmin(gaps))
    return names[k], float(gaps[k])



def limb_spans(agent: Agent) -> dict[tuple[str, str], float]:
    """For every pair of effectors the length of the tree path between them: the farthest
    apart any pose can put them, m."""
    links: dict[str, list[tuple[str, float]]] = {n: [] for n in agent.nodes}
    for c in agent.chains:
        links[c.start].append((c.end, sum(c.lengths)))
        links[c.end].append((c.start, sum(c.lengths)))
    out = {}
    for a in agent.effectors:
        far, todo = {a: 0.0}, [a]
        while todo:
            n = todo.pop()
            for m, length in links[n]:
                if m not in far:
                    far[m] = far[n] + length
                    todo.append(m)
        out.update({(a, b): far[b] for b in agent.effectors})
    return out



def plan_stances(agent: Agent, wall: Route, finish: str | None = None, start: dict[str, str] | None = None, *,
                 options: PlanOptions | None = None, limits: GripLimits | None = None, seed: int = 0,
                 progress: Progress | None = None) -> RoutePlan:
    """A figure's route (``start`` + ``stances``) from the start stance to a hand on ``finish``, its
    hands' loads within the grip ``limits`` (default the agent's ``hand`` grip)."""
    options = options or PlanOptions()
    if not agent.feet:
        raise field_error(PlannerError, agent.name, "feet", agent.feet, "plans stances for a figure with feet")
    end = finish_hold(wall, finish)
    stance = start_of(agent, wall, start)
    effectors, hands, feet = agent.effectors, agent.hands, agent.feet
    if set(stance) != set(effectors):
        raise field_error(RouteError, "--start-stance" if start is not None else wall.source, "start", stance,
                          f"a stance plan starts with every limb on a hold ({', '.join(effectors)})")
    if end in (stance[k] for k in hands):
        raise already_there(wall, end)
    pos = {h: np.array(p, dtype=float) for h, p in wall.holds.items()}
    gap = hand_chain_gap(pos, [stance[k] for k in hands], end, options.max_move)
    if gap is not None:
        raise NoRoute(f"{wall.source}: no stance sequence to {end}: no chain of holds at most "
                      f"{options.max_move:g} m apart (a hand's moves) joins it to the start's hands; the nearest "
                      f"such hold is {gap[0]}, {gap[1]:.3f} m short")
    limits = limits or default_limits(agent)
    planner = StancePlanner(agent, "nprs-gd", StanceOptions(samples=options.samples, torso_box=0.35, check_best=4,
                                                            load_margin=options.load_margin,
                                                            reach_share=options.reach_share_limb,
                                                            fold_margin=options.fold_margin),
                            limits.force, limits.torque)
    spans = limb_spans(agent)
    rng = np.random.default_rng(seed)
    upright = -0.5 * math.pi
    mc, step = options.move_cost, options.max_move

    def point(e: str, h: str) -> np.ndarray:
        return effector_point(agent, e, pos[h])

    def travel(d: float) -> float:
        return d + mc * math.ceil(d / step - 1e-9) if d > 0 else 0.0

    # effector points as floats: the search's cheap geometry is scalar (numpy's per-call cost was
    # most of an expansion)
    xz = {(e, h): tuple(float(c) for c in point(e, h)) for e in effectors for h in pos}
    fx, fz = (float(c) for c in pos[end])
    foot_offset = float(point(feet[0], end)[1] - pos[end][1])  # rise and spread compare holds, not points

    def heuristic(state) -> float:
        to_end = {e: math.hypot(xz[e, h][0] - fx, xz[e, h][1] - fz) for e, h in zip(effectors, state, strict=True)}
        return min(travel(to_end[k]) + sum(travel(max(0.0, to_end[j] - spans[(j, k)])) for j in effectors if j != k)
                   for k in hands)

    def pose_load(guess, targets: dict, support: dict, holds: dict, path_held: dict | None = None):
        """The global phase's pose and load (None beyond the margin); with ``path_held``, chosen by
        its path from ``guess`` too (the reach pose from the balance pose)."""
        torso, t = planner.torso(guess, targets, free_relative={}, support=support, holds=holds, rng=rng,
                                 path_from=None if path_held is None else guess, path_held=path_held)
        return torso, (None if t is None or t > options.load_margin else t)

    balance_cache: dict = {}

    def balance(state, e: str):
        """The old stance's pose with the COM over the limbs but ``e``: (torso, load) or (None, None)."""
        if (state, e) not in balance_cache:
            held = dict(zip(effectors, state, strict=True))
            pts = {k: point(k, v) for k, v in held.items()}
            support = {k: p for k, p in pts.items() if k != e}
            centre = np.mean(list(pts.values()), axis=0)
            guess = (np.array([centre[0], max(pos[held[k]][1] for k in hands if k != e) - 0.1]), upright)
            balance_cache[(state, e)] = pose_load(guess, pts, support, {k: pos[v] for k, v in held.items()})
        return balance_cache[(state, e)]

    edge_load: dict = {}

    def check(state, nxt) -> float | None:
        (i,) = [i for i in range(len(state)) if state[i] != nxt[i]]
        e = effectors[i]
        torso, t_old = balance(state, e)
        if t_old is None:
            return None
        held = dict(zip(effectors, nxt, strict=True))
        pts = {k: point(k, v) for k, v in held.items()}
        support = {k: p for k, p in pts.items() if k != e}
        reach, t_new = pose_load(torso, pts, support, {k: pos[v] for k, v in held.items()}, path_held=support)
        if t_new is None or not reach_path_ok(planner.poser, torso, reach, support=support, e=e,
                                              start=point(e, state[i]), goal=pts[e], lift=planner.options.lift):
            return None
        t = max(t_old, t_new)
        edge_load[(state, nxt)] = t
        length = float(np.hypot(*(pos[nxt[i]] - pos[state[i]])))
        return length + options.load_cost * t + mc

    near = {h: [(k, float(np.hypot(*(pos[k] - p)))) for k in pos if k != h and np.hypot(*(pos[k] - p)) <= step]
            for h, p in pos.items()}

    def shape_ok(held: dict[str, str]) -> bool:
        """The climber's comfortable stance (:class:`PlanOptions` ``rise``, ``spread``)."""
        if len(set(held.values())) < len(held):
            return False
        rise = [xz[k, held[k]][1] - xz[f, held[f]][1] + foot_offset for k in hands for f in feet]
        if min(rise) < options.rise[0] or max(rise) > options.rise[1]:
            return False
        return all(options.spread[0] <= xz[b, held[b]][0] - xz[a, held[a]][0] <= options.spread[1]
                   for a, b in (hands, feet))

    def successors(node):
        state, after_foot = node
        held = dict(zip(effectors, state, strict=True))
        for i, e in enumerate(effectors):
            if e in feet and after_foot and options.alternate_feet:
                continue
            for h, length in near[held[e]]:
                if not shape_ok({**held, e: h}):
                    continue
                p = xz[e, h]
                if any(math.hypot(p[0] - xz[j, held[j]][0], p[1] - xz[j, held[j]][1]) > spans[(e, j)]
                       for j in effectors if j != e):
                    continue
                yield (state[:i] + (h,) + state[i + 1:], e in feet), length + mc

    first = (tuple(stance[e] for e in effectors), False)
    start_pts = {e: point(e, h) for e, h in stance.items()}
    centre = np.mean(list(start_pts.values()), axis=0)
    wide = StancePlanner(agent, "csrs-gd", replace(planner.options, samples=2000, torso_box=0.5, trunk_box=0.8,
                                                   check_best=12), limits.force, limits.torque)
    _, start_load = wide.torso((centre + np.array([0.0, 0.25]), upright), start_pts, free_relative={},
                               support=start_pts, holds={e: pos[h] for e, h in stance.items()}, rng=rng)
    if start_load is None or start_load > options.load_margin:
        share = "cannot" if start_load is None else f"needs {start_load:.2f} of grip_force to"
        raise NoRoute(f"{wall.source}: the start stance {', '.join(f'{k}={v}' for k, v in stance.items())} "
                      f"{share} hold the body (the plan allows {options.load_margin:g})")

    def describe(state) -> str:
        held = dict(zip(effectors, state, strict=True))
        short = min(float(np.hypot(*(pos[end] - pos[held[k]]))) for k in hands)
        return f"furthest stance {', '.join(f'{k}={v}' for k, v in held.items())}, its nearest hand {short:.3f} m short"

    path, closest, stats = bounded(wall, options, lambda n: describe(n[0]), lambda: astar(
        first, lambda n: end in (h for e, h in zip(effectors, n[0], strict=True) if e in hands), successors,
        lambda n: heuristic(n[0]), check=lambda a, b: check(a[0], b[0]), weight=options.weight,
        max_expansions=options.max_expansions, max_tests=options.max_tests, max_seconds=options.max_seconds,
        progress=progress))
    if path is None:
        raise NoRoute(f"{wall.source}: no stance sequence to {end}: {describe(closest[0])}")
    path = [n[0] for n in path]
    stances = tuple(dict(zip(effectors, s, strict=True)) for s in path[1:])
    sequence = tuple(b[i] for a, b in zip(path, path[1:], strict=False) for i in range(len(b)) if a[i] != b[i])
    route = Route(f"{wall.name}_planned", dict(wall.holds), dict(stance), sequence, source=wall.source,
                  stances=stances)
    return RoutePlan(route, tuple(edge_load[(a, b)] for a, b in zip(path, path[1:], strict=False)), start_load, stats)

