"""The hanging climber: the balance map, the reaching pose's constraints, and honest physics
(the reach under a hand grip stays within the grip's force; an impossible move is refused)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.agents import chain4, two_arm
from stick_mj.climb import climb
from stick_mj.exceptions import PlannerError
from stick_mj.grips import default_limits
from stick_mj.hanging import HangOptions, balanced, hanging_pose, min_jerk
from stick_mj.kinematics import Rooting
from stick_mj.physics import PhysicsBackend
from stick_mj.routes import load_route
from stick_mj.scene import SceneOptions

ORIGIN = np.zeros(2)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.floats(-0.05, 0.05))
def test_balanced_hangs_the_com_below_the_pivot_with_the_lever_arm_asked(seed, offset):
    rooting = Rooting(two_arm(), "left_hand")
    q = np.random.default_rng(seed).uniform(-2, 2, rooting.n)
    b = balanced(rooting, q, offset)
    c = rooting.com(b, ORIGIN)
    r = float(np.hypot(*rooting.com(q, ORIGIN)))
    assert c[0] == pytest.approx(np.clip(offset, -r, r), abs=1e-9)
    assert c[1] <= 1e-12
    shape = ~rooting.first_joint  # a rigid turn: the shape is untouched
    np.testing.assert_array_equal(b[shape], q[shape])
    assert np.ptp(b[rooting.first_joint] - q[rooting.first_joint]) < 1e-12


def test_hanging_pose_meets_its_constraints_or_says_none():
    rooting = Rooting(two_arm(), "left_hand")
    vertex = rooting.effector_vertex["right_hand"]
    band = 0.02
    q = hanging_pose(rooting, vertex, np.array([0.1, -0.2]), np.zeros(rooting.n), band, 0.05,
                     np.random.default_rng(0), 4)
    assert q is not None
    np.testing.assert_allclose(rooting.point(q, ORIGIN, vertex), [0.1, -0.2], atol=1e-4)
    c = rooting.com(q, ORIGIN)
    assert abs(c[0]) <= band + 1e-6 and c[1] <= -0.05 + 1e-6
    assert not rooting.violations(q, 1e-6).any()
    # straight above the pivot at arm's length: the COM cannot hang below
    assert hanging_pose(rooting, vertex, np.array([0.0, 0.6]), np.zeros(rooting.n), band, 0.05,
                        np.random.default_rng(0), 4) is None


def test_min_jerk_starts_and_ends_at_rest():
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(2.0) == 1.0
    eps = 1e-6
    assert (min_jerk(eps) - min_jerk(0.0)) / eps < 1e-6
    assert (min_jerk(1.0) - min_jerk(1.0 - eps)) / eps < 1e-6


def test_a_hanging_servo_limits_the_shape_s_acceleration_not_the_body_s_turn():
    """Once the body hangs, a turn of every chain by the same angle (gravity's business) passes
    whole; a change of shape is still held to the acceleration limit."""
    def started() -> PhysicsBackend:
        be = PhysicsBackend(two_arm(), load_route("staircase"), SceneOptions(grip="hand"))
        be.reset("left_hand", np.array([-1.9, 0.6, -1.6, 0.6]), {"left_hand": "start"})
        return be

    be = started()
    be.let_hang()
    servo, first = be.servo, be.rooting.first_joint
    before = servo.q_ref.copy()
    servo.move(0.5 * first, max_change=1e-3)  # a rigid turn of 0.5 rad in one tick
    np.testing.assert_allclose(servo.q_ref - before, 0.5 * first, atol=1e-12)
    before = servo.q_ref.copy()
    servo.move(0.3 * first + 0.2 * ~first, max_change=1e-3)  # the same with a shape change
    np.testing.assert_allclose((servo.q_ref - before)[first], 0.3, atol=1e-12)
    np.testing.assert_allclose((servo.q_ref - before)[~first], 1e-3, atol=1e-12)
    held = started().servo
    before = held.q_ref.copy()
    held.move(0.5 * first, max_change=1e-3)  # not hanging: the body's angle is the servo's, limited too
    np.testing.assert_allclose(held.q_ref - before, 1e-3 * first, atol=1e-12)


@pytest.mark.parametrize("bad", [{"rate": 0.0}, {"margin": 1.5}, {"clearance": -1.0}, {"starts": -1},
                                 {"rate": math.nan}, {"starts": True}, {"approach_gain": 0.0},
                                 {"approach_gain": 2.0}])
def test_bad_options_are_one_line_errors(bad):
    with pytest.raises(PlannerError, match=next(iter(bad))):
        HangOptions(**bad)


@pytest.mark.slow
def test_a_hanging_reach_under_a_hand_grip_is_honest_and_an_impossible_move_is_refused():
    """two_arm on the short route: start -> o is a hanging reach (within the grip's force, no
    break, no fall); o -> a needs a lever arm the hand grip cannot hold at rest: refused."""
    agent = two_arm()
    few = {"starts": 6}  # a refusal tries every start: fewer keep the test short
    summary = climb(agent, load_route("short"), "hang", scene_options=SceneOptions(grip="hand"), max_ticks=2000,
                    controller_overrides=few)
    limits = default_limits(agent)
    assert summary["holds_reached"] >= 1
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert summary["peak_grip_force"] <= limits.force
    assert summary["peak_grip_moment"] <= limits.torque + 1e-6
    assert summary["reason"].startswith("stuck: no hanging pose")
    # the same climber on the kinematic body: the same first move, the same refusal
    kinematic = climb(agent, load_route("short"), "hang", backend="kinematic", max_ticks=2000, controller_overrides=few)
    assert kinematic["holds_reached"] >= 1 and kinematic["reason"].startswith("stuck: no hanging pose")


@pytest.mark.slow
@pytest.mark.parametrize("make_agent", [two_arm, chain4])
def test_the_hanging_climber_climbs_the_staircase_under_the_hand_grip(make_agent):
    """Every move of the staircase is one the reach analysis allows: 9/9 holds, nothing breaks,
    nothing falls, the moment and the force on the holds within the grip's limits."""
    agent = make_agent()
    summary = climb(agent, load_route("staircase"), "hang", scene_options=SceneOptions(grip="hand"), max_ticks=4000)
    limits = default_limits(agent)
    assert summary["reached_finish"], summary.get("reason")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert summary["peak_grip_moment"] <= limits.torque + 1e-6
    assert summary["peak_grip_force"] <= limits.force
