"""Train a policy for a suite task with PPO (CleanRL's continuous-action PPO, one file).

    python -m train.ppo --domain chain4 --task reach --out runs/chain4            # train
    python -m train.ppo --domain chain4 --task reach --out runs/chain4 --resume   # continue

``num_envs`` environments step in turn in this process (a vectorised loop); every iteration
collects ``num_steps`` steps of each, computes GAE advantages and runs ``update_epochs``
epochs of the clipped PPO objective over ``num_minibatches`` minibatches. Observations are
flattened and normalised by running statistics (:class:`tasks.learned.RunningMeanStd`);
rewards are scaled by ``1 - gamma`` so returns stay in [0, 1].

Episode ends follow dm_env's discounts: a fall (discount 0) ends the return; the time limit
(discount 1) bootstraps from the critic's value of the last observation; the finish (discount
1, the absorbing state of maximal reward, see docs/tasks.md) bootstraps with its exact value
``1 / (1 - gamma)`` (scaled: 1).

Outputs in ``--out``: ``log.csv`` (one row per iteration), ``curve.png`` (the learning curve),
``checkpoint.pt`` (every ``checkpoint_every`` iterations, at the end and on Ctrl-C: the
networks, the optimiser, the observation statistics, the random generators and every
environment's full state, so a resumed run continues bit for bit; tensors and plain values
only, loaded with ``weights_only=True``) and ``policy.safetensors``, the actor with its
success rate over ``eval_episodes`` held-out episodes (seeds ``eval_seed``, ``eval_seed + 1``,
...; training environments draw from ``RandomState([seed, 1, i])``).
"""

from __future__ import annotations

import copy
import csv
import io
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from stick_mj.atomic import atomic_path, write_text
from stick_mj.exceptions import PolicyError, StickMjError, field_error
from stick_mj.grips import GRIPS
from tasks import suite
from tasks.learned import LearnedPolicy, RunningMeanStd, flatten, mlp
from train import arguments

CHECKPOINT_FORMAT = "stick_mj.ppo_checkpoint/1"
LOG_FIELDS = ("iteration", "steps", "episodes", "success", "holds", "episode_reward", "episode_length", "value_loss",
              "policy_loss", "entropy", "approx_kl", "clip_fraction", "learning_rate", "seconds")


@dataclass
class Args:
    """Training arguments (CleanRL's PPO defaults where they fit a 500-step reach)."""

    domain: str = field(default="chain4", metadata={"help": "suite domain: chain4, two_arm, four_limb"})
    task: str = field(default="reach", metadata={"help": "suite task: reach, random_route, standard_route"})
    total_steps: int = field(default=3_000_000, metadata={"help": "environment steps to train for"})
    max_minutes: float = field(default=0.0, metadata={"help": "stop after this much training time (0: no limit)"})
    time_limit: float = field(default=0.0, metadata={"help": "training episodes' time limit, s (0: the task's)"})
    grip: str = field(default="weld", metadata={"help": "the task's grip: weld, pin or the honest hand"})
    num_envs: int = field(default=8, metadata={"help": "environments stepped in turn"})
    num_steps: int = field(default=256, metadata={"help": "steps per environment per iteration"})
    learning_rate: float = field(default=3e-4, metadata={"help": "Adam step size (annealed linearly to 0)"})
    gamma: float = field(default=0.99, metadata={"help": "discount"})
    gae_lambda: float = field(default=0.95, metadata={"help": "GAE lambda"})
    num_minibatches: int = field(default=8, metadata={"help": "minibatches per epoch"})
    update_epochs: int = field(default=10, metadata={"help": "epochs over each batch"})
    clip_coef: float = field(default=0.2, metadata={"help": "PPO ratio clip"})
    ent_coef: float = field(default=0.0, metadata={"help": "entropy bonus"})
    vf_coef: float = field(default=0.5, metadata={"help": "value loss weight"})
    max_grad_norm: float = field(default=0.5, metadata={"help": "gradient norm clip"})
    target_kl: float = field(default=0.0, metadata={"help": "stop an update's epochs past this KL (0: never)"})
    hidden: int = field(default=64, metadata={"help": "width of the two hidden layers of actor and critic"})
    init_log_std: float = field(default=-0.5, metadata={"help": "initial log standard deviation of the actions"})
    seed: int = field(default=1, metadata={"help": "seed of the networks, the sampling and the environments"})
    out: Path = field(default=Path("runs/ppo"), metadata={"help": "directory for the policy, log and checkpoint"})
    resume: bool = field(default=False, metadata={"help": "continue from OUT/checkpoint.pt"})
    checkpoint_every: int = field(default=10, metadata={"help": "iterations between checkpoints"})
    eval_episodes: int = field(default=100, metadata={"help": "held-out episodes scoring the final policy"})
    eval_seed: int = field(default=10_000, metadata={"help": "seed of the first held-out episode"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    progress: bool = field(default=True, metadata={"help": "show a progress bar (--no-progress to hide)"})


RESUMABLE = {"total_steps", "max_minutes", "out", "resume", "checkpoint_every", "eval_episodes", "threads",
             "progress"}
"""Arguments a resumed run may change; every other one must match the checkpoint."""


def parse_args(argv: list[str] | None = None) -> tuple[Args, set[str]]:
    """The dataclass from the command line, and the names of the flags that were given."""
    return arguments.parse(Args, "python -m train.ppo", __doc__.split("\n\n")[0], argv)


def check_args(args: Args) -> None:
    def bad(name: str, why: str) -> StickMjError:
        return field_error(PolicyError, "train.ppo", "--" + name.replace("_", "-"), getattr(args, name), why)

    if (args.domain, args.task) not in suite.ALL_TASKS:
        names = ", ".join(map("/".join, suite.ALL_TASKS))
        raise bad("task", f"is not a task of domain {args.domain!r} (tasks: {names})")
    if args.grip not in GRIPS:
        raise bad("grip", f"must be one of {', '.join(GRIPS)}")
    for name in ("total_steps", "num_envs", "num_steps", "num_minibatches", "update_epochs", "hidden",
                 "checkpoint_every", "eval_episodes", "threads"):
        if getattr(args, name) < 1:
            raise bad(name, "must be at least 1")
    if (args.num_envs * args.num_steps) % args.num_minibatches:
        raise bad("num_minibatches", f"must divide the batch of {args.num_envs * args.num_steps} steps")
    for name in ("learning_rate", "clip_coef", "max_grad_norm"):
        if not getattr(args, name) > 0:
            raise bad(name, "must be positive")
    for name in ("gamma", "gae_lambda"):
        if not 0 < getattr(args, name) < 1 + (name == "gae_lambda"):
            raise bad(name, "must be in (0, 1)" if name == "gamma" else "must be in (0, 1]")
    for name in ("max_minutes", "time_limit", "ent_coef", "vf_coef", "target_kl"):
        if not getattr(args, name) >= 0:
            raise bad(name, "must be non-negative")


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

class Envs:
    """``num_envs`` suite environments stepped in turn; a finished episode restarts at once."""

    def __init__(self, args: Args):
        limit = {"time_limit": args.time_limit} if args.time_limit else {}
        self.envs = [suite.load(args.domain, args.task, task_kwargs={
                         "random": np.random.RandomState([args.seed, 1, i]), "grip": args.grip, **limit})
                     for i in range(args.num_envs)]
        self.keys = tuple(self.envs[0].observation_spec())
        self.obs = np.stack([flatten(env.reset().observation, self.keys) for env in self.envs])
        self.episode_reward = np.zeros(args.num_envs)
        self.episode_length = np.zeros(args.num_envs, dtype=np.int64)

    def step(self, actions: np.ndarray):
        """Step every env: ``(reward, bootstrap, ended, final observations, finished episodes)``.

        ``bootstrap[i]`` is the discount of an ended episode's last observation: 0 for a fall
        (or not ended), 1 for the time limit or the finish; ``final`` holds the last observation
        of an ended episode (``self.obs`` already holds the next episode's first).
        """
        n = len(self.envs)
        reward, discount, ended = np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
        finished = np.zeros(n, dtype=bool)
        final = self.obs.copy()
        done_episodes = []
        for i, env in enumerate(self.envs):
            ts = env.step(actions[i])
            reward[i] = ts.reward
            self.episode_reward[i] += ts.reward
            self.episode_length[i] += 1
            obs = flatten(ts.observation, self.keys)
            if ts.last():
                ended[i], discount[i], finished[i] = True, ts.discount, env.task.finished
                final[i] = obs
                done_episodes.append((bool(finished[i]), float(self.episode_reward[i]), int(self.episode_length[i]),
                                      env.task.progress))
                self.episode_reward[i], self.episode_length[i] = 0.0, 0
                obs = flatten(env.reset().observation, self.keys)
            self.obs[i] = obs
        return reward, discount, ended, finished, final, done_episodes

    def get_state(self) -> dict:
        """As tensors (what ``torch.load(weights_only=True)`` reads back)."""
        def tensor(a: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(a.astype(np.int64) if a.dtype == np.uint32 else a.copy())

        return {"envs": [{k: tensor(v) for k, v in env.get_state().items()} for env in self.envs],
                "obs": tensor(self.obs), "episode_reward": tensor(self.episode_reward),
                "episode_length": tensor(self.episode_length)}

    def set_state(self, state: dict) -> None:
        for env, s in zip(self.envs, state["envs"], strict=True):
            env.set_state({k: v.numpy() for k, v in s.items()})
        self.obs = state["obs"].numpy().copy()
        self.episode_reward = state["episode_reward"].numpy().copy()
        self.episode_length = state["episode_length"].numpy().copy()


def evaluate(policy: LearnedPolicy, args: Args, episodes: int) -> float:
    """Share of held-out episodes (seeds ``eval_seed`` + k, the task's own time limit) that finish,
    acting with the mean action."""
    finished = 0
    for k in range(episodes):
        env = suite.load(args.domain, args.task, task_kwargs={"random": args.eval_seed + k, "grip": args.grip})
        time_step = env.reset()
        while not time_step.last():
            time_step = env.step(policy(time_step))
        finished += env.task.finished
    return finished / episodes


# --- checkpoints, logs, the curve ----------------------------------------------------------

def save_checkpoint(path: Path, state: dict) -> None:
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def load_checkpoint(path: Path) -> dict:
    source = str(path)
    if not path.is_file():
        raise field_error(PolicyError, source, "file", source, "no checkpoint to resume from")
    try:
        state = torch.load(path, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises several kinds for a bad file
        raise field_error(PolicyError, source, "file", source, f"unreadable checkpoint ({exc})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise field_error(PolicyError, source, "format", state.get("format") if isinstance(state, dict) else None,
                          f"expected {CHECKPOINT_FORMAT!r}")
    return state


def write_log(path: Path, rows: list[dict]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=LOG_FIELDS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, buffer.getvalue())


def plot_curve(path: Path, rows: list[dict], title: str) -> None:
    """Success rate and episode reward of the episodes that ended in each iteration (iterations
    in which none ended are left out) against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ended = [r for r in rows if int(r["episodes"]) > 0]
    steps = [r["steps"] for r in ended]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, [r["success"] for r in ended], ".-", color="tab:blue")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate", color="tab:blue")
    ax.set_ylim(-0.02, 1.02)
    twin = ax.twinx()
    twin.plot(steps, [r["episode_reward"] for r in ended], ".-", color="tab:orange", alpha=0.7)
    twin.set_ylabel("episode reward", color="tab:orange")
    ax.set_title(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


# --- the loop ------------------------------------------------------------------------------

def train(args: Args, given: set[str] | None = None) -> LearnedPolicy:
    """Run (or resume) one training; write the outputs into ``args.out``; return the policy."""
    given = set() if given is None else given
    checkpoint_path = args.out / "checkpoint.pt"
    checkpoint = None
    if args.resume:
        checkpoint = load_checkpoint(checkpoint_path)
        args = arguments.resumed(args, given, checkpoint["args"], RESUMABLE, str(checkpoint_path))
    check_args(args)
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
        agent.load_state_dict(checkpoint["agent"])
        optimizer.load_state_dict(checkpoint["optimizer"])
        obs_rms.mean, obs_rms.var = checkpoint["obs_mean"].numpy(), checkpoint["obs_var"].numpy()
        obs_rms.count = float(checkpoint["obs_count"])
        torch.set_rng_state(checkpoint["torch_rng"])
        envs.set_state(checkpoint["envs"])
        iteration, rows, train_seconds = int(checkpoint["iteration"]), list(checkpoint["log"]), checkpoint["seconds"]
    else:
        obs_rms.update(envs.obs)
    args.out.mkdir(parents=True, exist_ok=True)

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
    obs_buf = torch.zeros((args.num_steps, args.num_envs, n_obs), dtype=torch.float64)
    act_buf = torch.zeros((args.num_steps, args.num_envs, n_act), dtype=torch.float64)
    logp_buf, rew_buf, done_buf, val_buf = (torch.zeros((args.num_steps, args.num_envs), dtype=torch.float64)
                                            for _ in range(4))
    scale = 1.0 - args.gamma  # returns in [0, 1]; the finished state's value is exactly 1
    state = snapshot()
    try:
        while iteration < iterations and not (args.max_minutes and train_seconds >= 60 * args.max_minutes):
            state = snapshot()  # what Ctrl-C saves: the run as of the last whole iteration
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
                episodes += done
                reward = reward * scale
                # an ended episode: add the discounted value of its last state (dm_env discounts)
                timeout = ended & ~finished & (discount > 0)
                if timeout.any():
                    with torch.no_grad():
                        last = agent.value(torch.as_tensor(obs_rms.normalise(final[timeout]))).numpy()
                    reward[timeout] += args.gamma * last
                reward[finished] += args.gamma * discount[finished] * 1.0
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
            clip_fracs, approx_kl = [], 0.0
            for _ in range(args.update_epochs):
                order = torch.randperm(batch)
                for k in range(0, batch, minibatch):
                    idx = order[k:k + minibatch]
                    _, new_logp, entropy, new_value = agent.act(b_obs[idx], b_act[idx])
                    log_ratio = new_logp - b_logp[idx]
                    ratio = log_ratio.exp()
                    with torch.no_grad():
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
            bar.update(batch)
            bar.set_postfix(success=rows[-1]["success"], reward=rows[-1]["episode_reward"])
            if iteration % args.checkpoint_every == 0:
                save_checkpoint(checkpoint_path, snapshot())
                write_log(args.out / "log.csv", rows)
                plot_curve(args.out / "curve.png", rows, title)
    except KeyboardInterrupt:
        bar.close()
        save_checkpoint(checkpoint_path, state)
        write_log(args.out / "log.csv", state["log"])
        print(f"interrupted: checkpoint at iteration {state['iteration']} in {checkpoint_path}", file=sys.stderr)
        raise
    finally:
        bar.close()
    save_checkpoint(checkpoint_path, snapshot())
    write_log(args.out / "log.csv", rows)
    plot_curve(args.out / "curve.png", rows, title)
    actor = mlp([n_obs, args.hidden, args.hidden, n_act], 0.01)
    actor.load_state_dict({k: v.float() for k, v in agent.actor.state_dict().items()})
    sizes = tuple(int(np.prod(s.shape)) for s in envs.envs[0].observation_spec().values())
    policy = LearnedPolicy(args.domain, args.task, envs.keys, sizes, (args.hidden, args.hidden), actor,
                           obs_rms.mean.copy(), obs_rms.var.copy(),
                           {"args": arguments.to_dict(args), "steps": iteration * batch,
                            "train_minutes": round(train_seconds / 60, 2)})
    policy.info["success"] = evaluate(policy, args, args.eval_episodes)
    policy.info["eval_seeds"] = [args.eval_seed, args.eval_seed + args.eval_episodes - 1]
    policy.save(args.out / "policy.safetensors")
    return policy


def main(argv: list[str] | None = None) -> int:
    try:
        args, given = parse_args(argv)
        policy = train(args, given)
    except StickMjError as exc:
        print(f"train.ppo: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    info = policy.info
    print(f"wrote {args.out / 'policy.safetensors'}: {info['steps']} steps in {info['train_minutes']} min, "
          f"success {info['success']:.0%} over {args.eval_episodes} held-out episodes")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
