"""Offscreen video: frame timing, decoding, overlay drawing, atomic output, option errors."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from stick_mj.infra.exceptions import SceneError
from stick_mj.visual.video import Overlay, VideoOptions, VideoRecorder, expected_frames, frame_count

XML = """
<mujoco>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 -2 3"/>
    <camera name="track" pos="0 -2 0.3" xyaxes="1 0 0 0 0 1"/>
    <geom type="plane" size="2 2 .1" zaxis="0 -1 0" pos="0 0.05 0"/>
    <body pos="0 0 0.5"><joint type="hinge" axis="0 -1 0"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size=".02"/></body>
  </worldbody>
</mujoco>
"""
ROUTE = np.array([[0.0, 0.0], [0.3, 0.3], [0.6, 0.0], [0.6, 0.0]])
SMALL = VideoOptions(width=160, height=120, fps=10)


@pytest.fixture
def sim():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def run_ticks(model, data, recorder, ticks: int, dt: float = 0.02) -> None:
    for k in range(ticks):
        data.time = k * dt
        recorder.capture(data, Overlay(goal=(0.3, 0.3), com=(0.1, 0.4), text=[f"ticks {k}"]))


def test_frames_follow_the_simulation_clock_and_decode(sim, tmp_path):
    model, data = sim
    path = tmp_path / "v.mp4"
    with VideoRecorder(path, model, ROUTE, SMALL) as rec:
        run_ticks(model, data, rec, 51)  # 1.0 s of simulation at 50 Hz
    assert rec.frames == expected_frames(1.0, SMALL.fps) == 11
    assert frame_count(path) == 11
    assert top_level_atoms(path).index("moov") < top_level_atoms(path).index("mdat")  # faststart


def top_level_atoms(path) -> list[str]:
    """The MP4's top-level atoms in file order, as ffmpeg's own parser reports them (``-v trace``)."""
    import re
    import subprocess

    import imageio_ffmpeg

    run = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-v", "trace", "-i", str(path)],
                         capture_output=True, text=True, timeout=60)
    atoms = re.findall(r"type:'(\w{4})' parent:'root'", run.stderr)
    assert "moov" in atoms and "mdat" in atoms, run.stderr[-2000:]
    return atoms


def test_overlay_markers_and_text_are_drawn(sim, tmp_path):
    model, data = sim
    rec = VideoRecorder(tmp_path / "unused.mp4", model, ROUTE, VideoOptions(camera="track"))
    bare = rec.frame(data, Overlay(goal=None, com=(5.0, 5.0)))
    marked = rec.frame(data, Overlay(goal=(0.3, 0.3), com=(0.1, 0.4)))
    texted = rec.frame(data, Overlay(goal=None, com=(5.0, 5.0), text=["ticks 7"]))
    assert bare.shape == (480, 640, 3) and bare.dtype == np.uint8
    assert (np.abs(marked.astype(int) - bare).sum(axis=2) > 60).sum() > 20  # the goal and COM spheres
    diff = np.abs(texted.astype(int) - bare).sum(axis=2) > 60
    assert diff[:60, :200].any() and not diff[240:].any()  # text only in the top-left box


def test_interrupted_video_leaves_no_file(sim, tmp_path):
    model, data = sim
    path = tmp_path / "v.mp4"
    with pytest.raises(KeyboardInterrupt), VideoRecorder(path, model, ROUTE, SMALL) as rec:
        run_ticks(model, data, rec, 5)
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_interrupt_while_the_encoder_starts_leaves_no_file(sim, tmp_path, monkeypatch):
    """Ctrl-C while ffmpeg starts (before the with-block) must not rename the empty file into place."""
    import imageio.v2 as imageio

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    model, _ = sim
    monkeypatch.setattr(imageio, "get_writer", interrupted)
    with pytest.raises(KeyboardInterrupt), VideoRecorder(tmp_path / "v.mp4", model, ROUTE, SMALL):
        pass
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "options", [VideoOptions(width=0), VideoOptions(fps=-1), VideoOptions(width=161), VideoOptions(camera="side"),
                VideoOptions(width=1280, height=960)],
)
def test_bad_options_are_one_line_errors(sim, tmp_path, options):
    model, _ = sim
    with pytest.raises(SceneError) as info:
        VideoRecorder(tmp_path / "v.mp4", model, ROUTE, options)
    assert "\n" not in str(info.value) and "video" in str(info.value)


def test_the_track_view_frames_the_agent_and_eases():
    """The scene's track camera sat three agent lengths away (6.4 m for the humanoid: ~100 px of a
    480 px frame); the recorder's track view fits the agent's bodies plus the margin instead."""
    from stick_mj.simulation.scene import build_scene
    from stick_mj.visual.video import Framing
    from stick_mj.world.agents import humanoid
    from stick_mj.world.routes import load_route

    scene = build_scene(humanoid(), load_route("ladder"))
    model = scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = scene.qpos_from(scene.canonical, *_ladder_start())
    mujoco.mj_forward(model, data)
    options = VideoOptions()
    cam = model.camera("track").id
    framing = Framing(model, cam, options)
    look, distance = framing.target(data)
    xpos = data.xpos[framing.bodies]
    half_w = 0.5 * np.ptp(xpos[:, 0]) + options.frame_margin
    half_h = 0.5 * np.ptp(xpos[:, 2]) + options.frame_margin
    tan = np.tan(np.radians(model.cam_fovy[cam]) / 2)
    assert half_h <= distance * tan + 1e-9 and half_w <= distance * tan * 640 / 480 + 1e-9
    assert min(distance * tan - half_h, distance * tan * 640 / 480 - half_w) < 1e-9  # one side fits exactly
    assert distance < 0.5 * np.linalg.norm(model.cam_pos[cam])  # well inside the old 6.4 m
    first = framing.update(data)
    assert first.distance == pytest.approx(distance) and np.allclose(first.lookat, look)
    data.xpos[framing.bodies] += [0.5, 0.0, 0.0]  # the agent moves: the view follows, eased
    data.time += options.frame_ease
    eased = framing.update(data).lookat[0]
    assert look[0] + 0.5 * (1 - np.exp(-1)) == pytest.approx(eased)


def _ladder_start():
    """The ladder's start pose of the humanoid ``(q, root)`` (the stance climber's)."""
    from stick_mj.planning.stance_planner import StanceOptions, StancePlanner, start_pose
    from stick_mj.world.agents import humanoid
    from stick_mj.world.routes import load_route

    planner = StancePlanner(humanoid(), "nprs-gd", StanceOptions(), 63.4, 1.39)
    return start_pose(planner, load_route("ladder"), np.random.default_rng(0))
