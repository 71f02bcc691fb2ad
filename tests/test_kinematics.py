"""Rooting: FK, COM and Jacobians against finite differences, the pivot switch, float32."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.world.agents import chain4, chain_n, two_arm
from stick_mj.world.kinematics import Rooting

AGENTS = [chain_n(n) for n in range(1, 9)] + [chain4(), two_arm()]


def _fd(f, q, eps=1e-6):
    cols = []
    for j in range(q.shape[-1]):
        dq = np.zeros(q.shape[-1])
        dq[j] = eps
        cols.append((f(q + dq) - f(q - dq)) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("agent", AGENTS, ids=lambda a: a.name)
@pytest.mark.parametrize("pivot_index", [0, -1])
def test_jacobians_match_finite_differences(agent, pivot_index):
    r = Rooting(agent, agent.effectors[pivot_index])
    rng = np.random.default_rng(1)
    q = rng.uniform(-2, 2, (3, r.n))
    p = rng.normal(size=(3, 2))
    for v in range(1, r.n_vertices):
        np.testing.assert_allclose(r.jacobian(q, v), _fd(lambda x, v=v: r.point(x, p, v), q), atol=1e-8)
    np.testing.assert_allclose(r.com_jacobian(q), _fd(lambda x: r.com(x, p), q), atol=1e-8)
    d = 0.5 ** np.arange(r.n)
    w = r.discounted_com_weights(d)
    np.testing.assert_allclose(
        r.discounted_com_jacobian(q, d),
        _fd(lambda x: p + np.einsum("l,...ld->...d", w, r.link_vectors(x)), q),
        atol=1e-8,
    )


@pytest.mark.parametrize("agent", AGENTS, ids=lambda a: a.name)
def test_row_fk_and_vjp_agree_with_dense(agent):
    r = Rooting(agent, agent.effectors[-1])
    rng = np.random.default_rng(2)
    q = rng.uniform(-2, 2, (4, r.n))
    rows = np.vstack([r.P[1:], r.com_weights[None]])
    ex, ey, X, Y = r.row_fk(q, rows)
    verts = r.vertices(q, np.zeros(2))
    np.testing.assert_allclose(X[:, :-1], verts[:, 1:, 0], atol=1e-12)
    np.testing.assert_allclose(Y[:, -1], r.com(q, np.zeros(2))[:, 1], atol=1e-12)
    gx, gy = rng.normal(size=X.shape), rng.normal(size=Y.shape)
    # the rows' dense Jacobians: vertices 1.. and the COM
    jacobians = [r.jacobian(q, v) for v in range(1, r.n_vertices)] + [r.com_jacobian(q)]
    dense = sum(gx[:, k, None] * J[:, 0] + gy[:, k, None] * J[:, 1] for k, J in enumerate(jacobians))
    np.testing.assert_allclose(r.row_vjp(ex, ey, rows, gx, gy), dense, atol=1e-10)


def test_com_is_mass_weighted_mean():
    agent = two_arm()
    r = Rooting(agent, "left_hand")
    q = np.array([0.3, 1.0, -0.7, 0.4])
    v = r.vertices(q, np.zeros(2))
    num = sum(r.masses[l] * 0.5 * (v[r.link_start[l]] + v[r.link_end[l]]) for l in range(r.n))
    num = num + agent.hand_mass * sum(v[r.effector_vertex[e]] for e in agent.effectors)
    np.testing.assert_allclose(r.com(q, np.zeros(2)), num / agent.total_mass, atol=1e-12)


def test_chain_com_row_of_single_chain_is_whole_body():
    r = Rooting(chain4(), "left_hand")
    np.testing.assert_allclose(r.chain_com_row(0), r.com_weights, atol=1e-12)


def chain_poses(angle: float) -> dict:
    """Hypothesis strategies of a chain of 1-6 links (``n``), a pose's first six angles within
    ``+-angle`` (``q``, the test takes as many as its rooting has) and a pivot (``px``, ``py``)."""
    return {"n": st.integers(1, 6), "q": st.lists(st.floats(-angle, angle), min_size=6, max_size=6),
            "px": st.floats(-2, 2), "py": st.floats(-2, 2)}


@settings(max_examples=40, deadline=None)
@given(**chain_poses(3.0))
def test_switch_twice_gives_back_vertices_and_clamps(n, q, px, py):
    for agent in (chain_n(n), two_arm()):
        a = Rooting(agent, agent.effectors[0])
        b = Rooting(agent, agent.effectors[-1])
        q0 = np.array(q[: a.n])
        p0 = np.array([px, py])
        q1, p1 = a.convert(q0, p0, b)
        q2, p2 = b.convert(q1, p1, a)
        va, vb = a.vertices(q0, p0), b.vertices(q1, p1)
        # same physical points in both rootings
        for node, i in a.vertex_of.items():
            np.testing.assert_allclose(vb[b.vertex_of[node]], va[i], atol=1e-9)
        np.testing.assert_allclose(a.vertices(q2, p2), va, atol=1e-9)
        np.testing.assert_allclose(p2, p0, atol=1e-12)
        # clamps: interior joints exactly back, joint 0 only shifted by multiples of 2 pi
        inner = ~a.first_joint
        np.testing.assert_allclose(q2[inner], q0[inner], atol=1e-9)
        k = (q2[a.first_joint] - q0[a.first_joint]) / (2 * math.pi)
        np.testing.assert_allclose(k, np.round(k), atol=1e-9)
        # clamps map onto clamps: a pose inside a's ranges is inside b's, and back
        qc = a.clamp(q0)
        qc1, _ = a.convert(qc, p0, b)
        qc2, _ = b.convert(qc1, p1, a)
        assert not b.violations(qc1).any() and not a.violations(qc2).any()
        if len(agent.chains) == 1:
            flip = lambda lo, hi: (np.r_[-np.inf, -hi[1:][::-1]], np.r_[np.inf, -lo[1:][::-1]])  # noqa: E731
            np.testing.assert_array_equal(flip(a.lo, a.hi)[0], b.lo)
            np.testing.assert_array_equal(flip(*flip(a.lo, a.hi))[1], a.hi)


def test_switch_transforms_clamps_as_report():
    a = Rooting(chain4(), "left_hand")
    b = Rooting(chain4(), "right_hand")
    # report 3.7 / original: [(-inf, inf), (-max_{n-1}, -min_{n-1}), ..., (-max_1, -min_1)]
    np.testing.assert_allclose(b.lo[1:], -a.hi[1:][::-1])
    np.testing.assert_allclose(b.hi[1:], -a.lo[1:][::-1])
    q = np.array([-2.0, 0.3, 1.0, 0.2])
    q1, _ = a.convert(q, np.zeros(2), b)
    np.testing.assert_allclose(q1, [q.sum() - math.pi, -q[3], -q[2], -q[1]], atol=1e-12)
    # a pose inside a's clamps is inside b's clamps
    assert not b.violations(q1).any()


def test_float32_option():
    r64 = Rooting(two_arm(), "left_hand")
    r32 = Rooting(two_arm(), "left_hand", dtype=np.float32)
    q = np.random.default_rng(3).uniform(-2, 2, (5, 4))
    v32 = r32.vertices(q.astype(np.float32), np.zeros(2, np.float32))
    assert v32.dtype == np.float32
    np.testing.assert_allclose(v32, r64.vertices(q, np.zeros(2)), atol=1e-5)
    ex, ey, X, Y = r32.row_fk(q.astype(np.float32), r32.P)
    assert X.dtype == np.float32


@settings(max_examples=60, deadline=None)
@given(**chain_poses(4.0))
def test_one_pose_and_a_batch_give_the_same_floats(n, q, px, py):
    """The single-pose fast path of ``com`` / ``point`` (the hanging climber's pose searches call
    it ~10^5 times a move) sums in the batched einsum's order: bitwise the same results, so a
    climb does not depend on which path a caller took."""
    for agent in (chain_n(n), two_arm()):
        r = Rooting(agent, agent.effectors[-1])
        q0, pivot = np.array(q[: r.n]), np.array([px, py])
        assert np.array_equal(r.com(q0, pivot), r.com(q0[None], pivot)[0])
        for vertex in range(len(r.P)):
            assert np.array_equal(r.point(q0, pivot, vertex), r.point(q0[None], pivot, vertex)[0])
            assert np.array_equal(r.jacobian(q0, vertex), r.jacobian(q0[None], vertex)[0])
        assert np.array_equal(r.link_vectors(q0), r.link_vectors(q0[None])[0])
