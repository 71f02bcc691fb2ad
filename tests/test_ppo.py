"""train.ppo on tiny runs (seconds): outputs, bit-identical resume after Ctrl-C, bad input, and
the saved policy in the suite's runner."""

import csv

import numpy as np
import pytest
import torch
from safetensors import safe_open

import train.ppo as ppo
import train.ppo_outputs as ppo_outputs
from stick_mj.infra.exceptions import PolicyError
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
    from stick_mj.planning.neck_policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_chain4_reach.safetensors")
    assert policy.info["success"] >= 0.9 and policy.info["eval_seeds"] == [10_000, 10_099]
    finished = 0
    for seed in range(10_000, 10_020):
        env = suite.load("chain4", "reach", task_kwargs={"random": seed})
        policy.check_env(env)
        finished += run_episode(env, policy)[0]
    assert finished >= 17


def test_docs_examples_run(monkeypatch):
    """The examples of docs/rl.md, as written (from the repository root)."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    blocks = re.findall(r"```python\n(.*?)```", (root / "docs" / "rl.md").read_text(), flags=re.S)
    # the examples, not the measurements of run folders that are not shipped
    gym, policy = (next(b for b in blocks if name in b) for name in ("gym.make", "LearnedPolicy.load(\"assets"))
    monkeypatch.chdir(root)
    namespace = {}
    exec(compile(gym, "docs/rl.md", "exec"), namespace)  # noqa: S102
    assert namespace["env"].spec.max_episode_steps == 500
    exec(compile(policy, "docs/rl.md", "exec"), namespace)  # noqa: S102
    assert namespace["finished"] and 0 < namespace["steps"] < 100


def test_shipped_two_arm_policy_reaches_held_out_holds():
    """assets/policies/ppo_two_arm_reach.safetensors (docs/rl.md): 100 of the 100 held-out episodes."""
    from stick_mj.planning.neck_policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_two_arm_reach.safetensors")
    assert policy.info["success"] >= 0.8 and policy.domain == "two_arm"
    finished = sum(run_episode(suite.load("two_arm", "reach", task_kwargs={"random": seed}), policy)[0]
                   for seed in range(10_000, 10_020))
    assert finished >= 19


def test_shipped_route_policy_reaches_the_first_hold():
    """assets/policies/ppo_two_arm_route.safetensors (docs/rl.md): on the standard route it grabs
    the first hold ('o', at step 811 of held-out seed 10000), then stretches its weld past the
    fall distance (step 888)."""
    from stick_mj.planning.neck_policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_two_arm_route.safetensors")
    assert (policy.domain, policy.task) == ("two_arm", "standard_route")
    env = suite.load("two_arm", "standard_route", task_kwargs={"random": 10_000, "time_limit": 20.0})
    finished, steps = run_episode(env, policy)
    assert not finished and env.task.progress == 1 and 811 <= steps < 1000


@pytest.mark.xfail(strict=True, reason="since 211a44d's leaky breaking rule its grips break within 6-14 steps on "
                                       "all of the first 20 held-out seeds (0 finished; docs/rl.md)")
def test_shipped_hand_grip_policy_reaches_held_out_holds():
    """assets/policies/ppo_two_arm_reach_hand.safetensors (docs/rl.md): trained under the hand
    grip, whose grips break, 18 of the 100 held-out episodes; of the first 20 it finishes 4
    (10000, 10004, 10017, 10019) where holding still finishes none. At 18 % a machine's rounding
    can flip several episodes (the previous policy finished 5 of 6 on the host it was trained on,
    0 of 6 on this one), so the floor is 2."""
    from stick_mj.planning.neck_policy import POLICIES_DIR

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_two_arm_reach_hand.safetensors")
    assert policy.info["args"]["grip"] == "hand" and policy.info["success"] == pytest.approx(0.18)
    finished = sum(run_episode(suite.load("two_arm", "reach", task_kwargs={"random": seed, "grip": "hand"}), policy)[0]
                   for seed in range(10_000, 10_020))
    assert finished >= 2


# --- the input policy (issue 30 item 5): one line, exit 2, before any work -------------------

HOSTILE = [
    (["--seed", "-1"], "--seed: '-1': must be a whole number from 0 to 4294967295"),
    (["--seed", "1099511627776"], "--seed: '1099511627776'"),
    (["--seed", "1_0"], "--seed: '1_0'"),
    (["--eval-seed", "-5"], "--eval-seed: '-5'"),
    (["--eval-seed", "4294967295", "--eval-episodes", "2"], "passes the largest seed"),
    (["--init-log-std", "nan"], "--init-log-std: 'nan': must be a number in [-10, 2]"),
    (["--init-log-std", "1e308"], "--init-log-std: '1e308'"),
    (["--learning-rate", "inf"], "--learning-rate: 'inf': must be a number in (0, 1]"),
    (["--gamma", "1"], "--gamma: '1': must be a number in (0, 1)"),
    (["--num-envs", "0"], "--num-envs: '0'"),
    (["--num-envs", "1024", "--num-steps", "2048"], "makes a batch of 2097152 steps"),
    (["--grip", "glue"], "--grip: 'glue': must be one of"),
    (["--reward", "dense"], "--reward: 'dense': must be one of"),
    (["--shaping", "0.3"], "needs --reward finish"),
    (["--load-penalty", "-1"], "--load-penalty: '-1'"),
    (["--load-penalty", "0.1"], "needs a limited grip"),
    (["--domain", "chain4", "--task", "run"], "--task: 'run': must be one of"),
    (["--env-id", "stick_mj/chain4-run-v0"], "--env-id='stick_mj/chain4-run-v0': names no task"),
    (["--env-id", "stick_mj/chain4-reach-v0", "--domain", "two_arm"], "contradicts --env-id"),
    (["--out", "/dev/null"], "is a character device, not a folder"),
    (["--out", "{tmp}/a/b/c"], "does not exist (create it first)"),
    (["--out", "{tmp}/file"], "is a regular file, not a folder"),
    (["--out", "{tmp}/full"], "is not empty (a run folder holds one run"),
    (["--resume", "--out", "{tmp}/none"], "no checkpoint to resume from"),
]


@pytest.mark.parametrize(("flags", "message"), HOSTILE, ids=[" ".join(f) for f, _ in HOSTILE])
def test_hostile_flags_are_one_line_and_exit_2_before_any_work(tmp_path, capsys, monkeypatch, flags, message):
    def no_envs(*_):
        raise AssertionError("environments built")

    monkeypatch.setattr(ppo, "Envs", no_envs)
    (tmp_path / "file").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("an earlier run's")
    flags = [f.format(tmp=tmp_path) for f in flags]
    out = [] if "--out" in flags else ["--out", str(tmp_path / "new")]
    assert ppo.main([*flags, *out, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("python -m train.ppo: error: " if "argument" in err
                                                   else "train.ppo: error: ") and message in err, err
    assert not (tmp_path / "new").exists() and not (tmp_path / "a").exists()


def test_library_call_checks_ranges_as_the_command_line(tmp_path):
    with pytest.raises(PolicyError, match="--init-log-std=nan: must be a number in"):
        ppo.train(ppo.Args(init_log_std=float("nan"), out=tmp_path / "x"))
    with pytest.raises(PolicyError, match="--hidden='64': must be a whole number"):
        ppo.train(ppo.Args(hidden="64", out=tmp_path / "x"))
    assert not (tmp_path / "x").exists()


def _tampered(path, **changes):
    state = torch.load(path, weights_only=True)
    for key, value in changes.items():
        if value is None:
            del state[key]
        else:
            state[key] = value
    torch.save(state, path)


def test_resume_refuses_a_tampered_checkpoint(tmp_path, capsys):
    run = tmp_path / "run"
    assert ppo.main([*TINY, "--out", str(run)]) == 0
    good = (run / "checkpoint.pt").read_bytes()
    saved = torch.load(run / "checkpoint.pt", weights_only=True)
    cases = [({"args": None}, "keys=['args']: missing or unknown"),
             ({"args": {**saved["args"], "hidden": "abc"}}, "args.hidden='abc': must be a whole number"),
             ({"args": {k: v for k, v in saved["args"].items() if k != "gamma"}}, "args=['gamma']: do not match"),
             ({"args": [1, 2]}, "args='list': must be a dictionary"),
             ({"args": {**saved["args"], "seed": -3}}, "args.seed=-3: must be a whole number from 0"),
             ({"obs_mean": torch.zeros(3, dtype=torch.float64)}, "does not fit this run"),
             ({"agent": {"x": torch.zeros(1)}}, "does not fit this run"),
             ({"format": "other"}, "expected 'stick_mj.ppo_checkpoint/2'")]
    for changes, message in cases:
        (run / "checkpoint.pt").write_bytes(good)
        _tampered(run / "checkpoint.pt", **changes)
        assert ppo.main([*TINY, "--out", str(run), "--resume"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, (changes.keys(), err)
    (run / "checkpoint.pt").write_bytes(b"\x00garbage")
    assert ppo.main([*TINY, "--out", str(run), "--resume"]) == 2
    assert "unreadable checkpoint" in capsys.readouterr().err


def test_divergence_is_one_line_and_keeps_the_last_checkpoint(tmp_path, capsys, monkeypatch):
    step = torch.optim.Adam.step
    calls = {"n": 0}

    def poisoned(self, *a, **k):
        calls["n"] += 1
        out = step(self, *a, **k)
        if calls["n"] == 2 * 2 + 1:  # in the second iteration's update
            with torch.no_grad():
                self.param_groups[0]["params"][0].fill_(float("nan"))
        return out

    monkeypatch.setattr(torch.optim.Adam, "step", poisoned)
    assert ppo.main([*TINY, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "training diverged in iteration 2" in err
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["iteration"] == 1
    assert not (tmp_path / "policy.safetensors").exists()


# --- the tools RL users expect ---------------------------------------------------------------

def test_env_id_tensorboard_and_a_resumed_log(tmp_path, monkeypatch):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    def scalars(folder):
        events = EventAccumulator(str(folder))
        events.Reload()
        return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}

    straight, broken = tmp_path / "straight", tmp_path / "broken"
    flags = [*TINY, "--env-id", "stick_mj/two_arm-reach-v0"]
    assert ppo.main([*flags, "--out", str(straight)]) == 0
    assert LearnedPolicy.load(straight / "policy.safetensors").domain == "two_arm"
    logged = scalars(straight)
    for tag in ("charts/episodic_return", "charts/episodic_length", "charts/SPS", "charts/learning_rate",
                "losses/value_loss", "losses/policy_loss", "losses/entropy", "losses/old_approx_kl",
                "losses/approx_kl", "losses/clipfrac", "losses/explained_variance"):
        assert tag in logged, tag
    assert [s for s, _ in logged["losses/value_loss"]] == [32, 64, 96]
    assert all(0 < v for _, v in logged["charts/SPS"])

    calls = {"n": 0}
    step = ppo.Envs.step

    def interrupted(self, actions):
        calls["n"] += 1
        if calls["n"] == 2 * 16 + 5:
            raise KeyboardInterrupt
        return step(self, actions)

    monkeypatch.setattr(ppo.Envs, "step", interrupted)
    assert ppo.main([*flags, "--out", str(broken), "--checkpoint-every", "2"]) == 130
    monkeypatch.setattr(ppo.Envs, "step", step)
    assert ppo.main([*flags, "--out", str(broken), "--resume"]) == 0
    resumed = scalars(broken)
    # the events of the run after its checkpoint are purged: each step once, the same values
    for tag in ("losses/value_loss", "charts/episodic_return", "charts/episodic_length"):
        assert resumed[tag] == logged[tag], tag


def test_a_second_run_into_a_run_folder_is_refused(tmp_path, capsys):
    assert ppo.main([*TINY, "--out", str(tmp_path / "run")]) == 0
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "run").iterdir()}
    assert ppo.main([*TINY, "--out", str(tmp_path / "run")]) == 2
    assert "is not empty" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "run").iterdir()} == before


@pytest.mark.slow
def test_capture_video_records_the_first_envs_scheduled_episodes(tmp_path):
    from stick_mj.visual.video import expected_frames, frame_count

    assert ppo.main([*TINY, "--out", str(tmp_path), "--capture-video"]) == 0
    videos = sorted(p.name for p in (tmp_path / "videos").iterdir())
    # 48 steps of env 0 in 15-step episodes: episodes 0, 1, 2 end; 0 and 1 are on the schedule
    assert videos == ["episode-0.mp4", "episode-1.mp4"]
    assert frame_count(tmp_path / "videos" / "episode-0.mp4") == expected_frames(0.3, 30)
    assert [ppo_outputs.video_episode(k) for k in range(10)] == [k in (0, 1, 8) for k in range(10)]
    assert ppo_outputs.video_episode(2000) and not ppo_outputs.video_episode(1001)


def _start(tmp_path, *flags):
    import os
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    environ = dict(os.environ, PYTHONPATH=root)
    return subprocess.Popen([sys.executable, "-m", "train.ppo", *flags], cwd=tmp_path, env=environ,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_sigterm_checkpoints_the_last_iteration_and_resume_goes_on(tmp_path):
    import signal
    import time

    run = tmp_path / "run"
    long = [*TINY[:TINY.index("--total-steps")], "--total-steps", "1000000", *TINY[TINY.index("--total-steps") + 2:]]
    proc = _start(tmp_path, *long, "--out", str(run))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (run / "log.csv").exists():
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "Traceback" not in err, err
    assert "interrupted: checkpoint at iteration" in err
    done = torch.load(run / "checkpoint.pt", weights_only=True)["iteration"]
    assert done >= 1 and len(rows(run / "log.csv")) == done and not (run / "policy.safetensors").exists()
    assert ppo.main([*long, "--out", str(run), "--resume", "--total-steps", str(32 * (done + 1))]) == 0
    assert len(rows(run / "log.csv")) == done + 1


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.15, 0.6, 1.5])
def test_a_signal_at_any_time_is_its_exit_code_and_no_traceback(tmp_path, delay):
    import signal
    import time

    proc = _start(tmp_path, *TINY, "--total-steps", "1000000", "--out", str(tmp_path / "run"))
    time.sleep(delay)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    # -15: the signal came while the interpreter started, before any of the script ran (a shell
    # shows 143 for both); either way nothing was written but a checkpoint
    assert proc.returncode in (143, -signal.SIGTERM) and "Traceback" not in err, err
    if (tmp_path / "run").exists():
        assert {p.name for p in (tmp_path / "run").iterdir()} <= {"checkpoint.pt", "log.csv", "curve.png"} | {
            p.name for p in (tmp_path / "run").glob("events.out.tfevents.*")}


def test_benchmark_training_scores_on_the_test_split(tmp_path, capsys):
    assert ppo.main([*TINY, "--benchmark", "--domain", "two_arm", "--physics", "random", "--levels", "5",
                     "--eval-episodes", "2", "--out", str(tmp_path / "run")]) == 0
    policy = LearnedPolicy.load(tmp_path / "run" / "policy.safetensors")
    args = policy.info["args"]
    assert args["grip"] == "hand" and args["benchmark"] and args["levels"] == 5
    assert policy.info["eval_levels"] == [2**31, 2**31 + 1]
    assert ppo.main([*TINY, "--levels", "5", "--out", str(tmp_path / "x")]) == 2
    assert "--levels=5: needs --benchmark" in capsys.readouterr().err
    assert ppo.main([*TINY, "--benchmark", "--task", "standard_route", "--out", str(tmp_path / "x")]) == 2
    assert "is not a benchmark task" in capsys.readouterr().err


def test_env_id_of_the_benchmark(tmp_path, capsys):
    assert ppo.main([*TINY, "--env-id", "stick_mj/chain4-holds5-train-v0", "--eval-episodes", "1",
                     "--out", str(tmp_path / "run")]) == 0
    args = LearnedPolicy.load(tmp_path / "run" / "policy.safetensors").info["args"]
    assert (args["domain"], args["task"], args["benchmark"], args["grip"]) == ("chain4", "holds5", True, "hand")
    assert ppo.main([*TINY, "--env-id", "stick_mj/chain4-holds5-test-v0", "--out", str(tmp_path / "x")]) == 2
    assert "is a test split" in capsys.readouterr().err


def test_relative_actions_need_the_benchmark(tmp_path, capsys):
    assert ppo.main([*TINY, "--actions", "relative", "--out", str(tmp_path / "x")]) == 2
    assert "--actions='relative': needs --benchmark" in capsys.readouterr().err


def test_shipped_benchmark_policy_on_its_test_levels():
    """assets/policies/ppo_bench_two_arm_reach_relative.safetensors (docs/rl.md): trained on the
    benchmark's train split under the hand grip with relative actions (2,000,896 steps), 11 of
    the 100 test levels (k = 6, 12, 36, 38, 46, 69, 72, 74, 80, 83, 97); of k = 0..19 it finishes
    6 and 12; one flip allowed for another machine's rounding. (After 298a4b3 changed the scene's
    root hinge it scores 6 of the 100; the floor holds.)"""
    from stick_mj.planning.neck_policy import POLICIES_DIR
    from tasks import benchmark

    policy = LearnedPolicy.load(POLICIES_DIR / "ppo_bench_two_arm_reach_relative.safetensors")
    args = policy.info["args"]
    assert (args["benchmark"], args["grip"], args["actions"]) == (True, "hand", "relative")
    assert policy.info["success"] == pytest.approx(0.11) and policy.info["eval_levels"] == [2**31, 2**31 + 99]
    rows = benchmark.score(lambda env: policy, "two_arm", "reach", episodes=20, actions="relative")
    assert sum(r["finished"] for r in rows) >= 1


def test_init_policy_starts_the_actor_and_the_statistics_from_the_file(tmp_path, capsys):
    assert ppo.main([*TINY, "--out", str(tmp_path / "first")]) == 0
    source = tmp_path / "first" / "policy.safetensors"
    start = LearnedPolicy.load(source)
    # a learning rate of 1e-12: the weights stay the file's (to 1e-9), the statistics mostly the file's
    assert ppo.main([*TINY, "--seed", "4", "--learning-rate", "1e-12", "--init-policy", str(source),
                     "--out", str(tmp_path / "warm")]) == 0
    assert ppo.main([*TINY, "--seed", "4", "--learning-rate", "1e-12", "--out", str(tmp_path / "cold")]) == 0
    warm, cold = (LearnedPolicy.load(tmp_path / name / "policy.safetensors") for name in ("warm", "cold"))
    a, w, c = (p.actor.state_dict() for p in (start, warm, cold))
    assert all(torch.allclose(a[k], w[k], atol=1e-9) for k in a)
    assert not all(torch.allclose(a[k], c[k], atol=1e-3) for k in a)
    shift = np.abs(warm.obs_mean - start.obs_mean) / np.sqrt(start.obs_var + 1e-8)
    assert shift.max() < 0.2 and warm.info["args"]["init_policy"] == str(source)
    for flags, message in (([], "no such file"), (["--domain", "two_arm"], "metadata.task"),
                           (["--hidden", "8"], "metadata.hidden")):
        init = str(tmp_path / "none.safetensors") if not flags else str(source)
        assert ppo.main([*TINY, *flags, "--init-policy", init, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "x").exists()  # refused before the run folder is made
