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
raises a one-line :class:`~stick_mj.infra.exceptions.PolicyError` for a missing, corrupt or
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

from stick_mj.infra.atomic import atomic_path
from stick_mj.infra.exceptions import PolicyError, field_error
from stick_mj.infra.io_policy import MAX_INPUT_BYTES, WEIGHT_LIMIT, check_name
from stick_mj.planning.neck_policy import read_weights

FORMAT = "stick_mj.suite_policy/1"
OBS_CLIP = 10.0
OBS_EPS = 1e-8
MAX_LAYERS = 16
"""Most hidden layers of a policy file's actor."""
MAX_WIDTH = 4096
"""Largest hidden layer, observation part (one key's size) or action of a policy file."""
MAX_KEYS = 64
"""Most observation keys of a policy file."""
OBS_LIMIT = 1e6
"""``obs_mean`` lies in [-10^6, 10^6] and ``obs_var`` in [0, 10^12]."""
MAX_INFO_DEPTH = 32
"""Deepest nesting of a policy file's ``info`` metadata (training arguments, success rate)."""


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
        """Read and validate a policy file: the metadata's shape, sizes and the tensors' shapes
        are checked before the network is built (a size in the metadata allocates nothing),
        then every value is finite and in range (docs/io-policy.md)."""
        source = str(path)
        meta, tensors = read_weights(path, limit=MAX_INPUT_BYTES)

        def bad(field_name: str, value: object, why: str) -> PolicyError:
            return field_error(PolicyError, source, field_name, value, why)

        if meta.get("format") != FORMAT:
            raise bad("metadata.format", meta.get("format"), f"expected {FORMAT!r}")
        domain, task = (check_name(meta.get(k), PolicyError, source, f"metadata.{k}") for k in ("domain", "task"))
        parsed = {key: _meta_json(meta, key, source) for key in ("keys", "sizes", "hidden", "info")}
        keys, sizes, hidden, info = (parsed[k] for k in ("keys", "sizes", "hidden", "info"))
        if not isinstance(keys, list) or not 0 < len(keys) <= MAX_KEYS or len(set(map(str, keys))) != len(keys):
            raise bad("metadata.keys", keys, f"must be a list of 1 to {MAX_KEYS} distinct names")
        for k in keys:
            check_name(k, PolicyError, source, "metadata.keys[]")
        if not isinstance(sizes, list) or len(sizes) != len(keys) or not all(map(_is_width, sizes)):
            raise bad("metadata.sizes", sizes, f"must be one size from 1 to {MAX_WIDTH} per key")
        if not isinstance(hidden, list) or not 0 < len(hidden) <= MAX_LAYERS or not all(map(_is_width, hidden)):
            raise bad("metadata.hidden", hidden, f"must be 1 to {MAX_LAYERS} layer sizes from 1 to {MAX_WIDTH}")
        if not isinstance(info, dict):
            raise bad("metadata.info", info, "must be a JSON object")
        n_obs = sum(sizes)
        last = tensors.get(f"actor.{2 * len(hidden)}.bias")
        n_act = last.shape[0] if last is not None and last.dim() == 1 else 0
        if not 0 < n_act <= MAX_WIDTH:
            raise bad(f"tensors.actor.{2 * len(hidden)}.bias", None if last is None else list(last.shape),
                      f"must be the actions, 1 to {MAX_WIDTH}")
        widths = [n_obs, *hidden, n_act]
        shapes = {"obs_mean": (n_obs,), "obs_var": (n_obs,)}
        for k, (i, o) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
            shapes |= {f"actor.{2 * k}.weight": (o, i), f"actor.{2 * k}.bias": (o,)}
        if set(tensors) != set(shapes):
            raise bad("tensors", sorted(tensors), f"do not fit the network {widths} (expected {sorted(shapes)})")
        for name, shape in shapes.items():
            t = tensors[name]
            if tuple(t.shape) != shape or not t.is_floating_point():
                raise bad(f"tensors.{name}", list(t.shape), f"must be floats of shape {list(shape)}")
        limits = {"obs_mean": (-OBS_LIMIT, OBS_LIMIT), "obs_var": (0.0, OBS_LIMIT**2)}
        for name, t in tensors.items():
            lo, hi = limits.get(name, (-WEIGHT_LIMIT, WEIGHT_LIMIT))
            values = t.double().flatten()
            wrong = ~(torch.isfinite(values) & (values >= lo) & (values <= hi))
            if bool(wrong.any()):
                raise bad(f"tensors.{name}", values[wrong][0].item(), f"must be finite and in [{lo:g}, {hi:g}]")
        actor = mlp(widths, 0.01)
        actor.load_state_dict({k.removeprefix("actor."): v for k, v in tensors.items() if k.startswith("actor.")})
        return cls(domain, task, tuple(keys), tuple(sizes), tuple(hidden), actor, tensors["obs_mean"].double().numpy(),
                   tensors["obs_var"].double().numpy(), info)


def _is_width(n: object) -> bool:
    return isinstance(n, int) and not isinstance(n, bool) and 0 < n <= MAX_WIDTH


def _depth(value: object) -> int:
    """How deep lists and objects nest in ``value`` (0: a scalar), level by level: no recursion."""
    depth, level = 0, [value]
    while containers := [x for x in level if isinstance(x, dict | list)]:
        depth += 1
        level = [v for x in containers for v in (x.values() if isinstance(x, dict) else x)]
    return depth


def _meta_json(meta: dict[str, str], key: str, source: str) -> object:
    """The JSON value of metadata entry ``key``, nested at most :data:`MAX_INFO_DEPTH` deep."""
    text = meta.get(key)
    try:
        value = json.loads(text)
    except (TypeError, ValueError, RecursionError):  # missing, malformed (JSONDecodeError), nested past json's limit
        raise field_error(PolicyError, source, f"metadata.{key}", text, "missing, not JSON or nested too deeply") \
            from None
    if _depth(value) > MAX_INFO_DEPTH:
        raise field_error(PolicyError, source, f"metadata.{key}", text, f"is nested more than {MAX_INFO_DEPTH} deep")
    return value
