"""Rerun recordings of a climb: a ``.rrd`` file, no viewer needed (open with ``rerun FILE.rrd``).

Entities (one row per control tick on two timelines: ``tick``, the control tick, and
``sim_time``, the simulated time as a duration):

- ``world/holds`` (static) and ``world/route`` (static): every hold and the route's polyline;
- ``world/agent/links``: one 2-point strip per link, ``world/agent/com``: the centre of mass;
- ``world/goal``: the current goal hold, ``world/grips``: the holds held now;
- ``scalars/<name>``: one scalar per name (loss terms, distance to goal, blend alpha, ...).

Positions are wall-plane points (x, z) in metres, logged as they are: a reader of the file
gets the true heights. Rerun's 2D views put +y downward (image convention), so ``world``
carries a static ``Transform3D`` that mirrors y (:data:`WALL_TRANSFORM`): the 2D wall view
shows the wall upright without the data being changed. The file's default blueprint
(:func:`blueprint`) lays out that wall view beside time-series plots of the loss terms and
the distance to the goal (and the other scalars).

The stream is written to a temporary file beside the target and renamed onto it only when
the recording closes without an error (:mod:`stick_mj.infra.atomic`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np

from stick_mj.infra.atomic import atomic_path

TIMELINE = "tick"
SIM_TIME = "sim_time"
WALL_TRANSFORM = {"scale": [1.0, -1.0, 1.0]}
"""The ``world`` entity's transform: wall-plane z up on rerun's y-down 2D views."""


def _points(points) -> np.ndarray:
    return np.asarray(points, dtype=np.float32).reshape(-1, 2)


def blueprint():
    """The recording's default layout: the wall in 2D, the loss terms, the grip load and the other scalars over time."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(name="wall", origin="/", contents="world/**"),
        rrb.Vertical(rrb.TimeSeriesView(name="loss terms", origin="scalars/loss"),
                     rrb.TimeSeriesView(name="distance to goal", contents="scalars/distance_to_goal"),
                     rrb.TimeSeriesView(name="grip load", origin="scalars/grip"),
                     rrb.TimeSeriesView(name="other scalars", contents=["scalars/**", "- scalars/loss/**",
                                                                        "- scalars/distance_to_goal",
                                                                        "- scalars/grip/**"])),
        column_shares=[3, 2]))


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
            self._stream.save(tmp, default_blueprint=blueprint())
            stack.callback(self._close_stream)  # LIFO: flushed and closed before the rename
        except BaseException as exc:  # unwind with the error: atomic_path must not rename a partial file
            stack.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._stack = stack
        names = list(self.holds)
        self._stream.log("world", rr.Transform3D(**WALL_TRANSFORM), static=True)
        self._stream.log("world/holds", rr.Points2D(_points([self.holds[n] for n in names]),
                                                    labels=names, radii=0.01, colors=[128, 128, 128]), static=True)
        self._stream.log("world/route", rr.LineStrips2D([_points(self.route_points)], colors=[90, 90, 90]),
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
        *,
        vertices: np.ndarray,
        links: Sequence[tuple[int, int]],
        com: Sequence[float],
        goal: Sequence[float] | None,
        grips: Sequence[Sequence[float]],
        scalars: Mapping[str, float],
        sim_time: float | None = None,
    ) -> None:
        """One control tick: agent vertices ``(n_vertices, 2)`` with link (start, end) index pairs.

        ``sim_time`` (s) sets the ``sim_time`` timeline too (None: only ``tick``).
        """
        if self._stack is None:
            raise RuntimeError("RunRecording.log_tick outside its with-block")
        rr, s = self._rr, self._stream
        s.set_time(TIMELINE, sequence=tick)
        if sim_time is not None:
            s.set_time(SIM_TIME, duration=float(sim_time))
        v = _points(vertices)
        s.log("world/agent/links", rr.LineStrips2D([[v[a], v[b]] for a, b in links], colors=[40, 90, 230]))
        s.log("world/agent/com", rr.Points2D(_points(com), radii=0.012, colors=[230, 30, 30]))
        if goal is None:
            s.log("world/goal", rr.Clear(recursive=False))
        else:
            s.log("world/goal", rr.Points2D(_points(goal), radii=0.014, colors=[30, 200, 60]))
        if len(grips):
            s.log("world/grips", rr.Points2D(_points(grips), radii=0.012, colors=[250, 200, 0]))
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


def read_rows(path: str | Path, entity: str) -> dict[str, list]:
    """Load one entity's rows back: column name (timelines, ``Points2D:positions``, ...) -> values.

    Times (``sim_time``, ``log_time``) come as integer nanoseconds.
    """
    import pyarrow as pa
    from rerun.chunk import RrdReader

    rows: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) != entity:
            continue
        batch = chunk.to_record_batch()
        for name, column in zip(batch.schema.names, batch.columns, strict=True):
            if pa.types.is_timestamp(column.type) or pa.types.is_duration(column.type):
                column = column.cast(pa.int64())
            rows.setdefault(name, []).extend(column.to_pylist())
    return rows
