"""N environments of one suite task stepped in one call, as Gymnasium's vector API expects.

```python
from tasks.vector_env import SuiteVectorEnv

envs = SuiteVectorEnv("two_arm", "reach", num_envs=8, threads=2)
obs, infos = envs.reset(seed=0)          # sub-environment i is seeded with 0 + i
obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
```

Each sub-environment is a :class:`tasks.gymnasium_env.SuiteEnv` (its spaces, its seeding, its
observations and its ``info["finished"]``); a step runs every task's ``before_step``, then the
physics of all of them in one call of :func:`stick_mj.simulation.physics_step.run_batch` (the substeps and
the grips' breaking rule in C, on ``threads`` threads without Python's lock; meanwhile Python resets
the sub-environments whose episode ended at the last step), and each task's ``after_step``,
reward, observation and termination as soon as its own physics has stepped (while the threads
step the others' physics: Python's share of a step overlaps C's). The same seeds give the same episodes as
the sub-environments stepped one by one (``tests/test_vector_env.py``). Autoreset is Gymnasium's
default ``NEXT_STEP``: the step after an episode's last one resets that sub-environment (its
action ignored, reward 0) — also what ``control.Environment`` does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from dm_env import StepType
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from stick_mj.simulation.physics_step import run_batch
from tasks.gymnasium_env import SuiteEnv


class SuiteVectorEnv(VectorEnv):
    """``num_envs`` copies of ``domain``/``task`` (module docstring); ``threads``: how many threads
    step their physics (at most the machine's cores are useful)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, domain: str, task: str, num_envs: int, *, threads: int = 2, task_kwargs: dict | None = None,
                 environment_kwargs: dict | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}: must be a whole number >= 1")
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads={threads!r}: must be a whole number >= 1")
        self.envs = [SuiteEnv(domain, task, task_kwargs=task_kwargs,
                              environment_kwargs=environment_kwargs) for _ in range(num_envs)]
        self.num_envs, self.threads = num_envs, threads
        self.autoreset_mode = AutoresetMode.NEXT_STEP
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._dm = [env.dm_env for env in self.envs]
        self._observations = create_empty_array(self.single_observation_space, n=num_envs, fn=np.zeros)
        self._autoreset = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        seeds = [None if seed is None else seed + i for i in range(self.num_envs)] if not isinstance(seed, list) \
            else seed
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: {len(seeds)} seeds for {self.num_envs} environments")
        out = [env.reset(seed=s, options=options) for env, s in zip(self.envs, seeds, strict=True)]
        self._autoreset[:] = False
        infos: dict = {}
        for i, (_, info) in enumerate(out):
            infos = self._add_info(infos, info, i)
        return concatenate(self.single_observation_space, [obs for obs, _ in out], self._observations), infos

    def step(self, actions: np.ndarray):
        """One step of every sub-environment (a reset of those whose episode ended at the last one).

        ``infos["finished"]`` (with its mask ``"_finished"``, Gymnasium's convention) says which
        stepped environments finished their route."""
        n = self.num_envs
        rewards, terminated, truncated = np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        finished, stepped = np.zeros(n, dtype=bool), ~self._autoreset
        batch = self._observations
        stepping, resetting = [], np.flatnonzero(self._autoreset).tolist()
        for env, action, reset in zip(self._dm, actions, self._autoreset.tolist(), strict=True):
            if not reset:
                env.task.before_step(action, env.physics)
                stepping.append(env)

        def resets() -> None:  # (while the others' physics runs on the pool's threads)
            for i in resetting:
                obs, _ = self.envs[i].reset()
                for key, value in obs.items():
                    batch[key][i] = value

        def after(i: int) -> None:  # (as soon as environment i's physics has stepped)
            env = self._dm[i]
            step_type, reward, discount, obs = env.after_physics()
            for key, value in obs.items():
                batch[key][i] = value
            rewards[i] = reward
            if step_type == StepType.LAST:  # shimmy's rule: a discount above 0 is a truncation
                truncated[i], terminated[i] = discount > 0, discount <= 0
            finished[i] = env.task.finished

        self._step_physics(stepping, np.flatnonzero(stepped).tolist(), meanwhile=resets, then=after)
        self._autoreset = terminated | truncated
        observations = {key: value.copy() for key, value in batch.items()}  # (the caller may keep them)
        return observations, rewards, terminated, truncated, {"finished": finished, "_finished": stepped}

    def _step_physics(self, envs: list, indices: list[int], *, meanwhile: Callable[[], None],
                      then: Callable[[int], None]) -> None:
        """``physics.step(n_sub_steps)`` of every environment of ``envs`` (sub-environments
        ``indices``), in one call where they allow it; ``meanwhile`` (work on the other environments)
        runs while the first such call steps, ``then(index)`` once an environment has stepped."""
        batched = [(env, i) for env, i in zip(envs, indices, strict=True) if env.physics.batchable()]
        for env, i in zip(envs, indices, strict=True):
            if not env.physics.batchable():
                env.physics.step(env.n_sub_steps)
                then(i)
        later: Callable[[], None] | None = meanwhile
        for n_sub_steps in sorted({env.n_sub_steps for env, _ in batched}):
            group = [(env.physics, i) for env, i in batched if env.n_sub_steps == n_sub_steps]
            before = [physics.begin_batch_step() for physics, _ in group]

            def ended(j: int, group: list = group, before: list = before) -> None:
                physics, i = group[j]
                physics.check_warnings(before[j])
                then(i)

            run_batch([physics.stepper for physics, _ in group], n_sub_steps, threads=self.threads, meanwhile=later,
                      then=ended)
            later = None
        if later is not None:
            later()

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
