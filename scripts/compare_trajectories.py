"""Same seed, same trajectory: the suite's tasks stepped by this tree's code against another revision's.

    .venv/bin/python scripts/compare_trajectories.py [--against main] [--steps 300] [--tasks chain4/reach ...]

Every case is recorded by this script in a fresh interpreter per tree (the other revision
extracted with ``git archive`` into a temporary directory, its ``tasks`` and ``stick_mj``
imported from there) and the recordings compared byte for byte: every observation array,
reward, discount and step type of every time step, and the simulation state (``qpos``,
``qvel``, ``ctrl``, ``eq_active``) after it. The cases:

- every task of ``suite.ALL_TASKS`` (or ``--tasks``), task seed 0, ``--steps`` steps of a
  uniform random policy (seed 0) over ``[-1.25, 1.25]`` (so the clipping of actions is
  exercised), float64 and float32 actions alternately, a reset after every last step; each
  also with ``flat_observation``;
- ``two_arm/reach`` with the honest ``hand`` grips, the same way;
- the scripted planner policy (:class:`tasks.scripted.PlannerPolicy`) on
  ``two_arm/standard_route`` and ``chain4/standard_route``, ``--steps`` steps: grabs,
  pivot switches and the matching of hands, and every accessor the policy reads.

Exit status 0 when every case is identical, 1 when one differs (the first difference is
printed), 2 on bad input.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parent.parent
POLICY_SEED = 0
ACTION_SPAN = 1.25
HAND_GRIPS = ("two_arm", "reach")
SCRIPTED = (("two_arm", "standard_route"), ("chain4", "standard_route"))


def cases(tasks: list[tuple[str, str]]) -> list[tuple[str, str, str, dict, dict]]:
    """``(name, domain, task, task_kwargs, environment_kwargs)`` of every random-policy case."""
    out = []
    for domain, task in tasks:
        out.append((f"{domain}/{task}", domain, task, {}, {}))
        out.append((f"{domain}/{task}/flat", domain, task, {}, {"flat_observation": True}))
    if HAND_GRIPS in tasks:
        out.append(("/".join(HAND_GRIPS) + "/hand", *HAND_GRIPS, {"grip": "hand"}, {}))
    return out


def record(tasks: list[tuple[str, str]], steps: int, scripted: bool) -> dict[str, np.ndarray]:
    """The recording of every case (keys ``case/field``), made with the ``tasks`` package imported now."""
    from tasks import suite

    out: dict[str, np.ndarray] = {}

    def play(name: str, env, policy) -> None:
        physics = env.physics
        rows: dict[str, list] = {}
        time_step = env.reset()
        for k in range(steps):
            if k:
                time_step = env.reset() if time_step.last() else env.step(policy(time_step, k))
            fields = {f"obs/{key}": np.array(value) for key, value in time_step.observation.items()}
            fields.update(step_type=np.array(int(time_step.step_type)),
                          reward=np.array(np.nan if time_step.reward is None else time_step.reward),
                          discount=np.array(np.nan if time_step.discount is None else time_step.discount),
                          qpos=physics.data.qpos.copy(), qvel=physics.data.qvel.copy(),
                          ctrl=physics.data.ctrl.copy(), eq_active=physics.data.eq_active.astype(np.float64))
            for key, value in fields.items():
                rows.setdefault(key, []).append(value)
        out.update({f"{name}/{key}": np.stack(values) for key, values in rows.items()})

    for name, domain, task, task_kwargs, environment_kwargs in cases(tasks):
        env = suite.load(domain, task, task_kwargs={"random": 0, **task_kwargs},
                         environment_kwargs=environment_kwargs or None)
        spec = env.action_spec()
        random = np.random.RandomState(POLICY_SEED)

        def uniform(time_step, k, spec=spec, random=random):
            action = random.uniform(ACTION_SPAN * spec.minimum, ACTION_SPAN * spec.maximum)
            return action.astype(np.float32) if k % 2 else action

        play(name, env, uniform)
    if scripted:
        from tasks.scripted import PlannerPolicy

        for domain, task in SCRIPTED:
            env = suite.load(domain, task, task_kwargs={"random": 0})
            planner = PlannerPolicy(env.physics, seed=POLICY_SEED)
            play(f"{domain}/{task}/scripted", env, lambda time_step, k, planner=planner: planner(time_step))
    return out


def record_in(root: Path, tasks: list[tuple[str, str]], steps: int, scripted: bool, path: Path) -> None:
    """Record in a fresh interpreter importing ``tasks`` and ``stick_mj`` from ``root``."""
    command = [sys.executable, str(Path(__file__).resolve()), "--record", str(path), "--root", str(root),
               "--steps", str(steps), "--tasks", *(f"{d}/{t}" for d, t in tasks)]
    if not scripted:
        command.append("--no-scripted")
    subprocess.run(command, check=True)


def first_difference(ours: dict[str, np.ndarray], theirs: dict[str, np.ndarray]) -> str | None:
    """A description of the first field (and step) that is not byte-identical, ``None`` when none is."""
    if sorted(ours) != sorted(theirs):
        return f"different fields: {sorted(set(ours) ^ set(theirs))}"
    for key in ours:
        a, b = ours[key], theirs[key]
        if a.shape != b.shape or a.dtype != b.dtype:
            return f"{key}: shape/dtype {a.shape} {a.dtype} against {b.shape} {b.dtype}"
        if a.tobytes() != b.tobytes():
            rows = a.reshape(len(a), -1).view(np.uint8) != b.reshape(len(b), -1).view(np.uint8)
            step = int(np.flatnonzero(rows.any(axis=1))[0])
            return f"{key}: step {step}: {a[step]} against {b[step]}"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", default="main", help="git revision to compare with")
    parser.add_argument("--steps", type=int, default=300, help="time steps per case")
    parser.add_argument("--tasks", nargs="+", help="domain/task pairs (default: every task)")
    parser.add_argument("--no-scripted", dest="scripted", action="store_false", help="skip the scripted-policy cases")
    parser.add_argument("--record", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--root", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.steps < 1:
        print(f"compare_trajectories: error: --steps: {args.steps} must be positive", file=sys.stderr)
        return 2
    if args.record is not None:  # the recording half, in the tree of --root
        sys.path.insert(0, str(args.root))
        import tasks

        assert Path(tasks.__file__).resolve().is_relative_to(args.root.resolve()), tasks.__file__
        pairs = [tuple(name.split("/", 1)) for name in args.tasks]
        np.savez(args.record, **record(pairs, args.steps, args.scripted))
        return 0
    sys.path.insert(0, str(ROOT))
    from tasks import suite

    pairs = []
    for name in args.tasks or [f"{d}/{t}" for d, t in suite.ALL_TASKS]:
        domain, _, task = name.partition("/")
        if (domain, task) not in suite.ALL_TASKS:
            print(f"compare_trajectories: error: --tasks: {name!r} is not a task (domain/task)", file=sys.stderr)
            return 2
        pairs.append((domain, task))
    revision = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet",
                               f"{args.against}^{{commit}}"], capture_output=True, text=True)
    if revision.returncode != 0:
        print(f"compare_trajectories: error: --against: {args.against!r} is not a git revision", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="compare_trajectories.") as tmp:
        other = Path(tmp) / "tree"
        other.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision.stdout.strip()], capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(other)], input=archive, check=True)
        record_in(ROOT, pairs, args.steps, args.scripted, Path(tmp) / "ours.npz")
        record_in(other, pairs, args.steps, args.scripted, Path(tmp) / "theirs.npz")
        with np.load(Path(tmp) / "ours.npz") as a, np.load(Path(tmp) / "theirs.npz") as b:
            ours, theirs = dict(a), dict(b)
    difference = first_difference(ours, theirs)
    if difference is not None:
        print(f"different from {args.against}: {difference}")
        return 1
    n_cases = len(cases(pairs)) + len(SCRIPTED) * args.scripted
    print(f"identical to {args.against} ({revision.stdout.strip()[:10]}): {n_cases} cases x {args.steps} time steps, "
          f"{len(ours)} fields, byte for byte")
    return 0


if __name__ == "__main__":
    sys.exit(main())
