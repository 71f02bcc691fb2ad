"""The climbing task suite: its own rules (grasping, matching, falls, actions, routes), rendering
and the scripted policy. dm_control's and dm_env's conformance tests are in test_conformance.py.

Episodes are short (``time_limit``) to keep the module fast. Rendering is offscreen through
EGL (``MUJOCO_GL``, set by conftest.py).
"""

import re
from pathlib import Path

import numpy as np
import pytest

from stick_mj.infra.exceptions import PlannerError, RouteError
from stick_mj.world import rules
from tasks import chain4, climbing, climbing_physics, suite
from tasks.scripted import PlannerPolicy, run_episode

TIME_LIMIT = 0.4  # 20 control steps of 0.02 s
TASKS = [pytest.param(d, t, id=f"{d}-{t}") for d, t in suite.ALL_TASKS]
HAND_OVER_HAND = ["chain4", "two_arm"]
"""The domains whose hands take turns (tasks.climbing.Climb); four_limb climbs stances."""


def load(domain, task, seed=None, time_limit=TIME_LIMIT, grip="weld", **environment_kwargs):
    return suite.load(domain, task, task_kwargs={"random": seed, "time_limit": time_limit, "grip": grip},
                      environment_kwargs=environment_kwargs or None)


def test_constants():
    assert len(suite.ALL_TASKS) == sum(len(t) for t in suite.TASKS_BY_DOMAIN.values())
    assert set(suite.TASKS_BY_DOMAIN) == {"chain4", "two_arm", "four_limb"}
    for domain in suite.TASKS_BY_DOMAIN:
        assert {"reach", "standard_route", "random_route"} <= set(suite.TASKS_BY_DOMAIN[domain])
    assert set(suite.EASY) | set(suite.HARD) <= set(suite.ALL_TASKS)
    assert set(suite.BENCHMARKING) == set(suite.ALL_TASKS)
    assert set(suite.NO_REWARD_VIZ) | set(suite.REWARD_VIZ) == set(suite.ALL_TASKS)


def test_unknown_names_and_bad_options_raise():
    with pytest.raises(ValueError, match="Domain 'cheetah'"):
        suite.load("cheetah", "run")
    with pytest.raises(ValueError, match="Task 'run' does not exist in domain 'chain4'"):
        suite.load("chain4", "run")
    with pytest.raises(RouteError, match="n_holds=0"):
        suite.load("two_arm", "random_route", task_kwargs={"n_holds": 0})


@pytest.mark.parametrize("n_holds", [1, 3, 8])
def test_random_route_has_n_reachable_holds(n_holds):
    env = suite.load("chain4", "random_route", task_kwargs={"random": 1, "n_holds": n_holds})
    for _ in range(3):
        env.reset()
        holds = [env.physics.hold_position(h) for h in ("start", *env.task.route.sequence)]
        assert len(holds) == n_holds + 1
        steps = np.linalg.norm(np.diff(holds, axis=0), axis=1) / env.physics.scene.agent.total_length
        region = chain4.ROUTE_REGION
        assert np.all((steps >= region.r_min - 1e-12) & (steps <= region.r_max + 1e-12))
        # the hands take turns: each hold is on the reaching hand's side of the previous one
        assert np.all(np.diff(holds, axis=0)[:, 0] * [(-1) ** k for k in range(n_holds)] > 0)


@pytest.mark.parametrize("domain, task", TASKS)
def test_render_offscreen(domain, task):
    env = load(domain, task)
    env.reset()
    for camera in ("track", "route"):
        pixels = env.physics.render(height=48, width=64, camera_id=camera)
        assert pixels.shape == (48, 64, 3) and pixels.dtype == np.uint8
        assert pixels.std() > 0, f"camera {camera} renders a uniform image"


@pytest.mark.parametrize("domain", sorted(suite.TASKS_BY_DOMAIN))
def test_action_mapping_round_trips(domain):
    physics = load(domain, "reach", seed=0).physics
    action = np.random.RandomState(0).uniform(-1, 1, physics.model.nu)
    np.testing.assert_allclose(physics.ctrl_to_action(physics.action_to_ctrl(action)), action, atol=1e-12)
    ctrl = physics.action_to_ctrl(np.ones(physics.model.nu))
    limited = physics.model.actuator_ctrllimited.astype(bool)
    np.testing.assert_array_equal(ctrl[limited], physics.model.actuator_ctrlrange[limited, 1])


@pytest.mark.parametrize("domain", HAND_OVER_HAND)
def test_free_hand_within_slack_grabs_and_finishes_reach(domain):
    env = load(domain, "reach", seed=0, time_limit=5.0)
    env.reset()
    physics = env.physics
    start = physics.active_holds()
    free = physics.free_effector()
    # put the goal hold just inside the reach tolerance of the free hand, hold the pose
    physics.set_hold_position("goal", physics.effector_position(free) + [0.5 * climbing.SLACK, 0.0])
    physics.forward()
    time_step = env.step(physics.ctrl_to_action(physics.data.ctrl))
    assert physics.active_holds() == {free: "goal"}, f"started with {start}"
    assert time_step.last() and time_step.reward == 1.0 and time_step.discount == 1.0
    assert time_step.observation["grips"][physics.scene.effectors.index(free)] == 1.0


@pytest.mark.parametrize("domain", HAND_OVER_HAND)
def test_losing_every_grip_is_a_fall(domain):
    env = load(domain, "random_route", seed=0, time_limit=5.0)
    env.reset()
    for effector in env.physics.scene.effectors:
        env.physics.scene.release(env.physics.data.ptr, effector)
    time_step = env.step(np.zeros(env.action_spec().shape))
    assert time_step.last() and time_step.discount == 0.0


@pytest.mark.parametrize("domain, task", [("two_arm", "reach"), ("chain4", "random_route"),
                                          ("four_limb", "reach")])
def test_an_overloaded_hand_grip_breaks_and_the_body_falls(domain, task):
    """Under the ``hand`` grip the climb's breaking rule runs after every physics step: held still,
    nothing breaks; pulled down by three body weights, the hands' grips let go after the break
    window and the episode ends as a fall (discount 0). The weld holds the same load."""
    for grip in ("hand", "weld"):
        env = load(domain, task, seed=1, time_limit=5.0, grip=grip)
        env.reset()
        physics = env.physics
        hold_still = physics.ctrl_to_action(physics.data.ctrl.copy())
        for _ in range(10):
            assert not env.step(hold_still).last()
        monitor = physics.grip_monitor
        if grip == "weld":
            assert monitor is None
        else:
            assert monitor.breaks.sum() == 0 and 0.0 < monitor.peak_force.max() < monitor.limits.force
        weight = physics.model.body_subtreemass[1] * 9.81
        steps_of_window = 0.1 / env.control_timestep()
        share = physics.model.body_mass[1:] / physics.model.body_subtreemass[1]
        steps = 0
        while steps < 50:
            steps += 1
            physics.data.xfrc_applied[1:, 2] = -3.0 * weight * share
            time_step = env.step(hold_still)
            if time_step.last():
                break
        if grip == "weld":
            assert not time_step.last()
            continue
        assert time_step.last() and time_step.discount == 0.0
        assert steps >= steps_of_window  # not before the force stayed over the limit for the window
        assert monitor.breaks.sum() >= 1 and not physics.active_holds()


@pytest.mark.slow
@pytest.mark.parametrize("domain", ["chain4", "two_arm"])
def test_scripted_planner_solves_reach(domain):
    """The planner acting in the environment (nprs-gd, mink local phase) grabs the hold for
    at least 19 of 20 seeds (scripts/suite_reach.py prints the same figure)."""
    finished = 0
    for seed in range(20):
        env = load(domain, "reach", seed=seed, time_limit=10.0)
        finished += run_episode(env, PlannerPolicy(env.physics, seed=seed))[0]
    assert finished >= 19


@pytest.mark.parametrize("domain", HAND_OVER_HAND)
def test_goal_across_the_pivot_lets_the_free_hand_match(domain):
    env = load(domain, "random_route", seed=0, time_limit=5.0)
    env.reset()
    physics = env.physics
    (pivot, held), = physics.active_holds().items()
    free = physics.free_effector()
    assert not physics.matching()
    physics.set_hold_position("h1", physics.hold_position(held) + [-0.3, 0.1])  # the goal, now across the pivot
    assert physics.matching()
    # fold the body so that the free hand touches the pivot's own hold
    rooting = physics.rooting()
    random = np.random.RandomState(0)
    lo, hi = np.where(rooting.first_joint, -np.pi, rooting.lo), np.where(rooting.first_joint, np.pi, rooting.hi)
    qs = random.uniform(lo, hi, (200_000, rooting.n))
    pivot_position = physics.hold_position(held)
    ends = rooting.point(qs, pivot_position, rooting.effector_vertex[free])
    q = qs[np.argmin(np.linalg.norm(ends - pivot_position, axis=1))]
    physics.scene.set_pose(physics.data.ptr, rooting, q, pivot_position)
    physics.grab(pivot, held)  # the weld's relative pose must be the new pose's
    assert np.linalg.norm(physics.effector_position(free) - pivot_position) < 0.5 * climbing.SLACK
    action = physics.ctrl_to_action(physics.scene.ctrl_for(physics.data.ptr, rooting, q))
    time_step = env.step(action)
    assert physics.active_holds() == {free: held}
    assert env.task.progress == 0 and physics.goal == "h1" and not time_step.last()
    assert not physics.matching()  # the side flipped with the pivot: the goal is now ahead


def test_docs_examples_run():
    """The examples of docs/tasks.md, as written."""
    text = (Path(__file__).resolve().parent.parent / "docs" / "tasks.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 3 and len(blocks[0].strip().splitlines()) <= 10
    namespace = {}
    for block in blocks:
        exec(compile(block, "docs/tasks.md", "exec"), namespace)  # noqa: S102
    assert namespace["pixels"].shape == (240, 320, 3)
    assert namespace["finished"] and namespace["steps"] > 0
    assert namespace["env"].observation_space.contains(namespace["obs"])


def test_scripted_policy_starts_afresh_every_episode():
    env = load("two_arm", "reach", seed=5, time_limit=10.0)
    policy = PlannerPolicy(env.physics, seed=5)
    goals = []
    for _ in range(2):
        assert run_episode(env, policy)[0]
        goals.append(env.physics.hold_position("goal"))
    assert not np.array_equal(*goals)


def test_scripted_policy_rejects_bad_options():
    physics = load("chain4", "reach").physics
    with pytest.raises(PlannerError, match="two-arm agent"):
        PlannerPolicy(physics, controller="cem")
    with pytest.raises(PlannerError, match="local='ik'"):
        PlannerPolicy(physics, local="ik")


@pytest.mark.slow
def test_cem_controller_uses_the_shipped_neck_policy():
    """two_arm with the report's 3.9 controller (the shipped networks) finishes reach."""
    finished = 0
    for seed in range(20):
        env = load("two_arm", "reach", seed=seed, time_limit=10.0)
        finished += run_episode(env, PlannerPolicy(env.physics, controller="cem", seed=seed))[0]
    assert finished >= 19


@pytest.mark.parametrize("domain", sorted(suite.TASKS_BY_DOMAIN))
def test_physics_copy_steps_like_the_original(domain):
    env = load(domain, "reach", seed=0)
    env.reset()
    copy = env.physics.copy()
    action = np.random.RandomState(0).uniform(-1, 1, env.physics.model.nu)
    for physics in (env.physics, copy):
        physics.set_control(physics.action_to_ctrl(action))
        physics.step(10)
    np.testing.assert_array_equal(copy.joint_angles(), env.physics.joint_angles())
    assert copy.active_holds() == env.physics.active_holds() and copy.goal == env.physics.goal
    assert copy.goal_distance() == env.physics.goal_distance()
    # stepped alone, the copy's observation follows its own state, not the original's
    copy.step(10)
    observation = copy.observation(env.task.route.sequence[-1])
    np.testing.assert_array_equal(observation["joint_angles"], copy.joint_angles())
    assert not np.array_equal(observation["joint_angles"], env.physics.joint_angles())
    np.testing.assert_array_equal(observation["effectors"], (copy.effector_positions() - copy.pivot_position()).ravel())


@pytest.mark.parametrize("domain", sorted(suite.TASKS_BY_DOMAIN))
def test_step_quantities_match_their_definitions(domain):
    """The per-step frame (cached indices, Python floats) against the plain definitions."""
    from dm_control.utils import rewards

    env = load(domain, "random_route", seed=2, time_limit=2.0)
    env.reset()
    physics, random = env.physics, np.random.RandomState(2)
    grips = physics.active_holds()
    grabbed = {e: physics.effector_position(e) - physics.hold_position(h) for e, h in grips.items()}
    while True:
        time_step = env.step(random.uniform(-1, 1, physics.model.nu))
        for e, h in physics.active_holds().items():
            if grips.get(e) != h:  # grabbed at the end of this step: where it is now, relative to its hold
                grabbed[e] = physics.effector_position(e) - physics.hold_position(h)
        grips = physics.active_holds()
        free, goal = physics.free_effector(), physics.goal
        if free is not None and goal is not None:
            distance = np.linalg.norm(physics.effector_position(free) - physics.hold_position(goal))
            assert physics.goal_distance() == pytest.approx(distance, abs=1e-15)
            margin = climbing_physics.REWARD_MARGIN * physics.scene.agent.total_length
            assert climbing.reach_tolerance(distance, margin) == pytest.approx(
                float(rewards.tolerance(distance, bounds=(0.0, climbing.SLACK), margin=margin)), abs=1e-15)
        slips = [np.linalg.norm(physics.effector_position(e) - physics.hold_position(h) - grabbed[e])
                 for e, h in physics.active_holds().items()]
        assert physics.grip_slip() == pytest.approx(max(slips, default=0.0), abs=1e-15)
        pivot = physics.pivot_position()
        effectors = np.array([physics.effector_position(e) for e in physics.scene.effectors])
        observation = time_step.observation
        np.testing.assert_array_equal(observation["joint_angles"], physics.joint_angles())
        np.testing.assert_array_equal(observation["joint_velocities"], physics.joint_velocities())
        np.testing.assert_array_equal(observation["effectors"], (effectors - pivot).ravel())
        np.testing.assert_array_equal(observation["com"], physics.scene.com(physics.data.ptr) - pivot)
        target = physics.hold_position(goal if goal is not None else env.task.route.sequence[-1])
        np.testing.assert_array_equal(observation["goal"], target - pivot)
        held = getattr(env.task, "held", None)  # a stance task flags standing feet too
        flags = physics.grip_flags() if held is None else [float(e in held) for e in physics.scene.effectors]
        np.testing.assert_array_equal(observation["grips"], flags)
        pivot_effector = physics.pivot_effector()
        assert physics.matching() == (pivot_effector is not None and goal is not None and rules.wrong_side(
            physics.side(pivot_effector), physics.hold_position(goal)[0], pivot[0]))
        if time_step.last():
            break


@pytest.mark.parametrize("domain", HAND_OVER_HAND)
def test_a_new_grab_point_on_the_same_hold_is_where_slip_counts_from(domain):
    """Grabbing again where the hand is now leaves ``eq_active`` as it was: the slip still starts over."""
    env = load(domain, "reach", seed=0, time_limit=5.0)
    env.reset()
    physics = env.physics
    (pivot, held), = physics.active_holds().items()
    for _ in range(5):
        env.step(np.ones(physics.model.nu))
    assert physics.grip_slip() > 0.0  # the weld gives a little as the body swings
    active = physics.data.eq_active.copy()
    physics.add_grip(pivot, held)
    physics.forward()
    np.testing.assert_array_equal(physics.data.eq_active, active)
    assert physics.grip_slip() == 0.0


def test_an_invalid_state_raises_what_dm_controls_step_raises(caplog):
    from dm_control import mujoco as dm_mujoco
    from dm_control.rl import control

    env = load("chain4", "reach", seed=0)
    env.reset()
    ours, theirs = env.physics, env.physics.copy()
    messages = []
    for physics, step in ((ours, ours.step), (theirs, lambda n: dm_mujoco.Physics.step(theirs, n))):
        physics.data.qvel[:] = np.nan
        with pytest.raises(control.PhysicsError, match="Physics state is invalid. Warning") as error:
            step(10)
        messages.append(str(error.value))
    assert messages[0] == messages[1]
    fresh = load("chain4", "reach", seed=0).physics  # (MuJoCo's reset after a bad state leaves its count at 1)
    fresh.data.qvel[:] = np.nan
    with fresh.suppress_physics_errors():
        fresh.step(10)  # logged instead
    assert messages[0] in caplog.text


def test_the_step_reads_one_mjdata_buffer():
    physics = load("chain4", "reach").physics
    data, other = physics.data.ptr, physics.copy().data.ptr
    view, offsets = climbing_physics._buffer_view(data, [data.qvel, data.site_xpos, data.qpos])
    for array, offset in zip([data.qvel, data.site_xpos, data.qpos], offsets, strict=True):
        np.testing.assert_array_equal(view[offset:offset + array.size], array.ravel())
    assert offsets[2] == 0 and not view.flags.writeable
    for arrays in ([data.qpos, other.qpos], [data.qpos, data.eq_active]):  # two MjData; not float64
        with pytest.raises(RuntimeError, match="one float64 buffer"):
            climbing_physics._buffer_view(data, arrays)


@pytest.mark.parametrize("domain, task, grip", [("chain4", "reach", "weld"), ("two_arm", "random_route", "weld"),
                                                ("four_limb", "random_route", "weld"), ("two_arm", "reach", "hand"),
                                                ("four_limb", "reach", "hand")])
def test_environment_state_restores_bit_for_bit(domain, task, grip):
    env = load(domain, task, seed=4, time_limit=0.6, grip=grip)
    other = load(domain, task, seed=99, time_limit=0.6, grip=grip)
    actions = np.random.RandomState(0).uniform(-1, 1, (80, env.physics.model.nu))
    time_step = env.reset()
    for action in actions[:17]:
        time_step = env.reset() if time_step.last() else env.step(action)
    other.reset()
    other.set_state(env.get_state())
    for action in actions[17:]:  # through episode ends and resets (the task's random state)
        a, b = env.step(action), other.step(action)
        assert a.step_type == b.step_type and a.reward == b.reward and a.discount == b.discount
        for key in a.observation:
            np.testing.assert_array_equal(a.observation[key], b.observation[key], err_msg=key)


def test_state_under_the_hand_grip_carries_which_hand_holds_its_moment():
    """The hand grip's moment limit is in the model (the holding hand's tendon friction and wrist
    range): a state whose other hand holds restores those too, and continues bit for bit."""
    env, other = load("two_arm", "reach", seed=4, grip="hand"), load("two_arm", "reach", seed=4, grip="hand")
    env.reset(), other.reset()
    physics = env.physics
    pivot = physics.pivot_effector()
    free = physics.free_effector()
    hold = physics.active_holds()[pivot]
    physics.data.qpos[:] = other.physics.data.qpos  # (the same start)
    physics.grab(free, hold)  # now the other hand holds the start hold alone
    m, n = physics.model.ptr, other.physics.model.ptr
    assert not np.array_equal(m.tendon_frictionloss, n.tendon_frictionloss)
    other.set_state(env.get_state())
    np.testing.assert_array_equal(n.tendon_frictionloss, m.tendon_frictionloss)
    np.testing.assert_array_equal(n.actuator_forcerange, m.actuator_forcerange)
    for action in np.random.RandomState(1).uniform(-1, 1, (10, m.nu)):
        a, b = env.step(action), other.step(action)
        np.testing.assert_array_equal(a.observation["joint_angles"], b.observation["joint_angles"])


@pytest.mark.parametrize("domain, span", [("two_arm", None), ("four_limb", None), ("chain4", 0.3)])
def test_the_c_action_map_writes_the_targets_of_the_python_one(domain, span):
    """physics.set_action of a float32 or float64 action runs in C (physics_step.c's
    stick_set_action): the same targets, bit for bit, as the Python map (``action_to_ctrl``),
    clipping, NaN and infinities included, absolute and relative actions; an action of another
    dtype or a broadcast one goes through Python's."""
    env = load(domain, "reach", seed=1, grip="hand")
    env.reset()
    physics = env.physics
    if span is not None:
        physics.relative_actions(span)
    nu = physics.model.nu
    rng = np.random.default_rng(3)
    for k in range(40):
        env.step(rng.uniform(-1, 1, nu))  # (a new state: the unbounded targets add the angles)
        action = rng.uniform(-2, 2, nu)
        action[rng.integers(nu)] = [np.nan, np.inf, -np.inf, 1.0, -1.0][k % 5]
        for a in (action, action.astype(np.float32), action.astype(np.float32).tolist(), np.float32(0.5)):
            expected = physics.action_to_ctrl(a)  # (Python's map, into an array)
            physics.set_action(a)
            assert physics.data.ctrl.tobytes() == expected.tobytes()


def test_a_c_step_reads_the_state_the_frame_would_read():
    """The C control step (stick_control_step) leaves in ``_gathered`` what a fresh read of the
    MjData gives, and a frame after a change of the state (a forward) reads afresh."""
    env = load("two_arm", "reach", seed=2, grip="hand")
    env.reset()
    physics = env.physics
    take, gather, head, _ = physics._gather_io
    rng = np.random.default_rng(0)
    for _ in range(30):
        time_step = env.step(rng.uniform(-1, 1, physics.model.nu).astype(np.float32))
        np.testing.assert_array_equal(head, take(gather))
        if time_step.last():
            env.reset()
    before = head.copy()
    physics.data.qpos[:] += 0.05
    physics.forward()
    physics.frame()
    assert not np.array_equal(head, before)
    np.testing.assert_array_equal(head, take(gather))
