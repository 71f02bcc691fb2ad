"""Route planning: the bounded lazy A*, plan-route's refusals and edge cases, random climbing walls."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stick_mj.infra.exceptions import RouteError
from stick_mj.planning.graph_search import NoRoute, PlanOptions, SearchLimit, astar
from stick_mj.planning.route_search import plan_route, search_route
from stick_mj.planning.stance_search import hand_chain_gap, limb_spans
from stick_mj.planning.walls import LADDER_START, WallOptions, ladder_holds, random_wall_plan
from stick_mj.world.agents import humanoid, two_arm
from stick_mj.world.routes import route_from_dict
from stick_mj.world.stances import route_stances, stance_moves


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stick_mj", *args], capture_output=True, text=True,
                          timeout=timeout)


def _grid(n: int):
    """A grid graph's successors: unit steps, the goal its far corner."""
    def successors(node):
        x, y = node
        for nx, ny in ((x + 1, y), (x, y + 1), (x - 1, y), (x, y - 1)):
            if 0 <= nx < n and 0 <= ny < n:
                yield (nx, ny), 1.0
    return successors


def test_astar_finds_a_cheapest_path_and_lazy_checks_drop_edges():
    n = 6
    goal = (n - 1, n - 1)
    h = lambda s: float(goal[0] - s[0] + goal[1] - s[1])  # noqa: E731 - admissible Manhattan distance
    path, _, stats = astar((0, 0), lambda s: s == goal, _grid(n), h)
    assert path[0] == (0, 0) and path[-1] == goal and len(path) == 2 * n - 1
    # a wall at x = 2 except at its top row, known only to the lazy check: the path goes round it
    tested = []

    def check(a, b):
        tested.append((a, b))
        return None if b[0] == 2 and b[1] < n - 1 else 1.0

    path, _, lazy = astar((0, 0), lambda s: s == goal, _grid(n), h, check=check)
    assert all(not (p[0] == 2 and p[1] < n - 1) for p in path)
    assert len(path) - 1 == 2 * (n - 1)  # round the wall's end is no longer here (it is in the top row)
    assert lazy.edge_tests == len(tested) == len(set(tested))  # each edge tested once
    # an impossible goal: the frontier empties, closest is the node of least heuristic
    path, closest, _ = astar((0, 0), lambda s: False, _grid(3), lambda s: float(2 - s[0]))
    assert path is None and closest[0] == 2


def test_astar_stops_at_its_bounds_and_reports_progress():
    with pytest.raises(SearchLimit) as info:
        astar((0, 0), lambda s: False, _grid(50), lambda s: 0.0, max_expansions=30)
    assert info.value.args[2].expansions == 30
    seen = []

    def slow(node):
        time.sleep(0.02)
        return _grid(50)(node)

    with pytest.raises(SearchLimit):
        astar((0, 0), lambda s: False, slow, lambda s: 0.0, max_seconds=0.7, progress=seen.append)
    assert seen and seen[-1].expansions >= 1 and seen[-1].seconds >= 0.5


@settings(max_examples=40, deadline=None)
@given(weight=st.floats(1.0, 4.0), seed=st.integers(0, 10_000))
def test_weighted_astar_is_within_its_weight_of_the_cheapest(weight, seed):
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1.0, 3.0, (7, 7))

    def successors(node):
        for nxt, _ in _grid(7)(node):
            yield nxt, float(cost[nxt])

    def h(s):
        return float(6 - s[0] + 6 - s[1])  # every step costs at least 1

    def total(path):
        return sum(float(cost[p]) for p in path[1:])

    best, _, _ = astar((0, 0), lambda s: s == (6, 6), successors, h)
    found, _, _ = astar((0, 0), lambda s: s == (6, 6), successors, h, weight=weight)
    assert total(found) <= weight * total(best) + 1e-9


def test_limb_spans_and_the_hand_chain():
    spans = limb_spans(humanoid())
    assert spans[("left_hand", "right_hand")] == pytest.approx(2 * 0.386)
    assert spans[("left_hand", "left_foot")] == pytest.approx(0.386 + 0.288 + 0.245 + 0.285)
    assert spans[("left_foot", "left_hand")] == pytest.approx(spans[("left_hand", "left_foot")])
    pos = {"a": np.array([0.0, 0.0]), "b": np.array([0.0, 0.3]), "c": np.array([0.0, 0.7])}
    assert hand_chain_gap(pos, ["a"], "b", 0.32) is None
    assert hand_chain_gap(pos, ["a"], "c", 0.32) == ("b", pytest.approx(0.4))


def _ladder_wall(rows: int, drop=()) -> dict:
    holds = {h: p for h, p in ladder_holds(rows).items() if h not in drop}
    return {"name": "ladder_wall", "holds": holds, "start": dict(LADDER_START)}


def test_a_wall_with_no_chain_of_holds_is_refused_before_any_search(tmp_path):
    """Issue 30, item 2: ``random-wall --seed 3`` with holds L6 and L7 deleted ran ~10 minutes; a
    1,000-hold wall packed into 1 m x 1 m with the finish 50 m up, ~11 hours."""
    wall = route_from_dict(_ladder_wall(10, ("L6", "L7", "R6", "R7")), "gap.json", wall=True)
    with pytest.raises(NoRoute, match=r"gap.json: no stance sequence to .*: no chain of holds at most 0.26 m apart"):
        plan_route(humanoid(), wall)
    rng = np.random.default_rng(0)
    packed = {f"p{k}": [round(float(x), 4), round(float(z), 4)] for k, (x, z) in enumerate(rng.uniform(0, 1, (995, 2)))}
    packed.update({"top": [0.5, 50.0], "lf": [0.3, 0.0], "rf": [0.7, 0.0], "lh": [0.3, 0.75], "rh": [0.7, 0.75]})
    path = tmp_path / "packed.json"
    path.write_text(json.dumps({"name": "packed", "holds": packed, "start": {
        "left_hand": "lh", "right_hand": "rh", "left_foot": "lf", "right_foot": "rf"}}))
    run = _cli("plan-route", str(path), "-o", str(tmp_path / "r.json"))
    assert run.returncode == 2 and "no chain of holds" in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r.json").exists()


def test_a_search_bound_is_a_one_line_error_naming_it():
    wall = route_from_dict(_ladder_wall(12), "w.json", wall=True)
    with pytest.raises(SearchLimit, match=r"w.json: the search reached its bound \(3 nodes, 4000 move tests or 60 s\) "
                                          r"after 3 nodes and \d+ move tests in .* s: furthest stance left_hand="):
        plan_route(humanoid(), wall, options=PlanOptions(max_expansions=3))
    with pytest.raises(SearchLimit, match=r"after \d+ nodes and 5 move tests"):
        plan_route(humanoid(), wall, options=PlanOptions(max_tests=5))


def test_plan_route_edge_cases_are_one_line_errors(tmp_path):
    """Issue 30, item 9: a one-hold wall or a finish held at the start wrote an empty route and
    then raised IndexError; a duplicated or unknown effector in --start-stance was accepted."""
    one = tmp_path / "one.json"
    one.write_text(json.dumps({"name": "one", "holds": {"a": [0, 0]}, "start": {"left_hand": "a"}}))
    ladder = tmp_path / "ladder.json"
    ladder.write_text(json.dumps(_ladder_wall(8)))
    out = tmp_path / "out.json"
    cases = [
        (("plan-route", str(one), "--agent", "two_arm"), "is held at the start"),
        (("plan-route", str(ladder), "--finish", "L5"), "is held at the start"),
        (("plan-route", str(ladder), "--start-stance",
          "left_hand=L5,right_hand=R5,left_foot=L0,right_foot=R0,left_hand=L6"), "names the effector twice"),
        (("plan-route", str(ladder), "--start-stance",
          "left_hand=L5,right_hand=R5,left_foot=L0,tail=R0"), "has no such effector"),
        (("plan-route", str(ladder), "--agent", "two_arm", "--start-stance", "tail=L0"), "has no such effector"),
        (("plan-route", str(ladder), "--agent", "two_arm", "--start-stance", "left_hand=L0,right_hand=R0"),
         "starts with one effector on one hold"),
    ]
    for args, message in cases:
        run = _cli(*args, "-o", str(out))
        assert run.returncode == 2, (args, run.stderr)
        assert message in run.stderr and len(run.stderr.strip().splitlines()) == 1, (args, run.stderr)
        assert "Traceback" not in run.stderr and not out.exists()
    # the start effector given is the one that starts (it was always the agent's root)
    wall = route_from_dict(_ladder_wall(8), "w.json", wall=True)
    route = plan_route(two_arm(), wall, finish="R7", start={"right_hand": "R0"})
    assert route.start == {"right_hand": "R0"} and route.sequence[-1] == "R7"
    with pytest.raises(RouteError, match="no such hold"):
        plan_route(two_arm(), wall, start={"right_hand": "Z9"})


def test_a_random_climbing_wall_is_three_metres_planned_with_margin_and_seeded(tmp_path):
    agent = humanoid()
    w = WallOptions()
    wall, plan = random_wall_plan(agent, 7)
    holds = {h: np.array(p) for h, p in wall.holds.items()}
    xz = np.array(list(holds.values()))
    assert xz[:, 1].max() > 2.7 and xz[:, 1].max() <= 3.0 and np.abs(xz[:, 0]).max() <= 0.5 * w.width
    gaps = np.hypot(*(xz[:, None] - xz[None]).transpose(2, 0, 1)) + np.eye(len(xz)) * 9
    assert gaps.min() >= w.spacing - 1e-3
    assert len(xz) == round(w.density * w.width * 3.0)
    start = wall.start
    feet_z = [holds[start[f]][1] for f in agent.feet]
    assert max(feet_z) <= w.floor_band  # the feet start near the floor
    lows = sorted(z for z in xz[:, 1])
    assert max(feet_z) <= lows[6]  # on (nearly) the lowest holds
    route = plan.route
    stances = route_stances(route)
    stance_moves(stances)  # one limb at a time
    assert route.sequence[-1] == max(holds, key=lambda h: holds[h][1])
    assert len(plan.loads) == len(route.stances) and plan.worst_load <= PlanOptions().load_margin
    moved = []
    o = PlanOptions()
    for a, b in zip(stances, stances[1:], strict=False):
        (e,) = [k for k in a if a[k] != b[k]]
        moved.append(e)
        assert np.hypot(*(holds[b[e]] - holds[a[e]])) <= o.max_move + 1e-9
        rise = [holds[b[k]][1] - holds[b[f]][1] for k in agent.hands for f in agent.feet]
        assert o.rise[0] <= min(rise) and max(rise) <= o.rise[1]
        for left, right in (agent.hands, agent.feet):
            assert o.spread[0] <= holds[b[right]][0] - holds[b[left]][0] <= o.spread[1]
    assert not any(a in agent.feet and b in agent.feet for a, b in zip(moved, moved[1:], strict=False))
    not_kept: list[str] = []
    assert random_wall_plan(agent, 7, draws=not_kept.append)[0] == wall  # seeded
    assert len(not_kept) == 1 and not_kept[0].startswith("<wall wall7>: the search reached its bound")  # then kept
    again = search_route(agent, wall)  # plan-route (its defaults) finds the same route on the wall
    assert again.route.stances == route.stances
    run = _cli("random-wall", "--seed", "7", "-o", str(tmp_path / "w.json"))
    assert run.returncode == 0, run.stderr
    assert json.loads((tmp_path / "w.json").read_text())["holds"] == {h: list(p) for h, p in wall.holds.items()}
    assert f"{len(route.stances)} moves" in run.stdout and "margin" in run.stdout


def test_the_plan_options_are_checked():
    for bad in ({"weight": 0.5}, {"max_seconds": math.inf}, {"max_expansions": 0}, {"load_margin": -1},
                {"reach_share_limb": float("nan")}, {"max_tests": True}):
        with pytest.raises(Exception, match="plan options"):
            PlanOptions(**bad)
