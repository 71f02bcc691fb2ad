"""Route files: the standard route, validation, and the CLI's one-line errors."""

import json
import math
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stick_mj.commands.cli import main
from stick_mj.infra.exceptions import RouteError
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import load_route, route_from_dict


def test_standard_route_is_the_reports_figure_17():
    route = load_route("standard")
    assert route.start == {"left_hand": "start"}
    assert route.holds["start"] == (0.0, -0.1)
    seq = [route.holds[h] for h in route.sequence]
    assert seq[0] == (0.0, 0.0) and seq[-1] == (0.0, 0.0)
    # left circle: radius 1 about (-1, 0), counter-clockwise from (0, 0)
    for x, z in seq[1:10]:
        assert math.isclose(math.hypot(x + 1, z), 1.0, abs_tol=1e-5)
    assert seq[1][1] > 0  # first step goes up: counter-clockwise
    # right circle: radius 0.5 about (0.5, 0), clockwise
    for x, z in seq[11:18]:
        assert math.isclose(math.hypot(x - 0.5, z), 0.5, abs_tol=1e-5)
    assert seq[11][1] > 0 and seq[11][0] < 0.5
    # square: up the left side, along the top, down the right side, back along the bottom
    square = seq[18:]
    assert square[:5] == [(0.0, 0.5 * k) for k in range(5)]
    assert max(x for x, _ in square) == 2.0 and max(z for _, z in square) == 2.0
    assert all(a != b for a, b in zip(route.sequence, route.sequence[1:], strict=False))  # no duplicates


def _valid():
    return {"name": "r", "holds": {"a": [0, 0], "b": [0.3, 0.1]}, "start": {"left_hand": "a"}, "sequence": ["b"]}


@pytest.mark.parametrize(
    "patch, field",
    [
        ({"sequence": ["zz"]}, "sequence[0]"),
        ({"start": {"left_hand": "zz"}}, "start.left_hand"),
        ({"holds": {"a": [0, float("nan")], "b": [0, 0]}}, "holds.a.z"),
        ({"holds": {"a": ["0", 0], "b": [0, 0]}}, "holds.a.x"),
        ({"holds": {"a": [0], "b": [0, 0]}}, "holds.a"),
        ({"sequence": []}, "sequence"),
        ({"name": ""}, "name"),
    ],
)
def test_invalid_routes_name_the_field(patch, field):
    data = _valid() | patch
    with pytest.raises(RouteError) as info:
        route_from_dict(data, "route.json")
    assert str(info.value).startswith("route.json: ") and field in str(info.value)


def test_duplicate_hold_ids_are_rejected(tmp_path):
    path = tmp_path / "dup.json"
    path.write_text('{"name": "r", "holds": {"a": [0, 0], "a": [1, 1]}, "start": {"left_hand": "a"}, '
                    '"sequence": ["a"]}')
    with pytest.raises(RouteError, match="duplicate"):
        load_route(str(path))


def test_effector_the_agent_lacks():
    route = route_from_dict(_valid() | {"start": {"left_foot": "a"}}, "route.json")
    with pytest.raises(RouteError, match="left_foot"):
        route.check_agent(load_agent("two_arm"))


def test_extra_keys_are_kept():
    route = route_from_dict(_valid() | {"grades": [1, 2]})
    assert route.extra == {"grades": [1, 2]}
    assert route_from_dict(route.to_dict()) == route


def test_cli_error_is_one_line_exit_2(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"name": "r", "holds": {"a": [0, 0]}, "start": {"left_hand": "a"}, "sequence": ["nope"]}')
    out = subprocess.run([sys.executable, "-m", "stick_mj", "model", "--route", str(path), "-o",
                          str(tmp_path / "x.xml")], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "sequence[0]" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "x.xml").exists()


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=10,
)


@st.composite
def malformed_route_files(draw):
    kind = draw(st.sampled_from(["bytes", "json", "mutated"]))
    if kind == "bytes":
        return draw(st.binary(max_size=40))
    if kind == "json":
        return json.dumps(draw(json_values)).encode()
    data = _valid()
    key = draw(st.sampled_from(sorted(data)))
    data[key] = draw(json_values)
    return json.dumps(data).encode()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=malformed_route_files())
def test_any_malformed_route_file_gives_one_line_exit_2(tmp_path, capsys, content):
    path = tmp_path / "route.json"
    path.write_bytes(content)
    try:
        route_from_dict(json.loads(content), "x")
        return  # hypothesis happened to write a valid route
    except Exception:
        pass
    out_file = tmp_path / "scene.xml"
    code = main(["model", "--route", str(path), "-o", str(out_file)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("stick-mj: error: ")
    assert not out_file.exists()


def test_a_hold_id_with_a_line_break_still_gives_one_line(tmp_path, capsys):
    path = tmp_path / "route.json"
    path.write_text(json.dumps({"name": "r", "holds": {"\n": None}, "start": {"left_hand": "a"}, "sequence": ["b"]}))
    assert main(["model", "--route", str(path), "-o", str(tmp_path / "x.xml")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
