"""NPRS and CSRS: windows, seeding, shared-sample batching, CSRS never worse."""

import math

import numpy as np
import pytest

from stick_mj.planning.loss import make_goals
from stick_mj.planning.sampling import (
    LEFT_WINDOW,
    RIGHT_WINDOW,
    Sampler,
    SampleWeights,
    window_base,
)
from stick_mj.world.agents import chain4, two_arm
from stick_mj.world.kinematics import Rooting


def _cost(sampler, q, pivot, task):
    """The sampling loss S of full poses, computed from Rooting directly (independent path)."""
    r, w = sampler.rooting, sampler.weights
    d = sum(np.linalg.norm(r.point(q, pivot, v) - task.goals[:, t], axis=-1) for t, v in enumerate(task.vertices))
    c = r.com(q, pivot)
    return w.end * d + w.com_x * np.abs(c[:, 0] - task.com_target_x) + w.com_y * (c[:, 1] - pivot[:, 1])


def test_window_bases_are_the_originals():
    q0 = np.array([-7.0, -1.0, 0.0, 2.0, 4.0, 9.0])
    np.testing.assert_allclose(window_base(q0, 1), 2 * math.pi * np.floor((q0 + math.pi) / (2 * math.pi)))
    np.testing.assert_allclose(window_base(q0, -1), 2 * math.pi * np.floor(q0 / (2 * math.pi)))


def _chain4_case(B=3, seed=0):
    r = Rooting(chain4(), "left_hand")
    rng = np.random.default_rng(seed)
    q = np.tile([-2.0, 0.0, 2.0, 0.0], (B, 1)) + [[2 * math.pi * k, 0, 0, 0] for k in range(B)]
    pivot = rng.normal(size=(B, 2)) * 0.1
    goal = pivot + rng.uniform([-0.2, -0.3], [0.6, 0.6], (B, 2))
    return r, q, pivot, make_goals(r, [("right_hand", goal)], pivot)


def test_nprs_respects_window_and_clamps_and_seed():
    r, q, pivot, task = _chain4_case()
    s = Sampler(r, task.vertices)
    side = np.array([1, -1, 1])
    q1 = s.nprs(q, pivot, task=task, side=side, rng=np.random.default_rng(5), n_samples=2000)
    q2 = s.nprs(q, pivot, task=task, side=side, rng=np.random.default_rng(5), n_samples=2000)
    np.testing.assert_array_equal(q1, q2)
    assert not r.violations(q1).any()
    for b in range(3):
        lo, hi = LEFT_WINDOW if side[b] > 0 else RIGHT_WINDOW
        rel = q1[b, 0] - window_base(q[b, 0], side[b])
        assert lo <= rel <= hi


def test_nprs_shared_batch_equals_single_agents_and_beats_random():
    r, q, pivot, task = _chain4_case(B=4, seed=2)
    s = Sampler(r, task.vertices)
    side = np.ones(4, dtype=int)
    batch = s.nprs(q, pivot, task=task, side=side, rng=np.random.default_rng(7), n_samples=3000)
    for b in range(4):
        sub = make_goals(r, [("right_hand", task.goals[b : b + 1, 0])], pivot[b : b + 1])
        one = s.nprs(q[b : b + 1], pivot[b : b + 1], task=sub, side=side[b : b + 1], rng=np.random.default_rng(7),
                     n_samples=3000)
        np.testing.assert_allclose(one[0], batch[b], atol=1e-12)
    # the winner is at least as good as any of another seed's samples evaluated independently
    other = s.nprs(q, pivot, task=task, side=side, rng=np.random.default_rng(8), n_samples=50)
    assert np.all(_cost(s, batch, pivot, task) <= _cost(s, other, pivot, task) + 1e-5)
    # with reach only, 3000 samples of a 4R chain get within a few cm of a reachable goal
    reach = Sampler(r, task.vertices, SampleWeights(end=1.0, com_x=0.0, com_y=0.0))
    best = reach.nprs(q, pivot, task=task, side=side, rng=np.random.default_rng(7), n_samples=3000)
    d = np.linalg.norm(r.point(best, pivot, r.vertex_of["right_hand"]) - task.goals[:, 0], axis=1)
    assert np.all(d < 0.05)


def test_csrs_never_worse_than_current_and_more_rounds_help():
    r, q, pivot, task = _chain4_case(B=3, seed=3)
    s = Sampler(r, task.vertices)
    side = np.ones(3, dtype=int)
    start = r.clamp(q)
    c1 = s.csrs(start, pivot, task=task, side=side, rng=np.random.default_rng(0), n_samples=500, radius=3.0, rounds=1)
    c4 = s.csrs(start, pivot, task=task, side=side, rng=np.random.default_rng(0), n_samples=500, radius=3.0, rounds=4)
    # ranked in float32 (the default fk_dtype): "never worse" up to its rounding
    assert np.all(_cost(s, c1, pivot, task) <= _cost(s, start, pivot, task) + 1e-5)
    assert np.all(_cost(s, c4, pivot, task) <= _cost(s, c1, pivot, task) + 1e-5)
    assert not r.violations(c4).any()


def test_two_arm_staged_nprs_reaches_both_goals_and_unwraps_neck():
    r = Rooting(two_arm(), "left_hand")
    pivot = np.zeros((2, 2))
    hand = np.array([[0.5, 0.2], [0.3, -0.3]])
    neck = np.array([[0.25, -0.05], [0.2, -0.25]])
    q = np.array([[-1.5, 1.0, -1.5 + 4 * math.pi, 0.5]] * 2)
    task = make_goals(r, [("neck", neck), ("right_hand", hand)], pivot)
    s = Sampler(r, task.vertices, SampleWeights(end=10.0))
    qs = s.nprs(q, pivot, task=task, side=np.ones(2, dtype=int), rng=np.random.default_rng(0))
    assert np.all(np.linalg.norm(r.point(qs, pivot, r.vertex_of["neck"]) - neck, axis=1) < 0.03)
    assert np.all(np.linalg.norm(r.point(qs, pivot, r.vertex_of["right_hand"]) - hand, axis=1) < 0.03)
    assert np.all(np.abs(qs[:, 2] - q[:, 2]) <= math.pi + 1e-12)  # neck angle nearest the current one


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_float32_sampling(dtype):
    r = Rooting(chain4(), "left_hand", dtype=dtype)
    pivot = np.zeros((1, 2), dtype=dtype)
    task = make_goals(r, [("right_hand", np.array([[0.3, 0.3]]))], pivot)
    reach = Sampler(r, task.vertices, SampleWeights(end=1.0, com_x=0.0, com_y=0.0))
    qs = reach.nprs(np.zeros((1, 4), dtype), pivot, task=task, side=np.ones(1, int), rng=np.random.default_rng(0),
                    n_samples=5000)
    assert qs.dtype == dtype
    assert np.linalg.norm(r.point(qs, pivot, r.vertex_of["right_hand"]) - [0.3, 0.3]) < 0.05
