"""Hostile and careless inputs to the newer surfaces: ``eval-policy``, ``view``'s flags,
``experiment --sweep / --resume / --report / --engine ray``, ``climb --controller ppo`` and
``reach``: each is one line on stderr naming the file or flag, exit code 2, no traceback,
nothing created or changed outside the scratch folder, within seconds (as
:mod:`test_hostile` does for the older commands, whose helpers these cases use). Then
signals sent at seeded random times from 0 to 2 s into each command.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import test_hostile
import test_sweep
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from test_hostile import _write

from stick_mj.infra import io_policy as io

REPO = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "stick_mj"]
LEFT = str(REPO / "assets" / "policies" / "left.safetensors")
PPO = REPO / "assets" / "policies" / "ppo_chain4_reach.safetensors"


def _suite_policy(path: Path, meta: dict | None = None, tensors: dict | None = None, scale: float = 1.0) -> str:
    """The shipped chain4 reach policy with metadata entries and tensors replaced (``None``: removed)."""
    from safetensors.torch import save_file

    from stick_mj.planning.neck_policy import read_weights

    old_meta, old_tensors = read_weights(PPO, limit=2**26)
    new_meta = {k: v for k, v in (old_meta | {k: v if isinstance(v, str) or v is None else json.dumps(v)
                                             for k, v in (meta or {}).items()}).items() if v is not None}
    new_tensors = {k: (v * scale if k.startswith("actor.") else v) for k, v in old_tensors.items()}
    new_tensors = {k: v.contiguous() for k, v in (new_tensors | (tensors or {})).items() if v is not None}
    save_file(new_tensors, str(path), metadata=new_meta)
    return path.name


def _ppo(d: Path, **kwargs) -> list[str]:
    policy = _suite_policy(d / "p.safetensors", **kwargs)
    return ["climb", "--controller", "ppo", "--route", "short", "--policy", policy]


def _nan_weight() -> dict:
    from stick_mj.planning.neck_policy import read_weights

    w = read_weights(PPO, limit=2**26)[1]["actor.0.weight"].clone()
    w[3, 2] = float("nan")
    return {"actor.0.weight": w}


TINY = {"configs": ["chain4 gd"], "route": "short", "backend": "kinematic", "seeds": 2, "move_budget": 3}
"""A sweep of two quick runs."""


def _sweep(d: Path, **fields) -> str:
    return _write(d / "s.json", TINY | fields)


RESUME = ["experiment", "--sweep", "s.json", "--out", "o", "--resume", "--quiet"]


def _runs(d: Path, cells: dict | None = None, description: dict | None = None, sweep: dict = TINY) -> Path:
    """``d/o`` as a sweep left it: sweep.json and runs.csv with the first run's row (a plausible
    finished run, its ``cells`` replaced by these texts)."""
    from stick_mj.commands.experiment import RUN_FIELDS, format_row
    from stick_mj.commands.sweep import sweep_from_dict

    grid = sweep_from_dict(sweep, "s.json")
    job = grid.jobs()[0]
    row = {"key": job.key, **{k: v for k, v in job.identity().items() if k != "neck_offset"}, "status": "ok",
           "reached_finish": False, "holds_reached": 0, "holds_total": 2, "ticks": 3, "moves_reached": 0,
           "stuck_moves": 1, "falls": 0, "joint_limit_violations": 0, "cartwheels": 0, "com_below_pivot_m": 0.1,
           "wall_time_s": 0.5, "move_ticks": []}
    text = format_row(row) | (cells or {})
    (d / "o").mkdir()
    line = ",".join(f'"{v}"' if "," in v else v for v in text.values())
    (d / "o" / "runs.csv").write_text(",".join(RUN_FIELDS) + "\n" + line + "\n")
    _write(d / "o" / "sweep.json", {"command": "", "notes": [], **grid.to_json()} | (description or {}))
    return d / "o"


def _resume(d: Path, **kwargs) -> list[str]:
    _runs(d, **kwargs)
    _sweep(d)
    return RESUME


def _report(d: Path, **kwargs) -> list[str]:
    _runs(d, **kwargs)
    return ["experiment", "--report", "o"]


def _huge_runs(d: Path, flag: str) -> list[str]:
    os.truncate(_runs(d) / "runs.csv", 2**28 + 1)  # sparse: no disk used
    _sweep(d)
    return RESUME if flag == "--resume" else ["experiment", "--report", "o"]


CASES = [
    # eval-policy and view: every number flag has a range, an ASCII decimal
    ("eval-policy seed -1", lambda d: ["eval-policy", "--seed", "-1"], "--seed"),
    ("eval-policy episodes with an underscore", lambda d: ["eval-policy", "--episodes", "1_0"], "--episodes"),
    ("eval-policy episodes 0", lambda d: ["eval-policy", "--episodes", "0"], "--episodes"),
    ("eval-policy ticks 10^9", lambda d: ["eval-policy", "--ticks", str(10**9)], "--ticks"),
    ("eval-policy goals of another script's digit", lambda d: ["eval-policy", "--goals", "\u0663"], "--goals"),
    ("eval-policy budget 10^12", lambda d: ["eval-policy", "--budget", str(10**12)], "--budget"),
    ("eval-policy offset nan", lambda d: ["eval-policy", "--offset", "nan", "nan"], "--offset"),
    ("eval-policy offset 1e300", lambda d: ["eval-policy", "--offset", "1e300", "0"], "--offset"),
    ("eval-policy weights a FIFO", lambda d: (os.mkfifo(d / "w"), ["eval-policy", "--weights", LEFT, "w"])[1], "FIFO"),
    ("view seed -1", lambda d: ["view", "--seed", "-1"], "--seed"),
    ("view max ticks 0", lambda d: ["view", "--max-ticks", "0"], "--max-ticks"),
    ("view speed nan", lambda d: ["view", "--speed", "nan"], "--speed"),
    ("view speed of a space", lambda d: ["view", "--speed", " 1"], "--speed"),
    ("reach starts 0", lambda d: ["reach", "--starts", "0"], "--starts"),
    ("reach starts 1e3", lambda d: ["reach", "--starts", "1e3"], "--starts"),
    ("reach seed 2^32", lambda d: ["reach", "--seed", str(2**32)], "--seed"),
    ("reach grip torque nan", lambda d: ["reach", "--grip-torque", "nan"], "--grip-torque"),
    ("reach json to a folder", lambda d: ((d / "j").mkdir(), ["reach", "--json", "j"])[1], "--json"),
    ("experiment address without ray", lambda d: ["experiment", "--sweep", _sweep(d), "--out", "o", "--address",
                                                  "127.0.0.1:1"], "needs --engine ray"),
    ("experiment ray address not HOST:PORT", lambda d: ["experiment", "--sweep", _sweep(d), "--out", "o", "--engine",
                                                        "ray", "--address", "nowhere"], "HOST:PORT"),
    ("experiment ray workers 0", lambda d: ["experiment", "--sweep", _sweep(d), "--out", "o", "--engine", "ray",
                                            "--workers", "0"], "--workers"),
    ("ppo on the kinematic backend", lambda d: ["climb", "--controller", "ppo", "--policy", str(PPO), "--backend",
                                                "kinematic"], "--backend"),
    ("ppo with a rerun log", lambda d: ["climb", "--controller", "ppo", "--policy", str(PPO), "--rerun", "x.rrd"],
     "--rerun"),
    ("ppo policy of another agent", lambda d: ["climb", "--controller", "ppo", "--policy", str(PPO), "--agent",
                                               "two_arm"], "--agent two_arm"),
    # a name flag given empty is an error, not the default
    ("climb controller empty", lambda d: ["climb", "--controller", ""], "--controller"),
    ("view controller empty", lambda d: ["view", "--controller", ""], "--controller"),
    ("view task empty", lambda d: ["view", "--task", ""], "--task"),
    # check's grip limits: the rule of climb and model
    ("check grip force of a weld", lambda d: ["check", "p.json", "--grip-force", "5"], "--grip-force"),
    ("check grip torque of a weld", lambda d: ["check", "p.json", "--grip-torque", "0.5"], "--grip-torque"),
    ("check grip torque of a pin", lambda d: ["check", "p.json", "--grip", "pin", "--grip-torque", "0.5"],
     "--grip-torque"),
    # policy files of climb --controller ppo: sizes, finiteness and metadata shape, before allocating
    ("policy NaN weight", lambda d: _ppo(d, tensors=_nan_weight()), "actor.0.weight"),
    ("policy weights of 1e30", lambda d: _ppo(d, scale=1e30), "tensors.actor"),
    ("policy negative obs_var", lambda d: _ppo(d, tensors={"obs_var": -torch.ones(22, dtype=torch.float64)}),
     "obs_var"),
    ("policy NaN obs_var", lambda d: _ppo(d, tensors={"obs_var": torch.full((22,), float("nan"),
                                                                            dtype=torch.float64)}), "obs_var"),
    ("policy inf in obs_mean", lambda d: _ppo(d, tensors={"obs_mean": torch.tensor([float("inf")] * 22,
                                                                                   dtype=torch.float64)}), "obs_mean"),
    ("policy keys a list of lists", lambda d: _ppo(d, meta={"keys": [["a"], ["b"]]}), "metadata.keys"),
    ("policy keys not a list", lambda d: _ppo(d, meta={"keys": {"a": 1}}), "metadata.keys"),
    ("policy hidden of booleans", lambda d: _ppo(d, meta={"hidden": [True, True]}), "metadata.hidden"),
    ("policy hidden 100000 wide", lambda d: _ppo(d, meta={"hidden": [100_000, 100_000]}), "metadata.hidden"),
    ("policy hidden 5000 layers", lambda d: _ppo(d, meta={"hidden": [64] * 5000}), "metadata.hidden"),
    ("policy hidden not its tensors'", lambda d: _ppo(d, meta={"hidden": [64, 32]}), "tensors"),
    ("policy a huge size", lambda d: _ppo(d, meta={"sizes": [6, 6, 4, 2, 2, 10**12]}), "metadata.sizes"),
    ("policy info nested deeply", lambda d: _ppo(d, meta={"info": "[" * 100_000 + "]" * 100_000}), "metadata.info"),
    ("policy info nested 40 deep", lambda d: _ppo(d, meta={"info": "[" * 40 + "]" * 40}), "metadata.info"),
    ("policy info a list", lambda d: _ppo(d, meta={"info": [1]}), "metadata.info"),
    ("policy domain missing", lambda d: _ppo(d, meta={"domain": None}), "metadata.domain"),
    ("policy a tensor missing", lambda d: _ppo(d, tensors={"obs_var": None}), "tensors"),
    # sweep files: a bound on the grid, and everything a run would refuse refused before any run
    ("sweep grid of 10^8 runs", lambda d: ["experiment", "--sweep", _sweep(d, seeds=100_000, motor_noise=[
        i / 10 for i in range(1000)]), "--out", "o"], "grid"),
    ("sweep seeds list of 2,000,000", lambda d: ["experiment", "--sweep", _sweep(d, seeds=list(range(2_000_000))),
                                                 "--out", "o"], "seeds"),
    ("sweep list of 10,000 values", lambda d: ["experiment", "--sweep", _sweep(d, move_budget=list(range(
        1, 10_001))), "--out", "o"], "move_budget"),
    ("sweep agents x controllers of 10^6", lambda d: ["experiment", "--sweep", _sweep(d, configs=[{
        "agent": [f"chain:{i % 64 + 1}" for i in range(1000)], "controller": ["gd"] * 1000}]), "--out", "o"],
     "configurations"),
    ("sweep hang option of the wrong type", lambda d: ["experiment", "--sweep", _sweep(
        d, configs=[{"agent": "two_arm", "controller": "hang"}], grip="hand", overrides={"rate": "fast"}),
        "--out", "o"], "rate"),
    ("sweep hang option negative", lambda d: ["experiment", "--sweep", _sweep(
        d, configs=[{"agent": "two_arm", "controller": "hang"}], grip="hand", overrides={"starts": -3}),
        "--out", "o"], "starts"),
    ("experiment hang option of the wrong type", lambda d: ["experiment", "--controllers", "chain4 gd", "--out", "o",
                                                            "--set", "blend_power='x'"], "blend_power"),
    ("sweep humanoid on a route without stances", lambda d: ["experiment", "--sweep", _sweep(
        d, configs=["humanoid stance (stances)"]), "--out", "o"], "no stances"),
    ("sweep grip torque of a weld", lambda d: ["experiment", "--sweep", _sweep(d, grip_torque=0.5), "--out", "o"],
     "grip_torque"),
    ("sweep grip force of a weld", lambda d: ["experiment", "--sweep", _sweep(d, grip_force=30), "--out", "o"],
     "grip_force"),
    ("sweep grip torque of a pin in the grid", lambda d: ["experiment", "--sweep", _sweep(
        d, grip=["hand", "pin"], grip_torque=0.5), "--out", "o"], "grip pin"),
    ("sweep notes a number", lambda d: ["experiment", "--sweep", _sweep(d, notes=5), "--out", "o"], "notes"),
    ("sweep command with a line break", lambda d: ["experiment", "--sweep", _sweep(d, command="a\nb"), "--out", "o"],
     "command"),
    ("sweep file inside its own output", lambda d: ((d / "o").mkdir(), _write(d / "o" / "sweep.json", TINY),
                                                    ["experiment", "--sweep", "o/sweep.json", "--out", "o"])[2],
     "input file"),
    # --resume and --report: runs.csv and sweep.json as a sweep wrote them, or refused naming the line
    ("resume a row ok without reached_finish", lambda d: _resume(d, cells={"reached_finish": ""}), "reached_finish"),
    ("resume a row ok without holds_reached", lambda d: _resume(d, cells={"holds_reached": ""}), "holds_reached"),
    ("report holds_total 0", lambda d: _report(d, cells={"holds_total": "0"}), "holds_total"),
    ("report holds reached past the total", lambda d: _report(d, cells={"holds_reached": "5"}), "holds_total"),
    ("report wall time nan", lambda d: _report(d, cells={"wall_time_s": "nan"}), "wall_time_s"),
    ("report a count with an underscore", lambda d: _report(d, cells={"ticks": "1_0"}), "ticks"),
    ("report a negative count", lambda d: _report(d, cells={"falls": "-1"}), "falls"),
    ("report NUL in a label", lambda d: _report(d, cells={"label": "chain4\0gd"}), "label"),
    ("report an unknown backend", lambda d: _report(d, cells={"backend": "dream"}), "backend"),
    ("report sweep.json notes a number", lambda d: _report(d, description={"notes": 5}), "notes"),
    ("resume the runs.csv of another sweep", lambda d: _resume(d, sweep=TINY | {"move_budget": 4}),
     "not a run of this sweep"),
    ("report the runs.csv of another sweep", lambda d: (_runs(d, sweep=TINY | {"move_budget": 4}), _write(
        d / "o" / "sweep.json", TINY), ["experiment", "--report", "o"])[2], "not a run of this sweep"),
    ("resume a runs.csv over 256 MiB", lambda d: _huge_runs(d, "--resume"), "bytes"),
    ("report a runs.csv over 256 MiB", lambda d: _huge_runs(d, "--report"), "bytes"),
    ("policy a tensor of integers", lambda d: _ppo(d, tensors={"obs_var": torch.ones(22, dtype=torch.int64)}),
     "obs_var"),
]


@pytest.mark.parametrize("setup, word", [pytest.param(s, w, id=n) for n, s, w in CASES])
def test_hostile_input_is_one_line_exit_2(setup, word, tmp_path, monkeypatch, capsys):
    test_hostile.test_hostile_input_is_one_line_exit_2(setup, word, tmp_path, monkeypatch, capsys)


flag_values = st.one_of(st.integers(min_value=-10**30, max_value=10**30).map(str),
                        st.floats(allow_nan=True).map(repr), st.text(max_size=8))
NUMBER_FLAGS = {("eval-policy", "--episodes"): io.EPISODES_RANGE, ("eval-policy", "--ticks"): io.EPISODE_TICKS_RANGE,
                ("eval-policy", "--goals"): io.GOALS_RANGE, ("eval-policy", "--budget"): io.TICKS_RANGE,
                ("eval-policy", "--seed"): io.SEED_RANGE, ("view", "--seed"): io.SEED_RANGE,
                ("view", "--max-ticks"): io.TICKS_RANGE, ("reach", "--seed"): io.SEED_RANGE,
                ("reach", "--starts"): (1, 1000), ("eval-policy", "--offset"): (-io.OFFSET_LIMIT, io.OFFSET_LIMIT),
                ("view", "--speed"): (1 / 16, 8.0)}


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(NUMBER_FLAGS)), flag_values)
def test_newer_number_flags_parse_in_range_or_name_the_flag(command_flag, value):
    from stick_mj.commands.cli import build_parser

    command, flag = command_flag
    argv = [command, f"{flag}={value}"] + (["0"] if flag == "--offset" else [])
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        return
    parsed = getattr(args, flag[2:].replace("-", "_"))
    parsed = parsed[0] if isinstance(parsed, list) else parsed
    lo, hi = NUMBER_FLAGS[command_flag]
    assert isinstance(parsed, (int, float)) and not isinstance(parsed, bool) and lo <= parsed <= hi


def test_eval_policy_evaluates_the_weights_it_is_given(tmp_path):
    """``--weights`` (nargs="+", a list) was passed to ``Path`` whole: a TypeError every time."""
    out = subprocess.run([*CLI, "eval-policy", "--weights", LEFT, "--episodes", "2", "--ticks", "5"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("left-holding network") and "trained policy" in out.stdout
    assert list(tmp_path.iterdir()) == []


def test_a_policy_file_gets_ordinary_permissions(tmp_path):
    """safetensors replaces the temporary file it is given: the output was 0600, not 0666 & ~umask."""
    from stick_mj.planning.neck_policy import default_policy
    from tasks.learned import LearnedPolicy

    umask = os.umask(0o022)
    try:
        default_policy("left").save(tmp_path / "n.safetensors")
        LearnedPolicy.load(PPO).save(tmp_path / "s.safetensors")
    finally:
        os.umask(umask)
    for name in ("n.safetensors", "s.safetensors"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644


def test_a_policy_file_loads_as_saved(tmp_path):
    from tasks.learned import LearnedPolicy

    policy = LearnedPolicy.load(PPO)
    policy.save(tmp_path / "p.safetensors")
    again = LearnedPolicy.load(tmp_path / "p.safetensors")
    assert (again.keys, again.sizes, again.hidden, again.info) == (policy.keys, policy.sizes, policy.hidden,
                                                                    policy.info)
    z = np.linspace(-1, 1, sum(policy.sizes))
    with torch.no_grad():
        x = torch.as_tensor(z, dtype=torch.float32)
        assert torch.equal(again.actor(x), policy.actor(x))


def test_the_runs_of_the_cases_resume_and_report(tmp_path, monkeypatch):
    """The cases' runs.csv, unchanged, is a sweep's: resumed (the second run runs) and reported."""
    from stick_mj.commands.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(_resume(tmp_path)) == 0
    assert (tmp_path / "o" / "runs.csv").read_text().count("\n") == 3
    assert main(["experiment", "--report", "o", "--quiet"]) == 0


CHAIN = {"lengths": [0.2, 0.2, 0.2, 0.2], "masses": [0.4, 0.4, 0.4, 0.4],
         "ranges": [[None, None], [0.0, 1.5], [-1.5, 3.1], [0.0, 1.5]]}


@pytest.mark.parametrize("chain, effectors, holds", [
    ("hold", ("left_hand", "right_hand"), ("link0", "b")),  # body hold/link0 twice
    ("body", ("a", "a/b"), ("c", "b/c")),  # equality grip/a/b/c twice
    ("wrist", ("q1", "x%2Fy"), ("x/y", "hold")),  # joint wrist/q1 twice; an escape-like name
])
def test_names_that_pass_validation_make_a_scene(chain, effectors, holds, tmp_path, monkeypatch):
    """MuJoCo's names are made collision-free (stick_mj.simulation.scene.mj_part), not refused."""
    from xml.etree import ElementTree

    from stick_mj.commands.cli import main

    monkeypatch.chdir(tmp_path)
    agent = {"name": "c", "control_dt": 0.02, "hand_mass": 0.05,
             "chains": [{"name": chain, "start": effectors[0], "end": effectors[1], **CHAIN}]}
    route = {"name": "r", "holds": {holds[0]: [0.0, 0.0], holds[1]: [0.3, 0.1]}, "start": {effectors[0]: holds[0]},
             "sequence": [holds[1]]}
    _write(tmp_path / "a.json", agent)
    _write(tmp_path / "r.json", route)
    assert main(["model", "--agent", "a.json", "--route", "r.json", "-o", "m.xml", "--grip", "hand"]) == 0
    names: dict[str, list[str]] = {}
    for element in ElementTree.parse(tmp_path / "m.xml").iter():
        if "name" in element.attrib:
            names.setdefault(element.tag, []).append(element.get("name"))
    assert all(len(set(v)) == len(v) for v in names.values()), names
    assert main(["climb", "--agent", "a.json", "--route", "r.json", "--max-ticks", "5", "--quiet"]) == 1


def test_an_agent_without_joint_ranges_climbs_in_physics(tmp_path, monkeypatch):
    """Ranges are optional in an agent file: mink's position limit then has no rows (its matrix
    is None, and the physics backend's one limit negated it: a TypeError)."""
    from stick_mj.commands.cli import main

    monkeypatch.chdir(tmp_path)
    agent = {"name": "c", "control_dt": 0.02, "hand_mass": 0.05,
             "chains": [{"name": "body", "start": "left_hand", "end": "right_hand", "lengths": [0.2] * 4,
                         "masses": [0.4] * 4}]}
    _write(tmp_path / "a.json", agent)
    assert main(["climb", "--agent", "a.json", "--route", "short", "--max-ticks", "5", "--quiet"]) in (0, 1)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.text(st.sampled_from("ab/%25Fhold"), min_size=1, max_size=8), min_size=2, max_size=2,
                unique=True))
def test_name_parts_are_distinct_and_hold_no_separator(pair):
    from stick_mj.simulation.scene import _KIND_WORDS, mj_part

    a, b = map(mj_part, pair)
    assert a != b and "/" not in a + b and a not in _KIND_WORDS and b not in _KIND_WORDS


# --- signals at random times --------------------------------------------------------------

SIGNAL_COMMANDS = {
    "eval-policy": lambda d: ["eval-policy", "--episodes", "3000"],
    "view": lambda d: ["view", "--max-ticks", "50"],
    "experiment --sweep": lambda d: ["experiment", "--sweep", _sweep(d, seeds=6), "--out", "e", "--workers", "2"],
    "experiment --resume": lambda d: _resume(d, sweep=TINY | {"seeds": 6})[:-1],
    "experiment --report": lambda d: _report(d),
    "climb --controller ppo": lambda d: ["climb", "--controller", "ppo", "--policy", str(PPO), "--route", "short",
                                         "--max-ticks", "2000", "--summary", "s.json", "--video", "v.mp4"],
    "reach": lambda d: ["reach", "--route", "short", "--json", "r.json"],
    "random-wall": lambda d: ["random-wall", "--seed", "3", "--height", "3", "-o", "w.json"],
    "plan-route": lambda d: ["plan-route", str(_wall(d)), "-o", "r.json"],
}
TRAIN_COMMANDS = {
    "train.ppo": lambda d: [sys.executable, "-m", "train.ppo", "--out", "o", "--total-steps", "100000",
                            "--num-envs", "2"],
    "train.cem_neck": lambda d: [sys.executable, "-m", "train.cem_neck", "--out", "o", "--generations", "100000",
                                 "--batch-size", "6", "--episodes", "3", "--ticks", "15", "--samples", "300",
                                 "--workers", "2", "--no-progress"],
}
"""The training scripts: a signal at work leaves a checkpoint of the last whole iteration in ``o``."""


def _wall(folder: Path) -> Path:
    """A 3 m climbing wall for plan-route (random-wall's, drawn once per test)."""
    wall = folder / "wall.json"
    subprocess.run([*CLI, "random-wall", "--seed", "3", "--height", "3", "-o", str(wall)], check=True,
                   capture_output=True, env={**os.environ, "MUJOCO_GL": "egl"}, timeout=300)
    return wall
SAMPLES = 2  # per command: the times are seeded draws from 0 to 2 s


@pytest.mark.slow
@pytest.mark.parametrize("name", [*SIGNAL_COMMANDS, *TRAIN_COMMANDS])
def test_a_signal_at_any_time_is_its_exit_code_and_leaves_nothing(name, tmp_path):
    """SIGINT to the process group (a terminal's Ctrl-C), SIGTERM or SIGHUP to the process, at a
    seeded random time from 0 to 2 s: exit 128 + signal with the one line ``stick-mj:
    interrupted`` (or the command's own exit code, if it ended first), no temporary file, no process
    left. A signal in the interpreter's own start, before stick-mj's first line, gets Python's
    defaults: death by the signal, or Python's KeyboardInterrupt in its start-up code."""
    from test_signals import _group

    rng = random.Random(f"{name} {SAMPLES}")
    for k in range(SAMPLES):
        folder = tmp_path / str(k)
        folder.mkdir()
        command = [*CLI, *SIGNAL_COMMANDS[name](folder)] if name in SIGNAL_COMMANDS else TRAIN_COMMANDS[name](folder)
        sig = rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
        delay = rng.uniform(0.0, 2.0)
        before = set(os.listdir(folder))
        proc = subprocess.Popen(command, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True, env={**os.environ, "MUJOCO_GL": "egl", "DISPLAY": ""})
        try:
            time.sleep(delay)
            ended_first = proc.poll() is not None
            if not ended_first:
                os.killpg(proc.pid, sig) if sig == signal.SIGINT else proc.send_signal(sig)
            _, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        case = f"{name}: {sig.name} at {delay:.2f} s, rc {proc.returncode}: {err[-1500:]}"
        deadline = time.monotonic() + 10
        while _group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _group(proc.pid) == [], f"a process is left: {case}"
        assert [p for p in folder.rglob("*") if p.name.startswith(".")] == [], case
        if ended_first or proc.returncode in (0, 1, 2):  # it ended first (the signal met its teardown)
            assert proc.returncode in (0, 1, 2) and "Traceback" not in err, case
            continue
        if proc.returncode in (-sig, 1) and "/stick_mj/" not in err and "/train/" not in err:
            assert delay < 0.5, case  # Python's own start
            continue
        assert proc.returncode == 128 + sig, case
        last = err.strip().splitlines()[-1]
        assert last.endswith(": interrupted") or last.startswith("interrupted: checkpoint at "), case
        assert "Traceback" not in err and "Exception ignored" not in err, case
        made = set(os.listdir(folder)) - before
        assert made <= {"e", "o"}, case  # no summary, video, wall or route of a stopped run
        if last.startswith("interrupted: checkpoint at "):
            assert any((folder / "o").rglob("checkpoint*")), case
        for runs in folder.glob("*/runs.csv"):
            assert runs.read_text().endswith("\n"), case  # whole lines only


# --- Ray: a local instance under signals ------------------------------------------------------

ray_serial = test_sweep.ray_serial  # the fixture: one Ray test at a time on this machine


def _marked(mark: str) -> list[tuple[int, str]]:
    """Live processes whose environment holds ``mark`` (Ray's lead sessions of their own): (pid, command)."""
    out = []
    for entry in Path("/proc").iterdir():
        try:
            if not entry.name.isdigit() or mark.encode() not in (entry / "environ").read_bytes():
                continue
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if state != "Z":
            out.append((int(entry.name), command))
    return out


def _listening(pids: set[int]) -> list[str]:
    """The local addresses the processes ``pids`` listen on (TCP)."""
    out = subprocess.run(["ss", "-Hltnp"], capture_output=True, text=True).stdout
    return [line.split()[3] for line in out.splitlines() if any(f"pid={p}," in line for p in pids)]


@pytest.mark.slow
@pytest.mark.ray
@pytest.mark.parametrize("when", ["starting", "running"])
def test_ray_engine_stopped_by_sigterm_to_its_group_leaves_nothing(when, tmp_path, ray_serial):
    """SIGTERM to the command's process group while Ray starts or while its runs run: exit 143,
    one line, no Ray noise on stderr, no Ray process left, no session folder left; a local
    instance listens on the loopback address only."""
    import uuid

    mark = uuid.uuid4().hex
    temp = set(Path("/tmp").glob("stick_mj-ray-*"))
    proc = subprocess.Popen([*CLI, "experiment", "--sweep", _sweep(tmp_path, seeds=40), "--out", "e", "--engine",
                             "ray", "--workers", "2", "--quiet"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "MUJOCO_GL": "egl", "RAY_USAGE_STATS_ENABLED": "0", "MARK": mark})
    try:
        deadline = time.monotonic() + 180
        if when == "starting":
            while not any("gcs_server" in c for _, c in _marked(mark)):
                assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
                time.sleep(0.05)
        else:
            while not any(c.startswith("ray::run_or_fail") for _, c in _marked(mark)):
                assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
                time.sleep(0.2)
            addresses = _listening({p for p, _ in _marked(mark)} | {proc.pid})
            assert addresses and all(a.startswith(("127.0.0.1:", "[::ffff:127.0.0.1]:")) for a in addresses), addresses
        os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "stick-mj: interrupted" and "***" not in err and "Traceback" not in err, err
    deadline = time.monotonic() + 10
    while _marked(mark) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _marked(mark) == []
    assert set(Path("/tmp").glob("stick_mj-ray-*")) <= temp


@pytest.mark.slow
def test_sighup_stops_an_experiment_and_its_workers(tmp_path):
    """A closed terminal's SIGHUP is handled as SIGTERM: exit 129, the workers stopped (they ran on)."""
    from test_signals import _children, _stop

    cmd = [*CLI, "experiment", "--sweep", _sweep(tmp_path, seeds=60), "--out", "e", "--workers", "2"]
    rc, err, _ = _stop(cmd, tmp_path, lambda p: len(_children(p.pid)) >= 2, signal.SIGHUP)
    assert rc == 129, err
    assert err.strip().splitlines()[-1] == "stick-mj: interrupted"
    assert sorted(p.name for p in (tmp_path / "e").iterdir()) == ["runs.csv", "sweep.json"]
