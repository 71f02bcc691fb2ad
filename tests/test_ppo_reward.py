"""train.ppo's training rewards: the finish's sparse reward with the task's as a potential, and the
penalty on a grip's load (docs/rl.md, *Training rewards*)."""

import numpy as np
import pytest

import train.ppo as ppo
from tasks import benchmark


def episode(args, *, seed, steps=500):
    """A random episode of the benchmark's two_arm reach: the task's reward before each step, the
    training rewards, and the last time step."""
    env = benchmark.load("two_arm", "reach", split="train", random=seed, actions="relative")
    rng = np.random.default_rng(seed)
    time_step = env.reset()
    first = env.task.get_reward(env.physics)
    rewards, shares = [], []
    for _ in range(steps):
        before = env.task.get_reward(env.physics)
        time_step = env.step(rng.uniform(-1, 1, 5))
        rewards.append(ppo.training_reward(args, env, time_step, before))
        monitor = env.physics.grip_monitor
        shares.append(float(monitor.force.max()) / monitor.limits.force)
        if time_step.last():
            break
    return first, np.array(rewards), np.array(shares), time_step


def test_the_potential_telescopes_to_minus_its_start_on_a_fall():
    """sum_t gamma^t (gamma phi(s_t+1) - phi(s_t)) = -phi(s_0) when the episode falls (phi = 0 after)."""
    args = ppo.Args(reward="finish", shaping=0.7, gamma=0.97, grip="hand", benchmark=True)
    first, rewards, _, last = episode(args, seed=4)
    assert last.last() and last.discount == 0.0 and len(rewards) > 1  # random actions break the grip
    discounts = args.gamma ** np.arange(len(rewards))
    assert float(discounts @ rewards) == pytest.approx(-args.shaping * first, abs=1e-12)
    assert first > 0.0


def test_the_potential_telescopes_at_the_time_limit():
    """Cut by the time limit: the sum is gamma^T phi(s_T) - phi(s_0), the last state's potential kept."""
    args = ppo.Args(reward="finish", shaping=0.5, grip="hand", benchmark=True)
    env = benchmark.load("two_arm", "reach", split="train", random=1, actions="relative", time_limit=0.4)
    time_step = env.reset()
    first, total, t = env.task.get_reward(env.physics), 0.0, 0
    while not time_step.last():
        before = env.task.get_reward(env.physics)
        time_step = env.step(np.zeros(5))
        total += args.gamma ** t * ppo.training_reward(args, env, time_step, before)
        t += 1
    assert time_step.discount == 1.0 and not env.task.finished and t == 20
    assert total == pytest.approx(args.shaping * (args.gamma ** t * time_step.reward - first), abs=1e-12)


def test_the_task_reward_is_scaled_and_the_load_penalty_counts_from_its_share():
    plain = ppo.Args(reward="task", grip="hand", benchmark=True)
    loaded = ppo.Args(reward="task", load_penalty=0.2, grip="hand", benchmark=True)
    _, a, shares, _ = episode(plain, seed=4)
    _, b, _, _ = episode(loaded, seed=4)
    penalty = 0.2 * np.maximum(0.0, shares - ppo.LOAD_FROM) / (1.0 - ppo.LOAD_FROM)
    assert (penalty > 0).any() and (penalty == 0).any()  # the random episode passes 0.8 of the limit and not
    np.testing.assert_allclose(b, a - penalty, rtol=0, atol=1e-15)
    env = benchmark.load("two_arm", "reach", split="train", random=4, actions="relative")
    env.reset()
    rewards = [env.step(np.random.default_rng(4).uniform(-1, 1, 5)).reward]
    assert a[0] == pytest.approx((1 - plain.gamma) * rewards[0], abs=0)


def test_a_tiny_run_with_the_finish_reward_and_the_load_penalty(tmp_path):
    tiny = ["--num-envs", "2", "--num-steps", "16", "--num-minibatches", "2", "--update-epochs", "2",
            "--total-steps", "64", "--eval-episodes", "1", "--no-progress", "--benchmark", "--domain", "two_arm",
            "--actions", "relative", "--reward", "finish", "--shaping", "0.4", "--load-penalty", "0.01"]
    assert ppo.main([*tiny, "--out", str(tmp_path / "run")]) == 0
    policy = ppo.LearnedPolicy.load(tmp_path / "run" / "policy.safetensors")
    args = policy.info["args"]
    assert (args["reward"], args["shaping"], args["load_penalty"], args["grip"]) == ("finish", 0.4, 0.01, "hand")
