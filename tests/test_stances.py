"""The humanoid, stance routes, the closed-form stance poser, the statics LP and the stance climber."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stick_mj.climbers.loop import run_climb
from stick_mj.climbers.stance import StanceFollower, StanceOptions, make_stance_climber
from stick_mj.infra.exceptions import AgentError, PlannerError, RouteError
from stick_mj.simulation.scene import FOOT_OFFSET, LEDGE_HALF_WIDTH, SceneOptions, build_scene, effector_point
from stick_mj.simulation.stance_bodies import KinematicStanceBody
from stick_mj.world.agents import agent_from_dict, humanoid, load_agent
from stick_mj.world.grips import body_weight
from stick_mj.world.routes import load_route, route_from_dict
from stick_mj.world.stances import StancePoser, hands_only_route, route_stances, stance_moves, static_load

LADDER = load_route("ladder")


def climb_stances(agent, route, sampler="nprs-gd", backend="physics", seed=0, *, max_ticks=None, options=None,
                  **body) -> tuple[dict, StanceFollower]:
    """One stance climb through the one loop; its summary and the climber."""
    options = replace(options or StanceOptions(), sampler=sampler)
    climber = make_stance_climber(agent, route, backend=backend, seed=seed, options=options, **body)
    summary = run_climb(climber, max_ticks=max_ticks, agent=agent.name, route=route.name, controller=sampler,
                        backend=backend, seed=seed)
    return summary, climber


def _route(stances: list, **extra) -> dict:
    return {"name": "r", "holds": {"a": [0, 0], "b": [0, 1], "c": [1, 1], "d": [1, 0]},
            "start": {"left_hand": "a", "right_hand": "d"}, "stances": stances, **extra}


def test_humanoid_proportions_and_file_round_trip():
    a = humanoid()
    assert a.effectors == ("left_hand", "right_hand", "left_foot", "right_foot")
    assert a.feet == ("left_foot", "right_foot") and a.hands == ("left_hand", "right_hand")
    arm = sum(a.chains[0].lengths)
    assert arm == pytest.approx(0.386) and sum(a.chains[2].lengths) == pytest.approx(0.288)
    assert a.total_mass == pytest.approx(2.0 * a.total_length + 4 * a.hand_mass)
    assert sum(a.chains[2].masses) / (a.total_mass - 4 * a.hand_mass) == pytest.approx(0.578)
    assert agent_from_dict(a.to_dict()) == a
    assert load_agent("humanoid") == a


def test_agent_file_feet_errors_are_one_line():
    data = humanoid().to_dict() | {"feet": ["left_foot", "tail"]}
    with pytest.raises(AgentError, match=r"feet\[1\].*tail"):
        agent_from_dict(data, "f.json")
    data = humanoid().to_dict()
    data["angle_limits"][0]["range"] = [1.0, 0.5]
    with pytest.raises(AgentError, match=r"angle_limits\[0\].range"):
        agent_from_dict(data, "f.json")


def test_stances_validate_one_limb_at_a_time():
    route = route_from_dict(_route([{"left_hand": "b", "right_hand": "d"}, {"left_hand": "b", "right_hand": None}]))
    assert route.sequence == ("b",)  # the holds moves go to; freeing a hand goes nowhere
    assert [m.effector for m in stance_moves(route_stances(route))] == ["left_hand", "right_hand"]
    with pytest.raises(RouteError, match=r"stances\[0\].*exactly one effector.*2: left_hand, right_hand"):
        route_from_dict(_route([{"left_hand": "b", "right_hand": "c"}]), "w.json")
    with pytest.raises(RouteError, match=r"w.json.*stances\[1\].right_hand.*'zz'"):
        route_from_dict(_route([{"left_hand": "b", "right_hand": "d"}, {"left_hand": "b", "right_hand": "zz"}]),
                        "w.json")
    with pytest.raises(RouteError, match=r"stances\[0\].*at least one hold"):
        route_from_dict(_route([{"left_hand": None, "right_hand": None}]))
    assert route_from_dict(route.to_dict()) == route


def test_ladder_is_a_vertical_route_of_twelve_moves_on_four_limbs():
    moves = stance_moves(route_stances(LADDER))
    assert len(moves) == 12 and {m.effector for m in moves} == set(humanoid().effectors)
    heights = [LADDER.holds[m.target][1] - LADDER.holds[m.source][1] for m in moves]
    assert all(h > 0 for h in heights)
    hands = hands_only_route(LADDER)
    assert hands.start == {"left_hand": "L5"} and len(hands.sequence) == 7


def test_poser_matches_mujoco_kinematics_and_limits():
    a = humanoid()
    scene = build_scene(a, LADDER)
    poser = StancePoser(a)
    targets = {e: np.array(LADDER.holds[h]) + (np.array([0, 0.055]) if "foot" in e else 0.0)
               for e, h in LADDER.start.items()}
    rng = np.random.default_rng(0)
    neck = np.array([0.0, 0.62]) + rng.uniform(-0.05, 0.05, (20, 2))
    angle = -math.pi / 2 + rng.uniform(-0.3, 0.3, 20)
    q, root, ok = poser.pose(neck, angle, targets, {})
    assert ok.sum() > 10
    data = mujoco.MjData(scene.model)
    for k in np.flatnonzero(ok):
        data.qpos[:] = scene.qpos_from(scene.canonical, q[k], root[k])
        mujoco.mj_forward(scene.model, data)
        for e, p in targets.items():
            np.testing.assert_allclose(scene.effector_position(data, e), p, atol=1e-9)
        np.testing.assert_allclose(scene.effector_position(data, "neck"), neck[k], atol=1e-9)
        np.testing.assert_allclose(scene.com(data), poser.com(q[k], root[k]), atol=1e-9)
        m = scene.model
        limited = m.tendon_limited.astype(bool)
        assert np.all((data.ten_length[limited] >= m.tendon_range[limited, 0] - 1e-9)
                      & (data.ten_length[limited] <= m.tendon_range[limited, 1] + 1e-9))
        jl = m.jnt_limited.astype(bool)
        qj = data.qpos[m.jnt_qposadr[jl]]
        assert np.all((qj >= m.jnt_range[jl, 0] - 1e-9) & (qj <= m.jnt_range[jl, 1] + 1e-9))


def test_statics_lp():
    w, f, t = 40.0, 60.0, 1.0
    up = np.array([0.0, 1.0])
    feet = {"l": (np.array([-0.2, 0.0]), up), "r": (np.array([0.2, 0.0]), up)}
    assert static_load(np.array([0.0, 0.5]), w, hands={}, feet=feet, grip_force=f, grip_torque=t,
                       friction=0.5) == pytest.approx(0.0)
    assert static_load(np.array([0.5, 0.5]), w, hands={}, feet=feet, grip_force=f, grip_torque=t,
                       friction=0.5) is None  # COM outside the feet: it tips
    # hanging from one hand straight above the COM: the octagon's inscribed bound
    load = static_load(np.array([0.0, 0.0]), w, hands={"h": np.array([0.0, 0.4])}, feet={}, grip_force=f,
                       grip_torque=t, friction=0.5)
    assert load == pytest.approx(w / (f * math.cos(math.pi / 8)))
    # a hand beside the COM holds only what its moment limit allows
    assert static_load(np.array([0.0, 0.0]), w, hands={"h": np.array([0.3, 0.4])}, feet={}, grip_force=f,
                       grip_torque=t, friction=0.5) is None


def test_footholds_push_never_pull():
    a = humanoid()
    scene = build_scene(a, LADDER, SceneOptions(grip="hand"))
    m, d = scene.model, mujoco.MjData(scene.model)
    foot = m.body("hand/left_foot").id
    # the foot alone, above the ledge of L0, on the slides of the planar root: only contacts act on it
    body = KinematicStanceBody(a, LADDER, StancePoser(a))
    follower = StanceFollower(body, LADDER)
    d.qpos[:] = scene.qpos_from(scene.canonical, follower.q, follower.root)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0  # every foothold starts off
    scene.set_foothold(m, "left_foot", "L0", True)
    d.qpos[1] -= 0.002  # 2 mm into the ledge
    mujoco.mj_forward(m, d)
    assert d.ncon == 1
    assert scene.foot_force(m, d, "left_foot") > 0
    force = np.zeros(6)
    mujoco.mj_contactForce(m, d, 0, force)
    assert force[0] > 0  # the normal force pushes the foot out of the hold
    assert {d.contact[0].geom1, d.contact[0].geom2} == {m.geom("hand/left_foot").id, m.geom("foothold/L0").id}
    assert foot in (m.geom_bodyid[d.contact[0].geom1], m.geom_bodyid[d.contact[0].geom2])
    scene.set_foothold(m, "left_foot", "L0", False)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0


def test_kinematic_climb_is_seeded_and_finishes():
    options = StanceOptions(samples=400)
    first, _ = climb_stances(humanoid(), LADDER, "nprs-gd", "kinematic", seed=3, options=options)
    again, _ = climb_stances(humanoid(), LADDER, "nprs-gd", "kinematic", seed=3, options=options)
    assert first["reached_finish"] and first["holds_reached"] == 12 and first["max_simultaneous_holds"] == 4
    first.pop("wall_time_s"), again.pop("wall_time_s")
    assert first == again
    with pytest.raises(PlannerError, match="stance planner knows"):
        climb_stances(humanoid(), LADDER, "cem", "kinematic")


def test_four_limb_is_refused_by_the_stance_climber_in_one_line():
    with pytest.raises(PlannerError, match=r"one-link torso.*the humanoid preset") as error:
        climb_stances(load_agent("four_limb"), LADDER, "nprs-gd", "kinematic")
    assert "\n" not in str(error.value)


def test_a_standing_foot_that_slides_drags_where_it_stands():
    """A foot more than foot_slip along its ledge from where it stands drags that point along
    (foot_slip behind it), and the reference re-solves its leg onto the point (the torso and the
    other limbs as they were)."""
    agent = humanoid()
    follower = StanceFollower(KinematicStanceBody(agent, LADDER, StancePoser(agent)), LADDER,
                              options=StanceOptions(sampler="gd", samples=200))
    body, poser = follower.body, follower.poser
    q, root, stood = follower.q.copy(), follower.root.copy(), body.placed["left_foot"].copy()
    real = body.effector_position
    for shift, slid in ((0.5 * follower.options.foot_slip, False), (0.01, True)):
        body.effector_position = lambda node, s=shift: real(node) + (np.array([s, 0.0]) if node == "left_foot" else 0.0)
        follower._slid()
        expected = stood + [shift - follower.options.foot_slip, 0.0] if slid else stood  # dragged, foot_slip behind
        np.testing.assert_allclose(body.placed["left_foot"], expected, atol=1e-12)
    moved = follower._standing(q, root)  # (the right foot too: standing feet are pressed into their ledges)
    for foot in agent.feet:
        np.testing.assert_allclose(poser.point(moved, root, foot), follower.held_targets()[foot], atol=1e-9)
    legs = [k for foot in agent.feet for k in poser.limbs[foot].links]
    others = [k for k in range(len(q)) if k not in legs]
    np.testing.assert_array_equal(moved[others], q[others])
    assert follower._standing(moved, root) is moved  # on its point: nothing to re-solve
    # a foot sliding off its ledge's end drags its point only to foot_edge inside that end
    hold_x = LADDER.holds[follower.stance["left_foot"]][0]
    for shift in (0.05, -0.09):
        body.effector_position = lambda node, s=shift: real(node) + (np.array([s, 0.0]) if node == "left_foot" else 0.0)
        follower._slid()
        edge = math.copysign(LEDGE_HALF_WIDTH - follower.options.foot_edge, shift)
        np.testing.assert_allclose(body.placed["left_foot"], [hold_x + edge, stood[1]], atol=1e-12)


@pytest.mark.slow
def test_physics_climb_under_hand_grips_stands_on_feet():
    data = LADDER.to_dict()
    data["stances"] = data["stances"][:4]  # one cycle: right hand, left foot, left hand, right foot
    route = route_from_dict(data)
    summary, _ = climb_stances(humanoid(), route, "nprs-gd", "physics", seed=0,
                               scene_options=SceneOptions(grip="hand"))
    assert summary["reached_finish"], summary.get("reason")
    assert summary["falls"] == 0 and summary["grip_breaks"] == 0
    assert summary["max_simultaneous_holds"] == 4
    assert summary["peak_foot_force"] > 0.5 * body_weight(humanoid())  # the feet carry the body
    assert summary["peak_grip_force"] <= summary["grip_force"]


def test_cli_climb_humanoid_and_errors(tmp_path):
    out = tmp_path / "s.json"
    run = subprocess.run([sys.executable, "-m", "stick_mj", "climb", "--agent", "humanoid", "--route", "ladder",
                          "--backend", "kinematic", "--summary", str(out), "--quiet", "--max-ticks", "200"],
                         capture_output=True, text=True)
    assert run.returncode == 1, run.stderr  # the tick cap: not finished
    summary = json.loads(out.read_text())
    assert summary["agent"] == "humanoid" and summary["max_simultaneous_holds"] == 4
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_route([{"left_hand": "b", "right_hand": "c"}])))
    run = subprocess.run([sys.executable, "-m", "stick_mj", "climb", "--agent", "humanoid", "--route", str(bad)],
                         capture_output=True, text=True)
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "stances[0]" in run.stderr
    run = subprocess.run([sys.executable, "-m", "stick_mj", "climb", "--agent", "humanoid", "--route", "short"],
                         capture_output=True, text=True)
    assert run.returncode == 2 and "stances" in run.stderr and "Traceback" not in run.stderr


def test_model_exports_the_humanoid_standing(tmp_path):
    path = tmp_path / "h.xml"
    run = subprocess.run([sys.executable, "-m", "stick_mj", "model", "--agent", "humanoid", "--route", "ladder",
                          "-o", str(path)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
    mujoco.mj_forward(m, d)
    com0 = d.subtree_com[1].copy()
    for _ in range(250):
        mujoco.mj_step(m, d)
    assert d.ncon == 2  # both feet on their footholds
    assert np.linalg.norm(d.subtree_com[1] - com0) < 0.01


def test_plan_stances_on_the_ladder_moves_one_limb_at_a_time():
    from stick_mj.planning.route_search import plan_route

    wall = route_from_dict({k: v for k, v in LADDER.to_dict().items() if k not in ("stances", "sequence")},
                           wall=True)
    route = plan_route(humanoid(), wall, finish="R7")
    stances = route_stances(route)
    assert "R7" in (stances[-1]["left_hand"], stances[-1]["right_hand"])
    assert all(len(s) == 4 for s in stances)  # every limb on a hold in every stance
    stance_moves(stances)  # one limb per move (validated again by the route file)
    assert route_from_dict(route.to_dict()).stances == route.stances


def test_experiment_includes_the_humanoid_on_stance_routes_only():
    from stick_mj.commands.sweep import report_sweep

    def jobs_for(*args):
        sweep, notes = report_sweep(*args)
        return list(sweep.jobs()), notes

    jobs, notes = jobs_for(2, "ladder", ["humanoid stance (stances)"], ["kinematic"])
    assert [(j.config.agent, j.seed) for j in jobs] == [("humanoid", 0), ("humanoid", 1)]
    jobs, notes = jobs_for(1, "short", ["nprs-gd", "stance"], ["kinematic"])
    assert "humanoid" not in {j.config.agent for j in jobs}
    assert any("humanoid" in n and "no stances" in n for n in notes)
    with pytest.raises(PlannerError, match="short has no stances for humanoid"):
        jobs_for(1, "short", ["humanoid stance (stances)"])


COORD = st.floats(-2.0, 2.0, allow_nan=False)


@given(x=COORD, z=COORD)
def test_a_hand_goes_on_the_hold_a_foot_on_its_ledge(x, z):
    agent = humanoid()
    for hand in agent.hands:
        np.testing.assert_array_equal(effector_point(agent, hand, np.array([x, z])), [x, z])
    for foot in agent.feet:
        assert effector_point(agent, foot, np.array([x, z])).tolist() == [x, z + FOOT_OFFSET]


def test_a_balance_that_loads_a_hand_past_back_off_retraces_and_the_move_is_refused():
    """A squeeze between the feet and the hands grew to a break when the balance pushed on (random
    3 m walls): above ``back_off`` of grip_force the body retraces, balances again, then gives up."""
    options = StanceOptions(back_off=0.02, retries=2)
    summary, follower = climb_stances(humanoid(), LADDER, "nprs-gd", "physics", 0,
                                      scene_options=SceneOptions(grip="hand"), options=options)
    first = summary["moves"][0]
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0 and not summary["reached_finish"]
    assert first["retries"] == 2 and first["stuck"] and not first["reached"]
    assert summary["reason"].startswith("stuck: balancing for right_hand to R6: loaded a hand to")
    assert summary["reason"].endswith("of grip_force, 3 tries")
    calm, _ = climb_stances(humanoid(), LADDER, "nprs-gd", "physics", 0, max_ticks=400,
                            scene_options=SceneOptions(grip="hand"))
    assert calm["moves"][0]["reached"] and calm["moves"][0]["retries"] == 0


@pytest.mark.parametrize("move", [0, 1])
def test_a_reach_that_loads_a_hand_past_back_off_goes_back_onto_its_hold_and_is_tried_again(move):
    """A squeeze during a reach (the limb in the air) ran to a break on random walls: above
    ``back_off`` the body retraces the reach, the limb goes back onto the hold it left (a hand grips
    it again, a foot stands on it), the move is tried from a new balance, then refused. The load is
    a stand-in that reads 0.9 of grip_force while the move's limb is off its hold."""
    climber = make_stance_climber(humanoid(), LADDER, seed=0, scene_options=SceneOptions(grip="hand"))
    body, measured = climber.body, climber.body.grip_share
    body.grip_share = lambda: 0.9 if len(climber.run_record.moves) == move + 1 and \
        climber.current.effector not in body.on else measured()
    summary = run_climb(climber)
    m = summary["moves"][move]
    assert summary["grip_breaks"] == 0 and summary["falls"] == 0 and not summary["reached_finish"]
    assert m["retries"] == 2 and m["stuck"] and not m["reached"]
    assert summary["reason"] == (f"stuck: reaching for {m['effector']} to {m['hold']}: loaded a hand to 0.90 of "
                                 "grip_force, 3 tries")
    assert body.on[m["effector"]] == m["from"]  # back on the hold it left
    assert all(r["reached"] for r in summary["moves"][:move])


def test_a_foot_that_has_slid_off_centre_is_re_seated_before_the_move():
    """Feet slide 1-2 cm along their ledges in most moves of a 3 m wall and walked off them (random
    wall 1008, climb seed 2): a standing foot further than ``reseat`` from its hold's centre is put
    back on it (lifted and set down on the same hold) before the next move, which is not one of the
    route's moves."""
    options = StanceOptions(reseat=0.001)
    summary, _ = climb_stances(humanoid(), LADDER, "nprs-gd", "physics", 0, max_ticks=900,
                               scene_options=SceneOptions(grip="hand"), options=options)
    moves = summary["moves"]
    assert summary["falls"] == 0 and summary["grip_breaks"] == 0 and len(moves) >= 2
    assert all(m["reached"] for m in moves[:-1]) and sum(m["reseats"] for m in moves) >= 1
    route_moves = [m.effector for m in stance_moves(route_stances(LADDER))]
    assert [m["effector"] for m in moves] == route_moves[:len(moves)]  # a re-seat is no move of the route


def test_the_stance_climber_is_a_climber_of_the_one_loop():
    """Pull-based: each tick a StancePose; the move budget is asked through over_budget (the move
    is recorded stuck), the tick cap is the loop's, and grasps and releases reach the observers."""
    from stick_mj.climbers.loop import Observer
    from stick_mj.simulation.body import StancePose

    class Events(Observer):
        def __init__(self):
            self.kinds = []

        def happened(self, climber, events):
            self.kinds += [(e.kind, e.effector, e.hold) for e in events]

    options = StanceOptions(samples=200)
    climber = make_stance_climber(humanoid(), LADDER, backend="kinematic", seed=1, options=options)
    assert climber.name == "stance" and climber.ticks == 0 and climber.progress() == (0, 12)
    assert climber.decide() is None
    first = climber.tick()
    assert isinstance(first, StancePose) and climber.goal() is not None
    climber.ticked(climber.body.apply(first))
    assert climber.ticks == 1 and climber.over_budget() == ""
    seen = Events()
    summary = run_climb(make_stance_climber(humanoid(), LADDER, backend="kinematic", seed=1, options=options),
                        observers=[seen], max_ticks=300)
    assert summary["reason"] == "max_ticks: 300 ticks used" and summary["ticks"] == 300
    assert seen.kinds[:4] == [("grasp", e, h) for e, h in LADDER.start.items()]
    assert ("release", "right_hand", "R5") in seen.kinds and ("grasp", "right_hand", "R6") in seen.kinds
    tight = run_climb(make_stance_climber(humanoid(), LADDER, backend="kinematic", seed=1,
                                          options=replace(options, move_budget=20)))
    assert tight["reason"] == "stuck: right_hand to R6 not done in 20 ticks" and tight["ticks"] == 20
    assert tight["stuck_moves"] == 1 and tight["moves"][0]["stuck"] and tight["moves"][0]["ticks"] == 20
    done = make_stance_climber(humanoid(), LADDER, backend="kinematic", seed=1, options=replace(options, move_budget=1))
    done.decide()
    done.ticked(done.body.apply(done.tick()))
    assert done.decide() is None and done.over_budget()  # (the loop stops before the tick)


@pytest.mark.slow
def test_a_broken_grip_falls_on_until_at_rest_and_a_body_off_the_wall_is_one_fall():
    """A grip that breaks ends the climb; the body then falls on under physics (the loop) until at
    rest, the remaining stance holding it or not; a body whose supports all let go falls once."""
    from stick_mj.climbers.loop import Observer
    from stick_mj.world.rules import FALL_TIME, at_rest

    class Breaks(Observer):
        def __init__(self):
            self.events = []

        def happened(self, climber, events):
            self.events += [e for e in events if e.kind in ("break", "fall")]

    seen = Breaks()
    pushes_on = StanceOptions(back_off=10.0, load_margin=10.0)  # (no back-off: the grips break)
    climber = make_stance_climber(humanoid(), LADDER, seed=0, scene_options=SceneOptions(grip="hand", grip_force=3.0),
                                  options=pushes_on)
    summary = run_climb(climber, observers=[seen])
    broke = [e for e in seen.events if e.kind == "break"]
    assert summary["reason"] == f"grip broke: {broke[0].effector}" and summary["grip_breaks"] == len(broke) == 2
    body = climber.body
    assert summary["sim_time_s"] > broke[-1].time + body.agent.control_dt  # simulated on after the break
    assert at_rest(body.data.qvel) and not body.falling()
    assert summary["falls"] == 0 and body.stands() == {"left_foot": "L0", "right_foot": "R0"}  # it stands
    # every support lets go: off the wall (the rule), one fall, falling on to the floor or to rest
    body.scene.clear_footholds(body.model)
    for effector, hold in dict(body.on).items():
        body.release(effector, hold)
    body.drain_events()
    played, end = 0, body.time + FALL_TIME
    while body.time < end and body.apply(body.idle()):
        played += 1
    assert body.falls == 1 and [e.kind for e in body.drain_events()] == ["fall"]
    assert body.stop_reason == "fell" and body.com()[1] < body.scene.floor_z and not body.falling()
    assert body.apply(body.idle()) is False and body.summary_fields()["falls"] == 1


@pytest.mark.slow
def test_cli_climb_humanoid_writes_its_video_through_the_loop(tmp_path):
    """``climb --video`` of the stance climber: a frame whenever one is due, from the start (the
    observer's ``started``) to the last tick, the kinematic body's pose written into a scene of its own."""
    out, video = tmp_path / "s.json", tmp_path / "v.mp4"
    run = subprocess.run([sys.executable, "-m", "stick_mj", "climb", "--agent", "humanoid", "--route", "ladder",
                          "--backend", "kinematic", "--max-ticks", "60", "--fps", "25", "--video", str(video),
                          "--summary", str(out), "--quiet"], capture_output=True, text=True)
    assert run.returncode == 1, run.stderr  # the tick cap: not finished
    summary = json.loads(out.read_text())
    seconds = summary["ticks"] * summary["control_dt_s"]
    assert summary["video_fps"] == 25 and summary["video_frames"] == math.floor(seconds * 25) + 1
    assert video.stat().st_size > 0


def _ladder_start_poses(n: int = 300, seed: int = 0):
    """Torso poses about the ladder's start stance (every limb held) and the planner of the figure."""
    from stick_mj.planning.stance_planner import StancePlanner

    agent = humanoid()
    planner = StancePlanner(agent, "nprs-gd", StanceOptions(), 63.4, 1.39)
    targets = {e: effector_point(agent, e, np.array(LADDER.holds[h])) for e, h in LADDER.start.items()}
    rng = np.random.default_rng(seed)
    neck = np.array([0.0, 0.62]) + rng.uniform(-0.15, 0.15, (n, 2))
    angle = -math.pi / 2 + rng.uniform(-0.6, 0.6, n)
    return agent, planner, targets, neck, angle


def test_range_margin_is_the_least_distance_to_a_range_end_in_mujoco():
    """The global phase's range margin of a pose (every limb held) is the least distance of a limited
    joint or angle-limit tendon of the MuJoCo model from an end of its range."""
    agent, planner, targets, neck, angle = _ladder_start_poses()
    q, root, ok = planner.poser.pose(neck, angle, targets, {})
    assert ok.sum() > 20
    margin = planner.range_margin(q[ok], targets)
    scene = build_scene(agent, LADDER)
    m, data = scene.model, mujoco.MjData(scene.model)
    joints, tendons = m.jnt_limited.astype(bool), m.tendon_limited.astype(bool)
    expected = []
    for k in np.flatnonzero(ok):
        data.qpos[:] = scene.qpos_from(scene.canonical, q[k], root[k])
        mujoco.mj_forward(m, data)
        values = np.concatenate([data.qpos[m.jnt_qposadr[joints]], data.ten_length[tendons]])
        ranges = np.vstack([m.jnt_range[joints], m.tendon_range[tendons]])
        expected.append(np.minimum(values - ranges[:, 0], ranges[:, 1] - values).min())
    np.testing.assert_allclose(margin, expected, atol=1e-9)
    assert (margin >= -1e-9).all() and margin.min() < 0.1 < margin.max()


def test_a_balance_with_an_onward_pose_is_one_whose_way_on_keeps_the_support_in_range():
    """The climber's balance is chosen for the reach after it too (``torso_path(onward=...)``): a
    reach pose 24 cm from the balance on random wall 505 left the one held arm out of range on most
    of the way (a squeeze, then a break). Here the balance for the ladder's first move without the
    onward pose has a way on to it that leaves a range; with it, one whose way on does not."""
    _, planner, held, _, _ = _ladder_start_poses()
    support = {k: p for k, p in held.items() if k != "right_hand"}
    holds = {e: np.array(LADDER.holds[h]) for e, h in LADDER.start.items()}
    here, onward = (np.array([0.0, 0.62]), -math.pi / 2), (np.array([0.02, 0.6]), -1.977)

    def balance(**kw):
        torso, load, _ = planner.torso_path(here, held, free_relative={}, support=support, holds=holds,
                                            rng=np.random.default_rng(0), path_from=here, **kw)
        way_on = planner.path_in_range(onward, torso[0][None], np.array([torso[1]]), support, {})[0]
        return way_on, load

    assert not balance()[0]
    way_on, load = balance(onward=(onward, support))
    assert way_on and load is not None and load <= planner.options.load_margin


def test_path_in_range_asks_every_pose_of_the_straight_torso_path():
    """A straight torso path between two poses each within the ranges may leave them on the way; the
    check (batched over the path's ends) is the poser's at the path's samples."""
    from stick_mj.planning.stance_planner import PATH_CHECKS

    _, planner, targets, neck, angle = _ladder_start_poses(seed=1)
    poser = planner.poser
    ok = poser.pose(neck, angle, targets, {})[2]
    ends = (neck[ok], angle[ok])
    u = np.arange(1, PATH_CHECKS + 1) / PATH_CHECKS
    batched = []
    for k in range(10):
        start = (ends[0][k], float(ends[1][k]))
        batched.append(planner.path_in_range(start, *ends, targets, {}))
        one_by_one = [poser.pose(start[0] + u[:, None] * (n - start[0]), start[1] + u * (a - start[1]), targets,
                                 {})[2].all() for n, a in zip(*ends, strict=True)]
        np.testing.assert_array_equal(batched[-1], one_by_one)
    batched = np.concatenate(batched)
    assert 0.5 < batched.mean() < 1.0  # both ends in range, and some ways between are not


def test_torso_path_finds_a_balance_whose_way_stays_in_range():
    """With ``path_from`` the global phase takes a pose whose straight path from there, or its two
    halves through the via it returns, keeps every held limb within its ranges, with the range margin."""
    _, planner, targets, neck, angle = _ladder_start_poses(seed=2)
    poser = planner.poser
    ok = poser.pose(neck, angle, targets, {})[2]
    support = {e: p for e, p in targets.items() if e != "right_hand"}
    holds = {e: np.array(LADDER.holds[h]) for e, h in LADDER.start.items()}
    for k in np.flatnonzero(ok)[:6]:
        here = (neck[k], float(angle[k]))
        (n1, a1), t, via = planner.torso_path(here, targets, free_relative={}, support=support, holds=holds,
                                              rng=np.random.default_rng(0), path_from=here)
        assert t is not None and t <= planner.options.load_margin
        q = poser.pose(n1[None], np.array([a1]), targets, {})[0]
        assert planner.range_margin(q, targets)[0] >= planner.options.range_margin
        legs = [(here, (n1, a1))] if via is None else [(here, via), (via, (n1, a1))]
        assert all(planner.path_in_range(a, b[0][None], np.array([b[1]]), targets, {})[0] for a, b in legs)


def test_a_planned_reach_path_keeps_the_support_in_range():
    """plan-route's reach test refuses a reach whose torso path takes a supporting limb out of its
    ranges half way, though the balance and the reach poses are each within them."""
    from stick_mj.planning.stance_search import reach_path_ok

    _, planner, targets, neck, angle = _ladder_start_poses(seed=0)
    poser = planner.poser
    ok = poser.pose(neck, angle, targets, {})[2]
    neck, angle = neck[ok], angle[ok]
    e = "right_hand"
    support = {k: p for k, p in targets.items() if k != e}
    refused = accepted = 0
    for i in range(len(angle)):
        here = (neck[i], float(angle[i]))
        straight = planner.path_in_range(here, neck, angle, support, {e: np.zeros(2)})
        for j in np.flatnonzero(~straight)[:1].tolist() + np.flatnonzero(straight)[-1:].tolist():
            got = reach_path_ok(poser, here, (neck[j], float(angle[j])), support=support, e=e, start=targets[e],
                                goal=targets[e], lift=0.06)
            assert got is False or straight[j]
            refused += not straight[j]
            accepted += got
        if refused and accepted:
            break
    assert refused and accepted


def test_a_gripped_hand_s_reference_is_eased_back_onto_its_hold():
    """A hand grips with its aim past the hold (the servo's sag); its reference then comes back onto
    the hold over settle_ticks, the torso kept, so that its servo does not pull on against the grip."""
    agent = humanoid()
    follower = StanceFollower(KinematicStanceBody(agent, LADDER, StancePoser(agent)), LADDER,
                              options=StanceOptions(sampler="gd", samples=200))
    poser, held = follower.poser, follower.held_targets()
    torso = poser.torso_of(follower.q, follower.root)
    past = {**held, "right_hand": held["right_hand"] + np.array([0.01, 0.005])}
    q, root, ok = poser.pose(torso[0][None], np.array([torso[1]]), past, poser.free_relative(follower.q))
    assert ok[0]
    follower.q, follower.root = q[0], root[0]
    steps, seat = [], follower._seat(poser.free_relative(follower.q))
    try:
        pose = next(seat)
        while True:
            steps.append(pose)
            pose = seat.send(True)
    except StopIteration as done:
        assert done.value is True
    assert len(steps) == follower.options.settle_ticks
    last = steps[-1]
    for e, p in held.items():
        np.testing.assert_allclose(poser.point(last.q, last.root, e), p, atol=1e-9)
    neck, angle = poser.torso_of(last.q, last.root)
    np.testing.assert_allclose(neck, torso[0], atol=1e-9)
    assert angle == pytest.approx(torso[1])
