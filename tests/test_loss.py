"""The loss L: exact gradient for N = 1..8 and trees, the discount, the midpoint target."""

import numpy as np
import pytest

from stick_mj.planning.loss import Loss, LossWeights, com_discount_weights, make_goals
from stick_mj.world.agents import chain_n, two_arm
from stick_mj.world.kinematics import Rooting

AGENTS = [chain_n(n) for n in range(1, 9)] + [two_arm()]


def _setup(agent, B=4, seed=0):
    r = Rooting(agent, agent.effectors[-1])
    rng = np.random.default_rng(seed)
    q = rng.uniform(-2, 2, (B, r.n))
    pivot = rng.normal(size=(B, 2))
    targets = [(agent.effectors[0], rng.normal(size=(B, 2)))]
    if "neck" in r.vertex_of:
        targets.insert(0, ("neck", rng.normal(size=(B, 2))))
    return r, q, pivot, make_goals(r, targets, pivot)


@pytest.mark.parametrize("agent", AGENTS, ids=lambda a: a.name)
@pytest.mark.parametrize("discount", [1.0, 0.5])
def test_gradient_matches_finite_differences(agent, discount):
    r, q, pivot, task = _setup(agent)
    loss = Loss(r, LossWeights(end_gain=1.3, com_x_gain=0.7, com_y_gain=0.4, com_discount=discount), task.vertices)
    _, grad = loss.value_and_grad(q, pivot, task)
    eps = 1e-6
    fd = np.zeros_like(q)
    for j in range(r.n):
        dq = np.zeros(r.n)
        dq[j] = eps
        fd[:, j] = (loss.value(q + dq, pivot, task) - loss.value(q - dq, pivot, task)) / (2 * eps)
    np.testing.assert_allclose(grad, fd, atol=1e-7)


@pytest.mark.parametrize("agent", AGENTS, ids=lambda a: a.name)
def test_fused_descent_equals_terms(agent):
    r, q, pivot, task = _setup(agent, seed=1)
    loss = Loss(r, LossWeights(), task.vertices)
    t = loss.terms(q, pivot, task)
    ky = np.linspace(0.1, 0.5, q.shape[0])
    d = loss.descent(q, pivot, task=task, end_gain=2.0, end_step=None, com_x_gain=0.3, com_y_gain=ky)
    np.testing.assert_allclose(d, 2.0 * t.end_descent - 0.3 * t.com_x_grad - ky[:, None] * t.com_y_grad, atol=1e-12)
    # normalised end term has the requested norm
    d = loss.descent(q, pivot, task=task, end_gain=1.0, end_step=0.01, com_x_gain=0.0, com_y_gain=0.0)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 0.01, rtol=1e-9)
    # hinge: no COM-y push while the COM is below the pivot
    d_h = loss.descent(q, pivot, task=task, end_gain=0.0, end_step=None, com_x_gain=0.0, com_y_gain=1.0,
                       com_y_hinge=True)
    below = t.com_y < 0
    np.testing.assert_allclose(d_h[below], 0.0)
    np.testing.assert_allclose(d_h[~below], -(t.com_y[~below, None] * t.com_y_grad[~below]), atol=1e-12)


def test_com_target_is_midpoint_and_com_y_relative_to_pivot():
    r, q, pivot, task = _setup(chain_n(3))
    np.testing.assert_allclose(task.com_target_x, 0.5 * (pivot[:, 0] + task.goals[:, -1, 0]))
    loss = Loss(r, LossWeights(end_gain=0.0, com_x_gain=0.0, com_y_gain=1.0), task.vertices)
    lifted = loss.value(q, pivot + [0.0, 5.0], make_goals(r, [(task.vertices[0], task.goals[:, 0] + [0, 5])],
                                                          pivot + [0.0, 5.0]))
    np.testing.assert_allclose(lifted, loss.value(q, pivot, task), atol=1e-12)


def test_discount_weights_far_links_less():
    r = Rooting(chain_n(4), "left_hand")
    w1 = com_discount_weights(r, 1.0)
    w5 = com_discount_weights(r, 0.5)
    np.testing.assert_allclose(w1, r.com_weights)
    ratio = w5 / w1
    assert np.all(np.diff(ratio) < 0)  # the farther the link, the smaller its COM share
