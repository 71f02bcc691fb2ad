"""The vectorised suite environment: the same episodes as its sub-environments stepped one by one."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.gymnasium_env import SuiteEnv
from tasks.vector_env import SuiteVectorEnv


@pytest.mark.parametrize("grip", ["weld", "hand"])
def test_the_vector_env_steps_as_its_environments_do_one_by_one(grip):
    """Random actions (seed 0) on 4 two_arm reach environments under both grips, over enough steps
    for episodes to end (hand grips break under random actions) and reset: observations, rewards,
    terminations and truncations equal those of the same environments stepped one by one."""
    n, steps = 4, 120
    kwargs = {"grip": grip}
    vector = SuiteVectorEnv("two_arm", "reach", n, threads=2, task_kwargs=kwargs)
    singles = [SuiteEnv("two_arm", "reach", task_kwargs=kwargs) for _ in range(n)]
    obs, _ = vector.reset(seed=3)
    single_obs = [env.reset(seed=3 + i)[0] for i, env in enumerate(singles)]
    for key in obs:
        np.testing.assert_array_equal(obs[key], np.stack([o[key] for o in single_obs]))
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, *vector.action_space.shape)).astype(np.float32)
    ended = np.zeros(n, dtype=bool)
    done = np.zeros(n, dtype=bool)
    for action in actions:
        obs, rewards, terminated, truncated, infos = vector.step(action)
        for i, env in enumerate(singles):
            if done[i]:
                o, _ = env.reset()
                r, term, trunc = 0.0, False, False
            else:
                o, r, term, trunc, _ = env.step(action[i])
            for key in obs:
                np.testing.assert_array_equal(obs[key][i], o[key])
            assert (rewards[i], terminated[i], truncated[i]) == (r, term, trunc)
        done = terminated | truncated
        ended |= done
    if grip == "hand":
        assert ended.any()  # resets were exercised


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="num_envs"):
        SuiteVectorEnv("two_arm", "reach", 0)
    with pytest.raises(ValueError, match="threads"):
        SuiteVectorEnv("two_arm", "reach", 2, threads=0)
