"""The hanging climber: the balance map, the reaching pose's constraints, and honest physics
(the reach under a hand grip stays within the grip's force; a swing move is pumped by a bounded
wrist and caught at its turning point; an impossible move is refused)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.analysis.reach import swing_force
from stick_mj.climbers.follower import FollowOptions
from stick_mj.climbers.hanging import HangOptions
from stick_mj.climbers.hanging_poses import (
    Leg,
    balanced,
    closure_pose,
    com_angle,
    fold_pose,
    hanging_pose,
    min_jerk,
    swing_pose,
    towards,
)
from stick_mj.climbers.loop import Callback, Observer
from stick_mj.commands.climb import climb
from stick_mj.infra.exceptions import PlannerError
from stick_mj.simulation.body import JointStep, Swinging
from stick_mj.simulation.physics_body import PhysicsBody
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import chain4, two_arm
from stick_mj.world.grips import body_weight, default_limits
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route, route_from_dict

ORIGIN = np.zeros(2)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.floats(-0.05, 0.05), st.booleans())
def test_balanced_hangs_the_com_below_the_pivot_with_the_lever_arm_asked(seed, offset, above):
    """... or, ``above``, stands it over the pivot (a mantle)."""
    rooting = Rooting(two_arm(), "left_hand")
    q = np.random.default_rng(seed).uniform(-2, 2, rooting.n)
    b = balanced(rooting, q, offset, above)
    c = rooting.com(b, ORIGIN)
    r = float(np.hypot(*rooting.com(q, ORIGIN)))
    assert c[0] == pytest.approx(np.clip(offset, -r, r), abs=1e-9)
    assert (c[1] >= -1e-12) if above else (c[1] <= 1e-12)
    shape = ~rooting.first_joint  # a rigid turn: the shape is untouched
    np.testing.assert_array_equal(b[shape], q[shape])
    assert np.ptp(b[rooting.first_joint] - q[rooting.first_joint]) < 1e-12


def test_closure_pose_keeps_both_hands_on_and_moves_the_com_over():
    """A transfer's step (both hands on holds 0.2 m apart, the COM under the pivot): the pose it
    solves has the reaching hand on its hold and the COM's x 2 cm towards it, within 0.1 mm."""
    rooting = Rooting(two_arm(), "left_hand")
    vertex = rooting.effector_vertex["right_hand"]
    closure = np.array([0.2, 0.05])
    q = hanging_pose(rooting, vertex, closure, q_from=np.zeros(rooting.n), band=0.02, clearance=0.02,
                     rng=np.random.default_rng(0), starts=8)
    assert q is not None
    x = float(rooting.com(q, ORIGIN)[0])
    moved = closure_pose(rooting, q, vertex, closure, x + 0.02)
    assert np.linalg.norm(rooting.point(moved, ORIGIN, vertex) - closure) < 1e-4
    assert float(rooting.com(moved, ORIGIN)[0]) == pytest.approx(x + 0.02, abs=1e-4)
    np.testing.assert_array_equal(moved, rooting.clamp(moved))


def test_hanging_pose_meets_its_constraints_or_says_none():
    rooting = Rooting(two_arm(), "left_hand")
    vertex = rooting.effector_vertex["right_hand"]
    band = 0.02
    q = hanging_pose(rooting, vertex, np.array([0.1, -0.2]), q_from=np.zeros(rooting.n), band=band, clearance=0.05,
                     rng=np.random.default_rng(0), starts=4)
    assert q is not None
    np.testing.assert_allclose(rooting.point(q, ORIGIN, vertex), [0.1, -0.2], atol=1e-4)
    c = rooting.com(q, ORIGIN)
    assert abs(c[0]) <= band + 1e-6 and c[1] <= -0.05 + 1e-6
    assert not rooting.violations(q, 1e-6).any()
    # straight above the pivot at arm's length: the COM cannot hang below
    assert hanging_pose(rooting, vertex, np.array([0.0, 0.6]), q_from=np.zeros(rooting.n), band=band, clearance=0.05,
                        rng=np.random.default_rng(0), starts=4) is None


def test_a_standing_pose_holds_the_com_over_the_pivot_and_reaches_above_it():
    """``hanging_pose(above=True)``: the hand on a hold 0.4 m straight up (no hanging pose reaches
    it), the COM at least the clearance over the pivot and within the band of its vertical."""
    rooting = Rooting(two_arm(), "left_hand")
    vertex = rooting.effector_vertex["right_hand"]
    goal, band, clearance = np.array([0.05, 0.4]), 0.01, 0.05
    rng = np.random.default_rng(0)
    kw = {"q_from": np.zeros(rooting.n), "band": band, "clearance": clearance, "rng": rng, "starts": 8}
    assert hanging_pose(rooting, vertex, goal, **kw) is None
    q = hanging_pose(rooting, vertex, goal, **kw, above=True)
    assert q is not None
    np.testing.assert_allclose(rooting.point(q, ORIGIN, vertex), goal, atol=1e-4)
    c = rooting.com(q, ORIGIN)
    assert abs(c[0]) <= band + 1e-6 and c[1] >= clearance - 1e-6
    assert not rooting.violations(q, 1e-6).any()


def test_two_arm_folds_its_com_onto_the_hold_and_chain4_cannot():
    """The mantle's fold: two_arm's elbows fold to pi and bring its COM within 1 cm of the holding
    hand; chain4's joint ranges keep its COM at least 10 cm away (so it cannot mantle)."""
    rooting = Rooting(two_arm(), "left_hand")
    start = np.array([-1.6, 0.5, -1.5, 0.5])
    q = fold_pose(rooting, start, radius=0.01, rng=np.random.default_rng(0), starts=8)
    assert q is not None
    assert float(np.hypot(*rooting.com(q, ORIGIN))) <= 0.01 + 1e-6
    assert not rooting.violations(q, 1e-6).any()
    chain = Rooting(chain4(), "left_hand")
    assert fold_pose(chain, np.zeros(chain.n), radius=0.01, rng=np.random.default_rng(0), starts=8) is None
    near = fold_pose(chain, np.zeros(chain.n), radius=0.11, rng=np.random.default_rng(0), starts=8)
    assert near is not None and float(np.hypot(*chain.com(near, ORIGIN))) >= 0.1


def test_a_leg_keeps_its_turn_where_the_com_is_too_close_to_the_pivot_to_point_anywhere():
    """``Leg.pose``: inside ``balance_span`` the balanced pose; outside, the shape turned rigidly
    (never the ill-conditioned balance), from the turn of the span's end kept at the leg's end
    to the balanced angle at the edge, meeting it there with its rate (no step in the body's
    turn rate, which a wrist cannot make)."""
    rooting = Rooting(two_arm(), "left_hand")
    first = rooting.first_joint
    hang = balanced(rooting, np.array([-1.6, 0.5, -1.5, 0.5]))
    fold = np.array([-1.0, math.pi, 2.0, math.pi])
    leg = Leg(hang, fold, 0.0, 0.0, 100, "below", (0.0, 0.8))
    np.testing.assert_allclose(leg.pose(rooting, 0.5), balanced(rooting, leg.shape(0.5)))
    at_end = leg.pose(rooting, 0.8)
    for s in (0.85, 0.9, 1.0):
        turn = leg.pose(rooting, s) - leg.shape(s)
        np.testing.assert_allclose(turn, turn[first][0] * first, atol=1e-12)  # rigid
    kept = (at_end - leg.shape(0.8))[first][0]
    np.testing.assert_allclose(leg.pose(rooting, 1.0), leg.shape(1.0) + kept * first, atol=1e-12)
    h = 1e-5
    np.testing.assert_allclose(leg.pose(rooting, 0.8 + h), at_end, atol=1e-4)
    inside = (leg.pose(rooting, 0.8)[0] - leg.pose(rooting, 0.8 - h)[0]) / h
    outside = (leg.pose(rooting, 0.8 + h)[0] - leg.pose(rooting, 0.8)[0]) / h
    assert outside == pytest.approx(inside, rel=0.02, abs=0.02)
    raw = Leg(hang, fold, 0.0, 0.0, 100, None)
    np.testing.assert_array_equal(raw.pose(rooting, 0.3), raw.shape(0.3))


@pytest.mark.slow
def test_a_mantle_stands_over_the_hold_and_reaches_the_one_above_within_the_grip_limits():
    """two_arm on the ``mantle`` route's first move (0.38 m up: stick-mj reach says "mantle"):
    it folds over its hold, turns over the top and stands on it, the COM over the hand, reaches
    the hold above and takes it; no grip force or moment passes its limit, nothing breaks or
    falls. chain4 cannot fold (its joint ranges) and refuses the move, naming the mantle."""
    agent = two_arm()
    limits = default_limits(agent)
    standing = []

    def observe(follower):
        be = follower.body
        if follower.mantle and len(be.grips()) == 1:
            standing.append(float(be.com()[1] - be.effector_position(be.rooting.pivot)[1]))

    summary = climb(agent, load_route("mantle"), "hang", scene_options=SceneOptions(grip="hand"),
                    max_ticks=1100, observers=[Callback(observe)])
    assert summary["moves"][0]["reached"], summary.get("reason")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert summary["peak_grip_force"] <= limits.force
    assert summary["peak_grip_moment"] <= limits.torque + 1e-6
    assert min(standing) < -0.1 and max(standing) > 0.05  # from hanging below to standing over it
    refused = climb(chain4(), load_route("mantle"), "hang", scene_options=SceneOptions(grip="hand"),
                    max_ticks=1100, controller_overrides={"starts": 4})
    assert refused["holds_reached"] == 0
    assert "no mantle either" in refused["reason"]
    assert refused["grip_breaks"] == 0 and refused["falls"] == 0


def test_min_jerk_starts_and_ends_at_rest():
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(2.0) == 1.0
    eps = 1e-6
    assert (min_jerk(eps) - min_jerk(0.0)) / eps < 1e-6
    assert (min_jerk(1.0) - min_jerk(1.0 - eps)) / eps < 1e-6


def test_a_hanging_servo_limits_the_shape_s_acceleration_not_the_body_s_turn():
    """Once the body hangs, a turn of every chain by the same angle (gravity's business) passes
    whole; a change of shape is still held to the acceleration limit."""
    def started() -> PhysicsBody:
        be = PhysicsBody(two_arm(), load_route("staircase"), SceneOptions(grip="hand"))
        be.reset("left_hand", np.array([-1.9, 0.6, -1.6, 0.6]), {"left_hand": "start"})
        return be

    be = started()
    be.let_hang()
    servo, first = be.servo, be.rooting.first_joint
    before = servo.q_ref.copy()
    servo.move(0.5 * first, max_change=1e-3)  # a rigid turn of 0.5 rad in one tick
    np.testing.assert_allclose(servo.q_ref - before, 0.5 * first, atol=1e-12)
    before = servo.q_ref.copy()
    servo.move(0.3 * first + 0.2 * ~first, max_change=1e-3)  # the same with a shape change
    np.testing.assert_allclose((servo.q_ref - before)[first], 0.3, atol=1e-12)
    np.testing.assert_allclose((servo.q_ref - before)[~first], 1e-3, atol=1e-12)
    held = started().servo
    before = held.q_ref.copy()
    held.move(0.5 * first, max_change=1e-3)  # not hanging: the body's angle is the servo's, limited too
    np.testing.assert_allclose(held.q_ref - before, 1e-3 * first, atol=1e-12)


@pytest.mark.parametrize("bad", [{"rate": 0.0}, {"margin": 1.5}, {"clearance": -1.0}, {"starts": -1},
                                 {"transfer": 1}, {"transfer_speed": 0.0}, {"transfer_load": 1.5},
                                 {"transfer_slack": math.nan},
                                 {"rate": math.nan}, {"starts": True}, {"approach_gain": 0.0},
                                 {"approach_gain": 2.0}, {"pump_share": 1.5}, {"pump_band": 0.0},
                                 {"swing": 1}, {"swing_margin": 0.0}])
def test_bad_options_are_one_line_errors(bad):
    with pytest.raises(PlannerError, match=next(iter(bad))):
        HangOptions(**bad)


@pytest.mark.slow
def test_the_short_route_under_a_hand_grip_swings_to_a_hold_the_kinematic_body_cannot_reach():
    """two_arm on the short route: start -> o is a hanging reach; o -> a needs a lever arm the
    hand grip cannot hold at rest and a swing whose COM is 7.8 cm from the pivot (refused with
    swing_radius 0.1, taken at swing_radius_least 0.07; the swing search found it from 1 start in
    256 before the below-pivot row):
    done within both limits. The kinematic body, which has no dynamics, refuses the swing."""
    agent = two_arm()
    summary = climb(agent, load_route("short"), "hang", scene_options=SceneOptions(grip="hand"))
    limits = default_limits(agent)
    assert summary["reached_finish"], summary.get("reason")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert summary["peak_grip_force"] <= limits.force
    assert summary["peak_grip_moment"] <= limits.torque + 1e-6
    kinematic = climb(agent, load_route("short"), "hang", backend="kinematic", max_ticks=2000)
    assert kinematic["holds_reached"] >= 1 and "needs a swing, and the kinematic body" in kinematic["reason"]


@pytest.mark.slow
@pytest.mark.parametrize("make_agent", [two_arm, chain4])
def test_the_hanging_climber_climbs_the_staircase_under_the_hand_grip(make_agent):
    """Every move of the staircase is one the reach analysis allows: 9/9 holds, nothing breaks,
    nothing falls, the moment and the force on the holds within the grip's limits."""
    agent = make_agent()
    summary = climb(agent, load_route("staircase"), "hang", scene_options=SceneOptions(grip="hand"), max_ticks=4000)
    limits = default_limits(agent)
    assert summary["reached_finish"], summary.get("reason")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert summary["peak_grip_moment"] <= limits.torque + 1e-6
    assert summary["peak_grip_force"] <= limits.force


def _route(*holds: tuple[str, float, float]):
    """A route from the standard start up to ``o`` and on through ``holds``."""
    return route_from_dict({"name": "test", "holds": {"start": [0.0, -0.1], "o": [0.0, 0.0],
                                                       **{h: [x, y] for h, x, y in holds}},
                            "start": {"left_hand": "start"}, "sequence": ["o", *(h for h, _, _ in holds)]})


def test_towards_keeps_the_chains_on_one_branch():
    """A body turned by nearly pi: wrapping each chain's angle alone puts one of them a whole turn
    the other way (a junction 2 pi off); the body's turn is one turn."""
    rooting = Rooting(two_arm(), "left_hand")
    first = rooting.first_joint
    q = np.array([0.0, 0.3, 0.2, 0.1])
    want = q + 3.1 * first + np.array([0.0, 0.0, 0.1, 0.0])  # turn 3.1, the second chain 0.1 more
    d = towards(rooting, want, q)
    np.testing.assert_allclose(d, [3.1, 0.0, 3.2, 0.0], atol=1e-12)


def test_a_braking_wrist_lowers_the_swing_force_by_its_work():
    """``brake = 0`` is the rigid-swing formula; a brake takes ``brake * theta`` of the energy."""
    agent = two_arm()
    rooting = Rooting(agent, "left_hand")
    weight = body_weight(agent)
    q = balanced(rooting, np.array([-1.9, 0.6, -1.6, 0.6]), 0.08)
    theta, r = com_angle(rooting.com(q, ORIGIN), ORIGIN)
    inertia = float(rooting.inertia(q))
    mass = weight / 9.81
    assert swing_force(rooting, q, weight) == pytest.approx(weight * (1 + 2 * mass * r * r * (1 - math.cos(theta))
                                                                       / inertia))
    braked = weight + 2 * mass * r * (weight * r * (1 - math.cos(theta)) - 0.2 * theta) / inertia
    assert swing_force(rooting, q, weight, brake=0.2) == pytest.approx(braked)
    assert swing_force(rooting, q, weight, brake=100.0) == pytest.approx(weight)  # all of it: at rest below


def test_a_swing_pose_reaches_the_hold_within_both_forces():
    agent = two_arm()
    rooting = Rooting(agent, "left_hand")
    vertex = rooting.effector_vertex["right_hand"]
    weight, limits = body_weight(agent), default_limits(agent)
    goal = np.array([0.4, 0.0])  # stick-mj reach: a swing, not at rest (0.98 N m)
    kw = {"q_from": np.array([-1.9, 0.6, -1.6, 0.6]), "weight": weight, "force": limits.force,
          "brake": 0.8 * limits.torque, "starts": 8}
    q = swing_pose(rooting, vertex, goal, **kw, rng=np.random.default_rng(0), radius=0.05)
    assert q is not None
    np.testing.assert_allclose(rooting.point(q, ORIGIN, vertex), goal, atol=1e-4)
    r = float(np.hypot(*rooting.com(q, ORIGIN)))
    assert r >= 0.05 - 1e-6  # gravity's moment steers the swing
    # no pose reaches the hold with the COM further out than the least force's pose within the forces
    assert swing_pose(rooting, vertex, goal, **kw, rng=np.random.default_rng(0), radius=r + 0.02) is None
    assert swing_force(rooting, q, weight) <= limits.force + 1e-6
    assert swing_force(rooting, q, weight, about=goal, brake=0.8 * limits.torque) <= limits.force + 1e-6
    assert abs(rooting.com(q, ORIGIN)[0]) * weight > limits.torque  # out of static reach indeed


@pytest.mark.slow
def test_a_swing_move_is_pumped_and_caught_on_its_hold_within_the_grip_limits():
    """two_arm: o -> w1 (0.38 m level) is out of static reach but within a swing's. The wrist pumps
    the swing with at most grip_torque, so the energy rises no faster than ``grip_torque |w|``
    (and does reach its target); the hand is caught on the hold at the turning point; no grip
    force or moment passes its limit, nothing breaks or falls."""
    agent = two_arm()
    limits = default_limits(agent)
    pump = []

    def observe(follower):
        sw = follower.swing
        if sw is not None and sw.pumping:
            pump.append((sw.energy, sw.omega, sw.energy_target))

    summary = climb(agent, _route(("w1", 0.38, 0.0)), "hang", scene_options=SceneOptions(grip="hand"),
                    max_ticks=3000, observers=[Callback(observe)])
    assert summary["reached_finish"], summary.get("reason")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert summary["peak_grip_force"] <= limits.force
    assert summary["peak_grip_moment"] <= limits.torque + 1e-6
    assert len(pump) > 50  # it was a swing: the pump ran for a second or more
    energy, omega, target = np.array(pump).T
    dt = agent.control_dt
    supplied = np.cumsum(limits.torque * np.abs(omega) * dt)  # the most a grip_torque wrist can put in
    gained = energy - energy[0]
    assert (gained <= supplied * 1.1 + 0.02).all()
    assert energy.max() >= 0.9 * target[0]


@pytest.mark.slow
def test_a_hand_takes_its_hold_only_where_letting_go_swings_within_the_grip():
    """chain4 on the swing route: its hand came within the reach tolerance of ``w2`` three ticks
    before its planned pose, in a pose whose swing after letting go (24.5 N by the braked bound)
    passed the grip's 24.3 N. Every grasp that lets go of the pivot now lets go into a swing within
    ``grip_force``, and the peak force stays under it."""
    agent = chain4()
    limits, weight = default_limits(agent), body_weight(agent)
    brake = HangOptions().pump_share * limits.torque
    bounds = []

    class Judge(Observer):
        """At each let-go, the least grip force of the swing about the hold that is left."""

        def happened(self, climber, events):
            if any(e.kind == "release" for e in events):
                body = climber.body
                q, _ = body.actual_pose()
                bounds.append(swing_force(body.rooting, q, weight, about=np.zeros(2), brake=brake))

    summary = climb(agent, load_route("swing"), "hang", scene_options=SceneOptions(grip="hand"), max_ticks=900,
                    observers=[Judge()])
    assert summary["holds_reached"] >= 3, summary.get("reason")  # past w2
    assert len(bounds) >= 5 and max(bounds) <= limits.force
    assert summary["peak_grip_force"] <= limits.force and summary["grip_breaks"] == 0


@pytest.mark.slow
def test_a_mantle_to_a_hold_off_to_the_side_transfers_with_both_hands_on():
    """Standing over ``o``, the hold 0.25 m right and 0.35 m up (random wall 4's mantle) swings the
    body 28-33 N about it once ``o`` is let go: refused without the transfer. With it, both holds
    are held while the COM moves over, the old hold is let go into a swing within ``grip_force``,
    and no grip force or moment passes its limit."""
    agent = two_arm()
    limits = default_limits(agent)
    both = []

    def observe(follower):
        if follower.transferring and len(follower.body.grips()) == 2:
            both.append(follower.body.time)

    route = _route(("m", 0.25, 0.345))
    refused = climb(agent, route, "hang", scene_options=SceneOptions(grip="hand"), max_ticks=3000,
                    controller_overrides={"transfer": False})
    assert refused["holds_reached"] == 1 and "no mantle either" in refused["reason"]
    summary = climb(agent, route, "hang", scene_options=SceneOptions(grip="hand"), max_ticks=3000,
                    observers=[Callback(observe)])
    assert summary["reached_finish"], summary.get("reason")
    assert len(both) > 10  # a transfer: both hands on for a while
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert summary["peak_grip_force"] <= limits.force and summary["peak_grip_moment"] <= limits.torque + 1e-6


def test_a_hold_beyond_the_body_is_refused_without_a_pose_search():
    """Refused from the distance alone, saying so (a pose search would fail without that reason);
    how long the refusal takes is scripts/bench_refusal.py's figure (docs/speed.md)."""
    summary = climb(two_arm(), _route(("far", 50.0, 50.0)), "hang", backend="kinematic", max_ticks=2000)
    assert summary["holds_reached"] == 1 and "beyond the body's reach (0.800 m" in summary["reason"]


def test_a_path_longer_than_the_move_budget_is_refused_with_why():
    """Under a grip of next to no moment the wrist turns the body so slowly that the path outlasts
    the move's budget: refused at once, saying so (it waited out the budget without a reason)."""
    summary = climb(two_arm(), load_route("staircase"), "hang",
                    scene_options=SceneOptions(grip="hand", grip_torque=1e-9))
    assert summary["holds_reached"] == 0 and "over the move budget of" in summary["reason"]
    assert summary["ticks"] < 100


@pytest.mark.slow
def test_the_wait_for_a_swing_to_die_down_is_not_counted_against_the_move():
    """On the traverse each swing's catch leaves the body swinging, and the next move waits up to
    settle_ticks (151 ticks of 237 on t1's matching move): a budget that every move's own ticks
    fit (230) but not with that wait finishes, where it was 'stuck' at t1."""
    summary = climb(two_arm(), load_route("traverse"), "hang", scene_options=SceneOptions(grip="hand"),
                    follow_options=FollowOptions(move_budget=230))
    assert summary["reached_finish"], summary.get("reason")


def test_a_swing_move_is_refused_on_the_kinematic_body():
    """The kinematic body has no dynamics: a swing move is refused with that reason."""
    agent = two_arm()
    kinematic = climb(agent, _route(("w1", 0.38, 0.0)), "hang", backend="kinematic", max_ticks=2000)
    assert kinematic["holds_reached"] == 1
    assert "needs a swing, and the kinematic body has no dynamics" in kinematic["reason"]


@pytest.mark.slow
def test_a_move_no_grip_can_do_is_refused_in_physics():
    """A hold no swing reaches within grip_force (0.3 m right, 0.3 m up: stick-mj reach says "no")
    is refused, naming both the hanging pose and the swing."""
    agent = two_arm()
    summary = climb(agent, _route(("n", 0.3, 0.3)), "hang", scene_options=SceneOptions(grip="hand"),
                    max_ticks=2000, controller_overrides={"starts": 4})
    assert summary["holds_reached"] == 1
    assert summary["reason"].startswith("stuck: no hanging pose puts right_hand on hold n")
    assert "no swing reaches it" in summary["reason"]
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0


@pytest.mark.parametrize("pivot", ["left_hand", "right_hand"])
@pytest.mark.parametrize("make_agent", [two_arm, chain4])
def test_the_wrist_torque_turns_a_hanging_body_counterclockwise_with_that_force(make_agent, pivot):
    """``wrist_torque(u)``: the pivot wrist's actuator puts ``u`` on the body (its sign in the
    pivot chain's absolute angle whichever the wrist's own direction, on the model's root hand
    and on the other one), so a positive torque turns a hanging body's COM towards +x; the
    kinematic body refuses it."""
    agent = make_agent()
    be = PhysicsBody(agent, load_route("staircase"), SceneOptions(grip="hand"))
    rooting = be.rooting_at(pivot)
    be.reset(pivot, balanced(rooting, np.zeros(rooting.n) - 1.5 * rooting.first_joint), {pivot: "start"})
    be.let_hang()
    start = com_angle(be.com(), be.effector_position(pivot))[0]
    actuator = be.servo.wrist(pivot)[0]
    _, _, _, sign = be.servo.wrist_drive(be.rooting)
    for _ in range(10):
        be.wrist_torque(0.3)
        be.apply(JointStep(np.zeros(rooting.n)))
        assert sign * be.data.actuator_force[actuator] == pytest.approx(0.3, abs=0.02)
    assert com_angle(be.com(), be.effector_position(pivot))[0] > start + 0.01
    from stick_mj.simulation.bodies import KinematicBody
    assert isinstance(be, Swinging) and not isinstance(KinematicBody(agent, load_route("staircase")), Swinging)


@pytest.mark.slow
def test_the_last_centimetres_go_round_a_joint_at_its_range():
    """two_arm's first move on the standard route (0.1 m straight up) at ``grip_torque`` 5 N m:
    the path ends with the reaching arm's elbow at its range, the wrist holding the planned angle;
    the approach moves the other joints (the chains' relative turn included) and the hand takes
    its hold (the clamped step left it 2.7 cm off, and the move timed out)."""
    summary = climb(two_arm(), load_route("standard"), "hang",
                    scene_options=SceneOptions(grip="hand", grip_torque=5.0), max_ticks=600)
    assert summary["holds_reached"] >= 1, summary.get("reason")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0


@pytest.mark.slow
def test_a_grip_without_moment_refuses_a_mantle():
    """At ``grip_torque = 0`` (a pin's moment) nothing can stand over a hold: the standard route's
    ``o -> left1`` (a mantle at the default grip) is refused with its reason, nothing breaks or
    falls (mantling there, the body fell off its hold)."""
    summary = climb(two_arm(), load_route("standard"), "hang", scene_options=SceneOptions(grip="hand", grip_torque=0.0),
                    max_ticks=2000, controller_overrides={"starts": 4})
    assert summary["holds_reached"] == 1
    assert summary["reason"].startswith("stuck: no hanging pose puts left_hand on hold left1")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0


@pytest.mark.slow
def test_a_small_grip_moment_stands_a_mantle_without_toppling():
    """At ``grip_torque = 0.25`` N m the wrist can correct a lever arm of 1.2 cm. Standing up over
    ``left1`` (the standard route's mantle), a wrist that damped the body's own rate let it lag the
    turning reference by 1.5 cm, then 6.7 cm: it toppled and fell. Damping the rate's error, the
    lever arm stays within the correctable band and the hand takes ``left1``."""
    lever = []

    def observe(follower):
        be = follower.body
        if follower.mantle and follower.leg == 2 and len(be.grips()) == 1:
            lever.append(abs(float(be.com()[0] - be.effector_position(be.rooting.pivot)[0])))

    route = route_from_dict({"name": "test", "holds": {"start": [0.0, -0.1], "o": [0.0, 0.0],
                                                       "left1": [-0.190983, 0.587785]},
                             "start": {"left_hand": "start"}, "sequence": ["o", "left1"]})
    summary = climb(two_arm(), route, "hang", scene_options=SceneOptions(grip="hand", grip_torque=0.25),
                    max_ticks=3000, observers=[Callback(observe)])
    assert summary["reached_finish"], summary.get("reason")
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0
    assert lever and max(lever) < 0.8 * 0.25 / body_weight(two_arm())


@pytest.mark.slow
def test_a_kinematic_mantle_needs_no_more_grip_moment_than_the_hand_has(tmp_path):
    """The mantle's fold, turn over the top and stand, timed so the body's turn needs at most
    ``turn_share`` of ``grip_torque`` at the wrist: a perfect tracker of the kinematic plan
    (stick-mj check's inverse dynamics) puts no more than ``grip_torque`` on the hold until the
    grasp (after it the body must swing to its new balance, which a kinematic plan cannot show).
    Before the timing, the balanced angle turned at up to 2.5 rad/s through the fold and a
    perfect tracker needed 0.8-3.9 N m."""
    from stick_mj.analysis.plan_files import read_plan
    from stick_mj.analysis.plausibility import ideal_torques, planned_trajectory
    from stick_mj.commands.climb import ClimbOutputs
    from stick_mj.simulation.scene import build_scene

    route = route_from_dict({"name": "test", "holds": {"start": [0.0, -0.1], "o": [0.0, 0.0], "up": [0.0, 0.38]},
                             "start": {"left_hand": "start"}, "sequence": ["o", "up"]})
    path = tmp_path / "plan.json"
    summary = climb(two_arm(), route, "hang", backend="kinematic", outputs=ClimbOutputs(plan=path), max_ticks=3000)
    assert summary["reached_finish"], summary.get("reason")
    plan = read_plan(path)
    scene = build_scene(plan.agent, plan.route, SceneOptions(grip="hand"))
    q, qpos = planned_trajectory(plan, scene)
    moment = ideal_torques(plan, scene, qpos)[2].max(axis=1)
    mantle = plan.moves()[1]  # o -> up (move 0 is start -> o)
    assert mantle.hold == "up" and mantle.end_tick - mantle.start_tick > 100
    # the mantle's path starts once the body has turned to its balance about o (a few clamped
    # ticks); the moment's acceleration is a central difference, so one tick after that
    turning = np.abs(np.diff(q[:, 0]))[mantle.start_tick:] > 1e-3
    begins = mantle.start_tick + int(np.argmin(turning)) + 1
    assert begins < mantle.start_tick + 10
    assert moment[begins:mantle.end_tick - 1].max() <= scene.grip_limits.torque
