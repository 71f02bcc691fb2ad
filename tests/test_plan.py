"""Kinematic plan files: round trip, canonical conversion, moves, and one-line validation errors."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stick_mj.analysis.plan_files import (
    FORMAT,
    Plan,
    PlanEvent,
    from_pivot_rooted,
    plan_from_dict,
    read_plan,
    write_plan,
)
from stick_mj.commands.cli import main
from stick_mj.infra.exceptions import PlanFileError
from stick_mj.world.agents import load_agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route


def hanging_plan(ticks: int = 5) -> Plan:
    agent, route = load_agent("chain4"), load_route("standard")
    q = np.tile([-math.pi / 2, 0.1, 0.2, 0.1], (ticks + 1, 1))
    root = np.tile(route.holds["start"], (ticks + 1, 1))
    return Plan(agent, route, agent.control_dt, q, root, (PlanEvent(0, "grab", "left_hand", "start"),))


def test_round_trip(tmp_path):
    plan = hanging_plan()
    write_plan(plan, tmp_path / "p.json")
    back = read_plan(tmp_path / "p.json")
    assert back.agent == plan.agent and back.route.holds == plan.route.holds
    assert np.array_equal(back.q, plan.q) and np.array_equal(back.root, plan.root)
    assert back.events == plan.events and back.control_dt == plan.control_dt
    assert json.loads((tmp_path / "p.json").read_text())["format"] == FORMAT


def test_from_pivot_rooted_keeps_vertices_and_unwraps_the_absolute_angle():
    agent, route = load_agent("two_arm"), load_route("standard")
    canonical, right = Rooting(agent, "left_hand"), Rooting(agent, "right_hand")
    rng = np.random.default_rng(0)
    q_left = rng.uniform(-1, 1, (3, agent.n_links)) + [0, 1.5, 0, 1.5]
    pivot_left = np.array([[0.0, -0.1]] * 3)
    # ticks 0-2 rooted at the left hand, ticks 3-5 the same poses seen from the right hand
    q_right, pivot_right = canonical.convert(q_left, pivot_left, right)
    q_right[:, 0] += 4 * math.pi  # a representation shift the pivot switch can leave behind
    events = [PlanEvent(0, "grab", "left_hand", "start"), PlanEvent(2, "grab", "right_hand", "o"),
              PlanEvent(2, "release", "left_hand", "start")]
    plan = from_pivot_rooted(agent, route, pivots=["left_hand"] * 3 + ["right_hand"] * 3,
                             qs=np.vstack([q_left, q_right]), pivot_positions=np.vstack([pivot_left,
                                                                                         pivot_right]), events=events)
    v = canonical.vertices(plan.q, plan.root)
    assert np.allclose(v[:3], v[3:], atol=1e-12)
    assert np.abs(np.diff(plan.q[:, canonical.first_joint], axis=0)).max() < math.pi


def test_moves_end_at_grabs():
    plan = hanging_plan(10)
    plan = Plan(plan.agent, plan.route, plan.control_dt, plan.q, plan.root,
                plan.events + (PlanEvent(4, "grab", "right_hand", "o"), PlanEvent(4, "release", "left_hand", "start")))
    moves = plan.moves()
    assert [(m.start_tick, m.end_tick, m.hold) for m in moves] == [(0, 4, "o"), (4, 10, None)]
    assert plan.grips(3) == [("left_hand", "start")] and plan.grips(4) == [("right_hand", "o")]


def _valid() -> dict:
    return hanging_plan(3).to_dict()


@pytest.mark.parametrize(
    "patch, field",
    [
        (lambda d: d.update(format="stick_mj.plan/9"), "format="),
        (lambda d: d.pop("control_dt"), "control_dt="),
        (lambda d: d.update(control_dt=0), "control_dt="),
        (lambda d: d["trajectory"]["q"][1].pop(), "trajectory.q[1]="),
        (lambda d: d["trajectory"]["q"][2].__setitem__(0, "x"), "trajectory.q[2][0]="),
        (lambda d: d["trajectory"]["root"].pop(), "trajectory.root="),
        (lambda d: d["events"][0].update(hold="nowhere"), "events[0].hold="),
        (lambda d: d["events"][0].update(effector="left_foot"), "events[0].effector="),
        (lambda d: d["events"][0].update(tick=99), "events[0].tick="),
        (lambda d: d["events"].append({"tick": 1, "type": "release", "effector": "right_hand", "hold": "o"}),
         "events[1]="),
        (lambda d: d["events"][0].update(tick=1), "events="),
        (lambda d: d["agent"]["chains"][0]["lengths"].__setitem__(0, -1), "agent: chain 'body'.lengths[0]="),
        (lambda d: d["route"].update(sequence=["zz"]), "route: sequence[0]="),
        (lambda d: d.update(units={"angle": "deg", "length": "m", "time": "s"}), "units="),
    ],
)
def test_invalid_plans_name_the_field(patch, field):
    data = _valid()
    patch(data)
    with pytest.raises(PlanFileError) as info:
        plan_from_dict(data, "plan.json")
    message = str(info.value)
    assert message.startswith("plan.json: ") and field in message and "\n" not in message


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=10,
)


def _paths(value, prefix=()):
    """Every (path, value) inside a decoded JSON document."""
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, prefix + (i,))


@st.composite
def malformed_plan_files(draw):
    kind = draw(st.sampled_from(["bytes", "json", "mutated", "truncated"]))
    if kind == "bytes":
        return draw(st.binary(max_size=40))
    if kind == "json":
        return json.dumps(draw(json_values)).encode()
    data = _valid()
    text = json.dumps(data)
    if kind == "truncated":
        return text[: draw(st.integers(0, len(text) - 1))].encode()
    path = draw(st.sampled_from([p for p in _paths(data) if p]))
    target = data
    for key in path[:-1]:
        target = target[key]
    if draw(st.booleans()) and isinstance(target, dict):
        del target[path[-1]]
    else:
        target[path[-1]] = draw(json_values)
    return json.dumps(data).encode()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=malformed_plan_files())
def test_any_malformed_plan_gives_one_line_exit_2(tmp_path, capsys, content):
    path = tmp_path / "plan.json"
    path.write_bytes(content)
    try:
        read_plan(path)
        return  # the mutation happened to leave a valid plan
    except PlanFileError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))
    capsys.readouterr()
    assert main(["check", str(path), "--summary", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("stick-mj: error: ")
    assert not (tmp_path / "s.json").exists()


def test_the_documented_example_is_a_valid_plan():
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "plausibility.md").read_text()
    example = text.split("```json", 1)[1].split("```", 1)[0]
    plan = plan_from_dict(json.loads(example), "docs/plausibility.md")
    assert plan.ticks == 2 and plan.grips(0) == [("left_hand", "a")]


def test_recorder_turns_grip_changes_into_valid_events():
    from stick_mj.analysis.plan_files import PlanRecorder

    agent, route = load_agent("chain4"), load_route("standard")
    rooting = Rooting(agent, "left_hand")
    q, pivot = np.array([-math.pi / 2, 0.1, 0.2, 0.1]), np.array(route.holds["start"])
    rec = PlanRecorder(agent, route)
    rec.observe(0, "left_hand", q, pivot, {"left_hand": "start"})
    rec.observe(1, "left_hand", q, pivot, {"left_hand": "start"})
    rec.observe(1, "left_hand", q, pivot, {"left_hand": "start", "right_hand": "o"})  # a grasp: same tick
    rec.observe(2, "left_hand", q, pivot, {"left_hand": "o", "right_hand": "o"})  # a hand changing holds
    plan = rec.plan({"seed": 3})
    assert plan.ticks == 2 and plan.meta == {"seed": 3}
    assert [(e.tick, e.type, e.effector, e.hold) for e in plan.events] == [
        (0, "grab", "left_hand", "start"), (1, "grab", "right_hand", "o"),
        (2, "release", "left_hand", "start"), (2, "grab", "left_hand", "o")]
    assert np.allclose(plan.q, q) and np.allclose(rooting.point(plan.q[2], plan.root[2], 0), pivot)


def test_a_file_of_another_kind_is_named_by_its_format(tmp_path):
    from stick_mj.analysis.plan_files import plan_from_dict
    from stick_mj.infra.exceptions import PlanFileError

    with pytest.raises(PlanFileError, match="format=None"):
        plan_from_dict({"name": "short", "holds": {}, "start": {}, "sequence": []}, "route.json")
