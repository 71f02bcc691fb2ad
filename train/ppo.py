"""Train a policy for a suite task with PPO (CleanRL's continuous-action PPO).

    python -m train.ppo --domain chain4 --task reach --out runs/chain4            # train
    python -m train.ppo --domain chain4 --task reach --out runs/chain4 --resume   # continue

``num_envs`` environments step in turn in this process (a vectorised loop); every iteration
collects ``num_steps`` steps of each, computes GAE advantages and runs ``update_epochs``
epochs of the clipped PPO objective over ``num_minibatches`` minibatches. Observations are
flattened and normalised by running statistics (:class:`tasks.learned.RunningMeanStd`);
rewards are scaled by ``1 - gamma`` so returns stay in [0, 1] (``--reward finish``: the finish's sparse
reward with the task's as a potential, :class:`Envs`).

Episode ends, the run folder, its outputs (:mod:`train.ppo_outputs`: checkpoint, ``log.csv``,
``curve.png``, videos; TensorBoard's event files) and resuming bit for bit are docs/rl.md's (*PPO*).
``policy.safetensors`` is the actor with its success rate over ``eval_episodes`` held-out episodes
(seeds ``eval_seed``, ``eval_seed + 1``, ...; training environments draw from
``RandomState([seed, 1, i])``).
"""

from __future__ import annotations

import train

if __name__ == "__main__":  # before the imports below: a signal while torch and MuJoCo load
    train.exit_on_signals("train.ppo")

import copy  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from stick_mj.infra import interrupt  # noqa: E402
from stick_mj.infra.exceptions import OutputError, PolicyError, StickMjError, field_error, one_line  # noqa: E402
from stick_mj.infra.io_policy import SEED_RANGE, check_gl, check_output, check_output_dir, make_output_dir  # noqa: E402
from stick_mj.world.grips import GRIPS  # noqa: E402
from tasks import benchmark, suite  # noqa: E402
from tasks.benchmark import ACTIONS, parse_env_id  # noqa: E402
from tasks.learned import LearnedPolicy, RunningMeanStd, flatten, mlp  # noqa: E402
from train import arguments  # noqa: E402
from train.arguments import Range, arg  # noqa: E402
from train.ppo_outputs import CHECKPOINT_FORMAT, EpisodeVideos, load_checkpoint, plot_curve, save_checkpoint, write_log  # noqa: E402

RUN_FILES = ("checkpoint.pt", "log.csv", "curve.png", "policy.safetensors")
"""The files of a run in ``--out`` (beside TensorBoard's event files and ``videos/``)."""
MAX_BATCH = 2**20
"""Most steps of one batch (``num_envs * num_steps``): its buffers stay below ~1 GB."""
SEED = Range(*SEED_RANGE)
REWARDS = ("task", "finish")
LOAD_FROM = 0.8
"""``--load-penalty`` counts a grip's force from this share of its limit on."""
MANY = 1_000_000
INIT_COUNT = 10_000
"""``--init-policy``'s observation statistics count as this many observations (~5 batches of 2,048):
the running statistics move from the ones the actor was trained on slowly, not at the first batch."""


@dataclass
class Args:
    """Training arguments (CleanRL's PPO defaults where they fit a 500-step reach)."""

    env_id: str = arg("", "a Gymnasium id instead of --domain and --task: stick_mj/<domain>-<task>-v0 (the "
                          "suite's) or stick_mj/<domain>-<task>-train-v0 (the benchmark's)")
    domain: str = arg("chain4", "suite domain", choices=tuple(sorted(suite.DOMAINS)))
    task: str = arg("reach", "the domain's task (with --benchmark, of tasks.benchmark.LADDER)",
                    choices=tuple(sorted({t for _, t in suite.ALL_TASKS} | set(benchmark.LADDER))))
    benchmark: bool = arg(False, "train on the train split of the benchmark's TASK, score on its test split "
                                 "(--grip hand unless given)")
    levels: int = arg(0, "with --benchmark: train on the first LEVELS levels (0: all 2^31)", range=Range(0, 2**31))
    physics: str = arg("nominal", "with --benchmark: nominal or random physics (tasks.benchmark.PhysicsRanges)",
                       choices=("nominal", "random"))
    actions: str = arg("absolute", "with --benchmark: absolute (the suite's) or relative actions (the joint's "
                                   "angle + 0.2 a rad)", choices=ACTIONS)
    total_steps: int = arg(3_000_000, "environment steps to train for", range=Range(1, 10**10))
    max_minutes: float = arg(0.0, "stop after this much training time (0: no limit)", range=Range(0, 10**6))
    time_limit: float = arg(0.0, "training episodes' time limit, s (0: the task's)", range=Range(0, 10**4))
    grip: str = arg("weld", "the task's grip: weld, pin or the honest hand", choices=tuple(GRIPS))
    num_envs: int = arg(8, "environments stepped in turn", range=Range(1, 1024))
    num_steps: int = arg(256, "steps per environment per iteration", range=Range(1, MAX_BATCH))
    learning_rate: float = arg(3e-4, "Adam step size (annealed linearly to 0)", range=Range(0, 1, lo_open=True))
    gamma: float = arg(0.99, "discount", range=Range(0, 1, lo_open=True, hi_open=True))
    gae_lambda: float = arg(0.95, "GAE lambda", range=Range(0, 1, lo_open=True))
    num_minibatches: int = arg(8, "minibatches per epoch", range=Range(1, MAX_BATCH))
    update_epochs: int = arg(10, "epochs over each batch", range=Range(1, 1000))
    clip_coef: float = arg(0.2, "PPO ratio clip", range=Range(0, 10, lo_open=True))
    ent_coef: float = arg(0.0, "entropy bonus", range=Range(0, 100))
    vf_coef: float = arg(0.5, "value loss weight", range=Range(0, 100))
    max_grad_norm: float = arg(0.5, "gradient norm clip", range=Range(0, 1e6, lo_open=True))
    target_kl: float = arg(0.0, "stop an update's epochs past this KL (0: never)", range=Range(0, 100))
    reward: str = arg("task", "training reward: task (the task's own) or finish (1 at the finish, the task's reward "
                              "a potential: gamma phi(s') - phi(s), which leaves the optimal policy the finish's)",
                      choices=REWARDS)
    shaping: float = arg(0.5, "with --reward finish: phi = SHAPING x the task's reward (of the finish's 1)",
                         range=Range(0, 10))
    finish_bonus: float = arg(0.0, "the finish is worth 1 + FINISH_BONUS (1: the value of the task's best reward "
                                    "forever)", range=Range(0, 1000))
    load_penalty: float = arg(0.0, "per step, of the finish's 1: a grip's force past 0.8 of its limit "
                                   "(linear, LOAD_PENALTY at the limit; limited grips)", range=Range(0, 100))
    hidden: int = arg(64, "width of the two hidden layers of actor and critic", range=Range(1, 4096))
    init_log_std: float = arg(-0.5, "initial log standard deviation of the actions", range=Range(-10, 2))
    init_policy: str = arg("", "start the actor and the observation statistics from this policy file of the same "
                           "task, observations and --hidden (train.bc's or train.ppo's policy.safetensors)")
    seed: int = arg(1, "seed of the networks, the sampling and the environments", range=SEED)
    out: Path = arg(Path("runs/ppo"), "the run's folder (new or empty; one level is created)")
    resume: bool = arg(False, "continue the run in OUT from OUT/checkpoint.pt")
    checkpoint_every: int = arg(10, "iterations between checkpoints", range=Range(1, MANY))
    eval_episodes: int = arg(100, "held-out episodes scoring the final policy", range=Range(1, 100_000))
    eval_seed: int = arg(10_000, "seed of the first held-out episode", range=SEED)
    threads: int = arg(1, "torch threads", range=Range(1, 256))
    capture_video: bool = arg(False, "record episodes 0, 1, 8, 27, ... of the first env to OUT/videos")
    progress: bool = arg(True, "show a progress bar (--no-progress to hide)")


RESUMABLE = {"total_steps", "max_minutes", "out", "resume", "checkpoint_every", "eval_episodes", "threads",
             "capture_video", "progress"}
"""Arguments a resumed run may change; every other one must match the checkpoint."""


def parse_args(argv: list[str] | None = None) -> tuple[Args, set[str]]:
    """The dataclass from the command line, and the names of the flags that were given; an
    ``--env-id`` becomes its ``--domain`` and ``--task``."""
    args, given = arguments.parse(Args, "python -m train.ppo", __doc__.split("\n\n")[0], argv)
    if args.env_id:
        named = parse_env_id(args.env_id)
        if named is None:
            raise field_error(PolicyError, "train.ppo", "--env-id", args.env_id,
                              "names no task (ids: stick_mj/<domain>-<task>-v0, stick_mj/<domain>-<task>-train-v0)")
        domain, task, split = named
        if split == "test":
            raise field_error(PolicyError, "train.ppo", "--env-id", args.env_id,
                              "is a test split: train on the train split (its scores are on the test split)")
        for name, value in (("domain", domain), ("task", task), ("benchmark", split is not None)):
            if name in given and getattr(args, name) != value:
                raise field_error(PolicyError, "train.ppo", "--" + name, getattr(args, name),
                                  f"contradicts --env-id {args.env_id}")
            setattr(args, name, value)
        args.env_id = ""
        given = (given - {"env_id"}) | {"domain", "task", "benchmark"}
    if args.benchmark and "grip" not in given:  # the benchmark's grip is the honest hand
        args.grip = "hand"
        given = given | {"grip"}
    return args, given


def check_args(args: Args) -> None:
    """Every argument within its documented range (:mod:`train.arguments`) and the rules between them."""
    def bad(name: str, why: str) -> StickMjError:
        return field_error(PolicyError, "train.ppo", "--" + name.replace("_", "-"), getattr(args, name), why)

    arguments.check(args, "train.ppo")
    tasks = benchmark.TASKS if args.benchmark else suite.ALL_TASKS
    if (args.domain, args.task) not in tasks:
        names = ", ".join(map("/".join, tasks))
        raise bad("task", f"is not a {'benchmark ' * args.benchmark}task of domain {args.domain!r} (tasks: {names})")
    if args.reward == "task" and args.shaping != 0.5:
        raise bad("shaping", "needs --reward finish")
    if args.load_penalty and args.grip == "weld":
        raise bad("load_penalty", "needs a limited grip (--grip pin or hand): a weld has no force limit")
    if not args.benchmark:
        for name, default in (("levels", 0), ("physics", "nominal"), ("actions", "absolute")):
            if getattr(args, name) != default:
                raise bad(name, "needs --benchmark")
    batch = args.num_envs * args.num_steps
    if batch > MAX_BATCH:
        raise bad("num_steps", f"makes a batch of {batch} steps with --num-envs {args.num_envs}: at most {MAX_BATCH}")
    if batch % args.num_minibatches:
        raise bad("num_minibatches", f"must divide the batch of {batch} steps")
    if args.eval_seed + args.eval_episodes - 1 > SEED.hi:
        raise bad("eval_seed", f"plus --eval-episodes {args.eval_episodes} passes the largest seed {SEED.hi}")
    if args.init_policy and not args.resume:  # a resumed run has the weights in its checkpoint
        initial_policy(args)


def initial_policy(args: Args) -> LearnedPolicy:
    """``--init-policy``'s file, read and checked against the run: its task, its observation keys and
    sizes, and an actor of the run's hidden layers (one line naming the file and the field otherwise)."""
    source = args.init_policy
    policy = LearnedPolicy.load(source)
    env = make_env(args, 0, training=False, level=benchmark.scored_level(0) if args.benchmark else None)
    keys = tuple(env.observation_spec())
    if (policy.domain, policy.task) != (args.domain, args.task):
        raise field_error(PolicyError, source, "metadata.task", f"{policy.domain}/{policy.task}",
                          f"is not the run's task {args.domain}/{args.task}")
    if policy.keys != keys:
        raise field_error(PolicyError, source, "metadata.keys", list(policy.keys),
                          f"are not the run's observations {list(keys)}")
    policy.check_env(env, source)
    if policy.hidden != (args.hidden, args.hidden):
        raise field_error(PolicyError, source, "metadata.hidden", list(policy.hidden),
                          f"is not the run's --hidden {args.hidden} (two layers)")
    return policy


def prepare_out(args: Args) -> None:
    """The run folder: new or empty unless resumed (a run's folder holds one run), its parent
    existing; the run's files in it regular files; created (one level)."""
    out = str(args.out)
    check_output_dir(args.out, "--out")
    if not args.resume and args.out.is_dir() and any(args.out.iterdir()):
        raise field_error(OutputError, "--out", "path", out,
                          "is not empty (a run folder holds one run: give a new folder, or --resume to continue it)")
    for name in RUN_FILES:
        if (args.out / name).exists() or (args.out / name).is_symlink():
            check_output(args.out / name, "--out")
    make_output_dir(args.out, "--out")


# --- the agent ------------------------------------------------------------------------------

class Agent(nn.Module):
    """Separate actor and critic MLPs; a diagonal Gaussian with a state-independent log std."""

    def __init__(self, n_obs: int, n_act: int, hidden: int, init_log_std: float):
        super().__init__()
        self.critic = mlp([n_obs, hidden, hidden, 1], 1.0)
        self.actor = mlp([n_obs, hidden, hidden, n_act], 0.01)
        self.log_std = nn.Parameter(torch.full((n_act,), init_log_std))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).squeeze(-1)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None):
        """``(action, log prob, entropy, value)``; a new action is sampled unless one is given."""
        mean = self.actor(x)
        dist = torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.value(x)


# --- environments ---------------------------------------------------------------------------

def make_env(args: Args, random, *, training: bool, level: int | None = None):
    """An environment of the run's task: the suite's, or the benchmark's (``training``: on its
    train split, with the run's time limit; else on test ``level`` with the task's)."""
    limit = args.time_limit if training and args.time_limit else None
    if args.benchmark:
        return benchmark.load(args.domain, args.task, split="train" if training else "test", random=random,
                              level=level, levels=args.levels or None, grip=args.grip, time_limit=limit,
                              physics=benchmark.PhysicsRanges() if args.physics == "random" else None,
                              actions=args.actions)
    options = {"random": random, "grip": args.grip} | ({} if limit is None else {"time_limit": limit})
    return suite.load(args.domain, args.task, task_kwargs=options)


class Envs:
    """``num_envs`` suite environments stepped in turn; a finished episode restarts at once.

    The training reward of a step, in units of the finish's value (:func:`training_reward`):
    ``(1 - gamma) r`` of the task's ``r`` (``--reward task``), or ``gamma phi(s') - phi(s)`` with
    ``phi = shaping r`` and ``phi = 0`` once the episode has fallen or finished (``--reward
    finish``: Ng et al. 1999's potential shaping of the finish's sparse reward, the same optimal
    policy), less ``load_penalty * max(0, F / F_max - LOAD_FROM) / (1 - LOAD_FROM)`` of the
    grips' largest force ``F`` after the step (limit ``F_max``, the level's). The finish's absorbing
    state is worth ``1 + finish_bonus`` (added by the loop, as the time limit's bootstrap).
    """

    def __init__(self, args: Args):
        self.args = args
        self.envs = [make_env(args, np.random.RandomState([args.seed, 1, i]), training=True)
                     for i in range(args.num_envs)]
        self.keys = tuple(self.envs[0].observation_spec())
        self.obs = np.stack([flatten(env.reset().observation, self.keys) for env in self.envs])
        self.episode_reward = np.zeros(args.num_envs)
        self.episode_length = np.zeros(args.num_envs, dtype=np.int64)
        self.episodes = np.zeros(args.num_envs, dtype=np.int64)
        self.videos = EpisodeVideos(args.out / "videos") if args.capture_video else None

    def step(self, actions: np.ndarray):
        """Step every env: ``(training reward, bootstrap, ended, final observations, finished episodes)``.

        ``bootstrap[i]`` is the discount of an ended episode's last observation: 0 for a fall
        (or not ended), 1 for the time limit or the finish; ``final`` holds the last observation
        of an ended episode (``self.obs`` already holds the next episode's first).
        """
        n = len(self.envs)
        reward, discount, ended = np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
        finished = np.zeros(n, dtype=bool)
        final = self.obs.copy()
        done_episodes = []
        train = np.zeros(n)
        for i, env in enumerate(self.envs):
            before = env.task.get_reward(env.physics) if self.args.reward == "finish" else 0.0
            ts = env.step(actions[i])
            reward[i] = ts.reward
            train[i] = training_reward(self.args, env, ts, before)
            self.episode_reward[i] += ts.reward
            self.episode_length[i] += 1
            obs = flatten(ts.observation, self.keys)
            if i == 0 and self.videos is not None:
                self.videos.capture(env, int(self.episodes[0]))
            if ts.last():
                ended[i], discount[i], finished[i] = True, ts.discount, env.task.finished
                final[i] = obs
                done_episodes.append((bool(finished[i]), float(self.episode_reward[i]), int(self.episode_length[i]),
                                      env.task.progress, i))
                self.episode_reward[i], self.episode_length[i] = 0.0, 0
                self.episodes[i] += 1
                if i == 0 and self.videos is not None:
                    self.videos.end(keep=True)
                obs = flatten(env.reset().observation, self.keys)
                if i == 0 and self.videos is not None:
                    self.videos.start(env, int(self.episodes[0]))
            self.obs[i] = obs
        return train, discount, ended, finished, final, done_episodes

    def get_state(self) -> dict:
        """As tensors (what ``torch.load(weights_only=True)`` reads back)."""
        def tensor(a: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(a.astype(np.int64) if a.dtype == np.uint32 else a.copy())

        return {"envs": [{k: tensor(v) for k, v in env.get_state().items()} for env in self.envs],
                "obs": tensor(self.obs), "episode_reward": tensor(self.episode_reward),
                "episode_length": tensor(self.episode_length), "episodes": tensor(self.episodes)}

    def set_state(self, state: dict) -> None:
        for env, s in zip(self.envs, state["envs"], strict=True):
            env.set_state({k: v.numpy() for k, v in s.items()})
        for name in ("obs", "episode_reward", "episode_length", "episodes"):
            value = state[name].numpy()
            if value.shape != getattr(self, name).shape:
                raise ValueError(f"envs.{name} has the shape {tuple(value.shape)}")
            setattr(self, name, value.copy())


def training_reward(args: Args, env, time_step, before: float) -> float:
    """The training reward of ``time_step`` (:class:`Envs`), in units of the finish's value;
    ``before``: the task's reward of the state the step left (``--reward finish``)."""
    if args.reward == "task":
        out = (1.0 - args.gamma) * time_step.reward
    else:  # a fall or the finish ends in an absorbing state of potential 0 (the finish's value is added apart)
        after = 0.0 if time_step.last() and (time_step.discount == 0.0 or env.task.finished) else time_step.reward
        out = args.shaping * (args.gamma * after - before)
    if args.load_penalty:
        monitor = env.physics.grip_monitor
        share = float(monitor.force.max(initial=0.0)) / monitor.limits.force
        out -= args.load_penalty * max(0.0, share - LOAD_FROM) / (1.0 - LOAD_FROM)
    return out


def evaluate(policy: LearnedPolicy, args: Args, episodes: int) -> float:
    """Share of held-out episodes that finish, acting with the mean action, with the task's own
    time limit: seeds ``eval_seed + k``; with ``--benchmark``, the test split's levels
    ``k = 0, 1, ...`` (:func:`tasks.benchmark.score`'s episodes)."""
    if args.benchmark:
        physics = benchmark.PhysicsRanges() if args.physics == "random" else None
        rows = benchmark.score(lambda env: policy, args.domain, args.task, episodes=episodes, grip=args.grip,
                               physics=physics, actions=args.actions)
        return sum(r["finished"] for r in rows) / episodes
    finished = 0
    for k in range(episodes):
        env = make_env(args, args.eval_seed + k, training=False)
        time_step = env.reset()
        while not time_step.last():
            time_step = env.step(policy(time_step))
        finished += env.task.finished
    return finished / episodes


def tensorboard_writer(args: Args, first_step: int):
    """CleanRL's TensorBoard log in the run folder; a resumed run drops the events its
    checkpoint does not cover (``purge_step``: those past ``first_step``, the checkpoint's last
    step, logged by the iteration it interrupted)."""
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(args.out), purge_step=first_step + 1 if args.resume else None)
    if not args.resume:
        table = "\n".join(f"|{k}|{v}|" for k, v in arguments.to_dict(args).items())
        writer.add_text("hyperparameters", f"|param|value|\n|-|-|\n{table}")
    return writer


def restore(checkpoint: dict, agent: Agent, *, optimizer, obs_rms: RunningMeanStd, envs: Envs,
            source: str) -> tuple[int, list, float]:
    """Load a checkpoint's state, return its iteration, log rows and training seconds; a
    checkpoint that does not fit this run (shapes, kinds) is one line."""
    try:
        agent.load_state_dict(checkpoint["agent"])
        optimizer.load_state_dict(checkpoint["optimizer"])
        mean, var = checkpoint["obs_mean"].numpy(), checkpoint["obs_var"].numpy()
        if mean.shape != obs_rms.mean.shape or var.shape != obs_rms.var.shape:
            raise ValueError(f"obs_mean and obs_var have the shapes {mean.shape} and {var.shape}")
        obs_rms.mean, obs_rms.var, obs_rms.count = mean, var, float(checkpoint["obs_count"])
        torch.set_rng_state(checkpoint["torch_rng"])
        envs.set_state(checkpoint["envs"])
        return int(checkpoint["iteration"]), list(checkpoint["log"]), float(checkpoint["seconds"])
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as exc:
        raise field_error(PolicyError, source, "state", type(exc).__name__,
                          f"does not fit this run: {one_line(str(exc))}") from None


# --- the loop ------------------------------------------------------------------------------

def train(args: Args, given: set[str] | None = None) -> LearnedPolicy:
    """Run (or resume) one training; write the outputs into ``args.out``; return the policy."""
    given = set() if given is None else given
    check_output_dir(args.out, "--out")
    checkpoint_path = args.out / "checkpoint.pt"
    checkpoint = None
    if args.resume:
        checkpoint = load_checkpoint(checkpoint_path)
        args = arguments.resumed(args, given, checkpoint["args"], RESUMABLE, str(checkpoint_path))
    check_args(args)
    if args.capture_video:
        check_gl(PolicyError)
    prepare_out(args)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    envs = Envs(args)
    n_obs, n_act = envs.obs.shape[1], envs.envs[0].action_spec().shape[0]
    agent = Agent(n_obs, n_act, args.hidden, args.init_log_std).double()
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
    obs_rms = RunningMeanStd(n_obs)
    batch = args.num_envs * args.num_steps
    iterations = math.ceil(args.total_steps / batch)
    iteration, rows, train_seconds = 0, [], 0.0
    if checkpoint is not None:
        iteration, rows, train_seconds = restore(checkpoint, agent, optimizer=optimizer, obs_rms=obs_rms, envs=envs,
                                                 source=str(checkpoint_path))
    else:
        if args.init_policy:
            policy = initial_policy(args)
            agent.actor.load_state_dict({k: v.double() for k, v in policy.actor.state_dict().items()})
            obs_rms.mean, obs_rms.var, obs_rms.count = policy.obs_mean.copy(), policy.obs_var.copy(), float(INIT_COUNT)
        obs_rms.update(envs.obs)

    def snapshot() -> dict:
        return {"format": CHECKPOINT_FORMAT, "args": arguments.to_dict(args), "iteration": iteration,
                "agent": {k: v.clone() for k, v in agent.state_dict().items()},
                "optimizer": copy.deepcopy(optimizer.state_dict()), "obs_mean": torch.as_tensor(obs_rms.mean.copy()),
                "obs_var": torch.as_tensor(obs_rms.var.copy()), "obs_count": obs_rms.count,
                "torch_rng": torch.get_rng_state(), "envs": envs.get_state(), "log": list(rows),
                "seconds": train_seconds}

    from tqdm import tqdm

    title = f"PPO {args.domain}/{args.task}, seed {args.seed}"
    bar = tqdm(total=iterations * batch, initial=iteration * batch, desc=title, unit="step",
               disable=not args.progress, dynamic_ncols=True)
    writer = tensorboard_writer(args, iteration * batch)
    obs_buf = torch.zeros((args.num_steps, args.num_envs, n_obs), dtype=torch.float64)
    act_buf = torch.zeros((args.num_steps, args.num_envs, n_act), dtype=torch.float64)
    logp_buf, rew_buf, done_buf, val_buf = (torch.zeros((args.num_steps, args.num_envs), dtype=torch.float64)
                                            for _ in range(4))
    state = snapshot()
    if envs.videos is not None and checkpoint is None:  # a resumed run records from the next episode on
        envs.videos.start(envs.envs[0], 0)
    try:
        while iteration < iterations and not (args.max_minutes and train_seconds >= 60 * args.max_minutes):
            start = time.perf_counter()
            lr = args.learning_rate * (1.0 - iteration / iterations)
            optimizer.param_groups[0]["lr"] = lr
            episodes = []
            for t in range(args.num_steps):
                x = torch.as_tensor(obs_rms.normalise(envs.obs))
                with torch.no_grad():
                    action, logp, _, value = agent.act(x)
                obs_buf[t], act_buf[t], logp_buf[t], val_buf[t] = x, action, logp, value
                reward, discount, ended, finished, final, done = envs.step(action.numpy().clip(-1.0, 1.0))
                global_step = iteration * batch + (t + 1) * args.num_envs
                for _, episode_reward, length, _, _ in done:
                    writer.add_scalar("charts/episodic_return", episode_reward, global_step)
                    writer.add_scalar("charts/episodic_length", length, global_step)
                episodes += done
                # an ended episode: add the discounted value of its last state (dm_env discounts)
                timeout = ended & ~finished & (discount > 0)
                if timeout.any():
                    with torch.no_grad():
                        last = agent.value(torch.as_tensor(obs_rms.normalise(final[timeout]))).numpy()
                    reward[timeout] += args.gamma * last
                reward[finished] += args.gamma * discount[finished] * (1.0 + args.finish_bonus)
                rew_buf[t], done_buf[t] = torch.as_tensor(reward), torch.as_tensor(ended.astype(float))
                obs_rms.update(envs.obs)
            with torch.no_grad():
                next_value = agent.value(torch.as_tensor(obs_rms.normalise(envs.obs)))
            advantages = torch.zeros_like(rew_buf)
            gae = torch.zeros(args.num_envs, dtype=torch.float64)
            for t in reversed(range(args.num_steps)):
                after = next_value if t == args.num_steps - 1 else val_buf[t + 1]
                alive = 1.0 - done_buf[t]
                delta = rew_buf[t] + args.gamma * after * alive - val_buf[t]
                gae = delta + args.gamma * args.gae_lambda * alive * gae
                advantages[t] = gae
            returns = advantages + val_buf

            b_obs, b_act = obs_buf.reshape(batch, n_obs), act_buf.reshape(batch, n_act)
            b_logp, b_adv, b_ret, b_val = (a.reshape(batch) for a in (logp_buf, advantages, returns, val_buf))
            minibatch = batch // args.num_minibatches
            clip_fracs, approx_kl, old_approx_kl = [], 0.0, 0.0
            for _ in range(args.update_epochs):
                order = torch.randperm(batch)
                for k in range(0, batch, minibatch):
                    idx = order[k:k + minibatch]
                    _, new_logp, entropy, new_value = agent.act(b_obs[idx], b_act[idx])
                    log_ratio = new_logp - b_logp[idx]
                    ratio = log_ratio.exp()
                    with torch.no_grad():
                        old_approx_kl = float((-log_ratio).mean())
                        approx_kl = float(((ratio - 1) - log_ratio).mean())
                        clip_fracs.append(float(((ratio - 1.0).abs() > args.clip_coef).double().mean()))
                    adv = b_adv[idx]
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                    policy_loss = torch.max(-adv * ratio,
                                            -adv * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
                    value_loss = 0.5 * ((new_value - b_ret[idx]) ** 2).mean()
                    loss = policy_loss - args.ent_coef * entropy.mean() + args.vf_coef * value_loss
                    optimizer.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                    optimizer.step()
                    if not all(bool(torch.isfinite(p).all()) for p in agent.parameters()):
                        raise Diverged(iteration + 1)
                if args.target_kl and approx_kl > args.target_kl:
                    break
            iteration += 1
            seconds = time.perf_counter() - start
            train_seconds += seconds
            rows.append({
                "iteration": iteration, "steps": iteration * batch, "episodes": len(episodes),
                "success": round(float(np.mean([e[0] for e in episodes])), 4) if episodes else float("nan"),
                "holds": round(float(np.mean([e[3] for e in episodes])), 3) if episodes else float("nan"),
                "episode_reward": round(float(np.mean([e[1] for e in episodes])), 4) if episodes else float("nan"),
                "episode_length": round(float(np.mean([e[2] for e in episodes])), 1) if episodes else float("nan"),
                "value_loss": round(value_loss.item(), 6), "policy_loss": round(policy_loss.item(), 6),
                "entropy": round(entropy.mean().item(), 4), "approx_kl": round(approx_kl, 6),
                "clip_fraction": round(float(np.mean(clip_fracs)), 4), "learning_rate": lr,
                "seconds": round(seconds, 3)})
            var_y = float(b_ret.var())
            explained = float("nan") if var_y == 0 else 1.0 - float((b_ret - b_val).var()) / var_y
            step = iteration * batch
            for name, value in (("charts/learning_rate", lr), ("losses/value_loss", value_loss.item()),
                                ("losses/policy_loss", policy_loss.item()), ("losses/entropy", entropy.mean().item()),
                                ("losses/old_approx_kl", old_approx_kl), ("losses/approx_kl", approx_kl),
                                ("losses/clipfrac", float(np.mean(clip_fracs))),
                                ("losses/explained_variance", explained), ("charts/SPS", batch / seconds)):
                writer.add_scalar(name, value, step)
            if episodes:
                writer.add_scalar("charts/success_rate", rows[-1]["success"], step)
                writer.add_scalar("charts/holds", rows[-1]["holds"], step)
            state = snapshot()  # what Ctrl-C or SIGTERM saves from now on: the run as of this iteration
            bar.update(batch)
            bar.set_postfix(success=rows[-1]["success"], reward=rows[-1]["episode_reward"])
            if iteration % args.checkpoint_every == 0:
                save_checkpoint(checkpoint_path, state)
                write_log(args.out / "log.csv", rows)
                plot_curve(args.out / "curve.png", rows, title)
                writer.flush()
    except (KeyboardInterrupt, Diverged) as exc:
        bar.close()
        if envs.videos is not None:
            envs.videos.end(keep=False)
        with interrupt.deferred():  # a second signal waits for the checkpoint
            save_checkpoint(checkpoint_path, state)
            write_log(args.out / "log.csv", state["log"])
            writer.close()
        if isinstance(exc, Diverged):
            raise field_error(PolicyError, "train.ppo", "--learning-rate", args.learning_rate,
                              f"training diverged in iteration {exc.iteration} (non-finite weights); "
                              f"the checkpoint of iteration {state['iteration']} is in {checkpoint_path}") from None
        print(f"interrupted: checkpoint at iteration {state['iteration']} in {checkpoint_path}", file=sys.stderr)
        raise
    finally:
        bar.close()
    if envs.videos is not None:
        envs.videos.end(keep=False)
    save_checkpoint(checkpoint_path, state)
    write_log(args.out / "log.csv", rows)
    plot_curve(args.out / "curve.png", rows, title)
    writer.close()
    actor = mlp([n_obs, args.hidden, args.hidden, n_act], 0.01)
    actor.load_state_dict({k: v.float() for k, v in agent.actor.state_dict().items()})
    sizes = tuple(int(np.prod(s.shape)) for s in envs.envs[0].observation_spec().values())
    policy = LearnedPolicy(args.domain, args.task, envs.keys, sizes, (args.hidden, args.hidden), actor,
                           obs_rms.mean.copy(), obs_rms.var.copy(),
                           {"args": arguments.to_dict(args), "steps": iteration * batch,
                            "train_minutes": round(train_seconds / 60, 2)})
    policy.info["success"] = evaluate(policy, args, args.eval_episodes)
    if args.benchmark:
        policy.info["eval_levels"] = [benchmark.scored_level(0), benchmark.scored_level(args.eval_episodes - 1)]
    else:
        policy.info["eval_seeds"] = [args.eval_seed, args.eval_seed + args.eval_episodes - 1]
    policy.save(args.out / "policy.safetensors")
    return policy


class Diverged(Exception):
    """The networks' weights became non-finite in ``iteration``."""

    def __init__(self, iteration: int):
        super().__init__(iteration)
        self.iteration = iteration


def main(argv: list[str] | None = None) -> int:
    def job() -> tuple[Args, LearnedPolicy]:
        args, given = parse_args(argv)
        return args, train(args, given)

    # SIGTERM as Ctrl-C: the last whole iteration is checkpointed
    return arguments.run_and_report("train.ppo", job, arguments.wrote_policy)


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    interrupt.exit_now(main())
