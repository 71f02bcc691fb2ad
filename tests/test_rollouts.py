"""Rollouts: a batch of rollouts from a body's state is the body's own future, grips included."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from stick_mj.planning.planner import initial_pose
from stick_mj.simulation.body import JointStep
from stick_mj.simulation.physics_body import PhysicsBody
from stick_mj.simulation.rollouts import Rollouts
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import two_arm
from stick_mj.world.grips import body_weight
from stick_mj.world.routes import load_route


def _hanging(grip: str = "hand", ticks: int = 10) -> PhysicsBody:
    route = load_route("short")
    body = PhysicsBody(two_arm(), route, SceneOptions(grip=grip))
    pivot = next(iter(route.start))
    body.reset(pivot, initial_pose(body.rooting_at(pivot)), dict(route.start))
    for _ in range(ticks):
        body.apply(JointStep(np.zeros(body.rooting.n)))
    return body


def _random_ctrl(body: PhysicsBody, samples: int, steps: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ramp = np.linspace(0.0, 1.0, steps)[None, :, None]
    return body.data.ctrl[None, None] + 0.4 * rng.standard_normal((samples, 1, body.model.nu)) * ramp


def _step_body(body: PhysicsBody, data: mujoco.MjData, ctrl: np.ndarray):
    """Step a copy of the body's state with ``ctrl`` (steps, nu); per-step grip forces of its monitor."""
    monitor = body.scene.grip_monitor()
    forces = []
    for row in ctrl:
        data.ctrl[:] = row
        mujoco.mj_step(body.model, data)
        monitor.measure(data, body.model)
        forces.append(monitor.force)
    return np.array(forces)


def _assert_is_the_body(body: PhysicsBody, result, i: int, ctrl: np.ndarray) -> None:
    """Rollout ``i`` of ``result`` is the body stepped from its state with ``ctrl``, to the last bit."""
    data = mujoco.MjData(body.model)
    mujoco.mj_copyData(data, body.model, body.data)
    forces = _step_body(body, data, ctrl)
    np.testing.assert_array_equal(result.qpos[i, -1], data.qpos)
    np.testing.assert_allclose(result.grip_force[i], forces, atol=1e-9)


@pytest.mark.parametrize("grip", ["hand", "weld"])
def test_a_rollout_is_the_body_stepped_with_the_same_targets(grip):
    body = _hanging(grip)
    rollouts = Rollouts(body.scene, samples=6, threads=2)
    rollouts.sync(body.model)
    ctrl = _random_ctrl(body, 6, 120, seed=1)
    result = rollouts.run(body.data, ctrl)
    for i in (0, 5):
        _assert_is_the_body(body, result, i, ctrl[i])
    assert result.grip_force[:, :, 0].min() > 0 and result.grip_force[:, :, 1].max() == 0  # only the pivot holds
    assert rollouts.steps == 6 * 120


def test_grabbed_and_released_roll_out_what_follows_a_grasp_and_a_let_go():
    body = _hanging("hand")
    rollouts = Rollouts(body.scene, samples=4, threads=1)
    rollouts.sync(body.model)
    hold, reacher = "o", "right_hand"
    ctrl = _random_ctrl(body, 4, 60, seed=2)
    grabbed = rollouts.run(rollouts.grabbed(body.data, reacher, hold), ctrl)
    # the body itself after the same grasp (the grip's anchor, friction and wrist limit in its model)
    data = mujoco.MjData(body.model)
    mujoco.mj_copyData(data, body.model, body.data)
    body.scene.grab(body.model, data, reacher, hold)
    forces = _step_body(body, data, ctrl[3])
    np.testing.assert_array_equal(grabbed.qpos[3, -1], data.qpos)
    np.testing.assert_allclose(grabbed.grip_force[3], forces, atol=1e-9)
    assert grabbed.grip_force[3, :, 1].max() > 0
    # and after letting go of the pivot: a free fall, no grip force at all
    rollouts.sync(body.model)
    released = rollouts.run(rollouts.released(body.data, "left_hand"), ctrl)
    assert released.grip_force.max() == 0
    assert released.com[0, -1, 1] < released.com[0, 0, 1] - 0.5 * 9.81 * 0.1 ** 2  # falling


def test_effectors_and_com_are_the_scenes():
    body = _hanging("hand")
    rollouts = Rollouts(body.scene, samples=2, threads=1)
    rollouts.sync(body.model)
    ctrl = np.repeat(body.data.ctrl[None, None], 2, 0).repeat(5, 1)
    result = rollouts.run(body.data, ctrl)
    # derived fields are those of each step's start: the first record is the state now
    np.testing.assert_allclose(result.effector[0, 0, 0], body.effector_position("left_hand"), atol=1e-12)
    np.testing.assert_allclose(result.com[0, 0], body.com(), atol=1e-12)


def test_a_batch_of_the_wrong_size_is_refused():
    body = _hanging("hand", ticks=0)
    rollouts = Rollouts(body.scene, samples=3, threads=1)
    with pytest.raises(ValueError, match="3"):
        rollouts.run(body.data, np.zeros((2, 4, body.model.nu)))


def test_the_breaking_rule_breaks_a_rollouts_grips_where_the_body_would():
    """A hand grip a little above the hanging load: random swings break it in some rollouts, at
    the physics step at which the body's own monitor (stepped one mj_step at a time, from the
    body's overload) breaks it, and nowhere in the others."""
    route = load_route("short")
    limit = 1.1 * body_weight(two_arm())
    body = PhysicsBody(two_arm(), route, SceneOptions(grip="hand", grip_force=limit))
    pivot = next(iter(route.start))
    body.reset(pivot, initial_pose(body.rooting_at(pivot)), dict(route.start))
    for _ in range(10):
        body.apply(JointStep(np.zeros(body.rooting.n)))
    samples, steps = 8, 150
    rollouts = Rollouts(body.scene, samples=samples, threads=2)
    rollouts.sync(body.model)
    ctrl = _random_ctrl(body, samples, steps, seed=3)
    ctrl += 1.5 * np.random.default_rng(4).standard_normal((samples, 1, body.model.nu)) * np.linspace(0, 1, steps)[
        None, :, None]
    overload = body.monitor.get_state()[0]
    result = rollouts.run(body.data, ctrl, overload)
    expected = np.full((samples, len(body.scene.effectors)), -1)
    for i in range(samples):
        monitor = body.scene.grip_monitor()
        monitor.set_state(body.monitor.get_state())
        data = mujoco.MjData(body.model)
        mujoco.mj_copyData(data, body.model, body.data)
        for s, row in enumerate(ctrl[i]):
            data.ctrl[:] = row
            mujoco.mj_step(body.model, data)
            for e in monitor.measure(data, body.model):
                if expected[i, e] < 0:
                    expected[i, e] = s
    np.testing.assert_array_equal(result.breaks, expected)
    assert 0 < (result.breaks >= 0).any(axis=1).sum() < samples  # some rollouts break, some do not


def test_a_closed_loop_rollout_played_open_loop_is_the_same_trajectory():
    """A feedback law inside the rollouts (here a wrist torque against the pivot link's rate, set
    from each step's live state) gives targets that, played on the body from the same state, give
    the same trajectory to the last bit."""
    body = _hanging("hand")
    rollouts = Rollouts(body.scene, samples=3, threads=2)
    rollouts.sync(body.model)
    steps = 80
    base = _random_ctrl(body, 3, steps, seed=3)
    actuator, adr, dof, _ = body.servo.wrist_drive(body.rooting)
    gains = np.array([0.0, 0.5, -0.5])
    seen = []

    def law(k, state):
        seen.append(k)
        ctrl = base[:, k].copy()
        ctrl[:, actuator] = state.qpos[:, adr] + gains * state.qvel[:, dof]
        return ctrl

    result, played = rollouts.run_closed(body.data, steps, law)
    assert seen == list(range(steps)) and played.shape == (3, steps, body.model.nu)
    assert not np.array_equal(played[1], played[2])  # the law acted on each rollout's own state
    for i in (1, 2):
        _assert_is_the_body(body, result, i, played[i])
    opened = rollouts.run(body.data, played)
    np.testing.assert_array_equal(opened.qpos, result.qpos)
    np.testing.assert_array_equal(opened.effector, result.effector)
    assert rollouts.steps == 2 * 3 * steps
