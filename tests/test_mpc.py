"""The model-predictive climber: options, what it refuses, and honest climbs in MuJoCo."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from stick_mj.climbers.follower import FollowOptions
from stick_mj.climbers.mpc import MpcFollower, MpcOptions
from stick_mj.climbers.registry import climber_options, make_body
from stick_mj.commands.climb import climb
from stick_mj.infra.exceptions import PlannerError
from stick_mj.simulation.bodies import KinematicBody
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import two_arm
from stick_mj.world.routes import load_route

ENV = {**os.environ, "MUJOCO_GL": "egl"}
CLI = [sys.executable, "-m", "stick_mj"]


@pytest.mark.parametrize("field, value", [("horizon", 0.0), ("samples", 3), ("knots", 1), ("margin", 1.0),
                                          ("noise", float("nan")), ("replan_ticks", True), ("w_grip", -1.0),
                                          ("track_tolerance", 0.0)])
def test_bad_options_are_one_line_errors(field, value):
    with pytest.raises(PlannerError, match=field):
        MpcOptions(**{field: value})


def test_options_come_from_the_climb_settings():
    assert climber_options("mpc", two_arm(), {"samples": 8}) == MpcOptions(samples=8)
    with pytest.raises(PlannerError, match="not an option of the mpc controller"):
        climber_options("mpc", two_arm(), {"speed": 1})


def test_the_kinematic_body_is_refused():
    route = load_route("short")
    with pytest.raises(PlannerError, match="physics backend"):
        MpcFollower(KinematicBody(two_arm(), route), route, 0)


def test_a_coarse_planning_step_keeps_the_checks_exact():
    """The plan rolls out at ``plan_timestep``, the grasp's and let-go's checks at the body's step;
    the knots' spline is ``np.interp``'s, for every candidate at once."""
    route = load_route("staircase")
    body = make_body("physics", two_arm(), route, scene_options=SceneOptions(grip="hand"))
    follower = MpcFollower(body, route, 0, FollowOptions(), MpcOptions(plan_timestep=0.004, samples=6))
    assert follower.rollouts.model.opt.timestep == 0.004
    assert follower.checks.model.opt.timestep == body.model.opt.timestep == 0.002
    knots = np.random.default_rng(0).standard_normal((6, follower.mpc.knots, body.model.nu))
    plan, check = follower._controls(knots, follower.rollouts), follower._controls(knots, follower.checks)
    assert plan.shape == (6, 150, body.model.nu) and check.shape == (6, 300, body.model.nu)
    assert np.array_equal(plan, check[:, 1::2])  # the same spline at every other step
    times = 0.002 * np.arange(1, 301)
    interp = [[np.interp(times, follower.knot_times, k[:, a]) for a in range(body.model.nu)] for k in knots]
    assert np.array_equal(check, np.transpose(interp, (0, 2, 1)))
    same = MpcFollower(body, route, 0, FollowOptions(), MpcOptions(samples=6))
    assert same.checks is same.rollouts  # at the body's step one batch does both


def test_a_plan_past_the_limit_is_refused_and_with_none_within_it_the_body_backs_off():
    """A candidate whose rollout takes a grip past ``1 - limit_margin`` of its limit is infeasible
    however cheap; when every candidate is, the least load is played and replanned at every tick."""
    route = load_route("short")
    body = make_body("physics", two_arm(), route, scene_options=SceneOptions(grip="hand"))
    follower = MpcFollower(body, route, 0, FollowOptions(), MpcOptions(samples=4))
    cost = np.array([0.0, 1.0, 2.0, 3.0])
    assert follower._choose(cost, np.array([0.96, 0.94, 0.5, 1.2])) == 1
    assert not follower._recovering and follower.recoveries == 0
    assert follower._choose(cost, np.array([0.99, 1.3, 0.97, 1.1])) == 2
    assert follower._recovering and follower.recoveries == 1


def test_a_grip_loaded_near_its_limit_is_recovered_at_every_tick():
    """Hanging at rest under a force limit just above the body's weight, no plan keeps the grip
    within ``1 - limit_margin`` of it: every replan is a recovery (the least load), made at every
    tick, and the body holds on (no break) instead of pushing on with the cheapest plan."""
    from stick_mj.climbers.loop import run_climb
    from stick_mj.world.grips import body_weight

    route = load_route("short")
    weight = body_weight(two_arm())
    body = make_body("physics", two_arm(), route,
                     scene_options=SceneOptions(grip="hand", grip_force=weight / 0.97))
    follower = MpcFollower(body, route, 0, FollowOptions(), MpcOptions(samples=8))
    s = run_climb(follower, max_ticks=6)
    assert follower.recoveries == 6 and follower._replan_after == 1
    assert s["grip_breaks"] == 0 and s["peak_grip_force"] < s["grip_force"]


def test_the_nominal_goes_on_with_the_plan_being_played_to_the_bit():
    """Candidate 0 of a replan is the plan the body plays (its own spline from where it is, not the
    re-knotted nominal): its rollout is the body's next ticks to the last bit, so a plan kept
    feasible stays a feasible candidate."""
    from stick_mj.climbers.loop import run_climb

    route = load_route("staircase")
    body = make_body("physics", two_arm(), route, scene_options=SceneOptions(grip="hand"))
    follower = MpcFollower(body, route, 0, FollowOptions(), MpcOptions(samples=4))
    run_climb(follower, max_ticks=4)  # a replan at tick 3: the nominal is 1 tick into its plan
    assert follower._continues() and follower._plan_steps > 0
    follower.rollouts.sync(body.model)
    going_on = follower._controls(follower._candidates(), follower.rollouts, continued=True)
    predicted = follower.rollouts.run(body.data, going_on).qpos[0]
    follower._since_plan = -100  # no replan for the ticks compared
    for tick in range(1, 3):
        assert body.apply(follower.tick())
        assert np.array_equal(body.data.qpos, predicted[tick * body.substeps - 1])


@pytest.mark.slow
def test_two_arm_climbs_under_the_hand_grip_within_its_limits():
    """The staircase's first holds under the honest grip, every grip within its force limit, and
    the same seed gives the same summary."""
    kwargs = dict(seed=0, max_ticks=500, scene_options=SceneOptions(grip="hand"), follow_options=FollowOptions())
    a = climb(two_arm(), load_route("staircase"), "mpc", **kwargs)
    assert a["holds_reached"] >= 2, a["reason"]
    assert a["grip_breaks"] == 0 and a["falls"] == 0
    assert a["peak_grip_force"] <= a["grip_force"]
    assert a["mpc_rollout_steps"] > 0
    b = climb(two_arm(), load_route("staircase"), "mpc", **kwargs)
    clock = ("wall_time_s", "mpc_rollout_wall_s")
    assert {k: v for k, v in a.items() if k not in clock} == {k: v for k, v in b.items() if k not in clock}


@pytest.mark.slow
def test_cli_climbs_with_mpc_and_writes_its_summary(tmp_path):
    summary = tmp_path / "s.json"
    run = subprocess.run([*CLI, "climb", "--route", "short", "--grip", "hand", "--controller", "mpc",
                          "--max-ticks", "30", "--quiet", "--summary", str(summary)],
                         env=ENV, capture_output=True, text=True, timeout=300)
    assert run.returncode == 1, run.stderr  # 30 ticks do not finish the route
    s = json.loads(summary.read_text())
    assert s["controller"] == "mpc" and s["ticks"] == 30 and s["mpc_rollout_steps"] > 0
    bad = subprocess.run([*CLI, "climb", "--controller", "mpc", "--backend", "kinematic", "--quiet"],
                         env=ENV, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "physics" in bad.stderr


def test_the_humanoid_climbs_with_mpc_options_of_its_own():
    from stick_mj.climbers.mpc_stance import MpcStanceOptions
    from stick_mj.world.agents import humanoid

    assert climber_options("mpc", humanoid(), {"samples": 6}, stances=True) == MpcStanceOptions(samples=6)
    with pytest.raises(PlannerError, match="not an option of the mpc controller"):
        climber_options("mpc", humanoid(), {"w_reach": 1.0}, stances=True)  # a hold sequence's option
    with pytest.raises(PlannerError, match="samples"):
        MpcStanceOptions(samples=2)
    with pytest.raises(PlannerError, match="physics body"):
        climb(humanoid(), load_route("ladder"), "mpc", backend="kinematic")


@pytest.mark.slow
def test_the_humanoid_plays_the_stance_climbers_ticks_where_no_plan_does_better():
    """With the hands and feet of the ladder's start, the MPC's rollouts find no plan that does
    better than the stance climber's proposal (no grip near its margin): the climb is the stance
    climber's to the bit, with the rollouts counted beside it."""
    from stick_mj.world.agents import humanoid

    kwargs = dict(seed=0, max_ticks=120, scene_options=SceneOptions(grip="hand"))
    mpc = climb(humanoid(), load_route("ladder"), "mpc", **kwargs)
    stance = climb(humanoid(), load_route("ladder"), "stance", **kwargs)
    assert mpc["mpc_replans"] == 24 and mpc["mpc_deviations"] == 0 and mpc["mpc_rollout_steps"] > 0
    physics = ("peak_grip_force", "peak_grip_moment", "peak_foot_force", "max_tracking_error_rad",
               "holds_reached", "joint_limit_violations", "peak_actuator_force")
    assert {k: mpc[k] for k in physics} == {k: stance[k] for k in physics}


@pytest.mark.slow
def test_a_swing_move_is_pumped_and_caught_at_its_turning_point(tmp_path):
    """A hold 0.38 m across, out of reach hanging at rest (the ``swing`` route's first swing move):
    the MPC pumps the swing with closed-loop rollouts and catches it at a turning point, letting go
    of the old hold in the same tick, within both grip limits and a few hundred ticks."""
    path = tmp_path / "swing1.json"
    path.write_text(json.dumps({"name": "swing1", "holds": {"o": [0.0, 0.0], "w1": [0.38, 0.0]},
                                "start": {"left_hand": "o"}, "sequence": ["w1"]}))
    route = load_route(path)
    body = make_body("physics", two_arm(), route, scene_options=SceneOptions(grip="hand"))
    follower = MpcFollower(body, route, 0)
    follower.decide()
    assert follower.seed_pose is follower.pump.pose  # no hanging pose reaches it: a swing move
    s = climb(two_arm(), route, "mpc", seed=0, max_ticks=400, scene_options=SceneOptions(grip="hand"))
    assert s["reached_finish"], s.get("reason")
    assert s["mpc_swing_catches"] == 1 and s["ticks"] < 400
    assert s["grip_breaks"] == 0 and s["falls"] == 0
    assert s["peak_grip_force"] <= s["grip_force"] and s["peak_grip_moment"] <= s["grip_torque"] + 1e-6


def test_a_mantle_move_follows_the_hanging_climbers_legs():
    """The ``mantle`` route's first move (0.38 m up: no hanging pose, no swing): the seed is the
    hanging climber's mantle (fold, turn over the top, stand with the COM over the pivot and the
    hand on the hold), the ramp candidate is its legs at the knots' times, and a rollout of it
    tracks them more closely than the body held still."""
    from stick_mj.climbers.hanging import LegPlanner
    from stick_mj.climbers.hanging_poses import ORIGIN
    from stick_mj.climbers.loop import run_climb

    route = load_route("mantle")
    body = make_body("physics", two_arm(), route, scene_options=SceneOptions(grip="hand"))
    follower = MpcFollower(body, route, 0, FollowOptions(), MpcOptions(samples=8))
    run_climb(follower, max_ticks=1)
    legs, r = follower.mantle_path, body.rooting
    assert legs is not None and len(legs) == 3 and follower.pump is None
    stand = follower.seed_pose
    assert float(r.com(stand, ORIGIN)[1]) > 0.0  # standing over the pivot
    hand = r.point(stand, ORIGIN, r.effector_vertex[follower.reacher])
    assert np.linalg.norm(hand - (follower.goal_point - body.actual_pose()[1])) < body.options.slack
    candidates = follower._candidates()
    ahead = follower._mantle_tick + follower.knot_times[1] / follower._tick_dt  # the second knot's tick
    want = body.scene.ctrl_for(body.data, r, LegPlanner.path_pose(r, legs, ahead))
    free = [a for e, (a, _) in follower._wrists.items() if e not in body.grips()]
    keep = np.setdiff1d(np.arange(body.model.nu), free)
    np.testing.assert_allclose(candidates[2, 1, keep], np.clip(want, follower._lo, follower._hi)[keep])
    result = follower.rollouts.run(body.data, follower._controls(candidates, follower.rollouts))
    error = follower._tracking_error(result)
    assert error[2] < error[1]  # the legs' ramp against the body held still
