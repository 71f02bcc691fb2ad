"""The neck policy: network layout, batched evaluation, encode/decode, safe weights I/O."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.infra.exceptions import PolicyError
from stick_mj.planning.neck_policy import (
    NeckPolicy,
    arm_lengths,
    batched_forward,
    decode,
    encode,
    n_params,
    unflatten,
)
from stick_mj.world.agents import chain4, make_agent, make_chain, two_arm


def _policy(seed: int = 0, holding: str = "left", activation: str = "relu") -> NeckPolicy:
    theta = np.random.default_rng(seed).normal(size=n_params(6))
    return NeckPolicy(holding, (0.2, 0.2), (0.2, 0.2), theta, activation, seed=seed, score=12.5,
                      training_args={"generations": 3})


def test_original_parameter_count_and_layout():
    assert n_params(6) == 418
    theta = np.arange(418.0)
    (w0, b0), (w1, b1), (w2, b2) = unflatten(theta, 6)
    assert w0.shape == (16, 6) and w0[0, 1] == 1.0 and b0[0] == 96.0  # row-major weights, then biases
    assert w1.shape == (16, 16) and w2.shape == (2, 16) and b2[-1] == 417.0


@pytest.mark.parametrize("activation", ["relu", "leaky_relu"])
def test_batched_numpy_matches_torch_module(activation):
    rng = np.random.default_rng(1)
    thetas = rng.normal(size=(5, 418))
    x = rng.normal(size=(5, 7, 6))
    out = batched_forward(thetas, x, activation)
    for k in range(5):
        net = NeckPolicy("left", (0.2, 0.2), (0.2, 0.2), thetas[k], activation).module()
        np.testing.assert_allclose(out[k], net(torch.from_numpy(x[k])).detach().numpy(), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(net.flat(), thetas[k])


def test_activations_differ_on_negative_preactivations():
    theta = np.random.default_rng(2).normal(size=418)
    x = np.random.default_rng(3).normal(size=(1, 50, 6))
    assert not np.allclose(batched_forward(theta[None], x, "relu"), batched_forward(theta[None], x, "leaky_relu"))


def test_encode_matches_the_original():
    x = encode((0.2, 0.2), (0.2, 0.2), np.array([0.4, -0.2]), np.array([0.1, 0.1]))
    np.testing.assert_allclose(x, [0.25, 0.25, 0.25, 0.25, 0.375, -0.375])
    np.testing.assert_allclose(decode(np.array([0.5, 1.0]), np.array([1.0, 2.0]), 0.8), [1.4, 2.8])


@settings(max_examples=30, deadline=None)
@given(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)))
def test_policy_is_shift_invariant(shift, rel):
    policy = _policy()
    goal = np.array(rel)
    shifted = policy(np.array(shift), goal + np.array(shift))
    np.testing.assert_allclose(shifted - np.array(shift), policy(np.zeros(2), goal), atol=1e-9)


def test_call_broadcasts_over_goals():
    policy = _policy()
    goals = np.random.default_rng(0).uniform(-0.5, 0.5, size=(3, 4, 2))
    out = policy(np.array([0.1, 0.2]), goals)
    assert out.shape == (3, 4, 2)
    np.testing.assert_allclose(out[1, 2], policy(np.array([0.1, 0.2]), goals[1, 2]))


def test_arm_lengths_follow_the_pivot():
    agent = make_agent("uneven", [make_chain("a", start="left_hand", end="neck", lengths=[0.2, 0.3]),
                                  make_chain("b", start="neck", end="right_hand", lengths=[0.2, 0.2, 0.1])])
    assert arm_lengths(agent, "left") == ((0.2, 0.3), (0.2, 0.2, 0.1))
    assert arm_lengths(agent, "right") == ((0.1, 0.2, 0.2), (0.3, 0.2))
    with pytest.raises(PolicyError, match="two-arm couple"):
        arm_lengths(chain4(), "left")


def test_save_load_round_trip(tmp_path):
    policy = _policy(activation="leaky_relu")
    path = tmp_path / "left.safetensors"
    policy.save(path)
    back = NeckPolicy.load(path)
    np.testing.assert_array_equal(back.theta, policy.theta)
    assert (back.holding, back.activation, back.seed, back.score) == ("left", "leaky_relu", 0, 12.5)
    assert back.training_args == {"generations": 3}
    assert back.holding_lengths == (0.2, 0.2)
    back.check_agent(two_arm())
    assert [p.name for p in tmp_path.iterdir()] == ["left.safetensors"]  # no temporary left behind


def _one_line_policy_error(path, **kwargs) -> str:
    with pytest.raises(PolicyError) as info:
        NeckPolicy.load(path, **kwargs)
    text = str(info.value)
    assert "\n" not in text and str(path) in text
    return text


def test_bad_files_give_one_line_errors(tmp_path):
    assert "no such file" in _one_line_policy_error(tmp_path / "missing.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x00\x01not a safetensors file at all")
    assert "not a readable safetensors file" in _one_line_policy_error(junk)
    good = tmp_path / "good.safetensors"
    _policy().save(good)
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(good.read_bytes()[:-100])
    _one_line_policy_error(truncated)
    assert "right-holding network is needed" in _one_line_policy_error(good, holding="right")


def test_foreign_safetensors_are_rejected(tmp_path):
    from safetensors.torch import save_file

    other = tmp_path / "other.safetensors"
    save_file({"w": torch.zeros(3)}, str(other), metadata={"format": "something else"})
    assert "metadata.format" in _one_line_policy_error(other)
    policy = _policy()
    meta = policy.metadata()
    tensors = {k: v.contiguous() for k, v in policy.module().state_dict().items()}
    wrong_shape = dict(tensors, **{"layers.2.weight": torch.zeros(3, 16, dtype=torch.float64)})
    save_file(wrong_shape, str(other), metadata=meta)
    assert "tensors" in _one_line_policy_error(other)
    save_file(tensors, str(other), metadata=dict(meta, holding_lengths="[0.2, -1]"))
    assert "holding_lengths" in _one_line_policy_error(other)


def test_mismatched_agent_is_rejected():
    policy = NeckPolicy("left", (0.3, 0.3), (0.2, 0.2), np.zeros(418))
    with pytest.raises(PolicyError, match="trained for other arms"):
        policy.check_agent(two_arm())
    from stick_mj.world.agents import load_agent

    uneven = load_agent(str(Path(__file__).resolve().parent.parent / "assets" / "agents" / "uneven_couple.json"))
    with pytest.raises(PolicyError, match="trained for other arms"):  # a 3R arm: other lengths, not a crash
        NeckPolicy("left", (0.2, 0.2), (0.2, 0.2), np.zeros(418)).check_agent(uneven)



def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stick_mj", *args], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_plot_policy_cli_writes_the_figures(tmp_path):
    weights = tmp_path / "net.safetensors"
    _policy(holding="right").save(weights)
    result = _cli("plot-policy", "--weights", str(weights), "--out", str(tmp_path / "img"))
    assert result.returncode == 0, result.stderr
    for name in ("distance.png", "direction.png", "texture.png"):
        assert (tmp_path / "img" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_policy_cli_rejects_a_bad_weights_file(tmp_path, capsys):
    from stick_mj.commands.cli import main

    bad = tmp_path / "bad.safetensors"
    bad.write_text("{}")
    assert main(["plot-policy", "--weights", str(bad), "--out", str(tmp_path / "img")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.safetensors" in err
    assert not (tmp_path / "img").exists()


def test_sides_from_planner_signs_and_names():
    from stick_mj.planning.neck_policy import fixed_offset_source, holding_side

    assert [holding_side(s) for s in (1, -1, "left", "right_hand")] == ["left", "right", "left", "right"]
    with pytest.raises(PolicyError, match="side"):
        holding_side(0)
    source = fixed_offset_source((0.2, -0.1))
    np.testing.assert_allclose(source(np.array([1.0, 1.0]), np.zeros((3, 2)), -1), [[0.8, 0.9]] * 3)


def test_shipped_weights_load_and_serve_both_sides():
    from stick_mj.planning.neck_policy import default_policy, neck_goal_source

    source = neck_goal_source(agent=two_arm())
    for side, sign in (("left", 1), ("right", -1)):
        policy = default_policy(side)
        assert policy.holding == side and policy.activation == "leaky_relu" and policy.score is not None
        goal = np.array([0.3 * sign, 0.1])
        np.testing.assert_allclose(source(np.zeros(2), goal, sign), policy(np.zeros(2), goal))
        # trained: for a reachable goal the neck goal lies within both arms' reach
        neck = policy(np.zeros(2), goal)
        assert np.linalg.norm(neck) < 0.4 and np.linalg.norm(goal - neck) < 0.4
