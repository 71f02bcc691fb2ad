"""How a hand holds a hold: grip kinds, their limits, and the loads a grip transmits.

Three kinds (``SceneOptions.grip``):

- ``weld``: the hand is welded to the hold (6 constraint rows). It transmits any force and
  any moment: a motor mount, not a hand. Kept as the reference model of the report's
  kinematic world (every pose is holdable); its loads are measured, never limited.
- ``pin``: a connect constraint at the hand (3 rows): force, no moment. The body swings
  freely about the hold. It is the ``hand`` grip with ``grip_torque = 0``.
- ``hand`` (the honest grip): a connect constraint plus dry friction on the hand's absolute
  angle (a fixed tendon with ``frictionloss = grip_torque``), and the holding wrist's
  actuator limited to ``grip_torque``. MuJoCo solves friction as a constraint whose force is
  bounded by ``frictionloss``, so the moment the hold puts on the body is at most
  ``grip_torque`` *by construction* (whatever the wrist's armature and the body's inertia
  ask): below it the hand does not turn on the hold and the wrist can turn the body, above it
  the hand turns (slips) against that moment.

For ``pin`` and ``hand`` the constraint force is limited to ``grip_force``. **Breaking** is a
leaky integrator of the time overloaded: each hand keeps ``o``, with ``do/dt = [F > grip_force]
- o / break_memory``, and its grip breaks (the equality switches off, the hand lets go) once
``o > break_memory (1 - exp(-break_window / break_memory))``. A sustained overload therefore
breaks after ``break_window``, as a plain timer would; a single spike shorter than the window
is let through (a real hand survives the brief overload of a grab); and overloads that come and
go add up, fading with the memory: a load that chatters above and below the limit breaks the
grip once it is above it for more than ``1 - exp(-break_window / break_memory)`` of the time
(18% with the defaults), instead of never (a timer reset by any step below the limit). Each
physics step integrates ``o`` exactly for the step's indicator: ``o <- a o + break_memory (1 -
a) [F > grip_force]``, ``a = exp(-dt / break_memory)``. ``break_memory`` (0.5 s) is a modelling
choice, not a measured figure: how long a hand takes to recover from an overload.

**Default limits** (:func:`default_limits`), from human figures scaled to the agent:

- force: Naderi et al. 2017 give a hold a force limit of ``f_ideal = 1000 N`` for their
  humanoid; for a 70 kg climber that is ``1000 / (70 * 9.81) = 1.46`` body weights per hand
  (dynamometer grip force, ~541 N for men, is ~0.8 of it). The agent's hand gets the same
  share of its own weight: ``grip_force = 1.46 * m g``.
- moment: a hand on a hold resists a moment by shifting its force towards one edge of the
  fingers, so at most ``grip_force * w / 2`` for a contact of width ``w``. A human hand is
  ~0.085 m wide on a 0.75 m arm (shoulder to fingertip); the agent's limb (its total length
  over its effectors, 0.4 m for two_arm and chain4) scales that to ``w = 0.085 * 0.4 / 0.75
  = 0.045 m``, so ``grip_torque = 1.46 m g * 0.0227`` (0.58 N m for two_arm, 0.55 N m for
  chain4: ~8% of the ~7 N m it takes to hold the body level). No measured figure for the
  in-plane ("barn-door") moment of a hand was found; this bound is geometric.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stick_mj.infra.exceptions import SceneError, field_error
from stick_mj.world.agents import Agent

GRIPS = ("weld", "pin", "hand")
LIMITED_GRIPS = ("pin", "hand")
"""Grip kinds whose force is limited (they break above ``grip_force``)."""
GRIPS_OF_LIMIT = {"grip_torque": ("hand",), "grip_force": LIMITED_GRIPS}
"""The grips that have each limit (a weld takes any moment and force, a pin any moment): a
limit given for another grip is an error (flags, sweep files), not an option dropped."""

GRAVITY = 9.81
HOLD_FORCE_BODY_WEIGHTS = 1000.0 / (70.0 * GRAVITY)
"""A hold's force limit per body weight: Naderi et al. 2017's 1000 N for a 70 kg climber."""
HUMAN_HAND_WIDTH = 0.085
HUMAN_ARM_LENGTH = 0.75
BREAK_WINDOW = 0.1
"""How long a grip's force may stay above ``grip_force`` before it breaks, s."""
BREAK_MEMORY = 0.5
"""How long a hand remembers an overload (the time constant of the breaking rule), s."""


SMALLEST_LIMIT = 1e-9
"""The least positive limit: a subnormal one overflows the maths it divides (a turn's duration
under a ``grip_torque`` of 1e-320 was infinite ticks)."""
_LIMIT_RULES = {"grip_torque": (True, 1e3, "N m"), "grip_force": (False, 1e6, "N")}
"""Per limit: whether 0 is allowed (a pin's moment), the largest value, the unit."""


def limit_problem(name: str, value: object) -> str | None:
    """Why ``value`` is not a valid ``grip_torque`` or ``grip_force`` (None: it is): the one rule
    of the library, the CLI flags and the sweep files."""
    zero, most, unit = _LIMIT_RULES[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not ((zero and value == 0) or SMALLEST_LIMIT <= value <= most):
        return f"must be{' 0 or' if zero else ''} a number in [{SMALLEST_LIMIT:g}, {most:g}] {unit}"
    return None


@dataclass(frozen=True)
class GripLimits:
    """What one hand can put on its hold: moment ``torque`` (N m) and force ``force`` (N)."""

    torque: float
    force: float
    break_window: float = BREAK_WINDOW
    break_memory: float = BREAK_MEMORY

    def __post_init__(self) -> None:
        for name in ("torque", "force"):
            problem = limit_problem(f"grip_{name}", getattr(self, name))
            if problem:
                raise field_error(SceneError, "grip limits", f"grip_{name}", getattr(self, name), problem)
        w = self.break_window
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 <= w < math.inf:
            raise field_error(SceneError, "grip limits", "break_window", w, "must be a finite number >= 0")
        tau = self.break_memory
        if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not 0 < tau < math.inf:
            raise field_error(SceneError, "grip limits", "break_memory", tau, "must be a positive finite number")

    def break_rule(self, timestep: float) -> tuple[float, float, float]:
        """The rule's ``(decay, gain, threshold)`` for a physics step of ``timestep`` s (module docstring)."""
        tau = self.break_memory
        decay = math.exp(-timestep / tau)
        return decay, tau * (1.0 - decay), tau * -math.expm1(-self.break_window / tau)


def body_weight(agent: Agent) -> float:
    """The agent's weight ``m g`` (links and hands), N."""
    links = sum(sum(c.masses) for c in agent.chains)
    return (links + agent.hand_mass * len(agent.effectors)) * GRAVITY


def default_limits(agent: Agent) -> GripLimits:
    """The human-derived limits of the module docstring, for ``agent``'s size and weight."""
    force = HOLD_FORCE_BODY_WEIGHTS * body_weight(agent)
    limb = agent.total_length / len(agent.effectors)
    if agent.feet:  # a figure with legs: the hand's limb is its arm, the chain that ends at the hand
        limb = float(np.mean([sum(c.lengths) for c in agent.chains for h in agent.hands if h in (c.start, c.end)]))
    width = HUMAN_HAND_WIDTH * limb / HUMAN_ARM_LENGTH
    return GripLimits(torque=force * width / 2, force=force)


def resolve_limits(agent: Agent, torque: float | None, force: float | None) -> GripLimits:
    """The defaults of :func:`default_limits` with the given values put in."""
    base = default_limits(agent)
    return GripLimits(torque=base.torque if torque is None else torque, force=base.force if force is None else force)
