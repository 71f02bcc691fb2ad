"""The Gymnasium bridge (tasks.gymnasium_env): gymnasium's own env checker on every task."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tasks.gymnasium_env as bridge
from tasks import climbing, suite

TASKS = [pytest.param(d, t, id=f"{d}-{t}") for d, t in suite.ALL_TASKS]
SHORT = {"time_limit": 0.2}


@pytest.mark.parametrize("domain, task", TASKS)
def test_env_checker_passes(domain, task):
    env = gymnasium.make(bridge.env_id(domain, task), task_kwargs=SHORT, render_mode="rgb_array",
                         render_kwargs={"height": 48, "width": 64})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # the only warnings: unbounded observations (positions, angles, velocities have no bounds),
    # and that gymnasium.make wraps the env (its checker then checks the unwrapped one)
    allowed = ("observation space minimum value is -infinity", "observation space maximum value is infinity",
               "is different from the unwrapped version")
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in allowed)]
    assert not unexpected
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (env.unwrapped.dm_env.physics.model.nu,)
    grips = env.observation_space["grips"]
    assert np.all(grips.low == 0.0) and np.all(grips.high == 1.0)
    env.reset(seed=0)
    assert env.render().shape == (48, 64, 3)
    env.close()


def test_same_seed_same_episode_and_episode_ends():
    env = gymnasium.make("stick_mj/two_arm-reach-v0", task_kwargs=SHORT)
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    other, _ = env.reset(seed=4)
    for key in first:
        np.testing.assert_array_equal(first[key], again[key], err_msg=key)
    assert not np.array_equal(first["goal"], other["goal"])
    dm = suite.load("two_arm", "reach", task_kwargs={"random": 3}).reset().observation
    np.testing.assert_array_equal(first["goal"], dm["goal"])
    steps, truncated, terminated = 0, False, False
    while not (truncated or terminated):
        _, reward, terminated, truncated, info = env.step(np.zeros(5, np.float32))
        steps += 1
        assert 0.0 <= reward <= 1.0
    assert steps == 10 and truncated and not terminated and info["finished"] is False


def test_finish_is_truncated_and_reported():
    env = gymnasium.make("stick_mj/chain4-reach-v0")
    env.reset(seed=0)
    physics = env.unwrapped.dm_env.physics
    physics.set_hold_position("goal", physics.effector_position(physics.free_effector()) + [0.5 * climbing.SLACK, 0])
    physics.forward()
    _, reward, terminated, truncated, info = env.step(physics.ctrl_to_action(physics.data.ctrl).astype(np.float32))
    assert reward == 1.0 and truncated and not terminated and info["finished"] is True


@pytest.mark.parametrize("domain, task", TASKS)
def test_spec_has_the_tasks_episode_length(domain, task):
    spec = gymnasium.spec(bridge.env_id(domain, task))
    env = suite.load(domain, task)
    assert spec.max_episode_steps == round(env._step_limit) > 0


def test_an_episode_lasts_max_episode_steps():
    env = gymnasium.make("stick_mj/two_arm-reach-v0")
    env.reset(seed=5)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(5, np.float32))
        steps, done = steps + 1, terminated or truncated
    assert steps == env.spec.max_episode_steps == 500 and truncated and not terminated


def test_module_prefixed_id_needs_no_import_and_headless_render_needs_no_mujoco_gl(tmp_path):
    """gymnasium.make('tasks.gymnasium_env:stick_mj/...') in a fresh interpreter that imported
    nothing of ours, with neither MUJOCO_GL nor a display set: it renders (tasks/__init__.py)."""
    import os
    import subprocess
    import sys

    code = ("import gymnasium as gym\n"
            "env = gym.make('tasks.gymnasium_env:stick_mj/chain4-reach-v0', render_mode='rgb_array')\n"
            "env.reset(seed=0)\n"
            "print(env.spec.max_episode_steps, env.render().shape)\n")
    environ = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    environ["PYTHONPATH"] = root
    done = subprocess.run([sys.executable, "-c", code], env=environ, cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["500", "(240,", "320,", "3)"]


@pytest.mark.parametrize("split", ["train", "test"])
def test_benchmark_ids_pass_the_env_checker_and_name_their_levels(split):
    from tasks import benchmark

    env = gymnasium.make(f"stick_mj/two_arm-holds5-{split}-v0", render_mode="rgb_array",
                         render_kwargs={"height": 48, "width": 64})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)
    assert env.spec.max_episode_steps == 2000 and env.unwrapped.dm_env.physics.scene.options.grip == "hand"
    start, stop = benchmark.SPLITS[split]
    _, info = env.reset(seed=1)
    assert start <= info["level"] < stop
    level = start + 7
    first, info = env.reset(seed=1, options={"level": level})
    again, _ = env.reset(seed=2, options={"level": level})
    assert info["level"] == level
    np.testing.assert_array_equal(first["goal"], again["goal"])  # a level is one wall whatever the seed
    with pytest.raises(ValueError, match="is not a level of the"):
        env.reset(options={"level": stop})


def test_benchmark_ids_take_relative_actions():
    """``actions="relative"``: a zero action holds every joint's target at its angle (the suite's maps a
    bounded joint to the middle of its range)."""
    from tasks import benchmark

    env = gymnasium.make("stick_mj/two_arm-reach-test-v0", actions="relative")
    env.reset(seed=0, options={"level": benchmark.scored_level(0)})
    physics = env.unwrapped.dm_env.physics
    assert physics.action_span == benchmark.RELATIVE_SPAN
    angles = physics.data.qpos[physics._act_qpos].copy()
    env.step(np.zeros(5, dtype=np.float32))
    np.testing.assert_allclose(physics.data.ctrl, angles, atol=1e-12)
    with pytest.raises(Exception, match="actions"):
        gymnasium.make("stick_mj/two_arm-reach-test-v0", actions="sideways")
