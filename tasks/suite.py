"""The climbing task suite, laid out like ``dm_control.suite``.

```python
from tasks import suite
env = suite.load("two_arm", "reach", task_kwargs={"random": 0})
```

Each domain module (:mod:`tasks.chain4`, :mod:`tasks.two_arm`, :mod:`tasks.four_limb`) holds ``SUITE``, a
``containers.TaggedTasks`` of task factories ``(time_limit=..., random=None,
environment_kwargs=None, **task options)`` returning a ``control.Environment``. The tags
``benchmarking``, ``easy``, ``hard`` and ``no_reward_visualization`` give the subsets below.
"""

from __future__ import annotations

import collections

from dm_control.rl import control

from tasks import chain4, four_limb, two_arm

DOMAINS = {"chain4": chain4, "four_limb": four_limb, "two_arm": two_arm}
"""Domain name -> its module (``SUITE``, ``Physics``, the task constants)."""


def _get_tasks(tag: str | None) -> tuple[tuple[str, str], ...]:
    """``(domain, task)`` pairs of every task carrying ``tag`` (all tasks for ``None``)."""
    out = []
    for domain_name in sorted(DOMAINS):
        tasks = DOMAINS[domain_name].SUITE
        if tag is not None:
            tasks = tasks.tagged(tag)
        out.extend((domain_name, task_name) for task_name in tasks)
    return tuple(out)


ALL_TASKS = _get_tasks(None)
BENCHMARKING = _get_tasks("benchmarking")
EASY = _get_tasks("easy")
HARD = _get_tasks("hard")
EXTRA = tuple(sorted(set(ALL_TASKS) - set(BENCHMARKING)))
NO_REWARD_VIZ = _get_tasks("no_reward_visualization")
"""Tasks whose bodies are not recoloured by the reward (all, so far: no ``visualize_reward``)."""
REWARD_VIZ = tuple(sorted(set(ALL_TASKS) - set(NO_REWARD_VIZ)))

TASKS_BY_DOMAIN = collections.OrderedDict((domain, tuple(t for d, t in ALL_TASKS if d == domain))
                                          for domain in dict.fromkeys(d for d, _ in ALL_TASKS))


def load(domain_name: str, task_name: str, task_kwargs: dict | None = None,
         environment_kwargs: dict | None = None) -> control.Environment:
    """The environment of ``task_name`` in ``domain_name``.

    ``task_kwargs`` go to the task factory (``random`` seed, ``time_limit``, task options
    such as ``n_holds``); ``environment_kwargs`` to ``control.Environment`` (e.g.
    ``flat_observation=True``). Unknown names raise ``ValueError``, as dm_control does.
    """
    if domain_name not in DOMAINS:
        raise ValueError(f"Domain {domain_name!r} does not exist (domains: {', '.join(sorted(DOMAINS))}).")
    domain = DOMAINS[domain_name]
    if task_name not in domain.SUITE:
        raise ValueError(f"Task {task_name!r} does not exist in domain {domain_name!r} "
                         f"(tasks: {', '.join(domain.SUITE)}).")
    task_kwargs = dict(task_kwargs or {})
    if environment_kwargs is not None:
        task_kwargs["environment_kwargs"] = environment_kwargs
    return domain.SUITE[task_name](**task_kwargs)
