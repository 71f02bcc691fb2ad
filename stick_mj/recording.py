"""Rerun recordings of a climb: a ``.rrd`` file, no viewer needed (open with ``rerun FILE.rrd``).

Entities (all on the ``tick`` sequence timeline, one row per control tick):

- ``world/holds`` (static) and ``world/route`` (static): every hold and the route's polyline;
- ``world/agent/links``: one 2-point strip per link, ``world/agent/com``: the centre of mass;
- ``world/goal``: the current goal hold, ``world/grips``: the holds held now;
- ``scalars/<name>``: one scalar per name (loss terms, distance to goal, blend alpha, ...).

Positions are wall-plane points (x, z) logged as rerun 2D points ``(x, -z)``: rerun's 2D
views put +y downward (image convention), so the sign flip shows the wall upright.

The stream is written to a temporary file beside the target and renamed onto it only when
the recording closes without an error (:mod:`stick_mj.atomic`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np

from stick_mj.atomic import atomic_path

TIMELINE = "tick"


def to_view(points: np.ndarray) -> np.ndarray:
    """Wall-plane (x, z) -> rerun 2D (x, -z), any leading shape."""
    out = np.array(points, dtype=np.float32)
    out[..., 1] *= -1.0
    return out


class RunRecording:
    """Log a climb tick by tick into an ``.rrd`` file (use as a context manager)."""

    def __init__(self, path: str | Path, holds: Mapping[str, tuple[float, float]],
                 route_points: np.ndarray, app_id: str = "stick_mj", recording_id: str | None = None):
        import rerun as rr

        self._rr = rr
        self.path = Path(path)
        self.holds = dict(holds)
        self.route_points = np.asarray(route_points, dtype=float).reshape(-1, 2)
        self._stream = rr.RecordingStream(app_id, recording_id=recording_id, send_properties=False)
        self._stack: contextlib.ExitStack | None = None
        self.ticks_logged = 0

    def __enter__(self) -> RunRecording:
        rr = self._rr
        stack = contextlib.ExitStack()
        try:
            tmp = stack.enter_context(atomic_path(self.path))
            self._stream.save(tmp)
            stack.callback(self._close_stream)  # LIFO: flushed and closed before the rename
        except BaseException:
            stack.close()
            raise
        self._stack = stack
        names = list(self.holds)
        self._stream.log("world/holds", rr.Points2D(to_view(np.array([self.holds[n] for n in names])),
                                                    labels=names, radii=0.01, colors=[128, 128, 128]), static=True)
        self._stream.log("world/route", rr.LineStrips2D([to_view(self.route_points)], colors=[90, 90, 90]),
                         static=True)
        return self

    def _close_stream(self) -> None:
        self._stream.flush()
        self._stream.disconnect()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        stack, self._stack = self._stack, None
        if stack is not None:
            stack.__exit__(exc_type, exc, tb)

    def log_tick(
        self,
        tick: int,
        vertices: np.ndarray,
        links: Sequence[tuple[int, int]],
        com: Sequence[float],
        goal: Sequence[float] | None,
        grips: Sequence[Sequence[float]],
        scalars: Mapping[str, float],
    ) -> None:
        """One control tick: agent vertices ``(n_vertices, 2)`` with link (start, end) index pairs."""
        if self._stack is None:
            raise RuntimeError("RunRecording.log_tick outside its with-block")
        rr, s = self._rr, self._stream
        s.set_time(TIMELINE, sequence=tick)
        v = to_view(vertices)
        s.log("world/agent/links", rr.LineStrips2D([[v[a], v[b]] for a, b in links], colors=[40, 90, 230]))
        s.log("world/agent/com", rr.Points2D(to_view(np.asarray(com)[None]), radii=0.012, colors=[230, 30, 30]))
        if goal is None:
            s.log("world/goal", rr.Clear(recursive=False))
        else:
            s.log("world/goal", rr.Points2D(to_view(np.asarray(goal)[None]), radii=0.014, colors=[30, 200, 60]))
        if len(grips):
            s.log("world/grips", rr.Points2D(to_view(np.asarray(grips)), radii=0.012, colors=[250, 200, 0]))
        else:
            s.log("world/grips", rr.Clear(recursive=False))
        for name, value in scalars.items():
            s.log(f"scalars/{name}", rr.Scalars(float(value)))
        self.ticks_logged += 1


def read_entities(path: str | Path) -> dict[str, int]:
    """Load an ``.rrd`` back: entity path -> number of rows logged (for tests and checks)."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        counts[str(chunk.entity_path)] = counts.get(str(chunk.entity_path), 0) + chunk.num_rows
    return counts
