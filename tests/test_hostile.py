"""Hostile and careless inputs: each is one line on stderr naming the file or flag, exit code 2,
no traceback, nothing created or changed outside the scratch folder, within seconds.

The named cases run in-process through :func:`stick_mj.commands.cli.main` (and the training script's
``main``); a few go through the real command line. Hypothesis drives the file readers and
the number flags with arbitrary values.
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stick_mj.infra.exceptions import AgentError, OutputError, RouteError, StickMjError
from stick_mj.infra.io_policy import (
    CONTROL_DT_RANGE,
    COORDINATE_LIMIT,
    LENGTH_RANGE,
    MASS_RANGE,
    MAX_NAME_CHARS,
    RATE_RANGE,
    check_output,
)
from stick_mj.world.agents import agent_from_dict, chain4, load_agent
from stick_mj.world.routes import load_route, route_from_dict
from train.cem_neck import main as train_main  # imported here: torch's import is not the case's time

REPO = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "stick_mj"]
SECONDS = 20.0  # per case, generous for a loaded 2-core machine; most take well under one

ROUTE = {"name": "r", "holds": {"s": [0.0, -0.1], "a": [0.2, 0.0]}, "start": {"left_hand": "s"}, "sequence": ["a"]}
AGENT = chain4().to_dict()


def _plan() -> dict:
    from stick_mj.analysis.plan_files import Plan, PlanEvent

    agent, route = chain4(), route_from_dict(ROUTE)
    import numpy as np

    q = np.tile([-1.2, 0.5, 0.5, 0.5], (3, 1))
    root = np.tile(route.holds["s"], (3, 1))
    return Plan(agent, route, agent.control_dt, q, root, (PlanEvent(0, "grab", "left_hand", "s"),)).to_dict()


def _write(path: Path, data) -> str:
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path.name


def _with(base: dict, path: str, value) -> dict:
    """A deep copy of ``base`` with the field at dotted ``path`` (list indices as numbers) set."""
    out = json.loads(json.dumps(base))
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    node = out
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return out


def _weights(path: Path, scale: float = 1.0, meta: dict | None = None) -> str:
    from safetensors.torch import save_file

    from stick_mj.planning.neck_policy import default_policy

    policy = default_policy("left")
    tensors = {k: (v * scale).contiguous() for k, v in policy.module().state_dict().items()}
    save_file({k: v.float() for k, v in tensors.items()}, str(path), metadata=policy.metadata() | (meta or {}))
    return path.name


# (name, set-up(scratch) -> argv, word the one line must contain). argv[0] "train" runs the
# training script's main; everything else is stick-mj.
CASES = [
    # grip flags: one rule (stick_mj.world.grips.limit_problem), and no option silently dropped
    ("grip torque subnormal", lambda d: ["climb", "--grip", "hand", "--grip-torque", "1e-320"], "--grip-torque"),
    ("grip torque with an underscore", lambda d: ["climb", "--grip", "hand", "--grip-torque", "1_0"], "'1_0'"),
    ("grip torque of a weld", lambda d: ["climb", "--grip-torque", "0.3"], "applies to --grip hand only"),
    ("grip torque of a pin", lambda d: ["climb", "--grip", "pin", "--grip-torque", "1"], "--grip-torque"),
    ("grip force of a weld sweep", lambda d: ["experiment", "--out", "o", "--grip-force", "30"], "--grip-force"),
    ("grip force below the sweep's", lambda d: ["experiment", "--out", "o", "--grip", "hand", "--seeds", "1",
                                                "--grip-force", "1e-10"], "--grip-force"),
    ("a grip on the kinematic backend", lambda d: ["climb", "--backend", "kinematic", "--grip", "hand"],
     "needs --backend physics"),
    ("motor noise on the kinematic backend", lambda d: ["climb", "--backend", "kinematic", "--motor-noise", "1"],
     "--motor-noise"),
    ("experiment out a file", lambda d: (_write(d / "of", "x"), ["experiment", "--out", "of"])[1],
     "is a regular file, not a folder"),
    # outputs
    ("output a character device", lambda d: ["model", "--agent", "chain4", "--route", "short", "-o", "/dev/full"],
     "/dev/full"),
    ("summary to /dev/null", lambda d: ["climb", "--summary", "/dev/null"], "--summary"),
    ("output a FIFO", lambda d: (os.mkfifo(d / "f"), ["model", "-o", "f"])[1], "--out"),
    ("output an existing folder", lambda d: ((d / "dir").mkdir(), ["climb", "--summary", "dir"])[1], "folder"),
    ("output a folder name with a slash", lambda d: ["climb", "--plan", "new/"], "--plan"),
    ("output under a file", lambda d: (_write(d / "file", "x"), ["climb", "--rerun", "file/x.rrd"])[1], "--rerun"),
    ("output empty", lambda d: ["climb", "--summary", ""], "--summary"),
    ("output parent missing", lambda d: ["climb", "--summary", "no/such/s.json"], "does not exist"),
    ("output a symlink", lambda d: (_write(d / "target", "keep"), os.symlink("target", d / "link"),
                                    ["climb", "--summary", "link"])[2], "symbolic link"),
    ("output a dangling symlink", lambda d: (os.symlink("nowhere", d / "dl"), ["model", "-o", "dl"])[1],
     "symbolic link"),
    ("output with NUL", lambda d: ["model", "-o", "a\0b.xml"], "NUL"),
    ("output name too long", lambda d: ["model", "-o", "x" * 300 + ".xml"], "--out"),
    ("two outputs one file", lambda d: ["climb", "--video", "x.mp4", "--summary", "./x.mp4"], "--summary"),
    ("two outputs hard links of one file", lambda d: (_write(d / "a.json", "{}"), os.link(d / "a.json", d / "b.json"),
                                                     ["climb", "--summary", "a.json", "--plan", "b.json"])[2],
     "--plan"),
    ("video without extension", lambda d: ["climb", "--video", "clip"], ".mp4"),
    ("video of unknown format", lambda d: ["climb", "--video", "clip.gif"], ".mp4"),
    ("output overwrites the input plan", lambda d: (_write(d / "p.json", _plan()),
                                                    ["check", "p.json", "--summary", "p.json"])[1], "input file"),
    ("output overwrites the input route", lambda d: (_write(d / "r.json", ROUTE),
                                                     ["climb", "--route", "r.json", "--plan", "r.json"])[1],
     "input file"),
    ("output overwrites the built-in route", lambda d: ["model", "--route", "short", "-o",
                                                         str(REPO / "assets/routes/short.json")], "input file"),
    ("experiment out is a file", lambda d: (_write(d / "o", "x"), ["experiment", "--out", "o", "--seeds", "1"])[1],
     "--out"),
    ("experiment out parent missing", lambda d: ["experiment", "--out", "a/b", "--seeds", "1"], "does not exist"),
    ("experiment table is a FIFO", lambda d: ((d / "e").mkdir(), os.mkfifo(d / "e" / "table.md"),
                                               ["experiment", "--out", "e", "--seeds", "1"])[2], "FIFO"),
    ("plot-policy out a device", lambda d: ["plot-policy", "--weights", str(REPO / "assets/policies/left.safetensors"),
                                            "--out", "/dev/null"], "--out"),
    ("training out a device", lambda d: ["train", "--out", "/dev/null"], "--out"),
    # input files
    ("route /dev/zero", lambda d: ["climb", "--route", "/dev/zero"], "/dev/zero"),
    ("route a FIFO", lambda d: (os.mkfifo(d / "r.json"), ["climb", "--route", "r.json"])[1], "FIFO"),
    ("route a folder", lambda d: ((d / "rd.json").mkdir(), ["climb", "--route", "rd.json"])[1], "folder"),
    ("agent a FIFO", lambda d: (os.mkfifo(d / "a.json"), ["model", "--agent", "a.json", "-o", "m.xml"])[1], "FIFO"),
    ("plan a FIFO", lambda d: (os.mkfifo(d / "p.json"), ["check", "p.json"])[1], "FIFO"),
    ("plan /dev/zero", lambda d: ["check", "/dev/zero"], "/dev/zero"),
    ("weights a folder", lambda d: ["plot-policy", "--weights", str(d), "--out", "p"], "folder"),
    ("weights a FIFO", lambda d: (os.mkfifo(d / "w"), ["plot-policy", "--weights", "w", "--out", "p"])[1], "FIFO"),
    ("weights empty", lambda d: (_write(d / "w.safetensors", ""), ["plot-policy", "--weights", "w.safetensors",
                                                                  "--out", "p"])[1], "w.safetensors"),
    ("weights of 1e38", lambda d: ["plot-policy", "--weights", _weights(d / "w.safetensors", 1e36), "--out", "p"],
     "tensors"),
    ("weights lengths 1e300", lambda d: ["plot-policy", "--weights", _weights(
        d / "w.safetensors", meta={"holding_lengths": "[1e300, 0.2]"}), "--out", "p"], "holding_lengths"),
    ("route too large", lambda d: (os.truncate(_mk(d / "big.json"), 65 * 2**20), ["climb", "--route", "big.json"])[1],
     "bytes"),
    ("route not UTF-8", lambda d: ((d / "r.json").write_bytes(b"\xff\xfe{}"), ["climb", "--route", "r.json"])[1],
     "UTF-8"),
    ("route nested deeply", lambda d: ["climb", "--route", _write(d / "r.json", "[" * 100_000)], "r.json"),
    ("route integer of 5000 digits", lambda d: ["climb", "--route", _write(d / "r.json",
                                                                           '{"name": ' + "9" * 5000 + "}")], "r.json"),
    ("route name of 300 characters", lambda d: ["climb", "--route", "r" * 300], "--route"),
    ("hold id with a newline", lambda d: ["climb", "--route", _write(d / "r.json", _with(
        ROUTE, "holds", {"s": [0, 0], "a\nb": [0.1, 0]}))], "holds"),
    ("hold id with NUL", lambda d: ["climb", "--route", _write(d / "r.json", _with(
        ROUTE, "holds", {"s": [0, 0], "a\0": [0.1, 0]}))], "holds"),
    ("hold id too long", lambda d: ["climb", "--route", _write(d / "r.json", _with(
        ROUTE, "holds", {"s": [0, 0], "a" * 500: [0.1, 0]}))], "longer"),
    ("route name with a line break", lambda d: ["climb", "--route", _write(d / "r.json", _with(ROUTE, "name", "a\rb"))],
     "name"),
    ("hold at 1e300", lambda d: ["climb", "--route", _write(d / "r.json", _with(ROUTE, "holds.a.0", 1e300))],
     "holds.a.x"),
    ("hold at 1e400 (inf)", lambda d: ["climb", "--route", _write(
        d / "r.json", '{"name": "r", "holds": {"s": [0, 1e400]}, "start": {"left_hand": "s"}, "sequence": ["s"]}')],
     "holds.s.z"),
    ("too many holds", lambda d: ["climb", "--route", _write(d / "r.json", _with(
        ROUTE, "holds", {f"h{i}": [0, 0] for i in range(1001)}))], "holds"),
    ("control_dt 1e10", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "control_dt", 1e10))],
     "control_dt"),
    ("control_dt 0", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "control_dt", 0))], "control_dt"),
    ("mass near zero", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.masses.1", 1e-300))],
     "masses[1]"),
    ("mass 1e300", lambda d: ["model", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.masses.0", 1e300)),
                              "-o", "m.xml"], "masses[0]"),
    ("hand mass 0", lambda d: ["model", "--agent", _write(d / "a.json", _with(AGENT, "hand_mass", 0)), "-o", "m.xml"],
     "hand_mass"),
    ("rate 1e300", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.rates.2", 1e300))],
     "rates[2]"),
    ("length 1e300", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.lengths.0", 1e300))],
     "lengths[0]"),
    ("length 1e-9", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.lengths.3", 1e-9))],
     "lengths[3]"),
    ("joint range 1e300", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.ranges.1",
                                                                                  [0, 1e300]))], "ranges[1]"),
    ("node name with a newline", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.end",
                                                                                         "right\nhand"))], "end"),
    ("chain name with NUL", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0.name", "b\0"))],
     "name"),
    ("65 links", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains.0", {
        "name": "b", "start": "l", "end": "r", "lengths": [0.01] * 65}))], "65 links"),
    ("100000 chains", lambda d: ["climb", "--agent", _write(d / "a.json", _with(AGENT, "chains", [{}] * 100_000))],
     "chains"),
    ("chain:2000", lambda d: ["climb", "--agent", "chain:2000"], "chain:2000"),
    ("chain:1000000", lambda d: ["model", "--agent", "chain:1000000", "-o", "m.xml"], "chain:1000000"),
    ("chain:0", lambda d: ["climb", "--agent", "chain:0"], "chain:0"),
    ("chain of a non-ASCII digit", lambda d: ["climb", "--agent", "chain:\u0663"], "chain:"),
    ("chain of 10000 digits", lambda d: ["climb", "--agent", "chain:" + "9" * 10_000], "chain:"),
    ("plan control_dt 1e6", lambda d: ["check", _write(d / "p.json", _with(_plan(), "control_dt", 1e6))], "control_dt"),
    ("plan control_dt not its agent's", lambda d: ["check", _write(d / "p.json", _with(_plan(), "control_dt", 0.01))],
     "control_dt"),
    ("plan angle 1e300", lambda d: ["check", _write(d / "p.json", _with(_plan(), "trajectory.q.1.2", 1e300))],
     "trajectory.q[1][2]"),
    ("plan root 1e300", lambda d: ["check", _write(d / "p.json", _with(_plan(), "trajectory.root.0.0", -1e300))],
     "trajectory.root[0][0]"),
    ("plan agent control_dt 1e10", lambda d: ["check", _write(d / "p.json", _with(_plan(), "agent.control_dt", 1e10))],
     "control_dt"),
    ("plan event tick 10^30", lambda d: ["check", _write(d / "p.json", _with(_plan(), "events.0.tick", 10**30))],
     "tick"),
    ("a route given as a plan", lambda d: ["check", _write(d / "p.json", ROUTE)], "format"),
    # command-line numbers
    ("seed -1", lambda d: ["climb", "--seed", "-1"], "--seed"),
    ("seed 2^32", lambda d: ["climb", "--seed", str(2**32)], "--seed"),
    ("seed not a number", lambda d: ["climb", "--seed", "one"], "--seed"),
    ("seed 1e3", lambda d: ["climb", "--seed", "1e3"], "--seed"),
    ("fps 0", lambda d: ["climb", "--fps", "0"], "--fps"),
    ("fps 10^6", lambda d: ["climb", "--fps", "1000000"], "--fps"),
    ("max ticks -5", lambda d: ["climb", "--max-ticks", "-5"], "--max-ticks"),
    ("max ticks 10^12", lambda d: ["climb", "--max-ticks", str(10**12)], "--max-ticks"),
    ("workers 0", lambda d: ["experiment", "--out", "e", "--workers", "0"], "--workers"),
    ("workers 10^6", lambda d: ["experiment", "--out", "e", "--workers", "1000000"], "--workers"),
    ("seeds 0", lambda d: ["experiment", "--out", "e", "--seeds", "0"], "--seeds"),
    ("seeds 10^9", lambda d: ["experiment", "--out", "e", "--seeds", str(10**9)], "--seeds"),
    ("stripe nan", lambda d: ["plot-policy", "--weights", "w", "--out", "p", "--stripe", "nan"], "--stripe"),
    ("stripe inf", lambda d: ["plot-policy", "--weights", "w", "--out", "p", "--stripe", "inf"], "--stripe"),
    ("kp nan", lambda d: ["check", "p.json", "--kp", "nan"], "--kp"),
    ("max-error -1", lambda d: ["check", "p.json", "--max-error", "-1"], "--max-error"),
    ("forcerange 1e400", lambda d: ["check", "p.json", "--forcerange", "1e400"], "--forcerange"),
    ("unknown subcommand", lambda d: ["fly"], "fly"),
    ("unknown flag", lambda d: ["climb", "--speed", "3"], "--speed"),
    ("training seed -1", lambda d: ["train", "--seed", "-1", "--out", "t"], "--seed"),
    ("training workers 0", lambda d: ["train", "--workers", "0", "--out", "t"], "--workers"),
    ("training samples 10^12", lambda d: ["train", "--samples", str(10**12), "--out", "t"], "--samples"),
    ("training initial std inf", lambda d: ["train", "--initial-std", "inf", "--out", "t"], "--initial-std"),
    ("training elite fraction nan", lambda d: ["train", "--elite-frac", "nan", "--out", "t"], "--elite-frac"),
    ("training agent a FIFO", lambda d: (os.mkfifo(d / "a.json"), ["train", "--agent", "a.json", "--out", "t"])[1],
     "FIFO"),
    ("training checkpoint of a bad optimiser state", lambda d: _checkpoint(d, cem={"mu": "x"}), "cem"),
    ("training checkpoint of bad log rows", lambda d: _checkpoint(d, log=[5]), "log[0]"),
    ("training checkpoint of infinite means", lambda d: _checkpoint(d, cem={"mu": [1e400] * 418}), "cem"),
    ("training resume from a FIFO", lambda d: ((d / "t").mkdir(), os.mkfifo(d / "t" / "checkpoint.json"),
                                                ["train", "--resume", "--out", "t"])[2], "FIFO"),
]


def _checkpoint(d: Path, **fields) -> list[str]:
    from train.cem_neck import CHECKPOINT_FORMAT, Args, args_to_json

    (d / "t").mkdir()
    data = {"format": CHECKPOINT_FORMAT, "args": args_to_json(Args(out=Path("t"))), "cem": {}, "log": []} | fields
    (d / "t" / "checkpoint.json").write_text(json.dumps(data))
    return ["train", "--resume", "--out", "t"]


def _mk(path: Path) -> Path:
    path.touch()
    return path


def _snapshot(*roots: Path) -> dict[str, tuple]:
    out = {}
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = [n for n in dirnames if n not in (".git", ".venv", "__pycache__", ".pytest_cache",
                                                             ".hypothesis", ".ruff_cache")]
            for name in filenames + dirnames:
                p = os.path.join(dirpath, name)
                st = os.lstat(p)
                out[p] = (st.st_mode, st.st_size, st.st_mtime_ns)
    return out


def _devices() -> dict[str, int]:
    return {p: os.lstat(p).st_mode for p in ("/dev/null", "/dev/full", "/dev/zero") if os.path.exists(p)}


def _run(argv: list[str]) -> int:
    if argv[0] == "train":
        return train_main(argv[1:])
    from stick_mj.commands.cli import main

    return main(argv)


@pytest.mark.parametrize("setup, word", [pytest.param(s, w, id=n) for n, s, w in CASES])
def test_hostile_input_is_one_line_exit_2(setup, word, tmp_path, monkeypatch, capsys):
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.chdir(scratch)
    argv = setup(scratch)
    before, devices = _snapshot(scratch, REPO / "assets", REPO / "stick_mj"), _devices()
    capsys.readouterr()
    start = time.monotonic()
    code = _run(argv)
    seconds = time.monotonic() - start
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert word in err and "Traceback" not in err, err
    assert _snapshot(scratch, REPO / "assets", REPO / "stick_mj") == before
    assert _devices() == devices
    assert seconds < SECONDS


def test_a_symlinked_output_leaves_its_target_alone(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "target").write_text("keep")
    os.symlink("target", tmp_path / "link")
    with pytest.raises(OutputError, match="symbolic link"):
        check_output("link")
    assert (tmp_path / "target").read_text() == "keep" and (tmp_path / "link").is_symlink()


@pytest.mark.parametrize("argv, env, word", [
    (["climb", "--seed", "-1"], {}, "--seed"),
    (["model", "--agent", "chain4", "--route", "short", "-o", "/dev/full"], {}, "/dev/full"),
    (["climb", "--max-ticks", "2", "--video", "v.mp4"], {"MUJOCO_GL": "bogus"}, "MUJOCO_GL"),
    (["climb", "--max-ticks", "2", "--video", "v.mp4"], {"MUJOCO_GL": "glx", "DISPLAY": ""}, "MUJOCO_GL"),
    (["climb", "--route", "/dev/zero"], {}, "/dev/zero"),
])
def test_hostile_input_through_the_real_cli(argv, env, word, tmp_path):
    out = subprocess.run([*CLI, *argv], capture_output=True, text=True, cwd=tmp_path, timeout=120,
                         env={**os.environ, **env})
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and word in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["bogus", "osmesa", "glx"])
def test_mujoco_gl_does_not_matter_to_a_command_that_never_renders(value, tmp_path):
    out = subprocess.run([*CLI, "model", "--agent", "chain4", "--route", "short", "-o", "m.xml"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120,
                         env={**os.environ, "MUJOCO_GL": value})
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "m.xml").stat().st_size > 0


def test_version_help_and_module_entry(capsys):
    from stick_mj import __version__

    out = subprocess.run([*CLI, "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == f"stick-mj {__version__}"
    from stick_mj.commands.cli import build_parser

    parser = build_parser()
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args(["climb", "--help"])
    assert exit_info.value.code == 0
    climb_help = " ".join(capsys.readouterr().out.split())
    assert "(default: 30)" in climb_help and "(default: standard)" in climb_help and "(default: 0)" in climb_help
    assert "exit codes:" in climb_help and "130" in climb_help and " 1 " in climb_help
    assert "exit codes:" in parser.format_help()


# --- hypothesis: the readers and the flags ---------------------------------------------

hostile_numbers = (st.floats(allow_nan=True, allow_infinity=True) | st.integers(min_value=-10**400, max_value=10**400)
                   | st.sampled_from([0, -0.0, 1e-300, 1e300, 5e-324]))
hostile_text = st.text(st.characters(codec="utf-8"), max_size=2 * MAX_NAME_CHARS)


@settings(max_examples=150, deadline=None)
@given(hostile_numbers, hostile_numbers, hostile_numbers, hostile_numbers, hostile_numbers, hostile_text)
def test_agent_numbers_and_names_are_in_range_or_refused(control_dt, length, mass, rate, hand_mass, node):
    data = {"name": "a", "control_dt": control_dt, "hand_mass": hand_mass,
            "chains": [{"name": "c", "start": "l", "end": node, "lengths": [0.2, length], "masses": [0.4, mass],
                        "rates": [2.0, rate]}]}
    try:
        agent = agent_from_dict(data)
    except AgentError as exc:
        assert "\n" not in str(exc) and "\0" not in str(exc)
        return
    c = agent.chains[0]
    assert CONTROL_DT_RANGE[0] <= agent.control_dt <= CONTROL_DT_RANGE[1]
    assert LENGTH_RANGE[0] <= c.lengths[1] <= LENGTH_RANGE[1] and MASS_RANGE[0] <= c.masses[1] <= MASS_RANGE[1]
    assert RATE_RANGE[0] <= c.rates[1] <= RATE_RANGE[1] and MASS_RANGE[0] <= agent.hand_mass <= MASS_RANGE[1]
    assert node.isprintable() and 0 < len(node) <= MAX_NAME_CHARS


@settings(max_examples=150, deadline=None)
@given(hostile_text, hostile_numbers, hostile_numbers, hostile_text)
def test_route_ids_and_coordinates_are_in_range_or_refused(hold, x, z, name):
    data = {"name": name, "holds": {"s": [0, 0], hold: [x, z]}, "start": {"left_hand": "s"}, "sequence": [hold]}
    try:
        route = route_from_dict(data)
    except RouteError as exc:
        assert "\n" not in str(exc) and "\0" not in str(exc)
        return
    assert all(h.isprintable() and len(h) <= MAX_NAME_CHARS for h in route.holds)
    assert all(abs(v) <= COORDINATE_LIMIT and math.isfinite(v) for p in route.holds.values() for v in p)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_any_bytes_as_a_route_or_agent_file(tmp_path, data):
    path = tmp_path / "x.json"
    path.write_bytes(data)
    for load in (load_route, load_agent):
        try:
            load(str(path))
        except StickMjError as exc:
            assert "\n" not in str(exc)


flag_values = st.one_of(st.integers(min_value=-10**30, max_value=10**30).map(str),
                        st.floats(allow_nan=True).map(repr), st.text(max_size=8))
NUMBER_FLAGS = [("climb", "--seed"), ("climb", "--fps"), ("climb", "--max-ticks"), ("experiment", "--workers"),
                ("experiment", "--seeds"), ("check", "--kp"), ("check", "--max-saturated-fraction"),
                ("plot-policy", "--stripe")]


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(NUMBER_FLAGS), flag_values)
def test_number_flags_parse_in_range_or_name_the_flag(command_flag, value):
    from stick_mj.commands.cli import build_parser
    from stick_mj.infra import io_policy as io

    command, flag = command_flag
    required = {"experiment": ["--out", "e"], "check": ["p.json"], "plot-policy": ["--weights", "w", "--out", "p"]}
    argv = [command, *required.get(command, []), f"{flag}={value}"]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        return
    parsed = getattr(args, flag[2:].replace("-", "_"))
    assert isinstance(parsed, (int, float)) and math.isfinite(parsed)
    bounds = {"--seed": io.SEED_RANGE, "--fps": io.FPS_RANGE, "--max-ticks": io.TICKS_RANGE,
              "--workers": io.WORKERS_RANGE, "--seeds": io.SEEDS_RANGE}
    lo, hi = bounds.get(flag, (0.0, 1e6))
    assert lo <= parsed <= hi and (flag in bounds or parsed > 0)


@pytest.mark.parametrize("text, value", [("0.5", 0.5), ("-2", -2.0), ("1e-3", 1e-3), (".5", 0.5), ("3.", 3.0),
                                         ("-0", 0.0), ("1_0", None), (" 0.5", None), ("\u0663", None),
                                         ("inf", None), ("nan", None), ("0x1", None), ("", None)])
def test_numbers_are_ascii_decimals(text, value):
    from stick_mj.infra.io_policy import parse_number

    parsed = parse_number(text)
    assert parsed == value and (parsed is None or math.copysign(1, parsed) == math.copysign(1, value))


def test_a_rejected_flag_says_which(capsys):
    from stick_mj.commands.cli import main

    assert main(["climb", "--fps=1.5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--fps" in err and "'1.5'" in err


def test_the_shipped_weights_record_no_local_folder():
    for side in ("left", "right"):
        raw = (REPO / "assets" / "policies" / f"{side}.safetensors").read_bytes()
        n = struct.unpack("<Q", raw[:8])[0]
        meta = json.loads(raw[8:8 + n])["__metadata__"]
        assert "out" not in json.loads(meta["training_args"])
    listed = subprocess.run(["git", "ls-files", "-s", "assets/policies"], capture_output=True, text=True, cwd=REPO)
    if listed.returncode == 0 and listed.stdout:
        assert all(line.startswith("100644") for line in listed.stdout.splitlines())
