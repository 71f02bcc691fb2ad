"""`stick-mj view` for real: MuJoCo's viewer on a virtual X display, driven by scripted keys and clicks.

One run of the CLI under Xvfb (GLFW, Mesa's software GL): the agent is drawn, the viewer's drag
pulls it (a force on the physics), pause stops the simulated time, WASD moves the free hand's
goal (and the hand follows), the viewer's letter shortcuts do not restyle the scene, a
double-click on the wall sets the goal there, and the viewer's own quit ends the command
cleanly; MuJoCo's reset starts the climb over. ``--task`` opens dm_control's viewer with the
planner acting. Without a display the command fails in one line.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
from fake_viewer import FakeViewer
from xvfb import Lines, VirtualDisplay, missing_tools

from stick_mj.commands.viewer import LiveClimb, ViewOptions
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import load_route

CLI = [sys.executable, "-m", "stick_mj"]
POLICIES = Path(__file__).resolve().parents[1] / "assets" / "policies"
PPO_TWO_ARM, NECK_LEFT = POLICIES / "ppo_two_arm_reach.safetensors", POLICIES / "left.safetensors"
FLOAT = r"(-?\d+\.\d+)"
POINT = rf"\({FLOAT}, {FLOAT}\)"


def link_pixels(image: np.ndarray) -> int:
    """Pixels of the agent's link colour (the scene's ``link`` material, blue, under the lights)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return int(((b > 120) & (b - r > 80) & (b - g > 30)).sum())


def wall_pixels(image: np.ndarray) -> float:
    """Fraction of pixels of the wall's checker colours (beige-grey, lit)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return float(((r > 140) & (r - b > 10) & (r - b < 60) & (abs(r - g) < 25)).mean())


def pause_toggle(xd: VirtualDisplay, lines: Lines) -> re.Match:
    xd.key("space")
    return lines.wait(rf"(paused|resumed) t={FLOAT} \w+ {POINT}")


@pytest.mark.slow
def test_live_viewer_draws_pauses_and_steers():
    assert not missing_tools(), f"{missing_tools()} missing: ./run test installs Debian's xvfb and xdotool"
    with VirtualDisplay() as xd:
        proc = subprocess.Popen(
            [*CLI, "view", "--route", "short", "--controller", "nprs-gd", "--paused"],
            env=xd.env(LP_NUM_THREADS="1"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            lines = Lines(proc)
            lines.wait(r"ready t=0\.000 paused", timeout=180)
            deadline = time.monotonic() + 60
            while True:  # the first frames take a while in software GL
                time.sleep(1.0)
                window = xd.screenshot()[: xd.height * 2 // 3, : xd.width * 2 // 3]  # GLFW's default window
                if link_pixels(window) > 200 or time.monotonic() > deadline:
                    break
            assert window.std() > 10 and link_pixels(window) > 200, "the agent is not drawn"
            wall_before = wall_pixels(window)

            # the viewer's own drag pulls the body: double-click a link of the agent hanging in its start pose
            # (the track camera centres it), then Ctrl + right drag while the climb runs
            link = (xd.width // 3, xd.height * 3 // 8)
            for attempt in range(6):  # paused: the agent stays where the camera centres it
                xd.double_click(*link)
                try:
                    lines.wait(r"selected (right_arm|left_arm)/link\d", timeout=10)
                    break
                except AssertionError:
                    if attempt == 5:
                        raise
            assert pause_toggle(xd, lines)[1] == "resumed"
            xd.xdotool("mousemove", *map(str, link), "keydown", "ctrl", "mousedown", "3")
            try:
                for x in range(link[0], link[0] + 200, 25):
                    xd.xdotool("mousemove", str(x), str(link[1]))
                    time.sleep(0.1)
                lines.wait(r"pull (right_arm|left_arm)/link\d", timeout=30)
            finally:
                xd.xdotool("mouseup", "3", "keyup", "ctrl")
            assert float(lines.wait(rf"pull released t={FLOAT} peak force {FLOAT} N")[2]) > 0.1
            assert not any("free-goal" in line for line in lines.seen)  # selecting a body set no goal

            # pause stops the simulated time; running moves it
            t_paused = 0.0
            for _ in range(40):
                time.sleep(0.5)
                m = pause_toggle(xd, lines)
                assert m[1] == "paused"
                t_paused = float(m[2])
                if t_paused >= 0.5:
                    break
                pause_toggle(xd, lines)
            assert t_paused >= 0.5
            time.sleep(1.5)
            resumed = pause_toggle(xd, lines)
            assert resumed[1] == "resumed" and float(resumed[2]) == t_paused
            pause_toggle(xd, lines)

            # MuJoCo's reset (Backspace) starts the climb over: from the start pose, so what follows is the same
            # whatever the climb had reached
            xd.key("BackSpace")
            lines.wait(r"viewer reset at t=.*: the climb starts over")

            # free-goal mode: W moves the hand goal up one step, D right
            xd.key("g")
            x0, z0 = map(float, lines.wait(rf"free-goal on: hand goal {POINT}").groups())
            xd.key("w", "w", "w", "w", "w", "d")
            for k in range(1, 6):
                goal = tuple(map(float, lines.wait(rf"hand goal {POINT}").groups()))
                assert goal == pytest.approx((x0, z0 + 0.02 * k), abs=1.5e-3)
            goal = np.array(tuple(map(float, lines.wait(rf"hand goal {POINT}").groups())))
            assert goal == pytest.approx((x0 + 0.02, z0 + 0.1), abs=1.5e-3)
            m = pause_toggle(xd, lines)
            start_t, start_hand = float(m[2]), np.array([float(m[3]), float(m[4])])
            for _ in range(40):  # run until 1 s of simulated time has passed
                time.sleep(0.5)
                m = pause_toggle(xd, lines)
                if m[1] == "paused" and float(m[2]) >= start_t + 1.0:
                    break
            assert m[1] == "paused" and float(m[2]) >= start_t + 1.0
            hand = np.array([float(m[3]), float(m[4])])
            assert np.linalg.norm(hand - goal) < 0.5 * np.linalg.norm(start_hand - goal), "the hand did not follow"
            time.sleep(1.0)
            window = xd.screenshot()[: xd.height * 2 // 3, : xd.width * 2 // 3]
            assert wall_pixels(window) > 0.5 * wall_before, "W/A/S/D restyled the scene (wireframe, static bodies)"

            # a double-click on the wall, up and right of the agent, puts the goal there (GLFW times the two
            # clicks when the viewer's thread polls them: on a loaded machine a try may come out as two clicks)
            for attempt in range(4):
                xd.double_click(xd.width * 2 // 3 - 60, 60)
                try:
                    m = lines.wait(rf"free-goal on: hand goal {POINT}", timeout=10)
                    break
                except AssertionError:
                    if attempt == 3:
                        raise
            click = np.array([float(m[1]), float(m[2])])
            assert click[0] > hand[0] + 0.1 and click[1] > hand[1] + 0.1

            xd.key("ctrl+q")  # the viewer's own Quit
            lines.wait(r"closed t=")
            assert proc.wait(timeout=60) == 0, proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.mark.parametrize("display", [None, ":4242"])
def test_no_display_is_one_line_naming_display_and_mujoco_gl(display):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    if display:
        env["DISPLAY"] = display  # no X server there
    run = subprocess.run([*CLI, "view", "--route", "short"], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    err = run.stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith("stick-mj: error:"), err
    assert "DISPLAY" in err and "MUJOCO_GL" in err and "climb --video" in err


@pytest.mark.slow
@pytest.mark.parametrize("policy", [[], ["--policy", str(PPO_TWO_ARM)]],
                         ids=["planner", "learned"])
def test_task_view_runs_dm_control_viewer_with_the_planner_policy(policy):
    assert not missing_tools(), f"{missing_tools()} missing: ./run test installs Debian's xvfb and xdotool"
    with VirtualDisplay() as xd:
        proc = subprocess.Popen([*CLI, "view", "--task", "two_arm/reach", *policy], env=xd.env(LP_NUM_THREADS="1"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 180
            shot = xd.screenshot()
            while link_pixels(shot) < 200:  # dm_control's viewer opens paused, the agent drawn
                assert proc.poll() is None, proc.stderr.read()
                assert time.monotonic() < deadline, "no agent drawn within 180 s"
                time.sleep(1.0)
                shot = xd.screenshot()
            xd.key("space", at=(500, 300))  # run: the planner policy acts
            time.sleep(6.0)
            moved = xd.screenshot()
            assert proc.poll() is None, proc.stderr.read()
            assert link_pixels(moved) > 200 and np.abs(moved.astype(int) - shot).sum(axis=2).astype(bool).mean() > 0.001
        finally:
            proc.terminate()
            proc.wait(timeout=60)


@pytest.mark.parametrize("args, text", [
    (["--task", "chain4/reach", "--policy", str(PPO_TWO_ARM)],
     "trained on another task than chain4/reach"),
    (["--policy", str(PPO_TWO_ARM)], "needs --task"),
    (["--task", "two_arm/reach", "--policy", str(NECK_LEFT)], "metadata.format"),
])
def test_a_policy_that_does_not_fit_is_one_line_exit_2(args, text):
    run = subprocess.run([*CLI, "view", *args], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert text in run.stderr


def test_unknown_task_is_one_line_exit_2():
    run = subprocess.run([*CLI, "view", "--task", "two_arm/dance"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert "--task: task='two_arm/dance': unknown" in run.stderr


def test_free_goals_are_refused_in_one_line_for_a_climber_other_than_the_route_follower():
    """The stance climber live: G, WASD and a double-click on the wall log one refusal line each and
    the climb goes on to its tick cap."""
    lines: list[str] = []
    live = LiveClimb(load_agent("humanoid"), load_route("ladder"), "stance", max_ticks=20,
                     options=ViewOptions(speed=8.0), log=lines.append)
    for key in "GWD":
        live._keys.put(ord(key))
    viewer = FakeViewer(live.model, until=lambda: not live.climbing)
    viewer.perturb.select, viewer.perturb.localpos[:] = 0, (0.3, 0.0, 0.2)  # a double-click on the wall
    live.run(viewer)
    refusals = [line for line in lines if line.startswith("free-goal mode is the route follower's")]
    assert len(refusals) == 4 and all("not the stance climber's" in line for line in refusals), lines
    assert not live.free and live.ticks == 20 and live.summary["ticks"] == 20
    assert not any(line.startswith("free-goal on") for line in lines)


@pytest.mark.parametrize("name, agent, route", [("stance", "humanoid", "ladder"), ("hang", "two_arm", "short")])
def test_a_viewer_reset_starts_the_climb_over_on_the_same_body(name, agent, route):
    """MuJoCo's reset (Backspace) behind the climb's back, for a climber other than the route
    follower: the climb starts over on the same MjData, from the route's start."""
    lines: list[str] = []
    live = LiveClimb(load_agent(agent), load_route(route), name, max_ticks=40, options=ViewOptions(speed=8.0),
                     log=lines.append)
    data, first = live.data, live.climber

    def reset(k: int) -> None:
        if k == 2:
            mujoco.mj_resetData(live.model, data)  # what the viewer's reset does

    viewer = FakeViewer(live.model, until=lambda: not live.climbing, on_sync=reset)
    live.run(viewer)
    assert any(line.startswith("viewer reset at t=") for line in lines), lines
    assert live.climber is not first and live.climber.body.data is data is live.data
    assert live.summary["ticks"] == 40


@pytest.mark.parametrize("args, text", [
    (["--controller", "ppo"], "watch it with `stick-mj view --task DOMAIN/TASK --policy FILE`"),
    (["--controller", "stance"], "climbs stances: short has no stances for two_arm"),
])
def test_a_climber_the_live_viewer_cannot_run_is_one_line_exit_2_before_the_display(args, text):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    run = subprocess.run([*CLI, "view", "--route", "short", *args], env=env, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert text in run.stderr and "DISPLAY" not in run.stderr
