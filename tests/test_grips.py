"""The grip model: bounded moment and force, breaks, real falls, loads, motor noise, effort."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.infra.exceptions import PlannerError, SceneError
from stick_mj.simulation.body import JointStep
from stick_mj.simulation.physics_body import PhysicsBody
from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.simulation.servo import PhysicsOptions
from stick_mj.world.agents import chain4, two_arm
from stick_mj.world.grips import SMALLEST_LIMIT, GripLimits, body_weight, default_limits, limit_problem, resolve_limits
from stick_mj.world.routes import route_from_dict

ROUTE = route_from_dict({
    "name": "one-hold",
    "holds": {"start": [0.0, 0.0], "a": [0.3, 0.2]},
    "start": {"left_hand": "start"},
    "sequence": ["a"],
})
DOWN = np.array([-math.pi / 2, 0.0, 0.0, 0.0])  # chain4 hanging straight down: COM under the hold


def hanging(q: np.ndarray, **scene: object) -> PhysicsBody:
    be = PhysicsBody(chain4(), ROUTE, SceneOptions(**scene))
    be.reset("left_hand", q, {"left_hand": "start"})
    return be


def first_link_angle(be: PhysicsBody) -> float:
    return float(be.actual_pose()[0][0])


def tilted(offset_angle: float) -> np.ndarray:
    """chain4 straight, turned by ``offset_angle`` from hanging: its COM is 0.4 sin(angle) off the hold."""
    return np.array([-math.pi / 2 + offset_angle, 0.0, 0.0, 0.0])


def test_default_limits_are_human_scaled_and_below_one_newton_metre():
    for agent in (chain4(), two_arm()):
        limits = default_limits(agent)
        assert limits.force == pytest.approx(1000 / (70 * 9.81) * body_weight(agent))
        assert 0 < limits.torque <= 1.0
        level_hold = body_weight(agent) * agent.total_length / 2  # the body held out level from one hand
        assert limits.torque < 0.15 * level_hold
    assert resolve_limits(chain4(), 0.3, None).torque == 0.3


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, "1", True])
def test_bad_grip_values_are_one_line_errors(bad):
    with pytest.raises(SceneError, match="grip_torque"):
        SceneOptions(grip="hand", grip_torque=bad)
    with pytest.raises(SceneError, match="grip_force"):
        SceneOptions(grip="hand", grip_force=bad)
    with pytest.raises(SceneError, match="grip_force"):
        GripLimits(torque=0.1, force=0.0)
    with pytest.raises(PlannerError, match="motor_noise"):
        PhysicsOptions(motor_noise=-0.1)


@settings(max_examples=200, deadline=None)
@given(value=st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10, 10 ** 7))
def test_one_rule_for_grip_limits(value):
    """0 or a number from SMALLEST_LIMIT to the range's top: the library's, the CLI's and the sweep files' rule."""
    torque_ok = value == 0 or SMALLEST_LIMIT <= value <= 1e3
    force_ok = SMALLEST_LIMIT <= value <= 1e6
    assert (limit_problem("grip_torque", value) is None) == torque_ok
    assert (limit_problem("grip_force", value) is None) == force_ok
    if not torque_ok:
        with pytest.raises(SceneError, match="grip_torque"):
            SceneOptions(grip="hand", grip_torque=value)


def test_a_hand_holds_a_small_offset_and_turns_under_a_large_one():
    """Below grip_torque the friction holds the body still; above it the body turns towards hanging."""
    limits = default_limits(chain4())
    weight = body_weight(chain4())
    small = math.asin(0.4 * limits.torque / (weight * 0.4))  # gravity moment 0.4 x the limit
    large = math.asin(min(1.0, 4.0 * limits.torque / (weight * 0.4)))
    be = hanging(tilted(small), grip="hand")
    start = first_link_angle(be)
    for _ in range(50):
        be.apply(JointStep(np.zeros(4)))
    assert abs(first_link_angle(be) - start) < 0.02
    assert be.monitor.peak_moment.max() <= limits.torque + 1e-9
    be = hanging(tilted(large), grip="hand")
    start = first_link_angle(be)
    for _ in range(50):
        be.apply(JointStep(np.zeros(4)))
    assert first_link_angle(be) < start - 0.1  # swung down towards hanging
    summary = be.summary_fields()
    assert summary["peak_grip_moment"] <= summary["grip_torque"] + 1e-9
    assert summary["peak_grip_moment_ratio"] == pytest.approx(1.0, abs=1e-6)  # it slipped at the limit


def test_a_hand_under_its_moment_limit_does_not_creep_on_its_hold():
    """Dry friction below ``grip_torque`` keeps the hand's angle on the hold (MuJoCo's default
    friction softness let it creep: 0.55 rad in a second at 2 N m of a 5 N m grip)."""
    weight = body_weight(chain4())
    be = hanging(tilted(math.asin(2.0 / (weight * 0.4))), grip="hand", grip_torque=5.0)
    moment = be.model.tendon("grip/left_hand/moment").id
    start = float(be.data.ten_length[moment])
    for _ in range(50):
        be.apply(JointStep(np.zeros(4)))
    assert be.monitor.moment[0] == pytest.approx(2.0, rel=0.1)  # the hold carries the body's moment
    assert abs(float(be.data.ten_length[moment]) - start) < 0.02


def test_a_pinned_body_off_the_vertical_swings_and_a_weld_does_not():
    be = hanging(tilted(0.3), grip="pin")
    start = first_link_angle(be)
    angles = []
    for _ in range(40):
        be.apply(JointStep(np.zeros(4)))
        angles.append(first_link_angle(be))
    assert min(angles) < start - 0.25  # through the vertical: no static moment
    assert be.summary_fields()["peak_grip_moment"] == 0.0
    weld = hanging(tilted(0.3), grip="weld")
    for _ in range(40):
        weld.apply(JointStep(np.zeros(4)))
    assert abs(first_link_angle(weld) - (-math.pi / 2 + 0.3)) < 0.05
    assert weld.summary_fields()["peak_grip_moment"] > 1.0  # what it took to hold it


def test_an_overloaded_grip_breaks_and_the_body_falls_to_the_floor():
    weight = body_weight(chain4())
    be = hanging(DOWN, grip="hand", grip_force=0.5 * weight)  # cannot even hang
    ok = True
    ticks = 0
    while ok and ticks < 200:
        ok = be.apply(JointStep(np.zeros(4)))
        ticks += 1
    assert not ok and be.stop_reason == "fell"
    summary = be.summary_fields()
    assert summary["grip_breaks"] == 1 and summary["falls"] == 1
    assert be.com()[1] < be.scene.floor_z
    # the break came after the documented window, not at the first overloaded step
    assert ticks * chain4().control_dt > be.scene.grip_limits.break_window
    strong = hanging(DOWN, grip="hand", grip_force=2.0 * weight)
    assert all(strong.apply(JointStep(np.zeros(4))) for _ in range(100))
    assert strong.summary_fields()["grip_breaks"] == 0
    assert strong.summary_fields()["peak_grip_force"] == pytest.approx(weight, rel=0.05)  # hanging still


def test_a_fall_ends_the_climb_with_reason_fell():
    from stick_mj.commands.climb import climb

    summary = climb(chain4(), ROUTE, "nprs-gd", seed=0,
                    scene_options=SceneOptions(grip="hand", grip_force=0.5 * body_weight(chain4())))
    assert summary["reason"] == "fell" and not summary["reached_finish"]
    assert summary["grip_breaks"] >= 1


def test_grip_loads_match_the_constraint_force_mujoco_reports():
    """The monitor's force is the norm of the grip's own efc rows (here: hanging still = the weight)."""
    be = hanging(DOWN, grip="pin")
    for _ in range(50):
        be.apply(JointStep(np.zeros(4)))
    d = be.data
    rows = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert be.monitor.force[0] == pytest.approx(float(np.linalg.norm(d.efc_force[rows])))
    assert be.monitor.force[0] == pytest.approx(body_weight(chain4()), rel=0.02)


def test_motor_noise_changes_the_run_and_the_seed_repeats_it():
    def run(noise: float, seed: int) -> np.ndarray:
        be = PhysicsBody(chain4(), ROUTE, SceneOptions(grip="hand"), PhysicsOptions(motor_noise=noise), seed=seed)
        be.reset("left_hand", DOWN, {"left_hand": "start"})
        for _ in range(20):
            be.apply(JointStep(np.zeros(4)))
        return be.data.qpos.copy()

    quiet, a, b, other = run(0.0, 0), run(0.5, 0), run(0.5, 0), run(0.5, 1)
    assert np.array_equal(a, b)
    assert not np.allclose(a, quiet, atol=1e-6) and not np.allclose(a, other, atol=1e-6)


def test_effort_is_zero_at_rest_and_grows_with_motion():
    be = hanging(DOWN, grip="weld")
    for _ in range(10):
        be.apply(JointStep(np.zeros(4)))
    still = be.summary_fields()["effort_work_j"]
    for _ in range(20):
        be.apply(JointStep(np.array([0.0, 0.04, 0.04, 0.04])))
    moving = be.summary_fields()
    assert moving["effort_work_j"] > still + 0.01 and moving["effort_torque_sq"] > 0


@settings(max_examples=10, deadline=None)
@given(torque=st.just(0.0) | st.floats(SMALLEST_LIMIT, 1.0), tilt=st.floats(-1.2, 1.2))
def test_the_grip_moment_never_exceeds_grip_torque(torque, tilt):
    be = hanging(tilted(tilt), grip="hand", grip_torque=torque)
    for _ in range(10):
        be.apply(JointStep(np.array([0.0, 0.03, -0.03, 0.03])))
    assert be.monitor.peak_moment.max() <= torque + 1e-9


def test_hand_scene_has_one_moment_tendon_per_effector_on_the_link_angle():
    """The tendon's length is the hand's absolute angle (MuJoCo's own body orientation)."""
    scene = build_scene(two_arm(), ROUTE, SceneOptions(grip="hand"))
    m = scene.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    d.qpos[:] = rng.uniform(-1, 1, m.nq)
    mujoco.mj_forward(m, d)
    for e in scene.effectors:
        length = d.ten_length[m.tendon(f"grip/{e}/moment").id]
        x = d.xmat[m.body(f"hand/{e}").id].reshape(3, 3)[:, 0]  # the hand's +x axis in the (x, z) plane
        assert math.isclose(math.remainder(length - math.atan2(x[2], x[0]), 2 * math.pi), 0.0, abs_tol=1e-9)


def test_the_rerun_recording_plots_the_grip_load(tmp_path):
    from stick_mj.commands.climb import ClimbOutputs, climb
    from stick_mj.visual.rerun_log import read_entities

    path = tmp_path / "grip.rrd"
    summary = climb(chain4(), ROUTE, "nprs-gd", seed=0, max_ticks=20,
                    outputs=ClimbOutputs(rerun=path), scene_options=SceneOptions(grip="hand"))
    counts = read_entities(path)
    assert counts["/scalars/grip/force"] == counts["/scalars/grip/moment"] == summary["ticks"] + 1


@pytest.mark.parametrize("domain", ["chain4", "two_arm"])
def test_the_suite_has_the_hand_grip_as_a_task_option(domain):
    """task_kwargs grip="hand": the scene's honest grip; its moment on the hold stays bounded."""
    from tasks import suite

    env = suite.load(domain, "reach", task_kwargs={"random": 0, "grip": "hand"})
    physics = env.physics
    limits = physics.scene.grip_limits
    assert physics.scene.options.grip == "hand" and limits.torque <= 1.0
    spec = env.action_spec()
    rng = np.random.default_rng(0)
    env.reset()
    friction = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON)
    peak = 0.0
    for _ in range(60):
        env.step(rng.uniform(spec.minimum, spec.maximum).astype(spec.dtype))
        d = physics.data.ptr
        mujoco.mj_forward(physics.model.ptr, d)  # the legacy step leaves efc_force a step behind efc_type
        rows = d.efc_type[:d.nefc] == friction
        peak = max(peak, float(np.abs(d.efc_force[:d.nefc][rows]).max(initial=0.0)))
        held = {physics.scene.effectors.index(e) for e in physics.active_holds()}
        tendons = physics.model.ptr.tendon_frictionloss
        assert all((tendons[k] > 0) == (k in held) for k in range(len(tendons)))  # friction only while held
    assert 0 < peak <= limits.torque + 1e-9


def test_a_reset_frees_the_moment_and_wrist_limits_of_hands_no_longer_holding():
    """Grip limits live in the model: starting over must not leave a hand's tendon or wrist limited."""
    be = hanging(DOWN, grip="hand")
    m = be.model
    right = m.actuator("wrist/right_hand").id
    be.scene.grab(m, be.data, "right_hand", "a")  # both hands hold
    assert m.actuator_forcerange[right, 1] == pytest.approx(be.scene.grip_limits.torque)
    be.reset("left_hand", DOWN, {"left_hand": "start"})  # only the left hand holds again
    assert m.actuator_forcerange[right, 1] == be.scene.options.forcerange
    assert m.tendon_frictionloss[m.tendon("grip/right_hand/moment").id] == 0.0
    assert m.tendon_frictionloss[m.tendon("grip/left_hand/moment").id] == pytest.approx(be.scene.grip_limits.torque)


@settings(max_examples=50, deadline=None)
@given(state=st.lists(st.floats(0.0, 1e3, allow_nan=False), min_size=8, max_size=8))
def test_grip_loads_state_round_trips(state):
    """A monitor restored from another's state measures on exactly as that one would."""
    scene = build_scene(two_arm(), ROUTE, SceneOptions(grip="hand"))
    array = np.array(state).reshape(4, 2)
    array[1] = np.floor(array[1])  # (breaks are counts)
    a, b = scene.grip_monitor(), scene.grip_monitor()
    a.set_state(array)
    b.set_state(a.get_state())
    np.testing.assert_array_equal(a.get_state(), b.get_state())
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    assert a.measure(data, scene.model) == b.measure(data, scene.model)
    np.testing.assert_array_equal(a.get_state(), b.get_state())


def _pulsed(grip_force_share: float, on: int, period: int, steps: int) -> tuple[PhysicsBody, np.ndarray]:
    """chain4 hanging still from a pin, pulled down by one body weight for ``on`` of every
    ``period`` physics steps (a load chattering across the limit); the grip force of every step."""
    weight = body_weight(chain4())
    be = hanging(DOWN, grip="pin", grip_force=grip_force_share * weight)
    for _ in range(30):
        be.apply(JointStep(np.zeros(4)))
    hand = be.model.body("hand/right_hand").id
    forces = []
    for t in range(steps):
        be.data.xfrc_applied[hand, 2] = -weight if t % period < on else 0.0
        be.stepper.run(1)
        forces.append(be.monitor.force[0])
        if be.monitor.breaks.sum():
            break
    return be, np.array(forces) / weight


def test_a_chattering_overload_breaks_the_grip():
    """Pulses of 2 body weights on a 1.5 body-weight grip, each far shorter than the break window,
    above the limit 40% of the time: the overloads add up and the grip breaks (a timer reset at
    every step below the limit never would); 10% of the time, it holds."""
    dt = chain4().control_dt / 10
    window = default_limits(chain4()).break_window
    be, forces = _pulsed(1.5, on=6, period=15, steps=1500)
    over = forces > 1.5
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, over.astype(int), 0])))[::2]
    assert runs.max() * dt < window  # every overload is shorter than the window
    assert be.monitor.breaks.tolist() == [1, 0]
    assert 0.3 < over.mean() < 0.5
    be, forces = _pulsed(1.5, on=3, period=30, steps=1500)
    assert be.monitor.breaks.sum() == 0 and len(forces) == 1500 and (forces > 1.5).mean() > 0.05


def test_one_overload_shorter_than_the_window_is_let_through_and_a_longer_one_breaks():
    dt = chain4().control_dt / 10
    steps = round(default_limits(chain4()).break_window / dt)
    be, _ = _pulsed(1.5, on=steps - 5, period=10 ** 6, steps=steps + 100)
    assert be.monitor.breaks.sum() == 0
    be, forces = _pulsed(1.5, on=steps + 5, period=10 ** 6, steps=steps + 100)
    assert be.monitor.breaks.sum() == 1
    assert abs((forces > 1.5).sum() - steps) <= 1  # a sustained overload breaks after the window


def test_a_weld_reports_the_moment_of_the_body_it_holds_level():
    """chain4 held out level from a welded hand, at rest: the hold's moment is the body's weight
    times the COM's horizontal distance from the hold (computed here by hand from the pose), not
    the norm of the weld's rotational rows (twice it)."""
    be = hanging(np.array([0.0, 0.0, 0.0, 0.0]), grip="weld")
    for _ in range(150):
        be.apply(JointStep(np.zeros(4)))
    weight = body_weight(chain4())
    by_hand = weight * abs(float(be.com()[0] - be.scene.hold_position("start")[0]))
    assert by_hand > 1.0  # a real lever arm
    assert be.monitor.moment[0] == pytest.approx(by_hand, rel=0.01)
    rows = be.data.efc_force[:be.data.ne]
    assert float(np.linalg.norm(rows[3:6])) == pytest.approx(2 * by_hand, rel=0.01)
