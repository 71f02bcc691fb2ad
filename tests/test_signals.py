"""SIGINT (Ctrl-C) and SIGTERM (a scheduler's or ``timeout``'s stop) on climb, check, experiment
and training: exit 130 / 143, no temporary file left, no child process left running.

Each command runs in its own session (process group); SIGINT goes to the whole group, as a
terminal's Ctrl-C does, SIGTERM to the main process only, as ``kill`` and ``timeout`` do. The
signal is sent once the command is at work (its handlers are installed: SIGTERM appears in the
process's caught-signal mask, and the command's own sign of progress is there).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from stick_mj.analysis.plan_files import write_plan

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(REPO)}
SIGNALS = [pytest.param(signal.SIGINT, 130, id="SIGINT"), pytest.param(signal.SIGTERM, 143, id="SIGTERM")]


def _catches_sigterm(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
    return bool(mask >> (signal.SIGTERM - 1) & 1)


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _group(pgid: int) -> list[int]:
    """Processes (not zombies) of the process group ``pgid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(entry.name))
    return out


def _stop(cmd: list[str], cwd: Path, ready: Callable[[subprocess.Popen], bool], sig: int) -> tuple[int, str, float]:
    proc = subprocess.Popen(cmd, cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while not (_catches_sigterm(proc.pid) and ready(proc)):
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "the command never got to work"
            time.sleep(0.05)
        time.sleep(0.3)
        start = time.monotonic()
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # a terminal's Ctrl-C: the whole group
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        seconds = time.monotonic() - start
        deadline = time.monotonic() + 5
        while _group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _group(proc.pid) == [], "a child process is still running"
        return proc.returncode, err, seconds
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _hidden(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.startswith(".") or p.name.endswith(".partial")]


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", SIGNALS)
def test_climb_stops_cleanly(sig, code, tmp_path):
    cmd = [sys.executable, "-m", "stick_mj", "climb", "--video", "v.mp4", "--rerun", "r.rrd", "--summary", "s.json",
           "--plan", "p.json"]
    rc, err, _ = _stop(cmd, tmp_path, lambda p: any(x.name.startswith(".v.mp4.") for x in tmp_path.iterdir()), sig)
    assert rc == code, err
    assert err.strip().splitlines()[-1] == "stick-mj: interrupted"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", SIGNALS)
def test_check_stops_cleanly(sig, code, tmp_path):
    from test_plausibility import swing_plan

    write_plan(swing_plan(20_000, 0.3), tmp_path / "plan.json")  # minutes of replay
    started = []

    def ready(proc: subprocess.Popen) -> bool:
        started.append(time.monotonic())
        return time.monotonic() - started[0] > 3.0  # imported and replaying

    rc, err, _ = _stop([sys.executable, "-m", "stick_mj", "check", "plan.json", "--summary", "s.json"], tmp_path,
                       ready, sig)
    assert rc == code, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", SIGNALS)
def test_experiment_stops_within_a_second(sig, code, tmp_path):
    cmd = [sys.executable, "-m", "stick_mj", "experiment", "--seeds", "3", "--route", "short", "--out", "e",
           "--workers", "2"]
    rc, err, seconds = _stop(cmd, tmp_path, lambda p: len(_children(p.pid)) >= 2, sig)
    assert rc == code, err
    # the runs that ended are in runs.csv, whole lines (resume goes on from them); no table yet
    assert sorted(p.name for p in (tmp_path / "e").iterdir()) == ["runs.csv", "sweep.json"]
    assert (tmp_path / "e" / "runs.csv").read_text().startswith("key,status,")
    assert (tmp_path / "e" / "runs.csv").read_text().endswith("\n") and _hidden(tmp_path) == []
    assert seconds < 3.0  # ~0.1 s measured; slack for a loaded machine


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", SIGNALS)
def test_training_stops_with_a_checkpoint(sig, code, tmp_path):
    cmd = [sys.executable, "-m", "train.cem_neck", "--out", "t", "--generations", "100000", "--batch-size", "6",
           "--episodes", "3", "--ticks", "15", "--samples", "300", "--workers", "2", "--no-progress"]
    rc, err, _ = _stop(cmd, tmp_path, lambda p: (tmp_path / "t" / "log.csv").exists(), sig)
    assert rc == code, err
    assert "interrupted: checkpoint at generation" in err
    assert sorted(p.name for p in (tmp_path / "t").iterdir()) == ["checkpoint.json", "log.csv", "log.rrd"]
    assert _hidden(tmp_path) == []


def test_a_signal_while_the_temporary_file_is_made_leaves_no_file(tmp_path, monkeypatch):
    """SIGINT delivered just after mkstemp created the file (before its name is known): the
    signal waits until the name is, then the interrupt unwinds and removes the file."""
    import tempfile

    from stick_mj.infra import interrupt
    from stick_mj.infra.atomic import write_text

    real = tempfile.mkstemp

    def mkstemp_then_signal(*args, **kwargs):
        made = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)
        return made

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp_then_signal)
    with interrupt.handled(), pytest.raises(interrupt.Interrupted):
        write_text(tmp_path / "out.txt", "never written")
    assert list(tmp_path.iterdir()) == []


def test_a_signal_in_the_middle_of_an_import_waits_until_the_module_is_whole(tmp_path, monkeypatch):
    """SIGINT while a module's own code runs in its import (torch, interrupted so, aborted the
    process): the module finishes its import, then the interrupt is raised outside it."""
    from stick_mj.infra import interrupt

    (tmp_path / "slow_module_under_test.py").write_text(
        "import os, signal, time\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "deadline = time.monotonic() + 0.2\n"
        "while time.monotonic() < deadline:  # ordinary bytecode: where the handler runs\n"
        "    pass\n"
        "WHOLE = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "slow_module_under_test", raising=False)
    with interrupt.handled(), pytest.raises(interrupt.Interrupted) as raised:
        import slow_module_under_test  # noqa: F401
        time.sleep(1.0)  # the retried signal lands here
    assert raised.value.signum == signal.SIGINT
    assert sys.modules["slow_module_under_test"].WHOLE


def test_a_signal_that_became_an_input_error_is_an_interrupt(tmp_path, monkeypatch, capsys):
    """A signal whose exception C code turned into an error of its own (torch's, read as a bad
    safetensors file): the command reports the interrupt, 128 + signal, not the error."""
    from stick_mj.commands import cli
    from stick_mj.infra import interrupt
    from stick_mj.infra.exceptions import StickMjError

    def load_that_lost_it(args):
        interrupt._received.append(signal.SIGTERM)  # on record; its raise became the error below
        raise StickMjError("p.safetensors: not a readable safetensors file")

    monkeypatch.chdir(tmp_path)
    add, _ = cli.COMMANDS["eval-policy"]
    monkeypatch.setitem(cli.COMMANDS, "eval-policy", (add, load_that_lost_it))
    assert cli.main(["eval-policy"]) == 128 + signal.SIGTERM
    assert capsys.readouterr().err.strip().splitlines()[-1] == "stick-mj: interrupted"
    monkeypatch.setitem(cli.COMMANDS, "eval-policy", (add, lambda args: (_ for _ in ()).throw(StickMjError("bad"))))
    assert cli.main(["eval-policy"]) == 2  # no signal: the error is the input's
    assert capsys.readouterr().err.strip() == "stick-mj: error: bad"


def test_the_training_scripts_report_outcomes_by_the_commands_rule(capsys):
    """train's scripts and the CLI share one rule (``interrupt.run_command``): a lost signal's
    error is the interrupt, an input error is exit 2, any other exception is a bug and raised."""
    from stick_mj.infra import interrupt
    from stick_mj.infra.exceptions import StickMjError
    from train.arguments import run_and_report

    def lost_it():
        interrupt._received.append(signal.SIGHUP)
        raise RuntimeError("initialization failed")

    assert run_and_report("train.x", lost_it, str) == 128 + signal.SIGHUP
    assert capsys.readouterr().err == "train.x: interrupted\n"
    assert run_and_report("train.x", lambda: (_ for _ in ()).throw(StickMjError("a\nb")), str) == 2
    assert capsys.readouterr().err == "train.x: error: a\\nb\n"  # escaped: one line
    with pytest.raises(ValueError):
        run_and_report("train.x", lambda: (_ for _ in ()).throw(ValueError("bug")), str)
    assert run_and_report("train.x", lambda: ("done",), str) == 0
    assert capsys.readouterr().out == "done\n"


def test_a_reported_signal_is_not_raised_again_by_its_retry(monkeypatch, capsys):
    """A signal that landed where its raise would be lost is sent again a moment later; if the
    command reports it first (its exception became an error), the retry must not follow: it
    raised again inside the report (a traceback after ``stick-mj: interrupted``)."""
    from stick_mj.infra import interrupt
    from stick_mj.infra.exceptions import StickMjError

    losses = iter([True])
    monkeypatch.setattr(interrupt, "_loses", lambda frame: next(losses, False))
    monkeypatch.setattr(interrupt, "RETRY_SECONDS", 0.05)

    def lost_in_an_import():
        os.kill(os.getpid(), signal.SIGHUP)  # recorded, its raise put off (the patched _loses)
        raise StickMjError("initialization failed")

    assert interrupt.run_command("stick-mj", lost_in_an_import) == (128 + signal.SIGHUP, None)
    assert capsys.readouterr().err == "stick-mj: interrupted\n"
    late = []
    previous = signal.signal(signal.SIGHUP, lambda signum, frame: late.append(signum))
    try:
        time.sleep(0.3)
    finally:
        signal.signal(signal.SIGHUP, previous)
    assert late == []


def test_a_signal_whose_exception_was_swallowed_still_stops_a_climb():
    """The handler's raise can land where Python ignores exceptions (a weakref callback of the
    import system): the signal is on record and the climb's next tick raises it."""
    from stick_mj.commands.climb import climb
    from stick_mj.infra import interrupt
    from stick_mj.world.agents import chain4
    from stick_mj.world.routes import load_route

    with interrupt.handled():
        interrupt._received.append(signal.SIGINT)  # as if its raise had been swallowed
        with pytest.raises(KeyboardInterrupt):
            climb(chain4(), load_route("short"), backend="kinematic", max_ticks=50)
    with interrupt.handled():  # a new run starts with no signal on record
        assert climb(chain4(), load_route("short"), backend="kinematic", max_ticks=5)["ticks"] == 5
