"""Batched forward kinematics of a tree of NR chains rooted at a pivot (report 1.1, 1.2, 3.2, 3.7).

A :class:`Rooting` is an agent seen from one pivot effector: every chain is oriented away
from the pivot and its joints are the planner's coordinates ``q`` (one per link). Within an
oriented chain, link ``m`` has the absolute angle

    theta_m = sum_{j <= m} q_j            (so theta = C q, C a 0/1 matrix per chain)

because each chain's joint 0 is absolute. The link vectors are ``e_l = l_l (cos theta_l,
sin theta_l)`` and every vertex is the pivot plus the link vectors on its path,
``v_k = p + sum_l P_kl e_l``. The whole-body centre of mass (link masses at link midpoints,
hand point masses at effectors) is also linear in the link vectors,
``com = p + sum_l w_l e_l``. Derivatives follow from ``d e_l / d theta_l = z x e_l =
l_l (-sin theta_l, cos theta_l)``:

    d v_k / d q_j = sum_l P_kl C_lj (z x e_l),      d com / d q_j = sum_l w_l C_lj (z x e_l).

Both are exact for any number of links and any tree; the COM one equals
``sum_{i >= j} (m_i / M) z x (mid_i - v_j)`` summed over the links j moves (the original's
recursion was wrong from the third joint on).

All functions broadcast over leading batch dimensions: ``q`` is ``(..., n)`` and ``pivot``
is ``(..., 2)`` (or ``(2,)``). Positions are in the wall plane, (x, y) = world (x, z).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from stick_mj.world.agents import Agent


@dataclass(frozen=True)
class OrientedChain:
    """A chain of the agent as the pivot sees it."""

    name: str
    agent_index: int  # index into agent.chains
    reversed: bool  # True when oriented end -> start of its declared direction
    start: str  # node at the oriented base
    end: str  # node at the oriented tip
    dofs: slice  # its joints (and links) in q
    parent: int  # index of the oriented chain whose tip is this chain's base, -1 at the pivot


class Rooting:
    """An agent re-rooted at a pivot effector, with the matrices of its kinematics."""

    def __init__(self, agent: Agent, pivot: str, dtype: type = np.float64):
        if pivot not in agent.effectors:
            raise ValueError(f"{pivot!r} is not an effector of {agent.name} ({', '.join(agent.effectors)})")
        self.agent = agent
        self.pivot = pivot
        self.dtype = np.dtype(dtype)
        self.chains = self._orient(agent, pivot)
        self.n = agent.n_links
        self._link_parameters()
        self._angle_matrix()
        self._vertex_paths()
        self._mass_elements()
        self.com_weights = self.discounted_com_weights(np.ones(self.n))

    def _link_parameters(self) -> None:
        """Per-link lengths, masses, q ranges and rates in the oriented order (report 3.7:
        a reversed chain's joints and ranges are mirrored)."""
        agent = self.agent
        lengths, masses, lo, hi, rates, canonical = [], [], [], [], [], []
        offsets = np.cumsum([0] + [c.n for c in agent.chains])
        for oc in self.chains:
            c = agent.chains[oc.agent_index]
            order = range(c.n - 1, -1, -1) if oc.reversed else range(c.n)
            lengths += [c.lengths[m] for m in order]
            masses += [c.masses[m] for m in order]
            canonical += [int(offsets[oc.agent_index]) + m for m in order]
            if oc.reversed:
                # report 3.7: reversed joint i (i >= 1) is old joint n - i with range (-hi, -lo)
                ranges = [c.ranges[0]] + [(-c.ranges[c.n - i][1], -c.ranges[c.n - i][0]) for i in range(1, c.n)]
                rates += [c.rates[0]] + [c.rates[c.n - i] for i in range(1, c.n)]
            else:
                ranges = list(c.ranges)
                rates += list(c.rates)
            lo += [r[0] for r in ranges]
            hi += [r[1] for r in ranges]
        self.lengths = np.array(lengths, dtype=self.dtype)
        self.masses = np.array(masses, dtype=self.dtype)
        self.lo = np.array(lo, dtype=self.dtype)
        self.hi = np.array(hi, dtype=self.dtype)
        self.rates = np.array(rates, dtype=self.dtype)
        self.max_step = self.rates * agent.control_dt
        """Per-joint dq clamp per control tick, rad (report 3.1)."""
        self.canonical_link = np.array(canonical)
        """For each link here, its index in the canonical (agent-root) rooting."""

    def _angle_matrix(self) -> None:
        """``theta = q @ C.T``, ``C[l, j] = 1`` when j is in l's chain at or before l."""
        n = self.n
        C = np.zeros((n, n))
        first = np.zeros(n, dtype=bool)
        for oc in self.chains:
            s = oc.dofs
            first[s.start] = True
            C[s, s] = np.tril(np.ones((s.stop - s.start,) * 2))
        self.C = C.astype(self.dtype)
        self._C_t = np.ascontiguousarray(self.C.T)  # a contiguous operand: a faster small matmul
        self._tiled: dict[tuple[int, ...], np.ndarray] = {}  # see _tiled_lengths
        self.first_joint = first
        """True for each chain's absolute (always unbounded) joint 0."""

    def _vertex_paths(self) -> None:
        """Vertices: 0 is the pivot, then each oriented chain's vertices after its base; row
        ``P[k]`` marks the links on vertex k's path from the pivot."""
        n = self.n
        self.vertex_of: dict[str, int] = {self.pivot: 0}
        link_start = np.zeros(n, dtype=int)
        link_end = np.zeros(n, dtype=int)
        paths = [np.zeros(n)]
        for oc in self.chains:
            base = self.vertex_of[oc.start]
            for l in range(oc.dofs.start, oc.dofs.stop):
                link_start[l] = base
                row = paths[base].copy()
                row[l] = 1.0
                paths.append(row)
                base = len(paths) - 1
                link_end[l] = base
            self.vertex_of[oc.end] = base
        self.P = np.array(paths, dtype=self.dtype)
        self.n_vertices = len(paths)
        self.link_start = link_start
        self.link_end = link_end
        self.effector_vertex = {e: self.vertex_of[e] for e in self.agent.effectors}

    def _mass_elements(self) -> None:
        """Mass elements: each link (mass at its midpoint) and each hand (point mass at its
        effector), as weight rows on the link vectors, each owned by the link it rides on."""
        rows, element_mass, owner = [], [], []
        for l in range(self.n):
            row = self.P[self.link_start[l]].copy()
            row[l] += 0.5
            rows.append(row)
            element_mass.append(float(self.masses[l]))
            owner.append(l)
        for e in self.agent.effectors:
            v = self.vertex_of[e]
            rows.append(self.P[v])
            element_mass.append(self.agent.hand_mass)
            owner.append(int(np.flatnonzero(self.link_end == v)[0]) if v else 0)
        self._element_rows = np.array(rows)
        self._element_mass = np.array(element_mass)
        self._element_owner = np.array(owner)
        self.total_mass = float(self._element_mass.sum())

    def discounted_com_weights(self, discount: np.ndarray) -> np.ndarray:
        """COM weights with each mass element scaled by the discount of the link it rides on.

        ``discount = 1`` gives the exact whole-body COM weights ``w``. A discount below 1 on
        links far from the pivot makes them care less about the COM (report 3.2, Notes); the
        result is the exact gradient of the discounted COM ``p + sum_l w'_l e_l``.
        """
        share = self._element_mass * np.asarray(discount, dtype=float)[self._element_owner] / self.total_mass
        return (share @ self._element_rows).astype(self.dtype)

    @staticmethod
    def _orient(agent: Agent, pivot: str) -> list[OrientedChain]:
        touching: dict[str, list[int]] = {}
        for i, c in enumerate(agent.chains):
            touching.setdefault(c.start, []).append(i)
            touching.setdefault(c.end, []).append(i)
        out: list[OrientedChain] = []
        tip_of: dict[str, int] = {}
        seen: set[int] = set()
        queue = deque([pivot])
        offset = 0
        while queue:
            node = queue.popleft()
            for i in touching[node]:
                if i in seen:
                    continue
                seen.add(i)
                c = agent.chains[i]
                rev = c.end == node
                far = c.start if rev else c.end
                out.append(OrientedChain(c.name, i, rev, node, far, slice(offset, offset + c.n), tip_of.get(node, -1)))
                tip_of[far] = len(out) - 1
                offset += c.n
                queue.append(far)
        return out

    # --- forward kinematics ---------------------------------------------------------------

    def link_angles(self, q: np.ndarray) -> np.ndarray:
        """Absolute angle of every link, ``(..., n)``."""
        return q @ self.C.T

    def link_vectors(self, q: np.ndarray) -> np.ndarray:
        """Link vectors ``e_l``, ``(..., n, 2)``."""
        theta = self.link_angles(q)
        out = np.empty(theta.shape + (2,), dtype=np.result_type(theta, self.lengths))
        np.multiply(np.cos(theta), self.lengths, out=out[..., 0])
        np.multiply(np.sin(theta), self.lengths, out=out[..., 1])
        return out

    def _single(self, q: np.ndarray) -> bool:
        """Whether :meth:`_row_point` gives the batched path's exact floats for ``q``: one float64
        pose (in float32, einsum sums in another order)."""
        return self.dtype == np.float64 and isinstance(q, np.ndarray) and q.ndim == 1 and q.dtype == np.float64

    def _row_point(self, row: np.ndarray, q: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """``pivot + sum_l row_l e_l`` for one pose: the link vectors' components as two dot
        products (the same sums, in the same order, as the batched einsum; a fifth of its time,
        and the pose searches of the hanging climber call this ~10^5 times a move)."""
        theta = q @ self.C.T
        return np.asarray(pivot, dtype=self.dtype) + np.array(
            [row @ (np.cos(theta) * self.lengths), row @ (np.sin(theta) * self.lengths)])

    def reach(self, vertex: int) -> float:
        """The farthest ``vertex`` can be from the pivot, m: ``sum_l |P_vl| L_l``, every link on
        its path in line (joint ranges aside)."""
        return float(np.abs(self.P[vertex]) @ self.lengths)

    def vertices(self, q: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """Every vertex position, ``(..., n_vertices, 2)``; vertex 0 is the pivot."""
        return np.asarray(pivot, dtype=self.dtype)[..., None, :] + self.P @ self.link_vectors(q)

    def point(self, q: np.ndarray, pivot: np.ndarray, vertex: int) -> np.ndarray:
        """One vertex position, ``(..., 2)``."""
        if self._single(q):
            return self._row_point(self.P[vertex], q, pivot)
        return np.asarray(pivot, dtype=self.dtype) + np.einsum("l,...ld->...d", self.P[vertex], self.link_vectors(q))

    def com(self, q: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """Whole-body centre of mass, ``(..., 2)``."""
        if self._single(q):
            return self._row_point(self.com_weights, q, pivot)
        return np.asarray(pivot, dtype=self.dtype) + np.einsum(
            "l,...ld->...d", self.com_weights, self.link_vectors(q)
        )

    def inertia(self, q: np.ndarray) -> np.ndarray:
        """Moment of inertia about the pivot, ``(...)``, kg m^2: every mass element (link
        midpoints, hands) as a point, plus each link's own thin-rod ``m l^2 / 12``."""
        offsets = np.einsum("kl,...ld->...kd", self._element_rows, self.link_vectors(q))
        rods = float((self.masses * self.lengths ** 2).sum()) / 12.0
        return np.einsum("k,...kd,...kd->...", self._element_mass, offsets, offsets) + rods

    def inertia_gradient(self, q: np.ndarray) -> np.ndarray:
        """``d inertia / d q``, ``(n,)``: ``2 sum_k m_k o_k . d o_k / d q`` over the mass elements."""
        offsets = self._element_rows @ self.link_vectors(q)  # (k, 2)
        jacobians = self._jacobian(self._element_rows[:, None, :], q)  # (k, 2, n)
        return 2.0 * np.einsum("k,kd,kdn->n", self._element_mass, offsets, jacobians)

    def _jacobian(self, weights: np.ndarray, q: np.ndarray) -> np.ndarray:
        theta = self.link_angles(q)
        perp = np.empty(theta.shape[:-1] + (2, theta.shape[-1]), dtype=np.result_type(theta, self.lengths))
        np.multiply(-np.sin(theta), self.lengths, out=perp[..., 0, :])
        np.multiply(np.cos(theta), self.lengths, out=perp[..., 1, :])  # (..., 2, n)
        return (perp * weights) @ self.C  # (..., 2, n): sum_l w_l perp_l C_lj

    def jacobian(self, q: np.ndarray, vertex: int) -> np.ndarray:
        """``d v_vertex / d q``, ``(..., 2, n)``."""
        return self._jacobian(self.P[vertex], q)

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``d com / d q``, ``(..., 2, n)``."""
        return self._jacobian(self.com_weights, q)

    def discounted_com_jacobian(self, q: np.ndarray, discount: np.ndarray) -> np.ndarray:
        """Jacobian of the discounted COM (see :meth:`discounted_com_weights`), ``(..., 2, n)``."""
        return self._jacobian(self.discounted_com_weights(discount), q)

    # --- fused hot path: points linear in the link vectors ---------------------------------
    #
    # Every point the planner needs (a vertex, the COM, a discounted COM, a chain's own COM)
    # is ``pivot + sum_l r_l e_l`` for a *row* ``r`` of weights on the link vectors
    # (``P[v]`` for vertex v, ``com_weights`` for the COM). With ``ex, ey`` the link vector
    # components, a stack of rows ``R`` (k, n) gives the points' offsets from the pivot as
    # two matrix products, and a vector-Jacobian product needs no (…, 2, n) Jacobian at all:
    #
    #     sum_r (gx_r dX_r/dq_j + gy_r dY_r/dq_j) = sum_l C_lj (-ey_l (gx R)_l + ex_l (gy R)_l)
    #
    # which is the transpose of :meth:`_jacobian` applied to (gx, gy).

    def row_fk(self, q: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Link vector components and row points: ``(ex, ey, X, Y)``.

        ``ex, ey`` are ``(..., n)``; ``X, Y`` are ``(..., k)``, the offsets of the ``k`` row
        points from the pivot (add the pivot to get positions).
        """
        theta = q @ self._C_t
        lengths = self._tiled_lengths(theta.shape)
        ex = np.cos(theta)
        ex *= lengths
        ey = np.sin(theta, out=theta)
        ey *= lengths
        return ex, ey, ex @ rows.T, ey @ rows.T

    def _tiled_lengths(self, shape: tuple[int, ...]) -> np.ndarray:
        """The link lengths repeated to ``shape`` (..., n), cached per shape: numpy is several
        times slower on ``(B, n) * (n,)`` than on two ``(B, n)`` arrays (the broadcast's inner
        loop is only ``n`` long). The few most recent shapes are kept."""
        out = self._tiled.get(shape)
        if out is None:
            if len(self._tiled) >= 8:
                self._tiled.clear()
            out = self._tiled[shape] = np.ascontiguousarray(np.broadcast_to(self.lengths, shape))
        return out

    def row_vjp(self, ex: np.ndarray, ey: np.ndarray, rows: np.ndarray, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """``sum_r gx_r dX_r/dq + gy_r dY_r/dq``, ``(..., n)``, from :meth:`row_fk`'s ``ex, ey``.

        ``gx, gy`` are ``(..., k)`` cotangents of the ``k`` row points.
        """
        if rows.shape[0] == 1:  # one row (e.g. the COM): a broadcast beats a k = 1 matrix product
            return (ex * (gy * rows[0]) - ey * (gx * rows[0])) @ self.C
        return (ex * (gy @ rows) - ey * (gx @ rows)) @ self.C

    def chain_link_vectors(self, q_chain: np.ndarray, chain: int) -> tuple[np.ndarray, np.ndarray]:
        """Link vector components ``(ex, ey)`` of one oriented chain from its own joints only.

        Valid because every chain's joint 0 is absolute: a chain's link angles depend only on
        its own joints. ``q_chain`` is ``(..., n_chain)``; the results have the same shape.
        """
        s = self.chains[chain].dofs
        theta = q_chain @ self.C[s, s].T
        ex = np.cos(theta)
        ex *= self.lengths[s]
        np.sin(theta, out=theta)
        theta *= self.lengths[s]
        return ex, theta

    def chain_com_row(self, chain: int) -> np.ndarray:
        """Row (n,) of one oriented chain's own centre of mass (its links and the hands at its
        effectors), normalised to that chain's mass. Restricted to the chain's dofs it gives
        the chain COM's offset from the chain's base vertex."""
        s = self.chains[chain].dofs
        mine = (self._element_owner >= s.start) & (self._element_owner < s.stop)
        share = self._element_mass * mine
        return ((share / share.sum()) @ self._element_rows).astype(self.dtype)

    def base_vertex(self, chain: int) -> int:
        """Vertex index of an oriented chain's base (0, the pivot, for the first chain)."""
        return self.vertex_of[self.chains[chain].start]

    def vertex_chain(self, vertex: int) -> int:
        """Index of the oriented chain whose links carry ``vertex`` (vertex > 0)."""
        link = int(np.flatnonzero(self.link_end == vertex)[0])
        return next(i for i, oc in enumerate(self.chains) if oc.dofs.start <= link < oc.dofs.stop)

    # --- pivot switching (report 3.7) -----------------------------------------------------

    def convert(self, q: np.ndarray, pivot: np.ndarray, other: Rooting) -> tuple[np.ndarray, np.ndarray]:
        """The same pose in ``other``'s coordinates: ``(q_other, pivot_other)``.

        Links whose orientation flips get ``theta - pi`` (so one switch of a chain gives the
        report's ``q' = [sum(q) - pi, -q_{n-1}, ..., -q_1]``), then each chain's joints are
        the differences of consecutive link angles. Vertices are preserved exactly; switching
        back gives the same vertices and clamps, with q_0 shifted by -2 pi as in the original.
        """
        theta = self.link_angles(q)
        canonical = np.empty_like(theta)
        canonical[..., self.canonical_link] = theta
        mine = np.zeros(self.n, dtype=bool)
        mine[self.canonical_link] = self._flipped()
        theirs = np.zeros(self.n, dtype=bool)
        theirs[other.canonical_link] = other._flipped()
        canonical = canonical - math.pi * (mine != theirs)
        theta_other = canonical[..., other.canonical_link]
        q_other = theta_other.copy()
        q_other[..., 1:] -= theta_other[..., :-1]
        q_other[..., other.first_joint] = theta_other[..., other.first_joint]
        pivot_other = self.point(q, pivot, self.vertex_of[other.pivot])
        return q_other, pivot_other

    def _flipped(self) -> np.ndarray:
        """For each link here, whether it points against its declared (canonical) direction."""
        out = np.zeros(self.n, dtype=bool)
        for oc in self.chains:
            out[oc.dofs] = oc.reversed
        return out

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """Hard-clamp joints to their ranges (report 3.1)."""
        return np.clip(q, self.lo, self.hi)

    def clamp_step(self, dq: np.ndarray) -> np.ndarray:
        """Clamp each joint's change per tick to its rate limit (report 3.1, a per-joint box)."""
        return np.clip(dq, -self.max_step, self.max_step)

    def violations(self, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Joints outside their ranges, ``(..., n)`` bool."""
        return (q < self.lo - tol) | (q > self.hi + tol)
