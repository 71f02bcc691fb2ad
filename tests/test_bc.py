"""train.bc on tiny runs: outputs, the scripted climber's labels, determinism and bad input."""

import csv

import numpy as np
import pytest
import torch
from safetensors import safe_open

import train.bc as bc
from tasks import benchmark
from tasks.learned import LearnedPolicy
from tasks.scripted import scripted_policy

TINY = ["--episodes", "2", "--rounds", "1", "--round-episodes", "1", "--time-limit", "0.3", "--epochs", "2",
        "--eval-episodes", "1", "--hidden", "16", "--actions", "relative", "--seed", "5"]


def test_a_tiny_run_writes_its_policy_and_log_and_repeats_bit_for_bit(tmp_path):
    for name in ("a", "b"):
        assert bc.main([*TINY, "--out", str(tmp_path / name)]) == 0
    with open(tmp_path / "a" / "log.csv") as f:
        log = list(csv.DictReader(f))
    # two scripted episodes of 15 steps, then one of the learned policy (15 steps unless it falls)
    assert [r["collected_by"] for r in log] == ["scripted", "learned"] and int(log[0]["pairs"]) == 30
    assert 30 < int(log[1]["pairs"]) <= 45
    policy = LearnedPolicy.load(tmp_path / "a" / "policy.safetensors")
    assert (policy.domain, policy.task, policy.info["args"]["actions"]) == ("four_limb", "reach", "relative")
    assert policy.info["trainer"] == "train.bc" and 0.0 <= policy.info["success"] <= 1.0
    tensors = []
    for name in ("a", "b"):
        with safe_open(str(tmp_path / name / "policy.safetensors"), framework="pt") as f:
            tensors.append({k: f.get_tensor(k) for k in f.keys()})  # noqa: SIM118
    assert tensors[0].keys() == tensors[1].keys() and all(torch.equal(tensors[0][k], tensors[1][k]) for k in tensors[0])


def test_round_zero_records_the_scripted_climbers_actions():
    """Without noise the recorded labels are the scripted climber's own actions on its own states."""
    args = bc.Args(episodes=1, time_limit=0.2, noise=0.0, actions="relative")
    x, a, _ = bc.collect(args, 0, None, None, 1)
    env = benchmark.load("four_limb", "reach", split="train", random=np.random.RandomState([1, bc.LEVEL_STREAM, 0]),
                         actions="relative", time_limit=0.2)
    expert = scripted_policy(env, seed=0)
    time_step, actions = env.reset(), []
    while not time_step.last():
        actions.append(expert(time_step))
        time_step = env.step(actions[-1])
    assert x.shape[0] == a.shape[0] == len(actions) == 10
    np.testing.assert_array_equal(a, np.array(actions, dtype=float))


@pytest.mark.parametrize(("flags", "message"), [
    (["--noise", "-0.1"], "--noise: '-0.1'"),
    (["--domain", "two_arm", "--task", "run"], "--task: 'run': must be one of"),
    (["--episodes", "0"], "--episodes: '0'"),
    (["--out", "{tmp}/full"], "is not empty"),
    (["--out", "/dev/null"], "not a folder"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, flags, message):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("a run's")
    flags = [f.format(tmp=tmp_path) for f in flags]
    out = [] if "--out" in flags else ["--out", str(tmp_path / "new")]
    assert bc.main([*flags, *out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "new").exists()


def test_shipped_four_limb_reach_policy_on_its_test_levels():
    """assets/policies/bc_four_limb_reach_relative.safetensors (docs/rl.md): cloned from the stance
    climber on 300 train levels (round 0 only), 99 of the 100 test levels; of k = 0..9 it finishes
    all 10 (one miss allowed for another machine's rounding)."""
    from stick_mj.planning.neck_policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "bc_four_limb_reach_relative.safetensors")
    args = policy.info["args"]
    assert (policy.domain, policy.task, args["actions"], args["rounds"]) == ("four_limb", "reach", "relative", 0)
    assert policy.info["trainer"] == "train.bc" and policy.info["success"] == pytest.approx(0.99)
    rows = benchmark.score(lambda env: policy, "four_limb", "reach", episodes=10, actions="relative")
    assert sum(r["finished"] for r in rows) >= 9
