"""Honest reach: the inertia and swing-force maths against finite differences and MuJoCo, the
follower's move order, the verdicts on known geometry, determinism and the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.analysis.reach import analyse, least_fold, route_moves, swing_force
from stick_mj.climbers.follower import RouteFollower
from stick_mj.climbers.loop import run_climb
from stick_mj.infra.exceptions import PlannerError
from stick_mj.planning.planner import make_controller
from stick_mj.simulation.bodies import KinematicBody
from stick_mj.simulation.body import JointStep
from stick_mj.simulation.physics_body import PhysicsBody
from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.world.agents import chain4, two_arm
from stick_mj.world.grips import GRAVITY, GripLimits, body_weight, default_limits
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route, route_from_dict

# a horizontal reach of 0.618 m (the standard route's left2 -> left3) and a short one up
ROUTE = route_from_dict({
    "name": "two-moves",
    "holds": {"start": [0.0, -0.1], "o": [0.0, 0.0], "far": [-0.618034, 0.0], "near": [-0.5, 0.25]},
    "start": {"left_hand": "start"},
    "sequence": ["o", "far", "near"],
})


@settings(max_examples=20, deadline=None)
@given(st.sampled_from(["chain4", "two_arm"]), st.integers(0, 2**31))
def test_inertia_gradient_matches_finite_differences(name, seed):
    rooting = Rooting({"chain4": chain4, "two_arm": two_arm}[name](), "left_hand")
    q = np.random.default_rng(seed).uniform(-2, 2, rooting.n)
    eps = 1e-6
    fd = [(rooting.inertia(q + eps * e) - rooting.inertia(q - eps * e)) / (2 * eps) for e in np.eye(rooting.n)]
    np.testing.assert_allclose(rooting.inertia_gradient(q), fd, atol=1e-8)


@pytest.mark.parametrize("agent", [chain4(), two_arm()], ids=lambda a: a.name)
def test_inertia_about_the_pivot_is_mujocos(agent):
    """A rigid turn about the root hand is the root hinge alone: its diagonal of MuJoCo's mass
    matrix (less the hinge's armature) is the body's moment of inertia about the pivot, to the
    rods' thickness and the hands' own inertia (1.2e-4 kg m^2 in all)."""
    scene = build_scene(agent, ROUTE)
    data = mujoco.MjData(scene.model)
    rooting = Rooting(agent, agent.root)
    q = np.random.default_rng(3).uniform(rooting.lo.clip(-2, None), rooting.hi.clip(None, 2))
    scene.set_pose(data, rooting, q, np.zeros(2))
    mujoco.mj_forward(scene.model, data)
    mass = np.zeros((scene.model.nv, scene.model.nv))
    mujoco.mj_fullM(scene.model, data, mass)
    dof = scene.model.jnt_dofadr[scene.model.joint("root/rot").id]
    assert mass[dof, dof] - scene.model.dof_armature[dof] == pytest.approx(rooting.inertia(q), abs=2e-4)


def test_a_swinging_pose_loads_its_pin_as_the_swing_formula_says():
    """chain4 held straight, let go 35 degrees off hanging on a pin: MuJoCo's peak grip force at
    the bottom of the swing is F(q) of the module docstring (the servo keeps the pose nearly rigid)."""
    agent = chain4()
    tilt = math.radians(35)
    q = np.array([-math.pi / 2 + tilt, 0.0, 0.0, 0.0])
    weight = body_weight(agent)
    predicted = swing_force(Rooting(agent, "left_hand"), q, weight)
    assert weight < predicted < 1.46 * weight
    be = PhysicsBody(agent, ROUTE, SceneOptions(grip="pin", grip_force=10 * weight))
    be.reset("left_hand", q, {"left_hand": "start"})
    for _ in range(40):  # a swing's half period is about 0.6 s
        assert be.apply(JointStep(np.zeros(4)))
    assert be.monitor.summary()["peak_grip_force"] == pytest.approx(predicted, rel=0.05)


def test_swing_force_of_the_hanging_pose_is_the_weight_and_over_the_pivot_is_infinite():
    agent = chain4()
    rooting = Rooting(agent, "left_hand")
    weight = body_weight(agent)
    assert swing_force(rooting, np.array([-math.pi / 2, 0, 0, 0]), weight) == pytest.approx(weight)
    assert swing_force(rooting, np.array([math.pi / 2, 0, 0, 0]), weight) == math.inf
    # a rod on its end: m r^2 / I = 3/4 without the hands; the formula's factor stays below the point mass's 2
    q = np.array([-math.pi / 2 + 0.5, 0, 0, 0])
    assert weight < swing_force(rooting, q, weight) < weight * (3 - 2 * math.cos(0.5))
    assert GRAVITY == pytest.approx(9.81)


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(["chain4", "two_arm"]), st.integers(0, 2**31), st.sampled_from([0.0, 0.3, 0.55, 2.0]))
def test_the_wrist_swing_gradient_matches_finite_differences(name, seed, brake):
    """The swing objective's gradient, with and without the wrist's work, on hanging poses (where
    F is finite and the brake leaves energy: elsewhere F is flat)."""
    from stick_mj.analysis.reach import swing_objective

    agent = {"chain4": chain4, "two_arm": two_arm}[name]()
    rooting = Rooting(agent, "left_hand")
    weight = body_weight(agent)
    swing, gradient = swing_objective(rooting, weight, brake=brake)
    q = rooting.clamp(np.random.default_rng(seed).uniform(-1.0, 1.0, rooting.n) + np.r_[-math.pi / 2,
                                                                                      np.zeros(rooting.n - 1)])
    value = swing(q)
    if not weight + 1e-3 < value < 1e5:
        return
    eps = 1e-7
    fd = [(swing(q + eps * e) - swing(q - eps * e)) / (2 * eps) for e in np.eye(rooting.n)]
    np.testing.assert_allclose(gradient(q), fd, rtol=1e-4, atol=1e-5)
    assert value == swing_force(rooting, q, weight, brake=brake)
    assert value <= swing_force(rooting, q, weight)  # the wrist's work only lowers the bottom force


def test_the_wrist_s_work_brings_a_rigid_swing_past_its_limit_within_it():
    """A 0.5 m sideways move of two_arm (the standard route's square sides): the rigid swing to it
    needs ~24.5 N against the 24.3 N limit, with the 0.55 N m wrist's work ~21.6 N: a "wrist swing";
    with no wrist moment to work with, "no"; the other figures do not depend on the wrist."""
    route = route_from_dict({"name": "side", "holds": {"s": [0.0, 0.0], "t": [0.5, 0.0]},
                             "start": {"left_hand": "s"}, "sequence": ["t"]})
    agent = two_arm()
    limits = default_limits(agent)
    (plain,) = [m for m in analyse(agent, route, seed=0, starts=6) if m.distance > 0]
    (move,) = [m for m in analyse(agent, route, seed=0, starts=6, wrist=limits.torque) if m.distance > 0]
    assert (move.static_moment, move.swing_force, move.hanging_moment) == \
        (plain.static_moment, plain.swing_force, plain.hanging_moment)
    assert limits.force < move.swing_force < 1.02 * limits.force
    assert move.wrist_swing_force < 0.92 * limits.force
    assert move.verdict(limits) == "wrist swing" and plain.verdict(limits) == "no"
    assert move.verdict(GripLimits(torque=0.5 * limits.torque, force=limits.force)) == "no"  # more work than allowed


def test_route_moves_are_the_followers_moves():
    route = load_route("standard")
    agent = two_arm()
    follower = RouteFollower(KinematicBody(agent, route), route, make_controller("nprs-gd", agent), seed=0)
    assert run_climb(follower)["reached_finish"]
    moves = route_moves(agent, route)
    assert [(m.effector, m.hold) for m in follower.record.moves] == [(e, h) for e, _, _, h in moves]


def test_verdicts_on_a_long_horizontal_reach_and_a_short_one():
    agent = two_arm()
    moves = analyse(agent, ROUTE, seed=0, starts=6)
    by_hold = {m.hold: m for m in moves if m.distance > 0}
    far, near = by_hold["far"], by_hold["near"]
    # held out sideways: the COM cannot stay over the pivot; a swing would need more than 1.46 weights
    assert far.static_moment > 2.5
    assert far.verdict(default_limits(agent)) == "no"
    assert far.verdict(GripLimits(torque=5.0, force=100.0)) == "rest"
    assert far.verdict(GripLimits(torque=0.5, force=100.0)) == "swing"
    assert near.verdict(GripLimits(torque=5.0, force=0.5 * body_weight(agent))) == "no"  # not even hanging still
    assert near.static_moment < far.static_moment
    assert analyse(agent, ROUTE, seed=0, starts=6) == moves  # seeded: the same figures


def test_a_reach_up_past_the_pivot_is_a_mantle_for_a_body_that_folds_and_else_inverted():
    """0.37 m up and to the side of a two_arm hand (a random wall's first move): every pose that
    reaches it has the COM above the pivot, holdable only balanced on the grip's friction (no
    hanging pose, no swing: a swing's turning point is below the pivot's height). two_arm folds
    its COM onto its hand (elbows to pi), so it can mantle there; chain4's joint ranges keep its
    COM 10.5 cm from its hand: at rest only, inverted, and no way up to it."""
    route = route_from_dict({"name": "up", "holds": {"s": [0.0, 0.0], "up": [0.21, 0.31]},
                             "start": {"left_hand": "s"}, "sequence": ["up"]})
    agent = two_arm()
    (move,) = [m for m in analyse(agent, route, seed=0, starts=6) if m.distance > 0]
    limits = default_limits(agent)
    assert move.static_moment <= limits.torque and move.hanging_moment == math.inf
    assert move.swing_force == math.inf and move.fold_moment <= 1e-3 and move.verdict(limits) == "mantle"
    chain = chain4()
    (move,) = [m for m in analyse(chain, route, seed=0, starts=6) if m.distance > 0]
    limits = default_limits(chain)
    assert move.fold_moment == pytest.approx(body_weight(chain) * 0.1047, rel=0.01)
    assert move.verdict(limits) in ("inverted", "no") and move.verdict(limits) != "mantle"


def test_the_least_fold_is_the_hanging_climbers_fold():
    """``least_fold``: two_arm brings its COM onto its hand, chain4 no nearer than 10.5 cm; the
    climber's ``fold_pose`` finds a fold within 1 cm exactly where the least fold is that close."""
    from stick_mj.climbers.hanging_poses import fold_pose
    for agent, nearest in ((two_arm(), 0.0), (chain4(), 0.1047)):
        rooting = Rooting(agent, "left_hand")
        fold = least_fold(rooting, np.random.default_rng(0), 8)
        assert fold == pytest.approx(nearest, abs=1e-3)
        q = fold_pose(rooting, np.zeros(rooting.n), radius=0.01, rng=np.random.default_rng(0), starts=8)
        assert (q is not None) == (fold <= 0.01)


@pytest.mark.slow
def test_cli_writes_the_figures_and_rejects_bad_input(tmp_path):
    out = tmp_path / "reach.json"
    cli = [sys.executable, "-m", "stick_mj"]
    done = subprocess.run([*cli, "reach", "--route", "short", "--starts", "3", "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    figures = json.loads(out.read_text())
    assert sum(figures["counts"].values()) == len(figures["moves"]) == len(route_moves(two_arm(), load_route("short")))
    assert "moves at rest" in done.stdout.splitlines()[-1]
    summary = tmp_path / "climb.json"
    ran = subprocess.run([*cli, "climb", "--route", "short", "--grip", "hand", "--max-ticks", "400", "--quiet",
                          "--summary", str(summary)], capture_output=True, text=True, timeout=300)
    assert ran.returncode == 1 and summary.is_file(), ran.stderr  # 1: the climb stopped short of the finish
    done = subprocess.run([*cli, "reach", "--route", "short", "--starts", "3", "--climbed", str(summary), "--json",
                           str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    cells = json.loads(out.read_text())["climbs"]["hang"]
    assert len(cells) == len(figures["moves"]) and cells[0].startswith("done")
    assert done.stdout.splitlines()[-1].startswith("hang did ")
    bad = subprocess.run([*cli, "reach", "--route", "staircase", "--climbed", str(summary)], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "route='short'" in bad.stderr
    bad = subprocess.run([*cli, "reach", "--agent", "four_limb"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "effectors" in bad.stderr


def test_a_climb_summary_becomes_a_column_of_what_it_did_on_each_move(tmp_path):
    """The real climb's moves land on the table's, in order; the move it stopped on says why; a
    summary of another agent, route, grip or limits is refused in one line naming the field."""
    from stick_mj.analysis.reach import check_climb, climbed
    from stick_mj.commands.climb import climb
    from stick_mj.infra.exceptions import SummaryError

    agent, route = two_arm(), load_route("staircase")
    summary = climb(agent, route, "hang", seed=0, scene_options=SceneOptions(grip="hand"), max_ticks=400)
    limits = default_limits(agent)
    moves = analyse(agent, route, seed=0, starts=2)
    name, cells = climbed(moves, check_climb(summary, agent=agent, route=route, limits=limits, source="s.json"),
                          route=route, source="s.json")
    done = [m for m in summary["moves"] if m["reached"]]
    assert name == "hang" and 0 < len(done) < len(moves)
    assert cells[:len(done)] == [f"done ({m['ticks']} ticks)" for m in done]
    assert cells[len(done)].startswith("stopped (max_ticks, ") and set(cells[len(done) + 1:]) == {"-"}
    bad_fields = (("agent", "chain4", "agent"), ("route", "short", "route"), ("grip", "weld", "grip"),
                  ("grip_torque", 0.3, "grip_torque"), ("moves", [{"effector": "left_hand"}], r"moves\[0\]"),
                  ("moves", [{**done[0], "hold": "s5"}, done[0]], r"moves\[1\]"))
    for field, value, match in bad_fields:
        with pytest.raises(SummaryError, match=match) as error:
            checked = check_climb({**summary, field: value}, agent=agent, route=route, limits=limits, source="s.json")
            climbed(moves, checked, route=route, source="s.json")
        assert str(error.value).startswith("s.json: ") and "\n" not in str(error.value)


def test_search_box_narrows_finite_range_ends_by_the_inset_never_past_a_range_s_middle():
    """inset 0: the joint ranges themselves, a one-sided range included (its bound kept, not
    moved to 0); an inset moves each finite end inward, a narrow two-sided range to its middle."""
    from types import SimpleNamespace

    from stick_mj.analysis.reach import search_box

    rooting = SimpleNamespace(lo=np.array([-np.inf, 0.5, 0.0, 0.0]), hi=np.array([np.inf, np.inf, 3.0, 0.2]), n=4)
    assert search_box(rooting)[2] == [(None, None), (0.5, None), (0.0, 3.0), (0.0, 0.2)]
    lo, hi, bounds = search_box(rooting, 0.15)
    assert bounds == [(None, None), (0.65, None), (0.15, 2.85), (0.1, 0.1)]
    np.testing.assert_allclose(lo, [-math.pi, 0.65, 0.15, 0.1])
    np.testing.assert_allclose(hi, [math.pi, math.pi, 2.85, 0.1])


def test_a_route_the_follower_cannot_start_has_no_moves():
    route = route_from_dict({"name": "two", "holds": {"a": [0, 0], "b": [0.3, 0], "c": [0.3, 0.3]},
                             "start": {"left_hand": "a", "right_hand": "b"}, "sequence": ["c"]})
    with pytest.raises(PlannerError, match="exactly one held effector"):
        route_moves(two_arm(), route)
