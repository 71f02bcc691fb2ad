"""The grip rule every model-predictive climber plays by (two effectors, :mod:`~stick_mj.climbers.mpc`;
a figure with feet, :mod:`~stick_mj.climbers.mpc_stance`).

A candidate plan whose rollout takes a held grip past ``(1 - limit_margin) F_max`` at any physics
step of its horizon is *infeasible*: it is not played, however cheap. The cheapest feasible
candidate is played; when none is, the body *backs off*: the candidate of the least peak load is
played (a *recovery*) and the climber replans at every tick until a candidate is feasible again,
and at once after any tick whose last physics step had a grip past that bound. Below the bound,
a grip's force past ``(1 - margin) F_max`` is a cost, squared at its peak (a grip breaks at its
worst moment). Figures: docs/mpc.md, "Within the limits by construction".
"""

from __future__ import annotations

import numpy as np

from stick_mj.infra.exceptions import PlannerError, field_error


def check_limit_margin(options) -> None:
    """``options.limit_margin`` (checked finite and >= 0 with the other fields) below 1, else a
    one-line :class:`PlannerError`."""
    if not options.limit_margin < 1:
        raise field_error(PlannerError, "mpc options", "limit_margin", options.limit_margin, "must be below 1")


def grip_terms(force: np.ndarray, f_max: float, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Of rollouts' held-grip forces ``force`` ``(samples, steps, grips)`` under the force limit
    ``f_max``: each rollout's penalty ``max relu(F - (1 - margin) F_max)^2 / F_max^2`` and its load,
    the peak force over ``F_max``."""
    over = np.maximum(force - (1.0 - margin) * f_max, 0.0) / f_max
    return (over ** 2).max(axis=(1, 2)), force.max(axis=(1, 2)) / f_max


def choose(cost: np.ndarray, load: np.ndarray, limit_margin: float) -> tuple[int, bool]:
    """The candidate to play and whether it is a recovery: the cheapest of those whose ``load`` is
    within ``1 - limit_margin``, else (none is) the least loaded."""
    feasible = load <= 1.0 - limit_margin
    if not feasible.any():
        return int(np.argmin(load)), True
    return int(np.argmin(np.where(feasible, cost, np.inf))), False


def near_limit(force: np.ndarray, f_max: float, limit_margin: float) -> bool:
    """Whether a grip's force at the body's last physics step (``force``, one per grip) is past
    ``1 - limit_margin`` of ``f_max``: replan at once."""
    return float(np.max(force, initial=0.0)) > (1.0 - limit_margin) * f_max
