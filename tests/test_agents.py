"""Agent descriptions: presets, JSON files, validation."""

import json
import math

import pytest

from stick_mj.infra.exceptions import AgentError
from stick_mj.world.agents import agent_from_dict, load_agent


def test_presets_have_the_reports_shape():
    chain4 = load_agent("chain4")
    assert chain4.effectors == ("left_hand", "right_hand")
    assert chain4.chains[0].lengths == (0.2,) * 4
    assert chain4.chains[0].ranges[1:] == ((0.0, math.pi / 2), (-math.pi / 2, math.pi), (0.0, math.pi / 2))
    two_arm = load_agent("two_arm")
    assert two_arm.effectors == ("left_hand", "right_hand")
    assert two_arm.nodes == ("left_hand", "neck", "right_hand")
    assert [c.lengths for c in two_arm.chains] == [(0.2, 0.2), (0.2, 0.2)]
    for n in (1, 3, 8):
        agent = load_agent(f"chain:{n}")
        assert agent.n_links == n and math.isclose(agent.total_length, 0.8)


def test_masses_default_proportional_to_length():
    agent = agent_from_dict({"chains": [{"name": "a", "start": "l", "end": "r", "lengths": [0.1, 0.3]}]})
    m = agent.chains[0].masses
    assert math.isclose(m[1] / m[0], 3.0)


def test_round_trip_through_json(tmp_path):
    for name in ("chain4", "two_arm", "chain:5"):
        agent = load_agent(name)
        path = tmp_path / "agent.json"
        path.write_text(json.dumps(agent.to_dict()))
        again = load_agent(str(path))
        assert again == agent


def _chain(**overrides):
    chain = {"name": "a", "start": "left_hand", "end": "right_hand", "lengths": [0.2, 0.2],
             "ranges": [None, [-1.0, 1.0]], "rates": [2.0, 2.0]}
    chain.update(overrides)
    return chain


@pytest.mark.parametrize(
    "data, field",
    [
        ({"chains": [_chain(lengths=[0.2, -0.1])]}, "lengths[1]"),
        ({"chains": [_chain(lengths=[0.2, 0.0])]}, "lengths[1]"),
        ({"chains": [_chain(masses=[1.0, 0.0])]}, "masses[1]"),
        ({"chains": [_chain(ranges=[None, [1.0, 1.0]])]}, "ranges[1]"),
        ({"chains": [_chain(ranges=[None, [2.0, 1.0]])]}, "ranges[1]"),
        ({"chains": [_chain(ranges=[[0.0, 1.0], [0.0, 1.0]])]}, "ranges[0]"),
        ({"chains": [_chain(rates=[2.0, 0.0])]}, "rates[1]"),
        ({"chains": [_chain(rates=[2.0, "fast"])]}, "rates[1]"),
        ({"chains": [_chain(), _chain(name="b", start="right_hand", end="left_hand")]}, "end"),
        ({"chains": [_chain(), _chain(start="right_hand", end="x")]}, "name"),
        ({"chains": [_chain(start="x", end="y"), _chain(name="b", start="z", end="w")]}, "start"),
        ({"chains": []}, "chains"),
        ({"chains": [_chain()], "control_dt": 0}, "control_dt"),
    ],
)
def test_invalid_agents_name_the_field(data, field):
    with pytest.raises(AgentError) as info:
        agent_from_dict(data, "agent.json")
    message = str(info.value)
    assert message.startswith("agent.json: ") and field in message and "\n" not in message


def test_unknown_preset():
    with pytest.raises(AgentError, match="unknown preset"):
        load_agent("octopus")
    with pytest.raises(AgentError, match="chain:N"):
        load_agent("chain:0")


def test_malformed_agent_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(AgentError, match="malformed JSON"):
        load_agent(str(path))
