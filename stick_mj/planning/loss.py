"""The planner's loss and its exact gradient (report 3.2).

For a batch of agents seen from one :class:`~stick_mj.world.kinematics.Rooting`, with pivot ``p``
and targets ``(vertex v_t, goal g_t)``::

    L(q) = end_gain * sum_t |g_t - v_t(q)|^2 + com_x_gain * (c_x(q) - x*)^2 + com_y_gain * (c_y(q) - p_y)

with ``c`` the centre of mass discounted by ``com_discount ** depth`` (1: the exact COM), ``x*``
by default the midpoint of the pivot and the reaching goal, and ``c_y`` relative to the pivot.
:meth:`Loss.terms` returns the three gradient terms unscaled (``J^T (g - v)`` summed over
targets, ``d (c_x - x*)^2 / dq``, ``d c_y / dq``), as the update laws of
:mod:`stick_mj.planning.planner` use them separately. Shapes: ``q`` ``(B, n)``, ``pivot``
``(B, 2)``, goals ``(B, T, 2)``, COM-x target ``(B,)``. Why each term is as it is (the discount,
the report's sign typo, the pivot-relative height) and where the original differs:
docs/planner.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stick_mj.world.kinematics import Rooting

LIMIT_TOLERANCE = 1e-3
"""A joint this close to a limit (rad) counts as at it for the projected end term."""


@dataclass(frozen=True)
class LossWeights:
    """Weights of L. Defaults: the original's COM-x gain 0.1 and COM-y gain 0.1 (its NPRS/CSRS update law)."""

    end_gain: float = 1.0
    com_x_gain: float = 0.1
    com_y_gain: float = 0.1
    com_discount: float = 1.0


def link_depths(rooting: Rooting) -> np.ndarray:
    """Number of links between the pivot and each link (0 for links touching the pivot)."""
    return (rooting.P[rooting.link_start] != 0).sum(axis=1)


def com_discount_weights(rooting: Rooting, com_discount: float) -> np.ndarray:
    """The discounted COM row ``w'`` for ``d_l = com_discount ** depth_l``."""
    return rooting.discounted_com_weights(float(com_discount) ** link_depths(rooting))


@dataclass
class Goals:
    """What a batch of agents is asked to do: put ``vertices[t]`` on ``goals[:, t]``.

    ``com_target_x`` is ``x*``, the COM-x target, one per agent.
    """

    vertices: tuple[int, ...]
    goals: np.ndarray  # (B, T, 2)
    com_target_x: np.ndarray  # (B,)


def make_goals(
    rooting: Rooting,
    targets: list[tuple[int | str, np.ndarray]],
    pivot: np.ndarray,
    com_target_x: np.ndarray | None = None,
) -> Goals:
    """Build a task from ``(vertex index or node name, goal (B, 2))`` pairs.

    The COM-x target defaults to the midpoint of the pivot and the **last** target's goal
    (list the reaching effector last, e.g. ``[(neck, neck_goal), (hand, hand_goal)]``).
    """
    if not targets:
        raise ValueError("a task needs at least one target")
    pivot = np.asarray(pivot, dtype=rooting.dtype)
    vertices = tuple(rooting.vertex_of[v] if isinstance(v, str) else int(v) for v, _ in targets)
    goals = np.stack([np.broadcast_to(np.asarray(g, dtype=rooting.dtype), pivot.shape) for _, g in targets], axis=-2)
    if com_target_x is None:
        com_target_x = 0.5 * (pivot[..., 0] + goals[..., -1, 0])
    return Goals(vertices, np.ascontiguousarray(goals), np.asarray(com_target_x, dtype=rooting.dtype))


@dataclass
class LossTerms:
    """Values and unscaled gradient terms of L for a batch (see the module docstring)."""

    end: np.ndarray  # (B,) sum_t |g_t - v_t|^2
    com_x: np.ndarray  # (B,) (c_x - x*)^2
    com_y: np.ndarray  # (B,) c_y - p_y
    end_descent: np.ndarray  # (B, n) sum_t J_t^T (g_t - v_t)
    com_x_grad: np.ndarray  # (B, n) d (c_x - x*)^2 / dq
    com_y_grad: np.ndarray  # (B, n) d c_y / dq
    points: np.ndarray  # (B, T, 2) positions of the target vertices
    com: np.ndarray  # (B, 2) discounted COM


class Loss:
    """L for one rooting and one tuple of target vertices, with precomputed rows."""

    def __init__(self, rooting: Rooting, weights: LossWeights, vertices: tuple[int, ...]):
        self.rooting = rooting
        self.weights = weights
        self.vertices = tuple(vertices)
        self.com_row = com_discount_weights(rooting, weights.com_discount)
        self.rows = np.ascontiguousarray(np.vstack([rooting.P[list(self.vertices)], self.com_row[None]]))
        self._target_rows = np.ascontiguousarray(self.rows[:-1])
        # each target's row restricted to the links of its own chain: the VJP through these
        # moves only that chain's joints (see ``descent``'s ``own_chain``)
        own = np.zeros_like(self._target_rows)
        for t, v in enumerate(self.vertices):
            if v:
                s = rooting.chains[rooting.vertex_chain(v)].dofs
                own[t, s] = self._target_rows[t, s]
        self._own_rows = own
        self._com_rows = np.ascontiguousarray(self.rows[-1:])
        self._ones = np.ones((rooting.n, 1), dtype=rooting.dtype)
        self._limits: tuple = ()  # (lo, hi, shape, lo + tol, hi - tol) of the last descent's bounds

    @property
    def target_rows(self) -> np.ndarray:
        """The target vertices' rows on the link vectors, ``(T, n)``."""
        return self._target_rows

    @property
    def own_rows(self) -> np.ndarray:
        """The target rows restricted to each target's own chain (``descent``'s ``own_chain``)."""
        return self._own_rows

    def _tolerant_limits(self, bounds: tuple[np.ndarray, np.ndarray], shape: tuple[int, ...]
                         ) -> tuple[np.ndarray, np.ndarray]:
        """``lo + LIMIT_TOLERANCE`` and ``hi - LIMIT_TOLERANCE`` at full size ``shape``, cached
        while the same (constant) bound arrays come back: numpy is several times slower on
        ``(B, n) op (n,)`` than on two ``(B, n)`` arrays."""
        lo, hi = bounds
        c = self._limits
        if not c or c[0] is not lo or c[1] is not hi or c[2] != shape:
            c = self._limits = (lo, hi, shape, np.ascontiguousarray(np.broadcast_to(lo + LIMIT_TOLERANCE, shape)),
                                np.ascontiguousarray(np.broadcast_to(hi - LIMIT_TOLERANCE, shape)))
        return c[3], c[4]

    def terms(self, q: np.ndarray, pivot: np.ndarray, task: Goals) -> LossTerms:
        r = self.rooting
        ex, ey, X, Y = r.row_fk(q, self.rows)
        px, py = pivot[..., 0:1], pivot[..., 1:2]
        points = np.stack([X[..., :-1] + px, Y[..., :-1] + py], axis=-1)
        com = np.stack([X[..., -1] + px[..., 0], Y[..., -1] + py[..., 0]], axis=-1)
        res = task.goals - points  # (B, T, 2)
        end_descent = r.row_vjp(ex, ey, self._target_rows, res[..., 0], res[..., 1])
        dx = com[..., 0] - task.com_target_x
        ones = np.ones_like(dx)[..., None]
        com_x_grad = r.row_vjp(ex, ey, self._com_rows, 2.0 * dx[..., None], 0.0 * ones)
        com_y_grad = r.row_vjp(ex, ey, self._com_rows, 0.0 * ones, ones)
        return LossTerms(
            end=(res * res).sum(axis=(-1, -2)),
            com_x=dx * dx,
            com_y=com[..., 1] - pivot[..., 1],
            end_descent=end_descent,
            com_x_grad=com_x_grad,
            com_y_grad=com_y_grad,
            points=points,
            com=com,
        )

    def value(self, q: np.ndarray, pivot: np.ndarray, task: Goals) -> np.ndarray:
        """L, ``(B,)``."""
        w = self.weights
        t = self.terms(q, pivot, task)
        return w.end_gain * t.end + w.com_x_gain * t.com_x + w.com_y_gain * t.com_y

    def value_and_grad(self, q: np.ndarray, pivot: np.ndarray, task: Goals) -> tuple[np.ndarray, np.ndarray]:
        """``(L (B,), dL/dq (B, n))``."""
        w = self.weights
        t = self.terms(q, pivot, task)
        value = w.end_gain * t.end + w.com_x_gain * t.com_x + w.com_y_gain * t.com_y
        grad = -2.0 * w.end_gain * t.end_descent + w.com_x_gain * t.com_x_grad + w.com_y_gain * t.com_y_grad
        return value, grad

    def descent(
        self,
        q: np.ndarray,
        pivot: np.ndarray,
        *,
        task: Goals,
        end_gain: float | np.ndarray,
        end_step: float | None,
        com_x_gain: float | np.ndarray,
        com_y_gain: float | np.ndarray,
        com_y_hinge: bool = False,
        bounds: tuple[np.ndarray, np.ndarray] | None = None,
        own_chain: bool = False,
    ) -> np.ndarray:
        """The hot path of the local phase: one fused pass for

            end_gain * u - com_x_gain * d(c_x - x*)^2/dq - com_y_gain * d c_y/dq,

        where ``u = J^T (g - v)`` summed over targets, rescaled to norm ``end_step`` when
        ``end_step`` is given (the original's ``0.01 / |J^T|`` normalisation). Gains may be
        scalars or ``(B,)`` arrays (e.g. a per-agent tick-dependent schedule). With
        ``com_y_hinge`` the COM-y gain is multiplied by ``max(c_y - p_y, 0)`` (the original's
        plain-GD law: push the COM down only while it is above the pivot). With ``bounds =
        (lo, hi)`` the end term is *projected* before it is rescaled: components pushing a
        joint within ``LIMIT_TOLERANCE`` of its limit further out are dropped, so the normalised step goes
        into the joints that can move (otherwise the q clamp eats part of a fixed-size step).
        With ``own_chain`` each target drives only the joints of the chain it lies on (the
        original couple: each arm chases its own goal, the holding arm the neck goal, the
        reaching arm the hand goal); this is not the gradient of L for a tree, but it keeps
        a hand goal reachable whenever the neck is within reach, wherever the neck ends up.
        """
        r = self.rooting
        ex, ey, X, Y = r.row_fk(q, self.rows)
        res_x = task.goals[..., 0] - X[..., :-1] - pivot[..., 0:1]
        res_y = task.goals[..., 1] - Y[..., :-1] - pivot[..., 1:2]
        u = r.row_vjp(ex, ey, self._own_rows if own_chain else self._target_rows, res_x, res_y)
        if bounds is not None:
            lo_in, hi_in = self._tolerant_limits(bounds, u.shape)
            # drop u < 0 at a lower limit and u > 0 at an upper one: max(u, 0) / min(u, 0) there
            np.maximum(u, 0.0, out=u, where=q <= lo_in)
            np.minimum(u, 0.0, out=u, where=q >= hi_in)
        if end_step is not None:
            ones = self._ones if self._ones.dtype == u.dtype else self._ones.astype(u.dtype)
            norm = np.sqrt((u * u) @ ones)  # faster than a short-axis sum
            u *= end_step / np.maximum(norm, 1e-12)
        if isinstance(end_gain, np.ndarray) and end_gain.ndim:  # not np.ndim: much slower on a float
            u *= end_gain.astype(u.dtype, copy=False)[..., None]
        elif end_gain != 1.0:  # x * 1.0 == x exactly: skip the pass
            u *= end_gain
        dx = X[..., -1] + pivot[..., 0] - task.com_target_x
        gx = -2.0 * np.asarray(com_x_gain, dtype=u.dtype) * dx
        gy = -np.asarray(com_y_gain, dtype=u.dtype)
        if gy.shape != dx.shape:
            gy = np.broadcast_to(gy, dx.shape)
        if com_y_hinge:
            gy = gy * np.maximum(Y[..., -1], 0.0)
        u += r.row_vjp(ex, ey, self._com_rows, gx[..., None], gy[..., None])
        return u
