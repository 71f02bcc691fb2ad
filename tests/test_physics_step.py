"""The one physics step (C loop) against the same physics stepped one mj_step at a time from Python."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.world.agents import chain4, two_arm
from stick_mj.world.grips import body_weight
from stick_mj.world.routes import route_from_dict

ROUTE = route_from_dict({
    "name": "two-holds",
    "holds": {"start": [0.0, 0.0], "a": [0.3, 0.0]},
    "start": {"left_hand": "start"},
    "sequence": ["a"],
})
SUBSTEPS = 10


def reference_loads(scene, data) -> tuple[list[float], list[float]]:
    """Each hand's grip force and moment from the last step's rows, written out in Python (connect
    grips: ``pin``, ``hand``; the weld's moment has its own test in test_grips.py)."""
    k = len(scene.effectors)
    force, moment = [0.0] * k, [0.0] * k
    index = {e: i for i, e in enumerate(scene.effectors)}
    of_eq = {scene.grip_id(e, h): index[e] for e in scene.effectors for h in scene.holds}
    of_tendon = {scene.model.tendon(f"grip/{e}/moment").id: index[e] for e in scene.effectors} \
        if scene.options.grip == "hand" else {}
    f = data.efc_force
    for r in range(0, data.ne, 3):
        e = of_eq[int(data.efc_id[r])]
        force[e] = math.sqrt(f[r] * f[r] + f[r + 1] * f[r + 1] + f[r + 2] * f[r + 2])
    for r in range(data.ne, data.ne + data.nf):
        if data.efc_type[r] == mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON and int(data.efc_id[r]) in of_tendon:
            moment[of_tendon[int(data.efc_id[r])]] = abs(f[r])
    return force, moment


class ReferenceRule:
    """The breaking rule of stick_mj.world.grips, one physics step at a time in Python: a leaky integrator
    of the time each grip's force is above the limit."""

    def __init__(self, scene):
        self.limits = scene.grip_limits
        self.decay, self.gain, self.threshold = self.limits.break_rule(float(scene.model.opt.timestep))
        k = len(scene.effectors)
        self.over, self.breaks = [0.0] * k, [0] * k
        self.peak_force, self.peak_moment = [0.0] * k, [0.0] * k

    def measure(self, force: list[float], moment: list[float]) -> list[int]:
        broken = []
        for e in range(len(force)):
            self.peak_force[e] = max(self.peak_force[e], force[e])
            self.peak_moment[e] = max(self.peak_moment[e], moment[e])
            self.over[e] = self.decay * self.over[e] + (self.gain if force[e] > self.limits.force else 0.0)
            if self.over[e] > self.threshold:
                self.over[e] = 0.0
                self.breaks[e] += 1
                broken.append(e)
        return broken


def hanging_pair(agent, grip: str, grip_force: float):
    """Two identical simulations of ``agent`` hanging from both holds of ``ROUTE``."""
    out = []
    for _ in range(2):
        scene = build_scene(agent, ROUTE, SceneOptions(grip=grip, grip_force=grip_force))
        data = mujoco.MjData(scene.model)
        q = np.zeros(scene.canonical.n)
        q[0] = -0.3
        scene.set_pose(data, scene.canonical, q, scene.hold_position("start"))
        mujoco.mj_forward(scene.model, data)
        scene.grab(scene.model, data, "left_hand", "start")
        scene.grab(scene.model, data, "right_hand", "a")
        mujoco.mj_forward(scene.model, data)
        out.append((scene, data))
    return out


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), agent=st.sampled_from(["two_arm", "chain4"]),
       grip=st.sampled_from(["hand", "pin"]), share=st.floats(0.3, 1.2), noise=st.sampled_from([0.0, 0.05]))
def test_the_c_loop_breaks_the_same_grips_at_the_same_steps_as_python(seed, agent, grip, share, noise):
    """Random pulls on the body (a new one every tick, some above the grips' limit, some below: a
    chattering load): the C loop and a Python loop of single mj_steps with the rule written out
    break the same grips at the same physics steps and end in the same state, bit for bit."""
    body = {"two_arm": two_arm, "chain4": chain4}[agent]()
    limit = share * body_weight(body)
    (scene, data), (ref_scene, ref_data) = hanging_pair(body, grip, limit)
    model, ref_model = scene.model, ref_scene.model
    monitor = scene.grip_monitor()
    breaks: list[tuple[int, str]] = []
    tick = [0]
    stepper = PhysicsStep(scene, model, data, monitor=monitor, motor_noise=noise, rng=np.random.default_rng(seed),
                          effort=True, on_break=lambda e: breaks.append((tick[0], e)))
    rule, ref_rng, ref_breaks = ReferenceRule(ref_scene), np.random.default_rng(seed), []
    work = torque_sq = 0.0
    pulls = np.random.default_rng(seed + 1)
    dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    root = model.body("hand/right_hand").id
    for t in range(60):
        pull = pulls.uniform(-3.0, 3.0, 2) * limit
        target = pulls.uniform(-0.3, 0.3, model.nu)
        before = data.ctrl.copy()
        ramp = before + (target - before) * (np.arange(1, SUBSTEPS + 1) / SUBSTEPS)[:, None]
        data.xfrc_applied[root, [0, 2]] = pull
        ref_data.xfrc_applied[root, [0, 2]] = pull
        tick[0] = t
        stepper.run(SUBSTEPS, ramp)
        for k in range(SUBSTEPS):
            ref_data.ctrl[:] = ramp[k]
            if noise:
                ref_data.qfrc_applied[dofs] = noise * ref_rng.standard_normal(model.nu)
            mujoco.mj_step(ref_model, ref_data)
            for e in rule.measure(*reference_loads(ref_scene, ref_data)):
                ref_scene.release(ref_data, ref_scene.effectors[e], ref_model)
                ref_breaks.append((t, ref_scene.effectors[e]))
            force, velocity = ref_data.actuator_force, ref_data.actuator_velocity
            work += float(np.abs(force * velocity).sum()) * model.opt.timestep
            torque_sq += float(force @ force) * model.opt.timestep
    assert breaks == ref_breaks
    assert monitor.breaks.tolist() == rule.breaks
    assert monitor.peak_force.tolist() == rule.peak_force and monitor.peak_moment.tolist() == rule.peak_moment
    assert stepper.work == work and stepper.torque_sq == torque_sq
    for field in ("qpos", "qvel", "eq_active", "qfrc_applied"):
        np.testing.assert_array_equal(getattr(data, field), getattr(ref_data, field), err_msg=field)


def test_random_pulls_do_break_grips():
    """The pulls of the test above are strong enough to break grips (it compares breaks, not none)."""
    body = two_arm()
    (scene, data), _ = hanging_pair(body, "hand", 0.6 * body_weight(body))
    monitor = scene.grip_monitor()
    stepper = PhysicsStep(scene, scene.model, data, monitor=monitor)
    data.xfrc_applied[scene.model.body("hand/right_hand").id, [0, 2]] = [0.0, -2.0 * body_weight(body)]
    for _ in range(20):
        stepper.run(SUBSTEPS)
    assert monitor.breaks.sum() >= 1 and not data.eq_active.any()


def test_ctrl_of_the_wrong_shape_is_refused():
    (scene, data), _ = hanging_pair(two_arm(), "hand", 10.0)
    stepper = PhysicsStep(scene, scene.model, data, monitor=scene.grip_monitor())
    with pytest.raises(ValueError, match="shape"):
        stepper.run(SUBSTEPS, np.zeros((SUBSTEPS - 1, scene.model.nu)))
    with pytest.raises(ValueError, match="random generator"):
        PhysicsStep(scene, scene.model, data, monitor=None, motor_noise=0.1)


def test_a_missing_compiler_is_a_one_line_error_of_the_cli(tmp_path):
    """Without a C compiler (and no cached build) a climb stops with one line and exit 2."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, CC=str(tmp_path / "no-cc"), XDG_CACHE_HOME=str(tmp_path), PYTHONPATH=str(root))
    run = subprocess.run([sys.executable, "-m", "stick_mj", "climb", "--quiet", "--max-ticks", "2"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "cannot build physics_step.c" in run.stderr


def test_each_suite_episode_starts_its_grip_loads_afresh_under_the_limits_of_then():
    import dataclasses

    from tasks import suite

    env = suite.load("two_arm", "reach", task_kwargs={"random": 0, "grip": "hand"})
    env.reset()
    physics = env.physics
    spec = env.action_spec()
    actions = np.random.default_rng(0).uniform(spec.minimum, spec.maximum, (200, *spec.shape))
    for action in actions:  # random actions break grips within an episode or two
        if env.step(action).last():
            break
    monitor = physics.grip_monitor
    assert monitor.breaks.sum() + monitor.peak_force.max() > 0
    env.reset()
    assert physics.grip_monitor is monitor and not monitor.get_state().any()
    assert physics.stepper.monitor is monitor
    physics.scene.grip_limits = dataclasses.replace(physics.scene.grip_limits, force=5.0)
    env.reset()
    assert physics.grip_monitor.limits.force == 5.0 and physics.stepper.monitor is physics.grip_monitor


def test_a_batch_of_no_simulations_steps_nothing():
    from stick_mj.simulation import native
    from stick_mj.simulation.physics_step import run_batch

    run_batch([], 10, threads=2)
    done = np.zeros(1, dtype=np.intc)
    native.library().stick_steps_batch(0, None, None, None, 10, 1, 1, done.ctypes.data, 2)
    assert done[0] == 0


def test_a_batch_in_the_background_steps_as_in_the_foreground_while_python_works():
    """run_batch(meanwhile=...) hands every share to the pool threads and runs ``meanwhile`` on the
    caller's thread, ``then(i)`` each simulation in order once it has stepped: the same states as
    the batch of the calling thread, and a ``meanwhile`` that raises still waits for the batch (the
    next batch does not block)."""
    from stick_mj.simulation.physics_step import run_batch
    from tasks import suite

    def environments():
        out = [suite.load("two_arm", "reach", task_kwargs={"random": i, "grip": "hand"}) for i in range(3)]
        for env in out:
            env.reset()
        return out

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (30, 3, environments()[0].action_spec().shape[0]))
    states = []
    for mode in ("foreground", "background", "then"):
        envs, called, ended = environments(), [], []
        meanwhile = (lambda called=called: called.append(1)) if mode == "background" else None
        then = (lambda i, envs=envs, ended=ended: ended.append((i, envs[i].physics.data.time))) if mode == "then" \
            else None
        for step in actions:
            for env, action in zip(envs, step, strict=True):
                env.physics.set_action(action)
            before = envs[0].physics.data.time
            run_batch([env.physics.stepper for env in envs], 10, threads=2, meanwhile=meanwhile, then=then)
            if mode == "then":  # each taken up in order, its ten steps done
                assert [i for i, _ in ended[-3:]] == [0, 1, 2]
                assert all(t == pytest.approx(before + 10 * envs[0].physics.timestep()) for _, t in ended[-3:])
        states.append([np.concatenate([env.physics.data.qpos, env.physics.data.qvel]) for env in envs])
        assert len(called) == (len(actions) if mode == "background" else 0)
        assert len(ended) == (3 * len(actions) if mode == "then" else 0)
    for a, b in zip(states[0], states[2], strict=True):
        assert a.tobytes() == b.tobytes()
    for a, b in zip(states[0], states[1], strict=True):
        assert a.tobytes() == b.tobytes()

    def fail():
        raise RuntimeError("meanwhile failed")

    envs = environments()
    with pytest.raises(RuntimeError, match="meanwhile failed"):
        run_batch([env.physics.stepper for env in envs], 10, threads=2, meanwhile=fail)
    run_batch([env.physics.stepper for env in envs], 10, threads=2)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), share=st.floats(0.05, 0.4), start=st.floats(0.0, 0.09))
def test_the_rule_over_recorded_forces_breaks_where_the_step_by_step_rule_does(seed, share, start):
    """GripMonitor.first_breaks (the rollouts' rule, in C) on chattering forces, from a given
    overload: each grip first breaks at the step where the rule written out in Python breaks it."""
    scene = build_scene(two_arm(), ROUTE, SceneOptions(grip="hand", grip_force=50.0))
    rng = np.random.default_rng(seed)
    n, steps, k = 6, 120, len(scene.effectors)
    over = rng.random((n, steps, k)) < share  # overloaded on about `share` of the steps
    force = np.where(over, 50.0 + rng.uniform(1e-9, 20.0, over.shape), rng.uniform(0.0, 50.0, over.shape))
    force[0, :, 0] = 50.0  # at the limit is not over it
    overload = np.array([start, 0.0])
    first = scene.grip_monitor().first_breaks(force, overload)
    for i in range(n):
        rule = ReferenceRule(scene)
        rule.over = overload.tolist()
        expected = [-1] * k
        for s in range(steps):
            for e in rule.measure(force[i, s].tolist(), [0.0] * k):
                if expected[e] < 0:
                    expected[e] = s
        assert first[i].tolist() == expected
    assert first[0, 0] == -1
    # a sustained overload breaks at the first step past the 0.1 s window: step 50, the 51st of 2 ms
    dt = float(scene.model.opt.timestep)
    assert scene.grip_monitor().first_breaks(np.full((1, steps, k), 60.0)).tolist() == [[round(0.1 / dt)] * k]
    unlimited = build_scene(two_arm(), ROUTE, SceneOptions(grip="weld")).grip_monitor()
    assert (unlimited.first_breaks(force) == -1).all()
