"""Sweeps: the description (JSON and the flags' shorthand), run keys, the append-only runs.csv,
resume after Ctrl-C, the report from runs.csv, and the local engine's handling of a worker
process that dies (retried, then a failure row)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stick_mj.commands.engines import died, run_local
from stick_mj.commands.experiment import CONFIGS, Job, Settings, failure_row
from stick_mj.commands.sweep import RunsLog, load_sweep, read_runs, report_sweep, run_sweep, sweep_from_dict
from stick_mj.infra.exceptions import SweepError

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(REPO)}
GRID = ["--seeds", "2", "--route", "short", "--controllers", "chain4 nprs-gd"]
"""The tiny grid of the end-to-end tests: chain4 NPRS-GD on the short route, both backends, 2 seeds."""
LONGER = ["--seeds", "4", *GRID[2:]]
"""The same with 4 seeds, for the tests that stop a sweep half-way (the tiny grid may end first)."""


def longer_keys() -> set[str]:
    return {j.key for j in report_sweep(4, "short", ["chain4 nprs-gd"])[0].jobs()}


def agrees(rows: dict[str, dict], reference: dict[str, dict], but: str = "") -> bool:
    """``rows`` has every run of the longer grid once, and the reference's rows (but ``but``)."""
    return set(rows) == longer_keys() and all(rows[k] == r for k, r in reference.items() if k != but)


def tiny_sweep():
    return report_sweep(2, "short", ["chain4 nprs-gd"])[0]


def rows_by_key(out: Path) -> dict[str, dict]:
    """runs.csv's rows by key, without the wall time (the one column that may differ)."""
    rows, _ = read_runs((out / "runs.csv").read_bytes(), "runs.csv")
    assert len({r["key"] for r in rows}) == len(rows), "a run is in runs.csv twice"
    return {r["key"]: {k: v for k, v in r.items() if k != "wall_time_s"} for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, dict]:
    """The tiny grid's rows from the local engine with one worker, in this process."""
    out = tmp_path_factory.mktemp("reference")
    run_sweep(tiny_sweep(), out, workers=1, progress=False)
    return rows_by_key(out)


def experiment(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "stick_mj", "experiment", *args], cwd=cwd, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def finish(proc: subprocess.Popen, timeout: float = 600) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err


def wait_for(proc: subprocess.Popen, what, timeout: float = 300):
    """Poll ``what()`` until it is truthy (and return it) while ``proc`` runs."""
    deadline = time.monotonic() + timeout
    while not (found := what()):
        assert proc.poll() is None, finish(proc)[1]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)
    return found


def lines(path: Path) -> int:
    return path.read_text().count("\n") if path.exists() else 0


def children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


# --- the description ----------------------------------------------------------------------


def test_a_sweep_file_is_the_product_of_its_lists_and_round_trips(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({
        "configs": ["chain4 gd", {"agent": ["chain4", "chain:3"], "controller": ["nprs-gd", "csrs-gd"]},
                    {"agent": "two_arm", "controller": "nprs-gd", "note": "offset", "neck_offset": [0.3, -0.1]}],
        "route": ["short", "standard"], "backend": "physics", "seeds": [3, 7], "grip": "hand",
        "grip_torque": [0.25, None], "grip_force": None, "motor_noise": [0, 0.2],
        "overrides": [{}, {"blend_power": 0.5}], "move_budget": 500}))
    sweep = load_sweep(path)
    jobs = sweep.jobs()
    assert len(jobs) == 6 * 2 * 1 * 2 * 2 * 2 * 2  # configs, routes, backend, seeds, torques, noises, overrides
    assert len({j.key for j in jobs}) == len(jobs)
    assert [c.label for c in sweep.configs[:3]] == ["chain4 gd", "chain4 nprs-gd", "chain4 csrs-gd"]
    assert sweep.configs[-1].neck_offset == (0.3, -0.1) and jobs[0].settings.grip == "hand"
    assert {j.seed for j in jobs} == {3, 7} and jobs[0].config == jobs[31].config != jobs[32].config  # config-major
    assert sweep_from_dict(json.loads(json.dumps(sweep.to_json())), "again") == sweep


def test_a_sweep_runs_the_hanging_climber_with_its_own_options(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"configs": [{"agent": ["two_arm", "chain4"], "controller": "hang"}],
                                "route": "staircase", "backend": "physics", "seeds": 2, "grip": "hand",
                                "overrides": [{}, {"rate": 0.3}]}))
    jobs = load_sweep(path).jobs()
    assert len(jobs) == 2 * 2 * 2 and {j.config.label for j in jobs} == {"two_arm hang", "chain4 hang"}


def test_the_flags_are_a_shorthand_for_the_same_runs(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"configs": ["chain4 nprs-gd"], "route": "short", "seeds": 2, "grip": "hand",
                                "grip_torque": 0.5, "overrides": {"blend_power": 0.5}}))
    flags = report_sweep(2, "short", ["chain4 nprs-gd"], None,
                         Settings(grip="hand", grip_torque=0.5, overrides=(("blend_power", 0.5),)))[0]
    assert [j.key for j in flags.jobs()] == [j.key for j in load_sweep(path).jobs()]
    two_effector = [c for c in CONFIGS if c.agent != "humanoid"]  # the humanoid needs a route with stances
    assert len(report_sweep(20, "standard")[0].jobs()) == 20 * 2 * len(two_effector) == 280  # the report's runs
    assert flags.jobs()[0].key != Job(flags.configs[0], "kinematic", 0, "short").key  # the grip is in the key


@pytest.mark.parametrize("data, field", [
    ({"seed": 3}, "seed=3"),
    ([1, 2], "file='list'"),
    ({"configs": []}, "configs=[]"),
    ({"configs": ["nope"]}, "configs[0]='nope'"),
    ({"configs": [{"agent": "chain4"}]}, "needs 'controller'"),
    ({"configs": [{"agent": "chain4", "controller": "gd", "colour": 1}]}, "configs[0].colour=1"),
    ({"configs": [{"agent": "chain:999", "controller": "gd"}]}, "configs[0].agent"),
    ({"configs": [{"agent": "chain4", "controller": "sgd"}]}, "sgd"),
    ({"configs": ["chain4 gd", "chain4 gd"]}, "in the grid twice"),
    ({"route": "nowhere"}, "route[0]"),
    ({"backend": ["ode"]}, "backend[0]='ode'"),
    ({"seeds": 0}, "seeds=0"),
    ({"seeds": [1, 1]}, "seeds=[1, 1]"),
    ({"seeds": [-1]}, "seeds[0]=-1"),
    ({"grip": "glue"}, "glue"),
    ({"grip_torque": [-1]}, "grip_torque[0]=-1"),
    ({"grip_force": 0}, "grip_force=0"),
    ({"motor_noise": "x"}, "motor_noise='x'"),
    ({"motor_noise": [0, 0.0]}, "lists a value twice"),
    ({"move_budget": 0}, "move_budget=0"),
    ({"overrides": [{"n_samples": 0}]}, "overrides[0]"),
    ({"overrides": ["blend_power=0.5"]}, "overrides[0]='blend_power=0.5'"),
    ({"configs": [{"agent": "two_arm", "controller": "gd", "neck_offset": [1]}]}, "neck_offset=[1]"),
    ({"configs": [{"agent": "two_arm", "controller": "hang"}], "overrides": {"rate": 0}}, "rate=0"),
    ({"grip": "hand", "grip_torque": 1e-320}, "grip_torque=1e-320"),
    ({"grip": "hand", "grip_force": 1e-10}, "grip_force=1e-10"),
    ({"configs": [{"agent": "two_arm", "controller": "hangg"}]}, "configs[0].controller"),
    ({"configs": [{"agent": "humanoid", "controller": "hang"}], "route": "ladder"}, "configs[0] on route[0]"),
    ({"configs": [{"agent": "two_arm", "controller": "hang"}], "overrides": {"blend_power": 0.5}}, "blend_power"),
])
def test_a_bad_sweep_file_is_one_line_naming_file_field_and_value(tmp_path, data, field):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    message = str(info.value)
    assert message.startswith(str(path)) and field in message and "\n" not in message


def test_a_route_the_follower_cannot_start_is_refused_before_any_run(tmp_path):
    route = tmp_path / "two.json"
    route.write_text(json.dumps({"name": "two", "holds": {"a": [0, 0], "b": [0.3, 0], "c": [0.3, 0.3]},
                                 "start": {"left_hand": "a", "right_hand": "b"}, "sequence": ["c"]}))
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"configs": [{"agent": "two_arm", "controller": "hang"}], "route": str(route),
                                "seeds": 1}))
    with pytest.raises(SweepError, match=r"configs\[0\] on route\[0\].*exactly one held effector"):
        load_sweep(path)


def test_a_sweep_file_that_is_not_json_is_one_line(tmp_path):
    (tmp_path / "s.json").write_text("{configs: ")
    with pytest.raises(SweepError, match="s.json"):
        load_sweep(tmp_path / "s.json")


# --- runs.csv -------------------------------------------------------------------------------


def _job(seed: int) -> Job:
    return Job(CONFIGS[0], "kinematic", seed, "short")


def test_runs_csv_resume_cuts_a_partial_last_line_and_is_locked(tmp_path):
    path = tmp_path / "runs.csv"
    log = RunsLog(path, resume=False)
    for seed in (0, 1):
        log.append(failure_row(_job(seed), 'an error, with "quotes"'))
    with pytest.raises(SweepError, match="in use by another sweep"):
        RunsLog(path, resume=True)
    log.close()
    whole = path.read_bytes()
    with open(path, "ab") as f:
        f.write(whole.splitlines(keepends=True)[-1][:30])  # a crash in the middle of a write
    with pytest.raises(SweepError, match="--resume"):
        RunsLog(path, resume=False)
    assert read_runs(path.read_bytes(), "x")[1] == len(whole)  # the partial line is no row
    log = RunsLog(path, resume=True)
    assert [r["seed"] for r in log.rows] == [0, 1] and log.cut == 30 and path.read_bytes() == whole
    log.append(failure_row(_job(2), "x"))
    log.close()
    rows, _ = read_runs(path.read_bytes(), "x")
    assert [(r["seed"], r["status"], r["error"]) for r in rows] == [
        (0, "failed", 'an error, with "quotes"'), (1, "failed", 'an error, with "quotes"'), (2, "failed", "x")]
    assert rows[0]["key"] == _job(0).key and rows[0]["label"] == "chain4 gd" and rows[0]["holds_reached"] is None


@pytest.mark.parametrize("text, match", [
    ("label,agent\nchain4 gd,chain4\n", "header"),
    (None, r"runs.csv:2: cells=3"),
    (None, r"runs.csv:2: seed='zero'"),
])
def test_a_malformed_runs_csv_is_one_line_naming_the_line(tmp_path, text, match):
    from stick_mj.commands.experiment import RUN_FIELDS, format_row

    header = ",".join(RUN_FIELDS) + "\n"
    if text is None:
        cells = format_row(failure_row(_job(0), "x"))
        text = header + ("a,b,c\n" if "cells" in match else ",".join({**cells, "seed": "zero"}.values()) + "\n")
    with pytest.raises(SweepError, match=match):
        read_runs(text.encode(), "runs.csv")


def test_a_run_that_raises_is_a_failure_row_and_the_sweep_goes_on():
    good = Job(CONFIGS[0], "kinematic", 0, "short", Settings(move_budget=3))
    bad = Job(CONFIGS[0], "kinematic", 0, "no_such_route", Settings(move_budget=3))
    rows = {}
    run_local([bad, good], lambda i, row: rows.setdefault(i, row), workers=2)
    assert rows[0]["status"] == "failed" and rows[0]["error"].startswith("RouteError: ")
    assert rows[0]["key"] == bad.key and rows[1]["status"] == "ok" and rows[1]["ticks"] == 3
    assert died(1) == "worker process died (1 attempt)"


def test_a_cluster_that_cannot_be_joined_is_one_line_and_leaves_no_output(tmp_path):
    (port,) = _free_ports(1)  # closed again: nothing listens
    with pytest.raises(SweepError, match=f"address='127.0.0.1:{port}': cannot reach the Ray cluster"):
        run_sweep(tiny_sweep(), tmp_path / "o", engine="ray", address=f"127.0.0.1:{port}", progress=False)
    with pytest.raises(SweepError, match="needs --engine ray"):
        run_sweep(tiny_sweep(), tmp_path / "o", address=f"127.0.0.1:{port}", progress=False)
    assert not (tmp_path / "o").exists()


# --- end to end: the CLI, the local engine ----------------------------------------------


@pytest.mark.slow
def test_resume_after_ctrl_c_loses_and_repeats_nothing_and_report_redoes_the_tables(tmp_path, reference):
    proc = experiment([*LONGER, "--out", "e", "--workers", "1"], tmp_path)
    wait_for(proc, lambda: lines(tmp_path / "e" / "runs.csv") >= 2)  # a run is recorded
    os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
    rc, err = finish(proc)
    assert rc == 130, err
    before = (tmp_path / "e" / "runs.csv").read_bytes()
    done = len(rows_by_key(tmp_path / "e"))
    assert 1 <= done < 8 and before.endswith(b"\n")
    again = subprocess.run([sys.executable, "-m", "stick_mj", "experiment", *LONGER, "--out", "e"], cwd=tmp_path,
                           env=ENV, capture_output=True, text=True)
    assert again.returncode == 2 and "--resume" in again.stderr and again.stderr.count("\n") == 1
    proc = experiment([*LONGER, "--out", "e", "--workers", "2", "--resume"], tmp_path)
    rc, err = finish(proc)
    assert rc == 0, err
    assert f"{done} of 8 runs are in" in err
    assert (tmp_path / "e" / "runs.csv").read_bytes().startswith(before)  # appended, nothing rewritten
    assert agrees(rows_by_key(tmp_path / "e"), reference)  # nothing lost, nothing twice, the same rows
    table = (tmp_path / "e" / "table.md").read_text()
    assert table.count("\n| chain4 nprs-gd | ") == 2 and "8 runs, route short, seeds 0-3" in table
    (tmp_path / "e" / "table.md").unlink()
    redo = subprocess.run([sys.executable, "-m", "stick_mj", "experiment", "--report", "e", "--quiet"],
                          cwd=tmp_path, env=ENV, capture_output=True, text=True)
    assert redo.returncode == 0, redo.stderr
    assert (tmp_path / "e" / "table.md").read_text() == table


@pytest.mark.slow
@pytest.mark.parametrize("retries", [1, 0])
def test_a_killed_worker_is_retried_then_recorded_local(tmp_path, reference, retries):
    proc = experiment([*GRID, "--out", "e", "--workers", "2", "--max-retries", str(retries)], tmp_path)
    os.kill(wait_for(proc, lambda: children(proc.pid))[0], signal.SIGKILL)  # one run's process
    rc, err = finish(proc)
    rows = rows_by_key(tmp_path / "e")
    assert len(rows) == 4
    if retries:
        assert rc == 0, err
        assert "worker died on run" in err and rows == reference
    else:
        assert rc == 1, err
        (failed,) = [r for r in rows.values() if r["status"] == "failed"]
        assert failed["error"] == "worker process died (1 attempt)" and failed["holds_reached"] is None
        assert {k: r for k, r in rows.items() if r is not failed} == {k: reference[k] for k in rows
                                                                       if k != failed["key"]}
        assert "1 run(s) failed" in (tmp_path / "e" / "table.md").read_text()


# --- end to end: Ray, a local instance and a two-node cluster on this machine -------------


@pytest.fixture
def ray_serial(tmp_path):
    """One Ray test at a time on this machine (pytest-xdist runs two): Ray's processes are
    heavy for two cores, and a local instance's agents take fixed default ports."""
    import fcntl

    with open(Path(os.environ.get("TMPDIR", "/tmp")) / "stick_mj-ray-tests.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def _free_ports(n: int) -> list[int]:
    import socket

    sockets = [socket.socket() for _ in range(n)]
    for s in sockets:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in sockets]
    for s in sockets:
        s.close()
    return ports


def _processes(sessions: set[int], title: str) -> list[int]:
    """Processes (not zombies) of the sessions ``sessions`` whose command line starts with
    ``title`` (Ray's workers have process groups of their own, but keep the raylet's session)."""
    out = []
    for entry in Path("/proc").iterdir():
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if fields[0] != "Z" and int(fields[3]) in sessions \
                    and (entry / "cmdline").read_bytes().startswith(title.encode()):
                out.append(int(entry.name))
        except (OSError, ValueError):
            continue
    return out


def _signal(pids: list[int], sig: int) -> None:
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


@pytest.fixture
def cluster(ray_serial, tmp_path):
    """A head node and a second node with its own resources (``ray start``, 1 CPU each), on
    free ports with their own token and temporary folder; yields (address, environment,
    sessions). Each ``ray start --block`` leads a session of its own, so stopping the
    processes of the two sessions stops every process of this cluster and of no other."""
    import secrets
    import shutil
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths have a limit
    (root / "token").write_text(secrets.token_hex(32))
    env = {**ENV, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(root / "token"),
           "RAY_USAGE_STATS_ENABLED": "0"}
    gcs, dashboard, agent_head, agent_node = _free_ports(4)
    ray = str(Path(sys.executable).parent / "ray")
    common = ["--block", "--num-cpus=1", "--disable-usage-stats"]
    nodes = []

    def start(args: list[str], log: str) -> None:
        with open(root / log, "w") as f:
            nodes.append(subprocess.Popen([ray, "start", *common, *args], env=env, stdout=f, stderr=subprocess.STDOUT,
                                          start_new_session=True))

    def up(n: int) -> bool:
        status = subprocess.run([ray, "status", f"--address=127.0.0.1:{gcs}"], env=env, capture_output=True,
                                text=True)
        return f"/{n}.0 CPU" in status.stdout

    try:
        start(["--head", f"--port={gcs}", "--include-dashboard=false", f"--dashboard-port={dashboard}",
               f"--dashboard-agent-listen-port={agent_head}", f"--temp-dir={root}"], "head.log")
        deadline = time.monotonic() + 120
        while not up(1):
            assert time.monotonic() < deadline and nodes[0].poll() is None, (root / "head.log").read_text()[-2000:]
            time.sleep(1)
        start([f"--address=127.0.0.1:{gcs}", '--resources={"second_node": 1}',
               f"--dashboard-agent-listen-port={agent_node}"], "node.log")
        while not up(2):
            assert time.monotonic() < deadline and nodes[1].poll() is None, (root / "node.log").read_text()[-2000:]
            time.sleep(1)
        yield f"127.0.0.1:{gcs}", env, {p.pid for p in nodes}
    finally:
        sessions = {p.pid for p in nodes}
        _signal(_processes(sessions, ""), signal.SIGTERM)
        deadline = time.monotonic() + 10
        while _processes(sessions, "") and time.monotonic() < deadline:
            time.sleep(0.2)
        _signal(_processes(sessions, ""), signal.SIGKILL)
        for p in nodes:
            p.wait()
        shutil.rmtree(root, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.ray
def test_a_local_ray_instance_gives_the_local_engines_rows(tmp_path, reference, ray_serial):
    rows, _ = run_sweep(tiny_sweep(), tmp_path, engine="ray", workers=2, progress=False)  # ray.init(num_cpus=2)
    assert rows_by_key(tmp_path) == reference
    assert [r["key"] for r in rows] == [j.key for j in tiny_sweep().jobs()]  # the table's order is the grid's


@pytest.mark.slow
@pytest.mark.ray
def test_two_node_cluster_records_a_lost_worker_resumes_after_ctrl_c_and_retries(tmp_path, reference, cluster):
    address, env, sessions = cluster
    args = [*LONGER, "--out", "e", "--engine", "ray", "--address", address]
    runs = tmp_path / "e" / "runs.csv"

    def run(extra: list[str]) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "stick_mj", "experiment", *args, *extra], cwd=tmp_path,
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)

    # no retry: the run whose worker is killed is a failure row; Ctrl-C once it is recorded
    proc = run(["--max-retries", "0"])
    first = wait_for(proc, lambda: _processes(sessions, "ray::run_or_fail"))[0]
    os.kill(first, signal.SIGKILL)
    wait_for(proc, lambda: "worker process died" in (runs.read_text() if runs.exists() else ""))
    os.killpg(proc.pid, signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 130, err
    before = runs.read_bytes()
    done = rows_by_key(tmp_path / "e")
    assert 1 <= len(done) < 8, "the sweep ended before its Ctrl-C"
    (failed,) = [r for r in done.values() if r["status"] == "failed"]
    assert failed["error"] == "worker process died (1 attempt)"
    # resume with one retry: a killed worker's run is run again and completes
    seen = set(_processes(sessions, "ray::"))
    proc = run(["--resume", "--max-retries", "1"])
    os.kill(wait_for(proc, lambda: [p for p in _processes(sessions, "ray::run_or_fail") if p not in seen])[0],
            signal.SIGKILL)
    rc, err = finish(proc)
    assert rc == 1, err  # the failure row of the first sweep stays
    assert runs.read_bytes().startswith(before)
    rows = rows_by_key(tmp_path / "e")
    assert rows[failed["key"]] == failed  # skipped by --resume, not run twice
    assert agrees(rows, reference, but=failed["key"])
