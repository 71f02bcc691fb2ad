"""The benchmark: held-out walls, randomised physics, a ladder of tasks under the honest grip.

```python
from tasks import benchmark

env = benchmark.load("two_arm", "reach", split="train", random=0)              # training
env = benchmark.load("two_arm", "reach", split="test", level=benchmark.scored_level(7))  # scoring
```

A level seeds one wall (the holds of the suite's own generator, :attr:`tasks.climbing.Climb.layout`,
drawn from ``RandomState(level)``) and, with :class:`PhysicsRanges`, its physics; the ``train`` and
``test`` splits are disjoint ranges of levels. :data:`LADDER` is ``reach``, ``holds5`` and ``wall`` per
domain, under the ``hand`` grip unless ``grip=`` says; ``actions="relative"`` makes every joint's
target its angle plus ``0.2 a`` rad. :func:`parse_env_id` is the one reader of the Gymnasium ids
(``stick_mj/<domain>-<task>[-<split>]-v0``). The splits, the ladder, the physics ranges and why
relative actions: docs/rl.md, *The benchmark*.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import numpy as np
from dm_control.rl import control

from stick_mj.infra.exceptions import RouteError, field_error
from tasks import suite

NAMESPACE = "stick_mj"
VERSION = 0
_ID = re.compile(rf"{NAMESPACE}/([a-z0-9_]+)-([a-z0-9_]+)-v{VERSION}")

SPLITS = {"train": (0, 2**31), "test": (2**31, 2**32)}
"""Each split's levels, ``[start, stop)``: disjoint, and within the seeds ``RandomState`` takes."""
ACTIONS = ("absolute", "relative")
RELATIVE_SPAN = 0.2
"""rad: with ``actions="relative"`` a joint's target is its angle + ``RELATIVE_SPAN * a``."""
PHYSICS_STREAM = 1
"""``RandomState([level, PHYSICS_STREAM])`` draws a level's physics (``RandomState(level)`` its holds)."""

LADDER = {
    "reach": {"chain4": ("reach", {}), "two_arm": ("reach", {}), "four_limb": ("reach", {})},
    "holds5": {"chain4": ("random_route", {"n_holds": 5}), "two_arm": ("random_route", {"n_holds": 5}),
               "four_limb": ("random_route", {"n_holds": 4})},
    "wall": {"chain4": ("random_route", {"n_holds": 20, "time_limit": 160.0}),
             "two_arm": ("random_route", {"n_holds": 20, "time_limit": 160.0}),
             "four_limb": ("random_route", {"n_holds": 12, "time_limit": 300.0})},
}
"""Benchmark task -> domain -> the suite task and its options."""
TASKS = tuple((domain, task) for task in LADDER for domain in sorted(LADDER[task]))


@dataclass(frozen=True)
class PhysicsRanges:
    """How far a level's physics is from the nominal (docs/rl.md, *Randomised physics*); each at most its ``MAX``."""

    mass: float = 0.2
    gravity: float = 0.1
    friction: float = 0.3
    grip: float = 0.2
    motor_noise: float = 0.02
    """N m (the other four are relative spreads)."""

    MAX = {"mass": 0.5, "gravity": 0.3, "friction": 0.5, "grip": 0.5, "motor_noise": 1.0}

    def check(self) -> None:
        for name, top in self.MAX.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= top:
                raise field_error(RouteError, "benchmark physics", name, value, f"must be a number in [0, {top:g}]")


def scored_level(k: int) -> int:
    """The ``k``-th level of the test split (scored episodes: ``k = 0, 1, ...``)."""
    start, stop = SPLITS["test"]
    if not 0 <= k < stop - start:
        raise field_error(RouteError, "benchmark", "k", k, f"must be a whole number from 0 to {stop - start - 1}")
    return start + k


class Levels:
    """The layout of a benchmark task (:attr:`tasks.climbing.Climb.layout`): each episode's level,
    its holds from the suite's generator ``base`` and, with ``ranges``, its physics."""

    def __init__(self, base, physics, split: str, *, levels: int | None = None, level: int | None = None,
                 ranges: PhysicsRanges | None = None):
        if split not in SPLITS:
            raise field_error(RouteError, "benchmark", "split", split, f"must be one of {', '.join(SPLITS)}")
        start, stop = SPLITS[split]
        if levels is not None:
            if isinstance(levels, bool) or not isinstance(levels, int) or not 1 <= levels <= stop - start:
                raise field_error(RouteError, "benchmark", "levels", levels,
                                  f"must be a whole number from 1 to {stop - start}")
            stop = start + levels
        if level is not None and (isinstance(level, bool) or not isinstance(level, int) or not start <= level < stop):
            raise field_error(RouteError, "benchmark", "level", level, f"is not a level of the {split} split")
        if ranges is not None:
            ranges.check()
        self.base, self.physics, self.split = base, physics, split
        self.start, self.stop, self.fixed, self.ranges = start, stop, level, ranges
        self.level: int | None = None
        """The current episode's level."""
        m = physics.model
        self._nominal = (m.body_mass.copy(), m.body_inertia.copy(), m.body_subtreemass.copy(), m.opt.gravity.copy(),
                         m.geom_friction.copy(), physics.scene.grip_limits)

    def __call__(self, random: np.random.RandomState) -> dict:
        level = self.fixed if self.fixed is not None else self.start + int(random.randint(self.stop - self.start))
        self.level = level
        self._physics(level, random)
        return self.base(np.random.RandomState(level))

    def _physics(self, level: int, random: np.random.RandomState) -> None:
        physics, ranges = self.physics, self.ranges
        m = physics.model
        mass, inertia, subtree, gravity, friction, limits = self._nominal
        if ranges is None:
            factors, noise = np.ones(4), 0.0
        else:
            draw = np.random.RandomState([level, PHYSICS_STREAM])
            spreads = np.array([ranges.mass, ranges.gravity, ranges.friction, ranges.grip])
            factors = 1.0 + spreads * draw.uniform(-1.0, 1.0, 4)
            noise = ranges.motor_noise * float(draw.uniform())
        # one factor for every body: the subtree masses (MuJoCo's constants, the COM's divisor) scale with it
        m.body_mass[:], m.body_inertia[:], m.body_subtreemass[:] = mass * factors[0], inertia * factors[0], \
            subtree * factors[0]
        m.opt.gravity[:] = gravity * factors[1]
        m.geom_friction[:] = friction
        m.geom_friction[:, 0] = friction[:, 0] * factors[2]
        if limits is not None:
            physics.scene.grip_limits = dataclasses.replace(limits, torque=limits.torque * factors[3],
                                                            force=limits.force * factors[3])
        physics.motor_noise = noise
        physics.noise_random = random if noise else None


def load(domain: str, task: str, *, split: str, random=None, level: int | None = None, levels: int | None = None,
         grip: str = "hand", physics: PhysicsRanges | None = None, time_limit: float | None = None,
         actions: str = "absolute") -> control.Environment:
    """The benchmark task ``task`` (:data:`LADDER`) of ``domain`` on the levels of ``split``.

    ``level``: every episode on that level (scoring); else each draws one (of the split's
    first ``levels``, if given) from the task's ``random``. ``physics``: the randomised
    physics' ranges (None: nominal). ``time_limit`` replaces the task's (training episodes).
    ``actions``: ``absolute`` (the suite's mapping) or ``relative`` (every target the joint's
    angle + :data:`RELATIVE_SPAN` ``* a``).
    """
    if actions not in ACTIONS:
        raise field_error(RouteError, "benchmark", "actions", actions, f"must be one of {', '.join(ACTIONS)}")
    if task not in LADDER or domain not in LADDER[task]:
        names = ", ".join(f"{d}/{t}" for d, t in TASKS)
        raise field_error(RouteError, "benchmark", "task", f"{domain}/{task}", f"is not a benchmark task ({names})")
    suite_task, options = LADDER[task][domain]
    options = dict(options, random=random, grip=grip)
    if time_limit is not None:
        options["time_limit"] = time_limit
    env = suite.load(domain, suite_task, task_kwargs=options)
    env.task.layout = Levels(env.task.layout, env.physics, split, levels=levels, level=level, ranges=physics)
    if actions == "relative":
        env.physics.relative_actions(RELATIVE_SPAN)
    return env


def score(make_policy, domain: str, task: str, *, episodes: int = 100, grip: str = "hand",
          physics: PhysicsRanges | None = None, first: int = 0, actions: str = "absolute") -> list[dict]:
    """Score a policy on test levels ``first .. first + episodes - 1``: episode ``k`` on
    :func:`scored_level` ``(k)`` with seed ``k``; ``make_policy(env)`` gives the policy of one
    episode's environment. One row per episode: level, finished, holds reached, steps."""
    rows = []
    for k in range(first, first + episodes):
        env = load(domain, task, split="test", random=k, level=scored_level(k), grip=grip, physics=physics,
                   actions=actions)
        policy = make_policy(env)
        time_step, steps = env.reset(), 0
        while not time_step.last():
            time_step = env.step(policy(time_step))
            steps += 1
        rows.append({"level": scored_level(k), "finished": bool(env.task.finished), "holds": env.task.progress,
                     "steps": steps})
    return rows


def holds_of(domain: str, task: str) -> int:
    """How many holds (moves, for the humanoid) a benchmark task's route has."""
    return int(LADDER[task][domain][1].get("n_holds", 1))


# --- Gymnasium ids --------------------------------------------------------------------------

def env_id(domain: str, task: str) -> str:
    return f"{NAMESPACE}/{domain}-{task}-v{VERSION}"


def benchmark_id(domain: str, task: str, split: str) -> str:
    """The Gymnasium id of a benchmark task on a split, ``stick_mj/two_arm-reach-train-v0``."""
    return f"{NAMESPACE}/{domain}-{task}-{split}-v{VERSION}"


_BENCHMARK_ID = re.compile(rf"{NAMESPACE}/([a-z0-9_]+)-([a-z0-9_]+)-({'|'.join(SPLITS)})-v{VERSION}")


def parse_env_id(text: str) -> tuple[str, str, str | None] | None:
    """``(domain, task, split)`` of an id of :func:`env_id` (split None) or :func:`benchmark_id`,
    with or without gymnasium's module prefix (``tasks.gymnasium_env:stick_mj/...``); None if
    it names no task."""
    text = text.removeprefix("tasks.gymnasium_env:")
    match = _ID.fullmatch(text)
    if match is not None and (match[1], match[2]) in suite.ALL_TASKS:
        return match[1], match[2], None
    match = _BENCHMARK_ID.fullmatch(text)
    if match is not None and (match[1], match[2]) in TASKS:
        return match[1], match[2], match[3]
    return None

