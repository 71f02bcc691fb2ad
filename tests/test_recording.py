"""Rerun recordings: the .rrd file is written, verified by rerun's CLI, loads back with every entity, true
heights, both timelines and the wall transform, and is atomic."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stick_mj.visual.rerun_log import SIM_TIME, TIMELINE, WALL_TRANSFORM, RunRecording, read_entities, read_rows

HOLDS = {"start": (0.0, -0.1), "h0": (0.0, 0.0), "h1": (0.3, 0.2)}
ROUTE = np.array([HOLDS["h0"], HOLDS["h1"]])
LINKS = [(0, 1), (1, 2), (2, 3)]


def log_some(rec: RunRecording, ticks: int) -> None:
    rng = np.random.default_rng(0)
    for k in range(ticks):
        goal = None if k == ticks - 1 else HOLDS["h1"]
        rec.log_tick(k, vertices=rng.random((4, 2)), links=LINKS, com=(0.1, 0.2 + 0.01 * k), goal=goal,
                     grips=[HOLDS["start"]],
                     scalars={"loss/end": 1.0 / (1 + k), "distance_to_goal": 0.3, "blend_alpha": (1 + k) ** -0.5},
                     sim_time=0.02 * k)


def test_recording_is_written_and_loads_back(tmp_path):
    path = tmp_path / "run.rrd"
    with RunRecording(path, HOLDS, ROUTE) as rec:
        log_some(rec, 25)
    counts = read_entities(path)
    for entity in ("/world/agent/links", "/world/agent/com", "/world/grips", "/world/goal",
                   "/scalars/loss/end", "/scalars/distance_to_goal", "/scalars/blend_alpha"):
        assert counts[entity] == 25, entity
    assert counts["/world/holds"] == 1 and counts["/world/route"] == 1


def test_interrupted_recording_leaves_no_file(tmp_path):
    with pytest.raises(KeyboardInterrupt), RunRecording(tmp_path / "run.rrd", HOLDS, ROUTE) as rec:
        log_some(rec, 3)
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_interrupt_while_the_recording_opens_leaves_no_file(tmp_path, monkeypatch):
    """Ctrl-C inside rerun's save (before the with-block starts) must not rename the empty file into place."""
    import rerun as rr

    def interrupted(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rr.RecordingStream, "save", interrupted)
    with pytest.raises(KeyboardInterrupt), RunRecording(tmp_path / "run.rrd", HOLDS, ROUTE):
        pass
    assert list(tmp_path.iterdir()) == []


def test_rerun_verifies_the_file_and_it_reads_back_with_true_heights_and_both_timelines(tmp_path):
    path = tmp_path / "run.rrd"
    with RunRecording(path, HOLDS, ROUTE) as rec:
        log_some(rec, 10)
    rerun = Path(sys.executable).with_name("rerun")
    verify = subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    assert "1 file verified without error" in verify.stdout + verify.stderr
    com = read_rows(path, "/world/agent/com")
    assert com[TIMELINE] == list(range(10))
    assert [t * 1e-9 for t in com[SIM_TIME]] == pytest.approx([0.02 * k for k in range(10)])
    heights = [p[0][1] for p in com["Points2D:positions"]]
    assert heights == pytest.approx([0.2 + 0.01 * k for k in range(10)])  # z as logged: up is positive
    holds = read_rows(path, "/world/holds")["Points2D:positions"][0]
    assert np.allclose(holds, list(HOLDS.values()))
    scale = [v for k, v in read_rows(path, "/world").items() if k.endswith(":scale")]
    assert scale and np.allclose(scale[0], WALL_TRANSFORM["scale"])  # the 2D view's y flip
    # the default blueprint: the 2D wall view and the time-series plots
    printed = subprocess.run([str(rerun), "rrd", "print", "-vvv", str(path)], capture_output=True, text=True,
                             timeout=120).stdout
    for text in ("[wall]", "[TimeSeries]", "[loss terms]", "[scalars/loss]", "[distance to goal]"):
        assert text in printed, text
