"""Behaviour cloning with DAgger: a learned policy from a scripted climber on a benchmark task.

    python -m train.bc --domain four_limb --task reach --out runs/bc_four_limb_reach

Round 0 plays the scripted climber of the task (:func:`tasks.scripted.scripted_policy`, seed 0)
on train levels and records its action at every step; the executed action is that action plus
Gaussian noise of standard deviation ``--noise`` (DART, Laskey et al. 2017: the states a
slightly wrong policy meets get labelled too). Each later round is DAgger's (Ross et al. 2011):
the learned policy plays, the scripted climber, stepped alongside on the same states, labels
every state visited. After each round the actor is fitted to every pair so far: mean squared
error ``|pi(z) - a*|^2`` of the normalised observation ``z`` and the label ``a*`` in [-1, 1],
Adam, ``--epochs`` passes of ``--batch`` pairs. The actor is the PPO actor's MLP (two ``tanh``
layers of ``--hidden``) and the file :class:`tasks.learned.LearnedPolicy`'s (the observation
statistics are round 0's), scored at the end on the first ``--eval-episodes`` test levels as
``train.ppo --benchmark`` and ``scripts/benchmark_table.py`` score (``tasks.benchmark.score``).

Outputs in ``--out`` (a new or empty folder, as ``train.ppo``'s): ``policy.safetensors`` and
``log.csv`` (per round: episodes, pairs, the share the scripted climber or the learned policy
finished while collecting, the fit's last loss, seconds). Every random choice is seeded by
``--seed``: the levels from ``RandomState([seed, 2, round])``, the noise from
``default_rng([seed, 3, round])``, torch from ``seed``.
"""

from __future__ import annotations

import train

if __name__ == "__main__":  # before the imports below: a signal while torch and MuJoCo load
    train.exit_on_signals("train.bc")

import csv  # noqa: E402
import io  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from stick_mj.infra import interrupt  # noqa: E402
from stick_mj.infra.atomic import write_text  # noqa: E402
from stick_mj.infra.exceptions import OutputError, PolicyError, field_error  # noqa: E402
from stick_mj.infra.io_policy import SEED_RANGE, check_output, check_output_dir, make_output_dir  # noqa: E402
from tasks import benchmark  # noqa: E402
from tasks.benchmark import ACTIONS  # noqa: E402
from tasks.learned import LearnedPolicy, RunningMeanStd, flatten, mlp  # noqa: E402
from tasks.scripted import scripted_policy  # noqa: E402
from train import arguments  # noqa: E402
from train.arguments import Range, arg  # noqa: E402

RUN_FILES = ("policy.safetensors", "log.csv")
LEVEL_STREAM, NOISE_STREAM = 2, 3
"""``RandomState([seed, LEVEL_STREAM, round])`` draws a round's levels, ``default_rng([seed, NOISE_STREAM,
round])`` its action noise."""


@dataclass
class Args:
    """Behaviour-cloning arguments."""

    domain: str = arg("four_limb", "benchmark domain", choices=tuple(sorted({d for d, _ in benchmark.TASKS})))
    task: str = arg("reach", "benchmark task (tasks.benchmark.LADDER)", choices=tuple(benchmark.LADDER))
    actions: str = arg("absolute", "absolute (the suite's) or relative actions", choices=ACTIONS)
    episodes: int = arg(200, "episodes of round 0 (the scripted climber)", range=Range(1, 100_000))
    rounds: int = arg(3, "DAgger rounds after round 0", range=Range(0, 1000))
    round_episodes: int = arg(100, "episodes of each DAgger round (the learned policy)", range=Range(1, 100_000))
    time_limit: float = arg(0.0, "collection episodes' time limit, s (0: the task's)", range=Range(0, 10**4))
    noise: float = arg(0.1, "standard deviation of round 0's action noise", range=Range(0, 2))
    hidden: int = arg(256, "width of the actor's two hidden layers", range=Range(1, 4096))
    epochs: int = arg(30, "passes over the pairs after each round", range=Range(1, 10_000))
    batch: int = arg(256, "pairs per gradient step", range=Range(1, 2**20))
    learning_rate: float = arg(1e-3, "Adam step size", range=Range(0, 1, lo_open=True))
    seed: int = arg(1, "seed of the levels, the noise and the network", range=Range(*SEED_RANGE))
    eval_episodes: int = arg(100, "test levels scored at the end", range=Range(1, 100_000))
    threads: int = arg(1, "torch threads", range=Range(1, 256))
    out: Path = arg(Path("runs/bc"), "the run's folder (new or empty; one level is created)")


def check_args(args: Args) -> None:
    arguments.check(args, "train.bc")
    if (args.domain, args.task) not in benchmark.TASKS:
        names = ", ".join(map("/".join, benchmark.TASKS))
        raise field_error(PolicyError, "train.bc", "--task", args.task,
                          f"is not a benchmark task of domain {args.domain!r} (tasks: {names})")
    check_output_dir(args.out, "--out")
    if args.out.is_dir() and any(args.out.iterdir()):
        raise field_error(OutputError, "--out", "path", str(args.out), "is not empty (a run folder holds one run)")
    for name in RUN_FILES:
        if (args.out / name).exists() or (args.out / name).is_symlink():
            check_output(args.out / name, "--out")


def collect(args: Args, round_: int, actor: torch.nn.Module | None, stats: RunningMeanStd | None,
            episodes: int) -> tuple[np.ndarray, np.ndarray, float]:
    """One round's ``(observations, scripted actions, share finished)``: the scripted climber
    plays (``actor`` None, with the action noise) or the learned one does."""
    env = benchmark.load(args.domain, args.task, split="train", random=np.random.RandomState([args.seed, LEVEL_STREAM,
                                                                                                round_]),
                         actions=args.actions, time_limit=args.time_limit or None)
    keys = tuple(env.observation_spec())
    noise = np.random.default_rng([args.seed, NOISE_STREAM, round_])
    observations, labels, finished = [], [], 0
    for _ in range(episodes):
        expert = scripted_policy(env, seed=0)
        time_step = env.reset()
        while not time_step.last():
            x = flatten(time_step.observation, keys)
            label = np.asarray(expert(time_step), dtype=float)
            observations.append(x)
            labels.append(label)
            if actor is None:
                action = np.clip(label + args.noise * noise.standard_normal(label.shape), -1.0, 1.0)
            else:
                with torch.no_grad():
                    action = actor(torch.as_tensor(stats.normalise(x), dtype=torch.float32)).numpy().clip(-1.0, 1.0)
            time_step = env.step(action)
        finished += env.task.finished
    return np.array(observations), np.array(labels), finished / episodes


def fit(args: Args, actor: torch.nn.Module, z: np.ndarray, a: np.ndarray, optimizer) -> float:
    """``--epochs`` passes of Adam on the mean squared error over the pairs; the last epoch's mean loss."""
    x, y = torch.as_tensor(z, dtype=torch.float32), torch.as_tensor(a, dtype=torch.float32)
    loss_sum = 0.0
    for _ in range(args.epochs):
        order, loss_sum = torch.randperm(len(x)), 0.0
        for k in range(0, len(x), args.batch):
            idx = order[k:k + args.batch]
            loss = ((actor(x[idx]) - y[idx]) ** 2).sum(-1).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_sum += float(loss.detach()) * len(idx)
    return loss_sum / len(x)


def run(args: Args) -> LearnedPolicy:
    check_args(args)
    make_output_dir(args.out, "--out")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rows, data_z, data_a = [], [], []
    actor = stats = optimizer = None
    for round_ in range(args.rounds + 1):
        start = time.perf_counter()
        episodes = args.episodes if round_ == 0 else args.round_episodes
        x, a, share = collect(args, round_, None if round_ == 0 else actor, stats, episodes)
        if stats is None:
            stats = RunningMeanStd(x.shape[1])
            stats.update(x)
            actor = mlp([x.shape[1], args.hidden, args.hidden, a.shape[1]], 0.01)
            optimizer = torch.optim.Adam(actor.parameters(), lr=args.learning_rate)
        data_z.append(stats.normalise(x))
        data_a.append(a)
        loss = fit(args, actor, np.concatenate(data_z), np.concatenate(data_a), optimizer)
        rows.append({"round": round_, "episodes": episodes, "pairs": sum(len(z) for z in data_z),
                     "collected_by": "scripted" if round_ == 0 else "learned", "finished": round(share, 4),
                     "loss": round(loss, 6), "seconds": round(time.perf_counter() - start, 1)})
        print(", ".join(f"{k} {v}" for k, v in rows[-1].items()), flush=True)
    env = benchmark.load(args.domain, args.task, split="test", level=benchmark.scored_level(0), actions=args.actions)
    keys = tuple(env.observation_spec())
    sizes = tuple(int(np.prod(s.shape)) for s in env.observation_spec().values())
    actor.eval()
    policy = LearnedPolicy(args.domain, args.task, keys, sizes, (args.hidden, args.hidden), actor, stats.mean.copy(),
                           stats.var.copy(), {"args": arguments.to_dict(args) | {"benchmark": True},
                                              "trainer": "train.bc", "pairs": rows[-1]["pairs"],
                                              "train_minutes": round(sum(r["seconds"] for r in rows) / 60, 2)})
    scored = benchmark.score(lambda env: policy, args.domain, args.task, episodes=args.eval_episodes,
                             actions=args.actions)
    policy.info["success"] = sum(r["finished"] for r in scored) / args.eval_episodes
    policy.info["eval_levels"] = [benchmark.scored_level(0), benchmark.scored_level(args.eval_episodes - 1)]
    policy.save(args.out / "policy.safetensors")
    write_rows(args.out / "log.csv", rows)
    return policy


def write_rows(path: Path, rows: list[dict]) -> None:
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, text.getvalue())


def main(argv: list[str] | None = None) -> int:
    def job() -> tuple[Args, LearnedPolicy]:
        args, _ = arguments.parse(Args, "python -m train.bc", __doc__.split("\n\n")[0], argv)
        return args, run(args)

    return arguments.run_and_report("train.bc", job, arguments.wrote_policy)


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    interrupt.exit_now(main())
