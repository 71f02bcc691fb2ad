"""Planner: controllers by name, clamps, blend schedule, batching, pluggable local phase."""

import numpy as np
import pytest

from stick_mj.agents import chain4, two_arm
from stick_mj.exceptions import PlannerError
from stick_mj.kinematics import Rooting
from stick_mj.planner import CONTROLLERS, Planner, initial_pose, make_controller


def _chain4_planner(name, B=1, **kw):
    agent = chain4()
    r = Rooting(agent, "left_hand")
    p = Planner(r, make_controller(name, agent, **kw), batch=B)
    p.set_state(np.tile([-2.0, 0.0, 2.0, 0.0], (B, 1)), np.tile([0.0, -0.1], (B, 1)), 1)
    return p


@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_controller_reaches_a_near_goal_within_clamps(name):
    p = _chain4_planner(name)
    goal = np.array([[0.0, 0.0]])
    p.set_task([("right_hand", goal)])
    p.replan(np.random.default_rng(0))
    v = p.rooting.vertex_of["right_hand"]
    prev = p.q.copy()
    for _ in range(600):
        q = p.step()
        assert np.all(np.abs(q - prev) <= p.rooting.max_step + 1e-12)  # dq clamp
        assert not p.rooting.violations(q).any()  # q clamp
        prev = q.copy()
        if np.linalg.norm(p.rooting.point(q, p.pivot, v) - goal) < 0.01:
            break
    assert np.linalg.norm(p.rooting.point(p.q, p.pivot, v) - goal) < 0.01


def test_blend_schedule_and_replan_resets_ticks():
    p = _chain4_planner("nprs-gd")
    p.set_task([("right_hand", np.array([[0.3, 0.2]]))])
    p.replan(np.random.default_rng(0))
    alphas = []
    for _ in range(5):
        alphas.append(float(p.blend()[0]))
        p.step()
    np.testing.assert_allclose(alphas, (1.0 + np.arange(5)) ** -p.controller.blend_power)
    assert make_controller("nprs-gd", two_arm()).blend_power == 0.5  # the report's 3.6 schedule
    p.replan(np.random.default_rng(1))
    assert p.ticks[0] == 0
    assert np.all(_chain4_planner("gd").blend() == 0)


def test_batched_step_equals_single_agent_steps():
    agent = two_arm()
    r = Rooting(agent, "left_hand")
    B = 5
    rng = np.random.default_rng(3)
    q0 = np.tile(initial_pose(r), (B, 1)) + rng.normal(scale=0.1, size=(B, 4))
    q0 = r.clamp(q0)
    pivot = rng.normal(size=(B, 2)) * 0.1
    hand = pivot + rng.uniform(-0.3, 0.5, (B, 2))
    neck = 0.5 * (pivot + hand) + [0.0, -0.15]
    ctrl = make_controller("nprs-gd", agent, n_samples=500)
    batch = Planner(r, ctrl, batch=B)
    batch.set_state(q0, pivot, 1)
    batch.set_task([("neck", neck), ("right_hand", hand)])
    batch.q_star[...] = r.clamp(q0 + 0.3)
    for _ in range(20):
        batch.step()
    for b in range(B):
        one = Planner(r, ctrl, batch=1)
        one.set_state(q0[b : b + 1], pivot[b : b + 1], 1)
        one.set_task([("neck", neck[b : b + 1]), ("right_hand", hand[b : b + 1])])
        one.q_star[...] = r.clamp(q0[b : b + 1] + 0.3)
        for _ in range(20):
            one.step()
        np.testing.assert_allclose(one.q[0], batch.q[b], atol=1e-12)


def test_relax_gd_relaxes_after_switch_then_reaches():
    p = _chain4_planner("relax-gd")
    p.set_task([("right_hand", np.array([[0.3, 0.3]]))])
    p.replan(np.random.default_rng(0))
    com0 = p.rooting.com(p.q, p.pivot)[0, 1]
    for _ in range(50):
        p.step()
    assert p.rooting.com(p.q, p.pivot)[0, 1] < com0  # relaxation lowers the COM
    p.since_switch[...] = 10**6  # long after the switch: plain GD again
    gd = _chain4_planner("gd")
    gd.set_state(p.q, p.pivot)
    gd.set_task([("right_hand", np.array([[0.3, 0.3]]))])
    np.testing.assert_allclose(p.target(), gd.target())


def test_local_phase_is_pluggable():
    p = _chain4_planner("nprs-gd")
    p.set_task([("right_hand", np.array([[0.3, 0.2]]))])
    p.q_star[...] = p.q
    p.local_phase = lambda planner: np.ones_like(planner.q)
    p.ticks[...] = 3.0
    a = 0.5
    expected = p.rooting.clamp(p.q + np.clip((1 - a) * np.ones(4), -0.04, 0.04))
    np.testing.assert_allclose(p.target(), expected)


def test_float32_planner_keeps_dtype():
    agent = two_arm()
    r = Rooting(agent, "left_hand", dtype=np.float32)
    p = Planner(r, make_controller("gd", agent), batch=3)
    p.set_state(np.tile(initial_pose(r), (3, 1)), np.zeros((3, 2)), 1)
    p.set_task([("neck", np.full((3, 2), 0.1)), ("right_hand", np.full((3, 2), 0.3))])
    assert p.step().dtype == np.float32


def test_bad_controller_names_and_options():
    with pytest.raises(PlannerError, match="unknown"):
        make_controller("newton")
    with pytest.raises(PlannerError, match="n_sample"):
        make_controller("nprs-gd", n_sample=3)
    with pytest.raises(PlannerError, match="csrs_rounds"):
        make_controller("csrs-gd", csrs_rounds=0)
    assert make_controller("nprs-gd", two_arm()).own_chain
    assert not make_controller("nprs-gd", chain4()).own_chain
    assert make_controller("nprs-gd", chain4(), end_step=None).end_step is None
