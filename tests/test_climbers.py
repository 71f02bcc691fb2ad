"""Every climber of the registry (and ``ppo``) driven by each of the three drivers: the CLI
(``stick-mj climb ... --max-ticks N --summary --video``, its ``main`` in this process), the live
viewer (:class:`LiveClimb` on a windowless stand-in for MuJoCo's viewer) and the suite's scripted
policy (one environment step per tick), with the same invariants everywhere: the ticks advance to
the cap, the summary has the climber protocol's fields, nothing raises. Where a driver cannot drive
a climber it refuses in one line, and the test asserts that line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fake_viewer import FakeViewer

from stick_mj.climbers.registry import CLIMBERS
from stick_mj.commands import cli
from stick_mj.commands.viewer import LiveClimb, ViewOptions
from stick_mj.infra.exceptions import PlannerError, ViewerError
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import load_route
from tasks import suite
from tasks.learned import LearnedPolicy
from tasks.scripted import PlannerPolicy, StancePolicy, scripted_policy

TICKS = 25
PPO = Path(__file__).resolve().parents[1] / "assets" / "policies" / "ppo_two_arm_reach.safetensors"
CLIMBER_FIELDS = ("reached_finish", "holds_total", "holds_reached", "matches", "moves")
"""The fields every climber's summary has (:meth:`stick_mj.climbers.base.Climber.summary_fields`; a
learned policy has no stuck rule, so ``ppo``'s has no ``stuck_moves``)."""

# the climbers by name, each on an agent and route it climbs (and the suite task of that agent)
CASES = {name: ("two_arm", "short", ("two_arm", "standard_route")) for name in CLIMBERS}
CASES["stance"] = ("humanoid", "ladder", ("four_limb", "standard_route"))
CASES["ppo"] = ("two_arm", "short", ("two_arm", "reach"))


def test_every_climber_of_the_registry_is_a_case():
    assert set(CASES) == {*CLIMBERS, "ppo"}


def check_summary(summary: dict) -> None:
    missing = [f for f in CLIMBER_FIELDS if f not in summary]
    assert not missing, missing
    assert 0 <= summary["holds_reached"] <= summary["holds_total"] and not summary["reached_finish"]


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_cli_drives_it(name, tmp_path, capsys):
    agent, route, _ = CASES[name]
    out = tmp_path / "summary.json"
    policy = ["--policy", str(PPO)] if name == "ppo" else []
    code = cli.main(["climb", "--agent", agent, "--route", route, "--controller", name, *policy,
                     "--max-ticks", str(TICKS), "--quiet", "--summary", str(out), "--video", str(tmp_path / "c.mp4"),
                     "--fps", "10"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err, err  # the route is not finished in TICKS ticks
    summary = json.loads(out.read_text())
    assert summary["controller"] == name and summary["ticks"] == TICKS and summary["video_frames"] > 0
    check_summary(summary)


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_viewer_drives_it(name):
    agent, route, _ = CASES[name]
    lines: list[str] = []
    if name == "ppo":
        with pytest.raises(ViewerError, match="view --task DOMAIN/TASK --policy FILE") as refused:
            LiveClimb(load_agent(agent), load_route(route), name, log=lines.append)
        assert len(str(refused.value).splitlines()) == 1
        return
    live = LiveClimb(load_agent(agent), load_route(route), name, max_ticks=TICKS, options=ViewOptions(speed=8.0),
                     log=lines.append)
    viewer = FakeViewer(live.model, until=lambda: not live.climbing)
    live.run(viewer)
    assert viewer.syncs > 0 and viewer.closed
    assert live.ticks == TICKS and live.summary["ticks"] == TICKS
    assert any(line.startswith(f"climb ended: max_ticks: {TICKS} ticks used") for line in lines), lines
    check_summary(live.summary)


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_suite_drives_it(name):
    _, _, (domain, task) = CASES[name]
    env = suite.load(domain, task, task_kwargs={"random": 0})
    if name in ("hang", "mpc", "ppo"):
        with pytest.raises(PlannerError, match="controller='" + name) as refused:
            scripted_policy(env, name)
        message = str(refused.value)
        assert len(message.splitlines()) == 1
        assert ("one suite action per control step cannot express" in message if name != "ppo"
                else "LearnedPolicy" in message)
        if name != "ppo":
            return
    policy = LearnedPolicy.load(PPO) if name == "ppo" else scripted_policy(env, name)
    time_step, steps = env.reset(), 0
    while steps < TICKS and not time_step.last():
        time_step = env.step(policy(time_step))
        steps += 1
    assert steps == TICKS and not time_step.last()
    if name == "ppo":
        return
    climber = policy.follower
    assert isinstance(policy, StancePolicy if name == "stance" else PlannerPolicy)
    assert climber.ticks == TICKS - 1  # the last step's tick is told on the next call
    summary = climber.summary_fields()
    check_summary(summary)
    assert "joint_limit_violations" in climber.body.summary_fields()


def test_the_suite_driver_climbs_on_after_a_grab_it_did_not_plan():
    """The environment grasps by its own rule; a grab the follower did not go for (here the free hand
    put on the pivot's hold behind the policy's back) starts a new climb from the environment's
    state: its grips, the goals it has left."""
    env = suite.load("two_arm", "random_route", task_kwargs={"random": 0})
    policy = scripted_policy(env, "nprs-gd")
    time_step = env.reset()
    for _ in range(3):
        time_step = env.step(policy(time_step))
    first, physics = policy.follower, env.physics
    (pivot, held), = physics.active_holds().items()
    physics.grab(physics.free_effector(), held)
    env.step(policy(time_step))
    climber = policy.follower
    assert climber is not first and climber.pivot != pivot
    assert climber.route.start == physics.active_holds() and climber.route.sequence == env.task.route.sequence
    assert climber.ticks == 0 and first.ticks == 3  # (a tick is told on the next call)
