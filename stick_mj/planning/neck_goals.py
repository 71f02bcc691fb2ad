"""Neck-goal sources: where the tip of a tree agent's holding chain (the two-arm neck) goes.

A :data:`NeckGoal` maps ``(pivot, hand goal, side)`` to a neck goal; the route follower and
the suite's scripted policy ask one for every new hand goal.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from stick_mj.world.agents import Agent

NeckGoal = Callable[[np.ndarray, np.ndarray, int], np.ndarray]
"""``(pivot (..., 2), hand goal (..., 2), side) -> neck goal (..., 2)``: where the tip of the
holding chain should go for a tree agent (the CEM policy plugs in here)."""


def offset_neck_goal(radius: float) -> NeckGoal:
    """The fixed-offset heuristic: the neck ``radius`` from both the pivot and the hand goal,
    below the line between them (the apex of an isosceles triangle hanging under it); on the
    line when they are more than ``2 radius`` apart."""

    def neck_goal(pivot: np.ndarray, hand_goal: np.ndarray, side: int) -> np.ndarray:
        pivot, hand_goal = np.asarray(pivot, dtype=float), np.asarray(hand_goal, dtype=float)
        d = hand_goal - pivot
        half = 0.5 * np.hypot(d[..., 0], d[..., 1])
        h = np.sqrt(np.maximum(radius * radius - half * half, 0.0))
        normal = np.stack([d[..., 1], -d[..., 0]], axis=-1)
        normal = np.where(normal[..., 1:2] > 0, -normal, normal)  # the perpendicular pointing down
        length = np.hypot(normal[..., 0], normal[..., 1])[..., None]
        # a hand goal at (or near) the pivot, as when matching hands: hang the neck straight down
        down = np.where(length > 0.25 * radius, normal / np.maximum(length, 1e-12), np.array([0.0, -1.0]))
        return pivot + 0.5 * d + h[..., None] * down

    return neck_goal


def default_neck_goal(agent: Agent) -> NeckGoal:
    """:func:`offset_neck_goal` at 3/4 of the shorter arm's reach."""
    return offset_neck_goal(0.75 * min(sum(c.lengths) for c in agent.chains))


MATCHING_DISTANCE = 0.05
"""A hand goal this close to the pivot is a matching move (the pivot is within the 0.01 m
slack of the hold the free hand is sent to, plus drift), m."""


def cem_neck_goal(agent: Agent) -> NeckGoal:
    """The CEM policy's neck goal (the shipped networks), but the heuristic for matching moves.

    The networks were trained on hand goals spread over a region around the pivot (report
    3.9); a matching move sends the hand to the pivot's own hold, where the prediction is
    arbitrary and the climb stalls (both backends, standard route, seed 0: stuck matching at
    ``left6``). There the heuristic hangs the neck straight down (:func:`default_neck_goal`).
    """
    from stick_mj.planning.neck_policy import neck_goal_source  # imports torch: only when needed

    policy = neck_goal_source(agent=agent)
    heuristic = default_neck_goal(agent)

    def neck_goal(pivot: np.ndarray, hand_goal: np.ndarray, side: int) -> np.ndarray:
        d = np.asarray(hand_goal, dtype=float) - np.asarray(pivot, dtype=float)
        matching = float(np.hypot(d[..., 0], d[..., 1]).max()) < MATCHING_DISTANCE
        return heuristic(pivot, hand_goal, side) if matching else policy(pivot, hand_goal, side)

    return neck_goal
