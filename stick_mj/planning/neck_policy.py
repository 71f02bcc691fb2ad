"""The CEM-trained neck policy of the 2x2R agent (report 3.9; the original's ``src/plan/cross_entropy_optimizing/``).

Given the hand goal of the reaching arm, a small network predicts where the neck (the end
of the holding arm) should go. With ``L = sum of all link lengths`` and the pivot ``p``:

    x = [l_holding / L, l_reaching / L, (hand_goal - p) / L]      (encode, 6 inputs for 2+2 links)
    neck_goal = net(x) * L + p                                     (decode)

so the policy is invariant to shifts of the pivot and to the scale of the agent. The
network is ``Linear(6, 16) -> act -> Linear(16, 16) -> act -> Linear(16, 2)`` with ``act``
ReLU (the report) or LeakyReLU(0.1) (the original's code): 418 parameters. Left-holding and
right-holding networks are separate.

For the cross-entropy optimiser the parameters are one flat vector; each layer stores its
row-major weights ``(out, in)`` followed by its biases (the original's layout).
:func:`batched_forward` evaluates many parameter vectors on many inputs at once in numpy
(one ``matmul`` per layer), which is what training uses; :class:`NeckMLP` is the same network
as a torch module, which is what is saved and loaded.

Weights are stored as safetensors (no pickle) with string metadata: the format tag, the
holding side, the agent's arm lengths, the activation, the training arguments, the seed and
the score. :meth:`NeckPolicy.load` validates all of it and raises a one-line
:class:`~stick_mj.infra.exceptions.PolicyError` for a missing, corrupt or mismatched file.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from stick_mj.infra.atomic import atomic_path
from stick_mj.infra.exceptions import PolicyError, field_error
from stick_mj.infra.io_policy import LENGTH_RANGE, MAX_LINKS, WEIGHT_LIMIT, check_number, read_input
from stick_mj.world.agents import Agent

FORMAT = "stick_mj.neck_policy/1"
ACTIVATIONS = ("relu", "leaky_relu")
LEAKY_SLOPE = 0.1
"""Negative slope of the original's LeakyReLU."""
HIDDEN = (16, 16)
HOLDING_SIDES = ("left", "right")
MAX_WEIGHTS_BYTES = 2**20
"""Largest weights file read, bytes (a 6-16-16-2 network is about 4.4 kB)."""
POLICIES_DIR = Path(__file__).resolve().parents[2] / "assets" / "policies"
"""Where the shipped weights live: ``left.safetensors`` and ``right.safetensors``."""


def layer_sizes(n_inputs: int) -> list[tuple[int, int]]:
    """``(in, out)`` of each linear layer."""
    sizes = [n_inputs, *HIDDEN, 2]
    return list(zip(sizes[:-1], sizes[1:], strict=True))


def n_params(n_inputs: int) -> int:
    """Length of the flat parameter vector (418 for 6 inputs)."""
    return sum(i * o + o for i, o in layer_sizes(n_inputs))


def unflatten(theta: np.ndarray, n_inputs: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split ``theta (..., P)`` into per-layer ``(W (..., out, in), b (..., out))`` views."""
    out, k = [], 0
    for i, o in layer_sizes(n_inputs):
        w = theta[..., k : k + i * o].reshape(*theta.shape[:-1], o, i)
        k += i * o
        b = theta[..., k : k + o]
        k += o
        out.append((w, b))
    if k != theta.shape[-1]:
        raise ValueError(f"theta has {theta.shape[-1]} parameters, the network needs {k}")
    return out


def activate(h: np.ndarray, activation: str) -> np.ndarray:
    if activation == "relu":
        return np.maximum(h, 0.0)
    return np.where(h > 0.0, h, LEAKY_SLOPE * h)


def batched_forward(theta: np.ndarray, x: np.ndarray, activation: str) -> np.ndarray:
    """Outputs of K networks on their inputs: ``theta (K, P)``, ``x (K, E, 6)`` -> ``(K, E, 2)``.

    Each layer is one batched matmul ``h @ W^T + b`` over the K parameter vectors.
    """
    layers = unflatten(theta, x.shape[-1])
    h = x
    for m, (w, b) in enumerate(layers):
        h = h @ np.swapaxes(w, -1, -2) + b[..., None, :]
        if m < len(layers) - 1:
            h = activate(h, activation)
    return h


def encode(holding_lengths, reaching_lengths, hand_goal: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """Network input ``(..., n_h + n_r + 2)``: lengths and the hand goal relative to the pivot, over L."""
    hl = np.asarray(holding_lengths, dtype=float)
    rl = np.asarray(reaching_lengths, dtype=float)
    total = hl.sum() + rl.sum()
    rel = (np.asarray(hand_goal, dtype=float) - np.asarray(pivot, dtype=float)) / total
    lengths = np.broadcast_to(np.concatenate([hl, rl]) / total, (*rel.shape[:-1], hl.size + rl.size))
    return np.concatenate([lengths, rel], axis=-1)


def decode(out: np.ndarray, pivot: np.ndarray, total_length: float) -> np.ndarray:
    """Neck goal from the network output: scaled back by L and shifted by the pivot."""
    return np.asarray(out) * total_length + np.asarray(pivot, dtype=float)


def arm_lengths(agent: Agent, holding: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Lengths of the holding arm (hold -> neck) and the reaching arm (neck -> hand).

    The agent must be a couple: two chains meeting at one junction, the holding hand being
    ``{holding}_hand``. Lengths are listed away from the pivot (the planner's rooting).
    """
    from stick_mj.world.kinematics import Rooting

    pivot = f"{holding}_hand"
    if len(agent.chains) != 2 or pivot not in agent.effectors or len(agent.effectors) != 2:
        raise PolicyError(
            f"agent {agent.name}: the neck policy needs a two-arm couple with effector {pivot!r} "
            f"(has chains {[c.name for c in agent.chains]}, effectors {list(agent.effectors)})"
        )
    rooting = Rooting(agent, pivot)
    first, second = rooting.chains
    lengths = [float(x) for x in rooting.lengths]
    return tuple(lengths[first.dofs]), tuple(lengths[second.dofs])


class NeckMLP(nn.Module):
    """The 6-16-16-2 network as a torch module (float64)."""

    def __init__(self, n_inputs: int = 6, activation: str = "relu"):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation {activation!r} is not one of {ACTIVATIONS}")
        self.activation = activation
        self.layers = nn.ModuleList(
            nn.Linear(i, o, dtype=torch.float64) for i, o in layer_sizes(n_inputs)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for m, layer in enumerate(self.layers):
            x = layer(x)
            if m < len(self.layers) - 1:
                x = torch.relu(x) if self.activation == "relu" else nn.functional.leaky_relu(x, LEAKY_SLOPE)
        return x

    def set_flat(self, theta: np.ndarray) -> None:
        """Load a flat parameter vector (layout of :func:`unflatten`)."""
        n_in = self.layers[0].in_features
        with torch.no_grad():
            for layer, (w, b) in zip(self.layers, unflatten(np.asarray(theta, dtype=float), n_in), strict=True):
                layer.weight.copy_(torch.from_numpy(np.ascontiguousarray(w)))
                layer.bias.copy_(torch.from_numpy(np.ascontiguousarray(b)))

    def flat(self) -> np.ndarray:
        """The flat parameter vector."""
        parts = []
        for layer in self.layers:
            parts += [layer.weight.detach().numpy().ravel(), layer.bias.detach().numpy().ravel()]
        return np.concatenate(parts)


@dataclass
class NeckPolicy:
    """One trained network with its metadata; call it to get neck goals."""

    holding: str
    holding_lengths: tuple[float, ...]
    reaching_lengths: tuple[float, ...]
    theta: np.ndarray
    activation: str = "relu"
    seed: int | None = None
    score: float | None = None
    training_args: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.holding not in HOLDING_SIDES:
            raise ValueError(f"holding must be one of {HOLDING_SIDES}, not {self.holding!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, not {self.activation!r}")
        self.theta = np.asarray(self.theta, dtype=float)
        if self.theta.shape != (n_params(self.n_inputs),):
            raise ValueError(f"theta must have shape ({n_params(self.n_inputs)},), not {self.theta.shape}")

    @property
    def n_inputs(self) -> int:
        return len(self.holding_lengths) + len(self.reaching_lengths) + 2

    @property
    def total_length(self) -> float:
        return float(sum(self.holding_lengths) + sum(self.reaching_lengths))

    def module(self) -> NeckMLP:
        net = NeckMLP(self.n_inputs, self.activation)
        net.set_flat(self.theta)
        return net

    def raw(self, pivot: np.ndarray, hand_goal: np.ndarray) -> np.ndarray:
        """The network output (neck goal relative to the pivot, in units of L), ``(..., 2)``."""
        x = encode(self.holding_lengths, self.reaching_lengths, hand_goal, pivot)
        flat_x = x.reshape(1, -1, x.shape[-1])
        return batched_forward(self.theta[None], flat_x, self.activation).reshape(*x.shape[:-1], 2)

    def __call__(self, pivot: np.ndarray, hand_goal: np.ndarray) -> np.ndarray:
        """Neck goal(s) for hand goal(s) ``(..., 2)`` with the pivot ``(2,)`` or ``(..., 2)``."""
        return decode(self.raw(pivot, hand_goal), pivot, self.total_length)

    def check_agent(self, agent: Agent, source: str = "<policy>") -> None:
        """Raise PolicyError unless the agent's arm lengths are the ones this network was trained for."""
        hl, rl = arm_lengths(agent, self.holding)
        same = (len(hl), len(rl)) == (len(self.holding_lengths), len(self.reaching_lengths))  # arms of 2R and 3R
        if not (same and np.allclose(hl, self.holding_lengths) and np.allclose(rl, self.reaching_lengths)):
            raise field_error(
                PolicyError, source, "holding_lengths/reaching_lengths",
                [list(self.holding_lengths), list(self.reaching_lengths)],
                f"trained for other arms than agent {agent.name}'s {[list(hl), list(rl)]}",
            )

    # --- weights I/O ----------------------------------------------------------------------

    def metadata(self) -> dict[str, str]:
        return {
            "format": FORMAT,
            "holding": self.holding,
            "activation": self.activation,
            "holding_lengths": json.dumps(list(self.holding_lengths)),
            "reaching_lengths": json.dumps(list(self.reaching_lengths)),
            "seed": json.dumps(self.seed),
            "score": json.dumps(self.score),
            "training_args": json.dumps(self.training_args, sort_keys=True),
        }

    def save(self, path: str | Path) -> None:
        """Write the weights and metadata as one safetensors file, atomically."""
        from safetensors.torch import save_file

        tensors = {k: v.contiguous() for k, v in self.module().state_dict().items()}
        with atomic_path(path) as tmp:
            save_file(tensors, str(tmp), metadata=self.metadata())

    @classmethod
    def load(cls, path: str | Path, holding: str | None = None) -> NeckPolicy:
        """Read and validate a weights file; ``holding`` (if given) must match the file's side."""
        source = str(path)
        meta, tensors = read_weights(path)
        if meta.get("format") != FORMAT:
            raise field_error(PolicyError, source, "metadata.format", meta.get("format"), f"expected {FORMAT!r}")
        side = meta.get("holding")
        if side not in HOLDING_SIDES:
            raise field_error(PolicyError, source, "metadata.holding", side, f"must be one of {HOLDING_SIDES}")
        if holding is not None and side != holding:
            raise field_error(PolicyError, source, "metadata.holding", side, f"a {holding}-holding network is needed")
        activation = meta.get("activation")
        if activation not in ACTIVATIONS:
            raise field_error(PolicyError, source, "metadata.activation", activation, f"must be one of {ACTIVATIONS}")
        values = {}
        for key in ("holding_lengths", "reaching_lengths", "seed", "score", "training_args"):
            try:
                values[key] = json.loads(meta[key])
            except (KeyError, json.JSONDecodeError):
                raise field_error(
                    PolicyError, source, f"metadata.{key}", meta.get(key), "missing or not JSON"
                ) from None
        for key in ("holding_lengths", "reaching_lengths"):
            v = values[key]
            if not (isinstance(v, list) and 0 < len(v) <= MAX_LINKS):
                raise field_error(PolicyError, source, f"metadata.{key}", v, "must be a list of positive lengths")
            for i, x in enumerate(v):
                check_number(x, PolicyError, source=source, field=f"metadata.{key}[{i}]", bounds=LENGTH_RANGE, unit="m")
        if values["seed"] is not None and (isinstance(values["seed"], bool) or not isinstance(values["seed"], int)):
            raise field_error(PolicyError, source, "metadata.seed", values["seed"], "must be a whole number or null")
        if values["score"] is not None:
            check_number(values["score"], PolicyError, source=source, field="metadata.score", bounds=(-1e300, 1e300))
        n_in = len(values["holding_lengths"]) + len(values["reaching_lengths"]) + 2
        net = NeckMLP(n_in, activation)
        expected = {k: tuple(v.shape) for k, v in net.state_dict().items()}
        got = {k: tuple(v.shape) for k, v in tensors.items()}
        if got != expected:
            raise field_error(PolicyError, source, "tensors", got, f"expected {expected}")
        try:
            net.load_state_dict({k: v.to(torch.float64) for k, v in tensors.items()})
        except RuntimeError as exc:
            raise field_error(PolicyError, source, "tensors", source, str(exc).splitlines()[0]) from None
        theta = net.flat()
        if not np.all(np.isfinite(theta)):
            raise field_error(PolicyError, source, "tensors", "non-finite", "weights must be finite")
        if np.abs(theta).max() > WEIGHT_LIMIT:
            raise field_error(PolicyError, source, "tensors", float(np.abs(theta).max()),
                              f"weights must lie in [{-WEIGHT_LIMIT:g}, {WEIGHT_LIMIT:g}]")
        score = values["score"]
        return cls(
            holding=side,
            holding_lengths=tuple(float(x) for x in values["holding_lengths"]),
            reaching_lengths=tuple(float(x) for x in values["reaching_lengths"]),
            theta=theta,
            activation=activation,
            seed=values["seed"],
            score=None if score is None else float(score),
            training_args=values["training_args"] if isinstance(values["training_args"], dict) else {},
        )


def read_weights(path: str | Path, limit: int = MAX_WEIGHTS_BYTES) -> tuple[dict[str, str], dict[str, torch.Tensor]]:
    """``(metadata, tensors)`` of a safetensors file; a PolicyError naming the file if it is
    missing, not a regular file of at most ``limit`` bytes (stick_mj.infra.io_policy) or unreadable."""
    from safetensors import safe_open

    source = str(path)
    read_input(path, PolicyError, source, limit=limit)  # a regular file of sane size
    try:
        with safe_open(source, framework="pt") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open has no iterator)
    except Exception as exc:  # safetensors raises its own error types for every kind of corruption
        raise field_error(PolicyError, source, "file", source, f"not a readable safetensors file ({exc})") from None
    return meta, tensors


def default_policy(holding: str) -> NeckPolicy:
    """The shipped network for one holding side (``assets/policies/{holding}.safetensors``)."""
    if holding not in HOLDING_SIDES:
        raise field_error(PolicyError, "default_policy", "holding", holding, f"must be one of {HOLDING_SIDES}")
    return NeckPolicy.load(POLICIES_DIR / f"{holding}.safetensors", holding=holding)


NeckGoalSource = Callable[[np.ndarray, np.ndarray, "int | str"], np.ndarray]
"""``(pivot, hand_goal, side) -> neck goal``: the route follower's neck-goal source
(:data:`stick_mj.planning.planner.NeckGoal`). ``side`` is the planner's +1 (free hand to the right of
the pivot: the left hand holds) or -1 (the right hand holds), or a name ``"left"``,
``"right"``, ``"left_hand"``, ``"right_hand"``."""


def holding_side(side: int | str) -> str:
    """``"left"`` or ``"right"`` from a planner side (+1/-1) or a hand or side name."""
    if isinstance(side, str):
        name = side.removesuffix("_hand")
        if name in HOLDING_SIDES:
            return name
    elif side in (1, -1):
        return "left" if side > 0 else "right"
    raise field_error(PolicyError, "neck goal source", "side", side, "must be +1, -1, left or right")


def neck_goal_source(left: NeckPolicy | None = None, right: NeckPolicy | None = None,
                     agent: Agent | None = None) -> NeckGoalSource:
    """A neck-goal source dispatching to the left- or right-holding network (shipped ones by default).

    If ``agent`` is given, both networks are checked against its arm lengths.
    """
    nets = {"left": left or default_policy("left"), "right": right or default_policy("right")}
    for side, net in nets.items():
        if net.holding != side:
            raise field_error(PolicyError, "neck_goal_source", side, net.holding, "network of the wrong side")
        if agent is not None:
            net.check_agent(agent, f"{side} policy")

    def source(pivot: np.ndarray, hand_goal: np.ndarray, side: int | str) -> np.ndarray:
        return nets[holding_side(side)](pivot, hand_goal)

    return source


def fixed_offset_source(offset: tuple[float, float]) -> NeckGoalSource:
    """Baseline: the neck goal at a fixed offset from the pivot, mirrored in x when the right hand holds."""
    dx, dy = offset

    def source(pivot: np.ndarray, hand_goal: np.ndarray, side: int | str) -> np.ndarray:
        off = np.array([dx if holding_side(side) == "left" else -dx, dy])
        return np.broadcast_to(np.asarray(pivot, dtype=float) + off, np.shape(hand_goal)).copy()

    return source


def region(holding: str, total_length: float) -> tuple[np.ndarray, np.ndarray]:
    """The training region of hand goals relative to the pivot, ``(lo, hi)`` in metres ([2020] pairing).

    Left-holding: (-0.1, -0.8) .. (0.8, 0.8) times L; right-holding: (-0.8, -0.8) .. (0.1, 0.8) times L.
    """
    lo, hi = ((-0.1, -0.8), (0.8, 0.8)) if holding == "left" else ((-0.8, -0.8), (0.1, 0.8))
    return np.array(lo) * total_length, np.array(hi) * total_length

