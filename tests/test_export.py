"""`stick-mj model`: the exported MJCF alone, reset to its keyframe, hangs on the start hold."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from stick_mj.simulation.scene import build_scene
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import load_route


def hand_drift(model: mujoco.MjModel, data: mujoco.MjData, steps: int = 1000) -> float:
    """How far the start hand is from the start hold after ``steps`` physics steps, m."""
    for _ in range(steps):
        mujoco.mj_step(model, data)
    hand, hold = model.site("left_hand").id, model.site("hold/start").id
    return float(np.linalg.norm(data.site_xpos[hand] - data.site_xpos[hold]))


@pytest.mark.parametrize("agent,grip", [("two_arm", "weld"), ("two_arm", "pin"), ("chain4", "weld")])
def test_exported_mjcf_hangs_on_its_start_hold_from_its_keyframe(tmp_path, agent, grip):
    out = tmp_path / "scene.xml"
    run = subprocess.run([sys.executable, "-m", "stick_mj", "model", "--agent", agent, "--route", "standard",
                          "--grip", grip, "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "keyframe 'start'" in run.stdout and "(1 active)" in run.stdout
    model = mujoco.MjModel.from_xml_path(str(out))  # the file alone
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("start").id)
    mujoco.mj_forward(model, data)
    assert [model.equality(int(i)).name for i in np.flatnonzero(data.eq_active)] == ["grip/left_hand/start"]
    start_com = data.subtree_com[1].copy()
    assert hand_drift(model, data) < 1e-3  # 2 s of physics: still on the hold
    assert np.linalg.norm(data.subtree_com[1] - start_com) < 0.05  # and still in (nearly) its start pose
    # MuJoCo's simulate starts at qpos0 (the hand 0.1 m above the hold): the active grip pulls it on
    mujoco.mj_resetData(model, data)
    assert hand_drift(model, data) < 1e-3


def test_without_the_start_grip_the_scene_free_falls():
    """The baseline the keyframe fixes: the plain scene (every grip inactive) drops off the wall."""
    scene = build_scene(load_agent("two_arm"), load_route("standard"))
    data = mujoco.MjData(scene.model)
    assert hand_drift(scene.model, data) > 5.0  # ~20 m in 2 s
