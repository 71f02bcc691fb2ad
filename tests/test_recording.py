"""Rerun recordings: the .rrd file is written, loads back with every entity, and is atomic."""

from __future__ import annotations

import numpy as np
import pytest

from stick_mj.recording import RunRecording, read_entities, to_view

HOLDS = {"start": (0.0, -0.1), "h0": (0.0, 0.0), "h1": (0.3, 0.2)}
ROUTE = np.array([HOLDS["h0"], HOLDS["h1"]])
LINKS = [(0, 1), (1, 2), (2, 3)]


def log_some(rec: RunRecording, ticks: int) -> None:
    rng = np.random.default_rng(0)
    for k in range(ticks):
        goal = None if k == ticks - 1 else HOLDS["h1"]
        rec.log_tick(k, rng.random((4, 2)), LINKS, (0.1, 0.2), goal, [HOLDS["start"]],
                     {"loss/end": 1.0 / (1 + k), "distance_to_goal": 0.3, "blend_alpha": (1 + k) ** -0.5})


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


def test_view_flips_the_vertical_axis_only():
    p = np.array([[1.0, 2.0], [-0.5, -0.25]])
    assert np.array_equal(to_view(p), [[1.0, -2.0], [-0.5, 0.25]])
    assert np.array_equal(p, [[1.0, 2.0], [-0.5, -0.25]])  # input untouched
