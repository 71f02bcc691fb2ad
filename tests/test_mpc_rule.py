"""The grip rule both model-predictive climbers play by (stick_mj/climbers/mpc_rule.py): what is
infeasible, the back-off, and the humanoid's MPC under it."""

from __future__ import annotations

import numpy as np
import pytest

from stick_mj.climbers.loop import run_climb
from stick_mj.climbers.mpc_rule import choose, grip_terms, near_limit
from stick_mj.climbers.mpc_stance import MpcStanceOptions
from stick_mj.climbers.registry import make_climb
from stick_mj.infra.exceptions import PlannerError
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import humanoid
from stick_mj.world.routes import load_route


def test_the_cheapest_feasible_plan_is_chosen_and_with_none_the_least_loaded():
    cost = np.array([0.0, 1.0, 2.0, 3.0])
    assert choose(cost, np.array([0.96, 0.94, 0.5, 1.2]), 0.05) == (1, False)
    assert choose(cost, np.array([0.95, 0.94, 0.5, 1.2]), 0.05) == (0, False)  # the bound itself is within
    assert choose(cost, np.array([0.99, 1.3, 0.97, 1.1]), 0.05) == (2, True)


def test_the_grip_terms_are_the_peak_over_the_knee_and_the_peak_load():
    force = np.zeros((2, 3, 2))
    force[0, 1, 0] = 20.0  # 20 N on a 25 N grip whose knee is 0.9: (20 - 22.5) < 0, no penalty
    force[1, 2, 1] = 25.0  # at the limit: ((25 - 22.5) / 25)^2 = 0.01
    penalty, load = grip_terms(force, 25.0, 0.1)
    assert np.allclose(penalty, [0.0, 0.01]) and np.allclose(load, [0.8, 1.0])
    assert near_limit(np.array([0.0, 23.8]), 25.0, 0.05) and not near_limit(np.array([23.7]), 25.0, 0.05)
    assert not near_limit(np.zeros(0), 25.0, 0.05)


@pytest.mark.parametrize("value", [1.0, -0.1, float("nan")])
def test_a_bad_limit_margin_of_the_humanoids_mpc_is_a_one_line_error(value):
    with pytest.raises(PlannerError, match="limit_margin"):
        MpcStanceOptions(limit_margin=value)


def _ladder(grip_force: float | None = None):
    return make_climb("mpc", humanoid(), load_route("ladder"), seed=0,
                      scene_options=SceneOptions(grip="hand", grip_force=grip_force))


def test_the_humanoids_mpc_refuses_a_cheap_plan_past_the_limit_and_replans_at_every_tick_after_backing_off():
    """The stance MPC's choice is the rule's: the proposal (cost 0) past ``1 - limit_margin`` is not
    played where a plan within it is; with every plan past it the least loaded is, and the next
    tick replans."""
    climber = _ladder()
    body = climber.body
    n = body.mpc.samples
    loads = iter([np.r_[1.3, np.full(n - 2, 1.1), 1.05], np.r_[0.97, np.full(n - 2, 1.2), 0.9]])
    seen, after = [], []
    replan = body._replan

    def cost(r, knots):
        seen.append(knots.copy())
        return np.arange(len(knots), dtype=float), next(loads)

    def recorded(*args):
        replan(*args)
        after.append((body.offset.copy(), body.recoveries, body._replan_after))

    body._cost, body._replan = cost, recorded
    run_climb(climber, max_ticks=2)
    assert len(after) == 2  # the recovery at the first tick, replanned at the second
    for (offset, recoveries, replan_after), knots, expected in zip(after, seen, ((1, 1), (1, body.mpc.replan_ticks)),
                                                                   strict=True):
        assert np.array_equal(offset, knots[n - 1])  # the last candidate: the least load, then the one feasible
        assert (recoveries, replan_after) == expected


def test_a_humanoid_whose_hands_no_plan_keeps_within_the_limit_backs_off_at_every_tick():
    """Under a grip force limit of 6 N, below what its hands carry at the ladder's start, every
    replan is a recovery (the least load), made at every tick, and no grip breaks."""
    climber = _ladder(6.0)
    s = run_climb(climber, max_ticks=12)
    assert s["ticks"] >= 4 and s["mpc_replans"] == s["ticks"] == s["mpc_recoveries"]
    assert s["grip_breaks"] == 0 and s["falls"] == 0
