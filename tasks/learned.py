"""A learned policy for a suite task: the actor trained by ``python -m train.ppo``.

```python
policy = LearnedPolicy.load("runs/chain4/policy.safetensors")
env = suite.load(policy.domain, policy.task, task_kwargs={"random": 10_000})
finished, steps = run_episode(env, policy)       # tasks.scripted.run_episode, as the planner
```

The observation dict is flattened in the spec's key order, normalised by the running mean
and variance recorded in training, ``z = clip((x - mean) / sqrt(var + 1e-8), +-10)``, and an
MLP (``tanh`` hidden layers) gives the mean action; the policy acts with that mean (no
sampling), clipped to [-1, 1]. Weights are safetensors (no pickle) with string metadata:
the format tag, domain, task, observation keys and sizes, hidden sizes, the training
arguments and the held-out success rate; :meth:`LearnedPolicy.load` checks all of it and
raises a one-line :class:`~stick_mj.exceptions.PolicyError` for a missing, corrupt or
mismatched file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import dm_env
import numpy as np
import torch
from torch import nn

from stick_mj.atomic import atomic_path
from stick_mj.exceptions import PolicyError, field_error
from stick_mj.policy import read_weights

FORMAT = "stick_mj.suite_policy/1"
OBS_CLIP = 10.0
OBS_EPS = 1e-8


def flatten(observation: dict, keys: tuple[str, ...]) -> np.ndarray:
    """The observation arrays of ``keys`` end to end (float64)."""
    return np.concatenate([np.asarray(observation[k], dtype=float).ravel() for k in keys])


class RunningMeanStd:
    """Running mean and variance of observations (parallel Welford update, batch by batch)."""

    def __init__(self, size: int):
        self.mean = np.zeros(size)
        self.var = np.ones(size)
        self.count = OBS_EPS

    def update(self, batch: np.ndarray) -> None:
        mean, var, n = batch.mean(axis=0), batch.var(axis=0), batch.shape[0]
        delta, total = mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def normalise(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.mean) / np.sqrt(self.var + OBS_EPS), -OBS_CLIP, OBS_CLIP)


def mlp(sizes: list[int], out_std: float) -> nn.Sequential:
    """``Linear -> tanh`` layers, orthogonal initialisation (gain sqrt 2; ``out_std`` for the last)."""
    layers: list[nn.Module] = []
    for k, (i, o) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        linear = nn.Linear(i, o)
        last = k == len(sizes) - 2
        nn.init.orthogonal_(linear.weight, out_std if last else np.sqrt(2))
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


@dataclass
class LearnedPolicy:
    """The actor with its observation statistics; ``policy(time_step) -> action``."""

    domain: str
    task: str
    keys: tuple[str, ...]
    sizes: tuple[int, ...]
    hidden: tuple[int, ...]
    actor: nn.Sequential
    obs_mean: np.ndarray
    obs_var: np.ndarray
    info: dict = field(default_factory=dict)
    """Free-form metadata (training arguments, success rate), stored as JSON."""

    def __post_init__(self) -> None:
        self.actor.eval()

    def action(self, observation: dict) -> np.ndarray:
        x = flatten(observation, self.keys)
        z = np.clip((x - self.obs_mean) / np.sqrt(self.obs_var + OBS_EPS), -OBS_CLIP, OBS_CLIP)
        with torch.no_grad():
            mean = self.actor(torch.as_tensor(z, dtype=torch.float32)).numpy()
        return np.clip(mean, -1.0, 1.0).astype(np.float32)

    def __call__(self, time_step: dm_env.TimeStep) -> np.ndarray:
        return self.action(time_step.observation)

    def check_env(self, env, source: str = "<policy>") -> None:
        """Raise a PolicyError unless ``env``'s observations and actions are the ones trained on."""
        spec = env.observation_spec()
        sizes = tuple(int(np.prod(spec[k].shape)) if k in spec else -1 for k in self.keys)
        if sizes != self.sizes:
            raise field_error(PolicyError, source, "metadata.sizes", list(self.sizes),
                              f"the environment's observations {list(self.keys)} have sizes {list(sizes)}")
        n_act = self.actor[-1].out_features
        if env.action_spec().shape != (n_act,):
            raise field_error(PolicyError, source, "metadata.actions", n_act,
                              f"the environment has {env.action_spec().shape[0]} actuators")

    def save(self, path: str | Path) -> None:
        """Write the weights and metadata as one safetensors file, atomically."""
        from safetensors.torch import save_file

        tensors = {f"actor.{k}": v.detach().clone().contiguous() for k, v in self.actor.state_dict().items()}
        tensors["obs_mean"] = torch.as_tensor(self.obs_mean, dtype=torch.float64)
        tensors["obs_var"] = torch.as_tensor(self.obs_var, dtype=torch.float64)
        meta = {"format": FORMAT, "domain": self.domain, "task": self.task, "keys": json.dumps(list(self.keys)),
                "sizes": json.dumps(list(self.sizes)), "hidden": json.dumps(list(self.hidden)),
                "info": json.dumps(self.info)}
        with atomic_path(path) as tmp:
            save_file(tensors, str(tmp), metadata=meta)

    @classmethod
    def load(cls, path: str | Path) -> LearnedPolicy:
        source = str(path)
        meta, tensors = read_weights(path)
        if meta.get("format") != FORMAT:
            raise field_error(PolicyError, source, "metadata.format", meta.get("format"), f"expected {FORMAT!r}")
        parsed = {}
        for key in ("keys", "sizes", "hidden", "info"):
            try:
                parsed[key] = json.loads(meta[key])
            except (KeyError, json.JSONDecodeError):
                raise field_error(PolicyError, source, f"metadata.{key}", meta.get(key),
                                  "missing or not JSON") from None
        keys, sizes, hidden = tuple(parsed["keys"]), tuple(parsed["sizes"]), tuple(parsed["hidden"])
        if len(keys) != len(sizes) or not all(isinstance(n, int) and n > 0 for n in (*sizes, *hidden)):
            raise field_error(PolicyError, source, "metadata.sizes", list(sizes), "must be one positive size per key")
        weights = {k.removeprefix("actor."): v for k, v in tensors.items() if k.startswith("actor.")}
        n_act = weights.get(f"{2 * len(hidden)}.bias", torch.empty(0)).numel()
        actor = mlp([sum(sizes), *hidden, max(n_act, 1)], 0.01)
        try:
            actor.load_state_dict(weights)
            mean, var = tensors["obs_mean"].numpy(), tensors["obs_var"].numpy()
        except (RuntimeError, KeyError) as exc:
            raise field_error(PolicyError, source, "tensors", sorted(tensors),
                              f"do not fit the network ({exc})") from None
        if mean.shape != (sum(sizes),) or var.shape != mean.shape:
            raise field_error(PolicyError, source, "tensors.obs_mean", list(mean.shape), f"expected [{sum(sizes)}]")
        return cls(meta.get("domain", ""), meta.get("task", ""), keys, sizes, hidden, actor, mean, var, parsed["info"])
