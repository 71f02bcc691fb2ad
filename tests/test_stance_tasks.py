"""The four_limb domain: stance tasks (tasks.climbing.StanceClimb) and the stance policy
(tasks.scripted.StancePolicy): the stance climber's rules inside a dm_control environment."""

import numpy as np
import pytest

from stick_mj.infra.exceptions import PlannerError, RouteError
from stick_mj.planning.walls import LADDER_START, ladder_route, ladder_stances
from stick_mj.simulation.scene import mj_name
from stick_mj.simulation.stance_bodies import FOOTHOLD_DEPTH
from stick_mj.world.agents import humanoid
from stick_mj.world.routes import Route, load_route
from stick_mj.world.rules import SLACK
from tasks import climbing, four_limb, suite
from tasks.scripted import PlannerPolicy, StancePolicy, run_episode, scripted_policy


def load(task, seed=0, time_limit=2.0, **kwargs):
    return suite.load("four_limb", task, task_kwargs={"random": seed, "time_limit": time_limit, **kwargs})


def hold_still(env):
    physics = env.physics
    return physics.ctrl_to_action(physics.data.ctrl)


def test_every_four_limb_task_is_a_stance_climb_of_the_humanoid():
    for task in suite.TASKS_BY_DOMAIN["four_limb"]:
        env = load(task)
        assert isinstance(env.task, climbing.StanceClimb) and env.physics.scene.agent.name == "humanoid"
        time_step = env.reset()
        assert env.task.held == dict(env.task.route.start)
        assert set(env.physics.active_holds()) == {"left_hand", "right_hand"}  # feet stand, never grip
        np.testing.assert_array_equal(time_step.observation["grips"], [1.0, 1.0, 1.0, 1.0])
    assert [dict(s) for s in load("standard_route").task.route.stances] == ladder_stances(12)


def test_ladder_route_is_the_standard_route():
    ladder, built = load_route("ladder"), ladder_route(12)
    assert built.stances == ladder.stances and built.start == ladder.start and built.sequence == ladder.sequence
    assert all(built.holds[h] == ladder.holds[h] for h in ladder.holds)
    jittered = ladder_route(4, np.random.RandomState(0))
    offsets = np.array([np.subtract(jittered.holds[h], built.holds[h]) for h in jittered.holds])
    assert np.all(np.abs(offsets) <= [0.04, 0.02]) and np.abs(offsets).max() > 0


def test_initial_pose_is_random_with_every_limb_on_its_start_hold():
    env = load("standard_route", seed=3)
    poses = []
    for _ in range(2):
        env.reset()
        physics = env.physics
        for e, h in LADDER_START.items():
            point = env.task.target_point(physics, e, h)
            assert np.linalg.norm(physics.effector_position(e) - point) < 1e-9
        poses.append(physics.joint_angles().copy())
    assert not np.array_equal(*poses)


def test_a_move_starts_once_the_body_is_at_rest_and_the_rest_of_the_stance_holds_it():
    env = load("reach")
    env.reset()
    physics = env.physics
    physics.data.qvel[:] = 0.5  # moving: the hand keeps its grip
    physics.forward()
    env.step(hold_still(env))
    assert not env.task.started and "right_hand" in physics.active_holds()
    env.reset()
    env.task.planner.may_start = lambda *a: (False, None)  # the rest cannot hold the body
    for _ in range(5):
        env.step(hold_still(env))
    assert not env.task.started and "right_hand" in env.task.held
    del env.task.planner.may_start
    env.step(hold_still(env))  # at rest on three limbs that hold it: the right hand lets go
    assert env.task.started and physics.active_holds() == {"left_hand": "L5"}
    assert env.task.held == {"left_hand": "L5", "left_foot": "L0", "right_foot": "R0"}


def test_the_moving_hand_grips_within_slack_and_the_other_limbs_keep_holding():
    env = load("reach")
    env.reset()
    physics = env.physics
    time_step = env.step(hold_still(env))
    assert env.task.started
    physics.set_hold_position("goal", physics.effector_position("right_hand") + [0.5 * SLACK, 0.0])
    physics.forward()
    time_step = env.step(hold_still(env))
    assert physics.active_holds() == {"left_hand": "L5", "right_hand": "goal"}
    assert env.task.held == {"left_hand": "L5", "left_foot": "L0", "right_foot": "R0", "right_hand": "goal"}
    assert time_step.last() and time_step.reward == 1.0 and time_step.discount == 1.0


def test_nothing_held_is_a_fall():
    env = load("standard_route")
    env.reset()
    physics = env.physics
    for e in physics.scene.effectors:
        physics.scene.release(physics.data.ptr, e, physics.model.ptr)
    physics.scene.clear_footholds(physics.model.ptr)
    physics.forward()
    time_step = env.step(hold_still(env))
    assert time_step.last() and time_step.discount == 0.0


def test_feet_stand_hands_grip_a_foot_move_by_the_stance_policy():
    """One foot move: its new hold's ledge is off until the foot is over it; it stands on it
    by contact (no grip), its old ledge off, every hand still gripping."""
    route = Route("foot", ladder_route(0).holds, dict(LADDER_START), ("L1",), source="<foot>",
                  stances=({**LADDER_START, "left_foot": "L1"},))
    env = climbing.environment(humanoid(), route, time_limit=8.0, random=0, physics_class=four_limb.Physics)
    policy = StancePolicy(env, seed=0)
    time_step, physics, task = env.reset(), env.physics, env.task
    model = physics.model.ptr
    bit = int(model.geom_contype[model.geom(mj_name("hand", "left_foot")).id])
    ledge = model.geom(mj_name("foothold", "L1")).id
    while not time_step.last():
        time_step = env.step(policy(time_step))
        if model.geom_conaffinity[ledge] & bit and not task.finished:
            stand = task.target_point(physics, "left_foot", "L1")[1]
            assert physics.effector_position("left_foot")[1] >= stand - FOOTHOLD_DEPTH - 0.01
    assert task.finished and time_step.discount == 1.0
    assert task.held == {**LADDER_START, "left_foot": "L1"}
    assert set(physics.active_holds()) == {"left_hand", "right_hand"}
    assert physics.scene.foot_force(model, physics.data.ptr, "left_foot") > 0.0
    assert not model.geom_conaffinity[model.geom(mj_name("foothold", "L0")).id] & bit


def test_stance_policy_reaches_and_starts_afresh_every_episode():
    env = load("reach", seed=1, time_limit=20.0)
    policy = scripted_policy(env, seed=1)
    assert isinstance(policy, StancePolicy)
    goals = []
    for _ in range(2):
        assert run_episode(env, policy)[0]
        goals.append(env.physics.hold_position("goal"))
    assert not np.array_equal(*goals)
    assert isinstance(scripted_policy(suite.load("two_arm", "reach")), PlannerPolicy)


def test_bad_options_and_tasks_are_refused():
    with pytest.raises(RouteError, match="n_holds=0"):
        load("random_route", n_holds=0)
    with pytest.raises(PlannerError, match="needs a stance task"):
        StancePolicy(suite.load("two_arm", "reach"))


@pytest.mark.slow
def test_scripted_stance_policy_solves_the_standard_route():
    """four_limb/standard_route: every stance reached, no fall (discount never 0)."""
    env = load("standard_route", seed=0, time_limit=four_limb.ROUTE_TIME_LIMIT)
    policy = StancePolicy(env, seed=0)
    time_step = env.reset()
    while not time_step.last():
        time_step = env.step(policy(time_step))
    assert env.task.finished and env.task.progress == 12 and time_step.discount == 1.0
    assert env.task.held == dict(env.task.route.stances[-1])
