"""Replaying kinematic plans in physics: what is flagged, what passes, and the inverse dynamics."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from stick_mj.analysis.plan_files import Plan, PlanEvent, read_plan, write_plan
from stick_mj.analysis.plausibility import Thresholds, check_plan
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import load_agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route, route_from_dict

HANG = [-math.pi / 2, 0.3, 0.4, 0.3]  # chain4 hanging from its left hand, a little bent


def swing_plan(ticks: int, amplitude: float) -> Plan:
    """chain4 on the start hold swinging its first link by ``amplitude`` (smooth, then still)."""
    agent, route = load_agent("chain4"), load_route("standard")
    s = 0.5 - 0.5 * np.cos(np.pi * np.clip(np.arange(ticks + 1) / (0.75 * ticks), 0, 1))
    q = np.tile(HANG, (ticks + 1, 1))
    q[:, 0] += amplitude * s
    root = np.tile(route.holds["start"], (ticks + 1, 1))
    return Plan(agent, route, agent.control_dt, q, root, (PlanEvent(0, "grab", "left_hand", "start"),))


def test_swinging_faster_than_the_actuators_allow_is_implausible():
    summary = check_plan(swing_plan(20, 2.5))  # 2.5 rad in 0.3 s, ~10x the rate limit
    assert summary["verdict"] == "implausible"
    text = " ".join(summary["reasons"])
    assert "tracking error" in text and "perfect tracker" in text
    assert summary["overall"]["ideal_torque_ratio"] > 1 and summary["overall"]["peak_force_ratio"] > 0.99


def test_slow_hanging_plan_is_plausible():
    summary = check_plan(swing_plan(150, 0.5))
    assert summary["verdict"] == "plausible", summary["reasons"]
    overall = summary["overall"]
    assert overall["max_error_rad"] < 0.05 and overall["max_hold_drift_m"] < 0.005
    assert overall["falls"] == 0 and overall["ideal_torque_ratio"] < 0.5
    # the actual actuators need about what a perfect tracker needs
    assert overall["peak_force_ratio"] == pytest.approx(overall["ideal_torque_ratio"], rel=0.2)


def test_a_hand_grip_of_no_moment_gives_finite_figures():
    """A wrist limited to a grip_torque of 0 has no force ratio (it was 0 / 0: NaN in the summary)."""
    summary = check_plan(swing_plan(30, 0.0), SceneOptions(grip="hand", grip_torque=0.0))
    json.dumps(summary, allow_nan=False)  # strict JSON: no NaN, no Infinity
    assert summary["verdict"] == "implausible"


def test_static_torques_match_the_lever_arm_of_the_com():
    """Holding still: the pivot wrist carries W * (com_x - pivot_x); a pin cannot carry it at all."""
    plan = swing_plan(30, 0.0)
    canonical = Rooting(plan.agent, "left_hand")
    weight = canonical.total_mass * 9.81
    lever = float(canonical.com(plan.q[0], plan.root[0])[0] - plan.root[0][0])
    weld = check_plan(plan)
    forcerange = weld["scene"]["forcerange"]
    assert weld["overall"]["ideal_torque_ratio"] == pytest.approx(weight * abs(lever) / forcerange, rel=1e-3)
    pin = check_plan(plan, SceneOptions(grip="pin"))
    assert pin["overall"]["unsupported_ratio"] == pytest.approx(abs(lever) / plan.agent.total_length, rel=1e-3)
    assert pin["verdict"] == "implausible" and any("unsupported" in r for r in pin["reasons"])


def _switch_plan(reach_hold: bool) -> Plan:
    """chain4 bends its right hand slowly onto a second hold, grabs it, lets go of the first."""
    agent = load_agent("chain4")
    canonical = Rooting(agent, "left_hand")
    start = np.array([0.0, -0.1])
    a, b = np.array(HANG), np.array([-0.4, 0.6, 1.2, 0.6])
    ticks, grab = 160, 100
    s = 0.5 - 0.5 * np.cos(np.pi * np.clip(np.arange(ticks + 1) / grab, 0, 1))
    q = a + s[:, None] * (b - a)
    hand = canonical.point(b, start, canonical.effector_vertex["right_hand"])
    target = hand if reach_hold else hand + [0.2, 0.0]
    route = route_from_dict({"name": "two", "holds": {"a": start.tolist(), "b": target.tolist()},
                             "start": {"left_hand": "a"}, "sequence": ["b"]})
    root = np.tile(start, (ticks + 1, 1))
    events = (PlanEvent(0, "grab", "left_hand", "a"), PlanEvent(grab, "grab", "right_hand", "b"),
              PlanEvent(grab, "release", "left_hand", "a"))
    return Plan(agent, route, agent.control_dt, q, root, events)


@pytest.mark.parametrize("continuous", [False, True])
def test_switching_pivots_keeps_the_body_on_the_new_hold(continuous):
    summary = check_plan(_switch_plan(reach_hold=True), continuous=continuous)
    assert summary["verdict"] == "plausible", summary["reasons"]
    assert [m["hold"] for m in summary["moves"]] == ["b", None]
    assert all(m["replayed"] and m["falls"] == 0 for m in summary["moves"])


def test_a_grab_out_of_reach_is_missed_and_the_body_falls():
    summary = check_plan(_switch_plan(reach_hold=False))
    assert summary["verdict"] == "implausible"
    assert summary["overall"]["missed_grabs"] == 1 and summary["overall"]["falls"] == 1
    assert summary["moves"][0]["replayed"] and not summary["moves"][1]["replayed"]


def test_thresholds_are_validated():
    with pytest.raises(ValueError, match="max_error"):
        Thresholds(max_error=-1)


@pytest.mark.slow
def test_check_cli_writes_summary_with_verdict(tmp_path):
    write_plan(swing_plan(60, 0.3), tmp_path / "slow.json")
    write_plan(swing_plan(15, 2.5), tmp_path / "fast.json")
    cli = [sys.executable, "-m", "stick_mj", "check"]
    ok = subprocess.run(cli + [str(tmp_path / "slow.json"), "--summary", str(tmp_path / "s.json")],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "s.json").read_text())["verdict"] == "plausible"
    assert "verdict: plausible" in ok.stdout
    bad = subprocess.run(cli + [str(tmp_path / "fast.json"), "--quiet"], capture_output=True, text=True)
    assert bad.returncode == 1 and bad.stdout.startswith("verdict: implausible")


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["chain4", "two_arm"])
def test_kinematic_climb_plan_replays_plausibly(tmp_path, agent):
    """climb --plan writes the kinematic run; its grabs are where the planner reached the holds,
    and the physics replay makes the same grabs."""
    path = tmp_path / "plan.json"
    out = subprocess.run([sys.executable, "-m", "stick_mj", "climb", "--backend", "kinematic", "--agent", agent,
                          "--route", "short", "--controller", "nprs-gd", "--seed", "1", "--plan", str(path),
                          "--quiet"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    plan = read_plan(path)
    assert plan.meta["reached_finish"] and plan.meta["controller"] == "nprs-gd"
    canonical = Rooting(plan.agent, plan.agent.root)
    grabs = [e for e in plan.events if e.type == "grab"]
    assert [e.hold for e in grabs[1:]][-1] == "b" and len(plan.moves()) == len(grabs) - 1
    for e in grabs:
        hand = canonical.point(plan.q[e.tick], plan.root[e.tick], canonical.effector_vertex[e.effector])
        assert np.linalg.norm(hand - plan.route.holds[e.hold]) < 0.01 + 1e-9  # the reach tolerance
    # the replay follows the plan through every grab (the verdict itself is the planner's business)
    summary = check_plan(plan)
    overall = summary["overall"]
    assert overall["falls"] == 0 and overall["missed_grabs"] == 0 and all(m["replayed"] for m in summary["moves"])
    assert overall["max_error_rad"] < summary["thresholds"]["max_error"]
