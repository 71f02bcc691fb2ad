"""Planner: controllers by name, clamps, blend schedule, batching, pluggable local phase."""

import json
import subprocess
import sys

import numpy as np
import pytest

from stick_mj.climbers.follower import TIMING_FIELDS, FollowOptions, RouteFollower
from stick_mj.climbers.loop import Callback, run_climb
from stick_mj.infra.exceptions import PlannerError
from stick_mj.planning.neck_goals import offset_neck_goal
from stick_mj.planning.planner import CONTROLLERS, Planner, initial_pose, make_controller
from stick_mj.simulation.bodies import KinematicBody
from stick_mj.world.agents import chain4, load_agent, two_arm
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route, route_from_dict


def _chain4_planner(name, B=1, **kw):
    agent = chain4()
    r = Rooting(agent, "left_hand")
    p = Planner(r, make_controller(name, agent, **kw), batch=B)
    p.set_state(np.tile([-2.0, 0.0, 2.0, 0.0], (B, 1)), np.tile([0.0, -0.1], (B, 1)), 1)
    return p


@pytest.mark.parametrize("name", [c for c in CONTROLLERS if c != "cem"])  # cem: two-arm agents only
def test_every_controller_reaches_a_near_goal_within_clamps(name):
    p = _chain4_planner(name)
    goal = np.array([[0.0, 0.0]])
    p.set_task([("right_hand", goal)])
    p.replan(np.random.default_rng(0))
    v = p.rooting.vertex_of["right_hand"]
    prev = p.q.copy()
    for _ in range(600):
        q = p.step()
        assert np.all(np.abs(q - prev) <= p.rooting.max_step + 1e-12)  # dq clamp
        assert not p.rooting.violations(q).any()  # q clamp
        prev = q.copy()
        if np.linalg.norm(p.rooting.point(q, p.pivot, v) - goal) < 0.01:
            break
    assert np.linalg.norm(p.rooting.point(p.q, p.pivot, v) - goal) < 0.01


def test_blend_schedule_and_replan_resets_ticks():
    p = _chain4_planner("nprs-gd")
    p.set_task([("right_hand", np.array([[0.3, 0.2]]))])
    p.replan(np.random.default_rng(0))
    alphas = []
    for _ in range(5):
        alphas.append(float(p.blend()[0]))
        p.step()
    np.testing.assert_allclose(alphas, (1.0 + np.arange(5)) ** -p.controller.blend_power)
    assert make_controller("nprs-gd", two_arm()).blend_power == 0.5  # the report's 3.6 schedule
    p.replan(np.random.default_rng(1))
    assert p.ticks[0] == 0
    assert np.all(_chain4_planner("gd").blend() == 0)


def test_batched_step_equals_single_agent_steps():
    agent = two_arm()
    r = Rooting(agent, "left_hand")
    B = 5
    rng = np.random.default_rng(3)
    q0 = np.tile(initial_pose(r), (B, 1)) + rng.normal(scale=0.1, size=(B, 4))
    q0 = r.clamp(q0)
    pivot = rng.normal(size=(B, 2)) * 0.1
    hand = pivot + rng.uniform(-0.3, 0.5, (B, 2))
    neck = 0.5 * (pivot + hand) + [0.0, -0.15]
    ctrl = make_controller("nprs-gd", agent, n_samples=500)
    batch = Planner(r, ctrl, batch=B)
    batch.set_state(q0, pivot, 1)
    batch.set_task([("neck", neck), ("right_hand", hand)])
    batch.q_star[...] = r.clamp(q0 + 0.3)
    for _ in range(20):
        batch.step()
    for b in range(B):
        one = Planner(r, ctrl, batch=1)
        one.set_state(q0[b : b + 1], pivot[b : b + 1], 1)
        one.set_task([("neck", neck[b : b + 1]), ("right_hand", hand[b : b + 1])])
        one.q_star[...] = r.clamp(q0[b : b + 1] + 0.3)
        for _ in range(20):
            one.step()
        np.testing.assert_allclose(one.q[0], batch.q[b], atol=1e-12)


def test_relax_gd_relaxes_after_switch_then_reaches():
    p = _chain4_planner("relax-gd")
    p.set_task([("right_hand", np.array([[0.3, 0.3]]))])
    p.replan(np.random.default_rng(0))
    com0 = p.rooting.com(p.q, p.pivot)[0, 1]
    for _ in range(50):
        p.step()
    assert p.rooting.com(p.q, p.pivot)[0, 1] < com0  # relaxation lowers the COM
    p.since_switch[...] = 10**6  # long after the switch: plain GD again
    gd = _chain4_planner("gd")
    gd.set_state(p.q, p.pivot)
    gd.set_task([("right_hand", np.array([[0.3, 0.3]]))])
    np.testing.assert_allclose(p.target(), gd.target())


def test_local_phase_is_pluggable():
    p = _chain4_planner("nprs-gd")
    p.set_task([("right_hand", np.array([[0.3, 0.2]]))])
    p.q_star[...] = p.q
    p.local_phase = lambda planner: np.ones_like(planner.q)
    p.ticks[...] = 3.0
    a = 0.5
    expected = p.rooting.clamp(p.q + np.clip((1 - a) * np.ones(4), -0.04, 0.04))
    np.testing.assert_allclose(p.target(), expected)


def test_float32_planner_keeps_dtype():
    agent = two_arm()
    r = Rooting(agent, "left_hand", dtype=np.float32)
    p = Planner(r, make_controller("gd", agent), batch=3)
    p.set_state(np.tile(initial_pose(r), (3, 1)), np.zeros((3, 2)), 1)
    p.set_task([("neck", np.full((3, 2), 0.1)), ("right_hand", np.full((3, 2), 0.3))])
    assert p.step().dtype == np.float32


def test_bad_controller_names_and_options():
    with pytest.raises(PlannerError, match="unknown"):
        make_controller("newton")
    with pytest.raises(PlannerError, match="n_sample"):
        make_controller("nprs-gd", n_sample=3)
    with pytest.raises(PlannerError, match="csrs_rounds"):
        make_controller("csrs-gd", csrs_rounds=0)
    with pytest.raises(PlannerError, match="n_samples"):
        make_controller("nprs-gd", n_samples=2.5)
    with pytest.raises(PlannerError, match="own_chain"):
        make_controller("nprs-gd", own_chain=1)
    with pytest.raises(PlannerError, match="move_budget"):
        FollowOptions(move_budget=0)
    with pytest.raises(PlannerError, match="sides"):
        FollowOptions(sides={"left_hand": 0})
    assert make_controller("nprs-gd", com_x_gain=1).com_x_gain == 1
    assert make_controller("nprs-gd", two_arm()).own_chain
    assert not make_controller("nprs-gd", chain4()).own_chain
    assert make_controller("nprs-gd", chain4(), end_step=None).end_step is None


# --- route follower ----------------------------------------------------------------------------


def _follow(agent="chain4", route="short", *, controller="nprs-gd", seed=0, max_ticks=None, **options):
    agent, route = load_agent(agent), load_route(route) if isinstance(route, str) else route
    follower = RouteFollower(KinematicBody(agent, route), route, make_controller(controller, agent), seed,
                             FollowOptions(**options))
    return follower, run_climb(follower, max_ticks=max_ticks, agent=agent.name)


@pytest.mark.parametrize("agent", ["chain4", "two_arm"])
def test_short_route_is_climbed_within_clamps(agent):
    follower, s = _follow(agent)
    assert s["reached_finish"] and "reason" not in s
    assert s["holds_reached"] == s["holds_total"] == 3
    assert s["joint_limit_violations"] == 0 and s["stuck_moves"] == 0
    assert s["ticks"] == sum(m["ticks"] for m in s["moves"])
    assert s["sim_time_s"] == pytest.approx(s["ticks"] * follower.body.agent.control_dt)
    # the last hold is held by the last mover, within slack and not snapped onto it
    last = follower.record.moves[-1]
    assert follower.body.grips()[last.effector] == last.hold
    assert follower.body.rooting.pivot == last.effector
    d = np.linalg.norm(follower.body.effector_position(last.effector) - follower.route.position(last.hold))
    assert 0 < d < 0.01


def test_same_seed_same_summary_and_seeds_differ():
    a = _follow(seed=3)[1]
    b = _follow(seed=3)[1]
    c = _follow(seed=4)[1]
    for s in (a, b, c):
        for key in TIMING_FIELDS:
            s.pop(key)
    assert a == b
    assert a != c


def _route(holds, sequence):
    return route_from_dict({"name": "t", "holds": {"start": [0.0, -0.1], **holds}, "start": {"left_hand": "start"},
                            "sequence": sequence})


def test_matching_hands_when_goal_is_across_the_pivot():
    # right hand takes o; holding with the right hand, the left hand reaches a, left of the
    # pivot (fine); b is then left of the left-hand pivot: the right hand must match first
    route = _route({"o": [0.0, 0.0], "a": [-0.3, 0.2], "b": [-0.6, 0.3]}, ["o", "a", "b"])
    follower, rec = _follow(route=route)
    assert rec["reached_finish"]
    kinds = [(m.hold, m.effector, m.matching) for m in follower.record.moves]
    assert kinds == [("o", "right_hand", False), ("a", "left_hand", False), ("a", "right_hand", True),
                     ("b", "left_hand", False)]
    assert rec["holds_reached"] == 3 and rec["matches"] == 1


def test_stuck_move_ends_the_run_with_reason():
    far = _route({"o": [0.0, 0.0], "far": [0.0, 5.0]}, ["o", "far"])
    _, s = _follow(route=far, move_budget=120)
    assert not s["reached_finish"] and s["stuck_moves"] == 1
    assert s["reason"].startswith("stuck: hold far")
    assert s["moves"][-1] == {"hold": "far", "effector": "left_hand", "matching": False, "reached": False,
                              "stuck": True, "ticks": 120}


def test_max_ticks_and_interrupt_end_cleanly():
    _, s = _follow(max_ticks=10)
    assert s["ticks"] == 10 and s["reason"].startswith("max_ticks")
    agent, route = chain4(), load_route("short")
    follower = RouteFollower(KinematicBody(agent, route), route, make_controller("gd", agent), 0)

    def interrupt(f):
        if f.record.ticks == 5:
            raise KeyboardInterrupt

    s = run_climb(follower, observers=[Callback(interrupt)])
    assert s["reason"] == "interrupted" and s["ticks"] == 5 and not s["reached_finish"]


def test_backend_local_step_replaces_gradient_descent():
    calls = []

    class Frozen(KinematicBody):
        def local_step(self, targets, com_target_x, relaxing):
            calls.append((targets, com_target_x))
            return np.zeros(self.rooting.n)

    agent, route = chain4(), load_route("short")
    follower = RouteFollower(Frozen(agent, route), route, make_controller("gd", agent), 0,
                             FollowOptions(move_budget=5))
    s = run_climb(follower)
    assert len(calls) == 5 and s["stuck_moves"] == 1  # gd has no global phase: nothing moves
    assert calls[0][0][0][0] == "right_hand"
    np.testing.assert_allclose(follower.body.q, [-np.pi / 2, 0, 0, 0])


def test_neck_goal_source_is_pluggable_and_heuristic_geometry():
    seen = []

    def neck(pivot, hand_goal, side):
        seen.append(side)
        return offset_neck_goal(0.3)(pivot, hand_goal, side)

    _, rec = _follow("two_arm", neck_goal=neck)
    assert rec["reached_finish"] and seen[:2] == [1, -1]
    h = offset_neck_goal(0.3)
    p, g = np.array([0.0, 0.0]), np.array([0.4, 0.2])
    n = h(p, g, 1)
    assert np.linalg.norm(n - p) == pytest.approx(0.3) and np.linalg.norm(n - g) == pytest.approx(0.3)
    d, e = g - p, n - p
    assert d[0] * e[1] - d[1] * e[0] < 0  # below the line from pivot to goal
    np.testing.assert_allclose(h(p, p + [0.005, 0.0], 1), [0.0025, -0.3], atol=1e-4)  # matching: straight down
    batch = h(np.zeros((3, 2)), np.array([[0.4, 0.2], [0.0, 0.0], [2.0, 0.0]]), 1)
    np.testing.assert_allclose(batch[0], n)
    np.testing.assert_allclose(batch[2], [1.0, 0.0])  # out of reach: on the line


def test_follower_rejects_unsupported_starts_and_agents():
    two = route_from_dict({"name": "t", "holds": {"s": [0.0, 0.0], "t": [0.1, 0.0]},
                           "start": {"left_hand": "s", "right_hand": "t"}, "sequence": ["t"]})
    with pytest.raises(PlannerError, match="exactly one held effector"):
        RouteFollower(KinematicBody(chain4(), two), two, make_controller("gd"), 0)
    four, short = load_agent("four_limb"), load_route("short")
    with pytest.raises(PlannerError, match="alternates two effectors"):
        RouteFollower(KinematicBody(four, short), short, make_controller("gd", four), 0)


@pytest.mark.slow
def test_climb_cli_kinematic_standard_route(tmp_path):
    def run(name):
        out = tmp_path / name
        cmd = [sys.executable, "-m", "stick_mj", "climb", "--backend", "kinematic", "--agent", "chain4",
               "--controller", "nprs-gd", "--route", "standard", "--seed", "0", "--summary", str(out), "--quiet"]
        subprocess.run(cmd, check=True, capture_output=True, timeout=120)
        return json.loads(out.read_text())

    a, b = run("a.json"), run("b.json")
    for key in ("agent", "route", "controller", "backend", "seed", "reached_finish", "holds_total",
                "holds_reached", "ticks", "sim_time_s", "wall_time_s", "stuck_moves", "joint_limit_violations",
                "moves"):
        assert key in a
    assert a["reached_finish"] and a["holds_reached"] == a["holds_total"] == 35
    assert a["backend"] == "kinematic" and a["controller"] == "nprs-gd" and a["seed"] == 0
    for key in TIMING_FIELDS:
        a.pop(key), b.pop(key)
    assert a == b
