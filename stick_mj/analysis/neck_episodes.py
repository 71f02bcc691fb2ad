"""Episodes of the neck-policy task (report 3.9; the original's ``examples/reach_ohc_nn_ceo.rs``), batched.

One episode, for a two-arm couple holding a pivot at the origin with the ``holding`` hand:

1. start pose: every chain's joint 0 (absolute) at 0, every other joint ``U(lo, hi)`` in its
   range (the elbows; seeded; an unbounded one in ``[-pi, pi]``);
2. a hand goal ``U(region)``, the training region of :func:`stick_mj.planning.neck_policy.region` ([2020]
   pairing of sides and regions);
3. the policy predicts the neck goal; the planner's NPRS solves the holding arm towards the
   neck goal and then the reaching arm towards the hand goal from the neck that solution
   implies (:mod:`stick_mj.planning.sampling`, staged over chains, weights ``10 d + 5 com_y + |com_x -
   mid|``); then ``ticks`` ticks of the ``nprs-gd`` blend (:mod:`stick_mj.planning.planner`);
4. reward, after every tick (``n`` neck, ``h`` hand, ``c`` whole-body COM, ``p`` pivot):

       r -= 2 |n - n*| + 10 |h - h*| + 5 (c_y - p_y) + |c_x - (h*_x + p_x) / 2|

   with ``c_y`` relative to the pivot (the original used the raw height, which biased its
   training against high goals);
   at the end ``+500`` if ``|n - n*| < slack`` and ``+1000`` if ``|h - h*| < slack``.

All ``K`` candidates x ``E`` episodes run as one batch of ``K E`` agents: by default through the
C kernels of :mod:`stick_mj.planning.planner_kernels` (NPRS's draws and stages in numpy as the
planner has them, its ranking and every agent's ticks and reward in C, ~6x faster), or with
``kernel="planner"`` through the numpy planner in lockstep, the reference they are tested against.
Every random draw comes from generators the caller seeds: same seeds, same scores, whatever
way the candidates are split between processes (NPRS draws one sample set per call).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stick_mj.infra.exceptions import PolicyError, field_error
from stick_mj.planning.loss import Loss, make_goals
from stick_mj.planning.neck_policy import arm_lengths, batched_forward, decode, encode, region
from stick_mj.planning.planner import Planner, make_controller
from stick_mj.planning.sampling import Sampler
from stick_mj.world.agents import Agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.rules import SLACK, pivot_side

KERNELS = ("native", "planner")


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode length, planner samples and the reward terms (defaults: the original's)."""

    ticks: int = 200
    samples: int = 10_000
    dtype: str = "float32"  # planner arithmetic: faster than float64, errors ~1e-6 m << slack (docs/policy.md)
    slack: float = SLACK
    neck_weight: float = 2.0
    hand_weight: float = 10.0
    com_y_weight: float = 5.0
    com_x_weight: float = 1.0
    neck_bonus: float = 500.0
    hand_bonus: float = 1000.0
    block: int = 1 << 15
    """Agent-ticks whose reward terms are evaluated at once by the ``planner`` kernel (speed
    only: any value gives the same rewards to the bit)."""
    kernel: str = "native"
    """``native``: NPRS's ranking and the ticks in C (:mod:`stick_mj.planning.planner_kernels`,
    float32 only); ``planner``: the numpy planner itself, the reference the C is tested against."""

    def __post_init__(self) -> None:
        for name in ("ticks", "samples", "block"):
            if getattr(self, name) < 1:
                raise field_error(PolicyError, "EpisodeConfig", name, getattr(self, name), "must be at least 1")
        if self.kernel not in KERNELS:
            raise field_error(PolicyError, "EpisodeConfig", "kernel", self.kernel, f"must be one of {KERNELS}")
        if self.kernel == "native" and self.dtype != "float32":
            raise field_error(PolicyError, "EpisodeConfig", "dtype", self.dtype, "the native kernel is float32")
        if not self.slack > 0:
            raise field_error(PolicyError, "EpisodeConfig", "slack", self.slack, "must be positive")


@dataclass
class Outcome:
    """Per-episode results of one batch."""

    reward: np.ndarray  # (B,)
    neck_distance: np.ndarray  # (B,) at the end
    hand_distance: np.ndarray  # (B,) at the end
    first_reach: np.ndarray  # (B,) first tick (1-based) the hand was within slack, -1 if never

    @property
    def reached(self) -> np.ndarray:
        return self.first_reach >= 0


class NeckEvaluator:
    """Samples episodes and plays them through the batched planner for one holding side."""

    def __init__(self, agent: Agent, holding: str, activation: str = "relu", config: EpisodeConfig = EpisodeConfig()):
        self.agent = agent
        self.holding = holding
        self.activation = activation
        self.config = config
        self.holding_lengths, self.reaching_lengths = arm_lengths(agent, holding)
        self.total_length = float(sum(self.holding_lengths) + sum(self.reaching_lengths))
        pivot = f"{holding}_hand"
        self.rooting = Rooting(agent, pivot, dtype=np.dtype(config.dtype).type)
        self.side = pivot_side(agent, pivot)
        self.neck = self.rooting.chains[0].end
        self.hand = next(e for e in agent.effectors if e != pivot)
        self.controller = make_controller("nprs-gd", agent, n_samples=config.samples)
        r = self.rooting
        self._rows = np.stack([r.P[r.vertex_of[self.neck]], r.P[r.vertex_of[self.hand]], r.com_weights]).astype(r.dtype)
        self._native: tuple | None = None  # (sampler, episodes), built on the first native rollout

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` episodes relative to a pivot at the origin: hand goals ``(n, 2)``, start poses ``(n, dof)``."""
        lo, hi = region(self.holding, self.total_length)
        goals = lo + rng.random((n, 2)) * (hi - lo)
        r = self.rooting
        q0 = np.zeros((n, r.n))
        inner = ~r.first_joint
        # an unbounded inner joint starts anywhere on the circle
        lo_q = np.maximum(r.lo[inner].astype(float), -np.pi)
        hi_q = np.minimum(r.hi[inner].astype(float), np.pi)
        q0[:, inner] = lo_q + rng.random((n, int(inner.sum()))) * (hi_q - lo_q)
        return goals, q0

    def rollout(self, neck_goals: np.ndarray, hand_goals: np.ndarray, q0: np.ndarray,
                rng: np.random.Generator) -> Outcome:
        """Play ``B`` episodes with the given neck goals ``(B, 2)`` (pivot at the origin)."""
        if self.config.kernel == "native":
            return self._native_rollout(neck_goals, hand_goals, q0, rng)
        c = self.config
        B = len(hand_goals)
        pivot = np.zeros((B, 2))
        planner = Planner(self.rooting, self.controller, batch=B)
        planner.set_state(q0, pivot, self.side)
        planner.set_task([(self.neck, neck_goals), (self.hand, hand_goals)])
        planner.replan(rng)
        # the poses of a block of ticks are kept and the block's reward terms evaluated at
        # once: the same elementwise arithmetic as tick by tick, but one numpy call per tick
        # instead of ~25 (at the small batch a worker scores, that per-call cost is most of an
        # episode's fixed cost); blocks of ``config.block`` agent-ticks keep the temporaries in cache
        block = min(c.ticks, max(1, c.block // B))
        poses = np.empty((block, *q0.shape), dtype=self.rooting.dtype)
        com_target_x = 0.5 * (hand_goals[:, 0] + pivot[:, 0])
        total = np.zeros(B)  # sum of the per-tick penalties; the reward is its negative
        first = np.full(B, -1)
        for start in range(0, c.ticks, block):
            k = min(block, c.ticks - start)
            for t in range(k):
                poses[t] = planner.step()
            _, _, X, Y = self.rooting.row_fk(poses[:k], self._rows)  # (k, B, 3) offsets: neck, hand, COM
            dn = np.hypot(X[..., 0] - neck_goals[:, 0], Y[..., 0] - neck_goals[:, 1])
            dh = np.hypot(X[..., 1] - hand_goals[:, 0], Y[..., 1] - hand_goals[:, 1])
            penalty = (c.neck_weight * dn + c.hand_weight * dh + c.com_y_weight * Y[..., 2]
                       + c.com_x_weight * np.abs(X[..., 2] - com_target_x))
            total = np.cumsum(np.vstack([total[None], penalty]), axis=0)[-1]  # in tick order
            hit = dh < c.slack
            newly = (first < 0) & hit.any(axis=0)
            first[newly] = start + hit[:, newly].argmax(axis=0) + 1
        dn, dh = dn[-1], dh[-1]
        reward = -total + (c.neck_bonus * (dn < c.slack) + c.hand_bonus * (dh < c.slack))
        return Outcome(reward, dn, dh, first)

    def _native_rollout(self, neck_goals: np.ndarray, hand_goals: np.ndarray, q0: np.ndarray,
                        rng: np.random.Generator) -> Outcome:
        """:meth:`rollout` through the C kernels: the planner's task, NPRS's draws and its stages
        as the planner has them, the ranking and the ticks in C."""
        from stick_mj.planning.planner_kernels import NeckEpisodes, RewardTerms  # builds its C on first use

        c, ctl, r = self.config, self.controller, self.rooting
        B = len(hand_goals)
        pivot = np.zeros((B, 2), dtype=r.dtype)
        task = make_goals(r, [(self.neck, neck_goals), (self.hand, hand_goals)], pivot)
        if self._native is None:
            # the kernels' update law is gd_local's for this controller (make_controller's nprs-gd);
            # their reward reads the loss's COM row, the true COM when it is not discounted
            law = (ctl.global_phase, ctl.com_y_mode, ctl.project_end, ctl.end_gain, ctl.relax_ticks, ctl.com_discount)
            if law != ("nprs", "decay", True, 1.0, 0, 1.0) or ctl.end_step is None or ctl.com_target != "midpoint":
                raise field_error(PolicyError, "EpisodeConfig", "kernel", c.kernel, f"not for controller {ctl}")
            loss = Loss(r, ctl.loss_weights(), task.vertices)
            reward = RewardTerms(c.neck_weight, c.hand_weight, c.com_y_weight, c.com_x_weight, c.slack)
            self._native = (Sampler(r, task.vertices, ctl.sample_weights, native=True),
                            NeckEpisodes(loss, blend_power=ctl.blend_power, end_step=ctl.end_step,
                                         com_x_gain=ctl.com_x_gain, com_y_gain=ctl.com_y_gain,
                                         own_chain=ctl.own_chain, reward=reward))
        sampler, episodes = self._native
        q = np.asarray(q0, dtype=r.dtype)
        q_star = sampler.nprs(q, pivot, task=task, side=np.full(B, self.side, dtype=np.int8), rng=rng,
                              n_samples=ctl.n_samples)
        penalty, first, dn, dh = episodes.run(q, q_star, goals=task.goals, com_target_x=task.com_target_x,
                                              neck_goals=neck_goals, hand_goals=hand_goals, ticks=c.ticks)
        reward = -penalty + (c.neck_bonus * (dn < c.slack) + c.hand_bonus * (dh < c.slack))
        return Outcome(reward, dn, dh, first)

    def neck_goals(self, thetas: np.ndarray, hand_goals: np.ndarray) -> np.ndarray:
        """Neck goals of ``K`` networks for ``E`` hand goals (pivot at the origin): ``(K, E, 2)``."""
        x = encode(self.holding_lengths, self.reaching_lengths, hand_goals, np.zeros(2))
        out = batched_forward(thetas, np.broadcast_to(x, (len(thetas), *x.shape)), self.activation)
        return decode(out, np.zeros(2), self.total_length)

    def score(self, thetas: np.ndarray, hand_goals: np.ndarray, q0: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Mean reward of each of ``K`` parameter vectors over the same ``E`` episodes, ``(K,)``."""
        K, E = len(thetas), len(hand_goals)
        necks = self.neck_goals(thetas, hand_goals).reshape(K * E, 2)
        out = self.rollout(necks, np.tile(hand_goals, (K, 1)), np.tile(q0, (K, 1)), rng)
        return out.reward.reshape(K, E).mean(axis=1)

    def score_seeded(self, thetas: np.ndarray, episode_seed: list[int], sample_seed: list[int],
                     n_episodes: int) -> np.ndarray:
        """:meth:`score` on ``n_episodes`` episodes drawn from ``episode_seed``, NPRS from ``sample_seed``."""
        goals, q0 = self.sample(n_episodes, np.random.default_rng(episode_seed))
        return self.score(thetas, goals, q0, np.random.default_rng(sample_seed))
