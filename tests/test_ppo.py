"""train.ppo on tiny runs (seconds): outputs, bit-identical resume after Ctrl-C, bad input, and
the saved policy in the suite's runner."""

import csv

import numpy as np
import pytest
import torch
from safetensors import safe_open

import train.ppo as ppo
from stick_mj.exceptions import PolicyError
from tasks import suite
from tasks.learned import LearnedPolicy
from tasks.scripted import run_episode

TINY = ["--num-envs", "2", "--num-steps", "16", "--num-minibatches", "2", "--update-epochs", "2",
        "--total-steps", "96", "--time-limit", "0.3", "--eval-episodes", "1", "--checkpoint-every", "1",
        "--no-progress", "--seed", "3"]


def rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "seconds"} for r in csv.DictReader(f)]


def tensors(path):
    with safe_open(str(path), framework="pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118


def test_resume_after_ctrl_c_continues_bit_for_bit(tmp_path, monkeypatch):
    straight, broken = tmp_path / "straight", tmp_path / "broken"
    assert ppo.main([*TINY, "--out", str(straight)]) == 0
    for name in ("policy.safetensors", "checkpoint.pt", "log.csv", "curve.png"):
        assert (straight / name).is_file(), name
    log = rows(straight / "log.csv")
    assert [int(r["iteration"]) for r in log] == [1, 2, 3] and int(log[-1]["steps"]) == 96
    assert int(log[-1]["episodes"]) > 0  # episodes of 15 steps ended (and restarted) within the run

    calls = {"n": 0}
    step = ppo.Envs.step

    def interrupted(self, actions):
        calls["n"] += 1
        if calls["n"] == 2 * 16 + 5:  # in the third iteration's rollout
            raise KeyboardInterrupt
        return step(self, actions)

    monkeypatch.setattr(ppo.Envs, "step", interrupted)
    assert ppo.main([*TINY, "--out", str(broken)]) == 130
    assert torch.load(broken / "checkpoint.pt", weights_only=True)["iteration"] == 2
    assert not (broken / "policy.safetensors").exists()
    monkeypatch.setattr(ppo.Envs, "step", step)
    assert ppo.main([*TINY, "--out", str(broken), "--resume"]) == 0
    assert rows(broken / "log.csv") == log
    a, b = tensors(straight / "policy.safetensors"), tensors(broken / "policy.safetensors")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_policy_loads_into_the_suite_runner(tmp_path):
    assert ppo.main([*TINY, "--out", str(tmp_path)]) == 0
    policy = LearnedPolicy.load(tmp_path / "policy.safetensors")
    assert (policy.domain, policy.task) == ("chain4", "reach") and 0.0 <= policy.info["success"] <= 1.0
    env = suite.load("chain4", "reach", task_kwargs={"random": 0, "time_limit": 0.2})
    policy.check_env(env)
    finished, steps = run_episode(env, policy)
    assert steps == 10 and not finished
    action = policy(env.reset())
    assert action.dtype == np.float32 and action.shape == (5,) and np.all(np.abs(action) <= 1)
    with pytest.raises(PolicyError, match="metadata.sizes"):
        policy.check_env(suite.load("four_limb", "reach"))


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert ppo.main(["--num-envs", "0", "--out", str(tmp_path)]) == 2
    assert ppo.main(["--domain", "chain4", "--task", "run", "--out", str(tmp_path)]) == 2
    assert ppo.main(["--resume", "--out", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "--num-envs" in err[0] and "'run'" in err[1] and "no checkpoint" in err[2]
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(PolicyError, match="bad.safetensors"):
        LearnedPolicy.load(bad)
    with pytest.raises(PolicyError, match="no such file"):
        LearnedPolicy.load(tmp_path / "missing.safetensors")


def test_shipped_chain4_policy_reaches_held_out_holds():
    """assets/policies/ppo_chain4_reach.safetensors (docs/rl.md): 95 of the 100 held-out episodes,
    18 of the first 20 (10005 and 10008 fail); one flip allowed for another machine's rounding."""
    from stick_mj.policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_chain4_reach.safetensors")
    assert policy.info["success"] >= 0.9 and policy.info["eval_seeds"] == [10_000, 10_099]
    finished = 0
    for seed in range(10_000, 10_020):
        env = suite.load("chain4", "reach", task_kwargs={"random": seed})
        policy.check_env(env)
        finished += run_episode(env, policy)[0]
    assert finished >= 17


def test_docs_example_runs(monkeypatch):
    """The example of docs/rl.md, as written (from the repository root)."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    (block,) = re.findall(r"```python\n(.*?)```", (root / "docs" / "rl.md").read_text(), flags=re.S)
    monkeypatch.chdir(root)
    namespace = {}
    exec(compile(block, "docs/rl.md", "exec"), namespace)  # noqa: S102
    assert namespace["finished"] and 0 < namespace["steps"] < 100


def test_shipped_two_arm_policy_reaches_held_out_holds():
    """assets/policies/ppo_two_arm_reach.safetensors (docs/rl.md): 100 of the 100 held-out episodes."""
    from stick_mj.policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_two_arm_reach.safetensors")
    assert policy.info["success"] >= 0.8 and policy.domain == "two_arm"
    finished = sum(run_episode(suite.load("two_arm", "reach", task_kwargs={"random": seed}), policy)[0]
                   for seed in range(10_000, 10_020))
    assert finished >= 19


def test_shipped_route_policy_reaches_the_first_hold():
    """assets/policies/ppo_two_arm_route.safetensors (docs/rl.md): on the standard route it grabs
    the first hold ('o', at step 811 of held-out seed 10000), then stretches its weld past the
    fall distance (step 888)."""
    from stick_mj.policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_two_arm_route.safetensors")
    assert (policy.domain, policy.task) == ("two_arm", "standard_route")
    env = suite.load("two_arm", "standard_route", task_kwargs={"random": 10_000, "time_limit": 20.0})
    finished, steps = run_episode(env, policy)
    assert not finished and env.task.progress == 1 and 811 <= steps < 1000


def test_shipped_hand_grip_policy_reaches_held_out_holds():
    """assets/policies/ppo_two_arm_reach_hand.safetensors (docs/rl.md): trained under the hand
    grip, whose grips break, 18 of the 100 held-out episodes; of the first 20 it finishes 4
    (10000, 10004, 10017, 10019) where holding still finishes none. At 18 % a machine's rounding
    can flip several episodes (the previous policy finished 5 of 6 on the host it was trained on,
    0 of 6 on this one), so the floor is 2."""
    from stick_mj.policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_two_arm_reach_hand.safetensors")
    assert policy.info["args"]["grip"] == "hand" and policy.info["success"] == pytest.approx(0.18)
    finished = sum(run_episode(suite.load("two_arm", "reach", task_kwargs={"random": seed, "grip": "hand"}), policy)[0]
                   for seed in range(10_000, 10_020))
    assert finished >= 2
