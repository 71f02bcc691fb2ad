"""Global phase: random-sample inverse kinematics, NPRS and CSRS (report 3.3-3.5), batched.

Both solvers rank candidate poses with the original's sampling loss
``S(q) = w_end * sum_t |g_t - v_t(q)| + w_com_x * |c_x - x*| + w_com_y * (c_y - p_y)``, staged over
the oriented chains root first, each stage with its own chain's COM. NPRS draws one sample set per
stage and call (joints ``i >= 1`` uniform in their ranges, an unbounded one in ``[-pi, pi]``; the
pivot chain's joint 0 in the anti-cartwheel window of its side) and ranks it for every agent by
broadcasting; CSRS iterates ``q_best + U(-m, m)`` per agent, shrinking ``m``. Every call takes a
``numpy.random.Generator``: same seed, same ``q*``. The windows, the stages and the precision are
docs/planner.md's (*Global phase*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stick_mj.planning.loss import Goals
from stick_mj.world.kinematics import Rooting
from stick_mj.world.rules import TWO_PI, nearest_branch

LEFT_WINDOW = (-5.0 * math.pi / 6.0, math.pi / 3.0)
"""q_0 window for side +1 (the original's Left): -150 to 60 degrees about b."""
RIGHT_WINDOW = (2.0 * math.pi / 3.0, 11.0 * math.pi / 6.0)
"""q_0 window for side -1 (the original's Right): 120 to 330 degrees about b."""

_CHUNK = 1 << 17  # agent-sample pairs ranked at once: keeps the (B, K) temporaries in cache


@dataclass(frozen=True)
class SampleWeights:
    """Weights of the sampling loss S (docs/planner.md, *Global phase*); defaults of the original's routes."""

    end: float = 5.0
    com_x: float = 1.0
    com_y: float = 5.0


def q0_window(side: int) -> tuple[float, float]:
    """The pivot chain's joint-0 sampling window for ``side`` (+1 or -1), modulo 2 pi."""
    return LEFT_WINDOW if side > 0 else RIGHT_WINDOW


def window_base(q0: np.ndarray, side: np.ndarray) -> np.ndarray:
    """The multiple of 2 pi the window is placed at: the original's Left/Right bases."""
    shift = np.where(np.asarray(side) > 0, math.pi, 0.0)
    return TWO_PI * np.floor((np.asarray(q0) + shift) / TWO_PI)


class _Stage:
    """One oriented chain of the staged solve, with its rows restricted to its own joints."""

    def __init__(self, rooting: Rooting, chain: int, vertices: tuple[int, ...]):
        oc = rooting.chains[chain]
        self.chain = chain
        self.dofs = oc.dofs
        s = oc.dofs
        self.targets = [t for t, v in enumerate(vertices) if v and rooting.vertex_chain(v) == chain]
        self.target_rows = np.ascontiguousarray(rooting.P[[vertices[t] for t in self.targets]][:, s])
        self.com_row = np.ascontiguousarray(rooting.chain_com_row(chain)[s])
        self.base_vertex = rooting.base_vertex(chain)
        lo = rooting.lo[s].astype(float)
        hi = rooting.hi[s].astype(float)
        lo[0], hi[0] = -math.pi, math.pi  # joint 0 is absolute: set per call (window or circle)
        self.lo = np.where(np.isfinite(lo), lo, -math.pi)
        self.hi = np.where(np.isfinite(hi), hi, math.pi)
        self.clip_lo = rooting.lo[s].astype(float)
        self.clip_hi = rooting.hi[s].astype(float)


class Sampler:
    """NPRS and CSRS for one rooting and one tuple of target vertices."""

    def __init__(self, rooting: Rooting, vertices: tuple[int, ...], weights: SampleWeights = SampleWeights(),
                 fk_dtype: type = np.float32, native: bool = False):
        self.rooting = rooting
        self.native = native
        """Rank NPRS's shared samples in C (:func:`stick_mj.planning.planner_kernels.rank_shared`)."""
        self.fk_dtype = np.dtype(fk_dtype)
        # samples are drawn, and their FK and ranking done, in fk_dtype (float32 by default:
        # faster, docs/planner.md, and its ~1e-7 m errors cannot change which sample is best in any way
        # that matters at a 0.01 m reach tolerance); q* is returned in the rooting's dtype
        same = rooting.dtype == self.fk_dtype
        self._fk = rooting if same else Rooting(rooting.agent, rooting.pivot, dtype=self.fk_dtype)
        self.vertices = tuple(vertices)
        self.weights = weights
        self.stages = [_Stage(self._fk, i, self.vertices) for i in range(len(rooting.chains))]

    # --- NPRS ------------------------------------------------------------------------------

    def nprs(
        self, q: np.ndarray, pivot: np.ndarray, *, task: Goals, side: np.ndarray, rng: np.random.Generator,
        n_samples: int = 10_000,
    ) -> np.ndarray:
        """No-prior random sampling (report 3.4): the best of ``n_samples`` poses per stage.

        ``q`` (B, n) is the current pose (it places the q_0 window and unwraps the other
        chains' joint 0); ``side`` (B,) is +1/-1. Returns q* (B, n).
        """
        r = self.rooting
        q = np.asarray(q, dtype=r.dtype)
        side = np.broadcast_to(np.asarray(side), q.shape[:1])
        q_star = q.copy()
        for stage in self.stages:
            fk = self.fk_dtype
            samples = rng.random((n_samples, stage.dofs.stop - stage.dofs.start), dtype=fk)  # U[0, 1)
            u0 = samples[:, 0].copy()
            samples *= (stage.hi - stage.lo).astype(fk)
            samples += stage.lo.astype(fk)
            q0_cur = q[:, stage.dofs.start]
            if stage.chain == 0:
                for sd in (1, -1):
                    agents = np.flatnonzero(side == sd)
                    if agents.size == 0:
                        continue
                    lo, hi = q0_window(sd)
                    samples[:, 0] = lo + u0 * (hi - lo)
                    best = self._rank_shared(stage, samples, q_star=q_star, pivot=pivot, task=task, agents=agents)
                    q_star[agents, stage.dofs] = samples[best]
                    q_star[agents, stage.dofs.start] += window_base(q0_cur[agents], sd)
            else:
                agents = np.arange(q.shape[0])
                best = self._rank_shared(stage, samples, q_star=q_star, pivot=pivot, task=task, agents=agents)
                q_star[:, stage.dofs] = samples[best]
                q_star[:, stage.dofs.start] = nearest_branch(samples[best, 0], q0_cur)
        return r.clamp(q_star)  # float32 draws may sit a rounding error outside a range

    def _rank_shared(
        self, stage: _Stage, samples: np.ndarray, *, q_star: np.ndarray, pivot: np.ndarray, task: Goals,
        agents: np.ndarray,
    ) -> np.ndarray:
        """Index of the best shared sample for each of ``agents``."""
        w, fk = self.weights, self.fk_dtype
        ex, ey = self._fk.chain_link_vectors(samples, stage.chain)
        X, Y = ex @ stage.target_rows.T, ey @ stage.target_rows.T  # (K, T_s)
        cx, cy = ex @ stage.com_row, ey @ stage.com_row  # (K,)
        wcx, wcy = (w.com_x * cx).astype(fk), (w.com_y * cy).astype(fk)
        base = self._base(stage, q_star[agents], pivot[agents])
        if self.native:
            from stick_mj.planning.planner_kernels import rank_shared

            goals = task.goals[agents][:, stage.targets] - base[:, None, :]
            cb = w.com_x * (base[:, 0] - task.com_target_x[agents])
            return rank_shared(X, Y, wcx=wcx, wcy=wcy, goals=goals, cb=cb, w_end=w.end)
        # w^2 |r_k - g_b|^2 = [x_k, y_k, |r_k|^2, 1] . w^2 [-2 gx_b, -2 gy_b, 1, |g_b|^2]: one
        # matrix product per target gives every (agent, sample) distance (the squared form
        # loses ~1e-7 m^2 to rounding, far below the reach tolerance)
        feats = [np.stack([X[:, k], Y[:, k], X[:, k] ** 2 + Y[:, k] ** 2, np.ones_like(X[:, k])], axis=1)
                 for k in range(X.shape[1])]
        best = np.empty(agents.size, dtype=np.intp)
        step = max(1, _CHUNK // samples.shape[0])
        w2 = w.end * w.end
        for a in range(0, agents.size, step):
            sl = slice(a, a + step)
            b, idx = base[sl], agents[sl]
            cost = wcx[None, :] + (w.com_x * (b[:, 0] - task.com_target_x[idx])).astype(fk)[:, None]
            np.abs(cost, out=cost)
            cost += wcy  # c_y - p_y = base_y - p_y + cy: only cy varies within an agent
            for k, t in enumerate(stage.targets):
                g = (task.goals[idx, t] - b).astype(fk)
                coef = np.stack([-2.0 * w2 * g[:, 0], -2.0 * w2 * g[:, 1], np.full(len(g), w2, dtype=fk),
                                 w2 * (g * g).sum(axis=1)], axis=1).astype(fk)
                d = coef @ feats[k].T
                np.maximum(d, 0.0, out=d)
                np.sqrt(d, out=d)
                cost += d
            best[sl] = np.argmin(cost, axis=-1)
        return best

    # --- CSRS ------------------------------------------------------------------------------

    def csrs(
        self, q: np.ndarray, pivot: np.ndarray, *, task: Goals, side: np.ndarray, rng: np.random.Generator,
        n_samples: int = 10_000, radius: float = 3.0, rounds: int = 3, shrink: float = 0.5,
    ) -> np.ndarray:
        """Current-state random sampling (report 3.5), ``rounds`` rounds around the best."""
        r = self.rooting
        q = np.asarray(q, dtype=r.dtype)
        B = q.shape[0]
        side = np.broadcast_to(np.asarray(side), (B,))
        q_star = q.copy()
        for stage in self.stages:
            d0 = stage.dofs.start
            centre = q[:, stage.dofs].astype(float)
            lo = np.broadcast_to(stage.clip_lo, centre.shape).copy()
            hi = np.broadcast_to(stage.clip_hi, centre.shape).copy()
            if stage.chain == 0:
                base = window_base(q[:, d0], side)
                w = np.array([q0_window(s) for s in side])
                lo[:, 0], hi[:, 0] = base + w[:, 0], base + w[:, 1]
                # keep the current angle a candidate even when it lies outside the window
                centre[:, 0] = np.clip(centre[:, 0], lo[:, 0], hi[:, 0])
            m = radius
            for _ in range(rounds):
                u = rng.uniform(-m, m, (B, n_samples, centre.shape[1]))
                cand = np.clip(centre[:, None, :] + u, lo[:, None, :], hi[:, None, :])
                cand[:, 0] = centre
                best = self._rank_own(stage, cand, q_star, pivot, task)
                centre = cand[np.arange(B), best]
                m *= shrink
            q_star[:, stage.dofs] = centre
        return r.clamp(q_star)  # float32 draws may sit a rounding error outside a range

    def _rank_own(
        self, stage: _Stage, cand: np.ndarray, q_star: np.ndarray, pivot: np.ndarray, task: Goals
    ) -> np.ndarray:
        """Index of the best of each agent's own candidates ``cand`` (B, K, n_s)."""
        ex, ey = self._fk.chain_link_vectors(cand.astype(self.fk_dtype), stage.chain)
        X, Y = ex @ stage.target_rows.T, ey @ stage.target_rows.T  # (B, K, T_s)
        cx, cy = ex @ stage.com_row, ey @ stage.com_row  # (B, K)
        base = self._base(stage, q_star, pivot)
        cost = self._cost(stage, X, Y=Y, cx=cx, cy=cy, base=base, task=task, agents=np.arange(cand.shape[0]))
        return np.argmin(cost, axis=-1)

    # --- shared ----------------------------------------------------------------------------

    def _base(self, stage: _Stage, q_star: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """Position of the stage's base vertex (B, 2), from the earlier stages' choice."""
        if stage.base_vertex == 0:
            return np.asarray(pivot, dtype=self.fk_dtype)
        return self.rooting.point(q_star, pivot, stage.base_vertex).astype(self.fk_dtype)

    def _cost(
        self, stage: _Stage, X: np.ndarray, *, Y: np.ndarray, cx: np.ndarray, cy: np.ndarray, base: np.ndarray,
        task: Goals, agents: np.ndarray,
    ) -> np.ndarray:
        """S for every (agent, sample) pair, ``(b, K)``; per-agent constants are dropped."""
        w, fk = self.weights, self.fk_dtype
        cost = w.com_x * np.abs(cx + (base[:, 0] - task.com_target_x[agents]).astype(fk)[:, None])
        cost += w.com_y * cy  # c_y - p_y = base_y - p_y + cy: only cy varies within an agent
        for k, t in enumerate(stage.targets):
            gx = (task.goals[agents, t, 0] - base[:, 0]).astype(fk)[:, None]
            gy = (task.goals[agents, t, 1] - base[:, 1]).astype(fk)[:, None]
            dx = X[..., k] - gx
            dy = Y[..., k] - gy
            dx *= dx
            dy *= dy
            dx += dy
            np.sqrt(dx, out=dx)
            dx *= w.end
            cost += dx
        return cost
