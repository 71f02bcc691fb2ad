"""End to end through the real CLI: a short route climbed in physics, with video, rerun log, summary."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stick_mj.visual.rerun_log import SIM_TIME, TIMELINE, read_entities, read_rows
from stick_mj.visual.video import expected_frames, frame_count

ENV = {**os.environ, "MUJOCO_GL": "egl"}
CLI = [sys.executable, "-m", "stick_mj"]


@pytest.mark.slow
def test_short_route_in_physics_with_every_output(tmp_path: Path):
    video, rrd, summary_path = tmp_path / "c.mp4", tmp_path / "c.rrd", tmp_path / "s.json"
    run = subprocess.run(
        [*CLI, "climb", "--route", "short", "--fps", "20", "--camera", "route", "--video", str(video),
         "--rerun", str(rrd), "--summary", str(summary_path)],
        env=ENV, capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "finish reached   yes" in run.stdout
    s = json.loads(summary_path.read_text())
    assert (s["agent"], s["route"], s["controller"], s["backend"], s["seed"]) == \
        ("two_arm", "short", "cem", "physics", 0)
    assert s["reached_finish"] and s["holds_reached"] == s["holds_total"] == 3
    assert s["falls"] == 0 and s["joint_limit_violations"] == 0 and s["stuck_moves"] == 0
    assert 0 < s["peak_actuator_force"] <= s["forcerange"] and s["max_tracking_error_rad"] > 0
    assert s["sim_time_s"] == pytest.approx(s["ticks"] * s["control_dt_s"])
    assert [m["hold"] for m in s["moves"] if m["reached"] and not m["matching"]] == ["o", "a", "b"]
    frames = expected_frames(s["sim_time_s"], 20)
    assert s["video_frames"] == frames and frame_count(video) == frames
    entities = read_entities(rrd)
    assert entities["/world/agent/links"] == s["ticks"] + 1  # the start pose and every tick
    assert entities["/scalars/blend_alpha"] == s["ticks"] + 1
    com = read_rows(rrd, "/world/agent/com")
    assert com[TIMELINE] == list(range(s["ticks"] + 1))
    assert com[SIM_TIME][0] == 0 and com[SIM_TIME][-1] * 1e-9 == pytest.approx(s["sim_time_s"])
    assert com["Points2D:positions"][0][0][1] < -0.1  # true height: hanging below the start hold (z = -0.1)


@pytest.mark.parametrize("grip, controller", [("hand", "hang"), ("pin", "hang"), ("weld", "cem")])
def test_the_default_controller_is_the_one_for_the_grip(tmp_path: Path, grip, controller):
    """Under a grip of bounded moment the hanging climber; the report's neck policy on a weld."""
    path = tmp_path / "s.json"
    run = subprocess.run([*CLI, "climb", "--route", "staircase", "--grip", grip, "--max-ticks", "5", "--quiet",
                          "--summary", str(path)], env=ENV, capture_output=True, text=True, timeout=300)
    assert run.returncode == 1, run.stderr  # (max_ticks: not finished)
    assert json.loads(path.read_text())["controller"] == controller


@pytest.mark.slow
def test_same_seed_same_summary(tmp_path: Path):
    out = []
    for k in range(2):
        path = tmp_path / f"s{k}.json"
        run = subprocess.run([*CLI, "climb", "--agent", "chain4", "--route", "short", "--controller", "csrs-gd",
                              "--seed", "3", "--quiet", "--summary", str(path)], env=ENV, capture_output=True,
                             text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        assert run.stdout == ""  # --quiet
        s = json.loads(path.read_text())
        s.pop("wall_time_s")
        out.append(s)
    assert out[0] == out[1]


@pytest.mark.slow
def test_ctrl_c_leaves_no_partial_files(tmp_path: Path):
    outputs = [tmp_path / "c.mp4", tmp_path / "c.rrd", tmp_path / "s.json"]
    proc = subprocess.Popen(
        [*CLI, "climb", "--video", str(outputs[0]), "--rerun", str(outputs[1]), "--summary", str(outputs[2])],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 120
    while not any(p.name.startswith(".c.mp4") for p in tmp_path.iterdir()):  # the video has started
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, word", [
    (["--controller", "nope"], "controller"), (["--route", "nowhere"], "route"), (["--max-ticks", "0"], "--max-ticks"),
    (["--agent", "chain4", "--controller", "cem"], "two-arm"), (["--fps", "0"], "fps"),
])
def test_bad_input_is_one_line_exit_2(args, word, capsys):
    from stick_mj.commands.cli import main

    assert main(["climb", "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err and "Traceback" not in err


@pytest.mark.slow
@pytest.mark.parametrize("camera", ["track", "route"])
def test_kinematic_video_shows_the_wall(tmp_path: Path, camera: str):
    """The kinematic backend's video poses a scene copy: its cameras must follow (not sit at the origin)."""
    import imageio.v2 as imageio
    import numpy as np

    from stick_mj.commands.climb import ClimbOutputs, climb
    from stick_mj.visual.video import VideoOptions
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    os.environ.setdefault("MUJOCO_GL", "egl")
    video = tmp_path / "k.mp4"
    outputs = ClimbOutputs(video=video, video_options=VideoOptions(width=160, height=120, fps=5, camera=camera))
    s = climb(load_agent("chain4"), load_route("short"), backend="kinematic", outputs=outputs)
    reader = imageio.get_reader(str(video), format="FFMPEG")
    frames = [f for f in reader]  # not list(): the reader's length hint is inf
    reader.close()
    assert len(frames) == s["video_frames"] == expected_frames(s["sim_time_s"], 5)
    last = np.asarray(frames[-1], dtype=float)
    assert last[60:].mean() > 100  # the lit wall, not the black void behind a misplaced camera
