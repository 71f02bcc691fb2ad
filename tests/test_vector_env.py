"""The vectorised suite environment: the same episodes as its sub-environments stepped one by one."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.climbing import Climb
from tasks.gymnasium_env import SuiteEnv
from tasks.vector_env import SuiteProcessVectorEnv, SuiteVectorEnv

VECTORS = {"threads": lambda n, kwargs: SuiteVectorEnv("two_arm", "reach", n, threads=2, task_kwargs=kwargs),
           "processes": lambda n, kwargs: SuiteProcessVectorEnv("two_arm", "reach", n, processes=2,
                                                                task_kwargs=kwargs)}


@pytest.mark.parametrize("grip", ["weld", "hand"])
@pytest.mark.parametrize("kind", sorted(VECTORS))
def test_the_vector_env_steps_as_its_environments_do_one_by_one(grip, kind):
    """Random actions (seed 0) on 4 two_arm reach environments under both grips, over enough steps
    for episodes to end (hand grips break under random actions) and reset: observations, rewards,
    terminations, truncations and the finish flags of both vector envs (physics on threads, whole
    environments in worker processes) equal those of the same environments stepped one by one."""
    n, steps = 4, 120
    kwargs = {"grip": grip}
    vector = VECTORS[kind](n, kwargs)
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
                r, term, trunc, info = 0.0, False, False, {"finished": False}
            else:
                o, r, term, trunc, info = env.step(action[i])
            for key in obs:
                np.testing.assert_array_equal(obs[key][i], o[key])
            assert (rewards[i], terminated[i], truncated[i]) == (r, term, trunc)
            assert infos["_finished"][i] == (not done[i]) and infos["finished"][i] == info["finished"]
        done = terminated | truncated
        ended |= done
    vector.close()
    if grip == "hand":
        assert ended.any()  # resets were exercised


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="num_envs"):
        SuiteVectorEnv("two_arm", "reach", 0)
    with pytest.raises(ValueError, match="threads"):
        SuiteVectorEnv("two_arm", "reach", 2, threads=0)
    with pytest.raises(ValueError, match="processes"):
        SuiteProcessVectorEnv("two_arm", "reach", 2, processes=0)


def test_a_worker_s_error_is_raised_in_the_parent_and_a_dead_worker_is_reported(monkeypatch):
    def refuse(self, action, physics):
        raise ValueError("refused in the worker")

    monkeypatch.setattr(Climb, "before_step", refuse)  # (the forked workers inherit it)
    vector = SuiteProcessVectorEnv("two_arm", "reach", 2, processes=2, context="fork")
    vector.reset(seed=0)
    with pytest.raises(ValueError, match="refused in the worker"):
        vector.step(vector.action_space.sample())
    vector.close()
    monkeypatch.undo()
    vector = SuiteProcessVectorEnv("two_arm", "reach", 2, processes=2, context="fork")
    vector.reset(seed=0)
    vector._workers[0].kill()  # (the second share's: this process steps the first)
    vector._workers[0].join()
    with pytest.raises(RuntimeError, match="worker process"):
        vector.step(vector.action_space.sample())
    vector.close()
