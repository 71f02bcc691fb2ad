"""The climbing rules: reach, side of the pivot, matching, fall, 2 pi branches."""

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from stick_mj import rules
from stick_mj.agents import chain4, four_limb, two_arm

angles = st.floats(-50.0, 50.0, allow_nan=False)


def test_pivot_sides():
    assert rules.pivot_side(chain4(), "left_hand") == 1
    assert rules.pivot_side(chain4(), "right_hand") == -1
    assert rules.pivot_side(two_arm(), "right_hand") == -1


def test_pivot_side_is_judged_by_the_reaching_hand():
    # four_limb: holding with the right hand, the left hand reaches, on the left (the feet
    # below it must not put the reacher's side on the right)
    agent = four_limb()
    assert rules.pivot_side(agent, "left_hand") == 1
    assert rules.pivot_side(agent, "right_hand") == -1


def test_reach_is_strict():
    assert rules.within([0.0, 0.0], [0.0, 0.5 * rules.SLACK])
    assert not rules.within([0.0, 0.0], [rules.SLACK, 0.0])


def test_wrong_side_and_fall():
    assert rules.wrong_side(1, -0.02, 0.0) and not rules.wrong_side(1, -0.005, 0.0)
    assert rules.wrong_side(-1, 0.02, 0.0) and not rules.wrong_side(-1, -0.3, 0.0)
    assert rules.fallen(0, 0.0) and rules.fallen(1, 0.06) and not rules.fallen(2, 0.04)


@given(angles, angles)
def test_nearest_branch_is_a_whole_turn_away_and_nearest(angle, reference):
    y = rules.nearest_branch(np.float64(angle), np.float64(reference))
    turns = (y - angle) / (2 * math.pi)
    assert abs(turns - round(turns)) < 1e-9
    assert abs(y - reference) <= math.pi + 1e-9


@given(angles)
def test_wrap_is_the_principal_value(x):
    y = rules.wrap(x)
    assert -math.pi <= y < math.pi + 1e-12
    assert abs(math.remainder(y - x, 2 * math.pi)) < 1e-9
    assert rules.nearest_branch(np.float64(x), np.float64(x)) == x  # already on its branch: unchanged
