"""Pumped swings for the model-predictive climber: a pump law inside the rollouts, found by sampling.

A move that no hanging pose reaches but a swing does (the hanging climber's swing pose ``R``, the
hand on the hold at a turning point of the body swinging in ``R``'s shape:
:func:`~stick_mj.climbers.hanging_poses.swing_pose`) needs energy that an open-loop plan of the
0.6 s horizon (half a swing's period) cannot show itself gaining: a plan that first swings away
from the hold looks worse within it (docs/mpc.md). Its candidates are therefore closed-loop
(:meth:`~stick_mj.simulation.rollouts.Rollouts.run_closed`): each is the open-loop plan's spline of
actuator targets for the shape, and two numbers of a pump law that sets the pivot's wrist at
every physics step inside the rollout from the state it reaches there,

    u = s T sat((l E_R - E) / b) sign(w),

Åström and Furuta's energy control (the hanging climber's pump): ``T`` the grip's moment limit
(the wrist's forcerange under a hand grip, and the hold's friction), ``E = K + W (c_z - p_z + |c -
p|)`` the swing's energy above the bottom of a rigid swing in the current shape (``K`` the kinetic
energy, ``c`` the COM, ``p`` the pivot, ``W`` the weight), ``w`` the pivot link's absolute angular
rate, ``E_R = W r_R (1 - cos theta_R)`` the energy of ``R``'s turning point, ``b`` = 0.05 J. The
sampler chooses the pump's share ``s`` of ``T`` (0: no pump), its level ``l`` (how high the swing
goes) and, where ``w`` is 0, the direction it starts in; the shape's spline is sampled as the
open-loop plan's (around the nominal and a ramp to ``R``'s shape). The wrist's target that gives
``u`` is ``qpos + (sign u + k_v qvel) / k_p`` (the position servo's law inverted, as
``PhysicsBody.wrist_torque``). The targets a rollout played are its plan: played open loop on the
body from the same state they give the same trajectory to the last bit.

Their cost (:meth:`PumpedSwing.cost`): the hand's closest *catchable* approach to the hold,
``min_s (d_s + tau v_s)`` (``tau`` = 0.1 s: a hand passing its hold at speed is not there; at a
turning point it is slow), plus ``w_energy`` times the energy's shortfall ``relu(E_R - max_s E_s) /
E_R`` (the approach alone cannot tell a pump from none while the horizon's turning point is on
the far side), plus the shape's mean squared distance from ``R``'s (a body that changes shape
moves its COM and counts as energy without swinging); the grips' and smoothness terms are the
climber's. The catch at a turning point, inside a control tick, is the climber's
(:meth:`~stick_mj.climbers.mpc.MpcFollower._catch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from stick_mj.simulation.rollouts import RolloutResult

PUMP_BAND = 0.05
"""The energy error under which the pump's torque falls off linearly to zero, J (the hanging climber's)."""
PUMP_SHARE = 0.8
"""The seed candidate's share of the grip's moment (the hanging climber's pump)."""
PUMP_SHARE_MOST = 0.9
"""The largest share a sample may take: the hold's friction resists up to the whole moment, and the
rest is a margin for the hand's own inertia."""
SHARE_NOISE = 0.15
"""Standard deviation of a sample's share of the grip's moment."""
LEVEL_NOISE = 0.05
"""Standard deviation of a sample's log energy level."""
LEVEL_RANGE = (0.5, 1.5)
"""A sample's energy level stays within this many times ``E_R``."""
SHAPE_NOISE = 0.1
"""The shape's perturbation during a swing, rad (round robin at 1, 0.3 and 0.1 of it): the open-loop
plan's 0.3 rad throws the swinging body about."""
CATCH_TIME = 0.1
"""A hand's speed at its closest approach counts as this many seconds of distance, s."""


@dataclass(frozen=True)
class PumpParams:
    """One candidate's pump: its share of the grip's moment, its energy level (times ``E_R``) and the
    direction (+-1) it starts in where the body is at rest."""

    share: np.ndarray
    level: np.ndarray
    start: np.ndarray

    def take(self, index: int) -> PumpParams:
        """The one candidate ``index``'s parameters (arrays of one)."""
        return PumpParams(self.share[index:index + 1], self.level[index:index + 1], self.start[index:index + 1])


class PumpedSwing:
    """A swing move's pump, its candidates and its cost (module docstring).

    ``pose`` is ``R`` (the rooting's ``q``), ``energy`` its ``E_R`` (J), ``weight`` ``W`` (N),
    ``torque`` ``T`` (N m); ``drive`` the pivot wrist's ``(actuator, qpos address, dof address,
    sign)`` (:meth:`~stick_mj.simulation.servo.Servo.wrist_drive`), ``rate_row`` the row of the
    joint map giving the pivot link's absolute angle from qpos (and its rate from qvel),
    ``pivot_site`` the pivot effector's site, ``kp``, ``kv`` the servo's gains."""

    def __init__(self, *, pose: np.ndarray, energy: float, weight: float, torque: float,
                 drive: tuple[int, int, int, float], rate_row: np.ndarray, pivot_site: int, kp: float, kv: float,
                 shape: np.ndarray):
        self.pose, self.energy, self.weight, self.torque = pose, float(energy), float(weight), float(torque)
        self.drive, self.rate_row, self.pivot_site = drive, np.asarray(rate_row, dtype=float), int(pivot_site)
        self.kp, self.kv = float(kp), float(kv)
        self.shape = shape
        """The rooting's shape joints (all but the pivot link's absolute angle)."""
        self.nominal = PumpParams(np.array([PUMP_SHARE]), np.array([1.0]), np.array([1.0]))

    def params(self, rng: np.random.Generator, n: int, *, seeded: int) -> PumpParams:
        """``n`` candidates' pumps: the nominal's (candidate 0), the hanging climber's pump
        (``seeded``: full level, its share), none (candidate 1, the body held still), and samples
        around the nominal's."""
        nom = self.nominal
        share = np.clip(nom.share[0] + SHARE_NOISE * rng.standard_normal(n), 0.0, PUMP_SHARE_MOST)
        level = np.clip(nom.level[0] * np.exp(LEVEL_NOISE * rng.standard_normal(n)), *LEVEL_RANGE)
        start = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        share[0], level[0], start[0] = nom.share[0], nom.level[0], nom.start[0]
        share[1] = 0.0
        share[seeded], level[seeded] = PUMP_SHARE, 1.0
        return PumpParams(share, level, start)

    def policy(self, targets: np.ndarray, pump: PumpParams, fixed: np.ndarray | None = None):
        """The closed-loop law of ``pump`` over the open-loop ``targets`` ``(samples, steps, nu)``
        (module docstring), for :meth:`~stick_mj.simulation.rollouts.Rollouts.run_closed`.
        ``fixed`` ``(m, nu)``: candidate 0 plays these targets for its first ``m`` steps (the rest of
        the plan being played, so that the nominal is the body's own future to the last bit and a
        catch it predicts stays predicted), then the law."""
        actuator, adr, dof, sign = self.drive
        most = pump.share * self.torque
        goal = pump.level * self.energy
        held = 0 if fixed is None else len(fixed)

        def law(k: int, state) -> np.ndarray:
            ctrl = targets[:, k].copy()
            energy = self.swing_energy(state.energy[:, 1], state.subtree_com[:, 1][:, [0, 2]],
                                       state.site_xpos[:, self.pivot_site][:, [0, 2]])
            rate = state.qvel @ self.rate_row
            direction = np.where(rate > 0, 1.0, np.where(rate < 0, -1.0, pump.start))
            u = most * np.clip((goal - energy) / PUMP_BAND, -1.0, 1.0) * direction
            ctrl[:, actuator] = state.qpos[:, adr] + (sign * u + self.kv * state.qvel[:, dof]) / self.kp
            if k < held:
                ctrl[0] = fixed[k]
            return ctrl

        return law

    def swing_energy(self, kinetic: np.ndarray, com: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """:func:`swing_energy` of this body, J."""
        return swing_energy(kinetic, com, pivot, self.weight)

    def cost(self, r: RolloutResult, *, reacher: int, pivot: int, goal: np.ndarray, q: np.ndarray,
             w_reach: float, w_energy: float) -> np.ndarray:
        """The swing's part of each rollout's cost (module docstring): the closest catchable
        approach of effector ``reacher`` to ``goal``, the energy's shortfall and the shape's distance
        from ``R``'s; ``q`` ``(samples, steps, n)`` the rollouts' poses in the rooting."""
        distance = np.linalg.norm(r.effector[:, :, reacher] - goal, axis=-1)
        approach = (distance + CATCH_TIME * r.effector_speed[:, :, reacher]).min(axis=1)
        energy = self.swing_energy(r.kinetic, r.com, r.effector[:, :, pivot])
        short = np.maximum(self.energy - energy.max(axis=1), 0.0) / max(self.energy, 1e-9)
        off = ((q[..., self.shape] - self.pose[self.shape]) ** 2).sum(axis=-1).mean(axis=1)
        return w_reach * approach + w_energy * (short + off)


def swing_energy(kinetic: np.ndarray, com: np.ndarray, pivot: np.ndarray, weight: float) -> np.ndarray:
    """``E = K + W (c_z - p_z + |c - p|)``, J, over any leading axes: the energy of a body of weight
    ``W`` and kinetic energy ``K`` above the bottom of a rigid swing about ``p`` in its current shape
    (``c`` its COM). Let go of every hold but ``p`` in that state, it swings with this energy."""
    rel = com - pivot
    return kinetic + weight * (rel[..., 1] + np.linalg.norm(rel, axis=-1))


def turning_energy(com: np.ndarray, weight: float) -> tuple[float, float]:
    """``(E_R, theta_R)`` of a turning point whose COM is at ``com`` relative to the pivot: ``W r (1 -
    cos theta)``, ``theta`` the COM's angle from straight below the pivot, ``r`` its distance."""
    radius = float(np.hypot(*com))
    angle = float(np.arctan2(abs(com[0]), -com[1]))
    return weight * radius * (1.0 - math.cos(angle)), angle


def stepped(model: mujoco.MjModel, data: mujoco.MjData, ctrl: np.ndarray) -> mujoco.MjData:
    """A copy of ``data`` stepped once per row of ``ctrl`` ``(steps, nu)``: the body's state there
    (its own steps are ``mj_step`` s, to the last bit)."""
    out = mujoco.MjData(model)
    mujoco.mj_copyData(out, model, data)
    for row in ctrl:
        out.ctrl[:] = row
        mujoco.mj_step(model, out)
    return out
