"""The model-predictive climber for a figure with feet (``--controller mpc`` on the humanoid).

The stance climber (:mod:`stick_mj.climbers.stance`) decides the climb: which limb lets go, where it
goes, when it is placed, and each tick's pose (its *proposal*: the actuator targets ``p`` its servo
would play, feed-forward included). The MPC plans the targets the body plays: every
``replan_ticks`` ticks it rolls the body's model forward from the body's state
(:class:`~stick_mj.simulation.rollouts.Rollouts`, its own model copy, the grips and footholds
carried) under ``samples`` candidate plans ``u(t) = P(t) + delta(t)`` over ``horizon`` seconds, and
the body plays the cheapest feasible one with the same grip monitor. ``P`` is the proposal held (``P(t) = p``
after the first tick, over which the servo ramps to it from the targets played now): the climber's
next proposals are not known, and extrapolating the last change (a new move's first step, the
feed-forward's jump at a grasp) predicted loads no tick played. ``delta`` is a spline of ``knots`` knots from the
offset played now: back to the proposal, the last plan shifted, held, and Gaussian perturbations
of those. Cost of a rollout over its physics steps (``F`` a held hand's grip force, ``F_max`` its
limit, ``x_e`` a placed effector's position and ``x_e^0`` where it was placed)::

    w_grip max relu(F - (1 - margin) F_max)^2 / F_max^2
      + w_slip relu(max |x_e - x_e^0| - d_free)^2 + w_deviate mean_knots |delta|^2

(``d_free`` half the fall rule's distance), so the proposal is played unless a rollout predicts
it loads a grip past its margin (or slides a placed limb) and some plan does better. The grips'
limit is the two-effector climber's rule (:mod:`~stick_mj.climbers.mpc_rule`): a plan whose
rollout takes a held grip past ``(1 - limit_margin) F_max`` is not played however cheap, and
when every plan does, the least loaded is (the body backs off) and the body replans at every
tick until a plan is feasible again, and at once after a tick that ended with a grip past that
bound. Where the offset is zero and the proposal wins, the tick is the stance climber's own, to
the bit. Figures and commands: docs/mpc.md, "The humanoid".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stick_mj.climbers.mpc import check_options, spline
from stick_mj.climbers.mpc_rule import check_limit_margin, choose, grip_terms, near_limit
from stick_mj.climbers.stance import StanceFollower
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.simulation.rollouts import RolloutResult, Rollouts
from stick_mj.simulation.stance_bodies import PhysicsStanceBody

SLIP_FREE = 0.5
"""A placed limb's slip is free up to this share of the fall rule's distance (a standing foot
slides a few mm and the climber drags its point along)."""
NOISE_SCALES = np.array([1.0, 0.3])
"""Perturbation scales of the samples, as fractions of ``noise`` (round robin)."""


@dataclass(frozen=True)
class MpcStanceOptions:
    """Parameters of the humanoid's model-predictive climber (units: s, rad, m, N)."""

    horizon: float = 0.2
    """How far ahead a plan looks, s."""
    knots: int = 3
    """Knots of the offset's spline over the horizon (linear between them)."""
    samples: int = 8
    """Rollouts per replan."""
    replan_ticks: int = 5
    """Control ticks between replans."""
    noise: float = 0.05
    """Standard deviation of a knot's perturbation, rad (actuator targets)."""
    margin: float = 0.1
    """Share of a grip's force limit a plan keeps free (the grip cost's knee)."""
    limit_margin: float = 0.05
    """Share of a grip's force limit no plan played may enter (:mod:`~stick_mj.climbers.mpc_rule`)."""
    w_grip: float = 1000.0
    w_slip: float = 1000.0
    w_deviate: float = 1.0
    threads: int = 2
    """Rollout threads."""

    def __post_init__(self) -> None:
        check_options(self, positive=("horizon", "noise"), nonnegative=("margin", "limit_margin", "w_grip", "w_slip",
                                                                         "w_deviate"))
        check_limit_margin(self)


class MpcStanceBody(PhysicsStanceBody):
    """The physics stance body whose every tick plays the MPC's plan around the stance climber's
    proposal (module docstring)."""

    def configure(self, mpc: MpcStanceOptions, rng: np.random.Generator) -> None:
        """Set the planner up (once, before the climb): its options, random stream and rollouts."""
        self.mpc = mpc
        self.plan_rng = rng
        self.rollouts = Rollouts(self.scene, samples=mpc.samples, threads=mpc.threads)
        self.tick_dt = self.substeps * float(self.model.opt.timestep)
        steps = max(self.substeps, round(mpc.horizon / float(self.model.opt.timestep)))
        self.step_times = float(self.model.opt.timestep) * np.arange(1, steps + 1)
        self.knot_times = np.linspace(0.0, self.step_times[-1], mpc.knots)
        self._index = {e: k for k, e in enumerate(self.scene.effectors)}
        self.offset = np.zeros((mpc.knots, self.model.nu))  # the plan played: delta's knots
        self._plan_time = 0.0  # seconds of it played
        self._since_plan = self._replan_after = mpc.replan_ticks
        self.replans = self.deviations = self.recoveries = 0

    def reset(self, q, root, stance, points):
        out = super().reset(q, root, stance, points)
        self.offset[:] = 0.0
        self._plan_time, self._since_plan = 0.0, self.mpc.replan_ticks
        self._replan_after = self.mpc.replan_ticks
        return out

    def _delta(self, knots: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The offsets ``(..., len(times), nu)`` of ``knots`` ``(..., knots, nu)`` at ``times`` (s)."""
        return spline(knots, self.knot_times, times)

    def _tick_targets(self, before: np.ndarray, proposal: np.ndarray) -> np.ndarray:
        """The proposal plus the plan's offset at the tick's end, replanned every ``replan_ticks``
        (every tick while backing off, and at once after a tick that ended near a grip's limit)."""
        limits = self.scene.grip_limits
        if self._since_plan >= self._replan_after or (
                limits is not None and near_limit(self.monitor.force, limits.force, self.mpc.limit_margin)):
            self._replan(before, proposal)
        self._since_plan += 1
        times = self._plan_time + self.tick_dt * self._ramp[:, 0]
        self._plan_time = float(times[-1])
        return proposal + self._delta(self.offset, times[-1:])[0]

    def _replan(self, before: np.ndarray, proposal: np.ndarray) -> None:
        """Roll the candidates out from the body's state and keep the cheapest (module docstring)."""
        o = self.mpc
        self.replans += 1
        now = self._delta(self.offset, np.array([self._plan_time]))[0]
        shifted = self._delta(self.offset, self._plan_time + self.knot_times)
        k = o.knots
        base = np.empty((o.samples, k, len(now)))
        base[:] = 0.0
        base[1::2] = shifted
        noise = self.plan_rng.standard_normal(base.shape) * \
            (o.noise * NOISE_SCALES[np.arange(o.samples) % len(NOISE_SCALES)])[:, None, None]
        knots = base + noise
        knots[0], knots[1], knots[2] = 0.0, shifted, now  # back to the proposal, the last plan, held
        knots[:, 0] = now
        tau = self.step_times / self.tick_dt
        first = tau <= 1.0
        # MuJoCo clamps the targets to their ranges, in the rollouts and on the body alike
        controls = proposal + self._delta(knots, self.step_times)
        end = controls[:, first][:, -1:]  # the first tick: the servo's ramp to it, as apply plays it
        controls[:, first] = before + (end - before) * tau[first, None]
        self.rollouts.sync(self.model)
        result = self.rollouts.run(self.data, controls)
        best, recovering = choose(*self._cost(result, knots), o.limit_margin)
        self.recoveries += recovering
        self.deviations += bool(knots[best].any())
        self.offset = knots[best]
        self._plan_time, self._since_plan = 0.0, 0
        self._replan_after = 1 if recovering else o.replan_ticks

    def _cost(self, r: RolloutResult, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each rollout's cost and its load (the held grips' peak force over the limit; 0 without limits)."""
        o = self.mpc
        cost = o.w_deviate * (knots ** 2).sum(axis=-1).mean(axis=1)
        load = np.zeros(len(cost))
        limits = self.scene.grip_limits
        hands = [self._index[e] for e in self.grips()]
        if limits is not None and hands:
            penalty, load = grip_terms(r.grip_force[:, :, hands], limits.force, o.margin)
            cost += o.w_grip * penalty
        if self.placed:
            effectors = [self._index[e] for e in self.placed]
            placed = np.array([self.placed[e] for e in self.placed])
            slip = np.linalg.norm(r.effector[:, :, effectors] - placed, axis=-1).max(axis=(1, 2))
            cost += o.w_slip * np.maximum(slip - SLIP_FREE * self.options.fall_distance, 0.0) ** 2
        return cost, load

    def summary_fields(self) -> dict:
        return {**super().summary_fields(), "mpc_replans": self.replans, "mpc_deviations": self.deviations,
                "mpc_recoveries": self.recoveries,
                "mpc_rollout_steps": int(self.rollouts.steps),
                "mpc_rollout_steps_per_sim_s": round(self.rollouts.steps / max(self.time, 1e-9), 1),
                "mpc_rollout_wall_s": round(self.rollouts.seconds, 3)}


class MpcStanceFollower(StanceFollower):
    """The stance climber's moves on a body that plays the MPC's plans (module docstring)."""

    name = "mpc"

    def __init__(self, body: MpcStanceBody, route, *, seed: int = 0, options=None,
                 mpc: MpcStanceOptions | None = None):
        if not isinstance(body, MpcStanceBody):
            raise field_error(PlannerError, "--controller", "controller", "mpc",
                              "plans in MuJoCo: it needs the physics backend")
        body.configure(mpc or MpcStanceOptions(), np.random.default_rng([seed, 1]))
        super().__init__(body, route, seed=seed, options=options)
