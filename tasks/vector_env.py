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

:class:`SuiteProcessVectorEnv` is the same vector env with whole sub-environments in worker
processes (``processes=2``): there each worker's Python, the resets included, runs on a core of
its own, which the threads cannot give (Python's lock; docs/speed.md has both figures).
"""

from __future__ import annotations

import multiprocessing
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
            _record(env.after_physics(), env, i, batch, rewards, terminated, truncated, finished)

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


def _record(time_step, env, i: int, batch: dict, rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
            finished: np.ndarray) -> None:
    """Environment ``i``'s step (its dm_env ``time_step``, of ``env``) into the vector's outputs."""
    step_type, reward, discount, obs = time_step
    for key, value in obs.items():
        batch[key][i] = value
    rewards[i] = reward
    if step_type == StepType.LAST:  # shimmy's rule: a discount above 0 is a truncation
        truncated[i], terminated[i] = discount > 0, discount <= 0
    finished[i] = env.task.finished


class _Shared:
    """The outputs and actions of a :class:`SuiteProcessVectorEnv` in memory its workers share:
    one block of float64 (each observation key's ``(n, size)``, rewards, then terminated,
    truncated and finished as 0/1) and one of float32 actions ``(n, nu)``."""

    def __init__(self, context, sizes: dict[str, int], n: int, nu: int):
        self.sizes, self.n, self.nu = sizes, n, nu
        self.values = context.RawArray("d", n * (sum(sizes.values()) + 4))
        self.action_values = context.RawArray("f", n * nu)

    def views(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(observations by key, rewards, terminated, truncated, finished, actions)`` over the blocks
        (the flags as float64 0/1)."""
        flat, n, start = np.frombuffer(self.values, dtype=np.float64), self.n, 0
        batch = {}
        for key, size in self.sizes.items():
            batch[key] = flat[start:start + n * size].reshape(n, size)
            start += n * size
        rewards, terminated, truncated, finished = flat[start:start + 4 * n].reshape(4, n)
        return batch, rewards, terminated, truncated, finished, \
            np.frombuffer(self.action_values, dtype=np.float32).reshape(n, self.nu)


class _Share:
    """Sub-environments ``indices`` of a :class:`SuiteProcessVectorEnv`, stepped one by one into
    its shared outputs (in a worker process, or in the env's own)."""

    def __init__(self, domain: str, task: str, indices: list[int], task_kwargs: dict | None,
                 environment_kwargs: dict | None, shared: _Shared):
        self.indices = indices
        self.envs = [SuiteEnv(domain, task, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)
                     for _ in indices]
        self._dm = [env.dm_env for env in self.envs]
        self._views = shared.views()
        self._autoreset = [False] * len(indices)

    def reset(self, seeds: list[int | None], options: dict[str, Any] | None) -> list[dict]:
        """Reset every environment of the share (``seeds``: one each); their reset infos."""
        batch, infos = self._views[0], []
        for k, (i, env, seed) in enumerate(zip(self.indices, self.envs, seeds, strict=True)):
            obs, info = env.reset(seed=seed, options=options)
            for key, value in obs.items():
                batch[key][i] = value
            infos.append(info)
            self._autoreset[k] = False
        return infos

    def step(self) -> None:
        """One step of every environment of the share on its shared action (a reset of those whose
        episode ended at the last one)."""
        batch, rewards, terminated, truncated, finished, actions = self._views
        for k, (i, env) in enumerate(zip(self.indices, self.envs, strict=True)):
            rewards[i] = terminated[i] = truncated[i] = finished[i] = 0.0
            if self._autoreset[k]:
                obs, _ = env.reset()
                for key, value in obs.items():
                    batch[key][i] = value
            else:
                dm = self._dm[k]
                _record(dm.step(actions[i]), dm, i, batch, rewards, terminated, truncated, finished)
            self._autoreset[k] = bool(terminated[i] or truncated[i])

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _worker(domain: str, task: str, indices: list[int], task_kwargs: dict | None, environment_kwargs: dict | None,
            shared: _Shared, pipe) -> None:
    """A :class:`SuiteProcessVectorEnv` worker: the :class:`_Share` of ``indices``, on the commands of
    ``pipe`` (``("step", None)``, ``("reset", (seeds, options))``, ``("close", None)``); it answers each
    with None, the reset's infos, or the exception a command raised."""
    try:
        share = _Share(domain, task, indices, task_kwargs, environment_kwargs, shared)
        pipe.send(None)
    except Exception as error:  # (e.g. a bad task option: the parent raises it)
        pipe.send(error)
        return
    while True:
        command, argument = pipe.recv()
        if command == "close":
            share.close()
            pipe.send(None)
            return
        try:
            pipe.send(share.reset(*argument) if command == "reset" else share.step())
        except Exception as error:
            pipe.send(error)


DEAD_WORKER = "a worker process of the vector env ended (killed, or out of memory)"


class SuiteProcessVectorEnv(VectorEnv):
    """``num_envs`` copies of ``domain``/``task`` in ``processes`` processes, this one and
    ``processes - 1`` workers, each stepping its share of them one by one (Python's lock is per
    process, so each share's Python, its resets included, runs on a core of its own;
    :class:`SuiteVectorEnv` parallelises only the physics). This process steps the first share
    while the workers step theirs: one wake-up per worker and step.

    The same API, seeds and episodes as :class:`SuiteVectorEnv` (sub-environment ``i`` seeded with
    ``seed + i``; autoreset ``NEXT_STEP``; ``infos["finished"]``); the actions and outputs go through
    shared memory, the commands through one pipe per worker. Workers are started with ``context``
    (a :mod:`multiprocessing` start method, default the platform's: ``fork`` on Linux, which starts
    a worker in milliseconds; ``spawn`` imports the suite afresh in each, which registers every
    task: seconds, and needs the ``if __name__ == "__main__"`` guard) and stopped by :meth:`close`
    (or at the garbage collection of the env)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, domain: str, task: str, num_envs: int, *, processes: int = 2, task_kwargs: dict | None = None,
                 environment_kwargs: dict | None = None, context: str | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}: must be a whole number >= 1")
        if isinstance(processes, bool) or not isinstance(processes, int) or processes < 1:
            raise ValueError(f"processes={processes!r}: must be a whole number >= 1")
        probe = SuiteEnv(domain, task, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)
        self.num_envs, self.processes = num_envs, min(processes, num_envs)
        self.autoreset_mode = AutoresetMode.NEXT_STEP
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        probe.close()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        sizes = {key: int(np.prod(space.shape)) for key, space in self.single_observation_space.spaces.items()}
        ctx = multiprocessing.get_context(context)
        self._shared = _Shared(ctx, sizes, num_envs, int(np.prod(self.single_action_space.shape)))
        (self._batch, self._rewards, self._terminated, self._truncated, self._finished,
         self._actions) = self._shared.views()
        self._shares = [share.tolist() for share in np.array_split(np.arange(num_envs), self.processes)]
        self._pipes, self._workers = [], []
        for share in self._shares[1:]:
            parent, child = ctx.Pipe()
            worker = ctx.Process(target=_worker, args=(domain, task, share, task_kwargs, environment_kwargs,
                                                       self._shared, child), daemon=True)
            worker.start()
            child.close()
            self._pipes.append(parent)
            self._workers.append(worker)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._own: _Share | None = None
        try:
            self._own = _Share(domain, task, self._shares[0], task_kwargs, environment_kwargs, self._shared)
            self._answers()  # (each worker answers once its environments are built)
        except BaseException:
            self.close()
            raise

    def _send(self, commands: list[tuple[str, Any]], own: Callable[[], Any]) -> list:
        """Each worker's command, ``own()`` (the same for this process's share) meanwhile, then
        every share's answer, this one's first (:meth:`_answers`; a worker's exception raised
        before this process's)."""
        try:
            for pipe, command in zip(self._pipes, commands, strict=True):
                pipe.send(command)
        except BrokenPipeError:
            raise RuntimeError(DEAD_WORKER) from None
        try:
            mine = own()
        except Exception:
            self._answers()
            raise
        return [mine, *self._answers()]

    def _answers(self) -> list:
        """Every worker's answer to its last command (a worker's exception raised here)."""
        try:
            answers = [pipe.recv() for pipe in self._pipes]
        except EOFError:
            raise RuntimeError(DEAD_WORKER) from None
        for answer in answers:
            if isinstance(answer, BaseException):
                raise answer
        return answers

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        seeds = [None if seed is None else seed + i for i in range(self.num_envs)] if not isinstance(seed, list) \
            else seed
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: {len(seeds)} seeds for {self.num_envs} environments")
        mine = [seeds[i] for i in self._shares[0]]
        answers = self._send([("reset", ([seeds[i] for i in share], options)) for share in self._shares[1:]],
                             lambda: self._own.reset(mine, options))
        infos: dict = {}
        for share, answer in zip(self._shares, answers, strict=True):
            for i, info in zip(share, answer, strict=True):
                infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        return {key: value.copy() for key, value in self._batch.items()}, infos

    def step(self, actions: np.ndarray):
        """One step of every sub-environment (a reset of those whose episode ended at the last one);
        ``infos["finished"]`` as :meth:`SuiteVectorEnv.step`'s."""
        self._actions[:] = actions
        self._send([("step", None)] * len(self._pipes), self._own.step)
        stepped = ~self._autoreset
        terminated, truncated = self._terminated.astype(bool), self._truncated.astype(bool)
        self._autoreset = terminated | truncated
        return ({key: value.copy() for key, value in self._batch.items()}, self._rewards.copy(), terminated,
                truncated, {"finished": self._finished.astype(bool), "_finished": stepped})

    def close_extras(self, **kwargs: Any) -> None:
        own = getattr(self, "_own", None)
        if own is not None:
            own.close()
        for pipe, worker in zip(self._pipes, self._workers, strict=True):
            try:
                pipe.send(("close", None))
                pipe.recv()
            except (OSError, EOFError):  # (the worker is gone already)
                pass
            worker.join(timeout=5)
            if worker.is_alive():
                worker.terminate()
            pipe.close()

    def __del__(self) -> None:
        if not getattr(self, "closed", True) and hasattr(self, "_workers"):
            self.close()
