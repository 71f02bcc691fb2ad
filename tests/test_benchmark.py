"""The benchmark (tasks.benchmark): held-out levels, randomised physics, the ladder."""

import numpy as np
import pytest

from stick_mj.infra.exceptions import RouteError
from tasks import benchmark
from tasks.benchmark import SPLITS, PhysicsRanges, load, scored_level

RANDOM = PhysicsRanges()


def holds(env):
    return {h: tuple(env.physics.hold_position(h)) for h in env.task.route.holds}


def test_splits_are_disjoint_and_named():
    (a, b), (c, d) = SPLITS["train"], SPLITS["test"]
    assert a == 0 and b == c and d == 2**32  # adjacent ranges: no level is in both, all are seeds
    assert scored_level(0) == 2**31 and scored_level(99) == 2**31 + 99
    with pytest.raises(RouteError, match="is not a level of the train split"):
        load("two_arm", "reach", split="train", level=scored_level(0))
    with pytest.raises(RouteError, match="is not a level of the test split"):
        load("two_arm", "reach", split="test", level=5)
    with pytest.raises(RouteError, match="split='val'"):
        load("two_arm", "reach", split="val")
    with pytest.raises(RouteError, match="k=-1"):
        scored_level(-1)


@pytest.mark.parametrize("domain, task", benchmark.TASKS)
def test_a_level_is_one_wall_and_training_draws_train_levels(domain, task):
    env = load(domain, task, split="train", random=0, levels=3)
    seen = {}
    for _ in range(6):
        env.reset()
        level = env.task.layout.level
        assert 0 <= level < 3
        assert seen.setdefault(level, holds(env)) == holds(env)  # a level's wall is always the same
    assert len(seen) >= 2
    scored = [load(domain, task, split="test", random=seed, level=scored_level(4)) for seed in (0, 1)]
    for env in scored:
        env.reset()
    assert holds(scored[0]) == holds(scored[1]) and holds(scored[0]) not in seen.values()
    assert env.task.route.holds.keys() == holds(env).keys()
    assert (benchmark.holds_of(domain, task) == 1) == (task == "reach")


def test_the_grip_is_the_hand_unless_given():
    assert load("two_arm", "reach", split="train").physics.scene.options.grip == "hand"
    assert load("two_arm", "reach", split="train", grip="weld").physics.scene.options.grip == "weld"


def test_randomised_physics_per_level_within_its_ranges():
    env = load("two_arm", "holds5", split="test", random=0, physics=RANDOM)
    nominal = load("two_arm", "holds5", split="test", random=0)
    nominal.reset()
    m0 = nominal.physics.model
    limits0 = nominal.physics.scene.grip_limits
    draws = {}
    for k in range(4):
        env.task.layout.fixed = scored_level(k)
        for _ in range(2):
            env.reset()
            m = env.physics.model
            mass = m.body_mass[1:] / m0.body_mass[1:]
            assert np.allclose(mass, mass[0]) and abs(mass[0] - 1) <= RANDOM.mass
            assert np.allclose(m.body_inertia[1:] / m0.body_inertia[1:], mass[0])
            # the COM is where it was (MuJoCo divides by the subtree masses, scaled too)
            np.testing.assert_allclose(m.body_subtreemass[1:] / m0.body_subtreemass[1:], mass[0])
            gravity = m.opt.gravity[2] / m0.opt.gravity[2]
            grip = env.physics.scene.grip_limits.torque / limits0.torque
            assert abs(gravity - 1) <= RANDOM.gravity and abs(grip - 1) <= RANDOM.grip
            assert env.physics.scene.grip_limits.force / limits0.force == pytest.approx(grip)
            assert 0 <= env.physics.motor_noise <= RANDOM.motor_noise
            draw = (mass[0], gravity, grip, env.physics.motor_noise)
            assert draws.setdefault(k, draw) == draw  # fixed per level: every policy scored on the same physics
    assert len({d[1] for d in draws.values()}) == 4
    env.task.layout.ranges = None
    env.reset()
    np.testing.assert_array_equal(env.physics.model.body_mass, m0.body_mass)
    assert env.physics.motor_noise == 0 and env.physics.scene.grip_limits == limits0


def test_motor_noise_perturbs_and_is_seeded():
    def run(ranges, seed):
        env = load("two_arm", "reach", split="test", random=seed, level=scored_level(2), grip="weld", physics=ranges)
        env.reset()
        actions = np.random.RandomState(0).uniform(-1, 1, (30, 5))
        return np.concatenate([env.step(a).observation["joint_angles"] for a in actions])

    noisy = PhysicsRanges(mass=0, gravity=0, friction=0, grip=0, motor_noise=1.0)
    quiet = PhysicsRanges(mass=0, gravity=0, friction=0, grip=0, motor_noise=0.0)
    np.testing.assert_array_equal(run(noisy, 3), run(noisy, 3))
    assert not np.array_equal(run(noisy, 3), run(quiet, 3))
    assert not np.array_equal(run(noisy, 3), run(noisy, 4))


def test_a_checkpointed_episode_continues_bit_for_bit():
    """Environment.get_state holds what the randomised physics changes (masses, gravity,
    friction, grip limits, motor noise), so a restored environment goes on exactly."""
    actions = np.random.RandomState(1).uniform(-1, 1, (40, 5))
    ranges = PhysicsRanges(motor_noise=0.5)
    env = load("two_arm", "reach", split="train", random=5, physics=ranges)
    env.reset()
    for a in actions[:10]:
        env.step(a)
    state = env.get_state()
    after = [env.step(a) for a in actions[10:]]
    other = load("two_arm", "reach", split="train", random=6, physics=ranges)  # the run's options, another state
    other.reset()
    other.set_state(state)
    again = [other.step(a) for a in actions[10:]]
    for x, y in zip(after, again, strict=True):
        assert x.step_type == y.step_type and x.reward == y.reward
        for key in x.observation:
            np.testing.assert_array_equal(x.observation[key], y.observation[key], err_msg=key)


def test_bad_options_are_one_line():
    with pytest.raises(RouteError, match="mass=2: must be a number in"):
        load("two_arm", "reach", split="train", physics=PhysicsRanges(mass=2))
    with pytest.raises(RouteError, match="motor_noise=nan"):
        load("two_arm", "reach", split="train", physics=PhysicsRanges(motor_noise=float("nan")))
    with pytest.raises(RouteError, match="'two_arm/standard_route': is not a benchmark task"):
        load("two_arm", "standard_route", split="train")
    with pytest.raises(RouteError, match="levels=0"):
        load("two_arm", "reach", split="train", levels=0)


def test_score_runs_the_scored_levels_in_order():
    rows = benchmark.score(lambda env: (lambda ts: np.zeros(5, np.float32)), "two_arm", "reach", episodes=2)
    assert [r["level"] for r in rows] == [scored_level(0), scored_level(1)]
    assert all(r["steps"] <= 500 and r["holds"] == int(r["finished"]) for r in rows)


def test_relative_actions_move_every_target_from_its_joints_angle():
    env = load("two_arm", "reach", split="test", random=0, level=scored_level(0), actions="relative")
    env.reset()
    physics = env.physics
    m = physics.model.ptr
    actuated = m.jnt_qposadr[m.actuator_trnid[:, 0]]  # each actuator's joint's qpos address
    qpos = physics.data.qpos[actuated].copy()
    action = np.array([0.0, 1.0, -1.0, 0.5, 2.0])
    physics.set_action(action)
    np.testing.assert_allclose(physics.data.ctrl, qpos + benchmark.RELATIVE_SPAN * np.clip(action, -1, 1))
    np.testing.assert_allclose(physics.ctrl_to_action(physics.data.ctrl), np.clip(action, -1, 1))
    copied = physics.copy()
    assert copied.action_span == benchmark.RELATIVE_SPAN
    absolute = load("two_arm", "reach", split="test", random=0, level=scored_level(0))
    absolute.reset()
    absolute.physics.set_action(np.zeros(5))
    assert not np.allclose(absolute.physics.data.ctrl, absolute.physics.data.qpos[actuated])
    with pytest.raises(RouteError, match="actions='delta'"):
        load("two_arm", "reach", split="test", actions="delta")
