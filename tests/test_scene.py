"""The MuJoCo scene: structure, FK against the library's kinematics, grips, joint mapping, CLI."""

from __future__ import annotations

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from stick_mj.infra.exceptions import SceneError
from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.world.agents import UNBOUNDED, load_agent, make_agent, make_chain
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route

AGENTS = ["chain4", "two_arm", "chain:1", "chain:6"]


@pytest.fixture(scope="module")
def route():
    return load_route("standard")


@pytest.fixture(scope="module", params=AGENTS)
def scene(request, route):
    return build_scene(load_agent(request.param), route)


def random_pose(rooting: Rooting, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(np.isfinite(rooting.lo), rooting.lo, -math.pi)
    hi = np.where(np.isfinite(rooting.hi), rooting.hi, math.pi)
    return rng.uniform(lo, hi), rng.uniform(-1.0, 1.0, 2)


def wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def branching_agent():
    """A tree whose breadth-first order (from the root) differs from its declared order,
    with two chains leaving one junction."""
    return make_agent("branching", [
        make_chain("a", start="left_hand", end="hip", lengths=[0.2, 0.15], ranges=[UNBOUNDED, (-1.0, 1.0)]),
        make_chain("b", start="hip", end="knee", lengths=[0.25]),
        make_chain("c", start="knee", end="right_foot", lengths=[0.1, 0.3, 0.2]),
        make_chain("d", start="hip", end="right_hand", lengths=[0.3, 0.1], masses=[0.9, 0.1]),
    ])


def test_fk_matches_library_on_a_branching_tree(route):
    agent = branching_agent()
    scene = build_scene(agent, route)
    assert [oc.name for oc in scene.canonical.chains] != [c.name for c in agent.chains]
    test_fk_matches_library_for_every_pivot(scene)
    test_joint_mapping_round_trips(scene)


def test_root_must_be_an_effector(route):
    agent = make_agent("star", [
        make_chain("a", start="hip", end="left_hand", lengths=[0.2]),
        make_chain("b", start="hip", end="right_hand", lengths=[0.2]),
    ])
    with pytest.raises(SceneError, match="root node must be an end effector"):
        build_scene(agent, route)


def test_root_is_body_1(scene):
    m = scene.model
    assert m.body(1).name == f"hand/{scene.agent.root}"
    assert m.body_parentid[1] == 0
    assert [m.joint(j).name for j in range(m.body_jntadr[1], m.body_jntadr[1] + m.body_jntnum[1])] == [
        "root/x", "root/z", "root/rot"]
    assert m.nbody == 1 + scene.agent.n_links + len(scene.agent.effectors) + len(scene.route.holds)
    assert m.nu == scene.agent.n_links + len(scene.agent.effectors) - 1
    assert m.neq == len(scene.agent.effectors) * len(scene.route.holds)
    assert not m.eq_active0.any()


def test_fk_matches_library_for_every_pivot(scene):
    rng = np.random.default_rng(1)
    m, d = scene.model, mujoco.MjData(scene.model)
    for pivot in scene.agent.effectors:
        rooting = Rooting(scene.agent, pivot)
        for _ in range(20):
            q, p = random_pose(rooting, rng)
            scene.set_pose(d, rooting, q, p, {e: rng.uniform(-3, 3) for e in scene.effectors})
            mujoco.mj_forward(m, d)
            vertices = rooting.vertices(q, p)
            for node in scene.agent.nodes:
                np.testing.assert_allclose(d.site_xpos[scene.node_site[node]][[0, 2]],
                                           vertices[rooting.vertex_of[node]], atol=1e-9)
            np.testing.assert_allclose(d.subtree_com[1][[0, 2]], rooting.com(q, p), atol=1e-9)
            np.testing.assert_allclose(scene.com(d), rooting.com(q, p), atol=1e-9)


def test_joint_mapping_round_trips(scene):
    rng = np.random.default_rng(2)
    d = mujoco.MjData(scene.model)
    for pivot in scene.agent.effectors:
        rooting = Rooting(scene.agent, pivot)
        # planner -> qpos -> planner
        q, p = random_pose(rooting, rng)
        scene.set_pose(d, rooting, q, p)
        q2, p2 = scene.pose(d, rooting)
        np.testing.assert_allclose(wrap(q2 - q), 0, atol=1e-12)
        np.testing.assert_allclose(p2, p, atol=1e-12)
        np.testing.assert_allclose(scene.hand_angles(d.qpos), 0, atol=1e-12)
        # qpos -> planner -> qpos (hand angles carried along)
        qpos = scene.qpos_from(rooting, *random_pose(rooting, rng), rng.uniform(-3, 3, len(scene.effectors)))
        q3, p3 = scene.q_from(rooting, qpos)
        back = scene.qpos_from(rooting, q3, p3, scene.hand_angles(qpos))
        np.testing.assert_allclose(wrap(back - qpos), 0, atol=1e-12)
        # batched = one by one
        qs = np.stack([random_pose(rooting, rng)[0] for _ in range(5)])
        batch = scene.qpos_from(rooting, qs, p)
        for k in range(5):
            np.testing.assert_allclose(batch[k], scene.qpos_from(rooting, qs[k], p), atol=1e-12)


def test_ctrl_for_targets_relative_joints_and_the_holding_wrist(scene):
    rng = np.random.default_rng(3)
    m, d = scene.model, mujoco.MjData(scene.model)
    holder = scene.effectors[-1]
    rooting = Rooting(scene.agent, holder)
    q, p = random_pose(rooting, rng)
    angle = rng.uniform(-3, 3)
    scene.set_pose(d, rooting, q, p, {holder: angle})
    scene.grab(m, d, holder, scene.holds[0])
    # at the target pose, every actuated joint already sits at its target except free wrists (0)
    ctrl = scene.ctrl_for(d, rooting, q)
    joint_value = d.qpos[m.jnt_qposadr[m.actuator_trnid[:, 0]]]
    free = [m.actuator(f"wrist/{e}").id for e in scene.effectors if e != holder]
    held = np.setdiff1d(np.arange(m.nu), free)
    np.testing.assert_allclose(wrap(ctrl[held] - joint_value[held]), 0, atol=1e-12)
    np.testing.assert_array_equal(ctrl[free], 0)
    # a different target moves the holding wrist by the change of its link's absolute angle
    # the same pose a whole turn away (as after a pivot switch round trip) gives the same targets
    q_turn = q.copy()
    q_turn[0] -= 2 * math.pi
    np.testing.assert_allclose(scene.ctrl_for(d, rooting, q_turn), ctrl, atol=1e-12)
    q_new = q.copy()
    q_new[0] += 0.3
    wrist = m.actuator(f"wrist/{holder}").id
    sign = 1 if holder == scene.agent.root else -1
    assert wrap(scene.ctrl_for(d, rooting, q_new)[wrist] - ctrl[wrist]) == pytest.approx(0.3 * sign)


def test_pin_wrists_always_target_zero(route):
    scene = build_scene(load_agent("two_arm"), route, SceneOptions(grip="pin"))
    d = mujoco.MjData(scene.model)
    rooting = Rooting(scene.agent, "left_hand")
    q = np.array([0.5, 1.0, -0.4, 0.8])
    scene.set_pose(d, rooting, q, np.zeros(2), {"left_hand": 1.0})
    scene.grab(scene.model, d, "left_hand", "o")
    ctrl = scene.ctrl_for(d, rooting, q)
    for e in scene.effectors:
        assert ctrl[scene.model.actuator(f"wrist/{e}").id] == 0


def hold_for(scene, rooting, q, seconds):
    """Grab the start hold with the pivot at rest in pose q, track q; worst hand distance and final pose."""
    m, d = scene.model, mujoco.MjData(scene.model)
    hold = scene.route.start[rooting.pivot]
    scene.set_pose(d, rooting, q, scene.hold_position(hold))
    scene.grab(m, d, rooting.pivot, hold)
    worst = 0.0
    while d.time < seconds:
        d.ctrl[:] = scene.ctrl_for(d, rooting, q)
        for _ in range(round(scene.agent.control_dt / m.opt.timestep)):
            mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        worst = max(worst, float(np.linalg.norm(scene.effector_position(d, rooting.pivot) - scene.hold_position(hold))))
    return worst, d


@pytest.mark.parametrize("q0", [0.0, math.pi / 2, -math.pi / 2])
def test_weld_grip_holds_a_pose_under_gravity(route, q0):
    scene = build_scene(load_agent("two_arm"), route, SceneOptions(grip="weld"))
    rooting = Rooting(scene.agent, "left_hand")
    q = np.array([q0, 0.5, 0.3, 0.5])
    worst, d = hold_for(scene, rooting, q, 2.0)
    assert worst < 0.005
    q_end, _ = scene.pose(d, rooting)
    # the actuators hold the pose, sideways too (gravity torque ~6 N m at the pivot wrist)
    assert np.abs(wrap(rooting.link_angles(q_end) - rooting.link_angles(q))).max() < 0.05
    assert scene.active_grips(d) == {"left_hand": "start"}


def test_pin_grip_holds_while_the_body_swings(route):
    scene = build_scene(load_agent("two_arm"), route, SceneOptions(grip="pin"))
    rooting = Rooting(scene.agent, "left_hand")
    q = np.array([math.pi / 2, 0.3, 0.3, 0.3])  # COM beside the hold: the body must swing down
    worst, d = hold_for(scene, rooting, q, 2.0)
    assert worst < 0.005
    q_end, _ = scene.pose(d, rooting)
    assert abs(wrap(q_end[0] - q[0])) > 0.5


def test_actuators_track_a_moving_target_at_the_rate_limit(route):
    """Holding one hold, every joint follows a target moving at the agent's rate limit."""
    scene = build_scene(load_agent("two_arm"), route)
    m, d = scene.model, mujoco.MjData(scene.model)
    rooting = Rooting(scene.agent, "left_hand")
    q0 = np.array([math.pi / 2, 1.2, 0.0, 1.2])
    scene.set_pose(d, rooting, q0, scene.hold_position("start"))
    scene.grab(m, d, "left_hand", "start")
    substeps = round(scene.agent.control_dt / m.opt.timestep)
    worst = 0.0
    for tick in range(100):
        phase = tick * rooting.max_step / 0.6  # amplitude 0.6 rad: peak speed = the rate limit
        q = q0 + 0.6 * np.sin(phase)
        d.ctrl[:] = scene.ctrl_for(d, rooting, q)
        for _ in range(substeps):
            mujoco.mj_step(m, d)
        q_now, _ = scene.pose(d, rooting)
        worst = max(worst, float(np.abs(wrap(rooting.link_angles(q_now) - rooting.link_angles(q))).max()))
    assert np.isfinite(d.qpos).all() and d.warning.number.sum() == 0
    assert worst < 0.1, worst  # measured 0.067: kv / kp * rate lag plus gravity sag


def test_grab_writes_the_current_relative_pose(route):
    """Grabbing 3 cm from the hold keeps the hand where it is (no jump onto the hold)."""
    for grip in ("weld", "pin"):
        scene = build_scene(load_agent("chain4"), route, SceneOptions(grip=grip))
        m, d = scene.model, mujoco.MjData(scene.model)
        rooting = Rooting(scene.agent, "left_hand")
        q = np.array([-1.2, 0.3, 0.4, 0.3])
        start = scene.hold_position("o") + [0.03, 0.0]
        scene.set_pose(d, rooting, q, start, {"left_hand": 0.7})
        scene.grab(m, d, "left_hand", "o")
        for _ in range(250):
            d.ctrl[:] = scene.ctrl_for(d, rooting, q)
            mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        assert np.linalg.norm(scene.effector_position(d, "left_hand") - start) < 0.002
        if grip == "weld":
            assert scene.hand_angles(d.qpos)[0] == pytest.approx(0.7, abs=0.01)


def test_grips_switch_and_release_to_free_fall(route):
    scene = build_scene(load_agent("two_arm"), route)
    m, d = scene.model, mujoco.MjData(scene.model)
    rooting = Rooting(scene.agent, "left_hand")
    q = np.array([0.2, 0.8, -0.5, 0.9])
    scene.set_pose(d, rooting, q, np.zeros(2))
    scene.grab(m, d, "left_hand", "o")
    scene.grab(m, d, "right_hand", "left1")
    assert scene.active_grips(d) == {"left_hand": "o", "right_hand": "left1"}
    scene.grab(m, d, "right_hand", "left2")  # an effector holds one hold at a time
    assert scene.active_grips(d) == {"left_hand": "o", "right_hand": "left2"}
    assert d.eq_active[scene.grip_id("right_hand", "left2")] == 1
    for e in scene.effectors:
        scene.release(d, e)
    assert scene.active_grips(d) == {}
    d.ctrl[:] = scene.ctrl_for(d, rooting, q)  # actuators hold the pose while it falls
    mujoco.mj_forward(m, d)
    com0, h, k = d.subtree_com[1].copy(), m.opt.timestep, 50
    coms = []
    for _ in range(2):
        for _ in range(k):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        coms.append(d.subtree_com[1].copy())
    acc = (coms[1] - 2 * coms[0] + com0) / (k * h) ** 2
    np.testing.assert_allclose(acc, m.opt.gravity, atol=1e-3)


def test_xml_round_trip_matches_the_built_model(scene, tmp_path):
    scene = build_scene(scene.agent, scene.route)  # fresh: grabs write into model.eq_data
    path = tmp_path / "scene.xml"
    path.write_text(scene.to_xml())
    m1, m2 = scene.model, mujoco.MjModel.from_xml_path(str(path))
    for count in ("nq", "nv", "nu", "nbody", "njnt", "ngeom", "nsite", "neq", "ncam", "nlight", "nmat", "ntex"):
        assert getattr(m2, count) == getattr(m1, count), count
    for field in ("body_mass", "body_inertia", "body_ipos", "jnt_range", "jnt_limited", "dof_armature",
                  "actuator_gainprm", "actuator_biasprm", "actuator_ctrlrange", "actuator_forcerange",
                  "eq_data", "eq_solref", "eq_type", "eq_obj1id", "eq_obj2id", "opt.timestep"):
        obj1, obj2, name = (m1.opt, m2.opt, "timestep") if field.startswith("opt.") else (m1, m2, field)
        np.testing.assert_allclose(getattr(obj2, name), getattr(obj1, name), atol=1e-12, err_msg=field)
    assert m2.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    rng = np.random.default_rng(4)
    d1, d2 = mujoco.MjData(m1), mujoco.MjData(m2)
    for _ in range(10):
        d1.qpos[:] = d2.qpos[:] = rng.uniform(-3, 3, m1.nq)
        mujoco.mj_kinematics(m1, d1)
        mujoco.mj_kinematics(m2, d2)
        mujoco.mj_comPos(m1, d1)
        mujoco.mj_comPos(m2, d2)
        np.testing.assert_allclose(d2.xpos, d1.xpos, atol=1e-12)
        np.testing.assert_allclose(d2.site_xpos, d1.site_xpos, atol=1e-12)
        np.testing.assert_allclose(d2.subtree_com, d1.subtree_com, atol=1e-12)


def test_every_element_is_named(scene):
    m = scene.model
    for obj, count in ((mujoco.mjtObj.mjOBJ_BODY, m.nbody), (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
                       (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom), (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
                       (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu), (mujoco.mjtObj.mjOBJ_EQUALITY, m.neq),
                       (mujoco.mjtObj.mjOBJ_CAMERA, m.ncam), (mujoco.mjtObj.mjOBJ_LIGHT, m.nlight)):
        names = [mujoco.mj_id2name(m, obj, i) for i in range(1 if obj == mujoco.mjtObj.mjOBJ_BODY else 0, count)]
        assert all(names) and len(set(names)) == len(names), obj
    assert m.ncam >= 2 and m.camera("track").id >= 0 and m.camera("route").id >= 0
    assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (1280, 720)


def test_route_camera_sees_every_hold(scene):
    m, d = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_forward(m, d)
    cam = m.camera("route").id
    pos, rot = d.cam_xpos[cam], d.cam_xmat[cam].reshape(3, 3)
    half_h = math.tan(math.radians(m.cam_fovy[cam]) / 2)
    half_w = half_h * m.vis.global_.offwidth / m.vis.global_.offheight
    for h in scene.holds:
        local = rot.T @ (d.site_xpos[m.site(f"hold/{h}").id] - pos)  # camera looks along its -z
        assert local[2] < 0
        assert abs(local[0] / -local[2]) < 0.95 * half_w and abs(local[1] / -local[2]) < 0.95 * half_h, h


def test_bad_options_raise_one_line_errors():
    with pytest.raises(SceneError, match="grip='glue'"):
        SceneOptions(grip="glue")
    with pytest.raises(SceneError, match="kp"):
        SceneOptions(kp=-1.0)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stick_mj", *args], capture_output=True, text=True, timeout=60)


def test_model_cli_writes_a_loadable_file(tmp_path):
    out = tmp_path / "scene.xml"
    result = run_cli("model", "--agent", "two_arm", "--route", "standard", "--grip", "pin", "-o", str(out))
    assert result.returncode == 0, result.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.body(1).name == "hand/left_hand"
    assert model.eq_type[0] == mujoco.mjtEq.mjEQ_CONNECT


@pytest.mark.parametrize("args", [("--agent", "octopus"), ("--route", "nowhere.json")])
def test_model_cli_bad_input_exits_2_with_one_line(tmp_path, args):
    out = tmp_path / "scene.xml"
    result = run_cli("model", *args, "-o", str(out))
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and result.stderr.startswith("stick-mj: error:")
    assert not out.exists()
