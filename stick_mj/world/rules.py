"""The climbing rules, defined once for every path (kinematic planner, physics, plausibility, suite).

- **Reach** (grasp slack): an effector reaches a hold when ``|effector - hold| < SLACK``
  (strict); it then grabs it where it is (nothing snaps).
- **Side of the pivot**: while ``pivot`` holds, the first other effector (in the agent's
  order) reaches; :func:`pivot_side` is +1 when, in the canonical straight pose (every link
  along +x from the agent's root), it lies to the right of ``pivot``, else -1. For the
  presets the left hand is the root, so holding with it gives +1 (the original's Left).
- **Matching hands** (report 3.8): a goal on the wrong side of the pivot,
  ``side * (goal_x - pivot_x) < -threshold`` (threshold ``SLACK``), is reached by first
  sending the free hand to the pivot's own hold.
- **Fall**: the agent is off the wall when no grip is active, or a gripping hand is more
  than ``FALL_DISTANCE`` from where it grabbed (the grip gave way): its :func:`slip`,
  measured from the grab point, not the hold's centre (a hand grabs up to ``SLACK`` off
  it), on every path. A body off the wall when its climb ends falls on under physics until it is
  at rest (every ``|qvel|`` below ``REST_SPEED``, :func:`at_rest`) or its COM is below the floor, for
  at most ``FALL_TIME`` s, and the fall is counted once.
- **Divergence**: a simulation has diverged when its state is not finite, any speed
  ``|qvel|`` exceeds ``MAX_SPEED``, or MuJoCo has warned of a bad acceleration, velocity or
  position since the reset (:func:`divergence`), on every simulated path.
- **Joint limits**: an actual joint beyond its range by more than ``LIMIT_TOLERANCE`` is a
  violation (:func:`beyond_limits`).
- **Angles** of absolute joints are only defined modulo 2 pi: :func:`wrap` is the principal
  value in ``[-pi, pi)``, :func:`nearest_branch` the ``angle + 2 pi k`` nearest a reference.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from stick_mj.world.agents import Agent
from stick_mj.world.kinematics import Rooting

SLACK = 0.01
"""Reach tolerance, m: a hold is reached when ``|effector - hold| < SLACK``; also the
matching threshold (a goal within it of the pivot's x never makes the hands match)."""
FALL_DISTANCE = 0.05
"""A gripping hand farther than this from where it grabbed has lost its hold, m."""
REST_SPEED = 0.05
"""A fallen body whose every ``|qvel|`` is below this has come to rest, rad/s or m/s."""
FALL_TIME = 3.0
"""How long a fall is simulated on after the climb has ended, at most, s."""
TWO_PI = 2.0 * math.pi
MAX_SPEED = 1e3
"""Any ``|qvel|`` above this is divergence, rad/s or m/s."""
LIMIT_TOLERANCE = 0.02
"""An actual joint beyond its range by more than this is a joint-limit violation, rad."""
DIVERGENCE_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                                              mujoco.mjtWarning.mjWARN_BADQPOS))


def within(a: np.ndarray, b: np.ndarray, tolerance: float = SLACK) -> bool:
    """Whether the planar points ``a`` and ``b`` are closer than ``tolerance`` (strict)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return float(np.hypot(d[0], d[1])) < tolerance


def pivot_side(agent: Agent, pivot: str) -> int:
    """+1 when the effector that reaches while ``pivot`` holds lies right of it, else -1 (module docstring)."""
    canonical = Rooting(agent, agent.root)
    x = canonical.vertices(np.zeros(canonical.n), np.zeros(2))[:, 0]
    reacher = next((e for e in agent.effectors if e != pivot), None)
    if reacher is None:
        return 1
    return 1 if x[canonical.vertex_of[reacher]] >= x[canonical.vertex_of[pivot]] else -1


def wrong_side(side: int, goal_x: float, pivot_x: float, threshold: float = SLACK) -> bool:
    """Whether a goal at ``goal_x`` lies on the wrong side of the pivot: the hands match first."""
    return bool(side * (goal_x - pivot_x) < -threshold)


def slip(hands: np.ndarray, grabbed_at: np.ndarray) -> float:
    """How far the gripping hands have moved since they grabbed: the largest ``|hand -
    grabbed_at|`` over the rows of two ``(k, 2)`` (or flat ``(2 k,)``) arrays, the hands
    and the points where they grabbed, both in one frame (the wall's, or each hand's hold's:
    ``hand - hold`` and ``grabbed_at - hold``); 0 m when nothing is held."""
    return planar_slip((np.asarray(hands, dtype=float) - np.asarray(grabbed_at, dtype=float)).ravel().tolist())


def planar_slip(moves: list[float]) -> float:
    """:func:`slip` of the flat ``x, z`` list of ``hand - grabbed_at`` (Python floats, as a control
    step has them): the largest ``sqrt(dx^2 + dz^2)`` of its pairs, 0 for an empty list."""
    if len(moves) == 2:  # one grip, the usual case
        dx, dz = moves
        return math.sqrt(dx * dx + dz * dz)
    return math.sqrt(max((moves[k] * moves[k] + moves[k + 1] * moves[k + 1] for k in range(0, len(moves), 2)),
                         default=0.0))


def fallen(grips: int, slip: float, fall_distance: float = FALL_DISTANCE) -> bool:
    """Whether the agent is off the wall: ``grips`` active grips, ``slip`` the largest
    distance of a gripping hand from where it grabbed (m, :func:`slip`)."""
    return grips == 0 or slip > fall_distance


def at_rest(qvel: np.ndarray, speed: float = REST_SPEED) -> bool:
    """Whether every ``|qvel|`` is below ``speed``: a fallen body has come to rest."""
    return float(np.abs(qvel).max(initial=0.0)) < speed


def divergence(data: mujoco.MjData, max_speed: float = MAX_SPEED) -> str:
    """Why the simulation ``data`` has diverged, or "" when it has not (module docstring)."""
    speed = float(np.abs(data.qvel).max(initial=0.0))
    if not (math.isfinite(speed) and np.isfinite(data.qpos).all()):
        return "non-finite state"
    if speed > max_speed:
        return f"speed above {max_speed}"
    counts = data.warning.number  # (one array of the counters: an element each is a wrapper object)
    for w in DIVERGENCE_WARNINGS:
        if counts[w]:
            return f"MuJoCo warning {mujoco.mjtWarning(w).name}"
    return ""


def beyond_limits(values: np.ndarray, ranges: np.ndarray, tolerance: float = LIMIT_TOLERANCE) -> bool:
    """Whether any of ``values`` lies outside its ``(low, high)`` row of ``ranges`` by more than ``tolerance``."""
    return bool(((values < ranges[:, 0] - tolerance) | (values > ranges[:, 1] + tolerance)).any())


def wrap(x: np.ndarray | float) -> np.ndarray | float:
    """``x + 2 pi k`` in ``[-pi, pi)``: e.g. a small angle step taken across a 2 pi branch."""
    return np.remainder(x + math.pi, TWO_PI) - math.pi


def nearest_branch(angle: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``angle + 2 pi k`` nearest ``reference``, shifted by whole turns only (``angle`` itself
    when it is already on the nearest branch)."""
    return angle + TWO_PI * np.round((reference - angle) / TWO_PI)
