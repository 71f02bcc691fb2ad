"""Neck-policy episodes and the CEM training script: determinism, resume, Ctrl-C, outputs, errors."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from stick_mj.analysis.neck_episodes import EpisodeConfig, NeckEvaluator
from stick_mj.planning.neck_policy import NeckPolicy, n_params, region
from stick_mj.world.agents import two_arm
from train.cem_neck import Args, train

ROOT = Path(__file__).resolve().parent.parent
TINY = dict(generations=4, batch_size=6, episodes=3, ticks=15, samples=300, validation_episodes=8, workers=1,
            checkpoint_every=2, progress=False)


def _evaluator(holding="left", **config) -> NeckEvaluator:
    return NeckEvaluator(two_arm(), holding, "relu", EpisodeConfig(**config))


@pytest.mark.parametrize("holding", ["left", "right"])
def test_episodes_sample_the_side_region_and_elbow_ranges(holding):
    ev = _evaluator(holding)
    goals, q0 = ev.sample(500, np.random.default_rng(0))
    lo, hi = region(holding, 0.8)
    assert np.all((goals >= lo) & (goals <= hi))
    assert (goals[:, 0].mean() > 0) == (holding == "left")
    r = ev.rooting
    assert np.all(q0[:, r.first_joint] == 0) and not r.violations(q0).any()
    assert q0[:, ~r.first_joint].std() > 0.5


def test_a_reachable_pair_of_goals_is_reached_and_paid():
    ev = _evaluator(samples=5000)
    r = ev.rooting
    q_true = np.array([[-1.2, 1.5, 0.3, 1.0], [-0.3, 2.0, -1.0, 0.8]])
    neck = r.point(q_true, np.zeros(2), r.vertex_of["neck"]).astype(float)
    hand = r.point(q_true, np.zeros(2), r.vertex_of["right_hand"]).astype(float)
    out = ev.rollout(neck, hand, np.zeros((2, 4)) + [0, 1.0, 0, 1.0], np.random.default_rng(0))
    assert out.reached.all() and np.all(out.hand_distance < 0.01) and np.all(out.neck_distance < 0.01)
    # the bonuses are paid exactly when the distances are within slack
    no_terms = _evaluator(samples=5000, neck_weight=0, hand_weight=0, com_y_weight=0, com_x_weight=0)
    far = no_terms.rollout(neck + [0, 5.0], hand, np.zeros((2, 4)) + [0, 1.0, 0, 1.0], np.random.default_rng(0))
    np.testing.assert_array_equal(far.reward, 1000.0 * (far.hand_distance < 0.01))


def test_the_blocked_reward_equals_the_tick_by_tick_reward():
    """The planner kernel's rollout evaluates its reward terms a block of ticks at a time: the
    same numbers, to the bit, as a reward summed tick by tick (the original's loop), whatever the block."""
    from stick_mj.planning.planner import Planner

    ev = _evaluator(ticks=47, samples=2000, kernel="planner")
    hand, q0 = ev.sample(6, np.random.default_rng(1))
    neck = 0.5 * hand + [0.0, 0.1]
    c = ev.config
    r = ev.rooting
    rows = np.stack([r.P[r.vertex_of["neck"]], r.P[r.vertex_of["right_hand"]], r.com_weights]).astype(r.dtype)
    planner = Planner(ev.rooting, ev.controller, batch=6)
    planner.set_state(q0, np.zeros((6, 2)), ev.side)
    planner.set_task([(ev.neck, neck), (ev.hand, hand)])
    planner.replan(np.random.default_rng(2))
    reward, first = np.zeros(6), np.full(6, -1)
    for t in range(c.ticks):
        q = planner.step()
        n = ev.rooting.point(q, np.zeros(2), ev.rooting.vertex_of["neck"])
        h = ev.rooting.point(q, np.zeros(2), ev.rooting.vertex_of["right_hand"])
        _, _, X, Y = ev.rooting.row_fk(q, rows)
        np.testing.assert_allclose(np.stack([X[:, 0], Y[:, 0]], axis=1), n, atol=1e-6)
        np.testing.assert_allclose(np.stack([X[:, 1], Y[:, 1]], axis=1), h, atol=1e-6)
        dn = np.hypot(X[:, 0] - neck[:, 0], Y[:, 0] - neck[:, 1])
        dh = np.hypot(X[:, 1] - hand[:, 0], Y[:, 1] - hand[:, 1])
        reward -= (c.neck_weight * dn + c.hand_weight * dh + c.com_y_weight * Y[:, 2]
                   + c.com_x_weight * np.abs(X[:, 2] - 0.5 * hand[:, 0]))
        first[(first < 0) & (dh < c.slack)] = t + 1
    reward += c.neck_bonus * (dn < c.slack) + c.hand_bonus * (dh < c.slack)
    assert c.block // 6 >= c.ticks  # the default: the whole episode in one block
    for block in (c.block, 6 * 5, 6):  # one block, blocks of 5 ticks (the last one short), tick by tick
        blocked = NeckEvaluator(ev.agent, ev.holding, ev.activation, replace(c, block=block))
        out = blocked.rollout(neck, hand, q0, np.random.default_rng(2))
        np.testing.assert_array_equal(out.reward, reward)
        np.testing.assert_array_equal(out.first_reach, first)
        np.testing.assert_array_equal(out.hand_distance, dh)
    assert (first > 0).sum() >= 2 and (first < 0).any()  # some reach (at different ticks), some do not


def _planner_and_native_episodes(holding: str, activation: str, *, ticks: int):
    """The same 240 seeded episodes (12 networks x 20 goals) run by the numpy planner and by the
    C kernels: their two rollouts."""
    evs = {k: NeckEvaluator(two_arm(), holding, activation, EpisodeConfig(ticks=ticks, samples=4000, kernel=k))
           for k in ("planner", "native")}
    thetas = np.random.default_rng(7).normal(size=(12, n_params(6)))
    goals, q0 = evs["native"].sample(20, np.random.default_rng(8))
    necks = evs["native"].neck_goals(thetas, goals).reshape(-1, 2)
    hands, starts = np.tile(goals, (12, 1)), np.tile(q0, (12, 1))
    out = {k: ev.rollout(necks, hands, starts, np.random.default_rng(9)) for k, ev in evs.items()}
    return out["planner"], out["native"]


@pytest.mark.parametrize("holding, activation", [("left", "leaky_relu"), ("right", "relu")])
def test_the_native_episodes_follow_the_planner(holding, activation):
    """The C kernels (NPRS's ranking, the ticks and the reward) against the numpy planner they
    re-implement, on the same episodes: the same tick of reach in nearly every episode, the
    rewards and final distances equal to float32 rounding in most. The others drift apart over
    the ticks as float32 rounding does: the planner in float64 differs from the planner in
    float32 in more episodes than the kernels do (here 8 and 2 final hand distances by over
    1 mm; docs/policy.md, Speed)."""
    a, b = _planner_and_native_episodes(holding, activation, ticks=120)
    assert (np.abs(a.reward - b.reward) <= 1e-4 * np.abs(a.reward)).mean() >= 0.95
    assert (np.abs(a.hand_distance - b.hand_distance) <= 1e-5).mean() >= 0.9
    assert (np.abs(a.hand_distance - b.hand_distance) <= 1e-3).mean() >= 0.97
    assert (a.first_reach == b.first_reach).mean() >= 0.97
    assert a.reached.sum() >= 10 and abs(int(a.reached.sum()) - int(b.reached.sum())) <= 3


@pytest.mark.parametrize("holding, activation", [("left", "leaky_relu"), ("right", "relu")])
def test_the_native_episodes_equal_the_planner_s_to_float32_rounding_before_they_drift(holding, activation):
    """Over an episode's first 10 ticks (before float32 rounding compounds into different
    trajectories), every episode of the C kernels has the numpy planner's reward and final hand
    distance to a few float32 roundings (measured: 6e-9 relative, 6e-8 m; the bound is 1e-6), and
    the same tick of reach: a change of either implementation's maths shows here."""
    a, b = _planner_and_native_episodes(holding, activation, ticks=10)
    np.testing.assert_allclose(b.reward, a.reward, rtol=1e-6)
    np.testing.assert_allclose(b.hand_distance, a.hand_distance, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(b.first_reach, a.first_reach)


def test_the_native_ranking_is_the_argmin_of_the_sampling_cost():
    """stick_rank_shared against the same cost in float64: the least cost to rounding, the
    first of equal costs (numpy's argmin), and samples after the last whole group of 8."""
    from stick_mj.planning.planner_kernels import rank_shared

    rng = np.random.default_rng(4)
    for n_samples, T in ((1003, 1), (64, 2)):
        X, Y = rng.normal(size=(n_samples, T)), rng.normal(size=(n_samples, T))
        wcx, wcy = rng.normal(size=n_samples), rng.normal(size=n_samples)
        goals, cb = rng.normal(size=(50, T, 2)), rng.normal(size=50)
        best = rank_shared(X, Y, wcx=wcx, wcy=wcy, goals=goals, cb=cb, w_end=10.0)
        f = [np.float32(v).astype(float) for v in (X, Y, wcx, wcy, goals, cb)]
        cost = (np.abs(f[2][None] + f[5][:, None]) + f[3][None]
                + 10.0 * np.hypot(f[0][None] - f[4][:, None, :, 0], f[1][None] - f[4][:, None, :, 1]).sum(axis=2))
        chosen = cost[np.arange(50), best]
        np.testing.assert_allclose(chosen, cost.min(axis=1), rtol=1e-6, atol=1e-6)
        assert (best == cost.argmin(axis=1)).mean() >= 0.9
    # a tie: every sample the same but two better ones, the first of them wins; one in the tail
    X = np.ones((21, 1))
    X[[9, 13], 0] = 0.5
    zeros = np.zeros(21)
    pick = rank_shared(X, np.zeros((21, 1)), wcx=zeros, wcy=zeros, goals=np.zeros((1, 1, 2)), cb=np.zeros(1),
                       w_end=1.0)
    assert pick.tolist() == [9]
    X[20, 0] = 0.25  # the best sample after the last whole group
    pick = rank_shared(X, np.zeros((21, 1)), wcx=zeros, wcy=zeros, goals=np.zeros((1, 1, 2)), cb=np.zeros(1),
                       w_end=1.0)
    assert pick.tolist() == [20]


@pytest.mark.parametrize("field, value", [("ticks", 0), ("samples", 0), ("block", 0), ("slack", 0.0),
                                          ("kernel", "fortran")])
def test_an_episode_config_out_of_range_is_a_policy_error(field, value):
    from stick_mj.infra.exceptions import PolicyError

    with pytest.raises(PolicyError, match=f"EpisodeConfig: {field}="):
        EpisodeConfig(**{field: value})


def test_scores_are_seeded_and_independent_of_the_candidate_split():
    ev = _evaluator(ticks=20, samples=400)
    thetas = np.random.default_rng(3).normal(size=(5, n_params(6)))
    whole = ev.score_seeded(thetas, [1, 2], [3, 4], 4)
    parts = np.concatenate([ev.score_seeded(thetas[:2], [1, 2], [3, 4], 4),
                            ev.score_seeded(thetas[2:], [1, 2], [3, 4], 4)])
    np.testing.assert_array_equal(whole, parts)
    assert not np.array_equal(whole, ev.score_seeded(thetas, [1, 2], [3, 5], 4))


def _log(out: Path) -> list[dict]:
    with open(out / "log.csv") as f:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]


def test_training_outputs_and_resume_match_an_uninterrupted_run(tmp_path):
    straight = train(Args(out=tmp_path / "a", **TINY))
    assert [p.name for p in sorted((tmp_path / "a").iterdir())] == [
        "checkpoint.json", "left.safetensors", "log.csv", "log.rrd"]
    saved = NeckPolicy.load(tmp_path / "a" / "left.safetensors", holding="left")
    np.testing.assert_array_equal(saved.theta, straight.theta)
    assert saved.training_args["generations"] == 4 and saved.seed == 0 and np.isfinite(saved.score)
    assert [int(r["generation"]) for r in _log(tmp_path / "a")] == [0, 1, 2, 3]

    train(Args(out=tmp_path / "b", **(TINY | dict(generations=2))))
    given = {"generations", "resume", "out", "workers"}
    resumed = train(Args(out=tmp_path / "b", resume=True, **(TINY | dict(workers=2))), given)
    np.testing.assert_array_equal(resumed.theta, straight.theta)
    assert resumed.score == straight.score
    assert _log(tmp_path / "b") == _log(tmp_path / "a")


def _script(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "train.cem_neck", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def _flags(config: dict) -> list[str]:
    out = []
    for k, v in config.items():
        flag = "--" + k.replace("_", "-")
        out += [flag if v else "--no-" + flag[2:]] if isinstance(v, bool) else [flag, str(v)]
    return out


@pytest.mark.slow
def test_ctrl_c_saves_a_checkpoint_and_resume_finishes_the_same(tmp_path):
    slow = TINY | dict(generations=10_000, checkpoint_every=10_000, workers=2)
    proc = _script(*_flags(slow), "--out", str(tmp_path / "run"), start_new_session=True)
    log = tmp_path / "run" / "log.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < 4):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # like Ctrl-C in a terminal: the workers get it too
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted: checkpoint at generation" in err
    done = json.loads((tmp_path / "run" / "checkpoint.json").read_text())["cem"]["generation"]
    assert done >= 3 and not (tmp_path / "run" / "left.safetensors").exists()

    target = done + 2
    proc = _script("--resume", "--generations", str(target), "--no-progress", "--out", str(tmp_path / "run"))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    straight = train(Args(out=tmp_path / "straight", **(TINY | dict(generations=target))))
    np.testing.assert_array_equal(NeckPolicy.load(tmp_path / "run" / "left.safetensors").theta, straight.theta)


@pytest.mark.parametrize(("flags", "message"), [
    (["--holding", "up"], "--holding: 'up': must be one of left, right"),
    (["--elite-frac", "0"], "--elite-frac: '0': must be a number in (0, 1]"),
    (["--seed", "1_0"], "--seed: '1_0': must be a whole number from 0 to 4294967295"),
    (["--seed", "-1"], "--seed: '-1'"),
    (["--initial-std", "nan"], "--initial-std: 'nan'"),
    (["--workers", "1e3"], "--workers: '1e3': must be a whole number"),
    (["--resume"], "no checkpoint to resume from"),
])
def test_bad_arguments_give_one_line_errors(tmp_path, capsys, flags, message):
    from train.cem_neck import main

    assert main([*flags, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "x").exists()


def test_resume_rejects_a_changed_training_argument(tmp_path):
    from stick_mj.infra.exceptions import PolicyError

    train(Args(out=tmp_path, **(TINY | dict(generations=1))))
    with pytest.raises(PolicyError, match="args.batch_size"):
        train(Args(out=tmp_path, resume=True, **(TINY | dict(batch_size=8))), {"resume", "batch_size", "out"})
    args = replace(Args(out=tmp_path, **TINY), resume=True)
    (tmp_path / "checkpoint.json").write_text("{not json")
    with pytest.raises(PolicyError, match="unreadable checkpoint"):
        train(args, {"resume", "out"})


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.05, 0.3, 1.0, 2.0])
def test_a_signal_at_any_time_is_its_exit_code_and_no_traceback(tmp_path, delay):
    """SIGTERM from the first moment on (while numpy and MuJoCo import, during the workers'
    start, in training): exit 143 (-15 if it came before the interpreter ran any of the script)
    and one line at most, never a traceback; the folder holds no temporary file."""
    proc = _script(*_flags(TINY | dict(generations=10_000, workers=2)), "--out", str(tmp_path / "run"))
    time.sleep(delay)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (143, -signal.SIGTERM) and "Traceback" not in err, err
    if (tmp_path / "run").exists():
        assert not [p.name for p in (tmp_path / "run").iterdir() if p.name.startswith(".")]
