"""The suite against the field's own conformance tests, for every task of ``suite.ALL_TASKS``.

- dm_control's ``suite/suite_test.py`` invariants, reproduced test for test (same names, same
  random policy, same episode lengths, same checks); the "no constant observation" one at
  dm_control's own settings (2 episodes of 1,000 steps), exempting (as dm_control exempts its
  touch sensors) the grip flags and one fixed route's goal: :data:`EXEMPT`.
- dm_env's ``test_utils.EnvironmentTestMixin``, run as it is on every task with a short time
  limit and an action sequence long enough to end episodes.
"""

from unittest import mock

import numpy as np
import pytest
from absl.testing import absltest
from dm_control.mujoco.wrapper.mjbindings import constants
from dm_control.rl import control
from dm_env import test_utils

from tasks import suite

TASKS = [pytest.param(d, t, id=f"{d}-{t}") for d, t in suite.ALL_TASKS]
REWARD_VIZ = [pytest.param(d, t, id=f"{d}-{t}") for d, t in suite.REWARD_VIZ]
ELEMENTS = [("body", "nbody"), ("joint", "njnt"), ("geom", "ngeom"), ("site", "nsite"), ("camera", "ncam"),
            ("light", "nlight"), ("mesh", "nmesh"), ("hfield", "nhfield"), ("texture", "ntex"), ("material", "nmat"),
            ("equality", "neq"), ("tendon", "ntendon"), ("actuator", "nu"), ("sensor", "nsensor"),
            ("numeric", "nnumeric"), ("text", "ntext"), ("tuple", "ntuple")]
CONSTANT_STEPS = 1000
"""Steps per episode of the constant-observation check: dm_control's (2 episodes of 1,000)."""
EXEMPT = {"grips": "every task",
          "goal": {("four_limb", "standard_route"), ("four_limb", "random_wall"), ("chain4", "standard_route")}}
"""What dm_control's constant-observation check exempts here, as it exempts its touch sensors
(docs/rl.md, *Conformance*: the measured figures): the grip flags, which uniform random
actions do not change on six of the nine tasks (they never grip a hold in 2 x 1,000 steps),
and the goal of the fixed humanoid routes (the ladder, a random wall's) and of chain4's standard
route, relative to a pivot that does not move until the first move is done (it never is, at
random: chain4's random hand matched the start hold only while the root hinge had an armature)."""


def uniform_random_policy(action_spec, random=None):
    """dm_control's: uniform within the bounds, [-1, 1] where a bound is MuJoCo's infinity."""
    lower = np.where(np.abs(action_spec.minimum) >= constants.mjMAXVAL, -1.0, action_spec.minimum)
    upper = np.where(np.abs(action_spec.maximum) >= constants.mjMAXVAL, 1.0, action_spec.maximum)
    random_state = np.random.RandomState(random)
    return lambda time_step: random_state.uniform(lower, upper)


def step_environment(env, policy, num_episodes=5, max_steps_per_episode=10):
    for _ in range(num_episodes):
        step_count = 0
        time_step = env.reset()
        yield time_step
        while not time_step.last():
            time_step = env.step(policy(time_step))
            step_count += 1
            yield time_step
            if step_count >= max_steps_per_episode:
                break


def make_trajectory(domain, task, seed, **trajectory_kwargs):
    env = suite.load(domain, task, task_kwargs={"random": seed})
    return step_environment(env, uniform_random_policy(env.action_spec(), random=seed), **trajectory_kwargs)


def test_constants():
    assert len(suite.ALL_TASKS) == sum(len(tasks) for tasks in suite.TASKS_BY_DOMAIN.values())
    assert set(suite.REWARD_VIZ) == {(d, "reach") for d in suite.TASKS_BY_DOMAIN}


@pytest.mark.parametrize("domain, task", TASKS)
def test_components_have_names(domain, task):
    model = suite.load(domain, task).physics.model
    for element, size in ELEMENTS:
        for i in range(getattr(model, size)):
            assert model.id2name(i, element), f"unnamed {element} {i}"


@pytest.mark.parametrize("domain, task", TASKS)
def test_model_has_at_least_2_cameras(domain, task):
    assert suite.load(domain, task).physics.model.ncam >= 2


@pytest.mark.parametrize("domain, task", TASKS)
def test_task_conforms_to_spec(domain, task):
    env = suite.load(domain, task)
    observation_spec, action_spec = env.observation_spec(), env.action_spec()
    assert (domain, task) in suite.BENCHMARKING
    for b in action_spec.minimum:  # iterating: the bounds are arrays of shape (nu,), as dm_control's
        assert b == -1.0
    for b in action_spec.maximum:
        assert b == 1.0
    for time_step in step_environment(env, uniform_random_policy(action_spec)):
        obs = time_step.observation.copy()
        for name, spec in observation_spec.items():
            array = obs.pop(name)
            assert array.shape == spec.shape and array.dtype == spec.dtype, name
            assert np.all(np.isfinite(array)), f"{name} has non-finite values: {array}"
        assert not obs, f"observations not in the spec: {sorted(obs)}"
        if time_step.first():
            assert time_step.reward is None and time_step.discount is None
        else:
            assert isinstance(time_step.reward, float) and 0.0 <= time_step.reward <= 1.0
            assert isinstance(time_step.discount, float) and 0.0 <= time_step.discount <= 1.0


@pytest.mark.parametrize("domain, task", TASKS)
def test_environment_is_deterministic(domain, task):
    for step1, step2 in zip(make_trajectory(domain, task, 0), make_trajectory(domain, task, 0), strict=True):
        assert step1.step_type == step2.step_type
        assert step1.reward == step2.reward and step1.discount == step2.discount
        for key in step1.observation:
            np.testing.assert_array_equal(step1.observation[key], step2.observation[key], err_msg=key)


def assert_correct_colours(physics, reward):
    colours = physics.named.model.mat_rgba
    for material in ("self", "effector", "target"):
        blend = reward ** 4
        expected = blend * colours[material + "_highlight"] + (1.0 - blend) * colours[material + "_default"]
        np.testing.assert_array_almost_equal(expected, colours[material], err_msg=material)


@pytest.mark.parametrize("domain, task", REWARD_VIZ)
def test_visualize_reward(domain, task):
    env = suite.load(domain, task)
    env.task.visualize_reward = True
    action = np.zeros(env.action_spec().shape)
    with mock.patch.object(env.task, "get_reward") as get_reward:
        for reward, expected, call in ((-3.0, 0.0, env.reset), (0.5, 0.5, lambda: env.step(action)),
                                       (2.0, 1.0, lambda: env.step(action)), (0.25, 0.25, env.reset)):
            get_reward.reset_mock()
            get_reward.return_value = reward  # out of [0, 1]: clipped
            call()
            get_reward.assert_called_with(env.physics)
            assert_correct_colours(env.physics, expected)


@pytest.mark.parametrize("domain, task", REWARD_VIZ)
def test_reach_colours_the_goal_hold_by_reward(domain, task):
    env = suite.load(domain, task, task_kwargs={"random": 0})
    model = env.physics.model
    assert model.geom_matid[model.geom("hold/goal").id] == model.material("target").id
    before = model.mat_rgba[model.material("target").id].copy()
    np.testing.assert_array_equal(before, model.mat_rgba[model.material("hold").id])  # looks the same when off
    env.task.visualize_reward = True
    time_step = env.reset()
    time_step = env.step(np.zeros(env.action_spec().shape))
    blend = time_step.reward ** 4
    colours = env.physics.named.model.mat_rgba
    np.testing.assert_allclose(colours["target"],  # materials are float32: one rounding of the blend
                               blend * colours["target_highlight"] + (1 - blend) * colours["target_default"],
                               rtol=1e-6)


@pytest.mark.parametrize("domain, task", sorted(set(suite.ALL_TASKS) - set(suite.REWARD_VIZ)))
def test_tasks_without_reward_colours_refuse_them(domain, task):
    env = suite.load(domain, task)
    with pytest.raises(ValueError, match="no_reward_visualization"):
        env.task.visualize_reward = True
    with pytest.raises(ValueError, match="bool"):
        env.task.visualize_reward = 1


@pytest.mark.parametrize("domain, task", TASKS)
def test_task_supports_environment_kwargs(domain, task):
    env = suite.load(domain, task, environment_kwargs=dict(flat_observation=True))
    assert set(env.observation_spec()) == {control.FLAT_OBSERVATION_KEY}
    observation = env.reset().observation[control.FLAT_OBSERVATION_KEY]
    env.observation_spec()[control.FLAT_OBSERVATION_KEY].validate(observation)


@pytest.mark.parametrize("domain, task", TASKS)
def test_observation_arrays_dont_share_memory(domain, task):
    env = suite.load(domain, task)
    first = env.reset()
    second = env.step(np.zeros(env.action_spec().shape))
    for name, array in first.observation.items():
        assert not np.may_share_memory(array, second.observation[name]), name


@pytest.mark.parametrize("domain, task", TASKS)
def test_observations_dont_contain_constant_elements(domain, task):
    observations = {}
    for time_step in make_trajectory(domain, task, 0, num_episodes=2, max_steps_per_episode=CONSTANT_STEPS):
        for name, array in time_step.observation.items():
            observations.setdefault(name, []).append(array)
    exempt = {name for name, tasks in EXEMPT.items() if tasks == "every task" or (domain, task) in tasks}
    constant = [name for name, arrays in observations.items()
                if name not in exempt and np.any(np.all(np.array(arrays) == arrays[0], axis=0))]
    assert not constant


@pytest.mark.slow
@pytest.mark.parametrize("domain, task, steps", [("chain4", "reach", 100), ("two_arm", "reach", 100),
                                                 ("four_limb", "random_route", 400)])
def test_the_exempt_observations_vary_when_the_agent_climbs(domain, task, steps):
    """The exempt elements are not constant by design: the scripted climber changes every one
    (the grip flags when it grips and lets go, the goal when it moves on)."""
    from tasks.scripted import scripted_policy

    env = suite.load(domain, task, task_kwargs={"random": 0})
    policy = scripted_policy(env)
    time_step = env.reset()
    seen = {name: [time_step.observation[name]] for name in EXEMPT}
    for _ in range(steps):
        if time_step.last():
            break
        time_step = env.step(policy(time_step))
        for name in EXEMPT:
            seen[name].append(time_step.observation[name])
    for name, arrays in seen.items():
        assert not np.any(np.all(np.array(arrays) == arrays[0], axis=0)), name


@pytest.mark.parametrize("domain, task", TASKS)
def test_initial_state_is_randomized(domain, task):
    env = suite.load(domain, task, task_kwargs={"random": 42})
    obs1, obs2 = env.reset().observation, env.reset().observation
    assert not all(np.all(obs1[k] == obs2[k]) for k in obs1)


# --- dm_env's EnvironmentTestMixin, one absltest class per task --------------------------------

MIXIN_TIME_LIMIT = 0.2
"""10 control steps: the 30 actions of the sequence end episodes, so FIRST-after-LAST is checked."""


class _Conformance(test_utils.EnvironmentTestMixin):
    domain: str
    task: str

    def make_object_under_test(self):
        return suite.load(self.domain, self.task, task_kwargs={"random": 0, "time_limit": MIXIN_TIME_LIMIT})

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        random = np.random.RandomState(0)
        for _ in range(30):
            yield random.uniform(spec.minimum, spec.maximum).astype(spec.dtype)

    def test_action_sequence_ends_episodes(self):
        self.environment.reset()
        lasts = sum(self.environment.step(a).last() for a in self.make_action_sequence())
        self.assertGreaterEqual(lasts, 2)


for _domain, _task in suite.ALL_TASKS:
    _name = f"TestEnvironment_{_domain}_{_task}"
    globals()[_name] = type(_name, (_Conformance, absltest.TestCase), {"domain": _domain, "task": _task})
