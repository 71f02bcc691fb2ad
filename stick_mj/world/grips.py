"""How a hand holds a hold: the grip kinds, their limits and the breaking rule.

``weld`` transmits any force and moment (the report's kinematic world, loads measured but never
limited); ``pin`` a force and no moment; ``hand``, the honest grip, a force and a moment bounded by
``grip_torque`` by construction (dry friction on the hand's angle). The limits come from human
figures scaled to the agent (:func:`default_limits`). A ``pin`` or ``hand`` grip breaks when its
overload adds up: each hand integrates ``o <- a o + break_memory (1 - a) [F > grip_force]``,
``a = exp(-dt / break_memory)``, every physics step, and lets go once ``o > break_memory (1 -
exp(-break_window / break_memory))`` (:meth:`GripLimits.break_rule`). The loads are measured by
:class:`stick_mj.simulation.grip_monitor.GripMonitor`. The model, the figures and their sources
are docs/physics.md's (*Grips: weld, pin and the honest hand*).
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
under a ``grip_torque`` of 1e-320 is infinite ticks)."""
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
        """The rule's ``(decay, gain, threshold)`` for a physics step of ``timestep`` s (the module docstring)."""
        tau = self.break_memory
        decay = math.exp(-timestep / tau)
        return decay, tau * (1.0 - decay), tau * -math.expm1(-self.break_window / tau)


def body_weight(agent: Agent) -> float:
    """The agent's weight ``m g`` (links and hands), N."""
    links = sum(sum(c.masses) for c in agent.chains)
    return (links + agent.hand_mass * len(agent.effectors)) * GRAVITY


def default_limits(agent: Agent) -> GripLimits:
    """The human-derived limits (docs/physics.md, *Default limits*) for ``agent``'s size and weight:
    ``grip_force = 1.46 m g``, ``grip_torque = grip_force * w / 2`` with the hand width ``w`` scaled
    from a human hand (0.085 m on a 0.75 m arm) to the agent's limb."""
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
