"""``stick-mj climb --controller ppo --policy FILE`` end to end through the real CLI: a tiny policy
made here drives the standard route (summary, video, same seed same summary), the shipped
chain4 reach policy grabs the hold of a one-hold route, and bad input is one line, exit 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from stick_mj.visual.video import expected_frames, frame_count
from tasks import suite
from tasks.learned import LearnedPolicy, mlp

ENV = {**os.environ, "MUJOCO_GL": "egl"}
CLI = [sys.executable, "-m", "stick_mj", "climb", "--controller", "ppo"]
SHIPPED = Path(__file__).parents[1] / "assets" / "policies" / "ppo_chain4_reach.safetensors"


def tiny_policy(path: Path, domain: str = "chain4") -> Path:
    """An untrained 8-8 actor for ``domain`` (random weights, seeded), saved like train.ppo's."""
    spec = suite.load(domain, "standard_route").observation_spec()
    keys = tuple(spec)
    sizes = tuple(int(np.prod(spec[k].shape)) for k in keys)
    torch.manual_seed(0)
    nu = suite.load(domain, "reach").action_spec().shape[0]
    LearnedPolicy(domain, "standard_route", keys, sizes, (8, 8), mlp([sum(sizes), 8, 8, nu], 1.0),
                  np.zeros(sum(sizes)), np.ones(sum(sizes))).save(path)
    return path


def climb(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], env=ENV, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_tiny_policy_climbs_with_summary_and_video(tmp_path: Path):
    policy = tiny_policy(tmp_path / "tiny.safetensors")
    video, first, second = tmp_path / "c.mp4", tmp_path / "s1.json", tmp_path / "s2.json"
    run = climb("--policy", str(policy), "--max-ticks", "12", "--fps", "20", "--seed", "4", "--video", str(video),
                "--summary", str(first))
    assert run.returncode == 1, run.stderr  # the finish is not reached
    assert "holds reached    0/35" in run.stdout
    s = json.loads(first.read_text())
    assert (s["agent"], s["route"], s["controller"], s["backend"], s["seed"], s["grip"]) == \
        ("chain4", "standard", "ppo", "physics", 4, "weld")
    assert s["ticks"] == 12 and s["sim_time_s"] == pytest.approx(12 * s["control_dt_s"])
    assert s["reason"] == "time limit" and s["falls"] == 0 and not s["reached_finish"]
    assert s["moves"] == [{"hold": "o", "reached": False, "tick": 12}]
    frames = expected_frames(s["sim_time_s"], 20)
    assert s["video_frames"] == frames and frame_count(video) == frames
    again = climb("--policy", str(policy), "--max-ticks", "12", "--seed", "4", "--quiet", "--summary", str(second))
    assert again.returncode == 1 and again.stdout == ""
    t = json.loads(second.read_text())
    drop = {"wall_time_s", "video_frames", "video_fps"}
    assert {k: v for k, v in s.items() if k not in drop} == {k: v for k, v in t.items() if k not in drop}


def test_shipped_reach_policy_grabs_the_hold_of_a_route(tmp_path: Path):
    route = tmp_path / "one.json"
    route.write_text(json.dumps({"name": "one", "holds": {"start": [0.0, 0.0], "g": [0.4, 0.1]},
                                 "start": {"left_hand": "start"}, "sequence": ["g"]}))
    summary = tmp_path / "s.json"
    run = climb("--policy", str(SHIPPED), "--route", str(route), "--max-ticks", "200", "--quiet",
                "--summary", str(summary))
    assert run.returncode == 0, run.stderr
    s = json.loads(summary.read_text())
    assert s["reached_finish"] and s["holds_reached"] == 1 and "reason" not in s
    assert s["moves"][0]["hold"] == "g" and s["moves"][0]["tick"] == s["ticks"] < 200


def test_bad_policy_input_is_one_line_and_exit_2(tmp_path: Path, capsys):
    from stick_mj.commands.cli import main

    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(b"not safetensors")
    tiny = tiny_policy(tmp_path / "tiny.safetensors")
    summary = tmp_path / "s.json"
    cases = [
        (["--controller", "ppo", "--policy", str(tmp_path / "missing.safetensors")], "missing.safetensors"),
        (["--controller", "ppo", "--policy", str(corrupt)], "corrupt.safetensors"),
        (["--controller", "ppo"], "needs --policy"),
        (["--policy", str(tiny)], "needs --controller ppo"),
        (["--controller", "ppo", "--policy", str(tiny), "--agent", "two_arm"], "not --agent two_arm"),
        (["--controller", "ppo", "--policy", str(tiny), "--rerun", str(tmp_path / "c.rrd")], "--rerun"),
        (["--controller", "ppo", "--policy", str(tiny), "--backend", "kinematic"], "--backend"),
    ]
    for args, needle in cases:
        assert main(["climb", *args, "--summary", str(summary)]) == 2, args
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and needle in err, (args, err)
        assert not summary.exists()
