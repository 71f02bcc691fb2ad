"""The suite as Gymnasium environments, through shimmy's dm_control compatibility env.

```python
import gymnasium as gym

env = gym.make("tasks.gymnasium_env:stick_mj/chain4-reach-v0")  # gymnasium imports the module named first
obs, info = env.reset(seed=0)        # the same seed, the same episode (the task's random is reseeded)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
```

Gymnasium 1.x has no plugin entry points (1.0 removed the ``gymnasium.envs`` group that 0.26-0.29
loaded on ``import gymnasium``): an id is found once its module is imported, which the
``module:id`` form above does; after ``import tasks.gymnasium_env`` the plain
``stick_mj/chain4-reach-v0`` works too. Each spec has ``max_episode_steps``, the task's default
time limit in control steps (500 for ``reach``); a ``task_kwargs`` time limit ends the episode
in the environment itself, so pass ``max_episode_steps`` with a longer one.

Observations are a ``Dict`` of float64 ``Box`` es (``grips`` in [0, 1], the rest unbounded, as
the dm_control specs say; ``gymnasium.wrappers.FlattenObservation`` makes one vector);
actions a float32 ``Box`` in [-1, 1]. shimmy maps a ``LAST`` step with discount 0 (a fall) to
``terminated`` and one with discount 1 to ``truncated``: the time limit, and also the finish,
whose discount is 1 because it counts as absorbing at the maximal reward (bootstrapping from
it is right). ``info["finished"]`` tells the finish apart. Needs the optional ``[gym]`` extra (gymnasium, shimmy).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
from shimmy.dm_control_compatibility import DmControlCompatibilityV0

from tasks import benchmark, suite
from tasks.benchmark import benchmark_id, env_id

RENDER = {"height": 240, "width": 320, "camera_id": "track"}
"""Default ``render_kwargs`` of ``render_mode="rgb_array"``."""


class SuiteEnv(DmControlCompatibilityV0):
    """shimmy's compatibility env whose ``reset(seed=s)`` reseeds the task (shimmy alone only
    reseeds its own ``np_random``, so two resets with one seed would start differently)."""

    def __init__(self, domain: str, task: str, *, task_kwargs: dict | None = None,
                 environment_kwargs: dict | None = None, render_mode: str | None = None,
                 render_kwargs: dict | None = None, env=None):
        env = env if env is not None else suite.load(domain, task, task_kwargs, environment_kwargs)
        kwargs = dict(RENDER, **(render_kwargs or {})) if render_mode == "rgb_array" else render_kwargs
        super().__init__(env, render_mode=render_mode, render_kwargs=kwargs)

    @property
    def dm_env(self):
        """The wrapped ``control.Environment``."""
        return self._env

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._env.task.seed(seed)
        return super().reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        info["finished"] = self._env.task.finished
        return obs, reward, terminated, truncated, info


class BenchmarkEnv(SuiteEnv):
    """A benchmark task (:mod:`tasks.benchmark`) on one split's levels; ``reset(options={"level":
    L})`` plays level ``L`` (e.g. ``benchmark.scored_level(k)``), ``info["level"]`` says which;
    ``gymnasium.make(id, actions="relative")`` gives the benchmark's relative actions."""

    def __init__(self, domain: str, task: str, *, split: str, grip: str = "hand", physics: bool = False,
                 levels: int | None = None, actions: str = "absolute", render_mode: str | None = None,
                 render_kwargs: dict | None = None):
        env = benchmark.load(domain, task, split=split, grip=grip, levels=levels,
                             physics=benchmark.PhysicsRanges() if physics else None, actions=actions)
        super().__init__(domain, task, render_mode=render_mode, render_kwargs=render_kwargs, env=env)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        layout = self._env.task.layout
        layout.fixed = None if options is None else options.get("level")
        if layout.fixed is not None and not layout.start <= layout.fixed < layout.stop:
            raise ValueError(f"level {layout.fixed} is not a level of the {layout.split} split")
        obs, info = super().reset(seed=seed, options=options)
        info["level"] = layout.level
        return obs, info


def max_episode_steps(domain: str, task: str) -> int:
    """The task's default time limit in control steps: the step at which its environment
    ends an episode (``control.Environment``'s step limit; building it takes ~50 ms)."""
    return math.ceil(suite.load(domain, task)._step_limit)


def register() -> None:
    """Register ``stick_mj/<domain>-<task>-v0`` for every task of the suite and
    ``stick_mj/<domain>-<task>-<split>-v0`` for every benchmark task and split (idempotent)."""
    for domain, task in suite.ALL_TASKS:
        if env_id(domain, task) not in gymnasium.registry:
            gymnasium.register(env_id(domain, task), entry_point=SuiteEnv, kwargs={"domain": domain, "task": task},
                               max_episode_steps=max_episode_steps(domain, task))
    for domain, task in benchmark.TASKS:
        suite_task, options = benchmark.LADDER[task][domain]
        steps = math.ceil(suite.load(domain, suite_task, task_kwargs=options)._step_limit)
        for split in benchmark.SPLITS:
            if benchmark_id(domain, task, split) not in gymnasium.registry:
                gymnasium.register(benchmark_id(domain, task, split), entry_point=BenchmarkEnv,
                                   kwargs={"domain": domain, "task": task, "split": split}, max_episode_steps=steps)


register()
