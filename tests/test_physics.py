"""The physics backend: grasp/release without jumps, pivot switches, mink local phase, divergence."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from stick_mj.infra.exceptions import PlannerError
from stick_mj.simulation.body import JointStep
from stick_mj.simulation.physics_body import PhysicsBody
from stick_mj.simulation.scene import SceneOptions
from stick_mj.simulation.servo import PhysicsOptions
from stick_mj.world.agents import chain4, two_arm
from stick_mj.world.routes import route_from_dict

ROUTE = route_from_dict({
    "name": "two-holds",
    "holds": {"start": [0.0, -0.1], "a": [0.3, 0.2], "b": [-0.3, 0.2]},
    "start": {"left_hand": "start"},
    "sequence": ["a", "b"],
})
HANG = {"chain4": np.array([-2.0, 0.0, 2.0, 0.0]), "two_arm": np.array([-1.9, 0.6, -1.6, 0.6])}


def backend(agent) -> PhysicsBody:
    be = PhysicsBody(agent, ROUTE)
    be.reset("left_hand", HANG[agent.name], {"left_hand": "start"})
    return be


def hinge_targets_match(be: PhysicsBody) -> float:
    """Largest |ctrl - hinge position| over the actuators that hold the body (a whole turn shows as ~6.3).

    Free hands' wrists are left out: they target 0 and straighten the hand after a release.
    """
    m, d = be.model, be.data
    free = {f"wrist/{e}" for e in be.agent.effectors if e not in be.grips()}
    used = [i for i in range(m.nu) if m.actuator(i).name not in free]
    adr = m.jnt_qposadr[m.actuator_trnid[used, 0]]
    return float(np.abs(d.ctrl[used] - d.qpos[adr]).max())


@pytest.mark.parametrize("make", [chain4, two_arm])
def test_pivot_switches_keep_targets_and_pose(make):
    """Switch the pivot back and forth many times: no target jumps, no motion, always a hold."""
    be = backend(make())
    for _ in range(25):
        be.apply(JointStep(np.zeros(be.rooting.n)))
    for k in range(8):
        pivot = be.rooting.pivot
        free = "right_hand" if pivot == "left_hand" else "left_hand"
        hand = be.effector_position(free)
        be.grasp(free, "a" if k % 2 == 0 else "b", release=pivot)
        assert be.rooting.pivot == free and set(be.grips()) == {free}
        assert np.allclose(be.effector_position(free), hand, atol=1e-9)  # grabbed where the hand was
        q, pivot = be.actual_pose()
        q_scene, pivot_scene = be.scene.pose(be.data, be.rooting)  # the affine fast path is Scene.pose
        assert np.allclose(q, q_scene) and np.allclose(pivot, pivot_scene)
        servo, hands = be.servo, be.scene.hand_angles(be.data.qpos)
        slow = be.scene.qpos_from(be.rooting, servo.q_ref, pivot, hands)
        fast = be.scene.joint_map(be.rooting).qpos(be.rooting, servo.q_ref, pivot, hands)
        assert np.allclose(fast, slow)  # mink's start, by the joint map
        assert np.abs(servo.q_cmd - q).max() < 0.1 and np.abs(servo.q_ref - q).max() < 0.1  # same 2 pi branch
        for _ in range(10):
            assert be.apply(JointStep(np.zeros(be.rooting.n)))
            assert hinge_targets_match(be) < 0.2
        assert np.linalg.norm(be.effector_position(free) - hand) < 2e-3  # the new pivot holds
        assert np.abs(be.data.qvel).max() < 1.0
    assert be.metrics.falls == 0 and not be.metrics.diverged


def test_mapping_round_trip_through_qpos():
    """pose() after set_pose gives back q and pivot in either rooting."""
    be = backend(two_arm())
    for pivot in ("left_hand", "right_hand"):
        r = be.rooting_at(pivot)
        q = np.array([-1.0, 0.7, 0.4, 1.1]) if pivot == "left_hand" else np.array([2.0, -0.7, -2.5, -1.1])
        be.scene.set_pose(be.data, r, q, np.array([0.1, 0.2]))
        mujoco.mj_kinematics(be.model, be.data)
        q_back, p_back = be.scene.pose(be.data, r)
        assert np.allclose(p_back, [0.1, 0.2]) and np.allclose(np.cos(q_back - q), 1.0)
        assert np.allclose(be.effector_position(pivot), [0.1, 0.2])


def test_several_holds_at_once_and_release():
    be = backend(chain4())
    be.grasp("right_hand", "a", release=None)  # both hands hold
    assert be.grips() == {"left_hand": "start", "right_hand": "a"} and be.rooting.pivot == "left_hand"
    for _ in range(10):
        assert be.apply(JointStep(np.zeros(4)))
    be.scene.release(be.data, "left_hand")
    assert be.grips() == {"right_hand": "a"}


def test_mink_local_phase_moves_the_free_hand_to_its_goal():
    be = backend(chain4())
    goal = np.array(ROUTE.holds["a"])
    start = np.linalg.norm(be.effector_position("right_hand") - goal)
    r = be.rooting
    for _ in range(150):
        q, p = be.reference_pose()
        dq = r.clamp_step(be.local_step([("right_hand", goal)], 0.5 * (p[0] + goal[0])))
        be.apply(JointStep(dq))
        if be.reached("right_hand", "a"):
            break
    assert start > 0.3 and be.reached("right_hand", "a")
    assert be.metrics.joint_limit_violations == 0 and be.metrics.falls == 0
    assert 0 < be.metrics.peak_force_ratio <= 1.0 and be.metrics.max_tracking_error > 0


def test_divergence_is_reported_not_raised():
    be = backend(chain4())
    be.data.qvel[:] = np.nan
    assert be.apply(JointStep(np.zeros(4))) is False
    assert be.metrics.diverged and "BADQVEL" in be.metrics.divergence  # MuJoCo reset the state and warned
    assert be.apply(JointStep(np.zeros(4))) is False  # stays stopped


def test_bad_options_are_one_line_errors():
    with pytest.raises(PlannerError, match="slack"):
        PhysicsOptions(slack=-1.0)
    with pytest.raises(PlannerError, match="damping"):
        PhysicsOptions(damping=math.inf)


@pytest.mark.parametrize("allow", [True, False])
def test_letting_go_of_every_hold_is_a_fall(allow):
    from stick_mj.simulation.scene import SceneOptions

    be = PhysicsBody(chain4(), ROUTE, SceneOptions(allow_falls=allow))
    be.reset("left_hand", HANG["chain4"], {"left_hand": "start"})
    be.scene.release(be.data, "left_hand")
    z0 = be.com()[1]
    ok = [be.apply(JointStep(np.zeros(4))) for _ in range(10)]
    assert be.metrics.falls == 1
    if allow:
        assert all(ok) and be.com()[1] < z0 - 0.1  # free fall: ~0.2 m in 0.2 s
    else:
        assert ok[0] is False and "does not allow falling" in be.metrics.divergence


@pytest.mark.parametrize("make", [chain4, two_arm])
def test_a_climb_starting_on_the_non_root_hand_tracks_its_reference(make):
    """The right hand is not the model's root: its rooting's qpos map lands a turn away."""
    from stick_mj.commands.climb import climb

    route = route_from_dict({"name": "right_start", "holds": {"s": [0.0, -0.1], "a": [-0.3, 0.0], "b": [-0.5, 0.2]},
                             "start": {"right_hand": "s"}, "sequence": ["a", "b"]})
    summary = climb(make(), route, controller="nprs-gd", backend="physics", seed=0)
    assert summary["reached_finish"] and summary["falls"] == 0
    assert summary["max_tracking_error_rad"] < 0.5


@pytest.mark.parametrize("speed, catches", [(0.02, False), (0.005, True)])
def test_a_catch_is_judged_on_the_hands_speed_now(speed, catches):
    """:meth:`PhysicsBody.catch` grabs only a hand slower than its speed *now*: the velocities
    mj_step leaves are those of the state before the step (here: at rest, stale), and a catch judged
    on them put 25.7 N on a 24.3 N hold (random wall 6)."""
    agent = two_arm()
    at = backend(agent).effector_position("right_hand")
    route = route_from_dict({"name": "catch", "holds": {"start": [0.0, -0.1], "c": [float(at[0]), float(at[1])]},
                             "start": {"left_hand": "start"}, "sequence": ["c"]})
    be = PhysicsBody(agent, route, SceneOptions(grip="hand"))
    be.reset("left_hand", HANG["two_arm"], {"left_hand": "start"})
    m, d = be.model, be.data
    jacobian = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacobian, None, be.scene.node_site["right_hand"])
    along = np.array([1.0, 0.0, 0.0])  # the hand moving across the hold at `speed`
    d.qvel[:] = np.linalg.lstsq(jacobian, speed * along, rcond=None)[0]  # d.cvel still says at rest
    be.catch("right_hand", "c", 0.01)
    assert bool(be._caught()) is catches
    assert (be.grips().get("right_hand") == "c") is catches
