"""Hostile and careless inputs to the newer surfaces: ``eval-policy``, ``view``'s flags,
``experiment --sweep / --resume / --report / --engine ray``, ``climb --controller ppo`` and
``reach``: each is one line on stderr naming the file or flag, exit code 2, no traceback,
nothing created or changed outside the scratch folder, within seconds (as
:mod:`test_hostile` does for the older commands, whose helpers these cases use). Then
signals sent at seeded random times from 0 to 2 s into each command.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import test_hostile
import torch

REPO = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "stick_mj"]
LEFT = str(REPO / "assets" / "policies" / "left.safetensors")
PPO = REPO / "assets" / "policies" / "ppo_chain4_reach.safetensors"


def _suite_policy(path: Path, meta: dict | None = None, tensors: dict | None = None, scale: float = 1.0) -> str:
    """The shipped chain4 reach policy with metadata entries and tensors replaced (``None``: removed)."""
    from safetensors.torch import save_file

    from stick_mj.policy import read_weights

    old_meta, old_tensors = read_weights(PPO, limit=2**26)
    new_meta = {k: v for k, v in (old_meta | {k: v if isinstance(v, str) or v is None else json.dumps(v)
                                             for k, v in (meta or {}).items()}).items() if v is not None}
    new_tensors = {k: (v * scale if k.startswith("actor.") else v) for k, v in old_tensors.items()}
    new_tensors = {k: v.contiguous() for k, v in (new_tensors | (tensors or {})).items() if v is not None}
    save_file(new_tensors, str(path), metadata=new_meta)
    return path.name


def _ppo(d: Path, **kwargs) -> list[str]:
    policy = _suite_policy(d / "p.safetensors", **kwargs)
    return ["climb", "--controller", "ppo", "--route", "short", "--policy", policy]


def _nan_weight() -> dict:
    from stick_mj.policy import read_weights

    w = read_weights(PPO, limit=2**26)[1]["actor.0.weight"].clone()
    w[3, 2] = float("nan")
    return {"actor.0.weight": w}


CASES = [
    # eval-policy and view: every number flag has a range, an ASCII decimal
    ("eval-policy seed -1", lambda d: ["eval-policy", "--seed", "-1"], "--seed"),
    ("eval-policy episodes with an underscore", lambda d: ["eval-policy", "--episodes", "1_0"], "--episodes"),
    ("eval-policy episodes 0", lambda d: ["eval-policy", "--episodes", "0"], "--episodes"),
    ("eval-policy ticks 10^9", lambda d: ["eval-policy", "--ticks", str(10**9)], "--ticks"),
    ("eval-policy goals of another script's digit", lambda d: ["eval-policy", "--goals", "\u0663"], "--goals"),
    ("eval-policy budget 10^12", lambda d: ["eval-policy", "--budget", str(10**12)], "--budget"),
    ("eval-policy offset nan", lambda d: ["eval-policy", "--offset", "nan", "nan"], "--offset"),
    ("eval-policy offset 1e300", lambda d: ["eval-policy", "--offset", "1e300", "0"], "--offset"),
    ("eval-policy weights a FIFO", lambda d: (os.mkfifo(d / "w"), ["eval-policy", "--weights", LEFT, "w"])[1], "FIFO"),
    ("view seed -1", lambda d: ["view", "--seed", "-1"], "--seed"),
    ("view max ticks 0", lambda d: ["view", "--max-ticks", "0"], "--max-ticks"),
    ("view speed nan", lambda d: ["view", "--speed", "nan"], "--speed"),
    ("view speed of a space", lambda d: ["view", "--speed", " 1"], "--speed"),
    # a name flag given empty is an error, not the default
    ("climb controller empty", lambda d: ["climb", "--controller", ""], "--controller"),
    ("view controller empty", lambda d: ["view", "--controller", ""], "--controller"),
    ("view task empty", lambda d: ["view", "--task", ""], "--task"),
    # check's grip limits: the rule of climb and model
    ("check grip force of a weld", lambda d: ["check", "p.json", "--grip-force", "5"], "--grip-force"),
    ("check grip torque of a weld", lambda d: ["check", "p.json", "--grip-torque", "0.5"], "--grip-torque"),
    ("check grip torque of a pin", lambda d: ["check", "p.json", "--grip", "pin", "--grip-torque", "0.5"],
     "--grip-torque"),
    # policy files of climb --controller ppo: sizes, finiteness and metadata shape, before allocating
    ("policy NaN weight", lambda d: _ppo(d, tensors=_nan_weight()), "actor.0.weight"),
    ("policy weights of 1e30", lambda d: _ppo(d, scale=1e30), "tensors.actor"),
    ("policy negative obs_var", lambda d: _ppo(d, tensors={"obs_var": -torch.ones(22, dtype=torch.float64)}),
     "obs_var"),
    ("policy NaN obs_var", lambda d: _ppo(d, tensors={"obs_var": torch.full((22,), float("nan"),
                                                                            dtype=torch.float64)}), "obs_var"),
    ("policy inf in obs_mean", lambda d: _ppo(d, tensors={"obs_mean": torch.tensor([float("inf")] * 22,
                                                                                   dtype=torch.float64)}), "obs_mean"),
    ("policy keys a list of lists", lambda d: _ppo(d, meta={"keys": [["a"], ["b"]]}), "metadata.keys"),
    ("policy keys not a list", lambda d: _ppo(d, meta={"keys": {"a": 1}}), "metadata.keys"),
    ("policy hidden of booleans", lambda d: _ppo(d, meta={"hidden": [True, True]}), "metadata.hidden"),
    ("policy hidden 100000 wide", lambda d: _ppo(d, meta={"hidden": [100_000, 100_000]}), "metadata.hidden"),
    ("policy hidden 5000 layers", lambda d: _ppo(d, meta={"hidden": [64] * 5000}), "metadata.hidden"),
    ("policy hidden not its tensors'", lambda d: _ppo(d, meta={"hidden": [64, 32]}), "tensors"),
    ("policy a huge size", lambda d: _ppo(d, meta={"sizes": [6, 6, 4, 2, 2, 10**12]}), "metadata.sizes"),
    ("policy info nested deeply", lambda d: _ppo(d, meta={"info": "[" * 100_000 + "]" * 100_000}), "metadata.info"),
    ("policy info nested 40 deep", lambda d: _ppo(d, meta={"info": "[" * 40 + "]" * 40}), "metadata.info"),
    ("policy info a list", lambda d: _ppo(d, meta={"info": [1]}), "metadata.info"),
    ("policy domain missing", lambda d: _ppo(d, meta={"domain": None}), "metadata.domain"),
    ("policy a tensor missing", lambda d: _ppo(d, tensors={"obs_var": None}), "tensors"),
    ("policy a tensor of integers", lambda d: _ppo(d, tensors={"obs_var": torch.ones(22, dtype=torch.int64)}),
     "obs_var"),
]


@pytest.mark.parametrize("setup, word", [pytest.param(s, w, id=n) for n, s, w in CASES])
def test_hostile_input_is_one_line_exit_2(setup, word, tmp_path, monkeypatch, capsys):
    test_hostile.test_hostile_input_is_one_line_exit_2(setup, word, tmp_path, monkeypatch, capsys)


def test_eval_policy_evaluates_the_weights_it_is_given(tmp_path):
    """``--weights`` (nargs="+", a list) was passed to ``Path`` whole: a TypeError every time."""
    out = subprocess.run([*CLI, "eval-policy", "--weights", LEFT, "--episodes", "2", "--ticks", "5"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("left-holding network") and "trained policy" in out.stdout
    assert list(tmp_path.iterdir()) == []


def test_a_policy_file_gets_ordinary_permissions(tmp_path):
    """safetensors replaces the temporary file it is given: the output was 0600, not 0666 & ~umask."""
    from stick_mj.policy import default_policy
    from tasks.learned import LearnedPolicy

    umask = os.umask(0o022)
    try:
        default_policy("left").save(tmp_path / "n.safetensors")
        LearnedPolicy.load(PPO).save(tmp_path / "s.safetensors")
    finally:
        os.umask(umask)
    for name in ("n.safetensors", "s.safetensors"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644


def test_a_policy_file_loads_as_saved(tmp_path):
    from tasks.learned import LearnedPolicy

    policy = LearnedPolicy.load(PPO)
    policy.save(tmp_path / "p.safetensors")
    again = LearnedPolicy.load(tmp_path / "p.safetensors")
    assert (again.keys, again.sizes, again.hidden, again.info) == (policy.keys, policy.sizes, policy.hidden,
                                                                    policy.info)
    z = np.linspace(-1, 1, sum(policy.sizes))
    with torch.no_grad():
        x = torch.as_tensor(z, dtype=torch.float32)
        assert torch.equal(again.actor(x), policy.actor(x))
