"""The climbing rules: reach, side of the pivot, matching, fall, divergence, joint limits, 2 pi branches."""

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stick_mj.simulation.body import JointStep
from stick_mj.simulation.scene import build_scene
from stick_mj.world import rules
from stick_mj.world.agents import chain4, four_limb, two_arm
from stick_mj.world.routes import load_route
from stick_mj.world.rules import LIMIT_TOLERANCE, MAX_SPEED, beyond_limits, divergence

angles = st.floats(-50.0, 50.0, allow_nan=False)


def test_pivot_sides():
    assert rules.pivot_side(chain4(), "left_hand") == 1
    assert rules.pivot_side(chain4(), "right_hand") == -1
    assert rules.pivot_side(two_arm(), "right_hand") == -1


def test_pivot_side_is_judged_by_the_reaching_hand():
    # four_limb: holding with the right hand, the left hand reaches, on the left (the feet
    # below it must not put the reacher's side on the right)
    agent = four_limb()
    assert rules.pivot_side(agent, "left_hand") == 1
    assert rules.pivot_side(agent, "right_hand") == -1


def test_reach_is_strict():
    assert rules.within([0.0, 0.0], [0.0, 0.5 * rules.SLACK])
    assert not rules.within([0.0, 0.0], [rules.SLACK, 0.0])


def test_wrong_side_and_fall():
    assert rules.wrong_side(1, -0.02, 0.0) and not rules.wrong_side(1, -0.005, 0.0)
    assert rules.wrong_side(-1, 0.02, 0.0) and not rules.wrong_side(-1, -0.3, 0.0)
    assert rules.fallen(0, 0.0) and rules.fallen(1, 0.06) and not rules.fallen(2, 0.04)


@given(angles, angles)
def test_nearest_branch_is_a_whole_turn_away_and_nearest(angle, reference):
    y = rules.nearest_branch(np.float64(angle), np.float64(reference))
    turns = (y - angle) / (2 * math.pi)
    assert abs(turns - round(turns)) < 1e-9
    assert abs(y - reference) <= math.pi + 1e-9


@given(angles)
def test_wrap_is_the_principal_value(x):
    y = rules.wrap(x)
    assert -math.pi <= y < math.pi + 1e-12
    assert abs(math.remainder(y - x, 2 * math.pi)) < 1e-9
    assert rules.nearest_branch(np.float64(x), np.float64(x)) == x  # already on its branch: unchanged


def test_slip_is_the_largest_drag_from_the_grab_points():
    hands = np.array([[0.1, 0.2], [1.0, -1.0]])
    grabbed = hands + [[0.03, 0.04], [0.0, -0.01]]
    assert rules.slip(hands, grabbed) == pytest.approx(0.05, abs=1e-15)
    assert rules.slip(hands.ravel(), grabbed.ravel()) == rules.slip(hands, grabbed)
    assert rules.slip(np.empty((0, 2)), np.empty((0, 2))) == 0.0 and rules.slip([], []) == 0.0


@given(st.lists(st.tuples(angles, angles, angles, angles), max_size=4))
def test_slip_is_the_largest_distance(pairs):
    hands, grabbed = np.array([p[:2] for p in pairs]).reshape(-1, 2), np.array([p[2:] for p in pairs]).reshape(-1, 2)
    expected = max((float(np.linalg.norm(h - g)) for h, g in zip(hands, grabbed, strict=True)), default=0.0)
    assert rules.slip(hands, grabbed) == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert rules.planar_slip((hands - grabbed).ravel().tolist()) == rules.slip(hands, grabbed)


@pytest.mark.parametrize("agent", [chain4(), two_arm()], ids=lambda a: a.name)
def test_a_grab_off_the_hold_centre_is_no_fall_in_the_suite_or_in_physics(agent):
    """Falls are measured from where a hand grabbed, on every path: a hand that grabs a hold
    farther than FALL_DISTANCE from its centre has not slipped (it has, measured from the
    centre), so the suite's episode goes on and the physics backend counts no fall."""
    from stick_mj.simulation.physics_body import PhysicsBody
    from stick_mj.world.routes import route_from_dict
    from tasks import suite

    env = suite.load(agent.name, "reach", task_kwargs={"random": 0, "time_limit": 0.4})
    env.reset()
    physics = env.physics
    free, goal = physics.free_effector(), physics.goal
    assert np.linalg.norm(physics.effector_position(free) - physics.hold_position(goal)) > 2 * rules.FALL_DISTANCE
    physics.add_grip(free, goal)
    physics.forward()
    assert len(physics.active_holds()) == 2 and physics.grip_slip() < 1e-12
    still = physics.ctrl_to_action(physics.scene.ctrl_for(physics.data.ptr, physics.rooting(),
                                                          physics.planner_pose()[0]))
    for _ in range(5):
        assert not env.step(still).last()
    assert env.task.get_termination(physics) is None and 0 < physics.grip_slip() < rules.SLACK

    route = route_from_dict({"name": "two", "holds": {"start": [0.0, -0.1], "a": [0.3, 0.2]},
                             "start": {"left_hand": "start"}, "sequence": ["a"]})
    body = PhysicsBody(agent, route)
    body.reset("left_hand", np.array([-1.6, 0.6, -1.6, 0.6] if agent.name == "two_arm" else [-2.0, 0, 2.0, 0]),
               {"left_hand": "start"})
    gap = np.linalg.norm(body.effector_position("right_hand") - body.scene.hold_position("a"))
    assert gap > 2 * rules.FALL_DISTANCE
    body.grasp("right_hand", "a", release=None)
    for _ in range(5):
        assert body.apply(JointStep(np.zeros(body.rooting.n)))
    assert body.grips() == {"left_hand": "start", "right_hand": "a"} and body.metrics.falls == 0


def test_divergence_is_one_rule_of_the_state():
    scene = build_scene(two_arm(), load_route("standard"))
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    assert divergence(data) == ""
    data.qvel[0] = 2 * MAX_SPEED
    assert divergence(data) == f"speed above {MAX_SPEED}"
    assert divergence(data, max_speed=3 * MAX_SPEED) == ""
    data.qvel[0] = 0.0
    data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 1
    assert divergence(data) == "MuJoCo warning mjWARN_BADQACC"
    data.qpos[1] = np.nan
    assert divergence(data) == "non-finite state"


def test_joint_limits_allow_the_tolerance_and_no_more():
    ranges = np.array([[-1.0, 1.0], [0.0, 2.0]])
    assert not beyond_limits(np.array([1.0 + 0.5 * LIMIT_TOLERANCE, -0.5 * LIMIT_TOLERANCE]), ranges)
    assert beyond_limits(np.array([0.0, 2.0 + 1.5 * LIMIT_TOLERANCE]), ranges)
    assert beyond_limits(np.array([-1.0 - 1.5 * LIMIT_TOLERANCE, 1.0]), ranges)
