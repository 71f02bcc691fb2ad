"""plan-route for two-effector agents: the move test's maths, the follower's order of a planned
sequence, refusals, and random two-effector walls."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.analysis.reach import route_moves
from stick_mj.planning import graph_search
from stick_mj.planning.graph_search import NoRoute, PlanOptions
from stick_mj.planning.grip_bounds import move_test, swing_force, swing_objective
from stick_mj.planning.route_search import plan_route, search_route
from stick_mj.planning.sequence_search import MoveTests, plan_sequence
from stick_mj.planning.walls import random_wall_plan, sequence_wall_options
from stick_mj.world.agents import chain4, two_arm
from stick_mj.world.grips import GripLimits, body_weight, default_limits
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import route_from_dict

ORIGIN = np.zeros(2)


def _wall(holds: dict, start: str = "a", name: str = "w") -> object:
    return route_from_dict({"name": name, "holds": holds, "start": {"left_hand": start}}, f"{name}.json", wall=True)


@settings(max_examples=20, deadline=None)
@given(st.sampled_from(["chain4", "two_arm"]), st.integers(0, 2**31))
def test_the_swing_gradient_about_a_point_matches_finite_differences(name, seed):
    agent = {"chain4": chain4, "two_arm": two_arm}[name]()
    rooting = Rooting(agent, "left_hand")
    rng = np.random.default_rng(seed)
    about = rng.uniform(-0.3, 0.3, 2)
    swing, gradient = swing_objective(rooting, body_weight(agent), about)
    q = rng.uniform(-2, 2, rooting.n)
    if swing(q) >= 1e6:  # the COM above the point: a flat wall, no gradient
        assert not gradient(q).any()
        return
    eps = 1e-6
    fd = [(swing(q + eps * e) - swing(q - eps * e)) / (2 * eps) for e in np.eye(rooting.n)]
    np.testing.assert_allclose(gradient(q), fd, rtol=1e-4, atol=1e-6)
    assert swing(q) == pytest.approx(swing_force(rooting, q, body_weight(agent), about=about))


def test_the_move_test_passes_a_short_hanging_move_and_fails_a_far_one_and_a_weak_grip():
    agent = two_arm()
    rooting = Rooting(agent, "left_hand")
    vertex = rooting.effector_vertex["right_hand"]
    limits, weight = default_limits(agent), body_weight(agent)
    shares = {"torque_share": 0.5, "force_share": 0.8, "clearance": 0.02, "starts": 6}
    near = move_test(rooting, vertex, goal=np.array([0.1, 0.05]), weight=weight, limits=limits,
                     rng=np.random.default_rng(0), **shares)
    assert near.doable and near.moment <= 0.5 * limits.torque + 1e-6
    assert weight - 1e-6 <= near.letgo_force <= 0.8 * limits.force + 1e-6  # a swing carries at least the weight
    far = move_test(rooting, vertex, goal=np.array([0.0, 0.5]), weight=weight, limits=limits,
                    rng=np.random.default_rng(0), **shares)
    assert not far.doable  # 0.5 m straight up: no hanging pose reaches it
    weak = GripLimits(torque=limits.torque, force=1.2 * weight)  # 0.8 of it is below the weight
    assert not move_test(rooting, vertex, goal=np.array([0.1, 0.05]), weight=weight, limits=weak,
                         rng=np.random.default_rng(0), **shares).doable


ZIGZAG = {"a": [0.0, 0.0], "b": [0.12, 0.08], "c": [0.0, 0.16], "d": [0.12, 0.24], "e": [0.0, 0.32],
          "high": [0.05, 0.9]}


def test_a_planned_sequence_is_moves_that_pass_the_test_in_the_followers_order():
    agent = two_arm()
    wall = _wall({k: v for k, v in ZIGZAG.items() if k != "high"})
    plan = plan_sequence(agent, wall)
    route = plan.route
    assert route.sequence[-1] == "e" and route.start == {"left_hand": "a"}
    assert len(plan.loads) == len(route.sequence) and plan.worst_load <= PlanOptions().force_share
    tests = MoveTests(agent, default_limits(agent), PlanOptions(), 0)
    moves = route_moves(agent, route)  # the follower's order, matches included
    assert len(moves) >= len(route.sequence)
    for reacher, pivot, hold, goal in moves:
        offset = np.subtract(route.position(goal), route.position(hold))
        assert tests(reacher, pivot, offset).doable, (reacher, pivot, hold, goal)
    assert plan_sequence(agent, wall).route == route  # seeded


def test_a_hold_out_of_hanging_reach_is_a_one_line_refusal(tmp_path):
    agent = two_arm()
    wall = _wall(ZIGZAG, name="gap")
    with pytest.raises(NoRoute, match=r"gap.json: no route to high whose every move holds within 0.5 of "
                                      r"grip_torque .* closest hold reached e \(held by .*\), 0.5\d\d m short"):
        plan_route(agent, wall)
    # a stronger grip does not make a 0.58 m reach up a hanging move: the refusal is the geometry's
    with pytest.raises(NoRoute):
        search_route(agent, wall, limits=GripLimits(torque=5.0, force=100.0))
    path = tmp_path / "gap.json"
    path.write_text(json.dumps(wall.to_dict() | {"sequence": []}))
    run = subprocess.run([sys.executable, "-m", "stick_mj", "plan-route", str(path), "--agent", "two_arm",
                          "-o", str(tmp_path / "r.json")], capture_output=True, text=True, timeout=300)
    last = run.stderr.strip().splitlines()[-1]  # after the progress line's updates (its last one unended)
    assert run.returncode == 2 and "stick-mj: error: " in last and "no route to high" in last, run.stderr
    assert "Traceback" not in run.stderr and not (tmp_path / "r.json").exists()
    # the route's grip limits: a grip whose force share is below the body's weight has no move at all
    path.write_text(json.dumps(_wall({k: v for k, v in ZIGZAG.items() if k != "high"}).to_dict() | {"sequence": []}))
    weak = subprocess.run([sys.executable, "-m", "stick_mj", "plan-route", str(path), "--agent", "two_arm",
                           "--grip-force", "18", "-o", str(tmp_path / "r.json")], capture_output=True, text=True,
                          timeout=300)
    assert weak.returncode == 2 and "grip_force 18 N: closest hold reached a" in weak.stderr, weak.stderr
    fine = subprocess.run([sys.executable, "-m", "stick_mj", "plan-route", str(path), "--agent", "two_arm",
                           "-o", str(tmp_path / "r.json")], capture_output=True, text=True, timeout=300)
    assert fine.returncode == 0 and json.loads((tmp_path / "r.json").read_text())["sequence"][-1] == "e", fine.stderr


def test_a_random_two_effector_wall_is_seeded_irregular_low_started_and_plan_route_finds_its_route(
        tmp_path, monkeypatch):
    agent = two_arm()
    w = sequence_wall_options(agent)
    assert w.density == pytest.approx(30, abs=2) and 0.09 <= w.spacing <= 0.11  # docs/mpc.md, Random walls
    wall, plan = random_wall_plan(agent, 11)
    xy = np.array(list(wall.holds.values()))
    assert xy[:, 1].max() <= 1.2 and xy[:, 0].min() >= -0.5 and xy[:, 0].max() <= 0.5
    gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) + np.eye(len(xy))
    assert gaps.min() >= w.spacing - 1e-3
    assert len(xy) == round(w.density * w.width * 1.2)
    (start,) = wall.start.values()
    assert wall.holds[start][1] <= xy[:, 1].min() + w.floor_band
    assert plan.route.sequence[-1] == max(wall.holds, key=lambda h: (wall.holds[h][1], h))
    again, _ = random_wall_plan(agent, 11)
    assert again == wall
    clock = itertools.count(0.0, 10.0)  # a host so loaded that every step of the search takes 10 s
    monkeypatch.setattr(graph_search, "time", types.SimpleNamespace(perf_counter=lambda: next(clock)))
    assert random_wall_plan(agent, 11)[0] == wall  # the wall's search is bounded in work, not time
    monkeypatch.undo()
    path = tmp_path / "wall.json"
    run = subprocess.run([sys.executable, "-m", "stick_mj", "random-wall", "--agent", "two_arm", "--seed", "11",
                          "-o", str(path)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    out = tmp_path / "route.json"
    run = subprocess.run([sys.executable, "-m", "stick_mj", "plan-route", str(path), "--agent", "two_arm",
                          "-o", str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert json.loads(out.read_text())["sequence"] == list(plan.route.sequence)


def test_chain4_hangs_lower_than_two_arm_so_its_walls_are_denser():
    up = {a.name: MoveTests(a, default_limits(a), PlanOptions(), 0).extent("left_hand")["up"]
          for a in (two_arm(), chain4())}
    assert 0.0 < up["chain4"] < up["two_arm"] < 0.4
    assert sequence_wall_options(chain4()).density > sequence_wall_options(two_arm()).density
    assert math.isclose(sequence_wall_options(chain4()).spacing, round(0.4 * up["chain4"], 3))
